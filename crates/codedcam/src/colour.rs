//! Colour capture through a Bayer colour filter array (CFA), and colour reconstruction.
//!
//! A colour sensor with a pixel-wise shutter records one mosaicked plane: each pixel sees one colour
//! channel, chosen by the 2 × 2 Bayer pattern ([`Bayer`]), and integrates it over its open sub-frames. The
//! forward model of a colour video `E (T, H, W, 3)` is therefore
//!
//! ```text
//! I = Σ_t S_t ⊙ C(E_t),      C(E)(y, x) = E(y, x, c(y, x))      (c: the channel of the pattern at (y, x))
//! ```
//!
//! [`mosaic`] is the CFA operator `C` on a whole video (linear, with adjoint [`mosaic_adjoint`]); the
//! shutter then acts on the mosaicked video exactly as on a grey one ([`crate::sensing`]).
//!
//! Reconstruction ([`reconstruct`]) takes one of two routes, then demosaicks every recovered frame:
//!
//! * [`ColourMethod::Planes`]: each of the four Bayer sub-lattices is a half-resolution coded image with its
//!   own sub-mask; each is reconstructed alone with the chosen solver, and the four half-resolution videos
//!   are interleaved back into the mosaicked video;
//! * [`ColourMethod::Mosaic`]: the solver runs once on the whole full-resolution mosaicked plane with the
//!   full mask (for OMP the patch dictionary sees CFA-mosaicked patches), recovering the mosaicked video;
//! * [`ColourMethod::Joint`]: the planes route, demosaicked, then refined on the full-resolution colour video
//!   by GAP with a luminance–chrominance TV prior through the whole forward model ([`joint`]), which lends
//!   each channel the detail the others recovered.
//!
//! Demosaicking ([`demosaic`]): bilinear interpolation, or the gradient-corrected linear interpolation of
//! Malvar, He and Cutler ("High-quality linear interpolation for demosaicing of Bayer-patterned color
//! images", ICASSP 2004), 5 × 5 filters. Borders are handled by mirror reflection without repeating the edge
//! pixel, which keeps the Bayer phase, so both methods are exact on constant-colour images everywhere and on
//! linear ramps away from a 2-pixel border.
//!
//! ```
//! use codedcam::colour::{demosaic, mosaic, Bayer, Demosaic};
//! let video = ndarray::Array4::<f32>::from_elem((2, 4, 6, 3), 0.5);
//! let m = mosaic(Bayer::Rggb, video.view()).unwrap();
//! assert_eq!(m.dim(), (2, 4, 6));
//! let rgb = demosaic(Bayer::Rggb, Demosaic::Malvar, m.index_axis(ndarray::Axis(0), 0));
//! assert!(rgb.iter().all(|&v| (v - 0.5).abs() < 1e-6));
//! ```

use crate::dict::Dictionary;
use crate::sensing::{Capture, Mask, MaskSource, Sensor};
use crate::solve::method::{
    self, Solver, SolverInfo, SolverObserver, SolverOptions, SolverProgress,
};
use crate::video::Video;
use crate::{Error, Result};
use ndarray::{s, Array3, Array4, ArrayView2, ArrayView3, ArrayView4, Axis};
use rayon::prelude::*;

pub mod joint;

pub use joint::{refine, JointParams};

/// A colour video: `(T, H, W, 3)`, `f32` in `[0, 1]`, channels red, green, blue.
pub type ColourVideo = Array4<f32>;

/// The 2 × 2 Bayer patterns, named by their top-left 2 × 2 block read row by row.
///
/// ```
/// use codedcam::colour::Bayer;
/// let b: Bayer = "grbg".parse().unwrap();
/// assert_eq!((b.channel(0, 0), b.channel(0, 1), b.channel(1, 0)), (1, 0, 2));
/// assert_eq!(b.to_string(), "grbg");
/// assert!("rgb".parse::<Bayer>().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Bayer {
    /// Red at (0, 0), green at (0, 1) and (1, 0), blue at (1, 1).
    Rggb,
    /// Blue at (0, 0), red at (1, 1).
    Bggr,
    /// Green at (0, 0), red at (0, 1), blue at (1, 0).
    Grbg,
    /// Green at (0, 0), blue at (0, 1), red at (1, 0).
    Gbrg,
}

