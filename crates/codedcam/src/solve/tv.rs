//! 2D total-variation denoisers used by GAP-TV, each applied to one sub-frame `(H, W)`.
//!
//! * [`denoise_clipping`]: the iterative-clipping denoiser of the MATLAB PnP-SCI code (`TV_denoising.m`):
//!   dual variables for the horizontal and vertical forward differences, step `1/α` with `α = 5`, clipped to
//!   `±w/2`, the two directions averaged (an anisotropic heuristic);
//! * [`denoise_chambolle`]: Chambolle's projection algorithm as in scikit-image's `denoise_tv_chambolle`
//!   (isotropic, `τ = 1/4`, stopping on the relative change of the energy, threshold `2e-4`); its dual update
//!   `p ← (p − τ g) / (1 + τ|g|/w)` is computed as `(p − τ g) · 1/(1 + (τ/w)|g|)`, one division per pixel
//!   instead of three (the same map, rounded differently: within a few units in the last place).
//!
//! Both start their dual variables at zero on every call, as the references do. The working memory is a
//! [`TvScratch`] the caller keeps, so repeated calls do not allocate.
//!
//! Each iteration is one fused sweep over the frame (row `y + 1` of `u` is made just before the duals of row
//! `y` are updated), in 8-wide lanes: AVX2 intrinsics where the processor has them, loops the compiler
//! vectorises otherwise. Both builds run the same IEEE operations in the same order as the plain two-pass
//! loops, so the frames are bitwise those of the plain loops; only the f64 energy sums of Chambolle's
//! stopping rule are summed in 8 fixed lanes (pixel `x` of a row in lane `x mod 8`) instead of serially (a
//! change of rounding, about 1e-16 relative, in a quantity compared against a threshold of 2e-4).

use crate::{Error, Result};
use ndarray::{ArrayView2, ArrayViewMut2};

/// The clipping denoiser's step parameter `α` (the dual step is `1/α`).
///
/// ```
/// assert_eq!(codedcam::solve::tv::CLIP_ALPHA, 5.0);
/// ```
pub const CLIP_ALPHA: f32 = 5.0;
/// The Chambolle denoiser's relative energy-change threshold.
///
/// ```
/// assert!(codedcam::solve::tv::CHAMBOLLE_EPS > 0.0);
/// ```
pub const CHAMBOLLE_EPS: f32 = 2e-4;

/// Working memory of the TV denoisers for one `(H, W)` frame.
///
/// ```
/// let s = codedcam::solve::tv::TvScratch::new(4, 5);
/// assert_eq!(s.dim(), (4, 5));
/// ```
#[derive(Debug, Clone, Default)]
pub struct TvScratch {
    h: usize,
    w: usize,
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
    d: Vec<f32>,
    /// The `u` rows of the fused Chambolle iterations, and the duals before a fused pass (warm starts).
    ring: Vec<f32>,
    backup0: Vec<f32>,
    backup1: Vec<f32>,
    warm: bool,
    primed: bool,
}

impl TvScratch {
    /// Scratch for `h × w` frames.
    ///
    /// ```
    /// let s = codedcam::solve::tv::TvScratch::new(2, 3);
    /// assert_eq!(s.dim(), (2, 3));
    /// ```
    pub fn new(h: usize, w: usize) -> Self {
        let n = h * w;
        TvScratch {
            h,
            w,
            // The copies of a strided input and output are made only for such frames (GAP-TV's are
            // contiguous): untouched memory is not faulted in.
            a: Vec::new(),
            b: vec![0.0; n],
            c: vec![0.0; n],
            d: Vec::new(),
            ring: Vec::new(),
            backup0: Vec::new(),
            backup1: Vec::new(),
            warm: false,
            primed: false,
        }
    }

    /// With `warm` set, the dual variables carry over from one call to the next (a warm start) instead of
    /// starting at zero, as the reference denoisers do.
    ///
    /// ```
    /// let mut s = codedcam::solve::tv::TvScratch::new(4, 4);
    /// s.set_warm_start(true);
    /// assert!(s.warm_start());
    /// ```
    pub fn set_warm_start(&mut self, warm: bool) {
        self.warm = warm;
    }

    /// Whether the duals carry over between calls.
    ///
    /// ```
    /// assert!(!codedcam::solve::tv::TvScratch::new(4, 4).warm_start());
    /// ```
    pub fn warm_start(&self) -> bool {
        self.warm
    }

    /// Whether the duals should be reset for this call; marks them as in use.
    fn reset_duals(&mut self) -> bool {
        let reset = !(self.warm && self.primed);
        self.primed = true;
        reset
    }

    /// The frame size this scratch serves.
    ///
    /// ```
    /// assert_eq!(codedcam::solve::tv::TvScratch::new(7, 1).dim(), (7, 1));
    /// ```
    pub fn dim(&self) -> (usize, usize) {
        (self.h, self.w)
    }

    fn ensure(&mut self, h: usize, w: usize) {
        if self.h != h || self.w != w {
            let warm = self.warm;
            *self = TvScratch::new(h, w);
            self.warm = warm;
        }
    }
}

/// The buffers of one denoiser call: the input frame and the output `u` as flat row-major slices (borrowed
/// from the caller's arrays when they are contiguous, otherwise copied through the scratch), and the two
/// dual buffers.
struct Frame<'a> {
    f: &'a [f32],
    d1: &'a mut [f32],
    d2: &'a mut [f32],
    u: &'a mut [f32],
    ring: &'a mut Vec<f32>,
    backup0: &'a mut Vec<f32>,
    backup1: &'a mut Vec<f32>,
    /// Whether the duals were reset for this call.
    reset: bool,
}

impl TvScratch {
    /// The common start of both denoisers: sizes the buffers for `f`, resets the two dual buffers unless
    /// warm-starting, and sets `u = f`. `u` is `out` itself when `out` is contiguous.
    /// With `lazy` (Chambolle's first sweep writes every dual and reads `f` for `u`), the duals are not
    /// zeroed nor `u` set here.
    fn frame<'a>(
        &'a mut self,
        f: &'a ArrayView2<'_, f32>,
        out: &'a mut ArrayViewMut2<'_, f32>,
        lazy: bool,
    ) -> Frame<'a> {
        let (h, w) = f.dim();
        self.ensure(h, w);
        let reset = self.reset_duals();
        let TvScratch {
            a: fcopy,
            b: d1,
            c: d2,
            d: ucopy,
            ring,
            backup0,
            backup1,
            ..
        } = self;
        let f: &[f32] = match f.as_slice() {
            Some(s) => s,
            None => {
                fcopy.resize(h * w, 0.0);
                for (d, v) in fcopy.iter_mut().zip(f.iter()) {
                    *d = *v;
                }
                fcopy
            }
        };
        if reset && !lazy {
            d1.fill(0.0);
            d2.fill(0.0);
        }
        let u: &mut [f32] = match out.as_slice_mut() {
            Some(s) => s,
            None => {
                ucopy.resize(h * w, 0.0);
                ucopy
            }
        };
        if !lazy {
            u.copy_from_slice(f);
        }
        Frame {
            f,
            d1,
            d2,
            u,
            ring,
            backup0,
            backup1,
            reset,
        }
    }
}

