//! The HTML report (`codedcam report`, `--report` on demo, reconstruct and study): a self-contained page whose
//! every image is inline and decodes, whose strings are escaped, with the error panel only where a truth
//! exists; bad input is refused with exit 2 and nothing written.

use base64::Engine;
use std::path::Path;
mod common;
use common::{assert_error, codedcam, ok, p};

/// Every `<img ...>` tag of a page.
fn img_tags(html: &str) -> Vec<&str> {
    let mut tags = vec![];
    let mut rest = html;
    while let Some(i) = rest.find("<img") {
        let end = rest[i..].find('>').expect("an <img> tag ends") + i;
        tags.push(&rest[i..=end]);
        rest = &rest[end..];
    }
    tags
}

/// Decodes the data: URI of every image with the `image` crate; returns (format, width, height) of each.
fn decode_images(html: &str) -> Vec<(image::ImageFormat, u32, u32)> {
    img_tags(html)
        .iter()
        .map(|tag| {
            let src = tag
                .split("src=\"")
                .nth(1)
                .and_then(|s| s.split('"').next())
                .unwrap_or_else(|| panic!("an <img> without src: {}", &tag[..tag.len().min(80)]));
            let (mime, b64) = src
                .strip_prefix("data:")
                .and_then(|s| s.split_once(";base64,"))
                .unwrap_or_else(|| panic!("not a data: URI: {}", &src[..src.len().min(80)]));
            let bytes = base64::engine::general_purpose::STANDARD
                .decode(b64)
                .expect("valid base64");
            let format = image::guess_format(&bytes).expect("a known image format");
            assert!(
                matches!(
                    (mime, format),
                    ("image/png", image::ImageFormat::Png) | ("image/gif", image::ImageFormat::Gif)
                ),
                "{mime} holds {format:?}"
            );
            let img = image::load_from_memory(&bytes).expect("the image decodes");
            (format, img.width(), img.height())
        })
        .collect()
}

/// Nothing in the page is fetched: no scripts, no style sheets or fonts, no remote sources.
fn assert_self_contained(html: &str) {
    for bad in [
        "<script",
        "<link rel=\"stylesheet\"",
        "@import",
        "url(",
        "src=\"http",
        "href=\"http",
        "<iframe",
    ] {
        assert!(!html.contains(bad), "the page holds {bad}");
    }
    assert!(html.starts_with("<!DOCTYPE html>") && html.trim_end().ends_with("</html>"));
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn demo_report_shows_truth_estimate_and_error_and_matches_report_dir() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    ok(&codedcam(&[
        "demo",
        "--size",
        "32",
        "--frames",
        "9",
        "-o",
        p(&out),
        "--report",
    ]));
    let html = read(&out.join("report.html"));
    assert_self_contained(&html);
    let images = decode_images(&html);
    // Two animations (OMP, GAP-TV: truth, estimate, error side by side) and the six shutters' coded images.
    let gifs: Vec<_> = images
        .iter()
        .filter(|i| i.0 == image::ImageFormat::Gif)
        .collect();
    assert_eq!(gifs.len(), 2, "{images:?}");
    for g in &gifs {
        assert_eq!(
            (g.1, g.2),
            (3 * 32 + 2 * 2, 32),
            "three panels side by side"
        );
    }
    assert_eq!(images.len(), 2 + 6, "{images:?}");
    assert_eq!(html.matches("|estimate − truth|").count(), 2);
    assert_eq!(html.matches("<svg").count(), 2, "the PSNR and SSIM plots");
    assert!(html.contains("PSNR per frame") && html.contains("SSIM per frame"));
    // The record: the command line, and per-frame metrics that agree with the page's table.
    let rec: serde_json::Value = serde_json::from_str(&read(&out.join("run.json"))).unwrap();
    assert_eq!(rec["command"], "demo");
    assert!(rec["argv"]
        .as_array()
        .unwrap()
        .iter()
        .any(|a| a == "--report"));
    let videos = rec["videos"].as_array().unwrap();
    assert_eq!(videos.len(), 2);
    for v in videos {
        let m = v["metrics"].as_array().unwrap();
        assert_eq!(m.len(), 9);
        let mean = m.iter().map(|f| f["psnr"].as_f64().unwrap()).sum::<f64>() / 9.0;
        assert!(
            html.contains(&format!("<td>{mean:.2}</td>")),
            "mean PSNR {mean:.2}"
        );
    }
    assert_eq!(rec["timings"].as_array().unwrap().len(), 2);
    // `codedcam report DIR` later gives the same page as --report in the run.
    let again = dir.path().join("again.html");
    ok(&codedcam(&["report", p(&out), "-o", p(&again)]));
    assert_eq!(read(&again), html);
}

