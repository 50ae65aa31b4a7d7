//! MATLAB v5 `.mat` files (what `save -v7` and `save -v6` write), compressed elements included.
//!
//! Every numeric class is read: `int8 .. uint64`, `single`, `double`, `logical` (as `u8`). Values keep the
//! type in which they are *stored*: MATLAB saves a `double` array whose values all fit a smaller integer type
//! in that type (the benchmark's `orig`, class `double`, is stored as `uint8`), and this reader returns such an
//! array as that integer type, which is lossless; [`MatVariable::class`] tells the MATLAB class. Integer-class
//! arrays are returned in their class's type.
//!
//! MATLAB stores arrays column-major. A 2-D `(H, W)` variable is returned as `(H, W)` and a 3-D `(H, W, T)`
//! variable as `(T, H, W)` (frame `t` is MATLAB's `A(:, :, t + 1)`); more than three dimensions, complex,
//! sparse, cell, struct, char and object variables are listed by [`MatFile::variables`] but cannot be loaded.
//!
//! MATLAB v7.3 files (HDF5, what `save -v7.3` writes) are read by the same [`MatFile`], with the same
//! layout, variable listing and limits, when the crate is built with the cargo feature `hdf5` (the
//! `hdf5-metno` bindings to the system's HDF5 library, Debian's `libhdf5-dev`): MATLAB's `MATLAB_class`
//! attributes give the class, `logical` included, and chunked, deflate-compressed datasets are read through
//! HDF5's filters. Unlike v5, v7.3 stores every array in its class's own type. Without the feature a v7.3
//! file is an [`crate::Error::Unsupported`] error naming the feature.
//!
//! The reader was written for this crate (with `flate2` for the zlib streams) rather than taken from the
//! `matfile` crate: `matfile` 0.5 reads the benchmark files correctly, but it prints to stdout/stderr, it
//! silently drops the variables after a truncated or corrupt element, it rejects `int32` arrays (a wrong class
//! mapping), it returns every compacted `double` as `f64` without saying how it was stored, and it has no size
//! limits.

use crate::array::{limits, Array, Element};
use crate::error::{decoding, parameter, unsupported, Error, Result};
use ndarray::{ArrayD, IxDyn};
use std::path::{Path, PathBuf};

// Data types (miXXX).
const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;

/// The MATLAB class of a variable.
///
/// ```
/// assert_eq!(codedcam_io::mat::MatClass::Double.name(), "double");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MatClass {
    /// `cell`.
    Cell,
    /// `struct`.
    Struct,
    /// `object`.
    Object,
    /// `char`.
    Char,
    /// `sparse`.
    Sparse,
    /// `double`.
    Double,
    /// `single`.
    Single,
    /// `int8`.
    Int8,
    /// `uint8`.
    UInt8,
    /// `int16`.
    Int16,
    /// `uint16`.
    UInt16,
    /// `int32`.
    Int32,
    /// `uint32`.
    UInt32,
    /// `int64`.
    Int64,
    /// `uint64`.
    UInt64,
    /// `logical` (stored as class `uint8` with the logical flag).
    Logical,
    /// Any other class (function handle, opaque, ...), with its code.
    Other(u8),
}

impl MatClass {
    fn from_code(c: u8, logical: bool) -> MatClass {
        match c {
            1 => MatClass::Cell,
            2 => MatClass::Struct,
            3 => MatClass::Object,
            4 => MatClass::Char,
            5 => MatClass::Sparse,
            6 => MatClass::Double,
            7 => MatClass::Single,
            8 => MatClass::Int8,
            9 if logical => MatClass::Logical,
            9 => MatClass::UInt8,
            10 => MatClass::Int16,
            11 => MatClass::UInt16,
            12 => MatClass::Int32,
            13 => MatClass::UInt32,
            14 => MatClass::Int64,
            15 => MatClass::UInt64,
            other => MatClass::Other(other),
        }
    }

    /// MATLAB's name of the class.
    ///
    /// ```
    /// assert_eq!(codedcam_io::mat::MatClass::UInt16.name(), "uint16");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            MatClass::Cell => "cell",
            MatClass::Struct => "struct",
            MatClass::Object => "object",
            MatClass::Char => "char",
            MatClass::Sparse => "sparse",
            MatClass::Double => "double",
            MatClass::Single => "single",
            MatClass::Int8 => "int8",
            MatClass::UInt8 => "uint8",
            MatClass::Int16 => "int16",
            MatClass::UInt16 => "uint16",
            MatClass::Int32 => "int32",
            MatClass::UInt32 => "uint32",
            MatClass::Int64 => "int64",
            MatClass::UInt64 => "uint64",
            MatClass::Logical => "logical",
            MatClass::Other(_) => "unknown",
        }
    }

    /// Whether variables of this class can be loaded (numeric classes and logical).
    ///
    /// ```
    /// use codedcam_io::mat::MatClass;
    /// assert!(MatClass::Logical.is_numeric() && !MatClass::Struct.is_numeric());
    /// ```
    pub fn is_numeric(self) -> bool {
        !matches!(
            self,
            MatClass::Cell
                | MatClass::Struct
                | MatClass::Object
                | MatClass::Char
                | MatClass::Sparse
                | MatClass::Other(_)
        )
    }
}

