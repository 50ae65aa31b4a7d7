//! The 8-bit filter of the later sweeps of the AVX2 and VNNI kernels: the table quantised to one byte per
//! value with one scale per row, the residual to 7 bits (AVX2) or 8 (VNNI) with that scale folded in, and
//! exact integer dot products (AVX2: `vpmaddubsw`, 32 products per instruction, then `vpmaddwd`; AVX512-VNNI:
//! `vpdpbusd`, 64 products summed in 32 bits), so that a row of a block is one cache line (half the bytes of
//! the bfloat16 table, which the first sweep still reads, as it also bounds the norms). The integer sums carry
//! no rounding at all; the two quantisations give a rigorous margin per patch ([`quantise_residuals`]), and
//! phase 2 recomputes the candidate blocks exactly, as for every filter.

use super::avx2::{later_bounds, store_bounds};
use super::{prefetch_norms, NextBlock, Pass};
use crate::solve::patch_sparse::filter::QUARTERS;
use crate::solve::patch_sparse::table::LineBuf;
use crate::solve::patch_sparse::{BK, MIN_COLUMN_NORM_SQ};
use core::arch::x86_64::*;
use rayon::prelude::*;

/// The largest magnitude of a quantised residual value for the AVX2 kernel: a pair of products of table
/// bytes (at most 255, the values offset by 128) with it stays within `i16` (`2·255·63 = 32 130`), so
/// `vpmaddubsw` never saturates.
pub(crate) const R_MAX_AVX2: i32 = 63;
/// The largest magnitude of a quantised residual value for the VNNI kernel, whose `vpdpbusd` sums the
/// products in 32 bits: the whole signed byte (less −128, so that the range is symmetric).
pub(crate) const R_MAX_VNNI: i32 = 127;

/// Largest table value the 8-bit table is built for (larger ones keep the bfloat16 filter).
const LIMIT: f32 = 1.0e18;
/// Smallest nonzero row maximum the 8-bit table is built for (its scale stays a normal f32 far from
/// underflow).
const TINY: f32 = 1.0e-18;

/// Positions per group of the kernel: four rows' bytes are interleaved into one 32-bit lane per atom.
pub(crate) const GROUP: usize = 4;

/// The table of a gathered problem in 8 bits: `bytes[b·bstride + row·64 + 32·h + slot(a)]` holds
/// `round(value/σ_row) + 128` for atom `32·h + a` of the block's row, with `σ_row` (`scale`) the row's
/// largest magnitude over all blocks divided by 127, and `slot` the order in which the kernel's two
/// interleaving steps leave the atoms in natural order ([`slot`]).
pub(crate) struct Q8Table {
    pub(crate) bytes: LineBuf<u8>,
    /// `σ` per row of a block (`j·P + pattern`).
    pub(crate) scale: Vec<f32>,
}

/// Where atom `a` (`0..32`) of a half row lies in the 32 bytes: after `vpunpck{l,h}bw` of two rows and
/// `vpunpck{l,h}wd` of two such pairs, the four 32-bit lanes of each 128-bit half of result `i` hold bytes
/// `4i..4i + 4` of that half of the rows.
pub(crate) fn slot(a: usize) -> usize {
    let (i, l) = (a / 8, a % 8);
    4 * i + l % 4 + 16 * (l / 4)
}

impl Q8Table {
    /// Quantises `table` (`nb` blocks of `rows` rows of `BK` values), or `None` when a value is not finite,
    /// above `1e18` in magnitude or a row's largest is below `1e-18` (then the bfloat16 filter runs every
    /// sweep).
    pub(crate) fn new(table: &[f32], rows: usize, nb: usize) -> Option<Q8Table> {
        let bstride = rows * BK;
        assert_eq!(table.len(), nb * bstride);
        let maxima = table
            .par_chunks(bstride)
            .map(|blk| {
                blk.chunks_exact(BK)
                    .map(|row| row.iter().fold(0f32, |a, &v| a.max(v.abs())))
                    .collect::<Vec<f32>>()
            })
            .reduce(
                || vec![0f32; rows],
                |a, b| a.iter().zip(&b).map(|(x, y)| x.max(*y)).collect(),
            );
        if table.iter().any(|v| !v.is_finite())
            || maxima.iter().any(|&m| m > LIMIT || (m > 0.0 && m < TINY))
        {
            return None;
        }
        // σ·127 ≥ the row's largest magnitude (rounded up past f32's rounding), so every value maps into
        // [−127, 127].
        let scale: Vec<f32> = maxima
            .iter()
            .map(|&m| (m as f64 / 127.0 * (1.0 + 1e-6)) as f32)
            .collect();
        let mut bytes = LineBuf::<u8>::zeroed(table.len());
        bytes
            .par_chunks_mut(BK)
            .zip(table.par_chunks(BK))
            .enumerate()
            .for_each(|(i, (dst, src))| {
                let sigma = scale[i % rows] as f64;
                for h in 0..2 {
                    for a in 0..32 {
                        let v = src[32 * h + a] as f64;
                        let q = if sigma > 0.0 {
                            (v / sigma).round().clamp(-127.0, 127.0)
                        } else {
                            0.0
                        };
                        dst[32 * h + slot(a)] = (q as i32 + 128) as u8;
                    }
                }
            });
        Some(Q8Table { bytes, scale })
    }
}

/// What the 8-bit kernel needs of one active patch: the quantised residual's offset correction
/// (`128·Σr̂`), its scale `Δ`, and the margins of the correlations, `|c − c̃| ≤ abs + rel·√q`.
#[derive(Clone, Copy, Default)]
pub(crate) struct Q8Patch {
    pub(crate) corr: i32,
    pub(crate) delta: f32,
    pub(crate) abs: f32,
    pub(crate) rel: f32,
}

