//! `codedcam report`: one self-contained HTML page from the run records of demo, reconstruct and study; and
//! the helpers those commands use to write their record (and, with `--report`, the page) with their outputs.

use crate::out::outln;
use anyhow::{Context, Result};
use clap::Args;
use codedcam_io::report::{self, RunRecord};
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// A folder written by `demo` or `study`, a folder holding `reconstruct` outputs (their NAME.run.json
    /// records), or one run record (run.json / NAME.run.json)
    #[arg(value_name = "DIR")]
    path: PathBuf,
    /// The HTML file to write [default: DIR/report.html; NAME.report.html beside a record NAME.run.json]
    #[arg(short, long, value_name = "FILE.html")]
    output: Option<PathBuf>,
}

pub fn run(a: ReportArgs) -> Result<()> {
    let records =
        report::find_records(&a.path).with_context(|| format!("DIR {}", a.path.display()))?;
    let target = match &a.output {
        Some(o) => o.clone(),
        None => {
            let t = default_output(&a.path);
            report::check_replaceable(&t)
                .with_context(|| format!("the default output {} (-o)", t.display()))?;
            t
        }
    };
    let out = super::Output::file(&target, "-o")?;
    let need =
        report::working_set(&records).with_context(|| format!("DIR {}", a.path.display()))?;
    crate::budget::check("the report's videos", u128::from(need))?;
    let html = report::render(&records).with_context(|| format!("DIR {}", a.path.display()))?;
    super::write_text(&out.path, &html)?;
    out.commit()?;
    outln!(
        "wrote {} ({} run record(s), {} KiB)",
        target.display(),
        records.len(),
        html.len().div_ceil(1024)
    )?;
    Ok(())
}

/// Where `report PATH` writes by default.
fn default_output(path: &Path) -> PathBuf {
    if path.is_dir() {
        return path.join(report::REPORT);
    }
    let name = path
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let stem = name
        .strip_suffix(".run.json")
        .or_else(|| name.strip_suffix(".json"))
        .unwrap_or(&name);
    let file = if stem == "run" {
        report::REPORT.to_string()
    } else {
        format!("{stem}.report.html")
    };
    path.with_file_name(file)
}

/// A new record of this process's command line (the program as its file name, not its full path).
pub(crate) fn record(command: &str) -> RunRecord {
    RunRecord::new(
        command,
        std::env::args_os().enumerate().map(|(i, a)| {
            let p = Path::new(&a);
            match p.file_name() {
                Some(n) if i == 0 => n.to_string_lossy().into_owned(),
                _ => a.to_string_lossy().into_owned(),
            }
        }),
    )
}

/// The run record (OUT.run.json) and, when `report`, the page (OUT.report.html) beside an output file
/// OUT.EXT; each must be new or one codedcam wrote, so that no user file is replaced.
pub(crate) fn beside(output: &Path, report: bool) -> Result<(PathBuf, Option<PathBuf>)> {
    let stem = output
        .file_stem()
        .map_or_else(|| "out".to_string(), |s| s.to_string_lossy().into_owned());
    let record = output.with_file_name(format!("{stem}.run.json"));
    report::check_replaceable(&record)
        .with_context(|| format!("the run record of -o {}", output.display()))?;
    let page = output.with_file_name(format!("{stem}.report.html"));
    if report {
        report::check_replaceable(&page).with_context(|| format!("--report {}", page.display()))?;
        Ok((record, Some(page)))
    } else {
        note_stale(&page);
        Ok((record, None))
    }
}

/// Writes `rec` to `record` and, when `html` is given, its page there: both paths are staged outputs.
/// `base` is the folder the record will be in; `staged` the files it names that are still elsewhere.
pub(crate) fn write(
    rec: &RunRecord,
    record: &Path,
    html: Option<&Path>,
    base: &Path,
    staged: &[(&str, &Path)],
) -> Result<()> {
    rec.save(record)
        .with_context(|| format!("writing the run record {}", record.display()))?;
    if let Some(html) = html {
        let page =
            report::render_staged(rec, base, staged).context("rendering the report (--report)")?;
        super::write_text(html, &page)?;
    }
    Ok(())
}

/// The run record of a study run in `dir`: its parameters, the time of this run, and its files (results.md,
/// the PNG plots and montages, results.csv, config.toml).
pub(crate) fn study_record(
    dir: &Path,
    name: &str,
    quick: bool,
    videos: &[String],
    seconds: f64,
) -> Result<RunRecord> {
    let mut rec = record("study");
    rec.param("study", name).param("quick", quick).param(
        "videos",
        if videos.is_empty() {
            "built-in scenes (config.toml)".to_string()
        } else {
            videos.join(", ")
        },
    );
    rec.timing(
        "this run (a resumed run counts only its new cells)",
        seconds,
    );
    rec.file("Results", "results.md");
    let mut pngs: Vec<String> = std::fs::read_dir(dir)
        .with_context(|| format!("listing the study folder {}", dir.display()))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png"))
        .collect();
    pngs.sort();
    for p in &pngs {
        rec.file(p.trim_end_matches(".png"), p);
    }
    rec.file("All measurements", "results.csv")
        .file("Configuration", "config.toml");
    Ok(rec)
}

/// Writes `rec` as DIR/run.json and, when `html`, DIR/report.html, both or neither.
pub(crate) fn write_in_folder(rec: &RunRecord, dir: &Path, html: bool) -> Result<()> {
    let mut outputs = codedcam_io::atomic::Outputs::new();
    let target = dir.join(report::RECORD);
    report::check_replaceable(&target).context("the run record")?;
    let record = outputs.file(&target).context("the run record")?;
    let page = if html {
        let target = dir.join(report::REPORT);
        report::check_replaceable(&target).context("--report")?;
        Some(outputs.file(&target).context("--report")?)
    } else {
        note_stale(&dir.join(report::REPORT));
        None
    };
    write(rec, &record, page.as_deref(), dir, &[])?;
    outputs
        .commit()
        .with_context(|| format!("putting the run record in place in {}", dir.display()))
}

/// Says that a page of an earlier run stays as it was when this run writes none.
fn note_stale(page: &Path) {
    if page.is_file() {
        eprintln!(
            "note: {} is the report of an earlier run (this run was without --report); `codedcam report` \
             rewrites it",
            page.display()
        );
    }
}