/// A variable of a `.mat` file, as listed by [`MatFile::variables`].
///
/// ```
/// use codedcam_io::mat::{MatClass, MatVariable};
/// let v = MatVariable { name: "mask".into(), class: MatClass::Single, dims: vec![256, 256, 8], complex: false };
/// assert_eq!(v.describe(), "mask (single, 256x256x8)");
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct MatVariable {
    /// The variable's name.
    pub name: String,
    /// Its MATLAB class.
    pub class: MatClass,
    /// Its dimensions as MATLAB reports them (column-major, e.g. `[H, W, T]`).
    pub dims: Vec<usize>,
    /// Whether it is complex.
    pub complex: bool,
}

impl MatVariable {
    /// A one-line description, e.g. `"orig (double, 256x256x40)"`.
    ///
    /// ```
    /// let v = codedcam_io::mat::MatVariable {
    ///     name: "orig".into(), class: codedcam_io::mat::MatClass::Double, dims: vec![256, 256, 40], complex: false,
    /// };
    /// assert_eq!(v.describe(), "orig (double, 256x256x40)");
    /// ```
    pub fn describe(&self) -> String {
        let dims: Vec<String> = self.dims.iter().map(|d| d.to_string()).collect();
        format!(
            "{} ({}{}, {})",
            self.name,
            if self.complex { "complex " } else { "" },
            self.class.name(),
            dims.join("x")
        )
    }
}

struct Entry {
    info: MatVariable,
    /// The miMATRIX element's body (after its tag), decompressed if needed.
    body: Vec<u8>,
}

/// A parsed MATLAB file (v5, or v7.3 with the feature `hdf5`): the list of its variables, each loadable by
/// name.
///
/// ```
/// // Written by scipy.io.savemat: `video` is a MATLAB 5x4x3 (H, W, T) double array, `frame` a 5x4 one.
/// let p = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mat/v5_double.mat");
/// let m = codedcam_io::mat::MatFile::open(p).unwrap();
/// let names: Vec<&str> = m.variables().iter().map(|v| v.name.as_str()).collect();
/// assert_eq!(names, ["video", "frame"]);
/// let video = m.load("video").unwrap();
/// assert_eq!((video.dtype(), video.shape()), (codedcam_io::DType::F64, &[3usize, 5, 4][..]));
/// ```
pub struct MatFile {
    path: PathBuf,
    big_endian: bool,
    entries: Vec<Entry>,
    /// The open HDF5 file of a v7.3 file (whose entries then have empty bodies).
    v73: Option<crate::mat73::Mat73>,
}

struct Cursor<'a> {
    path: &'a Path,
    buf: &'a [u8],
    pos: usize,
    big: bool,
    what: &'a str,
}

