//! Multi-page TIFF stacks (what scientific cameras, ImageJ/Fiji and `tifffile` write), through the `tiff` crate
//! of image-rs.
//!
//! Reading: every page of the file's main sequence must be greyscale (one sample per pixel) of the same size
//! and sample type: 8-, 16-, 32- or 64-bit integers (unsigned or signed) or 32- or 64-bit floats, stored in
//! strips or tiles, uncompressed, PackBits, LZW or Deflate compressed, with or without a predictor, either
//! byte order. A file of `N > 1` pages is returned as an `(N, H, W)` array, a single page as an `(H, W)` one
//! (as `tifffile.imread` does), values in the stored type. Colour, palette, bilevel and 16-bit-float pages are
//! an [`crate::Error::Unsupported`] error naming the page. Each page's size, and the stack's, are checked
//! against [`crate::limits`] before its pixels are decoded.
//!
//! Writing ([`write_tiff`]): an `(H, W)` image or an `(N, H, W)` stack of `u8`, `u16` or `f32` values, one
//! uncompressed greyscale page per image, little-endian, atomically.

use crate::array::{limits, Array, Element};
use crate::atomic;
use crate::error::{decoding, encoding, unsupported, Error, Result};
use ndarray::{ArrayBase, ArrayD, Axis, Data, Dimension, IxDyn};
use std::path::Path;
use tiff::decoder::{Decoder, DecodingResult, Limits};
use tiff::{ColorType, TiffError};

fn tiff_error(path: &Path, page: usize, e: TiffError) -> Error {
    match e {
        TiffError::UnsupportedError(u) => unsupported(path, format!("page {page}: {u}")),
        TiffError::LimitsExceeded => crate::error::limits(
            path,
            format!("page {page}: the TIFF asks for more than the decoder's limits"),
        ),
        TiffError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => decoding(
            path,
            format!("truncated TIFF file: page {page} ends before its data does ({io})"),
        ),
        other => decoding(path, format!("corrupt TIFF file: page {page}: {other}")),
    }
}

/// Reads a TIFF file as an [`Array`]: `(N, H, W)` for `N > 1` pages, `(H, W)` for one (see the module docs).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("stack.tif");
/// let v = ndarray::Array3::<u16>::from_shape_fn((3, 2, 4), |(t, y, x)| (1000 * t + 10 * y + x) as u16);
/// codedcam_io::tiff_stack::write_tiff(&p, &v).unwrap();
/// assert_eq!(codedcam_io::tiff_stack::read_tiff(&p).unwrap(), codedcam_io::Array::U16(v.into_dyn()));
/// ```
pub fn read_tiff(path: impl AsRef<Path>) -> Result<Array> {
    let path = path.as_ref();
    let len = std::fs::metadata(path)
        .map_err(|e| Error::io(path, "cannot open", e))?
        .len();
    if len > limits::MAX_BYTES {
        return Err(crate::error::limits(
            path,
            format!(
                "file of {len} bytes exceeds the limit of {} bytes",
                limits::MAX_BYTES
            ),
        ));
    }
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, "cannot open", e))?;
    let mut limits_ = Limits::default();
    limits_.decoding_buffer_size = limits::MAX_BYTES as usize;
    let mut dec = Decoder::new(std::io::BufReader::new(file))
        .map_err(|e| tiff_error(path, 0, e))?
        .with_limits(limits_);
    let mut pages: Vec<DecodingResult> = Vec::new();
    let mut first: Option<((u32, u32), ColorType)> = None;
    loop {
        let page = pages.len();
        let (w, h) = dec.dimensions().map_err(|e| tiff_error(path, page, e))?;
        let color = dec.colortype().map_err(|e| tiff_error(path, page, e))?;
        let bits = match color {
            ColorType::Gray(b) if matches!(b, 8 | 16 | 32 | 64) => b,
            ColorType::Gray(b) => {
                return Err(unsupported(
                    path,
                    format!("page {page} has {b}-bit samples; expected 8, 16, 32 or 64 bits"),
                ))
            }
            other => {
                return Err(unsupported(
                    path,
                    format!(
                        "page {page} is {other:?}; expected greyscale pages (one sample per pixel)"
                    ),
                ))
            }
        };
        match first {
            None => first = Some(((w, h), color)),
            Some(((w0, h0), c0)) if (w0, h0) != (w, h) || c0 != color => {
                return Err(decoding(
                    path,
                    format!(
                        "page {page} is {w}x{h} {color:?} but page 0 is {w0}x{h0} {c0:?}; every page of a stack \
                         must have the same size and sample type"
                    ),
                ))
            }
            Some(_) => {}
        }
        limits::check_shape(
            path,
            &[page as u64 + 1, h as u64, w as u64],
            bits as u64 / 8,
        )?;
        // The pages read so far and the stack they are copied into.
        limits::check_memory(
            path,
            &format!("decoding {} pages of {w}x{h} pixels", page + 1),
            2 * (page as u128 + 1) * h as u128 * w as u128 * (bits as u128 / 8),
        )?;
        let data = dec.read_image().map_err(|e| tiff_error(path, page, e))?;
        if let DecodingResult::F16(_) = data {
            return Err(unsupported(
                path,
                format!("page {page} holds 16-bit floats"),
            ));
        }
        pages.push(data);
        if !dec.more_images() {
            break;
        }
        dec.next_image()
            .map_err(|e| tiff_error(path, page + 1, e))?;
    }
    let ((w, h), _) = first.expect("one page at least");
    let shape: Vec<usize> = if pages.len() == 1 {
        vec![h as usize, w as usize]
    } else {
        vec![pages.len(), h as usize, w as usize]
    };
    macro_rules! stack {
        ($v:ident) => {{
            let mut all = Vec::with_capacity(shape.iter().product());
            for p in pages {
                match p {
                    DecodingResult::$v(d) => all.extend_from_slice(&d),
                    // The same bits per sample, but another sample format (unsigned, signed, float).
                    _ => {
                        return Err(decoding(
                            path,
                            "its pages hold different sample formats (e.g. unsigned integers and floats); \
                             every page of a stack must have the same sample type",
                        ))
                    }
                }
            }
            ArrayD::from_shape_vec(IxDyn(&shape), all)
                .map(Element::wrap)
                .map_err(|e| {
                    decoding(
                        path,
                        format!("corrupt TIFF file: page data does not fill {w}x{h}: {e}"),
                    )
                })
        }};
    }
    match &pages[0] {
        DecodingResult::U8(_) => stack!(U8),
        DecodingResult::U16(_) => stack!(U16),
        DecodingResult::U32(_) => stack!(U32),
        DecodingResult::U64(_) => stack!(U64),
        DecodingResult::I8(_) => stack!(I8),
        DecodingResult::I16(_) => stack!(I16),
        DecodingResult::I32(_) => stack!(I32),
        DecodingResult::I64(_) => stack!(I64),
        DecodingResult::F32(_) => stack!(F32),
        DecodingResult::F64(_) => stack!(F64),
        DecodingResult::F16(_) => unreachable!("refused above"),
    }
}

