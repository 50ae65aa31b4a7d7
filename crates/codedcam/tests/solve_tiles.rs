//! Tiled reconstruction is exact: the patch-sparse estimate of a tile that reaches `M − 1` pixels beyond its
//! core (its halo) equals, bit for bit, the crop of the whole-image estimate over the core. This is what lets
//! a distributed front end (the Python package's Dask path) cut an image into spatial chunks.

use codedcam::cpu::Kernel;
use codedcam::dict::Dictionary;
use codedcam::sensing::CodedExposure;
use codedcam::solve::patch_sparse::{reconstruct, reconstruct_tile, Tile};
use codedcam::solve::{PatchSparseParams, SensingPath};
use ndarray::{s, Array2, Array3, ArrayView3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// The forward model of a mask or of a tile's slice of it, as the solvers take it (one copy either way).
fn op(mask: ArrayView3<'_, f32>) -> CodedExposure {
    CodedExposure::new(mask.to_owned()).unwrap()
}

/// The single-bump masks and Gaussian dictionaries of the library's benchmark helpers.
fn bump_mask(t: usize, h: usize, w: usize, l: usize, seed: u64) -> Array3<f32> {
    codedcam::solve::bench::random_bump_mask(t, h, w, l, seed)
}

fn gaussian_dict(k: usize, t: usize, m: usize, seed: u64) -> Dictionary {
    codedcam::solve::bench::random_dictionary(k, t, m, seed).unwrap()
}

fn coded_of(mask: &Array3<f32>, seed: u64) -> Array2<f32> {
    let (t, h, w) = mask.dim();
    let mut r = rng(seed);
    // A smooth-ish random video so that OMP selects varied atoms.
    let v = Array3::from_shape_fn((t, h, w), |(ti, y, x)| {
        0.5 + 0.3 * ((y as f32 * 0.3 + ti as f32 * 0.2).sin() * (x as f32 * 0.25).cos())
    }) + Array3::from_shape_simple_fn((t, h, w), || 0.05 * r.random::<f32>());
    (mask * &v).sum_axis(ndarray::Axis(0))
}

fn bits_equal(a: ndarray::ArrayView3<f32>, b: ndarray::ArrayView3<f32>) -> bool {
    a.shape() == b.shape()
        && a.iter()
            .zip(b.iter())
            .all(|(x, y)| x.to_bits() == y.to_bits())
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

/// [`check_tiles_with`] for every kernel under test.
fn check_tiles(
    mask: &Array3<f32>,
    dict: &Dictionary,
    params: &PatchSparseParams,
    cuts_y: &[usize],
    cuts_x: &[usize],
) {
    for kernel in kernels_under_test() {
        let p = PatchSparseParams {
            kernel: Some(kernel),
            ..params.clone()
        };
        check_tiles_with(mask, dict, &p, cuts_y, cuts_x);
    }
}

/// Reconstructs every core of a `rows × cols` split of the image from its halo tile and compares with the
/// whole-image estimate.
fn check_tiles_with(
    mask: &Array3<f32>,
    dict: &Dictionary,
    params: &PatchSparseParams,
    cuts_y: &[usize],
    cuts_x: &[usize],
) {
    let (_, h, w) = mask.dim();
    let coded = coded_of(mask, 3);
    let (whole, _) = reconstruct(&op(mask.view()), coded.view(), dict, params, None).unwrap();
    let halo = dict.patch() - 1;
    let ys: Vec<usize> = std::iter::once(0)
        .chain(cuts_y.iter().copied())
        .chain(std::iter::once(h))
        .collect();
    let xs: Vec<usize> = std::iter::once(0)
        .chain(cuts_x.iter().copied())
        .chain(std::iter::once(w))
        .collect();
    for wy in ys.windows(2) {
        for wx in xs.windows(2) {
            let (c0y, c1y, c0x, c1x) = (wy[0], wy[1], wx[0], wx[1]);
            let (t0y, t1y) = (c0y.saturating_sub(halo), (c1y + halo).min(h));
            let (t0x, t1x) = (c0x.saturating_sub(halo), (c1x + halo).min(w));
            let tile = Tile {
                origin: (t0y, t0x),
                image: (h, w),
            };
            let (est, _) = reconstruct_tile(
                &op(mask.slice(s![.., t0y..t1y, t0x..t1x])),
                coded.slice(s![t0y..t1y, t0x..t1x]),
                dict,
                params,
                &tile,
                None,
            )
            .unwrap();
            let core = est.slice(s![.., c0y - t0y..c1y - t0y, c0x - t0x..c1x - t0x]);
            let want = whole.slice(s![.., c0y..c1y, c0x..c1x]);
            assert!(
                bits_equal(core, want),
                "core rows {c0y}..{c1y}, cols {c0x}..{c1x} differs from the whole-image estimate (stride {}, {:?} kernel)",
                params.stride,
                params.kernel
            );
        }
    }
}

fn params(stride: usize) -> PatchSparseParams {
    codedcam::solve::OmpSettings {
        sparsity: 6,
        stride,
        ..Default::default()
    }
    .params()
}

#[test]
fn tiles_of_a_bump_mask_reconstruct_exactly_table_path() {
    let mask = bump_mask(6, 41, 57, 2, 1);
    let d = gaussian_dict(150, 6, 5, 2);
    let coded = coded_of(&mask, 3);
    let (_, info) = reconstruct(&op(mask.view()), coded.view(), &d, &params(1), None).unwrap();
    assert!(matches!(info.sensing, SensingPath::Table { .. }));
    check_tiles(&mask, &d, &params(1), &[9, 20, 33], &[4, 30, 31]);
}

#[test]
fn tiles_of_a_real_valued_mask_reconstruct_exactly_direct_path() {
    let mut r = rng(5);
    let mask = Array3::from_shape_simple_fn((4, 30, 34), || r.random::<f32>());
    let d = gaussian_dict(70, 4, 5, 6);
    check_tiles(&mask, &d, &params(1), &[13], &[10, 21]);
}

#[test]
fn a_tile_on_the_table_path_matches_a_whole_image_on_the_direct_path() {
    // 60 patterns on the left half, 60 others on the right: the whole image has 120 distinct temporal patterns
    // (direct path), each half 60 (table path).
    let (t, h, w) = (12, 24, 40);
    let mut r = rng(9);
    let pats: Vec<Vec<f32>> = (0..120)
        .map(|_| (0..t).map(|_| r.random_range(0..2) as f32).collect())
        .collect();
    let mask = Array3::from_shape_fn((t, h, w), |(ti, y, x)| {
        let p = (y * 7 + x * 3) % 60 + if x < w / 2 { 0 } else { 60 };
        pats[p][ti]
    });
    let d = gaussian_dict(90, t, 4, 10);
    let coded = coded_of(&mask, 3);
    let (_, whole) = reconstruct(&op(mask.view()), coded.view(), &d, &params(1), None).unwrap();
    assert_eq!(whole.sensing, SensingPath::Direct);
    check_tiles(&mask, &d, &params(1), &[12], &[8, 17]);
}

#[test]
fn tiles_reconstruct_exactly_with_stride_above_one() {
    let mask = bump_mask(6, 38, 45, 2, 11);
    let d = gaussian_dict(120, 6, 5, 12);
    for stride in [2, 3, 5] {
        check_tiles(&mask, &d, &params(stride), &[7, 19], &[11, 12, 30]);
    }
}

#[test]
fn a_tile_must_fit_in_its_image() {
    let mask = bump_mask(4, 20, 20, 2, 1);
    let d = gaussian_dict(30, 4, 5, 2);
    let coded = coded_of(&mask, 3);
    let sub = s![.., 0..10, 0..10];
    let tile = Tile {
        origin: (15, 0),
        image: (20, 20),
    };
    let e = reconstruct_tile(
        &op(mask.slice(sub)),
        coded.slice(s![0..10, 0..10]),
        &d,
        &params(1),
        &tile,
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("tile"), "{e}");
}
