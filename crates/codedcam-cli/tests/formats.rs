//! File formats through the binary: MATLAB v7.3 inputs (feature `hdf5`; without it, a clear error) and TIFF
//! stacks as inputs and outputs. Broken files exit 2 with a message naming the file and write nothing.

mod common;
use common::{assert_error, codedcam, ok, p};
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../codedcam-io/tests/fixtures"
    ))
    .join(name)
}

fn npy_f32(path: &std::path::Path) -> ndarray::ArrayD<f32> {
    codedcam_io::load_array(path, None)
        .unwrap()
        .to_f32(codedcam_io::Scale::Raw)
}

#[test]
fn hostile_v73_files_exit_2_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim");
    let sim = |file: &PathBuf, var: Option<&str>| {
        let mut args = vec!["simulate", p(file), "--shutter", "global", "-o", p(&out)];
        if let Some(v) = var {
            args.extend(["--var", v]);
        }
        codedcam(&args)
    };
    let hostile = fixture("mat/v73_hostile.mat");
    let cut = dir.path().join("cut.mat");
    let bytes = std::fs::read(fixture("mat/v73_double_deflate.mat")).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let header_only = dir.path().join("header.mat");
    std::fs::write(&header_only, &bytes[..200]).unwrap();
    let cases: Vec<(PathBuf, Option<&str>, &str)> = vec![
        (hostile.clone(), Some("wrong"), "class uint8 but stores f64"),
        (hostile.clone(), Some("badlogical"), "holds 7"),
        (hostile.clone(), Some("strange"), "unknown"),
        (hostile.clone(), Some("huge"), "limit"),
        (fixture("mat/v73_huge.mat"), None, "limit"),
        (cut.clone(), Some("video"), "cut.mat"),
        (header_only.clone(), None, "truncated"),
    ];
    for (file, var, needle) in cases {
        let o = sim(&file, var);
        let name = file.file_name().unwrap().to_str().unwrap();
        if cfg!(feature = "hdf5") || needle == "truncated" {
            assert_error(&o, &[name, needle]);
        } else {
            assert_error(&o, &[name, "`hdf5`"]);
        }
        assert!(!out.exists(), "{name} {var:?}: no output for a failed run");
    }
}

#[cfg(feature = "hdf5")]
#[test]
fn a_v73_video_simulates_as_its_v5_twin() {
    let dir = tempfile::tempdir().unwrap();
    for (name, src) in [
        ("v5", "mat/v5_uint16.mat"),
        ("v73", "mat/v73_uint16_deflate.mat"),
    ] {
        let out = dir.path().join(name);
        ok(&codedcam(&[
            "simulate",
            p(&fixture(src)),
            "--shutter",
            "pixel-bump",
            "--bump",
            "2",
            "--patch",
            "2",
            "-o",
            p(&out),
        ]));
    }
    let (a, b) = (
        dir.path().join("v5/coded.npy"),
        dir.path().join("v73/coded.npy"),
    );
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(npy_f32(&a).iter().any(|&v| v > 0.0));
}

#[test]
fn tiff_inputs_and_outputs_match_npy() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n);
    for ext in ["npy", "tif"] {
        ok(&codedcam(&[
            "scene",
            "mix",
            "--frames",
            "9",
            "--height",
            "16",
            "--width",
            "20",
            "--seed",
            "3",
            "-o",
            p(&d(&format!("v.{ext}"))),
        ]));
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
            "2",
            "--seed",
            "4",
            "-o",
            p(&d(&format!("m.{ext}"))),
        ]));
    }
    assert_eq!(npy_f32(&d("v.tif")), npy_f32(&d("v.npy")));
    assert_eq!(
        codedcam_io::load_array(d("m.tif"), None).unwrap(),
        codedcam_io::load_array(d("m.npy"), None).unwrap(),
        "u8 mask"
    );
    // The TIFF video and mask simulate to exactly the capture the .npy ones give.
    for ext in ["npy", "tif"] {
        ok(&codedcam(&[
            "simulate",
            p(&d(&format!("v.{ext}"))),
            "--mask",
            p(&d(&format!("m.{ext}"))),
            "-o",
            p(&d(&format!("sim_{ext}"))),
        ]));
    }
    let coded = d("sim_npy/coded.npy");
    assert_eq!(
        std::fs::read(&coded).unwrap(),
        std::fs::read(d("sim_tif/coded.npy")).unwrap()
    );
    // A reconstruction written as TIFF holds the same floats as the .npy one.
    for ext in ["npy", "tif"] {
        ok(&codedcam(&[
            "reconstruct",
            p(&coded),
            "--mask",
            p(&d("m.tif")),
            "--solver",
            "gap-tv",
            "-q",
            "-o",
            p(&d(&format!("est.{ext}"))),
        ]));
    }
    let est = npy_f32(&d("est.npy"));
    assert_eq!(est.shape(), &[9, 16, 20]);
    assert_eq!(npy_f32(&d("est.tif")), est);
}

#[test]
fn broken_tiffs_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim");
    let cut = dir.path().join("cut.tif");
    let bytes = std::fs::read(fixture("tiff/u16_stack.tif")).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    for (file, needle) in [
        (fixture("tiff/bad_rgb.tif"), "greyscale"),
        (fixture("tiff/bad_huge.tif"), "limit"),
        (fixture("tiff/bad_two_sizes.tif"), "same size"),
        (cut, "cut.tif"),
    ] {
        let o = codedcam(&["simulate", p(&file), "--shutter", "global", "-o", p(&out)]);
        assert_error(&o, &[file.file_name().unwrap().to_str().unwrap(), needle]);
        assert!(!out.exists());
    }
}

/// The README's `codedcam simulate clip.mp4 ...` (feature `ffmpeg`): the truth it writes is the clip's luma,
/// exactly what the `ffmpeg` command decodes to grey (divided by 255).
#[cfg(feature = "ffmpeg")]
#[test]
fn simulate_reads_a_video_file() {
    use std::process::Command;
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("clip.mp4");
    let made = Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-y",
            "-f",
            "lavfi",
            "-i",
            "testsrc=size=64x48:rate=30",
            "-frames:v",
            "50",
        ])
        .args(["-pix_fmt", "yuv420p"])
        .arg(&clip)
        .status()
        .expect(
            "the ffmpeg command (Debian package ffmpeg) is needed by the ffmpeg feature's tests",
        );
    assert!(made.success());
    let raw = dir.path().join("grey.raw");
    let st = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-i"])
        .arg(&clip)
        .args(["-pix_fmt", "gray", "-f", "rawvideo"])
        .arg(&raw)
        .status()
        .unwrap();
    assert!(st.success());
    let grey = std::fs::read(&raw).unwrap();
    let sim = dir.path().join("sim");
    // Exactly the README's line.
    ok(&codedcam(&[
        "simulate",
        p(&clip),
        "--shutter",
        "pixel-bump",
        "--bump",
        "3",
        "--frames",
        "18",
        "--start",
        "30",
        "-o",
        p(&sim),
    ]));
    let truth = npy_f32(&sim.join("truth.npy"));
    assert_eq!(truth.shape(), &[18, 48, 64]);
    let frame = 48 * 64;
    let want: Vec<f32> = grey[30 * frame..48 * frame]
        .iter()
        .map(|&v| v as f32 / 255.0)
        .collect();
    assert_eq!(truth.as_slice().unwrap(), &want[..]);
    assert_eq!(npy_f32(&sim.join("coded.npy")).shape(), &[48, 64]);
}
