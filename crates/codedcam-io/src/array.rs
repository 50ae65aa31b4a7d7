//! The typed array every reader returns, and its conversions to the library's video, mask and coded-image types.

use crate::error::{parameter, Error, Result};
use codedcam::video::first_where;
use ndarray::{Array2, Array3, ArrayD, Dimension, Ix2, Ix3};
use std::fmt;
use std::path::Path;

/// Size limits applied to every header before anything is allocated.
///
/// A header (npy shape, MATLAB dimensions, PNG size, frame count) that asks for more is a
/// [`crate::Error::Limits`] error.
///
/// ```
/// assert_eq!(codedcam_io::limits::MAX_ELEMENTS, 1 << 31);
/// assert_eq!(codedcam_io::limits::MAX_BYTES, 16 << 30);
/// ```
pub mod limits {
    use crate::error::{limits, Result};
    use std::path::Path;

    /// The largest number of elements of one array: 2^31.
    pub const MAX_ELEMENTS: u64 = 1 << 31;
    /// The largest number of bytes of one array: 16 GiB.
    pub const MAX_BYTES: u64 = 16 << 30;

    /// Checks a shape against the limits and returns its number of elements.
    ///
    /// ```
    /// use codedcam_io::limits::check_shape;
    /// assert_eq!(check_shape("a.npy", &[40, 256, 256], 1).unwrap(), 2_621_440);
    /// assert!(check_shape("a.npy", &[u64::MAX, 3], 1).is_err());
    /// assert!(check_shape("a.npy", &[1 << 20, 1 << 12], 4).is_err());
    /// ```
    pub fn check_shape(path: impl AsRef<Path>, shape: &[u64], elem_bytes: u64) -> Result<usize> {
        let path = path.as_ref();
        let mut n: u128 = 1;
        for &d in shape {
            n = n.saturating_mul(d as u128);
        }
        if n > MAX_ELEMENTS as u128 {
            return Err(limits(
                path,
                format!(
                    "shape {} holds {} elements, more than the limit of {}",
                    codedcam::video::fmt_shape(
                        &shape.iter().map(|&d| d as usize).collect::<Vec<_>>()
                    ),
                    if n == u128::MAX {
                        "too many".to_string()
                    } else {
                        n.to_string()
                    },
                    MAX_ELEMENTS
                ),
            ));
        }
        let bytes = n * elem_bytes as u128;
        if bytes > MAX_BYTES as u128 {
            return Err(limits(
                path,
                format!("array needs {bytes} bytes, more than the limit of {MAX_BYTES} (16 GiB)"),
            ));
        }
        Ok(n as usize)
    }

    /// The memory budget in bytes; `u64::MAX` (the default) means none.
    static BUDGET: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(u64::MAX);

    /// Sets the process-wide memory budget that every reader checks its working set against (the stored
    /// data, its decoded copies and the `f32` conversion) before it allocates; `u64::MAX` removes it. The
    /// `codedcam` binary sets it from `--max-memory`.
    ///
    /// ```
    /// use codedcam_io::limits;
    /// limits::set_memory_budget(1 << 20);
    /// assert_eq!(limits::memory_budget(), Some(1 << 20));
    /// assert!(limits::check_memory("a.npy", "reading it", 2 << 20).is_err());
    /// limits::set_memory_budget(u64::MAX);
    /// assert_eq!(limits::memory_budget(), None);
    /// ```
    pub fn set_memory_budget(bytes: u64) {
        BUDGET.store(bytes, std::sync::atomic::Ordering::Relaxed);
    }

    /// The memory budget set by [`set_memory_budget`], if any.
    ///
    /// ```
    /// // No budget unless one is set.
    /// # codedcam_io::limits::set_memory_budget(u64::MAX);
    /// assert_eq!(codedcam_io::limits::memory_budget(), None);
    /// ```
    pub fn memory_budget() -> Option<u64> {
        match BUDGET.load(std::sync::atomic::Ordering::Relaxed) {
            u64::MAX => None,
            b => Some(b),
        }
    }

