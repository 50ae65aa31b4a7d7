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
use ndarray::{Array2, Array3, ArrayView2, ArrayView3, ArrayViewMut3, Axis, Zip};
use rayon::prelude::*;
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
        if let Scheme::Admm { eta } = self.scheme
            && !(eta.is_finite() && eta >= 0.0)
        {
            return Err(Error::param(
                "eta",
                format!("the ADMM regulariser must be finite and non-negative, got {eta}"),
            ));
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
    let coded = coded.as_standard_layout();
    let coded = coded.view();
    let mask = op.mask();
    let mask = mask.as_standard_layout();
    let mut theta = match warm {
        Some(w0) => {
            if w0.shape() != mask.shape() {
                return Err(Error::shape("warm start vs mask", mask.shape(), w0.shape()));
            }
            check_finite("warm start", w0)?;
            w0.as_standard_layout().into_owned()
        }
        None => op.adjoint(coded)?,
    };
    let eta = match params.scheme {
        Scheme::Admm { eta } => eta,
        Scheme::Gap { .. } => 0.0,
    };
    // In standard layout (whatever the mask's), as the fused projection reads it by rows.
    let gram = op.gram_diagonal();
    let inv_r = Array2::from_shape_fn((h, w), |ix| {
        let r = gram[ix] + eta;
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
    let mut projection = Projection::new(mask.view(), coded, inv_r.view(), params.step);
    let mut x = Array3::<f32>::zeros(mask.raw_dim());
    let mut v = Array3::<f32>::zeros(mask.raw_dim());
    let mut dual = Array3::<f32>::zeros(mask.raw_dim());
    let total = params.iterations();
    let mut done = 0;
    let mut stopped = false;
    'stages: for stage in &params.stages {
        for _ in 0..stage.iterations {
            match params.scheme {
                Scheme::Gap { accelerated } => {
                    projection.run(theta.view(), &mut ybar, &mut b, &mut x, accelerated, false);
                    denoiser.denoise(x.view(), stage.sigma, theta.view_mut())?;
                }
                Scheme::Admm { .. } => {
                    // v = θ + b; x = v + λΦᵀ((y − Φv) ⊘ (R + η)); θ = D(x − b); b ← b − (x − θ).
                    Zip::from(&mut v)
                        .and(&theta)
                        .and(&dual)
                        .for_each(|v, &t, &d| *v = t + d);
                    projection.run(v.view(), &mut ybar, &mut b, &mut x, false, false);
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

/// GAP's projection step, fused into one pass over the image in row bands (in parallel):
/// `b = Φθ`; accelerated: `ȳ ← ȳ + (y − b)` and the target is `ȳ`, else `y`; `e = (target − b) ⊘ R`;
/// `x = θ + λ S_t ⊙ e` for every sub-frame; optionally `Σ (y − Φx)²`, from `Φx = b + λ R ⊙ e` (which
/// needs [`Projection::with_gram`], and costs no second pass over the mask). Shared by GAP-TV, plug-and-play GAP
/// and ADMM (whose step is the plain one from `θ + b`). Each pixel's arithmetic is that of the unfused
/// loops, in the same order; the bands are fixed by the image width alone, so the result (and the summed
/// residual) is the same for any number of threads.
pub(crate) struct Projection<'a> {
    mask: ArrayView3<'a, f32>,
    y: ArrayView2<'a, f32>,
    inv_r: ArrayView2<'a, f32>,
    gram: Option<ArrayView2<'a, f32>>,
    step: f32,
    rows: usize,
    partial: Vec<f64>,
}

/// Pixels per band of [`Projection`] (a band is whole rows, at least one).
const BAND_PIXELS: usize = 2048;

impl<'a> Projection<'a> {
    /// The step for `mask` (T, H, W), coded image `y` and `inv_r = 1 ⊘ R`, all in standard layout.
    pub(crate) fn new(
        mask: ArrayView3<'a, f32>,
        y: ArrayView2<'a, f32>,
        inv_r: ArrayView2<'a, f32>,
        step: f32,
    ) -> Self {
        debug_assert!(mask.is_standard_layout() && y.is_standard_layout());
        debug_assert!(inv_r.is_standard_layout());
        let w = mask.shape()[2].max(1);
        Projection {
            mask,
            y,
            inv_r,
            gram: None,
            step,
            rows: (BAND_PIXELS / w).max(1),
            partial: Vec::new(),
        }
    }

    /// The same step, also able to give `Σ (y − Φx)²` (`residual` in [`Projection::run`]): `r = R`, the
    /// diagonal of `ΦΦᵀ` (standard layout).
    pub(crate) fn with_gram(mut self, r: ArrayView2<'a, f32>) -> Self {
        debug_assert!(r.is_standard_layout() && r.dim() == self.y.dim());
        self.gram = Some(r);
        self
    }

    /// Runs the step from `theta` into `x`, with `ybar` (updated when `accelerated`) and `b` as (H, W)
    /// scratch, all in standard layout. Returns `Σ (y − Φx)²` when `residual` is set (which needs
    /// [`Projection::with_gram`]), else 0.
    pub(crate) fn run(
        &mut self,
        theta: ArrayView3<'_, f32>,
        ybar: &mut Array2<f32>,
        b: &mut Array2<f32>,
        x: &mut Array3<f32>,
        accelerated: bool,
        residual: bool,
    ) -> f64 {
        debug_assert!(theta.is_standard_layout() && x.is_standard_layout());
        let (rows, step) = (self.rows, self.step);
        let simd = crate::solve::tv::kernels::simd();
        let gram = match (residual, self.gram) {
            (true, Some(g)) => g,
            (true, None) => panic!("Projection::run: the residual needs with_gram"),
            // Not read: any (H, W) array serves as the bands' `r`.
            (false, _) => self.inv_r,
        };
        x.axis_chunks_iter_mut(Axis(1), rows)
            .into_par_iter()
            .zip(theta.axis_chunks_iter(Axis(1), rows).into_par_iter())
            .zip(self.mask.axis_chunks_iter(Axis(1), rows).into_par_iter())
            .zip(self.y.axis_chunks_iter(Axis(0), rows).into_par_iter())
            .zip(self.inv_r.axis_chunks_iter(Axis(0), rows).into_par_iter())
            .zip(gram.axis_chunks_iter(Axis(0), rows).into_par_iter())
            .zip(ybar.axis_chunks_iter_mut(Axis(0), rows).into_par_iter())
            .zip(b.axis_chunks_iter_mut(Axis(0), rows).into_par_iter())
            .map(|(((((((mut x, th), s), y), ir), r), mut ybar), mut b)| {
                let band = Band {
                    y: y.to_slice().expect("standard layout"),
                    inv_r: ir.to_slice().expect("standard layout"),
                    r: r.to_slice().expect("standard layout"),
                    ybar: ybar.as_slice_mut().expect("standard layout"),
                    b: b.as_slice_mut().expect("standard layout"),
                };
                band.run(simd, x.view_mut(), th, s, step, accelerated, residual)
            })
            .collect_into_vec(&mut self.partial);
        self.partial.iter().sum()
    }
}

/// The first `n` values of sub-frame `t` of a standard-layout band.
fn plane<'v>(a: ArrayView3<'v, f32>, t: usize, n: usize) -> &'v [f32] {
    let s = a
        .index_axis_move(Axis(0), t)
        .to_slice()
        .expect("standard layout");
    &s[..n]
}

/// The (H, W) rows of one band of [`Projection::run`].
struct Band<'b> {
    y: &'b [f32],
    inv_r: &'b [f32],
    /// `R`, read only for the residual.
    r: &'b [f32],
    ybar: &'b mut [f32],
    b: &'b mut [f32],
}

impl Band<'_> {
    #[allow(clippy::too_many_arguments)]
    fn run(
        self,
        simd: bool,
        x: ArrayViewMut3<'_, f32>,
        theta: ArrayView3<'_, f32>,
        mask: ArrayView3<'_, f32>,
        step: f32,
        accelerated: bool,
        residual: bool,
    ) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if simd && crate::cpu::Features::get().avx2_fma {
            // SAFETY: the processor has AVX2 and FMA (checked just above).
            return unsafe { self.run_avx2(x, theta, mask, step, accelerated, residual) };
        }
        let _ = simd;
        self.run_body(x, theta, mask, step, accelerated, residual)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn run_avx2(
        self,
        x: ArrayViewMut3<'_, f32>,
        theta: ArrayView3<'_, f32>,
        mask: ArrayView3<'_, f32>,
        step: f32,
        accelerated: bool,
        residual: bool,
    ) -> f64 {
        self.run_body(x, theta, mask, step, accelerated, residual)
    }

    #[inline(always)]
    fn run_body(
        self,
        mut x: ArrayViewMut3<'_, f32>,
        theta: ArrayView3<'_, f32>,
        mask: ArrayView3<'_, f32>,
        step: f32,
        accelerated: bool,
        residual: bool,
    ) -> f64 {
        let Band {
            y,
            inv_r,
            r,
            ybar,
            b,
        } = self;
        let n = b.len();
        let plane = |a, t| plane(a, t, n);
        let (y, inv_r, ybar) = (&y[..n], &inv_r[..n], &mut ybar[..n]);
        // b = Φθ.
        b.fill(0.0);
        for t in 0..mask.shape()[0] {
            let (s, th) = (plane(mask.view(), t), plane(theta.view(), t));
            for k in 0..n {
                b[k] += s[k] * th[k];
            }
        }
        // e = (target − b) ⊘ R, into b; with the residual, Σ (y − Φx)² with Φx = b + λ R ⊙ e (Φ of the
        // frames S_t ⊙ e is Σ_t S_t² ⊙ e = R ⊙ e).
        let mut sum = 0f64;
        match (accelerated, residual) {
            (true, false) => {
                for k in 0..n {
                    let bv = b[k];
                    ybar[k] += y[k] - bv;
                    b[k] = (ybar[k] - bv) * inv_r[k];
                }
            }
            (false, false) => {
                for k in 0..n {
                    b[k] = (y[k] - b[k]) * inv_r[k];
                }
            }
            (acc, true) => {
                let r = &r[..n];
                for k in 0..n {
                    let bv = b[k];
                    let target = if acc {
                        ybar[k] += y[k] - bv;
                        ybar[k]
                    } else {
                        y[k]
                    };
                    let e = (target - bv) * inv_r[k];
                    b[k] = e;
                    sum += ((y[k] - (bv + step * r[k] * e)) as f64).powi(2);
                }
            }
        }
        // x = θ + λ S ⊙ e.
        for t in 0..mask.shape()[0] {
            let (s, th) = (plane(mask.view(), t), plane(theta.view(), t));
            let xt = x
                .index_axis_mut(Axis(0), t)
                .into_slice()
                .expect("standard layout");
            let xt = &mut xt[..n];
            for k in 0..n {
                xt[k] = th[k] + step * s[k] * b[k];
            }
        }
        sum
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A real-valued mask with never-open pixels (R = 0), of width 37 so that bands end inside rows' tails.
    fn case(t: usize, h: usize, w: usize) -> (CodedExposure, Array2<f32>, Array3<f32>) {
        let hash =
            |k: usize| ((k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40) as f32 / 16_777_216.0;
        let mask = Array3::from_shape_fn((t, h, w), |(f, y, x)| {
            if (y * w + x) % 11 == 3 {
                0.0
            } else {
                let v = hash(f * h * w + y * w + x);
                if v < 0.4 {
                    0.0
                } else {
                    v
                }
            }
        });
        let op = CodedExposure::new(mask).unwrap();
        let y = Array2::from_shape_fn((h, w), |(i, j)| hash(7 + i * w + j) * 2.0);
        let theta = Array3::from_shape_fn((t, h, w), |(f, i, j)| hash(99 + f * h * w + i * w + j));
        (op, y, theta)
    }

    #[test]
    fn projection_residual_is_that_of_the_projected_estimate() {
        let (t, h, w) = (4, 90, 37);
        let (op, y, theta) = case(t, h, w);
        let gram = op.gram_diagonal().to_owned();
        assert!(
            gram.iter().any(|&r| r == 0.0),
            "the case needs never-open pixels"
        );
        let inv_r = gram.mapv(|r| if r == 0.0 { 1.0 } else { 1.0 / r });
        let mask = op.mask().to_owned();
        for (step, accelerated) in [(1.0, false), (0.7, false), (1.0, true), (0.5, true)] {
            let mut proj =
                Projection::new(mask.view(), y.view(), inv_r.view(), step).with_gram(gram.view());
            let mut ybar = y.to_owned();
            let mut b = Array2::zeros((h, w));
            let mut x = Array3::zeros((t, h, w));
            let got = proj.run(theta.view(), &mut ybar, &mut b, &mut x, accelerated, true);
            // The same step without the residual gives bitwise the same x.
            let (mut ybar2, mut b2, mut x2) = (
                y.to_owned(),
                Array2::zeros((h, w)),
                Array3::zeros((t, h, w)),
            );
            assert_eq!(
                proj.run(
                    theta.view(),
                    &mut ybar2,
                    &mut b2,
                    &mut x2,
                    accelerated,
                    false
                ),
                0.0
            );
            assert_eq!(x.mapv(f32::to_bits), x2.mapv(f32::to_bits));
            assert_eq!(ybar.mapv(f32::to_bits), ybar2.mapv(f32::to_bits));
            // Against Σ (y − Φx)² computed from x directly, in f64.
            let phi_x = op.apply(x.view()).unwrap();
            let want: f64 = Zip::from(&y)
                .and(&phi_x)
                .fold(0.0, |a, &yv, &p| a + (yv as f64 - p as f64).powi(2));
            let scale: f64 = y.iter().map(|&v| (v as f64).powi(2)).sum();
            assert!(
                (got - want).abs() <= 1e-9 * scale + 1e-6 * want,
                "step {step}, accelerated {accelerated}: {got} vs {want}"
            );
            // A step below 1 or the accelerated target leaves a residual far above rounding.
            if step < 1.0 || accelerated {
                assert!(
                    want > 1e-4 * scale,
                    "step {step}: the case does not test the residual"
                );
            }
        }
    }
}
