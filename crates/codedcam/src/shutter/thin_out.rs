//! The camera's thin-out (draft) mode as a sampling function: pixel `(y, x)` opens during slot
//! `(y mod k_y)·k_x + (x mod k_x)` of `k_y·k_x` slots. Its reconstruction is the baseline
//! [`crate::baseline::thin_out`].

use super::Shutter;
use crate::video::BinaryMask;
use crate::{Error, Result};

/// The thin-out sampling function (see the [module docs](crate::baseline::thin_out)).
///
/// ```
/// use codedcam::shutter::ThinOut;
/// use codedcam::shutter::Shutter;
/// let m = ThinOut { frames: 9, factor_y: 3, factor_x: 3 }.generate(6, 6, 0).unwrap();
/// assert!(m.sum_axis(ndarray::Axis(0)).iter().all(|&n| n == 1));
/// assert!(ThinOut { frames: 4, factor_y: 3, factor_x: 3 }.generate(6, 6, 0).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ThinOut {
    /// Sub-frames `T` (at least `k_y·k_x`).
    pub frames: usize,
    /// Row factor `k_y`: each sub-frame slot sees every `k_y`-th row.
    pub factor_y: usize,
    /// Column factor `k_x`: each sub-frame slot sees every `k_x`-th column.
    pub factor_x: usize,
}

impl ThinOut {
    /// Number of slots `K = k_y·k_x`.
    ///
    /// ```
    /// assert_eq!(codedcam::shutter::ThinOut { frames: 6, factor_y: 2, factor_x: 3 }.slots(), 6);
    /// ```
    pub fn slots(&self) -> usize {
        self.factor_y.saturating_mul(self.factor_x)
    }

    /// Slot of pixel `(y, x)`: `(y mod k_y)·k_x + (x mod k_x)` (factors must be positive).
    ///
    /// ```
    /// let t = codedcam::shutter::ThinOut { frames: 4, factor_y: 2, factor_x: 2 };
    /// assert_eq!(t.slot(3, 2), 2);
    /// ```
    pub fn slot(&self, y: usize, x: usize) -> usize {
        (y % self.factor_y.max(1)) * self.factor_x + x % self.factor_x.max(1)
    }

    /// Sub-frame range of slot `j`: `⌊jT/K⌋ .. ⌊(j+1)T/K⌋`.
    ///
    /// ```
    /// let t = codedcam::shutter::ThinOut { frames: 8, factor_y: 2, factor_x: 2 };
    /// assert_eq!(t.slot_frames(1), 2..4);
    /// ```
    pub fn slot_frames(&self, j: usize) -> std::ops::Range<usize> {
        let k = self.slots().max(1);
        j * self.frames / k..(j + 1) * self.frames / k
    }

    /// Checks the factors and `T ≥ K`.
    ///
    /// ```
    /// assert!(codedcam::shutter::ThinOut { frames: 4, factor_y: 0, factor_x: 2 }.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<()> {
        if self.factor_y == 0 || self.factor_x == 0 || self.factor_y > 64 || self.factor_x > 64 {
            return Err(Error::param(
                "factor",
                format!(
                    "thin-out factors must be in 1..=64, got {} x {}",
                    self.factor_y, self.factor_x
                ),
            ));
        }
        if self.frames < self.slots() {
            return Err(Error::param(
                "frames",
                format!(
                    "a {}x{} thin-out has {} slots and needs T >= {}, got {}",
                    self.factor_y,
                    self.factor_x,
                    self.slots(),
                    self.slots(),
                    self.frames
                ),
            ));
        }
        Ok(())
    }
}

impl Shutter for ThinOut {
    fn frames(&self) -> usize {
        self.frames
    }

    fn generate(&self, height: usize, width: usize, _seed: u64) -> Result<BinaryMask> {
        self.validate()?;
        if height == 0 || width == 0 {
            return Err(Error::param(
                "size",
                format!("height and width must be at least 1, got {height} x {width}"),
            ));
        }
        if self
            .frames
            .checked_mul(height)
            .and_then(|n| n.checked_mul(width))
            .is_none_or(|n| n > 1 << 32)
        {
            return Err(Error::param("size", "the mask would exceed 2^32 elements"));
        }
        Ok(BinaryMask::from_shape_fn(
            (self.frames, height, width),
            |(t, y, x)| u8::from(self.slot_frames(self.slot(y, x)).contains(&t)),
        ))
    }
}
