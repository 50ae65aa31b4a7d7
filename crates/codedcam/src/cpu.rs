//! What the processor can do, detected once for the whole library, and which kernel the heavy loops run.
//!
//! Every SIMD path in the library asks [`Features::get`] (one run-time detection, cached) rather than calling
//! `is_x86_feature_detected!` itself. The reconstruction's correlation kernel is chosen by [`Kernel`]: by
//! default the fastest one the processor supports; the environment variable `CODEDCAM_KERNEL`
//! (`portable`, `avx2`, `avx512`, `vnni` or `fp16`) forces one, so that every path can be run, and compared, on
//! the machine at hand ([`Kernel::select`]).

use crate::{Error, Result};
use std::sync::OnceLock;

/// The instruction-set extensions the SIMD kernels use, detected at run time.
///
/// ```
/// let f = codedcam::cpu::Features::get();
/// // AVX-512 kernels need AVX2 and FMA too (every AVX-512 processor has them).
/// assert!(!f.avx512f || f.avx2_fma);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Features {
    /// AVX2 and FMA (256-bit integer and fused multiply-add instructions).
    pub avx2_fma: bool,
    /// F16C: conversions between IEEE half precision and f32 (every x86-64 processor since 2013).
    pub f16c: bool,
    /// AVX-512 Foundation (with AVX2 and FMA).
    pub avx512f: bool,
    /// AVX512-VNNI and AVX512-BW: 8-bit integer dot products (`vpdpbusd`; Intel Ice Lake and later, AMD
    /// Zen 4 and later).
    pub avx512vnni: bool,
    /// AVX512-FP16 and AVX512-BW: half-precision arithmetic (Intel Sapphire Rapids and later).
    pub avx512fp16: bool,
}

impl Features {
    /// The features of this processor (detected on the first call, then cached).
    ///
    /// ```
    /// let f = codedcam::cpu::Features::get();
    /// assert_eq!(f, codedcam::cpu::Features::get());
    /// ```
    pub fn get() -> &'static Features {
        static FEATURES: OnceLock<Features> = OnceLock::new();
        FEATURES.get_or_init(Features::detect)
    }

    fn detect() -> Features {
        #[cfg(target_arch = "x86_64")]
        {
            let avx2_fma = is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma");
            let avx512f = avx2_fma && is_x86_feature_detected!("avx512f");
            Features {
                avx2_fma,
                f16c: is_x86_feature_detected!("f16c"),
                avx512f,
                avx512vnni: avx512f
                    && is_x86_feature_detected!("avx512vnni")
                    && is_x86_feature_detected!("avx512bw"),
                avx512fp16: avx512f
                    && is_x86_feature_detected!("avx512fp16")
                    && is_x86_feature_detected!("avx512bw"),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            Features::default()
        }
    }

    /// The flags of [`Features`] that are set, by their usual names (e.g. `"avx2 fma f16c"`).
    ///
    /// ```
    /// let s = codedcam::cpu::Features::default().names();
    /// assert_eq!(s, "");
    /// ```
    pub fn names(&self) -> String {
        let mut v = Vec::new();
        if self.avx2_fma {
            v.push("avx2 fma");
        }
        if self.f16c {
            v.push("f16c");
        }
        if self.avx512f {
            v.push("avx512f");
        }
        if self.avx512vnni {
            v.push("avx512vnni avx512bw");
        }
        if self.avx512fp16 {
            v.push("avx512fp16 avx512bw");
        }
        v.join(" ")
    }
}

/// The variable that forces a [`Kernel`].
///
/// ```
/// assert_eq!(codedcam::cpu::KERNEL_VAR, "CODEDCAM_KERNEL");
/// ```
pub const KERNEL_VAR: &str = "CODEDCAM_KERNEL";

/// A correlation kernel of the patch-sparse reconstruction. Every kernel selects the same atoms: the SIMD
/// kernels (fused multiply-adds, AVX2 or AVX-512 exact sweeps) and their filters give bitwise the same
/// video, the portable one (separate multiply and add) the same to rounding.
///
/// ```
/// use codedcam::cpu::Kernel;
/// assert_eq!("avx2".parse::<Kernel>().unwrap(), Kernel::Avx2);
/// assert!(Kernel::Portable.is_supported());
/// assert!(Kernel::best().is_supported());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kernel {
    /// Stable Rust loops the compiler vectorises for the baseline target (no run-time features).
    Portable,
    /// AVX2 + FMA (256-bit), with the bfloat16 filter on later sweeps.
    Avx2,
    /// AVX-512F, with the half-precision table read through f32 multiply-adds on later sweeps.
    Avx512,
    /// AVX-512 with AVX512-VNNI: the AVX2 kernel's filters (bfloat16 first sweep, 8-bit later sweeps), the
    /// 8-bit sweeps summed by `vpdpbusd` (64 products per instruction) and the exact recomputations in
    /// 512-bit registers.
    Vnni,
    /// AVX-512F with AVX512-FP16 multiply-adds for the filter of later sweeps.
    Fp16,
}

