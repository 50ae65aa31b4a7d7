//! Patterns for a spatial light modulator (LCoS or DMD) that emulates the per-pixel shutter.
//!
//! A prototype (paper, Section 7) shows sub-frame `t` of the mask on the modulator for one modulator period;
//! the camera integrates `T` consecutive periods in one exposure. This module turns a mask `(T, H, W)` into
//! the modulator's frames (placed at an offset inside the modulator's resolution, optionally inverted),
//! packs binary frames into 24-plane RGB images for DMD controllers, and describes the sequence in a
//! [`PatternManifest`]. It works on arrays only; writing the images is the front end's job.
//!
//! **Bit-plane convention.** Plane `p` (the `p`-th sub-frame, from 0) goes to image `p / 24`; inside it,
//! plane `q = p mod 24` is bit `q mod 8` (least significant first) of channel `q / 8` in the order red,
//! green, blue. Planes past `T` in the last image are 0 and are not triggered.
//!
//! ```
//! use codedcam::prototype::{modulator_frames, pack_bitplanes, unpack_bitplanes, Placement};
//! let mask = ndarray::Array3::<u8>::from_shape_fn((18, 4, 4), |(t, y, x)| ((t + y + x) % 3 == 0) as u8);
//! let frames = modulator_frames(&mask, &Placement { resolution: Some((8, 6)), offset: (2, 1), invert: false }).unwrap();
//! let planes = pack_bitplanes(frames.view()).unwrap();
//! assert_eq!(unpack_bitplanes(planes.view(), 18).unwrap(), frames);
//! ```

use crate::video::BinaryMask;
use crate::{Error, Result};
use ndarray::{s, Array3, Array4, ArrayView3, ArrayView4};

/// Modulator timing: the sub-frame rate and the camera exposure.
///
/// ```
/// use codedcam::prototype::ModulatorTiming;
/// let t = ModulatorTiming { rate_hz: 1000.0, exposure_ms: 18.0 };
/// assert_eq!(t.subframes().unwrap(), 18);
/// assert_eq!(t.subframe_period_ms(), 1.0);
/// assert!(ModulatorTiming { rate_hz: 1000.0, exposure_ms: 18.5 }.subframes().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModulatorTiming {
    /// Sub-frame rate of the modulator, Hz.
    pub rate_hz: f64,
    /// Camera exposure, milliseconds.
    pub exposure_ms: f64,
}

impl ModulatorTiming {
    /// The sub-frame period, milliseconds.
    ///
    /// ```
    /// assert_eq!(codedcam::prototype::ModulatorTiming { rate_hz: 500.0, exposure_ms: 10.0 }.subframe_period_ms(), 2.0);
    /// ```
    pub fn subframe_period_ms(&self) -> f64 {
        1000.0 / self.rate_hz
    }

    /// The number of sub-frames in one exposure; an error unless the exposure is a whole number of periods
    /// (within 10⁻⁶ of a period) and both values are finite and positive.
    ///
    /// ```
    /// use codedcam::prototype::ModulatorTiming;
    /// assert_eq!(ModulatorTiming { rate_hz: 2000.0, exposure_ms: 4.5 }.subframes().unwrap(), 9);
    /// assert!(ModulatorTiming { rate_hz: 0.0, exposure_ms: 4.5 }.subframes().is_err());
    /// ```
    pub fn subframes(&self) -> Result<usize> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(Error::param(
                "rate",
                format!(
                    "the modulator rate must be a positive number of Hz, got {}",
                    self.rate_hz
                ),
            ));
        }
        if !(self.exposure_ms.is_finite() && self.exposure_ms > 0.0) {
            return Err(Error::param(
                "exposure",
                format!(
                    "the exposure must be a positive number of ms, got {}",
                    self.exposure_ms
                ),
            ));
        }
        let n = self.exposure_ms / self.subframe_period_ms();
        let r = n.round();
        if r < 1.0 || (n - r).abs() > 1e-6 {
            return Err(Error::param(
                "exposure",
                format!(
                    "an exposure of {} ms is {n:.4} periods of the {} Hz modulator ({} ms each); it must be a whole number of periods",
                    self.exposure_ms,
                    self.rate_hz,
                    self.subframe_period_ms()
                ),
            ));
        }
        Ok(r as usize)
    }

    /// Checks that a mask of `frames` sub-frames is what this timing shows: `T × period = exposure`.
    ///
    /// ```
    /// use codedcam::prototype::ModulatorTiming;
    /// let t = ModulatorTiming { rate_hz: 1000.0, exposure_ms: 18.0 };
    /// assert!(t.check_frames(18).is_ok());
    /// assert!(t.check_frames(9).unwrap_err().to_string().contains("18"));
    /// ```
    pub fn check_frames(&self, frames: usize) -> Result<()> {
        let n = self.subframes()?;
        if n != frames {
            return Err(Error::param(
                "exposure",
                format!(
                    "the mask has T = {frames} sub-frames, but {} ms at {} Hz shows {n} (T × period must equal the exposure: use --exposure {} or a mask of {n} frames)",
                    self.exposure_ms,
                    self.rate_hz,
                    frames as f64 * self.subframe_period_ms()
                ),
            ));
        }
        Ok(())
    }
}

