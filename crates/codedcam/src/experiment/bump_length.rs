//! The paper's Table 1: reconstruction PSNR over bump length `L` × read-noise σ (8-bit grey levels of full
//! scale), with the pixel-bump shutter and per-patch OMP over a (learned) dictionary.
//!
//! ```
//! use codedcam::experiment::{bump_length::*, builtin_scenes};
//! let mut cfg = BumpLengthConfig::quick();
//! cfg.bumps = vec![2];
//! cfg.sigmas = vec![0.0];
//! let dict = codedcam::dict::dct::dct3(9, 7).unwrap();
//! cfg.validate(&dict).unwrap();
//! let scene = &builtin_scenes(1, 9, 16).unwrap()[0];
//! let cell = cfg.cells()[0];
//! let (row, video) = run_cell(&cfg, cell, scene, &dict, None).unwrap();
//! assert_eq!((row.bump, row.sigma), (2, 0.0));
//! assert!(row.psnr > 15.0);
//! assert_eq!(video.dim(), (9, 16, 16));
//! ```

use super::common::{
    check_frames, first_frames, mean_table, omp, score, sorted_distinct, Observer, OmpSettings,
    StudyScene, Table,
};
use crate::dict::Dictionary;
use crate::error::{Error, Result};
use crate::sensing::{Adc, CodedExposure, NoiseModel, NoiseUnit, Sensor};
use crate::shutter::{ShutterKind, ShutterSpec};
use crate::video::Video;

/// What the study runs.
///
/// ```
/// let c = codedcam::experiment::bump_length::BumpLengthConfig::full();
/// assert_eq!(c.bumps, (1..=10).collect::<Vec<_>>());
/// assert_eq!(c.frames, 18);
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BumpLengthConfig {
    /// Sub-frames per coded image `T` (the dictionary's).
    pub frames: usize,
    /// Bump lengths `L` to try, each in `1..=T`.
    pub bumps: Vec<usize>,
    /// Read-noise standard deviations, in 8-bit grey levels of full scale.
    pub sigmas: Vec<f64>,
    /// ADC bits (`None`: analogue values).
    pub bits: Option<u32>,
    /// What σ's full scale is: see [`FullScale`].
    pub full_scale: FullScale,
    /// OMP settings.
    pub omp: OmpSettings,
    /// Seed of masks and noise.
    pub seed: u64,
}

impl BumpLengthConfig {
    /// The paper's grid: `L = 1..=10`, σ ∈ {0, 1, 4, 8, 15, 40}, at `T = 18` (the largest built-in dictionary;
    /// the paper's Table 1 is at a higher frame rate than the built-ins offer).
    ///
    /// ```
    /// assert_eq!(codedcam::experiment::bump_length::BumpLengthConfig::full().sigmas.len(), 6);
    /// ```
    pub fn full() -> Self {
        BumpLengthConfig {
            frames: 18,
            bumps: (1..=10).collect(),
            sigmas: vec![0.0, 1.0, 4.0, 8.0, 15.0, 40.0],
            bits: None,
            full_scale: FullScale::Frames,
            omp: OmpSettings::default(),
            seed: 0,
        }
    }

    /// A reduced grid for quick runs: `T = 9`, `L ∈ {1, 2, 4, 6}`, σ ∈ {0, 40}, stride 2.
    ///
    /// ```
    /// assert_eq!(codedcam::experiment::bump_length::BumpLengthConfig::quick().frames, 9);
    /// ```
    pub fn quick() -> Self {
        BumpLengthConfig {
            frames: 9,
            bumps: vec![1, 2, 4, 6],
            sigmas: vec![0.0, 40.0],
            omp: OmpSettings {
                stride: 2,
                ..OmpSettings::default()
            },
            ..Self::full()
        }
    }