impl Kernel {
    /// Every kernel, in order of preference: [`Kernel::best`] is the last one the processor supports
    /// (`fp16` after `vnni`: on the processors that have both, only `fp16` has been measured).
    ///
    /// ```
    /// assert_eq!(codedcam::cpu::Kernel::ALL[0], codedcam::cpu::Kernel::Portable);
    /// ```
    pub const ALL: [Kernel; 5] = [
        Kernel::Portable,
        Kernel::Avx2,
        Kernel::Avx512,
        Kernel::Vnni,
        Kernel::Fp16,
    ];

    /// The name `CODEDCAM_KERNEL` takes.
    ///
    /// ```
    /// assert_eq!(codedcam::cpu::Kernel::Fp16.name(), "fp16");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Portable => "portable",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
            Kernel::Vnni => "vnni",
            Kernel::Fp16 => "fp16",
        }
    }

    /// What the kernel needs, in words.
    ///
    /// ```
    /// assert!(codedcam::cpu::Kernel::Avx2.needs().contains("FMA"));
    /// ```
    pub fn needs(self) -> &'static str {
        match self {
            Kernel::Portable => "nothing",
            Kernel::Avx2 => "AVX2 and FMA",
            Kernel::Avx512 => "AVX-512F",
            Kernel::Vnni => "AVX-512F, AVX512-BW and AVX512-VNNI",
            Kernel::Fp16 => "AVX512-FP16 and AVX512-BW",
        }
    }

    /// Whether this processor can run it.
    ///
    /// ```
    /// assert!(codedcam::cpu::Kernel::Portable.is_supported());
    /// ```
    pub fn is_supported(self) -> bool {
        let f = Features::get();
        match self {
            Kernel::Portable => true,
            Kernel::Avx2 => f.avx2_fma,
            Kernel::Avx512 => f.avx512f,
            Kernel::Vnni => f.avx512vnni,
            Kernel::Fp16 => f.avx512fp16,
        }
    }

    /// The kernels this processor can run, slowest first (always starting with [`Kernel::Portable`]).
    ///
    /// ```
    /// let k = codedcam::cpu::Kernel::supported();
    /// assert_eq!(k[0], codedcam::cpu::Kernel::Portable);
    /// assert_eq!(*k.last().unwrap(), codedcam::cpu::Kernel::best());
    /// ```
    pub fn supported() -> Vec<Kernel> {
        Kernel::ALL
            .into_iter()
            .filter(|k| k.is_supported())
            .collect()
    }

    /// The fastest kernel this processor can run.
    ///
    /// ```
    /// assert!(codedcam::cpu::Kernel::best() >= codedcam::cpu::Kernel::Portable);
    /// ```
    pub fn best() -> Kernel {
        *Kernel::supported()
            .last()
            .expect("the portable kernel is always supported")
    }

    /// A comma- or space-separated list of kernel names (e.g. `"portable,avx2"`).
    ///
    /// ```
    /// use codedcam::cpu::Kernel;
    /// assert_eq!(Kernel::parse_list("portable, avx512").unwrap(), vec![Kernel::Portable, Kernel::Avx512]);
    /// assert!(Kernel::parse_list("sse").is_err());
    /// ```
    pub fn parse_list(s: &str) -> Result<Vec<Kernel>> {
        s.split(|c: char| c == ',' || c.is_whitespace())
            .filter(|w| !w.is_empty())
            .map(str::parse)
            .collect()
    }

    /// The kernel forced by `CODEDCAM_KERNEL`, if the variable is set (an error for an unknown name).
    ///
    /// ```
    /// // Unset in the doctests.
    /// assert!(codedcam::cpu::Kernel::from_env().is_ok());
    /// ```
    pub fn from_env() -> Result<Option<Kernel>> {
        match std::env::var(KERNEL_VAR) {
            Ok(v) if v.trim().is_empty() => Ok(None),
            Ok(v) => v.trim().parse().map(Some).map_err(|_| {
                Error::param(
                    KERNEL_VAR,
                    format!("must be one of portable, avx2, avx512, vnni, fp16, got {v:?}"),
                )
            }),
            Err(std::env::VarError::NotPresent) => Ok(None),
            Err(std::env::VarError::NotUnicode(_)) => Err(Error::param(
                KERNEL_VAR,
                "must be one of portable, avx2, avx512, vnni, fp16 (got a non-UTF-8 value)",
            )),
        }
    }

    /// The kernel to run: `requested`, else `CODEDCAM_KERNEL`, else [`Kernel::best`]. A kernel the
    /// processor cannot run is an error naming what it needs, never a silent fallback.
    ///
    /// ```
    /// use codedcam::cpu::Kernel;
    /// assert_eq!(Kernel::select(Some(Kernel::Portable)).unwrap(), Kernel::Portable);
    /// if !Kernel::Fp16.is_supported() {
    ///     assert!(Kernel::select(Some(Kernel::Fp16)).unwrap_err().to_string().contains("AVX512-FP16"));
    /// }
    /// ```
    pub fn select(requested: Option<Kernel>) -> Result<Kernel> {
        let (k, origin) = match requested {
            Some(k) => (k, "kernel"),
            None => match Kernel::from_env()? {
                Some(k) => (k, KERNEL_VAR),
                None => return Ok(Kernel::best()),
            },
        };
        if k.is_supported() {
            Ok(k)
        } else {
            Err(Error::param(
                origin,
                format!(
                    "the {} kernel needs {}, which this processor lacks (it has: {}; supported kernels: {})",
                    k.name(),
                    k.needs(),
                    match Features::get().names() {
                        s if s.is_empty() => "none of them".to_string(),
                        s => s,
                    },
                    Kernel::supported()
                        .iter()
                        .map(|k| k.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ))
        }
    }
}

impl std::fmt::Display for Kernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Kernel {
    type Err = Error;

    fn from_str(s: &str) -> Result<Kernel> {
        Kernel::ALL
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| {
                Error::param(
                    "kernel",
                    format!("must be one of portable, avx2, avx512, vnni, fp16, got {s:?}"),
                )
            })
    }
}

