//! Sparse representations of space-time patches: the [`Dictionary`] type shared by training and
//! reconstruction.
//!
//! A dictionary holds `K` atoms, each an `M × M × T` space-time patch flattened time-major,
//! `index = t·M·M + y·M + x` (the `(T, H, W)` layout of a video). On disk it is an `.npy` of shape
//! `(K, T, M, M)`, `f32`, with unit-norm atoms.
//!
//! * analytic dictionaries: [`dct`] (orthonormal 3D DCT-II, overcomplete DCT), [`haar`] (orthonormal unbalanced
//!   3D Haar), [`random`] (Gaussian);
//! * learning: [`training`] (patch sampling with augmentation), [`ksvd`] (approximate K-SVD with checkpoints,
//!   merging, representation quality, benchmark) and [`learn`] (both in one call, the front ends' parameters).
//!
//! ```
//! use codedcam::dict::{dct::dct3, haar::haar3, random::random_dictionary};
//! assert_eq!(dct3(9, 7).unwrap().len(), 441);
//! assert_eq!(haar3(9, 7).unwrap().len(), 441);
//! assert_eq!(random_dictionary(9, 7, 1000, 0).unwrap().len(), 1000);
//! ```

pub mod dct;
pub mod haar;
pub mod ksvd;
pub mod learn;
pub mod random;
pub mod training;

use crate::video::check_finite;
use crate::{Error, Result};
use ndarray::{Array2, Array4, ArrayView1, ArrayView2};

/// Largest deviation of an atom's Euclidean norm from 1 that [`Dictionary::new`] accepts.
pub const NORM_TOLERANCE: f32 = 1e-3;

/// A dictionary of `K` unit-norm space-time atoms of `frames × patch × patch` samples.
///
/// ```
/// use codedcam::dict::Dictionary;
/// let mut atoms = ndarray::Array2::<f32>::zeros((3, 2 * 2 * 2));
/// for k in 0..3 { atoms[[k, k]] = 1.0; }
/// let d = Dictionary::new(atoms, 2, 2).unwrap();
/// assert_eq!((d.len(), d.frames(), d.patch(), d.dim()), (3, 2, 2, 8));
/// assert_eq!(d.to_array4().dim(), (3, 2, 2, 2));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Dictionary {
    atoms: Array2<f32>,
    frames: usize,
    patch: usize,
}

impl Dictionary {
    /// Wraps a `(K, T·M·M)` matrix of atoms (one atom per row), checking shape, finiteness and unit norms.
    ///
    /// ```
    /// let bad = ndarray::Array2::<f32>::from_elem((2, 8), 1.0); // norms sqrt(8)
    /// assert!(codedcam::dict::Dictionary::new(bad, 2, 2).is_err());
    /// ```
    pub fn new(atoms: Array2<f32>, frames: usize, patch: usize) -> Result<Self> {
        if frames == 0 || patch == 0 {
            return Err(Error::param(
                "dictionary",
                format!("frames and patch size must be positive, got T = {frames}, M = {patch}"),
            ));
        }
        let n = frames * patch * patch;
        if atoms.ncols() != n {
            return Err(Error::shape(
                "dictionary atoms",
                format!("(K, {n}) for T = {frames}, M = {patch}"),
                atoms.shape(),
            ));
        }
        if atoms.nrows() == 0 {
            return Err(Error::param("dictionary", "has zero atoms"));
        }
        check_finite("dictionary", atoms.view())?;
        for (k, row) in atoms.outer_iter().enumerate() {
            let norm = row.dot(&row).sqrt();
            if (norm - 1.0).abs() > NORM_TOLERANCE {
                return Err(Error::param(
                    "dictionary",
                    format!("atom {k} has norm {norm}, expected unit-norm atoms (within {NORM_TOLERANCE})"),
                ));
            }
        }
        Ok(Dictionary {
            atoms,
            frames,
            patch,
        })
    }

