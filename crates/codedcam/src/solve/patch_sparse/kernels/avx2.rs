//! The AVX2 + FMA kernels (256-bit): the exact sweep (the shared per-lane arithmetic compiled for AVX2), and
//! the half-precision filter of later sweeps, which reads the table in bfloat16 (the upper 16 bits of an
//! f32: half the bytes of the f32 table) and widens it with one shift per 16 values (the other 8 are read as
//! they lie), then f32 multiply-adds. (With IEEE half and F16C conversions, `vcvtph2ps` took most of
//! that filter's time on AMD Zen 3; bfloat16 trades 3 bits of precision, covered by a wider margin, for
//! cheaper widening.)

use super::{block_correlations, prefetch, update_best, Pass, Roots};
use super::{sqrt_max, sqrt_max_half};
use crate::solve::patch_sparse::filter::HalfInputs;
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
    /// AVX-512 f16 filter's argument ([`Pass::run_avx512_half`]).
    ///
    /// # Safety
    /// AVX2 and FMA must be available; every row `offs + BK` of the active patches lies inside its block,
    /// `h.half` holds `nb` blocks, and `h.rn` the active patches' `‖r‖`.
    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn bounds_bf16_avx2(
        &self,
        h: &HalfInputs<'_>,
        bup: &mut [f32],
        lb: &mut [f32],
    ) {
        const { assert!(BK == 64) };
        let HalfInputs {
            half, rn, sinvn, ..
        } = *h;
        let n = self.n;
        let nact = self.active.len().max(1);
        let lines = (self.bstride / 2).div_ceil(16);
        let per_patch = lines.div_ceil(nact);
        assert!(sinvn.len() >= self.nb * self.g * BK && rn.len() >= self.active.len());
        // Margins of the bound, relative to ‖r‖·√q and to ‖r‖ (see above).
        assert!(n <= 1000);
        let (rel, abs) = (1.0f32 / 128.0, 1.0f32 / 262144.0);
        let magnitude = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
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
                    _mm256_loadu_si256(hp.add(o as usize + 16 * v) as *const __m256i)
                };
                // The next patch's rows (random rows of a block that lives in L2) are fetched into L1 while
                // this patch's are summed: one row (two cache lines) ahead per row. Its row offsets, or this
                // patch's again for the last one (then the prefetches are no-ops on resident lines).
                let next_offs = match self.active.get(ai + 1) {
                    Some(&q) => &self.offs[q as usize * n..(q as usize + 1) * n],
                    None => offs,
                };
                let mut acc = [_mm256_setzero_ps(); 8];
                for ((&o, &rj), &o_next) in offs.iter().zip(r).zip(next_offs) {
                    // SAFETY: o_next + BK is within the block (the caller's contract); prefetching never
                    // faults.
                    unsafe {
                        _mm_prefetch(hp.add(o_next as usize) as *const i8, _MM_HINT_T0);
                        _mm_prefetch(hp.add(o_next as usize + 32) as *const i8, _MM_HINT_T0);
                    }
                    let c = _mm256_set1_ps(rj);
                    for v in 0..4 {
                        let x = row(o, v);
                        let lo = _mm256_castsi256_ps(_mm256_slli_epi32::<16>(x));
                        let hi = _mm256_castsi256_ps(x);
                        acc[2 * v] = _mm256_fmadd_ps(lo, c, acc[2 * v]);
                        acc[2 * v + 1] = _mm256_fmadd_ps(hi, c, acc[2 * v + 1]);
                    }
                }
                let inv_base = (b * self.g + p) * BK;
                let rn = rn[ai] * (1.0 + 1e-6);
                let marg_abs = _mm256_set1_ps(rn * abs);
                let marg_rel = _mm256_set1_ps(rn * rel * (1.0 + 1e-6));
                let mut upv = _mm256_setzero_ps();
                let mut lov = _mm256_setzero_ps();
                for (v, &a) in acc.iter().enumerate() {
                    let aabs = _mm256_and_ps(a, magnitude);
                    // SAFETY: inv_base + BK <= sinvn.len() (asserted above).
                    let sinv = unsafe { _mm256_loadu_ps(sinvn.as_ptr().add(inv_base + 8 * v)) };
                    // (|c̃| ± Δ)·√inv with Δ = ‖r‖(√q·rel + abs), √q·√inv ≤ 1 + 2⁻²⁰.
                    let marg = _mm256_fmadd_ps(marg_abs, sinv, marg_rel);
                    upv = _mm256_max_ps(upv, _mm256_fmadd_ps(aabs, sinv, marg));
                    let lo = _mm256_max_ps(_mm256_fmsub_ps(aabs, sinv, marg), _mm256_setzero_ps());
                    lov = _mm256_max_ps(lov, lo);
                }
                // SAFETY: AVX is enabled on this function.
                let (up, lo) = unsafe { (hmax(upv), hmax(lov)) };
                bup[b * nact + ai] = up * up * (1.0 + 1e-5);
                lb[ai] = lb[ai].max(lo * lo * (1.0 - 1e-4));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        for g in 0..4 {
            for k in 0..8 {
                let word = h[g * 16 + 2 * k] as u32 | (h[g * 16 + 2 * k + 1] as u32) << 16;
                let (lo, hi) = (f32::from_bits(word << 16), f32::from_bits(word));
                for (got, want) in [(lo, t[g * 16 + k]), (hi, t[g * 16 + 8 + k])] {
                    assert!(
                        (got - want).abs() <= want.abs() * 2f32.powi(-8),
                        "{got} vs {want}"
                    );
                }
            }
        }
    }
}
