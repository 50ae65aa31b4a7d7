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
//! is compiled for AVX-512 and for AVX2+FMA and chosen at run time (a portable fallback otherwise; see
//! [`Kernel`], and `CODEDCAM_KERNEL` to force one). The table is also kept in half precision (bfloat16 for
//! AVX2, IEEE half for AVX-512), and the later sweeps read that copy (half the bytes) as a filter, in two phases:
//! first every block's approximate scores, with a rigorous error bound, give per block an upper bound on
//! its best score and per patch a lower bound on the sweep's best score; then only the blocks whose upper
//! bound reaches that lower bound (one or two in 157 per sweep) are recomputed exactly in f32, the largest
//! bound first, so the selected atoms, and the result, are bitwise those of the f32 kernel (set
//! `CODEDCAM_NO_HALF` to compare). With AVX2 the first sweep reads the bfloat16 table (bounding the column
//! norms as well), the later ones an 8-bit copy (a quarter of the f32 bytes: one scale per row, exact
//! integer sums, a margin from the actual rounding errors; `CODEDCAM_NO_INT8` keeps the bfloat16 one), and
//! the bounds are per quarter of a block, so phase 2 recomputes only the quarters (16 atoms, one cache line
//! of each f32 row) that may hold the best atom. The VNNI kernel (AVX-512 with AVX512-VNNI: Intel Ice Lake
//! and later, AMD Zen 4 and later) runs the same filters with 512-bit registers, its 8-bit sums by `vpdpbusd`
//! (64 products per instruction, residuals to ±127). Where the processor has AVX512-FP16 (Sapphire Rapids and later) the
//! approximate scores are multiply-adds in half precision too (`vfmadd231ph`, 32 lanes, a wider but still
//! rigorous bound; `CODEDCAM_NO_FP16` turns it off), blocked for the L1 cache: the rows of a group of about
//! seven patch positions (all patterns, ~30 KiB) serve every patch of the band before the next group, the
//! partial sums wait in half precision, and the last group reduces them to one bound per (patch, block). The
//! tables and the per-thread buffers start on cache lines and ask Linux for transparent huge pages, since
//! their rows are read at random a few KiB apart. Masks with many distinct
//! patterns (random or real-valued masks) take the direct path: each patch's `A_p` is computed into a
//! per-thread buffer and the same kernel runs on it.
//!
//! The code is split by concern: this file holds the API; `driver` the lock-step OMP (bands, the least-squares
//! updates, the overlap sums); `table` the pattern table and its buffers; `filter` the two phases of the
//! half-precision sweeps and their bounds; `kernels/` the sweeps themselves (`portable`, `avx2`, `avx512`,
//! `fp16`, and `int8`, the 8-bit table and its AVX2 and VNNI kernels).
//!
//! Measured figures (the `codedcam bench reconstruct` case, 450×300, T = 36, K = 10 000, M = 7, stride 1,
//! sparsity 10: 130 536 patches, 1.28 TFLOP of correlations) are in the README.
//!
//! Each patch is solved independently of the others, and each pixel's sum of overlapping estimates is formed
//! in an order fixed by the patch grid (the patches of one grid row left to right into a strip, the strips top
//! to bottom), so the result is bitwise identical for any number of threads, and a tile reaching `M − 1`
//! pixels beyond its core reconstructs the core bitwise as the whole image does ([`reconstruct_tile`]).

use crate::cpu::Kernel;
use crate::dict::Dictionary;
use crate::patch::{check_shape, PatchGrid};
use crate::sensing::CodedExposure;
use crate::video::{check_finite, Video};
use crate::{Error, Result};
use driver::Problem;
use ndarray::{Array3, ArrayView2, ArrayViewMut3};
use std::time::{Duration, Instant};

mod driver;
mod filter;
mod kernels;
mod table;

