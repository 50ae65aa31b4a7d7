//! Analytic dictionaries, training-patch sampling, K-SVD.

use codedcam::dict::dct::{dct3, overcomplete_dct3, overcomplete_dct3_axes};
use codedcam::dict::haar::haar3;
use codedcam::dict::ksvd::{
    self, merge, representation_error, train, KsvdInit, KsvdParams, KsvdState,
};
use codedcam::dict::random::random_dictionary;
use codedcam::dict::training::{sample_patches, PatchSampling, PatchTransform};
use codedcam::dict::Dictionary;
use codedcam::sparse::OmpParams;
use ndarray::{s, Array2, Array3, ArrayView2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::f64::consts::PI;
use std::ops::ControlFlow;

fn max_gram_deviation(d: &Dictionary) -> f32 {
    let a = d.atoms();
    let g = a.dot(&a.t());
    let mut worst = 0.0f32;
    for ((i, j), &v) in g.indexed_iter() {
        let target = if i == j { 1.0 } else { 0.0 };
        worst = worst.max((v - target).abs());
    }
    worst
}

#[test]
fn dct_and_haar_are_orthonormal() {
    for &(t, m) in &[(9usize, 7usize), (36, 7), (4, 4), (1, 3), (5, 1)] {
        let d = dct3(t, m).unwrap();
        assert_eq!(d.len(), t * m * m);
        let e = max_gram_deviation(&d);
        assert!(e < 1e-5, "DCT T={t} M={m}: {e}");
        let h = haar3(t, m).unwrap();
        assert_eq!(h.len(), t * m * m);
        let e = max_gram_deviation(&h);
        assert!(e < 1e-5, "Haar T={t} M={m}: {e}");
    }
}

#[test]
fn dct_atoms_match_closed_form() {
    let (t_len, m) = (9usize, 7usize);
    let d = dct3(t_len, m).unwrap();
    let c = |k: usize, i: usize, n: usize| -> f64 {
        let a = if k == 0 {
            (1.0 / n as f64).sqrt()
        } else {
            (2.0 / n as f64).sqrt()
        };
        a * (PI * (2.0 * i as f64 + 1.0) * k as f64 / (2.0 * n as f64)).cos()
    };
    for &(w, v, u) in &[
        (0usize, 0usize, 0usize),
        (1, 2, 3),
        (8, 6, 0),
        (4, 0, 5),
        (3, 3, 3),
    ] {
        let k = w * m * m + v * m + u;
        for &(t, y, x) in &[(0usize, 0usize, 0usize), (2, 5, 1), (8, 6, 6), (4, 3, 2)] {
            let expect = c(w, t, t_len) * c(v, y, m) * c(u, x, m);
            let got = d.atom(k)[t * m * m + y * m + x] as f64;
            assert!(
                (got - expect).abs() < 1e-6,
                "atom ({w},{v},{u}) at ({t},{y},{x}): {got} vs {expect}"
            );
        }
    }
}

/// True when the non-zero support of the atom is a box and it takes at most 8 distinct non-zero values,
/// each on a box (separable piecewise constant with one split per axis).
fn piecewise_constant_on_boxes(atom: &[f32], t_len: usize, m: usize) -> bool {
    let at = |t: usize, y: usize, x: usize| atom[t * m * m + y * m + x];
    let nz: Vec<(usize, usize, usize)> = (0..t_len)
        .flat_map(|t| (0..m).flat_map(move |y| (0..m).map(move |x| (t, y, x))))
        .filter(|&(t, y, x)| at(t, y, x).abs() > 1e-7)
        .collect();
    let lo = |f: fn(&(usize, usize, usize)) -> usize| nz.iter().map(f).min().unwrap();
    let hi = |f: fn(&(usize, usize, usize)) -> usize| nz.iter().map(f).max().unwrap();
    let (t0, t1) = (lo(|p| p.0), hi(|p| p.0));
    let (y0, y1) = (lo(|p| p.1), hi(|p| p.1));
    let (x0, x1) = (lo(|p| p.2), hi(|p| p.2));
    if nz.len() != (t1 - t0 + 1) * (y1 - y0 + 1) * (x1 - x0 + 1) {
        return false;
    }
    let mut values: Vec<f32> = Vec::new();
    for &(t, y, x) in &nz {
        let v = at(t, y, x);
        if !values.iter().any(|&w| (w - v).abs() < 1e-6) {
            values.push(v);
        }
    }
    values.len() <= 8
}

#[test]
fn haar_atoms_are_piecewise_constant_and_first_is_dc() {
    for &(t, m) in &[(9usize, 7usize), (36, 7), (8, 8)] {
        let h = haar3(t, m).unwrap();
        let n = (t * m * m) as f32;
        assert!(h.atom(0).iter().all(|&v| (v - 1.0 / n.sqrt()).abs() < 1e-6));
        for k in 0..h.len() {
            let a = h.atom(k).to_vec();
            assert!(
                piecewise_constant_on_boxes(&a, t, m),
                "T={t} M={m} atom {k}"
            );
            if k > 0 {
                assert!(
                    a.iter().map(|&v| v as f64).sum::<f64>().abs() < 1e-4,
                    "detail atom {k} has zero mean"
                );
            }
        }
    }
    // Dyadic 1D case equals the standard Haar wavelet at the coarsest level: +1/sqrt(8) then -1/sqrt(8).
    let h = haar3(8, 1).unwrap();
    let a = h.atom(1);
    for i in 0..8 {
        let expect = if i < 4 { 1.0 } else { -1.0 } / 8f32.sqrt();
        assert!((a[i] - expect).abs() < 1e-6);
    }
}

#[test]
fn overcomplete_dct_sizes_and_norms() {
    let d = overcomplete_dct3(9, 7, 1000).unwrap();
    assert_eq!(d.len(), 1000);
    let full = overcomplete_dct3_axes(4, 3, 6, 5).unwrap();
    assert_eq!(full.len(), 150);
    // 1D factor atoms are the ksvdbox odctdict ones: check one entry independently.
    // Atom (w=1, v=0, u=0): odct_T[1] ⊗ const ⊗ const.
    let n_t = 4usize;
    let raw: Vec<f64> = (0..n_t).map(|i| (PI * i as f64 / 6.0).cos()).collect();
    let mean = raw.iter().sum::<f64>() / n_t as f64;
    let centred: Vec<f64> = raw.iter().map(|v| v - mean).collect();
    let norm = centred.iter().map(|v| v * v).sum::<f64>().sqrt();
    let k = 25; // w = 1, v = 0, u = 0
    for (t, c) in centred.iter().enumerate() {
        let expect = c / norm / 3.0; // two constant spatial factors 1/sqrt(3) each
        assert!((full.atom(k)[t * 9 + 4] as f64 - expect).abs() < 1e-6);
    }
    assert!(overcomplete_dct3(9, 7, 0).is_err());
}

#[test]
fn random_dictionary_is_seeded_and_unit_norm() {
    let a = random_dictionary(3, 4, 30, 9).unwrap();
    let b = random_dictionary(3, 4, 30, 9).unwrap();
    let c = random_dictionary(3, 4, 30, 10).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
    for k in 0..30 {
        assert!((a.atom(k).dot(&a.atom(k)) - 1.0).abs() < 1e-5);
    }
}

// ---------------------------------------------------------------------------------------------- augmentation

fn rot90_ccw(a: ArrayView2<'_, f32>) -> Array2<f32> {
    a.t().slice(s![..;-1, ..]).to_owned()
}

#[test]
fn each_transform_is_what_it_claims() {
    let (t_len, m) = (3usize, 4usize);
    let src = Array3::from_shape_fn((t_len, m, m), |(t, y, x)| (100 * t + 10 * y + x) as f32);
    let flat: Vec<f32> = src.iter().copied().collect();
    let mut seen: Vec<Vec<f32>> = Vec::new();
    for tr in PatchTransform::all() {
        let mut out = vec![0.0f32; flat.len()];
        tr.apply(&flat, t_len, m, &mut out);
        // Independent construction: time reversal, mirror (x flip), then q counter-clockwise rotations.
        let mut v = src.clone();
        if tr.reverse {
            v = v.slice(s![..;-1, .., ..]).to_owned();
        }
        let mut expect = Vec::new();
        for frame in v.outer_iter() {
            let mut f = frame.to_owned();
            if tr.mirror {
                f = f.slice(s![.., ..;-1]).to_owned();
            }
            for _ in 0..tr.quarter_turns {
                f = rot90_ccw(f.view());
            }
            expect.extend(f.iter().copied());
        }
        assert_eq!(out, expect, "{tr:?}");
        assert!(!seen.contains(&out), "{tr:?} duplicates another transform");
        seen.push(out);
    }
    assert_eq!(seen.len(), 16);
    // Counter-clockwise: the top-right corner of the source goes to the top-left.
    let q1 = PatchTransform {
        quarter_turns: 1,
        mirror: false,
        reverse: false,
    };
    assert_eq!(q1.source_index(0, 0, 0, t_len, m), (0, 0, m - 1));
}

/// A textured video: a few moving gratings and a moving edge, values in [0, 1].
fn synthetic_video(t_len: usize, h: usize, w: usize, seed: u64) -> Array3<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let comps: Vec<(f64, f64, f64, f64, f64)> = (0..3)
        .map(|_| {
            let ang: f64 = rng.random_range(0.0..PI);
            let freq: f64 = rng.random_range(0.3..0.9);
            let speed: f64 = rng.random_range(-1.5..1.5);
            let phase: f64 = rng.random_range(0.0..2.0 * PI);
            let amp: f64 = rng.random_range(0.1..0.25);
            (ang, freq, speed, phase, amp)
        })
        .collect();
    let edge_ang: f64 = rng.random_range(0.0..PI);
    let edge_speed: f64 = rng.random_range(0.5..1.5);
    Array3::from_shape_fn((t_len, h, w), |(t, y, x)| {
        let (t, y, x) = (t as f64, y as f64, x as f64);
        let mut v = 0.5;
        for &(ang, freq, speed, phase, amp) in &comps {
            let u = x * ang.cos() + y * ang.sin();
            v += amp * (freq * (u - speed * t) + phase).sin();
        }
        let u = x * edge_ang.cos() + y * edge_ang.sin() - edge_speed * t - (h as f64) / 3.0;
        v += if (u / 9.0).rem_euclid(2.0) < 1.0 {
            0.2
        } else {
            -0.2
        };
        v.clamp(0.0, 1.0) as f32
    })
}

