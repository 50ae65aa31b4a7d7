//! From training videos to a dictionary in one call, with the parameters and defaults of the front ends (the
//! command line's `train`, the Python package): patch sampling ([`training`](super::training)) then K-SVD
//! ([`ksvd`]).
//!
//! ```
//! use codedcam::dict::learn::{learn, LearnSpec};
//! let v = ndarray::Array3::from_shape_fn((6, 16, 16), |(t, y, x)| ((t + 2 * y + 3 * x) % 7) as f32 / 6.0);
//! let spec = LearnSpec { patch: 3, samples: 400, iterations: 2, ..LearnSpec::new(2, 20) };
//! let state = learn(&[v.view()], &spec, None, |_, _| std::ops::ControlFlow::Continue(())).unwrap();
//! assert_eq!((state.dictionary.len(), state.iteration), (20, 2));
//! ```

use super::ksvd::{self, KsvdInfo, KsvdInit, KsvdParams, KsvdState};
use super::training::{sample_patches, PatchSampling};
use crate::sparse::OmpParams;
use crate::{Error, Result};
use ndarray::{Array2, ArrayView2, ArrayView3};
use std::ops::ControlFlow;

/// What to learn: everything that determines the dictionary.
///
/// ```
/// let s = codedcam::dict::learn::LearnSpec::new(18, 512);
/// assert_eq!((s.patch, s.iterations, s.samples, s.augment, s.seed), (7, 10, 100_000, false, 0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnSpec {
    /// Spatial patch side `M`.
    pub patch: usize,
    /// Sub-frames `T` per patch.
    pub frames: usize,
    /// Number of atoms `K`.
    pub atoms: usize,
    /// Sparsity-limited coding: atoms per training patch [default 8, unless `tolerance` is set].
    pub sparsity: Option<usize>,
    /// Error-limited coding: target RMS error per sample in video units; the residual norm of a patch of
    /// `n = M·M·T` samples is at most `tolerance·√n`. Takes precedence over `sparsity`.
    pub tolerance: Option<f32>,
    /// With `tolerance`: at most this many atoms per patch [default `n`].
    pub max_atoms: Option<usize>,
    /// K-SVD iterations.
    pub iterations: usize,
    /// Training patches sampled from the videos.
    pub samples: usize,
    /// Augment with the 16 orientations and playback directions.
    pub augment: bool,
    /// Patches whose variance is below this are skipped as flat.
    pub min_variance: f32,
    /// Initial dictionary.
    pub init: KsvdInit,
    /// Seed of sampling, initialisation and atom updates.
    pub seed: u64,
}

impl LearnSpec {
    /// `atoms` atoms of `frames × 7 × 7`, with every other setting at the command line's default.
    ///
    /// ```
    /// assert_eq!(codedcam::dict::learn::LearnSpec::new(9, 100).min_variance, 1e-4);
    /// ```
    pub fn new(frames: usize, atoms: usize) -> Self {
        LearnSpec {
            patch: 7,
            frames,
            atoms,
            sparsity: None,
            tolerance: None,
            max_atoms: None,
            iterations: 10,
            samples: 100_000,
            augment: false,
            min_variance: PatchSampling::default().min_variance,
            init: KsvdInit::Data,
            seed: 0,
        }
    }

    /// The K-SVD parameters, validated against the number of samples.
    ///
    /// ```
    /// let s = codedcam::dict::learn::LearnSpec::new(9, 0);
    /// assert!(s.ksvd_params().unwrap_err().to_string().contains("atoms"));
    /// ```
    pub fn ksvd_params(&self) -> Result<KsvdParams> {
        let coding = match (self.sparsity, self.tolerance) {
            (_, Some(e)) => {
                if !(e.is_finite() && e >= 0.0) {
                    return Err(Error::param(
                        "tolerance",
                        format!("must be a finite RMS error >= 0, got {e}"),
                    ));
                }
                let n = (self.patch * self.patch * self.frames) as f32;
                OmpParams::error(e * n.sqrt(), self.max_atoms)
            }
            (s, None) => OmpParams::sparsity(s.unwrap_or(8)),
        };
        let params = KsvdParams {
            atoms: self.atoms,
            coding,
            iterations: self.iterations,
            seed: self.seed,
            init: self.init,
            ..KsvdParams::default()
        };
        let n = self.patch * self.patch * self.frames;
        params.validate(self.samples.max(self.atoms), n)?;
        Ok(params)
    }

