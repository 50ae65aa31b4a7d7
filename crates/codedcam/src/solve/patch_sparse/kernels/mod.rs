//! The correlation sweep `A_pᵀ r` over all atom blocks for the active patches of a band, and its kernels:
//! [`portable`] (stable Rust loops), [`avx2`] (AVX2 + FMA, and the bfloat16 filter), [`int8`] (the AVX2
//! filter's 8-bit later sweeps, with AVX2 or with AVX512-VNNI), [`avx512`] (AVX-512F, its f16 filter, and the
//! VNNI kernel's 512-bit first sweep) and [`fp16`] (the AVX512-FP16 filter). Every exact kernel runs the same
//! per-lane arithmetic ([`block_correlations`], [`update_best`]) compiled for its instruction set, so the two
//! FMA kernels give bitwise the same scores.

use super::{BK, MIN_COLUMN_NORM_SQ};
use crate::cpu::Kernel;

/// Which exact kernel a sweep runs and which filters (the instruction set of [`Kernel`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Isa {
    /// AVX-512F: exact sweeps in 512-bit registers, the f16 (or AVX512-FP16) filter of later sweeps.
    Avx512,
    /// AVX-512 with VNNI: exact sweeps in 512-bit registers, the AVX2 kernel's filters, 8-bit sweeps by
    /// `vpdpbusd`.
    Vnni,
    /// AVX2 + FMA: the bfloat16 and 8-bit filters.
    Avx2,
    Scalar,
}

impl Isa {
    /// The instruction set of `kernel` (which the caller has checked the processor supports).
    pub(crate) fn of(kernel: Kernel) -> Isa {
        match kernel {
            Kernel::Portable => Isa::Scalar,
            Kernel::Avx2 => Isa::Avx2,
            Kernel::Vnni => Isa::Vnni,
            Kernel::Avx512 | Kernel::Fp16 => Isa::Avx512,
        }
    }

    /// Whether the sweeps run the AVX2 kernel's filters (the bfloat16 table, whose first sweep bounds the
    /// column norms, and the 8-bit table of later sweeps).
    pub(crate) fn bf16_filters(self) -> bool {
        matches!(self, Isa::Avx2 | Isa::Vnni)
    }
}

/// Where the first sweep writes `√(1/q)` for the half-precision sweeps: `full` (f32) or `half` (IEEE half,
/// AVX512-FP16), and the largest per (block, patch) into `smax`; all empty when no half-precision sweep
/// follows.
pub(crate) struct Roots<'a> {
    pub(crate) full: &'a mut [f32],
    pub(crate) half: &'a mut [u16],
    pub(crate) smax: &'a mut [f32],
}

/// One correlation sweep over all atom blocks for the active patches.
pub(crate) struct Pass<'s> {
    /// Patches in the group (the stride of the per-patch norm blocks).
    pub(crate) g: usize,
    /// The rows, block `b` at `blocks[b·bstride..]`.
    pub(crate) blocks: &'s [f32],
    pub(crate) bstride: usize,
    /// Blocks of `BK` atoms.
    pub(crate) nb: usize,
    /// Rows per patch (`M²`).
    pub(crate) n: usize,
    /// The sparsity cap (the stride of `sel`).
    pub(crate) cap: usize,
    /// Row offsets within a block, `[patch][j]`.
    pub(crate) offs: &'s [u32],
    /// Residuals, `[patch][j]`.
    pub(crate) r: &'s [f32],
    /// Selected atoms, `[patch][i]`, `nsel[patch]` of them.
    pub(crate) sel: &'s [u32],
    pub(crate) nsel: &'s [u8],
    /// The patches still going on.
    pub(crate) active: &'s [u32],
}

