//! Batch-OMP against the plain Cholesky OMP reference, and the stopping rules.

use codedcam::sparse::{omp_cholesky, BatchOmp, OmpParams, StopReason};
use ndarray::{Array1, Array2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn random_atoms(k: usize, n: usize, seed: u64) -> Array2<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut a = Array2::from_shape_simple_fn((k, n), || rng.sample::<f32, _>(StandardNormal));
    for mut r in a.outer_iter_mut() {
        let norm = r.dot(&r).sqrt();
        r.mapv_inplace(|v| v / norm);
    }
    a
}

/// Half the signals are sparse combinations (5 atoms) plus noise, half pure noise.
fn random_signals(atoms: &Array2<f32>, p: usize, seed: u64) -> Array2<f32> {
    let (k, n) = atoms.dim();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = Array2::<f32>::zeros((p, n));
    for (i, mut row) in x.outer_iter_mut().enumerate() {
        if i % 2 == 0 {
            for _ in 0..5 {
                let j = rng.random_range(0..k);
                let c: f32 = rng.sample(StandardNormal);
                row.scaled_add(c, &atoms.row(j));
            }
            row.iter_mut()
                .for_each(|v| *v += 0.01 * rng.sample::<f32, _>(StandardNormal));
        } else {
            row.iter_mut().for_each(|v| *v = rng.sample(StandardNormal));
        }
    }
    x
}

fn residual_sq(atoms: &Array2<f32>, x: &Array1<f32>, idx: &[usize], coefs: &[f32]) -> f64 {
    let mut r: Vec<f64> = x.iter().map(|&v| v as f64).collect();
    for (&k, &c) in idx.iter().zip(coefs) {
        for (ri, &d) in r.iter_mut().zip(atoms.row(k).iter()) {
            *ri -= c as f64 * d as f64;
        }
    }
    r.iter().map(|v| v * v).sum()
}

fn compare(
    atoms: &Array2<f32>,
    x: &Array2<f32>,
    params: &OmpParams,
) -> Vec<(Vec<usize>, StopReason)> {
    let coder = BatchOmp::new(atoms.view(), params).unwrap();
    let codes = coder.code(x.view()).unwrap();
    assert_eq!(codes.len(), x.nrows());
    let mut out = Vec::new();
    for i in 0..x.nrows() {
        let reference = omp_cholesky(atoms.view(), x.row(i), params).unwrap();
        let (idx, val) = codes.get(i);
        let idx: Vec<usize> = idx.iter().map(|&k| k as usize).collect();
        assert_eq!(idx, reference.indices, "support of signal {i}");
        for (a, b) in val.iter().zip(&reference.coefs) {
            assert!(
                (a - b).abs() < 1e-5 * (1.0 + b.abs()),
                "signal {i}: {a} vs {b}"
            );
        }
        assert_eq!(codes.stop(i), reference.stop, "stop reason of signal {i}");
        // code_one agrees with the batch.
        let one = coder.code_one(x.row(i)).unwrap();
        assert_eq!(one.indices, idx);
        out.push((idx, reference.stop));
    }
    out
}

#[test]
fn batch_omp_matches_cholesky_omp_sparsity_mode() {
    let atoms = random_atoms(80, 32, 1);
    let x = random_signals(&atoms, 200, 2);
    let params = OmpParams::sparsity(6);
    let res = compare(&atoms, &x, &params);
    for (i, (idx, stop)) in res.iter().enumerate() {
        assert_eq!(idx.len(), 6, "signal {i}");
        assert_eq!(*stop, StopReason::Sparsity);
    }
    // The least-squares property: the residual is orthogonal to the selected atoms.
    let coder = BatchOmp::new(atoms.view(), &params).unwrap();
    let codes = coder.code(x.view()).unwrap();
    let rec = codes.reconstruct(atoms.view()).unwrap();
    for i in 0..x.nrows() {
        let r = &x.row(i) - &rec.row(i);
        for &k in codes.get(i).0 {
            assert!(atoms.row(k as usize).dot(&r).abs() < 1e-4);
        }
    }
}

