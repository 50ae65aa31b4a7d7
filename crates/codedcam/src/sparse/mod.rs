//! Generic sparse coding: orthogonal matching pursuit over a dictionary of atoms.
//!
//! * [`omp_cholesky`]: plain OMP with an incremental Cholesky factor of the Gram matrix of the selected atoms and
//!   an explicit residual; the reference implementation (computed in `f64`).
//! * [`BatchOmp`]: Batch-OMP of Rubinstein, Zibulevsky and Elad (2008), with the Gram matrix `G = DᵀD` computed
//!   once and the correlations `α0 = Dᵀx` of many signals computed as blocked GEMMs; the workhorse of K-SVD.
//!
//! Atoms are the **rows** of a `(K, n)` matrix (the layout of [`crate::dict::Dictionary`]); signals are the rows of
//! a `(P, n)` matrix. Both usual stopping modes (Rubinstein et al. 2008) are available through [`OmpParams`]:
//!
//! * sparsity-limited: stop when `|I| = T0`;
//! * error-limited: stop when the squared residual norm `e ≤ ε²`, or at `max_atoms`; `ε` is absolute or
//!   relative to the signal's norm ([`Tolerance`]).
//!
//! [`StopRule`] and [`Tolerance`] are also the stopping rule of the paper's per-patch OMP
//! ([`crate::solve::patch_sparse`]).
//!
//! In both modes a step also stops when the next atom is linearly dependent on the selected ones
//! (`G_kk − wᵀw ≤ gram_tolerance`, default `1e-12`, evaluated in `f64`), and when every correlation with the
//! residual is exactly zero (the residual is orthogonal to every atom, so no atom can reduce it).
//!
//! ```
//! use codedcam::sparse::{BatchOmp, OmpParams};
//! use ndarray::array;
//! let atoms = array![[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
//! let coder = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap();
//! let codes = coder.code(array![[0.1f32, -2.0, 0.5]].view()).unwrap();
//! let (idx, val) = codes.get(0);
//! assert_eq!(idx, &[1]);
//! assert!((val[0] + 2.0).abs() < 1e-6);
//! ```

pub(crate) mod gemm;

use crate::video::check_finite;
use crate::{Error, Result};
use ndarray::{Array2, ArrayView1, ArrayView2};
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// Signals per blocked GEMM `α0 = X·Dᵀ` in [`BatchOmp::code`] for dictionaries of at most 2048 atoms (the block
/// size depends only on `K`, never on the thread count, so results do not depend on threads).
///
/// ```
/// assert!(codedcam::sparse::CODING_BLOCK <= codedcam::sparse::CODING_BLOCK_LARGE);
/// ```
pub const CODING_BLOCK: usize = 128;

/// Signals per block for more than 2048 atoms: a larger block amortises packing the large `D` in each GEMM.
///
/// ```
/// assert_eq!(codedcam::sparse::CODING_BLOCK_LARGE, 512);
/// ```
pub const CODING_BLOCK_LARGE: usize = 512;

fn coding_block(k: usize) -> usize {
    if k > 2048 {
        CODING_BLOCK_LARGE
    } else {
        CODING_BLOCK
    }
}

/// A bound on the residual `r = x − D_I γ` of a pursuit, which stops as soon as the residual is within it.
///
/// Both variants bound the Euclidean norm (not its square): `Relative(ρ)` stops at `‖r‖ ≤ ρ·‖x‖`,
/// `Absolute(ε)` at `‖r‖ ≤ ε` in the units of the signal. The paper's `ε` of Eq. 3, a bound on the squared
/// norm, is `Absolute(ε.sqrt())`.
///
/// ```
/// use codedcam::sparse::Tolerance;
/// assert_eq!(Tolerance::Relative(0.5).residual_sq_bound(4.0), 1.0);
/// assert_eq!(Tolerance::Absolute(0.5).residual_sq_bound(4.0), 0.25);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tolerance {
    /// Stop when `‖r‖ ≤ ρ·‖x‖`, `ρ` finite and non-negative.
    Relative(f32),
    /// Stop when `‖r‖ ≤ ε`, `ε` finite and non-negative, in the units of the signal.
    Absolute(f32),
}

impl Tolerance {
    /// The bound on the squared residual norm for a signal whose squared norm is `signal_norm_sq`.
    ///
    /// ```
    /// assert_eq!(codedcam::sparse::Tolerance::Relative(0.5).residual_sq_bound(8.0), 2.0);
    /// ```
    pub fn residual_sq_bound(&self, signal_norm_sq: f64) -> f64 {
        match *self {
            Tolerance::Relative(r) => (r as f64) * (r as f64) * signal_norm_sq,
            Tolerance::Absolute(e) => (e as f64) * (e as f64),
        }
    }

    /// Checks that the bound is finite and non-negative (`tolerance` is the parameter's name in errors).
    ///
    /// ```
    /// use codedcam::sparse::Tolerance;
    /// assert!(Tolerance::Relative(0.1).validate().is_ok());
    /// assert!(Tolerance::Absolute(-1.0).validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<()> {
        let (Tolerance::Relative(v) | Tolerance::Absolute(v)) = *self;
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(Error::param(
                "tolerance",
                format!("must be finite and non-negative, got {self:?}"),
            ))
        }
    }
}

