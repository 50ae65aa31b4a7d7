//! System characterisation (paper, Section 7.3): field of view, light efficiency, the slanted-edge MTF
//! (ISO 12233 e-SFR, as in `sfrmat3`), and a plot of the MTF. The vignetting map is
//! [`super::vignetting_map`].
//!
//! ```
//! let fov = codedcam::prototype::field_of_view(8.8, 6.6, 16.0).unwrap();
//! assert!((fov.horizontal_deg - 30.75).abs() < 0.01 && (fov.vertical_deg - 23.31).abs() < 0.01);
//! ```

use crate::{Error, Result};
use ndarray::{s, Array2, Array3, ArrayView2};

/// Horizontal, vertical and diagonal field of view, degrees.
///
/// ```
/// let f = codedcam::prototype::field_of_view(8.8, 6.6, 16.0).unwrap();
/// assert!((f.vertical_deg - 23.31).abs() < 0.01);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FieldOfView {
    /// Across the sensor width, degrees.
    pub horizontal_deg: f64,
    /// Across the sensor height, degrees.
    pub vertical_deg: f64,
    /// Across the sensor diagonal, degrees.
    pub diagonal_deg: f64,
}

/// The field of view of a lens of focal length `focal_mm` on a `width_mm × height_mm` sensor (paper,
/// Eq. 4): `2 · atan(d / 2f)` for each extent `d` (a lens focused at infinity).
///
/// ```
/// let f = codedcam::prototype::field_of_view(8.8, 6.6, 16.0).unwrap();
/// assert!((f.horizontal_deg - 2.0 * (8.8f64 / 32.0).atan().to_degrees()).abs() < 1e-12);
/// assert!(codedcam::prototype::field_of_view(8.8, 6.6, 0.0).is_err());
/// ```
pub fn field_of_view(width_mm: f64, height_mm: f64, focal_mm: f64) -> Result<FieldOfView> {
    for (name, v) in [
        ("sensor-size", width_mm),
        ("sensor-size", height_mm),
        ("focal-length", focal_mm),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::param(
                name,
                format!("must be a positive length in mm, got {v}"),
            ));
        }
    }
    let a = |d: f64| 2.0 * (d / (2.0 * focal_mm)).atan().to_degrees();
    Ok(FieldOfView {
        horizontal_deg: a(width_mm),
        vertical_deg: a(height_mm),
        diagonal_deg: a(width_mm.hypot(height_mm)),
    })
}

/// Light efficiency of the modulator path.
///
/// ```
/// let e = codedcam::prototype::LightEfficiency { ratio: 0.4, with_mean: 0.2, without_mean: 0.5 };
/// assert_eq!(e.ratio, 0.4);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LightEfficiency {
    /// `mean(with − dark) / mean(without − dark)`.
    pub ratio: f64,
    /// Mean dark-subtracted level through the modulator path, fraction of full scale.
    pub with_mean: f64,
    /// Mean dark-subtracted level without the modulator path, fraction of full scale.
    pub without_mean: f64,
}

