//! Space-time patches: the patch grid, extraction of a `(T, M, M)` patch as a time-major vector, and the
//! overlap accumulation that averages patch estimates back into a video.
//!
//! A patch of side `M` at top-left `(y0, x0)` covers pixels `y0..y0+M`, `x0..x0+M` and every sub-frame; its
//! vector is time-major, `index = t·M·M + y·M + x`, the layout of a [`Dictionary`](crate::dict::Dictionary)
//! atom.

use crate::{Error, Result};
use ndarray::{Array2, Array3, ArrayView3, ArrayViewMut3};

/// Top-left positions along one axis of length `n` for patches of side `m` and stride `s`:
/// `0, s, 2s, ...`, and always the last position `n − m`, so every sample is covered.
///
/// Errors if `m` is 0 or larger than `n`, or if `s` is 0 or larger than `m` (which would leave gaps).
///
/// ```
/// use codedcam::patch::positions;
/// assert_eq!(positions(10, 4, 3).unwrap(), vec![0, 3, 6]);
/// assert_eq!(positions(11, 4, 3).unwrap(), vec![0, 3, 6, 7]);
/// assert_eq!(positions(4, 4, 1).unwrap(), vec![0]);
/// assert!(positions(3, 4, 1).is_err());
/// ```
pub fn positions(n: usize, m: usize, s: usize) -> Result<Vec<usize>> {
    if m == 0 {
        return Err(Error::param("patch", "the patch size must be at least 1"));
    }
    if m > n {
        return Err(Error::param(
            "patch",
            format!("the patch size {m} is larger than the image side {n}"),
        ));
    }
    if s == 0 || s > m {
        return Err(Error::param(
            "stride",
            format!("must be in 1..={m} (the patch size) so that patches cover the image, got {s}"),
        ));
    }
    let last = n - m;
    let mut v: Vec<usize> = (0..=last).step_by(s).collect();
    if *v.last().expect("0 is always a position") != last {
        v.push(last);
    }
    Ok(v)
}

/// The grid of patch positions over an `H × W` image.
///
/// ```
/// use codedcam::patch::PatchGrid;
/// let g = PatchGrid::new(9, 12, 4, 4).unwrap();
/// assert_eq!(g.rows(), &[0, 4, 5]);
/// assert_eq!(g.cols(), &[0, 4, 8]);
/// assert_eq!(g.len(), 9);
/// assert_eq!(g.position(4), (4, 4));
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PatchGrid {
    height: usize,
    width: usize,
    patch: usize,
    stride: usize,
    rows: Vec<usize>,
    cols: Vec<usize>,
}

impl PatchGrid {
    /// Builds the grid for an `height × width` image, patch side `patch`, stride `stride` (same along both axes).
    ///
    /// ```
    /// assert!(codedcam::patch::PatchGrid::new(8, 8, 7, 0).is_err());
    /// assert!(codedcam::patch::PatchGrid::new(8, 8, 7, 8).is_err());
    /// assert!(codedcam::patch::PatchGrid::new(8, 6, 7, 1).is_err());
    /// ```
    pub fn new(height: usize, width: usize, patch: usize, stride: usize) -> Result<Self> {
        let rows = positions(height, patch, stride)?;
        let cols = positions(width, patch, stride)?;
        Ok(PatchGrid {
            height,
            width,
            patch,
            stride,
            rows,
            cols,
        })
    }

    /// The part of the grid of a whole `image = (H, W)` that lies inside a tile of `tile = (h, w)` pixels
    /// whose top-left pixel is `origin` in the image: the whole image's patch positions `p` (along each
    /// axis) with `origin ≤ p` and `p + M ≤ origin + h`, in tile coordinates. A tile that reaches `M − 1`
    /// pixels beyond a core region (or to the image border) holds every patch of the whole grid that touches
    /// the core, so its reconstruction is exact over the core whatever the stride. Pixels of the tile that
    /// none of these patches covers (only near a tile edge, with stride > 1) have coverage 0.
    ///
    /// Errors if the tile does not fit in the image, or if no patch of the grid lies inside it.
    ///
    /// ```
    /// use codedcam::patch::PatchGrid;
    /// // The whole 20-row grid with M = 4, stride 3: rows 0, 3, 6, 9, 12, 15, 16.
    /// let g = PatchGrid::within((20, 8), 4, 3, (5, 0), (10, 8)).unwrap();
    /// assert_eq!(g.rows(), &[1, 4]); // 6 and 9 in the image; 12 + 4 > 15 does not fit
    /// assert_eq!(g.cols(), &[0, 3, 4]);
    /// assert_eq!(g.image_dim(), (10, 8));
    /// assert!(PatchGrid::within((20, 8), 4, 3, (15, 0), (10, 8)).is_err());
    /// ```
    pub fn within(
        image: (usize, usize),
        patch: usize,
        stride: usize,
        origin: (usize, usize),
        tile: (usize, usize),
    ) -> Result<Self> {
        if origin.0 + tile.0 > image.0 || origin.1 + tile.1 > image.1 {
            return Err(Error::param(
                "tile",
                format!(
                    "a {} x {} tile at ({}, {}) does not fit in the {} x {} image",
                    tile.0, tile.1, origin.0, origin.1, image.0, image.1
                ),
            ));
        }
        let inside = |n: usize, o: usize, len: usize| -> Result<Vec<usize>> {
            Ok(positions(n, patch, stride)?
                .into_iter()
                .filter(|&p| p >= o && p + patch <= o + len)
                .map(|p| p - o)
                .collect())
        };
        let rows = inside(image.0, origin.0, tile.0)?;
        let cols = inside(image.1, origin.1, tile.1)?;
        if rows.is_empty() || cols.is_empty() {
            return Err(Error::param(
                "tile",
                format!(
                    "no {patch} x {patch} patch of the grid (stride {stride}) lies inside the {} x {} tile at ({}, {})",
                    tile.0, tile.1, origin.0, origin.1
                ),
            ));
        }
        Ok(PatchGrid {
            height: tile.0,
            width: tile.1,
            patch,
            stride,
            rows,
            cols,
        })
    }

