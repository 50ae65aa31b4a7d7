//! `codedcam study`: runs one of the paper's studies (library module `codedcam::experiment`), writing
//! `results.csv` (long format, appended cell by cell so an interrupted run resumes), `results.md`, PNG plots and
//! montages, and the exact configuration (`config.toml`). Dictionaries a study trains for itself are kept in
//! `dicts/`, so a resumed run does not train them again.

use crate::out::outln;
use anyhow::{bail, Context, Result};
use clap::Args;
use codedcam::dict::Dictionary;
use codedcam::experiment::{
    self, bump_length::BumpLengthConfig, dictionary::DictionaryConfig, methods::MethodsConfig,
    noise::NoiseConfig, patch_size::PatchSizeConfig, sampling::SamplingConfig, CellProgress,
    Metric, StudyScene, Table,
};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// The studies, in the order of the paper's figures they reproduce.
const STUDIES: [&str; 6] = [
    "bump-length",
    "sampling",
    "methods",
    "noise",
    "dictionary",
    "patch-size",
];

#[derive(Debug, Args)]
pub struct StudyArgs {
    /// Study: bump-length (Table 1), sampling (Fig. 14), dictionary (Fig. 6b: PSNR against dictionary
    /// size), patch-size (Fig. 7), noise (Fig. 8: read and photon noise), methods (Fig. 9: OMP against
    /// GAP-TV, flexible voxels, P2C2, thin-out)
    #[arg(value_name = "NAME")]
    name: String,
    /// Videos to run on (.npy, PNG folder, .mat with --var, scene:NAME[:TxHxW]) [default: built-in scenes,
    /// seeds from 100]
    #[arg(value_name = "VIDEO")]
    videos: Vec<String>,
    /// A reduced version that runs in well under a minute
    #[arg(long)]
    quick: bool,
    /// Run the configuration in this file (e.g. a previous run's DIR/config.toml); videos given on the
    /// command line replace its list
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Variable name of the videos inside .mat files
    #[arg(long, value_name = "NAME")]
    var: Option<String>,
    /// Output folder: a new folder, an empty one, or a study folder (one holding the .codedcam-study
    /// marker a study writes); a study folder holding an unfinished run of the same configuration is resumed.
    /// A non-empty folder without the marker is refused, so a study never deletes or overwrites a file it did
    /// not write
    #[arg(short, long, value_name = "DIR")]
    output: PathBuf,
    /// Also write DIR/report.html: one self-contained page of the study (see `codedcam report`; the run
    /// record DIR/run.json is always written)
    #[arg(long)]
    report: bool,
}

/// The most built-in scenes a study runs on.
const MAX_BUILTIN: usize = 1000;
/// The largest side of the built-in scenes, pixels.
const MAX_SIZE: usize = 4096;

/// Where the scenes come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Scenes {
    /// Video files (or scene: specs); when empty, `builtin` built-in scenes are used.
    videos: Vec<String>,
    /// Number of built-in scenes (seeds 100, 101, ...), 1 to [`MAX_BUILTIN`].
    builtin: usize,
    /// Side of the built-in scenes, pixels (8 to [`MAX_SIZE`]).
    size: usize,
}

/// The whole configuration of a run, as written to `config.toml`: the scenes and the study's own section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StudyFile {
    study: String,
    quick: bool,
    scenes: Scenes,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    bump_length: Option<BumpLengthConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sampling: Option<SamplingConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    methods: Option<MethodsConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    noise: Option<NoiseConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    dictionary: Option<DictionaryConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    patch_size: Option<PatchSizeConfig>,
}