/// Quantises the residuals of the active patches for the 8-bit kernels: per patch, `v_j = r_j·σ_j` (the
/// scale of row `j`), `Δ ≥ max|v_j|/R` and `r̂_j = round(v_j/Δ)` (`R = r_max`, [`R_MAX_AVX2`] or
/// [`R_MAX_VNNI`]), packed four to a word (`rq`,
/// `[active][group]`, rows past `n` zero), the row offsets padded to whole groups (`offs8`,
/// `[active][group·4]`), with [`Q8Patch`]. Returns `false` when a patch's numbers leave the range the
/// margins are argued for (then the sweep keeps the bfloat16 filter).
///
/// The margins. The kernel computes `X = Σ r̂_j q_j` exactly in integers (`q_j` the table's bytes less 128),
/// then `c̃ = fl(Δ·X)`. With `a_j` the f32 table's values (`|a_j − σ_j q_j| ≤ σ_j/2`, [`Q8Table::new`]) and
/// `e_j = v_j − Δ r̂_j` (computed exactly), `c − Δ·X = Σ r_j (a_j − σ_j q_j) + Σ e_j q_j`, and writing
/// `q_j = a_j/σ_j + t_j` (`|t_j| ≤ ½`; rows with `σ_j = 0` are zero and drop out),
/// `|c − Δ·X| ≤ ½Σ|r_j|σ_j + ‖(e_j/σ_j)‖·√q + ½Σ|e_j|` (Cauchy–Schwarz, `√q` the column's norm). The final
/// rounding adds `2⁻²⁴·|Δ·X| ≤ 2⁻²⁴·RΔ·Σ|q_j| ≤ f·Δ·(√q·√(Σσ_j⁻²) + n/2)` with `f = 1.07·2⁻²⁴·R`, and the
/// f32 kernel's own sum differs from `c` by at most `2nε·‖r‖·√q`. So `|c_f32 − c̃| ≤ abs + rel·√q` with
/// `abs = 0.5001·Σ|r_j|σ_j + 0.50005·Σ|e_j| + ½f·Δ·n` and
/// `rel = 1.0001·‖e/σ‖ + f·Δ·√(Σσ_j⁻²) + 2nε·‖r‖`, both rounded up by `1 + 10⁻⁶ + 2nε` (which also covers
/// `√q` against the norm the f32 kernel computes). The f64 arithmetic of these sums is exact or within
/// `2⁻⁵⁰` relative, far inside the factors.
#[allow(clippy::too_many_arguments)]
pub(crate) fn quantise_residuals(
    active: &[u32],
    n: usize,
    r: &[f32],
    offs: &[u32],
    scale: &[f32],
    rn: &[f32],
    r_max: i32,
    rq: &mut [u32],
    offs8: &mut [u32],
    meta: &mut [Q8Patch],
) -> bool {
    assert!((1..=127).contains(&r_max));
    let r_max = r_max as f64;
    let groups = n.div_ceil(GROUP);
    for (ai, &p) in active.iter().enumerate() {
        let p = p as usize;
        let (r, offs) = (&r[p * n..(p + 1) * n], &offs[p * n..(p + 1) * n]);
        let mut vmax = 0f64;
        let (mut l1, mut inv_sq) = (0f64, 0f64);
        for (&rj, &o) in r.iter().zip(offs) {
            let sigma = scale[o as usize / BK] as f64;
            let v = rj as f64 * sigma;
            vmax = vmax.max(v.abs());
            l1 += v.abs();
            if sigma > 0.0 {
                inv_sq += 1.0 / (sigma * sigma);
            }
        }
        let delta = if vmax > 0.0 {
            let d = vmax / r_max;
            let mut d32 = d as f32;
            if (d32 as f64) < d {
                d32 = f32::from_bits(d32.to_bits() + 1);
            }
            d32
        } else {
            1.0
        };
        if !(delta.is_finite() && delta.is_normal()) {
            return false;
        }
        let dd = delta as f64;
        let inv_dd = 1.0 / dd;
        let mut sum = 0i32;
        let words = &mut rq[ai * groups..(ai + 1) * groups];
        words.fill(0);
        // Rows past n repeat the last one (with a zero residual).
        let padded = &mut offs8[ai * groups * GROUP..(ai + 1) * groups * GROUP];
        padded[..n].copy_from_slice(offs);
        let last = offs[n - 1];
        padded[n..].fill(last);
        // The residual's rounding errors e_j = v_j − Δ·r̂_j: Σ|e_j| and Σ(e_j/σ_j)².
        let (mut e1, mut e_sq) = (0f64, 0f64);
        for (j, (&rj, &o)) in r.iter().zip(offs).enumerate() {
            let sigma = scale[o as usize / BK] as f64;
            let v = rj as f64 * sigma;
            // Nearest integer (any integer within reach is valid: the margins use the actual errors).
            const SHIFT: f64 = 6755399441055744.0; // 1.5·2⁵²
            let q = ((v * inv_dd + SHIFT) - SHIFT).clamp(-r_max, r_max) as i32;
            sum += q;
            words[j / GROUP] |= ((q as i8 as u8) as u32) << (8 * (j % GROUP));
            let e = (v - dd * q as f64).abs();
            e1 += e;
            if sigma > 0.0 {
                e_sq += (e / sigma) * (e / sigma);
            }
        }
        let eps = 2f64.powi(-24);
        // Table: ½Σ|r_j|σ_j. Residual: Σ e_j q_j with q_j = a_j/σ_j + t_j, |t_j| ≤ ½, is at most
        // √q·‖e/σ‖ + ½Σ|e_j|. Final rounding of c̃: 2⁻²⁴·RΔ·Σ|q_j| ≤ f·Δ·(√q·√Σσ⁻² + n/2). The f32
        // kernel's own sum: 2nε·‖r‖·√q.
        let fin = 1.07 * eps * r_max;
        let abs = 0.5001 * l1 + 1.0001 * 0.5 * e1 + fin * dd * n as f64 * 0.5;
        let rel =
            1.0001 * e_sq.sqrt() + fin * dd * inv_sq.sqrt() + 2.0 * n as f64 * eps * rn[ai] as f64;
        let up = |x: f64| (x * (1.0 + 1e-6 + 2.0 * n as f64 * eps)) as f32;
        let (abs, rel) = (up(abs), up(rel));
        // Every bound the kernel squares stays finite: |c̃| ≤ 127·n·max|v| (plus the margins), and
        // `s ≤ 2/√MIN_COLUMN_NORM_SQ` bounds every `1/√q` estimate of a visible atom.
        let smax = 2.0 / (MIN_COLUMN_NORM_SQ as f64).sqrt();
        let top = (vmax * 127.0 * n as f64 + abs as f64) * smax + rel as f64;
        if !(abs.is_finite() && rel.is_finite() && top * top < 1e36) {
            return false;
        }
        meta[ai] = Q8Patch {
            corr: 128 * sum,
            delta,
            abs,
            rel,
        };
    }
    true
}

