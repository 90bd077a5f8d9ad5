//! Output files that are either complete or absent.
//!
//! [`AtomicFile`] writes to a temporary file in the same directory as the
//! final path (`.NAME.PID.N.tmp`) and renames it into place only in
//! [`AtomicFile::commit`], after a flush and an `fsync`. A run that fails
//! drops the writer, which removes the temporary file; a run that is killed
//! leaves at most the hidden temporary file, never a file at the final path
//! that a later step (replay, a report) could take for a finished output.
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
            // The cause is printed too: `comcal` prints only the top error.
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
            Self::Conflict { .. } => None,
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

/// An output written to a temporary file and renamed into place when
/// complete. Dropping it without [`AtomicFile::commit`] removes the
/// temporary file. Write errors name the output file.
#[derive(Debug)]
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    out: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Start writing the output `path` (nothing appears at `path` yet).
    pub fn create(path: &Path) -> Result<Self, OutputError> {
        let create_err = |source| OutputError::Create {
            path: path.to_path_buf(),
            source,
        };
        let name = path.file_name().ok_or_else(|| {
            create_err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "the path names no file",
            ))
        })?;
        if path.is_dir() {
            return Err(create_err(io::Error::new(
                io::ErrorKind::IsADirectory,
                "the path is a directory",
            )));
        }
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".{}.{n}.tmp", std::process::id()));
        let tmp = dir.join(tmp_name);
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(create_err)?;
        Ok(Self {
            path: path.to_path_buf(),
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
    pub fn commit(mut self) -> Result<PathBuf, OutputError> {
        let Some(out) = self.out.take() else {
            return Err(self.write_err(io::Error::other("already closed")));
        };
        let file = out
            .into_inner()
            .map_err(|e| self.write_err(e.into_error()))?;
        file.sync_all().map_err(|e| self.write_err(e))?;
        drop(file);
        std::fs::rename(&self.tmp, &self.path).map_err(|source| OutputError::Rename {
            path: self.path.clone(),
            source,
        })?;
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
        let _ = std::fs::remove_file(&self.tmp);
    }
}

/// Write a whole output atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<PathBuf, OutputError> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes)
        .map_err(|e| OutputError::write(path, e))?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("comcal-output-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let _ = std::fs::create_dir_all(&d);
        d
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
}
