//! The AVX2 + FMA kernels (256-bit): the exact sweep (the shared per-lane arithmetic compiled for AVX2), and
//! the half-precision filter of later sweeps, which reads the table in bfloat16 (the upper 16 bits of an
//! f32: half the bytes of the f32 table) and widens it with one shift per 16 values (the other 8 are read as
//! they lie), then f32 multiply-adds. (With IEEE half and F16C conversions, `vcvtph2ps` took most of
//! that filter's time on AMD Zen 3; bfloat16 trades 3 bits of precision, covered by a wider margin, for
//! cheaper widening.)

use super::{block_correlations, prefetch_norms, update_best, NextBlock, Pass, Roots};
use super::{sqrt_max, sqrt_max_half};
use crate::solve::patch_sparse::filter::QUARTERS;
use crate::solve::patch_sparse::{BK, MIN_COLUMN_NORM_SQ};
use core::arch::x86_64::*;

/// `y += a·x`, elementwise (a multiply, then an add, as the portable loop does).
///
/// # Safety
/// AVX2 and FMA must be available.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn axpy_avx2(a: f32, x: &[f32], y: &mut [f32]) {
    for (e, &d) in y.iter_mut().zip(x) {
        *e += a * d;
    }
}

/// Writes `√src` into `dst` and returns the largest value written (0 for none); the same values as the
/// portable loop (the square root is correctly rounded everywhere).
///
/// # Safety
/// AVX2 and FMA must be available.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn sqrt_max_avx2(src: &[f32], dst: &mut [f32]) -> f32 {
    let mut mx = [0f32; 8];
    for (s8, d8) in src.chunks(8).zip(dst.chunks_mut(8)) {
        for ((d, &v), m) in d8.iter_mut().zip(s8).zip(mx.iter_mut()) {
            *d = v.sqrt();
            *m = if *d > *m { *d } else { *m };
        }
    }
    mx.iter().fold(0f32, |a, &v| a.max(v))
}

/// bfloat16 of `v`: the upper 16 bits of the f32, rounded to nearest even (finite values; a value within
/// half a bfloat16 step of `f32::MAX` becomes infinite, which the caller rules out).
#[inline(always)]
fn bf16(v: f32) -> u16 {
    let b = v.to_bits();
    ((b + 0x7fff + ((b >> 16) & 1)) >> 16) as u16
}

/// The high half `h` that makes the 32-bit word `h·2¹⁶ + low`, read as an f32, nearest to `v` (finite
/// words only; ties to the smaller magnitude): the bfloat16 rounding of `v` that compensates for the low
/// half the word carries below it. The words `h·2¹⁶ + low` of one binade are one bfloat16 step apart, and
/// the gap across a binade boundary is at most that of the binade above, so the word is within half a
/// step, `2⁻⁸·|v|`, of `v` for normal `v`, and within `2⁻¹³³` (the largest value of a 16-bit subnormal
/// mantissa) for `v` near zero.
fn bf16_over(v: f32, low: u16) -> u16 {
    let word = |h: u16| f32::from_bits(((h as u32) << 16) | low as u32);
    let near = bf16(v);
    let mut best = near;
    let mut err = f64::INFINITY;
    for h in [near.wrapping_sub(1), near, near.wrapping_add(1)] {
        let x = word(h);
        // Same sign as v (a word of the other sign is never nearer), finite.
        if !x.is_finite() || (h >> 15 != near >> 15) {
            continue;
        }
        let e = (x as f64 - v as f64).abs();
        if e < err || (e == err && x.abs() < word(best).abs()) {
            best = h;
            err = e;
        }
    }
    best
}

/// Writes the bfloat16 table `h` of `t` (same length, a multiple of 16) in the order the filter widens it:
/// in each run of 16 values, the 32-bit word `k` holds value `k` in its low half and value `8 + k` in its
/// high half, so that one shift left by 16 gives values `0..8` as f32 and the word read as it lies gives
/// values `8..16`, each with the low half of the word as extra mantissa bits, which the high half's
/// rounding compensates ([`bf16_over`]): every value the filter reads is within `2⁻⁸` of the f32 value,
/// relative, or `2⁻¹³³` absolute.
pub(crate) fn to_bf16_pairs(t: &[f32], h: &mut [u16]) {
    assert!(t.len().is_multiple_of(16) && h.len() == t.len());
    for (src, dst) in t.chunks_exact(16).zip(h.chunks_exact_mut(16)) {
        for k in 0..8 {
            dst[2 * k] = bf16(src[k]);
            dst[2 * k + 1] = bf16_over(src[8 + k], dst[2 * k]);
        }
    }
}