#[test]
fn sampling_is_deterministic_thread_independent_and_correct() {
    let v1 = synthetic_video(12, 20, 18, 1);
    let mut v2 = synthetic_video(10, 16, 16, 2);
    v2.slice_mut(s![.., ..8, ..]).fill(0.5); // a flat region
    let videos = [v1.view(), v2.view()];
    let p = PatchSampling {
        patches: 300,
        patch: 4,
        frames: 3,
        seed: 11,
        ..Default::default()
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| sample_patches(&videos, &p).unwrap())
    };
    let a = run(1);
    assert_eq!(a, run(2));
    assert_ne!(
        a,
        sample_patches(&videos, &PatchSampling { seed: 12, ..p }).unwrap()
    );
    // Each patch is one of the 16 transforms of some patch of one of the videos, and is not flat.
    let n = 3 * 16;
    let mut transforms_seen = std::collections::HashSet::new();
    for row in a.outer_iter().take(60) {
        let row: Vec<f32> = row.to_vec();
        let mean = row.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
        let var = row.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(var >= 1e-4);
        let mut found = false;
        'search: for v in &videos {
            let (vt, vh, vw) = v.dim();
            for t0 in 0..=vt - 3 {
                for y0 in 0..=vh - 4 {
                    for x0 in 0..=vw - 4 {
                        let src: Vec<f32> = v
                            .slice(s![t0..t0 + 3, y0..y0 + 4, x0..x0 + 4])
                            .iter()
                            .copied()
                            .collect();
                        for (ti, tr) in PatchTransform::all().iter().enumerate() {
                            let mut out = vec![0.0; n];
                            tr.apply(&src, 3, 4, &mut out);
                            if out == row {
                                transforms_seen.insert(ti);
                                found = true;
                                break 'search;
                            }
                        }
                    }
                }
            }
        }
        assert!(found, "sampled patch not found in the videos");
    }
    assert!(
        transforms_seen.len() >= 8,
        "augmentation uses many transforms: {transforms_seen:?}"
    );
}

