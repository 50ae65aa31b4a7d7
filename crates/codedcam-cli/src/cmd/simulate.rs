use super::mask::ShutterArgs;
use crate::input;
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use codedcam::colour::Bayer;
use codedcam::sensing::{simulate, Mask, MaskSource, NoiseUnit, Sensor};
use codedcam::shutter::ShutterKind;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum UnitArg {
    /// Grey levels of an 8-bit image spanning the sensor's full scale (the paper's Table 1 unit)
    Grey8,
    /// A fraction of the sensor's full scale
    Fullscale,
}

impl From<UnitArg> for NoiseUnit {
    fn from(u: UnitArg) -> Self {
        match u {
            UnitArg::Grey8 => NoiseUnit::Grey8,
            UnitArg::Fullscale => NoiseUnit::FullScale,
        }
    }
}

/// Noise and ADC flags shared by `simulate` and the demo.
#[derive(Debug, Args, Clone)]
pub struct SensorArgs {
    /// Standard deviation of the Gaussian read noise, in --read-noise-unit
    #[arg(long, value_name = "SIGMA", default_value_t = 0.0)]
    pub read_noise: f64,
    /// Unit of --read-noise; the sensor's full scale is the reading of a white scene at the most-exposed
    /// pixel (L for a bump of L sub-frames)
    #[arg(long, value_enum, default_value_t = UnitArg::Fullscale)]
    pub read_noise_unit: UnitArg,
    /// Photo-electrons collected at full scale (enables Poisson photon noise) [default: no photon noise]
    #[arg(long, value_name = "N")]
    pub photons: Option<f64>,
    /// ADC bit depth; the ADC saturates at full scale and at zero [default: no quantisation]
    #[arg(long, value_name = "B")]
    pub bits: Option<u32>,
}