impl<'a> Cursor<'a> {
    fn u32(&mut self) -> Result<u32> {
        let b = self.take(4)?;
        let a = [b[0], b[1], b[2], b[3]];
        Ok(if self.big {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        })
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if self.buf.len() - self.pos < n {
            return Err(decoding(
                self.path,
                format!(
                    "truncated .mat file: {} needs {n} more bytes at offset {}, only {} left",
                    self.what,
                    self.pos,
                    self.buf.len() - self.pos
                ),
            ));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }
    /// Reads an element tag, small or long format; returns (type, byte count, padded byte count).
    fn tag(&mut self) -> Result<(u32, usize, usize)> {
        let first = self.u32()?;
        if first >> 16 != 0 {
            // Small data element: type in the low half, size in the high half, data in the next 4 bytes.
            let n = (first >> 16) as usize;
            if n > 4 {
                return Err(decoding(
                    self.path,
                    format!(
                        "corrupt .mat file: small element of {n} bytes at offset {}",
                        self.pos - 4
                    ),
                ));
            }
            Ok((first & 0xffff, n, 4))
        } else {
            let n = self.u32()? as usize;
            Ok((first, n, n.div_ceil(8) * 8))
        }
    }
    /// Reads one sub-element and returns (type, data), skipping its padding.
    fn sub(&mut self, what: &'a str) -> Result<(u32, &'a [u8])> {
        let prev = self.what;
        self.what = what;
        let (ty, n, padded) = self.tag()?;
        let data = self.take(n)?;
        let skip = (padded - n).min(self.remaining());
        self.take(skip)?;
        self.what = prev;
        Ok((ty, data))
    }
}

fn is_v73(head: &[u8], all: &[u8]) -> bool {
    head.starts_with(b"MATLAB 7.3") || all.get(512..520) == Some(b"\x89HDF\r\n\x1a\n".as_slice())
}

impl MatFile {
    /// Reads and parses a MATLAB v5 file, or opens a v7.3 (HDF5) one (feature `hdf5`, see the module docs).
    ///
    /// ```
    /// let dir = tempfile::tempdir().unwrap();
    /// let p = dir.path().join("bad.mat");
    /// std::fs::write(&p, b"definitely not a mat file").unwrap();
    /// let e = codedcam_io::mat::MatFile::open(&p).err().unwrap();
    /// assert_eq!(e.kind(), codedcam_io::ErrorKind::Decoding);
    /// ```
    pub fn open(path: impl AsRef<Path>) -> Result<MatFile> {
        let path = path.as_ref();
        crate::require_regular(path)?;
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
        let head = read_head(path)?;
        if crate::mat73::is_v73(&head) {
            let (v73, vars) = crate::mat73::open(path, &head)?;
            return Ok(MatFile {
                path: path.to_path_buf(),
                big_endian: false,
                entries: vars
                    .into_iter()
                    .map(|info| Entry {
                        info,
                        body: Vec::new(),
                    })
                    .collect(),
                v73: Some(v73),
            });
        }
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, "cannot read", e))?;
        Self::parse(path, &bytes)
    }

    fn parse(path: &Path, bytes: &[u8]) -> Result<MatFile> {
        if bytes.len() >= 10 && is_v73(&bytes[..10], bytes) {
            return Err(unsupported(
                path,
                "MATLAB v7.3 (HDF5) files are not supported; save with -v7",
            ));
        }
        if bytes.len() < 128 {
            return Err(decoding(
                path,
                format!(
                    "not a MATLAB v5 file: {} bytes, shorter than the 128-byte header",
                    bytes.len()
                ),
            ));
        }
        if !bytes.starts_with(b"MATLAB") {
            return Err(decoding(
                path,
                "not a MATLAB v5 file: the header text does not start with 'MATLAB' (v4 files are not supported)",
            ));
        }
        let big = match &bytes[126..128] {
            b"IM" => false,
            b"MI" => true,
            _ => {
                return Err(decoding(
                    path,
                    "corrupt .mat header: no endian indicator (IM/MI) at bytes 126-127",
                ))
            }
        };
        let version = if big {
            u16::from_be_bytes([bytes[124], bytes[125]])
        } else {
            u16::from_le_bytes([bytes[124], bytes[125]])
        };
        if version == 0x0200 {
            return Err(unsupported(
                path,
                "MATLAB v7.3 (HDF5) files are not supported; save with -v7",
            ));
        }
        if version != 0x0100 {
            return Err(decoding(
                path,
                format!("corrupt .mat header: version 0x{version:04x}, expected 0x0100"),
            ));
        }
        let mut cur = Cursor {
            path,
            buf: bytes,
            pos: 128,
            big,
            what: "an element tag",
        };
        let mut entries = Vec::new();
        while cur.remaining() > 0 {
            if cur.remaining() < 8 && cur.buf[cur.pos..].iter().all(|&b| b == 0) {
                break; // trailing padding
            }
            let start = cur.pos;
            cur.what = "an element tag";
            let (ty, n, padded) = cur.tag()?;
            cur.what = "an element's data";
            let data = cur.take(n)?;
            match ty {
                MI_COMPRESSED => {
                    let mut inner = inflate(path, data, start, big)?;
                    let mut ic = Cursor {
                        path,
                        buf: &inner,
                        pos: 0,
                        big,
                        what: "a compressed element's tag",
                    };
                    let (ity, ilen, _) = ic.tag()?;
                    if ity != MI_MATRIX {
                        continue; // not an array (e.g. function workspace): skip
                    }
                    if ilen > ic.remaining() {
                        return Err(decoding(
                            path,
                            format!(
                                "corrupt .mat file: compressed element at offset {start} says {ilen} bytes, holds {}",
                                ic.remaining()
                            ),
                        ));
                    }
                    // The body in place (no copy of a large array).
                    let pos = ic.pos;
                    inner.truncate(pos + ilen);
                    inner.drain(..pos);
                    inner.shrink_to_fit();
                    let body = inner;
                    let info = parse_info(path, &body, big, start)?;
                    // An unnamed array is MATLAB's subsystem data (class/function workspace), not a variable.
                    if !info.name.is_empty() {
                        entries.push(Entry { info, body });
                    }
                }
                MI_MATRIX => {
                    let skip = (padded - n).min(cur.remaining());
                    cur.take(skip)?;
                    if n == 0 {
                        continue; // an empty element
                    }
                    let info = parse_info(path, data, big, start)?;
                    if info.name.is_empty() {
                        continue; // subsystem data, see above
                    }
                    entries.push(Entry {
                        info,
                        body: data.to_vec(),
                    });
                }
                other => {
                    let skip = (padded - n).min(cur.remaining());
                    cur.take(skip)?;
                    if !(1..=18).contains(&other) {
                        return Err(decoding(
                            path,
                            format!(
                                "corrupt .mat file: unknown element type {other} at offset {start}"
                            ),
                        ));
                    }
                }
            }
        }
        Ok(MatFile {
            path: path.to_path_buf(),
            big_endian: big,
            entries,
            v73: None,
        })
    }

    /// The variables in the file, in file order.
    ///
    /// ```
    /// let p = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mat/v5_logical.mat");
    /// let m = codedcam_io::mat::MatFile::open(p).unwrap();
    /// assert!(m.variables().iter().all(|v| v.class == codedcam_io::mat::MatClass::Logical));
    /// ```
    pub fn variables(&self) -> Vec<&MatVariable> {
        self.entries.iter().map(|e| &e.info).collect()
    }

    /// A comma-separated description of every variable, for error messages.
    pub(crate) fn listing(&self) -> String {
        if self.entries.is_empty() {
            return "none".to_string();
        }
        self.entries
            .iter()
            .map(|e| e.info.describe())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The path the file was read from.
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// Loads a variable by name (transposed to row-major, see the module docs).
    ///
    /// A missing name is an [`Error::Parameter`] listing the variables present.
    ///
    /// ```
    /// let p = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mat/v5_logical.mat");
    /// let m = codedcam_io::mat::MatFile::open(p).unwrap();
    /// let mask = m.load("video").unwrap().to_mask(codedcam_io::Scale::Raw).unwrap();
    /// assert_eq!(mask.dim(), (3, 5, 4));
    /// assert!(m.load("nothing").is_err());
    /// ```
    pub fn load(&self, name: &str) -> Result<Array> {
        let Some(e) = self.entries.iter().find(|e| e.info.name == name) else {
            let holds = if self.entries.is_empty() {
                "the file holds no variables".to_string()
            } else {
                format!("the file holds: {}", self.listing())
            };
            return Err(parameter(
                &self.path,
                format!("no variable '{name}'; {holds}"),
            ));
        };
        check_loadable(&self.path, &e.info)?;
        match &self.v73 {
            Some(h5) => h5.load(&self.path, &e.info),
            None => decode_entry(&self.path, e, self.big_endian),
        }
    }
}