#[test]
fn sampling_errors() {
    let v = synthetic_video(5, 6, 6, 3);
    let p = PatchSampling {
        patches: 10,
        patch: 7,
        frames: 3,
        ..Default::default()
    };
    assert!(sample_patches(&[v.view()], &p).is_err()); // patch larger than the video
    let p = PatchSampling {
        patches: 10,
        patch: 4,
        frames: 9,
        ..Default::default()
    };
    assert!(sample_patches(&[v.view()], &p).is_err()); // shorter than T
    let flat = Array3::from_elem((5, 8, 8), 0.3f32);
    let p = PatchSampling {
        patches: 10,
        patch: 4,
        frames: 3,
        ..Default::default()
    };
    assert!(matches!(
        sample_patches(&[flat.view()], &p),
        Err(codedcam::Error::Infeasible(_))
    ));
    let mut nan = v.clone();
    nan[[1, 2, 3]] = f32::NAN;
    assert!(matches!(
        sample_patches(&[nan.view()], &p),
        Err(codedcam::Error::NonFinite { .. })
    ));
    assert!(sample_patches(&[], &p).is_err());
}

// ------------------------------------------------------------------------------------------------------- K-SVD

fn unit_rows(mut a: Array2<f32>) -> Array2<f32> {
    for mut r in a.outer_iter_mut() {
        let norm = r.dot(&r).sqrt();
        r.mapv_inplace(|v| v / norm);
    }
    a
}

