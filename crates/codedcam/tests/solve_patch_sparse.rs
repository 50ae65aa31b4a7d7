//! Tests of the patch-sparse (per-patch OMP) reconstruction against planted solutions and against a
//! straightforward reference implementation written here.

use codedcam::cpu::Kernel;
use codedcam::dict::Dictionary;
use codedcam::sensing::CodedExposure;
use codedcam::solve::patch_sparse::{reconstruct, reconstruct_atoms_into, reconstruct_into};
use codedcam::solve::{PatchSparseParams, Progress, SensingPath, StopRule, Tolerance};
use codedcam::Error;
use ndarray::{Array1, Array2, Array3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::sync::Mutex;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Each pixel open on `[s, s+l)`, `s` uniform in `0..=t-l`.
/// The forward model of `mask`, as the solvers take it.
fn op(mask: &Array3<f32>) -> CodedExposure {
    CodedExposure::new(mask.clone()).unwrap()
}

fn bump_mask(t: usize, h: usize, w: usize, l: usize, seed: u64) -> Array3<f32> {
    let mut r = rng(seed);
    let mut m = Array3::zeros((t, h, w));
    for y in 0..h {
        for x in 0..w {
            let s = r.random_range(0..=t - l);
            for ti in s..s + l {
                m[[ti, y, x]] = 1.0;
            }
        }
    }
    m
}

fn gaussian_dict(k: usize, t: usize, m: usize, seed: u64) -> Dictionary {
    let mut r = rng(seed);
    let a = Array2::from_shape_simple_fn((k, t * m * m), || r.sample::<f32, _>(StandardNormal));
    Dictionary::normalized(a, t, m).unwrap()
}

/// A k-sparse code with random support and coefficients of magnitude in [0.5, 1.5].
fn sparse_code(kk: usize, k: usize, r: &mut ChaCha8Rng) -> Vec<(usize, f32)> {
    let mut support: Vec<usize> = Vec::new();
    while support.len() < k {
        let i = r.random_range(0..kk);
        if !support.contains(&i) {
            support.push(i);
        }
    }
    support
        .into_iter()
        .map(|i| {
            let mag = r.random_range(0.5f32..1.5);
            (i, if r.random::<bool>() { mag } else { -mag })
        })
        .collect()
}

/// `D·α` as a `(T, M, M)` patch.
fn synth(d: &Dictionary, code: &[(usize, f32)]) -> Array3<f32> {
    let (t, m) = (d.frames(), d.patch());
    let mut v = Array1::<f32>::zeros(d.dim());
    for &(i, c) in code {
        v.scaled_add(c, &d.atom(i));
    }
    v.into_shape_with_order((t, m, m)).unwrap()
}

fn max_abs_diff(a: &Array3<f32>, b: &Array3<f32>) -> f32 {
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

fn exact_params(stride: usize) -> PatchSparseParams {
    PatchSparseParams {
        rule: StopRule::Error {
            tolerance: Tolerance::Relative(1e-5),
            max_atoms: Some(10),
        },
        stride,
        ..PatchSparseParams::default()
    }
}

#[test]
fn omp_recovers_planted_codes_through_the_patch_sensing_matrix() {
    let (t, m, kk) = (9, 7, 400);
    let d = gaussian_dict(kk, t, m, 11);
    let mut r = rng(12);
    let mut worst = 0f32;
    for trial in 0..24u64 {
        let k = 3 + (trial as usize % 3); // 3, 4, 5 atoms
        let l = 2 + (trial as usize % 2); // bump 2 or 3
        let mask = bump_mask(t, m, m, l, 100 + trial);
        let code = sparse_code(kk, k, &mut r);
        let truth = synth(&d, &code);
        let coded = CodedExposure::new(mask.clone())
            .unwrap()
            .apply(truth.view())
            .unwrap();
        let (est, info) =
            reconstruct(&op(&mask), coded.view(), &d, &exact_params(1), None).unwrap();
        assert_eq!(info.patches, 1);
        // OMP may pick a wrong atom on the way (its coefficient then goes to zero), never more than the cap.
        assert!(
            info.mean_atoms >= k as f64 && info.mean_atoms <= 10.0,
            "trial {trial}: {} atoms",
            info.mean_atoms
        );
        let err = max_abs_diff(&est, &truth);
        worst = worst.max(err);
        assert!(
            err < 1e-4,
            "trial {trial} (k = {k}, L = {l}): max error {err}"
        );
    }
    assert!(worst < 1e-4);
}

#[test]
fn tiled_planted_video_is_recovered_with_stride_m() {
    let (t, m, kk) = (9, 7, 300);
    let d = gaussian_dict(kk, t, m, 21);
    let (h, w) = (3 * m, 4 * m);
    let mask = bump_mask(t, h, w, 3, 22);
    let mut r = rng(23);
    let mut truth = Array3::<f32>::zeros((t, h, w));
    for ty in 0..3 {
        for tx in 0..4 {
            let code = sparse_code(kk, 3 + (ty + tx) % 3, &mut r);
            truth
                .slice_mut(ndarray::s![.., ty * m..(ty + 1) * m, tx * m..(tx + 1) * m])
                .assign(&synth(&d, &code));
        }
    }
    let coded = CodedExposure::new(mask.clone())
        .unwrap()
        .apply(truth.view())
        .unwrap();
    let (est, info) = reconstruct(&op(&mask), coded.view(), &d, &exact_params(m), None).unwrap();
    assert_eq!(info.patches, 12);
    assert!(matches!(info.sensing, SensingPath::Table { .. }));
    let err = max_abs_diff(&est, &truth);
    assert!(err < 1e-4, "max error {err}");
}

#[allow(clippy::needless_range_loop)] // the reference is written with plain indices on purpose
/// Straightforward reference: explicit A_p in f64, column-normalised OMP with least squares by normal
/// equations (Gaussian elimination), estimates averaged over the grid.
fn reference(
    mask: &Array3<f32>,
    coded: &Array2<f32>,
    d: &Dictionary,
    p: &PatchSparseParams,
) -> Array3<f32> {
    let (t, h, w) = mask.dim();
    let m = d.patch();
    let n = m * m;
    let kk = d.len();
    let pos = |len: usize| {
        let mut v: Vec<usize> = (0..=len - m).step_by(p.stride).collect();
        if *v.last().unwrap() != len - m {
            v.push(len - m);
        }
        v
    };
    let mut sum = Array3::<f64>::zeros((t, h, w));
    let mut cnt = Array2::<f64>::zeros((h, w));
    for &y0 in &pos(h) {
        for &x0 in &pos(w) {
            // A_p (n x K) and I_p.
            let mut a = vec![vec![0f64; kk]; n];
            let mut yv = vec![0f64; n];
            for y in 0..m {
                for x in 0..m {
                    let j = y * m + x;
                    yv[j] = coded[[y0 + y, x0 + x]] as f64;
                    for (k, row) in a[j].iter_mut().enumerate() {
                        let atom = d.atom(k);
                        *row = (0..t)
                            .map(|ti| mask[[ti, y0 + y, x0 + x]] as f64 * atom[ti * n + j] as f64)
                            .sum();
                    }
                }
            }
            let nu: Vec<f64> = (0..kk)
                .map(|k| (0..n).map(|j| a[j][k] * a[j][k]).sum::<f64>().sqrt())
                .collect();
            let ynorm2: f64 = yv.iter().map(|v| v * v).sum();
            let eps = p.rule.residual_sq_bound(ynorm2).unwrap_or(0.0);
            let cap = p.rule.max_atoms().unwrap_or(n).min(255);
            let mut sel: Vec<usize> = Vec::new();
            let mut coef: Vec<f64> = Vec::new();
            let mut r = yv.clone();
            let mut rn = ynorm2;
            while sel.len() < cap && rn > eps && rn > 0.0 {
                let mut best = (0f64, usize::MAX);
                for k in 0..kk {
                    if sel.contains(&k) || nu[k] * nu[k] <= 1e-10 {
                        continue;
                    }
                    let c: f64 = (0..n).map(|j| a[j][k] * r[j]).sum::<f64>() / nu[k];
                    if c * c > best.0 {
                        best = (c * c, k);
                    }
                }
                if best.1 == usize::MAX {
                    break;
                }
                sel.push(best.1);
                // Least squares on the selected (unnormalised) columns: (AᵀA) c = Aᵀ y.
                let s = sel.len();
                let mut g = vec![vec![0f64; s + 1]; s];
                for (i1, &k1) in sel.iter().enumerate() {
                    for (i2, &k2) in sel.iter().enumerate() {
                        g[i1][i2] = (0..n).map(|j| a[j][k1] * a[j][k2]).sum();
                    }
                    g[i1][s] = (0..n).map(|j| a[j][k1] * yv[j]).sum();
                }
                for c in 0..s {
                    let piv = (c..s)
                        .max_by(|&i, &j| g[i][c].abs().total_cmp(&g[j][c].abs()))
                        .unwrap();
                    g.swap(c, piv);
                    for rr in 0..s {
                        if rr != c {
                            let f = g[rr][c] / g[c][c];
                            for cc in c..=s {
                                g[rr][cc] -= f * g[c][cc];
                            }
                        }
                    }
                }
                coef = (0..s).map(|i| g[i][s] / g[i][i]).collect();
                for j in 0..n {
                    r[j] = yv[j]
                        - sel
                            .iter()
                            .zip(&coef)
                            .map(|(&k, c)| a[j][k] * c)
                            .sum::<f64>();
                }
                rn = r.iter().map(|v| v * v).sum();
            }
            for ti in 0..t {
                for y in 0..m {
                    for x in 0..m {
                        let i = ti * n + y * m + x;
                        let v: f64 = sel
                            .iter()
                            .zip(&coef)
                            .map(|(&k, c)| c * d.atom(k)[i] as f64)
                            .sum();
                        sum[[ti, y0 + y, x0 + x]] += v;
                    }
                }
            }
            for y in 0..m {
                for x in 0..m {
                    cnt[[y0 + y, x0 + x]] += 1.0;
                }
            }
        }
    }
    Array3::from_shape_fn((t, h, w), |(ti, y, x)| {
        (sum[[ti, y, x]] / cnt[[y, x]]) as f32
    })
}

fn random_video(t: usize, h: usize, w: usize, seed: u64) -> Array3<f32> {
    let mut r = rng(seed);
    Array3::from_shape_simple_fn((t, h, w), || r.random::<f32>())
}

fn check_against_reference(mask: Array3<f32>, expect_table: bool) {
    let (t, h, w) = mask.dim();
    let d = gaussian_dict(60, t, 5, 31);
    let video = random_video(t, h, w, 32);
    let coded = CodedExposure::new(mask.clone())
        .unwrap()
        .apply(video.view())
        .unwrap();
    let p = PatchSparseParams {
        rule: StopRule::Error {
            tolerance: Tolerance::Relative(0.05),
            max_atoms: Some(4),
        },
        stride: 2,
        ..PatchSparseParams::default()
    };
    let (fast, info) = reconstruct(&op(&mask), coded.view(), &d, &p, None).unwrap();
    assert_eq!(
        matches!(info.sensing, SensingPath::Table { .. }),
        expect_table,
        "{:?}",
        info.sensing
    );
    let slow = reference(&mask, &coded, &d, &p);
    let scale = slow.iter().fold(0f32, |a, v| a.max(v.abs()));
    let err = max_abs_diff(&fast, &slow);
    assert!(
        err <= 1e-5 * scale.max(1.0),
        "max difference {err} (scale {scale})"
    );
}

#[test]
fn fast_path_matches_reference_binary_bump_mask() {
    check_against_reference(bump_mask(6, 12, 13, 2, 33), true);
}

#[test]
fn fast_path_matches_reference_real_valued_mask() {
    let mut r = rng(34);
    let mask = Array3::from_shape_simple_fn((6, 12, 13), || r.random::<f32>());
    check_against_reference(mask, false);
}

fn run_with_threads(
    mask: &Array3<f32>,
    coded: &Array2<f32>,
    d: &Dictionary,
    threads: usize,
) -> Vec<u32> {
    let p = PatchSparseParams {
        threads: Some(threads),
        ..PatchSparseParams::default()
    };
    let (v, _) = reconstruct(&op(mask), coded.view(), d, &p, None).unwrap();
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn output_is_bitwise_identical_for_1_2_4_threads() {
    let (t, h, w) = (8, 30, 41);
    let d = gaussian_dict(300, t, 7, 41);
    let video = random_video(t, h, w, 42);
    let mut r = rng(43);
    for mask in [
        bump_mask(t, h, w, 3, 44),
        Array3::from_shape_simple_fn((t, h, w), || r.random::<f32>()),
    ] {
        let coded = CodedExposure::new(mask.clone())
            .unwrap()
            .apply(video.view())
            .unwrap();
        let one = run_with_threads(&mask, &coded, &d, 1);
        assert_eq!(one, run_with_threads(&mask, &coded, &d, 2));
        assert_eq!(one, run_with_threads(&mask, &coded, &d, 4));
    }
}

#[test]
fn never_open_pixel_is_reported_and_reconstruction_runs() {
    let (t, h, w) = (6, 10, 11);
    let mut mask = bump_mask(t, h, w, 2, 51);
    for ti in 0..t {
        mask[[ti, 3, 4]] = 0.0;
        mask[[ti, 8, 1]] = 0.0;
    }
    let d = gaussian_dict(80, t, 5, 52);
    let video = random_video(t, h, w, 53);
    let coded = CodedExposure::new(mask.clone())
        .unwrap()
        .apply(video.view())
        .unwrap();
    let (est, info) = reconstruct(
        &op(&mask),
        coded.view(),
        &d,
        &PatchSparseParams::default(),
        None,
    )
    .unwrap();
    let no = info.never_open.expect("never-open pixels reported");
    assert_eq!(no.count, 2);
    assert_eq!(no.first, (3, 4));
    assert!(est.iter().all(|v| v.is_finite()));
    // A fully sampled mask reports nothing.
    let full = bump_mask(t, h, w, 2, 54);
    let coded = CodedExposure::new(full.clone())
        .unwrap()
        .apply(video.view())
        .unwrap();
    let (_, info) = reconstruct(
        &op(&full),
        coded.view(),
        &d,
        &PatchSparseParams::default(),
        None,
    )
    .unwrap();
    assert_eq!(info.never_open, None);
}

#[test]
fn observer_reports_progress_up_to_total() {
    let (t, h, w) = (6, 40, 40);
    let d = gaussian_dict(50, t, 5, 61);
    let mask = bump_mask(t, h, w, 2, 62);
    let coded = CodedExposure::new(mask.clone())
        .unwrap()
        .apply(random_video(t, h, w, 63).view())
        .unwrap();
    let seen = Mutex::new(Vec::<Progress>::new());
    let obs = |p: Progress| seen.lock().unwrap().push(p);
    let params = PatchSparseParams {
        progress_interval: 50,
        ..PatchSparseParams::default()
    };
    let (_, info) = reconstruct(&op(&mask), coded.view(), &d, &params, Some(&obs)).unwrap();
    let seen = seen.into_inner().unwrap();
    assert_eq!(info.patches, 1296);
    assert!(seen.len() >= 2, "{seen:?}");
    assert!(seen.iter().all(|p| p.total == 1296 && p.done <= 1296));
    assert_eq!(seen.iter().map(|p| p.done).max(), Some(1296));
}

#[test]
fn into_buffer_matches_allocating_call() {
    let (t, h, w) = (6, 9, 9);
    let d = gaussian_dict(40, t, 4, 71);
    let mask = bump_mask(t, h, w, 2, 72);
    let coded = CodedExposure::new(mask.clone())
        .unwrap()
        .apply(random_video(t, h, w, 73).view())
        .unwrap();
    let p = PatchSparseParams::default();
    let (a, _) = reconstruct(&op(&mask), coded.view(), &d, &p, None).unwrap();
    let mut b = Array3::<f32>::from_elem((t, h, w), 7.0);
    reconstruct_into(&op(&mask), coded.view(), &d, &p, None, b.view_mut()).unwrap();
    assert_eq!(a, b);
}

#[test]
fn errors_name_what_disagrees() {
    let (t, h, w) = (6, 10, 10);
    let d = gaussian_dict(20, t, 5, 81);
    let mask = bump_mask(t, h, w, 2, 82);
    let coded = Array2::<f32>::zeros((h, w));
    let p = PatchSparseParams::default();
    // Mask with the wrong number of sub-frames.
    let m7 = bump_mask(7, h, w, 2, 83);
    match reconstruct(&op(&m7), coded.view(), &d, &p, None) {
        Err(Error::Shape { what, .. }) => assert!(what.contains("sub-frames"), "{what}"),
        other => panic!("expected a shape error, got {other:?}"),
    }
    // Coded image of the wrong size.
    let c2 = Array2::<f32>::zeros((h, w + 1));
    match reconstruct(&op(&mask), c2.view(), &d, &p, None) {
        Err(Error::Shape { what, .. }) => assert!(what.contains("coded image"), "{what}"),
        other => panic!("expected a shape error, got {other:?}"),
    }
    // Output buffer of the wrong size.
    let mut out = Array3::<f32>::zeros((t, h + 1, w));
    assert!(matches!(
        reconstruct_into(&op(&mask), coded.view(), &d, &p, None, out.view_mut()),
        Err(Error::Shape { .. })
    ));
    // Stride larger than the patch, and stride 0.
    for stride in [6, 0] {
        let ps = PatchSparseParams {
            stride,
            ..p.clone()
        };
        match reconstruct(&op(&mask), coded.view(), &d, &ps, None) {
            Err(Error::Param { name, .. }) => assert_eq!(name, "stride"),
            other => panic!("expected a stride error, got {other:?}"),
        }
    }
    // Sparsity 0.
    let ps = PatchSparseParams {
        rule: StopRule::Sparsity(0),
        ..p.clone()
    };
    assert!(matches!(
        reconstruct(&op(&mask), coded.view(), &d, &ps, None),
        Err(Error::Param { .. })
    ));
    // Patch larger than the image.
    let small = bump_mask(t, 4, 10, 2, 84);
    let cs = Array2::<f32>::zeros((4, 10));
    assert!(matches!(
        reconstruct(&op(&small), cs.view(), &d, &p, None),
        Err(Error::Param { .. })
    ));
    // Mask values outside [0, 1] and NaN in the coded image.
    // (the operator, which every solver takes, refuses the mask, so no solver can be given one).
    let mut bad = mask.clone();
    bad[[0, 0, 0]] = 2.0;
    assert!(matches!(CodedExposure::new(bad), Err(Error::Param { .. })));
    let mut cn = coded.clone();
    cn[[1, 1]] = f32::NAN;
    assert!(matches!(
        reconstruct(&op(&mask), cn.view(), &d, &p, None),
        Err(Error::NonFinite { .. })
    ));
    // Raw atoms: NaN, and a length that does not match T·M·M.
    let mut atoms = d.atoms().to_owned();
    atoms[[3, 7]] = f32::NAN;
    let mut out = Array3::<f32>::zeros((t, h, w));
    match reconstruct_atoms_into(
        &op(&mask),
        coded.view(),
        atoms.view(),
        t,
        5,
        &p,
        None,
        out.view_mut(),
    ) {
        Err(Error::NonFinite { what, .. }) => assert_eq!(what, "dictionary"),
        other => panic!("expected a non-finite error, got {other:?}"),
    }
    let atoms = d.atoms().to_owned();
    assert!(matches!(
        reconstruct_atoms_into(
            &op(&mask),
            coded.view(),
            atoms.view(),
            t,
            4,
            &p,
            None,
            out.view_mut()
        ),
        Err(Error::Shape { .. })
    ));
}

/// The kernels to test: every one this processor supports (the portable one always). A kernel named in
/// `CODEDCAM_TEST_KERNELS` (e.g. `avx512,vnni`) that this processor lacks fails the test.
fn kernels_under_test() -> Vec<Kernel> {
    if let Ok(list) = std::env::var("CODEDCAM_TEST_KERNELS") {
        for k in Kernel::parse_list(&list).expect("CODEDCAM_TEST_KERNELS") {
            assert!(
                k.is_supported(),
                "CODEDCAM_TEST_KERNELS asks for the {k} kernel, but this processor lacks {}",
                k.needs()
            );
        }
    }
    Kernel::supported()
}

/// Every kernel the processor supports, through the public API, on a problem with enough atoms (40 blocks)
/// that the half-precision filters skip most blocks: the FMA kernels (with their filters) give bitwise the
/// same video, for 1 and 3 threads, the portable kernel the same to rounding, and the info names the
/// kernel that ran.
#[test]
fn every_kernel_gives_the_same_video() {
    let (t, h, w) = (9, 21, 26);
    let d = gaussian_dict(2560, t, 5, 91);
    let mask = bump_mask(t, h, w, 3, 92);
    let video = random_video(t, h, w, 93);
    let coded = CodedExposure::new(mask.clone())
        .unwrap()
        .apply(video.view())
        .unwrap();
    let run = |k: Kernel, threads: usize| {
        let p = PatchSparseParams {
            kernel: Some(k),
            threads: Some(threads),
            ..PatchSparseParams::default()
        };
        let (v, info) = reconstruct(&op(&mask), coded.view(), &d, &p, None).unwrap();
        assert_eq!(info.kernel, k);
        v
    };
    let portable = run(Kernel::Portable, 2);
    let mut fma: Option<(Kernel, Array3<f32>)> = None;
    for k in kernels_under_test() {
        let v = run(k, 1);
        assert_eq!(v, run(k, 3), "{k}: 1 and 3 threads differ");
        let diff = max_abs_diff(&v, &portable);
        assert!(diff < 1e-3, "{k} vs portable: {diff}");
        if k == Kernel::Portable {
            continue;
        }
        match &fma {
            None => fma = Some((k, v)),
            Some((k0, v0)) => assert_eq!(&v, v0, "the {k} and {k0} kernels differ"),
        }
    }
}

/// A kernel this processor cannot run is an error naming what it lacks, before any work.
#[test]
fn an_unsupported_kernel_is_an_error() {
    let d = gaussian_dict(20, 4, 3, 95);
    let mask = bump_mask(4, 6, 6, 2, 96);
    let coded = Array2::<f32>::zeros((6, 6));
    for k in Kernel::ALL {
        let p = PatchSparseParams {
            kernel: Some(k),
            ..PatchSparseParams::default()
        };
        match reconstruct(&op(&mask), coded.view(), &d, &p, None) {
            Ok(_) => assert!(k.is_supported(), "{k} ran on a processor without it"),
            Err(Error::Param { name, reason }) => {
                assert!(!k.is_supported(), "{k}: {reason}");
                assert_eq!(name, "kernel");
                assert!(reason.contains(k.needs()), "{reason}");
            }
            Err(e) => panic!("{k}: unexpected error {e}"),
        }
    }
}
