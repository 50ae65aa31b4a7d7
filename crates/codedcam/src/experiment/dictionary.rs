//! The paper's Fig. 6(b): reconstruction PSNR against the number of atoms for the four representations (DCT,
//! Haar, learned K-SVD, random), with the pixel-bump shutter and per-patch OMP.
//!
//! **Growing numbers of atoms.** A learned or random dictionary of `K` atoms is trained or drawn at that size
//! (K-SVD per size, [`LearnSettings`], on training scenes that are never the test scenes). The analytic bases
//! have `n = T·M²` atoms; below `n` a size `K` keeps their first `K` atoms in a coarse-to-fine order: the DCT's
//! atoms of lowest normalised frequency `(w/T)² + (v/M)² + (u/M)²` (DC first), the Haar basis' atoms in its own
//! coarse-to-fine order (constant, then levels from coarse to fine). Above `n` the DCT is the over-complete
//! DCT of [`dct::overcomplete_dct3`] with `K` atoms; the Haar basis cannot grow, so sizes above `n` have no
//! Haar cell.
//!
//! ```no_run
//! use codedcam::experiment::{builtin_scenes, dictionary::*, sampling::DictionaryKind};
//! let cfg = DictionaryConfig::quick();
//! let cell = DictionaryCell { dictionary: DictionaryKind::Dct, atoms: 200 };
//! let d = build(&cfg, cell, &mut |_| {}).unwrap();
//! let scene = &builtin_scenes(1, 9, 32).unwrap()[0];
//! let (row, _video) = run_cell(&cfg, cell, scene, &d, None).unwrap();
//! assert_eq!((row.dictionary, row.atoms), (DictionaryKind::Dct, 200));
//! ```

use super::common::{
    check_bump, check_unique, coded_omp, first_frames, impl_has_scores, mean_table, CellProgress,
    LearnSettings, Metric, Observer, OmpSettings, StudyScene, Table,
};
use super::sampling::DictionaryKind;
use crate::dict::{dct, haar, random, Dictionary};
use crate::error::{Error, Result};
use crate::sensing::NoiseModel;
use crate::shutter::{ShutterKind, ShutterSpec};
use crate::video::Video;
use ndarray::Array2;

/// What the study runs.
///
/// ```
/// use codedcam::experiment::dictionary::DictionaryConfig;
/// let c = DictionaryConfig::full();
/// assert!(c.validate().is_ok());
/// assert_eq!(c.cells().len(), 4 * 6 - 3); // no Haar above T·M² = 441 atoms
/// assert_eq!(DictionaryConfig::quick().cells()[0].atoms, 50);
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DictionaryConfig {
    /// Sub-frames per coded image `T`.
    pub frames: usize,
    /// Patch side `M`.
    pub patch: usize,
    /// Dictionary sizes `K` to try.
    pub atoms: Vec<usize>,
    /// Representations.
    pub dictionaries: Vec<DictionaryKind>,
    /// Bump length of the pixel-bump shutter (`None`: the default, `max(2, ⌊T/9⌋)`).
    pub bump: Option<usize>,
    /// OMP settings.
    pub omp: OmpSettings,
    /// How the learned dictionaries are trained (one per size).
    pub learn: LearnSettings,
    /// Seed of the mask and the random dictionaries.
    pub seed: u64,
}

impl DictionaryConfig {
    /// `T = 9`, `M = 7` (so `n = 441`), `K ∈ {100, 200, 441, 1000, 2000, 4000}`, all four representations,
    /// K-SVD on 40 000 training patches (the type's example).
    pub fn full() -> Self {
        DictionaryConfig {
            frames: 9,
            patch: 7,
            atoms: vec![100, 200, 441, 1000, 2000, 4000],
            dictionaries: DictionaryKind::ALL.to_vec(),
            bump: None,
            omp: OmpSettings::default(),
            learn: LearnSettings {
                samples: 40_000,
                ..LearnSettings::full()
            },
            seed: 0,
        }
    }

