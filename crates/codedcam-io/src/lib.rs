//! # codedcam-io
//!
//! File formats for [codedcam]: read videos, shutter masks and coded images from NumPy `.npy`,
//! folders of PNG frames, single PNG images, MATLAB v5 `.mat` files, MATLAB v7.3 `.mat` files (with the
//! cargo feature `hdf5`), multi-page TIFF stacks and (with the cargo feature `ffmpeg`) video files; write
//! `.npy`, TIFF stacks, PNG frames, single PNGs and animated GIFs.
//!
//! Every reader returns an [`Array`] in the element type of the file; the loaders [`load_video`],
//! [`load_mask`] and [`load_coded`] convert it to the library's types ([`codedcam::video::Video`],
//! [`codedcam::video::BinaryMask`], [`codedcam::video::CodedImage`]) following its conventions: `(T, H, W)`
//! row-major, MATLAB's `(H, W, T)` transposed, integer video divided by its type's maximum.
//!
//! Every writer writes a temporary file (or folder) beside its target and renames it into place
//! ([`atomic`]), so a failure never leaves a half-written output. Every error names its file ([`Error`]).
//!
//! ## Features and dependencies
//!
//! * `ffmpeg` (off by default): video files through `ffmpeg-next` 9, built against the system's FFmpeg
//!   libraries (5.1 or later; on Debian `apt-get install libavcodec-dev libavformat-dev libavutil-dev
//!   libswscale-dev libavdevice-dev libavfilter-dev pkg-config clang`; the tests also use the `ffmpeg` command).
//! * `hdf5` (off by default): MATLAB v7.3 `.mat` files (HDF5) through `hdf5-metno` 0.15, built against the
//!   system's HDF5 library (1.10 or later; on Debian `apt-get install libhdf5-dev`). Without it a v7.3 file
//!   is an error naming the feature. See [`mat`] for the layout and why a binding rather than a pure-Rust
//!   reader.
//! * `tiff` (image-rs) decodes and encodes TIFF stacks ([`tiff_stack`]).
//! * `npyz` parses `.npy` headers; `png` and `gif` encode and decode images; `flate2` inflates MATLAB's
//!   compressed elements (the `matfile` crate was evaluated and not used, see [`mat`]); `tempfile` makes the
//!   temporary files of atomic writes.
//! * [`report`]: run records (`run.json`, with `serde` / `serde_json`) and the self-contained HTML report
//!   (`base64` for its inline images, `pulldown-cmark` for the studies' Markdown, `csv` for their tables).
//!
//! ```
//! let dir = tempfile::tempdir().unwrap();
//! let p = dir.path().join("video.npy");
//! let v = ndarray::Array3::<f32>::from_elem((8, 4, 4), 0.25);
//! codedcam_io::save_npy(&p, &v).unwrap();
//! assert_eq!(codedcam_io::load_video(&p, None).unwrap(), v);
//! ```

#![deny(missing_docs)]

pub mod array;
pub mod atomic;
pub mod builtin;
pub mod colour;
pub mod error;
#[cfg(feature = "ffmpeg")]
pub mod ffmpeg;
pub mod gif;
pub mod inputs;
pub mod mat;
mod mat73;
pub mod npy;
pub mod png_frames;
pub mod report;
pub mod study;
pub mod tiff_stack;

pub use array::{limits, Array, DType, Element, Scale};
pub use error::{Error, ErrorKind, Result};
pub use png_frames::BitDepth;

use error::{parameter, unsupported};
use ndarray::{Array2, Array3, ArrayBase, ArrayView2, ArrayView3, Data, Dimension};
use std::path::Path;

