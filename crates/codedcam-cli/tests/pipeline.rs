//! End-to-end tests of dictionaries, training and reconstruction through the `codedcam` binary.

use ndarray::{Array3, Array4};
use std::path::Path;
mod common;
use common::{assert_error, codedcam, ok, p};

#[test]
fn analytic_dictionaries_are_written_in_the_documented_layout() {
    let dir = tempfile::tempdir().unwrap();
    for (kind, extra, k) in [
        ("dct", vec![], 4 * 4 * 3),
        ("haar", vec![], 48),
        ("dct", vec!["--atoms", "100"], 100),
        ("random", vec!["--atoms", "30"], 30),
    ] {
        let out = dir.path().join(format!("{kind}{k}.npy"));
        let mut args = vec!["dict", kind, "--patch", "4", "--frames", "3", "-o", p(&out)];
        args.extend(extra.iter());
        ok(&codedcam(&args));
        let a = codedcam_io::load_array(&out, None).unwrap();
        assert_eq!(a.shape(), &[k, 3, 4, 4], "{kind}");
        let a = a.to_f32(codedcam_io::Scale::Raw);
        for atom in a.outer_iter() {
            let n: f32 = atom.iter().map(|v| v * v).sum();
            assert!((n - 1.0).abs() < 1e-4);
        }
    }
    // merge keeps the atoms in order
    let merged = dir.path().join("merged.npy");
    ok(&codedcam(&[
        "dict",
        "merge",
        p(&dir.path().join("dct48.npy")),
        p(&dir.path().join("random30.npy")),
        "-o",
        p(&merged),
    ]));
    assert_eq!(
        codedcam_io::load_array(&merged, None).unwrap().shape(),
        &[78, 3, 4, 4]
    );
    // built-in dictionaries export
    let b = dir.path().join("b.npy");
    ok(&codedcam(&[
        "dict",
        "builtin",
        "--frames",
        "9",
        "-o",
        p(&b),
    ]));
    assert_eq!(
        codedcam_io::load_array(&b, None).unwrap().shape(),
        &[2048, 9, 7, 7]
    );
    // Other T: resampled in time from the nearest shipped one (every atom kept here), unit norm.
    ok(&codedcam(&[
        "dict",
        "builtin",
        "--frames",
        "5",
        "-o",
        p(&b),
    ]));
    let d5 = codedcam_io::load_array(&b, None).unwrap();
    assert_eq!(d5.shape(), &[2048, 5, 7, 7]);
    assert_error(
        &codedcam(&["dict", "builtin", "--frames", "40", "-o", p(&b)]),
        &["2 to 36", "T = 9", "T = 18"],
    );
}

#[test]
fn bad_dictionaries_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let wrong = dir.path().join("wrong.npy");
    codedcam_io::save_npy(&wrong, &Array3::<f32>::ones((4, 9, 49))).unwrap();
    assert_error(
        &codedcam(&["dict", "info", p(&wrong)]),
        &["wrong.npy", "(K, T, M, M)"],
    );
    let empty = dir.path().join("empty.npy");
    codedcam_io::save_npy(&empty, &Array4::<f32>::zeros((0, 2, 3, 3))).unwrap();
    assert_error(
        &codedcam(&["dict", "info", p(&empty)]),
        &["empty.npy", "zero atoms"],
    );
    let mut nan = Array4::<f32>::zeros((2, 1, 1, 1));
    nan[[0, 0, 0, 0]] = 1.0;
    nan[[1, 0, 0, 0]] = f32::NAN;
    let nan_path = dir.path().join("nan.npy");
    codedcam_io::save_npy(&nan_path, &nan).unwrap();
    assert_error(
        &codedcam(&["dict", "info", p(&nan_path)]),
        &["nan.npy", "non-finite"],
    );
}

