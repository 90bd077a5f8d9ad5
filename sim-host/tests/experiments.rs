//! `comcal experiments`: rows said to share telemetry do, the reduced set is
//! deterministic, and the README's results block is the one the committed
//! results render to.

mod common;
use common::TempDir;
use protocol::Frame;
use sim_host::experiments::{self, render, Plan, Results, Source, Table};
use sim_host::sil::{self, RunOptions};
use sim_host::telemetry::{LogItem, LogReader};
use std::path::Path;

/// A directory of this test's own, removed when dropped.
fn scratch(name: &str) -> TempDir {
    TempDir::new(&format!("exp-{name}"))
}

/// Every sensor frame of a log, decoded.
fn sensor_frames(path: &Path) -> Vec<protocol::SensorFrame> {
    let f = std::fs::File::open(path);
    assert!(f.is_ok(), "{}: {:?}", path.display(), f.err());
    let Ok(f) = f else { return Vec::new() };
    let r = LogReader::new(std::io::BufReader::new(f));
    assert!(r.is_ok());
    let Ok(mut r) = r else { return Vec::new() };
    let mut out = Vec::new();
    while let Ok(Some(item)) = r.next_item() {
        if let LogItem::Frame(raw) = item {
            if let Ok(Frame::Sensor(s)) = raw.decode() {
                out.push(s);
            }
        }
    }
    out
}

/// The estimator variants of Table 5 change what the flight software
/// estimates, not what it commands: their sensor telemetry is the base
/// cell's, bit for bit. (If an estimator setting leaked into the control
/// path, the rows would not compare methods on the same data.)
#[test]
fn table5_estimator_variants_fly_the_same_telemetry() {
    let plan = Plan {
        duration_s: Some(60.0),
        ..Plan::quick(7)
    };
    let cells = experiments::catalogue::cells(&plan);
    assert!(cells.is_ok(), "{:?}", cells.err());
    let Ok(cells) = cells else { return };
    let dir = scratch("same-telemetry");
    let seed = plan.seeds()[0];
    let mut logs = Vec::new();
    for key in [
        "t5-base",
        "t5-paper-algorithm",
        "t5-no-outlier-removal",
        "t5-no-drift-removal",
    ] {
        let c = cells.iter().find(|c| c.key == key);
        assert!(c.is_some(), "cell {key} missing");
        let Some(c) = c else { return };
        let mut s = c.scenario.clone();
        s.seed = seed;
        let log = dir.join(format!("{key}.log"));
        let r = sil::run(
            &s,
            &RunOptions {
                log: Some(log.clone()),
                ..RunOptions::default()
            },
        );
        assert!(r.is_ok(), "{key}: {:?}", r.err());
        logs.push((key, sensor_frames(&log)));
    }
    let (_, base) = &logs[0];
    assert_eq!(base.len(), 600, "one sensor frame per 0.1 s step");
    for (key, frames) in &logs[1..] {
        assert!(
            frames == base,
            "{key}: sensor telemetry differs from t5-base"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The reduced set, twice: the same results, byte for byte (no wall time,
/// no date, no thread-order dependence in what is written).
#[test]
fn quick_results_are_deterministic() {
    let plan = Plan::quick(11);
    let cells = experiments::catalogue::cells(&plan);
    assert!(cells.is_ok(), "{:?}", cells.err());
    let Ok(cells) = cells else { return };
    let dir = scratch("deterministic");
    let once = || {
        let r = experiments::run(&plan, &cells, "test", "test-commit", &dir, &|| {});
        assert!(r.is_ok(), "{:?}", r.as_ref().err());
        r.ok()
    };
    let (Some(a), Some(b)) = (once(), once()) else {
        return;
    };
    assert_eq!(render::results_md(&a), render::results_md(&b));
    let ja = serde_json::to_string(&a).unwrap_or_default();
    assert!(!ja.is_empty());
    assert_eq!(ja, serde_json::to_string(&b).unwrap_or_default());
    // Every row of every table is there, over every run.
    for t in [Table::Table1, Table::Table3, Table::Table4, Table::Table5] {
        assert!(a.table(t).count() > 0, "{t:?} is empty");
    }
    for r in &a.rows {
        assert_eq!(r.runs, plan.runs, "{}", r.label);
    }
    // The host-side methods produced estimates on the recorded logs.
    for src in [Source::BatchLeastSquares, Source::EkfRtsSmoother] {
        let r = a.rows.iter().find(|r| r.source == src);
        assert!(r.is_some_and(|r| r.runs_ok == r.runs), "{src:?}: {r:?}");
    }
    // Nothing of the scratch logs is left behind.
    let left = std::fs::read_dir(&dir).map(|d| d.count()).unwrap_or(0);
    assert_eq!(left, 0, "scratch logs left in {}", dir.display());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The README's results block is what `docs/results/results.json` renders
/// to: the README's tables are generated, never retyped.
#[test]
fn readme_results_block_is_generated_from_the_committed_results() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let json = std::fs::read_to_string(root.join("docs/results/results.json"));
    assert!(json.is_ok(), "docs/results/results.json: {:?}", json.err());
    let res: Result<Results, _> = serde_json::from_str(&json.unwrap_or_default());
    assert!(res.is_ok(), "results.json: {:?}", res.as_ref().err());
    let Ok(res) = res else { return };
    assert!(!res.quick, "the committed results must be the full set");
    assert!(res.runs_per_cell >= 64);
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap_or_default();
    let block = readme
        .split_once(render::README_BEGIN)
        .and_then(|(_, rest)| rest.split_once(render::README_END))
        .map(|(b, _)| b.trim().to_string());
    assert!(block.is_some(), "README.md has no results block");
    assert_eq!(
        block.unwrap_or_default(),
        render::readme_block(&res).trim(),
        "README.md's results block differs from docs/results/results.json: \
         paste the block `comcal experiments` printed"
    );
    let md = std::fs::read_to_string(root.join("docs/results/RESULTS.md")).unwrap_or_default();
    assert_eq!(md, render::results_md(&res), "docs/results/RESULTS.md");
}
