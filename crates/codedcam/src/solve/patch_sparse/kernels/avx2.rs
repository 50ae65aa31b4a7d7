//! The AVX2 + FMA kernels (256-bit): the exact sweep (the shared per-lane arithmetic compiled for AVX2), and
//! the half-precision filter of later sweeps, which reads the table in bfloat16 (the upper 16 bits of an
//! f32, rounded to nearest even: half the bytes of the f32 table) and widens it with one shift or one `and`
//! per 8 values, then f32 multiply-adds. (With IEEE half and F16C conversions, `vcvtph2ps` took most of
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

/// Writes the bfloat16 table `h` of `t` (same length, a multiple of 16) in the order the filter widens it:
/// in each run of 16 values, the 32-bit word `k` holds value `k` in its low half and value `8 + k` in its
/// high half, so that one shift left by 16 gives values `0..8` as f32 and one `and` with `0xffff0000` values
/// `8..16`.
pub(crate) fn to_bf16_pairs(t: &[f32], h: &mut [u16]) {
    assert!(t.len().is_multiple_of(16) && h.len() == t.len());
    for (src, dst) in t.chunks_exact(16).zip(h.chunks_exact_mut(16)) {
        for k in 0..8 {
            dst[2 * k] = bf16(src[k]);
            dst[2 * k + 1] = bf16(src[8 + k]);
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
    /// shift or an `and`, and f32 multiply-adds (one chain per lane). Bound: rounding the table to bfloat16
    /// (`u = 2⁻⁸`) moves a correlation by at most `u·Σ|r_j||a_j| ≤ u·‖r‖·√q`, and the f32 sums of `c̃` and of
    /// the exact `c` (any order, `n` terms) by `2nε·‖r‖·√q` more; the margins used, `‖r‖·(√q·2⁻⁷ + 2⁻¹⁸)`,
    /// are twice that for `n ≤ 1000` and cover the subnormal range. The rest is the AVX-512 f16 filter's
    /// argument ([`Pass::run_avx512_half`]).
    ///
    /// # Safety
    /// AVX2 and FMA must be available; every row `offs + BK` of the active patches lies inside its block,
    /// and `h.half` holds `nb` blocks.
    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn bounds_bf16_avx2(
        &self,
        h: &HalfInputs<'_>,
        bup: &mut [f32],
        lb: &mut [f32],
    ) {
        const { assert!(BK == 64) };
        let HalfInputs {
            half, rnorm, sinvn, ..
        } = *h;
        let n = self.n;
        let nact = self.active.len().max(1);
        let lines = (self.bstride / 2).div_ceil(16);
        let per_patch = lines.div_ceil(nact);
        assert!(sinvn.len() >= self.nb * self.g * BK);
        // Margins of the bound, relative to ‖r‖·√q and to ‖r‖ (see above).
        assert!(n <= 1000);
        let (rel, abs) = (1.0f32 / 128.0, 1.0f32 / 262144.0);
        let high = _mm256_set1_epi32(0xffff_0000u32 as i32);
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
                let mut acc = [_mm256_setzero_ps(); 8];
                for (&o, &rj) in offs.iter().zip(r) {
                    let c = _mm256_set1_ps(rj);
                    for v in 0..4 {
                        let x = row(o, v);
                        let lo = _mm256_castsi256_ps(_mm256_slli_epi32::<16>(x));
                        let hi = _mm256_castsi256_ps(_mm256_and_si256(x, high));
                        acc[2 * v] = _mm256_fmadd_ps(lo, c, acc[2 * v]);
                        acc[2 * v + 1] = _mm256_fmadd_ps(hi, c, acc[2 * v + 1]);
                    }
                }
                let inv_base = (b * self.g + p) * BK;
                let rn = (rnorm[p].max(0.0).sqrt() as f32) * (1.0 + 1e-6);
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
                let (lo, hi) = (
                    f32::from_bits(word << 16),
                    f32::from_bits(word & 0xffff_0000),
                );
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
