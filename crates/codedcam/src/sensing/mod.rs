//! The forward model of a coded-exposure sensor (the paper's Eq. 1) and the sensor's imperfections.
//!
//! * [`CodedExposure`]: the linear operator `I = Σ_t S_t ⊙ E_t`, its adjoint and the diagonal of `A·Aᵀ`;
//! * [`noise`]: photon (Poisson) and read (Gaussian) noise, with explicit units and seeds;
//! * [`adc`]: quantisation to a bit depth with saturation at full scale.

pub mod adc;
pub mod noise;
mod operator;

pub use adc::Adc;
pub use noise::{NoiseModel, NoiseUnit};
pub use operator::CodedExposure;

use crate::video::{check_finite, CodedImage};
use crate::Result;
use ndarray::ArrayView3;

/// A simulated sensor: the coded-exposure optics, then noise, then (optionally) the ADC.
///
/// The sensor's full scale is the reading of a white scene at the most-exposed pixel (see [`noise`]).
///
/// ```
/// use codedcam::sensing::{CodedExposure, Sensor};
/// let op = CodedExposure::from_binary(&ndarray::Array3::<u8>::ones((4, 2, 2))).unwrap();
/// let video = ndarray::Array3::<f32>::from_elem((4, 2, 2), 0.25);
/// let cap = Sensor::default().capture(&op, video.view()).unwrap();
/// assert_eq!(cap.coded[[0, 0]], 1.0);
/// assert_eq!(cap.full_scale, 4.0);
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sensor {
    /// Photon and read noise.
    pub noise: NoiseModel,
    /// ADC bit depth; `None` keeps the analogue value.
    pub bits: Option<u32>,
}

/// The result of [`Sensor::capture`].
///
/// ```
/// let c = codedcam::sensing::Capture { coded: ndarray::Array2::zeros((1, 1)), full_scale: 1.0, saturated: 0 };
/// assert_eq!(c.saturated, 0);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Capture {
    /// The coded image, in sum-of-sub-frames units.
    pub coded: CodedImage,
    /// The full scale used for noise and ADC, in the same units.
    pub full_scale: f64,
    /// Pixels the ADC clipped (above full scale or below zero).
    pub saturated: usize,
}

impl Sensor {
    /// The sensor of a simulation whose mask was drawn with `seed`: read noise `read_sigma` in `read_unit`,
    /// photon noise with `photons` electrons at full scale (`None`: none), an ADC of `bits` bits (`None`:
    /// analogue), and the noise seeded with [`noise_seed`]`(seed)`. The command line's `simulate` and the
    /// Python package build their sensor this way.
    ///
    /// ```
    /// use codedcam::sensing::{NoiseUnit, Sensor};
    /// let s = Sensor::simulated(2.0, NoiseUnit::Grey8, Some(1e4), Some(10), 1);
    /// assert_eq!((s.noise.seed, s.bits), (codedcam::sensing::noise_seed(1), Some(10)));
    /// ```
    pub fn simulated(
        read_sigma: f64,
        read_unit: NoiseUnit,
        photons: Option<f64>,
        bits: Option<u32>,
        seed: u64,
    ) -> Sensor {
        Sensor {
            noise: NoiseModel {
                read_sigma,
                read_unit,
                photons,
                seed: noise_seed(seed),
            },
            bits,
        }
    }

    /// Full scale of an operator: `max_p Σ_t S_t(p)`.
    ///
    /// ```
    /// let op = codedcam::sensing::CodedExposure::from_binary(&ndarray::Array3::<u8>::ones((3, 1, 1))).unwrap();
    /// assert_eq!(codedcam::sensing::Sensor::full_scale(&op), 3.0);
    /// ```
    pub fn full_scale(op: &CodedExposure) -> f64 {
        let s = op.mask().sum_axis(ndarray::Axis(0));
        let fs = s.iter().cloned().fold(0.0f32, f32::max) as f64;
        if fs > 0.0 {
            fs
        } else {
            1.0
        }
    }

    /// Captures a video `(T, H, W)` in `[0, 1]` through the operator.
    ///
    /// ```
    /// use codedcam::sensing::{CodedExposure, NoiseModel, NoiseUnit, Sensor};
    /// let op = CodedExposure::from_binary(&ndarray::Array3::<u8>::ones((4, 8, 8))).unwrap();
    /// let s = Sensor { noise: NoiseModel { read_sigma: 2.0, read_unit: NoiseUnit::Grey8, photons: None, seed: 1 }, bits: Some(8) };
    /// let cap = s.capture(&op, ndarray::Array3::<f32>::from_elem((4, 8, 8), 0.5).view()).unwrap();
    /// assert!(cap.coded.iter().all(|&v| (0.0..=4.0).contains(&v)));
    /// ```
    pub fn capture(&self, op: &CodedExposure, video: ArrayView3<'_, f32>) -> Result<Capture> {
        check_finite("video", video)?;
        self.noise.validate()?;
        let full_scale = Self::full_scale(op);
        let adc = self.bits.map(|b| Adc::new(b, full_scale)).transpose()?;
        let mut coded = op.apply(video)?;
        self.noise.corrupt_in_place(&mut coded, full_scale)?;
        let saturated = adc.map_or(0, |adc| {
            let r = adc.quantize(&mut coded);
            r.saturated_high + r.saturated_low
        });
        Ok(Capture {
            coded,
            full_scale,
            saturated,
        })
    }
}

