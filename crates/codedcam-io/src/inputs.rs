//! The inputs of the front ends (the command line, the Python package), read the same way by both: videos
//! from files or built-in scenes (`scene:NAME[:TxHxW[:SEED]]`), shutter masks (binary or measured),
//! coded images (one image of an `(N, H, W)` stack), and dictionary files `(K, T, M, M)`.

use crate::error::{parameter, Error, Result};
use crate::Scale;
use codedcam::dict::Dictionary;
use codedcam::scene::{self, SceneKind};
use codedcam::sensing::Mask;
use codedcam::video::{fmt_shape, Video};
use ndarray::Array2;
use std::path::Path;

/// Size of a built-in scene when none is given: `scene:NAME` renders 36 x 256 x 256 with seed 0;
/// `scene:NAME:TxHxW` picks the size and `scene:NAME:TxHxW:SEED` the content.
pub const SCENE_DEFAULT: (usize, usize, usize) = (36, 256, 256);

/// `TxHxW` to a triple.
///
/// ```
/// assert_eq!(codedcam_io::inputs::parse_size3("9x16x20").unwrap(), (9, 16, 20));
/// assert!(codedcam_io::inputs::parse_size3("9x16").is_err());
/// ```
pub fn parse_size3(s: &str) -> std::result::Result<(usize, usize, usize), String> {
    let bad = || format!("'{s}' is not of the form TxHxW");
    let v: Vec<usize> = s
        .split('x')
        .map(|p| p.trim().parse::<usize>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| bad())?;
    match v.as_slice() {
        [t, h, w] => Ok((*t, *h, *w)),
        _ => Err(bad()),
    }
}

/// Loads a video `(T, H, W)` from a file (see [`crate::load_video`]) or renders a built-in scene written
/// `scene:NAME`, `scene:NAME:TxHxW` or `scene:NAME:TxHxW:SEED` (names: translate, rotate, zoom, occlusion,
/// deform, mix; default size [`SCENE_DEFAULT`], seed 0). Values must lie in `[0, 1]` (float data is not
/// rescaled): an error names the first one that does not.
///
/// ```
/// let v = codedcam_io::inputs::load_video_spec("scene:mix:4x16x16:1", None).unwrap();
/// assert_eq!(v.dim(), (4, 16, 16));
/// assert!(codedcam_io::inputs::load_video_spec("scene:nope", None).is_err());
/// ```
pub fn load_video_spec(spec: &str, var: Option<&str>) -> Result<Video> {
    if let Some((kind, (t, h, w), seed)) = parse_scene(spec, 1)? {
        return scene::render(kind, seed, t, h, w).map_err(|e| Error::library(spec, "", e));
    }
    let v = crate::load_video(spec, var)?;
    codedcam::video::check_unit_range("video", v.view())
        .map_err(|e| Error::library(spec, "", e))?;
    Ok(v)
}

/// Loads a colour video `(T, H, W, 3)` from a file (see [`crate::colour::load_colour_video`]) or renders a
/// built-in scene in colour, written as for [`load_video_spec`] (`scene:NAME[:TxHxW[:SEED]]`; see
/// [`codedcam::scene::Scene::render_colour`]).
///
/// ```
/// let v = codedcam_io::inputs::load_colour_video_spec("scene:mix:4x16x16:1", None).unwrap();
/// assert_eq!(v.dim(), (4, 16, 16, 3));
/// ```
pub fn load_colour_video_spec(
    spec: &str,
    var: Option<&str>,
) -> Result<codedcam::colour::ColourVideo> {
    if let Some((kind, (t, h, w), seed)) = parse_scene(spec, 3)? {
        return scene::render_colour(kind, seed, t, h, w).map_err(|e| Error::library(spec, "", e));
    }
    crate::colour::load_colour_video(spec, var)
}

/// A built-in scene named by a spec: its kind, `(T, H, W)` and seed.
type SceneSpec = (SceneKind, (usize, usize, usize), u64);

/// The scene, size and seed of a `scene:` spec (`None` for a file), its memory checked for `channels`
/// channels.
fn parse_scene(spec: &str, channels: u128) -> Result<Option<SceneSpec>> {
    let Some(rest) = spec.strip_prefix("scene:") else {
        return Ok(None);
    };
    let bad = |m: String| parameter(Path::new(spec), m);
    let mut parts = rest.splitn(3, ':');
    let name = parts.next().unwrap_or_default();
    let kind: SceneKind = name.parse().map_err(|e| Error::library(spec, "", e))?;
    let (t, h, w) = match parts.next() {
        None => SCENE_DEFAULT,
        Some(size) => {
            parse_size3(size).map_err(|e| bad(format!("{e}: expected scene:NAME:TxHxW")))?
        }
    };
    let seed = match parts.next() {
        None => 0,
        Some(s) => s
            .parse::<u64>()
            .map_err(|_| bad("expected scene:NAME:TxHxW:SEED with an integer seed".to_string()))?,
    };
    // The scene and its rendering buffers, f32.
    let bytes = [t, h, w]
        .iter()
        .fold(12u128 * channels, |acc, &d| acc.saturating_mul(d as u128));
    crate::limits::check_memory(spec, &format!("rendering a {t}x{h}x{w} scene"), bytes)?;
    Ok(Some((kind, (t, h, w), seed)))
}

