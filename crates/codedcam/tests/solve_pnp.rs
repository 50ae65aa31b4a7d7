//! Plug-and-play GAP / ADMM and the priors: the projection is exact, every prior denoises, the WNNM
//! shrinkage is the fixed point it claims to be, planted problems are recovered, and results do not depend
//! on the thread count.

use codedcam::metric::psnr;
use codedcam::scene::{Scene, SceneKind};
use codedcam::sensing::{CodedExposure, Mask};
use codedcam::shutter::PixelBump;
use codedcam::shutter::Shutter;
use codedcam::solve::method::{reconstruct, Solver, SolverInfo, SolverOptions, WarmStart};
use codedcam::solve::pnp::{self, PnpParams, Scheme, Stage};
use codedcam::solve::prior::lowrank::wnnm_shrink;
use codedcam::solve::prior::{
    Denoiser, DictDenoiser, LowRankDenoiser, LowRankParams, Tv2Denoiser, Tv3Denoiser,
};
use codedcam::solve::TvDenoiser;
use ndarray::{Array3, ArrayView3, ArrayViewMut3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_mask(t: usize, h: usize, w: usize, seed: u64) -> Array3<u8> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Array3::from_shape_fn((t, h, w), |_| rng.random::<bool>() as u8)
}

/// A CACTI shifting mask: frame `t` is a random binary frame shifted right by `t` columns.
fn shifting_mask(t: usize, h: usize, w: usize, seed: u64) -> Array3<u8> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let base: Vec<u8> = (0..h * (w + t))
        .map(|_| rng.random::<bool>() as u8)
        .collect();
    Array3::from_shape_fn((t, h, w), |(k, y, x)| base[y * (w + t) + x + t - k])
}

fn mse(a: ArrayView3<'_, f32>, b: ArrayView3<'_, f32>) -> f64 {
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| ((x - y) as f64).powi(2))
        .sum::<f64>()
        / a.len() as f64
}

struct Identity;
impl Denoiser for Identity {
    fn name(&self) -> &'static str {
        "identity"
    }
    fn denoise(
        &mut self,
        noisy: ArrayView3<'_, f32>,
        _sigma: f32,
        mut out: ArrayViewMut3<'_, f32>,
    ) -> codedcam::Result<()> {
        out.assign(&noisy);
        Ok(())
    }
}

