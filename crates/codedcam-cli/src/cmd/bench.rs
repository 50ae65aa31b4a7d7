use crate::out::outln;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use codedcam::dict::ksvd::{bench_iteration, random_patches};
use codedcam::solve::bench::{reconstruct_case, BenchCase, REFERENCE_PEAK_GFLOPS};

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Time the per-patch OMP reconstruction: by default 450 x 300, T = 36, K = 10 000 random unit-norm atoms,
    /// M = 7, stride 1, 10 atoms per patch, a random single-bump mask (L = 4)
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Reconstruct(ReconstructBench),
    /// Time one K-SVD iteration: by default 100 000 random 7x7x9 patches, 1 000 atoms, sparsity 8
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Train(TrainBench),
}

#[derive(Debug, Args)]
pub struct ReconstructBench {
    /// The small variant (96 x 96, K = 2 000)
    #[arg(long)]
    quick: bool,
    /// Worker threads [default: all cores]
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// Image width in pixels
    #[arg(long, value_name = "W")]
    width: Option<usize>,
    /// Image height in pixels
    #[arg(long, value_name = "H")]
    height: Option<usize>,
    /// Sub-frames T
    #[arg(long, value_name = "T")]
    frames: Option<usize>,
    /// Dictionary atoms K
    #[arg(long, value_name = "K")]
    atoms: Option<usize>,
    /// Bump length L of the mask
    #[arg(long, value_name = "L")]
    bump: Option<usize>,
}

#[derive(Debug, Args)]
pub struct TrainBench {
    /// The large case instead: 100 000 patches of 7x7x36, 10 000 atoms
    #[arg(long)]
    large: bool,
    /// Training patches
    #[arg(long, value_name = "P")]
    patches: Option<usize>,
    /// Atoms K
    #[arg(long, value_name = "K")]
    atoms: Option<usize>,
}

pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Reconstruct(a) => {
            let mut case = if a.quick {
                BenchCase::quick()
            } else {
                BenchCase::paper()
            };
            case.params.threads = crate::budget::threads(a.threads)?;
            case.width = a.width.unwrap_or(case.width);
            case.height = a.height.unwrap_or(case.height);
            case.frames = a.frames.unwrap_or(case.frames);
            case.atoms = a.atoms.unwrap_or(case.atoms);
            case.bump = a.bump.unwrap_or(case.bump);
            super::check_video_memory(
                "the benchmark case (--frames / --height / --width)",
                (case.frames, case.height, case.width),
                8,
            )?;
            let (r, info) = reconstruct_case(&case, None).context("running the benchmark case")?;
            outln!(
                "reconstruct {}x{} T={} K={} M={} L={} stride {} sparsity {} ({:?})",
                case.width,
                case.height,
                case.frames,
                case.atoms,
                case.patch,
                case.bump,
                case.params.stride,
                case.params.sparsity,
                info.sensing
            )?;
            outln!(
                "  {} patches in {:.2} s ({:.0} patches/s; set-up {:.2} s), {:.2} atoms/patch",
                r.patches,
                r.seconds,
                r.patches_per_second,
                r.setup_seconds,
                r.mean_atoms
            )?;
            outln!(
                "  correlations {:.3} TFLOP, {:.1} GFLOP/s = {:.1} % of {REFERENCE_PEAK_GFLOPS} GFLOP/s",
                r.correlation_flops / 1e12,
                r.gflops,
                100.0 * r.fraction_of_peak
            )?;
        }
        BenchCommand::Train(a) => {
            let (frames, default_atoms) = if a.large { (36, 10_000) } else { (9, 1000) };
            let patches = a.patches.unwrap_or(100_000);
            let atoms = a.atoms.unwrap_or(default_atoms);
            let data = random_patches(patches, frames, 7, 1);
            let info = bench_iteration(data.view(), frames, 7, atoms, 8, 7)
                .context("running the benchmark")?;
            let t = info.timings;
            outln!(
                "K-SVD iteration: {patches} patches of 7x7x{frames}, {atoms} atoms, sparsity 8"
            )?;
            outln!(
                "  total {:.2} s: Gram {:.2} s, coding {:.2} s, atom update {:.2} s, error {:.2} s, clean-up {:.2} s",
                info.elapsed.as_secs_f64(),
                t.gram.as_secs_f64(),
                t.coding.as_secs_f64(),
                t.atom_update.as_secs_f64(),
                t.error.as_secs_f64(),
                t.cleanup.as_secs_f64()
            )?;
        }
    }
    Ok(())
}