/// The file formats recognised by [`load_array`].
///
/// ```
/// use codedcam_io::Format;
/// assert_eq!(Format::of("a/b/orig.npy"), Some(Format::Npy));
/// assert_eq!(Format::of("clip.MP4"), Some(Format::Video));
/// assert_eq!(Format::of("notes.txt"), None);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// A folder of PNG frames.
    PngFolder,
    /// A single PNG image.
    Png,
    /// NumPy `.npy`.
    Npy,
    /// MATLAB `.mat` (v5; v7.3 with the feature `hdf5`).
    Mat,
    /// A TIFF file: one page or a multi-page stack (`tif`, `tiff`).
    Tiff,
    /// An animated (or still) GIF, read as a video (see [`gif::read_gif`]).
    Gif,
    /// A video file read through FFmpeg (`mp4 avi mov mkv webm m4v mpg mpeg`).
    Video,
}

impl Format {
    /// The format of a path: a folder is a PNG folder; otherwise by extension (case-insensitive).
    ///
    /// ```
    /// assert_eq!(codedcam_io::Format::of("mask.mat"), Some(codedcam_io::Format::Mat));
    /// ```
    pub fn of(path: impl AsRef<Path>) -> Option<Format> {
        let path = path.as_ref();
        if path.is_dir() {
            return Some(Format::PngFolder);
        }
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "npy" => Some(Format::Npy),
            "mat" => Some(Format::Mat),
            "png" => Some(Format::Png),
            "tif" | "tiff" => Some(Format::Tiff),
            "gif" => Some(Format::Gif),
            "mp4" | "avi" | "mov" | "mkv" | "webm" | "m4v" | "mpg" | "mpeg" => Some(Format::Video),
            _ => None,
        }
    }
}

/// What a loader wants, to choose a `.mat` variable when none is named.
#[derive(Clone, Copy)]
enum Want {
    Any,
    Rank(usize),
}

/// Refuses an input that is not a regular file (or, for a PNG folder, a folder): a device such as
/// `/dev/zero`, a pipe or a socket, also behind a symbolic link, would be read without end.
pub(crate) fn require_regular(path: &Path) -> Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() || m.is_dir() => Ok(()),
        Ok(_) => Err(unsupported(
            path,
            "not a regular file (a device, a pipe or a socket, perhaps behind a symbolic link); inputs must be \
             regular files or folders of PNG frames",
        )),
        Err(e) => Err(Error::io(path, "cannot open", e)),
    }
}

/// Reads a file as an [`Array`]; the flag says whether it stores booleans (npy `|b1`, MATLAB logical).
fn read_any(path: &Path, var: Option<&str>, want: Want) -> Result<(Array, Format, bool)> {
    let format = Format::of(path).ok_or_else(|| {
        if !path.exists() {
            Error::io(path, "cannot open", std::io::Error::from(std::io::ErrorKind::NotFound))
        } else {
            unsupported(
                path,
                "unknown file type; expected a folder of PNG frames, .npy, .mat, .png, .tif, .gif, or a video \
                 file (mp4, avi, mov, ...)",
            )
        }
    })?;
    if var.is_some() && format != Format::Mat {
        return Err(parameter(
            path,
            "a variable name applies only to .mat files",
        ));
    }
    require_regular(path)?;
    let mut logical = false;
    let a = match format {
        Format::PngFolder => png_frames::read_frames(path)?,
        Format::Png => png_frames::read_png(path)?,
        Format::Npy => {
            let (a, is_bool) = npy::read_typed(path)?;
            logical = is_bool;
            a
        }
        Format::Mat => {
            let (a, is_logical) = read_mat(path, var, want)?;
            logical = is_logical;
            a
        }
        Format::Tiff => tiff_stack::read_tiff(path)?,
        Format::Gif => gif::read_gif(path)?,
        Format::Video => read_video_file(path)?,
    };
    Ok((a, format, logical))
}

#[cfg(feature = "ffmpeg")]
fn read_video_file(path: &Path) -> Result<Array> {
    ffmpeg::read_video(path)
}

#[cfg(not(feature = "ffmpeg"))]
fn read_video_file(path: &Path) -> Result<Array> {
    Err(unsupported(
        path,
        "reading video files needs codedcam-io built with the `ffmpeg` feature; \
         alternatively convert to PNG frames (ffmpeg -i clip.mp4 frames/%05d.png)",
    ))
}

