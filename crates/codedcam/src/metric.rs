//! Image-quality metrics: PSNR, SSIM (Wang et al. 2004) and the paper's normalised RMSE.
//!
//! The conventions are those of the snapshot-compressive-imaging literature (e.g. the PnP-SCI and DeSCI papers'
//! benchmark code: Yuan et al. CVPR 2020, Liu et al. TPAMI 2019):
//!
//! * **PSNR** with peak 1 on `[0, 1]` data, computed per frame, `PSNR_t = 10·log10(1 / MSE_t)`, and averaged over
//!   the frames. The whole-volume PSNR `10·log10(1 / mean_t MSE_t)` is reported too; by Jensen's inequality it is
//!   never higher than the mean per-frame PSNR. Identical frames have `MSE = 0` and an infinite PSNR
//!   (`f64::INFINITY`); see [`EvalReport`] for how that is serialised.
//! * **SSIM** of Wang, Bovik, Sheikh and Simoncelli (IEEE TIP 2004): an 11×11 Gaussian window with σ = 1.5
//!   normalised to sum 1, `K1 = 0.01`, `K2 = 0.03`, data range `L = 1`, weighted *population* statistics
//!   (`σ_x² = w*x² − μ_x²`), and the mean of the SSIM map over the 'valid' `(H − 10) × (W − 10)` region, per frame,
//!   then averaged over the frames. This is exactly scikit-image's
//!   `structural_similarity(a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1)`:
//!   scikit-image filters the whole image with `scipy.ndimage.gaussian_filter(truncate=3.5)` (an 11-tap window)
//!   in 'reflect' mode and then crops `(11 − 1) / 2 = 5` pixels from every border before averaging, so every
//!   averaged value is computed from in-image pixels only and equals the 'valid' correlation used here. The
//!   test-suite checks agreement with scikit-image (run in float64) on synthetic and real frames.
//! * **RMSE** as in the paper, `RMSE(y − ŷ) / (ŷ_max − ŷ_min)`. The normaliser is read as the range of the
//!   **ground truth**: that is the standard normalised RMSE, it makes the measure a fixed multiple of the error's
//!   RMS for a given scene (so two reconstructions of one scene are compared on the same scale), and an estimate
//!   cannot improve its score by stretching its own range. The paper's `y` is the whole space-time volume, so the
//!   range is taken over the whole ground-truth video; see [`rmse`].
//!
//! All metrics are computed in `f64` from `f32` inputs. The inputs are used as given: the library's
//! reconstructions clip to `[0, 1]` themselves, and nothing is clipped or cropped here. NaN or infinite inputs,
//! shape mismatches and empty arrays are errors; results do not depend on the number of rayon threads (each frame
//! is computed sequentially and frames are reduced in order).
//!
//! ```
//! use codedcam::metric::evaluate;
//! use ndarray::Array3;
//!
//! let truth = Array3::from_shape_fn((2, 16, 16), |(t, y, x)| ((t + y * x) % 7) as f32 / 6.0);
//! let est = truth.mapv(|v| (v * 0.9 + 0.05).clamp(0.0, 1.0));
//! let report = evaluate(truth.view(), est.view()).unwrap();
//! assert_eq!(report.per_frame.len(), 2);
//! assert!(report.psnr > 20.0 && report.ssim > 0.9 && report.rmse < 0.1);
//! assert!(report.psnr_volume <= report.psnr);
//! ```

use crate::video::check_finite;
use crate::{Error, Result};
use ndarray::{Array2, ArrayView, ArrayView2, ArrayView3, Axis, Dimension};
use rayon::prelude::*;
use serde::{Serialize, Serializer};

/// Side of the square SSIM window, in pixels (Wang et al. 2004).
///
/// ```
/// assert_eq!(codedcam::metric::SSIM_WINDOW, 11);
/// ```
pub const SSIM_WINDOW: usize = 11;

/// Standard deviation of the Gaussian SSIM window, in pixels.
///
/// ```
/// assert_eq!(codedcam::metric::SSIM_SIGMA, 1.5);
/// ```
pub const SSIM_SIGMA: f64 = 1.5;

/// SSIM stabilising constant `K1` (`C1 = (K1·L)²`).
///
/// ```
/// assert_eq!(codedcam::metric::SSIM_K1, 0.01);
/// ```
pub const SSIM_K1: f64 = 0.01;

/// SSIM stabilising constant `K2` (`C2 = (K2·L)²`).
///
/// ```
/// assert_eq!(codedcam::metric::SSIM_K2, 0.03);
/// ```
pub const SSIM_K2: f64 = 0.03;

const RADIUS: usize = SSIM_WINDOW / 2;
const C1: f64 = SSIM_K1 * SSIM_K1; // data range L = 1
const C2: f64 = SSIM_K2 * SSIM_K2;

// ---------------------------------------------------------------------------------------------------------------
// Input checks
// ---------------------------------------------------------------------------------------------------------------

