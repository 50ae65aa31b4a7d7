//! The [`Study`] trait and the resumable runner every study shares.
//!
//! A study is a list of cells (one configuration each), run on every scene; each (scene, cell) gives one row
//! of the long-format results and the reconstruction. [`run_cells`] runs the (scene, cell) pairs whose rows are
//! not among the rows already done, in scene-major order, hands every new row to a sink as soon as it is made
//! (where a front end appends it to its results file, so an interrupted run loses at most the cell in
//! progress), and returns every row. Running again with the rows the sink saw gives the rows an
//! uninterrupted run gives (the resumed run's tests check this).
//!
//! The studies of this module's parent ([`super::bump_length`] and the others) implement [`Study`] through
//! the structs of this module that hold a configuration with the dictionaries it needs ([`BumpLength`],
//! [`Sampling`], [`Dictionary`](DictionaryStudy), [`PatchSize`], [`Noise`], [`Methods`]). Files (the CSV,
//! the configuration, resume folders) are `codedcam_io::study`'s part.
//!
//! ```
//! use codedcam::experiment::{builtin_scenes, bump_length::BumpLengthConfig, runner::{run_cells, BumpLength}};
//! let cfg = BumpLengthConfig { frames: 9, bumps: vec![1, 2], sigmas: vec![0.0], ..BumpLengthConfig::quick() };
//! let dict = codedcam::dict::dct::dct3(9, 7).unwrap();
//! let study = BumpLength { config: &cfg, dictionary: &dict };
//! let scenes = builtin_scenes(1, 9, 16).unwrap();
//! let rows = run_cells(&study, &scenes, vec![], |_| Ok::<(), codedcam::experiment::runner::CellError>(()),
//!     &|_| {}).unwrap();
//! assert_eq!(rows.len(), 2);
//! ```

use super::{
    bump_length::{self, BumpLengthCell, BumpLengthConfig, BumpLengthRow},
    dictionary::{self, DictionaryCell, DictionaryConfig, DictionaryRow},
    methods::{self, MethodsCell, MethodsConfig, MethodsRow},
    noise::{self, NoiseCell, NoiseConfig, NoiseRow},
    patch_size::{self, PatchSizeCell, PatchSizeConfig, PatchSizeRow},
    sampling::{self, DictionaryKind, SamplingCell, SamplingConfig, SamplingRow},
    CellProgress, Observer, StudyScene,
};
use crate::dict::Dictionary as Dict;
use crate::error::{Error, Result};
use crate::video::Video;
use std::collections::HashSet;

/// A study: its cells, the keys that name a cell on a scene and a row, and how one cell runs on one scene.
///
/// `cell_key(c, s)` and `row_key(r)` must agree: the row of cell `c` on scene `s` has the key
/// `cell_key(c, s.name)`; that is how a resumed run knows which cells are done.
///
/// ```
/// use codedcam::experiment::{bump_length::BumpLengthConfig, runner::{BumpLength, Study}};
/// let cfg = BumpLengthConfig::quick();
/// let dict = codedcam::dict::dct::dct3(cfg.frames, 7).unwrap();
/// let s = BumpLength { config: &cfg, dictionary: &dict };
/// let c = s.cells()[0];
/// assert_eq!(s.cell_key(&c, "mix-100"), c.key("mix-100"));
/// ```
pub trait Study {
    /// One configuration of the study's grid.
    type Cell: Copy;
    /// One result: a cell on a scene (a line of the long-format results).
    type Row;
    /// The cells, in the order they run on each scene.
    fn cells(&self) -> Vec<Self::Cell>;
    /// The key of `cell` on the scene named `scene`.
    fn cell_key(&self, cell: &Self::Cell, scene: &str) -> String;
    /// The key of a row (equal to the key of the cell and scene it came from).
    fn row_key(&self, row: &Self::Row) -> String;
    /// Runs `cell` on `scene`: the row and the reconstruction.
    fn run_cell(
        &self,
        cell: Self::Cell,
        scene: &StudyScene,
        observer: Observer<'_>,
    ) -> Result<(Self::Row, Video)>;
}

