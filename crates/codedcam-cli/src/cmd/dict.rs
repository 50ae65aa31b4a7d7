use crate::dictfile;
use crate::out::outln;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use codedcam::dict::{self, Dictionary};
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum DictCommand {
    /// The 3D DCT-II: orthonormal and complete (M*M*T atoms), or over-complete with --atoms K
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Dct(AnalyticArgs),
    /// The orthonormal 3D unbalanced Haar (complete, M*M*T atoms; any size, powers of two or not)
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Haar(AnalyticArgs),
    /// A random dictionary: i.i.d. Gaussian atoms normalised to unit norm (--atoms K required)
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Random(AnalyticArgs),
    /// Concatenate dictionaries of the same T and M (e.g. 20 x 5000 atoms learned from 20 videos)
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Merge(MergeArgs),
    /// Write one of the dictionaries shipped with codedcam (learned with `codedcam train` on synthetic video
    /// and Big Buck Bunny), or list them
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Builtin(BuiltinArgs),
    /// Store a dictionary as a float16 .npy (half the size), the format of the shipped dictionaries
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Pack(PackArgs),
    /// Compare dictionaries by how well they represent patches of held-out videos (the paper's Fig. 6b):
    /// sparse-code random patches with Batch-OMP and report the representation PSNR
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Eval(EvalArgs),
    /// Print a dictionary's shape and check its atoms
    #[command(after_help = crate::cmd::EXIT_CODES)]
    Info(InfoArgs),
}

#[derive(Debug, Args)]
pub struct AnalyticArgs {
    /// Spatial patch side M in pixels
    #[arg(long, value_name = "M")]
    patch: usize,
    /// Sub-frames T per patch
    #[arg(long, value_name = "T")]
    frames: usize,
    /// Number of atoms K [default: M*M*T, the complete basis; required for random]
    #[arg(long, value_name = "K")]
    atoms: Option<usize>,
    /// Random seed (random only)
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// Output dictionary (.npy, (K, T, M, M) f32)
    #[arg(short, long, value_name = "D.npy")]
    output: PathBuf,
}

#[derive(Debug, Args)]
pub struct MergeArgs {
    /// Input dictionaries (.npy (K, T, M, M))
    #[arg(value_name = "DICT", required = true, num_args = 1..)]
    inputs: Vec<PathBuf>,
    /// Output dictionary
    #[arg(short, long, value_name = "D.npy")]
    output: PathBuf,
}

