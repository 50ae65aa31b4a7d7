//! The paper's Fig. 9: per-patch OMP over a learned dictionary against GAP-TV, flexible voxels, P2C2 and
//! thin-out, at gains (sub-frames per coded image) `T = 9, 18, 32`.
//!
//! Each method sees the mask it was designed for (the masks `codedcam reconstruct --solver` expects):
//!
//! | method | mask |
//! |---|---|
//! | `omp` (learned dictionary), `gap-tv` | pixel-bump (bump `max(2, ⌊T/9⌋)`, 7 × 7 coverage), one mask for both |
//! | `flexible-voxels` | grid of block [`crate::shutter::Grid::default_block`] `b`: 3, 3, 4 for T = 9, 18, 32 |
//! | `p2c2` | i.i.d. Bernoulli(0.5) per pixel and sub-frame |
//! | `thin-out` | `k_y × k_x = T` slots of one sub-frame ([`thin_out_factors`]: 3 × 3, 3 × 6, 4 × 8) |
//!
//! The grid supports blocks of 2, 3, 4 or 8 with `b² ≤ T`, so at `T = 18` and 32 a grid slot spans 2
//! sub-frames: flexible voxels resolves at most `b²` distinct times, thin-out all `T` (at `1/T` of the pixels).
//!
//! The solvers run with their defaults (GAP-TV: 50 iterations, Chambolle TV 0.4 → 0.2; P2C2: 3 flow rounds),
//! except the configurable GAP-TV and P2C2 iteration counts. The OMP dictionary of each gain is given to
//! [`run_cell`] by the caller (the CLI: the built-in one for `T = 9` and 18, one trained with
//! [`MethodsConfig::learn`] for other `T`).
//!
//! ```no_run
//! use codedcam::experiment::{builtin_scenes, methods::*};
//! let cfg = MethodsConfig::quick();
//! let cell = MethodsCell { method: Method::ThinOut, gain: 9 };
//! let scene = &builtin_scenes(1, 9, 48).unwrap()[0];
//! let (row, video) = run_cell(&cfg, cell, scene, &[], None).unwrap(); // no dictionary needed
//! assert_eq!(video.dim(), (9, 48, 48));
//! ```

use super::common::{
    capture, check_bump, check_unique, first_frames, grey8_read_noise, impl_has_scores, mean_table,
    omp, score, CellProgress, LearnSettings, Metric, Observer, OmpSettings, StudyScene, Table,
};
use crate::baseline::{flexible_voxels, p2c2, thin_out};
use crate::dict::Dictionary;
use crate::error::{Error, Result};
use crate::shutter::{Shutter, ShutterKind, ShutterSpec, DEFAULT_PATCH};
use crate::solve::gap_tv::{self, GapTvParams};
use crate::video::{BinaryMask, Video};
use std::time::Instant;

/// The reconstruction methods of Fig. 9.
///
/// ```
/// use codedcam::experiment::methods::Method;
/// assert_eq!(Method::FlexibleVoxels.name(), "flexible-voxels");
/// assert_eq!(Method::P2c2.shutter(), codedcam::shutter::ShutterKind::Bernoulli);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The paper's per-patch OMP over a learned dictionary.
    Omp,
    /// GAP-TV (Yuan 2016).
    GapTv,
    /// Flexible voxels (Gupta et al. 2010).
    FlexibleVoxels,
    /// P2C2 (Reddy et al. 2011) on one coded image.
    P2c2,
    /// The camera's thin-out mode.
    ThinOut,
}

impl Method {
    /// All five, OMP first.
    pub const ALL: [Method; 5] = [
        Method::Omp,
        Method::GapTv,
        Method::FlexibleVoxels,
        Method::P2c2,
        Method::ThinOut,
    ];

    /// The name in files, as `codedcam reconstruct --solver` spells it (the type's example).
    pub fn name(self) -> &'static str {
        match self {
            Method::Omp => "omp",
            Method::GapTv => "gap-tv",
            Method::FlexibleVoxels => "flexible-voxels",
            Method::P2c2 => "p2c2",
            Method::ThinOut => "thin-out",
        }
    }

    /// The sampling function of the method's own mask (see the [module docs](self); the type's example).
    pub fn shutter(self) -> ShutterKind {
        match self {
            Method::Omp | Method::GapTv => ShutterKind::PixelBump,
            Method::FlexibleVoxels => ShutterKind::Grid,
            Method::P2c2 => ShutterKind::Bernoulli,
            Method::ThinOut => ShutterKind::ThinOut,
        }
    }
}

