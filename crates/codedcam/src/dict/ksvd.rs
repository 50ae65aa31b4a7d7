//! Dictionary learning by approximate K-SVD (Aharon–Elad–Bruckstein 2006; Rubinstein–Zibulevsky–Elad 2008),
//! following Rubinstein's ksvdbox `ksvd.m`.
//!
//! Each iteration:
//! 1. sparse-codes every training signal with [`BatchOmp`] (sparsity- or error-limited, [`KsvdParams::coding`]);
//! 2. updates the atoms in a random permutation, one alternating step per atom, never forming the error matrix:
//!    `d = X_Ω g − D(Γ_Ω g) + d_j(gᵀg)`, normalise, `g = X_Ωᵀd − Γ_Ωᵀ(Dᵀd) + (d_jᵀd)g`, written back at once
//!    (Gauss–Seidel: later atoms see the new atom and coefficients). An atom used by no signal is replaced by the
//!    worst-represented of up to [`KsvdParams::replace_candidates`] random signals not yet used for a replacement;
//! 3. clean-up: every atom not replaced in step 2 whose largest squared correlation with another atom exceeds
//!    `mu_threshold²`, or that fewer than [`KsvdParams::use_threshold`] signals use (`|γ| > 1e-7`), is replaced by
//!    the worst-represented unused signal.
//!
//! **Determinism and resume.** The randomness of iteration `i` (0-based) comes only from
//! `ChaCha8Rng::seed_from_u64(seed)` on stream `i + 1` (initialisation uses stream 0), and every product is computed
//! on fixed blocks, so a run continued from a [`KsvdState`] checkpoint gives bit for bit the dictionary of an
//! uninterrupted run, whatever the number of rayon threads. The atom update is sequential; coding, Gram matrices and
//! error evaluation are parallel.

use super::dct::overcomplete_dct3;
use super::Dictionary;
use crate::sparse::gemm::{self, axpy, dot};
use crate::sparse::{BatchOmp, OmpParams, SparseCodes, StopRule};
use crate::video::check_finite;
use crate::{Error, Result};
use ndarray::{Array2, ArrayView2};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::ops::ControlFlow;
use std::time::{Duration, Instant};

/// How K-SVD chooses its initial dictionary.
///
/// ```
/// assert_eq!(codedcam::dict::ksvd::KsvdInit::default(), codedcam::dict::ksvd::KsvdInit::Data);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum KsvdInit {
    /// `K` distinct random training signals of non-zero norm, normalised (ksvdbox's default).
    #[default]
    Data,
    /// The overcomplete DCT of [`overcomplete_dct3`] with `K` atoms.
    OvercompleteDct,
}

/// Parameters of [`train`]. Defaults follow ksvdbox: 10 iterations, `muthresh = 0.99`, 4 uses, 5000 candidates.
///
/// ```
/// let p = codedcam::dict::ksvd::KsvdParams::default();
/// assert_eq!((p.atoms, p.iterations, p.mu_threshold, p.use_threshold), (1000, 10, 0.99, 4));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KsvdParams {
    /// Number of atoms `K`; at most the number of training signals.
    pub atoms: usize,
    /// Sparse-coding rule (sparsity `T0`, or tolerance `ε` with an optional atom cap). Default `T0 = 8`.
    pub coding: OmpParams,
    /// Total number of iterations (a resumed run stops at the same total).
    pub iterations: usize,
    /// Seed of every random choice.
    pub seed: u64,
    /// Initial dictionary.
    pub init: KsvdInit,
    /// Clean-up threshold on the absolute correlation of two atoms, in `(0, 1]`.
    pub mu_threshold: f32,
    /// Clean-up threshold: atoms used by fewer signals are replaced.
    pub use_threshold: usize,
    /// How many random unused signals are examined to replace an unused atom (at least 1).
    pub replace_candidates: usize,
}

