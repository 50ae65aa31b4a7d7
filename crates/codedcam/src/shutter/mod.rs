//! The sampling functions of the paper (Section 4, Fig. 4) and the hardware-constraint checker.
//!
//! A shutter generates a binary mask `S (T, H, W)`: `S[t, y, x] = 1` when pixel `(y, x)` integrates light during
//! sub-frame `t`. Each sampling function is a plain struct of explicit parameters implementing [`Shutter`];
//! [`ShutterSpec`] names one by kind for front ends. Every generator takes a seed and gives the same mask for the
//! same seed. [`check`] verifies the real sensor's constraints on any mask.
//!
//! | kind | struct | what it is |
//! |---|---|---|
//! | `global` | [`Global`] | all pixels open for the whole frame |
//! | `flutter` | [`Flutter`] | one global binary code over time (Raskar et al. 2006) |
//! | `rolling` | [`Rolling`] | one bump per row, its start drifting down the image |
//! | `coded-rolling` | [`CodedRolling`] | interlaced row readout: row `y` exposes in slot `y mod K` (Gu et al. 2010) |
//! | `grid` | [`Grid`] | flexible-voxels blocks: each pixel of a `b × b` block in its own slot (Gupta et al. 2010) |
//! | `pixel-bump` | [`PixelBump`] | the paper's: one bump of length L per pixel, every `M × M` window covering all T |
//! | `thin-out` | [`ThinOut`] | the camera's draft mode: pixel `(y, x)` in slot `(y mod k_y)·k_x + (x mod k_x)` |
//! | `bernoulli` | [`random_binary_mask`] | P2C2's i.i.d. random code (Reddy et al. 2011), many switches per frame |
//!
//! ```
//! use codedcam::shutter::{check, PixelBump, Shutter};
//! let mask = PixelBump { frames: 18, bump: 3, patch: 7 }.generate(40, 50, 42).unwrap();
//! let report = check(mask.view(), Some(3), Some(7));
//! assert!(report.all_hold());
//! ```

mod bernoulli;
mod check;
mod flutter;
mod global;
mod grid;
mod pixel_bump;
mod rolling;
mod thin_out;

pub use bernoulli::random_binary_mask;
use bernoulli::Bernoulli;
pub use check::{check, check_f32, ConstraintCheck, ConstraintReport};
pub use flutter::{flutter_code, Flutter, RASKAR_CODE_52};
pub use global::Global;
pub use grid::{slot_matrix, Grid};
pub use pixel_bump::PixelBump;
pub use rolling::{CodedRolling, Rolling};
pub use thin_out::ThinOut;

use crate::video::BinaryMask;
use crate::{Error, Result};

/// A sampling function: makes a binary mask `(T, H, W)` for an image size and a seed.
///
/// ```
/// use codedcam::shutter::{Global, Shutter};
/// let m = Global { frames: 4 }.generate(2, 3, 0).unwrap();
/// assert_eq!(m.dim(), (4, 2, 3));
/// ```
pub trait Shutter {
    /// Number of sub-frames `T` of the masks it makes.
    fn frames(&self) -> usize;
    /// Generates the mask for an `height × width` sensor. Deterministic for a seed.
    fn generate(&self, height: usize, width: usize, seed: u64) -> Result<BinaryMask>;
}

/// The six sampling functions by name.
///
/// ```
/// use codedcam::shutter::ShutterKind;
/// assert_eq!("pixel-bump".parse::<ShutterKind>().unwrap(), ShutterKind::PixelBump);
/// assert_eq!(ShutterKind::CodedRolling.name(), "coded-rolling");
/// assert!("fancy".parse::<ShutterKind>().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShutterKind {
    /// [`Global`].
    Global,
    /// [`Flutter`].
    Flutter,
    /// [`Rolling`].
    Rolling,
    /// [`CodedRolling`].
    CodedRolling,
    /// [`Grid`].
    Grid,
    /// [`PixelBump`].
    PixelBump,
    /// The camera's thin-out (draft) mode, [`ThinOut`]: not one of the paper's
    /// six, so not in [`ShutterKind::ALL`].
    ThinOut,
    /// P2C2's i.i.d. Bernoulli(0.5) per-pixel code, [`random_binary_mask`]: many
    /// switches per frame, so it breaks the single-bump constraint; not in [`ShutterKind::ALL`].
    Bernoulli,
}

impl ShutterKind {
    /// All kinds, in the paper's order.
    pub const ALL: [ShutterKind; 6] = [
        ShutterKind::Global,
        ShutterKind::Flutter,
        ShutterKind::Rolling,
        ShutterKind::CodedRolling,
        ShutterKind::Grid,
        ShutterKind::PixelBump,
    ];

    /// Every kind: the paper's six, then the baselines' own masks.
    pub const EVERY: [ShutterKind; 8] = [
        ShutterKind::Global,
        ShutterKind::Flutter,
        ShutterKind::Rolling,
        ShutterKind::CodedRolling,
        ShutterKind::Grid,
        ShutterKind::PixelBump,
        ShutterKind::ThinOut,
        ShutterKind::Bernoulli,
    ];

    /// The kebab-case name used on the command line and in files.
    ///
    /// ```
    /// assert_eq!(codedcam::shutter::ShutterKind::Grid.name(), "grid");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            ShutterKind::Global => "global",
            ShutterKind::Flutter => "flutter",
            ShutterKind::Rolling => "rolling",
            ShutterKind::CodedRolling => "coded-rolling",
            ShutterKind::Grid => "grid",
            ShutterKind::PixelBump => "pixel-bump",
            ShutterKind::ThinOut => "thin-out",
            ShutterKind::Bernoulli => "bernoulli",
        }
    }
}

