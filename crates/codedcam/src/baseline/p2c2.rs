//! P2C2 (Reddy, Veeraraghavan, Chellappa, CVPR 2011), reduced to one coded image.
//!
//! * **Stage A.** FISTA on `½‖I − Ax‖² + λ_w Σ_t ‖W x_t‖₁`, `W` the orthonormal 2D Haar transform
//!   ([`crate::baseline::wavelet`], 3 levels, coarsest band unpenalised): step `1/L` with `L = ‖A‖² =
//!   max_p Σ_t S²`, soft threshold of the detail coefficients at `λ_w/L`, clip to `[0, 1]`; started from
//!   `x_t = I ⊘ max(Σ_t S, 1)`.
//! * **Stage B.** Forward and backward flow ([`crate::baseline::flow`]) between consecutive estimated sub-frames;
//!   a pixel `p` of sub-frame `t` gives a brightness-constancy row of `Ω` (−1 at `p`, bilinear weights at
//!   `p + u_f(p)` in sub-frame `t + 1`) when `p + u_f` lies inside the image and
//!   `|u_f(p) + u_b(p + u_f(p))| < τ`.
//! * **Stage C.** FISTA on the Stage-A objective plus `(μ/2)‖Ωx‖²`, warm-started from the current estimate, with
//!   `L` from a power iteration on `AᵀA + μΩᵀΩ` (× 1.05, capped by the bound `‖A‖² + μ‖Ω‖₁‖Ω‖_∞`).
//! * Stages B–C are repeated [`P2c2Params::rounds`] times (0 = Stage A alone).
//!
//! It works with any mask (a [`CodedExposure`]); P2C2 is usually run with a Bernoulli(0.5) per-pixel mask,
//! [`random_binary_mask`].
//!
//! ```
//! use codedcam::baseline::p2c2::{random_binary_mask, reconstruct, P2c2Params};
//! use codedcam::sensing::CodedExposure;
//! let mask = random_binary_mask(4, 16, 16, 0.5, 1).unwrap();
//! let op = CodedExposure::from_binary(&mask).unwrap();
//! let video = ndarray::Array3::<f32>::from_elem((4, 16, 16), 0.5);
//! let coded = op.apply(video.view()).unwrap();
//! let params = P2c2Params { iterations: 30, rounds: 1, ..Default::default() };
//! let (est, info) = reconstruct(&op, coded.view(), &params).unwrap();
//! assert_eq!(est.dim(), (4, 16, 16));
//! assert_eq!(info.rounds.len(), 1);
//! ```

pub use crate::shutter::random_binary_mask;

use super::flow::{lucas_kanade, sample_clamped, Flow, FlowParams};
use super::wavelet::Haar2;
use crate::sensing::CodedExposure;
use crate::video::{check_finite, Video};
use crate::{Error, Result};
use ndarray::{Array2, Array3, ArrayView2, Axis, Zip};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Parameters of the P2C2 reconstruction.
///
/// ```
/// let p = codedcam::baseline::p2c2::P2c2Params::default();
/// assert_eq!((p.iterations, p.rounds, p.levels), (200, 3, 3));
/// assert!(p.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct P2c2Params {
    /// Wavelet weight `λ_w` (coded-image units squared, `x` in [0, 1]).
    pub lambda_w: f32,
    /// Haar levels.
    pub levels: usize,
    /// FISTA iterations of Stage A and of each Stage C.
    pub iterations: usize,
    /// Number of Stage B–C rounds (0 = Stage A only, "without Ω").
    pub rounds: usize,
    /// Brightness-constancy weight `μ`.
    pub mu: f32,
    /// Forward/backward consistency threshold `τ`, pixels.
    pub tau: f32,
    /// Optical flow of Stage B. The default smooths it strongly (window σ = 4 px, Tikhonov `1e-2`): the flow is
    /// taken between Stage-A estimates that carry the mask's noise, and a flow that is mostly right everywhere
    /// serves Ω better than a detailed noisy one (measured on translating, rotating and occluding scenes: about
    /// 5–8 dB better than the plain [`FlowParams::default`], and better than no motion at all).
    pub flow: FlowParams,
    /// Power iterations for the Lipschitz constant of Stage C.
    pub power_iterations: usize,
}

