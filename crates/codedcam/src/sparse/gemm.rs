//! Dense products used by sparse coding and dictionary training, on top of `faer`'s GEMM.
//!
//! Every product here is computed with `faer`'s *sequential* kernel on blocks whose sizes do not depend on the
//! number of threads; rayon only distributes the blocks. The result is therefore bitwise identical whatever the
//! thread count.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

/// Rows of the output computed by one sequential GEMM call in [`gram`].
const GRAM_BLOCK: usize = 64;

/// `out (m×n) = a (m×k) · b (n×k)ᵀ`, all row-major, sequential.
pub(crate) fn abt_seq(a: &[f32], m: usize, b: &[f32], n: usize, k: usize, out: &mut [f32]) {
    debug_assert_eq!(a.len(), m * k);
    debug_assert_eq!(b.len(), n * k);
    debug_assert_eq!(out.len(), m * n);
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        out.fill(0.0);
        return;
    }
    let lhs = MatRef::from_row_major_slice(a, m, k);
    let rhs = MatRef::from_row_major_slice(b, n, k).transpose();
    let dst = MatMut::from_row_major_slice_mut(out, m, n);
    matmul(dst, Accum::Replace, lhs, rhs, 1.0f32, Par::Seq);
}

/// The Gram matrix `A·Aᵀ` (k×k, row-major) of the k×n row-major matrix `a`.
///
/// Row block `b` (of [`GRAM_BLOCK`] rows) computes its entries on and right of the diagonal block with one
/// sequential GEMM; the lower triangle is then mirrored, so `G` is exactly symmetric. Blocks are distributed with
/// rayon; the result does not depend on the number of threads.
pub(crate) fn gram(a: &[f32], k: usize, n: usize) -> Vec<f32> {
    let mut g = vec![0.0f32; k * k];
    if k == 0 {
        return g;
    }
    g.par_chunks_mut(GRAM_BLOCK * k).enumerate().for_each_init(
        Vec::new,
        |buf: &mut Vec<f32>, (b, out)| {
            let r0 = b * GRAM_BLOCK;
            let rows = out.len() / k;
            let cols = k - r0;
            buf.resize(rows * cols, 0.0);
            abt_seq(
                &a[r0 * n..(r0 + rows) * n],
                rows,
                &a[r0 * n..],
                cols,
                n,
                buf,
            );
            for r in 0..rows {
                out[r * k + r0..(r + 1) * k].copy_from_slice(&buf[r * cols..(r + 1) * cols]);
            }
        },
    );
    // Mirror the upper triangle into the lower one, tile by tile (cache friendly).
    const TILE: usize = 32;
    for i0 in (0..k).step_by(TILE) {
        for j0 in (0..=i0).step_by(TILE) {
            for i in i0..(i0 + TILE).min(k) {
                for j in j0..(j0 + TILE).min(i) {
                    g[i * k + j] = g[j * k + i];
                }
            }
        }
    }
    g
}

/// True when the AVX2 + FMA kernels can run (the library's one detection, [`crate::cpu::Features`]).
#[cfg(target_arch = "x86_64")]
#[inline]
fn fast_x86() -> bool {
    crate::cpu::Features::get().avx2_fma
}

/// Multiply-add: fused where the FMA kernels are compiled in (`FMA = true`), plain otherwise (without the FMA
/// feature `f32::mul_add` would call libm).
#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

#[inline(always)]
fn dot_body<const FMA: bool>(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let ca = a.chunks_exact(16);
    let cb = b.chunks_exact(16);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..16 {
            acc[l] = madd::<FMA>(x[l], y[l], acc[l]);
        }
    }
    for l in 0..8 {
        acc[l] += acc[l + 8];
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (x, y) in ra.iter().zip(rb) {
        s = madd::<FMA>(*x, *y, s);
    }
    s
}

#[inline(always)]
fn axpy_body<const FMA: bool>(alpha: f32, x: &[f32], y: &mut [f32]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi = madd::<FMA>(alpha, *xi, *yi);
    }
}

