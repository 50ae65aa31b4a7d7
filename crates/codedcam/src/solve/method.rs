//! Every reconstruction method behind one call, with the parameters and defaults the front ends offer
//! (the command line's `reconstruct`, the Python package), so that both run exactly the same computation.
//!
//! ```
//! use codedcam::dict::dct::dct3;
//! use codedcam::sensing::Mask;
//! use codedcam::solve::method::{reconstruct, Solver, SolverOptions};
//! let mask = Mask::Binary(ndarray::Array3::from_shape_fn((2, 6, 6), |(t, y, x)| ((t + y + x) % 2) as u8));
//! let coded = ndarray::Array2::<f32>::from_elem((6, 6), 0.5);
//! let d = dct3(2, 3).unwrap();
//! let (video, _) = reconstruct(Solver::Omp, &mask, coded.view(), Some(&d), &SolverOptions::default(), None, None)
//!     .unwrap();
//! assert_eq!(video.dim(), (2, 6, 6));
//! let (gap, _) = reconstruct(Solver::GapTv, &mask, coded.view(), None, &SolverOptions::default(), None, None)
//!     .unwrap();
//! assert!(gap.iter().all(|v| (0.0..=1.0).contains(v)));
//! ```

use super::gap_tv::{self, GapTvInfo, GapTvParams};
use super::patch_sparse::{self, OmpSettings, PatchSparseInfo, PatchSparseParams, Tile};
use super::pnp::{self, PnpInfo, PnpParams, Stage};
use super::prior::{Denoiser, DictDenoiser, LowRankDenoiser, LowRankParams, Tv3Denoiser};
use crate::baseline::flexible_voxels::{self as fv, FlexibleVoxelsInfo, FlexibleVoxelsParams};
use crate::baseline::p2c2::{self, P2c2Info, P2c2Params};
use crate::baseline::thin_out::{self, ThinOutInfo, ThinOutParams};
use crate::dict::Dictionary;
use crate::parallel::with_threads;
use crate::sensing::Mask;
use crate::video::Video;
use crate::{Error, Result};
use ndarray::ArrayView2;

/// The reconstruction methods.
///
/// ```
/// use codedcam::solve::method::Solver;
/// assert_eq!("gap-tv".parse::<Solver>().unwrap(), Solver::GapTv);
/// assert_eq!(Solver::FlexibleVoxels.name(), "flexible-voxels");
/// assert!("magic".parse::<Solver>().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Solver {
    /// The paper's method: OMP on every overlapping patch over a dictionary, estimates averaged
    /// ([`patch_sparse`]).
    Omp,
    /// GAP-TV (Yuan 2016), no dictionary ([`gap_tv`]).
    GapTv,
    /// The camera's thin-out draft mode (needs a thin-out mask).
    ThinOut,
    /// Flexible voxels (Gupta et al. 2010; needs a grid mask).
    FlexibleVoxels,
    /// P2C2 (Reddy et al. 2011) on one coded image (any mask; usually bernoulli).
    P2c2,
    /// GAP with spatio-temporal TV ([`Tv3Denoiser`]): GAP-TV without the flicker of 2D TV on
    /// single-bump masks. No dictionary.
    GapTv3,
    /// DeSCI-class: GAP with the nonlocal low-rank prior ([`LowRankDenoiser`]), warm-started from
    /// GAP-TV, on codedcam's fast schedule ([`Preset::Fast`]) or DeSCI's own ([`Preset::Paper`]). No
    /// dictionary; any mask.
    Desci,
    /// GAP with the learned-dictionary patch prior ([`DictDenoiser`]: K-SVD denoising of every space-time
    /// patch by Batch-OMP over the dictionary), warm-started from the paper's OMP over the same dictionary;
    /// the schedule of [`PNP_DICT_SCHEDULE`] or a `schedule` of one's own.
    PnpDict,
}

