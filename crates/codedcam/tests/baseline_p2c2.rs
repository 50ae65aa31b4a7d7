//! P2C2: the brightness-constancy stages improve on Stage A, determinism, the mask helper, errors.

use codedcam::baseline::p2c2::{
    random_binary_mask, reconstruct, reconstruct_with, P2c2Params, P2c2Stage,
};
use codedcam::metric::psnr;
use codedcam::scene::{render, SceneKind};
use codedcam::sensing::CodedExposure;
use ndarray::Array2;

#[test]
fn p2c2_improves_on_its_first_stage_on_a_translating_scene() {
    let (t_count, h, w) = (8, 64, 64);
    let video = render(SceneKind::Translate, 2, t_count, h, w).unwrap();
    let mask = random_binary_mask(t_count, h, w, 0.5, 7).unwrap();
    let op = CodedExposure::from_binary(&mask).unwrap();
    let coded = op.apply(video.view()).unwrap();
    let params = P2c2Params::default();
    let mut stages = Vec::new();
    let (est, info) = reconstruct_with(&op, coded.view(), &params, &mut |p| {
        if p.iteration == p.iterations {
            stages.push(p.stage);
        }
    })
    .unwrap();
    assert_eq!(
        stages,
        vec![
            P2c2Stage::A,
            P2c2Stage::C { round: 0 },
            P2c2Stage::C { round: 1 },
            P2c2Stage::C { round: 2 }
        ]
    );
    assert_eq!(info.rounds.len(), 3);
    assert!(info
        .rounds
        .iter()
        .all(|r| r.constraints > 0 && r.lipschitz >= info.lipschitz_a));
    assert_eq!(
        info.lipschitz_a,
        op.gram_diagonal().iter().copied().fold(0.0, f32::max)
    );
    let p_a = psnr(video.view(), info.stage_a.view()).unwrap().mean;
    let p_c = psnr(video.view(), est.view()).unwrap().mean;
    assert!(
        p_c > p_a + 0.5,
        "PSNR after stage A {p_a:.2} dB, final {p_c:.2} dB"
    );
    assert!(est.iter().all(|&v| (0.0..=1.0).contains(&v)));
    // the Stage-A estimate is what a run without B–C rounds returns
    let only_a = reconstruct(
        &op,
        coded.view(),
        &P2c2Params {
            rounds: 0,
            ..params
        },
    )
    .unwrap();
    assert_eq!(only_a.0, info.stage_a);
}

#[test]
fn p2c2_is_deterministic_across_thread_counts() {
    let (t_count, h, w) = (4, 32, 32);
    let video = render(SceneKind::Mix, 3, t_count, h, w).unwrap();
    let op =
        CodedExposure::from_binary(&random_binary_mask(t_count, h, w, 0.5, 1).unwrap()).unwrap();
    let coded = op.apply(video.view()).unwrap();
    let params = P2c2Params {
        iterations: 40,
        rounds: 1,
        ..Default::default()
    };
    let a = reconstruct(&op, coded.view(), &params).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = pool.install(|| reconstruct(&op, coded.view(), &params).unwrap());
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, b.1);
}

#[test]
fn random_mask_is_bernoulli_and_thread_independent() {
    let m = random_binary_mask(16, 40, 30, 0.3, 9).unwrap();
    let frac = m.iter().map(|&v| v as f64).sum::<f64>() / m.len() as f64;
    assert!((frac - 0.3).abs() < 0.02, "open fraction {frac}");
    assert!(m.iter().all(|&v| v <= 1));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    assert_eq!(
        m,
        pool.install(|| random_binary_mask(16, 40, 30, 0.3, 9).unwrap())
    );
    assert_ne!(m, random_binary_mask(16, 40, 30, 0.3, 10).unwrap());
    assert!(random_binary_mask(16, 40, 30, 1.0, 9)
        .unwrap()
        .iter()
        .all(|&v| v == 1));
    assert!(random_binary_mask(0, 4, 4, 0.5, 0).is_err());
    assert!(random_binary_mask(4, 4, 4, f64::NAN, 0).is_err());
}

#[test]
fn p2c2_errors() {
    let op = CodedExposure::from_binary(&random_binary_mask(4, 16, 16, 0.5, 0).unwrap()).unwrap();
    let coded = Array2::<f32>::zeros((16, 16));
    assert!(reconstruct(
        &op,
        Array2::<f32>::zeros((16, 15)).view(),
        &P2c2Params::default()
    )
    .is_err());
    let mut nan = coded.clone();
    nan[[2, 2]] = f32::INFINITY;
    assert!(reconstruct(&op, nan.view(), &P2c2Params::default()).is_err());
    for bad in [
        P2c2Params {
            iterations: 0,
            ..Default::default()
        },
        P2c2Params {
            lambda_w: f32::NAN,
            ..Default::default()
        },
        P2c2Params {
            mu: -1.0,
            ..Default::default()
        },
        P2c2Params {
            tau: 0.0,
            ..Default::default()
        },
        P2c2Params {
            power_iterations: 0,
            ..Default::default()
        },
    ] {
        assert!(
            reconstruct(&op, coded.view(), &bad).is_err(),
            "{bad:?} should be rejected"
        );
    }
}
