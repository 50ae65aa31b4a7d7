//! PNG images and folders of PNG frames.
//!
//! Reading accepts 1-, 2-, 4-, 8- and 16-bit grey, grey+alpha, RGB, RGBA and palette images. Grey images keep
//! their type (`u8` for up to 8 bits, `u16` for 16 bits); colour images become luma in [0, 1] as `f32`, Rec. 601:
//! `(0.299 R + 0.587 G + 0.114 B) / max` with `max` 255 or 65535. Alpha is ignored. A folder is read as the
//! sequence of its `*.png` files (hidden files and other files are skipped) in natural order of their names
//! (`frame_2.png` before `frame_10.png`); every frame must have the size of the first. A folder whose frames are
//! all 8-bit grey gives `u8`, all 16-bit grey `u16`, and any other mix `f32` in [0, 1] (integers divided by their
//! maximum).
//!
//! Writing takes `f32` values, clips them to [0, 1] and stores `round(v * 255)` or `round(v * 65535)` as grey;
//! non-finite values are an error. Frames are written as `frame_00000.png`, `frame_00001.png`, ...

use crate::array::{limits, Array};
use crate::atomic;
use crate::error::{decoding, encoding, Error, Result};
use ndarray::{Array2, ArrayD, ArrayView2, ArrayView3, Axis, IxDyn};
use std::cmp::Ordering;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

/// The bit depth of written PNG files.
///
/// ```
/// assert_ne!(codedcam_io::png_frames::BitDepth::Eight, codedcam_io::png_frames::BitDepth::Sixteen);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BitDepth {
    /// 8 bits per sample (`round(v * 255)`).
    #[default]
    Eight,
    /// 16 bits per sample (`round(v * 65535)`).
    Sixteen,
}

enum Frame {
    Grey8(Array2<u8>),
    Grey16(Array2<u16>),
    Luma(Array2<f32>),
}

impl Frame {
    fn dim(&self) -> (usize, usize) {
        match self {
            Frame::Grey8(a) => a.dim(),
            Frame::Grey16(a) => a.dim(),
            Frame::Luma(a) => a.dim(),
        }
    }
    fn into_array(self) -> Array {
        match self {
            Frame::Grey8(a) => Array::U8(a.into_dyn()),
            Frame::Grey16(a) => Array::U16(a.into_dyn()),
            Frame::Luma(a) => Array::F32(a.into_dyn()),
        }
    }
    fn to_unit_f32(&self) -> Array2<f32> {
        match self {
            Frame::Grey8(a) => a.mapv(|v| v as f32 / 255.0),
            Frame::Grey16(a) => a.mapv(|v| v as f32 / 65535.0),
            Frame::Luma(a) => a.clone(),
        }
    }
}

/// The decoded samples of one PNG image (palette expanded, alpha still present).
pub(crate) struct Samples {
    pub(crate) h: usize,
    pub(crate) w: usize,
    pub(crate) channels: usize,
    sixteen: bool,
    line: usize,
    buf: Vec<u8>,
}

impl Samples {
    /// Sample `c` of pixel `(y, x)`.
    pub(crate) fn get(&self, y: usize, x: usize, c: usize) -> u16 {
        let bps = if self.sixteen { 2 } else { 1 };
        let i = y * self.line + (x * self.channels + c) * bps;
        if self.sixteen {
            u16::from_be_bytes([self.buf[i], self.buf[i + 1]])
        } else {
            self.buf[i] as u16
        }
    }

    /// The largest sample value: 255 or 65535.
    pub(crate) fn max(&self) -> f32 {
        if self.sixteen {
            65535.0
        } else {
            255.0
        }
    }
}

fn decode_png(path: &Path) -> Result<Frame> {
    let px = decode_samples(path)?;
    let (h, w, channels, sixteen) = (px.h, px.w, px.channels, px.sixteen);
    let sample = |y: usize, x: usize, c: usize| px.get(y, x, c);
    let frame = if channels <= 2 {
        if sixteen {
            Frame::Grey16(Array2::from_shape_fn((h, w), |(y, x)| sample(y, x, 0)))
        } else {
            Frame::Grey8(Array2::from_shape_fn((h, w), |(y, x)| {
                sample(y, x, 0) as u8
            }))
        }
    } else {
        let max = px.max();
        Frame::Luma(Array2::from_shape_fn((h, w), |(y, x)| {
            let (r, g, b) = (
                sample(y, x, 0) as f32,
                sample(y, x, 1) as f32,
                sample(y, x, 2) as f32,
            );
            (0.299 * r + 0.587 * g + 0.114 * b) / max
        }))
    };
    Ok(frame)
}

