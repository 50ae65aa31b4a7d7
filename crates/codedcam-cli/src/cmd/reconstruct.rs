use crate::{dictfile, input};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use codedcam::colour::{Bayer, ColourMethod, ColourOptions, Demosaic, JointParams};
use codedcam::solve::method::{
    self, Preset, Solver, SolverInfo, SolverOptions, SolverProgress, WarmStart,
};
use codedcam::solve::patch_sparse::{OmpSettings, PatchSparseParams};
use codedcam::video::{fmt_shape, Video};
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SolverArg {
    /// The paper's method: OMP on every overlapping patch over a dictionary, estimates averaged
    Omp,
    /// GAP-TV (Yuan 2016): generalized alternating projection with 2D total variation, no dictionary
    GapTv,
    /// The camera's thin-out draft mode: interpolate each slot's sub-lattice (needs a thin-out mask)
    ThinOut,
    /// Flexible voxels (Gupta et al. 2010): motion-aware choice among space-time interpretations (grid mask)
    FlexibleVoxels,
    /// P2C2 (Reddy et al. 2011) on one coded image: wavelet-sparse FISTA, then optical-flow brightness
    /// constancy, iterated (any mask; usually bernoulli)
    P2c2,
    /// GAP with spatio-temporal TV (2D TV plus a weighted temporal difference): no flicker on single-bump
    /// masks; no dictionary
    GapTv3,
    /// DeSCI-class (Liu et al. 2019): GAP with the nonlocal low-rank prior (block matching over space and
    /// time, weighted nuclear-norm shrinkage), warm-started from GAP-TV (or --warm-start gap-tv3 | omp, the
    /// best on single-bump pixel masks); the best quality on CACTI masks (see --preset, --schedule)
    Desci,
    /// GAP with the learned-dictionary patch prior (K-SVD denoising of every space-time patch by Batch-OMP
    /// over --dict or the built-in dictionary, patches every --stride pixels), warm-started from the paper's
    /// OMP over the same dictionary (see --schedule)
    PnpDict,
}

impl From<SolverArg> for Solver {
    fn from(s: SolverArg) -> Self {
        match s {
            SolverArg::Omp => Solver::Omp,
            SolverArg::GapTv => Solver::GapTv,
            SolverArg::ThinOut => Solver::ThinOut,
            SolverArg::FlexibleVoxels => Solver::FlexibleVoxels,
            SolverArg::P2c2 => Solver::P2c2,
            SolverArg::GapTv3 => Solver::GapTv3,
            SolverArg::Desci => Solver::Desci,
            SolverArg::PnpDict => Solver::PnpDict,
        }
    }
}

/// Flags of the patch-sparse (OMP) solver, shared with the demo.
#[derive(Debug, Args, Clone)]
pub struct OmpArgs {
    /// OMP: at most this many atoms per patch
    #[arg(long, value_name = "S", default_value_t = OmpSettings::default().sparsity)]
    pub sparsity: usize,
    /// OMP: stop a patch once its residual norm is at most E times the norm of its coded patch (relative)
    #[arg(long, value_name = "E", default_value_t = OmpSettings::default().tolerance)]
    pub tolerance: f32,
    /// OMP: patch step in pixels (1 = every overlapping patch; at most M); the last row and column of
    /// patches always touch the border
    #[arg(long, value_name = "K", default_value_t = OmpSettings::default().stride)]
    pub stride: usize,
}

impl OmpArgs {
    /// The OMP settings of these flags.
    pub fn settings(&self) -> OmpSettings {
        OmpSettings {
            sparsity: self.sparsity,
            tolerance: self.tolerance,
            stride: self.stride,
        }
    }

    /// The solver settings of these flags (the other settings at their defaults).
    pub fn options(&self, threads: Option<usize>) -> SolverOptions {
        SolverOptions {
            omp: self.settings(),
            threads,
            ..SolverOptions::default()
        }
    }

    pub fn params(&self, threads: Option<usize>) -> PatchSparseParams {
        self.options(threads).patch_sparse()
    }
}