/// The processor's model name (Linux: the `model name` line of `/proc/cpuinfo`), if known.
///
/// ```
/// if let Some(m) = codedcam::cpu::model_name() {
///     assert!(!m.is_empty());
/// }
/// ```
pub fn model_name() -> Option<String> {
    let info = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    info.lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
        .filter(|v| !v.is_empty())
}

/// A measured f32 multiply-add peak ([`fma_peak`]).
///
/// ```
/// let p = codedcam::cpu::fma_peak(1, std::time::Duration::from_millis(20));
/// assert!(p.gflops > 0.0 && p.threads == 1);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct FmaPeak {
    /// Threads that ran the probe at once.
    pub threads: usize,
    /// f32 lanes per instruction (16 for AVX-512, 8 for AVX2 + FMA, 4 for the portable probe).
    pub lanes: usize,
    /// The instructions measured, in words.
    pub probe: &'static str,
    /// The best rate of the repetitions, GFLOP/s (a multiply-add counts as 2 flops).
    pub gflops: f64,
}

/// Independent multiply-add chains per thread: more than the FMA latency times the FMA ports of any current
/// x86 core (4 × 2), so that the chains, not their latency, bound the rate.
const CHAINS: usize = 12;

/// Runs `iters` rounds of [`CHAINS`] dependent multiply-adds `x ← x·a + b` on `lanes`-wide vectors and
/// returns a value that depends on every one (so none is optimised away).
fn fma_rounds(iters: u64, seed: f32) -> (f32, usize, &'static str) {
    let f = Features::get();
    #[cfg(target_arch = "x86_64")]
    {
        if f.avx512f {
            // SAFETY: AVX-512F was detected.
            return (
                unsafe { fma_rounds_avx512(iters, seed) },
                16,
                "AVX-512 vfmadd (zmm)",
            );
        }
        if f.avx2_fma {
            // SAFETY: AVX2 and FMA were detected.
            return (
                unsafe { fma_rounds_avx2(iters, seed) },
                8,
                "AVX2 vfmadd (ymm)",
            );
        }
    }
    let _ = f;
    let mut acc = [[seed; 4]; CHAINS];
    for _ in 0..iters {
        for a in acc.iter_mut() {
            for x in a.iter_mut() {
                *x = std::hint::black_box(*x * 0.999_999 + 1e-7);
            }
        }
    }
    (acc.iter().flatten().sum(), 4, "portable multiply + add")
}

/// # Safety
/// AVX2 and FMA must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fma_rounds_avx2(iters: u64, seed: f32) -> f32 {
    use core::arch::x86_64::*;
    let (a, b) = (_mm256_set1_ps(0.999_999), _mm256_set1_ps(1e-7));
    let mut acc = [_mm256_set1_ps(seed); CHAINS];
    for _ in 0..iters {
        for x in acc.iter_mut() {
            *x = _mm256_fmadd_ps(*x, a, b);
        }
    }
    let mut out = [0f32; 8];
    let s = acc
        .iter()
        .fold(_mm256_setzero_ps(), |s, &x| _mm256_add_ps(s, x));
    // SAFETY: out holds 8 floats.
    unsafe { _mm256_storeu_ps(out.as_mut_ptr(), s) };
    out.iter().sum()
}