    /// `K ∈ {50, 200, 800}`, stride 2, tiny K-SVD runs (the type's example).
    pub fn quick() -> Self {
        DictionaryConfig {
            atoms: vec![50, 200, 800],
            omp: OmpSettings {
                stride: 2,
                ..OmpSettings::default()
            },
            learn: LearnSettings::quick(),
            ..Self::full()
        }
    }

    /// Checks the configuration (the type's example).
    pub fn validate(&self) -> Result<()> {
        if self.frames == 0 || self.patch == 0 {
            return Err(Error::param("frames", "T and M must be at least 1"));
        }
        if let Some(&k) = self.atoms.iter().find(|&&k| k == 0) {
            return Err(Error::param(
                "atoms",
                format!("dictionary sizes must be at least 1, got {k}"),
            ));
        }
        if self.cells().is_empty() {
            return Err(Error::param(
                "atoms",
                "the study needs at least one dictionary and one size (Haar only up to T·M² atoms)",
            ));
        }
        check_bump(self.bump, self.frames)?;
        check_unique("atoms", self.cells().iter().map(|c| c.key("")))?;
        if self.dictionaries.contains(&DictionaryKind::Learned) {
            let largest = self.atoms.iter().copied().max().unwrap_or(0);
            self.learn.validate(largest, self.patch)?;
        }
        self.omp.params().validate()?;
        Ok(())
    }

    /// The cells, dictionary-major, sizes in the given order; Haar only up to `T·M²` atoms (the type's
    /// example).
    pub fn cells(&self) -> Vec<DictionaryCell> {
        let n = self.frames * self.patch * self.patch;
        self.dictionaries
            .iter()
            .flat_map(|&dictionary| {
                self.atoms
                    .iter()
                    .filter(move |&&k| dictionary != DictionaryKind::Haar || k <= n)
                    .map(move |&atoms| DictionaryCell { dictionary, atoms })
            })
            .collect()
    }
}

/// One cell: a representation at a size (see [`DictionaryRow`]'s example).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DictionaryCell {
    /// The representation.
    pub dictionary: DictionaryKind,
    /// Its number of atoms `K`.
    pub atoms: usize,
}

impl DictionaryCell {
    /// The key of this cell on `scene` (`scene|dictionary|atoms`), as [`DictionaryRow::key`] gives it.
    pub fn key(&self, scene: &str) -> String {
        format!("{scene}|{}|{}", self.dictionary.name(), self.atoms)
    }
}

/// One result.
///
/// ```
/// use codedcam::experiment::{dictionary::DictionaryRow, sampling::DictionaryKind};
/// use codedcam::experiment::dictionary::DictionaryCell;
/// let r = DictionaryRow { scene: "a".into(), dictionary: DictionaryKind::Dct, atoms: 9, psnr: 30.0,
///     ssim: 0.9, rmse: 0.1, seconds: 1.0 };
/// assert_eq!(r.key(), "a|dct|9");
/// assert_eq!(DictionaryCell { dictionary: DictionaryKind::Dct, atoms: 9 }.key("a"), r.key());
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DictionaryRow {
    /// Scene name.
    pub scene: String,
    /// Representation.
    pub dictionary: DictionaryKind,
    /// Number of atoms.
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

impl DictionaryRow {
    /// The cell key (`scene|dictionary|atoms`).
    pub fn key(&self) -> String {
        DictionaryCell {
            dictionary: self.dictionary,
            atoms: self.atoms,
        }
        .key(&self.scene)
    }
}

impl_has_scores!(DictionaryRow);

/// The dictionary of a cell (see the [module docs](self)); a learned one is trained here, reporting its
/// K-SVD iterations to `observer`. See the [module example](self).
pub fn build(
    config: &DictionaryConfig,
    cell: DictionaryCell,
    observer: &mut dyn FnMut(CellProgress),
) -> Result<Dictionary> {
    let (t, m, k) = (config.frames, config.patch, cell.atoms);
    let n = t * m * m;
    match cell.dictionary {
        DictionaryKind::Dct if k > n => dct::overcomplete_dct3(t, m, k),
        DictionaryKind::Dct => {
            let full = dct::dct3(t, m)?;
            let freq = |i: usize| {
                let (w, v, u) = (i / (m * m), (i / m) % m, i % m);
                (w as f64 / t as f64).powi(2)
                    + (v as f64 / m as f64).powi(2)
                    + (u as f64 / m as f64).powi(2)
            };
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| freq(a).total_cmp(&freq(b)).then(a.cmp(&b)));
            first_atoms(&full, &order[..k])
        }
        DictionaryKind::Haar if k > n => Err(Error::param(
            "atoms",
            format!("the Haar basis of {m}x{m}x{t} patches has {n} atoms, fewer than {k}"),
        )),
        DictionaryKind::Haar => {
            let order: Vec<usize> = (0..k).collect();
            first_atoms(&haar::haar3(t, m)?, &order)
        }
        DictionaryKind::Random => random::random_dictionary(t, m, k, config.seed),
        DictionaryKind::Learned => config.learn.train(t, m, k, observer),
    }
}