/// The warm start of desci.
///
/// ```
/// use codedcam::solve::method::WarmStart;
/// assert_eq!("gap-tv3".parse::<WarmStart>().unwrap(), WarmStart::GapTv3);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum WarmStart {
    /// GAP-TV (DeSCI's own warm start).
    #[default]
    GapTv,
    /// GAP with spatio-temporal TV (better on single-bump pixel masks, where 2D TV flickers).
    GapTv3,
    /// The paper's per-patch OMP over the dictionary (needs one): the best start on single-bump pixel masks,
    /// where the low-rank prior then removes what is left of OMP's patch artefacts.
    Omp,
}

impl WarmStart {
    /// The name, as the command line spells it.
    ///
    /// ```
    /// assert_eq!(codedcam::solve::method::WarmStart::Omp.name(), "omp");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            WarmStart::GapTv => "gap-tv",
            WarmStart::GapTv3 => "gap-tv3",
            WarmStart::Omp => "omp",
        }
    }
}

/// What desci's warm start did.
///
/// ```
/// use codedcam::solve::method::{WarmStart, WarmStartInfo};
/// let i = WarmStartInfo { method: WarmStart::Omp, units: 4096, elapsed: std::time::Duration::ZERO };
/// assert_eq!(i.method.name(), "omp");
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct WarmStartInfo {
    /// Which warm start ran.
    pub method: WarmStart,
    /// Its iterations (GAP-TV, gap-tv3) or patches (OMP).
    pub units: usize,
    /// Its wall-clock time.
    pub elapsed: std::time::Duration,
}

impl std::str::FromStr for WarmStart {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "gap-tv" => Ok(WarmStart::GapTv),
            "gap-tv3" => Ok(WarmStart::GapTv3),
            "omp" => Ok(WarmStart::Omp),
            _ => Err(Error::param(
                "warm-start",
                format!("unknown warm start '{s}'; expected gap-tv, gap-tv3 or omp"),
            )),
        }
    }
}

/// Which noise-level schedule the iterative priors run.
///
/// ```
/// use codedcam::solve::method::Preset;
/// assert_eq!("paper".parse::<Preset>().unwrap(), Preset::Paper);
/// assert_eq!(Preset::default(), Preset::Fast);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Preset {
    /// codedcam's schedule: seconds to a minute per 256 × 256 × 8 coded image on two cores.
    #[default]
    Fast,
    /// The published schedule (DeSCI: GAP-TV 100 iterations, then σ = 100, 50, 25, 12, 6 grey levels with
    /// 60 iterations each, block matching every 20): tens of minutes per coded image.
    Paper,
}

impl std::str::FromStr for Preset {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "fast" => Ok(Preset::Fast),
            "paper" => Ok(Preset::Paper),
            _ => Err(Error::param(
                "preset",
                format!("unknown preset '{s}'; expected fast or paper"),
            )),
        }
    }
}

impl Solver {
    /// Every method, in the command line's order.
    pub const ALL: [Solver; 8] = [
        Solver::Omp,
        Solver::GapTv,
        Solver::ThinOut,
        Solver::FlexibleVoxels,
        Solver::P2c2,
        Solver::GapTv3,
        Solver::Desci,
        Solver::PnpDict,
    ];