/// Checks that `truth` and `est` have one shape, are non-empty and hold only finite values.
fn check_pair<D: Dimension>(
    truth: &ArrayView<'_, f32, D>,
    est: &ArrayView<'_, f32, D>,
) -> Result<()> {
    if truth.shape() != est.shape() {
        return Err(Error::shape(
            "estimate vs ground truth",
            truth.shape(),
            est.shape(),
        ));
    }
    if truth.is_empty() {
        return Err(Error::shape(
            "ground truth",
            "a non-empty array",
            truth.shape(),
        ));
    }
    check_finite("ground truth", truth.view())?;
    check_finite("estimate", est.view())?;
    Ok(())
}

fn check_ssim_size(h: usize, w: usize) -> Result<()> {
    if h < SSIM_WINDOW || w < SSIM_WINDOW {
        return Err(Error::shape(
            "frame for SSIM",
            format!("at least ({SSIM_WINDOW}, {SSIM_WINDOW}) pixels, the size of the SSIM window"),
            &[h, w],
        ));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------------------------
// MSE and PSNR
// ---------------------------------------------------------------------------------------------------------------

/// Mean squared error of two same-shaped frames, in f64 (unchecked).
fn mse_unchecked(truth: ArrayView2<'_, f32>, est: ArrayView2<'_, f32>) -> f64 {
    let mut sum = 0.0f64;
    for (rt, re) in truth.rows().into_iter().zip(est.rows()) {
        let mut row = 0.0f64;
        for (&a, &b) in rt.iter().zip(re.iter()) {
            let d = a as f64 - b as f64;
            row += d * d;
        }
        sum += row;
    }
    sum / truth.len() as f64
}

/// PSNR in dB for peak 1 from an MSE; `+inf` when the MSE is zero.
fn psnr_from_mse(mse: f64) -> f64 {
    if mse == 0.0 {
        f64::INFINITY
    } else {
        -10.0 * mse.log10()
    }
}

/// Mean squared error `mean((truth − est)²)` of two frames, computed in f64.
///
/// Errors when the shapes differ, the frames are empty, or either holds NaN or infinity.
///
/// ```
/// use ndarray::array;
/// let a = array![[0.0f32, 1.0], [0.5, 0.5]];
/// let b = array![[0.0f32, 0.0], [0.5, 1.0]];
/// assert_eq!(codedcam::metric::mse_frame(a.view(), b.view()).unwrap(), 0.3125);
/// ```
pub fn mse_frame(truth: ArrayView2<'_, f32>, est: ArrayView2<'_, f32>) -> Result<f64> {
    check_pair(&truth, &est)?;
    Ok(mse_unchecked(truth, est))
}

/// PSNR of one frame in dB with peak 1: `10·log10(1 / MSE)`, computed in f64.
///
/// Identical frames give `f64::INFINITY`. Errors when the shapes differ, the frames are empty, or either holds
/// NaN or infinity.
///
/// ```
/// use ndarray::Array2;
/// let truth = Array2::<f32>::from_elem((4, 4), 0.5);
/// let est = truth.mapv(|v| v + 0.1);
/// let p = codedcam::metric::psnr_frame(truth.view(), est.view()).unwrap();
/// assert!((p - 20.0).abs() < 1e-5);
/// assert_eq!(codedcam::metric::psnr_frame(truth.view(), truth.view()).unwrap(), f64::INFINITY);
/// ```
pub fn psnr_frame(truth: ArrayView2<'_, f32>, est: ArrayView2<'_, f32>) -> Result<f64> {
    Ok(psnr_from_mse(mse_frame(truth, est)?))
}

/// PSNR of a video, per frame and overall (see [`psnr`]).
///
/// ```
/// use ndarray::Array3;
/// let v = Array3::<f32>::from_elem((3, 4, 4), 0.25);
/// let r = codedcam::metric::psnr(v.view(), v.mapv(|x| x + 0.01).view()).unwrap();
/// assert_eq!(r.per_frame.len(), 3);
/// assert!((r.mean - 40.0).abs() < 1e-3 && (r.volume - 40.0).abs() < 1e-3);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PsnrReport {
    /// PSNR of each frame in dB (peak 1); `+inf` for identical frames.
    #[serde(serialize_with = "finite_vec_or_null")]
    pub per_frame: Vec<f64>,
    /// Mean of the per-frame PSNRs (the headline number of the SCI literature); `+inf` if any frame is exact.
    #[serde(serialize_with = "finite_or_null")]
    pub mean: f64,
    /// Whole-volume PSNR `10·log10(1 / mean_t MSE_t)`; never above [`PsnrReport::mean`].
    #[serde(serialize_with = "finite_or_null")]
    pub volume: f64,
}

/// PSNR (peak 1) of an estimated video against the ground truth, both `(T, H, W)`.
///
/// Returns the per-frame values, their mean, and the whole-volume PSNR `10·log10(1 / mean MSE)`. Errors on shape
/// mismatch, empty input, or NaN / infinite values.
///
/// ```
/// use ndarray::Array3;
/// let truth = Array3::<f32>::zeros((2, 3, 3));
/// let mut est = truth.clone();
/// est[[1, 0, 0]] = 0.3; // only frame 1 differs
/// let r = codedcam::metric::psnr(truth.view(), est.view()).unwrap();
/// assert_eq!(r.per_frame[0], f64::INFINITY);
/// assert!(r.volume.is_finite());
/// ```
pub fn psnr(truth: ArrayView3<'_, f32>, est: ArrayView3<'_, f32>) -> Result<PsnrReport> {
    check_pair(&truth, &est)?;
    let mses = per_frame_mse(truth, est);
    Ok(psnr_report(&mses))
}

fn per_frame_mse(truth: ArrayView3<'_, f32>, est: ArrayView3<'_, f32>) -> Vec<f64> {
    (0..truth.len_of(Axis(0)))
        .into_par_iter()
        .map(|t| mse_unchecked(truth.index_axis(Axis(0), t), est.index_axis(Axis(0), t)))
        .collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn psnr_report(mses: &[f64]) -> PsnrReport {
    let per_frame: Vec<f64> = mses.iter().map(|&m| psnr_from_mse(m)).collect();
    PsnrReport {
        mean: mean(&per_frame),
        volume: psnr_from_mse(mean(mses)),
        per_frame,
    }
}

// ---------------------------------------------------------------------------------------------------------------
// SSIM
// ---------------------------------------------------------------------------------------------------------------

/// The one-dimensional SSIM window: 11 Gaussian taps, σ = 1.5, summing to 1.
///
/// The 2-D window is its outer product with itself (separable), which equals MATLAB's
/// `fspecial('gaussian', 11, 1.5)` and scipy's `gaussian_filter(sigma=1.5, truncate=3.5)`.
///
/// ```
/// let w = codedcam::metric::ssim_window();
/// assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-15);
/// assert_eq!(w[0], w[10]);
/// assert!(w[5] > w[4]);
/// ```
pub fn ssim_window() -> [f64; SSIM_WINDOW] {
    let mut w = [0.0f64; SSIM_WINDOW];
    let s2 = SSIM_SIGMA * SSIM_SIGMA;
    for (k, wk) in w.iter_mut().enumerate() {
        let x = k as f64 - RADIUS as f64;
        *wk = (-0.5 / s2 * x * x).exp();
    }
    let sum: f64 = w.iter().sum();
    for wk in &mut w {
        *wk /= sum;
    }
    w
}

/// Number of filtered channels: x, y, x², y², xy.
const NCH: usize = 5;

/// Reusable buffers for one frame's SSIM (allocated once per frame size and worker, not in the hot loops).
struct SsimScratch {
    w: [f64; SSIM_WINDOW],
    width: usize,
    out_width: usize,
    /// The five channels of the current input row, `NCH × width`.
    rows: Vec<f64>,
    /// Horizontally filtered rows, a ring of `SSIM_WINDOW` rows per channel: `(NCH × SSIM_WINDOW) × out_width`.
    ring: Vec<f64>,
    /// Vertically filtered output row per channel, `NCH × out_width`.
    acc: Vec<f64>,
    /// One row of the SSIM map, `out_width`.
    map_row: Vec<f64>,
}

impl SsimScratch {
    fn new(width: usize) -> Self {
        let out_width = width + 1 - SSIM_WINDOW;
        SsimScratch {
            w: ssim_window(),
            width,
            out_width,
            rows: vec![0.0; NCH * width],
            ring: vec![0.0; NCH * SSIM_WINDOW * out_width],
            acc: vec![0.0; NCH * out_width],
            map_row: vec![0.0; out_width],
        }
    }

    /// Computes the valid SSIM map of one frame row by row, handing each finished map row to `emit(i, row)`.
    /// The frame must be at least `SSIM_WINDOW` in both directions and `width` wide (checked by callers).
    fn run(
        &mut self,
        truth: ArrayView2<'_, f32>,
        est: ArrayView2<'_, f32>,
        mut emit: impl FnMut(usize, &[f64]),
    ) {
        let (h, width) = truth.dim();
        debug_assert_eq!(width, self.width);
        let (ow, w) = (self.out_width, self.w);
        for y in 0..h {
            // The five channels of input row y, in f64.
            {
                let (xs, rest) = self.rows.split_at_mut(width);
                let (ys, rest) = rest.split_at_mut(width);
                let (xx, rest) = rest.split_at_mut(width);
                let (yy, xy) = rest.split_at_mut(width);
                for (j, (&a, &b)) in truth.row(y).iter().zip(est.row(y).iter()).enumerate() {
                    let (a, b) = (a as f64, b as f64);
                    xs[j] = a;
                    ys[j] = b;
                    xx[j] = a * a;
                    yy[j] = b * b;
                    xy[j] = a * b;
                }
            }
            // Horizontal pass into ring slot y mod 11.
            let slot = y % SSIM_WINDOW;
            for c in 0..NCH {
                let src = &self.rows[c * width..(c + 1) * width];
                let start = (c * SSIM_WINDOW + slot) * ow;
                correlate_symmetric(&w, src, &mut self.ring[start..start + ow]);
            }
            if y + 1 < SSIM_WINDOW {
                continue;
            }
            // Vertical pass: output row i uses input rows i..=i+10, i.e. ring slots (i + k) mod 11.
            let i = y + 1 - SSIM_WINDOW;
            for c in 0..NCH {
                let base = c * SSIM_WINDOW;
                let slot_of = |k: usize| (base + (i + k) % SSIM_WINDOW) * ow;
                let acc = &mut self.acc[c * ow..(c + 1) * ow];
                let mid = &self.ring[slot_of(RADIUS)..slot_of(RADIUS) + ow];
                for (o, &m) in acc.iter_mut().zip(mid) {
                    *o = w[RADIUS] * m;
                }
                for (k, &wk) in w.iter().enumerate().take(RADIUS) {
                    let lo = &self.ring[slot_of(k)..slot_of(k) + ow];
                    let hi =
                        &self.ring[slot_of(SSIM_WINDOW - 1 - k)..slot_of(SSIM_WINDOW - 1 - k) + ow];
                    for ((o, &l), &u) in acc.iter_mut().zip(lo).zip(hi) {
                        *o += wk * (l + u);
                    }
                }
            }
            // The SSIM map for this output row.
            let (mx, rest) = self.acc.split_at(ow);
            let (my, rest) = rest.split_at(ow);
            let (sxx, rest) = rest.split_at(ow);
            let (syy, sxy) = rest.split_at(ow);
            for j in 0..ow {
                let (ux, uy) = (mx[j], my[j]);
                let vx = sxx[j] - ux * ux;
                let vy = syy[j] - uy * uy;
                let vxy = sxy[j] - ux * uy;
                let num = (2.0 * ux * uy + C1) * (2.0 * vxy + C2);
                let den = (ux * ux + uy * uy + C1) * (vx + vy + C2);
                self.map_row[j] = num / den;
            }
            emit(i, &self.map_row);
        }
    }
}

/// `out[j] = Σ_k w[k]·src[j + k]` for a symmetric 11-tap `w`, folded so each pair of taps costs one multiply.
#[inline]
fn correlate_symmetric(w: &[f64; SSIM_WINDOW], src: &[f64], out: &mut [f64]) {
    let n = out.len();
    for (o, &m) in out.iter_mut().zip(&src[RADIUS..RADIUS + n]) {
        *o = w[RADIUS] * m;
    }
    for k in 0..RADIUS {
        let wk = w[k];
        let lo = &src[k..k + n];
        let hi = &src[SSIM_WINDOW - 1 - k..SSIM_WINDOW - 1 - k + n];
        for ((o, &l), &u) in out.iter_mut().zip(lo).zip(hi) {
            *o += wk * (l + u);
        }
    }
}

/// Mean SSIM of one frame (checked sizes), summing each map row then the row sums in order.
fn ssim_unchecked(
    scratch: &mut SsimScratch,
    truth: ArrayView2<'_, f32>,
    est: ArrayView2<'_, f32>,
) -> f64 {
    let mut total = 0.0f64;
    let mut count = 0usize;
    scratch.run(truth, est, |_, row| {
        total += row.iter().sum::<f64>();
        count += row.len();
    });
    total / count as f64
}

/// SSIM of one frame (Wang et al. 2004; see the [module docs](self) for the exact definition).
///
/// Errors when the shapes differ, a frame is smaller than 11×11 (the SSIM window), or either holds NaN or
/// infinity.
///
/// ```
/// use ndarray::Array2;
/// let a = Array2::from_shape_fn((16, 20), |(y, x)| ((x * 3 + y) % 5) as f32 / 4.0);
/// let s = codedcam::metric::ssim_frame(a.view(), a.view()).unwrap();
/// assert!((s - 1.0).abs() < 1e-12);
/// let b = a.mapv(|v| 1.0 - v);
/// assert!(codedcam::metric::ssim_frame(a.view(), b.view()).unwrap() < 0.0);
/// assert!(codedcam::metric::ssim_frame(a.slice(ndarray::s![..10, ..]), b.slice(ndarray::s![..10, ..])).is_err());
/// ```
pub fn ssim_frame(truth: ArrayView2<'_, f32>, est: ArrayView2<'_, f32>) -> Result<f64> {
    check_pair(&truth, &est)?;
    let (h, w) = truth.dim();
    check_ssim_size(h, w)?;
    Ok(ssim_unchecked(&mut SsimScratch::new(w), truth, est))
}

/// The SSIM map of one frame over the 'valid' region: shape `(H − 10, W − 10)`, element `(i, j)` being the SSIM
/// of the 11×11 windows whose top-left corner is `(i, j)`. Its mean is [`ssim_frame`].
///
/// ```
/// use ndarray::Array2;
/// let a = Array2::from_shape_fn((12, 15), |(y, x)| ((x + 2 * y) % 4) as f32 / 3.0);
/// let b = a.mapv(|v| 0.8 * v + 0.1);
/// let map = codedcam::metric::ssim_map(a.view(), b.view()).unwrap();
/// assert_eq!(map.dim(), (2, 5));
/// let s = codedcam::metric::ssim_frame(a.view(), b.view()).unwrap();
/// assert!((map.mean().unwrap() - s).abs() < 1e-12);
/// ```
pub fn ssim_map(truth: ArrayView2<'_, f32>, est: ArrayView2<'_, f32>) -> Result<Array2<f64>> {
    check_pair(&truth, &est)?;
    let (h, w) = truth.dim();
    check_ssim_size(h, w)?;
    let mut map = Array2::<f64>::zeros((h + 1 - SSIM_WINDOW, w + 1 - SSIM_WINDOW));
    SsimScratch::new(w).run(truth, est, |i, row| {
        for (m, &v) in map.row_mut(i).iter_mut().zip(row) {
            *m = v;
        }
    });
    Ok(map)
}

/// SSIM of a video, per frame and averaged (see [`ssim`]).
///
/// ```
/// use ndarray::Array3;
/// let v = Array3::from_shape_fn((2, 12, 12), |(t, y, x)| ((t + x * y) % 3) as f32 / 2.0);
/// let r = codedcam::metric::ssim(v.view(), v.view()).unwrap();
/// assert_eq!(r.per_frame.len(), 2);
/// assert!((r.mean - 1.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SsimReport {
    /// Mean SSIM of each frame.
    pub per_frame: Vec<f64>,
    /// Mean of the per-frame values.
    pub mean: f64,
}

/// SSIM (Wang et al. 2004) of an estimated video against the ground truth, both `(T, H, W)`, per frame and
/// averaged over the frames. Frames are processed in parallel.
///
/// Errors on shape mismatch, frames smaller than 11×11, empty input, or NaN / infinite values.
///
/// ```
/// use ndarray::Array3;
/// let truth = Array3::from_shape_fn((3, 16, 16), |(t, y, x)| ((x + y + t) % 4) as f32 / 3.0);
/// let est = truth.mapv(|v| 0.9 * v);
/// let r = codedcam::metric::ssim(truth.view(), est.view()).unwrap();
/// assert!(r.per_frame.iter().all(|&s| s > 0.9 && s < 1.0));
/// assert!(codedcam::metric::ssim(truth.view(), est.slice(ndarray::s![..2, .., ..])).is_err());
/// ```
pub fn ssim(truth: ArrayView3<'_, f32>, est: ArrayView3<'_, f32>) -> Result<SsimReport> {
    check_pair(&truth, &est)?;
    let (_, h, w) = truth.dim();
    check_ssim_size(h, w)?;
    let per_frame = per_frame_ssim(truth, est);
    Ok(SsimReport {
        mean: mean(&per_frame),
        per_frame,
    })
}

fn per_frame_ssim(truth: ArrayView3<'_, f32>, est: ArrayView3<'_, f32>) -> Vec<f64> {
    let w = truth.len_of(Axis(2));
    (0..truth.len_of(Axis(0)))
        .into_par_iter()
        .map_init(
            || SsimScratch::new(w),
            |scratch, t| {
                ssim_unchecked(
                    scratch,
                    truth.index_axis(Axis(0), t),
                    est.index_axis(Axis(0), t),
                )
            },
        )
        .collect()
}

// ---------------------------------------------------------------------------------------------------------------
// Normalised RMSE
// ---------------------------------------------------------------------------------------------------------------

/// Range `max − min` of the ground truth, in f64; an error when it is zero (the normalised RMSE is undefined).
fn truth_range<D: Dimension>(truth: &ArrayView<'_, f32, D>) -> Result<f64> {
    let (lo, hi) = truth
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v as f64), hi.max(v as f64))
        });
    let range = hi - lo;
    if range > 0.0 {
        Ok(range)
    } else {
        Err(Error::Infeasible(format!(
            "the normalised RMSE divides by the ground truth's range (max - min), which is zero here \
             (every value is {lo}); use the PSNR instead"
        )))
    }
}

