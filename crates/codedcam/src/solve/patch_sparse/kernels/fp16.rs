//! The AVX512-FP16 filter: half-precision multiply-adds (`vfmadd231ph`, 32 lanes) blocked for the L1 cache,
//! in unrolled assembly kernels, one per group size.

use super::Pass;
#[cfg(doc)]
use crate::solve::patch_sparse::filter::FP16_MAX_GROUP;
use crate::solve::patch_sparse::filter::{fp16_group_size, fp16_margins, Acc16, HalfInputs};
use crate::solve::patch_sparse::BK;

/// Writes, for every active patch (in the order of `active`), its residual scaled to unit norm in half
/// precision into `r16` (each value twice in a 32-bit word), its row offsets into `offs_act` and `‖r‖`
/// into `rn`.
///
/// # Safety
/// AVX-512F must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn half_residuals(
    active: &[u32],
    n: usize,
    r: &[f32],
    rnorm: &[f64],
    offs: &[u32],
    r16: &mut [u32],
    offs_act: &mut [u32],
    rn: &mut [f32],
) {
    use core::arch::x86_64::*;
    for (ai, &p) in active.iter().enumerate() {
        let p = p as usize;
        let sc = (1.0 / rnorm[p].sqrt()) as f32;
        rn[ai] = rnorm[p].max(0.0).sqrt() as f32;
        let (src, dst) = (&r[p * n..(p + 1) * n], &mut r16[ai * n..(ai + 1) * n]);
        for (sc16, dc16) in src.chunks(16).zip(dst.chunks_mut(16)) {
            let mut buf = [0f32; 16];
            for (b, &v) in buf.iter_mut().zip(sc16) {
                *b = v * sc;
            }
            let mut out = [0u16; 16];
            // SAFETY: buf holds 16 floats and out 16 halves.
            unsafe {
                let h = _mm512_cvtps_ph::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
                    _mm512_loadu_ps(buf.as_ptr()),
                );
                _mm256_storeu_si256(out.as_mut_ptr() as *mut __m256i, h);
            }
            for (d, &h) in dc16.iter_mut().zip(&out) {
                *d = h as u32 * 0x1_0001;
            }
        }
        offs_act[ai * n..(ai + 1) * n].copy_from_slice(&offs[p * n..(p + 1) * n]);
    }
}

/// One group of the blocked AVX512-FP16 sweep for `count` consecutive active patches (their data `stride`
/// values apart in `offs` and `r16`, their partial sums consecutive in `acc`): for each patch, one chain of
/// `vfmadd231ph` from zero over the group's rows (offset `offs[j]` into the block at `hp`, unit-norm residual
/// `r16[j]`), unrolled, then added to the partial sums (`vaddph`) unless `first`. The `_last` kernels, for the
/// last group, instead reduce the sums to `max_l |ĉ_l|·s_l` (`s = sinv16` of the patch, `sb + 128·pidx[i]`
/// bytes) and store that one half per patch into `out`.
/// The assembly shared by the group kernels: one patch's chain of multiply-adds over the rows at byte
/// offsets `$d` of its offsets and residuals into `zmm0:zmm1`, plus its partial sums unless `first` (one
/// template string).
macro_rules! fp16_group_sum {
    ($($d:literal)+) => {
        concat!(
            "vpxord zmm0, zmm0, zmm0\n",
            "vpxord zmm1, zmm1, zmm1\n",
            $(
                "mov {a:e}, dword ptr [{offs} + ", $d, "]\n",
                "vpbroadcastd zmm2, dword ptr [{r} + ", $d, "]\n",
                "vfmadd231ph zmm0, zmm2, zmmword ptr [{hp} + {a} * 2]\n",
                "vfmadd231ph zmm1, zmm2, zmmword ptr [{hp} + {a} * 2 + 64]\n",
            )+
            "test {first:e}, {first:e}\n",
            "jnz 4f\n",
            "vaddph zmm0, zmm0, zmmword ptr [{acc}]\n",
            "vaddph zmm1, zmm1, zmmword ptr [{acc} + 64]\n",
            "4:",
        )
    };
}