    /// The patch sampling.
    ///
    /// ```
    /// let p = codedcam::dict::learn::LearnSpec::new(9, 100).sampling();
    /// assert_eq!((p.patches, p.frames, p.patch), (100_000, 9, 7));
    /// ```
    pub fn sampling(&self) -> PatchSampling {
        PatchSampling {
            patches: self.samples,
            patch: self.patch,
            frames: self.frames,
            min_variance: self.min_variance,
            augment: self.augment,
            seed: self.seed,
            ..PatchSampling::default()
        }
    }
}

/// Samples the training patches of `spec` from `videos` (`(P, T·M·M)`, one patch per row).
///
/// ```
/// use codedcam::dict::learn::{sample, LearnSpec};
/// let v = ndarray::Array3::from_shape_fn((4, 9, 9), |(t, y, x)| ((t * y + x) % 5) as f32 / 4.0);
/// let spec = LearnSpec { patch: 3, samples: 50, ..LearnSpec::new(2, 10) };
/// assert_eq!(sample(&[v.view()], &spec).unwrap().dim(), (50, 18));
/// ```
pub fn sample(videos: &[ArrayView3<'_, f32>], spec: &LearnSpec) -> Result<Array2<f32>> {
    sample_patches(videos, &spec.sampling())
}

/// Learns a dictionary from training patches `data` (`(P, T·M·M)`, e.g. from [`sample`]): K-SVD from
/// `resume` (a checkpoint) or from the start; `observer` sees every iteration (see [`ksvd::train`]).
///
/// ```
/// use codedcam::dict::learn::{learn_from, LearnSpec};
/// let x = ndarray::Array2::from_shape_fn((60, 8), |(i, j)| (((i * 7 + j * 3) % 11) as f32 - 5.0) / 5.0);
/// let spec = LearnSpec { patch: 2, samples: 60, iterations: 1, sparsity: Some(2), ..LearnSpec::new(2, 12) };
/// let s = learn_from(x.view(), &spec, None, |_, _| std::ops::ControlFlow::Continue(())).unwrap();
/// assert_eq!(s.dictionary.len(), 12);
/// ```
pub fn learn_from<F>(
    data: ArrayView2<'_, f32>,
    spec: &LearnSpec,
    resume: Option<KsvdState>,
    observer: F,
) -> Result<KsvdState>
where
    F: FnMut(&KsvdInfo, &KsvdState) -> ControlFlow<()>,
{
    let n = spec.frames * spec.patch * spec.patch;
    if data.ncols() != n {
        return Err(Error::shape(
            "training patches",
            format!("(P, {n}) for T = {}, M = {}", spec.frames, spec.patch),
            data.shape(),
        ));
    }
    let params = spec.ksvd_params()?;
    ksvd::train(data, spec.frames, spec.patch, &params, resume, observer)
}

/// Learns a dictionary from videos: [`sample`], then [`learn_from`].
///
/// ```
/// use codedcam::dict::learn::{learn, LearnSpec};
/// let v = ndarray::Array3::<f32>::zeros((4, 9, 9));
/// let spec = LearnSpec { patch: 3, samples: 50, ..LearnSpec::new(2, 10) };
/// let e = learn(&[v.view()], &spec, None, |_, _| std::ops::ControlFlow::Continue(())).unwrap_err();
/// assert!(e.to_string().contains("non-flat"));
/// ```
pub fn learn<F>(
    videos: &[ArrayView3<'_, f32>],
    spec: &LearnSpec,
    resume: Option<KsvdState>,
    observer: F,
) -> Result<KsvdState>
where
    F: FnMut(&KsvdInfo, &KsvdState) -> ControlFlow<()>,
{
    spec.ksvd_params()?;
    let data = sample(videos, spec)?;
    learn_from(data.view(), spec, resume, observer)
}