/// Where the mask sits on the modulator.
///
/// ```
/// let p = codedcam::prototype::Placement::default();
/// assert_eq!(p.offset, (0, 0));
/// assert!(!p.invert);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Placement {
    /// Modulator resolution `(width, height)`; `None` means the mask's own size.
    pub resolution: Option<(usize, usize)>,
    /// Position `(x, y)` of the mask's top-left pixel on the modulator.
    pub offset: (usize, usize),
    /// Invert every modulator pixel, for modulators whose "on" state sends light away from the camera.
    /// Pixels outside the mask are closed (0 before inversion, so 1 after).
    pub invert: bool,
}

impl Placement {
    fn resolve(&self, height: usize, width: usize) -> Result<(usize, usize)> {
        let (mw, mh) = self.resolution.unwrap_or((width, height));
        let (ox, oy) = self.offset;
        if ox.checked_add(width).is_none_or(|e| e > mw)
            || oy.checked_add(height).is_none_or(|e| e > mh)
        {
            return Err(Error::param(
                "offset",
                format!(
                    "a {width}x{height} mask at offset {ox},{oy} does not fit the {mw}x{mh} modulator"
                ),
            ));
        }
        Ok((mh, mw))
    }
}

/// The modulator frames `(T, H_mod, W_mod)`, values in `{0, 1}` (1 = the pixel sends light to the camera,
/// before inversion): the mask placed at the offset, everything else 0, then inverted if asked.
///
/// ```
/// use codedcam::prototype::{modulator_frames, Placement};
/// let mask = ndarray::Array3::<u8>::ones((2, 2, 2));
/// let p = Placement { resolution: Some((4, 3)), offset: (1, 1), invert: false };
/// let f = modulator_frames(&mask, &p).unwrap();
/// assert_eq!(f.dim(), (2, 3, 4));
/// assert_eq!(f[[0, 1, 1]], 1);
/// assert_eq!(f[[0, 0, 0]], 0);
/// ```
pub fn modulator_frames(mask: &BinaryMask, placement: &Placement) -> Result<Array3<u8>> {
    let (t, h, w) = mask.dim();
    if t == 0 || h == 0 || w == 0 {
        return Err(Error::shape(
            "mask",
            "a non-empty (T, H, W) array",
            mask.shape(),
        ));
    }
    if let Some((idx, v)) = mask.indexed_iter().find(|&(_, &v)| v > 1) {
        return Err(Error::param(
            "mask",
            format!("a modulator mask must be binary (0 or 1); found {v} at (t, y, x) = {idx:?}"),
        ));
    }
    let (mh, mw) = placement.resolve(h, w)?;
    if t.saturating_mul(mh).saturating_mul(mw) > 1 << 31 {
        return Err(Error::param(
            "resolution",
            format!("{t} frames of {mw}x{mh} would exceed 2^31 modulator pixels"),
        ));
    }
    let (ox, oy) = placement.offset;
    let mut out = Array3::<u8>::zeros((t, mh, mw));
    out.slice_mut(s![.., oy..oy + h, ox..ox + w]).assign(mask);
    if placement.invert {
        out.mapv_inplace(|v| 1 - v);
    }
    Ok(out)
}

