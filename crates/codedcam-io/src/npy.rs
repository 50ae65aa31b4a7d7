//! NumPy `.npy` files.
//!
//! Reading uses `npyz` to parse the header (dtype, shape, order) and then reads the raw data itself, so a
//! truncated file or a hostile header is reported before anything large is allocated. Supported dtypes:
//! `u1 u2 u4 u8 i1 i2 i4 i8 f4 f8` in either byte order, `|b1` (bool, read as `u8` 0/1) and `f2` (float16, as
//! written by `codedcam dict pack`: widened exactly to `f32`); C order only.
//!
//! Writing produces exactly the bytes `numpy.save` (NumPy 2.x, format version 1.0) writes for the same
//! array: little-endian, C order, the header padded with spaces to a multiple of 64 bytes after numpy's
//! spare room for growing the first axis.

use crate::array::{each, limits, Array, DType, Element};
use crate::atomic;
use crate::error::{decoding, unsupported, Error, Result};
use ndarray::{ArrayBase, ArrayD, Data, Dimension, IxDyn};
use npyz::{Order, TypeChar};
use std::fs::File;
use std::io::Read;
use std::path::Path;

const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// The longest header text accepted (numpy itself writes a few hundred bytes at most).
const MAX_HEADER: usize = 1 << 20;

/// Reads a `.npy` file.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("a.npy");
/// codedcam_io::npy::write(&p, &ndarray::arr2(&[[1u16, 2], [3, 4]])).unwrap();
/// let a = codedcam_io::npy::read(&p).unwrap();
/// assert_eq!(a, codedcam_io::Array::U16(ndarray::arr2(&[[1u16, 2], [3, 4]]).into_dyn()));
/// ```
pub fn read(path: impl AsRef<Path>) -> Result<Array> {
    read_typed(path.as_ref()).map(|(a, _)| a)
}

