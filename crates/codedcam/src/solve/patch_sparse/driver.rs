//! The lock-step OMP driver: bands of patch rows advance through OMP together, each step one correlation
//! sweep over the atom blocks ([`super::kernels`], [`super::filter`]) and one least-squares update per
//! patch; the patch estimates are summed into strips and the strips into the video in an order fixed by the
//! patch grid.

use super::filter::Acc16;
#[cfg(target_arch = "x86_64")]
use super::filter::HalfBuffers;
use super::filter::{HalfInputs, Norms, QUARTERS};
#[cfg(target_arch = "x86_64")]
use super::kernels::int8::{
    quantise_residuals, Q8Inputs, Q8Patch, Q8Table, GROUP, R_MAX_AVX2, R_MAX_VNNI,
};
use super::kernels::{axpy, prefetch, Isa, Pass, Roots};
use super::table::{LineBuf, Rows};
use super::{NeverOpen, Observer, Progress, SensingPath, StopRule, BK, MIN_COLUMN_NORM_SQ};
use crate::patch::{average_in_place, PatchGrid};
use ndarray::{ArrayView2, ArrayView3, ArrayViewMut3};
use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Patches solved in lock-step per band (rounded up to whole rows of patches).
const BAND_PATCHES: usize = 512;
/// Largest number of patch rows in a band.
const MAX_BAND_ROWS: usize = 16;

/// One reconstruction: the inputs, the settings and the sensing rows built for them.
pub(crate) struct Problem<'a> {
    pub(crate) mask: ArrayView3<'a, f32>,
    pub(crate) coded: ArrayView2<'a, f32>,
    pub(crate) atoms: ArrayView2<'a, f32>,
    pub(crate) m: usize,
    pub(crate) n: usize,
    pub(crate) nb: usize,
    /// The most atoms a patch may select.
    pub(crate) sparsity: usize,
    pub(crate) rule: StopRule,
    pub(crate) interval: usize,
    pub(crate) isa: Isa,
    pub(crate) rows: Rows,
    /// Pattern index per pixel (table path only), row-major `(H, W)`.
    pub(crate) pattern_of: Vec<u32>,
    pub(crate) never_open: Option<NeverOpen>,
}

/// Rows of patches per band, for `ncols` patches per row: bands are solved in lock-step (more patches share
/// each block of the table).
pub(crate) fn band_rows(ncols: usize) -> usize {
    BAND_PATCHES.div_ceil(ncols.max(1)).clamp(1, MAX_BAND_ROWS)
}

/// Bands per parallel step on `threads` threads: enough that a thread seldom waits for the slowest band of a
/// step.
pub(crate) fn bands_per_step(threads: usize) -> usize {
    (8 * threads).max(1)
}

/// The bytes [`Problem::solve`] allocates for a `(T, H, W)` mask on `threads` threads beyond each thread's
/// [`Scratch`] (whose patches per band this returns too): a strip `(T, M, W)` per row of patches of the
/// bands of one step, the coverage counts and the list of bands.
pub(crate) fn solve_bytes(
    grid: &PatchGrid,
    (t, h, w): (usize, usize, usize),
    m: usize,
    threads: usize,
) -> (u128, usize) {
    let ncols = grid.cols().len();
    let band = band_rows(ncols);
    let nbands = grid.rows().len().div_ceil(band);
    let strips = bands_per_step(threads).min(nbands) as u128 * (band * t * m * w) as u128 * 4;
    (
        strips + (h * w) as u128 * 4 + nbands as u128 * 16,
        band * ncols,
    )
}

/// What the driver counted.
#[derive(Default, Clone, Copy)]
pub(crate) struct Stats {
    pub(crate) atoms: u64,
    pub(crate) passes: u64,
    /// The passes (patch sweeps) that the 8-bit filter ran.
    pub(crate) int8_passes: u64,
}

impl<'a> Problem<'a> {
    /// How the sensing rows are formed.
    pub(crate) fn path(&self) -> SensingPath {
        match &self.rows {
            Rows::Table { patterns, .. } => SensingPath::Table {
                patterns: *patterns,
            },
            Rows::Direct { .. } => SensingPath::Direct,
        }
    }

