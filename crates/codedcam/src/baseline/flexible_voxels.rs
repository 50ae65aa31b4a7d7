//! Flexible voxels (Gupta, Agrawal, Veeraraghavan, Narasimhan, ECCV 2010) on the
//! [`crate::shutter::Grid`] shutter.
//!
//! The grid shutter tiles the sensor by `b × b` blocks and gives each pixel of a block its own slot of the
//! frame (`K = b²` slots). Steps:
//!
//! 1. **Interpretations.** For each group size `g | K` such that every run of `g` consecutive slots
//!    `[jg, (j+1)g)` lies on a lattice, the `n = K/g` interpretation has `n` sub-frames, sub-frame `j` holding the
//!    samples of slot group `j` (density `g/K`). Each sample is divided by its own slot length, giving the
//!    scene's per-sub-frame intensity (so a static scene gives the same value whatever slot saw it), and the
//!    lattice is interpolated to full resolution ([`Interpolation`]). `n = 1` is the full-resolution image with
//!    no interpolation at all, `n = K` the `K`-times-faster low-resolution video.
//! 2. **Motion.** Dense optical flow ([`crate::baseline::flow`]) between successive sub-frames of the `n = K`
//!    interpretation, after a Gaussian pre-filter of σ = `b/2` (by default) that damps the differences in
//!    interpolation error between the shifted lattices. The speed `v` of a pixel is the magnitude of the mean
//!    flow vector over the `K − 1` pairs, in pixels per slot: a true motion adds up over the pairs while the
//!    lattices' aliasing errors telescope (`Σ_j (e_{j+1} − e_j) = e_{K−1} − e_0`), which a mean of magnitudes
//!    would not allow. Within `b` pixels of the border, where the lattices are extrapolated, a pixel takes the
//!    speed of the nearest pixel `b` pixels inside.
//! 3. **Voxel shape.** The smallest available `n` with `n ≥ v²K` (a voxel of `K/n` slots spans about
//!    `√(K/n)` pixels, and should not be smeared by more than that); `n = K` when none is large enough. A static
//!    pixel (`v ≤ 1/b`) gets `n = 1`.
//! 4. **Composite.** A 3 × 3 median on the label map (optional), then each output sub-frame `t` takes, per pixel,
//!    the value of its `n`-interpretation's sub-frame whose slots contain `t`.
//!
//! ```
//! use codedcam::baseline::flexible_voxels::{reconstruct, FlexibleVoxelsParams};
//! use codedcam::sensing::CodedExposure;
//! use codedcam::shutter::{Grid, Shutter};
//! let frame = ndarray::Array2::from_shape_fn((24, 24), |(y, x)| 0.3 + 0.01 * (y + x) as f32);
//! let video = ndarray::Array3::from_shape_fn((9, 24, 24), |(_, y, x)| frame[[y, x]]);
//! let mask = Grid { frames: 9, block: 3 }.generate(24, 24, 0).unwrap();
//! let op = CodedExposure::from_binary(&mask).unwrap();
//! let coded = op.apply(video.view()).unwrap();
//! let (est, info) = reconstruct(&op, coded.view(), &FlexibleVoxelsParams::default()).unwrap();
//! assert!(info.labels.iter().all(|&n| n == 1));
//! assert!((est[[4, 10, 10]] - frame[[10, 10]]).abs() < 1e-5);
//! ```

use super::flow::{gaussian_blur, lucas_kanade, Flow, FlowParams};
use super::lattice::{Lattice, SlotLayout};
use super::{binary_mask, check_coded, Interpolation};
use crate::sensing::CodedExposure;
use crate::video::Video;
use crate::{Error, Result};
use ndarray::{Array2, Array3, ArrayView2, Axis, Zip};
use rayon::prelude::*;

/// Parameters of the flexible-voxels reconstruction.
///
/// ```
/// let p = codedcam::baseline::flexible_voxels::FlexibleVoxelsParams::default();
/// assert!(p.median && p.prefilter.is_none());
/// assert!(p.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlexibleVoxelsParams {
    /// Optical flow on the `n = K` interpretation. The default raises the flow's Tikhonov term to `1e-3`: the
    /// shifted lattices alias differently, and in weakly textured regions that difference would read as motion
    /// (a zero-flow bias there is harmless, since such regions look alike at every `n`).
    pub flow: FlowParams,
    /// Gaussian pre-filter σ (pixels) of the `n = K` sub-frames before the flow; `None` = `b/2`.
    pub prefilter: Option<f32>,
    /// 3 × 3 median on the label map.
    pub median: bool,
    /// Interpolation of the lattices.
    pub interpolation: Interpolation,
}

