//! Command-line definitions and dispatch. Each subcommand lives in its own module.

mod bench;
mod calibrate;
pub(crate) mod capture;
mod characterize;
mod demo;
mod dict;
mod eval;
mod mask;
pub(crate) mod pattern;
pub(crate) mod reconstruct;
mod reconstruct_capture;
mod report;
mod scene;
mod simulate;
pub(crate) mod study;
pub(crate) mod train;

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// High-speed video from a single pixel-wise coded-exposure photograph (Liu et al., TPAMI 2014).
///
/// Conventions: videos and masks are (T, H, W) arrays, T sub-frames of H x W pixels; video values are in
/// [0, 1]; a coded image is the plain sum over the open sub-frames (a fully open white pixel reads T).
/// Inputs may be .npy files, folders of PNG frames, TIFF stacks, MATLAB .mat files (v5; v7.3 with the
/// `hdf5` feature; --var names a variable) or, for videos, a built-in scene written scene:NAME or scene:NAME:TxHxW (names: translate, rotate, zoom, occlusion,
/// deform, mix).
#[derive(Debug, Parser)]
#[command(name = "codedcam", version, about, long_about, after_help = EXIT_CODES)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Memory budget: a command whose estimated working set (inputs decoded and converted to f32, their
    /// copies, dictionaries, tables, samples, per-thread scratch) exceeds it stops before allocating, with exit
    /// code 2. Bytes or K, M, G, T (powers of 1024), e.g. 64G [default: 3/4 of the memory available: the
    /// least of MemAvailable, the cgroup's limit and the address-space limit]
    #[arg(long, global = true, value_name = "SIZE", value_parser = crate::budget::parse_size)]
    max_memory: Option<u64>,
}

/// The exit codes of every command but `mask check`, listed in each `--help`.
pub const EXIT_CODES: &str = "Exit codes:
  0    success
  2    bad input, bad arguments or a failure: a message says what was expected;
       nothing is written (the outputs appear all together or not at all)
  130  interrupted by SIGINT (Ctrl-C), 143 by SIGTERM; temporary outputs are removed";

/// The exit codes of `mask check`.
pub const EXIT_CODES_CHECK: &str = "Exit codes:
  0    every constraint holds
  1    a constraint is violated (the report says which)
  2    bad input or bad arguments: an unreadable mask, NaN or values outside [0, 1],
       --patch 0, --bump 0, a window larger than the mask
  130  interrupted by SIGINT (Ctrl-C), 143 by SIGTERM";

#[derive(Debug, Subcommand)]
enum Command {
    /// Generate or check shutter masks.
    #[command(subcommand)]
    Mask(mask::MaskCommand),
    /// Simulate a coded-exposure capture of a video.
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Simulate(simulate::SimulateArgs),
    /// Reconstruct the high-speed video from a coded image: per-patch OMP over a dictionary, or GAP-TV
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Reconstruct(Box<reconstruct::ReconstructArgs>),
    /// Compare an estimated video with the ground truth: PSNR, SSIM, RMSE.
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Eval(eval::EvalArgs),
    /// Render a built-in synthetic scene to a file.
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Scene(scene::SceneArgs),
    /// Build analytic dictionaries, merge or export dictionaries
    #[command(subcommand)]
    Dict(dict::DictCommand),
    /// Learn a dictionary of space-time patches from videos with K-SVD
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Train(train::TrainArgs),
    /// Benchmarks of the heavy stages
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Run one of the paper's studies (bump-length, sampling, methods, noise, dictionary, patch-size) and
    /// write tables, plots, montages and the config.
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Study(study::StudyArgs),
    /// Run the whole pipeline on built-in defaults and write the results to a folder.
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Demo(demo::DemoArgs),
    /// Modulator patterns for a prototype: export a mask as modulator frames (or DMD bit planes), read them
    /// back, or write a dot grid for calibration.
    #[command(subcommand)]
    Pattern(pattern::PatternCommand),
    /// Calibrate a modulator prototype from captures: geometry (homography), dark/flat/vignetting, and the
    /// effective mask in sensor coordinates.
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Calibrate(calibrate::CalibrateArgs),
    /// Characterise the optics: field of view, light efficiency, slanted-edge MTF, vignetting.
    #[command(subcommand)]
    Characterize(characterize::CharacterizeCommand),
    /// Write one self-contained HTML page (images inline, no network) from the run records that demo,
    /// reconstruct and study leave: command line, parameters, timings, truth | estimate | error animations,
    /// per-frame PSNR and SSIM plots, study tables and plots.
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Report(report::ReportArgs),
}

/// Runs a parsed command line; returns the exit code for success or a failed check.
pub fn run(cli: Cli) -> Result<ExitCode> {
    crate::budget::install(cli.max_memory);
    match cli.command {
        Command::Mask(c) => mask::run(c),
        Command::Simulate(a) => simulate::run(a).map(|_| ExitCode::SUCCESS),
        Command::Reconstruct(a) => reconstruct::run(*a).map(|_| ExitCode::SUCCESS),
        Command::Eval(a) => eval::run(a).map(|_| ExitCode::SUCCESS),
        Command::Scene(a) => scene::run(a).map(|_| ExitCode::SUCCESS),
        Command::Dict(c) => dict::run(c).map(|_| ExitCode::SUCCESS),
        Command::Train(a) => train::run(a).map(|_| ExitCode::SUCCESS),
        Command::Bench(c) => bench::run(c).map(|_| ExitCode::SUCCESS),
        Command::Study(a) => study::run(a).map(|_| ExitCode::SUCCESS),
        Command::Demo(a) => demo::run(a).map(|_| ExitCode::SUCCESS),
        Command::Pattern(c) => pattern::run(c).map(|_| ExitCode::SUCCESS),
        Command::Calibrate(a) => calibrate::run(a).map(|_| ExitCode::SUCCESS),
        Command::Characterize(c) => characterize::run(c).map(|_| ExitCode::SUCCESS),
        Command::Report(a) => report::run(a).map(|_| ExitCode::SUCCESS),
    }
}

