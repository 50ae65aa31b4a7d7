//! The comparison baselines of the paper's studies (Liu et al., TPAMI 2014).
//!
//! | solver | module | mask it expects |
//! |---|---|---|
//! | `thin-out` | [`thin_out`] | [`thin_out::ThinOut`]: the camera's high-speed draft mode (Fig. 1(c)) |
//! | `flexible-voxels` | [`flexible_voxels`] | [`crate::shutter::Grid`] (Gupta et al. 2010) |
//! | `p2c2` | [`p2c2`] | any; usually [`crate::shutter::random_binary_mask`] (Reddy et al. 2011) |
//!
//! Each has the shape every solver of [`crate::solve`] has: the forward model ([`CodedExposure`]) and the coded
//! image, a parameter struct with [`Default`] that is validated before any work starts, and returns the video
//! estimate `(T, H, W)` with an info struct. They are deterministic and never print; the iterative one ([`p2c2`])
//! reports progress through an observer callback. [`flow`] is the dense optical flow both motion-aware baselines
//! use, and [`wavelet`] the 2D Haar transform of P2C2.
//!
//! ```
//! use codedcam::baseline::thin_out::{reconstruct, ThinOut, ThinOutParams};
//! use codedcam::sensing::CodedExposure;
//! use codedcam::shutter::Shutter;
//! let video = ndarray::Array3::<f32>::from_elem((4, 8, 8), 0.5);
//! let mask = ThinOut { frames: 4, factor_y: 2, factor_x: 2 }.generate(8, 8, 0).unwrap();
//! let op = CodedExposure::from_binary(&mask).unwrap();
//! let coded = op.apply(video.view()).unwrap();
//! let (est, _info) = reconstruct(&op, coded.view(), &ThinOutParams::default()).unwrap();
//! assert!(est.iter().all(|&v| (v - 0.5).abs() < 1e-6));
//! ```

#![warn(missing_docs)]

pub mod flexible_voxels;
pub mod flow;
mod lattice;
pub mod p2c2;
pub mod thin_out;
pub mod wavelet;

use crate::sensing::CodedExposure;
use crate::video::{check_finite, BinaryMask};
use crate::{Error, Result};
use ndarray::ArrayView2;

/// How lattice samples are brought back to full resolution.
///
/// ```
/// use codedcam::baseline::Interpolation;
/// assert_eq!(Interpolation::default(), Interpolation::Bilinear);
/// assert_eq!("nearest".parse::<Interpolation>().unwrap(), Interpolation::Nearest);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Interpolation {
    /// Bilinear in lattice coordinates: ordinary bilinear on a rectangular lattice, along the diagonals on a
    /// quincunx one; edges replicated.
    #[default]
    Bilinear,
    /// Nearest sample (pixel replication: the raw look of a draft mode).
    Nearest,
}

impl std::str::FromStr for Interpolation {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "bilinear" => Ok(Interpolation::Bilinear),
            "nearest" => Ok(Interpolation::Nearest),
            _ => Err(Error::param(
                "interpolation",
                format!("unknown interpolation '{s}'; expected bilinear or nearest"),
            )),
        }
    }
}

/// Checks a coded image against a mask: same `(H, W)`, finite values.
fn check_coded(coded: ArrayView2<'_, f32>, mask_shape: &[usize]) -> Result<()> {
    let (h, w) = (mask_shape[1], mask_shape[2]);
    if coded.shape() != [h, w] {
        return Err(Error::shape("coded image vs mask", &[h, w], coded.shape()));
    }
    check_finite("coded image", coded)
}

/// The binary mask of `op`, for the baselines that read a shutter's slot structure (`method` names the one
/// asking, for the error).
fn binary_mask(op: &CodedExposure, method: &str) -> Result<BinaryMask> {
    op.binary().ok_or_else(|| {
        Error::param(
            "mask",
            format!("{method} needs a binary mask (thin-out or grid); this mask is real-valued"),
        )
    })
}
