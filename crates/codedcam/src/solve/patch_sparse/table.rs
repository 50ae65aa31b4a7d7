//! The sensing rows of every patch: the gathered table over the mask's distinct temporal patterns (with its
//! half-precision copy for the filters of later sweeps), or the regrouped dictionary of the direct path, and
//! the cache-line-aligned buffers that hold them.

use super::driver::Problem;
use super::filter::fp16_allowed;
use super::kernels::Isa;
use super::{NeverOpen, PatchSparseParams, BK};
use crate::cpu::Kernel;
use ndarray::{ArrayView2, ArrayView3};
use rayon::prelude::*;
use std::collections::HashMap;

/// Largest number of distinct temporal patterns for which the gathered table is built.
const MAX_TABLE_PATTERNS: usize = 96;
/// Largest gathered table, in bytes.
const MAX_TABLE_BYTES: usize = 1 << 30;

/// The sensing rows of every patch, in blocks of `BK` atoms.
pub(crate) enum Rows {
    /// `table[((b·n + j)·P + pattern)·BK + lane]`.
    Table {
        table: LineBuf<f32>,
        /// The same table in IEEE half precision (AVX-512) or bfloat16 (AVX2), else empty: the filtered
        /// sweeps (the later ones, and with AVX2 the first too) read it to skip the blocks that cannot hold
        /// a better atom, and recompute the others exactly from `table`.
        half: LineBuf<u16>,
        /// Whether the later sweeps may also multiply in half precision (AVX512-FP16 detected and the table's
        /// values small enough that no half-precision sum can overflow).
        fp16: bool,
        /// The table in 8 bits for the later sweeps of the AVX2 filter (built with the bfloat16 one, unless
        /// `CODEDCAM_NO_INT8` is set or a value is out of its range).
        #[cfg(target_arch = "x86_64")]
        q8: Option<super::kernels::int8::Q8Table>,
        patterns: usize,
    },
    /// The dictionary regrouped as `dt[((b·T + t)·n + j)·BK + lane]`; rows are formed per patch.
    Direct { dt: LineBuf<f32> },
}

impl<'a> Problem<'a> {
    /// Collects the mask's temporal patterns and builds the rows for the `kernel` (already checked to run
    /// on this processor).
    pub(crate) fn new(
        mask: ArrayView3<'a, f32>,
        coded: ArrayView2<'a, f32>,
        atoms: ArrayView2<'a, f32>,
        m: usize,
        p: &PatchSparseParams,
        kernel: Kernel,
    ) -> Self {
        let t = mask.dim().0;
        let n = m * m;
        let k = atoms.nrows();
        let nb = k.div_ceil(BK);
        let Patterns {
            patterns,
            mut pattern_of,
            never_open,
            too_many,
        } = Patterns::scan(mask, n, nb);
        let atoms_std = atoms; // rows may be strided; index through the view
        let rows = if !too_many {
            let np = patterns.len();
            let mut table = LineBuf::<f32>::zeroed(nb * n * np * BK);
            table
                .par_chunks_mut(n * np * BK)
                .enumerate()
                .for_each(|(b, blk)| {
                    // The block's atoms regrouped as [t·n + j][lane], so that each row of the table is a
                    // sum of contiguous vectors (per lane in the order of t, as a scalar loop would add).
                    let mut dtb = vec![0f32; t * n * BK];
                    for lane in 0..BK.min(k.saturating_sub(b * BK)) {
                        for (i, &v) in atoms_std.row(b * BK + lane).iter().enumerate() {
                            dtb[i * BK + lane] = v;
                        }
                    }
                    for (pi, pat) in patterns.iter().enumerate() {
                        for j in 0..n {
                            let row = &mut blk[(j * np + pi) * BK..(j * np + pi + 1) * BK];
                            for (ti, &sv) in pat.iter().enumerate() {
                                if sv != 0.0 {
                                    let src = &dtb[(ti * n + j) * BK..(ti * n + j + 1) * BK];
                                    for (d, &x) in row.iter_mut().zip(src) {
                                        *d += sv * x;
                                    }
                                }
                            }
                        }
                    }
                });
            let half = to_half(&table, n, Isa::of(kernel));
            let fp16 = !half.is_empty() && kernel == Kernel::Fp16 && fp16_allowed(&table, n, np);
            #[cfg(target_arch = "x86_64")]
            let q8 = if !half.is_empty() && int8_wanted(Isa::of(kernel)) {
                super::kernels::int8::Q8Table::new(&table, n * np, nb)
            } else {
                None
            };
            Rows::Table {
                table,
                half,
                fp16,
                #[cfg(target_arch = "x86_64")]
                q8,
                patterns: np,
            }
        } else {
            pattern_of = Vec::new();
            let mut dt = LineBuf::<f32>::zeroed(nb * t * n * BK);
            dt.par_chunks_mut(t * n * BK)
                .enumerate()
                .for_each(|(b, blk)| {
                    for lane in 0..BK {
                        let kk = b * BK + lane;
                        if kk >= k {
                            break;
                        }
                        let atom = atoms_std.row(kk);
                        for i in 0..t * n {
                            blk[i * BK + lane] = atom[i];
                        }
                    }
                });
            Rows::Direct { dt }
        };
        Problem {
            mask,
            coded,
            atoms,
            m,
            n,

            nb,
            sparsity: p.rule.max_atoms().unwrap_or(n).min(super::MAX_ATOMS),
            rule: p.rule,
            interval: p.progress_interval,
            isa: Isa::of(kernel),
            rows,
            pattern_of,
            never_open,
        }
    }
}

