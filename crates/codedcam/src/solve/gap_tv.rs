//! GAP-TV (Yuan, ICIP 2016): generalized alternating projection with a 2D total-variation denoiser per
//! sub-frame, the standard optimisation baseline of video snapshot compressive imaging.
//!
//! With `Φ` the [`CodedExposure`] operator and `R = diag(ΦΦᵀ)` (zeros set to 1):
//!
//! 1. `θ₀ = Φᵀ y`, `ȳ = 0`;
//! 2. repeat: `b = Φθ`; accelerated: `ȳ ← ȳ + (y − b)`, `x = θ + λ_s Φᵀ((ȳ − b) ⊘ R)` (plain:
//!    `x = θ + λ_s Φᵀ((y − b) ⊘ R)`); `θ ← TV(x)` on every sub-frame.
//!
//! The TV weight may decrease geometrically from `tv_weight` to `tv_weight_final` over the iterations
//! (constant when they are equal). Sub-frames are denoised in parallel (rayon); each frame's result does not
//! depend on the others, so the output is bitwise identical for any number of threads.

use crate::sensing::CodedExposure;
use crate::solve::tv::{denoise_chambolle, denoise_clipping, TvScratch};
use crate::video::{check_finite, Video};
use crate::{Error, Result};
use ndarray::{Array2, Array3, ArrayView2, ArrayViewMut3, Axis, Zip};
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// Which TV denoiser GAP-TV runs.
///
/// ```
/// assert_eq!(codedcam::solve::TvDenoiser::default(), codedcam::solve::TvDenoiser::Chambolle);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TvDenoiser {
    /// The MATLAB iterative-clipping denoiser ([`denoise_clipping`]).
    Clipping,
    /// Chambolle's algorithm as in scikit-image ([`denoise_chambolle`]).
    #[default]
    Chambolle,
}

/// Parameters of [`reconstruct`].
///
/// ```
/// let p = codedcam::solve::GapTvParams::default();
/// assert_eq!((p.step, p.accelerated), (1.0, true));
/// assert!(p.validate().is_ok());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct GapTvParams {
    /// The step `λ_s` of the projection.
    pub step: f32,
    /// Use the accelerated update (the accumulated residual `ȳ`).
    pub accelerated: bool,
    /// Outer iterations.
    pub iterations: usize,
    /// TV weight of the first iteration (for data in `[0, 1]`).
    pub tv_weight: f32,
    /// TV weight of the last iteration; the weight decreases geometrically in between (set it equal to
    /// `tv_weight` for a constant weight).
    pub tv_weight_final: f32,
    /// Iterations of the TV denoiser per outer iteration.
    pub tv_iterations: usize,
    /// The TV denoiser.
    pub denoiser: TvDenoiser,
    /// Carry the denoiser's dual variables over from one outer iteration to the next (the references reset
    /// them on every call).
    pub tv_warm_start: bool,
    /// Worker threads: `None` runs on the current rayon pool, `Some(n)` builds a pool of `n` threads.
    pub threads: Option<usize>,
}

impl Default for GapTvParams {
    /// The best setting found on the shared SCI benchmark (all 40 frames: drop 34.53 dB, runner 29.51 dB; the
    /// first coded image, the published figures' protocol: drop 35.08 dB, runner 29.92 dB): 50 iterations,
    /// Chambolle TV with weight 0.4 decreasing geometrically to 0.2, 5 TV iterations, `λ_s = 1`, accelerated.
    /// (The MATLAB setting, clipping TV with weight 0.07 and 100 iterations, gives 33.90 / 28.65 dB.)
    fn default() -> Self {
        GapTvParams {
            step: 1.0,
            accelerated: true,
            iterations: 50,
            tv_weight: 0.4,
            tv_weight_final: 0.2,
            tv_iterations: 5,
            denoiser: TvDenoiser::Chambolle,
            tv_warm_start: false,
            threads: None,
        }
    }
}

/// [`GapTvParams`] after validation.
///
/// ```
/// let v = codedcam::solve::GapTvParams::default().validate().unwrap();
/// assert_eq!(v.params().iterations, 50);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ValidGapTvParams(GapTvParams);

impl ValidGapTvParams {
    /// The validated parameters.
    ///
    /// ```
    /// let v = codedcam::solve::GapTvParams::default().validate().unwrap();
    /// assert!(v.params().accelerated);
    /// ```
    pub fn params(&self) -> &GapTvParams {
        &self.0
    }
}

