//! Calibration of a modulator prototype from frames the lab can capture.
//!
//! The captures (all at the same sensor resolution, in [0, 1] of the sensor's full scale; see
//! [`unit_from_u8`] and [`unit_from_u16`] for raw frames):
//!
//! * a **dark** frame (light blocked, or all modulator pixels off),
//! * a **flat** frame: a uniform white field with all modulator pixels on for the whole exposure,
//! * one **pattern** capture per sub-frame `t`: the white field with pattern `t` held for the whole exposure,
//! * a **dot grid** displayed on the modulator ([`DotGrid`]) over the white field.
//!
//! From them [`calibrate`] estimates
//!
//! * the photometric response ([`Photometric`]): dark level, flat field, and the vignetting it contains;
//! * the geometric map modulator → sensor ([`HomographyFit`]), from the dot centroids;
//! * the **effective mask** in sensor coordinates, `S_t = clip((pattern_t − dark) / (flat − dark), 0, 1)`,
//!   real-valued, which [`crate::sensing::CodedExposure::new`] takes directly.
//!
//! A coded capture then normalises as `y = T · (raw − dark) / (flat − dark)` ([`Photometric::normalize_coded`]):
//! the flat field is a white scene seen through a fully open modulator for all `T` sub-frames, so that is the
//! reading `T` of the library's coded-image units, and `y = Σ_t S_t ⊙ E_t` holds with the effective mask.
//!
//! **Grid detection** (chosen over a checkerboard because isolated dots survive strong blur and their
//! intensity-weighted centroids are unbiased under any locally affine map): the normalised grid capture is
//! thresholded at ½, 4-connected components are labelled, components touching the image border or much
//! smaller than the median are dropped, and each dot's centre is the centroid weighted by `value − ½`. The
//! dots are put in grid order by fitting: the four corner dots (extremes of `x + y` and `x − y`) give a first
//! homography from grid indices to the sensor, every predicted dot takes its nearest centroid, and the fit
//! is repeated with all dots. The grid must appear upright within about ±30° and not mirrored.
//!
//! ```
//! use codedcam::prototype::{Photometric, PhotometricParams};
//! let dark = ndarray::Array2::<f32>::from_elem((8, 8), 0.05);
//! let flat = ndarray::Array2::<f32>::from_elem((8, 8), 0.85);
//! let ph = Photometric::new(dark.view(), flat.view(), &PhotometricParams::default()).unwrap();
//! // A coded capture of 18 sub-frames reading half the flat field's signal: 9 in coded-image units.
//! let y = ph.normalize_coded(ndarray::Array2::<f32>::from_elem((8, 8), 0.45).view(), 18).unwrap();
//! assert!((y[[3, 3]] - 9.0).abs() < 1e-4);
//! ```

use super::homography::{fit_homography, warp_area, Homography, HomographyFit};
use crate::{Error, Result};
use ndarray::{Array2, Array3, ArrayView2, ArrayView3, Axis, Zip};

/// Converts an 8-bit raw frame to `[0, 1]` of full scale (divides by 255).
///
/// ```
/// let f = codedcam::prototype::unit_from_u8(ndarray::arr2(&[[0u8, 255]]).view());
/// assert_eq!(f[[0, 1]], 1.0);
/// ```
pub fn unit_from_u8(raw: ArrayView2<'_, u8>) -> Array2<f32> {
    raw.mapv(|v| v as f32 / 255.0)
}

/// Converts a raw frame of `bits` bits (1 to 16) stored in `u16` to `[0, 1]` of full scale (divides by
/// `2^bits − 1`); an error names the first value above the bit depth's range.
///
/// ```
/// let raw = ndarray::arr2(&[[0u16, 4095]]);
/// assert_eq!(codedcam::prototype::unit_from_u16(raw.view(), 12).unwrap()[[0, 1]], 1.0);
/// assert!(codedcam::prototype::unit_from_u16(ndarray::arr2(&[[5000u16]]).view(), 12).is_err());
/// ```
pub fn unit_from_u16(raw: ArrayView2<'_, u16>, bits: u32) -> Result<Array2<f32>> {
    if !(1..=16).contains(&bits) {
        return Err(Error::param(
            "bits",
            format!("must be in 1..=16, got {bits}"),
        ));
    }
    let max = ((1u32 << bits) - 1) as u16;
    if let Some(((y, x), v)) = raw.indexed_iter().find(|&(_, &v)| v > max) {
        return Err(Error::param(
            "bits",
            format!(
                "a {bits}-bit frame holds values up to {max}, found {v} at (y, x) = ({y}, {x}); give the sensor's real bit depth (e.g. 16)"
            ),
        ));
    }
    let s = 1.0 / max as f32;
    Ok(raw.mapv(|v| v as f32 * s))
}