    /// Solves every patch and writes the averaged video into `out`.
    ///
    /// The sum behind each pixel's average is formed in an order fixed by the patch grid alone: the estimates
    /// of one row of patches are added left to right into a strip of that row (starting from zero), and the
    /// strips are added top to bottom into `out`. A pixel's sum therefore involves only the patches that
    /// cover it, in the same order, whatever the image around it: the estimate of a tile that holds every
    /// patch covering its core is bitwise that of the whole image there (see [`reconstruct_tile`](super::reconstruct_tile)). Bands of
    /// rows are solved in parallel; the strips are added in order, sub-frames in parallel.
    pub(crate) fn solve(
        &self,
        grid: &PatchGrid,
        observer: Option<Observer<'_>>,
        mut out: ArrayViewMut3<'_, f32>,
    ) -> Stats {
        let (t, _h, w) = self.mask.dim();
        let m = self.m;
        out.fill(0.0);
        let rows = grid.rows();
        let ncols = grid.cols().len();
        let total = grid.len();
        let done = AtomicUsize::new(0);
        let band = band_rows(ncols);
        let bands: Vec<&[usize]> = rows.chunks(band).collect();
        let chunk = bands_per_step(rayon::current_num_threads());
        let mut stats = Stats::default();
        let row_len = t * m * w;
        // Scratch and strips are reused from band to band: allocating them anew each time costs page faults
        // wherever large allocations go straight to mmap (e.g. with MALLOC_TRIM_THRESHOLD_ set, as Dask
        // workers do).
        let scratches: std::sync::Mutex<Vec<Scratch>> = std::sync::Mutex::new(Vec::new());
        let take = || {
            scratches
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .pop()
                .unwrap_or_else(|| Scratch::new(self, band * ncols))
        };
        let give = |s: Scratch| scratches.lock().unwrap_or_else(|e| e.into_inner()).push(s);
        let mut spare: Vec<Vec<f32>> = Vec::new();
        for band_chunk in bands.chunks(chunk) {
            let mut strips: Vec<Vec<f32>> = (0..band_chunk.len())
                .map(|_| spare.pop().unwrap_or_default())
                .collect();
            let band_stats: Vec<Stats> = band_chunk
                .par_iter()
                .zip(strips.par_iter_mut())
                .map(|(ys, strip)| {
                    // One strip (T, M, W) per row of patches.
                    strip.clear();
                    strip.resize(ys.len() * row_len, 0.0);
                    let mut scratch = take();
                    let st = self.solve_band(grid, ys, &mut scratch, strip);
                    give(scratch);
                    let np = ys.len() * ncols;
                    let before = done.fetch_add(np, Ordering::Relaxed);
                    let now = before + np;
                    if let Some(obs) = observer
                        && (now / self.interval > before / self.interval || now == total)
                    {
                        obs(Progress { done: now, total });
                    }
                    st
                })
                .collect();
            for st in &band_stats {
                stats.atoms += st.atoms;
                stats.passes += st.passes;
                stats.int8_passes += st.int8_passes;
            }
            out.axis_iter_mut(ndarray::Axis(0))
                .into_par_iter()
                .enumerate()
                .for_each(|(ti, mut frame)| {
                    for (ys, strip) in band_chunk.iter().zip(&strips) {
                        for (r, &y0) in ys.iter().enumerate() {
                            for y in 0..m {
                                let base = r * row_len + (ti * m + y) * w;
                                let src = &strip[base..base + w];
                                let mut dst = frame.row_mut(y0 + y);
                                for (d, s) in dst.iter_mut().zip(src) {
                                    *d += *s;
                                }
                            }
                        }
                    }
                });
            spare.extend(strips);
        }
        average_in_place(out, &grid.coverage());
        stats
    }

