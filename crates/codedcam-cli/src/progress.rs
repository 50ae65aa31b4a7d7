//! Progress on stderr: an indicatif bar on a terminal; plain lines otherwise (a log file, CI, a pipe), where
//! indicatif draws nothing, so a long run is not silent. A line is written when the work has advanced by
//! another 10 % of its length or 10 s have passed since the last line, and once at the end.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How often a plain line is written at least (while the work advances).
const EVERY: Duration = Duration::from_secs(10);

/// A progress report: a bar on a terminal, plain lines elsewhere, nothing with `--quiet`.
pub struct Progress {
    bar: ProgressBar,
    /// `Some` when writing plain lines: the state they are throttled by (solvers report from any thread).
    lines: Mutex<Option<Lines>>,
}

struct Lines {
    prefix: String,
    unit: String,
    start: Instant,
    last_line: Instant,
    last_decile: u64,
    len: u64,
    pos: u64,
    msg: String,
    /// The position and message of the last line written (the last line is not repeated).
    written: Option<(u64, String)>,
}

impl Progress {
    /// A report of `total` steps of `unit` (e.g. "iterations"), shown with `template` on a terminal.
    pub fn new(quiet: bool, total: u64, prefix: &str, unit: &str, template: &str) -> Progress {
        Self::with_terminal(
            quiet,
            std::io::stderr().is_terminal(),
            total,
            prefix,
            unit,
            template,
        )
    }

    fn with_terminal(
        quiet: bool,
        terminal: bool,
        total: u64,
        prefix: &str,
        unit: &str,
        template: &str,
    ) -> Self {
        let bar = if quiet || !terminal {
            ProgressBar::hidden()
        } else {
            ProgressBar::new(total)
        };
        bar.set_style(
            ProgressStyle::with_template(template)
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_prefix(prefix.to_string());
        let now = Instant::now();
        let lines = (!quiet && !terminal).then(|| Lines {
            prefix: prefix.to_string(),
            unit: unit.to_string(),
            start: now,
            last_line: now,
            last_decile: 0,
            len: total,
            pos: 0,
            msg: String::new(),
            written: None,
        });
        Progress {
            bar,
            lines: Mutex::new(lines),
        }
    }

    /// Sets the number of steps.
    pub fn set_length(&self, len: u64) {
        self.bar.set_length(len);
        if let Some(l) = self.lines().as_mut() {
            l.len = len;
        }
    }

    /// Sets the message shown after the count (set it before the position it goes with).
    pub fn set_message(&self, msg: String) {
        if let Some(l) = self.lines().as_mut() {
            l.msg.clone_from(&msg);
        }
        self.bar.set_message(msg);
    }

    /// Sets the number of steps done; may write a plain line.
    pub fn set_position(&self, pos: u64) {
        self.bar.set_position(pos);
        if let Some(l) = self.lines().as_mut() {
            let moved = pos != l.pos;
            l.pos = pos;
            let decile = (pos * 10).checked_div(l.len).unwrap_or(0);
            if moved && (decile > l.last_decile || l.last_line.elapsed() >= EVERY) {
                l.last_decile = decile;
                l.write();
            }
        }
    }

    /// Ends the report: the bar stays on a terminal; a last plain line elsewhere.
    pub fn finish(&self) {
        self.bar.finish();
        self.last_line();
    }

    /// Ends the report: the bar is cleared on a terminal; a last plain line elsewhere.
    pub fn finish_and_clear(&self) {
        self.bar.finish_and_clear();
        self.last_line();
    }

    fn last_line(&self) {
        if let Some(mut l) = self.lines().take()
            && l.written.as_ref() != Some(&(l.pos, l.msg.clone()))
        {
            l.write();
        }
    }

    fn lines(&self) -> std::sync::MutexGuard<'_, Option<Lines>> {
        self.lines.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Lines {
    fn line(&self) -> String {
        let mut s = format!("{}: {}/{}", self.prefix, self.pos, self.len);
        if !self.unit.is_empty() {
            s.push(' ');
            s.push_str(&self.unit);
        }
        if !self.msg.is_empty() {
            s.push_str(", ");
            s.push_str(&self.msg);
        }
        s.push_str(&format!(" ({:.0} s)", self.start.elapsed().as_secs_f64()));
        s
    }

    fn write(&mut self) {
        eprintln!("{}", self.line());
        self.last_line = Instant::now();
        self.written = Some((self.pos, self.msg.clone()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_lines_are_throttled_to_deciles_and_say_where_the_work_is() {
        let p = Progress::with_terminal(false, false, 40, "K-SVD", "iterations", "{pos}");
        let mut written = Vec::new();
        for i in 1..=40 {
            p.set_message(format!("RMS {i}"));
            let before = p.lines().as_ref().unwrap().last_decile;
            p.set_position(i);
            let g = p.lines();
            let l = g.as_ref().unwrap();
            if l.last_decile != before {
                written.push(l.line());
            }
        }
        assert_eq!(written.len(), 10, "{written:?}");
        assert!(
            written[0].starts_with("K-SVD: 4/40 iterations, RMS 4 ("),
            "{}",
            written[0]
        );
        assert!(
            written[9].starts_with("K-SVD: 40/40 iterations, RMS 40 ("),
            "{}",
            written[9]
        );
        p.finish();
        assert!(p.lines().is_none());
        // Quiet: nothing; on a terminal: the bar only.
        assert!(Progress::with_terminal(true, false, 5, "x", "y", "{pos}")
            .lines()
            .is_none());
        assert!(Progress::with_terminal(false, true, 5, "x", "y", "{pos}")
            .lines()
            .is_none());
    }
}