/// The 8-bit inputs of a later sweep: the table's bytes ([`Q8Table`]), and per active patch the quantised
/// residual words, padded row offsets and margins ([`quantise_residuals`]).
#[derive(Clone, Copy)]
pub(crate) struct Q8Inputs<'a> {
    pub(crate) q8: &'a [u8],
    pub(crate) rq: &'a [u32],
    pub(crate) offs8: &'a [u32],
    pub(crate) meta: &'a [Q8Patch],
}

impl Pass<'_> {
    /// Checks that the 8-bit kernels' buffers hold what they read and write (and `0 < n ≤ 1000`, so that
    /// `|X| < 2²⁴` is exact in f32); returns the groups of rows per patch and the active patches (at least 1).
    fn check_q8(&self, q: Q8Inputs<'_>, sinvn: &[f32], kap: &[f32], bup: &[f32]) -> (usize, usize) {
        const { assert!(BK == 64) };
        let n = self.n;
        let groups = n.div_ceil(GROUP);
        let nact = self.active.len().max(1);
        assert!(
            q.q8.len() >= self.nb * self.bstride
                && sinvn.len() >= self.nb * self.g * BK
                && kap.len() >= self.nb * self.g * QUARTERS
                && bup.len() >= self.nb * nact * QUARTERS
                && q.rq.len() >= self.active.len() * groups
                && q.offs8.len() >= self.active.len() * groups * GROUP
                && q.meta.len() >= self.active.len()
                && n > 0
                && n <= 1000
        );
        (groups, nact)
    }

    /// The walk of the 8-bit kernels over (block, active patch): per block `b`, its bytes (the next block
    /// streamed towards the cache meanwhile, a share per patch); per active patch `ai` (patch `p`), its
    /// norms prefetched two patches ahead, and `f(b, ai, p, block, words, offs, next_offs)` with the
    /// patch's quantised residual words, its padded row offsets and the next patch's (its own for the
    /// last), which the kernel prefetches a patch ahead.
    #[inline(always)]
    fn q8_pairs(
        &self,
        q: Q8Inputs<'_>,
        sinvn: &[f32],
        (groups, nact): (usize, usize),
        mut f: impl FnMut(usize, usize, usize, &[u8], &[u32], &[u32], &[u32]),
    ) {
        let span = groups * GROUP;
        for b in 0..self.nb {
            let (qslice, mut stream) = NextBlock::new(q.q8, b, self.nb, self.bstride, nact);
            for (ai, &p) in self.active.iter().enumerate() {
                prefetch_norms(sinvn, b, self.g, self.active, ai);
                stream.step();
                let offs = &q.offs8[ai * span..(ai + 1) * span];
                let next_offs = if ai + 1 < self.active.len() {
                    &q.offs8[(ai + 1) * span..(ai + 2) * span]
                } else {
                    offs
                };
                let words = &q.rq[ai * groups..(ai + 1) * groups];
                f(b, ai, p as usize, qslice, words, offs, next_offs);
            }
        }
    }
}

