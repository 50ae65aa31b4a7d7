//! The thin-out baseline: mask definition, reconstruction within the bilinear interpolation bound, errors.

use codedcam::baseline::thin_out::{reconstruct, ThinOut, ThinOutParams};
use codedcam::baseline::Interpolation;
use codedcam::sensing::CodedExposure;
use codedcam::shutter::Shutter;
use ndarray::{Array2, Array3};
use std::f64::consts::TAU;

/// The forward model of a binary mask, as every solver takes it.
fn op(mask: &Array3<u8>) -> CodedExposure {
    CodedExposure::from_binary(mask).unwrap()
}

// f(y, x) = 0.5 + A sin(ωy·y + φy) cos(ωx·x + φx)
const A: f64 = 0.3;
const WY: f64 = TAU / 40.0;
const WX: f64 = TAU / 32.0;
fn f(y: f64, x: f64) -> f64 {
    0.5 + A * (WY * y + 0.3).sin() * (WX * x + 0.7).cos()
}

#[test]
fn thin_out_mask_opens_each_pixel_in_its_cell_slot() {
    let t = ThinOut {
        frames: 12,
        factor_y: 2,
        factor_x: 3,
    };
    let m = t.generate(7, 8, 0).unwrap();
    for y in 0..7 {
        for x in 0..8 {
            let open: Vec<usize> = (0..12).filter(|&s| m[[s, y, x]] == 1).collect();
            let slot = (y % 2) * 3 + x % 3;
            assert_eq!(open, vec![2 * slot, 2 * slot + 1], "pixel ({y},{x})");
        }
    }
    // uneven slots (T not a multiple of K) still partition the frame
    let m = ThinOut {
        frames: 5,
        factor_y: 2,
        factor_x: 2,
    }
    .generate(4, 4, 0)
    .unwrap();
    let per_pixel = m.sum_axis(ndarray::Axis(0));
    assert_eq!(per_pixel.iter().map(|&v| v as usize).sum::<usize>(), 5 * 4);
}

/// Per-pixel bound on the error of bilinear interpolation with edge replication on a `ky × kx` lattice with
/// offset `(oy, ox)`: along each axis, `h²/8·max|f''|` between samples and `d·max|f'|` beyond the last sample
/// (distance `d`); the 2D error is at most the sum of the two axes' bounds (the 1D operators are averages).
fn bound_1d(p: usize, offset: usize, k: usize, n: usize, d1: f64, d2: f64) -> f64 {
    let last = offset + (n - 1 - offset) / k * k;
    if p < offset {
        (offset - p) as f64 * d1
    } else if p > last {
        (p - last) as f64 * d1
    } else if (p - offset).is_multiple_of(k) {
        0.0
    } else {
        (k * k) as f64 / 8.0 * d2
    }
}

fn check_smooth_static(ky: usize, kx: usize, r: usize) {
    let (h, w) = (64, 64);
    let t_count = ky * kx * r;
    let frame = Array2::from_shape_fn((h, w), |(y, x)| f(y as f64, x as f64) as f32);
    let video = Array3::from_shape_fn((t_count, h, w), |(_, y, x)| frame[[y, x]]);
    let shutter = ThinOut {
        frames: t_count,
        factor_y: ky,
        factor_x: kx,
    };
    let mask = shutter.generate(h, w, 0).unwrap();
    let coded = CodedExposure::from_binary(&mask)
        .unwrap()
        .apply(video.view())
        .unwrap();
    let (est, info) = reconstruct(&op(&mask), coded.view(), &ThinOutParams::default()).unwrap();
    assert_eq!((info.factor_y, info.factor_x), (ky, kx));
    assert_eq!(info.slot_frames.len(), ky * kx);
    let (dy1, dy2) = (A * WY, A * WY * WY);
    let (dx1, dx2) = (A * WX, A * WX * WX);
    let mut worst_ratio = 0.0f64;
    for t in 0..t_count {
        let slot = t / r;
        let (oy, ox) = (slot / kx, slot % kx);
        for y in 0..h {
            for x in 0..w {
                let bound =
                    bound_1d(y, oy, ky, h, dy1, dy2) + bound_1d(x, ox, kx, w, dx1, dx2) + 1e-5;
                let err = (est[[t, y, x]] as f64 - frame[[y, x]] as f64).abs();
                assert!(
                    err <= bound,
                    "{ky}x{kx}: t {t} ({y},{x}): error {err} > bound {bound}"
                );
                worst_ratio = worst_ratio.max(err / bound);
            }
        }
    }
    // the bound is not vacuous: somewhere the error is a sizeable part of it
    assert!(worst_ratio > 0.2, "worst error/bound ratio {worst_ratio}");
}