/// What [`run_cells`] reports while it runs (from the calling thread, except [`Event::Cell`] with a progress,
/// which a cell's worker threads send).
///
/// ```
/// let e = codedcam::experiment::runner::Event::Planned { done: 2, todo: 3 };
/// assert!(matches!(e, codedcam::experiment::runner::Event::Planned { todo: 3, .. }));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event<'a> {
    /// Before the first cell: rows already done (kept) and cells to run.
    Planned {
        /// Rows given as done whose cells are among the study's.
        done: usize,
        /// (scene, cell) pairs to run.
        todo: usize,
    },
    /// A cell runs: its key, and the progress of its reconstruction when one is known.
    Cell {
        /// The cell's key.
        key: &'a str,
        /// Patches done of the cell's reconstruction.
        progress: Option<CellProgress>,
    },
    /// A cell finished and its row went to the sink.
    Finished {
        /// The cell's key.
        key: &'a str,
    },
}

/// A new row, as [`run_cells`] hands it to its sink.
///
/// ```
/// use codedcam::experiment::runner::NewRow;
/// let video = ndarray::Array3::<f32>::zeros((1, 2, 2));
/// let r = NewRow { scene: 0, key: "a|1", row: &5, estimate: &video };
/// assert_eq!(*r.row, 5);
/// ```
#[derive(Debug)]
pub struct NewRow<'a, R> {
    /// Index of the scene in the list given to [`run_cells`].
    pub scene: usize,
    /// The cell's key.
    pub key: &'a str,
    /// The row.
    pub row: &'a R,
    /// The reconstruction, clamped to `[0, 1]`.
    pub estimate: &'a Video,
}

/// A cell that failed: its key and the library's error. Displays as `cell KEY: ERROR`.
///
/// ```
/// let e = codedcam::experiment::runner::CellError { key: "a|1".into(), source: codedcam::Error::param("x", "bad") };
/// assert_eq!(e.to_string(), "cell a|1: invalid x: bad");
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("cell {key}: {source}")]
pub struct CellError {
    /// The cell's key.
    pub key: String,
    /// What went wrong.
    #[source]
    pub source: Error,
}

