//! Tests of `codedcam::metric` against independent references:
//!
//! * scikit-image SSIM and numpy PSNR / RMSE, precomputed by `tests/fixtures/make_metric_fixtures.py` on small
//!   committed image pairs, and on frames of the shared `drop` benchmark scene (numbers only; skipped, saying so,
//!   when the shared data is absent);
//! * straightforward re-computations written in this file;
//! * properties that could fail: SSIM(x, x) = 1, symmetry, Jensen's inequality, error cases, JSON shape, thread
//!   independence.

use codedcam::metric::{
    evaluate, mse_frame, psnr, psnr_frame, rmse, rmse_frame, ssim, ssim_frame, ssim_map, EvalReport,
};
use codedcam::Error;
use ndarray::{s, Array2, Array3, ArrayView2, Axis};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use std::path::{Path, PathBuf};

const SSIM_TOL: f64 = 1e-4; // the contract: agreement with scikit-image
const SSIM_TOL_TIGHT: f64 = 1e-10; // what double precision on both sides actually gives
const PSNR_TOL_DB: f64 = 1e-6;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("fixtures")
        .join(name)
}

fn shared_dir() -> PathBuf {
    match std::env::var_os("CODEDCAM_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared")),
    }
}

fn read_npy_f32(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
    assert_eq!(npy.header().order(), npyz::Order::C, "{}", path.display());
    let shape = npy.shape().iter().map(|&d| d as usize).collect();
    (shape, npy.into_vec::<f32>().unwrap())
}

fn read_npy_u8(path: &Path) -> (Vec<usize>, Vec<u8>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
    assert_eq!(npy.header().order(), npyz::Order::C, "{}", path.display());
    let shape = npy.shape().iter().map(|&d| d as usize).collect();
    (shape, npy.into_vec::<u8>().unwrap())
}

fn load2(name: &str) -> Array2<f32> {
    let (shape, data) = read_npy_f32(&fixture(name));
    Array2::from_shape_vec((shape[0], shape[1]), data).unwrap()
}

fn load3(name: &str) -> Array3<f32> {
    let (shape, data) = read_npy_f32(&fixture(name));
    Array3::from_shape_vec((shape[0], shape[1], shape[2]), data).unwrap()
}

