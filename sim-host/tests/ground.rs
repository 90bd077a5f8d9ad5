//! On the ground: `run --export-telemetry` then `estimate` reproduces the
//! run's estimate bit for bit (f64, f32, over a bad link), and `--float`
//! the other precision's within a fraction of sigma; bad telemetry
//! is refused naming its line, column and unit; `--timeseries` on `run`,
//! `estimate` and `replay` has the documented columns, time that moves
//! forward from the first second, and ends on the summary's estimate.

#![allow(clippy::panic)] // test failures report through panic

mod common;

use common::{comcal, stderr, stdout, TempDir};
use serde_json::Value;
use std::path::Path;

fn path(p: &Path) -> &str {
    p.to_str().unwrap_or_else(|| panic!("non-UTF-8 path"))
}

fn json(text: &str) -> Value {
    serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
}

/// `run --json` with the telemetry exported to `csv`, and `estimate --json` on it.
fn round_trip(d: &TempDir, extra: &[&str]) -> (Value, Value) {
    let csv = d.join("t.csv");
    let mut args = vec!["run", "--quiet", "--json", "--export-telemetry", path(&csv)];
    args.extend_from_slice(extra);
    let run = comcal(&args);
    assert!(run.status.success(), "run: {}", stderr(&run));
    let est = comcal(&["estimate", path(&csv), "--json"]);
    assert!(est.status.success(), "estimate: {}", stderr(&est));
    (json(&stdout(&run)), json(&stdout(&est)))
}

fn assert_same_estimate(run: &Value, est: &Value) {
    for k in [
        "estimate_um",
        "sigma_um",
        "truth_um",
        "error_um",
        "updates_accel",
        "outliers_accel",
    ] {
        assert_eq!(run[k], est[k], "{k}: run {} estimate {}", run[k], est[k]);
    }
    for m in ["accel_model", "dynamics_model"] {
        assert_eq!(run[m]["estimate_um"], est[m]["estimate_um"], "{m}");
        assert_eq!(run[m]["sigma_um"], est[m]["sigma_um"], "{m}");
    }
    assert_eq!(run["fsw_health_seen"], est["fsw_health_seen"]);
    assert_eq!(run["sim_s"], est["sim_s"]);
}

#[test]
fn estimate_reproduces_the_run_bit_for_bit_in_f64() {
    let d = TempDir::new("ground-f64");
    let (run, est) = round_trip(&d, &["--duration", "120"]);
    assert_same_estimate(&run, &est);
    for m in ["batch_ls_commanded_torque", "batch_ls_measured", "ekf_rts"] {
        assert!(
            est["methods"][m]["estimate_um"].is_array(),
            "{m}: {}",
            est["methods"]
        );
    }
    // What only the truth knows is not claimed.
    assert!(est.get("max_tilt_nrad").is_none() && est.get("bound_um").is_none());
}

#[test]
fn estimate_reproduces_the_run_bit_for_bit_in_f32() {
    let d = TempDir::new("ground-f32");
    let (run, est) = round_trip(&d, &["--duration", "120", "--float", "f32"]);
    assert_eq!(est["fsw_float"], "f32");
    assert_same_estimate(&run, &est);
}

