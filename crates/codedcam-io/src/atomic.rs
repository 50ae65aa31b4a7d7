//! Atomic output: every file is written to a temporary file in the same folder and renamed into place, so a
//! failure never leaves a half-written file (nor the temporary one).
//!
//! Folders (PNG frame sequences) are written into a temporary folder beside the target and renamed into
//! place. An existing target folder is replaced only when it is empty or holds nothing but files named
//! `frame_*.png` (what [`crate::png_frames::write_frames`] writes); anything else is a
//! [`crate::Error::Parameter`] error and the folder is left untouched.
//!
//! A command with several outputs stages them all with an [`Outputs`] set: every target is checked when it is
//! added (before any work), each is written into a staging folder beside it, and [`Outputs::commit`] renames
//! them all into place only when every one was written; a set dropped without committing leaves no trace.
//!
//! Every temporary file and folder is recorded in a process-wide registry while it exists, so that a signal
//! handler can call [`remove_temporaries`] before the process exits (the `codedcam` binary does this on SIGINT
//! and SIGTERM).

use crate::error::{parameter, Error, Result};
use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

/// The temporaries that exist now, and whether [`remove_temporaries`] has run (no new ones are made after).
struct Registry {
    temps: Vec<PathBuf>,
    closed: bool,
}

static REGISTRY: Mutex<Registry> = Mutex::new(Registry {
    temps: Vec::new(),
    closed: false,
});

fn registry() -> MutexGuard<'static, Registry> {
    REGISTRY.lock().unwrap_or_else(|e| e.into_inner())
}

/// Creates a temporary (with `make`, under the registry's lock, so that a signal cannot fall between its creation
/// and its recording) and records its path; `None` from `make` is its error.
fn make_temp<T>(
    target: &Path,
    make: impl FnOnce() -> std::io::Result<T>,
    path_of: impl Fn(&T) -> PathBuf,
) -> Result<(T, TempRecord)> {
    let mut reg = registry();
    if reg.closed {
        return Err(Error::io(
            target,
            "cannot create a temporary: the process is being interrupted",
            std::io::Error::from(std::io::ErrorKind::Interrupted),
        ));
    }
    let t = make().map_err(|e| Error::io(target, "cannot create a temporary file or folder", e))?;
    let path = path_of(&t);
    reg.temps.push(path.clone());
    Ok((t, TempRecord(path)))
}

/// Removes its path from the registry when dropped.
struct TempRecord(PathBuf);

impl Drop for TempRecord {
    fn drop(&mut self) {
        let mut reg = registry();
        if let Some(i) = reg.temps.iter().rposition(|p| *p == self.0) {
            reg.temps.swap_remove(i);
        }
    }
}

/// Removes every temporary file and folder this process's atomic writes have made and not yet renamed or
/// removed, and refuses new ones from then on; returns how many were removed. Meant for a signal handler
/// that exits the process right after; a commit in progress ([`Outputs::commit`], a rename of
/// [`write_file`]) finishes first.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let out = dir.path().join("a.npy");
/// let mut outputs = codedcam_io::atomic::Outputs::new();
/// let staged = outputs.file(&out).unwrap();
/// codedcam_io::save_npy(&staged, &ndarray::arr1(&[1u8])).unwrap();
/// // (in a signal handler, before exiting)
/// assert!(codedcam_io::atomic::remove_temporaries() >= 1);
/// assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
/// ```
pub fn remove_temporaries() -> usize {
    let mut reg = registry();
    reg.closed = true;
    let mut n = 0;
    for p in reg.temps.drain(..) {
        let gone = if p.is_dir() {
            fs::remove_dir_all(&p)
        } else {
            fs::remove_file(&p)
        };
        n += usize::from(gone.is_ok());
    }
    n
}

fn parent_of(path: &Path) -> Result<(PathBuf, String)> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| parameter(path, "the output path has no file name"))?
        .to_string();
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !parent.is_dir() {
        return Err(Error::io(
            path,
            format!(
                "cannot write: the folder {} does not exist",
                parent.display()
            ),
            std::io::Error::from(std::io::ErrorKind::NotFound),
        ));
    }
    Ok((parent, name))
}

#[cfg(unix)]
fn set_mode(path: &Path, mode: u32) -> std::io::Result<()> {
    use std::os::unix::fs::PermissionsExt;
    fs::set_permissions(path, fs::Permissions::from_mode(mode))
}
#[cfg(not(unix))]
fn set_mode(_path: &Path, _mode: u32) -> std::io::Result<()> {
    Ok(())
}