impl Bayer {
    /// Every pattern.
    ///
    /// ```
    /// assert_eq!(codedcam::colour::Bayer::ALL.len(), 4);
    /// ```
    pub const ALL: [Bayer; 4] = [Bayer::Rggb, Bayer::Bggr, Bayer::Grbg, Bayer::Gbrg];

    /// The name used on the command line.
    ///
    /// ```
    /// assert_eq!(codedcam::colour::Bayer::Bggr.name(), "bggr");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            Bayer::Rggb => "rggb",
            Bayer::Bggr => "bggr",
            Bayer::Grbg => "grbg",
            Bayer::Gbrg => "gbrg",
        }
    }

    /// The channel (0 red, 1 green, 2 blue) the filter passes at pixel `(y, x)`.
    ///
    /// ```
    /// use codedcam::colour::Bayer;
    /// assert_eq!(Bayer::Rggb.channel(0, 0), 0);
    /// assert_eq!(Bayer::Rggb.channel(3, 3), 2);
    /// assert_eq!(Bayer::Gbrg.channel(1, 0), 0);
    /// ```
    pub fn channel(self, y: usize, x: usize) -> usize {
        let block = match self {
            Bayer::Rggb => [[0, 1], [1, 2]],
            Bayer::Bggr => [[2, 1], [1, 0]],
            Bayer::Grbg => [[1, 0], [2, 1]],
            Bayer::Gbrg => [[1, 2], [0, 1]],
        };
        block[y % 2][x % 2]
    }
}

impl std::fmt::Display for Bayer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Bayer {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Bayer::ALL
            .into_iter()
            .find(|b| b.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| {
                Error::param(
                    "bayer",
                    format!("unknown Bayer pattern '{s}': expected rggb, bggr, grbg or gbrg"),
                )
            })
    }
}

/// How a colour capture is reconstructed (see the module docs).
///
/// ```
/// use codedcam::colour::ColourMethod;
/// assert_eq!("planes".parse::<ColourMethod>().unwrap(), ColourMethod::Planes);
/// assert_eq!(ColourMethod::default(), ColourMethod::Joint);
/// ```
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum ColourMethod {
    /// Each Bayer sub-lattice reconstructed alone as a half-resolution coded image, then interleaved.
    Planes,
    /// The whole mosaicked plane reconstructed at full resolution. The solvers' priors (TV, grey patch
    /// dictionaries) take the CFA's colour modulation for detail to remove, so this is worse unless the prior
    /// was made for mosaicked video (e.g. a dictionary trained on CFA-mosaicked colour video).
    Mosaic,
    /// [`ColourMethod::Planes`], demosaicked, then the joint refinement of [`joint`] (the default: the best
    /// on the colour scenes, see the README).
    #[default]
    Joint,
}

impl ColourMethod {
    /// The name used on the command line.
    ///
    /// ```
    /// assert_eq!(codedcam::colour::ColourMethod::Mosaic.name(), "mosaic");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            ColourMethod::Planes => "planes",
            ColourMethod::Mosaic => "mosaic",
            ColourMethod::Joint => "joint",
        }
    }
}

impl std::fmt::Display for ColourMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ColourMethod {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        [
            ColourMethod::Planes,
            ColourMethod::Mosaic,
            ColourMethod::Joint,
        ]
        .into_iter()
        .find(|m| m.name().eq_ignore_ascii_case(s))
        .ok_or_else(|| {
            Error::param(
                "colour_method",
                format!("unknown colour method '{s}': expected planes, mosaic or joint"),
            )
        })
    }
}

/// The demosaicking of a mosaicked plane.
///
/// ```
/// use codedcam::colour::Demosaic;
/// assert_eq!("malvar".parse::<Demosaic>().unwrap(), Demosaic::Malvar);
/// assert_eq!(Demosaic::default(), Demosaic::Malvar);
/// ```
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Demosaic {
    /// Bilinear: each missing sample is the mean of its nearest same-colour neighbours (3 × 3).
    Bilinear,
    /// Malvar-He-Cutler gradient-corrected linear interpolation (5 × 5 filters).
    #[default]
    Malvar,
}

impl Demosaic {
    /// The name used on the command line.
    ///
    /// ```
    /// assert_eq!(codedcam::colour::Demosaic::Bilinear.name(), "bilinear");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            Demosaic::Bilinear => "bilinear",
            Demosaic::Malvar => "malvar",
        }
    }
}

