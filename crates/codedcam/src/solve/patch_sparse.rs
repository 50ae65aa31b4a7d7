//! The paper's reconstruction (Eq. 3): per-patch orthogonal matching pursuit through the patch's own
//! sensing matrix `A_p = S_p·D`, then the average of the overlapping patch estimates.
//!
//! For patch `p` at `(y0, x0)`, row `j = y·M + x` of `A_p` for atom `k` is
//! `Σ_t S(t, y0+y, x0+x)·D_k(t, y, x)`. OMP solves `min ‖α‖₀ s.t. ‖A_p α − I_p‖² ≤ ε` with at most
//! `sparsity` atoms, on the column-normalised `A_p` (norms `ν`; columns of zero norm — atoms that the patch's
//! shutter cannot see — are never selected), and the coefficients are divided by `ν`. The patch estimate is
//! `D·α` (all `T·M²` samples); the video is the per-pixel, per-sub-frame average of all estimates.
//!
//! # How it is organised for speed
//!
//! The cost is the correlations `A_pᵀ r` (`M²·K` multiply-adds per OMP step). The mask's distinct temporal
//! patterns (one per pixel; a single-bump mask has at most `T` of them) are collected first. When there are
//! few (at most 96), a table holds, for every (offset in the patch, pattern), the row `Σ_t S(t)·D_k(t, offset)`
//! over all atoms, in blocks of 64 atoms, so `A_p` is gathered, never multiplied. The patches of a band of
//! patch rows (about 512 patches) advance through OMP in lock-step: each step sweeps the atom blocks once,
//! the block of the table in use (`M²·patterns·64` values, a few hundred KiB) is prefetched one block ahead
//! and reused by every patch of the band. The first sweep also accumulates the squared column norms and
//! keeps their inverses per (block, patch), so later sweeps do one multiply-add per loaded value. The kernel
//! is compiled for AVX-512 and for AVX2+FMA and chosen at run time (a portable fallback otherwise). With
//! AVX-512 the table is also kept in IEEE half precision, and the later sweeps read that copy (half the bytes)
//! as a filter, in two phases: first every block's approximate scores, with a rigorous error bound, give per
//! block an upper bound on its best score and per patch a lower bound on the sweep's best score; then only the
//! blocks whose upper bound reaches that lower bound (one or two in 157 per sweep) are recomputed exactly in
//! f32, in block order, so the selected atoms, and the result, are bitwise those of the f32 kernel (set
//! `CODEDCAM_NO_HALF` to compare). Where the processor has AVX512-FP16 (Sapphire Rapids and later) the
//! approximate scores are multiply-adds in half precision too (`vfmadd231ph`, 32 lanes, a wider but still
//! rigorous bound; `CODEDCAM_NO_FP16` turns it off), blocked for the L1 cache: the rows of a group of about
//! seven patch positions (all patterns, ~30 KiB) serve every patch of the band before the next group, the
//! partial sums wait in half precision, and the last group reduces them to one bound per (patch, block). The
//! tables and the per-thread buffers start on cache lines and ask Linux for transparent huge pages, since
//! their rows are read at random a few KiB apart. Masks with many distinct
//! patterns (random or real-valued masks) take the direct path: each patch's `A_p` is computed into a
//! per-thread buffer and the same kernel runs on it.
//!
//! Measured figures (the `codedcam bench reconstruct` case, 450×300, T = 36, K = 10 000, M = 7, stride 1,
//! sparsity 10: 130 536 patches, 1.28 TFLOP of correlations) are in the README.
//!
//! Each patch is solved independently of the others, and each pixel's sum of overlapping estimates is formed
//! in an order fixed by the patch grid (the patches of one grid row left to right into a strip, the strips top
//! to bottom), so the result is bitwise identical for any number of threads, and a tile reaching `M − 1`
//! pixels beyond its core reconstructs the core bitwise as the whole image does ([`reconstruct_tile`]).

use crate::dict::Dictionary;
use crate::patch::{average_in_place, check_shape, PatchGrid};
use crate::video::{check_finite, fmt_shape, Video};
use crate::{Error, Result};
use ndarray::{Array3, ArrayView2, ArrayView3, ArrayViewMut3};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Atoms per block of the correlation kernel.
const BK: usize = 64;
/// Columns of `A_p` whose squared norm is at most this are treated as invisible and never selected.
///
/// ```
/// assert!(codedcam::solve::patch_sparse::MIN_COLUMN_NORM_SQ < 1e-6);
/// ```
pub const MIN_COLUMN_NORM_SQ: f32 = 1e-10;
/// Largest number of distinct temporal patterns for which the gathered table is built.
const MAX_TABLE_PATTERNS: usize = 96;
/// Patches solved in lock-step per band (rounded up to whole rows of patches).
const BAND_PATCHES: usize = 512;
/// Largest number of patch rows in a band.
const MAX_BAND_ROWS: usize = 16;
/// Largest gathered table, in bytes.
const MAX_TABLE_BYTES: usize = 1 << 30;

/// The stopping tolerance `ε` of OMP on the data residual of a patch.
///
/// ```
/// use codedcam::solve::patch_sparse::Tolerance;
/// assert_eq!(Tolerance::Relative(0.5).epsilon(4.0), 1.0);
/// assert_eq!(Tolerance::Absolute(0.5).epsilon(4.0), 0.5);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tolerance {
    /// Stop when `‖A_p α − I_p‖ ≤ ρ·‖I_p‖` (so `ε = ρ²·‖I_p‖²`).
    Relative(f32),
    /// Stop when `‖A_p α − I_p‖² ≤ ε` (the paper's `ε`, in squared coded-image units).
    Absolute(f32),
}

impl Tolerance {
    /// The bound `ε` on the squared residual norm for a patch whose coded values have squared norm `norm_sq`.
    ///
    /// ```
    /// assert_eq!(codedcam::solve::patch_sparse::Tolerance::Relative(0.5).epsilon(8.0), 2.0);
    /// ```
    pub fn epsilon(&self, norm_sq: f64) -> f64 {
        match *self {
            Tolerance::Relative(r) => (r as f64) * (r as f64) * norm_sq,
            Tolerance::Absolute(e) => e as f64,
        }
    }
}

/// Parameters of [`reconstruct`].
///
/// ```
/// let p = codedcam::solve::PatchSparseParams::default();
/// assert_eq!((p.sparsity, p.stride), (10, 1));
/// assert!(p.validate().is_ok());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PatchSparseParams {
    /// Largest number of atoms per patch (OMP stops there at the latest).
    pub sparsity: usize,
    /// OMP stops as soon as the residual is within this tolerance.
    pub tolerance: Tolerance,
    /// Distance between neighbouring patches, `1..=M`; the last row and column of patches always touch the
    /// border.
    pub stride: usize,
    /// Worker threads: `None` runs on the current rayon pool (use `pool.install` to choose one), `Some(n)`
    /// builds a pool of `n` threads for this call.
    pub threads: Option<usize>,
    /// The observer is called each time another `progress_interval` patches are done (and at the end).
    pub progress_interval: usize,
}

impl Default for PatchSparseParams {
    fn default() -> Self {
        PatchSparseParams {
            sparsity: 10,
            tolerance: Tolerance::Relative(1e-3),
            stride: 1,
            threads: None,
            progress_interval: 1000,
        }
    }
}

/// [`PatchSparseParams`] after validation.
///
/// ```
/// let v = codedcam::solve::PatchSparseParams::default().validate().unwrap();
/// assert_eq!(v.params().sparsity, 10);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ValidPatchSparseParams(PatchSparseParams);

impl ValidPatchSparseParams {
    /// The validated parameters.
    ///
    /// ```
    /// let v = codedcam::solve::PatchSparseParams::default().validate().unwrap();
    /// assert_eq!(v.params().stride, 1);
    /// ```
    pub fn params(&self) -> &PatchSparseParams {
        &self.0
    }
}

impl PatchSparseParams {
    /// Checks every setting (the stride against the patch size is checked once the dictionary is known).
    ///
    /// ```
    /// let mut p = codedcam::solve::PatchSparseParams::default();
    /// p.sparsity = 0;
    /// assert!(p.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<ValidPatchSparseParams> {
        if self.sparsity == 0 || self.sparsity > 255 {
            return Err(Error::param(
                "sparsity",
                format!("must be in 1..=255 atoms, got {}", self.sparsity),
            ));
        }
        let tol_ok = match self.tolerance {
            Tolerance::Relative(r) => r.is_finite() && r >= 0.0,
            Tolerance::Absolute(e) => e.is_finite() && e >= 0.0,
        };
        if !tol_ok {
            return Err(Error::param(
                "tolerance",
                format!("must be finite and non-negative, got {:?}", self.tolerance),
            ));
        }
        if self.stride == 0 {
            return Err(Error::param("stride", "must be at least 1, got 0"));
        }
        if self.threads == Some(0) {
            return Err(Error::param("threads", "must be at least 1 (or unset)"));
        }
        if self.progress_interval == 0 {
            return Err(Error::param("progress_interval", "must be at least 1"));
        }
        Ok(ValidPatchSparseParams(self.clone()))
    }
}

/// Progress report passed to the observer.
///
/// ```
/// let p = codedcam::solve::Progress { done: 3, total: 4 };
/// assert!(p.done <= p.total);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// Patches finished so far.
    pub done: usize,
    /// Patches in all.
    pub total: usize,
}

/// Mask pixels that are never open (all sub-frames 0): not an error, but those pixels carry no measurement.
///
/// ```
/// let w = codedcam::solve::NeverOpen { count: 1, first: (0, 2) };
/// assert_eq!(w.first, (0, 2));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NeverOpen {
    /// Number of such pixels.
    pub count: usize,
    /// The first one, `(y, x)`, in row-major order.
    pub first: (usize, usize),
}

/// How the patch sensing matrices were formed.
///
/// ```
/// let s = codedcam::solve::SensingPath::Table { patterns: 4 };
/// assert_ne!(s, codedcam::solve::SensingPath::Direct);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensingPath {
    /// Gathered from a precomputed table over the mask's distinct temporal patterns.
    Table {
        /// Number of distinct temporal patterns in the mask.
        patterns: usize,
    },
    /// Computed per patch (many distinct patterns, e.g. a random or real-valued mask).
    Direct,
}

/// What [`reconstruct`] did.
///
/// ```
/// # use codedcam::solve::*;
/// # let info = PatchSparseInfo { patches: 2, mean_atoms: 3.0, correlation_passes: 6, correlation_flops: 1.0,
/// #     elapsed: std::time::Duration::ZERO, never_open: None, sensing: SensingPath::Direct };
/// assert!(info.mean_atoms <= 10.0);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PatchSparseInfo {
    /// Patches solved.
    pub patches: usize,
    /// Mean number of atoms per patch.
    pub mean_atoms: f64,
    /// Correlation sweeps `A_pᵀ r` over all atoms, summed over patches.
    pub correlation_passes: u64,
    /// Floating-point operations of those correlations, `2·M²·K` per sweep (the kernel also accumulates the
    /// column norms in the same sweep, which this count leaves out).
    pub correlation_flops: f64,
    /// Wall-clock time of the whole call.
    pub elapsed: Duration,
    /// Pixels whose shutter never opens, if any.
    pub never_open: Option<NeverOpen>,
    /// How the sensing matrices were formed.
    pub sensing: SensingPath,
}

/// Observer of progress; called from worker threads, so it must be `Sync`.
///
/// ```
/// use std::sync::atomic::{AtomicUsize, Ordering};
/// let last = AtomicUsize::new(0);
/// let f = |p: codedcam::solve::Progress| { last.fetch_max(p.done, Ordering::Relaxed); };
/// let obs: codedcam::solve::patch_sparse::Observer<'_> = &f;
/// obs(codedcam::solve::Progress { done: 5, total: 9 });
/// assert_eq!(last.load(Ordering::Relaxed), 5);
/// ```
pub type Observer<'a> = &'a (dyn Fn(Progress) + Sync);

/// Reconstructs a video `(T, H, W)` from a coded image `(H, W)`, its mask `(T, H, W)` (binary or real-valued
/// in `[0, 1]`) and a dictionary of `T × M × M` atoms.
///
/// ```
/// use codedcam::dict::Dictionary;
/// use codedcam::solve::{patch_sparse, PatchSparseParams};
/// use ndarray::{Array2, Array3};
/// // 2 sub-frames, 2x2 patches, 3 atoms; a mask open on frame 0 on the left column, frame 1 on the right.
/// let atoms = Array2::from_shape_fn((3, 8), |(k, i)| ((k * 8 + i) % 5) as f32 + 1.0);
/// let d = Dictionary::normalized(atoms, 2, 2).unwrap();
/// let mask = Array3::from_shape_fn((2, 3, 3), |(t, _, x)| if (x % 2 == 0) == (t == 0) { 1.0 } else { 0.0 });
/// let coded = Array2::from_elem((3, 3), 0.5);
/// let (video, info) = patch_sparse::reconstruct(mask.view(), coded.view(), &d,
///     &PatchSparseParams::default(), None).unwrap();
/// assert_eq!(video.dim(), (2, 3, 3));
/// assert_eq!(info.patches, 4);
/// assert!(video.iter().all(|v| v.is_finite()));
/// ```
pub fn reconstruct(
    mask: ArrayView3<'_, f32>,
    coded: ArrayView2<'_, f32>,
    dict: &Dictionary,
    params: &PatchSparseParams,
    observer: Option<Observer<'_>>,
) -> Result<(Video, PatchSparseInfo)> {
    let mut out = Array3::zeros(mask.raw_dim());
    let info = reconstruct_into(mask, coded, dict, params, observer, out.view_mut())?;
    Ok((out, info))
}