    /// A byte count for messages: `"512 B"`, `"3.2 MiB"`, `"8.0 GiB"`.
    ///
    /// ```
    /// assert_eq!(codedcam_io::limits::fmt_bytes(3 << 30), "3.0 GiB");
    /// assert_eq!(codedcam_io::limits::fmt_bytes(100), "100 B");
    /// ```
    pub fn fmt_bytes(bytes: u128) -> String {
        const UNITS: [&str; 6] = ["KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
        if bytes < 1024 {
            return format!("{bytes} B");
        }
        let mut v = bytes as f64 / 1024.0;
        let mut u = 0;
        while v >= 1024.0 && u + 1 < UNITS.len() {
            v /= 1024.0;
            u += 1;
        }
        format!("{v:.1} {}", UNITS[u])
    }

    /// Checks that a working set of `bytes` (what `what` needs, estimated before allocating) fits the memory
    /// budget; an [`crate::Error::Limits`] error giving the estimate and the budget otherwise.
    ///
    /// ```
    /// use codedcam_io::limits;
    /// limits::set_memory_budget(u64::MAX);
    /// assert!(limits::check_memory("a.npy", "reading it", 1 << 40).is_ok()); // no budget set
    /// ```
    pub fn check_memory(path: impl AsRef<Path>, what: &str, bytes: u128) -> Result<()> {
        match memory_budget() {
            Some(b) if bytes > b as u128 => Err(limits(
                path.as_ref(),
                format!(
                    "{what} needs about {} of memory, more than the memory budget of {}",
                    fmt_bytes(bytes),
                    fmt_bytes(b as u128)
                ),
            )),
            _ => Ok(()),
        }
    }

    /// A zeroed byte buffer of `n` bytes, allocated fallibly: an [`crate::Error::Limits`] error instead of an
    /// abort when the allocator refuses.
    ///
    /// ```
    /// assert_eq!(codedcam_io::limits::try_zeroed("a.npy", 4).unwrap(), vec![0u8; 4]);
    /// assert!(codedcam_io::limits::try_zeroed("a.npy", usize::MAX).is_err());
    /// ```
    pub fn try_zeroed(path: impl AsRef<Path>, n: usize) -> Result<Vec<u8>> {
        let mut v: Vec<u8> = Vec::new();
        v.try_reserve_exact(n).map_err(|_| {
            limits(
                path.as_ref(),
                format!("cannot allocate {} (out of memory)", fmt_bytes(n as u128)),
            )
        })?;
        v.resize(n, 0);
        Ok(v)
    }
}

/// The element type of an [`Array`], as stored in the file.
///
/// ```
/// use codedcam_io::DType;
/// assert_eq!(DType::U16.name(), "u16");
/// assert_eq!(DType::U16.size(), 2);
/// assert_eq!(DType::U8.type_max(), Some(255.0));
/// assert_eq!(DType::F32.type_max(), None);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DType {
    /// `u8` (npy `|u1`, `|b1`; MATLAB uint8, logical).
    U8,
    /// `u16`.
    U16,
    /// `u32`.
    U32,
    /// `u64`.
    U64,
    /// `i8`.
    I8,
    /// `i16`.
    I16,
    /// `i32`.
    I32,
    /// `i64`.
    I64,
    /// `f32` (MATLAB single).
    F32,
    /// `f64` (MATLAB double).
    F64,
}

