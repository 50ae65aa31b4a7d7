//! Total-variation priors: 2D TV per sub-frame (the denoisers of GAP-TV) and spatio-temporal TV.
//!
//! Spatio-temporal TV (isotropic) is `TV₃(u) = Σ √((D_y u)² + (D_x u)² + (w_t D_t u)²)` with forward
//! differences (zero at the last row, column and sub-frame) and a temporal weight `w_t`. It is solved by
//! Chambolle's dual projection (J. Math. Imaging Vis. 2004) in three dimensions, with step
//! `τ = 1 / (2(2 + w_t²))` and the relative-energy stopping rule of scikit-image's `denoise_tv_chambolle`.
//! 2D TV cannot see a pattern that is constant in space and sums to zero over a bump's sub-frames (such
//! patterns lie in the null space of a single-bump mask), so GAP with 2D TV flickers from sub-frame to
//! sub-frame; the temporal term removes that.
//!
//! For both priors the noise level `σ` a [`Denoiser`] receives is the TV weight (the `λ` of
//! `min_u ½‖u − f‖² + λ·TV(u)`), so a falling schedule of `σ` is GAP-TV's falling weight.

use super::Denoiser;
use crate::solve::gap_tv::TvDenoiser;
use crate::solve::tv::{denoise_chambolle, denoise_clipping, TvScratch, CHAMBOLLE_EPS};
use crate::{Error, Result};
use ndarray::{ArrayView3, ArrayViewMut3, Axis};
use rayon::prelude::*;

/// 2D TV on every sub-frame (in parallel), the denoiser of GAP-TV.
///
/// ```
/// use codedcam::solve::prior::{Denoiser, Tv2Denoiser};
/// use codedcam::solve::TvDenoiser;
/// let f = ndarray::Array3::from_shape_fn((2, 8, 8), |(_, y, x)| ((y + x) % 2) as f32);
/// let mut out = ndarray::Array3::zeros((2, 8, 8));
/// Tv2Denoiser::new(TvDenoiser::Chambolle, 20).denoise(f.view(), 0.5, out.view_mut()).unwrap();
/// assert!(out.iter().all(|v| (v - 0.5).abs() < 0.2));
/// ```
#[derive(Debug, Clone)]
pub struct Tv2Denoiser {
    kind: TvDenoiser,
    iterations: usize,
    scratch: Vec<TvScratch>,
}

impl Tv2Denoiser {
    /// The `kind` of 2D TV with `iterations` inner iterations per call.
    ///
    /// ```
    /// let d = codedcam::solve::prior::Tv2Denoiser::new(codedcam::solve::TvDenoiser::Clipping, 5);
    /// assert_eq!(codedcam::solve::prior::Denoiser::name(&d), "tv");
    /// ```
    pub fn new(kind: TvDenoiser, iterations: usize) -> Self {
        Tv2Denoiser {
            kind,
            iterations: iterations.max(1),
            scratch: Vec::new(),
        }
    }
}

impl Denoiser for Tv2Denoiser {
    fn name(&self) -> &'static str {
        "tv"
    }

    fn denoise(
        &mut self,
        noisy: ArrayView3<'_, f32>,
        sigma: f32,
        mut out: ArrayViewMut3<'_, f32>,
    ) -> Result<()> {
        super::check_io(&noisy, &out, sigma, "tv-weight")?;
        let (t, h, w) = noisy.dim();
        if self.scratch.len() != t || self.scratch.first().map(|s| s.dim()) != Some((h, w)) {
            self.scratch = (0..t).map(|_| TvScratch::new(h, w)).collect();
        }
        let (kind, iters) = (self.kind, self.iterations);
        noisy
            .axis_iter(Axis(0))
            .into_par_iter()
            .zip(out.axis_iter_mut(Axis(0)).into_par_iter())
            .zip(self.scratch.par_iter_mut())
            .try_for_each(|((f, o), s)| match kind {
                TvDenoiser::Clipping => denoise_clipping(f, sigma, iters, o, s),
                TvDenoiser::Chambolle => denoise_chambolle(f, sigma, iters, o, s),
            })
    }

    fn reset(&mut self) {
        self.scratch.clear();
    }
}

/// Spatio-temporal TV by Chambolle's projection in 3D (see the [module docs](self)).
///
/// ```
/// use codedcam::solve::prior::{Denoiser, Tv3Denoiser};
/// // A flicker that is constant in space: 2D TV cannot remove it, spatio-temporal TV does.
/// let f = ndarray::Array3::from_shape_fn((6, 8, 8), |(t, _, _)| 0.5 + 0.1 * ((t % 2) as f32 - 0.5));
/// let mut out = ndarray::Array3::zeros((6, 8, 8));
/// Tv3Denoiser::new(1.0, 50).denoise(f.view(), 0.2, out.view_mut()).unwrap();
/// assert!(out.iter().all(|v| (v - 0.5).abs() < 0.01));
/// ```
#[derive(Debug, Clone)]
pub struct Tv3Denoiser {
    temporal_weight: f32,
    iterations: usize,
    p: Vec<[f32; 3]>,
    u: Vec<f32>,
}

