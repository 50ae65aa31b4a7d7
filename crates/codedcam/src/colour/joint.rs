//! Joint colour refinement: GAP on the full-resolution colour video with a luminance–chrominance prior.
//!
//! The per-plane route ([`super::ColourMethod::Planes`]) reconstructs the four Bayer sub-lattices as four
//! unrelated grey videos, so it cannot use what the channels share: edges and motion are where the
//! luminance changes, while the chrominance of natural scenes is smooth. The joint refinement starts from
//! the demosaicked per-plane estimate and runs GAP (accelerated, as in [`crate::solve::pnp`]) on the colour
//! video `E (T, H, W, 3)` through the whole forward model `A = Φ ∘ C` (the shutter after the colour filter
//! array). As `C` selects one channel per pixel, `C Cᵀ = I` and `A Aᵀ = Φ Φᵀ`: the projection is GAP's own
//! on the mosaicked video, and only the measured channel of each pixel moves. The prior is spatio-temporal
//! TV ([`crate::solve::prior::Tv3Denoiser`]) on the orthonormal opponent-colour components
//!
//! ```text
//! L = (R + G + B)/√3,   C₁ = (R − B)/√2,   C₂ = (R − 2G + B)/√6
//! ```
//!
//! with weight `σ_k` on `L` and `κ σ_k` on `C₁` and `C₂` (`κ` = [`JointParams::chroma_factor`]): the
//! chrominance is smoothed harder, so detail recovered in one channel is lent to the others. This is the
//! cross-channel coupling that plug-and-play colour SCI gets from a colour denoiser (Yuan et al., "Plug-and-
//! play algorithms for video snapshot compressive imaging", TPAMI 2021), with TV in place of a network.

use super::{mosaic, Bayer, ColourVideo};
use crate::sensing::Mask;
use crate::solve::pnp::Projection;
use crate::solve::prior::{Denoiser, Tv3Denoiser};
use crate::video::check_finite;
use crate::{Error, Result};
use ndarray::{Array2, Array3, ArrayView2, ArrayView4, Axis, Zip};

/// Parameters of [`refine`].
///
/// ```
/// let p = codedcam::colour::JointParams::default();
/// assert!(p.validate().is_ok());
/// assert!(codedcam::colour::JointParams { chroma_factor: -1.0, ..p }.validate().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointParams {
    /// GAP iterations on the colour video (0 keeps the demosaicked per-plane estimate). Each costs about
    /// three full-resolution GAP-TV3 iterations; raising it past the default gains little.
    pub iterations: usize,
    /// The luminance TV weight of the first iteration (video units, as `--tv-weight`).
    pub weight: f32,
    /// The luminance TV weight of the last iteration; the weights in between fall geometrically.
    pub weight_final: f32,
    /// `κ`: the chrominance TV weight as a multiple of the luminance one (1 treats the three components
    /// alike; larger values trust the channels' shared detail more).
    pub chroma_factor: f32,
    /// The temporal weight of the spatio-temporal TV (0 is 2D TV per sub-frame).
    pub temporal_weight: f32,
    /// Chambolle iterations per TV denoising.
    pub tv_iterations: usize,
}

impl Default for JointParams {
    /// Chosen on colour scenes of other seeds than the README's benchmark (see `benches/colour_bayer.py`).
    fn default() -> Self {
        JointParams {
            iterations: 30,
            weight: 0.15,
            weight_final: 0.05,
            chroma_factor: 4.0,
            temporal_weight: 1.0,
            tv_iterations: 5,
        }
    }
}

impl JointParams {
    /// The defaults with the settings a user gave (the command line's `--joint-iterations`,
    /// `--joint-weight FIRST:LAST` and `--chroma-factor`, Python's `joint_iterations=`, `joint_weight=`,
    /// `chroma_factor=`), validated.
    ///
    /// ```
    /// use codedcam::colour::JointParams;
    /// let p = JointParams::with_overrides(Some(5), Some((0.2, 0.1)), None).unwrap();
    /// assert_eq!((p.iterations, p.weight, p.weight_final), (5, 0.2, 0.1));
    /// assert_eq!(p.chroma_factor, JointParams::default().chroma_factor);
    /// assert!(JointParams::with_overrides(None, Some((0.1, 0.2)), None).is_err());
    /// ```
    pub fn with_overrides(
        iterations: Option<usize>,
        weight: Option<(f32, f32)>,
        chroma_factor: Option<f32>,
    ) -> Result<Self> {
        let d = JointParams::default();
        let (weight, weight_final) = weight.unwrap_or((d.weight, d.weight_final));
        let p = JointParams {
            iterations: iterations.unwrap_or(d.iterations),
            weight,
            weight_final,
            chroma_factor: chroma_factor.unwrap_or(d.chroma_factor),
            ..d
        };
        p.validate()?;
        Ok(p)
    }

