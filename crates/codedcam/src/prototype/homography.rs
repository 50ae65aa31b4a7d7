//! Plane-to-plane homographies: estimation (normalised DLT + Levenberg–Marquardt) and image warping.
//!
//! **Coordinates.** A point is `[x, y]` in pixels, `x` along columns and `y` along rows; the centre of pixel
//! `(row, col)` is at `[col, row]` and the pixel covers `[col − ½, col + ½] × [row − ½, row + ½]`. A
//! [`Homography`] maps points of a *source* plane (the modulator) to a *destination* plane (the sensor).
//!
//! ```
//! use codedcam::prototype::{fit_homography, Homography};
//! let h = Homography::similarity(0.9, 2.0, [4.0, -1.0]);
//! let src = [[0.0, 0.0], [50.0, 0.0], [0.0, 50.0], [50.0, 50.0], [25.0, 10.0]];
//! let dst: Vec<[f64; 2]> = src.iter().map(|&p| h.map(p)).collect();
//! assert!(fit_homography(&src, &dst).unwrap().homography.rms_distance(&h, 50, 50, 5) < 1e-9);
//! ```

use crate::{Error, Result};
use ndarray::{Array2, ArrayView2};
use rayon::prelude::*;

/// A 3 × 3 projective map `[x', y', w']ᵀ = H [x, y, 1]ᵀ`, the point being `[x'/w', y'/w']`.
///
/// ```
/// use codedcam::prototype::Homography;
/// let h = Homography::from_matrix([[2.0, 0.0, 1.0], [0.0, 2.0, -1.0], [0.0, 0.0, 1.0]]).unwrap();
/// assert_eq!(h.map([1.0, 1.0]), [3.0, 1.0]);
/// let back = h.inverse().unwrap().map([3.0, 1.0]);
/// assert!((back[0] - 1.0).abs() < 1e-12 && (back[1] - 1.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Homography {
    m: [[f64; 3]; 3],
}

impl Homography {
    /// The identity map.
    ///
    /// ```
    /// assert_eq!(codedcam::prototype::Homography::identity().map([4.0, 5.0]), [4.0, 5.0]);
    /// ```
    pub fn identity() -> Self {
        Homography {
            m: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        }
    }