impl Default for KsvdParams {
    fn default() -> Self {
        KsvdParams {
            atoms: 1000,
            coding: OmpParams::sparsity(8),
            iterations: 10,
            seed: 0,
            init: KsvdInit::Data,
            mu_threshold: 0.99,
            use_threshold: 4,
            replace_candidates: 5000,
        }
    }
}

impl KsvdParams {
    /// Checks the parameters against `signals` training signals of length `dim`.
    ///
    /// ```
    /// let p = codedcam::dict::ksvd::KsvdParams { atoms: 200, ..Default::default() };
    /// assert!(p.validate(100, 441).is_err()); // more atoms than signals
    /// assert!(p.validate(1000, 441).is_ok());
    /// ```
    pub fn validate(&self, signals: usize, dim: usize) -> Result<()> {
        if self.atoms == 0 {
            return Err(Error::param("atoms", "must be at least 1, got 0"));
        }
        if self.atoms > signals {
            return Err(Error::param(
                "atoms",
                format!(
                    "{} atoms requested but only {signals} training signals: need at least as many signals as atoms",
                    self.atoms
                ),
            ));
        }
        self.coding.validate(self.atoms, dim)?;
        if !(self.mu_threshold > 0.0 && self.mu_threshold <= 1.0) {
            return Err(Error::param(
                "mu_threshold",
                format!("must be in (0, 1], got {}", self.mu_threshold),
            ));
        }
        if self.replace_candidates == 0 {
            return Err(Error::param(
                "replace_candidates",
                "must be at least 1, got 0",
            ));
        }
        Ok(())
    }
}

/// A checkpoint: the dictionary after `iteration` completed iterations.
///
/// ```
/// let d = codedcam::dict::dct::dct3(2, 2).unwrap();
/// let s = codedcam::dict::ksvd::KsvdState { dictionary: d, iteration: 3 };
/// assert_eq!(s.iteration, 3);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct KsvdState {
    /// The current dictionary.
    pub dictionary: Dictionary,
    /// Iterations completed.
    pub iteration: usize,
}

/// Wall-clock time of the stages of one iteration (coding split further into CPU time summed over threads).
///
/// ```
/// let t = codedcam::dict::ksvd::IterationTimings::default();
/// assert_eq!(t.total(), std::time::Duration::ZERO);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IterationTimings {
    /// Gram matrix `G = DᵀD` for coding (wall).
    pub gram: Duration,
    /// Batch-OMP of all signals, including the `α0 = X·Dᵀ` GEMMs (wall).
    pub coding: Duration,
    /// Of which the GEMMs, CPU time summed over threads.
    pub coding_gemm_cpu: Duration,
    /// Of which the pursuits, CPU time summed over threads.
    pub coding_pursuit_cpu: Duration,
    /// Sequential atom updates, including replacement of unused atoms (wall).
    pub atom_update: Duration,
    /// Representation errors of all signals (wall).
    pub error: Duration,
    /// Clean-up: second Gram matrix and replacements (wall).
    pub cleanup: Duration,
}

impl IterationTimings {
    /// Sum of the wall-clock stages.
    ///
    /// ```
    /// let t = codedcam::dict::ksvd::IterationTimings { gram: std::time::Duration::from_secs(1), ..Default::default() };
    /// assert_eq!(t.total().as_secs(), 1);
    /// ```
    pub fn total(&self) -> Duration {
        self.gram + self.coding + self.atom_update + self.error + self.cleanup
    }
}

/// What [`train`] reports to its observer after every iteration.
///
/// ```
/// let i = codedcam::dict::ksvd::KsvdInfo::default();
/// assert_eq!(i.iteration, 0);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KsvdInfo {
    /// Iterations completed (1 after the first).
    pub iteration: usize,
    /// The total requested.
    pub iterations: usize,
    /// RMS representation error `sqrt(‖X − DΓ‖²_F / (P·n))` after the atom update (before clean-up).
    pub rms_error: f64,
    /// Mean number of atoms per signal in the coding step.
    pub mean_atoms: f64,
    /// Atoms replaced because no signal used them.
    pub replaced_unused: usize,
    /// Atoms replaced by the clean-up (near-duplicates and rarely used).
    pub replaced_cleanup: usize,
    /// Wall time of this iteration.
    pub elapsed: Duration,
    /// Wall time since [`train`] was called.
    pub total_elapsed: Duration,
    /// Per-stage timings.
    pub timings: IterationTimings,
}

