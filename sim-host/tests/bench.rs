//! `comcal bench`: every figure in CPU time beside its goal, and the same
//! figures as JSON.

mod common;
use common::{comcal, stderr, stdout};

/// The figures are CPU time, each beside its goal (the Monte Carlo one
/// scaled from 200 CPU-s for 1,000 runs of 3600 s to runs of 10 s), and
/// the instruction count is the callgrind command that measures it.
#[test]
fn bench_reports_cpu_time_beside_each_goal() {
    let o = comcal(&["bench", "--duration", "10", "--runs", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    for (line, want) in [
        ("run (optimal, 10 s, no log, 3 runs): ", " CPU-s least, "),
        (
            "instructions per control step: ",
            "`bash .ci/instructions-per-step` counts them with callgrind (goal 50000: ",
        ),
        ("replay: ", " frames/CPU-s (goal 200000: "),
        (
            "montecarlo (optimal): 2 runs",
            " runs/CPU-s, 1,000 runs in about ",
        ),
        (
            "design: not timed",
            "goal under 300 MB resident and 30 CPU-s",
        ),
    ] {
        let l = out.lines().find(|l| l.starts_with(line));
        assert!(l.is_some_and(|l| l.contains(want)), "{line}: {out}");
    }
    assert!(
        out.contains("CPU-s at this rate (goal 0.6 CPU-s: "),
        "{out}"
    );
    assert!(out.contains("verified: true"), "{out}");
    assert!(
        !out.contains("ratio 20000"),
        "the wall-clock goal is gone: {out}"
    );
}

/// `--json` prints one object with every figure, its goal and its verdict;
/// `paper` is held to its own instruction goal.
#[test]
fn bench_json_has_every_figure_and_goal() {
    let o = comcal(&[
        "bench",
        "--duration",
        "10",
        "--runs",
        "2",
        "--json",
        "--scenario",
        "paper",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap_or_default();
    assert_eq!(v["bench"]["scenario"], "paper", "{v}");
    let cpu_s = v["run"]["cpu_s_least"].as_f64().unwrap_or(-1.0);
    assert!(cpu_s > 0.0 && cpu_s < 60.0, "{v}");
    assert_eq!(v["instructions_per_step"]["goal"], 60000, "{v}");
    assert_eq!(
        v["instructions_per_step"]["command"],
        "bash .ci/instructions-per-step --scenario paper"
    );
    assert!(
        v["montecarlo"]["runs_per_cpu_s"].as_f64().unwrap_or(0.0) > 0.0,
        "{v}"
    );
    assert!(v["montecarlo"]["goal_thousand_runs_cpu_s"]
        .as_f64()
        .is_some_and(|g| (g - 200.0 * 10.0 / 3600.0).abs() < 1e-9));
    assert!(v["montecarlo"]["met"].is_boolean(), "{v}");
    assert_eq!(v["replay"]["verified"], true, "{v}");
    assert!(v["design"].is_null(), "not timed without --design: {v}");
}

/// The process CPU time counts work done, on this thread and on rayon's,
/// and not time spent asleep. In a test binary of its own but for the
/// CLI tests above, whose work is in child processes: the library's tests
/// run beside each other in one process and would add their own time.
#[test]
fn cpu_time_counts_work_not_sleep() {
    use sim_host::cli::bench::{cpu_time_s, peak_resident_mb};
    let Some(t0) = cpu_time_s() else {
        // Not Linux: `bench` refuses to run, which the tests above see.
        return;
    };
    std::thread::sleep(std::time::Duration::from_millis(300));
    let slept = cpu_time_s().unwrap_or(f64::NAN) - t0;
    assert!(slept < 0.1, "sleeping took {slept} CPU-s");
    // A fixed amount of work, not a wall time: on a loaded machine a
    // spinning thread gets only a share of its wall time.
    let spin = || {
        let mut x = 1u64;
        for _ in 0..200_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1));
        }
        x
    };
    let t1 = cpu_time_s().unwrap_or(f64::NAN);
    let wall = std::time::Instant::now();
    // On rayon's pool, as bench's work is: its threads outlive the work,
    // so their time is still counted after it.
    let _ = rayon::join(spin, spin);
    let worked = cpu_time_s().unwrap_or(f64::NAN) - t1;
    let wall_s = wall.elapsed().as_secs_f64();
    // 4e8 dependent multiplies and adds: well over 0.05 s of CPU on any
    // machine, and never more than two threads' wall time.
    assert!(
        worked > 0.05 && worked <= 2.0 * wall_s + 0.05,
        "spinning took {worked} CPU-s in {wall_s} s wall"
    );
    assert!(peak_resident_mb().is_some_and(|mb| mb > 1.0));
}