/// The exact f32 correlations of one patch with the 64 atoms of a block (row `j` at `slice[offs[j]..]`,
/// residual `r`), and with `NORMS` the squared column norms, each summed in two chains (even and odd rows,
/// then added), as every kernel and the exact recomputation of the half-precision sweeps sum them; `FMA`
/// fuses the multiply-adds (the SIMD kernels) or not (the portable one). `W` lanes are summed at a time
/// (`W` divides 64): each lane's arithmetic, hence its value, is the same for any `W`; a narrower `W`
/// keeps the chains in fewer registers (16 vector registers on AVX2).
#[inline(always)]
pub(crate) fn block_correlations<const FMA: bool, const NORMS: bool, const W: usize>(
    slice: &[f32],
    offs: &[u32],
    r: &[f32],
) -> ([f32; BK], [f32; BK]) {
    const { assert!(W > 0 && BK.is_multiple_of(W)) };
    let mut acc = [0f32; BK];
    let mut nrm = [0f32; BK];
    for l0 in (0..BK).step_by(W) {
        let (a, q) = lane_correlations::<FMA, NORMS, W>(slice, offs, r, l0);
        acc[l0..l0 + W].copy_from_slice(&a);
        if NORMS {
            nrm[l0..l0 + W].copy_from_slice(&q);
        }
    }
    (acc, nrm)
}

