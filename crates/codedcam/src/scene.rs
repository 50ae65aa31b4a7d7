//! Built-in synthetic scenes: procedural high-speed videos the project is free to redistribute.
//!
//! Each scene is a continuous image function rendered at sub-pixel positions (2 × 2 supersampling), so motion is
//! truly sub-pixel and edges are anti-aliased: a textured background (multi-octave value noise plus sharp
//! straight edges and discs) moved by an affine motion per sub-frame (translation, rotation, zoom or a smooth
//! deformation), with textured foreground objects moving over it and occluding it. Values lie in `[0, 1]`.
//! Everything is deterministic for a seed.
//!
//! ```
//! use codedcam::scene::{Scene, SceneKind};
//! let v = Scene::new(SceneKind::Mix, 7).render(9, 32, 40);
//! assert_eq!(v.dim(), (9, 32, 40));
//! assert!(v.iter().all(|&p| (0.0..=1.0).contains(&p)));
//! ```

use crate::video::Video;
use crate::{Error, Result};
use ndarray::Array3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// The kinds of built-in scene.
///
/// ```
/// use codedcam::scene::SceneKind;
/// assert_eq!("rotate".parse::<SceneKind>().unwrap(), SceneKind::Rotate);
/// assert_eq!(SceneKind::ALL.len(), 6);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SceneKind {
    /// Background translating by a fraction of a pixel per sub-frame.
    Translate,
    /// Background rotating about the image centre.
    Rotate,
    /// Background zooming in.
    Zoom,
    /// A still background with textured objects crossing it (occlusion).
    Occlusion,
    /// Background under a smooth, time-varying deformation.
    Deform,
    /// Everything at once: a slowly drifting, rotating background and fast foreground objects.
    Mix,
}

impl SceneKind {
    /// All scene kinds.
    pub const ALL: [SceneKind; 6] = [
        SceneKind::Translate,
        SceneKind::Rotate,
        SceneKind::Zoom,
        SceneKind::Occlusion,
        SceneKind::Deform,
        SceneKind::Mix,
    ];

    /// The name used on the command line.
    ///
    /// ```
    /// assert_eq!(codedcam::scene::SceneKind::Occlusion.name(), "occlusion");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Translate => "translate",
            SceneKind::Rotate => "rotate",
            SceneKind::Zoom => "zoom",
            SceneKind::Occlusion => "occlusion",
            SceneKind::Deform => "deform",
            SceneKind::Mix => "mix",
        }
    }
}

impl std::fmt::Display for SceneKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for SceneKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        SceneKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = SceneKind::ALL.iter().map(|k| k.name()).collect();
                Error::param(
                    "scene",
                    format!("unknown scene '{s}'; expected one of {}", names.join(", ")),
                )
            })
    }
}

/// A procedural texture: value noise octaves, straight edges and discs, in `[0, 1]`.
#[derive(Debug, Clone)]
struct Texture {
    seed: u32,
    octaves: Vec<(f64, f64)>, // (frequency in cycles per pixel, amplitude)
    edges: Vec<(f64, f64, f64, f64)>, // (nx, ny, offset, contrast): half-plane n·p > offset
    discs: Vec<(f64, f64, f64, f64)>, // (cx, cy, radius, contrast)
    base: f64,
    gain: f64,
}