/// [`reconstruct`] into a caller-provided `(T, H, W)` buffer (overwritten).
///
/// ```
/// use codedcam::dict::Dictionary;
/// use codedcam::solve::{patch_sparse, PatchSparseParams};
/// let d = Dictionary::normalized(ndarray::Array2::ones((2, 4)), 1, 2).unwrap();
/// let mask = ndarray::Array3::<f32>::ones((1, 2, 2));
/// let coded = ndarray::Array2::<f32>::ones((2, 2));
/// let mut out = ndarray::Array3::<f32>::zeros((1, 2, 2));
/// patch_sparse::reconstruct_into(mask.view(), coded.view(), &d, &PatchSparseParams::default(), None,
///     out.view_mut()).unwrap();
/// assert!((out[[0, 1, 1]] - 1.0).abs() < 1e-5);
/// ```
pub fn reconstruct_into(
    mask: ArrayView3<'_, f32>,
    coded: ArrayView2<'_, f32>,
    dict: &Dictionary,
    params: &PatchSparseParams,
    observer: Option<Observer<'_>>,
    out: ArrayViewMut3<'_, f32>,
) -> Result<PatchSparseInfo> {
    reconstruct_atoms_into(
        mask,
        coded,
        dict.atoms(),
        dict.frames(),
        dict.patch(),
        params,
        observer,
        out,
    )
}

/// [`reconstruct`] from a raw `(K, T·M·M)` atom matrix (one time-major atom per row), which need not be
/// unit-norm (the columns of `A_p` are normalised anyway); it is checked for NaN and infinity.
///
/// ```
/// use codedcam::solve::{patch_sparse, PatchSparseParams};
/// let mut atoms = ndarray::Array2::<f32>::ones((2, 4));
/// let mask = ndarray::Array3::<f32>::ones((1, 2, 2));
/// let coded = ndarray::Array2::<f32>::ones((2, 2));
/// let mut out = ndarray::Array3::<f32>::zeros((1, 2, 2));
/// let p = PatchSparseParams::default();
/// assert!(patch_sparse::reconstruct_atoms_into(mask.view(), coded.view(), atoms.view(), 1, 2, &p, None,
///     out.view_mut()).is_ok());
/// atoms[[1, 3]] = f32::NAN;
/// assert!(patch_sparse::reconstruct_atoms_into(mask.view(), coded.view(), atoms.view(), 1, 2, &p, None,
///     out.view_mut()).is_err());
/// ```
#[allow(clippy::too_many_arguments)]
pub fn reconstruct_atoms_into(
    mask: ArrayView3<'_, f32>,
    coded: ArrayView2<'_, f32>,
    atoms: ArrayView2<'_, f32>,
    frames: usize,
    patch: usize,
    params: &PatchSparseParams,
    observer: Option<Observer<'_>>,
    out: ArrayViewMut3<'_, f32>,
) -> Result<PatchSparseInfo> {
    run_atoms(
        mask, coded, atoms, frames, patch, params, observer, out, None,
    )
}

/// Where a tile lies in the whole image, for [`reconstruct_tile`]: its top-left pixel `origin = (y, x)` and
/// the size `image = (H, W)` of the whole image.
///
/// ```
/// let t = codedcam::solve::patch_sparse::Tile { origin: (0, 0), image: (64, 64) };
/// assert_eq!(t.image.0, 64);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tile {
    /// Top-left pixel `(y, x)` of the tile in the whole image.
    pub origin: (usize, usize),
    /// Size `(H, W)` of the whole image.
    pub image: (usize, usize),
}

impl Tile {
    /// The halo a core region needs, in pixels on each side: `M − 1` for patches of side `M`. The tile of a
    /// core `[y0, y1) × [x0, x1)` is `[y0 − (M−1), y1 + (M−1)) × [x0 − (M−1), x1 + (M−1))`, clipped to the
    /// image.
    ///
    /// ```
    /// assert_eq!(codedcam::solve::patch_sparse::Tile::halo(7), 6);
    /// ```
    pub fn halo(patch: usize) -> usize {
        patch.saturating_sub(1)
    }
}

/// Reconstructs one tile of a larger image on its own, with the whole image's patch grid (see
/// [`PatchGrid::within`]): `mask` `(T, h, w)` and `coded` `(h, w)` are the tile's part of the whole mask and
/// coded image. Over the tile's core (the pixels at least [`Tile::halo`] away from a tile edge that is not
/// an image edge) the result is bitwise the whole-image [`reconstruct`] estimate there, for any stride and
/// any number of threads: every patch covering a core pixel lies in the tile, each patch is solved the same
/// way, and overlaps are summed in an order fixed by the grid. Outside the core the values are those of the
/// patches inside the tile only (0 where none covers a pixel).
///
/// ```
/// use codedcam::dict::dct::dct3;
/// use codedcam::solve::patch_sparse::{reconstruct, reconstruct_tile, Tile};
/// use codedcam::solve::PatchSparseParams;
/// use ndarray::{s, Array2, Array3};
/// let d = dct3(2, 3).unwrap();
/// let mask = Array3::from_shape_fn((2, 12, 12), |(t, y, x)| ((t + y * 5 + x * 3) % 2) as f32);
/// let coded = Array2::from_shape_fn((12, 12), |(y, x)| ((y * x) % 7) as f32 / 7.0);
/// let p = PatchSparseParams::default();
/// let (whole, _) = reconstruct(mask.view(), coded.view(), &d, &p, None).unwrap();
/// // The core rows 4..8 (all columns) from the tile of rows 2..10 (halo 2).
/// let tile = Tile { origin: (2, 0), image: (12, 12) };
/// let (part, _) = reconstruct_tile(mask.slice(s![.., 2..10, ..]), coded.slice(s![2..10, ..]), &d, &p,
///     &tile, None).unwrap();
/// assert_eq!(part.slice(s![.., 2..6, ..]), whole.slice(s![.., 4..8, ..]));
/// ```
pub fn reconstruct_tile(
    mask: ArrayView3<'_, f32>,
    coded: ArrayView2<'_, f32>,
    dict: &Dictionary,
    params: &PatchSparseParams,
    tile: &Tile,
    observer: Option<Observer<'_>>,
) -> Result<(Video, PatchSparseInfo)> {
    let mut out = Array3::zeros(mask.raw_dim());
    let info = run_atoms(
        mask,
        coded,
        dict.atoms(),
        dict.frames(),
        dict.patch(),
        params,
        observer,
        out.view_mut(),
        Some(tile),
    )?;
    Ok((out, info))
}

#[allow(clippy::too_many_arguments)]
fn run_atoms(
    mask: ArrayView3<'_, f32>,
    coded: ArrayView2<'_, f32>,
    atoms: ArrayView2<'_, f32>,
    frames: usize,
    patch: usize,
    params: &PatchSparseParams,
    observer: Option<Observer<'_>>,
    mut out: ArrayViewMut3<'_, f32>,
    tile: Option<&Tile>,
) -> Result<PatchSparseInfo> {
    let start = Instant::now();
    let params = params.validate()?;
    let p = params.params();
    let (t, h, w) = mask.dim();
    if frames == 0 || patch == 0 {
        return Err(Error::param(
            "dictionary",
            format!("frames and patch size must be positive, got T = {frames}, M = {patch}"),
        ));
    }
    if atoms.ncols() != frames * patch * patch || atoms.nrows() == 0 {
        return Err(Error::shape(
            "dictionary atoms",
            format!(
                "(K >= 1, {}) for T = {frames}, M = {patch}",
                frames * patch * patch
            ),
            fmt_shape(atoms.shape()),
        ));
    }
    if t != frames {
        return Err(Error::shape(
            "mask vs dictionary (sub-frames T)",
            format!("a mask of {frames} sub-frames, as the dictionary's atoms"),
            format!("{t} sub-frames, mask {}", fmt_shape(mask.shape())),
        ));
    }
    check_shape("coded image vs mask (H, W)", &[h, w], coded.shape())?;
    check_shape("output video vs mask", mask.shape(), out.shape())?;
    if p.stride > patch {
        return Err(Error::param(
            "stride",
            format!(
                "must be in 1..={patch} (the patch size) so that patches cover the image, got {}",
                p.stride
            ),
        ));
    }
    if patch > h || patch > w {
        return Err(Error::param(
            "patch",
            format!("the patch size {patch} is larger than the image ({h} x {w})"),
        ));
    }
    check_finite("mask", mask)?;
    if let Some((idx, v)) = mask
        .indexed_iter()
        .find(|(_, &v)| !(0.0..=1.0).contains(&v))
    {
        return Err(Error::param(
            "mask",
            format!("mask values must lie in [0, 1]; found {v} at (t, y, x) = {idx:?}"),
        ));
    }
    check_finite("coded image", coded)?;
    check_finite("dictionary", atoms)?;
    let grid = match tile {
        None => PatchGrid::new(h, w, patch, p.stride)?,
        Some(tl) => PatchGrid::within(tl.image, patch, p.stride, tl.origin, (h, w))?,
    };

    let mut run = || -> Result<PatchSparseInfo> {
        let problem = Problem::new(mask, coded, atoms, patch, p);
        let stats = problem.solve(&grid, observer, out.view_mut());
        let total_patches = grid.len();
        let k = atoms.nrows();
        Ok(PatchSparseInfo {
            patches: total_patches,
            mean_atoms: stats.atoms as f64 / total_patches as f64,
            correlation_passes: stats.passes,
            correlation_flops: stats.passes as f64 * 2.0 * (patch * patch) as f64 * k as f64,
            elapsed: start.elapsed(),
            never_open: problem.never_open,
            sensing: problem.path(),
        })
    };
    match p.threads {
        None => run(),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| Error::param("threads", format!("cannot start {n} threads: {e}")))?
            .install(run),
    }
}

/// Which SIMD kernel runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Isa {
    Avx512,
    Avx2,
    Scalar,
}

fn detect_isa() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("fma") {
            return Isa::Avx512;
        }
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            return Isa::Avx2;
        }
    }
    Isa::Scalar
}

/// The sensing rows of every patch, in blocks of `BK` atoms.
enum Rows {
    /// `table[((b·n + j)·P + pattern)·BK + lane]`.
    Table {
        table: LineBuf<f32>,
        /// The same table in IEEE half precision (AVX-512 only, else empty): later sweeps read it to skip
        /// the blocks that cannot hold a better atom, and recompute the others exactly from `table`.
        half: LineBuf<u16>,
        /// Whether the later sweeps may also multiply in half precision (AVX512-FP16 detected and the table's
        /// values small enough that no half-precision sum can overflow).
        fp16: bool,
        patterns: usize,
    },
    /// The dictionary regrouped as `dt[((b·T + t)·n + j)·BK + lane]`; rows are formed per patch.
    Direct { dt: LineBuf<f32> },
}

struct Problem<'a> {
    mask: ArrayView3<'a, f32>,
    coded: ArrayView2<'a, f32>,
    atoms: ArrayView2<'a, f32>,
    m: usize,
    n: usize,
    nb: usize,
    sparsity: usize,
    tolerance: Tolerance,
    interval: usize,
    isa: Isa,
    rows: Rows,
    /// Pattern index per pixel (table path only), row-major `(H, W)`.
    pattern_of: Vec<u32>,
    never_open: Option<NeverOpen>,
}

#[derive(Default, Clone, Copy)]
struct Stats {
    atoms: u64,
    passes: u64,
}