/// The paper's normalised RMSE of one frame: `sqrt(mean((truth − est)²)) / (truth_max − truth_min)`.
///
/// The normaliser is the ground truth's range (see the [module docs](self) for why). Errors when the shapes
/// differ, the frames are empty or contain NaN / infinity, or the ground truth is constant.
///
/// ```
/// use ndarray::array;
/// let truth = array![[0.0f32, 0.5], [1.0, 0.5]];
/// let est = array![[0.1f32, 0.4], [0.9, 0.6]];
/// let r = codedcam::metric::rmse_frame(truth.view(), est.view()).unwrap();
/// assert!((r - 0.1).abs() < 1e-7);
/// ```
pub fn rmse_frame(truth: ArrayView2<'_, f32>, est: ArrayView2<'_, f32>) -> Result<f64> {
    check_pair(&truth, &est)?;
    let range = truth_range(&truth)?;
    Ok(mse_unchecked(truth, est).sqrt() / range)
}

/// Normalised RMSE of a video, per frame and overall (see [`rmse`]).
///
/// ```
/// use ndarray::Array3;
/// let truth = Array3::from_shape_fn((2, 3, 3), |(t, y, x)| ((t + y + x) % 3) as f32 / 2.0);
/// let r = codedcam::metric::rmse(truth.view(), truth.mapv(|v| v + 0.05).view()).unwrap();
/// assert!((r.volume - 0.05).abs() < 1e-6 && (r.mean - 0.05).abs() < 1e-6);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RmseReport {
    /// `sqrt(MSE_t) / range` for each frame `t`, `range` being the whole ground-truth video's `max − min`.
    pub per_frame: Vec<f64>,
    /// Mean of the per-frame values; never above [`RmseReport::volume`].
    pub mean: f64,
    /// The paper's figure: `sqrt(mean over the whole video of (truth − est)²) / range`.
    pub volume: f64,
}