impl DType {
    /// The Rust name of the type, e.g. `"u8"`.
    ///
    /// ```
    /// assert_eq!(codedcam_io::DType::F64.name(), "f64");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            DType::U8 => "u8",
            DType::U16 => "u16",
            DType::U32 => "u32",
            DType::U64 => "u64",
            DType::I8 => "i8",
            DType::I16 => "i16",
            DType::I32 => "i32",
            DType::I64 => "i64",
            DType::F32 => "f32",
            DType::F64 => "f64",
        }
    }

    /// Bytes per element.
    ///
    /// ```
    /// assert_eq!(codedcam_io::DType::I64.size(), 8);
    /// ```
    pub fn size(self) -> usize {
        match self {
            DType::U8 | DType::I8 => 1,
            DType::U16 | DType::I16 => 2,
            DType::U32 | DType::I32 | DType::F32 => 4,
            DType::U64 | DType::I64 | DType::F64 => 8,
        }
    }

    /// The type's largest value for integer types (what [`Scale::TypeMax`] divides by), `None` for floats.
    ///
    /// ```
    /// assert_eq!(codedcam_io::DType::U16.type_max(), Some(65535.0));
    /// assert_eq!(codedcam_io::DType::I8.type_max(), Some(127.0));
    /// ```
    pub fn type_max(self) -> Option<f64> {
        match self {
            DType::U8 => Some(u8::MAX as f64),
            DType::U16 => Some(u16::MAX as f64),
            DType::U32 => Some(u32::MAX as f64),
            DType::U64 => Some(u64::MAX as f64),
            DType::I8 => Some(i8::MAX as f64),
            DType::I16 => Some(i16::MAX as f64),
            DType::I32 => Some(i32::MAX as f64),
            DType::I64 => Some(i64::MAX as f64),
            DType::F32 | DType::F64 => None,
        }
    }

    /// The little-endian npy `descr` of the type, e.g. `"<u2"`.
    ///
    /// ```
    /// assert_eq!(codedcam_io::DType::U8.npy_descr(), "|u1");
    /// assert_eq!(codedcam_io::DType::F32.npy_descr(), "<f4");
    /// ```
    pub fn npy_descr(self) -> &'static str {
        match self {
            DType::U8 => "|u1",
            DType::U16 => "<u2",
            DType::U32 => "<u4",
            DType::U64 => "<u8",
            DType::I8 => "|i1",
            DType::I16 => "<i2",
            DType::I32 => "<i4",
            DType::I64 => "<i8",
            DType::F32 => "<f4",
            DType::F64 => "<f8",
        }
    }
}

impl fmt::Display for DType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

mod sealed {
    pub trait Sealed {}
}

/// A numeric element type that can be stored in an [`Array`] and written to `.npy`.
///
/// Implemented for `u8, u16, u32, u64, i8, i16, i32, i64, f32, f64`; sealed.
///
/// ```
/// use codedcam_io::{DType, Element};
/// assert_eq!(<u16 as Element>::DTYPE, DType::U16);
/// ```
pub trait Element:
    Copy + PartialEq + fmt::Debug + fmt::Display + Send + Sync + 'static + sealed::Sealed
{
    /// The matching [`DType`].
    const DTYPE: DType;
    /// Wraps an array of this type.
    fn wrap(a: ArrayD<Self>) -> Array;
    /// The value as `f64` (exact for every type but 64-bit integers beyond 2^53).
    fn to_f64(self) -> f64;
    /// The value as `f32`.
    fn to_f32(self) -> f32;
    /// Appends the little-endian bytes of the value.
    fn push_le(self, out: &mut Vec<u8>);
    /// Decodes one value from exactly `size_of::<Self>()` bytes.
    fn from_bytes(b: &[u8], big_endian: bool) -> Self;
}