    /// Solves the patches of the rows `ys` (a band), adding each row's estimates into its strip
    /// `(T, M, W)` of `strips` (one after the other, in the order of `ys`).
    fn solve_band(
        &self,
        grid: &PatchGrid,
        ys: &[usize],
        s: &mut Scratch,
        strips: &mut [f32],
    ) -> Stats {
        let n = self.n;
        let m = self.m;
        let cols = grid.cols();
        let nc = cols.len();
        let mut stats = Stats::default();
        let row_len = strips.len() / ys.len();
        match &self.rows {
            Rows::Table {
                table,
                half,
                fp16,
                #[cfg(target_arch = "x86_64")]
                q8,
                patterns,
            } => {
                let np = *patterns;
                let w = self.mask.dim().2;
                for (r, &y0) in ys.iter().enumerate() {
                    for (c, &x0) in cols.iter().enumerate() {
                        let p = r * nc + c;
                        for y in 0..m {
                            for x in 0..m {
                                let pat = self.pattern_of[(y0 + y) * w + x0 + x] as usize;
                                s.offs[p * n + y * m + x] =
                                    ((y * m + x) * np + pat) as u32 * BK as u32;
                            }
                        }
                        self.init_patch(s, p, y0, x0);
                    }
                }
                let bstride = n * np * BK;
                let filters = Filters {
                    half,
                    fp16: *fp16,
                    #[cfg(target_arch = "x86_64")]
                    q8: q8.as_ref(),
                };
                stats = self.omp_group(s, ys.len() * nc, table, filters, bstride);
                for (r, strip) in strips.chunks_mut(row_len).enumerate() {
                    for (c, &x0) in cols.iter().enumerate() {
                        self.add_estimate(s, r * nc + c, x0, strip);
                    }
                }
            }
            Rows::Direct { dt } => {
                for (&y0, strip) in ys.iter().zip(strips.chunks_mut(row_len)) {
                    for &x0 in cols.iter() {
                        self.build_direct(dt, s, y0, x0);
                        for j in 0..n {
                            s.offs[j] = (j * BK) as u32;
                        }
                        self.init_patch(s, 0, y0, x0);
                        let rows_buf = std::mem::take(&mut s.direct);
                        let st = self.omp_group(s, 1, &rows_buf, Filters::NONE, n * BK);
                        s.direct = rows_buf;
                        stats.atoms += st.atoms;
                        stats.passes += st.passes;
                        stats.int8_passes += st.int8_passes;
                        self.add_estimate(s, 0, x0, strip);
                    }
                }
            }
        }
        stats
    }

    /// Adds the estimate `D·α` of the patch in slot `p` (at column `x0`) into its row's strip `(T, M, W)`.
    fn add_estimate(&self, s: &mut Scratch, p: usize, x0: usize, strip: &mut [f32]) {
        let n = self.n;
        let m = self.m;
        let t = self.mask.dim().0;
        let w = strip.len() / (t * m);
        let cap = self.sparsity;
        let est = &mut s.est;
        est.iter_mut().for_each(|v| *v = 0.0);
        let nsel = s.nsel[p] as usize;
        for i in 0..nsel {
            let kk = s.sel[p * cap + i] as usize;
            let a = s.alpha[p * cap + i] as f32;
            // The next atom (a few KiB of a dictionary larger than the caches) is brought in meanwhile.
            if i + 1 < nsel
                && let Some(x) = self.atoms.row(s.sel[p * cap + i + 1] as usize).as_slice()
            {
                for v in x.iter().step_by(16) {
                    prefetch(v);
                }
            }
            let atom = self.atoms.row(kk);
            match atom.as_slice() {
                Some(x) => axpy(self.isa, a, x, est),
                None => {
                    for (e, &d) in est.iter_mut().zip(atom.iter()) {
                        *e += a * d;
                    }
                }
            }
        }
        for ti in 0..t {
            for y in 0..m {
                let base = (ti * m + y) * w + x0;
                let dst = &mut strip[base..base + m];
                let src = &est[ti * n + y * m..ti * n + y * m + m];
                for (d, v) in dst.iter_mut().zip(src) {
                    *d += *v;
                }
            }
        }
    }

    /// Computes the patch's rows of `A_p` into `s.direct` (`[b][j][lane]`).
    fn build_direct(&self, dt: &[f32], s: &mut Scratch, y0: usize, x0: usize) {
        let (t, _, _) = self.mask.dim();
        let n = self.n;
        let m = self.m;
        let buf = &mut s.direct;
        buf.iter_mut().for_each(|v| *v = 0.0);
        for y in 0..m {
            for x in 0..m {
                let j = y * m + x;
                for ti in 0..t {
                    let sv = self.mask[[ti, y0 + y, x0 + x]];
                    if sv == 0.0 {
                        continue;
                    }
                    for b in 0..self.nb {
                        let src = &dt[((b * t + ti) * n + j) * BK..((b * t + ti) * n + j + 1) * BK];
                        let dst = &mut buf[(b * n + j) * BK..(b * n + j + 1) * BK];
                        for (d, v) in dst.iter_mut().zip(src) {
                            *d += sv * *v;
                        }
                    }
                }
            }
        }
    }

    fn init_patch(&self, s: &mut Scratch, p: usize, y0: usize, x0: usize) {
        let n = self.n;
        let m = self.m;
        let mut nsq = 0f64;
        for y in 0..m {
            for x in 0..m {
                let v = self.coded[[y0 + y, x0 + x]];
                s.y[p * n + y * m + x] = v;
                s.r[p * n + y * m + x] = v;
                nsq += (v as f64) * (v as f64);
            }
        }
        // A sparsity-limited rule runs on while any residual is left.
        s.eps[p] = self.rule.residual_sq_bound(nsq).unwrap_or(0.0);
        s.nsel[p] = 0;
        s.rnorm[p] = nsq;
    }

