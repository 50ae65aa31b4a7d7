//! The colour filter array, demosaicking and colour reconstruction.

use codedcam::colour::{
    demosaic, demosaic_video, mosaic, mosaic_adjoint, reconstruct, simulate, Bayer, ColourMethod,
    ColourOptions, Demosaic,
};
use codedcam::sensing::{CodedExposure, Mask, MaskSource, Sensor};
use codedcam::shutter::ShutterKind;
use codedcam::solve::method::{Solver, SolverOptions};
use ndarray::{Array2, Array3, Array4, Axis};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random4(shape: (usize, usize, usize, usize), seed: u64) -> Array4<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Array4::from_shape_fn(shape, |_| rng.random::<f32>())
}

fn dot(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(&x, &y)| x as f64 * y as f64).sum()
}

#[test]
fn the_colour_capture_operator_and_its_adjoint_agree() {
    // A = Φ ∘ C: the CFA, then the shutter. ⟨A x, y⟩ = ⟨x, Cᵀ Φᵀ y⟩ on random colour video and coded image.
    let (t, h, w) = (5, 6, 8);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mask = Array3::from_shape_fn((t, h, w), |_| rng.random_range(0..2u8));
    let op = CodedExposure::from_binary(&mask).unwrap();
    let y = Array2::from_shape_fn((h, w), |_| rng.random::<f32>() - 0.5);
    for bayer in Bayer::ALL {
        let x = random4((t, h, w, 3), 9);
        let ax = op.apply(mosaic(bayer, x.view()).unwrap().view()).unwrap();
        let aty = mosaic_adjoint(bayer, op.adjoint(y.view()).unwrap().view());
        let (l, r) = (
            dot(ax.as_slice().unwrap(), y.as_slice().unwrap()),
            dot(x.as_slice().unwrap(), aty.as_slice().unwrap()),
        );
        assert!(
            (l - r).abs() < 1e-4 * l.abs().max(1.0),
            "{bayer}: {l} vs {r}"
        );
        // The CFA alone: a mosaicked video keeps one channel per pixel, the pattern's.
        let m = mosaic(bayer, x.view()).unwrap();
        let counts = [0, 1, 2].map(|c| {
            (0..h)
                .flat_map(|yy| (0..w).map(move |xx| (yy, xx)))
                .filter(|&(yy, xx)| bayer.channel(yy, xx) == c)
                .count()
        });
        assert_eq!(counts, [h * w / 4, h * w / 2, h * w / 4], "{bayer}");
        assert_eq!(m[[2, 3, 5]], x[[2, 3, 5, bayer.channel(3, 5)]]);
    }
}

#[test]
fn demosaicking_is_exact_on_constant_colours_and_linear_ramps() {
    let (h, w) = (12, 14);
    for bayer in Bayer::ALL {
        for method in [Demosaic::Bilinear, Demosaic::Malvar] {
            // A constant colour is reproduced everywhere, borders included.
            let colour = [0.15f32, 0.6, 0.85];
            let plane = Array2::from_shape_fn((h, w), |(y, x)| colour[bayer.channel(y, x)]);
            let rgb = demosaic(bayer, method, plane.view());
            for ((_, _, c), &v) in rgb.indexed_iter() {
                assert!(
                    (v - colour[c]).abs() < 1e-6,
                    "{bayer} {method}: {v} vs {}",
                    colour[c]
                );
            }
            // A linear ramp per channel (different slopes per channel) is reproduced away from a
            // 2-pixel border.
            let ramp = |y: usize, x: usize, c: usize| {
                let (a, b, d) = [(0.1, 0.03, 0.02), (0.3, -0.01, 0.04), (0.8, -0.02, -0.03)][c];
                a + b * y as f32 + d * x as f32
            };
            let plane = Array2::from_shape_fn((h, w), |(y, x)| ramp(y, x, bayer.channel(y, x)));
            let rgb = demosaic(bayer, method, plane.view());
            for y in 2..h - 2 {
                for x in 2..w - 2 {
                    for c in 0..3 {
                        let (got, want) = (rgb[[y, x, c]], ramp(y, x, c));
                        assert!(
                            (got - want).abs() < 1e-5,
                            "{bayer} {method} at ({y}, {x}, {c}): {got} vs {want}"
                        );
                    }
                }
            }
            // Every pixel keeps its own sample.
            for ((y, x), &v) in plane.indexed_iter() {
                assert_eq!(rgb[[y, x, bayer.channel(y, x)]], v);
            }
        }
    }
}