#[derive(Debug, Args)]
pub struct BuiltinArgs {
    /// Sub-frames T of the wanted dictionary, 2 to 36 (a shipped one, or one resampled from the nearest)
    /// [default: list the built-in dictionaries]
    #[arg(long, value_name = "T", requires = "output")]
    frames: Option<usize>,
    /// Output dictionary (.npy, (K, T, M, M) f32)
    #[arg(short, long, value_name = "D.npy", requires = "frames")]
    output: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct PackArgs {
    /// Input dictionary (.npy (K, T, M, M) f32)
    #[arg(value_name = "D.npy")]
    input: PathBuf,
    /// Output float16 .npy
    #[arg(short, long, value_name = "OUT.npy")]
    output: PathBuf,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Dictionaries to compare (same T and M)
    #[arg(long = "dict", value_name = "D.npy", required = true, num_args = 1..)]
    dicts: Vec<PathBuf>,
    /// Held-out videos (.npy, PNG folders, .mat with --var, scene:NAME[:TxHxW[:SEED]])
    #[arg(value_name = "VIDEO", required = true, num_args = 1..)]
    videos: Vec<String>,
    /// Variable name inside .mat files
    #[arg(long, value_name = "NAME")]
    var: Option<String>,
    /// Atoms per patch
    #[arg(long, value_name = "S", default_value_t = 8)]
    sparsity: usize,
    /// Patches sampled (non-flat, no augmentation)
    #[arg(long, value_name = "P", default_value_t = 20_000)]
    samples: usize,
    /// Random seed of the patch sample
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// Print JSON
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// Dictionary file
    #[arg(value_name = "D.npy")]
    input: PathBuf,
}

/// Checks that a dictionary of `atoms` atoms of `frames x patch x patch` (with `copies` copies of its f32
/// atoms: construction, the (K, T, M, M) array written, the file's bytes) fits the memory budget.
fn check_dictionary_memory(
    what: &str,
    atoms: u128,
    frames: usize,
    patch: usize,
    copies: u128,
) -> Result<()> {
    let dim = crate::budget::bytes(&[frames, patch, patch], 1);
    crate::budget::check(
        &format!("{what}: {atoms} atoms of {frames} x {patch} x {patch} (T x M x M)"),
        atoms.saturating_mul(dim).saturating_mul(4 * copies),
    )
}

fn analytic_file(kind: dict::Analytic, a: &AnalyticArgs) -> Result<()> {
    let out = super::Output::file(&a.output, "-o")?;
    let complete = crate::budget::bytes(&[a.frames, a.patch, a.patch], 1);
    let atoms = a.atoms.map_or(complete, |k| k as u128);
    // The analytic bases build their 1-D factors, then the atoms, then the array written.
    check_dictionary_memory(
        "the dictionary (--patch / --frames / --atoms)",
        atoms,
        a.frames,
        a.patch,
        3,
    )?;
    let d = dict::analytic(kind, a.frames, a.patch, a.atoms, a.seed)
        .context("--patch / --frames / --atoms")?;
    dictfile::save(&out.path, &d)?;
    out.commit()
}

pub fn run(cmd: DictCommand) -> Result<()> {
    match cmd {
        DictCommand::Dct(a) => analytic_file(dict::Analytic::Dct, &a),
        DictCommand::Haar(a) => analytic_file(dict::Analytic::Haar, &a),
        DictCommand::Random(a) => analytic_file(dict::Analytic::Random, &a),
        DictCommand::Merge(a) => {
            let out = super::Output::file(&a.output, "-o")?;
            let ds: Vec<Dictionary> = a
                .inputs
                .iter()
                .map(|p| dictfile::load(p, "DICT"))
                .collect::<Result<_>>()?;
            let total: u128 = ds.iter().map(|d| d.len() as u128).sum();
            check_dictionary_memory("merging (DICT...)", total, ds[0].frames(), ds[0].patch(), 3)?;
            let d = dict::ksvd::merge(&ds).context("merging (DICT...)")?;
            dictfile::save(&out.path, &d)?;
            out.commit()
        }
        DictCommand::Builtin(a) => match (a.frames, a.output) {
            (Some(t), Some(target)) => {
                let out = super::Output::file(&target, "-o")?;
                let d = codedcam_io::builtin::dictionary(t).context("--frames")?;
                dictfile::save(&out.path, &d)?;
                out.commit()
            }
            _ => {
                outln!("{:>4} {:>3} {:>6}  description", "T", "M", "K")?;
                for b in codedcam_io::builtin::list() {
                    outln!(
                        "{:>4} {:>3} {:>6}  {}",
                        b.frames,
                        b.patch,
                        b.atoms,
                        b.description
                    )?;
                }
                let (lo, hi) = (
                    codedcam_io::builtin::MIN_FRAMES,
                    codedcam_io::builtin::MAX_FRAMES,
                );
                outln!(
                    "other T from {lo} to {hi}: the shipped dictionary nearest in sub-frame rate, resampled \
                     in time by area (T = 9 up to T = 12, T = 18 above)"
                )?;
                Ok(())
            }
        },
        DictCommand::Pack(a) => {
            let out = super::Output::file(&a.output, "-o")?;
            let d = dictfile::load(&a.input, "D.npy")?;
            let bytes = codedcam_io::builtin::encode_f16(&d);
            codedcam_io::atomic::write_file(&out.path, |w| {
                w.write_all(&bytes)
                    .map_err(|e| codedcam_io::Error::io(&a.output, "cannot write", e))
            })
            .with_context(|| format!("writing {} (-o)", a.output.display()))?;
            out.commit()
        }
        DictCommand::Eval(a) => {
            let ds: Vec<Dictionary> = a
                .dicts
                .iter()
                .map(|p| dictfile::load(p, "--dict"))
                .collect::<Result<_>>()?;
            let (t, m) = (ds[0].frames(), ds[0].patch());
            if let Some((p, d)) = a
                .dicts
                .iter()
                .zip(&ds)
                .find(|(_, d)| (d.frames(), d.patch()) != (t, m))
            {
                bail!(
                    "{}: its atoms are {}x{}x{} but the first dictionary's are {t}x{m}x{m} (--dict)",
                    p.display(),
                    d.frames(),
                    d.patch(),
                    d.patch()
                );
            }
            let videos: Vec<codedcam::video::Video> = a
                .videos
                .iter()
                .map(|v| crate::input::video(v, a.var.as_deref(), "VIDEO"))
                .collect::<Result<_>>()?;
            let views: Vec<_> = videos.iter().map(|v| v.view()).collect();
            // The sampled patches and their codes (at most S atoms each).
            crate::budget::check(
                &format!(
                    "sampling {} patches of {t} x {m} x {m} (--samples)",
                    a.samples
                ),
                crate::budget::bytes(&[a.samples, t * m * m + 2 * a.sparsity], 4 * 2),
            )?;
            let sampling = dict::training::PatchSampling {
                patches: a.samples,
                patch: m,
                frames: t,
                augment: false,
                seed: a.seed,
                ..Default::default()
            };
            let patches = dict::training::sample_patches(&views, &sampling)
                .context("sampling patches (VIDEO)")?;
            let coding = codedcam::sparse::OmpParams::sparsity(a.sparsity);
            let mut rows = Vec::new();
            for (p, d) in a.dicts.iter().zip(&ds) {
                let r = dict::ksvd::representation_error(d, patches.view(), &coding)
                    .with_context(|| format!("coding with {} (--sparsity)", p.display()))?;
                rows.push(serde_json::json!({
                    "dictionary": p.display().to_string(), "atoms": d.len(), "psnr": r.psnr, "rms": r.rms,
                    "mean_atoms": r.mean_atoms,
                }));
            }
            if a.json {
                outln!("{}", serde_json::to_string_pretty(&rows)?)?;
            } else {
                outln!(
                    "{} patches of {t}x{m}x{m}, {} atoms per patch",
                    patches.nrows(),
                    a.sparsity
                )?;
                outln!(
                    "{:>7} {:>10} {:>9}  dictionary",
                    "atoms",
                    "PSNR (dB)",
                    "RMS"
                )?;
                for r in &rows {
                    outln!(
                        "{:>7} {:>10.2} {:>9.5}  {}",
                        r["atoms"],
                        r["psnr"].as_f64().unwrap_or(f64::NAN),
                        r["rms"].as_f64().unwrap_or(f64::NAN),
                        r["dictionary"].as_str().unwrap_or("")
                    )?;
                }
            }
            Ok(())
        }
        DictCommand::Info(a) => {
            let d = dictfile::load(&a.input, "D.npy")?;
            outln!(
                "{}: {} atoms of {} x {} x {} (T x M x M), unit norm",
                a.input.display(),
                d.len(),
                d.frames(),
                d.patch(),
                d.patch()
            )?;
            Ok(())
        }
    }
}