fn read_mat(path: &Path, var: Option<&str>, want: Want) -> Result<(Array, bool)> {
    let m = mat::MatFile::open(path)?;
    let logical = |name: &str| {
        m.variables()
            .iter()
            .any(|v| v.name == name && v.class == mat::MatClass::Logical)
    };
    if let Some(name) = var {
        return Ok((m.load(name)?, logical(name)));
    }
    let vars = m.variables();
    let numeric: Vec<_> = vars.iter().filter(|v| v.class.is_numeric()).collect();
    let chosen = if numeric.len() == 1 {
        Some(numeric[0].name.clone())
    } else if let Want::Rank(r) = want {
        let fit: Vec<_> = numeric.iter().filter(|v| v.dims.len() == r).collect();
        if fit.len() == 1 {
            Some(fit[0].name.clone())
        } else {
            None
        }
    } else {
        None
    };
    if vars.is_empty() {
        return Err(parameter(
            m.path(),
            "the file holds no variables; expected a numeric array (a video, mask or coded image)",
        ));
    }
    if numeric.is_empty() {
        return Err(parameter(
            m.path(),
            format!(
                "the file holds no numeric variable (only numeric and logical arrays can be read); it holds: {}",
                m.listing()
            ),
        ));
    }
    match chosen {
        Some(name) => Ok((m.load(&name)?, logical(&name))),
        None => Err(parameter(
            m.path(),
            format!(
                "the file holds several variables; name the one to read (--var NAME). It holds: {}",
                m.listing()
            ),
        )),
    }
}

/// Reads any supported file as an [`Array`] in its stored type: a folder of PNG frames `(T, H, W)`, a PNG
/// `(H, W)`, an `.npy`, a `.mat` variable (`var`, which may be omitted when the file holds only one), or a
/// video file (feature `ffmpeg`).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("m.npy");
/// codedcam_io::save_npy(&p, &ndarray::Array3::<u8>::ones((2, 3, 3))).unwrap();
/// let a = codedcam_io::load_array(&p, None).unwrap();
/// assert_eq!((a.dtype(), a.shape()), (codedcam_io::DType::U8, &[2usize, 3, 3][..]));
/// ```
pub fn load_array(path: impl AsRef<Path>, var: Option<&str>) -> Result<Array> {
    read_any(path.as_ref(), var, Want::Any).map(|(a, _, _)| a)
}

/// Loads a video `(T, H, W)` in `f32`. The rule by stored type: 8- and 16-bit integers are divided by their
/// type's maximum (u8 by 255, u16 by 65535, i8 by 127, i16 by 32767); booleans (npy `|b1`, MATLAB
/// `logical`) read as 0 and 1; float data as it is (expected in [0, 1]); 32- and 64-bit integers are refused
/// (an [`Error::Unsupported`] saying how to convert them), since no scale fits them all and dividing by the
/// type's maximum reads them as black. NaN or infinity is an error naming the file and the index.
/// The file must hold a 3-D array; a 2-D one is an error saying so. In a `.mat` file holding several
/// variables, `var` names the one to read unless exactly one of them is 3-D.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let q = dir.path().join("big.npy");
/// codedcam_io::save_npy(&q, &ndarray::Array3::<i64>::from_elem((2, 2, 2), 7)).unwrap();
/// assert!(codedcam_io::load_video(&q, None).unwrap_err().to_string().contains("float32"));
/// let p = dir.path().join("v.npy");
/// codedcam_io::save_npy(&p, &ndarray::Array3::<u8>::from_elem((2, 2, 2), 51)).unwrap();
/// assert_eq!(codedcam_io::load_video(&p, None).unwrap()[[0, 0, 0]], 0.2);
/// ```
pub fn load_video(path: impl AsRef<Path>, var: Option<&str>) -> Result<Array3<f32>> {
    let path = path.as_ref();
    let (a, _, logical) = read_any(path, var, Want::Rank(3))?;
    if logical {
        // Booleans are dark (false, 0) and white (true, 1).
        return array::at(a.to_video(Scale::Raw), path);
    }
    if matches!(a.dtype(), DType::U32 | DType::U64 | DType::I32 | DType::I64) {
        return Err(unsupported(
            path,
            format!(
                "a video of {} values is not read: no scale fits every such file (dividing by the type's \
                 maximum would read it as black). Convert it to float32 in [0, 1] (numpy: \
                 (v / v.max()).astype('float32')) or to uint8 / uint16 (divided by 255 / 65535 on reading)",
                a.dtype()
            ),
        ));
    }
    array::at(a.to_video(Scale::TypeMax), path)
}