/// Writes a file atomically: `write` fills a buffered temporary file beside `path`; if it succeeds the
/// temporary file is flushed, synced and renamed to `path` (replacing an existing file); if it fails, or
/// anything after it does, the temporary file is removed and `path` is untouched. The new file gets mode 0644.
///
/// ```
/// use std::io::Write;
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("report.txt");
/// codedcam_io::atomic::write_file(&p, |w| {
///     w.write_all(b"hello").map_err(|e| codedcam_io::Error::io(&p, "cannot write", e))
/// }).unwrap();
/// assert_eq!(std::fs::read(&p).unwrap(), b"hello");
///
/// // A failing writer leaves nothing behind.
/// let q = dir.path().join("broken.txt");
/// let r = codedcam_io::atomic::write_file(&q, |_| {
///     Err(codedcam_io::Error::new(codedcam_io::ErrorKind::Encoding, &q, "cannot encode"))
/// });
/// assert!(r.is_err() && !q.exists());
/// assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
/// ```
pub fn write_file<F>(path: impl AsRef<Path>, write: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> Result<()>,
{
    let path = path.as_ref();
    let (parent, name) = parent_of(path)?;
    if path.is_dir() {
        return Err(parameter(
            path,
            "cannot write a file: a folder of that name exists",
        ));
    }
    let (tmp, record) = make_temp(
        path,
        || {
            tempfile::Builder::new()
                .prefix(&format!(".{name}."))
                .suffix(".part")
                .tempfile_in(&parent)
        },
        |t| t.path().to_path_buf(),
    )?;
    let mut w = BufWriter::new(tmp);
    write(&mut w)?;
    let tmp = w
        .into_inner()
        .map_err(|e| Error::io(path, "cannot write", e.into_error()))?;
    tmp.as_file()
        .sync_all()
        .map_err(|e| Error::io(path, "cannot sync", e))?;
    set_mode(tmp.path(), 0o644).map_err(|e| Error::io(path, "cannot set permissions", e))?;
    {
        let reg = registry();
        if reg.closed {
            return Err(Error::io(
                path,
                "not renamed into place: the process is being interrupted",
                std::io::Error::from(std::io::ErrorKind::Interrupted),
            ));
        }
        tmp.persist(path)
            .map_err(|e| Error::io(path, "cannot rename the temporary file into place", e.error))?;
    }
    drop(record);
    Ok(())
}

/// Whether an existing folder may be replaced: empty, or holding only `frame_*.png` files.
fn replaceable(dir: &Path) -> Result<std::result::Result<(), String>> {
    let rd = fs::read_dir(dir).map_err(|e| Error::io(dir, "cannot list", e))?;
    for entry in rd {
        let entry = entry.map_err(|e| Error::io(dir, "cannot list", e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let is_file = entry.file_type().map(|t| t.is_file()).unwrap_or(false);
        if !(is_file && name.starts_with("frame_") && name.ends_with(".png")) {
            return Ok(Err(name));
        }
    }
    Ok(Ok(()))
}

/// Writes a folder atomically: `fill` writes the folder's files into a temporary folder beside `dir`, which
/// is then renamed to `dir`. An existing `dir` is replaced only if it is empty or holds only `frame_*.png`
/// files; otherwise the call fails before writing anything. On any failure the temporary folder is removed.
///
/// ```
/// let root = tempfile::tempdir().unwrap();
/// let out = root.path().join("frames");
/// codedcam_io::atomic::write_dir(&out, |tmp| {
///     std::fs::write(tmp.join("frame_00000.png"), b"not really a png")
///         .map_err(|e| codedcam_io::Error::io(tmp, "cannot write", e))
/// }).unwrap();
/// assert!(out.join("frame_00000.png").is_file());
/// ```
pub fn write_dir<F>(dir: impl AsRef<Path>, fill: F) -> Result<()>
where
    F: FnOnce(&Path) -> Result<()>,
{
    let dir = dir.as_ref();
    let (parent, name) = parent_of(dir)?;
    let check_existing = || -> Result<bool> {
        if dir.is_dir() {
            if let Err(other) = replaceable(dir)? {
                return Err(parameter(
                    dir,
                    format!(
                        "refusing to replace this folder: it holds '{other}', which is not a frame_*.png file \
                         written by codedcam; choose another output folder or empty this one"
                    ),
                ));
            }
            Ok(true)
        } else if dir.exists() {
            Err(parameter(
                dir,
                "cannot write a folder: a file of that name exists",
            ))
        } else {
            Ok(false)
        }
    };
    check_existing()?;
    let (tmp, _record) = make_temp(
        dir,
        || {
            tempfile::Builder::new()
                .prefix(&format!(".{name}."))
                .suffix(".part")
                .tempdir_in(&parent)
        },
        |t| t.path().to_path_buf(),
    )?;
    fill(tmp.path())?;
    set_mode(tmp.path(), 0o755).map_err(|e| Error::io(dir, "cannot set permissions", e))?;
    // Check again: the folder may have appeared or changed meanwhile.
    let exists = check_existing()?;
    let reg = registry();
    if reg.closed {
        return Err(Error::io(
            dir,
            "not renamed into place: the process is being interrupted",
            std::io::Error::from(std::io::ErrorKind::Interrupted),
        ));
    }
    if exists {
        let old = tempfile::Builder::new()
            .prefix(&format!(".{name}."))
            .suffix(".old")
            .tempdir_in(&parent)
            .map_err(|e| Error::io(dir, "cannot create a temporary folder", e))?;
        // Renaming a folder onto an empty folder is allowed on POSIX systems.
        fs::rename(dir, old.path())
            .map_err(|e| Error::io(dir, "cannot move the old folder aside", e))?;
        if let Err(e) = fs::rename(tmp.path(), dir) {
            let _ = fs::rename(old.path(), dir);
            return Err(Error::io(
                dir,
                "cannot rename the temporary folder into place",
                e,
            ));
        }
        // `old` (the previous contents) is removed when it goes out of scope.
        drop(old);
    } else {
        fs::rename(tmp.path(), dir)
            .map_err(|e| Error::io(dir, "cannot rename the temporary folder into place", e))?;
    }
    // The temporary folder's path no longer exists; keep TempDir from trying to delete `dir`.
    let _ = tmp.keep();
    drop(reg);
    Ok(())
}

/// What an [`Outputs`] entry is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum OutputKind {
    File,
    Folder,
}

/// One staged output: its target, and the staging folder (beside the target) whose entry of the target's
/// name is written first.
#[derive(Debug)]
struct Staged {
    target: PathBuf,
    name: String,
    stage: tempfile::TempDir,
    kind: OutputKind,
    /// A folder holding a file of this name may be replaced as a whole (see [`Outputs::folder_marked`]).
    marker: Option<String>,
    _record: TempRecord,
}

impl std::fmt::Debug for TempRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_tuple("TempRecord").field(&self.0).finish()
    }
}

