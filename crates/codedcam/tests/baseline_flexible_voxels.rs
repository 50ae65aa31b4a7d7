//! Flexible voxels: a static scene is reproduced exactly, motion gets finer time resolution, errors.

use codedcam::baseline::flexible_voxels::{reconstruct, FlexibleVoxelsParams};
use codedcam::baseline::thin_out::ThinOut;
use codedcam::scene::{render, SceneKind};
use codedcam::sensing::CodedExposure;
use codedcam::shutter::{Grid, Shutter};
use ndarray::{Array2, Array3, Axis};

/// The forward model of a binary mask, as every solver takes it.
fn op(mask: &Array3<u8>) -> CodedExposure {
    CodedExposure::from_binary(mask).unwrap()
}

fn static_video(frame: &Array2<f32>, t_count: usize) -> Array3<f32> {
    let (h, w) = frame.dim();
    Array3::from_shape_fn((t_count, h, w), |(_, y, x)| frame[[y, x]])
}

fn check_static(t_count: usize, block: usize) {
    let (h, w) = (64, 64);
    let scene = render(SceneKind::Translate, 5, 1, h, w).unwrap();
    let frame = scene.index_axis(Axis(0), 0).to_owned();
    let video = static_video(&frame, t_count);
    let mask = Grid {
        frames: t_count,
        block,
    }
    .generate(h, w, 0)
    .unwrap();
    let coded = CodedExposure::from_binary(&mask)
        .unwrap()
        .apply(video.view())
        .unwrap();
    let (est, info) =
        reconstruct(&op(&mask), coded.view(), &FlexibleVoxelsParams::default()).unwrap();
    assert_eq!(info.block, block);
    assert_eq!(info.interpretations.first(), Some(&1));
    assert_eq!(info.interpretations.last(), Some(&(block * block)));
    assert_eq!(
        info.pixels_with(1),
        h * w,
        "T {t_count}, b {block}: every static pixel should get n = 1"
    );
    for t in 0..t_count {
        for y in 0..h {
            for x in 0..w {
                let e = (est[[t, y, x]] - frame[[y, x]]).abs();
                assert!(
                    e < 1e-5,
                    "T {t_count}, b {block}: t {t} ({y},{x}) error {e}"
                );
            }
        }
    }
}

#[test]
fn flexible_voxels_reproduce_a_static_scene_exactly() {
    check_static(9, 3);
    check_static(18, 3);
    check_static(16, 4);
    // T not a multiple of b²: slots of 1 and 2 sub-frames, normalised per pixel
    check_static(13, 3);
}

#[test]
fn flexible_voxels_give_moving_regions_more_sub_frames() {
    // left half: a still texture; right half: the texture translating 1 px per sub-frame (1 px per slot)
    let (h, w, t_count) = (64, 64, 9);
    let scene = render(SceneKind::Translate, 3, 1, h, w + 16).unwrap();
    let tex = scene.index_axis(Axis(0), 0).to_owned();
    let video = Array3::from_shape_fn((t_count, h, w), |(t, y, x)| {
        if x < w / 2 {
            tex[[y, x]]
        } else {
            tex[[y, x + t]]
        }
    });
    let mask = Grid {
        frames: t_count,
        block: 3,
    }
    .generate(h, w, 0)
    .unwrap();
    let coded = CodedExposure::from_binary(&mask)
        .unwrap()
        .apply(video.view())
        .unwrap();
    let (_, info) =
        reconstruct(&op(&mask), coded.view(), &FlexibleVoxelsParams::default()).unwrap();
    let mean_label = |x0: usize, x1: usize| {
        let mut s = 0usize;
        let mut n = 0usize;
        for y in 8..h - 8 {
            for x in x0..x1 {
                s += info.labels[[y, x]];
                n += 1;
            }
        }
        s as f64 / n as f64
    };
    let still = mean_label(4, w / 2 - 8);
    let moving = mean_label(w / 2 + 8, w - 4);
    assert!(still < 1.5, "still region mean n = {still}");
    assert!(moving > 5.0, "moving region mean n = {moving}");
    // the true speed is 1 px per slot; the flow's raised Tikhonov term (1e-3) shrinks it somewhat on this
    // pre-filtered texture, and the still half must read as still
    let median = |x0: usize, x1: usize| {
        let mut v: Vec<f32> = info
            .speed
            .slice(ndarray::s![8..h - 8, x0..x1])
            .iter()
            .copied()
            .collect();
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    };
    let (v_still, v_moving) = (median(4, w / 2 - 8), median(w / 2 + 8, w - 4));
    assert!(
        (0.6..1.15).contains(&v_moving),
        "median speed in the moving region {v_moving}"
    );
    assert!(v_still < 0.1, "median speed in the still region {v_still}");
}

#[test]
fn flexible_voxels_are_deterministic_across_thread_counts() {
    let (h, w) = (48, 48);
    let video = render(SceneKind::Mix, 1, 9, h, w).unwrap();
    let mask = Grid {
        frames: 9,
        block: 3,
    }
    .generate(h, w, 0)
    .unwrap();
    let coded = CodedExposure::from_binary(&mask)
        .unwrap()
        .apply(video.view())
        .unwrap();
    let p = FlexibleVoxelsParams::default();
    let a = reconstruct(&op(&mask), coded.view(), &p).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = pool.install(|| reconstruct(&op(&mask), coded.view(), &p).unwrap());
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, b.1);
}

#[test]
fn flexible_voxels_errors() {
    let p = FlexibleVoxelsParams::default();
    let mask = Grid {
        frames: 9,
        block: 3,
    }
    .generate(12, 12, 0)
    .unwrap();
    let zeros = Array2::<f32>::zeros((12, 12));
    assert!(reconstruct(&op(&mask), Array2::<f32>::zeros((12, 11)).view(), &p).is_err());
    // a thin-out mask with a 2 x 3 cell is not a square grid
    let thin = ThinOut {
        frames: 6,
        factor_y: 2,
        factor_x: 3,
    }
    .generate(12, 12, 0)
    .unwrap();
    let e = reconstruct(&op(&thin), zeros.view(), &p).unwrap_err();
    assert!(e.to_string().contains("square"), "{e}");
    // a random mask has pixels opening several times
    let random = codedcam::baseline::p2c2::random_binary_mask(9, 12, 12, 0.5, 2).unwrap();
    assert!(reconstruct(&op(&random), zeros.view(), &p).is_err());
    // an image smaller than one block
    let small = Grid {
        frames: 9,
        block: 3,
    }
    .generate(2, 12, 0)
    .unwrap();
    assert!(reconstruct(&op(&small), Array2::<f32>::zeros((2, 12)).view(), &p).is_err());
    // bad parameters
    let bad = FlexibleVoxelsParams {
        prefilter: Some(f32::NAN),
        ..Default::default()
    };
    assert!(reconstruct(&op(&mask), zeros.view(), &bad).is_err());
    let mut bad = FlexibleVoxelsParams::default();
    bad.flow.levels = 0;
    assert!(reconstruct(&op(&mask), zeros.view(), &bad).is_err());
}