impl<'a> Problem<'a> {
    fn new(
        mask: ArrayView3<'a, f32>,
        coded: ArrayView2<'a, f32>,
        atoms: ArrayView2<'a, f32>,
        m: usize,
        p: &PatchSparseParams,
    ) -> Self {
        let (t, h, w) = mask.dim();
        let n = m * m;
        let k = atoms.nrows();
        let nb = k.div_ceil(BK);
        // Distinct temporal patterns, and never-open pixels.
        let mut never_open: Option<NeverOpen> = None;
        let mut ids: HashMap<Vec<u32>, u32> = HashMap::new();
        let mut patterns: Vec<Vec<f32>> = Vec::new();
        let mut pattern_of = vec![0u32; h * w];
        let mut too_many = false;
        let mut key = vec![0u32; t];
        for y in 0..h {
            for x in 0..w {
                let mut open = false;
                for ti in 0..t {
                    let v = mask[[ti, y, x]];
                    open |= v != 0.0;
                    // +0.0 for -0.0 so that equal values share a key.
                    key[ti] = (v + 0.0).to_bits();
                }
                if !open {
                    match &mut never_open {
                        Some(no) => no.count += 1,
                        None => {
                            never_open = Some(NeverOpen {
                                count: 1,
                                first: (y, x),
                            })
                        }
                    }
                }
                if too_many {
                    continue;
                }
                let id = match ids.get(&key) {
                    Some(&id) => id,
                    None => {
                        let id = patterns.len() as u32;
                        patterns.push(key.iter().map(|&b| f32::from_bits(b)).collect());
                        ids.insert(key.clone(), id);
                        id
                    }
                };
                pattern_of[y * w + x] = id;
                if patterns.len() > MAX_TABLE_PATTERNS
                    || patterns.len() * n * nb * BK * 4 > MAX_TABLE_BYTES
                {
                    too_many = true;
                }
            }
        }
        let atoms_std = atoms; // rows may be strided; index through the view
        let rows = if !too_many {
            let np = patterns.len();
            let mut table = LineBuf::<f32>::zeroed(nb * n * np * BK);
            table
                .par_chunks_mut(n * np * BK)
                .enumerate()
                .for_each(|(b, blk)| {
                    // The block's atoms regrouped as [t·n + j][lane], so that each row of the table is a
                    // sum of contiguous vectors (per lane in the order of t, as a scalar loop would add).
                    let mut dtb = vec![0f32; t * n * BK];
                    for lane in 0..BK.min(k.saturating_sub(b * BK)) {
                        for (i, &v) in atoms_std.row(b * BK + lane).iter().enumerate() {
                            dtb[i * BK + lane] = v;
                        }
                    }
                    for (pi, pat) in patterns.iter().enumerate() {
                        for j in 0..n {
                            let row = &mut blk[(j * np + pi) * BK..(j * np + pi + 1) * BK];
                            for (ti, &sv) in pat.iter().enumerate() {
                                if sv != 0.0 {
                                    let src = &dtb[(ti * n + j) * BK..(ti * n + j + 1) * BK];
                                    for (d, &x) in row.iter_mut().zip(src) {
                                        *d += sv * x;
                                    }
                                }
                            }
                        }
                    }
                });
            let isa = detect_isa();
            let half = to_half(&table, isa);
            let fp16 = !half.is_empty() && fp16_allowed(&table, n, np);
            Rows::Table {
                table,
                half,
                fp16,
                patterns: np,
            }
        } else {
            pattern_of = Vec::new();
            let mut dt = LineBuf::<f32>::zeroed(nb * t * n * BK);
            dt.par_chunks_mut(t * n * BK)
                .enumerate()
                .for_each(|(b, blk)| {
                    for lane in 0..BK {
                        let kk = b * BK + lane;
                        if kk >= k {
                            break;
                        }
                        let atom = atoms_std.row(kk);
                        for i in 0..t * n {
                            blk[i * BK + lane] = atom[i];
                        }
                    }
                });
            Rows::Direct { dt }
        };
        Problem {
            mask,
            coded,
            atoms,
            m,
            n,

            nb,
            sparsity: p.sparsity,
            tolerance: p.tolerance,
            interval: p.progress_interval,
            isa: detect_isa(),
            rows,
            pattern_of,
            never_open,
        }
    }

    fn path(&self) -> SensingPath {
        match &self.rows {
            Rows::Table { patterns, .. } => SensingPath::Table {
                patterns: *patterns,
            },
            Rows::Direct { .. } => SensingPath::Direct,
        }
    }

    /// Solves every patch and writes the averaged video into `out`.
    ///
    /// The sum behind each pixel's average is formed in an order fixed by the patch grid alone: the estimates
    /// of one row of patches are added left to right into a strip of that row (starting from zero), and the
    /// strips are added top to bottom into `out`. A pixel's sum therefore involves only the patches that
    /// cover it, in the same order, whatever the image around it: the estimate of a tile that holds every
    /// patch covering its core is bitwise that of the whole image there (see [`reconstruct_tile`]). Bands of
    /// rows are solved in parallel; the strips are added in order, sub-frames in parallel.
    fn solve(
        &self,
        grid: &PatchGrid,
        observer: Option<Observer<'_>>,
        mut out: ArrayViewMut3<'_, f32>,
    ) -> Stats {
        let (t, _h, w) = self.mask.dim();
        let m = self.m;
        out.fill(0.0);
        let rows = grid.rows();
        let ncols = grid.cols().len();
        let total = grid.len();
        let done = AtomicUsize::new(0);
        // Bands of patch rows solved in lock-step (more patches share each block of the table).
        let band = BAND_PATCHES.div_ceil(ncols).clamp(1, MAX_BAND_ROWS);
        let bands: Vec<&[usize]> = rows.chunks(band).collect();
        // Bands per parallel step: enough that a thread seldom waits for the slowest band of a step.
        let chunk = (8 * rayon::current_num_threads()).max(1);
        let mut stats = Stats::default();
        let row_len = t * m * w;
        // Scratch and strips are reused from band to band: allocating them anew each time costs page faults
        // wherever large allocations go straight to mmap (e.g. with MALLOC_TRIM_THRESHOLD_ set, as Dask
        // workers do).
        let scratches: std::sync::Mutex<Vec<Scratch>> = std::sync::Mutex::new(Vec::new());
        let take = || {
            scratches
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .pop()
                .unwrap_or_else(|| Scratch::new(self, band * ncols))
        };
        let give = |s: Scratch| scratches.lock().unwrap_or_else(|e| e.into_inner()).push(s);
        let mut spare: Vec<Vec<f32>> = Vec::new();
        for band_chunk in bands.chunks(chunk) {
            let mut strips: Vec<Vec<f32>> = (0..band_chunk.len())
                .map(|_| spare.pop().unwrap_or_default())
                .collect();
            let band_stats: Vec<Stats> = band_chunk
                .par_iter()
                .zip(strips.par_iter_mut())
                .map(|(ys, strip)| {
                    // One strip (T, M, W) per row of patches.
                    strip.clear();
                    strip.resize(ys.len() * row_len, 0.0);
                    let mut scratch = take();
                    let st = self.solve_band(grid, ys, &mut scratch, strip);
                    give(scratch);
                    let np = ys.len() * ncols;
                    let before = done.fetch_add(np, Ordering::Relaxed);
                    let now = before + np;
                    if let Some(obs) = observer {
                        if now / self.interval > before / self.interval || now == total {
                            obs(Progress { done: now, total });
                        }
                    }
                    st
                })
                .collect();
            for st in &band_stats {
                stats.atoms += st.atoms;
                stats.passes += st.passes;
            }
            out.axis_iter_mut(ndarray::Axis(0))
                .into_par_iter()
                .enumerate()
                .for_each(|(ti, mut frame)| {
                    for (ys, strip) in band_chunk.iter().zip(&strips) {
                        for (r, &y0) in ys.iter().enumerate() {
                            for y in 0..m {
                                let base = r * row_len + (ti * m + y) * w;
                                let src = &strip[base..base + w];
                                let mut dst = frame.row_mut(y0 + y);
                                for (d, s) in dst.iter_mut().zip(src) {
                                    *d += *s;
                                }
                            }
                        }
                    }
                });
            spare.extend(strips);
        }
        average_in_place(out, &grid.coverage());
        stats
    }

    /// Solves the patches of the rows `ys` (a band), adding each row's estimates into its strip
    /// `(T, M, W)` of `strips` (one after the other, in the order of `ys`).
    fn solve_band(
        &self,
        grid: &PatchGrid,
        ys: &[usize],
        s: &mut Scratch,
        strips: &mut [f32],
    ) -> Stats {
        let n = self.n;
        let m = self.m;
        let cols = grid.cols();
        let nc = cols.len();
        let mut stats = Stats::default();
        let row_len = strips.len() / ys.len();
        match &self.rows {
            Rows::Table {
                table,
                half,
                fp16,
                patterns,
            } => {
                let np = *patterns;
                let w = self.mask.dim().2;
                for (r, &y0) in ys.iter().enumerate() {
                    for (c, &x0) in cols.iter().enumerate() {
                        let p = r * nc + c;
                        for y in 0..m {
                            for x in 0..m {
                                let pat = self.pattern_of[(y0 + y) * w + x0 + x] as usize;
                                s.offs[p * n + y * m + x] =
                                    ((y * m + x) * np + pat) as u32 * BK as u32;
                            }
                        }
                        self.init_patch(s, p, y0, x0);
                    }
                }
                let bstride = n * np * BK;
                stats = self.omp_group(s, ys.len() * nc, table, half, *fp16, bstride);
                for (r, strip) in strips.chunks_mut(row_len).enumerate() {
                    for (c, &x0) in cols.iter().enumerate() {
                        self.add_estimate(s, r * nc + c, x0, strip);
                    }
                }
            }
            Rows::Direct { dt } => {
                for (&y0, strip) in ys.iter().zip(strips.chunks_mut(row_len)) {
                    for &x0 in cols.iter() {
                        self.build_direct(dt, s, y0, x0);
                        for j in 0..n {
                            s.offs[j] = (j * BK) as u32;
                        }
                        self.init_patch(s, 0, y0, x0);
                        let rows_buf = std::mem::take(&mut s.direct);
                        let st = self.omp_group(s, 1, &rows_buf, &[], false, n * BK);
                        s.direct = rows_buf;
                        stats.atoms += st.atoms;
                        stats.passes += st.passes;
                        self.add_estimate(s, 0, x0, strip);
                    }
                }
            }
        }
        stats
    }

    /// Adds the estimate `D·α` of the patch in slot `p` (at column `x0`) into its row's strip `(T, M, W)`.
    fn add_estimate(&self, s: &mut Scratch, p: usize, x0: usize, strip: &mut [f32]) {
        let n = self.n;
        let m = self.m;
        let t = self.mask.dim().0;
        let w = strip.len() / (t * m);
        let cap = self.sparsity;
        let est = &mut s.est;
        est.iter_mut().for_each(|v| *v = 0.0);
        let nsel = s.nsel[p] as usize;
        for i in 0..nsel {
            let kk = s.sel[p * cap + i] as usize;
            let a = s.alpha[p * cap + i] as f32;
            // The next atom (a few KiB of a dictionary larger than the caches) is brought in meanwhile.
            if i + 1 < nsel {
                if let Some(x) = self.atoms.row(s.sel[p * cap + i + 1] as usize).as_slice() {
                    for v in x.iter().step_by(16) {
                        prefetch(v);
                    }
                }
            }
            let atom = self.atoms.row(kk);
            match atom.as_slice() {
                Some(x) => axpy(self.isa, a, x, est),
                None => {
                    for (e, &d) in est.iter_mut().zip(atom.iter()) {
                        *e += a * d;
                    }
                }
            }
        }
        for ti in 0..t {
            for y in 0..m {
                let base = (ti * m + y) * w + x0;
                let dst = &mut strip[base..base + m];
                let src = &est[ti * n + y * m..ti * n + y * m + m];
                for (d, v) in dst.iter_mut().zip(src) {
                    *d += *v;
                }
            }
        }
    }

    /// Computes the patch's rows of `A_p` into `s.direct` (`[b][j][lane]`).
    fn build_direct(&self, dt: &[f32], s: &mut Scratch, y0: usize, x0: usize) {
        let (t, _, _) = self.mask.dim();
        let n = self.n;
        let m = self.m;
        let buf = &mut s.direct;
        buf.iter_mut().for_each(|v| *v = 0.0);
        for y in 0..m {
            for x in 0..m {
                let j = y * m + x;
                for ti in 0..t {
                    let sv = self.mask[[ti, y0 + y, x0 + x]];
                    if sv == 0.0 {
                        continue;
                    }
                    for b in 0..self.nb {
                        let src = &dt[((b * t + ti) * n + j) * BK..((b * t + ti) * n + j + 1) * BK];
                        let dst = &mut buf[(b * n + j) * BK..(b * n + j + 1) * BK];
                        for (d, v) in dst.iter_mut().zip(src) {
                            *d += sv * *v;
                        }
                    }
                }
            }
        }
    }

    fn init_patch(&self, s: &mut Scratch, p: usize, y0: usize, x0: usize) {
        let n = self.n;
        let m = self.m;
        let mut nsq = 0f64;
        for y in 0..m {
            for x in 0..m {
                let v = self.coded[[y0 + y, x0 + x]];
                s.y[p * n + y * m + x] = v;
                s.r[p * n + y * m + x] = v;
                nsq += (v as f64) * (v as f64);
            }
        }
        s.eps[p] = self.tolerance.epsilon(nsq);
        s.nsel[p] = 0;
        s.rnorm[p] = nsq;
    }

