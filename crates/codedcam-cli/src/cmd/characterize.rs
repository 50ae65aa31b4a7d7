//! `codedcam characterize`: field of view, light efficiency, slanted-edge MTF and vignetting (paper, Sec. 7.3).

use super::capture::{load_frame, parse_pair, write_rgb_png};
use crate::out::outln;
use anyhow::{Context, Result};
use codedcam::prototype::{
    field_of_view, light_efficiency, mtf_plot, slanted_edge_mtf, vignetting_map, MtfParams, Region,
};
use std::path::{Path, PathBuf};

/// Characterises the prototype's optics.
#[derive(Debug, clap::Subcommand)]
pub enum CharacterizeCommand {
    /// Field of view from the sensor size and the focal length (paper, Eq. 4: 2 atan(d / 2f)).
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Fov(FovArgs),
    /// Light efficiency of the modulator path from two flat-field captures, with and without it.
    #[command(after_help = crate::cmd::EXIT_CODES)]
    LightEfficiency(LightArgs),
    /// MTF by the slanted-edge method (ISO 12233 e-SFR): frequency in cycles per pixel, MTF50, MTF at Nyquist.
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Mtf(MtfArgs),
    /// Vignetting map and radial fall-off profile of a flat field.
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Vignetting(VignettingArgs),
}

/// `characterize fov`.
#[derive(Debug, clap::Args)]
pub struct FovArgs {
    /// Sensor width x height, millimetres (e.g. 8.8x6.6 for a 2/3-inch sensor).
    #[arg(long, value_name = "WxH")]
    sensor_size: String,
    /// Focal length of the lens, millimetres.
    #[arg(long, value_name = "MM")]
    focal_length: f64,
    /// Print JSON (`horizontal_deg`, `vertical_deg`, `diagonal_deg`).
    #[arg(long)]
    json: bool,
}

/// `characterize light-efficiency`.
#[derive(Debug, clap::Args)]
pub struct LightArgs {
    /// Flat field captured through the modulator path (all modulator pixels on).
    #[arg(long = "with", value_name = "FILE")]
    with_path: PathBuf,
    /// Flat field of the same scene and exposure captured without the modulator path.
    #[arg(long = "without", value_name = "FILE")]
    without_path: PathBuf,
    /// Dark frame subtracted from both.
    #[arg(long, value_name = "FILE")]
    dark: Option<PathBuf>,
    /// Bits per sample of 16-bit raw captures.
    #[arg(long, value_name = "BITS")]
    bits: Option<u32>,
    /// Print JSON (`ratio`, `with_mean`, `without_mean`).
    #[arg(long)]
    json: bool,
}

/// `characterize mtf`.
#[derive(Debug, clap::Args)]
pub struct MtfArgs {
    /// Image of a straight dark/light edge tilted 2–10° from the pixel columns or rows.
    edge: PathBuf,
    /// Region holding the edge, pixels X,Y,W,H (repeat for several, e.g. the centre and the corners).
    #[arg(long, value_name = "X,Y,W,H")]
    region: Vec<String>,
    /// Write the MTF curve as a PNG line plot (frequency 0–1 cycle/pixel across, MTF 0–1.1 up; Nyquist
    /// dashed red, MTF 0.5 dashed grey); with several regions `_<k>` is added before the extension.
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Bits per sample of a 16-bit raw image.
    #[arg(long, value_name = "BITS")]
    bits: Option<u32>,
    /// Print JSON (`frequency` in cycles/pixel, `mtf`, `mtf50`, `mtf_nyquist`, `edge_angle_deg`); an array
    /// with several regions.
    #[arg(long)]
    json: bool,
}

/// `characterize vignetting`.
#[derive(Debug, clap::Args)]
pub struct VignettingArgs {
    /// Flat field (uniform white scene).
    flat: PathBuf,
    /// Dark frame to subtract.
    #[arg(long, value_name = "FILE")]
    dark: Option<PathBuf>,
    /// Rings of the radial profile.
    #[arg(long, default_value_t = 32)]
    bins: usize,
    /// Write the map (H, W) f32, relative to the centre, as `.npy`.
    #[arg(long, value_name = "FILE")]
    map: Option<PathBuf>,
    /// Bits per sample of 16-bit raw captures.
    #[arg(long, value_name = "BITS")]
    bits: Option<u32>,
    /// Print JSON (`profile`, `corner_ratio`, `min_ratio`).
    #[arg(long)]
    json: bool,
}