/// The paper's normalised RMSE, `RMSE(y − ŷ) / (y_max − y_min)`, of an estimated video against the ground truth
/// `y`, both `(T, H, W)`.
///
/// The paper treats the space-time volume as one signal, so the normaliser is the range of the **whole**
/// ground-truth video, and the per-frame values use that same normaliser (so they are comparable across frames,
/// and `volume² = mean_t per_frame[t]²`). [`rmse_frame`] applied to a single frame uses that frame's range, which
/// is the same definition for a one-frame video. Errors on shape mismatch, empty input, NaN / infinite values, or
/// a constant ground truth (zero range).
///
/// ```
/// use ndarray::Array3;
/// let mut truth = Array3::<f32>::zeros((2, 2, 2));
/// truth[[0, 0, 0]] = 0.5; // range 0.5
/// let est = Array3::<f32>::zeros((2, 2, 2));
/// let r = codedcam::metric::rmse(truth.view(), est.view()).unwrap();
/// // frame 0: sqrt(0.25 / 4) / 0.5 = 0.5; frame 1 is exact; volume: sqrt(0.25 / 8) / 0.5
/// assert!((r.per_frame[0] - 0.5).abs() < 1e-12 && r.per_frame[1] == 0.0);
/// assert!((r.volume - (0.25f64 / 8.0).sqrt() / 0.5).abs() < 1e-12);
/// ```
pub fn rmse(truth: ArrayView3<'_, f32>, est: ArrayView3<'_, f32>) -> Result<RmseReport> {
    check_pair(&truth, &est)?;
    let range = truth_range(&truth)?;
    Ok(rmse_report(&per_frame_mse(truth, est), range))
}