/// A shutter mask `(T, H, W)` as a front end receives it: binary (`u8` 0/1, what the shutters make) or
/// real-valued (`f32` in `[0, 1]`, a measured effective mask).
///
/// ```
/// use codedcam::sensing::Mask;
/// let m = Mask::classify(ndarray::Array3::<f32>::ones((2, 3, 3))).unwrap();
/// assert!(matches!(m, Mask::Binary(_)));
/// let r = Mask::classify(ndarray::Array3::<f32>::from_elem((2, 3, 3), 0.5)).unwrap();
/// assert!(matches!(r, Mask::Real(_)) && r.dim() == (2, 3, 3));
/// assert!(Mask::classify(ndarray::Array3::<f32>::from_elem((2, 3, 3), 2.0)).is_err());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub enum Mask {
    /// Values 0/1.
    Binary(crate::video::BinaryMask),
    /// A measured (effective) mask, values in `[0, 1]`.
    Real(ndarray::Array3<f32>),
}

impl Mask {
    /// A mask from `f32` values: binary when every value is exactly 0 or 1, otherwise real-valued, whose
    /// values must be finite and lie in `[0, 1]` (an error names the first one that does not). This is how
    /// the command line reads a mask file.
    ///
    /// ```
    /// let e = codedcam::sensing::Mask::classify(ndarray::Array3::from_elem((1, 1, 2), -1.0)).unwrap_err();
    /// assert!(e.to_string().contains("(t, y, x) = (0, 0, 0)"));
    /// ```
    pub fn classify(values: ndarray::Array3<f32>) -> Result<Mask> {
        if values.is_empty() {
            return Err(crate::Error::shape(
                "mask",
                "a non-empty (T, H, W) array",
                values.shape(),
            ));
        }
        if crate::video::first_where(values.view(), |v| v != 0.0 && v != 1.0).is_none() {
            return Ok(Mask::Binary(values.mapv(|v| v as u8)));
        }
        check_finite("mask", values.view())?;
        if let Some(((t, y, x), v)) =
            crate::video::first_where(values.view(), |v| !(0.0..=1.0).contains(&v))
        {
            return Err(crate::Error::param(
                "mask",
                format!(
                    "mask values must be 0/1 (binary) or lie in [0, 1] (measured); found {v} at (t, y, x) = ({t}, {y}, {x})"
                ),
            ));
        }
        Ok(Mask::Real(values))
    }

    /// `(T, H, W)`.
    ///
    /// ```
    /// let m = codedcam::sensing::Mask::Binary(ndarray::Array3::ones((4, 2, 3)));
    /// assert_eq!(m.dim(), (4, 2, 3));
    /// ```
    pub fn dim(&self) -> (usize, usize, usize) {
        match self {
            Mask::Binary(m) => m.dim(),
            Mask::Real(m) => m.dim(),
        }
    }

    /// The binary mask, if it is one.
    ///
    /// ```
    /// let m = codedcam::sensing::Mask::Real(ndarray::Array3::from_elem((1, 1, 1), 0.5));
    /// assert!(m.binary().is_none());
    /// ```
    pub fn binary(&self) -> Option<&crate::video::BinaryMask> {
        match self {
            Mask::Binary(m) => Some(m),
            Mask::Real(_) => None,
        }
    }

    /// The coded-exposure operator of the mask.
    ///
    /// ```
    /// let m = codedcam::sensing::Mask::Binary(ndarray::Array3::ones((3, 2, 2)));
    /// assert_eq!(m.operator().unwrap().frames(), 3);
    /// ```
    pub fn operator(&self) -> Result<CodedExposure> {
        match self {
            Mask::Binary(m) => CodedExposure::from_binary(m),
            Mask::Real(m) => CodedExposure::new(m.clone()),
        }
    }
}