/// The first 520 bytes of a file (fewer if it is shorter): enough to tell v5 from v7.3.
fn read_head(path: &Path) -> Result<Vec<u8>> {
    use std::io::Read;
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, "cannot open", e))?;
    let mut head = Vec::with_capacity(520);
    f.take(520)
        .read_to_end(&mut head)
        .map_err(|e| Error::io(path, "cannot read", e))?;
    Ok(head)
}

/// Inflates a zlib stream completely, refusing output beyond the size limit and streams that end early.
fn inflate(path: &Path, data: &[u8], offset: usize, big: bool) -> Result<Vec<u8>> {
    use flate2::{Decompress, FlushDecompress, Status};
    let mut d = Decompress::new(true);
    let mut out: Vec<u8> = Vec::with_capacity(data.len().saturating_mul(4).clamp(64, 1 << 26));
    // The inner element's tag (its first 8 bytes) declares its size, at most 4 GiB; inflating more than
    // that (a "zip bomb") is refused as soon as it happens.
    let mut cap: Option<usize> = None;
    loop {
        if cap.is_none() && out.len() >= 8 {
            let w = |i: usize| {
                let a = [out[i], out[i + 1], out[i + 2], out[i + 3]];
                if big {
                    u32::from_be_bytes(a)
                } else {
                    u32::from_le_bytes(a)
                }
            };
            let declared = if w(0) >> 16 != 0 {
                8
            } else {
                8 + w(4) as usize
            };
            let declared = declared.div_ceil(8) * 8;
            if declared as u64 > limits::MAX_BYTES {
                return Err(crate::error::limits(
                    path,
                    format!("compressed element at offset {offset} declares {declared} bytes, over the limit"),
                ));
            }
            // Inflating it and keeping it until it is decoded needs twice its size.
            limits::check_memory(
                path,
                &format!("inflating the compressed element at offset {offset} ({declared} bytes)"),
                declared as u128 * 2,
            )?;
            cap = Some(declared);
        }
        if let Some(c) = cap
            && out.len() > c
        {
            return Err(decoding(
                path,
                format!(
                    "corrupt compressed element at offset {offset}: it inflates to more than the {c} bytes \
                     its element tag declares"
                ),
            ));
        }
        if out.len() == out.capacity() {
            let grow = out.len().max(1 << 16);
            let grow = match cap {
                Some(c) => grow.min(c + 1 - out.len()).max(1),
                None => grow,
            };
            out.try_reserve(grow).map_err(|_| {
                crate::error::limits(
                    path,
                    format!(
                        "cannot allocate {} to inflate the compressed element at offset {offset} (out of memory)",
                        limits::fmt_bytes((out.len() + grow) as u128)
                    ),
                )
            })?;
        }
        let before_in = d.total_in();
        let before_out = d.total_out();
        let input = &data[d.total_in() as usize..];
        let status = d
            .decompress_vec(input, &mut out, FlushDecompress::None)
            .map_err(|e| {
                decoding(
                    path,
                    format!("corrupt compressed element at offset {offset}: {e}"),
                )
            })?;
        match status {
            Status::StreamEnd => break,
            Status::Ok | Status::BufError => {
                let progressed = d.total_in() != before_in || d.total_out() != before_out;
                if d.total_in() as usize >= data.len() && out.len() < out.capacity() {
                    return Err(decoding(
                        path,
                        format!(
                            "truncated .mat file: the compressed element at offset {offset} ends before its zlib \
                             stream does ({} bytes inflated)",
                            out.len()
                        ),
                    ));
                }
                if !progressed && out.len() < out.capacity() {
                    return Err(decoding(
                        path,
                        format!("corrupt compressed element at offset {offset}: no progress"),
                    ));
                }
            }
        }
    }
    Ok(out)
}

