//! The reconstruction benchmark behind `codedcam bench reconstruct` and `benches/reconstruct.rs`.
//!
//! A synthetic case: a random single-bump mask (each pixel open on `[s, s+L)`, `s` uniform), a dictionary of
//! `K` random Gaussian unit-norm atoms, a random video and its coded image; [`reconstruct_case`] runs the
//! patch-sparse reconstruction on it and reports throughput and the fraction of the machine's FMA peak that
//! the correlations reached.

use crate::dict::Dictionary;
use crate::sensing::CodedExposure;
use crate::solve::patch_sparse::{self, Observer, PatchSparseInfo, PatchSparseParams};
use crate::{Error, Result};
use ndarray::{Array1, Array2, Array3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// The measured f32 FMA peak of the 2-core development machine (GFLOP/s), used for "fraction of peak".
///
/// ```
/// assert_eq!(codedcam::solve::bench::REFERENCE_PEAK_GFLOPS, 350.0);
/// ```
pub const REFERENCE_PEAK_GFLOPS: f64 = 350.0;

/// A synthetic reconstruction case.
///
/// ```
/// let c = codedcam::solve::bench::BenchCase::paper();
/// assert_eq!((c.height, c.width, c.frames, c.atoms), (300, 450, 36, 10_000));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct BenchCase {
    /// Image height.
    pub height: usize,
    /// Image width.
    pub width: usize,
    /// Sub-frames `T`.
    pub frames: usize,
    /// Dictionary atoms `K`.
    pub atoms: usize,
    /// Patch side `M`.
    pub patch: usize,
    /// Bump length `L` of the single-bump mask.
    pub bump: usize,
    /// Seed of the mask, dictionary and video.
    pub seed: u64,
    /// Reconstruction parameters.
    pub params: PatchSparseParams,
}

impl BenchCase {
    /// The target case: 450×300, T = 36, K = 10 000, M = 7, stride 1, sparsity cap 10, bump 4.
    ///
    /// ```
    /// assert_eq!(codedcam::solve::bench::BenchCase::paper().params.rule.max_atoms(), Some(10));
    /// ```
    pub fn paper() -> Self {
        BenchCase {
            height: 300,
            width: 450,
            frames: 36,
            atoms: 10_000,
            patch: 7,
            bump: 4,
            seed: 1,
            params: PatchSparseParams {
                rule: patch_sparse::StopRule::Sparsity(10),
                ..PatchSparseParams::default()
            },
        }
    }

    /// A quick variant: 96×96, T = 36, K = 2 000.
    ///
    /// ```
    /// assert_eq!(codedcam::solve::bench::BenchCase::quick().atoms, 2000);
    /// ```
    pub fn quick() -> Self {
        BenchCase {
            height: 96,
            width: 96,
            atoms: 2000,
            ..Self::paper()
        }
    }

    /// Builds the mask, dictionary and coded image.
    ///
    /// ```
    /// let c = codedcam::solve::bench::BenchCase { height: 8, width: 8, atoms: 20, frames: 4, bump: 2,
    ///     ..codedcam::solve::bench::BenchCase::quick() };
    /// let (mask, dict, coded) = c.build().unwrap();
    /// assert_eq!((mask.dim(), dict.len(), coded.dim()), ((4, 8, 8), 20, (8, 8)));
    /// ```
    pub fn build(&self) -> Result<(Array3<f32>, Dictionary, Array2<f32>)> {
        if self.bump == 0 || self.bump > self.frames {
            return Err(Error::param(
                "bump",
                format!(
                    "must be in 1..={} (the frames), got {}",
                    self.frames, self.bump
                ),
            ));
        }
        let mask = random_bump_mask(self.frames, self.height, self.width, self.bump, self.seed);
        let dict = random_dictionary(self.atoms, self.frames, self.patch, self.seed ^ 0x5eed)?;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(3);
        let video = Array3::from_shape_simple_fn((self.frames, self.height, self.width), || {
            rng.random::<f32>()
        });
        let coded = CodedExposure::new(mask.clone())?.apply(video.view())?;
        Ok((mask, dict, coded))
    }
}

/// A random single-bump mask: each pixel open on `[s, s+L)` with `s` uniform in `0..=T−L` (seeded).
///
/// ```
/// let m = codedcam::solve::bench::random_bump_mask(6, 3, 4, 2, 7);
/// assert!(m.sum_axis(ndarray::Axis(0)).iter().all(|&v| v == 2.0));
/// ```
pub fn random_bump_mask(t: usize, h: usize, w: usize, l: usize, seed: u64) -> Array3<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(1);
    let mut mask = Array3::zeros((t, h, w));
    let l = l.clamp(1, t.max(1));
    for y in 0..h {
        for x in 0..w {
            let s = rng.random_range(0..=t - l);
            for ti in s..s + l {
                mask[[ti, y, x]] = 1.0;
            }
        }
    }
    mask
}

/// A dictionary of `k` Gaussian random unit-norm atoms of `t × m × m` samples (seeded).
///
/// ```
/// let d = codedcam::solve::bench::random_dictionary(5, 2, 3, 1).unwrap();
/// assert_eq!((d.len(), d.dim()), (5, 18));
/// ```
pub fn random_dictionary(k: usize, t: usize, m: usize, seed: u64) -> Result<Dictionary> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(2);
    let a = Array2::from_shape_simple_fn((k, t * m * m), || rng.sample::<f32, _>(StandardNormal));
    Dictionary::normalized(a, t, m)
}