impl GapTvParams {
    /// Checks every setting.
    ///
    /// ```
    /// let p = codedcam::solve::GapTvParams { iterations: 0, ..Default::default() };
    /// assert!(p.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<ValidGapTvParams> {
        if !(self.step.is_finite() && self.step > 0.0 && self.step <= 2.0) {
            return Err(Error::param(
                "lambda",
                format!("the step must lie in (0, 2], got {}", self.step),
            ));
        }
        if self.iterations == 0 {
            return Err(Error::param("iterations", "must be at least 1"));
        }
        for (name, v) in [
            ("tvweight", self.tv_weight),
            ("tvweight_final", self.tv_weight_final),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::param(
                    name,
                    format!("must be finite and non-negative, got {v}"),
                ));
            }
        }
        if (self.tv_weight == 0.0) != (self.tv_weight_final == 0.0) {
            return Err(Error::param(
                "tvweight_final",
                "a geometric schedule needs both weights positive (or both zero)",
            ));
        }
        if self.tv_iterations == 0 {
            return Err(Error::param("tviter", "must be at least 1"));
        }
        if self.threads == Some(0) {
            return Err(Error::param("threads", "must be at least 1 (or unset)"));
        }
        Ok(ValidGapTvParams(self.clone()))
    }

    /// The TV weight at iteration `i` (0-based) of `iterations`.
    ///
    /// ```
    /// let p = codedcam::solve::GapTvParams { iterations: 3, tv_weight: 0.4, tv_weight_final: 0.1,
    ///     ..Default::default() };
    /// assert!((p.weight_at(0) - 0.4).abs() < 1e-6);
    /// assert!((p.weight_at(1) - 0.2).abs() < 1e-6);
    /// assert!((p.weight_at(2) - 0.1).abs() < 1e-6);
    /// ```
    pub fn weight_at(&self, i: usize) -> f32 {
        if self.iterations <= 1 || self.tv_weight == 0.0 {
            return self.tv_weight;
        }
        let r = (self.tv_weight_final as f64 / self.tv_weight as f64)
            .powf(i as f64 / (self.iterations - 1) as f64);
        (self.tv_weight as f64 * r) as f32
    }
}

/// One iteration's report to the observer.
///
/// ```
/// let r = codedcam::solve::IterationReport { iteration: 1, iterations: 10, residual: 0.5, tv_weight: 0.1 };
/// assert!(r.iteration <= r.iterations);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationReport {
    /// Iterations done (1-based).
    pub iteration: usize,
    /// Iterations in all.
    pub iterations: usize,
    /// `‖y − Φx‖ / ‖y‖` for the projected estimate `x` of this iteration (before the denoiser).
    pub residual: f64,
    /// The TV weight used in this iteration.
    pub tv_weight: f32,
}

/// What [`reconstruct`] did.
///
/// ```
/// let i = codedcam::solve::GapTvInfo { iterations: 3, residual: 0.1, elapsed: std::time::Duration::ZERO };
/// assert_eq!(i.iterations, 3);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct GapTvInfo {
    /// Iterations run.
    pub iterations: usize,
    /// Final relative data residual `‖y − Φθ‖ / ‖y‖` of the returned estimate.
    pub residual: f64,
    /// Wall-clock time.
    pub elapsed: Duration,
}

/// GAP-TV reconstruction of a video from the coded image `coded` through `op`.
///
/// ```
/// use codedcam::sensing::CodedExposure;
/// use codedcam::solve::{gap_tv, GapTvParams};
/// let mask = ndarray::Array3::from_shape_fn((4, 16, 16), |(t, y, x)| ((x + 2 * y + t) % 4 == 0) as u8);
/// let op = CodedExposure::from_binary(&mask).unwrap();
/// let truth = ndarray::Array3::from_elem((4, 16, 16), 0.5f32);
/// let coded = op.apply(truth.view()).unwrap();
/// let p = GapTvParams { iterations: 20, ..Default::default() };
/// let (x, info) = gap_tv::reconstruct(&op, coded.view(), &p, None).unwrap();
/// assert!(x.iter().all(|v| (v - 0.5).abs() < 0.05));
/// assert!(info.residual < 0.05);
/// ```
pub fn reconstruct(
    op: &CodedExposure,
    coded: ArrayView2<'_, f32>,
    params: &GapTvParams,
    observer: Option<&(dyn Fn(IterationReport) + Sync)>,
) -> Result<(Video, GapTvInfo)> {
    let mut out = Array3::zeros(op.mask().raw_dim());
    let info = reconstruct_into(op, coded, params, observer, out.view_mut())?;
    Ok((out, info))
}

/// [`reconstruct`] into a caller-provided `(T, H, W)` buffer (overwritten; the iterations run in it when it
/// is in standard layout, so after an error its contents are unspecified).
///
/// ```
/// use codedcam::sensing::CodedExposure;
/// use codedcam::solve::{gap_tv, GapTvParams};
/// let op = CodedExposure::from_binary(&ndarray::Array3::ones((2, 4, 4))).unwrap();
/// let mut out = ndarray::Array3::zeros((2, 4, 5));
/// let coded = ndarray::Array2::zeros((4, 4));
/// assert!(gap_tv::reconstruct_into(&op, coded.view(), &GapTvParams::default(), None, out.view_mut()).is_err());
/// ```
pub fn reconstruct_into(
    op: &CodedExposure,
    coded: ArrayView2<'_, f32>,
    params: &GapTvParams,
    observer: Option<&(dyn Fn(IterationReport) + Sync)>,
    mut out: ArrayViewMut3<'_, f32>,
) -> Result<GapTvInfo> {
    let start = Instant::now();
    let params = params.validate()?;
    let p = params.params();
    let (h, w) = op.image_dim();
    if coded.dim() != (h, w) {
        return Err(Error::shape(
            "coded image vs mask (H, W)",
            &[h, w],
            coded.shape(),
        ));
    }
    if out.shape() != op.mask().shape() {
        return Err(Error::shape(
            "output video vs mask",
            op.mask().shape(),
            out.shape(),
        ));
    }
    check_finite("coded image", coded)?;
    let run = || -> Result<GapTvInfo> { gap_loop(op, coded, p, observer, &mut out, start) };
    crate::parallel::with_threads(p.threads, run)?
}