    /// Checks every setting: weights finite and non-negative, `weight_final ≤ weight`, at most 10 000
    /// iterations, at least one TV iteration.
    ///
    /// ```
    /// let p = codedcam::colour::JointParams { weight_final: 1.0, weight: 0.5, ..Default::default() };
    /// assert!(p.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<()> {
        let finite = |name: &str, v: f32| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(Error::param(
                    name,
                    format!("must be finite and non-negative, got {v}"),
                ))
            }
        };
        finite("joint-weight", self.weight)?;
        finite("joint-weight-final", self.weight_final)?;
        finite("chroma-factor", self.chroma_factor)?;
        finite("temporal-weight", self.temporal_weight)?;
        if self.weight_final > self.weight {
            return Err(Error::param(
                "joint-weight-final",
                format!(
                    "the final weight {} exceeds the first, {}",
                    self.weight_final, self.weight
                ),
            ));
        }
        if self.iterations > 10_000 {
            return Err(Error::param(
                "joint-iterations",
                format!("at most 10000, got {}", self.iterations),
            ));
        }
        if self.tv_iterations == 0 {
            return Err(Error::param("tv-iterations", "must be at least 1"));
        }
        Ok(())
    }

    /// The luminance weight of iteration `i` (0-based).
    ///
    /// ```
    /// let p = codedcam::colour::JointParams { iterations: 3, weight: 0.4, weight_final: 0.1, ..Default::default() };
    /// assert!((p.weight_at(1) - 0.2).abs() < 1e-6 && (p.weight_at(2) - 0.1).abs() < 1e-6);
    /// ```
    pub fn weight_at(&self, i: usize) -> f32 {
        if self.iterations <= 1 || self.weight == 0.0 {
            return self.weight;
        }
        let r = (self.weight_final as f64 / self.weight as f64)
            .powf(i as f64 / (self.iterations - 1) as f64);
        (self.weight as f64 * r) as f32
    }
}

const S3: f32 = 0.577_350_26; // 1/√3
const S2: f32 = std::f32::consts::FRAC_1_SQRT_2;
const S6: f32 = 0.408_248_3; // 1/√6

/// RGB to the orthonormal opponent components (L, C₁, C₂).
fn to_opponent([r, g, b]: [f32; 3]) -> [f32; 3] {
    [S3 * (r + g + b), S2 * (r - b), S6 * (r - 2.0 * g + b)]
}

/// The inverse (the transpose) of [`to_opponent`].
fn from_opponent([l, c1, c2]: [f32; 3]) -> [f32; 3] {
    [
        S3 * l + S2 * c1 + S6 * c2,
        S3 * l - 2.0 * S6 * c2,
        S3 * l - S2 * c1 + S6 * c2,
    ]
}

