//! Shared pieces of the studies: scenes, OMP settings, the dictionaries a study trains for itself, progress,
//! scoring, tables and montages.

use crate::dict::ksvd::{self, KsvdParams};
use crate::dict::training::{sample_patches, PatchSampling};
use crate::dict::Dictionary;
use crate::error::{Error, Result};
use crate::scene::{self, SceneKind};
use crate::sensing::{CodedExposure, NoiseModel, Sensor};
use crate::shutter::ShutterSpec;
use crate::solve::patch_sparse;
pub use crate::solve::patch_sparse::OmpSettings;
use crate::sparse::OmpParams;
use crate::video::{BinaryMask, CodedImage, Video};
use ndarray::{s, Array2, ArrayView2, ArrayView3};
use std::ops::ControlFlow;

/// Seed of the first built-in study scene. The built-in dictionaries were trained on seeds 1–3, so the studies
/// use seeds from 100 on.
pub const FIRST_BUILTIN_SEED: u64 = 100;

/// A named video a study runs on.
///
/// ```
/// let s = codedcam::experiment::StudyScene { name: "flat".into(), video: ndarray::Array3::zeros((9, 8, 8)) };
/// assert_eq!(s.video.dim().0, 9);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct StudyScene {
    /// The name written in the `scene` column.
    pub name: String,
    /// The video `(T, H, W)` in `[0, 1]`.
    pub video: Video,
}

/// `count` built-in scenes of `frames × size × size`: the scene kinds in turn (mix, occlusion, rotate,
/// translate, zoom, deform), seeds `FIRST_BUILTIN_SEED + i`, named `kind-seed`.
///
/// ```
/// let s = codedcam::experiment::builtin_scenes(3, 4, 8).unwrap();
/// assert_eq!(s[0].name, "mix-100");
/// assert_eq!(s[2].name, "rotate-102");
/// assert!(codedcam::experiment::builtin_scenes(0, 4, 8).is_err());
/// ```
pub fn builtin_scenes(count: usize, frames: usize, size: usize) -> Result<Vec<StudyScene>> {
    render_scenes(count, frames, size, FIRST_BUILTIN_SEED)
}

/// Seed of the first training scene of [`LearnSettings`]: the built-in dictionaries were trained on seeds 1–3
/// too, so no study trains on its test scenes (seeds from [`FIRST_BUILTIN_SEED`]).
const FIRST_TRAINING_SEED: u64 = 1;

fn render_scenes(
    count: usize,
    frames: usize,
    size: usize,
    first_seed: u64,
) -> Result<Vec<StudyScene>> {
    if count == 0 {
        return Err(Error::param("scenes", "need at least one scene, got 0"));
    }
    const ORDER: [SceneKind; 6] = [
        SceneKind::Mix,
        SceneKind::Occlusion,
        SceneKind::Rotate,
        SceneKind::Translate,
        SceneKind::Zoom,
        SceneKind::Deform,
    ];
    (0..count)
        .map(|i| {
            let kind = ORDER[i % ORDER.len()];
            let seed = first_seed + i as u64;
            let video = scene::render(kind, seed, frames, size, size)?;
            Ok(StudyScene {
                name: format!("{}-{seed}", kind.name()),
                video,
            })
        })
        .collect()
}

/// The first `frames` sub-frames of a scene, or an error naming the scene when it is shorter, or when it is
/// smaller than a `patch × patch` window.
///
/// ```
/// use codedcam::experiment::{first_frames, StudyScene};
/// let s = StudyScene { name: "a".into(), video: ndarray::Array3::zeros((10, 8, 8)) };
/// assert_eq!(first_frames(&s, 9, 7).unwrap().dim(), (9, 8, 8));
/// assert!(first_frames(&s, 18, 7).is_err());
/// ```
pub fn first_frames(scene: &StudyScene, frames: usize, patch: usize) -> Result<Video> {
    let (t, h, w) = scene.video.dim();
    if t < frames {
        return Err(Error::shape(
            format!(
                "scene '{}' (videos too short for the study's T)",
                scene.name
            ),
            format!("at least {frames} frames"),
            &[t, h, w],
        ));
    }
    if h < patch || w < patch {
        return Err(Error::shape(
            format!("scene '{}'", scene.name),
            format!("at least {patch} x {patch} pixels (one patch)"),
            &[h, w],
        ));
    }
    crate::video::check_finite("video", scene.video.view())?;
    Ok(scene.video.slice(s![..frames, .., ..]).to_owned())
}

