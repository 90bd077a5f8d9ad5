//! `comcal`: centre-of-mass calibration, software in the loop.

use clap::{Args, Parser, Subcommand};
use sim_host::cli;
use sim_host::status::EXIT_BAD_INPUT;
use std::io::Write;
use std::path::PathBuf;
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
    Run(RunArgs),
    /// List the built-in scenarios, or print one as TOML (`show NAME`).
    Scenarios {
        #[command(subcommand)]
        what: Option<ScenarioCmd>,
    },
    /// Re-run the flight software from a telemetry log and check that every
    /// reply is bit-identical to the recorded one.
    Replay(ReplayArgs),
    /// Run many seeds in parallel and print error statistics.
    Montecarlo(McArgs),
    /// Merge Monte Carlo shard files (`montecarlo --out`) into one result.
    MontecarloMerge(MergeArgs),
    /// Measure the simulated/wall ratio, Monte Carlo runs per second and
    /// replay frames per second.
    Bench(BenchArgs),
    /// Design the excitation: probe square-couple phases on each thruster
    /// group, rank one- and two-phase schedules by their predicted
    /// Cramer-Rao bound within the pointing cone, fly the best, write it as
    /// a scenario.
    Design(DesignCmdArgs),
    /// Regenerate every results table and figure: Monte Carlo campaigns of
    /// the paper's tables 1, 3, 4 and 5 with every method side by side
    /// (the same seeds in every cell), written as DIR/RESULTS.md,
    /// DIR/results.json and SVG figures.
    Experiments(ExperimentsArgs),
}

#[derive(Args, Debug)]
struct ExperimentsArgs {
    /// Output directory (created if missing; files appear only when
    /// complete).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The reduced set for CI: every cell, 2 seeds, 120 s each (seconds
    /// instead of minutes; its figures are not accuracy claims).
    #[arg(long)]
    quick: bool,
    /// Campaign seed: run i of every cell has the seed `montecarlo --seed`
    /// gives run i.
    #[arg(long, default_value_t = 2026)]
    seed: u64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Run nothing: format RESULTS.md (into --out) and the README block
    /// again from this results.json, after a change of the tables' layout.
    #[arg(long, value_name = "FILE")]
    from_json: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
enum ScenarioCmd {
    /// Print one scenario as TOML (what `--scenario FILE.toml` reads back).
    Show {
        /// Built-in scenario name.
        name: String,
    },
}

/// The scenario `run`, `montecarlo` and `bench` take when none is named.
const DEFAULT_SCENARIO: &str = "optimal";

/// Scenario and overrides shared by `run` and `montecarlo`.
#[derive(Args, Debug, Clone)]
pub struct ScenarioArgs {
    /// Built-in scenario name, or a path to a scenario .toml file.
    #[arg(long, default_value = DEFAULT_SCENARIO)]
    scenario: String,
    /// Simulated duration, s (overrides the scenario).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Thrust noise per firing thruster per sample, uN (both spacecraft).
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    thrust_noise_un: Option<f64>,
    /// True COM offset of the primary, um, as X,Y,Z (e.g. -150,-150,-150).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    offset_um: Option<String>,
    /// Float type of the flight software.
    #[arg(long, value_name = "f32|f64")]
    float: Option<String>,
}

#[derive(Args, Debug)]
struct RunArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Master seed of every random stream (overrides the scenario's).
    #[arg(long)]
    seed: Option<u64>,
    /// Write the telemetry log (every frame of the primary's link) here.
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
    /// Write the truth CSV (one row per control step) here.
    #[arg(long, value_name = "FILE")]
    truth_csv: Option<PathBuf>,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Write the figures (SVG) into this directory.
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Where the primary's flight software runs: in this process, or as
    /// firmware on an emulated Cortex-M4F (QEMU mps2-an386) over its UART.
    #[arg(long, value_name = "inprocess|qemu", default_value = "inprocess")]
    fsw: String,
    /// Firmware ELF for `--fsw qemu` (built by `cargo firmware`, or
    /// `cargo firmware-f64` for `--float f64`).
    #[arg(
        long,
        value_name = "ELF",
        default_value = "target/thumbv7em-none-eabihf/release/firmware"
    )]
    firmware: PathBuf,
}