fn check_data(data: &ArrayView2<'_, f32>, frames: usize, patch: usize) -> Result<()> {
    if frames == 0 || patch == 0 {
        return Err(Error::param(
            "patch",
            format!("frames and patch size must be positive, got T = {frames}, M = {patch}"),
        ));
    }
    let n = frames * patch * patch;
    if data.ncols() != n || data.nrows() == 0 {
        return Err(Error::shape(
            "training data",
            format!("(P, {n}) with P >= 1 for {patch}x{patch}x{frames} patches"),
            data.shape(),
        ));
    }
    check_finite("training data", data.view())
}

fn iteration_rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// The initial dictionary [`train`] starts from (see [`KsvdInit`]); deterministic for `params.seed`.
///
/// ```
/// use codedcam::dict::ksvd::{initial_dictionary, KsvdParams};
/// let x = ndarray::Array2::from_shape_fn((30, 8), |(i, j)| ((i * 7 + j * 3) % 11) as f32 - 5.0);
/// let p = KsvdParams { atoms: 10, coding: codedcam::sparse::OmpParams::sparsity(2), ..Default::default() };
/// let d = initial_dictionary(x.view(), 2, 2, &p).unwrap();
/// assert_eq!(d.len(), 10);
/// ```
pub fn initial_dictionary(
    data: ArrayView2<'_, f32>,
    frames: usize,
    patch: usize,
    params: &KsvdParams,
) -> Result<Dictionary> {
    check_data(&data, frames, patch)?;
    params.validate(data.nrows(), data.ncols())?;
    match params.init {
        KsvdInit::OvercompleteDct => overcomplete_dct3(frames, patch, params.atoms),
        KsvdInit::Data => {
            let mut rng = iteration_rng(params.seed, 0);
            let p = data.nrows();
            let order = rand::seq::index::sample(&mut rng, p, p);
            let mut atoms = Array2::<f32>::zeros((params.atoms, data.ncols()));
            let mut k = 0;
            for i in order.iter() {
                if k == params.atoms {
                    break;
                }
                let row = data.row(i);
                let norm = row.dot(&row).sqrt();
                if norm > 0.0 && norm.is_finite() {
                    atoms.row_mut(k).assign(&row.mapv(|v| v / norm));
                    k += 1;
                }
            }
            if k < params.atoms {
                return Err(Error::Infeasible(format!(
                    "only {k} training signals are non-zero, {} atoms requested",
                    params.atoms
                )));
            }
            Dictionary::new(atoms, frames, patch)
        }
    }
}