    /// The kebab-case name used on the command line and in Python.
    ///
    /// ```
    /// assert_eq!(codedcam::solve::method::Solver::P2c2.name(), "p2c2");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            Solver::Omp => "omp",
            Solver::GapTv => "gap-tv",
            Solver::ThinOut => "thin-out",
            Solver::FlexibleVoxels => "flexible-voxels",
            Solver::P2c2 => "p2c2",
            Solver::GapTv3 => "gap-tv3",
            Solver::Desci => "desci",
            Solver::PnpDict => "pnp-dict",
        }
    }

    /// Whether the method reconstructs a tile of an image exactly as it does the whole image (with a halo of
    /// `M − 1` pixels, see [`patch_sparse::reconstruct_tile`]): only OMP, whose patches are solved one by one.
    /// GAP-TV and P2C2 couple every pixel (total variation, wavelets, optical flow); thin-out and flexible
    /// voxels interpolate over the mask's lattice.
    ///
    /// ```
    /// use codedcam::solve::method::Solver;
    /// assert!(Solver::Omp.is_local() && !Solver::GapTv.is_local());
    /// ```
    pub fn is_local(self) -> bool {
        self == Solver::Omp
    }

    /// Whether the method always needs a dictionary (desci needs one too with the OMP warm start:
    /// [`SolverOptions::needs_dictionary`]).
    ///
    /// ```
    /// assert!(codedcam::solve::method::Solver::PnpDict.needs_dictionary());
    /// ```
    pub fn needs_dictionary(self) -> bool {
        matches!(self, Solver::Omp | Solver::PnpDict)
    }
}

impl std::fmt::Display for Solver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Solver {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Solver::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Solver::ALL.iter().map(|k| k.name()).collect();
                Error::param(
                    "solver",
                    format!("unknown solver '{s}'; expected one of {}", names.join(", ")),
                )
            })
    }
}

/// The settings a front end exposes, with the command line's defaults.
///
/// ```
/// let o = codedcam::solve::method::SolverOptions::default();
/// assert_eq!((o.omp.sparsity, o.omp.tolerance, o.omp.stride, o.clip), (10, 1e-3, 1, true));
/// assert_eq!(o.gap_tv().iterations, 50);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SolverOptions {
    /// OMP (and desci's OMP warm start): sparsity, tolerance and stride.
    pub omp: OmpSettings,
    /// GAP-TV: iterations [default: [`GapTvParams`]'s].
    pub iterations: Option<usize>,
    /// GAP-TV: TV weight at the first iteration [default 0.4]; alone, it is also the last iteration's.
    pub tv_weight: Option<f32>,
    /// GAP-TV: TV weight at the last iteration (geometric schedule) [default 0.2, or `tv_weight`].
    pub tv_weight_final: Option<f32>,
    /// gap-tv3: the temporal weight `w_t` of spatio-temporal TV [default 1].
    pub temporal_weight: Option<f32>,
    /// desci: the schedule preset.
    pub preset: Preset,
    /// desci: the warm start.
    pub warm_start: WarmStart,
    /// desci: a schedule of its own (noise level in 8-bit grey levels, iterations), replacing the preset's.
    pub schedule: Option<Vec<(f32, usize)>>,
    /// Worker threads (`None`: the current rayon pool); the result is the same for any number.
    pub threads: Option<usize>,
    /// Clip the estimate to the valid video range `[0, 1]`.
    pub clip: bool,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            omp: OmpSettings::default(),
            iterations: None,
            tv_weight: None,
            tv_weight_final: None,
            temporal_weight: None,
            preset: Preset::Fast,
            warm_start: WarmStart::GapTv,
            schedule: None,
            threads: None,
            clip: true,
        }
    }
}

impl SolverOptions {
    /// Whether `solver` with these options needs a dictionary: OMP, pnp-dict, and desci warm-started from OMP.
    ///
    /// ```
    /// use codedcam::solve::method::{Solver, SolverOptions, WarmStart};
    /// let o = SolverOptions { warm_start: WarmStart::Omp, ..Default::default() };
    /// assert!(o.needs_dictionary(Solver::Desci) && o.needs_dictionary(Solver::Omp));
    /// assert!(!SolverOptions::default().needs_dictionary(Solver::Desci));
    /// ```
    pub fn needs_dictionary(&self, solver: Solver) -> bool {
        solver.needs_dictionary() || (solver == Solver::Desci && self.warm_start == WarmStart::Omp)
    }

