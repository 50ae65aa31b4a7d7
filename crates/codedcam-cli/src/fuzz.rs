//! Entry points of the fuzz targets (`fuzz/`, cargo-fuzz and libFuzzer): each takes the bytes a fuzzer made,
//! writes them where the reader expects its file (or files), and runs the reader exactly as the command does.
//! It returns the reader's result: a fuzz target asserts only that the reader returns, `Ok` or `Err`, without
//! panicking, aborting, hanging or taking more memory than the budget set by [`init`].
//!
//! Several files are packed into one input by [`split`]: a `u16` little-endian length before each part but
//! the last.
//!
//! ```
//! use codedcam_cli::fuzz;
//! fuzz::init();
//! assert!(fuzz::npy(b"\x93NUMPY garbage").is_err());
//! assert!(fuzz::npy(&fuzz::seed_npy()).is_ok());
//! ```

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The memory budget of the fuzz targets: 1 GiB (libFuzzer's own limit is 2 GiB of RSS).
pub const BUDGET: u64 = 1 << 30;

/// Sets the memory budget ([`BUDGET`]) and creates the scratch folder; idempotent.
///
/// ```
/// codedcam_cli::fuzz::init();
/// assert_eq!(codedcam_io::limits::memory_budget(), Some(codedcam_cli::fuzz::BUDGET));
/// ```
pub fn init() {
    codedcam_io::limits::set_memory_budget(BUDGET);
    crate::budget::install(Some(BUDGET));
    let _ = scratch();
}

/// This process's scratch folder (in the temporary folder, named by the process id), where the inputs are
/// written.
fn scratch() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("codedcam-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("creating the fuzz scratch folder");
        d
    })
}

/// Writes `bytes` as `name` in a fresh sub-folder `sub` of the scratch folder (its old files removed) and
/// returns the file's path. The sub-folder is the calling thread's own (`sub-N`, one `N` per thread), so
/// that entry points called from several threads at once (the test harness runs the regression and seed
/// tests side by side) never read each other's files.
fn put(sub: &str, files: &[(&str, &[u8])]) -> Result<PathBuf> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    thread_local! {
        static THREAD: usize = NEXT.fetch_add(1, Ordering::Relaxed);
    }
    let dir = scratch().join(format!("{sub}-{}", THREAD.with(|t| *t)));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    for (name, bytes) in files {
        std::fs::write(dir.join(name), bytes)?;
    }
    Ok(dir)
}

/// Splits an input into `n` parts: each part but the last is preceded by its length (`u16`, little-endian,
/// cut to what is left); missing parts are empty.
///
/// ```
/// let packed = codedcam_cli::fuzz::pack(&[b"ab", b"", b"xyz"]);
/// assert_eq!(codedcam_cli::fuzz::split(&packed, 3), vec![&b"ab"[..], b"", b"xyz"]);
/// assert_eq!(codedcam_cli::fuzz::split(b"\x05\x00ab", 2), vec![&b"ab"[..], b""]);
/// ```
pub fn split(data: &[u8], n: usize) -> Vec<&[u8]> {
    let mut parts = Vec::with_capacity(n);
    let mut rest = data;
    for _ in 1..n {
        if rest.len() < 2 {
            parts.push(&rest[..0]);
            rest = &rest[rest.len()..];
            continue;
        }
        let len = usize::from(u16::from_le_bytes([rest[0], rest[1]])).min(rest.len() - 2);
        parts.push(&rest[2..2 + len]);
        rest = &rest[2 + len..];
    }
    parts.push(rest);
    parts
}

/// The inverse of [`split`], for seed inputs (a part longer than `u16::MAX` bytes is an error of the seed).
///
/// ```
/// assert_eq!(codedcam_cli::fuzz::pack(&[b"a", b"bc"]), b"\x01\x00abc".to_vec());
/// ```
pub fn pack(parts: &[&[u8]]) -> Vec<u8> {
    let mut out = vec![];
    for (i, p) in parts.iter().enumerate() {
        if i + 1 < parts.len() {
            let len = u16::try_from(p.len()).expect("a seed part longer than 65535 bytes");
            out.extend(len.to_le_bytes());
        }
        out.extend_from_slice(p);
    }
    out
}

