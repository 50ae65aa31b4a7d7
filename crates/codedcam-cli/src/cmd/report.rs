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

/// A new record of this process's command line.
pub(crate) fn record(command: &str) -> RunRecord {
    RunRecord::new(
        command,
        std::env::args_os().map(|a| a.to_string_lossy().into_owned()),
    )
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