fn hash(seed: u32, x: i64, y: i64) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (seed as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

fn smooth(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

fn value_noise(seed: u32, x: f64, y: f64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (smooth(x - x0), smooth(y - y0));
    let (ix, iy) = (x0 as i64, y0 as i64);
    let a = hash(seed, ix, iy);
    let b = hash(seed, ix + 1, iy);
    let c = hash(seed, ix, iy + 1);
    let d = hash(seed, ix + 1, iy + 1);
    let top = a + (b - a) * fx;
    let bottom = c + (d - c) * fx;
    top + (bottom - top) * fy - 0.5
}

/// Anti-aliased step: 0 far below 0, 1 far above, linear over about one pixel.
fn step(d: f64) -> f64 {
    (d + 0.5).clamp(0.0, 1.0)
}

impl Texture {
    fn random(rng: &mut ChaCha8Rng, extent: f64) -> Self {
        let seed = rng.random::<u32>();
        let mut octaves = Vec::new();
        let mut f = rng.random_range(0.015..0.03);
        let mut a = 0.5;
        for _ in 0..5 {
            octaves.push((f, a));
            f *= 2.0;
            a *= 0.55;
        }
        let edges = (0..rng.random_range(3..7))
            .map(|_| {
                let th: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                (
                    th.cos(),
                    th.sin(),
                    rng.random_range(-extent..extent) * 0.5,
                    rng.random_range(-0.35..0.35),
                )
            })
            .collect();
        let discs = (0..rng.random_range(2..6))
            .map(|_| {
                (
                    rng.random_range(-extent..extent) * 0.5,
                    rng.random_range(-extent..extent) * 0.5,
                    rng.random_range(3.0..extent * 0.2 + 4.0),
                    rng.random_range(-0.3..0.3),
                )
            })
            .collect();
        Texture {
            seed,
            octaves,
            edges,
            discs,
            base: rng.random_range(0.35..0.65),
            gain: rng.random_range(0.8..1.2),
        }
    }

    fn eval(&self, x: f64, y: f64) -> f64 {
        let mut v = self.base;
        for (i, &(f, a)) in self.octaves.iter().enumerate() {
            v += a * self.gain * value_noise(self.seed.wrapping_add(i as u32), x * f, y * f);
        }
        for &(nx, ny, off, c) in &self.edges {
            v += c * (step(nx * x + ny * y - off) - 0.5);
        }
        for &(cx, cy, r, c) in &self.discs {
            let d = ((x - cx).powi(2) + (y - cy).powi(2)).sqrt();
            v += c * step(r - d);
        }
        v
    }

    /// A colour offset in `[-0.5, 0.5)³` drawn from the texture's seed (no random draws, so the grey
    /// content of a scene is the same whether it is rendered grey or in colour).
    fn colour_offset(&self, salt: i64) -> [f64; 3] {
        [0, 1, 2].map(|c| hash(self.seed ^ 0xC0_10_0E, salt, c) - 0.5)
    }

    /// The colour of the texture: its grey value (the luminance) plus a chroma made of a constant tint, two
    /// low-frequency opponent-colour noise fields (red-blue and green-magenta), and a colour of its own for
    /// each edge and disc, so colour changes both smoothly and sharply across the image.
    fn eval_rgb(&self, x: f64, y: f64) -> [f64; 3] {
        let v = self.eval(x, y);
        let tint = self.colour_offset(-1);
        let f = 0.006 + 0.012 * hash(self.seed ^ 0xC0_10_0E, -2, 0);
        let sat = 0.6 + 0.5 * hash(self.seed ^ 0xC0_10_0E, -3, 0);
        let c1 = value_noise(self.seed ^ 0xC0_10_1E, x * f, y * f);
        let c2 = value_noise(self.seed ^ 0xC0_10_2E, x * f, y * f);
        let mut rgb = [0, 1, 2].map(|c| {
            v + 0.3 * tint[c] + sat * (c1 * [0.5, 0.0, -0.5][c] + c2 * [-0.25, 0.5, -0.25][c])
        });
        for (i, &(nx, ny, off, _)) in self.edges.iter().enumerate() {
            let e = self.colour_offset(i as i64);
            let a = step(nx * x + ny * y - off) - 0.5;
            for c in 0..3 {
                rgb[c] += 0.3 * e[c] * a;
            }
        }
        for (i, &(cx, cy, r, _)) in self.discs.iter().enumerate() {
            let e = self.colour_offset(100 + i as i64);
            let a = step(r - ((x - cx).powi(2) + (y - cy).powi(2)).sqrt());
            for c in 0..3 {
                rgb[c] += 0.5 * e[c] * a;
            }
        }
        rgb
    }
}

/// A textured foreground object moving in a straight line.
#[derive(Debug, Clone)]
struct Sprite {
    texture: Texture,
    start: (f64, f64),
    velocity: (f64, f64), // pixels per sub-frame
    radius: f64,
    square: bool,
}

/// A built-in scene, ready to render at any size and length.
///
/// ```
/// use codedcam::scene::{Scene, SceneKind};
/// let a = Scene::new(SceneKind::Translate, 1).render(4, 16, 16);
/// let b = Scene::new(SceneKind::Translate, 1).render(4, 16, 16);
/// assert_eq!(a, b);
/// ```
#[derive(Debug, Clone)]
pub struct Scene {
    kind: SceneKind,
    background: Texture,
    sprites: Vec<Sprite>,
    motion: (f64, f64, f64, f64), // (vx, vy, angular velocity rad/sub-frame, zoom rate per sub-frame)
    deform: (f64, f64, f64),      // (amplitude px, spatial frequency, temporal rate)
}

impl Scene {
    /// A scene of the given kind, its random content drawn from `seed`.
    ///
    /// ```
    /// let s = codedcam::scene::Scene::new(codedcam::scene::SceneKind::Zoom, 3);
    /// assert_eq!(s.kind(), codedcam::scene::SceneKind::Zoom);
    /// ```
    pub fn new(kind: SceneKind, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5CE4E);
        let background = Texture::random(&mut rng, 256.0);
        let dir: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let speed = rng.random_range(0.3..0.9);
        let (mut vx, mut vy) = (speed * dir.cos(), speed * dir.sin());
        let (mut omega, mut zoom) = (0.0, 0.0);
        let mut deform = (0.0, 0.0, 0.0);
        let mut n_sprites = 0;
        match kind {
            SceneKind::Translate => {}
            SceneKind::Rotate => {
                (vx, vy) = (0.0, 0.0);
                omega =
                    rng.random_range(0.006..0.012) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            }
            SceneKind::Zoom => {
                (vx, vy) = (0.0, 0.0);
                zoom = rng.random_range(0.006..0.012);
            }
            SceneKind::Occlusion => {
                (vx, vy) = (0.0, 0.0);
                n_sprites = 3;
            }
            SceneKind::Deform => {
                (vx, vy) = (vx * 0.3, vy * 0.3);
                deform = (
                    rng.random_range(1.5..3.0),
                    rng.random_range(0.02..0.05),
                    rng.random_range(0.1..0.25),
                );
            }
            SceneKind::Mix => {
                (vx, vy) = (vx * 0.5, vy * 0.5);
                omega = rng.random_range(-0.004..0.004);
                n_sprites = 2;
            }
        }
        let sprites = (0..n_sprites)
            .map(|i| {
                let th: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let sp = rng.random_range(0.8..2.0);
                Sprite {
                    texture: Texture::random(&mut rng, 64.0),
                    start: (rng.random_range(0.2..0.8), rng.random_range(0.2..0.8)),
                    velocity: (sp * th.cos(), sp * th.sin()),
                    radius: rng.random_range(0.12..0.22),
                    square: i % 2 == 1,
                }
            })
            .collect();
        Scene {
            kind,
            background,
            sprites,
            motion: (vx, vy, omega, zoom),
            deform,
        }
    }

    /// The scene's kind.
    ///
    /// ```
    /// let s = codedcam::scene::Scene::new(codedcam::scene::SceneKind::Mix, 0);
    /// assert_eq!(s.kind().name(), "mix");
    /// ```
    pub fn kind(&self) -> SceneKind {
        self.kind
    }

    fn sample<const N: usize>(
        &self,
        t: f64,
        (x, y): (f64, f64),
        (cx, cy): (f64, f64),
        size: f64,
        eval: &impl Fn(&Texture, f64, f64) -> [f64; N],
    ) -> [f64; N] {
        // Foreground objects, front to back.
        for s in &self.sprites {
            let px = s.start.0 * 2.0 * cx + s.velocity.0 * t;
            let py = s.start.1 * 2.0 * cy + s.velocity.1 * t;
            let r = s.radius * size;
            let (dx, dy) = (x - px, y - py);
            let inside = if s.square {
                r - dx.abs().max(dy.abs())
            } else {
                r - (dx * dx + dy * dy).sqrt()
            };
            let alpha = step(inside);
            if alpha > 0.0 {
                let fg = eval(&s.texture, dx, dy);
                if alpha >= 1.0 {
                    return fg;
                }
                let bg = self.background_at(t, x, y, cx, cy, eval);
                return std::array::from_fn(|c| alpha * fg[c] + (1.0 - alpha) * bg[c]);
            }
        }
        self.background_at(t, x, y, cx, cy, eval)
    }

    fn background_at<const N: usize>(
        &self,
        t: f64,
        x: f64,
        y: f64,
        cx: f64,
        cy: f64,
        eval: &impl Fn(&Texture, f64, f64) -> [f64; N],
    ) -> [f64; N] {
        let (vx, vy, omega, zoom) = self.motion;
        // Inverse motion: where this pixel's content was at time 0.
        let (mut u, mut v) = (x - cx, y - cy);
        let s = 1.0 / (1.0 + zoom * t);
        let (c, sn) = ((-omega * t).cos(), (-omega * t).sin());
        (u, v) = (s * (c * u - sn * v), s * (sn * u + c * v));
        u -= vx * t;
        v -= vy * t;
        let (a, f, rate) = self.deform;
        if a > 0.0 {
            u += a * (f * v + rate * t).sin();
            v += a * (f * u * 1.3 - rate * t * 0.7).sin();
        }
        eval(&self.background, u, v)
    }

    /// Renders `frames` sub-frames of `height × width`, values clamped to `[0, 1]` (the textures are designed to
    /// stay inside, so clamping touches only rare extremes).
    ///
    /// ```
    /// let v = codedcam::scene::Scene::new(codedcam::scene::SceneKind::Occlusion, 2).render(3, 20, 24);
    /// assert_eq!(v.dim(), (3, 20, 24));
    /// ```
    pub fn render(&self, frames: usize, height: usize, width: usize) -> Video {
        let mut out = Array3::<f32>::zeros((frames, height, width));
        out.outer_iter_mut()
            .into_par_iter()
            .enumerate()
            .for_each(|(t, mut frame)| {
                for ((y, x), p) in frame.indexed_iter_mut() {
                    *p = self.pixel(t, y, x, (height, width), &|tex, u, v| [tex.eval(u, v)])[0];
                }
            });
        out
    }

    /// Renders the scene in colour, `(T, H, W, 3)` (red, green, blue), values clamped to `[0, 1]`: the
    /// same motion and layout as [`Scene::render`], each texture's grey value becoming its luminance with a
    /// chroma of its own (smooth opponent-colour fields and a colour per edge and disc).
    ///
    /// ```
    /// let v = codedcam::scene::Scene::new(codedcam::scene::SceneKind::Mix, 2).render_colour(3, 20, 24);
    /// assert_eq!(v.dim(), (3, 20, 24, 3));
    /// assert!(v.iter().all(|&p| (0.0..=1.0).contains(&p)));
    /// ```
    pub fn render_colour(
        &self,
        frames: usize,
        height: usize,
        width: usize,
    ) -> ndarray::Array4<f32> {
        let mut out = ndarray::Array4::<f32>::zeros((frames, height, width, 3));
        out.outer_iter_mut()
            .into_par_iter()
            .enumerate()
            .for_each(|(t, mut frame)| {
                for y in 0..height {
                    for x in 0..width {
                        let rgb = self.pixel(t, y, x, (height, width), &Texture::eval_rgb);
                        for (c, v) in rgb.into_iter().enumerate() {
                            frame[[y, x, c]] = v;
                        }
                    }
                }
            });
        out
    }

    /// One pixel of sub-frame `t`: the mean of 2 × 2 sub-pixel samples, clamped to `[0, 1]`.
    fn pixel<const N: usize>(
        &self,
        t: usize,
        y: usize,
        x: usize,
        (height, width): (usize, usize),
        eval: &impl Fn(&Texture, f64, f64) -> [f64; N],
    ) -> [f32; N] {
        let (cx, cy) = (width as f64 / 2.0, height as f64 / 2.0);
        let size = height.min(width) as f64;
        let mut acc = [0.0; N];
        for (oy, ox) in [(0.25, 0.25), (0.25, 0.75), (0.75, 0.25), (0.75, 0.75)] {
            let s = self.sample(
                t as f64,
                (x as f64 + ox, y as f64 + oy),
                (cx, cy),
                size,
                eval,
            );
            for c in 0..N {
                acc[c] += s[c];
            }
        }
        acc.map(|a| (a / 4.0).clamp(0.0, 1.0) as f32)
    }
}

/// Renders the built-in scene `kind` with `seed`: a shorthand for `Scene::new(kind, seed).render(...)`.
///
/// ```
/// let v = codedcam::scene::render(codedcam::scene::SceneKind::Deform, 0, 2, 8, 8).unwrap();
/// assert_eq!(v.dim(), (2, 8, 8));
/// assert!(codedcam::scene::render(codedcam::scene::SceneKind::Deform, 0, 0, 8, 8).is_err());
/// ```
pub fn render(
    kind: SceneKind,
    seed: u64,
    frames: usize,
    height: usize,
    width: usize,
) -> Result<Video> {
    check_size(frames, height, width, 1)?;
    Ok(Scene::new(kind, seed).render(frames, height, width))
}

/// Renders the built-in scene `kind` with `seed` in colour, `(T, H, W, 3)`: a shorthand for
/// `Scene::new(kind, seed).render_colour(...)`, with the checks of [`render`].
///
/// ```
/// let v = codedcam::scene::render_colour(codedcam::scene::SceneKind::Zoom, 0, 2, 8, 8).unwrap();
/// assert_eq!(v.dim(), (2, 8, 8, 3));
/// assert!(codedcam::scene::render_colour(codedcam::scene::SceneKind::Zoom, 0, 2, 0, 8).is_err());
/// ```
pub fn render_colour(
    kind: SceneKind,
    seed: u64,
    frames: usize,
    height: usize,
    width: usize,
) -> Result<ndarray::Array4<f32>> {
    check_size(frames, height, width, 3)?;
    Ok(Scene::new(kind, seed).render_colour(frames, height, width))
}

fn check_size(frames: usize, height: usize, width: usize, channels: usize) -> Result<()> {
    if frames == 0 || height == 0 || width == 0 {
        return Err(Error::param(
            "size",
            format!("a scene needs positive frames, height and width, got {frames} x {height} x {width}"),
        ));
    }
    if frames
        .saturating_mul(height)
        .saturating_mul(width)
        .saturating_mul(channels)
        > 1 << 31
    {
        return Err(Error::param("size", "the scene would exceed 2^31 samples"));
    }
    Ok(())
}