/// Runs every loader that reads a file of this kind, as the commands do: as a video, a mask, a coded image,
/// a raw capture and a dictionary. Returns how many of them accepted it.
fn load_all(path: &Path) -> usize {
    let s = path.to_string_lossy().into_owned();
    [
        codedcam_io::inputs::load_video_spec(&s, None).is_ok(),
        codedcam_io::inputs::load_any_mask(path, None).is_ok(),
        codedcam_io::load_mask(path, None).is_ok(),
        codedcam_io::load_coded(path, None, codedcam_io::Scale::Raw).is_ok(),
        crate::cmd::capture::load_frame(path, None, "CODED").is_ok(),
        crate::cmd::capture::load_stack(path, Some(12), "--patterns").is_ok(),
        codedcam_io::inputs::load_dictionary(path).is_ok(),
    ]
    .iter()
    .filter(|&&ok| ok)
    .count()
}

/// A `.npy` file, read by every loader. `Err` when none accepts it.
///
/// ```
/// codedcam_cli::fuzz::init();
/// assert!(codedcam_cli::fuzz::npy(b"").is_err());
/// ```
pub fn npy(data: &[u8]) -> Result<usize> {
    let dir = put("npy", &[("x.npy", data)])?;
    accepted(load_all(&dir.join("x.npy")))
}

/// A MATLAB v5 `.mat` file: its variable list, each variable loaded, and every loader.
///
/// ```
/// codedcam_cli::fuzz::init();
/// assert!(codedcam_cli::fuzz::mat(b"MATLAB 5.0 MAT-file, truncated").is_err());
/// ```
pub fn mat(data: &[u8]) -> Result<usize> {
    let dir = put("mat", &[("x.mat", data)])?;
    let path = dir.join("x.mat");
    let file = codedcam_io::mat::MatFile::open(&path)?;
    let names: Vec<String> = file.variables().iter().map(|v| v.name.clone()).collect();
    let mut ok = 0;
    for name in &names {
        ok += usize::from(file.load(name).is_ok());
        ok += usize::from(codedcam_io::load_video(&path, Some(name)).is_ok());
    }
    Ok(ok + load_all(&path))
}

/// A folder of PNG frames: the input is split into up to four files `frame_000.png` ... (see [`split`]).
///
/// ```
/// codedcam_cli::fuzz::init();
/// assert!(codedcam_cli::fuzz::png_folder(b"not a png").is_err());
/// ```
pub fn png_folder(data: &[u8]) -> Result<usize> {
    let parts = split(data, 4);
    let names = [
        "frame_000.png",
        "frame_001.png",
        "frame_002.png",
        "frame_003.png",
    ];
    let files: Vec<(&str, &[u8])> = names
        .iter()
        .zip(&parts)
        .filter(|(_, p)| !p.is_empty())
        .map(|(n, p)| (*n, *p))
        .collect();
    let dir = put("png", &files)?;
    let mut ok = load_all(&dir);
    if let Some((name, _)) = files.first() {
        let p = dir.join(name);
        ok += usize::from(codedcam_io::png_frames::read_png(&p).is_ok());
        ok += usize::from(crate::cmd::capture::read_rgb_png(&p).is_ok());
    }
    accepted(ok)
}

/// A GIF file, read by every loader.
///
/// ```
/// codedcam_cli::fuzz::init();
/// assert!(codedcam_cli::fuzz::gif(b"GIF89a").is_err());
/// ```
pub fn gif(data: &[u8]) -> Result<usize> {
    let dir = put("gif", &[("x.gif", data)])?;
    // A colour GIF reads, as (T, H, W, 3), but the grey loaders refuse it.
    codedcam_io::gif::read_gif(dir.join("x.gif"))?;
    Ok(load_all(&dir.join("x.gif")))
}

/// A TIFF file (one page or a stack), read by every loader.
///
/// ```
/// codedcam_cli::fuzz::init();
/// assert!(codedcam_cli::fuzz::tiff(b"II*\0").is_err());
/// ```
pub fn tiff(data: &[u8]) -> Result<usize> {
    let dir = put("tiff", &[("x.tif", data)])?;
    accepted(load_all(&dir.join("x.tif")))
}

/// A study configuration (`study --config FILE.toml`): parsed, its section checked, and the `config.toml` a
/// run would write read back equal.
///
/// ```
/// codedcam_cli::fuzz::init();
/// assert!(codedcam_cli::fuzz::study_config(b"study = 3").is_err());
/// ```
pub fn study_config(data: &[u8]) -> Result<()> {
    let text = std::str::from_utf8(data).context("not UTF-8")?;
    codedcam_io::study::StudyConfig::check_text(text)?;
    Ok(())
}

