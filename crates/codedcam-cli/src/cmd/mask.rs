use crate::out::outln;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use codedcam::shutter::{check_f32, ConstraintCheck, ShutterKind, ShutterSpec};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Subcommand)]
pub enum MaskCommand {
    /// Generate a binary shutter mask (T, H, W) of one of the paper's sampling functions, as .npy (u8 0/1).
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Generate(GenerateArgs),
    /// Check a mask against the sensor's constraints: binary, one bump per pixel, one bump length for all
    /// pixels, every M x M window covering all T sub-frames. Exit code 0 when all hold, 1 when one does not,
    /// 2 on an error.
    #[command(after_help = crate::cmd::EXIT_CODES_CHECK)]
    Check(CheckArgs),
}

/// Shutter flags shared by `mask generate` and `simulate`.
#[derive(Debug, Args, Clone)]
pub struct ShutterArgs {
    /// Bump length L in sub-frames (pixel-bump, rolling; slot length hint for coded-rolling)
    /// [default: max(2, T/9)]
    #[arg(long, value_name = "L")]
    pub bump: Option<usize>,
    /// Window size M in pixels of the pixel-bump coverage rule (every M x M window covers all T sub-frames)
    #[arg(long, value_name = "M", default_value_t = codedcam::shutter::DEFAULT_PATCH)]
    pub patch: usize,
    /// Block side b in pixels for grid (2, 3, 4, 8), or the number of interlaced sub-images K for
    /// coded-rolling [default: grid 4 when 16 divides T, else 3; coded-rolling: the divisor of T <= 7 whose
    /// slot T/K is closest to L]
    #[arg(long, value_name = "N")]
    pub order: Option<usize>,
    /// Random seed (the same seed gives the same mask)
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
}

impl ShutterArgs {
    pub fn spec(&self, kind: ShutterKind, frames: usize) -> ShutterSpec {
        ShutterSpec {
            kind,
            frames,
            bump: self.bump,
            patch: Some(self.patch),
            order: self.order,
        }
    }
}

#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// Sampling function: global, flutter, rolling, coded-rolling, grid, pixel-bump (the paper's six), or
    /// the baselines' thin-out and bernoulli
    #[arg(value_name = "KIND")]
    kind: ShutterKind,
    /// Sub-frames per coded image, T
    #[arg(long, value_name = "T")]
    frames: usize,
    /// Sensor height H in pixels
    #[arg(long, value_name = "H")]
    height: usize,
    /// Sensor width W in pixels
    #[arg(long, value_name = "W")]
    width: usize,
    #[command(flatten)]
    shutter: ShutterArgs,
    /// Output mask file, u8 0/1, shape (T, H, W): .npy, or .tif/.tiff (a stack of T pages)
    #[arg(short, long, value_name = "MASK.npy")]
    output: PathBuf,
}

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Mask file (.npy, .tif, .mat with --var, or a folder of PNG frames)
    #[arg(value_name = "MASK")]
    mask: PathBuf,
    /// Variable name inside a .mat file
    #[arg(long, value_name = "NAME")]
    var: Option<String>,
    /// Required bump length L in sub-frames [default: the most common bump length in the mask]
    #[arg(long, value_name = "L")]
    bump: Option<usize>,
    /// Window size M in pixels for the coverage check
    #[arg(long, value_name = "M", default_value_t = codedcam::shutter::DEFAULT_PATCH)]
    patch: usize,
    /// Print the report as one JSON object
    #[arg(long)]
    json: bool,
}

pub fn run(cmd: MaskCommand) -> Result<ExitCode> {
    match cmd {
        MaskCommand::Generate(a) => {
            let out = super::Output::file(&a.output, "-o")?;
            // The u8 mask and the generators' f32 working arrays.
            crate::budget::check(
                &format!(
                    "a {} x {} x {} mask (--frames / --height / --width)",
                    a.frames, a.height, a.width
                ),
                crate::budget::bytes(&[a.frames, a.height, a.width], 1 + 2 * 4),
            )?;
            let spec = a.shutter.spec(a.kind, a.frames);
            let mask = spec
                .generate(a.height, a.width, a.shutter.seed)
                .with_context(|| format!("generating a {} mask", a.kind))?;
            if super::is_tiff(&a.output) {
                codedcam_io::save_tiff(&out.path, &mask)
            } else {
                codedcam_io::save_npy(&out.path, &mask)
            }
            .with_context(|| format!("writing {}", a.output.display()))?;
            out.commit()?;
            Ok(ExitCode::SUCCESS)
        }
        MaskCommand::Check(a) => {
            if a.patch == 0 {
                bail!("--patch must be at least 1 pixel, got 0");
            }
            if a.bump == Some(0) {
                bail!("--bump must be at least 1 sub-frame, got 0");
            }
            // Read exactly as the loaders do: 0/1 data, black-and-white PNG frames (0/255), or a measured
            // mask in [0, 1]; anything else (NaN, values outside [0, 1], another rank) is bad input.
            let mask = crate::input::mask(&a.mask, a.var.as_deref(), "MASK")?;
            let raw = match mask {
                codedcam::sensing::Mask::Binary(m) => m.mapv(f32::from),
                codedcam::sensing::Mask::Real(m) => m,
            };
            let (t, h, w) = raw.dim();
            if raw.is_empty() {
                bail!("{}: the mask is empty (MASK)", a.mask.display());
            }
            if let Some(l) = a.bump
                && l > t
            {
                bail!("--bump {l} is longer than the mask's {t} sub-frames");
            }
            if a.patch > h.min(w) {
                bail!(
                    "--patch {} is larger than the mask's {h} x {w} pixels (H x W)",
                    a.patch
                );
            }
            let report = check_f32(raw.view(), a.bump, Some(a.patch));
            if a.json {
                outln!("{}", serde_json::to_string_pretty(&report)?)?;
            } else {
                let [t, h, w] = report.shape;
                outln!("mask {} ({t} x {h} x {w})", a.mask.display())?;
                let line = |name: &str, c: &ConstraintCheck| {
                    let status = if c.holds { "ok  " } else { "FAIL" };
                    let count = if c.holds {
                        String::new()
                    } else {
                        format!(" ({} of {} violate)", c.violations, c.checked)
                    };
                    outln!("  {status} {name:<20} {}{count}", c.detail)
                };
                line("binary", &report.binary)?;
                line("single bump", &report.single_bump)?;
                line("one bump length", &report.uniform_bump_length)?;
                line(&format!("coverage {0}x{0}", report.patch), &report.coverage)?;
            }
            Ok(if report.all_hold() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
    }
}