fn rmse_report(mses: &[f64], range: f64) -> RmseReport {
    let per_frame: Vec<f64> = mses.iter().map(|&m| m.sqrt() / range).collect();
    RmseReport {
        mean: mean(&per_frame),
        volume: mean(mses).sqrt() / range,
        per_frame,
    }
}

// ---------------------------------------------------------------------------------------------------------------
// The evaluation report
// ---------------------------------------------------------------------------------------------------------------

/// The metrics of one frame in an [`EvalReport`].
///
/// ```
/// let f = codedcam::metric::FrameMetrics { frame: 0, psnr: 30.0, ssim: 0.9, rmse: 0.03 };
/// assert_eq!(f.frame, 0);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameMetrics {
    /// Frame index, from 0.
    pub frame: usize,
    /// PSNR in dB (peak 1); `+inf` (serialised as `null`) when the frame is exact.
    #[serde(serialize_with = "finite_or_null")]
    pub psnr: f64,
    /// SSIM (Wang et al. 2004).
    pub ssim: f64,
    /// Normalised RMSE, normalised by the whole ground-truth video's range (see [`rmse`]).
    pub rmse: f64,
}

/// Everything [`evaluate`] measures, shaped for the command line's JSON output.
///
/// Serialised (with serde) as
/// `{"psnr": .., "ssim": .., "rmse": .., "psnr_volume": .., "rmse_volume": .., "per_frame": [{"frame": 0,
/// "psnr": .., "ssim": .., "rmse": ..}, ..]}`, where `psnr`, `ssim` and `rmse` are the means over the frames.
///
/// **Infinite PSNR.** An exact frame has an infinite PSNR, which JSON cannot represent: it is serialised as
/// `null` (and so are a mean or volume PSNR that are infinite because of it). The Rust fields keep the exact
/// value `f64::INFINITY`; no cap is applied. SSIM and RMSE are always finite for finite inputs.
///
/// ```
/// use ndarray::Array3;
/// let truth = Array3::from_shape_fn((2, 12, 12), |(t, y, x)| ((t + 3 * y + x) % 5) as f32 / 4.0);
/// let mut est = truth.clone();
/// est[[1, 4, 4]] += 0.1;
/// let r = codedcam::metric::evaluate(truth.view(), est.view()).unwrap();
/// assert_eq!(r.per_frame[0].psnr, f64::INFINITY); // frame 0 is exact
/// assert_eq!(r.psnr, f64::INFINITY);
/// assert!(r.psnr_volume.is_finite() && r.per_frame[1].psnr.is_finite());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// Mean per-frame PSNR in dB, peak 1 (the SCI literature's headline figure).
    #[serde(serialize_with = "finite_or_null")]
    pub psnr: f64,
    /// Mean per-frame SSIM.
    pub ssim: f64,
    /// Mean per-frame normalised RMSE.
    pub rmse: f64,
    /// Whole-volume PSNR `10·log10(1 / mean MSE)`; never above `psnr`.
    #[serde(serialize_with = "finite_or_null")]
    pub psnr_volume: f64,
    /// The paper's whole-video normalised RMSE; never below `rmse`.
    pub rmse_volume: f64,
    /// The per-frame values, in frame order.
    pub per_frame: Vec<FrameMetrics>,
}