/// Writes a video to `path` by its extension: `.npy`, `.tif`/`.tiff` (f32 stack), `.gif`, or a folder of PNG
/// frames otherwise.
pub(crate) fn save_video(path: &std::path::Path, video: ndarray::ArrayView3<f32>) -> Result<()> {
    use anyhow::Context;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("npy") => codedcam_io::save_npy(path, &video),
        Some("tif" | "tiff") => codedcam_io::save_tiff(path, &video),
        Some("gif") => codedcam_io::save_gif(path, &[video], 8),
        _ => codedcam_io::save_png_frames(path, video, codedcam_io::BitDepth::Eight),
    }
    .with_context(|| format!("writing {}", path.display()))
}

/// Writes a colour video `(T, H, W, 3)` to `path` by its extension: `.npy`, `.gif`, or a folder of RGB PNG
/// frames otherwise.
pub(crate) fn save_colour_video(
    path: &std::path::Path,
    video: ndarray::ArrayView4<f32>,
) -> Result<()> {
    use anyhow::Context;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("npy") => codedcam_io::save_npy(path, &video),
        Some("gif") => codedcam_io::colour::write_gif(path, &[video], 8),
        _ => codedcam_io::colour::write_frames(path, video, codedcam_io::BitDepth::Eight),
    }
    .with_context(|| format!("writing {}", path.display()))
}

/// Whether a path names a TIFF file (`.tif`, `.tiff`, any case).
pub(crate) fn is_tiff(path: &std::path::Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("tif") || e.eq_ignore_ascii_case("tiff"))
}

/// Checks that rendering or holding `copies` videos of `(t, h, w)` f32 fits the memory budget.
pub(crate) fn check_video_memory(
    what: &str,
    (t, h, w): (usize, usize, usize),
    copies: usize,
) -> Result<()> {
    crate::budget::check(
        &format!("{what} ({t} x {h} x {w}, T x H x W)"),
        crate::budget::bytes(&[t, h, w, copies], 4),
    )
}

/// Writes a text file atomically (temporary file, then rename).
pub(crate) fn write_text(path: &std::path::Path, text: &str) -> Result<()> {
    use anyhow::Context;
    codedcam_io::atomic::write_file(path, |w| {
        w.write_all(text.as_bytes())
            .map_err(|e| codedcam_io::Error::io(path, "cannot write", e))
    })
    .with_context(|| format!("writing {}", path.display()))
}

/// One output of a command, checked before any work and staged: write it to [`Output::path`], then
/// [`Output::commit`] renames it into place (a failure or an interruption before leaves nothing).
pub(crate) struct Output {
    set: codedcam_io::atomic::Outputs,
    /// Where to write the output (a file of the target's name in a staging folder beside it).
    pub path: std::path::PathBuf,
    flag: String,
}

impl Output {
    /// A file output given by `flag` (e.g. "-o").
    pub fn file(target: &std::path::Path, flag: &str) -> Result<Self> {
        use anyhow::Context;
        let mut set = codedcam_io::atomic::Outputs::new();
        let path = set
            .file(target)
            .with_context(|| format!("the output {flag} {}", target.display()))?;
        Ok(Output {
            set,
            path,
            flag: flag.to_string(),
        })
    }

    /// A video output (see [`save_video`]): a file for `.npy`, `.tif`/`.tiff` and `.gif`, a folder of PNG
    /// frames otherwise.
    pub fn video(target: &std::path::Path, flag: &str) -> Result<Self> {
        use anyhow::Context;
        let ext = target
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        if matches!(ext.as_deref(), Some("npy" | "gif" | "tif" | "tiff")) {
            return Self::file(target, flag);
        }
        let mut set = codedcam_io::atomic::Outputs::new();
        let path = set
            .folder(target)
            .with_context(|| format!("the output {flag} {}", target.display()))?;
        Ok(Output {
            set,
            path,
            flag: flag.to_string(),
        })
    }

    /// A folder output given by `flag` (see [`codedcam_io::atomic::Outputs::folder`]).
    pub fn folder(target: &std::path::Path, flag: &str) -> Result<Self> {
        use anyhow::Context;
        let mut set = codedcam_io::atomic::Outputs::new();
        let path = set
            .folder(target)
            .with_context(|| format!("the output {flag} {}", target.display()))?;
        Ok(Output {
            set,
            path,
            flag: flag.to_string(),
        })
    }

    /// Renames the written output into place.
    pub fn commit(self) -> Result<()> {
        use anyhow::Context;
        let flag = self.flag;
        self.set
            .commit()
            .with_context(|| format!("putting the output ({flag}) in place"))
    }
}
