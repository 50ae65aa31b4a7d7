//! Tuning harness for the low-rank (DeSCI-class) solver on synthetic scenes only (never on the benchmark
//! scenes that figures are reported on): a CACTI shifting mask, T = 8, GAP-TV warm start, then PnP-GAP with
//! the low-rank prior on a schedule given as `grey:iterations,...`.
//!
//! `cargo run --release -p codedcam --example desci_tune -- SCHEDULE [STEP SEARCH REMATCH FRAMES SIZE]`
use codedcam::metric::psnr;
use codedcam::scene::{Scene, SceneKind};
use codedcam::sensing::CodedExposure;
use codedcam::solve::pnp::{self, PnpParams, Stage};
use codedcam::solve::prior::{LowRankDenoiser, LowRankParams};
use codedcam::solve::{gap_tv, GapTvParams};
use rand::{Rng, SeedableRng};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sched: Vec<Stage> = args
        .get(1)
        .map(|s| s.as_str())
        .unwrap_or("25:10,12:10,6:10,3:10")
        .split(',')
        .map(|p| {
            let (g, i) = p.split_once(':').unwrap();
            Stage {
                sigma: g.parse::<f32>().unwrap() / 255.0,
                iterations: i.parse().unwrap(),
            }
        })
        .collect();
    let num = |i: usize, d: usize| args.get(i).map(|s| s.parse().unwrap()).unwrap_or(d);
    let prm = LowRankParams {
        step: num(2, 4),
        search: num(3, 10),
        rematch: num(4, 4),
        frames: num(5, 7),
        ..Default::default()
    };
    let size = num(6, 128);
    let (t, h, w) = (8usize, size, size);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    let base: Vec<u8> = (0..h * (w + t))
        .map(|_| rng.random::<bool>() as u8)
        .collect();
    let mask = ndarray::Array3::from_shape_fn((t, h, w), |(k, y, x)| base[y * (w + t) + x + t - k]);
    let op = CodedExposure::from_binary(&mask).unwrap();
    let (mut s_tv, mut s_lr, mut time) = (0.0, 0.0, 0.0);
    let kinds = [
        SceneKind::Mix,
        SceneKind::Occlusion,
        SceneKind::Deform,
        SceneKind::Zoom,
    ];
    for (i, kind) in kinds.iter().enumerate() {
        let truth = Scene::new(*kind, 1000 + i as u64).render(t, h, w);
        let y = op.apply(truth.view()).unwrap();
        let (tv, _) = gap_tv::reconstruct(&op, y.view(), &GapTvParams::default(), None).unwrap();
        let t0 = Instant::now();
        let mut d = LowRankDenoiser::new(prm.clone()).unwrap();
        let p = PnpParams {
            stages: sched.clone(),
            ..Default::default()
        };
        let (x, _) = pnp::reconstruct(&op, y.view(), &mut d, &p, Some(tv.view()), None).unwrap();
        let dt = t0.elapsed().as_secs_f64();
        let a = psnr(truth.view(), tv.view()).unwrap().mean;
        let b = psnr(truth.view(), x.view()).unwrap().mean;
        println!(
            "{:10} gap-tv {a:.2} dB  lowrank {b:.2} dB  {dt:.1} s",
            kind.name()
        );
        s_tv += a;
        s_lr += b;
        time += dt;
    }
    let n = kinds.len() as f64;
    println!(
        "mean gap-tv {:.2} lowrank {:.2} (+{:.2}) time {:.1} s",
        s_tv / n,
        s_lr / n,
        (s_lr - s_tv) / n,
        time / n
    );
}