impl Tv3Denoiser {
    /// Spatio-temporal TV with temporal weight `w_t` (0.5 to 2 in practice; 0 is 2D TV) and at most
    /// `iterations` Chambolle iterations per call.
    ///
    /// ```
    /// let d = codedcam::solve::prior::Tv3Denoiser::new(1.0, 10);
    /// assert_eq!(codedcam::solve::prior::Denoiser::name(&d), "tv3");
    /// ```
    pub fn new(temporal_weight: f32, iterations: usize) -> Self {
        Tv3Denoiser {
            temporal_weight,
            iterations: iterations.max(1),
            p: Vec::new(),
            u: Vec::new(),
        }
    }
}

impl Denoiser for Tv3Denoiser {
    fn name(&self) -> &'static str {
        "tv3"
    }

    fn denoise(
        &mut self,
        noisy: ArrayView3<'_, f32>,
        sigma: f32,
        mut out: ArrayViewMut3<'_, f32>,
    ) -> Result<()> {
        super::check_io(&noisy, &out, sigma, "tv-weight")?;
        let wt = self.temporal_weight;
        if !(wt.is_finite() && wt >= 0.0) {
            return Err(Error::param(
                "temporal-weight",
                format!("the temporal TV weight must be finite and non-negative, got {wt}"),
            ));
        }
        let (nt, h, w) = noisy.dim();
        let f = noisy.as_standard_layout();
        let f = f.as_slice().expect("standard layout");
        let plane = h * w;
        if sigma == 0.0 || plane == 0 {
            out.iter_mut().zip(f).for_each(|(o, &v)| *o = v);
            return Ok(());
        }
        self.p.clear();
        self.p.resize(f.len(), [0.0; 3]);
        self.u.clear();
        self.u.extend_from_slice(f);
        let tau = 1.0 / (2.0 * (2.0 + wt * wt));
        let size = f.len() as f64;
        let (mut e_init, mut e_prev) = (0f64, 0f64);
        for i in 0..self.iterations {
            // u = f + div p (the adjoint of the weighted forward differences), per sub-frame in parallel.
            let p = &self.p;
            let e: f64 = if i > 0 {
                self.u
                    .par_chunks_mut(plane)
                    .enumerate()
                    .map(|(t, uf)| {
                        let mut e = 0f64;
                        for y in 0..h {
                            for x in 0..w {
                                let k = t * plane + y * w + x;
                                let pk = p[k];
                                let mut d = -pk[0] - pk[1] - wt * pk[2];
                                if y > 0 {
                                    d += p[k - w][0];
                                }
                                if x > 0 {
                                    d += p[k - 1][1];
                                }
                                if t > 0 {
                                    d += wt * p[k - plane][2];
                                }
                                uf[y * w + x] = f[k] + d;
                                e += (d as f64) * (d as f64);
                            }
                        }
                        e
                    })
                    .collect::<Vec<f64>>()
                    .iter()
                    .sum()
            } else {
                0.0
            };
            // p ← (p − τ g)/(1 + τ|g|/λ), g the weighted forward differences of u.
            let u = &self.u;
            let tvsum: f64 = self
                .p
                .par_chunks_mut(plane)
                .enumerate()
                .map(|(t, pf)| {
                    let mut s = 0f64;
                    for y in 0..h {
                        for x in 0..w {
                            let k = t * plane + y * w + x;
                            let g0 = if y + 1 < h { u[k + w] - u[k] } else { 0.0 };
                            let g1 = if x + 1 < w { u[k + 1] - u[k] } else { 0.0 };
                            let g2 = if t + 1 < nt {
                                wt * (u[k + plane] - u[k])
                            } else {
                                0.0
                            };
                            let nrm = (g0 * g0 + g1 * g1 + g2 * g2).sqrt();
                            s += nrm as f64;
                            let den = 1.0 + nrm * tau / sigma;
                            let q = &mut pf[y * w + x];
                            q[0] = (q[0] - tau * g0) / den;
                            q[1] = (q[1] - tau * g1) / den;
                            q[2] = (q[2] - tau * g2) / den;
                        }
                    }
                    s
                })
                .collect::<Vec<f64>>()
                .iter()
                .sum();
            let e = (e + sigma as f64 * tvsum) / size;
            if i == 0 {
                e_init = e;
                e_prev = e;
            } else if (e_prev - e).abs() < CHAMBOLLE_EPS as f64 * e_init {
                break;
            } else {
                e_prev = e;
            }
        }
        out.iter_mut().zip(&self.u).for_each(|(o, &v)| *o = v);
        Ok(())
    }

    fn reset(&mut self) {
        self.p.clear();
        self.u.clear();
    }
}