#[derive(Debug, Args)]
pub struct ReconstructArgs {
    /// Coded image (H, W): .npy, .mat (with --var), PNG, TIFF; or a whole capture: a stack (N, H, W) (one
    /// image of it with --index) or a folder of coded images, each reconstructed (resumable: see
    /// --videos-dir)
    #[arg(value_name = "CODED")]
    pub coded: PathBuf,
    /// Variable name of the coded image inside a .mat file
    #[arg(long, value_name = "NAME")]
    pub var: Option<String>,
    /// Which coded image of an (N, H, W) stack (0-based); without it, every image is reconstructed
    #[arg(long, value_name = "I")]
    pub index: Option<usize>,
    /// Divide the coded image by this number first (e.g. 255 for a coded image stored in 8-bit grey units);
    /// the solvers expect the sum over open sub-frames of [0, 1] video
    #[arg(long, value_name = "D")]
    pub coded_divide: Option<f32>,
    /// CODED is a raw capture: subtract the dark frame and divide by the flat field of this calibration folder
    /// (written by `codedcam calibrate`: dark.npy, flat.npy), giving sum-of-sub-frames units
    #[arg(long, value_name = "DIR", conflicts_with = "coded_divide")]
    pub calibration: Option<PathBuf>,
    /// Bit depth of a raw 16-bit capture with --calibration (8 to 16) [default: 8 for u8 data, 16 for u16]
    #[arg(long, value_name = "B", requires = "calibration")]
    bits: Option<u32>,
    /// Shutter mask (T, H, W): binary 0/1, or a measured real-valued mask in [0, 1]
    #[arg(long, value_name = "MASK")]
    pub mask: PathBuf,
    /// Variable name of the mask inside a .mat file
    #[arg(long, value_name = "NAME")]
    mask_var: Option<String>,
    /// Dictionary (.npy (K, T, M, M)) for OMP, pnp-dict and desci's OMP warm start [default: the built-in
    /// dictionary for the mask's T]
    #[arg(long, value_name = "D")]
    dict: Option<PathBuf>,
    /// Reconstruction method
    #[arg(long, value_enum, default_value_t = SolverArg::Omp)]
    solver: SolverArg,
    #[command(flatten)]
    omp: OmpArgs,
    /// GAP-TV: iterations
    #[arg(long, value_name = "N")]
    iterations: Option<usize>,
    /// GAP-TV: TV weight at the first iteration (Chambolle TV, video units) [default: 0.4]
    #[arg(long, value_name = "W")]
    tv_weight: Option<f32>,
    /// GAP-TV: TV weight at the last iteration (geometric schedule) [default: 0.2]
    #[arg(long, value_name = "W")]
    tv_weight_final: Option<f32>,
    /// gap-tv3: weight of the temporal difference against the spatial ones (0 = 2D TV; raising it removes
    /// more flicker and blurs fast motion more) [default: 1]
    #[arg(long, value_name = "W")]
    temporal_weight: Option<f32>,
    /// desci: the schedule; fast = codedcam's (GAP-TV warm start, then noise levels 25, 12, 6, 3 grey levels
    /// with 10 iterations each: under a minute per 256x256x8 image on 2 cores), paper = DeSCI's published one
    /// (GAP-TV 100 iterations, then 100, 50, 25, 12, 6 grey levels with 60 iterations each, block matching
    /// every 20: tens of minutes)
    #[arg(long, value_name = "P", default_value = "fast", value_parser = |s: &str| s.parse::<Preset>())]
    preset: Preset,
    /// desci: the warm start: gap-tv (DeSCI's), gap-tv3, or omp (the paper's OMP over --dict or the built-in
    /// dictionary, with --sparsity / --tolerance / --stride: the best on single-bump pixel masks, whose 2D-TV
    /// estimate flickers)
    #[arg(long, value_name = "S", default_value = "gap-tv", value_parser = |s: &str| s.parse::<WarmStart>())]
    warm_start: WarmStart,
    /// desci: a schedule of your own instead of the preset's, as GREY:ITERATIONS,... (noise level of the
    /// low-rank prior in 8-bit grey levels, falling; more iterations and lower final levels buy detail at
    /// the cost of time), e.g. 25:10,12:10,6:10
    #[arg(long, value_name = "LIST")]
    schedule: Option<String>,
    /// CODED is a colour capture (one mosaicked plane) through this Bayer colour filter array (rggb, bggr,
    /// grbg, gbrg): the output is a colour video (T, H, W, 3), .npy
    #[arg(long, value_name = "PATTERN", value_parser = |s: &str| s.parse::<Bayer>())]
    pub bayer: Option<Bayer>,
    /// With --bayer: planes = each Bayer sub-lattice alone, a half-resolution coded image with its own
    /// sub-mask, then demosaicked; joint = planes, then GAP on the full-resolution colour video with a
    /// luminance-chrominance spatio-temporal TV prior (the best on colour scenes); mosaic = the solver on the
    /// whole full-resolution mosaicked plane
    #[arg(long, value_name = "M", requires = "bayer", default_value_t = ColourMethod::default(),
          value_parser = |s: &str| s.parse::<ColourMethod>())]
    colour_method: ColourMethod,
    /// With --colour-method joint: GAP iterations of the joint refinement (0 = none) [default: 30]
    #[arg(long, value_name = "N", requires = "bayer")]
    joint_iterations: Option<usize>,
    /// With --colour-method joint: the luminance TV weight of its first and last iterations, FIRST:LAST
    /// (falling geometrically; higher smooths more) [default: 0.15:0.05]
    #[arg(long, value_name = "FIRST:LAST", requires = "bayer")]
    joint_weight: Option<String>,
    /// With --colour-method joint: the chrominance TV weight as a multiple of the luminance one (1 = all
    /// components alike; higher lends each channel more of the others' detail) [default: 4]
    #[arg(long, value_name = "K", requires = "bayer")]
    chroma_factor: Option<f32>,
    /// With --bayer: the demosaicking of the recovered mosaicked frames: malvar (Malvar-He-Cutler
    /// gradient-corrected linear) or bilinear
    #[arg(long, value_name = "D", requires = "bayer", default_value_t = Demosaic::default(),
          value_parser = |s: &str| s.parse::<Demosaic>())]
    demosaic: Demosaic,
    /// Worker threads [default: all cores]; the result is the same for any number
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// Keep estimates outside [0, 1] instead of clipping them to the valid video range
    #[arg(long)]
    no_clip: bool,
    /// Hide the progress bar
    #[arg(long, short)]
    pub quiet: bool,
    /// Output video, (T, H, W) f32 (a whole capture of N images: (N*T, H, W), the videos in order): .npy,
    /// or .tif/.tiff (a stack of float pages)
    #[arg(
        short,
        long,
        value_name = "OUT.npy",
        required_unless_present = "videos_dir"
    )]
    pub output: Option<PathBuf>,
    /// A whole capture: also (or instead of -o) write each image's video into a folder of its own,
    /// DIR/NAME/video.npy (NAME: the image's index in a stack, its file name in a folder). The finished
    /// images are kept in OUT.partial/ (beside -o, else beside DIR) until all are done, so an interrupted
    /// run resumes where it stopped when run again
    #[arg(long, value_name = "DIR")]
    pub videos_dir: Option<PathBuf>,
    /// Also write the frames as 8-bit PNGs into this folder
    #[arg(long, value_name = "DIR")]
    pub png_dir: Option<PathBuf>,
    /// Also write an animated GIF
    #[arg(long, value_name = "FILE")]
    pub gif: Option<PathBuf>,
    /// Also write OUT.report.html beside -o OUT.npy: one self-contained page of the run (see `codedcam
    /// report`; the run record OUT.run.json is always written)
    #[arg(long)]
    pub report: bool,
    /// Testing: stop a whole capture with an error after this many newly finished images (as an
    /// interruption would)
    #[arg(long, value_name = "K", hide = true)]
    pub stop_after: Option<usize>,
}

