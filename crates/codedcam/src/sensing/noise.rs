//! Sensor noise: Poisson photon noise and Gaussian read noise.
//!
//! Units: the coded image is in the sum-of-sub-frames units of [`crate::video`]. The sensor's **full scale**
//! is the reading of a white scene at the most-exposed pixel, `max_p Σ_t S_t(p)` (for a single-bump mask of
//! length L that is L; for a global shutter T). Noise levels are fractions of full scale
//! ([`NoiseUnit::FullScale`]) or grey levels of an 8-bit image of full scale ([`NoiseUnit::Grey8`], the unit
//! of the paper's Table 1: σ = 4 grey levels is `4/255` of full scale).
//!
//! Every draw is seeded; each image row has its own random stream, so the result is the same whatever the
//! number of threads.

use crate::video::{check_finite, CodedImage};
use crate::{Error, Result};
use ndarray::Axis;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};
use rayon::prelude::*;

/// The unit in which a noise standard deviation is given.
///
/// ```
/// use codedcam::sensing::NoiseUnit;
/// assert!((NoiseUnit::Grey8.to_fullscale(255.0) - 1.0).abs() < 1e-12);
/// assert_eq!(NoiseUnit::FullScale.to_fullscale(0.1), 0.1);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum NoiseUnit {
    /// A fraction of the sensor's full scale.
    FullScale,
    /// Grey levels of an 8-bit image spanning full scale (1 grey level = 1/255 of full scale).
    Grey8,
}

impl NoiseUnit {
    /// Converts a value in this unit to a fraction of full scale.
    ///
    /// ```
    /// assert!((codedcam::sensing::NoiseUnit::Grey8.to_fullscale(51.0) - 0.2).abs() < 1e-12);
    /// ```
    pub fn to_fullscale(self, v: f64) -> f64 {
        match self {
            NoiseUnit::FullScale => v,
            NoiseUnit::Grey8 => v / 255.0,
        }
    }
}

/// A sensor noise model: photon noise (optional) followed by Gaussian read noise.
///
/// ```
/// use codedcam::sensing::{NoiseModel, NoiseUnit};
/// let model = NoiseModel { read_sigma: 4.0, read_unit: NoiseUnit::Grey8, photons: None, seed: 7 };
/// let clean = ndarray::Array2::<f32>::from_elem((64, 64), 1.0);
/// let noisy = model.corrupt(&clean, 2.0).unwrap();
/// assert_ne!(noisy, clean);
/// assert_eq!(noisy, model.corrupt(&clean, 2.0).unwrap()); // same seed, same image
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NoiseModel {
    /// Standard deviation of the additive, signal-independent read noise, in `read_unit`.
    pub read_sigma: f64,
    /// The unit of `read_sigma`.
    pub read_unit: NoiseUnit,
    /// Photo-electrons collected at full scale (the full-well capacity used); `None` disables photon noise.
    /// A pixel reading `I` collects `I / full_scale · photons` electrons, drawn from a Poisson law.
    pub photons: Option<f64>,
    /// Seed of the random streams.
    pub seed: u64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        NoiseModel {
            read_sigma: 0.0,
            read_unit: NoiseUnit::FullScale,
            photons: None,
            seed: 0,
        }
    }
}

impl NoiseModel {
    /// Checks the parameters: finite, non-negative σ, positive finite photon count.
    ///
    /// ```
    /// let mut m = codedcam::sensing::NoiseModel::default();
    /// m.read_sigma = -1.0;
    /// assert!(m.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<()> {
        if !self.read_sigma.is_finite() || self.read_sigma < 0.0 {
            return Err(Error::param(
                "read-noise",
                format!("must be a finite value >= 0, got {}", self.read_sigma),
            ));
        }
        if let Some(n) = self.photons
            && (!n.is_finite() || n <= 0.0)
        {
            return Err(Error::param(
                "photons",
                format!("must be a finite photo-electron count > 0, got {n}"),
            ));
        }
        Ok(())
    }

    /// True when the model adds no noise at all.
    ///
    /// ```
    /// assert!(codedcam::sensing::NoiseModel::default().is_noiseless());
    /// ```
    pub fn is_noiseless(&self) -> bool {
        self.read_sigma == 0.0 && self.photons.is_none()
    }

    /// Returns a noisy copy of `coded`, whose full scale is `full_scale` (in coded-image units).
    ///
    /// ```
    /// use codedcam::sensing::NoiseModel;
    /// let clean = ndarray::Array2::<f32>::from_elem((8, 8), 0.5);
    /// assert_eq!(NoiseModel::default().corrupt(&clean, 1.0).unwrap(), clean);
    /// ```
    pub fn corrupt(&self, coded: &CodedImage, full_scale: f64) -> Result<CodedImage> {
        let mut out = coded.clone();
        self.corrupt_in_place(&mut out, full_scale)?;
        Ok(out)
    }

    /// Adds noise to `coded` in place.
    ///
    /// ```
    /// use codedcam::sensing::{NoiseModel, NoiseUnit};
    /// let mut img = ndarray::Array2::<f32>::from_elem((8, 8), 0.5);
    /// let m = NoiseModel { read_sigma: 0.01, read_unit: NoiseUnit::FullScale, photons: Some(1000.0), seed: 1 };
    /// m.corrupt_in_place(&mut img, 1.0).unwrap();
    /// assert!(img.iter().any(|&v| v != 0.5));
    /// ```
    pub fn corrupt_in_place(&self, coded: &mut CodedImage, full_scale: f64) -> Result<()> {
        self.validate()?;
        if !full_scale.is_finite() || full_scale <= 0.0 {
            return Err(Error::param(
                "full-scale",
                format!("must be a finite value > 0, got {full_scale}"),
            ));
        }
        check_finite("coded image", coded.view())?;
        if self.is_noiseless() {
            return Ok(());
        }
        let sigma = self.read_unit.to_fullscale(self.read_sigma) * full_scale;
        let read =
            Normal::new(0.0, sigma).map_err(|e| Error::param("read-noise", e.to_string()))?;
        let photons = self.photons;
        let seed = self.seed;
        coded
            .axis_iter_mut(Axis(0))
            .into_par_iter()
            .enumerate()
            .for_each(|(row, mut line)| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(row as u64);
                for v in line.iter_mut() {
                    let mut x = *v as f64;
                    if let Some(n) = photons {
                        let lambda = (x.max(0.0) / full_scale) * n;
                        let electrons = if lambda > 0.0 {
                            Poisson::new(lambda)
                                .map(|p| p.sample(&mut rng))
                                .unwrap_or(0.0)
                        } else {
                            0.0
                        };
                        x = electrons / n * full_scale;
                    }
                    if sigma > 0.0 {
                        x += read.sample(&mut rng);
                    }
                    *v = x as f32;
                }
            });
        Ok(())
    }
}