/// When a pursuit stops: the one stopping rule of every OMP in codedcam (the generic pursuits of this module and
/// the paper's per-patch OMP of [`crate::solve::patch_sparse`]).
///
/// ```
/// use codedcam::sparse::{StopRule, Tolerance};
/// let r = StopRule::Error { tolerance: Tolerance::Relative(1e-3), max_atoms: Some(10) };
/// assert_eq!(r.max_atoms(), Some(10));
/// assert_eq!(StopRule::Sparsity(4).max_atoms(), Some(4));
/// assert_eq!(StopRule::Sparsity(4).residual_sq_bound(9.0), None);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopRule {
    /// Sparsity-limited: select exactly `T0` atoms (fewer only if the signal is exhausted first); the residual
    /// is not tested.
    Sparsity(usize),
    /// Error-limited: stop as soon as the residual is within `tolerance`, or at `max_atoms` selected atoms
    /// (`None`: as many as can be independent, `min(K, n)`).
    Error {
        /// The bound on the residual.
        tolerance: Tolerance,
        /// Optional cap on the number of atoms.
        max_atoms: Option<usize>,
    },
}

impl StopRule {
    /// The cap on the number of atoms, when the rule sets one.
    ///
    /// ```
    /// use codedcam::sparse::{StopRule, Tolerance};
    /// assert_eq!(StopRule::Error { tolerance: Tolerance::Absolute(0.1), max_atoms: None }.max_atoms(), None);
    /// ```
    pub fn max_atoms(&self) -> Option<usize> {
        match *self {
            StopRule::Sparsity(t0) => Some(t0),
            StopRule::Error { max_atoms, .. } => max_atoms,
        }
    }

    /// The bound on the squared residual norm for a signal of squared norm `signal_norm_sq` (`None` for a
    /// sparsity-limited rule, which does not test the residual).
    ///
    /// ```
    /// use codedcam::sparse::{StopRule, Tolerance};
    /// let r = StopRule::Error { tolerance: Tolerance::Relative(0.5), max_atoms: None };
    /// assert_eq!(r.residual_sq_bound(4.0), Some(1.0));
    /// ```
    pub fn residual_sq_bound(&self, signal_norm_sq: f64) -> Option<f64> {
        match self {
            StopRule::Sparsity(_) => None,
            StopRule::Error { tolerance, .. } => Some(tolerance.residual_sq_bound(signal_norm_sq)),
        }
    }
}

/// Parameters of a pursuit. The default is sparsity-limited with `T0 = 8`.
///
/// ```
/// use codedcam::sparse::{OmpParams, StopRule};
/// let p = OmpParams::default();
/// assert_eq!(p.rule, StopRule::Sparsity(8));
/// assert!(OmpParams::sparsity(0).validate(10, 10).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OmpParams {
    /// The stopping rule.
    pub rule: StopRule,
    /// A candidate atom `k` is refused (and the pursuit stops) when `G_kk − wᵀw` is at most this value.
    pub gram_tolerance: f64,
}

impl Default for OmpParams {
    fn default() -> Self {
        OmpParams {
            rule: StopRule::Sparsity(8),
            gram_tolerance: 1e-12,
        }
    }
}

/// [`OmpParams`] checked against a dictionary size (see [`OmpParams::validate`]).
///
/// ```
/// let v = codedcam::sparse::OmpParams::sparsity(3).validate(100, 49).unwrap();
/// assert_eq!(v.max_atoms(), 3);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidOmpParams {
    max_atoms: usize,
    sparsity_mode: bool,
    tolerance: Tolerance,
    gram_tolerance: f64,
}

impl ValidOmpParams {
    /// The largest number of atoms a code can have.
    ///
    /// ```
    /// use codedcam::sparse::OmpParams;
    /// let v = OmpParams::error(0.1, None).validate(100, 49).unwrap();
    /// assert_eq!(v.max_atoms(), 49);
    /// ```
    pub fn max_atoms(&self) -> usize {
        self.max_atoms
    }

    /// The bound on the squared residual for a signal of squared norm `xtx` (unused in sparsity mode).
    fn eps2(&self, xtx: f64) -> f64 {
        self.tolerance.residual_sq_bound(xtx)
    }
}

impl OmpParams {
    /// Sparsity-limited pursuit with `t0` atoms.
    ///
    /// ```
    /// assert_eq!(codedcam::sparse::OmpParams::sparsity(5).rule, codedcam::sparse::StopRule::Sparsity(5));
    /// ```
    pub fn sparsity(t0: usize) -> Self {
        OmpParams {
            rule: StopRule::Sparsity(t0),
            ..Default::default()
        }
    }

    /// Error-limited pursuit: residual norm at most `epsilon`, at most `max_atoms` atoms.
    ///
    /// ```
    /// let p = codedcam::sparse::OmpParams::error(0.05, Some(12));
    /// assert!(p.validate(100, 49).is_ok());
    /// ```
    pub fn error(epsilon: f32, max_atoms: Option<usize>) -> Self {
        OmpParams {
            rule: StopRule::Error {
                tolerance: Tolerance::Absolute(epsilon),
                max_atoms,
            },
            ..Default::default()
        }
    }

    /// Error-limited pursuit: residual norm at most `rho` times the signal's norm, at most `max_atoms` atoms.
    ///
    /// ```
    /// use codedcam::sparse::{omp_cholesky, OmpParams, StopReason};
    /// let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// // ‖r‖ = 1 after the first atom, within 0.5·‖x‖ = 0.5·√10: one atom suffices.
    /// let c = omp_cholesky(atoms.view(), ndarray::array![3.0f32, 1.0].view(), &OmpParams::relative(0.5, None))
    ///     .unwrap();
    /// assert_eq!((c.indices.len(), c.stop), (1, StopReason::Tolerance));
    /// ```
    pub fn relative(rho: f32, max_atoms: Option<usize>) -> Self {
        OmpParams {
            rule: StopRule::Error {
                tolerance: Tolerance::Relative(rho),
                max_atoms,
            },
            ..Default::default()
        }
    }