/// The thin-out factors `(k_y, k_x)` for `T` sub-frames: `k_y·k_x = T` with `k_y ≤ k_x` as close as possible
/// (one sub-frame per slot).
///
/// ```
/// use codedcam::experiment::methods::thin_out_factors;
/// assert_eq!([9, 18, 32].map(thin_out_factors), [(3, 3), (3, 6), (4, 8)]);
/// ```
pub fn thin_out_factors(frames: usize) -> (usize, usize) {
    let ky = (1..=frames.max(1))
        .take_while(|k| k * k <= frames)
        .filter(|k| frames.is_multiple_of(*k))
        .last()
        .unwrap_or(1);
    (ky, frames.max(1) / ky)
}

/// What the study runs.
///
/// ```
/// use codedcam::experiment::methods::{Method, MethodsConfig};
/// let c = MethodsConfig::full();
/// assert_eq!(c.cells().len(), 15);
/// assert_eq!(c.frames(), 32);
/// assert!(c.validate().is_ok());
/// let q = MethodsConfig::quick();
/// assert_eq!((q.cells()[5].gain, q.cells()[5].method), (18, Method::Omp));
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodsConfig {
    /// Gains: sub-frames per coded image `T`.
    pub gains: Vec<usize>,
    /// Methods.
    pub methods: Vec<Method>,
    /// Bump length of the pixel-bump mask (`None`: the default, `max(2, ⌊T/9⌋)`).
    pub bump: Option<usize>,
    /// Read noise σ in 8-bit grey levels of full scale.
    pub sigma: f64,
    /// OMP settings.
    pub omp: OmpSettings,
    /// GAP-TV iterations.
    pub gap_tv_iterations: usize,
    /// P2C2 FISTA iterations per stage.
    pub p2c2_iterations: usize,
    /// P2C2 optical-flow (brightness-constancy) rounds.
    pub p2c2_rounds: usize,
    /// Atoms of a dictionary trained for a gain without a built-in dictionary.
    pub train_atoms: usize,
    /// How such a dictionary is trained (7 × 7 patches).
    pub learn: LearnSettings,
    /// Seed of masks and noise.
    pub seed: u64,
}

impl MethodsConfig {
    /// Gains 9, 18, 32, all five methods, noiseless; a 2048-atom dictionary trained for `T = 32` (the type's
    /// example).
    pub fn full() -> Self {
        MethodsConfig {
            gains: vec![9, 18, 32],
            methods: Method::ALL.to_vec(),
            bump: None,
            sigma: 0.0,
            omp: OmpSettings::default(),
            gap_tv_iterations: GapTvParams::default().iterations,
            p2c2_iterations: p2c2::P2c2Params::default().iterations,
            p2c2_rounds: p2c2::P2c2Params::default().rounds,
            train_atoms: 2048,
            learn: LearnSettings::full(),
            seed: 0,
        }
    }

    /// Gains 9 and 18 only (no training), OMP stride 2, 20 GAP-TV iterations, P2C2 with 20 iterations and
    /// one flow round (the type's example).
    pub fn quick() -> Self {
        MethodsConfig {
            gains: vec![9, 18],
            omp: OmpSettings {
                stride: 2,
                ..OmpSettings::default()
            },
            gap_tv_iterations: 20,
            p2c2_iterations: 20,
            p2c2_rounds: 1,
            train_atoms: 300,
            learn: LearnSettings::quick(),
            ..Self::full()
        }
    }

    /// The largest gain: the frames every video needs (the type's example).
    pub fn frames(&self) -> usize {
        self.gains.iter().copied().max().unwrap_or(0)
    }