    /// Checks the grid against the dictionary.
    ///
    /// ```
    /// let mut c = codedcam::experiment::bump_length::BumpLengthConfig::quick();
    /// let d = codedcam::dict::dct::dct3(9, 3).unwrap();
    /// assert!(c.validate(&d).is_ok());
    /// c.bumps.push(10);
    /// assert!(c.validate(&d).is_err());
    /// ```
    pub fn validate(&self, dict: &Dictionary) -> Result<()> {
        check_frames("dictionary", dict, self.frames)?;
        if self.bumps.is_empty() || self.sigmas.is_empty() {
            return Err(Error::param(
                "bumps",
                "the study needs at least one bump length and one sigma",
            ));
        }
        if let Some(&b) = self.bumps.iter().find(|&&b| b == 0 || b > self.frames) {
            return Err(Error::param(
                "bumps",
                format!("bump length {b} is outside 1..={}", self.frames),
            ));
        }
        if let Some(s) = self.sigmas.iter().find(|s| !s.is_finite() || **s < 0.0) {
            return Err(Error::param(
                "sigmas",
                format!("read-noise sigma must be finite and >= 0, got {s}"),
            ));
        }
        if let Some(b) = self.bits
            && !(1..=24).contains(&b)
        {
            return Err(Error::param("bits", format!("must be in 1..=24, got {b}")));
        }
        self.omp.params().validate()?;
        Ok(())
    }

    /// The cells, bump-major.
    ///
    /// ```
    /// let c = codedcam::experiment::bump_length::BumpLengthConfig::quick();
    /// assert_eq!(c.cells().len(), 8);
    /// ```
    pub fn cells(&self) -> Vec<BumpLengthCell> {
        self.bumps
            .iter()
            .flat_map(|&bump| {
                self.sigmas
                    .iter()
                    .map(move |&sigma| BumpLengthCell { bump, sigma })
            })
            .collect()
    }
}

/// The full scale that the read-noise σ (in 8-bit grey levels) and the ADC refer to.
///
/// ```
/// use codedcam::experiment::bump_length::FullScale;
/// assert_eq!(FullScale::Frames.value(9, 2), 9.0);
/// assert_eq!(FullScale::Mask.value(9, 2), 2.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FullScale {
    /// One fixed sensor for every bump length: full scale is a white pixel open all `T` sub-frames, so a
    /// longer bump collects more signal over the same read noise.
    Frames,
    /// Full scale follows the mask (`max_p Σ_t S_t(p)`, i.e. `L`, as [`Sensor::capture`] does): the gain is
    /// re-set per bump length so signal and noise scale together.
    Mask,
}

impl FullScale {
    /// The full scale in coded-image units for `frames` sub-frames and bump length `bump`.
    ///
    /// ```
    /// assert_eq!(codedcam::experiment::bump_length::FullScale::Frames.value(18, 3), 18.0);
    /// ```
    pub fn value(self, frames: usize, bump: usize) -> f64 {
        match self {
            FullScale::Frames => frames as f64,
            FullScale::Mask => bump as f64,
        }
    }
}

/// One cell of the grid.
///
/// ```
/// let c = codedcam::experiment::bump_length::BumpLengthCell { bump: 2, sigma: 4.0 };
/// assert_eq!(c.key("mix-100"), "mix-100|2|4");
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BumpLengthCell {
    /// Bump length `L`.
    pub bump: usize,
    /// Read-noise σ in grey levels.
    pub sigma: f64,
}

impl BumpLengthCell {
    /// The key of this cell on `scene`, as [`BumpLengthRow::key`] gives it.
    ///
    /// ```
    /// let c = codedcam::experiment::bump_length::BumpLengthCell { bump: 1, sigma: 0.5 };
    /// assert_eq!(c.key("a"), "a|1|0.5");
    /// ```
    pub fn key(&self, scene: &str) -> String {
        format!("{scene}|{}|{}", self.bump, self.sigma)
    }
}

/// One result: a cell on a scene.
///
/// ```
/// let r = codedcam::experiment::bump_length::BumpLengthRow { scene: "a".into(), bump: 1, sigma: 0.0,
///     psnr: 30.0, ssim: 0.9, rmse: 0.1, seconds: 1.0 };
/// assert_eq!(r.key(), "a|1|0");
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BumpLengthRow {
    /// Scene name.
    pub scene: String,
    /// Bump length `L`.
    pub bump: usize,
    /// Read-noise σ in grey levels.
    pub sigma: f64,
    /// Mean per-frame PSNR (dB).
    pub psnr: f64,
    /// Mean per-frame SSIM.
    pub ssim: f64,
    /// The paper's normalised RMSE.
    pub rmse: f64,
    /// Reconstruction time in seconds.
    pub seconds: f64,
}

