use super::{check_size, Shutter};
use crate::video::BinaryMask;
use crate::{Error, Result};
use rand::seq::index::sample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Raskar, Agrawal and Tumblin's published 52-chop flutter code (26 chops open).
pub const RASKAR_CODE_52: &str = "1010000111000001010000110011110111010111001001100111";

/// Codes with at most this many candidates are searched exhaustively; longer ones by random draws.
const EXHAUSTIVE_LIMIT: u128 = 200_000;

/// Flutter shutter: one global binary code `c(t)` applied to every pixel (Raskar et al. 2006).
///
/// For `T = 52` the code is Raskar's published one; otherwise it is searched as in the authors' MERL script
/// (Raskar, Agrawal, Tumblin, SIGGRAPH 2006): `k = round(T/2)` ones with the first and last chop open, zero-padded to `16·T`, keeping
/// the code whose smallest DFT magnitude is largest (ties broken by the lower variance of the magnitudes).
/// The search is exhaustive when `C(T-2, k-2) ≤ 200 000`, otherwise `draws` random codes from `seed`.
///
/// ```
/// use codedcam::shutter::{Flutter, Shutter};
/// let m = Flutter::new(52).generate(2, 2, 0).unwrap();
/// assert_eq!(m.iter().map(|&v| v as usize).sum::<usize>(), 26 * 4);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Flutter {
    /// Sub-frames `T` (chops).
    pub frames: usize,
    /// Random codes drawn when the exhaustive search is too large.
    pub draws: usize,
}

impl Flutter {
    /// A flutter shutter of `frames` chops with the default 100 000 random draws.
    ///
    /// ```
    /// assert_eq!(codedcam::shutter::Flutter::new(9).draws, 100_000);
    /// ```
    pub fn new(frames: usize) -> Self {
        Flutter {
            frames,
            draws: 100_000,
        }
    }
}

impl Shutter for Flutter {
    fn frames(&self) -> usize {
        self.frames
    }

    fn generate(&self, height: usize, width: usize, seed: u64) -> Result<BinaryMask> {
        check_size(self.frames, height, width)?;
        let code = flutter_code(self.frames, self.draws, seed)?;
        Ok(BinaryMask::from_shape_fn(
            (self.frames, height, width),
            |(t, _, _)| code[t],
        ))
    }
}

