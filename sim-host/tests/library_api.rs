//! What the Python package (python/) takes from the library beside the
//! CLI: the time series as columns, equal to the `--timeseries` CSV's
//! cells, and a shard's text checked as a shard file is.

use sim_host::ground::timeseries::{columns, header, write_timeseries};
use sim_host::montecarlo::{campaign, parse_shard, read_shard, ShardFileError};
use sim_host::sil::{run, RunOptions};
use std::path::Path;

fn paper(duration_s: f64) -> sim_host::scenario::Scenario {
    let mut s = sim_host::scenario::paper();
    s.duration_s = duration_s;
    s
}

#[test]
fn columns_hold_the_values_the_csv_writes() {
    let s = paper(30.0);
    let opts = RunOptions {
        record_series: true,
        ..RunOptions::default()
    };
    let r = run(&s, &opts).unwrap_or_else(|e| unreachable!("the paper flies: {e}"));
    let Some(series) = r.series else {
        unreachable!("record_series keeps the series")
    };
    let tilt = sim_host::cli::run::truth_tilts(&series);
    let path = std::env::temp_dir().join(format!("comcal-columns-{}.csv", std::process::id()));
    let written = write_timeseries(&path, &series.estimates, &tilt);
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    let _ = std::fs::remove_file(&path);
    assert!(written.is_ok(), "{written:?}");
    let cols = columns(&series.estimates, &tilt);
    let mut lines = text.lines();
    let names: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(String::from)
        .collect();
    assert_eq!(names, header(&tilt));
    assert_eq!(
        cols.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>(),
        names
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), series.estimates.len());
    assert!(
        rows.len() >= 20,
        "one row per estimate frame: {}",
        rows.len()
    );
    for (k, (name, values)) in cols.iter().enumerate() {
        assert_eq!(values.len(), rows.len(), "{name}");
        for (row, v) in rows.iter().zip(values) {
            let cell = row.get(k).copied().unwrap_or("");
            if cell.is_empty() {
                assert!(v.is_nan(), "{name}: empty cell, column {v}");
            } else {
                let want: f64 = cell.parse().unwrap_or(f64::NAN);
                assert_eq!(
                    v.to_bits(),
                    want.to_bits(),
                    "{name}: cell {cell}, column {v}"
                );
            }
        }
    }
    // A beam whose tilt was sampled has it in every row after the first.
    let beam = cols
        .iter()
        .find(|(n, _)| n.starts_with("truth_tilt_max_"))
        .map(|(_, v)| v.clone())
        .unwrap_or_default();
    assert!(beam.iter().skip(1).all(|x| x.is_finite() && *x >= 0.0));
}

#[test]
fn a_shard_text_is_checked_as_a_shard_file() {
    let shard = campaign(&paper(5.0), 1, (0, 2), &|| {})
        .unwrap_or_else(|e| unreachable!("the paper flies: {e}"));
    let text = serde_json::to_string_pretty(&shard).unwrap_or_default();
    let name = Path::new("task 0..2");
    assert_eq!(parse_shard(&text, name).ok(), Some(shard.clone()));
    // The same verdicts as a file's.
    let path = std::env::temp_dir().join(format!("comcal-shard-{}.json", std::process::id()));
    let _ = std::fs::write(&path, &text);
    let from_file = read_shard(&path);
    let _ = std::fs::remove_file(&path);
    assert_eq!(from_file.ok(), Some(shard));
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        o.remove("build");
    }
    let no_build = serde_json::to_string(&v).unwrap_or_default();
    assert!(matches!(
        parse_shard(&no_build, name),
        Err(ShardFileError::UnknownBuild { .. })
    ));
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        o.remove("scenario_digest");
    }
    let no_digest = serde_json::to_string(&v).unwrap_or_default();
    let e = parse_shard(&no_digest, name)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("task 0..2"), "{e}");
    let e = parse_shard("{", name)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("task 0..2"), "{e}");
}
