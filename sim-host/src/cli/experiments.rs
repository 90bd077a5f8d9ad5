//! `comcal experiments`: every table and figure of the results, from one
//! command (the campaigns are in [`crate::experiments`]).

use super::error::{err, CliError};
use super::progress::progress_bar;
use crate::experiments::{self, render, Plan, Results, Table};
use crate::output::{check_output_dir, write_atomic, ScratchDir};
use crate::plots::{draw, Panel, Series};
use crate::scenario::Scenario;
use crate::sil::{self, RunOptions};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// What `comcal experiments` was asked, as clap parses it.
#[derive(clap::Args, Debug, Clone)]
pub struct ExperimentsRequest {
    /// Output directory (created if missing; files appear only when
    /// complete).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The reduced set for CI: every cell, 2 seeds, 120 s each (seconds
    /// instead of minutes; its figures are not accuracy claims).
    #[arg(long)]
    pub quick: bool,
    /// Campaign seed: run i of every cell has the seed `montecarlo --seed`
    /// gives run i.
    #[arg(long, default_value_t = 2026)]
    pub seed: u64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Run nothing: format RESULTS.md (into --out) and the README block
    /// again from this results.json, after a change of the tables' layout.
    #[arg(long, value_name = "FILE")]
    pub from_json: Option<PathBuf>,
    /// Print what was written as one JSON object (out, quick, files,
    /// headline figures with units) instead of the README block.
    #[arg(long)]
    pub json: bool,
    /// Runs per cell (and per row of the pointing table) instead of the
    /// set's (64 full, 2 with --quick).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub runs: Option<u64>,
    /// Write only the pointing table of every built-in scenario
    /// (POINTING.md, pointing.json) into --out: each flown as `comcal
    /// montecarlo --runs N --seed S` flies it.
    #[arg(long)]
    pub pointing: bool,
    /// With --pointing: only these built-ins (repeat the option), in the
    /// order given, instead of every one: a campaign of many runs on the
    /// scenarios a claim is about.
    #[arg(long = "scenario", value_name = "NAME", requires = "pointing")]
    pub scenarios: Vec<String>,
}

/// The files `--pointing` writes.
pub const POINTING_FILES: [&str; 2] = ["POINTING.md", "pointing.json"];

/// The files written into the output directory besides the figures.
pub const RESULT_FILES: [&str; 2] = ["RESULTS.md", "results.json"];

/// The command line that reproduces `req` (printed in `RESULTS.md`).
pub fn command_line(req: &ExperimentsRequest) -> String {
    format!(
        "comcal experiments --out {}{}{}{}{} --seed {}",
        req.out.display(),
        if req.pointing { " --pointing" } else { "" },
        req.scenarios
            .iter()
            .map(|n| format!(" --scenario {n}"))
            .collect::<String>(),
        if req.quick { " --quick" } else { "" },
        req.runs.map_or(String::new(), |n| format!(" --runs {n}")),
        req.seed
    )
}

/// The commit the binary runs at: `git describe --always --dirty` in the
/// working directory, or why it is unknown. The same on every run of one
/// commit, so `RESULTS.md` stays deterministic.
pub fn commit() -> String {
    match std::process::Command::new("git")
        .args(["describe", "--always", "--dirty", "--abbrev=12"])
        .output()
    {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout).trim().to_string(),
        _ => "unknown (not run from a git checkout)".into(),
    }
}

/// The built-ins `--pointing` flies: every one, or those named (each
/// known, none twice), in the order given.
fn pointing_scenarios(names: &[String]) -> Result<Vec<Scenario>, CliError> {
    let all = crate::scenario::builtins();
    if names.is_empty() {
        return Ok(all);
    }
    let mut picked: Vec<Scenario> = Vec::new();
    for name in names {
        if picked.iter().any(|s| &s.name == name) {
            return Err(err(format!("--scenario {name} is given twice")));
        }
        let s = all.iter().find(|s| &s.name == name).ok_or_else(|| {
            err(format!(
                "--scenario {name}: no such built-in (`comcal scenarios` lists them)"
            ))
        })?;
        picked.push(s.clone());
    }
    Ok(picked)
}

