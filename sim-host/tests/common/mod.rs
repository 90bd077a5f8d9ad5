//! What the CLI test files share: run the `comcal` binary and read its
//! output. Each test binary uses a part of it.
#![allow(dead_code)]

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
