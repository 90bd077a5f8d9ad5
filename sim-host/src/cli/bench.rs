//! `comcal bench`: the performance figures.

use super::error::{err, CliError};
use super::overrides::DEFAULT_SCENARIO;
use super::stdout::stdout_closed;
use crate::montecarlo;
use crate::output::ScratchDir;
use crate::replay::replay_file;
use crate::scenario::Scenario;
use crate::sil::{self, RunOptions};
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

/// `comcal bench` arguments, as clap parses them.
#[derive(clap::Args, Debug, Clone)]
pub struct BenchRequest {
    /// Built-in scenario name, or a path to a scenario .toml file (the
    /// default is the one `run` and `montecarlo` take).
    #[arg(long, default_value = DEFAULT_SCENARIO)]
    pub scenario: String,
    /// Simulated duration of each timed run, s.
    #[arg(long = "duration", value_name = "DURATION", default_value_t = 3600.0)]
    pub duration_s: f64,
    /// Monte Carlo runs to time.
    #[arg(long, default_value_t = 8)]
    pub runs: u64,
    #[command(flatten)]
    pub set: super::overrides::SetArgs,
}

/// `comcal bench`: the performance figures, on `req.scenario` (by default
/// the one `run` takes), its seed, `req.duration_s` simulated per run. Each
/// figure is printed as it is measured; a reader that went away stops the
/// rest.
pub fn bench(req: &BenchRequest) -> Result<ExitCode, CliError> {
    let (duration_s, runs) = (req.duration_s, req.runs);
    super::montecarlo::check_runs(runs)?;
    let mut s = req
        .set
        .apply(&crate::scenario::Scenario::load(&req.scenario)?)?;
    if !(duration_s.is_finite() && duration_s > 0.0) {
        return Err(err(format!(
            "--duration {duration_s}: must be a positive number of seconds"
        )));
    }
    s.duration_s = duration_s;
    println!(
        "bench: scenario '{}', seed {}, fsw {}, {duration_s:.0} s per run",
        s.name, s.seed, s.onboard.float
    );
    // Removed when done, on an error too, and by an interrupted bench.
    let dir = ScratchDir::create(
        &std::env::temp_dir().join(format!("comcal-bench-{}", std::process::id())),
    )?;
    let log = dir.path().join("bench.tlm");
    let figures: [&dyn Fn() -> Result<(), CliError>; 5] = [
        &|| bench_run(&s),
        &|| bench_pair_and_triangle(&s),
        &|| bench_logged_run(&s, &log),
        &|| bench_replay(&log),
        &|| bench_montecarlo(&s, runs),
    ];
    for figure in figures {
        figure()?;
        if stdout_closed() {
            break;
        }
    }
    drop(dir);
    Ok(ExitCode::SUCCESS)
}

/// The run without the log: best and median ratio of three.
fn bench_run(s: &Scenario) -> Result<(), CliError> {
    let (name, duration_s) = (&s.name, s.duration_s);
    // Three runs, best and median: one run's wall time on a shared machine
    // moves by tens of percent from call to call.
    let mut ratios = Vec::with_capacity(3);
    let mut walls_s = Vec::with_capacity(3);
    for _ in 0..3 {
        let r = sil::run(s, &RunOptions::default())?;
        ratios.push(r.summary.sim_wall_ratio);
        walls_s.push(r.summary.wall_s);
    }
    let (best, median) = best_and_median(&mut ratios);
    let fastest_s = walls_s.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "run ({name}, {duration_s:.0} s, no log, 3 runs): {fastest_s:.2} s wall at best, simulated/wall ratio {best:.0} best, {median:.0} median (goal {RATIO_GOAL:.0}: {})",
        met(best >= RATIO_GOAL)
    );
    Ok(())
}