/// Parses array flags, dimensions and name of a miMATRIX body.
fn parse_info(path: &Path, body: &[u8], big: bool, offset: usize) -> Result<MatVariable> {
    let mut c = Cursor {
        path,
        buf: body,
        pos: 0,
        big,
        what: "array flags",
    };
    let (ty, flags) = c.sub("array flags")?;
    if ty != MI_UINT32 || flags.len() != 8 {
        return Err(decoding(
            path,
            format!("corrupt .mat file: bad array flags in the element at offset {offset}"),
        ));
    }
    let f = if big {
        u32::from_be_bytes([flags[0], flags[1], flags[2], flags[3]])
    } else {
        u32::from_le_bytes([flags[0], flags[1], flags[2], flags[3]])
    };
    let class = MatClass::from_code((f & 0xff) as u8, f & 0x200 != 0);
    let complex = f & 0x800 != 0;
    if let MatClass::Other(_) = class {
        return Ok(MatVariable {
            name: format!("<element at offset {offset}>"),
            class,
            dims: vec![],
            complex,
        });
    }
    let (ty, dims_raw) = c.sub("dimensions")?;
    if ty != MI_INT32 || dims_raw.len() % 4 != 0 || dims_raw.len() < 8 {
        return Err(decoding(
            path,
            format!("corrupt .mat file: bad dimensions in the element at offset {offset}"),
        ));
    }
    let mut dims = Vec::new();
    for ch in dims_raw.chunks_exact(4) {
        let d = <i32 as Element>::from_bytes(ch, big);
        if d < 0 {
            return Err(decoding(
                path,
                format!("corrupt .mat file: negative dimension {d} at offset {offset}"),
            ));
        }
        dims.push(d as usize);
    }
    let (ty, name) = c.sub("the array name")?;
    if ty != MI_INT8 && ty != MI_UINT8 {
        return Err(decoding(
            path,
            format!("corrupt .mat file: bad array name in the element at offset {offset}"),
        ));
    }
    let name = String::from_utf8_lossy(name).into_owned();
    Ok(MatVariable {
        name,
        class,
        dims,
        complex,
    })
}

/// What every loadable variable is, v5 or v7.3: numeric or logical, real, at most 3-D.
fn check_loadable(path: &Path, info: &MatVariable) -> Result<()> {
    let name = &info.name;
    if !info.class.is_numeric() {
        return Err(unsupported(
            path,
            format!(
                "variable '{name}' is of class {}; only numeric and logical arrays can be read",
                info.class.name()
            ),
        ));
    }
    if info.complex {
        return Err(unsupported(
            path,
            format!("variable '{name}' is complex; only real arrays can be read"),
        ));
    }
    if info.dims.len() > 3 {
        return Err(unsupported(
            path,
            format!(
                "variable '{}' has {} dimensions; at most 3 (H, W, T) can be read",
                name,
                info.dims.len()
            ),
        ));
    }
    Ok(())
}

