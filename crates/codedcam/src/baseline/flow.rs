//! Dense optical flow: coarse-to-fine iterative Lucas–Kanade with a Gaussian window.
//!
//! Used by the flexible-voxels baseline (motion between the high-speed sub-frames) and by P2C2 (brightness
//! constancy). The flow `(dy, dx)` at pixel `p` of `from` points to where that pixel's content lies in `to`:
//! `to(p + u(p)) ≈ from(p)`.
//!
//! Algorithm: both images are Gaussian pre-smoothed and put in a pyramid (Gaussian σ = 1, decimation by 2). At
//! each level, from the coarsest, `to` is warped back by the current flow (bicubic, edges clamped), and a
//! Lucas–Kanade increment solves the 2 × 2 system `Σ_G g gᵀ · du = −Σ_G g·(to_w − from)` per pixel, where `g` is
//! the mean of the two images' central-difference gradients and `Σ_G` a Gaussian window; a small Tikhonov term
//! keeps textureless regions at zero flow. Pixels whose displaced position leaves the image are left out of the
//! window sums, and an increment is capped at one pixel per warp. The flow is then upsampled (×2) to the next level. Everything is
//! deterministic; rows are processed in parallel with no cross-row reductions.
//!
//! ```
//! use codedcam::baseline::flow::{lucas_kanade, FlowParams};
//! let f = |y: f32, x: f32| 0.5 + 0.25 * (0.3 * x).sin() * (0.23 * y).cos();
//! let a = ndarray::Array2::from_shape_fn((48, 48), |(y, x)| f(y as f32, x as f32));
//! let b = ndarray::Array2::from_shape_fn((48, 48), |(y, x)| f(y as f32, x as f32 - 0.5));
//! let flow = lucas_kanade(a.view(), b.view(), &FlowParams::default()).unwrap();
//! assert!((flow.dx[[24, 24]] - 0.5).abs() < 0.1 && flow.dy[[24, 24]].abs() < 0.1);
//! ```

use crate::video::check_finite;
use crate::{Error, Result};
use ndarray::{Array2, ArrayView2, Axis, Zip};
use rayon::prelude::*;

/// Parameters of [`lucas_kanade`].
///
/// ```
/// let p = codedcam::baseline::flow::FlowParams::default();
/// assert_eq!(p.levels, 3);
/// assert!(p.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowParams {
    /// Pyramid levels (1 = no pyramid). Levels that would make the image smaller than 8 pixels are skipped.
    pub levels: usize,
    /// Standard deviation (pixels) of the Gaussian Lucas–Kanade window.
    pub window_sigma: f32,
    /// Warping iterations per level.
    pub warps: usize,
    /// Gaussian pre-smoothing of both images (pixels; 0 = none).
    pub presmooth: f32,
    /// Tikhonov term added to the diagonal of the 2 × 2 structure tensor (units of squared gradient, images in
    /// [0, 1]); keeps textureless regions at zero flow.
    pub regularization: f32,
}

impl Default for FlowParams {
    fn default() -> Self {
        FlowParams {
            levels: 3,
            window_sigma: 2.0,
            warps: 5,
            presmooth: 0.7,
            regularization: 1e-5,
        }
    }
}

impl FlowParams {
    /// Checks every field is in range.
    ///
    /// ```
    /// let p = codedcam::baseline::flow::FlowParams { levels: 0, ..Default::default() };
    /// assert!(p.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<()> {
        if self.levels == 0 || self.levels > 12 {
            return Err(Error::param(
                "flow-levels",
                format!("the pyramid needs 1..=12 levels, got {}", self.levels),
            ));
        }
        if !(self.window_sigma.is_finite() && self.window_sigma > 0.0 && self.window_sigma <= 64.0)
        {
            return Err(Error::param(
                "flow-window",
                format!(
                    "the window sigma must be in (0, 64] pixels, got {}",
                    self.window_sigma
                ),
            ));
        }
        if self.warps == 0 || self.warps > 100 {
            return Err(Error::param(
                "flow-warps",
                format!("the warps per level must be in 1..=100, got {}", self.warps),
            ));
        }
        if !(self.presmooth.is_finite() && (0.0..=64.0).contains(&self.presmooth)) {
            return Err(Error::param(
                "flow-presmooth",
                format!(
                    "the pre-smoothing sigma must be in [0, 64] pixels, got {}",
                    self.presmooth
                ),
            ));
        }
        if !(self.regularization.is_finite() && self.regularization >= 0.0) {
            return Err(Error::param(
                "flow-regularization",
                format!(
                    "must be finite and non-negative, got {}",
                    self.regularization
                ),
            ));
        }
        Ok(())
    }
}