    /// Runs OMP in lock-step for patches `0..g` of the scratch, whose rows are at `blocks[b·bstride + offs]`.
    fn omp_group(
        &self,
        s: &mut Scratch,
        g: usize,
        blocks: &[f32],
        filters: Filters<'_>,
        bstride: usize,
    ) -> Stats {
        let Filters { half, fp16, .. } = filters;
        let n = self.n;
        let cap = self.sparsity;
        let mut stats = Stats::default();
        s.active.clear();
        for p in 0..g {
            if s.rnorm[p] > s.eps[p] && s.rnorm[p] > 0.0 {
                s.active.push(p as u32);
            }
        }
        let mut first = true;
        while !s.active.is_empty() {
            for &p in &s.active {
                s.best[p as usize] = (0.0, u32::MAX);
            }
            stats.passes += s.active.len() as u64;
            let pass = Pass {
                g: s.g,
                blocks,
                bstride,
                nb: self.nb,
                n,
                cap,
                offs: &s.offs,
                r: &s.r,
                sel: &s.sel,
                nsel: &s.nsel,
                active: &s.active,
            };
            #[cfg(target_arch = "x86_64")]
            let half_sweep = !first && !half.is_empty();
            #[cfg(not(target_arch = "x86_64"))]
            let half_sweep = {
                let _ = fp16;
                false
            };
            // The AVX2 filter also runs the first sweep, bounding the column norms from its table.
            if !half.is_empty() && self.isa.bf16_filters() {
                // ‖r‖ of each active patch, once per sweep rather than once per block.
                for (ai, &p) in s.active.iter().enumerate() {
                    s.rn[ai] = s.rnorm[p as usize].max(0.0).sqrt() as f32;
                }
                let h = HalfInputs {
                    half,
                    r16: &[],
                    offs_act: &[],
                    rnorm: &s.rnorm,
                    sinvn: &[],
                    smax: &[],
                    sinv16: &[],
                    rn: &s.rn,
                };
                let norms = Norms {
                    invn: &mut s.invn,
                    lazy: Some((&mut s.sinvn, &mut s.kap)),
                };
                // The later sweeps read the 8-bit table where there is one and every residual fits it.
                #[cfg(target_arch = "x86_64")]
                let q8 = filters.q8.filter(|q| {
                    !first
                        && quantise_residuals(
                            &s.active,
                            n,
                            &s.r,
                            &s.offs,
                            &q.scale,
                            &s.rn,
                            if self.isa == Isa::Vnni {
                                R_MAX_VNNI
                            } else {
                                R_MAX_AVX2
                            },
                            &mut s.rq8,
                            &mut s.offs8,
                            &mut s.meta8,
                        )
                });
                let (best, bup, lb, cands) = (&mut s.best, &mut s.bup, &mut s.lb, &mut s.cands);
                #[cfg(target_arch = "x86_64")]
                // SAFETY: `half` (and `q8`) are only built for the AVX2 and VNNI kernels when AVX2 and
                // FMA were checked (and for VNNI, which `self.isa` names, AVX-512F, BW and VNNI); the
                // first sweep comes before any other.
                unsafe {
                    if let Some(q8) = q8 {
                        stats.int8_passes += s.active.len() as u64;
                        let q = Q8Inputs {
                            q8: &q8.bytes,
                            rq: &s.rq8,
                            offs8: &s.offs8,
                            meta: &s.meta8,
                        };
                        if self.isa == Isa::Vnni {
                            pass.run_vnni_i8(q, norms, best, bup, lb, cands)
                        } else {
                            pass.run_avx2_i8(q, norms, best, bup, lb, cands)
                        }
                    } else if first && self.isa == Isa::Vnni {
                        pass.run_vnni_first(h, norms, best, bup, lb, cands)
                    } else if first {
                        pass.run_avx2_half::<true>(h, norms, best, bup, lb, cands)
                    } else {
                        pass.run_avx2_half::<false>(h, norms, best, bup, lb, cands)
                    }
                };
                #[cfg(not(target_arch = "x86_64"))]
                let _ = (h, norms, best, bup, lb, cands);
            } else if half_sweep {
                #[cfg(target_arch = "x86_64")]
                if fp16 {
                    // SAFETY: `half` is only built for the AVX-512 kernels, when AVX-512F was checked, and
                    // `fp16` only for the AVX512-FP16 kernel, when AVX512-FP16 and AVX512-BW were.
                    unsafe {
                        super::kernels::fp16::half_residuals(
                            &s.active,
                            n,
                            &s.r,
                            &s.rnorm,
                            &s.offs,
                            &mut s.r16,
                            &mut s.offs_act,
                            &mut s.rn,
                        );
                        pass.run_avx512_half::<true>(
                            HalfInputs {
                                half,
                                r16: &s.r16,
                                offs_act: &s.offs_act,
                                rnorm: &s.rnorm,
                                sinvn: &s.sinvn,
                                smax: &s.smax,
                                sinv16: &s.sinv16,
                                rn: &s.rn,
                            },
                            &mut s.invn,
                            &mut s.best,
                            &mut s.bup,
                            &mut s.lb,
                            HalfBuffers {
                                cands: &mut s.cands,
                                acc16: &mut s.acc16,
                                out16: &mut s.out16,
                                out32: &mut s.out32,
                            },
                        )
                    };
                } else {
                    // SAFETY: `half` is built for the AVX-512 kernels only when AVX-512F was checked.
                    unsafe {
                        pass.run_avx512_half::<false>(
                            HalfInputs {
                                half,
                                r16: &[],
                                offs_act: &[],
                                rnorm: &s.rnorm,
                                sinvn: &s.sinvn,
                                smax: &s.smax,
                                sinv16: &[],
                                rn: &[],
                            },
                            &mut s.invn,
                            &mut s.best,
                            &mut s.bup,
                            &mut s.lb,
                            HalfBuffers {
                                cands: &mut s.cands,
                                acc16: &mut [],
                                out16: &mut [],
                                out32: &mut [],
                            },
                        )
                    };
                }
            } else {
                // The first sweep also fills the square roots of the norms that the half-precision sweeps
                // read (while each block's norms are in the cache).
                let roots = Roots {
                    full: &mut s.sinvn,
                    half: &mut s.sinv16,
                    smax: &mut s.smax,
                };
                pass.run(self.isa, first, &mut s.best, &mut s.invn, roots);
            }
            first = false;
            // OMP update for every active patch.
            // The selected columns are read from tables far larger than the caches: their rows are
            // prefetched a few patches ahead. The patches that go on are kept in place, in order (slot
            // `kept <= i`, so the entries still to be read are untouched).
            let mut active = std::mem::take(&mut s.active);
            let mut kept = 0;
            for i in 0..active.len() {
                if let Some(&q) = active.get(i + 4) {
                    let kk = s.best[q as usize].1;
                    if kk != u32::MAX {
                        let (b, lane) = (kk as usize / BK, kk as usize % BK);
                        let q = q as usize;
                        for &o in &s.offs[q * n..(q + 1) * n] {
                            prefetch(&blocks[b * bstride + o as usize + lane]);
                        }
                    }
                }
                let p = active[i];
                if self.omp_update(s, p as usize, blocks, bstride) {
                    active[kept] = p;
                    kept += 1;
                }
            }
            active.truncate(kept);
            s.active = active;
        }
        for p in 0..g {
            stats.atoms += s.nsel[p] as u64;
        }
        stats
    }

