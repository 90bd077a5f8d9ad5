//! Output files that are either complete or absent.
//!
//! [`AtomicFile`] writes a new path or a regular file to a temporary file
//! in the same directory as the final path (`.NAME.PID.N.tmp`) and renames
//! it into place only in [`AtomicFile::commit`], after a flush and an
//! `fsync`. A run that fails drops the writer, which removes the temporary
//! file; a run interrupted by SIGINT or SIGTERM has its temporaries removed
//! by [`remove_live_temporaries`] (the registry of every temporary alive);
//! only a run killed outright leaves the hidden temporary file, never a file
//! at the final path that a later step could take for a finished output.
//!
//! A path that exists and is not a regular file is never replaced: a
//! symbolic link to a regular file has its target written atomically (the
//! link stays), a character device or a FIFO (`/dev/null`, `/dev/stdout`)
//! is written through, and a directory, block device, socket or dangling
//! link is refused ([`check_output`] says so before anything is simulated).
//!
//! [`check_distinct`] is run before anything is simulated: it refuses an
//! output that names one of the inputs (a scenario file, a firmware ELF, a
//! log being replayed) or another output, comparing canonicalised paths (for
//! a file that does not exist yet, its nearest existing ancestor is
//! canonicalised and the rest appended) and, for files that exist, the
//! device and inode (hard links).

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

/// Why an output could not be written, or may not be.
#[derive(Debug)]
pub enum OutputError {
    /// The temporary file next to the output could not be created.
    Create {
        /// The output's final path.
        path: PathBuf,
        /// The underlying error.
        source: io::Error,
    },
    /// Writing, flushing or syncing the output failed (a full disk, say).
    Write {
        /// The output's final path.
        path: PathBuf,
        /// The underlying error.
        source: io::Error,
    },
    /// The finished output could not be renamed into place.
    Rename {
        /// The output's final path.
        path: PathBuf,
        /// The underlying error.
        source: io::Error,
    },
    /// A path could not be resolved for the conflict check.
    Resolve {
        /// The path as given.
        path: PathBuf,
        /// The underlying error.
        source: io::Error,
    },
    /// An output refused before anything is simulated, named by its flag.
    Refused {
        /// The command-line flag that named it (`--log`).
        flag: &'static str,
        /// The path as given.
        path: PathBuf,
        /// Why, in words (the OS error included, if any).
        reason: String,
    },
    /// An output names an input or another output.
    Conflict {
        /// The output as given.
        output: PathBuf,
        /// The input or output it collides with, as given.
        other: PathBuf,
        /// Whether `other` is an input (else another output).
        other_is_input: bool,
    },
}

impl std::fmt::Display for OutputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Refused { flag, path, reason } => write!(
                f,
                "{flag} {}: {reason}; nothing was simulated",
                path.display()
            ),
            Self::Create { path, source } => {
                write!(f, "cannot create {}: {source}", path.display())
            }
            Self::Write { path, source } => write!(f, "writing {}: {source}", path.display()),
            Self::Rename { path, source } => write!(
                f,
                "cannot move the finished {} into place: {source}",
                path.display()
            ),
            Self::Resolve { path, source } => {
                write!(f, "cannot resolve path {}: {source}", path.display())
            }
            Self::Conflict {
                output,
                other,
                other_is_input,
            } => {
                let what = if *other_is_input {
                    "the input"
                } else {
                    "another output"
                };
                write!(
                    f,
                    "output {} is the same file as {what} {}: refusing to overwrite it",
                    output.display(),
                    other.display()
                )
            }
        }
    }
}

impl std::error::Error for OutputError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Create { source, .. }
            | Self::Write { source, .. }
            | Self::Rename { source, .. }
            | Self::Resolve { source, .. } => Some(source),
            Self::Conflict { .. } | Self::Refused { .. } => None,
        }
    }
}

impl OutputError {
    /// A write error of the output `path`; an error that already names its
    /// output (from an [`AtomicFile`]) is unwrapped, not named twice.
    pub fn write(path: &Path, e: io::Error) -> Self {
        if e.get_ref().is_some_and(|inner| inner.is::<OutputError>()) {
            if let Some(inner) = e.into_inner() {
                if let Ok(own) = inner.downcast::<OutputError>() {
                    return *own;
                }
            }
            return Self::Write {
                path: path.to_path_buf(),
                source: io::Error::other("write failed"),
            };
        }
        Self::Write {
            path: path.to_path_buf(),
            source: e,
        }
    }
}