/// Loads a shutter mask `(T, H, W)`: binary when every value is 0 or 1 (or, from PNG frames, black and
/// white), otherwise measured, with values in `[0, 1]` (see [`Mask::classify`]).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("m.npy");
/// codedcam_io::save_npy(&p, &ndarray::Array3::<f32>::from_elem((2, 3, 3), 0.5)).unwrap();
/// let m = codedcam_io::inputs::load_any_mask(&p, None).unwrap();
/// assert!(matches!(m, codedcam::sensing::Mask::Real(_)));
/// ```
pub fn load_any_mask(path: impl AsRef<Path>, var: Option<&str>) -> Result<Mask> {
    let path = path.as_ref();
    let raw = crate::load_array(path, var)?;
    // A 0/1 uint8 (or bool) mask is binary as it is: no f32 copy to classify.
    let raw = match raw {
        crate::Array::U8(m)
            if m.ndim() == 3
                && !m.is_empty()
                && codedcam::video::first_where(m.view(), |v| v > 1).is_none() =>
        {
            let m = m
                .into_dimensionality::<ndarray::Ix3>()
                .expect("checked 3-D");
            return Ok(Mask::Binary(m));
        }
        other => other,
    };
    let raw = raw.to_f32(Scale::Raw);
    if raw.ndim() != 3 {
        return Err(parameter(
            path,
            format!(
                "a mask must be a 3-D (T, H, W) array, this one has shape {}",
                fmt_shape(raw.shape())
            ),
        ));
    }
    let raw = raw
        .into_dimensionality::<ndarray::Ix3>()
        .expect("checked 3-D");
    if codedcam::video::first_where(raw.view(), |v| v != 0.0 && v != 1.0).is_some() {
        // PNG frames of a binary mask are stored 0/255: the mask loader reads those.
        if let Ok(m) = crate::load_mask(path, var) {
            return Ok(Mask::Binary(m));
        }
    }
    Mask::classify(raw).map_err(|e| Error::library(path, "", e))
}

/// Loads one coded image `(H, W)` in `f32` (stored values, no scaling) from a file holding an image
/// `(H, W)` or a stack `(N, H, W)`: `index` picks an image of a stack (it may be omitted when the stack
/// holds one image; 0 is accepted for a single image).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("stack.npy");
/// codedcam_io::save_npy(&p, &ndarray::Array3::<f32>::from_shape_fn((3, 2, 2), |(n, _, _)| n as f32)).unwrap();
/// assert_eq!(codedcam_io::inputs::load_coded_image(&p, None, Some(2)).unwrap()[[0, 0]], 2.0);
/// assert!(codedcam_io::inputs::load_coded_image(&p, None, None).is_err());
/// ```
pub fn load_coded_image(
    path: impl AsRef<Path>,
    var: Option<&str>,
    index: Option<usize>,
) -> Result<Array2<f32>> {
    let path = path.as_ref();
    let raw = crate::load_array(path, var)?.to_f32(Scale::Raw);
    let img = match (raw.ndim(), index) {
        (2, None) | (2, Some(0)) => raw.into_dimensionality::<ndarray::Ix2>().expect("2-D"),
        (3, i) => {
            let n = raw.shape()[0];
            let i = match i {
                Some(i) => i,
                None if n == 1 => 0,
                None => {
                    return Err(parameter(
                        path,
                        format!(
                            "holds {n} coded images (shape {}); choose one by its index",
                            fmt_shape(raw.shape())
                        ),
                    ))
                }
            };
            if i >= n {
                return Err(parameter(
                    path,
                    format!("index {i} is out of range: the file holds only {n} coded images"),
                ));
            }
            raw.index_axis(ndarray::Axis(0), i)
                .to_owned()
                .into_dimensionality::<ndarray::Ix2>()
                .expect("2-D")
        }
        (2, Some(i)) => {
            return Err(parameter(
                path,
                format!("index {i}: the file holds a single coded image"),
            ))
        }
        _ => {
            return Err(parameter(
                path,
                format!(
                    "a coded image must be (H, W) or a stack (N, H, W), this one has shape {}",
                    fmt_shape(raw.shape())
                ),
            ))
        }
    };
    codedcam::video::check_finite("coded image", img.view())
        .map_err(|e| Error::library(path, "", e))?;
    Ok(img)
}

/// Loads a dictionary file: `.npy` of shape `(K, T, M, M)`, `f32` (or `f64`), finite, unit-norm atoms.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("d.npy");
/// let d = codedcam::dict::dct::dct3(2, 3).unwrap();
/// codedcam_io::inputs::save_dictionary(&p, &d).unwrap();
/// assert_eq!(codedcam_io::inputs::load_dictionary(&p).unwrap(), d);
/// ```
pub fn load_dictionary(path: impl AsRef<Path>) -> Result<Dictionary> {
    let path = path.as_ref();
    let arr = crate::load_array(path, None)?;
    if arr.ndim() != 4 {
        return Err(parameter(
            path,
            format!(
                "a dictionary must have shape (K, T, M, M) (atom k is a T x M x M space-time patch), this one has shape {}",
                fmt_shape(arr.shape())
            ),
        ));
    }
    let a = match arr {
        crate::Array::F32(a) => a,
        crate::Array::F64(a) => a.mapv(|v| v as f32),
        other => {
            return Err(parameter(
                path,
                format!(
                    "a dictionary must hold f32 (or f64) values, this file holds {:?}",
                    other.dtype()
                ),
            ))
        }
    };
    let a = a
        .into_dimensionality::<ndarray::Ix4>()
        .expect("checked 4-D");
    Dictionary::from_array4(a).map_err(|e| Error::library(path, "not a valid dictionary", e))
}

/// Writes a dictionary as `(K, T, M, M)` `f32` `.npy`, atomically.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("d.npy");
/// codedcam_io::inputs::save_dictionary(&p, &codedcam::dict::haar::haar3(2, 2).unwrap()).unwrap();
/// assert_eq!(codedcam_io::load_array(&p, None).unwrap().shape(), &[8, 2, 2, 2]);
/// ```
pub fn save_dictionary(path: impl AsRef<Path>, d: &Dictionary) -> Result<()> {
    crate::save_npy(path, &d.to_array4())
}