impl SensorArgs {
    pub fn sensor(&self, seed: u64) -> Sensor {
        Sensor::simulated(
            self.read_noise,
            self.read_noise_unit.into(),
            self.photons,
            self.bits,
            seed,
        )
    }
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The high-speed video: .npy (T, H, W), a folder of PNG frames, a TIFF stack, a .mat file (with
    /// --var), a video file (mp4, avi, mov, ...; built with the `ffmpeg` feature) or scene:NAME[:TxHxW]
    #[arg(value_name = "VIDEO")]
    video: String,
    /// Variable name inside a .mat file
    #[arg(long, value_name = "NAME")]
    var: Option<String>,
    /// Sampling function (required unless --mask is given): global, flutter, rolling, coded-rolling, grid,
    /// pixel-bump
    #[arg(long, value_name = "KIND", required_unless_present = "mask")]
    shutter: Option<ShutterKind>,
    /// Use this mask (T, H, W) instead of generating one; binary 0/1 or real-valued in [0, 1]
    #[arg(long, value_name = "FILE", conflicts_with = "shutter")]
    mask: Option<PathBuf>,
    /// Sub-frames per coded image, T [default: the mask's T with --mask, otherwise all frames from --start]
    #[arg(long, value_name = "T")]
    frames: Option<usize>,
    /// First video frame used (0-based)
    #[arg(long, value_name = "F", default_value_t = 0)]
    start: usize,
    #[command(flatten)]
    shutter_args: ShutterArgs,
    #[command(flatten)]
    sensor: SensorArgs,
    /// A long capture: split the frames from --start into consecutive groups of T (--frames, or the mask's
    /// T) and write one coded image per group, coded.npy (N, H, W), the stack `reconstruct --index` reads;
    /// truth.npy holds the N·T frames used, coded.png the first image. The last frames that do not fill a
    /// group (fewer than T) are left out and counted in simulate.json (frames_left_out). Image i's noise is
    /// seeded with the noise seed plus i
    #[arg(long)]
    stack: bool,
    /// A colour sensor: VIDEO is a colour video (T, H, W, 3) (.npy, a folder of RGB PNG frames, a video file
    /// with the `ffmpeg` feature; built-in scenes render in colour) seen through this Bayer colour filter
    /// array (rggb, bggr, grbg, gbrg) before the shutter; the coded image is one mosaicked plane and
    /// truth.npy is (T, H, W, 3)
    #[arg(long, value_name = "PATTERN", value_parser = |s: &str| s.parse::<Bayer>())]
    bayer: Option<Bayer>,
    /// Output folder; receives coded.npy (H, W) f32, mask.npy (T, H, W) u8 (f32 for a real-valued mask),
    /// truth.npy (T, H, W) f32 ((T, H, W, 3) with --bayer), coded.png (scaled by full scale) and simulate.json
    #[arg(short, long, value_name = "DIR")]
    output: PathBuf,
}

/// The files `simulate` writes into its output folder.
const FILES: [&str; 5] = [
    "coded.npy",
    "mask.npy",
    "truth.npy",
    "coded.png",
    "simulate.json",
];

/// Stages the output folder before any work: a new folder as a whole (created, then renamed into place), or
/// each file of an existing one. Returns the set and where to write each of [`FILES`], in order.
fn stage_outputs(dir: &Path) -> Result<(codedcam_io::atomic::Outputs, Vec<PathBuf>)> {
    let mut outputs = codedcam_io::atomic::Outputs::new();
    let ctx = || format!("the output folder -o {}", dir.display());
    if dir.is_dir() {
        let paths = FILES
            .iter()
            .map(|f| outputs.file(dir.join(f)).with_context(ctx))
            .collect::<Result<Vec<_>>>()?;
        Ok((outputs, paths))
    } else if dir.exists() {
        bail!("{}: a file of that name exists; -o is a folder", ctx())
    } else {
        let staged = outputs.folder(dir).with_context(ctx)?;
        std::fs::create_dir(&staged).with_context(ctx)?;
        Ok((outputs, FILES.iter().map(|f| staged.join(f)).collect()))
    }
}

pub fn run(a: SimulateArgs) -> Result<()> {
    let (outputs, paths) = stage_outputs(&a.output)?;
    if a.bayer.is_some() && a.stack {
        bail!("--stack and --bayer cannot be combined yet: a long colour capture is simulated one group of T frames at a time (--start)");
    }
    if let Some(bayer) = a.bayer {
        run_colour(&a, bayer, &paths)?;
        return outputs
            .commit()
            .with_context(|| format!("putting the outputs in place in -o {}", a.output.display()));
    }
    let video = input::video(&a.video, a.var.as_deref(), "VIDEO")?;
    let vt = video.dim().0;
    if a.start >= vt {
        bail!(
            "--start {} is out of range: the video {} has {vt} frames, so --start must be at most {}",
            a.start,
            a.video,
            vt.saturating_sub(1)
        );
    }

    // The video is held (checked by its reader); the truth copy, the mask and its f32 operator, the coded image.
    super::check_video_memory("simulating a capture of the video", video.dim(), 3)?;
    let loaded = match &a.mask {
        Some(p) => Some(input::mask(p, None, "--mask")?),
        None => None,
    };
    let source = match loaded {
        Some(m) => MaskSource::Given(m),
        None => MaskSource::Shutter {
            kind: a.shutter.expect("clap requires --shutter without --mask"),
            bump: a.shutter_args.bump,
            patch: Some(a.shutter_args.patch),
            order: a.shutter_args.order,
            seed: a.shutter_args.seed,
        },
    };
    let sensor = a.sensor.sensor(a.shutter_args.seed);
    if a.stack {
        return run_stack(&a, &video, &source, &sensor, outputs, &paths);
    }
    let sim = simulate(video.view(), &source, a.frames, a.start, &sensor).with_context(|| {
        format!(
            "simulating {} (--frames {} --start {}; the mask from --mask or --shutter, --bump, --patch, \
             --order; --read-noise, --photons, --bits)",
            a.video,
            a.frames.map_or("(all)".to_string(), |f| f.to_string()),
            a.start
        )
    })?;
    let frames = sim.truth.dim().0;
    write_outputs(
        &paths,
        &sim.capture,
        &sim.mask,
        Truth::Grey(&sim.truth),
        &a,
        frames,
    )?;
    outputs
        .commit()
        .with_context(|| format!("putting the outputs in place in -o {}", a.output.display()))
}

/// `--stack`: the (N, H, W) coded images of a long capture.
fn run_stack(
    a: &SimulateArgs,
    video: &codedcam::video::Video,
    source: &MaskSource,
    sensor: &Sensor,
    outputs: codedcam_io::atomic::Outputs,
    paths: &[PathBuf],
) -> Result<()> {
    let frames = match (a.frames, source) {
        (Some(t), _) => t,
        (None, MaskSource::Given(m)) => m.dim().0,
        (None, MaskSource::Shutter { .. }) => {
            bail!("--stack needs the sub-frames per coded image: give --frames T (or --mask)")
        }
    };
    let sim = codedcam::sensing::simulate_stack(video.view(), source, frames, a.start, sensor)
        .with_context(|| {
            format!(
                "simulating a long capture of {} (--stack --frames {frames} --start {})",
                a.video, a.start
            )
        })?;
    let first = codedcam::sensing::Capture {
        coded: sim.coded.index_axis(ndarray::Axis(0), 0).to_owned(),
        full_scale: sim.full_scale,
        saturated: sim.saturated,
    };
    write_outputs(paths, &first, &sim.mask, Truth::Grey(&sim.truth), a, frames)?;
    // The stack replaces the single image written above (staged; nothing is in place before the commit).
    let ctx = || format!("writing {}", a.output.join(FILES[0]).display());
    codedcam_io::save_npy(&paths[0], &sim.coded).with_context(ctx)?;
    let mut meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&paths[4])?)?;
    meta["images"] = sim.coded.dim().0.into();
    meta["frames_left_out"] = sim.left_out.into();
    super::write_text(&paths[4], &(serde_json::to_string_pretty(&meta)? + "\n"))?;
    if sim.left_out > 0 {
        eprintln!(
            "note: the last {} frame(s) of {} do not fill a coded image of {frames} and were left out",
            sim.left_out, a.video
        );
    }
    outputs
        .commit()
        .with_context(|| format!("putting the outputs in place in -o {}", a.output.display()))
}

