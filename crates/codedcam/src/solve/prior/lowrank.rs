//! The nonlocal low-rank prior of DeSCI (Liu, Yuan, Suo, Brady, Dai, "Rank minimization for snapshot
//! compressive imaging", TPAMI 2019): weighted nuclear-norm minimisation (WNNM; Gu, Zhang, Zuo, Feng,
//! CVPR 2014) over groups of similar space-time patches.
//!
//! One denoising pass at noise level `σ`:
//!
//! 1. **Block matching.** Key patches of `p × p` pixels lie on a grid of step `step` in every sub-frame. For
//!    each, the `n` most similar `p × p` patches (Euclidean distance) within a `(2r + 1)²` search window, in
//!    the key's sub-frame and the `frames` sub-frames on either side, form a group. The matching is redone
//!    every `rematch` passes and reused in between (as DeSCI does every 20 iterations).
//! 2. **Low-rank shrinkage.** A group is a `p² × n` matrix `Y`; its mean patch `μ` is subtracted, and
//!    `Y − μ1ᵀ = U Σ Vᵀ`. Each singular value is shrunk by the closed form of the weighted nuclear norm
//!    ([`wnnm_shrink`]) with `C = c·√n·2σ²`, and `X = U Σ̂ Vᵀ + μ1ᵀ`. The SVD comes from the eigenvectors of
//!    the `p² × p²` Gram matrix `(Y − μ1ᵀ)(Y − μ1ᵀ)ᵀ`.
//! 3. **Aggregation.** Every patch of every group is put back and the overlaps are averaged.
//!
//! The patch size and group size follow DeSCI's table by noise level (in 8-bit grey levels `255σ`:
//! ≤ 20: 6 × 6, 70 patches; ≤ 40: 7 × 7, 90; ≤ 60: 8 × 8, 120; above: 9 × 9, 140) unless set.
//!
//! Determinism: key patches are processed in fixed bands of key rows, each band accumulates into its own
//! buffer and the bands are summed in order, so the result is bitwise the same for any number of threads.

use super::Denoiser;
use crate::{Error, Result};
use ndarray::{ArrayView3, ArrayViewMut3};
use rayon::prelude::*;

/// Parameters of the [`LowRankDenoiser`].
///
/// ```
/// let p = codedcam::solve::prior::LowRankParams::default();
/// assert_eq!(p.patch_for(6.0 / 255.0), (6, 70));
/// assert_eq!(p.patch_for(100.0 / 255.0), (9, 140));
/// assert!(p.validate().is_ok());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct LowRankParams {
    /// Patch side `p` in pixels; `None` follows DeSCI's table by noise level.
    pub patch: Option<usize>,
    /// Patches per group `n`; `None` follows DeSCI's table by noise level.
    pub group: Option<usize>,
    /// Step of the key-patch grid in pixels (DeSCI: `⌊p/2 − 1⌋`). Raising it makes a pass faster (fewer
    /// groups) and slightly less accurate.
    pub step: usize,
    /// Search radius `r` in pixels: candidates lie within `±r` rows and columns of the key (DeSCI: 15).
    pub search: usize,
    /// Temporal search radius in sub-frames (DeSCI searches every sub-frame: `T − 1`).
    pub frames: usize,
    /// The WNNM constant `c` of the weights (DeSCI: √2). Raising it shrinks harder.
    pub c: f32,
    /// The block matching is redone every `rematch` passes (and whenever the patch size changes).
    pub rematch: usize,
}

impl Default for LowRankParams {
    /// codedcam's fast setting: patch and group sizes by DeSCI's table, key step 4, search radius 10, every
    /// sub-frame up to ±7, `c = √2`, block matching every 4 passes.
    fn default() -> Self {
        LowRankParams {
            patch: None,
            group: None,
            step: 4,
            search: 10,
            frames: 7,
            c: std::f32::consts::SQRT_2,
            rematch: 4,
        }
    }
}