/// # Safety
/// AVX-512F must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn fma_rounds_avx512(iters: u64, seed: f32) -> f32 {
    use core::arch::x86_64::*;
    let (a, b) = (_mm512_set1_ps(0.999_999), _mm512_set1_ps(1e-7));
    let mut acc = [_mm512_set1_ps(seed); CHAINS];
    for _ in 0..iters {
        for x in acc.iter_mut() {
            *x = _mm512_fmadd_ps(*x, a, b);
        }
    }
    _mm512_reduce_add_ps(
        acc.iter()
            .fold(_mm512_setzero_ps(), |s, &x| _mm512_add_ps(s, x)),
    )
}

/// Measures this machine's f32 multiply-add peak on `threads` threads at once (each its own chains of the
/// widest FMA the processor has, in registers, no memory traffic): the best of repetitions over at least
/// `min_time` in all, GFLOP/s. On a shared machine the figure is what the cores give now, so compare a
/// kernel with a peak measured in the same run.
///
/// ```
/// let one = codedcam::cpu::fma_peak(1, std::time::Duration::from_millis(30));
/// assert!(one.lanes >= 4 && one.gflops.is_finite());
/// ```
pub fn fma_peak(threads: usize, min_time: std::time::Duration) -> FmaPeak {
    use std::time::Instant;
    let threads = threads.max(1);
    // Rounds per repetition: calibrated so that one repetition takes about 20 ms on one thread.
    let mut iters = 1u64 << 16;
    loop {
        let t0 = Instant::now();
        std::hint::black_box(fma_rounds(iters, 1.0));
        if t0.elapsed().as_secs_f64() > 0.005 || iters > 1 << 32 {
            let per = t0.elapsed().as_secs_f64() / iters as f64;
            iters = ((0.02 / per.max(1e-12)) as u64).max(1);
            break;
        }
        iters *= 4;
    }
    let (_, lanes, probe) = fma_rounds(1, 1.0);
    let flops = (iters as f64) * (CHAINS * lanes * 2) as f64 * threads as f64;
    let start = Instant::now();
    let mut best = 0f64;
    let mut reps = 0;
    while reps < 3 || start.elapsed() < min_time {
        let t0 = Instant::now();
        std::thread::scope(|s| {
            let hs: Vec<_> = (0..threads)
                .map(|i| s.spawn(move || fma_rounds(iters, 1.0 + i as f32 * 1e-3).0))
                .collect();
            for h in hs {
                std::hint::black_box(h.join().expect("probe thread"));
            }
        });
        best = best.max(flops / t0.elapsed().as_secs_f64() / 1e9);
        reps += 1;
    }
    FmaPeak {
        threads,
        lanes,
        probe,
        gflops: best,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_the_best_kernel_is_supported() {
        for k in Kernel::ALL {
            assert_eq!(k.name().parse::<Kernel>().unwrap(), k);
            assert_eq!(k.to_string().to_uppercase().parse::<Kernel>().unwrap(), k);
        }
        assert!("avx".parse::<Kernel>().is_err());
        let s = Kernel::supported();
        assert!(s.windows(2).all(|w| w[0] < w[1]));
        assert!(Kernel::best().is_supported());
        for k in Kernel::ALL {
            assert_eq!(Kernel::select(Some(k)).is_ok(), k.is_supported());
        }
    }

    /// Two threads do about twice the work of one only where two cores are free; on any machine the
    /// per-thread rate of two stays within the one-thread rate (no probe counts more than it runs), and
    /// the probe uses the widest FMA detected.
    #[test]
    fn the_peak_probe_measures_the_widest_fma() {
        let d = std::time::Duration::from_millis(40);
        // The best of three one-thread probes: a probe that another process slowed down (a shared machine)
        // must not make the bound below fail.
        let one = (0..3)
            .map(|_| fma_peak(1, d))
            .max_by(|a, b| a.gflops.total_cmp(&b.gflops))
            .expect("three probes");
        let two = fma_peak(2, d);
        let f = Features::get();
        let lanes = if f.avx512f {
            16
        } else if f.avx2_fma {
            8
        } else {
            4
        };
        assert_eq!((one.lanes, two.lanes, two.threads), (lanes, lanes, 2));
        assert!(one.gflops > 0.1, "{one:?}");
        assert!(two.gflops / 2.0 < one.gflops * 2.0, "{one:?} {two:?}");
    }
}