/// How a study trains a K-SVD dictionary for itself (sizes, patch sizes or `T` that no built-in dictionary
/// has): `scenes` built-in scenes of `2T × size × size` (the scene kinds in turn, seeds from 1, never the
/// test scenes' seeds from [`FIRST_BUILTIN_SEED`]), `samples` random non-flat patches with the 16-fold
/// augmentation, then approximate K-SVD from random training patches, sparsity-limited coding.
///
/// ```
/// use codedcam::experiment::LearnSettings;
/// let l = LearnSettings::quick();
/// assert!(l.validate(200, 7).is_ok());
/// assert!(l.validate(l.samples + 1, 7).is_err()); // more atoms than training patches
/// assert!(l.validate(200, l.size + 1).is_err()); // patches larger than the training scenes
/// assert_eq!((l.iterations, LearnSettings::full().samples), (3, 20_000));
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnSettings {
    /// Number of training scenes.
    pub scenes: usize,
    /// Side of the training scenes, pixels.
    pub size: usize,
    /// Training patches (at least the number of atoms).
    pub samples: usize,
    /// K-SVD iterations.
    pub iterations: usize,
    /// Atoms per training patch in the coding step.
    pub sparsity: usize,
    /// Seed of the patch sampler and of K-SVD.
    pub seed: u64,
}

impl LearnSettings {
    /// The full studies' setting: 6 scenes of 128², 20 000 patches, 10 iterations, sparsity 8 (the built-in
    /// dictionaries used 18 scenes, 60 000 patches and 15 iterations) (the type's example).
    pub fn full() -> Self {
        LearnSettings {
            scenes: 6,
            size: 128,
            samples: 20_000,
            iterations: 10,
            sparsity: 8,
            seed: 1,
        }
    }

    /// A tiny setting for quick runs: 3 scenes of 48², 2 000 patches, 3 iterations, sparsity 6 (the type's
    /// example).
    pub fn quick() -> Self {
        LearnSettings {
            scenes: 3,
            size: 48,
            samples: 2_000,
            iterations: 3,
            sparsity: 6,
            ..Self::full()
        }
    }

    /// Checks the settings for dictionaries of up to `atoms` atoms of patches up to `patch × patch` (the type's
    /// example).
    pub fn validate(&self, atoms: usize, patch: usize) -> Result<()> {
        if self.scenes == 0 || self.iterations == 0 || self.sparsity == 0 {
            return Err(Error::param(
                "learn",
                "scenes, iterations and sparsity must be at least 1",
            ));
        }
        if atoms > self.samples {
            return Err(Error::param(
                "learn.samples",
                format!(
                    "a dictionary of {atoms} atoms needs at least as many training patches, got samples = {}",
                    self.samples
                ),
            ));
        }
        if self.size < patch {
            return Err(Error::param(
                "learn.size",
                format!(
                    "training scenes of {0} x {0} are smaller than a {patch} x {patch} patch",
                    self.size
                ),
            ));
        }
        Ok(())
    }

    /// Trains a dictionary of `atoms` atoms of `frames × patch × patch`; `observer` sees the iterations done.
    /// Deterministic for the settings whatever the number of threads.
    ///
    /// ```no_run
    /// let l = codedcam::experiment::LearnSettings::quick();
    /// let d = l.train(9, 5, 100, &mut |_| {}).unwrap();
    /// assert_eq!((d.frames(), d.patch(), d.len()), (9, 5, 100));
    /// ```
    pub fn train(
        &self,
        frames: usize,
        patch: usize,
        atoms: usize,
        observer: &mut dyn FnMut(CellProgress),
    ) -> Result<Dictionary> {
        self.validate(atoms, patch)?;
        let scenes = render_scenes(self.scenes, 2 * frames, self.size, FIRST_TRAINING_SEED)?;
        let views: Vec<ArrayView3<'_, f32>> = scenes.iter().map(|s| s.video.view()).collect();
        let data = sample_patches(
            &views,
            &PatchSampling {
                patches: self.samples,
                patch,
                frames,
                seed: self.seed,
                ..PatchSampling::default()
            },
        )?;
        let params = KsvdParams {
            atoms,
            coding: OmpParams::sparsity(self.sparsity.min(frames * patch * patch)),
            iterations: self.iterations,
            seed: self.seed,
            ..KsvdParams::default()
        };
        let state = ksvd::train(data.view(), frames, patch, &params, None, |info, _| {
            observer(CellProgress {
                done: info.iteration,
                total: info.iterations,
            });
            ControlFlow::Continue(())
        })?;
        Ok(state.dictionary)
    }
}

