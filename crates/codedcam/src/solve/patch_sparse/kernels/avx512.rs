//! The AVX-512F kernels: the exact sweep (the shared per-lane arithmetic compiled for AVX-512), the f16
//! filter of later sweeps (the half-precision table through f32 multiply-adds, 16 lanes), and the
//! conversions and square roots they need.

use super::avx2::{first_sweep_roots, lane_bounds, store_bounds, FIRST_KAPPA};
use super::{block_correlations, prefetch_norms, update_best, NextBlock, Pass, Roots};
use super::{sqrt_max, sqrt_max_half};
use crate::solve::patch_sparse::filter::{HalfInputs, QUARTERS};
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

    /// The first sweep of the bfloat16 filter ([`Pass::bounds_bf16_avx2`] with `FIRST`) in 512-bit
    /// registers, for the VNNI kernel: each row's 64 values are two 64-byte loads, widened as the AVX2 kernel
    /// widens them (each 256-bit half of a load is one AVX2 load), and every lane sums the same products in
    /// the same order, so the correlations, squared norms and hence the bounds are bitwise the AVX2
    /// kernel's; eight chains of 16 lanes in flight instead of eight of 8.
    ///
    /// Lanes: for load `h` (values `32h..32h + 32`), the shifted words hold values `32h + 0..8` (low 256
    /// bits) and `32h + 16..24` (high), the words as they lie `32h + 8..16` and `32h + 24..32`.
    ///
    /// # Safety
    /// AVX-512F, AVX2 and FMA must be available; otherwise as [`Pass::bounds_bf16_avx2`].
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(crate) unsafe fn bounds_bf16_first_avx512(
        &self,
        half: &[u16],
        rn: &[f32],
        sinvn: &mut [f32],
        kap: &mut [f32],
        bup: &mut [f32],
        lb: &mut [f32],
    ) {
        use core::arch::x86_64::*;
        const { assert!(BK == 64) };
        let n = self.n;
        let nact = self.active.len().max(1);
        assert!(
            sinvn.len() >= self.nb * self.g * BK
                && kap.len() >= self.nb * self.g * QUARTERS
                && bup.len() >= self.nb * nact * QUARTERS
                && rn.len() >= self.active.len()
                && n <= 1000
        );
        // The margins of the AVX2 kernel's bfloat16 filter.
        let (rel, abs) = (1.0f32 / 128.0, 1.0f32 / 262144.0);
        for b in 0..self.nb {
            let (hslice, mut stream) = NextBlock::new(half, b, self.nb, self.bstride, nact);
            for (ai, &p) in self.active.iter().enumerate() {
                let p = p as usize;
                stream.step();
                let offs = &self.offs[p * n..(p + 1) * n];
                let r = &self.r[p * n..(p + 1) * n];
                let hp = hslice.as_ptr();
                // SAFETY: every offset + BK is within the block (the caller's contract); BK == 64.
                let row = |o: u32, h: usize| unsafe {
                    _mm512_loadu_si512(hp.add(o as usize + 32 * h) as *const _)
                };
                let next_offs = match self.active.get(ai + 1) {
                    Some(&q) => &self.offs[q as usize * n..(q as usize + 1) * n],
                    None => offs,
                };
                let z = _mm512_setzero_ps();
                // a[k], q[k]: correlations and squared norms of load k / 2, shifted (k even) or as they lie.
                let mut a = [z; 4];
                let mut q = [z; 4];
                for ((&o, &rj), &o_next) in offs.iter().zip(r).zip(next_offs) {
                    // The next patch's row (two cache lines), a patch ahead.
                    // SAFETY: o_next + BK is within the block; prefetching never faults.
                    unsafe {
                        _mm_prefetch(hp.add(o_next as usize) as *const i8, _MM_HINT_T0);
                        _mm_prefetch(hp.add(o_next as usize + 32) as *const i8, _MM_HINT_T0);
                    }
                    let c = _mm512_set1_ps(rj);
                    for h in 0..2 {
                        let x = row(o, h);
                        let lo = _mm512_castsi512_ps(_mm512_slli_epi32::<16>(x));
                        let hi = _mm512_castsi512_ps(x);
                        a[2 * h] = _mm512_fmadd_ps(lo, c, a[2 * h]);
                        a[2 * h + 1] = _mm512_fmadd_ps(hi, c, a[2 * h + 1]);
                        q[2 * h] = _mm512_fmadd_ps(lo, lo, q[2 * h]);
                        q[2 * h + 1] = _mm512_fmadd_ps(hi, hi, q[2 * h + 1]);
                    }
                }
                let inv_base = (b * self.g + p) * BK;
                let rn = rn[ai] * (1.0 + 1e-6);
                let marg_abs = _mm256_set1_ps(rn * abs);
                let marg_rel = _mm256_set1_ps(rn * rel * (1.0 + 1e-6));
                let kv = _mm256_set1_ps(FIRST_KAPPA);
                let zy = _mm256_setzero_ps();
                let mut upq = [zy; QUARTERS];
                let mut loq = [zy; QUARTERS];
                let mut sure = [true; QUARTERS];
                // Vector k's halves are the AVX2 kernel's vectors v (8 lanes, values 8v..8v + 8):
                // k = 2h + w holds v = 4h + w (low) and 4h + 2 + w (high).
                for k in 0..4 {
                    let (h, w) = (k / 2, k % 2);
                    for (v, ay, qy) in [
                        (
                            4 * h + w,
                            _mm512_castps512_ps256(a[k]),
                            _mm512_castps512_ps256(q[k]),
                        ),
                        (
                            4 * h + 2 + w,
                            _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(a[k]))),
                            _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(q[k]))),
                        ),
                    ] {
                        // SAFETY: AVX2 and FMA are enabled on this function.
                        let (sinv, known) = unsafe { first_sweep_roots(qy) };
                        sure[v / 2] &= known;
                        // SAFETY: inv_base + 8v + 8 <= inv_base + BK <= sinvn.len() (asserted above).
                        unsafe { _mm256_storeu_ps(sinvn.as_mut_ptr().add(inv_base + 8 * v), sinv) };
                        // SAFETY: as above.
                        let (up, lo) = unsafe { lane_bounds(ay, sinv, kv, marg_abs, marg_rel) };
                        upq[v / 2] = _mm256_max_ps(upq[v / 2], up);
                        loq[v / 2] = _mm256_max_ps(loq[v / 2], lo);
                    }
                }
                // A quarter with a lane unsure of its side of the norm threshold: no lower bound from it.
                let kbase = (b * self.g + p) * QUARTERS;
                for (qt, &ok) in sure.iter().enumerate() {
                    kap[kbase + qt] = if ok { FIRST_KAPPA } else { 0.0 };
                    if !ok {
                        loq[qt] = zy;
                    }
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
