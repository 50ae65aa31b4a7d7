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

/// One decoded frame: its disposal and its RGBA pixels (its own rectangle).
struct Frame<'a> {
    dispose: gif::DisposalMethod,
    buffer: &'a [u8],
}

/// Reads an animated (or still) GIF as a video: `(T, H, W)` `u8` when every pixel of every frame is grey
/// (R = G = B, as the GIFs [`write_gif`] writes), otherwise `(T, H, W, 3)` RGB. Frames are composited as a
/// browser shows them: each frame paints its rectangle over the previous picture (transparent pixels keep
/// what is below), then is disposed of as it asks (kept, cleared to black, or restored to the picture before
/// it); pixels no frame has painted are black. Only a regular file is read; the screen size and every frame
/// are checked against the array limits and the memory budget before they are allocated.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("look.gif");
/// let v = ndarray::Array3::<f32>::from_shape_fn((3, 4, 5), |(t, y, x)| ((t + y + x) % 2) as f32);
/// codedcam_io::gif::write_gif(&p, &[v.view()], 10).unwrap();
/// let back = codedcam_io::gif::read_gif(&p).unwrap();
/// assert_eq!(back.shape(), &[3, 4, 5]);
/// assert_eq!(back.to_video(codedcam_io::Scale::TypeMax).unwrap(), v);
/// ```
pub fn read_gif(path: impl AsRef<Path>) -> Result<crate::Array> {
    use crate::error::decoding;
    use crate::limits;
    let path = path.as_ref();
    crate::require_regular(path)?;
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, "cannot open", e))?;
    let file_len = file
        .metadata()
        .map_err(|e| Error::io(path, "cannot read the metadata of", e))?
        .len();
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    // One frame's RGBA buffer may not exceed what the limits allow for one array.
    options.set_memory_limit(gif::MemoryLimit::Bytes(
        std::num::NonZeroU64::new(limits::MAX_BYTES).expect("non-zero"),
    ));
    let mut dec = options
        .read_info(std::io::BufReader::new(file))
        .map_err(|e| decoding(path, format!("not a readable GIF: {e}")))?;
    let (w, h) = (usize::from(dec.width()), usize::from(dec.height()));
    if w == 0 || h == 0 {
        return Err(decoding(path, format!("a GIF of {w}x{h} pixels (empty)")));
    }
    // The picture being composited (RGBA), the one saved for "restore to previous", and the frames read.
    limits::check_shape(path, &[h as u64, w as u64, 4], 1)?;
    limits::check_memory(
        path,
        &format!("compositing a {w}x{h} GIF"),
        (h * w * 8) as u128,
    )?;
    let mut canvas = limits::try_zeroed(path, h * w * 4)?;
    let mut frames: Vec<u8> = Vec::new();
    let mut t = 0usize;
    // The decoding buffer of the current frame (RGBA of its own rectangle, which may be far larger than the
    // screen: a 400-byte GIF can declare a 65535 x 65535 frame). Its size is checked against the budget
    // before it is allocated (found by fuzzing: the decoder took 4 GB for such a frame).
    let mut buffer: Vec<u8> = Vec::new();
    while let Some(info) = dec
        .next_frame_info()
        .map_err(|e| decoding(path, format!("frame {t}: {e}")))?
    {
        let (left, top) = (usize::from(info.left), usize::from(info.top));
        let (fw, fh) = (usize::from(info.width), usize::from(info.height));
        let dispose = info.dispose;
        // LZW data cannot decode to more than 4096 pixels per code, nor hold a code in fewer than 2 bits: a
        // rectangle with more pixels than 4 codes per byte of the file could give is a bomb, not a picture.
        if (fw * fh) as u128 > u128::from(file_len) * 4 * 4096 {
            return Err(decoding(
                path,
                format!(
                    "frame {t} declares {fw}x{fh} pixels, more than the {file_len} bytes of the file \
                     could hold"
                ),
            ));
        }
        let need = (t as u64 + 1) * (h * w * 3) as u64;
        limits::check_shape(path, &[t as u64 + 1, h as u64, w as u64, 3], 1)?;
        limits::check_memory(
            path,
            &format!(
                "decoding {} frames of {w}x{h} pixels (frame {t}: a {fw}x{fh} rectangle)",
                t + 1
            ),
            u128::from(need) + (h * w * 8) as u128 + (fw * fh * 4) as u128,
        )?;
        frames
            .try_reserve(h * w * 3)
            .map_err(|_| crate::error::limits(path, "out of memory decoding its frames"))?;
        let size = dec.buffer_size();
        if size < fw * fh * 4 {
            return Err(decoding(
                path,
                format!("frame {t}: unexpected pixel layout"),
            ));
        }
        buffer.clear();
        buffer
            .try_reserve_exact(size)
            .map_err(|_| crate::error::limits(path, "out of memory decoding its frames"))?;
        buffer.resize(size, 0);
        dec.read_into_buffer(&mut buffer)
            .map_err(|e| decoding(path, format!("frame {t}: {e}")))?;
        let frame = Frame {
            dispose,
            buffer: &buffer,
        };
        let saved = (frame.dispose == gif::DisposalMethod::Previous).then(|| canvas.clone());
        // The part of the frame's rectangle that lies on the screen.
        let (x_end, y_end) = ((left + fw).min(w), (top + fh).min(h));
        for y in top..y_end {
            for x in left..x_end {
                let src = ((y - top) * fw + (x - left)) * 4;
                let px = &frame.buffer[src..src + 4];
                if px[3] != 0 {
                    canvas[(y * w + x) * 4..(y * w + x) * 4 + 4].copy_from_slice(px);
                }
            }
        }
        frames.extend(canvas.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]));
        match frame.dispose {
            // A frame wholly right of the screen clears nothing (found by fuzzing: the slice ran backwards).
            gif::DisposalMethod::Background if left < x_end => {
                for y in top..y_end {
                    canvas[(y * w + left) * 4..(y * w + x_end) * 4].fill(0);
                }
            }
            gif::DisposalMethod::Previous => {
                if let Some(s) = saved {
                    canvas = s;
                }
            }
            _ => {}
        }
        t += 1;
    }
    if t == 0 {
        return Err(decoding(path, "a GIF without frames"));
    }
    let grey = frames.chunks_exact(3).all(|p| p[0] == p[1] && p[1] == p[2]);
    let a = if grey {
        let luma: Vec<u8> = frames.chunks_exact(3).map(|p| p[0]).collect();
        ndarray::ArrayD::from_shape_vec(vec![t, h, w], luma)
    } else {
        ndarray::ArrayD::from_shape_vec(vec![t, h, w, 3], frames)
    }
    .map_err(|e| decoding(path, format!("internal: {e}")))?;
    Ok(crate::Array::U8(a))
}