/// Which metric a study table shows.
///
/// ```
/// use codedcam::experiment::Metric;
/// assert!(Metric::Psnr.higher_is_better() && !Metric::Seconds.higher_is_better());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// The paper's normalised RMSE (lower is better).
    Rmse,
    /// Mean per-frame SSIM (higher is better).
    Ssim,
    /// Mean per-frame PSNR, dB (higher is better).
    Psnr,
    /// Reconstruction time, seconds (lower is better).
    Seconds,
}

impl Metric {
    /// True for SSIM and PSNR (the type's example).
    pub fn higher_is_better(self) -> bool {
        matches!(self, Metric::Ssim | Metric::Psnr)
    }

    /// The metric's value in a row.
    pub(crate) fn of(self, row: &impl HasScores) -> f64 {
        let s = row.scores();
        match self {
            Metric::Rmse => s.rmse,
            Metric::Ssim => s.ssim,
            Metric::Psnr => s.psnr,
            Metric::Seconds => s.seconds,
        }
    }
}

/// A study row that carries the four scores.
pub(crate) trait HasScores {
    fn scores(&self) -> Scores;
}

/// Implements [`HasScores`] for row types with `psnr`, `ssim`, `rmse` and `seconds` fields.
macro_rules! impl_has_scores {
    ($($row:ty),*) => {$(
        impl $crate::experiment::common::HasScores for $row {
            fn scores(&self) -> $crate::experiment::common::Scores {
                $crate::experiment::common::Scores {
                    psnr: self.psnr,
                    ssim: self.ssim,
                    rmse: self.rmse,
                    seconds: self.seconds,
                }
            }
        }
    )*};
}
pub(crate) use impl_has_scores;

/// Checks that a dictionary (`what`) has the study's `frames` sub-frames.
pub(crate) fn check_frames(what: &str, dict: &Dictionary, frames: usize) -> Result<()> {
    if dict.frames() != frames {
        return Err(Error::param(
            "frames",
            format!(
                "the {what} has T = {} sub-frames but the study asks for T = {frames}",
                dict.frames()
            ),
        ));
    }
    Ok(())
}

/// Checks that no two cells of a study share a key (a value listed twice in the configuration).
pub(crate) fn check_unique(what: &str, keys: impl IntoIterator<Item = String>) -> Result<()> {
    let mut seen = std::collections::HashSet::new();
    for k in keys {
        if !seen.insert(k.clone()) {
            return Err(Error::param(
                what,
                format!(
                    "the cell {} is listed twice; give each value once",
                    k.trim_start_matches('|')
                ),
            ));
        }
    }
    Ok(())
}

/// Checks an optional bump length against `T`.
pub(crate) fn check_bump(bump: Option<usize>, frames: usize) -> Result<()> {
    match bump {
        Some(b) if b == 0 || b > frames => Err(Error::param(
            "bump",
            format!("bump length {b} is outside 1..={frames}"),
        )),
        _ => Ok(()),
    }
}

/// The quality of one reconstruction against the truth.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scores {
    pub psnr: f64,
    pub ssim: f64,
    pub rmse: f64,
    pub seconds: f64,
}

/// Scores `est` (clamped to `[0, 1]` first, as every study reports) against `truth`; returns the clamped
/// estimate too.
pub(crate) fn score(truth: &Video, est: Video, seconds: f64) -> Result<(Scores, Video)> {
    let est = est.mapv(|v| v.clamp(0.0, 1.0));
    let m = crate::metric::evaluate(truth.view(), est.view())?;
    Ok((
        Scores {
            psnr: m.psnr,
            ssim: m.ssim,
            rmse: m.rmse,
            seconds,
        },
        est,
    ))
}

/// The coded-exposure operator of `mask` and the capture of `truth` through it with `noise` (full scale: the
/// mask's, as [`Sensor::capture`] sets it), analogue values.
pub(crate) fn capture(
    mask: &BinaryMask,
    truth: &Video,
    noise: NoiseModel,
) -> Result<(CodedExposure, CodedImage)> {
    let op = CodedExposure::from_binary(mask)?;
    let cap = Sensor { noise, bits: None }.capture(&op, truth.view())?;
    Ok((op, cap.coded))
}

