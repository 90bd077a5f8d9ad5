//! The `comcal` subcommands, each with its arguments as clap parses them
//! (the command tree is in `main.rs`): the handlers
//! of `run` ([`run`]), `scenarios` ([`scenarios`]), `replay` ([`replay`]),
//! `montecarlo` and `montecarlo-merge` ([`montecarlo`]), `design` ([`design`]),
//! `experiments` ([`experiments`]), `bench` ([`bench`]) and `estimate` ([`estimate`]); the printed summaries ([`print`]); the figures
//! ([`figures`]). What they share is in
//! [`overrides`] (the scenario overrides), [`stdout`] (standard output that
//! survives a closed pipe), [`error`] and [`progress`] (the progress bar).

#[macro_use]
pub mod stdout;

pub mod bench;
pub mod design;
pub mod error;
pub mod estimate;
pub mod experiments;
pub mod figures;
pub mod montecarlo;
pub mod overrides;
pub mod print;
pub mod progress;
pub mod replay;
pub mod run;
pub mod scenarios;

pub use bench::{bench, BenchRequest};
pub use design::{run_design, DesignArgs};
pub use error::CliError;
pub use estimate::{estimate_cmd, EstimateRequest};
pub use experiments::{experiments, ExperimentsRequest};
pub use figures::{run_without_outlier_removal, write_plots, PLOT_FILES};
pub use montecarlo::{check_montecarlo_paths, merge, montecarlo, McRequest, MergeRequest};
pub use overrides::{FloatArg, Overrides, SetArgs};
pub use print::print_summary;
pub use replay::{replay, ReplayRequest};
pub use run::{check_run_paths, run, FswSite, RunRequest};
pub use scenarios::{list_scenarios, scenario_reference, show_scenario};
pub use stdout::{out, stdout_closed, StdoutError};
