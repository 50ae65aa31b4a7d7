//! End-to-end tests of the `codedcam` binary: exit codes, files written, and error messages.

use ndarray::{Array2, Array3};
use std::path::{Path, PathBuf};
mod common;
use common::{assert_error, codedcam, p, stderr};

fn write_video(dir: &Path, name: &str, t: usize, h: usize, w: usize) -> PathBuf {
    let v = Array3::from_shape_fn((t, h, w), |(t, y, x)| {
        ((t * 7 + y * 3 + x) % 23) as f32 / 22.0
    });
    let path = dir.join(name);
    codedcam_io::save_npy(&path, &v).unwrap();
    path
}

#[test]
fn mask_generate_then_check_passes_and_a_broken_mask_fails() {
    let dir = tempfile::tempdir().unwrap();
    let mask = dir.path().join("mask.npy");
    let o = codedcam(&[
        "mask",
        "generate",
        "pixel-bump",
        "--frames",
        "18",
        "--height",
        "30",
        "--width",
        "41",
        "--bump",
        "3",
        "--patch",
        "7",
        "--seed",
        "4",
        "-o",
        p(&mask),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = codedcam(&[
        "mask",
        "check",
        p(&mask),
        "--bump",
        "3",
        "--patch",
        "7",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["coverage"]["holds"], true);
    assert_eq!(report["shape"], serde_json::json!([18, 30, 41]));

    // Break one pixel: a second bump.
    let mut m = codedcam_io::load_mask(&mask, None).unwrap();
    let open: Vec<usize> = (0..18).filter(|&t| m[[t, 5, 6]] == 1).collect();
    let far = if open[0] > 5 { 0 } else { 17 };
    m[[far, 5, 6]] = 1;
    let broken = dir.path().join("broken.npy");
    codedcam_io::save_npy(&broken, &m).unwrap();
    let o = codedcam(&["mask", "check", p(&broken), "--bump", "3"]);
    assert_eq!(o.status.code(), Some(1));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("FAIL") && text.contains("(y, x) = (5, 6)"),
        "{text}"
    );

    // A file that is not a mask at all: exit 2, naming the file.
    let junk = dir.path().join("junk.npy");
    std::fs::write(&junk, b"\x93NUMPY garbage").unwrap();
    assert_error(&codedcam(&["mask", "check", p(&junk)]), &["junk.npy"]);
}

#[test]
fn simulate_without_noise_is_exactly_the_sum_of_open_subframes() {
    let dir = tempfile::tempdir().unwrap();
    let video = write_video(dir.path(), "video.npy", 20, 24, 30);
    let out = dir.path().join("sim");
    let o = codedcam(&[
        "simulate",
        p(&video),
        "--shutter",
        "pixel-bump",
        "--frames",
        "9",
        "--start",
        "3",
        "--bump",
        "2",
        "--seed",
        "5",
        "-o",
        p(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let coded: Array2<f32> =
        codedcam_io::load_coded(out.join("coded.npy"), None, codedcam_io::Scale::Raw).unwrap();
    let mask = codedcam_io::load_mask(out.join("mask.npy"), None).unwrap();
    let truth = codedcam_io::load_video(out.join("truth.npy"), None).unwrap();
    let source = codedcam_io::load_video(&video, None).unwrap();
    assert_eq!(truth, source.slice(ndarray::s![3..12, .., ..]));
    assert_eq!(mask.dim(), (9, 24, 30));
    for y in 0..24 {
        for x in 0..30 {
            let mut sum = 0.0f32;
            for t in 0..9 {
                if mask[[t, y, x]] == 1 {
                    sum += truth[[t, y, x]];
                }
            }
            assert_eq!(coded[[y, x]], sum, "pixel ({y}, {x})");
        }
    }
    assert!(out.join("coded.png").is_file() && out.join("simulate.json").is_file());
}

#[test]
fn the_same_seed_gives_byte_identical_files() {
    let dir = tempfile::tempdir().unwrap();
    let video = write_video(dir.path(), "video.npy", 9, 16, 16);
    let run = |name: &str, seed: &str| {
        let out = dir.path().join(name);
        let o = codedcam(&[
            "simulate",
            p(&video),
            "--shutter",
            "pixel-bump",
            "--bump",
            "2",
            "--seed",
            seed,
            "--read-noise",
            "4",
            "--read-noise-unit",
            "grey8",
            "--photons",
            "1000",
            "--bits",
            "10",
            "-o",
            p(&out),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        out
    };
    let (a, b, c) = (run("a", "1"), run("b", "1"), run("c", "2"));
    for f in ["coded.npy", "mask.npy", "truth.npy", "coded.png"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    assert_ne!(
        std::fs::read(a.join("coded.npy")).unwrap(),
        std::fs::read(c.join("coded.npy")).unwrap()
    );
    let m1 = dir.path().join("m1.npy");
    let m2 = dir.path().join("m2.npy");
    for m in [&m1, &m2] {
        let o = codedcam(&[
            "mask",
            "generate",
            "flutter",
            "--frames",
            "36",
            "--height",
            "4",
            "--width",
            "4",
            "-o",
            p(m),
        ]);
        assert!(o.status.success());
    }
    assert_eq!(std::fs::read(&m1).unwrap(), std::fs::read(&m2).unwrap());
}

#[test]
fn eval_json_has_the_documented_keys_and_agrees_with_itself() {
    let dir = tempfile::tempdir().unwrap();
    let truth = write_video(dir.path(), "truth.npy", 3, 20, 20);
    let est_arr = codedcam_io::load_video(&truth, None)
        .unwrap()
        .mapv(|v| (v * 0.9 + 0.05).min(1.0));
    let est = dir.path().join("est.npy");
    codedcam_io::save_npy(&est, &est_arr).unwrap();
    let o = codedcam(&["eval", p(&truth), p(&est), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in ["psnr", "ssim", "rmse", "per_frame"] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
    let frames = v["per_frame"].as_array().unwrap();
    assert_eq!(frames.len(), 3);
    let mean: f64 = frames
        .iter()
        .map(|f| f["psnr"].as_f64().unwrap())
        .sum::<f64>()
        / 3.0;
    assert!((mean - v["psnr"].as_f64().unwrap()).abs() < 1e-9);
    let o = codedcam(&["eval", p(&truth), p(&est)]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("mean"));
}

#[test]
fn truncated_or_corrupt_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let video = write_video(dir.path(), "video.npy", 9, 16, 16);
    let bytes = std::fs::read(&video).unwrap();
    let cut = dir.path().join("cut.npy");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = dir.path().join("o");
    assert_error(
        &codedcam(&["simulate", p(&cut), "--shutter", "global", "-o", p(&out)]),
        &["cut.npy", "truncated"],
    );
    assert!(!out.exists(), "no output folder for a failed run");

    let mat = dir.path().join("bad.mat");
    let mut m = b"MATLAB 5.0 MAT-file, Platform: GLNXA64".to_vec();
    m.resize(128, b' ');
    m.extend_from_slice(&[0, 1, b'I', b'M', 15, 0, 0, 0, 200, 0, 0, 0, 1, 2, 3]);
    std::fs::write(&mat, &m).unwrap();
    assert_error(
        &codedcam(&[
            "simulate",
            p(&mat),
            "--var",
            "orig",
            "--shutter",
            "global",
            "-o",
            p(&out),
        ]),
        &["bad.mat"],
    );

    let frames = dir.path().join("frames");
    std::fs::create_dir(&frames).unwrap();
    assert_error(
        &codedcam(&["simulate", p(&frames), "--shutter", "global", "-o", p(&out)]),
        &["frames"],
    );
    std::fs::write(frames.join("frame_000.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
    assert_error(
        &codedcam(&["simulate", p(&frames), "--shutter", "global", "-o", p(&out)]),
        &["frame_000.png"],
    );
}

#[test]
fn inconsistent_parameters_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let video = write_video(dir.path(), "video.npy", 9, 16, 16);
    let out = dir.path().join("o");
    let sim = |extra: &[&str]| {
        let mut args = vec!["simulate", p(&video), "-o", p(&out)];
        args.extend_from_slice(extra);
        codedcam(&args)
    };
    assert_error(
        &sim(&["--shutter", "pixel-bump", "--frames", "12"]),
        &["--frames 12", "9 frames"],
    );
    assert_error(
        &sim(&["--shutter", "pixel-bump", "--bump", "10"]),
        &["bump", "1..=9"],
    );
    assert_error(&sim(&["--shutter", "pixel-bump", "--bump", "0"]), &["bump"]);
    assert_error(
        &sim(&["--shutter", "pixel-bump", "--bump", "1", "--patch", "2"]),
        &["M*M*L >= T"],
    );

    let mask = dir.path().join("mask.npy");
    codedcam_io::save_npy(&mask, &Array3::<u8>::ones((9, 16, 15))).unwrap();
    assert_error(&sim(&["--mask", p(&mask)]), &["--mask", "(9, 16, 15)"]);

    let mut nan = codedcam_io::load_video(&video, None).unwrap();
    nan[[4, 3, 2]] = f32::NAN;
    let nan_path = dir.path().join("nan.npy");
    codedcam_io::save_npy(&nan_path, &nan).unwrap();
    assert_error(
        &codedcam(&[
            "simulate",
            p(&nan_path),
            "--shutter",
            "global",
            "-o",
            p(&out),
        ]),
        &["nan.npy"],
    );
    assert!(!out.exists());
}

/// `CODEDCAM_KERNEL` forces a correlation kernel: every kernel the processor supports reconstructs (the FMA
/// kernels byte-identically to the default), an unknown name or one the processor lacks is a clear error
/// (exit 2) that writes nothing.
#[test]
fn codedcam_kernel_forces_a_kernel_and_a_bad_one_is_an_error() {
    use codedcam::cpu::Kernel;
    let dir = tempfile::tempdir().unwrap();
    let video = write_video(dir.path(), "video.npy", 9, 20, 24);
    let sim = dir.path().join("sim");
    let o = codedcam(&[
        "simulate",
        p(&video),
        "--shutter",
        "pixel-bump",
        "-o",
        p(&sim),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let run = |kernel: &str, out: &Path| {
        std::process::Command::new(env!("CARGO_BIN_EXE_codedcam"))
            .env("CODEDCAM_KERNEL", kernel)
            .args([
                "reconstruct",
                p(&sim.join("coded.npy")),
                "--mask",
                p(&sim.join("mask.npy")),
                "-q",
                "-o",
                p(out),
            ])
            .output()
            .expect("run codedcam")
    };
    let default = dir.path().join("default.npy");
    let o = run("", &default);
    assert!(o.status.success(), "{}", stderr(&o));
    let want = std::fs::read(&default).unwrap();
    for k in Kernel::ALL {
        let out = dir.path().join(format!("{k}.npy"));
        let o = run(k.name(), &out);
        if k.is_supported() {
            assert!(o.status.success(), "{k}: {}", stderr(&o));
            if k != Kernel::Portable {
                assert_eq!(
                    std::fs::read(&out).unwrap(),
                    want,
                    "{k} differs from the default"
                );
            }
        } else {
            assert_error(&o, &["CODEDCAM_KERNEL", k.name(), k.needs()]);
            assert!(!out.exists(), "{k}: output written despite the error");
        }
    }
    let out = dir.path().join("bogus.npy");
    assert_error(
        &run("sse9", &out),
        &[
            "CODEDCAM_KERNEL",
            "portable, avx2, avx512, vnni, fp16",
            "sse9",
        ],
    );
    assert!(!out.exists());
}

#[test]
fn simulate_stack_of_a_long_video_is_the_capture_of_each_group_of_t_frames() {
    let dir = tempfile::tempdir().unwrap();
    // 2 + 4·9 + 5 frames: from --start 2, four coded images of T = 9 and 5 frames left out.
    let video = write_video(dir.path(), "long.npy", 43, 20, 22);
    let sim = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "simulate",
            p(&video),
            "--shutter",
            "pixel-bump",
            "--frames",
            "9",
            "--bump",
            "3",
            "--seed",
            "4",
        ];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", p(out)]);
        codedcam(&args)
    };
    let stack_dir = dir.path().join("stack");
    let o = sim(&stack_dir, &["--start", "2", "--stack"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("5 frame(s)"), "{}", stderr(&o));
    let stack = codedcam_io::load_array(stack_dir.join("coded.npy"), None).unwrap();
    assert_eq!(stack.shape(), &[4, 20, 22]);
    let truth = codedcam_io::load_video(stack_dir.join("truth.npy"), None).unwrap();
    assert_eq!(truth.dim(), (36, 20, 22));
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(stack_dir.join("simulate.json")).unwrap())
            .unwrap();
    assert_eq!(
        (meta["images"].as_u64(), meta["frames_left_out"].as_u64()),
        (Some(4), Some(5))
    );
    for i in 0..4 {
        let alone = dir.path().join(format!("alone{i}"));
        let start = (2 + 9 * i).to_string();
        let o = sim(&alone, &["--start", &start]);
        assert!(o.status.success(), "{}", stderr(&o));
        let want = codedcam_io::load_coded(alone.join("coded.npy"), None, codedcam_io::Scale::Raw)
            .unwrap();
        let got = codedcam_io::inputs::load_coded_image(stack_dir.join("coded.npy"), None, Some(i))
            .unwrap();
        assert_eq!(got, want, "coded image {i}");
        assert_eq!(
            std::fs::read(alone.join("mask.npy")).unwrap(),
            std::fs::read(stack_dir.join("mask.npy")).unwrap(),
            "one mask for every image"
        );
    }
    // With read noise, the images' noise is independent (a static scene gives different images) and the
    // first image is still the capture of its frames alone.
    let still = dir.path().join("still.npy");
    codedcam_io::save_npy(&still, &Array3::<f32>::from_elem((18, 16, 16), 0.5)).unwrap();
    let noisy = |out: &Path, stack: bool| {
        let mut args = vec![
            "simulate",
            p(&still),
            "--shutter",
            "global",
            "--frames",
            "9",
            "--read-noise",
            "0.05",
        ];
        if stack {
            args.push("--stack");
        }
        args.extend_from_slice(&["-o", p(out)]);
        let o = codedcam(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    noisy(&dir.path().join("ns"), true);
    noisy(&dir.path().join("n1"), false);
    let image = |i| {
        codedcam_io::inputs::load_coded_image(dir.path().join("ns/coded.npy"), None, Some(i))
            .unwrap()
    };
    let single = codedcam_io::load_coded(
        dir.path().join("n1/coded.npy"),
        None,
        codedcam_io::Scale::Raw,
    )
    .unwrap();
    assert_eq!(image(0), single);
    assert_ne!(image(0), image(1));
    // --stack needs T; a video shorter than one group is refused; nothing is written.
    let refused = dir.path().join("refused");
    let o = codedcam(&[
        "simulate",
        p(&video),
        "--shutter",
        "global",
        "--stack",
        "-o",
        p(&refused),
    ]);
    assert_error(&o, &["--stack", "--frames"]);
    let o = sim(&refused, &["--start", "40", "--stack"]);
    assert_error(&o, &["--stack", "only 43 frames"]);
    assert!(!refused.exists());
}

#[test]
fn bench_reconstruct_compares_kernels_in_one_run_and_checks_their_outputs() {
    use codedcam::cpu::Kernel;
    let best = Kernel::best().to_string();
    let list = format!("portable,{best}");
    let small = [
        "bench",
        "reconstruct",
        "--width",
        "24",
        "--height",
        "20",
        "--frames",
        "8",
        "--atoms",
        "100",
        "--bump",
        "2",
        "--no-peak",
        "--threads",
        "2",
    ];
    let mut args = small.to_vec();
    args.extend_from_slice(&["--kernels", &list, "--rounds", "2"]);
    let o = codedcam(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    for round in 1..=2 {
        for k in ["portable", best.as_str()] {
            assert!(out.contains(&format!("round {round}, {k}: ")), "{out}");
        }
    }
    assert!(out.contains("  portable: best "), "{out}");
    assert!(out.contains(&format!("  {best}: best ")), "{out}");
    assert!(out.contains("1.00x the portable kernel's median"), "{out}");
    assert!(
        out.contains("outputs: bitwise equal across kernels and rounds"),
        "{out}"
    );
    let mut zero = small.to_vec();
    zero.extend_from_slice(&["--rounds", "0"]);
    assert_error(&codedcam(&zero), &["--rounds", "1..=1000"]);
    let mut bad = small.to_vec();
    bad.extend_from_slice(&["--kernels", "portable,sse"]);
    assert_error(&codedcam(&bad), &["--kernels", "sse"]);
    if let Some(k) = Kernel::ALL.into_iter().find(|k| !k.is_supported()) {
        let name = k.to_string();
        let mut missing = small.to_vec();
        missing.extend_from_slice(&["--kernels", &name]);
        assert_error(
            &codedcam(&missing),
            &["--kernels", "which this processor lacks", &name],
        );
    }
}