impl Default for FlexibleVoxelsParams {
    fn default() -> Self {
        FlexibleVoxelsParams {
            flow: FlowParams {
                regularization: 1e-3,
                ..FlowParams::default()
            },
            prefilter: None,
            median: true,
            interpolation: Interpolation::Bilinear,
        }
    }
}

impl FlexibleVoxelsParams {
    /// Checks every field.
    ///
    /// ```
    /// let p = codedcam::baseline::flexible_voxels::FlexibleVoxelsParams { prefilter: Some(-1.0), ..Default::default() };
    /// assert!(p.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<()> {
        self.flow.validate()?;
        if let Some(s) = self.prefilter
            && !(s.is_finite() && (0.0..=64.0).contains(&s))
        {
            return Err(Error::param(
                "prefilter",
                format!("the flow pre-filter sigma must be in [0, 64] pixels, got {s}"),
            ));
        }
        Ok(())
    }
}

/// What the reconstruction chose.
///
/// ```
/// let info = codedcam::baseline::flexible_voxels::FlexibleVoxelsInfo {
///     block: 3, interpretations: vec![1, 3, 9],
///     labels: ndarray::Array2::from_elem((2, 2), 1), speed: ndarray::Array2::zeros((2, 2)),
/// };
/// assert_eq!(info.pixels_with(1), 4);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct FlexibleVoxelsInfo {
    /// Block side `b` read from the mask.
    pub block: usize,
    /// The available interpretations `n` (sub-frames per interpretation), ascending.
    pub interpretations: Vec<usize>,
    /// The chosen `n` per pixel (after the median, if enabled).
    pub labels: Array2<usize>,
    /// Estimated speed per pixel, pixels per slot.
    pub speed: Array2<f32>,
}

impl FlexibleVoxelsInfo {
    /// Number of pixels that got interpretation `n`.
    ///
    /// ```
    /// let info = codedcam::baseline::flexible_voxels::FlexibleVoxelsInfo {
    ///     block: 2, interpretations: vec![1, 2, 4],
    ///     labels: ndarray::array![[1, 4], [4, 4]], speed: ndarray::Array2::zeros((2, 2)),
    /// };
    /// assert_eq!(info.pixels_with(4), 3);
    /// ```
    pub fn pixels_with(&self, n: usize) -> usize {
        self.labels.iter().filter(|&&l| l == n).count()
    }
}

/// One interpretation: `n` full-resolution sub-frames, sub-frame `j` standing for slots `[j·K/n, (j+1)·K/n)`.
struct Interp {
    n: usize,
    frames: Array3<f32>,
}