/// The seed of a simulated sensor's noise for a capture whose mask was drawn with `mask_seed`: a fixed
/// function of it, so that one seed fixes a whole simulation while the noise stays decorrelated from the mask.
/// Every front end (the command line's `simulate`, the Python package) derives the noise seed this way.
///
/// ```
/// assert_ne!(codedcam::sensing::noise_seed(1), 1);
/// assert_eq!(codedcam::sensing::noise_seed(1), codedcam::sensing::noise_seed(1));
/// ```
pub fn noise_seed(mask_seed: u64) -> u64 {
    mask_seed ^ 0x6E01_5E00
}

/// Where a simulation's mask comes from: given, or drawn by a sampling function for the simulation's `T`.
///
/// ```
/// use codedcam::sensing::MaskSource;
/// use codedcam::shutter::ShutterKind;
/// let s = MaskSource::Shutter { kind: ShutterKind::PixelBump, bump: Some(2), patch: None, order: None, seed: 1 };
/// assert!(matches!(s, MaskSource::Shutter { .. }));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub enum MaskSource {
    /// This mask; its `T` is the simulation's.
    Given(Mask),
    /// A mask of this kind (see [`crate::shutter::ShutterSpec`] for `bump`, `patch` and `order`), drawn
    /// with `seed` for `T` sub-frames.
    Shutter {
        /// The sampling function.
        kind: crate::shutter::ShutterKind,
        /// Bump length `L`.
        bump: Option<usize>,
        /// Window size `M` of the coverage rule.
        patch: Option<usize>,
        /// Block side or number of sub-images.
        order: Option<usize>,
        /// Seed of the mask.
        seed: u64,
    },
}

/// A simulated capture: the frames used, the mask and what the sensor read.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    /// The `T` frames of the video that were captured, `(T, H, W)`.
    pub truth: crate::video::Video,
    /// The mask `(T, H, W)`.
    pub mask: Mask,
    /// The coded image and the sensor's full scale.
    pub capture: Capture,
}

/// Simulates the capture of `frames` sub-frames of `video` (values in `[0, 1]`) from frame `start` through
/// `mask` and `sensor`: the command line's `simulate`. `frames` defaults to the given mask's `T`, or to every
/// frame from `start`.
///
/// ```
/// use codedcam::sensing::{simulate, MaskSource, Sensor};
/// use codedcam::shutter::ShutterKind;
/// let video = ndarray::Array3::<f32>::from_elem((12, 8, 8), 0.5);
/// let src = MaskSource::Shutter { kind: ShutterKind::Global, bump: None, patch: None, order: None, seed: 0 };
/// let sim = simulate(video.view(), &src, Some(9), 1, &Sensor::default()).unwrap();
/// assert_eq!((sim.truth.dim(), sim.capture.coded[[0, 0]]), ((9, 8, 8), 4.5));
/// assert!(simulate(video.view(), &src, Some(12), 1, &Sensor::default()).is_err());
/// ```
pub fn simulate(
    video: ArrayView3<'_, f32>,
    mask: &MaskSource,
    frames: Option<usize>,
    start: usize,
    sensor: &Sensor,
) -> Result<Simulation> {
    use crate::Error;
    let (vt, vh, vw) = video.dim();
    let frames = match (frames, mask) {
        (Some(t), MaskSource::Given(m)) if t != m.dim().0 => {
            return Err(Error::param(
                "frames",
                format!("{t} disagrees with the mask's T = {}", m.dim().0),
            ))
        }
        (Some(t), _) => t,
        (None, MaskSource::Given(m)) => m.dim().0,
        (None, MaskSource::Shutter { .. }) => vt.saturating_sub(start),
    };
    if start >= vt {
        return Err(Error::param(
            "start",
            format!(
                "frame {start} is out of range: the video has {vt} frames (0 to {})",
                vt.saturating_sub(1)
            ),
        ));
    }
    if frames == 0 || start.checked_add(frames).is_none_or(|end| end > vt) {
        return Err(Error::param(
            "frames",
            format!("{frames} frames from frame {start}: the video has only {vt} frames"),
        ));
    }
    crate::video::check_unit_range("video", video)?;
    let truth = video
        .slice(ndarray::s![start..start + frames, .., ..])
        .to_owned();
    let mask = match mask {
        MaskSource::Given(m) => {
            if (m.dim().1, m.dim().2) != (vh, vw) {
                return Err(Error::shape(
                    "mask vs video frames",
                    &[frames, vh, vw],
                    &[m.dim().0, m.dim().1, m.dim().2],
                ));
            }
            m.clone()
        }
        &MaskSource::Shutter {
            kind,
            bump,
            patch,
            order,
            seed,
        } => {
            let spec = crate::shutter::ShutterSpec {
                kind,
                frames,
                bump,
                patch,
                order,
            };
            Mask::Binary(spec.generate(vh, vw, seed)?)
        }
    };
    let capture = sensor.capture(&mask.operator()?, truth.view())?;
    Ok(Simulation {
        truth,
        mask,
        capture,
    })
}

