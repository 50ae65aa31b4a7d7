//! The crate's error type.
//!
//! Errors are grouped as image-rs groups them: [`Error::Decoding`] (the file is not what its format requires),
//! [`Error::Encoding`] (the data cannot be written as asked), [`Error::Parameter`] (the request does not fit the
//! file or the data: wrong rank, values outside what was asked for, a missing variable, an output in the way),
//! [`Error::Limits`] (a header asks for more than this crate is willing to allocate, see [`crate::limits`]),
//! [`Error::Unsupported`] (a valid file this crate does not read: another dtype, Fortran order, MATLAB v7.3) and
//! [`Error::Io`]. Every error carries the path of the file it is about, and its message starts with that path.

use std::path::{Path, PathBuf};
use thiserror::Error as ThisError;

/// The group an [`Error`] belongs to, for matching without destructuring.
///
/// ```
/// use codedcam_io::{Error, ErrorKind};
/// let e = Error::new(ErrorKind::Limits, "a.npy", "too big");
/// assert_eq!(e.kind(), ErrorKind::Limits);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// See [`Error::Decoding`].
    Decoding,
    /// See [`Error::Encoding`].
    Encoding,
    /// See [`Error::Parameter`].
    Parameter,
    /// See [`Error::Limits`].
    Limits,
    /// See [`Error::Unsupported`].
    Unsupported,
    /// See [`Error::Io`].
    Io,
    /// See [`Error::Library`].
    Library,
}

/// An error of this crate. It displays as `"{path}: {message}"`.
///
/// ```
/// use codedcam_io::{Error, ErrorKind};
/// let e = Error::new(ErrorKind::Decoding, "clip/orig.npy",
///     "truncated .npy: header says 10 u8 values (10 bytes), file holds 3");
/// assert_eq!(e.to_string(),
///     "clip/orig.npy: truncated .npy: header says 10 u8 values (10 bytes), file holds 3");
/// assert_eq!(e.path(), std::path::Path::new("clip/orig.npy"));
/// ```
#[derive(Debug, ThisError)]
pub enum Error {
    /// The file is corrupt, truncated, or not in the format its name says.
    #[error("{}: {message}", path.display())]
    Decoding {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong and what was expected.
        message: String,
    },
    /// The data cannot be written as asked (e.g. non-finite values, a size the format cannot hold).
    #[error("{}: {message}", path.display())]
    Encoding {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong and what was expected.
        message: String,
    },
    /// The request does not fit the data: wrong rank, values outside what was asked for, a missing
    /// variable, an output folder in the way.
    #[error("{}: {message}", path.display())]
    Parameter {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong and what was expected.
        message: String,
    },
    /// The file asks for more than this crate allows (see [`crate::limits`]); nothing was allocated.
    #[error("{}: {message}", path.display())]
    Limits {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong and what was expected.
        message: String,
    },
    /// A valid file, but of a kind this crate does not read.
    #[error("{}: {message}", path.display())]
    Unsupported {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong and what was expected.
        message: String,
    },
    /// The library refused what the file holds (a shape, a parameter, a non-finite value): its
    /// [`codedcam::Error`] is kept as the source, with its structured fields, and `context` says what was
    /// being done (empty when the library's message says it all).
    #[error("{}: {}{source}", path.display(), if context.is_empty() { String::new() } else { format!("{context}: ") })]
    Library {
        /// The file concerned.
        path: PathBuf,
        /// What was being done with it, e.g. "not a valid dictionary"; may be empty.
        context: Box<str>,
        /// The library's error.
        #[source]
        source: codedcam::Error,
    },
    /// An operating-system I/O error; `what` says what was being done ("cannot open", ...).
    #[error("{}: {what}: {source}", path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// What was being done.
        what: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    /// A new error of the given kind about the file at `path` (for [`ErrorKind::Io`] without an OS error
    /// the source is an `io::ErrorKind::Other`).
    ///
    /// ```
    /// let e = codedcam_io::Error::new(codedcam_io::ErrorKind::Parameter, "m.mat", "no variable 'x'");
    /// assert_eq!(e.to_string(), "m.mat: no variable 'x'");
    /// ```
    pub fn new(kind: ErrorKind, path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        let path = path.as_ref().to_path_buf();
        let message = message.into();
        match kind {
            ErrorKind::Decoding => Error::Decoding { path, message },
            ErrorKind::Encoding => Error::Encoding { path, message },
            ErrorKind::Parameter => Error::Parameter { path, message },
            ErrorKind::Limits => Error::Limits { path, message },
            ErrorKind::Unsupported => Error::Unsupported { path, message },
            ErrorKind::Io => Error::Io {
                path,
                what: message.clone(),
                source: std::io::Error::other(message),
            },
            ErrorKind::Library => Error::Library {
                path,
                context: "".into(),
                source: codedcam::Error::Infeasible(message),
            },
        }
    }

