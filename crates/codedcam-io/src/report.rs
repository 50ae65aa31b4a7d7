//! Run records (`run.json`) and the self-contained HTML report made from them.
//!
//! `demo`, `reconstruct` and `study` write a [`RunRecord`] beside their outputs: the command line, the
//! parameters, the timings, the videos they estimated (with the ground truth and per-frame metrics where one
//! exists) and the other files worth showing (coded images, study tables, plots, the configuration). Every
//! path in a record is relative to the record's folder, so a folder can be moved or archived whole.
//!
//! [`render`] turns records into one HTML page that needs nothing else: each image is inline as a `data:`
//! URI (an animated GIF of truth | estimate | error side by side, so the three stay in step; the files' PNG
//! and GIF images as they are), the per-frame PSNR and SSIM plots are inline SVG, the studies' `results.md`
//! is rendered as HTML (CommonMark with tables; raw HTML in it is shown as text) and `results.csv` as a table.
//! The page has no scripts, fonts, style sheets or links to fetch. Every string from a record or a file is
//! escaped.
//!
//! ```
//! use codedcam_io::report::RunRecord;
//! let dir = tempfile::tempdir().unwrap();
//! let truth = ndarray::Array3::from_shape_fn((4, 16, 16), |(t, y, x)| ((t + y + x) % 7) as f32 / 6.0);
//! let est = truth.mapv(|v| 0.9 * v + 0.05);
//! codedcam_io::save_npy(dir.path().join("truth.npy"), &truth).unwrap();
//! codedcam_io::save_npy(dir.path().join("est.npy"), &est).unwrap();
//! let mut rec = RunRecord::new("demo", ["codedcam", "demo", "--size", "16"]);
//! rec.param("size", 16);
//! rec.timing("OMP", 1.5);
//! let m = codedcam::metric::evaluate(truth.view(), est.view()).unwrap();
//! rec.video("OMP <fast>", "est.npy", Some("truth.npy"), Some(&m), Some(1.5));
//! let record = dir.path().join("run.json");
//! rec.save(&record).unwrap();
//! let html = codedcam_io::report::render(&[record]).unwrap();
//! assert!(html.contains("OMP &lt;fast&gt;") && !html.contains("OMP <fast>"));
//! assert!(html.contains("data:image/gif;base64,"));
//! ```

use crate::error::{decoding, parameter, Error, Result};
use base64::Engine;
use codedcam::metric::EvalReport;
use ndarray::Array3;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};

/// The file name of the record `demo` and `study` write into their folder.
///
/// ```
/// assert_eq!(codedcam_io::report::RECORD, "run.json");
/// ```
pub const RECORD: &str = "run.json";

/// The file name of the report `--report` writes into a demo or study folder.
///
/// ```
/// assert_eq!(codedcam_io::report::REPORT, "report.html");
/// ```
pub const REPORT: &str = "report.html";

/// The version of the record's layout, written as its `codedcam_run` field.
///
/// ```
/// assert_eq!(codedcam_io::report::FORMAT, 1);
/// ```
pub const FORMAT: u32 = 1;

/// The gain of the error panel: it shows `|estimate − truth| × ERROR_GAIN`, so white is an error of 0.25 of
/// the video's range or more.
///
/// ```
/// assert_eq!(codedcam_io::report::ERROR_GAIN, 4.0);
/// ```
pub const ERROR_GAIN: f32 = 4.0;

/// What the page's `<meta name="generator">` says; a file holding it is a report that may be replaced.
const GENERATOR: &str = "codedcam report";

/// One parameter of a run, as text.
///
/// ```
/// let p = codedcam_io::report::Parameter { name: "bump".into(), value: "3".into() };
/// assert_eq!(p.name, "bump");
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    /// The parameter's name (usually its flag without the dashes).
    pub name: String,
    /// Its value, as the command used it.
    pub value: String,
}

/// The wall-clock time of one stage of a run.
///
/// ```
/// let t = codedcam_io::report::Timing { stage: "OMP".into(), seconds: 2.5 };
/// assert_eq!(t.seconds, 2.5);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// What was timed.
    pub stage: String,
    /// Seconds.
    pub seconds: f64,
}

/// The metrics of one frame of an estimate against the ground truth.
///
/// ```
/// let f = codedcam_io::report::FrameScore { frame: 0, psnr: None, ssim: 1.0, rmse: 0.0 };
/// assert!(f.psnr.is_none()); // an exact frame: infinite PSNR
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameScore {
    /// The frame, from 0.
    pub frame: usize,
    /// PSNR in dB (peak 1); `None` (JSON `null`) when the frame is exact (infinite PSNR).
    pub psnr: Option<f64>,
    /// SSIM (Wang et al. 2004).
    pub ssim: f64,
    /// RMSE normalised by the ground truth's range.
    pub rmse: f64,
}

/// A video a run estimated, with its ground truth and metrics where one exists.
///
/// ```
/// let v = codedcam_io::report::VideoEntry {
///     title: "GAP-TV".into(), path: "gap-tv.npy".into(), truth: None, metrics: None, seconds: Some(3.0),
/// };
/// assert!(v.truth.is_none());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VideoEntry {
    /// What the video is (e.g. the method).
    pub title: String,
    /// The estimate, `(T, H, W)`, relative to the record's folder.
    pub path: String,
    /// The ground truth of the same shape, relative to the record's folder.
    pub truth: Option<String>,
    /// The per-frame metrics against the truth.
    pub metrics: Option<Vec<FrameScore>>,
    /// The seconds the estimate took.
    pub seconds: Option<f64>,
}

/// Another file of the run shown in the report: an image (`.png`, `.gif`), a Markdown text (`.md`), a CSV
/// table (`.csv`) or plain text (anything else), relative to the record's folder.
///
/// ```
/// let f = codedcam_io::report::FileEntry { title: "Results".into(), path: "results.md".into() };
/// assert!(f.path.ends_with(".md"));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileEntry {
    /// A heading for the file.
    pub title: String,
    /// The file, relative to the record's folder.
    pub path: String,
}

