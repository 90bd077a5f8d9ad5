//! `comcal bench`: the performance figures, in CPU time.
//!
//! Wall time on a shared machine runs 2.4 to 6 times the CPU time when
//! others share it, so every figure here is the process's CPU time (user
//! and system, every thread); wall time is printed beside it for
//! reference only. The figure that does not move with the machine is the
//! instruction count per control step, which needs a counter this process
//! may not have: bench prints the callgrind command that gives it.

use super::error::{err, CliError};
use super::overrides::DEFAULT_SCENARIO;
use super::stdout::stdout_closed;
use crate::montecarlo;
use crate::output::ScratchDir;
use crate::replay::replay_file;
use crate::scenario::Scenario;
use crate::sil::{self, RunOptions};
use serde_json::{json, Value};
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
    /// Also time `comcal design` at its defaults (0.3 uN, 3600 s; about
    /// 15 CPU-s): its CPU time and the process's peak resident memory.
    #[arg(long)]
    pub design: bool,
    /// Print the figures as one JSON object on stdout instead of lines.
    #[arg(long)]
    pub json: bool,
}

/// Instructions per control step the default scenario is to take.
const INSTRUCTIONS_GOAL_DEFAULT: u64 = 50_000;
/// Instructions per control step `paper` is to take.
const INSTRUCTIONS_GOAL_PAPER: u64 = 60_000;
/// CPU time 1,000 Monte Carlo runs of 3600 s are to take, s.
const MC_GOAL_CPU_S: f64 = 200.0;
/// Frames per CPU-second replay is to reach.
const REPLAY_GOAL_FRAMES_PER_S: f64 = 200_000.0;
/// Peak resident memory `comcal design` is to stay under, MB.
const DESIGN_GOAL_MB: f64 = 300.0;
/// CPU time `comcal design` is to take, s.
const DESIGN_GOAL_CPU_S: f64 = 30.0;
/// The command that counts the instructions per step (docs/performance.md).
const CALLGRIND_COMMAND: &str = "bash .ci/instructions-per-step";

/// `comcal bench`: the performance figures, on `req.scenario` (by default
/// the one `run` takes), its seed, `req.duration_s` simulated per run. Each
/// figure is printed as it is measured (with `--json`, all at the end); a
/// reader that went away stops the rest.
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
    if cpu_time_s().is_none() {
        return Err(err(
            "bench: this system gives no thread CPU times (/proc/self/task/*/schedstat), which every figure is"
                .to_string(),
        ));
    }
    s.duration_s = duration_s;
    let mut out = Figures::new(req.json);
    out.line(
        "bench",
        json!({"scenario": s.name, "seed": s.seed, "fsw": s.onboard.float.to_string(), "duration_s": duration_s}),
        format!(
            "bench: scenario '{}', seed {}, fsw {}, {duration_s:.0} s per run; every time is CPU time (all threads, from /proc/self/task/*/schedstat)",
            s.name, s.seed, s.onboard.float
        ),
    )?;
    // Removed when done, on an error too, and by an interrupted bench.
    let dir = ScratchDir::create(
        &std::env::temp_dir().join(format!("comcal-bench-{}", std::process::id())),
    )?;
    let log = dir.path().join("bench.tlm");
    let figures: [&Figure<'_>; 7] = [
        &|o| bench_run(o, &s),
        &|o| bench_instructions(o, &s),
        &|o| bench_pair_and_triangle(o, &s),
        &|o| bench_logged_run(o, &s, &log),
        &|o| bench_replay(o, &log),
        &|o| bench_montecarlo(o, &s, runs),
        &|o| bench_design(o, req.design),
    ];
    for figure in figures {
        figure(&mut out)?;
        if stdout_closed() {
            break;
        }
    }
    drop(dir);
    out.finish()?;
    Ok(ExitCode::SUCCESS)
}

/// One figure's measurement, printing it.
type Figure<'a> = dyn Fn(&mut Figures) -> Result<(), CliError> + 'a;