impl Staged {
    fn staged_path(&self) -> PathBuf {
        self.stage.path().join(&self.name)
    }
}

/// A set of outputs written all or nothing.
///
/// [`Outputs::file`] and [`Outputs::folder`] check a target at once (its folder exists, nothing of the other
/// kind is in the way, an existing folder is one that may be replaced) and return the path to write it to: an
/// entry of the same name in a fresh staging folder beside the target (so writers that choose a format by
/// extension work unchanged). [`Outputs::commit`] renames every staged output into place, moving the old
/// versions aside first and putting them back if a rename fails; dropping the set without committing removes
/// everything staged. Staging folders are recorded for [`remove_temporaries`].
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let (a, b) = (dir.path().join("a.npy"), dir.path().join("frames"));
/// let mut outputs = codedcam_io::atomic::Outputs::new();
/// let sa = outputs.file(&a).unwrap();
/// let sb = outputs.folder(&b).unwrap();
/// // A target in a missing folder is refused at once, before any work.
/// assert!(outputs.file(dir.path().join("nodir/c.npy")).is_err());
/// let v = ndarray::Array3::<f32>::zeros((2, 4, 4));
/// codedcam_io::save_npy(&sa, &v).unwrap();
/// codedcam_io::save_png_frames(&sb, v.view(), codedcam_io::BitDepth::Eight).unwrap();
/// assert!(!a.exists()); // nothing is in place before the commit
/// outputs.commit().unwrap();
/// assert!(a.is_file() && b.join("frame_00000.png").is_file());
/// assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2); // no staging folder left
/// ```
#[derive(Debug, Default)]
pub struct Outputs {
    staged: Vec<Staged>,
}

