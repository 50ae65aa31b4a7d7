//! The real coded images of the shared benchmark (`real/`, 8-bit CACTI captures, 512 × 512, 10 frames each)
//! through the raw-capture path: 8-bit → [0, 1] of full scale → dark subtraction and flat normalisation into
//! coded-image units. They come without a mask or calibration frames, so this shows loading and
//! normalisation, not reconstruction. Skips (saying so) when the shared data folder is absent.

use codedcam::prototype::{unit_from_u16, unit_from_u8, Photometric};
use ndarray::{Array2, Ix2, Ix3};
use std::path::PathBuf;

fn real_dir() -> Option<PathBuf> {
    let shared = match std::env::var_os("CODEDCAM_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared")),
    };
    let dir = shared.join("data/sci-benchmark/real");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("skipping: {} is absent", dir.display());
        None
    }
}

/// The 8-bit frames of a file, `(H, W)` each.
fn frames(file: &str) -> Vec<Array2<u8>> {
    let Some(dir) = real_dir() else { return vec![] };
    let a = codedcam_io::load_array(dir.join(file), Some("meas")).unwrap();
    let codedcam_io::Array::U8(a) = a else {
        panic!("{file}: expected uint8 data, got {:?}", a.dtype())
    };
    match a.ndim() {
        2 => vec![a.into_dimensionality::<Ix2>().unwrap()],
        3 => a
            .into_dimensionality::<Ix3>()
            .unwrap()
            .outer_iter()
            .map(|f| f.to_owned())
            .collect(),
        n => panic!("{file}: unexpected rank {n}"),
    }
}

#[test]
#[ignore = "needs ../shared/data"]
fn real_captures_load_and_normalise() {
    for (file, count) in [
        ("meas_hand_cr_10.mat", 4),
        ("meas_waterBalloon_cr_10.mat", 1),
    ] {
        let fr = frames(file);
        if fr.is_empty() {
            return;
        }
        assert_eq!(fr.len(), count, "{file}");
        for raw in &fr {
            assert_eq!(raw.dim(), (512, 512), "{file}");
            let unit = unit_from_u8(raw.view());
            // The same frame stored as 12- and 16-bit reads the same (the 8-bit values scaled up exactly).
            let as16 = unit_from_u16(raw.mapv(|v| v as u16 * 257).view(), 16).unwrap();
            assert!(unit
                .iter()
                .zip(as16.iter())
                .all(|(a, b)| (a - b).abs() < 1e-6));
            // No calibration frames come with these captures: take the frame's own minimum as the dark level
            // and its maximum as the white level (a uniform flat field).
            let (lo, hi) = raw
                .iter()
                .fold((255u8, 0u8), |(l, h), &v| (l.min(v), h.max(v)));
            assert!(
                hi > lo + 50,
                "{file}: a real capture has contrast ({lo}..{hi})"
            );
            let ph = Photometric::uniform(512, 512, lo as f32 / 255.0, hi as f32 / 255.0).unwrap();
            let y = ph.normalize_coded(unit.view(), 10).unwrap();
            for (&r, &v) in raw.iter().zip(y.iter()) {
                let want = 10.0 * (r as f64 - lo as f64) / (hi as f64 - lo as f64);
                assert!((v as f64 - want).abs() < 1e-4, "{file}: {v} vs {want}");
            }
            let (ymin, ymax) = y
                .iter()
                .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
            assert!(ymin.abs() < 1e-5 && (ymax - 10.0).abs() < 1e-4);
        }
    }
}