/// The figures as lines printed when measured, or one JSON object at the end.
struct Figures {
    json: Option<serde_json::Map<String, Value>>,
}

impl Figures {
    fn new(json: bool) -> Self {
        Self {
            json: json.then(serde_json::Map::new),
        }
    }

    fn line(&mut self, key: &str, value: Value, text: String) -> Result<(), CliError> {
        match &mut self.json {
            Some(m) => {
                m.insert(key.into(), value);
            }
            None => println!("{text}"),
        }
        Ok(())
    }

    fn finish(self) -> Result<(), CliError> {
        if let Some(m) = self.json {
            println!("{}", Value::Object(m));
        }
        Ok(())
    }
}

/// CPU time of this process's threads so far, s, or `None` where Linux's
/// `/proc/self/task/*/schedstat` is not: the sum of each thread's run
/// time, in ns (the clock ticks of `/proc/self/stat` are 10 ms, too
/// coarse for a short run). A thread that has exited is no longer
/// counted, so the figures are taken across work on this thread and on
/// rayon's pool, whose threads live as long as the process. Read from
/// files because the workspace forbids the `unsafe` a `getrusage` call
/// needs.
pub fn cpu_time_s() -> Option<f64> {
    let mut total_ns = 0u64;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let path = task.ok()?.path().join("schedstat");
        // A thread that ended since the listing counts no more.
        let Ok(stat) = std::fs::read_to_string(path) else {
            continue;
        };
        let ran_ns: u64 = stat.split_whitespace().next()?.parse().ok()?;
        total_ns += ran_ns;
    }
    Some(total_ns as f64 * 1e-9)
}

/// Peak resident memory of this process so far, MB (`VmHWM`), if known.
pub fn peak_resident_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1000.0)
}

/// CPU and wall time of `f`, s.
fn timed<T>(f: impl FnOnce() -> Result<T, CliError>) -> Result<(T, f64, f64), CliError> {
    let (cpu0, t) = (cpu_time_s().unwrap_or(f64::NAN), Instant::now());
    let v = f()?;
    let cpu_s = cpu_time_s().unwrap_or(f64::NAN) - cpu0;
    Ok((v, cpu_s, t.elapsed().as_secs_f64()))
}

/// The run without the log: least and median CPU time of three.
fn bench_run(o: &mut Figures, s: &Scenario) -> Result<(), CliError> {
    let (name, duration_s) = (&s.name, s.duration_s);
    // Three runs: even CPU time moves by a few percent from call to call
    // (caches and frequency shared with other work).
    let mut cpus_s = Vec::with_capacity(3);
    let mut walls_s = Vec::with_capacity(3);
    for _ in 0..3 {
        let (_, cpu_s, wall_s) = timed(|| Ok(sil::run(s, &RunOptions::default())?))?;
        cpus_s.push(cpu_s);
        walls_s.push(wall_s);
    }
    let (least_s, median_s) = least_and_median(&mut cpus_s);
    let (wall_least_s, _) = least_and_median(&mut walls_s);
    let ratio = duration_s / least_s.max(1e-9);
    o.line(
        "run",
        json!({"runs": 3, "cpu_s_least": least_s, "cpu_s_median": median_s, "wall_s_least": wall_least_s, "simulated_per_cpu_s": ratio}),
        format!(
            "run ({name}, {duration_s:.0} s, no log, 3 runs): {least_s:.2} CPU-s least, {median_s:.2} CPU-s median, simulated/CPU ratio {ratio:.0} ({wall_least_s:.2} s wall at least)"
        ),
    )?;
    Ok(())
}