/// Runs the (scene, cell) pairs of `study` whose rows are not in `done`, scene-major, handing each new row to
/// `sink` before the next cell starts; returns the rows of `done` (in their order) followed by the new ones.
/// A sink's error stops the run and is returned (the rows it accepted are the ones a resumed run gets as
/// `done`).
///
/// ```
/// use codedcam::experiment::{builtin_scenes, bump_length::BumpLengthConfig, runner::*};
/// let cfg = BumpLengthConfig { frames: 9, bumps: vec![1, 2], sigmas: vec![0.0], ..BumpLengthConfig::quick() };
/// let dict = codedcam::dict::dct::dct3(9, 7).unwrap();
/// let study = BumpLength { config: &cfg, dictionary: &dict };
/// let scenes = builtin_scenes(1, 9, 16).unwrap();
/// let all = run_cells(&study, &scenes, vec![], |_| Ok::<(), CellError>(()), &|_| {}).unwrap();
/// // With the first row done, only the second cell runs.
/// let mut ran = 0;
/// let again = run_cells(&study, &scenes, all[..1].to_vec(), |_| { ran += 1; Ok::<(), CellError>(()) }, &|_| {}).unwrap();
/// assert_eq!((ran, again.len()), (1, 2));
/// ```
pub fn run_cells<S, E>(
    study: &S,
    scenes: &[StudyScene],
    done: Vec<S::Row>,
    mut sink: impl FnMut(NewRow<'_, S::Row>) -> std::result::Result<(), E>,
    events: &(dyn Fn(Event<'_>) + Sync),
) -> std::result::Result<Vec<S::Row>, E>
where
    S: Study + ?Sized,
    E: From<CellError>,
{
    let cells = study.cells();
    let keys: HashSet<String> = done.iter().map(|r| study.row_key(r)).collect();
    let todo: Vec<(usize, S::Cell)> = scenes
        .iter()
        .enumerate()
        .flat_map(|(i, s)| {
            cells
                .iter()
                .map(move |c| (i, *c))
                .filter(|(_, c)| !keys.contains(&study.cell_key(c, &s.name)))
        })
        .collect();
    events(Event::Planned {
        done: keys.len(),
        todo: todo.len(),
    });
    let mut rows = done;
    for (i, cell) in todo {
        let scene = &scenes[i];
        let key = study.cell_key(&cell, &scene.name);
        events(Event::Cell {
            key: &key,
            progress: None,
        });
        let obs = |p: CellProgress| {
            events(Event::Cell {
                key: &key,
                progress: Some(p),
            })
        };
        let (row, estimate) = study
            .run_cell(cell, scene, &obs)
            .map_err(|source| CellError {
                key: key.clone(),
                source,
            })?;
        sink(NewRow {
            scene: i,
            key: &key,
            row: &row,
            estimate: &estimate,
        })?;
        rows.push(row);
        events(Event::Finished { key: &key });
    }
    Ok(rows)
}

/// Table 1 ([`bump_length`]) over a dictionary.
///
/// ```
/// use codedcam::experiment::{bump_length::BumpLengthConfig, runner::{BumpLength, Study}};
/// let cfg = BumpLengthConfig::quick();
/// let dict = codedcam::dict::dct::dct3(cfg.frames, 7).unwrap();
/// assert_eq!(BumpLength { config: &cfg, dictionary: &dict }.cells(), cfg.cells());
/// ```
#[derive(Debug, Clone, Copy)]
pub struct BumpLength<'a> {
    /// The configuration.
    pub config: &'a BumpLengthConfig,
    /// The dictionary every cell reconstructs with.
    pub dictionary: &'a Dict,
}

impl Study for BumpLength<'_> {
    type Cell = BumpLengthCell;
    type Row = BumpLengthRow;
    fn cells(&self) -> Vec<BumpLengthCell> {
        self.config.cells()
    }
    fn cell_key(&self, cell: &BumpLengthCell, scene: &str) -> String {
        cell.key(scene)
    }
    fn row_key(&self, row: &BumpLengthRow) -> String {
        row.key()
    }
    fn run_cell(
        &self,
        cell: BumpLengthCell,
        scene: &StudyScene,
        observer: Observer<'_>,
    ) -> Result<(BumpLengthRow, Video)> {
        bump_length::run_cell(self.config, cell, scene, self.dictionary, Some(observer))
    }
}

/// Fig. 14 ([`sampling`]) over the dictionaries [`sampling::dictionaries`] builds.
///
/// ```
/// use codedcam::experiment::{sampling::SamplingConfig, runner::{Sampling, Study}};
/// let cfg = SamplingConfig::quick();
/// let s = Sampling { config: &cfg, dictionaries: &[] };
/// assert_eq!(s.cells().len(), cfg.cells().len());
/// ```
#[derive(Debug, Clone, Copy)]
pub struct Sampling<'a> {
    /// The configuration.
    pub config: &'a SamplingConfig,
    /// The dictionaries by kind.
    pub dictionaries: &'a [(DictionaryKind, Dict)],
}

impl Study for Sampling<'_> {
    type Cell = SamplingCell;
    type Row = SamplingRow;
    fn cells(&self) -> Vec<SamplingCell> {
        self.config.cells()
    }
    fn cell_key(&self, cell: &SamplingCell, scene: &str) -> String {
        cell.key(scene)
    }
    fn row_key(&self, row: &SamplingRow) -> String {
        row.key()
    }
    fn run_cell(
        &self,
        cell: SamplingCell,
        scene: &StudyScene,
        observer: Observer<'_>,
    ) -> Result<(SamplingRow, Video)> {
        sampling::run_cell(self.config, cell, scene, self.dictionaries, Some(observer))
    }
}

/// Fig. 6b ([`dictionary`]): each cell with its own dictionary.
///
/// ```
/// use codedcam::experiment::{dictionary::DictionaryConfig, runner::{DictionaryStudy, Study}};
/// let cfg = DictionaryConfig::quick();
/// let s = DictionaryStudy { config: &cfg, dictionaries: &[] };
/// assert_eq!(s.cells(), cfg.cells());
/// ```
#[derive(Debug, Clone, Copy)]
pub struct DictionaryStudy<'a> {
    /// The configuration.
    pub config: &'a DictionaryConfig,
    /// The dictionary of each cell.
    pub dictionaries: &'a [(DictionaryCell, Dict)],
}

