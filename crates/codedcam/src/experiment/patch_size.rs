//! The paper's Fig. 7: reconstruction quality and time against the dictionary's patch size `M` (odd, 3 to
//! 17), pixel-bump shutter, per-patch OMP over a K-SVD dictionary learned for each `M`.
//!
//! **One capture for all sizes.** The sensor's mask does not depend on how the image is later reconstructed:
//! every cell reconstructs the same noiseless capture, whose pixel-bump mask covers all `T` sub-frames in every
//! window of the *smallest* patch size of the study (hence in every larger window too).
//!
//! **Dictionary per size.** `K(M) = min(round(redundancy · T·M²), max_atoms)` atoms, trained with
//! [`LearnSettings`] on training scenes that are never the test scenes. The OMP settings are the same for
//! every size.
//!
//! ```no_run
//! use codedcam::experiment::{builtin_scenes, patch_size::*};
//! let cfg = PatchSizeConfig::quick();
//! let cell = PatchSizeCell { patch: 5 };
//! let d = cfg.learn.train(cfg.frames, 5, cfg.atoms(5), &mut |_| {}).unwrap();
//! let scene = &builtin_scenes(1, 9, 32).unwrap()[0];
//! let (row, _video) = run_cell(&cfg, cell, scene, &d, None).unwrap();
//! assert_eq!((row.patch, row.atoms), (5, cfg.atoms(5)));
//! ```

use super::common::{
    check_bump, check_unique, coded_omp, first_frames, impl_has_scores, mean_table, LearnSettings,
    Metric, Observer, OmpSettings, StudyScene, Table,
};
use crate::dict::Dictionary;
use crate::error::{Error, Result};
use crate::sensing::NoiseModel;
use crate::shutter::{ShutterKind, ShutterSpec};
use crate::video::Video;

/// What the study runs.
///
/// ```
/// use codedcam::experiment::patch_size::PatchSizeConfig;
/// let c = PatchSizeConfig::full();
/// assert_eq!(c.patches, vec![3, 5, 7, 9, 11, 13, 15, 17]);
/// assert_eq!((c.smallest(), c.largest()), (3, 17));
/// assert_eq!((c.atoms(3), c.atoms(17)), (162, 2048));
/// assert!(c.validate().is_ok());
/// assert_eq!(PatchSizeConfig::quick().cells()[1].patch, 5);
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatchSizeConfig {
    /// Sub-frames per coded image `T`.
    pub frames: usize,
    /// Patch sides `M` to try.
    pub patches: Vec<usize>,
    /// Atoms per patch sample: `K(M) = round(redundancy · T·M²)`, at most `max_atoms`.
    pub redundancy: f64,
    /// Largest dictionary.
    pub max_atoms: usize,
    /// Bump length of the pixel-bump shutter (`None`: the default, `max(2, ⌊T/9⌋)`).
    pub bump: Option<usize>,
    /// OMP settings (the same for every size).
    pub omp: OmpSettings,
    /// How each size's dictionary is trained.
    pub learn: LearnSettings,
    /// Seed of the mask.
    pub seed: u64,
}

impl PatchSizeConfig {
    /// `T = 9`, `M = 3, 5, …, 17`, `K = min(2·T·M², 2048)`, K-SVD with [`LearnSettings::full`] (the type's
    /// example).
    pub fn full() -> Self {
        PatchSizeConfig {
            frames: 9,
            patches: (3..=17).step_by(2).collect(),
            redundancy: 2.0,
            max_atoms: 2048,
            bump: None,
            omp: OmpSettings::default(),
            learn: LearnSettings::full(),
            seed: 0,
        }
    }

    /// `M ∈ {3, 5, 7}`, at most 400 atoms, stride 2, tiny K-SVD runs (the type's example).
    pub fn quick() -> Self {
        PatchSizeConfig {
            patches: vec![3, 5, 7],
            max_atoms: 400,
            omp: OmpSettings {
                stride: 2,
                ..OmpSettings::default()
            },
            learn: LearnSettings::quick(),
            ..Self::full()
        }
    }

    /// The number of atoms of the dictionary for patch side `patch` (the type's example).
    pub fn atoms(&self, patch: usize) -> usize {
        let n = (self.frames * patch * patch) as f64;
        ((self.redundancy * n).round() as usize).clamp(1, self.max_atoms.max(1))
    }

    /// The smallest patch side, which the mask's coverage rule uses (the type's example).
    pub fn smallest(&self) -> usize {
        self.patches.iter().copied().min().unwrap_or(1)
    }

    /// The largest patch side, the smallest image the study runs on (the type's example).
    pub fn largest(&self) -> usize {
        self.patches.iter().copied().max().unwrap_or(1)
    }

    /// Checks the configuration (the type's example).
    pub fn validate(&self) -> Result<()> {
        if self.frames == 0 {
            return Err(Error::param("frames", "T must be at least 1"));
        }
        if self.patches.is_empty() {
            return Err(Error::param(
                "patches",
                "the study needs at least one patch size",
            ));
        }
        if let Some(&m) = self.patches.iter().find(|&&m| m == 0 || m > 64) {
            return Err(Error::param(
                "patches",
                format!("patch sizes must be in 1..=64, got {m}"),
            ));
        }
        if !(self.redundancy.is_finite() && self.redundancy > 0.0) || self.max_atoms == 0 {
            return Err(Error::param(
                "redundancy",
                "redundancy must be finite and > 0, max_atoms at least 1",
            ));
        }
        check_bump(self.bump, self.frames)?;
        check_unique("patches", self.cells().iter().map(|c| c.key("")))?;
        let largest = self.patches.iter().map(|&m| self.atoms(m)).max();
        self.learn.validate(largest.unwrap_or(1), self.largest())?;
        self.omp.params().validate()?;
        Ok(())
    }

