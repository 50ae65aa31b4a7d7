use crate::{dictfile, input};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use codedcam::dict::ksvd::{KsvdInit, KsvdState};
use codedcam::dict::learn::{self, LearnSpec};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum InitArg {
    /// K random training patches, normalised
    Data,
    /// The over-complete 3D DCT with K atoms
    Dct,
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Training videos: .npy (T, H, W), PNG frame folders, .mat files (with --var) or scene:NAME[:TxHxW]
    #[arg(value_name = "VIDEO", required = true, num_args = 1..)]
    videos: Vec<String>,
    /// Variable name inside .mat files
    #[arg(long, value_name = "NAME")]
    var: Option<String>,
    /// Spatial patch side M in pixels
    #[arg(long, value_name = "M", default_value_t = LearnSpec::new(0, 0).patch)]
    patch: usize,
    /// Sub-frames T per patch
    #[arg(long, value_name = "T")]
    frames: usize,
    /// Number of atoms K
    #[arg(long, value_name = "K")]
    atoms: usize,
    /// Sparsity-limited coding: atoms per training patch
    #[arg(long, value_name = "S", conflicts_with = "tolerance")]
    sparsity: Option<usize>,
    /// Error-limited coding: target RMS error per sample, in video units ([0, 1]); the residual norm of a
    /// patch of n = M*M*T samples is at most E*sqrt(n)
    #[arg(long, value_name = "E")]
    tolerance: Option<f32>,
    /// With --tolerance: at most this many atoms per patch [default: n]
    #[arg(long, value_name = "N", requires = "tolerance")]
    max_atoms: Option<usize>,
    /// K-SVD iterations (a resumed run stops at the same total)
    #[arg(long, value_name = "N", default_value_t = LearnSpec::new(0, 0).iterations)]
    iterations: usize,
    /// Training patches sampled from the videos
    #[arg(long, value_name = "P", default_value_t = LearnSpec::new(0, 0).samples)]
    samples: usize,
    /// Augment with the 8 orientations of the square patch and forward / backward playback
    #[arg(long)]
    augment: bool,
    /// Patches whose sample variance is below this (video units squared) are skipped as flat
    #[arg(long, value_name = "V", default_value_t = LearnSpec::new(0, 0).min_variance)]
    min_variance: f32,
    /// Initial dictionary
    #[arg(long, value_enum, default_value_t = InitArg::Data)]
    init: InitArg,
    /// Random seed of sampling, initialisation and atom updates
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// Checkpoint written after every iteration, removed (with its .json record) once the dictionary is
    /// written [default: OUTPUT with .checkpoint.npy]
    #[arg(long, value_name = "FILE")]
    checkpoint: Option<PathBuf>,
    /// Keep the checkpoint after a successful run (e.g. to continue training later with more iterations)
    #[arg(long)]
    keep_checkpoint: bool,
    /// Continue from the checkpoint of an interrupted run with the same inputs and parameters
    #[arg(long)]
    resume: bool,
    /// Hide the progress bar
    #[arg(long, short)]
    quiet: bool,
    /// Output dictionary (.npy, (K, T, M, M) f32)
    #[arg(short, long, value_name = "D.npy")]
    output: PathBuf,
}

/// Everything that determines the result, to refuse resuming a checkpoint made differently.
fn fingerprint(a: &TrainArgs) -> serde_json::Value {
    serde_json::json!({
        "videos": a.videos, "var": a.var, "patch": a.patch, "frames": a.frames, "atoms": a.atoms,
        "sparsity": a.sparsity, "tolerance": a.tolerance, "max_atoms": a.max_atoms, "samples": a.samples,
        "augment": a.augment, "min_variance": a.min_variance, "init": format!("{:?}", a.init), "seed": a.seed,
    })
}

fn sidecar(ckpt: &Path) -> PathBuf {
    let mut s = ckpt.as_os_str().to_owned();
    s.push(".json");
    PathBuf::from(s)
}

