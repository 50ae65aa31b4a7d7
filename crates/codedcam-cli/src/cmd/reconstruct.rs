use crate::{dictfile, input};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use codedcam::solve::method::{self, Solver, SolverInfo, SolverOptions, SolverProgress};
use codedcam::solve::patch_sparse::PatchSparseParams;
use codedcam::video::{fmt_shape, Video};
use indicatif::{ProgressBar, ProgressStyle};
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
}

impl From<SolverArg> for Solver {
    fn from(s: SolverArg) -> Self {
        match s {
            SolverArg::Omp => Solver::Omp,
            SolverArg::GapTv => Solver::GapTv,
            SolverArg::ThinOut => Solver::ThinOut,
            SolverArg::FlexibleVoxels => Solver::FlexibleVoxels,
            SolverArg::P2c2 => Solver::P2c2,
        }
    }
}

/// Flags of the patch-sparse (OMP) solver, shared with the demo.
#[derive(Debug, Args, Clone)]
pub struct OmpArgs {
    /// OMP: at most this many atoms per patch
    #[arg(long, value_name = "S", default_value_t = SolverOptions::default().sparsity)]
    pub sparsity: usize,
    /// OMP: stop a patch once its residual norm is at most E times the norm of its coded patch (relative)
    #[arg(long, value_name = "E", default_value_t = SolverOptions::default().tolerance)]
    pub tolerance: f32,
    /// OMP: patch step in pixels (1 = every overlapping patch; at most M); the last row and column of
    /// patches always touch the border
    #[arg(long, value_name = "K", default_value_t = SolverOptions::default().stride)]
    pub stride: usize,
}