#[test]
fn malvar_beats_bilinear_on_a_colour_scene_and_both_are_close() {
    // Demosaicking alone (no shutter): on a built-in colour scene the gradient-corrected filters recover
    // more than bilinear interpolation, which blurs edges.
    let truth =
        codedcam::scene::render_colour(codedcam::scene::SceneKind::Mix, 4, 2, 64, 64).unwrap();
    let m = mosaic(Bayer::Rggb, truth.view()).unwrap();
    let score = |method| {
        let est = demosaic_video(Bayer::Rggb, method, m.view()).mapv(|v| v.clamp(0.0, 1.0));
        codedcam::metric::evaluate_colour(truth.view(), est.view())
            .unwrap()
            .psnr
    };
    let (bil, mal) = (score(Demosaic::Bilinear), score(Demosaic::Malvar));
    assert!(bil > 28.0, "bilinear {bil:.2} dB");
    assert!(
        mal > bil + 1.0,
        "malvar {mal:.2} dB vs bilinear {bil:.2} dB"
    );
}

#[test]
fn colour_scenes_are_coloured_and_move_like_the_grey_ones() {
    let kind = codedcam::scene::SceneKind::Occlusion;
    let colour = codedcam::scene::render_colour(kind, 2, 3, 48, 48).unwrap();
    let grey = codedcam::scene::render(kind, 2, 3, 48, 48).unwrap();
    // Not grey: the channels differ.
    let chroma: f32 = colour
        .lanes(Axis(3))
        .into_iter()
        .map(|p| (p[0] - p[1]).abs() + (p[2] - p[1]).abs())
        .sum::<f32>()
        / (3 * 48 * 48) as f32;
    assert!(chroma > 0.05, "mean chroma {chroma}");
    // The luma follows the grey scene (the grey value is each texture's luminance).
    let luma = codedcam::colour::luma(colour.view());
    let (g, l) = (grey.as_slice().unwrap(), luma.as_slice().unwrap());
    let (mg, ml) = (
        g.iter().sum::<f32>() / g.len() as f32,
        l.iter().sum::<f32>() / l.len() as f32,
    );
    let cov: f32 = g.iter().zip(l).map(|(a, b)| (a - mg) * (b - ml)).sum();
    let (vg, vl): (f32, f32) = (
        g.iter().map(|a| (a - mg).powi(2)).sum(),
        l.iter().map(|b| (b - ml).powi(2)).sum(),
    );
    assert!(
        cov / (vg * vl).sqrt() > 0.8,
        "correlation {}",
        cov / (vg * vl).sqrt()
    );
}

fn colour_capture(kind: ShutterKind) -> codedcam::colour::ColourSimulation {
    let video = codedcam::scene::render_colour(codedcam::scene::SceneKind::Translate, 1, 9, 48, 48)
        .unwrap();
    let src = MaskSource::Shutter {
        kind,
        bump: Some(2),
        patch: None,
        order: None,
        seed: 5,
    };
    simulate(video.view(), Bayer::Rggb, &src, None, 0, &Sensor::default()).unwrap()
}

#[test]
fn a_colour_round_trip_beats_its_floor_and_the_planes_beat_the_mosaic() {
    let sim = colour_capture(ShutterKind::PixelBump);
    // The coded image is the mosaicked truth through the mask.
    let op = sim.mask.operator().unwrap();
    let direct = op
        .apply(mosaic(Bayer::Rggb, sim.truth.view()).unwrap().view())
        .unwrap();
    assert!(direct
        .iter()
        .zip(sim.capture.coded.iter())
        .all(|(a, b)| (a - b).abs() < 1e-5));
    let opts = SolverOptions::default();
    let run = |method| {
        let colour = ColourOptions {
            method,
            ..ColourOptions::new(Bayer::Rggb)
        };
        let (est, infos) = reconstruct(
            &colour,
            Solver::GapTv3,
            &sim.mask,
            sim.capture.coded.view(),
            None,
            &opts,
            None,
        )
        .unwrap();
        assert_eq!(est.dim(), sim.truth.dim());
        let n = if method == ColourMethod::Planes { 4 } else { 1 };
        assert_eq!(infos.len(), n);
        codedcam::metric::evaluate_colour(sim.truth.view(), est.view())
            .unwrap()
            .psnr
    };
    let (planes, mosaic_psnr) = (run(ColourMethod::Planes), run(ColourMethod::Mosaic));
    assert!(planes > 24.0, "planes {planes:.2} dB");
    assert!(
        planes > mosaic_psnr + 3.0,
        "planes {planes:.2} vs mosaic {mosaic_psnr:.2} dB"
    );
}