macro_rules! fp16_group_kernels {
    ($($name:ident, $last:ident: $($d:literal)+;)+) => {$(
        /// # Safety
        /// AVX512-FP16 and AVX512-BW must be available; for each of the `count` patches `i`,
        /// `offs[i·stride + j]` and `r16[i·stride + j]` must be readable for every row `j` of the kernel,
        /// `hp.add(o + 64)` readable for each such offset `o`, and `acc.add(i)` writable.
        #[cfg(target_arch = "x86_64")]
        #[allow(clippy::too_many_arguments)]
        #[inline(always)]
        unsafe fn $name(
            hp: *const u16,
            offs: *const u32,
            r16: *const u32,
            stride: usize,
            count: usize,
            acc: *mut Acc16,
            first: bool,
        ) {
            if count == 0 {
                return;
            }
            // SAFETY: the caller guarantees the features and that every address read or written is valid.
            unsafe {
                core::arch::asm!(
                    "2:",
                    fp16_group_sum!($($d)+),
                    "vmovdqa64 zmmword ptr [{acc}], zmm0",
                    "vmovdqa64 zmmword ptr [{acc} + 64], zmm1",
                    "add {acc}, 128",
                    "add {offs}, {stride}",
                    "add {r}, {stride}",
                    "dec {count}",
                    "jnz 2b",
                    hp = in(reg) hp,
                    offs = inout(reg) offs => _,
                    r = inout(reg) r16 => _,
                    stride = in(reg) stride * 4,
                    count = inout(reg) count => _,
                    acc = inout(reg) acc => _,
                    first = in(reg) first as u32,
                    a = out(reg) _,
                    out("zmm0") _, out("zmm1") _, out("zmm2") _,
                    options(nostack),
                );
            }
        }

        /// # Safety
        /// As for the other group kernels, and for each patch `i`, `sb + 128·pidx[i]` must be 128 readable
        /// bytes and `out.add(i)` writable.
        #[cfg(target_arch = "x86_64")]
        #[allow(clippy::too_many_arguments)]
        #[inline(always)]
        unsafe fn $last(
            hp: *const u16,
            offs: *const u32,
            r16: *const u32,
            stride: usize,
            count: usize,
            acc: *const Acc16,
            first: bool,
            sb: *const u16,
            pidx: *const u32,
            out: *mut u16,
        ) {
            if count == 0 {
                return;
            }
            // SAFETY: the caller guarantees the features and that every address read or written is valid.
            unsafe {
                core::arch::asm!(
                    "mov {a:e}, 0x7fff7fff",
                    "vpbroadcastd zmm3, {a:e}",
                    "2:",
                    fp16_group_sum!($($d)+),
                    "mov {a:e}, dword ptr [{pidx}]",
                    "shl {a}, 7",
                    "vpandd zmm0, zmm0, zmm3",
                    "vpandd zmm1, zmm1, zmm3",
                    "vmulph zmm0, zmm0, zmmword ptr [{sb} + {a}]",
                    "vmulph zmm1, zmm1, zmmword ptr [{sb} + {a} + 64]",
                    "vmaxph zmm0, zmm0, zmm1",
                    "vextracti64x4 ymm1, zmm0, 1",
                    "vmaxph ymm0, ymm0, ymm1",
                    "vextracti128 xmm1, ymm0, 1",
                    "vmaxph xmm0, xmm0, xmm1",
                    "vpshufd xmm1, xmm0, 0x4e",
                    "vmaxph xmm0, xmm0, xmm1",
                    "vpshufd xmm1, xmm0, 0xb1",
                    "vmaxph xmm0, xmm0, xmm1",
                    "vpsrld xmm1, xmm0, 16",
                    "vmaxph xmm0, xmm0, xmm1",
                    "vpextrw word ptr [{out}], xmm0, 0",
                    "add {acc}, 128",
                    "add {pidx}, 4",
                    "add {out}, 2",
                    "add {offs}, {stride}",
                    "add {r}, {stride}",
                    "dec {count}",
                    "jnz 2b",
                    hp = in(reg) hp,
                    offs = inout(reg) offs => _,
                    r = inout(reg) r16 => _,
                    stride = in(reg) stride * 4,
                    count = inout(reg) count => _,
                    acc = inout(reg) acc => _,
                    first = in(reg) first as u32,
                    sb = in(reg) sb,
                    pidx = inout(reg) pidx => _,
                    out = inout(reg) out => _,
                    a = out(reg) _,
                    out("zmm0") _, out("zmm1") _, out("zmm2") _, out("zmm3") _,
                    options(nostack),
                );
            }
        }
    )+};
}

