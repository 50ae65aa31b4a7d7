use crate::out::outln;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use codedcam::cpu::{fma_peak, model_name, Features, FmaPeak};
use codedcam::dict::ksvd::{bench_iteration, random_patches};
use codedcam::parallel::{current_threads, with_threads};
use codedcam::solve::bench::{reconstruct_case, BenchCase};
use std::time::Duration;

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Time the per-patch OMP reconstruction: by default 450 x 300, T = 36, K = 10 000 random unit-norm atoms,
    /// M = 7, stride 1, 10 atoms per patch, a random single-bump mask (L = 4)
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Reconstruct(ReconstructBench),
    /// Time one K-SVD iteration: by default 100 000 random 7x7x9 patches, 1 000 atoms, sparsity 8
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Train(TrainBench),
    /// Measure this machine's f32 multiply-add peak (widest FMA, registers only) on 1 thread and on all
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Peak(PeakBench),
}

#[derive(Debug, Args)]
pub struct PeakBench {
    /// Threads of the "all threads" figure [default: all cores]
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// Seconds per figure (the best of repetitions is kept)
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    seconds: f64,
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
    /// Skip the FMA-peak probe (run before and after the reconstruction, about 1 s each)
    #[arg(long)]
    no_peak: bool,
    /// Compare kernels in one run, e.g. `avx512,vnni`: each round runs them one after the other on the same
    /// case, and the summary gives each one's best and median time and its ratio to the first's median (on
    /// a noisy machine, the way to see a few per cent) [default: the selected kernel]
    #[arg(long, value_name = "LIST")]
    kernels: Option<String>,
    /// Rounds of the comparison (1 to 1000)
    #[arg(long, value_name = "N", default_value_t = 1)]
    rounds: usize,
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

/// Seconds of CPU time (user + system) this process has used so far (Linux; `None` elsewhere).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses and may hold spaces): utime is the 14th
    // field, stime the 15th, in clock ticks (100 per second on Linux).
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn peak_line(p: &FmaPeak) -> String {
    format!(
        "{:.1} GFLOP/s on {} thread{} ({})",
        p.gflops,
        p.threads,
        if p.threads == 1 { "" } else { "s" },
        p.probe
    )
}

fn machine_line() -> String {
    format!(
        "CPU: {} [{}]",
        model_name().unwrap_or_else(|| "unknown model".to_string()),
        Features::get().names()
    )
}

pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Peak(a) => {
            if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 600.0) {
                anyhow::bail!("--seconds must be in (0, 600], got {}", a.seconds);
            }
            let all = match crate::budget::threads(a.threads)? {
                Some(0) => anyhow::bail!("--threads must be at least 1"),
                Some(n) => n,
                None => std::thread::available_parallelism().map_or(1, |n| n.get()),
            };
            let d = Duration::from_secs_f64(a.seconds);
            outln!("{}", machine_line())?;
            let one = fma_peak(1, d);
            outln!("f32 FMA peak: {}", peak_line(&one))?;
            if all > 1 {
                let many = fma_peak(all, d);
                outln!("f32 FMA peak: {}", peak_line(&many))?;
            }
        }
        BenchCommand::Reconstruct(a) => {
            let mut case = if a.quick {
                BenchCase::quick()
            } else {
                BenchCase::paper()
            };
            case.width = a.width.unwrap_or(case.width);
            case.height = a.height.unwrap_or(case.height);
            case.frames = a.frames.unwrap_or(case.frames);
            case.atoms = a.atoms.unwrap_or(case.atoms);
            case.bump = a.bump.unwrap_or(case.bump);
            // One pool for the whole command: the probes and the reconstruction run on the same threads.
            let no_peak = a.no_peak;
            super::check_video_memory(
                "the benchmark case (--frames / --height / --width)",
                (case.frames, case.height, case.width),
                8,
            )?;
            if a.kernels.is_some() || a.rounds != 1 {
                return compare(&a, case);
            }
            let (r, info, peaks, cpu) =
                with_threads(crate::budget::threads(a.threads)?, || -> Result<_> {
                    let threads = current_threads();
                    let probe =
                        |n: usize| (!no_peak).then(|| fma_peak(n, Duration::from_millis(700)));
                    let (before, one) = (probe(threads), probe(1));
                    let cpu0 = cpu_seconds();
                    let (r, info) =
                        reconstruct_case(&case, None).context("running the benchmark case")?;
                    let cpu = cpu0.zip(cpu_seconds()).map(|(a, b)| b - a);
                    let after = probe(threads);
                    Ok((r, info, before.zip(after).zip(one), cpu))
                })
                .context("--threads")??;
            outln!("{}", machine_line())?;
            outln!(
                "reconstruct {}x{} T={} K={} M={} L={} stride {} sparsity {} ({:?}, {} kernel)",
                case.width,
                case.height,
                case.frames,
                case.atoms,
                case.patch,
                case.bump,
                case.params.stride,
                case.params.rule.max_atoms().unwrap_or(0),
                info.sensing,
                info.kernel
            )?;
            outln!(
                "  {} patches in {:.2} s ({:.0} patches/s; set-up {:.2} s), {:.2} atoms/patch",
                r.patches,
                r.seconds,
                r.patches_per_second,
                r.setup_seconds,
                r.mean_atoms
            )?;
            if let Some(c) = cpu {
                outln!(
                    "  CPU time {:.2} s (set-up included; {:.2} cores busy on average)",
                    c,
                    c / (r.seconds + r.setup_seconds)
                )?;
            }
            outln!(
                "  effective rate: the brute-force sweep's {:.3} TFLOP of correlations / wall time = {:.1} GFLOP/s",
                r.correlation_flops / 1e12,
                r.gflops,
            )?;
            if let Some(((before, after), one)) = peaks {
                // The higher of the two probes: the fraction is then a lower bound.
                let peak = before.gflops.max(after.gflops);
                outln!(
                    "  = {:.1} % of this machine's f32 FMA peak measured in this run ({:.1} GFLOP/s on {} threads; \
                     {:.1} before, {:.1} after; {})",
                    100.0 * r.gflops / peak,
                    peak,
                    before.threads,
                    before.gflops,
                    after.gflops,
                    before.probe
                )?;
                if let Some(c) = cpu {
                    // Per second of CPU time the process got: on a shared machine, where the wall time
                    // also counts the time others held the cores.
                    let per_cpu = r.correlation_flops / c / 1e9;
                    outln!(
                        "  per CPU-second: {:.1} GFLOP/s = {:.1} % of the 1-thread peak ({:.1} GFLOP/s)",
                        per_cpu,
                        100.0 * per_cpu / one.gflops,
                        one.gflops
                    )?;
                }
            }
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

/// `bench reconstruct --kernels LIST --rounds N`: the kernels one after the other in each round, each run's
/// time, then per kernel the best and median times, the median's share of the FMA peak (probed before and
/// after) and its ratio to the first kernel's median; the outputs must be bitwise equal throughout.
fn compare(a: &ReconstructBench, case: BenchCase) -> Result<()> {
    use codedcam::cpu::Kernel;
    if !(1..=1000).contains(&a.rounds) {
        anyhow::bail!("--rounds must be in 1..=1000, got {}", a.rounds);
    }
    let kernels = match &a.kernels {
        Some(list) => Kernel::parse_list(list).context("--kernels")?,
        None => vec![Kernel::select(None).context("--kernels")?],
    };
    for &k in &kernels {
        Kernel::select(Some(k)).context("--kernels")?;
    }
    let no_peak = a.no_peak;
    let (times, checksums, peak, threads, flops) =
        with_threads(crate::budget::threads(a.threads)?, || -> Result<_> {
            let threads = current_threads();
            let probe = || (!no_peak).then(|| fma_peak(threads, Duration::from_millis(700)));
            let before = probe();
            let mut times = vec![Vec::new(); kernels.len()];
            let mut checksums = Vec::new();
            let mut flops = 0.0;
            outln!("{}", machine_line())?;
            for round in 1..=a.rounds {
                for (i, &k) in kernels.iter().enumerate() {
                    let mut c = case.clone();
                    c.params.kernel = Some(k);
                    let (r, _) =
                        reconstruct_case(&c, None).context("running the benchmark case")?;
                    outln!(
                        "  round {round}, {k}: {:.2} s ({:.1} GFLOP/s effective)",
                        r.seconds,
                        r.gflops
                    )?;
                    times[i].push(r.seconds);
                    checksums.push(r.checksum);
                    flops = r.correlation_flops;
                }
            }
            let peak = before.zip(probe()).map(|(b, a)| b.gflops.max(a.gflops));
            Ok((times, checksums, peak, threads, flops))
        })
        .context("--threads")??;
    let median = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s[(s.len() - 1) / 2]
    };
    let base = median(&times[0]);
    outln!(
        "reconstruct {}x{} T={} K={} on {threads} threads, {} rounds:",
        case.width,
        case.height,
        case.frames,
        case.atoms,
        a.rounds
    )?;
    for (k, t) in kernels.iter().zip(&times) {
        let best = t.iter().copied().fold(f64::INFINITY, f64::min);
        let med = median(t);
        let rate = flops / med / 1e9;
        outln!(
            "  {k}: best {best:.2} s, median {med:.2} s = {rate:.1} GFLOP/s effective{}; {:.2}x the {} \
             kernel's median",
            peak.map_or(String::new(), |p| format!(
                " = {:.1} % of the FMA peak measured in this run ({p:.1} GFLOP/s)",
                100.0 * rate / p
            )),
            base / med,
            kernels[0],
        )?;
    }
    if checksums.iter().any(|&c| c != checksums[0]) {
        anyhow::bail!(
            "the kernels' reconstructions differ (checksums {checksums:x?}): every kernel must select the \
             same atoms; please report this"
        );
    }
    outln!("  outputs: bitwise equal across kernels and rounds")?;
    Ok(())
}