/// Trains a dictionary with approximate K-SVD on `data` (`(P, T·M·M)`, one patch per row).
///
/// `resume`: a checkpoint to continue from (its dictionary must have `params.atoms` atoms of the same shape and
/// its iteration must not exceed `params.iterations`); `None` starts from [`initial_dictionary`]. After every
/// iteration `observer` receives the iteration's [`KsvdInfo`] and the new [`KsvdState`] (write a checkpoint there);
/// returning `ControlFlow::Break(())` stops training after that iteration. Returns the final state.
///
/// ```
/// use codedcam::dict::ksvd::{train, KsvdParams};
/// use std::ops::ControlFlow;
/// let x = ndarray::Array2::from_shape_fn((60, 8), |(i, j)| (((i * 7 + j * 3) % 11) as f32 - 5.0) / 5.0);
/// let p = KsvdParams { atoms: 12, iterations: 3, coding: codedcam::sparse::OmpParams::sparsity(2), ..Default::default() };
/// let mut seen = Vec::new();
/// let state = train(x.view(), 2, 2, &p, None, |info, _| { seen.push(info.iteration); ControlFlow::Continue(()) }).unwrap();
/// assert_eq!((state.iteration, seen), (3, vec![1, 2, 3]));
/// ```
pub fn train<F>(
    data: ArrayView2<'_, f32>,
    frames: usize,
    patch: usize,
    params: &KsvdParams,
    resume: Option<KsvdState>,
    mut observer: F,
) -> Result<KsvdState>
where
    F: FnMut(&KsvdInfo, &KsvdState) -> ControlFlow<()>,
{
    let start = Instant::now();
    check_data(&data, frames, patch)?;
    params.validate(data.nrows(), data.ncols())?;
    let mut state = match resume {
        Some(s) => {
            let d = &s.dictionary;
            if d.len() != params.atoms || d.frames() != frames || d.patch() != patch {
                return Err(Error::shape(
                    "resumed dictionary (K, T, M, M)",
                    &[params.atoms, frames, patch, patch],
                    &[d.len(), d.frames(), d.patch(), d.patch()],
                ));
            }
            if s.iteration > params.iterations {
                return Err(Error::param(
                    "iterations",
                    format!(
                        "the checkpoint has {} iterations, more than the {} requested",
                        s.iteration, params.iterations
                    ),
                ));
            }
            s
        }
        None => KsvdState {
            dictionary: initial_dictionary(data, frames, patch, params)?,
            iteration: 0,
        },
    };
    let x = data.as_standard_layout();
    let xs = x.as_slice().expect("standard layout");
    while state.iteration < params.iterations {
        let t0 = Instant::now();
        let mut atoms: Vec<f32> = state.dictionary.atoms().iter().copied().collect();
        let mut info = iterate(
            xs,
            data.nrows(),
            data.ncols(),
            &mut atoms,
            params,
            state.iteration,
        )?;
        let arr = Array2::from_shape_vec((params.atoms, data.ncols()), atoms)
            .map_err(|e| Error::Infeasible(format!("internal K-SVD error: {e}")))?;
        state = KsvdState {
            dictionary: Dictionary::new(arr, frames, patch)?,
            iteration: state.iteration + 1,
        };
        info.iteration = state.iteration;
        info.iterations = params.iterations;
        info.elapsed = t0.elapsed();
        info.total_elapsed = start.elapsed();
        if observer(&info, &state).is_break() {
            break;
        }
    }
    Ok(state)
}

/// [`train`] without checkpoints or observer: returns the trained dictionary.
///
/// ```
/// let x = ndarray::Array2::from_shape_fn((60, 8), |(i, j)| (((i * 5 + j * 3) % 7) as f32 - 3.0) / 3.0);
/// let p = codedcam::dict::ksvd::KsvdParams { atoms: 10, iterations: 2,
///     coding: codedcam::sparse::OmpParams::sparsity(2), ..Default::default() };
/// assert_eq!(codedcam::dict::ksvd::ksvd(x.view(), 2, 2, &p).unwrap().len(), 10);
/// ```
pub fn ksvd(
    data: ArrayView2<'_, f32>,
    frames: usize,
    patch: usize,
    params: &KsvdParams,
) -> Result<Dictionary> {
    train(data, frames, patch, params, None, |_, _| {
        ControlFlow::Continue(())
    })
    .map(|s| s.dictionary)
}

/// Squared representation error `‖x_i − Σ γ_k d_k‖²` of signal `i` (in `f64`), using `buf` (length n) as scratch.
fn signal_error(
    x: &[f32],
    atoms: &[f32],
    n: usize,
    idx: &[u32],
    val: &[f32],
    buf: &mut [f32],
) -> f64 {
    buf.copy_from_slice(x);
    for (&k, &v) in idx.iter().zip(val) {
        let k = k as usize;
        axpy(-v, &atoms[k * n..(k + 1) * n], buf);
    }
    buf.iter().map(|&r| r as f64 * r as f64).sum()
}

