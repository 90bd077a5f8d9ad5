//! `comcal`: centre-of-mass calibration, software in the loop.

use clap::{Parser, Subcommand};
use sim_host::cli;
use sim_host::status::EXIT_BAD_INPUT;
use std::io::Write;
use std::process::ExitCode;

/// Centre-of-mass calibration of a drag-free spacecraft while every laser
/// link stays within 10 nrad: two-spacecraft truth, flight software driven
/// through encoded frames, telemetry record and bit-exact replay.
#[derive(Parser, Debug)]
#[command(name = "comcal", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run one calibration and print its summary (estimate, truth, error,
    /// 1-sigma in um; beam tilt in nrad; frames; timing).
    Run(cli::RunRequest),
    /// List the built-in scenarios, or print one as TOML (`show NAME`).
    Scenarios {
        #[command(subcommand)]
        what: Option<ScenarioCmd>,
    },
    /// Re-run the flight software from a telemetry log and check that every
    /// reply is bit-identical to the recorded one.
    Replay(cli::ReplayRequest),
    /// Run many seeds in parallel and print error statistics.
    Montecarlo(cli::McRequest),
    /// Merge Monte Carlo shard files (`montecarlo --out`) into one result.
    MontecarloMerge(cli::MergeRequest),
    /// Measure the simulated/wall ratio, Monte Carlo runs per second and
    /// replay frames per second.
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
        /// Built-in scenario name.
        name: String,
    },
}

fn main() -> ExitCode {
    let args = Cli::parse();
    let result = match args.command {
        Command::Run(req) => cli::run(&req),
        Command::Scenarios { what: None } => cli::list_scenarios(),
        Command::Scenarios {
            what: Some(ScenarioCmd::Show { name }),
        } => cli::show_scenario(&name),
        Command::Replay(req) => cli::replay(&req),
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
            let mut text = format!("comcal: error: {e}");
            let mut cause = e.source();
            while let Some(c) = cause {
                text.push_str(&format!(": {c}"));
                cause = c.source();
            }
            // Never panics, even with standard error closed.
            let _ = writeln!(std::io::stderr(), "{text}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}