impl std::fmt::Display for Demosaic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Demosaic {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        [Demosaic::Bilinear, Demosaic::Malvar]
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| {
                Error::param(
                    "demosaic",
                    format!("unknown demosaicking '{s}': expected bilinear or malvar"),
                )
            })
    }
}

/// Checks a colour video: shape `(T, H, W, 3)` with `H` and `W` even and at least 4 (a whole number of
/// Bayer blocks, and room for the 5 × 5 demosaicking filters), values finite and in `[0, 1]`. An error names
/// the first value that is not.
///
/// ```
/// let v = ndarray::Array4::<f32>::from_elem((1, 4, 4, 3), 0.5);
/// assert!(codedcam::colour::check_colour_video("video", v.view()).is_ok());
/// let e = codedcam::colour::check_colour_video("video", (v * 3.0).view()).unwrap_err();
/// assert!(e.to_string().contains("(t, y, x, c) = (0, 0, 0, 0)"));
/// let grey = ndarray::Array4::<f32>::zeros((1, 4, 4, 1));
/// assert!(codedcam::colour::check_colour_video("video", grey.view()).is_err());
/// ```
pub fn check_colour_video(what: &str, video: ArrayView4<'_, f32>) -> Result<()> {
    let (_, h, w, c) = video.dim();
    if c != 3 || video.is_empty() {
        return Err(Error::shape(
            what,
            "a colour video (T, H, W, 3)",
            video.shape(),
        ));
    }
    check_plane_size(what, h, w)?;
    if let Some(((t, y, x, c), v)) = video
        .indexed_iter()
        .find(|&(_, &p)| !(0.0..=1.0).contains(&p))
    {
        return Err(Error::param(
            what,
            format!(
                "video values must lie in [0, 1] (float data is not rescaled); found {v} at (t, y, x, c) = \
                 ({t}, {y}, {x}, {c})"
            ),
        ));
    }
    Ok(())
}

/// Checks that a mosaicked plane is `H × W` with both even and at least 4.
fn check_plane_size(what: &str, h: usize, w: usize) -> Result<()> {
    if h < 4 || w < 4 || h % 2 == 1 || w % 2 == 1 {
        return Err(Error::param(
            what,
            format!(
                "a Bayer capture needs an even height and width of at least 4 (whole 2 x 2 filter blocks); \
                 this one is {h} x {w} (H x W)"
            ),
        ));
    }
    Ok(())
}

/// The CFA operator on a video: `(T, H, W, 3)` to the mosaicked video `(T, H, W)` that keeps at each pixel
/// the channel the pattern passes there. Linear; [`mosaic_adjoint`] is its adjoint.
///
/// ```
/// use codedcam::colour::{mosaic, Bayer};
/// let v = ndarray::Array4::<f32>::from_shape_fn((1, 2, 2, 3), |(_, _, _, c)| c as f32);
/// let m = mosaic(Bayer::Rggb, v.view()).unwrap();
/// assert_eq!(m.into_raw_vec_and_offset().0, vec![0.0, 1.0, 1.0, 2.0]);
/// ```
pub fn mosaic(bayer: Bayer, video: ArrayView4<'_, f32>) -> Result<Video> {
    let (t, h, w, c) = video.dim();
    if c != 3 {
        return Err(Error::shape("colour video", "(T, H, W, 3)", video.shape()));
    }
    Ok(Array3::from_shape_fn((t, h, w), |(t, y, x)| {
        video[[t, y, x, bayer.channel(y, x)]]
    }))
}

/// The adjoint of [`mosaic`]: each mosaicked sample goes back to its channel, the other two channels of
/// that pixel are zero. `⟨mosaic(x), y⟩ = ⟨x, mosaic_adjoint(y)⟩`.
///
/// ```
/// use codedcam::colour::{mosaic_adjoint, Bayer};
/// let y = ndarray::Array3::<f32>::ones((1, 2, 2));
/// let x = mosaic_adjoint(Bayer::Bggr, y.view());
/// assert_eq!((x[[0, 0, 0, 2]], x[[0, 0, 0, 0]], x.sum()), (1.0, 0.0, 4.0));
/// ```
pub fn mosaic_adjoint(bayer: Bayer, mosaicked: ArrayView3<'_, f32>) -> ColourVideo {
    let (t, h, w) = mosaicked.dim();
    Array4::from_shape_fn((t, h, w, 3), |(t, y, x, c)| {
        if bayer.channel(y, x) == c {
            mosaicked[[t, y, x]]
        } else {
            0.0
        }
    })
}