/// The per-pixel mean of repeated captures `(N, H, W)` of the same field, `(H, W)`: labs average a few frames
/// of each calibration capture to lower the read noise by `√N`.
///
/// ```
/// let caps = ndarray::arr3(&[[[0.2f32, 0.4]], [[0.4, 0.6]]]);
/// assert_eq!(codedcam::prototype::average_captures(caps.view()).unwrap(), ndarray::arr2(&[[0.3f32, 0.5]]));
/// assert!(codedcam::prototype::average_captures(ndarray::Array3::<f32>::zeros((0, 2, 2)).view()).is_err());
/// ```
pub fn average_captures(frames: ArrayView3<'_, f32>) -> Result<Array2<f32>> {
    let (n, h, w) = frames.dim();
    if n == 0 || h == 0 || w == 0 {
        return Err(Error::shape(
            "repeated captures",
            "a non-empty (N, H, W) stack",
            frames.shape(),
        ));
    }
    crate::video::check_finite("repeated captures", frames)?;
    let mut acc = Array2::<f64>::zeros((h, w));
    for f in frames.outer_iter() {
        Zip::from(&mut acc)
            .and(&f)
            .par_for_each(|a, &v| *a += v as f64);
    }
    Ok(acc.mapv(|a| (a / n as f64) as f32))
}

/// Limits on the photometric captures.
///
/// ```
/// let p = codedcam::prototype::PhotometricParams::default();
/// assert!(p.saturation < 1.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhotometricParams {
    /// A flat-field pixel at or above this fraction of full scale counts as saturated.
    pub saturation: f32,
    /// The largest tolerated fraction of saturated flat-field pixels.
    pub max_saturated_fraction: f64,
    /// Pixels whose `flat − dark` is below this (fraction of full scale) see no light through the modulator;
    /// their effective mask is 0.
    pub min_signal: f32,
    /// The largest tolerated fraction of such unlit pixels.
    pub max_unlit_fraction: f64,
}

impl Default for PhotometricParams {
    fn default() -> Self {
        PhotometricParams {
            saturation: 0.98,
            max_saturated_fraction: 1e-3,
            min_signal: 0.02,
            max_unlit_fraction: 0.5,
        }
    }
}

/// The photometric response: dark frame and flat field (both in `[0, 1]` of full scale).
///
/// ```
/// use codedcam::prototype::{Photometric, PhotometricParams};
/// use ndarray::Array2;
/// let dark = Array2::<f32>::from_elem((4, 4), 0.1);
/// let flat = Array2::<f32>::from_elem((4, 4), 0.6);
/// let ph = Photometric::new(dark.view(), flat.view(), &PhotometricParams::default()).unwrap();
/// let y = ph.normalize(Array2::<f32>::from_elem((4, 4), 0.35).view()).unwrap();
/// assert!((y[[2, 2]] - 0.5).abs() < 1e-6);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Photometric {
    dark: Array2<f32>,
    /// `flat − dark`, with unlit pixels set to 0.
    span: Array2<f32>,
    unlit: usize,
    saturated: usize,
}

fn same_dim(what: &str, a: (usize, usize), b: (usize, usize)) -> Result<()> {
    if a != b {
        return Err(Error::shape(
            format!("{what} (all calibration captures must come from the same sensor region at the same resolution)"),
            &[a.0, a.1],
            &[b.0, b.1],
        ));
    }
    Ok(())
}

impl Photometric {
    /// Checks and stores the dark and flat captures: equal sizes, finite values, a flat field that is
    /// not saturated and is brighter than the dark frame over most of the image.
    ///
    /// ```
    /// use codedcam::prototype::{Photometric, PhotometricParams};
    /// use ndarray::Array2;
    /// let dark = Array2::<f32>::zeros((4, 4));
    /// let saturated = Array2::<f32>::ones((4, 4));
    /// let e = Photometric::new(dark.view(), saturated.view(), &PhotometricParams::default()).unwrap_err();
    /// assert!(e.to_string().contains("saturated"));
    /// ```
    pub fn new(
        dark: ArrayView2<'_, f32>,
        flat: ArrayView2<'_, f32>,
        params: &PhotometricParams,
    ) -> Result<Self> {
        same_dim("flat field vs dark frame", dark.dim(), flat.dim())?;
        if dark.is_empty() {
            return Err(Error::shape(
                "dark frame",
                "a non-empty image",
                dark.shape(),
            ));
        }
        crate::video::check_finite("dark frame", dark)?;
        crate::video::check_finite("flat field", flat)?;
        let n = dark.len();
        let saturated = flat.iter().filter(|&&v| v >= params.saturation).count();
        if saturated as f64 > params.max_saturated_fraction * n as f64 {
            return Err(Error::Infeasible(format!(
                "the flat field is saturated: {saturated} of {n} pixels ({:.2} %) read at least {} of full scale; capture it again with a shorter exposure or less light, so that the brightest pixel stays below about 90 % of full scale",
                100.0 * saturated as f64 / n as f64,
                params.saturation
            )));
        }
        let mut span = &flat - &dark;
        let mut unlit = 0usize;
        span.mapv_inplace(|v| {
            if v < params.min_signal {
                unlit += 1;
                0.0
            } else {
                v
            }
        });
        if unlit as f64 > params.max_unlit_fraction * n as f64 {
            return Err(Error::Infeasible(format!(
                "the flat field is less than {} of full scale above the dark frame at {unlit} of {n} pixels; capture the flat field with all modulator pixels on and more light or a longer exposure (and check that the dark and flat captures are not swapped)",
                params.min_signal
            )));
        }
        Ok(Photometric {
            dark: dark.to_owned(),
            span,
            unlit,
            saturated,
        })
    }

