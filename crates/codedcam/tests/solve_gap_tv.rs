//! GAP-TV: the published figures on the shared SCI benchmark, convergence on a synthetic case,
//! determinism, parameter validation.

use codedcam::sensing::CodedExposure;
use codedcam::solve::{gap_tv, GapTvParams, IterationReport, TvDenoiser};
use ndarray::{s, Array2, Array3, ArrayView2, ShapeBuilder};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use std::sync::Mutex;

fn data_dir() -> PathBuf {
    match std::env::var_os("CODEDCAM_SHARED") {
        Some(p) => PathBuf::from(p).join("data/sci-benchmark"),
        None => PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/data/sci-benchmark"
        )),
    }
}

fn read_npy3<T: npyz::Deserialize>(p: &std::path::Path) -> (Vec<usize>, Vec<T>) {
    let bytes = std::fs::read(p).unwrap();
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
    let shape: Vec<usize> = npy.shape().iter().map(|&v| v as usize).collect();
    (shape, npy.into_vec().unwrap())
}

/// PSNR with peak 1 of one frame (independent of the library's metric module).
fn psnr(a: ArrayView2<f32>, b: ArrayView2<f32>) -> f64 {
    let mse = a
        .iter()
        .zip(b.iter())
        .map(|(x, y)| ((x - y) as f64).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    10.0 * (1.0 / mse).log10()
}

/// Mean PSNR of each coded image of a scene (8 frames each), and the time for all of them.
fn scene_psnrs(scene: &str, p: &GapTvParams) -> Option<(Vec<f64>, f64)> {
    let dir = data_dir().join(scene);
    if !dir.join("meas.npy").exists() {
        return None;
    }
    let (so, orig) = read_npy3::<u8>(&dir.join("orig.npy"));
    let orig = Array3::from_shape_vec((so[0], so[1], so[2]), orig)
        .unwrap()
        .mapv(|v| v as f32 / 255.0);
    let (sm, mask) = read_npy3::<u8>(&dir.join("mask.npy"));
    let mask = Array3::from_shape_vec((sm[0], sm[1], sm[2]), mask).unwrap();
    let (sy, meas) = read_npy3::<f32>(&dir.join("meas.npy"));
    let meas = Array3::from_shape_vec((sy[0], sy[1], sy[2]), meas).unwrap();
    let op = CodedExposure::from_binary(&mask).unwrap();
    let t = sm[0];
    let start = std::time::Instant::now();
    let mut per_image = Vec::new();
    for k in 0..sy[0] {
        let (x, info) = gap_tv::reconstruct(&op, meas.slice(s![k, .., ..]), p, None).unwrap();
        assert!(
            info.residual < 0.05,
            "{scene} #{k}: residual {}",
            info.residual
        );
        let mean = (0..t)
            .map(|f| psnr(x.slice(s![f, .., ..]), orig.slice(s![t * k + f, .., ..])))
            .sum::<f64>()
            / t as f64;
        per_image.push(mean);
    }
    assert_eq!(per_image.len(), 5);
    Some((per_image, start.elapsed().as_secs_f64()))
}

/// Published GAP-TV figures (PSNR, dB) on the shared benchmark. The public script that produces them
/// (PnP-SCI_python's `pnp_sci_video_grayscale_benchmark.py`) reconstructs only the first coded image of
/// `runner40` and `drop40` (`allnframes = [.., 1, 1, ..]`), so they are figures of its 8 frames.
const PUBLISHED: [(&str, f64); 2] = [("drop", 34.50), ("runner", 30.13)];

fn skip_note() {
    println!(
        "shared benchmark data not found under {}: skipping",
        data_dir().display()
    );
}

/// The published protocol (the first coded image of each scene): both scenes within 0.5 dB of the published
/// figures with the default parameters (measured: drop 35.08 dB, runner 29.92 dB).
#[test]
#[ignore = "needs ../shared/data"]
fn gap_tv_reaches_the_published_figures_on_their_protocol() {
    let p = GapTvParams::default();
    for (scene, published) in PUBLISHED {
        let Some((per_image, secs)) = scene_psnrs(scene, &p) else {
            return skip_note();
        };
        println!(
            "GAP-TV {scene}: first coded image {:.2} dB (published {published}), all five {:?}, {secs:.1} s",
            per_image[0], per_image
        );
        assert!(
            per_image[0] >= published - 0.5,
            "{scene}: {:.2} dB < published {published} - 0.5",
            per_image[0]
        );
    }
}

/// All five coded images (40 frames): drop stays within 0.5 dB of the published figure (34.53 dB); runner's
/// later coded images are harder (28.9–29.9 dB, mean 29.51 dB), so it is held to a regression bound.
#[test]
#[ignore = "needs ../shared/data"]
fn gap_tv_on_all_coded_images_of_the_shared_benchmark() {
    let p = GapTvParams::default();
    for (scene, bound) in [("drop", 34.0), ("runner", 29.4)] {
        let Some((per_image, _)) = scene_psnrs(scene, &p) else {
            return skip_note();
        };
        let mean = per_image.iter().sum::<f64>() / per_image.len() as f64;
        println!("GAP-TV {scene}: all 40 frames {mean:.2} dB");
        assert!(mean >= bound, "{scene}: {mean:.2} dB < {bound}");
    }
}

fn smooth_video(t: usize, h: usize, w: usize) -> Array3<f32> {
    // A bright square moving right over a gradient.
    Array3::from_shape_fn((t, h, w), |(ti, y, x)| {
        let bg = 0.2 + 0.3 * (y as f32 / h as f32);
        let inside = (8..20).contains(&y) && (4 + 2 * ti..16 + 2 * ti).contains(&x);
        if inside {
            0.9
        } else {
            bg
        }
    })
}

fn random_mask(t: usize, h: usize, w: usize, seed: u64) -> Array3<u8> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    Array3::from_shape_simple_fn((t, h, w), || r.random::<bool>() as u8)
}

