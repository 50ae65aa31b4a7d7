//! 2D total-variation denoisers used by GAP-TV, each applied to one sub-frame `(H, W)`.
//!
//! * [`denoise_clipping`]: the iterative-clipping denoiser of the MATLAB PnP-SCI code (`TV_denoising.m`):
//!   dual variables for the horizontal and vertical forward differences, step `1/α` with `α = 5`, clipped to
//!   `±w/2`, the two directions averaged (an anisotropic heuristic);
//! * [`denoise_chambolle`]: Chambolle's projection algorithm as in scikit-image's `denoise_tv_chambolle`
//!   (isotropic, `τ = 1/4`, stopping on the relative change of the energy, threshold `2e-4`).
//!
//! Both start their dual variables at zero on every call, as the references do. The working memory is a
//! [`TvScratch`] the caller keeps, so repeated calls do not allocate.

use crate::{Error, Result};
use ndarray::{ArrayView2, ArrayViewMut2};

/// The clipping denoiser's step parameter `α` (the dual step is `1/α`).
///
/// ```
/// assert_eq!(codedcam::solve::tv::CLIP_ALPHA, 5.0);
/// ```
pub const CLIP_ALPHA: f32 = 5.0;
/// The Chambolle denoiser's relative energy-change threshold.
///
/// ```
/// assert!(codedcam::solve::tv::CHAMBOLLE_EPS > 0.0);
/// ```
pub const CHAMBOLLE_EPS: f32 = 2e-4;

/// Working memory of the TV denoisers for one `(H, W)` frame.
///
/// ```
/// let s = codedcam::solve::tv::TvScratch::new(4, 5);
/// assert_eq!(s.dim(), (4, 5));
/// ```
#[derive(Debug, Clone, Default)]
pub struct TvScratch {
    h: usize,
    w: usize,
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
    d: Vec<f32>,
    warm: bool,
    primed: bool,
}

impl TvScratch {
    /// Scratch for `h × w` frames.
    ///
    /// ```
    /// let s = codedcam::solve::tv::TvScratch::new(2, 3);
    /// assert_eq!(s.dim(), (2, 3));
    /// ```
    pub fn new(h: usize, w: usize) -> Self {
        let n = h * w;
        TvScratch {
            h,
            w,
            a: vec![0.0; n],
            b: vec![0.0; n],
            c: vec![0.0; n],
            d: vec![0.0; n],
            warm: false,
            primed: false,
        }
    }

    /// With `warm` set, the dual variables carry over from one call to the next (a warm start) instead of
    /// starting at zero, as the reference denoisers do.
    ///
    /// ```
    /// let mut s = codedcam::solve::tv::TvScratch::new(4, 4);
    /// s.set_warm_start(true);
    /// assert!(s.warm_start());
    /// ```
    pub fn set_warm_start(&mut self, warm: bool) {
        self.warm = warm;
    }

    /// Whether the duals carry over between calls.
    ///
    /// ```
    /// assert!(!codedcam::solve::tv::TvScratch::new(4, 4).warm_start());
    /// ```
    pub fn warm_start(&self) -> bool {
        self.warm
    }

    /// Whether the duals should be reset for this call; marks them as in use.
    fn reset_duals(&mut self) -> bool {
        let reset = !(self.warm && self.primed);
        self.primed = true;
        reset
    }

    /// The frame size this scratch serves.
    ///
    /// ```
    /// assert_eq!(codedcam::solve::tv::TvScratch::new(7, 1).dim(), (7, 1));
    /// ```
    pub fn dim(&self) -> (usize, usize) {
        (self.h, self.w)
    }