fn load_checkpoint(ckpt: &Path, a: &TrainArgs) -> Result<KsvdState> {
    let meta_path = sidecar(ckpt);
    let text = std::fs::read_to_string(&meta_path).with_context(|| {
        format!(
            "--resume: cannot read the checkpoint record {}",
            meta_path.display()
        )
    })?;
    let meta: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("--resume: {} is corrupt (not JSON)", meta_path.display()))?;
    if meta.get("parameters") != Some(&fingerprint(a)) {
        bail!(
            "--resume: the checkpoint {} was made with other inputs or parameters; run without --resume, or \
             with the same flags (its parameters: {})",
            ckpt.display(),
            meta.get("parameters").map(|p| p.to_string()).unwrap_or_default()
        );
    }
    let iteration = meta
        .get("iteration")
        .and_then(|v| v.as_u64())
        .with_context(|| {
            format!(
                "--resume: {} is corrupt (no iteration)",
                meta_path.display()
            )
        })? as usize;
    // The record names the checkpoint it was written with (its CRC-32 and length): a checkpoint of another
    // iteration than its record (a run stopped between the two writes) is a torn pair, refused.
    let bytes = std::fs::read(ckpt)
        .with_context(|| format!("--resume: cannot read the checkpoint {}", ckpt.display()))?;
    let crc = meta.get("checkpoint_crc32").and_then(|v| v.as_u64());
    let len = meta.get("checkpoint_bytes").and_then(|v| v.as_u64());
    if crc != Some(u64::from(crc32fast::hash(&bytes))) || len != Some(bytes.len() as u64) {
        bail!(
            "--resume: the checkpoint {} and its record {} do not belong together (a torn pair: the run was \
             stopped between writing the two, or one was replaced); the checkpoint cannot be trusted. Run \
             without --resume to train from the start",
            ckpt.display(),
            meta_path.display()
        );
    }
    let dictionary = dictfile::load(ckpt, "--resume checkpoint")?;
    if dictionary.len() != a.atoms
        || dictionary.frames() != a.frames
        || dictionary.patch() != a.patch
    {
        bail!(
            "--resume: the checkpoint {} does not match --atoms/--frames/--patch",
            ckpt.display()
        );
    }
    Ok(KsvdState {
        dictionary,
        iteration,
    })
}

/// Writes the checkpoint, then its record, which holds the checkpoint's CRC-32 and length so that a pair
/// torn by a stop between the two writes is detected on `--resume`.
fn save_checkpoint(ckpt: &Path, a: &TrainArgs, state: &KsvdState, rms: f64) -> Result<()> {
    dictfile::save(ckpt, &state.dictionary)?;
    let bytes = std::fs::read(ckpt)
        .with_context(|| format!("reading back the checkpoint {}", ckpt.display()))?;
    let meta = serde_json::json!({
        "iteration": state.iteration, "rms_error": rms, "parameters": fingerprint(a),
        "checkpoint_crc32": crc32fast::hash(&bytes), "checkpoint_bytes": bytes.len(),
    });
    super::write_text(
        &sidecar(ckpt),
        &(serde_json::to_string_pretty(&meta)? + "\n"),
    )
}

/// The learning parameters of the flags.
fn spec(a: &TrainArgs) -> LearnSpec {
    LearnSpec {
        patch: a.patch,
        sparsity: a.sparsity,
        tolerance: a.tolerance,
        max_atoms: a.max_atoms,
        iterations: a.iterations,
        samples: a.samples,
        augment: a.augment,
        min_variance: a.min_variance,
        init: match a.init {
            InitArg::Data => KsvdInit::Data,
            InitArg::Dct => KsvdInit::OvercompleteDct,
        },
        seed: a.seed,
        ..LearnSpec::new(a.frames, a.atoms)
    }
}

/// The working set of training, checked before the videos are read: the training matrix (samples x n) and
/// its residuals, the sparse codes, the dictionary and its copies, the Gram matrix.
fn check_memory(a: &TrainArgs) -> Result<()> {
    use crate::budget::bytes;
    let n = a.frames.saturating_mul(a.patch).saturating_mul(a.patch);
    let s = a.sparsity.or(a.max_atoms).unwrap_or(n).min(n.max(1));
    let total = bytes(&[a.samples, n], 4 * 3)
        + bytes(&[a.samples, s], 8 * 2)
        + bytes(&[a.atoms, n], 4 * 4)
        + bytes(&[a.atoms, a.atoms], 4 * 2);
    crate::budget::check(
        &format!(
            "training {} atoms of {} x {} x {} on {} samples (--atoms / --frames / --patch / --samples)",
            a.atoms, a.frames, a.patch, a.patch, a.samples
        ),
        total,
    )
}

