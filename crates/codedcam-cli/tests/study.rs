//! End-to-end tests of `codedcam study`: outputs, the paper's findings on --quick runs of the built-in
//! scenes, resuming, and clean errors that leave earlier results alone.

use std::collections::HashMap;
use std::path::Path;
mod common;
use common::{codedcam, ok, p};
use std::process::Output;

/// A clean error (exit 2, no panic) whose message contains `needle`.
fn assert_error(o: &Output, needle: &str) {
    common::assert_error(o, &[needle]);
}

/// The CSV as a header and records.
fn read_csv(path: &Path) -> (Vec<String>, Vec<HashMap<String, String>>) {
    let mut rd = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    let rows = rd
        .records()
        .map(|r| {
            let r = r.unwrap();
            header
                .iter()
                .cloned()
                .zip(r.iter().map(String::from))
                .collect()
        })
        .collect();
    (header, rows)
}

fn num(r: &HashMap<String, String>, k: &str) -> f64 {
    r[k].parse().unwrap()
}

/// Mean of `metric` over scenes for each value of the key columns.
fn means(
    rows: &[HashMap<String, String>],
    keys: &[&str],
    metric: &str,
) -> HashMap<Vec<String>, f64> {
    let mut acc: HashMap<Vec<String>, (f64, usize)> = HashMap::new();
    for r in rows {
        let k: Vec<String> = keys.iter().map(|k| r[*k].clone()).collect();
        let e = acc.entry(k).or_insert((0.0, 0));
        e.0 += num(r, metric);
        e.1 += 1;
    }
    acc.into_iter()
        .map(|(k, (s, n))| (k, s / n as f64))
        .collect()
}

#[test]
fn bump_length_quick_writes_its_outputs_and_noise_favours_longer_bumps() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bl");
    ok(&codedcam(&[
        "study",
        "bump-length",
        "--quick",
        "-o",
        p(&out),
    ]));
    for f in [
        "results.csv",
        "results.md",
        "config.toml",
        "psnr.png",
        "montage.png",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let (header, rows) = read_csv(&out.join("results.csv"));
    for c in ["scene", "bump", "sigma", "psnr", "ssim"] {
        assert!(header.iter().any(|h| h == c), "no column {c}");
    }
    let cfg = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(cfg.contains("bumps = [1, 2, 4, 6]"), "{cfg}");
    assert_eq!(rows.len(), 2 * 4 * 2);
    assert!(rows
        .iter()
        .all(|r| num(r, "psnr").is_finite() && num(r, "ssim") <= 1.0));
    let m = means(&rows, &["bump", "sigma"], "psnr");
    let best = |sigma: &str| {
        [1, 2, 4, 6]
            .into_iter()
            .max_by(|a, b| {
                let va = m[&vec![a.to_string(), sigma.to_string()]];
                let vb = m[&vec![b.to_string(), sigma.to_string()]];
                va.total_cmp(&vb)
            })
            .unwrap()
    };
    let (b0, b40) = (best("0.0"), best("40.0"));
    assert!(
        b40 > b0,
        "best bump at sigma 40 ({b40}) should exceed that at sigma 0 ({b0})"
    );
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert_eq!(md.matches("**").count(), 4, "{md}"); // one bold value per sigma column
    assert!(md.contains(&format!("| {b40} |")));

    // The written configuration repeats the run exactly (up to timings).
    let again = dir.path().join("again");
    let o = codedcam(&[
        "study",
        "bump-length",
        "--config",
        p(&out.join("config.toml")),
        "-o",
        p(&again),
    ]);
    ok(&o);
    let (_, rows2) = read_csv(&again.join("results.csv"));
    assert_eq!(rows.len(), rows2.len());
    for (a, b) in rows.iter().zip(&rows2) {
        for k in ["scene", "bump", "sigma", "psnr", "ssim", "rmse"] {
            assert_eq!(a[k], b[k], "{k}");
        }
    }
}