/// The sixteen values of one 32-byte run of the bfloat16 table ([`to_bf16_pairs`]) as the filter reads
/// them: values `0..8` (the low halves, shifted up) and `8..16` (the words as they lie).
///
/// # Safety
/// AVX2 must be available.
#[inline(always)]
unsafe fn widen(x: __m256i) -> (__m256, __m256) {
    // SAFETY: the caller guarantees AVX2.
    unsafe {
        (
            _mm256_castsi256_ps(_mm256_slli_epi32::<16>(x)),
            _mm256_castsi256_ps(x),
        )
    }
}

/// The largest of the eight lanes.
///
/// # Safety
/// AVX must be available.
#[inline(always)]
unsafe fn hmax(v: __m256) -> f32 {
    // SAFETY: the caller guarantees AVX.
    unsafe {
        let m = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let m = _mm_max_ps(m, _mm_movehl_ps(m, m));
        let m = _mm_max_ss(m, _mm_shuffle_ps::<0b01>(m, m));
        _mm_cvtss_f32(m)
    }
}

impl Pass<'_> {
    /// One exact sweep with the AVX2 + FMA kernel.
    ///
    /// # Safety
    /// AVX2 and FMA must be available.
    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn run_avx2<const FIRST: bool>(
        &self,
        best: &mut [(f32, u32)],
        invn: &mut [f32],
        roots: Roots<'_>,
    ) {
        pass_body!(self, best, invn, roots, true, FIRST, BK)
    }

    /// Phase 1 of the half-precision filter on AVX2: the bfloat16 table ([`to_bf16_pairs`]) widened by a
    /// shift or read as it lies, and f32 multiply-adds (one chain per lane). Bound: the values read are
    /// within `u = 2⁻⁸` of the table's, relative, or `2⁻¹³³` absolute ([`to_bf16_pairs`]), which moves a
    /// correlation by at most `u·Σ|r_j||a_j| + 2⁻¹³³·Σ|r_j| ≤ u·‖r‖·√q + 2⁻¹³³·√n·‖r‖`, and the f32 sums of `c̃`
    /// and of the exact `c` (any order, `n` terms) by `2nε·‖r‖·√q` more; the margins used,
    /// `‖r‖·(√q·2⁻⁷ + 2⁻¹⁸)`, are twice that for `n ≤ 1000` and cover the subnormal range. The rest is the
    /// AVX-512 f16 filter's argument ([`Pass::run_avx512_half`]), with `s = sinvn` any upper bound on `1/√q`
    /// and `κ·s` (`κ = kap[block][patch][quarter]`) a lower bound: `√score ≤ |c̃|·s + ‖r‖·rel + ‖r‖·abs·s` and
    /// `√score ≥ |c̃|·κ·s − ‖r‖·rel − ‖r‖·abs·s`. Blocks whose norms are exact have `s = √(1/q)` and `κ = 1`.
    ///
    /// With `FIRST` (the first sweep, no norm known yet) each lane also sums `q̃ = Σ ã_j²` from the same
    /// bfloat16 rows, and writes the bounds [`first_sweep_roots`] gives into `sinvn` and `kap`; phase 2
    /// then computes the exact norms of the blocks it recomputes.
    ///
    /// # Safety
    /// AVX2 and FMA must be available; every row `offs + BK` of the active patches lies inside its block,
    /// `half` holds `nb` blocks, `rn` the active patches' `‖r‖`, and `sinvn` / `kap` `nb·g·BK` / `nb·g`
    /// values (filled by a `FIRST` sweep before any other).
    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn bounds_bf16_avx2<const FIRST: bool>(
        &self,
        half: &[u16],
        rn: &[f32],
        sinvn: &mut [f32],
        kap: &mut [f32],
        bup: &mut [f32],
        lb: &mut [f32],
    ) {
        const { assert!(BK == 64) };
        let n = self.n;
        let nact = self.active.len().max(1);
        assert!(
            sinvn.len() >= self.nb * self.g * BK
                && kap.len() >= self.nb * self.g * QUARTERS
                && bup.len() >= self.nb * nact * QUARTERS
                && rn.len() >= self.active.len()
        );
        // Margins of the bound, relative to ‖r‖·√q and to ‖r‖ (see above).
        assert!(n <= 1000);
        let (rel, abs) = (1.0f32 / 128.0, 1.0f32 / 262144.0);
        for b in 0..self.nb {
            let (hslice, mut stream) = NextBlock::new(half, b, self.nb, self.bstride, nact);
            for (ai, &p) in self.active.iter().enumerate() {
                let p = p as usize;
                if !FIRST {
                    prefetch_norms(sinvn, b, self.g, self.active, ai);
                }
                stream.step();
                let offs = &self.offs[p * n..(p + 1) * n];
                let r = &self.r[p * n..(p + 1) * n];
                let hp = hslice.as_ptr();
                // SAFETY: every offset + BK is within the block (the caller's contract); BK == 64.
                let row = |o: u32, v: usize| unsafe {
                    _mm256_loadu_si256(hp.add(o as usize + 16 * v) as *const __m256i)
                };
                // The next patch's rows (random rows of a block that lives in L2) are fetched into L1 while
                // this patch's are summed: one row (two cache lines) ahead per row. Its row offsets, or this
                // patch's again for the last one (then the prefetches are no-ops on resident lines).
                let next_offs = match self.active.get(ai + 1) {
                    Some(&q) => &self.offs[q as usize * n..(q as usize + 1) * n],
                    None => offs,
                };
                let fetch_next = |o_next: u32| {
                    // SAFETY: o_next + BK is within the block (the caller's contract); prefetching never
                    // faults.
                    unsafe {
                        _mm_prefetch(hp.add(o_next as usize) as *const i8, _MM_HINT_T0);
                        _mm_prefetch(hp.add(o_next as usize + 32) as *const i8, _MM_HINT_T0);
                    }
                };
                let inv_base = (b * self.g + p) * BK;
                let rn = rn[ai] * (1.0 + 1e-6);
                let marg_abs = _mm256_set1_ps(rn * abs);
                let marg_rel = _mm256_set1_ps(rn * rel * (1.0 + 1e-6));
                let z = _mm256_setzero_ps();
                let mut upq = [z; QUARTERS];
                let mut loq = [z; QUARTERS];
                // (|c̃| ± Δ)·√inv with Δ = ‖r‖(√q·rel + abs), √q·√inv ≤ 1 + 2⁻²⁰ (exact norms) or
                // √inv ≥ 1/√q and κ·√inv ≤ 1/√q (bounded ones), into the largest bounds of the vector's
                // quarter of the block (vector v of 8 lanes lies in quarter v / 2).
                let mut bound = |v: usize, a: __m256, sinv: __m256, kv: __m256| {
                    // SAFETY: AVX2 and FMA are enabled on this function.
                    let (up, lo) = unsafe { lane_bounds(a, sinv, kv, marg_abs, marg_rel) };
                    upq[v / 2] = _mm256_max_ps(upq[v / 2], up);
                    loq[v / 2] = _mm256_max_ps(loq[v / 2], lo);
                };
                let kbase = (b * self.g + p) * QUARTERS;
                if FIRST {
                    // Correlations and squared norms, 32 lanes (two loads per row) at a time, each half's
                    // bounds taken before the next (eight chains, nothing else live across the halves).
                    let kv = _mm256_set1_ps(FIRST_KAPPA);
                    let mut sure = [true; QUARTERS];
                    for part in 0..2 {
                        let (mut a0, mut a1, mut a2, mut a3) = (z, z, z, z);
                        let (mut q0, mut q1, mut q2, mut q3) = (z, z, z, z);
                        for ((&o, &rj), &o_next) in offs.iter().zip(r).zip(next_offs) {
                            if part == 0 {
                                fetch_next(o_next);
                            }
                            let c = _mm256_set1_ps(rj);
                            // SAFETY: AVX2 is enabled on this function.
                            let (xl, xh) = unsafe { widen(row(o, 2 * part)) };
                            // SAFETY: as above.
                            let (yl, yh) = unsafe { widen(row(o, 2 * part + 1)) };
                            a0 = _mm256_fmadd_ps(xl, c, a0);
                            a1 = _mm256_fmadd_ps(xh, c, a1);
                            a2 = _mm256_fmadd_ps(yl, c, a2);
                            a3 = _mm256_fmadd_ps(yh, c, a3);
                            q0 = _mm256_fmadd_ps(xl, xl, q0);
                            q1 = _mm256_fmadd_ps(xh, xh, q1);
                            q2 = _mm256_fmadd_ps(yl, yl, q2);
                            q3 = _mm256_fmadd_ps(yh, yh, q3);
                        }
                        for (v, (a, q)) in [(a0, q0), (a1, q1), (a2, q2), (a3, q3)]
                            .into_iter()
                            .enumerate()
                        {
                            // SAFETY: AVX is enabled on this function.
                            let (sinv, known) = unsafe { first_sweep_roots(q) };
                            let v = 4 * part + v;
                            sure[v / 2] &= known;
                            let at = inv_base + 8 * v;
                            // SAFETY: at + 8 <= inv_base + BK <= sinvn.len() (asserted above).
                            unsafe { _mm256_storeu_ps(sinvn.as_mut_ptr().add(at), sinv) };
                            bound(v, a, sinv, kv);
                        }
                    }
                    // A quarter with a lane unsure of its side of the norm threshold: no lower bound
                    // from it.
                    for (qt, &ok) in sure.iter().enumerate() {
                        kap[kbase + qt] = if ok { FIRST_KAPPA } else { 0.0 };
                        if !ok {
                            loq[qt] = z;
                        }
                    }
                } else {
                    let mut acc = [z; 8];
                    for ((&o, &rj), &o_next) in offs.iter().zip(r).zip(next_offs) {
                        fetch_next(o_next);
                        let c = _mm256_set1_ps(rj);
                        for v in 0..4 {
                            // SAFETY: AVX2 is enabled on this function.
                            let (lo, hi) = unsafe { widen(row(o, v)) };
                            acc[2 * v] = _mm256_fmadd_ps(lo, c, acc[2 * v]);
                            acc[2 * v + 1] = _mm256_fmadd_ps(hi, c, acc[2 * v + 1]);
                        }
                    }
                    // SAFETY: AVX2 and FMA are enabled on this function.
                    unsafe {
                        later_bounds(
                            &acc,
                            &sinvn[inv_base..inv_base + BK],
                            &kap[kbase..kbase + QUARTERS],
                            (marg_abs, marg_rel),
                            (&mut upq, &mut loq),
                        )
                    };
                }
                // SAFETY: AVX is enabled on this function.
                unsafe {
                    store_bounds(
                        &upq,
                        &loq,
                        &mut bup[(b * nact + ai) * QUARTERS..],
                        &mut lb[ai],
                    )
                };
            }
        }
    }
}

