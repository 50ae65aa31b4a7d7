//! Hostile and careless use of the `codedcam` binary (issue 13): no file lost, nothing partial, quiet exit
//! on a closed pipe, exit codes as documented, memory bombs refused under a 4 GB address-space limit, inputs
//! read right or refused with the fix.

use ndarray::Array3;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
mod common;
use common::{assert_error, codedcam, ok, p, stderr};

const BIN: &str = env!("CARGO_BIN_EXE_codedcam");

/// Every entry of a folder, recursively, relative to it, sorted.
fn tree(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let e = e.unwrap();
            let rel = e.path().strip_prefix(root).unwrap().display().to_string();
            out.push(rel);
            if e.file_type().unwrap().is_dir() {
                walk(root, &e.path(), out);
            }
        }
    }
    let mut out = vec![];
    walk(dir, dir, &mut out);
    out.sort();
    out
}

fn write_video(path: &Path, t: usize, h: usize, w: usize) {
    let v = Array3::from_shape_fn((t, h, w), |(t, y, x)| {
        ((t * 7 + y * 3 + x) % 23) as f32 / 22.0
    });
    codedcam_io::save_npy(path, &v).unwrap();
}

/// A pixel-bump mask and the coded image of a video through it, in `dir`: (mask, coded).
fn mask_and_coded(dir: &Path, t: usize, h: usize, w: usize) -> (PathBuf, PathBuf) {
    let video = format!("scene:mix:{t}x{h}x{w}");
    let sim = dir.join("sim");
    ok(&codedcam(&[
        "simulate",
        &video,
        "--shutter",
        "pixel-bump",
        "--bump",
        "2",
        "-o",
        p(&sim),
    ]));
    (sim.join("mask.npy"), sim.join("coded.npy"))
}

/// Runs the binary under a 4 GB address-space limit (`prlimit --as=4000000000`); `None` (the test skips,
/// saying so) where prlimit is missing.
fn limited(args: &[&str]) -> Option<Output> {
    if Command::new("prlimit").arg("--version").output().is_err() {
        eprintln!("skipping: prlimit (util-linux) is not installed");
        return None;
    }
    Some(
        Command::new("prlimit")
            .arg("--as=4000000000")
            .arg("--")
            .arg(BIN)
            .args(args)
            .output()
            .expect("run prlimit"),
    )
}

/// Asserts a clean refusal under the memory limit: exit 2, the estimate and the budget in the message, no
/// panic, no abort.
fn assert_budget_refusal(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "expected exit 2 (not an abort), stderr: {err}"
    );
    assert!(!err.contains("memory allocation"), "{err}");
    assert!(err.contains("memory budget"), "no budget in: {err}");
    assert!(err.contains("needs about"), "no estimate in: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks '{n}': {err}");
    }
}

// 1. Data loss.

#[test]
fn study_refuses_a_foreign_folder_and_never_deletes_or_overwrites_its_files() {
    let dir = tempfile::tempdir().unwrap();
    let proj = dir.path().join("proj");
    std::fs::create_dir_all(proj.join("dicts")).unwrap();
    std::fs::write(proj.join("dicts/mine.npy"), "x\n").unwrap();
    std::fs::write(proj.join("config.toml"), "my own config\n").unwrap();
    std::fs::write(proj.join("results.md"), "my notes\n").unwrap();
    let before = tree(&proj);
    let o = codedcam(&["study", "methods", "--quick", "-o", p(&proj)]);
    assert_error(
        &o,
        &[
            "not a study folder",
            ".codedcam-study",
            "nothing was changed",
        ],
    );
    assert_eq!(tree(&proj), before);
    assert_eq!(
        std::fs::read_to_string(proj.join("dicts/mine.npy")).unwrap(),
        "x\n"
    );
    assert_eq!(
        std::fs::read_to_string(proj.join("config.toml")).unwrap(),
        "my own config\n"
    );
    assert_eq!(
        std::fs::read_to_string(proj.join("results.md")).unwrap(),
        "my notes\n"
    );

    // A file where the folder should be.
    let file = dir.path().join("file");
    std::fs::write(&file, "mine").unwrap();
    assert_error(
        &codedcam(&["study", "bump-length", "--quick", "-o", p(&file)]),
        &["a file"],
    );
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
}

#[test]
fn a_study_folder_has_its_marker_and_a_new_configuration_keeps_foreign_files_in_dicts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    // A study folder (marker) holding an earlier, unfinished configuration, a dictionary the study trained and a
    // file the user put in dicts/.
    std::fs::create_dir_all(out.join("dicts")).unwrap();
    std::fs::write(out.join(".codedcam-study"), "").unwrap();
    std::fs::write(out.join("config.toml"), "study = \"noise\"\n").unwrap();
    std::fs::write(out.join("dicts/learned-T8.npy"), "stale").unwrap();
    std::fs::write(out.join("dicts/mine.npy"), "x").unwrap();
    ok(&codedcam(&[
        "study",
        "bump-length",
        "--quick",
        "-o",
        p(&out),
    ]));
    assert!(out.join("results.csv").is_file());
    assert_eq!(
        std::fs::read_to_string(out.join("dicts/mine.npy")).unwrap(),
        "x"
    );
    assert!(
        !out.join("dicts/learned-T8.npy").exists(),
        "the stale study dictionary stays"
    );
    // A new folder gets the marker.
    let fresh = dir.path().join("fresh");
    std::fs::create_dir(&fresh).unwrap();
    let cfg = out.join("config.toml");
    ok(&codedcam(&[
        "study",
        "bump-length",
        "--config",
        p(&cfg),
        "-o",
        p(&fresh),
    ]));
    assert!(fresh.join(".codedcam-study").is_file());
}