    /// The cells, in the given order of patch sizes (the type's example).
    pub fn cells(&self) -> Vec<PatchSizeCell> {
        self.patches
            .iter()
            .map(|&patch| PatchSizeCell { patch })
            .collect()
    }
}

/// One cell: a patch size (see [`PatchSizeRow`]'s example).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PatchSizeCell {
    /// Patch side `M`.
    pub patch: usize,
}

impl PatchSizeCell {
    /// The key of this cell on `scene` (`scene|M`), as [`PatchSizeRow::key`] gives it.
    pub fn key(&self, scene: &str) -> String {
        format!("{scene}|{}", self.patch)
    }
}

/// One result.
///
/// ```
/// let r = codedcam::experiment::patch_size::PatchSizeRow { scene: "a".into(), patch: 5, atoms: 450,
///     psnr: 30.0, ssim: 0.9, rmse: 0.1, seconds: 1.0 };
/// assert_eq!(r.key(), "a|5");
/// assert_eq!(codedcam::experiment::patch_size::PatchSizeCell { patch: 5 }.key("a"), r.key());
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PatchSizeRow {
    /// Scene name.
    pub scene: String,
    /// Patch side `M`.
    pub patch: usize,
    /// Atoms of the dictionary.
    pub atoms: usize,
    /// Mean per-frame PSNR (dB).
    pub psnr: f64,
    /// Mean per-frame SSIM.
    pub ssim: f64,
    /// The paper's normalised RMSE.
    pub rmse: f64,
    /// Reconstruction time in seconds.
    pub seconds: f64,
}

impl PatchSizeRow {
    /// The cell key (`scene|M`).
    pub fn key(&self) -> String {
        PatchSizeCell { patch: self.patch }.key(&self.scene)
    }
}

impl_has_scores!(PatchSizeRow);

/// Simulates and reconstructs one cell on one scene (its first `T` frames; see the [module docs](self)) with
/// `dict`, the cell's `T × M × M` dictionary; returns the row and the reconstruction clamped to `[0, 1]`. See
/// the [module example](self).
pub fn run_cell(
    config: &PatchSizeConfig,
    cell: PatchSizeCell,
    scene: &StudyScene,
    dict: &Dictionary,
    observer: Option<Observer<'_>>,
) -> Result<(PatchSizeRow, Video)> {
    if (dict.frames(), dict.patch()) != (config.frames, cell.patch) {
        return Err(Error::shape(
            "dictionary atoms of the cell (T, M, M)",
            &[config.frames, cell.patch, cell.patch],
            &[dict.frames(), dict.patch(), dict.patch()],
        ));
    }
    let truth = first_frames(scene, config.frames, config.largest())?;
    let spec = ShutterSpec {
        kind: ShutterKind::PixelBump,
        frames: config.frames,
        bump: config.bump,
        patch: Some(config.smallest()),
        order: None,
    };
    let noise = NoiseModel::default();
    let (s, est) = coded_omp(
        spec,
        config.seed,
        &truth,
        noise,
        dict,
        &config.omp,
        observer,
    )?;
    Ok((
        PatchSizeRow {
            scene: scene.name.clone(),
            patch: cell.patch,
            atoms: dict.len(),
            psnr: s.psnr,
            ssim: s.ssim,
            rmse: s.rmse,
            seconds: s.seconds,
        },
        est,
    ))
}

/// A metric per patch size (rows, `M = 3`, …) and scene (columns, then their mean), the best size of each
/// column marked.
///
/// ```
/// use codedcam::experiment::{patch_size::*, Metric};
/// let row = |patch, seconds| PatchSizeRow { scene: "a".into(), patch, atoms: 1, psnr: 0.0, ssim: 0.0,
///     rmse: 0.0, seconds };
/// let t = table(&[row(3, 1.0), row(7, 4.0)], Metric::Seconds);
/// assert_eq!(t.columns, vec!["a".to_string(), "mean".into()]);
/// assert_eq!(t.best, vec![Some(0), Some(0)]);
/// ```
pub fn table(rows: &[PatchSizeRow], metric: Metric) -> Table {
    let patches = super::common::sorted_distinct(rows, |r| r.patch);
    let mut scenes: Vec<String> = vec![];
    for r in rows {
        if !scenes.contains(&r.scene) {
            scenes.push(r.scene.clone());
        }
    }
    let label = |m: usize| format!("M = {m}");
    let per_scene = mean_table(
        rows,
        "patch \\ scene",
        patches.iter().map(|&m| label(m)).collect(),
        scenes.clone(),
        |r| (label(r.patch), r.scene.clone()),
        |r| metric.of(r),
        metric.higher_is_better(),
    );
    let mean = mean_table(
        rows,
        "",
        per_scene.rows.clone(),
        vec!["mean".into()],
        |r| (label(r.patch), "mean".into()),
        |r| metric.of(r),
        metric.higher_is_better(),
    );
    let values = per_scene
        .values
        .iter()
        .zip(&mean.values)
        .map(|(a, b)| a.iter().chain(b).copied().collect())
        .collect();
    scenes.push("mean".into());
    Table::new(
        &per_scene.corner,
        per_scene.rows,
        scenes,
        values,
        metric.higher_is_better(),
    )
}