/// The pair against the triangle on the same maneuver.
fn bench_pair_and_triangle(s: &Scenario) -> Result<(), CliError> {
    let (name, duration_s) = (&s.name, s.duration_s);
    // The same maneuver and seed with the constellation switched: what the
    // third spacecraft, its flight software and the second telescopes
    // cost. Best of three of each, as one run's wall time on a shared
    // machine is noisy.
    let best_ratio = |sc: &crate::scenario::Scenario| -> Result<f64, CliError> {
        let mut best = 0.0_f64;
        for _ in 0..3 {
            best = best.max(sil::run(sc, &RunOptions::default())?.summary.sim_wall_ratio);
        }
        Ok(best)
    };
    let mut twin = s.clone();
    twin.truth.constellation = if s.truth.constellation.is_pair() {
        crate::truth::Constellation::Triangle
    } else {
        crate::truth::Constellation::Pair
    };
    twin.truth.tertiary = None;
    let (own, other) = (best_ratio(s)?, best_ratio(&twin)?);
    let (pair, triangle) = if s.truth.constellation.is_pair() {
        (own, other)
    } else {
        (other, own)
    };
    println!(
        "pair against triangle ({name}, {duration_s:.0} s, no log, best of 3): simulated/wall ratio {pair:.0} and {triangle:.0}, the pair {:.2}x the triangle",
        pair / triangle.max(1e-9)
    );
    Ok(())
}

/// The run writing its telemetry log to `log`.
fn bench_logged_run(s: &Scenario, log: &Path) -> Result<(), CliError> {
    let (name, duration_s) = (&s.name, s.duration_s);
    let r = sil::run(
        s,
        &RunOptions {
            log: Some(log.to_path_buf()),
            ..RunOptions::default()
        },
    )?;
    println!(
        "run ({name}, {duration_s:.0} s, with log): {:.2} s wall, simulated/wall ratio {:.0}",
        r.summary.wall_s, r.summary.sim_wall_ratio
    );
    Ok(())
}

/// The replay of the log `bench_logged_run` wrote.
fn bench_replay(log: &Path) -> Result<(), CliError> {
    let t = Instant::now();
    let rep = replay_file(log)?;
    let wall = t.elapsed().as_secs_f64();
    let frames_per_s = rep.frames_read as f64 / wall.max(1e-9);
    println!(
        "replay: {} frames ({} replayed) in {:.2} s: {frames_per_s:.0} frames/s (goal {REPLAY_GOAL_FRAMES_PER_S:.0}: {}; {} replies compared, {} differ, verified: {})",
        rep.frames_read,
        rep.frames_replayed,
        wall,
        met(frames_per_s >= REPLAY_GOAL_FRAMES_PER_S),
        rep.compared,
        rep.mismatches,
        rep.verified()
    );
    Ok(())
}

/// `runs` Monte Carlo runs on every thread.
fn bench_montecarlo(s: &Scenario, runs: u64) -> Result<(), CliError> {
    let (name, duration_s) = (&s.name, s.duration_s);
    let t = Instant::now();
    let shard = montecarlo::campaign(s, 1, (0, runs), &|| {})?;
    let wall = t.elapsed().as_secs_f64();
    let runs_per_s = shard.runs.len() as f64 / wall.max(1e-9);
    // The goal is for runs of 3600 s; a shorter run scales it.
    let goal_s = MC_GOAL_S * duration_s / 3600.0;
    let thousand_s = 1000.0 / runs_per_s.max(1e-9);
    println!(
        "montecarlo ({name}): {} runs of {:.0} s on {} threads in {:.2} s: {runs_per_s:.2} runs/s, 1,000 runs in about {thousand_s:.0} s at this rate (goal {goal_s:.1} s: {})",
        shard.runs.len(),
        duration_s,
        rayon::current_num_threads(),
        wall,
        met(thousand_s <= goal_s)
    );
    Ok(())
}

/// Simulated/wall ratio the default scenario's run is to reach.
const RATIO_GOAL: f64 = 20_000.0;
/// Frames per second replay is to reach.
const REPLAY_GOAL_FRAMES_PER_S: f64 = 200_000.0;
/// Wall time 1,000 Monte Carlo runs of 3600 s are to take on 2 cores, s.
const MC_GOAL_S: f64 = 90.0;

fn met(ok: bool) -> &'static str {
    if ok {
        "met"
    } else {
        "not met"
    }
}

/// The largest and the median of `v` (sorted in place, largest first).
fn best_and_median(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(|a, b| b.total_cmp(a));
    let best = v.first().copied().unwrap_or(f64::NAN);
    let median = v.get(v.len() / 2).copied().unwrap_or(f64::NAN);
    (best, median)
}