/// One K-SVD iteration (0-based index `it`) on `p` signals `xs` (row-major, length `n`); updates `atoms` in place.
fn iterate(
    xs: &[f32],
    p: usize,
    n: usize,
    atoms: &mut [f32],
    params: &KsvdParams,
    it: usize,
) -> Result<KsvdInfo> {
    let k_atoms = params.atoms;
    let mut timings = IterationTimings::default();
    let mut rng = iteration_rng(params.seed, it as u64 + 1);

    // 1. Sparse coding.
    let t = Instant::now();
    let view = ArrayView2::from_shape((k_atoms, n), &*atoms)
        .map_err(|e| Error::Infeasible(format!("internal K-SVD error: {e}")))?;
    let coder = BatchOmp::new(view, &params.coding)?;
    timings.gram = t.elapsed();
    let t = Instant::now();
    let (mut codes, stats) = coder.code_slice(xs, p);
    drop(coder);
    timings.coding = t.elapsed();
    timings.coding_gemm_cpu = stats.gemm;
    timings.coding_pursuit_cpu = stats.pursuit;
    let mean_atoms = codes.nnz() as f64 / p as f64;

    // 2. Atom update.
    let t = Instant::now();
    let (col_ptr, col_sig, col_slot) = transpose(&codes, k_atoms);
    let mut perm: Vec<usize> = (0..k_atoms).collect();
    perm.shuffle(&mut rng);
    let mut unused: Vec<u32> = (0..p as u32).collect();
    let mut replaced = vec![false; k_atoms];
    let mut replaced_unused = 0usize;
    let mut acc = vec![0.0f32; k_atoms];
    let mut mark = vec![false; k_atoms];
    let mut corr = vec![0.0f32; k_atoms];
    let mut touched: Vec<usize> = Vec::with_capacity(k_atoms);
    let mut d = vec![0.0f32; n];
    let mut g_new: Vec<f32> = Vec::new();
    for &j in &perm {
        let (a, b) = (col_ptr[j], col_ptr[j + 1]);
        if a == b {
            let (offsets, indices, values) = codes.raw_parts();
            if let Some(pos) = worst_of_random_unused(
                xs,
                n,
                atoms,
                &unused,
                offsets,
                indices,
                values,
                params.replace_candidates,
                &mut rng,
            ) && set_atom_from_signal(atoms, n, j, &xs[unused[pos] as usize * n..][..n])
            {
                replaced[j] = true;
                replaced_unused += 1;
                unused.swap_remove(pos);
            }
            continue;
        }
        let (offsets, indices, values) = codes.parts_mut();
        // d = X_Ω g − Σ_{k≠j} (Γ_Ω g)_k d_k   (the d_j(gᵀg) term cancels the k = j part of D(Γ_Ω g)).
        d.fill(0.0);
        touched.clear();
        for e in a..b {
            let i = col_sig[e] as usize;
            let gi = values[col_slot[e]];
            axpy(gi, &xs[i * n..(i + 1) * n], &mut d);
            for s in offsets[i]..offsets[i + 1] {
                let k = indices[s] as usize;
                if k == j {
                    continue;
                }
                if !mark[k] {
                    mark[k] = true;
                    touched.push(k);
                }
                acc[k] += values[s] * gi;
            }
        }
        for &k in &touched {
            axpy(-acc[k], &atoms[k * n..(k + 1) * n], &mut d);
        }
        let norm = d.iter().map(|&v| v as f64 * v as f64).sum::<f64>().sqrt();
        if norm > 0.0 && norm.is_finite() {
            let inv = (1.0 / norm) as f32;
            d.iter_mut().for_each(|v| *v *= inv);
            // g = X_Ωᵀd − Γ_Ωᵀ(Dᵀd) + (d_jᵀd)g, again with the k = j terms cancelled.
            for &k in &touched {
                corr[k] = dot(&atoms[k * n..(k + 1) * n], &d);
            }
            g_new.clear();
            for &i in &col_sig[a..b] {
                let i = i as usize;
                let mut s = dot(&xs[i * n..(i + 1) * n], &d);
                for t in offsets[i]..offsets[i + 1] {
                    let k = indices[t] as usize;
                    if k != j {
                        s -= values[t] * corr[k];
                    }
                }
                g_new.push(s);
            }
            atoms[j * n..(j + 1) * n].copy_from_slice(&d);
            for (e, &gv) in (a..b).zip(&g_new) {
                values[col_slot[e]] = gv;
            }
        }
        for &k in &touched {
            acc[k] = 0.0;
            mark[k] = false;
        }
    }
    timings.atom_update = t.elapsed();

    // Representation errors with the updated dictionary and coefficients.
    let t = Instant::now();
    let errs = all_errors(xs, n, atoms, &codes);
    let total_err: f64 = errs.iter().sum();
    let rms_error = (total_err / (p as f64 * n as f64)).sqrt();
    timings.error = t.elapsed();

    // 3. Clean-up.
    let t = Instant::now();
    let mut usecount = vec![0usize; k_atoms];
    {
        let (_, indices, values) = codes.raw_parts();
        for (&k, &v) in indices.iter().zip(values) {
            if v.abs() > 1e-7 {
                usecount[k as usize] += 1;
            }
        }
    }
    let g2 = gemm::gram(atoms, k_atoms, n);
    let mu2 = params.mu_threshold * params.mu_threshold;
    let mut cleared = vec![false; k_atoms];
    let mut newly: Vec<usize> = Vec::new();
    let mut replaced_cleanup = 0usize;
    for j in 0..k_atoms {
        if replaced[j] {
            continue;
        }
        let row = &g2[j * k_atoms..(j + 1) * k_atoms];
        let mut maxc = 0.0f32;
        for (k, &c) in row.iter().enumerate() {
            if k != j && !cleared[k] {
                maxc = maxc.max(c * c);
            }
        }
        for &k in &newly {
            let c = dot(&atoms[j * n..(j + 1) * n], &atoms[k * n..(k + 1) * n]);
            maxc = maxc.max(c * c);
        }
        if maxc > mu2 || usecount[j] < params.use_threshold {
            let mut best: Option<(usize, f64)> = None;
            for (pos, &i) in unused.iter().enumerate() {
                let e = errs[i as usize];
                if best.is_none_or(|(_, be)| e > be) {
                    best = Some((pos, e));
                }
            }
            if let Some((pos, _)) = best
                && set_atom_from_signal(atoms, n, j, &xs[unused[pos] as usize * n..][..n])
            {
                unused.swap_remove(pos);
                cleared[j] = true;
                newly.push(j);
                replaced_cleanup += 1;
            }
        }
    }
    timings.cleanup = t.elapsed();

    Ok(KsvdInfo {
        iteration: it + 1,
        iterations: params.iterations,
        rms_error,
        mean_atoms,
        replaced_unused,
        replaced_cleanup,
        elapsed: Duration::ZERO,
        total_elapsed: Duration::ZERO,
        timings,
    })
}