#[inline(always)]
fn argmax_abs_body(a: &[f32]) -> (usize, f32) {
    let mut best = [-1.0f32; 8];
    let mut bi = [0usize; 8];
    let chunks = a.chunks_exact(8);
    let rem = chunks.remainder();
    for (c, ch) in chunks.enumerate() {
        for l in 0..8 {
            let v = ch[l].abs();
            let better = v > best[l];
            best[l] = if better { v } else { best[l] };
            bi[l] = if better { c * 8 + l } else { bi[l] };
        }
    }
    let mut b = (usize::MAX, -1.0f32);
    for l in 0..8 {
        if best[l] > b.1 || (best[l] == b.1 && bi[l] < b.0) {
            b = (bi[l], best[l]);
        }
    }
    let base = a.len() - rem.len();
    for (i, v) in rem.iter().enumerate() {
        if v.abs() > b.1 {
            b = (base + i, v.abs());
        }
    }
    b
}

/// [`dot`] compiled for AVX2 + FMA (safe to call only where they are available, hence the `unsafe` call).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn dot_avx2(a: &[f32], b: &[f32]) -> f32 {
    dot_body::<true>(a, b)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn axpy_avx2(alpha: f32, x: &[f32], y: &mut [f32]) {
    axpy_body::<true>(alpha, x, y)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn argmax_abs_avx2(a: &[f32]) -> (usize, f32) {
    argmax_abs_body(a)
}

/// Dot product in `f32` (16 independent accumulators; AVX2 + FMA when available).
#[inline]
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    #[cfg(target_arch = "x86_64")]
    if fast_x86() {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        return unsafe { dot_avx2(a, b) };
    }
    dot_body::<false>(a, b)
}

/// `y += alpha · x` (AVX2 + FMA when available).
#[inline]
pub(crate) fn axpy(alpha: f32, x: &[f32], y: &mut [f32]) {
    debug_assert_eq!(x.len(), y.len());
    #[cfg(target_arch = "x86_64")]
    if fast_x86() {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        return unsafe { axpy_avx2(alpha, x, y) };
    }
    axpy_body::<false>(alpha, x, y)
}

/// Index and value of the first largest `|a_k|`; `(usize::MAX, -1)` for an empty slice.
#[inline]
pub(crate) fn argmax_abs(a: &[f32]) -> (usize, f32) {
    #[cfg(target_arch = "x86_64")]
    if fast_x86() {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        return unsafe { argmax_abs_avx2(a) };
    }
    argmax_abs_body(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn abt_matches_naive_and_gram_is_symmetric() {
        let (m, n, k) = (5, 70, 13);
        let a: Vec<f32> = (0..m * k)
            .map(|i| ((i * 7919) % 31) as f32 / 31.0 - 0.5)
            .collect();
        let b: Vec<f32> = (0..n * k)
            .map(|i| ((i * 104729) % 37) as f32 / 37.0 - 0.5)
            .collect();
        let mut out = vec![0.0; m * n];
        abt_seq(&a, m, &b, n, k, &mut out);
        for i in 0..m {
            for j in 0..n {
                let r: f64 = (0..k)
                    .map(|l| a[i * k + l] as f64 * b[j * k + l] as f64)
                    .sum();
                assert!((out[i * n + j] as f64 - r).abs() < 1e-5);
            }
        }
        let g = gram(&b, n, k);
        for i in 0..n {
            for j in 0..n {
                let r: f64 = (0..k)
                    .map(|l| b[i * k + l] as f64 * b[j * k + l] as f64)
                    .sum();
                assert!((g[i * n + j] as f64 - r).abs() < 1e-5);
            }
        }
        let v = [
            0.5f32, -3.0, 3.0, 1.0, -3.0, 0.0, 2.0, 2.5, 1.0, -2.9, 0.1, 3.0, 0.0, 0.0, 0.0, 0.0,
            0.0, -3.5,
        ];
        assert_eq!(argmax_abs(&v), (17, 3.5));
        assert_eq!(argmax_abs(&v[..17]), (1, 3.0));
        assert_eq!(argmax_abs(&v[..3]), (1, 3.0));
        let mut y = vec![1.0f32; 19];
        axpy(
            2.0,
            &v[..17]
                .iter()
                .chain(&[1.0, 1.0])
                .copied()
                .collect::<Vec<_>>(),
            &mut y,
        );
        assert_eq!(y[1], -5.0);
        assert!(
            (dot(&a[..k], &b[..k]) as f64 - (0..k).map(|l| a[l] as f64 * b[l] as f64).sum::<f64>())
                .abs()
                < 1e-5
        );
    }
}
