//! The thread pool of a command: built once, by the caller, and every library call inside it runs on it.
//!
//! Solver parameters take `threads: None` to run on the current rayon pool; a front end that makes many
//! calls (a whole capture, a benchmark, a study) builds one pool with [`with_threads`] and makes every call
//! inside it, instead of letting each call build its own.

use crate::{Error, Result};

/// Runs `f` on a rayon pool of `threads` worker threads built for it (`None`: on the current pool, by
/// default one thread per core). Library calls inside `f` with `threads: None` use that pool.
///
/// ```
/// let n = codedcam::parallel::with_threads(Some(3), codedcam::parallel::current_threads).unwrap();
/// assert_eq!(n, 3);
/// assert!(codedcam::parallel::with_threads(Some(0), || ()).is_err());
/// ```
pub fn with_threads<R: Send>(threads: Option<usize>, f: impl FnOnce() -> R + Send) -> Result<R> {
    match threads {
        None => Ok(f()),
        Some(0) => Err(Error::param("threads", "must be at least 1 (or unset)")),
        Some(n) => Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| Error::param("threads", format!("cannot start {n} threads: {e}")))?
            .install(f)),
    }
}

/// The number of worker threads library calls made here would use (the current rayon pool's).
///
/// ```
/// assert!(codedcam::parallel::current_threads() >= 1);
/// ```
pub fn current_threads() -> usize {
    rayon::current_num_threads()
}
