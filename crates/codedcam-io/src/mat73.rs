//! MATLAB v7.3 `.mat` files (what `save -v7.3` writes): HDF5 files with MATLAB's 512-byte user block.
//!
//! The layout (MathWorks, "MAT-File Versions"; the same as PnP-SCI's and h5py users' files): the user block
//! starts with a v5-style 128-byte header (text, version `0x0200`, endian mark `IM`) and the HDF5 superblock
//! follows at byte 512. Each variable is an object of the root group: a numeric array is a dataset holding
//! MATLAB's column-major data, so a MATLAB `(H, W, T)` array is an HDF5 `(T, W, H)` C-order dataset, which this
//! reader returns as `(T, H, W)` exactly as the v5 reader does; its `MATLAB_class` string attribute names the
//! class (`logical` is stored as `uint8`); chunked and deflate-compressed (or shuffled) datasets are read
//! through the HDF5 library's filters. Structs and sparse arrays are groups, cells are datasets of references,
//! char arrays are `uint16` with class `char`, complex arrays are `{real, imag}` compounds, an empty array is
//! a dataset of its dimensions with a `MATLAB_empty` attribute; they are listed (with their class) but, as in
//! v5, only real numeric and logical arrays of at most three dimensions can be loaded. Objects whose names
//! start with `#` (`#refs#`, `#subsystem#`) are MATLAB's own and are not variables. A dataset without
//! `MATLAB_class` (an HDF5 file written by other means) takes the class of its stored type.
//!
//! Unlike v5, MATLAB stores v7.3 arrays in their class's own type (no compaction): a stored type that does not
//! match the class is an error, as is a `logical` value other than 0 and 1. Dimensions (and chunk sizes) are
//! checked against [`crate::limits`] before anything is read.
//!
//! Reading needs the cargo feature `hdf5` (the `hdf5-metno` bindings to the system's HDF5 library, on Debian
//! `apt-get install libhdf5-dev`); without it a v7.3 file is an [`crate::Error::Unsupported`] error saying so.

use crate::error::{decoding, Result};
use std::path::Path;

/// The HDF5 format signature.
const HDF5_SIGNATURE: &[u8; 8] = b"\x89HDF\r\n\x1a\n";

/// Whether the first bytes of a file (at least 520 of them where the file has them) are those of a MATLAB
/// v7.3 file: a v5-style header with version `0x0200`, or an HDF5 signature at byte 0 or 512.
pub(crate) fn is_v73(head: &[u8]) -> bool {
    let version_73 = head.len() >= 128
        && head.starts_with(b"MATLAB")
        && matches!(
            &head[124..128],
            [0x00, 0x02, b'I', b'M'] | [0x02, 0x00, b'M', b'I']
        );
    version_73
        || head.starts_with(HDF5_SIGNATURE)
        || head.get(512..520) == Some(HDF5_SIGNATURE.as_slice())
}

/// The HDF5 side of a parsed v7.3 file, with its variables.
#[cfg(feature = "hdf5")]
pub(crate) use imp::{open, Mat73};

/// Without the `hdf5` feature there is nothing to hold: [`open`] always fails.
#[cfg(not(feature = "hdf5"))]
pub(crate) struct Mat73 {
    _never: std::convert::Infallible,
}

#[cfg(not(feature = "hdf5"))]
impl Mat73 {
    pub(crate) fn load(
        &self,
        _path: &Path,
        _info: &crate::mat::MatVariable,
    ) -> Result<crate::Array> {
        match self._never {}
    }
}

/// Opens a v7.3 file: without the `hdf5` feature, a clear error saying how to get one that reads it.
#[cfg(not(feature = "hdf5"))]
pub(crate) fn open(path: &Path, head: &[u8]) -> Result<(Mat73, Vec<crate::mat::MatVariable>)> {
    truncated_check(path, head)?;
    Err(crate::error::unsupported(
        path,
        "this is a MATLAB v7.3 (HDF5) file: reading it needs codedcam built with the cargo feature `hdf5` \
         (e.g. `cargo install --path crates/codedcam-cli --features hdf5`, with Debian's libhdf5-dev \
         installed); alternatively save it in MATLAB with `save(..., '-v7')`",
    ))
}

