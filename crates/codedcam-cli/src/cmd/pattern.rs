//! `codedcam pattern`: modulator patterns for a prototype (export, import back, dot grid for calibration).

use super::capture::{parse_pair, parse_xy, read_rgb_png, write_json, write_rgb_png};
use anyhow::{bail, Context, Result};
use codedcam::prototype::{
    extract_mask, modulator_frames, pack_bitplanes, unpack_bitplanes, DotGrid, ModulatorTiming,
    PatternFormat, PatternManifest, Placement,
};
use ndarray::{Array3, Array4, Axis};
use std::path::{Path, PathBuf};

/// Modulator patterns: one binary image per sub-frame (or 24 bit planes per RGB image) and a manifest.
#[derive(Debug, clap::Subcommand)]
pub enum PatternCommand {
    /// Export a mask (T, H, W) as modulator frames plus `manifest.json` (sub-frame period, sub-frames per
    /// exposure, trigger order).
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Export(ExportArgs),
    /// Read an exported pattern folder back into a mask `.npy` (checks the round trip).
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Import(ImportArgs),
    /// Write a dot grid for geometric calibration as a binary PNG at the modulator's resolution.
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Grid(GridArgs),
}

/// `pattern export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The mask: `.npy`, `.mat` or a folder of PNG frames, binary, (T, H, W).
    mask: PathBuf,
    /// Modulator sub-frame rate, Hz (e.g. 1000).
    #[arg(long, value_name = "HZ")]
    rate: f64,
    /// Camera exposure, milliseconds; must equal T sub-frame periods (e.g. 18 at 1000 Hz for T = 18).
    #[arg(long, value_name = "MS")]
    exposure: f64,
    /// `png`: one 8-bit grey image per sub-frame (0 / 255); `bitplanes`: 24 binary planes per 8-bit RGB
    /// image (plane p: image p / 24, channel r, g, b = (p mod 24) / 8, bit p mod 8, least significant first).
    #[arg(long, default_value = "png", value_name = "png|bitplanes")]
    format: String,
    /// Invert every modulator pixel (for modulators whose "on" state sends light away from the camera).
    #[arg(long)]
    invert: bool,
    /// Modulator resolution in pixels, WxH (default: the mask's size).
    #[arg(long, value_name = "WxH")]
    resolution: Option<String>,
    /// Position of the mask's top-left pixel on the modulator, pixels.
    #[arg(long, default_value = "0,0", value_name = "X,Y")]
    offset: String,
    /// Variable name inside a `.mat` file.
    #[arg(long)]
    var: Option<String>,
    /// Output folder (created; must not exist, or be empty).
    #[arg(short, long, value_name = "DIR")]
    output: PathBuf,
}

/// `pattern import`.
#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// A folder written by `pattern export` (with its `manifest.json`).
    dir: PathBuf,
    /// Output mask `.npy`, (T, H, W) u8.
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
}

/// `pattern grid`.
#[derive(Debug, clap::Args)]
pub struct GridArgs {
    /// Modulator resolution in pixels, WxH.
    #[arg(long, value_name = "WxH")]
    resolution: String,
    /// Rows of dots.
    #[arg(long)]
    rows: usize,
    /// Columns of dots.
    #[arg(long)]
    cols: usize,
    /// Distance between dot centres, modulator pixels.
    #[arg(long, value_name = "PX")]
    pitch: usize,
    /// Centre of the top-left dot, modulator pixels.
    #[arg(long, value_name = "X,Y")]
    origin: String,
    /// Dot radius, modulator pixels.
    #[arg(long, value_name = "PX")]
    radius: f64,
    /// Invert the image (for modulators whose "on" state sends light away).
    #[arg(long)]
    invert: bool,
    /// Output PNG.
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
}

/// Runs `codedcam pattern`.
pub fn run(c: PatternCommand) -> Result<()> {
    match c {
        PatternCommand::Export(a) => export(&a),
        PatternCommand::Import(a) => import(&a),
        PatternCommand::Grid(a) => grid(&a),
    }
}

fn export(a: &ExportArgs) -> Result<()> {
    let out = super::Output::folder(&a.output, "-o")?;
    let mask = codedcam_io::load_mask(&a.mask, a.var.as_deref())
        .with_context(|| format!("reading the mask {}", a.mask.display()))?;
    let format: PatternFormat = a.format.parse().context("--format")?;
    let resolution = a
        .resolution
        .as_deref()
        .map(|s| parse_pair::<usize>(s, "--resolution", "the modulator resolution in pixels"))
        .transpose()?;
    let placement = Placement {
        resolution,
        offset: parse_xy(&a.offset, "--offset")?,
        invert: a.invert,
    };
    let timing = ModulatorTiming {
        rate_hz: a.rate,
        exposure_ms: a.exposure,
    };
    let manifest = PatternManifest::new(timing, placement, mask.dim(), format)
        .context("the mask does not fit this modulator timing or placement (--rate, --exposure, --resolution, --offset)")?;
    let frames =
        modulator_frames(&mask, &placement).context("placing the mask on the modulator")?;
    codedcam_io::atomic::write_dir(&out.path, |tmp| {
        write_patterns(tmp, &frames, &manifest).map_err(|e| {
            codedcam_io::Error::new(codedcam_io::ErrorKind::Encoding, tmp, format!("{e:#}"))
        })
    })
    .with_context(|| format!("writing the pattern folder {}", a.output.display()))?;
    out.commit()
}