/// Inverse of [`modulator_frames`]: reads a `height × width` mask back out of modulator frames. Frames
/// may hold `{0, 1}` or `{0, 255}` (any value ≥ 128 or equal to 1 counts as on).
///
/// ```
/// use codedcam::prototype::{extract_mask, modulator_frames, Placement};
/// let mut mask = ndarray::Array3::<u8>::zeros((3, 2, 5));
/// mask[[1, 1, 4]] = 1;
/// let p = Placement { resolution: Some((8, 8)), offset: (2, 3), invert: true };
/// let f = modulator_frames(&mask, &p).unwrap();
/// assert_eq!(extract_mask(f.view(), &p, 2, 5).unwrap(), mask);
/// ```
pub fn extract_mask(
    frames: ArrayView3<'_, u8>,
    placement: &Placement,
    height: usize,
    width: usize,
) -> Result<BinaryMask> {
    let (_, fh, fw) = frames.dim();
    let (mh, mw) = placement.resolve(height, width)?;
    if (fh, fw) != (mh, mw) {
        return Err(Error::shape("modulator frames", &[mh, mw], &[fh, fw]));
    }
    let (ox, oy) = placement.offset;
    let inv = placement.invert;
    Ok(frames
        .slice(s![.., oy..oy + height, ox..ox + width])
        .mapv(|v| u8::from((v == 1 || v >= 128) != inv)))
}

/// Packs binary frames `(T, H, W)` into `ceil(T / 24)` RGB images `(N, H, W, 3)`, 24 planes per image (see
/// the module's bit-plane convention). Values must be 0 or 1.
///
/// ```
/// use codedcam::prototype::{pack_bitplanes, unpack_bitplanes};
/// let mut f = ndarray::Array3::<u8>::zeros((26, 1, 1));
/// f[[0, 0, 0]] = 1; // red bit 0
/// f[[9, 0, 0]] = 1; // green bit 1
/// f[[25, 0, 0]] = 1; // second image, red bit 1
/// let img = pack_bitplanes(f.view()).unwrap();
/// assert_eq!(img.dim(), (2, 1, 1, 3));
/// assert_eq!((img[[0, 0, 0, 0]], img[[0, 0, 0, 1]], img[[1, 0, 0, 0]]), (1, 2, 2));
/// assert_eq!(unpack_bitplanes(img.view(), 26).unwrap(), f);
/// ```
pub fn pack_bitplanes(frames: ArrayView3<'_, u8>) -> Result<Array4<u8>> {
    let (t, h, w) = frames.dim();
    if t == 0 {
        return Err(Error::shape("frames", "at least one frame", frames.shape()));
    }
    if let Some((idx, v)) = frames.indexed_iter().find(|&(_, &v)| v > 1) {
        return Err(Error::param(
            "mask",
            format!("bit planes must be binary (0 or 1); found {v} at (t, y, x) = {idx:?}"),
        ));
    }
    let n = t.div_ceil(24);
    let mut out = Array4::<u8>::zeros((n, h, w, 3));
    for (p, frame) in frames.outer_iter().enumerate() {
        let (img, q) = (p / 24, p % 24);
        let (ch, bit) = (q / 8, q % 8);
        let mut dst = out.slice_mut(s![img, .., .., ch]);
        dst.zip_mut_with(&frame, |d, &v| *d |= v << bit);
    }
    Ok(out)
}

/// Unpacks the first `frames` bit planes of RGB images `(N, H, W, 3)` (the inverse of [`pack_bitplanes`]).
///
/// ```
/// let img = ndarray::Array4::<u8>::from_elem((1, 2, 2, 3), 255);
/// let f = codedcam::prototype::unpack_bitplanes(img.view(), 24).unwrap();
/// assert!(f.iter().all(|&v| v == 1));
/// assert!(codedcam::prototype::unpack_bitplanes(img.view(), 25).is_err());
/// ```
pub fn unpack_bitplanes(images: ArrayView4<'_, u8>, frames: usize) -> Result<Array3<u8>> {
    let (n, h, w, c) = images.dim();
    if c != 3 {
        return Err(Error::shape(
            "bit-plane images",
            "(N, H, W, 3) RGB",
            images.shape(),
        ));
    }
    if frames == 0 || frames > 24 * n {
        return Err(Error::param(
            "frames",
            format!(
                "{n} RGB images hold 1 to {} bit planes, asked for {frames}",
                24 * n
            ),
        ));
    }
    let mut out = Array3::<u8>::zeros((frames, h, w));
    for (p, mut frame) in out.outer_iter_mut().enumerate() {
        let (img, q) = (p / 24, p % 24);
        let (ch, bit) = (q / 8, q % 8);
        frame.zip_mut_with(&images.slice(s![img, .., .., ch]), |d, &v| {
            *d = (v >> bit) & 1
        });
    }
    Ok(out)
}