/// Mirror index without repeating the edge sample (`-1 → 1`, `n → n - 2`); keeps the parity of the index
/// for offsets up to `n - 1`, so a reflected Bayer sample has the channel of the position it stands for.
fn reflect(i: isize, n: usize) -> usize {
    let n = n as isize;
    let i = if i < 0 { -i } else { i };
    let i = if i >= n { 2 * (n - 1) - i } else { i };
    i.clamp(0, n - 1) as usize
}

/// Malvar-He-Cutler's filters, in eighths, indexed `[dy + 2][dx + 2]`.
const MHC_G_AT_RB: [[f32; 5]; 5] = [
    [0.0, 0.0, -1.0, 0.0, 0.0],
    [0.0, 0.0, 2.0, 0.0, 0.0],
    [-1.0, 2.0, 4.0, 2.0, -1.0],
    [0.0, 0.0, 2.0, 0.0, 0.0],
    [0.0, 0.0, -1.0, 0.0, 0.0],
];
/// R (or B) at a green pixel whose horizontal neighbours are R (or B).
const MHC_ROW: [[f32; 5]; 5] = [
    [0.0, 0.0, 0.5, 0.0, 0.0],
    [0.0, -1.0, 0.0, -1.0, 0.0],
    [-1.0, 4.0, 5.0, 4.0, -1.0],
    [0.0, -1.0, 0.0, -1.0, 0.0],
    [0.0, 0.0, 0.5, 0.0, 0.0],
];
/// R (or B) at a green pixel whose vertical neighbours are R (or B): the transpose of [`MHC_ROW`].
const MHC_COL: [[f32; 5]; 5] = [
    [0.0, 0.0, -1.0, 0.0, 0.0],
    [0.0, -1.0, 4.0, -1.0, 0.0],
    [0.5, 0.0, 5.0, 0.0, 0.5],
    [0.0, -1.0, 4.0, -1.0, 0.0],
    [0.0, 0.0, -1.0, 0.0, 0.0],
];
/// R at a blue pixel (or B at a red one).
const MHC_DIAG: [[f32; 5]; 5] = [
    [0.0, 0.0, -1.5, 0.0, 0.0],
    [0.0, 2.0, 0.0, 2.0, 0.0],
    [-1.5, 0.0, 6.0, 0.0, -1.5],
    [0.0, 2.0, 0.0, 2.0, 0.0],
    [0.0, 0.0, -1.5, 0.0, 0.0],
];

/// Demosaicks one mosaicked plane `(H, W)` into an `(H, W, 3)` colour image (see the module docs for the
/// methods and the border rule). `H` and `W` must be at least 3.
///
/// ```
/// use codedcam::colour::{demosaic, Bayer, Demosaic};
/// // A constant colour (0.2, 0.5, 0.9) seen through an RGGB filter.
/// let plane = ndarray::Array2::from_shape_fn((6, 6), |(y, x)| [0.2, 0.5, 0.9][Bayer::Rggb.channel(y, x)]);
/// let rgb = demosaic(Bayer::Rggb, Demosaic::Bilinear, plane.view());
/// assert!((rgb[[3, 2, 2]] - 0.9).abs() < 1e-6 && (rgb[[0, 0, 1]] - 0.5).abs() < 1e-6);
/// ```
pub fn demosaic(bayer: Bayer, method: Demosaic, plane: ArrayView2<'_, f32>) -> Array3<f32> {
    let (h, w) = plane.dim();
    let at = |y: usize, x: usize, dy: isize, dx: isize| -> f32 {
        plane[[reflect(y as isize + dy, h), reflect(x as isize + dx, w)]]
    };
    let filter = |y: usize, x: usize, k: &[[f32; 5]; 5]| -> f32 {
        let mut acc = 0.0;
        for (i, row) in k.iter().enumerate() {
            for (j, &c) in row.iter().enumerate() {
                if c != 0.0 {
                    acc += c * at(y, x, i as isize - 2, j as isize - 2);
                }
            }
        }
        acc / 8.0
    };
    let mut out = Array3::<f32>::zeros((h, w, 3));
    for y in 0..h {
        for x in 0..w {
            let own = bayer.channel(y, x);
            let v = plane[[y, x]];
            out[[y, x, own]] = v;
            match method {
                Demosaic::Bilinear => {
                    for c in (0..3).filter(|&c| c != own) {
                        let (mut sum, mut n) = (0.0f32, 0u32);
                        for dy in -1isize..=1 {
                            for dx in -1isize..=1 {
                                let (yy, xx) =
                                    (reflect(y as isize + dy, h), reflect(x as isize + dx, w));
                                // Reflection keeps the parity, so this is the channel of the
                                // unreflected position too.
                                if (dy, dx) != (0, 0) && bayer.channel(yy, xx) == c {
                                    sum += plane[[yy, xx]];
                                    n += 1;
                                }
                            }
                        }
                        out[[y, x, c]] = sum / n as f32;
                    }
                }
                Demosaic::Malvar => {
                    if own == 1 {
                        // Green pixel: which of red and blue lies along its row.
                        let row_c = bayer.channel(y, x + 1);
                        out[[y, x, row_c]] = filter(y, x, &MHC_ROW);
                        out[[y, x, 2 - row_c]] = filter(y, x, &MHC_COL);
                    } else {
                        out[[y, x, 1]] = filter(y, x, &MHC_G_AT_RB);
                        out[[y, x, 2 - own]] = filter(y, x, &MHC_DIAG);
                    }
                }
            }
        }
    }
    out
}