    /// Checks the parameters for a dictionary of `n_atoms` atoms of length `dim`.
    ///
    /// The sparsity (or `max_atoms`) must be in `1..=min(K, n)`: more atoms than the signal length cannot be
    /// linearly independent. The tolerance must be finite and non-negative; `gram_tolerance` finite and non-negative.
    ///
    /// ```
    /// use codedcam::sparse::OmpParams;
    /// assert!(OmpParams::sparsity(50).validate(100, 49).is_err());
    /// assert!(OmpParams::error(f32::NAN, None).validate(100, 49).is_err());
    /// assert!(OmpParams::error(0.1, Some(0)).validate(100, 49).is_err());
    /// ```
    pub fn validate(&self, n_atoms: usize, dim: usize) -> Result<ValidOmpParams> {
        if n_atoms == 0 {
            return Err(Error::param("atoms", "the dictionary has zero atoms"));
        }
        if dim == 0 {
            return Err(Error::param("atoms", "atoms have length 0"));
        }
        if n_atoms > u32::MAX as usize {
            return Err(Error::param(
                "atoms",
                format!("at most {} atoms are supported, got {n_atoms}", u32::MAX),
            ));
        }
        if !(self.gram_tolerance.is_finite() && self.gram_tolerance >= 0.0) {
            return Err(Error::param(
                "gram_tolerance",
                format!(
                    "must be finite and non-negative, got {}",
                    self.gram_tolerance
                ),
            ));
        }
        let bound = n_atoms.min(dim);
        match self.rule {
            StopRule::Sparsity(t0) => {
                if t0 == 0 || t0 > bound {
                    return Err(Error::param(
                        "sparsity",
                        format!(
                            "must be in 1..={bound} (min of {n_atoms} atoms and signal length {dim}), got {t0}"
                        ),
                    ));
                }
                Ok(ValidOmpParams {
                    max_atoms: t0,
                    sparsity_mode: true,
                    tolerance: Tolerance::Absolute(0.0),
                    gram_tolerance: self.gram_tolerance,
                })
            }
            StopRule::Error {
                tolerance,
                max_atoms,
            } => {
                tolerance.validate()?;
                let m = max_atoms.unwrap_or(bound);
                if m == 0 || m > bound {
                    return Err(Error::param(
                        "max_atoms",
                        format!(
                            "must be in 1..={bound} (min of {n_atoms} atoms and signal length {dim}), got {m}"
                        ),
                    ));
                }
                Ok(ValidOmpParams {
                    max_atoms: m,
                    sparsity_mode: false,
                    tolerance,
                    gram_tolerance: self.gram_tolerance,
                })
            }
        }
    }
}

/// Why a pursuit stopped.
///
/// ```
/// use codedcam::sparse::{omp_cholesky, OmpParams, StopReason};
/// let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
/// let c = omp_cholesky(atoms.view(), ndarray::array![3.0f32, 1.0].view(), &OmpParams::sparsity(1)).unwrap();
/// assert_eq!(c.stop, StopReason::Sparsity);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StopReason {
    /// `|I| = T0` (sparsity mode).
    Sparsity,
    /// The residual reached `e ≤ ε²` (error mode).
    Tolerance,
    /// `max_atoms` atoms were selected before reaching the tolerance (error mode).
    MaxAtoms,
    /// The best next atom was linearly dependent on the selected ones (`G_kk − wᵀw ≤ gram_tolerance`).
    Dependent,
    /// Every correlation with the residual was exactly zero.
    ZeroResidual,
}

/// The code of one signal: selected atoms in selection order, their coefficients, and why the pursuit stopped.
///
/// ```
/// use codedcam::sparse::{omp_cholesky, OmpParams};
/// let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
/// let c = omp_cholesky(atoms.view(), ndarray::array![3.0f32, 1.0].view(), &OmpParams::sparsity(2)).unwrap();
/// assert_eq!(c.indices, vec![0, 1]);
/// assert!(c.residual_sq < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SparseCode {
    /// Selected atom indices, in the order the pursuit chose them.
    pub indices: Vec<usize>,
    /// Coefficient of each selected atom.
    pub coefs: Vec<f32>,
    /// Why the pursuit stopped.
    pub stop: StopReason,
    /// Squared residual norm `‖x − Dγ‖²` at the end (explicit in [`omp_cholesky`], the Batch-OMP recursion in
    /// [`BatchOmp::code_one`] in error mode, and recomputed from `α0` and `G` otherwise).
    pub residual_sq: f64,
}

/// Sparse codes of `P` signals (compressed rows): for each signal, atom indices and coefficients.
///
/// ```
/// use codedcam::sparse::{BatchOmp, OmpParams};
/// let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
/// let c = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap()
///     .code(ndarray::array![[0.0f32, 2.0], [3.0, 0.0]].view()).unwrap();
/// assert_eq!((c.len(), c.nnz(), c.n_atoms()), (2, 2, 2));
/// assert_eq!(c.to_dense()[[1, 0]], 3.0);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SparseCodes {
    n_atoms: usize,
    offsets: Vec<usize>,
    indices: Vec<u32>,
    values: Vec<f32>,
    stops: Vec<StopReason>,
}

impl SparseCodes {
    /// Number of signals `P`.
    ///
    /// ```
    /// # use codedcam::sparse::{BatchOmp, OmpParams};
    /// # let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let c = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap()
    ///     .code(ndarray::array![[0.0f32, 2.0]].view()).unwrap();
    /// assert_eq!(c.len(), 1);
    /// ```
    pub fn len(&self) -> usize {
        self.stops.len()
    }

