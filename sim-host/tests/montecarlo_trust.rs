//! comcal never prints a result it did not compute and never merges what
//! does not belong together: one test per cause. Monte Carlo shards differing
//! in any scenario field, seed or index are refused; failed runs are counted
//! apart; an unusable --out fails before simulating; a closed or full
//! standard output ends without a panic.

mod common;
use common::{comcal, edit_json as edit, stderr, stdout, TempDir};

use serde_json::Value;
use sim_host::montecarlo::{merge, run_seed, stats, RunRecord};
use sim_host::sil::RunSummary;
use sim_host::status::RunStatus;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A fresh directory for one test.
fn dir(test: &str) -> TempDir {
    TempDir::new(&format!("trust-{test}"))
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap_or_default()
}

/// Write shard `range` of a short campaign with `extra` options to `file`.
fn shard(file: &Path, range: &str, extra: &[&str]) {
    // 5 s runs unless `extra` says otherwise.
    let duration: &[&str] = if extra.contains(&"--duration") {
        &[]
    } else {
        &["--duration", "5"]
    };
    let args = [
        &[
            "montecarlo",
            "--quiet",
            "--json",
            "--seed-range",
            range,
            "--out",
            path(file),
        ][..],
        duration,
        extra,
    ]
    .concat();
    let o = comcal(&args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
}

/// Merge `files`; assert it is refused with exit 2 and a message naming
/// `file` and containing `what`, with no statistics printed.
fn refused(files: &[&Path], file: &Path, what: &str) {
    common::merge_refused(files, file, &[what]);
}

#[test]
fn matching_shards_merge_and_leave_no_temporary_file() {
    let d = dir("ok");
    let (a, b) = (d.join("a.json"), d.join("b.json"));
    shard(&a, "0..1", &[]);
    shard(&b, "1..2", &[]);
    let o = comcal(&["montecarlo-merge", path(&a), path(&b), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).unwrap_or(Value::Null);
    assert_eq!(v["runs"], 2);
    assert_eq!(v["runs_ok"], 2);
    assert_eq!(v["runs_failed"], 0);
    let names: Vec<String> = std::fs::read_dir(&d)
        .map(|r| {
            r.filter_map(Result::ok)
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    assert_eq!(names.len(), 2, "only the two shards: {names:?}");
}

#[test]
fn merge_refuses_a_different_duration() {
    let d = dir("duration");
    let (a, b) = (d.join("a.json"), d.join("b.json"));
    shard(&a, "0..1", &[]);
    shard(&b, "1..2", &["--duration", "6"]);
    refused(&[&a, &b], &b, "duration_s: 5.0 vs 6.0");
}

#[test]
fn merge_refuses_a_different_offset() {
    let d = dir("offset");
    let (a, b) = (d.join("a.json"), d.join("b.json"));
    shard(&a, "0..1", &[]);
    shard(&b, "1..2", &["--offset-um", "100,100,100"]);
    refused(&[&a, &b], &b, "truth.primary.com_offset_m");
}

#[test]
fn merge_refuses_a_different_float_type() {
    let d = dir("float");
    let (a, b) = (d.join("a.json"), d.join("b.json"));
    shard(&a, "0..1", &["--float", "f64"]);
    shard(&b, "1..2", &["--float", "f32"]);
    refused(&[&a, &b], &b, "float type f32 differs");
}

#[test]
fn merge_refuses_a_different_thrust_noise() {
    let d = dir("noise");
    let (a, b) = (d.join("a.json"), d.join("b.json"));
    shard(&a, "0..1", &[]);
    shard(&b, "1..2", &["--thrust-noise-un", "0.5"]);
    refused(&[&a, &b], &b, "thrust_noise_n");
}

#[test]
fn merge_refuses_a_different_campaign_seed() {
    let d = dir("seed");
    let (a, b) = (d.join("a.json"), d.join("b.json"));
    shard(&a, "0..1", &["--seed", "1"]);
    shard(&b, "1..2", &["--seed", "3"]);
    refused(&[&a, &b], &b, "campaign seed 3 differs");
}

#[test]
fn merge_refuses_a_forged_run_seed() {
    let d = dir("forged");
    let (a, b) = (d.join("a.json"), d.join("b.json"));
    shard(&a, "0..1", &[]);
    shard(&b, "1..2", &[]);
    edit(&b, |v| {
        let s = v["runs"][0]["seed"].as_u64().unwrap_or_default();
        v["runs"][0]["seed"] = (s ^ 1).into();
    });
    refused(&[&a, &b], &b, "the campaign derives");
}

#[test]
fn merge_refuses_a_shard_from_before_the_bound() {
    // Its runs carry no bound: averaged in as zeros they would make the
    // campaign's mean bound wrong, so such a shard is not of this version.
    let d = dir("no-bound");
    let (a, b) = (d.join("a.json"), d.join("b.json"));
    shard(&a, "0..1", &[]);
    shard(&b, "1..2", &[]);
    edit(&b, |v| {
        if let Some(s) = v["runs"][0]["summary"].as_object_mut() {
            s.remove("bound_um");
            s.remove("bound_rms_um");
        }
    });
    refused(&[&a, &b], &b, "bound_um");
}

#[test]
fn merge_refuses_a_duplicate_run() {
    let d = dir("duplicate");
    let (a, b) = (d.join("a.json"), d.join("b.json"));
    shard(&a, "0..2", &[]);
    shard(&b, "1..3", &[]);
    refused(&[&a, &b], &b, "run 1 appears in both");
}

#[test]
fn merge_refuses_a_gap() {
    let d = dir("gap");
    let (a, b) = (d.join("a.json"), d.join("b.json"));
    shard(&a, "0..1", &[]);
    shard(&b, "2..3", &[]);
    let o = comcal(&["montecarlo-merge", path(&a), path(&b)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("indices 0..3 without gaps; missing: 1"),
        "{}",
        stderr(&o)
    );
    // A campaign that does not start at 0 is a gap too.
    let o = comcal(&["montecarlo-merge", path(&b)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("missing: 0..2"), "{}", stderr(&o));
    assert!(stdout(&o).is_empty());
}

#[test]
fn merge_refuses_an_empty_set() {
    let d = dir("empty");
    let a = d.join("a.json");
    shard(&a, "0..1", &[]);
    edit(&a, |v| v["runs"] = Value::Array(Vec::new()));
    let o = comcal(&["montecarlo-merge", path(&a)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    // Its seed range says what was taken out.
    assert!(
        stderr(&o).contains("holds 1 runs, the shard 0"),
        "{}",
        stderr(&o)
    );
    assert!(!stdout(&o).contains("RMS error"), "{}", stdout(&o));
    // And no files at all is a usage error.
    let o = comcal(&["montecarlo-merge"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(merge(&[]).is_err());
}

fn rec(index: u64, e: f64, status: RunStatus) -> RunRecord {
    let seed = run_seed(1, index);
    RunRecord {
        index,
        seed,
        summary: RunSummary {
            status,
            seed,
            error_um: [e, -e, 0.5 * e],
            sigma_um: [1.0; 3],
            ..RunSummary::default()
        },
        tilt_histograms: Vec::new(),
    }
}

#[test]
fn a_failed_run_is_counted_apart_and_not_averaged() {
    let ok = [rec(0, 1.0, RunStatus::Ok), rec(2, -2.0, RunStatus::Ok)];
    // A failed run whose numbers would dominate any average it entered.
    let bad = rec(
        1,
        1e9,
        RunStatus::NoEstimate("no accelerometer update".into()),
    );
    let all = [ok[0].clone(), bad, ok[1].clone()];
    let st = stats("paper", 1, &all);
    assert_eq!((st.runs, st.runs_ok, st.runs_failed), (3, 2, 1));
    assert_eq!(st.failed_by_status.get("no_estimate"), Some(&1));
    assert_eq!(st.failed_runs.len(), 1);
    assert_eq!(st.failed_runs[0].index, 1);
    assert_eq!(st.failed_runs[0].seed, run_seed(1, 1));
    assert_eq!(st.errors, stats("paper", 1, &ok).errors);
    assert_eq!(st.errors.as_ref().map(|e| e.runs_within_3_sigma), Some(2));

    // No ok run: no statistics at all.
    let none = stats(
        "paper",
        1,
        &[rec(0, 1.0, RunStatus::ConfigRefused("x".into()))],
    );
    assert_eq!(none.errors, None);
    assert_eq!(none.failed_by_status.get("config_refused"), Some(&1));
}

#[test]
fn failed_runs_in_a_shard_are_counted_apart_and_none_ok_is_exit_4() {
    let d = dir("failed");
    let (a, one) = (d.join("a.json"), d.join("one.json"));
    shard(&a, "0..2", &[]);
    shard(&one, "0..1", &[]);
    // The summary carries its status flattened: `status` and `reason`.
    let fail = |v: &mut Value, k: usize| {
        v["runs"][k]["summary"]["status"] = "no_estimate".into();
        v["runs"][k]["summary"]["reason"] = "test".into();
    };
    edit(&a, |v| fail(v, 1));
    let o = comcal(&["montecarlo-merge", path(&a), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).unwrap_or(Value::Null);
    let o1 = comcal(&["montecarlo-merge", path(&one), "--json"]);
    let v1: Value = serde_json::from_str(stdout(&o1).trim()).unwrap_or(Value::Null);
    assert_eq!(v["runs"], 2);
    assert_eq!(v["runs_ok"], 1);
    assert_eq!(v["failed_by_status"]["no_estimate"], 1);
    assert_eq!(v["failed_runs"][0]["index"], 1);
    for k in [
        "mean_error_um",
        "rms_error_um",
        "mean_sigma_um",
        "mean_bound_um",
        "bound_rms_um",
        "max_tilt_nrad",
    ] {
        assert_eq!(v[k], v1[k], "{k}: the statistics are the ok run's alone");
    }
    let o = comcal(&["montecarlo-merge", path(&a)]);
    assert!(
        stdout(&o).contains("run    1 seed") && stdout(&o).contains("no_estimate"),
        "{}",
        stdout(&o)
    );

    edit(&a, |v| fail(v, 0));
    let o = comcal(&["montecarlo-merge", path(&a)]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stdout(&o).contains("no statistics"), "{}", stdout(&o));
    assert!(!stdout(&o).contains("RMS error"), "{}", stdout(&o));
    assert!(!stdout(&o).contains("within 3 sigma"), "{}", stdout(&o));
    let o = comcal(&["montecarlo-merge", path(&a), "--json"]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).unwrap_or(Value::Null);
    assert_eq!(v["runs_ok"], 0);
    assert!(v.get("rms_error_um").is_none(), "{v}");
}

#[test]
fn out_to_a_missing_directory_fails_before_running() {
    let missing = std::env::temp_dir()
        .join(format!("comcal-trust-{}-nosuchdir", std::process::id()))
        .join("shard.json");
    let t = Instant::now();
    // A campaign that would take a while if it ran.
    let o = comcal(&[
        "montecarlo",
        "--duration",
        "600",
        "--runs",
        "20",
        "--quiet",
        "--out",
        path(&missing),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(path(&missing)), "{err}");
    assert!(err.contains("nothing was simulated"), "{err}");
    assert!(!err.contains("comcal montecarlo: scenario"), "{err}");
    assert!(!err.contains("run    0"), "{err}");
    assert!(t.elapsed() < Duration::from_secs(20), "{:?}", t.elapsed());
    assert!(stdout(&o).is_empty());

    let d = dir("outdir");
    let o = comcal(&[
        "montecarlo",
        "--duration",
        "5",
        "--runs",
        "2",
        "--out",
        path(&d),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is a directory"), "{}", stderr(&o));
    assert!(stderr(&o).contains("nothing was simulated"));
}

/// Run comcal with stdout a pipe that is closed at once (`read_line` false)
/// or after one line; it must end without a panic and exit 0.
fn closed_pipe(args: &[&str], read_line: bool) {
    let child = Command::new(env!("CARGO_BIN_EXE_comcal"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let Ok(mut child) = child else {
        unreachable!("cannot start comcal")
    };
    if let Some(out) = child.stdout.take() {
        if read_line {
            let mut line = String::new();
            let _ = BufReader::new(out).read_line(&mut line);
            assert!(!line.is_empty(), "{args:?} printed a line");
        }
    }
    let o = match child.wait_with_output() {
        Ok(o) => o,
        Err(e) => unreachable!("{e}"),
    };
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert_ne!(o.status.code(), Some(101), "{args:?}: {err}");
    assert_eq!(o.status.code(), Some(0), "{args:?}: {err}");
    assert!(!err.contains("standard output"), "no message: {err}");
}

#[test]
fn a_closed_pipe_ends_run_quietly() {
    closed_pipe(&["run", "--duration", "2", "--quiet"], false);
    closed_pipe(&["run", "--duration", "2", "--quiet"], true);
    closed_pipe(&["run", "--duration", "2", "--quiet", "--json"], false);
}

#[test]
fn a_closed_pipe_ends_scenarios_quietly() {
    closed_pipe(&["scenarios"], false);
    closed_pipe(&["scenarios"], true);
    closed_pipe(&["scenarios", "show", "paper"], false);
    closed_pipe(
        &["montecarlo", "--duration", "5", "--runs", "2", "--quiet"],
        false,
    );
}

#[test]
fn a_full_stdout_is_exit_2_naming_standard_output() {
    let full = Path::new("/dev/full");
    if !full.exists() {
        return;
    }
    for args in [
        &["scenarios"][..],
        &["scenarios", "show", "paper"][..],
        &["run", "--duration", "2", "--quiet", "--json"][..],
    ] {
        let Ok(f) = std::fs::OpenOptions::new().write(true).open(full) else {
            return;
        };
        let o = Command::new(env!("CARGO_BIN_EXE_comcal"))
            .args(args)
            .stdout(Stdio::from(f))
            .output();
        let Ok(o) = o else {
            unreachable!("cannot start comcal")
        };
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("standard output"), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}
