//! Video files through FFmpeg (feature `ffmpeg`): compare with the `ffmpeg` command's own grey output.
#![cfg(feature = "ffmpeg")]

mod common;
use codedcam_io::{Array, ErrorKind};
use common::assert_err;
use std::process::Command;

/// The tests make their clips with the `ffmpeg` command: with the feature on, its absence is a failure (it
/// was a silent skip, which counted as a pass), saying what to install.
fn have_ffmpeg() -> bool {
    let ok = Command::new("ffmpeg")
        .arg("-version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    assert!(
        ok,
        "the ffmpeg feature's tests need the ffmpeg command: apt-get install ffmpeg (with the -dev libraries)"
    );
    ok
}

#[test]
fn decoded_luma_matches_ffmpeg_gray() {
    if !have_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for (name, extra) in [
        ("clip.mp4", vec!["-pix_fmt", "yuv420p"]),
        ("clip.avi", vec!["-c:v", "mjpeg"]),
    ] {
        let clip = dir.path().join(name);
        let st = Command::new("ffmpeg")
            .args([
                "-v",
                "error",
                "-y",
                "-f",
                "lavfi",
                "-i",
                "testsrc=size=64x48:rate=10",
                "-frames:v",
                "12",
            ])
            .args(&extra)
            .arg(&clip)
            .status()
            .unwrap();
        assert!(st.success(), "ffmpeg could not make {name}");
        let raw = dir.path().join("gray.raw");
        let st = Command::new("ffmpeg")
            .args(["-v", "error", "-y", "-i"])
            .arg(&clip)
            .args(["-pix_fmt", "gray", "-f", "rawvideo"])
            .arg(&raw)
            .status()
            .unwrap();
        assert!(st.success());
        let want = std::fs::read(&raw).unwrap();
        let Array::U8(got) = codedcam_io::ffmpeg::read_video(&clip).unwrap() else {
            panic!("expected u8")
        };
        assert_eq!(got.shape(), &[12, 48, 64], "{name}");
        assert_eq!(want.len(), 12 * 48 * 64);
        let max_diff = got
            .iter()
            .zip(&want)
            .map(|(&a, &b)| (a as i32 - b as i32).abs())
            .max()
            .unwrap();
        assert!(
            max_diff <= 2,
            "{name}: luma differs from ffmpeg's gray output by up to {max_diff}"
        );
        // The frames are not trivially equal (the test pattern moves).
        assert_ne!(
            got.index_axis(ndarray::Axis(0), 0),
            got.index_axis(ndarray::Axis(0), 11)
        );
        // load_video divides by 255.
        let v = codedcam_io::load_video(&clip, None).unwrap();
        assert_eq!(v[[3, 10, 20]], got[[3, 10, 20]] as f32 / 255.0);
    }
}

#[test]
fn decoded_colour_matches_ffmpeg_rgb24() {
    if !have_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("clip.mp4");
    let st = Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-y",
            "-f",
            "lavfi",
            "-i",
            "testsrc=size=64x48:rate=10",
        ])
        .args(["-frames:v", "6", "-pix_fmt", "yuv444p"])
        .arg(&clip)
        .status()
        .unwrap();
    assert!(st.success(), "ffmpeg could not make clip.mp4");
    let raw = dir.path().join("rgb.raw");
    let st = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-i"])
        .arg(&clip)
        .args(["-pix_fmt", "rgb24", "-f", "rawvideo"])
        .arg(&raw)
        .status()
        .unwrap();
    assert!(st.success());
    let want = std::fs::read(&raw).unwrap();
    let Array::U8(got) = codedcam_io::ffmpeg::read_video_rgb(&clip).unwrap() else {
        panic!("expected u8")
    };
    assert_eq!(got.shape(), &[6, 48, 64, 3]);
    assert_eq!(want.len(), got.len());
    let max_diff = got
        .iter()
        .zip(&want)
        .map(|(&a, &b)| (a as i32 - b as i32).abs())
        .max()
        .unwrap();
    assert!(
        max_diff <= 2,
        "RGB differs from ffmpeg's rgb24 output by up to {max_diff}"
    );
    // The test pattern is coloured: the channels differ.
    assert!(got
        .lanes(ndarray::Axis(3))
        .into_iter()
        .any(|p| (p[0] as i32 - p[2] as i32).abs() > 50));
    // The colour loader divides by 255.
    let v = codedcam_io::colour::load_colour_video(&clip, None).unwrap();
    assert_eq!(v[[3, 10, 20, 1]], got[[3, 10, 20, 1]] as f32 / 255.0);
}

#[test]
fn corrupt_and_missing_video_files() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.mp4");
    std::fs::write(&bad, b"this is not a video file at all, just text").unwrap();
    assert_err(
        &codedcam_io::load_video(&bad, None).unwrap_err(),
        ErrorKind::Decoding,
        &bad,
    );
    let missing = dir.path().join("missing.mov");
    assert_err(
        &codedcam_io::ffmpeg::read_video(&missing).unwrap_err(),
        ErrorKind::Io,
        &missing,
    );
}