#[test]
fn an_interrupted_run_resumes_without_redoing_finished_cells() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bl");
    ok(&codedcam(&[
        "study",
        "bump-length",
        "--quick",
        "-o",
        p(&out),
    ]));
    let csv_path = out.join("results.csv");
    let full = std::fs::read_to_string(&csv_path).unwrap();
    let lines: Vec<&str> = full.lines().collect();
    // Keep the header and 10 rows, then a half-written row, as after a kill; mark the kept rows so a redo
    // would show.
    let mut cut: Vec<String> = vec![lines[0].to_string()];
    for l in &lines[1..11] {
        let mut f: Vec<String> = l.split(',').map(String::from).collect();
        let last = f.len() - 1;
        f[last] = "12345".into(); // the seconds column
        cut.push(f.join(","));
    }
    let text = cut.join("\n") + "\nmix-100,6,0";
    std::fs::write(&csv_path, text).unwrap();
    let o = codedcam(&["study", "bump-length", "--quick", "-o", p(&out)]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("10 rows done, 6 to run"));
    let (_, rows) = read_csv(&csv_path);
    assert_eq!(rows.len(), 16);
    assert_eq!(
        rows.iter().filter(|r| num(r, "seconds") == 12345.0).count(),
        10
    );
    let keys: std::collections::HashSet<_> = rows
        .iter()
        .map(|r| (r["scene"].clone(), r["bump"].clone(), r["sigma"].clone()))
        .collect();
    assert_eq!(keys.len(), 16);
}

#[test]
fn sampling_quick_coded_sampling_beats_global_and_pixel_wise_learned_is_best() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    ok(&codedcam(&["study", "sampling", "--quick", "-o", p(&out)]));
    assert!(out.join("montage.png").is_file() && out.join("results.md").is_file());
    let (header, rows) = read_csv(&out.join("results.csv"));
    for c in ["scene", "shutter", "dictionary", "rmse", "ssim", "psnr"] {
        assert!(header.iter().any(|h| h == c), "no column {c}");
    }
    assert_eq!(rows.len(), 2 * 24);
    let m = means(&rows, &["shutter", "dictionary"], "rmse");
    let get = |s: &str, d: &str| m[&vec![s.to_string(), d.to_string()]];
    for d in ["dct", "haar", "learned", "random"] {
        let best_coded = ["coded-rolling", "grid", "pixel-bump"]
            .iter()
            .map(|s| get(s, d))
            .fold(f64::INFINITY, f64::min);
        assert!(
            best_coded < get("global", d),
            "{d}: coded {best_coded} vs global {}",
            get("global", d)
        );
    }
    // Pixel-wise coding (pixel-bump) beats the global shutter with every structured dictionary (with the
    // random dictionary every shutter fails alike, so that comparison is left out; see the report).
    for d in ["dct", "haar", "learned"] {
        assert!(get("pixel-bump", d) < get("global", d), "{d}");
    }
    // The lowest RMSE of all 24 cells is a pixel-wise shutter with the learned dictionary.
    let (best, _) = m.iter().min_by(|a, b| a.1.total_cmp(b.1)).unwrap();
    assert_eq!(best[1], "learned");
    assert!(best[0] == "pixel-bump" || best[0] == "grid", "{best:?}");
}

#[test]
fn bad_names_configs_and_short_videos_are_clean_errors_that_keep_earlier_results() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    assert_error(
        &codedcam(&["study", "fancy", "-o", p(&out)]),
        "unknown study 'fancy'",
    );
    assert!(!out.exists());

    ok(&codedcam(&[
        "study",
        "bump-length",
        "--quick",
        "-o",
        p(&out),
    ]));
    let before = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let broken = dir.path().join("broken.toml");
    std::fs::write(&broken, "study = \"bump-length\"\nquick = tru\n").unwrap();
    assert_error(
        &codedcam(&[
            "study",
            "bump-length",
            "--config",
            p(&broken),
            "-o",
            p(&out),
        ]),
        "not a valid study configuration",
    );
    let cfg = std::fs::read_to_string(out.join("config.toml")).unwrap();
    let other = dir.path().join("other.toml");
    std::fs::write(
        &other,
        cfg.replace("sigmas = [0.0, 40.0]", "sigmas = [0.0, 8.0]"),
    )
    .unwrap();
    assert_error(
        &codedcam(&["study", "bump-length", "--config", p(&other), "-o", p(&out)]),
        "another configuration",
    );
    std::fs::write(
        &other,
        cfg.replace("bumps = [1, 2, 4, 6]", "bumps = [1, 12]"),
    )
    .unwrap();
    assert_error(
        &codedcam(&["study", "bump-length", "--config", p(&other), "-o", p(&out)]),
        "bump length 12",
    );
    assert_error(
        &codedcam(&[
            "study",
            "sampling",
            "--config",
            p(&out.join("config.toml")),
            "-o",
            p(&out),
        ]),
        "not 'sampling'",
    );
    let short = dir.path().join("short.npy");
    codedcam_io::save_npy(&short, &ndarray::Array3::<f32>::zeros((5, 32, 32))).unwrap();
    assert_error(
        &codedcam(&["study", "bump-length", "--quick", p(&short), "-o", p(&out)]),
        "too short",
    );
    assert_eq!(
        std::fs::read_to_string(out.join("results.csv")).unwrap(),
        before
    );
}