/// A training checkpoint pair for `train --resume`: the input is split into the checkpoint (a dictionary
/// `.npy`) and its `.json` record (see [`split`]). When the first byte of the input is even the record's
/// CRC-32 and length are set to the checkpoint's, so that the fuzzer reaches the dictionary's reading rather
/// than stopping at the torn-pair check. Returns the iteration `--resume` would continue from.
///
/// ```
/// codedcam_cli::fuzz::init();
/// assert_eq!(codedcam_cli::fuzz::checkpoint(&codedcam_cli::fuzz::seed_checkpoint(3)).unwrap(), 3);
/// assert!(codedcam_cli::fuzz::checkpoint(b"\x01").is_err());
/// ```
pub fn checkpoint(data: &[u8]) -> Result<usize> {
    let parts = split(data, 2);
    let (ckpt, record) = (parts[0], parts[1]);
    let fixed;
    let record = if data.first().is_some_and(|b| b % 2 == 0) {
        fixed = repair_record(ckpt, record);
        fixed.as_bytes()
    } else {
        record
    };
    let dir = put(
        "checkpoint",
        &[
            ("dict.checkpoint.npy", ckpt),
            ("dict.checkpoint.npy.json", record),
        ],
    )?;
    crate::cmd::train::resume_checkpoint(&dir.join("dict.checkpoint.npy"))
}

/// The record with its CRC-32 and length replaced by the checkpoint's (the record unchanged when it is not a
/// JSON object).
fn repair_record(ckpt: &[u8], record: &[u8]) -> String {
    let text = String::from_utf8_lossy(record);
    match serde_json::from_str::<serde_json::Value>(&text) {
        Ok(serde_json::Value::Object(mut m)) => {
            m.insert("checkpoint_crc32".into(), crc32fast::hash(ckpt).into());
            m.insert("checkpoint_bytes".into(), ckpt.len().into());
            serde_json::Value::Object(m).to_string()
        }
        _ => text.into_owned(),
    }
}

/// A pattern folder for `pattern import`: the input is split into `manifest.json` and up to three images
/// named `p0.png`, `p1.png`, `p2.png` (see [`split`]). Returns the number of mask pixels.
///
/// ```
/// codedcam_cli::fuzz::init();
/// assert!(codedcam_cli::fuzz::pattern_manifest(b"{}").is_err());
/// ```
pub fn pattern_manifest(data: &[u8]) -> Result<usize> {
    let parts = split(data, 4);
    let dir = put(
        "pattern",
        &[
            ("manifest.json", parts[0]),
            ("p0.png", parts[1]),
            ("p1.png", parts[2]),
            ("p2.png", parts[3]),
        ],
    )?;
    crate::cmd::pattern::read_patterns(&dir).map(|m| m.len())
}

/// A calibration folder for `reconstruct --calibration`: the input is split into the raw capture, `dark.npy`
/// and `flat.npy` (see [`split`]); the capture is normalised for T = 8.
///
/// ```
/// codedcam_cli::fuzz::init();
/// assert!(codedcam_cli::fuzz::calibration(b"").is_err());
/// ```
pub fn calibration(data: &[u8]) -> Result<usize> {
    let parts = split(data, 3);
    let dir = put(
        "calibration",
        &[
            ("raw.npy", parts[0]),
            ("dark.npy", parts[1]),
            ("flat.npy", parts[2]),
        ],
    )?;
    let raw = crate::cmd::capture::load_frame(&dir.join("raw.npy"), None, "CODED")?;
    crate::cmd::reconstruct::normalize_raw(raw, &dir, 8).map(|c| c.len())
}

fn accepted(n: usize) -> Result<usize> {
    anyhow::ensure!(n > 0, "no loader accepted the input");
    Ok(n)
}

/// A small valid `.npy` (a (2, 4, 4) u8 video), a seed input.
///
/// ```
/// assert!(codedcam_cli::fuzz::seed_npy().starts_with(b"\x93NUMPY"));
/// ```
pub fn seed_npy() -> Vec<u8> {
    let v = ndarray::Array3::<u8>::from_shape_fn((2, 4, 4), |(t, y, x)| ((t + y + x) % 2) as u8);
    let dir = put("seed", &[]).expect("scratch folder");
    let p = dir.join("seed.npy");
    codedcam_io::save_npy(&p, &v).expect("writing a seed");
    std::fs::read(p).expect("reading a seed")
}

/// A valid checkpoint pair for [`checkpoint`] at `iteration`: a (16, 4, 4, 4) DCT dictionary and its record.
///
/// ```
/// assert!(codedcam_cli::fuzz::seed_checkpoint(1).len() > 1000);
/// ```
pub fn seed_checkpoint(iteration: usize) -> Vec<u8> {
    let d = codedcam::dict::dct::overcomplete_dct3(4, 4, 16).expect("a DCT dictionary");
    let dir = put("seed", &[]).expect("scratch folder");
    let p = dir.join("seed.npy");
    codedcam_io::inputs::save_dictionary(&p, &d).expect("writing a seed");
    let bytes = std::fs::read(&p).expect("reading a seed");
    let record = crate::cmd::train::checkpoint_record(&bytes, iteration).expect("a record");
    pack(&[&bytes, record.as_bytes()])
}

