use super::{check_size, Shutter};
use crate::video::BinaryMask;
use crate::{Error, Result};
use ndarray::Array2;

/// Grid (flexible-voxels) shutter of Gupta et al. 2010 (ECCV).
///
/// The image is tiled by `b × b` blocks; the frame is split into `K = b²` slots (slot `j` covers sub-frames
/// `⌊jT/K⌋ .. ⌊(j+1)T/K⌋`), and pixel `(i, j)` of each block integrates during slot `slot_matrix(b)[i][j]`, so each
/// block collects the light of one fully exposed pixel. Slot orders spread runs of consecutive slots evenly over
/// the block: the Bayer ordered-dither matrix for powers of two (b = 2, 4, 8) and the wrapped-diagonal order
/// `slot(i, j) = 3·((j − i) mod 3) + i` for b = 3.
///
/// ```
/// use codedcam::shutter::{Grid, Shutter};
/// let m = Grid { frames: 16, block: 4 }.generate(4, 4, 0).unwrap();
/// // every pixel open for one 1-sub-frame slot, every slot used once per block
/// assert!((0..16).all(|t| m.index_axis(ndarray::Axis(0), t).sum() == 1));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Grid {
    /// Sub-frames `T` (at least `b²`).
    pub frames: usize,
    /// Block side `b`: 2, 3, 4 or 8.
    pub block: usize,
}

impl Grid {
    /// Default block: 4 when 16 divides `T`, otherwise 3 when `T ≥ 9`, otherwise 2.
    ///
    /// ```
    /// assert_eq!(codedcam::shutter::Grid::default_block(36), 3);
    /// assert_eq!(codedcam::shutter::Grid::default_block(32), 4);
    /// ```
    pub fn default_block(frames: usize) -> usize {
        if frames.is_multiple_of(16) {
            4
        } else if frames >= 9 {
            3
        } else {
            2
        }
    }
}

/// The slot order of a `b × b` block (see [`Grid`]).
///
/// ```
/// let m = codedcam::shutter::slot_matrix(4).unwrap();
/// assert_eq!(m.row(0).to_vec(), vec![0, 8, 2, 10]);
/// assert_eq!(m.row(3).to_vec(), vec![15, 7, 13, 5]);
/// ```
pub fn slot_matrix(block: usize) -> Result<Array2<usize>> {
    match block {
        1 => Ok(Array2::zeros((1, 1))),
        3 => Ok(Array2::from_shape_fn((3, 3), |(i, j)| {
            3 * ((j + 3 - i) % 3) + i
        })),
        b if b.is_power_of_two() && b <= 64 => {
            // Bayer: M_2n = [[4M, 4M+2], [4M+3, 4M+1]]
            let mut m = Array2::<usize>::zeros((1, 1));
            while m.nrows() < b {
                let n = m.nrows();
                let mut next = Array2::zeros((2 * n, 2 * n));
                for i in 0..n {
                    for j in 0..n {
                        let v = 4 * m[[i, j]];
                        next[[i, j]] = v;
                        next[[i, j + n]] = v + 2;
                        next[[i + n, j]] = v + 3;
                        next[[i + n, j + n]] = v + 1;
                    }
                }
                m = next;
            }
            Ok(m)
        }
        b => Err(Error::param(
            "order",
            format!("grid block side must be 3 or a power of two up to 64, got {b}"),
        )),
    }
}

impl Shutter for Grid {
    fn frames(&self) -> usize {
        self.frames
    }

    fn generate(&self, height: usize, width: usize, _seed: u64) -> Result<BinaryMask> {
        check_size(self.frames, height, width)?;
        let slots = slot_matrix(self.block)?;
        let k = self.block * self.block;
        if self.frames < k {
            return Err(Error::param(
                "frames",
                format!(
                    "a {b}x{b} grid has {k} slots and needs T >= {k} sub-frames, got {}",
                    self.frames,
                    b = self.block
                ),
            ));
        }
        let t_count = self.frames;
        let b = self.block;
        Ok(BinaryMask::from_shape_fn(
            (t_count, height, width),
            |(t, y, x)| {
                let slot = slots[[y % b, x % b]];
                u8::from(slot * t_count / k <= t && t < (slot + 1) * t_count / k)
            },
        ))
    }
}
