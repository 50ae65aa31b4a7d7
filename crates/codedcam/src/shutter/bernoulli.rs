//! P2C2's random code (Reddy et al. 2011): every pixel open in every sub-frame with probability `p`,
//! independently. Many switches per frame, so it breaks the single-bump constraint of the paper's sensor.

use super::{check_size, Shutter};
use crate::video::BinaryMask;
use crate::{Error, Result};
use ndarray::Axis;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// An i.i.d. Bernoulli(`p`) binary mask `(frames, height, width)`, deterministic for a seed whatever the thread
/// count (one ChaCha8 stream per image row).
///
/// ```
/// let m = codedcam::shutter::random_binary_mask(8, 32, 32, 0.5, 3).unwrap();
/// let frac = m.iter().map(|&v| v as f64).sum::<f64>() / m.len() as f64;
/// assert!((frac - 0.5).abs() < 0.05);
/// assert_eq!(m, codedcam::shutter::random_binary_mask(8, 32, 32, 0.5, 3).unwrap());
/// assert!(codedcam::shutter::random_binary_mask(8, 32, 32, 1.5, 3).is_err());
/// ```
pub fn random_binary_mask(
    frames: usize,
    height: usize,
    width: usize,
    p: f64,
    seed: u64,
) -> Result<BinaryMask> {
    if !(p.is_finite() && (0.0..=1.0).contains(&p)) {
        return Err(Error::param(
            "p",
            format!("the open probability must be in [0, 1], got {p}"),
        ));
    }
    if frames == 0 || height == 0 || width == 0 {
        return Err(Error::param(
            "size",
            format!(
                "frames, height and width must be at least 1, got {frames} x {height} x {width}"
            ),
        ));
    }
    if frames
        .checked_mul(height)
        .and_then(|n| n.checked_mul(width))
        .is_none_or(|n| n > 1 << 32)
    {
        return Err(Error::param("size", "the mask would exceed 2^32 elements"));
    }
    let mut mask = BinaryMask::zeros((frames, height, width));
    mask.axis_iter_mut(Axis(1))
        .into_par_iter()
        .enumerate()
        .for_each(|(y, mut plane)| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(y as u64);
            for t in 0..frames {
                for x in 0..width {
                    plane[[t, x]] = u8::from(rng.random_bool(p));
                }
            }
        });
    Ok(mask)
}

/// P2C2's per-pixel Bernoulli(0.5) code as a [`Shutter`] (see [`ShutterKind::Bernoulli`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct Bernoulli {
    pub(super) frames: usize,
}

impl Shutter for Bernoulli {
    fn frames(&self) -> usize {
        self.frames
    }

    fn generate(&self, height: usize, width: usize, seed: u64) -> Result<BinaryMask> {
        check_size(self.frames, height, width)?;
        random_binary_mask(self.frames, height, width, 0.5, seed)
    }
}
