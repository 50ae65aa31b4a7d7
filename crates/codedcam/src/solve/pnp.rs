//! Plug-and-play GAP and ADMM (Yuan, Liu, Suo, Dai, "Plug-and-play algorithms for large-scale snapshot
//! compressive imaging", CVPR 2020): any [`CodedExposure`] operator with any [`Denoiser`] prior.
//!
//! With `Φ` the operator, `R = diag(ΦΦᵀ)` (zeros set to 1) and a schedule of noise levels `σ_k`:
//!
//! * **GAP** (accelerated): `ȳ ← ȳ + (y − Φθ)`, `x = θ + λ Φᵀ((ȳ − Φθ) ⊘ R)`, `θ ← D(x, σ_k)`. The
//!   accumulated measurement starts at `ȳ = y` (so a warm start is kept, not kicked away by the first
//!   step); the plain variant uses `y` in place of `ȳ`.
//! * **ADMM**: `x = (θ + b) + Φᵀ((y − Φ(θ + b)) ⊘ (R + η))`, `θ ← D(x − b, σ_k)`, `b ← b − (x − θ)`.
//!
//! The schedule is a list of [`Stage`]s (noise level, iterations). The start is `Φᵀ y` or a warm start (the
//! strong priors start from GAP-TV or OMP). An observer receives a [`PnpReport`] after every iteration and
//! may stop the run by returning [`ControlFlow::Break`].

use super::prior::Denoiser;
use crate::sensing::CodedExposure;
use crate::video::{check_finite, Video};
use crate::{Error, Result};
use ndarray::{Array2, Array3, ArrayView2, ArrayView3, Axis, Zip};
use std::ops::ControlFlow;
use std::time::{Duration, Instant};

/// The iterative scheme.
///
/// ```
/// use codedcam::solve::pnp::Scheme;
/// assert_eq!(Scheme::default(), Scheme::Gap { accelerated: true });
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scheme {
    /// Generalized alternating projection; `accelerated` uses the accumulated measurement `ȳ`.
    Gap {
        /// Use the accelerated update.
        accelerated: bool,
    },
    /// ADMM with the regulariser `η` added to `R` (0 to about 1e-2 of R's scale; steadier under noise).
    Admm {
        /// The ADMM regulariser `η ≥ 0`.
        eta: f32,
    },
}

impl Default for Scheme {
    fn default() -> Self {
        Scheme::Gap { accelerated: true }
    }
}

/// One stage of the noise-level schedule.
///
/// ```
/// let s = codedcam::solve::pnp::Stage { sigma: 12.0 / 255.0, iterations: 10 };
/// assert_eq!(s.iterations, 10);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stage {
    /// The denoiser's noise level (standard deviation in video units; for TV priors, the TV weight).
    pub sigma: f32,
    /// Iterations at this level.
    pub iterations: usize,
}

/// Parameters of [`reconstruct`].
///
/// ```
/// use codedcam::solve::pnp::{PnpParams, Stage};
/// let p = PnpParams { stages: vec![Stage { sigma: 0.1, iterations: 5 }], ..Default::default() };
/// assert!(p.validate().is_ok());
/// assert!(PnpParams { stages: vec![], ..Default::default() }.validate().is_err());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PnpParams {
    /// GAP or ADMM.
    pub scheme: Scheme,
    /// The step `λ` of the projection, in (0, 2].
    pub step: f32,
    /// The noise-level schedule, run in order.
    pub stages: Vec<Stage>,
    /// Clip every estimate to the video range `[0, 1]` after the denoiser.
    pub clip: bool,
}

impl Default for PnpParams {
    fn default() -> Self {
        PnpParams {
            scheme: Scheme::default(),
            step: 1.0,
            stages: vec![Stage {
                sigma: 12.0 / 255.0,
                iterations: 20,
            }],
            clip: true,
        }
    }
}