/// Seed inputs that only this crate can make, by target: study configurations, checkpoint pairs (whole and
/// torn), pattern folders (PNG and bit planes) and calibration folders, each as `(target, name, bytes)`.
/// `cargo run -p codedcam-cli --example fuzz_seeds -- fuzz/seeds` writes them with the test files.
///
/// ```
/// let seeds = codedcam_cli::fuzz::seeds().unwrap();
/// for target in ["study_config", "checkpoint", "pattern_manifest", "calibration"] {
///     assert!(seeds.iter().any(|(t, _, _)| t == target));
/// }
/// ```
pub fn seeds() -> Result<Vec<(String, String, Vec<u8>)>> {
    use codedcam::prototype::{ModulatorTiming, PatternFormat, PatternManifest, Placement};
    let mut out = vec![];
    let mut add = |t: &str, n: &str, b: Vec<u8>| out.push((t.to_string(), n.to_string(), b));
    for name in codedcam_io::study::STUDIES {
        for quick in [true, false] {
            let text = codedcam_io::study::StudyConfig::default_for(name, quick)?.to_toml()?;
            let tag = format!("{name}{}", if quick { "-quick" } else { "" });
            add("study_config", &tag, text.into_bytes());
        }
    }
    add("checkpoint", "whole", seed_checkpoint(3));
    let mut torn = seed_checkpoint(3);
    torn[0] |= 1; // the record is taken as it is
    let last = torn.len() - 40;
    torn[last] ^= 0x55;
    add("checkpoint", "torn", torn);
    // Pattern folders: 3 sub-frames as PNGs, 30 as two bit-plane images, on a modulator larger than the mask.
    for (t, format) in [(3, PatternFormat::Png), (30, PatternFormat::Bitplanes)] {
        let timing = ModulatorTiming {
            rate_hz: 1000.0,
            exposure_ms: t as f64,
        };
        let placement = Placement {
            resolution: Some((10, 7)),
            offset: (2, 1),
            invert: false,
        };
        let mut m = PatternManifest::new(timing, placement, (t, 4, 6), format)?;
        let mask = ndarray::Array3::<u8>::from_shape_fn((t, 4, 6), |(k, y, x)| {
            u8::from((k + 2 * y + x) % 3 == 0)
        });
        let frames = codedcam::prototype::modulator_frames(&mask, &placement)?;
        let names: Vec<String> = (0..m.files.len()).map(|k| format!("p{k}.png")).collect();
        for tr in &mut m.triggers {
            let k = m.files.iter().position(|f| *f == tr.file).unwrap_or(0);
            tr.file = names[k].clone();
        }
        m.files = names;
        let dir = put("seed-pattern", &[])?;
        crate::cmd::pattern::write_patterns(&dir, &frames, &m)?;
        let manifest = std::fs::read(dir.join("manifest.json"))?;
        let images: Vec<Vec<u8>> = m
            .files
            .iter()
            .map(|f| std::fs::read(dir.join(f)))
            .collect::<std::io::Result<_>>()?;
        // Always four parts (the manifest and three image slots), as the target splits them.
        let mut parts: Vec<&[u8]> = vec![&manifest];
        parts.extend(images.iter().map(|v| v.as_slice()));
        parts.resize(4, &[]);
        add("pattern_manifest", &format!("{format:?}-{t}"), pack(&parts));
    }
    // A calibration folder: a raw 8-bit capture, the dark frame and the flat field (f32), 8 x 8.
    let dir = put("seed-calibration", &[])?;
    let raw = ndarray::Array2::<u8>::from_shape_fn((8, 8), |(y, x)| (20 + 10 * y + x) as u8);
    let dark = ndarray::Array2::<f32>::from_elem((8, 8), 0.02);
    let flat = ndarray::Array2::<f32>::from_shape_fn((8, 8), |(y, x)| 0.8 + 0.01 * (y + x) as f32);
    codedcam_io::save_npy(dir.join("raw.npy"), &raw)?;
    codedcam_io::save_npy(dir.join("dark.npy"), &dark)?;
    codedcam_io::save_npy(dir.join("flat.npy"), &flat)?;
    let read = |n: &str| std::fs::read(dir.join(n));
    let (r, d, f) = (read("raw.npy")?, read("dark.npy")?, read("flat.npy")?);
    add("calibration", "u8-8x8", pack(&[&r, &d, &f]));
    Ok(out)
}
