//! The half-precision filter of the later sweeps (with AVX2, of every sweep: the first from the bfloat16
//! table, bounding the column norms too, the later ones from an 8-bit table, [`super::kernels::int8`]):
//! phase 1 bounds, from the reduced copy of the table, the best score of every block (with AVX2, of every
//! quarter of a block) from above and the sweep's best score from below, with rigorous error bounds; phase 2
//! recomputes exactly in f32 only the blocks (quarters) that may hold the best atom, the largest bound
//! first, and skips those that can no longer beat the best found, so the selected atoms, and the result,
//! are bitwise those of the f32 kernel.

#[cfg(doc)]
use super::kernels::update_best;
use super::kernels::{
    inverse_norms, lane_correlations, prefetch, sqrt_max, update_best_lanes, Pass,
};
use super::BK;
use rayon::prelude::*;

// The filters run on x86-64 only: elsewhere their inputs, buffers and phase 2 are compiled but unused.

/// The read-only inputs of a half-precision sweep.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
#[derive(Clone, Copy)]
pub(crate) struct HalfInputs<'a> {
    /// The table in half precision.
    pub(crate) half: &'a [u16],
    /// The unit-norm residuals of the active patches in half precision, each value twice, `[active][j]`
    /// (AVX512-FP16 only, else empty).
    pub(crate) r16: &'a [u32],
    /// The row offsets of the active patches, `[active][j]` (AVX512-FP16 only, else empty).
    pub(crate) offs_act: &'a [u32],
    /// Squared residual norms.
    pub(crate) rnorm: &'a [f64],
    /// The square roots of the inverse squared column norms (the AVX-512 f16 sweep, else empty).
    pub(crate) sinvn: &'a [f32],
    /// The largest square root per (block, patch).
    pub(crate) smax: &'a [f32],
    /// The square roots in half precision, `[block][patch][lane]` (AVX512-FP16 only, else empty).
    pub(crate) sinv16: &'a [u16],
    /// `‖r‖` of the active patches, `[active]` (the AVX512-FP16 and AVX2 sweeps, else empty).
    pub(crate) rn: &'a [f32],
}

/// The column norms phase 2 scores with: `invn` (`1/q`), and for the AVX2 filter, whose first sweep only
/// bounds the norms, the bounds `sinvn` (`s ≥ 1/√q`, `[block][patch][lane]`) and `kap` (`κ·s ≤ 1/√q`,
/// `[block][patch][quarter]`) that it completes: where `kap` is 1, that quarter's `invn` is exact and its
/// `sinvn` is `√invn`.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct Norms<'a> {
    pub(crate) invn: &'a mut [f32],
    /// `(sinvn, kap)` (the AVX2 filter), or `None` when `invn` is exact everywhere.
    pub(crate) lazy: Option<(&'a mut [f32], &'a mut [f32])>,
}

/// The per-thread buffers of a half-precision sweep (all but `cands` only for the AVX512-FP16 one).
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct HalfBuffers<'a> {
    /// The (block, active patch) pairs to recompute exactly (every half-precision sweep).
    pub(crate) cands: &'a mut Vec<(u32, u32)>,
    pub(crate) acc16: &'a mut [Acc16],
    pub(crate) out16: &'a mut [u16],
    pub(crate) out32: &'a mut [f32],
}

/// The 64 half-precision partial correlations of one patch with one block of atoms (one cache line pair).
#[derive(Clone, Copy)]
#[repr(C, align(64))]
pub(crate) struct Acc16(pub(crate) [u16; BK]);

/// The parts of a block the AVX2 filters bound separately (16 atoms, one cache line of each f32 row):
/// phase 2 recomputes only the parts that may hold the best atom.
pub(crate) const QUARTERS: usize = 4;

/// The largest group the unrolled AVX512-FP16 kernels handle.
pub(crate) const FP16_MAX_GROUP: usize = 8;

/// Positions `j` per group of the blocked AVX512-FP16 sweep: the table rows of a group (`group · patterns`
/// rows of 64 halves) should stay in the 48 KiB L1 data cache beside the streamed partial sums.
pub(crate) fn fp16_group_size(n: usize, patterns: usize) -> usize {
    const BUDGET: usize = 30 * 1024;
    (BUDGET / (patterns.max(1) * BK * 2)).clamp(1, n.clamp(1, FP16_MAX_GROUP))
}

