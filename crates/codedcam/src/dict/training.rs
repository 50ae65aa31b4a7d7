//! Training data for dictionary learning: random space-time patches from videos, with the paper's augmentation.
//!
//! Patches of `frames × patch × patch` samples are drawn uniformly over every valid position of every video
//! (a position is a video index and a top-left-first corner `(t0, y0, x0)`; videos are weighted by their number of
//! positions). Near-flat patches, whose variance is below [`PatchSampling::min_variance`] (default `1e-4`, i.e. a
//! standard deviation of 0.01 on `[0, 1]` data), are skipped. With augmentation on (the default), each accepted patch
//! is transformed by one of the 16 [`PatchTransform`]s drawn uniformly — the 8 orientations of the square patch
//! times forward/backward playback — which samples the 16-fold augmented video set of Hitomi et al.
//!
//! Sampling is sequential from one `ChaCha8Rng::seed_from_u64(seed)` stream, so it is deterministic for a seed and
//! does not depend on the number of threads.

use crate::video::check_finite;
use crate::{Error, Result};
use ndarray::{Array2, ArrayView3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One of the 16 patch transforms: `quarter_turns` counter-clockwise rotations of the (mirrored, when `mirror`)
/// square patch in the x–y plane, and time reversal when `reverse`.
///
/// With `M` the patch side and `T` the frame count, the transformed patch `out` reads the source `src` as
/// `out[t][y][x] = src[t'][y'][x'']`, where `t' = T−1−t` if `reverse` else `t`; `(y', x')` is `(y, x)`,
/// `(x, M−1−y)`, `(M−1−y, M−1−x)` or `(M−1−x, y)` for 0, 1, 2 or 3 quarter turns; and `x'' = M−1−x'` if `mirror`
/// else `x'`.
///
/// ```
/// use codedcam::dict::training::PatchTransform;
/// let t = PatchTransform { quarter_turns: 1, mirror: false, reverse: false };
/// let src: Vec<f32> = (0..4).map(|v| v as f32).collect(); // 1 frame, 2x2: [[0, 1], [2, 3]]
/// let mut out = vec![0.0; 4];
/// t.apply(&src, 1, 2, &mut out);
/// assert_eq!(out, vec![1.0, 3.0, 0.0, 2.0]);
/// assert_eq!(PatchTransform::all().len(), 16);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PatchTransform {
    /// Counter-clockwise quarter turns, `0..4`.
    pub quarter_turns: u8,
    /// Mirror left–right (applied to the source before the rotation).
    pub mirror: bool,
    /// Play backwards in time.
    pub reverse: bool,
}

impl PatchTransform {
    /// The identity transform.
    ///
    /// ```
    /// assert_eq!(codedcam::dict::training::PatchTransform::IDENTITY.quarter_turns, 0);
    /// ```
    pub const IDENTITY: PatchTransform = PatchTransform {
        quarter_turns: 0,
        mirror: false,
        reverse: false,
    };

    /// All 16 transforms, index `i` = `quarter_turns + 4·mirror + 8·reverse`.
    ///
    /// ```
    /// let all = codedcam::dict::training::PatchTransform::all();
    /// assert_eq!(all[0], codedcam::dict::training::PatchTransform::IDENTITY);
    /// assert!(all[15].reverse && all[15].mirror && all[15].quarter_turns == 3);
    /// ```
    pub fn all() -> [PatchTransform; 16] {
        std::array::from_fn(|i| PatchTransform {
            quarter_turns: (i % 4) as u8,
            mirror: (i / 4) % 2 == 1,
            reverse: i / 8 == 1,
        })
    }

    /// The source sample `(t', y', x')` that lands at `(t, y, x)`; see the type's documentation.
    ///
    /// ```
    /// use codedcam::dict::training::PatchTransform;
    /// let t = PatchTransform { quarter_turns: 2, mirror: true, reverse: true };
    /// assert_eq!(t.source_index(0, 0, 0, 9, 7), (8, 6, 0));
    /// ```
    pub fn source_index(
        &self,
        t: usize,
        y: usize,
        x: usize,
        frames: usize,
        patch: usize,
    ) -> (usize, usize, usize) {
        let m1 = patch - 1;
        let ts = if self.reverse { frames - 1 - t } else { t };
        let (ys, xs) = match self.quarter_turns % 4 {
            0 => (y, x),
            1 => (x, m1 - y),
            2 => (m1 - y, m1 - x),
            _ => (m1 - x, y),
        };
        let xs = if self.mirror { m1 - xs } else { xs };
        (ts, ys, xs)
    }

