//! The orthonormal 2D Haar wavelet transform (Mallat layout), the sparsifying basis `W` of P2C2's stages A and C.
//!
//! One level splits every line of the current approximation region into `⌈n/2⌉` approximation coefficients
//! `(x₂ᵢ + x₂ᵢ₊₁)/√2` followed by `⌊n/2⌋` detail coefficients `(x₂ᵢ − x₂ᵢ₊₁)/√2`, first along the rows, then
//! along the columns; an odd line's last sample is copied into the approximation band unchanged, so the
//! transform is orthonormal for every image size. After `levels` levels the coarsest approximation band is the
//! top-left [`Haar2::approx_dim`] block of the coefficient array.
//!
//! ```
//! use codedcam::baseline::wavelet::Haar2;
//! let haar = Haar2::new(8, 6, 3).unwrap();
//! let img = ndarray::Array2::from_shape_fn((8, 6), |(y, x)| (y * 6 + x) as f32 / 48.0);
//! let c = haar.forward(img.view()).unwrap();
//! let back = haar.inverse(c.view()).unwrap();
//! assert!(back.iter().zip(img.iter()).all(|(a, b)| (a - b).abs() < 1e-6));
//! ```

use crate::{Error, Result};
use ndarray::{Array2, ArrayView2, ArrayViewMut2};

const SQRT_HALF: f32 = std::f32::consts::FRAC_1_SQRT_2;

/// An orthonormal 2D Haar transform for one image size and number of levels.
///
/// ```
/// let haar = codedcam::baseline::wavelet::Haar2::new(16, 16, 3).unwrap();
/// assert_eq!(haar.approx_dim(), (2, 2));
/// assert!(codedcam::baseline::wavelet::Haar2::new(0, 16, 3).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Haar2 {
    height: usize,
    width: usize,
    levels: usize,
}

impl Haar2 {
    /// A transform for `height × width` images with `levels` levels (0 is the identity).
    ///
    /// ```
    /// assert!(codedcam::baseline::wavelet::Haar2::new(5, 7, 2).is_ok());
    /// ```
    pub fn new(height: usize, width: usize, levels: usize) -> Result<Self> {
        if height == 0 || width == 0 {
            return Err(Error::param(
                "size",
                format!("the Haar transform needs a non-empty image, got {height} x {width}"),
            ));
        }
        if levels > 16 {
            return Err(Error::param(
                "levels",
                format!("at most 16 wavelet levels, got {levels}"),
            ));
        }
        Ok(Haar2 {
            height,
            width,
            levels,
        })
    }

    /// Image size `(H, W)`.
    ///
    /// ```
    /// assert_eq!(codedcam::baseline::wavelet::Haar2::new(4, 5, 1).unwrap().dim(), (4, 5));
    /// ```
    pub fn dim(&self) -> (usize, usize) {
        (self.height, self.width)
    }

    /// Number of levels.
    ///
    /// ```
    /// assert_eq!(codedcam::baseline::wavelet::Haar2::new(4, 5, 2).unwrap().levels(), 2);
    /// ```
    pub fn levels(&self) -> usize {
        self.levels
    }

    /// Size of the coarsest approximation band (top-left of the coefficient array).
    ///
    /// ```
    /// assert_eq!(codedcam::baseline::wavelet::Haar2::new(13, 8, 3).unwrap().approx_dim(), (2, 1));
    /// ```
    pub fn approx_dim(&self) -> (usize, usize) {
        let (mut h, mut w) = (self.height, self.width);
        for _ in 0..self.levels {
            h = h.div_ceil(2);
            w = w.div_ceil(2);
        }
        (h, w)
    }

    fn check(&self, what: &str, shape: &[usize]) -> Result<()> {
        if shape != [self.height, self.width] {
            return Err(Error::shape(what, &[self.height, self.width], shape));
        }
        Ok(())
    }

    /// The coefficients `W x` of an image.
    ///
    /// ```
    /// let haar = codedcam::baseline::wavelet::Haar2::new(2, 2, 1).unwrap();
    /// let c = haar.forward(ndarray::Array2::<f32>::ones((2, 2)).view()).unwrap();
    /// assert!((c[[0, 0]] - 2.0).abs() < 1e-6 && c[[1, 1]].abs() < 1e-6);
    /// ```
    pub fn forward(&self, image: ArrayView2<'_, f32>) -> Result<Array2<f32>> {
        self.check("image", image.shape())?;
        let mut out = image.to_owned();
        let mut scratch = vec![0.0; self.scratch_len()];
        self.forward_in_place(out.view_mut(), &mut scratch)?;
        Ok(out)
    }

    /// The image `Wᵀ c` of a coefficient array (the inverse, since `W` is orthonormal).
    ///
    /// ```
    /// let haar = codedcam::baseline::wavelet::Haar2::new(2, 2, 1).unwrap();
    /// let mut c = ndarray::Array2::<f32>::zeros((2, 2));
    /// c[[0, 0]] = 2.0;
    /// let img = haar.inverse(c.view()).unwrap();
    /// assert!(img.iter().all(|&v| (v - 1.0).abs() < 1e-6));
    /// ```
    pub fn inverse(&self, coeffs: ArrayView2<'_, f32>) -> Result<Array2<f32>> {
        self.check("coefficients", coeffs.shape())?;
        let mut out = coeffs.to_owned();
        let mut scratch = vec![0.0; self.scratch_len()];
        self.inverse_in_place(out.view_mut(), &mut scratch)?;
        Ok(out)
    }