fn reference() -> Value {
    let text = std::fs::read_to_string(fixture("metric_reference.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("fixture field {key} missing in {v}"))
}

/// Checks one image pair against its fixture entry (SSIM from scikit-image, PSNR / MSE / RMSE from numpy).
fn check_pair(label: &str, a: ArrayView2<f32>, b: ArrayView2<f32>, r: &Value) {
    let s = ssim_frame(a, b).unwrap();
    let s_ref = num(r, "ssim");
    assert!(
        (s - s_ref).abs() < SSIM_TOL,
        "{label}: ssim {s} vs skimage {s_ref}"
    );
    assert!(
        (s - s_ref).abs() < SSIM_TOL_TIGHT,
        "{label}: ssim {s} vs skimage {s_ref} (tight)"
    );
    let p = psnr_frame(a, b).unwrap();
    let p_ref = num(r, "psnr");
    assert!(
        (p - p_ref).abs() < PSNR_TOL_DB,
        "{label}: psnr {p} vs numpy {p_ref}"
    );
    let m = mse_frame(a, b).unwrap();
    let m_ref = num(r, "mse");
    assert!(
        (m - m_ref).abs() <= 1e-12 * m_ref,
        "{label}: mse {m} vs numpy {m_ref}"
    );
    let e = rmse_frame(a, b).unwrap();
    let e_ref = num(r, "rmse");
    assert!(
        (e - e_ref).abs() <= 1e-12 * e_ref,
        "{label}: rmse {e} vs numpy {e_ref}"
    );
}

#[test]
fn synthetic_pairs_match_skimage_and_numpy() {
    let truth = load2("metric_synth_truth.npy");
    let est = load3("metric_synth_est.npy");
    let refs = reference();
    let refs = refs["synthetic"].as_array().unwrap();
    assert_eq!(refs.len(), est.len_of(Axis(0)));
    assert!(refs.len() >= 5);
    for (k, r) in refs.iter().enumerate() {
        let label = r["name"].as_str().unwrap();
        check_pair(label, truth.view(), est.index_axis(Axis(0), k), r);
    }
}

#[test]
fn smallest_accepted_sizes_match_skimage() {
    let small = load3("metric_small.npy");
    let refs = reference();
    let refs = refs["small"].as_array().unwrap();
    // pair 0 is stored cropped to 11 x 11 in the first columns, pair 1 is 11 x 15
    let (t0, e0) = (small.slice(s![0, .., ..11]), small.slice(s![1, .., ..11]));
    let (t1, e1) = (small.slice(s![2, .., ..]), small.slice(s![3, .., ..]));
    check_pair("random_11x11", t0, e0, &refs[0]);
    check_pair("synthetic_11x15", t1, e1, &refs[1]);
    assert_eq!(ssim_map(t0, e0).unwrap().dim(), (1, 1));
    assert_eq!(ssim_map(t1, e1).unwrap().dim(), (1, 5));
}

#[test]
fn evaluate_matches_references_on_a_video() {
    let truth = load3("metric_video_truth.npy");
    let est = load3("metric_video_est.npy");
    let refs = reference();
    let video = &refs["video"];
    let report = evaluate(truth.view(), est.view()).unwrap();
    let per = video["per_frame"].as_array().unwrap();
    assert_eq!(report.per_frame.len(), per.len());
    for (f, r) in report.per_frame.iter().zip(per) {
        assert_eq!(f.frame as u64, r["frame"].as_u64().unwrap());
        assert!(
            (f.ssim - num(r, "ssim")).abs() < SSIM_TOL_TIGHT,
            "frame {}",
            f.frame
        );
        assert!(
            (f.psnr - num(r, "psnr")).abs() < PSNR_TOL_DB,
            "frame {}",
            f.frame
        );
        assert!(
            (f.rmse - num(r, "rmse")).abs() <= 1e-12 * num(r, "rmse"),
            "frame {}",
            f.frame
        );
    }
    let mean = |key: &str| per.iter().map(|r| num(r, key)).sum::<f64>() / per.len() as f64;
    assert!((report.psnr - mean("psnr")).abs() < PSNR_TOL_DB);
    assert!((report.ssim - mean("ssim")).abs() < SSIM_TOL_TIGHT);
    assert!((report.rmse - mean("rmse")).abs() < 1e-12);
    assert!((report.psnr_volume - num(video, "psnr_volume")).abs() < PSNR_TOL_DB);
    assert!((report.rmse_volume - num(video, "rmse_volume")).abs() < 1e-12);
    // the separate entry points agree with evaluate() exactly
    let p = psnr(truth.view(), est.view()).unwrap();
    let q = ssim(truth.view(), est.view()).unwrap();
    let r = rmse(truth.view(), est.view()).unwrap();
    assert_eq!(
        (p.mean, p.volume, q.mean),
        (report.psnr, report.psnr_volume, report.ssim)
    );
    assert_eq!((r.mean, r.volume), (report.rmse, report.rmse_volume));
    for (t, f) in report.per_frame.iter().enumerate() {
        assert_eq!(
            (p.per_frame[t], q.per_frame[t], r.per_frame[t]),
            (f.psnr, f.ssim, f.rmse)
        );
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Real frames of the shared benchmark
// ---------------------------------------------------------------------------------------------------------------

fn unit(v: u8) -> f32 {
    v as f32 / 255.0f32
}

/// 3x3 box mean with clamped (edge-replicated) neighbours, summed in f64 in the order dy = -1..1, dx = -1..1,
/// divided by 9 and cast to f32: the script's `box3_clamp_f32`.
fn box3_clamp(frame: &Array2<u8>) -> Array2<f32> {
    let (h, w) = frame.dim();
    Array2::from_shape_fn((h, w), |(y, x)| {
        let mut acc = 0.0f64;
        for dy in -1i64..=1 {
            for dx in -1i64..=1 {
                let yy = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
                let xx = (x as i64 + dx).clamp(0, w as i64 - 1) as usize;
                acc += unit(frame[[yy, xx]]) as f64;
            }
        }
        (acc / 9.0) as f32
    })
}

fn quant4(frame: &Array2<u8>) -> Array2<f32> {
    frame.mapv(|v| ((v / 16) as u16 * 16 + 8) as f32 / 255.0f32)
}

#[test]
#[ignore = "needs ../shared/data"]
fn real_drop_frames_match_skimage_and_numpy() {
    let path = shared_dir().join("data/sci-benchmark/drop/orig.npy");
    if !path.exists() {
        println!(
            "skipping: shared benchmark data not found at {}",
            path.display()
        );
        return;
    }
    let refs = reference();
    let Some(entries) = refs["real_drop"].as_array() else {
        panic!("metric_reference.json has no real_drop section: rerun make_metric_fixtures.py with the shared data");
    };
    let (shape, data) = read_npy_u8(&path);
    assert_eq!(shape, vec![40, 256, 256]);
    let orig = Array3::from_shape_vec((40, 256, 256), data).unwrap();
    assert_eq!(entries.len(), 12);
    for r in entries {
        let t = r["frame"].as_u64().unwrap() as usize;
        let kind = r["degradation"].as_str().unwrap();
        let frame_u8 = orig.index_axis(Axis(0), t).to_owned();
        let truth = frame_u8.mapv(unit);
        let est = match kind {
            "next_frame" => orig.index_axis(Axis(0), t + 1).mapv(unit),
            "box3_clamp" => box3_clamp(&frame_u8),
            "quant4" => quant4(&frame_u8),
            other => panic!("unknown degradation {other} in the fixture"),
        };
        check_pair(
            &format!("drop frame {t} {kind}"),
            truth.view(),
            est.view(),
            r,
        );
    }
}

// ---------------------------------------------------------------------------------------------------------------
// RMSE against a straightforward computation, and a hand-checkable case
// ---------------------------------------------------------------------------------------------------------------

fn random_video(seed: u64, shape: (usize, usize, usize)) -> Array3<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Array3::from_shape_simple_fn(shape, || rng.random::<f32>())
}

fn noisy(truth: &Array3<f32>, seed: u64, sigmas: &[f32]) -> Array3<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut est = truth.clone();
    for (t, mut frame) in est.axis_iter_mut(Axis(0)).enumerate() {
        let sd = sigmas[t % sigmas.len()];
        frame.mapv_inplace(|v| (v + sd * (rng.random::<f32>() * 2.0 - 1.0)).clamp(0.0, 1.0));
    }
    est
}

#[test]
fn rmse_matches_a_plain_loop() {
    let truth = random_video(1, (4, 13, 17));
    let est = noisy(&truth, 2, &[0.05, 0.2, 0.0, 0.1]);
    let (nt, h, w) = truth.dim();
    // plain loops, no shared code with the library
    let mut lo = f64::MAX;
    let mut hi = f64::MIN;
    let mut total = 0.0f64;
    let mut per = vec![0.0f64; nt];
    for t in 0..nt {
        for y in 0..h {
            for x in 0..w {
                let a = truth[[t, y, x]] as f64;
                let d = a - est[[t, y, x]] as f64;
                per[t] += d * d;
                total += d * d;
                lo = lo.min(a);
                hi = hi.max(a);
            }
        }
    }
    let range = hi - lo;
    let r = rmse(truth.view(), est.view()).unwrap();
    let volume = (total / (nt * h * w) as f64).sqrt() / range;
    assert!(
        (r.volume - volume).abs() < 1e-13,
        "{} vs {volume}",
        r.volume
    );
    for (got, sq) in r.per_frame.iter().zip(&per) {
        let expect = (sq / (h * w) as f64).sqrt() / range;
        assert!((got - expect).abs() < 1e-13);
    }
    // frame 2 had no noise
    assert_eq!(r.per_frame[2], 0.0);
    // volume^2 is the mean of the per-frame squares (one normaliser for all frames)
    let msq = r.per_frame.iter().map(|v| v * v).sum::<f64>() / nt as f64;
    assert!((msq - r.volume * r.volume).abs() < 1e-15);
    // a single frame uses its own range
    let f = truth.index_axis(Axis(0), 1);
    let (flo, fhi) = f.iter().fold((f64::MAX, f64::MIN), |(l, h), &v| {
        (l.min(v as f64), h.max(v as f64))
    });
    let expect = (per[1] / (h * w) as f64).sqrt() / (fhi - flo);
    let got = rmse_frame(f, est.index_axis(Axis(0), 1)).unwrap();
    assert!((got - expect).abs() < 1e-13);
}

#[test]
fn rmse_hand_checked_case() {
    // truth ranges over [0.25, 0.75] (range 0.5); errors 0.1, -0.1, 0.1, -0.1 -> RMSE 0.1 -> normalised 0.2.
    let truth = ndarray::array![[0.25f32, 0.75], [0.5, 0.5]];
    let est = ndarray::array![[0.35f32, 0.65], [0.6, 0.4]];
    let r = rmse_frame(truth.view(), est.view()).unwrap();
    assert!((r - 0.2).abs() < 1e-7, "{r}");
    // normalised by the truth's range, not the estimate's (whose range is 0.3)
    let swapped = rmse_frame(est.view(), truth.view()).unwrap();
    assert!((swapped - 0.1 / 0.3).abs() < 1e-6, "{swapped}");
    // a constant ground truth has no range: an error, not inf / NaN
    let flat = Array2::<f32>::from_elem((2, 2), 0.5);
    assert!(matches!(
        rmse_frame(flat.view(), est.view()),
        Err(Error::Infeasible(_))
    ));
}

// ---------------------------------------------------------------------------------------------------------------
// Properties
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn ssim_identity_and_symmetry() {
    let a = random_video(3, (3, 20, 23));
    let b = noisy(&a, 4, &[0.1, 0.3, 0.02]);
    for t in 0..3 {
        let (x, y) = (a.index_axis(Axis(0), t), b.index_axis(Axis(0), t));
        let same = ssim_frame(x, x).unwrap();
        assert!((same - 1.0).abs() < 1e-12, "ssim(x, x) = {same}");
        let ab = ssim_frame(x, y).unwrap();
        let ba = ssim_frame(y, x).unwrap();
        assert_eq!(ab, ba, "ssim must be symmetric");
        assert!(ab < 1.0 - 1e-6 && ab > -1.0, "{ab}");
        let map = ssim_map(x, y).unwrap();
        assert_eq!(map.dim(), (10, 13));
        assert!(map.iter().all(|&v| (-1.0..=1.0).contains(&v)));
        assert!((map.mean().unwrap() - ab).abs() < 1e-12);
    }
    // more noise, lower SSIM (frame 1 has the most noise, frame 2 the least)
    let r = ssim(a.view(), b.view()).unwrap();
    assert!(r.per_frame[1] < r.per_frame[0] && r.per_frame[0] < r.per_frame[2]);
}

#[test]
fn ssim_works_on_strided_views() {
    let a = random_video(5, (2, 16, 18));
    let b = noisy(&a, 6, &[0.1]);
    // a transposed frame is a non-contiguous view; compare with its owned copy
    let (x, y) = (a.index_axis(Axis(0), 0), b.index_axis(Axis(0), 0));
    let (xt, yt) = (x.t(), y.t());
    let owned = ssim_frame(xt.to_owned().view(), yt.to_owned().view()).unwrap();
    assert_eq!(ssim_frame(xt, yt).unwrap(), owned);
}

#[test]
fn mean_psnr_is_at_least_volume_psnr() {
    for seed in 0..5u64 {
        let truth = random_video(10 + seed, (6, 12, 14));
        let est = noisy(&truth, 20 + seed, &[0.01, 0.3, 0.05, 0.12, 0.2, 0.002]);
        let p = psnr(truth.view(), est.view()).unwrap();
        assert!(p.mean >= p.volume, "Jensen: {} < {}", p.mean, p.volume);
        assert!(
            p.mean - p.volume > 0.1,
            "unequal noise levels must separate the two"
        );
        let r = rmse(truth.view(), est.view()).unwrap();
        assert!(r.mean <= r.volume);
        // one noise level everywhere: the two PSNRs (nearly) coincide
        let est = noisy(&truth, 30 + seed, &[0.1]);
        let p = psnr(truth.view(), est.view()).unwrap();
        assert!(p.mean >= p.volume && p.mean - p.volume < 0.1);
    }
}

#[test]
fn psnr_hand_checked_and_infinite() {
    let truth = Array2::<f32>::zeros((4, 5));
    let mut est = truth.clone();
    est[[2, 3]] = 1.0; // MSE = 1/20
    let p = psnr_frame(truth.view(), est.view()).unwrap();
    assert!((p - 10.0 * 20f64.log10()).abs() < 1e-12);
    assert_eq!(
        psnr_frame(truth.view(), truth.view()).unwrap(),
        f64::INFINITY
    );
}

#[test]
fn errors_on_bad_input() {
    let a = random_video(7, (2, 12, 12));
    let b = random_video(8, (2, 12, 13));
    let is_shape = |e: Error| matches!(e, Error::Shape { .. });
    assert!(is_shape(evaluate(a.view(), b.view()).unwrap_err()));
    assert!(is_shape(psnr(a.view(), b.view()).unwrap_err()));
    assert!(is_shape(ssim(a.view(), b.view()).unwrap_err()));
    assert!(is_shape(rmse(a.view(), b.view()).unwrap_err()));
    let (fa, fb) = (a.index_axis(Axis(0), 0), b.index_axis(Axis(0), 0));
    assert!(is_shape(psnr_frame(fa, fb).unwrap_err()));
    assert!(is_shape(ssim_frame(fa, fb).unwrap_err()));
    assert!(is_shape(rmse_frame(fa, fb).unwrap_err()));

    // NaN (and infinity) in either argument
    let mut bad = a.clone();
    bad[[1, 3, 4]] = f32::NAN;
    for e in [
        evaluate(a.view(), bad.view()).unwrap_err(),
        evaluate(bad.view(), a.view()).unwrap_err(),
        psnr(a.view(), bad.view()).unwrap_err(),
        ssim(bad.view(), a.view()).unwrap_err(),
        rmse(a.view(), bad.view()).unwrap_err(),
    ] {
        match e {
            Error::NonFinite { index, .. } => assert_eq!(index, vec![1, 3, 4]),
            other => panic!("expected NonFinite, got {other}"),
        }
    }
    bad[[1, 3, 4]] = f32::INFINITY;
    assert!(matches!(
        psnr_frame(a.index_axis(Axis(0), 1), bad.index_axis(Axis(0), 1)),
        Err(Error::NonFinite { .. })
    ));

    // SSIM needs 11 x 11 frames; the message says so
    let tiny = random_video(9, (1, 10, 40));
    let err = ssim(tiny.view(), tiny.view()).unwrap_err();
    assert!(is_shape(err.clone()));
    assert!(err.to_string().contains("(11, 11)"), "{err}");
    assert!(evaluate(tiny.view(), tiny.view()).is_err());
    let tiny2 = random_video(9, (1, 40, 10));
    assert!(ssim_frame(tiny2.index_axis(Axis(0), 0), tiny2.index_axis(Axis(0), 0)).is_err());
    assert!(ssim_map(tiny2.index_axis(Axis(0), 0), tiny2.index_axis(Axis(0), 0)).is_err());
    // ...while PSNR and RMSE do not
    assert!(psnr(tiny.view(), tiny.view()).is_ok());

    // empty input
    let empty = Array3::<f32>::zeros((0, 12, 12));
    assert!(is_shape(psnr(empty.view(), empty.view()).unwrap_err()));
    assert!(evaluate(empty.view(), empty.view()).is_err());

    // constant ground truth: RMSE (and so evaluate) is undefined
    let flat = Array3::<f32>::from_elem((2, 12, 12), 0.3);
    assert!(matches!(
        evaluate(flat.view(), a.view()),
        Err(Error::Infeasible(_))
    ));
    assert!(psnr(flat.view(), a.view()).is_ok());
}

#[test]
fn report_serialises_to_the_cli_shape() {
    let truth = random_video(11, (3, 12, 12));
    let est = noisy(&truth, 12, &[0.05, 0.0, 0.1]); // frame 1 exact -> infinite PSNR
    let report: EvalReport = evaluate(truth.view(), est.view()).unwrap();
    assert_eq!(report.per_frame[1].psnr, f64::INFINITY);
    let text = serde_json::to_string(&report).unwrap();
    let v: Value = serde_json::from_str(&text).unwrap(); // valid JSON despite the infinity
    let obj = v.as_object().unwrap();
    for key in [
        "psnr",
        "ssim",
        "rmse",
        "psnr_volume",
        "rmse_volume",
        "per_frame",
    ] {
        assert!(obj.contains_key(key), "missing {key} in {text}");
    }
    assert!(v["psnr"].is_null(), "an infinite mean PSNR is null");
    assert!((v["psnr_volume"].as_f64().unwrap() - report.psnr_volume).abs() < 1e-12);
    assert!((v["ssim"].as_f64().unwrap() - report.ssim).abs() < 1e-15);
    let frames = v["per_frame"].as_array().unwrap();
    assert_eq!(frames.len(), 3);
    for (t, f) in frames.iter().enumerate() {
        assert_eq!(f["frame"].as_u64().unwrap(), t as u64);
        assert_eq!(f.as_object().unwrap().len(), 4);
        assert!((f["ssim"].as_f64().unwrap() - report.per_frame[t].ssim).abs() < 1e-15);
        assert!((f["rmse"].as_f64().unwrap() - report.per_frame[t].rmse).abs() < 1e-15);
    }
    assert!(frames[1]["psnr"].is_null());
    // the PsnrReport serialises its infinite entries the same way
    let p = psnr(truth.view(), est.view()).unwrap();
    let pv: Value = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
    assert!(pv["per_frame"][1].is_null() && pv["mean"].is_null());
    assert!((pv["per_frame"][2].as_f64().unwrap() - p.per_frame[2]).abs() < 1e-12);
    assert!((frames[0]["psnr"].as_f64().unwrap() - report.per_frame[0].psnr).abs() < 1e-12);
}

#[test]
fn results_do_not_depend_on_thread_count() {
    let truth = random_video(13, (7, 40, 33));
    let est = noisy(&truth, 14, &[0.02, 0.08, 0.15]);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| evaluate(truth.view(), est.view()).unwrap())
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert_eq!(one, run(3));
}