    /// A uniform response (no dark frame or flat field measured): dark level `dark` and white level `white`
    /// everywhere, in `[0, 1]` of full scale. For captures that come without calibration frames.
    ///
    /// ```
    /// let ph = codedcam::prototype::Photometric::uniform(2, 2, 0.0, 1.0).unwrap();
    /// assert_eq!(ph.dim(), (2, 2));
    /// assert!(codedcam::prototype::Photometric::uniform(2, 2, 0.5, 0.5).is_err());
    /// ```
    pub fn uniform(height: usize, width: usize, dark: f32, white: f32) -> Result<Self> {
        if !(dark.is_finite() && white.is_finite() && white > dark) {
            return Err(Error::param(
                "white-level",
                format!("the white level ({white}) must exceed the dark level ({dark})"),
            ));
        }
        Ok(Photometric {
            dark: Array2::from_elem((height, width), dark),
            span: Array2::from_elem((height, width), white - dark),
            unlit: 0,
            saturated: 0,
        })
    }

    /// Sensor size `(H, W)`.
    ///
    /// ```
    /// assert_eq!(codedcam::prototype::Photometric::uniform(3, 5, 0.0, 1.0).unwrap().dim(), (3, 5));
    /// ```
    pub fn dim(&self) -> (usize, usize) {
        self.dark.dim()
    }

    /// The dark frame.
    ///
    /// ```
    /// assert_eq!(codedcam::prototype::Photometric::uniform(1, 1, 0.25, 1.0).unwrap().dark()[[0, 0]], 0.25);
    /// ```
    pub fn dark(&self) -> ArrayView2<'_, f32> {
        self.dark.view()
    }

    /// `flat − dark` (0 at unlit pixels).
    ///
    /// ```
    /// assert_eq!(codedcam::prototype::Photometric::uniform(1, 1, 0.25, 1.0).unwrap().span()[[0, 0]], 0.75);
    /// ```
    pub fn span(&self) -> ArrayView2<'_, f32> {
        self.span.view()
    }

    /// The number of unlit pixels (flat barely above dark) and of saturated flat-field pixels.
    ///
    /// ```
    /// assert_eq!(codedcam::prototype::Photometric::uniform(1, 1, 0.0, 1.0).unwrap().defects(), (0, 0));
    /// ```
    pub fn defects(&self) -> (usize, usize) {
        (self.unlit, self.saturated)
    }

    /// `(frame − dark) / (flat − dark)`, unclipped (0 at unlit pixels).
    ///
    /// ```
    /// let ph = codedcam::prototype::Photometric::uniform(1, 2, 0.1, 0.9).unwrap();
    /// let y = ph.normalize(ndarray::arr2(&[[0.1f32, 0.9]]).view()).unwrap();
    /// assert_eq!(y, ndarray::arr2(&[[0.0f32, 1.0]]));
    /// ```
    pub fn normalize(&self, frame: ArrayView2<'_, f32>) -> Result<Array2<f32>> {
        same_dim("capture vs flat field", self.dim(), frame.dim())?;
        crate::video::check_finite("capture", frame)?;
        let mut out = Array2::<f32>::zeros(self.dim());
        Zip::from(&mut out)
            .and(&frame)
            .and(&self.dark)
            .and(&self.span)
            .par_for_each(|o, &f, &d, &s| *o = if s > 0.0 { (f - d) / s } else { 0.0 });
        Ok(out)
    }

    /// Normalises a raw coded capture of a `frames`-sub-frame exposure into coded-image units,
    /// `T · (raw − dark) / (flat − dark)` (see the module docs); not clipped.
    ///
    /// ```
    /// let ph = codedcam::prototype::Photometric::uniform(1, 1, 0.0, 0.8).unwrap();
    /// let y = ph.normalize_coded(ndarray::arr2(&[[0.4f32]]).view(), 10).unwrap();
    /// assert!((y[[0, 0]] - 5.0).abs() < 1e-5);
    /// ```
    pub fn normalize_coded(&self, raw: ArrayView2<'_, f32>, frames: usize) -> Result<Array2<f32>> {
        if frames == 0 {
            return Err(Error::param("frames", "must be at least 1"));
        }
        let mut y = self.normalize(raw)?;
        y.mapv_inplace(|v| v * frames as f32);
        Ok(y)
    }

    /// The vignetting of the flat field: `flat − dark` relative to its mean over the central 10 % × 10 %
    /// of the image, with a radial fall-off profile of `bins` rings from the image centre to the corners.
    ///
    /// ```
    /// let ph = codedcam::prototype::Photometric::uniform(16, 16, 0.0, 0.5).unwrap();
    /// let v = ph.vignetting(8).unwrap();
    /// assert!((v.corner_ratio - 1.0).abs() < 1e-6);
    /// ```
    pub fn vignetting(&self, bins: usize) -> Result<VignettingReport> {
        vignetting_map(self.span.view(), bins)
    }
}