    /// Adds the best atom of patch `p` (if any), re-solves the least squares, updates the residual. Returns
    /// whether the patch goes on.
    #[allow(clippy::needless_range_loop)] // triangular solves read clearer with indices
    fn omp_update(&self, s: &mut Scratch, p: usize, blocks: &[f32], bstride: usize) -> bool {
        let n = self.n;
        let cap = self.sparsity;
        let (score, kk) = s.best[p];
        let i = s.nsel[p] as usize;
        if kk == u32::MAX || score as f64 <= 1e-12 * s.rnorm[p] {
            return false;
        }
        let kk = kk as usize;
        let (b, lane) = (kk / BK, kk % BK);
        // The column, normalised, in f64.
        let col = &mut s.cols[(p * cap + i) * n..(p * cap + i + 1) * n];
        let mut nu2 = 0f64;
        for j in 0..n {
            let v = blocks[b * bstride + s.offs[p * n + j] as usize + lane] as f64;
            col[j] = v;
            nu2 += v * v;
        }
        if nu2 <= MIN_COLUMN_NORM_SQ as f64 {
            return false;
        }
        let nu = nu2.sqrt();
        col.iter_mut().for_each(|v| *v /= nu);
        // Cholesky update: L w = Â_Iᵀ â, d = 1 - wᵀw.
        let lbase = p * cap * cap;
        let cols_p = &s.cols[p * cap * n..(p * cap + i + 1) * n];
        let (prev, newc) = cols_p.split_at(i * n);
        let mut wsq = 0f64;
        for a in 0..i {
            let g: f64 = prev[a * n..(a + 1) * n]
                .iter()
                .zip(newc)
                .map(|(x, y)| x * y)
                .sum();
            let mut v = g;
            for c in 0..a {
                v -= s.chol[lbase + a * cap + c] * s.chol[lbase + i * cap + c];
            }
            v /= s.chol[lbase + a * cap + a];
            s.chol[lbase + i * cap + a] = v;
            wsq += v * v;
        }
        let d = 1.0 - wsq;
        if d <= 1e-10 {
            return false;
        }
        s.chol[lbase + i * cap + i] = d.sqrt();
        let ybase = p * n;
        let rhs: f64 = newc
            .iter()
            .zip(&s.y[ybase..ybase + n])
            .map(|(c, &y)| c * y as f64)
            .sum();
        s.rhs[p * cap + i] = rhs;
        s.sel[p * cap + i] = kk as u32;
        s.nu[p * cap + i] = nu;
        s.invn[(b * s.g + p) * BK + lane] = 0.0;
        if let Some(v) = s.sinvn.get_mut((b * s.g + p) * BK + lane) {
            *v = 0.0;
        }
        if let Some(v) = s.sinv16.get_mut((b * s.g + p) * BK + lane) {
            *v = 0;
        }
        let nsel = i + 1;
        s.nsel[p] = nsel as u8;
        // Solve L Lᵀ γ = rhs.
        let gam = &mut s.gamma[..nsel];
        for a in 0..nsel {
            let mut v = s.rhs[p * cap + a];
            for c in 0..a {
                v -= s.chol[lbase + a * cap + c] * gam[c];
            }
            gam[a] = v / s.chol[lbase + a * cap + a];
        }
        for a in (0..nsel).rev() {
            let mut v = gam[a];
            for c in a + 1..nsel {
                v -= s.chol[lbase + c * cap + a] * gam[c];
            }
            gam[a] = v / s.chol[lbase + a * cap + a];
        }
        // Residual.
        let mut rn = 0f64;
        let cols_p = &s.cols[p * cap * n..(p * cap + nsel) * n];
        for j in 0..n {
            let mut v = s.y[ybase + j] as f64;
            for a in 0..nsel {
                v -= gam[a] * cols_p[a * n + j];
            }
            s.r[ybase + j] = v as f32;
            rn += v * v;
        }
        s.rnorm[p] = rn;
        for a in 0..nsel {
            s.alpha[p * cap + a] = gam[a] / s.nu[p * cap + a];
        }
        nsel < cap && rn > s.eps[p]
    }
}