/// Loads a coded image, picking one image of an (N, H, W) stack.
fn load_coded(a: &ReconstructArgs) -> Result<ndarray::Array2<f32>> {
    let img = codedcam_io::inputs::load_coded_image(&a.coded, a.var.as_deref(), a.index)
        .context("reading the coded image (CODED, --index)")?;
    Ok(match a.coded_divide {
        Some(d) if !(d.is_finite() && d > 0.0) => {
            bail!("--coded-divide must be a positive number, got {d}")
        }
        Some(d) => img.mapv(|v| v / d),
        None => img,
    })
}

pub(super) fn progress_bar(quiet: bool, total: u64, what: &str) -> crate::progress::Progress {
    crate::progress::Progress::new(
        quiet,
        total,
        what,
        "",
        "{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed}, ETA {eta})",
    )
}

/// A raw capture normalised by a calibration folder's dark and flat frames.
fn load_raw_coded(
    a: &ReconstructArgs,
    dir: &std::path::Path,
    frames: usize,
) -> Result<ndarray::Array2<f32>> {
    let raw = super::capture::load_frame(&a.coded, a.bits, "CODED")?;
    normalize_raw(raw, dir, frames)
}

/// Normalises a raw capture by the dark and flat frames (`dark.npy`, `flat.npy`) of the calibration folder
/// `dir`, giving sum-of-`frames`-sub-frames units.
pub(crate) fn normalize_raw(
    raw: ndarray::Array2<f32>,
    dir: &std::path::Path,
    frames: usize,
) -> Result<ndarray::Array2<f32>> {
    use codedcam::prototype::{Photometric, PhotometricParams};
    let load = |name: &str| -> Result<ndarray::Array2<f32>> {
        let p = dir.join(name);
        codedcam_io::load_coded(&p, None, codedcam_io::Scale::Raw)
            .with_context(|| format!("reading the calibration (--calibration): {}", p.display()))
    };
    let (dark, flat) = (load("dark.npy")?, load("flat.npy")?);
    if dark.dim() != raw.dim() {
        bail!(
            "the raw capture (CODED) is {} but the calibration's dark frame is {}",
            fmt_shape(raw.shape()),
            fmt_shape(dark.shape())
        );
    }
    let ph = Photometric::new(dark.view(), flat.view(), &PhotometricParams::default())
        .context("--calibration: dark and flat frames")?;
    Ok(ph.normalize_coded(raw.view(), frames)?)
}

/// The staged outputs of a reconstruction: written to temporaries, renamed into place together.
struct Staged {
    outputs: codedcam_io::atomic::Outputs,
    npy: PathBuf,
    /// The output is a TIFF stack (`-o OUT.tif`).
    tiff: bool,
    png_dir: Option<PathBuf>,
    gif: Option<PathBuf>,
    /// The run record (OUT.run.json) and, with --report, the page (OUT.report.html).
    record: PathBuf,
    html: Option<PathBuf>,
}