/// Sets atom `j` to the normalised signal `x`; false (atom unchanged) when `x` is zero.
fn set_atom_from_signal(atoms: &mut [f32], n: usize, j: usize, x: &[f32]) -> bool {
    let norm = x.iter().map(|&v| v as f64 * v as f64).sum::<f64>().sqrt();
    if !(norm > 0.0 && norm.is_finite()) {
        return false;
    }
    let inv = 1.0 / norm;
    for (a, &v) in atoms[j * n..(j + 1) * n].iter_mut().zip(x) {
        *a = (v as f64 * inv) as f32;
    }
    true
}

/// Column (per-atom) view of the codes: for atom `j`, entries `col_ptr[j]..col_ptr[j+1]` of `(signal, slot)`,
/// signals in increasing order.
fn transpose(codes: &SparseCodes, k_atoms: usize) -> (Vec<usize>, Vec<u32>, Vec<usize>) {
    let (offsets, indices, _) = codes.raw_parts();
    let mut col_ptr = vec![0usize; k_atoms + 1];
    for &k in indices {
        col_ptr[k as usize + 1] += 1;
    }
    for j in 0..k_atoms {
        col_ptr[j + 1] += col_ptr[j];
    }
    let mut fill = col_ptr.clone();
    let mut sig = vec![0u32; indices.len()];
    let mut slot = vec![0usize; indices.len()];
    for i in 0..codes.len() {
        for (s, &k) in indices
            .iter()
            .enumerate()
            .take(offsets[i + 1])
            .skip(offsets[i])
        {
            let k = k as usize;
            sig[fill[k]] = i as u32;
            slot[fill[k]] = s;
            fill[k] += 1;
        }
    }
    (col_ptr, sig, slot)
}

