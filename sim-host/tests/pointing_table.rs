//! `comcal experiments --pointing`: the pointing table of every built-in,
//! each row what `comcal montecarlo` gives for it with the same runs,
//! seed and duration.

mod common;
use common::{comcal, stderr, stdout, TempDir};

use serde_json::Value;

#[test]
fn the_pointing_table_has_every_built_in_as_montecarlo_flies_it() {
    let dir = TempDir::new("pointing-table");
    let out = dir.to_string_lossy().into_owned();
    let o = comcal(&[
        "experiments",
        "--pointing",
        "--quick",
        "--runs",
        "2",
        "--seed",
        "7",
        "--quiet",
        "--out",
        &out,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json = std::fs::read_to_string(dir.join("pointing.json")).unwrap_or_default();
    let t: Value = serde_json::from_str(&json).unwrap_or(Value::Null);
    let md = std::fs::read_to_string(dir.join("POINTING.md")).unwrap_or_default();
    assert!(md.contains("not an accuracy claim"), "{md}");
    let names = stdout(&comcal(&["scenarios"]));
    let builtins: Vec<&str> = names
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    let rows = t["rows"].as_array().cloned().unwrap_or_default();
    let got: Vec<&str> = rows.iter().filter_map(|r| r["scenario"].as_str()).collect();
    assert_eq!(got, builtins);
    assert_eq!(t["runs"], 2);
    for r in &rows {
        assert_eq!(r["runs"], 2, "{}", r["scenario"]);
        for b in r["beams"].as_array().cloned().unwrap_or_default() {
            let (p, max) = (b["p999_tilt_nrad"].as_f64(), b["max_tilt_nrad"].as_f64());
            assert!(
                matches!((p, max), (Some(p), Some(m)) if p > 0.0 && p <= m),
                "{}: {b}",
                r["scenario"]
            );
            assert!(b["samples"].as_u64().is_some_and(|n| n > 0), "{b}");
            assert!(md.contains(&format!("| {} |", b["beam"].as_str().unwrap_or("?"))));
        }
    }
    // One row against `comcal montecarlo` itself.
    let name = "fault-commands-lost";
    let mc = comcal(&[
        "montecarlo",
        "--scenario",
        name,
        "--runs",
        "2",
        "--seed",
        "7",
        "--duration",
        "120",
        "--json",
        "--quiet",
    ]);
    assert!(mc.status.success(), "{}", stderr(&mc));
    let mc: Value = serde_json::from_str(&stdout(&mc)).unwrap_or(Value::Null);
    let row = rows.iter().find(|r| r["scenario"] == name);
    assert_eq!(row.map(|r| &r["beams"]), Some(&mc["beams"]));
    assert_eq!(row.map(|r| &r["rms_error_um"]), Some(&mc["rms_error_um"]));
}

#[test]
fn the_pointing_table_of_named_built_ins_has_those_in_their_order() {
    let dir = TempDir::new("pointing-named");
    let out = dir.to_string_lossy().into_owned();
    let args = |names: &[&str]| {
        let mut a = vec![
            "experiments",
            "--pointing",
            "--quick",
            "--runs",
            "1",
            "--quiet",
            "--out",
        ];
        a.push(&out);
        for n in names {
            a.extend(["--scenario", n]);
        }
        a.iter().map(|s| s.to_string()).collect::<Vec<String>>()
    };
    let run = |names: &[&str]| {
        let a = args(names);
        comcal(&a.iter().map(String::as_str).collect::<Vec<&str>>())
    };
    let o = run(&["fault-commands-lost", "optimal"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json = std::fs::read_to_string(dir.join("pointing.json")).unwrap_or_default();
    let t: Value = serde_json::from_str(&json).unwrap_or(Value::Null);
    let rows = t["rows"].as_array().cloned().unwrap_or_default();
    let got: Vec<&str> = rows.iter().filter_map(|r| r["scenario"].as_str()).collect();
    assert_eq!(got, ["fault-commands-lost", "optimal"]);
    let md = std::fs::read_to_string(dir.join("POINTING.md")).unwrap_or_default();
    assert!(md.starts_with("# Pointing of 2 built-in scenarios"), "{md}");
    assert!(
        md.contains("--scenario fault-commands-lost --scenario optimal"),
        "{md}"
    );
    for bad in [&["no-such-scenario"][..], &["optimal", "optimal"][..]] {
        let o = run(bad);
        assert!(!o.status.success(), "{bad:?}");
        assert!(stderr(&o).contains("--scenario"), "{}", stderr(&o));
    }
    let o = comcal(&["experiments", "--out", &out, "--scenario", "optimal"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--pointing"), "{}", stderr(&o));
}