/// One trial of the K-SVD paper's synthetic experiment (Section V-A): a random 20 x 50 dictionary, 1500 signals of
/// 3 atoms with N(0, 1) coefficients, white noise at 20 dB SNR, 80 iterations; returns how many atoms are recovered
/// (`|<d, d_hat>| > 0.99` for some learned atom).
fn planted_trial(seed: u64) -> usize {
    let (n, k, p) = (20usize, 50usize, 1500usize);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let truth = unit_rows(Array2::from_shape_simple_fn((k, n), || {
        rng.sample::<f32, _>(StandardNormal)
    }));
    let mut x = Array2::<f32>::zeros((p, n));
    for mut row in x.outer_iter_mut() {
        let chosen = rand::seq::index::sample(&mut rng, k, 3);
        for j in chosen.iter() {
            let c: f32 = rng.sample(StandardNormal);
            row.scaled_add(c, &truth.row(j));
        }
        let power = row.dot(&row) / n as f32;
        let sigma = (power / 100.0).sqrt(); // 20 dB
        row.iter_mut()
            .for_each(|v| *v += sigma * rng.sample::<f32, _>(StandardNormal));
    }
    let params = KsvdParams {
        atoms: k,
        coding: OmpParams::sparsity(3),
        iterations: 80,
        seed: 5,
        ..Default::default()
    };
    // n = 20 = T * M * M with T = 5, M = 2.
    let d = ksvd::ksvd(x.view(), 5, 2, &params).unwrap();
    let c = d.atoms().dot(&truth.t()); // (learned, true)
    (0..k)
        .filter(|&j| (0..k).any(|i| c[[i, j]].abs() > 0.99))
        .count()
}

#[test]
fn ksvd_recovers_a_planted_dictionary() {
    // The paper reports the mean over trials (about 92-96 % at 20 dB); single trials vary (one seed of 14 that we
    // tried reached only 42/50, stuck in a local minimum), so we require the mean of the first five seeds to reach
    // 90 % and every trial 80 %.
    let counts: Vec<usize> = (1..=5).map(planted_trial).collect();
    let total: usize = counts.iter().sum();
    assert!(
        total * 10 >= 5 * 50 * 9,
        "recovered {counts:?} of 50 atoms per trial"
    );
    assert!(
        counts.iter().all(|&c| c * 10 >= 50 * 8),
        "recovered {counts:?} of 50 atoms per trial"
    );
}