    /// The common start of both denoisers: sizes the buffers for `f`, copies `f` in, resets the two dual
    /// buffers unless warm-starting, sets `u = f`, and returns whether the duals were reset and `(f, dual 1, dual 2, u)` as flat row-major
    /// slices.
    fn prepare(
        &mut self,
        f: &ArrayView2<'_, f32>,
    ) -> (bool, &[f32], &mut [f32], &mut [f32], &mut [f32]) {
        let (h, w) = f.dim();
        self.ensure(h, w);
        let reset = self.reset_duals();
        let TvScratch {
            a: fv,
            b: d1,
            c: d2,
            d: u,
            ..
        } = self;
        copy_in(f, fv);
        if reset {
            d1.iter_mut().for_each(|v| *v = 0.0);
            d2.iter_mut().for_each(|v| *v = 0.0);
        }
        u.copy_from_slice(fv);
        (reset, fv, d1, d2, u)
    }

    fn ensure(&mut self, h: usize, w: usize) {
        if self.h != h || self.w != w {
            let warm = self.warm;
            *self = TvScratch::new(h, w);
            self.warm = warm;
        }
    }
}

fn check(f: &ArrayView2<'_, f32>, out: &ArrayViewMut2<'_, f32>, weight: f32) -> Result<()> {
    if f.dim() != out.dim() {
        return Err(Error::shape(
            "TV output frame",
            &[f.dim().0, f.dim().1],
            &[out.dim().0, out.dim().1],
        ));
    }
    if !(weight.is_finite() && weight >= 0.0) {
        return Err(Error::param(
            "tvweight",
            format!("must be finite and non-negative, got {weight}"),
        ));
    }
    Ok(())
}

fn copy_in(f: &ArrayView2<'_, f32>, dst: &mut [f32]) {
    for (d, v) in dst.iter_mut().zip(f.iter()) {
        *d = *v;
    }
}

fn copy_out(src: &[f32], out: &mut ArrayViewMut2<'_, f32>) {
    for (o, v) in out.iter_mut().zip(src) {
        *o = *v;
    }
}

/// Iterative-clipping TV denoising of frame `f` with weight `weight` and `iterations` iterations, into `out`.
///
/// `u = f − (D_hᵀ z_h + D_vᵀ z_v)/2`, then `z ← clip(z + D u/α, w/2)` for both directions; returns the
/// last `u`. With weight 0 the output equals the input.
///
/// ```
/// use codedcam::solve::tv::{denoise_clipping, TvScratch};
/// let f = ndarray::Array2::from_shape_fn((8, 8), |(y, x)| ((y + x) % 2) as f32);
/// let mut out = ndarray::Array2::zeros((8, 8));
/// let mut s = TvScratch::new(8, 8);
/// denoise_clipping(f.view(), 0.5, 10, out.view_mut(), &mut s).unwrap();
/// let tv = |a: &ndarray::Array2<f32>| (0..8).flat_map(|y| (0..7).map(move |x| (y, x)))
///     .map(|(y, x)| (a[[y, x + 1]] - a[[y, x]]).abs()).sum::<f32>();
/// assert!(tv(&out) < tv(&f));
/// ```
pub fn denoise_clipping(
    f: ArrayView2<'_, f32>,
    weight: f32,
    iterations: usize,
    mut out: ArrayViewMut2<'_, f32>,
    scratch: &mut TvScratch,
) -> Result<()> {
    check(&f, &out, weight)?;
    let (h, w) = f.dim();
    let (_, fv, zh, zv, u) = scratch.prepare(&f);
    let clip = weight / 2.0;
    let inv_a = 1.0 / CLIP_ALPHA;
    // zh[y*w + x] for x < w-1 holds the horizontal dual; zv[y*w + x] for y < h-1 the vertical one.
    for _ in 0..iterations {
        // u = f - (Dhᵀ zh + Dvᵀ zv)/2.
        for y in 0..h {
            let row = y * w;
            for x in 0..w {
                let mut dh = 0.0;
                if x + 1 < w {
                    dh -= zh[row + x];
                }
                if x > 0 {
                    dh += zh[row + x - 1];
                }
                let mut dv = 0.0;
                if y + 1 < h {
                    dv -= zv[row + x];
                }
                if y > 0 {
                    dv += zv[row - w + x];
                }
                u[row + x] = fv[row + x] - 0.5 * (dh + dv);
            }
        }
        // z ← clip(z + D u / α, w/2).
        for y in 0..h {
            let row = y * w;
            for x in 0..w.saturating_sub(1) {
                let v = zh[row + x] + inv_a * (u[row + x + 1] - u[row + x]);
                zh[row + x] = v.clamp(-clip, clip);
            }
            if y + 1 < h {
                for x in 0..w {
                    let v = zv[row + x] + inv_a * (u[row + w + x] - u[row + x]);
                    zv[row + x] = v.clamp(-clip, clip);
                }
            }
        }
    }
    copy_out(u, &mut out);
    Ok(())
}