/// Instructions per control step: no counter in this process, so the
/// command that counts them, beside the scenario's goal.
fn bench_instructions(o: &mut Figures, s: &Scenario) -> Result<(), CliError> {
    let (goal, which) = if s.name == "paper" {
        (INSTRUCTIONS_GOAL_PAPER, " --scenario paper")
    } else {
        (INSTRUCTIONS_GOAL_DEFAULT, "")
    };
    o.line(
        "instructions_per_step",
        json!({"measured": Value::Null, "goal": goal, "command": format!("{CALLGRIND_COMMAND}{which}")}),
        format!(
            "instructions per control step: not counted here (no instruction counter in this process); `{CALLGRIND_COMMAND}{which}` counts them with callgrind (goal {goal}: default scenario {INSTRUCTIONS_GOAL_DEFAULT}, paper {INSTRUCTIONS_GOAL_PAPER})"
        ),
    )?;
    Ok(())
}

/// The pair against the triangle on the same maneuver.
fn bench_pair_and_triangle(o: &mut Figures, s: &Scenario) -> Result<(), CliError> {
    let (name, duration_s) = (&s.name, s.duration_s);
    // The same maneuver and seed with the constellation switched: what the
    // third spacecraft, its flight software and the second telescopes
    // cost. Least CPU time of three of each.
    let least_cpu_s = |sc: &crate::scenario::Scenario| -> Result<f64, CliError> {
        let mut least = f64::INFINITY;
        for _ in 0..3 {
            let (_, cpu_s, _) = timed(|| Ok(sil::run(sc, &RunOptions::default())?))?;
            least = least.min(cpu_s);
        }
        Ok(least)
    };
    let mut twin = s.clone();
    twin.truth.constellation = if s.truth.constellation.is_pair() {
        crate::truth::Constellation::Triangle
    } else {
        crate::truth::Constellation::Pair
    };
    twin.truth.tertiary = None;
    let (own, other) = (least_cpu_s(s)?, least_cpu_s(&twin)?);
    let (pair_s, triangle_s) = if s.truth.constellation.is_pair() {
        (own, other)
    } else {
        (other, own)
    };
    let share = triangle_s / pair_s.max(1e-9);
    o.line(
        "pair_triangle",
        json!({"pair_cpu_s": pair_s, "triangle_cpu_s": triangle_s, "triangle_over_pair": share}),
        format!(
            "pair against triangle ({name}, {duration_s:.0} s, no log, least of 3): {pair_s:.2} and {triangle_s:.2} CPU-s, the triangle {share:.2}x the pair"
        ),
    )?;
    Ok(())
}

/// The run writing its telemetry log to `log`.
fn bench_logged_run(o: &mut Figures, s: &Scenario, log: &Path) -> Result<(), CliError> {
    let (name, duration_s) = (&s.name, s.duration_s);
    let opts = RunOptions {
        log: Some(log.to_path_buf()),
        ..RunOptions::default()
    };
    let (_, cpu_s, wall_s) = timed(|| Ok(sil::run(s, &opts)?))?;
    o.line(
        "logged_run",
        json!({"cpu_s": cpu_s, "wall_s": wall_s}),
        format!("run ({name}, {duration_s:.0} s, with log): {cpu_s:.2} CPU-s ({wall_s:.2} s wall)"),
    )?;
    Ok(())
}

/// The replay of the log `bench_logged_run` wrote.
fn bench_replay(o: &mut Figures, log: &Path) -> Result<(), CliError> {
    let (rep, cpu_s, _) = timed(|| Ok(replay_file(log)?))?;
    let frames_per_s = rep.frames_read as f64 / cpu_s.max(0.01);
    let ok = frames_per_s >= REPLAY_GOAL_FRAMES_PER_S;
    o.line(
        "replay",
        json!({"frames": rep.frames_read, "replayed": rep.frames_replayed, "cpu_s": cpu_s,
               "frames_per_cpu_s": frames_per_s, "goal_frames_per_cpu_s": REPLAY_GOAL_FRAMES_PER_S,
               "met": ok, "compared": rep.compared, "differ": rep.mismatches, "verified": rep.verified()}),
        format!(
            "replay: {} frames ({} replayed) in {cpu_s:.2} CPU-s: {frames_per_s:.0} frames/CPU-s (goal {REPLAY_GOAL_FRAMES_PER_S:.0}: {}; {} replies compared, {} differ, verified: {})",
            rep.frames_read,
            rep.frames_replayed,
            met(ok),
            rep.compared,
            rep.mismatches,
            rep.verified()
        ),
    )?;
    Ok(())
}