impl Default for P2c2Params {
    fn default() -> Self {
        P2c2Params {
            lambda_w: 0.02,
            levels: 3,
            iterations: 200,
            rounds: 3,
            mu: 2.0,
            tau: 0.75,
            flow: FlowParams {
                window_sigma: 4.0,
                regularization: 1e-2,
                ..FlowParams::default()
            },
            power_iterations: 40,
        }
    }
}

impl P2c2Params {
    /// Checks every field.
    ///
    /// ```
    /// let p = codedcam::baseline::p2c2::P2c2Params { lambda_w: -1.0, ..Default::default() };
    /// assert!(p.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<()> {
        if !(self.lambda_w.is_finite() && self.lambda_w >= 0.0) {
            return Err(Error::param(
                "lambda",
                format!("λ_w must be finite and >= 0, got {}", self.lambda_w),
            ));
        }
        if self.levels > 16 {
            return Err(Error::param(
                "levels",
                format!("at most 16 wavelet levels, got {}", self.levels),
            ));
        }
        if self.iterations == 0 || self.iterations > 100_000 {
            return Err(Error::param(
                "iterations",
                format!("iterations must be in 1..=100000, got {}", self.iterations),
            ));
        }
        if self.rounds > 100 {
            return Err(Error::param(
                "rounds",
                format!("at most 100 rounds, got {}", self.rounds),
            ));
        }
        if !(self.mu.is_finite() && self.mu >= 0.0) {
            return Err(Error::param(
                "mu",
                format!("μ must be finite and >= 0, got {}", self.mu),
            ));
        }
        if !(self.tau.is_finite() && self.tau > 0.0) {
            return Err(Error::param(
                "tau",
                format!("τ must be finite and > 0 pixels, got {}", self.tau),
            ));
        }
        if self.power_iterations == 0 || self.power_iterations > 10_000 {
            return Err(Error::param(
                "power-iterations",
                format!("must be in 1..=10000, got {}", self.power_iterations),
            ));
        }
        self.flow.validate()
    }
}

/// Which stage a progress report comes from.
///
/// ```
/// let s = codedcam::baseline::p2c2::P2c2Stage::C { round: 0 };
/// assert_ne!(s, codedcam::baseline::p2c2::P2c2Stage::A);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum P2c2Stage {
    /// Wavelet-sparse recovery without Ω.
    A,
    /// Recovery with the brightness-constancy term of round `round` (0-based).
    C {
        /// The B–C round.
        round: usize,
    },
}

/// One FISTA iteration's report to the observer.
///
/// ```
/// let p = codedcam::baseline::p2c2::P2c2Progress {
///     stage: codedcam::baseline::p2c2::P2c2Stage::A, iteration: 1, iterations: 200, residual: 0.5,
/// };
/// assert_eq!(p.iteration, 1);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct P2c2Progress {
    /// Stage.
    pub stage: P2c2Stage,
    /// Iteration within the stage, 1-based.
    pub iteration: usize,
    /// Iterations of the stage.
    pub iterations: usize,
    /// `‖I − A y‖` at the FISTA extrapolation point of this iteration.
    pub residual: f32,
}

/// One B–C round's figures.
///
/// ```
/// let r = codedcam::baseline::p2c2::P2c2Round { constraints: 10, lipschitz: 5.0 };
/// assert_eq!(r.constraints, 10);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct P2c2Round {
    /// Rows of Ω kept by the consistency check.
    pub constraints: usize,
    /// Lipschitz constant used by Stage C.
    pub lipschitz: f32,
}

/// What the reconstruction did.
///
/// ```
/// let i = codedcam::baseline::p2c2::P2c2Info {
///     lipschitz_a: 4.0, rounds: vec![], stage_a: ndarray::Array3::zeros((1, 1, 1)), residual: 0.0,
/// };
/// assert!(i.rounds.is_empty());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct P2c2Info {
    /// `‖A‖²` (Stage A's Lipschitz constant).
    pub lipschitz_a: f32,
    /// One entry per B–C round.
    pub rounds: Vec<P2c2Round>,
    /// The Stage-A estimate (the result "without Ω").
    pub stage_a: Video,
    /// Final data residual `‖I − A x‖`.
    pub residual: f32,
}