/// A vignetting map and its radial fall-off.
///
/// ```
/// let flat = ndarray::Array2::<f32>::from_shape_fn((21, 21), |(y, x)| {
///     let r2 = (x as f32 - 10.0).powi(2) + (y as f32 - 10.0).powi(2);
///     1.0 - r2 / 1000.0
/// });
/// let v = codedcam::prototype::vignetting_map(flat.view(), 10).unwrap();
/// assert!(v.corner_ratio < 0.85 && v.profile[0].relative > 0.99);
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct VignettingReport {
    /// The flat field relative to the centre, `(H, W)`.
    #[serde(skip)]
    pub map: Array2<f32>,
    /// The radial profile: mean relative response per ring, from the centre out.
    pub profile: Vec<RadialBin>,
    /// Mean relative response in the four corner windows (each 10 % × 10 % of the image).
    pub corner_ratio: f64,
    /// The smallest value of the map.
    pub min_ratio: f64,
}

/// One ring of a radial profile.
///
/// ```
/// let b = codedcam::prototype::RadialBin { radius_px: 3.0, relative: 0.9, pixels: 12 };
/// assert_eq!(b.pixels, 12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RadialBin {
    /// Mean radius of the ring's pixels from the image centre, pixels.
    pub radius_px: f64,
    /// Mean relative response in the ring.
    pub relative: f64,
    /// Number of pixels in the ring.
    pub pixels: usize,
}

/// The vignetting map of a flat field (dark already subtracted): the field relative to its mean over the
/// central 10 % × 10 % window, and a radial profile in `bins` rings out to the corners.
///
/// ```
/// let flat = ndarray::Array2::<f32>::from_elem((10, 10), 0.5);
/// let v = codedcam::prototype::vignetting_map(flat.view(), 4).unwrap();
/// assert_eq!(v.profile.len(), 4);
/// assert!(codedcam::prototype::vignetting_map(ndarray::Array2::<f32>::zeros((10, 10)).view(), 4).is_err());
/// ```
pub fn vignetting_map(flat: ArrayView2<'_, f32>, bins: usize) -> Result<VignettingReport> {
    let (h, w) = flat.dim();
    if h < 2 || w < 2 {
        return Err(Error::shape("flat field", "at least 2 x 2 pixels", &[h, w]));
    }
    if bins == 0 {
        return Err(Error::param("bins", "must be at least 1"));
    }
    crate::video::check_finite("flat field", flat)?;
    let win = |y0: usize, x0: usize, wh: usize, ww: usize| -> f64 {
        let v = flat.slice(ndarray::s![y0..y0 + wh, x0..x0 + ww]);
        v.iter().map(|&a| a as f64).sum::<f64>() / v.len() as f64
    };
    let (wh, ww) = ((h / 10).max(1), (w / 10).max(1));
    let centre = win((h - wh) / 2, (w - ww) / 2, wh, ww);
    if centre.is_nan() || centre <= 0.0 {
        return Err(Error::Infeasible(
            "the flat field is not brighter than the dark frame at the image centre; capture a lit flat field".into(),
        ));
    }
    let map = flat.mapv(|v| (v as f64 / centre) as f32);
    let corners = [
        win(0, 0, wh, ww),
        win(0, w - ww, wh, ww),
        win(h - wh, 0, wh, ww),
        win(h - wh, w - ww, wh, ww),
    ];
    let corner_ratio = corners.iter().sum::<f64>() / 4.0 / centre;
    let (cy, cx) = ((h as f64 - 1.0) / 2.0, (w as f64 - 1.0) / 2.0);
    let rmax = (cx * cx + cy * cy).sqrt() * (1.0 + 1e-9);
    let mut acc = vec![(0.0f64, 0.0f64, 0usize); bins];
    for ((y, x), &v) in map.indexed_iter() {
        let r = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
        let b = ((r / rmax * bins as f64) as usize).min(bins - 1);
        acc[b].0 += r;
        acc[b].1 += v as f64;
        acc[b].2 += 1;
    }
    let profile = acc
        .into_iter()
        .filter(|a| a.2 > 0)
        .map(|(r, v, n)| RadialBin {
            radius_px: r / n as f64,
            relative: v / n as f64,
            pixels: n,
        })
        .collect();
    let min_ratio = map.iter().fold(f64::INFINITY, |m, &v| m.min(v as f64));
    Ok(VignettingReport {
        map,
        profile,
        corner_ratio,
        min_ratio,
    })
}

/// A grid of round dots displayed on the modulator for geometric calibration.
///
/// Dot `(i, j)` (row `i`, column `j`) is centred on modulator pixel `origin + (j, i) · pitch` and covers the
/// pixels whose centres lie within `radius` of it.
///
/// ```
/// let g = codedcam::prototype::DotGrid { rows: 2, cols: 3, pitch: 10, origin: (5, 5), radius: 2.5 };
/// assert_eq!(g.centres()[4], [15.0, 15.0]);
/// let img = g.render(30, 40).unwrap();
/// assert_eq!(img[[15, 25]], 1);
/// assert_eq!(img[[0, 0]], 0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DotGrid {
    /// Rows of dots.
    pub rows: usize,
    /// Columns of dots.
    pub cols: usize,
    /// Distance between neighbouring dot centres, modulator pixels.
    pub pitch: usize,
    /// Centre `(x, y)` of dot (0, 0), modulator pixels.
    pub origin: (usize, usize),
    /// Dot radius, modulator pixels.
    pub radius: f64,
}