/// A study's section of the configuration.
enum Section<'a> {
    BumpLength(&'a BumpLengthConfig),
    Sampling(&'a SamplingConfig),
    Methods(&'a MethodsConfig),
    Noise(&'a NoiseConfig),
    Dictionary(&'a DictionaryConfig),
    PatchSize(&'a PatchSizeConfig),
}

/// `full` or `quick` by the flag.
fn pick<T>(quick: bool, full: fn() -> T, small: fn() -> T) -> Option<T> {
    Some(if quick { small() } else { full() })
}

impl StudyFile {
    fn default_for(name: &str, quick: bool) -> Result<Self> {
        let (builtin, size) = match (quick, name) {
            (false, _) => (3, 128),
            (true, "bump-length" | "sampling") => (2, 64),
            (true, _) => (1, 40),
        };
        let mut f = StudyFile {
            study: name.to_string(),
            quick,
            scenes: Scenes {
                videos: vec![],
                builtin,
                size,
            },
            bump_length: None,
            sampling: None,
            methods: None,
            noise: None,
            dictionary: None,
            patch_size: None,
        };
        match name {
            "bump-length" => {
                f.bump_length = pick(quick, BumpLengthConfig::full, BumpLengthConfig::quick)
            }
            "sampling" => f.sampling = pick(quick, SamplingConfig::full, SamplingConfig::quick),
            "methods" => f.methods = pick(quick, MethodsConfig::full, MethodsConfig::quick),
            "noise" => f.noise = pick(quick, NoiseConfig::full, NoiseConfig::quick),
            "dictionary" => {
                f.dictionary = pick(quick, DictionaryConfig::full, DictionaryConfig::quick)
            }
            "patch-size" => {
                f.patch_size = pick(quick, PatchSizeConfig::full, PatchSizeConfig::quick)
            }
            _ => unknown(name)?,
        }
        Ok(f)
    }

    fn section(&self) -> Result<Section<'_>> {
        let s = match self.study.as_str() {
            "bump-length" => self.bump_length.as_ref().map(Section::BumpLength),
            "sampling" => self.sampling.as_ref().map(Section::Sampling),
            "methods" => self.methods.as_ref().map(Section::Methods),
            "noise" => self.noise.as_ref().map(Section::Noise),
            "dictionary" => self.dictionary.as_ref().map(Section::Dictionary),
            "patch-size" => self.patch_size.as_ref().map(Section::PatchSize),
            name => bail!(
                "unknown study '{name}'; expected one of {}",
                STUDIES.join(", ")
            ),
        };
        s.with_context(|| {
            format!(
                "the configuration of study '{}' lacks its [{}] section",
                self.study,
                self.study.replace('-', "_")
            )
        })
    }
}

fn unknown(name: &str) -> Result<()> {
    bail!(
        "unknown study '{name}'; expected one of {}",
        STUDIES.join(", ")
    )
}

/// The built-in learned dictionary for `T`.
fn builtin(frames: usize) -> Result<Dictionary> {
    codedcam_io::builtin::dictionary(frames).with_context(|| {
        format!("this study uses the built-in learned dictionary for T = {frames}")
    })
}

impl Section<'_> {
    /// The name of the section in `config.toml`.
    fn name(&self) -> &'static str {
        match self {
            Section::BumpLength(_) => "[bump_length]",
            Section::Sampling(_) => "[sampling]",
            Section::Methods(_) => "[methods]",
            Section::Noise(_) => "[noise]",
            Section::Dictionary(_) => "[dictionary]",
            Section::PatchSize(_) => "[patch_size]",
        }
    }

    /// Frames every video needs and the smallest image side.
    fn needs(&self) -> (usize, usize) {
        match self {
            Section::BumpLength(c) => (c.frames, 7),
            Section::Sampling(c) => (c.frames, 7),
            Section::Methods(c) => (c.frames(), 7),
            Section::Noise(c) => (c.frames, 7),
            Section::Dictionary(c) => (c.frames, c.patch),
            Section::PatchSize(c) => (c.frames, c.largest()),
        }
    }

    /// Checks the section before anything is written.
    fn validate(&self) -> Result<()> {
        match self {
            Section::BumpLength(c) => c.validate(&builtin(c.frames)?),
            Section::Sampling(c) => c.validate(&builtin(c.frames)?),
            Section::Noise(c) => c.validate(&builtin(c.frames)?),
            Section::Methods(c) => c.validate(),
            Section::Dictionary(c) => c.validate(),
            Section::PatchSize(c) => c.validate(),
        }
        .with_context(|| format!("the {} configuration", self.name()))
    }

    fn run(&self, ctx: &Ctx<'_>) -> Result<()> {
        match self {
            Section::BumpLength(c) => run_bump_length(ctx, c),
            Section::Sampling(c) => run_sampling(ctx, c),
            Section::Methods(c) => run_methods(ctx, c),
            Section::Noise(c) => run_noise(ctx, c),
            Section::Dictionary(c) => run_dictionary(ctx, c),
            Section::PatchSize(c) => run_patch_size(ctx, c),
        }
    }
}

/// What every study's runner gets.
struct Ctx<'a> {
    dir: &'a Path,
    scenes: &'a [StudyScene],
    resume: bool,
}

impl Ctx<'_> {
    /// "N scene(s) (a, b)".
    fn scene_list(&self) -> String {
        format!(
            "{} scene(s) ({})",
            self.scenes.len(),
            self.scenes
                .iter()
                .map(|s| s.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )
    }
}

pub fn run(a: StudyArgs) -> Result<()> {
    if !STUDIES.contains(&a.name.as_str()) {
        unknown(&a.name)?;
    }
    check_ownership(&a.output)?;
    let mut file = match &a.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading --config {}", path.display()))?;
            let f: StudyFile = toml::from_str(&text).with_context(|| {
                format!(
                    "--config {}: not a valid study configuration",
                    path.display()
                )
            })?;
            if f.study != a.name {
                bail!(
                    "--config {} is for study '{}', not '{}'",
                    path.display(),
                    f.study,
                    a.name
                );
            }
            f
        }
        None => StudyFile::default_for(&a.name, a.quick)?,
    };
    if !a.videos.is_empty() {
        file.scenes.videos = a.videos.clone();
    }
    let section = file.section()?;
    let (frames, patch) = section.needs();
    let scenes = load_scenes(&file.scenes, frames, a.var.as_deref())?;
    // Validate everything before touching the output folder.
    section.validate()?;
    for (i, s) in scenes.iter().enumerate() {
        let which = match file.scenes.videos.get(i) {
            Some(v) => format!("VIDEO {v}"),
            None => format!("built-in scene {}", s.name),
        };
        experiment::first_frames(s, frames, patch)
            .with_context(|| format!("checking the videos: {which}"))?;
    }
    let dir = &a.output;
    let resume = prepare_dir(dir, &file)?;
    let started = std::time::Instant::now();
    section.run(&Ctx {
        dir,
        scenes: &scenes,
        resume,
    })?;
    let seconds = started.elapsed().as_secs_f64();
    let rec = super::report::study_record(dir, &a.name, a.quick, &a.videos, seconds)?;
    super::report::write_in_folder(&rec, dir, a.report)
}