// 2. Closed standard output.

/// Runs the binary with a standard output whose reading end is closed before the program writes (the child
/// waits half a second first), like `codedcam ... | true`.
fn closed_stdout(args: &[&str]) -> Output {
    let mut child = Command::new("sh")
        .arg("-c")
        .arg("sleep 0.5; exec \"$0\" \"$@\"")
        .arg(BIN)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run sh");
    drop(child.stdout.take());
    child.wait_with_output().unwrap()
}

#[test]
fn a_closed_stdout_ends_every_printing_command_quietly_with_exit_0() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.npy"), dir.path().join("b.npy"));
    write_video(&a, 40, 12, 12);
    write_video(&b, 40, 12, 12);
    let mask = dir.path().join("m.npy");
    ok(&codedcam(&[
        "mask",
        "generate",
        "pixel-bump",
        "--frames",
        "9",
        "--height",
        "16",
        "--width",
        "16",
        "-o",
        p(&mask),
    ]));
    for args in [
        vec!["eval", p(&a), p(&b)],
        vec!["dict", "builtin"],
        vec!["mask", "check", p(&mask)],
        vec!["mask", "check", p(&mask), "--json"],
        vec!["dict", "info", p(&dir.path().join("nothing.npy"))],
    ] {
        let o = closed_stdout(&args);
        let err = stderr(&o);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        if args[1] == "info" {
            assert_eq!(
                o.status.code(),
                Some(2),
                "{args:?}: an error stays an error"
            );
        } else {
            assert_eq!(o.status.code(), Some(0), "{args:?}: {err}");
            assert!(err.is_empty(), "{args:?} should end quietly: {err}");
        }
    }
}

// 3. Exit codes.

