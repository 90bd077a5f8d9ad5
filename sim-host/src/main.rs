//! `comcal`: centre-of-mass calibration, software in the loop.

use clap::{Parser, Subcommand};
use sim_host::cli;
use sim_host::status::{EXIT_BAD_INPUT, EXIT_INTERRUPTED};
use std::io::Write;
use std::process::ExitCode;

/// Centre-of-mass calibration of a drag-free spacecraft while every laser
/// link stays within 10 nrad: two-spacecraft truth, flight software driven
/// through encoded frames, telemetry record and bit-exact replay.
#[derive(Parser, Debug)]
#[command(name = "comcal", version = env!("COMCAL_VERSION_LONG"))]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run one calibration and print its summary (estimate, truth, error,
    /// 1-sigma in um; beam tilt in nrad; frames; timing).
    Run(cli::RunRequest),
    /// List the built-in scenarios, print one as TOML (`show NAME`), or
    /// every key with its unit and range (`reference`).
    Scenarios {
        #[command(subcommand)]
        what: Option<ScenarioCmd>,
        /// The list as one JSON array (name, description, kind, duration_s,
        /// seed, constellation, fsw_float, fault_kinds).
        #[arg(long)]
        json: bool,
    },
    /// Re-run the flight software from a telemetry log and check that every
    /// reply is bit-identical to the recorded one.
    Replay(cli::ReplayRequest),
    /// Estimate the COM offset from a telemetry CSV (`run
    /// --export-telemetry`): the flight software's estimator on its frames,
    /// and the host methods beside it.
    Estimate(cli::EstimateRequest),
    /// Run many seeds in parallel and print error statistics.
    Montecarlo(cli::McRequest),
    /// Merge Monte Carlo shard files (`montecarlo --out`) into one result.
    MontecarloMerge(cli::MergeRequest),
    /// Measure, in CPU time, a run, Monte Carlo runs per CPU-second and
    /// replay frames per CPU-second, each beside its goal (`--design`: the
    /// design's CPU time and peak memory); name the callgrind command that
    /// counts the instructions per control step.
    Bench(cli::BenchRequest),
    /// Design the excitation: probe square-couple phases on each thruster
    /// group, rank one- and two-phase schedules by their predicted
    /// Cramer-Rao bound within the pointing cone, fly the best, write it as
    /// a scenario.
    Design(cli::DesignArgs),
    /// Regenerate every results table and figure: Monte Carlo campaigns of
    /// the paper's tables 1, 3, 4 and 5 with every method side by side
    /// (the same seeds in every cell), written as DIR/RESULTS.md,
    /// DIR/results.json and SVG figures.
    Experiments(cli::ExperimentsRequest),
}

#[derive(Subcommand, Debug)]
enum ScenarioCmd {
    /// Print one scenario as TOML (what `--scenario FILE.toml` reads back).
    Show {
        /// Built-in scenario name, or a scenario .toml file.
        name: String,
        #[command(flatten)]
        set: cli::SetArgs,
    },
    /// Print every scenario key (unit, type, range, default, meaning) as
    /// Markdown, generated from the validation: docs/scenario-reference.md.
    Reference,
}

/// On SIGINT or SIGTERM: remove every temporary the run created, say so,
/// exit 130. Without it an interrupted run leaves hidden temporaries (a
/// 24 MB `.tlm.tmp`) that no later run removes.
fn on_interrupt() {
    let n = sim_host::output::remove_live_temporaries();
    let _ = writeln!(
        std::io::stderr(),
        "comcal: interrupted; removed {n} temporary file{}",
        if n == 1 { "" } else { "s" }
    );
    std::process::exit(i32::from(EXIT_INTERRUPTED));
}

/// The error and its causes, each printed once: a cause whose text the
/// message already carries (`cannot create X: Permission denied`) is not
/// repeated after it.
fn error_text(e: &dyn std::error::Error) -> String {
    let mut text = format!("comcal: error: {e}");
    let mut cause = e.source();
    while let Some(c) = cause {
        let c_text = c.to_string();
        if !text.contains(&c_text) {
            text.push_str(&format!(": {c_text}"));
        }
        cause = c.source();
    }
    text
}

fn main() -> ExitCode {
    let args = Cli::parse();
    if let Err(e) = ctrlc::set_handler(on_interrupt) {
        // The run still works; only an interrupt would leave temporaries.
        let _ = writeln!(std::io::stderr(), "comcal: warning: no SIGINT handler: {e}");
    }
    let result = match args.command {
        Command::Run(req) => cli::run(&req),
        Command::Scenarios { what: None, json } => cli::list_scenarios(json),
        Command::Scenarios {
            what: Some(ScenarioCmd::Show { name, set }),
            ..
        } => cli::show_scenario(&name, &set),
        Command::Scenarios {
            what: Some(ScenarioCmd::Reference),
            ..
        } => cli::scenario_reference(),
        Command::Replay(req) => cli::replay(&req),
        Command::Estimate(req) => cli::estimate_cmd(&req),
        Command::Montecarlo(req) => cli::montecarlo(&req),
        Command::MontecarloMerge(req) => cli::merge(&req),
        Command::Bench(req) => cli::bench(&req),
        Command::Experiments(req) => cli::experiments(&req),
        Command::Design(req) => cli::run_design(&req),
    };
    match result {
        Ok(code) => code,
        // A reader that went away (`comcal ... | head`) ends quietly; `cli::out`
        // already absorbs it, this is the backstop.
        Err(e)
            if e.downcast_ref::<cli::StdoutError>()
                .is_some_and(|o| o.0.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            ExitCode::SUCCESS
        }
        Err(e) => {
            // Never panics, even with standard error closed.
            let _ = writeln!(std::io::stderr(), "{}", error_text(e.as_ref()));
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}