/// `estimate --float` runs the other precision's estimator on the same
/// samples: it really runs (another float reported, other bits), and the
/// f32 flight's estimate moves by a small fraction of its 1-sigma (about
/// 3e-5 sigma over a whole 3600 s run; 1e-3 allowed here).
#[test]
fn estimate_in_the_other_precision_moves_the_estimate_by_a_fraction_of_sigma() {
    let d = TempDir::new("ground-cross");
    let (run, est32) = round_trip(&d, &["--duration", "600", "--float", "f32"]);
    assert_same_estimate(&run, &est32);
    let csv = d.join("t.csv");
    let o = comcal(&["estimate", path(&csv), "--json", "--float", "f64"]);
    assert!(o.status.success(), "estimate --float f64: {}", stderr(&o));
    let est64 = json(&stdout(&o));
    assert_eq!(est64["fsw_float"], "f64");
    assert_ne!(est64["estimate_um"], est32["estimate_um"]);
    for i in 0..3 {
        let a = est32["estimate_um"][i].as_f64().unwrap_or(f64::NAN);
        let b = est64["estimate_um"][i].as_f64().unwrap_or(f64::NAN);
        let sigma = est64["sigma_um"][i].as_f64().unwrap_or(f64::NAN);
        assert!(
            (a - b).abs() <= 1e-3 * sigma,
            "axis {i}: f32 {a} um, f64 {b} um, 1-sigma {sigma} um"
        );
    }
    let bad = comcal(&["estimate", path(&csv), "--float", "f16"]);
    assert_eq!(bad.status.code(), Some(2), "{}", stderr(&bad));
}

#[test]
fn estimate_reproduces_the_run_over_a_bad_link() {
    // Lost, damaged, duplicated and overtaken frames: the file holds what
    // the flight software took, and the estimator handles the gaps as in
    // flight.
    let d = TempDir::new("ground-link");
    let (run, est) = round_trip(&d, &["--scenario", "fault-link-noise", "--duration", "300"]);
    assert_same_estimate(&run, &est);
}

#[test]
fn estimate_without_the_truth_line_reports_no_error() {
    let d = TempDir::new("ground-notruth");
    let text = exported(&d);
    let kept: Vec<&str> = text
        .lines()
        .filter(|l| !l.starts_with("# truth_com_offset_um"))
        .collect();
    let f = d.join("n.csv");
    write(&f, &(kept.join("\n") + "\n"));
    let est = comcal(&["estimate", path(&f), "--json"]);
    assert!(est.status.success(), "{}", stderr(&est));
    let v = json(&stdout(&est));
    assert!(v["estimate_um"].is_array());
    assert!(
        v.get("error_um").is_none() && v.get("truth_um").is_none(),
        "{v}"
    );
    let text_out = comcal(&["estimate", path(&f)]);
    let s = stdout(&text_out);
    assert!(s.contains("fused estimate") && !s.contains("error "), "{s}");
}

#[test]
fn estimate_reproduces_the_run_across_a_flight_software_restart() {
    // The restart at 1800 s shows in the file as commands asking for the
    // configuration; the ground flight software restarts there too.
    let d = TempDir::new("ground-restart");
    let (run, est) = round_trip(
        &d,
        &["--scenario", "fault-fsw-restart", "--duration", "1850"],
    );
    assert_same_estimate(&run, &est);
    assert_eq!(run["frames_rejected"], est["frames_rejected"]);
}

/// A 60 s run's telemetry CSV, as text.
fn exported(d: &TempDir) -> String {
    let csv = d.join("t.csv");
    let run = comcal(&[
        "run",
        "--quiet",
        "--duration",
        "60",
        "--export-telemetry",
        path(&csv),
    ]);
    assert!(run.status.success(), "run: {}", stderr(&run));
    std::fs::read_to_string(&csv).unwrap_or_else(|e| panic!("read: {e}"))
}

fn write(p: &Path, text: &str) {
    std::fs::write(p, text).unwrap_or_else(|e| panic!("write: {e}"));
}

/// The line number (from 1) of the first line that starts with `prefix`.
fn line_of(text: &str, prefix: &str) -> usize {
    text.lines()
        .position(|l| l.starts_with(prefix))
        .map(|i| i + 1)
        .unwrap_or_else(|| panic!("no line starts with {prefix}"))
}