impl DotGrid {
    /// The dot centres `[x, y]` on the modulator, row-major.
    ///
    /// ```
    /// let g = codedcam::prototype::DotGrid { rows: 2, cols: 2, pitch: 4, origin: (1, 2), radius: 1.0 };
    /// assert_eq!(g.centres(), vec![[1.0, 2.0], [5.0, 2.0], [1.0, 6.0], [5.0, 6.0]]);
    /// ```
    pub fn centres(&self) -> Vec<[f64; 2]> {
        (0..self.rows)
            .flat_map(|i| {
                (0..self.cols).map(move |j| {
                    [
                        (self.origin.0 + j * self.pitch) as f64,
                        (self.origin.1 + i * self.pitch) as f64,
                    ]
                })
            })
            .collect()
    }

    fn validate(&self) -> Result<()> {
        if self.rows < 2 || self.cols < 2 || self.rows.saturating_mul(self.cols) > 1 << 20 {
            return Err(Error::param(
                "grid",
                format!(
                    "needs at least 2 x 2 dots and at most 2^20, got {} x {}",
                    self.rows, self.cols
                ),
            ));
        }
        if !(self.radius.is_finite()
            && self.radius >= 0.5
            && 2.0 * self.radius < self.pitch as f64 - 1.0)
        {
            return Err(Error::param(
                "grid",
                format!("the dot radius ({}) must be at least 0.5 and leave a gap between dots {} pixels apart", self.radius, self.pitch),
            ));
        }
        Ok(())
    }

    /// The grid as a binary modulator image of `height × width`; every dot must lie fully inside it.
    ///
    /// ```
    /// let g = codedcam::prototype::DotGrid { rows: 2, cols: 2, pitch: 10, origin: (1, 1), radius: 2.0 };
    /// assert!(g.render(20, 20).is_err()); // the first dot crosses the border
    /// ```
    pub fn render(&self, height: usize, width: usize) -> Result<Array2<u8>> {
        self.validate()?;
        let r = self.radius;
        let last_x = (self.cols - 1)
            .saturating_mul(self.pitch)
            .saturating_add(self.origin.0);
        let last_y = (self.rows - 1)
            .saturating_mul(self.pitch)
            .saturating_add(self.origin.1);
        if height.saturating_mul(width) > 1 << 31 {
            return Err(Error::param(
                "resolution",
                "the modulator image would exceed 2^31 pixels",
            ));
        }
        if (self.origin.0 as f64) < r
            || (self.origin.1 as f64) < r
            || last_x as f64 + r > width as f64 - 1.0
            || last_y as f64 + r > height as f64 - 1.0
        {
            return Err(Error::param(
                "grid",
                format!("a {} x {} grid of pitch {} at origin {:?} with radius {r} does not fit a {width}x{height} modulator", self.rows, self.cols, self.pitch, self.origin),
            ));
        }
        let mut img = Array2::<u8>::zeros((height, width));
        let ri = r.ceil() as isize;
        for c in self.centres() {
            let (cx, cy) = (c[0] as isize, c[1] as isize);
            for dy in -ri..=ri {
                for dx in -ri..=ri {
                    if ((dx * dx + dy * dy) as f64) <= r * r {
                        img[[(cy + dy) as usize, (cx + dx) as usize]] = 1;
                    }
                }
            }
        }
        Ok(img)
    }
}