#[test]
fn mask_check_reads_masks_as_the_loaders_do_and_keeps_0_1_2() {
    let dir = tempfile::tempdir().unwrap();
    let mask = dir.path().join("m.npy");
    ok(&codedcam(&[
        "mask",
        "generate",
        "pixel-bump",
        "--frames",
        "9",
        "--height",
        "16",
        "--width",
        "20",
        "--bump",
        "3",
        "-o",
        p(&mask),
    ]));
    // Our own pattern export writes 0/255 PNG frames: they are a binary mask.
    let pat = dir.path().join("pattern");
    ok(&codedcam(&[
        "pattern",
        "export",
        p(&mask),
        "--rate",
        "1000",
        "--exposure",
        "9",
        "-o",
        p(&pat),
    ]));
    let o = codedcam(&["mask", "check", p(&pat), "--bump", "3", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["binary"]["holds"], true);

    // A violation is 1.
    let mut m = codedcam_io::load_mask(&mask, None).unwrap();
    for t in 0..9 {
        m[[t, 3, 4]] = 1;
    }
    let broken = dir.path().join("broken.npy");
    codedcam_io::save_npy(&broken, &m).unwrap();
    assert_eq!(
        codedcam(&["mask", "check", p(&broken)]).status.code(),
        Some(1)
    );
    // A measured (real-valued) mask in [0, 1] is read and violates "binary": 1.
    let real = dir.path().join("real.npy");
    codedcam_io::save_npy(&real, &Array3::<f32>::from_elem((9, 16, 20), 0.5)).unwrap();
    assert_eq!(
        codedcam(&["mask", "check", p(&real)]).status.code(),
        Some(1)
    );

    // Bad arguments and bad input are 2.
    assert_error(
        &codedcam(&["mask", "check", p(&mask), "--patch", "0"]),
        &["--patch"],
    );
    assert_error(
        &codedcam(&["mask", "check", p(&mask), "--bump", "0"]),
        &["--bump"],
    );
    assert_error(
        &codedcam(&["mask", "check", p(&mask), "--patch", "17"]),
        &["--patch 17"],
    );
    assert_error(
        &codedcam(&["mask", "check", p(&mask), "--bump", "10"]),
        &["--bump 10"],
    );
    let mut nan = Array3::<f32>::zeros((9, 16, 20));
    nan[[2, 3, 4]] = f32::NAN;
    let nan_path = dir.path().join("nan.npy");
    codedcam_io::save_npy(&nan_path, &nan).unwrap();
    assert_error(&codedcam(&["mask", "check", p(&nan_path)]), &["nan.npy"]);
    let two = dir.path().join("two.npy");
    codedcam_io::save_npy(&two, &Array3::<f32>::from_elem((9, 16, 20), 2.0)).unwrap();
    assert_error(&codedcam(&["mask", "check", p(&two)]), &["two.npy"]);
}

/// The leaf commands, from the binary's own `--help` (so commands added later are covered).
fn leaf_commands(prefix: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    let mut args = prefix.clone();
    args.push("--help".into());
    let o = Command::new(BIN).args(&args).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let Some(start) = text.find("Commands:") else {
        out.push(prefix.clone());
        return;
    };
    for line in text[start..].lines().skip(1) {
        if line.trim().is_empty() || !line.starts_with("  ") {
            break;
        }
        if line.as_bytes().get(2) == Some(&b' ') {
            continue; // a wrapped description
        }
        let name = line.split_whitespace().next().unwrap().to_string();
        if name == "help" {
            continue;
        }
        prefix.push(name);
        leaf_commands(prefix, out);
        prefix.pop();
    }
}

#[test]
fn every_command_lists_its_exit_codes_in_its_help_and_bad_arguments_exit_2() {
    let mut leaves = vec![];
    leaf_commands(&mut vec![], &mut leaves);
    assert!(leaves.len() >= 25, "found only {leaves:?}");
    for leaf in &leaves {
        let mut args = leaf.clone();
        args.push("--help".into());
        let o = Command::new(BIN).args(&args).output().unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{leaf:?}");
        assert!(
            text.contains("Exit codes:"),
            "{leaf:?} --help lacks its exit codes"
        );
        assert!(
            text.contains("  2 ") && text.contains("130"),
            "{leaf:?}: {text}"
        );
        if leaf == &["mask", "check"] {
            assert!(text.contains("a constraint is violated"), "{text}");
        }
        // An unknown flag is a usage error: 2, for every command.
        let mut bad = leaf.clone();
        bad.push("--no-such-flag".into());
        let o = Command::new(BIN).args(&bad).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{leaf:?}");
    }
}

// 6. Inputs read right or refused.

#[test]
fn integer_and_bool_videos_are_read_by_the_documented_rule_or_refused_with_the_fix() {
    let dir = tempfile::tempdir().unwrap();
    let bits = Array3::from_shape_fn((8, 12, 12), |(t, y, x)| (t + y * x) % 3 == 0);
    let truth = dir.path().join("truth.npy");
    codedcam_io::save_npy(&truth, &bits.mapv(|b| b as u8 as f32)).unwrap();
    // numpy's bool .npy: '|b1'.
    let boolean = dir.path().join("bool.npy");
    let header = "{'descr': '|b1', 'fortran_order': False, 'shape': (8, 12, 12), }";
    let mut h = header.as_bytes().to_vec();
    h.resize(128 - 10 - 1, b' ');
    h.push(b'\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(h.len() as u16).to_le_bytes());
    bytes.extend_from_slice(&h);
    bytes.extend(bits.iter().map(|&b| b as u8));
    std::fs::write(&boolean, bytes).unwrap();
    let o = codedcam(&["eval", p(&truth), p(&boolean), "--json"]);
    ok(&o);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        r["rmse"].as_f64(),
        Some(0.0),
        "a bool video reads as 0/1: {r}"
    );

    let int64 = dir.path().join("int64.npy");
    codedcam_io::save_npy(&int64, &Array3::<i64>::from_elem((8, 12, 12), 1000)).unwrap();
    assert_error(
        &codedcam(&["eval", p(&truth), p(&int64)]),
        &["i64", "float32", "int64.npy"],
    );
    let out = dir.path().join("sim");
    assert_error(
        &codedcam(&["simulate", p(&int64), "--shutter", "global", "-o", p(&out)]),
        &["i64", "uint8"],
    );
    assert!(!out.exists());
}

#[test]
fn a_packed_float16_dictionary_is_read_by_dict_info_and_reconstruct() {
    let dir = tempfile::tempdir().unwrap();
    let (mask, coded) = mask_and_coded(dir.path(), 9, 32, 32);
    let d = dir.path().join("d.npy");
    ok(&codedcam(&[
        "dict",
        "dct",
        "--patch",
        "7",
        "--frames",
        "9",
        "-o",
        p(&d),
    ]));
    let half = dir.path().join("d16.npy");
    ok(&codedcam(&["dict", "pack", p(&d), "-o", p(&half)]));
    let o = codedcam(&["dict", "info", p(&half)]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("441 atoms of 9 x 7 x 7"));
    let (a, b) = (dir.path().join("a.npy"), dir.path().join("b.npy"));
    for (dict, out) in [(&d, &a), (&half, &b)] {
        ok(&codedcam(&[
            "reconstruct",
            p(&coded),
            "--mask",
            p(&mask),
            "--dict",
            p(dict),
            "-q",
            "-o",
            p(out),
        ]));
    }
    // float16 atoms reconstruct as well as the f32 ones.
    let truth = dir.path().join("sim/truth.npy");
    let psnr = |v: &Path| {
        let o = codedcam(&["eval", p(&truth), p(v), "--json"]);
        ok(&o);
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        r["psnr"].as_f64().unwrap()
    };
    let (pa, pb) = (psnr(&a), psnr(&b));
    assert!(
        pa > 15.0 && (pa - pb).abs() < 1.0,
        "f32 {pa} dB, f16 {pb} dB"
    );
}

#[test]
fn p2c2_rejects_flags_it_ignores_and_warns_on_a_never_open_mask() {
    let dir = tempfile::tempdir().unwrap();
    let (mask, coded) = mask_and_coded(dir.path(), 8, 16, 16);
    let out = dir.path().join("out.npy");
    for (flag, arg) in [
        ("--iterations", "--iterations=5"),
        ("--tv-weight", "--tv-weight=-1"),
        ("--tv-weight-final", "--tv-weight-final=0.1"),
    ] {
        let o = codedcam(&[
            "reconstruct",
            p(&coded),
            "--mask",
            p(&mask),
            "--solver",
            "p2c2",
            arg,
            "-o",
            p(&out),
        ]);
        assert_error(&o, &[flag, "gap-tv"]);
    }
    assert!(!out.exists());
    let zero = dir.path().join("zero.npy");
    codedcam_io::save_npy(&zero, &Array3::<u8>::zeros((8, 16, 16))).unwrap();
    let o = codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&zero),
        "--solver",
        "p2c2",
        "-q",
        "-o",
        p(&out),
    ]);
    ok(&o);
    assert!(stderr(&o).contains("never open"), "{}", stderr(&o));
}