pub(crate) fn write_patterns(
    dir: &Path,
    frames: &Array3<u8>,
    manifest: &PatternManifest,
) -> Result<()> {
    match manifest.format {
        PatternFormat::Png => {
            for (f, name) in frames.outer_iter().zip(&manifest.files) {
                codedcam_io::save_png(
                    dir.join(name),
                    f.mapv(f32::from).view(),
                    codedcam_io::BitDepth::Eight,
                )?;
            }
        }
        PatternFormat::Bitplanes => {
            let images = pack_bitplanes(frames.view())?;
            for (img, name) in images.outer_iter().zip(&manifest.files) {
                write_rgb_png(&dir.join(name), img)?;
            }
        }
    }
    write_json(&dir.join("manifest.json"), manifest)
}

fn import(a: &ImportArgs) -> Result<()> {
    let out = super::Output::file(&a.output, "-o")?;
    let mask = read_patterns(&a.dir)?;
    codedcam_io::save_npy(&out.path, &mask)
        .with_context(|| format!("writing {}", a.output.display()))?;
    out.commit()
}

/// Reads a pattern folder that `pattern export` (or another program) wrote: its `manifest.json`, checked
/// (see [`PatternManifest::check`]) and its working set budgeted before any image is read, then the images,
/// each of the size the manifest says; returns the mask `(T, H, W)` cut out of the modulator frames.
pub(crate) fn read_patterns(dir: &Path) -> Result<Array3<u8>> {
    let mpath = dir.join("manifest.json");
    let text =
        std::fs::read_to_string(&mpath).with_context(|| format!("reading {}", mpath.display()))?;
    let m: PatternManifest =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", mpath.display()))?;
    m.check()
        .with_context(|| format!("{}: not a valid pattern manifest", mpath.display()))?;
    let (mw, mh) = m.resolution;
    let t = m.subframes_per_exposure;
    // The modulator frames (u8), the decoded images (RGB u8 for bit planes) and the mask cut out of them.
    let images = match m.format {
        PatternFormat::Png => 0,
        PatternFormat::Bitplanes => m.files.len(),
    };
    crate::budget::check(
        &format!(
            "the {t} sub-frames of {mw}x{mh} pixels that {} describes",
            mpath.display()
        ),
        crate::budget::bytes(&[t, mh, mw], 2) + crate::budget::bytes(&[images, mh, mw], 3),
    )?;
    let frames: Array3<u8> = match m.format {
        PatternFormat::Png => {
            let mut out = Array3::<u8>::zeros((t, mh, mw));
            for (k, name) in m.files.iter().enumerate() {
                let p = dir.join(name);
                let img = codedcam_io::png_frames::read_png(&p)
                    .with_context(|| format!("reading {}", p.display()))?;
                let codedcam_io::Array::U8(img) = img else {
                    bail!("{}: expected an 8-bit grey PNG", p.display())
                };
                if img.shape() != [mh, mw] {
                    bail!(
                        "{}: expected {mw}x{mh} pixels as the manifest says, got {:?}",
                        p.display(),
                        img.shape()
                    );
                }
                out.index_axis_mut(Axis(0), k)
                    .assign(&img.into_dimensionality::<ndarray::Ix2>()?);
            }
            out
        }
        PatternFormat::Bitplanes => {
            let mut images = Array4::<u8>::zeros((m.files.len(), mh, mw, 3));
            for (k, name) in m.files.iter().enumerate() {
                let img = read_rgb_png(&dir.join(name))?;
                if img.dim() != (mh, mw, 3) {
                    bail!(
                        "{}: expected {mw}x{mh} RGB pixels as the manifest says",
                        dir.join(name).display()
                    );
                }
                images.index_axis_mut(Axis(0), k).assign(&img);
            }
            unpack_bitplanes(images.view(), t)?
        }
    };
    let placement = Placement {
        resolution: Some(m.resolution),
        offset: m.offset,
        invert: m.invert,
    };
    Ok(extract_mask(
        frames.view(),
        &placement,
        m.mask_size.1,
        m.mask_size.0,
    )?)
}

fn grid(a: &GridArgs) -> Result<()> {
    let (w, h) = parse_pair::<usize>(
        &a.resolution,
        "--resolution",
        "the modulator resolution in pixels",
    )?;
    let g = DotGrid {
        rows: a.rows,
        cols: a.cols,
        pitch: a.pitch,
        origin: parse_xy(&a.origin, "--origin")?,
        radius: a.radius,
    };
    let out = super::Output::file(&a.output, "-o")?;
    crate::budget::check(
        &format!("a {w}x{h} dot grid (--resolution)"),
        crate::budget::bytes(&[w, h], 1 + 4 + 1),
    )?;
    let img = g
        .render(h, w)
        .context("the dot grid (--rows, --cols, --pitch, --origin, --radius)")?;
    let img = if a.invert { img.mapv(|v| 1 - v) } else { img };
    codedcam_io::save_png(
        &out.path,
        img.mapv(f32::from).view(),
        codedcam_io::BitDepth::Eight,
    )
    .with_context(|| format!("writing {}", a.output.display()))?;
    out.commit()
}