    /// Checks the configuration (the type's example).
    pub fn validate(&self) -> Result<()> {
        if self.cells().is_empty() {
            return Err(Error::param(
                "gains",
                "the study needs at least one gain and one method",
            ));
        }
        if let Some(&g) = self.gains.iter().find(|&&g| !(2..=256).contains(&g)) {
            return Err(Error::param(
                "gains",
                format!("gains (sub-frames T) must be in 2..=256, got {g}"),
            ));
        }
        for &g in &self.gains {
            check_bump(self.bump, g)?;
        }
        check_unique("gains", self.cells().iter().map(|c| c.key("")))?;
        if !self.sigma.is_finite() || self.sigma < 0.0 {
            return Err(Error::param(
                "sigma",
                format!("must be finite and >= 0, got {}", self.sigma),
            ));
        }
        if self.gap_tv_iterations == 0 || self.p2c2_iterations == 0 {
            return Err(Error::param(
                "iterations",
                "GAP-TV and P2C2 need at least one iteration",
            ));
        }
        if self.methods.contains(&Method::Omp) {
            self.learn.validate(self.train_atoms, DEFAULT_PATCH)?;
        }
        self.omp.params().validate()?;
        Ok(())
    }

    /// The cells: gain-major, methods in the given order (the type's example).
    pub fn cells(&self) -> Vec<MethodsCell> {
        self.gains
            .iter()
            .flat_map(|&gain| {
                self.methods
                    .iter()
                    .map(move |&method| MethodsCell { method, gain })
            })
            .collect()
    }

    /// The mask of a method at a gain for an `h × w` image (see the [module docs](self)).
    ///
    /// ```
    /// use codedcam::experiment::methods::{Method, MethodsConfig};
    /// let m = MethodsConfig::quick().mask(Method::ThinOut, 18, 12, 12).unwrap();
    /// assert!(m.sum_axis(ndarray::Axis(0)).iter().all(|&n| n == 1));
    /// ```
    pub fn mask(&self, method: Method, gain: usize, h: usize, w: usize) -> Result<BinaryMask> {
        if method == Method::ThinOut {
            let (factor_y, factor_x) = thin_out_factors(gain);
            let t = thin_out::ThinOut {
                frames: gain,
                factor_y,
                factor_x,
            };
            return t.generate(h, w, self.seed);
        }
        ShutterSpec {
            kind: method.shutter(),
            frames: gain,
            bump: self.bump,
            patch: Some(DEFAULT_PATCH),
            order: None,
        }
        .generate(h, w, self.seed)
    }
}

/// One cell (see [`MethodsRow`]'s example).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MethodsCell {
    /// The method.
    pub method: Method,
    /// The gain `T`.
    pub gain: usize,
}

impl MethodsCell {
    /// The key of this cell on `scene` (`scene|method|gain`), as [`MethodsRow::key`] gives it.
    pub fn key(&self, scene: &str) -> String {
        format!("{scene}|{}|{}", self.method.name(), self.gain)
    }
}

/// One result.
///
/// ```
/// use codedcam::experiment::methods::*;
/// let r = MethodsRow { scene: "a".into(), method: Method::Omp, gain: 9, psnr: 30.0, ssim: 0.9, rmse: 0.1,
///     seconds: 1.0 };
/// assert_eq!(r.key(), "a|omp|9");
/// assert_eq!(MethodsCell { method: Method::Omp, gain: 9 }.key("a"), r.key());
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MethodsRow {
    /// Scene name.
    pub scene: String,
    /// The method.
    pub method: Method,
    /// The gain `T`.
    pub gain: usize,
    /// Mean per-frame PSNR (dB).
    pub psnr: f64,
    /// Mean per-frame SSIM.
    pub ssim: f64,
    /// The paper's normalised RMSE.
    pub rmse: f64,
    /// Reconstruction time in seconds.
    pub seconds: f64,
}

impl MethodsRow {
    /// The cell key (`scene|method|gain`).
    pub fn key(&self) -> String {
        MethodsCell {
            method: self.method,
            gain: self.gain,
        }
        .key(&self.scene)
    }
}

impl_has_scores!(MethodsRow);