    /// The OMP parameters.
    ///
    /// ```
    /// use codedcam::solve::{method::SolverOptions, OmpSettings};
    /// let o = SolverOptions { omp: OmpSettings { stride: 2, ..Default::default() }, ..Default::default() };
    /// assert_eq!(o.patch_sparse().stride, 2);
    /// ```
    pub fn patch_sparse(&self) -> PatchSparseParams {
        PatchSparseParams {
            threads: self.threads,
            ..self.omp.params()
        }
    }

    /// The GAP-TV parameters: a lone `tv_weight` fixes both ends of the schedule.
    ///
    /// ```
    /// let p = codedcam::solve::method::SolverOptions { tv_weight: Some(0.3), ..Default::default() }.gap_tv();
    /// assert_eq!((p.tv_weight, p.tv_weight_final), (0.3, 0.3));
    /// ```
    pub fn gap_tv(&self) -> GapTvParams {
        let mut params = GapTvParams {
            threads: self.threads,
            ..GapTvParams::default()
        };
        if let Some(n) = self.iterations {
            params.iterations = n;
        }
        if let Some(wt) = self.tv_weight {
            params.tv_weight = wt;
            params.tv_weight_final = wt;
        }
        if let Some(wt) = self.tv_weight_final {
            params.tv_weight_final = wt;
        }
        params
    }

    /// gap-tv3's schedule and spatio-temporal TV: GAP-TV's iterations and geometric weight schedule (the TV
    /// weight is the noise level of each iteration), with temporal weight `w_t`.
    ///
    /// ```
    /// let (p, wt, iters) = codedcam::solve::method::SolverOptions::default().gap_tv3();
    /// assert_eq!((wt, iters, p.iterations()), (1.0, 5, 50));
    /// ```
    pub fn gap_tv3(&self) -> (PnpParams, f32, usize) {
        let g = self.gap_tv();
        let stages = (0..g.iterations)
            .map(|i| Stage {
                sigma: g.weight_at(i),
                iterations: 1,
            })
            .collect();
        let params = PnpParams {
            stages,
            clip: self.clip,
            ..PnpParams::default()
        };
        (params, self.temporal_weight.unwrap_or(1.0), g.tv_iterations)
    }

    /// desci's warm start, schedule and prior.
    ///
    /// ```
    /// use codedcam::solve::method::{Preset, SolverOptions};
    /// let (warm, pnp, prior) = SolverOptions::default().desci();
    /// assert_eq!(warm.iterations, 50);
    /// assert!(pnp.iterations() > 10);
    /// let (warm, pnp, prior) = SolverOptions { preset: Preset::Paper, ..Default::default() }.desci();
    /// assert_eq!((warm.iterations, pnp.iterations(), prior.rematch), (100, 300, 20));
    /// ```
    pub fn desci(&self) -> (GapTvParams, PnpParams, LowRankParams) {
        let (mut warm, sched, prior) = match self.preset {
            Preset::Fast => (
                GapTvParams::default(),
                DESCI_FAST_SCHEDULE.to_vec(),
                LowRankParams::default(),
            ),
            Preset::Paper => (
                GapTvParams {
                    iterations: 100,
                    tv_weight: 0.07,
                    tv_weight_final: 0.07,
                    tv_iterations: 5,
                    denoiser: gap_tv::TvDenoiser::Clipping,
                    ..GapTvParams::default()
                },
                [(100.0, 60), (50.0, 60), (25.0, 60), (12.0, 60), (6.0, 60)].to_vec(),
                LowRankParams::paper(),
            ),
        };
        warm.threads = self.threads;
        (warm, self.grey_schedule(&sched), prior)
    }

    /// The PnP parameters of a schedule in 8-bit grey levels (`schedule` when given, else `default`).
    fn grey_schedule(&self, default: &[(f32, usize)]) -> PnpParams {
        PnpParams {
            stages: self
                .schedule
                .as_deref()
                .unwrap_or(default)
                .iter()
                .map(|&(grey, iterations)| Stage {
                    sigma: grey / 255.0,
                    iterations,
                })
                .collect(),
            clip: self.clip,
            ..PnpParams::default()
        }
    }