/// Where a path will point: canonicalised if it exists, else its nearest
/// existing ancestor canonicalised with the rest of the path appended.
pub fn resolve(path: &Path) -> Result<PathBuf, OutputError> {
    let resolve_err = |source| OutputError::Resolve {
        path: path.to_path_buf(),
        source,
    };
    let abs = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir().map_err(resolve_err)?.join(path)
    };
    let mut existing = abs.as_path();
    let mut rest = Vec::new();
    loop {
        match std::fs::canonicalize(existing) {
            Ok(mut p) => {
                for part in rest.iter().rev() {
                    p.push(part);
                }
                return Ok(p);
            }
            Err(e) => match (existing.parent(), existing.file_name()) {
                (Some(parent), Some(name)) => {
                    rest.push(name.to_os_string());
                    existing = parent;
                }
                _ => return Err(resolve_err(e)),
            },
        }
    }
}

/// Device and inode of an existing file, to catch hard links.
#[cfg(unix)]
fn file_id(path: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

#[cfg(not(unix))]
fn file_id(_path: &Path) -> Option<(u64, u64)> {
    None
}

/// Refuse an output that is the same file as an input or as another output.
pub fn check_distinct(inputs: &[&Path], outputs: &[&Path]) -> Result<(), OutputError> {
    let key = |p: &Path| -> Result<(PathBuf, Option<(u64, u64)>), OutputError> {
        Ok((resolve(p)?, file_id(p)))
    };
    let ins = inputs
        .iter()
        .map(|p| key(p))
        .collect::<Result<Vec<_>, _>>()?;
    let outs = outputs
        .iter()
        .map(|p| key(p))
        .collect::<Result<Vec<_>, _>>()?;
    let same = |a: &(PathBuf, Option<(u64, u64)>), b: &(PathBuf, Option<(u64, u64)>)| {
        a.0 == b.0 || matches!((a.1, b.1), (Some(x), Some(y)) if x == y)
    };
    for (i, o) in outs.iter().enumerate() {
        let output = || {
            outputs
                .get(i)
                .copied()
                .unwrap_or(Path::new(""))
                .to_path_buf()
        };
        for (j, inp) in ins.iter().enumerate() {
            if same(o, inp) {
                return Err(OutputError::Conflict {
                    output: output(),
                    other: inputs
                        .get(j)
                        .copied()
                        .unwrap_or(Path::new(""))
                        .to_path_buf(),
                    other_is_input: true,
                });
            }
        }
        for (j, other) in outs.iter().enumerate().skip(i + 1) {
            if same(o, other) {
                return Err(OutputError::Conflict {
                    output: output(),
                    other: outputs
                        .get(j)
                        .copied()
                        .unwrap_or(Path::new(""))
                        .to_path_buf(),
                    other_is_input: false,
                });
            }
        }
    }
    Ok(())
}

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A temporary this process created and has not yet renamed or removed.
#[derive(Debug, PartialEq, Eq)]
enum Live {
    File(PathBuf),
    Dir(PathBuf),
}

/// Every live temporary, so that an interrupted run can remove them all.
/// Temporaries are created and renamed with the lock held: the signal
/// handler, which keeps it until the process exits, never misses one.
static LIVE: Mutex<Vec<Live>> = Mutex::new(Vec::new());

fn live() -> MutexGuard<'static, Vec<Live>> {
    // A writer that panicked left the list itself intact.
    LIVE.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn forget(reg: &mut Vec<Live>, what: &Live) {
    reg.retain(|l| l != what);
}

/// Remove every live temporary (files first, then scratch directories) and
/// return how many were removed. The registry stays locked until the process
/// exits, so call this only on the way out (the SIGINT handler).
pub fn remove_live_temporaries() -> usize {
    let reg = live();
    let mut removed = 0;
    for l in reg.iter() {
        if let Live::File(p) = l {
            removed += usize::from(std::fs::remove_file(p).is_ok());
        }
    }
    for l in reg.iter() {
        if let Live::Dir(p) = l {
            removed += usize::from(std::fs::remove_dir_all(p).is_ok());
        }
    }
    // Held until exit: no temporary can be created after the count.
    std::mem::forget(reg);
    removed
}

/// A scratch directory removed when dropped, or by an interrupted run.
#[derive(Debug)]
pub struct ScratchDir(PathBuf);

impl ScratchDir {
    /// Create the directory `path` (and its parents).
    pub fn create(path: &Path) -> io::Result<Self> {
        let mut reg = live();
        std::fs::create_dir_all(path)?;
        reg.push(Live::Dir(path.to_path_buf()));
        Ok(Self(path.to_path_buf()))
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let mut reg = live();
        let _ = std::fs::remove_dir_all(&self.0);
        forget(&mut reg, &Live::Dir(self.0.clone()));
    }
}

/// How an existing path (or a new one) is written.
#[derive(Debug, PartialEq, Eq)]
enum Kind {
    /// A new path or a regular file (through any symbolic links: the file
    /// is at the path given): written to a temporary and renamed.
    Atomic(PathBuf),
    /// A character device or a FIFO: opened for writing, never replaced.
    Through,
}

/// What `path` is, and how it may be written; the reason it may not.
fn kind(path: &Path) -> Result<Kind, String> {
    #[cfg(unix)]
    use std::os::unix::fs::FileTypeExt;
    let Ok(link) = std::fs::symlink_metadata(path) else {
        return Ok(Kind::Atomic(path.to_path_buf()));
    };
    let Ok(meta) = std::fs::metadata(path) else {
        return Err("is a symbolic link to a missing file (comcal replaces no link)".into());
    };
    let t = meta.file_type();
    if t.is_dir() {
        return Err("is a directory".into());
    }
    if t.is_file() {
        if !link.file_type().is_symlink() {
            return Ok(Kind::Atomic(path.to_path_buf()));
        }
        // The link stays; its target is the file written.
        return std::fs::canonicalize(path)
            .map(Kind::Atomic)
            .map_err(|e| format!("cannot resolve the symbolic link: {e}"));
    }
    #[cfg(unix)]
    if t.is_char_device() || t.is_fifo() {
        return Ok(Kind::Through);
    }
    #[cfg(unix)]
    if t.is_block_device() {
        return Err(
            "is a block device (comcal writes regular files, character devices and FIFOs only)"
                .into(),
        );
    }
    Err("is neither a regular file, a character device nor a FIFO".into())
}

/// The directory a temporary sibling of `path` goes in.
fn dir_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Check, before anything is simulated, that the output `path` of `flag`
/// can be written: it names a file, is not a directory, block device,
/// socket or dangling link, and its directory exists and takes a new file
/// (a temporary is created there and removed). A device or FIFO is not
/// opened here (a FIFO would block until read).
pub fn check_output(flag: &'static str, path: &Path) -> Result<(), OutputError> {
    let refuse = |reason: String| OutputError::Refused {
        flag,
        path: path.to_path_buf(),
        reason,
    };
    if path.file_name().is_none() {
        return Err(refuse("names no file".into()));
    }
    let Kind::Atomic(target) = kind(path).map_err(refuse)? else {
        return Ok(());
    };
    let dir = dir_of(&target);
    match std::fs::metadata(&dir) {
        Err(_) => {
            return Err(refuse(format!(
                "directory {} does not exist",
                dir.display()
            )))
        }
        Ok(m) if !m.is_dir() => {
            return Err(refuse(format!("{} is not a directory", dir.display())))
        }
        Ok(_) => {}
    }
    // A name of its own: nothing takes the probe for the output's temporary.
    let probe = AtomicFile::create(&dir.join(".comcal-probe")).map_err(|e| match e {
        OutputError::Create { source, .. } => refuse(format!(
            "cannot create a file in {}: {source}",
            dir.display()
        )),
        other => refuse(other.to_string()),
    })?;
    drop(probe);
    Ok(())
}

/// Check, before anything is simulated, the directory `dir` of `flag` and
/// the `files` to be written in it: `dir` is a directory or can be created
/// (its nearest existing ancestor is a directory that takes a new file).
pub fn check_output_dir(flag: &'static str, dir: &Path, files: &[&str]) -> Result<(), OutputError> {
    let refuse = |reason: String| OutputError::Refused {
        flag,
        path: dir.to_path_buf(),
        reason,
    };
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => {
            for f in files {
                check_output(flag, &dir.join(f))?;
            }
            Ok(())
        }
        Ok(_) => Err(refuse("exists and is not a directory".into())),
        Err(_) => {
            let mut up = dir;
            while std::fs::symlink_metadata(up).is_err() {
                match up.parent() {
                    Some(p) if !p.as_os_str().is_empty() => up = p,
                    _ => {
                        up = Path::new(".");
                        break;
                    }
                }
            }
            if !up.is_dir() {
                return Err(refuse(format!("{} is not a directory", up.display())));
            }
            check_output(flag, &up.join(".comcal-probe")).map_err(|e| match e {
                OutputError::Refused { reason, .. } => refuse(reason),
                other => other,
            })
        }
    }
}