/// Stages the optional previews of a reconstruction, `--png-dir` and `--gif`, with the other outputs.
pub(super) fn stage_previews(
    outputs: &mut codedcam_io::atomic::Outputs,
    a: &ReconstructArgs,
) -> Result<(Option<PathBuf>, Option<PathBuf>)> {
    let png_dir = match &a.png_dir {
        Some(d) => Some(
            outputs
                .folder(d)
                .with_context(|| format!("the output --png-dir {}", d.display()))?,
        ),
        None => None,
    };
    let gif = match &a.gif {
        Some(g) => Some(
            outputs
                .file(g)
                .with_context(|| format!("the output --gif {}", g.display()))?,
        ),
        None => None,
    };
    Ok((png_dir, gif))
}

/// Checks every output path before any work (and stages them).
fn stage_outputs(a: &ReconstructArgs) -> Result<Staged> {
    let mut outputs = codedcam_io::atomic::Outputs::new();
    let output = match (&a.output, &a.videos_dir) {
        (Some(o), None) => o,
        (_, Some(_)) => bail!(
            "--videos-dir applies to a whole capture (a stack (N, H, W) without --index, or a folder of \
             coded images); CODED {} is one coded image",
            a.coded.display()
        ),
        (None, None) => bail!("-o OUT.npy is required"),
    };
    let npy = outputs
        .file(output)
        .with_context(|| format!("the output -o {}", output.display()))?;
    let (png_dir, gif) = stage_previews(&mut outputs, a)?;
    let (record, html) = super::report::beside(output, a.report)?;
    let record = outputs
        .file(&record)
        .with_context(|| format!("the run record {}", record.display()))?;
    let html = match html {
        Some(h) => Some(
            outputs
                .file(&h)
                .with_context(|| format!("the report {} (--report)", h.display()))?,
        ),
        None => None,
    };
    Ok(Staged {
        outputs,
        npy,
        tiff: super::is_tiff(output),
        png_dir,
        gif,
        record,
        html,
    })
}

/// Refuses the GAP-TV flags for the solvers that would ignore them.
fn reject_ignored_flags(a: &ReconstructArgs, solver: Solver) -> Result<()> {
    let ignores = matches!(
        solver,
        Solver::Omp
            | Solver::ThinOut
            | Solver::FlexibleVoxels
            | Solver::P2c2
            | Solver::Desci
            | Solver::PnpDict
    );
    if !ignores {
        return Ok(());
    }
    let given: Vec<&str> = [
        ("--iterations", a.iterations.is_some()),
        ("--tv-weight", a.tv_weight.is_some()),
        ("--tv-weight-final", a.tv_weight_final.is_some()),
    ]
    .into_iter()
    .filter_map(|(f, g)| g.then_some(f))
    .collect();
    if !given.is_empty() {
        bail!(
            "{} appl{} only to --solver gap-tv and gap-tv3; --solver {} does not use {}",
            given.join(", "),
            if given.len() == 1 { "ies" } else { "y" },
            solver,
            if given.len() == 1 { "it" } else { "them" }
        );
    }
    Ok(())
}

/// What every reconstruction of one command shares, made once (for one coded image or a whole capture): the
/// mask, the solver with its checked settings, the dictionary and the number of threads.
pub(super) struct Setup {
    pub threads: Option<usize>,
    pub solver: Solver,
    pub mask: codedcam::sensing::Mask,
    pub dict: Option<codedcam::dict::Dictionary>,
    pub options: SolverOptions,
    /// The joint colour refinement's settings, checked (with `--bayer`).
    pub joint: Option<JointParams>,
}

pub fn run(a: ReconstructArgs) -> Result<()> {
    let threads = crate::budget::threads(a.threads)?;
    reject_ignored_flags(&a, Solver::from(a.solver))?;
    if a.calibration.is_none()
        && let Some(capture) = super::reconstruct_capture::Capture::detect(&a)?
    {
        if a.bayer.is_some() {
            bail!(
                "--bayer applies to one coded image (CODED {} is a whole capture); pick one with --index I",
                a.coded.display()
            );
        }
        if a.report {
            bail!(
                "--report applies to one coded image (CODED {} is a whole capture); pick one with \
                 --index I, or run `codedcam report` on a single reconstruction",
                a.coded.display()
            );
        }
        let mask = input::mask(&a.mask, a.mask_var.as_deref(), "--mask")?;
        let setup = setup(&a, mask, threads)?;
        return super::reconstruct_capture::run(&a, capture, setup);
    }
    let staged = stage_outputs(&a)?;
    if a.bayer.is_some() && staged.tiff {
        bail!(
            "-o {}: a colour reconstruction (--bayer) is written as .npy (T, H, W, 3), not as a TIFF stack",
            staged.npy.display()
        );
    }
    let mask = input::mask(&a.mask, a.mask_var.as_deref(), "--mask")?;
    let (t, h, w) = mask.dim();
    let coded = match &a.calibration {
        Some(dir) => load_raw_coded(&a, dir, t)?,
        None => load_coded(&a)?,
    };
    if coded.dim() != (h, w) {
        bail!(
            "the coded image (CODED) is {} but the mask (--mask) is {}: expected a coded image of ({h}, {w})",
            fmt_shape(coded.shape()),
            fmt_shape(&[t, h, w])
        );
    }
    let Setup {
        threads,
        solver,
        mask,
        dict,
        options,
        joint,
    } = setup(&a, mask, threads)?;
    // A colour reconstruction also holds the demosaicked video and its clipped copy, 3 channels each; the
    // joint refinement its colour iterate, the three opponent components and the TV's dual (3 more per voxel).
    let held = match a.bayer {
        Some(_) if a.colour_method == ColourMethod::Joint => t * 4,
        Some(_) => t * 3,
        None => t,
    };
    estimate_memory(
        &a,
        (held, h, w),
        dict.as_ref(),
        threads,
        0,
        (&mask, &options, solver),
    )?;
    if matches!(
        solver,
        Solver::GapTv | Solver::P2c2 | Solver::GapTv3 | Solver::Desci | Solver::PnpDict
    ) {
        warn_never_open(&mask.operator().context("--mask")?);
    }
    run_one(
        &a,
        staged,
        threads,
        solver,
        &mask,
        coded.view(),
        dict.as_ref(),
        &options,
        joint,
    )
}

