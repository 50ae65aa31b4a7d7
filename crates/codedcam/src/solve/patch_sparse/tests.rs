use super::driver::Problem;
use super::filter::fp16_margins;
use super::table::{LineBuf, Rows};
use super::PatchSparseParams;
use crate::cpu::Kernel;
use crate::patch::PatchGrid;
use ndarray::{Array2, Array3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The kernels to test: every one this processor supports. A kernel named in `CODEDCAM_TEST_KERNELS`
/// (e.g. `avx512,vnni`, as a CI job on such a host sets it) that this processor lacks fails the test
/// instead of being skipped.
pub(super) fn kernels_under_test() -> Vec<Kernel> {
    if let Ok(list) = std::env::var("CODEDCAM_TEST_KERNELS") {
        let wanted = Kernel::parse_list(&list).expect("CODEDCAM_TEST_KERNELS");
        for k in wanted {
            assert!(
                k.is_supported(),
                "CODEDCAM_TEST_KERNELS asks for the {k} kernel, but this processor lacks {}",
                k.needs()
            );
        }
    }
    Kernel::supported()
}

struct Case {
    mask: Array3<f32>,
    coded: Array2<f32>,
    dict: crate::dict::Dictionary,
    m: usize,
}

fn case(t: usize, h: usize, w: usize, m: usize, k: usize, bump: usize, seed: u64) -> Case {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mask = crate::solve::bench::random_bump_mask(t, h, w, bump, seed + 1);
    let dict = crate::solve::bench::random_dictionary(k, t, m, seed + 2).unwrap();
    let coded = Array2::from_shape_simple_fn((h, w), || 2.0 * r.random::<f32>());
    Case {
        mask,
        coded,
        dict,
        m,
    }
}

/// Which filter a test solve keeps: none (exact sweeps only), the half-precision table alone, the 8-bit
/// table of the AVX2 filter's later sweeps as well (where it is built), or the AVX512-FP16 arithmetic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Filter {
    Exact,
    Half,
    Int8,
    Fp16,
}

/// Which filter a solve ran: none, the half-precision table (later sweeps in bfloat16 / f16), the AVX512-FP16
/// arithmetic, or the 8-bit table (with the count of its patch sweeps, and of all patch sweeps).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Used {
    None,
    Half,
    Fp16,
    Int8 { int8: u64, all: u64 },
}

/// Solves `c` with `kernel`, keeping the tables of `filter` (and dropping the others).
fn solve(c: &Case, kernel: Kernel, filter: Filter) -> (Array3<f32>, Used) {
    let p = PatchSparseParams::default();
    let (t, h, w) = c.mask.dim();
    let grid = PatchGrid::new(h, w, c.m, p.stride).unwrap();
    let mut pb = Problem::new(
        c.mask.view(),
        c.coded.view(),
        c.dict.atoms(),
        c.m,
        &p,
        kernel,
    );
    let used = match &mut pb.rows {
        Rows::Table {
            half: hb, fp16: f, ..
        } => {
            if filter == Filter::Exact {
                *hb = LineBuf::default();
            }
            if filter != Filter::Fp16 {
                *f = false;
            }
            match (hb.is_empty(), *f) {
                (true, _) => Used::None,
                (false, false) => Used::Half,
                (false, true) => Used::Fp16,
            }
        }
        Rows::Direct { .. } => panic!("a bump mask takes the table path"),
    };
    #[cfg(target_arch = "x86_64")]
    if let Rows::Table { q8, .. } = &mut pb.rows
        && filter != Filter::Int8
    {
        *q8 = None;
    }
    let mut out = Array3::<f32>::zeros((t, h, w));
    let stats = pb.solve(&grid, None, out.view_mut());
    let used = if stats.int8_passes > 0 {
        Used::Int8 {
            int8: stats.int8_passes,
            all: stats.passes,
        }
    } else {
        used
    };
    (out, used)
}

/// Whether the 8-bit filter should run with `kernel` (AVX2 or VNNI, the half-precision table built and
/// `CODEDCAM_NO_INT8` unset).
fn int8_expected(kernel: Kernel) -> bool {
    matches!(kernel, Kernel::Avx2 | Kernel::Vnni)
        && std::env::var_os("CODEDCAM_NO_HALF").is_none()
        && std::env::var_os("CODEDCAM_NO_INT8").is_none()
}

