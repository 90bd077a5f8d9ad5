//! `comcal montecarlo` and `comcal montecarlo-merge`.

use super::error::{err, CliError};
use super::overrides::{scenario_input, Overrides};
use super::print::{print_stats, v3};
use super::progress::progress_bar;
use crate::montecarlo::{self, McStats, PendingShard};
use crate::output::{check_distinct, check_output, OutputError};
use crate::status::EXIT_NO_ESTIMATE;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Most runs one `montecarlo` or `bench` call flies: a million runs of the
/// default scenario take about four days on 2 cores; a campaign beyond it
/// is sharded with `--seed-range` over several calls.
pub const MAX_RUNS: u64 = 1_000_000;

/// Refuse a run count outside 1..=[`MAX_RUNS`], naming the flag.
pub(crate) fn check_runs(runs: u64) -> Result<(), CliError> {
    if (1..=MAX_RUNS).contains(&runs) {
        return Ok(());
    }
    Err(err(format!(
        "--runs {runs}: must be 1 to {MAX_RUNS} (the runs of one call)"
    )))
}

/// The runs `--seed-range TEXT` (or, without it, `--runs`) names, refused
/// when empty or above [`MAX_RUNS`].
pub(crate) fn run_range(seed_range: Option<&str>, runs: u64) -> Result<(u64, u64), CliError> {
    let Some(text) = seed_range else {
        check_runs(runs)?;
        return Ok((0, runs));
    };
    let (a, b) = montecarlo::parse_range(text).map_err(err)?;
    if b - a > MAX_RUNS {
        return Err(err(format!(
            "--seed-range {a}..{b}: at most {MAX_RUNS} runs in one call, got {}",
            b - a
        )));
    }
    Ok((a, b))
}

/// `comcal montecarlo` arguments, as clap parses them.
#[derive(clap::Args, Debug, Clone)]
pub struct McRequest {
    #[command(flatten)]
    pub overrides: Overrides,
    /// Number of runs (ignored with --seed-range).
    #[arg(long, default_value_t = 20)]
    pub runs: u64,
    /// Campaign master seed; run i's seed is derived from it and printed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Only runs A..B of the campaign (a shard for a batch scheduler).
    #[arg(long, value_name = "A..B")]
    pub seed_range: Option<String>,
    /// Write every run's result here (input to `montecarlo-merge`).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Print the statistics as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `comcal montecarlo-merge` arguments, as clap parses them.
#[derive(clap::Args, Debug, Clone)]
pub struct MergeRequest {
    /// Shard files written by `montecarlo --out`.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Print the statistics as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Refuse a `comcal montecarlo --out` that cannot be written or that names
/// the scenario file.
pub fn check_montecarlo_paths(req: &McRequest) -> Result<(), OutputError> {
    if let Some(p) = &req.out {
        if !p.is_dir() {
            // A directory keeps the shard's own message (give a file name).
            check_output("--out", p)?;
        }
    }
    let inputs: Vec<&Path> = scenario_input(&req.overrides).into_iter().collect();
    let outputs: Vec<&Path> = req.out.iter().map(PathBuf::as_path).collect();
    check_distinct(&inputs, &outputs)
}

/// Print the statistics (text or JSON). No ok run: no statistics, exit 4.
fn report_stats(st: &McStats, json: bool) -> Result<ExitCode, CliError> {
    if json {
        println!("{}", serde_json::to_string(st)?);
    } else {
        print_stats(st)?;
    }
    if st.errors.is_none() {
        eprintln!(
            "comcal: none of the {} runs produced a valid estimate: no statistics",
            st.runs
        );
        return Ok(ExitCode::from(EXIT_NO_ESTIMATE));
    }
    if st.runs_failed > 0 {
        eprintln!(
            "comcal: {} of {} runs failed and are not in the statistics",
            st.runs_failed, st.runs
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// `comcal montecarlo`.
pub fn montecarlo(req: &McRequest) -> Result<ExitCode, CliError> {
    check_montecarlo_paths(req)?;
    let s = req.overrides.scenario()?;
    let range = run_range(req.seed_range.as_deref(), req.runs)?;
    // The output is checked, and reserved, before anything is simulated.
    let pending = req.out.as_deref().map(PendingShard::reserve).transpose()?;
    eprintln!(
        "comcal montecarlo: scenario '{}', campaign seed {}, runs {}..{} on {} threads",
        s.name,
        req.seed,
        range.0,
        range.1,
        rayon::current_num_threads()
    );
    let bar = progress_bar(range.1 - range.0, req.quiet, "runs");
    let started = Instant::now();
    let shard = montecarlo::campaign(&s, req.seed, range, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    for r in &shard.runs {
        if !r.summary.status.is_ok() {
            eprintln!(
                "  run {:>4} seed {:>20}: FAILED {}: {}",
                r.index,
                r.seed,
                r.summary.status.name(),
                r.summary.status
            );
            continue;
        }
        eprintln!(
            "  run {:>4} seed {:>20}: error {} um, 1-sigma {} um, CR bound {} um, max tilt {:.2}/{:.2} nrad",
            r.index,
            r.seed,
            v3(r.summary.error_um),
            v3(r.summary.sigma_um),
            v3(r.summary.bound_um),
            r.summary.max_tilt_nrad.primary,
            r.summary.max_tilt_nrad.secondary
        );
    }
    eprintln!(
        "{} runs in {:.1} s wall: {:.2} runs/s",
        shard.runs.len(),
        wall,
        shard.runs.len() as f64 / wall.max(1e-9)
    );
    if let Some(p) = pending {
        let path = p.path().to_path_buf();
        p.commit(&shard)?;
        eprintln!("shard written: {}", path.display());
    }
    let st = montecarlo::stats(&s.name, req.seed, &shard.runs);
    report_stats(&st, req.json)
}

/// `comcal montecarlo-merge`.
pub fn merge(req: &MergeRequest) -> Result<ExitCode, CliError> {
    let mut shards = Vec::new();
    for f in &req.files {
        shards.push((f.display().to_string(), montecarlo::read_shard(f)?));
    }
    let st = montecarlo::merge(&shards)?;
    report_stats(&st, req.json)
}