#[test]
fn batch_omp_matches_cholesky_omp_error_mode() {
    let atoms = random_atoms(80, 32, 3);
    let x = random_signals(&atoms, 200, 4);
    let eps = 0.5f32;
    let params = OmpParams::error(eps, Some(12));
    let res = compare(&atoms, &x, &params);
    let mut seen_tol = 0;
    let mut seen_max = 0;
    for (i, (idx, stop)) in res.iter().enumerate() {
        let xi = x.row(i).to_owned();
        let reference = omp_cholesky(atoms.view(), xi.view(), &params).unwrap();
        let e = residual_sq(&atoms, &xi, &reference.indices, &reference.coefs);
        match stop {
            StopReason::Tolerance => {
                seen_tol += 1;
                assert!(e <= (eps as f64).powi(2) * (1.0 + 1e-4), "signal {i}: {e}");
                // One atom fewer was not enough (same greedy path, truncated).
                if idx.len() > 1 {
                    let shorter =
                        omp_cholesky(atoms.view(), xi.view(), &OmpParams::sparsity(idx.len() - 1))
                            .unwrap();
                    assert!(
                        shorter.residual_sq > (eps as f64).powi(2),
                        "signal {i} stopped late"
                    );
                }
            }
            StopReason::MaxAtoms => {
                seen_max += 1;
                assert_eq!(idx.len(), 12);
                assert!(e > (eps as f64).powi(2));
            }
            other => panic!("unexpected stop {other:?} for signal {i}"),
        }
    }
    assert!(
        seen_tol > 50 && seen_max > 50,
        "both rules exercised: {seen_tol} tolerance, {seen_max} max atoms"
    );
    // The Batch-OMP error recursion equals the explicit residual.
    let coder = BatchOmp::new(atoms.view(), &params).unwrap();
    for i in 0..20 {
        let xi = x.row(i).to_owned();
        let c = coder.code_one(xi.view()).unwrap();
        let e = residual_sq(&atoms, &xi, &c.indices, &c.coefs);
        assert!(
            (c.residual_sq - e).abs() < 1e-4 * (1.0 + e),
            "{} vs {e}",
            c.residual_sq
        );
    }
}

/// A relative tolerance `ρ` stops each signal exactly where the absolute tolerance `ρ·‖x‖` of that signal does.
#[test]
fn relative_tolerance_is_the_absolute_one_scaled_by_each_signal() {
    let atoms = random_atoms(80, 32, 6);
    // Signals of very different norms, so that one absolute tolerance could not fit them all.
    let mut x = random_signals(&atoms, 120, 7);
    for (i, mut row) in x.outer_iter_mut().enumerate() {
        row.mapv_inplace(|v| v * (0.01 + (i % 7) as f32 * 3.0));
    }
    let rho = 0.3f32;
    let params = OmpParams::relative(rho, Some(12));
    let res = compare(&atoms, &x, &params);
    let mut seen_tol = 0;
    for (i, (idx, stop)) in res.iter().enumerate() {
        let xi = x.row(i).to_owned();
        let norm = (xi.iter().map(|&v| v as f64 * v as f64).sum::<f64>()).sqrt();
        let abs = omp_cholesky(
            atoms.view(),
            xi.view(),
            &OmpParams::error((rho as f64 * norm) as f32, Some(12)),
        )
        .unwrap();
        assert_eq!(&abs.indices, idx, "signal {i}");
        if *stop == StopReason::Tolerance {
            seen_tol += 1;
            let e = residual_sq(&atoms, &xi, &abs.indices, &abs.coefs);
            assert!(
                e <= (rho as f64 * norm).powi(2) * (1.0 + 1e-4),
                "signal {i}"
            );
        }
    }
    assert!(seen_tol > 30, "the tolerance stopped {seen_tol} signals");
    assert!(OmpParams::relative(f32::NAN, None)
        .validate(80, 32)
        .is_err());
    assert!(OmpParams::relative(-0.1, None).validate(80, 32).is_err());
}

#[test]
fn error_mode_zero_atoms_when_signal_already_small() {
    let atoms = random_atoms(10, 8, 5);
    let x = Array2::from_elem((1, 8), 0.01f32);
    let c = BatchOmp::new(atoms.view(), &OmpParams::error(0.1, None))
        .unwrap()
        .code(x.view())
        .unwrap();
    assert_eq!(c.get(0).0.len(), 0);
    assert_eq!(c.stop(0), StopReason::Tolerance);
}

#[test]
fn parameter_errors() {
    let atoms = random_atoms(10, 8, 5);
    assert!(BatchOmp::new(atoms.view(), &OmpParams::sparsity(0)).is_err());
    assert!(BatchOmp::new(atoms.view(), &OmpParams::sparsity(9)).is_err()); // > n
    assert!(BatchOmp::new(atoms.view(), &OmpParams::error(-1.0, None)).is_err());
    assert!(BatchOmp::new(Array2::<f32>::zeros((0, 8)).view(), &OmpParams::sparsity(1)).is_err());
    let mut bad = atoms.clone();
    bad[[2, 3]] = f32::NAN;
    assert!(BatchOmp::new(bad.view(), &OmpParams::sparsity(2)).is_err());
    let coder = BatchOmp::new(atoms.view(), &OmpParams::sparsity(2)).unwrap();
    let mut x = Array2::<f32>::zeros((2, 8));
    x[[1, 1]] = f32::INFINITY;
    assert!(coder.code(x.view()).is_err());
    assert!(omp_cholesky(
        atoms.view(),
        Array1::zeros(7).view(),
        &OmpParams::sparsity(2)
    )
    .is_err());
}

#[test]
fn coding_is_thread_count_independent() {
    let atoms = random_atoms(120, 48, 7);
    let x = random_signals(&atoms, 700, 8);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                BatchOmp::new(atoms.view(), &OmpParams::sparsity(7))
                    .unwrap()
                    .code(x.view())
                    .unwrap()
            })
    };
    assert_eq!(run(1), run(2));
}