impl LowRankParams {
    /// DeSCI's own setting (TPAMI 2019, `test_desci.m`): key step `⌊p/2 − 1⌋` (approximated by 2), search
    /// radius 15, every sub-frame, block matching every 20 passes.
    ///
    /// ```
    /// assert_eq!(codedcam::solve::prior::LowRankParams::paper().search, 15);
    /// ```
    pub fn paper() -> Self {
        LowRankParams {
            step: 2,
            search: 15,
            frames: 35,
            rematch: 20,
            ..Default::default()
        }
    }

    /// `(patch side, patches per group)` at noise level `sigma` (in `[0, 1]` units).
    ///
    /// ```
    /// let p = codedcam::solve::prior::LowRankParams { patch: Some(5), ..Default::default() };
    /// assert_eq!(p.patch_for(0.1), (5, 90));
    /// ```
    pub fn patch_for(&self, sigma: f32) -> (usize, usize) {
        let grey = sigma * 255.0;
        let (p, n) = if grey <= 20.0 {
            (6, 70)
        } else if grey <= 40.0 {
            (7, 90)
        } else if grey <= 60.0 {
            (8, 120)
        } else {
            (9, 140)
        };
        (self.patch.unwrap_or(p), self.group.unwrap_or(n))
    }

    /// Checks every setting.
    ///
    /// ```
    /// let p = codedcam::solve::prior::LowRankParams { step: 0, ..Default::default() };
    /// assert!(p.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<()> {
        if let Some(p) = self.patch
            && !(2..=16).contains(&p)
        {
            return Err(Error::param(
                "patch",
                format!("the patch side must lie in 2..=16 pixels, got {p}"),
            ));
        }
        if let Some(n) = self.group
            && !(2..=1024).contains(&n)
        {
            return Err(Error::param(
                "group",
                format!("patches per group must lie in 2..=1024, got {n}"),
            ));
        }
        if !(1..=64).contains(&self.step) {
            return Err(Error::param(
                "step",
                format!(
                    "the key-patch step must lie in 1..=64 pixels, got {}",
                    self.step
                ),
            ));
        }
        if !(1..=64).contains(&self.search) {
            return Err(Error::param(
                "search",
                format!(
                    "the search radius must lie in 1..=64 pixels, got {}",
                    self.search
                ),
            ));
        }
        if !(self.c.is_finite() && self.c > 0.0) {
            return Err(Error::param(
                "c",
                format!(
                    "the WNNM constant must be finite and positive, got {}",
                    self.c
                ),
            ));
        }
        if self.rematch == 0 {
            return Err(Error::param("rematch", "must be at least 1"));
        }
        Ok(())
    }
}

/// The closed-form weighted nuclear-norm shrinkage of one singular value `sy` with constant `c_w`
/// (`C = c·√n·2σ²` in WNNM): the non-negative root of `x² − (σ_Y − ε)x + C − εσ_Y = 0`, i.e.
/// `σ_X = (σ_Y − ε + √((σ_Y + ε)² − 4C)) / 2` where the discriminant is positive, else 0 (Gu et al. 2014,
/// `ClosedWNNM`), with `ε` the machine epsilon of f64.
///
/// It minimises `(x − σ_Y)² / 2 + C x / (x + ε)` over `x ≥ 0` in the regime WNNM uses it.
///
/// ```
/// use codedcam::solve::prior::lowrank::wnnm_shrink;
/// assert_eq!(wnnm_shrink(1.0, 1.0), 0.0);          // (1 + ε)² < 4
/// assert!((wnnm_shrink(10.0, 1.0) - (10.0 + 96f64.sqrt()) / 2.0).abs() < 1e-9);
/// ```
pub fn wnnm_shrink(sy: f64, c_w: f64) -> f64 {
    let eps = f64::EPSILON;
    let disc = (sy + eps) * (sy + eps) - 4.0 * c_w;
    if disc > 0.0 {
        ((sy - eps + disc.sqrt()) / 2.0).max(0.0)
    } else {
        0.0
    }
}

/// The groups of one block matching.
#[derive(Debug, Clone)]
struct Matches {
    dim: (usize, usize, usize),
    p: usize,
    n: usize,
    /// Key-patch rows (top-left y) of the grid.
    key_rows: Vec<usize>,
    /// Key-patch columns (top-left x) of the grid.
    key_cols: Vec<usize>,
    /// `n` flat indices `(t·H + y)·W + x` of patch top-left corners per key, keys ordered (key row, t, key
    /// column).
    idx: Vec<u32>,
}