/// Copies `u` into `out` unless `u` is `out` itself (a contiguous `out`).
fn finish(scratch: &TvScratch, out: &mut ArrayViewMut2<'_, f32>) {
    if out.as_slice_mut().is_none() {
        for (o, v) in out.iter_mut().zip(&scratch.d) {
            *o = *v;
        }
    }
}

fn check(f: &ArrayView2<'_, f32>, out: &ArrayViewMut2<'_, f32>, weight: f32) -> Result<()> {
    if f.dim() != out.dim() {
        return Err(Error::shape(
            "TV output frame",
            &[f.dim().0, f.dim().1],
            &[out.dim().0, out.dim().1],
        ));
    }
    if !(weight.is_finite() && weight >= 0.0) {
        return Err(Error::param(
            "tvweight",
            format!("must be finite and non-negative, got {weight}"),
        ));
    }
    Ok(())
}

/// Iterative-clipping TV denoising of frame `f` with weight `weight` and `iterations` iterations, into `out`.
///
/// `u = f − (D_hᵀ z_h + D_vᵀ z_v)/2`, then `z ← clip(z + D u/α, w/2)` for both directions; returns the
/// last `u`. With weight 0 the output equals the input.
///
/// ```
/// use codedcam::solve::tv::{denoise_clipping, TvScratch};
/// let f = ndarray::Array2::from_shape_fn((8, 8), |(y, x)| ((y + x) % 2) as f32);
/// let mut out = ndarray::Array2::zeros((8, 8));
/// let mut s = TvScratch::new(8, 8);
/// denoise_clipping(f.view(), 0.5, 10, out.view_mut(), &mut s).unwrap();
/// let tv = |a: &ndarray::Array2<f32>| (0..8).flat_map(|y| (0..7).map(move |x| (y, x)))
///     .map(|(y, x)| (a[[y, x + 1]] - a[[y, x]]).abs()).sum::<f32>();
/// assert!(tv(&out) < tv(&f));
/// ```
pub fn denoise_clipping(
    f: ArrayView2<'_, f32>,
    weight: f32,
    iterations: usize,
    mut out: ArrayViewMut2<'_, f32>,
    scratch: &mut TvScratch,
) -> Result<()> {
    check(&f, &out, weight)?;
    let w = f.dim().1;
    let fr = scratch.frame(&f, &mut out, false);
    let clip = weight / 2.0;
    for _ in 0..iterations {
        kernels::clipping_sweep(fr.f, fr.d1, fr.d2, fr.u, w, clip);
    }
    finish(scratch, &mut out);
    Ok(())
}

/// Chambolle TV denoising (scikit-image's `denoise_tv_chambolle`, 2D), weight `weight`, at most
/// `iterations` iterations, into `out`.
///
/// ```
/// use codedcam::solve::tv::{denoise_chambolle, TvScratch};
/// let f = ndarray::Array2::from_shape_fn((8, 8), |(y, x)| ((y * 3 + x) % 2) as f32);
/// let mut out = ndarray::Array2::zeros((8, 8));
/// denoise_chambolle(f.view(), 0.3, 50, out.view_mut(), &mut TvScratch::new(8, 8)).unwrap();
/// assert!((out.sum() - f.sum()).abs() < 1e-3); // TV denoising keeps the mean
/// assert!(out.iter().zip(f.iter()).any(|(a, b)| (a - b).abs() > 0.05));
/// ```
pub fn denoise_chambolle(
    f: ArrayView2<'_, f32>,
    weight: f32,
    iterations: usize,
    mut out: ArrayViewMut2<'_, f32>,
    scratch: &mut TvScratch,
) -> Result<()> {
    check(&f, &out, weight)?;
    let (h, w) = f.dim();
    let lazy = weight != 0.0 && iterations > 0 && h * w > 0;
    let fr = scratch.frame(&f, &mut out, lazy);
    if lazy {
        let size = (h * w) as f64;
        let energy = |(e, tvsum): (f64, f64)| (e + weight as f64 * tvsum) / size;
        // The stopping rule on the energy of iteration i: true to stop there.
        let stops = |i: usize, e: f64, e_init: &mut f64, e_prev: &mut f64| -> bool {
            if i == 0 {
                (*e_init, *e_prev) = (e, e);
                false
            } else if (*e_prev - e).abs() < CHAMBOLLE_EPS as f64 * *e_init {
                true
            } else {
                *e_prev = e;
                false
            }
        };
        let (mut e_init, mut e_prev) = (0f64, 0f64);
        let mut u_set = false;
        let mut i = 0;
        let mut energies = [(0f64, 0f64); kernels::MAX_FUSED];
        'outer: while i < iterations {
            // Up to MAX_FUSED iterations in one pass (see kernels::chambolle_pass), then the stopping rule
            // on each of their energies. Should it stop inside the pass, the pass is undone (the duals
            // restored from before it, or reset when it started from zero) and replayed one sweep at a
            // time up to the stopping iteration: the result is the iteration-by-iteration one.
            let k = (iterations - i).min(kernels::MAX_FUSED);
            let fresh = i == 0 && fr.reset;
            let first = i;
            if k > 1 {
                if !fresh {
                    fr.backup0.clear();
                    fr.backup0.extend_from_slice(fr.d1);
                    fr.backup1.clear();
                    fr.backup1.extend_from_slice(fr.d2);
                }
                let es = &mut energies[..k];
                kernels::chambolle_pass(fr.f, fr.d1, fr.d2, fr.u, w, weight, fresh, fr.ring, es);
                let stop =
                    (0..k).find(|&j| stops(first + j, energy(es[j]), &mut e_init, &mut e_prev));
                match stop {
                    Some(j) if j + 1 < k => {
                        // From zero duals, the replay's first sweep writes every dual without reading
                        // them; otherwise the duals are put back as they were before the pass.
                        if !fresh {
                            fr.d1.copy_from_slice(fr.backup0);
                            fr.d2.copy_from_slice(fr.backup1);
                        }
                        for jj in 0..=j {
                            let update_u = first + jj > 0 || !fr.reset;
                            kernels::chambolle_sweep(fr.f, fr.d1, fr.d2, fr.u, w, weight, update_u);
                        }
                        u_set = true;
                        break 'outer;
                    }
                    Some(_) => {
                        u_set = true;
                        break 'outer;
                    }
                    None => {
                        u_set = true;
                        i += k;
                    }
                }
            } else {
                // One sweep: u = f + d (d the divergence-like term of p, as scikit-image; E = ‖d‖²), then
                // p ← (p − τ g)/(1 + τ/w |g|) with g the forward differences of u (zero on the last
                // row/column).
                let update_u = !fresh;
                let es = kernels::chambolle_sweep(fr.f, fr.d1, fr.d2, fr.u, w, weight, update_u);
                u_set |= update_u;
                if stops(i, energy(es), &mut e_init, &mut e_prev) {
                    break;
                }
                i += 1;
            }
        }
        if !u_set {
            fr.u.copy_from_slice(fr.f);
        }
    }
    finish(scratch, &mut out);
    Ok(())
}