/// Chambolle TV denoising (scikit-image's `denoise_tv_chambolle`, 2D), weight `weight`, at most
/// `iterations` iterations, into `out`.
///
/// ```
/// use codedcam::solve::tv::{denoise_chambolle, TvScratch};
/// let f = ndarray::Array2::from_shape_fn((8, 8), |(y, x)| ((y * 3 + x) % 2) as f32);
/// let mut out = ndarray::Array2::zeros((8, 8));
/// denoise_chambolle(f.view(), 0.3, 50, out.view_mut(), &mut TvScratch::new(8, 8)).unwrap();
/// assert!((out.sum() - f.sum()).abs() < 1e-3); // TV denoising keeps the mean
/// assert!(out.iter().zip(f.iter()).any(|(a, b)| (a - b).abs() > 0.05));
/// ```
pub fn denoise_chambolle(
    f: ArrayView2<'_, f32>,
    weight: f32,
    iterations: usize,
    mut out: ArrayViewMut2<'_, f32>,
    scratch: &mut TvScratch,
) -> Result<()> {
    check(&f, &out, weight)?;
    let (h, w) = f.dim();
    let (reset, fv, p0, p1, u) = scratch.prepare(&f);
    if weight == 0.0 {
        copy_out(u, &mut out);
        return Ok(());
    }
    let tau = 0.25f32;
    let size = (h * w) as f64;
    let mut e_init = 0f64;
    let mut e_prev = 0f64;
    for i in 0..iterations {
        // u = f + d, d = -div-like term of p (as scikit-image); E = ||d||².
        let mut e = 0f64;
        if i > 0 || !reset {
            for y in 0..h {
                for x in 0..w {
                    let k = y * w + x;
                    let mut d = -p0[k] - p1[k];
                    if y > 0 {
                        d += p0[k - w];
                    }
                    if x > 0 {
                        d += p1[k - 1];
                    }
                    u[k] = fv[k] + d;
                    e += (d as f64) * (d as f64);
                }
            }
        }
        // g = forward differences of u (zero on the last row / column); p ← (p − τ g)/(1 + τ/w |g|).
        let mut tvsum = 0f64;
        for y in 0..h {
            for x in 0..w {
                let k = y * w + x;
                let g0 = if y + 1 < h { u[k + w] - u[k] } else { 0.0 };
                let g1 = if x + 1 < w { u[k + 1] - u[k] } else { 0.0 };
                let nrm = (g0 * g0 + g1 * g1).sqrt();
                tvsum += nrm as f64;
                let den = 1.0 + nrm * tau / weight;
                p0[k] = (p0[k] - tau * g0) / den;
                p1[k] = (p1[k] - tau * g1) / den;
            }
        }
        e = (e + weight as f64 * tvsum) / size;
        if i == 0 {
            e_init = e;
            e_prev = e;
        } else if (e_prev - e).abs() < CHAMBOLLE_EPS as f64 * e_init {
            break;
        } else {
            e_prev = e;
        }
    }
    copy_out(u, &mut out);
    Ok(())
}