macro_rules! impl_element {
    ($($t:ty => $v:ident),* $(,)?) => {$(
        impl sealed::Sealed for $t {}
        impl Element for $t {
            const DTYPE: DType = DType::$v;
            fn wrap(a: ArrayD<Self>) -> Array {
                Array::$v(a)
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline]
            fn push_le(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            #[inline]
            fn from_bytes(b: &[u8], big_endian: bool) -> Self {
                let mut a = [0u8; std::mem::size_of::<$t>()];
                a.copy_from_slice(b);
                if big_endian {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }
            }
        }
    )*};
}
impl_element!(u8 => U8, u16 => U16, u32 => U32, u64 => U64, i8 => I8, i16 => I16, i32 => I32, i64 => I64,
    f32 => F32, f64 => F64);

/// How integer values become `f32`.
///
/// ```
/// use codedcam_io::{Array, Scale};
/// let a = Array::from(ndarray::arr1(&[0u8, 51, 255]).into_dyn());
/// assert_eq!(a.to_f32(Scale::TypeMax).as_slice().unwrap(), &[0.0, 0.2, 1.0]);
/// assert_eq!(a.to_f32(Scale::Raw).as_slice().unwrap(), &[0.0, 51.0, 255.0]);
/// assert_eq!(a.to_f32(Scale::Divide(51.0)).as_slice().unwrap(), &[0.0, 1.0, 5.0]);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scale {
    /// Values as they are (cast to `f32`).
    Raw,
    /// Integers divided by their type's maximum (u8 by 255, u16 by 65535, i16 by 32767, ...), computed as
    /// `v as f32 / max as f32` for 8- and 16-bit types; floats as they are. This is what [`crate::load_video`] uses.
    TypeMax,
    /// Every value (integer or float) divided by this number, in `f32` (`v as f32 / d`).
    Divide(f32),
}

/// An array read from a file, in the element type the file stores.
///
/// Shapes follow the library's conventions: row-major, a video or mask `(T, H, W)`, an image `(H, W)`;
/// MATLAB's column-major `(H, W, T)` has already been transposed by the reader.
///
/// ```
/// use codedcam_io::{Array, DType};
/// let a = Array::from(ndarray::Array3::<u16>::zeros((2, 3, 4)).into_dyn());
/// assert_eq!(a.dtype(), DType::U16);
/// assert_eq!(a.shape(), &[2, 3, 4]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub enum Array {
    /// `u8` values (also npy bool and MATLAB logical).
    U8(ArrayD<u8>),
    /// `u16` values.
    U16(ArrayD<u16>),
    /// `u32` values.
    U32(ArrayD<u32>),
    /// `u64` values.
    U64(ArrayD<u64>),
    /// `i8` values.
    I8(ArrayD<i8>),
    /// `i16` values.
    I16(ArrayD<i16>),
    /// `i32` values.
    I32(ArrayD<i32>),
    /// `i64` values.
    I64(ArrayD<i64>),
    /// `f32` values.
    F32(ArrayD<f32>),
    /// `f64` values.
    F64(ArrayD<f64>),
}

macro_rules! each {
    ($self:expr, $a:ident => $body:expr) => {
        match $self {
            Array::U8($a) => $body,
            Array::U16($a) => $body,
            Array::U32($a) => $body,
            Array::U64($a) => $body,
            Array::I8($a) => $body,
            Array::I16($a) => $body,
            Array::I32($a) => $body,
            Array::I64($a) => $body,
            Array::F32($a) => $body,
            Array::F64($a) => $body,
        }
    };
}
pub(crate) use each;

impl<T: Element> From<ArrayD<T>> for Array {
    fn from(a: ArrayD<T>) -> Self {
        T::wrap(a)
    }
}

/// The placeholder path of errors raised by in-memory conversions; loaders replace it with the file's path.
const IN_MEMORY: &str = "<array>";

fn fmt_index(idx: &[usize]) -> String {
    let parts: Vec<String> = idx.iter().map(|d| d.to_string()).collect();
    format!("[{}]", parts.join(", "))
}

impl Array {
    /// The element type.
    ///
    /// ```
    /// let a = codedcam_io::Array::from(ndarray::arr1(&[1.0f64]).into_dyn());
    /// assert_eq!(a.dtype(), codedcam_io::DType::F64);
    /// ```
    pub fn dtype(&self) -> DType {
        match self {
            Array::U8(_) => DType::U8,
            Array::U16(_) => DType::U16,
            Array::U32(_) => DType::U32,
            Array::U64(_) => DType::U64,
            Array::I8(_) => DType::I8,
            Array::I16(_) => DType::I16,
            Array::I32(_) => DType::I32,
            Array::I64(_) => DType::I64,
            Array::F32(_) => DType::F32,
            Array::F64(_) => DType::F64,
        }
    }