/// The fused row loops of the two denoisers, in lanes the compiler vectorises: compiled once for the
/// baseline target and once with AVX2 + FMA, chosen at run time ([`crate::cpu::Features`]); the environment
/// variable `CODEDCAM_KERNEL=portable` forces the baseline build. Neither build contracts a multiply and an
/// add into one FMA where that would change a rounding (the one FMA, `d² + acc` in f64, rounds once as the
/// add does, `d²` of an f32 being exact in f64), and the sums run in the same fixed lanes in both, so both
/// give bitwise the same result.
pub(crate) mod kernels {
    use crate::cpu::{Features, Kernel};
    use std::sync::OnceLock;

    /// The lanes of the f64 energy sums (fixed, so that every build and thread count sums alike).
    pub(crate) const LANES: usize = 8;

    /// The step of Chambolle's projection in 2D.
    pub(crate) const TAU: f32 = 0.25;

    /// `τ / weight`, the factor of `|g|` in the denominator of Chambolle's dual update
    /// `p ← (p − τ g) · 1/(1 + (τ/weight)|g|)`: one division per pixel instead of scikit-image's three
    /// (`(p − τ g) / (1 + τ|g|/weight)`), which differs from it only by rounding.
    #[inline(always)]
    pub(crate) fn dual_scale(weight: f32) -> f32 {
        TAU / weight
    }

    /// Whether the AVX2 + FMA build runs (detected once).
    pub(crate) fn simd() -> bool {
        static SIMD: OnceLock<bool> = OnceLock::new();
        *SIMD.get_or_init(|| {
            Features::get().avx2_fma && !matches!(Kernel::from_env(), Ok(Some(Kernel::Portable)))
        })
    }

    /// Sums the lanes in a fixed order.
    #[inline(always)]
    pub(crate) fn lane_sum(acc: &[f64; LANES]) -> f64 {
        acc.iter().sum()
    }

    /// `u = f + d` on one row, `d = −p0 − p1 + p0(row above) + p1(left)` (the terms that fall outside the
    /// frame left out); adds `d²` to `acc`, pixel `x` to lane `x mod 8`.
    #[inline(always)]
    fn chambolle_u_row<const SIMD: bool, const UP: bool>(
        f: &[f32],
        p0: &[f32],
        p1: &[f32],
        p0_up: &[f32],
        u: &mut [f32],
        acc: &mut [f64; LANES],
    ) {
        let w = u.len();
        let (f, p0, p1) = (&f[..w], &p0[..w], &p1[..w]);
        let p0_up = if UP { &p0_up[..w] } else { p0_up };
        #[allow(unused_mut)]
        let mut x = 0;
        #[cfg(target_arch = "x86_64")]
        if SIMD {
            // SAFETY: `SIMD` is set only in the build that runs on processors with AVX2 and FMA.
            x = unsafe { avx2::chambolle_u_chunks::<UP>(f, p0, p1, p0_up, u, acc) };
        }
        while x < w {
            for (j, a) in acc.iter_mut().enumerate().take(w - x) {
                let k = x + j;
                let mut d = -p0[k] - p1[k];
                if UP {
                    d += p0_up[k];
                }
                if k > 0 {
                    d += p1[k - 1];
                }
                u[k] = f[k] + d;
                *a += (d as f64) * (d as f64);
            }
            x += LANES;
        }
    }

    /// Chambolle's dual update on one row from `u` (this row) and `u_dn` (the next one, unless `DOWN` is
    /// false: the last row); adds `|g|` to `acc`, pixel `x` to lane `x mod 8`. `FRESH`: the duals are taken
    /// as zero (not read).
    #[inline(always)]
    fn chambolle_p_row<const SIMD: bool, const DOWN: bool, const FRESH: bool>(
        u: &[f32],
        u_dn: &[f32],
        p0: &mut [f32],
        p1: &mut [f32],
        weight: f32,
        acc: &mut [f64; LANES],
    ) {
        let w = u.len();
        let (p0, p1) = (&mut p0[..w], &mut p1[..w]);
        let u_dn = if DOWN { &u_dn[..w] } else { u_dn };
        let c = dual_scale(weight);
        #[allow(unused_mut)]
        let mut x = 0;
        #[cfg(target_arch = "x86_64")]
        if SIMD {
            // SAFETY: `SIMD` is set only in the build that runs on processors with AVX2 and FMA.
            x = unsafe { avx2::chambolle_p_chunks::<DOWN, FRESH>(u, u_dn, p0, p1, c, acc) };
        }
        while x < w {
            for (j, a) in acc.iter_mut().enumerate().take(w - x) {
                let k = x + j;
                let g1 = if k + 1 < w { u[k + 1] - u[k] } else { 0.0 };
                let g0 = if DOWN { u_dn[k] - u[k] } else { 0.0 };
                let nrm = (g0 * g0 + g1 * g1).sqrt();
                let r = 1.0 / (1.0 + nrm * c);
                let (pa, pb) = if FRESH { (0.0, 0.0) } else { (p0[k], p1[k]) };
                p0[k] = (pa - TAU * g0) * r;
                p1[k] = (pb - TAU * g1) * r;
                *a += nrm as f64;
            }
            x += LANES;
        }
    }

    /// The 8-wide chunks of the Chambolle row loops in AVX2 intrinsics: the same IEEE operations, in the
    /// same order, on the same lanes as the scalar loops (no FMA contraction), so bitwise the same results.
    #[cfg(target_arch = "x86_64")]
    mod avx2 {
        use super::{LANES, TAU};
        use std::arch::x86_64::*;