/// Key rows per band (the unit of parallel work and of ordered accumulation).
const BAND_ROWS: usize = 4;

/// The nonlocal low-rank denoiser (DeSCI's WNNM video denoiser); see the [module docs](self).
///
/// ```
/// use codedcam::solve::prior::{Denoiser, LowRankDenoiser, LowRankParams};
/// use rand::{Rng, SeedableRng};
/// let clean = ndarray::Array3::from_shape_fn((4, 24, 24), |(t, y, x)| ((x + t) / 6 % 2) as f32 * 0.6 + 0.2);
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
/// let noisy = clean.mapv(|v| v + 0.1 * (rng.random::<f32>() - 0.5));
/// let mut out = ndarray::Array3::zeros(clean.raw_dim());
/// let mut d = LowRankDenoiser::new(LowRankParams { search: 6, ..Default::default() }).unwrap();
/// d.denoise(noisy.view(), 0.03, out.view_mut()).unwrap();
/// let err = |a: &ndarray::Array3<f32>| (a - &clean).mapv(|v| v * v).sum();
/// assert!(err(&out) < 0.5 * err(&noisy));
/// ```
#[derive(Debug, Clone)]
pub struct LowRankDenoiser {
    params: LowRankParams,
    matches: Option<Matches>,
    passes_since_match: usize,
}

impl LowRankDenoiser {
    /// A denoiser with validated parameters.
    ///
    /// ```
    /// use codedcam::solve::prior::{LowRankDenoiser, LowRankParams};
    /// assert!(LowRankDenoiser::new(LowRankParams { rematch: 0, ..Default::default() }).is_err());
    /// ```
    pub fn new(params: LowRankParams) -> Result<Self> {
        params.validate()?;
        Ok(LowRankDenoiser {
            params,
            matches: None,
            passes_since_match: 0,
        })
    }

    /// The parameters.
    ///
    /// ```
    /// use codedcam::solve::prior::{LowRankDenoiser, LowRankParams};
    /// let d = LowRankDenoiser::new(LowRankParams::default()).unwrap();
    /// assert_eq!(d.params().step, 4);
    /// ```
    pub fn params(&self) -> &LowRankParams {
        &self.params
    }
}

/// Top-left positions `0, step, 2·step, …` along an axis with `len` valid positions, plus the last one.
fn grid_positions(len: usize, step: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (0..len).step_by(step).collect();
    if *v.last().expect("len >= 1") != len - 1 {
        v.push(len - 1);
    }
    v
}

