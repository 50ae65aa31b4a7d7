//! The paper's studies as data: configurations, the cells of each study, one function that runs a cell on one
//! scene and returns its row, and pure functions that turn rows into tables, plots and montages.
//!
//! Nothing here prints or touches files. [`runner`] holds the [`runner::Study`] trait the studies implement
//! and the resumable runner they share; `codedcam_io::study` keeps the rows in a study folder (long-format
//! `results.csv`, `config.toml`, resume) and renders the outputs, for the `codedcam study` command and Python.
//!
//! * [`bump_length`]: the paper's Table 1, PSNR over bump length × read noise with the pixel-bump shutter;
//! * [`sampling`]: the paper's Fig. 14, the six sampling functions × four dictionaries;
//! * [`dictionary`]: the paper's Fig. 6(b), PSNR against the number of atoms of the four representations;
//! * [`patch_size`]: the paper's Fig. 7, PSNR and reconstruction time against the patch size;
//! * [`noise`]: the paper's Fig. 8, RMSE and SSIM under read and photon noise;
//! * [`methods`]: the paper's Fig. 9, OMP against GAP-TV, flexible voxels, P2C2 and thin-out at 9×, 18×, 32×.
//!
//! ```
//! use codedcam::experiment::{builtin_scenes, OmpSettings};
//! let scenes = builtin_scenes(2, 9, 16).unwrap();
//! assert_eq!(scenes.len(), 2);
//! assert_eq!(scenes[0].video.dim(), (9, 16, 16));
//! assert!(OmpSettings::default().params().validate().is_ok());
//! ```

pub mod bump_length;
mod common;
pub mod dictionary;
pub mod methods;
pub mod noise;
pub mod patch_size;
pub mod plot;
pub mod runner;
pub mod sampling;

pub use common::{
    builtin_scenes, first_frames, montage, CellProgress, LearnSettings, Metric, Observer,
    OmpSettings, StudyScene, Table, FIRST_BUILTIN_SEED,
};
