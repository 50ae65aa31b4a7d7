//! Shared machinery of the slot-based baselines (thin-out, flexible voxels): reading the slot structure of a
//! single-slot mask and interpolating samples that lie on a lattice back to full resolution.

use super::Interpolation;
use crate::{Error, Result};
use ndarray::{Array2, ArrayView2, ArrayView3, ArrayViewMut2, Axis};
use rayon::prelude::*;
use std::ops::Range;

/// The slot structure of a mask in which every pixel opens during exactly one run of sub-frames.
#[derive(Debug, Clone)]
pub(crate) struct SlotLayout {
    /// Sub-frame range of each slot, in time order, pairwise disjoint.
    pub slots: Vec<Range<usize>>,
    /// Slot index of each pixel.
    pub slot_of: Array2<usize>,
    /// Period of the slot map (rows, columns): the cell in which every slot appears exactly once.
    pub period: (usize, usize),
}

impl SlotLayout {
    /// Reads the layout; `what` names the baseline in error messages.
    pub fn from_mask(mask: ArrayView3<'_, u8>, what: &str) -> Result<Self> {
        let (t_count, h, w) = mask.dim();
        if t_count == 0 || h == 0 || w == 0 {
            return Err(Error::shape(
                "mask",
                "a non-empty (T, H, W) mask",
                mask.shape(),
            ));
        }
        let mut runs = Array2::<(usize, usize)>::from_elem((h, w), (0, 0));
        for y in 0..h {
            for x in 0..w {
                let line = mask.slice(ndarray::s![.., y, x]);
                let mut start = None;
                let mut end = 0;
                for (t, &v) in line.iter().enumerate() {
                    match v {
                        0 => {}
                        1 => {
                            match start {
                                None => start = Some(t),
                                Some(_) if end != t => {
                                    return Err(Error::param(
                                        "mask",
                                        format!(
                                            "{what} needs a mask in which each pixel opens during one run of \
                                             sub-frames; pixel (y, x) = ({y}, {x}) opens more than once"
                                        ),
                                    ))
                                }
                                Some(_) => {}
                            }
                            end = t + 1;
                        }
                        v => {
                            return Err(Error::param(
                                "mask",
                                format!("a binary mask holds only 0 and 1; found {v} at (y, x) = ({y}, {x})"),
                            ))
                        }
                    }
                }
                let Some(s) = start else {
                    return Err(Error::param(
                        "mask",
                        format!("{what}: pixel (y, x) = ({y}, {x}) never opens"),
                    ));
                };
                runs[[y, x]] = (s, end);
            }
        }
        let mut distinct: Vec<(usize, usize)> = runs.iter().copied().collect();
        distinct.sort_unstable();
        distinct.dedup();
        for pair in distinct.windows(2) {
            if pair[1].0 < pair[0].1 {
                return Err(Error::param(
                    "mask",
                    format!(
                        "{what} needs disjoint exposure slots; sub-frames {}..{} and {}..{} overlap",
                        pair[0].0, pair[0].1, pair[1].0, pair[1].1
                    ),
                ));
            }
        }
        let slots: Vec<Range<usize>> = distinct.iter().map(|&(s, e)| s..e).collect();
        let slot_of = runs.mapv(|r| distinct.binary_search(&r).unwrap_or(0));
        let k = slots.len();
        let period = (min_period(&slot_of, Axis(0)), min_period(&slot_of, Axis(1)));
        if period.0 * period.1 != k || period.0 > h || period.1 > w {
            return Err(Error::param(
                "mask",
                format!(
                    "{what} needs a periodic slot layout whose cell holds each of its {k} slots once; the mask's \
                     slot map repeats every {} rows and {} columns",
                    period.0, period.1
                ),
            ));
        }
        let mut seen = vec![false; k];
        for y in 0..period.0 {
            for x in 0..period.1 {
                seen[slot_of[[y, x]]] = true;
            }
        }
        if seen.iter().any(|s| !s) {
            return Err(Error::param(
                "mask",
                format!(
                    "{what}: a {}x{} cell of the slot map misses some of the {k} slots",
                    period.0, period.1
                ),
            ));
        }
        Ok(SlotLayout {
            slots,
            slot_of,
            period,
        })
    }