/// [`block_correlations`] of the lanes `l0..l0 + W`.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
pub(crate) fn lane_correlations<const FMA: bool, const NORMS: bool, const W: usize>(
    slice: &[f32],
    offs: &[u32],
    r: &[f32],
    l0: usize,
) -> ([f32; W], [f32; W]) {
    let n = offs.len();
    let mut acc = [0f32; W];
    let mut nrm = [0f32; W];
    let mut acc2 = [0f32; W];
    let mut nrm2 = [0f32; W];
    for q in 0..n / 2 {
        let o1 = offs[2 * q] as usize + l0;
        let o2 = offs[2 * q + 1] as usize + l0;
        let c1 = r[2 * q];
        let c2 = r[2 * q + 1];
        let row1: &[f32; W] = slice[o1..o1 + W].try_into().expect("block row");
        let row2: &[f32; W] = slice[o2..o2 + W].try_into().expect("block row");
        for l in 0..W {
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
        let o = offs[n - 1] as usize + l0;
        let c = r[n - 1];
        let row: &[f32; W] = slice[o..o + W].try_into().expect("block row");
        for l in 0..W {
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
    for l in 0..W {
        acc[l] += acc2[l];
        nrm[l] += nrm2[l];
    }
    (acc, nrm)
}

/// The inverse squared column norms `1/q` of a block's atoms, 0 for those at most [`MIN_COLUMN_NORM_SQ`]
/// (never selected).
#[inline(always)]
pub(crate) fn inverse_norms(q: &[f32], inv: &mut [f32]) {
    for (i, &v) in inv.iter_mut().zip(q) {
        *i = if v > MIN_COLUMN_NORM_SQ { 1.0 / v } else { 0.0 };
    }
}

/// Updates a patch's best `(score, atom)` with block `b`'s correlations `a` (scores `a²·inv`): an atom not
/// yet selected (`sel`) replaces it when strictly better, or as good (and positive) with a lower index, so
/// ties go to the lowest index whatever the order in which blocks come.
#[inline(always)]
pub(crate) fn update_best(
    a: &[f32; BK],
    inv: &[f32; BK],
    b: usize,
    sel: &[u32],
    best: &mut (f32, u32),
) {
    update_best_lanes(a, inv, b * BK, sel, best);
}

/// [`update_best`] with the `W` atoms `first..first + W` (their correlations `a`, inverse squared norms
/// `inv`): the same comparisons atom by atom, so a block's atoms may come in any grouping.
#[inline(always)]
pub(crate) fn update_best_lanes<const W: usize>(
    a: &[f32; W],
    inv: &[f32; W],
    first: usize,
    sel: &[u32],
    best: &mut (f32, u32),
) {
    let mut score = [0f32; W];
    for l in 0..W {
        score[l] = a[l] * a[l] * inv[l];
    }
    let (mut bs, mut bi) = *best;
    let beats = score
        .iter()
        .fold(0u32, |c, &v| c + (v >= bs && v > 0.0) as u32);
    if beats > 0 {
        for (l, &v) in score.iter().enumerate() {
            let kk = (first + l) as u32;
            if (v > bs || (v == bs && v > 0.0 && kk < bi)) && !sel.contains(&kk) {
                bs = v;
                bi = kk;
            }
        }
        *best = (bs, bi);
    }
}

macro_rules! pass_body {
    ($self:ident, $best:ident, $invn:ident, $roots:ident, $fma:expr, $first:expr, $w:expr) => {{
        let n = $self.n;
        let nact = $self.active.len().max(1);
        for b in 0..$self.nb {
            let (slice, mut stream) =
                NextBlock::new($self.blocks, b, $self.nb, $self.bstride, nact);
            for (ai, &p) in $self.active.iter().enumerate() {
                let p = p as usize;
                if !$first {
                    // The norms of the patch after the next one.
                    prefetch_norms($invn, b, $self.g, $self.active, ai);
                }
                // Bring the next block of rows towards the cache while this one is used.
                stream.step();
                let offs = &$self.offs[p * n..(p + 1) * n];
                let r = &$self.r[p * n..(p + 1) * n];
                let (a, q) = block_correlations::<{ $fma }, { $first }, { $w }>(slice, offs, r);
                let inv: &mut [f32; BK] = (&mut $invn
                    [(b * $self.g + p) * BK..(b * $self.g + p + 1) * BK])
                    .try_into()
                    .expect("norm block");
                if $first {
                    super::inverse_norms(&q, inv);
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

/// `y += a·x`, elementwise (a multiply, then an add: the same values with or without SIMD).
pub(crate) fn axpy(isa: Isa, a: f32, x: &[f32], y: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if isa != Isa::Scalar {
        // SAFETY: AVX2 and FMA are part of both SIMD kernels' features, checked when the kernel was chosen.
        unsafe { avx2::axpy_avx2(a, x, y) };
        return;
    }
    let _ = isa;
    for (e, &d) in y.iter_mut().zip(x) {
        *e += a * d;
    }
}

/// Writes `√src` into `dst` and returns the largest value written (0 for none).
pub(crate) fn sqrt_max(src: &[f32], dst: &mut [f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if src.len().is_multiple_of(16) && crate::cpu::Features::get().avx512f {
        // SAFETY: AVX-512F was detected; both slices hold whole vectors.
        return unsafe { avx512::sqrt_max_avx512(src, dst) };
    }
    #[cfg(target_arch = "x86_64")]
    if crate::cpu::Features::get().avx2_fma {
        // SAFETY: AVX2 and FMA were detected.
        return unsafe { avx2::sqrt_max_avx2(src, dst) };
    }
    let mut mx = 0f32;
    for (d, &v) in dst.iter_mut().zip(src) {
        *d = v.sqrt();
        mx = mx.max(*d);
    }
    mx
}

/// Writes `√src`, rounded to half precision, into `dst` and returns the largest square root (in f32).
pub(crate) fn sqrt_max_half(src: &[f32], dst: &mut [u16]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if src.len().is_multiple_of(16) && crate::cpu::Features::get().avx512f {
        // SAFETY: AVX-512F was detected; both slices hold whole vectors.
        return unsafe { avx512::sqrt_max_half_avx512(src, dst) };
    }
    let _ = (src, dst);
    unreachable!("the half-precision square roots are only used with AVX-512")
}

/// Block `b` of a filter's table (`nb` blocks of `bstride` values), and the stream that brings the next
/// block towards L2 while this one serves the `nact` patches of the band: each [`NextBlock::step`] (one per
/// patch) prefetches its share of the next block's cache lines (`line` values each; a no-op but for the
/// cursor where the processor has no prefetch hint).
pub(crate) struct NextBlock<'t, T> {
    next: &'t [T],
    cursor: usize,
    per_patch: usize,
    line: usize,
}

impl<'t, T> NextBlock<'t, T> {
    /// Block `b` of `table` and the stream over block `b + 1` (none after the last).
    pub(crate) fn new(
        table: &'t [T],
        b: usize,
        nb: usize,
        bstride: usize,
        nact: usize,
    ) -> (&'t [T], Self) {
        let line = 64 / std::mem::size_of::<T>().max(1);
        let next = if b + 1 < nb {
            &table[(b + 1) * bstride..(b + 2) * bstride]
        } else {
            &table[0..0]
        };
        let per_patch = bstride.div_ceil(line).div_ceil(nact.max(1));
        let stream = NextBlock {
            next,
            cursor: 0,
            per_patch,
            line,
        };
        (&table[b * bstride..(b + 1) * bstride], stream)
    }

    /// Prefetches one patch's share of the next block.
    #[inline(always)]
    pub(crate) fn step(&mut self) {
        for _ in 0..self.per_patch {
            if self.cursor < self.next.len() {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: cursor < next.len(); prefetching never faults, and SSE is part of the x86_64
                // baseline.
                unsafe {
                    core::arch::x86_64::_mm_prefetch(
                        self.next.as_ptr().add(self.cursor) as *const i8,
                        core::arch::x86_64::_MM_HINT_T1,
                    );
                }
                self.cursor += self.line;
            }
        }
    }
}

/// Prefetches the column norms (`invn`, or the filters' bounds `sinvn`, `[block][patch][lane]`) of block `b`
/// for the active patch two after `ai` (`g` patches per block of norms), which the sweeps read once per
/// (block, patch).
#[inline(always)]
pub(crate) fn prefetch_norms(sinvn: &[f32], b: usize, g: usize, active: &[u32], ai: usize) {
    if let Some(&q) = active.get(ai + 2) {
        let base = (b * g + q as usize) * BK;
        for l in (0..BK).step_by(16) {
            prefetch(&sinvn[base + l]);
        }
    }
}

/// Hints the processor to load the cache line of `v` into the L2 cache.
#[inline(always)]
pub(crate) fn prefetch(v: &f32) {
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

/// The half-precision table of `isa`'s filter (not [`Isa::Scalar`]): IEEE half precision (round to nearest
/// even) for AVX-512, bfloat16 in the filter's order ([`avx2::to_bf16_pairs`]) for AVX2.
pub(crate) fn to_half(isa: Isa, t: &[f32], h: &mut [u16]) {
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (t, h);
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: AVX-512F was checked when the kernel was chosen.
        Isa::Avx512 => unsafe { avx512::to_half_avx512(t, h) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 | Isa::Vnni => avx2::to_bf16_pairs(t, h),
        _ => unreachable!("no half-precision table for the portable kernel"),
    }
}

impl Pass<'_> {
    /// One exact sweep (the first also accumulates the column norms and writes `invn`, and `roots`
    /// for the half-precision sweeps that follow) with the kernel of `isa`.
    pub(crate) fn run(
        &self,
        isa: Isa,
        first: bool,
        best: &mut [(f32, u32)],
        invn: &mut [f32],
        roots: Roots<'_>,
    ) {
        match (isa, first) {
            #[cfg(target_arch = "x86_64")]
            // SAFETY (each arm): the kernel's features were checked when it was chosen (Kernel::select).
            (Isa::Avx512 | Isa::Vnni, true) => unsafe {
                self.run_avx512::<true>(best, invn, roots)
            },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx512 | Isa::Vnni, false) => unsafe {
                self.run_avx512::<false>(best, invn, roots)
            },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx2, true) => unsafe { self.run_avx2::<true>(best, invn, roots) },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx2, false) => unsafe { self.run_avx2::<false>(best, invn, roots) },
            (_, true) => self.run_scalar::<true>(best, invn, roots),
            (_, false) => self.run_scalar::<false>(best, invn, roots),
        }
    }
}

// After `pass_body!`, which the kernel modules expand (macros are in scope from their definition on).
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512;
#[cfg(target_arch = "x86_64")]
pub(crate) mod fp16;
#[cfg(target_arch = "x86_64")]
pub(crate) mod int8;
pub(crate) mod portable;