/// Every exact kernel (portable, AVX2, AVX-512) gives the same reconstruction: bitwise for the FMA kernels,
/// which do the same per-lane arithmetic, and to rounding for the portable one (separate multiply and add).
#[test]
fn kernels_agree() {
    let c = case(6, 14, 15, 5, 150, 2, 3);
    let (scalar, _) = solve(&c, Kernel::Portable, Filter::Exact);
    let mut fma: Option<(Kernel, Array3<f32>)> = None;
    for kernel in kernels_under_test() {
        if kernel == Kernel::Portable {
            continue;
        }
        let (out, used) = solve(&c, kernel, Filter::Exact);
        assert_eq!(used, Used::None);
        let diff = out
            .iter()
            .zip(scalar.iter())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(diff < 1e-4, "{kernel} vs portable: {diff}");
        match &fma {
            None => fma = Some((kernel, out)),
            Some((k0, first)) => assert_eq!(&out, first, "the {kernel} and {k0} kernels differ"),
        }
    }
}

/// The half-precision filters (the bfloat16 table with AVX2 and the f16 table with AVX-512, read through f32
/// multiply-adds,
/// and the AVX512-FP16 multiply-adds) skip only blocks that cannot hold the selected atom, so the
/// reconstruction is bitwise that of the exact kernel alone, on a problem large enough (32 blocks of atoms)
/// that most blocks are skipped. Runs every filter this processor supports; on one with none (no AVX2 +
/// FMA) it has nothing to compare and says so.
#[test]
fn half_precision_filters_are_exact() {
    if std::env::var_os("CODEDCAM_NO_HALF").is_some() {
        println!("CODEDCAM_NO_HALF is set: no half-precision table is built, nothing to compare");
        return;
    }
    let c = case(12, 16, 19, 5, 2048, 3, 5);
    let mut compared = 0;
    for kernel in kernels_under_test() {
        if kernel == Kernel::Portable {
            continue;
        }
        let (exact, _) = solve(&c, kernel, Filter::Exact);
        let (f16, used) = solve(&c, kernel, Filter::Half);
        assert_eq!(
            used,
            Used::Half,
            "{kernel}: the half-precision filter should run"
        );
        assert_eq!(
            exact, f16,
            "{kernel}: the half-precision filter changed the result"
        );
        compared += 1;
        if kernel == Kernel::Fp16 {
            let (fp16, used) = solve(&c, kernel, Filter::Fp16);
            if std::env::var_os("CODEDCAM_NO_FP16").is_none() {
                assert_eq!(used, Used::Fp16, "the AVX512-FP16 filter should run");
            }
            assert_eq!(exact, fp16, "the AVX512-FP16 filter changed the result");
        }
        if int8_expected(kernel) {
            let (q8, used) = solve(&c, kernel, Filter::Int8);
            // Every later sweep of every patch (all but the first of each) ran the 8-bit filter.
            let patches = PatchGrid::new(16, 19, 5, 1).unwrap().len() as u64;
            assert!(
                matches!(used, Used::Int8 { int8, all } if int8 == all - patches),
                "{kernel}: the 8-bit filter should run every later sweep: {used:?}"
            );
            assert_eq!(exact, q8, "{kernel}: the 8-bit filter changed the result");
        }
    }
    if compared == 0 {
        println!(
            "no AVX2 + FMA on this machine: no half-precision filter runs, nothing to compare"
        );
    }
}

/// The margins of the AVX512-FP16 bound grow with the chain length and stay above the rounding they cover.
#[test]
fn fp16_margins_cover_the_rounding() {
    let u = 2f64.powi(-11);
    for n in [9usize, 25, 49, 81, 121, 289] {
        for group in [1usize, 2, 5, 7, 8, n] {
            let (rel, abs) = fp16_margins(n, group);
            // The roundings a product of the first group goes through: its chain, then one addition
            // per later group.
            let g = group.min(n);
            let l = (g + n.div_ceil(g) - 1) as f64;
            assert!(
                rel as f64 >= l * u + 2.0 * u,
                "n = {n}, group {group}: rel {rel}"
            );
            assert!(abs > 0.0);
        }
    }
    assert!(fp16_margins(49, 7).0 < fp16_margins(121, 7).0);
    assert!(fp16_margins(49, 7).0 < fp16_margins(49, 1).0);
    assert!(fp16_margins(49, 7).0 < fp16_margins(49, 49).0);
}