#[test]
fn messages_say_each_cause_once_and_name_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let v = dir.path().join("v.npy");
    write_video(&v, 8, 12, 12);
    let o = codedcam(&["eval", p(&dir.path().join("missing.npy")), p(&v)]);
    let err = stderr(&o);
    assert_error(&o, &["missing.npy"]);
    let cause = "No such file or directory";
    assert_eq!(err.matches(cause).count(), 1, "{err}");

    // A .mat file with no variables.
    let empty = dir.path().join("empty.mat");
    let mut header = b"MATLAB 5.0 MAT-file, written by hand".to_vec();
    header.resize(116, b' ');
    header.extend_from_slice(&[0; 8]);
    header.extend_from_slice(&0x0100u16.to_le_bytes());
    header.extend_from_slice(b"IM");
    std::fs::write(&empty, header).unwrap();
    let o = codedcam(&["eval", p(&empty), p(&v)]);
    assert_error(&o, &["holds no variables"]);
    assert!(!stderr(&o).contains("none"), "{}", stderr(&o));

    // --start far out of range.
    let out = dir.path().join("sim");
    let o = codedcam(&[
        "simulate",
        p(&v),
        "--shutter",
        "global",
        "--start",
        "18446744073709551615",
        "-o",
        p(&out),
    ]);
    assert_error(
        &o,
        &["--start 18446744073709551615 is out of range", "8 frames"],
    );
    assert!(!stderr(&o).contains("shape"), "{}", stderr(&o));
    assert!(!out.exists());
}

#[test]
fn a_study_config_bounds_its_builtin_scenes() {
    let dir = tempfile::tempdir().unwrap();
    let first = dir.path().join("first");
    // Only the configuration is needed: write one with the defaults, then change it.
    let o = codedcam(&["study", "bump-length", "--quick", "-o", p(&first)]);
    ok(&o);
    let cfg = std::fs::read_to_string(first.join("config.toml")).unwrap();
    let huge = dir.path().join("huge.toml");
    let text = cfg.replace("builtin = 2", "builtin = 100000");
    assert_ne!(text, cfg);
    std::fs::write(&huge, text).unwrap();
    let out = dir.path().join("o");
    let start = Instant::now();
    let o = codedcam(&["study", "bump-length", "--config", p(&huge), "-o", p(&out)]);
    assert_error(&o, &["builtin = 100000", "1 to 1000"]);
    assert!(start.elapsed() < Duration::from_secs(20));
    assert!(!out.exists());
}

// 4. All-or-nothing outputs.

#[test]
fn outputs_are_checked_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let missing_input = dir.path().join("no-such-coded.npy");
    let bad = dir.path().join("nodir/out.npy");
    // The bad output is reported although the input does not even exist: nothing was read first.
    let o = codedcam(&[
        "reconstruct",
        p(&missing_input),
        "--mask",
        p(&missing_input),
        "-o",
        p(&bad),
    ]);
    assert_error(&o, &["-o", "nodir", "does not exist"]);
    let o = codedcam(&["dict", "pack", p(&missing_input), "-o", p(&bad)]);
    assert_error(&o, &["-o", "nodir"]);
    let o = codedcam(&[
        "train",
        "scene:mix:8x32x32",
        "--frames",
        "8",
        "--atoms",
        "20",
        "-o",
        p(&bad),
    ]);
    assert_error(&o, &["-o", "nodir"]);
    let o = codedcam(&["scene", "mix", "-o", p(&dir.path().join("nodir/frames"))]);
    assert_error(&o, &["-o", "nodir"]);
    assert!(tree(dir.path()).is_empty(), "{:?}", tree(dir.path()));
}

#[test]
fn reconstruct_writes_all_of_its_outputs_or_none() {
    let dir = tempfile::tempdir().unwrap();
    let (mask, coded) = mask_and_coded(dir.path(), 9, 16, 16);
    let out = dir.path().join("out.npy");
    let before = tree(dir.path());
    // --png-dir cannot be written: a folder holding someone's file, or a file.
    let foreign = dir.path().join("frames");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("notes.txt"), "mine").unwrap();
    let o = codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "-q",
        "-o",
        p(&out),
        "--png-dir",
        p(&foreign),
    ]);
    assert_error(&o, &["--png-dir", "notes.txt"]);
    assert!(!out.exists());
    let o = codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "-q",
        "-o",
        p(&out),
        "--png-dir",
        p(&dir.path().join("nodir/frames")),
    ]);
    assert_error(&o, &["--png-dir"]);
    let o = codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "-q",
        "-o",
        p(&out),
        "--gif",
        p(&foreign),
    ]);
    assert_error(&o, &["--gif", "folder"]);
    assert!(!out.exists());
    // Two outputs naming the same file.
    let o = codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "-q",
        "-o",
        p(&out),
        "--gif",
        p(&out),
    ]);
    assert_error(&o, &["same path"]);
    let mut now = tree(dir.path());
    now.retain(|e| !e.starts_with("frames"));
    assert_eq!(now, before);
    // All three, together.
    let (png, gif) = (dir.path().join("png"), dir.path().join("v.gif"));
    ok(&codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "-q",
        "-o",
        p(&out),
        "--png-dir",
        p(&png),
        "--gif",
        p(&gif),
    ]));
    assert!(out.is_file() && gif.is_file() && png.is_dir());
    assert_eq!(std::fs::read_dir(&png).unwrap().count(), 9);
    assert!(!tree(dir.path())
        .iter()
        .any(|e| e.contains(".staged") || e.contains(".part")));
}

