use crate::video::{check_finite, first_where, BinaryMask, CodedImage, Video};
use crate::{Error, Result};
use ndarray::{Array2, Array3, ArrayView2, ArrayView3, ArrayViewMut2, ArrayViewMut3, Zip};

/// The coded-exposure operator `A`: video `E (T, H, W)` to coded image `I (H, W)`, `I = Σ_t S_t ⊙ E_t`.
///
/// `S` is the shutter mask, binary or real-valued (a measured effective mask). `A` is linear; its adjoint
/// spreads a coded image back over the open sub-frames, `(Aᵀ y)_t = S_t ⊙ y`, and `A·Aᵀ` is diagonal with
/// entries `Σ_t S_t²` (the number of open sub-frames for a binary mask), which GAP-type solvers divide by.
///
/// ```
/// use codedcam::sensing::CodedExposure;
/// use ndarray::{Array2, Array3};
/// let mut mask = Array3::<u8>::zeros((3, 2, 2));
/// mask[[0, 0, 0]] = 1;
/// mask[[2, 0, 0]] = 1;
/// let op = CodedExposure::from_binary(&mask).unwrap();
/// let video = Array3::<f32>::from_elem((3, 2, 2), 0.25);
/// let coded = op.apply(video.view()).unwrap();
/// assert_eq!(coded[[0, 0]], 0.5);
/// assert_eq!(op.gram_diagonal()[[0, 0]], 2.0);
/// let back = op.adjoint(Array2::<f32>::ones((2, 2)).view()).unwrap();
/// assert_eq!(back[[1, 0, 0]], 0.0);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct CodedExposure {
    mask: Array3<f32>,
    gram: Array2<f32>,
}

impl CodedExposure {
    /// Builds the operator from a real-valued mask `(T, H, W)`; values must be finite and in `[0, 1]`.
    ///
    /// ```
    /// let m = ndarray::Array3::<f32>::from_elem((4, 3, 3), 0.5);
    /// let op = codedcam::sensing::CodedExposure::new(m).unwrap();
    /// assert_eq!(op.frames(), 4);
    /// assert!(codedcam::sensing::CodedExposure::new(ndarray::Array3::<f32>::from_elem((4, 3, 3), 1.5)).is_err());
    /// ```
    pub fn new(mask: Array3<f32>) -> Result<Self> {
        if mask.is_empty() {
            return Err(Error::shape(
                "mask",
                "a non-empty (T, H, W) array",
                mask.shape(),
            ));
        }
        check_finite("mask", mask.view())?;
        if let Some((idx, v)) = first_where(mask.view(), |v| !(0.0..=1.0).contains(&v)) {
            return Err(Error::param(
                "mask",
                format!(
                    "mask values must lie in [0, 1]; found {v} at (t, y, x) = {:?}",
                    idx
                ),
            ));
        }
        // Σ_t S_t², frame by frame (contiguous passes; the same additions in the same order as a sum over t).
        let mut gram = Array2::<f32>::zeros((mask.shape()[1], mask.shape()[2]));
        for frame in mask.outer_iter() {
            Zip::from(&mut gram)
                .and(&frame)
                .for_each(|g, &m| *g += m * m);
        }
        Ok(CodedExposure { mask, gram })
    }

    /// Builds the operator from a binary `u8` mask; values must be 0 or 1.
    ///
    /// ```
    /// let m = ndarray::Array3::<u8>::ones((2, 2, 2));
    /// assert!(codedcam::sensing::CodedExposure::from_binary(&m).is_ok());
    /// ```
    pub fn from_binary(mask: &BinaryMask) -> Result<Self> {
        if let Some((idx, v)) = first_where(mask.view(), |v| v > 1) {
            return Err(Error::param(
                "mask",
                format!("a binary mask holds only 0 and 1; found {v} at (t, y, x) = {idx:?}"),
            ));
        }
        Self::new(mask.mapv(f32::from))
    }

