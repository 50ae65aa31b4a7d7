//! # codedcam
//!
//! High-speed video from a single pixel-wise coded-exposure photograph, after Liu, Gu, Hitomi, Gupta,
//! Mitsunaga and Nayar, "Efficient Space-Time Sampling with Pixel-wise Coded Exposure for High Speed
//! Imaging" (TPAMI 2014).
//!
//! The data flow is
//!
//! ```text
//! video (T,H,W) --Shutter--> mask S (T,H,W) --CodedExposure (+ NoiseModel, Adc)--> coded image I (H,W)
//! ```
//!
//! * [`baseline`]: the comparison baselines (thin-out, flexible voxels, P2C2);
//! * [`shutter`]: the paper's six sampling functions and the hardware-constraint checker;
//! * [`sensing`]: the coded-exposure operator (Eq. 1), sensor noise and the ADC;
//! * [`colour`]: the Bayer colour filter array, colour capture, demosaicking and colour reconstruction;
//! * [`experiment`]: the paper's studies as data (configurations, cells, rows, tables);
//! * [`dict`]: dictionaries (analytic DCT, Haar, random; K-SVD training) and training-patch sampling;
//! * [`sparse`]: orthogonal matching pursuit (plain Cholesky OMP and Batch-OMP);
//! * [`metric`]: PSNR, SSIM and the paper's normalised RMSE;
//! * [`patch`]: the patch grid, patch extraction and overlap averaging;
//! * [`solve`]: reconstruction (the paper's per-patch sparse coding, GAP-TV);
//! * [`prototype`]: modulator patterns, calibration from captured frames, and optics characterisation;
//! * [`video`]: the array conventions shared by everything;
//! * [`cpu`]: the processor features the SIMD kernels use, detected once, the kernel choice, the FMA peak;
//! * [`parallel`]: the thread pool a command builds once for all its calls.
//!
//! The library never prints; long-running work reports through callbacks.
//!

pub mod baseline;
pub mod colour;
pub mod cpu;
pub mod dict;
pub mod error;
pub mod experiment;
pub mod metric;
pub mod parallel;
pub mod patch;
pub mod prototype;
pub mod scene;
pub mod sensing;
pub mod shutter;
pub mod solve;
pub mod sparse;
pub mod video;

pub use error::{Error, Result};
