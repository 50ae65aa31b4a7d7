//! Shared file helpers of the prototype commands (`pattern`, `calibrate`, `characterize`): raw captures in,
//! RGB PNGs and JSON out.

use anyhow::{bail, Context, Result};
use codedcam::prototype::{unit_from_u16, unit_from_u8};
use codedcam_io::Array;
use ndarray::{Array2, Array3, ArrayView3, Axis, Ix2, Ix3};
use std::path::Path;

/// Flattens an n-D array to 2-D `(rows, last axis)`, keeping its shape to restore.
fn as_2d<T>(v: ndarray::ArrayD<T>, path: &Path) -> Result<(Array2<T>, Vec<usize>)> {
    let shape = v.shape().to_vec();
    if v.is_empty() || shape.is_empty() {
        bail!("{}: the array is empty", path.display());
    }
    let last = shape[shape.len() - 1];
    let rows = v.len() / last;
    Ok((v.into_shape_with_order((rows, last))?, shape))
}

/// Converts a raw array (`u8`, `u16` holding `bits` bits, or float in [0, 1]) to `[0, 1]` of full scale
/// through the library's raw-capture path.
fn to_unit(a: Array, bits: Option<u32>, path: &Path) -> Result<ndarray::ArrayD<f32>> {
    Ok(match a {
        Array::U8(v) => {
            if let Some(b) = bits.filter(|&b| b != 8) {
                bail!("{} holds 8-bit data but --bits {b} was given", path.display());
            }
            let (v, shape) = as_2d(v, path)?;
            unit_from_u8(v.view()).into_shape_with_order(shape)?
        }
        Array::U16(v) => {
            let (v, shape) = as_2d(v, path)?;
            unit_from_u16(v.view(), bits.unwrap_or(16))?.into_shape_with_order(shape)?
        }
        Array::F32(v) => v,
        Array::F64(v) => v.mapv(|x| x as f32),
        other => bail!(
            "{}: raw captures must be 8-bit, 16-bit (holding 8 to 16 bits, see --bits) or float in [0, 1]; got {}",
            path.display(),
            other.dtype().name()
        ),
    })
}

/// Loads one raw capture `(H, W)` (or `(1, H, W)`) in `[0, 1]` of full scale.
pub fn load_frame(path: &Path, bits: Option<u32>, flag: &str) -> Result<Array2<f32>> {
    let a = codedcam_io::load_array(path, None)
        .with_context(|| format!("reading {flag} {}", path.display()))?;
    let u = to_unit(a, bits, path).with_context(|| format!("reading {flag} {}", path.display()))?;
    let u = match u.ndim() {
        2 => u.into_dimensionality::<Ix2>()?,
        3 if u.shape()[0] == 1 => u.into_dimensionality::<Ix3>()?.index_axis_move(Axis(0), 0),
        3 => codedcam::prototype::average_captures(u.into_dimensionality::<Ix3>()?.view())
            .with_context(|| {
                format!(
                    "averaging the repeated captures in {flag} {}",
                    path.display()
                )
            })?,
        n => bail!(
            "{flag} {}: expected an image (H, W), got {n} axes",
            path.display()
        ),
    };
    codedcam::video::check_finite("capture", u.view())
        .with_context(|| format!("{flag} {}", path.display()))?;
    Ok(u)
}

/// Loads a stack of raw captures `(T, H, W)` (a folder of PNG frames, or a 3-D array) in `[0, 1]`.
pub fn load_stack(path: &Path, bits: Option<u32>, flag: &str) -> Result<Array3<f32>> {
    let a = codedcam_io::load_array(path, None)
        .with_context(|| format!("reading {flag} {}", path.display()))?;
    let u = to_unit(a, bits, path).with_context(|| format!("reading {flag} {}", path.display()))?;
    match u.ndim() {
        3 => Ok(u.into_dimensionality::<Ix3>()?),
        2 => Ok(u.into_dimensionality::<Ix2>()?.insert_axis(Axis(0))),
        n => bail!(
            "{flag} {}: expected a stack (T, H, W), got {n} axes",
            path.display()
        ),
    }
}

/// Writes an RGB image `(H, W, 3)` as an 8-bit PNG, atomically.
pub fn write_rgb_png(path: &Path, img: ArrayView3<'_, u8>) -> Result<()> {
    codedcam_io::save_rgb_png(path, img).with_context(|| format!("writing {}", path.display()))
}

/// Reads an 8-bit RGB PNG as `(H, W, 3)`, exactly (no colour conversion; a regular file only, its size
/// checked against the limits and the memory budget first: see `codedcam_io::load_rgb_png`).
pub fn read_rgb_png(path: &Path) -> Result<Array3<u8>> {
    codedcam_io::load_rgb_png(path).with_context(|| format!("reading {}", path.display()))
}

/// Writes a value as pretty JSON, atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    super::write_text(path, &(serde_json::to_string_pretty(value)? + "\n"))
}

/// Parses `AxB` (e.g. `8.8x6.6` or `1280x720`).
pub fn parse_pair<T: std::str::FromStr>(s: &str, flag: &str, what: &str) -> Result<(T, T)> {
    let parts: Vec<&str> = s.split(['x', 'X']).collect();
    if parts.len() == 2
        && let (Ok(a), Ok(b)) = (parts[0].trim().parse(), parts[1].trim().parse())
    {
        return Ok((a, b));
    }
    bail!("{flag}: expected {what} as AxB (e.g. 8.8x6.6), got {s:?}")
}

/// Parses `X,Y`.
pub fn parse_xy(s: &str, flag: &str) -> Result<(usize, usize)> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() == 2
        && let (Ok(a), Ok(b)) = (parts[0].trim().parse(), parts[1].trim().parse())
    {
        return Ok((a, b));
    }
    bail!("{flag}: expected X,Y (two whole numbers of pixels), got {s:?}")
}