/// `--pointing`: the pointing table of every built-in (or those named),
/// written into `req.out` (each file only when complete).
fn pointing(req: &ExperimentsRequest, plan: &Plan) -> Result<ExitCode, CliError> {
    let scenarios = pointing_scenarios(&req.scenarios)?;
    out_dir(&req.out)?;
    check_output_dir("--out", &req.out, &POINTING_FILES)?;
    let n = scenarios.len() as u64;
    eprintln!(
        "comcal experiments --pointing: {n} built-ins x {} runs (campaign seed {}), {}",
        plan.runs,
        plan.campaign_seed,
        plan.duration_s
            .map_or("each scenario's duration".into(), |d| format!("{d} s each"))
    );
    let bar = progress_bar(n * plan.runs, req.quiet, "pointing");
    let tick = || bar.inc(1);
    let t = experiments::pointing::pointing_table(
        scenarios,
        plan.campaign_seed,
        plan.runs,
        plan.duration_s,
        &command_line(req),
        &tick,
    )
    .map_err(|e| err(e.to_string()))?;
    bar.finish_and_clear();
    let json = serde_json::to_string_pretty(&t).map_err(|e| err(e.to_string()))?;
    let md = req.out.join(POINTING_FILES[0]);
    let js = req.out.join(POINTING_FILES[1]);
    write_atomic(&js, format!("{json}\n").as_bytes())?;
    write_atomic(&md, experiments::pointing::pointing_md(&t).as_bytes())?;
    println!("wrote {} and {}", md.display(), js.display());
    Ok(ExitCode::SUCCESS)
}