/// The filter tables a band's sweeps may read (empty or `None` where there is none).
#[derive(Clone, Copy)]
pub(crate) struct Filters<'a> {
    /// The half-precision table.
    half: &'a [u16],
    /// Whether the later sweeps multiply in half precision (AVX512-FP16).
    fp16: bool,
    /// The 8-bit table of the AVX2 filter's later sweeps.
    #[cfg(target_arch = "x86_64")]
    q8: Option<&'a Q8Table>,
}

impl Filters<'_> {
    /// No filter: exact sweeps only.
    const NONE: Filters<'static> = Filters {
        half: &[],
        fp16: false,
        #[cfg(target_arch = "x86_64")]
        q8: None,
    };
}

/// Per-thread working memory, reused across rows of patches.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct Scratch {
    offs: Vec<u32>,
    y: Vec<f32>,
    r: Vec<f32>,
    /// The residuals of the active patches scaled to unit norm, in IEEE half precision, each value twice
    /// (one 32-bit broadcast fills a vector), `[active patch][j]` (the AVX512-FP16 sweep).
    r16: Vec<u32>,
    /// The row offsets `offs` of the active patches, `[active patch][j]` (the AVX512-FP16 sweep).
    offs_act: Vec<u32>,
    /// Per active patch, its 64 half-precision partial correlations with the block in use (the AVX512-FP16
    /// sweep).
    acc16: Vec<Acc16>,
    /// Per (block, active patch) and part of the block, `[block][active][part]` (one part for the AVX-512
    /// filters, four quarters for the AVX2 one): an upper bound on the part's best score (half-precision
    /// sweeps).
    bup: Vec<f32>,
    /// Per active patch: a lower bound on the best score of the sweep.
    lb: Vec<f32>,
    eps: Vec<f64>,
    rnorm: Vec<f64>,
    nsel: Vec<u8>,
    sel: Vec<u32>,
    alpha: Vec<f64>,
    nu: Vec<f64>,
    rhs: Vec<f64>,
    cols: Vec<f64>,
    chol: Vec<f64>,
    gamma: Vec<f64>,
    best: Vec<(f32, u32)>,
    /// Inverse squared column norms `1/ν²`, `[block][patch][lane]` (0 for invisible or selected atoms).
    invn: LineBuf<f32>,
    /// `√invn`, filled after the first sweep for the half-precision sweeps; with the AVX2 filter an upper
    /// bound on it where `kap` is not 1.
    sinvn: LineBuf<f32>,
    /// With the AVX2 filter, `κ` per (block, patch), `[block][patch]`: `κ·sinvn ≤ √invn`, 1 where `invn` and
    /// `sinvn` are exact ([`Norms`]).
    kap: Vec<f32>,
    /// `√invn` in half precision (the AVX512-FP16 sweep, instead of `sinvn`).
    sinv16: LineBuf<u16>,
    /// The largest `√invn` of each (block, patch), `[block][patch]`, filled with `sinvn` or `sinv16`.
    smax: Vec<f32>,
    /// `‖r‖` per active patch (the AVX512-FP16 and AVX2 half-precision sweeps).
    rn: Vec<f32>,
    /// Per active patch, the largest approximate normalised correlation of the block in use, in half
    /// precision and in f32 (the AVX512-FP16 sweep; padded to whole vectors).
    out16: Vec<u16>,
    out32: Vec<f32>,
    /// The quantised residuals of the active patches, four to a word, `[active][group]` (the 8-bit filter).
    #[cfg(target_arch = "x86_64")]
    rq8: Vec<u32>,
    /// The row offsets of the active patches padded to whole groups, `[active][group·4]` (the 8-bit
    /// filter).
    #[cfg(target_arch = "x86_64")]
    offs8: Vec<u32>,
    /// Per active patch, the scale and margins of its quantised residual (the 8-bit filter).
    #[cfg(target_arch = "x86_64")]
    meta8: Vec<Q8Patch>,
    /// Patches in the current group (the stride of `invn`).
    g: usize,
    active: Vec<u32>,
    /// The blocks to recompute exactly in a half-precision sweep.
    cands: Vec<(u32, u32)>,
    est: Vec<f32>,
    direct: LineBuf<f32>,
}