#[test]
fn thin_out_reproduces_a_smooth_static_scene_within_the_interpolation_bound() {
    check_smooth_static(2, 2, 2);
    check_smooth_static(3, 3, 1);
    check_smooth_static(1, 4, 1);
}

#[test]
fn thin_out_assigns_each_slot_its_own_time_average() {
    // brightness changes over time; each slot's samples are the mean over its sub-frames
    let (h, w, ky, kx, r) = (12, 12, 2, 2, 3);
    let t_count = ky * kx * r;
    let video = Array3::from_shape_fn((t_count, h, w), |(t, y, x)| {
        0.1 + 0.05 * t as f32 + 0.001 * (y * w + x) as f32
    });
    let mask = ThinOut {
        frames: t_count,
        factor_y: ky,
        factor_x: kx,
    }
    .generate(h, w, 0)
    .unwrap();
    let coded = CodedExposure::from_binary(&mask)
        .unwrap()
        .apply(video.view())
        .unwrap();
    let (est, _) = reconstruct(
        &op(&mask),
        coded.view(),
        &ThinOutParams {
            interpolation: Interpolation::Nearest,
        },
    )
    .unwrap();
    for t in 0..t_count {
        let slot = t / r;
        let (oy, ox) = (slot / kx, slot % kx);
        for y in (oy..h).step_by(ky) {
            for x in (ox..w).step_by(kx) {
                let mean: f32 = (slot * r..(slot + 1) * r)
                    .map(|s| video[[s, y, x]])
                    .sum::<f32>()
                    / r as f32;
                assert!((est[[t, y, x]] - mean).abs() < 1e-5, "t {t} ({y},{x})");
            }
        }
    }
}

#[test]
fn thin_out_errors() {
    let mask = ThinOut {
        frames: 4,
        factor_y: 2,
        factor_x: 2,
    }
    .generate(8, 8, 0)
    .unwrap();
    let p = ThinOutParams::default();
    // coded image of the wrong size
    assert!(reconstruct(&op(&mask), Array2::<f32>::zeros((8, 9)).view(), &p).is_err());
    // non-finite coded image
    let mut nan = Array2::<f32>::zeros((8, 8));
    nan[[1, 1]] = f32::NAN;
    assert!(reconstruct(&op(&mask), nan.view(), &p).is_err());
    // a pixel opening twice
    let mut twice = mask.clone();
    twice[[3, 0, 0]] = 1;
    let e = reconstruct(&op(&twice), Array2::<f32>::zeros((8, 8)).view(), &p).unwrap_err();
    assert!(e.to_string().contains("more than once"), "{e}");
    // a pixel that never opens
    let mut never = mask.clone();
    never[[0, 0, 0]] = 0;
    assert!(reconstruct(&op(&never), Array2::<f32>::zeros((8, 8)).view(), &p).is_err());
    // a global shutter is one slot: fine (K = 1); a random mask is not a thin-out mask
    let random = codedcam::baseline::p2c2::random_binary_mask(4, 8, 8, 0.5, 1).unwrap();
    assert!(reconstruct(&op(&random), Array2::<f32>::zeros((8, 8)).view(), &p).is_err());
    // bad shutter parameters
    assert!(ThinOut {
        frames: 3,
        factor_y: 2,
        factor_x: 2
    }
    .generate(8, 8, 0)
    .is_err());
    assert!(ThinOut {
        frames: 3,
        factor_y: 0,
        factor_x: 2
    }
    .generate(8, 8, 0)
    .is_err());
    assert!(ThinOut {
        frames: 4,
        factor_y: 2,
        factor_x: 2
    }
    .generate(0, 8, 0)
    .is_err());
}