/// The AVX2 filters' bounds on `√score` of eight lanes from their approximate correlations `c̃` (`a`):
/// `(|c̃| + Δ)·s` above and `|c̃|·κ·s − Δ` below, with `Δ = abs·s + rel` the correlation's margin over `√q`
/// (`s ≥ 1/√q`, `κ·s ≤ 1/√q`).
///
/// # Safety
/// AVX2 and FMA must be available.
#[inline(always)]
pub(crate) unsafe fn lane_bounds(
    a: __m256,
    sinv: __m256,
    kv: __m256,
    marg_abs: __m256,
    marg_rel: __m256,
) -> (__m256, __m256) {
    // SAFETY: the caller guarantees AVX2 and FMA.
    unsafe {
        let aabs = _mm256_and_ps(a, _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff)));
        let marg = _mm256_fmadd_ps(marg_abs, sinv, marg_rel);
        let up = _mm256_fmadd_ps(aabs, sinv, marg);
        let lo = _mm256_fmsub_ps(aabs, _mm256_mul_ps(sinv, kv), marg);
        (up, lo)
    }
}

/// A later sweep's bounds of one (block, patch) from its 64 approximate correlations `c` (eight vectors),
/// its lanes' `s` (`sinvn`, 64 values) and its quarters' `κ` (`kap`, four), with the patch's margins `marg`
/// ([`lane_bounds`]), into each quarter's largest upper and lower bounds `(upq, loq)`.
///
/// # Safety
/// AVX2 and FMA must be available.
#[inline(always)]
pub(crate) unsafe fn later_bounds(
    c: &[__m256; 8],
    sinvn: &[f32],
    kap: &[f32],
    (marg_abs, marg_rel): (__m256, __m256),
    (upq, loq): (&mut [__m256; QUARTERS], &mut [__m256; QUARTERS]),
) {
    assert!(sinvn.len() >= BK && kap.len() >= QUARTERS);
    for (v, &a) in c.iter().enumerate() {
        // SAFETY: the caller guarantees AVX2 and FMA; 8·v + 8 <= BK <= sinvn.len() (asserted).
        unsafe {
            let kv = _mm256_set1_ps(kap[v / 2]);
            let sinv = _mm256_loadu_ps(sinvn.as_ptr().add(8 * v));
            let (up, lo) = lane_bounds(a, sinv, kv, marg_abs, marg_rel);
            upq[v / 2] = _mm256_max_ps(upq[v / 2], up);
            loq[v / 2] = _mm256_max_ps(loq[v / 2], lo);
        }
    }
}