/// A colour capture (`--bayer`): the colour video through the colour filter array, then the shutter.
fn run_colour(a: &SimulateArgs, bayer: Bayer, paths: &[PathBuf]) -> Result<()> {
    let video = codedcam_io::inputs::load_colour_video_spec(&a.video, a.var.as_deref())
        .with_context(|| format!("reading the colour video (VIDEO, with --bayer {bayer})"))?;
    let (vt, vh, vw, _) = video.dim();
    // The colour video and its truth copy (3 channels each), the mosaicked video, the mask, the coded image.
    super::check_video_memory("simulating a colour capture of the video", (vt, vh, vw), 9)?;
    let source = match &a.mask {
        Some(p) => MaskSource::Given(input::mask(p, None, "--mask")?),
        None => MaskSource::Shutter {
            kind: a.shutter.expect("clap requires --shutter without --mask"),
            bump: a.shutter_args.bump,
            patch: Some(a.shutter_args.patch),
            order: a.shutter_args.order,
            seed: a.shutter_args.seed,
        },
    };
    let sensor = a.sensor.sensor(a.shutter_args.seed);
    let sim = codedcam::colour::simulate(video.view(), bayer, &source, a.frames, a.start, &sensor)
        .with_context(|| {
            format!(
                "simulating a colour capture of {} (--bayer {bayer}, --frames {} --start {})",
                a.video,
                a.frames.map_or("(all)".to_string(), |f| f.to_string()),
                a.start
            )
        })?;
    let frames = sim.truth.dim().0;
    write_outputs(
        paths,
        &sim.capture,
        &sim.mask,
        Truth::Colour(&sim.truth),
        a,
        frames,
    )
}

/// The truth a simulation writes: grey `(T, H, W)` or colour `(T, H, W, 3)`.
enum Truth<'a> {
    Grey(&'a codedcam::video::Video),
    Colour(&'a codedcam::colour::ColourVideo),
}

fn write_outputs(
    paths: &[PathBuf],
    capture: &codedcam::sensing::Capture,
    mask: &Mask,
    truth: Truth<'_>,
    a: &SimulateArgs,
    frames: usize,
) -> Result<()> {
    let ctx = |f: &str| format!("writing {}", a.output.join(f).display());
    codedcam_io::save_npy(&paths[0], &capture.coded).with_context(|| ctx(FILES[0]))?;
    match mask {
        Mask::Binary(m) => codedcam_io::save_npy(&paths[1], m),
        Mask::Real(m) => codedcam_io::save_npy(&paths[1], m),
    }
    .with_context(|| ctx(FILES[1]))?;
    match truth {
        Truth::Grey(v) => codedcam_io::save_npy(&paths[2], v),
        Truth::Colour(v) => codedcam_io::save_npy(&paths[2], v),
    }
    .with_context(|| ctx(FILES[2]))?;
    let preview = capture
        .coded
        .mapv(|v| (v as f64 / capture.full_scale) as f32);
    codedcam_io::save_png(&paths[3], preview.view(), codedcam_io::BitDepth::Eight)
        .with_context(|| ctx(FILES[3]))?;
    let meta = serde_json::json!({
        "video": a.video,
        "var": a.var,
        "start": a.start,
        "frames": frames,
        "shutter": a.shutter.map(|k| k.to_string()),
        "mask_file": a.mask.as_ref().map(|p| p.display().to_string()),
        "bump": a.shutter_args.bump,
        "patch": a.shutter_args.patch,
        "order": a.shutter_args.order,
        "seed": a.shutter_args.seed,
        "read_noise": a.sensor.read_noise,
        "read_noise_unit": format!("{:?}", a.sensor.read_noise_unit).to_lowercase(),
        "photons": a.sensor.photons,
        "bits": a.sensor.bits,
        "bayer": a.bayer.map(|b| b.to_string()),
        "full_scale": capture.full_scale,
        "adc_saturated_pixels": capture.saturated,
    });
    let text = serde_json::to_string_pretty(&meta)? + "\n";
    super::write_text(&paths[4], &text)?;
    Ok(())
}