    /// Normalises every row of `atoms` to unit norm, then wraps it; zero rows are an error.
    ///
    /// ```
    /// let a = ndarray::Array2::<f32>::from_elem((2, 8), 1.0);
    /// let d = codedcam::dict::Dictionary::normalized(a, 2, 2).unwrap();
    /// assert!((d.atom(1).dot(&d.atom(1)) - 1.0).abs() < 1e-6);
    /// ```
    pub fn normalized(mut atoms: Array2<f32>, frames: usize, patch: usize) -> Result<Self> {
        for (k, mut row) in atoms.outer_iter_mut().enumerate() {
            let norm = row.dot(&row).sqrt();
            if !(norm > 0.0 && norm.is_finite()) {
                return Err(Error::param(
                    "dictionary",
                    format!("atom {k} has norm {norm} and cannot be normalised"),
                ));
            }
            row.mapv_inplace(|v| v / norm);
        }
        Self::new(atoms, frames, patch)
    }

    /// Builds a dictionary from the file layout `(K, T, M, M)`.
    ///
    /// ```
    /// let mut a = ndarray::Array4::<f32>::zeros((1, 1, 2, 2));
    /// a[[0, 0, 1, 1]] = 1.0;
    /// let d = codedcam::dict::Dictionary::from_array4(a).unwrap();
    /// assert_eq!(d.atom(0)[3], 1.0);
    /// ```
    pub fn from_array4(a: Array4<f32>) -> Result<Self> {
        let (k, t, m1, m2) = a.dim();
        if m1 != m2 {
            return Err(Error::shape(
                "dictionary",
                "(K, T, M, M) with square M x M atoms",
                a.shape(),
            ));
        }
        let a = a.as_standard_layout().into_owned();
        let atoms = a
            .into_shape_with_order((k, t * m1 * m2))
            .map_err(|_| Error::shape("dictionary", "(K, T, M, M)", &[k, t, m1, m2]))?;
        Self::new(atoms, t, m1)
    }

    /// The file layout `(K, T, M, M)`.
    ///
    /// ```
    /// let d = codedcam::dict::Dictionary::normalized(ndarray::Array2::ones((4, 18)), 2, 3).unwrap();
    /// assert_eq!(d.to_array4().dim(), (4, 2, 3, 3));
    /// ```
    pub fn to_array4(&self) -> Array4<f32> {
        self.atoms
            .clone()
            .into_shape_with_order((self.len(), self.frames, self.patch, self.patch))
            .expect("atoms are stored contiguous (K, T*M*M)")
    }

    /// The `(K, T·M·M)` atom matrix, one atom per row.
    ///
    /// ```
    /// let d = codedcam::dict::Dictionary::normalized(ndarray::Array2::ones((4, 18)), 2, 3).unwrap();
    /// assert_eq!(d.atoms().dim(), (4, 18));
    /// ```
    pub fn atoms(&self) -> ArrayView2<'_, f32> {
        self.atoms.view()
    }

    /// Atom `k` as a flat time-major vector.
    ///
    /// ```
    /// let d = codedcam::dict::Dictionary::normalized(ndarray::Array2::ones((4, 18)), 2, 3).unwrap();
    /// assert_eq!(d.atom(3).len(), 18);
    /// ```
    pub fn atom(&self, k: usize) -> ArrayView1<'_, f32> {
        self.atoms.row(k)
    }

    /// Consumes the dictionary, returning its `(K, T·M·M)` matrix.
    ///
    /// ```
    /// let d = codedcam::dict::Dictionary::normalized(ndarray::Array2::ones((4, 18)), 2, 3).unwrap();
    /// assert_eq!(d.into_atoms().nrows(), 4);
    /// ```
    pub fn into_atoms(self) -> Array2<f32> {
        self.atoms
    }

    /// Number of atoms `K`.
    ///
    /// ```
    /// let d = codedcam::dict::Dictionary::normalized(ndarray::Array2::ones((4, 18)), 2, 3).unwrap();
    /// assert_eq!(d.len(), 4);
    /// ```
    pub fn len(&self) -> usize {
        self.atoms.nrows()
    }

    /// Always false: a dictionary has at least one atom.
    ///
    /// ```
    /// let d = codedcam::dict::Dictionary::normalized(ndarray::Array2::ones((1, 2)), 2, 1).unwrap();
    /// assert!(!d.is_empty());
    /// ```
    pub fn is_empty(&self) -> bool {
        self.atoms.nrows() == 0
    }

    /// Sub-frames per atom, `T`.
    ///
    /// ```
    /// let d = codedcam::dict::Dictionary::normalized(ndarray::Array2::ones((1, 18)), 2, 3).unwrap();
    /// assert_eq!(d.frames(), 2);
    /// ```
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Spatial patch side, `M`.
    ///
    /// ```
    /// let d = codedcam::dict::Dictionary::normalized(ndarray::Array2::ones((1, 18)), 2, 3).unwrap();
    /// assert_eq!(d.patch(), 3);
    /// ```
    pub fn patch(&self) -> usize {
        self.patch
    }

    /// Length of an atom, `T·M·M`.
    ///
    /// ```
    /// let d = codedcam::dict::Dictionary::normalized(ndarray::Array2::ones((1, 18)), 2, 3).unwrap();
    /// assert_eq!(d.dim(), 18);
    /// ```
    pub fn dim(&self) -> usize {
        self.atoms.ncols()
    }
}