/// Whether the later sweeps of the AVX512-FP16 kernel (checked by the caller) may multiply in half
/// precision: `CODEDCAM_NO_FP16` is unset, and every half-precision partial sum of `n` products of a
/// unit-norm residual with the table stays far below the half-precision maximum (65 504).
pub(crate) fn fp16_allowed(table: &[f32], n: usize, patterns: usize) -> bool {
    {
        if std::env::var_os("CODEDCAM_NO_FP16").is_some()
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
}

/// The margins `(rel, abs)` of the half-precision correlation of `n` rows with a unit-norm residual, summed in
/// groups of `group` rows (a chain of multiply-adds from zero per group, the group sums then added one after
/// the other), so that no product goes through more than `L = group + ⌈n/group⌉ − 1` roundings: with
/// `u = 2⁻¹¹`, rounding the residual and the table to half precision and `L` roundings give
/// `|ĉ − c| ≤ (γ_L + 3u)·Σ|r̂_j||â_j| + abs`, `γ_L = L·u/(1 − L·u)`, `Σ|r̂_j||â_j| ≤ √q` (Cauchy–Schwarz), and
/// `abs = n·2⁻²²` covers the subnormal range (spacing 2⁻²⁴). For 7×7 patches in groups of 7 (`L = 13`)
/// `rel ≈ 7.8·10⁻³`.
pub(crate) fn fp16_margins(n: usize, group: usize) -> (f32, f32) {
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

impl Pass<'_> {
    /// A later sweep (norms known) that reads the half-precision table: phase 1 bounds every block's best
    /// score from above and the sweep's best score from below; phase 2 recomputes exactly, as the f32 kernel
    /// does, only the blocks whose upper bound exceeds the lower bound ([`Pass::exact_candidates`]).
    ///
    /// Bound (f16 table, f32 multiply-adds, `FP16 = false`): with `u = 2⁻¹¹` (half rounding) and f32
    /// accumulation over `n ≤ 64` terms, the approximate correlation `c̃` of a column of squared norm `q`
    /// differs from the f32 one `c` by at most `‖r‖·(√q·(u + 2nε) + 2⁻²⁵·√n)`; the margins used are
    /// `‖r‖·(√q·2⁻⁹ + 2⁻¹⁸)`, four times that. With `FP16 = true` the residual, scaled to unit norm, is also
    /// rounded to half precision and the products are summed in half precision ([`fp16_margins`]). The true
    /// score of every atom then lies in `[(|c̃| − Δ)²/q, (|c̃| + Δ)²/q]` (with slack for the f32 rounding of
    /// the score), so a skipped block holds no atom scoring at least the best one, and the selection, hence
    /// the result, is bitwise unchanged.
    ///
    /// # Safety
    /// AVX-512F, AVX2 and FMA must be available, and with `FP16` also AVX512-FP16 and AVX512-BW, and `h` must
    /// hold the active patches' half-precision inputs ([`half_residuals`](super::kernels::fp16::half_residuals)).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(crate) unsafe fn run_avx512_half<const FP16: bool>(
        &self,
        h: HalfInputs<'_>,
        invn: &mut [f32],
        best: &mut [(f32, u32)],
        bup: &mut [f32],
        lb: &mut [f32],
        fp: HalfBuffers<'_>,
    ) {
        let (bup, lb) = self.sweep_buffers(h.half.len(), 1, bup, lb);
        if FP16 {
            // SAFETY: the caller guarantees AVX512-FP16 (FP16 = true); the rows are checked above.
            unsafe { self.bounds_fp16(&h, fp.acc16, fp.out16, fp.out32, bup, lb) };
        } else {
            // SAFETY: AVX-512F is enabled on this function; the rows are checked above.
            unsafe { self.bounds_f16(&h, bup, lb) };
        }
        let norms = Norms { invn, lazy: None };
        self.exact_candidates::<1, BK>(norms, best, bup, lb, fp.cands);
    }
    /// A sweep of the AVX2 kernel with the bfloat16 filter: phase 1 ([`Pass::bounds_bf16_avx2`]), then
    /// phase 2 as for the AVX-512 filters ([`Pass::run_avx512_half`]), which also completes the exact norms
    /// of the blocks it recomputes. `FIRST`: the first sweep, which only bounds the norms (`norms.lazy`
    /// must be given).
    ///
    /// # Safety
    /// AVX2 and FMA must be available.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn run_avx2_half<const FIRST: bool>(
        &self,
        h: HalfInputs<'_>,
        norms: Norms<'_>,
        best: &mut [(f32, u32)],
        bup: &mut [f32],
        lb: &mut [f32],
        cands: &mut Vec<(u32, u32)>,
    ) {
        let phase1 = |sinvn: &mut [f32], kap: &mut [f32], bup: &mut [f32], lb: &mut [f32]| {
            // SAFETY: AVX2 and FMA are enabled on this function; the rows are checked by quarter_sweep.
            unsafe { self.bounds_bf16_avx2::<FIRST>(h.half, h.rn, sinvn, kap, bup, lb) }
        };
        self.quarter_sweep(h.half.len(), phase1, norms, best, bup, lb, cands);
    }

    /// A later sweep of the AVX2 kernel with the 8-bit filter: phase 1 ([`Pass::bounds_i8_avx2`] on the
    /// table, quantised residuals and their margins `q`), then phase 2 as for the other filters.
    ///
    /// # Safety
    /// AVX2 and FMA must be available, `q` must hold the active patches' quantised residuals
    /// ([`quantise_residuals`](super::kernels::int8::quantise_residuals)) and a first sweep must have
    /// bounded the norms.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn run_avx2_i8(
        &self,
        q: super::kernels::int8::Q8Inputs<'_>,
        norms: Norms<'_>,
        best: &mut [(f32, u32)],
        bup: &mut [f32],
        lb: &mut [f32],
        cands: &mut Vec<(u32, u32)>,
    ) {
        let phase1 = |sinvn: &mut [f32], kap: &mut [f32], bup: &mut [f32], lb: &mut [f32]| {
            // SAFETY: AVX2 and FMA are enabled on this function; the rows are checked by quarter_sweep.
            unsafe { self.bounds_i8_avx2(q, sinvn, kap, bup, lb) }
        };
        self.quarter_sweep(q.q8.len(), phase1, norms, best, bup, lb, cands);
    }

    /// The first sweep of the VNNI kernel: [`Pass::run_avx2_half`] with `FIRST`, phase 1 in 512-bit registers
    /// ([`Pass::bounds_bf16_first_avx512`], bitwise the same bounds) and phase 2 too.
    ///
    /// # Safety
    /// AVX-512F, AVX2 and FMA must be available.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(crate) unsafe fn run_vnni_first(
        &self,
        h: HalfInputs<'_>,
        norms: Norms<'_>,
        best: &mut [(f32, u32)],
        bup: &mut [f32],
        lb: &mut [f32],
        cands: &mut Vec<(u32, u32)>,
    ) {
        let phase1 = |sinvn: &mut [f32], kap: &mut [f32], bup: &mut [f32], lb: &mut [f32]| {
            // SAFETY: the features are enabled on this function; the rows are checked by quarter_sweep.
            unsafe { self.bounds_bf16_first_avx512(h.half, h.rn, sinvn, kap, bup, lb) }
        };
        self.quarter_sweep(h.half.len(), phase1, norms, best, bup, lb, cands);
    }

    /// [`Pass::run_avx2_i8`] with the VNNI kernel ([`Pass::bounds_i8_vnni`]), phase 2 in 512-bit registers.
    ///
    /// # Safety
    /// AVX-512F, AVX512-BW, AVX512-VNNI, AVX2 and FMA must be available; otherwise as
    /// [`Pass::run_avx2_i8`] (with residuals quantised for [`R_MAX_VNNI`](super::kernels::int8::R_MAX_VNNI)).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni,avx2,fma")]
    pub(crate) unsafe fn run_vnni_i8(
        &self,
        q: super::kernels::int8::Q8Inputs<'_>,
        norms: Norms<'_>,
        best: &mut [(f32, u32)],
        bup: &mut [f32],
        lb: &mut [f32],
        cands: &mut Vec<(u32, u32)>,
    ) {
        let phase1 = |sinvn: &mut [f32], kap: &mut [f32], bup: &mut [f32], lb: &mut [f32]| {
            // SAFETY: the features are enabled on this function; the rows are checked by quarter_sweep.
            unsafe { self.bounds_i8_vnni(q, sinvn, kap, bup, lb) }
        };
        self.quarter_sweep(q.q8.len(), phase1, norms, best, bup, lb, cands);
    }

    /// A sweep of the quarter-bounded filters (AVX2 and VNNI kernels): checks the rows against the filter's
    /// table (`filter_len` values), runs `phase1` on the lazy norms `(sinvn, kap)` and the bounds, then phase
    /// 2. Inlined into each kernel's wrapper, so that both phases compile for its instruction set.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn quarter_sweep(
        &self,
        filter_len: usize,
        phase1: impl FnOnce(&mut [f32], &mut [f32], &mut [f32], &mut [f32]),
        mut norms: Norms<'_>,
        best: &mut [(f32, u32)],
        bup: &mut [f32],
        lb: &mut [f32],
        cands: &mut Vec<(u32, u32)>,
    ) {
        let (bup, lb) = self.sweep_buffers(filter_len, QUARTERS, bup, lb);
        let (sinvn, kap) = norms
            .lazy
            .as_mut()
            .expect("the AVX2 and VNNI filters bound the norms themselves");
        phase1(sinvn, kap, bup, lb);
        self.exact_candidates::<QUARTERS, { BK / QUARTERS }>(norms, best, bup, lb, cands);
    }

    /// The bounds of the active patches, `bup` `[block][active][part]` (`parts` per block) and `lb` (zeroed),
    /// after checking that every row the filter reads lies inside its block.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    fn sweep_buffers<'b>(
        &self,
        filter_len: usize,
        parts: usize,
        bup: &'b mut [f32],
        lb: &'b mut [f32],
    ) -> (&'b mut [f32], &'b mut [f32]) {
        const { assert!(BK == 64) };
        let bup = &mut bup[..self.active.len() * self.nb * parts];
        let lb = &mut lb[..self.active.len()];
        lb.fill(0.0);
        let n = self.n;
        assert!(filter_len >= self.nb * self.bstride);
        assert!(self.active.iter().all(|&p| {
            let p = p as usize;
            self.offs[p * n..(p + 1) * n]
                .iter()
                .all(|&o| o as usize + BK <= self.bstride)
        }));
        (bup, lb)
    }

    /// Phase 2 of a half-precision sweep: the exact f32 scores of the blocks that may hold an atom at least as
    /// good as the best lower bound, each patch's largest bound first, then in block order, skipping those whose
    /// bound falls below the best score found meanwhile ([`update_best`] breaks ties by the lowest atom index
    /// whatever the order, as the f32 kernel's scan in block order does); with `norms.lazy`, the exact norms
    /// of the lanes still bounded are computed on the way.
    ///
    /// `bup` holds `Q` bounds per (block, active patch), `[block][active][part]`, each over the `BK/Q` lanes of
    /// one part of the block: a block is a candidate when one part may be, and only its parts whose bound
    /// allows are recomputed (a quarter of a block's rows is a quarter of its cache lines). With
    /// `norms.lazy`, `Q` is [`QUARTERS`] and `kap` has one value per part.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn exact_candidates<const Q: usize, const W: usize>(
        &self,
        norms: Norms<'_>,
        best: &mut [(f32, u32)],
        bup: &[f32],
        lb: &[f32],
        cands: &mut Vec<(u32, u32)>,
    ) {
        const { assert!(Q * W == BK) };
        let n = self.n;
        let Norms { invn, mut lazy } = norms;
        assert!(lazy.is_none() || Q == QUARTERS);
        let (na, nb) = (self.active.len(), self.nb);
        let parts = |b: usize, ai: usize| &bup[(b * na + ai) * Q..(b * na + ai + 1) * Q];
        // The largest of a block's part bounds (at least 0; a plain comparison, which compiles to `maxss`,
        // rather than `f32::max` and its NaN test: a NaN part, which the filters never write, is ignored
        // by both).
        let bound = |b: usize, ai: usize| {
            let mut m = 0f32;
            for &u in parts(b, ai) {
                if u > m {
                    m = u;
                }
            }
            m
        };
        // The candidates (block, active patch), patch by patch, each patch's largest bound first, then in
        // block order: the block that holds the best atom usually comes first, and a block whose bound is below
        // the best score found so far is skipped below. ([`update_best`] keeps the best score and,
        // among equal ones, the lowest atom, whatever the order of the blocks.) The rows of the one after
        // the current are prefetched (they lie in tables far larger than the caches).
        cands.clear();
        for b in 0..nb {
            for (ai, &l) in lb.iter().enumerate() {
                if bound(b, ai) > l {
                    cands.push((b as u32, ai as u32));
                }
            }
        }
        // Patch by patch, blocks in order, with the patch's largest bound moved to the front of its run.
        cands.sort_unstable_by_key(|&(b, ai)| ((ai as u64) << 32) | b as u64);
        let mut start = 0;
        while start < cands.len() {
            let ai = cands[start].1;
            let mut end = start;
            let mut top = start;
            while end < cands.len() && cands[end].1 == ai {
                if bound(cands[end].0 as usize, ai as usize)
                    > bound(cands[top].0 as usize, ai as usize)
                {
                    top = end;
                }
                end += 1;
            }
            cands.swap(start, top);
            start = end;
        }
        for (i, &(b, ai)) in cands.iter().enumerate() {
            let (b, ai) = (b as usize, ai as usize);
            // The next candidate's rows, unless it is this patch's and already below its best (then it
            // will be skipped: with the 8-bit filter most candidates are).
            let p = self.active[ai] as usize;
            if let Some(&(b2, ai2)) = cands.get(i + 1)
                && (ai2 as usize != ai || bound(b2 as usize, ai) >= best[p].0)
            {
                let (b2, ai2) = (b2 as usize, ai2 as usize);
                let q = self.active[ai2] as usize;
                let base = b2 * self.bstride;
                for (qt, &u) in parts(b2, ai2).iter().enumerate() {
                    if u > lb[ai2] {
                        for &o in &self.offs[q * n..(q + 1) * n] {
                            for l in (qt * W..(qt + 1) * W).step_by(16) {
                                prefetch(&self.blocks[base + o as usize + l]);
                            }
                        }
                    }
                }
                let inv_base = (b2 * self.g + q) * BK;
                for l in (0..BK).step_by(16) {
                    prefetch(&invn[inv_base + l]);
                }
            }
            // A part whose bound is below the best score found so far cannot change it (the bound is at
            // least every score of its part, and an atom replaces the best only when strictly better or
            // tied with a lower index; a bound equal to the best may hide such a tie, so it is kept).
            if bound(b, ai) < best[p].0 {
                continue;
            }
            let offs = &self.offs[p * n..(p + 1) * n];
            let r = &self.r[p * n..(p + 1) * n];
            let slice = &self.blocks[b * self.bstride..(b + 1) * self.bstride];
            let bp = b * self.g + p;
            let sel = &self.sel[p * self.cap..p * self.cap + self.nsel[p] as usize];
            for (qt, &u) in parts(b, ai).iter().enumerate() {
                if u <= lb[ai] || u < best[p].0 {
                    continue;
                }
                let l0 = qt * W;
                let lanes = bp * BK + l0..bp * BK + l0 + W;
                let a = match &mut lazy {
                    // The part's norms are only bounded: computed now, exactly as the first sweep of the
                    // f32 kernel computes them (the norms do not depend on the residual; any lane width
                    // gives the same values), and kept for the later sweeps.
                    Some((sinvn, kap)) if kap[bp * Q + qt] != 1.0 => {
                        let (a, q) = lane_correlations::<true, true, W>(slice, offs, r, l0);
                        inverse_norms(&q, &mut invn[lanes.clone()]);
                        sqrt_max(&invn[lanes.clone()], &mut sinvn[lanes.clone()]);
                        kap[bp * Q + qt] = 1.0;
                        a
                    }
                    _ => lane_correlations::<true, false, W>(slice, offs, r, l0).0,
                };
                let inv: &[f32; W] = invn[lanes].try_into().expect("norm part");
                update_best_lanes(&a, inv, b * BK + l0, sel, &mut best[p]);
            }
        }
    }
}