/// A simulated long capture: `N` coded images, each of `T` consecutive frames through the same mask.
///
/// ```
/// use codedcam::sensing::{simulate_stack, MaskSource, Sensor};
/// let mask = MaskSource::Given(codedcam::sensing::Mask::Binary(ndarray::Array3::ones((3, 4, 4))));
/// let s = simulate_stack(ndarray::Array3::<f32>::ones((7, 4, 4)).view(), &mask, 3, 0, &Sensor::default()).unwrap();
/// assert_eq!((s.coded.dim(), s.left_out, s.coded[[1, 0, 0]]), ((2, 4, 4), 1, 3.0));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct StackSimulation {
    /// The `N·T` frames of the video that were captured, `(N·T, H, W)`.
    pub truth: crate::video::Video,
    /// The mask `(T, H, W)`, the same for every coded image.
    pub mask: Mask,
    /// The coded images `(N, H, W)`, in sum-of-sub-frames units; image `i` integrates frames
    /// `[start + i·T, start + (i+1)·T)`.
    pub coded: ndarray::Array3<f32>,
    /// The sensor's full scale (the same for every image: one mask).
    pub full_scale: f64,
    /// Pixels the ADC clipped, over all images.
    pub saturated: usize,
    /// Frames at the end of the video that do not fill a coded image and were left out (`< T`).
    pub left_out: usize,
}

/// Simulates a long capture: the frames of `video` from `start` are split into `N = ⌊(len − start) / T⌋`
/// consecutive groups of `T = frames` sub-frames, each captured through the same mask (drawn once, as
/// [`simulate`] draws it, or given) to one coded image; the last `(len − start) mod T` frames, which do not
/// fill a coded image, are left out (counted in [`StackSimulation::left_out`]), as a camera's last,
/// unfinished exposure is.
///
/// Image `i` is [`simulate`] of `T` frames from `start + i·T` with the sensor's noise seed plus `i` (so the
/// images' noise is independent): without noise, exactly `simulate` of those frames alone, and image 0 is
/// always.
///
/// ```
/// use codedcam::sensing::{simulate, simulate_stack, MaskSource, Sensor};
/// use codedcam::shutter::ShutterKind;
/// let video = ndarray::Array3::from_shape_fn((20, 8, 8), |(t, y, x)| ((t + y + x) % 7) as f32 / 7.0);
/// let src = MaskSource::Shutter { kind: ShutterKind::PixelBump, bump: Some(2), patch: Some(4), order: None, seed: 3 };
/// let s = simulate_stack(video.view(), &src, 6, 1, &Sensor::default()).unwrap();
/// assert_eq!((s.coded.dim(), s.truth.dim().0, s.left_out), ((3, 8, 8), 18, 1));
/// let alone = simulate(video.view(), &src, Some(6), 1 + 2 * 6, &Sensor::default()).unwrap();
/// assert_eq!(s.coded.index_axis(ndarray::Axis(0), 2), alone.capture.coded);
/// assert!(simulate_stack(video.view(), &src, 21, 0, &Sensor::default()).is_err());
/// ```
pub fn simulate_stack(
    video: ArrayView3<'_, f32>,
    mask: &MaskSource,
    frames: usize,
    start: usize,
    sensor: &Sensor,
) -> Result<StackSimulation> {
    use crate::Error;
    let (vt, h, w) = video.dim();
    if frames == 0 {
        return Err(Error::param("frames", "must be at least 1, got 0"));
    }
    // The checks of a single capture (start, frames, mask shape), on the first image.
    let first = simulate(video, mask, Some(frames), start, sensor)?;
    let n = (vt - start) / frames;
    let used = video.slice(ndarray::s![start..start + n * frames, .., ..]);
    crate::video::check_unit_range("video", used)?;
    let op = first.mask.operator()?;
    let mut coded = ndarray::Array3::<f32>::zeros((n, h, w));
    coded
        .index_axis_mut(ndarray::Axis(0), 0)
        .assign(&first.capture.coded);
    let mut saturated = first.capture.saturated;
    for i in 1..n {
        let s = Sensor {
            noise: NoiseModel {
                seed: sensor.noise.seed.wrapping_add(i as u64),
                ..sensor.noise.clone()
            },
            bits: sensor.bits,
        };
        let from = start + i * frames;
        let cap = s.capture(&op, video.slice(ndarray::s![from..from + frames, .., ..]))?;
        coded.index_axis_mut(ndarray::Axis(0), i).assign(&cap.coded);
        saturated += cap.saturated;
    }
    Ok(StackSimulation {
        truth: used.to_owned(),
        mask: first.mask,
        coded,
        full_scale: first.capture.full_scale,
        saturated,
        left_out: vt - start - n * frames,
    })
}