    /// Length of the scratch buffer the in-place transforms need: `max(H, W)`.
    ///
    /// ```
    /// assert_eq!(codedcam::baseline::wavelet::Haar2::new(4, 9, 1).unwrap().scratch_len(), 9);
    /// ```
    pub fn scratch_len(&self) -> usize {
        self.height.max(self.width)
    }

    /// [`forward`](Self::forward) in place, allocation-free; `scratch` must hold [`scratch_len`](Self::scratch_len)
    /// values.
    ///
    /// ```
    /// let haar = codedcam::baseline::wavelet::Haar2::new(4, 4, 2).unwrap();
    /// let mut a = ndarray::Array2::<f32>::ones((4, 4));
    /// let mut s = vec![0.0; haar.scratch_len()];
    /// haar.forward_in_place(a.view_mut(), &mut s).unwrap();
    /// assert!((a[[0, 0]] - 4.0).abs() < 1e-6);
    /// ```
    pub fn forward_in_place(
        &self,
        mut a: ArrayViewMut2<'_, f32>,
        scratch: &mut [f32],
    ) -> Result<()> {
        self.check("image", a.shape())?;
        self.check_scratch(scratch)?;
        let (mut h, mut w) = (self.height, self.width);
        for _ in 0..self.levels {
            for y in 0..h {
                let mut row = a.row_mut(y);
                for x in 0..w {
                    scratch[x] = row[x];
                }
                analyse(&scratch[..w], |i, v| row[i] = v);
            }
            for x in 0..w {
                let mut col = a.column_mut(x);
                for y in 0..h {
                    scratch[y] = col[y];
                }
                analyse(&scratch[..h], |i, v| col[i] = v);
            }
            h = h.div_ceil(2);
            w = w.div_ceil(2);
        }
        Ok(())
    }

    /// [`inverse`](Self::inverse) in place, allocation-free.
    ///
    /// ```
    /// let haar = codedcam::baseline::wavelet::Haar2::new(4, 4, 2).unwrap();
    /// let mut a = ndarray::Array2::<f32>::zeros((4, 4));
    /// a[[0, 0]] = 4.0;
    /// let mut s = vec![0.0; haar.scratch_len()];
    /// haar.inverse_in_place(a.view_mut(), &mut s).unwrap();
    /// assert!((a[[3, 3]] - 1.0).abs() < 1e-6);
    /// ```
    pub fn inverse_in_place(
        &self,
        mut a: ArrayViewMut2<'_, f32>,
        scratch: &mut [f32],
    ) -> Result<()> {
        self.check("coefficients", a.shape())?;
        self.check_scratch(scratch)?;
        let mut sizes = Vec::with_capacity(self.levels);
        let (mut h, mut w) = (self.height, self.width);
        for _ in 0..self.levels {
            sizes.push((h, w));
            h = h.div_ceil(2);
            w = w.div_ceil(2);
        }
        for &(h, w) in sizes.iter().rev() {
            for x in 0..w {
                let mut col = a.column_mut(x);
                for y in 0..h {
                    scratch[y] = col[y];
                }
                synthesise(&scratch[..h], |i, v| col[i] = v);
            }
            for y in 0..h {
                let mut row = a.row_mut(y);
                for x in 0..w {
                    scratch[x] = row[x];
                }
                synthesise(&scratch[..w], |i, v| row[i] = v);
            }
        }
        Ok(())
    }

    fn check_scratch(&self, scratch: &[f32]) -> Result<()> {
        if scratch.len() < self.scratch_len() {
            return Err(Error::param(
                "scratch",
                format!(
                    "the scratch buffer needs {} values, got {}",
                    self.scratch_len(),
                    scratch.len()
                ),
            ));
        }
        Ok(())
    }
}

/// One analysis step on a line: `[a₀ … a_{⌈n/2⌉−1}, d₀ … d_{⌊n/2⌋−1}]`.
fn analyse(x: &[f32], mut put: impl FnMut(usize, f32)) {
    let n = x.len();
    let half = n / 2;
    let na = n - half;
    for i in 0..half {
        let (p, q) = (x[2 * i], x[2 * i + 1]);
        put(i, (p + q) * SQRT_HALF);
        put(na + i, (p - q) * SQRT_HALF);
    }
    if n % 2 == 1 {
        put(half, x[n - 1]);
    }
}

/// The inverse of [`analyse`].
fn synthesise(c: &[f32], mut put: impl FnMut(usize, f32)) {
    let n = c.len();
    let half = n / 2;
    let na = n - half;
    for i in 0..half {
        let (a, d) = (c[i], c[na + i]);
        put(2 * i, (a + d) * SQRT_HALF);
        put(2 * i + 1, (a - d) * SQRT_HALF);
    }
    if n % 2 == 1 {
        put(n - 1, c[half]);
    }
}
