//! Shard files: reserved before any run, written whole, read back.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::output::{AtomicFile, OutputError};

use super::campaign::Shard;

/// A shard file that cannot be read or written.
#[derive(Debug)]
pub enum ShardFileError {
    /// The output cannot be created there (checked before any run).
    NotWritable {
        /// The shard path asked for.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The output path is a directory.
    IsDirectory {
        /// The shard path asked for.
        path: PathBuf,
    },
    /// Writing or renaming the shard failed.
    Write {
        /// The shard path asked for.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Serialising the shard failed.
    Encode {
        /// The shard path asked for.
        path: PathBuf,
        /// Why.
        source: serde_json::Error,
    },
    /// A shard file cannot be read.
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A file is not a shard (or one from before scenarios were recorded).
    Parse {
        /// The file.
        path: PathBuf,
        /// Why.
        source: serde_json::Error,
    },
    /// A shard records no build (comcal version, commit, protocol version):
    /// one from before builds were recorded.
    UnknownBuild {
        /// The file.
        path: PathBuf,
    },
    /// A field every shard has is missing.
    Missing {
        /// The file.
        path: PathBuf,
        /// The field, as a JSON path (`runs[0].summary.faults.injected`).
        field: String,
    },
}

impl std::fmt::Display for ShardFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotWritable { path, source } => write!(
                f,
                "--out {}: cannot write a shard there ({source}); nothing was simulated",
                path.display()
            ),
            Self::IsDirectory { path } => write!(
                f,
                "--out {}: is a directory; give the shard's file name; nothing was simulated",
                path.display()
            ),
            Self::Write { path, source } => {
                write!(f, "{}: writing the shard failed: {source}", path.display())
            }
            Self::Encode { path, source } => {
                write!(f, "{}: encoding the shard failed: {source}", path.display())
            }
            Self::Read { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Parse { path, source } => write!(
                f,
                "{}: not a shard file of this comcal version: {source}",
                path.display()
            ),
            Self::UnknownBuild { path } => write!(
                f,
                "{}: records no build (comcal version, commit, protocol version): which build wrote it is unknown, so its numerics cannot be matched; re-run it with this comcal ({})",
                path.display(),
                super::campaign::Build::this()
            ),
            Self::Missing { path, field } => write!(
                f,
                "{}: not a shard file of this comcal version: missing field `{field}`",
                path.display()
            ),
        }
    }
}

impl std::error::Error for ShardFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::NotWritable { source, .. }
            | Self::Write { source, .. }
            | Self::Read { source, .. } => Some(source),
            Self::Encode { source, .. } | Self::Parse { source, .. } => Some(source),
            Self::IsDirectory { .. } | Self::UnknownBuild { .. } | Self::Missing { .. } => None,
        }
    }
}

/// A shard output reserved before the campaign runs: its temporary sibling
/// is created (so a missing or read-only directory fails at once) and renamed
/// onto the asked-for path only when the shard is complete (a device or a
/// FIFO is written through, see [`crate::output`]). Dropped without
/// `commit`, the temporary file is removed.
#[derive(Debug)]
pub struct PendingShard {
    file: AtomicFile,
}

impl PendingShard {
    /// Reserve `path`: fails if its directory is missing or not writable, or
    /// if `path` is a directory or anything else comcal does not replace.
    pub fn reserve(path: &Path) -> Result<Self, ShardFileError> {
        if path.is_dir() {
            return Err(ShardFileError::IsDirectory { path: path.into() });
        }
        let file = AtomicFile::create(path).map_err(|e| ShardFileError::NotWritable {
            path: path.into(),
            source: match e {
                OutputError::Create { source, .. } => source,
                other => std::io::Error::other(other.to_string()),
            },
        })?;
        Ok(Self { file })
    }

    /// The path the shard goes to.
    pub fn path(&self) -> &Path {
        self.file.path()
    }

    /// Write the shard to the temporary file and rename it into place.
    pub fn commit(mut self, shard: &Shard) -> Result<(), ShardFileError> {
        let path = self.file.path().to_path_buf();
        let text =
            serde_json::to_string_pretty(shard).map_err(|source| ShardFileError::Encode {
                path: path.clone(),
                source,
            })?;
        let write = |e: OutputError| ShardFileError::Write {
            path: path.clone(),
            source: match e {
                OutputError::Write { source, .. } | OutputError::Rename { source, .. } => source,
                other => std::io::Error::other(other.to_string()),
            },
        };
        self.file
            .write_all(text.as_bytes())
            .map_err(|e| write(OutputError::write(&path, e)))?;
        self.file.commit().map_err(write)?;
        Ok(())
    }
}

/// The first key that `written` (a value as comcal writes it) has and
/// `input` lacks, as a JSON path: a field the typed parse filled in with a
/// default (an `Option` is `None` when missing) although every file comcal
/// writes has it.
pub fn missing_key(input: &serde_json::Value, written: &serde_json::Value) -> Option<String> {
    use serde_json::Value;
    let join = |head: String, tail: String| {
        if tail.starts_with('[') {
            format!("{head}{tail}")
        } else {
            format!("{head}.{tail}")
        }
    };
    match (input, written) {
        (Value::Object(i), Value::Object(w)) => w.iter().find_map(|(k, wv)| match i.get(k) {
            None => Some(k.clone()),
            Some(iv) => missing_key(iv, wv).map(|p| join(k.clone(), p)),
        }),
        (Value::Array(i), Value::Array(w)) => i
            .iter()
            .zip(w)
            .enumerate()
            .find_map(|(n, (iv, wv))| missing_key(iv, wv).map(|p| join(format!("[{n}]"), p))),
        _ => None,
    }
}

/// Read a shard file: strictly (unknown fields and missing ones refused),
/// and only one that says which build wrote it.
pub fn read_shard(path: &Path) -> Result<Shard, ShardFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| ShardFileError::Read {
        path: path.into(),
        source,
    })?;
    parse_shard(&text, path)
}

/// A shard's text checked as [`read_shard`] checks a file's, `path` naming
/// it in a refusal (a shard that came over a network, e.g. from a Dask
/// worker, with the name of its task).
pub fn parse_shard(text: &str, path: &Path) -> Result<Shard, ShardFileError> {
    let parse = |source| ShardFileError::Parse {
        path: path.into(),
        source,
    };
    let value: serde_json::Value = serde_json::from_str(text).map_err(parse)?;
    if value.is_object() && value.get("build").is_none() {
        return Err(ShardFileError::UnknownBuild { path: path.into() });
    }
    let shard: Shard = serde_json::from_str(text).map_err(parse)?;
    let written = serde_json::to_value(&shard).map_err(parse)?;
    if let Some(field) = missing_key(&value, &written) {
        return Err(ShardFileError::Missing {
            path: path.into(),
            field,
        });
    }
    Ok(shard)
}