    /// The shape.
    ///
    /// ```
    /// let a = codedcam_io::Array::from(ndarray::Array2::<u8>::zeros((3, 5)).into_dyn());
    /// assert_eq!(a.shape(), &[3, 5]);
    /// ```
    pub fn shape(&self) -> &[usize] {
        each!(self, a => a.shape())
    }

    /// The number of axes.
    ///
    /// ```
    /// let a = codedcam_io::Array::from(ndarray::Array2::<u8>::zeros((3, 5)).into_dyn());
    /// assert_eq!(a.ndim(), 2);
    /// ```
    pub fn ndim(&self) -> usize {
        self.shape().len()
    }

    /// All values as `f32`, converted as `scale` says (see [`Scale`]).
    ///
    /// ```
    /// use codedcam_io::{Array, Scale};
    /// let a = Array::from(ndarray::arr1(&[0u16, 65535]).into_dyn());
    /// assert_eq!(a.to_f32(Scale::TypeMax).as_slice().unwrap(), &[0.0, 1.0]);
    /// ```
    pub fn to_f32(&self, scale: Scale) -> ArrayD<f32> {
        let max = self.dtype().type_max();
        match (scale, self) {
            (Scale::Raw, _) | (Scale::TypeMax, Array::F32(_) | Array::F64(_)) => {
                each!(self, a => a.mapv(|v| v.to_f32()))
            }
            (Scale::TypeMax, Array::U8(_) | Array::U16(_) | Array::I8(_) | Array::I16(_)) => {
                let m = max.unwrap_or(1.0) as f32;
                each!(self, a => a.mapv(|v| v.to_f32() / m))
            }
            (Scale::TypeMax, _) => {
                let m = max.unwrap_or(1.0);
                each!(self, a => a.mapv(|v| (v.to_f64() / m) as f32))
            }
            (Scale::Divide(d), _) => each!(self, a => a.mapv(|v| v.to_f32() / d)),
        }
    }

    /// A video `(T, H, W)` in `f32`: the array must be 3-D; values are converted as `scale` says and must be
    /// finite. Float values are taken as they are (the library expects them in [0, 1]; this is not checked).
    ///
    /// ```
    /// use codedcam_io::{Array, Scale};
    /// let a = Array::from(ndarray::Array3::<u8>::from_elem((2, 2, 2), 255).into_dyn());
    /// assert_eq!(a.to_video(Scale::TypeMax).unwrap()[[1, 1, 1]], 1.0);
    /// let flat = Array::from(ndarray::Array2::<u8>::zeros((4, 4)).into_dyn());
    /// assert!(flat.to_video(Scale::TypeMax).unwrap_err().to_string().contains("2-D"));
    /// ```
    pub fn to_video(&self, scale: Scale) -> Result<Array3<f32>> {
        let p = Path::new(IN_MEMORY);
        if let [t, h, w, 3] = *self.shape() {
            return Err(parameter(
                p,
                format!(
                    "this is a colour video ({t}, {h}, {w}, 3), not a grey (T, H, W) one; read it as colour: \
                     --bayer PATTERN for simulate, --colour for eval (bayer= in Python)"
                ),
            ));
        }
        if self.ndim() != 3 {
            return Err(rank_error(p, self.shape(), "a video", "3-D (T, H, W)"));
        }
        let v = self.to_f32(scale);
        check_finite_f32(p, &v, self)?;
        v.into_dimensionality::<Ix3>()
            .map_err(|e| parameter(p, format!("internal shape error: {e}")))
    }