/// Checks the solver's flags and loads what every image needs (the dictionary once).
fn setup(
    a: &ReconstructArgs,
    mask: codedcam::sensing::Mask,
    threads: Option<usize>,
) -> Result<Setup> {
    let solver = Solver::from(a.solver);
    let t = mask.dim().0;
    let uses_dict = SolverOptions {
        warm_start: a.warm_start,
        ..SolverOptions::default()
    }
    .needs_dictionary(solver);
    if a.dict.is_some() && !uses_dict {
        bail!(
            "--dict applies to --solver omp and pnp-dict, and to desci with --warm-start omp; --solver {solver} \
             does not use a dictionary"
        );
    }
    if a.warm_start != WarmStart::GapTv && solver != Solver::Desci {
        bail!("--warm-start applies to --solver desci only (got --solver {solver})");
    }
    let dict = match (uses_dict, &a.dict) {
        (true, Some(p)) => Some(dictfile::load(p, "--dict")?),
        (true, None) => Some(codedcam_io::builtin::dictionary(t).context("--dict not given")?),
        (false, _) => None,
    };
    let schedule = a.schedule.as_deref().map(parse_schedule).transpose()?;
    let joint = a.bayer.map(|_| joint_params(a)).transpose()?;
    if schedule.is_some() && !matches!(solver, Solver::Desci | Solver::PnpDict) {
        bail!("--schedule applies to --solver desci and pnp-dict only (got --solver {solver})");
    }
    if a.temporal_weight.is_some() && solver != Solver::GapTv3 {
        bail!("--temporal-weight applies to --solver gap-tv3 only (got --solver {solver})");
    }
    let options = SolverOptions {
        iterations: a.iterations,
        tv_weight: a.tv_weight,
        tv_weight_final: a.tv_weight_final,
        temporal_weight: a.temporal_weight,
        preset: a.preset,
        warm_start: a.warm_start,
        schedule,
        clip: !a.no_clip,
        // The pool is built once for the command, below, not per library call.
        ..a.omp.options(None)
    };
    options.validate(solver).context(match solver {
        Solver::Omp => "--sparsity / --tolerance / --stride",
        Solver::GapTv3 => "--iterations / --tv-weight / --temporal-weight",
        Solver::Desci => "--preset / --schedule",
        Solver::PnpDict => "--sparsity / --tolerance / --stride / --schedule",
        _ => "--iterations / --tv-weight",
    })?;
    Ok(Setup {
        threads,
        solver,
        mask,
        dict,
        options,
        joint,
    })
}