    /// Writes the transformed time-major patch `src` (`frames·patch·patch` values) into `dst`.
    /// Panics if either slice is shorter than `frames·patch·patch`.
    ///
    /// ```
    /// use codedcam::dict::training::PatchTransform;
    /// let src = [1.0f32, 2.0]; // 2 frames of 1x1
    /// let mut dst = [0.0f32; 2];
    /// PatchTransform { quarter_turns: 0, mirror: false, reverse: true }.apply(&src, 2, 1, &mut dst);
    /// assert_eq!(dst, [2.0, 1.0]);
    /// ```
    pub fn apply(&self, src: &[f32], frames: usize, patch: usize, dst: &mut [f32]) {
        let mm = patch * patch;
        for t in 0..frames {
            for y in 0..patch {
                for x in 0..patch {
                    let (ts, ys, xs) = self.source_index(t, y, x, frames, patch);
                    dst[t * mm + y * patch + x] = src[ts * mm + ys * patch + xs];
                }
            }
        }
    }
}

/// Parameters of [`sample_patches`].
///
/// ```
/// let p = codedcam::dict::training::PatchSampling::default();
/// assert_eq!((p.patch, p.frames, p.min_variance), (7, 9, 1e-4));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PatchSampling {
    /// Number of patches `P` to return.
    pub patches: usize,
    /// Spatial side `M`.
    pub patch: usize,
    /// Sub-frames `T`.
    pub frames: usize,
    /// Patches with (population) variance below this are skipped as near-flat. Default `1e-4`.
    pub min_variance: f32,
    /// Apply a random one of the 16 [`PatchTransform`]s to each patch. Default `true`.
    pub augment: bool,
    /// Seed of the sampler.
    pub seed: u64,
    /// Give up after `max_attempts_factor · patches` draws (default 50) and report how many were found.
    pub max_attempts_factor: usize,
}

impl Default for PatchSampling {
    fn default() -> Self {
        PatchSampling {
            patches: 100_000,
            patch: 7,
            frames: 9,
            min_variance: 1e-4,
            augment: true,
            seed: 0,
            max_attempts_factor: 50,
        }
    }
}

/// One random draw of the sampler: a video, a patch position in it and a transform. Whether the patch is
/// kept depends on its content (see [`accept`]), never the draws that follow.
///
/// ```
/// use codedcam::dict::training::{draws, PatchSampling};
/// let p = PatchSampling { patches: 10, patch: 4, frames: 3, seed: 1, ..Default::default() };
/// let d: Vec<_> = draws(&[(10, 12, 12), (5, 8, 8)], &p).unwrap().take(5).collect();
/// assert!(d.iter().all(|d| d.video < 2 && d.t0 + 3 <= [10, 5][d.video]));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Draw {
    /// Index of the video.
    pub video: usize,
    /// First sub-frame.
    pub t0: usize,
    /// Top row.
    pub y0: usize,
    /// Left column.
    pub x0: usize,
    /// The transform applied to the patch.
    pub transform: PatchTransform,
}

/// The sampler's stream of draws over videos of the given shapes, from `ChaCha8Rng::seed_from_u64(seed)`;
/// see [`draws`].
#[derive(Debug, Clone)]
pub struct Draws {
    rng: ChaCha8Rng,
    cumulative: Vec<u64>,
    shapes: Vec<(usize, usize, usize)>,
    total: u64,
    patch: usize,
    augment: bool,
}

impl Iterator for Draws {
    type Item = Draw;