/// An output written to a temporary file and renamed into place when
/// complete, or, for a character device or a FIFO, written through. Dropping
/// it without [`AtomicFile::commit`] removes the temporary file. Write
/// errors name the output file.
#[derive(Debug)]
pub struct AtomicFile {
    path: PathBuf,
    /// Where the temporary is renamed to (the target of a symbolic link).
    target: PathBuf,
    /// Empty when there is nothing to remove (written through, or renamed).
    tmp: PathBuf,
    out: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Start writing the output `path` (nothing appears at `path` yet,
    /// unless it is a device or a FIFO, which is opened now).
    pub fn create(path: &Path) -> Result<Self, OutputError> {
        let create_err = |source| OutputError::Create {
            path: path.to_path_buf(),
            source,
        };
        let invalid = |why: String| create_err(io::Error::new(io::ErrorKind::InvalidInput, why));
        if path.file_name().is_none() {
            return Err(invalid("the path names no file".into()));
        }
        let target = match kind(path).map_err(invalid)? {
            Kind::Atomic(t) => t,
            Kind::Through => {
                let file = OpenOptions::new()
                    .write(true)
                    .open(path)
                    .map_err(create_err)?;
                return Ok(Self {
                    path: path.to_path_buf(),
                    target: path.to_path_buf(),
                    tmp: PathBuf::new(),
                    out: Some(BufWriter::with_capacity(64 * 1024, file)),
                });
            }
        };
        let name = target.file_name().unwrap_or(std::ffi::OsStr::new("out"));
        let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".{}.{n}.tmp", std::process::id()));
        let tmp = dir_of(&target).join(tmp_name);
        let mut reg = live();
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(create_err)?;
        reg.push(Live::File(tmp.clone()));
        Ok(Self {
            path: path.to_path_buf(),
            target,
            tmp,
            out: Some(BufWriter::with_capacity(64 * 1024, file)),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn write_err(&self, source: io::Error) -> OutputError {
        OutputError::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// Flush, sync and rename into place: only now does the output exist.
    /// A device or FIFO is only flushed (neither can be synced).
    pub fn commit(mut self) -> Result<PathBuf, OutputError> {
        let Some(out) = self.out.take() else {
            return Err(self.write_err(io::Error::other("already closed")));
        };
        let file = out
            .into_inner()
            .map_err(|e| self.write_err(e.into_error()))?;
        if self.tmp.as_os_str().is_empty() {
            return Ok(self.path.clone());
        }
        file.sync_all().map_err(|e| self.write_err(e))?;
        drop(file);
        let mut reg = live();
        std::fs::rename(&self.tmp, &self.target).map_err(|source| OutputError::Rename {
            path: self.path.clone(),
            source,
        })?;
        forget(&mut reg, &Live::File(self.tmp.clone()));
        // Renamed: nothing left for Drop to remove.
        self.tmp = PathBuf::new();
        Ok(self.path.clone())
    }

    fn io_err(&self, e: io::Error) -> io::Error {
        io::Error::new(e.kind(), self.write_err(e))
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let r = match self.out.as_mut() {
            Some(o) => o.write(buf),
            None => Err(io::Error::other("output already closed")),
        };
        r.map_err(|e| self.io_err(e))
    }

    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        let r = match self.out.as_mut() {
            Some(o) => o.write_all(buf),
            None => Err(io::Error::other("output already closed")),
        };
        r.map_err(|e| self.io_err(e))
    }

    fn flush(&mut self) -> io::Result<()> {
        let r = match self.out.as_mut() {
            Some(o) => o.flush(),
            None => Ok(()),
        };
        r.map_err(|e| self.io_err(e))
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.tmp.as_os_str().is_empty() {
            return;
        }
        // Close before removing; a failed write is already reported.
        if let Some(out) = self.out.take() {
            let _ = out.into_parts();
        }
        let mut reg = live();
        let _ = std::fs::remove_file(&self.tmp);
        forget(&mut reg, &Live::File(self.tmp.clone()));
    }
}

/// Write a whole output atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<PathBuf, OutputError> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes)
        .map_err(|e| OutputError::write(path, e))?;
    f.commit()
}

/// A directory of a unit test's own in the temporary directory, removed
/// when dropped (a failing test unwinds through the drop too).
#[cfg(test)]
#[derive(Debug)]
pub(crate) struct TestDir(PathBuf);

#[cfg(test)]
impl TestDir {
    /// `comcal-TAG-PID`, empty.
    pub(crate) fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("comcal-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let _ = std::fs::create_dir_all(&d);
        Self(d)
    }
}

#[cfg(test)]
impl std::ops::Deref for TestDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

#[cfg(test)]
impl AsRef<Path> for TestDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

#[cfg(test)]
impl Drop for TestDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> TestDir {
        TestDir::new(&format!("output-{name}"))
    }

