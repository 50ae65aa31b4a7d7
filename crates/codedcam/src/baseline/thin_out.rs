//! The thin-out baseline: the camera's high-speed draft mode (Fig. 1(c)), trading spatial for temporal
//! resolution.
//!
//! The sensor is tiled by `k_y × k_x` cells and the frame split into `K = k_y·k_x` slots; pixel `(y, x)` opens
//! during slot `(y mod k_y)·k_x + (x mod k_x)` only. Slot `j` covers sub-frames `⌊jT/K⌋ .. ⌊(j+1)T/K⌋` (the rule of
//! [`crate::shutter::Grid`]), so with `T = K·r` each slot is `r` sub-frames long. Each slot's samples form a
//! regular sub-lattice (every `k_y`-th row and `k_x`-th column); the reconstruction divides each sample by its
//! slot length (per-sub-frame intensity), interpolates the sub-lattice back to full size and assigns the image to
//! all of the slot's sub-frames.
//!
//! ```
//! use codedcam::shutter::ThinOut;
//! use codedcam::shutter::Shutter;
//! let m = ThinOut { frames: 8, factor_y: 2, factor_x: 2 }.generate(4, 4, 0).unwrap();
//! assert_eq!(m[[0, 0, 0]] + m[[1, 0, 0]], 2); // pixel (0,0): slot 0 = sub-frames 0..2
//! assert_eq!(m[[6, 1, 1]], 1); // pixel (1,1): slot 3 = sub-frames 6..8
//! ```

pub use crate::shutter::ThinOut;

use super::lattice::SlotLayout;
use super::{binary_mask, check_coded, Interpolation};
use crate::sensing::CodedExposure;
use crate::video::Video;
use crate::{Error, Result};
use ndarray::{Array2, ArrayView2, Axis};

/// Parameters of the thin-out reconstruction.
///
/// ```
/// let p = codedcam::baseline::thin_out::ThinOutParams::default();
/// assert_eq!(p.interpolation, codedcam::baseline::Interpolation::Bilinear);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ThinOutParams {
    /// How each slot's sub-lattice is brought back to full size.
    pub interpolation: Interpolation,
}

/// What the thin-out reconstruction found in the mask.
///
/// ```
/// let info = codedcam::baseline::thin_out::ThinOutInfo { factor_y: 2, factor_x: 2, slot_frames: vec![0..1] };
/// assert_eq!(info.factor_x, 2);
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ThinOutInfo {
    /// Row factor read from the mask's slot map.
    pub factor_y: usize,
    /// Column factor read from the mask's slot map.
    pub factor_x: usize,
    /// Sub-frame range of each slot, in time order.
    pub slot_frames: Vec<std::ops::Range<usize>>,
}

/// Reconstructs a video from a coded image taken with a thin-out mask.
///
/// The mask must have every pixel open during exactly one run of sub-frames, the runs (slots) disjoint, and
/// the slot map periodic with a `k_y × k_x` cell that holds every slot once (any [`ThinOut`] mask is; the slot
/// order inside the cell may differ). Sub-frames covered by no slot take the nearest slot's image.
///
/// ```
/// use codedcam::baseline::thin_out::{reconstruct, ThinOut, ThinOutParams};
/// use codedcam::sensing::CodedExposure;
/// use codedcam::shutter::Shutter;
/// let mask = ThinOut { frames: 4, factor_y: 2, factor_x: 2 }.generate(6, 6, 0).unwrap();
/// let op = CodedExposure::from_binary(&mask).unwrap();
/// let coded = ndarray::Array2::<f32>::ones((6, 6));
/// let (v, info) = reconstruct(&op, coded.view(), &ThinOutParams::default()).unwrap();
/// assert_eq!(v.dim(), (4, 6, 6));
/// assert_eq!((info.factor_y, info.factor_x), (2, 2));
/// assert!(reconstruct(&op, ndarray::Array2::<f32>::ones((6, 5)).view(), &ThinOutParams::default()).is_err());
/// ```
pub fn reconstruct(
    op: &CodedExposure,
    coded: ArrayView2<'_, f32>,
    params: &ThinOutParams,
) -> Result<(Video, ThinOutInfo)> {
    let mask = binary_mask(op, "thin-out")?;
    let mask = mask.view();
    check_coded(coded, mask.shape())?;
    let layout = SlotLayout::from_mask(mask, "thin-out")?;
    let samples = layout.normalised(coded);
    let (t_count, h, w) = mask.dim();
    let mut per_slot = Vec::with_capacity(layout.slots.len());
    for j in 0..layout.slots.len() {
        let lattice = layout.lattice(j..j + 1).ok_or_else(|| {
            Error::Infeasible(format!(
                "thin-out: the pixels of slot {j} do not form a lattice"
            ))
        })?;
        let mut img = Array2::<f32>::zeros((h, w));
        lattice.interpolate(samples.view(), params.interpolation, img.view_mut());
        per_slot.push(img);
    }
    let mut video = Video::zeros((t_count, h, w));
    for (t, mut frame) in video.axis_iter_mut(Axis(0)).enumerate() {
        frame.assign(&per_slot[layout.slot_at(t)]);
    }
    Ok((
        video,
        ThinOutInfo {
            factor_y: layout.period.0,
            factor_x: layout.period.1,
            slot_frames: layout.slots,
        },
    ))
}