/// How the frames are stored.
///
/// ```
/// assert_eq!("bitplanes".parse::<codedcam::prototype::PatternFormat>().unwrap(), codedcam::prototype::PatternFormat::Bitplanes);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PatternFormat {
    /// One binary 8-bit grey image per sub-frame (0 or 255).
    Png,
    /// 24 binary planes per 8-bit RGB image (DMD controllers).
    Bitplanes,
}

impl std::str::FromStr for PatternFormat {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "png" => Ok(PatternFormat::Png),
            "bitplanes" => Ok(PatternFormat::Bitplanes),
            other => Err(Error::param(
                "format",
                format!("expected png or bitplanes, got {other:?}"),
            )),
        }
    }
}

/// One trigger of the sequence: sub-frame `subframe` is shown from `start_ms` (relative to the exposure
/// start) for one period, read from `file` (and from `channel`/`bit` of it for bit planes).
///
/// ```
/// let t = codedcam::prototype::Trigger { subframe: 0, start_ms: 0.0, file: "a.png".into(), channel: None, bit: None };
/// assert_eq!(t.subframe, 0);
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Trigger {
    /// The sub-frame index `t` of the mask.
    pub subframe: usize,
    /// Start time within the exposure, ms.
    pub start_ms: f64,
    /// The image file holding it.
    pub file: String,
    /// For bit planes: the channel, `"r"`, `"g"` or `"b"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// For bit planes: the bit within the channel (0 = least significant).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bit: Option<u8>,
}

/// The description of an exported pattern sequence.
///
/// ```
/// use codedcam::prototype::{PatternManifest, ModulatorTiming, Placement, PatternFormat};
/// let timing = ModulatorTiming { rate_hz: 1000.0, exposure_ms: 3.0 };
/// let m = PatternManifest::new(timing, Placement::default(), (3, 4, 5), PatternFormat::Png).unwrap();
/// assert_eq!(m.subframes_per_exposure, 3);
/// assert_eq!(m.files, vec!["subframe_000.png", "subframe_001.png", "subframe_002.png"]);
/// assert_eq!(m.triggers[2].start_ms, 2.0);
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PatternManifest {
    /// Modulator sub-frame rate, Hz.
    pub rate_hz: f64,
    /// Sub-frame period, ms.
    pub subframe_period_ms: f64,
    /// Camera exposure, ms.
    pub exposure_ms: f64,
    /// Sub-frames per camera exposure, `T`.
    pub subframes_per_exposure: usize,
    /// Mask size `(width, height)`.
    pub mask_size: (usize, usize),
    /// Modulator resolution `(width, height)`.
    pub resolution: (usize, usize),
    /// Offset `(x, y)` of the mask on the modulator.
    pub offset: (usize, usize),
    /// Whether the frames are inverted.
    pub invert: bool,
    /// Storage format.
    pub format: PatternFormat,
    /// The image files, in order.
    pub files: Vec<String>,
    /// The trigger order: one entry per sub-frame, in display order.
    pub triggers: Vec<Trigger>,
}