/// Which of [`Scratch`]'s buffers a problem needs: [`Scratch::new`] allocates them and [`Scratch::bytes`]
/// counts them.
#[derive(Clone, Copy)]
pub(crate) struct ScratchShape {
    /// Pixels per patch, atoms per patch at most, sub-frames, blocks of atoms, patches solved together.
    pub(crate) n: usize,
    pub(crate) cap: usize,
    pub(crate) t: usize,
    pub(crate) nb: usize,
    pub(crate) g: usize,
    /// The direct path (rows formed per patch) rather than the table.
    pub(crate) direct: bool,
    /// A half-precision copy of the table, and whether the later sweeps multiply in half precision.
    pub(crate) half: bool,
    pub(crate) fp16: bool,
    /// The AVX2 kernel's filters (`Isa::bf16_filters`), and with them the 8-bit table.
    pub(crate) bf16: bool,
    pub(crate) q8: bool,
}

impl Scratch {
    /// The bytes [`Scratch::new`] allocates for a problem of this shape, with room for every (block, patch)
    /// pair of a sweep in the candidate list (`cands`, which grows as needed).
    pub(crate) fn bytes(sh: ScratchShape) -> u128 {
        let ScratchShape {
            n,
            cap,
            t,
            nb,
            g,
            direct,
            half,
            fp16,
            bf16,
            q8,
        } = sh;
        let (n, cap, t, nb, g) = (n as u128, cap as u128, t as u128, nb as u128, g as u128);
        let (bk, quarters, line) = (BK as u128, QUARTERS as u128, 64u128);
        // Rows per group of the 8-bit kernels (int8::GROUP).
        let groups = n.div_ceil(4);
        let pick = |on: bool, b: u128| if on { b } else { 0 };
        // offs, y, r, r16, offs_act (4 bytes per patch pixel); acc16; bup; lb, rnorm, eps, nsel, best, rn.
        let per_patch = 5 * 4 * g * n
            + g * 2 * bk
            + g * nb * quarters * 4
            + g * (4 + 8 + 8 + 1 + 8 + 4)
            // sel, alpha, nu, rhs; cols; chol.
            + g * cap * (4 + 8 + 8 + 8)
            + g * cap * n * 8
            + g * cap * cap * 8
            // invn, and sinvn / kap / sinv16 / smax as the filters need them.
            + g * nb * bk * 4
            + line
            + pick(half && !fp16, g * nb * bk * 4 + line)
            + pick(half && !fp16 && bf16, g * nb * quarters * 4)
            + pick(half && fp16, g * nb * bk * 2 + line)
            + pick(half && !bf16, g * nb * 4)
            // out16, out32; rq8, offs8, meta8; active; cands; gamma, est.
            + g.next_multiple_of(16) * (2 + 4)
            + pick(q8, g * groups * 4 + g * groups * 4 * 4 + g * 16)
            + g * 4
            + g * nb * 8
            + cap * 8
            + t * n * 4;
        per_patch + pick(direct, nb * n * bk * 4 + line)
    }