/// A dense flow field: displacement in rows (`dy`) and columns (`dx`), pixels, both `(H, W)`.
///
/// ```
/// let f = codedcam::baseline::flow::Flow::zeros(2, 3);
/// assert_eq!(f.magnitude().dim(), (2, 3));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Flow {
    /// Vertical displacement (down is positive).
    pub dy: Array2<f32>,
    /// Horizontal displacement (right is positive).
    pub dx: Array2<f32>,
}

impl Flow {
    /// The zero flow of an `h × w` image.
    ///
    /// ```
    /// assert_eq!(codedcam::baseline::flow::Flow::zeros(4, 5).dx.sum(), 0.0);
    /// ```
    pub fn zeros(h: usize, w: usize) -> Self {
        Flow {
            dy: Array2::zeros((h, w)),
            dx: Array2::zeros((h, w)),
        }
    }

    /// `|u|` per pixel.
    ///
    /// ```
    /// let mut f = codedcam::baseline::flow::Flow::zeros(1, 1);
    /// f.dy[[0, 0]] = 3.0;
    /// f.dx[[0, 0]] = 4.0;
    /// assert_eq!(f.magnitude()[[0, 0]], 5.0);
    /// ```
    pub fn magnitude(&self) -> Array2<f32> {
        Zip::from(&self.dy)
            .and(&self.dx)
            .map_collect(|&a, &b| (a * a + b * b).sqrt())
    }
}

/// Dense flow from `from` to `to` (same shape, finite values), see the [module docs](self).
///
/// ```
/// use codedcam::baseline::flow::{lucas_kanade, FlowParams};
/// let a = ndarray::Array2::<f32>::zeros((8, 8));
/// let f = lucas_kanade(a.view(), a.view(), &FlowParams::default()).unwrap();
/// assert!(f.magnitude().iter().all(|&m| m == 0.0));
/// assert!(lucas_kanade(a.view(), ndarray::Array2::<f32>::zeros((8, 9)).view(), &FlowParams::default()).is_err());
/// ```
pub fn lucas_kanade(
    from: ArrayView2<'_, f32>,
    to: ArrayView2<'_, f32>,
    params: &FlowParams,
) -> Result<Flow> {
    params.validate()?;
    if from.shape() != to.shape() {
        return Err(Error::shape("flow images", from.shape(), to.shape()));
    }
    if from.is_empty() {
        return Err(Error::shape(
            "flow images",
            "a non-empty (H, W) image",
            from.shape(),
        ));
    }
    check_finite("flow image", from)?;
    check_finite("flow image", to)?;
    let a0 = gaussian_blur(from, params.presmooth);
    let b0 = gaussian_blur(to, params.presmooth);
    let mut pyr_a = vec![a0];
    let mut pyr_b = vec![b0];
    for _ in 1..params.levels {
        let last = pyr_a.len() - 1;
        let (h, w) = pyr_a[last].dim();
        if h.div_ceil(2) < 8 || w.div_ceil(2) < 8 {
            break;
        }
        let a = downsample(&pyr_a[last]);
        let b = downsample(&pyr_b[last]);
        pyr_a.push(a);
        pyr_b.push(b);
    }
    let mut flow: Option<Flow> = None;
    for (a, b) in pyr_a.iter().zip(&pyr_b).rev() {
        let (h, w) = a.dim();
        let mut f = match flow {
            None => Flow::zeros(h, w),
            Some(coarse) => upsample_flow(&coarse, h, w),
        };
        for _ in 0..params.warps {
            lk_step(a, b, &mut f, params);
        }
        flow = Some(f);
    }
    Ok(flow.unwrap_or_else(|| Flow::zeros(from.nrows(), from.ncols())))
}