fn load_scenes(s: &Scenes, frames: usize, var: Option<&str>) -> Result<Vec<StudyScene>> {
    if s.videos.is_empty() {
        if s.builtin == 0 || s.builtin > MAX_BUILTIN {
            bail!(
                "[scenes] builtin = {}: expected 1 to {MAX_BUILTIN} built-in scenes (or a list of videos)",
                s.builtin
            );
        }
        if s.size < 8 || s.size > MAX_SIZE {
            bail!(
                "[scenes] size = {}: expected a side of 8 to {MAX_SIZE} pixels",
                s.size
            );
        }
        // Every scene is held for the whole run, with a reconstruction and its working copies.
        crate::budget::check(
            &format!(
                "{} built-in scenes of {frames} x {} x {} ([scenes] builtin / size)",
                s.builtin, s.size, s.size
            ),
            crate::budget::bytes(&[s.builtin + 4, frames, s.size, s.size], 4),
        )?;
        return experiment::builtin_scenes(s.builtin, frames, s.size)
            .context("the built-in scenes ([scenes] builtin / size)");
    }
    s.videos
        .iter()
        .map(|v| {
            let video = crate::input::video(v, var, "VIDEO")?;
            let name = Path::new(v.as_str())
                .components()
                .filter_map(|c| c.as_os_str().to_str())
                .filter(|c| !matches!(*c, "." | ".." | "/"))
                .map(|c| c.trim_end_matches(".npy").trim_end_matches(".mat"))
                .rfind(|c| !c.is_empty() && *c != "orig")
                .unwrap_or(v.as_str())
                .replace([',', '|', '"'], "_");
            Ok(StudyScene { name, video })
        })
        .collect::<Result<Vec<_>>>()
        .map(|mut scenes| {
            // Names key the rows: make them unique.
            let mut seen = HashSet::new();
            for (i, s) in scenes.iter_mut().enumerate() {
                if !seen.insert(s.name.clone()) {
                    s.name = format!("{}-{i}", s.name);
                    seen.insert(s.name.clone());
                }
            }
            scenes
        })
}

/// The marker file that makes a folder a study folder: `study` writes into (and replaces files in) a folder
/// only when it created the folder, found it empty, or finds this marker in it.
pub(crate) const MARKER: &str = ".codedcam-study";

const MARKER_TEXT: &str = "This folder is the output of `codedcam study`. The study writes, replaces and removes \
    its own files here (config.toml, results.csv, results.md, *.png, run.json, report.html, frames/,
    dicts/learned-*.npy) when it is run \
    again with this folder as -o DIR. Remove this file to keep codedcam from touching the folder.\n";

/// Checks that `dir` is a study folder or may become one: missing, empty, or holding [`MARKER`]. A non-empty
/// folder without the marker is refused (nothing in it is touched).
fn check_ownership(dir: &Path) -> Result<()> {
    if !dir.exists() {
        return Ok(());
    }
    if !dir.is_dir() {
        bail!(
            "-o {}: a file of that name exists; the output of a study is a folder",
            dir.display()
        );
    }
    if dir.join(MARKER).is_file() {
        return Ok(());
    }
    let mut entries =
        std::fs::read_dir(dir).with_context(|| format!("listing -o {}", dir.display()))?;
    if let Some(first) = entries.next() {
        let first = first.with_context(|| format!("listing -o {}", dir.display()))?;
        bail!(
            "-o {}: the folder is not empty (it holds '{}') and is not a study folder (it has no {MARKER} \
             marker); a study writes only into a new folder, an empty one, or one of its own. Choose another \
             -o DIR; nothing was changed. (A study folder written by an older codedcam can be adopted with \
             `touch {}`.)",
            dir.display(),
            first.file_name().to_string_lossy(),
            dir.join(MARKER).display()
        );
    }
    Ok(())
}

