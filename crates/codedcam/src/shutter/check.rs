use super::DEFAULT_PATCH;
use crate::video::fmt_shape;
use ndarray::{Array2, ArrayView3};
use serde::Serialize;

/// The outcome of one hardware constraint.
///
/// ```
/// use codedcam::shutter::check;
/// let mask = ndarray::Array3::<u8>::ones((4, 3, 3));
/// let r = check(mask.view(), None, Some(3));
/// assert!(r.single_bump.holds && r.single_bump.violations == 0);
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ConstraintCheck {
    /// Whether the constraint holds everywhere.
    pub holds: bool,
    /// How many pixels (or windows, for coverage) violate it.
    pub violations: usize,
    /// How many pixels (or windows) were checked.
    pub checked: usize,
    /// Where the first violation is: `[t, y, x]` for values, `[y, x]` for pixels and windows (top-left corner),
    /// in row-major scan order.
    pub first: Option<Vec<usize>>,
    /// A human-readable account of the first violation, or of what holds.
    pub detail: String,
}

impl ConstraintCheck {
    fn new(
        violations: usize,
        checked: usize,
        first: Option<(Vec<usize>, String)>,
        ok: String,
    ) -> Self {
        let (first, detail) = match first {
            Some((f, d)) => (Some(f), d),
            None => (None, ok),
        };
        ConstraintCheck {
            holds: violations == 0,
            violations,
            checked,
            first,
            detail,
        }
    }
}

/// What the hardware-constraint checker found for a mask (see [`check`]).
///
/// ```
/// use codedcam::shutter::{check, PixelBump, Shutter};
/// let m = PixelBump { frames: 9, bump: 2, patch: 7 }.generate(9, 9, 0).unwrap();
/// let r = check(m.view(), None, None);
/// assert_eq!(r.bump_length, Some(2));
/// assert!(r.all_hold());
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ConstraintReport {
    /// The mask's shape `[T, H, W]`.
    pub shape: [usize; 3],
    /// Values are exactly 0 or 1.
    pub binary: ConstraintCheck,
    /// Every pixel opens for exactly one continuous bump (never-open pixels and several bumps violate it).
    pub single_bump: ConstraintCheck,
    /// All bumps have the same length (the requested `bump`, or else the most common length).
    pub uniform_bump_length: ConstraintCheck,
    /// The bump length the uniformity check used.
    pub bump_length: Option<usize>,
    /// Every `patch × patch` window has every sub-frame open in at least one of its pixels.
    pub coverage: ConstraintCheck,
    /// The window size the coverage check used.
    pub patch: usize,
}

impl ConstraintReport {
    /// True when every constraint holds.
    ///
    /// ```
    /// let r = codedcam::shutter::check(ndarray::Array3::<u8>::zeros((2, 3, 3)).view(), None, Some(3));
    /// assert!(!r.all_hold());
    /// ```
    pub fn all_hold(&self) -> bool {
        self.binary.holds
            && self.single_bump.holds
            && self.uniform_bump_length.holds
            && self.coverage.holds
    }
}

/// Checks a binary mask against the real sensor's constraints: binary values, a single bump per pixel, one bump
/// length for all pixels (`bump`, or the most common length when `None`), and coverage of all `T` sub-frames
/// by every `patch × patch` window (`patch` defaults to 7). A value counts as open when it is non-zero.
///
/// ```
/// use codedcam::shutter::check;
/// let mut m = ndarray::Array3::<u8>::zeros((4, 4, 4));
/// m.slice_mut(ndarray::s![0..2, .., ..]).fill(1);
/// m[[3, 1, 1]] = 1; // a second bump at pixel (1, 1)
/// let r = check(m.view(), Some(2), Some(4));
/// assert_eq!(r.single_bump.violations, 1);
/// assert_eq!(r.single_bump.first, Some(vec![1, 1]));
/// assert!(!r.coverage.holds); // sub-frame 2 is never open
/// ```
pub fn check(
    mask: ArrayView3<'_, u8>,
    bump: Option<usize>,
    patch: Option<usize>,
) -> ConstraintReport {
    check_impl(
        mask.dim(),
        |t, y, x| mask[[t, y, x]],
        |v| v <= 1,
        |v| v != 0,
        |v| v.to_string(),
        bump,
        patch,
    )
}

/// [`check`] for a real-valued (measured or loaded) mask: binary means exactly 0.0 or 1.0; open means `> 0.5`.
///
/// ```
/// let m = ndarray::Array3::<f32>::from_elem((2, 3, 3), 0.7);
/// let r = codedcam::shutter::check_f32(m.view(), None, Some(3));
/// assert!(!r.binary.holds);
/// assert!(r.single_bump.holds);
/// ```
pub fn check_f32(
    mask: ArrayView3<'_, f32>,
    bump: Option<usize>,
    patch: Option<usize>,
) -> ConstraintReport {
    check_impl(
        mask.dim(),
        |t, y, x| mask[[t, y, x]],
        |v| v == 0.0 || v == 1.0,
        |v| v > 0.5,
        |v| v.to_string(),
        bump,
        patch,
    )
}

