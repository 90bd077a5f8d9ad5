//! Embeds the git commit the binary is built from (`COMCAL_GIT_COMMIT`),
//! so a Monte Carlo shard can say which build wrote it; "unknown" outside
//! a git checkout (a source tarball, a registry download); and the
//! version `comcal --version` prints, that commit and whether the tree
//! differed from it when the script ran (`COMCAL_VERSION_LONG`).

use std::path::PathBuf;
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let o = Command::new("git").args(args).output().ok()?;
    if !o.status.success() {
        return None;
    }
    let s = String::from_utf8(o.stdout).ok()?.trim().to_string();
    (!s.is_empty()).then_some(s)
}

/// Ask cargo to run this again when `git_path` (as `git rev-parse
/// --git-path` resolves it, worktrees included) changes; only for files
/// that exist, since a missing one would rerun the script on every build.
fn watch(git_path: &str) {
    let Some(p) = git(&["rev-parse", "--git-path", git_path]) else {
        return;
    };
    let mut p = PathBuf::from(p);
    if p.is_relative() {
        if let Ok(dir) = std::env::var("CARGO_MANIFEST_DIR") {
            p = PathBuf::from(dir).join(p);
        }
    }
    if p.is_file() {
        println!("cargo:rerun-if-changed={}", p.display());
    }
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let commit = git(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    watch("HEAD");
    if let Some(r) = git(&["symbolic-ref", "-q", "HEAD"]) {
        watch(&r);
    }
    // A ref that `git pack-refs` moved lives there instead.
    watch("packed-refs");
    // The index changes on every add, commit and checkout: watched so that
    // "dirty" follows them (an edit not yet added is seen at the next
    // build that reruns this script for another reason).
    watch("index");
    println!("cargo:rustc-env=COMCAL_GIT_COMMIT={commit}");
    let dirty = git(&["status", "--porcelain", "--untracked-files=no"]).is_some();
    let version = std::env::var("CARGO_PKG_VERSION").unwrap_or_default();
    let state = if dirty { ", dirty" } else { "" };
    println!("cargo:rustc-env=COMCAL_VERSION_LONG={version} (commit {commit}{state})");
}