    /// True when there are no signals.
    ///
    /// ```
    /// # use codedcam::sparse::{BatchOmp, OmpParams};
    /// # let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let c = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap()
    ///     .code(ndarray::Array2::<f32>::zeros((0, 2)).view()).unwrap();
    /// assert!(c.is_empty());
    /// ```
    pub fn is_empty(&self) -> bool {
        self.stops.is_empty()
    }

    /// Number of atoms `K` of the dictionary the codes refer to.
    ///
    /// ```
    /// # use codedcam::sparse::{BatchOmp, OmpParams};
    /// # let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let c = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap()
    ///     .code(ndarray::array![[0.0f32, 2.0]].view()).unwrap();
    /// assert_eq!(c.n_atoms(), 2);
    /// ```
    pub fn n_atoms(&self) -> usize {
        self.n_atoms
    }

    /// Total number of non-zeros.
    ///
    /// ```
    /// # use codedcam::sparse::{BatchOmp, OmpParams};
    /// # let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let c = BatchOmp::new(atoms.view(), &OmpParams::sparsity(2)).unwrap()
    ///     .code(ndarray::array![[1.0f32, 2.0]].view()).unwrap();
    /// assert_eq!(c.nnz(), 2);
    /// ```
    pub fn nnz(&self) -> usize {
        self.indices.len()
    }

    /// Indices and coefficients of signal `i` (selection order). Panics if `i >= len()`.
    ///
    /// ```
    /// # use codedcam::sparse::{BatchOmp, OmpParams};
    /// # let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let c = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap()
    ///     .code(ndarray::array![[1.0f32, 2.0]].view()).unwrap();
    /// assert_eq!(c.get(0).0, &[1]);
    /// ```
    pub fn get(&self, i: usize) -> (&[u32], &[f32]) {
        let (a, b) = (self.offsets[i], self.offsets[i + 1]);
        (&self.indices[a..b], &self.values[a..b])
    }

    /// Why the pursuit of signal `i` stopped. Panics if `i >= len()`.
    ///
    /// ```
    /// # use codedcam::sparse::{BatchOmp, OmpParams, StopReason};
    /// # let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let c = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap()
    ///     .code(ndarray::array![[1.0f32, 2.0]].view()).unwrap();
    /// assert_eq!(c.stop(0), StopReason::Sparsity);
    /// ```
    pub fn stop(&self, i: usize) -> StopReason {
        self.stops[i]
    }

    /// The compressed-row arrays `(offsets, indices, values)`: signal `i` owns `offsets[i]..offsets[i + 1]`.
    ///
    /// ```
    /// # use codedcam::sparse::{BatchOmp, OmpParams};
    /// # let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let c = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap()
    ///     .code(ndarray::array![[1.0f32, 2.0], [3.0, 0.0]].view()).unwrap();
    /// let (off, idx, _) = c.raw_parts();
    /// assert_eq!((off, idx), (&[0usize, 1, 2][..], &[1u32, 0][..]));
    /// ```
    pub fn raw_parts(&self) -> (&[usize], &[u32], &[f32]) {
        (&self.offsets, &self.indices, &self.values)
    }

    /// Mutable coefficients (same layout as [`SparseCodes::raw_parts`]); the support is fixed.
    ///
    /// ```
    /// # use codedcam::sparse::{BatchOmp, OmpParams};
    /// # let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let mut c = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap()
    ///     .code(ndarray::array![[1.0f32, 2.0]].view()).unwrap();
    /// c.values_mut()[0] = 5.0;
    /// assert_eq!(c.get(0).1, &[5.0]);
    /// ```
    pub fn values_mut(&mut self) -> &mut [f32] {
        &mut self.values
    }

    /// The dense `(P, K)` coefficient matrix.
    ///
    /// ```
    /// # use codedcam::sparse::{BatchOmp, OmpParams};
    /// # let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let c = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap()
    ///     .code(ndarray::array![[1.0f32, 2.0]].view()).unwrap();
    /// assert_eq!(c.to_dense(), ndarray::array![[0.0f32, 2.0]]);
    /// ```
    pub fn to_dense(&self) -> Array2<f32> {
        let mut out = Array2::zeros((self.len(), self.n_atoms));
        for i in 0..self.len() {
            let (idx, val) = self.get(i);
            for (&k, &v) in idx.iter().zip(val) {
                out[[i, k as usize]] += v;
            }
        }
        out
    }

    /// The represented signals `Γ·D`: `(P, n)` for a `(K, n)` atom matrix.
    ///
    /// ```
    /// # use codedcam::sparse::{BatchOmp, OmpParams};
    /// let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let c = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap()
    ///     .code(ndarray::array![[1.0f32, 2.0]].view()).unwrap();
    /// assert_eq!(c.reconstruct(atoms.view()).unwrap(), ndarray::array![[0.0f32, 2.0]]);
    /// ```
    pub fn reconstruct(&self, atoms: ArrayView2<'_, f32>) -> Result<Array2<f32>> {
        if atoms.nrows() != self.n_atoms {
            return Err(Error::shape(
                "atoms for reconstruction",
                format!("({}, n)", self.n_atoms),
                atoms.shape(),
            ));
        }
        let n = atoms.ncols();
        let mut out = Array2::zeros((self.len(), n));
        out.outer_iter_mut()
            .into_par_iter()
            .enumerate()
            .for_each(|(i, mut row)| {
                let (idx, val) = self.get(i);
                for (&k, &v) in idx.iter().zip(val) {
                    row.scaled_add(v, &atoms.row(k as usize));
                }
            });
        Ok(out)
    }

    /// Supports (read-only) and coefficients (mutable) at once, for in-place coefficient updates.
    pub(crate) fn parts_mut(&mut self) -> (&[usize], &[u32], &mut [f32]) {
        (&self.offsets, &self.indices, &mut self.values)
    }

