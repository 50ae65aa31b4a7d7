//! Colour videos `(T, H, W, 3)` (red, green, blue; `f32` in `[0, 1]`): reading them from `.npy` files,
//! TIFF or MATLAB arrays of that shape, folders of RGB PNG frames, video files (feature `ffmpeg`, RGB24)
//! and built-in scenes, and writing them as folders of RGB PNG frames and animated colour GIFs.
//!
//! Reading follows the grey loaders' rule by stored type: `u8` and `u16` are divided by 255 and 65535,
//! floats are taken as they are and must lie in `[0, 1]`; other integer types are refused. A folder of PNG
//! frames must hold RGB or RGBA frames (alpha is ignored); a grey frame is an error, since a grey video
//! has no colour to capture.
//!
//! ```
//! let dir = tempfile::tempdir().unwrap();
//! let v = ndarray::Array4::<f32>::from_shape_fn((2, 4, 4, 3), |(t, _, _, c)| (t + c) as f32 / 4.0);
//! codedcam_io::colour::write_frames(dir.path().join("f"), v.view(), codedcam_io::BitDepth::Sixteen).unwrap();
//! let back = codedcam_io::colour::load_colour_video(dir.path().join("f"), None).unwrap();
//! assert!(back.iter().zip(v.iter()).all(|(a, b)| (a - b).abs() < 1e-4));
//! ```

use crate::array::{limits, DType, Scale};
use crate::atomic;
use crate::error::{decoding, encoding, parameter, unsupported, Error, Result};
use crate::png_frames::{decode_samples, frame_name, list_frames, BitDepth};
use codedcam::colour::ColourVideo;
use codedcam::video::fmt_shape;
use ndarray::{Array4, ArrayView3, ArrayView4, Axis, Ix4};
use std::fs::File;
use std::path::Path;

/// Loads a colour video `(T, H, W, 3)` from a folder of RGB PNG frames, a video file (feature `ffmpeg`),
/// or a file holding a 4-D `(T, H, W, 3)` array (`.npy`, TIFF, `.mat` with `var`). Values must end up finite and in `[0, 1]`; a
/// grey (3-D) video is an error saying so.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("v.npy");
/// codedcam_io::save_npy(&p, &ndarray::Array4::<u8>::from_elem((2, 4, 4, 3), 51)).unwrap();
/// assert_eq!(codedcam_io::colour::load_colour_video(&p, None).unwrap()[[1, 3, 3, 2]], 0.2);
/// let q = dir.path().join("grey.npy");
/// codedcam_io::save_npy(&q, &ndarray::Array3::<f32>::zeros((2, 4, 4))).unwrap();
/// assert!(codedcam_io::colour::load_colour_video(&q, None).unwrap_err().to_string().contains("grey"));
/// ```
pub fn load_colour_video(path: impl AsRef<Path>, var: Option<&str>) -> Result<ColourVideo> {
    let path = path.as_ref();
    let video = if path.is_dir() {
        read_frames(path)?
    } else {
        let a = match crate::Format::of(path) {
            #[cfg(feature = "ffmpeg")]
            Some(crate::Format::Video) => crate::ffmpeg::read_video_rgb(path)?,
            _ => crate::load_array(path, var)?,
        };
        match a.shape() {
            [_, _, _, 3] => {}
            [t, h, w] => {
                return Err(parameter(
                    path,
                    format!(
                        "this is a grey video ({t}, {h}, {w}); a Bayer capture needs a colour video (T, H, W, 3)"
                    ),
                ))
            }
            other => {
                return Err(parameter(
                    path,
                    format!(
                        "a colour video must be a 4-D (T, H, W, 3) array, this one has shape {}",
                        fmt_shape(other)
                    ),
                ))
            }
        }
        let scale = match a.dtype() {
            DType::U8 | DType::U16 | DType::I8 | DType::I16 => Scale::TypeMax,
            DType::F32 | DType::F64 => Scale::Raw,
            other => {
                return Err(unsupported(
                    path,
                    format!(
                        "a colour video of {other} values is not read; convert it to float32 in [0, 1] or to \
                         uint8 / uint16"
                    ),
                ))
            }
        };
        a.to_f32(scale)
            .into_dimensionality::<Ix4>()
            .map_err(|e| parameter(path, format!("internal shape error: {e}")))?
    };
    codedcam::video::check_finite("video", video.view())
        .map_err(|e| parameter(path, e.to_string()))?;
    if let Some(((t, y, x, c), v)) = video
        .indexed_iter()
        .find(|&(_, &p)| !(0.0..=1.0).contains(&p))
    {
        return Err(parameter(
            path,
            format!(
                "video values must lie in [0, 1] (float data is not rescaled); found {v} at (t, y, x, c) = \
                 ({t}, {y}, {x}, {c})"
            ),
        ));
    }
    Ok(video)
}

