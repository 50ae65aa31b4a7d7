//! The `codedcam` binary: everything is in the `codedcam_cli` library (see its `main`).

fn main() -> std::process::ExitCode {
    codedcam_cli::main()
}