fn gap_loop(
    op: &CodedExposure,
    y: ArrayView2<'_, f32>,
    p: &GapTvParams,
    observer: Option<&(dyn Fn(IterationReport) + Sync)>,
    out: &mut ArrayViewMut3<'_, f32>,
    start: Instant,
) -> Result<GapTvInfo> {
    let mask = op.mask();
    let mask = mask.as_standard_layout();
    let y = y.as_standard_layout();
    let t = mask.shape()[0];
    let (h, w) = op.image_dim();
    let gram = op.gram_diagonal();
    let gram = gram.as_standard_layout();
    let inv_r: Array2<f32> = gram.mapv(|r| if r == 0.0 { 1.0 } else { 1.0 / r });
    let ynorm = y
        .iter()
        .map(|&v| (v as f64) * (v as f64))
        .sum::<f64>()
        .sqrt()
        .max(1e-30);
    // θ₀ = Φᵀ y. Every buffer is allocated here, once; the iterations allocate nothing.
    // θ lives in `out` itself when it is in standard layout (no copy at the end), else in a buffer of its
    // own.
    let mut own = None;
    let mut theta = if out.is_standard_layout() {
        out.view_mut()
    } else {
        own.insert(Array3::<f32>::zeros((t, h, w))).view_mut()
    };
    op.adjoint_into(y.view(), theta.view_mut())?;
    let mut x = Array3::<f32>::zeros((t, h, w));
    let mut b = Array2::<f32>::zeros((h, w));
    let mut ybar = Array2::<f32>::zeros((h, w));
    let mut projection =
        crate::solve::pnp::Projection::new(mask.view(), y.view(), inv_r.view(), p.step)
            .with_gram(gram.view());
    // The denoiser's scratch: one per sub-frame when its duals carry over between iterations, else one per
    // worker thread (the duals start from zero at every call, so any scratch gives the same frame; fewer
    // buffers to fault in and to keep in cache).
    let scratches = if p.tv_warm_start {
        t
    } else {
        rayon::current_num_threads().clamp(1, t.max(1))
    };
    let scratch: Vec<std::sync::Mutex<TvScratch>> = (0..scratches)
        .map(|_| {
            let mut s = TvScratch::new(h, w);
            s.set_warm_start(p.tv_warm_start);
            std::sync::Mutex::new(s)
        })
        .collect();
    let scratch_for = |frame: usize| {
        let i = if p.tv_warm_start {
            frame
        } else {
            rayon::current_thread_index().unwrap_or(0) % scratches
        };
        // A worker runs one denoising at a time (the denoisers start no parallel work), so the lock is
        // never contended; a poisoned lock only means another frame's denoising panicked.
        scratch[i].lock().unwrap_or_else(|e| e.into_inner())
    };
    for it in 0..p.iterations {
        // b = Φθ, ȳ and e, x = θ + λ Φᵀ e in one pass; with an observer, also ‖y − Φx‖² of the projected
        // estimate (reported before the denoiser).
        let r2 = projection.run(
            theta.view(),
            &mut ybar,
            &mut b,
            &mut x,
            p.accelerated,
            observer.is_some(),
        );
        // θ ← TV(x), per sub-frame, in parallel.
        let weight = p.weight_at(it);
        let tv_iter = p.tv_iterations;
        let denoiser = p.denoiser;
        x.axis_iter(Axis(0))
            .into_par_iter()
            .zip(theta.axis_iter_mut(Axis(0)).into_par_iter())
            .enumerate()
            .try_for_each(|(k, (xf, tf))| {
                let s = &mut *scratch_for(k);
                match denoiser {
                    TvDenoiser::Clipping => denoise_clipping(xf, weight, tv_iter, tf, s),
                    TvDenoiser::Chambolle => denoise_chambolle(xf, weight, tv_iter, tf, s),
                }
            })?;
        if let Some(obs) = observer {
            obs(IterationReport {
                iteration: it + 1,
                iterations: p.iterations,
                residual: r2.sqrt() / ynorm,
                tv_weight: weight,
            });
        }
    }
    op.apply_into(theta.view(), b.view_mut())?;
    let r: f64 = Zip::from(&y)
        .and(&b)
        .fold(0f64, |a, &yv, &bv| a + ((yv - bv) as f64).powi(2));
    // (The view of θ ends here; `own` holds it when `out` could not.)
    if let Some(theta) = own {
        out.assign(&theta);
    }
    Ok(GapTvInfo {
        iterations: p.iterations,
        residual: r.sqrt() / ynorm,
        elapsed: start.elapsed(),
    })
}