/// What [`Problem::new`] finds in a mask: its distinct temporal patterns, each pixel's pattern (row-major
/// `(H, W)`), the never-open pixels, and whether there are too many patterns for the gathered table (more
/// than 96, or a table over 1 GiB), in which case the patterns stop being collected.
pub(crate) struct Patterns {
    pub(crate) patterns: Vec<Vec<f32>>,
    pub(crate) pattern_of: Vec<u32>,
    pub(crate) never_open: Option<NeverOpen>,
    pub(crate) too_many: bool,
}

impl Patterns {
    /// Scans `mask` for patches of `n` pixels and `nb` blocks of atoms.
    pub(crate) fn scan(mask: ArrayView3<'_, f32>, n: usize, nb: usize) -> Patterns {
        let (t, h, w) = mask.dim();
        let mut never_open: Option<NeverOpen> = None;
        let mut ids: HashMap<Vec<u32>, u32> = HashMap::new();
        let mut patterns: Vec<Vec<f32>> = Vec::new();
        let mut pattern_of = vec![0u32; h * w];
        let mut too_many = false;
        let mut key = vec![0u32; t];
        for y in 0..h {
            for x in 0..w {
                let mut open = false;
                for ti in 0..t {
                    let v = mask[[ti, y, x]];
                    open |= v != 0.0;
                    // +0.0 for -0.0 so that equal values share a key.
                    key[ti] = (v + 0.0).to_bits();
                }
                if !open {
                    match &mut never_open {
                        Some(no) => no.count += 1,
                        None => {
                            never_open = Some(NeverOpen {
                                count: 1,
                                first: (y, x),
                            })
                        }
                    }
                }
                if too_many {
                    continue;
                }
                let id = match ids.get(&key) {
                    Some(&id) => id,
                    None => {
                        let id = patterns.len() as u32;
                        patterns.push(key.iter().map(|&b| f32::from_bits(b)).collect());
                        ids.insert(key.clone(), id);
                        id
                    }
                };
                pattern_of[y * w + x] = id;
                if patterns.len() > MAX_TABLE_PATTERNS
                    || patterns.len() * n * nb * BK * 4 > MAX_TABLE_BYTES
                {
                    too_many = true;
                }
            }
        }
        Patterns {
            patterns,
            pattern_of,
            never_open,
            too_many,
        }
    }
}

/// Whether the table gets a half-precision copy for `isa` (unless a value is too large for it): not with the
/// portable kernel, nor with `CODEDCAM_NO_HALF` set, nor with the AVX2 filters for patches of more than
/// 1000 pixels (their margins are argued for rows of at most 1000 values, patches up to 31 x 31).
pub(crate) fn half_wanted(n: usize, isa: Isa) -> bool {
    !(isa == Isa::Scalar
        || std::env::var_os("CODEDCAM_NO_HALF").is_some()
        || (isa.bf16_filters() && n > 1000))
}

/// Whether the AVX2 and VNNI filters also get the 8-bit table (unless `CODEDCAM_NO_INT8` is set).
pub(crate) fn int8_wanted(isa: Isa) -> bool {
    cfg!(target_arch = "x86_64")
        && isa.bf16_filters()
        && std::env::var_os("CODEDCAM_NO_INT8").is_none()
}