impl std::fmt::Display for ShutterKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ShutterKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        ShutterKind::EVERY
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = ShutterKind::EVERY.iter().map(|k| k.name()).collect();
                Error::param(
                    "shutter",
                    format!("unknown kind '{s}'; expected one of {}", names.join(", ")),
                )
            })
    }
}

/// A sampling function chosen by kind, with the parameters a front end collects.
///
/// `bump` is the bump length L (sub-frames) for `rolling` and `pixel-bump` and the slot length hint for
/// `coded-rolling`; `patch` is the window size M of the `pixel-bump` coverage rule; `order` is the block side of
/// `grid`, the number of interlaced sub-images of `coded-rolling`, or the thinning factor k (every k-th row and
/// column) of `thin-out`. `None` picks the documented default of each struct.
///
/// ```
/// use codedcam::shutter::{ShutterKind, ShutterSpec};
/// let spec = ShutterSpec { kind: ShutterKind::Rolling, frames: 9, bump: Some(3), patch: None, order: None };
/// let mask = spec.generate(16, 8, 1).unwrap();
/// assert_eq!(mask.dim(), (9, 16, 8));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ShutterSpec {
    /// Which sampling function.
    pub kind: ShutterKind,
    /// Sub-frames per coded image, `T`.
    pub frames: usize,
    /// Bump length `L` in sub-frames, where the kind has one.
    pub bump: Option<usize>,
    /// Patch (window) size `M` for the coverage rule of `pixel-bump`.
    pub patch: Option<usize>,
    /// Block side of `grid`, or number of sub-images of `coded-rolling`.
    pub order: Option<usize>,
}

/// Default bump length when none is given: `max(2, ⌊T/9⌋)`, capped at `T` (2 for T = 9 and 18, 4 for T = 36).
///
/// ```
/// assert_eq!(codedcam::shutter::default_bump(9), 2);
/// assert_eq!(codedcam::shutter::default_bump(36), 4);
/// ```
pub fn default_bump(frames: usize) -> usize {
    (frames / 9).max(2).min(frames.max(1))
}

/// Default patch (window) size of the coverage rule, the paper's 7.
pub const DEFAULT_PATCH: usize = 7;

impl ShutterSpec {
    /// The concrete sampling function.
    ///
    /// ```
    /// use codedcam::shutter::{ShutterKind, ShutterSpec};
    /// let spec = ShutterSpec { kind: ShutterKind::Global, frames: 3, bump: None, patch: None, order: None };
    /// assert_eq!(spec.shutter().frames(), 3);
    /// ```
    pub fn shutter(&self) -> Box<dyn Shutter + Send + Sync> {
        let t = self.frames;
        let bump = self.bump.unwrap_or_else(|| default_bump(t));
        match self.kind {
            ShutterKind::Global => Box::new(Global { frames: t }),
            ShutterKind::Flutter => Box::new(Flutter::new(t)),
            ShutterKind::Rolling => Box::new(Rolling {
                frames: t,
                bump,
                skew: None,
            }),
            ShutterKind::CodedRolling => Box::new(CodedRolling {
                frames: t,
                subimages: self
                    .order
                    .unwrap_or_else(|| CodedRolling::default_subimages(t, bump)),
            }),
            ShutterKind::Grid => Box::new(Grid {
                frames: t,
                block: self.order.unwrap_or_else(|| Grid::default_block(t)),
            }),
            ShutterKind::PixelBump => Box::new(PixelBump {
                frames: t,
                bump,
                patch: self.patch.unwrap_or(DEFAULT_PATCH),
            }),
            ShutterKind::ThinOut => {
                let k = self.order.unwrap_or(if t >= 9 { 3 } else { 2 });
                Box::new(ThinOut {
                    frames: t,
                    factor_y: k,
                    factor_x: k,
                })
            }
            ShutterKind::Bernoulli => Box::new(Bernoulli { frames: t }),
        }
    }

    /// Generates the mask.
    ///
    /// ```
    /// use codedcam::shutter::{ShutterKind, ShutterSpec};
    /// let spec = ShutterSpec { kind: ShutterKind::Grid, frames: 9, bump: None, patch: None, order: Some(3) };
    /// assert_eq!(spec.generate(6, 6, 0).unwrap().sum(), 36);
    /// ```
    pub fn generate(&self, height: usize, width: usize, seed: u64) -> Result<BinaryMask> {
        self.shutter().generate(height, width, seed)
    }
}

/// Checks `frames`, `height` and `width` are positive and the mask size is sane (at most 2^32 elements).
pub(crate) fn check_size(frames: usize, height: usize, width: usize) -> Result<()> {
    if frames == 0 {
        return Err(Error::param("frames", "must be at least 1"));
    }
    if height == 0 || width == 0 {
        return Err(Error::param(
            "size",
            format!("height and width must be at least 1, got {height} x {width}"),
        ));
    }
    let n = frames
        .checked_mul(height)
        .and_then(|v| v.checked_mul(width));
    match n {
        Some(n) if n <= (1usize << 32) => Ok(()),
        _ => Err(Error::param(
            "size",
            format!("a {frames} x {height} x {width} mask is too large (limit 2^32 elements)"),
        )),
    }
}

/// Checks a bump length against `T`.
pub(crate) fn check_bump(bump: usize, frames: usize) -> Result<()> {
    if bump == 0 || bump > frames {
        return Err(Error::param(
            "bump",
            format!(
                "the bump length must be in 1..={frames} (the number of sub-frames T), got {bump}"
            ),
        ));
    }
    Ok(())
}
