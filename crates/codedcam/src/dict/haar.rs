//! The orthonormal 3D Haar dictionary for any patch size (unbalanced Haar).
//!
//! **1D structure.** An axis of length `n` is split top-down: an interval of length `m > 1` splits into a left
//! part of `n_L = ceil(m/2)` samples and a right part of `n_R = m − n_L` (Girardi–Sweldens / Fryzlewicz unbalanced
//! Haar). The split emits the wavelet `+sqrt(n_R/(n_L·m))` on the left part, `−sqrt(n_L/(n_R·m))` on the right;
//! the scaling function of an interval is its normalised indicator. When `n = 2^J` this is the standard Haar basis.
//!
//! **3D (Mallat style, like `wavedec3`).** Let `H_a` be the depth of axis `a`'s split tree (`ceil(log2 n_a)`).
//! There are `J = max(H_t, H_y, H_x)` levels; at level `j` (coarsest `j = J` first) every axis with `H_a ≥ j` splits
//! each interval of its approximation band once (an axis already at length 1 is not split). For each cell
//! `I_t × I_y × I_x` of the approximation band, the detail atoms are the separable products of, per axis, the
//! scaling function or (on splitting axes) the wavelet of that interval, with at least one wavelet: 7 octants when
//! all three axes split, 3 or 1 otherwise.
//!
//! **Order.** Atom 0 is the constant; then levels from coarse to fine; within a level, cells in `(t, y, x)` order;
//! within a cell, octants in the binary order of (wavelet in t, in y, in x).
//!
//! The atoms are piecewise constant on boxes and form an orthonormal basis: `DᵀD = I`.

use super::Dictionary;
use crate::{Error, Result};
use ndarray::Array2;

/// An interval `[start, start + len)` of one axis.
#[derive(Clone, Copy, Debug)]
struct Interval {
    start: usize,
    len: usize,
}

/// Partitions of `[0, n)` by depth of the top-down split tree; the last one is all singletons.
fn partitions(n: usize) -> Vec<Vec<Interval>> {
    let mut out = vec![vec![Interval { start: 0, len: n }]];
    while out.last().is_some_and(|p| p.iter().any(|i| i.len > 1)) {
        let prev = out.last().expect("non-empty");
        let mut next = Vec::with_capacity(prev.len() * 2);
        for &i in prev {
            if i.len > 1 {
                let l = i.len.div_ceil(2);
                next.push(Interval {
                    start: i.start,
                    len: l,
                });
                next.push(Interval {
                    start: i.start + l,
                    len: i.len - l,
                });
            } else {
                next.push(i);
            }
        }
        out.push(next);
    }
    out
}

/// The 1D function on `[0, n)`: scaling (`wavelet = false`) or wavelet of interval `i`.
fn function(n: usize, i: Interval, wavelet: bool) -> Vec<f64> {
    let mut f = vec![0.0; n];
    if !wavelet {
        let v = 1.0 / (i.len as f64).sqrt();
        f[i.start..i.start + i.len].fill(v);
    } else {
        let nl = i.len.div_ceil(2);
        let nr = i.len - nl;
        let m = i.len as f64;
        let (a, b) = (
            (nr as f64 / (nl as f64 * m)).sqrt(),
            -(nl as f64 / (nr as f64 * m)).sqrt(),
        );
        f[i.start..i.start + nl].fill(a);
        f[i.start + nl..i.start + i.len].fill(b);
    }
    f
}

/// The orthonormal 3D (Mallat-style, unbalanced) Haar basis of `frames × patch × patch` patches: `T·M·M` atoms.
///
/// ```
/// let d = codedcam::dict::haar::haar3(9, 7).unwrap();
/// assert_eq!(d.len(), 441);
/// let g = d.atoms().dot(&d.atoms().t());
/// assert!((g[[3, 3]] - 1.0).abs() < 1e-5 && g[[3, 4]].abs() < 1e-5);
/// ```
pub fn haar3(frames: usize, patch: usize) -> Result<Dictionary> {
    if frames == 0 || patch == 0 {
        return Err(Error::param(
            "patch",
            format!("frames and patch size must be positive, got T = {frames}, M = {patch}"),
        ));
    }
    let pt = partitions(frames);
    let ps = partitions(patch);
    let (ht, hs) = (pt.len() - 1, ps.len() - 1);
    let levels = ht.max(hs);
    let n = frames * patch * patch;
    let mut atoms: Vec<f32> = Vec::with_capacity(n * n);
    let mut push = |ft: &[f64], fy: &[f64], fx: &[f64]| {
        for &a in ft {
            for &b in fy {
                for &c in fx {
                    atoms.push((a * b * c) as f32);
                }
            }
        }
    };
    let whole_t = Interval {
        start: 0,
        len: frames,
    };
    let whole_s = Interval {
        start: 0,
        len: patch,
    };
    push(
        &function(frames, whole_t, false),
        &function(patch, whole_s, false),
        &function(patch, whole_s, false),
    );
    for j in (1..=levels).rev() {
        let split_t = j <= ht;
        let split_s = j <= hs;
        let band_t = if split_t { &pt[ht - j] } else { &pt[0] };
        let band_s = if split_s { &ps[hs - j] } else { &ps[0] };
        for &it in band_t {
            for &iy in band_s {
                for &ix in band_s {
                    let st = split_t && it.len > 1;
                    let sy = split_s && iy.len > 1;
                    let sx = split_s && ix.len > 1;
                    for octant in 1..8u8 {
                        let (wt, wy, wx) = (octant & 4 != 0, octant & 2 != 0, octant & 1 != 0);
                        if (wt && !st) || (wy && !sy) || (wx && !sx) {
                            continue;
                        }
                        push(
                            &function(frames, it, wt),
                            &function(patch, iy, wy),
                            &function(patch, ix, wx),
                        );
                    }
                }
            }
        }
    }
    let k = atoms.len() / n;
    debug_assert_eq!(k, n, "the Haar construction yields a basis");
    let atoms = Array2::from_shape_vec((k, n), atoms)
        .map_err(|e| Error::Infeasible(format!("internal Haar construction error: {e}")))?;
    Dictionary::new(atoms, frames, patch)
}