/// Matches one key patch: writes the `n` nearest candidates' flat indices to `out`.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn match_key(
    x: &[f32],
    dim: (usize, usize, usize),
    p: usize,
    key: (usize, usize, usize),
    r: usize,
    tr: usize,
    cands: &mut Vec<(f32, u32)>,
    acc: &mut [f32],
    out: &mut [u32],
) {
    let (nt, h, w) = dim;
    let (t, ky, kx) = key;
    let x0 = kx.saturating_sub(r);
    let x1 = (kx + r).min(w - p);
    let nx = x1 - x0 + 1;
    let y0 = ky.saturating_sub(r);
    let y1 = (ky + r).min(h - p);
    let t0 = t.saturating_sub(tr);
    let t1 = (t + tr).min(nt - 1);
    let mut kp = [0f32; 256];
    for i in 0..p {
        let row = (t * h + ky + i) * w + kx;
        kp[i * p..i * p + p].copy_from_slice(&x[row..row + p]);
    }
    cands.clear();
    let acc = &mut acc[..nx];
    for tc in t0..=t1 {
        for yc in y0..=y1 {
            acc.fill(0.0);
            for i in 0..p {
                let row = (tc * h + yc + i) * w + x0;
                for j in 0..p {
                    let kv = kp[i * p + j];
                    let seg = &x[row + j..row + j + nx];
                    for (a, &c) in acc.iter_mut().zip(seg) {
                        let d = c - kv;
                        *a += d * d;
                    }
                }
            }
            let base = ((tc * h + yc) * w + x0) as u32;
            cands.extend(acc.iter().enumerate().map(|(d, &v)| (v, base + d as u32)));
        }
    }
    let n = out.len();
    let cmp = |a: &(f32, u32), b: &(f32, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    if cands.len() > n {
        cands.select_nth_unstable_by(n - 1, cmp);
    }
    let sel = &mut cands[..n];
    sel.sort_unstable_by(cmp);
    for (o, c) in out.iter_mut().zip(sel.iter()) {
        *o = c.1;
    }
}

fn block_match(
    x: &[f32],
    dim: (usize, usize, usize),
    p: usize,
    n: usize,
    prm: &LowRankParams,
) -> Matches {
    let (nt, h, w) = dim;
    let r = prm.search;
    let tr = prm.frames.min(nt - 1);
    let key_rows = grid_positions(h - p + 1, prm.step);
    let key_cols = grid_positions(w - p + 1, prm.step);
    // The fewest candidates any key has (a corner key in the first sub-frame).
    let fewest = (r.min(h - p) + 1) * (r.min(w - p) + 1) * (tr + 1);
    let n = n.min(fewest);
    let keys_per_row = nt * key_cols.len();
    let mut idx = vec![0u32; key_rows.len() * keys_per_row * n];
    idx.par_chunks_mut(keys_per_row * n)
        .zip(key_rows.par_iter())
        .for_each_init(
            || (Vec::new(), vec![0f32; 2 * r + 1]),
            |(cands, acc), (chunk, &ky)| {
                for t in 0..nt {
                    for (c, &kx) in key_cols.iter().enumerate() {
                        let k = t * key_cols.len() + c;
                        match_key(
                            x,
                            dim,
                            p,
                            (t, ky, kx),
                            r,
                            tr,
                            cands,
                            acc,
                            &mut chunk[k * n..(k + 1) * n],
                        );
                    }
                }
            },
        );
    Matches {
        dim,
        p,
        n,
        key_rows,
        key_cols,
        idx,
    }
}

/// Lanczos steps: the dimension of the Krylov space in which the leading eigenpairs of a group's Gram
/// matrix are sought.
const KRYLOV: usize = 20;

/// Scratch of [`lanczos_eigen`].
struct EigScratch {
    /// Lanczos vectors, vector `j` at `q[j·m..]`.
    q: Vec<f32>,
    w: Vec<f32>,
    /// Ritz vectors, vector `l` at `u[l·m..]`, by decreasing Ritz value.
    u: Vec<f32>,
    /// Ritz values, decreasing.
    lam: Vec<f32>,
    d: Vec<f64>,
    e: Vec<f64>,
    /// Eigenvectors of the tridiagonal matrix, column-major (`z[c·k + r]`).
    z: Vec<f64>,
}

impl EigScratch {
    fn new(m: usize, k: usize) -> Self {
        EigScratch {
            q: vec![0.0; m * k],
            w: vec![0.0; m],
            u: vec![0.0; m * k],
            lam: vec![0.0; k],
            d: vec![0.0; k],
            e: vec![0.0; k],
            z: vec![0.0; k * k],
        }
    }
}

/// `Σ aᵢbᵢ` with eight partial sums (so that the compiler vectorises it; the order is fixed, so the result
/// does not depend on the thread count).
#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0f32; 8];
    let mut ca = a.chunks_exact(8);
    let mut cb = b.chunks_exact(8);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut tail = 0f32;
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail += x * y;
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// Eigenvalues and eigenvectors of the symmetric tridiagonal matrix with diagonal `d` and off-diagonal `e`
/// (`e[i]` between rows `i` and `i + 1`; `e[n − 1]` unused) by the implicit QL algorithm with Wilkinson
/// shifts (Bowdler, Martin, Reinsch, Wilkinson 1968, `tql2`): the eigenvalues end in `d`, the eigenvectors
/// in the columns of `z` (column-major, `n × n`, set to the identity here).
fn tridiagonal_ql(n: usize, d: &mut [f64], e: &mut [f64], z: &mut [f64]) {
    z[..n * n].iter_mut().for_each(|v| *v = 0.0);
    for i in 0..n {
        z[i * n + i] = 1.0;
    }
    if n == 0 {
        return;
    }
    e[n - 1] = 0.0;
    for l in 0..n {
        let mut iter = 0;
        loop {
            let mut m = l;
            while m + 1 < n {
                let dd = d[m].abs() + d[m + 1].abs();
                if e[m].abs() <= f64::EPSILON * dd {
                    break;
                }
                m += 1;
            }
            if m == l || iter == 60 {
                break;
            }
            iter += 1;
            let mut g = (d[l + 1] - d[l]) / (2.0 * e[l]);
            let mut r = (g * g + 1.0).sqrt();
            g = d[m] - d[l] + e[l] / (g + r.copysign(g));
            let (mut s, mut c, mut p) = (1.0f64, 1.0f64, 0.0f64);
            let mut deflated = false;
            for i in (l..m).rev() {
                let f = s * e[i];
                let b = c * e[i];
                r = (f * f + g * g).sqrt();
                e[i + 1] = r;
                if r == 0.0 {
                    d[i + 1] -= p;
                    e[m] = 0.0;
                    deflated = true;
                    break;
                }
                s = f / r;
                c = g / r;
                g = d[i + 1] - p;
                r = (d[i] - g) * s + 2.0 * c * b;
                p = s * r;
                d[i + 1] = g + p;
                g = c * r - b;
                let (zi, zi1) = z.split_at_mut((i + 1) * n);
                let zi = &mut zi[i * n..];
                for (a, b) in zi.iter_mut().zip(zi1.iter_mut()).take(n) {
                    let f = *b;
                    *b = s * *a + c * f;
                    *a = c * *a - s * f;
                }
            }
            if deflated {
                continue;
            }
            d[l] -= p;
            e[l] = g;
            e[m] = 0.0;
        }
    }
}

/// The leading eigenpairs (approximately) of the symmetric positive semi-definite `m × m` matrix `g`
/// (row-major): `k` steps of the Lanczos process with full reorthogonalisation from a fixed ±1 start, then
/// the tridiagonal QL algorithm. Returns the number of Ritz pairs found (fewer than `k` when the Krylov
/// space is invariant), with the values in `ev.lam` (decreasing) and the vectors in `ev.u`.
#[inline(never)]
fn lanczos_eigen(g: &[f32], m: usize, k: usize, ev: &mut EigScratch) -> usize {
    let scale: f32 = (0..m)
        .map(|a| g[a * m + a])
        .sum::<f32>()
        .max(f32::MIN_POSITIVE);
    for a in 0..m {
        let h = (a as u32).wrapping_mul(0x9E37_79B9);
        let h = (h ^ (h >> 15)).wrapping_mul(0x2C1B_3C6D);
        ev.q[a] = if h & 0x8000_0000 != 0 { 1.0 } else { -1.0 };
    }
    let n0 = (m as f32).sqrt();
    ev.q[..m].iter_mut().for_each(|v| *v /= n0);
    let mut steps = k;
    for j in 0..k {
        let (done, rest) = ev.q.split_at_mut((j + 1) * m);
        let qj = &done[j * m..];
        for a in 0..m {
            ev.w[a] = dot(&g[a * m..(a + 1) * m], qj);
        }
        let alpha = dot(qj, &ev.w);
        ev.d[j] = alpha as f64;
        // Full reorthogonalisation against every earlier vector (which also removes the three-term
        // recurrence's α q_j + β q_{j−1}).
        for i in 0..=j {
            let qi = &done[i * m..(i + 1) * m];
            let c = dot(qi, &ev.w);
            ev.w.iter_mut().zip(qi).for_each(|(w, &q)| *w -= c * q);
        }
        let beta = dot(&ev.w, &ev.w).sqrt();
        if j + 1 == k {
            break;
        }
        if beta <= 1e-6 * scale {
            steps = j + 1;
            break;
        }
        ev.e[j] = beta as f64;
        let next = &mut rest[..m];
        next.iter_mut().zip(&ev.w).for_each(|(q, &w)| *q = w / beta);
    }
    tridiagonal_ql(steps, &mut ev.d, &mut ev.e, &mut ev.z);
    let mut order: Vec<usize> = (0..steps).collect();
    order.sort_by(|&a, &b| ev.d[b].total_cmp(&ev.d[a]).then(a.cmp(&b)));
    for (l, &col) in order.iter().enumerate() {
        ev.lam[l] = ev.d[col] as f32;
        let ul = &mut ev.u[l * m..(l + 1) * m];
        ul.fill(0.0);
        for c in 0..steps {
            let zc = ev.z[col * steps + c] as f32;
            if zc != 0.0 {
                ul.iter_mut()
                    .zip(&ev.q[c * m..(c + 1) * m])
                    .for_each(|(u, &v)| *u += zc * v);
            }
        }
    }
    steps
}

/// Scratch of one group's shrinkage.
struct GroupScratch {
    y: Vec<f32>,
    mean: Vec<f32>,
    gram_flat: Vec<f32>,
    /// Eigenvectors, vector `l` at `u[l·m..(l + 1)·m]`.
    u: Vec<f32>,
    coef: Vec<f32>,
    ev: EigScratch,
}

impl GroupScratch {
    fn new(m: usize, n: usize) -> Self {
        GroupScratch {
            y: vec![0.0; m * n],
            mean: vec![0.0; m],
            gram_flat: vec![0.0; m * m],
            u: vec![0.0; m * m],
            coef: vec![0.0; m * n],
            ev: EigScratch::new(m, KRYLOV.min(m)),
        }
    }
}

/// Shrinks one group (`idx`: its patches' flat indices) of `x` and adds its patches into `acc` / `cnt`, a
/// band buffer covering rows `row0 .. row0 + rows` of every sub-frame.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn shrink_group(
    x: &[f32],
    dim: (usize, usize, usize),
    p: usize,
    idx: &[u32],
    c_w: f64,
    s: &mut GroupScratch,
    row0: usize,
    rows: usize,
    acc: &mut [f32],
    cnt: &mut [f32],
) -> Result<()> {
    let (_, h, w) = dim;
    let n = idx.len();
    let m = p * p;
    // Gather Y (m × n, row-major: pixel a of patch j at y[a·n + j]) and subtract the mean patch.
    for (j, &ix) in idx.iter().enumerate() {
        let ix = ix as usize;
        for i in 0..p {
            for jj in 0..p {
                s.y[(i * p + jj) * n + j] = x[ix + i * w + jj];
            }
        }
    }
    for a in 0..m {
        let row = &mut s.y[a * n..(a + 1) * n];
        let mu = row.iter().sum::<f32>() / n as f32;
        s.mean[a] = mu;
        row.iter_mut().for_each(|v| *v -= mu);
    }
    // Gram matrix (lower triangle is what the eigensolver reads; fill both).
    for a in 0..m {
        let ra = &s.y[a * n..(a + 1) * n];
        for b in 0..=a {
            let rb = &s.y[b * n..(b + 1) * n];
            let g = dot(ra, rb);
            s.gram_flat[a * m + b] = g;
            s.gram_flat[b * m + a] = g;
        }
    }
    // The leading eigenpairs of the Gram matrix: a randomized subspace iteration with Rayleigh-Ritz
    // (Halko, Martinsson, Tropp 2011), or the full eigen-decomposition when the subspace is too small to be
    // sure that every component that survives the shrinkage was captured.
    let mut kept: Vec<(usize, f32)> = Vec::with_capacity(m);
    let k = KRYLOV.min(m);
    let mut found = 0;
    let fast = k < m && {
        found = lanczos_eigen(&s.gram_flat, m, k, &mut s.ev);
        // Components beyond the Krylov space are dropped only when the smallest Ritz value is itself shrunk
        // to zero (an invariant space of fewer dimensions is exact).
        let smallest = (s.ev.lam[found - 1].max(0.0) as f64).sqrt();
        found < k || smallest == 0.0 || wnnm_shrink(smallest, c_w) == 0.0
    };
    if fast {
        let k = found;
        for l in 0..k {
            let sy = (s.ev.lam[l].max(0.0) as f64).sqrt();
            if sy > 0.0 {
                let sx = wnnm_shrink(sy, c_w);
                if sx > 0.0 {
                    kept.push((l, (sx / sy) as f32));
                }
            }
        }
        s.u[..k * m].copy_from_slice(&s.ev.u[..k * m]);
    } else {
        let gram = faer::Mat::<f32>::from_fn(m, m, |a, b| s.gram_flat[a * m + b]);
        let eig = gram.self_adjoint_eigen(faer::Side::Lower).map_err(|e| {
            Error::Infeasible(format!(
                "the eigen-decomposition of a patch group failed: {e:?}"
            ))
        })?;
        let u = eig.U();
        let lam = eig.S().column_vector();
        for l in 0..m {
            for a in 0..m {
                s.u[l * m + a] = u[(a, l)];
            }
            let sy = (lam[l].max(0.0) as f64).sqrt();
            if sy > 0.0 {
                let sx = wnnm_shrink(sy, c_w);
                if sx > 0.0 {
                    kept.push((l, (sx / sy) as f32));
                }
            }
        }
    }
    let u = |a: usize, l: usize| s.u[l * m + a];
    // coef_l = u_lᵀ (Y − μ1ᵀ), then X = μ1ᵀ + Σ_l scale_l u_l coef_l.
    let k = kept.len();
    for (q, &(l, sc)) in kept.iter().enumerate() {
        let cq = &mut s.coef[q * n..(q + 1) * n];
        cq.fill(0.0);
        for a in 0..m {
            let ua = u(a, l) * sc;
            let ra = &s.y[a * n..(a + 1) * n];
            cq.iter_mut().zip(ra).for_each(|(c, &v)| *c += ua * v);
        }
    }
    // Reuse y as X.
    for a in 0..m {
        let row = &mut s.y[a * n..(a + 1) * n];
        row.fill(s.mean[a]);
        for (q, &(l, _)) in kept.iter().enumerate().take(k) {
            let ua = u(a, l);
            let cq = &s.coef[q * n..(q + 1) * n];
            row.iter_mut().zip(cq).for_each(|(v, &c)| *v += ua * c);
        }
    }
    // Aggregate into the band buffer.
    for (j, &ix) in idx.iter().enumerate() {
        let ix = ix as usize;
        let t = ix / (h * w);
        let yy = (ix / w) % h;
        let xx = ix % w;
        debug_assert!(yy >= row0 && yy + p <= row0 + rows);
        let base = (t * rows + yy - row0) * w + xx;
        for i in 0..p {
            for jj in 0..p {
                acc[base + i * w + jj] += s.y[(i * p + jj) * n + j];
                cnt[base + i * w + jj] += 1.0;
            }
        }
    }
    Ok(())
}