/// Among up to `cap` random entries of `unused`, the position of the signal with the largest current error.
#[allow(clippy::too_many_arguments)]
fn worst_of_random_unused(
    xs: &[f32],
    n: usize,
    atoms: &[f32],
    unused: &[u32],
    offsets: &[usize],
    indices: &[u32],
    values: &[f32],
    cap: usize,
    rng: &mut ChaCha8Rng,
) -> Option<usize> {
    if unused.is_empty() {
        return None;
    }
    let cand: Vec<usize> =
        rand::seq::index::sample(rng, unused.len(), cap.min(unused.len())).into_vec();
    let errs: Vec<f64> = cand
        .par_iter()
        .map_init(
            || vec![0.0f32; n],
            |buf, &pos| {
                let i = unused[pos] as usize;
                let (a, b) = (offsets[i], offsets[i + 1]);
                signal_error(
                    &xs[i * n..(i + 1) * n],
                    atoms,
                    n,
                    &indices[a..b],
                    &values[a..b],
                    buf,
                )
            },
        )
        .collect();
    let mut best = 0;
    for (c, &e) in errs.iter().enumerate() {
        if e > errs[best] {
            best = c;
        }
    }
    Some(cand[best])
}

/// Squared representation errors of all signals (parallel, per-signal so thread-independent).
fn all_errors(xs: &[f32], n: usize, atoms: &[f32], codes: &SparseCodes) -> Vec<f64> {
    let (offsets, indices, values) = codes.raw_parts();
    (0..codes.len())
        .into_par_iter()
        .map_init(
            || vec![0.0f32; n],
            |buf, i| {
                let (a, b) = (offsets[i], offsets[i + 1]);
                signal_error(
                    &xs[i * n..(i + 1) * n],
                    atoms,
                    n,
                    &indices[a..b],
                    &values[a..b],
                    buf,
                )
            },
        )
        .collect()
}

/// Concatenates dictionaries of the same `T` and `M` (e.g. the paper's 20 dictionaries of 5000 atoms).
///
/// ```
/// use codedcam::dict::{dct::dct3, haar::haar3, ksvd::merge};
/// let m = merge(&[dct3(2, 2).unwrap(), haar3(2, 2).unwrap()]).unwrap();
/// assert_eq!(m.len(), 16);
/// assert!(merge(&[dct3(2, 2).unwrap(), dct3(3, 2).unwrap()]).is_err());
/// ```
pub fn merge(dictionaries: &[Dictionary]) -> Result<Dictionary> {
    let first = dictionaries.first().ok_or_else(|| {
        Error::param("dictionaries", "at least one dictionary is needed to merge")
    })?;
    let (t, m) = (first.frames(), first.patch());
    let total: usize = dictionaries.iter().map(|d| d.len()).sum();
    let mut atoms = Array2::<f32>::zeros((total, first.dim()));
    let mut row = 0;
    for (i, d) in dictionaries.iter().enumerate() {
        if d.frames() != t || d.patch() != m {
            return Err(Error::shape(
                format!("atoms (T, M, M) of dictionary {i} to merge, as dictionary 0's"),
                &[t, m, m],
                &[d.frames(), d.patch(), d.patch()],
            ));
        }
        atoms
            .slice_mut(ndarray::s![row..row + d.len(), ..])
            .assign(&d.atoms());
        row += d.len();
    }
    Dictionary::new(atoms, t, m)
}