#[test]
fn simulate_leaves_nothing_when_one_output_cannot_be_written() {
    let dir = tempfile::tempdir().unwrap();
    let v = dir.path().join("v.npy");
    write_video(&v, 8, 12, 12);
    let out = dir.path().join("sim");
    std::fs::create_dir_all(out.join("coded.png")).unwrap();
    let o = codedcam(&["simulate", p(&v), "--shutter", "global", "-o", p(&out)]);
    assert_error(&o, &["coded.png", "folder"]);
    assert_eq!(tree(&out), ["coded.png"]);
    // A new folder appears whole.
    let fresh = dir.path().join("fresh");
    ok(&codedcam(&[
        "simulate",
        p(&v),
        "--shutter",
        "global",
        "-o",
        p(&fresh),
    ]));
    assert_eq!(
        tree(&fresh),
        [
            "coded.npy",
            "coded.png",
            "mask.npy",
            "simulate.json",
            "truth.npy"
        ]
    );
    assert!(!tree(dir.path()).iter().any(|e| e.contains(".staged")));
}

/// Starts a reconstruction big enough to take a while, waits until it has staged its outputs, sends it
/// `signal` and returns its exit code and what is left in the folder.
fn interrupt(signal: &str) -> (Option<i32>, Vec<String>, Vec<String>) {
    let dir = tempfile::tempdir().unwrap();
    let (mask, coded) = mask_and_coded(dir.path(), 36, 96, 96);
    let out = dir.path().join("outputs");
    std::fs::create_dir(&out).unwrap();
    let child = Command::new(BIN)
        .args([
            "reconstruct",
            p(&coded),
            "--mask",
            p(&mask),
            "--solver",
            "gap-tv",
            "--iterations",
            "100000",
            "-q",
            "-o",
            p(&out.join("out.npy")),
            "--png-dir",
            p(&out.join("png")),
            "--gif",
            p(&out.join("v.gif")),
        ])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while tree(&out).is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no staging folder appeared"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let staged = tree(&out);
    std::thread::sleep(Duration::from_millis(300));
    let k = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let o = child.wait_with_output().unwrap();
    (o.status.code(), staged, tree(&out))
}

#[test]
fn sigint_and_sigterm_remove_every_temporary_and_exit_130_and_143() {
    let (code, staged, left) = interrupt("-INT");
    assert!(staged.iter().any(|e| e.contains(".staged")), "{staged:?}");
    assert_eq!(code, Some(130));
    assert!(left.is_empty(), "left behind: {left:?}");
    let (code, _, left) = interrupt("-TERM");
    assert_eq!(code, Some(143));
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn a_torn_checkpoint_pair_is_refused_on_resume() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("v.npy");
    write_video(&video, 8, 24, 24);
    let out = dir.path().join("d.npy");
    let args = |extra: &[&str]| -> Output {
        let mut a = vec![
            "train",
            p(&video),
            "--frames",
            "4",
            "--patch",
            "3",
            "--atoms",
            "40",
            "--samples",
            "400",
            "--iterations",
            "2",
            "-q",
            "-o",
            p(&out),
        ];
        a.extend_from_slice(extra);
        codedcam(&a)
    };
    ok(&args(&["--keep-checkpoint"]));
    let ckpt = dir.path().join("d.checkpoint.npy");
    assert!(ckpt.is_file());
    // The same pair resumes (and stops at once: 2 iterations are done).
    ok(&args(&["--resume", "--keep-checkpoint"]));
    // The checkpoint of another iteration (a stop between the two writes): refused.
    let other = codedcam_io::inputs::load_dictionary(&ckpt).unwrap();
    let atoms = other.to_array4();
    let shifted = ndarray::concatenate(
        ndarray::Axis(0),
        &[
            atoms.slice(ndarray::s![1.., .., .., ..]),
            atoms.slice(ndarray::s![..1, .., .., ..]),
        ],
    )
    .unwrap();
    codedcam_io::save_npy(&ckpt, &shifted).unwrap();
    assert_error(&args(&["--resume"]), &["torn pair", "without --resume"]);
}

// 5. The memory budget.

