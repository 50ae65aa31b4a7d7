//! Colour (Bayer) capture through the `codedcam` binary: simulate, reconstruct, eval and scene with
//! `--bayer` / `--colour`, their outputs and their errors.

use ndarray::{Array3, Array4};
mod common;
use common::{assert_error, codedcam, ok, p};

fn eval_psnr(truth: &std::path::Path, est: &std::path::Path) -> f64 {
    let o = codedcam(&["eval", "--colour", "--json", p(truth), p(est)]);
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    v["psnr"].as_f64().unwrap()
}

#[test]
fn a_colour_round_trip_beats_its_floor_and_writes_colour_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    ok(&codedcam(&[
        "simulate",
        "scene:deform:9x48x48:3",
        "--bayer",
        "rggb",
        "--shutter",
        "pixel-bump",
        "--bump",
        "2",
        "--seed",
        "4",
        "-o",
        p(&sim),
    ]));
    let truth = codedcam_io::load_array(sim.join("truth.npy"), None).unwrap();
    assert_eq!(truth.shape(), &[9, 48, 48, 3]);
    let coded = codedcam_io::load_array(sim.join("coded.npy"), None).unwrap();
    assert_eq!(coded.shape(), &[48, 48]);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sim.join("simulate.json")).unwrap()).unwrap();
    assert_eq!(meta["bayer"], "rggb");

    let (est, frames, gif) = (
        dir.path().join("est.npy"),
        dir.path().join("frames"),
        dir.path().join("look.gif"),
    );
    ok(&codedcam(&[
        "reconstruct",
        p(&sim.join("coded.npy")),
        "--mask",
        p(&sim.join("mask.npy")),
        "--bayer",
        "rggb",
        "-q",
        "-o",
        p(&est),
        "--png-dir",
        p(&frames),
        "--gif",
        p(&gif),
    ]));
    let omp = eval_psnr(&sim.join("truth.npy"), &est);
    assert!(omp > 27.0, "OMP per plane: {omp:.2} dB");
    // The PNG frames are RGB and hold the estimate to 8 bits.
    let v: Array4<f32> = codedcam_io::load_array(&est, None)
        .unwrap()
        .to_f32(codedcam_io::Scale::Raw)
        .into_dimensionality()
        .unwrap();
    let back = codedcam_io::colour::read_frames(&frames).unwrap();
    assert_eq!(back.dim(), (9, 48, 48, 3));
    assert!(back
        .iter()
        .zip(v.iter())
        .all(|(a, b)| (a - b).abs() <= 0.5 / 255.0 + 1e-6));
    let g = std::fs::read(&gif).unwrap();
    assert_eq!(&g[..6], b"GIF89a");

    // The plain pipeline (GAP-TV per plane, bilinear) is well below.
    let plain = dir.path().join("plain.npy");
    ok(&codedcam(&[
        "reconstruct",
        p(&sim.join("coded.npy")),
        "--mask",
        p(&sim.join("mask.npy")),
        "--bayer",
        "rggb",
        "--solver",
        "gap-tv",
        "--colour-method",
        "planes",
        "--demosaic",
        "bilinear",
        "-q",
        "-o",
        p(&plain),
    ]));
    let gap = eval_psnr(&sim.join("truth.npy"), &plain);
    assert!(omp > gap + 3.0, "OMP {omp:.2} dB vs plain {gap:.2} dB");
}

#[test]
fn on_a_shifting_mask_the_default_colour_pipeline_with_omp_beats_the_plain_one_by_3_db() {
    // A CACTI shifting mask (one random half-open frame rolled right by t columns in sub-frame t), where
    // GAP-TV is at home: OMP per plane alone is about 2 dB above the plain pipeline, the joint refinement
    // (the default colour method) lifts it past 3 dB.
    let dir = tempfile::tempdir().unwrap();
    let (t, n) = (9, 64);
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let base: Vec<u8> = (0..n * n)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 63) as u8
        })
        .collect();
    let mask = Array3::from_shape_fn((t, n, n), |(k, y, x)| base[y * n + (x + n - k % n) % n]);
    let mask_path = dir.path().join("shift.npy");
    codedcam_io::save_npy(&mask_path, &mask).unwrap();
    let sim = dir.path().join("sim");
    ok(&codedcam(&[
        "simulate",
        "scene:rotate:9x64x64:11",
        "--bayer",
        "rggb",
        "--mask",
        p(&mask_path),
        "-o",
        p(&sim),
    ]));
    let run = |name: &str, flags: &[&str]| {
        let out = dir.path().join(format!("{name}.npy"));
        let (coded, m) = (sim.join("coded.npy"), sim.join("mask.npy"));
        let mut args = vec![
            "reconstruct",
            p(&coded),
            "--mask",
            p(&m),
            "--bayer",
            "rggb",
            "-q",
        ];
        args.extend_from_slice(flags);
        args.extend_from_slice(&["-o", p(&out)]);
        ok(&codedcam(&args));
        eval_psnr(&sim.join("truth.npy"), &out)
    };
    let plain = run(
        "plain",
        &[
            "--solver",
            "gap-tv",
            "--colour-method",
            "planes",
            "--demosaic",
            "bilinear",
        ],
    );
    let planes = run("planes", &["--solver", "omp", "--colour-method", "planes"]);
    let joint = run("joint", &["--solver", "omp"]);
    assert!(
        joint > plain + 3.0 && joint > planes + 1.0,
        "OMP joint {joint:.2} dB, OMP planes {planes:.2} dB, plain {plain:.2} dB"
    );
}