/// Light efficiency from two flat-field captures of the same scene and exposure, through the modulator path
/// (all pixels on) and without it, in `[0, 1]` of full scale, with an optional dark frame subtracted from
/// both. Saturated captures (more than 0.1 % of pixels at 98 % of full scale or more) are refused.
///
/// ```
/// use ndarray::Array2;
/// let with = Array2::<f32>::from_elem((8, 8), 0.2);
/// let without = Array2::<f32>::from_elem((8, 8), 0.8);
/// let e = codedcam::prototype::light_efficiency(with.view(), without.view(), None).unwrap();
/// assert!((e.ratio - 0.25).abs() < 1e-6);
/// ```
pub fn light_efficiency(
    with: ArrayView2<'_, f32>,
    without: ArrayView2<'_, f32>,
    dark: Option<ArrayView2<'_, f32>>,
) -> Result<LightEfficiency> {
    if with.dim() != without.dim() || with.is_empty() {
        return Err(Error::shape(
            "flat field without the modulator vs with it (capture both at the same resolution)",
            with.shape(),
            without.shape(),
        ));
    }
    if let Some(d) = dark
        && d.dim() != with.dim()
    {
        return Err(Error::shape(
            "dark frame vs flat fields",
            with.shape(),
            d.shape(),
        ));
    }
    let n = with.len() as f64;
    let mut means = [0.0f64; 2];
    for (k, (name, img)) in [
        ("with the modulator", with),
        ("without the modulator", without),
    ]
    .into_iter()
    .enumerate()
    {
        crate::video::check_finite("flat field", img)?;
        let sat = img.iter().filter(|&&v| v >= 0.98).count();
        if sat as f64 > 1e-3 * n {
            return Err(Error::Infeasible(format!(
                "the flat field {name} is saturated at {sat} pixels; capture both flat fields with a shorter exposure so that no pixel reaches full scale"
            )));
        }
        let sum: f64 = match dark {
            Some(d) => img
                .iter()
                .zip(d.iter())
                .map(|(&a, &b)| (a - b) as f64)
                .sum(),
            None => img.iter().map(|&a| a as f64).sum(),
        };
        means[k] = sum / n;
    }
    if means[1].is_nan() || means[1] <= 1e-6 {
        return Err(Error::Infeasible(
            "the flat field without the modulator is not brighter than the dark level; capture it lit".into(),
        ));
    }
    Ok(LightEfficiency {
        ratio: means[0] / means[1],
        with_mean: means[0],
        without_mean: means[1],
    })
}

/// A rectangle of an image, pixels.
///
/// ```
/// let r: codedcam::prototype::Region = "10,20,64,48".parse().unwrap();
/// assert_eq!((r.x, r.y, r.width, r.height), (10, 20, 64, 48));
/// assert!("10,20".parse::<codedcam::prototype::Region>().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Region {
    /// Left column.
    pub x: usize,
    /// Top row.
    pub y: usize,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
}

impl std::str::FromStr for Region {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let v: Vec<usize> = s
            .split(',')
            .map(|p| p.trim().parse::<usize>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| {
                Error::param(
                    "region",
                    format!("expected X,Y,W,H (four whole numbers), got {s:?}"),
                )
            })?;
        if v.len() != 4 {
            return Err(Error::param(
                "region",
                format!("expected X,Y,W,H (four whole numbers), got {s:?}"),
            ));
        }
        Ok(Region {
            x: v[0],
            y: v[1],
            width: v[2],
            height: v[3],
        })
    }
}

/// Parameters of the slanted-edge MTF.
///
/// ```
/// let p = codedcam::prototype::MtfParams::default();
/// assert_eq!(p.oversample, 4);
/// assert!(p.derivative_correction);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MtfParams {
    /// Oversampling of the edge-spread function (bins per pixel), 4 in ISO 12233.
    pub oversample: usize,
    /// Multiply the line-spread function by a Hamming window centred on it.
    pub window: bool,
    /// Divide the MTF by the response of the finite difference that turns the ESF into the LSF
    /// (`sinc(f / oversample)`), as `sfrmat3` does.
    pub derivative_correction: bool,
    /// Divide the MTF by the response of the averaging within each ESF bin (another
    /// `sinc(f / oversample)`); not in `sfrmat3`, but it removes a 2.5 % bias at Nyquist.
    pub bin_correction: bool,
    /// Edges closer than this to a pixel axis are refused as not slanted, degrees.
    pub min_angle_deg: f64,
    /// Edges further than this from a pixel axis are refused, degrees.
    pub max_angle_deg: f64,
}

impl Default for MtfParams {
    fn default() -> Self {
        MtfParams {
            oversample: 4,
            window: true,
            derivative_correction: true,
            bin_correction: true,
            min_angle_deg: 1.0,
            max_angle_deg: 30.0,
        }
    }
}