        /// The chunks `x = 0, 8, …` (while `x + 8 ≤ w`) of [`super::chambolle_u_row`]; returns the first
        /// `x` not done. The first chunk's left neighbours are `−0.0, p1[0..7]` (adding −0.0 leaves every
        /// value as it is, so pixel 0 gets exactly the scalar loop's `d`).
        ///
        /// # Safety
        ///
        /// The processor must have AVX2 and FMA.
        #[target_feature(enable = "avx2,fma")]
        #[allow(unused_unsafe)]
        pub(super) unsafe fn chambolle_u_chunks<const UP: bool>(
            f: &[f32],
            p0: &[f32],
            p1: &[f32],
            p0_up: &[f32],
            u: &mut [f32],
            acc: &mut [f64; LANES],
        ) -> usize {
            let w = u.len();
            assert!(f.len() >= w && p0.len() >= w && p1.len() >= w && (!UP || p0_up.len() >= w));
            let mut x = 0;
            let mut first_left = [-0.0f32; LANES];
            if w >= LANES {
                first_left[1..].copy_from_slice(&p1[..LANES - 1]);
            }
            // SAFETY: every load and store below reads or writes 8 values at x (or at x − 1 for x ≥ 8) with
            // x + 8 ≤ w, within the slices (checked above), or the 8 values of `first_left`.
            unsafe {
                let sign = _mm256_set1_ps(-0.0);
                let mut lo = _mm256_loadu_pd(acc.as_ptr());
                let mut hi = _mm256_loadu_pd(acc.as_ptr().add(4));
                while x + LANES <= w {
                    let a = _mm256_loadu_ps(p0.as_ptr().add(x));
                    let b = _mm256_loadu_ps(p1.as_ptr().add(x));
                    let mut d = _mm256_sub_ps(_mm256_xor_ps(a, sign), b);
                    if UP {
                        d = _mm256_add_ps(d, _mm256_loadu_ps(p0_up.as_ptr().add(x)));
                    }
                    let left = if x == 0 {
                        first_left.as_ptr()
                    } else {
                        p1.as_ptr().add(x - 1)
                    };
                    d = _mm256_add_ps(d, _mm256_loadu_ps(left));
                    let fv = _mm256_loadu_ps(f.as_ptr().add(x));
                    _mm256_storeu_ps(u.as_mut_ptr().add(x), _mm256_add_ps(fv, d));
                    let dl = _mm256_cvtps_pd(_mm256_castps256_ps128(d));
                    let dh = _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(d));
                    // d² of an f32 is exact in f64, so the fused multiply-add rounds once, as the
                    // scalar loop's add does: bitwise the same sums.
                    lo = _mm256_fmadd_pd(dl, dl, lo);
                    hi = _mm256_fmadd_pd(dh, dh, hi);
                    x += LANES;
                }
                _mm256_storeu_pd(acc.as_mut_ptr(), lo);
                _mm256_storeu_pd(acc.as_mut_ptr().add(4), hi);
            }
            x
        }