/// A pixel-bump capture of a small scene: (mask, coded).
fn capture(dir: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let sim = dir.join("sim");
    ok(&codedcam(&[
        "simulate",
        "scene:mix:9x24x24",
        "--shutter",
        "pixel-bump",
        "--bump",
        "2",
        "-o",
        p(&sim),
    ]));
    (sim.join("mask.npy"), sim.join("coded.npy"))
}

#[test]
fn reconstruct_report_without_truth_leaves_the_error_panel_out() {
    let dir = tempfile::tempdir().unwrap();
    let (mask, coded) = capture(dir.path());
    let out = dir.path().join("est.npy");
    ok(&codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "--solver",
        "gap-tv",
        "-q",
        "-o",
        p(&out),
        "--report",
    ]));
    let html = read(&dir.path().join("est.report.html"));
    assert_self_contained(&html);
    let images = decode_images(&html);
    assert_eq!(
        images,
        [(image::ImageFormat::Gif, 24, 24)],
        "the estimate alone"
    );
    assert!(!html.contains("truth|"), "no error panel without a truth");
    assert!(!html.contains("<svg"), "no quality plots without a truth");
    assert!(html.contains("gap-tv") && html.contains("GAP-TV"));
    let rec: serde_json::Value =
        serde_json::from_str(&read(&dir.path().join("est.run.json"))).unwrap();
    assert_eq!(rec["videos"][0]["path"], "est.npy");
    assert!(rec["videos"][0]["truth"].is_null());
    // Without --report only the record is written; `report DIR` makes the page from it.
    let plain = dir.path().join("plain");
    std::fs::create_dir(&plain).unwrap();
    let out2 = plain.join("e.npy");
    ok(&codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "--solver",
        "gap-tv",
        "-q",
        "-o",
        p(&out2),
    ]));
    assert!(plain.join("e.run.json").is_file() && !plain.join("e.report.html").exists());
    ok(&codedcam(&["report", p(&plain)]));
    assert_eq!(decode_images(&read(&plain.join("report.html"))).len(), 1);
    // Two records in one folder: one section each, in name order; the page is replaced (codedcam wrote it).
    let out3 = plain.join("f.npy");
    ok(&codedcam(&[
        "reconstruct",
        p(&coded),
        "--mask",
        p(&mask),
        "-q",
        "-o",
        p(&out3),
    ]));
    ok(&codedcam(&["report", p(&plain)]));
    let both = read(&plain.join("report.html"));
    assert_eq!(decode_images(&both).len(), 2);
    assert_eq!(both.matches("<section>").count(), 2);
    let (e, f) = (
        both.find("e.run.json").unwrap(),
        both.find("f.run.json").unwrap(),
    );
    assert!(e < f);
    assert!(both.contains("OMP") && both.contains("GAP-TV"));
}

/// The first frame of the page's first inline GIF, as RGB.
fn first_gif_frame(html: &str) -> image::RgbImage {
    let tag = img_tags(html)[0];
    let b64 = tag
        .split(";base64,")
        .nth(1)
        .unwrap()
        .split('"')
        .next()
        .unwrap();
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(b64)
        .unwrap();
    image::load_from_memory(&bytes).unwrap().to_rgb8()
}