/// Demosaicks every frame of a mosaicked video `(T, H, W)` into a colour video `(T, H, W, 3)`, frames in
/// parallel.
///
/// ```
/// use codedcam::colour::{demosaic_video, Bayer, Demosaic};
/// let v = demosaic_video(Bayer::Rggb, Demosaic::Malvar, ndarray::Array3::<f32>::zeros((2, 4, 4)).view());
/// assert_eq!(v.dim(), (2, 4, 4, 3));
/// ```
pub fn demosaic_video(bayer: Bayer, method: Demosaic, video: ArrayView3<'_, f32>) -> ColourVideo {
    let (t, h, w) = video.dim();
    let mut out = Array4::<f32>::zeros((t, h, w, 3));
    out.outer_iter_mut()
        .into_par_iter()
        .zip(video.outer_iter().into_par_iter())
        .for_each(|(mut o, f)| o.assign(&demosaic(bayer, method, f)));
    out
}

/// The offsets `(dy, dx)` of the four Bayer sub-lattices, in the order [`reconstruct`] visits them.
///
/// ```
/// assert_eq!(codedcam::colour::SUBLATTICES[3], (1, 1));
/// ```
pub const SUBLATTICES: [(usize, usize); 4] = [(0, 0), (0, 1), (1, 0), (1, 1)];

/// The sub-mask of one Bayer sub-lattice: every second row and column from `(dy, dx)`.
///
/// ```
/// use codedcam::sensing::Mask;
/// let m = Mask::Binary(ndarray::Array3::<u8>::ones((3, 4, 6)));
/// assert_eq!(codedcam::colour::sub_mask(&m, (0, 1)).dim(), (3, 2, 3));
/// ```
pub fn sub_mask(mask: &Mask, (dy, dx): (usize, usize)) -> Mask {
    match mask {
        Mask::Binary(m) => Mask::Binary(m.slice(s![.., dy..;2, dx..;2]).to_owned()),
        Mask::Real(m) => Mask::Real(m.slice(s![.., dy..;2, dx..;2]).to_owned()),
    }
}

/// A simulated colour capture.
#[derive(Debug, Clone, PartialEq)]
pub struct ColourSimulation {
    /// The `T` colour frames that were captured, `(T, H, W, 3)`.
    pub truth: ColourVideo,
    /// The mask `(T, H, W)`.
    pub mask: Mask,
    /// The mosaicked coded image and the sensor's full scale.
    pub capture: Capture,
}

