use super::reconstruct::OmpArgs;
use super::simulate::SensorArgs;
use crate::out::outln;
use anyhow::{Context, Result};
use clap::Args;
use codedcam::scene::SceneKind;
use codedcam::sensing::{CodedExposure, Sensor};
use codedcam::shutter::{check, ShutterKind, ShutterSpec};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder
    #[arg(short, long, value_name = "DIR", default_value = "codedcam-demo")]
    output: PathBuf,
    /// Built-in scene: translate, rotate, zoom, occlusion, deform, mix
    #[arg(long, value_name = "NAME", default_value = "mix")]
    scene: SceneKind,
    /// Sub-frames per coded image, T
    #[arg(long, value_name = "T", default_value_t = 18)]
    frames: usize,
    /// Scene height and width in pixels
    #[arg(long, value_name = "N", default_value_t = 256)]
    size: usize,
    /// Bump length L in sub-frames for pixel-bump and rolling
    #[arg(long, value_name = "L", default_value_t = 3)]
    bump: usize,
    /// Window (patch) size M in pixels
    #[arg(long, value_name = "M", default_value_t = 7)]
    patch: usize,
    /// Random seed of masks and noise
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    sensor: SensorArgs,
    #[command(flatten)]
    omp: OmpArgs,
    /// Skip the reconstructions (simulate only)
    #[arg(long)]
    no_reconstruct: bool,
    /// Also write report.html: one self-contained page of the run (see `codedcam report`)
    #[arg(long)]
    report: bool,
}

/// The file that marks a folder as the demo's own: such a folder is replaced as a whole by the next demo.
const MARKER: &str = ".codedcam-demo";

pub fn run(a: DemoArgs) -> Result<()> {
    // The whole folder is written into a staging folder and renamed into place at the end.
    let mut outputs = codedcam_io::atomic::Outputs::new();
    let staged = outputs.folder_marked(&a.output, MARKER).with_context(|| {
        format!(
            "the output folder -o {} (a new folder, an empty one, or one an earlier demo wrote)",
            a.output.display()
        )
    })?;
    super::check_video_memory(
        "the demo's scene (--frames / --size)",
        (a.frames, a.size, a.size),
        8,
    )?;
    std::fs::create_dir(&staged)
        .with_context(|| format!("creating {} (-o)", a.output.display()))?;
    super::write_text(
        &staged.join(MARKER),
        "This folder was written by `codedcam demo`; the next demo with this -o replaces it as a whole.\n",
    )?;
    let mut rec = super::report::record("demo");
    rec.param("scene", a.scene)
        .param("frames T", a.frames)
        .param("size", format!("{0} x {0}", a.size))
        .param("bump L", a.bump)
        .param("window M", a.patch)
        .param("seed", a.seed)
        .param(
            "read noise",
            format!(
                "{} ({})",
                a.sensor.read_noise,
                format!("{:?}", a.sensor.read_noise_unit).to_lowercase()
            ),
        )
        .param("photons", opt(a.sensor.photons))
        .param("ADC bits", opt(a.sensor.bits))
        .param("OMP sparsity", a.omp.sparsity)
        .param("OMP tolerance", a.omp.tolerance)
        .param("OMP stride", a.omp.stride);
    run_in(&a, &staged, &mut rec)?;
    let html = a.report.then(|| staged.join(codedcam_io::report::REPORT));
    let record = staged.join(codedcam_io::report::RECORD);
    super::report::write(&rec, &record, html.as_deref(), &staged, &[])?;
    outputs
        .commit()
        .with_context(|| format!("putting the demo's folder {} in place", a.output.display()))
}

/// An optional setting as text (`none` when not given).
fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or_else(|| "none".to_string(), |v| v.to_string())
}