    /// The normalised samples: each pixel's coded value divided by its slot length (per-sub-frame intensity).
    pub fn normalised(&self, coded: ArrayView2<'_, f32>) -> Array2<f32> {
        let mut out = coded.to_owned();
        for (v, &s) in out.iter_mut().zip(self.slot_of.iter()) {
            *v /= self.slots[s].len() as f32;
        }
        out
    }

    /// The lattice of pixels whose slot lies in `group`, if it is one.
    pub fn lattice(&self, group: Range<usize>) -> Option<Lattice> {
        let (py, px) = self.period;
        let member =
            Array2::from_shape_fn((py, px), |(y, x)| group.contains(&self.slot_of[[y, x]]));
        Lattice::from_cell(member)
    }

    /// Index of the slot containing sub-frame `t`, or the slot whose range is nearest.
    pub fn slot_at(&self, t: usize) -> usize {
        let mut best = (usize::MAX, 0);
        for (i, r) in self.slots.iter().enumerate() {
            if r.contains(&t) {
                return i;
            }
            let d = if t < r.start {
                r.start - t
            } else {
                t + 1 - r.end
            };
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }
}

fn min_period(a: &Array2<usize>, axis: Axis) -> usize {
    let n = a.len_of(axis);
    (1..n)
        .find(|&p| (0..n - p).all(|i| a.index_axis(axis, i) == a.index_axis(axis, i + p)))
        .unwrap_or(n)
}

/// A coset `origin + L` of a 2D integer lattice `L` that contains the period lattice `py·Z × px·Z`.
#[derive(Debug, Clone)]
pub(crate) struct Lattice {
    member: Array2<bool>,
    origin: (i64, i64),
    a: (i64, i64),
    b: (i64, i64),
    /// inverse of [a b] (columns), for solving p = origin + s·a + u·b
    inv: [[f64; 2]; 2],
}

impl Lattice {
    /// Builds the lattice from the member pixels of one period cell; `None` if they do not form a coset.
    pub fn from_cell(member: Array2<bool>) -> Option<Lattice> {
        let (py, px) = member.dim();
        let pts: Vec<(i64, i64)> = member
            .indexed_iter()
            .filter(|&(_, &m)| m)
            .map(|((y, x), _)| (y as i64, x as i64))
            .collect();
        let &origin = pts.first()?;
        let (pyi, pxi) = (py as i64, px as i64);
        let diff: Vec<(i64, i64)> = pts
            .iter()
            .map(|&(y, x)| {
                (
                    (y - origin.0).rem_euclid(pyi),
                    (x - origin.1).rem_euclid(pxi),
                )
            })
            .collect();
        let in_l = |v: (i64, i64)| -> bool {
            let (y, x) = (
                (v.0.rem_euclid(pyi) + origin.0) % pyi,
                (v.1.rem_euclid(pxi) + origin.1) % pxi,
            );
            member[[y as usize, x as usize]]
        };
        // a coset: the differences must be closed under addition
        for &d in &diff {
            for &e in &diff {
                if !in_l((d.0 + e.0, d.1 + e.1)) {
                    return None;
                }
            }
        }
        let covolume = (py * px / pts.len()) as i64;
        let m = pyi.max(pxi);
        let mut vecs: Vec<(i64, i64)> = Vec::new();
        for vy in -m..=m {
            for vx in -m..=m {
                if (vy, vx) != (0, 0) && in_l((vy, vx)) {
                    vecs.push((vy, vx));
                }
            }
        }
        // deterministic order: length, then prefer non-negative components
        vecs.sort_by_key(|&(y, x)| (y * y + x * x, -y, -x));
        let a = *vecs.first()?;
        let b = *vecs
            .iter()
            .find(|&&(y, x)| (a.0 * x - a.1 * y).abs() == covolume)?;
        let det = (a.0 * b.1 - a.1 * b.0) as f64;
        // columns a, b: [a.0 b.0; a.1 b.1]^-1
        let inv = [
            [b.1 as f64 / det, -b.0 as f64 / det],
            [-a.1 as f64 / det, a.0 as f64 / det],
        ];
        Some(Lattice {
            member,
            origin,
            a,
            b,
            inv,
        })
    }