    /// Which buffers the problem `pb` needs, with `g` patches solved together.
    fn shape(pb: &Problem<'_>, g: usize) -> ScratchShape {
        let (direct, half, fp16, q8) = match &pb.rows {
            Rows::Direct { .. } => (true, false, false, false),
            Rows::Table {
                half,
                fp16,
                #[cfg(target_arch = "x86_64")]
                q8,
                ..
            } => {
                #[cfg(target_arch = "x86_64")]
                let q8 = q8.is_some();
                #[cfg(not(target_arch = "x86_64"))]
                let q8 = false;
                (false, !half.is_empty(), *fp16, q8)
            }
        };
        ScratchShape {
            n: pb.n,
            cap: pb.sparsity,
            t: pb.mask.dim().0,
            nb: pb.nb,
            g,
            direct,
            half,
            fp16,
            bf16: pb.isa.bf16_filters(),
            q8,
        }
    }

    fn new(pb: &Problem<'_>, g: usize) -> Self {
        let sh = Scratch::shape(pb, g);
        let (n, cap, t, nb) = (sh.n, sh.cap, sh.t, sh.nb);
        let direct = if sh.direct {
            LineBuf::<f32>::zeroed(nb * n * BK)
        } else {
            LineBuf::default()
        };
        #[cfg(target_arch = "x86_64")]
        let q8 = sh.q8;
        Scratch {
            offs: vec![0; g * n],
            y: vec![0.0; g * n],
            r: vec![0.0; g * n],
            r16: vec![0; g * n],
            offs_act: vec![0; g * n],
            acc16: vec![Acc16([0; BK]); g],
            bup: vec![0.0; g * nb * QUARTERS],
            lb: vec![0.0; g],
            eps: vec![0.0; g],
            rnorm: vec![0.0; g],
            nsel: vec![0; g],
            sel: vec![0; g * cap],
            alpha: vec![0.0; g * cap],
            nu: vec![0.0; g * cap],
            rhs: vec![0.0; g * cap],
            cols: vec![0.0; g * cap * n],
            chol: vec![0.0; g * cap * cap],
            gamma: vec![0.0; cap],
            best: vec![(0.0, u32::MAX); g],
            invn: LineBuf::<f32>::zeroed(g * nb * BK),
            sinvn: if sh.half && !sh.fp16 {
                LineBuf::<f32>::zeroed(g * nb * BK)
            } else {
                LineBuf::default()
            },
            kap: if sh.half && !sh.fp16 && sh.bf16 {
                vec![0f32; g * nb * QUARTERS]
            } else {
                Vec::new()
            },
            sinv16: if sh.half && sh.fp16 {
                LineBuf::<u16>::zeroed(g * nb * BK)
            } else {
                LineBuf::default()
            },
            rn: vec![0.0; g],
            out16: vec![0; g.next_multiple_of(16)],
            out32: vec![0.0; g.next_multiple_of(16)],
            smax: if sh.half && !sh.bf16 {
                vec![0f32; g * nb]
            } else {
                Vec::new()
            },
            #[cfg(target_arch = "x86_64")]
            rq8: if q8 {
                vec![0; g * n.div_ceil(GROUP)]
            } else {
                Vec::new()
            },
            #[cfg(target_arch = "x86_64")]
            offs8: if q8 {
                vec![0; g * n.div_ceil(GROUP) * GROUP]
            } else {
                Vec::new()
            },
            #[cfg(target_arch = "x86_64")]
            meta8: if q8 {
                vec![Q8Patch::default(); g]
            } else {
                Vec::new()
            },
            g,
            active: Vec::with_capacity(g),
            cands: Vec::new(),
            est: vec![0.0; t * n],
            direct,
        }
    }
}