/// Measures an estimated video against the ground truth, both `(T, H, W)`: PSNR, SSIM and normalised RMSE per
/// frame, their means, and the whole-volume PSNR and RMSE. Frames are processed in parallel.
///
/// Errors on shape mismatch, frames smaller than 11×11 (SSIM's window), empty input, NaN / infinite values, or a
/// constant ground truth (the normalised RMSE is undefined).
///
/// ```
/// use ndarray::Array3;
/// let truth = Array3::from_shape_fn((3, 16, 16), |(t, y, x)| ((t + y * x) % 9) as f32 / 8.0);
/// let est = truth.mapv(|v| (v + 0.02).min(1.0));
/// let r = codedcam::metric::evaluate(truth.view(), est.view()).unwrap();
/// let p = codedcam::metric::psnr(truth.view(), est.view()).unwrap();
/// assert_eq!(r.psnr, p.mean);
/// assert_eq!(r.per_frame.len(), 3);
/// assert!(codedcam::metric::evaluate(truth.view(), est.t()).is_err()); // (16, 16, 3) != (3, 16, 16)
/// ```
pub fn evaluate(truth: ArrayView3<'_, f32>, est: ArrayView3<'_, f32>) -> Result<EvalReport> {
    check_pair(&truth, &est)?;
    let (_, h, w) = truth.dim();
    check_ssim_size(h, w)?;
    let range = truth_range(&truth)?;
    let per: Vec<(f64, f64)> = (0..truth.len_of(Axis(0)))
        .into_par_iter()
        .map_init(
            || SsimScratch::new(w),
            |scratch, t| {
                let (a, b) = (truth.index_axis(Axis(0), t), est.index_axis(Axis(0), t));
                (mse_unchecked(a, b), ssim_unchecked(scratch, a, b))
            },
        )
        .collect();
    let mses: Vec<f64> = per.iter().map(|p| p.0).collect();
    let ssims: Vec<f64> = per.iter().map(|p| p.1).collect();
    let p = psnr_report(&mses);
    let r = rmse_report(&mses, range);
    let per_frame = (0..mses.len())
        .map(|t| FrameMetrics {
            frame: t,
            psnr: p.per_frame[t],
            ssim: ssims[t],
            rmse: r.per_frame[t],
        })
        .collect();
    Ok(EvalReport {
        psnr: p.mean,
        ssim: mean(&ssims),
        rmse: r.mean,
        psnr_volume: p.volume,
        rmse_volume: r.volume,
        per_frame,
    })
}