/// Runs one coded image (the command without a whole capture).
#[allow(clippy::too_many_arguments)]
fn run_one(
    a: &ReconstructArgs,
    staged: Staged,
    threads: Option<usize>,
    solver: Solver,
    mask: &codedcam::sensing::Mask,
    coded: ndarray::ArrayView2<'_, f32>,
    dict: Option<&codedcam::dict::Dictionary>,
    options: &SolverOptions,
    joint: Option<JointParams>,
) -> Result<()> {
    let bar = progress_bar(a.quiet, 0, solver_label(solver));
    let observer = |p: SolverProgress| {
        bar.set_length(p.total as u64);
        if matches!(solver, Solver::P2c2 | Solver::Desci | Solver::PnpDict) {
            bar.set_message(p.stage.to_string());
        }
        bar.set_position(p.done as u64);
    };
    let started = std::time::Instant::now();
    if let (Some(bayer), Some(joint)) = (a.bayer, joint) {
        let colour = ColourOptions {
            bayer,
            method: a.colour_method,
            demosaic: a.demosaic,
            joint,
        };
        let (estimate, infos) = codedcam::parallel::with_threads(threads, || {
            codedcam::colour::reconstruct(
                &colour,
                solver,
                mask,
                coded,
                dict,
                options,
                Some(&observer),
            )
        })
        .context("--threads")?
        .with_context(|| {
            format!(
                "reconstructing a colour capture ({}, --bayer {bayer} --colour-method {})",
                solver_context(solver),
                a.colour_method
            )
        })?;
        bar.finish_and_clear();
        for info in infos {
            report(info, a.quiet);
        }
        let mut rec = run_record(
            a,
            solver,
            mask.dim(),
            threads,
            started.elapsed().as_secs_f64(),
        );
        rec.param("Bayer pattern", bayer)
            .param("colour method", a.colour_method)
            .param("demosaicking", a.demosaic);
        if a.colour_method == ColourMethod::Joint {
            rec.param("joint iterations", colour.joint.iterations)
                .param(
                    "joint TV weights",
                    format!("{}:{}", colour.joint.weight, colour.joint.weight_final),
                )
                .param("chroma factor", colour.joint.chroma_factor);
        }
        let output = a.output.as_deref().context("-o OUT.npy is required")?;
        return write_colour_outputs(staged, &estimate, &rec, output);
    }
    let (estimate, info) = codedcam::parallel::with_threads(threads, || {
        method::reconstruct(solver, mask, coded, dict, options, None, Some(&observer))
    })
    .context("--threads")?
    .with_context(|| format!("reconstructing ({})", solver_context(solver)))?;
    bar.finish_and_clear();
    report(info, a.quiet);
    let rec = run_record(
        a,
        solver,
        mask.dim(),
        threads,
        started.elapsed().as_secs_f64(),
    );
    let output = a.output.as_deref().context("-o OUT.npy is required")?;
    write_outputs(staged, &estimate, &rec, output)
}

/// Prints what the solver reports: never-open pixels always, its statistics unless `quiet`.
fn report(info: SolverInfo, quiet: bool) {
    match info {
        SolverInfo::Omp(info) => {
            if let Some(n) = info.never_open {
                eprintln!(
                    "warning: {} mask pixel(s) are never open (first at (y, x) = ({}, {})); their values are \
                     inferred from neighbouring patches only",
                    n.count, n.first.0, n.first.1
                );
            }
            if !quiet {
                eprintln!(
                    "OMP: {} patches, {:.2} atoms per patch, {:.1} s",
                    info.patches,
                    info.mean_atoms,
                    info.elapsed.as_secs_f64()
                );
            }
        }
        SolverInfo::GapTv(info) if !quiet => eprintln!(
            "GAP-TV: {} iterations, {:.1} s",
            info.iterations,
            info.elapsed.as_secs_f64()
        ),
        SolverInfo::GapTv3(info) if !quiet => eprintln!(
            "GAP-TV3: {} iterations, {:.1} s",
            info.iterations,
            info.elapsed.as_secs_f64()
        ),
        SolverInfo::Desci(warm, info) if !quiet => eprintln!(
            "DeSCI: {} warm start ({} {}, {:.1} s), low-rank {} iterations, {:.1} s in all",
            warm.method.name(),
            warm.units,
            if warm.method == WarmStart::Omp {
                "patches"
            } else {
                "iterations"
            },
            warm.elapsed.as_secs_f64(),
            info.iterations,
            (warm.elapsed + info.elapsed).as_secs_f64()
        ),
        SolverInfo::PnpDict(warm, info) if !quiet => eprintln!(
            "PnP-dict: OMP warm start ({} patches, {:.1} s), dictionary prior {} iterations, {:.1} s in all",
            warm.units,
            warm.elapsed.as_secs_f64(),
            info.iterations,
            (warm.elapsed + info.elapsed).as_secs_f64()
        ),
        _ => {}
    }
}

/// Writes a colour reconstruction (T, H, W, 3): `-o` as `.npy`, RGB PNG frames, a colour GIF, the run record
/// and, with --report, the page (which shows the colour video).
fn write_colour_outputs(
    staged: Staged,
    video: &codedcam::colour::ColourVideo,
    rec: &codedcam_io::report::RunRecord,
    output: &std::path::Path,
) -> Result<()> {
    codedcam_io::save_npy(&staged.npy, video).context("writing the output (-o)")?;
    if let Some(dir) = &staged.png_dir {
        codedcam_io::colour::write_frames(dir, video.view(), codedcam_io::BitDepth::Eight)
            .context("writing the frames (--png-dir)")?;
    }
    if let Some(g) = &staged.gif {
        codedcam_io::colour::write_gif(g, &[video.view()], 8).context("writing the GIF (--gif)")?;
    }
    write_record_and_commit(staged, rec, output)
}