    /// Top-left row coordinates `y0`.
    ///
    /// ```
    /// assert_eq!(codedcam::patch::PatchGrid::new(5, 5, 3, 2).unwrap().rows(), &[0, 2]);
    /// ```
    pub fn rows(&self) -> &[usize] {
        &self.rows
    }

    /// Top-left column coordinates `x0`.
    ///
    /// ```
    /// assert_eq!(codedcam::patch::PatchGrid::new(5, 6, 3, 2).unwrap().cols(), &[0, 2, 3]);
    /// ```
    pub fn cols(&self) -> &[usize] {
        &self.cols
    }

    /// Number of patches.
    ///
    /// ```
    /// assert_eq!(codedcam::patch::PatchGrid::new(5, 6, 3, 2).unwrap().len(), 6);
    /// ```
    pub fn len(&self) -> usize {
        self.rows.len() * self.cols.len()
    }

    /// Always false: a valid grid has at least one patch.
    ///
    /// ```
    /// assert!(!codedcam::patch::PatchGrid::new(3, 3, 3, 1).unwrap().is_empty());
    /// ```
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Top-left `(y0, x0)` of patch number `i` (row-major over the grid).
    ///
    /// ```
    /// let g = codedcam::patch::PatchGrid::new(5, 6, 3, 2).unwrap();
    /// assert_eq!(g.position(5), (2, 3));
    /// ```
    pub fn position(&self, i: usize) -> (usize, usize) {
        let nc = self.cols.len();
        (self.rows[i / nc], self.cols[i % nc])
    }

    /// Image size `(H, W)`.
    ///
    /// ```
    /// assert_eq!(codedcam::patch::PatchGrid::new(5, 6, 3, 2).unwrap().image_dim(), (5, 6));
    /// ```
    pub fn image_dim(&self) -> (usize, usize) {
        (self.height, self.width)
    }

    /// Patch side `M`.
    ///
    /// ```
    /// assert_eq!(codedcam::patch::PatchGrid::new(5, 6, 3, 2).unwrap().patch(), 3);
    /// ```
    pub fn patch(&self) -> usize {
        self.patch
    }

    /// Stride.
    ///
    /// ```
    /// assert_eq!(codedcam::patch::PatchGrid::new(5, 6, 3, 2).unwrap().stride(), 2);
    /// ```
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// How many patches cover each pixel, `(H, W)`.
    ///
    /// ```
    /// let c = codedcam::patch::PatchGrid::new(3, 4, 3, 1).unwrap().coverage();
    /// assert_eq!(c.row(0).to_vec(), vec![1, 2, 2, 1]);
    /// ```
    pub fn coverage(&self) -> Array2<u32> {
        let mut c = Array2::zeros((self.height, self.width));
        for &y0 in &self.rows {
            for &x0 in &self.cols {
                c.slice_mut(ndarray::s![y0..y0 + self.patch, x0..x0 + self.patch])
                    .mapv_inplace(|v| v + 1);
            }
        }
        c
    }
}

/// Copies the `(T, M, M)` space-time patch at `(y0, x0)` of `video` into `out`, time-major
/// (`out[t·M·M + y·M + x] = video[t, y0 + y, x0 + x]`).
///
/// ```
/// use codedcam::patch::extract;
/// let v = ndarray::Array3::from_shape_fn((2, 3, 3), |(t, y, x)| (100 * t + 10 * y + x) as f32);
/// let mut p = vec![0.0; 2 * 2 * 2];
/// extract(v.view(), 1, 1, 2, &mut p).unwrap();
/// assert_eq!(p, vec![11.0, 12.0, 21.0, 22.0, 111.0, 112.0, 121.0, 122.0]);
/// assert!(extract(v.view(), 2, 2, 2, &mut p).is_err());
/// ```
pub fn extract(
    video: ArrayView3<'_, f32>,
    y0: usize,
    x0: usize,
    m: usize,
    out: &mut [f32],
) -> Result<()> {
    let (t, h, w) = video.dim();
    if y0 + m > h || x0 + m > w {
        return Err(Error::param(
            "patch",
            format!("a {m} x {m} patch at ({y0}, {x0}) does not fit in a {h} x {w} image"),
        ));
    }
    if out.len() != t * m * m {
        return Err(Error::shape(
            "patch buffer",
            format!("{} samples (T·M·M)", t * m * m),
            &[out.len()],
        ));
    }
    for ti in 0..t {
        for y in 0..m {
            for x in 0..m {
                out[ti * m * m + y * m + x] = video[[ti, y0 + y, x0 + x]];
            }
        }
    }
    Ok(())
}