/// Writes the demo into `dir` (the staging folder).
fn run_in(
    a: &DemoArgs,
    dir: &std::path::Path,
    rec: &mut codedcam_io::report::RunRecord,
) -> Result<()> {
    let truth = codedcam::scene::render(a.scene, 0, a.frames, a.size, a.size)
        .context("--frames / --size")?;
    codedcam_io::save_npy(dir.join("truth.npy"), &truth)?;
    super::save_video(&dir.join("truth.gif"), truth.view())?;
    outln!(
        "scene '{}' ({} x {} x {}), bump L = {}, window M = {}; writing to {}",
        a.scene,
        a.frames,
        a.size,
        a.size,
        a.bump,
        a.patch,
        a.output.display()
    )?;
    outln!(
        "{:<14} {:>7} {:>12} {:>12}",
        "shutter",
        "light",
        "constraints",
        "coded mean"
    )?;
    let mut pixel_bump = None;
    for kind in ShutterKind::ALL {
        let spec = ShutterSpec {
            kind,
            frames: a.frames,
            bump: Some(a.bump),
            patch: Some(a.patch),
            order: None,
        };
        let mask = spec
            .generate(a.size, a.size, a.seed)
            .with_context(|| format!("generating the {kind} mask"))?;
        let op = CodedExposure::from_binary(&mask)?;
        let sensor: Sensor = a.sensor.sensor(a.seed);
        let cap = sensor.capture(&op, truth.view())?;
        let sub = dir.join(kind.name());
        std::fs::create_dir_all(&sub).with_context(|| format!("creating {}", sub.display()))?;
        codedcam_io::save_npy(sub.join("mask.npy"), &mask)?;
        codedcam_io::save_npy(sub.join("coded.npy"), &cap.coded)?;
        let preview = cap.coded.mapv(|v| (v as f64 / cap.full_scale) as f32);
        codedcam_io::save_png(
            sub.join("coded.png"),
            preview.view(),
            codedcam_io::BitDepth::Eight,
        )?;
        let mask_f = mask.mapv(f32::from);
        codedcam_io::save_png_frames(
            sub.join("mask"),
            mask_f.view(),
            codedcam_io::BitDepth::Eight,
        )?;
        rec.file(
            &format!("Coded image, {kind} shutter"),
            &format!("{}/coded.png", kind.name()),
        );
        let light = mask.iter().map(|&v| v as f64).sum::<f64>() / mask.len() as f64;
        let report = check(mask.view(), None, Some(a.patch));
        let holds = [
            report.binary.holds,
            report.single_bump.holds,
            report.uniform_bump_length.holds,
            report.coverage.holds,
        ];
        let verdict = format!("{}/4 hold", holds.iter().filter(|&&h| h).count());
        outln!(
            "{:<14} {:>6.1}% {:>12} {:>12.4}",
            kind.name(),
            100.0 * light,
            verdict,
            cap.coded.mean().unwrap_or(0.0)
        )?;
        if kind == ShutterKind::PixelBump {
            pixel_bump = Some((op, cap.coded));
        }
    }
    if a.no_reconstruct {
        rec.video("The scene (truth)", "truth.npy", None, None, None);
        return Ok(());
    }
    let (op, coded) = pixel_bump.expect("pixel-bump is one of the shutters");
    reconstruct(a, dir, &truth, &op, &coded, rec)
}

/// Reconstructs the pixel-bump capture with OMP (built-in dictionary) and GAP-TV and compares both.
fn reconstruct(
    a: &DemoArgs,
    dir: &std::path::Path,
    truth: &codedcam::video::Video,
    op: &CodedExposure,
    coded: &ndarray::Array2<f32>,
    rec: &mut codedcam_io::report::RunRecord,
) -> Result<()> {
    use codedcam::solve::{gap_tv, patch_sparse};
    let dict = codedcam_io::builtin::dictionary(a.frames)
        .context("--frames: the demo's OMP uses a built-in dictionary")?;
    outln!(
        "reconstructing the pixel-bump capture: OMP over the built-in {}-atom dictionary, and GAP-TV",
        dict.len()
    )?;
    let params = a.omp.params(None);
    let (omp, info) = patch_sparse::reconstruct(op, coded.view(), &dict, &params, None)
        .context("reconstructing (OMP)")?;
    let omp = omp.mapv(|v| v.clamp(0.0, 1.0));
    let (gap, ginfo) = gap_tv::reconstruct(op, coded.view(), &gap_tv::GapTvParams::default(), None)
        .context("reconstructing (GAP-TV)")?;
    let gap = gap.mapv(|v| v.clamp(0.0, 1.0));
    let m_omp = codedcam::metric::evaluate(truth.view(), omp.view())?;
    let m_gap = codedcam::metric::evaluate(truth.view(), gap.view())?;
    outln!(
        "{:<8} {:>10} {:>8} {:>8}",
        "method",
        "PSNR (dB)",
        "SSIM",
        "time"
    )?;
    outln!(
        "{:<8} {:>10.2} {:>8.4} {:>7.1}s",
        "OMP",
        m_omp.psnr,
        m_omp.ssim,
        info.elapsed.as_secs_f64()
    )?;
    outln!(
        "{:<8} {:>10.2} {:>8.4} {:>7.1}s",
        "GAP-TV",
        m_gap.psnr,
        m_gap.ssim,
        ginfo.elapsed.as_secs_f64()
    )?;
    let (t_omp, t_gap) = (info.elapsed.as_secs_f64(), ginfo.elapsed.as_secs_f64());
    rec.timing("OMP", t_omp).timing("GAP-TV", t_gap);
    rec.param("reconstructed", "the pixel-bump capture");
    rec.video(
        "OMP",
        "omp.npy",
        Some("truth.npy"),
        Some(&m_omp),
        Some(t_omp),
    );
    rec.video(
        "GAP-TV",
        "gap-tv.npy",
        Some("truth.npy"),
        Some(&m_gap),
        Some(t_gap),
    );
    codedcam_io::save_npy(dir.join("omp.npy"), &omp)?;
    codedcam_io::save_npy(dir.join("gap-tv.npy"), &gap)?;
    codedcam_io::save_gif(
        dir.join("side-by-side.gif"),
        &[truth.view(), omp.view(), gap.view()],
        8,
    )?;
    outln!(
        "wrote {0}/pixel-bump/coded.png, {0}/omp.npy, {0}/gap-tv.npy and {0}/side-by-side.gif (truth | OMP | GAP-TV)",
        a.output.display()
    )?;
    Ok(())
}