/// [`reconstruct_with`] without an observer.
///
/// ```
/// use codedcam::baseline::p2c2::{reconstruct, P2c2Params};
/// let op = codedcam::sensing::CodedExposure::from_binary(&ndarray::Array3::ones((2, 8, 8))).unwrap();
/// let bad = ndarray::Array2::<f32>::zeros((8, 7));
/// assert!(reconstruct(&op, bad.view(), &P2c2Params::default()).is_err());
/// ```
pub fn reconstruct(
    op: &CodedExposure,
    coded: ArrayView2<'_, f32>,
    params: &P2c2Params,
) -> Result<(Video, P2c2Info)> {
    reconstruct_with(op, coded, params, &mut |_| {})
}

/// Reconstructs a video from a coded image `I = A x` (see the [module docs](self)); `observer` is called after
/// every FISTA iteration.
///
/// ```
/// use codedcam::baseline::p2c2::{random_binary_mask, reconstruct_with, P2c2Params};
/// let op = codedcam::sensing::CodedExposure::from_binary(&random_binary_mask(3, 8, 8, 0.5, 0).unwrap()).unwrap();
/// let coded = op.apply(ndarray::Array3::<f32>::from_elem((3, 8, 8), 0.2).view()).unwrap();
/// let mut calls = 0;
/// let params = P2c2Params { iterations: 10, rounds: 1, ..Default::default() };
/// reconstruct_with(&op, coded.view(), &params, &mut |_| calls += 1).unwrap();
/// assert_eq!(calls, 20);
/// ```
pub fn reconstruct_with(
    op: &CodedExposure,
    coded: ArrayView2<'_, f32>,
    params: &P2c2Params,
    observer: &mut dyn FnMut(&P2c2Progress),
) -> Result<(Video, P2c2Info)> {
    params.validate()?;
    let (h, w) = op.image_dim();
    let t_count = op.frames();
    if coded.shape() != [h, w] {
        return Err(Error::shape("coded image vs mask", &[h, w], coded.shape()));
    }
    check_finite("coded image", coded)?;
    if t_count * h * w > u32::MAX as usize {
        return Err(Error::param(
            "size",
            format!(
                "P2C2 indexes the video with 32 bits; a {t_count} x {h} x {w} video is too large"
            ),
        ));
    }
    let haar = Haar2::new(h, w, params.levels)?;
    let gram = op.gram_diagonal();
    let lipschitz_a = gram.iter().copied().fold(0.0f32, f32::max).max(1e-6);

    let mut x = Array3::<f32>::zeros((t_count, h, w));
    for mut frame in x.axis_iter_mut(Axis(0)) {
        Zip::from(&mut frame)
            .and(&coded)
            .and(&gram)
            .for_each(|o, &i, &g| {
                *o = (i / g.max(1.0)).clamp(0.0, 1.0);
            });
    }
    let mut solver = Fista::new(op, coded, &haar, params.lambda_w);
    solver.run(
        &mut x,
        None,
        lipschitz_a,
        params.iterations,
        P2c2Stage::A,
        observer,
    )?;
    let stage_a = x.clone();

    let mut rounds = Vec::with_capacity(params.rounds);
    for round in 0..params.rounds {
        let omega = Omega::from_flow(&x, params)?;
        let lipschitz =
            solver.lipschitz(&omega, params.mu, lipschitz_a, params.power_iterations)?;
        solver.run(
            &mut x,
            Some((&omega, params.mu)),
            lipschitz,
            params.iterations,
            P2c2Stage::C { round },
            observer,
        )?;
        rounds.push(P2c2Round {
            constraints: omega.rows.len(),
            lipschitz,
        });
    }
    let residual = {
        let ax = op.apply(x.view())?;
        Zip::from(&ax)
            .and(&coded)
            .fold(0.0f32, |acc, &a, &i| acc + (a - i) * (a - i))
            .sqrt()
    };
    Ok((
        x,
        P2c2Info {
            lipschitz_a,
            rounds,
            stage_a,
            residual,
        },
    ))
}

/// One brightness-constancy row: `−x[p] + Σ_k w_k x[q_k]` (flat indices into the `(T, H, W)` video).
#[derive(Debug, Clone, Copy)]
struct OmegaRow {
    p: u32,
    q: [u32; 4],
    w: [f32; 4],
}

/// The sparse brightness-constancy operator Ω.
struct Omega {
    rows: Vec<OmegaRow>,
}