    #[test]
    fn nothing_at_the_final_path_until_commit() {
        let d = dir("commit");
        let p = d.join("x.out");
        let Ok(mut f) = AtomicFile::create(&p) else {
            unreachable!()
        };
        assert!(f.write_all(b"hello").is_ok());
        assert!(!p.exists());
        assert!(f.commit().is_ok());
        assert_eq!(std::fs::read(&p).unwrap_or_default(), b"hello");
        let left: Vec<_> = std::fs::read_dir(&d)
            .map(|r| r.flatten().map(|e| e.file_name()).collect())
            .unwrap_or_default();
        assert_eq!(left.len(), 1, "no temporary left: {left:?}");
    }

    #[test]
    fn dropped_without_commit_leaves_nothing() {
        let d = dir("drop");
        let p = d.join("y.out");
        if let Ok(mut f) = AtomicFile::create(&p) {
            let _ = f.write_all(b"partial");
        }
        assert!(!p.exists());
        assert_eq!(std::fs::read_dir(&d).map(|r| r.count()).unwrap_or(99), 0);
    }

    #[test]
    fn conflicts_are_found_through_other_spellings() {
        let d = dir("conflict");
        let input = d.join("s.toml");
        let _ = std::fs::write(&input, "x");
        let other_spelling = d.join(".").join("s.toml");
        assert!(matches!(
            check_distinct(&[&input], &[&other_spelling]),
            Err(OutputError::Conflict {
                other_is_input: true,
                ..
            })
        ));
        let a = d.join("new").join("a.tlm");
        let a2 = d.join("new").join(".").join("a.tlm");
        assert!(matches!(
            check_distinct(&[], &[&a, &a2]),
            Err(OutputError::Conflict {
                other_is_input: false,
                ..
            })
        ));
        assert!(check_distinct(&[&input], &[&a, &d.join("b.csv")]).is_ok());
        #[cfg(unix)]
        {
            let link = d.join("hard.toml");
            if std::fs::hard_link(&input, &link).is_ok() {
                assert!(check_distinct(&[&input], &[&link]).is_err());
            }
        }
    }

    #[cfg(unix)]
    #[test]
    fn each_kind_of_existing_path_has_its_rule() {
        let d = dir("kinds");
        let file = d.join("f.tlm");
        let _ = std::fs::write(&file, "x");
        let link = d.join("l.tlm");
        let _ = std::os::unix::fs::symlink(&file, &link);
        let canonical = std::fs::canonicalize(&file).unwrap_or_default();
        assert_eq!(kind(&link), Ok(Kind::Atomic(canonical)));
        assert_eq!(kind(&file), Ok(Kind::Atomic(file.clone())));
        assert_eq!(
            kind(&d.join("new.tlm")),
            Ok(Kind::Atomic(d.join("new.tlm")))
        );
        assert_eq!(kind(Path::new("/dev/null")), Ok(Kind::Through));
        assert!(kind(&d).is_err_and(|e| e.contains("directory")));
        let dangling = d.join("gone.tlm");
        let _ = std::os::unix::fs::symlink(d.join("nowhere"), &dangling);
        assert!(kind(&dangling).is_err_and(|e| e.contains("missing")));
    }
}