/// The result of a slanted-edge measurement (see [`slanted_edge_mtf`]).
///
/// ```
/// let r = codedcam::prototype::MtfResult { frequency: vec![0.0, 0.25, 0.5], mtf: vec![1.0, 0.7, 0.3],
///     mtf50: Some(0.375), mtf_nyquist: 0.3, edge_angle_deg: 5.0, vertical_edge: true, esf: vec![] };
/// assert_eq!(r.frequency.len(), r.mtf.len());
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MtfResult {
    /// Spatial frequency, cycles per pixel, from 0 up to 1 (twice Nyquist).
    pub frequency: Vec<f64>,
    /// MTF at each frequency, 1 at 0.
    pub mtf: Vec<f64>,
    /// The frequency where the MTF first falls to 0.5 (linear interpolation), cycles per pixel; `None` when it
    /// stays above 0.5 over the range.
    pub mtf50: Option<f64>,
    /// MTF at the Nyquist frequency, 0.5 cycles per pixel.
    pub mtf_nyquist: f64,
    /// Angle between the edge and the nearest pixel axis, degrees (signed).
    pub edge_angle_deg: f64,
    /// Whether the edge is near-vertical (`true`) or near-horizontal.
    pub vertical_edge: bool,
    /// The edge-spread function, oversampled, in bins of `1 / oversample` pixel along the edge normal.
    pub esf: Vec<f64>,
}