/// Reads a `.npy` file; the flag says whether it stores booleans (`|b1`, returned as `u8` 0/1).
pub(crate) fn read_typed(path: &Path) -> Result<(Array, bool)> {
    crate::require_regular(path)?;
    let mut f = File::open(path).map_err(|e| Error::io(path, "cannot open", e))?;
    let file_len = f
        .metadata()
        .map_err(|e| Error::io(path, "cannot read metadata", e))?
        .len();

    // The fixed preamble: magic, version, header length.
    let mut pre = [0u8; 12];
    let got = read_up_to(&mut f, &mut pre[..10]).map_err(|e| Error::io(path, "cannot read", e))?;
    if got < 10 || &pre[..6] != MAGIC {
        return Err(decoding(
            path,
            "not a .npy file: it does not start with the magic bytes \\x93NUMPY",
        ));
    }
    let (major, minor) = (pre[6], pre[7]);
    let (pre_len, text_len) = match major {
        1 => (10usize, u16::from_le_bytes([pre[8], pre[9]]) as usize),
        2 | 3 => {
            let n = read_up_to(&mut f, &mut pre[10..12])
                .map_err(|e| Error::io(path, "cannot read", e))?;
            if n < 2 {
                return Err(decoding(path, "truncated .npy header"));
            }
            (
                12usize,
                u32::from_le_bytes([pre[8], pre[9], pre[10], pre[11]]) as usize,
            )
        }
        _ => {
            return Err(unsupported(
                path,
                format!(
                ".npy format version {major}.{minor} is not supported (expected 1.0, 2.0 or 3.0)"
            ),
            ))
        }
    };
    if text_len > MAX_HEADER {
        return Err(crate::error::limits(
            path,
            format!(".npy header claims {text_len} bytes, more than the limit of {MAX_HEADER}"),
        ));
    }
    let mut head = pre[..pre_len].to_vec();
    head.resize(pre_len + text_len, 0);
    let n =
        read_up_to(&mut f, &mut head[pre_len..]).map_err(|e| Error::io(path, "cannot read", e))?;
    if n < text_len {
        return Err(decoding(
            path,
            format!("truncated .npy header: it claims {text_len} bytes, the file holds {n}"),
        ));
    }
    let text = String::from_utf8_lossy(&head[pre_len..]).into_owned();
    // Guard against absurd shapes before npyz multiplies them, and against deep nesting, on which npyz's
    // header parser takes time exponential in the depth (found by fuzzing: 100 '{' took minutes).
    precheck_nesting(path, &text)?;
    precheck_shape(path, &text)?;
    let header = npyz::NpyHeader::from_reader(&head[..]).map_err(|e| {
        decoding(
            path,
            format!("corrupt .npy header ({e}): {:?}", text.trim_end()),
        )
    })?;

    let (dtype, big, is_bool) = map_dtype(path, &header.dtype())?;
    let is_half = is_float16(&header.dtype());
    // Bytes per stored element (float16 is stored in 2 and read as f32).
    let stored = if is_half { 2 } else { dtype.size() as u64 };
    if header.order() == Order::Fortran {
        return Err(unsupported(
            path,
            "Fortran-order .npy files are not supported; save a C-order array (numpy.ascontiguousarray)",
        ));
    }
    let shape: Vec<u64> = header.shape().to_vec();
    let count = limits::check_shape(path, &shape, dtype.size() as u64)?;
    let need = count as u64 * stored;
    let have = file_len.saturating_sub(head.len() as u64);
    if have < need {
        return Err(decoding(
            path,
            format!(
                "truncated .npy: header says {} {} values ({} bytes), file holds {}",
                shape_product_text(&shape),
                dtype_label(dtype, is_bool),
                need,
                have
            ),
        ));
    }
    if have > need {
        return Err(decoding(
            path,
            format!(
                "corrupt .npy: header says {} {} values ({} bytes), file holds {} bytes of data ({} extra)",
                shape_product_text(&shape),
                dtype_label(dtype, is_bool),
                need,
                have,
                have - need
            ),
        ));
    }
    // The working set of reading it: the bytes, their decoded copy (wider types) and the f32 conversion
    // every loader makes.
    let decoded = if stored > 1 {
        count as u128 * dtype.size() as u128
    } else {
        0
    };
    limits::check_memory(
        path,
        "reading it",
        need as u128 + decoded + count as u128 * 4,
    )?;
    let mut raw = limits::try_zeroed(path, need as usize)?;
    f.read_exact(&mut raw)
        .map_err(|e| Error::io(path, "cannot read the data", e))?;
    let dims: Vec<usize> = shape.iter().map(|&d| d as usize).collect();
    if is_bool && let Some(i) = raw.iter().position(|&b| b > 1) {
        return Err(decoding(
            path,
            format!(
                "corrupt bool .npy: byte {} at flat index {i} is neither 0 nor 1",
                raw[i]
            ),
        ));
    }
    if is_half {
        let v: Vec<f32> = raw
            .chunks_exact(2)
            .map(|c| {
                let bits = if big {
                    u16::from_be_bytes([c[0], c[1]])
                } else {
                    u16::from_le_bytes([c[0], c[1]])
                };
                half::f16::from_bits(bits).to_f32()
            })
            .collect();
        return Ok((Array::F32(shaped(path, &dims, v)?), false));
    }
    let arr = match dtype {
        DType::U8 => Array::U8(shaped(path, &dims, raw)?),
        DType::U16 => Array::U16(shaped(path, &dims, decode::<u16>(&raw, big))?),
        DType::U32 => Array::U32(shaped(path, &dims, decode::<u32>(&raw, big))?),
        DType::U64 => Array::U64(shaped(path, &dims, decode::<u64>(&raw, big))?),
        DType::I8 => Array::I8(shaped(path, &dims, decode::<i8>(&raw, big))?),
        DType::I16 => Array::I16(shaped(path, &dims, decode::<i16>(&raw, big))?),
        DType::I32 => Array::I32(shaped(path, &dims, decode::<i32>(&raw, big))?),
        DType::I64 => Array::I64(shaped(path, &dims, decode::<i64>(&raw, big))?),
        DType::F32 => Array::F32(shaped(path, &dims, decode::<f32>(&raw, big))?),
        DType::F64 => Array::F64(shaped(path, &dims, decode::<f64>(&raw, big))?),
    };
    Ok((arr, is_bool))
}

