//! `comcal scenarios` and `comcal scenarios show NAME`.

use super::error::CliError;
use super::overrides::SetArgs;
use crate::scenario::{builtins, twins, Scenario};
use std::process::ExitCode;

/// What a built-in is, in one word: `fault` (it flies faults, or is of
/// the `fault-` family: the accelerometer spikes are sensor noise),
/// `designed`
/// (written by `comcal design`), `twin` (a design flown with its
/// thrusters at 1e-5, `scenario/twins.rs`), `table` (a cell of one of the
/// paper's tables) or `maneuver` (built by hand: the paper's, coning, the
/// net-force channel).
pub fn kind(s: &Scenario) -> &'static str {
    if !s.truth.faults.is_empty() || s.name.starts_with("fault-") {
        "fault"
    } else if s.name.ends_with(twins::TWIN_SUFFIX) {
        // Checked before `designed`: a twin keeps its design's maneuver
        // but not its thruster knowledge, so it is not what the design wrote.
        "twin"
    } else if s.description.starts_with("Designed by `comcal design`") {
        "designed"
    } else if s.name.starts_with("table") {
        "table"
    } else {
        "maneuver"
    }
}

/// One built-in as `scenarios --json` lists it.
fn entry(s: &Scenario) -> serde_json::Value {
    let faults: Vec<serde_json::Value> = s
        .truth
        .faults
        .iter()
        .filter_map(|f| serde_json::to_value(f.kind).ok()?.get("kind").cloned())
        .collect();
    serde_json::json!({
        "name": s.name,
        "description": s.description,
        "kind": kind(s),
        "duration_s": s.duration_s,
        "seed": s.seed,
        "constellation": s.truth.constellation,
        "fsw_float": s.onboard.float.to_string(),
        "fault_kinds": faults,
    })
}

/// `comcal scenarios`, or with `json` one JSON array of [`entry`].
pub fn list_scenarios(json: bool) -> Result<ExitCode, CliError> {
    if json {
        let all: Vec<serde_json::Value> = builtins().iter().map(entry).collect();
        println!("{}", serde_json::to_string(&all)?);
        return Ok(ExitCode::SUCCESS);
    }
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

/// `comcal scenarios reference`: `docs/scenario-reference.md`.
pub fn scenario_reference() -> Result<ExitCode, CliError> {
    print!("{}", crate::reference::reference_markdown()?);
    Ok(ExitCode::SUCCESS)
}