/// Runs `codedcam characterize`.
pub fn run(c: CharacterizeCommand) -> Result<()> {
    match &c {
        CharacterizeCommand::Fov(a) => {
            let (w, h) =
                parse_pair::<f64>(&a.sensor_size, "--sensor-size", "the sensor size in mm")?;
            let f =
                field_of_view(w, h, a.focal_length).context("--sensor-size / --focal-length")?;
            if a.json {
                outln!("{}", serde_json::to_string_pretty(&f)?)?;
            } else {
                outln!(
                    "field of view: {:.2} x {:.2} degrees ({:.2} diagonal)",
                    f.horizontal_deg,
                    f.vertical_deg,
                    f.diagonal_deg
                )?;
            }
        }
        CharacterizeCommand::LightEfficiency(a) => {
            let with = load_frame(&a.with_path, a.bits, "--with")?;
            let without = load_frame(&a.without_path, a.bits, "--without")?;
            frames_budget("comparing --with and --without", with.dim(), 4)?;
            let dark = a
                .dark
                .as_deref()
                .map(|p| load_frame(p, a.bits, "--dark"))
                .transpose()?;
            let e = light_efficiency(with.view(), without.view(), dark.as_ref().map(|d| d.view()))
                .context("comparing --with and --without")?;
            if a.json {
                outln!("{}", serde_json::to_string_pretty(&e)?)?;
            } else {
                outln!(
                    "light efficiency: {:.2} % ({:.4} / {:.4} of full scale)",
                    100.0 * e.ratio,
                    e.with_mean,
                    e.without_mean
                )?;
            }
        }
        CharacterizeCommand::Mtf(a) => mtf(a)?,
        CharacterizeCommand::Vignetting(a) => {
            crate::budget::check(
                &format!("{} vignetting bins (--bins)", a.bins),
                crate::budget::bytes(&[a.bins], 32),
            )?;
            let flat = load_frame(&a.flat, a.bits, "flat field")?;
            frames_budget("the vignetting map of the flat field", flat.dim(), 4)?;
            let flat = match &a.dark {
                Some(p) => {
                    let d = load_frame(p, a.bits, "--dark")?;
                    anyhow::ensure!(d.dim() == flat.dim(), "--dark {} is {:?} pixels, the flat field {:?}; capture both at the same resolution", p.display(), d.dim(), flat.dim());
                    &flat - &d
                }
                None => flat,
            };
            let v = vignetting_map(flat.view(), a.bins).context("the flat field")?;
            if let Some(p) = &a.map {
                codedcam_io::save_npy(p, &v.map)
                    .with_context(|| format!("writing --map {}", p.display()))?;
            }
            if a.json {
                outln!("{}", serde_json::to_string_pretty(&v)?)?;
            } else {
                outln!(
                    "vignetting: corners at {:.1} % of the centre, minimum {:.1} %",
                    100.0 * v.corner_ratio,
                    100.0 * v.min_ratio
                )?;
            }
        }
    }
    Ok(())
}

fn mtf(a: &MtfArgs) -> Result<()> {
    let img = load_frame(&a.edge, a.bits, "edge image")?;
    // Per region: the cut-out, the 4x oversampled edge spread function and its derivative, a 640 x 480 plot.
    frames_budget("measuring the MTF of the edge image", img.dim(), 6)?;
    let regions: Vec<Option<Region>> = if a.region.is_empty() {
        vec![None]
    } else {
        a.region
            .iter()
            .map(|s| s.parse::<Region>().map(Some).context("--region"))
            .collect::<Result<_>>()?
    };
    // Every plot is checked before any work and written all together.
    let mut plots = codedcam_io::atomic::Outputs::new();
    let mut staged = vec![];
    if let Some(p) = &a.plot {
        for k in 0..regions.len() {
            let path = if regions.len() > 1 {
                suffixed(p, k)
            } else {
                p.clone()
            };
            staged.push(
                plots
                    .file(&path)
                    .with_context(|| format!("--plot {}", path.display()))?,
            );
        }
    }
    let mut out = Vec::new();
    for (k, r) in regions.iter().enumerate() {
        let what = match r {
            Some(r) => format!(
                "region {},{},{},{} of {}",
                r.x,
                r.y,
                r.width,
                r.height,
                a.edge.display()
            ),
            None => a.edge.display().to_string(),
        };
        let res = slanted_edge_mtf(img.view(), *r, &MtfParams::default())
            .with_context(|| format!("measuring the MTF of {what}"))?;
        if let Some(path) = staged.get(k) {
            write_rgb_png(path, mtf_plot(&res, 640, 480)?.view())
                .with_context(|| format!("--plot (region {k})"))?;
        }
        if !a.json {
            outln!(
                "{what}: edge at {:.2} degrees, MTF50 {}, MTF at Nyquist {:.3}",
                res.edge_angle_deg,
                res.mtf50.map_or("above range".to_string(), |f| format!(
                    "{f:.3} cycles/pixel"
                )),
                res.mtf_nyquist
            )?;
        }
        out.push(serde_json::json!({
            "region": r,
            "frequency": res.frequency,
            "mtf": res.mtf,
            "mtf50": res.mtf50,
            "mtf_nyquist": res.mtf_nyquist,
            "edge_angle_deg": res.edge_angle_deg,
            "vertical_edge": res.vertical_edge,
        }));
    }
    plots
        .commit()
        .context("putting the plots in place (--plot)")?;
    if a.json {
        let v = if out.len() == 1 {
            out.remove(0)
        } else {
            serde_json::Value::Array(out)
        };
        outln!("{}", serde_json::to_string_pretty(&v)?)?;
    }
    Ok(())
}

/// Checks that `copies` f32 images of `dim` fit the memory budget (the working set of a measurement on
/// captures already read).
fn frames_budget(what: &str, dim: (usize, usize), copies: usize) -> Result<()> {
    crate::budget::check(
        &format!("{what} ({}x{} pixels)", dim.1, dim.0),
        crate::budget::bytes(&[dim.0, dim.1], 4 * copies),
    )
}

fn suffixed(p: &Path, k: usize) -> PathBuf {
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match p.extension() {
        Some(e) => format!("{stem}_{k}.{}", e.to_string_lossy()),
        None => format!("{stem}_{k}"),
    };
    p.with_file_name(name)
}
