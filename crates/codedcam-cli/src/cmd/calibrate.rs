//! `codedcam calibrate`: geometric and photometric calibration of a modulator prototype from captures.

use super::capture::{load_frame, load_stack, parse_xy, write_json};
use crate::out::outln;
use anyhow::{Context, Result};
use codedcam::prototype::{
    calibrate, CalibrationCaptures, CalibrationParams, DotGrid, PhotometricParams,
};
use std::path::PathBuf;

/// Estimates the modulator → sensor homography (with its residual in pixels), the dark level, flat field
/// and vignetting, and the effective mask in sensor coordinates (real-valued in [0, 1]) from: a dark frame,
/// a flat white field with all modulator pixels on, one capture per sub-frame pattern on the white field,
/// and a capture of the dot grid written by `codedcam pattern grid`. All captures must share one
/// resolution; 8-bit, 16-bit (with `--bits`) and float [0, 1] images are accepted, and a 3-D stack given
/// for a single capture is averaged.
///
/// Writes to the output folder: `effective_mask.npy` (T, H, W) f32, `dark.npy` and `flat.npy` (H, W) f32 in
/// [0, 1] of full scale (for normalising coded captures: `T · (raw − dark) / (flat − dark)`),
/// `vignetting.npy` (H, W) relative to the centre, and `calibration.json` (homography, residuals, clipping,
/// vignetting profile).
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// Dark frame (light blocked).
    #[arg(long, value_name = "FILE")]
    dark: PathBuf,
    /// Flat white field, all modulator pixels on.
    #[arg(long, value_name = "FILE")]
    flat: PathBuf,
    /// Captures of each sub-frame pattern on the white field: a folder of PNG frames or a (T, H, W) array.
    #[arg(long, value_name = "PATH")]
    patterns: PathBuf,
    /// Capture of the displayed dot grid on the white field.
    #[arg(long, value_name = "FILE")]
    grid: PathBuf,
    /// Rows of dots in the displayed grid.
    #[arg(long)]
    grid_rows: usize,
    /// Columns of dots in the displayed grid.
    #[arg(long)]
    grid_cols: usize,
    /// Distance between dot centres, modulator pixels.
    #[arg(long, value_name = "PX")]
    grid_pitch: usize,
    /// Centre of the top-left dot, modulator pixels.
    #[arg(long, value_name = "X,Y")]
    grid_origin: String,
    /// Dot radius, modulator pixels.
    #[arg(long, value_name = "PX")]
    grid_radius: f64,
    /// Bits per sample of 16-bit raw captures (8 to 16; e.g. 12 for a 12-bit sensor stored in 16 bits).
    #[arg(long, value_name = "BITS")]
    bits: Option<u32>,
    /// Rings of the vignetting profile.
    #[arg(long, default_value_t = 32)]
    vignetting_bins: usize,
    /// Print the calibration summary as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Output folder.
    #[arg(short, long, value_name = "DIR")]
    output: PathBuf,
}

/// Runs `codedcam calibrate`.
pub fn run(a: CalibrateArgs) -> Result<()> {
    let out = super::Output::folder(&a.output, "-o")?;
    use crate::budget::{bytes, check};
    // What the flags alone ask for: the dot list of the grid and the vignetting profile.
    check(
        &format!(
            "a {}x{} dot grid (--grid-rows, --grid-cols) and {} vignetting bins (--vignetting-bins)",
            a.grid_rows, a.grid_cols, a.vignetting_bins
        ),
        bytes(&[a.grid_rows, a.grid_cols], 64) + bytes(&[a.vignetting_bins], 32),
    )?;
    let dark = load_frame(&a.dark, a.bits, "--dark")?;
    let flat = load_frame(&a.flat, a.bits, "--flat")?;
    let patterns = load_stack(&a.patterns, a.bits, "--patterns")?;
    let gridc = load_frame(&a.grid, a.bits, "--grid")?;
    // The working set of the calibration: the pattern stack's normalised and warped copies and the effective
    // mask (f32), a dozen sensor-size images (photometry, vignetting, the grid's detection), on top of the
    // inputs already read.
    let (t, ph, pw) = patterns.dim();
    let (h, w) = dark.dim();
    check(
        &format!("calibrating {t} pattern captures of {pw}x{ph} pixels and {w}x{h} sensor images"),
        bytes(&[t, ph, pw], 4 * 3) + bytes(&[h, w], 4 * 12),
    )?;
    let grid = DotGrid {
        rows: a.grid_rows,
        cols: a.grid_cols,
        pitch: a.grid_pitch,
        origin: parse_xy(&a.grid_origin, "--grid-origin")?,
        radius: a.grid_radius,
    };
    let params = CalibrationParams {
        grid,
        photometric: PhotometricParams::default(),
        vignetting_bins: a.vignetting_bins,
    };
    let caps = CalibrationCaptures {
        dark: dark.view(),
        flat: flat.view(),
        patterns: patterns.view(),
        grid: gridc.view(),
    };
    let cal = calibrate(&caps, &params)
        .context("calibrating from --dark, --flat, --patterns and --grid")?;
    let (unlit, saturated) = cal.photometric.defects();
    let summary = serde_json::json!({
        "homography": cal.geometry.homography.matrix(),
        "residual_rms_px": cal.geometry.rms_px,
        "residual_max_px": cal.geometry.max_px,
        "dots": cal.geometry.points,
        "subframes": cal.effective_mask.dim().0,
        "sensor_size": [dark.dim().1, dark.dim().0],
        "clipped_mask_values": cal.clipped,
        "unlit_pixels": unlit,
        "saturated_flat_pixels": saturated,
        "vignetting": cal.vignetting,
    });
    let flat_out = &cal.photometric.dark() + &cal.photometric.span();
    codedcam_io::atomic::write_dir(&out.path, |tmp| {
        codedcam_io::save_npy(tmp.join("effective_mask.npy"), &cal.effective_mask)?;
        codedcam_io::save_npy(tmp.join("dark.npy"), &cal.photometric.dark())?;
        codedcam_io::save_npy(tmp.join("flat.npy"), &flat_out)?;
        codedcam_io::save_npy(tmp.join("vignetting.npy"), &cal.vignetting.map)?;
        write_json(&tmp.join("calibration.json"), &summary).map_err(|e| {
            codedcam_io::Error::new(codedcam_io::ErrorKind::Encoding, tmp, format!("{e:#}"))
        })
    })
    .with_context(|| format!("writing the calibration folder {}", a.output.display()))?;
    out.commit()?;
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&summary)?)?;
    } else {
        outln!(
            "homography residual {:.3} px RMS ({:.3} px max) over {} dots; {} sub-frames of effective mask, {} values clipped; vignetting corner/centre {:.3}",
            cal.geometry.rms_px, cal.geometry.max_px, cal.geometry.points, cal.effective_mask.dim().0, cal.clipped, cal.vignetting.corner_ratio
        )?;
    }
    Ok(())
}
