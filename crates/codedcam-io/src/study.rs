//! The paper's studies in a study folder: the configuration (`config.toml`), the long-format results
//! (`results.csv`, appended cell by cell so an interrupted run resumes), `results.md`, PNG plots and montages,
//! the middle frames the montages are made of (`frames/`) and the dictionaries a study trains for itself
//! (`dicts/`, so a resumed run does not train them again). The `codedcam study` command and the Python
//! function `codedcam.study` are thin layers over [`run`].
//!
//! The studies, their cells and the resumable runner are the library's ([`codedcam::experiment`],
//! [`codedcam::experiment::runner`]); this module holds what needs files, TOML and CSV, which the library is
//! kept free of.
//!
//! A folder is a study folder when it holds the [`MARKER`] file. A study writes only into a new folder, an
//! empty one, or a study folder; a study folder holding an unfinished run of the same configuration is
//! resumed, and one holding the results of another configuration is refused.
//!
//! ```
//! use codedcam_io::study::{self, Request};
//! let dir = tempfile::tempdir().unwrap();
//! let out = dir.path().join("bump");
//! let mut config = study::configure(&Request { name: "bump-length", quick: true, ..Request::default() }).unwrap();
//! config.scenes.builtin = 1; // one scene of 64 x 64 keeps the example short
//! config.bump_length.as_mut().unwrap().sigmas = vec![0.0];
//! let r = study::run(&config, None, &out, "output", &|_| {}).unwrap();
//! assert_eq!(r.columns, ["scene", "bump", "sigma", "psnr", "ssim", "rmse", "seconds"]);
//! assert_eq!(r.rows.len(), 4); // bumps 1, 2, 4, 6
//! assert!(out.join("results.csv").is_file() && out.join(study::MARKER).is_file());
//! ```

use codedcam::dict::Dictionary;
use codedcam::experiment::{
    self,
    bump_length::BumpLengthConfig,
    dictionary::DictionaryConfig,
    methods::MethodsConfig,
    noise::NoiseConfig,
    patch_size::PatchSizeConfig,
    runner::{self, CellError, Event, Study},
    sampling::SamplingConfig,
    CellProgress, Metric, StudyScene, Table,
};
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::collections::HashSet;
use std::fmt::Display;
use std::path::{Path, PathBuf};

/// The studies, in the order of the paper's figures they reproduce.
pub const STUDIES: [&str; 6] = [
    "bump-length",
    "sampling",
    "methods",
    "noise",
    "dictionary",
    "patch-size",
];

/// The most built-in scenes a study runs on.
pub const MAX_BUILTIN: usize = 1000;
/// The largest side of the built-in scenes, pixels.
pub const MAX_SIZE: usize = 4096;

/// An error of a study: a message that names the file, option or cell concerned, and the error it comes from
/// as its [`source`](std::error::Error::source) (a [`crate::Error`] for a file, a [`codedcam::Error`] or a
/// cell's [`CellError`] for the computation), so that callers can match on the structured cause. As with
/// [`crate::Error`], the message already quotes the cause's text.
///
/// ```
/// let e = codedcam_io::study::configure(&codedcam_io::study::Request { name: "fancy", ..Default::default() })
///     .unwrap_err();
/// assert!(e.to_string().starts_with("unknown study 'fancy'"));
/// assert!(!e.is_io());
/// ```
#[derive(Debug)]
pub struct StudyError {
    message: String,
    io: bool,
    source: Option<Box<dyn std::error::Error + Send + Sync + 'static>>,
}

impl StudyError {
    fn new(message: impl Into<String>) -> Self {
        StudyError {
            message: message.into(),
            io: false,
            source: None,
        }
    }

    /// Whether the error is the operating system's (a file that cannot be read or written) rather than a bad
    /// request or input.
    ///
    /// ```
    /// let e = codedcam_io::study::check_ownership(std::path::Path::new("/proc/self/status"), "-o").unwrap_err();
    /// assert!(!e.is_io() && e.to_string().contains("a file of that name exists"));
    /// ```
    pub fn is_io(&self) -> bool {
        self.io
    }

    /// An error with `message` (which quotes `cause`) whose source is `cause`; `io` marks a file-system failure.
    fn caused_by(
        io: bool,
        message: String,
        cause: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        StudyError {
            io,
            message,
            source: Some(Box::new(cause)),
        }
    }

    /// This error with `what` in front of its message (the cause stays the source).
    fn within(mut self, what: impl Display) -> Self {
        self.message = format!("{what}: {}", self.message);
        self
    }
}

impl Display for StudyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for StudyError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.source
            .as_deref()
            .map(|e| e as &(dyn std::error::Error + 'static))
    }
}

impl From<crate::Error> for StudyError {
    fn from(e: crate::Error) -> Self {
        StudyError::caused_by(e.kind() == crate::ErrorKind::Io, e.to_string(), e)
    }
}

impl From<codedcam::Error> for StudyError {
    fn from(e: codedcam::Error) -> Self {
        StudyError::caused_by(false, e.to_string(), e)
    }
}

impl From<CellError> for StudyError {
    fn from(e: CellError) -> Self {
        StudyError::caused_by(false, e.to_string(), e)
    }
}