/// The filters stay exact where the column norms sit at the visibility threshold: every other block of the
/// 500 atoms (the last one partly empty) holds atoms of one voxel plus noise so faint that, in the patches
/// whose pixels miss the voxel's sub-frame (most), the column's squared norm falls within a few per cent of
/// [`MIN_COLUMN_NORM_SQ`](super::MIN_COLUMN_NORM_SQ), on both sides; such atoms score like any other (the
/// scores are normalised), so they may be selected. The reconstruction with each filter is bitwise that of the
/// exact kernel. (The filters' absolute margin, `‖r‖·2⁻¹⁸` over a column norm near `10⁻⁵`, makes every
/// block with such a column a candidate, so this checks the whole sweep there; the first sweep's bounds
/// themselves are checked lane by lane in `kernels::avx2`.)
#[test]
fn half_precision_filters_are_exact_at_the_norm_threshold() {
    if std::env::var_os("CODEDCAM_NO_HALF").is_some() {
        println!("CODEDCAM_NO_HALF is set: no half-precision table is built, nothing to compare");
        return;
    }
    let (t, h, w, m, bump, k) = (8, 16, 19, 5, 3, 500);
    let n = m * m;
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let min = super::MIN_COLUMN_NORM_SQ as f64;
    let mut atoms = Array2::<f32>::zeros((k, t * n));
    for (a, mut row) in atoms.outer_iter_mut().enumerate() {
        if (a / super::BK).is_multiple_of(2) {
            row.iter_mut()
                .for_each(|v| *v = rng.random_range(-1.0f32..1.0));
        } else {
            // Noise whose coded column over n pixels of `bump` sub-frames has a squared norm near the
            // threshold: n·bump·σ²/3 (uniform on [−σ, σ]) ≈ MIN·10^±0.02, and the voxel in the first
            // sub-frame, which only one bump position in T − L + 1 sees.
            let sigma = (3.0 * min / (n * bump) as f64 * 10f64.powf(rng.random_range(-0.02..0.02)))
                .sqrt() as f32;
            row.iter_mut()
                .for_each(|v| *v = sigma * rng.random_range(-1.0f32..1.0));
            row[rng.random_range(0..n)] = 1.0;
        }
    }
    let dict = crate::dict::Dictionary::normalized(atoms, t, m).unwrap();
    let mask = crate::solve::bench::random_bump_mask(t, h, w, bump, 22);
    let coded = Array2::from_shape_simple_fn((h, w), || 2.0 * rng.random::<f32>());
    // How many (patch, atom) columns lie within 5 % of the threshold, below and above it.
    let grid = PatchGrid::new(h, w, m, 1).unwrap();
    let (mut below, mut above) = (0, 0);
    for i in 0..grid.len() {
        let (y0, x0) = grid.position(i);
        for a in 0..k {
            let atom = dict.atom(a);
            let q: f64 = (0..n)
                .map(|j| {
                    let (y, x) = (y0 + j / m, x0 + j % m);
                    let v: f64 = (0..t)
                        .map(|ti| (mask[[ti, y, x]] * atom[ti * n + j]) as f64)
                        .sum();
                    v * v
                })
                .sum();
            if (q / min - 1.0).abs() < 0.05 {
                if q > min {
                    above += 1
                } else {
                    below += 1
                }
            }
        }
    }
    assert!(below > 100 && above > 100, "{below} below, {above} above");
    let c = Case {
        mask,
        coded,
        dict,
        m,
    };
    assert_filters_exact(&c);
}

/// [`update_best`](super::kernels::update_best) keeps the best score and, among equal ones, the lowest atom
/// not yet selected, whatever the order in which the blocks come (the filters' phase 2 takes the largest
/// bound first): every order of six blocks with ties planted within and across blocks
/// gives the result of a plain scan.
#[test]
fn best_atom_is_the_same_in_any_block_order() {
    use super::kernels::update_best;
    use super::BK;
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let nb = 6;
    for round in 0..20 {
        let mut a = vec![[0f32; BK]; nb];
        let inv = vec![[1f32; BK]; nb];
        for blk in a.iter_mut() {
            for v in blk.iter_mut() {
                // Few distinct values, so that the best score repeats.
                *v = rng.random_range(0..6) as f32 * 0.5 - 1.25;
            }
        }
        let sel: Vec<u32> = (0..round % 4)
            .map(|_| rng.random_range(0..(nb * BK) as u32))
            .collect();
        // The plain scan: the largest positive score, the lowest such atom, selected ones left out.
        let mut want = (0f32, u32::MAX);
        for (b, blk) in a.iter().enumerate() {
            for (l, &v) in blk.iter().enumerate() {
                let kk = (b * BK + l) as u32;
                if v * v > want.0 && !sel.contains(&kk) {
                    want = (v * v, kk);
                }
            }
        }
        let mut order: Vec<usize> = (0..nb).collect();
        let mut count = 0;
        // Heap's algorithm over all 720 orders.
        let mut c = vec![0usize; nb];
        let mut run = |order: &[usize]| {
            let mut best = (0f32, u32::MAX);
            for &b in order {
                update_best(&a[b], &inv[b], b, &sel, &mut best);
            }
            assert_eq!(best, want, "order {order:?}");
            count += 1;
        };
        run(&order);
        let mut i = 0;
        while i < nb {
            if c[i] < i {
                if i % 2 == 0 {
                    order.swap(0, i);
                } else {
                    order.swap(c[i], i);
                }
                run(&order);
                c[i] += 1;
                i = 0;
            } else {
                c[i] = 0;
                i += 1;
            }
        }
        assert_eq!(count, 720);
    }
}