/// The analytic dictionaries by name, as the front ends offer them.
///
/// ```
/// assert_eq!("haar".parse::<codedcam::dict::Analytic>().unwrap(), codedcam::dict::Analytic::Haar);
/// assert!("fourier".parse::<codedcam::dict::Analytic>().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Analytic {
    /// The 3D DCT-II ([`dct::dct3`]), or the over-complete DCT ([`dct::overcomplete_dct3`]) with more atoms.
    Dct,
    /// The orthonormal 3D unbalanced Haar basis ([`haar::haar3`]).
    Haar,
    /// i.i.d. Gaussian atoms normalised to unit norm ([`random::random_dictionary`]).
    Random,
}

impl std::str::FromStr for Analytic {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "dct" => Ok(Analytic::Dct),
            "haar" => Ok(Analytic::Haar),
            "random" => Ok(Analytic::Random),
            _ => Err(Error::param(
                "dictionary",
                format!("unknown analytic dictionary '{s}'; expected one of dct, haar, random"),
            )),
        }
    }
}

/// An analytic dictionary of `frames × patch × patch` atoms: `atoms` is the number of atoms (default, and
/// for Haar the only choice: the complete `M·M·T`; required for random), `seed` seeds the random one.
///
/// ```
/// use codedcam::dict::{analytic, Analytic};
/// assert_eq!(analytic(Analytic::Dct, 2, 3, None, 0).unwrap().len(), 18);
/// assert_eq!(analytic(Analytic::Dct, 2, 3, Some(40), 0).unwrap().len(), 40);
/// assert!(analytic(Analytic::Haar, 2, 3, Some(40), 0).is_err());
/// assert!(analytic(Analytic::Random, 2, 3, None, 0).is_err());
/// ```
pub fn analytic(
    kind: Analytic,
    frames: usize,
    patch: usize,
    atoms: Option<usize>,
    seed: u64,
) -> Result<Dictionary> {
    let complete = patch * patch * frames;
    match kind {
        Analytic::Dct => match atoms {
            Some(k) if k != complete => dct::overcomplete_dct3(frames, patch, k),
            _ => dct::dct3(frames, patch),
        },
        Analytic::Haar => match atoms {
            Some(k) if k != complete => Err(Error::param(
                "atoms",
                format!("{k}: the 3D Haar basis is complete, with M*M*T = {complete} atoms"),
            )),
            _ => haar::haar3(frames, patch),
        },
        Analytic::Random => {
            let k = atoms
                .ok_or_else(|| Error::param("atoms", "K is required for a random dictionary"))?;
            random::random_dictionary(frames, patch, k, seed)
        }
    }
}
