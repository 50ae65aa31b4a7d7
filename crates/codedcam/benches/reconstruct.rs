//! `cargo bench -p codedcam --bench reconstruct [-- --quick] [--threads N] [--sample N] [--checksum]`
//!
//! Runs the patch-sparse reconstruction on the synthetic 450×300, T = 36, K = 10 000 case (or the quick
//! variant) and prints patches/s, total time, correlation GFLOP/s and the fraction of the reference peak.
//! With `--sample N` it also writes N explicit patch systems (`A_p`, `I_p`) as .npy files into a temporary
//! folder (printed) for `benches/omp_reference.py`. With `--checksum` it first prints a hash of the bits of the
//! reconstructed video (to check that kernels, thread counts and changes leave the result unchanged).

use codedcam::solve::bench::{reconstruct_case, sample_systems, BenchCase, REFERENCE_PEAK_GFLOPS};
use npyz::WriterBuilder;
use std::io::Write;

fn write_npy(path: &std::path::Path, shape: &[u64], data: &[f32]) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(&mut f)
        .begin_nd()?;
    w.extend(data.iter().copied())?;
    w.finish()?;
    f.flush()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse::<usize>().ok())
    };
    let mut case = if quick {
        BenchCase::quick()
    } else {
        BenchCase::paper()
    };
    case.params.threads = value("--threads");
    if let Some(b) = value("--bump") {
        case.bump = b;
    }
    if let Some(v) = value("--width") {
        case.width = v;
    }
    if let Some(v) = value("--height") {
        case.height = v;
    }
    if let Some(v) = value("--frames") {
        case.frames = v;
    }
    if let Some(k) = value("--atoms") {
        case.atoms = k;
    }
    if let Some(n) = value("--sample") {
        let dir = tempfile::Builder::new()
            .prefix("codedcam-omp-sample")
            .tempdir()
            .expect("temp dir")
            .keep();
        let systems = sample_systems(&case, n).expect("sample");
        let (rows, cols) = systems[0].0.dim();
        let mut a = Vec::with_capacity(systems.len() * rows * cols);
        let mut y = Vec::with_capacity(systems.len() * rows);
        for (ap, ip) in &systems {
            a.extend(ap.iter().copied());
            y.extend(ip.iter().copied());
        }
        let s = systems.len() as u64;
        write_npy(&dir.join("A.npy"), &[s, rows as u64, cols as u64], &a).expect("write A");
        write_npy(&dir.join("y.npy"), &[s, rows as u64], &y).expect("write y");
        println!("sample: {} systems written to {}", s, dir.display());
    }
    if args.iter().any(|a| a == "--checksum") {
        // FNV-1a over the bits of the reconstructed video, to compare kernels and thread counts.
        let (mask, dict, coded) = case.build().expect("case");
        let op = codedcam::sensing::CodedExposure::new(mask).expect("mask");
        let (video, _) = codedcam::solve::patch_sparse::reconstruct(
            &op,
            coded.view(),
            &dict,
            &case.params,
            None,
        )
        .expect("reconstruct");
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        for v in video.iter() {
            h = (h ^ v.to_bits() as u64).wrapping_mul(0x0100_0000_01b3);
        }
        println!("checksum {h:016x}");
    }
    let (r, info) = reconstruct_case(&case, None).expect("reconstruct");
    println!(
        "case {}x{} T={} K={} M={} bump={} stride={} sparsity={}  sensing {:?}",
        case.width,
        case.height,
        case.frames,
        case.atoms,
        case.patch,
        case.bump,
        case.params.stride,
        case.params.rule.max_atoms().unwrap_or(0),
        info.sensing
    );
    println!(
        "patches {}  time {:.3} s (setup {:.2} s)  {:.0} patches/s  mean atoms {:.2}",
        r.patches, r.seconds, r.setup_seconds, r.patches_per_second, r.mean_atoms
    );
    println!(
        "correlations {:.3} TFLOP  {:.1} GFLOP/s  = {:.1} % of the {} GFLOP/s reference peak",
        r.correlation_flops / 1e12,
        r.gflops,
        100.0 * r.fraction_of_peak,
        REFERENCE_PEAK_GFLOPS
    );
}