impl PatternManifest {
    /// The manifest for a mask of shape `(T, H, W)`; checks the timing against `T` and the placement. File
    /// names are `subframe_NNN.png` (one per sub-frame) or `bitplanes_NNN.png` (one per 24 sub-frames).
    ///
    /// ```
    /// use codedcam::prototype::{PatternManifest, ModulatorTiming, Placement, PatternFormat};
    /// let timing = ModulatorTiming { rate_hz: 1000.0, exposure_ms: 18.0 };
    /// let m = PatternManifest::new(timing, Placement::default(), (18, 4, 4), PatternFormat::Bitplanes).unwrap();
    /// assert_eq!(m.files.len(), 1);
    /// assert_eq!(m.triggers[9].channel.as_deref(), Some("g"));
    /// assert!(PatternManifest::new(timing, Placement::default(), (9, 4, 4), PatternFormat::Png).is_err());
    /// ```
    pub fn new(
        timing: ModulatorTiming,
        placement: Placement,
        mask_dim: (usize, usize, usize),
        format: PatternFormat,
    ) -> Result<Self> {
        let (t, h, w) = mask_dim;
        timing.check_frames(t)?;
        let (mh, mw) = placement.resolve(h, w)?;
        let period = timing.subframe_period_ms();
        let files: Vec<String> = match format {
            PatternFormat::Png => (0..t).map(|k| format!("subframe_{k:03}.png")).collect(),
            PatternFormat::Bitplanes => (0..t.div_ceil(24))
                .map(|k| format!("bitplanes_{k:03}.png"))
                .collect(),
        };
        let triggers = (0..t)
            .map(|k| match format {
                PatternFormat::Png => Trigger {
                    subframe: k,
                    start_ms: k as f64 * period,
                    file: files[k].clone(),
                    channel: None,
                    bit: None,
                },
                PatternFormat::Bitplanes => Trigger {
                    subframe: k,
                    start_ms: k as f64 * period,
                    file: files[k / 24].clone(),
                    channel: Some(["r", "g", "b"][(k % 24) / 8].to_string()),
                    bit: Some((k % 8) as u8),
                },
            })
            .collect();
        Ok(PatternManifest {
            rate_hz: timing.rate_hz,
            subframe_period_ms: period,
            exposure_ms: timing.exposure_ms,
            subframes_per_exposure: t,
            mask_size: (w, h),
            resolution: (mw, mh),
            offset: placement.offset,
            invert: placement.invert,
            format,
            files,
            triggers,
        })
    }

    /// Checks a manifest read from a file (a `manifest.json` another program wrote, or a hostile one): at least
    /// one sub-frame; the file list that the format implies (one PNG per sub-frame, or one per 24 sub-frames for
    /// bit planes) with plain file names (no folder, no `..`), so that reading the patterns cannot leave the
    /// manifest's folder; a non-empty modulator that holds the mask at its offset.
    ///
    /// ```
    /// use codedcam::prototype::{PatternManifest, ModulatorTiming, Placement, PatternFormat};
    /// let timing = ModulatorTiming { rate_hz: 1000.0, exposure_ms: 3.0 };
    /// let mut m = PatternManifest::new(timing, Placement::default(), (3, 4, 5), PatternFormat::Png).unwrap();
    /// assert!(m.check().is_ok());
    /// m.files[1] = "../../etc/passwd".into();
    /// assert!(m.check().unwrap_err().to_string().contains("plain file name"));
    /// ```
    pub fn check(&self) -> Result<()> {
        let t = self.subframes_per_exposure;
        if t == 0 {
            return Err(Error::param(
                "subframes_per_exposure",
                "the manifest has no sub-frames (expected at least 1)",
            ));
        }
        let files = match self.format {
            PatternFormat::Png => t,
            PatternFormat::Bitplanes => t.div_ceil(24),
        };
        if self.files.len() != files {
            return Err(Error::param(
                "files",
                format!(
                    "{t} sub-frames as {:?} need {files} image files, the manifest lists {}",
                    self.format,
                    self.files.len()
                ),
            ));
        }
        for f in &self.files {
            let plain = !f.is_empty()
                && f != "."
                && f != ".."
                && !f.contains(['/', '\\', '\0'])
                && !f.contains(':');
            if !plain {
                return Err(Error::param(
                    "files",
                    format!(
                        "{f:?} is not a plain file name (the pattern images must lie in the manifest's folder)"
                    ),
                ));
            }
        }
        let (w, h) = self.mask_size;
        let (mw, mh) = self.resolution;
        if w == 0 || h == 0 || mw == 0 || mh == 0 {
            return Err(Error::param(
                "resolution",
                format!("an empty mask ({w}x{h}) or modulator ({mw}x{mh})"),
            ));
        }
        Placement {
            resolution: Some(self.resolution),
            offset: self.offset,
            invert: self.invert,
        }
        .resolve(h, w)
        .map(|_| ())
    }
}