/// Bilinear sample of `img` at real coordinates, coordinates clamped to the image.
#[inline]
pub(crate) fn sample_clamped(img: &ArrayView2<'_, f32>, y: f32, x: f32) -> f32 {
    let (h, w) = img.dim();
    let y = y.clamp(0.0, (h - 1) as f32);
    let x = x.clamp(0.0, (w - 1) as f32);
    let y0 = (y.floor() as usize).min(h - 1);
    let x0 = (x.floor() as usize).min(w - 1);
    let y1 = (y0 + 1).min(h - 1);
    let x1 = (x0 + 1).min(w - 1);
    let fy = y - y0 as f32;
    let fx = x - x0 as f32;
    let top = img[[y0, x0]] * (1.0 - fx) + img[[y0, x1]] * fx;
    let bot = img[[y1, x0]] * (1.0 - fx) + img[[y1, x1]] * fx;
    top * (1.0 - fy) + bot * fy
}

/// Keys cubic-convolution weights (a = −0.5) for fractional offset `f` ∈ [0, 1): taps at −1, 0, 1, 2.
#[inline]
fn cubic_weights(f: f32) -> [f32; 4] {
    let f2 = f * f;
    let f3 = f2 * f;
    [
        -0.5 * f3 + f2 - 0.5 * f,
        1.5 * f3 - 2.5 * f2 + 1.0,
        -1.5 * f3 + 2.0 * f2 + 0.5 * f,
        0.5 * f3 - 0.5 * f2,
    ]
}

/// Bicubic (Keys) sample of `img` at real coordinates, coordinates and taps clamped to the image.
#[inline]
pub(crate) fn sample_cubic(img: &ArrayView2<'_, f32>, y: f32, x: f32) -> f32 {
    let (h, w) = img.dim();
    let y = y.clamp(0.0, (h - 1) as f32);
    let x = x.clamp(0.0, (w - 1) as f32);
    let (y0, x0) = (y.floor(), x.floor());
    let (wy, wx) = (cubic_weights(y - y0), cubic_weights(x - x0));
    let (y0, x0) = (y0 as i64, x0 as i64);
    let mut acc = 0.0f32;
    for (i, wyi) in wy.iter().enumerate() {
        let yy = (y0 + i as i64 - 1).clamp(0, h as i64 - 1) as usize;
        let mut r = 0.0f32;
        for (j, wxj) in wx.iter().enumerate() {
            let xx = (x0 + j as i64 - 1).clamp(0, w as i64 - 1) as usize;
            r += wxj * img[[yy, xx]];
        }
        acc += wyi * r;
    }
    acc
}

/// One warp-and-solve Lucas–Kanade iteration at one pyramid level.
fn lk_step(a: &Array2<f32>, b: &Array2<f32>, f: &mut Flow, params: &FlowParams) {
    let (h, w) = a.dim();
    let bv = b.view();
    // warped `to`
    let mut warped = Array2::<f32>::zeros((h, w));
    warped
        .axis_iter_mut(Axis(0))
        .into_par_iter()
        .enumerate()
        .for_each(|(y, mut row)| {
            for x in 0..w {
                row[x] = sample_cubic(&bv, y as f32 + f.dy[[y, x]], x as f32 + f.dx[[y, x]]);
            }
        });
    // gradient products
    let mut prods = [
        Array2::<f32>::zeros((h, w)),
        Array2::<f32>::zeros((h, w)),
        Array2::<f32>::zeros((h, w)),
        Array2::<f32>::zeros((h, w)),
        Array2::<f32>::zeros((h, w)),
    ];
    {
        let [gxx, gxy, gyy, gxt, gyt] = &mut prods;
        Zip::indexed(gxx)
            .and(gxy)
            .and(gyy)
            .and(gxt)
            .and(gyt)
            .par_for_each(|(y, x), xx, xy, yy, xt, yt| {
                let (ym, yp) = (y.saturating_sub(1), (y + 1).min(h - 1));
                let (xm, xp) = (x.saturating_sub(1), (x + 1).min(w - 1));
                let sy = if yp > ym { 1.0 / (yp - ym) as f32 } else { 0.0 };
                let sx = if xp > xm { 1.0 / (xp - xm) as f32 } else { 0.0 };
                let gx =
                    0.5 * ((a[[y, xp]] - a[[y, xm]]) + (warped[[y, xp]] - warped[[y, xm]])) * sx;
                let gy =
                    0.5 * ((a[[yp, x]] - a[[ym, x]]) + (warped[[yp, x]] - warped[[ym, x]])) * sy;
                let it = warped[[y, x]] - a[[y, x]];
                // a pixel whose displaced position leaves the image has no valid warped value: drop it
                let (qy, qx) = (y as f32 + f.dy[[y, x]], x as f32 + f.dx[[y, x]]);
                let valid = qy >= 0.0 && qx >= 0.0 && qy <= (h - 1) as f32 && qx <= (w - 1) as f32;
                let (gx, gy, it) = if valid { (gx, gy, it) } else { (0.0, 0.0, 0.0) };
                *xx = gx * gx;
                *xy = gx * gy;
                *yy = gy * gy;
                *xt = gx * it;
                *yt = gy * it;
            });
    }
    let sums: Vec<Array2<f32>> = prods
        .iter()
        .map(|p| gaussian_blur(p.view(), params.window_sigma))
        .collect();
    let eps = params.regularization;
    Zip::indexed(&mut f.dy)
        .and(&mut f.dx)
        .par_for_each(|(y, x), dy, dx| {
            let sxx = sums[0][[y, x]] + eps;
            let sxy = sums[1][[y, x]];
            let syy = sums[2][[y, x]] + eps;
            let bx = -sums[3][[y, x]];
            let by = -sums[4][[y, x]];
            let det = sxx * syy - sxy * sxy;
            if det > 1e-20 && det.is_finite() {
                let ux = (syy * bx - sxy * by) / det;
                let uy = (sxx * by - sxy * bx) / det;
                if ux.is_finite() && uy.is_finite() {
                    // at most one pixel per warp: the linearisation holds no further
                    let m = (ux * ux + uy * uy).sqrt();
                    let s = if m > 1.0 { 1.0 / m } else { 1.0 };
                    *dx += s * ux;
                    *dy += s * uy;
                }
            }
        });
}