/// The slanted-edge MTF (ISO 12233 e-SFR, after `sfrmat3`) of an image region holding one straight edge
/// tilted 1–30° from the pixel columns or rows:
///
/// 1. the edge orientation is taken from the mean absolute gradients (a near-horizontal edge is transposed);
/// 2. in each row, the edge is located as the centroid of the derivative (refined once under a Hamming window);
/// 3. a straight line is fitted to those locations, giving the edge angle;
/// 4. every pixel is projected onto the edge normal and averaged into bins of `1 / oversample` pixel
///    (empty bins are interpolated), giving the oversampled edge-spread function;
/// 5. its finite difference is the line-spread function, multiplied by a Hamming window centred on it;
/// 6. the DFT magnitude, normalised at zero frequency, is the MTF, with frequencies in cycles per pixel along
///    the edge normal; the finite-difference (and bin-averaging) responses are divided out if asked.
///
/// ```
/// use codedcam::prototype::{slanted_edge_mtf, MtfParams};
/// // A sharp edge tilted by atan(0.1) = 5.7 degrees, area-sampled.
/// let img = ndarray::Array2::<f32>::from_shape_fn((64, 64), |(y, x)| {
///     let e = 30.0 + 0.1 * y as f32;
///     (x as f32 + 0.5 - e).clamp(0.0, 1.0) * 0.8 + 0.1
/// });
/// let r = slanted_edge_mtf(img.view(), None, &MtfParams::default()).unwrap();
/// assert!((r.edge_angle_deg - 0.1f64.atan().to_degrees()).abs() < 0.1);
/// assert!(r.mtf50.unwrap() > 0.4);
/// ```
pub fn slanted_edge_mtf(
    image: ArrayView2<'_, f32>,
    region: Option<Region>,
    params: &MtfParams,
) -> Result<MtfResult> {
    if params.oversample < 1 || params.oversample > 16 {
        return Err(Error::param(
            "oversample",
            format!("must be in 1..=16, got {}", params.oversample),
        ));
    }
    let (ih, iw) = image.dim();
    let roi = match region {
        Some(r) => {
            if r.x.checked_add(r.width).is_none_or(|e| e > iw)
                || r.y.checked_add(r.height).is_none_or(|e| e > ih)
            {
                return Err(Error::param(
                    "region",
                    format!(
                        "{},{},{},{} does not fit the {iw}x{ih} image",
                        r.x, r.y, r.width, r.height
                    ),
                ));
            }
            image.slice(s![r.y..r.y + r.height, r.x..r.x + r.width])
        }
        None => image.view(),
    };
    let (h, w) = roi.dim();
    if h < 16 || w < 16 {
        return Err(Error::shape(
            "edge region",
            "at least 16 x 16 pixels",
            &[h, w],
        ));
    }
    crate::video::check_finite("edge image", roi)?;
    let roi = roi.mapv(|v| v as f64);
    // 1. Orientation.
    let gx: f64 = roi
        .windows((1, 2))
        .into_iter()
        .map(|v| (v[[0, 1]] - v[[0, 0]]).abs())
        .sum::<f64>()
        / (h * (w - 1)) as f64;
    let gy: f64 = roi
        .windows((2, 1))
        .into_iter()
        .map(|v| (v[[1, 0]] - v[[0, 0]]).abs())
        .sum::<f64>()
        / ((h - 1) * w) as f64;
    let vertical_edge = gx >= gy;
    let a: Array2<f64> = if vertical_edge {
        roi
    } else {
        roi.t().to_owned()
    };
    let (rows, cols) = a.dim();
    let (lo, hi) = a
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, u), &v| {
            (l.min(v), u.max(v))
        });
    let contrast = hi - lo;
    if contrast.is_nan() || contrast <= 1e-3 {
        return Err(Error::Infeasible(
            "no edge found in the region (it is uniform); capture a slanted dark/light edge filling the region".into(),
        ));
    }
    // 2. Per-row edge location.
    let total: f64 = a.rows().into_iter().map(|r| r[cols - 1] - r[0]).sum();
    let polarity = if total >= 0.0 { 1.0 } else { -1.0 };
    let mut locs = Vec::with_capacity(rows);
    let mut deriv = vec![0.0f64; cols - 1];
    for r in a.rows() {
        for (x, d) in deriv.iter_mut().enumerate() {
            *d = polarity * (r[x + 1] - r[x]);
        }
        let c0 = centroid(&deriv, None);
        let c = c0.and_then(|c0| centroid(&deriv, Some(c0)));
        match c {
            Some(c) => locs.push(c + 0.5),
            None => {
                return Err(Error::Infeasible(
                    "a row of the region holds no edge transition; the edge must cross every row (or column) of the region from one side to the other".into(),
                ))
            }
        }
    }
    // 3. Line fit x = a0 + a1 y.
    let ys: Vec<f64> = (0..rows).map(|y| y as f64).collect();
    let (a0, a1) = line_fit(&ys, &locs);
    let angle = a1.atan().to_degrees();
    if angle.abs() < params.min_angle_deg {
        return Err(Error::Infeasible(format!(
            "the edge is only {:.2} degrees from the pixel {}; the slanted-edge method needs a tilted edge: rotate the target by 2 to 10 degrees (5 is typical) and capture again",
            angle.abs(),
            if vertical_edge { "columns" } else { "rows" }
        )));
    }
    if angle.abs() > params.max_angle_deg {
        return Err(Error::Infeasible(format!(
            "the edge is {:.1} degrees from the pixel axes; the slanted-edge method needs 1 to {} degrees (rotate the target to about 5 degrees from vertical or horizontal)",
            angle.abs(),
            params.max_angle_deg
        )));
    }
    let edge_min = (0..rows)
        .map(|y| a0 + a1 * y as f64)
        .fold(f64::INFINITY, f64::min);
    let edge_max = (0..rows)
        .map(|y| a0 + a1 * y as f64)
        .fold(f64::NEG_INFINITY, f64::max);
    let margin = edge_min.min(cols as f64 - 1.0 - edge_max);
    if margin < 4.0 {
        return Err(Error::Infeasible(format!(
            "the edge comes within {margin:.1} pixels of the region's side; choose a region with the edge near its middle and at least 4 pixels of flat field on both sides"
        )));
    }
    // 4. Projection and binning.
    let cos = a1.atan().cos();
    let os = params.oversample as f64;
    let half = (margin * cos * os).floor() as isize; // bins each side
    let nb = (2 * half) as usize;
    let mut sum = vec![0.0f64; nb];
    let mut cnt = vec![0usize; nb];
    for ((y, x), &v) in a.indexed_iter() {
        let d = (x as f64 - (a0 + a1 * y as f64)) * cos;
        let b = (d * os).floor() as isize + half;
        if b >= 0 && (b as usize) < nb {
            sum[b as usize] += v;
            cnt[b as usize] += 1;
        }
    }
    let empty = cnt.iter().filter(|&&c| c == 0).count();
    if empty * 10 > nb || cnt[0] == 0 && cnt[nb - 1] == 0 {
        return Err(Error::Infeasible(format!(
            "{empty} of {nb} edge-spread bins are empty: the edge is not slanted enough for this region height; tilt the edge more (2 to 10 degrees) or use a taller region"
        )));
    }
    let mut esf: Vec<f64> = sum
        .iter()
        .zip(&cnt)
        .map(|(s, &c)| if c > 0 { s / c as f64 } else { f64::NAN })
        .collect();
    fill_gaps(&mut esf);
    // 5. LSF with a Hamming window centred on its centroid.
    let mut lsf: Vec<f64> = esf.windows(2).map(|p| polarity * (p[1] - p[0])).collect();
    let n = lsf.len();
    if params.window {
        let c = centroid(&lsf, None).unwrap_or((n as f64 - 1.0) / 2.0);
        let halfw = c.max(n as f64 - 1.0 - c).max(1.0);
        for (i, v) in lsf.iter_mut().enumerate() {
            let t = (i as f64 - c) / halfw; // in [-1, 1]
            *v *= 0.54 + 0.46 * (std::f64::consts::PI * t).cos();
        }
    }
    // 6. DFT magnitude up to 1 cycle per pixel.
    let dc: f64 = lsf.iter().sum();
    if dc.is_nan() || dc.abs() <= 1e-12 {
        return Err(Error::Infeasible(
            "the edge has no contrast after projection; capture a sharper, higher-contrast edge"
                .into(),
        ));
    }
    let df = os / n as f64; // cycles per pixel per DFT bin
    let kmax = ((1.0 / df).floor() as usize).min(n / 2);
    let mut frequency = Vec::with_capacity(kmax + 1);
    let mut mtf = Vec::with_capacity(kmax + 1);
    for k in 0..=kmax {
        let (mut re, mut im) = (0.0f64, 0.0f64);
        let wk = -2.0 * std::f64::consts::PI * k as f64 / n as f64;
        for (i, &v) in lsf.iter().enumerate() {
            let (s, c) = (wk * i as f64).sin_cos();
            re += v * c;
            im += v * s;
        }
        let f = k as f64 * df;
        let mut m = re.hypot(im) / dc.abs();
        let corr = sinc(f / os);
        if params.derivative_correction && corr > 0.1 {
            m /= corr;
        }
        if params.bin_correction && corr > 0.1 {
            m /= corr;
        }
        frequency.push(f);
        mtf.push(m);
    }
    let mtf50 = crossing(&frequency, &mtf, 0.5);
    let mtf_nyquist = interp(&frequency, &mtf, 0.5);
    Ok(MtfResult {
        frequency,
        mtf,
        mtf50,
        mtf_nyquist,
        edge_angle_deg: angle,
        vertical_edge,
        esf,
    })
}

fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-12 {
        1.0
    } else {
        (std::f64::consts::PI * x).sin() / (std::f64::consts::PI * x)
    }
}

/// Centroid of `v` (index units); with `around`, under a Hamming window of the array's length centred there.
fn centroid(v: &[f64], around: Option<f64>) -> Option<f64> {
    let n = v.len() as f64;
    let (mut s, mut sw) = (0.0, 0.0);
    for (i, &d) in v.iter().enumerate() {
        let w = match around {
            Some(c) => {
                let t = ((i as f64 - c) / n).clamp(-0.5, 0.5);
                0.54 + 0.46 * (2.0 * std::f64::consts::PI * t).cos()
            }
            None => 1.0,
        };
        s += w * d * i as f64;
        sw += w * d;
    }
    if sw.abs() < 1e-9 {
        None
    } else {
        let c = s / sw;
        (c.is_finite() && c >= -1.0 && c <= n).then_some(c)
    }
}

fn line_fit(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (my - slope * mx, slope)
}

fn fill_gaps(v: &mut [f64]) {
    let n = v.len();
    let known: Vec<usize> = (0..n).filter(|&i| v[i].is_finite()).collect();
    if known.is_empty() {
        return;
    }
    for i in 0..n {
        if v[i].is_finite() {
            continue;
        }
        let next = known.iter().position(|&k| k > i);
        v[i] = match next {
            Some(0) => v[known[0]],
            Some(p) => {
                let (a, b) = (known[p - 1], known[p]);
                v[a] + (v[b] - v[a]) * (i - a) as f64 / (b - a) as f64
            }
            None => v[*known.last().unwrap_or(&0)],
        };
    }
}

fn crossing(f: &[f64], m: &[f64], level: f64) -> Option<f64> {
    for i in 1..f.len() {
        if m[i - 1] >= level && m[i] < level {
            let t = (m[i - 1] - level) / (m[i - 1] - m[i]);
            return Some(f[i - 1] + t * (f[i] - f[i - 1]));
        }
    }
    None
}