/// Sums patch estimates and counts how many landed on each pixel, then averages.
///
/// Every patch covers all sub-frames, so the count is kept per pixel `(H, W)` and applies to every sub-frame.
///
/// ```
/// use codedcam::patch::OverlapAccumulator;
/// let mut acc = OverlapAccumulator::new(1, 2, 3);
/// acc.add(0, 0, 2, &[1.0, 1.0, 1.0, 1.0]).unwrap();
/// acc.add(0, 1, 2, &[3.0, 3.0, 3.0, 3.0]).unwrap();
/// let v = acc.finish();
/// assert_eq!(v.slice(ndarray::s![0, 0, ..]).to_vec(), vec![1.0, 2.0, 3.0]); // sub-frame 0, row 0
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct OverlapAccumulator {
    sum: Array3<f32>,
    count: Array2<u32>,
}

impl OverlapAccumulator {
    /// An empty accumulator for a `(frames, height, width)` video.
    ///
    /// ```
    /// let acc = codedcam::patch::OverlapAccumulator::new(4, 5, 6);
    /// assert_eq!(acc.count().dim(), (5, 6));
    /// ```
    pub fn new(frames: usize, height: usize, width: usize) -> Self {
        OverlapAccumulator {
            sum: Array3::zeros((frames, height, width)),
            count: Array2::zeros((height, width)),
        }
    }

    /// Adds the time-major `(T, M, M)` patch estimate `patch` at `(y0, x0)`.
    ///
    /// ```
    /// let mut acc = codedcam::patch::OverlapAccumulator::new(1, 2, 2);
    /// assert!(acc.add(1, 1, 2, &[0.0; 4]).is_err());
    /// ```
    pub fn add(&mut self, y0: usize, x0: usize, m: usize, patch: &[f32]) -> Result<()> {
        let (t, h, w) = self.sum.dim();
        if y0 + m > h || x0 + m > w {
            return Err(Error::param(
                "patch",
                format!("a {m} x {m} patch at ({y0}, {x0}) does not fit in a {h} x {w} image"),
            ));
        }
        if patch.len() != t * m * m {
            return Err(Error::shape(
                "patch estimate",
                format!("{} samples (T·M·M)", t * m * m),
                &[patch.len()],
            ));
        }
        for ti in 0..t {
            for y in 0..m {
                for x in 0..m {
                    self.sum[[ti, y0 + y, x0 + x]] += patch[ti * m * m + y * m + x];
                }
            }
        }
        for y in 0..m {
            for x in 0..m {
                self.count[[y0 + y, x0 + x]] += 1;
            }
        }
        Ok(())
    }

    /// Per-pixel patch counts.
    ///
    /// ```
    /// let acc = codedcam::patch::OverlapAccumulator::new(1, 2, 2);
    /// assert_eq!(acc.count().sum(), 0);
    /// ```
    pub fn count(&self) -> &Array2<u32> {
        &self.count
    }

    /// The running sums `(T, H, W)`.
    ///
    /// ```
    /// let acc = codedcam::patch::OverlapAccumulator::new(2, 2, 2);
    /// assert_eq!(acc.sum().dim(), (2, 2, 2));
    /// ```
    pub fn sum(&self) -> &Array3<f32> {
        &self.sum
    }

    /// The average `sum / count`; pixels no patch touched are 0.
    ///
    /// ```
    /// let mut acc = codedcam::patch::OverlapAccumulator::new(1, 1, 1);
    /// acc.add(0, 0, 1, &[4.0]).unwrap();
    /// acc.add(0, 0, 1, &[2.0]).unwrap();
    /// assert_eq!(acc.finish()[[0, 0, 0]], 3.0);
    /// ```
    pub fn finish(self) -> Array3<f32> {
        let OverlapAccumulator { mut sum, count } = self;
        average_in_place(sum.view_mut(), &count);
        sum
    }
}

/// Divides `sum (T, H, W)` by `count (H, W)` in place (pixels with count 0 are set to 0).
pub(crate) fn average_in_place(mut sum: ArrayViewMut3<'_, f32>, count: &Array2<u32>) {
    for mut frame in sum.outer_iter_mut() {
        ndarray::Zip::from(&mut frame)
            .and(count)
            .for_each(|s, &c| *s = if c == 0 { 0.0 } else { *s / c as f32 });
    }
}

/// Checks that `shape` equals `expected`, naming `what` in the error.
pub(crate) fn check_shape(what: &str, expected: &[usize], shape: &[usize]) -> Result<()> {
    if expected != shape {
        return Err(Error::shape(what, expected, shape));
    }
    Ok(())
}