/// The result type of this module.
pub type Result<T, E = StudyError> = std::result::Result<T, E>;

/// `context: error` messages, as `anyhow` writes them.
trait Context<T> {
    fn context(self, what: impl Display) -> Result<T>;
    fn with_context<D: Display>(self, what: impl FnOnce() -> D) -> Result<T>;
}

impl<T, E: Into<StudyError>> Context<T> for std::result::Result<T, E> {
    fn context(self, what: impl Display) -> Result<T> {
        self.map_err(|e| e.into().within(what))
    }
    fn with_context<D: Display>(self, what: impl FnOnce() -> D) -> Result<T> {
        self.map_err(|e| e.into().within(what()))
    }
}

impl<T> Context<T> for Option<T> {
    fn context(self, what: impl Display) -> Result<T> {
        self.ok_or_else(|| StudyError::new(what.to_string()))
    }
    fn with_context<D: Display>(self, what: impl FnOnce() -> D) -> Result<T> {
        self.ok_or_else(|| StudyError::new(what().to_string()))
    }
}

macro_rules! bail {
    ($($t:tt)*) => { return Err(StudyError::new(format!($($t)*))) };
}

fn io_error(path: &Path, what: &str, e: std::io::Error) -> StudyError {
    crate::Error::io(path, what, e).into()
}

/// Where the scenes come from.
///
/// ```
/// let s = codedcam_io::study::Scenes { videos: vec![], builtin: 2, size: 64 };
/// assert!(s.videos.is_empty());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenes {
    /// Video files (or `scene:` specs); when empty, `builtin` built-in scenes are used.
    pub videos: Vec<String>,
    /// Number of built-in scenes (seeds 100, 101, ...), 1 to [`MAX_BUILTIN`].
    pub builtin: usize,
    /// Side of the built-in scenes, pixels (8 to [`MAX_SIZE`]).
    pub size: usize,
}

/// The whole configuration of a run, as written to `config.toml`: the scenes and the study's own section.
///
/// ```
/// let c = codedcam_io::study::StudyConfig::default_for("noise", true).unwrap();
/// assert!(c.noise.is_some() && c.bump_length.is_none());
/// let text = c.to_toml().unwrap();
/// assert_eq!(codedcam_io::study::StudyConfig::from_toml(&text).unwrap(), c);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyConfig {
    /// The study's name, one of [`STUDIES`].
    pub study: String,
    /// Whether this is the reduced (`--quick`) version.
    pub quick: bool,
    /// The scenes.
    pub scenes: Scenes,
    /// `[bump_length]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bump_length: Option<BumpLengthConfig>,
    /// `[sampling]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampling: Option<SamplingConfig>,
    /// `[methods]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub methods: Option<MethodsConfig>,
    /// `[noise]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseConfig>,
    /// `[dictionary]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dictionary: Option<DictionaryConfig>,
    /// `[patch_size]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patch_size: Option<PatchSizeConfig>,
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

impl StudyConfig {
    /// The default configuration of a study, full or quick.
    ///
    /// ```
    /// let c = codedcam_io::study::StudyConfig::default_for("bump-length", true).unwrap();
    /// assert_eq!((c.scenes.builtin, c.scenes.size), (2, 64));
    /// assert!(codedcam_io::study::StudyConfig::default_for("fancy", false).is_err());
    /// ```
    pub fn default_for(name: &str, quick: bool) -> Result<Self> {
        let (builtin, size) = match (quick, name) {
            (false, _) => (3, 128),
            (true, "bump-length" | "sampling") => (2, 64),
            (true, _) => (1, 40),
        };
        let mut f = StudyConfig {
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
            _ => check_name(name)?,
        }
        Ok(f)
    }