/// Finds the dots of a `rows × cols` grid in a normalised capture (`(grid − dark) / (flat − dark)`, dots
/// near 1, background near 0) and returns their centres `[x, y]` in grid order (row-major, matching
/// [`DotGrid::centres`]). See the module docs for the method. Errors say what to capture differently.
///
/// ```
/// use codedcam::prototype::{detect_dots, DotGrid};
/// let g = DotGrid { rows: 3, cols: 4, pitch: 8, origin: (6, 6), radius: 2.0 };
/// let img = g.render(32, 40).unwrap().mapv(f32::from);
/// let dots = detect_dots(img.view(), 3, 4).unwrap();
/// assert_eq!(dots.len(), 12);
/// assert!((dots[5][0] - 14.0).abs() < 1e-9 && (dots[5][1] - 14.0).abs() < 1e-9);
/// ```
pub fn detect_dots(image: ArrayView2<'_, f32>, rows: usize, cols: usize) -> Result<Vec<[f64; 2]>> {
    let (h, w) = image.dim();
    if rows < 2 || cols < 2 {
        return Err(Error::param(
            "grid",
            format!("needs at least 2 x 2 dots, got {rows} x {cols}"),
        ));
    }
    crate::video::check_finite("grid capture", image)?;
    let thr = 0.5f32;
    let mut label = Array2::<u32>::zeros((h, w));
    // Components: (id, [x0, x1, y0, y1] bounding box, area, touches the border).
    let mut comps: Vec<(u32, [usize; 4], usize, bool)> = Vec::new();
    let mut stack = Vec::new();
    for y0 in 0..h {
        for x0 in 0..w {
            if image[[y0, x0]] <= thr || label[[y0, x0]] != 0 {
                continue;
            }
            let id = comps.len() as u32 + 1;
            let mut c = (id, [x0, x0, y0, y0], 0usize, false);
            label[[y0, x0]] = id;
            stack.push((y0, x0));
            while let Some((y, x)) = stack.pop() {
                c.1 = [c.1[0].min(x), c.1[1].max(x), c.1[2].min(y), c.1[3].max(y)];
                c.2 += 1;
                if y == 0 || x == 0 || y == h - 1 || x == w - 1 {
                    c.3 = true;
                }
                let mut visit = |yy: usize, xx: usize| {
                    if image[[yy, xx]] > thr && label[[yy, xx]] == 0 {
                        label[[yy, xx]] = id;
                        stack.push((yy, xx));
                    }
                };
                if y > 0 {
                    visit(y - 1, x);
                }
                if y + 1 < h {
                    visit(y + 1, x);
                }
                if x > 0 {
                    visit(y, x - 1);
                }
                if x + 1 < w {
                    visit(y, x + 1);
                }
            }
            comps.push(c);
        }
    }
    let want = rows.saturating_mul(cols);
    let inner: Vec<_> = comps.iter().filter(|c| !c.3).collect();
    let touching = comps.len() - inner.len();
    let mut areas: Vec<usize> = inner.iter().map(|c| c.2).collect();
    areas.sort_unstable();
    let median = areas.get(areas.len() / 2).copied().unwrap_or(0);
    // Centroid weighted by the normalised intensity over the bounding box grown by 2 pixels (so the dot's
    // blurred rim below the threshold counts too, and thresholding does not bias the centre), leaving out
    // pixels of other dots.
    let centre =
        |&&(id, [x0, x1, y0, y1], _, _): &&(u32, [usize; 4], usize, bool)| -> Option<[f64; 2]> {
            let (mut sx, mut sy, mut sw) = (0.0f64, 0.0f64, 0.0f64);
            for y in y0.saturating_sub(2)..(y1 + 3).min(h) {
                for x in x0.saturating_sub(2)..(x1 + 3).min(w) {
                    let l = label[[y, x]];
                    if l == 0 || l == id {
                        let v = image[[y, x]] as f64;
                        sx += v * x as f64;
                        sy += v * y as f64;
                        sw += v;
                    }
                }
            }
            (sw > 0.0).then(|| [sx / sw, sy / sw])
        };
    let dots: Vec<[f64; 2]> = inner
        .iter()
        .filter(|c| c.2 * 4 >= median)
        .filter_map(centre)
        .collect();
    if dots.len() != want {
        let big = comps.iter().map(|c| c.2).max().unwrap_or(0);
        let hint = if big > h * w / 4 {
            "one bright region covers much of the image: the capture is not normalised by the flat field, or the dots merge (display a grid with a larger pitch or smaller dots)"
        } else if touching > 0 {
            "some dots touch the image border: move the grid (or shrink it) so that every dot lies fully inside the sensor's view"
        } else if dots.is_empty() {
            "nothing exceeds half of the flat-field level: display the dot grid over the white field and capture it with the same exposure as the flat field"
        } else {
            "check that the grid given matches the one displayed, and that the capture is in focus and not saturated"
        };
        return Err(Error::Infeasible(format!(
            "found {} dots (and {touching} touching the border) in the grid capture, expected {rows} x {cols} = {want}; {hint}",
            dots.len()
        )));
    }
    order_grid(&dots, rows, cols)
}

/// Puts detected dot centres into grid order by fitting (see the module docs).
fn order_grid(dots: &[[f64; 2]], rows: usize, cols: usize) -> Result<Vec<[f64; 2]>> {
    let arg = |f: &dyn Fn(&[f64; 2]) -> f64, max: bool| -> [f64; 2] {
        let mut best = dots[0];
        for d in dots {
            if (max && f(d) > f(&best)) || (!max && f(d) < f(&best)) {
                best = *d;
            }
        }
        best
    };
    let tl = arg(&|p| p[0] + p[1], false);
    let br = arg(&|p| p[0] + p[1], true);
    let tr = arg(&|p| p[0] - p[1], true);
    let bl = arg(&|p| p[0] - p[1], false);
    let (c1, r1) = ((cols - 1) as f64, (rows - 1) as f64);
    let idx_corners = [[0.0, 0.0], [c1, 0.0], [0.0, r1], [c1, r1]];
    let unordered = || {
        Error::Infeasible(format!(
            "the detected dots do not form a {rows} x {cols} grid; check the grid size given, and display the grid upright (within about 30 degrees) and not mirrored"
        ))
    };
    let mut h = fit_homography(&idx_corners, &[tl, tr, bl, br])
        .map_err(|_| unordered())?
        .homography;
    let idx: Vec<[f64; 2]> = (0..rows)
        .flat_map(|i| (0..cols).map(move |j| [j as f64, i as f64]))
        .collect();
    let mut ordered = vec![[0.0; 2]; idx.len()];
    for _round in 0..3 {
        let mut used = vec![false; dots.len()];
        for (k, q) in idx.iter().enumerate() {
            let p = h.map(*q);
            // Local spacing: distance to the predicted neighbours.
            let pn = h.map([q[0] + 1.0, q[1]]);
            let pm = h.map([q[0], q[1] + 1.0]);
            let spacing =
                ((pn[0] - p[0]).hypot(pn[1] - p[1])).min((pm[0] - p[0]).hypot(pm[1] - p[1]));
            let (mut best, mut bd) = (usize::MAX, f64::INFINITY);
            for (n, d) in dots.iter().enumerate() {
                let dd = (d[0] - p[0]).hypot(d[1] - p[1]);
                if dd < bd {
                    bd = dd;
                    best = n;
                }
            }
            if best == usize::MAX || bd.is_nan() || bd >= 0.35 * spacing || used[best] {
                return Err(unordered());
            }
            used[best] = true;
            ordered[k] = dots[best];
        }
        h = fit_homography(&idx, &ordered)
            .map_err(|_| unordered())?
            .homography;
    }
    Ok(ordered)
}