    /// pnp-dict's schedule: [`PNP_DICT_SCHEDULE`] or `schedule`, in the video's units.
    ///
    /// ```
    /// let p = codedcam::solve::method::SolverOptions::default().pnp_dict();
    /// assert_eq!(p.iterations(), 15);
    /// ```
    pub fn pnp_dict(&self) -> PnpParams {
        self.grey_schedule(&PNP_DICT_SCHEDULE)
    }

    /// Checks the settings of `solver` before any work.
    ///
    /// ```
    /// use codedcam::solve::method::{Solver, SolverOptions};
    /// let o = SolverOptions { omp: codedcam::solve::OmpSettings { sparsity: 0, ..Default::default() }, ..Default::default() };
    /// assert!(o.validate(Solver::Omp).is_err());
    /// assert!(o.validate(Solver::GapTv).is_ok());
    /// ```
    pub fn validate(&self, solver: Solver) -> Result<()> {
        if self.threads == Some(0) {
            return Err(Error::param("threads", "must be at least 1 (or unset)"));
        }
        match solver {
            Solver::Omp => self.patch_sparse().validate().map(|_| ()),
            Solver::GapTv => self.gap_tv().validate().map(|_| ()),
            Solver::ThinOut | Solver::FlexibleVoxels | Solver::P2c2 => Ok(()),
            Solver::GapTv3 => {
                self.gap_tv().validate()?;
                let wt = self.temporal_weight.unwrap_or(1.0);
                if !(wt.is_finite() && (0.0..=100.0).contains(&wt)) {
                    return Err(Error::param(
                        "temporal-weight",
                        format!("the temporal TV weight must lie in [0, 100], got {wt}"),
                    ));
                }
                self.gap_tv3().0.validate()
            }
            Solver::Desci | Solver::PnpDict => {
                let pnp = if solver == Solver::Desci {
                    let (warm, pnp, prior) = self.desci();
                    warm.validate()?;
                    prior.validate()?;
                    if self.warm_start == WarmStart::Omp {
                        self.patch_sparse().validate()?;
                    }
                    pnp
                } else {
                    self.patch_sparse().validate()?;
                    self.pnp_dict()
                };
                for &(grey, n) in self.schedule.iter().flatten() {
                    if !(grey.is_finite() && grey > 0.0 && grey <= 255.0) || n == 0 || n > 10_000 {
                        return Err(Error::param(
                            "schedule",
                            format!(
                                "each stage is GREY:ITERATIONS with 0 < GREY <= 255 (8-bit grey levels) and \
                                 1..=10000 iterations, got {grey}:{n}"
                            ),
                        ));
                    }
                }
                pnp.validate()
            }
        }
    }
}

/// Whether `solver` can reconstruct a tile of an image on its own (see [`Solver::is_local`]); the error says
/// why not.
///
/// ```
/// use codedcam::solve::method::{check_tiling, Solver};
/// assert!(check_tiling(Solver::Omp).is_ok());
/// assert!(check_tiling(Solver::GapTv).unwrap_err().to_string().contains("whole images"));
/// ```
pub fn check_tiling(solver: Solver) -> Result<()> {
    if solver.is_local() {
        return Ok(());
    }
    Err(Error::param(
        "tile",
        format!(
            "{solver} couples every pixel of the image (only omp reconstructs a tile exactly as the whole \
             image); reconstruct whole images with it"
        ),
    ))
}

/// Progress of a running reconstruction.
///
/// ```
/// let p = codedcam::solve::method::SolverProgress { done: 3, total: 10, stage: "OMP" };
/// assert!(p.done <= p.total);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SolverProgress {
    /// Units done (patches for OMP, iterations otherwise).
    pub done: usize,
    /// Units in all (0 when unknown).
    pub total: usize,
    /// What is running.
    pub stage: &'static str,
}