/// Simulates a colour sensor with the Bayer pattern `bayer` and a pixel-wise shutter: the frames
/// `start..start + frames` of `video (T, H, W, 3)` pass through the CFA ([`mosaic`]), then through the mask
/// and the sensor exactly as [`crate::sensing::simulate`] does for a grey video (same defaults, same
/// checks), giving one mosaicked coded image.
///
/// ```
/// use codedcam::colour::{simulate, Bayer};
/// use codedcam::sensing::{MaskSource, Sensor};
/// use codedcam::shutter::ShutterKind;
/// let video = ndarray::Array4::<f32>::from_elem((9, 8, 8, 3), 0.5);
/// let src = MaskSource::Shutter { kind: ShutterKind::PixelBump, bump: Some(2), patch: None, order: None, seed: 1 };
/// let sim = simulate(video.view(), Bayer::Rggb, &src, None, 0, &Sensor::default()).unwrap();
/// assert_eq!((sim.truth.dim(), sim.capture.coded.dim()), ((9, 8, 8, 3), (8, 8)));
/// ```
pub fn simulate(
    video: ArrayView4<'_, f32>,
    bayer: Bayer,
    mask: &MaskSource,
    frames: Option<usize>,
    start: usize,
    sensor: &Sensor,
) -> Result<ColourSimulation> {
    check_colour_video("video", video)?;
    let mosaicked = mosaic(bayer, video)?;
    let sim = crate::sensing::simulate(mosaicked.view(), mask, frames, start, sensor)?;
    let t = sim.truth.dim().0;
    Ok(ColourSimulation {
        truth: video.slice(s![start..start + t, .., .., ..]).to_owned(),
        mask: sim.mask,
        capture: sim.capture,
    })
}

/// Interleaves four half-resolution videos (in [`SUBLATTICES`] order) into a full-resolution one.
fn interleave(planes: &[Video], (t, h, w): (usize, usize, usize)) -> Video {
    let mut out = Array3::<f32>::zeros((t, h, w));
    for (p, &(dy, dx)) in planes.iter().zip(SUBLATTICES.iter()) {
        out.slice_mut(s![.., dy..;2, dx..;2]).assign(p);
    }
    out
}

/// How [`reconstruct`] recovers colour.
///
/// ```
/// use codedcam::colour::{Bayer, ColourMethod, ColourOptions, Demosaic};
/// let o = ColourOptions::new(Bayer::Rggb);
/// assert_eq!((o.method, o.demosaic), (ColourMethod::Joint, Demosaic::Malvar));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ColourOptions {
    /// The sensor's Bayer pattern.
    pub bayer: Bayer,
    /// Per-sub-lattice planes, the whole mosaicked plane, or planes then the joint refinement.
    pub method: ColourMethod,
    /// The demosaicking of the recovered mosaicked frames.
    pub demosaic: Demosaic,
    /// The joint refinement's settings (used by [`ColourMethod::Joint`] only).
    #[serde(default)]
    pub joint: JointParams,
}

impl ColourOptions {
    /// The defaults for a pattern: [`ColourMethod::Joint`], [`Demosaic::Malvar`], [`JointParams::default`].
    ///
    /// ```
    /// assert_eq!(codedcam::colour::ColourOptions::new(codedcam::colour::Bayer::Gbrg).bayer.name(), "gbrg");
    /// ```
    pub fn new(bayer: Bayer) -> Self {
        ColourOptions {
            bayer,
            method: ColourMethod::default(),
            demosaic: Demosaic::default(),
            joint: JointParams::default(),
        }
    }
}