/// The run record of a reconstruction (no ground truth: `eval` measures against one).
fn run_record(
    a: &ReconstructArgs,
    solver: Solver,
    (t, h, w): (usize, usize, usize),
    threads: Option<usize>,
    seconds: f64,
) -> codedcam_io::report::RunRecord {
    let mut rec = super::report::record("reconstruct");
    let shown = |o: Option<String>| o.unwrap_or_else(|| "default".to_string());
    rec.param("coded image", a.coded.display())
        .param("mask", a.mask.display())
        .param("T x H x W", format!("{t} x {h} x {w}"))
        .param("solver", solver);
    if solver.needs_dictionary() || a.warm_start == WarmStart::Omp {
        rec.param(
            "dictionary",
            shown(a.dict.as_ref().map(|d| d.display().to_string())),
        )
        .param("sparsity", a.omp.sparsity)
        .param("tolerance", a.omp.tolerance)
        .param("stride", a.omp.stride);
    }
    if matches!(solver, Solver::GapTv | Solver::GapTv3) {
        rec.param("iterations", shown(a.iterations.map(|v| v.to_string())))
            .param("TV weight", shown(a.tv_weight.map(|v| v.to_string())))
            .param(
                "final TV weight",
                shown(a.tv_weight_final.map(|v| v.to_string())),
            );
    }
    if solver == Solver::Desci {
        rec.param("preset", format!("{:?}", a.preset).to_lowercase())
            .param("warm start", a.warm_start.name())
            .param("schedule", shown(a.schedule.clone()));
    }
    if solver == Solver::PnpDict {
        rec.param("schedule", shown(a.schedule.clone()));
    }
    rec.param("threads", shown(threads.map(|v| v.to_string())))
        .param("clip to [0, 1]", !a.no_clip)
        .timing(solver_label(solver), seconds);
    let name = a
        .output
        .as_deref()
        .and_then(|o| o.file_name())
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    rec.video(solver_label(solver), &name, None, None, Some(seconds));
    rec
}

/// The working set of a reconstruction, checked against the memory budget before it starts: the estimate,
/// its overlap weights and the clipped copy for PNG frames (T·H·W f32 each; three more with --report), the
/// mask's operator, the dictionary with its per-mask tables, and each thread's patch scratch. When the
/// solver runs OMP (`omp`, and the OMP warm start of `pnp-dict` and `desci --warm-start omp`), the mask's
/// operator is then built (the first check counts it) and the patch solver's own figure
/// ([`working_set`](codedcam::solve::patch_sparse::working_set): the table over the mask's distinct
/// temporal patterns with the filters' copies, or the regrouped dictionary, and each thread's scratch)
/// replaces the tables and scratch of the first (`omp` on a grey capture) or is checked as well (the warm
/// starts, `--bayer`). `omp`: the mask, the solver's options and the solver.
/// `held`: bytes held on top (a whole capture's images and videos).
pub(super) fn estimate_memory(
    a: &ReconstructArgs,
    (t, h, w): (usize, usize, usize),
    dict: Option<&codedcam::dict::Dictionary>,
    threads: Option<usize>,
    held: u128,
    omp: (&codedcam::sensing::Mask, &SolverOptions, Solver),
) -> Result<()> {
    use crate::budget::bytes;
    let video = bytes(&[t, h, w], 4);
    let (atoms, dim) = dict.map_or((0, 0), |d| (d.len(), d.dim()));
    let threads =
        threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |p| p.get()));
    let per_thread = bytes(&[atoms.max(1), dim.max(64)], 4 * 4) + (8 << 20);
    // --report reads the estimate back and builds its animation (a clipped copy, the GIF's frames).
    let copies = if a.report { 8 } else { 5 };
    let what = format!(
        "reconstructing {t} x {h} x {w} (T x H x W){}",
        dict.map_or(String::new(), |d| format!(" with {} atoms", d.len()))
    );
    let context = || format!("before reading on (--mask {})", a.mask.display());
    let generic =
        video * copies + bytes(&[atoms, dim], 4 * 3) + per_thread * threads as u128 + held;
    let (mask, options, solver) = omp;
    // Every solver with a dictionary runs the patch solver (OMP itself, or as the warm start of pnp-dict
    // and desci --warm-start omp).
    let Some(d) = dict.filter(|_| options.needs_dictionary(solver)) else {
        return crate::budget::check(&what, generic).with_context(context);
    };
    // OMP alone takes what the patch solver counts (the generic figure, 16 bytes per dictionary value per
    // thread, is far above it on many threads); the warm starts add it to the rest of their solver, and a
    // colour capture (--bayer) solves each channel through its own mask. First what is held before the
    // mask's operator is built (the operator is one of the video-sized copies).
    let exact = solver == Solver::Omp && a.bayer.is_none();
    let held_now = video * copies + bytes(&[atoms, dim], 4) + held;
    let first = if exact { held_now } else { generic };
    crate::budget::check(&what, first).with_context(context)?;
    let op = mask.operator().context("--mask")?;
    // Settings the solver refuses are reported by the solver, with their flags, before it allocates.
    let Ok(set) = codedcam::solve::patch_sparse::working_set(
        op.mask(),
        d.len(),
        d.patch(),
        &options.patch_sparse(),
        threads,
    ) else {
        return Ok(());
    };
    let omp_total = held_now + set + (8u128 << 20) * threads as u128;
    let total = if exact {
        omp_total
    } else {
        generic.max(omp_total)
    };
    crate::budget::check(&what, total).with_context(context)
}