/// Separable Gaussian blur with clamped edges (weights renormalised); `sigma = 0` copies.
pub(crate) fn gaussian_blur(img: ArrayView2<'_, f32>, sigma: f32) -> Array2<f32> {
    if sigma <= 0.0 {
        return img.to_owned();
    }
    let r = (3.0 * sigma).ceil() as usize;
    let kernel: Vec<f32> = (0..=2 * r)
        .map(|i| {
            let d = i as f32 - r as f32;
            (-0.5 * d * d / (sigma * sigma)).exp()
        })
        .collect();
    let (h, w) = img.dim();
    let mut tmp = Array2::<f32>::zeros((h, w));
    tmp.axis_iter_mut(Axis(0))
        .into_par_iter()
        .enumerate()
        .for_each(|(y, mut row)| {
            for x in 0..w {
                let (mut acc, mut wsum) = (0.0f32, 0.0f32);
                let lo = x.saturating_sub(r);
                let hi = (x + r).min(w - 1);
                for xx in lo..=hi {
                    let k = kernel[xx + r - x];
                    acc += k * img[[y, xx]];
                    wsum += k;
                }
                row[x] = acc / wsum;
            }
        });
    let mut out = Array2::<f32>::zeros((h, w));
    out.axis_iter_mut(Axis(0))
        .into_par_iter()
        .enumerate()
        .for_each(|(y, mut row)| {
            let lo = y.saturating_sub(r);
            let hi = (y + r).min(h - 1);
            let wsum: f32 = (lo..=hi).map(|yy| kernel[yy + r - y]).sum();
            for x in 0..w {
                let mut acc = 0.0f32;
                for yy in lo..=hi {
                    acc += kernel[yy + r - y] * tmp[[yy, x]];
                }
                row[x] = acc / wsum;
            }
        });
    out
}

/// Gaussian (σ = 1) blur, then keep every other row and column.
fn downsample(img: &Array2<f32>) -> Array2<f32> {
    let b = gaussian_blur(img.view(), 1.0);
    let (h, w) = img.dim();
    Array2::from_shape_fn((h.div_ceil(2), w.div_ceil(2)), |(y, x)| b[[2 * y, 2 * x]])
}

/// Bilinear upsampling of a coarse flow to `h × w`, displacements scaled by the size ratio.
fn upsample_flow(coarse: &Flow, h: usize, w: usize) -> Flow {
    let dyv = coarse.dy.view();
    let dxv = coarse.dx.view();
    let mut out = Flow::zeros(h, w);
    Zip::indexed(&mut out.dy)
        .and(&mut out.dx)
        .par_for_each(|(y, x), dy, dx| {
            let (cy, cx) = (y as f32 * 0.5, x as f32 * 0.5);
            *dy = 2.0 * sample_clamped(&dyv, cy, cx);
            *dx = 2.0 * sample_clamped(&dxv, cy, cx);
        });
    out
}