/// A MATLAB v7.3 header without the HDF5 superblock that must follow it.
fn truncated_check(path: &Path, head: &[u8]) -> Result<()> {
    if !head.starts_with(HDF5_SIGNATURE) && head.get(512..520) != Some(HDF5_SIGNATURE.as_slice()) {
        return Err(decoding(
            path,
            format!(
                "truncated or corrupt MATLAB v7.3 file: the header says v7.3 (HDF5) but no HDF5 superblock \
                 follows at byte 512 (the file has {} bytes)",
                head.len()
            ),
        ));
    }
    Ok(())
}

#[cfg(feature = "hdf5")]
mod imp {
    use super::truncated_check;
    use crate::array::{limits, Array, DType, Element};
    use crate::error::{decoding, unsupported, Result};
    use crate::mat::{MatClass, MatVariable};
    use h5::types::VarLenUnicode;
    use h5::types::{FixedAscii, FixedUnicode, FloatSize, IntSize, TypeDescriptor, VarLenAscii};
    use hdf5_metno as h5;
    use ndarray::{ArrayD, IxDyn};
    use std::path::Path;

    /// An open v7.3 file.
    pub(crate) struct Mat73 {
        file: h5::File,
    }

    fn h5err(path: &Path, what: &str, e: h5::Error) -> crate::Error {
        decoding(
            path,
            format!("corrupt MATLAB v7.3 (HDF5) file: {what}: {e}"),
        )
    }

    /// The class named by a `MATLAB_class` attribute.
    fn class_of_name(s: &str) -> MatClass {
        match s {
            "double" => MatClass::Double,
            "single" => MatClass::Single,
            "int8" => MatClass::Int8,
            "uint8" => MatClass::UInt8,
            "int16" => MatClass::Int16,
            "uint16" => MatClass::UInt16,
            "int32" => MatClass::Int32,
            "uint32" => MatClass::UInt32,
            "int64" => MatClass::Int64,
            "uint64" => MatClass::UInt64,
            "logical" => MatClass::Logical,
            "char" => MatClass::Char,
            "cell" => MatClass::Cell,
            "struct" => MatClass::Struct,
            _ => MatClass::Other(0),
        }
    }

    /// The stored element type a class must have.
    fn class_dtype(c: MatClass) -> Option<DType> {
        Some(match c {
            MatClass::Double => DType::F64,
            MatClass::Single => DType::F32,
            MatClass::Int8 => DType::I8,
            MatClass::UInt8 | MatClass::Logical => DType::U8,
            MatClass::Int16 => DType::I16,
            MatClass::UInt16 => DType::U16,
            MatClass::Int32 => DType::I32,
            MatClass::UInt32 => DType::U32,
            MatClass::Int64 => DType::I64,
            MatClass::UInt64 => DType::U64,
            _ => return None,
        })
    }

    /// The element type of a numeric HDF5 type.
    fn dtype_of(td: &TypeDescriptor) -> Option<DType> {
        Some(match td {
            TypeDescriptor::Integer(IntSize::U1) => DType::I8,
            TypeDescriptor::Integer(IntSize::U2) => DType::I16,
            TypeDescriptor::Integer(IntSize::U4) => DType::I32,
            TypeDescriptor::Integer(IntSize::U8) => DType::I64,
            TypeDescriptor::Unsigned(IntSize::U1) => DType::U8,
            TypeDescriptor::Unsigned(IntSize::U2) => DType::U16,
            TypeDescriptor::Unsigned(IntSize::U4) => DType::U32,
            TypeDescriptor::Unsigned(IntSize::U8) => DType::U64,
            TypeDescriptor::Float(FloatSize::U4) => DType::F32,
            TypeDescriptor::Float(FloatSize::U8) => DType::F64,
            _ => return None,
        })
    }

    fn class_of_dtype(d: DType) -> MatClass {
        match d {
            DType::U8 => MatClass::UInt8,
            DType::U16 => MatClass::UInt16,
            DType::U32 => MatClass::UInt32,
            DType::U64 => MatClass::UInt64,
            DType::I8 => MatClass::Int8,
            DType::I16 => MatClass::Int16,
            DType::I32 => MatClass::Int32,
            DType::I64 => MatClass::Int64,
            DType::F32 => MatClass::Single,
            DType::F64 => MatClass::Double,
        }
    }