impl Omega {
    fn from_flow(x: &Array3<f32>, params: &P2c2Params) -> Result<Self> {
        let (t_count, h, w) = x.dim();
        let hw = h * w;
        let pairs: Vec<(Flow, Flow)> = (0..t_count.saturating_sub(1))
            .into_par_iter()
            .map(|t| {
                let a = x.index_axis(Axis(0), t);
                let b = x.index_axis(Axis(0), t + 1);
                Ok((
                    lucas_kanade(a, b, &params.flow)?,
                    lucas_kanade(b, a, &params.flow)?,
                ))
            })
            .collect::<Result<_>>()?;
        let mut rows = Vec::new();
        for (t, (fwd, bwd)) in pairs.iter().enumerate() {
            let (bdy, bdx) = (bwd.dy.view(), bwd.dx.view());
            for y in 0..h {
                for xx in 0..w {
                    let (uy, ux) = (fwd.dy[[y, xx]], fwd.dx[[y, xx]]);
                    let (qy, qx) = (y as f32 + uy, xx as f32 + ux);
                    if !(qy >= 0.0 && qx >= 0.0 && qy <= (h - 1) as f32 && qx <= (w - 1) as f32) {
                        continue;
                    }
                    let ey = uy + sample_clamped(&bdy, qy, qx);
                    let ex = ux + sample_clamped(&bdx, qy, qx);
                    if (ey * ey + ex * ex).sqrt() >= params.tau {
                        continue;
                    }
                    let y0 = (qy.floor() as usize).min(h - 1);
                    let x0 = (qx.floor() as usize).min(w - 1);
                    let y1 = (y0 + 1).min(h - 1);
                    let x1 = (x0 + 1).min(w - 1);
                    let (fy, fx) = (qy - y0 as f32, qx - x0 as f32);
                    let base = (t + 1) * hw;
                    rows.push(OmegaRow {
                        p: (t * hw + y * w + xx) as u32,
                        q: [
                            (base + y0 * w + x0) as u32,
                            (base + y0 * w + x1) as u32,
                            (base + y1 * w + x0) as u32,
                            (base + y1 * w + x1) as u32,
                        ],
                        w: [
                            (1.0 - fy) * (1.0 - fx),
                            (1.0 - fy) * fx,
                            fy * (1.0 - fx),
                            fy * fx,
                        ],
                    });
                }
            }
        }
        Ok(Omega { rows })
    }

    /// `grad += μ ΩᵀΩ v` (sequential scatter: deterministic).
    fn add_normal(&self, v: &[f32], mu: f32, grad: &mut [f32]) {
        for r in &self.rows {
            let mut e = -v[r.p as usize];
            for k in 0..4 {
                e += r.w[k] * v[r.q[k] as usize];
            }
            let e = mu * e;
            grad[r.p as usize] -= e;
            for k in 0..4 {
                grad[r.q[k] as usize] += r.w[k] * e;
            }
        }
    }

    /// `‖Ω‖₁‖Ω‖_∞`, an upper bound of `‖Ω‖²`.
    fn norm_bound(&self, len: usize) -> f32 {
        let mut col = vec![0.0f32; len];
        let mut row_max = 0.0f32;
        for r in &self.rows {
            col[r.p as usize] += 1.0;
            let mut s = 1.0;
            for k in 0..4 {
                col[r.q[k] as usize] += r.w[k].abs();
                s += r.w[k].abs();
            }
            row_max = row_max.max(s);
        }
        col.iter().copied().fold(0.0, f32::max) * row_max
    }
}

/// FISTA state and buffers (allocated once).
struct Fista<'a> {
    op: &'a CodedExposure,
    coded: ArrayView2<'a, f32>,
    haar: &'a Haar2,
    lambda: f32,
    resid: Array2<f32>,
    grad: Array3<f32>,
    y: Array3<f32>,
    prev: Array3<f32>,
    scratch: Vec<Vec<f32>>,
}

impl<'a> Fista<'a> {
    fn new(
        op: &'a CodedExposure,
        coded: ArrayView2<'a, f32>,
        haar: &'a Haar2,
        lambda: f32,
    ) -> Self {
        let (h, w) = op.image_dim();
        let t = op.frames();
        Fista {
            op,
            coded,
            haar,
            lambda,
            resid: Array2::zeros((h, w)),
            grad: Array3::zeros((t, h, w)),
            y: Array3::zeros((t, h, w)),
            prev: Array3::zeros((t, h, w)),
            scratch: (0..t).map(|_| vec![0.0; haar.scratch_len()]).collect(),
        }
    }