#[test]
fn bad_colour_inputs_are_clear_errors() {
    assert!("rgb"
        .parse::<Bayer>()
        .unwrap_err()
        .to_string()
        .contains("rggb"));
    // Odd sizes cannot hold whole Bayer blocks.
    let odd = Array4::<f32>::from_elem((2, 7, 8, 3), 0.5);
    let src = MaskSource::Shutter {
        kind: ShutterKind::Global,
        bump: None,
        patch: None,
        order: None,
        seed: 0,
    };
    let e = simulate(odd.view(), Bayer::Rggb, &src, None, 0, &Sensor::default()).unwrap_err();
    assert!(e.to_string().contains("even"), "{e}");
    // A mismatched coded image.
    let mask = Mask::Binary(Array3::ones((2, 8, 8)));
    let e = reconstruct(
        &ColourOptions::new(Bayer::Bggr),
        Solver::GapTv,
        &mask,
        Array2::zeros((8, 6)).view(),
        None,
        &SolverOptions::default(),
        None,
    )
    .unwrap_err();
    assert!(e.to_string().contains("(8, 8)"), "{e}");
}

/// `‖y − Φ C(x)‖ / ‖y‖`: how far a colour estimate is from explaining the coded image.
fn colour_residual(sim: &codedcam::colour::ColourSimulation, est: &Array4<f32>) -> f64 {
    let op = sim.mask.operator().unwrap();
    let y = &sim.capture.coded;
    let ax = op
        .apply(mosaic(Bayer::Rggb, est.view()).unwrap().view())
        .unwrap();
    let num: f64 = y
        .iter()
        .zip(ax.iter())
        .map(|(&a, &b)| ((a - b) as f64).powi(2))
        .sum();
    let den: f64 = y.iter().map(|&a| (a as f64).powi(2)).sum();
    (num / den).sqrt()
}

#[test]
fn the_joint_refinement_beats_the_planes_explains_the_capture_and_ignores_threads() {
    let sim = colour_capture(ShutterKind::PixelBump);
    let run = |method, iterations, threads| {
        let mut colour = ColourOptions {
            method,
            ..ColourOptions::new(Bayer::Rggb)
        };
        colour.joint.iterations = iterations;
        let opts = SolverOptions {
            threads,
            ..SolverOptions::default()
        };
        reconstruct(
            &colour,
            Solver::GapTv3,
            &sim.mask,
            sim.capture.coded.view(),
            None,
            &opts,
            None,
        )
        .unwrap()
        .0
    };
    let psnr = |est: &Array4<f32>| {
        codedcam::metric::evaluate_colour(sim.truth.view(), est.view())
            .unwrap()
            .psnr
    };
    let planes = run(ColourMethod::Planes, 30, None);
    let joint = run(ColourMethod::Joint, 30, None);
    assert_eq!(joint.dim(), sim.truth.dim());
    let (p, j) = (psnr(&planes), psnr(&joint));
    assert!(j > p + 1.0, "joint {j:.2} vs planes {p:.2} dB");
    // GAP keeps the estimate consistent with the measurements while the prior moves the unmeasured
    // channels: the joint estimate still explains the coded image to within 1 %, like the planes' solvers.
    let (rp, rj) = (
        colour_residual(&sim, &planes),
        colour_residual(&sim, &joint),
    );
    assert!(
        rj < 0.01 && rp < 0.01,
        "residual joint {rj:.4}, planes {rp:.4}"
    );
    // No iterations: the planes route exactly. Any number of threads: the same bits.
    assert_eq!(run(ColourMethod::Joint, 0, None), planes);
    assert_eq!(run(ColourMethod::Joint, 30, Some(1)), joint);
}

#[test]
fn joint_settings_out_of_range_are_refused_before_any_work() {
    let sim = colour_capture(ShutterKind::PixelBump);
    for (joint, flag) in [
        (
            codedcam::colour::JointParams {
                chroma_factor: f32::NAN,
                ..Default::default()
            },
            "chroma-factor",
        ),
        (
            codedcam::colour::JointParams {
                weight: 0.1,
                weight_final: 0.2,
                ..Default::default()
            },
            "joint-weight-final",
        ),
        (
            codedcam::colour::JointParams {
                iterations: 1 << 40,
                ..Default::default()
            },
            "joint-iterations",
        ),
    ] {
        let colour = ColourOptions {
            joint,
            ..ColourOptions::new(Bayer::Rggb)
        };
        let e = reconstruct(
            &colour,
            Solver::Omp,
            &sim.mask,
            sim.capture.coded.view(),
            None,
            &SolverOptions::default(),
            None,
        )
        .unwrap_err();
        assert!(e.to_string().contains(flag), "{e}");
    }
}