#[test]
fn gap_tv_converges_on_a_synthetic_case() {
    let (t, h, w) = (6, 32, 40);
    let truth = smooth_video(t, h, w);
    let op = CodedExposure::from_binary(&random_mask(t, h, w, 5)).unwrap();
    let y = op.apply(truth.view()).unwrap();
    let reports = Mutex::new(Vec::<IterationReport>::new());
    let obs = |r: IterationReport| reports.lock().unwrap().push(r);
    for denoiser in [TvDenoiser::Clipping, TvDenoiser::Chambolle] {
        reports.lock().unwrap().clear();
        // A weight that decreases to a small value, so that the data term wins in the end.
        let p = GapTvParams {
            iterations: 60,
            denoiser,
            tv_weight: 0.1,
            tv_weight_final: 0.01,
            ..GapTvParams::default()
        };
        let (x, info) = gap_tv::reconstruct(&op, y.view(), &p, Some(&obs)).unwrap();
        let r = reports.lock().unwrap().clone();
        assert_eq!(r.len(), 60);
        assert!(r.windows(2).all(|w| w[1].iteration == w[0].iteration + 1));
        // The residual falls by a large factor and the late residuals are far below the early ones.
        let early = r[1].residual;
        let late = r[59].residual;
        assert!(
            late < early / 5.0,
            "{denoiser:?}: residual {early} -> {late}"
        );
        let rising = r
            .windows(2)
            .skip(5)
            .filter(|w| w[1].residual > w[0].residual * 1.05)
            .count();
        assert!(rising <= 5, "{denoiser:?}: residual rose {rising} times");
        assert!(
            info.residual < 0.02,
            "{denoiser:?}: final residual {}",
            info.residual
        );
        // And the estimate is close to the truth (the back-projection Φᵀy alone is far worse).
        let mean_psnr = |v: &Array3<f32>| {
            (0..t)
                .map(|f| psnr(v.slice(s![f, .., ..]), truth.slice(s![f, .., ..])))
                .sum::<f64>()
                / t as f64
        };
        let x0 = op.adjoint(y.view()).unwrap();
        assert!(
            mean_psnr(&x) > mean_psnr(&x0) + 10.0,
            "{denoiser:?}: {} vs {}",
            mean_psnr(&x),
            mean_psnr(&x0)
        );
        assert!(mean_psnr(&x) > 20.0, "{denoiser:?}: {}", mean_psnr(&x));
    }
}