    /// Power iteration for `‖AᵀA + μΩᵀΩ‖`, × 1.05, within `[‖A‖², ‖A‖² + μ‖Ω‖₁‖Ω‖_∞]`.
    fn lipschitz(&mut self, omega: &Omega, mu: f32, la: f32, iterations: usize) -> Result<f32> {
        let len = self.grad.len();
        let mut rng = ChaCha8Rng::seed_from_u64(0x9c2c);
        self.y
            .iter_mut()
            .for_each(|v| *v = rng.random::<f32>() + 0.5);
        let mut est = la;
        for _ in 0..iterations {
            let norm = self.y.iter().map(|v| v * v).sum::<f32>().sqrt();
            if norm <= 0.0 || !norm.is_finite() {
                break;
            }
            self.y.mapv_inplace(|v| v / norm);
            self.op.apply_into(self.y.view(), self.resid.view_mut())?;
            self.op
                .adjoint_into(self.resid.view(), self.grad.view_mut())?;
            if let (Some(v), Some(g)) = (self.y.as_slice(), self.grad.as_slice_mut()) {
                omega.add_normal(v, mu, g);
            }
            est = self
                .grad
                .iter()
                .zip(self.y.iter())
                .map(|(g, v)| g * v)
                .sum::<f32>();
            std::mem::swap(&mut self.y, &mut self.grad);
        }
        let bound = la + mu * omega.norm_bound(len);
        Ok((1.05 * est).clamp(la, bound.max(la)))
    }

    fn run(
        &mut self,
        x: &mut Array3<f32>,
        omega: Option<(&Omega, f32)>,
        lipschitz: f32,
        iterations: usize,
        stage: P2c2Stage,
        observer: &mut dyn FnMut(&P2c2Progress),
    ) -> Result<()> {
        let step = 1.0 / lipschitz;
        let thresh = self.lambda * step;
        let (ah, aw) = self.haar.approx_dim();
        let haar = *self.haar;
        self.y.assign(x);
        let mut tk = 1.0f32;
        for it in 0..iterations {
            // gradient at y
            self.op.apply_into(self.y.view(), self.resid.view_mut())?;
            Zip::from(&mut self.resid)
                .and(&self.coded)
                .for_each(|r, &i| *r -= i);
            let residual = self.resid.iter().map(|r| r * r).sum::<f32>().sqrt();
            self.op
                .adjoint_into(self.resid.view(), self.grad.view_mut())?;
            if let Some((om, mu)) = omega
                && let (Some(v), Some(g)) = (self.y.as_slice(), self.grad.as_slice_mut())
            {
                om.add_normal(v, mu, g);
            }
            // x_new = clip(prox(y - step grad)); keep the old x in prev
            self.prev.assign(x);
            Zip::from(&mut *x)
                .and(&self.y)
                .and(&self.grad)
                .par_for_each(|o, &y, &g| *o = y - step * g);
            x.axis_iter_mut(Axis(0))
                .into_par_iter()
                .zip(self.scratch.par_iter_mut())
                .try_for_each(|(mut frame, scratch)| -> Result<()> {
                    haar.forward_in_place(frame.view_mut(), scratch)?;
                    for ((r, c), v) in frame.indexed_iter_mut() {
                        if r >= ah || c >= aw {
                            *v = v.signum() * (v.abs() - thresh).max(0.0);
                        }
                    }
                    haar.inverse_in_place(frame.view_mut(), scratch)?;
                    frame.mapv_inplace(|v| v.clamp(0.0, 1.0));
                    Ok(())
                })?;
            let tn = 0.5 * (1.0 + (1.0 + 4.0 * tk * tk).sqrt());
            let beta = (tk - 1.0) / tn;
            tk = tn;
            Zip::from(&mut self.y)
                .and(&*x)
                .and(&self.prev)
                .par_for_each(|y, &xn, &xo| *y = xn + beta * (xn - xo));
            observer(&P2c2Progress {
                stage,
                iteration: it + 1,
                iterations,
                residual,
            });
        }
        Ok(())
    }
}