    /// Runs OMP in lock-step for patches `0..g` of the scratch, whose rows are at `blocks[b·bstride + offs]`.
    fn omp_group(
        &self,
        s: &mut Scratch,
        g: usize,
        blocks: &[f32],
        half: &[u16],
        fp16: bool,
        bstride: usize,
    ) -> Stats {
        let n = self.n;
        let cap = self.sparsity;
        let mut stats = Stats::default();
        s.active.clear();
        for p in 0..g {
            if s.rnorm[p] > s.eps[p] && s.rnorm[p] > 0.0 {
                s.active.push(p as u32);
            }
        }
        let mut first = true;
        while !s.active.is_empty() {
            for &p in &s.active {
                s.best[p as usize] = (0.0, u32::MAX);
            }
            stats.passes += s.active.len() as u64;
            let pass = Pass {
                g: s.g,
                blocks,
                bstride,
                nb: self.nb,
                n,
                cap,
                offs: &s.offs,
                r: &s.r,
                sel: &s.sel,
                nsel: &s.nsel,
                active: &s.active,
            };
            if !first && !half.is_empty() && self.isa == Isa::Avx512 {
                #[cfg(target_arch = "x86_64")]
                if fp16 {
                    // SAFETY: `half` is only built when AVX-512 was detected at run time, and `fp16` only
                    // when AVX512-FP16 and AVX512-BW were.
                    unsafe {
                        half_residuals(
                            &s.active,
                            n,
                            &s.r,
                            &s.rnorm,
                            &s.offs,
                            &mut s.r16,
                            &mut s.offs_act,
                            &mut s.rn,
                        );
                        pass.run_avx512_half::<true>(
                            HalfInputs {
                                half,
                                r16: &s.r16,
                                offs_act: &s.offs_act,
                                rnorm: &s.rnorm,
                                invn: &s.invn,
                                sinvn: &s.sinvn,
                                smax: &s.smax,
                                sinv16: &s.sinv16,
                                rn: &s.rn,
                            },
                            &mut s.best,
                            &mut s.bup,
                            &mut s.lb,
                            HalfBuffers {
                                cands: &mut s.cands,
                                acc16: &mut s.acc16,
                                out16: &mut s.out16,
                                out32: &mut s.out32,
                            },
                        )
                    };
                } else {
                    // SAFETY: `half` is only built when AVX-512 was detected at run time.
                    unsafe {
                        pass.run_avx512_half::<false>(
                            HalfInputs {
                                half,
                                r16: &[],
                                offs_act: &[],
                                rnorm: &s.rnorm,
                                invn: &s.invn,
                                sinvn: &s.sinvn,
                                smax: &s.smax,
                                sinv16: &[],
                                rn: &[],
                            },
                            &mut s.best,
                            &mut s.bup,
                            &mut s.lb,
                            HalfBuffers {
                                cands: &mut s.cands,
                                acc16: &mut [],
                                out16: &mut [],
                                out32: &mut [],
                            },
                        )
                    };
                }
            } else {
                // The first sweep also fills the square roots of the norms that the half-precision sweeps
                // read (while each block's norms are in the cache).
                let roots = Roots {
                    full: &mut s.sinvn,
                    half: &mut s.sinv16,
                    smax: &mut s.smax,
                };
                pass.run(self.isa, first, &mut s.best, &mut s.invn, roots);
            }
            first = false;
            // OMP update for every active patch.
            // The selected columns are read from tables far larger than the caches: their rows are
            // prefetched a few patches ahead. The patches that go on are kept in place, in order (slot
            // `kept <= i`, so the entries still to be read are untouched).
            let mut active = std::mem::take(&mut s.active);
            let mut kept = 0;
            for i in 0..active.len() {
                if let Some(&q) = active.get(i + 4) {
                    let kk = s.best[q as usize].1;
                    if kk != u32::MAX {
                        let (b, lane) = (kk as usize / BK, kk as usize % BK);
                        let q = q as usize;
                        for &o in &s.offs[q * n..(q + 1) * n] {
                            prefetch(&blocks[b * bstride + o as usize + lane]);
                        }
                    }
                }
                let p = active[i];
                if self.omp_update(s, p as usize, blocks, bstride) {
                    active[kept] = p;
                    kept += 1;
                }
            }
            active.truncate(kept);
            s.active = active;
        }
        for p in 0..g {
            stats.atoms += s.nsel[p] as u64;
        }
        stats
    }

    /// Adds the best atom of patch `p` (if any), re-solves the least squares, updates the residual. Returns
    /// whether the patch goes on.
    #[allow(clippy::needless_range_loop)] // triangular solves read clearer with indices
    fn omp_update(&self, s: &mut Scratch, p: usize, blocks: &[f32], bstride: usize) -> bool {
        let n = self.n;
        let cap = self.sparsity;
        let (score, kk) = s.best[p];
        let i = s.nsel[p] as usize;
        if kk == u32::MAX || score as f64 <= 1e-12 * s.rnorm[p] {
            return false;
        }
        let kk = kk as usize;
        let (b, lane) = (kk / BK, kk % BK);
        // The column, normalised, in f64.
        let col = &mut s.cols[(p * cap + i) * n..(p * cap + i + 1) * n];
        let mut nu2 = 0f64;
        for j in 0..n {
            let v = blocks[b * bstride + s.offs[p * n + j] as usize + lane] as f64;
            col[j] = v;
            nu2 += v * v;
        }
        if nu2 <= MIN_COLUMN_NORM_SQ as f64 {
            return false;
        }
        let nu = nu2.sqrt();
        col.iter_mut().for_each(|v| *v /= nu);
        // Cholesky update: L w = Â_Iᵀ â, d = 1 - wᵀw.
        let lbase = p * cap * cap;
        let cols_p = &s.cols[p * cap * n..(p * cap + i + 1) * n];
        let (prev, newc) = cols_p.split_at(i * n);
        let mut wsq = 0f64;
        for a in 0..i {
            let g: f64 = prev[a * n..(a + 1) * n]
                .iter()
                .zip(newc)
                .map(|(x, y)| x * y)
                .sum();
            let mut v = g;
            for c in 0..a {
                v -= s.chol[lbase + a * cap + c] * s.chol[lbase + i * cap + c];
            }
            v /= s.chol[lbase + a * cap + a];
            s.chol[lbase + i * cap + a] = v;
            wsq += v * v;
        }
        let d = 1.0 - wsq;
        if d <= 1e-10 {
            return false;
        }
        s.chol[lbase + i * cap + i] = d.sqrt();
        let ybase = p * n;
        let rhs: f64 = newc
            .iter()
            .zip(&s.y[ybase..ybase + n])
            .map(|(c, &y)| c * y as f64)
            .sum();
        s.rhs[p * cap + i] = rhs;
        s.sel[p * cap + i] = kk as u32;
        s.nu[p * cap + i] = nu;
        s.invn[(b * s.g + p) * BK + lane] = 0.0;
        if let Some(v) = s.sinvn.get_mut((b * s.g + p) * BK + lane) {
            *v = 0.0;
        }
        if let Some(v) = s.sinv16.get_mut((b * s.g + p) * BK + lane) {
            *v = 0;
        }
        let nsel = i + 1;
        s.nsel[p] = nsel as u8;
        // Solve L Lᵀ γ = rhs.
        let gam = &mut s.gamma[..nsel];
        for a in 0..nsel {
            let mut v = s.rhs[p * cap + a];
            for c in 0..a {
                v -= s.chol[lbase + a * cap + c] * gam[c];
            }
            gam[a] = v / s.chol[lbase + a * cap + a];
        }
        for a in (0..nsel).rev() {
            let mut v = gam[a];
            for c in a + 1..nsel {
                v -= s.chol[lbase + c * cap + a] * gam[c];
            }
            gam[a] = v / s.chol[lbase + a * cap + a];
        }
        // Residual.
        let mut rn = 0f64;
        let cols_p = &s.cols[p * cap * n..(p * cap + nsel) * n];
        for j in 0..n {
            let mut v = s.y[ybase + j] as f64;
            for a in 0..nsel {
                v -= gam[a] * cols_p[a * n + j];
            }
            s.r[ybase + j] = v as f32;
            rn += v * v;
        }
        s.rnorm[p] = rn;
        for a in 0..nsel {
            s.alpha[p * cap + a] = gam[a] / s.nu[p * cap + a];
        }
        nsel < cap && rn > s.eps[p]
    }
}

/// Per-thread working memory, reused across rows of patches.
struct Scratch {
    offs: Vec<u32>,
    y: Vec<f32>,
    r: Vec<f32>,
    /// The residuals of the active patches scaled to unit norm, in IEEE half precision, each value twice
    /// (one 32-bit broadcast fills a vector), `[active patch][j]` (the AVX512-FP16 sweep).
    r16: Vec<u32>,
    /// The row offsets `offs` of the active patches, `[active patch][j]` (the AVX512-FP16 sweep).
    offs_act: Vec<u32>,
    /// Per active patch, its 64 half-precision partial correlations with the block in use (the AVX512-FP16
    /// sweep).
    acc16: Vec<Acc16>,
    /// Per (block, active patch), `[block][active]`: an upper bound on the block's best score
    /// (half-precision sweeps).
    bup: Vec<f32>,
    /// Per active patch: a lower bound on the best score of the sweep.
    lb: Vec<f32>,
    eps: Vec<f64>,
    rnorm: Vec<f64>,
    nsel: Vec<u8>,
    sel: Vec<u32>,
    alpha: Vec<f64>,
    nu: Vec<f64>,
    rhs: Vec<f64>,
    cols: Vec<f64>,
    chol: Vec<f64>,
    gamma: Vec<f64>,
    best: Vec<(f32, u32)>,
    /// Inverse squared column norms `1/ν²`, `[block][patch][lane]` (0 for invisible or selected atoms).
    invn: LineBuf<f32>,
    /// `√invn`, filled after the first sweep for the half-precision sweeps.
    sinvn: LineBuf<f32>,
    /// `√invn` in half precision (the AVX512-FP16 sweep, instead of `sinvn`).
    sinv16: LineBuf<u16>,
    /// The largest `√invn` of each (block, patch), `[block][patch]`, filled with `sinvn` or `sinv16`.
    smax: Vec<f32>,
    /// `‖r‖` per active patch (the AVX512-FP16 sweep).
    rn: Vec<f32>,
    /// Per active patch, the largest approximate normalised correlation of the block in use, in half
    /// precision and in f32 (the AVX512-FP16 sweep; padded to whole vectors).
    out16: Vec<u16>,
    out32: Vec<f32>,
    /// Patches in the current group (the stride of `invn`).
    g: usize,
    active: Vec<u32>,
    /// The blocks to recompute exactly in a half-precision sweep.
    cands: Vec<(u32, u32)>,
    est: Vec<f32>,
    direct: LineBuf<f32>,
}

impl Scratch {
    fn new(pb: &Problem<'_>, g: usize) -> Self {
        let n = pb.n;
        let cap = pb.sparsity;
        let t = pb.mask.dim().0;
        let direct = match pb.rows {
            Rows::Direct { .. } => LineBuf::<f32>::zeroed(pb.nb * n * BK),
            Rows::Table { .. } => LineBuf::default(),
        };
        Scratch {
            offs: vec![0; g * n],
            y: vec![0.0; g * n],
            r: vec![0.0; g * n],
            r16: vec![0; g * n],
            offs_act: vec![0; g * n],
            acc16: vec![Acc16([0; BK]); g],
            bup: vec![0.0; g * pb.nb],
            lb: vec![0.0; g],
            eps: vec![0.0; g],
            rnorm: vec![0.0; g],
            nsel: vec![0; g],
            sel: vec![0; g * cap],
            alpha: vec![0.0; g * cap],
            nu: vec![0.0; g * cap],
            rhs: vec![0.0; g * cap],
            cols: vec![0.0; g * cap * n],
            chol: vec![0.0; g * cap * cap],
            gamma: vec![0.0; cap],
            best: vec![(0.0, u32::MAX); g],
            invn: LineBuf::<f32>::zeroed(g * pb.nb * BK),
            sinvn: match pb.rows {
                Rows::Table {
                    ref half,
                    fp16: false,
                    ..
                } if !half.is_empty() => LineBuf::<f32>::zeroed(g * pb.nb * BK),
                _ => LineBuf::default(),
            },
            sinv16: match pb.rows {
                Rows::Table {
                    ref half,
                    fp16: true,
                    ..
                } if !half.is_empty() => LineBuf::<u16>::zeroed(g * pb.nb * BK),
                _ => LineBuf::default(),
            },
            rn: vec![0.0; g],
            out16: vec![0; g.next_multiple_of(16)],
            out32: vec![0.0; g.next_multiple_of(16)],
            smax: match pb.rows {
                Rows::Table { ref half, .. } if !half.is_empty() => vec![0f32; g * pb.nb],
                _ => Vec::new(),
            },
            g,
            active: Vec::with_capacity(g),
            cands: Vec::new(),
            est: vec![0.0; t * n],
            direct,
        }
    }
}

/// Where the first sweep writes `√(1/q)` for the half-precision sweeps: `full` (f32) or `half` (IEEE half,
/// AVX512-FP16), and the largest per (block, patch) into `smax`; all empty when no half-precision sweep
/// follows.
struct Roots<'a> {
    full: &'a mut [f32],
    half: &'a mut [u16],
    smax: &'a mut [f32],
}

/// One correlation sweep over all atom blocks for the active patches.
struct Pass<'s> {
    g: usize,
    blocks: &'s [f32],
    bstride: usize,
    nb: usize,
    n: usize,
    cap: usize,
    offs: &'s [u32],
    r: &'s [f32],
    sel: &'s [u32],
    nsel: &'s [u8],
    active: &'s [u32],
}