/// What a method reported.
#[derive(Debug, Clone, PartialEq)]
pub enum SolverInfo {
    /// OMP.
    Omp(PatchSparseInfo),
    /// GAP-TV.
    GapTv(GapTvInfo),
    /// Thin-out.
    ThinOut(ThinOutInfo),
    /// Flexible voxels.
    FlexibleVoxels(FlexibleVoxelsInfo),
    /// P2C2.
    P2c2(Box<P2c2Info>),
    /// gap-tv3.
    GapTv3(PnpInfo),
    /// desci: the warm start and the low-rank stage.
    Desci(WarmStartInfo, PnpInfo),
    /// pnp-dict: the OMP warm start and the dictionary-prior stage.
    PnpDict(WarmStartInfo, PnpInfo),
}

/// desci's fast schedule: (noise level in 8-bit grey levels, iterations), after a GAP-TV warm start; chosen
/// on synthetic scenes through a CACTI shifting mask (see the README), never on the benchmark scenes.
pub const DESCI_FAST_SCHEDULE: [(f32, usize); 4] = [(25.0, 10), (12.0, 10), (6.0, 10), (3.0, 10)];

/// pnp-dict's schedule: (noise level in 8-bit grey levels, iterations) after the OMP warm start, which is
/// already close, so it starts low; chosen on built-in synthetic scenes (seeds below 100) through pixel-bump
/// masks, never on the benchmark scenes.
pub const PNP_DICT_SCHEDULE: [(f32, usize); 3] = [(6.0, 5), (3.0, 5), (1.5, 5)];

/// Observer of [`SolverProgress`]; called from worker threads.
pub type SolverObserver<'a> = &'a (dyn Fn(SolverProgress) + Sync);