#[test]
fn one_plain_gap_step_meets_the_measurement_exactly() {
    // Φ(θ + Φᵀ((y − Φθ) ⊘ R)) = y wherever R > 0: with the identity prior one plain step satisfies the data.
    let mask = random_mask(6, 20, 20, 1);
    let op = CodedExposure::from_binary(&mask).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let truth = Array3::from_shape_fn((6, 20, 20), |_| rng.random::<f32>());
    let y = op.apply(truth.view()).unwrap();
    let p = PnpParams {
        scheme: Scheme::Gap { accelerated: false },
        stages: vec![Stage {
            sigma: 0.0,
            iterations: 1,
        }],
        clip: false,
        ..Default::default()
    };
    let (x, info) = pnp::reconstruct(&op, y.view(), &mut Identity, &p, None, None).unwrap();
    let yx = op.apply(x.view()).unwrap();
    let r = op.gram_diagonal();
    for ((a, b), &rv) in yx.iter().zip(y.iter()).zip(r.iter()) {
        if rv > 0.0 {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
    }
    assert!(info.residual < 1e-5, "residual {}", info.residual);
}

#[test]
fn every_prior_lowers_the_error_of_a_noisy_video() {
    let truth = Scene::new(SceneKind::Occlusion, 5).render(8, 40, 40);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let noise = rand_distr::Normal::new(0.0f32, 0.08).unwrap();
    let noisy = truth.mapv(|v| v + rng.sample(noise));
    let before = mse(truth.view(), noisy.view());
    let priors: Vec<(Box<dyn Denoiser>, f32)> = vec![
        (Box::new(Tv2Denoiser::new(TvDenoiser::Chambolle, 30)), 0.08),
        (Box::new(Tv2Denoiser::new(TvDenoiser::Clipping, 30)), 0.08),
        (Box::new(Tv3Denoiser::new(1.0, 30)), 0.06),
        (
            Box::new(LowRankDenoiser::new(LowRankParams::default()).unwrap()),
            0.08,
        ),
        (
            Box::new(DictDenoiser::new(codedcam::dict::dct::dct3(8, 4).unwrap(), 1).unwrap()),
            0.08,
        ),
    ];
    for (mut d, sigma) in priors {
        let mut out = Array3::zeros(truth.raw_dim());
        d.denoise(noisy.view(), sigma, out.view_mut()).unwrap();
        let after = mse(truth.view(), out.view());
        assert!(
            after < 0.5 * before,
            "{}: MSE {after:.5} not below half the noisy {before:.5}",
            d.name()
        );
    }
}

#[test]
fn spatio_temporal_tv_removes_a_flicker_that_2d_tv_keeps() {
    // A pattern constant in space that alternates in time: 2D TV sees no edge, TV3 does.
    let truth = Scene::new(SceneKind::Translate, 3).render(6, 24, 24);
    let flicker = Array3::from_shape_fn(truth.raw_dim(), |(t, y, x)| {
        truth[[t, y, x]] + if t % 2 == 0 { 0.05 } else { -0.05 }
    });
    let mut a = Array3::zeros(truth.raw_dim());
    let mut b = Array3::zeros(truth.raw_dim());
    Tv2Denoiser::new(TvDenoiser::Chambolle, 50)
        .denoise(flicker.view(), 0.05, a.view_mut())
        .unwrap();
    Tv3Denoiser::new(1.0, 50)
        .denoise(flicker.view(), 0.05, b.view_mut())
        .unwrap();
    let (e2, e3) = (mse(truth.view(), a.view()), mse(truth.view(), b.view()));
    assert!(e3 < 0.5 * e2, "TV3 {e3:.6} vs 2D TV {e2:.6}");
}

#[test]
fn wnnm_closed_form_is_the_fixed_point_of_reweighted_shrinkage() {
    // WNNM's weights w = C / (σ_X + ε) make the shrinkage σ_X = max(σ_Y − C/(σ_X + ε), 0) implicit; the
    // closed form is its fixed point reached from σ_X = σ_Y (Gu et al. 2014), and a stationary point (local
    // minimum) of ½(x − σ_Y)² + C·ln(x + ε).
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..200 {
        let sy: f64 = rng.random_range(0.01..10.0);
        let c: f64 = rng.random_range(0.0..(sy * sy / 3.0));
        let closed = wnnm_shrink(sy, c);
        let mut x = sy;
        for _ in 0..2000 {
            x = (sy - c / (x + f64::EPSILON)).max(0.0);
        }
        assert!(
            (closed - x).abs() < 1e-6 * sy,
            "σ_Y {sy}, C {c}: {closed} vs {x}"
        );
        if closed == 0.0 {
            continue;
        }
        // Direct numerical minimisation of the log penalty on [σ_Y/2, σ_Y], where it is unimodal when the
        // discriminant is positive (the smaller stationary point lies below σ_Y/2): golden-section search.
        let h = |x: f64| 0.5 * (x - sy) * (x - sy) + c * (x + f64::EPSILON).ln();
        let (mut a, mut b) = (sy / 2.0, sy);
        let g = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..200 {
            let (x1, x2) = (b - g * (b - a), a + g * (b - a));
            if h(x1) < h(x2) {
                b = x2;
            } else {
                a = x1;
            }
        }
        assert!(
            (closed - 0.5 * (a + b)).abs() < 1e-6 * sy,
            "σ_Y {sy}, C {c}"
        );
    }
    // Below the threshold, everything goes.
    assert_eq!(wnnm_shrink(1.0, 0.26), 0.0);
    assert!(wnnm_shrink(1.0, 0.24) > 0.0);
}

#[test]
fn planted_static_scene_is_recovered_by_gap_and_admm_with_the_low_rank_prior() {
    // A static scene (every sub-frame the same textured image) makes every group of matched patches exactly
    // rank one; GAP and ADMM with the low-rank prior recover it from one coded image of a random mask.
    let frame = Scene::new(SceneKind::Occlusion, 9).render(1, 32, 32);
    let truth = Array3::from_shape_fn((4, 32, 32), |(_, y, x)| frame[[0, y, x]]);
    let op = CodedExposure::from_binary(&random_mask(4, 32, 32, 4)).unwrap();
    let y = op.apply(truth.view()).unwrap();
    let start = op.adjoint(y.view()).unwrap() / 2.0;
    let base = psnr(truth.view(), start.view()).unwrap().mean;
    for scheme in [Scheme::Gap { accelerated: true }, Scheme::Admm { eta: 0.0 }] {
        let p = PnpParams {
            scheme,
            stages: vec![
                Stage {
                    sigma: 20.0 / 255.0,
                    iterations: 20,
                },
                Stage {
                    sigma: 5.0 / 255.0,
                    iterations: 20,
                },
                Stage {
                    sigma: 1.0 / 255.0,
                    iterations: 20,
                },
            ],
            ..Default::default()
        };
        let mut d = LowRankDenoiser::new(LowRankParams {
            search: 6,
            rematch: 5,
            ..Default::default()
        })
        .unwrap();
        let (x, info) =
            pnp::reconstruct(&op, y.view(), &mut d, &p, Some(start.view()), None).unwrap();
        let q = psnr(truth.view(), x.view()).unwrap().mean;
        assert!(
            q > 35.0 && q > base + 15.0,
            "{scheme:?}: {q:.2} dB (start {base:.2} dB)"
        );
        assert!(
            info.residual < 1e-2,
            "{scheme:?}: residual {}",
            info.residual
        );
    }
}

#[test]
fn observer_stops_the_run() {
    let op = CodedExposure::from_binary(&random_mask(4, 16, 16, 2)).unwrap();
    let y = op
        .apply(Array3::from_elem((4, 16, 16), 0.5f32).view())
        .unwrap();
    let p = PnpParams {
        stages: vec![Stage {
            sigma: 0.1,
            iterations: 50,
        }],
        ..Default::default()
    };
    let stop = |r: &pnp::PnpReport| {
        if r.iteration == 3 {
            std::ops::ControlFlow::Break(())
        } else {
            std::ops::ControlFlow::Continue(())
        }
    };
    let (_, info) = pnp::reconstruct(
        &op,
        y.view(),
        &mut Tv3Denoiser::new(1.0, 5),
        &p,
        None,
        Some(&stop),
    )
    .unwrap();
    assert_eq!((info.iterations, info.stopped), (3, true));
}

#[test]
fn new_solvers_are_bitwise_identical_for_one_and_two_threads() {
    let truth = Scene::new(SceneKind::Mix, 21).render(8, 40, 48);
    let mask = Mask::Binary(shifting_mask(8, 40, 48, 3));
    let y = mask.operator().unwrap().apply(truth.view()).unwrap();
    let dict = codedcam::dict::dct::dct3(8, 4).unwrap();
    for (solver, warm_start) in [
        (Solver::GapTv3, WarmStart::GapTv),
        (Solver::Desci, WarmStart::GapTv),
        (Solver::Desci, WarmStart::Omp),
        (Solver::PnpDict, WarmStart::GapTv),
    ] {
        let run = |threads| {
            let o = SolverOptions {
                threads: Some(threads),
                schedule: Some(vec![(25.0, 3), (12.0, 3)]),
                warm_start,
                ..Default::default()
            };
            reconstruct(solver, &mask, y.view(), Some(&dict), &o, None, None)
                .unwrap()
                .0
        };
        let (a, b) = (run(1), run(2));
        assert!(
            a.iter()
                .zip(b.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits()),
            "{solver} from {}: 1 and 2 threads differ",
            warm_start.name()
        );
    }
}

#[test]
fn desci_and_gap_tv3_beat_gap_tv_where_they_should() {
    // On a CACTI shifting mask the low-rank prior beats GAP-TV by a wide margin; on a single-bump pixel mask
    // spatio-temporal TV beats 2D TV (synthetic scenes, never the benchmark's).
    let truth = Scene::new(SceneKind::Occlusion, 31).render(8, 64, 64);
    let mask = Mask::Binary(shifting_mask(8, 64, 64, 5));
    let y = mask.operator().unwrap().apply(truth.view()).unwrap();
    let o = SolverOptions::default();
    let score = |s: Solver, m: &Mask, y: &ndarray::Array2<f32>, t: &Array3<f32>| {
        let (v, _) = reconstruct(s, m, y.view(), None, &o, None, None).unwrap();
        psnr(t.view(), v.view()).unwrap().mean
    };
    let (tv, lr) = (
        score(Solver::GapTv, &mask, &y, &truth),
        score(Solver::Desci, &mask, &y, &truth),
    );
    assert!(lr > tv + 4.0, "desci {lr:.2} dB vs gap-tv {tv:.2} dB");
    let bump = PixelBump {
        frames: 9,
        bump: 2,
        patch: 7,
    }
    .generate(64, 64, 8)
    .unwrap();
    let truth9 = Scene::new(SceneKind::Occlusion, 32).render(9, 64, 64);
    let mask9 = Mask::Binary(bump);
    let y9 = mask9.operator().unwrap().apply(truth9.view()).unwrap();
    let (tv2, tv3) = (
        score(Solver::GapTv, &mask9, &y9, &truth9),
        score(Solver::GapTv3, &mask9, &y9, &truth9),
    );
    assert!(tv3 > tv2 + 1.0, "gap-tv3 {tv3:.2} dB vs gap-tv {tv2:.2} dB");
}

#[test]
fn desci_and_pnp_dict_from_omp_improve_on_omp_on_a_single_bump_mask() {
    // The paper's shutter (T = 9, L = 2): OMP over a complete 3D DCT, then the low-rank stage from it, which
    // must add more than a decibel; without a dictionary the OMP warm start is refused, naming it.
    let bump = PixelBump {
        frames: 9,
        bump: 2,
        patch: 7,
    }
    .generate(48, 48, 4)
    .unwrap();
    let truth = Scene::new(SceneKind::Deform, 41).render(9, 48, 48);
    let mask = Mask::Binary(bump);
    let y = mask.operator().unwrap().apply(truth.view()).unwrap();
    let dict = codedcam::dict::dct::dct3(9, 5).unwrap();
    let o = SolverOptions {
        warm_start: WarmStart::Omp,
        schedule: Some(vec![(25.0, 5), (12.0, 5)]),
        ..Default::default()
    };
    let (omp, _) = reconstruct(Solver::Omp, &mask, y.view(), Some(&dict), &o, None, None).unwrap();
    let (lr, info) =
        reconstruct(Solver::Desci, &mask, y.view(), Some(&dict), &o, None, None).unwrap();
    let SolverInfo::Desci(warm, _) = info else {
        panic!("desci reported {info:?}")
    };
    assert_eq!((warm.method, warm.units), (WarmStart::Omp, 44 * 44));
    let (p_omp, p_lr) = (
        psnr(truth.view(), omp.view()).unwrap().mean,
        psnr(truth.view(), lr.view()).unwrap().mean,
    );
    assert!(
        p_lr > p_omp + 1.0,
        "desci from OMP {p_lr:.2} dB vs OMP {p_omp:.2} dB"
    );
    let e = reconstruct(Solver::Desci, &mask, y.view(), None, &o, None, None).unwrap_err();
    assert!(
        matches!(&e, codedcam::Error::Param { name, .. } if name == "dict"),
        "{e}"
    );
    // pnp-dict: the dictionary prior from the same OMP start must improve on it too, and needs the
    // dictionary as well.
    let o = SolverOptions {
        schedule: Some(vec![(6.0, 4), (3.0, 4)]),
        ..Default::default()
    };
    let (pd, info) = reconstruct(
        Solver::PnpDict,
        &mask,
        y.view(),
        Some(&dict),
        &o,
        None,
        None,
    )
    .unwrap();
    assert!(
        matches!(info, SolverInfo::PnpDict(ref w, ref i) if w.units == 44 * 44 && i.iterations == 8)
    );
    let p_pd = psnr(truth.view(), pd.view()).unwrap().mean;
    eprintln!("OMP {p_omp:.2} dB, desci from OMP {p_lr:.2} dB, pnp-dict {p_pd:.2} dB");
    assert!(
        p_pd > p_omp + 0.3,
        "pnp-dict {p_pd:.2} dB vs OMP {p_omp:.2} dB"
    );
    let e = reconstruct(Solver::PnpDict, &mask, y.view(), None, &o, None, None).unwrap_err();
    assert!(
        matches!(&e, codedcam::Error::Param { name, .. } if name == "dict"),
        "{e}"
    );
}

#[test]
fn bad_settings_are_refused_before_any_work() {
    let mask = Mask::Binary(random_mask(4, 16, 16, 1));
    let y = ndarray::Array2::<f32>::zeros((16, 16));
    for (o, name) in [
        (
            SolverOptions {
                schedule: Some(vec![(0.0, 5)]),
                ..Default::default()
            },
            "schedule",
        ),
        (
            SolverOptions {
                schedule: Some(vec![(25.0, 0)]),
                ..Default::default()
            },
            "schedule",
        ),
        (
            SolverOptions {
                schedule: Some(vec![]),
                ..Default::default()
            },
            "schedule",
        ),
    ] {
        let e = reconstruct(Solver::Desci, &mask, y.view(), None, &o, None, None).unwrap_err();
        assert!(e.to_string().contains(name), "{e}");
    }
    let o = SolverOptions {
        temporal_weight: Some(f32::NAN),
        ..Default::default()
    };
    let e = reconstruct(Solver::GapTv3, &mask, y.view(), None, &o, None, None).unwrap_err();
    assert!(e.to_string().contains("temporal-weight"), "{e}");
}

fn shared_scene(scene: &str) -> Option<(Array3<f32>, ndarray::Array2<f32>, Array3<u8>)> {
    let dir = match std::env::var_os("CODEDCAM_SHARED") {
        Some(p) => std::path::PathBuf::from(p).join("data/sci-benchmark"),
        None => std::path::PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/data/sci-benchmark"
        )),
    }
    .join(scene);
    let read = |name: &str| -> Option<(Vec<usize>, Vec<u8>, Vec<f32>)> {
        let bytes = std::fs::read(dir.join(name)).ok()?;
        let npy = npyz::NpyFile::new(&bytes[..]).ok()?;
        let shape: Vec<usize> = npy.shape().iter().map(|&v| v as usize).collect();
        if name == "meas.npy" {
            Some((shape, vec![], npy.into_vec::<f32>().ok()?))
        } else {
            Some((shape, npy.into_vec::<u8>().ok()?, vec![]))
        }
    };
    let (os, orig, _) = read("orig.npy")?;
    let (ms, mask, _) = read("mask.npy")?;
    let (cs, _, meas) = read("meas.npy")?;
    // The first coded image and its 8 truth frames, cropped to the central 128 × 128 (the test's budget).
    let (t, h, w) = (ms[0], ms[1], ms[2]);
    assert_eq!((os[1], os[2], cs[1], cs[2]), (h, w, h, w));
    let (y0, x0, n) = ((h - 128) / 2, (w - 128) / 2, 128);
    let truth = Array3::from_shape_fn((t, n, n), |(k, y, x)| {
        orig[(k * h + y0 + y) * w + x0 + x] as f32 / 255.0
    });
    let m = Array3::from_shape_fn((t, n, n), |(k, y, x)| mask[(k * h + y0 + y) * w + x0 + x]);
    let coded = ndarray::Array2::from_shape_fn((n, n), |(y, x)| meas[(y0 + y) * w + x0 + x]);
    Some((truth, coded, m))
}

/// Regression on the shared benchmark (the central 128 × 128 of the first coded image of drop and runner,
/// shifting mask, T = 8): desci well above GAP-TV. The full-size figures are in the README
/// (`benches/sci_benchmark.py`).
#[test]
#[ignore = "needs ../shared/data"]
fn desci_regression_on_drop_and_runner() {
    for (scene, floor) in [("drop", 38.0), ("runner", 32.0)] {
        let Some((truth, coded, mask)) = shared_scene(scene) else {
            println!("shared benchmark data not found: skipping");
            return;
        };
        let mask = Mask::Binary(mask);
        let o = SolverOptions::default();
        let run = |s: Solver| {
            let (v, _) = reconstruct(s, &mask, coded.view(), None, &o, None, None).unwrap();
            psnr(truth.view(), v.view()).unwrap().mean
        };
        let (tv, lr) = (run(Solver::GapTv), run(Solver::Desci));
        println!(
            "{scene} (central 128 x 128, first coded image): GAP-TV {tv:.2} dB, desci {lr:.2} dB"
        );
        assert!(
            lr > tv + 4.0 && lr > floor,
            "{scene}: desci {lr:.2} dB vs GAP-TV {tv:.2} dB"
        );
    }
}