    /// A coded image `(H, W)` in `f32`: the array must be 2-D or `(1, H, W)`; values are converted as `scale`
    /// says and must be finite.
    ///
    /// ```
    /// use codedcam_io::{Array, Scale};
    /// let a = Array::from(ndarray::Array3::<f32>::from_elem((1, 2, 3), 2.5).into_dyn());
    /// assert_eq!(a.to_coded(Scale::Raw).unwrap().dim(), (2, 3));
    /// ```
    pub fn to_coded(&self, scale: Scale) -> Result<Array2<f32>> {
        let p = Path::new(IN_MEMORY);
        let shape = self.shape().to_vec();
        let hw = match shape.as_slice() {
            [h, w] => (*h, *w),
            [1, h, w] => (*h, *w),
            _ => {
                return Err(rank_error(
                    p,
                    &shape,
                    "a coded image",
                    "2-D (H, W) or (1, H, W)",
                ))
            }
        };
        let v = self.to_f32(scale);
        check_finite_f32(p, &v, self)?;
        v.into_shape_with_order(hw)
            .map_err(|e| parameter(p, format!("internal shape error: {e}")))
            .and_then(|a| {
                a.into_dimensionality::<Ix2>()
                    .map_err(|e| parameter(p, format!("internal shape error: {e}")))
            })
    }

    /// A binary mask `(T, H, W)` in `u8`: the array must be 3-D and every value, after `scale`, exactly 0 or 1
    /// (use [`Scale::Raw`] for 0/1 data, [`Scale::TypeMax`] for black-and-white images stored as 0/255).
    ///
    /// ```
    /// use codedcam_io::{Array, Scale};
    /// let a = Array::from(ndarray::arr3(&[[[0u8, 255]]]).into_dyn());
    /// assert_eq!(a.to_mask(Scale::TypeMax).unwrap()[[0, 0, 1]], 1);
    /// let e = a.to_mask(Scale::Raw).unwrap_err();
    /// assert!(e.to_string().contains("255 at index [0, 0, 1]"));
    /// ```
    pub fn to_mask(&self, scale: Scale) -> Result<Array3<u8>> {
        let p = Path::new(IN_MEMORY);
        if self.ndim() != 3 {
            return Err(rank_error(p, self.shape(), "a mask", "3-D (T, H, W)"));
        }
        let bad = |idx: Vec<usize>, v: String| {
            parameter(
                p,
                format!(
                    "mask value {v} at index {}: a binary mask holds only 0 and 1{}",
                    fmt_index(&idx),
                    if scale == Scale::TypeMax {
                        " (after dividing by the type's maximum)"
                    } else {
                        ""
                    }
                ),
            )
        };
        let out: ArrayD<u8> = match (self, scale) {
            (Array::U8(a), Scale::Raw) => {
                if let Some((i, v)) = first_where(a.view(), |v| v > 1) {
                    return Err(bad(i.slice().to_vec(), v.to_string()));
                }
                a.clone()
            }
            _ => {
                let f = self.to_f32(scale);
                if let Some((i, _)) = first_where(f.view(), |v| v != 0.0 && v != 1.0) {
                    let raw = each!(self, a => a[i.slice()].to_string());
                    return Err(bad(i.slice().to_vec(), raw));
                }
                f.mapv(|v| v as u8)
            }
        };
        out.into_dimensionality::<Ix3>()
            .map_err(|e| parameter(p, format!("internal shape error: {e}")))
    }
}

fn rank_error(p: &Path, shape: &[usize], what: &str, expected: &str) -> Error {
    let hint = match shape.len() {
        2 => " (H, W)",
        3 => " (T, H, W)",
        _ => "",
    };
    parameter(
        p,
        format!(
            "the array is {}-D{hint} with shape {}; {what} must be {expected}",
            shape.len(),
            codedcam::video::fmt_shape(shape)
        ),
    )
}

fn check_finite_f32(p: &Path, v: &ArrayD<f32>, src: &Array) -> Result<()> {
    if let Some((i, x)) = first_where(v.view(), |x: f32| !x.is_finite()) {
        let raw = each!(src, a => a[i.slice()].to_string());
        let note = if raw == x.to_string() {
            String::new()
        } else {
            format!(" ({raw} in the file does not fit f32)")
        };
        return Err(parameter(
            p,
            format!(
                "non-finite value {x} at index {}{note}; values must be finite",
                fmt_index(i.slice())
            ),
        ));
    }
    Ok(())
}

/// Attaches a path to an error from an in-memory conversion.
pub(crate) fn at<T>(r: Result<T>, path: &Path) -> Result<T> {
    r.map_err(|e| e.at(path))
}