/// Reads a folder of RGB (or RGBA) PNG frames as a colour video `(T, H, W, 3)` in `[0, 1]`, frames in the
/// natural order of their names (see [`crate::png_frames`]).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let v = ndarray::Array4::<f32>::from_elem((3, 2, 2, 3), 1.0);
/// codedcam_io::colour::write_frames(dir.path().join("f"), v.view(), codedcam_io::BitDepth::Eight).unwrap();
/// assert_eq!(codedcam_io::colour::read_frames(dir.path().join("f")).unwrap(), v);
/// ```
pub fn read_frames(dir: impl AsRef<Path>) -> Result<ColourVideo> {
    let dir = dir.as_ref();
    let files = list_frames(dir)?;
    let Some(first) = files.first() else {
        return Err(decoding(dir, "the folder holds no PNG frames (*.png)"));
    };
    let px = decode_samples(first)?;
    let (h, w) = (px.h, px.w);
    limits::check_shape(dir, &[files.len() as u64, h as u64, w as u64, 3], 4)?;
    limits::check_memory(
        dir,
        &format!("reading {} colour frames of {w}x{h}", files.len()),
        files.len() as u128 * h as u128 * w as u128 * 12,
    )?;
    let mut out = Array4::<f32>::zeros((files.len(), h, w, 3));
    for (t, p) in files.iter().enumerate() {
        let px = if t == 0 {
            decode_samples(first)?
        } else {
            decode_samples(p)?
        };
        if (px.h, px.w) != (h, w) {
            return Err(decoding(
                p,
                format!(
                    "frame is {}x{} but the first frame is {w}x{h} (W x H); every frame must have one size",
                    px.w, px.h
                ),
            ));
        }
        if px.channels < 3 {
            return Err(parameter(
                p,
                "a grey PNG frame; a colour video needs RGB (or RGBA) frames",
            ));
        }
        let max = px.max();
        let mut f = out.index_axis_mut(Axis(0), t);
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    f[[y, x, c]] = px.get(y, x, c) as f32 / max;
                }
            }
        }
    }
    Ok(out)
}

/// The samples of one colour frame `(H, W, 3)`, clipped to `[0, 1]` and quantised to `depth`, in PNG's
/// byte order.
fn quantize(path: &Path, frame: ArrayView3<f32>, depth: BitDepth) -> Result<Vec<u8>> {
    if let Some(((y, x, c), v)) = frame.indexed_iter().find(|(_, v)| !v.is_finite()) {
        return Err(encoding(
            path,
            format!(
                "non-finite value {v} at index [{y}, {x}, {c}]; PNG output needs finite values"
            ),
        ));
    }
    let mut out = Vec::with_capacity(frame.len() * 2);
    for &v in frame.iter() {
        let c = v.clamp(0.0, 1.0);
        match depth {
            BitDepth::Eight => out.push((c * 255.0).round() as u8),
            BitDepth::Sixteen => {
                out.extend_from_slice(&((c * 65535.0).round() as u16).to_be_bytes())
            }
        }
    }
    Ok(out)
}

fn encode_rgb(
    path: &Path,
    w: &mut dyn std::io::Write,
    frame: ArrayView3<f32>,
    depth: BitDepth,
) -> Result<()> {
    let (h, wd, _) = frame.dim();
    let data = quantize(path, frame, depth)?;
    crate::png_frames::encode(path, w, (h, wd), png::ColorType::Rgb, depth, &data)
}

fn check_colour(path: &Path, video: &ArrayView4<f32>) -> Result<()> {
    if video.dim().3 != 3 || video.dim().0 == 0 {
        return Err(encoding(
            path,
            format!(
                "expected a colour video (T, H, W, 3) of at least one frame, got {}",
                fmt_shape(video.shape())
            ),
        ));
    }
    Ok(())
}