    /// Builds codes from per-signal `(indices, coefficients)` lists.
    ///
    /// ```
    /// let c = codedcam::sparse::SparseCodes::from_lists(3, &[(vec![2], vec![1.5])]).unwrap();
    /// assert_eq!(c.to_dense()[[0, 2]], 1.5);
    /// assert!(codedcam::sparse::SparseCodes::from_lists(2, &[(vec![2], vec![1.5])]).is_err());
    /// ```
    pub fn from_lists(n_atoms: usize, codes: &[(Vec<usize>, Vec<f32>)]) -> Result<Self> {
        let mut out = SparseCodes {
            n_atoms,
            offsets: vec![0],
            indices: Vec::new(),
            values: Vec::new(),
            stops: Vec::new(),
        };
        for (i, (idx, val)) in codes.iter().enumerate() {
            if idx.len() != val.len() {
                return Err(Error::shape(
                    format!("code {i}"),
                    format!("{} coefficients", idx.len()),
                    &[val.len()],
                ));
            }
            for (&k, &v) in idx.iter().zip(val) {
                if k >= n_atoms {
                    return Err(Error::param(
                        "codes",
                        format!("code {i} uses atom {k}, expected < {n_atoms}"),
                    ));
                }
                out.indices.push(k as u32);
                out.values.push(v);
            }
            out.offsets.push(out.indices.len());
            out.stops.push(StopReason::Sparsity);
        }
        Ok(out)
    }
}

fn check_atoms(atoms: &ArrayView2<'_, f32>) -> Result<()> {
    check_finite("atoms", atoms.view())
}

/// Plain OMP with an incremental Cholesky factorisation and an explicit residual (the reference).
///
/// Per step: `α = Dᵀr`, pick `k = argmax_{k∉I} |α_k|`, extend the Cholesky factor `L` of `G_II` (computed from the
/// atoms in `f64`), solve `LLᵀγ = D_Iᵀx`, recompute `r = x − D_Iγ`. Everything is computed in `f64`.
/// `atoms` is `(K, n)`, one atom per row; atoms should be (near) unit-norm for the greedy choice to be meaningful.
///
/// ```
/// use codedcam::sparse::{omp_cholesky, OmpParams, StopReason};
/// let atoms = ndarray::array![[1.0f32, 0.0, 0.0], [0.0, 0.6, 0.8], [0.0, 1.0, 0.0]];
/// let x = ndarray::array![2.0f32, 0.6, 0.8];
/// let c = omp_cholesky(atoms.view(), x.view(), &OmpParams::error(1e-4, None)).unwrap();
/// assert_eq!(c.indices, vec![0, 1]);
/// assert_eq!(c.stop, StopReason::Tolerance);
/// ```
pub fn omp_cholesky(
    atoms: ArrayView2<'_, f32>,
    x: ArrayView1<'_, f32>,
    params: &OmpParams,
) -> Result<SparseCode> {
    let (k_atoms, n) = atoms.dim();
    let p = params.validate(k_atoms, n)?;
    if x.len() != n {
        return Err(Error::shape("signal", format!("({n})"), x.shape()));
    }
    check_atoms(&atoms)?;
    check_finite("signal", x.view())?;
    let xs: Vec<f64> = x.iter().map(|&v| v as f64).collect();
    let mut r = xs.clone();
    let dot_atoms = |a: usize, b: usize| -> f64 {
        atoms
            .row(a)
            .iter()
            .zip(atoms.row(b).iter())
            .map(|(&u, &v)| u as f64 * v as f64)
            .sum()
    };
    let mut sel: Vec<usize> = Vec::new();
    let mut selected = vec![false; k_atoms];
    let mut l = vec![0.0f64; p.max_atoms * p.max_atoms];
    let mut gamma: Vec<f64> = Vec::new();
    let mut e: f64 = xs.iter().map(|v| v * v).sum();
    let eps2 = p.eps2(e);
    let stop = loop {
        if !p.sparsity_mode && e <= eps2 {
            break StopReason::Tolerance;
        }
        if sel.len() == p.max_atoms {
            break if p.sparsity_mode {
                StopReason::Sparsity
            } else {
                StopReason::MaxAtoms
            };
        }
        // α = Dᵀ r
        let mut best = usize::MAX;
        let mut best_abs = -1.0f64;
        for (k, &taken) in selected.iter().enumerate() {
            if taken {
                continue;
            }
            let a: f64 = atoms
                .row(k)
                .iter()
                .zip(&r)
                .map(|(&d, &ri)| d as f64 * ri)
                .sum();
            if a.abs() > best_abs {
                best_abs = a.abs();
                best = k;
            }
        }
        if best == usize::MAX || best_abs == 0.0 {
            break StopReason::ZeroResidual;
        }
        let m = sel.len();
        let gkk = dot_atoms(best, best);
        let mut w = vec![0.0f64; m];
        for i in 0..m {
            let mut s = dot_atoms(sel[i], best);
            for j in 0..i {
                s -= l[i * p.max_atoms + j] * w[j];
            }
            w[i] = s / l[i * p.max_atoms + i];
        }
        let diag = gkk - w.iter().map(|v| v * v).sum::<f64>();
        if diag <= p.gram_tolerance {
            break StopReason::Dependent;
        }
        for (j, wj) in w.iter().enumerate() {
            l[m * p.max_atoms + j] = *wj;
        }
        l[m * p.max_atoms + m] = diag.sqrt();
        sel.push(best);
        selected[best] = true;
        // Solve L Lᵀ γ = D_Iᵀ x.
        let rhs: Vec<f64> = sel
            .iter()
            .map(|&k| {
                atoms
                    .row(k)
                    .iter()
                    .zip(&xs)
                    .map(|(&d, &v)| d as f64 * v)
                    .sum()
            })
            .collect();
        gamma = chol_solve(&l, p.max_atoms, sel.len(), &rhs);
        // r = x − D_I γ
        r.copy_from_slice(&xs);
        for (&k, &g) in sel.iter().zip(&gamma) {
            for (ri, &d) in r.iter_mut().zip(atoms.row(k).iter()) {
                *ri -= g * d as f64;
            }
        }
        e = r.iter().map(|v| v * v).sum();
        if p.sparsity_mode && sel.len() == p.max_atoms {
            break StopReason::Sparsity;
        }
    };
    Ok(SparseCode {
        coefs: gamma.iter().map(|&g| g as f32).collect(),
        indices: sel,
        stop,
        residual_sq: e,
    })
}