/// Reconstructs a video `(T, H, W)` from a coded image `(H, W)` and its mask with `solver`; `dict` is
/// OMP's dictionary (the caller picks a default, e.g. the built-in one for the mask's `T`). With `tile`,
/// `mask` and `coded` are one tile of a larger image (see [`patch_sparse::reconstruct_tile`]); only local
/// methods ([`Solver::is_local`]) accept one. The estimate is clipped to `[0, 1]` when `options.clip`.
///
/// ```
/// use codedcam::sensing::Mask;
/// use codedcam::solve::method::{reconstruct, Solver, SolverOptions};
/// use codedcam::solve::patch_sparse::Tile;
/// let mask = Mask::Binary(ndarray::Array3::ones((2, 6, 6)));
/// let coded = ndarray::Array2::<f32>::zeros((6, 6));
/// let tile = Tile { origin: (0, 0), image: (12, 12) };
/// let e = reconstruct(Solver::GapTv, &mask, coded.view(), None, &SolverOptions::default(), Some(&tile), None)
///     .unwrap_err();
/// assert!(e.to_string().contains("whole"));
/// let e = reconstruct(Solver::Omp, &mask, coded.view(), None, &SolverOptions::default(), None, None)
///     .unwrap_err();
/// assert!(e.to_string().contains("dictionary"));
/// ```
pub fn reconstruct(
    solver: Solver,
    mask: &Mask,
    coded: ArrayView2<'_, f32>,
    dict: Option<&Dictionary>,
    options: &SolverOptions,
    tile: Option<&Tile>,
    observer: Option<SolverObserver<'_>>,
) -> Result<(Video, SolverInfo)> {
    options.validate(solver)?;
    if tile.is_some() {
        check_tiling(solver)?;
    }
    // The forward model every solver takes.
    let op = &mask.operator()?;
    let (video, info) = match solver {
        Solver::Omp => {
            let dict = dict
                .ok_or_else(|| Error::param("dict", "omp needs a dictionary of T x M x M atoms"))?;
            let params = options.patch_sparse();
            let obs = observer.map(|o| {
                move |p: patch_sparse::Progress| {
                    o(SolverProgress {
                        done: p.done,
                        total: p.total,
                        stage: "OMP",
                    })
                }
            });
            let obs_ref: Option<patch_sparse::Observer<'_>> = obs.as_ref().map(|f| f as _);
            let (v, info) = match tile {
                None => patch_sparse::reconstruct(op, coded, dict, &params, obs_ref)?,
                Some(t) => patch_sparse::reconstruct_tile(op, coded, dict, &params, t, obs_ref)?,
            };
            (v, SolverInfo::Omp(info))
        }
        Solver::GapTv => {
            let params = options.gap_tv();
            let obs = observer.map(|o| {
                move |r: gap_tv::IterationReport| {
                    o(SolverProgress {
                        done: r.iteration,
                        total: r.iterations,
                        stage: "GAP-TV",
                    })
                }
            });
            let obs_ref: Option<&(dyn Fn(gap_tv::IterationReport) + Sync)> =
                obs.as_ref().map(|f| f as _);
            let (v, info) = gap_tv::reconstruct(op, coded, &params, obs_ref)?;
            (v, SolverInfo::GapTv(info))
        }
        Solver::ThinOut => {
            let (v, info) = thin_out::reconstruct(op, coded, &ThinOutParams::default())?;
            (v, SolverInfo::ThinOut(info))
        }
        Solver::FlexibleVoxels => {
            let (v, info) = fv::reconstruct(op, coded, &FlexibleVoxelsParams::default())?;
            (v, SolverInfo::FlexibleVoxels(info))
        }
        Solver::P2c2 => {
            let mut obs = |p: &p2c2::P2c2Progress| {
                if let Some(o) = observer {
                    o(SolverProgress {
                        done: p.iteration,
                        total: p.iterations,
                        stage: match p.stage {
                            p2c2::P2c2Stage::A => "P2C2 stage A",
                            p2c2::P2c2Stage::C { .. } => "P2C2 stage C",
                        },
                    })
                }
            };
            let (v, info) = p2c2::reconstruct_with(op, coded, &P2c2Params::default(), &mut obs)?;
            (v, SolverInfo::P2c2(Box::new(info)))
        }
        Solver::GapTv3 => {
            let (params, wt, tv_iter) = options.gap_tv3();
            let mut prior = Tv3Denoiser::new(wt, tv_iter);
            let run = || -> Result<(Video, PnpInfo)> {
                let obs = |r: &pnp::PnpReport| {
                    if let Some(o) = observer {
                        o(SolverProgress {
                            done: r.iteration,
                            total: r.iterations,
                            stage: "GAP-TV3",
                        });
                    }
                    std::ops::ControlFlow::Continue(())
                };
                pnp::reconstruct(op, coded, &mut prior, &params, None, Some(&obs))
            };
            let (v, info) = with_threads(options.threads, run)??;
            (v, SolverInfo::GapTv3(info))
        }
        Solver::Desci | Solver::PnpDict => {
            let (warm, params, warm_start, stage) = if solver == Solver::Desci {
                let (warm, params, _) = options.desci();
                (warm, params, options.warm_start, "DeSCI low-rank")
            } else {
                let (warm, _, _) = options.desci();
                (warm, options.pnp_dict(), WarmStart::Omp, "dictionary prior")
            };
            let warm_dict = match warm_start {
                WarmStart::Omp => Some(dict.ok_or_else(|| {
                    Error::param(
                        "dict",
                        format!(
                            "{solver} with the OMP warm start needs a dictionary of T x M x M atoms"
                        ),
                    )
                })?),
                _ => None,
            };
            let mut prior: Box<dyn Denoiser> = match warm_dict {
                Some(d) if solver == Solver::PnpDict => {
                    Box::new(DictDenoiser::new(d.clone(), options.omp.stride)?)
                }
                _ => Box::new(LowRankDenoiser::new(options.desci().2)?),
            };
            let options = SolverOptions {
                warm_start,
                ..options.clone()
            };
            let run = || -> Result<(Video, WarmStartInfo, PnpInfo)> {
                let rest = params.iterations();
                let (start, warm_info) =
                    warm_start_video(op, coded, &warm, warm_dict, &options, rest, observer)?;
                let done = warm_info.units;
                let obs = |r: &pnp::PnpReport| {
                    if let Some(o) = observer {
                        o(SolverProgress {
                            done: done + r.iteration,
                            total: done + rest,
                            stage,
                        });
                    }
                    std::ops::ControlFlow::Continue(())
                };
                let (v, info) = pnp::reconstruct(
                    op,
                    coded,
                    prior.as_mut(),
                    &params,
                    Some(start.view()),
                    Some(&obs),
                )?;
                Ok((v, warm_info, info))
            };
            let (v, warm_info, info) = with_threads(options.threads, run)??;
            if solver == Solver::Desci {
                (v, SolverInfo::Desci(warm_info, info))
            } else {
                (v, SolverInfo::PnpDict(warm_info, info))
            }
        }
    };
    let mut video = video;
    if options.clip {
        video.mapv_inplace(|v| v.clamp(0.0, 1.0));
    }
    Ok((video, info))
}