/// Reconstructs a video from a coded image taken with a grid mask (see the [module docs](self)).
///
/// The mask must have every pixel open during one run of sub-frames, the runs (`K` slots) disjoint, and the
/// slot map periodic with a `b × b` cell (`K = b²`) holding every slot once: any [`crate::shutter::Grid`] mask,
/// whatever `T ≥ K` (slots of unequal length are normalised). Errors name what is wrong.
///
/// ```
/// use codedcam::baseline::flexible_voxels::{reconstruct, FlexibleVoxelsParams};
/// use codedcam::baseline::thin_out::ThinOut;
/// use codedcam::sensing::CodedExposure;
/// use codedcam::shutter::Shutter;
/// let not_square = ThinOut { frames: 6, factor_y: 2, factor_x: 3 }.generate(12, 12, 0).unwrap();
/// let op = CodedExposure::from_binary(&not_square).unwrap();
/// let coded = ndarray::Array2::<f32>::zeros((12, 12));
/// assert!(reconstruct(&op, coded.view(), &FlexibleVoxelsParams::default()).is_err());
/// // A real-valued (measured) mask has no slots to read.
/// let real = CodedExposure::new(ndarray::Array3::from_elem((4, 12, 12), 0.5)).unwrap();
/// let e = reconstruct(&real, coded.view(), &FlexibleVoxelsParams::default()).unwrap_err();
/// assert!(e.to_string().contains("binary"));
/// ```
pub fn reconstruct(
    op: &CodedExposure,
    coded: ArrayView2<'_, f32>,
    params: &FlexibleVoxelsParams,
) -> Result<(Video, FlexibleVoxelsInfo)> {
    params.validate()?;
    let mask = binary_mask(op, "flexible voxels")?;
    let mask = mask.view();
    check_coded(coded, mask.shape())?;
    let layout = SlotLayout::from_mask(mask, "flexible voxels")?;
    let (py, px) = layout.period;
    if py != px {
        return Err(Error::param(
            "mask",
            format!("flexible voxels needs square b x b grid blocks; the mask's slot cell is {py} x {px}"),
        ));
    }
    let b = py;
    let k = layout.slots.len();
    let (t_count, h, w) = mask.dim();
    let samples = layout.normalised(coded);

    // 1. interpretations
    let mut interps: Vec<Interp> = Vec::new();
    for g in (1..=k).rev().filter(|g| k % g == 0) {
        let n = k / g;
        let lattices: Option<Vec<Lattice>> =
            (0..n).map(|j| layout.lattice(j * g..(j + 1) * g)).collect();
        let Some(lattices) = lattices else { continue };
        let mut frames = Array3::<f32>::zeros((n, h, w));
        for (lat, frame) in lattices.iter().zip(frames.axis_iter_mut(Axis(0))) {
            lat.interpolate(samples.view(), params.interpolation, frame);
        }
        interps.push(Interp { n, frames });
    }
    let ns: Vec<usize> = interps.iter().map(|i| i.n).collect();
    let fastest = interps.last().ok_or_else(|| {
        Error::Infeasible("flexible voxels: no interpretation of the mask forms a lattice".into())
    })?;

    // 2. motion
    let sigma = params.prefilter.unwrap_or(b as f32 / 2.0);
    let smooth: Vec<Array2<f32>> = fastest
        .frames
        .outer_iter()
        .map(|f| gaussian_blur(f, sigma))
        .collect();
    let flows: Vec<Flow> = (0..k.saturating_sub(1))
        .into_par_iter()
        .map(|j| lucas_kanade(smooth[j].view(), smooth[j + 1].view(), &params.flow))
        .collect::<Result<_>>()?;
    let mut mean = Flow::zeros(h, w);
    for f in &flows {
        mean.dy += &f.dy;
        mean.dx += &f.dx;
    }
    let pairs = flows.len().max(1) as f32;
    let raw_speed = mean.magnitude().mapv(|m| m / pairs);
    // within one block of the border the lattices are extrapolated, differently for each offset, and their flow
    // is unreliable: take the speed of the nearest pixel one block inside
    let speed = if h > 2 * b && w > 2 * b {
        Array2::from_shape_fn((h, w), |(y, x)| {
            raw_speed[[y.clamp(b, h - 1 - b), x.clamp(b, w - 1 - b)]]
        })
    } else {
        raw_speed
    };

    // 3. voxel shape
    let raw: Array2<usize> = speed.mapv(|v| {
        let need = v * v * k as f32;
        ns.iter().copied().find(|&n| n as f32 >= need).unwrap_or(k)
    });
    let labels = if params.median { median3(&raw) } else { raw };

    // 4. composite
    let mut video = Video::zeros((t_count, h, w));
    let slot_at: Vec<usize> = (0..t_count).map(|t| layout.slot_at(t)).collect();
    video
        .axis_iter_mut(Axis(0))
        .into_par_iter()
        .enumerate()
        .for_each(|(t, mut frame)| {
            let slot = slot_at[t];
            Zip::indexed(&mut frame)
                .and(&labels)
                .for_each(|(y, x), o, &n| {
                    let Some(it) = interps.iter().find(|i| i.n == n) else {
                        return;
                    };
                    let g = k / n;
                    *o = it.frames[[slot / g, y, x]];
                });
        });
    Ok((
        video,
        FlexibleVoxelsInfo {
            block: b,
            interpretations: {
                let mut v = ns;
                v.sort_unstable();
                v
            },
            labels,
            speed,
        },
    ))
}

/// 3 × 3 median with clamped edges.
fn median3(a: &Array2<usize>) -> Array2<usize> {
    let (h, w) = a.dim();
    Array2::from_shape_fn((h, w), |(y, x)| {
        let mut v = [0usize; 9];
        let mut i = 0;
        for dy in [-1i64, 0, 1] {
            for dx in [-1i64, 0, 1] {
                let yy = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
                let xx = (x as i64 + dx).clamp(0, w as i64 - 1) as usize;
                v[i] = a[[yy, xx]];
                i += 1;
            }
        }
        v.sort_unstable();
        v[4]
    })
}