    /// A homography from its matrix (any non-zero scale); the matrix must be finite and invertible.
    ///
    /// ```
    /// use codedcam::prototype::Homography;
    /// assert!(Homography::from_matrix([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).is_ok());
    /// assert!(Homography::from_matrix([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).is_err());
    /// ```
    pub fn from_matrix(m: [[f64; 3]; 3]) -> Result<Self> {
        if m.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::param(
                "homography",
                "the matrix holds a non-finite entry",
            ));
        }
        let scale = m.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
        if scale == 0.0 || det3(&m).abs() <= 1e-12 * scale.powi(3) {
            return Err(Error::param(
                "homography",
                "the matrix is singular (it would collapse the plane onto a line)",
            ));
        }
        Ok(Homography { m })
    }

    /// A similarity: scale `s`, rotation `angle_deg` (counter-clockwise in the `x, y` frame), then translation.
    ///
    /// ```
    /// let h = codedcam::prototype::Homography::similarity(2.0, 90.0, [1.0, 0.0]);
    /// let p = h.map([1.0, 0.0]);
    /// assert!((p[0] - 1.0).abs() < 1e-12 && (p[1] - 2.0).abs() < 1e-12);
    /// ```
    pub fn similarity(scale: f64, angle_deg: f64, translation: [f64; 2]) -> Self {
        let (s, c) = angle_deg.to_radians().sin_cos();
        Homography {
            m: [
                [scale * c, -scale * s, translation[0]],
                [scale * s, scale * c, translation[1]],
                [0.0, 0.0, 1.0],
            ],
        }
    }

    /// The matrix, normalised so that `m[2][2] = 1` when that entry is not zero.
    ///
    /// ```
    /// let h = codedcam::prototype::Homography::from_matrix([[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]]).unwrap();
    /// assert_eq!(h.matrix()[0][0], 1.0);
    /// ```
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        let s = self.m[2][2];
        if s == 0.0 {
            return self.m;
        }
        let mut out = self.m;
        out.iter_mut().flatten().for_each(|v| *v /= s);
        out
    }

    /// Maps a point; a point sent to infinity comes back as infinite coordinates.
    ///
    /// ```
    /// let h = codedcam::prototype::Homography::similarity(1.0, 0.0, [0.5, -0.5]);
    /// assert_eq!(h.map([0.0, 0.0]), [0.5, -0.5]);
    /// ```
    pub fn map(&self, p: [f64; 2]) -> [f64; 2] {
        let m = &self.m;
        let x = m[0][0] * p[0] + m[0][1] * p[1] + m[0][2];
        let y = m[1][0] * p[0] + m[1][1] * p[1] + m[1][2];
        let w = m[2][0] * p[0] + m[2][1] * p[1] + m[2][2];
        [x / w, y / w]
    }

    /// The inverse map.
    ///
    /// ```
    /// let h = codedcam::prototype::Homography::similarity(0.9, 3.0, [2.0, 1.0]);
    /// let p = h.inverse().unwrap().map(h.map([7.0, 11.0]));
    /// assert!((p[0] - 7.0).abs() < 1e-9 && (p[1] - 11.0).abs() < 1e-9);
    /// ```
    pub fn inverse(&self) -> Result<Self> {
        let m = &self.m;
        let d = det3(m);
        if d == 0.0 || !d.is_finite() {
            return Err(Error::param("homography", "the matrix is singular"));
        }
        let mut inv = [[0.0; 3]; 3];
        for (i, row) in inv.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                // Cofactor of m[j][i].
                let (a0, a1) = ((j + 1) % 3, (j + 2) % 3);
                let (b0, b1) = ((i + 1) % 3, (i + 2) % 3);
                *v = (m[a0][b0] * m[a1][b1] - m[a0][b1] * m[a1][b0]) / d;
            }
        }
        Ok(Homography { m: inv })
    }

    /// The composition `self ∘ first` (apply `first`, then `self`).
    ///
    /// ```
    /// use codedcam::prototype::Homography;
    /// let a = Homography::similarity(2.0, 0.0, [0.0, 0.0]);
    /// let b = Homography::similarity(1.0, 0.0, [1.0, 1.0]);
    /// assert_eq!(b.compose(&a).map([1.0, 1.0]), [3.0, 3.0]);
    /// ```
    pub fn compose(&self, first: &Homography) -> Homography {
        Homography {
            m: mul3(&self.m, &first.m),
        }
    }

    /// Root-mean-square distance, in destination pixels, between the maps `self` and `other` over the
    /// pixel centres of a `height × width` source grid sampled every `step` pixels: how far apart two
    /// estimates of the same geometry put the same points.
    ///
    /// ```
    /// use codedcam::prototype::Homography;
    /// let a = Homography::similarity(1.0, 0.0, [0.0, 0.0]);
    /// let b = Homography::similarity(1.0, 0.0, [0.3, 0.4]);
    /// assert!((a.rms_distance(&b, 10, 10, 1) - 0.5).abs() < 1e-12);
    /// ```
    pub fn rms_distance(
        &self,
        other: &Homography,
        height: usize,
        width: usize,
        step: usize,
    ) -> f64 {
        let step = step.max(1);
        let (mut acc, mut n) = (0.0, 0usize);
        for y in (0..height).step_by(step) {
            for x in (0..width).step_by(step) {
                let p = [x as f64, y as f64];
                let (a, b) = (self.map(p), other.map(p));
                acc += (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
                n += 1;
            }
        }
        if n == 0 {
            0.0
        } else {
            (acc / n as f64).sqrt()
        }
    }
}