#[test]
fn train_resumed_after_an_interruption_equals_an_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let common = |out: &Path, iters: &str| -> Vec<String> {
        [
            "train",
            "scene:translate:12x40x40:5",
            "scene:mix:12x40x40:6",
            "--patch",
            "4",
            "--frames",
            "4",
            "--atoms",
            "40",
            "--sparsity",
            "3",
            "--samples",
            "1500",
            "--augment",
            "--seed",
            "3",
            "-q",
            "--iterations",
            iters,
            "-o",
            p(out),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let run = |args: Vec<String>| codedcam(&args.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    let full = dir.path().join("full.npy");
    ok(&run(common(&full, "4")));
    // A successful run removes its checkpoint and record (unless --keep-checkpoint).
    assert!(!dir.path().join("full.checkpoint.npy").exists());
    assert!(!dir.path().join("full.checkpoint.npy.json").exists());
    // "Interrupted" after 2 iterations (the checkpoint kept, as an interruption leaves it), then resumed to 4.
    let part = dir.path().join("part.npy");
    let mut first = common(&part, "2");
    first.push("--keep-checkpoint".into());
    ok(&run(first));
    let ckpt_json = dir.path().join("part.checkpoint.npy.json");
    assert!(ckpt_json.is_file());
    // Other parameters than the checkpoint's.
    let mut other = common(&part, "4");
    other[9] = "41".into(); // --atoms
    other.push("--resume".into());
    assert_error(&run(other), &["other inputs or parameters"]);
    let mut resume = common(&part, "4");
    resume.extend(["--resume".into(), "--keep-checkpoint".into()]);
    ok(&run(resume));
    assert_eq!(std::fs::read(&full).unwrap(), std::fs::read(&part).unwrap());

    // A corrupt checkpoint record is an error, not a panic.
    assert!(ckpt_json.is_file());
    std::fs::write(&ckpt_json, b"{ not json").unwrap();
    let mut resume = common(&part, "5");
    resume.push("--resume".into());
    assert_error(&run(resume), &["corrupt"]);
}

#[test]
fn train_without_a_terminal_reports_progress_as_plain_lines() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.npy");
    // stderr is a pipe here, as in a log file or CI: indicatif would draw nothing.
    let o = codedcam(&[
        "train",
        "scene:mix:8x24x24:2",
        "--patch",
        "4",
        "--frames",
        "4",
        "--atoms",
        "20",
        "--sparsity",
        "2",
        "--samples",
        "500",
        "--iterations",
        "5",
        "-o",
        p(&out),
    ]);
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("K-SVD: ")).collect();
    assert!(
        lines.len() >= 5,
        "one line per iteration here (each is 20 %): {err}"
    );
    assert!(
        lines[0].starts_with("K-SVD: 1/5 iterations, RMS error "),
        "{err}"
    );
    assert!(
        lines.last().unwrap().starts_with("K-SVD: 5/5 iterations"),
        "{err}"
    );
    assert_eq!(
        lines.len(),
        5,
        "one line per iteration, the last not repeated: {err}"
    );
    assert!(
        !err.contains('\r') && !err.contains('\u{1b}'),
        "no terminal control: {err}"
    );
    // -q: nothing.
    let o = codedcam(&[
        "train",
        "scene:mix:8x24x24:2",
        "--patch",
        "4",
        "--frames",
        "4",
        "--atoms",
        "20",
        "--sparsity",
        "2",
        "--samples",
        "500",
        "--iterations",
        "2",
        "-q",
        "-o",
        p(&out),
    ]);
    ok(&o);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("K-SVD"));
}

#[test]
fn train_rejects_impossible_requests() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.npy");
    let o = codedcam(&[
        "train",
        "scene:mix:9x20x20:1",
        "--frames",
        "9",
        "--atoms",
        "500",
        "--samples",
        "100",
        "-o",
        p(&out),
    ]);
    assert_error(&o, &["atoms"]);
    let o = codedcam(&[
        "train",
        "scene:mix:9x20x20:1",
        "--frames",
        "9",
        "--patch",
        "25",
        "--atoms",
        "5",
        "--sparsity",
        "2",
        "--samples",
        "100",
        "-o",
        p(&out),
    ]);
    assert_error(&o, &["patch"]);
    let o = codedcam(&[
        "train",
        "scene:mix:4x20x20:1",
        "--frames",
        "9",
        "--atoms",
        "5",
        "--samples",
        "100",
        "-o",
        p(&out),
    ]);
    assert_error(&o, &[]);
    assert!(!out.exists());
}

/// Simulates a pixel-bump capture of a small scene; returns (dir, coded, mask, truth).
fn capture(dir: &Path) -> (std::path::PathBuf, std::path::PathBuf, std::path::PathBuf) {
    let sim = dir.join("sim");
    ok(&codedcam(&[
        "simulate",
        "scene:mix:9x40x44:100",
        "--shutter",
        "pixel-bump",
        "--bump",
        "2",
        "--seed",
        "2",
        "-o",
        p(&sim),
    ]));
    (
        sim.join("coded.npy"),
        sim.join("mask.npy"),
        sim.join("truth.npy"),
    )
}