impl Study for DictionaryStudy<'_> {
    type Cell = DictionaryCell;
    type Row = DictionaryRow;
    fn cells(&self) -> Vec<DictionaryCell> {
        self.config.cells()
    }
    fn cell_key(&self, cell: &DictionaryCell, scene: &str) -> String {
        cell.key(scene)
    }
    fn row_key(&self, row: &DictionaryRow) -> String {
        row.key()
    }
    fn run_cell(
        &self,
        cell: DictionaryCell,
        scene: &StudyScene,
        observer: Observer<'_>,
    ) -> Result<(DictionaryRow, Video)> {
        let d = self
            .dictionaries
            .iter()
            .find(|(k, _)| *k == cell)
            .map(|(_, d)| d)
            .ok_or_else(|| {
                Error::param(
                    "dictionaries",
                    format!("no dictionary for {}", cell.key("")),
                )
            })?;
        dictionary::run_cell(self.config, cell, scene, d, Some(observer))
    }
}

/// Fig. 7 ([`patch_size`]): one dictionary per patch size.
///
/// ```
/// use codedcam::experiment::{patch_size::PatchSizeConfig, runner::{PatchSize, Study}};
/// let cfg = PatchSizeConfig::quick();
/// assert_eq!(PatchSize { config: &cfg, dictionaries: &[] }.cells(), cfg.cells());
/// ```
#[derive(Debug, Clone, Copy)]
pub struct PatchSize<'a> {
    /// The configuration.
    pub config: &'a PatchSizeConfig,
    /// The dictionaries, one per patch size.
    pub dictionaries: &'a [Dict],
}

impl Study for PatchSize<'_> {
    type Cell = PatchSizeCell;
    type Row = PatchSizeRow;
    fn cells(&self) -> Vec<PatchSizeCell> {
        self.config.cells()
    }
    fn cell_key(&self, cell: &PatchSizeCell, scene: &str) -> String {
        cell.key(scene)
    }
    fn row_key(&self, row: &PatchSizeRow) -> String {
        row.key()
    }
    fn run_cell(
        &self,
        cell: PatchSizeCell,
        scene: &StudyScene,
        observer: Observer<'_>,
    ) -> Result<(PatchSizeRow, Video)> {
        let d = self
            .dictionaries
            .iter()
            .find(|d| d.patch() == cell.patch)
            .ok_or_else(|| {
                Error::param(
                    "dictionaries",
                    format!("no dictionary of patch size {}", cell.patch),
                )
            })?;
        patch_size::run_cell(self.config, cell, scene, d, Some(observer))
    }
}

/// Fig. 8 ([`noise`]) over a dictionary.
///
/// ```
/// use codedcam::experiment::{noise::NoiseConfig, runner::{Noise, Study}};
/// let cfg = NoiseConfig::quick();
/// let dict = codedcam::dict::dct::dct3(cfg.frames, 7).unwrap();
/// assert_eq!(Noise { config: &cfg, dictionary: &dict }.cells(), cfg.cells());
/// ```
#[derive(Debug, Clone, Copy)]
pub struct Noise<'a> {
    /// The configuration.
    pub config: &'a NoiseConfig,
    /// The dictionary every cell reconstructs with.
    pub dictionary: &'a Dict,
}

impl Study for Noise<'_> {
    type Cell = NoiseCell;
    type Row = NoiseRow;
    fn cells(&self) -> Vec<NoiseCell> {
        self.config.cells()
    }
    fn cell_key(&self, cell: &NoiseCell, scene: &str) -> String {
        cell.key(scene)
    }
    fn row_key(&self, row: &NoiseRow) -> String {
        row.key()
    }
    fn run_cell(
        &self,
        cell: NoiseCell,
        scene: &StudyScene,
        observer: Observer<'_>,
    ) -> Result<(NoiseRow, Video)> {
        noise::run_cell(self.config, cell, scene, self.dictionary, Some(observer))
    }
}

/// Fig. 9 ([`methods`]): the dictionaries of the gains, in the order of `config.gains` (empty without OMP).
///
/// ```
/// use codedcam::experiment::{methods::MethodsConfig, runner::{Methods, Study}};
/// let cfg = MethodsConfig::quick();
/// assert_eq!(Methods { config: &cfg, dictionaries: &[] }.cells(), cfg.cells());
/// ```
#[derive(Debug, Clone, Copy)]
pub struct Methods<'a> {
    /// The configuration.
    pub config: &'a MethodsConfig,
    /// One dictionary per gain (when OMP is among the methods).
    pub dictionaries: &'a [Dict],
}