/// Refines a colour estimate `start (T, H, W, 3)` of the colour video behind the mosaicked coded image
/// `coded (H, W)` taken through `bayer` and `mask (T, H, W)` (see the module docs). `observer` receives the
/// number of iterations done after each. Deterministic for any number of threads.
///
/// ```
/// use codedcam::colour::{mosaic, refine, Bayer, JointParams};
/// use codedcam::sensing::Mask;
/// let truth = ndarray::Array4::<f32>::from_shape_fn((4, 16, 16, 3), |(_, _, x, c)| 0.2 + 0.2 * c as f32 + 0.01 * x as f32);
/// let mask = Mask::Binary(ndarray::Array3::from_shape_fn((4, 16, 16), |(t, y, x)| ((x + 3 * y + t) % 4 == 0) as u8));
/// let op = mask.operator().unwrap();
/// let coded = op.apply(mosaic(Bayer::Rggb, truth.view()).unwrap().view()).unwrap();
/// let start = ndarray::Array4::<f32>::from_elem((4, 16, 16, 3), 0.5);
/// let est = refine(Bayer::Rggb, &mask, coded.view(), start.view(), &JointParams::default(), None).unwrap();
/// let err = |v: &ndarray::Array4<f32>| (v - &truth).mapv(|d| d * d).mean().unwrap();
/// assert!(err(&est) < 0.25 * err(&start));
/// ```
pub fn refine(
    bayer: Bayer,
    mask: &Mask,
    coded: ArrayView2<'_, f32>,
    start: ArrayView4<'_, f32>,
    params: &JointParams,
    observer: Option<&(dyn Fn(usize) + Sync)>,
) -> Result<ColourVideo> {
    params.validate()?;
    let (t, h, w) = mask.dim();
    if coded.dim() != (h, w) {
        return Err(Error::shape("coded image vs mask", &[h, w], coded.shape()));
    }
    if start.dim() != (t, h, w, 3) {
        return Err(Error::shape(
            "colour warm start vs mask",
            &[t, h, w, 3],
            start.shape(),
        ));
    }
    check_finite("coded image", coded)?;
    let op = mask.operator()?;
    let coded = coded.as_standard_layout();
    let smask = op.mask().as_standard_layout().into_owned();
    let gram = op.gram_diagonal();
    let inv_r = Array2::from_shape_fn(
        (h, w),
        |ix| {
            if gram[ix] == 0.0 {
                1.0
            } else {
                1.0 / gram[ix]
            }
        },
    );
    let mut theta = start.as_standard_layout().into_owned();
    let mut projection = Projection::new(smask.view(), coded.view(), inv_r.view(), 1.0);
    let mut ybar = coded.to_owned();
    let mut b = Array2::<f32>::zeros((h, w));
    let mut x = Array3::<f32>::zeros((t, h, w));
    let mut comps = [
        Array3::<f32>::zeros((t, h, w)),
        Array3::<f32>::zeros((t, h, w)),
        Array3::<f32>::zeros((t, h, w)),
    ];
    let mut denoised = Array3::<f32>::zeros((t, h, w));
    let mut tv = Tv3Denoiser::new(params.temporal_weight, params.tv_iterations);
    for i in 0..params.iterations {
        // GAP's projection on the mosaicked video; only each pixel's measured channel moves.
        let theta_m = mosaic(bayer, theta.view())?;
        projection.run(theta_m.view(), &mut ybar, &mut b, &mut x, true, false);
        for ((ti, y, xx), &v) in x.indexed_iter() {
            theta[[ti, y, xx, bayer.channel(y, xx)]] = v;
        }
        // The prior on the opponent components.
        {
            let [l, c1, c2] = &mut comps;
            Zip::from(theta.lanes(Axis(3)))
                .and(l)
                .and(c1)
                .and(c2)
                .for_each(|p, l, c1, c2| {
                    [*l, *c1, *c2] = to_opponent([p[0], p[1], p[2]]);
                });
        }
        let sigma = params.weight_at(i);
        for (k, comp) in comps.iter_mut().enumerate() {
            let s = if k == 0 {
                sigma
            } else {
                sigma * params.chroma_factor
            };
            tv.denoise(comp.view(), s, denoised.view_mut())?;
            std::mem::swap(comp, &mut denoised);
        }
        let [l, c1, c2] = &comps;
        Zip::from(theta.lanes_mut(Axis(3)))
            .and(l)
            .and(c1)
            .and(c2)
            .for_each(|mut p, &l, &c1, &c2| {
                let rgb = from_opponent([l, c1, c2]);
                for c in 0..3 {
                    p[c] = rgb[c].clamp(0.0, 1.0);
                }
            });
        if let Some(o) = observer {
            o(i + 1);
        }
    }
    Ok(theta)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opponent_transform_is_orthonormal() {
        for rgb in [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.3, 0.7, 0.2]] {
            let o = to_opponent(rgb);
            let back = from_opponent(o);
            for c in 0..3 {
                assert!((back[c] - rgb[c]).abs() < 1e-6);
            }
            let n = |v: [f32; 3]| v.iter().map(|a| a * a).sum::<f32>();
            assert!((n(o) - n(rgb)).abs() < 1e-5);
        }
        // Grey has no chrominance.
        let o = to_opponent([0.4, 0.4, 0.4]);
        assert!(o[1].abs() < 1e-7 && o[2].abs() < 1e-7);
    }
}