/// Parameters of [`calibrate`].
///
/// ```
/// let g = codedcam::prototype::DotGrid { rows: 4, cols: 4, pitch: 16, origin: (8, 8), radius: 3.0 };
/// let p = codedcam::prototype::CalibrationParams { grid: g, photometric: Default::default(), vignetting_bins: 16 };
/// assert_eq!(p.grid.rows, 4);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CalibrationParams {
    /// The dot grid that was displayed for the grid capture.
    pub grid: DotGrid,
    /// Limits on the photometric captures.
    pub photometric: PhotometricParams,
    /// Rings of the vignetting profile.
    pub vignetting_bins: usize,
}

/// The captures [`calibrate`] needs, in `[0, 1]` of full scale, all of the same `(H, W)`.
///
/// ```
/// use ndarray::{Array2, Array3};
/// let (d, f, g) = (Array2::<f32>::zeros((4, 4)), Array2::<f32>::zeros((4, 4)), Array2::<f32>::zeros((4, 4)));
/// let p = Array3::<f32>::zeros((2, 4, 4));
/// let c = codedcam::prototype::CalibrationCaptures { dark: d.view(), flat: f.view(), patterns: p.view(), grid: g.view() };
/// assert_eq!(c.patterns.dim().0, 2);
/// ```
#[derive(Debug, Clone, Copy)]
pub struct CalibrationCaptures<'a> {
    /// Dark frame.
    pub dark: ArrayView2<'a, f32>,
    /// Flat white field, all modulator pixels on.
    pub flat: ArrayView2<'a, f32>,
    /// One capture per sub-frame pattern on the white field, `(T, H, W)`.
    pub patterns: ArrayView3<'a, f32>,
    /// The displayed dot grid on the white field.
    pub grid: ArrayView2<'a, f32>,
}

/// Everything [`calibrate`] estimates (the example there shows a full run).
///
/// ```
/// fn report(cal: &codedcam::prototype::Calibration) -> String {
///     format!("{:.3} px RMS over {} dots, {} sub-frames", cal.geometry.rms_px, cal.geometry.points, cal.effective_mask.dim().0)
/// }
/// ```
#[derive(Debug, Clone)]
pub struct Calibration {
    /// The modulator → sensor homography and its residuals at the dots.
    pub geometry: HomographyFit,
    /// Detected dot centres on the sensor, grid order.
    pub dots: Vec<[f64; 2]>,
    /// Dark frame and flat field.
    pub photometric: Photometric,
    /// Vignetting of the flat field.
    pub vignetting: VignettingReport,
    /// The effective mask in sensor coordinates, `(T, H, W)`, in `[0, 1]`.
    pub effective_mask: Array3<f32>,
    /// How many mask values fell outside `[0, 1]` (noise, or pattern captures brighter than the flat field)
    /// and were clipped.
    pub clipped: usize,
}

/// The effective mask from per-sub-frame pattern captures: `clip((pattern_t − dark) / (flat − dark), 0, 1)`
/// (0 at unlit pixels). Returns the mask and the number of clipped values; clipping is the physical
/// normalisation (a modulator pixel transmits between nothing and everything), and the count tells how far
/// noise pushed the measurement outside.
///
/// ```
/// use codedcam::prototype::{effective_mask, Photometric};
/// let ph = Photometric::uniform(1, 2, 0.0, 0.5).unwrap();
/// let caps = ndarray::arr3(&[[[0.25f32, 0.6]]]);
/// let (m, clipped) = effective_mask(caps.view(), &ph).unwrap();
/// assert_eq!(m, ndarray::arr3(&[[[0.5f32, 1.0]]]));
/// assert_eq!(clipped, 1);
/// ```
pub fn effective_mask(
    patterns: ArrayView3<'_, f32>,
    photometric: &Photometric,
) -> Result<(Array3<f32>, usize)> {
    let (t, h, w) = patterns.dim();
    if t == 0 {
        return Err(Error::shape(
            "pattern captures",
            "at least one sub-frame",
            patterns.shape(),
        ));
    }
    same_dim("pattern captures vs flat field", photometric.dim(), (h, w))?;
    let mut out = Array3::<f32>::zeros((t, h, w));
    let mut clipped = 0usize;
    for (k, (cap, mut dst)) in patterns.outer_iter().zip(out.outer_iter_mut()).enumerate() {
        crate::video::check_finite(&format!("pattern capture {k}"), cap)?;
        Zip::from(&mut dst)
            .and(&cap)
            .and(&photometric.dark)
            .and(&photometric.span)
            .for_each(|o, &c, &d, &s| {
                let v = if s > 0.0 { (c - d) / s } else { 0.0 };
                if !(0.0..=1.0).contains(&v) {
                    clipped += 1;
                }
                *o = v.clamp(0.0, 1.0);
            });
    }
    Ok((out, clipped))
}