/// Decodes a PNG file's samples, with the size limits of every reader.
pub(crate) fn decode_samples(path: &Path) -> Result<Samples> {
    crate::require_regular(path)?;
    let f = File::open(path).map_err(|e| Error::io(path, "cannot open", e))?;
    let mut dec = png::Decoder::new(BufReader::new(f));
    dec.set_transformations(png::Transformations::EXPAND);
    dec.set_limits(png::Limits {
        bytes: usize::try_from(limits::MAX_BYTES).unwrap_or(usize::MAX),
    });
    let corrupt = |e: png::DecodingError| match e {
        png::DecodingError::IoError(io) if io.kind() != std::io::ErrorKind::UnexpectedEof => {
            Error::io(path, "cannot read", io)
        }
        png::DecodingError::LimitsExceeded => {
            crate::error::limits(path, "PNG image exceeds the size limit")
        }
        other => decoding(path, format!("corrupt PNG: {other}")),
    };
    let mut reader = dec.read_info().map_err(corrupt)?;
    let (w, h) = reader.info().size();
    limits::check_shape(path, &[h as u64, w as u64, 4], 2)?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| crate::error::limits(path, "PNG image exceeds the size limit"))?;
    // The decoded buffer and the frame made of it (at most f32 per pixel).
    limits::check_memory(
        path,
        &format!("decoding this {w}x{h} PNG"),
        size as u128 + h as u128 * w as u128 * 4,
    )?;
    let mut buf = limits::try_zeroed(path, size)?;
    let info = reader.next_frame(&mut buf).map_err(corrupt)?;
    let (w, h) = (info.width as usize, info.height as usize);
    let channels = match info.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => {
            return Err(decoding(
                path,
                "palette image was not expanded (internal error)",
            ))
        }
    };
    let sixteen = match info.bit_depth {
        png::BitDepth::Eight => false,
        png::BitDepth::Sixteen => true,
        other => {
            return Err(decoding(
                path,
                format!("unexpected bit depth {other:?} after expansion"),
            ))
        }
    };
    Ok(Samples {
        h,
        w,
        channels,
        sixteen,
        line: info.line_size,
        buf,
    })
}

/// Reads one PNG image as a 2-D array `(H, W)` (see the module docs for types and colour handling).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("coded.png");
/// let img = ndarray::Array2::from_shape_fn((3, 4), |(y, x)| (y * 4 + x) as f32 / 255.0);
/// codedcam_io::png_frames::write_png(&p, img.view(), codedcam_io::png_frames::BitDepth::Eight).unwrap();
/// let a = codedcam_io::png_frames::read_png(&p).unwrap();
/// assert_eq!(a, codedcam_io::Array::U8(ndarray::Array2::from_shape_fn((3, 4), |(y, x)| (y * 4 + x) as u8).into_dyn()));
/// ```
pub fn read_png(path: impl AsRef<Path>) -> Result<Array> {
    decode_png(path.as_ref()).map(Frame::into_array)
}

/// Compares two file names in natural order: runs of digits compare by value, the rest by character.
fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (ab, bb) = (a.as_bytes(), b.as_bytes());
    let (mut i, mut j) = (0, 0);
    while i < ab.len() && j < bb.len() {
        if ab[i].is_ascii_digit() && bb[j].is_ascii_digit() {
            let si = i;
            while i < ab.len() && ab[i].is_ascii_digit() {
                i += 1;
            }
            let sj = j;
            while j < bb.len() && bb[j].is_ascii_digit() {
                j += 1;
            }
            let na = a[si..i].trim_start_matches('0');
            let nb = b[sj..j].trim_start_matches('0');
            let ord = na.len().cmp(&nb.len()).then_with(|| na.cmp(nb));
            if ord != Ordering::Equal {
                return ord;
            }
        } else {
            let ord = ab[i].cmp(&bb[j]);
            if ord != Ordering::Equal {
                return ord;
            }
            i += 1;
            j += 1;
        }
    }
    (ab.len() - i).cmp(&(bb.len() - j)).then_with(|| a.cmp(b))
}

