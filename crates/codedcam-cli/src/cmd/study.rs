//! `codedcam study`: runs one of the paper's studies (`codedcam_io::study`, over the library's
//! `codedcam::experiment`), writing `results.csv` (long format, appended cell by cell so an interrupted run
//! resumes), `results.md`, PNG plots and montages, and the exact configuration (`config.toml`). Dictionaries a
//! study trains for itself are kept in `dicts/`, so a resumed run does not train them again. This file parses
//! the flags and shows the progress.

use crate::out::outln;
use anyhow::Result;
use clap::Args;
use codedcam::experiment::runner::Event;
use codedcam_io::study::{self, Progress, Request};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::sync::Mutex;

#[derive(Debug, Args)]
pub struct StudyArgs {
    /// Study: bump-length (Table 1), sampling (Fig. 14), dictionary (Fig. 6b: PSNR against dictionary
    /// size), patch-size (Fig. 7), noise (Fig. 8: read and photon noise), methods (Fig. 9: OMP against
    /// GAP-TV, flexible voxels, P2C2, thin-out)
    #[arg(value_name = "NAME")]
    name: String,
    /// Videos to run on (.npy, PNG folder, .mat with --var, scene:NAME[:TxHxW]) [default: built-in scenes,
    /// seeds from 100]
    #[arg(value_name = "VIDEO")]
    videos: Vec<String>,
    /// A reduced version that runs in well under a minute
    #[arg(long)]
    quick: bool,
    /// Run the configuration in this file (e.g. a previous run's DIR/config.toml); videos given on the
    /// command line replace its list
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Variable name of the videos inside .mat files
    #[arg(long, value_name = "NAME")]
    var: Option<String>,
    /// Output folder: a new folder, an empty one, or a study folder (one holding the .codedcam-study
    /// marker a study writes); a study folder holding an unfinished run of the same configuration is resumed.
    /// A non-empty folder without the marker is refused, so a study never deletes or overwrites a file it did
    /// not write
    #[arg(short, long, value_name = "DIR")]
    output: PathBuf,
    /// Also write DIR/report.html: one self-contained page of the study (see `codedcam report`; the run
    /// record DIR/run.json is always written)
    #[arg(long)]
    report: bool,
}

fn bar(total: usize, template: &str) -> ProgressBar {
    let bar = ProgressBar::new(total as u64);
    bar.set_style(ProgressStyle::with_template(template).expect("valid template"));
    bar
}

/// The progress display: a bar over the cells, one over a dictionary's K-SVD iterations while it trains.
fn show(current: &Mutex<Option<ProgressBar>>, p: Progress<'_>) {
    let mut current = current.lock().unwrap_or_else(|e| e.into_inner());
    match p {
        Progress::Resuming { dir, done, todo } => {
            eprintln!(
                "resuming {}: {done} rows done, {todo} to run",
                dir.display()
            )
        }
        Progress::Cells(Event::Planned { todo, .. }) => {
            *current = Some(bar(todo, "{bar:30} {pos}/{len} cells, eta {eta} {msg}"))
        }
        Progress::Cells(Event::Cell { key, progress }) => {
            if let Some(b) = current.as_ref() {
                match progress {
                    Some(p) => b.set_message(format!("{key}: {}/{}", p.done, p.total)),
                    None => b.set_message(key.to_string()),
                }
            }
        }
        Progress::Cells(Event::Finished { .. }) => {
            if let Some(b) = current.as_ref() {
                b.inc(1)
            }
        }
        Progress::Training { name, progress } => match progress {
            None => {
                let b = bar(0, "training {msg} [{bar:30}] {pos}/{len} K-SVD iterations");
                b.set_message(name.to_string());
                *current = Some(b);
            }
            Some(p) => {
                if let Some(b) = current.as_ref() {
                    b.set_length(p.total as u64);
                    b.set_position(p.done as u64);
                }
            }
        },
        Progress::CellsDone | Progress::TrainingDone => {
            if let Some(b) = current.take() {
                b.finish_and_clear()
            }
        }
    }
}

pub fn run(a: StudyArgs) -> Result<()> {
    let current = Mutex::new(None);
    let request = Request {
        name: &a.name,
        quick: a.quick,
        config: a.config.as_deref(),
        videos: &a.videos,
        var: a.var.as_deref(),
    };
    let started = std::time::Instant::now();
    let results = study::request(&request, &a.output, "-o", &|p| show(&current, p));
    if let Some(b) = current.into_inner().unwrap_or_else(|e| e.into_inner()) {
        b.finish_and_clear();
    }
    let results = results?;
    let seconds = started.elapsed().as_secs_f64();
    let rec = super::report::study_record(&a.output, &a.name, a.quick, &a.videos, seconds)?;
    super::report::write_in_folder(&rec, &a.output, a.report)?;
    outln!("{}", results.summary)?;
    let files: Vec<String> = results
        .files
        .iter()
        .map(|f| f.display().to_string())
        .collect();
    outln!("wrote {}", files.join(", "))?;
    Ok(())
}