/// The machine-readable record of one run (`run.json`): what a report is made from.
///
/// Its JSON form: `{"codedcam_run": 1, "command": "demo", "version": "0.1.0", "argv": [..], "parameters":
/// [{"name", "value"}, ..], "timings": [{"stage", "seconds"}, ..], "videos": [{"title", "path", "truth",
/// "metrics": [{"frame", "psnr", "ssim", "rmse"}, ..], "seconds"}, ..], "files": [{"title", "path"}, ..]}`.
///
/// ```
/// let mut r = codedcam_io::report::RunRecord::new("reconstruct", ["codedcam", "reconstruct"]);
/// r.param("solver", "omp");
/// let back: codedcam_io::report::RunRecord = serde_json::from_str(&r.to_json()).unwrap();
/// assert_eq!(back, r);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The record's layout version ([`FORMAT`]); its presence marks the file as a codedcam record.
    pub codedcam_run: u32,
    /// The subcommand (`demo`, `reconstruct`, `study`).
    pub command: String,
    /// The codedcam version that wrote the record.
    pub version: String,
    /// The command line, program name first.
    pub argv: Vec<String>,
    /// The parameters the run used (defaults included), in the order given.
    pub parameters: Vec<Parameter>,
    /// The stages' wall-clock times.
    pub timings: Vec<Timing>,
    /// The videos estimated.
    pub videos: Vec<VideoEntry>,
    /// The other files to show.
    pub files: Vec<FileEntry>,
}

impl RunRecord {
    /// An empty record of `command` run as `argv`.
    ///
    /// ```
    /// let r = codedcam_io::report::RunRecord::new("study", ["codedcam", "study", "noise"]);
    /// assert_eq!(r.argv.len(), 3);
    /// assert!(r.videos.is_empty());
    /// ```
    pub fn new<S: Into<String>>(command: &str, argv: impl IntoIterator<Item = S>) -> Self {
        RunRecord {
            codedcam_run: FORMAT,
            command: command.to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            argv: argv.into_iter().map(Into::into).collect(),
            parameters: Vec::new(),
            timings: Vec::new(),
            videos: Vec::new(),
            files: Vec::new(),
        }
    }

    /// Adds a parameter.
    ///
    /// ```
    /// let mut r = codedcam_io::report::RunRecord::new("demo", ["codedcam"]);
    /// r.param("frames", 18);
    /// assert_eq!(r.parameters[0].value, "18");
    /// ```
    pub fn param(&mut self, name: &str, value: impl std::fmt::Display) -> &mut Self {
        self.parameters.push(Parameter {
            name: name.to_string(),
            value: value.to_string(),
        });
        self
    }

    /// Adds a timing.
    ///
    /// ```
    /// let mut r = codedcam_io::report::RunRecord::new("demo", ["codedcam"]);
    /// r.timing("GAP-TV", 0.5);
    /// assert_eq!(r.timings[0].stage, "GAP-TV");
    /// ```
    pub fn timing(&mut self, stage: &str, seconds: f64) -> &mut Self {
        self.timings.push(Timing {
            stage: stage.to_string(),
            seconds,
        });
        self
    }

    /// Adds an estimated video (`path`, `truth` relative to the record's folder) with its metrics.
    ///
    /// ```
    /// let mut r = codedcam_io::report::RunRecord::new("reconstruct", ["codedcam"]);
    /// r.video("OMP", "est.npy", None, None, Some(2.0));
    /// assert_eq!(r.videos[0].path, "est.npy");
    /// ```
    pub fn video(
        &mut self,
        title: &str,
        path: &str,
        truth: Option<&str>,
        metrics: Option<&EvalReport>,
        seconds: Option<f64>,
    ) -> &mut Self {
        self.videos.push(VideoEntry {
            title: title.to_string(),
            path: path.to_string(),
            truth: truth.map(str::to_string),
            metrics: metrics.map(scores),
            seconds,
        });
        self
    }

    /// Adds a file to show (`path` relative to the record's folder).
    ///
    /// ```
    /// let mut r = codedcam_io::report::RunRecord::new("study", ["codedcam"]);
    /// r.file("Plot", "psnr.png");
    /// assert_eq!(r.files[0].title, "Plot");
    /// ```
    pub fn file(&mut self, title: &str, path: &str) -> &mut Self {
        self.files.push(FileEntry {
            title: title.to_string(),
            path: path.to_string(),
        });
        self
    }

    /// The record as pretty-printed JSON.
    ///
    /// ```
    /// let r = codedcam_io::report::RunRecord::new("demo", ["codedcam", "demo"]);
    /// assert!(r.to_json().contains("\"codedcam_run\": 1"));
    /// ```
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("a record always serialises");
        s.push('\n');
        s
    }

    /// Writes the record to `path` atomically.
    ///
    /// ```
    /// let dir = tempfile::tempdir().unwrap();
    /// let p = dir.path().join("run.json");
    /// codedcam_io::report::RunRecord::new("demo", ["codedcam"]).save(&p).unwrap();
    /// assert_eq!(codedcam_io::report::RunRecord::load(&p).unwrap().command, "demo");
    /// ```
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let text = self.to_json();
        crate::atomic::write_file(path, |w| {
            w.write_all(text.as_bytes())
                .map_err(|e| Error::io(path, "cannot write", e))
        })
    }

    /// Reads a record; a file that is not one (or of a newer layout) is an error naming it.
    ///
    /// ```
    /// let dir = tempfile::tempdir().unwrap();
    /// let p = dir.path().join("run.json");
    /// std::fs::write(&p, "{\"name\": \"mine\"}").unwrap();
    /// assert!(codedcam_io::report::RunRecord::load(&p).is_err());
    /// ```
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = read_limited(path, MAX_TEXT)?;
        let text = String::from_utf8(text)
            .map_err(|_| decoding(path, "a run record is UTF-8 JSON; this file is not UTF-8"))?;
        let r: RunRecord = serde_json::from_str(&text).map_err(|e| {
            decoding(
                path,
                format!("not a codedcam run record (the run.json that demo, reconstruct and study write): {e}"),
            )
        })?;
        if r.codedcam_run > FORMAT {
            return Err(decoding(
                path,
                format!(
                    "a run record of layout {} (this codedcam reads layout {FORMAT}); update codedcam",
                    r.codedcam_run
                ),
            ));
        }
        Ok(r)
    }
}