#[test]
fn colour_reconstruct_report_shows_the_colour_video_and_with_a_truth_its_scores() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    ok(&codedcam(&[
        "simulate",
        "scene:mix:9x24x24:2",
        "--bayer",
        "rggb",
        "--shutter",
        "pixel-bump",
        "--bump",
        "2",
        "-o",
        p(&sim),
    ]));
    let out = dir.path().join("rgb.npy");
    ok(&codedcam(&[
        "reconstruct",
        p(&sim.join("coded.npy")),
        "--mask",
        p(&sim.join("mask.npy")),
        "--bayer",
        "rggb",
        "--solver",
        "gap-tv",
        "-q",
        "-o",
        p(&out),
        "--report",
    ]));
    let html = read(&dir.path().join("rgb.report.html"));
    assert_self_contained(&html);
    assert_eq!(decode_images(&html), [(image::ImageFormat::Gif, 24, 24)]);
    let frame = first_gif_frame(&html);
    assert!(
        frame
            .pixels()
            .any(|p| p[0].abs_diff(p[1]) > 20 || p[1].abs_diff(p[2]) > 20),
        "the animation is in colour"
    );
    for shown in ["rggb", "joint", "malvar", "chroma factor"] {
        assert!(html.contains(shown), "the page names {shown}");
    }
    // The record with the truth added: `report` shows truth | estimate | error and the colour scores.
    let record = dir.path().join("rgb.run.json");
    let mut rec: serde_json::Value = serde_json::from_str(&read(&record)).unwrap();
    rec["videos"][0]["truth"] = "sim/truth.npy".into();
    std::fs::write(&record, rec.to_string()).unwrap();
    std::fs::remove_file(dir.path().join("rgb.report.html")).unwrap();
    ok(&codedcam(&["report", p(&record)]));
    let page = dir
        .path()
        .read_dir()
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "html"))
        .expect("a page");
    let html = read(&page);
    let gap = codedcam_io::gif::GAP as u32;
    assert_eq!(
        decode_images(&html),
        [(image::ImageFormat::Gif, 3 * 24 + 2 * gap, 24)]
    );
    assert!(html.contains("<svg") && html.contains("per channel"));
    let o = codedcam(&[
        "eval",
        "--colour",
        "--json",
        p(&sim.join("truth.npy")),
        p(&out),
    ]);
    ok(&o);
    let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let psnr = format!("Mean PSNR {:.2} dB", m["psnr"].as_f64().unwrap());
    assert!(html.contains(&psnr), "the caption gives {psnr}");
}

#[test]
fn every_string_from_records_and_files_is_escaped() {
    let dir = tempfile::tempdir().unwrap();
    let evil = "<script>alert('x')</script>";
    std::fs::write(
        dir.path().join("results.md"),
        format!("# Title {evil}\n\n| a | b |\n|---|---|\n| 1 | <img src=x onerror=alert(1)> |\n\n{evil}\n"),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("results.csv"),
        format!("name,value\n\"{evil}\",1.5\n"),
    )
    .unwrap();
    std::fs::write(dir.path().join("notes.toml"), format!("x = \"{evil}\"\n")).unwrap();
    let v = ndarray::Array3::from_shape_fn((3, 16, 16), |(t, y, x)| ((t + y + x) % 4) as f32 / 3.0);
    codedcam_io::save_npy(dir.path().join("v.npy"), &v).unwrap();
    let mut rec = codedcam_io::report::RunRecord::new("study", ["codedcam", "study", evil]);
    rec.param(evil, evil)
        .timing(evil, 1.0)
        .video(evil, "v.npy", None, None, None)
        .file(evil, "results.md")
        .file(evil, "results.csv")
        .file(evil, "notes.toml");
    rec.save(dir.path().join("run.json")).unwrap();
    ok(&codedcam(&["report", p(dir.path())]));
    let html = read(&dir.path().join("report.html"));
    assert_self_contained(&html);
    assert!(!html.contains("<script"), "a raw script tag");
    assert!(!html.contains("<img src=x"), "raw HTML from the Markdown");
    assert!(html.matches("&lt;script&gt;").count() >= 8);
    assert!(
        html.contains("<table>") && html.contains("<h4>"),
        "the Markdown is rendered"
    );
    assert_eq!(decode_images(&html).len(), 1);
}