/// The warm start of desci and pnp-dict (run inside the command's pool): GAP-TV, gap-tv3 or OMP over `dict`. Its progress is
/// reported in its own units (iterations, or patches for OMP), out of those units plus the `rest` iterations of
/// the low-rank stage that follows.
fn warm_start_video(
    op: &crate::sensing::CodedExposure,
    coded: ArrayView2<'_, f32>,
    warm: &GapTvParams,
    dict: Option<&Dictionary>,
    options: &SolverOptions,
    rest: usize,
    observer: Option<SolverObserver<'_>>,
) -> Result<(Video, WarmStartInfo)> {
    let info = |method, units, elapsed| WarmStartInfo {
        method,
        units,
        elapsed,
    };
    match options.warm_start {
        WarmStart::GapTv => {
            let obs = |r: gap_tv::IterationReport| {
                if let Some(o) = observer {
                    o(SolverProgress {
                        done: r.iteration,
                        total: r.iterations + rest,
                        stage: "GAP-TV warm start",
                    });
                }
            };
            let params = GapTvParams {
                threads: None,
                ..warm.clone()
            };
            let (v, i) = gap_tv::reconstruct(op, coded, &params, Some(&obs))?;
            Ok((v, info(WarmStart::GapTv, i.iterations, i.elapsed)))
        }
        WarmStart::GapTv3 => {
            let (p3, wt, tv_iter) = SolverOptions {
                iterations: Some(warm.iterations),
                ..options.clone()
            }
            .gap_tv3();
            let obs = |r: &pnp::PnpReport| {
                if let Some(o) = observer {
                    o(SolverProgress {
                        done: r.iteration,
                        total: r.iterations + rest,
                        stage: "gap-tv3 warm start",
                    });
                }
                std::ops::ControlFlow::Continue(())
            };
            let mut tv3 = Tv3Denoiser::new(wt, tv_iter);
            let (v, i) = pnp::reconstruct(op, coded, &mut tv3, &p3, None, Some(&obs))?;
            Ok((v, info(WarmStart::GapTv3, i.iterations, i.elapsed)))
        }
        WarmStart::Omp => {
            let dict =
                dict.ok_or_else(|| Error::param("dict", "the OMP warm start needs a dictionary"))?;
            let params = PatchSparseParams {
                threads: None,
                ..options.patch_sparse()
            };
            let obs = |p: patch_sparse::Progress| {
                if let Some(o) = observer {
                    o(SolverProgress {
                        done: p.done,
                        total: p.total + rest,
                        stage: "OMP warm start",
                    });
                }
            };
            let (v, i) = patch_sparse::reconstruct(op, coded, dict, &params, Some(&obs))?;
            Ok((v, info(WarmStart::Omp, i.patches, i.elapsed)))
        }
    }
}