/// Checks `dir` and writes its marker and `config.toml`; returns true when a run of the same configuration is
/// resumed. A run that is not resumed starts without the dictionaries of an earlier configuration (only the
/// `dicts/learned-*.npy` files a study writes are removed; nothing else in the folder is).
fn prepare_dir(dir: &Path, file: &StudyFile) -> Result<bool> {
    check_ownership(dir)?;
    let cfg_path = dir.join("config.toml");
    let csv_path = dir.join("results.csv");
    let mut resume = false;
    if cfg_path.exists() {
        let text = std::fs::read_to_string(&cfg_path)
            .with_context(|| format!("reading {}", cfg_path.display()))?;
        let same = toml::from_str::<StudyFile>(&text).ok().as_ref() == Some(file);
        if same {
            resume = true;
        } else if csv_path.exists() {
            bail!(
                "{} holds results of another configuration ({}); choose another -o DIR or remove it",
                dir.display(),
                cfg_path.display()
            );
        }
    } else if csv_path.exists() {
        bail!(
            "{} has a results.csv but no config.toml; choose another -o DIR or remove it",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir.join("frames"))
        .with_context(|| format!("creating {} (-o)", dir.display()))?;
    let marker = dir.join(MARKER);
    if !marker.is_file() {
        super::write_text(&marker, MARKER_TEXT)?;
    }
    let dicts = dir.join("dicts");
    if !resume && dicts.is_dir() {
        for entry in
            std::fs::read_dir(&dicts).with_context(|| format!("listing {}", dicts.display()))?
        {
            let entry = entry.with_context(|| format!("listing {}", dicts.display()))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let own = name.starts_with("learned-") && name.ends_with(".npy");
            if own && entry.file_type().map(|t| t.is_file()).unwrap_or(false) {
                std::fs::remove_file(entry.path())
                    .with_context(|| format!("removing {}", entry.path().display()))?;
            }
        }
    }
    let text = toml::to_string(file).context("encoding the configuration")?;
    super::write_text(&cfg_path, &text)?;
    Ok(resume)
}

/// Reads the rows already in `results.csv`, keeping those before the first unreadable record (an interrupted
/// write), and rewrites the file with just them when it held more (or lacked its final newline).
fn read_rows<R: Serialize + DeserializeOwned>(path: &Path) -> Result<Vec<R>> {
    if !path.exists() {
        return Ok(vec![]);
    }
    let mut rd =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let mut rows = vec![];
    let mut broken = false;
    for r in rd.deserialize::<R>() {
        match r {
            Ok(r) => rows.push(r),
            Err(_) => {
                broken = true;
                break;
            }
        }
    }
    let unterminated = std::fs::read(path)
        .map(|b| !b.is_empty() && !b.ends_with(b"\n"))
        .unwrap_or(false);
    if broken || unterminated {
        write_rows(path, &rows)?;
    }
    Ok(rows)
}

fn write_rows<R: Serialize>(path: &Path, rows: &[R]) -> Result<()> {
    let mut w = csv::Writer::from_writer(vec![]);
    for r in rows {
        w.serialize(r)?;
    }
    let bytes = w.into_inner().context("encoding CSV")?;
    super::write_text(path, std::str::from_utf8(&bytes).context("CSV is UTF-8")?)
}

/// Appends one row (with the header when the file is new or empty) and flushes it.
fn append_row<R: Serialize>(path: &Path, row: &R) -> Result<()> {
    let new = std::fs::metadata(path)
        .map(|m| m.len() == 0)
        .unwrap_or(true);
    let f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    let mut w = csv::WriterBuilder::new().has_headers(new).from_writer(f);
    w.serialize(row)
        .with_context(|| format!("writing {}", path.display()))?;
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn progress(total: usize, template: &str) -> ProgressBar {
    let bar = ProgressBar::new(total as u64);
    bar.set_style(ProgressStyle::with_template(template).expect("valid template"));
    bar
}

fn frame_path(dir: &Path, key: &str) -> PathBuf {
    let safe: String = key
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    dir.join("frames").join(format!("{safe}.npy"))
}

/// Saves the middle frame of `video` (as a 1-frame video) for the montage.
fn save_frame(dir: &Path, key: &str, video: &codedcam::video::Video) -> Result<()> {
    let t = video.dim().0 / 2;
    let f = video.slice(ndarray::s![t..t + 1, .., ..]).to_owned();
    codedcam_io::save_npy(frame_path(dir, key), &f)?;
    Ok(())
}

fn load_frame(dir: &Path, key: &str) -> Option<ndarray::Array2<f32>> {
    let v = codedcam_io::load_video(frame_path(dir, key), None).ok()?;
    Some(v.index_axis(ndarray::Axis(0), 0).to_owned())
}

/// The key of the ground truth's middle frame of the first `frames` sub-frames.
fn truth_key(frames: usize) -> String {
    format!("truth-T{frames}")
}

/// Runs the cells not yet in `results.csv`, appending each row as it completes; returns all rows. The middle
/// frames of the first scene's reconstructions and of its truth at each of `truths` (sub-frame counts) are
/// kept for the montages.
#[allow(clippy::too_many_arguments)]
fn run_cells<R, C: Copy>(
    ctx: &Ctx<'_>,
    truths: &[usize],
    cells: &[C],
    key_of_cell: impl Fn(&C, &str) -> String,
    key_of_row: impl Fn(&R) -> String,
    run: impl Fn(
        C,
        &StudyScene,
        experiment::Observer<'_>,
    ) -> codedcam::Result<(R, codedcam::video::Video)>,
) -> Result<Vec<R>>
where
    R: Serialize + DeserializeOwned,
{
    let (dir, scenes) = (ctx.dir, ctx.scenes);
    let csv_path = dir.join("results.csv");
    let mut rows: Vec<R> = if ctx.resume {
        read_rows(&csv_path)?
    } else {
        vec![]
    };
    if !ctx.resume && csv_path.exists() {
        std::fs::remove_file(&csv_path)
            .with_context(|| format!("removing {}", csv_path.display()))?;
    }
    let done: HashSet<String> = rows.iter().map(&key_of_row).collect();
    let todo: Vec<(usize, C)> = scenes
        .iter()
        .enumerate()
        .flat_map(|(i, s)| {
            cells
                .iter()
                .map(move |c| (i, *c))
                .filter(|(_, c)| !done.contains(&key_of_cell(c, &s.name)))
        })
        .collect();
    if ctx.resume && !done.is_empty() {
        eprintln!(
            "resuming {}: {} rows done, {} to run",
            dir.display(),
            done.len(),
            todo.len()
        );
    }
    let bar = progress(todo.len(), "{bar:30} {pos}/{len} cells, eta {eta} {msg}");
    for (i, cell) in todo {
        let scene = &scenes[i];
        let key = key_of_cell(&cell, &scene.name);
        bar.set_message(key.clone());
        let obs = |p: CellProgress| {
            bar.set_message(format!("{key}: {}/{}", p.done, p.total));
        };
        let (row, est) = run(cell, scene, &obs).with_context(|| format!("cell {key}"))?;
        if i == 0 {
            save_frame(dir, &key, &est)?;
        }
        append_row(&csv_path, &row)?;
        rows.push(row);
        bar.inc(1);
    }
    bar.finish_and_clear();
    if let Some(s) = scenes.first() {
        for &t in truths {
            save_frame(dir, &truth_key(t), &experiment::first_frames(s, t, 1)?)?;
        }
    }
    Ok(rows)
}

/// A dictionary the study makes for itself: `dicts/NAME.npy` when an earlier (interrupted) run of the same
/// configuration left it, else `make`'s, with a progress bar, saved there.
fn own_dictionary(
    ctx: &Ctx<'_>,
    name: &str,
    make: impl FnOnce(&mut dyn FnMut(CellProgress)) -> codedcam::Result<Dictionary>,
) -> Result<Dictionary> {
    let path = ctx.dir.join("dicts").join(format!("{name}.npy"));
    if ctx.resume && path.is_file() {
        return crate::dictfile::load(&path, "the study's dictionary cache");
    }
    let bar = progress(0, "training {msg} [{bar:30}] {pos}/{len} K-SVD iterations");
    bar.set_message(name.to_string());
    let d = make(&mut |p: CellProgress| {
        bar.set_length(p.total as u64);
        bar.set_position(p.done as u64);
    })
    .with_context(|| format!("making the dictionary {name}"))?;
    bar.finish_and_clear();
    std::fs::create_dir_all(ctx.dir.join("dicts"))
        .with_context(|| format!("creating {}", ctx.dir.join("dicts").display()))?;
    crate::dictfile::save(&path, &d)?;
    Ok(d)
}

fn save_png(dir: &Path, name: &str, img: &ndarray::Array2<f32>) -> Result<()> {
    codedcam_io::save_png(dir.join(name), img.view(), codedcam_io::BitDepth::Eight)
        .with_context(|| format!("writing {}", dir.join(name).display()))
}

/// A line plot: one series per table column (`by_column`) or row, x from the other axis's labels.
fn save_plot(
    dir: &Path,
    name: &str,
    t: &Table,
    by_column: bool,
    x: impl Fn(&str) -> Option<f64>,
) -> Result<()> {
    let value = |r: usize, c: usize| t.values.get(r).and_then(|v| v.get(c)).copied().flatten();
    let series: Vec<Vec<(f64, f64)>> = if by_column {
        (0..t.columns.len())
            .map(|c| {
                (0..t.rows.len())
                    .filter_map(|r| Some((x(&t.rows[r])?, value(r, c)?)))
                    .collect()
            })
            .collect()
    } else {
        (0..t.rows.len())
            .map(|r| {
                (0..t.columns.len())
                    .filter_map(|c| Some((x(&t.columns[c])?, value(r, c)?)))
                    .collect()
            })
            .collect()
    };
    save_png(dir, name, &experiment::plot::lines(&series, 240, 320)?)
}

/// The number in a label such as `K = 100`, `σ = 0.01`, `9x` or `M = 7`.
fn label_number(label: &str) -> Option<f64> {
    let s = label.rsplit(['=', ' ']).next()?;
    s.trim_end_matches('x').parse().ok()
}

/// A montage of saved middle frames, `grid[r][c]` a frame key or `None` for a blank tile; written only when
/// every frame is there.
fn save_montage(dir: &Path, grid: &[Vec<Option<String>>]) -> Result<bool> {
    let cols = grid.iter().map(Vec::len).max().unwrap_or(0);
    let mut frames = vec![];
    for row in grid {
        for c in 0..cols {
            frames.push(match row.get(c).cloned().flatten() {
                Some(key) => match load_frame(dir, &key) {
                    Some(f) => Some(f),
                    None => return Ok(false),
                },
                None => None,
            });
        }
    }
    let Some(shape) = frames.iter().flatten().next().map(|f| f.raw_dim()) else {
        return Ok(false);
    };
    let tiles: Vec<ndarray::Array2<f32>> = frames
        .into_iter()
        .map(|f| f.unwrap_or_else(|| ndarray::Array2::ones(shape)))
        .collect();
    if tiles.iter().any(|t| t.raw_dim() != shape) {
        return Ok(false);
    }
    let views: Vec<_> = tiles.iter().map(|f| f.view()).collect();
    let m = experiment::montage(&views, grid.len(), cols, 2, 1.0)?;
    save_png(dir, "montage.png", &m)?;
    Ok(true)
}

/// Markdown sections, one table each: `(title, table, decimals)`.
fn sections(tables: &[(&str, Table, usize)]) -> String {
    tables
        .iter()
        .map(|(title, t, dec)| format!("## {title}\n\n{}\n", t.to_markdown(*dec)))
        .collect()
}

/// Writes `results.md` and prints the first table and what was written.
fn finish(ctx: &Ctx<'_>, md: &str, first: &Table, decimals: usize, written: &[&str]) -> Result<()> {
    super::write_text(&ctx.dir.join("results.md"), md)?;
    outln!("{}", first.to_markdown(decimals))?;
    let files: Vec<String> = ["results.csv", "results.md"]
        .iter()
        .chain(written)
        .map(|f| format!("{}/{f}", ctx.dir.display()))
        .collect();
    outln!("wrote {}", files.join(", "))?;
    Ok(())
}

/// "OMP (sparsity S, tolerance E, stride K)".
fn omp_text(o: &experiment::OmpSettings) -> String {
    format!(
        "OMP (sparsity {}, tolerance {}, stride {})",
        o.sparsity, o.tolerance, o.stride
    )
}

/// How a study's own dictionaries are trained.
fn learn_text(l: &experiment::LearnSettings) -> String {
    format!(
        "K-SVD on {} training scenes of {}² (seeds from 1, never the test scenes), {} patches, {} iterations, \
         sparsity {}",
        l.scenes, l.size, l.samples, l.iterations, l.sparsity
    )
}

fn first_scene<'a>(ctx: &Ctx<'a>) -> &'a str {
    ctx.scenes.first().map_or("", |s| s.name.as_str())
}