/// Atoms per block of the correlation kernel.
pub(crate) const BK: usize = 64;
/// Columns of `A_p` whose squared norm is at most this are treated as invisible and never selected.
///
/// ```
/// assert!(codedcam::solve::patch_sparse::MIN_COLUMN_NORM_SQ < 1e-6);
/// ```
pub const MIN_COLUMN_NORM_SQ: f32 = 1e-10;
/// The most atoms one patch's pursuit may select (the driver counts them in a byte).
///
/// ```
/// assert_eq!(codedcam::solve::patch_sparse::MAX_ATOMS, 255);
/// ```
pub const MAX_ATOMS: usize = 255;
/// The stopping rule of the per-patch OMP: the one rule type of every pursuit in codedcam, re-exported here.
/// For a patch with coded values `I_p`, `Sparsity(S)` selects `S` atoms, and `Error { tolerance, max_atoms }`
/// stops as soon as `‖A_p α − I_p‖` is within `tolerance` (`Relative(ρ)`: `ρ·‖I_p‖`; `Absolute(ε)`: `ε` in
/// coded-image units, the paper's squared `ε` of Eq. 3 being `ε²`), at `max_atoms` atoms at the latest (`None`:
/// `min(M², 255)`).
///
/// ```
/// use codedcam::solve::patch_sparse::{StopRule, Tolerance};
/// let rule = StopRule::Error { tolerance: Tolerance::Relative(0.5), max_atoms: Some(10) };
/// assert_eq!(rule.residual_sq_bound(4.0), Some(1.0));
/// ```
pub use crate::sparse::{StopRule, Tolerance};

/// The OMP settings a user chooses (the command line's `--sparsity`, `--tolerance`, `--stride`, Python's
/// `sparsity=`, `tolerance=`, `stride=`, a study configuration's `[omp]` table): the one place their defaults
/// are defined. [`OmpSettings::params`] gives the solver's full parameters.
///
/// ```
/// use codedcam::solve::patch_sparse::{OmpSettings, PatchSparseParams};
/// let o = OmpSettings::default();
/// assert_eq!((o.sparsity, o.tolerance, o.stride), (10, 1e-3, 1));
/// assert_eq!(o.params(), PatchSparseParams::default());
/// let p = OmpSettings { sparsity: 5, tolerance: 0.01, stride: 2 }.params();
/// assert_eq!((p.rule.max_atoms(), p.stride), (Some(5), 2));
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OmpSettings {
    /// Largest number of atoms per patch.
    pub sparsity: usize,
    /// Relative residual tolerance `ρ`: a patch stops once its residual norm is at most `ρ` times the norm of
    /// its coded patch.
    pub tolerance: f32,
    /// Patch stride in pixels (`1..=M`).
    pub stride: usize,
}

impl Default for OmpSettings {
    fn default() -> Self {
        OmpSettings {
            sparsity: 10,
            tolerance: 1e-3,
            stride: 1,
        }
    }
}

impl OmpSettings {
    /// The solver's parameters: these settings, the others at their defaults.
    ///
    /// ```
    /// let p = codedcam::solve::patch_sparse::OmpSettings { sparsity: 4, ..Default::default() }.params();
    /// assert_eq!(p.rule.max_atoms(), Some(4));
    /// ```
    pub fn params(&self) -> PatchSparseParams {
        PatchSparseParams {
            rule: StopRule::Error {
                tolerance: Tolerance::Relative(self.tolerance),
                max_atoms: Some(self.sparsity),
            },
            stride: self.stride,
            threads: None,
            progress_interval: 1000,
            kernel: None,
        }
    }
}

/// Parameters of [`reconstruct`].
///
/// ```
/// let p = codedcam::solve::PatchSparseParams::default();
/// assert_eq!((p.rule.max_atoms(), p.stride), (Some(10), 1));
/// assert!(p.validate().is_ok());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PatchSparseParams {
    /// When a patch's pursuit stops ([`StopRule`]): the default, from [`OmpSettings`], is at most 10 atoms or
    /// as soon as the residual is within `10⁻³` of the coded patch's norm. At most 255 atoms per patch.
    pub rule: StopRule,
    /// Distance between neighbouring patches, `1..=M`; the last row and column of patches always touch the
    /// border.
    pub stride: usize,
    /// Worker threads: `None` runs on the current rayon pool (use `pool.install` to choose one), `Some(n)`
    /// builds a pool of `n` threads for this call.
    pub threads: Option<usize>,
    /// The observer is called each time another `progress_interval` patches are done (and at the end).
    pub progress_interval: usize,
    /// The correlation kernel: `None` takes the one `CODEDCAM_KERNEL` names, else the fastest this processor
    /// supports ([`Kernel::select`]); one the processor cannot run is an error. Every kernel selects the same
    /// atoms (see [`Kernel`]).
    pub kernel: Option<Kernel>,
}

impl Default for PatchSparseParams {
    fn default() -> Self {
        OmpSettings::default().params()
    }
}