    /// Parses a configuration (the text of a `config.toml`).
    ///
    /// ```
    /// assert!(codedcam_io::study::StudyConfig::from_toml("study = \"noise\"\nquick = tru\n").is_err());
    /// ```
    pub fn from_toml(text: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| StudyError::new(e.to_string()))
    }

    /// The configuration as `config.toml` holds it (the type's example).
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self)
            .map_err(|e| StudyError::new(format!("encoding the configuration: {e}")))
    }

    /// Reads a configuration as `--config` does and checks it without running anything or loading the scenes
    /// it names: the TOML, the study's section and its parameters, and that the `config.toml` a run writes
    /// from it reads back equal (resuming compares the two). The fuzz target of the configuration reader
    /// calls it.
    ///
    /// ```
    /// use codedcam_io::study::StudyConfig;
    /// let text = StudyConfig::default_for("noise", true).unwrap().to_toml().unwrap();
    /// assert!(StudyConfig::check_text(&text).is_ok());
    /// assert!(StudyConfig::check_text("study = \"noise\"\nquick = true\n").is_err());
    /// ```
    pub fn check_text(text: &str) -> Result<Self> {
        let f = StudyConfig::from_toml(text)?;
        f.section()?.validate()?;
        let written = f.to_toml()?;
        let back = StudyConfig::from_toml(&written)
            .with_context(|| format!("config.toml as written does not read back:\n{written}"))?;
        if back != f {
            bail!("config.toml as written reads back different:\n{written}");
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

/// Checks a study's name: one of [`STUDIES`].
///
/// ```
/// assert!(codedcam_io::study::check_name("noise").is_ok());
/// assert!(codedcam_io::study::check_name("fancy").unwrap_err().to_string().contains("expected one of"));
/// ```
pub fn check_name(name: &str) -> Result<()> {
    if STUDIES.contains(&name) {
        return Ok(());
    }
    bail!(
        "unknown study '{name}'; expected one of {}",
        STUDIES.join(", ")
    )
}

/// What a user asks for: the study, its quick version or a configuration file, the videos (replacing the
/// configuration's list when not empty) and the variable of the videos in `.mat` files.
///
/// ```
/// let r = codedcam_io::study::Request { name: "noise", quick: true, ..Default::default() };
/// assert!(r.config.is_none() && r.videos.is_empty());
/// ```
#[derive(Debug, Clone, Copy, Default)]
pub struct Request<'a> {
    /// The study, one of [`STUDIES`].
    pub name: &'a str,
    /// The reduced version (ignored with `config`).
    pub quick: bool,
    /// A configuration file (e.g. a previous run's `config.toml`).
    pub config: Option<&'a Path>,
    /// Videos (files or `scene:` specs).
    pub videos: &'a [String],
    /// Variable name of the videos inside `.mat` files.
    pub var: Option<&'a str>,
}

/// The configuration of a request: its file's, or the study's default; the request's videos replace its list.
/// Errors name the file (`--config FILE` in the messages) and the study.
///
/// ```
/// use codedcam_io::study::{configure, Request};
/// let videos = vec!["scene:mix:9x32x32".to_string()];
/// let c = configure(&Request { name: "bump-length", quick: true, videos: &videos, ..Default::default() }).unwrap();
/// assert_eq!(c.scenes.videos, videos);
/// ```
pub fn configure(r: &Request<'_>) -> Result<StudyConfig> {
    check_name(r.name)?;
    let mut file = match r.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| io_error(path, "cannot read", e))
                .with_context(|| format!("reading --config {}", path.display()))?;
            let f = StudyConfig::from_toml(&text).with_context(|| {
                format!(
                    "--config {}: not a valid study configuration",
                    path.display()
                )
            })?;
            if f.study != r.name {
                bail!(
                    "--config {} is for study '{}', not '{}'",
                    path.display(),
                    f.study,
                    r.name
                );
            }
            f
        }
        None => StudyConfig::default_for(r.name, r.quick)?,
    };
    if !r.videos.is_empty() {
        file.scenes.videos = r.videos.to_vec();
    }
    Ok(file)
}

/// The built-in learned dictionary for `T`.
fn builtin(frames: usize) -> Result<Dictionary> {
    crate::builtin::shipped(frames).with_context(|| {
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

    fn run(&self, ctx: &Ctx<'_>) -> Result<Results> {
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

/// What a study reports while it runs, for a progress display.
///
/// ```
/// let p = codedcam_io::study::Progress::TrainingDone;
/// assert!(matches!(p, codedcam_io::study::Progress::TrainingDone));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress<'a> {
    /// A study folder holding `done` rows of this configuration is resumed; `todo` cells are left.
    Resuming {
        /// The folder.
        dir: &'a Path,
        /// Rows kept.
        done: usize,
        /// Cells to run.
        todo: usize,
    },
    /// The cells run ([`Event`]).
    Cells(Event<'a>),
    /// The cells are done.
    CellsDone,
    /// A dictionary the study trains for itself (named like its file in `dicts/`), with its K-SVD iterations
    /// done when known.
    Training {
        /// The dictionary's name.
        name: &'a str,
        /// K-SVD iterations done of all.
        progress: Option<CellProgress>,
    },
    /// The dictionary is trained.
    TrainingDone,
}

/// A field of a row: the CSV column's type (a whole number, a number, or text, whichever every value of the
/// column is).
///
/// ```
/// use codedcam_io::study::Value;
/// assert_eq!(Value::Int(2).as_f64(), Some(2.0));
/// assert_eq!(Value::Text("mix-100".into()).as_f64(), None);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A whole number.
    Int(i64),
    /// A number.
    Float(f64),
    /// Text.
    Text(String),
}

impl Value {
    /// The number, if the value is one.
    ///
    /// ```
    /// assert_eq!(codedcam_io::study::Value::Float(0.5).as_f64(), Some(0.5));
    /// ```
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Int(i) => Some(*i as f64),
            Value::Float(f) => Some(*f),
            Value::Text(_) => None,
        }
    }
}

/// What a run gives: the rows of `results.csv` (every row of the configuration, those of an earlier
/// interrupted run first), its first table as Markdown and the files written.
///
/// ```
/// let r = codedcam_io::study::Results { columns: vec!["scene".into()], rows: vec![], summary: String::new(),
///     files: vec![] };
/// assert!(r.rows.is_empty());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Results {
    /// The CSV header.
    pub columns: Vec<String>,
    /// The rows, one value per column.
    pub rows: Vec<Vec<Value>>,
    /// The study's first table, as Markdown (what `codedcam study` prints).
    pub summary: String,
    /// The files written: `results.csv`, `results.md`, then the plots and montages.
    pub files: Vec<PathBuf>,
}