/// The ideal mask as the sensor would see it without blur: each modulator frame `(T, H_mod, W_mod)` in
/// `{0, 1}` rendered into sensor pixels of `(H, W)` by area coverage through the homography (8 × 8 samples
/// per pixel). A model to compare a measured effective mask against, or to fall back on where pattern
/// captures are missing.
///
/// ```
/// use codedcam::prototype::{ideal_mask_on_sensor, Homography};
/// let frames = ndarray::Array3::<u8>::ones((2, 8, 8));
/// let m = ideal_mask_on_sensor(frames.view(), &Homography::identity(), (8, 8)).unwrap();
/// assert_eq!(m[[1, 4, 4]], 1.0);
/// ```
pub fn ideal_mask_on_sensor(
    frames: ArrayView3<'_, u8>,
    modulator_to_sensor: &Homography,
    sensor_dim: (usize, usize),
) -> Result<Array3<f32>> {
    let (t, _, _) = frames.dim();
    let mut out = Array3::<f32>::zeros((t, sensor_dim.0, sensor_dim.1));
    for (f, mut dst) in frames.axis_iter(Axis(0)).zip(out.outer_iter_mut()) {
        let ff = f.mapv(|v| f32::from(u8::from(v > 0)));
        dst.assign(&warp_area(
            ff.view(),
            modulator_to_sensor,
            sensor_dim,
            8,
            0.0,
        )?);
    }
    Ok(out)
}

/// Calibrates a prototype from its captures (see the module docs): photometric response, vignetting,
/// modulator → sensor homography from the dot grid, and the effective mask.
///
/// ```
/// use codedcam::prototype::*;
/// use ndarray::{Array2, Array3};
/// // A modulator seen one-to-one, shifted by (-2, -3) pixels, with a dark level of 0.05 and a flat of 0.8.
/// let grid = DotGrid { rows: 3, cols: 3, pitch: 12, origin: (6, 6), radius: 2.0 };
/// let h = Homography::similarity(1.0, 0.0, [-2.0, -3.0]);
/// let lit = |m: &Array2<f32>| m.mapv(|v| 0.05 + 0.75 * v);
/// let on = warp_area(Array2::<f32>::ones((40, 40)).view(), &h, (36, 36), 4, 0.0).unwrap();
/// let dots = warp_area(grid.render(40, 40).unwrap().mapv(f32::from).view(), &h, (36, 36), 4, 0.0).unwrap();
/// let pat = Array3::from_shape_fn((1, 36, 36), |(_, y, x)| on[[y, x]] * ((x / 3 + y / 3) % 2) as f32);
/// let (dark, flat, gridc) = (lit(&Array2::zeros((36, 36))), lit(&on), lit(&dots));
/// let pats = pat.mapv(|v| 0.05 + 0.75 * v);
/// let caps = CalibrationCaptures { dark: dark.view(), flat: flat.view(), patterns: pats.view(), grid: gridc.view() };
/// let params = CalibrationParams { grid, photometric: PhotometricParams::default(), vignetting_bins: 8 };
/// let cal = calibrate(&caps, &params).unwrap();
/// assert!(cal.geometry.homography.rms_distance(&h, 36, 36, 4) < 1e-6);
/// assert!((cal.effective_mask[[0, 10, 10]] - pat[[0, 10, 10]]).abs() < 1e-5);
/// ```
pub fn calibrate(
    captures: &CalibrationCaptures<'_>,
    params: &CalibrationParams,
) -> Result<Calibration> {
    let dim = captures.dark.dim();
    same_dim("flat field vs dark frame", dim, captures.flat.dim())?;
    same_dim("grid capture vs dark frame", dim, captures.grid.dim())?;
    let (_, ph, pw) = captures.patterns.dim();
    same_dim("pattern captures vs dark frame", dim, (ph, pw))?;
    params.grid.validate()?;
    let photometric = Photometric::new(captures.dark, captures.flat, &params.photometric)?;
    let vignetting = photometric.vignetting(params.vignetting_bins.max(1))?;
    let grid_norm = photometric.normalize(captures.grid)?;
    let dots = detect_dots(grid_norm.view(), params.grid.rows, params.grid.cols)?;
    let geometry = fit_homography(&params.grid.centres(), &dots)?;
    let (effective_mask, clipped) = effective_mask(captures.patterns, &photometric)?;
    Ok(Calibration {
        geometry,
        dots,
        photometric,
        vignetting,
        effective_mask,
        clipped,
    })
}