    fn next(&mut self) -> Option<Draw> {
        let m = self.patch;
        let u = self.rng.random_range(0..self.total);
        let transform = if self.augment {
            PatchTransform::all()[self.rng.random_range(0..16usize)]
        } else {
            PatchTransform::IDENTITY
        };
        let vi = self.cumulative.partition_point(|&c| c <= u);
        let local = (u - if vi == 0 { 0 } else { self.cumulative[vi - 1] }) as usize;
        let (_, vh, vw) = self.shapes[vi];
        let (ny, nx) = (vh - m + 1, vw - m + 1);
        Some(Draw {
            video: vi,
            t0: local / (ny * nx),
            y0: (local / nx) % ny,
            x0: local % nx,
            transform,
        })
    }
}

fn check_sampling(params: &PatchSampling) -> Result<()> {
    let (t_len, m) = (params.frames, params.patch);
    if params.patches == 0 {
        return Err(Error::param("patches", "must be at least 1, got 0"));
    }
    if m == 0 || t_len == 0 {
        return Err(Error::param(
            "patch",
            format!("frames and patch size must be positive, got T = {t_len}, M = {m}"),
        ));
    }
    if !(params.min_variance.is_finite() && params.min_variance >= 0.0) {
        return Err(Error::param(
            "min_variance",
            format!(
                "must be finite and non-negative, got {}",
                params.min_variance
            ),
        ));
    }
    if params.max_attempts_factor == 0 {
        return Err(Error::param("max_attempts_factor", "must be at least 1"));
    }
    Ok(())
}

/// The stream of draws of [`sample_patches`] over videos of shapes `(T, H, W)`: uniform over every valid
/// patch position of every video, then (with augmentation) one of the 16 transforms. The stream depends only
/// on the shapes and the parameters, so the draws can be evaluated anywhere (e.g. each video's on the
/// machine that holds it) and merged in draw order. Errors as [`sample_patches`] for invalid parameters or
/// videos too small for the patch.
///
/// ```
/// use codedcam::dict::training::{draws, PatchSampling};
/// let p = PatchSampling { patches: 10, patch: 4, frames: 3, seed: 1, ..Default::default() };
/// let a: Vec<_> = draws(&[(10, 12, 12)], &p).unwrap().take(20).collect();
/// let b: Vec<_> = draws(&[(10, 12, 12)], &p).unwrap().take(20).collect();
/// assert_eq!(a, b);
/// assert!(draws(&[(2, 12, 12)], &p).is_err());
/// ```
pub fn draws(shapes: &[(usize, usize, usize)], params: &PatchSampling) -> Result<Draws> {
    check_sampling(params)?;
    let (t_len, m) = (params.frames, params.patch);
    if shapes.is_empty() {
        return Err(Error::param(
            "videos",
            "at least one training video is needed",
        ));
    }
    let mut cumulative = Vec::with_capacity(shapes.len());
    let mut total: u64 = 0;
    for (i, &(vt, vh, vw)) in shapes.iter().enumerate() {
        if vt < t_len || vh < m || vw < m {
            return Err(Error::shape(
                format!("training video {i}"),
                format!("at least ({t_len}, {m}, {m}) for {m}x{m}x{t_len} patches"),
                &[vt, vh, vw],
            ));
        }
        total += ((vt - t_len + 1) * (vh - m + 1) * (vw - m + 1)) as u64;
        cumulative.push(total);
    }
    Ok(Draws {
        rng: ChaCha8Rng::seed_from_u64(params.seed),
        cumulative,
        shapes: shapes.to_vec(),
        total,
        patch: m,
        augment: params.augment,
    })
}