/// Reconstructs a colour video `(T, H, W, 3)` from a mosaicked coded image `(H, W)` and its mask
/// `(T, H, W)`: the mosaicked video by `colour.method` with `solver` (see the module docs and
/// [`method::reconstruct`] for `dict` and `options`), then every frame demosaicked by `colour.demosaic`.
/// Returns the solver's report for each run: one for [`ColourMethod::Mosaic`], four (in [`SUBLATTICES`]
/// order) for [`ColourMethod::Planes`]. Progress reaches `observer` over all runs together.
///
/// ```
/// use codedcam::colour::{reconstruct, simulate, Bayer, ColourMethod, ColourOptions};
/// use codedcam::sensing::{MaskSource, Sensor};
/// use codedcam::shutter::ShutterKind;
/// use codedcam::solve::method::{Solver, SolverOptions};
/// let video = ndarray::Array4::<f32>::from_elem((4, 8, 8, 3), 0.5);
/// let src = MaskSource::Shutter { kind: ShutterKind::PixelBump, bump: Some(2), patch: None, order: None, seed: 1 };
/// let sim = simulate(video.view(), Bayer::Rggb, &src, None, 0, &Sensor::default()).unwrap();
/// let colour = ColourOptions::new(Bayer::Rggb);
/// let opts = SolverOptions { iterations: Some(20), ..SolverOptions::default() };
/// let (est, infos) = reconstruct(&colour, Solver::GapTv, &sim.mask, sim.capture.coded.view(), None, &opts, None).unwrap();
/// assert_eq!((est.dim(), infos.len()), ((4, 8, 8, 3), 4));
/// ```
pub fn reconstruct(
    colour: &ColourOptions,
    solver: Solver,
    mask: &Mask,
    coded: ArrayView2<'_, f32>,
    dict: Option<&Dictionary>,
    options: &SolverOptions,
    observer: Option<SolverObserver<'_>>,
) -> Result<(ColourVideo, Vec<SolverInfo>)> {
    let (t, h, w) = mask.dim();
    if coded.dim() != (h, w) {
        return Err(Error::shape("coded image vs mask", &[h, w], coded.shape()));
    }
    check_plane_size("coded image", h, w)?;
    if colour.method == ColourMethod::Joint {
        colour.joint.validate()?;
    }
    // Progress: OMP reports patches, the others iterations; the joint refinement's iterations come last.
    let joint_iters = if colour.method == ColourMethod::Joint {
        colour.joint.iterations
    } else {
        0
    };
    let per_run = std::sync::atomic::AtomicUsize::new(0);
    let (mosaicked, infos) = match colour.method {
        ColourMethod::Mosaic => {
            let (v, info) =
                method::reconstruct(solver, mask, coded, dict, options, None, observer)?;
            (v, vec![info])
        }
        ColourMethod::Planes | ColourMethod::Joint => {
            let mut planes = Vec::with_capacity(4);
            let mut infos = Vec::with_capacity(4);
            for (k, &(dy, dx)) in SUBLATTICES.iter().enumerate() {
                let sub = sub_mask(mask, (dy, dx));
                let sub_coded = coded.slice(s![dy..;2, dx..;2]).to_owned();
                let scaled = observer.map(|o| {
                    let per_run = &per_run;
                    move |p: SolverProgress| {
                        per_run.store(p.total, std::sync::atomic::Ordering::Relaxed);
                        o(SolverProgress {
                            done: k * p.total + p.done,
                            total: 4 * p.total + joint_iters,
                            stage: p.stage,
                        })
                    }
                });
                let obs = scaled.as_ref().map(|f| f as SolverObserver<'_>);
                let (v, info) =
                    method::reconstruct(solver, &sub, sub_coded.view(), dict, options, None, obs)
                        .map_err(|e| {
                        Error::param(
                            "colour",
                            format!("the Bayer sub-lattice at (dy, dx) = ({dy}, {dx}): {e}"),
                        )
                    })?;
                planes.push(v);
                infos.push(info);
            }
            (interleave(&planes, (t, h, w)), infos)
        }
    };
    let mut video = demosaic_video(colour.bayer, colour.demosaic, mosaicked.view());
    if colour.method == ColourMethod::Joint {
        video.mapv_inplace(|v| v.clamp(0.0, 1.0));
        // The refinement follows the four plane runs.
        let done_before = 4 * per_run.load(std::sync::atomic::Ordering::Relaxed);
        let joint_obs = observer.map(|o| {
            move |i: usize| {
                o(SolverProgress {
                    done: done_before + i,
                    total: done_before + joint_iters,
                    stage: "joint colour refinement",
                })
            }
        });
        let obs = joint_obs.as_ref().map(|f| f as &(dyn Fn(usize) + Sync));
        let refine_run = || refine(colour.bayer, mask, coded, video.view(), &colour.joint, obs);
        video = crate::parallel::with_threads(options.threads, refine_run)??;
    }
    if options.clip {
        video.mapv_inplace(|v| v.clamp(0.0, 1.0));
    }
    Ok((video, infos))
}

/// Rec. 601 luma of a colour video, `(T, H, W, 3)` to `(T, H, W)`: `0.299 R + 0.587 G + 0.114 B`.
///
/// ```
/// let v = ndarray::Array4::<f32>::from_elem((1, 2, 2, 3), 1.0);
/// assert!((codedcam::colour::luma(v.view())[[0, 1, 1]] - 1.0).abs() < 1e-6);
/// ```
pub fn luma(video: ArrayView4<'_, f32>) -> Video {
    video.map_axis(Axis(3), |p| 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2])
}

/// The channel `c` of a colour video, `(T, H, W)`.
///
/// ```
/// let v = ndarray::Array4::<f32>::from_shape_fn((1, 2, 2, 3), |(_, _, _, c)| c as f32);
/// assert_eq!(codedcam::colour::channel(v.view(), 2)[[0, 0, 0]], 2.0);
/// ```
pub fn channel(video: ArrayView4<'_, f32>, c: usize) -> Video {
    video.index_axis(Axis(3), c).to_owned()
}