/// The exact f32 correlations of one patch with the 64 atoms of a block (row `j` at `slice[offs[j]..]`,
/// residual `r`), and with `NORMS` the squared column norms, each summed in two chains (even and odd rows,
/// then added), as every kernel and the exact recomputation of the half-precision sweeps sum them; `FMA`
/// fuses the multiply-adds (the SIMD kernels) or not (the portable one).
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn block_correlations<const FMA: bool, const NORMS: bool>(
    slice: &[f32],
    offs: &[u32],
    r: &[f32],
) -> ([f32; BK], [f32; BK]) {
    let n = offs.len();
    let mut acc = [0f32; BK];
    let mut nrm = [0f32; BK];
    let mut acc2 = [0f32; BK];
    let mut nrm2 = [0f32; BK];
    for q in 0..n / 2 {
        let o1 = offs[2 * q] as usize;
        let o2 = offs[2 * q + 1] as usize;
        let c1 = r[2 * q];
        let c2 = r[2 * q + 1];
        let row1: &[f32; BK] = slice[o1..o1 + BK].try_into().expect("block row");
        let row2: &[f32; BK] = slice[o2..o2 + BK].try_into().expect("block row");
        for l in 0..BK {
            let x = row1[l];
            let z = row2[l];
            if FMA {
                acc[l] = x.mul_add(c1, acc[l]);
                acc2[l] = z.mul_add(c2, acc2[l]);
                if NORMS {
                    nrm[l] = x.mul_add(x, nrm[l]);
                    nrm2[l] = z.mul_add(z, nrm2[l]);
                }
            } else {
                acc[l] += x * c1;
                acc2[l] += z * c2;
                if NORMS {
                    nrm[l] += x * x;
                    nrm2[l] += z * z;
                }
            }
        }
    }
    if n % 2 == 1 {
        let o = offs[n - 1] as usize;
        let c = r[n - 1];
        let row: &[f32; BK] = slice[o..o + BK].try_into().expect("block row");
        for l in 0..BK {
            let x = row[l];
            if FMA {
                acc[l] = x.mul_add(c, acc[l]);
                if NORMS {
                    nrm[l] = x.mul_add(x, nrm[l]);
                }
            } else {
                acc[l] += x * c;
                if NORMS {
                    nrm[l] += x * x;
                }
            }
        }
    }
    for l in 0..BK {
        acc[l] += acc2[l];
        nrm[l] += nrm2[l];
    }
    (acc, nrm)
}

/// Updates a patch's best `(score, atom)` with block `b`'s correlations `a` (scores `a²·inv`): an atom
/// replaces it only when strictly better and not yet selected (`sel`), so ties go to the lowest index.
#[inline(always)]
fn update_best(a: &[f32; BK], inv: &[f32; BK], b: usize, sel: &[u32], best: &mut (f32, u32)) {
    let mut score = [0f32; BK];
    for l in 0..BK {
        score[l] = a[l] * a[l] * inv[l];
    }
    let (mut bs, mut bi) = *best;
    let beats = score.iter().fold(0u32, |c, &v| c + (v > bs) as u32);
    if beats > 0 {
        for (l, &v) in score.iter().enumerate() {
            if v > bs {
                let kk = (b * BK + l) as u32;
                if !sel.contains(&kk) {
                    bs = v;
                    bi = kk;
                }
            }
        }
        *best = (bs, bi);
    }
}

macro_rules! pass_body {
    ($self:ident, $best:ident, $invn:ident, $roots:ident, $fma:expr, $first:expr) => {{
        let n = $self.n;
        let nact = $self.active.len().max(1);
        let lines = $self.bstride.div_ceil(16);
        let per_patch = lines.div_ceil(nact);
        for b in 0..$self.nb {
            let slice = &$self.blocks[b * $self.bstride..(b + 1) * $self.bstride];
            let next = if b + 1 < $self.nb {
                &$self.blocks[(b + 1) * $self.bstride..(b + 2) * $self.bstride]
            } else {
                &$self.blocks[0..0]
            };
            let mut cursor = 0usize;
            for (ai, &p) in $self.active.iter().enumerate() {
                let p = p as usize;
                if !$first {
                    // The norms of the patch after the next one.
                    if let Some(&q) = $self.active.get(ai + 2) {
                        let base = (b * $self.g + q as usize) * BK;
                        for l in (0..BK).step_by(16) {
                            prefetch(&$invn[base + l]);
                        }
                    }
                }
                // Bring the next block of rows towards the cache while this one is used.
                for _ in 0..per_patch {
                    if cursor < next.len() {
                        prefetch(&next[cursor]);
                        cursor += 16;
                    }
                }
                let offs = &$self.offs[p * n..(p + 1) * n];
                let r = &$self.r[p * n..(p + 1) * n];
                let (a, q) = block_correlations::<{ $fma }, { $first }>(slice, offs, r);
                let inv: &mut [f32; BK] = (&mut $invn
                    [(b * $self.g + p) * BK..(b * $self.g + p + 1) * BK])
                    .try_into()
                    .expect("norm block");
                if $first {
                    for l in 0..BK {
                        inv[l] = if q[l] > MIN_COLUMN_NORM_SQ {
                            1.0 / q[l]
                        } else {
                            0.0
                        };
                    }
                    if !$roots.smax.is_empty() {
                        let base = (b * $self.g + p) * BK;
                        $roots.smax[b * $self.g + p] = if $roots.half.is_empty() {
                            sqrt_max(inv, &mut $roots.full[base..base + BK])
                        } else {
                            sqrt_max_half(inv, &mut $roots.half[base..base + BK])
                        };
                    }
                }
                let sel = &$self.sel[p * $self.cap..p * $self.cap + $self.nsel[p] as usize];
                update_best(&a, inv, b, sel, &mut $best[p]);
            }
        }
    }};
}

/// The table in IEEE half precision (round to nearest), or empty when the AVX-512 half-precision sweep is not
/// used.
fn to_half(table: &[f32], isa: Isa) -> LineBuf<u16> {
    if isa != Isa::Avx512 || std::env::var_os("CODEDCAM_NO_HALF").is_some() {
        return LineBuf::default();
    }
    let mut half = LineBuf::<u16>::zeroed(table.len());
    #[cfg(target_arch = "x86_64")]
    half.par_chunks_mut(1 << 16)
        .zip(table.par_chunks(1 << 16))
        .for_each(|(h, t)| {
            // SAFETY: AVX-512 was detected at run time (isa == Avx512).
            unsafe { to_half_avx512(t, h) }
        });
    half
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn to_half_avx512(t: &[f32], h: &mut [u16]) {
    use core::arch::x86_64::*;
    let full = t.len() / 16 * 16;
    for i in (0..full).step_by(16) {
        // SAFETY: i + 16 <= len of both slices.
        unsafe {
            let v = _mm512_loadu_ps(t.as_ptr().add(i));
            let p = _mm512_cvtps_ph::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(v);
            _mm256_storeu_si256(h.as_mut_ptr().add(i) as *mut __m256i, p);
        }
    }
    for i in full..t.len() {
        let mut buf = [0f32; 16];
        buf[0] = t[i];
        // SAFETY: buf holds 16 values.
        let p = unsafe {
            _mm512_cvtps_ph::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(_mm512_loadu_ps(
                buf.as_ptr(),
            ))
        };
        let mut out = [0u16; 16];
        // SAFETY: out holds 16 halves.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr() as *mut __m256i, p) };
        h[i] = out[0];
    }
}

/// A zeroed buffer of values that starts on a cache line (64 bytes), so that no vector load of a table row
/// straddles two lines, and whose memory the kernel is asked to back with transparent huge pages (Linux
/// `madvise(MADV_HUGEPAGE)`, before the pages are touched): the gathered tables are read at random rows a
/// few KiB apart, and with 4 KiB pages nearly every row is a TLB miss. Elsewhere, or when the kernel
/// declines, the memory is ordinary. It reads as a slice.
#[derive(Default)]
struct LineBuf<T> {
    buf: Vec<T>,
    off: usize,
    len: usize,
}

impl<T: Copy + Default> LineBuf<T> {
    /// `len` zeros, aligned to 64 bytes (`size_of::<T>()` must divide 64).
    fn zeroed(len: usize) -> Self {
        const LINE: usize = 64;
        let size = std::mem::size_of::<T>().max(1);
        assert!(
            LINE.is_multiple_of(size),
            "LineBuf values must divide a cache line"
        );
        // Zero values come from the allocator's zeroed pages (untouched until first written), so the advice
        // below still applies to them.
        let buf: Vec<T> = vec![T::default(); len + LINE / size];
        let start = buf.as_ptr() as usize;
        let off = (start.next_multiple_of(LINE) - start) / size;
        #[cfg(target_os = "linux")]
        {
            const HUGE: usize = 2 << 20;
            let bytes = buf.len() * size;
            if bytes >= 2 * HUGE {
                let lo = start.next_multiple_of(HUGE);
                let hi = (start + bytes) / HUGE * HUGE;
                if hi > lo {
                    // SAFETY: [lo, hi) lies inside the vector's allocation; MADV_HUGEPAGE only changes how
                    // the kernel backs the range and never its contents. A failure (e.g. THP disabled) is
                    // harmless.
                    unsafe {
                        libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE);
                    }
                }
            }
        }
        LineBuf { buf, off, len }
    }
}

impl<T> std::ops::Deref for LineBuf<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.buf[self.off..self.off + self.len]
    }
}

impl<T> std::ops::DerefMut for LineBuf<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut self.buf[self.off..self.off + self.len]
    }
}

/// The read-only inputs of a half-precision sweep.
#[derive(Clone, Copy)]
struct HalfInputs<'a> {
    /// The table in half precision.
    half: &'a [u16],
    /// The unit-norm residuals of the active patches in half precision, each value twice, `[active][j]`
    /// (AVX512-FP16 only, else empty).
    r16: &'a [u32],
    /// The row offsets of the active patches, `[active][j]` (AVX512-FP16 only, else empty).
    offs_act: &'a [u32],
    /// Squared residual norms.
    rnorm: &'a [f64],
    /// Inverse squared column norms.
    invn: &'a [f32],
    /// Their square roots.
    sinvn: &'a [f32],
    /// The largest square root per (block, patch).
    smax: &'a [f32],
    /// The square roots in half precision, `[block][patch][lane]` (AVX512-FP16 only, else empty).
    sinv16: &'a [u16],
    /// `‖r‖` of the active patches (AVX512-FP16 only, else empty).
    rn: &'a [f32],
}

/// The per-thread buffers of a half-precision sweep (all but `cands` only for the AVX512-FP16 one).
struct HalfBuffers<'a> {
    /// The (block, active patch) pairs to recompute exactly (every half-precision sweep).
    cands: &'a mut Vec<(u32, u32)>,
    acc16: &'a mut [Acc16],
    out16: &'a mut [u16],
    out32: &'a mut [f32],
}

/// The 64 half-precision partial correlations of one patch with one block of atoms (one cache line pair).
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Acc16([u16; BK]);

/// Positions `j` per group of the blocked AVX512-FP16 sweep: the table rows of a group (`group · patterns`
/// rows of 64 halves) should stay in the 48 KiB L1 data cache beside the streamed partial sums.
fn fp16_group_size(n: usize, patterns: usize) -> usize {
    const BUDGET: usize = 30 * 1024;
    (BUDGET / (patterns.max(1) * BK * 2)).clamp(1, n.clamp(1, FP16_MAX_GROUP))
}

/// Whether the later sweeps may multiply in half precision (AVX512-FP16): the processor has it,
/// `CODEDCAM_NO_FP16` is unset, and every half-precision partial sum of `n` products of a unit-norm residual
/// with the table stays far below the half-precision maximum (65 504).
fn fp16_allowed(table: &[f32], n: usize, patterns: usize) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        if !(is_x86_feature_detected!("avx512fp16") && is_x86_feature_detected!("avx512bw"))
            || std::env::var_os("CODEDCAM_NO_FP16").is_some()
            || fp16_margins(n, fp16_group_size(n, patterns)).0 > 0.05
        {
            return false;
        }
        let amax = table
            .par_chunks(1 << 16)
            .map(|c| c.iter().fold(0f32, |a, &v| a.max(v.abs())))
            .reduce(|| 0.0, f32::max);
        // No partial sum overflows, and every column's squared norm stays below 2²⁷, so that `√(1/q)` is a
        // normal half-precision number.
        amax.is_finite()
            && amax * n as f32 <= 30000.0
            && (n as f64) * (amax as f64) * (amax as f64) <= 2f64.powi(27)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (table, n, patterns);
        false
    }
}

/// The margins `(rel, abs)` of the half-precision correlation of `n` rows with a unit-norm residual, summed in
/// groups of `group` rows (a chain of multiply-adds from zero per group, the group sums then added one after
/// the other), so that no product goes through more than `L = group + ⌈n/group⌉ − 1` roundings: with
/// `u = 2⁻¹¹`, rounding the residual and the table to half precision and `L` roundings give
/// `|ĉ − c| ≤ (γ_L + 3u)·Σ|r̂_j||â_j| + abs`, `γ_L = L·u/(1 − L·u)`, `Σ|r̂_j||â_j| ≤ √q` (Cauchy–Schwarz), and
/// `abs = n·2⁻²²` covers the subnormal range (spacing 2⁻²⁴). For 7×7 patches in groups of 7 (`L = 13`)
/// `rel ≈ 7.8·10⁻³`.
fn fp16_margins(n: usize, group: usize) -> (f32, f32) {
    let u = 2f64.powi(-11);
    let group = group.clamp(1, n.max(1));
    let l = (group + n.div_ceil(group)).saturating_sub(1) as f64;
    let gamma = if l * u < 0.5 {
        l * u / (1.0 - l * u)
    } else {
        1.0
    };
    ((gamma + 3.0 * u) as f32, n as f32 * 2f32.powi(-22))
}