/// The `*.png` files of a folder in natural order of their names (hidden files skipped).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// for n in ["f10.png", "f2.png", "notes.txt", "f1.PNG"] {
///     std::fs::write(dir.path().join(n), b"").unwrap();
/// }
/// let names: Vec<_> = codedcam_io::png_frames::list_frames(dir.path()).unwrap()
///     .iter().map(|p| p.file_name().unwrap().to_str().unwrap().to_string()).collect();
/// assert_eq!(names, ["f1.PNG", "f2.png", "f10.png"]);
/// ```
pub fn list_frames(dir: impl AsRef<Path>) -> Result<Vec<PathBuf>> {
    let dir = dir.as_ref();
    let rd = std::fs::read_dir(dir).map_err(|e| Error::io(dir, "cannot list the folder", e))?;
    let mut names = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| Error::io(dir, "cannot list the folder", e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let is_png = Path::new(&name)
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("png"));
        if is_png && !name.starts_with('.') && entry.path().is_file() {
            names.push(name);
        }
    }
    names.sort_by(|a, b| natural_cmp(a, b));
    Ok(names.into_iter().map(|n| dir.join(n)).collect())
}

/// Reads a folder of PNG frames as a 3-D array `(T, H, W)` (see the module docs).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let out = dir.path().join("frames");
/// let v = ndarray::Array3::from_shape_fn((3, 2, 2), |(t, y, x)| (t * 4 + y * 2 + x) as f32 / 255.0);
/// codedcam_io::png_frames::write_frames(&out, v.view(), codedcam_io::png_frames::BitDepth::Eight).unwrap();
/// let a = codedcam_io::png_frames::read_frames(&out).unwrap();
/// assert_eq!(a.shape(), &[3, 2, 2]);
/// assert_eq!(a.to_video(codedcam_io::Scale::TypeMax).unwrap(), v);
/// ```
pub fn read_frames(dir: impl AsRef<Path>) -> Result<Array> {
    let dir = dir.as_ref();
    let files = list_frames(dir)?;
    let Some(first_path) = files.first() else {
        return Err(decoding(dir, "the folder holds no PNG frames (*.png)"));
    };
    let first = decode_png(first_path)?;
    let (h, w) = first.dim();
    limits::check_shape(dir, &[files.len() as u64, h as u64, w as u64], 4)?;
    // Every frame (at most f32 each), the stacked video and its f32 conversion.
    limits::check_memory(
        dir,
        &format!("reading {} frames of {w}x{h}", files.len()),
        files.len() as u128 * h as u128 * w as u128 * 12,
    )?;
    let mut frames = vec![first];
    for p in &files[1..] {
        let f = decode_png(p)?;
        if f.dim() != (h, w) {
            let (fh, fw) = f.dim();
            return Err(decoding(
                p,
                format!(
                    "frame is {fw}x{fh} (W x H) but the first frame {} is {w}x{h}; all frames must have the same size",
                    first_path.file_name().unwrap_or_default().to_string_lossy()
                ),
            ));
        }
        frames.push(f);
    }
    let t = frames.len();
    let shape = IxDyn(&[t, h, w]);
    let stacked = if frames.iter().all(|f| matches!(f, Frame::Grey8(_))) {
        let mut out = ArrayD::<u8>::zeros(shape);
        for (k, f) in frames.iter().enumerate() {
            if let Frame::Grey8(a) = f {
                out.index_axis_mut(Axis(0), k).assign(&a.view().into_dyn());
            }
        }
        Array::U8(out)
    } else if frames.iter().all(|f| matches!(f, Frame::Grey16(_))) {
        let mut out = ArrayD::<u16>::zeros(shape);
        for (k, f) in frames.iter().enumerate() {
            if let Frame::Grey16(a) = f {
                out.index_axis_mut(Axis(0), k).assign(&a.view().into_dyn());
            }
        }
        Array::U16(out)
    } else {
        let mut out = ArrayD::<f32>::zeros(shape);
        for (k, f) in frames.iter().enumerate() {
            out.index_axis_mut(Axis(0), k)
                .assign(&f.to_unit_f32().into_dyn());
        }
        Array::F32(out)
    };
    Ok(stacked)
}