/// A fitted homography with its reprojection residuals, in destination pixels.
///
/// ```
/// use codedcam::prototype::{fit_homography, Homography};
/// let truth = Homography::similarity(1.1, 5.0, [3.0, -2.0]);
/// let src: Vec<[f64; 2]> = (0..9).map(|i| [(i % 3) as f64 * 10.0, (i / 3) as f64 * 10.0]).collect();
/// let dst: Vec<[f64; 2]> = src.iter().map(|&p| truth.map(p)).collect();
/// let fit = fit_homography(&src, &dst).unwrap();
/// assert!(fit.rms_px < 1e-9);
/// assert_eq!(fit.points, 9);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HomographyFit {
    /// The source-to-destination map.
    pub homography: Homography,
    /// Root-mean-square reprojection error `|H(src) − dst|`, destination pixels.
    pub rms_px: f64,
    /// Largest reprojection error, destination pixels.
    pub max_px: f64,
    /// Number of point pairs used.
    pub points: usize,
    /// Levenberg–Marquardt iterations taken by the refinement.
    pub iterations: usize,
}

/// Fits the homography mapping `src[i]` to `dst[i]`: the direct linear transform on Hartley-normalised
/// points (zero mean, mean distance √2), then Levenberg–Marquardt refinement of the reprojection error in the
/// destination plane. Needs at least 4 pairs, not all on one line.
///
/// ```
/// use codedcam::prototype::fit_homography;
/// let src = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]];
/// let dst = [[0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [2.0, 2.0]];
/// let fit = fit_homography(&src, &dst).unwrap();
/// let p = fit.homography.map([0.5, 0.5]);
/// assert!((p[0] - 1.0).abs() < 1e-9 && (p[1] - 1.0).abs() < 1e-9);
/// assert!(fit_homography(&src[..3], &dst[..3]).is_err());
/// ```
pub fn fit_homography(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Result<HomographyFit> {
    if src.len() != dst.len() {
        return Err(Error::shape(
            "homography point pairs",
            format!("{} destination points", src.len()),
            &[dst.len()],
        ));
    }
    let n = src.len();
    if n < 4 {
        return Err(Error::param(
            "grid",
            format!("a homography needs at least 4 point pairs, got {n}"),
        ));
    }
    if src.iter().chain(dst).flatten().any(|v| !v.is_finite()) {
        return Err(Error::param("grid", "a point has a non-finite coordinate"));
    }
    let t_src = hartley(src)?;
    let t_dst = hartley(dst)?;
    let ns: Vec<[f64; 2]> = src.iter().map(|&p| apply_affine(&t_src, p)).collect();
    let nd: Vec<[f64; 2]> = dst.iter().map(|&p| apply_affine(&t_dst, p)).collect();

    // DLT: the smallest eigenvector of AᵀA.
    let mut ata = [[0.0f64; 9]; 9];
    for (p, q) in ns.iter().zip(&nd) {
        let (x, y, u, v) = (p[0], p[1], q[0], q[1]);
        let r1 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let r2 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for r in [r1, r2] {
            for i in 0..9 {
                for j in 0..9 {
                    ata[i][j] += r[i] * r[j];
                }
            }
        }
    }
    let (vals, vecs) = jacobi_eigen9(ata);
    let mut order: Vec<usize> = (0..9).collect();
    order.sort_by(|&a, &b| vals[a].total_cmp(&vals[b]));
    // Degenerate (collinear) configurations leave two or more near-zero eigenvalues.
    if vals[order[1]] <= 1e-10 * vals[order[8]].max(1e-300) {
        return Err(Error::Infeasible(
            "the points are (nearly) collinear or repeated; a homography needs points spread over the plane"
                .into(),
        ));
    }
    let h = (0..9).map(|i| vecs[i][order[0]]).collect::<Vec<_>>();
    let mut hn = [[h[0], h[1], h[2]], [h[3], h[4], h[5]], [h[6], h[7], h[8]]];
    if hn[2][2].abs() < 1e-12 {
        return Err(Error::Infeasible(
            "the fitted homography sends the centre of the points to infinity".into(),
        ));
    }
    let s = hn[2][2];
    hn.iter_mut().flatten().for_each(|v| *v /= s);

    // Levenberg–Marquardt in normalised coordinates (a similarity of the pixel frame, so the cost is the
    // pixel reprojection error up to a constant factor).
    let iterations = refine_lm(&mut hn, &ns, &nd);

    let t_dst_inv = affine_inverse(&t_dst);
    let m = mul3(&mul3(&t_dst_inv, &hn), &t_src);
    let homography = Homography::from_matrix(m)?;
    let (mut acc, mut max) = (0.0f64, 0.0f64);
    for (p, q) in src.iter().zip(dst) {
        let r = homography.map(*p);
        let e = ((r[0] - q[0]).powi(2) + (r[1] - q[1]).powi(2)).sqrt();
        acc += e * e;
        max = max.max(e);
    }
    Ok(HomographyFit {
        homography: Homography {
            m: homography.matrix(),
        },
        rms_px: (acc / n as f64).sqrt(),
        max_px: max,
        points: n,
        iterations,
    })
}

fn refine_lm(h: &mut [[f64; 3]; 3], src: &[[f64; 2]], dst: &[[f64; 2]]) -> usize {
    let cost = |h: &[[f64; 3]; 3]| -> f64 {
        src.iter()
            .zip(dst)
            .map(|(p, q)| {
                let r = Homography { m: *h }.map(*p);
                (r[0] - q[0]).powi(2) + (r[1] - q[1]).powi(2)
            })
            .sum()
    };
    let mut lambda = 1e-3;
    let mut c = cost(h);
    let mut it = 0;
    while it < 100 {
        it += 1;
        let mut jtj = [[0.0f64; 8]; 8];
        let mut jtr = [0.0f64; 8];
        for (p, q) in src.iter().zip(dst) {
            let (x, y) = (p[0], p[1]);
            let w = h[2][0] * x + h[2][1] * y + 1.0;
            let u = (h[0][0] * x + h[0][1] * y + h[0][2]) / w;
            let v = (h[1][0] * x + h[1][1] * y + h[1][2]) / w;
            let ju = [x / w, y / w, 1.0 / w, 0.0, 0.0, 0.0, -u * x / w, -u * y / w];
            let jv = [0.0, 0.0, 0.0, x / w, y / w, 1.0 / w, -v * x / w, -v * y / w];
            let (ru, rv) = (u - q[0], v - q[1]);
            for i in 0..8 {
                jtr[i] += ju[i] * ru + jv[i] * rv;
                for j in 0..8 {
                    jtj[i][j] += ju[i] * ju[j] + jv[i] * jv[j];
                }
            }
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj;
            for (i, row) in a.iter_mut().enumerate() {
                row[i] += lambda * (jtj[i][i] + 1e-12);
            }
            let mut b = jtr.map(|v| -v);
            if !solve8(&mut a, &mut b) {
                lambda *= 10.0;
                continue;
            }
            let mut cand = *h;
            for k in 0..8 {
                cand[k / 3][k % 3] += b[k];
            }
            let cc = cost(&cand);
            if cc.is_finite() && cc < c {
                let rel = (c - cc) / c.max(1e-300);
                *h = cand;
                c = cc;
                lambda = (lambda * 0.1).max(1e-12);
                improved = true;
                if rel < 1e-14 {
                    return it;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved || c < 1e-28 {
            break;
        }
    }
    it
}

/// Gaussian elimination with partial pivoting; false when singular.
#[allow(clippy::needless_range_loop)] // index arithmetic reads as the textbook algorithm
fn solve8(a: &mut [[f64; 8]; 8], b: &mut [f64; 8]) -> bool {
    for col in 0..8 {
        let piv = (col..8)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap_or(col);
        if a[piv][col].abs() < 1e-300 {
            return false;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for r in col + 1..8 {
            let f = a[r][col] / a[col][col];
            if f != 0.0 {
                for c in col..8 {
                    a[r][c] -= f * a[col][c];
                }
                b[r] -= f * b[col];
            }
        }
    }
    for col in (0..8).rev() {
        let mut s = b[col];
        for c in col + 1..8 {
            s -= a[col][c] * b[c];
        }
        b[col] = s / a[col][col];
    }
    b.iter().all(|v| v.is_finite())
}

/// Cyclic Jacobi eigen-decomposition of a symmetric 9 × 9 matrix: (eigenvalues, eigenvectors as columns).
#[allow(clippy::needless_range_loop)] // index arithmetic reads as the textbook algorithm
fn jacobi_eigen9(mut a: [[f64; 9]; 9]) -> ([f64; 9], [[f64; 9]; 9]) {
    let mut v = [[0.0f64; 9]; 9];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..100 {
        let off: f64 = (0..9)
            .flat_map(|i| (0..9).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let diag: f64 = (0..9).map(|i| a[i][i] * a[i][i]).sum();
        if off <= 1e-30 * diag.max(1e-300) {
            break;
        }
        for p in 0..9 {
            for q in p + 1..9 {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..9 {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..9 {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let vals = std::array::from_fn(|i| a[i][i]);
    (vals, v)
}

fn hartley(pts: &[[f64; 2]]) -> Result<[[f64; 3]; 3]> {
    let n = pts.len() as f64;
    let cx = pts.iter().map(|p| p[0]).sum::<f64>() / n;
    let cy = pts.iter().map(|p| p[1]).sum::<f64>() / n;
    let md = pts
        .iter()
        .map(|p| ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    if md <= 1e-12 {
        return Err(Error::Infeasible(
            "all points coincide; a homography needs points spread over the plane".into(),
        ));
    }
    let s = std::f64::consts::SQRT_2 / md;
    Ok([[s, 0.0, -s * cx], [0.0, s, -s * cy], [0.0, 0.0, 1.0]])
}

fn apply_affine(t: &[[f64; 3]; 3], p: [f64; 2]) -> [f64; 2] {
    [
        t[0][0] * p[0] + t[0][1] * p[1] + t[0][2],
        t[1][0] * p[0] + t[1][1] * p[1] + t[1][2],
    ]
}

fn affine_inverse(t: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    // t = [[s, 0, a], [0, s, b], [0, 0, 1]]
    let s = t[0][0];
    [
        [1.0 / s, 0.0, -t[0][2] / s],
        [0.0, 1.0 / s, -t[1][2] / s],
        [0.0, 0.0, 1.0],
    ]
}

fn mul3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

fn det3(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

/// Renders a source image into the destination plane by **area coverage**: each destination pixel is the
/// mean of the source values found at `samples × samples` points spread evenly over its footprint (each
/// point mapped back by the inverse homography and read from the source pixel that covers it). Destination
/// pixels whose sample points fall outside the source read `fill` there. This is how a sensor pixel sees the
/// modulator pixels in front of it (before the optics' blur).
///
/// ```
/// use codedcam::prototype::{warp_area, Homography};
/// let src = ndarray::Array2::<f32>::ones((8, 8));
/// // Shift by half a pixel: the first column sees half the source.
/// let h = Homography::similarity(1.0, 0.0, [0.5, 0.0]);
/// let out = warp_area(src.view(), &h, (8, 8), 4, 0.0).unwrap();
/// assert_eq!(out[[3, 0]], 0.5);
/// assert_eq!(out[[3, 4]], 1.0);
/// ```
pub fn warp_area(
    src: ArrayView2<'_, f32>,
    h: &Homography,
    out_dim: (usize, usize),
    samples: usize,
    fill: f32,
) -> Result<Array2<f32>> {
    if samples == 0 {
        return Err(Error::param("samples", "must be at least 1"));
    }
    check_warp_dims(src.dim(), out_dim)?;
    let inv = h.inverse()?;
    let (sh, sw) = src.dim();
    let mut out = Array2::<f32>::zeros(out_dim);
    let offs: Vec<f64> = (0..samples)
        .map(|k| (k as f64 + 0.5) / samples as f64 - 0.5)
        .collect();
    let norm = 1.0 / (samples * samples) as f64;
    out.outer_iter_mut()
        .into_par_iter()
        .enumerate()
        .for_each(|(y, mut row)| {
            for (x, o) in row.iter_mut().enumerate() {
                let mut acc = 0.0f64;
                for &dy in &offs {
                    for &dx in &offs {
                        let p = inv.map([x as f64 + dx, y as f64 + dy]);
                        let (c, r) = ((p[0] + 0.5).floor(), (p[1] + 0.5).floor());
                        acc += if c >= 0.0 && r >= 0.0 && (c as usize) < sw && (r as usize) < sh {
                            src[[r as usize, c as usize]] as f64
                        } else {
                            fill as f64
                        };
                    }
                }
                *o = (acc * norm) as f32;
            }
        });
    Ok(out)
}

/// Resamples a source image into the destination plane by bilinear interpolation at the inverse-mapped
/// destination pixel centres; points outside the source read `fill`.
///
/// ```
/// use codedcam::prototype::{warp_bilinear, Homography};
/// let src = ndarray::arr2(&[[0.0f32, 1.0], [0.0, 1.0]]);
/// let h = Homography::similarity(1.0, 0.0, [0.5, 0.0]);
/// let out = warp_bilinear(src.view(), &h, (2, 2), 0.0).unwrap();
/// assert!((out[[0, 1]] - 0.5).abs() < 1e-6);
/// ```
pub fn warp_bilinear(
    src: ArrayView2<'_, f32>,
    h: &Homography,
    out_dim: (usize, usize),
    fill: f32,
) -> Result<Array2<f32>> {
    check_warp_dims(src.dim(), out_dim)?;
    let inv = h.inverse()?;
    let (sh, sw) = src.dim();
    let mut out = Array2::<f32>::zeros(out_dim);
    out.outer_iter_mut()
        .into_par_iter()
        .enumerate()
        .for_each(|(y, mut row)| {
            for (x, o) in row.iter_mut().enumerate() {
                let p = inv.map([x as f64, y as f64]);
                *o = bilinear(&src, sh, sw, p[0], p[1]).unwrap_or(fill);
            }
        });
    Ok(out)
}

fn check_warp_dims(src: (usize, usize), out: (usize, usize)) -> Result<()> {
    if src.0 == 0 || src.1 == 0 {
        return Err(Error::shape(
            "warp source",
            "a non-empty image",
            &[src.0, src.1],
        ));
    }
    if out.0.saturating_mul(out.1) > 1 << 31 {
        return Err(Error::param(
            "size",
            "the warped image would exceed 2^31 pixels",
        ));
    }
    Ok(())
}

fn bilinear(src: &ArrayView2<'_, f32>, sh: usize, sw: usize, x: f64, y: f64) -> Option<f32> {
    if !(x >= 0.0 && y >= 0.0 && x <= (sw - 1) as f64 && y <= (sh - 1) as f64) {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(sw - 1), (y0 + 1).min(sh - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let v = (1.0 - fy) * ((1.0 - fx) * src[[y0, x0]] as f64 + fx * src[[y0, x1]] as f64)
        + fy * ((1.0 - fx) * src[[y1, x0]] as f64 + fx * src[[y1, x1]] as f64);
    Some(v as f32)
}