fn small_problem() -> (Array2<f32>, KsvdParams) {
    let v = synthetic_video(16, 24, 24, 7);
    let x = sample_patches(
        &[v.view()],
        &PatchSampling {
            patches: 600,
            patch: 4,
            frames: 2,
            seed: 3,
            ..Default::default()
        },
    )
    .unwrap();
    let params = KsvdParams {
        atoms: 40,
        coding: OmpParams::sparsity(3),
        iterations: 4,
        seed: 9,
        ..Default::default()
    };
    (x, params)
}

#[test]
fn resume_gives_identical_dictionary_and_threads_do_not_matter() {
    let (x, params) = small_problem();
    let pool = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let mut infos = Vec::new();
    let full = pool(2).install(|| {
        train(x.view(), 2, 4, &params, None, |i, s| {
            assert_eq!(i.iteration, s.iteration);
            infos.push(*i);
            ControlFlow::Continue(())
        })
        .unwrap()
    });
    assert_eq!(full.iteration, 4);
    assert_eq!(infos.len(), 4);
    // Interrupted after 2 iterations by the observer, then resumed from the checkpoint.
    let mut checkpoint: Option<KsvdState> = None;
    let half = pool(2).install(|| {
        train(x.view(), 2, 4, &params, None, |i, s| {
            checkpoint = Some(s.clone());
            if i.iteration == 2 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        })
        .unwrap()
    });
    assert_eq!(half.iteration, 2);
    assert_eq!(checkpoint.as_ref().unwrap(), &half);
    let resumed = pool(2).install(|| {
        train(x.view(), 2, 4, &params, checkpoint, |_, _| {
            ControlFlow::Continue(())
        })
        .unwrap()
    });
    assert_eq!(resumed.dictionary.atoms(), full.dictionary.atoms());
    let single = pool(1).install(|| {
        train(x.view(), 2, 4, &params, None, |_, _| {
            ControlFlow::Continue(())
        })
        .unwrap()
    });
    assert_eq!(single.dictionary.atoms(), full.dictionary.atoms());
    // Training reduces the representation error (first vs last iteration).
    assert!(infos[3].rms_error < infos[0].rms_error, "{infos:?}");
    // A different seed gives a different dictionary.
    let other = train(
        x.view(),
        2,
        4,
        &KsvdParams { seed: 10, ..params },
        None,
        |_, _| ControlFlow::Continue(()),
    )
    .unwrap();
    assert_ne!(other.dictionary.atoms(), full.dictionary.atoms());
}

#[test]
fn learned_beats_analytic_dictionaries_on_held_out_patches() {
    let video = synthetic_video(24, 48, 48, 42);
    let (t_len, m) = (4usize, 4usize);
    let train_v = video.slice(s![..12, .., ..]);
    let test_v = video.slice(s![12.., .., ..]);
    let sampling = PatchSampling {
        patches: 4000,
        patch: m,
        frames: t_len,
        seed: 1,
        ..Default::default()
    };
    let x = sample_patches(&[train_v], &sampling).unwrap();
    let held = sample_patches(
        &[test_v],
        &PatchSampling {
            patches: 1500,
            seed: 2,
            augment: false,
            ..sampling
        },
    )
    .unwrap();
    let k = t_len * m * m;
    let coding = OmpParams::sparsity(3);
    let params = KsvdParams {
        atoms: k,
        coding,
        iterations: 15,
        seed: 3,
        init: KsvdInit::OvercompleteDct,
        ..Default::default()
    };
    let learned = ksvd::ksvd(x.view(), t_len, m, &params).unwrap();
    let rms = |d: &Dictionary| representation_error(d, held.view(), &coding).unwrap().rms;
    let l = rms(&learned);
    let dct = rms(&dct3(t_len, m).unwrap());
    let haar = rms(&haar3(t_len, m).unwrap());
    let rnd = rms(&random_dictionary(t_len, m, k, 4).unwrap());
    assert!(
        l < dct && l < haar && l < rnd,
        "learned {l}, DCT {dct}, Haar {haar}, random {rnd}"
    );
}