pub fn run(a: TrainArgs) -> Result<()> {
    let out = super::Output::file(&a.output, "-o")?;
    check_memory(&a)?;
    let spec = spec(&a);
    spec.ksvd_params()
        .context("--atoms / --sparsity / --tolerance")?;
    let ckpt = a
        .checkpoint
        .clone()
        .unwrap_or_else(|| a.output.with_extension("checkpoint.npy"));
    let resume = if a.resume {
        Some(load_checkpoint(&ckpt, &a)?)
    } else {
        None
    };

    let videos: Vec<codedcam::video::Video> = a
        .videos
        .iter()
        .map(|v| input::video(v, a.var.as_deref(), "VIDEO"))
        .collect::<Result<_>>()?;
    let views: Vec<_> = videos.iter().map(|v| v.view()).collect();
    let data = learn::sample(&views, &spec)
        .context("sampling training patches (VIDEO, --samples, --patch, --frames)")?;
    drop(videos);

    let bar = crate::progress::Progress::new(
        a.quiet,
        a.iterations as u64,
        "K-SVD",
        "iterations",
        "{prefix} [{bar:30}] {pos}/{len} iterations, {msg} (ETA {eta})",
    );
    if let Some(s) = &resume {
        bar.set_message(format!("resumed at iteration {}", s.iteration));
        bar.set_position(s.iteration as u64);
    }
    let mut failure: Option<anyhow::Error> = None;
    let state = learn::learn_from(data.view(), &spec, resume, |info, state| {
        bar.set_message(format!(
            "RMS error {:.5}, {:.1} atoms/patch, {} atoms replaced",
            info.rms_error,
            info.mean_atoms,
            info.replaced_unused + info.replaced_cleanup
        ));
        bar.set_position(info.iteration as u64);
        match save_checkpoint(&ckpt, &a, state, info.rms_error) {
            Ok(()) => ControlFlow::Continue(()),
            Err(e) => {
                failure = Some(e);
                ControlFlow::Break(())
            }
        }
    })
    .context("training (K-SVD)")?;
    bar.finish();
    if let Some(e) = failure {
        return Err(e.context("writing the checkpoint (--checkpoint)"));
    }
    dictfile::save(&out.path, &state.dictionary)?;
    out.commit()?;
    if !a.keep_checkpoint {
        // The result is written: the checkpoint (as large as the dictionary) has served its purpose.
        for f in [ckpt.clone(), sidecar(&ckpt)] {
            match std::fs::remove_file(&f) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => eprintln!(
                    "warning: could not remove the checkpoint {}: {e}",
                    f.display()
                ),
            }
        }
    }
    Ok(())
}

/// The flags whose checkpoints the fuzz target of `--resume` reads (see [`crate::fuzz::checkpoint`]).
pub(crate) const FUZZ_FLAGS: [&str; 9] = [
    "scene:mix",
    "--patch",
    "4",
    "--frames",
    "4",
    "--atoms",
    "16",
    "-o",
    "dict.npy",
];

/// The [`TrainArgs`] of `train` with [`FUZZ_FLAGS`].
fn fuzz_args() -> Result<TrainArgs> {
    use clap::Parser;
    #[derive(Parser)]
    struct Flags {
        #[command(flatten)]
        train: TrainArgs,
    }
    Ok(Flags::try_parse_from(std::iter::once("train").chain(FUZZ_FLAGS))?.train)
}

/// `--resume`'s reading of a checkpoint pair (the dictionary `ckpt` and its `.json` record), for the flags of
/// [`FUZZ_FLAGS`]: what `train --resume` does before it trains. Returns the iteration it would resume at.
pub(crate) fn resume_checkpoint(ckpt: &Path) -> Result<usize> {
    load_checkpoint(ckpt, &fuzz_args()?).map(|s| s.iteration)
}

/// The JSON record that `train` writes beside a checkpoint of these bytes for the flags of [`FUZZ_FLAGS`], at
/// `iteration` (the fuzz target's seed corpus and its CRC repair).
pub(crate) fn checkpoint_record(bytes: &[u8], iteration: usize) -> Result<String> {
    let meta = serde_json::json!({
        "iteration": iteration, "rms_error": 0.0, "parameters": fingerprint(&fuzz_args()?),
        "checkpoint_crc32": crc32fast::hash(bytes), "checkpoint_bytes": bytes.len(),
    });
    Ok(serde_json::to_string_pretty(&meta)? + "\n")
}
