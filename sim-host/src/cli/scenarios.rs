//! `comcal scenarios` and `comcal scenarios show NAME`.

use super::error::CliError;
use super::overrides::SetArgs;
use crate::scenario::{builtins, Scenario};
use std::process::ExitCode;

/// `comcal scenarios`.
pub fn list_scenarios() -> Result<ExitCode, CliError> {
    for s in builtins() {
        println!("{:<16} {:>6.0} s  {}", s.name, s.duration_s, s.description);
    }
    Ok(ExitCode::SUCCESS)
}

/// `comcal scenarios show NAME`: every key, defaults included.
pub fn show_scenario(name: &str, set: &SetArgs) -> Result<ExitCode, CliError> {
    let s = set.apply(&Scenario::load(name)?)?;
    print!("{}", s.to_toml_every_key()?);
    Ok(ExitCode::SUCCESS)
}
