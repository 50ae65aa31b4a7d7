//! The library's error type.
//!
//! Every fallible function in the crate returns [`Result`]. Parameter names in errors are the names of the
//! corresponding command-line flags without dashes (`bump`, `frames`, `patch`, ...), so a front end can map them.

use thiserror::Error as ThisError;

/// Errors raised by the core library.
///
/// ```
/// use codedcam::Error;
/// let e = Error::param("bump", "must be at least 1, got 0");
/// assert_eq!(e.to_string(), "invalid bump: must be at least 1, got 0");
/// ```
#[derive(Debug, ThisError, Clone, PartialEq)]
pub enum Error {
    /// Two arrays (or an array and a parameter) disagree in shape. The shapes are kept as numbers: `got` is
    /// the shape that was found, `expected` the shape it should have had (or, where no single shape is
    /// expected, the rule it breaks).
    #[error(
        "shape mismatch for {what}: expected {expected}, got {}",
        crate::video::fmt_shape(got)
    )]
    Shape {
        /// What was being checked, e.g. "mask vs video".
        what: String,
        /// The expected shape, or the rule.
        expected: Expected,
        /// The shape that was found (for a flat buffer, its length).
        got: Vec<usize>,
    },
    /// A parameter is out of its valid range or inconsistent with another one.
    #[error("invalid {name}: {reason}")]
    Param {
        /// The parameter's name (the CLI flag without dashes).
        name: String,
        /// What is wrong and what was expected.
        reason: String,
    },
    /// An array holds NaN or infinity.
    #[error("{what} contains a non-finite value ({value}) at index {index:?}")]
    NonFinite {
        /// Which array.
        what: String,
        /// The multi-index of the first offending element.
        index: Vec<usize>,
        /// The offending value, printed.
        value: String,
    },
    /// The requested computation is impossible for these inputs (e.g. coverage cannot be achieved).
    #[error("{0}")]
    Infeasible(String),
}

impl Error {
    /// Shorthand for [`Error::Param`].
    ///
    /// ```
    /// let e = codedcam::Error::param("frames", "must be positive");
    /// assert!(matches!(e, codedcam::Error::Param { .. }));
    /// ```
    pub fn param(name: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Param {
            name: name.into(),
            reason: reason.into(),
        }
    }

    /// Shorthand for [`Error::Shape`]: `expected` is a shape (a slice or an array of sizes) or a rule (text).
    ///
    /// ```
    /// use codedcam::{Error, error::Expected};
    /// let e = Error::shape("mask", &[9, 4, 4], &[8, 4, 4]);
    /// assert_eq!(e.to_string(), "shape mismatch for mask: expected (9, 4, 4), got (8, 4, 4)");
    /// let Error::Shape { expected, got, .. } = e else { unreachable!() };
    /// assert_eq!((expected, got), (Expected::Shape(vec![9, 4, 4]), vec![8, 4, 4]));
    /// let e = Error::shape("mask", "a non-empty (T, H, W) array", &[0, 4, 4]);
    /// assert!(matches!(e, Error::Shape { expected: Expected::Rule(_), .. }));
    /// ```
    pub fn shape(what: impl Into<String>, expected: impl Into<Expected>, got: &[usize]) -> Self {
        Error::Shape {
            what: what.into(),
            expected: expected.into(),
            got: got.to_vec(),
        }
    }
}

/// What a shape was expected to be: one shape, or a rule that no single shape states (e.g. "a non-empty
/// (T, H, W) array", "at least 16 x 16 pixels").
///
/// ```
/// use codedcam::error::Expected;
/// assert_eq!(Expected::from(&[2, 3][..]).to_string(), "(2, 3)");
/// assert_eq!(Expected::from("at least one frame").to_string(), "at least one frame");
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Expected {
    /// This shape exactly.
    Shape(Vec<usize>),
    /// A rule, in words.
    Rule(String),
}

impl std::fmt::Display for Expected {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Expected::Shape(s) => f.write_str(&crate::video::fmt_shape(s)),
            Expected::Rule(r) => f.write_str(r),
        }
    }
}

impl From<&[usize]> for Expected {
    fn from(s: &[usize]) -> Self {
        Expected::Shape(s.to_vec())
    }
}

impl<const N: usize> From<&[usize; N]> for Expected {
    fn from(s: &[usize; N]) -> Self {
        Expected::Shape(s.to_vec())
    }
}

impl From<Vec<usize>> for Expected {
    fn from(s: Vec<usize>) -> Self {
        Expected::Shape(s)
    }
}

impl From<&str> for Expected {
    fn from(r: &str) -> Self {
        Expected::Rule(r.to_string())
    }
}

impl From<String> for Expected {
    fn from(r: String) -> Self {
        Expected::Rule(r)
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