fn decode_entry(path: &Path, e: &Entry, big: bool) -> Result<Array> {
    let info = &e.info;
    let name = &info.name;
    let dims64: Vec<u64> = info.dims.iter().map(|&d| d as u64).collect();
    let count = limits::check_shape(path, &dims64, 8)?;
    // Decoding: the stored values widened (through f64 for converted classes), the class's array, its
    // transposition to row-major and the f32 conversion every loader makes.
    let class_size = match info.class {
        MatClass::Double | MatClass::Int64 | MatClass::UInt64 => 8,
        MatClass::Single | MatClass::Int32 | MatClass::UInt32 => 4,
        MatClass::Int16 | MatClass::UInt16 => 2,
        _ => 1,
    };
    limits::check_memory(
        path,
        &format!("reading variable '{name}' ({})", info.describe()),
        count as u128 * (8 + 2 * class_size + 4),
    )?;
    // Skip flags, dimensions and name again.
    let mut c = Cursor {
        path,
        buf: &e.body,
        pos: 0,
        big,
        what: "array flags",
    };
    c.sub("array flags")?;
    c.sub("dimensions")?;
    c.sub("the array name")?;
    let (ty, data) = c.sub("the real part")?;
    let size = match ty {
        MI_INT8 | MI_UINT8 => 1,
        MI_INT16 | MI_UINT16 => 2,
        MI_INT32 | MI_UINT32 | MI_SINGLE => 4,
        MI_DOUBLE | MI_INT64 | MI_UINT64 => 8,
        other => {
            return Err(decoding(
                path,
                format!("corrupt .mat file: variable '{name}' stores data of type {other}"),
            ))
        }
    };
    if data.len() != count * size {
        return Err(decoding(
            path,
            format!(
                "corrupt .mat file: variable '{name}' is {} ({count} values) but stores {} bytes of {size}-byte values",
                info.describe(),
                data.len()
            ),
        ));
    }
    let class = info.class;
    let float_class = matches!(class, MatClass::Double | MatClass::Single);
    // Column-major dims (d0, d1, ...) = row-major reversed shape.
    let rev: Vec<usize> = info.dims.iter().rev().copied().collect();
    macro_rules! stored {
        ($t:ty) => {{
            let v: Vec<$t> = data
                .chunks_exact(size)
                .map(|ch| <$t as Element>::from_bytes(ch, big))
                .collect();
            v
        }};
    }
    macro_rules! as_class {
        ($t:ty) => {{
            // Convert the stored type to the class's type, checking that every value fits exactly.
            let vals: Vec<f64> = match ty {
                MI_INT8 => stored!(i8).into_iter().map(|v| v as f64).collect(),
                MI_UINT8 => stored!(u8).into_iter().map(|v| v as f64).collect(),
                MI_INT16 => stored!(i16).into_iter().map(|v| v as f64).collect(),
                MI_UINT16 => stored!(u16).into_iter().map(|v| v as f64).collect(),
                MI_INT32 => stored!(i32).into_iter().map(|v| v as f64).collect(),
                MI_UINT32 => stored!(u32).into_iter().map(|v| v as f64).collect(),
                _ => Vec::new(),
            };
            if vals.is_empty() && count > 0 {
                None
            } else {
                let mut out: Vec<$t> = Vec::with_capacity(vals.len());
                for (i, v) in vals.into_iter().enumerate() {
                    let t = v as $t;
                    if t as f64 != v {
                        return Err(decoding(
                            path,
                            format!("corrupt .mat file: variable '{name}' value {v} at flat index {i} does not fit class {}", class.name()),
                        ));
                    }
                    out.push(t);
                }
                Some(out)
            }
        }};
    }
    let same = |want: u32| ty == want;
    let flat: Array = match class {
        _ if float_class || same(class_storage(class)) => match ty {
            // Keep the stored type.
            MI_INT8 => wrap(path, &rev, stored!(i8))?,
            MI_UINT8 => wrap(path, &rev, stored!(u8))?,
            MI_INT16 => wrap(path, &rev, stored!(i16))?,
            MI_UINT16 => wrap(path, &rev, stored!(u16))?,
            MI_INT32 => wrap(path, &rev, stored!(i32))?,
            MI_UINT32 => wrap(path, &rev, stored!(u32))?,
            MI_INT64 => wrap(path, &rev, stored!(i64))?,
            MI_UINT64 => wrap(path, &rev, stored!(u64))?,
            MI_SINGLE if class == MatClass::Double => wrap(
                path,
                &rev,
                stored!(f32)
                    .into_iter()
                    .map(|v| v as f64)
                    .collect::<Vec<f64>>(),
            )?,
            MI_SINGLE => wrap(path, &rev, stored!(f32))?,
            _ if class == MatClass::Single => {
                return Err(decoding(
                    path,
                    format!("corrupt .mat file: single variable '{name}' stores doubles"),
                ))
            }
            _ => wrap(path, &rev, stored!(f64))?,
        },
        MatClass::Int8 => wrap_opt(path, &rev, as_class!(i8), name, ty)?,
        MatClass::UInt8 | MatClass::Logical => wrap_opt(path, &rev, as_class!(u8), name, ty)?,
        MatClass::Int16 => wrap_opt(path, &rev, as_class!(i16), name, ty)?,
        MatClass::UInt16 => wrap_opt(path, &rev, as_class!(u16), name, ty)?,
        MatClass::Int32 => wrap_opt(path, &rev, as_class!(i32), name, ty)?,
        MatClass::UInt32 => wrap_opt(path, &rev, as_class!(u32), name, ty)?,
        MatClass::Int64 => wrap_opt(path, &rev, as_class!(i64), name, ty)?,
        MatClass::UInt64 => wrap_opt(path, &rev, as_class!(u64), name, ty)?,
        _ => {
            return Err(unsupported(
                path,
                format!("variable '{name}' has an unsupported class"),
            ))
        }
    };
    if class == MatClass::Logical
        && let Array::U8(a) = &flat
        && let Some(v) = a.iter().find(|&&v| v > 1)
    {
        return Err(decoding(
            path,
            format!("corrupt .mat file: logical variable '{name}' holds {v}"),
        ));
    }
    Ok(to_row_major(flat))
}

fn class_storage(c: MatClass) -> u32 {
    match c {
        MatClass::Int8 => MI_INT8,
        MatClass::UInt8 | MatClass::Logical => MI_UINT8,
        MatClass::Int16 => MI_INT16,
        MatClass::UInt16 => MI_UINT16,
        MatClass::Int32 => MI_INT32,
        MatClass::UInt32 => MI_UINT32,
        MatClass::Int64 => MI_INT64,
        MatClass::UInt64 => MI_UINT64,
        MatClass::Single => MI_SINGLE,
        _ => MI_DOUBLE,
    }
}

fn wrap<T: Element>(path: &Path, rev: &[usize], v: Vec<T>) -> Result<Array> {
    ArrayD::from_shape_vec(IxDyn(rev), v)
        .map(T::wrap)
        .map_err(|e| decoding(path, format!("internal shape error: {e}")))
}