impl Outputs {
    /// An empty set.
    ///
    /// ```
    /// assert!(codedcam_io::atomic::Outputs::new().is_empty());
    /// ```
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether no output was added.
    ///
    /// ```
    /// let dir = tempfile::tempdir().unwrap();
    /// let mut o = codedcam_io::atomic::Outputs::new();
    /// o.file(dir.path().join("x.npy")).unwrap();
    /// assert!(!o.is_empty());
    /// ```
    pub fn is_empty(&self) -> bool {
        self.staged.is_empty()
    }

    /// Adds a file output: checks `target` now (its folder exists, it is not a folder or another non-regular
    /// file, no other output of this set names it) and returns the path to write it to.
    ///
    /// ```
    /// let dir = tempfile::tempdir().unwrap();
    /// let mut o = codedcam_io::atomic::Outputs::new();
    /// assert!(o.file(dir.path()).is_err()); // a folder is in the way
    /// let staged = o.file(dir.path().join("out.npy")).unwrap();
    /// assert_eq!(staged.file_name().unwrap(), "out.npy");
    /// assert!(o.file(dir.path().join("out.npy")).is_err()); // named twice
    /// ```
    pub fn file(&mut self, target: impl AsRef<Path>) -> Result<PathBuf> {
        let target = target.as_ref();
        if let Ok(m) = fs::metadata(target) {
            if m.is_dir() {
                return Err(parameter(
                    target,
                    "cannot write a file: a folder of that name exists",
                ));
            }
            if !m.is_file() {
                return Err(parameter(
                    target,
                    "cannot write a file: something that is not a regular file (a device, a pipe, ...) has \
                     that name",
                ));
            }
        }
        self.add(target, OutputKind::File, None)
    }

    /// Adds a folder output (e.g. PNG frames): checks `target` now (its parent exists; an existing folder
    /// may be replaced only when it is empty or holds nothing but `frame_*.png` files, see [`write_dir`]) and
    /// returns the path of the folder to write.
    ///
    /// ```
    /// let dir = tempfile::tempdir().unwrap();
    /// std::fs::write(dir.path().join("notes.txt"), "mine").unwrap();
    /// let mut o = codedcam_io::atomic::Outputs::new();
    /// assert!(o.folder(dir.path()).is_err()); // holds a file codedcam did not write
    /// ```
    pub fn folder(&mut self, target: impl AsRef<Path>) -> Result<PathBuf> {
        let target = target.as_ref();
        check_replaceable_folder(target, None)?;
        self.add(target, OutputKind::Folder, None)
    }

    /// Adds a folder output that a command owns as a whole (e.g. the demo's folder): like
    /// [`Outputs::folder`], and an existing folder holding a file named `marker` (which the command writes
    /// into every such folder) is replaced as a whole too.
    ///
    /// ```
    /// let root = tempfile::tempdir().unwrap();
    /// let out = root.path().join("demo");
    /// std::fs::create_dir(&out).unwrap();
    /// std::fs::write(out.join("truth.npy"), "old").unwrap();
    /// let mut o = codedcam_io::atomic::Outputs::new();
    /// assert!(o.folder_marked(&out, ".mine").is_err()); // not ours
    /// std::fs::write(out.join(".mine"), "").unwrap();
    /// let staged = o.folder_marked(&out, ".mine").unwrap();
    /// std::fs::create_dir(&staged).unwrap();
    /// std::fs::write(staged.join(".mine"), "").unwrap();
    /// o.commit().unwrap();
    /// assert!(!out.join("truth.npy").exists() && out.join(".mine").exists());
    /// ```
    pub fn folder_marked(&mut self, target: impl AsRef<Path>, marker: &str) -> Result<PathBuf> {
        let target = target.as_ref();
        check_replaceable_folder(target, Some(marker))?;
        self.add(target, OutputKind::Folder, Some(marker.to_string()))
    }

    fn add(&mut self, target: &Path, kind: OutputKind, marker: Option<String>) -> Result<PathBuf> {
        let (parent, name) = parent_of(target)?;
        let same = |a: &Path, b: &Path| {
            let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
            abs(a) == abs(b)
        };
        if let Some(other) = self.staged.iter().find(|s| same(&s.target, target)) {
            return Err(parameter(
                target,
                format!(
                    "two outputs name the same path ({}); give each output its own path",
                    other.target.display()
                ),
            ));
        }
        let (stage, record) = make_temp(
            target,
            || {
                tempfile::Builder::new()
                    .prefix(&format!(".{name}."))
                    .suffix(".staged")
                    .tempdir_in(&parent)
            },
            |t| t.path().to_path_buf(),
        )?;
        let staged = Staged {
            target: target.to_path_buf(),
            name,
            stage,
            kind,
            marker,
            _record: record,
        };
        let path = staged.staged_path();
        self.staged.push(staged);
        Ok(path)
    }