#[test]
fn study_report_holds_its_tables_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("study");
    ok(&codedcam(&[
        "study",
        "bump-length",
        "--quick",
        "-o",
        p(&out),
        "--report",
    ]));
    let html = read(&out.join("report.html"));
    assert_self_contained(&html);
    let images = decode_images(&html);
    assert_eq!(images.len(), 2, "psnr.png and montage.png: {images:?}");
    assert!(images.iter().all(|i| i.0 == image::ImageFormat::Png));
    assert!(
        html.contains("Bump length × read noise"),
        "results.md rendered"
    );
    assert!(html.contains("<th>scene</th>"), "results.csv as a table");
    assert!(html.contains("[bump_length]"), "config.toml shown");
    let rec: serde_json::Value = serde_json::from_str(&read(&out.join("run.json"))).unwrap();
    assert_eq!(rec["command"], "study");
    assert_eq!(rec["parameters"][0]["value"], "bump-length");
}

#[test]
fn bad_input_exits_2_naming_it_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no-such-run");
    assert_error(&codedcam(&["report", p(&missing)]), &["DIR", "no-such-run"]);
    // A folder without a record.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    assert_error(
        &codedcam(&["report", p(&empty)]),
        &["empty", "no run record"],
    );
    assert_eq!(std::fs::read_dir(&empty).unwrap().count(), 0);
    // Not a record.
    let foreign = dir.path().join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("run.json"), "{\"mine\": true}").unwrap();
    assert_error(
        &codedcam(&["report", p(&foreign)]),
        &["run.json", "not a codedcam run record"],
    );
    // A record pointing outside its folder, or at a file that is missing.
    let outside = dir.path().join("outside");
    std::fs::create_dir(&outside).unwrap();
    let mut rec = codedcam_io::report::RunRecord::new("demo", ["codedcam"]);
    rec.video("x", "../secret.npy", None, None, None);
    rec.save(outside.join("run.json")).unwrap();
    assert_error(
        &codedcam(&["report", p(&outside)]),
        &["run.json", "../secret.npy"],
    );
    let mut rec = codedcam_io::report::RunRecord::new("demo", ["codedcam"]);
    rec.video("x", "gone.npy", None, None, None);
    rec.save(outside.join("run.json")).unwrap();
    assert_error(&codedcam(&["report", p(&outside)]), &["gone.npy"]);
    assert!(!outside.join("report.html").exists());
    // A user's report.html is not replaced; a user's NAME.run.json beside reconstruct's -o neither.
    let mut rec = codedcam_io::report::RunRecord::new("demo", ["codedcam"]);
    rec.param("a", 1);
    rec.save(outside.join("run.json")).unwrap();
    std::fs::write(outside.join("report.html"), "<p>my notes</p>").unwrap();
    assert_error(
        &codedcam(&["report", p(&outside)]),
        &["report.html", "did not write"],
    );
    assert_eq!(read(&outside.join("report.html")), "<p>my notes</p>");
    let (mask, coded) = capture(dir.path());
    std::fs::write(dir.path().join("est.run.json"), "my notes").unwrap();
    let est = dir.path().join("est.npy");
    assert_error(
        &codedcam(&[
            "reconstruct",
            p(&coded),
            "--mask",
            p(&mask),
            "--solver",
            "gap-tv",
            "-q",
            "-o",
            p(&est),
        ]),
        &["est.run.json", "did not write"],
    );
    assert!(!est.exists());
    assert_eq!(read(&dir.path().join("est.run.json")), "my notes");
}
