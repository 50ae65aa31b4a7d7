//! The fuzz targets' inputs on stable Rust, in every test run: every seed (fuzz/seeds) and every input a
//! fuzzer found to crash (fuzz/regressions, one folder per target, each file named after the defect) goes
//! through its target's entry point and must return, `Ok` or `Err`, without a panic. The regressions must
//! also be refused (they are hostile files).

use std::path::Path;

type Entry = fn(&[u8]) -> Result<(), String>;

fn entry(target: &str) -> Entry {
    use codedcam_cli::fuzz;
    fn e<T>(r: anyhow::Result<T>) -> Result<(), String> {
        r.map(|_| ()).map_err(|e| format!("{e:#}"))
    }
    match target {
        "npy" => |d| e(fuzz::npy(d)),
        "mat" => |d| e(fuzz::mat(d)),
        "png_folder" => |d| e(fuzz::png_folder(d)),
        "gif" => |d| e(fuzz::gif(d)),
        "tiff" => |d| e(fuzz::tiff(d)),
        "study_config" => |d| e(fuzz::study_config(d)),
        "checkpoint" => |d| e(fuzz::checkpoint(d)),
        "pattern_manifest" => |d| e(fuzz::pattern_manifest(d)),
        "calibration" => |d| e(fuzz::calibration(d)),
        other => panic!("fuzz/{other}: no such target"),
    }
}

/// Every file under fuzz/DIR/TARGET, with its target.
fn inputs(dir: &str) -> Vec<(String, std::path::PathBuf)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz")
        .join(dir);
    let mut out = vec![];
    for t in std::fs::read_dir(&root).unwrap_or_else(|e| panic!("{}: {e}", root.display())) {
        let t = t.unwrap().path();
        let target = t.file_name().unwrap().to_string_lossy().into_owned();
        for f in std::fs::read_dir(&t).unwrap() {
            out.push((target.clone(), f.unwrap().path()));
        }
    }
    out.sort();
    out
}

#[test]
fn every_seed_returns_and_most_are_read() {
    codedcam_cli::fuzz::init();
    let seeds = inputs("seeds");
    let targets: std::collections::BTreeSet<_> = seeds.iter().map(|(t, _)| t.clone()).collect();
    assert_eq!(
        targets.len(),
        9,
        "a seed folder for each of the 9 targets: {targets:?}"
    );
    let mut read = 0;
    for (target, path) in &seeds {
        let data = std::fs::read(path).unwrap();
        let r = std::panic::catch_unwind(|| entry(target)(&data));
        let r = r.unwrap_or_else(|_| panic!("{target}: {} panicked", path.display()));
        let name = path.file_name().unwrap().to_string_lossy();
        // Seeds made by codedcam must be read (but the torn checkpoint pair); test files may be hostile.
        if !name.starts_with("fixture-") {
            assert_eq!(
                r.is_ok(),
                name != "torn",
                "{target}: {}: {r:?}",
                path.display()
            );
        }
        read += usize::from(r.is_ok());
    }
    assert!(
        read * 2 > seeds.len(),
        "only {read} of {} seeds read",
        seeds.len()
    );
}

#[test]
fn every_input_a_fuzzer_found_is_refused_cleanly() {
    codedcam_cli::fuzz::init();
    let found = inputs("regressions");
    assert!(!found.is_empty());
    for (target, path) in &found {
        let data = std::fs::read(path).unwrap();
        let r = std::panic::catch_unwind(|| entry(target)(&data))
            .unwrap_or_else(|_| panic!("{target}: {} panicked", path.display()));
        assert!(r.is_err(), "{target}: {} was read", path.display());
    }
}