fn run_bump_length(ctx: &Ctx<'_>, cfg: &BumpLengthConfig) -> Result<()> {
    use experiment::bump_length::{run_cell, table, BumpLengthCell, BumpLengthRow};
    let dict = builtin(cfg.frames)?;
    let cells = cfg.cells();
    let rows: Vec<BumpLengthRow> = run_cells(
        ctx,
        &[],
        &cells,
        |c: &BumpLengthCell, s| c.key(s),
        BumpLengthRow::key,
        |c, s, o| run_cell(cfg, c, s, &dict, Some(o)),
    )?;
    let t = table(&rows);
    let mut md = format!(
        "# Bump length × read noise (Table 1)\n\nMean PSNR (dB) over {}, T = {}, pixel-bump \
         shutter, OMP over the built-in learned dictionary ({} atoms, M = {}); σ in 8-bit grey levels of full \
         scale. Best bump length per column in bold.\n\n",
        ctx.scene_list(),
        cfg.frames,
        dict.len(),
        dict.patch()
    );
    md += &t.to_markdown(2);
    md += "\nPlot `psnr.png`: PSNR against bump length, one line per σ (darkest: σ = smallest; dashed lines alternate).\n\
           Montage `montage.png`: the middle frame of the first scene, rows = bump lengths, columns = σ.\n";
    save_plot(ctx.dir, "psnr.png", &t, true, |r| r.parse().ok())?;
    let s = first_scene(ctx);
    let grid: Vec<Vec<Option<String>>> = cfg
        .bumps
        .iter()
        .map(|&bump| {
            cfg.sigmas
                .iter()
                .map(|&sigma| Some(BumpLengthCell { bump, sigma }.key(s)))
                .collect()
        })
        .collect();
    save_montage(ctx.dir, &grid)?;
    finish(ctx, &md, &t, 2, &["psnr.png", "montage.png"])
}

