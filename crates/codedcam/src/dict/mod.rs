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

    /// The dictionary resampled in time to `frames` sub-frames, by area: sub-frame `t` of `T` integrates the
    /// light of the slot `[t/T, (t+1)/T)` of the exposure, so new sub-frame `u` of `frames` is the
    /// slot-overlap-weighted mean of the old ones, `a'(u) = Σ_t |[u/T', (u+1)/T') ∩ [t/T, (t+1)/T)| · T' · a(t)`,
    /// then every atom is renormalised. It keeps what a space-time atom shows (an edge moving at the
    /// same speed across the exposure) at another sub-frame rate: how codedcam derives a dictionary for a `T`
    /// it ships no learned dictionary for. Atoms that resampling all but cancels (norm below 10⁻³ of the
    /// original's, e.g. a flicker faster than the new sub-frames) are dropped; an error if none is left.
    /// Resampling to the same `T` is the identity.
    ///
    /// ```
    /// use codedcam::dict::Dictionary;
    /// // One atom that brightens linearly over 4 sub-frames, 1 x 1 pixel.
    /// let d = Dictionary::normalized(ndarray::array![[1.0f32, 2.0, 3.0, 4.0]], 4, 1).unwrap();
    /// let r = d.resample_frames(2).unwrap();
    /// assert_eq!((r.frames(), r.patch(), r.len()), (2, 1, 1));
    /// // Slots [0, 1/2) and [1/2, 1) average sub-frames (1, 2) and (3, 4): 1.5 and 3.5, renormalised.
    /// let n = (1.5f32 * 1.5 + 3.5 * 3.5).sqrt();
    /// assert!((r.atom(0)[0] - 1.5 / n).abs() < 1e-6 && (r.atom(0)[1] - 3.5 / n).abs() < 1e-6);
    /// assert_eq!(d.resample_frames(4).unwrap(), d);
    /// assert!(d.resample_frames(0).is_err());
    /// ```
    pub fn resample_frames(&self, frames: usize) -> Result<Dictionary> {
        let (t0, m) = (self.frames, self.patch);
        if frames == 0 {
            return Err(Error::param("frames", "must be at least 1"));
        }
        if frames == t0 {
            return Ok(self.clone());
        }
        // weights[u][t]: the overlap of the new slot u with the old slot t, times `frames`.
        let weights: Vec<Vec<(usize, f64)>> = (0..frames)
            .map(|u| {
                let (a, b) = (u as f64 / frames as f64, (u + 1) as f64 / frames as f64);
                (0..t0)
                    .filter_map(|t| {
                        let lo = a.max(t as f64 / t0 as f64);
                        let hi = b.min((t + 1) as f64 / t0 as f64);
                        (hi > lo).then_some((t, (hi - lo) * frames as f64))
                    })
                    .collect()
            })
            .collect();
        let plane = m * m;
        let mut kept: Vec<f32> = Vec::with_capacity(self.len() * frames * plane);
        let mut new = vec![0f32; frames * plane];
        for old in self.atoms.outer_iter() {
            for (u, ws) in weights.iter().enumerate() {
                for p in 0..plane {
                    let v: f64 = ws.iter().map(|&(t, w)| w * old[t * plane + p] as f64).sum();
                    new[u * plane + p] = v as f32;
                }
            }
            let norm =
                |a: &mut dyn Iterator<Item = f32>| a.map(|v| (v as f64).powi(2)).sum::<f64>();
            // The old atom's norm per sub-frame slot, to compare like with like.
            let (n_new, n_old) = (
                norm(&mut new.iter().copied()) / frames as f64,
                norm(&mut old.iter().copied()) / t0 as f64,
            );
            if n_new > 1e-6 * n_old {
                kept.extend_from_slice(&new);
            }
        }
        let k = kept.len() / (frames * plane);
        if k == 0 {
            return Err(Error::param(
                "frames",
                format!("resampling the dictionary to {frames} sub-frames cancels every atom"),
            ));
        }
        let atoms =
            Array2::from_shape_vec((k, frames * plane), kept).expect("whole atoms were kept");
        Dictionary::normalized(atoms, frames, m)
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
