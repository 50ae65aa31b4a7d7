//! The AVX-512F kernels: the exact sweep (the shared per-lane arithmetic compiled for AVX-512), the f16
//! filter of later sweeps (the half-precision table through f32 multiply-adds, 16 lanes), and the
//! conversions and square roots they need.

use super::{block_correlations, prefetch_norms, update_best, NextBlock, Pass, Roots};
use super::{sqrt_max, sqrt_max_half};
use crate::solve::patch_sparse::filter::HalfInputs;
use crate::solve::patch_sparse::BK;

/// Converts `t` to IEEE half precision (round to nearest even) into `h`.
///
/// # Safety
/// AVX-512F must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn to_half_avx512(t: &[f32], h: &mut [u16]) {
    use core::arch::x86_64::*;
    let full = t.len() / 16 * 16;
    for i in (0..full).step_by(16) {
        // SAFETY: i + 16 <= len of both slices.
        unsafe {
            let v = _mm512_loadu_ps(t.as_ptr().add(i));
            let p = _mm512_cvtps_ph::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(v);
            _mm256_storeu_si256(h.as_mut_ptr().add(i) as *mut __m256i, p);
        }
    }
    for i in full..t.len() {
        let mut buf = [0f32; 16];
        buf[0] = t[i];
        // SAFETY: buf holds 16 values.
        let p = unsafe {
            _mm512_cvtps_ph::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(_mm512_loadu_ps(
                buf.as_ptr(),
            ))
        };
        let mut out = [0u16; 16];
        // SAFETY: out holds 16 halves.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr() as *mut __m256i, p) };
        h[i] = out[0];
    }
}

/// [`sqrt_max_half`] with AVX-512: `√src` rounded to half precision into `dst`, and the largest root.
///
/// # Safety
/// AVX-512F must be available; `src.len()` is a multiple of 16 and `dst` at least as long.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn sqrt_max_half_avx512(src: &[f32], dst: &mut [u16]) -> f32 {
    use core::arch::x86_64::*;
    let mut mx = _mm512_setzero_ps();
    for (s16, d16) in src.chunks_exact(16).zip(dst.chunks_exact_mut(16)) {
        // SAFETY: each chunk holds 16 values.
        unsafe {
            let v = _mm512_sqrt_ps(_mm512_loadu_ps(s16.as_ptr()));
            let h = _mm512_cvtps_ph::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(v);
            _mm256_storeu_si256(d16.as_mut_ptr() as *mut __m256i, h);
            mx = _mm512_max_ps(mx, v);
        }
    }
    _mm512_reduce_max_ps(mx)
}

/// [`sqrt_max`] with AVX-512.
///
/// # Safety
/// AVX-512F must be available; `src.len()` is a multiple of 16 and `dst` at least as long.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn sqrt_max_avx512(src: &[f32], dst: &mut [f32]) -> f32 {
    use core::arch::x86_64::*;
    let mut mx = _mm512_setzero_ps();
    for (s16, d16) in src.chunks_exact(16).zip(dst.chunks_exact_mut(16)) {
        // SAFETY: each chunk holds 16 floats.
        unsafe {
            let v = _mm512_sqrt_ps(_mm512_loadu_ps(s16.as_ptr()));
            _mm512_storeu_ps(d16.as_mut_ptr(), v);
            mx = _mm512_max_ps(mx, v);
        }
    }
    _mm512_reduce_max_ps(mx)
}

