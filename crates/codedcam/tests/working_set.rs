//! `patch_sparse::working_set` against the memory the solver really takes: this test binary counts every
//! heap allocation (a global allocator over the system one) and checks that the peak while a reconstruction
//! runs, above what was held before, is within the estimate, and the estimate within a third of it (so that
//! the bound is not vacuous), for the table path with few and with the most patterns, and the direct path,
//! on every kernel this processor runs.

use codedcam::cpu::Kernel;
use codedcam::dict::Dictionary;
use codedcam::sensing::CodedExposure;
use codedcam::solve::patch_sparse::{self, working_set, PatchSparseParams, SensingPath};
use ndarray::{Array2, Array3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn grew(size: usize) {
    let now = CURRENT.fetch_add(size, Ordering::SeqCst) + size;
    PEAK.fetch_max(now, Ordering::SeqCst);
}

// SAFETY: every call is passed on to the system allocator unchanged; only the sizes are counted.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            grew(layout.size());
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            grew(layout.size());
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract, passed on.
        unsafe { System.dealloc(ptr, layout) };
        CURRENT.fetch_sub(layout.size(), Ordering::SeqCst);
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            CURRENT.fetch_sub(layout.size(), Ordering::SeqCst);
            grew(new_size);
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// A `(T, H, W)` binary mask whose pixels cycle through `patterns` distinct temporal codes (each pixel open
/// in at least one sub-frame), or with `None` a random one (nearly every pixel its own code).
fn mask(
    t: usize,
    h: usize,
    w: usize,
    patterns: Option<usize>,
    rng: &mut ChaCha8Rng,
) -> Array3<f32> {
    let codes: Vec<u32> = match patterns {
        Some(np) => {
            assert!(np < 1 << t);
            (1..=np as u32).collect()
        }
        None => (0..h * w).map(|_| rng.random_range(1..1u32 << t)).collect(),
    };
    Array3::from_shape_fn((t, h, w), |(ti, y, x)| {
        let c = codes[(y * w + x) % codes.len()];
        ((c >> ti) & 1) as f32
    })
}

#[test]
fn the_working_set_bounds_what_the_solver_allocates() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (t, h, w, m, k) = (8, 40, 72, 7, 700);
    let atoms = Array2::from_shape_fn((k, t * m * m), |_| rng.random_range(-1.0f32..1.0));
    let dict = Dictionary::normalized(atoms, t, m).unwrap();
    let cases = [
        ("8 patterns", Some(8), true),
        ("96 patterns", Some(96), true),
        ("random", None, false),
    ];
    for (name, patterns, table) in cases {
        let mask = mask(t, h, w, patterns, &mut rng);
        let op = CodedExposure::new(mask.clone()).unwrap();
        let video = Array3::from_shape_fn((t, h, w), |_| rng.random_range(0.0f32..1.0));
        let coded = op.apply(video.view()).unwrap();
        for kernel in Kernel::supported() {
            let params = PatchSparseParams {
                kernel: Some(kernel),
                ..PatchSparseParams::default()
            };
            let estimate = working_set(mask.view(), k, m, &params, 2).unwrap();
            let mut out = Array3::<f32>::zeros((t, h, w));
            let (info, used) = pool.install(|| {
                let before = CURRENT.load(Ordering::SeqCst);
                PEAK.store(before, Ordering::SeqCst);
                let info = patch_sparse::reconstruct_into(
                    &op,
                    coded.view(),
                    &dict,
                    &params,
                    None,
                    out.view_mut(),
                )
                .unwrap();
                (info, PEAK.load(Ordering::SeqCst) - before)
            });
            assert_eq!(
                matches!(info.sensing, SensingPath::Table { .. }),
                table,
                "{name}: {:?}",
                info.sensing
            );
            if let (SensingPath::Table { patterns: got }, Some(want)) = (info.sensing, patterns) {
                assert_eq!(got, want, "{name}");
            }
            let used = used as u128;
            assert!(
                used <= estimate,
                "{name}, {kernel}: the solver took {used} bytes, above the estimate {estimate}"
            );
            assert!(
                estimate * 3 <= used * 4 + (1 << 20),
                "{name}, {kernel}: the estimate {estimate} is far above the {used} bytes taken"
            );
        }
    }
}