#[test]
#[ignore = "needs ../shared/data"]
fn shared_benchmark_videos_run_under_their_folder_names() {
    let root = std::env::var("CODEDCAM_SHARED")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| {
            Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared")).to_path_buf()
        });
    let drop = root.join("data/sci-benchmark/drop/orig.npy");
    if !drop.is_file() {
        println!("skipping: {} is absent", drop.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let first = dir.path().join("first");
    ok(&codedcam(&[
        "study",
        "bump-length",
        "--quick",
        "-o",
        p(&first),
    ]));
    let cfg = std::fs::read_to_string(first.join("config.toml"))
        .unwrap()
        .replace("bumps = [1, 2, 4, 6]", "bumps = [2]")
        .replace("sigmas = [0.0, 40.0]", "sigmas = [0.0]");
    let cfg_path = dir.path().join("one.toml");
    std::fs::write(&cfg_path, cfg).unwrap();
    let out = dir.path().join("drop");
    ok(&codedcam(&[
        "study",
        "bump-length",
        "--config",
        p(&cfg_path),
        p(&drop),
        "-o",
        p(&out),
    ]));
    let (_, rows) = read_csv(&out.join("results.csv"));
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["scene"], "drop");
    assert!(num(&rows[0], "psnr") > 15.0, "{}", rows[0]["psnr"]);
    let written = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(written.contains("orig.npy"), "{written}");
}

