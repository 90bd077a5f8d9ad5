//! `montecarlo-merge` refuses hand-edited shards: one test per cause. Each
//! shard comes from a tiny real campaign and is edited with serde_json;
//! every refusal is exit 2 naming the shard, the run and the field.

mod common;
use common::{comcal, edit_json as edit, merge_refused as refused, stderr};

use serde_json::Value;
use std::path::{Path, PathBuf};

/// A per-test directory, removed when the test ends, failed or not.
struct TempDir(PathBuf);

impl TempDir {
    fn new(test: &str) -> Self {
        let d = std::env::temp_dir().join(format!("comcal-merge-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let _ = std::fs::create_dir_all(&d);
        Self(d)
    }

    fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap_or_default()
}

/// Runs `range` of the 5 s campaign of seed 1, as a shard in `file`.
fn shard(file: &Path, range: &str) {
    let o = comcal(&[
        "montecarlo",
        "--quiet",
        "--duration",
        "5",
        "--seed-range",
        range,
        "--out",
        path(file),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// One shard of runs 0..2, edited by `f`, is refused saying `what`.
fn one_edit_refused(test: &str, f: impl FnOnce(&mut Value), what: &[&str]) {
    let d = TempDir::new(test);
    let a = d.join("a.json");
    shard(&a, "0..2");
    // The edit must be what is refused: the shard merges before it.
    let o = comcal(&["montecarlo-merge", path(&a)]);
    assert!(o.status.success(), "{}", stderr(&o));
    edit(&a, f);
    refused(&[&a], &a, what);
}

fn summary(v: &mut Value) -> &mut Value {
    &mut v["runs"][1]["summary"]
}

#[test]
fn a_negative_or_zero_sigma_is_refused() {
    one_edit_refused(
        "sigma-neg",
        |v| summary(v)["sigma_um"][0] = (-3.0).into(),
        &["run 1: sigma_um[0] = -3 in an ok run: a sigma is positive"],
    );
    one_edit_refused(
        "sigma-zero",
        |v| summary(v)["sigma_um"][2] = 0.0.into(),
        &["run 1: sigma_um[2] = 0 in an ok run"],
    );
}

#[test]
fn an_error_that_is_not_estimate_minus_truth_is_refused() {
    one_edit_refused(
        "error",
        |v| summary(v)["error_um"][0] = 2.5e5.into(),
        &["run 1: error_um[0] = 250000 is not estimate_um[0] - truth_um[0]"],
    );
    one_edit_refused(
        "model-error",
        |v| summary(v)["accel_model"]["error_um"][1] = 1.0.into(),
        &["accel_model.error_um[1] = 1 is not accel_model.estimate_um[1] - truth_um[1]"],
    );
    one_edit_refused(
        "rms",
        |v| summary(v)["rms_error_um"] = 1.0.into(),
        &["rms_error_um = 1 is not the RMS of error_um"],
    );
    // The truth edited with the error kept consistent: not the scenario's.
    one_edit_refused(
        "truth",
        |v| {
            let s = summary(v);
            let t = s["truth_um"][0].as_f64().unwrap_or_default();
            let e = s["estimate_um"][0].as_f64().unwrap_or_default();
            s["truth_um"][0] = (t + 1.0).into();
            s["error_um"][0] = (e - (t + 1.0)).into();
        },
        &["truth_um", "is not the shard's scenario's offset"],
    );
}

#[test]
fn a_tilt_that_contradicts_its_samples_over_the_limit_is_refused() {
    // 99 nrad with 0 samples over, on the summary alone and on its beam.
    one_edit_refused(
        "tilt-summary",
        |v| summary(v)["max_tilt_nrad"]["primary"] = 99.0.into(),
        &["max_tilt_nrad 99/", "is not the worst of its beams"],
    );
    one_edit_refused(
        "tilt-beam",
        |v| {
            let s = summary(v);
            s["max_tilt_nrad"]["primary"] = 99.0.into();
            s["beams"][0]["max_tilt_nrad"] = 99.0.into();
        },
        &[
            "beam A->B: max_tilt_nrad = 99 is over theta_max",
            "0 samples_over_limit",
        ],
    );
    // Under the limit with samples over.
    one_edit_refused(
        "samples",
        |v| {
            let s = summary(v);
            s["samples_over_limit"] = 6.into();
            s["beams"][0]["samples_over_limit"] = 6.into();
            s["beams"][0]["over_limit_s"] = serde_json::json!([1.0, 2.0]);
            s["over_limit_s"] = serde_json::json!({"primary": [1.0, 2.0]});
        },
        &[
            "beam A->B: max_tilt_nrad = ",
            "is under theta_max",
            "with 6 samples_over_limit",
        ],
    );
    one_edit_refused(
        "samples-sum",
        |v| summary(v)["samples_over_limit"] = 6.into(),
        &["samples_over_limit = 6 is not the sum over its beams, 0"],
    );
}

#[test]
fn a_run_that_is_not_of_its_shard_is_refused() {
    one_edit_refused(
        "run-scenario",
        |v| summary(v)["scenario"] = "paper".into(),
        &["run 1: scenario 'paper' is not the shard's 'optimal'"],
    );
    one_edit_refused(
        "run-float",
        |v| summary(v)["fsw_float"] = "f32".into(),
        &["run 1: fsw_float f32 is not the shard's f64"],
    );
    one_edit_refused(
        "run-sim-s",
        |v| summary(v)["sim_s"] = 2.5.into(),
        &["run 1: sim_s = 2.5 is not the 5 s the shard's scenario simulates"],
    );
    one_edit_refused(
        "run-rejected",
        |v| summary(v)["frames_rejected"] = 5.into(),
        &["frames_rejected = 5 is not the sum of rejected_by_reason, 0"],
    );
}

#[test]
fn a_shard_whose_float_type_contradicts_its_scenario_is_refused() {
    one_edit_refused(
        "shard-float",
        |v| v["fsw_float"] = "f32".into(),
        &["fsw_float says f32 but its own scenario_toml says onboard.float = \"f64\""],
    );
}

#[test]
fn a_run_outside_its_shards_seed_range_is_refused() {
    one_edit_refused(
        "range",
        |v| v["seed_range"] = serde_json::json!([0, 1]),
        &["run 1 is outside its seed_range 0..1"],
    );
    // A run taken out of a shard leaves its range short.
    one_edit_refused(
        "range-short",
        |v| {
            if let Some(r) = v["runs"].as_array_mut() {
                r.pop();
            }
        },
        &["its seed_range 0..2 holds 2 runs, the shard 1"],
    );
}

#[test]
fn unknown_and_missing_fields_are_refused() {
    one_edit_refused(
        "unknown-summary",
        |v| summary(v)["tilt_note"] = "x".into(),
        &[
            "not a shard file of this comcal version",
            "unknown field `tilt_note`",
        ],
    );
    one_edit_refused(
        "unknown-top",
        |v| v["comment"] = "x".into(),
        &["unknown field `comment`"],
    );
    one_edit_refused(
        "unknown-beam",
        |v| summary(v)["beams"][0]["note"] = 1.into(),
        &["unknown field `note`"],
    );
    one_edit_refused(
        "missing-summary",
        |v| {
            if let Some(s) = summary(v).as_object_mut() {
                s.remove("fsw_health");
            }
        },
        &["missing field `fsw_health`"],
    );
    one_edit_refused(
        "missing-range",
        |v| {
            if let Some(s) = v.as_object_mut() {
                s.remove("seed_range");
            }
        },
        &["missing field `seed_range`"],
    );
}

#[test]
fn shards_of_two_builds_are_refused_naming_both() {
    let d = TempDir::new("builds");
    let (a, b) = (d.join("a.json"), d.join("b.json"));
    shard(&a, "0..1");
    shard(&b, "1..2");
    edit(&b, |v| v["build"]["commit"] = "0123456789abcdef".into());
    refused(
        &[&a, &b],
        &b,
        &[
            "written by comcal 0.1.0 at commit 0123456789abcdef",
            path(&a),
            "are not merged",
        ],
    );
    edit(&b, |v| v["build"]["protocol_version"] = 6.into());
    refused(&[&a, &b], &b, &["protocol 6"]);
}

#[test]
fn a_shard_that_records_no_build_is_refused() {
    let d = TempDir::new("no-build");
    let a = d.join("a.json");
    shard(&a, "0..1");
    edit(&a, |v| {
        if let Some(s) = v.as_object_mut() {
            s.remove("build");
        }
    });
    refused(&[&a], &a, &["which build wrote it is unknown", "re-run it"]);
}

#[test]
fn a_shard_records_its_build() {
    let d = TempDir::new("build");
    let a = d.join("a.json");
    shard(&a, "0..1");
    let v: Value = std::fs::read_to_string(&a)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    assert_eq!(v["build"]["comcal_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(v["build"]["protocol_version"], protocol::PROTOCOL_VERSION);
    let commit = v["build"]["commit"].as_str().unwrap_or_default();
    assert!(
        commit == "unknown"
            || (commit.len() == 40 && commit.bytes().all(|c| c.is_ascii_hexdigit())),
        "{commit}"
    );
    assert_eq!(v["seed_range"], serde_json::json!([0, 1]));
}