/// Loads a binary shutter mask `(T, H, W)` as `u8` 0/1. From `.npy` and `.mat` files the values must be
/// exactly 0 or 1 (any type, e.g. a MATLAB `single` 0/1 mask); from PNG frames (and video files) black and
/// white, 0 and 255 (or 65535); from a TIFF stack either. Any other value is an error giving its index.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("mask.npy");
/// let m = ndarray::Array3::<f32>::from_shape_fn((2, 2, 2), |(t, y, x)| ((t + y + x) % 2) as f32);
/// codedcam_io::save_npy(&p, &m).unwrap();
/// assert_eq!(codedcam_io::load_mask(&p, None).unwrap(), m.mapv(|v| v as u8));
/// ```
pub fn load_mask(path: impl AsRef<Path>, var: Option<&str>) -> Result<Array3<u8>> {
    let path = path.as_ref();
    let (a, format, _) = read_any(path, var, Want::Rank(3))?;
    let scale = match format {
        Format::PngFolder | Format::Png | Format::Gif | Format::Video => Scale::TypeMax,
        Format::Npy | Format::Mat => Scale::Raw,
        Format::Tiff => match a.to_mask(Scale::Raw) {
            Ok(m) => return Ok(m),
            // An image editor's black-and-white stack: 0 and the type's maximum.
            Err(e) => match a.to_mask(Scale::TypeMax) {
                Ok(m) if a.dtype().type_max().is_some() => return Ok(m),
                _ => return Err(e.at(path)),
            },
        },
    };
    array::at(a.to_mask(scale), path)
}

/// Loads a coded image `(H, W)` in `f32`, converted as `scale` says (coded images are in units of the sum over
/// the open sub-frames, so no single scaling fits every file: [`Scale::Raw`] keeps stored values, e.g. the
/// benchmark's `meas.npy`; `Scale::Divide(255.0)` turns its `.mat` 0..255-unit `meas` into the same units).
/// The file must hold a 2-D array or a `(1, H, W)` one.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("coded.npy");
/// codedcam_io::save_npy(&p, &ndarray::Array3::<f32>::from_elem((1, 3, 3), 4.0)).unwrap();
/// let c = codedcam_io::load_coded(&p, None, codedcam_io::Scale::Raw).unwrap();
/// assert_eq!(c.dim(), (3, 3));
/// ```
pub fn load_coded(path: impl AsRef<Path>, var: Option<&str>, scale: Scale) -> Result<Array2<f32>> {
    let path = path.as_ref();
    let (a, _, _) = read_any(path, var, Want::Rank(2))?;
    array::at(a.to_coded(scale), path)
}

/// Writes any array as `.npy` (C order, little-endian), byte-identical to `numpy.save`; atomically.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("mask.npy");
/// codedcam_io::save_npy(&p, &ndarray::Array3::<u8>::zeros((8, 4, 4))).unwrap();
/// assert_eq!(codedcam_io::load_mask(&p, None).unwrap().dim(), (8, 4, 4));
/// ```
pub fn save_npy<T: Element, S: Data<Elem = T>, D: Dimension>(
    path: impl AsRef<Path>,
    array: &ArrayBase<S, D>,
) -> Result<()> {
    npy::write(path, array)
}