    fn contains(&self, y: i64, x: i64) -> bool {
        let (py, px) = self.member.dim();
        self.member[[
            y.rem_euclid(py as i64) as usize,
            x.rem_euclid(px as i64) as usize,
        ]]
    }

    /// Interpolates `samples` (meaningful only at the lattice's pixels) to every pixel of `out`.
    ///
    /// Bilinear in lattice coordinates (standard bilinear on a rectangular lattice, diagonal on a quincunx one);
    /// corners outside the image are dropped and the weights renormalised (edge replication); a pixel with no
    /// corner inside takes its nearest sample. Exact at lattice pixels and for affine images away from edges.
    pub fn interpolate(
        &self,
        samples: ArrayView2<'_, f32>,
        mode: Interpolation,
        mut out: ArrayViewMut2<'_, f32>,
    ) {
        let (h, w) = samples.dim();
        let (py, px) = self.member.dim();
        out.axis_iter_mut(Axis(0))
            .into_par_iter()
            .enumerate()
            .for_each(|(y, mut row)| {
                for x in 0..w {
                    let (ry, rx) = (
                        (y as i64 - self.origin.0) as f64,
                        (x as i64 - self.origin.1) as f64,
                    );
                    let s = self.inv[0][0] * ry + self.inv[0][1] * rx;
                    let u = self.inv[1][0] * ry + self.inv[1][1] * rx;
                    let (s0, u0) = (s.floor(), u.floor());
                    let (fs, fu) = ((s - s0) as f32, (u - u0) as f32);
                    let (s0, u0) = (s0 as i64, u0 as i64);
                    let cy = self.origin.0 + s0 * self.a.0 + u0 * self.b.0;
                    let cx = self.origin.1 + s0 * self.a.1 + u0 * self.b.1;
                    let corners = [
                        (cy, cx, (1.0 - fs) * (1.0 - fu)),
                        (cy + self.a.0, cx + self.a.1, fs * (1.0 - fu)),
                        (cy + self.b.0, cx + self.b.1, (1.0 - fs) * fu),
                        (cy + self.a.0 + self.b.0, cx + self.a.1 + self.b.1, fs * fu),
                    ];
                    let inside = |py: i64, px: i64| {
                        py >= 0 && px >= 0 && (py as usize) < h && (px as usize) < w
                    };
                    let value = match mode {
                        Interpolation::Bilinear => {
                            let (mut acc, mut wsum) = (0.0f32, 0.0f32);
                            for &(cy, cx, wt) in &corners {
                                if wt > 0.0 && inside(cy, cx) {
                                    acc += wt * samples[[cy as usize, cx as usize]];
                                    wsum += wt;
                                }
                            }
                            (wsum > 1e-6).then(|| acc / wsum)
                        }
                        Interpolation::Nearest => {
                            let mut best: Option<(f32, f32)> = None;
                            for &(cy, cx, _) in &corners {
                                if inside(cy, cx) {
                                    let d =
                                        ((cy - y as i64).pow(2) + (cx - x as i64).pow(2)) as f32;
                                    if best.is_none_or(|(bd, _)| d < bd) {
                                        best = Some((d, samples[[cy as usize, cx as usize]]));
                                    }
                                }
                            }
                            best.map(|b| b.1)
                        }
                    };
                    row[x] = value.unwrap_or_else(|| {
                        // nearest member in the period window around (y, x), clamped inside the image
                        let y0 = y.saturating_sub(py).min(h.saturating_sub(2 * py));
                        let x0 = x.saturating_sub(px).min(w.saturating_sub(2 * px));
                        let mut best: Option<(i64, f32)> = None;
                        for yy in y0..(y0 + 2 * py).min(h) {
                            for xx in x0..(x0 + 2 * px).min(w) {
                                if self.contains(yy as i64, xx as i64) {
                                    let d = (yy as i64 - y as i64).pow(2)
                                        + (xx as i64 - x as i64).pow(2);
                                    if best.is_none_or(|(bd, _)| d < bd) {
                                        best = Some((d, samples[[yy, xx]]));
                                    }
                                }
                            }
                        }
                        best.map_or(0.0, |b| b.1)
                    });
                }
            });
    }
}