impl Pass<'_> {
    /// Phase 1 of the 8-bit filter (later sweeps of the AVX2 kernel): per block and active patch, the
    /// correlations `c̃` in integers from [`Q8Table`] and the residuals [`quantise_residuals`] wrote, and
    /// from them the block's upper bound and the sweep's lower bound as the bfloat16 filter draws them
    /// ([`Pass::bounds_bf16_avx2`]), with this patch's margins.
    ///
    /// # Safety
    /// AVX2 and FMA must be available; every row `offs + BK` of the active patches lies inside its block,
    /// `q8` holds `nb` blocks of `bstride` bytes, `rq` / `offs8` / `meta` the active patches' quantised
    /// residuals, padded offsets and margins ([`quantise_residuals`]), and
    /// `sinvn` / `kap` `nb·g·BK` / `nb·g·4` values (filled by a first sweep), `n ≤ 1000` (so that `|X| < 2²⁴` is
    /// exact in f32).
    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn bounds_i8_avx2(
        &self,
        q: Q8Inputs<'_>,
        sinvn: &[f32],
        kap: &[f32],
        bup: &mut [f32],
        lb: &mut [f32],
    ) {
        let meta = q.meta;
        let (groups, nact) = self.check_q8(q, sinvn, kap, bup);
        let ones = _mm256_set1_epi16(1);
        self.q8_pairs(
            q,
            sinvn,
            (groups, nact),
            |b, ai, p, qslice, words, offs, next_offs| {
                let qp = qslice.as_ptr();
                // SAFETY: every offset + BK is within the block (the caller's contract).
                let half_row = |o: u32, h: usize| unsafe {
                    _mm256_loadu_si256(qp.add(o as usize + 32 * h) as *const __m256i)
                };
                // Each lane starts at −128·Σr̂ (the table's offset), so that it ends at X = Σ r̂_j q_j.
                let mut acc = [_mm256_set1_epi32(-meta[ai].corr); 8];
                for ((&word, o), on) in words
                    .iter()
                    .zip(offs.chunks_exact(GROUP))
                    .zip(next_offs.chunks_exact(GROUP))
                {
                    let (o0, o1, o2, o3) = (o[0], o[1], o[2], o[3]);
                    // The next patch's rows (one cache line each), a patch ahead.
                    for &x in on {
                        // SAFETY: x + BK is within the block; prefetching never faults.
                        unsafe { _mm_prefetch(qp.add(x as usize) as *const i8, _MM_HINT_T0) };
                    }
                    let rr = _mm256_set1_epi32(word as i32);
                    for h in 0..2 {
                        let (a, bb, c, d) = (
                            half_row(o0, h),
                            half_row(o1, h),
                            half_row(o2, h),
                            half_row(o3, h),
                        );
                        let ab_lo = _mm256_unpacklo_epi8(a, bb);
                        let ab_hi = _mm256_unpackhi_epi8(a, bb);
                        let cd_lo = _mm256_unpacklo_epi8(c, d);
                        let cd_hi = _mm256_unpackhi_epi8(c, d);
                        let x = [
                            _mm256_unpacklo_epi16(ab_lo, cd_lo),
                            _mm256_unpackhi_epi16(ab_lo, cd_lo),
                            _mm256_unpacklo_epi16(ab_hi, cd_hi),
                            _mm256_unpackhi_epi16(ab_hi, cd_hi),
                        ];
                        for (i, &xi) in x.iter().enumerate() {
                            let pairs = _mm256_maddubs_epi16(xi, rr);
                            acc[4 * h + i] =
                                _mm256_add_epi32(acc[4 * h + i], _mm256_madd_epi16(pairs, ones));
                        }
                    }
                }
                let m = meta[ai];
                let delta = _mm256_set1_ps(m.delta);
                let marg_abs = _mm256_set1_ps(m.abs);
                let marg_rel = _mm256_set1_ps(m.rel);
                let kbase = (b * self.g + p) * QUARTERS;
                let inv_base = (b * self.g + p) * BK;
                let zf = _mm256_setzero_ps();
                let mut upq = [zf; QUARTERS];
                let mut loq = [zf; QUARTERS];
                // c̃ = Δ·X, exact X converted to f32 (|X| < 2²⁴), then one rounding.
                let c = acc.map(|x| _mm256_mul_ps(_mm256_cvtepi32_ps(x), delta));
                // SAFETY: AVX2 and FMA are enabled on this function.
                unsafe {
                    later_bounds(
                        &c,
                        &sinvn[inv_base..inv_base + BK],
                        &kap[kbase..kbase + QUARTERS],
                        (marg_abs, marg_rel),
                        (&mut upq, &mut loq),
                    )
                };
                // SAFETY: AVX is enabled on this function.
                unsafe {
                    store_bounds(
                        &upq,
                        &loq,
                        &mut bup[(b * nact + ai) * QUARTERS..],
                        &mut lb[ai],
                    )
                };
            },
        );
    }

    /// [`Pass::bounds_i8_avx2`] with AVX512-VNNI: from the same quantised residual, the same integer sums `X`
    /// and bitwise the same bounds, four rows of 64 atoms interleaved in 512-bit registers and summed by
    /// `vpdpbusd` (64 products per instruction, in 32 bits, so the residual may use the whole signed byte,
    /// [`R_MAX_VNNI`], where the AVX2 kernel's 16-bit pairs allow [`R_MAX_AVX2`]).
    ///
    /// The bytes are those of [`Q8Table`]: interleaving whole 64-byte rows, each 128-bit lane `k` of result
    /// `i` holds the atoms AVX2 result `i` of half `k / 2` holds, so the low 256 bits of result `i` are the
    /// AVX2 kernel's `acc[i]` (atoms `8i..8i + 8`) and the high ones its `acc[4 + i]`.
    ///
    /// # Safety
    /// AVX-512F, AVX512-BW, AVX512-VNNI, AVX2 and FMA must be available; otherwise as
    /// [`Pass::bounds_i8_avx2`].
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni,avx2,fma")]
    pub(crate) unsafe fn bounds_i8_vnni(
        &self,
        q: Q8Inputs<'_>,
        sinvn: &[f32],
        kap: &[f32],
        bup: &mut [f32],
        lb: &mut [f32],
    ) {
        let meta = q.meta;
        let (groups, nact) = self.check_q8(q, sinvn, kap, bup);
        self.q8_pairs(
            q,
            sinvn,
            (groups, nact),
            |b, ai, p, qslice, words, offs, next_offs| {
                let qp = qslice.as_ptr();
                // SAFETY: every offset + BK is within the block (the caller's contract).
                let row = |o: u32| unsafe { _mm512_loadu_si512(qp.add(o as usize) as *const _) };
                // One group of four rows into `acc`, and the next patch's rows of that group (one cache
                // line each) prefetched, a patch ahead.
                let group = |acc: &mut [__m512i; 4], gi: usize| {
                    for &x in &next_offs[gi * GROUP..(gi + 1) * GROUP] {
                        // SAFETY: x + BK is within the block; prefetching never faults.
                        unsafe { _mm_prefetch(qp.add(x as usize) as *const i8, _MM_HINT_T0) };
                    }
                    let o = &offs[gi * GROUP..(gi + 1) * GROUP];
                    let rr = _mm512_set1_epi32(words[gi] as i32);
                    let (a, bb, c, d) = (row(o[0]), row(o[1]), row(o[2]), row(o[3]));
                    let ab_lo = _mm512_unpacklo_epi8(a, bb);
                    let ab_hi = _mm512_unpackhi_epi8(a, bb);
                    let cd_lo = _mm512_unpacklo_epi8(c, d);
                    let cd_hi = _mm512_unpackhi_epi8(c, d);
                    acc[0] = _mm512_dpbusd_epi32(acc[0], _mm512_unpacklo_epi16(ab_lo, cd_lo), rr);
                    acc[1] = _mm512_dpbusd_epi32(acc[1], _mm512_unpackhi_epi16(ab_lo, cd_lo), rr);
                    acc[2] = _mm512_dpbusd_epi32(acc[2], _mm512_unpacklo_epi16(ab_hi, cd_hi), rr);
                    acc[3] = _mm512_dpbusd_epi32(acc[3], _mm512_unpackhi_epi16(ab_hi, cd_hi), rr);
                };
                // Two sets of sums, even and odd groups, so that twice as many `vpdpbusd` are in flight
                // (the integer sums are exact: X does not depend on how they are split). The first starts
                // at −128·Σr̂ (the table's offset), so that the total is X = Σ r̂_j q_j.
                let mut acc = [_mm512_set1_epi32(-meta[ai].corr); 4];
                let mut acc2 = [_mm512_setzero_si512(); 4];
                for gi in (0..groups - 1).step_by(2) {
                    group(&mut acc, gi);
                    group(&mut acc2, gi + 1);
                }
                if groups % 2 == 1 {
                    group(&mut acc, groups - 1);
                }
                let acc: [__m512i; 4] = core::array::from_fn(|i| _mm512_add_epi32(acc[i], acc2[i]));
                let m = meta[ai];
                let kbase = (b * self.g + p) * QUARTERS;
                let inv_base = (b * self.g + p) * BK;
                // SAFETY: the features are enabled on this function.
                unsafe {
                    bounds_512(
                        &acc,
                        m,
                        &sinvn[inv_base..inv_base + BK],
                        &kap[kbase..kbase + QUARTERS],
                        &mut bup[(b * nact + ai) * QUARTERS..],
                        &mut lb[ai],
                    )
                };
            },
        );
    }
}