/// Writes an array as `.npy` (little-endian, C order, format 1.0), byte for byte as `numpy.save` would.
/// The file is written to a temporary file beside `path` and renamed into place.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("v.npy");
/// codedcam_io::npy::write(&p, &ndarray::Array3::<f32>::zeros((2, 3, 4))).unwrap();
/// assert_eq!(std::fs::metadata(&p).unwrap().len(), 128 + 2 * 3 * 4 * 4);
/// ```
pub fn write<T: Element, S: Data<Elem = T>, D: Dimension>(
    path: impl AsRef<Path>,
    array: &ArrayBase<S, D>,
) -> Result<()> {
    let path = path.as_ref();
    let header = header_bytes(array);
    atomic::write_file(path, |w| {
        let fail = |e| Error::io(path, "cannot write", e);
        w.write_all(&header).map_err(fail)?;
        // The values in blocks of 64 KiB: no copy of the whole array.
        let mut buf = Vec::with_capacity(WRITE_BLOCK * T::DTYPE.size());
        let mut values = array.iter();
        loop {
            buf.clear();
            for &v in values.by_ref().take(WRITE_BLOCK) {
                v.push_le(&mut buf);
            }
            if buf.is_empty() {
                return Ok(());
            }
            w.write_all(&buf).map_err(fail)?;
        }
    })
}

/// Values per block written by [`write`].
const WRITE_BLOCK: usize = 16 * 1024;

/// Writes an [`Array`] as `.npy` in its own dtype (see [`fn@write`]).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("m.npy");
/// let a = codedcam_io::Array::U8(ndarray::Array2::<u8>::ones((2, 2)).into_dyn());
/// codedcam_io::npy::write_array(&p, &a).unwrap();
/// assert_eq!(codedcam_io::npy::read(&p).unwrap(), a);
/// ```
pub fn write_array(path: impl AsRef<Path>, array: &Array) -> Result<()> {
    each!(array, a => write(path, a))
}

/// The header of the `.npy` file for an array (magic, version, length, dictionary, padding), as
/// `numpy.save` writes it; the values follow it.
fn header_bytes<T: Element, S: Data<Elem = T>, D: Dimension>(array: &ArrayBase<S, D>) -> Vec<u8> {
    let shape = array.shape();
    let shape_repr = match shape.len() {
        0 => "()".to_string(),
        1 => format!("({},)", shape[0]),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut text = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}",
        T::DTYPE.npy_descr(),
        shape_repr
    );
    // numpy leaves room to grow the first axis in place: 21 digits minus those of shape[0].
    if let Some(first) = shape.first() {
        let digits = first.to_string().len();
        text.push_str(&" ".repeat(21usize.saturating_sub(digits)));
    }
    let hlen = text.len() + 1;
    let pad_for = |len_bytes: usize| 64 - ((8 + len_bytes + hlen) % 64);
    let (version, len_bytes) = if hlen + pad_for(2) <= u16::MAX as usize {
        (1u8, 2usize)
    } else {
        (2u8, 4usize)
    };
    let pad = pad_for(len_bytes);
    let total_text = hlen + pad;
    let mut out = Vec::with_capacity(8 + len_bytes + total_text);
    out.extend_from_slice(MAGIC);
    out.push(version);
    out.push(0);
    if len_bytes == 2 {
        out.extend_from_slice(&(total_text as u16).to_le_bytes());
    } else {
        out.extend_from_slice(&(total_text as u32).to_le_bytes());
    }
    out.extend_from_slice(text.as_bytes());
    out.extend(std::iter::repeat_n(b' ', pad));
    out.push(b'\n');
    out
}