/// Writes a (block, patch)'s bounds from the filters' per-lane bounds on `√score`: the squares of each
/// quarter's largest upper bound into `bup` (with slack for the f32 rounding of the scores) and the square
/// of the largest lower bound (none below zero) into the patch's `lb`, if larger.
///
/// # Safety
/// AVX must be available.
#[inline(always)]
pub(crate) unsafe fn store_bounds(
    upq: &[__m256; QUARTERS],
    loq: &[__m256; QUARTERS],
    bup: &mut [f32],
    lb: &mut f32,
) {
    assert!(bup.len() >= QUARTERS);
    // SAFETY: the caller guarantees AVX; bup holds QUARTERS values (asserted).
    unsafe {
        // The four quarters' maxima at once: each vector's halves, then a 4 x 4 transpose.
        let half = |v: __m256| _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let (m0, m1, m2, m3) = (half(upq[0]), half(upq[1]), half(upq[2]), half(upq[3]));
        let a = _mm_max_ps(_mm_unpacklo_ps(m0, m1), _mm_unpackhi_ps(m0, m1));
        let b = _mm_max_ps(_mm_unpacklo_ps(m2, m3), _mm_unpackhi_ps(m2, m3));
        let up = _mm_max_ps(_mm_movelh_ps(a, b), _mm_movehl_ps(b, a));
        let sq = _mm_mul_ps(_mm_mul_ps(up, up), _mm_set1_ps(1.0 + 1e-5));
        _mm_storeu_ps(bup.as_mut_ptr(), sq);
        let lov = _mm256_max_ps(_mm256_max_ps(loq[0], loq[1]), _mm256_max_ps(loq[2], loq[3]));
        let lo = hmax(_mm256_max_ps(lov, _mm256_setzero_ps()));
        *lb = lb.max(lo * lo * (1.0 - 1e-4));
    }
}