/// The bounds of one (block, patch) from the VNNI kernel's four sums (result `i`: atoms `8i..8i + 8`, then
/// `32 + 8i..40 + 8i`): bitwise those [`later_bounds`] and [`store_bounds`] draw from the same `X`, lane by
/// lane the same operations in 512-bit registers, and the maxima (exact in any order) taken by shuffles.
///
/// # Safety
/// AVX-512F and FMA must be available.
#[target_feature(enable = "avx512f,avx2,fma")]
#[inline]
unsafe fn bounds_512(
    acc: &[__m512i; 4],
    m: Q8Patch,
    sinvn: &[f32],
    kap: &[f32],
    bup: &mut [f32],
    lb: &mut f32,
) {
    assert!(sinvn.len() >= BK && kap.len() >= QUARTERS && bup.len() >= QUARTERS);
    // SAFETY: the features are enabled on this function; the slices hold what is read (asserted).
    unsafe {
        let sp = sinvn.as_ptr();
        // √invn of result i: lanes 8i..8i + 8 of the block, then 32 + 8i..40 + 8i.
        let sinv = |i: usize| {
            _mm512_castpd_ps(_mm512_insertf64x4::<1>(
                _mm512_castpd256_pd512(_mm256_loadu_pd(sp.add(8 * i) as *const f64)),
                _mm256_loadu_pd(sp.add(32 + 8 * i) as *const f64),
            ))
        };
        // κ of result i's two halves: quarters i / 2 and 2 + i / 2.
        let k4 = _mm512_castps128_ps512(_mm_loadu_ps(kap.as_ptr()));
        let ka = _mm512_permutexvar_ps(
            _mm512_setr_epi32(0, 0, 0, 0, 0, 0, 0, 0, 2, 2, 2, 2, 2, 2, 2, 2),
            k4,
        );
        let kb = _mm512_permutexvar_ps(
            _mm512_setr_epi32(1, 1, 1, 1, 1, 1, 1, 1, 3, 3, 3, 3, 3, 3, 3, 3),
            k4,
        );
        let delta = _mm512_set1_ps(m.delta);
        let (marg_abs, marg_rel) = (_mm512_set1_ps(m.abs), _mm512_set1_ps(m.rel));
        let lane = |i: usize, kv: __m512| {
            let c = _mm512_mul_ps(_mm512_cvtepi32_ps(acc[i]), delta);
            let aabs = _mm512_abs_ps(c);
            let s = sinv(i);
            let marg = _mm512_fmadd_ps(marg_abs, s, marg_rel);
            let up = _mm512_fmadd_ps(aabs, s, marg);
            let lo = _mm512_fmsub_ps(aabs, _mm512_mul_ps(s, kv), marg);
            (up, lo)
        };
        let (u0, l0) = lane(0, ka);
        let (u1, l1) = lane(1, ka);
        let (u2, l2) = lane(2, kb);
        let (u3, l3) = lane(3, kb);
        // 128-bit lanes of ua: quarter 0, 0, 2, 2; of ub: 1, 1, 3, 3.
        let (ua, ub) = (_mm512_max_ps(u0, u1), _mm512_max_ps(u2, u3));
        // [q0, q2, q1, q3] twice over, then each 128-bit lane's maximum in its first value.
        let w = _mm512_max_ps(
            _mm512_shuffle_f32x4::<0b10_00_10_00>(ua, ub),
            _mm512_shuffle_f32x4::<0b11_01_11_01>(ua, ub),
        );
        let w = _mm512_max_ps(w, _mm512_permute_ps::<0b01_00_11_10>(w));
        let w = _mm512_max_ps(w, _mm512_permute_ps::<0b10_11_00_01>(w));
        let up = _mm512_castps512_ps128(_mm512_permutexvar_ps(
            _mm512_setr_epi32(0, 8, 4, 12, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
            w,
        ));
        let sq = _mm_mul_ps(_mm_mul_ps(up, up), _mm_set1_ps(1.0 + 1e-5));
        _mm_storeu_ps(bup.as_mut_ptr(), sq);
        let lov = _mm512_max_ps(_mm512_max_ps(l0, l1), _mm512_max_ps(l2, l3));
        let lo = _mm512_reduce_max_ps(_mm512_max_ps(lov, _mm512_setzero_ps()));
        *lb = lb.max(lo * lo * (1.0 - 1e-4));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::Kernel;
    use crate::solve::patch_sparse::kernels::block_correlations;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// One patch's problem: a table of `nb` blocks of `rows` rows, the patch's row offsets and residual.
    struct Setup {
        table: Vec<f32>,
        rows: usize,
        nb: usize,
        offs: Vec<u32>,
        r: Vec<f32>,
    }

    /// `nb` blocks of `rows` rows, each row's values uniform within its own scale (`scale(row)`), and a
    /// patch of `n` rows drawn at random (repeats allowed) with residual values `resid(j)`.
    fn setup(
        rng: &mut ChaCha8Rng,
        n: usize,
        rows: usize,
        nb: usize,
        scale: impl Fn(&mut ChaCha8Rng, usize) -> f32,
        resid: impl Fn(&mut ChaCha8Rng, usize) -> f32,
    ) -> Setup {
        let scales: Vec<f32> = (0..rows).map(|i| scale(rng, i)).collect();
        let table: Vec<f32> = (0..nb * rows * BK)
            .map(|i| scales[(i / BK) % rows] * rng.random_range(-1.0f32..1.0))
            .collect();
        let offs: Vec<u32> = (0..n)
            .map(|_| (rng.random_range(0..rows) * BK) as u32)
            .collect();
        let r: Vec<f32> = (0..n).map(|j| resid(rng, j)).collect();
        Setup {
            table,
            rows,
            nb,
            offs,
            r,
        }
    }

    /// `c̃` of one block's 64 atoms as the kernel defines it, in scalar arithmetic: the exact integer sum
    /// `X = Σ r̂_j q_j` (bytes read back through [`slot`]), then `fl(Δ·X)`.
    fn reference(
        q8: &Q8Table,
        bstride: usize,
        b: usize,
        n: usize,
        words: &[u32],
        offs: &[u32],
        delta: f32,
    ) -> [f32; BK] {
        let mut c = [0f32; BK];
        for (k, ck) in c.iter_mut().enumerate() {
            let (h, a) = (k / 32, k % 32);
            let mut x = 0i64;
            for j in 0..n {
                let rj = (words[j / GROUP] >> (8 * (j % GROUP))) as u8 as i8 as i64;
                let byte = q8.bytes[b * bstride + offs[j] as usize + 32 * h + slot(a)] as i64;
                x += rj * (byte - 128);
            }
            *ck = (x as f32) * delta;
        }
        c
    }

    /// Quantises `s`'s residual as one active patch (values within `±r_max`): the words, padded offsets and
    /// margins.
    fn quantise(s: &Setup, q8: &Q8Table, r_max: i32) -> (Vec<u32>, Vec<u32>, Q8Patch) {
        let n = s.r.len();
        let groups = n.div_ceil(GROUP);
        let rn =
            s.r.iter()
                .map(|&v| (v as f64) * (v as f64))
                .sum::<f64>()
                .sqrt() as f32;
        let (mut rq, mut offs8, mut meta) = (
            vec![0; groups],
            vec![0; groups * GROUP],
            [Q8Patch::default()],
        );
        assert!(quantise_residuals(
            &[0],
            n,
            &s.r,
            &s.offs,
            &q8.scale,
            &[rn],
            r_max,
            &mut rq,
            &mut offs8,
            &mut meta
        ));
        (rq, offs8, meta[0])
    }

    /// The slot order takes each of the 32 bytes of a half row once, and the first eight atoms to the
    /// first lanes of both 128-bit halves.
    #[test]
    fn slots_are_a_permutation() {
        let mut seen = [false; 32];
        for a in 0..32 {
            assert!(!seen[slot(a)]);
            seen[slot(a)] = true;
        }
        assert_eq!(
            (0..8).map(slot).collect::<Vec<_>>(),
            [0, 1, 2, 3, 16, 17, 18, 19]
        );
    }

    /// The table's bytes are `round(v/σ) + 128` within `[1, 255]`, each value within `σ/2` of `σ·q`, zero
    /// rows are 128 with `σ = 0`, and a value that is not finite, too large or too small refuses the table.
    #[test]
    fn the_table_rounds_within_half_a_step_and_refuses_what_it_cannot_hold() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (rows, nb) = (7, 3);
        let s = setup(
            &mut rng,
            4,
            rows,
            nb,
            |rng, i| {
                if i == 3 {
                    0.0
                } else {
                    10f32.powf(rng.random_range(-6.0..6.0))
                }
            },
            |_, _| 1.0,
        );
        let q8 = Q8Table::new(&s.table, rows, nb).unwrap();
        assert_eq!(q8.scale[3], 0.0);
        for (i, &v) in s.table.iter().enumerate() {
            let (row, lane) = ((i / BK) % rows, i % BK);
            let at = i / BK * BK + 32 * (lane / 32) + slot(lane % 32);
            let byte = q8.bytes[at];
            assert!(byte >= 1, "value {i}");
            let q = byte as f64 - 128.0;
            let sigma = q8.scale[row] as f64;
            assert!(
                (v as f64 - sigma * q).abs() <= sigma * 0.5 * (1.0 + 1e-9),
                "value {i}: {v} vs {sigma}·{q}"
            );
        }
        for bad in [f32::NAN, f32::INFINITY, -1e19, 1e-20] {
            let mut t = s.table.clone();
            if bad == 1e-20 {
                // A row whose largest magnitude, over every block, is tiny.
                for b in 0..nb {
                    t[(b * rows + 1) * BK..(b * rows + 2) * BK].fill(bad);
                }
            } else {
                t[5 * BK + 7] = bad;
            }
            assert!(Q8Table::new(&t, rows, nb).is_none(), "{bad}");
        }
        assert!(Q8Table::new(&s.table, rows, nb).is_some());
    }

    /// The 8-bit kernels (AVX2, and VNNI where the processor has it) compute exactly the reference `c̃` (so
    /// the bytes' order, the offset correction and the integer sums are right) and draw their bounds from
    /// it: with zero margins, each quarter's upper bound is bitwise `max (|c̃|·s)²·(1 + 10⁻⁵)` over its
    /// lanes, and the lower bound the same with `κ·s` and `1 − 10⁻⁴`; patches of 9 to 50 rows (whole groups
    /// of four and not), several blocks, residuals quantised to each kernel's range.
    #[test]
    fn the_kernels_sum_as_the_reference() {
        // (Fails where CODEDCAM_TEST_KERNELS asks for a kernel this processor lacks.)
        let under_test = crate::solve::patch_sparse::tests::kernels_under_test();
        let kernels: Vec<Kernel> = [Kernel::Avx2, Kernel::Vnni]
            .into_iter()
            .filter(|k| under_test.contains(k))
            .collect();
        if kernels.is_empty() {
            println!("no AVX2 + FMA on this machine: the 8-bit filter is not used here");
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for (round, n) in [9usize, 25, 49, 50, 13]
            .into_iter()
            .cycle()
            .take(40)
            .enumerate()
        {
            let (rows, nb) = (60, 3);
            let s = setup(
                &mut rng,
                n,
                rows,
                nb,
                |rng, _| rng.random_range(0.1..3.0),
                |rng, _| rng.random_range(-5.0..5.0),
            );
            let q8 = Q8Table::new(&s.table, rows, nb).unwrap();
            let bstride = rows * BK;
            let sinvn: Vec<f32> = (0..nb * BK)
                .map(|_| rng.random_range(0.5f32..2.0))
                .collect();
            // A different κ per quarter (so that a quarter taking another's κ shows).
            let kap: Vec<f32> = (0..nb * QUARTERS)
                .map(|i| [1.0, 0.75, 0.875, 0.5][(i + round) % 4])
                .collect();
            let pass = Pass {
                g: 1,
                blocks: &s.table,
                bstride,
                nb,
                n,
                cap: 1,
                offs: &s.offs,
                r: &s.r,
                sel: &[0],
                nsel: &[0],
                active: &[0],
            };
            for &kernel in &kernels {
                let r_max = if kernel == Kernel::Vnni {
                    R_MAX_VNNI
                } else {
                    R_MAX_AVX2
                };
                let (rq, offs8, mut meta) = quantise(&s, &q8, r_max);
                assert!(
                    rq.iter()
                        .flat_map(|w| w.to_le_bytes())
                        .any(|b| (b as i8).abs() as i32 == r_max),
                    "the largest residual value maps to ±{r_max}"
                );
                meta.abs = 0.0;
                meta.rel = 0.0;
                let mut bup = vec![0f32; nb * QUARTERS];
                let mut lb = [0f32];
                let q = Q8Inputs {
                    q8: &q8.bytes,
                    rq: &rq,
                    offs8: &offs8,
                    meta: &[meta],
                };
                // SAFETY: each kernel's features were detected (kernels_under_test lists only supported
                // kernels); every offset lies inside its block.
                unsafe {
                    if kernel == Kernel::Vnni {
                        pass.bounds_i8_vnni(q, &sinvn, &kap, &mut bup, &mut lb)
                    } else {
                        pass.bounds_i8_avx2(q, &sinvn, &kap, &mut bup, &mut lb)
                    }
                };
                let mut lo_max = 0f32;
                for b in 0..nb {
                    let c = reference(&q8, bstride, b, n, &rq, &s.offs, meta.delta);
                    for qt in 0..QUARTERS {
                        let lanes = qt * 16..qt * 16 + 16;
                        let up = lanes
                            .clone()
                            .map(|l| c[l].abs() * sinvn[b * BK + l])
                            .fold(0f32, f32::max);
                        assert_eq!(
                            bup[b * QUARTERS + qt],
                            up * up * (1.0 + 1e-5),
                            "{kernel}: n {n}, block {b}, quarter {qt}"
                        );
                        let kappa = kap[b * QUARTERS + qt];
                        for l in lanes {
                            lo_max = lo_max.max(c[l].abs() * (sinvn[b * BK + l] * kappa));
                        }
                    }
                }
                assert_eq!(lb[0], lo_max * lo_max * (1.0 - 1e-4), "{kernel}: n {n}");
            }
        }
    }

    /// The margins hold for the AVX2 kernel's residual range.
    #[test]
    fn the_margins_bound_the_f32_correlations() {
        margins_hold(R_MAX_AVX2);
    }

    /// The margins hold for the VNNI kernel's residual range.
    #[test]
    fn the_margins_bound_the_f32_correlations_vnni() {
        margins_hold(R_MAX_VNNI);
    }

    /// The margins hold (residual values within `±r_max`): for every atom, the f32 correlation the exact kernel computes lies within
    /// `abs + rel·√q` of `c̃`, over rows whose scales span twelve decades within one patch, zero rows,
    /// residuals spanning decades with exact zeros and values on the rounding midpoints, and patch sizes
    /// that do not fill whole groups. On ordinary rows (scales alike, Gaussian-like residuals) the margin stays
    /// below 5 % of `‖r‖·√q`, so the filter keeps its power.
    fn margins_hold(r_max: i32) {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let mut worst = 0f64;
        for round in 0..300 {
            let n = [9usize, 25, 49, 50, 13][round % 5];
            let wild = round % 3 != 0;
            let s = setup(
                &mut rng,
                n,
                40,
                2,
                |rng, i| {
                    if wild {
                        if i % 11 == 0 {
                            0.0
                        } else {
                            10f32.powf(rng.random_range(-6.0..6.0))
                        }
                    } else {
                        rng.random_range(0.8..1.2)
                    }
                },
                |rng, j| {
                    if wild {
                        match j % 5 {
                            0 => 0.0,
                            1 => 10f32.powf(rng.random_range(-8.0..3.0)),
                            _ => {
                                rng.random_range(-1.0..1.0)
                                    * 10f32.powf(rng.random_range(-2.0..2.0))
                            }
                        }
                    } else {
                        rng.random_range(-1.0f32..1.0)
                    }
                },
            );
            let q8 = Q8Table::new(&s.table, s.rows, s.nb).unwrap();
            let (rq, _, meta) = quantise(&s, &q8, r_max);
            let rn =
                s.r.iter()
                    .map(|&v| (v as f64) * (v as f64))
                    .sum::<f64>()
                    .sqrt();
            let bstride = s.rows * BK;
            for b in 0..s.nb {
                let slice = &s.table[b * bstride..(b + 1) * bstride];
                let (c32, _) = block_correlations::<true, false, BK>(slice, &s.offs, &s.r);
                let ct = reference(&q8, bstride, b, n, &rq, &s.offs, meta.delta);
                for k in 0..BK {
                    let q: f64 = s
                        .offs
                        .iter()
                        .map(|&o| (slice[o as usize + k] as f64).powi(2))
                        .sum();
                    let margin = meta.abs as f64 + meta.rel as f64 * q.sqrt();
                    let err = (c32[k] as f64 - ct[k] as f64).abs();
                    assert!(
                        err <= margin,
                        "±{r_max}: round {round}, block {b}, atom {k}: |c − c̃| = {err:e} > {margin:e}"
                    );
                    if !wild && q > 0.0 {
                        worst = worst.max(margin / (rn * q.sqrt()));
                    }
                }
            }
        }
        assert!(
            worst > 0.0 && worst < 0.05,
            "largest ordinary margin {worst} of ‖r‖·√q"
        );
        // The table's worst case: atom 5 of every row sits just short of a rounding midpoint, on the side
        // of its residual value's sign, so that every rounding error adds up: the error comes within 3 % of
        // the margin (which a margin with less than the full ½Σ|r_j|σ_j would miss). Every row has the same
        // scale, fixed by its largest value in lane 0.
        let mut closest = 0f64;
        for round in 0..20 {
            let n = [25usize, 49][round % 2];
            // Residual values m/r_max (one of them ±1) quantise without error (so the residual's part of
            // the margin is negligible here).
            let mut s = setup(
                &mut rng,
                n,
                50,
                1,
                |_, _| 1.0,
                |rng, j| {
                    let m = if j == 0 {
                        r_max
                    } else {
                        rng.random_range(-r_max..=r_max)
                    };
                    m as f32 / r_max as f32
                },
            );
            // Distinct rows, each with its largest value in lane 0, fixing its scale.
            s.offs = (0..n as u32).map(|j| j * BK as u32).collect();
            for row in 0..s.rows {
                s.table[row * BK] = 2.0;
            }
            let sigma = Q8Table::new(&s.table, s.rows, 1).unwrap().scale;
            for (j, &o) in s.offs.iter().enumerate() {
                let sg = sigma[o as usize / BK] as f64;
                let m = rng.random_range(-100i32..100) as f64;
                s.table[o as usize + 5] = (sg * (m + 0.4999 * s.r[j].signum() as f64)) as f32;
            }
            let q8 = Q8Table::new(&s.table, s.rows, 1).unwrap();
            assert_eq!(q8.scale, sigma);
            let (rq, _, meta) = quantise(&s, &q8, r_max);
            let (c32, _) = block_correlations::<true, false, BK>(&s.table, &s.offs, &s.r);
            let ct = reference(&q8, s.rows * BK, 0, n, &rq, &s.offs, meta.delta);
            let q: f64 = s
                .offs
                .iter()
                .map(|&o| (s.table[o as usize + 5] as f64).powi(2))
                .sum();
            let margin = meta.abs as f64 + meta.rel as f64 * q.sqrt();
            let err = (c32[5] as f64 - ct[5] as f64).abs();
            assert!(err <= margin, "aligned round {round}: {err:e} > {margin:e}");
            closest = closest.max(err / margin);
        }
        assert!(
            closest > 0.97,
            "the aligned errors reach only {closest} of the margin"
        );
    }

    /// Residuals the margins cannot be argued for (values near f32's range) refuse the 8-bit sweep, which
    /// then keeps the bfloat16 filter; ordinary ones are accepted, their values within ±63.
    #[test]
    fn residuals_out_of_range_keep_the_bfloat16_filter() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let s = setup(
            &mut rng,
            25,
            30,
            1,
            |_, _| 1.0,
            |rng, _| rng.random_range(-1.0..1.0),
        );
        let q8 = Q8Table::new(&s.table, s.rows, s.nb).unwrap();
        let (rq, offs8, _) = quantise(&s, &q8, R_MAX_AVX2);
        assert!(rq
            .iter()
            .flat_map(|w| w.to_le_bytes())
            .all(|b| (b as i8).abs() <= 63));
        assert_eq!(&offs8[..25], &s.offs[..]);
        assert!(offs8[25..].iter().all(|&o| o == s.offs[24]));
        for bad in [1e30f32, 1e-44] {
            let r = vec![bad; 25];
            let (mut rq, mut offs8, mut meta) = (vec![0; 7], vec![0; 28], [Q8Patch::default()]);
            let ok = quantise_residuals(
                &[0],
                25,
                &r,
                &s.offs,
                &q8.scale,
                &[bad * 5.0],
                R_MAX_AVX2,
                &mut rq,
                &mut offs8,
                &mut meta,
            );
            assert!(!ok, "residual {bad} accepted");
        }
    }
}