/// The measured result of [`reconstruct_case`].
///
/// ```
/// # let r = codedcam::solve::bench::BenchReport { patches: 10, seconds: 2.0, patches_per_second: 5.0,
/// #     gflops: 1.0, fraction_of_peak: 0.01, setup_seconds: 0.1, mean_atoms: 10.0, correlation_flops: 2e9,
/// #     checksum: 0 };
/// assert_eq!(r.patches_per_second, r.patches as f64 / r.seconds);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct BenchReport {
    /// Patches solved.
    pub patches: usize,
    /// Time of the reconstruction call (s).
    pub seconds: f64,
    /// Time to build the synthetic case (s), not included in `seconds`.
    pub setup_seconds: f64,
    /// Patches per second.
    pub patches_per_second: f64,
    /// Mean atoms per patch.
    pub mean_atoms: f64,
    /// Correlation flops (`2·M²·K` per sweep).
    pub correlation_flops: f64,
    /// Correlation GFLOP/s over the whole call.
    pub gflops: f64,
    /// `gflops / REFERENCE_PEAK_GFLOPS`.
    pub fraction_of_peak: f64,
    /// FNV-1a hash of the reconstructed video's f32 bits (in standard order): equal for runs whose outputs
    /// are bitwise equal, as every kernel's are.
    pub checksum: u64,
}

/// Builds `case` and reconstructs it, timing the reconstruction.
///
/// ```
/// let c = codedcam::solve::bench::BenchCase { height: 16, width: 16, atoms: 64, frames: 8, bump: 2,
///     ..codedcam::solve::bench::BenchCase::quick() };
/// let (r, _info) = codedcam::solve::bench::reconstruct_case(&c, None).unwrap();
/// assert_eq!(r.patches, 100);
/// // The portable kernel reconstructs the same bits.
/// let mut p = c.clone();
/// p.params.kernel = Some(codedcam::cpu::Kernel::Portable);
/// assert_eq!(codedcam::solve::bench::reconstruct_case(&p, None).unwrap().0.checksum, r.checksum);
/// ```
pub fn reconstruct_case(
    case: &BenchCase,
    observer: Option<Observer<'_>>,
) -> Result<(BenchReport, PatchSparseInfo)> {
    let t0 = std::time::Instant::now();
    let (mask, dict, coded) = case.build()?;
    let op = CodedExposure::new(mask)?;
    let setup = t0.elapsed().as_secs_f64();
    let (video, info) =
        patch_sparse::reconstruct(&op, coded.view(), &dict, &case.params, observer)?;
    let seconds = info.elapsed.as_secs_f64();
    let checksum = video.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, v| {
        (h ^ v.to_bits() as u64).wrapping_mul(0x0100_0000_01b3)
    });
    let gflops = info.correlation_flops / seconds / 1e9;
    Ok((
        BenchReport {
            patches: info.patches,
            seconds,
            setup_seconds: setup,
            patches_per_second: info.patches as f64 / seconds,
            mean_atoms: info.mean_atoms,
            correlation_flops: info.correlation_flops,
            gflops,
            fraction_of_peak: gflops / REFERENCE_PEAK_GFLOPS,
            checksum,
        },
        info,
    ))
}

/// Explicit sensing matrices `A_p` `(M², K)` and coded patches `I_p` for `count` patches of `case`, spread
/// evenly over the patch grid: the input of the scikit-learn reference script (`benches/omp_reference.py`).
///
/// ```
/// let c = codedcam::solve::bench::BenchCase { height: 8, width: 8, atoms: 10, frames: 4, bump: 2,
///     ..codedcam::solve::bench::BenchCase::quick() };
/// let s = codedcam::solve::bench::sample_systems(&c, 3).unwrap();
/// assert_eq!(s.len(), 3);
/// assert_eq!((s[0].0.dim(), s[0].1.len()), ((49, 10), 49));
/// ```
pub fn sample_systems(case: &BenchCase, count: usize) -> Result<Vec<(Array2<f32>, Array1<f32>)>> {
    let (mask, dict, coded) = case.build()?;
    let grid =
        crate::patch::PatchGrid::new(case.height, case.width, case.patch, case.params.stride)?;
    let m = case.patch;
    let n = m * m;
    let count = count.min(grid.len()).max(1);
    let mut out = Vec::with_capacity(count);
    for i in 0..count {
        let idx = i * grid.len() / count;
        let (y0, x0) = grid.position(idx);
        let mut a = Array2::<f32>::zeros((n, dict.len()));
        let mut ip = Array1::<f32>::zeros(n);
        for y in 0..m {
            for x in 0..m {
                let j = y * m + x;
                ip[j] = coded[[y0 + y, x0 + x]];
                for k in 0..dict.len() {
                    let atom = dict.atom(k);
                    let mut s = 0f32;
                    for ti in 0..case.frames {
                        s += mask[[ti, y0 + y, x0 + x]] * atom[ti * n + j];
                    }
                    a[[j, k]] = s;
                }
            }
        }
        out.push((a, ip));
    }
    Ok(out)
}