#[test]
fn reconstruct_is_identical_for_any_thread_count_and_beats_gap_tv_here() {
    let dir = tempfile::tempdir().unwrap();
    let (coded, mask, truth) = capture(dir.path());
    let mut outs = Vec::new();
    for threads in ["1", "2", "4"] {
        let out = dir.path().join(format!("omp{threads}.npy"));
        ok(&codedcam(&[
            "reconstruct",
            p(&coded),
            "--mask",
            p(&mask),
            "--threads",
            threads,
            "-q",
            "-o",
            p(&out),
        ]));
        outs.push(std::fs::read(&out).unwrap());
    }
    assert_eq!(outs[0], outs[1]);
    assert_eq!(outs[0], outs[2]);
    let gap = dir.path().join("gap.npy");
    ok(&codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "--solver",
        "gap-tv",
        "-q",
        "-o",
        p(&gap),
    ]));
    let psnr = |est: &Path| {
        let o = codedcam(&["eval", p(&truth), p(est), "--json"]);
        ok(&o);
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["psnr"]
            .as_f64()
            .unwrap()
    };
    let (p_omp, p_gap) = (psnr(&dir.path().join("omp1.npy")), psnr(&gap));
    assert!(p_omp > 20.0, "OMP {p_omp} dB");
    eprintln!("OMP {p_omp:.2} dB, GAP-TV {p_gap:.2} dB");
    assert!(p_omp > p_gap + 1.0, "OMP {p_omp} dB vs GAP-TV {p_gap} dB");
}

#[test]
fn reconstruct_rejects_inconsistent_inputs_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (coded, mask, _) = capture(dir.path());
    let out = dir.path().join("out.npy");
    // A mask of another size.
    let small = dir.path().join("small.npy");
    codedcam_io::save_npy(&small, &Array3::<u8>::ones((9, 40, 40))).unwrap();
    assert_error(
        &codedcam(&["reconstruct", p(&coded), "--mask", p(&small), "-o", p(&out)]),
        &["(40, 44)", "(40, 40)"],
    );
    // A dictionary for another T.
    let d4 = dir.path().join("d4.npy");
    ok(&codedcam(&[
        "dict",
        "dct",
        "--patch",
        "7",
        "--frames",
        "4",
        "-o",
        p(&d4),
    ]));
    assert_error(
        &codedcam(&[
            "reconstruct",
            p(&coded),
            "--mask",
            p(&mask),
            "--dict",
            p(&d4),
            "-o",
            p(&out),
        ]),
        &["T"],
    );
    // Stride larger than the patch.
    assert_error(
        &codedcam(&[
            "reconstruct",
            p(&coded),
            "--mask",
            p(&mask),
            "--stride",
            "8",
            "-o",
            p(&out),
        ]),
        &["stride"],
    );
    // No built-in dictionary for T = 40 (they cover 2 to 36).
    let m4 = dir.path().join("m40.npy");
    ok(&codedcam(&[
        "mask",
        "generate",
        "pixel-bump",
        "--frames",
        "40",
        "--height",
        "40",
        "--width",
        "44",
        "--bump",
        "1",
        "-o",
        p(&m4),
    ]));
    assert_error(
        &codedcam(&["reconstruct", p(&coded), "--mask", p(&m4), "-o", p(&out)]),
        &["T = 40", "2 to 36", "--dict"],
    );
    assert!(!out.exists(), "no output after a failed run");
}

#[test]
fn a_never_open_pixel_is_a_warning_and_the_reconstruction_runs() {
    let dir = tempfile::tempdir().unwrap();
    let (coded, mask, _) = capture(dir.path());
    let mut m = codedcam_io::load_mask(&mask, None).unwrap();
    m.slice_mut(ndarray::s![.., 5, 7]).fill(0);
    let closed = dir.path().join("closed.npy");
    codedcam_io::save_npy(&closed, &m).unwrap();
    let out = dir.path().join("out.npy");
    let o = codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&closed),
        "-q",
        "-o",
        p(&out),
    ]);
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("warning") && err.contains("(5, 7)"), "{err}");
    let v = codedcam_io::load_video(&out, None).unwrap();
    assert!(v.iter().all(|x| x.is_finite()));
}