        /// The chunks `x = 0, 8, …` (while `x + 8 ≤ w`) of [`super::chambolle_p_row`]; returns the first
        /// `x` not done. In a chunk that ends the row, the right neighbour of the last pixel is itself
        /// (`u − u = +0.0`, the scalar loop's zero difference there). `c` is [`super::dual_scale`] of the
        /// weight.
        ///
        /// # Safety
        ///
        /// The processor must have AVX2 and FMA.
        #[target_feature(enable = "avx2,fma")]
        #[allow(unused_unsafe)]
        pub(super) unsafe fn chambolle_p_chunks<const DOWN: bool, const FRESH: bool>(
            u: &[f32],
            u_dn: &[f32],
            p0: &mut [f32],
            p1: &mut [f32],
            c: f32,
            acc: &mut [f64; LANES],
        ) -> usize {
            let w = u.len();
            assert!(p0.len() >= w && p1.len() >= w && (!DOWN || u_dn.len() >= w));
            let mut x = 0;
            let mut last_right = [0f32; LANES];
            if w >= LANES {
                last_right[..LANES - 1].copy_from_slice(&u[w - LANES + 1..w]);
                last_right[LANES - 1] = u[w - 1];
            }
            // SAFETY: every load and store below touches 8 values at x, or at x + 1 when x + 8 < w, with
            // x + 8 ≤ w, within the slices (checked above), or the 8 values of `last_right`.
            unsafe {
                let one = _mm256_set1_ps(1.0);
                let tau = _mm256_set1_ps(TAU);
                let cv = _mm256_set1_ps(c);
                let mut lo = _mm256_loadu_pd(acc.as_ptr());
                let mut hi = _mm256_loadu_pd(acc.as_ptr().add(4));
                while x + LANES <= w {
                    let uc = _mm256_loadu_ps(u.as_ptr().add(x));
                    let right = if x + LANES < w {
                        u.as_ptr().add(x + 1)
                    } else {
                        last_right.as_ptr()
                    };
                    let g1 = _mm256_sub_ps(_mm256_loadu_ps(right), uc);
                    let g0 = if DOWN {
                        _mm256_sub_ps(_mm256_loadu_ps(u_dn.as_ptr().add(x)), uc)
                    } else {
                        _mm256_setzero_ps()
                    };
                    let nrm =
                        _mm256_sqrt_ps(_mm256_add_ps(_mm256_mul_ps(g0, g0), _mm256_mul_ps(g1, g1)));
                    let r = _mm256_div_ps(one, _mm256_add_ps(one, _mm256_mul_ps(nrm, cv)));
                    let (a, b) = if FRESH {
                        (_mm256_setzero_ps(), _mm256_setzero_ps())
                    } else {
                        (
                            _mm256_loadu_ps(p0.as_ptr().add(x)),
                            _mm256_loadu_ps(p1.as_ptr().add(x)),
                        )
                    };
                    let a = _mm256_mul_ps(_mm256_sub_ps(a, _mm256_mul_ps(tau, g0)), r);
                    let b = _mm256_mul_ps(_mm256_sub_ps(b, _mm256_mul_ps(tau, g1)), r);
                    _mm256_storeu_ps(p0.as_mut_ptr().add(x), a);
                    _mm256_storeu_ps(p1.as_mut_ptr().add(x), b);
                    lo = _mm256_add_pd(lo, _mm256_cvtps_pd(_mm256_castps256_ps128(nrm)));
                    hi = _mm256_add_pd(hi, _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(nrm)));
                    x += LANES;
                }
                _mm256_storeu_pd(acc.as_mut_ptr(), lo);
                _mm256_storeu_pd(acc.as_mut_ptr().add(4), hi);
            }
            x
        }
    }

    /// Step `y` of one Chambolle iteration on a `(h, w)` frame. `fresh` (the first iteration from zero
    /// duals, where `u = f`): the duals of row `y` from `f`, `u` untouched. Otherwise: `u` row 0 first (at
    /// `y = 0`), then row `y + 1` of `u` (from the duals before this iteration's update), then the duals of
    /// row `y` from `u` rows `y` and `y + 1`. The `u` rows live in `us`, row `r` at offset `at(r)`. Adds
    /// `d²` to `ea` and `|g|` to `ta`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn chambolle_step<const SIMD: bool>(
        f: &[f32],
        p0: &mut [f32],
        p1: &mut [f32],
        us: &mut [f32],
        at: impl Fn(usize) -> usize,
        (y, h, w): (usize, usize, usize),
        weight: f32,
        fresh: bool,
        (ea, ta): (&mut [f64; LANES], &mut [f64; LANES]),
    ) {
        let (r, n) = (y * w, (y + 1) * w);
        if fresh {
            if y + 1 < h {
                let (cur, dn) = (&f[r..n], &f[n..n + w]);
                chambolle_p_row::<SIMD, true, true>(
                    cur,
                    dn,
                    &mut p0[r..],
                    &mut p1[r..],
                    weight,
                    ta,
                );
            } else {
                let cur = &f[r..n];
                chambolle_p_row::<SIMD, false, true>(
                    cur,
                    &[],
                    &mut p0[r..],
                    &mut p1[r..],
                    weight,
                    ta,
                );
            }
            return;
        }
        if y == 0 {
            let a = at(0);
            chambolle_u_row::<SIMD, false>(f, p0, p1, &[], &mut us[a..a + w], ea);
        }
        if y + 1 < h {
            let a = at(y + 1);
            let up = &p0[r..n];
            chambolle_u_row::<SIMD, true>(&f[n..], &p0[n..], &p1[n..], up, &mut us[a..a + w], ea);
            let (c, d) = (at(y), at(y + 1));
            let (cur, dn) = (&us[c..c + w], &us[d..d + w]);
            chambolle_p_row::<SIMD, true, false>(cur, dn, &mut p0[r..], &mut p1[r..], weight, ta);
        } else {
            let c = at(y);
            let cur = &us[c..c + w];
            chambolle_p_row::<SIMD, false, false>(cur, &[], &mut p0[r..], &mut p1[r..], weight, ta);
        }
    }

    /// One Chambolle iteration over the frame, row by row ([`chambolle_step`] for `y = 0, 1, …`): row
    /// `y + 1` of `u` is made (from the duals before this iteration's update) just before the duals of row
    /// `y` are updated, so the frame is read once. Returns `(Σ d², Σ |g|)`.
    #[inline(always)]
    fn chambolle_sweep_body<const SIMD: bool>(
        f: &[f32],
        p0: &mut [f32],
        p1: &mut [f32],
        u: &mut [f32],
        w: usize,
        weight: f32,
        update_u: bool,
    ) -> (f64, f64) {
        let h = u.len() / w;
        let mut ea = [0f64; LANES];
        let mut ta = [0f64; LANES];
        for y in 0..h {
            let dims = (y, h, w);
            let acc = (&mut ea, &mut ta);
            chambolle_step::<SIMD>(f, p0, p1, u, |r| r * w, dims, weight, !update_u, acc);
        }
        (lane_sum(&ea), lane_sum(&ta))
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn chambolle_sweep_avx2(
        f: &[f32],
        p0: &mut [f32],
        p1: &mut [f32],
        u: &mut [f32],
        w: usize,
        weight: f32,
        update_u: bool,
    ) -> (f64, f64) {
        chambolle_sweep_body::<true>(f, p0, p1, u, w, weight, update_u)
    }

    /// One iteration of Chambolle's 2D projection on a `(len / w, w)` frame (see
    /// [`super::denoise_chambolle`]), on the fastest build this processor runs. `update_u` false: the first
    /// iteration from zero duals, where `u = f`: the duals are written without being read, `u` is left
    /// alone.
    pub(crate) fn chambolle_sweep(
        f: &[f32],
        p0: &mut [f32],
        p1: &mut [f32],
        u: &mut [f32],
        w: usize,
        weight: f32,
        update_u: bool,
    ) -> (f64, f64) {
        chambolle_sweep_on(simd(), f, p0, p1, u, w, weight, update_u)
    }

    /// [`chambolle_sweep`] on the AVX2 build (`simd`, where the processor has it) or the baseline one.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn chambolle_sweep_on(
        simd: bool,
        f: &[f32],
        p0: &mut [f32],
        p1: &mut [f32],
        u: &mut [f32],
        w: usize,
        weight: f32,
        update_u: bool,
    ) -> (f64, f64) {
        if u.is_empty() || w == 0 {
            return (0.0, 0.0);
        }
        #[cfg(target_arch = "x86_64")]
        if simd && Features::get().avx2_fma {
            // SAFETY: the processor has AVX2 and FMA (checked just above).
            return unsafe { chambolle_sweep_avx2(f, p0, p1, u, w, weight, update_u) };
        }
        let _ = simd;
        chambolle_sweep_body::<false>(f, p0, p1, u, w, weight, update_u)
    }

    /// The most Chambolle iterations [`chambolle_pass`] runs in one pass over the frame.
    pub(crate) const MAX_FUSED: usize = 8;

    /// `k ≤ MAX_FUSED` Chambolle iterations in one pass over the frame, as a wavefront: at each step,
    /// iteration `m` works on row `y − m` (its `u` row `y − m + 1`, then its duals of row `y − m`), so the
    /// rows in flight stay in the L1 cache instead of the whole frame streaming through memory once per
    /// iteration. Iteration `m` reads only rows of the duals that iteration `m − 1` has finished and that
    /// no later iteration has overwritten (the in-place update of one sweep, one row behind), and each
    /// iteration runs the row loops of [`chambolle_sweep`] in the same order: the duals, the last
    /// iteration's `u` and every iteration's energies `(Σ d², Σ |g|)` (into `energies[..k]`) are bitwise
    /// those of `k` calls of [`chambolle_sweep`]. `fresh`: the first iteration starts from zero duals
    /// (`update_u` false there). `ring` holds the `u` rows of all but the last iteration (resized here);
    /// `u` receives the last iteration's.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn chambolle_pass(
        f: &[f32],
        p0: &mut [f32],
        p1: &mut [f32],
        u: &mut [f32],
        w: usize,
        weight: f32,
        fresh: bool,
        ring: &mut Vec<f32>,
        energies: &mut [(f64, f64)],
    ) {
        chambolle_pass_on(simd(), f, p0, p1, u, w, weight, fresh, ring, energies)
    }

    /// [`chambolle_pass`] on the AVX2 build (`simd`, where the processor has it) or the baseline one.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn chambolle_pass_on(
        simd: bool,
        f: &[f32],
        p0: &mut [f32],
        p1: &mut [f32],
        u: &mut [f32],
        w: usize,
        weight: f32,
        fresh: bool,
        ring: &mut Vec<f32>,
        energies: &mut [(f64, f64)],
    ) {
        let k = energies.len();
        assert!(
            (1..=MAX_FUSED).contains(&k),
            "1 to {MAX_FUSED} fused iterations"
        );
        if u.is_empty() || w == 0 {
            energies.fill((0.0, 0.0));
            return;
        }
        ring.resize(2 * w * (k - 1), 0.0);
        let _ = simd;
        #[cfg(target_arch = "x86_64")]
        if simd && Features::get().avx2_fma {
            // SAFETY: the processor has AVX2 and FMA (checked just above).
            return unsafe { chambolle_pass_avx2(f, p0, p1, u, w, weight, fresh, ring, energies) };
        }
        chambolle_pass_body::<false>(f, p0, p1, u, w, weight, fresh, ring, energies)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    fn chambolle_pass_avx2(
        f: &[f32],
        p0: &mut [f32],
        p1: &mut [f32],
        u: &mut [f32],
        w: usize,
        weight: f32,
        fresh: bool,
        ring: &mut [f32],
        energies: &mut [(f64, f64)],
    ) {
        chambolle_pass_body::<true>(f, p0, p1, u, w, weight, fresh, ring, energies)
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn chambolle_pass_body<const SIMD: bool>(
        f: &[f32],
        p0: &mut [f32],
        p1: &mut [f32],
        u: &mut [f32],
        w: usize,
        weight: f32,
        fresh: bool,
        ring: &mut [f32],
        energies: &mut [(f64, f64)],
    ) {
        let k = energies.len();
        let h = u.len() / w;
        let mut ea = [[0f64; LANES]; MAX_FUSED];
        let mut ta = [[0f64; LANES]; MAX_FUSED];
        for step in 0..h + k - 1 {
            for m in 0..k.min(step + 1) {
                let y = step - m;
                if y >= h {
                    continue;
                }
                // Iteration m's u rows: the output itself for the last one, two rows of `ring` otherwise
                // (row y in slot y mod 2).
                let last = m + 1 == k;
                let us: &mut [f32] = if last {
                    &mut *u
                } else {
                    &mut ring[2 * w * m..2 * w * (m + 1)]
                };
                let at = |row: usize| if last { row * w } else { (row % 2) * w };
                let acc = (&mut ea[m], &mut ta[m]);
                chambolle_step::<SIMD>(f, p0, p1, us, at, (y, h, w), weight, fresh && m == 0, acc);
            }
        }
        for (m, e) in energies.iter_mut().enumerate() {
            *e = (lane_sum(&ea[m]), lane_sum(&ta[m]));
        }
    }

    /// `u = f − (D_hᵀ z_h + D_vᵀ z_v)/2` on one row (`zv_up`: the vertical duals of the row above, unless
    /// `UP` is false: the first row; `DOWN` false: the last row, whose vertical duals are unused).
    #[inline(always)]
    fn clipping_u_row<const UP: bool, const DOWN: bool>(
        f: &[f32],
        zh: &[f32],
        zv: &[f32],
        zv_up: &[f32],
        u: &mut [f32],
    ) {
        let w = u.len();
        let (f, zh, zv) = (&f[..w], &zh[..w], &zv[..w]);
        let zv_up = if UP { &zv_up[..w] } else { zv_up };
        let dv = |x: usize| {
            let mut dv = 0.0f32;
            if DOWN {
                dv -= zv[x];
            }
            if UP {
                dv += zv_up[x];
            }
            dv
        };
        let dh = |x: usize, right: bool, left: bool| {
            let mut dh = 0.0f32;
            if right {
                dh -= zh[x];
            }
            if left {
                dh += zh[x - 1];
            }
            dh
        };
        if w == 1 {
            u[0] = f[0] - 0.5 * (dh(0, false, false) + dv(0));
            return;
        }
        u[0] = f[0] - 0.5 * (dh(0, true, false) + dv(0));
        for x in 1..w - 1 {
            u[x] = f[x] - 0.5 * (dh(x, true, true) + dv(x));
        }
        u[w - 1] = f[w - 1] - 0.5 * (dh(w - 1, false, true) + dv(w - 1));
    }

    /// `z ← clip(z + D u/α, ±clip)` on one row (`u_dn`: the next row of `u`, unless `DOWN` is false).
    #[inline(always)]
    fn clipping_z_row<const DOWN: bool>(
        u: &[f32],
        u_dn: &[f32],
        zh: &mut [f32],
        zv: &mut [f32],
        clip: f32,
    ) {
        let w = u.len();
        let inv_a = 1.0 / super::CLIP_ALPHA;
        for x in 0..w.saturating_sub(1) {
            let v = zh[x] + inv_a * (u[x + 1] - u[x]);
            zh[x] = v.clamp(-clip, clip);
        }
        if DOWN {
            let (u_dn, zv) = (&u_dn[..w], &mut zv[..w]);
            for x in 0..w {
                let v = zv[x] + inv_a * (u_dn[x] - u[x]);
                zv[x] = v.clamp(-clip, clip);
            }
        }
    }

    /// One clipping iteration over the frame, fused like [`chambolle_sweep_body`].
    #[inline(always)]
    fn clipping_sweep_body(
        f: &[f32],
        zh: &mut [f32],
        zv: &mut [f32],
        u: &mut [f32],
        w: usize,
        clip: f32,
    ) {
        let h = u.len() / w;
        if h == 1 {
            clipping_u_row::<false, false>(f, zh, zv, &[], &mut u[..w]);
            clipping_z_row::<false>(&u[..w], &[], zh, zv, clip);
            return;
        }
        clipping_u_row::<false, true>(f, zh, zv, &[], &mut u[..w]);
        for y in 0..h {
            let r = y * w;
            let n = r + w;
            if y + 1 < h {
                if y + 2 < h {
                    clipping_u_row::<true, true>(
                        &f[n..],
                        &zh[n..],
                        &zv[n..],
                        &zv[r..n],
                        &mut u[n..n + w],
                    );
                } else {
                    clipping_u_row::<true, false>(
                        &f[n..],
                        &zh[n..],
                        &zv[n..],
                        &zv[r..n],
                        &mut u[n..n + w],
                    );
                }
                let (cur, dn) = u[r..r + 2 * w].split_at(w);
                clipping_z_row::<true>(cur, dn, &mut zh[r..n], &mut zv[r..n], clip);
            } else {
                clipping_z_row::<false>(&u[r..n], &[], &mut zh[r..n], &mut zv[r..n], clip);
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn clipping_sweep_avx2(
        f: &[f32],
        zh: &mut [f32],
        zv: &mut [f32],
        u: &mut [f32],
        w: usize,
        clip: f32,
    ) {
        clipping_sweep_body(f, zh, zv, u, w, clip)
    }

    /// One iteration of the clipping denoiser on a `(len / w, w)` frame (see [`super::denoise_clipping`]).
    pub(crate) fn clipping_sweep(
        f: &[f32],
        zh: &mut [f32],
        zv: &mut [f32],
        u: &mut [f32],
        w: usize,
        clip: f32,
    ) {
        clipping_sweep_on(simd(), f, zh, zv, u, w, clip)
    }

    /// [`clipping_sweep`] on the AVX2 build (`simd`, where the processor has it) or the baseline one.
    pub(crate) fn clipping_sweep_on(
        simd: bool,
        f: &[f32],
        zh: &mut [f32],
        zv: &mut [f32],
        u: &mut [f32],
        w: usize,
        clip: f32,
    ) {
        if u.is_empty() || w == 0 {
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if simd && Features::get().avx2_fma {
            // SAFETY: the processor has AVX2 and FMA (checked just above).
            return unsafe { clipping_sweep_avx2(f, zh, zv, u, w, clip) };
        }
        let _ = simd;
        clipping_sweep_body(f, zh, zv, u, w, clip)
    }
}

#[cfg(test)]
mod tests {
    use super::kernels::{chambolle_pass_on, chambolle_sweep_on, clipping_sweep_on, MAX_FUSED};
    use super::*;

    /// The loops before fusion (one pass per term, serial sums), the reference of the fused kernels.
    fn chambolle_reference(
        f: &[f32],
        p0: &mut [f32],
        p1: &mut [f32],
        u: &mut [f32],
        w: usize,
        weight: f32,
    ) {
        let h = f.len() / w;
        for y in 0..h {
            for x in 0..w {
                let k = y * w + x;
                let mut d = -p0[k] - p1[k];
                if y > 0 {
                    d += p0[k - w];
                }
                if x > 0 {
                    d += p1[k - 1];
                }
                u[k] = f[k] + d;
            }
        }
        for y in 0..h {
            for x in 0..w {
                let k = y * w + x;
                let g0 = if y + 1 < h { u[k + w] - u[k] } else { 0.0 };
                let g1 = if x + 1 < w { u[k + 1] - u[k] } else { 0.0 };
                let nrm = (g0 * g0 + g1 * g1).sqrt();
                let r = 1.0 / (1.0 + nrm * (0.25 / weight));
                p0[k] = (p0[k] - 0.25 * g0) * r;
                p1[k] = (p1[k] - 0.25 * g1) * r;
            }
        }
    }

    fn clipping_reference(
        f: &[f32],
        zh: &mut [f32],
        zv: &mut [f32],
        u: &mut [f32],
        w: usize,
        clip: f32,
    ) {
        let h = f.len() / w;
        let inv_a = 1.0 / CLIP_ALPHA;
        for y in 0..h {
            let row = y * w;
            for x in 0..w {
                let mut dh = 0.0;
                if x + 1 < w {
                    dh -= zh[row + x];
                }
                if x > 0 {
                    dh += zh[row + x - 1];
                }
                let mut dv = 0.0;
                if y + 1 < h {
                    dv -= zv[row + x];
                }
                if y > 0 {
                    dv += zv[row - w + x];
                }
                u[row + x] = f[row + x] - 0.5 * (dh + dv);
            }
        }
        for y in 0..h {
            let row = y * w;
            for x in 0..w.saturating_sub(1) {
                let v = zh[row + x] + inv_a * (u[row + x + 1] - u[row + x]);
                zh[row + x] = v.clamp(-clip, clip);
            }
            if y + 1 < h {
                for x in 0..w {
                    let v = zv[row + x] + inv_a * (u[row + w + x] - u[row + x]);
                    zv[row + x] = v.clamp(-clip, clip);
                }
            }
        }
    }

    fn frame(h: usize, w: usize, seed: u32) -> Vec<f32> {
        (0..h * w)
            .map(|k| {
                let v = (k as u32).wrapping_mul(2654435761).wrapping_add(seed) >> 8;
                (v % 1000) as f32 / 1000.0
            })
            .collect()
    }

    /// Odd sizes (tails of the 8-wide lanes, one row, one column) as well as a lane multiple.
    const SIZES: [(usize, usize); 8] = [
        (1, 1),
        (1, 9),
        (9, 1),
        (5, 17),
        (16, 16),
        (13, 30),
        (3, 8),
        (6, 24),
    ];

    #[test]
    fn fused_chambolle_sweep_equals_the_unfused_loops_on_every_build() {
        for (h, w) in SIZES {
            let f = frame(h, w, 1);
            let (mut rp0, mut rp1, mut ru) = (vec![0.0; h * w], vec![0.0; h * w], f.clone());
            let mut runs: Vec<_> = [false, true]
                .iter()
                .map(|&simd| (simd, vec![0.0; h * w], vec![0.0; h * w], f.clone()))
                .collect();
            for it in 0..4 {
                chambolle_reference(&f, &mut rp0, &mut rp1, &mut ru, w, 0.3);
                for (simd, p0, p1, u) in runs.iter_mut() {
                    chambolle_sweep_on(*simd, &f, p0, p1, u, w, 0.3, true);
                    assert_eq!(
                        (&*p0, &*p1, &*u),
                        (&rp0, &rp1, &ru),
                        "{h}x{w}, iteration {it}, simd {simd}"
                    );
                }
            }
            assert!(rp0.iter().chain(&rp1).any(|&v| v != 0.0) || h * w == 1);
        }
    }

    #[test]
    fn fused_chambolle_pass_equals_one_sweep_at_a_time_on_every_build() {
        for (h, w) in SIZES {
            let f = frame(h, w, 6);
            for simd in [false, true] {
                for k in 1..=MAX_FUSED {
                    for fresh in [true, false] {
                        // Start from the duals of two earlier sweeps (a warm start) or from garbage that
                        // a fresh pass must not read.
                        let (mut p0, mut p1) = (vec![0.0; h * w], vec![0.0; h * w]);
                        let mut u = f.clone();
                        if fresh {
                            p0.fill(f32::NAN);
                            p1.fill(3.0);
                        } else {
                            for _ in 0..2 {
                                chambolle_sweep_on(
                                    simd, &f, &mut p0, &mut p1, &mut u, w, 0.3, true,
                                );
                            }
                        }
                        let (mut q0, mut q1, mut qu) = (p0.clone(), p1.clone(), vec![-1.0; h * w]);
                        let mut want = Vec::new();
                        for j in 0..k {
                            let update_u = j > 0 || !fresh;
                            let e = chambolle_sweep_on(
                                simd, &f, &mut q0, &mut q1, &mut qu, w, 0.3, update_u,
                            );
                            want.push(e);
                        }
                        let mut got = vec![(0.0, 0.0); k];
                        let mut ring = Vec::new();
                        let mut pu = vec![-1.0; h * w];
                        chambolle_pass_on(
                            simd, &f, &mut p0, &mut p1, &mut pu, w, 0.3, fresh, &mut ring, &mut got,
                        );
                        let what = format!("{h}x{w}, simd {simd}, {k} iterations, fresh {fresh}");
                        assert_eq!(got, want, "energies, {what}");
                        assert!(
                            p0.iter().zip(&q0).all(|(a, b)| a.to_bits() == b.to_bits()),
                            "p0, {what}"
                        );
                        assert!(
                            p1.iter().zip(&q1).all(|(a, b)| a.to_bits() == b.to_bits()),
                            "p1, {what}"
                        );
                        assert!(
                            pu.iter().zip(&qu).all(|(a, b)| a.to_bits() == b.to_bits()),
                            "u, {what}"
                        );
                    }
                }
            }
        }
    }

    /// Chambolle denoising one sweep at a time with the stopping rule, as before the sweeps were fused;
    /// returns the output and the number of sweeps run.
    fn chambolle_one_sweep_at_a_time(
        f: &[f32],
        w: usize,
        weight: f32,
        iterations: usize,
        p: Option<(&mut Vec<f32>, &mut Vec<f32>)>,
    ) -> (Vec<f32>, usize) {
        let n = f.len();
        let (mut z0, mut z1) = (vec![0.0; n], vec![0.0; n]);
        let fresh = p.is_none();
        let (p0, p1) = p.unwrap_or((&mut z0, &mut z1));
        let mut u = f.to_vec();
        let (mut e_init, mut e_prev, mut ran) = (0f64, 0f64, 0);
        for i in 0..iterations {
            let (e, tv) = kernels::chambolle_sweep(f, p0, p1, &mut u, w, weight, i > 0 || !fresh);
            ran += 1;
            let e = (e + weight as f64 * tv) / n as f64;
            if i == 0 {
                (e_init, e_prev) = (e, e);
            } else if (e_prev - e).abs() < CHAMBOLLE_EPS as f64 * e_init {
                break;
            } else {
                e_prev = e;
            }
        }
        (u, ran)
    }

    #[test]
    fn fused_chambolle_denoising_stops_where_one_sweep_at_a_time_does() {
        let (h, w) = (13, 30);
        let f = frame(h, w, 7);
        let fa = ndarray::Array2::from_shape_vec((h, w), f.clone()).unwrap();
        let mut stopped_inside_a_pass = false;
        for weight in [0.02f32, 0.1, 0.3, 2.0] {
            for iterations in [1, 2, 5, 8, 9, 13, 40, 200] {
                // From zero duals on every call.
                let (want, ran) = chambolle_one_sweep_at_a_time(&f, w, weight, iterations, None);
                stopped_inside_a_pass |= ran < iterations && ran % MAX_FUSED != 0;
                let mut out = ndarray::Array2::zeros((h, w));
                let mut s = TvScratch::new(h, w);
                denoise_chambolle(fa.view(), weight, iterations, out.view_mut(), &mut s).unwrap();
                let got = out.as_slice().unwrap();
                assert!(
                    got.iter()
                        .zip(&want)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "weight {weight}, {iterations} iterations ({ran} run)"
                );
                // Warm-started: the second call starts from the first call's duals.
                let (mut p0, mut p1) = (vec![0.0; h * w], vec![0.0; h * w]);
                chambolle_one_sweep_at_a_time(&f, w, weight, iterations, Some((&mut p0, &mut p1)));
                let (want, _) = chambolle_one_sweep_at_a_time(
                    &f,
                    w,
                    weight,
                    iterations,
                    Some((&mut p0, &mut p1)),
                );
                let mut s = TvScratch::new(h, w);
                s.set_warm_start(true);
                for _ in 0..2 {
                    denoise_chambolle(fa.view(), weight, iterations, out.view_mut(), &mut s)
                        .unwrap();
                }
                let got = out.as_slice().unwrap();
                assert!(
                    got.iter()
                        .zip(&want)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "warm, weight {weight}, {iterations} iterations"
                );
            }
        }
        assert!(
            stopped_inside_a_pass,
            "no case stopped inside a fused pass: the test misses the replay"
        );
    }

    #[test]
    fn first_chambolle_sweep_neither_reads_the_duals_nor_writes_u() {
        for (h, w) in SIZES {
            let f = frame(h, w, 5);
            let (mut rp0, mut rp1, mut ru) = (vec![0.0; h * w], vec![0.0; h * w], f.clone());
            chambolle_reference(&f, &mut rp0, &mut rp1, &mut ru, w, 0.3);
            for simd in [false, true] {
                // Duals holding garbage and u holding something else: both must be as from zero duals.
                let (mut p0, mut p1) = (vec![f32::NAN; h * w], vec![7.0; h * w]);
                let mut u = vec![-1.0; h * w];
                let (e, tv) = chambolle_sweep_on(simd, &f, &mut p0, &mut p1, &mut u, w, 0.3, false);
                assert_eq!((&p0, &p1), (&rp0, &rp1), "{h}x{w}, simd {simd}");
                assert!(u.iter().all(|&v| v == -1.0));
                assert_eq!(e, 0.0);
                assert!(tv > 0.0 || h * w == 1);
            }
        }
    }

    #[test]
    fn fused_chambolle_energies_are_the_serial_sums_to_rounding() {
        let (h, w) = (13, 30);
        let f = frame(h, w, 2);
        let (mut p0, mut p1, mut u) = (vec![0.0; h * w], vec![0.0; h * w], f.clone());
        chambolle_sweep_on(false, &f, &mut p0, &mut p1, &mut u, w, 0.2, true);
        let (p0_before, p1_before) = (p0.clone(), p1.clone());
        let (e, tv) = chambolle_sweep_on(true, &f, &mut p0, &mut p1, &mut u, w, 0.2, true);
        let (mut re, mut rt) = (0f64, 0f64);
        for y in 0..h {
            for x in 0..w {
                let k = y * w + x;
                let mut d = -p0_before[k] - p1_before[k];
                if y > 0 {
                    d += p0_before[k - w];
                }
                if x > 0 {
                    d += p1_before[k - 1];
                }
                re += (d as f64) * (d as f64);
            }
        }
        for y in 0..h {
            for x in 0..w {
                let k = y * w + x;
                let g0 = if y + 1 < h { u[k + w] - u[k] } else { 0.0 };
                let g1 = if x + 1 < w { u[k + 1] - u[k] } else { 0.0 };
                rt += (g0 * g0 + g1 * g1).sqrt() as f64;
            }
        }
        assert!(re > 0.0 && rt > 0.0);
        assert!((e - re).abs() <= 1e-12 * re, "{e} vs {re}");
        assert!((tv - rt).abs() <= 1e-12 * rt, "{tv} vs {rt}");
    }

    #[test]
    fn fused_clipping_sweep_equals_the_unfused_loops_on_every_build() {
        for (h, w) in SIZES {
            let f = frame(h, w, 3);
            let (mut rzh, mut rzv, mut ru) = (vec![0.0; h * w], vec![0.0; h * w], f.clone());
            let mut runs: Vec<_> = [false, true]
                .iter()
                .map(|&simd| (simd, vec![0.0; h * w], vec![0.0; h * w], f.clone()))
                .collect();
            for it in 0..4 {
                clipping_reference(&f, &mut rzh, &mut rzv, &mut ru, w, 0.05);
                for (simd, zh, zv, u) in runs.iter_mut() {
                    clipping_sweep_on(*simd, &f, zh, zv, u, w, 0.05);
                    assert_eq!(
                        (&*zh, &*zv, &*u),
                        (&rzh, &rzv, &ru),
                        "{h}x{w}, iteration {it}, simd {simd}"
                    );
                }
            }
        }
    }

    #[test]
    fn strided_frames_give_the_contiguous_result() {
        let f = ndarray::Array2::from_shape_vec((9, 11), frame(9, 11, 4)).unwrap();
        let ft = f.t().to_owned();
        for chambolle in [false, true] {
            let run = |input: ndarray::ArrayView2<f32>, out: ndarray::ArrayViewMut2<f32>| {
                let mut s = TvScratch::new(1, 1);
                if chambolle {
                    denoise_chambolle(input, 0.2, 10, out, &mut s).unwrap();
                } else {
                    denoise_clipping(input, 0.2, 10, out, &mut s).unwrap();
                }
            };
            let mut a = ndarray::Array2::zeros((9, 11));
            run(f.view(), a.view_mut());
            // The same frame, read through a transposed (non-contiguous) view, into a transposed output.
            let mut b = ndarray::Array2::zeros((11, 9));
            run(ft.t(), b.view_mut().reversed_axes());
            assert_eq!(a, b.t());
            assert_ne!(a, f);
        }
    }
}
