//! Video files (mp4, avi, mov, mkv, webm, ...) through FFmpeg, behind the cargo feature `ffmpeg`.
//!
//! Frames are decoded and converted by FFmpeg's scaler to 8-bit grey (`GRAY8`, BT.601 luma, the same as
//! `ffmpeg -pix_fmt gray`), returned as `u8` `(T, H, W)`; [`crate::load_video`] divides by 255. For colour
//! capture, [`read_video_rgb`] converts to `RGB24` instead, `u8` `(T, H, W, 3)` (the same as `ffmpeg -pix_fmt
//! rgb24`).

use crate::array::{limits, Array};
use crate::error::{decoding, Error, Result};
use ffmpeg_next as ff;
use ndarray::{ArrayD, IxDyn};
use std::path::Path;

/// Decodes every frame of a video file to grey `u8`, `(T, H, W)`.
///
/// ```no_run
/// let clip = codedcam_io::ffmpeg::read_video("clip.mp4").unwrap();
/// assert_eq!(clip.ndim(), 3);
/// ```
pub fn read_video(path: impl AsRef<Path>) -> Result<Array> {
    decode(path.as_ref(), ff::format::Pixel::GRAY8, 1)
}

/// Decodes every frame of a video file to RGB `u8`, `(T, H, W, 3)`.
///
/// ```no_run
/// let clip = codedcam_io::ffmpeg::read_video_rgb("clip.mp4").unwrap();
/// assert_eq!(clip.shape()[3], 3);
/// ```
pub fn read_video_rgb(path: impl AsRef<Path>) -> Result<Array> {
    decode(path.as_ref(), ff::format::Pixel::RGB24, 3)
}

/// Decodes every frame converted to `pixel`, a packed 8-bit format of `channels` bytes per pixel.
fn decode(path: &Path, pixel: ff::format::Pixel, channels: usize) -> Result<Array> {
    if !path.is_file() {
        return Err(Error::io(
            path,
            "cannot open",
            std::io::Error::from(std::io::ErrorKind::NotFound),
        ));
    }
    let ffe = |what: &str, e: ff::Error| decoding(path, format!("{what}: {e}"));
    ff::init().map_err(|e| ffe("cannot initialise FFmpeg", e))?;
    ff::util::log::set_level(ff::util::log::Level::Quiet);
    let mut ictx = ff::format::input(path).map_err(|e| ffe("cannot open as a video file", e))?;
    let stream = ictx
        .streams()
        .best(ff::media::Type::Video)
        .ok_or_else(|| decoding(path, "the file holds no video stream"))?;
    let index = stream.index();
    let ctx = ff::codec::context::Context::from_parameters(stream.parameters())
        .map_err(|e| ffe("cannot read the codec parameters", e))?;
    let mut dec = ctx
        .decoder()
        .video()
        .map_err(|e| ffe("cannot open the video decoder", e))?;
    let (w, h) = (dec.width(), dec.height());
    if w == 0 || h == 0 {
        return Err(decoding(path, "the video stream has no frame size"));
    }
    let mut scaler = ff::software::scaling::Context::get(
        dec.format(),
        w,
        h,
        pixel,
        w,
        h,
        ff::software::scaling::Flags::BILINEAR
            | ff::software::scaling::Flags::ACCURATE_RND
            | ff::software::scaling::Flags::BITEXACT,
    )
    .map_err(|e| ffe("cannot set up the pixel conversion", e))?;
    let (wu, hu) = (w as usize, h as usize);
    let mut data: Vec<u8> = Vec::new();
    let mut frames = 0u64;
    let mut receive = |dec: &mut ff::decoder::Video,
                       data: &mut Vec<u8>,
                       frames: &mut u64|
     -> Result<()> {
        let mut decoded = ff::util::frame::Video::empty();
        while dec.receive_frame(&mut decoded).is_ok() {
            if decoded.width() != w || decoded.height() != h {
                return Err(decoding(
                    path,
                    format!(
                        "frame {} is {}x{} but the stream started at {w}x{h}; frame size changes are not supported",
                        *frames,
                        decoded.width(),
                        decoded.height()
                    ),
                ));
            }
            limits::check_shape(path, &[*frames + 1, h as u64, w as u64, channels as u64], 1)?;
            let mut converted = ff::util::frame::Video::empty();
            scaler
                .run(&decoded, &mut converted)
                .map_err(|e| ffe("pixel conversion failed", e))?;
            let stride = converted.stride(0);
            let plane = converted.data(0);
            let row = wu * channels;
            for y in 0..hu {
                data.extend_from_slice(&plane[y * stride..y * stride + row]);
            }
            *frames += 1;
        }
        Ok(())
    };
    for (s, packet) in ictx.packets() {
        if s.index() != index {
            continue;
        }
        dec.send_packet(&packet)
            .map_err(|e| ffe("corrupt video packet", e))?;
        receive(&mut dec, &mut data, &mut frames)?;
    }
    dec.send_eof()
        .map_err(|e| ffe("cannot flush the decoder", e))?;
    receive(&mut dec, &mut data, &mut frames)?;
    if frames == 0 {
        return Err(decoding(path, "the video stream holds no frames"));
    }
    let shape: &[usize] = if channels == 1 {
        &[frames as usize, hu, wu]
    } else {
        &[frames as usize, hu, wu, channels]
    };
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)
        .map_err(|e| decoding(path, format!("internal shape error: {e}")))?;
    Ok(Array::U8(a))
}