/// A MATLAB v5 file holding one compressed uint8 variable of 1024 x 1024 x 2048 (2 GiB of zeros), about
/// 2 MB on disk.
fn zlib_bomb(path: &Path) {
    let n: u64 = 1 << 31;
    let mut body: Vec<u8> = vec![];
    let sub = |out: &mut Vec<u8>, ty: u32, d: &[u8]| {
        out.extend_from_slice(&ty.to_le_bytes());
        out.extend_from_slice(&(d.len() as u32).to_le_bytes());
        out.extend_from_slice(d);
        out.resize(out.len().div_ceil(8) * 8, 0);
    };
    sub(&mut body, 6, &[9, 0, 0, 0, 0, 0, 0, 0]); // miUINT32 flags: class uint8
    let dims: Vec<u8> = [1024i32, 1024, 2048]
        .iter()
        .flat_map(|d| d.to_le_bytes())
        .collect();
    sub(&mut body, 5, &dims); // miINT32
    sub(&mut body, 1, b"v"); // miINT8 name
                             // miUINT8 real part: its tag, then 2 GiB of zeros streamed into the compressor.
    body.extend_from_slice(&2u32.to_le_bytes());
    body.extend_from_slice(&(n as u32).to_le_bytes());
    let inner_len = body.len() as u64 + n;
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
    z.write_all(&14u32.to_le_bytes()).unwrap(); // miMATRIX
    z.write_all(&(inner_len as u32).to_le_bytes()).unwrap();
    z.write_all(&body).unwrap();
    let zeros = vec![0u8; 1 << 24];
    for _ in 0..(n >> 24) {
        z.write_all(&zeros).unwrap();
    }
    let data = z.finish().unwrap();
    let mut file = b"MATLAB 5.0 MAT-file, a zlib bomb".to_vec();
    file.resize(116, b' ');
    file.extend_from_slice(&[0; 8]);
    file.extend_from_slice(&0x0100u16.to_le_bytes());
    file.extend_from_slice(b"IM");
    file.extend_from_slice(&15u32.to_le_bytes()); // miCOMPRESSED
    file.extend_from_slice(&(data.len() as u32).to_le_bytes());
    file.extend_from_slice(&data);
    std::fs::write(path, file).unwrap();
}

/// A valid PNG of 23170 x 23170 16-bit RGB (3.2 GB decoded), a few MB on disk.
fn png_bomb(path: &Path) {
    let (w, h) = (23170u32, 23170u32);
    let chunk = |out: &mut Vec<u8>, kind: &[u8], data: &[u8]| {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut c = crc32fast::Hasher::new();
        c.update(kind);
        c.update(data);
        out.extend_from_slice(kind);
        out.extend_from_slice(data);
        out.extend_from_slice(&c.finalize().to_be_bytes());
    };
    let mut file = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = vec![];
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[16, 2, 0, 0, 0]); // 16-bit RGB
    chunk(&mut file, b"IHDR", &ihdr);
    let row = vec![0u8; 1 + w as usize * 6];
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
    for _ in 0..h {
        z.write_all(&row).unwrap();
    }
    let data = z.finish().unwrap();
    for part in data.chunks(1 << 20) {
        chunk(&mut file, b"IDAT", part);
    }
    chunk(&mut file, b"IEND", &[]);
    std::fs::write(path, file).unwrap();
}

#[test]
fn a_mat_zlib_bomb_is_refused_under_a_4gb_limit() {
    let dir = tempfile::tempdir().unwrap();
    let bomb = dir.path().join("bomb.mat");
    zlib_bomb(&bomb);
    assert!(std::fs::metadata(&bomb).unwrap().len() < 16 << 20);
    let out = dir.path().join("sim");
    for args in [
        vec!["mask", "check", p(&bomb)],
        vec!["simulate", p(&bomb), "--shutter", "global", "-o", p(&out)],
    ] {
        let start = Instant::now();
        let Some(o) = limited(&args) else { return };
        assert_budget_refusal(&o, &["bomb.mat"]);
        eprintln!("{args:?}: refused in {:?}", start.elapsed());
        assert!(start.elapsed() < Duration::from_secs(10));
    }
    assert!(!out.exists());
}

#[test]
fn a_png_header_of_23170_squared_16_bit_rgb_is_refused_under_a_4gb_limit() {
    let dir = tempfile::tempdir().unwrap();
    let bomb = dir.path().join("big.png");
    png_bomb(&bomb);
    let mask = dir.path().join("m.npy");
    codedcam_io::save_npy(&mask, &Array3::<u8>::ones((2, 4, 4))).unwrap();
    let out = dir.path().join("out.npy");
    let start = Instant::now();
    let Some(o) = limited(&["reconstruct", p(&bomb), "--mask", p(&mask), "-o", p(&out)]) else {
        return;
    };
    assert_budget_refusal(&o, &["big.png", "23170x23170"]);
    eprintln!("the PNG bomb: refused in {:?}", start.elapsed());
    assert!(start.elapsed() < Duration::from_secs(10));
    assert!(!out.exists());
}

#[test]
fn dictionary_and_training_sizes_from_flags_are_refused_under_a_4gb_limit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.npy");
    for args in [
        vec![
            "dict",
            "dct",
            "--patch",
            "1000",
            "--frames",
            "36",
            "-o",
            p(&out),
        ],
        vec![
            "dict",
            "haar",
            "--patch",
            "1000",
            "--frames",
            "8",
            "-o",
            p(&out),
        ],
        vec![
            "dict",
            "random",
            "--patch",
            "7",
            "--frames",
            "36",
            "--atoms",
            "1000000000",
            "-o",
            p(&out),
        ],
        vec![
            "train",
            "scene:mix:8x32x32",
            "--frames",
            "8",
            "--atoms",
            "50",
            "--samples",
            "1000000000",
            "-o",
            p(&out),
        ],
        vec![
            "scene",
            "mix",
            "--frames",
            "100000",
            "--height",
            "1000",
            "--width",
            "1000",
            "-o",
            p(&out),
        ],
        vec![
            "eval",
            "scene:mix:100000x1000x1000",
            "scene:mix:100000x1000x1000",
        ],
    ] {
        let start = Instant::now();
        let Some(o) = limited(&args) else { return };
        assert_budget_refusal(&o, &["--max-memory"]);
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "{args:?} took {:?}",
            start.elapsed()
        );
    }
    assert!(tree(dir.path()).is_empty());
}