fn check_impl<V: Copy>(
    (t_count, h, w): (usize, usize, usize),
    at: impl Fn(usize, usize, usize) -> V,
    is_binary: impl Fn(V) -> bool,
    is_open: impl Fn(V) -> bool,
    show: impl Fn(V) -> String,
    bump: Option<usize>,
    patch: Option<usize>,
) -> ConstraintReport {
    let shape = [t_count, h, w];
    // Binary values.
    let mut bad = 0;
    let mut first = None;
    for t in 0..t_count {
        for y in 0..h {
            for x in 0..w {
                let v = at(t, y, x);
                if !is_binary(v) {
                    bad += 1;
                    if first.is_none() {
                        first = Some((
                            vec![t, y, x],
                            format!("value {} at (t, y, x) = ({t}, {y}, {x})", show(v)),
                        ));
                    }
                }
            }
        }
    }
    let binary = ConstraintCheck::new(bad, t_count * h * w, first, "all values are 0 or 1".into());

    // Bumps per pixel and their lengths.
    let mut lengths = Array2::<usize>::zeros((h, w));
    let mut bad = 0;
    let mut first = None;
    let mut histogram = vec![0usize; t_count + 1];
    for y in 0..h {
        for x in 0..w {
            let mut runs = 0;
            let mut len = 0;
            let mut prev = false;
            for t in 0..t_count {
                let open = is_open(at(t, y, x));
                if open {
                    len += 1;
                    if !prev {
                        runs += 1;
                    }
                }
                prev = open;
            }
            lengths[[y, x]] = if runs == 1 { len } else { 0 };
            if runs == 1 {
                histogram[len] += 1;
            } else {
                bad += 1;
                if first.is_none() {
                    let what = if runs == 0 {
                        "is never open".to_string()
                    } else {
                        format!("opens {runs} times")
                    };
                    first = Some((vec![y, x], format!("pixel (y, x) = ({y}, {x}) {what}")));
                }
            }
        }
    }
    let single_bump =
        ConstraintCheck::new(bad, h * w, first, "every pixel opens exactly once".into());

    let common = bump.or_else(|| {
        (1..=t_count)
            .max_by_key(|&l| (histogram[l], std::cmp::Reverse(l)))
            .filter(|&l| histogram[l] > 0)
    });
    let mut bad = 0;
    let mut first = None;
    for ((y, x), &len) in lengths.indexed_iter() {
        if len != 0 && Some(len) != common {
            bad += 1;
            if first.is_none() {
                first = Some((
                    vec![y, x],
                    format!(
                        "pixel (y, x) = ({y}, {x}) has a bump of {len} sub-frames, expected {}",
                        common.map_or("-".to_string(), |c| c.to_string())
                    ),
                ));
            }
        }
    }
    let uniform_bump_length = ConstraintCheck::new(
        bad,
        h * w - single_bump.violations,
        first,
        match common {
            Some(c) => format!("every bump is {c} sub-frames long"),
            None => "no single-bump pixels".into(),
        },
    );

    // Coverage of every window, by summed-area tables of each sub-frame's open pixels.
    let m = patch.unwrap_or(DEFAULT_PATCH);
    let coverage = if m == 0 || m > h || m > w {
        ConstraintCheck {
            holds: false,
            violations: 0,
            checked: 0,
            first: None,
            detail: format!(
                "the mask ({}) has no {m} x {m} window to check",
                fmt_shape(&shape)
            ),
        }
    } else {
        let (wy, wx) = (h - m + 1, w - m + 1);
        let mut missing = Array2::<u32>::zeros((wy, wx));
        let mut first_missing = Array2::<u32>::from_elem((wy, wx), u32::MAX);
        let mut sat = Array2::<u32>::zeros((h + 1, w + 1));
        for t in 0..t_count {
            for y in 0..h {
                let mut row = 0u32;
                for x in 0..w {
                    row += u32::from(is_open(at(t, y, x)));
                    sat[[y + 1, x + 1]] = sat[[y, x + 1]] + row;
                }
            }
            for y0 in 0..wy {
                for x0 in 0..wx {
                    let s = sat[[y0 + m, x0 + m]] + sat[[y0, x0]]
                        - sat[[y0, x0 + m]]
                        - sat[[y0 + m, x0]];
                    if s == 0 {
                        missing[[y0, x0]] += 1;
                        if first_missing[[y0, x0]] == u32::MAX {
                            first_missing[[y0, x0]] = t as u32;
                        }
                    }
                }
            }
        }
        let bad = missing.iter().filter(|&&c| c > 0).count();
        let first = missing
            .indexed_iter()
            .find(|&(_, &c)| c > 0)
            .map(|((y0, x0), &c)| {
                (
                    vec![y0, x0],
                    format!(
                        "the {m}x{m} window at (y, x) = ({y0}, {x0}) misses {c} of {t_count} sub-frames (first: sub-frame {})",
                        first_missing[[y0, x0]]
                    ),
                )
            });
        ConstraintCheck::new(
            bad,
            wy * wx,
            first,
            format!("every {m}x{m} window covers all {t_count} sub-frames"),
        )
    };

    ConstraintReport {
        shape,
        binary,
        single_bump,
        uniform_bump_length,
        bump_length: common,
        coverage,
        patch: m,
    }
}