/// The per-frame scores of an evaluation.
///
/// ```
/// let t = ndarray::Array3::from_shape_fn((2, 12, 12), |(t, y, x)| ((t + y * x) % 5) as f32 / 4.0);
/// let m = codedcam::metric::evaluate(t.view(), t.view()).unwrap();
/// let s = codedcam_io::report::scores(&m);
/// assert_eq!(s.len(), 2);
/// assert_eq!(s[0].psnr, None); // exact
/// ```
pub fn scores(m: &EvalReport) -> Vec<FrameScore> {
    m.per_frame
        .iter()
        .map(|f| FrameScore {
            frame: f.frame,
            psnr: f.psnr.is_finite().then_some(f.psnr),
            ssim: f.ssim,
            rmse: f.rmse,
        })
        .collect()
}

/// The largest text file (record, Markdown, CSV, configuration) a report reads: 64 MiB.
const MAX_TEXT: u64 = 64 << 20;
/// The largest image file a report inlines: 64 MiB.
const MAX_IMAGE: u64 = 64 << 20;
/// The most CSV rows a report shows (the rest are counted).
const MAX_ROWS: usize = 2000;

fn read_limited(path: &Path, max: u64) -> Result<Vec<u8>> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, "cannot read", e))?;
    if !meta.is_file() {
        return Err(parameter(path, "expected a file"));
    }
    if meta.len() > max {
        return Err(crate::error::limits(
            path,
            format!(
                "{} bytes; a report reads files of at most {max} bytes",
                meta.len()
            ),
        ));
    }
    std::fs::read(path).map_err(|e| Error::io(path, "cannot read", e))
}

/// Whether a file may be replaced by a new record or report: it does not exist, or it is one codedcam wrote
/// (a record holding `codedcam_run`, a page with codedcam's generator tag). A user's file of that name is an
/// error naming it, so that no file codedcam did not write is overwritten.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("report.html");
/// assert!(codedcam_io::report::check_replaceable(&p).is_ok());
/// std::fs::write(&p, "<p>my notes</p>").unwrap();
/// assert!(codedcam_io::report::check_replaceable(&p).is_err());
/// ```
pub fn check_replaceable(path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    let Ok(meta) = std::fs::metadata(path) else {
        return Ok(());
    };
    if !meta.is_file() {
        return Err(parameter(
            path,
            "something that is not a file has this name",
        ));
    }
    let mut head = vec![0u8; 4096];
    let n = {
        use std::io::Read;
        let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, "cannot read", e))?;
        f.read(&mut head)
            .map_err(|e| Error::io(path, "cannot read", e))?
    };
    let head = String::from_utf8_lossy(&head[..n]);
    if head.contains("\"codedcam_run\"") || head.contains(GENERATOR) {
        Ok(())
    } else {
        Err(parameter(
            path,
            "a file of this name exists and codedcam did not write it (not a run record or report); move it \
             or choose another output",
        ))
    }
}

/// The records a report is made from, for a path given by the user: a record file itself, or a folder
/// holding `run.json` and/or `*.run.json` files (all of them, sorted by name). A folder without one is an
/// error naming it and saying which commands write records.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// assert!(codedcam_io::report::find_records(dir.path()).is_err());
/// codedcam_io::report::RunRecord::new("demo", ["codedcam"]).save(dir.path().join("run.json")).unwrap();
/// assert_eq!(codedcam_io::report::find_records(dir.path()).unwrap().len(), 1);
/// ```
pub fn find_records(path: impl AsRef<Path>) -> Result<Vec<PathBuf>> {
    let path = path.as_ref();
    let meta = std::fs::metadata(path).map_err(|e| {
        Error::io(
            path,
            "cannot read (expected a folder written by demo, reconstruct or study, or a run record)",
            e,
        )
    })?;
    if meta.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let mut found = Vec::new();
    for e in std::fs::read_dir(path).map_err(|e| Error::io(path, "cannot list", e))? {
        let e = e.map_err(|e| Error::io(path, "cannot list", e))?;
        let name = e.file_name();
        let name = name.to_string_lossy();
        if (name == RECORD || name.ends_with(".run.json")) && e.path().is_file() {
            found.push(e.path());
        }
    }
    found.sort();
    if found.is_empty() {
        return Err(parameter(
            path,
            "holds no run record (run.json or NAME.run.json): expected a folder written by `codedcam demo` or \
             `codedcam study`, or one holding the output of `codedcam reconstruct`",
        ));
    }
    Ok(found)
}

/// The bytes the videos of `records` take once read (each estimate and truth as f32), plus the error video
/// and the side-by-side frames a report builds from them: the working set of [`render`], for a memory check
/// before it runs. Files that cannot be read count as empty (rendering reports them).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let v = ndarray::Array3::<f32>::zeros((2, 16, 16));
/// codedcam_io::save_npy(dir.path().join("v.npy"), &v).unwrap();
/// let mut r = codedcam_io::report::RunRecord::new("reconstruct", ["codedcam"]);
/// r.video("OMP", "v.npy", None, None, None);
/// let rec = dir.path().join("v.run.json");
/// r.save(&rec).unwrap();
/// assert!(codedcam_io::report::working_set(&[rec]).unwrap() >= 3 * 2 * 16 * 16 * 4);
/// ```
pub fn working_set(records: &[PathBuf]) -> Result<u64> {
    let mut total = 0u64;
    for rec in records {
        let r = RunRecord::load(rec)?;
        let base = base_of(rec);
        for v in &r.videos {
            let size = |p: &str| {
                resolve(rec, &base, p, &[])
                    .ok()
                    .and_then(|p| std::fs::metadata(p).ok())
                    .map_or(0, |m| m.len())
            };
            let est = size(&v.path);
            let truth = v.truth.as_deref().map_or(0, size);
            total = total.saturating_add((est + truth).saturating_mul(3));
        }
    }
    Ok(total)
}

