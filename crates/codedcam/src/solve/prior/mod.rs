//! Priors as denoisers: the regularisers that the plug-and-play schemes of [`crate::solve::pnp`] combine with
//! the forward operator.
//!
//! A [`Denoiser`] maps a noisy `(T, H, W)` video and a noise level `σ` (standard deviation, in the video's
//! `[0, 1]` units) to an estimate of the clean video. Plug-and-play GAP and ADMM (Yuan et al., CVPR 2020) use
//! it in place of a proximal step, with a noise level that falls from stage to stage.
//!
//! * [`tv`]: 2D total variation per sub-frame (Chambolle or the MATLAB clipping algorithm) and spatio-temporal
//!   TV (Chambolle's projection in 3D, with a temporal weight);
//! * [`dict`]: the learned-dictionary patch prior, K-SVD denoising of every space-time patch over a fixed
//!   dictionary by Batch-OMP (Elad and Aharon 2006);
//! * [`lowrank`]: the nonlocal low-rank prior of DeSCI (Liu et al., TPAMI 2019): block matching over space
//!   and time, then weighted nuclear-norm shrinkage (Gu et al., CVPR 2014) of every group of similar patches.
//!
//! Every denoiser is deterministic: the same input gives bitwise the same output for any number of threads.

pub mod dict;
pub mod lowrank;
pub mod tv;

use crate::{Error, Result};
use ndarray::{ArrayView3, ArrayViewMut3};

pub use dict::DictDenoiser;
pub use lowrank::{LowRankDenoiser, LowRankParams};
pub use tv::{Tv2Denoiser, Tv3Denoiser};

/// A video denoiser: the prior of a plug-and-play scheme.
///
/// Implementations may keep state between calls (warm-started dual variables, the block matching of the
/// last call); [`Denoiser::reset`] forgets it.
///
/// ```
/// use codedcam::solve::prior::{Denoiser, Tv3Denoiser};
/// let noisy = ndarray::Array3::from_shape_fn((4, 8, 8), |(t, y, x)| 0.5 + 0.1 * (((t + y + x) % 2) as f32 - 0.5));
/// let mut out = ndarray::Array3::zeros((4, 8, 8));
/// let mut d = Tv3Denoiser::new(1.0, 20);
/// d.denoise(noisy.view(), 0.1, out.view_mut()).unwrap();
/// assert!(out.iter().all(|v| (v - 0.5).abs() < 0.05));
/// ```
pub trait Denoiser: Send {
    /// A short name for reports ("tv3", "lowrank", ...).
    fn name(&self) -> &'static str;

    /// Writes the estimate of the clean video behind `noisy` into `out` (same shape), for noise of standard
    /// deviation `sigma` (in the video's units).
    fn denoise(
        &mut self,
        noisy: ArrayView3<'_, f32>,
        sigma: f32,
        out: ArrayViewMut3<'_, f32>,
    ) -> Result<()>;

    /// Forgets any state kept from earlier calls.
    fn reset(&mut self) {}
}

/// The checks every denoiser makes first: `out` has the shape of `noisy`, and the noise level (the
/// parameter `name`) is finite and non-negative.
pub(crate) fn check_io(
    noisy: &ArrayView3<'_, f32>,
    out: &ArrayViewMut3<'_, f32>,
    sigma: f32,
    name: &str,
) -> Result<()> {
    if noisy.shape() != out.shape() {
        return Err(Error::shape(
            "denoiser output vs input",
            noisy.shape(),
            out.shape(),
        ));
    }
    if !(sigma.is_finite() && sigma >= 0.0) {
        return Err(Error::param(
            name,
            format!("must be finite and non-negative, got {sigma}"),
        ));
    }
    Ok(())
}
