//! PSNR / SSIM of the comparison baselines on a built-in scene.
//!
//! `cargo run --release -p codedcam --example baselines_psnr -- [scene] [T...]` (default: `mix 9 18`, 128 × 128,
//! seed 0). Thin-out and flexible voxels use their own masks (thin-out 3 × 3, or 2 × 2 when T < 9; grid with the default block);
//! P2C2 uses a Bernoulli(0.5) mask (seed 1) and is reported after Stage A and after the B–C rounds.

use codedcam::baseline::{flexible_voxels, p2c2, thin_out};
use codedcam::metric::evaluate;
use codedcam::scene::{render, SceneKind};
use codedcam::sensing::CodedExposure;
use codedcam::shutter::{Grid, Shutter};
use std::time::Instant;

fn main() -> codedcam::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let kind: SceneKind = args.first().map_or(Ok(SceneKind::Mix), |s| s.parse())?;
    let ts: Vec<usize> = if args.len() > 1 {
        args[1..].iter().filter_map(|s| s.parse().ok()).collect()
    } else {
        vec![9, 18]
    };
    let (h, w) = (128, 128);
    for t in ts {
        let video = render(kind, 0, t, h, w)?;
        let report =
            |name: &str, est: &codedcam::video::Video, secs: Option<f64>| -> codedcam::Result<()> {
                let e = evaluate(video.view(), est.view())?;
                println!(
                    "{:>10} T={t:<3} {name:<28} PSNR {:6.2} dB  SSIM {:.4}  {}",
                    kind.name(),
                    e.psnr,
                    e.ssim,
                    secs.map_or(String::new(), |s| format!("({s:.2} s)"))
                );
                Ok(())
            };
        // thin-out 3 x 3 (2 x 2 when T < 9)
        let k = if t >= 9 { 3 } else { 2 };
        let thin = thin_out::ThinOut {
            frames: t,
            factor_y: k,
            factor_x: k,
        };
        let op = CodedExposure::from_binary(&thin.generate(h, w, 0)?)?;
        let coded = op.apply(video.view())?;
        let now = Instant::now();
        let (est, _) = thin_out::reconstruct(&op, coded.view(), &Default::default())?;
        report(
            &format!("thin-out {k}x{k}"),
            &est,
            Some(now.elapsed().as_secs_f64()),
        )?;
        // flexible voxels on the grid shutter
        let grid = Grid {
            frames: t,
            block: Grid::default_block(t),
        };
        let op = CodedExposure::from_binary(&grid.generate(h, w, 0)?)?;
        let coded = op.apply(video.view())?;
        let now = Instant::now();
        let (est, info) = flexible_voxels::reconstruct(&op, coded.view(), &Default::default())?;
        let secs = now.elapsed().as_secs_f64();
        let hist: Vec<String> = info
            .interpretations
            .iter()
            .map(|&n| format!("n={n}:{}", info.pixels_with(n)))
            .collect();
        report(
            &format!("flexible-voxels b={}", grid.block),
            &est,
            Some(secs),
        )?;
        println!("{:>10}        labels {}", "", hist.join(" "));
        // P2C2 on a Bernoulli(0.5) mask
        let mask = p2c2::random_binary_mask(t, h, w, 0.5, 1)?;
        let op = CodedExposure::from_binary(&mask)?;
        let coded = op.apply(video.view())?;
        let now = Instant::now();
        let (est, info) = p2c2::reconstruct(&op, coded.view(), &Default::default())?;
        let secs = now.elapsed().as_secs_f64();
        report("p2c2 stage A (without Ω)", &info.stage_a, None)?;
        report("p2c2 (3 B–C rounds)", &est, Some(secs))?;
    }
    Ok(())
}