fn base_of(record: &Path) -> PathBuf {
    match record.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Files written but not yet in place: (the path a record names, where the file is now).
type Staged<'a> = &'a [(&'a str, &'a Path)];

/// A record's relative path, resolved against its folder; absolute paths and `..` are refused so that a
/// record only points into its own folder.
fn resolve(record: &Path, base: &Path, rel: &str, staged: Staged<'_>) -> Result<PathBuf> {
    if let Some((_, p)) = staged.iter().find(|(r, _)| *r == rel) {
        return Ok(p.to_path_buf());
    }
    let p = Path::new(rel);
    let inside = !rel.is_empty()
        && p.components()
            .all(|c| matches!(c, Component::Normal(_) | Component::CurDir));
    if !inside {
        return Err(parameter(
            record,
            format!("the record names '{rel}'; its paths must be relative and inside its folder"),
        ));
    }
    Ok(base.join(p))
}

/// Escapes text for HTML element content and attribute values.
///
/// ```
/// assert_eq!(codedcam_io::report::escape("<a href=\"x\">&'"), "&lt;a href=&quot;x&quot;&gt;&amp;&#39;");
/// ```
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A command line as a POSIX shell would take it back: arguments with only safe characters as they are,
/// the others in single quotes.
///
/// ```
/// let s = codedcam_io::report::shell_line(&["codedcam".into(), "demo".into(), "-o".into(), "my run".into()]);
/// assert_eq!(s, "codedcam demo -o 'my run'");
/// ```
pub fn shell_line(argv: &[String]) -> String {
    argv.iter()
        .map(|a| {
            let safe = !a.is_empty()
                && a.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_./:=,+@%".contains(c));
            if safe {
                a.clone()
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

fn data_uri(mime: &str, bytes: &[u8]) -> String {
    format!(
        "data:{mime};base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    )
}

/// The image type of a file's bytes, by its signature.
fn image_mime(bytes: &[u8]) -> Option<&'static str> {
    if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        Some("image/png")
    } else if bytes.starts_with(b"GIF87a") || bytes.starts_with(b"GIF89a") {
        Some("image/gif")
    } else {
        None
    }
}

/// The width and height of a PNG (its IHDR chunk) or GIF (its logical screen).
fn image_size(bytes: &[u8]) -> Option<(usize, usize)> {
    if bytes.len() >= 24 && bytes.starts_with(b"\x89PNG") {
        let be =
            |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
        Some((be(16) as usize, be(20) as usize))
    } else if bytes.len() >= 10 && bytes.starts_with(b"GIF") {
        let le = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
        Some((le(6) as usize, le(8) as usize))
    } else {
        None
    }
}

/// Renders one HTML page from the records (see [`find_records`]), each a section, the files they name read
/// from the records' folders. Errors name the record or file at fault (unreadable, of the wrong shape, a
/// path outside the record's folder).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// std::fs::write(dir.path().join("notes.md"), "| a | b |\n|---|---|\n| 1 | <script> |\n").unwrap();
/// let mut r = codedcam_io::report::RunRecord::new("study", ["codedcam", "study"]);
/// r.file("Notes", "notes.md");
/// let rec = dir.path().join("run.json");
/// r.save(&rec).unwrap();
/// let html = codedcam_io::report::render(&[rec]).unwrap();
/// assert!(html.contains("<table>") && html.contains("&lt;script&gt;"));
/// assert!(!html.contains("<script"));
/// ```
pub fn render(records: &[PathBuf]) -> Result<String> {
    let mut body = String::new();
    let mut title = String::from("codedcam report");
    for (i, rec) in records.iter().enumerate() {
        let r = RunRecord::load(rec)?;
        if i == 0 {
            title = format!("codedcam {} report", r.command);
        }
        section(&mut body, &r, rec, &base_of(rec), &[])?;
    }
    Ok(page(&title, &body))
}

/// Renders the page of one record that is not yet in place: `base` is the folder the record and its files
/// will be in (its paths are relative to it), `staged` lists the files written elsewhere so far (a staging
/// folder), each as (the path the record names, where it is now). For a command's `--report`, written in
/// the same run as the outputs.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let stage = tempfile::tempdir().unwrap();
/// let v = ndarray::Array3::from_shape_fn((3, 16, 16), |(t, y, x)| ((t + y + x) % 5) as f32 / 4.0);
/// let staged = stage.path().join("est.npy");
/// codedcam_io::save_npy(&staged, &v).unwrap();
/// let mut r = codedcam_io::report::RunRecord::new("reconstruct", ["codedcam", "reconstruct"]);
/// r.video("OMP", "est.npy", None, None, Some(1.0));
/// let html = codedcam_io::report::render_staged(&r, dir.path(), &[("est.npy", staged.as_path())]).unwrap();
/// assert!(html.contains("data:image/gif;base64,"));
/// assert!(codedcam_io::report::render_staged(&r, dir.path(), &[]).is_err()); // est.npy is not in dir
/// ```
pub fn render_staged(record: &RunRecord, base: &Path, staged: &[(&str, &Path)]) -> Result<String> {
    let mut body = String::new();
    let rec = base.join(RECORD);
    section(&mut body, record, &rec, base, staged)?;
    Ok(page(&format!("codedcam {} report", record.command), &body))
}

fn page(title: &str, body: &str) -> String {
    let mut page = String::new();
    let _ = write!(
        page,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"generator\" content=\"{GENERATOR}\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <link rel=\"icon\" href=\"data:,\">\n<title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n\
         <h1>{}</h1>\n{body}</body>\n</html>\n",
        escape(title),
        escape(title)
    );
    page
}

const STYLE: &str = "body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:1.5em auto;max-width:1100px;\
padding:0 1em;color:#1b1b1b;background:#fff;line-height:1.4}h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;\
padding-bottom:.2em;margin-top:1.6em}h3{margin-top:1.2em}pre{background:#f4f4f4;padding:.6em;overflow-x:auto;\
white-space:pre-wrap;word-break:break-all}table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;\
padding:.2em .5em;text-align:right}th{background:#f0f0f0}td:first-child,th:first-child{text-align:left}\
img{max-width:100%;height:auto}img.video{image-rendering:pixelated}figure{margin:1em 0}figcaption{color:#444;\
font-size:.9em}svg{max-width:100%;height:auto}details{margin:.5em 0}.muted{color:#666}";

/// One record's section.
fn section(
    out: &mut String,
    r: &RunRecord,
    rec: &Path,
    base: &Path,
    staged: Staged<'_>,
) -> Result<()> {
    let name = rec
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let _ = write!(
        out,
        "<section>\n<h2>{} <span class=\"muted\">({})</span></h2>\n<p class=\"muted\">codedcam {}</p>\n\
         <h3>Command line</h3>\n<pre><code>{}</code></pre>\n",
        escape(&r.command),
        escape(&name),
        escape(&r.version),
        escape(&shell_line(&r.argv))
    );
    if !r.parameters.is_empty() {
        out.push_str("<h3>Parameters</h3>\n<table>\n<tr><th>parameter</th><th>value</th></tr>\n");
        for p in &r.parameters {
            let _ = writeln!(
                out,
                "<tr><td>{}</td><td>{}</td></tr>",
                escape(&p.name),
                escape(&p.value)
            );
        }
        out.push_str("</table>\n");
    }
    if !r.timings.is_empty() {
        out.push_str("<h3>Timings</h3>\n<table>\n<tr><th>stage</th><th>seconds</th></tr>\n");
        for t in &r.timings {
            let _ = writeln!(
                out,
                "<tr><td>{}</td><td>{:.2}</td></tr>",
                escape(&t.stage),
                t.seconds
            );
        }
        out.push_str("</table>\n");
    }
    let mut scored: Vec<(String, Vec<FrameScore>)> = Vec::new();
    for v in &r.videos {
        if let Some(s) = video(out, v, rec, base, staged)? {
            scored.push((v.title.clone(), s));
        }
    }
    if !scored.is_empty() {
        quality(out, &scored);
    }
    for f in &r.files {
        file(out, f, rec, base, staged)?;
    }
    out.push_str("</section>\n");
    Ok(())
}

/// A video's figure: one animated GIF of truth | estimate | error (or the estimate alone without a truth);
/// returns the per-frame scores when there is a truth (measured here, from the files).
fn video(
    out: &mut String,
    v: &VideoEntry,
    rec: &Path,
    base: &Path,
    staged: Staged<'_>,
) -> Result<Option<Vec<FrameScore>>> {
    let path = resolve(rec, base, &v.path, staged)?;
    if crate::load_array(&path, None)?.shape().len() == 4 {
        return colour_video(out, v, &path, rec, base, staged);
    }
    let (est, truth) = load_pair(v, &path, rec, base, staged, "(T, H, W)", |p| {
        crate::load_video(p, None)
    })?;
    let (t, h, w) = est.dim();
    let _ = write!(out, "<h3>{}</h3>\n<figure>\n", escape(&v.title));
    let mut panels: Vec<Array3<f32>> = Vec::new();
    let caption;
    let mut measured = None;
    match &truth {
        Some(truth) => {
            let err = ndarray::Zip::from(&est)
                .and(truth)
                .map_collect(|&e, &g| ((e - g).abs() * ERROR_GAIN).min(1.0));
            let m = codedcam::metric::evaluate(truth.view(), est.view())
                .map_err(|e| parameter(&path, format!("measuring against the truth: {e}")))?;
            measured = Some(scores(&m));
            caption = format!(
                "Left to right: truth, estimate, |estimate − truth| × {ERROR_GAIN} (white: an error of {} or \
                 more). {t} frames of {h} × {w} at about 8 frames/s. Mean PSNR {} dB, SSIM {:.4}.",
                1.0 / ERROR_GAIN,
                psnr_text(m.psnr),
                m.ssim
            );
            panels.push(truth.clone());
            panels.push(est.mapv(|x| x.clamp(0.0, 1.0)));
            panels.push(err);
        }
        None => {
            caption = format!(
                "The estimate (no ground truth). {t} frames of {h} × {w} at about 8 frames/s."
            );
            panels.push(est.mapv(|x| x.clamp(0.0, 1.0)));
        }
    }
    let views: Vec<_> = panels.iter().map(|p| p.view()).collect();
    let mut gif = Vec::new();
    crate::gif::encode_gif(&path, &mut gif, &views, 12)?;
    figure(out, v, &gif, (views_width(w, views.len()), h), &caption);
    Ok(measured)
}

/// An estimate and its truth, if any.
type Pair<D> = (ndarray::Array<f32, D>, Option<ndarray::Array<f32, D>>);

/// The estimate at `path` and, where the record names one, its truth, both read by `load`; the truth must
/// have the estimate's shape (`layout` names it in the error).
fn load_pair<D: ndarray::Dimension>(
    v: &VideoEntry,
    path: &Path,
    rec: &Path,
    base: &Path,
    staged: Staged<'_>,
    layout: &str,
    load: impl Fn(&Path) -> Result<ndarray::Array<f32, D>>,
) -> Result<Pair<D>> {
    let est = load(path)?;
    let Some(t) = &v.truth else {
        return Ok((est, None));
    };
    let tp = resolve(rec, base, t, staged)?;
    let truth = load(&tp)?;
    if truth.shape() != est.shape() {
        return Err(parameter(
            &tp,
            format!(
                "the truth is {} but the estimate {} is {} {layout}",
                codedcam::video::fmt_shape(truth.shape()),
                path.display(),
                codedcam::video::fmt_shape(est.shape())
            ),
        ));
    }
    Ok((est, Some(truth)))
}

/// A mean PSNR for a caption: two decimals, or ∞ for an exact estimate.
fn psnr_text(psnr: f64) -> String {
    if psnr.is_finite() {
        format!("{psnr:.2}")
    } else {
        "∞".to_string()
    }
}

/// The animated GIF `gif` of `size` (W, H) with its caption, closing the figure [`video`] opened.
fn figure(out: &mut String, v: &VideoEntry, gif: &[u8], (width, h): (usize, usize), caption: &str) {
    // Small videos are shown enlarged (whole pixels), at least 256 pixels high where that fits.
    let scale = (256 / h.max(1)).clamp(1, 8);
    let _ = write!(
        out,
        "<img class=\"video\" src=\"{}\" width=\"{}\" height=\"{}\" alt=\"{}\">\n<figcaption>{}",
        data_uri("image/gif", gif),
        width * scale,
        h * scale,
        escape(&format!("{}: animation", v.title)),
        escape(caption)
    );
    if let Some(s) = v.seconds {
        let _ = write!(out, " Took {s:.2} s.");
    }
    out.push_str("</figcaption>\n</figure>\n");
}

/// [`video`] for a colour video `(T, H, W, 3)`: truth | estimate | per-channel error in colour, PSNR over
/// all channels and SSIM per channel averaged (as `eval --colour`).
fn colour_video(
    out: &mut String,
    v: &VideoEntry,
    path: &Path,
    rec: &Path,
    base: &Path,
    staged: Staged<'_>,
) -> Result<Option<Vec<FrameScore>>> {
    let (est, truth) = load_pair(v, path, rec, base, staged, "(T, H, W, 3)", |p| {
        crate::colour::load_colour_video(p, None)
    })?;
    let (t, h, w, _) = est.dim();
    let _ = write!(out, "<h3>{}</h3>\n<figure>\n", escape(&v.title));
    let shown = est.mapv(|x| x.clamp(0.0, 1.0));
    let (panels, caption, measured) = match &truth {
        Some(truth) => {
            let err = ndarray::Zip::from(&est)
                .and(truth)
                .map_collect(|&e, &g| ((e - g).abs() * ERROR_GAIN).min(1.0));
            let m = codedcam::metric::evaluate_colour(truth.view(), est.view())
                .map_err(|e| parameter(path, format!("measuring against the truth: {e}")))?;
            let caption = format!(
                "Left to right: truth, estimate, |estimate − truth| × {ERROR_GAIN} per channel (an error of {} \
                 or more is full colour). {t} colour frames of {h} × {w} at about 8 frames/s. Mean PSNR {} dB \
                 (over all channels), SSIM {:.4} (per channel, averaged).",
                1.0 / ERROR_GAIN,
                psnr_text(m.psnr),
                m.ssim
            );
            (vec![truth.clone(), shown, err], caption, Some(scores(&m)))
        }
        None => (
            vec![shown],
            format!(
                "The colour estimate (no ground truth). {t} frames of {h} × {w} at about 8 frames/s."
            ),
            None,
        ),
    };
    let views: Vec<_> = panels.iter().map(|p| p.view()).collect();
    let mut gif = Vec::new();
    crate::colour::encode_gif(path, &mut gif, &views, 12)?;
    figure(out, v, &gif, (views_width(w, views.len()), h), &caption);
    Ok(measured)
}

fn views_width(w: usize, n: usize) -> usize {
    w * n + crate::gif::GAP * n.saturating_sub(1)
}

/// The per-frame quality: a summary table, PSNR and SSIM plots, and the per-frame values.
fn quality(out: &mut String, scored: &[(String, Vec<FrameScore>)]) {
    out.push_str(
        "<h3>Quality per frame</h3>\n<table>\n<tr><th>video</th><th>mean PSNR (dB)</th>\
                  <th>mean SSIM</th><th>mean RMSE</th></tr>\n",
    );
    for (name, s) in scored {
        let n = s.len().max(1) as f64;
        let psnr = if s.iter().all(|f| f.psnr.is_some()) {
            format!("{:.2}", s.iter().filter_map(|f| f.psnr).sum::<f64>() / n)
        } else {
            "∞".to_string()
        };
        let _ = writeln!(
            out,
            "<tr><td>{}</td><td>{psnr}</td><td>{:.4}</td><td>{:.4}</td></tr>",
            escape(name),
            s.iter().map(|f| f.ssim).sum::<f64>() / n,
            s.iter().map(|f| f.rmse).sum::<f64>() / n
        );
    }
    out.push_str("</table>\n");
    let psnr: Vec<(String, Vec<Option<f64>>)> = scored
        .iter()
        .map(|(n, s)| (n.clone(), s.iter().map(|f| f.psnr).collect()))
        .collect();
    let ssim: Vec<(String, Vec<Option<f64>>)> = scored
        .iter()
        .map(|(n, s)| (n.clone(), s.iter().map(|f| Some(f.ssim)).collect()))
        .collect();
    out.push_str(&svg_plot("PSNR per frame", "PSNR (dB)", &psnr));
    out.push_str(&svg_plot("SSIM per frame", "SSIM", &ssim));
    out.push_str("<details><summary>Per-frame values</summary>\n<table>\n<tr><th>frame</th>");
    for (n, _) in scored {
        let _ = write!(out, "<th>{0} PSNR</th><th>{0} SSIM</th>", escape(n));
    }
    out.push_str("</tr>\n");
    let frames = scored.iter().map(|(_, s)| s.len()).max().unwrap_or(0);
    for k in 0..frames {
        let _ = write!(out, "<tr><td>{k}</td>");
        for (_, s) in scored {
            match s.get(k) {
                Some(f) => {
                    let p = f.psnr.map_or("∞".to_string(), |p| format!("{p:.2}"));
                    let _ = write!(out, "<td>{p}</td><td>{:.4}</td>", f.ssim);
                }
                None => out.push_str("<td></td><td></td>"),
            }
        }
        out.push_str("</tr>\n");
    }
    out.push_str("</table>\n</details>\n");
}

/// Colours of the plots' series (Okabe and Ito's palette, readable with colour blindness).
const COLOURS: [&str; 6] = [
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9",
];

/// A round step for about `n` ticks over `range`.
fn nice_step(range: f64, n: f64) -> f64 {
    let raw = (range / n).max(f64::MIN_POSITIVE);
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let nice = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

/// A line plot of per-frame values as inline SVG: frame on x, one line per series (a gap where a value is
/// missing, e.g. an infinite PSNR), axes with ticks, a legend; every label escaped.
///
/// ```
/// let s = vec![("OMP".to_string(), vec![Some(30.0), Some(31.5), None, Some(29.0)])];
/// let svg = codedcam_io::report::svg_plot("PSNR per frame", "PSNR (dB)", &s);
/// assert!(svg.contains("<svg") && svg.contains("<polyline") && svg.contains("OMP"));
/// ```
pub fn svg_plot(title: &str, ylabel: &str, series: &[(String, Vec<Option<f64>>)]) -> String {
    let (w, h) = (720.0f64, 300.0f64);
    let (left, right, top, bottom) = (64.0, 200.0, 34.0, 46.0);
    let (pw, ph) = (w - left - right, h - top - bottom);
    let vals: Vec<f64> = series
        .iter()
        .flat_map(|(_, v)| v.iter().flatten().copied())
        .filter(|v| v.is_finite())
        .collect();
    let frames = series.iter().map(|(_, v)| v.len()).max().unwrap_or(0);
    let mut s = String::new();
    let _ = write!(
        s,
        "<figure><svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 {w} {h}\" width=\"{w}\" height=\"{h}\" \
         role=\"img\" aria-label=\"{}\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"#fff\"/>\n\
         <text x=\"{}\" y=\"20\" text-anchor=\"middle\" font-size=\"15\" font-weight=\"bold\">{}</text>\n",
        escape(title),
        left + pw / 2.0,
        escape(title)
    );
    if vals.is_empty() || frames == 0 {
        let _ = write!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\" font-size=\"13\">no finite values</text>\n\
             </svg></figure>\n",
            left + pw / 2.0,
            top + ph / 2.0
        );
        return s;
    }
    let (mut lo, mut hi) = vals
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    if hi - lo < 1e-9 {
        let pad = if hi.abs() > 1.0 { 1.0 } else { 0.05 };
        lo -= pad;
        hi += pad;
    }
    let step = nice_step(hi - lo, 5.0);
    let (lo, hi) = ((lo / step).floor() * step, (hi / step).ceil() * step);
    let xmax = (frames.max(2) - 1) as f64;
    let px = |k: f64| left + k / xmax * pw;
    let py = |v: f64| top + (hi - v) / (hi - lo) * ph;
    // Grid and y ticks.
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    let mut y = lo;
    while y <= hi + step * 1e-6 {
        let _ = writeln!(
            s,
            "<line x1=\"{left}\" x2=\"{x2}\" y1=\"{yy:.1}\" y2=\"{yy:.1}\" stroke=\"#e4e4e4\"/>\
             <text x=\"{tx}\" y=\"{ty:.1}\" text-anchor=\"end\" font-size=\"12\">{y:.decimals$}</text>",
            x2 = left + pw,
            yy = py(y),
            tx = left - 6.0,
            ty = py(y) + 4.0,
        );
        y += step;
    }
    // x ticks: every frame when few, else a round step.
    let xstep = nice_step(xmax, 10.0).max(1.0);
    let mut k = 0.0;
    while k <= xmax + 1e-9 {
        let _ = writeln!(
            s,
            "<line x1=\"{0:.1}\" x2=\"{0:.1}\" y1=\"{1}\" y2=\"{2}\" stroke=\"#333\"/>\
             <text x=\"{0:.1}\" y=\"{3}\" text-anchor=\"middle\" font-size=\"12\">{4}</text>",
            px(k),
            top + ph,
            top + ph + 5.0,
            top + ph + 18.0,
            k
        );
        k += xstep;
    }
    let _ = write!(
        s,
        "<rect x=\"{left}\" y=\"{top}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"#333\"/>\n\
         <text x=\"{}\" y=\"{}\" text-anchor=\"middle\" font-size=\"13\">frame</text>\n\
         <text transform=\"translate(16 {}) rotate(-90)\" text-anchor=\"middle\" font-size=\"13\">{}</text>\n",
        left + pw / 2.0,
        h - 8.0,
        top + ph / 2.0,
        escape(ylabel)
    );
    for (i, (name, v)) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let dash = if i >= COLOURS.len() {
            " stroke-dasharray=\"6 3\""
        } else {
            ""
        };
        let mut run: Vec<String> = Vec::new();
        let flush = |run: &mut Vec<String>, s: &mut String| {
            if run.len() > 1 {
                let _ = writeln!(
                    s,
                    "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\"{dash} points=\"{}\"/>",
                    run.join(" ")
                );
            }
            run.clear();
        };
        for (k, val) in v.iter().enumerate() {
            match val.filter(|x| x.is_finite()) {
                Some(x) => {
                    run.push(format!("{:.1},{:.1}", px(k as f64), py(x)));
                    let _ = writeln!(
                        s,
                        "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3\" fill=\"{colour}\"><title>{}: frame {k}, \
                         {x:.4}</title></circle>",
                        px(k as f64),
                        py(x),
                        escape(name)
                    );
                }
                None => flush(&mut run, &mut s),
            }
        }
        flush(&mut run, &mut s);
        let ly = top + 10.0 + 20.0 * i as f64;
        let _ = writeln!(
            s,
            "<line x1=\"{0}\" x2=\"{1}\" y1=\"{ly}\" y2=\"{ly}\" stroke=\"{colour}\" stroke-width=\"2\"{dash}/>\
             <text x=\"{2}\" y=\"{3}\" font-size=\"12\">{4}</text>",
            left + pw + 12.0,
            left + pw + 36.0,
            left + pw + 42.0,
            ly + 4.0,
            escape(name)
        );
    }
    s.push_str("</svg></figure>\n");
    s
}

/// A file of the record, shown by its kind.
fn file(
    out: &mut String,
    f: &FileEntry,
    rec: &Path,
    base: &Path,
    staged: Staged<'_>,
) -> Result<()> {
    let path = resolve(rec, base, &f.path, staged)?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let _ = writeln!(
        out,
        "<h3>{} <span class=\"muted\">({})</span></h3>",
        escape(&f.title),
        escape(&f.path)
    );
    match ext.as_deref() {
        Some("png" | "gif") => {
            let bytes = read_limited(&path, MAX_IMAGE)?;
            let mime = image_mime(&bytes)
                .ok_or_else(|| decoding(&path, "not a PNG or GIF image (its signature)"))?;
            // Small images (montages of small scenes) are shown enlarged, in whole pixels.
            let size = match image_size(&bytes) {
                Some((w, h)) if w > 0 && h > 0 => {
                    let k = (480 / w.max(h)).clamp(1, 4);
                    format!(" class=\"video\" width=\"{}\" height=\"{}\"", w * k, h * k)
                }
                _ => String::new(),
            };
            let _ = writeln!(
                out,
                "<figure><img src=\"{}\"{size} alt=\"{}\"></figure>",
                data_uri(mime, &bytes),
                escape(&f.title)
            );
        }
        Some("md") => {
            let text = text_of(&path)?;
            out.push_str("<div class=\"markdown\">\n");
            markdown(out, &text);
            out.push_str("</div>\n");
        }
        Some("csv") => csv_table(out, &path)?,
        _ => {
            let text = text_of(&path)?;
            let _ = writeln!(out, "<pre>{}</pre>", escape(&text));
        }
    }
    Ok(())
}

fn text_of(path: &Path) -> Result<String> {
    let bytes = read_limited(path, MAX_TEXT)?;
    String::from_utf8(bytes).map_err(|_| decoding(path, "expected UTF-8 text"))
}

/// CommonMark (with tables) to HTML, raw HTML shown as text, images as their text, links only to http(s).
fn markdown(out: &mut String, text: &str) {
    use pulldown_cmark::{CowStr, Event, Options, Parser, Tag, TagEnd};
    let mut skip_link = Vec::new();
    let events = Parser::new_ext(text, Options::ENABLE_TABLES).filter_map(|e| match e {
        Event::Html(s) | Event::InlineHtml(s) => Some(Event::Text(s)),
        // The file's headings sit below the report's own (h1 page, h2 run, h3 file).
        Event::Start(Tag::Heading {
            level,
            id,
            classes,
            attrs,
        }) => Some(Event::Start(Tag::Heading {
            level: deeper(level),
            id,
            classes,
            attrs,
        })),
        Event::End(TagEnd::Heading(level)) => Some(Event::End(TagEnd::Heading(deeper(level)))),
        Event::Start(Tag::Image { dest_url, .. }) => {
            Some(Event::Text(CowStr::from(format!("[image {dest_url}: "))))
        }
        Event::End(TagEnd::Image) => Some(Event::Text(CowStr::from("]"))),
        Event::Start(Tag::Link { ref dest_url, .. }) => {
            let web = dest_url.starts_with("https://") || dest_url.starts_with("http://");
            skip_link.push(!web);
            (web).then_some(e)
        }
        Event::End(TagEnd::Link) => (!skip_link.pop().unwrap_or(true)).then_some(e),
        other => Some(other),
    });
    pulldown_cmark::html::push_html(out, events);
}

/// A heading level three deeper (at most h6).
fn deeper(level: pulldown_cmark::HeadingLevel) -> pulldown_cmark::HeadingLevel {
    use pulldown_cmark::HeadingLevel::*;
    match level {
        H1 => H4,
        H2 => H5,
        _ => H6,
    }
}

/// A CSV file as a table (the first row is the header), in a collapsible block.
fn csv_table(out: &mut String, path: &Path) -> Result<()> {
    let bytes = read_limited(path, MAX_TEXT)?;
    let mut rd = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(bytes.as_slice());
    let mut rows = 0usize;
    let mut table = String::from("<table>\n");
    for (i, rec) in rd.records().enumerate() {
        let rec = rec.map_err(|e| decoding(path, format!("not a CSV table: {e}")))?;
        if i > MAX_ROWS {
            rows += 1;
            continue;
        }
        let cell = if i == 0 { "th" } else { "td" };
        table.push_str("<tr>");
        for v in rec.iter() {
            let shown = match v.parse::<f64>() {
                Ok(x) if v.contains('.') && x.is_finite() => format!("{x:.4}"),
                _ => v.to_string(),
            };
            let _ = write!(table, "<{cell}>{}</{cell}>", escape(&shown));
        }
        table.push_str("</tr>\n");
        if i > 0 {
            rows += 1;
        }
    }
    table.push_str("</table>\n");
    let _ = writeln!(
        out,
        "<details><summary>{rows} row(s){}</summary>\n{table}</details>",
        if rows > MAX_ROWS {
            format!(", the first {MAX_ROWS} shown")
        } else {
            String::new()
        }
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_raw_html_and_local_links_become_text() {
        let mut out = String::new();
        markdown(
            &mut out,
            "a <b onclick=\"x\">b</b> [l](file:///etc/passwd) [w](https://example.org) ![i](p.png)\n\n<script>alert(1)</script>\n",
        );
        assert!(!out.contains("<script"), "{out}");
        assert!(!out.contains("<b "), "{out}");
        assert!(out.contains("&lt;script&gt;"), "{out}");
        assert!(!out.contains("file:///"), "{out}");
        assert!(out.contains("href=\"https://example.org\""), "{out}");
        assert!(!out.contains("<img"), "{out}");
    }

    #[test]
    fn record_paths_outside_the_folder_are_refused() {
        let rec = Path::new("/tmp/x/run.json");
        let base = Path::new("/tmp/x");
        assert!(resolve(rec, base, "a/b.npy", &[]).is_ok());
        for bad in ["/etc/passwd", "../b.npy", "a/../../b", ""] {
            assert!(resolve(rec, base, bad, &[]).is_err(), "{bad}");
        }
    }

    #[test]
    fn svg_plot_breaks_lines_at_missing_values_and_escapes_names() {
        let s = vec![(
            "a<b".to_string(),
            vec![Some(1.0), Some(2.0), None, Some(3.0), Some(2.5)],
        )];
        let svg = svg_plot("t", "y", &s);
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert_eq!(svg.matches("<circle").count(), 4);
        assert!(svg.contains("a&lt;b") && !svg.contains("a<b"));
    }

    #[test]
    fn nice_steps_are_round() {
        assert_eq!(nice_step(10.0, 5.0), 2.0);
        assert_eq!(nice_step(0.3, 5.0), 0.1);
        assert_eq!(nice_step(37.0, 10.0), 5.0);
    }

    #[test]
    fn check_replaceable_accepts_own_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.run.json");
        RunRecord::new("demo", ["x"]).save(&p).unwrap();
        assert!(check_replaceable(&p).is_ok());
        let h = dir.path().join("report.html");
        std::fs::write(&h, render(&[p]).unwrap()).unwrap();
        assert!(check_replaceable(&h).is_ok());
        std::fs::write(&h, "<html>mine</html>").unwrap();
        assert!(check_replaceable(&h).is_err());
    }
}