/// Writes an `(H, W)` image or an `(N, H, W)` stack (a video, a mask, coded images) as a greyscale TIFF
/// in its own type, `u8`, `u16` or `f32`, one page per image; atomically (see [`tiff_stack::write_tiff`]).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("mask.tif");
/// let m = ndarray::Array3::<u8>::from_shape_fn((4, 3, 3), |(t, y, x)| ((t + y + x) % 2) as u8);
/// codedcam_io::save_tiff(&p, &m).unwrap();
/// assert_eq!(codedcam_io::load_mask(&p, None).unwrap(), m);
/// ```
pub fn save_tiff<T: tiff_stack::TiffSample, S: Data<Elem = T>, D: Dimension>(
    path: impl AsRef<Path>,
    array: &ArrayBase<S, D>,
) -> Result<()> {
    tiff_stack::write_tiff(path, array)
}

/// Writes a grey PNG of an image with values in [0, 1] (clipped), 8 or 16 bits; atomically.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("coded.png");
/// let img = ndarray::Array2::<f32>::from_elem((4, 4), 1.0);
/// codedcam_io::save_png(&p, img.view(), codedcam_io::BitDepth::Eight).unwrap();
/// assert_eq!(codedcam_io::load_coded(&p, None, codedcam_io::Scale::TypeMax).unwrap(), img);
/// ```
pub fn save_png(path: impl AsRef<Path>, image: ArrayView2<f32>, depth: BitDepth) -> Result<()> {
    png_frames::write_png(path, image, depth)
}

/// Writes an 8-bit RGB image `(H, W, 3)` as a colour PNG, exactly, atomically (see
/// [`png_frames::write_rgb_png`]).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("plot.png");
/// let img = ndarray::Array3::<u8>::from_elem((4, 6, 3), 200);
/// codedcam_io::save_rgb_png(&p, img.view()).unwrap();
/// assert_eq!(codedcam_io::load_rgb_png(&p).unwrap(), img);
/// ```
pub fn save_rgb_png(path: impl AsRef<Path>, image: ArrayView3<u8>) -> Result<()> {
    png_frames::write_rgb_png(path, image)
}

/// Reads an 8-bit RGB PNG as `(H, W, 3)`, exactly (see [`png_frames::read_rgb_png`]; the example of
/// [`save_rgb_png`]).
pub fn load_rgb_png(path: impl AsRef<Path>) -> Result<ndarray::Array3<u8>> {
    png_frames::read_rgb_png(path)
}

/// Writes a video `(T, H, W)` with values in [0, 1] (clipped) as a folder of grey PNG frames
/// `frame_00000.png`, ... (see [`png_frames::write_frames`] and [`atomic::write_dir`]).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let out = dir.path().join("frames");
/// let v = ndarray::Array3::<f32>::zeros((3, 4, 4));
/// codedcam_io::save_png_frames(&out, v.view(), codedcam_io::BitDepth::Sixteen).unwrap();
/// assert_eq!(codedcam_io::load_video(&out, None).unwrap(), v);
/// ```
pub fn save_png_frames(
    dir: impl AsRef<Path>,
    video: ArrayView3<f32>,
    depth: BitDepth,
) -> Result<()> {
    png_frames::write_frames(dir, video, depth)
}

/// Writes an animated grey GIF of one or more videos side by side (see [`gif::write_gif`]).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("quick.gif");
/// let v = ndarray::Array3::<f32>::zeros((2, 8, 8));
/// codedcam_io::save_gif(&p, &[v.view()], 12).unwrap();
/// assert!(p.exists());
/// ```
pub fn save_gif(path: impl AsRef<Path>, videos: &[ArrayView3<f32>], delay_cs: u16) -> Result<()> {
    gif::write_gif(path, videos, delay_cs)
}
