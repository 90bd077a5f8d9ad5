//! Golden replay: a committed telemetry log and its expected summary.
//!
//! Any numerical change in the flight software (replay differs), in the
//! truth or the sensors (a fresh run's log differs from the committed one),
//! or in the summary (JSON differs) fails here, so every such change is
//! deliberate: regenerate with
//! `UPDATE_GOLDEN=1 cargo test -p comcal-tests --test golden` and commit
//! the new files with the reason.

use sim_host::replay::replay_bytes;
use sim_host::scenario::paper;
use sim_host::sil::{run, RunOptions};
use std::path::PathBuf;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("golden")
}

const LOG: &str = "paper-60s.tlm";
const JSON: &str = "paper-60s.json";

/// The summary as JSON without the wall-clock fields, one key per line so
/// that a diff names the field.
fn canonical(summary: &sim_host::sil::RunSummary) -> String {
    let mut v = serde_json::to_value(summary).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        o.remove("wall_s");
        o.remove("sim_wall_ratio");
    }
    serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"
}

#[test]
fn golden_log_replays_bit_identically_to_its_summary() {
    let mut s = paper();
    s.duration_s = 60.0;
    let fresh_path = std::env::temp_dir().join(format!("comcal-golden-{}.tlm", std::process::id()));
    let Ok(fresh) = run(
        &s,
        &RunOptions {
            log: Some(fresh_path.clone()),
            ..RunOptions::default()
        },
    ) else {
        unreachable!("run failed")
    };
    let fresh_log = std::fs::read(&fresh_path).unwrap_or_default();
    let _ = std::fs::remove_file(&fresh_path);
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        let _ = std::fs::create_dir_all(dir());
        let _ = std::fs::write(dir().join(LOG), &fresh_log);
        let _ = std::fs::write(dir().join(JSON), canonical(&fresh.summary));
    }
    let golden_log = std::fs::read(dir().join(LOG)).unwrap_or_default();
    let golden_json = std::fs::read_to_string(dir().join(JSON)).unwrap_or_default();

    let Ok(rep) = replay_bytes(&golden_log) else {
        unreachable!("the golden log must replay")
    };
    assert!(
        rep.damage.is_empty(),
        "golden log damaged: {:?}",
        rep.damage
    );
    assert!(rep.compared > 0);
    assert_eq!(
        rep.mismatches, 0,
        "the flight software no longer reproduces the golden log (first at seq {:?})",
        rep.first_mismatch_seq
    );
    assert_eq!(
        canonical(&rep.summary),
        golden_json,
        "replayed summary differs from golden"
    );
    assert!(
        fresh_log == golden_log,
        "a fresh run no longer writes the golden log: truth, sensors or flight software changed"
    );
    assert_eq!(canonical(&fresh.summary), golden_json);
}