#[test]
fn ksvd_errors() {
    let (x, params) = small_problem();
    let run = |p: &KsvdParams, x: &Array2<f32>| {
        train(x.view(), 2, 4, p, None, |_, _| ControlFlow::Continue(()))
    };
    assert!(run(&KsvdParams { atoms: 0, ..params }, &x).is_err());
    assert!(run(
        &KsvdParams {
            atoms: 601,
            ..params
        },
        &x
    )
    .is_err());
    assert!(run(
        &KsvdParams {
            coding: OmpParams::sparsity(0),
            ..params
        },
        &x
    )
    .is_err());
    let mut bad = x.clone();
    bad[[5, 5]] = f32::NAN;
    assert!(matches!(
        run(&params, &bad),
        Err(codedcam::Error::NonFinite { .. })
    ));
    assert!(
        train(x.view(), 3, 4, &params, None, |_, _| ControlFlow::Continue(
            ()
        ))
        .is_err()
    ); // wrong T
       // A checkpoint of the wrong size.
    let state = KsvdState {
        dictionary: dct3(2, 4).unwrap(),
        iteration: 1,
    };
    assert!(train(x.view(), 2, 4, &params, Some(state), |_, _| {
        ControlFlow::Continue(())
    })
    .is_err());
    assert!(merge(&[]).is_err());
}

#[test]
fn merge_concatenates() {
    let a = random_dictionary(2, 3, 5, 1).unwrap();
    let b = random_dictionary(2, 3, 7, 2).unwrap();
    let m = merge(&[a.clone(), b.clone()]).unwrap();
    assert_eq!(m.len(), 12);
    assert_eq!(m.atom(4), a.atom(4));
    assert_eq!(m.atom(5), b.atom(0));
}

#[test]
fn temporal_resampling_keeps_motion_and_inverts_where_it_can() {
    // Random 9-frame atoms: up to 18 frames (each slot split in two) and back is the identity.
    let mut state = 7u64;
    let mut rnd = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 33) as f32 / (1u64 << 31) as f32) - 0.5
    };
    let atoms = ndarray::Array2::from_shape_fn((5, 9 * 9), |_| rnd());
    let d = Dictionary::normalized(atoms, 9, 3).unwrap();
    let up = d.resample_frames(18).unwrap();
    assert_eq!((up.len(), up.frames(), up.patch()), (5, 18, 3));
    // Upsampling repeats each sub-frame twice (then renormalises by 1/sqrt 2).
    for k in 0..5 {
        for t in 0..18 {
            for p in 0..9 {
                let (a, b) = (up.atom(k)[t * 9 + p], d.atom(k)[(t / 2) * 9 + p]);
                assert!((a - b / 2f32.sqrt()).abs() < 1e-6);
            }
        }
    }
    let back = up.resample_frames(9).unwrap();
    for (a, b) in back.atoms().iter().zip(d.atoms().iter()) {
        assert!((a - b).abs() < 1e-5);
    }
    // 9 to 6: slot u of 6 covers one and a half old slots.
    let six = d.resample_frames(6).unwrap();
    let raw: Vec<f32> = (0..6 * 9)
        .map(|i| {
            let (u, p) = (i / 9, i % 9);
            let (t0, half) = if u % 2 == 0 {
                (3 * u / 2, 0)
            } else {
                (3 * u / 2, 1)
            };
            // u even: slots t0 (whole) and t0 + 1 (half); u odd: t0 (half) and t0 + 1 (whole).
            let a = d.atom(0);
            let (w0, w1) = if half == 0 { (1.0, 0.5) } else { (0.5, 1.0) };
            (w0 * a[t0 * 9 + p] + w1 * a[(t0 + 1) * 9 + p]) / 1.5
        })
        .collect();
    let n = raw.iter().map(|v| v * v).sum::<f32>().sqrt();
    for (i, &v) in raw.iter().enumerate() {
        assert!((six.atom(0)[i] - v / n).abs() < 1e-5, "sample {i}");
    }
    // A flicker that the new sub-frames average away is dropped; a dictionary of nothing else is an error.
    let flicker = ndarray::array![[1.0f32, -1.0], [1.0, 1.0]];
    let d2 = Dictionary::normalized(flicker, 2, 1).unwrap();
    assert_eq!(d2.resample_frames(1).unwrap().len(), 1);
    let only = Dictionary::normalized(ndarray::array![[1.0f32, -1.0]], 2, 1).unwrap();
    assert!(only.resample_frames(1).is_err());
}
