//! `experiments --from-json` renders only a result consistent with its own
//! schema and aggregates: one test per cause, each a copy of the committed
//! `docs/results/results.json` edited with serde_json; every refusal is
//! exit 2 naming the row (or field) and the contradiction.

mod common;
use common::{comcal, stderr, stdout};

use serde_json::Value;
use std::path::{Path, PathBuf};

/// A per-test directory, removed when the test ends, failed or not.
struct TempDir(PathBuf);

impl TempDir {
    fn new(test: &str) -> Self {
        let d = std::env::temp_dir().join(format!("comcal-exp-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let _ = std::fs::create_dir_all(&d);
        Self(d)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn committed() -> Value {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results/results.json");
    std::fs::read_to_string(p)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null)
}

/// Render the committed results edited by `f`: the exit code, stderr, and
/// whether RESULTS.md was written.
fn render(test: &str, f: impl FnOnce(&mut Value)) -> (Option<i32>, String, bool) {
    let d = TempDir::new(test);
    let mut v = committed();
    assert!(v.is_object(), "the committed results.json reads");
    f(&mut v);
    let json = d.0.join("results.json");
    let _ = std::fs::write(&json, v.to_string());
    let out = d.0.join("out");
    let o = comcal(&[
        "experiments",
        "--from-json",
        json.to_str().unwrap_or_default(),
        "--out",
        out.to_str().unwrap_or_default(),
    ]);
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "{err}");
    if o.status.code() != Some(0) {
        assert!(stdout(&o).is_empty(), "nothing rendered: {}", stdout(&o));
    }
    (o.status.code(), err, out.join("RESULTS.md").exists())
}

fn refused(test: &str, f: impl FnOnce(&mut Value), what: &[&str]) {
    let (code, err, written) = render(test, f);
    assert_eq!(code, Some(2), "{err}");
    assert!(!written, "no RESULTS.md for a refused result");
    for w in what {
        assert!(err.contains(w), "says '{w}': {err}");
    }
}

fn rows(v: &mut Value) -> &mut Vec<Value> {
    match v["rows"].as_array_mut() {
        Some(r) => r,
        None => unreachable!("the committed results have rows"),
    }
}

#[test]
fn the_committed_results_render() {
    let (code, err, written) = render("committed", |_| {});
    assert_eq!(code, Some(0), "{err}");
    assert!(written);
}

#[test]
fn a_tampered_row_is_refused() {
    refused(
        "rms",
        |v| v["rows"][3]["rms_error_um"] = 12.0.into(),
        &["row 3 ('paper design', cell t3-table3-0.3un): rms_error_um = 12 is not the RMS of rms_error_axis_um"],
    );
    refused(
        "within",
        |v| v["rows"][0]["within_3_sigma"] = 65.into(),
        &["row 0 ('sine', cell t1-sine): within_3_sigma = 65 exceeds runs_ok = 64"],
    );
    refused(
        "bound",
        |v| v["rows"][4]["bound_rms_um"] = 1.0.into(),
        &[
            "row 4",
            "bound_rms_um = 1 is below the RMS of mean_bound_um",
        ],
    );
    refused(
        "sigma",
        |v| v["rows"][4]["mean_sigma_um"][1] = (-1.0).into(),
        &["row 4", "a figure that is never negative is"],
    );
    refused(
        "mean-tilt",
        |v| v["rows"][0]["mean_max_tilt_primary_nrad"] = 100.0.into(),
        &["row 0", "exceeds the worst, max_tilt_nrad.primary"],
    );
    // Rows of one cell read the same runs: their tilt is one figure.
    refused(
        "cell-tilt",
        |v| v["rows"][18]["max_tilt_nrad"]["secondary"] = 99.0.into(),
        &["row 18", "cell t5-base", "differs from row 17's"],
    );
    refused(
        "seed",
        |v| v["run_seeds"][5] = 7.into(),
        &["run_seeds[5] = 7 is not the seed campaign seed 2026 derives for run 5"],
    );
}

#[test]
fn an_emptied_row_or_result_is_refused() {
    refused(
        "no-rows",
        |v| v["rows"] = Value::Array(Vec::new()),
        &["rows: none"],
    );
    refused(
        "runs-zero",
        |v| {
            v["rows"][2]["runs"] = 0.into();
            v["rows"][2]["runs_ok"] = 0.into();
        },
        &["row 2 ('square', cell t1-square): runs = 0 but every cell flies runs_per_cell = 64"],
    );
    // No estimate claimed, nothing failed to say why.
    refused(
        "runs-ok-zero",
        |v| v["rows"][2]["runs_ok"] = 0.into(),
        &[
            "row 2",
            "runs_ok = 0 and failed {} do not add up to runs = 64",
        ],
    );
    // Every count says no estimate but the statistics are still there.
    refused(
        "stats-left",
        |v| {
            v["rows"][2]["runs_ok"] = 0.into();
            v["rows"][2]["within_3_sigma"] = 0.into();
            v["rows"][2]["failed"] = serde_json::json!({"no_estimate": 64});
        },
        &["row 2", "runs_ok = 0 but it has error statistics"],
    );
}

#[test]
fn a_duplicated_row_or_cell_is_refused() {
    refused(
        "dup-in-cell",
        |v| {
            let r = rows(v);
            let copy = r[17].clone();
            r.insert(18, copy);
        },
        &["row 18", "cell t5-base", "duplicates row 17"],
    );
    refused(
        "dup-cell",
        |v| {
            let r = rows(v);
            let copy = r[0].clone();
            r.push(copy);
        },
        &["row 29 ('sine', cell t1-sine): its cell appears twice"],
    );
    refused(
        "dup-renamed",
        |v| {
            let r = rows(v);
            let mut copy = r[0].clone();
            copy["cell"] = "t1-sine-again".into();
            r.push(copy);
        },
        &["row 29", "its statistics are row 0's, of another cell"],
    );
    refused(
        "dup-wave",
        |v| {
            if let Some(t) = v["table1_open_loop"].as_array_mut() {
                let copy = t[0].clone();
                t.push(copy);
            }
        },
        &["table1_open_loop: waveform", "appears twice"],
    );
}

#[test]
fn unknown_and_missing_fields_are_refused() {
    refused(
        "unknown-row",
        |v| v["rows"][0]["note"] = "x".into(),
        &["not a comcal experiments result", "unknown field `note`"],
    );
    refused(
        "unknown-top",
        |v| v["extra"] = 1.into(),
        &["unknown field `extra`"],
    );
    // An Option would silently be None: a missing key is refused too.
    refused(
        "missing-duration",
        |v| {
            if let Some(o) = v.as_object_mut() {
                o.remove("duration_s");
            }
        },
        &["missing field `duration_s`"],
    );
    refused(
        "missing-row-field",
        |v| {
            if let Some(o) = v["rows"][1].as_object_mut() {
                o.remove("within_3_sigma");
            }
        },
        &["missing field `within_3_sigma`"],
    );
}
