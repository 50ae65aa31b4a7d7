//! The AVX2 + FMA kernels (256-bit): the exact sweep (the shared per-lane arithmetic compiled for AVX2), and
//! the half-precision filter of later sweeps, which reads the table in IEEE half precision (half the bytes
//! of the f32 table) through F16C conversions and f32 multiply-adds.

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

/// Converts `t` to IEEE half precision (round to nearest even) into `h` (`h.len() >= t.len()`).
///
/// # Safety
/// AVX2 and F16C must be available.
#[target_feature(enable = "avx2,f16c")]
pub(crate) unsafe fn to_half_f16c(t: &[f32], h: &mut [u16]) {
    assert!(h.len() >= t.len());
    let full = t.len() / 8 * 8;
    for i in (0..full).step_by(8) {
        // SAFETY: i + 8 <= len of both slices.
        unsafe {
            let v = _mm256_loadu_ps(t.as_ptr().add(i));
            let p = _mm256_cvtps_ph::<_MM_FROUND_TO_NEAREST_INT>(v);
            _mm_storeu_si128(h.as_mut_ptr().add(i) as *mut __m128i, p);
        }
    }
    for i in full..t.len() {
        let p = _mm_cvtps_ph::<_MM_FROUND_TO_NEAREST_INT>(_mm_set_ss(t[i]));
        h[i] = _mm_extract_epi16::<0>(p) as u16;
    }
}

/// The largest of the eight lanes.
#[inline(always)]
unsafe fn hmax(v: __m256) -> f32 {
    let m = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
    let m = _mm_max_ps(m, _mm_movehl_ps(m, m));
    let m = _mm_max_ss(m, _mm_shuffle_ps::<0b01>(m, m));
    _mm_cvtss_f32(m)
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

    /// Phase 1 of the half-precision filter on AVX2: the f16 table read through F16C conversions and f32
    /// multiply-adds (one chain per lane; any order of the f32 sums is covered by the bound), with the
    /// bounds of the AVX-512 f16 filter ([`Pass::run_avx512_half`]).
    ///
    /// # Safety
    /// AVX2, FMA and F16C must be available; every row `offs + BK` of the active patches lies inside its
    /// block, and `h.half` holds `nb` blocks.
    #[target_feature(enable = "avx2,fma,f16c")]
    pub(crate) unsafe fn bounds_f16_avx2(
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
        // Margins of the bound, relative to ‖r‖·√q and to ‖r‖ (see Pass::run_avx512_half).
        let (rel, abs) = (1.0f32 / 512.0, 1.0f32 / 262144.0);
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
                    _mm256_cvtph_ps(_mm_loadu_si128(hp.add(o as usize + 8 * v) as *const __m128i))
                };
                let mut acc = [_mm256_setzero_ps(); 8];
                for (&o, &rj) in offs.iter().zip(r) {
                    let c = _mm256_set1_ps(rj);
                    for (v, a) in acc.iter_mut().enumerate() {
                        *a = _mm256_fmadd_ps(row(o, v), c, *a);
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