/// Solves `L Lᵀ γ = rhs` for the leading `m×m` block of the row-major `L` with row stride `ld`.
fn chol_solve(l: &[f64], ld: usize, m: usize, rhs: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0f64; m];
    chol_solve_into(l, ld, m, rhs, &mut y);
    y
}

fn chol_solve_into(l: &[f64], ld: usize, m: usize, rhs: &[f64], y: &mut [f64]) {
    for i in 0..m {
        let mut s = rhs[i];
        for j in 0..i {
            s -= l[i * ld + j] * y[j];
        }
        y[i] = s / l[i * ld + i];
    }
    for i in (0..m).rev() {
        let mut s = y[i];
        for j in i + 1..m {
            s -= l[j * ld + i] * y[j];
        }
        y[i] = s / l[i * ld + i];
    }
}

/// Per-thread work space of Batch-OMP (allocated once per worker, reused for every signal).
struct Scratch {
    alpha: Vec<f32>,
    selected: Vec<bool>,
    sel: Vec<usize>,
    l: Vec<f64>,
    w: Vec<f64>,
    rhs: Vec<f64>,
    gamma: Vec<f64>,
    alpha0: Vec<f32>,
}

impl Scratch {
    fn new(k: usize, max_atoms: usize) -> Self {
        Scratch {
            alpha: vec![0.0; k],
            selected: vec![false; k],
            sel: Vec::with_capacity(max_atoms),
            l: vec![0.0; max_atoms * max_atoms],
            w: vec![0.0; max_atoms],
            rhs: vec![0.0; max_atoms],
            gamma: vec![0.0; max_atoms],
            alpha0: Vec::new(),
        }
    }
}

/// Time spent in the two stages of [`BatchOmp::code_with_stats`], summed over worker threads (CPU time).
///
/// ```
/// let s = codedcam::sparse::CodingStats::default();
/// assert_eq!(s.gemm, std::time::Duration::ZERO);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CodingStats {
    /// The blocked products `α0 = X·Dᵀ`.
    pub gemm: Duration,
    /// The per-signal pursuits.
    pub pursuit: Duration,
}

/// Batch-OMP over a fixed dictionary: the Gram matrix is computed once in [`BatchOmp::new`].
///
/// ```
/// use codedcam::sparse::{BatchOmp, OmpParams, StopReason};
/// let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
/// let coder = BatchOmp::new(atoms.view(), &OmpParams::error(0.5, None)).unwrap();
/// let c = coder.code_one(ndarray::array![3.0f32, 0.4].view()).unwrap();
/// assert_eq!((c.indices.clone(), c.stop), (vec![0], StopReason::Tolerance));
/// ```
#[derive(Debug, Clone)]
pub struct BatchOmp {
    /// The atoms and their Gram matrix, shared by the coders [`BatchOmp::with_params`] makes.
    atoms: std::sync::Arc<[f32]>,
    gram: std::sync::Arc<[f32]>,
    k: usize,
    n: usize,
    params: ValidOmpParams,
}

impl BatchOmp {
    /// Validates `params` against the `(K, n)` atom matrix and computes `G = DᵀD` (in parallel, deterministic).
    ///
    /// ```
    /// use codedcam::sparse::{BatchOmp, OmpParams};
    /// let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// assert!(BatchOmp::new(atoms.view(), &OmpParams::sparsity(3)).is_err());
    /// ```
    pub fn new(atoms: ArrayView2<'_, f32>, params: &OmpParams) -> Result<Self> {
        let (k, n) = atoms.dim();
        let params = params.validate(k, n)?;
        check_atoms(&atoms)?;
        let atoms: Vec<f32> = atoms.as_standard_layout().iter().copied().collect();
        let gram = gemm::gram(&atoms, k, n);
        Ok(BatchOmp {
            atoms: atoms.into(),
            gram: gram.into(),
            k,
            n,
            params,
        })
    }

    /// The same dictionary with other parameters: the atoms and the Gram matrix are shared, not
    /// recomputed (a denoiser whose tolerance changes from call to call builds the Gram matrix once).
    ///
    /// ```
    /// use codedcam::sparse::{BatchOmp, OmpParams};
    /// let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let one = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap();
    /// let two = one.with_params(&OmpParams::sparsity(2)).unwrap();
    /// assert_eq!((two.params().max_atoms(), two.gram()), (2, one.gram()));
    /// assert!(one.with_params(&OmpParams::sparsity(3)).is_err());
    /// ```
    pub fn with_params(&self, params: &OmpParams) -> Result<Self> {
        Ok(BatchOmp {
            atoms: self.atoms.clone(),
            gram: self.gram.clone(),
            k: self.k,
            n: self.n,
            params: params.validate(self.k, self.n)?,
        })
    }

