use crate::input;
use crate::out::outln;
use anyhow::{Context, Result};
use clap::Args;

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Ground-truth video (T, H, W) in [0, 1]: .npy, PNG frame folder, .mat (with --var), scene:NAME
    #[arg(value_name = "TRUTH")]
    truth: String,
    /// Estimated video of the same shape
    #[arg(value_name = "ESTIMATE")]
    estimate: String,
    /// Variable name inside .mat files (both inputs)
    #[arg(long, value_name = "NAME")]
    var: Option<String>,
    /// Colour videos (T, H, W, 3) (.npy, folders of RGB PNG frames; scene:NAME renders in colour): PSNR and
    /// RMSE over all three channels, SSIM per channel averaged
    #[arg(long)]
    colour: bool,
    /// Print one JSON object with keys psnr, ssim, rmse (means), psnr_volume, rmse_volume and per_frame
    #[arg(long)]
    json: bool,
}

pub fn run(a: EvalArgs) -> Result<()> {
    let report = if a.colour {
        let load = |spec: &str, flag: &str| {
            codedcam_io::inputs::load_colour_video_spec(spec, a.var.as_deref())
                .with_context(|| format!("reading the colour video ({flag}, with --colour)"))
        };
        let (truth, est) = (load(&a.truth, "TRUTH")?, load(&a.estimate, "ESTIMATE")?);
        let (t, h, w, _) = truth.dim();
        // Each channel is copied out for SSIM's filtered moments: five f32 images per frame pair.
        super::check_video_memory("comparing the colour videos", (t, h, w), 6)?;
        codedcam::metric::evaluate_colour(truth.view(), est.view())
    } else {
        let truth = input::video(&a.truth, a.var.as_deref(), "TRUTH")?;
        let est = input::video(&a.estimate, a.var.as_deref(), "ESTIMATE")?;
        // SSIM's filtered moments: five f32 images per frame pair, plus the per-frame rows.
        super::check_video_memory("comparing the videos", truth.dim(), 6)?;
        codedcam::metric::evaluate(truth.view(), est.view())
    }
    .with_context(|| {
        format!(
            "comparing {} (ESTIMATE) with {} (TRUTH)",
            a.estimate, a.truth
        )
    })?;
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&report)?)?;
        return Ok(());
    }
    outln!(
        "{:>6} {:>10} {:>8} {:>8}",
        "frame",
        "PSNR (dB)",
        "SSIM",
        "RMSE"
    )?;
    for f in &report.per_frame {
        outln!(
            "{:>6} {:>10.3} {:>8.4} {:>8.4}",
            f.frame,
            f.psnr,
            f.ssim,
            f.rmse
        )?;
    }
    outln!(
        "{:>6} {:>10.3} {:>8.4} {:>8.4}",
        "mean",
        report.psnr,
        report.ssim,
        report.rmse
    )?;
    outln!(
        "whole-volume PSNR {:.3} dB, whole-video RMSE {:.4} (PSNR peak 1; RMSE normalised by the truth's range)",
        report.psnr_volume, report.rmse_volume
    )?;
    Ok(())
}