impl OmpArgs {
    /// The solver settings of these flags (the other settings at their defaults).
    pub fn options(&self, threads: Option<usize>) -> SolverOptions {
        SolverOptions {
            sparsity: self.sparsity,
            tolerance: self.tolerance,
            stride: self.stride,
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
    /// Coded image (H, W), or a stack (N, H, W) with --index: .npy, .mat (with --var), PNG
    #[arg(value_name = "CODED")]
    coded: PathBuf,
    /// Variable name of the coded image inside a .mat file
    #[arg(long, value_name = "NAME")]
    var: Option<String>,
    /// Which coded image of an (N, H, W) stack (0-based)
    #[arg(long, value_name = "I")]
    index: Option<usize>,
    /// Divide the coded image by this number first (e.g. 255 for a coded image stored in 8-bit grey units);
    /// the solvers expect the sum over open sub-frames of [0, 1] video
    #[arg(long, value_name = "D")]
    coded_divide: Option<f32>,
    /// CODED is a raw capture: subtract the dark frame and divide by the flat field of this calibration folder
    /// (written by `codedcam calibrate`: dark.npy, flat.npy), giving sum-of-sub-frames units
    #[arg(long, value_name = "DIR", conflicts_with = "coded_divide")]
    calibration: Option<PathBuf>,
    /// Bit depth of a raw 16-bit capture with --calibration (8 to 16) [default: 8 for u8 data, 16 for u16]
    #[arg(long, value_name = "B", requires = "calibration")]
    bits: Option<u32>,
    /// Shutter mask (T, H, W): binary 0/1, or a measured real-valued mask in [0, 1]
    #[arg(long, value_name = "MASK")]
    mask: PathBuf,
    /// Variable name of the mask inside a .mat file
    #[arg(long, value_name = "NAME")]
    mask_var: Option<String>,
    /// Dictionary (.npy (K, T, M, M)) for OMP [default: the built-in dictionary for the mask's T]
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
    /// Worker threads [default: all cores]; the result is the same for any number
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// Keep estimates outside [0, 1] instead of clipping them to the valid video range
    #[arg(long)]
    no_clip: bool,
    /// Hide the progress bar
    #[arg(long, short)]
    quiet: bool,
    /// Output video (.npy, (T, H, W) f32)
    #[arg(short, long, value_name = "OUT.npy")]
    output: PathBuf,
    /// Also write the frames as 8-bit PNGs into this folder
    #[arg(long, value_name = "DIR")]
    png_dir: Option<PathBuf>,
    /// Also write an animated GIF
    #[arg(long, value_name = "FILE")]
    gif: Option<PathBuf>,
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

fn progress_bar(quiet: bool, total: u64, what: &str) -> ProgressBar {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed}, ETA {eta})",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(what.to_string());
    bar
}

/// A raw capture normalised by a calibration folder's dark and flat frames.
fn load_raw_coded(
    a: &ReconstructArgs,
    dir: &std::path::Path,
    frames: usize,
) -> Result<ndarray::Array2<f32>> {
    use codedcam::prototype::{Photometric, PhotometricParams};
    let raw = super::capture::load_frame(&a.coded, a.bits, "CODED")?;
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

pub fn run(a: ReconstructArgs) -> Result<()> {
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
    if let Some(n) = a.threads {
        if n == 0 {
            bail!("--threads must be at least 1");
        }
    }
    let solver = Solver::from(a.solver);
    let dict = match (solver, &a.dict) {
        (Solver::Omp, Some(p)) => Some(dictfile::load(p, "--dict")?),
        (Solver::Omp, None) => {
            Some(codedcam_io::builtin::dictionary(t).context("--dict not given")?)
        }
        _ => None,
    };
    let options = SolverOptions {
        iterations: a.iterations,
        tv_weight: a.tv_weight,
        tv_weight_final: a.tv_weight_final,
        clip: !a.no_clip,
        // The pool is built once for the command, below, not per library call.
        ..a.omp.options(None)
    };
    options.validate(solver).context(match solver {
        Solver::Omp => "--sparsity / --tolerance / --stride",
        _ => "--iterations / --tv-weight",
    })?;
    if solver == Solver::GapTv {
        warn_never_open(&mask.operator().context("--mask")?);
    }
    let bar = progress_bar(a.quiet, 0, solver_label(solver));
    let observer = |p: SolverProgress| {
        bar.set_length(p.total as u64);
        bar.set_position(p.done as u64);
        if solver == Solver::P2c2 {
            bar.set_message(p.stage);
        }
    };
    let (estimate, info) = codedcam::parallel::with_threads(a.threads, || {
        method::reconstruct(
            solver,
            &mask,
            coded.view(),
            dict.as_ref(),
            &options,
            None,
            Some(&observer),
        )
    })
    .context("--threads")?
    .with_context(|| format!("reconstructing ({})", solver_context(solver)))?;
    bar.finish_and_clear();
    match info {
        SolverInfo::Omp(info) => {
            if let Some(n) = info.never_open {
                eprintln!(
                    "warning: {} mask pixel(s) are never open (first at (y, x) = ({}, {})); their values are \
                     inferred from neighbouring patches only",
                    n.count, n.first.0, n.first.1
                );
            }
            if !a.quiet {
                eprintln!(
                    "OMP: {} patches, {:.2} atoms per patch, {:.1} s",
                    info.patches,
                    info.mean_atoms,
                    info.elapsed.as_secs_f64()
                );
            }
        }
        SolverInfo::GapTv(info) if !a.quiet => eprintln!(
            "GAP-TV: {} iterations, {:.1} s",
            info.iterations,
            info.elapsed.as_secs_f64()
        ),
        _ => {}
    }
    write_outputs(&a, &estimate)
}

fn solver_label(s: Solver) -> &'static str {
    match s {
        Solver::Omp => "OMP",
        Solver::GapTv => "GAP-TV",
        Solver::ThinOut => "thin-out",
        Solver::FlexibleVoxels => "flexible voxels",
        Solver::P2c2 => "P2C2",
    }
}

/// What the error context says about a failed reconstruction.
fn solver_context(s: Solver) -> &'static str {
    match s {
        Solver::ThinOut => "thin-out; the mask must be a thin-out mask",
        Solver::FlexibleVoxels => "flexible voxels; the mask must be a grid mask",
        other => solver_label(other),
    }
}

fn warn_never_open(op: &codedcam::sensing::CodedExposure) {
    let g = op.gram_diagonal();
    let count = g.iter().filter(|&&v| v == 0.0).count();
    if let Some(((y, x), _)) = g.indexed_iter().find(|(_, &v)| v == 0.0) {
        eprintln!("warning: {count} mask pixel(s) are never open (first at (y, x) = ({y}, {x}))");
    }
}

fn write_outputs(a: &ReconstructArgs, video: &Video) -> Result<()> {
    codedcam_io::save_npy(&a.output, video)
        .with_context(|| format!("writing {} (-o)", a.output.display()))?;
    if let Some(dir) = &a.png_dir {
        let shown = video.mapv(|v| v.clamp(0.0, 1.0));
        codedcam_io::save_png_frames(dir, shown.view(), codedcam_io::BitDepth::Eight)
            .with_context(|| format!("writing {} (--png-dir)", dir.display()))?;
    }
    if let Some(g) = &a.gif {
        codedcam_io::save_gif(g, &[video.view()], 8)
            .with_context(|| format!("writing {} (--gif)", g.display()))?;
    }
    Ok(())
}
