//! The learned-dictionary patch prior: K-SVD denoising (Elad and Aharon, IEEE TIP 2006) over space-time
//! patches.
//!
//! Every `T × M × M` patch of the video (every `stride` pixels; the last row and column of patches touch the
//! border) is coded over the dictionary by error-limited Batch-OMP (Rubinstein, Zibulevsky and Elad 2008: one
//! Gram matrix `DᵀD` shared by all patches) until its residual norm is at most `gain · σ · √n` (`n = T·M²`),
//! the noise a patch of white noise of level `σ` would carry, and the codes' patches are averaged where they
//! overlap. This is the paper's sparse model used as a denoiser, so that plug-and-play GAP can alternate it
//! with the exact projection onto the measurements.

use super::{check_io, Denoiser};
use crate::dict::Dictionary;
use crate::sparse::{BatchOmp, OmpParams};
use crate::{Error, Result};
use ndarray::{s, Array2, ArrayView3, ArrayViewMut3, Axis};
use rayon::prelude::*;

/// Patches coded per band: the working set is two `8192 × n` matrices whatever the image size (58 MB for the
/// paper's 7 × 7 × 18 patches).
const BAND_PATCHES: usize = 8192;

/// K-SVD denoising with a fixed dictionary (see the [module docs](self)).
///
/// ```
/// use codedcam::solve::prior::{Denoiser, DictDenoiser};
/// let d = codedcam::dict::dct::dct3(4, 4).unwrap();
/// let clean = ndarray::Array3::from_shape_fn((4, 12, 12), |(t, y, _)| 0.3 + 0.02 * (t + y) as f32);
/// let noisy = &clean + &ndarray::Array3::from_shape_fn((4, 12, 12), |(t, y, x)| {
///     0.05 * (((t * 7 + y * 3 + x * 5) % 5) as f32 - 2.0) / 2.0
/// });
/// let mut out = ndarray::Array3::zeros((4, 12, 12));
/// DictDenoiser::new(d, 1).unwrap().denoise(noisy.view(), 0.04, out.view_mut()).unwrap();
/// let err = |v: &ndarray::Array3<f32>| (v - &clean).mapv(|e| e * e).sum();
/// assert!(err(&out) < err(&noisy));
/// ```
#[derive(Debug, Clone)]
pub struct DictDenoiser {
    dict: Dictionary,
    /// Batch-OMP over the atoms: its Gram matrix is computed once, here, for every call.
    coder: BatchOmp,
    stride: usize,
    /// The residual target in units of the patch noise `σ·√n` (Elad and Aharon's 1.15).
    pub gain: f32,
    /// Atoms per patch at most.
    pub max_atoms: usize,
}

impl DictDenoiser {
    /// A denoiser over `dict` (its atoms are `T × M × M`; the video must have `T` sub-frames) with patches every
    /// `stride` pixels (`1..=M`; 1 is every overlapping patch, the best and the slowest).
    ///
    /// ```
    /// let d = codedcam::dict::dct::dct3(4, 4).unwrap();
    /// assert!(codedcam::solve::prior::DictDenoiser::new(d.clone(), 5).is_err()); // stride > M
    /// assert!(codedcam::solve::prior::DictDenoiser::new(d, 2).is_ok());
    /// ```
    pub fn new(dict: Dictionary, stride: usize) -> Result<Self> {
        if stride == 0 || stride > dict.patch() {
            return Err(Error::param(
                "stride",
                format!(
                    "the patch stride must be in 1..={} (the dictionary's patch size), got {stride}",
                    dict.patch()
                ),
            ));
        }
        let coder = BatchOmp::new(dict.atoms(), &OmpParams::sparsity(1))?;
        Ok(DictDenoiser {
            dict,
            coder,
            stride,
            gain: 1.15,
            max_atoms: 32,
        })
    }
}

/// Patch origins along one axis of length `len`: every `stride`, and the last one at `len − m`.
fn origins(len: usize, m: usize, stride: usize) -> Vec<usize> {
    let last = len - m;
    let mut v: Vec<usize> = (0..=last).step_by(stride).collect();
    if v.last() != Some(&last) {
        v.push(last);
    }
    v
}