fn interp(f: &[f64], m: &[f64], at: f64) -> f64 {
    for i in 1..f.len() {
        if f[i] >= at {
            let t = (at - f[i - 1]) / (f[i] - f[i - 1]);
            return m[i - 1] + t * (m[i] - m[i - 1]);
        }
    }
    *m.last().unwrap_or(&f64::NAN)
}

/// Draws an MTF curve as an RGB image `(height, width, 3)` without text: white background, a light grey
/// grid every 0.1 in both axes (frequency 0 to 1 cycle per pixel, MTF 0 to 1.1), a black frame, a dashed
/// red line at Nyquist (0.5 cycles per pixel), a dashed grey line at MTF 0.5, and the curve in blue. The
/// axes' ranges are fixed, so plots compare by eye.
///
/// ```
/// use codedcam::prototype::{mtf_plot, MtfResult};
/// let r = MtfResult { frequency: vec![0.0, 0.5, 1.0], mtf: vec![1.0, 0.5, 0.1], mtf50: Some(0.5),
///     mtf_nyquist: 0.5, edge_angle_deg: 5.0, vertical_edge: true, esf: vec![] };
/// let img = mtf_plot(&r, 320, 240).unwrap();
/// assert_eq!(img.dim(), (240, 320, 3));
/// assert!(mtf_plot(&r, 10, 10).is_err());
/// ```
pub fn mtf_plot(result: &MtfResult, width: usize, height: usize) -> Result<Array3<u8>> {
    if width < 64 || height < 48 || width > 8192 || height > 8192 {
        return Err(Error::param(
            "plot-size",
            format!("must be between 64x48 and 8192x8192, got {width}x{height}"),
        ));
    }
    let mut img = Array3::<u8>::from_elem((height, width, 3), 255);
    let (l, r, t, b) = (8usize, width - 8, 8usize, height - 8);
    let px = |f: f64| l as f64 + f.clamp(0.0, 1.0) * (r - l) as f64;
    let py = |m: f64| b as f64 - (m.clamp(0.0, 1.1) / 1.1) * (b - t) as f64;
    let put = |img: &mut Array3<u8>, x: f64, y: f64, c: [u8; 3]| {
        let (xi, yi) = (x.round() as isize, y.round() as isize);
        if xi >= 0 && yi >= 0 && (xi as usize) < width && (yi as usize) < height {
            for (k, v) in c.iter().enumerate() {
                img[[yi as usize, xi as usize, k]] = *v;
            }
        }
    };
    let grey = [220, 220, 220];
    for k in 0..=10 {
        let x = px(k as f64 / 10.0);
        for y in t..=b {
            put(&mut img, x, y as f64, grey);
        }
        let y = py(k as f64 / 10.0);
        for x in l..=r {
            put(&mut img, x as f64, y, grey);
        }
    }
    for y in t..=b {
        if (y / 4) % 2 == 0 {
            put(&mut img, px(0.5), y as f64, [220, 40, 40]);
        }
    }
    for x in l..=r {
        if (x / 4) % 2 == 0 {
            put(&mut img, x as f64, py(0.5), [120, 120, 120]);
        }
    }
    for x in l..=r {
        put(&mut img, x as f64, t as f64, [0, 0, 0]);
        put(&mut img, x as f64, b as f64, [0, 0, 0]);
    }
    for y in t..=b {
        put(&mut img, l as f64, y as f64, [0, 0, 0]);
        put(&mut img, r as f64, y as f64, [0, 0, 0]);
    }
    let pts: Vec<(f64, f64)> = result
        .frequency
        .iter()
        .zip(&result.mtf)
        .filter(|(f, m)| f.is_finite() && m.is_finite() && **f <= 1.0)
        .map(|(&f, &m)| (px(f), py(m)))
        .collect();
    for seg in pts.windows(2) {
        let ((x0, y0), (x1, y1)) = (seg[0], seg[1]);
        let steps = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for s in 0..=steps {
            let u = s as f64 / steps as f64;
            let (x, y) = (x0 + u * (x1 - x0), y0 + u * (y1 - y0));
            for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                put(&mut img, x + dx - 0.5, y + dy - 0.5, [20, 60, 200]);
            }
        }
    }
    Ok(img)
}