/// The most bytes [`Problem::new`] allocates for the rows of a `(T, H, W)` mask (`hw = H·W`) with `patterns`
/// distinct temporal patterns (`None` when the direct path is taken), patches of `n` pixels, `nb` blocks of
/// atoms and `isa` on `threads` threads: the table with its half-precision and 8-bit copies (where they may
/// be built), each pixel's pattern and the block being built per thread; or the regrouped dictionary.
pub(crate) fn rows_bytes(
    (t, hw): (usize, usize),
    patterns: Option<usize>,
    n: usize,
    nb: usize,
    isa: Isa,
    threads: usize,
) -> u128 {
    let (t, hw, n, nb) = (t as u128, hw as u128, n as u128, nb as u128);
    let bk = BK as u128;
    // A LineBuf holds one more cache line than its values.
    let line = 64;
    match patterns {
        Some(np) => {
            let np = np as u128;
            let values = nb * n * np * bk;
            let half = if half_wanted(n as usize, isa) {
                2 * values + line
            } else {
                0
            };
            let q8 = if half > 0 && int8_wanted(isa) {
                // The bytes, one scale per row, and each block's row maxima while they are taken.
                values + line + 4 * n * np * (1 + nb)
            } else {
                0
            };
            4 * values + line + half + q8 + 4 * hw + threads as u128 * 4 * t * n * bk
        }
        None => 4 * nb * t * n * bk + line + 4 * hw,
    }
}

/// The table (rows of `n` values per patch) in half precision for the filter of `isa`
/// ([`super::kernels::to_half`]), or empty when no half-precision sweep is used (the portable kernel,
/// `CODEDCAM_NO_HALF` set, a value too large, or with AVX2 patches of more than 1000 pixels).
fn to_half(table: &[f32], n: usize, isa: Isa) -> LineBuf<u16> {
    if !half_wanted(n, isa) {
        return LineBuf::default();
    }
    // Every value must have a finite half-precision image, or the bounds are void; with AVX2 (bfloat16) the
    // first sweep also sums the squares of `n` values in f32, which must stay finite (below 2¹²⁰).
    let limit = if isa.bf16_filters() {
        2f32.powi(60) / (n.max(1) as f32).sqrt()
    } else {
        6.0e4
    };
    let amax = table
        .par_chunks(1 << 16)
        .map(|c| c.iter().fold(0f32, |a, &v| a.max(v.abs())))
        .reduce(|| 0.0, f32::max);
    if !amax.is_finite() || amax > limit {
        return LineBuf::default();
    }
    let mut half = LineBuf::<u16>::zeroed(table.len());
    half.par_chunks_mut(1 << 16)
        .zip(table.par_chunks(1 << 16))
        .for_each(|(h, t)| super::kernels::to_half(isa, t, h));
    half
}

/// A zeroed buffer of values that starts on a cache line (64 bytes), so that no vector load of a table row
/// straddles two lines, and whose memory the kernel is asked to back with transparent huge pages (Linux
/// `madvise(MADV_HUGEPAGE)`, before the pages are touched): the gathered tables are read at random rows a
/// few KiB apart, and with 4 KiB pages nearly every row is a TLB miss. Elsewhere, or when the kernel
/// declines, the memory is ordinary. It reads as a slice.
#[derive(Default)]
pub(crate) struct LineBuf<T> {
    buf: Vec<T>,
    off: usize,
    len: usize,
}

impl<T: Copy + Default> LineBuf<T> {
    /// `len` zeros, aligned to 64 bytes (`size_of::<T>()` must divide 64).
    pub(crate) fn zeroed(len: usize) -> Self {
        const LINE: usize = 64;
        let size = std::mem::size_of::<T>().max(1);
        assert!(
            LINE.is_multiple_of(size),
            "LineBuf values must divide a cache line"
        );
        // Zero values come from the allocator's zeroed pages (untouched until first written), so the advice
        // below still applies to them.
        let buf: Vec<T> = vec![T::default(); len + LINE / size];
        let start = buf.as_ptr() as usize;
        let off = (start.next_multiple_of(LINE) - start) / size;
        #[cfg(target_os = "linux")]
        {
            const HUGE: usize = 2 << 20;
            let bytes = buf.len() * size;
            if bytes >= 2 * HUGE {
                let lo = start.next_multiple_of(HUGE);
                let hi = (start + bytes) / HUGE * HUGE;
                if hi > lo {
                    // SAFETY: [lo, hi) lies inside the vector's allocation; MADV_HUGEPAGE only changes how
                    // the kernel backs the range and never its contents. A failure (e.g. THP disabled) is
                    // harmless.
                    unsafe {
                        libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE);
                    }
                }
            }
        }
        LineBuf { buf, off, len }
    }
}

impl<T> std::ops::Deref for LineBuf<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.buf[self.off..self.off + self.len]
    }
}

impl<T> std::ops::DerefMut for LineBuf<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut self.buf[self.off..self.off + self.len]
    }
}