fn shrink_all(x: &[f32], mt: &Matches, sigma: f32, c: f32, out: &mut [f32]) -> Result<()> {
    let (nt, h, w) = mt.dim;
    let p = mt.p;
    let n = mt.n;
    let c_w = c as f64 * (n as f64).sqrt() * 2.0 * (sigma as f64) * (sigma as f64);
    let keys_per_row = nt * mt.key_cols.len();
    let bands: Vec<(usize, usize)> = (0..mt.key_rows.len())
        .step_by(BAND_ROWS)
        .map(|b| (b, (b + BAND_ROWS).min(mt.key_rows.len())))
        .collect();
    type Band = (usize, usize, Vec<f32>, Vec<f32>);
    let results: Vec<Result<Band>> = bands
        .par_iter()
        .map_init(
            || GroupScratch::new(p * p, n),
            |s, &(b0, b1)| -> Result<Band> {
                // Rows any patch of these keys' groups can touch.
                let mut lo = usize::MAX;
                let mut hi = 0;
                for ix in &mt.idx[b0 * keys_per_row * n..b1 * keys_per_row * n] {
                    let yy = (*ix as usize / w) % h;
                    lo = lo.min(yy);
                    hi = hi.max(yy + p);
                }
                let rows = hi - lo;
                let mut acc = vec![0f32; nt * rows * w];
                let mut cnt = vec![0f32; nt * rows * w];
                for k in b0 * keys_per_row..b1 * keys_per_row {
                    let idx = &mt.idx[k * n..(k + 1) * n];
                    shrink_group(x, mt.dim, p, idx, c_w, s, lo, rows, &mut acc, &mut cnt)?;
                }
                Ok((lo, rows, acc, cnt))
            },
        )
        .collect();
    let mut sum = vec![0f32; nt * h * w];
    let mut count = vec![0f32; nt * h * w];
    for band in results {
        let (lo, rows, acc, cnt) = band?;
        for t in 0..nt {
            let dst = (t * h + lo) * w;
            let src = t * rows * w;
            let len = rows * w;
            sum[dst..dst + len]
                .iter_mut()
                .zip(&acc[src..src + len])
                .for_each(|(a, b)| *a += b);
            count[dst..dst + len]
                .iter_mut()
                .zip(&cnt[src..src + len])
                .for_each(|(a, b)| *a += b);
        }
    }
    for ((o, &s), (&c, &xv)) in out.iter_mut().zip(&sum).zip(count.iter().zip(x)) {
        *o = if c > 0.0 { s / c } else { xv };
    }
    Ok(())
}