/// `κ` of the blocks whose norms the first sweep bounded: `κ·s ≤ 1/√q` for the `s` of [`first_sweep_roots`]
/// (`(1 − u)(1 − 2⁻¹²) / ((1 + u)(1 + 2⁻¹²))`, less `2⁻²⁰` for the roundings of `κ·s`, `u = 2⁻⁸`).
pub(crate) const FIRST_KAPPA: f32 = ((1.0 - 1.0 / 256.0) * (1.0 - 1.0 / 4096.0)
    / ((1.0 + 1.0 / 256.0) * (1.0 + 1.0 / 4096.0))
    * (1.0 - 1.0 / 1048576.0)) as f32;
/// At or below this `q̃`, the exact squared norm is at most [`MIN_COLUMN_NORM_SQ`] (its atoms score 0).
const FIRST_ZERO: f32 = MIN_COLUMN_NORM_SQ * 0.98;
/// Above this `q̃`, the exact squared norm exceeds [`MIN_COLUMN_NORM_SQ`].
const FIRST_VISIBLE: f32 = MIN_COLUMN_NORM_SQ * 1.02;

/// Bounds on `1/√q` of eight columns from `q̃`, their squared norms summed in f32 (one chain of at most 1000
/// products) from the bfloat16 values the filter reads (each within `u = 2⁻⁸` of the table's, relative, or
/// `2⁻¹³³`): returns `s ≥ 1/√q` where `q` is the exact squared norm the f32 kernel computes (`s = 0` where
/// `q ≤` [`MIN_COLUMN_NORM_SQ`] for sure, so that the atom's score is 0), and whether every lane is sure of its
/// side of that threshold (else the block's `κ` is 0, so that no lower bound is drawn from it).
///
/// Argument: `‖ã − a‖ ≤ u·‖a‖ + 2⁻¹³³·√n`, `|q̃ − ‖ã‖²| ≤ γ·‖ã‖²` and `|q − ‖a‖²| ≤ γ·‖a‖²` with
/// `γ = nε/(1 − nε) < 2⁻¹⁴` (`n ≤ 1000`, `ε = 2⁻²⁴`), so for `q̃ ≥ 2⁻¹⁰⁰` (the absolute term is then below
/// `2⁻⁷⁰` relative) `q/q̃ ∈ [(1 − 2γ)/(1 + u)², (1 + 2γ)/(1 − u)²] ⊂ [0.9921, 1.0079]`: `q̃ ≤ 0.98·MIN` gives
/// `q < MIN`, `q̃ > 1.02·MIN` gives `q > MIN` (and below `2⁻¹⁰⁰`, `q` is far below `MIN`). Then
/// `1/√q ≤ (1 + u)(1 + 2γ)/√q̃ ≤ (1 + u)(1 + 2⁻¹²)(1 − 3ε)/√q̃`, which the three correctly rounded operations
/// of `s` cannot undercut, and `1/√q ≥ (1 − u)(1 − 2⁻¹²)/√q̃ ≥ κ·s·(1 + ε)`. In between, `s = (1 + 2⁻¹²)/√MIN`
/// bounds `1/√q` whenever `q > MIN` (and the score is 0 otherwise).
///
/// # Safety
/// AVX must be available.
#[inline(always)]
pub(crate) unsafe fn first_sweep_roots(q: __m256) -> (__m256, bool) {
    const K_HI: f32 = ((1.0 + 1.0 / 256.0) * (1.0 + 1.0 / 4096.0)) as f32;
    // SAFETY: the caller guarantees AVX.
    unsafe {
        let s = _mm256_mul_ps(
            _mm256_div_ps(_mm256_set1_ps(1.0), _mm256_sqrt_ps(q)),
            _mm256_set1_ps(K_HI),
        );
        let zero = _mm256_cmp_ps::<_CMP_LE_OQ>(q, _mm256_set1_ps(FIRST_ZERO));
        let visible = _mm256_cmp_ps::<_CMP_GT_OQ>(q, _mm256_set1_ps(FIRST_VISIBLE));
        let unsure = (1.0 / MIN_COLUMN_NORM_SQ.sqrt()) * (1.0 + 1.0 / 4096.0);
        let s = _mm256_blendv_ps(_mm256_set1_ps(unsure), s, visible);
        let s = _mm256_andnot_ps(zero, s);
        let known = _mm256_movemask_ps(_mm256_or_ps(zero, visible)) == 0xff;
        (s, known)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::Kernel;
    use rand::{Rng, SeedableRng};

    /// Value `i` of a bfloat16 table in the filter's order ([`to_bf16_pairs`]) as the filter reads it
    /// ([`widen`]): in each run of 16, the low half of word `k` shifted up for `k < 8`, the whole word `k - 8`
    /// for the others.
    fn read(half: &[u16], i: usize) -> f32 {
        let (run, k) = (i / 16, i % 16);
        let w = 16 * run + 2 * (k % 8);
        let word = half[w] as u32 | (half[w + 1] as u32) << 16;
        f32::from_bits(if k < 8 { word << 16 } else { word })
    }

    /// The bounds of the first sweep on columns of every size, most near the threshold
    /// [`MIN_COLUMN_NORM_SQ`]: with `q` the squared norm the exact kernel computes and `q̃` the one summed from
    /// the bfloat16 values the filter reads, `s ≥ 1/√q` wherever `q` exceeds the threshold, `s = 0` only
    /// where it does not, a lane sure of its side is right about it, and a sure visible lane has
    /// `κ·s ≤ 1/√q ≤ s ≤ 1.01/√q` (tight enough to filter). Each class occurs.
    #[test]
    fn first_sweep_norm_bounds_hold() {
        if !crate::solve::patch_sparse::tests::kernels_under_test().contains(&Kernel::Avx2) {
            println!("no AVX2 + FMA on this machine: the first sweep's bounds are not used here");
            return;
        }
        let n = 49;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut counts = [0usize; 4]; // zero, unsure, visible, visible far from the threshold
        for round in 0..200 {
            // 64 columns (lanes) of n rows; lane scales from far below to far above the threshold.
            let scales: Vec<f32> = (0..BK)
                .map(|l| match (round + l) % 8 {
                    0 => 0.0,
                    1 => 0.05,
                    2 => 3.0e7,
                    _ => (MIN_COLUMN_NORM_SQ / n as f32 * 10f32.powf(rng.random_range(-0.3..0.3)))
                        .sqrt(),
                })
                .collect();
            let table: Vec<f32> = (0..n * BK)
                .map(|i| scales[i % BK] * rng.random_range(-1.7f32..1.7))
                .collect();
            let mut half = vec![0u16; table.len()];
            to_bf16_pairs(&table, &mut half);
            let offs: Vec<u32> = (0..n as u32).map(|j| j * BK as u32).collect();
            let (_, q) = crate::solve::patch_sparse::kernels::block_correlations::<true, true, BK>(
                &table,
                &offs,
                &vec![0.0; n],
            );
            for (l, &exact) in q.iter().enumerate() {
                // q̃ of lane l as the filter's chain sums it.
                let qt = (0..n).fold(0f32, |acc, j| {
                    let x = read(&half, j * BK + l);
                    x.mul_add(x, acc)
                });
                // SAFETY: AVX2 was detected above.
                let (s, known) = unsafe {
                    let (s, known) = first_sweep_roots(_mm256_set1_ps(qt));
                    (_mm256_cvtss_f32(s), known)
                };
                let visible = exact > MIN_COLUMN_NORM_SQ;
                if s == 0.0 {
                    assert!(known && !visible, "lane {l}: q = {exact:e}, q̃ = {qt:e}");
                    counts[0] += 1;
                    continue;
                }
                if visible {
                    assert!(
                        s >= 1.0 / exact.sqrt(),
                        "lane {l}: s = {s:e}, q = {exact:e}"
                    );
                }
                if !known {
                    counts[1] += 1;
                    continue;
                }
                assert!(
                    visible,
                    "lane {l}: sure of q = {exact:e} > MIN from q̃ = {qt:e}"
                );
                let r = 1.0 / exact.sqrt();
                assert!(
                    FIRST_KAPPA * s <= r && s <= 1.01 * r,
                    "lane {l}: s = {s:e}, 1/√q = {r:e}"
                );
                counts[2 + (exact > 2.0 * MIN_COLUMN_NORM_SQ) as usize] += 1;
            }
        }
        assert!(counts.iter().all(|&c| c > 50), "classes {counts:?}");
    }

    /// Every value the filter reads of a high half (the whole word as an f32, the low half below it) lies
    /// within `2⁻⁸·|v| + 2⁻¹³³` of `v` and is finite, for values of every sign and binade, binade edges,
    /// subnormals and zeros, under every low half from 0 to 0xffff; and rounding only to nearest, without
    /// the compensation, would not hold it.
    #[test]
    fn compensated_high_halves_read_within_the_bound() {
        let bound = |v: f32| v.abs() as f64 * 2f64.powi(-8) + 2f64.powi(-133);
        let mut values = vec![
            0.0f32,
            -0.0,
            f32::MIN_POSITIVE,
            1e-40,
            -1e-40,
            3.0e38,
            -3.0e38,
        ];
        for e in -130..=126 {
            for m in [1.0f32, 1.0 + 2f32.powi(-9), 1.5, 1.99, 2.0 - 2f32.powi(-20)] {
                let v = m * 2f32.powi(e);
                values.extend([v, -v, v.next_up(), v.next_down()]);
            }
        }
        let mut worst_plain = 0f64;
        for &v in &values {
            for low in (0..=0xffffu32).step_by(257).chain([0xffff]) {
                let low = low as u16;
                let h = bf16_over(v, low);
                let x = f32::from_bits(((h as u32) << 16) | low as u32);
                assert!(x.is_finite(), "{v} {low:#x}");
                let err = (x as f64 - v as f64).abs();
                assert!(err <= bound(v), "{v:e} under {low:#x}: read {x:e}");
                let plain = f32::from_bits(((bf16(v) as u32) << 16) | low as u32);
                worst_plain = worst_plain.max((plain as f64 - v as f64).abs() / bound(v));
            }
        }
        assert!(
            worst_plain > 1.0,
            "the compensation is needed: {worst_plain}"
        );
    }

    /// The bfloat16 table rounds to nearest even within `2⁻⁸` relative, and its words widen to the values
    /// in order (low halves `0..8`, high halves `8..16`).
    #[test]
    fn bfloat16_pairs_round_to_nearest_and_widen_in_order() {
        let widen = |h: u16| f32::from_bits((h as u32) << 16);
        // Ties go to even: 1 + 2⁻⁸ lies halfway between 1 and 1 + 2⁻⁷.
        assert_eq!(widen(bf16(1.0 + 2f32.powi(-8))), 1.0);
        assert_eq!(widen(bf16(1.0 + 3.0 * 2f32.powi(-8))), 1.0 + 2f32.powi(-6));
        let t: Vec<f32> = (0..64)
            .map(|i| ((i * 37 % 23) as f32 - 11.3) * 0.173)
            .collect();
        let mut h = vec![0u16; 64];
        to_bf16_pairs(&t, &mut h);
        for (i, &want) in t.iter().enumerate() {
            let got = read(&h, i);
            assert!(
                (got - want).abs() <= want.abs() * 2f32.powi(-8),
                "{i}: {got} vs {want}"
            );
        }
    }

    /// The VNNI kernel's first sweep in 512-bit registers draws bitwise the AVX2 kernel's bounds: `sinvn`,
    /// `kap`, every quarter's upper bound and the lower bounds, for several patches (so that the next
    /// patch's rows and each patch's slots are read right), patch sizes that are odd and even, and columns
    /// on both sides of the norm threshold (so that unsure quarters occur).
    #[test]
    fn the_512_bit_first_sweep_is_the_avx2_one() {
        if !crate::solve::patch_sparse::tests::kernels_under_test().contains(&Kernel::Vnni) {
            println!("no AVX-512 VNNI on this machine: the 512-bit first sweep is not used here");
            return;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        for (round, n) in [49usize, 9, 25, 50].into_iter().enumerate() {
            let (rows, nb, g) = (40, 3, 5);
            let bstride = rows * BK;
            let table: Vec<f32> = (0..nb * bstride)
                .map(|i| {
                    let lane = i % BK;
                    let scale = if (lane + round).is_multiple_of(9) {
                        (MIN_COLUMN_NORM_SQ / n as f32).sqrt() * rng.random_range(0.9f32..1.1)
                    } else {
                        rng.random_range(0.01f32..2.0)
                    };
                    scale * rng.random_range(-1.0f32..1.0)
                })
                .collect();
            let mut half = vec![0u16; table.len()];
            to_bf16_pairs(&table, &mut half);
            let offs: Vec<u32> = (0..g * n)
                .map(|_| (rng.random_range(0..rows) * BK) as u32)
                .collect();
            let r: Vec<f32> = (0..g * n).map(|_| rng.random_range(-1.0f32..1.0)).collect();
            let active: Vec<u32> = vec![0, 2, 3, 4];
            let rn: Vec<f32> = active
                .iter()
                .map(|&p| {
                    let p = p as usize;
                    r[p * n..(p + 1) * n]
                        .iter()
                        .map(|&v| (v as f64).powi(2))
                        .sum::<f64>()
                        .sqrt() as f32
                })
                .collect();
            let pass = Pass {
                g,
                blocks: &table,
                bstride,
                nb,
                n,
                cap: 1,
                offs: &offs,
                r: &r,
                sel: &[0; 5],
                nsel: &[0; 5],
                active: &active,
            };
            let run = |wide: bool| {
                let mut sinvn = vec![0f32; nb * g * BK];
                let mut kap = vec![0f32; nb * g * QUARTERS];
                let mut bup = vec![0f32; nb * active.len() * QUARTERS];
                let mut lb = vec![0f32; active.len()];
                // SAFETY: AVX-512F, AVX2 and FMA were detected (the VNNI kernel is supported); every offset
                // lies inside its block.
                unsafe {
                    if wide {
                        pass.bounds_bf16_first_avx512(
                            &half, &rn, &mut sinvn, &mut kap, &mut bup, &mut lb,
                        )
                    } else {
                        pass.bounds_bf16_avx2::<true>(
                            &half, &rn, &mut sinvn, &mut kap, &mut bup, &mut lb,
                        )
                    }
                };
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
                (bits(&sinvn), bits(&kap), bits(&bup), bits(&lb))
            };
            let (narrow, wide) = (run(false), run(true));
            assert!(
                narrow.1.contains(&0f32.to_bits()),
                "n {n}: no unsure quarter"
            );
            assert!(narrow.2.iter().any(|&u| u != 0), "n {n}: no bound");
            assert_eq!(narrow, wide, "n {n}");
        }
    }
}