impl Pass<'_> {
    /// Phase 1 with the f16 table read through f32 multiply-adds (AVX-512F without AVX512-FP16).
    ///
    /// # Safety
    /// AVX-512F must be available; every row `offs + BK` of the active patches lies inside its block.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(crate) unsafe fn bounds_f16(&self, h: &HalfInputs<'_>, bup: &mut [f32], lb: &mut [f32]) {
        use core::arch::x86_64::*;
        let HalfInputs {
            half, rnorm, sinvn, ..
        } = *h;
        let n = self.n;
        let nact = self.active.len().max(1);
        assert!(sinvn.len() >= self.nb * self.g * BK);
        // Margins of the bound, relative to ‖r‖·√q and to ‖r‖ (see the doc comment of run_avx512_half).
        let (rel, abs) = (1.0f32 / 512.0, 1.0f32 / 262144.0);
        for b in 0..self.nb {
            let (hslice, mut stream) = NextBlock::new(half, b, self.nb, self.bstride, nact);
            for (ai, &p) in self.active.iter().enumerate() {
                let p = p as usize;
                prefetch_norms(sinvn, b, self.g, self.active, ai);
                stream.step();
                let offs = &self.offs[p * n..(p + 1) * n];
                let r = &self.r[p * n..(p + 1) * n];
                let hp = hslice.as_ptr();
                // SAFETY: every offset + BK is within the block (the caller's contract); BK == 64.
                let row = |o: u32, v: usize| unsafe {
                    _mm512_cvtph_ps(_mm256_loadu_si256(
                        hp.add(o as usize + 16 * v) as *const __m256i
                    ))
                };
                let (mut e0, mut e1, mut e2, mut e3) = (
                    _mm512_setzero_ps(),
                    _mm512_setzero_ps(),
                    _mm512_setzero_ps(),
                    _mm512_setzero_ps(),
                );
                let (mut d0, mut d1, mut d2, mut d3) = (e0, e1, e2, e3);
                for q in 0..n / 2 {
                    let (o1, o2) = (offs[2 * q], offs[2 * q + 1]);
                    let c1 = _mm512_set1_ps(r[2 * q]);
                    let c2 = _mm512_set1_ps(r[2 * q + 1]);
                    e0 = _mm512_fmadd_ps(row(o1, 0), c1, e0);
                    e1 = _mm512_fmadd_ps(row(o1, 1), c1, e1);
                    e2 = _mm512_fmadd_ps(row(o1, 2), c1, e2);
                    e3 = _mm512_fmadd_ps(row(o1, 3), c1, e3);
                    d0 = _mm512_fmadd_ps(row(o2, 0), c2, d0);
                    d1 = _mm512_fmadd_ps(row(o2, 1), c2, d1);
                    d2 = _mm512_fmadd_ps(row(o2, 2), c2, d2);
                    d3 = _mm512_fmadd_ps(row(o2, 3), c2, d3);
                }
                if n % 2 == 1 {
                    let o = offs[n - 1];
                    let c = _mm512_set1_ps(r[n - 1]);
                    e0 = _mm512_fmadd_ps(row(o, 0), c, e0);
                    e1 = _mm512_fmadd_ps(row(o, 1), c, e1);
                    e2 = _mm512_fmadd_ps(row(o, 2), c, e2);
                    e3 = _mm512_fmadd_ps(row(o, 3), c, e3);
                }
                let acc = [
                    _mm512_add_ps(e0, d0),
                    _mm512_add_ps(e1, d1),
                    _mm512_add_ps(e2, d2),
                    _mm512_add_ps(e3, d3),
                ];
                let inv_base = (b * self.g + p) * BK;
                let rn = (rnorm[p].max(0.0).sqrt() as f32) * (1.0 + 1e-6);
                let mut upv = _mm512_setzero_ps();
                let mut lov = _mm512_setzero_ps();
                for (v, &a) in acc.iter().enumerate() {
                    let aabs = _mm512_abs_ps(a);
                    // SAFETY: inv_base + BK <= sinvn.len() (asserted by the caller).
                    let sinv = unsafe { _mm512_loadu_ps(sinvn.as_ptr().add(inv_base + 16 * v)) };
                    // (|c̃| ± Δ)·√inv with Δ = ‖r‖(√q·rel + abs), √q·√inv ≤ 1 + 2⁻²⁰.
                    let marg = _mm512_fmadd_ps(
                        _mm512_set1_ps(rn * abs),
                        sinv,
                        _mm512_set1_ps(rn * rel * (1.0 + 1e-6)),
                    );
                    let up = _mm512_fmadd_ps(aabs, sinv, marg);
                    upv = _mm512_max_ps(upv, up);
                    let lo = _mm512_max_ps(_mm512_fmsub_ps(aabs, sinv, marg), _mm512_setzero_ps());
                    lov = _mm512_max_ps(lov, lo);
                }
                let up = _mm512_reduce_max_ps(upv);
                let lo = _mm512_reduce_max_ps(lov);
                bup[b * nact + ai] = up * up * (1.0 + 1e-5);
                lb[ai] = lb[ai].max(lo * lo * (1.0 - 1e-4));
            }
        }
    }

    /// One exact sweep with the AVX-512 kernel.
    ///
    /// # Safety
    /// AVX-512F, AVX2 and FMA must be available.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(crate) unsafe fn run_avx512<const FIRST: bool>(
        &self,
        best: &mut [(f32, u32)],
        invn: &mut [f32],
        roots: Roots<'_>,
    ) {
        pass_body!(self, best, invn, roots, true, FIRST, BK)
    }
}