/// Evaluates one draw on its video: copies the patch, and when its variance is at least
/// `params.min_variance` writes it, transformed, into `out` (`T·M·M` values) and returns `true`; a near-flat
/// patch returns `false`. `buf` is scratch of `T·M·M` values.
///
/// ```
/// use codedcam::dict::training::{accept, Draw, PatchSampling, PatchTransform};
/// let v = ndarray::Array3::from_shape_fn((3, 4, 4), |(t, y, x)| ((t + y * x) % 3) as f32 / 2.0);
/// let p = PatchSampling { patch: 2, frames: 2, ..Default::default() };
/// let d = Draw { video: 0, t0: 0, y0: 1, x0: 1, transform: PatchTransform::IDENTITY };
/// let (mut buf, mut out) = (vec![0.0; 8], vec![0.0; 8]);
/// assert!(accept(v.view(), &d, &p, &mut buf, &mut out));
/// assert_eq!(out[3], v[[0, 2, 2]]);
/// ```
pub fn accept(
    video: ArrayView3<'_, f32>,
    draw: &Draw,
    params: &PatchSampling,
    buf: &mut [f32],
    out: &mut [f32],
) -> bool {
    let (t_len, m) = (params.frames, params.patch);
    let n = t_len * m * m;
    let (t0, y0, x0) = (draw.t0, draw.y0, draw.x0);
    let mut sum = 0.0f64;
    let mut sum2 = 0.0f64;
    for t in 0..t_len {
        for y in 0..m {
            for x in 0..m {
                let val = video[[t0 + t, y0 + y, x0 + x]];
                buf[t * m * m + y * m + x] = val;
                sum += val as f64;
                sum2 += val as f64 * val as f64;
            }
        }
    }
    let mean = sum / n as f64;
    let var = (sum2 / n as f64 - mean * mean).max(0.0);
    if var < params.min_variance as f64 {
        return false;
    }
    draw.transform.apply(buf, t_len, m, out);
    true
}

/// The error of a sampler that found only `found` of the requested patches in `attempts` draws (the attempt
/// budget is `params.patches · params.max_attempts_factor`).
///
/// ```
/// let p = codedcam::dict::training::PatchSampling { patches: 10, ..Default::default() };
/// let e = codedcam::dict::training::shortfall(3, 500, &p);
/// assert!(e.to_string().contains("only 3 of 10"));
/// ```
pub fn shortfall(found: usize, attempts: usize, params: &PatchSampling) -> Error {
    Error::Infeasible(format!(
        "only {found} of {} requested non-flat patches (variance >= {}) found in {attempts} random draws; \
         lower min_variance or provide more textured video",
        params.patches, params.min_variance
    ))
}

/// Samples `params.patches` non-flat patches from `videos` (each `(T, H, W)`), one per row of the returned
/// `(P, T·M·M)` matrix (time-major).
///
/// Errors: no videos, a video smaller than the patch or shorter than `T`, non-finite video values, invalid
/// parameters, or fewer non-flat patches found than requested within the attempt budget.
///
/// ```
/// use codedcam::dict::training::{sample_patches, PatchSampling};
/// let v = ndarray::Array3::from_shape_fn((10, 12, 12), |(t, y, x)| ((t + 2 * y + 3 * x) % 5) as f32 / 4.0);
/// let p = PatchSampling { patches: 50, patch: 4, frames: 3, seed: 1, ..Default::default() };
/// let x = sample_patches(&[v.view()], &p).unwrap();
/// assert_eq!(x.dim(), (50, 48));
/// assert_eq!(x, sample_patches(&[v.view()], &p).unwrap());
/// ```
pub fn sample_patches(
    videos: &[ArrayView3<'_, f32>],
    params: &PatchSampling,
) -> Result<Array2<f32>> {
    check_sampling(params)?;
    let shapes: Vec<(usize, usize, usize)> = videos.iter().map(|v| v.dim()).collect();
    let mut stream = draws(&shapes, params)?;
    for (i, v) in videos.iter().enumerate() {
        check_finite(&format!("training video {i}"), v.view())?;
    }
    let n = params.frames * params.patch * params.patch;
    let mut out = Array2::<f32>::zeros((params.patches, n));
    let mut buf = vec![0.0f32; n];
    let max_attempts = params.patches.saturating_mul(params.max_attempts_factor);
    let mut found = 0usize;
    let mut attempts = 0usize;
    while found < params.patches {
        if attempts == max_attempts {
            return Err(shortfall(found, attempts, params));
        }
        attempts += 1;
        let d = stream.next().expect("the stream is endless");
        let row = out.row_mut(found).into_slice().expect("contiguous row");
        if accept(videos[d.video].view(), &d, params, &mut buf, row) {
            found += 1;
        }
    }
    Ok(out)
}