/// [`PatchSparseParams`] after validation.
///
/// ```
/// let v = codedcam::solve::PatchSparseParams::default().validate().unwrap();
/// assert_eq!(v.params().rule.max_atoms(), Some(10));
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
    /// use codedcam::solve::patch_sparse::{PatchSparseParams, StopRule};
    /// let mut p = PatchSparseParams::default();
    /// p.rule = StopRule::Sparsity(0);
    /// assert!(p.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<ValidPatchSparseParams> {
        if let Some(s) = self.rule.max_atoms().filter(|&s| s == 0 || s > MAX_ATOMS) {
            return Err(Error::param(
                "sparsity",
                format!("must be in 1..={MAX_ATOMS} atoms, got {s}"),
            ));
        }
        if let StopRule::Error { tolerance, .. } = self.rule {
            tolerance.validate()?;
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
/// #     elapsed: std::time::Duration::ZERO, never_open: None, sensing: SensingPath::Direct,
/// #     kernel: codedcam::cpu::Kernel::Portable };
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
    /// The correlation kernel that ran.
    pub kernel: Kernel,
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

/// Reconstructs a video `(T, H, W)` from a coded image `(H, W)` taken through the forward model `op` (its
/// mask `(T, H, W)`, binary or real-valued in `[0, 1]`, as every solver takes it) and a dictionary of
/// `T × M × M` atoms.
///
/// ```
/// use codedcam::dict::Dictionary;
/// use codedcam::sensing::CodedExposure;
/// use codedcam::solve::{patch_sparse, PatchSparseParams};
/// use ndarray::{Array2, Array3};
/// // 2 sub-frames, 2x2 patches, 3 atoms; a mask open on frame 0 on the left column, frame 1 on the right.
/// let atoms = Array2::from_shape_fn((3, 8), |(k, i)| ((k * 8 + i) % 5) as f32 + 1.0);
/// let d = Dictionary::normalized(atoms, 2, 2).unwrap();
/// let mask = Array3::from_shape_fn((2, 3, 3), |(t, _, x)| if (x % 2 == 0) == (t == 0) { 1.0 } else { 0.0 });
/// let op = CodedExposure::new(mask).unwrap();
/// let coded = Array2::from_elem((3, 3), 0.5);
/// let (video, info) = patch_sparse::reconstruct(&op, coded.view(), &d,
///     &PatchSparseParams::default(), None).unwrap();
/// assert_eq!(video.dim(), (2, 3, 3));
/// assert_eq!(info.patches, 4);
/// assert!(video.iter().all(|v| v.is_finite()));
/// ```
pub fn reconstruct(
    op: &CodedExposure,
    coded: ArrayView2<'_, f32>,
    dict: &Dictionary,
    params: &PatchSparseParams,
    observer: Option<Observer<'_>>,
) -> Result<(Video, PatchSparseInfo)> {
    let mut out = Array3::zeros(op.mask().raw_dim());
    let info = reconstruct_into(op, coded, dict, params, observer, out.view_mut())?;
    Ok((out, info))
}

/// [`reconstruct`] into a caller-provided `(T, H, W)` buffer (overwritten).
///
/// ```
/// use codedcam::dict::Dictionary;
/// use codedcam::sensing::CodedExposure;
/// use codedcam::solve::{patch_sparse, PatchSparseParams};
/// let d = Dictionary::normalized(ndarray::Array2::ones((2, 4)), 1, 2).unwrap();
/// let op = CodedExposure::new(ndarray::Array3::<f32>::ones((1, 2, 2))).unwrap();
/// let coded = ndarray::Array2::<f32>::ones((2, 2));
/// let mut out = ndarray::Array3::<f32>::zeros((1, 2, 2));
/// patch_sparse::reconstruct_into(&op, coded.view(), &d, &PatchSparseParams::default(), None,
///     out.view_mut()).unwrap();
/// assert!((out[[0, 1, 1]] - 1.0).abs() < 1e-5);
/// ```
pub fn reconstruct_into(
    op: &CodedExposure,
    coded: ArrayView2<'_, f32>,
    dict: &Dictionary,
    params: &PatchSparseParams,
    observer: Option<Observer<'_>>,
    out: ArrayViewMut3<'_, f32>,
) -> Result<PatchSparseInfo> {
    reconstruct_atoms_into(
        op,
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
/// use codedcam::sensing::CodedExposure;
/// use codedcam::solve::{patch_sparse, PatchSparseParams};
/// let mut atoms = ndarray::Array2::<f32>::ones((2, 4));
/// let op = CodedExposure::new(ndarray::Array3::<f32>::ones((1, 2, 2))).unwrap();
/// let coded = ndarray::Array2::<f32>::ones((2, 2));
/// let mut out = ndarray::Array3::<f32>::zeros((1, 2, 2));
/// let p = PatchSparseParams::default();
/// assert!(patch_sparse::reconstruct_atoms_into(&op, coded.view(), atoms.view(), 1, 2, &p, None,
///     out.view_mut()).is_ok());
/// atoms[[1, 3]] = f32::NAN;
/// assert!(patch_sparse::reconstruct_atoms_into(&op, coded.view(), atoms.view(), 1, 2, &p, None,
///     out.view_mut()).is_err());
/// ```
#[allow(clippy::too_many_arguments)]
pub fn reconstruct_atoms_into(
    op: &CodedExposure,
    coded: ArrayView2<'_, f32>,
    atoms: ArrayView2<'_, f32>,
    frames: usize,
    patch: usize,
    params: &PatchSparseParams,
    observer: Option<Observer<'_>>,
    out: ArrayViewMut3<'_, f32>,
) -> Result<PatchSparseInfo> {
    run_atoms(op, coded, atoms, frames, patch, params, observer, out, None)
}

/// The memory, in bytes, that [`reconstruct`] (and the other entry points) allocates on top of its inputs
/// and its output for `mask` (`(T, H, W)`), `atoms` atoms of `patch` x `patch` pixels and `params`, on
/// `threads` threads (or `params.threads` where set): the sensing rows (the table over the mask's distinct
/// temporal patterns with the filters' copies, or the regrouped dictionary), each thread's working memory
/// and the strips of rows of patches in flight. It is an upper bound, reached when the filters' tables are
/// built (they are not for tables whose values the filters cannot hold), so that a caller can check it
/// against the memory at hand before the solver takes it. Errors are those the solver would report for the
/// same settings (a kernel this processor lacks, a stride larger than the patch, a patch larger than the
/// image).
///
/// ```
/// use codedcam::solve::patch_sparse::{working_set, PatchSparseParams};
/// let p = PatchSparseParams::default();
/// // A single-bump mask (8 distinct patterns: a table of 8·49 rows of K values) and one whose pixels take
/// // 255 codes (more than 96 patterns: the dictionary regrouped, K·T·49 values).
/// let bump = ndarray::Array3::from_shape_fn((8, 64, 64), |(t, y, x)| ((y * 5 + x * 3) % 8 == t) as u8 as f32);
/// let many = ndarray::Array3::from_shape_fn((8, 64, 64), |(t, y, x)| {
///     let code = ((y * 64 + x) * 37 + 11) % 255 + 1;
///     ((code >> t) & 1) as f32
/// });
/// let a = working_set(bump.view(), 1000, 7, &p, 1).unwrap();
/// let b = working_set(many.view(), 1000, 7, &p, 1).unwrap();
/// assert!(a > 1000 * 8 * 49 * 4 && b > 1000 * 8 * 49 * 4);
/// assert!(working_set(bump.view(), 1000, 7, &p, 4).unwrap() > a);
/// assert!(working_set(bump.view(), 1000, 65, &p, 1).is_err());
/// ```
pub fn working_set(
    mask: ndarray::ArrayView3<'_, f32>,
    atoms: usize,
    patch: usize,
    params: &PatchSparseParams,
    threads: usize,
) -> Result<u128> {
    let params = params.validate()?;
    let p = params.params();
    let (t, h, w) = mask.dim();
    if patch == 0 {
        return Err(Error::param(
            "patch",
            "the patch size must be positive, got 0",
        ));
    }
    check_patches(patch, p.stride, (h, w))?;
    let grid = PatchGrid::new(h, w, patch, p.stride)?;
    let kernel = Kernel::select(p.kernel)?;
    let isa = kernels::Isa::of(kernel);
    let threads = p.threads.unwrap_or(threads).max(1);
    let n = patch * patch;
    let nb = atoms.max(1).div_ceil(BK);
    let scan = table::Patterns::scan(mask, n, nb);
    let direct = scan.too_many;
    let rows = table::rows_bytes(
        (t, h * w),
        (!direct).then_some(scan.patterns.len()),
        n,
        nb,
        isa,
        threads,
    );
    let (solve, g) = driver::solve_bytes(&grid, (t, h, w), patch, threads);
    let half = !direct && table::half_wanted(n, isa);
    let shape = |fp16: bool| driver::ScratchShape {
        n,
        cap: p.rule.max_atoms().unwrap_or(n).min(MAX_ATOMS),
        t,
        nb,
        g,
        direct,
        half,
        fp16,
        bf16: isa.bf16_filters(),
        q8: half && table::int8_wanted(isa),
    };
    // Whether the later sweeps multiply in half precision depends on the table's values: the larger.
    let scratch = driver::Scratch::bytes(shape(false)).max(if kernel == Kernel::Fp16 {
        driver::Scratch::bytes(shape(true))
    } else {
        0
    });
    Ok(rows + solve + scratch * threads as u128)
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
/// [`PatchGrid::within`]): `op` is the operator of the tile's part `(T, h, w)` of the whole mask and `coded`
/// `(h, w)` the tile's part of the coded image. Over the tile's core (the pixels at least [`Tile::halo`] away from a
/// tile edge that is not an image edge) the result is bitwise the whole-image [`reconstruct`] estimate there, for
/// any stride and any number of threads: every patch covering a core pixel lies in the tile, each patch is solved
/// the same way, and overlaps are summed in an order fixed by the grid. Outside the core the values are those of
/// the patches inside the tile only (0 where none covers a pixel).
///
/// ```
/// use codedcam::dict::dct::dct3;
/// use codedcam::sensing::CodedExposure;
/// use codedcam::solve::patch_sparse::{reconstruct, reconstruct_tile, Tile};
/// use codedcam::solve::PatchSparseParams;
/// use ndarray::{s, Array2, Array3};
/// let d = dct3(2, 3).unwrap();
/// let mask = Array3::from_shape_fn((2, 12, 12), |(t, y, x)| ((t + y * 5 + x * 3) % 2) as f32);
/// let coded = Array2::from_shape_fn((12, 12), |(y, x)| ((y * x) % 7) as f32 / 7.0);
/// let p = PatchSparseParams::default();
/// let op = CodedExposure::new(mask.clone()).unwrap();
/// let (whole, _) = reconstruct(&op, coded.view(), &d, &p, None).unwrap();
/// // The core rows 4..8 (all columns) from the tile of rows 2..10 (halo 2), with the tile's own operator.
/// let tile = Tile { origin: (2, 0), image: (12, 12) };
/// let tile_op = CodedExposure::new(mask.slice(s![.., 2..10, ..]).to_owned()).unwrap();
/// let (part, _) = reconstruct_tile(&tile_op, coded.slice(s![2..10, ..]), &d, &p, &tile, None).unwrap();
/// assert_eq!(part.slice(s![.., 2..6, ..]), whole.slice(s![.., 4..8, ..]));
/// ```
pub fn reconstruct_tile(
    op: &CodedExposure,
    coded: ArrayView2<'_, f32>,
    dict: &Dictionary,
    params: &PatchSparseParams,
    tile: &Tile,
    observer: Option<Observer<'_>>,
) -> Result<(Video, PatchSparseInfo)> {
    let mut out = Array3::zeros(op.mask().raw_dim());
    let info = run_atoms(
        op,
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

/// The patches' settings against the image: a stride of at most the patch size (so that patches cover the
/// image) and a patch no larger than the image.
fn check_patches(patch: usize, stride: usize, (h, w): (usize, usize)) -> Result<()> {
    if stride > patch {
        return Err(Error::param(
            "stride",
            format!(
                "must be in 1..={patch} (the patch size) so that patches cover the image, got {stride}"
            ),
        ));
    }
    if patch > h || patch > w {
        return Err(Error::param(
            "patch",
            format!("the patch size {patch} is larger than the image ({h} x {w})"),
        ));
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn run_atoms(
    op: &CodedExposure,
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
    // The operator holds a finite mask with values in [0, 1] (checked when it was built).
    let mask = op.mask();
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
            atoms.shape(),
        ));
    }
    if t != frames {
        return Err(Error::shape(
            "mask vs dictionary (sub-frames T)",
            format!("a mask of {frames} sub-frames, as the dictionary's atoms"),
            mask.shape(),
        ));
    }
    check_shape("coded image vs mask (H, W)", &[h, w], coded.shape())?;
    check_shape("output video vs mask", mask.shape(), out.shape())?;
    check_patches(patch, p.stride, (h, w))?;
    check_finite("coded image", coded)?;
    check_finite("dictionary", atoms)?;
    let grid = match tile {
        None => PatchGrid::new(h, w, patch, p.stride)?,
        Some(tl) => PatchGrid::within(tl.image, patch, p.stride, tl.origin, (h, w))?,
    };

    let kernel = Kernel::select(p.kernel)?;
    let run = || -> Result<PatchSparseInfo> {
        let problem = Problem::new(mask, coded, atoms, patch, p, kernel);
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
            kernel,
        })
    };
    crate::parallel::with_threads(p.threads, run)?
}

#[cfg(test)]
mod tests;
