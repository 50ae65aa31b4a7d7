use super::{check_bump, check_size, Shutter};
use crate::video::BinaryMask;
use crate::{Error, Result};

/// Rolling shutter: row `y` exposes during `[s(y), s(y) + L)`, constant along the row.
///
/// The start drifts linearly down the image, `s(y) = round(y · δ)`. With `skew: None`, `δ = (T − L)/(H − 1)`,
/// so the first row opens at sub-frame 0 and the last row's bump ends with the frame (the skew is visible
/// across the image). A given `skew` is `δ` in sub-frames per row; starts past `T − L` wrap
/// around modulo `T − L + 1`, as the readout of the next frame would.
///
/// ```
/// use codedcam::shutter::{Rolling, Shutter};
/// let m = Rolling { frames: 9, bump: 3, skew: None }.generate(7, 2, 0).unwrap();
/// assert_eq!(m[[0, 0, 0]], 1);   // first row opens at once
/// assert_eq!(m[[8, 6, 1]], 1);   // last row closes with the frame
/// assert_eq!(m.sum(), 3 * 7 * 2);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rolling {
    /// Sub-frames `T`.
    pub frames: usize,
    /// Bump length `L` in sub-frames.
    pub bump: usize,
    /// Start drift `δ` in sub-frames per row; `None` spreads the starts over the whole frame.
    pub skew: Option<f64>,
}

impl Shutter for Rolling {
    fn frames(&self) -> usize {
        self.frames
    }

    fn generate(&self, height: usize, width: usize, _seed: u64) -> Result<BinaryMask> {
        check_size(self.frames, height, width)?;
        check_bump(self.bump, self.frames)?;
        let span = self.frames - self.bump;
        let delta = match self.skew {
            Some(d) if !d.is_finite() || d < 0.0 => {
                return Err(Error::param(
                    "skew",
                    format!("must be a finite number of sub-frames per row >= 0, got {d}"),
                ))
            }
            Some(d) => d,
            None if height > 1 => span as f64 / (height - 1) as f64,
            None => 0.0,
        };
        let mut mask = BinaryMask::zeros((self.frames, height, width));
        for y in 0..height {
            let s = ((y as f64 * delta).round() as usize) % (span + 1);
            for t in s..s + self.bump {
                mask.slice_mut(ndarray::s![t, y, ..]).fill(1);
            }
        }
        Ok(mask)
    }
}

/// Coded rolling shutter in its interlaced high-speed mode (Gu et al., ICCP 2010).
///
/// Rows are read as `K` interlaced sub-images; row `y` belongs to sub-image `k = y mod K`, which integrates
/// during the `k`-th of `K` equal slots of the frame: `S[t, y, x] = 1` iff `⌊t·K/T⌋ = y mod K`. The
/// intra-sub-image readout skew (`⌊y/K⌋` row times) is below one sub-frame and is neglected. When `K` does not
/// divide `T` the slots differ in length by one sub-frame.
///
/// ```
/// use codedcam::shutter::{CodedRolling, Shutter};
/// let m = CodedRolling { frames: 9, subimages: 3 }.generate(6, 1, 0).unwrap();
/// assert_eq!((0..9).map(|t| m[[t, 1, 0]]).collect::<Vec<_>>(), vec![0, 0, 0, 1, 1, 1, 0, 0, 0]);
/// assert_eq!(m[[3, 4, 0]], 1); // row 4 is in sub-image 1 too
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CodedRolling {
    /// Sub-frames `T`.
    pub frames: usize,
    /// Number of interlaced sub-images `K` (1..=T).
    pub subimages: usize,
}

impl CodedRolling {
    /// The default `K`: the divisor of `T` not above 7 (all phases inside one 7-row patch) whose slot length
    /// `T/K` is closest to the bump length `bump`.
    ///
    /// ```
    /// use codedcam::shutter::CodedRolling;
    /// assert_eq!(CodedRolling::default_subimages(9, 2), 3);
    /// assert_eq!(CodedRolling::default_subimages(18, 3), 6);
    /// ```
    pub fn default_subimages(frames: usize, bump: usize) -> usize {
        let bump = bump.max(1) as f64;
        (1..=frames.clamp(1, 7))
            .filter(|k| frames.is_multiple_of(*k))
            .min_by(|a, b| {
                let da = (frames as f64 / *a as f64 - bump).abs();
                let db = (frames as f64 / *b as f64 - bump).abs();
                da.total_cmp(&db)
            })
            .unwrap_or(1)
    }
}

impl Shutter for CodedRolling {
    fn frames(&self) -> usize {
        self.frames
    }

    fn generate(&self, height: usize, width: usize, _seed: u64) -> Result<BinaryMask> {
        check_size(self.frames, height, width)?;
        let k = self.subimages;
        if k == 0 || k > self.frames {
            return Err(Error::param(
                "order",
                format!(
                    "coded rolling needs 1..={} interlaced sub-images (T), got {k}",
                    self.frames
                ),
            ));
        }
        let t_count = self.frames;
        Ok(BinaryMask::from_shape_fn(
            (t_count, height, width),
            |(t, y, _)| u8::from(t * k / t_count == y % k),
        ))
    }
}