/// Writes a colour video `(T, H, W, 3)` as a folder of RGB PNG frames `frame_00000.png`, ... (values
/// clipped to `[0, 1]`), through a temporary folder renamed into place as [`crate::png_frames::write_frames`]
/// does.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let v = ndarray::Array4::<f32>::zeros((2, 4, 4, 3));
/// codedcam_io::colour::write_frames(dir.path().join("out"), v.view(), codedcam_io::BitDepth::Eight).unwrap();
/// assert_eq!(codedcam_io::png_frames::list_frames(dir.path().join("out")).unwrap().len(), 2);
/// ```
pub fn write_frames(dir: impl AsRef<Path>, video: ArrayView4<f32>, depth: BitDepth) -> Result<()> {
    let dir = dir.as_ref();
    check_colour(dir, &video)?;
    let t = video.dim().0;
    atomic::write_dir(dir, |tmp| {
        for (k, frame) in video.axis_iter(Axis(0)).enumerate() {
            let target = dir.join(frame_name(k, t));
            let f = File::create(tmp.join(frame_name(k, t)))
                .map_err(|e| Error::io(&target, "cannot create", e))?;
            let mut w = std::io::BufWriter::new(f);
            encode_rgb(&target, &mut w, frame, depth)?;
            use std::io::Write;
            w.flush()
                .map_err(|e| Error::io(&target, "cannot write", e))?;
        }
        Ok(())
    })
}

/// Writes an animated colour GIF of one or more colour videos `(T, H, W, 3)` side by side (a 2-pixel white
/// gap, as [`crate::gif::write_gif`]), atomically. Each frame gets its own 256-colour palette chosen by
/// NeuQuant (the `gif` crate's `color_quant`), for display only. `delay_cs` is the delay between frames in
/// hundredths of a second.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("look.gif");
/// let v = ndarray::Array4::<f32>::from_shape_fn((3, 8, 8, 3), |(t, y, _, c)| ((t + y + c) % 4) as f32 / 3.0);
/// codedcam_io::colour::write_gif(&p, &[v.view(), v.view()], 10).unwrap();
/// assert!(std::fs::metadata(&p).unwrap().len() > 0);
/// ```
pub fn write_gif(path: impl AsRef<Path>, videos: &[ArrayView4<f32>], delay_cs: u16) -> Result<()> {
    let path = path.as_ref();
    atomic::write_file(path, |w| encode_gif(path, w, videos, delay_cs))
}

/// Encodes what [`write_gif`] writes into `w` (e.g. a `Vec<u8>` for an inline image); `path` only names the
/// output in errors.
///
/// ```
/// let v = ndarray::Array4::<f32>::from_elem((2, 4, 4, 3), 0.5);
/// let mut bytes = Vec::new();
/// codedcam_io::colour::encode_gif(std::path::Path::new("x.gif"), &mut bytes, &[v.view()], 10).unwrap();
/// assert_eq!(&bytes[..6], b"GIF89a");
/// ```
pub fn encode_gif(
    path: &Path,
    w: &mut dyn std::io::Write,
    videos: &[ArrayView4<f32>],
    delay_cs: u16,
) -> Result<()> {
    let Some(first) = videos.first() else {
        return Err(encoding(path, "no video to write"));
    };
    let (t, h, _, _) = first.dim();
    for (k, v) in videos.iter().enumerate() {
        check_colour(path, v)?;
        if v.dim().0 != t || v.dim().1 != h {
            return Err(encoding(
                path,
                format!(
                    "video {k} has {} frames of height {}, but video 0 has {t} frames of height {h}; \
                     side-by-side videos must agree in frame count and height",
                    v.dim().0,
                    v.dim().1
                ),
            ));
        }
    }
    let gap = crate::gif::GAP;
    let width: usize = videos.iter().map(|v| v.dim().2).sum::<usize>() + gap * (videos.len() - 1);
    if h == 0 || width == 0 || width > u16::MAX as usize || h > u16::MAX as usize {
        return Err(encoding(
            path,
            format!("a GIF is 1 to 65535 pixels a side; this one would be {width}x{h} (W x H)"),
        ));
    }
    let fail = |e: gif::EncodingError| match e {
        gif::EncodingError::Io(io) => Error::io(path, "cannot write", io),
        other => encoding(path, format!("GIF encoder: {other}")),
    };
    let mut enc = gif::Encoder::new(w, width as u16, h as u16, &[]).map_err(fail)?;
    enc.set_repeat(gif::Repeat::Infinite).map_err(fail)?;
    for k in 0..t {
        let mut rgb = vec![255u8; width * h * 3];
        let mut x0 = 0;
        for v in videos {
            let f = v.index_axis(Axis(0), k);
            let vw = f.dim().1;
            for y in 0..h {
                for x in 0..vw {
                    for c in 0..3 {
                        let val = f[[y, x, c]];
                        rgb[(y * width + x0 + x) * 3 + c] = if val.is_nan() {
                            0
                        } else {
                            (val.clamp(0.0, 1.0) * 255.0).round() as u8
                        };
                    }
                }
            }
            x0 += vw + gap;
        }
        let mut frame = gif::Frame::from_rgb_speed(width as u16, h as u16, &rgb, 10);
        frame.delay = delay_cs;
        enc.write_frame(&frame).map_err(fail)?;
    }
    Ok(())
}