fp16_group_kernels! {
    fp16_rows1, fp16_rows1_last: "0";
    fp16_rows2, fp16_rows2_last: "0" "4";
    fp16_rows3, fp16_rows3_last: "0" "4" "8";
    fp16_rows4, fp16_rows4_last: "0" "4" "8" "12";
    fp16_rows5, fp16_rows5_last: "0" "4" "8" "12" "16";
    fp16_rows6, fp16_rows6_last: "0" "4" "8" "12" "16" "20";
    fp16_rows7, fp16_rows7_last: "0" "4" "8" "12" "16" "20" "24";
    fp16_rows8, fp16_rows8_last: "0" "4" "8" "12" "16" "20" "24" "28";
}

/// Runs the unrolled group kernel of `rows` rows (`1..=FP16_MAX_GROUP`); with `last = Some((sb, pidx, out))`
/// the reducing variant.
///
/// # Safety
/// As for the kernels.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn fp16_group(
    rows: usize,
    hp: *const u16,
    offs: *const u32,
    r16: *const u32,
    stride: usize,
    count: usize,
    acc: *mut Acc16,
    first: bool,
    last: Option<(*const u16, *const u32, *mut u16)>,
) {
    macro_rules! go {
        ($k:ident, $kl:ident) => {
            match last {
                // SAFETY: forwarded from the caller.
                None => unsafe { $k(hp, offs, r16, stride, count, acc, first) },
                // SAFETY: forwarded from the caller.
                Some((sb, pidx, out)) => unsafe {
                    $kl(hp, offs, r16, stride, count, acc, first, sb, pidx, out)
                },
            }
        };
    }
    match rows {
        1 => go!(fp16_rows1, fp16_rows1_last),
        2 => go!(fp16_rows2, fp16_rows2_last),
        3 => go!(fp16_rows3, fp16_rows3_last),
        4 => go!(fp16_rows4, fp16_rows4_last),
        5 => go!(fp16_rows5, fp16_rows5_last),
        6 => go!(fp16_rows6, fp16_rows6_last),
        7 => go!(fp16_rows7, fp16_rows7_last),
        8 => go!(fp16_rows8, fp16_rows8_last),
        _ => unreachable!("group of {rows} rows"),
    }
}