/// Writes, for every active patch (in the order of `active`), its residual scaled to unit norm in half
/// precision into `r16` (each value twice in a 32-bit word), its row offsets into `offs_act` and `‖r‖`
/// into `rn`.
///
/// # Safety
/// AVX-512F must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
unsafe fn half_residuals(
    active: &[u32],
    n: usize,
    r: &[f32],
    rnorm: &[f64],
    offs: &[u32],
    r16: &mut [u32],
    offs_act: &mut [u32],
    rn: &mut [f32],
) {
    use core::arch::x86_64::*;
    for (ai, &p) in active.iter().enumerate() {
        let p = p as usize;
        let sc = (1.0 / rnorm[p].sqrt()) as f32;
        rn[ai] = rnorm[p].max(0.0).sqrt() as f32;
        let (src, dst) = (&r[p * n..(p + 1) * n], &mut r16[ai * n..(ai + 1) * n]);
        for (sc16, dc16) in src.chunks(16).zip(dst.chunks_mut(16)) {
            let mut buf = [0f32; 16];
            for (b, &v) in buf.iter_mut().zip(sc16) {
                *b = v * sc;
            }
            let mut out = [0u16; 16];
            // SAFETY: buf holds 16 floats and out 16 halves.
            unsafe {
                let h = _mm512_cvtps_ph::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
                    _mm512_loadu_ps(buf.as_ptr()),
                );
                _mm256_storeu_si256(out.as_mut_ptr() as *mut __m256i, h);
            }
            for (d, &h) in dc16.iter_mut().zip(&out) {
                *d = h as u32 * 0x1_0001;
            }
        }
        offs_act[ai * n..(ai + 1) * n].copy_from_slice(&offs[p * n..(p + 1) * n]);
    }
}

/// One group of the blocked AVX512-FP16 sweep for `count` consecutive active patches (their data `stride`
/// values apart in `offs` and `r16`, their partial sums consecutive in `acc`): for each patch, one chain of
/// `vfmadd231ph` from zero over the group's rows (offset `offs[j]` into the block at `hp`, unit-norm residual
/// `r16[j]`), unrolled, then added to the partial sums (`vaddph`) unless `first`. The `_last` kernels, for the
/// last group, instead reduce the sums to `max_l |ĉ_l|·s_l` (`s = sinv16` of the patch, `sb + 128·pidx[i]`
/// bytes) and store that one half per patch into `out`.
/// The assembly shared by the group kernels: one patch's chain of multiply-adds over the rows at byte
/// offsets `$d` of its offsets and residuals into `zmm0:zmm1`, plus its partial sums unless `first` (one
/// template string).
macro_rules! fp16_group_sum {
    ($($d:literal)+) => {
        concat!(
            "vpxord zmm0, zmm0, zmm0\n",
            "vpxord zmm1, zmm1, zmm1\n",
            $(
                "mov {a:e}, dword ptr [{offs} + ", $d, "]\n",
                "vpbroadcastd zmm2, dword ptr [{r} + ", $d, "]\n",
                "vfmadd231ph zmm0, zmm2, zmmword ptr [{hp} + {a} * 2]\n",
                "vfmadd231ph zmm1, zmm2, zmmword ptr [{hp} + {a} * 2 + 64]\n",
            )+
            "test {first:e}, {first:e}\n",
            "jnz 4f\n",
            "vaddph zmm0, zmm0, zmmword ptr [{acc}]\n",
            "vaddph zmm1, zmm1, zmmword ptr [{acc} + 64]\n",
            "4:",
        )
    };
}

macro_rules! fp16_group_kernels {
    ($($name:ident, $last:ident: $($d:literal)+;)+) => {$(
        /// # Safety
        /// AVX512-FP16 and AVX512-BW must be available; for each of the `count` patches `i`,
        /// `offs[i·stride + j]` and `r16[i·stride + j]` must be readable for every row `j` of the kernel,
        /// `hp.add(o + 64)` readable for each such offset `o`, and `acc.add(i)` writable.
        #[cfg(target_arch = "x86_64")]
        #[allow(clippy::too_many_arguments)]
        #[inline(always)]
        unsafe fn $name(
            hp: *const u16,
            offs: *const u32,
            r16: *const u32,
            stride: usize,
            count: usize,
            acc: *mut Acc16,
            first: bool,
        ) {
            if count == 0 {
                return;
            }
            // SAFETY: the caller guarantees the features and that every address read or written is valid.
            unsafe {
                core::arch::asm!(
                    "2:",
                    fp16_group_sum!($($d)+),
                    "vmovdqa64 zmmword ptr [{acc}], zmm0",
                    "vmovdqa64 zmmword ptr [{acc} + 64], zmm1",
                    "add {acc}, 128",
                    "add {offs}, {stride}",
                    "add {r}, {stride}",
                    "dec {count}",
                    "jnz 2b",
                    hp = in(reg) hp,
                    offs = inout(reg) offs => _,
                    r = inout(reg) r16 => _,
                    stride = in(reg) stride * 4,
                    count = inout(reg) count => _,
                    acc = inout(reg) acc => _,
                    first = in(reg) first as u32,
                    a = out(reg) _,
                    out("zmm0") _, out("zmm1") _, out("zmm2") _,
                    options(nostack),
                );
            }
        }

        /// # Safety
        /// As for the other group kernels, and for each patch `i`, `sb + 128·pidx[i]` must be 128 readable
        /// bytes and `out.add(i)` writable.
        #[cfg(target_arch = "x86_64")]
        #[allow(clippy::too_many_arguments)]
        #[inline(always)]
        unsafe fn $last(
            hp: *const u16,
            offs: *const u32,
            r16: *const u32,
            stride: usize,
            count: usize,
            acc: *const Acc16,
            first: bool,
            sb: *const u16,
            pidx: *const u32,
            out: *mut u16,
        ) {
            if count == 0 {
                return;
            }
            // SAFETY: the caller guarantees the features and that every address read or written is valid.
            unsafe {
                core::arch::asm!(
                    "mov {a:e}, 0x7fff7fff",
                    "vpbroadcastd zmm3, {a:e}",
                    "2:",
                    fp16_group_sum!($($d)+),
                    "mov {a:e}, dword ptr [{pidx}]",
                    "shl {a}, 7",
                    "vpandd zmm0, zmm0, zmm3",
                    "vpandd zmm1, zmm1, zmm3",
                    "vmulph zmm0, zmm0, zmmword ptr [{sb} + {a}]",
                    "vmulph zmm1, zmm1, zmmword ptr [{sb} + {a} + 64]",
                    "vmaxph zmm0, zmm0, zmm1",
                    "vextracti64x4 ymm1, zmm0, 1",
                    "vmaxph ymm0, ymm0, ymm1",
                    "vextracti128 xmm1, ymm0, 1",
                    "vmaxph xmm0, xmm0, xmm1",
                    "vpshufd xmm1, xmm0, 0x4e",
                    "vmaxph xmm0, xmm0, xmm1",
                    "vpshufd xmm1, xmm0, 0xb1",
                    "vmaxph xmm0, xmm0, xmm1",
                    "vpsrld xmm1, xmm0, 16",
                    "vmaxph xmm0, xmm0, xmm1",
                    "vpextrw word ptr [{out}], xmm0, 0",
                    "add {acc}, 128",
                    "add {pidx}, 4",
                    "add {out}, 2",
                    "add {offs}, {stride}",
                    "add {r}, {stride}",
                    "dec {count}",
                    "jnz 2b",
                    hp = in(reg) hp,
                    offs = inout(reg) offs => _,
                    r = inout(reg) r16 => _,
                    stride = in(reg) stride * 4,
                    count = inout(reg) count => _,
                    acc = inout(reg) acc => _,
                    first = in(reg) first as u32,
                    sb = in(reg) sb,
                    pidx = inout(reg) pidx => _,
                    out = inout(reg) out => _,
                    a = out(reg) _,
                    out("zmm0") _, out("zmm1") _, out("zmm2") _, out("zmm3") _,
                    options(nostack),
                );
            }
        }
    )+};
}

fp16_group_kernels! {
    fp16_rows1, fp16_rows1_last: "0";
    fp16_rows2, fp16_rows2_last: "0" "4";
    fp16_rows3, fp16_rows3_last: "0" "4" "8";
    fp16_rows4, fp16_rows4_last: "0" "4" "8" "12";
    fp16_rows5, fp16_rows5_last: "0" "4" "8" "12" "16";
    fp16_rows6, fp16_rows6_last: "0" "4" "8" "12" "16" "20";
    fp16_rows7, fp16_rows7_last: "0" "4" "8" "12" "16" "20" "24";
    fp16_rows8, fp16_rows8_last: "0" "4" "8" "12" "16" "20" "24" "28";
}

/// The largest group the unrolled kernels handle.
const FP16_MAX_GROUP: usize = 8;

/// Runs the unrolled group kernel of `rows` rows (`1..=FP16_MAX_GROUP`); with `last = Some((sb, pidx, out))`
/// the reducing variant.
///
/// # Safety
/// As for the kernels.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn fp16_group(
    rows: usize,
    hp: *const u16,
    offs: *const u32,
    r16: *const u32,
    stride: usize,
    count: usize,
    acc: *mut Acc16,
    first: bool,
    last: Option<(*const u16, *const u32, *mut u16)>,
) {
    macro_rules! go {
        ($k:ident, $kl:ident) => {
            match last {
                // SAFETY: forwarded from the caller.
                None => unsafe { $k(hp, offs, r16, stride, count, acc, first) },
                // SAFETY: forwarded from the caller.
                Some((sb, pidx, out)) => unsafe {
                    $kl(hp, offs, r16, stride, count, acc, first, sb, pidx, out)
                },
            }
        };
    }
    match rows {
        1 => go!(fp16_rows1, fp16_rows1_last),
        2 => go!(fp16_rows2, fp16_rows2_last),
        3 => go!(fp16_rows3, fp16_rows3_last),
        4 => go!(fp16_rows4, fp16_rows4_last),
        5 => go!(fp16_rows5, fp16_rows5_last),
        6 => go!(fp16_rows6, fp16_rows6_last),
        7 => go!(fp16_rows7, fp16_rows7_last),
        8 => go!(fp16_rows8, fp16_rows8_last),
        _ => unreachable!("group of {rows} rows"),
    }
}