/// Parses `--schedule GREY:ITERATIONS,...`.
/// The joint colour refinement's settings from `--joint-iterations`, `--joint-weight` and
/// `--chroma-factor` (refused with another colour method), checked.
fn joint_params(a: &ReconstructArgs) -> Result<JointParams> {
    let given =
        a.joint_iterations.is_some() || a.joint_weight.is_some() || a.chroma_factor.is_some();
    if given && a.colour_method != ColourMethod::Joint {
        bail!(
            "--joint-iterations, --joint-weight and --chroma-factor apply to --colour-method joint only \
             (got --colour-method {})",
            a.colour_method
        );
    }
    let weight = match &a.joint_weight {
        Some(w) => {
            let (first, last) = w.split_once(':').with_context(|| {
                format!("--joint-weight: '{w}' is not FIRST:LAST (e.g. 0.15:0.05)")
            })?;
            let num = |v: &str| -> Result<f32> {
                v.trim()
                    .parse()
                    .with_context(|| format!("--joint-weight: '{v}' is not a number"))
            };
            Some((num(first)?, num(last)?))
        }
        None => None,
    };
    JointParams::with_overrides(a.joint_iterations, weight, a.chroma_factor)
        .map_err(|e| anyhow::anyhow!("--colour-method joint: {e}"))
}

fn parse_schedule(s: &str) -> Result<Vec<(f32, usize)>> {
    s.split(',')
        .map(|stage| {
            let (g, n) = stage.split_once(':').with_context(|| {
                format!(
                    "--schedule: stage '{stage}' is not GREY:ITERATIONS (e.g. 25:10,12:10,6:10)"
                )
            })?;
            let g: f32 = g.trim().parse().with_context(|| {
                format!("--schedule: '{g}' is not a noise level in grey levels")
            })?;
            let n: usize = n
                .trim()
                .parse()
                .with_context(|| format!("--schedule: '{n}' is not a number of iterations"))?;
            Ok((g, n))
        })
        .collect()
}

pub(super) fn solver_label(s: Solver) -> &'static str {
    match s {
        Solver::Omp => "OMP",
        Solver::GapTv => "GAP-TV",
        Solver::ThinOut => "thin-out",
        Solver::FlexibleVoxels => "flexible voxels",
        Solver::P2c2 => "P2C2",
        Solver::GapTv3 => "GAP-TV3",
        Solver::Desci => "DeSCI",
        Solver::PnpDict => "PnP-dict",
    }
}

/// What the error context says about a failed reconstruction.
pub(super) fn solver_context(s: Solver) -> &'static str {
    match s {
        Solver::ThinOut => "thin-out; the mask must be a thin-out mask",
        Solver::FlexibleVoxels => "flexible voxels; the mask must be a grid mask",
        other => solver_label(other),
    }
}

pub(super) fn warn_never_open(op: &codedcam::sensing::CodedExposure) {
    let g = op.gram_diagonal();
    let count = g.iter().filter(|&&v| v == 0.0).count();
    if let Some(((y, x), _)) = g.indexed_iter().find(|&(_, &v)| v == 0.0) {
        eprintln!("warning: {count} mask pixel(s) are never open (first at (y, x) = ({y}, {x}))");
    }
}

fn write_outputs(
    staged: Staged,
    video: &Video,
    rec: &codedcam_io::report::RunRecord,
    output: &std::path::Path,
) -> Result<()> {
    if staged.tiff {
        codedcam_io::save_tiff(&staged.npy, video)
    } else {
        codedcam_io::save_npy(&staged.npy, video)
    }
    .context("writing the output (-o)")?;
    if let Some(dir) = &staged.png_dir {
        let shown = video.mapv(|v| v.clamp(0.0, 1.0));
        codedcam_io::save_png_frames(dir, shown.view(), codedcam_io::BitDepth::Eight)
            .context("writing the frames (--png-dir)")?;
    }
    if let Some(g) = &staged.gif {
        codedcam_io::save_gif(g, &[video.view()], 8).context("writing the GIF (--gif)")?;
    }
    write_record_and_commit(staged, rec, output)
}

/// Writes the run record (and the report) of a reconstruction whose outputs are staged, then puts every
/// output in place together.
fn write_record_and_commit(
    staged: Staged,
    rec: &codedcam_io::report::RunRecord,
    output: &std::path::Path,
) -> Result<()> {
    let base = output
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    let name = rec.videos[0].path.as_str();
    super::report::write(
        rec,
        &staged.record,
        staged.html.as_deref(),
        base,
        &[(name, &staged.npy)],
    )?;
    staged
        .outputs
        .commit()
        .context("putting the outputs in place (-o, --png-dir, --gif, the run record, --report)")
}