/// Measures an estimated colour video against the ground truth, both `(T, H, W, 3)`, as [`evaluate`] does a
/// grey one: the per-frame MSE (so PSNR and RMSE) is taken over all three channels together, and the
/// per-frame SSIM is the mean of the three channels' SSIM. The RMSE is normalised by the range of the whole
/// colour truth.
///
/// ```
/// use ndarray::Array4;
/// let truth = Array4::from_shape_fn((2, 16, 16, 3), |(t, y, x, c)| ((t + y * x + c) % 9) as f32 / 8.0);
/// let est = truth.mapv(|v| (v + 0.02).min(1.0));
/// let r = codedcam::metric::evaluate_colour(truth.view(), est.view()).unwrap();
/// assert!(r.psnr > 30.0 && r.ssim < 1.0 && r.per_frame.len() == 2);
/// ```
pub fn evaluate_colour(
    truth: ndarray::ArrayView4<'_, f32>,
    est: ndarray::ArrayView4<'_, f32>,
) -> Result<EvalReport> {
    check_pair(&truth, &est)?;
    let (t, h, w, c) = truth.dim();
    if c != 3 {
        return Err(Error::shape("colour video", "(T, H, W, 3)", truth.shape()));
    }
    check_ssim_size(h, w)?;
    let range = truth_range(&truth)?;
    let per: Vec<(f64, f64)> = (0..t * 3)
        .into_par_iter()
        .map_init(
            || SsimScratch::new(w),
            |scratch, k| {
                let (f, ch) = (k / 3, k % 3);
                let a = truth.index_axis(Axis(0), f);
                let b = est.index_axis(Axis(0), f);
                let (a, b) = (a.index_axis(Axis(2), ch), b.index_axis(Axis(2), ch));
                let (a, b) = (a.to_owned(), b.to_owned());
                (
                    mse_unchecked(a.view(), b.view()),
                    ssim_unchecked(scratch, a.view(), b.view()),
                )
            },
        )
        .collect();
    let mses: Vec<f64> = per
        .chunks(3)
        .map(|p| p.iter().map(|q| q.0).sum::<f64>() / 3.0)
        .collect();
    let ssims: Vec<f64> = per
        .chunks(3)
        .map(|p| p.iter().map(|q| q.1).sum::<f64>() / 3.0)
        .collect();
    let p = psnr_report(&mses);
    let r = rmse_report(&mses, range);
    let per_frame = (0..t)
        .map(|k| FrameMetrics {
            frame: k,
            psnr: p.per_frame[k],
            ssim: ssims[k],
            rmse: r.per_frame[k],
        })
        .collect();
    Ok(EvalReport {
        psnr: p.mean,
        ssim: mean(&ssims),
        rmse: r.mean,
        psnr_volume: p.volume,
        rmse_volume: r.volume,
        per_frame,
    })
}