impl Pass<'_> {
    /// Phase 1 with AVX512-FP16 multiply-adds, blocked for the L1 cache: for each block of atoms, the rows of
    /// a group of positions `j` (all patterns; [`fp16_group_size`]) are used by every active patch before
    /// the next group, the patches' 64 partial sums are kept in half precision between groups
    /// ([`fp16_group`]), and the next block is prefetched into L2 a group at a time. The last group reduces
    /// each patch's sums to `a = max_l |ĉ_l|·s_l`, in half precision, with `s_l = √inv_l` rounded to half
    /// precision (`sinv16`). With `x_l = |ĉ_l|·√inv_l`, the roundings give `x_l ≤ (a + 2⁻²⁵)(1 + 2.01u)` and
    /// `max_l x_l ≥ (a − 2⁻²⁵)(1 − 2u)` (`u = 2⁻¹¹`; `√inv ≥ 2⁻¹⁴` by [`fp16_allowed`](crate::solve::patch_sparse::filter::fp16_allowed)), and the block's best
    /// true normalised correlation lies within `‖r‖·(rel + abs·s_max)` of `max_l x_l` ([`fp16_margins`]). A
    /// block with a value out of half-precision range (`s_max` near 65 504, or `a` infinite) gives no lower
    /// bound and is always recomputed.
    ///
    /// # Safety
    /// AVX512-FP16 and AVX512-BW must be available; every row `offs + BK` of the active patches lies inside
    /// its block; `h.r16`, `h.offs_act` and `h.rn` hold the active patches' data ([`half_residuals`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(crate) unsafe fn bounds_fp16(
        &self,
        h: &HalfInputs<'_>,
        acc16: &mut [Acc16],
        out16: &mut [u16],
        out32: &mut [f32],
        bup: &mut [f32],
        lb: &mut [f32],
    ) {
        use core::arch::x86_64::*;
        /// Patches per call of the group kernel (prefetches are issued between calls).
        const CHUNK: usize = 16;
        let n = self.n;
        let na = self.active.len();
        let patterns = self.bstride / (n * BK);
        let group = fp16_group_size(n, patterns);
        let (rel, abs) = fp16_margins(n, group);
        let rel = rel * (1.0 + 1e-6);
        let u = 2f32.powi(-11);
        let tiny = 2f32.powi(-25);
        let acc16 = &mut acc16[..na];
        let out16 = &mut out16[..na.next_multiple_of(16)];
        let out32 = &mut out32[..na.next_multiple_of(16)];
        assert!(h.r16.len() >= na * n && h.offs_act.len() >= na * n && h.rn.len() >= na);
        assert!(h.offs_act[..na * n]
            .iter()
            .all(|&o| o as usize + BK <= self.bstride));
        assert!(h.smax.len() >= self.nb * self.g && h.sinv16.len() >= self.nb * self.g * BK);
        assert!(self.active.iter().all(|&p| (p as usize) < self.g));
        let nchunks = na.div_ceil(CHUNK).max(1);
        for b in 0..self.nb {
            // SAFETY: b < nb, and half and sinv16 hold nb blocks (asserted above and by the caller).
            let (hp, sb) = unsafe {
                (
                    h.half.as_ptr().add(b * self.bstride),
                    h.sinv16.as_ptr().add(b * self.g * BK),
                )
            };
            let mut j0 = 0;
            while j0 < n {
                let rows = group.min(n - j0);
                let last = j0 + rows == n;
                // This group's rows of the next block, brought into L2 a few lines per chunk.
                let (lo, hi) = (j0 * patterns * BK, (j0 + rows) * patterns * BK);
                let nlines = (hi - lo).div_ceil(32);
                let per = nlines.div_ceil(nchunks);
                let mut line = 0;
                for c0 in (0..na).step_by(CHUNK) {
                    if b + 1 < self.nb {
                        for _ in 0..per.min(nlines - line) {
                            // SAFETY: the address lies inside block b + 1; prefetching never faults.
                            unsafe {
                                _mm_prefetch(
                                    hp.add(self.bstride + lo + 32 * line) as *const i8,
                                    _MM_HINT_T1,
                                )
                            };
                            line += 1;
                        }
                    }
                    if j0 + rows < n && j0 + rows + group >= n {
                        // The next group is the last: bring these patches' √inv towards the cache.
                        for &p in &self.active[c0..(c0 + CHUNK).min(na)] {
                            // SAFETY: p < g, so the address lies inside block b of sinv16.
                            unsafe {
                                let a = sb.add(p as usize * BK) as *const i8;
                                _mm_prefetch(a, _MM_HINT_T1);
                                _mm_prefetch(a.add(64), _MM_HINT_T1);
                            }
                        }
                    }
                    // SAFETY: patches c0..c0 + count are active, their offsets and residuals lie at
                    // c0·n + j0 + i·n (+ j < rows), each row they name lies inside block b (asserted above);
                    // acc16, out16 and active hold na values, and each active patch's sinv16 lies in block b.
                    unsafe {
                        fp16_group(
                            rows,
                            hp,
                            h.offs_act.as_ptr().add(c0 * n + j0),
                            h.r16.as_ptr().add(c0 * n + j0),
                            n,
                            CHUNK.min(na - c0),
                            acc16.as_mut_ptr().add(c0),
                            j0 == 0,
                            last.then(|| {
                                (sb, self.active.as_ptr().add(c0), out16.as_mut_ptr().add(c0))
                            }),
                        )
                    };
                }
                j0 += rows;
            }
            for (o, i) in out32.chunks_exact_mut(16).zip(out16.chunks_exact(16)) {
                // SAFETY: both chunks hold 16 values.
                unsafe {
                    _mm512_storeu_ps(
                        o.as_mut_ptr(),
                        _mm512_cvtph_ps(_mm256_loadu_si256(i.as_ptr() as *const __m256i)),
                    )
                };
            }
            let smax = &h.smax[b * self.g..(b + 1) * self.g];
            let bup = &mut bup[b * na..(b + 1) * na];
            // Sixteen patches at a time (the same bounds as the scalar loop below, which takes the rest;
            // either rounding of the margin is covered by the slack factors).
            let full = na / 16 * 16;
            let v = _mm512_set1_ps;
            for a0 in (0..full).step_by(16) {
                // SAFETY: a0 + 16 <= na, and out32, rn, active, lb and bup hold na values; every active
                // patch p < g indexes smax (asserted above).
                unsafe {
                    let a = _mm512_loadu_ps(out32.as_ptr().add(a0));
                    let idx = _mm512_loadu_si512(self.active.as_ptr().add(a0) as *const _);
                    let sm = _mm512_i32gather_ps::<4>(idx, smax.as_ptr());
                    let ok = _mm512_cmp_ps_mask::<_CMP_LE_OQ>(a, v(f32::MAX))
                        & _mm512_cmp_ps_mask::<_CMP_LE_OQ>(sm, v(6.0e4));
                    let marg = _mm512_fmadd_ps(v(abs), sm, v(rel));
                    let rn = _mm512_loadu_ps(h.rn.as_ptr().add(a0));
                    let up = _mm512_mul_ps(
                        _mm512_mul_ps(rn, v(1.0 + 1e-6)),
                        _mm512_fmadd_ps(_mm512_add_ps(a, v(tiny)), v(1.0 + 2.01 * u), marg),
                    );
                    let up2 = _mm512_mul_ps(_mm512_mul_ps(up, up), v(1.0 + 1e-5));
                    _mm512_storeu_ps(
                        bup.as_mut_ptr().add(a0),
                        _mm512_mask_blend_ps(ok, v(f32::INFINITY), up2),
                    );
                    let lo = _mm512_mul_ps(
                        _mm512_mul_ps(rn, v(1.0 - 1e-6)),
                        _mm512_fmsub_ps(_mm512_sub_ps(a, v(tiny)), v(1.0 - 2.0 * u), marg),
                    );
                    let pos = ok & _mm512_cmp_ps_mask::<_CMP_GT_OQ>(lo, _mm512_setzero_ps());
                    let lo2 = _mm512_mul_ps(_mm512_mul_ps(lo, lo), v(1.0 - 1e-4));
                    let old = _mm512_loadu_ps(lb.as_ptr().add(a0));
                    _mm512_storeu_ps(
                        lb.as_mut_ptr().add(a0),
                        _mm512_mask_max_ps(old, pos, old, lo2),
                    );
                }
            }
            for (ai, &p) in self.active.iter().enumerate().skip(full) {
                let a = out32[ai];
                let sm = smax[p as usize];
                if !a.is_finite() || sm > 6.0e4 {
                    bup[ai] = f32::INFINITY;
                    continue;
                }
                let marg = rel + abs * sm;
                let rn = h.rn[ai];
                let up = rn * (1.0 + 1e-6) * ((a + tiny) * (1.0 + 2.01 * u) + marg);
                bup[ai] = up * up * (1.0 + 1e-5);
                let lo = rn * (1.0 - 1e-6) * ((a - tiny) * (1.0 - 2.0 * u) - marg);
                if lo > 0.0 {
                    lb[ai] = lb[ai].max(lo * lo * (1.0 - 1e-4));
                }
            }
        }
    }
}
