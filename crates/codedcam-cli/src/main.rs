//! The `codedcam` command-line tool: a thin layer that parses flags, calls the library and maps results to
//! exit codes (0: success; 1: a check found a violation; 2: an error). Errors are printed once, here, with
//! their full chain of causes.

mod cmd;
mod dictfile;
mod input;
mod progress;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = cmd::Cli::parse();
    match cmd::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