#[test]
fn colour_flags_refuse_bad_inputs_cleanly_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // An unknown pattern: clap names the flag.
    let o = codedcam(&[
        "simulate",
        "scene:mix:9x16x16",
        "--bayer",
        "rgb",
        "--shutter",
        "global",
        "-o",
        p(&out),
    ]);
    assert_error(&o, &["--bayer", "rggb"]);
    // A grey video with --bayer.
    let grey = dir.path().join("grey.npy");
    codedcam_io::save_npy(&grey, &Array3::<f32>::from_elem((9, 16, 16), 0.5)).unwrap();
    let o = codedcam(&[
        "simulate",
        p(&grey),
        "--bayer",
        "rggb",
        "--shutter",
        "global",
        "-o",
        p(&out),
    ]);
    assert_error(&o, &["--bayer", "grey video"]);
    // A colour video without --bayer.
    let colour = dir.path().join("colour.npy");
    codedcam_io::save_npy(&colour, &Array4::<u8>::from_elem((9, 16, 16, 3), 128)).unwrap();
    let o = codedcam(&["simulate", p(&colour), "--shutter", "global", "-o", p(&out)]);
    assert_error(&o, &["colour video", "--bayer"]);
    // An odd size cannot hold whole Bayer blocks.
    let o = codedcam(&[
        "simulate",
        "scene:mix:9x15x16",
        "--bayer",
        "bggr",
        "--shutter",
        "global",
        "-o",
        p(&out),
    ]);
    assert_error(&o, &["--bayer", "even"]);
    assert!(!out.exists(), "a failed simulate left {}", out.display());
    // eval --colour on grey videos; reconstruct flags that need --bayer.
    let o = codedcam(&["eval", "--colour", p(&grey), p(&grey)]);
    assert_error(&o, &["--colour", "grey video"]);
    let mask = dir.path().join("mask.npy");
    codedcam_io::save_npy(&mask, &Array3::<u8>::ones((9, 16, 16))).unwrap();
    let coded = dir.path().join("coded.npy");
    codedcam_io::save_npy(&coded, &ndarray::Array2::<f32>::ones((16, 16))).unwrap();
    let est = dir.path().join("est.npy");
    let o = codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "--demosaic",
        "bilinear",
        "-o",
        p(&est),
    ]);
    assert_error(&o, &["--bayer"]);
    let o = codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "--bayer",
        "grbg",
        "--demosaic",
        "cubic",
        "-o",
        p(&est),
    ]);
    assert_error(&o, &["--demosaic", "malvar"]);
    let tif = dir.path().join("est.tif");
    let o = codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "--bayer",
        "grbg",
        "-o",
        p(&tif),
    ]);
    assert_error(&o, &["--bayer", ".npy"]);
    assert!(!est.exists() && !tif.exists());
}

#[test]
fn colour_scenes_and_rgb_frame_folders_are_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("scene");
    ok(&codedcam(&[
        "scene",
        "occlusion",
        "--colour",
        "--frames",
        "4",
        "--height",
        "16",
        "--width",
        "20",
        "-o",
        p(&frames),
    ]));
    let npy = dir.path().join("scene.npy");
    ok(&codedcam(&[
        "scene",
        "occlusion",
        "--colour",
        "--frames",
        "4",
        "--height",
        "16",
        "--width",
        "20",
        "-o",
        p(&npy),
    ]));
    let exact = codedcam::scene::render_colour(codedcam::scene::SceneKind::Occlusion, 0, 4, 16, 20)
        .unwrap();
    let saved: Array4<f32> = codedcam_io::load_array(&npy, None)
        .unwrap()
        .to_f32(codedcam_io::Scale::Raw)
        .into_dimensionality()
        .unwrap();
    assert_eq!(saved, exact);
    // The RGB PNG folder is a colour video input: simulate reads it to 8 bits of the scene.
    let sim = dir.path().join("sim");
    ok(&codedcam(&[
        "simulate",
        p(&frames),
        "--bayer",
        "gbrg",
        "--shutter",
        "global",
        "-o",
        p(&sim),
    ]));
    let truth: Array4<f32> = codedcam_io::load_array(sim.join("truth.npy"), None)
        .unwrap()
        .to_f32(codedcam_io::Scale::Raw)
        .into_dimensionality()
        .unwrap();
    assert!(truth
        .iter()
        .zip(exact.iter())
        .all(|(a, b)| (a - b).abs() <= 0.5 / 255.0 + 1e-6));
    // A global shutter sums the mosaicked frames: the coded image's GBRG samples.
    let coded: ndarray::Array2<f32> =
        codedcam_io::load_coded(sim.join("coded.npy"), None, codedcam_io::Scale::Raw).unwrap();
    let want: f32 = (0..4).map(|t| truth[[t, 1, 0, 0]]).sum();
    assert!((coded[[1, 0]] - want).abs() < 1e-4, "red at (1, 0) in GBRG");
}