impl PnpParams {
    /// Checks every setting.
    ///
    /// ```
    /// let p = codedcam::solve::pnp::PnpParams { step: 3.0, ..Default::default() };
    /// assert!(p.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<()> {
        if !(self.step.is_finite() && self.step > 0.0 && self.step <= 2.0) {
            return Err(Error::param(
                "step",
                format!("the projection step must lie in (0, 2], got {}", self.step),
            ));
        }
        if self.stages.is_empty() || self.iterations() == 0 {
            return Err(Error::param(
                "schedule",
                "the noise-level schedule needs at least one iteration",
            ));
        }
        for s in &self.stages {
            if !(s.sigma.is_finite() && s.sigma >= 0.0) {
                return Err(Error::param(
                    "sigma",
                    format!(
                        "noise levels must be finite and non-negative, got {}",
                        s.sigma
                    ),
                ));
            }
        }
        if let Scheme::Admm { eta } = self.scheme {
            if !(eta.is_finite() && eta >= 0.0) {
                return Err(Error::param(
                    "eta",
                    format!("the ADMM regulariser must be finite and non-negative, got {eta}"),
                ));
            }
        }
        Ok(())
    }

    /// Iterations over all stages.
    ///
    /// ```
    /// use codedcam::solve::pnp::{PnpParams, Stage};
    /// let s = |i| Stage { sigma: 0.1, iterations: i };
    /// assert_eq!(PnpParams { stages: vec![s(3), s(4)], ..Default::default() }.iterations(), 7);
    /// ```
    pub fn iterations(&self) -> usize {
        self.stages.iter().map(|s| s.iterations).sum()
    }
}

/// One iteration's report to the observer.
///
/// ```
/// let r = codedcam::solve::pnp::PnpReport { iteration: 1, iterations: 4, sigma: 0.1, residual: 0.01 };
/// assert!(r.iteration <= r.iterations);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PnpReport {
    /// Iterations done (1-based).
    pub iteration: usize,
    /// Iterations in all.
    pub iterations: usize,
    /// The noise level of this iteration.
    pub sigma: f32,
    /// `‖y − Φθ‖ / ‖y‖` of this iteration's estimate.
    pub residual: f64,
}

/// What [`reconstruct`] did.
///
/// ```
/// let i = codedcam::solve::pnp::PnpInfo { iterations: 3, residual: 0.1, stopped: false,
///     elapsed: std::time::Duration::ZERO };
/// assert!(!i.stopped);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PnpInfo {
    /// Iterations run.
    pub iterations: usize,
    /// Final relative data residual `‖y − Φθ‖ / ‖y‖`.
    pub residual: f64,
    /// Whether the observer stopped the run early.
    pub stopped: bool,
    /// Wall-clock time.
    pub elapsed: Duration,
}

/// The observer of [`reconstruct`]: called after every iteration; `Break` stops the run.
pub type Observer<'a> = &'a (dyn Fn(&PnpReport) -> ControlFlow<()> + Sync);

/// `‖y − Φx‖ / ynorm`, with `b` as scratch for `Φx`.
fn residual(
    op: &CodedExposure,
    y: ArrayView2<'_, f32>,
    ynorm: f64,
    x: &Array3<f32>,
    b: &mut Array2<f32>,
) -> Result<f64> {
    op.apply_into(x.view(), b.view_mut())?;
    let num = Zip::from(&y)
        .and(&*b)
        .fold(0f64, |a, &yv, &bv| a + ((yv - bv) as f64).powi(2));
    Ok(num.sqrt() / ynorm)
}