mod sealed {
    pub trait Sealed {}
}

/// A sample type [`write_tiff`] writes: `u8`, `u16`, `f32` (sealed).
///
/// ```
/// fn writable<T: codedcam_io::tiff_stack::TiffSample>() {}
/// writable::<f32>();
/// ```
pub trait TiffSample: Element + sealed::Sealed {
    #[doc(hidden)]
    fn write_page<W: std::io::Write + std::io::Seek>(
        enc: &mut tiff::encoder::TiffEncoder<W>,
        w: u32,
        h: u32,
        data: &[Self],
    ) -> tiff::TiffResult<()>;
}

macro_rules! sample {
    ($t:ty, $c:ident) => {
        impl sealed::Sealed for $t {}
        impl TiffSample for $t {
            fn write_page<W: std::io::Write + std::io::Seek>(
                enc: &mut tiff::encoder::TiffEncoder<W>,
                w: u32,
                h: u32,
                data: &[Self],
            ) -> tiff::TiffResult<()> {
                enc.write_image::<tiff::encoder::colortype::$c>(w, h, data)
            }
        }
    };
}
sample!(u8, Gray8);
sample!(u16, Gray16);
sample!(f32, Gray32Float);

/// Writes an `(H, W)` image as a one-page TIFF or an `(N, H, W)` stack as an `N`-page TIFF, greyscale, in the
/// array's type (`u8`, `u16` or `f32`), uncompressed; atomically (see [`crate::atomic`]). Float values are
/// written as they are (they must be finite).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("video.tif");
/// let v = ndarray::Array3::<f32>::from_elem((4, 3, 5), 0.5);
/// codedcam_io::tiff_stack::write_tiff(&p, &v).unwrap();
/// assert_eq!(codedcam_io::load_video(&p, None).unwrap(), v);
/// ```
pub fn write_tiff<T: TiffSample, S: Data<Elem = T>, D: Dimension>(
    path: impl AsRef<Path>,
    array: &ArrayBase<S, D>,
) -> Result<()> {
    let path = path.as_ref();
    let a = array.view().into_dyn();
    let a = match a.ndim() {
        2 => a.insert_axis(Axis(0)),
        3 => a,
        n => {
            return Err(encoding(
                path,
                format!(
                    "a TIFF stack holds an (H, W) image or an (N, H, W) stack, not a {n}-D array"
                ),
            ))
        }
    };
    let (n, h, w) = (a.shape()[0], a.shape()[1], a.shape()[2]);
    if n == 0 || h == 0 || w == 0 {
        return Err(encoding(
            path,
            format!("cannot write an empty {n}x{h}x{w} stack"),
        ));
    }
    let (Ok(w32), Ok(h32)) = (u32::try_from(w), u32::try_from(h)) else {
        return Err(encoding(
            path,
            format!("a {h}x{w} page does not fit TIFF's 32-bit sizes"),
        ));
    };
    if let Some((i, v)) = a.iter().enumerate().find(|(_, v)| !v.to_f64().is_finite()) {
        return Err(encoding(
            path,
            format!("value {v} at flat index {i} is not finite"),
        ));
    }
    // The encoder needs Seek; encode in memory (the limits bound the size), then write atomically. Classic
    // TIFF holds at most 4 GiB.
    let bytes = (n * h * w * std::mem::size_of::<T>()) as u64;
    if bytes > u32::MAX as u64 - (1 << 20) {
        return Err(encoding(
            path,
            format!("{bytes} bytes of pixels do not fit a classic TIFF file (4 GiB)"),
        ));
    }
    let mut buf = std::io::Cursor::new(Vec::with_capacity(bytes as usize + 4096));
    {
        let mut enc = tiff::encoder::TiffEncoder::new(&mut buf)
            .map_err(|e| encoding(path, format!("cannot encode TIFF: {e}")))?;
        for page in a.outer_iter() {
            let data = page.as_standard_layout();
            let data = data.as_slice().expect("standard layout");
            T::write_page(&mut enc, w32, h32, data)
                .map_err(|e| encoding(path, format!("cannot encode TIFF: {e}")))?;
        }
    }
    let bytes = buf.into_inner();
    atomic::write_file(path, |out| {
        out.write_all(&bytes)
            .map_err(|e| Error::io(path, "cannot write", e))
    })
}
