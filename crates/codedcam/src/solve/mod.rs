//! Reconstruction of a video from one coded image.
//!
//! * [`patch_sparse`]: the paper's method (Eq. 3), per-patch OMP through `A_p = S_p·D` and overlap averaging;
//! * [`gap_tv`]: GAP-TV (Yuan 2016), the standard optimisation baseline of video snapshot compressive imaging;
//! * [`method`]: every method behind one call, with the front ends' parameters and defaults;
//! * [`tv`]: the total-variation denoisers GAP-TV uses;
//! * [`prior`]: priors as denoisers (2D and spatio-temporal TV, the nonlocal low-rank prior of DeSCI);
//! * [`pnp`]: plug-and-play GAP and ADMM, which combine the operator with any prior;
//! * [`mod@bench`]: the reconstruction benchmark behind `codedcam bench reconstruct`.
//!
//! Every solver takes a parameters struct (with `Default`, validated before any work), returns an info struct,
//! reports progress through an optional `Sync` observer and never prints.

pub mod bench;
pub mod gap_tv;
pub mod method;
pub mod patch_sparse;
pub mod pnp;
pub mod prior;
pub mod tv;

pub use gap_tv::{GapTvInfo, GapTvParams, IterationReport, TvDenoiser};
pub use patch_sparse::{
    NeverOpen, OmpSettings, PatchSparseInfo, PatchSparseParams, Progress, SensingPath, StopRule,
    Tolerance, ValidPatchSparseParams,
};