/// Simulates and reconstructs one cell on one scene (its first `T` frames): the method's own mask, read
/// noise `config.sigma`, the method's reconstruction (OMP over the dictionary of `dicts` with `T` sub-frames);
/// returns the row and the reconstruction clamped to `[0, 1]`. See the [module example](self).
pub fn run_cell(
    config: &MethodsConfig,
    cell: MethodsCell,
    scene: &StudyScene,
    dicts: &[Dictionary],
    observer: Option<Observer<'_>>,
) -> Result<(MethodsRow, Video)> {
    let t = cell.gain;
    let truth = first_frames(scene, t, DEFAULT_PATCH)?;
    let (_, h, w) = truth.dim();
    let mask = config.mask(cell.method, t, h, w)?;
    let (op, coded) = capture(&mask, &truth, grey8_read_noise(config.sigma, config.seed))?;
    let report = |done: usize, total: usize| {
        if let Some(o) = observer {
            o(CellProgress { done, total })
        }
    };
    let start = Instant::now();
    let est = match cell.method {
        Method::Omp => {
            let dict = dicts.iter().find(|d| d.frames() == t).ok_or_else(|| {
                Error::param(
                    "dictionaries",
                    format!("no dictionary of T = {t} sub-frames was given for OMP"),
                )
            })?;
            omp(&op, coded.view(), dict, &config.omp, observer)?.0
        }
        Method::GapTv => {
            let params = GapTvParams {
                iterations: config.gap_tv_iterations,
                ..GapTvParams::default()
            };
            let obs = |r: gap_tv::IterationReport| report(r.iteration, r.iterations);
            gap_tv::reconstruct(&op, coded.view(), &params, Some(&obs))?.0
        }
        Method::FlexibleVoxels => {
            let params = flexible_voxels::FlexibleVoxelsParams::default();
            flexible_voxels::reconstruct(&op, coded.view(), &params)?.0
        }
        Method::P2c2 => {
            let params = p2c2::P2c2Params {
                iterations: config.p2c2_iterations,
                rounds: config.p2c2_rounds,
                ..p2c2::P2c2Params::default()
            };
            let total = params.iterations * (params.rounds + 1);
            let mut obs = |p: &p2c2::P2c2Progress| {
                let stage = match p.stage {
                    p2c2::P2c2Stage::A => 0,
                    p2c2::P2c2Stage::C { round } => round + 1,
                };
                report(stage * p.iterations + p.iteration, total)
            };
            p2c2::reconstruct_with(&op, coded.view(), &params, &mut obs)?.0
        }
        Method::ThinOut => {
            let params = thin_out::ThinOutParams::default();
            thin_out::reconstruct(&op, coded.view(), &params)?.0
        }
    };
    let (s, est) = score(&truth, est, start.elapsed().as_secs_f64())?;
    Ok((
        MethodsRow {
            scene: scene.name.clone(),
            method: cell.method,
            gain: cell.gain,
            psnr: s.psnr,
            ssim: s.ssim,
            rmse: s.rmse,
            seconds: s.seconds,
        },
        est,
    ))
}

/// A metric averaged over scenes: one row per method, one column per gain, the best method of each gain
/// marked.
///
/// ```
/// use codedcam::experiment::{methods::*, Metric};
/// let row = |method, psnr| MethodsRow { scene: "a".into(), method, gain: 9, psnr, ssim: 0.0, rmse: 0.0,
///     seconds: 0.0 };
/// let t = table(&[row(Method::ThinOut, 20.0), row(Method::Omp, 30.0)], Metric::Psnr);
/// assert_eq!((t.rows.clone(), t.best.clone()), (vec!["omp".to_string(), "thin-out".into()], vec![Some(0)]));
/// ```
pub fn table(rows: &[MethodsRow], metric: Metric) -> Table {
    let methods = Method::ALL
        .into_iter()
        .filter(|m| rows.iter().any(|r| r.method == *m));
    let gains = super::common::sorted_distinct(rows, |r| r.gain);
    mean_table(
        rows,
        "method \\ gain",
        methods.map(|m| m.name().to_string()).collect(),
        gains.iter().map(|g| format!("{g}x")).collect(),
        |r| (r.method.name().to_string(), format!("{}x", r.gain)),
        |r| metric.of(r),
        metric.higher_is_better(),
    )
}