    /// The Gram matrix `G = DᵀD`, `(K, K)`.
    ///
    /// ```
    /// use codedcam::sparse::{BatchOmp, OmpParams};
    /// let atoms = ndarray::array![[1.0f32, 0.0], [0.6, 0.8]];
    /// let coder = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap();
    /// assert!((coder.gram()[[0, 1]] - 0.6).abs() < 1e-6);
    /// ```
    pub fn gram(&self) -> ArrayView2<'_, f32> {
        ArrayView2::from_shape((self.k, self.k), &self.gram).expect("gram is K x K")
    }

    /// The validated parameters.
    ///
    /// ```
    /// use codedcam::sparse::{BatchOmp, OmpParams};
    /// let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// assert_eq!(BatchOmp::new(atoms.view(), &OmpParams::sparsity(2)).unwrap().params().max_atoms(), 2);
    /// ```
    pub fn params(&self) -> &ValidOmpParams {
        &self.params
    }

    /// Codes one signal (`α0 = Dᵀx` computed directly).
    ///
    /// ```
    /// use codedcam::sparse::{BatchOmp, OmpParams};
    /// let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let c = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap()
    ///     .code_one(ndarray::array![1.0f32, -4.0].view()).unwrap();
    /// assert_eq!(c.indices, vec![1]);
    /// ```
    pub fn code_one(&self, x: ArrayView1<'_, f32>) -> Result<SparseCode> {
        if x.len() != self.n {
            return Err(Error::shape("signal", format!("({})", self.n), x.shape()));
        }
        check_finite("signal", x.view())?;
        let x: Vec<f32> = x.iter().copied().collect();
        let mut scratch = Scratch::new(self.k, self.params.max_atoms);
        let mut alpha0 = vec![0.0f32; self.k];
        gemm::abt_seq(&x, 1, &self.atoms, self.k, self.n, &mut alpha0);
        let xtx: f64 = x.iter().map(|&v| v as f64 * v as f64).sum();
        let mut idx = Vec::new();
        let mut val = Vec::new();
        let (stop, e) = self.pursue(&alpha0, xtx, &mut scratch, &mut idx, &mut val);
        Ok(SparseCode {
            indices: idx.into_iter().map(|i| i as usize).collect(),
            coefs: val,
            stop,
            residual_sq: e,
        })
    }

    /// Codes every row of `signals` (`(P, n)`). See [`BatchOmp::code_with_stats`].
    ///
    /// ```
    /// use codedcam::sparse::{BatchOmp, OmpParams};
    /// let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let coder = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap();
    /// assert!(coder.code(ndarray::array![[1.0f32, 2.0, 3.0]].view()).is_err());
    /// ```
    pub fn code(&self, signals: ArrayView2<'_, f32>) -> Result<SparseCodes> {
        self.code_with_stats(signals).map(|(c, _)| c)
    }

    /// Codes every row of `signals` and reports where the time went.
    ///
    /// Signals are processed in blocks of [`CODING_BLOCK`] (or [`CODING_BLOCK_LARGE`] above 2048 atoms): one sequential GEMM gives `α0` for the block, then
    /// Batch-OMP runs on each signal with per-worker scratch buffers (no allocation per signal). Blocks are
    /// distributed with rayon; the result does not depend on the number of threads.
    ///
    /// ```
    /// use codedcam::sparse::{BatchOmp, OmpParams};
    /// let atoms = ndarray::array![[1.0f32, 0.0], [0.0, 1.0]];
    /// let coder = BatchOmp::new(atoms.view(), &OmpParams::sparsity(1)).unwrap();
    /// let (codes, stats) = coder.code_with_stats(ndarray::array![[1.0f32, 2.0]].view()).unwrap();
    /// assert_eq!(codes.len(), 1);
    /// assert!(stats.gemm >= std::time::Duration::ZERO);
    /// ```
    pub fn code_with_stats(
        &self,
        signals: ArrayView2<'_, f32>,
    ) -> Result<(SparseCodes, CodingStats)> {
        if signals.ncols() != self.n {
            return Err(Error::shape(
                "signals",
                format!("(P, {})", self.n),
                signals.shape(),
            ));
        }
        check_finite("signals", signals.view())?;
        let x = signals.as_standard_layout();
        let xs = x.as_slice().expect("standard layout");
        Ok(self.code_slice(xs, signals.nrows()))
    }

    /// Codes `p` row-major signals of length `n` held in `xs` (validated by the caller).
    pub(crate) fn code_slice(&self, xs: &[f32], p: usize) -> (SparseCodes, CodingStats) {
        let (k, n) = (self.k, self.n);
        let max_atoms = self.params.max_atoms;
        struct Block {
            counts: Vec<usize>,
            idx: Vec<u32>,
            val: Vec<f32>,
            stops: Vec<StopReason>,
            gemm: Duration,
            pursuit: Duration,
        }
        let blocks: Vec<Block> = xs
            .par_chunks(coding_block(k) * n.max(1))
            .map_init(
                || Scratch::new(k, max_atoms),
                |scratch, xb| {
                    let rows = xb.len() / n;
                    let t0 = Instant::now();
                    let mut alpha0 = std::mem::take(&mut scratch.alpha0);
                    alpha0.resize(rows * k, 0.0);
                    gemm::abt_seq(xb, rows, &self.atoms, k, n, &mut alpha0[..rows * k]);
                    let t1 = Instant::now();
                    let mut b = Block {
                        counts: Vec::with_capacity(rows),
                        idx: Vec::with_capacity(rows * max_atoms),
                        val: Vec::with_capacity(rows * max_atoms),
                        stops: Vec::with_capacity(rows),
                        gemm: t1 - t0,
                        pursuit: Duration::ZERO,
                    };
                    for r in 0..rows {
                        let x = &xb[r * n..(r + 1) * n];
                        let xtx: f64 = x.iter().map(|&v| v as f64 * v as f64).sum();
                        let before = b.idx.len();
                        let (stop, _) = self.pursue(
                            &alpha0[r * k..(r + 1) * k],
                            xtx,
                            scratch,
                            &mut b.idx,
                            &mut b.val,
                        );
                        b.counts.push(b.idx.len() - before);
                        b.stops.push(stop);
                    }
                    b.pursuit = t1.elapsed();
                    scratch.alpha0 = alpha0;
                    b
                },
            )
            .collect();
        let nnz: usize = blocks.iter().map(|b| b.idx.len()).sum();
        let mut out = SparseCodes {
            n_atoms: k,
            offsets: Vec::with_capacity(p + 1),
            indices: Vec::with_capacity(nnz),
            values: Vec::with_capacity(nnz),
            stops: Vec::with_capacity(p),
        };
        out.offsets.push(0);
        let mut stats = CodingStats::default();
        for b in blocks {
            let mut off = out.indices.len();
            for c in &b.counts {
                off += c;
                out.offsets.push(off);
            }
            out.indices.extend_from_slice(&b.idx);
            out.values.extend_from_slice(&b.val);
            out.stops.extend_from_slice(&b.stops);
            stats.gemm += b.gemm;
            stats.pursuit += b.pursuit;
        }
        (out, stats)
    }

    /// Batch-OMP for one signal given `α0 = Dᵀx` and `xᵀx`; appends the code to `idx`/`val`.
    /// Returns the stop reason and the squared residual norm (the error-mode recursion).
    fn pursue(
        &self,
        alpha0: &[f32],
        xtx: f64,
        s: &mut Scratch,
        idx: &mut Vec<u32>,
        val: &mut Vec<f32>,
    ) -> (StopReason, f64) {
        let p = &self.params;
        let k_atoms = self.k;
        let ld = p.max_atoms;
        let g = &self.gram;
        s.alpha.copy_from_slice(alpha0);
        for &k in &s.sel {
            s.selected[k] = false;
        }
        s.sel.clear();
        let mut e = xtx;
        let mut delta_prev = 0.0f64;
        let eps2 = p.eps2(xtx);
        let stop = loop {
            if !p.sparsity_mode && e <= eps2 {
                break StopReason::Tolerance;
            }
            if s.sel.len() == p.max_atoms {
                break if p.sparsity_mode {
                    StopReason::Sparsity
                } else {
                    StopReason::MaxAtoms
                };
            }
            // k = argmax_{k ∉ I} |α_k|
            // Selected atoms have their α zeroed below, so they can only win when every |α| is 0.
            let (best, best_abs) = gemm::argmax_abs(&s.alpha);
            if best == usize::MAX || best_abs == 0.0 || s.selected[best] {
                break StopReason::ZeroResidual;
            }
            let m = s.sel.len();
            let grow = &g[best * k_atoms..(best + 1) * k_atoms];
            let gkk = grow[best] as f64;
            // Solve L w = G_{I,k}.
            for i in 0..m {
                let mut acc = grow[s.sel[i]] as f64;
                for j in 0..i {
                    acc -= s.l[i * ld + j] * s.w[j];
                }
                s.w[i] = acc / s.l[i * ld + i];
            }
            let diag = gkk - s.w[..m].iter().map(|v| v * v).sum::<f64>();
            if diag <= p.gram_tolerance {
                break StopReason::Dependent;
            }
            for j in 0..m {
                s.l[m * ld + j] = s.w[j];
            }
            s.l[m * ld + m] = diag.sqrt();
            s.sel.push(best);
            s.selected[best] = true;
            let m = m + 1;
            for (r, &k) in s.rhs[..m].iter_mut().zip(&s.sel) {
                *r = alpha0[k] as f64;
            }
            chol_solve_into(&s.l, ld, m, &s.rhs[..m], &mut s.gamma[..m]);
            // α = α0 − G_{:,I} γ_I (rows of the symmetric G).
            s.alpha.copy_from_slice(alpha0);
            for (&k, &gam) in s.sel.iter().zip(&s.gamma[..m]) {
                gemm::axpy(
                    -(gam as f32),
                    &g[k * k_atoms..(k + 1) * k_atoms],
                    &mut s.alpha,
                );
            }
            // α_I = 0 in exact arithmetic (the residual is orthogonal to the selected atoms); make it exact so the
            // argmax above never re-selects an atom.
            for &k in &s.sel {
                s.alpha[k] = 0.0;
            }
            if !p.sparsity_mode {
                // δ = γ_Iᵀ β_I with β_I = G_II γ_I.
                let mut delta = 0.0f64;
                for (a, &ka) in s.sel.iter().enumerate() {
                    let row = &g[ka * k_atoms..(ka + 1) * k_atoms];
                    let beta: f64 = s
                        .sel
                        .iter()
                        .zip(&s.gamma[..m])
                        .map(|(&kb, &gb)| row[kb] as f64 * gb)
                        .sum();
                    delta += s.gamma[a] * beta;
                }
                e = e - delta + delta_prev;
                delta_prev = delta;
            } else if m == p.max_atoms {
                break StopReason::Sparsity;
            }
        };
        let m = s.sel.len();
        if p.sparsity_mode {
            // e = xᵀx − γᵀα0_I for the least-squares γ.
            let fit: f64 = s
                .sel
                .iter()
                .zip(&s.gamma[..m])
                .map(|(&k, &gam)| gam * alpha0[k] as f64)
                .sum();
            e = (xtx - fit).max(0.0);
        }
        for (&k, &gam) in s.sel.iter().zip(&s.gamma[..m]) {
            idx.push(k as u32);
            val.push(gam as f32);
        }
        (stop, e)
    }
}