#[test]
fn max_memory_sets_the_budget() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.npy");
    let args = [
        "dict",
        "dct",
        "--patch",
        "7",
        "--frames",
        "9",
        "-o",
        p(&out),
    ];
    let mut small = vec!["--max-memory", "100K"];
    small.extend_from_slice(&args);
    let o = codedcam(&small);
    assert_error(
        &o,
        &["memory budget of 100.0 KiB", "--max-memory 100.0 KiB"],
    );
    assert!(!out.exists());
    let mut big = args.to_vec();
    big.extend_from_slice(&["--max-memory", "1G"]);
    ok(&codedcam(&big));
    assert!(out.is_file());
    assert_error(
        &codedcam(&["--max-memory", "lots", "dict", "builtin"]),
        &["--max-memory"],
    );
}

#[test]
fn threads_are_capped_and_special_files_are_not_read() {
    let dir = tempfile::tempdir().unwrap();
    let (mask, coded) = mask_and_coded(dir.path(), 9, 16, 16);
    let out = dir.path().join("out.npy");
    let start = Instant::now();
    let o = codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "--threads",
        "100000",
        "-o",
        p(&out),
    ]);
    assert_error(&o, &["--threads 100000", "1024"]);
    assert!(start.elapsed() < Duration::from_secs(5));
    assert!(!out.exists());
    let o = codedcam(&["bench", "reconstruct", "--quick", "--threads", "100000"]);
    assert_error(&o, &["--threads"]);

    for name in ["zero.mat", "zero.npy", "zero.png"] {
        let link = dir.path().join(name);
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        let start = Instant::now();
        let o = codedcam(&["mask", "check", p(&link)]);
        assert_error(&o, &[name, "not a regular file"]);
        assert!(start.elapsed() < Duration::from_secs(5));
    }
}

#[test]
fn the_demo_folder_appears_whole_replaces_only_its_own_and_refuses_a_foreign_one() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let run = |out: &Path| {
        codedcam(&[
            "demo",
            "--size",
            "32",
            "--frames",
            "9",
            "--no-reconstruct",
            "-o",
            p(out),
        ])
    };
    ok(&run(&out));
    let first = tree(&out);
    assert!(first.iter().any(|e| e == ".codedcam-demo"), "{first:?}");
    assert!(first.iter().any(|e| e == "truth.npy"), "{first:?}");
    // A second demo replaces the first as a whole.
    ok(&run(&out));
    assert_eq!(tree(&out), first);
    // Someone's folder is refused before any work.
    let foreign = dir.path().join("mine");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("thesis.tex"), "years of work").unwrap();
    assert_error(&run(&foreign), &["thesis.tex", "-o"]);
    assert_eq!(tree(&foreign), ["thesis.tex"]);
    assert_eq!(
        tree(dir.path())
            .iter()
            .filter(|e| e.contains(".staged"))
            .count(),
        0
    );
}

/// A pattern folder's manifest is checked before any image is read: a file name that leaves the folder, a
/// file list that does not match the format, and a modulator too large for the memory budget are refused
/// with exit 2 (found by the `pattern_manifest` fuzz target's review: before, a hostile manifest could make
/// `pattern import` read any PNG on the machine, and abort allocating a 10^5 x 10^5 modulator).
#[test]
fn pattern_import_refuses_hostile_manifests() {
    let d = tempfile::tempdir().unwrap();
    let mask = Array3::<u8>::from_shape_fn((3, 4, 6), |(k, y, x)| u8::from((k + y + x) % 3 == 0));
    codedcam_io::save_npy(d.path().join("mask.npy"), &mask).unwrap();
    let dir = d.path().join("pat");
    ok(&codedcam(&[
        "pattern",
        "export",
        p(&d.path().join("mask.npy")),
        "--rate",
        "1000",
        "--exposure",
        "3",
        "--format",
        "png",
        "-o",
        p(&dir),
    ]));
    let manifest = dir.join("manifest.json");
    let good: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest).unwrap()).unwrap();
    let back = d.path().join("back.npy");
    ok(&codedcam(&["pattern", "import", p(&dir), "-o", p(&back)]));
    assert_eq!(codedcam_io::load_mask(&back, None).unwrap(), mask);
    std::fs::remove_file(&back).unwrap();
    let cases: Vec<(serde_json::Value, &str)> = vec![
        (
            {
                let mut m = good.clone();
                m["files"][1] = "../outside.png".into();
                m
            },
            "plain file name",
        ),
        (
            {
                let mut m = good.clone();
                m["files"].as_array_mut().unwrap().pop();
                m
            },
            "need 3 image files",
        ),
        (
            {
                let mut m = good.clone();
                m["subframes_per_exposure"] = 0.into();
                m
            },
            "no sub-frames",
        ),
        (
            {
                let mut m = good.clone();
                m["resolution"] = serde_json::json!([100000, 100000]);
                m
            },
            "memory budget",
        ),
        (
            {
                let mut m = good.clone();
                m["offset"] = serde_json::json!([5, 0]);
                m
            },
            "does not fit",
        ),
    ];
    for (m, needle) in cases {
        std::fs::write(&manifest, m.to_string()).unwrap();
        let o = codedcam(&["pattern", "import", p(&dir), "-o", p(&back)]);
        assert_error(&o, &[needle, "manifest.json"]);
        assert!(
            !back.exists(),
            "no output after a refused manifest ({needle})"
        );
    }
}

