//! The command line's resource limits: the memory budget every command checks its working set against
//! before allocating (`--max-memory`, default [`DEFAULT_FRACTION`] of the memory available), and the cap on
//! `--threads`.

use anyhow::{bail, Result};
use codedcam_io::limits::{fmt_bytes, memory_budget, set_memory_budget};
use std::sync::OnceLock;

/// The largest `--threads` accepted: 1024 (whatever the machine; more threads than that only cost memory
/// and start-up time, and the results are the same for any number).
pub const MAX_THREADS: usize = 1024;

/// The default memory budget is this fraction of the memory available to the process (3/4): the smallest of
/// `MemAvailable` in /proc/meminfo, the cgroup's `memory.max` less its `memory.current`, and the
/// address-space limit (`ulimit -v`, `prlimit --as`) less [`ADDRESS_SPACE_RESERVE`].
pub const DEFAULT_FRACTION: f64 = 0.75;

/// What an address-space limit must leave for code, thread stacks and allocator arenas: 768 MiB.
pub const ADDRESS_SPACE_RESERVE: u64 = 768 << 20;

/// The budget used when nothing tells how much memory there is: 4 GiB.
pub const FALLBACK_BUDGET: u64 = 4 << 30;

/// How the budget in force was set, for messages.
static ORIGIN: OnceLock<String> = OnceLock::new();

/// Parses a size: a number of bytes, optionally with a binary unit `K`, `M`, `G`, `T` (also written `KiB`,
/// `KB`, ...: all powers of 1024), e.g. `512M`, `1.5G`, `64GiB`.
pub fn parse_size(s: &str) -> std::result::Result<u64, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let value: f64 = num
        .parse()
        .map_err(|_| format!("'{s}' is not a size; expected e.g. 4096, 512M, 1.5G or 64GiB"))?;
    let scale: f64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" | "kib" => 1024.0,
        "m" | "mb" | "mib" => 1024f64.powi(2),
        "g" | "gb" | "gib" => 1024f64.powi(3),
        "t" | "tb" | "tib" => 1024f64.powi(4),
        other => {
            return Err(format!(
                "unknown unit '{other}' in '{s}'; expected K, M, G or T (powers of 1024)"
            ))
        }
    };
    let bytes = value * scale;
    if !(bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!(
            "'{s}' is not a usable memory size (at least 1 byte)"
        ));
    }
    Ok(bytes as u64)
}

/// `MemAvailable` of /proc/meminfo, in bytes.
fn mem_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// The soft address-space limit of this process (/proc/self/limits), when there is one.
fn address_space_limit() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = text.lines().find(|l| l.starts_with("Max address space"))?;
    line.split_whitespace().nth(3)?.parse().ok()
}

/// What the cgroup (v2) still allows: `memory.max` less `memory.current`.
fn cgroup_room() -> Option<u64> {
    let read = |f: &str| std::fs::read_to_string(format!("/sys/fs/cgroup/{f}")).ok();
    let max: u64 = read("memory.max")?.trim().parse().ok()?;
    let current: u64 = read("memory.current")?.trim().parse().ok()?;
    Some(max.saturating_sub(current))
}

/// The memory available to this process and where the figure comes from.
pub fn available() -> Option<(u64, &'static str)> {
    let mut best: Option<(u64, &'static str)> = mem_available().map(|b| (b, "MemAvailable"));
    let mut take = |v: Option<u64>, what: &'static str| {
        if let Some(v) = v
            && best.is_none_or(|(b, _)| v < b)
        {
            best = Some((v, what));
        }
    };
    take(cgroup_room(), "the cgroup's memory.max");
    take(
        address_space_limit().map(|l| l.saturating_sub(ADDRESS_SPACE_RESERVE)),
        "the address-space limit",
    );
    best
}

/// Sets the budget of this run: `--max-memory` when given, else [`DEFAULT_FRACTION`] of [`available`]
/// memory (or [`FALLBACK_BUDGET`]).
pub fn install(max_memory: Option<u64>) {
    let (bytes, origin) = match max_memory {
        Some(b) => (b, format!("--max-memory {}", fmt_bytes(b as u128))),
        None => match available() {
            Some((avail, from)) => (
                (avail as f64 * DEFAULT_FRACTION) as u64,
                format!(
                    "3/4 of the {} available ({from}); set another with --max-memory",
                    fmt_bytes(avail as u128)
                ),
            ),
            None => (
                FALLBACK_BUDGET,
                "the fallback of 4 GiB (the available memory is unknown); set another with --max-memory"
                    .to_string(),
            ),
        },
    };
    set_memory_budget(bytes.max(1));
    let _ = ORIGIN.set(origin);
}

/// How the budget was set ("3/4 of the 12.0 GiB available (MemAvailable); ...").
pub fn origin() -> &'static str {
    ORIGIN.get().map_or("not set", String::as_str)
}

/// Refuses a working set of `bytes` that does not fit the budget; `what` says what it is for, e.g.
/// "dict dct (--atoms 1764 of 36 x 1000 x 1000)".
pub fn check(what: &str, bytes: u128) -> Result<()> {
    if let Some(b) = memory_budget()
        && bytes > b as u128
    {
        bail!(
            "{what} needs about {} of memory, more than the memory budget of {} ({})",
            fmt_bytes(bytes),
            fmt_bytes(b as u128),
            origin()
        );
    }
    Ok(())
}

/// Checks `--threads`: at least 1 and at most [`MAX_THREADS`].
pub fn threads(n: Option<usize>) -> Result<Option<usize>> {
    match n {
        Some(0) => bail!("--threads must be at least 1"),
        Some(n) if n > MAX_THREADS => bail!(
            "--threads {n} is more than the maximum of {MAX_THREADS}; the result is the same for any number \
             of threads, so use at most {MAX_THREADS} (this machine has {})",
            std::thread::available_parallelism().map_or(1, |p| p.get())
        ),
        n => Ok(n),
    }
}

/// Bytes of `n` values of `size` bytes, without overflow.
pub fn bytes(dims: &[usize], size: usize) -> u128 {
    dims.iter()
        .fold(size as u128, |acc, &d| acc.saturating_mul(d as u128))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_in_binary_units_and_nonsense_is_refused() {
        assert_eq!(parse_size("4096"), Ok(4096));
        assert_eq!(parse_size("512M"), Ok(512 << 20));
        assert_eq!(parse_size("1.5G"), Ok(3 << 29));
        assert_eq!(parse_size("64GiB"), Ok(64 << 30));
        assert_eq!(parse_size("2 tb"), Ok(2 << 40));
        assert!(parse_size("0").is_err());
        assert!(parse_size("lots").is_err());
        assert!(parse_size("5X").is_err());
    }

    #[test]
    fn threads_are_capped() {
        assert!(threads(Some(0)).is_err());
        assert_eq!(threads(Some(MAX_THREADS)).unwrap(), Some(MAX_THREADS));
        assert!(threads(Some(MAX_THREADS + 1))
            .unwrap_err()
            .to_string()
            .contains("1024"));
        assert_eq!(threads(None).unwrap(), None);
    }
}