    /// Reads a string attribute of any of HDF5's string types; `None` when absent.
    fn string_attr(path: &Path, loc: &h5::Location, name: &str) -> Result<Option<String>> {
        let names = loc
            .attr_names()
            .map_err(|e| h5err(path, "cannot list attributes", e))?;
        if !names.iter().any(|n| n == name) {
            return Ok(None);
        }
        let what = format!("attribute {name}");
        let a = loc.attr(name).map_err(|e| h5err(path, &what, e))?;
        let td = a
            .dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|e| h5err(path, &what, e))?;
        let s = match td {
            TypeDescriptor::FixedAscii(n) if n <= 64 => {
                a.read_scalar::<FixedAscii<64>>().map(|s| s.as_str().to_string())
            }
            TypeDescriptor::FixedUnicode(n) if n <= 64 => {
                a.read_scalar::<FixedUnicode<64>>().map(|s| s.as_str().to_string())
            }
            TypeDescriptor::VarLenAscii => a.read_scalar::<VarLenAscii>().map(|s| s.as_str().to_string()),
            TypeDescriptor::VarLenUnicode => {
                a.read_scalar::<VarLenUnicode>().map(|s| s.as_str().to_string())
            }
            other => {
                return Err(decoding(
                    path,
                    format!("corrupt MATLAB v7.3 file: attribute {name} is of type {other}, expected a string"),
                ))
            }
        }
        .map_err(|e| h5err(path, &what, e))?;
        Ok(Some(s.trim_end_matches('\0').to_string()))
    }

    /// Whether a numeric attribute is present and non-zero (`MATLAB_empty`).
    fn flag_attr(loc: &h5::Location, name: &str) -> bool {
        loc.attr(name)
            .and_then(|a| a.read_raw::<u64>())
            .map(|v| v.iter().any(|&x| x != 0))
            .unwrap_or(false)
    }

    /// Opens a v7.3 file and lists its variables (in HDF5's name order).
    pub(crate) fn open(path: &Path, head: &[u8]) -> Result<(Mat73, Vec<MatVariable>)> {
        truncated_check(path, head)?;
        let file = h5::File::open(path).map_err(|e| h5err(path, "cannot open it", e))?;
        let names = file
            .member_names()
            .map_err(|e| h5err(path, "cannot list its variables", e))?;
        let mut vars = Vec::new();
        for name in names.into_iter().filter(|n| !n.starts_with('#')) {
            let what = format!("variable '{name}'");
            let ty = file
                .loc_type_by_name(&name)
                .map_err(|e| h5err(path, &what, e))?;
            let info = match ty {
                h5::LocationType::Group => {
                    let g = file.group(&name).map_err(|e| h5err(path, &what, e))?;
                    let class = string_attr(path, &g, "MATLAB_class")?;
                    let sparse = g
                        .attr_names()
                        .map(|n| n.iter().any(|n| n == "MATLAB_sparse"));
                    let class = if sparse.unwrap_or(false) {
                        MatClass::Sparse
                    } else {
                        class
                            .as_deref()
                            .map(class_of_name)
                            .unwrap_or(MatClass::Struct)
                    };
                    MatVariable {
                        name,
                        class,
                        dims: vec![1, 1],
                        complex: false,
                    }
                }
                h5::LocationType::Dataset => {
                    let d = file.dataset(&name).map_err(|e| h5err(path, &what, e))?;
                    describe(path, &d, name)?
                }
                _ => continue, // a named datatype: not a variable
            };
            vars.push(info);
        }
        Ok((Mat73 { file }, vars))
    }

    /// The listing entry of a dataset.
    fn describe(path: &Path, d: &h5::Dataset, name: String) -> Result<MatVariable> {
        let what = format!("variable '{name}'");
        let td = d
            .dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|e| h5err(path, &what, e))?;
        let complex = matches!(&td, TypeDescriptor::Compound(c)
            if c.fields.len() == 2 && c.fields[0].name == "real" && c.fields[1].name == "imag");
        let class = match string_attr(path, d, "MATLAB_class")? {
            Some(s) => class_of_name(&s),
            None => match (&td, dtype_of(&td)) {
                (TypeDescriptor::Reference(_), _) => MatClass::Cell,
                (_, Some(dt)) => class_of_dtype(dt),
                _ => MatClass::Other(0),
            },
        };
        let dims = if flag_attr(d, "MATLAB_empty") {
            // An empty array: the dataset holds its (MATLAB) dimensions.
            let n = d.size();
            if n > 32 {
                return Err(decoding(
                    path,
                    format!(
                        "corrupt MATLAB v7.3 file: empty variable '{name}' lists {n} dimensions"
                    ),
                ));
            }
            let v = d.read_raw::<u64>().map_err(|e| h5err(path, &what, e))?;
            v.into_iter()
                .map(|x| usize::try_from(x).unwrap_or(usize::MAX))
                .collect()
        } else {
            let mut dims: Vec<usize> = d.shape().into_iter().rev().collect();
            if dims.is_empty() {
                dims = vec![1, 1]; // a scalar dataspace
            }
            dims
        };
        Ok(MatVariable {
            name,
            class,
            dims,
            complex,
        })
    }

    impl Mat73 {
        /// Loads a listed variable (already checked numeric, real, at most 3-D).
        pub(crate) fn load(&self, path: &Path, info: &MatVariable) -> Result<Array> {
            let name = &info.name;
            let what = format!("variable '{name}'");
            // Column-major dims (d0, d1, ...) = the row-major shape reversed (what HDF5 holds).
            let rev: Vec<usize> = info.dims.iter().rev().copied().collect();
            if info.dims.contains(&0) {
                // MATLAB_empty: the dataset holds the dimensions, not values; the array is the class's.
                let a = match class_dtype(info.class).unwrap_or(DType::F64) {
                    DType::U8 => Array::U8(ArrayD::zeros(IxDyn(&rev))),
                    DType::U16 => Array::U16(ArrayD::zeros(IxDyn(&rev))),
                    DType::U32 => Array::U32(ArrayD::zeros(IxDyn(&rev))),
                    DType::U64 => Array::U64(ArrayD::zeros(IxDyn(&rev))),
                    DType::I8 => Array::I8(ArrayD::zeros(IxDyn(&rev))),
                    DType::I16 => Array::I16(ArrayD::zeros(IxDyn(&rev))),
                    DType::I32 => Array::I32(ArrayD::zeros(IxDyn(&rev))),
                    DType::I64 => Array::I64(ArrayD::zeros(IxDyn(&rev))),
                    DType::F32 => Array::F32(ArrayD::zeros(IxDyn(&rev))),
                    DType::F64 => Array::F64(ArrayD::zeros(IxDyn(&rev))),
                };
                return Ok(crate::mat::to_row_major(a));
            }
            let d = self.file.dataset(name).map_err(|e| h5err(path, &what, e))?;
            let td = d
                .dtype()
                .and_then(|t| t.to_descriptor())
                .map_err(|e| h5err(path, &what, e))?;
            let Some(stored) = dtype_of(&td) else {
                return Err(unsupported(
                    path,
                    format!(
                        "variable '{name}' ({}) stores HDF5 type {td}, not a numeric array",
                        info.class.name()
                    ),
                ));
            };
            let want = class_dtype(info.class).unwrap_or(stored);
            if stored != want {
                return Err(decoding(
                    path,
                    format!(
                        "corrupt MATLAB v7.3 file: variable '{name}' is of class {} but stores {} values \
                         (MATLAB stores {} as {})",
                        info.class.name(),
                        stored,
                        info.class.name(),
                        want
                    ),
                ));
            }
            let dims64: Vec<u64> = info.dims.iter().map(|&x| x as u64).collect();
            limits::check_shape(path, &dims64, stored.size() as u64)?;
            if let Some(chunk) = d.chunk() {
                let c: Vec<u64> = chunk.iter().map(|&x| x as u64).collect();
                limits::check_shape(path, &c, stored.size() as u64)?;
            }
            macro_rules! read {
                ($t:ty) => {{
                    let v = d
                        .read_raw::<$t>()
                        .map_err(|e| h5err(path, &format!("cannot read {what}"), e))?;
                    let a = ArrayD::from_shape_vec(IxDyn(&rev), v).map_err(|e| {
                        decoding(
                            path,
                            format!(
                                "corrupt MATLAB v7.3 file: {what} does not hold its shape: {e}"
                            ),
                        )
                    })?;
                    <$t as Element>::wrap(a)
                }};
            }
            let a = match stored {
                DType::U8 => read!(u8),
                DType::U16 => read!(u16),
                DType::U32 => read!(u32),
                DType::U64 => read!(u64),
                DType::I8 => read!(i8),
                DType::I16 => read!(i16),
                DType::I32 => read!(i32),
                DType::I64 => read!(i64),
                DType::F32 => read!(f32),
                DType::F64 => read!(f64),
            };
            if info.class == MatClass::Logical
                && let Array::U8(v) = &a
                && let Some(x) = v.iter().find(|&&x| x > 1)
            {
                return Err(decoding(
                    path,
                    format!("corrupt MATLAB v7.3 file: logical variable '{name}' holds {x}"),
                ));
            }
            Ok(crate::mat::to_row_major(a))
        }
    }
}