/// `y += a·x`, elementwise (a multiply, then an add: the same values with or without SIMD).
fn axpy(isa: Isa, a: f32, x: &[f32], y: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if isa != Isa::Scalar {
        // SAFETY: AVX2 and FMA are part of both SIMD kernels' detected features.
        unsafe { axpy_avx2(a, x, y) };
        return;
    }
    let _ = isa;
    for (e, &d) in y.iter_mut().zip(x) {
        *e += a * d;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn axpy_avx2(a: f32, x: &[f32], y: &mut [f32]) {
    for (e, &d) in y.iter_mut().zip(x) {
        *e += a * d;
    }
}

/// Writes `√src` into `dst` and returns the largest value written (0 for none).
fn sqrt_max(src: &[f32], dst: &mut [f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if src.len().is_multiple_of(16) && is_x86_feature_detected!("avx512f") {
        // SAFETY: AVX-512F was detected; both slices hold whole vectors.
        return unsafe { sqrt_max_avx512(src, dst) };
    }
    let mut mx = 0f32;
    for (d, &v) in dst.iter_mut().zip(src) {
        *d = v.sqrt();
        mx = mx.max(*d);
    }
    mx
}

/// Writes `√src`, rounded to half precision, into `dst` and returns the largest square root (in f32).
fn sqrt_max_half(src: &[f32], dst: &mut [u16]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if src.len().is_multiple_of(16) && is_x86_feature_detected!("avx512f") {
        // SAFETY: AVX-512F was detected; both slices hold whole vectors.
        return unsafe { sqrt_max_half_avx512(src, dst) };
    }
    let _ = (src, dst);
    unreachable!("the half-precision square roots are only used with AVX-512")
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn sqrt_max_half_avx512(src: &[f32], dst: &mut [u16]) -> f32 {
    use core::arch::x86_64::*;
    let mut mx = _mm512_setzero_ps();
    for (s16, d16) in src.chunks_exact(16).zip(dst.chunks_exact_mut(16)) {
        // SAFETY: each chunk holds 16 values.
        unsafe {
            let v = _mm512_sqrt_ps(_mm512_loadu_ps(s16.as_ptr()));
            let h = _mm512_cvtps_ph::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(v);
            _mm256_storeu_si256(d16.as_mut_ptr() as *mut __m256i, h);
            mx = _mm512_max_ps(mx, v);
        }
    }
    _mm512_reduce_max_ps(mx)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn sqrt_max_avx512(src: &[f32], dst: &mut [f32]) -> f32 {
    use core::arch::x86_64::*;
    let mut mx = _mm512_setzero_ps();
    for (s16, d16) in src.chunks_exact(16).zip(dst.chunks_exact_mut(16)) {
        // SAFETY: each chunk holds 16 floats.
        unsafe {
            let v = _mm512_sqrt_ps(_mm512_loadu_ps(s16.as_ptr()));
            _mm512_storeu_ps(d16.as_mut_ptr(), v);
            mx = _mm512_max_ps(mx, v);
        }
    }
    _mm512_reduce_max_ps(mx)
}

/// Hints the processor to load the cache line of `v` into the L2 cache.
#[inline(always)]
fn prefetch(v: &f32) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: prefetching is a hint; it never faults, and SSE is part of the x86_64 baseline.
    unsafe {
        core::arch::x86_64::_mm_prefetch(
            v as *const f32 as *const i8,
            core::arch::x86_64::_MM_HINT_T1,
        );
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = v;
}

impl Pass<'_> {
    fn run(
        &self,
        isa: Isa,
        first: bool,
        best: &mut [(f32, u32)],
        invn: &mut [f32],
        roots: Roots<'_>,
    ) {
        match (isa, first) {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the features were detected at run time.
            (Isa::Avx512, true) => unsafe { self.run_avx512::<true>(best, invn, roots) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the features were detected at run time.
            (Isa::Avx512, false) => unsafe { self.run_avx512::<false>(best, invn, roots) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the features were detected at run time.
            (Isa::Avx2, true) => unsafe { self.run_avx2::<true>(best, invn, roots) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the features were detected at run time.
            (Isa::Avx2, false) => unsafe { self.run_avx2::<false>(best, invn, roots) },
            (_, true) => self.run_scalar::<true>(best, invn, roots),
            (_, false) => self.run_scalar::<false>(best, invn, roots),
        }
    }

    /// A later sweep (norms known) that reads the half-precision table: phase 1 bounds every block's best
    /// score from above and the sweep's best score from below; phase 2 recomputes exactly, as the f32 kernel
    /// does and in block order, only the blocks whose upper bound exceeds the lower bound.
    ///
    /// Bound (f16 table, f32 multiply-adds, `FP16 = false`): with `u = 2⁻¹¹` (half rounding) and f32
    /// accumulation over `n ≤ 64` terms, the approximate correlation `c̃` of a column of squared norm `q`
    /// differs from the f32 one `c` by at most `‖r‖·(√q·(u + 2nε) + 2⁻²⁵·√n)`; the margins used are
    /// `‖r‖·(√q·2⁻⁹ + 2⁻¹⁸)`, four times that. With `FP16 = true` the residual, scaled to unit norm, is also
    /// rounded to half precision and the products are summed in half precision ([`fp16_margins`]). The true
    /// score of every atom then lies in `[(|c̃| − Δ)²/q, (|c̃| + Δ)²/q]` (with slack for the f32 rounding of
    /// the score), so a skipped block holds no atom scoring at least the best one, and the selection, hence
    /// the result, is bitwise unchanged.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn run_avx512_half<const FP16: bool>(
        &self,
        h: HalfInputs<'_>,
        best: &mut [(f32, u32)],
        bup: &mut [f32],
        lb: &mut [f32],
        fp: HalfBuffers<'_>,
    ) {
        const { assert!(BK == 64) };
        let bup = &mut bup[..self.active.len() * self.nb];
        let lb = &mut lb[..self.active.len()];
        lb.fill(0.0);
        let n = self.n;
        // Every row read below lies inside its block (checked once per sweep).
        assert!(h.half.len() >= self.nb * self.bstride);
        assert!(self.active.iter().all(|&p| {
            let p = p as usize;
            self.offs[p * n..(p + 1) * n]
                .iter()
                .all(|&o| o as usize + BK <= self.bstride)
        }));
        if FP16 {
            // SAFETY: the caller guarantees AVX512-FP16 (FP16 = true); the rows are checked above.
            unsafe { self.bounds_fp16(&h, fp.acc16, fp.out16, fp.out32, bup, lb) };
        } else {
            // SAFETY: AVX-512F is enabled on this function; the rows are checked above.
            unsafe { self.bounds_f16(&h, bup, lb) };
        }
        self.exact_candidates(&h, best, bup, lb, fp.cands);
    }

    /// Phase 1 with the f16 table read through f32 multiply-adds (AVX-512F without AVX512-FP16).
    ///
    /// # Safety
    /// AVX-512F must be available; every row `offs + BK` of the active patches lies inside its block.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn bounds_f16(&self, h: &HalfInputs<'_>, bup: &mut [f32], lb: &mut [f32]) {
        use core::arch::x86_64::*;
        let HalfInputs {
            half, rnorm, sinvn, ..
        } = *h;
        let n = self.n;
        let nact = self.active.len().max(1);
        let lines = (self.bstride / 2).div_ceil(16);
        let per_patch = lines.div_ceil(nact);
        assert!(sinvn.len() >= self.nb * self.g * BK);
        // Margins of the bound, relative to ‖r‖·√q and to ‖r‖ (see the doc comment of run_avx512_half).
        let (rel, abs) = (1.0f32 / 512.0, 1.0f32 / 262144.0);
        for b in 0..self.nb {
            let hslice = &half[b * self.bstride..(b + 1) * self.bstride];
            let next = if b + 1 < self.nb {
                &half[(b + 1) * self.bstride..(b + 2) * self.bstride]
            } else {
                &half[0..0]
            };
            let mut cursor = 0usize;
            for (ai, &p) in self.active.iter().enumerate() {
                let p = p as usize;
                if let Some(&q) = self.active.get(ai + 2) {
                    let base = (b * self.g + q as usize) * BK;
                    for l in (0..BK).step_by(16) {
                        prefetch(&sinvn[base + l]);
                    }
                }
                for _ in 0..per_patch {
                    if cursor < next.len() {
                        // SAFETY: cursor < next.len(); prefetching never faults.
                        unsafe {
                            _mm_prefetch(next.as_ptr().add(cursor) as *const i8, _MM_HINT_T1);
                        }
                        cursor += 32;
                    }
                }
                let offs = &self.offs[p * n..(p + 1) * n];
                let r = &self.r[p * n..(p + 1) * n];
                let hp = hslice.as_ptr();
                // SAFETY: every offset + BK is within the block (the caller's contract); BK == 64.
                let row = |o: u32, v: usize| unsafe {
                    _mm512_cvtph_ps(_mm256_loadu_si256(
                        hp.add(o as usize + 16 * v) as *const __m256i
                    ))
                };
                let (mut e0, mut e1, mut e2, mut e3) = (
                    _mm512_setzero_ps(),
                    _mm512_setzero_ps(),
                    _mm512_setzero_ps(),
                    _mm512_setzero_ps(),
                );
                let (mut d0, mut d1, mut d2, mut d3) = (e0, e1, e2, e3);
                for q in 0..n / 2 {
                    let (o1, o2) = (offs[2 * q], offs[2 * q + 1]);
                    let c1 = _mm512_set1_ps(r[2 * q]);
                    let c2 = _mm512_set1_ps(r[2 * q + 1]);
                    e0 = _mm512_fmadd_ps(row(o1, 0), c1, e0);
                    e1 = _mm512_fmadd_ps(row(o1, 1), c1, e1);
                    e2 = _mm512_fmadd_ps(row(o1, 2), c1, e2);
                    e3 = _mm512_fmadd_ps(row(o1, 3), c1, e3);
                    d0 = _mm512_fmadd_ps(row(o2, 0), c2, d0);
                    d1 = _mm512_fmadd_ps(row(o2, 1), c2, d1);
                    d2 = _mm512_fmadd_ps(row(o2, 2), c2, d2);
                    d3 = _mm512_fmadd_ps(row(o2, 3), c2, d3);
                }
                if n % 2 == 1 {
                    let o = offs[n - 1];
                    let c = _mm512_set1_ps(r[n - 1]);
                    e0 = _mm512_fmadd_ps(row(o, 0), c, e0);
                    e1 = _mm512_fmadd_ps(row(o, 1), c, e1);
                    e2 = _mm512_fmadd_ps(row(o, 2), c, e2);
                    e3 = _mm512_fmadd_ps(row(o, 3), c, e3);
                }
                let acc = [
                    _mm512_add_ps(e0, d0),
                    _mm512_add_ps(e1, d1),
                    _mm512_add_ps(e2, d2),
                    _mm512_add_ps(e3, d3),
                ];
                let inv_base = (b * self.g + p) * BK;
                let rn = (rnorm[p].max(0.0).sqrt() as f32) * (1.0 + 1e-6);
                let mut upv = _mm512_setzero_ps();
                let mut lov = _mm512_setzero_ps();
                for (v, &a) in acc.iter().enumerate() {
                    let aabs = _mm512_abs_ps(a);
                    // SAFETY: inv_base + BK <= sinvn.len() (asserted by the caller).
                    let sinv = unsafe { _mm512_loadu_ps(sinvn.as_ptr().add(inv_base + 16 * v)) };
                    // (|c̃| ± Δ)·√inv with Δ = ‖r‖(√q·rel + abs), √q·√inv ≤ 1 + 2⁻²⁰.
                    let marg = _mm512_fmadd_ps(
                        _mm512_set1_ps(rn * abs),
                        sinv,
                        _mm512_set1_ps(rn * rel * (1.0 + 1e-6)),
                    );
                    let up = _mm512_fmadd_ps(aabs, sinv, marg);
                    upv = _mm512_max_ps(upv, up);
                    let lo = _mm512_max_ps(_mm512_fmsub_ps(aabs, sinv, marg), _mm512_setzero_ps());
                    lov = _mm512_max_ps(lov, lo);
                }
                let up = _mm512_reduce_max_ps(upv);
                let lo = _mm512_reduce_max_ps(lov);
                bup[b * nact + ai] = up * up * (1.0 + 1e-5);
                lb[ai] = lb[ai].max(lo * lo * (1.0 - 1e-4));
            }
        }
    }

    /// Phase 1 with AVX512-FP16 multiply-adds, blocked for the L1 cache: for each block of atoms, the rows of
    /// a group of positions `j` (all patterns; [`fp16_group_size`]) are used by every active patch before
    /// the next group, the patches' 64 partial sums are kept in half precision between groups
    /// ([`fp16_group`]), and the next block is prefetched into L2 a group at a time. The last group reduces
    /// each patch's sums to `a = max_l |ĉ_l|·s_l`, in half precision, with `s_l = √inv_l` rounded to half
    /// precision (`sinv16`). With `x_l = |ĉ_l|·√inv_l`, the roundings give `x_l ≤ (a + 2⁻²⁵)(1 + 2.01u)` and
    /// `max_l x_l ≥ (a − 2⁻²⁵)(1 − 2u)` (`u = 2⁻¹¹`; `√inv ≥ 2⁻¹⁴` by [`fp16_allowed`]), and the block's best
    /// true normalised correlation lies within `‖r‖·(rel + abs·s_max)` of `max_l x_l` ([`fp16_margins`]). A
    /// block with a value out of half-precision range (`s_max` near 65 504, or `a` infinite) gives no lower
    /// bound and is always recomputed.
    ///
    /// # Safety
    /// AVX512-FP16 and AVX512-BW must be available; every row `offs + BK` of the active patches lies inside
    /// its block; `h.r16`, `h.offs_act` and `h.rn` hold the active patches' data ([`half_residuals`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn bounds_fp16(
        &self,
        h: &HalfInputs<'_>,
        acc16: &mut [Acc16],
        out16: &mut [u16],
        out32: &mut [f32],
        bup: &mut [f32],
        lb: &mut [f32],
    ) {
        use core::arch::x86_64::*;
        /// Patches per call of the group kernel (prefetches are issued between calls).
        const CHUNK: usize = 16;
        let n = self.n;
        let na = self.active.len();
        let patterns = self.bstride / (n * BK);
        let group = fp16_group_size(n, patterns);
        let (rel, abs) = fp16_margins(n, group);
        let rel = rel * (1.0 + 1e-6);
        let u = 2f32.powi(-11);
        let tiny = 2f32.powi(-25);
        let acc16 = &mut acc16[..na];
        let out16 = &mut out16[..na.next_multiple_of(16)];
        let out32 = &mut out32[..na.next_multiple_of(16)];
        assert!(h.r16.len() >= na * n && h.offs_act.len() >= na * n && h.rn.len() >= na);
        assert!(h.offs_act[..na * n]
            .iter()
            .all(|&o| o as usize + BK <= self.bstride));
        assert!(h.smax.len() >= self.nb * self.g && h.sinv16.len() >= self.nb * self.g * BK);
        assert!(self.active.iter().all(|&p| (p as usize) < self.g));
        let nchunks = na.div_ceil(CHUNK).max(1);
        for b in 0..self.nb {
            // SAFETY: b < nb, and half and sinv16 hold nb blocks (asserted above and by the caller).
            let (hp, sb) = unsafe {
                (
                    h.half.as_ptr().add(b * self.bstride),
                    h.sinv16.as_ptr().add(b * self.g * BK),
                )
            };
            let mut j0 = 0;
            while j0 < n {
                let rows = group.min(n - j0);
                let last = j0 + rows == n;
                // This group's rows of the next block, brought into L2 a few lines per chunk.
                let (lo, hi) = (j0 * patterns * BK, (j0 + rows) * patterns * BK);
                let nlines = (hi - lo).div_ceil(32);
                let per = nlines.div_ceil(nchunks);
                let mut line = 0;
                for c0 in (0..na).step_by(CHUNK) {
                    if b + 1 < self.nb {
                        for _ in 0..per.min(nlines - line) {
                            // SAFETY: the address lies inside block b + 1; prefetching never faults.
                            unsafe {
                                _mm_prefetch(
                                    hp.add(self.bstride + lo + 32 * line) as *const i8,
                                    _MM_HINT_T1,
                                )
                            };
                            line += 1;
                        }
                    }
                    if j0 + rows < n && j0 + rows + group >= n {
                        // The next group is the last: bring these patches' √inv towards the cache.
                        for &p in &self.active[c0..(c0 + CHUNK).min(na)] {
                            // SAFETY: p < g, so the address lies inside block b of sinv16.
                            unsafe {
                                let a = sb.add(p as usize * BK) as *const i8;
                                _mm_prefetch(a, _MM_HINT_T1);
                                _mm_prefetch(a.add(64), _MM_HINT_T1);
                            }
                        }
                    }
                    // SAFETY: patches c0..c0 + count are active, their offsets and residuals lie at
                    // c0·n + j0 + i·n (+ j < rows), each row they name lies inside block b (asserted above);
                    // acc16, out16 and active hold na values, and each active patch's sinv16 lies in block b.
                    unsafe {
                        fp16_group(
                            rows,
                            hp,
                            h.offs_act.as_ptr().add(c0 * n + j0),
                            h.r16.as_ptr().add(c0 * n + j0),
                            n,
                            CHUNK.min(na - c0),
                            acc16.as_mut_ptr().add(c0),
                            j0 == 0,
                            last.then(|| {
                                (sb, self.active.as_ptr().add(c0), out16.as_mut_ptr().add(c0))
                            }),
                        )
                    };
                }
                j0 += rows;
            }
            for (o, i) in out32.chunks_exact_mut(16).zip(out16.chunks_exact(16)) {
                // SAFETY: both chunks hold 16 values.
                unsafe {
                    _mm512_storeu_ps(
                        o.as_mut_ptr(),
                        _mm512_cvtph_ps(_mm256_loadu_si256(i.as_ptr() as *const __m256i)),
                    )
                };
            }
            let smax = &h.smax[b * self.g..(b + 1) * self.g];
            let bup = &mut bup[b * na..(b + 1) * na];
            // Sixteen patches at a time (the same bounds as the scalar loop below, which takes the rest;
            // either rounding of the margin is covered by the slack factors).
            let full = na / 16 * 16;
            let v = _mm512_set1_ps;
            for a0 in (0..full).step_by(16) {
                // SAFETY: a0 + 16 <= na, and out32, rn, active, lb and bup hold na values; every active
                // patch p < g indexes smax (asserted above).
                unsafe {
                    let a = _mm512_loadu_ps(out32.as_ptr().add(a0));
                    let idx = _mm512_loadu_si512(self.active.as_ptr().add(a0) as *const _);
                    let sm = _mm512_i32gather_ps::<4>(idx, smax.as_ptr());
                    let ok = _mm512_cmp_ps_mask::<_CMP_LE_OQ>(a, v(f32::MAX))
                        & _mm512_cmp_ps_mask::<_CMP_LE_OQ>(sm, v(6.0e4));
                    let marg = _mm512_fmadd_ps(v(abs), sm, v(rel));
                    let rn = _mm512_loadu_ps(h.rn.as_ptr().add(a0));
                    let up = _mm512_mul_ps(
                        _mm512_mul_ps(rn, v(1.0 + 1e-6)),
                        _mm512_fmadd_ps(_mm512_add_ps(a, v(tiny)), v(1.0 + 2.01 * u), marg),
                    );
                    let up2 = _mm512_mul_ps(_mm512_mul_ps(up, up), v(1.0 + 1e-5));
                    _mm512_storeu_ps(
                        bup.as_mut_ptr().add(a0),
                        _mm512_mask_blend_ps(ok, v(f32::INFINITY), up2),
                    );
                    let lo = _mm512_mul_ps(
                        _mm512_mul_ps(rn, v(1.0 - 1e-6)),
                        _mm512_fmsub_ps(_mm512_sub_ps(a, v(tiny)), v(1.0 - 2.0 * u), marg),
                    );
                    let pos = ok & _mm512_cmp_ps_mask::<_CMP_GT_OQ>(lo, _mm512_setzero_ps());
                    let lo2 = _mm512_mul_ps(_mm512_mul_ps(lo, lo), v(1.0 - 1e-4));
                    let old = _mm512_loadu_ps(lb.as_ptr().add(a0));
                    _mm512_storeu_ps(
                        lb.as_mut_ptr().add(a0),
                        _mm512_mask_max_ps(old, pos, old, lo2),
                    );
                }
            }
            for (ai, &p) in self.active.iter().enumerate().skip(full) {
                let a = out32[ai];
                let sm = smax[p as usize];
                if !a.is_finite() || sm > 6.0e4 {
                    bup[ai] = f32::INFINITY;
                    continue;
                }
                let marg = rel + abs * sm;
                let rn = h.rn[ai];
                let up = rn * (1.0 + 1e-6) * ((a + tiny) * (1.0 + 2.01 * u) + marg);
                bup[ai] = up * up * (1.0 + 1e-5);
                let lo = rn * (1.0 - 1e-6) * ((a - tiny) * (1.0 - 2.0 * u) - marg);
                if lo > 0.0 {
                    lb[ai] = lb[ai].max(lo * lo * (1.0 - 1e-4));
                }
            }
        }
    }

    /// Phase 2 of a half-precision sweep: the exact f32 scores of the blocks that may hold an atom at least as
    /// good as the best lower bound, in block order (so ties go to the lowest atom index, as in the f32
    /// kernel).
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn exact_candidates(
        &self,
        h: &HalfInputs<'_>,
        best: &mut [(f32, u32)],
        bup: &[f32],
        lb: &[f32],
        cands: &mut Vec<(u32, u32)>,
    ) {
        let n = self.n;
        let invn = h.invn;
        let (na, nb) = (self.active.len(), self.nb);
        // The candidates (block, active patch), block by block: each patch still sees its blocks in
        // increasing order, as the f32 kernel does. The rows of the one after the current are prefetched
        // (they lie in tables far larger than the caches).
        cands.clear();
        for b in 0..nb {
            for (ai, (&u, &l)) in bup[b * na..(b + 1) * na].iter().zip(lb).enumerate() {
                if u > l {
                    cands.push((b as u32, ai as u32));
                }
            }
        }
        for (i, &(b, ai)) in cands.iter().enumerate() {
            let (b, ai) = (b as usize, ai as usize);
            if let Some(&(b2, ai2)) = cands.get(i + 1) {
                let q = self.active[ai2 as usize] as usize;
                let base = b2 as usize * self.bstride;
                for &o in &self.offs[q * n..(q + 1) * n] {
                    for l in (0..BK).step_by(16) {
                        prefetch(&self.blocks[base + o as usize + l]);
                    }
                }
                let inv_base = (b2 as usize * self.g + q) * BK;
                for l in (0..BK).step_by(16) {
                    prefetch(&invn[inv_base + l]);
                }
            }
            let p = self.active[ai] as usize;
            let offs = &self.offs[p * n..(p + 1) * n];
            let r = &self.r[p * n..(p + 1) * n];
            let slice = &self.blocks[b * self.bstride..(b + 1) * self.bstride];
            let inv_base = (b * self.g + p) * BK;
            let (a, _) = block_correlations::<true, false>(slice, offs, r);
            let inv: &[f32; BK] = invn[inv_base..inv_base + BK]
                .try_into()
                .expect("norm block");
            let sel = &self.sel[p * self.cap..p * self.cap + self.nsel[p] as usize];
            update_best(&a, inv, b, sel, &mut best[p]);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn run_avx512<const FIRST: bool>(
        &self,
        best: &mut [(f32, u32)],
        invn: &mut [f32],
        roots: Roots<'_>,
    ) {
        pass_body!(self, best, invn, roots, true, FIRST)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn run_avx2<const FIRST: bool>(
        &self,
        best: &mut [(f32, u32)],
        invn: &mut [f32],
        roots: Roots<'_>,
    ) {
        pass_body!(self, best, invn, roots, true, FIRST)
    }

    fn run_scalar<const FIRST: bool>(
        &self,
        best: &mut [(f32, u32)],
        invn: &mut [f32],
        roots: Roots<'_>,
    ) {
        pass_body!(self, best, invn, roots, false, FIRST)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Every kernel (AVX-512, AVX2, portable) gives the same reconstruction: bitwise for the two FMA kernels,
    /// which do the same per-lane arithmetic, and to rounding for the portable one (separate multiply and add).
    #[test]
    fn kernels_agree() {
        let (t, h, w, m, k) = (6, 14, 15, 5, 150);
        let mut r = ChaCha8Rng::seed_from_u64(3);
        let mask = crate::solve::bench::random_bump_mask(t, h, w, 2, 4);
        let dict = crate::solve::bench::random_dictionary(k, t, m, 5).unwrap();
        let coded = ndarray::Array2::from_shape_simple_fn((h, w), || 2.0 * r.random::<f32>());
        let p = PatchSparseParams::default();
        let grid = PatchGrid::new(h, w, m, p.stride).unwrap();
        let mut results = Vec::new();
        for isa in [Isa::Scalar, Isa::Avx2, Isa::Avx512] {
            if isa != Isa::Scalar && !available(isa) {
                continue;
            }
            let mut pb = Problem::new(mask.view(), coded.view(), dict.atoms(), m, &p);
            pb.isa = isa;
            let mut out = Array3::<f32>::zeros((t, h, w));
            pb.solve(&grid, None, out.view_mut());
            results.push((isa, out));
        }
        let scalar = &results[0].1;
        for (isa, out) in &results[1..] {
            let diff = out
                .iter()
                .zip(scalar.iter())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(diff < 1e-4, "{isa:?} vs scalar: {diff}");
        }
        if results.len() == 3 {
            assert_eq!(results[1].1, results[2].1, "AVX2 and AVX-512 differ");
        }
    }

    /// The half-precision filters (f16 table read through f32 multiply-adds, and the AVX512-FP16 multiply-adds)
    /// skip only blocks that cannot hold the selected atom, so the reconstruction is bitwise that of the f32
    /// kernel alone, on a problem large enough (32 blocks of atoms) that most blocks are skipped.
    #[test]
    fn half_precision_filters_are_exact() {
        if !available(Isa::Avx512) {
            println!("no AVX-512 on this machine: the half-precision sweeps are not used, nothing to compare");
            return;
        }
        let (t, h, w, m, k) = (12, 16, 19, 5, 2048);
        let mut r = ChaCha8Rng::seed_from_u64(5);
        let mask = crate::solve::bench::random_bump_mask(t, h, w, 3, 6);
        let dict = crate::solve::bench::random_dictionary(k, t, m, 8).unwrap();
        let coded = ndarray::Array2::from_shape_simple_fn((h, w), || 3.0 * r.random::<f32>());
        let p = PatchSparseParams::default();
        let grid = PatchGrid::new(h, w, m, p.stride).unwrap();
        let solve = |mode: u8| {
            let mut pb = Problem::new(mask.view(), coded.view(), dict.atoms(), m, &p);
            pb.isa = Isa::Avx512;
            match &mut pb.rows {
                Rows::Table { half, fp16, .. } => {
                    assert!(!half.is_empty() || std::env::var_os("CODEDCAM_NO_HALF").is_some());
                    match mode {
                        0 => *half = LineBuf::default(),
                        1 => *fp16 = false,
                        _ => {}
                    }
                }
                Rows::Direct { .. } => panic!("a bump mask takes the table path"),
            }
            let fp16_used =
                matches!(&pb.rows, Rows::Table { half, fp16: true, .. } if !half.is_empty());
            let mut out = Array3::<f32>::zeros((t, h, w));
            pb.solve(&grid, None, out.view_mut());
            (out, fp16_used)
        };
        let (exact, _) = solve(0);
        let (f16, _) = solve(1);
        assert_eq!(exact, f16, "the f16 filter changed the result");
        let (fp16, used) = solve(2);
        assert_eq!(exact, fp16, "the AVX512-FP16 filter changed the result");
        if !used {
            println!("no AVX512-FP16 on this machine: only the f16 filter was compared");
        }
    }

    /// The margins of the AVX512-FP16 bound grow with the chain length and stay above the rounding they cover.
    #[test]
    fn fp16_margins_cover_the_rounding() {
        let u = 2f64.powi(-11);
        for n in [9usize, 25, 49, 81, 121, 289] {
            for group in [1usize, 2, 5, 7, 8, n] {
                let (rel, abs) = fp16_margins(n, group);
                // The roundings a product of the first group goes through: its chain, then one addition
                // per later group.
                let g = group.min(n);
                let l = (g + n.div_ceil(g) - 1) as f64;
                assert!(
                    rel as f64 >= l * u + 2.0 * u,
                    "n = {n}, group {group}: rel {rel}"
                );
                assert!(abs > 0.0);
            }
        }
        assert!(fp16_margins(49, 7).0 < fp16_margins(121, 7).0);
        assert!(fp16_margins(49, 7).0 < fp16_margins(49, 1).0);
        assert!(fp16_margins(49, 7).0 < fp16_margins(49, 49).0);
    }

    fn available(isa: Isa) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            match isa {
                Isa::Avx512 => {
                    is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("fma")
                }
                Isa::Avx2 => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
                Isa::Scalar => true,
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            isa == Isa::Scalar
        }
    }
}