    /// Renames every staged output into place; fails, putting back what it had replaced, when one of them
    /// was not written or cannot be renamed. Targets that existed are replaced (a folder only when it still
    /// may be, see [`Outputs::folder`]).
    ///
    /// ```
    /// let dir = tempfile::tempdir().unwrap();
    /// let (a, b) = (dir.path().join("a.txt"), dir.path().join("b.txt"));
    /// std::fs::write(&a, "old a").unwrap();
    /// let mut o = codedcam_io::atomic::Outputs::new();
    /// let sa = o.file(&a).unwrap();
    /// let _sb = o.file(&b).unwrap();
    /// std::fs::write(&sa, "new a").unwrap(); // b is never written: the set fails as a whole
    /// assert!(o.commit().is_err());
    /// assert_eq!(std::fs::read_to_string(&a).unwrap(), "old a");
    /// assert!(!b.exists());
    /// assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    /// ```
    pub fn commit(self) -> Result<()> {
        if self.staged.is_empty() {
            return Ok(());
        }
        for s in &self.staged {
            let p = s.staged_path();
            let written = match s.kind {
                OutputKind::File => p.is_file(),
                OutputKind::Folder => p.is_dir(),
            };
            if !written {
                return Err(parameter(
                    &s.target,
                    "was not written (an earlier step failed); no output of this command was put in place",
                ));
            }
            if s.kind == OutputKind::Folder {
                check_replaceable_folder(&s.target, s.marker.as_deref())?;
            }
        }
        let reg = registry();
        if reg.closed {
            return Err(Error::io(
                &self.staged[0].target,
                "not renamed into place: the process is being interrupted",
                std::io::Error::from(std::io::ErrorKind::Interrupted),
            ));
        }
        // (target, backup of what it replaced) of every output renamed so far.
        let mut done: Vec<(&Path, Option<PathBuf>)> = vec![];
        let mut failure = None;
        for s in &self.staged {
            let backup = s.stage.path().join(".replaced");
            let had = fs::symlink_metadata(&s.target).is_ok();
            if had && let Err(e) = fs::rename(&s.target, &backup) {
                failure = Some(Error::io(&s.target, "cannot move the old version aside", e));
                break;
            }
            if let Err(e) = fs::rename(s.staged_path(), &s.target) {
                if had {
                    let _ = fs::rename(&backup, &s.target);
                }
                failure = Some(Error::io(
                    &s.target,
                    "cannot rename the staged output into place",
                    e,
                ));
                break;
            }
            done.push((&s.target, had.then_some(backup)));
        }
        if let Some(e) = failure {
            for (target, backup) in done.into_iter().rev() {
                let _ = if target.is_dir() {
                    fs::remove_dir_all(target)
                } else {
                    fs::remove_file(target)
                };
                if let Some(b) = backup {
                    let _ = fs::rename(b, target);
                }
            }
            drop(reg);
            return Err(e);
        }
        drop(reg);
        // The staging folders (holding the replaced versions) are removed as `self` drops.
        Ok(())
    }
}

/// Whether `dir` may be written as a folder output: its parent exists; it does not exist, or it is a folder
/// that is empty, holds only `frame_*.png` files, or holds the file `marker`.
fn check_replaceable_folder(dir: &Path, marker: Option<&str>) -> Result<()> {
    parent_of(dir)?;
    if dir.is_dir() && marker.is_some_and(|m| dir.join(m).is_file()) {
        return Ok(());
    }
    if dir.is_dir() {
        if let Err(other) = replaceable(dir)? {
            return Err(parameter(
                dir,
                format!(
                    "refusing to replace this folder: it holds '{other}', which is not a frame_*.png file \
                     written by codedcam; choose another output folder or empty this one"
                ),
            ));
        }
    } else if fs::symlink_metadata(dir).is_ok() {
        return Err(parameter(
            dir,
            "cannot write a folder: a file of that name exists",
        ));
    }
    Ok(())
}