/// Exact ties between blocks: every atom of the second half of the dictionary repeats one of the first half
/// (in another block), and each filter's reconstruction, whose phase 2 takes the candidate block with the
/// largest bound first, is bitwise that of the exact kernel, which scans them in order. (That
/// the best atom does not depend on the order, ties included, is checked directly by
/// `best_atom_is_the_same_in_any_block_order`.)
#[test]
fn half_precision_filters_break_ties_as_the_exact_kernel() {
    if std::env::var_os("CODEDCAM_NO_HALF").is_some() {
        println!("CODEDCAM_NO_HALF is set: no half-precision table is built, nothing to compare");
        return;
    }
    let mut c = case(8, 14, 17, 5, 384, 3, 41);
    let (t, m) = (8, 5);
    let mut atoms = c.dict.atoms().to_owned();
    for a in 192..384 {
        // A duplicate of an atom of another block, in a scrambled order.
        let src = (a * 37) % 192;
        let row = atoms.row(src).to_owned();
        atoms.row_mut(a).assign(&row);
    }
    c.dict = crate::dict::Dictionary::normalized(atoms, t, m).unwrap();
    assert_filters_exact(&c);
}

/// Each half-precision filter this processor supports (with and without the 8-bit table and the AVX512-FP16
/// arithmetic) gives
/// bitwise the reconstruction of the exact kernel on `c`; on a processor with none (no AVX2 + FMA) there is
/// nothing to compare, and it says so.
fn assert_filters_exact(c: &Case) {
    let mut compared = 0;
    for kernel in kernels_under_test() {
        if kernel == Kernel::Portable {
            continue;
        }
        let (exact, _) = solve(c, kernel, Filter::Exact);
        for filter in [Filter::Half, Filter::Int8, Filter::Fp16] {
            let (filtered, used) = solve(c, kernel, filter);
            assert!(
                used != Used::None,
                "{kernel}: the half-precision filter should run"
            );
            if filter == Filter::Int8 && int8_expected(kernel) {
                assert!(
                    matches!(used, Used::Int8 { int8, .. } if int8 > 0),
                    "{kernel}: the 8-bit filter should run"
                );
            }
            assert_eq!(
                exact, filtered,
                "{kernel} ({filter:?}): the filter changed the result"
            );
        }
        compared += 1;
    }
    if compared == 0 {
        println!(
            "no AVX2 + FMA on this machine: no half-precision filter runs, nothing to compare"
        );
    }
}

/// Patches of more than 1000 pixels (32 x 32), beyond the rows the AVX2 filter's margins are argued for,
/// take the exact sweeps (no half-precision or 8-bit table) instead of stopping on the filter's check, and
/// every kernel gives the exact result.
#[test]
fn patches_beyond_the_filters_reach_are_solved_exactly() {
    let c = case(4, 34, 35, 32, 70, 2, 8);
    let (scalar, _) = solve(&c, Kernel::Portable, Filter::Exact);
    for kernel in kernels_under_test() {
        let (exact, _) = solve(&c, kernel, Filter::Exact);
        let (filtered, used) = solve(&c, kernel, Filter::Int8);
        if matches!(kernel, Kernel::Avx2 | Kernel::Vnni) {
            assert_eq!(
                used,
                Used::None,
                "the {kernel} kernel's filter ran on 1024-pixel patches"
            );
        }
        assert_eq!(exact, filtered, "{kernel}");
        let diff = exact
            .iter()
            .zip(scalar.iter())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(diff < 1e-3, "{kernel} vs portable: {diff}");
    }
}