impl Study for Methods<'_> {
    type Cell = MethodsCell;
    type Row = MethodsRow;
    fn cells(&self) -> Vec<MethodsCell> {
        self.config.cells()
    }
    fn cell_key(&self, cell: &MethodsCell, scene: &str) -> String {
        cell.key(scene)
    }
    fn row_key(&self, row: &MethodsRow) -> String {
        row.key()
    }
    fn run_cell(
        &self,
        cell: MethodsCell,
        scene: &StudyScene,
        observer: Observer<'_>,
    ) -> Result<(MethodsRow, Video)> {
        methods::run_cell(self.config, cell, scene, self.dictionaries, Some(observer))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::builtin_scenes;

    fn setup() -> (BumpLengthConfig, Dict, Vec<StudyScene>) {
        let cfg = BumpLengthConfig {
            frames: 9,
            bumps: vec![1, 3],
            sigmas: vec![0.0, 20.0],
            ..BumpLengthConfig::quick()
        };
        let dict = crate::dict::dct::dct3(9, 7).unwrap();
        (cfg, dict, builtin_scenes(2, 9, 16).unwrap())
    }

    /// Every field but the time, which differs from run to run.
    fn results(rows: &[BumpLengthRow]) -> Vec<(String, usize, f64, f64, f64, f64)> {
        rows.iter()
            .map(|r| (r.scene.clone(), r.bump, r.sigma, r.psnr, r.ssim, r.rmse))
            .collect()
    }

    #[test]
    fn a_resumed_run_equals_an_uninterrupted_one() {
        let (cfg, dict, scenes) = setup();
        let study = BumpLength {
            config: &cfg,
            dictionary: &dict,
        };
        let whole =
            run_cells(&study, &scenes, vec![], |_| Ok::<_, CellError>(()), &|_| {}).unwrap();
        assert_eq!(whole.len(), 8);
        for cut in [0, 1, 3, 5, 7] {
            // The sink keeps `cut` rows, then the run is interrupted (the sink fails).
            let mut kept = vec![];
            let stopped = run_cells(
                &study,
                &scenes,
                vec![],
                |r| {
                    if kept.len() == cut {
                        return Err(CellError {
                            key: r.key.to_string(),
                            source: Error::Infeasible("interrupted".into()),
                        });
                    }
                    kept.push(r.row.clone());
                    Ok(())
                },
                &|_| {},
            );
            assert!(stopped.is_err());
            assert_eq!(kept.len(), cut);
            let planned = std::sync::Mutex::new(None);
            let mut ran = vec![];
            let resumed = run_cells(
                &study,
                &scenes,
                kept,
                |r| {
                    ran.push(r.key.to_string());
                    Ok::<_, CellError>(())
                },
                &|e| {
                    if let Event::Planned { done, todo } = e {
                        *planned.lock().unwrap() = Some((done, todo));
                    }
                },
            )
            .unwrap();
            assert_eq!(*planned.lock().unwrap(), Some((cut, 8 - cut)));
            assert_eq!(ran.len(), 8 - cut);
            assert_eq!(results(&resumed), results(&whole), "cut after {cut} rows");
        }
    }

    #[test]
    fn rows_of_other_cells_are_kept_and_errors_name_the_cell() {
        let (cfg, dict, scenes) = setup();
        let study = BumpLength {
            config: &cfg,
            dictionary: &dict,
        };
        let foreign = BumpLengthRow {
            scene: "elsewhere".into(),
            bump: 1,
            sigma: 0.0,
            psnr: 1.0,
            ssim: 0.0,
            rmse: 0.0,
            seconds: 0.0,
        };
        let mut n = 0;
        let rows = run_cells(
            &study,
            &scenes[..1],
            vec![foreign.clone()],
            |_| {
                n += 1;
                Ok::<_, CellError>(())
            },
            &|_| {},
        )
        .unwrap();
        assert_eq!((n, rows.len()), (4, 5));
        assert_eq!(rows[0], foreign);
        // A scene shorter than T fails in its first cell, named in the error.
        let short = StudyScene {
            name: "short".into(),
            video: ndarray::Array3::zeros((3, 16, 16)),
        };
        let e = run_cells(
            &study,
            &[short],
            vec![],
            |_| Ok::<_, CellError>(()),
            &|_| {},
        )
        .unwrap_err();
        assert_eq!(e.key, "short|1|0");
    }
}