fn run_sampling(ctx: &Ctx<'_>, cfg: &SamplingConfig) -> Result<()> {
    use experiment::sampling::{dictionaries, run_cell, table, SamplingCell, SamplingRow};
    let learned = builtin(cfg.frames)?;
    let dicts = dictionaries(cfg, &learned).context("building the dictionaries")?;
    let cells = cfg.cells();
    let rows: Vec<SamplingRow> = run_cells(
        ctx,
        &[cfg.frames],
        &cells,
        |c: &SamplingCell, s| c.key(s),
        SamplingRow::key,
        |c, s, o| run_cell(cfg, c, s, &dicts, Some(o)),
    )?;
    let mut md = format!(
        "# Sampling functions × dictionaries (Fig. 14)\n\nMean over {}, T = {}, read noise σ = {} \
         grey levels, {}. Dictionaries: {}. Best shutter per dictionary in bold.\n\n",
        ctx.scene_list(),
        cfg.frames,
        cfg.sigma,
        omp_text(&cfg.omp),
        dicts
            .iter()
            .map(|(k, d)| format!("{} ({} atoms)", k.name(), d.len()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    md += &sections(&[
        (
            "RMSE (normalised, lower is better)",
            table(&rows, Metric::Rmse),
            4,
        ),
        ("SSIM", table(&rows, Metric::Ssim), 4),
        ("PSNR (dB)", table(&rows, Metric::Psnr), 2),
    ]);
    md += "Montage `montage.png`: the middle frame of the first scene; column 0 row 0 is the ground truth, then \
           one column per dictionary, one row per shutter.\n";
    let s = first_scene(ctx);
    let grid: Vec<Vec<Option<String>>> = cfg
        .shutters
        .iter()
        .enumerate()
        .map(|(r, &shutter)| {
            let first = (r == 0).then(|| truth_key(cfg.frames));
            std::iter::once(first)
                .chain(cfg.dictionaries.iter().map(|&dictionary| {
                    Some(
                        SamplingCell {
                            shutter,
                            dictionary,
                        }
                        .key(s),
                    )
                }))
                .collect()
        })
        .collect();
    save_montage(ctx.dir, &grid)?;
    finish(ctx, &md, &table(&rows, Metric::Rmse), 4, &["montage.png"])
}

fn run_dictionary(ctx: &Ctx<'_>, cfg: &DictionaryConfig) -> Result<()> {
    use experiment::dictionary::{build, run_cell, table, DictionaryCell, DictionaryRow};
    use experiment::sampling::DictionaryKind;
    let cells = cfg.cells();
    let mut dicts: Vec<(DictionaryCell, Dictionary)> = vec![];
    for &cell in &cells {
        let d = if cell.dictionary == DictionaryKind::Learned {
            own_dictionary(ctx, &format!("learned-K{}", cell.atoms), |o| {
                build(cfg, cell, o)
            })?
        } else {
            build(cfg, cell, &mut |_| {}).with_context(|| {
                format!("building {} ({} atoms)", cell.dictionary.name(), cell.atoms)
            })?
        };
        dicts.push((cell, d));
    }
    let rows: Vec<DictionaryRow> = run_cells(
        ctx,
        &[cfg.frames],
        &cells,
        |c: &DictionaryCell, s| c.key(s),
        DictionaryRow::key,
        |c, s, o| {
            let d = &dicts.iter().find(|(k, _)| *k == c).expect("built above").1;
            run_cell(cfg, c, s, d, Some(o))
        },
    )?;
    let n = cfg.frames * cfg.patch * cfg.patch;
    let mut md = format!(
        "# Dictionary size (Fig. 6b)\n\nMean over {}, T = {}, M = {} (a complete basis has T·M² = {n} atoms), \
         noiseless pixel-bump capture (the same for every cell), {}. Learned, one per size: {}. Random: \
         unit-norm Gaussian atoms. Below T·M² the analytic bases keep \
         their first K atoms, coarse to fine (DCT by normalised frequency, Haar in its own order); above, the \
         DCT is over-complete and the Haar basis has no cell. Best dictionary per size in bold.\n\n",
        ctx.scene_list(),
        cfg.frames,
        cfg.patch,
        omp_text(&cfg.omp),
        learn_text(&cfg.learn),
    );
    let psnr = table(&rows, Metric::Psnr);
    md += &sections(&[
        ("PSNR (dB)", psnr.clone(), 2),
        ("SSIM", table(&rows, Metric::Ssim), 4),
        ("Reconstruction time (s)", table(&rows, Metric::Seconds), 2),
    ]);
    md += "Plot `psnr.png`: PSNR against log10 K, one line per dictionary in the table's row order (darkest \
           first, dashed lines alternate). Montage `montage.png`: the middle frame of the first scene; the \
           truth first, then one row per dictionary, one column per size.\n";
    save_plot(ctx.dir, "psnr.png", &psnr, false, |c| {
        label_number(c).map(f64::log10)
    })?;
    let s = first_scene(ctx);
    let mut grid = vec![vec![Some(truth_key(cfg.frames))]];
    for &kind in &cfg.dictionaries {
        grid.push(
            cfg.atoms
                .iter()
                .map(|&atoms| {
                    let c = DictionaryCell {
                        dictionary: kind,
                        atoms,
                    };
                    cells.contains(&c).then(|| c.key(s))
                })
                .collect(),
        );
    }
    save_montage(ctx.dir, &grid)?;
    finish(ctx, &md, &psnr, 2, &["psnr.png", "montage.png"])
}

fn run_patch_size(ctx: &Ctx<'_>, cfg: &PatchSizeConfig) -> Result<()> {
    use experiment::patch_size::{run_cell, table, PatchSizeCell, PatchSizeRow};
    let cells = cfg.cells();
    let mut dicts = vec![];
    for c in &cells {
        let d = own_dictionary(ctx, &format!("learned-M{}", c.patch), |o| {
            cfg.learn.train(cfg.frames, c.patch, cfg.atoms(c.patch), o)
        })?;
        dicts.push(d);
    }
    let rows: Vec<PatchSizeRow> = run_cells(
        ctx,
        &[cfg.frames],
        &cells,
        |c: &PatchSizeCell, s| c.key(s),
        PatchSizeRow::key,
        |c, s, o| {
            let d = dicts
                .iter()
                .find(|d| d.patch() == c.patch)
                .expect("built above");
            run_cell(cfg, c, s, d, Some(o))
        },
    )?;
    let mut md = format!(
        "# Patch size (Fig. 7)\n\n{}, T = {}, one noiseless pixel-bump capture (coverage of every {}x{} window) \
         reconstructed with M × M × T patches, {} over a dictionary per M of K = min(round({}·T·M²), {}) atoms \
         ({}); {}. Best size per column in bold.\n\n",
        ctx.scene_list(),
        cfg.frames,
        cfg.smallest(),
        cfg.smallest(),
        omp_text(&cfg.omp),
        cfg.redundancy,
        cfg.max_atoms,
        cfg.patches
            .iter()
            .map(|&m| format!("M = {m}: {}", cfg.atoms(m)))
            .collect::<Vec<_>>()
            .join(", "),
        learn_text(&cfg.learn),
    );
    let psnr = table(&rows, Metric::Psnr);
    let seconds = table(&rows, Metric::Seconds);
    md += &sections(&[
        ("PSNR (dB)", psnr.clone(), 2),
        ("SSIM", table(&rows, Metric::Ssim), 4),
        ("Reconstruction time (s)", seconds.clone(), 2),
    ]);
    md += "Plots `psnr.png` and `seconds.png`: the mean PSNR and reconstruction time against M. Montage \
           `montage.png`: the middle frame of the first scene, the truth then one tile per M.\n";
    let mean_only = |t: &Table| Table {
        columns: t.columns.last().cloned().into_iter().collect(),
        values: t
            .values
            .iter()
            .map(|r| r.last().copied().into_iter().collect())
            .collect(),
        best: t.best.last().copied().into_iter().collect(),
        ..t.clone()
    };
    save_plot(ctx.dir, "psnr.png", &mean_only(&psnr), true, label_number)?;
    save_plot(
        ctx.dir,
        "seconds.png",
        &mean_only(&seconds),
        true,
        label_number,
    )?;
    let s = first_scene(ctx);
    let row = std::iter::once(Some(truth_key(cfg.frames)))
        .chain(cells.iter().map(|c| Some(c.key(s))))
        .collect();
    save_montage(ctx.dir, &[row])?;
    finish(
        ctx,
        &md,
        &psnr,
        2,
        &["psnr.png", "seconds.png", "montage.png"],
    )
}

fn run_noise(ctx: &Ctx<'_>, cfg: &NoiseConfig) -> Result<()> {
    use experiment::noise::{run_cell, table, NoiseCell, NoiseRow};
    let dict = builtin(cfg.frames)?;
    let cells = cfg.cells();
    let rows: Vec<NoiseRow> = run_cells(
        ctx,
        &[cfg.frames],
        &cells,
        |c: &NoiseCell, s| c.key(s),
        NoiseRow::key,
        |c, s, o| run_cell(cfg, c, s, &dict, Some(o)),
    )?;
    let mut md = format!(
        "# Noise (Fig. 8)\n\nMean over {}, T = {}, {} over the built-in learned dictionary ({} atoms, M = {}). \
         σ is a fraction of each sensor's full scale (its white reading \
         at the most-exposed pixel: L for the pixel bump, T for the global shutter). Read noise: Gaussian of σ \
         full scale. Photon noise: Poisson with N = 1/σ² photo-electrons at full scale (σ is the relative noise \
         of a white pixel). Best shutter per σ in bold.\n\n",
        ctx.scene_list(),
        cfg.frames,
        omp_text(&cfg.omp),
        dict.len(),
        dict.patch(),
    );
    let mut tables = vec![];
    let mut written = vec![];
    for &noise in &cfg.noises {
        for (metric, what, dec) in [(Metric::Rmse, "RMSE", 4), (Metric::Ssim, "SSIM", 4)] {
            let t = table(&rows, noise, metric);
            let name = format!("{}-{}.png", noise.name(), what.to_lowercase());
            save_plot(ctx.dir, &name, &t, false, |c| {
                label_number(c).map(f64::log10)
            })?;
            written.push(name);
            tables.push((format!("{what}, {} noise", noise.name()), t, dec));
        }
    }
    let refs: Vec<(&str, Table, usize)> = tables
        .iter()
        .map(|(a, t, d)| (a.as_str(), t.clone(), *d))
        .collect();
    md += &sections(&refs);
    md += &format!(
        "Plots `{}`: the metric against log10 σ, one line per shutter in the table's row order (darkest first, \
         dashed lines alternate). Montage `montage.png`: the middle frame of the first scene, the truth then one \
         row per noise kind and shutter, one column per σ.\n",
        written.join("`, `")
    );
    let s = first_scene(ctx);
    let mut grid = vec![vec![Some(truth_key(cfg.frames))]];
    for &noise in &cfg.noises {
        for &shutter in &cfg.shutters {
            grid.push(
                cfg.sigmas
                    .iter()
                    .map(|&sigma| {
                        Some(
                            NoiseCell {
                                noise,
                                sigma,
                                shutter,
                            }
                            .key(s),
                        )
                    })
                    .collect(),
            );
        }
    }
    save_montage(ctx.dir, &grid)?;
    written.push("montage.png".into());
    let written: Vec<&str> = written.iter().map(String::as_str).collect();
    let first = tables.first().map(|t| t.1.clone());
    finish(
        ctx,
        &md,
        first.as_ref().expect("validated: a noise kind"),
        4,
        &written,
    )
}

fn run_methods(ctx: &Ctx<'_>, cfg: &MethodsConfig) -> Result<()> {
    use experiment::methods::{run_cell, table, Method, MethodsCell, MethodsRow};
    let mut dicts = vec![];
    let mut sources = vec![];
    if cfg.methods.contains(&Method::Omp) {
        for &t in &cfg.gains {
            let (d, what) = match codedcam_io::builtin::dictionary(t) {
                Ok(d) => (d, "built-in"),
                Err(_) => (
                    own_dictionary(ctx, &format!("learned-T{t}"), |o| {
                        cfg.learn.train(t, 7, cfg.train_atoms, o)
                    })?,
                    "trained by the study",
                ),
            };
            sources.push(format!("T = {t}: {what}, {} atoms", d.len()));
            dicts.push(d);
        }
    }
    let cells = cfg.cells();
    let rows: Vec<MethodsRow> = run_cells(
        ctx,
        &cfg.gains,
        &cells,
        |c: &MethodsCell, s| c.key(s),
        MethodsRow::key,
        |c, s, o| run_cell(cfg, c, s, &dicts, Some(o)),
    )?;
    let mut md = format!(
        "# Methods (Fig. 9)\n\nMean over {}, read noise σ = {} grey levels. Each method with its own mask: \
         omp and gap-tv the pixel-bump shutter, flexible-voxels the grid shutter, p2c2 a Bernoulli(0.5) code, \
         thin-out k_y × k_x = T slots. {} over a learned dictionary ({}; trained ones: {}). GAP-TV {} iterations, P2C2 {} iterations per stage and {} flow round(s). Best method per gain in \
         bold.\n\n",
        ctx.scene_list(),
        cfg.sigma,
        omp_text(&cfg.omp),
        if sources.is_empty() {
            "not used".to_string()
        } else {
            sources.join("; ")
        },
        learn_text(&cfg.learn),
        cfg.gap_tv_iterations,
        cfg.p2c2_iterations,
        cfg.p2c2_rounds,
    );
    let psnr = table(&rows, Metric::Psnr);
    md += &sections(&[
        ("PSNR (dB)", psnr.clone(), 2),
        ("SSIM", table(&rows, Metric::Ssim), 4),
        ("Reconstruction time (s)", table(&rows, Metric::Seconds), 2),
    ]);
    md += "Plot `psnr.png`: PSNR against the gain, one line per method in the table's row order (darkest first, \
           dashed lines alternate). Montage `montage.png`: the middle frame of the first scene, one row per \
           gain: the truth, then one column per method.\n";
    save_plot(ctx.dir, "psnr.png", &psnr, false, label_number)?;
    let s = first_scene(ctx);
    let grid: Vec<Vec<Option<String>>> = cfg
        .gains
        .iter()
        .map(|&gain| {
            std::iter::once(Some(truth_key(gain)))
                .chain(
                    cfg.methods
                        .iter()
                        .map(|&method| Some(MethodsCell { method, gain }.key(s))),
                )
                .collect()
        })
        .collect();
    save_montage(ctx.dir, &grid)?;
    finish(ctx, &md, &psnr, 2, &["psnr.png", "montage.png"])
}