#[test]
fn baseline_solvers_run_on_their_own_masks() {
    let dir = tempfile::tempdir().unwrap();
    for (kind, solver) in [
        ("thin-out", "thin-out"),
        ("grid", "flexible-voxels"),
        ("bernoulli", "p2c2"),
    ] {
        let sim = dir.path().join(kind);
        ok(&codedcam(&[
            "simulate",
            "scene:translate:9x32x32:100",
            "--shutter",
            kind,
            "-o",
            p(&sim),
        ]));
        let out = dir.path().join(format!("{solver}.npy"));
        ok(&codedcam(&[
            "reconstruct",
            p(&sim.join("coded.npy")),
            "--mask",
            p(&sim.join("mask.npy")),
            "--solver",
            solver,
            "-q",
            "-o",
            p(&out),
        ]));
        let o = codedcam(&["eval", p(&sim.join("truth.npy")), p(&out), "--json"]);
        ok(&o);
        let psnr = serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["psnr"]
            .as_f64()
            .unwrap();
        assert!(psnr > 18.0, "{solver}: {psnr} dB");
    }
}

#[test]
fn a_raw_capture_is_normalised_by_the_calibration_before_reconstruction() {
    let dir = tempfile::tempdir().unwrap();
    let (coded, mask, _) = capture(dir.path());
    let clean = codedcam_io::load_coded(&coded, None, codedcam_io::Scale::Raw).unwrap();
    let (h, w) = clean.dim();
    // A sensor with a dark level and a vignetted flat field, read out at 12 bits.
    let dark = ndarray::Array2::from_shape_fn((h, w), |(y, x)| 0.04 + 0.01 * ((y + x) % 3) as f32);
    let flat = ndarray::Array2::from_shape_fn((h, w), |(y, x)| {
        let r2 = ((y as f32 - 20.0).powi(2) + (x as f32 - 22.0).powi(2)) / 900.0;
        0.9 - 0.3 * r2
    });
    let t = 9.0;
    let raw = ndarray::Array2::from_shape_fn((h, w), |(y, x)| {
        let unit = dark[[y, x]] + clean[[y, x]] / t * (flat[[y, x]] - dark[[y, x]]);
        (unit * 4095.0).round() as u16
    });
    let cal = dir.path().join("cal");
    std::fs::create_dir(&cal).unwrap();
    codedcam_io::save_npy(cal.join("dark.npy"), &dark).unwrap();
    codedcam_io::save_npy(cal.join("flat.npy"), &flat).unwrap();
    let raw_path = dir.path().join("raw.npy");
    codedcam_io::save_npy(&raw_path, &raw).unwrap();
    let (a, b) = (dir.path().join("a.npy"), dir.path().join("b.npy"));
    ok(&codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "--solver",
        "gap-tv",
        "-q",
        "-o",
        p(&a),
    ]));
    ok(&codedcam(&[
        "reconstruct",
        p(&raw_path),
        "--calibration",
        p(&cal),
        "--bits",
        "12",
        "--mask",
        p(&mask),
        "--solver",
        "gap-tv",
        "-q",
        "-o",
        p(&b),
    ]));
    let o = codedcam(&["eval", p(&a), p(&b), "--json"]);
    ok(&o);
    let psnr = serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["psnr"]
        .as_f64()
        .unwrap();
    assert!(
        psnr > 40.0,
        "calibrated raw vs clean reconstruction: {psnr} dB"
    );
    // Without the calibration the raw frame is not in coded units: far off.
    let c = dir.path().join("c.npy");
    ok(&codedcam(&[
        "reconstruct",
        p(&raw_path),
        "--coded-divide",
        "455",
        "--mask",
        p(&mask),
        "--solver",
        "gap-tv",
        "-q",
        "-o",
        p(&c),
    ]));
    let o = codedcam(&["eval", p(&a), p(&c), "--json"]);
    let off = serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["psnr"]
        .as_f64()
        .unwrap();
    assert!(off < psnr - 10.0, "{off} vs {psnr}");
}