#[test]
fn gap_tv_is_bitwise_identical_for_any_thread_count() {
    let (t, h, w) = (5, 24, 24);
    let op = CodedExposure::from_binary(&random_mask(t, h, w, 9)).unwrap();
    let y = op.apply(smooth_video(t, h, w).view()).unwrap();
    // With the denoiser's duals reset at every call (one scratch per worker thread) and carried over (one
    // per sub-frame), with and without an observer (whose residuals are summed in fixed bands).
    for warm in [false, true] {
        let run = |threads| {
            let p = GapTvParams {
                iterations: 15,
                threads: Some(threads),
                tv_warm_start: warm,
                ..GapTvParams::default()
            };
            let residuals = Mutex::new(Vec::new());
            let obs = |r: IterationReport| residuals.lock().unwrap().push(r.residual.to_bits());
            let with = gap_tv::reconstruct(&op, y.view(), &p, Some(&obs))
                .unwrap()
                .0;
            let without = gap_tv::reconstruct(&op, y.view(), &p, None).unwrap().0;
            assert_eq!(with, without, "the observer changed the estimate");
            (with.mapv(f32::to_bits), residuals.into_inner().unwrap())
        };
        let one = run(1);
        assert_eq!(one.1.len(), 15);
        assert_eq!(one, run(2), "warm start {warm}");
        assert_eq!(one, run(3), "warm start {warm}");
        assert_eq!(one, run(4), "warm start {warm}");
    }
}

#[test]
fn gap_tv_into_a_strided_buffer_equals_the_contiguous_result() {
    // The iterations run in a standard-layout output itself, and in a buffer of their own otherwise.
    let (t, h, w) = (4, 20, 18);
    let op = CodedExposure::from_binary(&random_mask(t, h, w, 3)).unwrap();
    let y = op.apply(smooth_video(t, h, w).view()).unwrap();
    let p = GapTvParams {
        iterations: 8,
        ..GapTvParams::default()
    };
    let (want, _) = gap_tv::reconstruct(&op, y.view(), &p, None).unwrap();
    let mut big = Array3::<f32>::from_elem((t, h, 2 * w), -7.0);
    gap_tv::reconstruct_into(&op, y.view(), &p, None, big.slice_mut(s![.., .., ..;2])).unwrap();
    assert_eq!(big.slice(s![.., .., ..;2]), want);
    assert!(big.slice(s![.., .., 1..;2]).iter().all(|&v| v == -7.0));
    let mut fortran = Array3::<f32>::zeros((t, h, w).f());
    gap_tv::reconstruct_into(&op, y.view(), &p, None, fortran.view_mut()).unwrap();
    assert_eq!(fortran, want);
}

#[test]
fn gap_tv_rejects_bad_parameters_and_shapes() {
    let op = CodedExposure::from_binary(&random_mask(3, 8, 8, 1)).unwrap();
    let y = Array2::<f32>::zeros((8, 8));
    for p in [
        GapTvParams {
            iterations: 0,
            ..Default::default()
        },
        GapTvParams {
            step: 0.0,
            ..Default::default()
        },
        GapTvParams {
            tv_weight: -1.0,
            ..Default::default()
        },
        GapTvParams {
            tv_iterations: 0,
            ..Default::default()
        },
        GapTvParams {
            tv_weight: f32::NAN,
            ..Default::default()
        },
    ] {
        assert!(
            gap_tv::reconstruct(&op, y.view(), &p, None).is_err(),
            "{p:?}"
        );
    }
    let y2 = Array2::<f32>::zeros((8, 9));
    assert!(gap_tv::reconstruct(&op, y2.view(), &GapTvParams::default(), None).is_err());
    let mut yn = y.clone();
    yn[[0, 0]] = f32::INFINITY;
    assert!(gap_tv::reconstruct(&op, yn.view(), &GapTvParams::default(), None).is_err());
}