/// Library errors keep their structure through codedcam-io: a dictionary file of the wrong rank is an
/// `Error::Library` whose source is the library's `Error::Shape` with the shape found, as numbers.
#[test]
fn file_errors_keep_the_library_error_as_their_source() {
    use std::error::Error as _;
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("dict.npy");
    codedcam_io::save_npy(&f, &ndarray::Array4::<f32>::zeros((5, 2, 3, 4))).unwrap();
    let e = codedcam_io::inputs::load_dictionary(&f).unwrap_err();
    assert_eq!(e.kind(), codedcam_io::ErrorKind::Library, "{e}");
    assert_eq!(e.path(), f.as_path());
    let src = e
        .source()
        .and_then(|s| s.downcast_ref::<codedcam::Error>())
        .expect("a library source");
    match src {
        codedcam::Error::Shape { got, .. } => assert_eq!(got, &[5, 2, 3, 4]),
        other => panic!("expected a shape error, got {other:?}"),
    }
    // The CLI prints the chain with each cause once.
    let o = codedcam(&["dict", "info", p(&f)]);
    assert_error(&o, &["not a valid dictionary"]);
    assert_eq!(
        stderr(&o).matches("shape mismatch").count(),
        1,
        "{}",
        stderr(&o)
    );
}

/// The prototype commands budget what their flags ask for before reading anything: a 10^6 x 10^6 dot grid or
/// 10^15 vignetting bins is refused at once with exit 2, naming the flag.
#[test]
fn calibration_flags_are_budgeted_before_any_input_is_read() {
    let o = codedcam(&[
        "calibrate",
        "--dark",
        "no.npy",
        "--flat",
        "no.npy",
        "--patterns",
        "no",
        "--grid",
        "no.npy",
        "--grid-rows",
        "1000000",
        "--grid-cols",
        "1000000",
        "--grid-pitch",
        "4",
        "--grid-origin",
        "2,2",
        "--grid-radius",
        "1",
        "-o",
        "never",
    ]);
    assert_error(&o, &["memory budget", "--grid-rows"]);
    assert!(!Path::new("never").exists());
    let o = codedcam(&[
        "characterize",
        "vignetting",
        "no.npy",
        "--bins",
        "1000000000000000",
    ]);
    assert_error(&o, &["memory budget", "--bins"]);
}

/// A binary `(8, 64, 64)` mask whose pixels cycle through `patterns` distinct temporal codes.
fn cycled_mask(path: &Path, patterns: u32) {
    let m = Array3::from_shape_fn((8, 64, 64), |(t, y, x)| {
        let code = 1 + ((y * 64 + x) as u32 % patterns);
        ((code >> t) & 1) as f32
    });
    codedcam_io::save_npy(path, &m).unwrap();
}

#[test]
fn omp_budgets_the_table_of_a_mask_with_many_temporal_patterns() {
    // The OMP table holds a row per (pixel of a patch, temporal pattern, atom) in f32, bfloat16 and 8 bits:
    // with 96 patterns and 4 000 atoms of 8 x 7 x 7 that is ~130 MiB, which the estimate from the dictionary's
    // size alone (~55 MiB on one thread) did not count.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let dict = d.join("d.npy");
    ok(&codedcam(&[
        "dict",
        "random",
        "--patch",
        "7",
        "--frames",
        "8",
        "--atoms",
        "4000",
        "--seed",
        "3",
        "-o",
        p(&dict),
    ]));
    let coded = d.join("coded.npy");
    codedcam_io::save_npy(&coded, &ndarray::Array2::<f32>::from_elem((64, 64), 0.5)).unwrap();
    for (patterns, fits) in [(96, false), (8, true)] {
        let mask = d.join(format!("mask{patterns}.npy"));
        cycled_mask(&mask, patterns);
        let out = d.join(format!("out{patterns}.npy"));
        let o = codedcam(&[
            "--max-memory",
            "100M",
            "reconstruct",
            p(&coded),
            "--mask",
            p(&mask),
            "--dict",
            p(&dict),
            "--threads",
            "1",
            "-o",
            p(&out),
        ]);
        if fits {
            ok(&o);
            assert!(out.is_file());
        } else {
            assert_budget_refusal(&o, &["--max-memory", "4000 atoms", "--mask"]);
            assert!(!out.exists());
            // pnp-dict builds the same table for its OMP warm start.
            let o = codedcam(&[
                "--max-memory",
                "100M",
                "reconstruct",
                p(&coded),
                "--mask",
                p(&mask),
                "--dict",
                p(&dict),
                "--threads",
                "1",
                "--solver",
                "pnp-dict",
                "-o",
                p(&out),
            ]);
            assert_budget_refusal(&o, &["--max-memory", "4000 atoms", "--mask"]);
            assert!(!out.exists());
        }
    }
}
