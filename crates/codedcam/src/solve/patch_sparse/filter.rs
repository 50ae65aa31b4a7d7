//! The half-precision filter of the later sweeps (with AVX2, of every sweep, the first bounding the column
//! norms too): phase 1 bounds, from a half-precision copy of the table, every block's best score from above
//! and the sweep's best score from below, with rigorous error bounds; phase 2 recomputes exactly in f32 only
//! the blocks that may hold the best atom, best bound first, and skips those that can no longer beat the
//! best found, so the selected atoms, and the result, are bitwise those of the f32 kernel.

use super::kernels::{block_correlations, inverse_norms, prefetch, sqrt_max, update_best, Pass};
use super::BK;
use rayon::prelude::*;

/// The read-only inputs of a half-precision sweep.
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
/// `[block][patch]`) that it completes: where `kap` is 1, `invn` is exact and `sinvn` is `√invn`.
pub(crate) struct Norms<'a> {
    pub(crate) invn: &'a mut [f32],
    /// `(sinvn, kap)` (the AVX2 filter), or `None` when `invn` is exact everywhere.
    pub(crate) lazy: Option<(&'a mut [f32], &'a mut [f32])>,
}

/// The per-thread buffers of a half-precision sweep (all but `cands` only for the AVX512-FP16 one).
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
        let (bup, lb) = self.half_sweep_buffers(h.half, bup, lb);
        if FP16 {
            // SAFETY: the caller guarantees AVX512-FP16 (FP16 = true); the rows are checked above.
            unsafe { self.bounds_fp16(&h, fp.acc16, fp.out16, fp.out32, bup, lb) };
        } else {
            // SAFETY: AVX-512F is enabled on this function; the rows are checked above.
            unsafe { self.bounds_f16(&h, bup, lb) };
        }
        let norms = Norms { invn, lazy: None };
        self.exact_candidates(norms, best, bup, lb, fp.cands);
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
        mut norms: Norms<'_>,
        best: &mut [(f32, u32)],
        bup: &mut [f32],
        lb: &mut [f32],
        cands: &mut Vec<(u32, u32)>,
    ) {
        let (bup, lb) = self.half_sweep_buffers(h.half, bup, lb);
        let (sinvn, kap) = norms
            .lazy
            .as_mut()
            .expect("the AVX2 filter bounds the norms itself");
        // SAFETY: AVX2 and FMA are enabled on this function; the rows are checked above.
        unsafe { self.bounds_bf16_avx2::<FIRST>(h.half, h.rn, sinvn, kap, bup, lb) };
        self.exact_candidates(norms, best, bup, lb, cands);
    }

    /// The bounds of the active patches, `bup` `[block][active]` and `lb` (zeroed), after checking that every
    /// row the half-precision sweep reads lies inside its block.
    fn half_sweep_buffers<'b>(
        &self,
        half: &[u16],
        bup: &'b mut [f32],
        lb: &'b mut [f32],
    ) -> (&'b mut [f32], &'b mut [f32]) {
        const { assert!(BK == 64) };
        let bup = &mut bup[..self.active.len() * self.nb];
        let lb = &mut lb[..self.active.len()];
        lb.fill(0.0);
        let n = self.n;
        assert!(half.len() >= self.nb * self.bstride);
        assert!(self.active.iter().all(|&p| {
            let p = p as usize;
            self.offs[p * n..(p + 1) * n]
                .iter()
                .all(|&o| o as usize + BK <= self.bstride)
        }));
        (bup, lb)
    }

    /// Phase 2 of a half-precision sweep: the exact f32 scores of the blocks that may hold an atom at least as
    /// good as the best lower bound, each patch's in decreasing order of their bounds, skipping those whose
    /// bound falls below the best score found meanwhile ([`update_best`] breaks ties by the lowest atom index
    /// whatever the order, as the f32 kernel's scan in block order does); with `norms.lazy`, the exact norms
    /// of a block still bounded are computed on the way.
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn exact_candidates(
        &self,
        norms: Norms<'_>,
        best: &mut [(f32, u32)],
        bup: &[f32],
        lb: &[f32],
        cands: &mut Vec<(u32, u32)>,
    ) {
        let n = self.n;
        let Norms { invn, mut lazy } = norms;
        let (na, nb) = (self.active.len(), self.nb);
        // The candidates (block, active patch), patch by patch, each patch's in decreasing order of their
        // bounds: the block that holds the best atom usually comes first, and a block whose bound is below
        // the best score found so far is skipped below. ([`update_best`] keeps the best score and,
        // among equal ones, the lowest atom, whatever the order of the blocks.) The rows of the one after
        // the current are prefetched (they lie in tables far larger than the caches).
        cands.clear();
        for b in 0..nb {
            for (ai, (&u, &l)) in bup[b * na..(b + 1) * na].iter().zip(lb).enumerate() {
                if u > l {
                    cands.push((b as u32, ai as u32));
                }
            }
        }
        let bound = |&(b, ai): &(u32, u32)| bup[b as usize * na + ai as usize];
        cands.sort_unstable_by(|x, y| x.1.cmp(&y.1).then(bound(y).total_cmp(&bound(x))));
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
            // A block whose bound is below the best score found so far cannot change it (the bound is at
            // least every score of its block, and an atom replaces the best only when strictly better or
            // tied with a lower index; a bound equal to the best may hide such a tie, so it is kept).
            if bup[b * na + ai] < best[p].0 {
                continue;
            }
            let offs = &self.offs[p * n..(p + 1) * n];
            let r = &self.r[p * n..(p + 1) * n];
            let slice = &self.blocks[b * self.bstride..(b + 1) * self.bstride];
            let bp = b * self.g + p;
            let inv_base = bp * BK;
            let a = match &mut lazy {
                // The block's norms are only bounded: computed now, exactly as the first sweep of the f32
                // kernel computes them (the norms do not depend on the residual; any lane width gives
                // the same values), and kept for the later sweeps.
                Some((sinvn, kap)) if kap[bp] != 1.0 => {
                    let (a, q) = block_correlations::<true, true, 16>(slice, offs, r);
                    let inv: &mut [f32; BK] = (&mut invn[inv_base..inv_base + BK])
                        .try_into()
                        .expect("norm block");
                    inverse_norms(&q, inv);
                    sqrt_max(inv, &mut sinvn[inv_base..inv_base + BK]);
                    kap[bp] = 1.0;
                    a
                }
                _ => block_correlations::<true, false, BK>(slice, offs, r).0,
            };
            let inv: &[f32; BK] = invn[inv_base..inv_base + BK]
                .try_into()
                .expect("norm block");
            let sel = &self.sel[p * self.cap..p * self.cap + self.nsel[p] as usize];
            update_best(&a, inv, b, sel, &mut best[p]);
        }
    }
}