fn read_up_to(f: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match f.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// The deepest bracket nesting a `.npy` header may have: the dictionary, a structured dtype's list of
/// fields, a field's tuple and its shape tuple.
const MAX_NESTING: usize = 4;

/// Refuses a header whose brackets nest deeper than [`MAX_NESTING`]. Brackets inside quoted strings count too:
/// telling a string from the rest needs Python's escapes (`\N{...}` runs to the next `}` and can hide a
/// closing quote), and a guess that differs from npyz's parser let a header with 120 unquoted `[` through
/// (found by fuzzing, `fuzz/regressions/calibration/`). No header numpy writes for a supported dtype has a
/// bracket inside a string.
fn precheck_nesting(path: &Path, text: &str) -> Result<()> {
    let (mut depth, mut deepest) = (0usize, 0usize);
    for c in text.chars() {
        match c {
            '(' | '[' | '{' => {
                depth += 1;
                deepest = deepest.max(depth);
            }
            ')' | ']' | '}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    if deepest > MAX_NESTING {
        return Err(decoding(
            path,
            format!(
                "corrupt .npy header: its brackets nest {deepest} deep (a .npy header is a dictionary of \
                 at most {MAX_NESTING} levels)"
            ),
        ));
    }
    Ok(())
}

/// Finds the `'shape': (...)` tuple in the header text and checks its product against the limits, so that a
/// hostile shape is a limits error rather than an overflow inside the header parser. Anything unparsable is
/// left to npyz, which reports it as a corrupt header.
fn precheck_shape(path: &Path, text: &str) -> Result<()> {
    let Some(k) = text.find("'shape'") else {
        return Ok(());
    };
    let rest = &text[k..];
    let (Some(open), Some(close)) = (rest.find('('), rest.find(')')) else {
        return Ok(());
    };
    if close < open {
        return Ok(());
    }
    let mut dims = Vec::new();
    for part in rest[open + 1..close].split(',') {
        let part = part.trim().trim_end_matches('L');
        if part.is_empty() {
            continue;
        }
        match part.parse::<u128>() {
            Ok(d) => dims.push(d.min(u64::MAX as u128) as u64),
            Err(_) => {
                if part.chars().all(|c| c.is_ascii_digit()) {
                    dims.push(u64::MAX); // more digits than u128 holds
                } else {
                    return Ok(());
                }
            }
        }
    }
    limits::check_shape(path, &dims, 1).map(|_| ())
}

/// Whether the dtype is float16 (`f2`), which is read as f32.
fn is_float16(dt: &npyz::DType) -> bool {
    matches!(dt, npyz::DType::Plain(ts) if ts.type_char() == TypeChar::Float && ts.size_field() == 2)
}

fn map_dtype(path: &Path, dt: &npyz::DType) -> Result<(DType, bool, bool)> {
    let ts = match dt {
        npyz::DType::Plain(ts) => ts,
        other => {
            return Err(unsupported(
                path,
                format!(
                    "structured or sub-array dtype {} is not supported; expected a plain numeric dtype \
                     (u1, u2, u4, u8, i1, i2, i4, i8, f4, f8, b1)",
                    other.descr()
                ),
            ))
        }
    };
    let big = matches!(ts.endianness(), npyz::Endianness::Big);
    let size = ts.size_field();
    let d = match (ts.type_char(), size) {
        (TypeChar::Bool, 1) => return Ok((DType::U8, false, true)),
        (TypeChar::Uint, 1) => DType::U8,
        (TypeChar::Uint, 2) => DType::U16,
        (TypeChar::Uint, 4) => DType::U32,
        (TypeChar::Uint, 8) => DType::U64,
        (TypeChar::Int, 1) => DType::I8,
        (TypeChar::Int, 2) => DType::I16,
        (TypeChar::Int, 4) => DType::I32,
        (TypeChar::Int, 8) => DType::I64,
        (TypeChar::Float, 2) => return Ok((DType::F32, big, false)),
        (TypeChar::Float, 4) => DType::F32,
        (TypeChar::Float, 8) => DType::F64,
        _ => {
            let name = match (ts.type_char(), size) {
                (TypeChar::Complex, 8) => " (complex64)",
                (TypeChar::Complex, 16) => " (complex128)",
                _ => "",
            };
            return Err(unsupported(
                path,
                format!(
                    "dtype '{ts}'{name} is not supported; expected one of u1, u2, u4, u8, i1, i2, i4, i8, f2, f4, f8, b1"
                ),
            ));
        }
    };
    Ok((d, big, false))
}

fn dtype_label(d: DType, is_bool: bool) -> &'static str {
    if is_bool {
        "bool"
    } else {
        d.name()
    }
}

fn shape_product_text(shape: &[u64]) -> String {
    if shape.is_empty() {
        "1".to_string()
    } else {
        shape
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join("*")
    }
}

fn decode<T: Element>(raw: &[u8], big: bool) -> Vec<T> {
    let s = T::DTYPE.size();
    raw.chunks_exact(s).map(|c| T::from_bytes(c, big)).collect()
}

fn shaped<T>(path: &Path, dims: &[usize], data: Vec<T>) -> Result<ArrayD<T>> {
    ArrayD::from_shape_vec(IxDyn(dims), data)
        .map_err(|e| decoding(path, format!("internal shape error: {e}")))
}