fn quantize(path: &Path, img: ArrayView2<f32>, depth: BitDepth) -> Result<Vec<u8>> {
    if let Some(((y, x), v)) = img.indexed_iter().find(|(_, v)| !v.is_finite()) {
        return Err(encoding(
            path,
            format!("non-finite value {v} at index [{y}, {x}]; PNG output needs finite values"),
        ));
    }
    let mut out = Vec::with_capacity(img.len() * if depth == BitDepth::Sixteen { 2 } else { 1 });
    for &v in img.iter() {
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

fn encode_png(
    path: &Path,
    w: &mut dyn std::io::Write,
    img: ArrayView2<f32>,
    depth: BitDepth,
) -> Result<()> {
    let data = quantize(path, img, depth)?;
    encode(path, w, img.dim(), png::ColorType::Grayscale, depth, &data)
}

/// Encodes quantised samples (`quantize`'s layout: 8-bit, or 16-bit big-endian) of an `h x wd` image as a
/// PNG of colour type `color` (grey or RGB) into `w`.
pub(crate) fn encode(
    path: &Path,
    w: &mut dyn std::io::Write,
    (h, wd): (usize, usize),
    color: png::ColorType,
    depth: BitDepth,
    data: &[u8],
) -> Result<()> {
    if h == 0 || wd == 0 || h > u32::MAX as usize || wd > u32::MAX as usize {
        return Err(encoding(
            path,
            format!("cannot write a {wd}x{h} (W x H) PNG image: both sides must be at least 1"),
        ));
    }
    let mut enc = png::Encoder::new(w, wd as u32, h as u32);
    enc.set_color(color);
    enc.set_depth(match depth {
        BitDepth::Eight => png::BitDepth::Eight,
        BitDepth::Sixteen => png::BitDepth::Sixteen,
    });
    let fail = |e: png::EncodingError| match e {
        png::EncodingError::IoError(io) => Error::io(path, "cannot write", io),
        other => encoding(path, format!("PNG encoder: {other}")),
    };
    let mut writer = enc.write_header().map_err(fail)?;
    writer.write_image_data(data).map_err(fail)?;
    writer.finish().map_err(fail)?;
    Ok(())
}

/// Writes a grey PNG image from `f32` values (clipped to [0, 1]; see the module docs), atomically.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("img.png");
/// let img = ndarray::Array2::<f32>::from_elem((2, 3), 0.5);
/// codedcam_io::png_frames::write_png(&p, img.view(), codedcam_io::png_frames::BitDepth::Sixteen).unwrap();
/// let back = codedcam_io::png_frames::read_png(&p).unwrap();
/// assert_eq!(back, codedcam_io::Array::U16(ndarray::Array2::<u16>::from_elem((2, 3), 32768).into_dyn()));
/// ```
pub fn write_png(path: impl AsRef<Path>, image: ArrayView2<f32>, depth: BitDepth) -> Result<()> {
    let path = path.as_ref();
    atomic::write_file(path, |w| encode_png(path, w, image, depth))
}

/// Writes an 8-bit RGB image `(H, W, 3)` as a colour PNG, exactly (no colour conversion), atomically. Any
/// other number of channels, or an empty image, is an [`Error::Encoding`] naming the file.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("rgb.png");
/// let img = ndarray::Array3::from_shape_fn((2, 3, 3), |(y, x, c)| (y * 9 + x * 3 + c) as u8 * 10);
/// codedcam_io::png_frames::write_rgb_png(&p, img.view()).unwrap();
/// assert_eq!(codedcam_io::png_frames::read_rgb_png(&p).unwrap(), img);
/// assert!(codedcam_io::png_frames::write_rgb_png(&p, ndarray::Array3::<u8>::zeros((2, 2, 4)).view()).is_err());
/// ```
pub fn write_rgb_png(path: impl AsRef<Path>, image: ArrayView3<u8>) -> Result<()> {
    let path = path.as_ref();
    let (h, w, c) = image.dim();
    if c != 3 {
        return Err(encoding(
            path,
            format!("an RGB image has 3 channels (H, W, 3), this one has {c}"),
        ));
    }
    if h == 0 || w == 0 || h > u32::MAX as usize || w > u32::MAX as usize {
        return Err(encoding(
            path,
            format!("cannot write a {w}x{h} (W x H) PNG image: both sides must be at least 1"),
        ));
    }
    let data: Vec<u8> = image.iter().copied().collect();
    atomic::write_file(path, |out| {
        let mut enc = png::Encoder::new(out, w as u32, h as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let fail = |e: png::EncodingError| match e {
            png::EncodingError::IoError(io) => Error::io(path, "cannot write", io),
            other => encoding(path, format!("PNG encoder: {other}")),
        };
        let mut wr = enc.write_header().map_err(fail)?;
        wr.write_image_data(&data).map_err(fail)?;
        wr.finish().map_err(fail)
    })
}

/// Reads an 8-bit RGB PNG as `(H, W, 3)`, exactly (no colour conversion); any other colour type or depth is
/// an [`Error::Parameter`] naming the file (the example of [`write_rgb_png`]).
pub fn read_rgb_png(path: impl AsRef<Path>) -> Result<ndarray::Array3<u8>> {
    let path = path.as_ref();
    crate::require_regular(path)?;
    let file = File::open(path).map_err(|e| Error::io(path, "cannot open", e))?;
    let mut dec = png::Decoder::new(BufReader::new(file));
    dec.set_transformations(png::Transformations::IDENTITY);
    dec.set_limits(png::Limits {
        bytes: usize::try_from(limits::MAX_BYTES).unwrap_or(usize::MAX),
    });
    let bad = |e: png::DecodingError| match e {
        png::DecodingError::IoError(io) if io.kind() != std::io::ErrorKind::UnexpectedEof => {
            Error::io(path, "cannot read", io)
        }
        png::DecodingError::LimitsExceeded => {
            crate::error::limits(path, "PNG image exceeds the size limit")
        }
        other => decoding(path, format!("corrupt PNG: {other}")),
    };
    let mut reader = dec.read_info().map_err(bad)?;
    let info = reader.info();
    if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight {
        return Err(crate::error::parameter(
            path,
            format!(
                "expected an 8-bit RGB PNG, found {:?} {:?}",
                info.color_type, info.bit_depth
            ),
        ));
    }
    let (w, h) = (info.width as usize, info.height as usize);
    limits::check_shape(path, &[h as u64, w as u64, 3], 1)?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| crate::error::limits(path, "PNG image exceeds the size limit"))?;
    limits::check_memory(path, &format!("decoding this {w}x{h} PNG"), size as u128)?;
    let mut buf = limits::try_zeroed(path, size)?;
    let frame = reader.next_frame(&mut buf).map_err(bad)?;
    buf.truncate(frame.buffer_size());
    ndarray::Array3::from_shape_vec((h, w, 3), buf)
        .map_err(|e| decoding(path, format!("PNG data does not fill {h} x {w} x 3: {e}")))
}

/// The file name of frame `t` of `frames` frames: `frame_00000.png` (at least five digits).
///
/// ```
/// assert_eq!(codedcam_io::png_frames::frame_name(7, 40), "frame_00007.png");
/// assert_eq!(codedcam_io::png_frames::frame_name(7, 200_000), "frame_000007.png");
/// ```
pub fn frame_name(t: usize, frames: usize) -> String {
    let digits = frames.saturating_sub(1).to_string().len().max(5);
    format!("frame_{t:0digits$}.png")
}

/// Writes a video `(T, H, W)` as a folder of grey PNG frames `frame_00000.png`, ... through a temporary folder
/// renamed into place (see [`crate::atomic::write_dir`] for when an existing folder is replaced).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let out = dir.path().join("recon");
/// let v = ndarray::Array3::<f32>::zeros((4, 8, 8));
/// codedcam_io::png_frames::write_frames(&out, v.view(), codedcam_io::png_frames::BitDepth::Eight).unwrap();
/// assert_eq!(codedcam_io::png_frames::list_frames(&out).unwrap().len(), 4);
/// ```
pub fn write_frames(dir: impl AsRef<Path>, video: ArrayView3<f32>, depth: BitDepth) -> Result<()> {
    let dir = dir.as_ref();
    let t = video.shape()[0];
    if t == 0 {
        return Err(encoding(dir, "cannot write a video of 0 frames"));
    }
    atomic::write_dir(dir, |tmp| {
        for (k, frame) in video.axis_iter(Axis(0)).enumerate() {
            let p = tmp.join(frame_name(k, t));
            let f = File::create(&p)
                .map_err(|e| Error::io(dir.join(frame_name(k, t)), "cannot create", e))?;
            let mut w = std::io::BufWriter::new(f);
            let target = dir.join(frame_name(k, t));
            encode_png(&target, &mut w, frame, depth)?;
            use std::io::Write;
            w.flush()
                .map_err(|e| Error::io(&target, "cannot write", e))?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::natural_cmp;
    use std::cmp::Ordering;

    #[test]
    fn natural_order() {
        assert_eq!(natural_cmp("a2.png", "a10.png"), Ordering::Less);
        assert_eq!(natural_cmp("a010.png", "a9.png"), Ordering::Greater);
        assert_eq!(natural_cmp("b1.png", "a2.png"), Ordering::Greater);
        assert_eq!(natural_cmp("a.png", "a1.png"), Ordering::Less);
        // Equal numbers with different zero padding still have a fixed order.
        assert_ne!(natural_cmp("a01.png", "a1.png"), Ordering::Equal);
    }
}
