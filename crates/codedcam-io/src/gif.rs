//! Animated GIF output for a quick look at one video or several side by side.
//!
//! Frames are grey (a 256-level grey palette); values are clipped to [0, 1] and quantised as `round(v * 255)`
//! for display only (NaN shows as black). Several videos are placed left to right with a 2-pixel white gap;
//! they must have the same number of frames and the same height. The animation loops forever.

use crate::atomic;
use crate::error::{encoding, Error, Result};
use ndarray::ArrayView3;
use std::borrow::Cow;
use std::path::Path;

/// The gap between side-by-side videos, in pixels (drawn white).
///
/// ```
/// assert_eq!(codedcam_io::gif::GAP, 2);
/// ```
pub const GAP: usize = 2;

/// Writes an animated grey GIF of one or more videos `(T, H, W)` side by side, atomically.
/// `delay_cs` is the delay between frames in hundredths of a second (e.g. 10 for 10 frames/s).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("look.gif");
/// let truth = ndarray::Array3::<f32>::zeros((4, 16, 16));
/// let recon = ndarray::Array3::<f32>::ones((4, 16, 16));
/// codedcam_io::gif::write_gif(&p, &[truth.view(), recon.view()], 10).unwrap();
/// assert!(std::fs::metadata(&p).unwrap().len() > 0);
/// ```
pub fn write_gif(path: impl AsRef<Path>, videos: &[ArrayView3<f32>], delay_cs: u16) -> Result<()> {
    let path = path.as_ref();
    atomic::write_file(path, |w| encode_gif(path, w, videos, delay_cs))
}

/// Encodes what [`write_gif`] writes into `w` (e.g. a `Vec<u8>` for an inline image); `path` only names the
/// output in errors.
///
/// ```
/// let v = ndarray::Array3::<f32>::zeros((3, 8, 8));
/// let mut bytes = Vec::new();
/// codedcam_io::gif::encode_gif("inline.gif".as_ref(), &mut bytes, &[v.view(), v.view()], 10).unwrap();
/// assert_eq!(&bytes[..6], b"GIF89a");
/// ```
pub fn encode_gif(
    path: &Path,
    w: &mut dyn std::io::Write,
    videos: &[ArrayView3<f32>],
    delay_cs: u16,
) -> Result<()> {
    let Some(first) = videos.first() else {
        return Err(encoding(path, "no video to write"));
    };
    let (t, h, _) = first.dim();
    for (k, v) in videos.iter().enumerate() {
        let (vt, vh, _) = v.dim();
        if vt != t || vh != h {
            return Err(encoding(
                path,
                format!(
                    "video {k} has {vt} frames of height {vh}, but video 0 has {t} frames of height {h}; \
                     side-by-side videos must agree in frame count and height"
                ),
            ));
        }
    }
    let width: usize = videos.iter().map(|v| v.dim().2).sum::<usize>() + GAP * (videos.len() - 1);
    if t == 0 || h == 0 || width == 0 {
        return Err(encoding(
            path,
            format!("cannot write an empty animation ({t} frames of {width}x{h})"),
        ));
    }
    if width > u16::MAX as usize || h > u16::MAX as usize {
        return Err(encoding(
            path,
            format!("a GIF is at most 65535 pixels a side; this one would be {width}x{h} (W x H)"),
        ));
    }
    let palette: Vec<u8> = (0..=255u8).flat_map(|g| [g, g, g]).collect();
    let fail = |e: gif::EncodingError| match e {
        gif::EncodingError::Io(io) => Error::io(path, "cannot write", io),
        other => encoding(path, format!("GIF encoder: {other}")),
    };
    let mut enc = gif::Encoder::new(w, width as u16, h as u16, &palette).map_err(fail)?;
    enc.set_repeat(gif::Repeat::Infinite).map_err(fail)?;
    let mut buf = vec![255u8; width * h];
    for k in 0..t {
        let mut x0 = 0;
        for v in videos {
            let f = v.index_axis(ndarray::Axis(0), k);
            let vw = f.dim().1;
            for y in 0..h {
                let row = &mut buf[y * width + x0..y * width + x0 + vw];
                for (x, px) in row.iter_mut().enumerate() {
                    let val = f[[y, x]];
                    *px = if val.is_nan() {
                        0
                    } else {
                        (val.clamp(0.0, 1.0) * 255.0).round() as u8
                    };
                }
            }
            x0 += vw + GAP;
        }
        let frame = gif::Frame {
            delay: delay_cs,
            width: width as u16,
            height: h as u16,
            buffer: Cow::Borrowed(&buf),
            ..gif::Frame::default()
        };
        enc.write_frame(&frame).map_err(fail)?;
    }
    enc.into_inner().map_err(fail)?;
    Ok(())
}
