//! `comcal run`.

use super::error::{err, CliError};
use super::figures::{run_without_outlier_removal, write_plots, PLOT_FILES};
use super::overrides::{scenario_input, Overrides};
use super::print::print_summary;
use super::progress::progress_bar;
use crate::output::{check_distinct, check_output, check_output_dir, OutputError};
use crate::scenario::{FswFloat, Scenario};
use crate::sil::{RunOptions, RunResult};
use indicatif::ProgressBar;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::OnceLock;

/// Where the primary's flight software runs, as `--fsw` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FswSite {
    // No doc comments on the values: clap would print them as a list and
    // change the layout of `--help`.
    #[value(name = "inprocess")]
    InProcess,
    Qemu,
}

/// `comcal run` arguments, as clap parses them.
#[derive(clap::Args, Debug, Clone)]
pub struct RunRequest {
    #[command(flatten)]
    pub overrides: Overrides,
    /// Master seed of every random stream (overrides the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Write the telemetry log (every frame of the primary's link) here.
    #[arg(long, value_name = "FILE")]
    pub log: Option<PathBuf>,
    /// Close the log with a keyed seal (HMAC-SHA256) under the key in this
    /// file (its whole content, 1 to 65536 bytes): `comcal replay
    /// --seal-key` with the same file then tells an edited log from the
    /// one written.
    #[arg(long, value_name = "KEYFILE", requires = "log")]
    pub seal_key: Option<PathBuf>,
    /// Write the truth CSV (one row per control step) here.
    #[arg(long, value_name = "FILE")]
    pub truth_csv: Option<PathBuf>,
    /// Write the telemetry CSV (docs/telemetry-format.md) here: every
    /// sensor frame each flight software took, full precision, with the
    /// command that answered it, and the scenario; `comcal estimate FILE`
    /// reads it.
    #[arg(long, value_name = "FILE")]
    pub export_telemetry: Option<PathBuf>,
    /// Write the estimate's history here as CSV: per estimate frame (every
    /// 1 s by default) the estimate and 1-sigma (um), each model's test
    /// ratio and gate counts, the predicted margin and each beam's largest
    /// true tilt since the row before (nrad).
    #[arg(long, value_name = "FILE.csv")]
    pub timeseries: Option<PathBuf>,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Write the figures (SVG) into this directory.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Where the primary's flight software runs: in this process, or as
    /// firmware on an emulated Cortex-M4F (QEMU mps2-an386) over its UART.
    #[arg(long, value_name = "inprocess|qemu", default_value = "inprocess")]
    pub fsw: FswSite,
    /// Firmware ELF for `--fsw qemu` (built by `cargo firmware`, or
    /// `cargo firmware-f64` for `--float f64`).
    #[arg(
        long,
        value_name = "ELF",
        default_value = "target/thumbv7em-none-eabihf/release/firmware"
    )]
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
    let seal_key = req
        .seal_key
        .as_deref()
        .map(crate::seal::SealKey::from_file)
        .transpose()?;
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
        record_series: req.plots.is_some() || req.timeseries.is_some(),
        progress: (!req.quiet).then_some(bar_tick as fn(f64)),
        seal_key,
        export_telemetry: req.export_telemetry.clone(),
    };
    let result = match req.fsw {
        FswSite::InProcess => crate::sil::run(&s, &opts)?,
        FswSite::Qemu => run_on_qemu(&s, &opts, &req.firmware)?,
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
        let how = if req.seal_key.is_some() {
            " (keyed seal: HMAC-SHA256)"
        } else {
            ""
        };
        eprintln!("telemetry log: {}{how}", p.display());
    }
    if let Some(p) = &req.truth_csv {
        eprintln!("truth CSV: {}", p.display());
    }
    if let Some(p) = &req.export_telemetry {
        eprintln!("telemetry CSV: {}", p.display());
    }
    if let (Some(p), Some(series)) = (&req.timeseries, &result.series) {
        crate::ground::timeseries::write_timeseries(p, &series.estimates, &truth_tilts(series))?;
        eprintln!("time series: {}", p.display());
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

/// Every beam's true tilt per step, for the time series.
pub fn truth_tilts(series: &crate::report::RunSeries) -> crate::ground::timeseries::TiltSeries {
    let n = series.beam_names.len();
    crate::ground::timeseries::TiltSeries {
        kind: "truth",
        names: series
            .beam_names
            .iter()
            .map(|b| crate::ground::timeseries::beam_column(b))
            .collect(),
        samples: series
            .t_s
            .iter()
            .zip(&series.beam_tilt_nrad)
            .map(|(t, b)| (*t, b.iter().take(n).copied().collect()))
            .collect(),
    }
}

/// The run with the primary's flight software as firmware under QEMU
/// (`--fsw qemu`), once the scenario and the firmware are known to suit it.
fn run_on_qemu(s: &Scenario, opts: &RunOptions, firmware: &Path) -> Result<RunResult, CliError> {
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
    match firmware_float(firmware)? {
        Some(f) if f == s.onboard.float => {}
        Some(f) => {
            return Err(err(format!(
                "{} is a {f} build but the run asks for {} (use --float {f}, or build with `cargo firmware{}`)",
                firmware.display(),
                s.onboard.float,
                if s.onboard.float == FswFloat::F64 { "-f64" } else { "" }
            )))
        }
        None => {
            return Err(err(format!(
                "{} is not a comcal firmware ELF (build it with `cargo firmware`)",
                firmware.display()
            )))
        }
    }
    eprintln!("starting QEMU with {}", firmware.display());
    // QEMU stops when the link drops, on success, error or panic.
    let mut links = [
        AnyLink::Qemu(Box::new(QemuLink::start(firmware)?)),
        AnyLink::InProcess(crate::sil::InProcess::new(s.onboard.float)),
    ];
    Ok(crate::sil::run_with(s, opts, &mut links)?)
}

/// Refuse, before anything is simulated, an output of `comcal run` that
/// cannot be written (naming its flag) or that names one of its inputs (the
/// scenario file, the firmware, the seal key) or another of its outputs
/// (log, truth CSV, the plot directory and its files).
pub fn check_run_paths(req: &RunRequest) -> Result<(), OutputError> {
    if let Some(p) = &req.log {
        check_output("--log", p)?;
    }
    if let Some(p) = &req.truth_csv {
        check_output("--truth-csv", p)?;
    }
    if let Some(p) = &req.export_telemetry {
        check_output("--export-telemetry", p)?;
    }
    if let Some(p) = &req.timeseries {
        check_output("--timeseries", p)?;
    }
    if let Some(d) = &req.plots {
        check_output_dir("--plots", d, &PLOT_FILES)?;
    }
    let mut inputs: Vec<&Path> = scenario_input(&req.overrides).into_iter().collect();
    // An output over the key file would destroy the key.
    inputs.extend(req.seal_key.as_deref());
    if req.fsw == FswSite::Qemu {
        inputs.push(&req.firmware);
    }
    let plot_files: Vec<PathBuf> = req
        .plots
        .iter()
        .flat_map(|d| PLOT_FILES.iter().map(move |f| d.join(f)))
        .collect();
    let outputs: Vec<&Path> = [
        &req.log,
        &req.truth_csv,
        &req.export_telemetry,
        &req.timeseries,
        &req.plots,
    ]
    .into_iter()
    .flatten()
    .map(PathBuf::as_path)
    .chain(plot_files.iter().map(PathBuf::as_path))
    .collect();
    check_distinct(&inputs, &outputs)
}
