//! Standard output that fails instead of panicking: `println!` panics when stdout is a closed pipe
//! (`codedcam eval a b | head -1`); [`outln!`] returns the `io::Error`, and `main` ends quietly with exit code 0
//! when the error that stopped a command is a broken pipe (what ripgrep does).

use std::io::Write;

/// Writes one formatted line to standard output (locked), returning any I/O error.
///
/// ```ignore
/// outln!("{} atoms", 42)?;
/// ```
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::out::write_line(format_args!($($arg)*))
    };
}
pub(crate) use outln;

/// Writes `args` and a newline to standard output.
pub fn write_line(args: std::fmt::Arguments<'_>) -> std::io::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)?;
    out.write_all(b"\n")
}

/// Whether `e` (or one of its causes) is a broken pipe: the reader of standard output has gone away.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