/// The flutter code of length `frames` (see [`Flutter`]).
///
/// ```
/// let c = codedcam::shutter::flutter_code(9, 1000, 0).unwrap();
/// assert_eq!(c.len(), 9);
/// assert_eq!((c[0], c[8]), (1, 1));
/// assert_eq!(c.iter().filter(|&&v| v == 1).count(), 5);
/// ```
pub fn flutter_code(frames: usize, draws: usize, seed: u64) -> Result<Vec<u8>> {
    if frames == 0 {
        return Err(Error::param("frames", "must be at least 1"));
    }
    if frames == 52 {
        return Ok(RASKAR_CODE_52.bytes().map(|b| b - b'0').collect());
    }
    if frames <= 2 {
        return Ok(vec![1; frames]);
    }
    let k = ((frames as f64) / 2.0).round() as usize;
    let k = k.clamp(2, frames);
    let inner = frames - 2;
    let choose = k - 2;
    let scorer = Scorer::new(frames);
    let mut best: Option<(f64, f64, Vec<u8>)> = None;
    let mut consider = |code: Vec<u8>| {
        let bound = best.as_ref().map(|b| b.0);
        if let Some((min, var)) = scorer.score(&code, bound) {
            let better = match &best {
                None => true,
                Some((bmin, bvar, _)) => {
                    min > *bmin + 1e-12 || ((min - *bmin).abs() <= 1e-12 && var < *bvar)
                }
            };
            if better {
                best = Some((min, var, code));
            }
        }
    };
    if binomial(inner as u128, choose as u128) <= EXHAUSTIVE_LIMIT {
        // Enumerate all placements of `choose` ones among the `inner` middle chops, in lexicographic order.
        let mut idx: Vec<usize> = (0..choose).collect();
        loop {
            let mut code = vec![0u8; frames];
            code[0] = 1;
            code[frames - 1] = 1;
            for &i in &idx {
                code[i + 1] = 1;
            }
            consider(code);
            // next combination
            let mut i = choose;
            loop {
                if i == 0 {
                    return Ok(best.expect("at least one code").2);
                }
                i -= 1;
                if idx[i] < inner - choose + i {
                    idx[i] += 1;
                    for j in i + 1..choose {
                        idx[j] = idx[j - 1] + 1;
                    }
                    break;
                }
            }
        }
    } else {
        if draws == 0 {
            return Err(Error::param("draws", "must be at least 1"));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..draws {
            let mut code = vec![0u8; frames];
            code[0] = 1;
            code[frames - 1] = 1;
            for i in sample(&mut rng, inner, choose) {
                code[i + 1] = 1;
            }
            consider(code);
        }
        Ok(best.expect("at least one draw").2)
    }
}

fn binomial(n: u128, k: u128) -> u128 {
    let k = k.min(n - k);
    let mut r: u128 = 1;
    for i in 0..k {
        r = r * (n - i) / (i + 1);
        if r > EXHAUSTIVE_LIMIT * 1000 {
            return r;
        }
    }
    r
}

/// Scores codes by the magnitude of their zero-padded DFT.
struct Scorer {
    frames: usize,
    bins: usize,
    cos: Vec<f64>,
    sin: Vec<f64>,
}

impl Scorer {
    fn new(frames: usize) -> Self {
        let n = 16 * frames;
        let cos = (0..n)
            .map(|j| (2.0 * std::f64::consts::PI * j as f64 / n as f64).cos())
            .collect();
        let sin = (0..n)
            .map(|j| (2.0 * std::f64::consts::PI * j as f64 / n as f64).sin())
            .collect();
        // A real signal's spectrum is symmetric: bins 0..=n/2 suffice.
        Scorer {
            frames,
            bins: n / 2 + 1,
            cos,
            sin,
        }
    }

    /// (min |DFT|, variance of |DFT|) of the code normalised to sum 1, or `None` as soon as the minimum
    /// drops below `bound` (the code cannot win).
    fn score(&self, code: &[u8], bound: Option<f64>) -> Option<(f64, f64)> {
        let n = 16 * self.frames;
        let ones: Vec<usize> = (0..code.len()).filter(|&i| code[i] == 1).collect();
        let norm = 1.0 / ones.len() as f64;
        let mut min = f64::INFINITY;
        let mut sum = 0.0;
        let mut sum2 = 0.0;
        for f in 0..self.bins {
            let (mut re, mut im) = (0.0, 0.0);
            for &i in &ones {
                let j = (f * i) % n;
                re += self.cos[j];
                im -= self.sin[j];
            }
            let mag = (re * re + im * im).sqrt() * norm;
            min = min.min(mag);
            if let Some(b) = bound
                && min < b - 1e-12
            {
                return None;
            }
            sum += mag;
            sum2 += mag * mag;
        }
        let m = sum / self.bins as f64;
        Some((min, sum2 / self.bins as f64 - m * m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raskar_code_has_52_chops_26_open() {
        let c = flutter_code(52, 1, 0).unwrap();
        assert_eq!(c.len(), 52);
        assert_eq!(c.iter().filter(|&&v| v == 1).count(), 26);
    }

    #[test]
    fn exhaustive_search_finds_the_best_code() {
        // Brute force over all 2^(T-2) codes with the right weight, scored independently with a naive DFT.
        let t = 10;
        let k = 5;
        let best = flutter_code(t, 1, 0).unwrap();
        let naive = |c: &[u8]| -> f64 {
            let n = 16 * t;
            let s: f64 = c.iter().map(|&v| v as f64).sum();
            (0..n)
                .map(|f| {
                    let (mut re, mut im) = (0.0f64, 0.0f64);
                    for (i, &v) in c.iter().enumerate() {
                        let a = -2.0 * std::f64::consts::PI * (f * i) as f64 / n as f64;
                        re += v as f64 * a.cos();
                        im += v as f64 * a.sin();
                    }
                    (re * re + im * im).sqrt() / s
                })
                .fold(f64::INFINITY, f64::min)
        };
        let ours = naive(&best);
        for bits in 0u32..(1 << (t - 2)) {
            if bits.count_ones() as usize != k - 2 {
                continue;
            }
            let mut c = vec![0u8; t];
            c[0] = 1;
            c[t - 1] = 1;
            for i in 0..t - 2 {
                if bits >> i & 1 == 1 {
                    c[i + 1] = 1;
                }
            }
            assert!(
                naive(&c) <= ours + 1e-9,
                "code {c:?} beats the search result {best:?}"
            );
        }
    }

    #[test]
    fn random_search_is_seeded() {
        let a = flutter_code(36, 500, 7).unwrap();
        let b = flutter_code(36, 500, 7).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.iter().filter(|&&v| v == 1).count(), 18);
    }
}