impl Denoiser for DictDenoiser {
    fn name(&self) -> &'static str {
        "dict"
    }

    fn denoise(
        &mut self,
        noisy: ArrayView3<'_, f32>,
        sigma: f32,
        mut out: ArrayViewMut3<'_, f32>,
    ) -> Result<()> {
        check_io(&noisy, &out, sigma, "schedule")?;
        let (t, h, w) = noisy.dim();
        let m = self.dict.patch();
        if t != self.dict.frames() || h < m || w < m {
            return Err(Error::shape(
                "video vs dictionary",
                format!("({}, >= {m}, >= {m})", self.dict.frames()),
                &[t, h, w],
            ));
        }
        let n = self.dict.dim();
        let (ys, xs) = (origins(h, m, self.stride), origins(w, m, self.stride));
        let epsilon = self.gain * sigma * (n as f32).sqrt();
        let params = OmpParams::error(epsilon, Some(self.max_atoms.min(n)));
        let coder = self.coder.with_params(&params)?;
        // Bands of patch rows, at most about BAND_PATCHES patches each, keep the working set small whatever
        // the image size; each image row sums its patches in a fixed order (band by band, then left to right),
        // so the result is bitwise the same for any thread count.
        let rows_per_band = (BAND_PATCHES / xs.len()).max(1);
        out.fill(0.0);
        for band in ys.chunks(rows_per_band) {
            let mut patches = Array2::<f32>::zeros((band.len() * xs.len(), n));
            patches
                .outer_iter_mut()
                .into_par_iter()
                .enumerate()
                .for_each(|(i, mut row)| {
                    let (y0, x0) = (band[i / xs.len()], xs[i % xs.len()]);
                    let mut k = 0;
                    for tt in 0..t {
                        for dy in 0..m {
                            for dx in 0..m {
                                row[k] = noisy[[tt, y0 + dy, x0 + dx]];
                                k += 1;
                            }
                        }
                    }
                });
            let est = coder.code(patches.view())?.reconstruct(self.dict.atoms())?;
            let (top, bottom) = (band[0], band[band.len() - 1] + m);
            out.slice_mut(s![.., top..bottom, ..])
                .axis_iter_mut(Axis(1))
                .into_par_iter()
                .enumerate()
                .for_each(|(r, mut plane)| {
                    let y = top + r;
                    for (iy, &y0) in band.iter().enumerate() {
                        if y < y0 || y >= y0 + m {
                            continue;
                        }
                        let dy = y - y0;
                        for (ix, &x0) in xs.iter().enumerate() {
                            let e = est.row(iy * xs.len() + ix);
                            for tt in 0..t {
                                let base = (tt * m + dy) * m;
                                for dx in 0..m {
                                    plane[[tt, x0 + dx]] += e[base + dx];
                                }
                            }
                        }
                    }
                });
        }
        let count = |pos: usize, starts: &[usize]| {
            starts.iter().filter(|&&s| s <= pos && pos < s + m).count() as f32
        };
        let counts_x: Vec<f32> = (0..w).map(|x| count(x, &xs)).collect();
        out.axis_iter_mut(Axis(1))
            .into_par_iter()
            .enumerate()
            .for_each(|(y, mut plane)| {
                let cy = count(y, &ys);
                for tt in 0..t {
                    for x in 0..w {
                        plane[[tt, x]] /= cy * counts_x[x];
                    }
                }
            });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn origins_cover_the_axis_and_touch_the_border() {
        assert_eq!(origins(10, 4, 3), vec![0, 3, 6]);
        assert_eq!(origins(11, 4, 3), vec![0, 3, 6, 7]);
        assert_eq!(origins(4, 4, 2), vec![0]);
    }

    #[test]
    fn a_video_in_the_span_of_few_atoms_is_kept_at_zero_noise() {
        // At σ = 0 the pursuit runs until the residual vanishes (or max_atoms): a video whose every patch is
        // one DCT atom (a constant) comes back to rounding.
        let d = crate::dict::dct::dct3(3, 4).unwrap();
        let v = ndarray::Array3::from_elem((3, 9, 10), 0.4f32);
        let mut out = ndarray::Array3::zeros((3, 9, 10));
        DictDenoiser::new(d, 2)
            .unwrap()
            .denoise(v.view(), 0.0, out.view_mut())
            .unwrap();
        assert!(out.iter().all(|&o| (o - 0.4).abs() < 1e-5), "{out:?}");
    }
}
