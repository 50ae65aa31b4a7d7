//! Array conventions shared by every stage.
//!
//! * A video or a mask is a row-major `(T, H, W)` array; a coded image is `(H, W)`.
//! * Video values are `f32` in `[0, 1]`; binary masks are `u8` in `{0, 1}`; measured masks are `f32` in `[0, 1]`.
//! * Coded-image units are the plain sum over open sub-frames, so a fully open white pixel reads `T`.

use crate::{Error, Result};
use ndarray::{Array3, ArrayView, Dimension};

/// A video: `(T, H, W)`, `f32` in `[0, 1]`.
pub type Video = Array3<f32>;

/// A binary shutter mask: `(T, H, W)`, `u8` in `{0, 1}`.
pub type BinaryMask = Array3<u8>;

/// A coded image: `(H, W)`, `f32`, in units of the sum over open sub-frames.
pub type CodedImage = ndarray::Array2<f32>;

/// Formats a shape as `(a, b, c)`.
///
/// ```
/// assert_eq!(codedcam::video::fmt_shape(&[9, 4, 5]), "(9, 4, 5)");
/// ```
pub fn fmt_shape(shape: &[usize]) -> String {
    let parts: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    format!("({})", parts.join(", "))
}

/// The first element of `a` (in logical order) for which `bad` holds, with its index: the scan behind every
/// input check. A contiguous array is first scanned in branch-free blocks the compiler vectorises (the common
/// case, nothing bad, costs a fraction of a nanosecond per element); only when a block holds a bad value is the
/// index searched for.
///
/// ```
/// let a = ndarray::array![[0.5f32, 1.0], [2.0, -1.0]];
/// let hit = codedcam::video::first_where(a.view(), |v| !(0.0..=1.0).contains(&v));
/// assert_eq!(hit, Some(((1, 0), 2.0)));
/// assert_eq!(codedcam::video::first_where(a.view(), f32::is_nan), None);
/// ```
pub fn first_where<A: Copy, D: Dimension>(
    a: ArrayView<'_, A, D>,
    bad: impl Fn(A) -> bool,
) -> Option<(D::Pattern, A)> {
    if let Some(s) = a.as_slice_memory_order()
        && !s
            .chunks(256)
            .any(|c| c.iter().fold(false, |acc, &v| acc | bad(v)))
    {
        return None;
    }
    a.indexed_iter()
        .find(|&(_, &v)| bad(v))
        .map(|(i, &v)| (i, v))
}

/// Returns an error naming the first NaN or infinite element of `a`.
///
/// ```
/// use ndarray::array;
/// assert!(codedcam::video::check_finite("video", array![1.0f32, 2.0].view()).is_ok());
/// assert!(codedcam::video::check_finite("video", array![1.0f32, f32::NAN].view()).is_err());
/// ```
pub fn check_finite<D: Dimension>(what: &str, a: ArrayView<'_, f32, D>) -> Result<()> {
    if let Some((idx, v)) = first_where(a, |v: f32| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: what.to_string(),
            index: idx.into_pattern_vec(),
            value: v.to_string(),
        });
    }
    Ok(())
}

/// Returns an error naming the first element of a video outside `[0, 1]` (or NaN): video values must lie in
/// `[0, 1]`, and float data is never rescaled.
///
/// ```
/// let v = ndarray::Array3::<f32>::from_elem((1, 1, 2), 0.5);
/// assert!(codedcam::video::check_unit_range("video", v.view()).is_ok());
/// let e = codedcam::video::check_unit_range("video", (v * 3.0).view()).unwrap_err();
/// assert!(e.to_string().contains("found 1.5 at (t, y, x) = (0, 0, 0)"));
/// ```
pub fn check_unit_range(what: &str, video: ndarray::ArrayView3<'_, f32>) -> Result<()> {
    if let Some(((t, y, x), val)) = first_where(video, |p| !(0.0..=1.0).contains(&p)) {
        return Err(Error::param(
            what,
            format!(
                "video values must lie in [0, 1] (float data is not rescaled); found {val} at (t, y, x) = ({t}, {y}, {x})"
            ),
        ));
    }
    Ok(())
}

/// Converts a dimension pattern to a `Vec<usize>` (helper for error messages).
trait IntoPatternVec {
    fn into_pattern_vec(self) -> Vec<usize>;
}

impl<P: ndarray::IntoDimension> IntoPatternVec for P {
    fn into_pattern_vec(self) -> Vec<usize> {
        self.into_dimension().slice().to_vec()
    }
}

/// Converts a binary mask to `f32` (0.0 or 1.0).
///
/// ```
/// let m = ndarray::Array3::<u8>::ones((2, 2, 2));
/// assert_eq!(codedcam::video::mask_to_f32(&m)[[1, 1, 1]], 1.0);
/// ```
pub fn mask_to_f32(mask: &BinaryMask) -> Array3<f32> {
    mask.mapv(|v| v as f32)
}

/// Selects `frames` consecutive sub-frames starting at `start` from a longer video.
///
/// ```
/// let v = ndarray::Array3::<f32>::zeros((40, 8, 8));
/// assert_eq!(codedcam::video::select_frames(&v, 8, 9).unwrap().dim(), (9, 8, 8));
/// assert!(codedcam::video::select_frames(&v, 35, 9).is_err());
/// ```
pub fn select_frames(video: &Video, start: usize, frames: usize) -> Result<Video> {
    let t = video.shape()[0];
    if frames == 0 {
        return Err(Error::param("frames", "must be at least 1"));
    }
    if start.checked_add(frames).is_none_or(|end| end > t) {
        return Err(Error::param(
            "frames",
            format!(
                "the video has {t} frames, cannot take {frames} frames starting at frame {start}"
            ),
        ));
    }
    Ok(video
        .slice(ndarray::s![start..start + frames, .., ..])
        .to_owned())
}
