//! The `comcal` command as a user meets it: JSON fields, round trips of
//! scenario files, clear errors for bad input, replay, Monte Carlo shards.

mod common;
use common::{comcal, stderr, stdout, TempFile};

use std::path::Path;
use std::process::Output;

/// A file of this test's own, its directory removed when dropped.
fn tmp(name: &str) -> TempFile {
    TempFile::new("cli", name)
}

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_str(stdout(o).trim()).unwrap_or(serde_json::Value::Null)
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap_or_default()
}

#[test]
fn run_json_has_the_documented_fields() {
    let o = comcal(&[
        "run",
        "--duration",
        "20",
        "--json",
        "--quiet",
        "--seed",
        "5",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    for k in [
        "scenario",
        "seed",
        "estimate_um",
        "truth_um",
        "error_um",
        "sigma_um",
        "rms_error_um",
        "bound_um",
        "bound_rms_um",
        "max_tilt_nrad",
        "frames_sent",
        "frames_rejected",
        "sim_s",
        "wall_s",
    ] {
        assert!(v.get(k).is_some(), "missing {k} in {v}");
    }
    assert_eq!(v["seed"], 5);
    // The default scenario is the designed one.
    assert_eq!(v["scenario"], "optimal");
    assert_eq!(v["estimate_um"].as_array().map(Vec::len), Some(3));
    assert_eq!(v["bound_um"].as_array().map(Vec::len), Some(3));
    assert!(v["bound_rms_um"].as_f64().is_some_and(|b| b > 0.0), "{v}");
    assert!(v["max_tilt_nrad"]["primary"].as_f64().is_some());
    assert!(v["max_tilt_nrad"]["secondary"].as_f64().is_some());
    assert_eq!(v["sim_s"].as_f64(), Some(20.0));
    assert!(stderr(&o).contains("seed 5"), "the seed is printed");
}

#[test]
fn scenario_show_round_trips_through_a_file() {
    let o = comcal(&["scenarios", "show", "table4-mixed"]);
    assert!(o.status.success());
    let file = tmp("mixed.toml");
    let _ = std::fs::write(&file, stdout(&o));
    let o = comcal(&[
        "run",
        "--scenario",
        path(&file),
        "--duration",
        "5",
        "--json",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["scenario"], "table4-mixed");
    let truth: Vec<f64> = v["truth_um"]
        .as_array()
        .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect())
        .unwrap_or_default();
    assert_eq!(truth.len(), 3);
    for (t, want) in truth.iter().zip([150.0, 200.0, 250.0]) {
        assert!((t - want).abs() < 1e-9, "{t} vs {want}");
    }
    let o = comcal(&["scenarios"]);
    for name in [
        "paper",
        "paper-literal",
        "table1-cosine",
        "table3-0.8un",
        "table4-250",
    ] {
        assert!(stdout(&o).contains(name), "{name} listed");
    }
}

#[test]
fn bad_input_is_a_clear_error_not_a_panic() {
    let cases: [(&[&str], &str); 6] = [
        (&["run", "--offset-um", "1,2"], "--offset-um"),
        (&["run", "--duration", "-3"], "--duration"),
        (&["run", "--scenario", "nosuch"], "no built-in scenario"),
        (
            &["run", "--scenario", "/nonexistent/x.toml"],
            "scenario file",
        ),
        (&["run", "--float", "f16"], "--float"),
        (&["montecarlo", "--seed-range", "5..2"], "--seed-range"),
    ];
    for (args, want) in cases {
        let o = comcal(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{args:?}");
    }
    let bad = tmp("bad.toml");
    let _ = std::fs::write(&bad, "name = 3\n");
    let o = comcal(&["run", "--scenario", path(&bad)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("scenario file"), "{}", stderr(&o));
}

#[test]
fn replay_matches_the_run_and_reports_damage() {
    let log = tmp("run.tlm");
    let o = comcal(&[
        "run",
        "--duration",
        "30",
        "--json",
        "--quiet",
        "--log",
        path(&log),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut ran = json(&o);
    let r = comcal(&["replay", path(&log), "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(stderr(&r).contains(" 0 differ"), "{}", stderr(&r));
    let mut replayed = json(&r);
    // Replay adds its own verdict to the run's summary.
    let verdict = replayed
        .as_object_mut()
        .and_then(|o| o.remove("replay"))
        .unwrap_or_default();
    assert_eq!(verdict["verified"], true, "{verdict}");
    for v in [&mut ran, &mut replayed] {
        if let Some(o) = v.as_object_mut() {
            o.remove("wall_s");
            o.remove("sim_wall_ratio");
        }
    }
    assert_eq!(ran, replayed);

    let mut bytes = std::fs::read(&log).unwrap_or_default();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    let damaged = tmp("damaged.tlm");
    let _ = std::fs::write(&damaged, &bytes);
    let r = comcal(&["replay", path(&damaged)]);
    assert!(
        stderr(&r).contains("damaged frame ending at byte"),
        "{}",
        stderr(&r)
    );
    assert!(!stderr(&r).contains("panicked"));

    let o = comcal(&["replay", "/nonexistent.tlm"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn montecarlo_shards_merge_to_the_unsharded_statistics() {
    let common = [
        "--scenario",
        "paper",
        "--duration",
        "20",
        "--seed",
        "9",
        "--json",
        "--quiet",
    ];
    let all = comcal(&[&["montecarlo", "--runs", "4"][..], &common[..]].concat());
    assert!(all.status.success(), "{}", stderr(&all));
    let (a, b) = (tmp("a.json"), tmp("b.json"));
    for (range, out) in [("0..1", &a), ("1..4", &b)] {
        let o = comcal(
            &[
                &["montecarlo", "--seed-range", range, "--out", path(out)][..],
                &common[..],
            ]
            .concat(),
        );
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let merged = comcal(&["montecarlo-merge", path(&a), path(&b), "--json"]);
    assert!(merged.status.success(), "{}", stderr(&merged));
    let (x, y) = (json(&all), json(&merged));
    for k in [
        "runs",
        "mean_error_um",
        "rms_error_axis_um",
        "mean_sigma_um",
        "rms_error_um",
        "mean_bound_um",
        "bound_rms_um",
        "max_tilt_nrad",
    ] {
        assert!(!x[k].is_null(), "{k} missing");
        assert_eq!(x[k], y[k], "{k}");
    }
    assert_eq!(x["runs"], 4);
    let again = comcal(&["montecarlo-merge", path(&a), path(&a)]);
    assert_eq!(
        again.status.code(),
        Some(2),
        "overlapping shards are refused"
    );
}

/// `comcal experiments --quick`, twice, the same command: the same
/// RESULTS.md and results.json, byte for byte, and no scratch left behind.
#[test]
fn experiments_quick_writes_the_same_results_twice() {
    let dir = tmp("experiments-quick");
    let _ = std::fs::remove_dir_all(&dir);
    let read = |name: &str| std::fs::read(dir.join(name)).unwrap_or_default();
    let mut seen = Vec::new();
    for _ in 0..2 {
        let o = comcal(&["experiments", "--quick", "--quiet", "--out", path(&dir)]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stdout(&o).contains("### Table 5"), "{}", stdout(&o));
        seen.push((read("RESULTS.md"), read("results.json")));
    }
    assert!(!seen[0].0.is_empty() && !seen[0].1.is_empty());
    assert!(seen[0] == seen[1], "two runs of the same command differ");
    let names: Vec<String> = std::fs::read_dir(&dir)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    assert!(
        names.iter().all(|n| !n.starts_with('.')),
        "scratch left: {names:?}"
    );
    for f in [
        "fig11_beam_tilt.svg",
        "fig12_error.svg",
        "fig13_outliers.svg",
        "fig14_models.svg",
        "accuracy_vs_thrust_noise.svg",
    ] {
        assert!(names.iter().any(|n| n == f), "{f} missing: {names:?}");
    }
    // Bad input: an output directory that is a file is refused (exit 2,
    // bad input) before anything is flown.
    let file = tmp("experiments-not-a-dir");
    let _ = std::fs::write(&file, b"x");
    let o = comcal(&["experiments", "--quick", "--quiet", "--out", path(&file)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a directory"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The Monte Carlo JSON gives each model's statistics beside the fused
/// ones; with pure couples the dynamics model is uninformative, so the
/// fusion is the accelerometer model's and their figures agree.
#[test]
fn montecarlo_json_has_each_models_statistics() {
    let o = comcal(&[
        "montecarlo",
        "--runs",
        "3",
        "--duration",
        "120",
        "--quiet",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    let fused = j["rms_error_um"].as_f64().unwrap_or(f64::NAN);
    let accel = j["accel_model"]["rms_error_um"]
        .as_f64()
        .unwrap_or(f64::NAN);
    let dynamics = j["dynamics_model"]["rms_error_um"]
        .as_f64()
        .unwrap_or(f64::NAN);
    let dyn_sigma = j["dynamics_model"]["mean_sigma_um"][0]
        .as_f64()
        .unwrap_or(f64::NAN);
    assert!(fused.is_finite() && fused > 0.0, "{j}");
    // The dynamics model's 1 cm prior still carries a weight of order
    // (sigma_accel / 1 cm)^2 ~ 1e-4 in the fusion.
    assert!(
        (accel - fused).abs() <= 1e-3 * fused,
        "accel {accel} fused {fused}"
    );
    // The dynamics model stays at its prior (d = 0, 1 cm): its error is
    // the offset itself.
    assert!((dynamics - 200.0).abs() < 1e-6, "dynamics {dynamics}");
    assert!(dyn_sigma > 1000.0, "dynamics sigma {dyn_sigma}");
    for k in ["rms_error_axis_um", "mean_sigma_um", "runs_within_3_sigma"] {
        assert!(!j["accel_model"][k].is_null(), "accel_model.{k} missing");
    }
}