/// The rows of one `study NAME --quick` run, after checking what every study promises: its files, the CSV
/// header, a `--config DIR/config.toml` run that repeats it exactly (up to timings), and a resume after an
/// interruption that keeps the finished rows (marked here) and the trained dictionaries (`dicts/`).
fn quick_run_round_trip_and_resume(
    study: &str,
    files: &[&str],
    keys: &[&str],
    metrics: &[&str],
) -> (tempfile::TempDir, Vec<HashMap<String, String>>) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a");
    ok(&codedcam(&["study", study, "--quick", "-o", p(&out)]));
    for f in ["results.csv", "results.md", "config.toml"]
        .iter()
        .chain(files)
    {
        assert!(out.join(f).is_file(), "{study}: missing {f}");
    }
    let csv_path = out.join("results.csv");
    let (header, rows) = read_csv(&csv_path);
    let want: Vec<&str> = keys
        .iter()
        .chain(metrics)
        .chain(&["seconds"])
        .copied()
        .collect();
    assert_eq!(header, want, "{study}: CSV header");
    assert!(rows.len() >= 3, "{study}: {} rows", rows.len());

    let again = dir.path().join("b");
    ok(&codedcam(&[
        "study",
        study,
        "--config",
        p(&out.join("config.toml")),
        "-o",
        p(&again),
    ]));
    let (_, rows2) = read_csv(&again.join("results.csv"));
    assert_eq!(rows.len(), rows2.len());
    for (a, b) in rows.iter().zip(&rows2) {
        for k in keys.iter().chain(metrics) {
            assert_eq!(a[*k], b[*k], "{study}: {k} differs after the round trip");
        }
    }

    let dicts = |d: &Path| -> Vec<(std::path::PathBuf, std::time::SystemTime)> {
        let mut v: Vec<_> = std::fs::read_dir(d.join("dicts"))
            .map(|it| {
                it.map(|e| {
                    let e = e.unwrap();
                    (e.path(), e.metadata().unwrap().modified().unwrap())
                })
                .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    };
    let trained = dicts(&out);
    let text = std::fs::read_to_string(&csv_path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let seconds = header.iter().position(|h| h == "seconds").unwrap();
    let kept = rows.len() / 2;
    let mut cut = vec![lines[0].to_string()];
    for l in &lines[1..=kept] {
        let mut f: Vec<String> = l.split(',').map(String::from).collect();
        f[seconds] = "12345".into();
        cut.push(f.join(","));
    }
    std::fs::write(&csv_path, cut.join("\n") + "\n" + &lines[kept + 1][..5]).unwrap();
    let o = codedcam(&["study", study, "--quick", "-o", p(&out)]);
    ok(&o);
    let msg = format!("{kept} rows done, {} to run", rows.len() - kept);
    assert!(
        common::stderr(&o).contains(&msg),
        "{study}: {}",
        common::stderr(&o)
    );
    let (_, resumed) = read_csv(&csv_path);
    assert_eq!(resumed.len(), rows.len());
    assert_eq!(
        resumed
            .iter()
            .filter(|r| num(r, "seconds") == 12345.0)
            .count(),
        kept
    );
    let unique: std::collections::HashSet<Vec<&String>> = resumed
        .iter()
        .map(|r| keys.iter().map(|k| &r[*k]).collect())
        .collect();
    assert_eq!(unique.len(), rows.len());
    assert_eq!(dicts(&out), trained, "{study}: dictionaries trained again");
    (dir, rows)
}

/// Means of `metric` keyed by the values of `keys`, for lookups by string.
fn lookup(
    rows: &[HashMap<String, String>],
    keys: &[&str],
    metric: &str,
) -> impl Fn(&[&str]) -> f64 + use<> {
    let m = means(rows, keys, metric);
    move |k: &[&str]| {
        let k: Vec<String> = k.iter().map(|s| s.to_string()).collect();
        *m.get(&k).unwrap_or_else(|| panic!("no cell {k:?}"))
    }
}

#[test]
fn dictionary_quick_learned_keeps_improving_and_beats_random_while_analytic_bases_do_not() {
    let (_dir, rows) = quick_run_round_trip_and_resume(
        "dictionary",
        &["psnr.png", "montage.png", "dicts/learned-K800.npy"],
        &["scene", "dictionary", "atoms"],
        &["psnr", "ssim", "rmse"],
    );
    assert_eq!(rows.len(), 3 * 4 - 1); // no Haar of 800 > 441 atoms
    let psnr = lookup(&rows, &["dictionary", "atoms"], "psnr");
    for k in ["50", "200", "800"] {
        assert!(
            psnr(&["learned", k]) > psnr(&["random", k]) + 5.0,
            "K = {k}"
        );
    }
    assert!(psnr(&["learned", "800"]) > psnr(&["learned", "50"]));
    assert!(psnr(&["dct", "800"]) < psnr(&["dct", "50"]));
    assert!(psnr(&["haar", "200"]) < psnr(&["haar", "50"]));
    for d in ["dct", "haar", "random"] {
        assert!(psnr(&["learned", "200"]) > psnr(&[d, "200"]), "{d}");
    }
}

#[test]
fn patch_size_quick_trains_one_dictionary_per_size_and_small_patches_lose() {
    let (_dir, rows) = quick_run_round_trip_and_resume(
        "patch-size",
        &[
            "psnr.png",
            "seconds.png",
            "montage.png",
            "dicts/learned-M3.npy",
            "dicts/learned-M7.npy",
        ],
        &["scene", "patch"],
        &["atoms", "psnr", "ssim", "rmse"],
    );
    let psnr = lookup(&rows, &["patch"], "psnr");
    assert!(psnr(&["7"]) > psnr(&["3"]) + 1.0);
    let atoms = lookup(&rows, &["patch"], "atoms");
    assert_eq!((atoms(&["3"]), atoms(&["7"])), (162.0, 400.0));
}

#[test]
fn noise_quick_rmse_grows_and_ssim_falls_with_sigma_and_pixel_bump_beats_global() {
    let (_dir, rows) = quick_run_round_trip_and_resume(
        "noise",
        &["read-rmse.png", "photon-ssim.png", "montage.png"],
        &["scene", "noise", "sigma", "shutter"],
        &["rmse", "ssim", "psnr"],
    );
    assert_eq!(rows.len(), 2 * 3 * 2);
    let rmse = lookup(&rows, &["noise", "sigma", "shutter"], "rmse");
    let ssim = lookup(&rows, &["noise", "sigma", "shutter"], "ssim");
    for noise in ["read", "photon"] {
        let r = |s| rmse(&[noise, s, "pixel-bump"]);
        let q = |s| ssim(&[noise, s, "pixel-bump"]);
        // Between σ = 0.001 and 0.02 the noise is far below the reconstruction's own error (about 0.07 here),
        // so the two RMSEs may swap by chance (photon noise: 0.06627 and 0.06605 with the shipped
        // dictionary); they must stay within 0.002 of each other and both well below σ = 0.2.
        assert!(r("0.02") > r("0.001") - 0.002, "{noise}");
        assert!(
            r("0.001") < r("0.2") - 0.02 && r("0.02") < r("0.2") - 0.02,
            "{noise}"
        );
        assert!(q("0.001") > q("0.02") && q("0.02") > q("0.2"), "{noise}");
        for s in ["0.001", "0.02", "0.2"] {
            assert!(r(s) < rmse(&[noise, s, "global"]), "{noise} {s}");
        }
    }
}

#[test]
fn methods_quick_omp_beats_thin_out_and_a_gain_without_built_in_dictionary_trains_one() {
    let (dir, rows) = quick_run_round_trip_and_resume(
        "methods",
        &["psnr.png", "montage.png"],
        &["scene", "method", "gain"],
        &["psnr", "ssim", "rmse"],
    );
    assert_eq!(rows.len(), 2 * 5);
    let psnr = lookup(&rows, &["method", "gain"], "psnr");
    assert!(psnr(&["omp", "9"]) > psnr(&["thin-out", "9"]));

    // T = 8 has no built-in dictionary: the study trains one (and says so).
    let cfg = std::fs::read_to_string(dir.path().join("a/config.toml"))
        .unwrap()
        .replace("gains = [9, 18]", "gains = [8]")
        .replace(
            "methods = [\"omp\", \"gap-tv\", \"flexible-voxels\", \"p2c2\", \"thin-out\"]",
            "methods = [\"omp\"]",
        );
    assert!(
        cfg.contains("gains = [8]") && cfg.contains("methods = [\"omp\"]"),
        "{cfg}"
    );
    let cfg_path = dir.path().join("t8.toml");
    std::fs::write(&cfg_path, cfg).unwrap();
    let out = dir.path().join("t8");
    ok(&codedcam(&[
        "study",
        "methods",
        "--config",
        p(&cfg_path),
        "-o",
        p(&out),
    ]));
    assert!(out.join("dicts/learned-T8.npy").is_file());
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(
        md.contains("T = 8: trained by the study, 300 atoms"),
        "{md}"
    );
}

#[test]
fn new_studies_reject_bad_configs_and_short_videos_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    ok(&codedcam(&[
        "study",
        "patch-size",
        "--quick",
        "-o",
        p(&out),
    ]));
    let before = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let trained = std::fs::read(out.join("dicts/learned-M5.npy")).unwrap();
    let cfg = std::fs::read_to_string(out.join("config.toml")).unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, cfg.replace("patches = [3, 5, 7]", "patches = [0, 5]")).unwrap();
    assert_error(
        &codedcam(&["study", "patch-size", "--config", p(&bad), "-o", p(&out)]),
        "[patch_size] configuration",
    );
    std::fs::write(&bad, cfg.replace("samples = 2000", "samples = 100")).unwrap();
    assert_error(
        &codedcam(&["study", "patch-size", "--config", p(&bad), "-o", p(&out)]),
        "learn.samples",
    );
    std::fs::write(&bad, cfg.replace("[patch_size]", "[noise]")).unwrap();
    assert_error(
        &codedcam(&["study", "patch-size", "--config", p(&bad), "-o", p(&out)]),
        "not a valid study configuration",
    );
    std::fs::write(
        &bad,
        cfg.replace("study = \"patch-size\"", "study = \"noise\""),
    )
    .unwrap();
    assert_error(
        &codedcam(&["study", "noise", "--config", p(&bad), "-o", p(&out)]),
        "lacks its [noise] section",
    );
    let short = dir.path().join("short.npy");
    codedcam_io::save_npy(&short, &ndarray::Array3::<f32>::zeros((12, 32, 32))).unwrap();
    let o = codedcam(&["study", "methods", "--quick", p(&short), "-o", p(&out)]);
    common::assert_error(&o, &["too short", "short.npy", "18 frames"]);
    let small = dir.path().join("small.npy");
    codedcam_io::save_npy(&small, &ndarray::Array3::<f32>::zeros((9, 6, 6))).unwrap();
    assert_error(
        &codedcam(&["study", "patch-size", "--quick", p(&small), "-o", p(&out)]),
        "7 x 7",
    );
    assert_eq!(
        std::fs::read_to_string(out.join("results.csv")).unwrap(),
        before
    );
    assert_eq!(
        std::fs::read(out.join("dicts/learned-M5.npy")).unwrap(),
        trained
    );
}
