//! What the CLI test files share: run the `comcal` binary and read its
//! output. Each test binary uses a part of it.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// Run `comcal` with these arguments and wait for it.
pub fn comcal(args: &[&str]) -> Output {
    match Command::new(env!("CARGO_BIN_EXE_comcal"))
        .args(args)
        .output()
    {
        Ok(o) => o,
        Err(e) => unreachable!("cannot start comcal: {e}"),
    }
}

/// Its standard output as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Its standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A directory of its own for one test in the temporary directory, removed
/// when dropped (a failing test unwinds through the drop too), so that
/// `cargo test` leaves nothing behind.
#[derive(Debug)]
pub struct TempDir(std::path::PathBuf);

impl TempDir {
    /// `comcal-TAG-PID` in the temporary directory, empty.
    pub fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("comcal-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let _ = std::fs::create_dir_all(&d);
        Self(d)
    }
}

impl std::ops::Deref for TempDir {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

impl AsRef<std::path::Path> for TempDir {
    fn as_ref(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A file named `name` in a [`TempDir`] of its own, the directory removed
/// when dropped.
#[derive(Debug)]
pub struct TempFile {
    _dir: TempDir,
    file: std::path::PathBuf,
}

impl TempFile {
    /// `comcal-TAG-NAME-PID/NAME` in the temporary directory.
    pub fn new(tag: &str, name: &str) -> Self {
        let dir = TempDir::new(&format!("{tag}-{name}"));
        let file = dir.join(name);
        Self { _dir: dir, file }
    }
}

impl std::ops::Deref for TempFile {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.file
    }
}

impl AsRef<std::path::Path> for TempFile {
    fn as_ref(&self) -> &std::path::Path {
        &self.file
    }
}

/// Read a JSON file (a Monte Carlo shard), change it, write it back: an
/// edit as a user or a forger would make it.
pub fn edit_json(file: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let mut v: serde_json::Value = std::fs::read_to_string(file)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    f(&mut v);
    let _ = std::fs::write(file, v.to_string());
}

/// Merging `files` is exit 2, with no statistics, and a message naming
/// `file` and saying each of `what`.
pub fn merge_refused(files: &[&Path], file: &Path, what: &[&str]) {
    let name = |p: &Path| p.to_str().unwrap_or_default().to_string();
    let mut args = vec!["montecarlo-merge".to_string()];
    args.extend(files.iter().map(|f| name(f)));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = comcal(&args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(&name(file)), "names {}: {err}", file.display());
    for w in what {
        assert!(err.contains(w), "says '{w}': {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    assert!(stdout(&o).is_empty(), "no statistics: {}", stdout(&o));
}

/// `comcal run` on the scenario file `file` refused: exit 2, its message
/// containing every one of `needles`, nothing flown.
pub fn run_refused(test: &str, file: &str, needles: &[&str]) {
    let o = comcal(&["run", "--scenario", file, "--duration", "5", "--quiet"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{test}: {err}");
    for n in needles {
        assert!(err.contains(n), "{test}: '{n}' not in: {err}");
    }
    assert!(stdout(&o).is_empty(), "{test}: nothing was flown");
}