impl Denoiser for LowRankDenoiser {
    fn name(&self) -> &'static str {
        "lowrank"
    }

    fn denoise(
        &mut self,
        noisy: ArrayView3<'_, f32>,
        sigma: f32,
        mut out: ArrayViewMut3<'_, f32>,
    ) -> Result<()> {
        super::check_io(&noisy, &out, sigma, "sigma")?;
        let dim = noisy.dim();
        let (p, n) = self.params.patch_for(sigma);
        if dim.1 < p || dim.2 < p {
            return Err(Error::shape(
                "video for the low-rank prior (H, W)",
                format!("at least {p} x {p} (the patch size)"),
                &[dim.1, dim.2],
            ));
        }
        if dim.0 * dim.1 * dim.2 > u32::MAX as usize {
            return Err(Error::param(
                "video",
                "the low-rank prior takes at most 2^32 pixels per video",
            ));
        }
        let x = noisy.as_standard_layout();
        let xs = x.as_slice().expect("standard layout");
        let stale = match &self.matches {
            Some(m) => m.dim != dim || m.p != p || self.passes_since_match >= self.params.rematch,
            None => true,
        };
        if stale {
            self.matches = Some(block_match(xs, dim, p, n, &self.params));
            self.passes_since_match = 0;
        }
        self.passes_since_match += 1;
        let mt = self.matches.as_ref().expect("matched above");
        let mut buf = vec![0f32; xs.len()];
        shrink_all(xs, mt, sigma, self.params.c, &mut buf)?;
        out.iter_mut().zip(&buf).for_each(|(o, &v)| *o = v);
        Ok(())
    }

    fn reset(&mut self) {
        self.matches = None;
        self.passes_since_match = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_covers_both_ends() {
        assert_eq!(grid_positions(10, 4), vec![0, 4, 8, 9]);
        assert_eq!(grid_positions(9, 4), vec![0, 4, 8]);
        assert_eq!(grid_positions(1, 4), vec![0]);
    }

    #[test]
    fn matching_finds_the_planted_copies() {
        // A random video in which frame 1 is frame 0 shifted by (2, 3): the key's best match in frame 1 sits
        // at the shifted position, at distance 0.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (h, w) = (20, 20);
        let f0: Vec<f32> = (0..h * w).map(|_| rng.random::<f32>()).collect();
        let mut x = vec![0f32; 2 * h * w];
        x[..h * w].copy_from_slice(&f0);
        for y in 0..h {
            for xx in 0..w {
                let (sy, sx) = ((y + h - 2) % h, (xx + w - 3) % w);
                x[h * w + y * w + xx] = f0[sy * w + sx];
            }
        }
        let prm = LowRankParams {
            search: 5,
            ..Default::default()
        };
        let mut cands = Vec::new();
        let mut acc = vec![0f32; 11];
        let mut out = [0u32; 2];
        match_key(
            &x,
            (2, h, w),
            4,
            (0, 8, 8),
            prm.search,
            1,
            &mut cands,
            &mut acc,
            &mut out,
        );
        assert_eq!(out[0] as usize, 8 * w + 8, "the key itself first");
        assert_eq!(
            out[1] as usize,
            h * w + 10 * w + 11,
            "its shifted copy second"
        );
    }
}