/// `estimate` on `text` exits 2 and says each of `want`.
fn refused(d: &TempDir, text: &str, want: &[&str]) {
    let f = d.join("bad.csv");
    write(&f, text);
    let o = comcal(&["estimate", path(&f)]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    for w in want {
        assert!(e.contains(w), "{w:?} not in: {e}");
    }
}

/// `text` with data row `row` (0 the first) edited by `edit` on its cells.
fn edit_row(text: &str, row: usize, edit: impl Fn(&mut Vec<String>)) -> (String, usize) {
    let header = line_of(text, "craft,");
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate() {
        if i + 1 == header + 1 + row {
            let mut cells: Vec<String> = l.split(',').map(String::from).collect();
            edit(&mut cells);
            out.push(cells.join(","));
        } else {
            out.push(l.to_string());
        }
    }
    (out.join("\n") + "\n", header + 1 + row)
}

#[test]
fn a_missing_or_misnamed_column_is_named_with_its_unit() {
    let d = TempDir::new("ground-header");
    let text = exported(&d);
    let h = line_of(&text, "craft,");
    let at = format!("line {h}:");
    refused(
        &d,
        &text.replacen("accel_x_m_s2", "accel_x_mm_s2", 1),
        &[
            &at,
            "column 10 is `accel_x_mm_s2`",
            "wrong unit",
            "`accel_x_m_s2` (m/s^2)",
        ],
    );
    refused(
        &d,
        &text.replacen(",gyro_y_rad_s,", ",rate,", 1),
        &[&at, "missing column `gyro_y_rad_s` (rad/s)"],
    );
    let short: String = text
        .lines()
        .map(|l| {
            if l.starts_with("craft,") {
                l.rsplit_once(',').map_or(l, |(a, _)| a).to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    refused(
        &d,
        &short,
        &[&at, "missing column", "hold_thrust_11_n` (N)"],
    );
    refused(
        &d,
        &text.replacen("# comcal-telemetry v1", "t_s,x", 1),
        &["line 1:", "not a comcal telemetry CSV"],
    );
}

#[test]
fn a_bad_value_is_named_by_line_column_and_unit() {
    let d = TempDir::new("ground-values");
    let text = exported(&d);
    let (t, line) = edit_row(&text, 4, |c| c[3] = "abc".into());
    refused(
        &d,
        &t,
        &[
            &format!("line {line}:"),
            "column 4 `gyro_x_rad_s` (rad/s)",
            "`abc` is not a number",
        ],
    );
    let (t, line) = edit_row(&text, 6, |c| c[10] = "NaN".into());
    refused(
        &d,
        &t,
        &[
            &format!("line {line}:"),
            "column 11 `accel_y_m_s2` (m/s^2)",
            "not finite",
        ],
    );
    let (t, line) = edit_row(&text, 7, |c| c[30] = "inf".into());
    refused(
        &d,
        &t,
        &[&format!("line {line}:"), "`thrust_2_n` (N)", "not finite"],
    );
    let (t, line) = edit_row(&text, 8, |c| c[9] = String::new());
    refused(
        &d,
        &t,
        &[&format!("line {line}:"), "`accel_x_m_s2` (m/s^2): empty"],
    );
    let (t, line) = edit_row(&text, 9, |c| c.truncate(20));
    refused(&d, &t, &[&format!("line {line}:"), "20 cells"]);
}

#[test]
fn time_going_backwards_repeating_or_off_the_grid_is_refused() {
    let d = TempDir::new("ground-time");
    let text = exported(&d);
    // Rows 0 and 1 are the primary's and the secondary's of step 0; row 2
    // is the primary's of step 1.
    let (t, line) = edit_row(&text, 4, |c| c[2] = "0".into());
    refused(
        &d,
        &t,
        &[
            &format!("line {line}:"),
            "`t_ns` (ns)",
            "time goes backwards",
        ],
    );
    let (t, line) = edit_row(&text, 4, |c| c[2] = "100000000".into());
    refused(&d, &t, &[&format!("line {line}:"), "time repeats"]);
    let (t, line) = edit_row(&text, 4, |c| c[2] = "200000001".into());
    refused(
        &d,
        &t,
        &[&format!("line {line}:"), "not on the control-step grid"],
    );
}

#[test]
fn a_gap_of_whole_steps_is_flown_as_lost_frames() {
    let d = TempDir::new("ground-gap");
    let text = exported(&d);
    let first = line_of(&text, "craft,") + 1;
    // Drop the primary's rows of steps 100..=104, as if lost on the link.
    let kept: Vec<&str> = text
        .lines()
        .enumerate()
        .filter(|(i, l)| {
            let step = (*i + 1).saturating_sub(first) / 2;
            !(l.starts_with("primary,") && (100..=104).contains(&step))
        })
        .map(|(_, l)| l)
        .collect();
    let f = d.join("gap.csv");
    write(&f, &(kept.join("\n") + "\n"));
    let o = comcal(&["estimate", path(&f), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&stdout(&o))["primary_rows"], 595);
}

/// The documented columns of a time series, for beams `tilts`.
fn timeseries_columns(tilts: &[&str]) -> Vec<String> {
    let mut c = vec!["t_s".to_string()];
    for m in ["fused", "accel", "dyn"] {
        for w in ["estimate", "sigma"] {
            for a in ["x", "y", "z"] {
                c.push(format!("{m}_{w}_{a}_um"));
            }
        }
    }
    for k in [
        "accel_nis_over_gate",
        "dyn_nis_over_gate",
        "accel_updates",
        "accel_outliers",
        "dyn_outliers",
        "margin_nrad",
        "excitation_scale",
        "health",
    ] {
        c.push(k.into());
    }
    c.extend(tilts.iter().map(|t| t.to_string()));
    c
}

/// The time series at `p` has `cols`, time increasing from within the
/// first second, and its last fused estimate is `summary`'s.
fn check_timeseries(p: &Path, cols: &[String], summary: &Value) {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("read: {e}"));
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(String::from)
        .collect();
    assert_eq!(header, cols);
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|c| c.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    assert!(rows.len() > 10);
    assert!(
        rows[0][0] > 0.0 && rows[0][0] <= 1.0,
        "first t_s {}",
        rows[0][0]
    );
    assert!(
        rows.windows(2).all(|w| w[1][0] > w[0][0]),
        "time not increasing"
    );
    let last = &rows[rows.len() - 1];
    for k in 0..3 {
        assert_eq!(
            Some(last[1 + k]),
            summary["estimate_um"][k].as_f64(),
            "estimate[{k}]"
        );
        assert_eq!(
            Some(last[4 + k]),
            summary["sigma_um"][k].as_f64(),
            "sigma[{k}]"
        );
    }
    let tilt = cols.len() - 1;
    assert!(rows.iter().all(|r| r[tilt].is_finite() && r[tilt] >= 0.0));
}

#[test]
fn timeseries_of_run_estimate_and_replay() {
    let d = TempDir::new("ground-ts");
    let (csv, log, ts) = (d.join("t.csv"), d.join("r.tlm"), d.join("run.csv"));
    let run = comcal(&[
        "run",
        "--quiet",
        "--json",
        "--duration",
        "60",
        "--export-telemetry",
        path(&csv),
        "--log",
        path(&log),
        "--timeseries",
        path(&ts),
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    let summary = json(&stdout(&run));
    check_timeseries(
        &ts,
        &timeseries_columns(&["truth_tilt_max_A_B_nrad", "truth_tilt_max_B_A_nrad"]),
        &summary,
    );
    let measured = timeseries_columns(&["measured_tilt_max_primary_1_nrad"]);
    let ets = d.join("est.csv");
    let est = comcal(&["estimate", path(&csv), "--json", "--timeseries", path(&ets)]);
    assert!(est.status.success(), "{}", stderr(&est));
    check_timeseries(&ets, &measured, &json(&stdout(&est)));
    let rts = d.join("rep.csv");
    let rep = comcal(&["replay", path(&log), "--timeseries", path(&rts)]);
    assert!(rep.status.success(), "{}", stderr(&rep));
    check_timeseries(&rts, &measured, &summary);
}