/// Gaussian read noise of `sigma` 8-bit grey levels of full scale, no photon noise.
pub(crate) fn grey8_read_noise(sigma: f64, seed: u64) -> NoiseModel {
    NoiseModel {
        read_sigma: sigma,
        read_unit: crate::sensing::NoiseUnit::Grey8,
        photons: None,
        seed,
    }
}

/// Captures `truth` through the mask of `spec` (seed `seed`) with `noise`, reconstructs it by OMP over `dict`;
/// returns the scores and the clamped estimate.
pub(crate) fn coded_omp(
    spec: ShutterSpec,
    seed: u64,
    truth: &Video,
    noise: NoiseModel,
    dict: &Dictionary,
    settings: &OmpSettings,
    observer: Option<Observer<'_>>,
) -> Result<(Scores, Video)> {
    let (_, h, w) = truth.dim();
    let mask = spec.generate(h, w, seed)?;
    let (op, coded) = capture(&mask, truth, noise)?;
    let (est, seconds) = omp(&op, coded.view(), dict, settings, observer)?;
    score(truth, est, seconds)
}

/// Per-patch OMP through `op` over `dict`; returns the (unclamped) estimate and the seconds it took.
pub(crate) fn omp(
    op: &CodedExposure,
    coded: ArrayView2<'_, f32>,
    dict: &Dictionary,
    settings: &OmpSettings,
    observer: Option<Observer<'_>>,
) -> Result<(Video, f64)> {
    let adapter;
    let obs: Option<patch_sparse::Observer<'_>> = match observer {
        Some(o) => {
            adapter = move |p: crate::solve::Progress| {
                o(CellProgress {
                    done: p.done,
                    total: p.total,
                })
            };
            Some(&adapter)
        }
        None => None,
    };
    let (est, info) = patch_sparse::reconstruct(op, coded, dict, &settings.params(), obs)?;
    Ok((est, info.elapsed.as_secs_f64()))
}

/// The mean of `value` over the rows of each (row label, column label) pair that `labels` gives, laid out in
/// the given label orders.
pub(crate) fn mean_table<R>(
    rows: &[R],
    corner: &str,
    row_labels: Vec<String>,
    col_labels: Vec<String>,
    labels: impl Fn(&R) -> (String, String),
    value: impl Fn(&R) -> f64,
    higher_better: bool,
) -> Table {
    let keyed: Vec<((String, String), f64)> = rows.iter().map(|r| (labels(r), value(r))).collect();
    let values = row_labels
        .iter()
        .map(|rl| {
            col_labels
                .iter()
                .map(|cl| {
                    let v: Vec<f64> = keyed
                        .iter()
                        .filter(|((a, b), _)| a == rl && b == cl)
                        .map(|(_, v)| *v)
                        .collect();
                    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
                })
                .collect()
        })
        .collect();
    Table::new(corner, row_labels, col_labels, values, higher_better)
}

/// The distinct values of `key` over `rows`, sorted.
pub(crate) fn sorted_distinct<R, K: PartialOrd + Clone>(
    rows: &[R],
    key: impl Fn(&R) -> K,
) -> Vec<K> {
    let mut v: Vec<K> = rows.iter().map(key).collect();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    v.dedup_by(|a, b| a == b);
    v
}

/// Progress inside one cell: patches done of the cell's reconstruction.
///
/// ```
/// let p = codedcam::experiment::CellProgress { done: 1, total: 4 };
/// assert!(p.done <= p.total);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellProgress {
    /// Units (patches) done.
    pub done: usize,
    /// Units in all.
    pub total: usize,
}

/// Progress observer of a cell; called from worker threads.
///
/// ```
/// let f = |_p: codedcam::experiment::CellProgress| {};
/// let _o: codedcam::experiment::Observer<'_> = &f;
/// ```
pub type Observer<'a> = &'a (dyn Fn(CellProgress) + Sync);

/// A table of numbers with row and column labels; `best[c]` is the row holding the best value of column `c`.
///
/// ```
/// use codedcam::experiment::Table;
/// let t = Table::new("L", vec!["1".into(), "2".into()], vec!["0".into()],
///     vec![vec![Some(20.0)], vec![Some(25.0)]], true);
/// assert_eq!(t.best, vec![Some(1)]);
/// assert!(t.to_markdown(1).contains("**25.0**"));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Header of the label column.
    pub corner: String,
    /// Row labels.
    pub rows: Vec<String>,
    /// Column labels.
    pub columns: Vec<String>,
    /// `values[r][c]`; `None` where no row was measured.
    pub values: Vec<Vec<Option<f64>>>,
    /// Per column, the row with the best value (highest or lowest, see [`Table::new`]).
    pub best: Vec<Option<usize>>,
}