#[derive(Args, Debug)]
struct ReplayArgs {
    /// Telemetry log written by `comcal run --log`.
    file: PathBuf,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct McArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Number of runs (ignored with --seed-range).
    #[arg(long, default_value_t = 20)]
    runs: u64,
    /// Campaign master seed; run i's seed is derived from it and printed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Only runs A..B of the campaign (a shard for a batch scheduler).
    #[arg(long, value_name = "A..B")]
    seed_range: Option<String>,
    /// Write every run's result here (input to `montecarlo-merge`).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Print the statistics as one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct MergeArgs {
    /// Shard files written by `montecarlo --out`.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Print the statistics as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct BenchArgs {
    /// Built-in scenario name, or a path to a scenario .toml file (the
    /// default is the one `run` and `montecarlo` take).
    #[arg(long, default_value = DEFAULT_SCENARIO)]
    scenario: String,
    /// Simulated duration of each timed run, s.
    #[arg(long, default_value_t = 3600.0)]
    duration: f64,
    /// Monte Carlo runs to time.
    #[arg(long, default_value_t = 8)]
    runs: u64,
}

#[derive(Args, Debug)]
struct DesignCmdArgs {
    /// Thrust noise per firing thruster, uN.
    #[arg(
        long,
        value_name = "X",
        default_value_t = 0.3,
        allow_negative_numbers = true
    )]
    thrust_noise_un: f64,
    /// Maneuver duration, s.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 3600.0,
        allow_negative_numbers = true
    )]
    duration: f64,
    /// Simulated length of each phase probe, s.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 200.0,
        allow_negative_numbers = true
    )]
    probe: f64,
    /// Largest true beam tilt a probe may show, nrad (the 10 nrad cone less
    /// the jitter a longer flight adds).
    #[arg(
        long,
        value_name = "NRAD",
        default_value_t = 8.0,
        allow_negative_numbers = true
    )]
    tilt_limit_nrad: f64,
    /// Seed of the probes and of the verifying flight.
    #[arg(long, default_value_t = 2026)]
    seed: u64,
    /// Name of the scenario written.
    #[arg(long, default_value = "designed")]
    name: String,
    /// Write the scenario TOML here (`comcal run --scenario FILE` reads it).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Print the design as one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Design for the three-spacecraft triangle: the primary keeps two
    /// links, so roll (which tilts the second beam) is bounded by the cone
    /// too and flies at the short periods pitch and yaw do; every beam of
    /// every spacecraft must stay in the cone.
    #[arg(long)]
    triangle: bool,
}

impl ScenarioArgs {
    fn to_cli(&self) -> cli::Overrides {
        cli::Overrides {
            scenario: self.scenario.clone(),
            duration_s: self.duration,
            thrust_noise_un: self.thrust_noise_un,
            offset_um: self.offset_um.clone(),
            float: self.float.clone(),
        }
    }
}

fn main() -> ExitCode {
    let args = Cli::parse();
    let result = match args.command {
        Command::Run(a) => cli::run(&cli::RunRequest {
            overrides: a.scenario.to_cli(),
            seed: a.seed,
            log: a.log,
            truth_csv: a.truth_csv,
            json: a.json,
            plots: a.plots,
            quiet: a.quiet,
            fsw: a.fsw,
            firmware: a.firmware,
        }),
        Command::Scenarios { what: None } => cli::list_scenarios(),
        Command::Scenarios {
            what: Some(ScenarioCmd::Show { name }),
        } => cli::show_scenario(&name),
        Command::Replay(a) => cli::replay(&a.file, a.json),
        Command::Montecarlo(a) => cli::montecarlo(&cli::McRequest {
            overrides: a.scenario.to_cli(),
            runs: a.runs,
            seed: a.seed,
            seed_range: a.seed_range,
            out: a.out,
            json: a.json,
            quiet: a.quiet,
        }),
        Command::MontecarloMerge(a) => cli::merge(&a.files, a.json),
        Command::Bench(a) => cli::bench(&a.scenario, a.duration, a.runs),
        Command::Experiments(a) => cli::experiments(&cli::ExperimentsRequest {
            out: a.out,
            quick: a.quick,
            seed: a.seed,
            quiet: a.quiet,
            from_json: a.from_json,
        }),
        Command::Design(a) => cli::run_design(&cli::DesignArgs {
            thrust_noise_un: a.thrust_noise_un,
            duration_s: a.duration,
            probe_s: a.probe,
            tilt_limit_nrad: a.tilt_limit_nrad,
            seed: a.seed,
            name: a.name,
            out: a.out,
            json: a.json,
            quiet: a.quiet,
            triangle: a.triangle,
        }),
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