    /// The mask `S`, `(T, H, W)`.
    ///
    /// ```
    /// let op = codedcam::sensing::CodedExposure::from_binary(&ndarray::Array3::ones((2, 3, 4))).unwrap();
    /// assert_eq!(op.mask().dim(), (2, 3, 4));
    /// ```
    pub fn mask(&self) -> ArrayView3<'_, f32> {
        self.mask.view()
    }

    /// The mask as 0/1 bytes when it is binary (every value 0 or 1), for the methods that read a shutter's
    /// structure rather than only apply it (the thin-out and flexible-voxel baselines); `None` for a
    /// real-valued (measured) mask.
    ///
    /// ```
    /// use codedcam::sensing::CodedExposure;
    /// let op = CodedExposure::from_binary(&ndarray::Array3::ones((2, 3, 4))).unwrap();
    /// assert_eq!(op.binary().unwrap(), ndarray::Array3::<u8>::ones((2, 3, 4)));
    /// let real = CodedExposure::new(ndarray::Array3::from_elem((2, 3, 4), 0.5)).unwrap();
    /// assert!(real.binary().is_none());
    /// ```
    pub fn binary(&self) -> Option<BinaryMask> {
        if first_where(self.mask.view(), |v| v != 0.0 && v != 1.0).is_some() {
            return None;
        }
        Some(self.mask.mapv(|v| v as u8))
    }

    /// Number of sub-frames `T`.
    ///
    /// ```
    /// let op = codedcam::sensing::CodedExposure::from_binary(&ndarray::Array3::ones((5, 1, 1))).unwrap();
    /// assert_eq!(op.frames(), 5);
    /// ```
    pub fn frames(&self) -> usize {
        self.mask.shape()[0]
    }

    /// Image size `(H, W)`.
    ///
    /// ```
    /// let op = codedcam::sensing::CodedExposure::from_binary(&ndarray::Array3::ones((5, 2, 3))).unwrap();
    /// assert_eq!(op.image_dim(), (2, 3));
    /// ```
    pub fn image_dim(&self) -> (usize, usize) {
        (self.mask.shape()[1], self.mask.shape()[2])
    }

    fn check_video(&self, video: &ArrayView3<'_, f32>) -> Result<()> {
        if video.shape() != self.mask.shape() {
            return Err(Error::shape(
                "video vs mask",
                self.mask.shape(),
                video.shape(),
            ));
        }
        Ok(())
    }

    fn check_image(&self, what: &str, shape: &[usize]) -> Result<()> {
        let (h, w) = self.image_dim();
        if shape != [h, w] {
            return Err(Error::shape(what, &[h, w], shape));
        }
        Ok(())
    }

    /// `I = Σ_t S_t ⊙ E_t`.
    ///
    /// ```
    /// let op = codedcam::sensing::CodedExposure::from_binary(&ndarray::Array3::ones((3, 2, 2))).unwrap();
    /// let i = op.apply(ndarray::Array3::<f32>::ones((3, 2, 2)).view()).unwrap();
    /// assert_eq!(i[[1, 1]], 3.0);
    /// ```
    pub fn apply(&self, video: ArrayView3<'_, f32>) -> Result<CodedImage> {
        let (h, w) = self.image_dim();
        let mut out = Array2::zeros((h, w));
        self.apply_into(video, out.view_mut())?;
        Ok(out)
    }

    /// [`apply`](Self::apply) into a caller-provided buffer (overwritten).
    ///
    /// ```
    /// let op = codedcam::sensing::CodedExposure::from_binary(&ndarray::Array3::ones((3, 2, 2))).unwrap();
    /// let mut out = ndarray::Array2::<f32>::zeros((2, 2));
    /// op.apply_into(ndarray::Array3::<f32>::ones((3, 2, 2)).view(), out.view_mut()).unwrap();
    /// assert_eq!(out[[0, 0]], 3.0);
    /// ```
    pub fn apply_into(
        &self,
        video: ArrayView3<'_, f32>,
        mut out: ArrayViewMut2<'_, f32>,
    ) -> Result<()> {
        self.check_video(&video)?;
        self.check_image("output coded image", out.shape())?;
        out.fill(0.0);
        for (s, e) in self.mask.outer_iter().zip(video.outer_iter()) {
            Zip::from(&mut out)
                .and(&s)
                .and(&e)
                .for_each(|o, &s, &e| *o += s * e);
        }
        Ok(())
    }

    /// `Aᵀ y`: `(Aᵀ y)_t = S_t ⊙ y`.
    ///
    /// ```
    /// let op = codedcam::sensing::CodedExposure::from_binary(&ndarray::Array3::ones((3, 2, 2))).unwrap();
    /// let v = op.adjoint(ndarray::Array2::<f32>::from_elem((2, 2), 2.0).view()).unwrap();
    /// assert_eq!(v[[2, 1, 1]], 2.0);
    /// ```
    pub fn adjoint(&self, coded: ArrayView2<'_, f32>) -> Result<Video> {
        let mut out = Array3::zeros(self.mask.raw_dim());
        self.adjoint_into(coded, out.view_mut())?;
        Ok(out)
    }

    /// [`adjoint`](Self::adjoint) into a caller-provided buffer (overwritten).
    ///
    /// ```
    /// let op = codedcam::sensing::CodedExposure::from_binary(&ndarray::Array3::ones((3, 2, 2))).unwrap();
    /// let mut out = ndarray::Array3::<f32>::zeros((3, 2, 2));
    /// op.adjoint_into(ndarray::Array2::<f32>::ones((2, 2)).view(), out.view_mut()).unwrap();
    /// assert_eq!(out.sum(), 12.0);
    /// ```
    pub fn adjoint_into(
        &self,
        coded: ArrayView2<'_, f32>,
        mut out: ArrayViewMut3<'_, f32>,
    ) -> Result<()> {
        self.check_image("coded image", coded.shape())?;
        if out.shape() != self.mask.shape() {
            return Err(Error::shape("output video", self.mask.shape(), out.shape()));
        }
        for (mut o, s) in out.outer_iter_mut().zip(self.mask.outer_iter()) {
            Zip::from(&mut o)
                .and(&s)
                .and(&coded)
                .for_each(|o, &s, &y| *o = s * y);
        }
        Ok(())
    }

    /// The diagonal of `A·Aᵀ` as an `(H, W)` image: `Σ_t S_t²`.
    ///
    /// ```
    /// let op = codedcam::sensing::CodedExposure::from_binary(&ndarray::Array3::ones((4, 2, 2))).unwrap();
    /// assert_eq!(op.gram_diagonal()[[0, 1]], 4.0);
    /// ```
    pub fn gram_diagonal(&self) -> ArrayView2<'_, f32> {
        self.gram.view()
    }
}
