//! `comcal run`.

use super::figures::{run_without_outlier_removal, write_plots, PLOT_FILES};
use super::print::print_summary;
use super::{err, progress_bar, scenario_input, CliError, Overrides};
use crate::output::{check_distinct, OutputError};
use crate::scenario::FswFloat;
use crate::sil::RunOptions;
use indicatif::ProgressBar;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::OnceLock;

/// `comcal run` arguments.
#[derive(Debug, Clone)]
pub struct RunRequest {
    /// Scenario and overrides.
    pub overrides: Overrides,
    /// Seed override.
    pub seed: Option<u64>,
    /// Telemetry log path.
    pub log: Option<PathBuf>,
    /// Truth CSV path.
    pub truth_csv: Option<PathBuf>,
    /// JSON summary.
    pub json: bool,
    /// Figure directory.
    pub plots: Option<PathBuf>,
    /// No progress bar.
    pub quiet: bool,
    /// "inprocess" or "qemu".
    pub fsw: String,
    /// Firmware ELF for QEMU.
    pub firmware: PathBuf,
}

static BAR: OnceLock<ProgressBar> = OnceLock::new();

fn bar_tick(fraction: f64) {
    if let Some(b) = BAR.get() {
        b.set_position((fraction * 1000.0) as u64);
    }
}

/// `comcal run`.
pub fn run(req: &RunRequest) -> Result<ExitCode, CliError> {
    check_run_paths(req)?;
    let mut s = req.overrides.scenario()?;
    if let Some(seed) = req.seed {
        s.seed = seed;
    }
    eprintln!(
        "comcal run: scenario '{}', seed {}, {:.0} s simulated, fsw {}",
        s.name, s.seed, s.duration_s, s.onboard.float
    );
    let bar = BAR.get_or_init(|| progress_bar(1000, req.quiet, "simulating"));
    let opts = RunOptions {
        log: req.log.clone(),
        truth_csv: req.truth_csv.clone(),
        record_series: req.plots.is_some(),
        progress: (!req.quiet).then_some(bar_tick as fn(f64)),
    };
    let result = match req.fsw.as_str() {
        "inprocess" => crate::sil::run(&s, &opts)?,
        "qemu" => {
            use crate::qemu::{firmware_float, AnyLink, QemuLink};
            use crate::truth::faults::{link_fault, Spacecraft};
            // The QEMU link reads the replies each request announces, and
            // a firmware cannot be reset from here.
            if let Some(f) = link_fault(&s.truth.faults, Spacecraft::Primary) {
                return Err(err(format!(
                    "--fsw qemu: the primary's {} fault needs the in-process flight software (--fsw inprocess)",
                    f.kind.name()
                )));
            }
            match firmware_float(&req.firmware)? {
                Some(f) if f == s.onboard.float => {}
                Some(f) => {
                    return Err(err(format!(
                        "{} is a {f} build but the run asks for {} (use --float {f}, or build with `cargo firmware{}`)",
                        req.firmware.display(),
                        s.onboard.float,
                        if s.onboard.float == FswFloat::F64 { "-f64" } else { "" }
                    )))
                }
                None => {
                    return Err(err(format!(
                        "{} is not a comcal firmware ELF (build it with `cargo firmware`)",
                        req.firmware.display()
                    )))
                }
            }
            eprintln!("starting QEMU with {}", req.firmware.display());
            // QEMU stops when the link drops, on success, error or panic.
            let mut links = [
                AnyLink::Qemu(Box::new(QemuLink::start(&req.firmware)?)),
                AnyLink::InProcess(crate::sil::InProcess::new(s.onboard.float)),
            ];
            crate::sil::run_with(&s, &opts, &mut links)?
        }
        other => return Err(err(format!("--fsw '{other}': expected inprocess or qemu"))),
    };
    bar.finish_and_clear();
    let status = &result.summary.status;
    if req.json {
        println!("{}", serde_json::to_string(&result.summary)?);
    } else if status.is_ok() {
        print_summary(&result.summary, &s)?;
    }
    if !status.is_ok() {
        // A result comcal did not compute is never printed as one.
        eprintln!(
            "comcal run: {status} (exit {}); no estimate is reported",
            status.exit_code()
        );
        return Ok(ExitCode::from(status.exit_code()));
    }
    if let Some(p) = &req.log {
        eprintln!("telemetry log: {}", p.display());
    }
    if let Some(p) = &req.truth_csv {
        eprintln!("truth CSV: {}", p.display());
    }
    if let Some(dir) = &req.plots {
        // Figure 13 needs a second run, with the outlier test off.
        eprintln!("figure 13: running the scenario again without outlier removal");
        let without = run_without_outlier_removal(&s)?;
        let written = write_plots(dir, &s, &result, &without)?;
        for w in written {
            eprintln!("figure: {}", w.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Refuse, before anything is simulated, an output of `comcal run` that
/// names one of its inputs (the scenario file, the firmware) or another of
/// its outputs (log, truth CSV, the plot directory and its files).
pub fn check_run_paths(req: &RunRequest) -> Result<(), OutputError> {
    let mut inputs: Vec<&Path> = scenario_input(&req.overrides).into_iter().collect();
    if req.fsw == "qemu" {
        inputs.push(&req.firmware);
    }
    let plot_files: Vec<PathBuf> = req
        .plots
        .iter()
        .flat_map(|d| PLOT_FILES.iter().map(move |f| d.join(f)))
        .collect();
    let outputs: Vec<&Path> = [&req.log, &req.truth_csv, &req.plots]
        .into_iter()
        .flatten()
        .map(PathBuf::as_path)
        .chain(plot_files.iter().map(PathBuf::as_path))
        .collect();
    check_distinct(&inputs, &outputs)
}