    /// An [`Error::Io`]: `what` says what was being done.
    ///
    /// ```
    /// let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file");
    /// let e = codedcam_io::Error::io("a.npy", "cannot open", io);
    /// assert_eq!(e.to_string(), "a.npy: cannot open: No such file");
    /// ```
    pub fn io(path: impl AsRef<Path>, what: impl Into<String>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            what: what.into(),
            source,
        }
    }

    /// An [`Error::Library`]: the library's error `source` about the file at `path`, in `context` (may be
    /// empty).
    ///
    /// ```
    /// use std::error::Error as _;
    /// let lib = codedcam::Error::shape("mask", &[9, 4, 4], &[8, 4, 4]);
    /// let e = codedcam_io::Error::library("m.npy", "as a mask", lib.clone());
    /// assert_eq!(e.to_string(), format!("m.npy: as a mask: {lib}"));
    /// let src = e.source().unwrap().downcast_ref::<codedcam::Error>().unwrap();
    /// assert!(matches!(src, codedcam::Error::Shape { got, .. } if got == &[8, 4, 4]));
    /// ```
    pub fn library(
        path: impl AsRef<Path>,
        context: impl Into<String>,
        source: codedcam::Error,
    ) -> Self {
        Error::Library {
            path: path.as_ref().to_path_buf(),
            context: context.into().into_boxed_str(),
            source,
        }
    }

    /// The group this error belongs to.
    ///
    /// ```
    /// let e = codedcam_io::Error::new(codedcam_io::ErrorKind::Unsupported, "a.npy", "complex64");
    /// assert_eq!(e.kind(), codedcam_io::ErrorKind::Unsupported);
    /// ```
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::Decoding { .. } => ErrorKind::Decoding,
            Error::Encoding { .. } => ErrorKind::Encoding,
            Error::Parameter { .. } => ErrorKind::Parameter,
            Error::Limits { .. } => ErrorKind::Limits,
            Error::Unsupported { .. } => ErrorKind::Unsupported,
            Error::Io { .. } => ErrorKind::Io,
            Error::Library { .. } => ErrorKind::Library,
        }
    }

    /// The file (or folder) the error is about.
    ///
    /// ```
    /// let e = codedcam_io::Error::new(codedcam_io::ErrorKind::Decoding, "frames/", "empty");
    /// assert_eq!(e.path().to_str(), Some("frames/"));
    /// ```
    pub fn path(&self) -> &Path {
        match self {
            Error::Decoding { path, .. }
            | Error::Encoding { path, .. }
            | Error::Parameter { path, .. }
            | Error::Limits { path, .. }
            | Error::Unsupported { path, .. }
            | Error::Io { path, .. }
            | Error::Library { path, .. } => path,
        }
    }

    /// The same error about another path (used when an in-memory conversion learns which file it came from).
    pub(crate) fn at(mut self, new: &Path) -> Self {
        match &mut self {
            Error::Decoding { path, .. }
            | Error::Encoding { path, .. }
            | Error::Parameter { path, .. }
            | Error::Limits { path, .. }
            | Error::Unsupported { path, .. }
            | Error::Io { path, .. }
            | Error::Library { path, .. } => *path = new.to_path_buf(),
        }
        self
    }
}

/// A library error about no file in particular (an in-memory conversion); the reader that called it puts
/// the file's path in (`Error::at`).
impl From<codedcam::Error> for Error {
    fn from(source: codedcam::Error) -> Self {
        Error::Library {
            path: PathBuf::new(),
            context: "".into(),
            source,
        }
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

pub(crate) fn decoding(path: &Path, msg: impl Into<String>) -> Error {
    Error::new(ErrorKind::Decoding, path, msg)
}
pub(crate) fn encoding(path: &Path, msg: impl Into<String>) -> Error {
    Error::new(ErrorKind::Encoding, path, msg)
}
pub(crate) fn parameter(path: &Path, msg: impl Into<String>) -> Error {
    Error::new(ErrorKind::Parameter, path, msg)
}
pub(crate) fn limits(path: &Path, msg: impl Into<String>) -> Error {
    Error::new(ErrorKind::Limits, path, msg)
}
pub(crate) fn unsupported(path: &Path, msg: impl Into<String>) -> Error {
    Error::new(ErrorKind::Unsupported, path, msg)
}