/// What every study's runner gets.
struct Ctx<'a> {
    dir: &'a Path,
    scenes: &'a [StudyScene],
    resume: bool,
    events: &'a (dyn Fn(Progress<'_>) + Sync),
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

/// Runs a request in the study folder `dir` (see [`configure`] and [`run`]): the name is checked first, then
/// the folder (before the configuration is read), then everything else.
///
/// ```
/// use codedcam_io::study::{request, Request};
/// let dir = tempfile::tempdir().unwrap();
/// std::fs::write(dir.path().join("notes.txt"), "mine").unwrap();
/// let e = request(&Request { name: "noise", quick: true, ..Default::default() }, dir.path(), "-o", &|_| {});
/// assert!(e.unwrap_err().to_string().contains("not a study folder"));
/// ```
pub fn request(
    r: &Request<'_>,
    dir: &Path,
    dir_label: &str,
    events: &(dyn Fn(Progress<'_>) + Sync),
) -> Result<Results> {
    check_name(r.name)?;
    check_ownership(dir, dir_label)?;
    let config = configure(r)?;
    run(&config, r.var, dir, dir_label, events)
}

/// Runs a configuration in the study folder `dir` (created when missing; resumed when it holds an unfinished
/// run of the same configuration); `dir_label` names the folder's option in errors (`-o`, `output`). The
/// scenes are loaded and everything is checked before the folder is touched. `events` gets the progress.
/// See the module's example.
pub fn run(
    config: &StudyConfig,
    var: Option<&str>,
    dir: &Path,
    dir_label: &str,
    events: &(dyn Fn(Progress<'_>) + Sync),
) -> Result<Results> {
    check_ownership(dir, dir_label)?;
    let section = config.section()?;
    let (frames, patch) = section.needs();
    let scenes = load_scenes(&config.scenes, frames, var)?;
    // Validate everything before touching the output folder.
    section.validate()?;
    for (i, s) in scenes.iter().enumerate() {
        let which = match config.scenes.videos.get(i) {
            Some(v) => format!("VIDEO {v}"),
            None => format!("built-in scene {}", s.name),
        };
        experiment::first_frames(s, frames, patch)
            .with_context(|| format!("checking the videos: {which}"))?;
    }
    let resume = prepare_dir(dir, dir_label, config)?;
    section.run(&Ctx {
        dir,
        scenes: &scenes,
        resume,
        events,
    })
}

/// The scenes of a configuration: its videos (named by their file or folder, made unique), or its built-in
/// scenes (after checking they fit the memory budget, [`crate::limits::memory_budget`]).
///
/// ```
/// let s = codedcam_io::study::Scenes { videos: vec!["scene:zoom:9x16x16".into()], builtin: 1, size: 64 };
/// let scenes = codedcam_io::study::load_scenes(&s, 9, None).unwrap();
/// assert_eq!(scenes[0].video.dim(), (9, 16, 16));
/// ```
pub fn load_scenes(s: &Scenes, frames: usize, var: Option<&str>) -> Result<Vec<StudyScene>> {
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
        let bytes = [s.builtin + 4, frames, s.size, s.size]
            .iter()
            .fold(4u128, |acc, &d| acc.saturating_mul(d as u128));
        if let Some(b) = crate::limits::memory_budget()
            && bytes > b as u128
        {
            bail!(
                "{} built-in scenes of {frames} x {} x {} ([scenes] builtin / size) needs about {} of \
                 memory, more than the memory budget of {}",
                s.builtin,
                s.size,
                s.size,
                crate::limits::fmt_bytes(bytes),
                crate::limits::fmt_bytes(b as u128)
            );
        }
        return experiment::builtin_scenes(s.builtin, frames, s.size)
            .context("the built-in scenes ([scenes] builtin / size)");
    }
    s.videos
        .iter()
        .map(|v| {
            let video =
                crate::inputs::load_video_spec(v, var).context("reading the video (VIDEO)")?;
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

/// The marker file that makes a folder a study folder: a study writes into (and replaces files in) a folder
/// only when it created the folder, found it empty, or finds this marker in it.
pub const MARKER: &str = ".codedcam-study";

const MARKER_TEXT: &str = "This folder is the output of `codedcam study`. The study writes, replaces and removes \
    its own files here (config.toml, results.csv, results.md, *.png, run.json, report.html, frames/, \
    dicts/learned-*.npy) when it is run again with this folder as -o DIR. Remove this file to keep codedcam from touching the folder.\n";

/// Checks that `dir` is a study folder or may become one: missing, empty, or holding [`MARKER`]. A non-empty
/// folder without the marker is refused (nothing in it is touched); `label` names the folder's option in the
/// message.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// assert!(codedcam_io::study::check_ownership(dir.path(), "-o").is_ok());
/// std::fs::write(dir.path().join("a.txt"), "").unwrap();
/// assert!(codedcam_io::study::check_ownership(dir.path(), "-o").is_err());
/// std::fs::write(dir.path().join(codedcam_io::study::MARKER), "").unwrap();
/// assert!(codedcam_io::study::check_ownership(dir.path(), "-o").is_ok());
/// ```
pub fn check_ownership(dir: &Path, label: &str) -> Result<()> {
    if !dir.exists() {
        return Ok(());
    }
    if !dir.is_dir() {
        bail!(
            "{label} {}: a file of that name exists; the output of a study is a folder",
            dir.display()
        );
    }
    if dir.join(MARKER).is_file() {
        return Ok(());
    }
    let listing = |e| io_error(dir, "cannot list", e);
    let mut entries = std::fs::read_dir(dir)
        .map_err(listing)
        .with_context(|| format!("listing {label} {}", dir.display()))?;
    if let Some(first) = entries.next() {
        let first = first
            .map_err(listing)
            .with_context(|| format!("listing {label} {}", dir.display()))?;
        bail!(
            "{label} {}: the folder is not empty (it holds '{}') and is not a study folder (it has no {MARKER} \
             marker); a study writes only into a new folder, an empty one, or one of its own. Choose another \
             {label} DIR; nothing was changed. (A study folder written by an older codedcam can be adopted with \
             `touch {}`.)",
            dir.display(),
            first.file_name().to_string_lossy(),
            dir.join(MARKER).display()
        );
    }
    Ok(())
}

/// Writes a text file atomically.
fn write_text(path: &Path, text: &str) -> Result<()> {
    crate::atomic::write_file(path, |w| {
        w.write_all(text.as_bytes())
            .map_err(|e| crate::Error::io(path, "cannot write", e))
    })
    .with_context(|| format!("writing {}", path.display()))
}

/// Checks `dir` and writes its marker and `config.toml`; returns true when a run of the same configuration is
/// resumed. A run that is not resumed starts without the dictionaries of an earlier configuration (only the
/// `dicts/learned-*.npy` files a study writes are removed; nothing else in the folder is).
fn prepare_dir(dir: &Path, label: &str, file: &StudyConfig) -> Result<bool> {
    check_ownership(dir, label)?;
    let cfg_path = dir.join("config.toml");
    let csv_path = dir.join("results.csv");
    let mut resume = false;
    if cfg_path.exists() {
        let text = std::fs::read_to_string(&cfg_path)
            .map_err(|e| io_error(&cfg_path, "cannot read", e))
            .with_context(|| format!("reading {}", cfg_path.display()))?;
        let same = toml::from_str::<StudyConfig>(&text).ok().as_ref() == Some(file);
        if same {
            resume = true;
        } else if csv_path.exists() {
            bail!(
                "{} holds results of another configuration ({}); choose another {label} DIR or remove it",
                dir.display(),
                cfg_path.display()
            );
        }
    } else if csv_path.exists() {
        bail!(
            "{} has a results.csv but no config.toml; choose another {label} DIR or remove it",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir.join("frames"))
        .map_err(|e| io_error(dir, "cannot create", e))
        .with_context(|| format!("creating {} ({label})", dir.display()))?;
    let marker = dir.join(MARKER);
    if !marker.is_file() {
        write_text(&marker, MARKER_TEXT)?;
    }
    let dicts = dir.join("dicts");
    if !resume && dicts.is_dir() {
        let listing = |e| io_error(&dicts, "cannot list", e);
        for entry in std::fs::read_dir(&dicts)
            .map_err(listing)
            .with_context(|| format!("listing {}", dicts.display()))?
        {
            let entry = entry
                .map_err(listing)
                .with_context(|| format!("listing {}", dicts.display()))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let own = name.starts_with("learned-") && name.ends_with(".npy");
            if own && entry.file_type().map(|t| t.is_file()).unwrap_or(false) {
                std::fs::remove_file(entry.path())
                    .map_err(|e| io_error(&entry.path(), "cannot remove", e))
                    .with_context(|| format!("removing {}", entry.path().display()))?;
            }
        }
    }
    write_text(&cfg_path, &file.to_toml()?)?;
    Ok(resume)
}

fn csv_error(path: &Path, e: csv::Error) -> StudyError {
    StudyError::caused_by(e.is_io_error(), format!("{}: {e}", path.display()), e)
}

/// Reads the rows already in `results.csv`, keeping those before the first unreadable record (an interrupted
/// write), and rewrites the file with just them when it held more (or lacked its final newline).
fn read_rows<R: Serialize + DeserializeOwned>(path: &Path) -> Result<Vec<R>> {
    if !path.exists() {
        return Ok(vec![]);
    }
    let mut rd = csv::Reader::from_path(path)
        .map_err(|e| csv_error(path, e))
        .with_context(|| format!("reading {}", path.display()))?;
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
        write_text(path, &csv_text(path, &rows)?)?;
    }
    Ok(rows)
}

/// The rows as CSV, with the header.
fn csv_text<R: Serialize>(path: &Path, rows: &[R]) -> Result<String> {
    let mut w = csv::Writer::from_writer(vec![]);
    for r in rows {
        w.serialize(r).map_err(|e| csv_error(path, e))?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| StudyError::new(format!("encoding CSV: {e}")))?;
    String::from_utf8(bytes).map_err(|_| StudyError::new("encoding CSV: not UTF-8"))
}

/// The rows as [`Value`]s: the CSV's records, each column typed by what all its values parse as.
fn values<R: Serialize>(path: &Path, rows: &[R]) -> Result<(Vec<String>, Vec<Vec<Value>>)> {
    let text = csv_text(path, rows)?;
    let mut rd = csv::Reader::from_reader(text.as_bytes());
    let columns: Vec<String> = rd
        .headers()
        .map_err(|e| csv_error(path, e))?
        .iter()
        .map(String::from)
        .collect();
    let records: Vec<csv::StringRecord> = rd
        .records()
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| csv_error(path, e))?;
    let all = |c: usize, f: &dyn Fn(&str) -> bool| records.iter().all(|r| r.get(c).is_some_and(f));
    let kinds: Vec<u8> = (0..columns.len())
        .map(|c| {
            if all(c, &|s| s.parse::<i64>().is_ok()) {
                0
            } else if all(c, &|s| s.parse::<f64>().is_ok()) {
                1
            } else {
                2
            }
        })
        .collect();
    let rows = records
        .iter()
        .map(|r| {
            r.iter()
                .zip(&kinds)
                .map(|(s, k)| match k {
                    0 => Value::Int(s.parse().expect("checked")),
                    1 => Value::Float(s.parse().expect("checked")),
                    _ => Value::Text(s.to_string()),
                })
                .collect()
        })
        .collect();
    Ok((columns, rows))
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
        .map_err(|e| io_error(path, "cannot open", e))
        .with_context(|| format!("opening {}", path.display()))?;
    let mut w = csv::WriterBuilder::new().has_headers(new).from_writer(f);
    w.serialize(row)
        .map_err(|e| csv_error(path, e))
        .with_context(|| format!("writing {}", path.display()))?;
    w.flush()
        .map_err(|e| io_error(path, "cannot write", e))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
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
    crate::save_npy(frame_path(dir, key), &f)?;
    Ok(())
}

fn load_frame(dir: &Path, key: &str) -> Option<ndarray::Array2<f32>> {
    let v = crate::load_video(frame_path(dir, key), None).ok()?;
    Some(v.index_axis(ndarray::Axis(0), 0).to_owned())
}

/// The key of the ground truth's middle frame of the first `frames` sub-frames.
fn truth_key(frames: usize) -> String {
    format!("truth-T{frames}")
}

/// Runs the cells not yet in `results.csv`, appending each row as it completes; returns all rows. The middle
/// frames of the first scene's reconstructions and of its truth at each of `truths` (sub-frame counts) are
/// kept for the montages.
fn run_cells<S>(ctx: &Ctx<'_>, truths: &[usize], study: &S) -> Result<Vec<S::Row>>
where
    S: Study,
    S::Row: Serialize + DeserializeOwned,
{
    let (dir, scenes) = (ctx.dir, ctx.scenes);
    let csv_path = dir.join("results.csv");
    let done: Vec<S::Row> = if ctx.resume {
        read_rows(&csv_path)?
    } else {
        vec![]
    };
    if !ctx.resume && csv_path.exists() {
        std::fs::remove_file(&csv_path)
            .map_err(|e| io_error(&csv_path, "cannot remove", e))
            .with_context(|| format!("removing {}", csv_path.display()))?;
    }
    let resume = ctx.resume;
    let events = ctx.events;
    let rows = runner::run_cells(
        study,
        scenes,
        done,
        |new| -> Result<()> {
            if new.scene == 0 {
                save_frame(dir, new.key, new.estimate)?;
            }
            append_row(&csv_path, new.row)
        },
        &|e| {
            if let Event::Planned { done, todo } = e
                && resume
                && done > 0
            {
                events(Progress::Resuming { dir, done, todo });
            }
            events(Progress::Cells(e));
        },
    )?;
    events(Progress::CellsDone);
    if let Some(s) = scenes.first() {
        for &t in truths {
            save_frame(dir, &truth_key(t), &experiment::first_frames(s, t, 1)?)?;
        }
    }
    Ok(rows)
}

/// A dictionary the study makes for itself: `dicts/NAME.npy` when an earlier (interrupted) run of the same
/// configuration left it, else `make`'s, saved there.
fn own_dictionary(
    ctx: &Ctx<'_>,
    name: &str,
    make: impl FnOnce(&mut dyn FnMut(CellProgress)) -> codedcam::Result<Dictionary>,
) -> Result<Dictionary> {
    let path = ctx.dir.join("dicts").join(format!("{name}.npy"));
    if ctx.resume && path.is_file() {
        return crate::inputs::load_dictionary(&path)
            .context("reading the dictionary (the study's dictionary cache)");
    }
    (ctx.events)(Progress::Training {
        name,
        progress: None,
    });
    let d = make(&mut |p: CellProgress| {
        (ctx.events)(Progress::Training {
            name,
            progress: Some(p),
        })
    })
    .with_context(|| format!("making the dictionary {name}"))?;
    (ctx.events)(Progress::TrainingDone);
    let dicts = ctx.dir.join("dicts");
    std::fs::create_dir_all(&dicts)
        .map_err(|e| io_error(&dicts, "cannot create", e))
        .with_context(|| format!("creating {}", dicts.display()))?;
    crate::inputs::save_dictionary(&path, &d)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(d)
}

fn save_png(dir: &Path, name: &str, img: &ndarray::Array2<f32>) -> Result<()> {
    crate::save_png(dir.join(name), img.view(), crate::BitDepth::Eight)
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

/// Writes `results.md`; the rows, the first table and the files written.
fn finish<R: Serialize>(
    ctx: &Ctx<'_>,
    md: &str,
    first: &Table,
    decimals: usize,
    written: &[&str],
    rows: &[R],
) -> Result<Results> {
    write_text(&ctx.dir.join("results.md"), md)?;
    let csv_path = ctx.dir.join("results.csv");
    let (columns, rows) = values(&csv_path, rows)?;
    Ok(Results {
        columns,
        rows,
        summary: first.to_markdown(decimals),
        files: ["results.csv", "results.md"]
            .iter()
            .chain(written)
            .map(|f| ctx.dir.join(f))
            .collect(),
    })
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

fn run_bump_length(ctx: &Ctx<'_>, cfg: &BumpLengthConfig) -> Result<Results> {
    use experiment::bump_length::{table, BumpLengthCell, BumpLengthRow};
    let dict = builtin(cfg.frames)?;
    let rows: Vec<BumpLengthRow> = run_cells(
        ctx,
        &[],
        &runner::BumpLength {
            config: cfg,
            dictionary: &dict,
        },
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
    finish(ctx, &md, &t, 2, &["psnr.png", "montage.png"], &rows)
}

fn run_sampling(ctx: &Ctx<'_>, cfg: &SamplingConfig) -> Result<Results> {
    use experiment::sampling::{dictionaries, table, SamplingCell, SamplingRow};
    let learned = builtin(cfg.frames)?;
    let dicts = dictionaries(cfg, &learned).context("building the dictionaries")?;
    let rows: Vec<SamplingRow> = run_cells(
        ctx,
        &[cfg.frames],
        &runner::Sampling {
            config: cfg,
            dictionaries: &dicts,
        },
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
    finish(
        ctx,
        &md,
        &table(&rows, Metric::Rmse),
        4,
        &["montage.png"],
        &rows,
    )
}

fn run_dictionary(ctx: &Ctx<'_>, cfg: &DictionaryConfig) -> Result<Results> {
    use experiment::dictionary::{build, table, DictionaryCell, DictionaryRow};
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
        &runner::DictionaryStudy {
            config: cfg,
            dictionaries: &dicts,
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
    finish(ctx, &md, &psnr, 2, &["psnr.png", "montage.png"], &rows)
}

fn run_patch_size(ctx: &Ctx<'_>, cfg: &PatchSizeConfig) -> Result<Results> {
    use experiment::patch_size::{table, PatchSizeRow};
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
        &runner::PatchSize {
            config: cfg,
            dictionaries: &dicts,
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
        &rows,
    )
}

fn run_noise(ctx: &Ctx<'_>, cfg: &NoiseConfig) -> Result<Results> {
    use experiment::noise::{table, NoiseCell, NoiseRow};
    let dict = builtin(cfg.frames)?;
    let rows: Vec<NoiseRow> = run_cells(
        ctx,
        &[cfg.frames],
        &runner::Noise {
            config: cfg,
            dictionary: &dict,
        },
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
        &rows,
    )
}

fn run_methods(ctx: &Ctx<'_>, cfg: &MethodsConfig) -> Result<Results> {
    use experiment::methods::{table, Method, MethodsCell, MethodsRow};
    let mut dicts = vec![];
    let mut sources = vec![];
    if cfg.methods.contains(&Method::Omp) {
        for &t in &cfg.gains {
            let (d, what) = match crate::builtin::shipped(t) {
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
    let rows: Vec<MethodsRow> = run_cells(
        ctx,
        &cfg.gains,
        &runner::Methods {
            config: cfg,
            dictionaries: &dicts,
        },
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
    finish(ctx, &md, &psnr, 2, &["psnr.png", "montage.png"], &rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small bump-length run: one 16 x 16 scene, 3 bumps x 2 σ.
    fn small() -> StudyConfig {
        let mut c = StudyConfig::default_for("bump-length", true).unwrap();
        c.scenes.builtin = 1;
        c.scenes.size = 16;
        let b = c.bump_length.as_mut().unwrap();
        b.bumps = vec![1, 2, 4];
        b.sigmas = vec![0.0, 20.0];
        c
    }

    /// The rows without the time column (which differs from run to run).
    fn untimed(r: &Results) -> Vec<Vec<Value>> {
        let t = r.columns.iter().position(|c| c == "seconds").unwrap();
        r.rows
            .iter()
            .map(|row| {
                let mut row = row.clone();
                row.remove(t);
                row
            })
            .collect()
    }

    /// A failure keeps its cause as the source, with its structured fields, below the study's context.
    #[test]
    fn errors_keep_their_cause_as_the_source() {
        use std::error::Error as _;
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("nowhere.toml");
        let r = Request {
            name: "bump-length",
            config: Some(&missing),
            ..Default::default()
        };
        let e = configure(&r).unwrap_err();
        assert!(e.is_io());
        assert!(e.to_string().starts_with("reading --config "), "{e}");
        let file = e.source().unwrap().downcast_ref::<crate::Error>().unwrap();
        assert_eq!(file.kind(), crate::ErrorKind::Io);
        assert_eq!(file.path(), missing.as_path());
        let os = file
            .source()
            .unwrap()
            .downcast_ref::<std::io::Error>()
            .unwrap();
        assert_eq!(os.kind(), std::io::ErrorKind::NotFound);
        // A library error: the bump-length study on a scene of 5 frames, fewer than its T.
        let videos = vec!["scene:mix:5x32x32".to_string()];
        let mut c = small();
        c.scenes.videos = videos;
        c.scenes.builtin = 0;
        let e = run(&c, None, &dir.path().join("s"), "-o", &|_| {}).unwrap_err();
        assert!(!e.is_io());
        let mut chain = e.source();
        let mut library = false;
        while let Some(c) = chain {
            library |= c.downcast_ref::<codedcam::Error>().is_some();
            chain = c.source();
        }
        assert!(library, "no codedcam::Error in the chain of: {e}");
    }

    #[test]
    fn a_resumed_folder_gives_the_rows_of_an_uninterrupted_run() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        let whole = run(&small(), None, &a, "-o", &|_| {}).unwrap();
        assert_eq!(whole.rows.len(), 6);
        // b: the same run interrupted after 2 rows, in the middle of writing the third.
        run(&small(), None, &b, "-o", &|_| {}).unwrap();
        let csv = std::fs::read_to_string(b.join("results.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        std::fs::write(
            b.join("results.csv"),
            format!(
                "{}\n{}\n{}\n{}",
                lines[0],
                lines[1],
                lines[2],
                &lines[3][..4]
            ),
        )
        .unwrap();
        let seen = std::sync::Mutex::new(vec![]);
        let resumed = run(&small(), None, &b, "-o", &|p| {
            if let Progress::Resuming { done, todo, .. } = p {
                seen.lock().unwrap().push((done, todo));
            }
        })
        .unwrap();
        assert_eq!(*seen.lock().unwrap(), vec![(2, 4)]);
        assert_eq!(untimed(&resumed), untimed(&whole));
        // The file holds the same rows, the first two as they were (with their own times).
        let again = std::fs::read_to_string(b.join("results.csv")).unwrap();
        assert_eq!(again.lines().count(), 7);
        assert!(again.starts_with(&format!("{}\n{}\n{}\n", lines[0], lines[1], lines[2])));
        for f in [
            "results.md",
            "psnr.png",
            "montage.png",
            "config.toml",
            MARKER,
        ] {
            assert!(b.join(f).is_file(), "{f}");
        }
    }

    #[test]
    fn the_marker_rules_hold() {
        let dir = tempfile::tempdir().unwrap();
        // A foreign folder is refused and left as it was.
        let foreign = dir.path().join("foreign");
        std::fs::create_dir(&foreign).unwrap();
        std::fs::write(foreign.join("notes.txt"), "mine").unwrap();
        let e = run(&small(), None, &foreign, "output", &|_| {}).unwrap_err();
        assert!(e.to_string().contains("not a study folder"), "{e}");
        assert!(e.to_string().starts_with("output "), "{e}");
        assert_eq!(std::fs::read_dir(&foreign).unwrap().count(), 1);
        // A new folder becomes a study folder; another configuration with results there is refused.
        let out = dir.path().join("out");
        run(&small(), None, &out, "-o", &|_| {}).unwrap();
        assert!(out.join(MARKER).is_file());
        let csv = std::fs::read(out.join("results.csv")).unwrap();
        let mut other = small();
        other.bump_length.as_mut().unwrap().sigmas = vec![0.0];
        let e = run(&other, None, &out, "-o", &|_| {}).unwrap_err();
        assert!(e.to_string().contains("another configuration"), "{e}");
        assert_eq!(std::fs::read(out.join("results.csv")).unwrap(), csv);
        // Without the marker the study's own folder is foreign too.
        std::fs::remove_file(out.join(MARKER)).unwrap();
        let e = run(&small(), None, &out, "-o", &|_| {}).unwrap_err();
        assert!(e.to_string().contains("not a study folder"), "{e}");
        // A file in the way is refused.
        let file = dir.path().join("file");
        std::fs::write(&file, "x").unwrap();
        assert!(check_ownership(&file, "-o").is_err());
    }

    #[test]
    fn columns_are_typed_by_all_their_values() {
        #[derive(Serialize)]
        struct R {
            scene: String,
            n: i64,
            x: f64,
        }
        let rows = [
            R {
                scene: "100".into(),
                n: 1,
                x: 2.0,
            },
            R {
                scene: "b".into(),
                n: 2,
                x: 0.5,
            },
        ];
        let (cols, v) = values(Path::new("x.csv"), &rows).unwrap();
        assert_eq!(cols, ["scene", "n", "x"]);
        assert_eq!(
            v[0],
            [Value::Text("100".into()), Value::Int(1), Value::Float(2.0)]
        );
        assert_eq!(v[1][2], Value::Float(0.5));
    }
}