/// Run the experiments and write `RESULTS.md`, `results.json` and the
/// figures into `req.out` (each file appears only when complete).
pub fn experiments(req: &ExperimentsRequest) -> Result<ExitCode, CliError> {
    if let Some(json) = &req.from_json {
        return render_again(json, &req.out, req.json);
    }
    let mut plan = if req.quick {
        Plan::quick(req.seed)
    } else {
        Plan::full(req.seed)
    };
    if let Some(n) = req.runs {
        plan.runs = n;
    }
    if req.pointing {
        return pointing(req, &plan);
    }
    out_dir(&req.out)?;
    let files: Vec<&str> = RESULT_FILES
        .iter()
        .chain(super::figures::PLOT_FILES.iter())
        .copied()
        .chain(std::iter::once(render::FIGURES[4].0))
        .collect();
    check_output_dir("--out", &req.out, &files)?;
    let cells = experiments::catalogue::cells(&plan)?;
    let figure_runs = 2;
    let total = experiments::total_runs(&plan, &cells) + figure_runs;
    eprintln!(
        "comcal experiments: {} cells x {} runs (campaign seed {}, run seeds {}), {}",
        cells.len(),
        plan.runs,
        plan.campaign_seed,
        plan.seeds()
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(","),
        plan.duration_s
            .map_or("each scenario's duration".into(), |d| format!("{d} s each"))
    );
    let bar = progress_bar(total, req.quiet, "experiments");
    let scratch = tempdir(&req.out)?;
    let tick = || bar.inc(1);
    let results = experiments::run(
        &plan,
        &cells,
        &command_line(req),
        &commit(),
        scratch.path(),
        &tick,
    );
    drop(scratch);
    let results = results?;
    let figures = write_figures(&req.out, &plan, &cells, &results, &tick)?;
    bar.finish_and_clear();
    let json = serde_json::to_string_pretty(&results).map_err(|e| err(e.to_string()))?;
    write_atomic(
        &req.out.join(RESULT_FILES[1]),
        format!("{json}\n").as_bytes(),
    )?;
    write_atomic(
        &req.out.join(RESULT_FILES[0]),
        render::results_md(&results).as_bytes(),
    )?;
    let mut written: Vec<PathBuf> = RESULT_FILES.iter().map(|f| req.out.join(f)).collect();
    written.extend(figures.iter().cloned());
    if req.json {
        println!("{}", written_json(&req.out, &results, &written));
        return Ok(ExitCode::SUCCESS);
    }
    println!("{}", render::readme_block(&results));
    println!(
        "wrote {} and {} figures into {}",
        RESULT_FILES.join(", "),
        figures.len(),
        req.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `experiments --json`: the directory, whether it was a quick run, every
/// file written and the headline figures.
fn written_json(out: &Path, res: &Results, files: &[PathBuf]) -> serde_json::Value {
    serde_json::json!({
        "out": out.display().to_string(),
        "quick": res.quick,
        "campaign_seed": res.campaign_seed,
        "runs_per_cell": res.runs_per_cell,
        "duration_s": res.duration_s,
        "commit": res.commit,
        "files": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        "headline": render::headline_json(res),
    })
}

/// `--from-json`: the tables of a finished run formatted again (after a
/// change of the rendering only); the figures and the JSON stay as they are.
fn render_again(json: &Path, out: &Path, as_json: bool) -> Result<ExitCode, CliError> {
    let res = read_results(json)?;
    out_dir(out)?;
    check_output_dir("--out", out, &RESULT_FILES[..1])?;
    write_atomic(
        &out.join(RESULT_FILES[0]),
        render::results_md(&res).as_bytes(),
    )?;
    if as_json {
        println!("{}", written_json(out, &res, &[out.join(RESULT_FILES[0])]));
        return Ok(ExitCode::SUCCESS);
    }
    println!("{}", render::readme_block(&res));
    Ok(ExitCode::SUCCESS)
}

/// A `results.json` read strictly (unknown and missing fields refused)
/// and checked against its own aggregates; exit 2 naming what contradicts
/// what.
fn read_results(json: &Path) -> Result<Results, CliError> {
    let refused = |why: String| err(format!("{}: {why}", json.display()));
    let text = std::fs::read_to_string(json).map_err(|e| refused(e.to_string()))?;
    let not_results =
        |e: serde_json::Error| refused(format!("not a comcal experiments result: {e}"));
    let value: serde_json::Value = serde_json::from_str(&text).map_err(not_results)?;
    let res: Results = serde_json::from_str(&text).map_err(not_results)?;
    let written = serde_json::to_value(&res).map_err(not_results)?;
    if let Some(field) = crate::montecarlo::missing_key(&value, &written) {
        return Err(refused(format!(
            "not a comcal experiments result: missing field `{field}`"
        )));
    }
    experiments::verify::check_results(&res)
        .map_err(|why| refused(format!("{why}: refused, nothing rendered")))?;
    Ok(res)
}

/// The output directory, created if missing; refused if something else is
/// there.
fn out_dir(out: &Path) -> Result<(), CliError> {
    if out.exists() && !out.is_dir() {
        return Err(err(format!(
            "--out {}: exists and is not a directory",
            out.display()
        )));
    }
    std::fs::create_dir_all(out).map_err(|e| err(format!("--out {}: {e}", out.display())))
}

/// A scratch directory for the logs the host-side methods read, inside the
/// output directory (same file system; removed when done, or by an
/// interrupted run).
fn tempdir(out: &Path) -> Result<ScratchDir, CliError> {
    let p = out.join(format!(".scratch-{}", std::process::id()));
    ScratchDir::create(&p).map_err(|e| err(format!("{}: {e}", p.display())))
}

/// What every figure of a `--quick` run says after its title: a few
/// seeds of short runs measure nothing to quote.
pub const QUICK_NOTE: &str = "quick run: not an accuracy claim";

/// The figures: 11-14 on the first seed of Table 5's telemetry, and
/// accuracy against thrust noise from Table 3.
fn write_figures(
    dir: &Path,
    plan: &Plan,
    cells: &[experiments::Cell],
    res: &Results,
    tick: &dyn Fn(),
) -> Result<Vec<PathBuf>, CliError> {
    let base = cells
        .iter()
        .find(|c| c.key == "t5-base")
        .ok_or_else(|| err("the Table 5 cell is missing"))?;
    let mut s: Scenario = base.scenario.clone();
    s.seed = plan.seeds().first().copied().unwrap_or(plan.campaign_seed);
    let r = sil::run(
        &s,
        &RunOptions {
            record_series: true,
            ..RunOptions::default()
        },
    )?;
    tick();
    let without = super::figures::run_without_outlier_removal(&s)?;
    tick();
    let note = plan.quick.then_some(QUICK_NOTE);
    let mut files = super::figures::write_plots_noted(dir, &s, &r, &without, note)?;
    let p = dir.join(render::FIGURES[4].0);
    let mut panel = accuracy_panel(res);
    if let Some(n) = note {
        panel.title = format!("{} ({n})", panel.title);
    }
    draw(&p, &[panel])?;
    files.push(p);
    Ok(files)
}

/// RMS error and bound against thrust noise, for both designs.
fn accuracy_panel(res: &Results) -> Panel {
    let pick = |label: &str, f: fn(&experiments::RowStats) -> f64| {
        let mut pts: Vec<(f64, f64)> = res
            .table(Table::Table3)
            .filter(|r| r.label == label)
            .map(|r| (r.thrust_noise_un, f(r)))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        pts
    };
    use experiments::labels::{DESIGNED, PAPER_DESIGN};
    Panel {
        title: format!(
            "Accuracy against thrust noise ({} runs per point, seed {})",
            res.runs_per_cell, res.campaign_seed
        ),
        x_label: "thrust noise per firing thruster (uN)".into(),
        y_label: "RMS error over axes (um)".into(),
        series: vec![
            Series::new(
                "paper design: RMS error",
                pick(PAPER_DESIGN, |r| r.rms_error_um),
            ),
            Series::thin(
                "paper design: bound",
                pick(PAPER_DESIGN, |r| r.bound_rms_um),
            ),
            Series::new("designed: RMS error", pick(DESIGNED, |r| r.rms_error_um)),
            Series::thin("designed: bound", pick(DESIGNED, |r| r.bound_rms_um)),
        ],
        y_range: None,
    }
}