fn wrap_opt<T: Element>(
    path: &Path,
    rev: &[usize],
    v: Option<Vec<T>>,
    name: &str,
    ty: u32,
) -> Result<Array> {
    match v {
        Some(v) => wrap(path, rev, v),
        None => Err(decoding(
            path,
            format!("corrupt .mat file: integer variable '{name}' stores values of incompatible type {ty}"),
        )),
    }
}

/// Turns an array of reversed (row-major view of column-major) shape into the library's layout:
/// `(W, H)` -> `(H, W)`, `(T, W, H)` -> `(T, H, W)`, in standard layout.
pub(crate) fn to_row_major(a: Array) -> Array {
    crate::array::each!(a, x => {
        let n = x.ndim();
        let perm: Vec<usize> = match n {
            2 => vec![1, 0],
            3 => vec![0, 2, 1],
            _ => (0..n).rev().collect(),
        };
        let p = x.permuted_axes(IxDyn(&perm));
        Element::wrap(p.as_standard_layout().into_owned())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Builds a little-endian miMATRIX element by hand.
    fn matrix(class: u8, flags: u32, dims: &[i32], name: &str, ty: u32, data: &[u8]) -> Vec<u8> {
        fn sub(out: &mut Vec<u8>, ty: u32, d: &[u8]) {
            out.extend_from_slice(&ty.to_le_bytes());
            out.extend_from_slice(&(d.len() as u32).to_le_bytes());
            out.extend_from_slice(d);
            out.resize(out.len().div_ceil(8) * 8, 0);
        }
        let mut body = Vec::new();
        let mut fl = Vec::new();
        fl.extend_from_slice(&(class as u32 | flags).to_le_bytes());
        fl.extend_from_slice(&0u32.to_le_bytes());
        sub(&mut body, MI_UINT32, &fl);
        let d: Vec<u8> = dims.iter().flat_map(|d| d.to_le_bytes()).collect();
        sub(&mut body, MI_INT32, &d);
        sub(&mut body, MI_INT8, name.as_bytes());
        sub(&mut body, ty, data);
        let mut out = Vec::new();
        out.extend_from_slice(&MI_MATRIX.to_le_bytes());
        out.extend_from_slice(&(body.len() as u32).to_le_bytes());
        out.extend_from_slice(&body);
        out
    }

    fn file(elements: &[Vec<u8>]) -> Vec<u8> {
        let mut h = b"MATLAB 5.0 MAT-file, written by a codedcam-io test".to_vec();
        h.resize(116, b' ');
        h.extend_from_slice(&[0u8; 8]);
        h.extend_from_slice(&0x0100u16.to_le_bytes());
        h.extend_from_slice(b"IM");
        for e in elements {
            h.extend_from_slice(e);
        }
        h
    }

    #[test]
    fn int32_and_int16_classes_and_column_major() {
        // A 2x3 int32 matrix [[1, 2, 3], [4, 5, 6]] in column-major order: 1 4 2 5 3 6.
        let vals: Vec<u8> = [1i32, 4, 2, 5, 3, 6]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let a = matrix(12, 0, &[2, 3], "a", MI_INT32, &vals);
        // An int16 class stored compactly as uint8.
        let b = matrix(10, 0, &[1, 2], "b", MI_UINT8, &[7, 200]);
        let bytes = file(&[a, b]);
        let m = MatFile::parse(Path::new("t.mat"), &bytes).unwrap();
        assert_eq!(
            m.load("a").unwrap(),
            Array::I32(ndarray::arr2(&[[1, 2, 3], [4, 5, 6]]).into_dyn())
        );
        assert_eq!(
            m.load("b").unwrap(),
            Array::I16(ndarray::arr2(&[[7i16, 200]]).into_dyn())
        );
    }

    #[test]
    fn three_d_transposes_to_t_h_w() {
        // (H, W, T) = (2, 2, 2): A(y, x, t) = 100 t + 10 y + x, stored column-major.
        let mut vals = Vec::new();
        for t in 0..2u8 {
            for x in 0..2u8 {
                for y in 0..2u8 {
                    vals.push(100 * t + 10 * y + x);
                }
            }
        }
        let bytes = file(&[matrix(9, 0, &[2, 2, 2], "v", MI_UINT8, &vals)]);
        let m = MatFile::parse(Path::new("t.mat"), &bytes).unwrap();
        let Array::U8(v) = m.load("v").unwrap() else {
            panic!("expected u8")
        };
        for t in 0..2 {
            for y in 0..2 {
                for x in 0..2 {
                    assert_eq!(v[[t, y, x]] as usize, 100 * t + 10 * y + x);
                }
            }
        }
    }

    fn compressed(element: &[u8]) -> Vec<u8> {
        use std::io::Write;
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        z.write_all(element).unwrap();
        let data = z.finish().unwrap();
        let mut out = Vec::new();
        out.extend_from_slice(&MI_COMPRESSED.to_le_bytes());
        out.extend_from_slice(&(data.len() as u32).to_le_bytes());
        out.extend_from_slice(&data);
        out
    }

    #[test]
    fn compressed_elements_and_truncated_zlib_streams() {
        let vals: Vec<u8> = (0..64u8).collect();
        let el = matrix(9, 0, &[8, 8], "z", MI_UINT8, &vals);
        let ok = file(&[compressed(&el)]);
        let m = MatFile::parse(Path::new("z.mat"), &ok).unwrap();
        let Array::U8(z) = m.load("z").unwrap() else {
            panic!("expected u8")
        };
        // Column-major: z[y, x] = vals[y + 8 x].
        assert_eq!(z[[3, 5]], 3 + 8 * 5);
        // Keep the element's length consistent but cut its zlib stream short.
        let mut c = compressed(&el);
        let n = c.len() - 8;
        c.truncate(8 + n / 2);
        c[4..8].copy_from_slice(&((n / 2) as u32).to_le_bytes());
        let e = MatFile::parse(Path::new("z.mat"), &file(&[c]))
            .err()
            .unwrap();
        assert_eq!(e.kind(), crate::ErrorKind::Decoding);
        assert!(e.to_string().starts_with("z.mat: "), "{e}");
        // A stream inflating far beyond what its inner tag declares (a "zip bomb") stops at the declared size.
        let mut bomb = Vec::new();
        bomb.extend_from_slice(&MI_MATRIX.to_le_bytes());
        bomb.extend_from_slice(&16u32.to_le_bytes());
        bomb.resize(64 << 20, 0);
        let e = MatFile::parse(Path::new("z.mat"), &file(&[compressed(&bomb)]))
            .err()
            .unwrap();
        assert_eq!(e.kind(), crate::ErrorKind::Decoding);
        assert!(e.to_string().contains("more than the 24 bytes"), "{e}");
    }

    #[test]
    fn big_endian_files() {
        // The same 1x2 uint16 matrix written big-endian by hand.
        let mut body = Vec::new();
        let sub = |out: &mut Vec<u8>, ty: u32, d: &[u8]| {
            out.extend_from_slice(&ty.to_be_bytes());
            out.extend_from_slice(&(d.len() as u32).to_be_bytes());
            out.extend_from_slice(d);
            out.resize(out.len().div_ceil(8) * 8, 0);
        };
        let mut fl = 11u32.to_be_bytes().to_vec();
        fl.extend_from_slice(&0u32.to_be_bytes());
        sub(&mut body, MI_UINT32, &fl);
        let dims: Vec<u8> = [1i32, 2].iter().flat_map(|d| d.to_be_bytes()).collect();
        sub(&mut body, MI_INT32, &dims);
        sub(&mut body, MI_INT8, b"be");
        let data: Vec<u8> = [258u16, 65534]
            .iter()
            .flat_map(|d| d.to_be_bytes())
            .collect();
        sub(&mut body, MI_UINT16, &data);
        let mut h = b"MATLAB 5.0 MAT-file".to_vec();
        h.resize(116, b' ');
        h.extend_from_slice(&[0u8; 8]);
        h.extend_from_slice(&0x0100u16.to_be_bytes());
        h.extend_from_slice(b"MI");
        h.extend_from_slice(&MI_MATRIX.to_be_bytes());
        h.extend_from_slice(&(body.len() as u32).to_be_bytes());
        h.extend_from_slice(&body);
        let m = MatFile::parse(Path::new("be.mat"), &h).unwrap();
        assert_eq!(
            m.load("be").unwrap(),
            Array::U16(ndarray::arr2(&[[258u16, 65534]]).into_dyn())
        );
    }

    #[test]
    fn logical_and_complex_and_big_dims() {
        let unnamed = matrix(9, 0, &[1, 2], "", MI_UINT8, &[1, 2]);
        let m = MatFile::parse(
            Path::new("t.mat"),
            &file(&[matrix(9, 0, &[1, 1], "x", MI_UINT8, &[5]), unnamed]),
        )
        .unwrap();
        assert_eq!(
            m.variables().len(),
            1,
            "unnamed subsystem data is not a variable"
        );
        let l = matrix(9, 0x200, &[1, 3], "l", MI_UINT8, &[0, 1, 1]);
        let c = matrix(6, 0x800, &[1, 1], "c", MI_DOUBLE, &1.0f64.to_le_bytes());
        let huge = matrix(9, 0, &[1 << 30, 1 << 30], "h", MI_UINT8, &[]);
        let m = MatFile::parse(Path::new("t.mat"), &file(&[l, c, huge])).unwrap();
        assert_eq!(m.variables()[0].class, MatClass::Logical);
        assert_eq!(
            m.load("l").unwrap(),
            Array::U8(ndarray::arr2(&[[0u8, 1, 1]]).into_dyn())
        );
        assert_eq!(
            m.load("c").unwrap_err().kind(),
            crate::ErrorKind::Unsupported
        );
        assert_eq!(m.load("h").unwrap_err().kind(), crate::ErrorKind::Limits);
        let e = m.load("nope").unwrap_err();
        assert!(e.to_string().contains("l (logical, 1x3)"), "{e}");
    }
}