/// How well a dictionary represents a set of patches (see [`representation_error`]).
///
/// ```
/// let r = codedcam::dict::ksvd::Representation { rms: 0.1, psnr: 20.0, mean_atoms: 4.0 };
/// assert!(r.psnr > 0.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Representation {
    /// `sqrt(‖X − DΓ‖²_F / (P·n))`.
    pub rms: f64,
    /// `10·log10(1 / rms²)` (peak 1, for `[0, 1]` data; infinite for an exact representation).
    pub psnr: f64,
    /// Mean number of atoms per patch.
    pub mean_atoms: f64,
}

/// Codes `patches` (`(P, T·M·M)`) over `dictionary` with Batch-OMP and reports the representation error (the
/// learned-versus-analytic comparison of the paper's Fig. 6b).
///
/// ```
/// use codedcam::dict::{dct::dct3, ksvd::representation_error};
/// let d = dct3(2, 2).unwrap();
/// let x = ndarray::Array2::from_shape_fn((5, 8), |(i, j)| ((i + j) % 3) as f32);
/// let r = representation_error(&d, x.view(), &codedcam::sparse::OmpParams::sparsity(8)).unwrap();
/// assert!(r.rms < 1e-5); // a complete basis represents everything
/// ```
pub fn representation_error(
    dictionary: &Dictionary,
    patches: ArrayView2<'_, f32>,
    coding: &OmpParams,
) -> Result<Representation> {
    check_data(&patches, dictionary.frames(), dictionary.patch())?;
    let coder = BatchOmp::new(dictionary.atoms(), coding)?;
    let x = patches.as_standard_layout();
    let xs = x.as_slice().expect("standard layout");
    let (codes, _) = coder.code_slice(xs, patches.nrows());
    let atoms: Vec<f32> = dictionary.atoms().iter().copied().collect();
    let errs = all_errors(xs, patches.ncols(), &atoms, &codes);
    let mse = errs.iter().sum::<f64>() / (patches.len() as f64);
    Ok(Representation {
        rms: mse.sqrt(),
        psnr: if mse > 0.0 {
            -10.0 * mse.log10()
        } else {
            f64::INFINITY
        },
        mean_atoms: codes.nnz() as f64 / patches.nrows() as f64,
    })
}

/// `count` patches of i.i.d. uniform `[0, 1)` samples (`(count, T·M·M)`), from `ChaCha8Rng::seed_from_u64(seed)`:
/// the benchmark's input.
///
/// ```
/// let x = codedcam::dict::ksvd::random_patches(10, 9, 7, 1);
/// assert_eq!(x.dim(), (10, 441));
/// assert!(x.iter().all(|&v| (0.0..1.0).contains(&v)));
/// ```
pub fn random_patches(count: usize, frames: usize, patch: usize, seed: u64) -> Array2<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Array2::from_shape_simple_fn((count, frames * patch * patch), || rng.random::<f32>())
}

/// Times one K-SVD iteration (data initialisation, sparsity `sparsity`, `atoms` atoms) on `data`; the benchmark
/// behind `codedcam bench train`. Returns the iteration's [`KsvdInfo`] with its per-stage timings.
///
/// ```
/// let x = codedcam::dict::ksvd::random_patches(200, 2, 3, 1);
/// let info = codedcam::dict::ksvd::bench_iteration(x.view(), 2, 3, 50, 3, 7).unwrap();
/// assert_eq!(info.iteration, 1);
/// assert!(info.elapsed >= info.timings.coding);
/// ```
pub fn bench_iteration(
    data: ArrayView2<'_, f32>,
    frames: usize,
    patch: usize,
    atoms: usize,
    sparsity: usize,
    seed: u64,
) -> Result<KsvdInfo> {
    let params = KsvdParams {
        atoms,
        coding: OmpParams {
            rule: StopRule::Sparsity(sparsity),
            ..Default::default()
        },
        iterations: 1,
        seed,
        ..Default::default()
    };
    let mut out = KsvdInfo::default();
    train(data, frames, patch, &params, None, |info, _| {
        out = *info;
        ControlFlow::Continue(())
    })?;
    Ok(out)
}