/// Plug-and-play reconstruction of the video behind `coded` through `op` with the prior `denoiser`.
///
/// ```
/// use codedcam::sensing::CodedExposure;
/// use codedcam::solve::pnp::{self, PnpParams, Stage};
/// use codedcam::solve::prior::Tv3Denoiser;
/// let mask = ndarray::Array3::from_shape_fn((4, 16, 16), |(t, y, x)| ((x + 2 * y + t) % 4 == 0) as u8);
/// let op = CodedExposure::from_binary(&mask).unwrap();
/// let truth = ndarray::Array3::from_elem((4, 16, 16), 0.5f32);
/// let coded = op.apply(truth.view()).unwrap();
/// let p = PnpParams { stages: vec![Stage { sigma: 0.1, iterations: 30 }], ..Default::default() };
/// let (x, info) = pnp::reconstruct(&op, coded.view(), &mut Tv3Denoiser::new(1.0, 10), &p, None, None)
///     .unwrap();
/// assert!(x.iter().all(|v| (v - 0.5).abs() < 0.02));
/// assert!(info.residual < 0.02);
/// ```
pub fn reconstruct(
    op: &CodedExposure,
    coded: ArrayView2<'_, f32>,
    denoiser: &mut dyn Denoiser,
    params: &PnpParams,
    warm: Option<ArrayView3<'_, f32>>,
    observer: Option<Observer<'_>>,
) -> Result<(Video, PnpInfo)> {
    let start = Instant::now();
    params.validate()?;
    let (h, w) = op.image_dim();
    if coded.dim() != (h, w) {
        return Err(Error::shape(
            "coded image vs mask (H, W)",
            &[h, w],
            coded.shape(),
        ));
    }
    check_finite("coded image", coded)?;
    let mask = op.mask();
    let mut theta = match warm {
        Some(w0) => {
            if w0.shape() != mask.shape() {
                return Err(Error::shape("warm start vs mask", mask.shape(), w0.shape()));
            }
            check_finite("warm start", w0)?;
            w0.to_owned()
        }
        None => op.adjoint(coded)?,
    };
    let eta = match params.scheme {
        Scheme::Admm { eta } => eta,
        Scheme::Gap { .. } => 0.0,
    };
    let inv_r: Array2<f32> = op.gram_diagonal().mapv(|r| {
        let r = r + eta;
        if r == 0.0 {
            1.0
        } else {
            1.0 / r
        }
    });
    let ynorm = coded
        .iter()
        .map(|&v| (v as f64) * (v as f64))
        .sum::<f64>()
        .sqrt()
        .max(1e-30);
    let mut ybar = coded.to_owned();
    let mut b = Array2::<f32>::zeros((h, w));
    let mut e = Array2::<f32>::zeros((h, w));
    let mut x = Array3::<f32>::zeros(mask.raw_dim());
    let mut v = Array3::<f32>::zeros(mask.raw_dim());
    let mut dual = Array3::<f32>::zeros(mask.raw_dim());
    let total = params.iterations();
    let step = params.step;
    let mut done = 0;
    let mut stopped = false;
    'stages: for stage in &params.stages {
        for _ in 0..stage.iterations {
            match params.scheme {
                Scheme::Gap { accelerated } => {
                    op.apply_into(theta.view(), b.view_mut())?;
                    let target = if accelerated {
                        Zip::from(&mut ybar)
                            .and(&coded)
                            .and(&b)
                            .for_each(|a, &yv, &bv| *a += yv - bv);
                        ybar.view()
                    } else {
                        coded
                    };
                    Zip::from(&mut e)
                        .and(&target)
                        .and(&b)
                        .and(&inv_r)
                        .for_each(|e, &a, &bv, &ir| *e = (a - bv) * ir);
                    project(&mut x, theta.view(), &mask, &e, step);
                    denoiser.denoise(x.view(), stage.sigma, theta.view_mut())?;
                }
                Scheme::Admm { .. } => {
                    // v = θ + b; x = v + λΦᵀ((y − Φv) ⊘ (R + η)); θ = D(x − b); b ← b − (x − θ).
                    Zip::from(&mut v)
                        .and(&theta)
                        .and(&dual)
                        .for_each(|v, &t, &d| *v = t + d);
                    op.apply_into(v.view(), b.view_mut())?;
                    Zip::from(&mut e)
                        .and(&coded)
                        .and(&b)
                        .and(&inv_r)
                        .for_each(|e, &a, &bv, &ir| *e = (a - bv) * ir);
                    project(&mut x, v.view(), &mask, &e, step);
                    Zip::from(&mut v)
                        .and(&x)
                        .and(&dual)
                        .for_each(|v, &xv, &d| *v = xv - d);
                    denoiser.denoise(v.view(), stage.sigma, theta.view_mut())?;
                    Zip::from(&mut dual)
                        .and(&x)
                        .and(&theta)
                        .for_each(|d, &xv, &t| *d -= xv - t);
                }
            }
            if params.clip {
                theta.mapv_inplace(|v| v.clamp(0.0, 1.0));
            }
            done += 1;
            if let Some(obs) = observer {
                let report = PnpReport {
                    iteration: done,
                    iterations: total,
                    sigma: stage.sigma,
                    residual: residual(op, coded, ynorm, &theta, &mut b)?,
                };
                if obs(&report).is_break() {
                    stopped = true;
                    break 'stages;
                }
            }
        }
    }
    let res = residual(op, coded, ynorm, &theta, &mut b)?;
    Ok((
        theta,
        PnpInfo {
            iterations: done,
            residual: res,
            stopped,
            elapsed: start.elapsed(),
        },
    ))
}

/// `x = base + λ S ⊙ e` for every sub-frame (the projection step GAP-TV shares).
pub(crate) fn project(
    x: &mut Array3<f32>,
    base: ArrayView3<'_, f32>,
    mask: &ArrayView3<'_, f32>,
    e: &Array2<f32>,
    step: f32,
) {
    Zip::from(x.axis_iter_mut(Axis(0)))
        .and(base.axis_iter(Axis(0)))
        .and(mask.axis_iter(Axis(0)))
        .for_each(|mut xf, th, sf| {
            Zip::from(&mut xf)
                .and(&th)
                .and(&sf)
                .and(e)
                .for_each(|xv, &tv, &sv, &ev| *xv = tv + step * sv * ev);
        });
}