#[test]
fn new_solvers_run_from_the_cli_and_refuse_bad_settings_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let (coded, mask, truth) = capture(dir.path());
    let psnr = |est: &Path| {
        let o = codedcam(&["eval", p(&truth), p(est), "--json"]);
        ok(&o);
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["psnr"]
            .as_f64()
            .unwrap()
    };
    // One reconstruction of the capture with `flags`, into OUT in the temporary folder.
    let run = |out: &str, flags: &[&str]| {
        let out = dir.path().join(out);
        let mut args = vec![
            "reconstruct",
            p(&coded),
            "--mask",
            p(&mask),
            "-q",
            "-o",
            p(&out),
        ];
        args.extend_from_slice(flags);
        ok(&codedcam(&args));
        out
    };
    let gap = run("gap.npy", &["--solver", "gap-tv"]);
    let tv3 = run(
        "tv3.npy",
        &["--solver", "gap-tv3", "--temporal-weight", "1"],
    );
    let desci = run(
        "desci.npy",
        &["--solver", "desci", "--schedule", "25:4,12:4"],
    );
    // OMP over the built-in dictionary, and desci warm-started from it (the built-in dictionary too).
    let omp = run("omp.npy", &[]);
    let desci_omp = run(
        "desci_omp.npy",
        &[
            "--solver",
            "desci",
            "--warm-start",
            "omp",
            "--schedule",
            "25:4,12:4",
        ],
    );
    let pnp_dict = run(
        "pnp_dict.npy",
        &[
            "--solver",
            "pnp-dict",
            "--stride",
            "2",
            "--schedule",
            "6:3,3:3",
        ],
    );
    let (g, t3, d) = (psnr(&gap), psnr(&tv3), psnr(&desci));
    let (o, d_o, pd) = (psnr(&omp), psnr(&desci_omp), psnr(&pnp_dict));
    eprintln!("pnp-dict {pd:.2} dB");
    // That the dictionary prior improves on its OMP start is tested in the library with a fixed dictionary
    // (tests/solve_pnp.rs); here, with the shipped one on a 40 x 44 synthetic scene, it need not (the shipped
    // dictionaries are learned from real footage as well), but it must be far above GAP-TV and near OMP.
    assert!(pd > g + 2.0, "pnp-dict {pd} dB vs GAP-TV {g} dB");
    assert!(pd > o - 1.0, "pnp-dict {pd} dB vs OMP {o} dB");
    eprintln!(
        "GAP-TV {g:.2} dB, GAP-TV3 {t3:.2} dB, DeSCI {d:.2} dB, OMP {o:.2} dB, DeSCI from OMP {d_o:.2} dB"
    );
    assert!(t3 > g, "gap-tv3 {t3} dB vs gap-tv {g} dB");
    assert!(d > g, "desci {d} dB vs gap-tv {g} dB");
    assert!(d_o > o + 1.0, "desci from OMP {d_o} dB vs OMP {o} dB");
    // Bad settings: exit 2 naming the flag, and no output written.
    let out = dir.path().join("bad.npy");
    for (args, needle) in [
        (
            vec!["--solver", "desci", "--schedule", "25:0"],
            "--schedule",
        ),
        (vec!["--solver", "desci", "--schedule", "abc"], "--schedule"),
        (
            vec!["--solver", "desci", "--schedule", "300:5"],
            "--schedule",
        ),
        (
            vec!["--solver", "gap-tv", "--schedule", "25:5"],
            "--schedule",
        ),
        (
            vec!["--solver", "gap-tv3", "--temporal-weight=-1"],
            "--temporal-weight",
        ),
        (
            vec!["--solver", "omp", "--temporal-weight", "1"],
            "--temporal-weight",
        ),
        (vec!["--solver", "desci", "--preset", "slow"], "--preset"),
        (
            vec!["--solver", "desci", "--warm-start", "dct"],
            "--warm-start",
        ),
        (
            vec!["--solver", "omp", "--warm-start", "omp"],
            "--warm-start",
        ),
        (vec!["--solver", "gap-tv", "--dict", "d.npy"], "--dict"),
        (vec!["--solver", "desci", "--dict", "d.npy"], "--dict"),
        (vec!["--solver", "pnp-dict", "--stride", "0"], "--stride"),
        (
            vec!["--solver", "pnp-dict", "--schedule", "6:0"],
            "--schedule",
        ),
        (
            vec!["--solver", "pnp-dict", "--iterations", "5"],
            "--iterations",
        ),
    ] {
        let mut a = vec![
            "reconstruct",
            p(&coded),
            "--mask",
            p(&mask),
            "-q",
            "-o",
            p(&out),
        ];
        a.extend(args.iter());
        assert_error(&codedcam(&a), &[needle]);
        assert!(!out.exists(), "{args:?} left an output");
    }
}