impl BumpLengthRow {
    /// The cell key (`scene|bump|sigma`).
    ///
    /// ```
    /// let r = codedcam::experiment::bump_length::BumpLengthRow { scene: "s".into(), bump: 3, sigma: 40.0,
    ///     psnr: 0.0, ssim: 0.0, rmse: 0.0, seconds: 0.0 };
    /// assert_eq!(r.key(), "s|3|40");
    /// ```
    pub fn key(&self) -> String {
        BumpLengthCell {
            bump: self.bump,
            sigma: self.sigma,
        }
        .key(&self.scene)
    }
}

/// Simulates and reconstructs one cell on one scene (its first `T` frames): pixel-bump mask of bump `L` and
/// the dictionary's window size, read noise σ grey levels of `config.full_scale` (then the ADC, if any), OMP; returns the row and the reconstruction clamped to `[0, 1]`.
///
/// The mask seed is `config.seed`; the noise seed is `config.seed` plus the bump length, so every σ of a bump
/// length sees the same mask and the same noise pattern, scaled.
///
/// ```
/// use codedcam::experiment::{bump_length::*, StudyScene};
/// let cfg = BumpLengthConfig { frames: 4, ..BumpLengthConfig::quick() };
/// let d = codedcam::dict::dct::dct3(4, 3).unwrap();
/// let scene = StudyScene { name: "short".into(), video: ndarray::Array3::zeros((3, 8, 8)) };
/// assert!(run_cell(&cfg, BumpLengthCell { bump: 1, sigma: 0.0 }, &scene, &d, None).is_err());
/// ```
pub fn run_cell(
    config: &BumpLengthConfig,
    cell: BumpLengthCell,
    scene: &StudyScene,
    dict: &Dictionary,
    observer: Option<Observer<'_>>,
) -> Result<(BumpLengthRow, Video)> {
    config.validate(dict)?;
    let truth = first_frames(scene, config.frames, dict.patch())?;
    let (_, h, w) = truth.dim();
    let spec = ShutterSpec {
        kind: ShutterKind::PixelBump,
        frames: config.frames,
        bump: Some(cell.bump),
        patch: Some(dict.patch()),
        order: None,
    };
    let mask = spec.generate(h, w, config.seed)?;
    let op = CodedExposure::from_binary(&mask)?;
    let noise = NoiseModel {
        read_sigma: cell.sigma,
        read_unit: NoiseUnit::Grey8,
        photons: None,
        seed: config.seed.wrapping_add(cell.bump as u64),
    };
    let full_scale = match config.full_scale {
        FullScale::Mask => Sensor::full_scale(&op),
        f => f.value(config.frames, cell.bump),
    };
    let mut coded = op.apply(truth.view())?;
    noise.corrupt_in_place(&mut coded, full_scale)?;
    if let Some(bits) = config.bits {
        Adc::new(bits, full_scale)?.quantize(&mut coded);
    }
    let (est, seconds) = omp(&op, coded.view(), dict, &config.omp, observer)?;
    let (m, est) = score(&truth, est, seconds)?;
    Ok((
        BumpLengthRow {
            scene: scene.name.clone(),
            bump: cell.bump,
            sigma: cell.sigma,
            psnr: m.psnr,
            ssim: m.ssim,
            rmse: m.rmse,
            seconds: m.seconds,
        },
        est,
    ))
}

/// Table 1: mean PSNR over scenes, one row per bump length, one column per σ, best bump length per column.
///
/// ```
/// use codedcam::experiment::bump_length::{table, BumpLengthRow};
/// let row = |bump, sigma, psnr| BumpLengthRow { scene: "a".into(), bump, sigma, psnr, ssim: 0.0, rmse: 0.0, seconds: 0.0 };
/// let t = table(&[row(1, 0.0, 30.0), row(2, 0.0, 28.0), row(1, 40.0, 10.0), row(2, 40.0, 12.0)]);
/// assert_eq!(t.best, vec![Some(0), Some(1)]);
/// ```
pub fn table(rows: &[BumpLengthRow]) -> Table {
    let bumps = sorted_distinct(rows, |r| r.bump);
    let sigmas = sorted_distinct(rows, |r| r.sigma);
    mean_table(
        rows,
        "L \\ σ",
        bumps.iter().map(|b| b.to_string()).collect(),
        sigmas.iter().map(|s| format!("σ = {s}")).collect(),
        |r| (r.bump.to_string(), format!("σ = {}", r.sigma)),
        |r| r.psnr,
        true,
    )
}