fn finite_or_null<S: Serializer>(v: &f64, s: S) -> std::result::Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_f64(*v)
    } else {
        s.serialize_none()
    }
}

fn finite_vec_or_null<S: Serializer>(v: &[f64], s: S) -> std::result::Result<S::Ok, S::Error> {
    s.collect_seq(v.iter().map(|&x| x.is_finite().then_some(x)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    /// Direct 2-D 'valid' SSIM, written as plainly as possible, to check the separable ring-buffer version.
    fn ssim_naive(a: &Array2<f32>, b: &Array2<f32>) -> f64 {
        let g = ssim_window();
        let (h, w) = a.dim();
        let mut total = 0.0;
        let mut n = 0;
        for i in 0..=h - SSIM_WINDOW {
            for j in 0..=w - SSIM_WINDOW {
                let (mut mx, mut my, mut xx, mut yy, mut xy) = (0.0, 0.0, 0.0, 0.0, 0.0);
                for u in 0..SSIM_WINDOW {
                    for v in 0..SSIM_WINDOW {
                        let wt = g[u] * g[v];
                        let x = a[[i + u, j + v]] as f64;
                        let y = b[[i + u, j + v]] as f64;
                        mx += wt * x;
                        my += wt * y;
                        xx += wt * x * x;
                        yy += wt * y * y;
                        xy += wt * x * y;
                    }
                }
                let (vx, vy, vxy) = (xx - mx * mx, yy - my * my, xy - mx * my);
                total += ((2.0 * mx * my + C1) * (2.0 * vxy + C2))
                    / ((mx * mx + my * my + C1) * (vx + vy + C2));
                n += 1;
            }
        }
        total / n as f64
    }

    #[test]
    fn separable_ring_buffer_matches_naive_2d() {
        for &(h, w) in &[(11, 11), (11, 30), (29, 13), (40, 37)] {
            let a = Array2::from_shape_fn((h, w), |(y, x)| {
                (((y * 31 + x * 17) % 23) as f32 / 22.0 * 0.7 + (x as f32 * 0.1).sin() * 0.2).abs()
            });
            let b = Array2::from_shape_fn((h, w), |(y, x)| {
                a[[y, x]] * 0.8 + ((x * y) % 5) as f32 * 0.03
            });
            let fast = ssim_frame(a.view(), b.view()).unwrap();
            let slow = ssim_naive(&a, &b);
            assert!((fast - slow).abs() < 1e-12, "{h}x{w}: {fast} vs {slow}");
        }
    }

    #[test]
    fn window_is_the_normalised_gaussian() {
        let w = ssim_window();
        for k in 0..SSIM_WINDOW {
            let x = k as f64 - 5.0;
            let ratio = w[k] / w[5];
            assert!((ratio - (-x * x / 4.5).exp()).abs() < 1e-15);
        }
    }
}
