//! The `codedcam` command-line tool: a thin layer that parses flags, calls the library and maps results to
//! exit codes (0: success; 1: a check found a violation; 2: an error; 130 / 143: interrupted by SIGINT /
//! SIGTERM). Errors are printed once, here, with their chain of causes (each cause once). A closed standard
//! output (`codedcam eval a b | head -1`) ends the program quietly with exit code 0.

mod budget;
mod cmd;
mod dictfile;
pub mod fuzz;
mod input;
mod out;
mod progress;

use clap::Parser;
use std::io::Write;
use std::process::ExitCode;

/// The error and its causes, each printed once: a cause whose text an earlier message already holds (an I/O
/// error that its context quotes) is left out.
fn report(e: &anyhow::Error) -> String {
    let mut parts: Vec<String> = vec![];
    for cause in e.chain() {
        let text = cause.to_string();
        if text.is_empty() || parts.iter().any(|p| p.contains(&text)) {
            continue;
        }
        parts.push(text);
    }
    parts.join(": ")
}

/// On SIGINT or SIGTERM: remove every temporary output (staged files, `.part` files and folders), then exit
/// with 128 + the signal's number (130, 143), as a shell reports a process killed by it.
fn handle_signals() {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) else {
        return; // without handlers the default (terminate) applies
    };
    std::thread::spawn(move || {
        if let Some(sig) = signals.forever().next() {
            codedcam_io::atomic::remove_temporaries();
            // Not eprintln!: a closed stderr must not keep the process from exiting.
            let _ = writeln!(
                std::io::stderr(),
                "\ninterrupted: temporary outputs removed"
            );
            std::process::exit(128 + sig);
        }
    });
}

/// The `codedcam` program: parses the command line, runs the command and maps the result to an exit code.
/// The binary's `main` is this function; it is public so that the binary stays one line.
///
/// ```no_run
/// std::process::exit(if codedcam_cli::main() == std::process::ExitCode::SUCCESS { 0 } else { 2 });
/// ```
pub fn main() -> ExitCode {
    let cli = cmd::Cli::parse();
    handle_signals();
    match cmd::run(cli) {
        Ok(code) => code,
        Err(e) if out::is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            let text = report(&e);
            eprintln!("error: {text}");
            if text.contains("memory budget") && !text.contains("--max-memory") {
                eprintln!(
                    "hint: the memory budget is {}; a larger one can be set with --max-memory SIZE (e.g. \
                     --max-memory 64G), at the risk of running out of memory",
                    budget::origin()
                );
            }
            ExitCode::from(2)
        }
    }
}