impl Table {
    /// Builds a table and finds the best row of each column (`higher_better` picks max or min; ties go to the
    /// first row).
    ///
    /// ```
    /// let t = codedcam::experiment::Table::new("x", vec!["a".into(), "b".into()], vec!["c".into()],
    ///     vec![vec![Some(2.0)], vec![Some(1.0)]], false);
    /// assert_eq!(t.best, vec![Some(1)]);
    /// ```
    pub fn new(
        corner: &str,
        rows: Vec<String>,
        columns: Vec<String>,
        values: Vec<Vec<Option<f64>>>,
        higher_better: bool,
    ) -> Self {
        let best = (0..columns.len())
            .map(|c| {
                let mut best: Option<(usize, f64)> = None;
                for (r, row) in values.iter().enumerate() {
                    if let Some(Some(v)) = row.get(c) {
                        let better = match best {
                            None => true,
                            Some((_, b)) => {
                                if higher_better {
                                    *v > b
                                } else {
                                    *v < b
                                }
                            }
                        };
                        if better && v.is_finite() {
                            best = Some((r, *v));
                        }
                    }
                }
                best.map(|(r, _)| r)
            })
            .collect();
        Table {
            corner: corner.to_string(),
            rows,
            columns,
            values,
            best,
        }
    }

    /// The table in Markdown, values with `decimals` digits, the best value of each column in bold.
    ///
    /// ```
    /// let t = codedcam::experiment::Table::new("x", vec!["a".into()], vec!["c".into()], vec![vec![None]], true);
    /// assert!(t.to_markdown(2).contains("| a | – |"));
    /// ```
    pub fn to_markdown(&self, decimals: usize) -> String {
        let mut s = format!("| {} |", self.corner);
        for c in &self.columns {
            s += &format!(" {c} |");
        }
        s += "\n|---|";
        for _ in &self.columns {
            s += "---:|";
        }
        s += "\n";
        for (r, label) in self.rows.iter().enumerate() {
            s += &format!("| {label} |");
            for c in 0..self.columns.len() {
                match self
                    .values
                    .get(r)
                    .and_then(|row| row.get(c))
                    .copied()
                    .flatten()
                {
                    Some(v) if self.best[c] == Some(r) => s += &format!(" **{v:.decimals$}** |"),
                    Some(v) => s += &format!(" {v:.decimals$} |"),
                    None => s += " – |",
                }
            }
            s += "\n";
        }
        s
    }
}

/// Tiles equal-sized grey images into a `rows × cols` grid with `gap` pixels of `background` between tiles
/// (row-major; missing tiles stay background).
///
/// ```
/// let a = ndarray::Array2::<f32>::ones((2, 3));
/// let m = codedcam::experiment::montage(&[a.view(), a.view(), a.view()], 2, 2, 1, 0.0).unwrap();
/// assert_eq!(m.dim(), (5, 7));
/// assert_eq!(m[[0, 0]], 1.0);
/// assert_eq!(m[[4, 6]], 0.0);
/// ```
pub fn montage(
    tiles: &[ArrayView2<'_, f32>],
    rows: usize,
    cols: usize,
    gap: usize,
    background: f32,
) -> Result<Array2<f32>> {
    let Some(first) = tiles.first() else {
        return Err(Error::param("montage", "needs at least one tile"));
    };
    if rows * cols < tiles.len() {
        return Err(Error::param(
            "montage",
            format!("{} tiles do not fit a {rows} x {cols} grid", tiles.len()),
        ));
    }
    let (h, w) = first.dim();
    if let Some(t) = tiles.iter().find(|t| t.dim() != (h, w)) {
        return Err(Error::shape(
            "montage tile",
            format!("{h} x {w}"),
            &[t.nrows(), t.ncols()],
        ));
    }
    let mut out = Array2::from_elem(
        (rows * h + (rows - 1) * gap, cols * w + (cols - 1) * gap),
        background,
    );
    for (i, t) in tiles.iter().enumerate() {
        let (r, c) = (i / cols, i % cols);
        let (y, x) = (r * (h + gap), c * (w + gap));
        out.slice_mut(s![y..y + h, x..x + w]).assign(t);
    }
    Ok(out)
}