/// `runs` Monte Carlo runs on every thread.
fn bench_montecarlo(o: &mut Figures, s: &Scenario, runs: u64) -> Result<(), CliError> {
    let (name, duration_s) = (&s.name, s.duration_s);
    let (shard, cpu_s, wall_s) = timed(|| Ok(montecarlo::campaign(s, 1, (0, runs), &|| {})?))?;
    let n = shard.runs.len();
    let runs_per_cpu_s = n as f64 / cpu_s.max(0.01);
    // The goal is for runs of 3600 s; a shorter run scales it.
    let goal_cpu_s = MC_GOAL_CPU_S * duration_s / 3600.0;
    let thousand_cpu_s = 1000.0 / runs_per_cpu_s.max(1e-9);
    let ok = thousand_cpu_s <= goal_cpu_s;
    o.line(
        "montecarlo",
        json!({"runs": n, "threads": rayon::current_num_threads(), "cpu_s": cpu_s, "wall_s": wall_s,
               "runs_per_cpu_s": runs_per_cpu_s, "thousand_runs_cpu_s": thousand_cpu_s,
               "goal_thousand_runs_cpu_s": goal_cpu_s, "met": ok}),
        format!(
            "montecarlo ({name}): {n} runs of {duration_s:.0} s on {} threads in {cpu_s:.2} CPU-s ({wall_s:.2} s wall): {runs_per_cpu_s:.2} runs/CPU-s, 1,000 runs in about {thousand_cpu_s:.0} CPU-s at this rate (goal {goal_cpu_s:.1} CPU-s: {})",
            rayon::current_num_threads(),
            met(ok)
        ),
    )?;
    Ok(())
}

/// `comcal design` at its defaults (with `--design`): CPU time and the
/// process's peak resident memory, which the design's ranking set while
/// it held every schedule (1.96 GB).
fn bench_design(o: &mut Figures, run: bool) -> Result<(), CliError> {
    let goals =
        format!("goal under {DESIGN_GOAL_MB:.0} MB resident and {DESIGN_GOAL_CPU_S:.0} CPU-s");
    if !run {
        o.line(
            "design",
            Value::Null,
            format!("design: not timed (`--design` times it: {goals})"),
        )?;
        return Ok(());
    }
    let req = crate::design::DesignRequest::new(0.3e-6);
    let base = crate::design::base_scenario(&req);
    let phases =
        crate::design::candidate_phases(&base.truth.primary.thrusters, base.truth.constellation)?;
    let (d, cpu_s, wall_s) = timed(|| Ok(crate::design::design(&req, &phases, &|| {})?))?;
    let peak_mb = peak_resident_mb().unwrap_or(f64::NAN);
    let ok = peak_mb < DESIGN_GOAL_MB && cpu_s <= DESIGN_GOAL_CPU_S;
    o.line(
        "design",
        json!({"phases": d.probes, "cpu_s": cpu_s, "wall_s": wall_s, "peak_resident_mb": peak_mb,
               "goal_resident_mb": DESIGN_GOAL_MB, "goal_cpu_s": DESIGN_GOAL_CPU_S, "met": ok}),
        format!(
            "design (0.3 uN, 3600 s, {} phases): {cpu_s:.1} CPU-s ({wall_s:.1} s wall), peak resident {peak_mb:.0} MB (the whole bench's) ({goals}: {})",
            d.probes,
            met(ok)
        ),
    )?;
    Ok(())
}

fn met(ok: bool) -> &'static str {
    if ok {
        "met"
    } else {
        "not met"
    }
}

/// The smallest and the median of `v` (sorted in place, smallest first).
fn least_and_median(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let least = v.first().copied().unwrap_or(f64::NAN);
    let median = v.get(v.len() / 2).copied().unwrap_or(f64::NAN);
    (least, median)
}