fn first_atoms(d: &Dictionary, order: &[usize]) -> Result<Dictionary> {
    let mut atoms = Array2::<f32>::zeros((order.len(), d.dim()));
    for (mut row, &i) in atoms.outer_iter_mut().zip(order) {
        row.assign(&d.atom(i));
    }
    Dictionary::new(atoms, d.frames(), d.patch())
}

/// Simulates and reconstructs one cell on one scene (its first `T` frames): the same noiseless pixel-bump
/// capture for every cell (seed `config.seed`), OMP over `dict` (the cell's, from [`build`]); returns the row and
/// the reconstruction clamped to `[0, 1]`. See the [module example](self).
pub fn run_cell(
    config: &DictionaryConfig,
    cell: DictionaryCell,
    scene: &StudyScene,
    dict: &Dictionary,
    observer: Option<Observer<'_>>,
) -> Result<(DictionaryRow, Video)> {
    if (dict.frames(), dict.patch(), dict.len()) != (config.frames, config.patch, cell.atoms) {
        return Err(Error::shape(
            "dictionary of the cell (K, T, M, M)",
            &[cell.atoms, config.frames, config.patch, config.patch],
            &[dict.len(), dict.frames(), dict.patch(), dict.patch()],
        ));
    }
    let truth = first_frames(scene, config.frames, config.patch)?;
    let spec = ShutterSpec {
        kind: ShutterKind::PixelBump,
        frames: config.frames,
        bump: config.bump,
        patch: Some(config.patch),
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
        DictionaryRow {
            scene: scene.name.clone(),
            dictionary: cell.dictionary,
            atoms: cell.atoms,
            psnr: s.psnr,
            ssim: s.ssim,
            rmse: s.rmse,
            seconds: s.seconds,
        },
        est,
    ))
}

/// A metric averaged over scenes: one row per representation, one column per size, the best representation of
/// each size marked.
///
/// ```
/// use codedcam::experiment::{dictionary::*, sampling::DictionaryKind, Metric};
/// let row = |dictionary, psnr| DictionaryRow { scene: "a".into(), dictionary, atoms: 10, psnr, ssim: 0.0,
///     rmse: 0.0, seconds: 0.0 };
/// let t = table(&[row(DictionaryKind::Random, 20.0), row(DictionaryKind::Learned, 30.0)], Metric::Psnr);
/// assert_eq!((t.rows.clone(), t.best.clone()), (vec!["learned".to_string(), "random".into()], vec![Some(0)]));
/// ```
pub fn table(rows: &[DictionaryRow], metric: Metric) -> Table {
    let kinds = DictionaryKind::ALL
        .into_iter()
        .filter(|d| rows.iter().any(|r| r.dictionary == *d));
    let atoms = super::common::sorted_distinct(rows, |r| r.atoms);
    mean_table(
        rows,
        "dictionary \\ atoms",
        kinds.map(|d| d.name().to_string()).collect(),
        atoms.iter().map(|k| format!("K = {k}")).collect(),
        |r| (r.dictionary.name().to_string(), format!("K = {}", r.atoms)),
        |r| metric.of(r),
        metric.higher_is_better(),
    )
}
