//! The `comcal` subcommands (argument parsing is in `main.rs`).

use crate::montecarlo::{self, McStats, PendingShard};
use crate::output::{check_distinct, OutputError};
use crate::plots::{decimate, draw, Panel, Series};
use crate::replay::{replay_file, ReplayError, MAX_LISTED};
use crate::scenario::{builtins, FswFloat, Scenario};
use crate::sil::{self, RunOptions, RunResult, RunSummary, SimError};
use crate::status::{EXIT_NO_ESTIMATE, EXIT_REPLAY_MISMATCH};
use crate::telemetry::LogError;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;
use std::time::Instant;

/// A failed subcommand, printed as `comcal: error: ...`.
pub type CliError = Box<dyn std::error::Error>;

/// Scenario selection and overrides.
#[derive(Debug, Clone)]
pub struct Overrides {
    /// Built-in name or .toml path.
    pub scenario: String,
    /// Duration, s.
    pub duration_s: Option<f64>,
    /// Thrust noise, uN.
    pub thrust_noise_un: Option<f64>,
    /// Offset, um, "X,Y,Z".
    pub offset_um: Option<String>,
    /// "f32" or "f64".
    pub float: Option<String>,
}

/// Standard output could not be written (a full disk, a closed file; a
/// closed pipe is not an error, see [`out`]).
#[derive(Debug)]
pub struct StdoutError(pub std::io::Error);

impl std::fmt::Display for StdoutError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "standard output: {}", self.0)
    }
}

impl std::error::Error for StdoutError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.0)
    }
}

static STDOUT_CLOSED: AtomicBool = AtomicBool::new(false);

/// Whether the reader of standard output went away (`comcal ... | head`);
/// what is still to be printed is dropped.
pub fn stdout_closed() -> bool {
    STDOUT_CLOSED.load(Ordering::Relaxed)
}

/// Write to the locked standard output and flush. A closed pipe ends the
/// output quietly (the command still finishes and exits with its own code);
/// any other write error is a [`StdoutError`].
pub fn out(f: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<(), StdoutError> {
    if stdout_closed() {
        return Ok(());
    }
    let mut o = std::io::stdout().lock();
    match f(&mut o).and_then(|()| o.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
            STDOUT_CLOSED.store(true, Ordering::Relaxed);
            Ok(())
        }
        Err(e) => Err(StdoutError(e)),
    }
}

// In this module `println!` and `print!` go through [`out`] and return a
// `StdoutError` with `?` (so they are for functions returning a `Result`),
// and `eprintln!` never panics (a closed stderr drops the line): the std
// macros panic on a closed pipe.
// The arguments are formatted first, in the caller (where a `?` in them
// means what it says).
macro_rules! println {
    ($($arg:tt)*) => {{
        let text = format!($($arg)*);
        out(|o| writeln!(o, "{text}"))?
    }};
}

macro_rules! print {
    ($($arg:tt)*) => {{
        let text = format!($($arg)*);
        out(|o| o.write_all(text.as_bytes()))?
    }};
}

macro_rules! eprintln {
    ($($arg:tt)*) => {{
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

fn err(msg: impl Into<String>) -> CliError {
    msg.into().into()
}

impl Overrides {
    /// The scenario with the overrides applied and validated.
    pub fn scenario(&self) -> Result<Scenario, CliError> {
        let mut s = Scenario::load(&self.scenario)?;
        if let Some(d) = self.duration_s {
            if !(d.is_finite() && d > 0.0) {
                return Err(err(format!(
                    "--duration {d}: must be a positive number of seconds"
                )));
            }
            s.duration_s = d;
        }
        if let Some(x) = self.thrust_noise_un {
            if !(x.is_finite() && x >= 0.0) {
                return Err(err(format!("--thrust-noise-un {x}: must be >= 0 uN")));
            }
            s.truth.primary.thrust_noise_n = x * 1e-6;
            s.truth.secondary.thrust_noise_n = x * 1e-6;
        }
        if let Some(text) = &self.offset_um {
            let v: Result<Vec<f64>, _> = text.split(',').map(|p| p.trim().parse::<f64>()).collect();
            match v.as_deref() {
                Ok([x, y, z]) if [x, y, z].iter().all(|c| c.is_finite()) => {
                    s.truth.primary.com_offset_m = [x * 1e-6, y * 1e-6, z * 1e-6];
                }
                _ => {
                    return Err(err(format!(
                        "--offset-um '{text}': expected three numbers in um, e.g. 200,200,200"
                    )))
                }
            }
        }
        if let Some(f) = &self.float {
            s.onboard.float = match f.as_str() {
                "f32" => FswFloat::F32,
                "f64" => FswFloat::F64,
                other => return Err(err(format!("--float '{other}': expected f32 or f64"))),
            };
        }
        s.validate()?;
        Ok(s)
    }
}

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

fn progress_bar(len: u64, quiet: bool, what: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template(&format!(
        "{what} [{{bar:40}}] {{percent:>3}}% {{elapsed}} (eta {{eta}})"
    )) {
        b.set_style(style);
    }
    b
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
        let written = write_plots(dir, &s, &result)?;
        for w in written {
            eprintln!("figure: {}", w.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn v3(v: [f64; 3]) -> String {
    format!("[{:>8.2}, {:>8.2}, {:>8.2}]", v[0], v[1], v[2])
}

/// The human-readable summary.
pub fn print_summary(r: &RunSummary, s: &Scenario) -> Result<(), StdoutError> {
    println!(
        "scenario {}  seed {}  fsw {}",
        r.scenario, r.seed, r.fsw_float
    );
    println!("  {}", s.description);
    println!("COM offset (body X, Y, Z), um:");
    println!("  fused estimate   {}", v3(r.estimate_um));
    println!("  truth            {}", v3(r.truth_um));
    println!("  error            {}", v3(r.error_um));
    println!("  1-sigma          {}", v3(r.sigma_um));
    println!("  RMS error        {:.2} um", r.rms_error_um);
    println!(
        "  accelerometer model  estimate {}  1-sigma {}",
        v3(r.accel_model.estimate_um),
        v3(r.accel_model.sigma_um)
    );
    println!(
        "  dynamics model       estimate {}  1-sigma {}",
        v3(r.dynamics_model.estimate_um),
        v3(r.dynamics_model.sigma_um)
    );
    println!(
        "  accelerometer samples accepted {}, outliers rejected {} (accel) {} (dynamics)",
        r.updates_accel, r.outliers_accel, r.outliers_dyn
    );
    if !r.innovations_fit {
        println!(
            "  WARNING: the filter's innovations stopped fitting: {:.1}% of the samples rejected over one window (gate significance {:.1}%); the estimate and its sigma are suspect",
            100.0 * r.max_window_rejection_fraction,
            100.0 * s.onboard.outlier_significance
        );
    }
    println!(
        "pointing (limit {:.1} nrad):",
        s.onboard.theta_max_rad * 1e9
    );
    println!(
        "  max beam tilt    primary {:.2} nrad, secondary {:.2} nrad; samples over limit {}",
        r.max_tilt_nrad.primary, r.max_tilt_nrad.secondary, r.samples_over_limit
    );
    println!(
        "  max relative beam angle (x^T y') {:.2} nrad",
        r.max_relative_nrad
    );
    println!(
        "  smallest predicted margin {:.2} nrad, mean excitation scale {:.3}",
        r.min_margin_nrad, r.mean_excitation_scale
    );
    println!(
        "frames: sent {}, received {}, rejected {}; secondary link rejected {}",
        r.frames_sent, r.frames_received, r.frames_rejected, r.secondary_frames_rejected
    );
    println!(
        "thrusters: {} commands saturated (wrench scaled by the allocator), {} clamped by the truth",
        r.saturated_commands, r.clamped_commands
    );
    for (why, n) in &r.rejected_by_reason {
        println!("  rejected {n}: {why}");
    }
    println!(
        "time: {:.1} s simulated in {:.2} s wall, ratio {:.0}",
        r.sim_s, r.wall_s, r.sim_wall_ratio
    );
    Ok(())
}

/// `comcal scenarios`.
pub fn list_scenarios() -> Result<ExitCode, CliError> {
    for s in builtins() {
        println!("{:<16} {:>6.0} s  {}", s.name, s.duration_s, s.description);
    }
    Ok(ExitCode::SUCCESS)
}

/// `comcal scenarios show NAME`.
pub fn show_scenario(name: &str) -> Result<ExitCode, CliError> {
    let s = Scenario::load(name)?;
    print!("{}", s.to_toml()?);
    Ok(ExitCode::SUCCESS)
}

/// The scenario file a `--scenario` names, if it names one (see
/// [`Scenario::load`]).
fn scenario_input(o: &Overrides) -> Option<&Path> {
    o.scenario
        .ends_with(".toml")
        .then_some(Path::new(o.scenario.as_str()))
}

/// The files `write_plots` writes into its directory.
pub const PLOT_FILES: [&str; 4] = [
    "fig11_beam_tilt.svg",
    "fig12_error.svg",
    "fig13_outliers.svg",
    "fig14_models.svg",
];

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

/// Refuse a `comcal montecarlo --out` that names the scenario file.
pub fn check_montecarlo_paths(req: &McRequest) -> Result<(), OutputError> {
    let inputs: Vec<&Path> = scenario_input(&req.overrides).into_iter().collect();
    let outputs: Vec<&Path> = req.out.iter().map(PathBuf::as_path).collect();
    check_distinct(&inputs, &outputs)
}

/// `comcal replay FILE`: exit 0 only for a log verified in full; 1
/// ([`EXIT_REPLAY_MISMATCH`]) for any damage, missing part, reordering or
/// reply not reproduced; 2 for a file that cannot be read or is no v2 log.
pub fn replay(file: &Path, json: bool) -> Result<ExitCode, CliError> {
    let r = match replay_file(file) {
        Ok(r) => r,
        Err(
            e @ ReplayError::Read {
                source: SimError::Log(LogError::BadHeader(_)) | SimError::Scenario(_),
                ..
            },
        ) => {
            eprintln!("replay: {e}");
            eprintln!(
                "replay: NOT VERIFIED: the header cannot be read or parsed, nothing could be replayed"
            );
            return Ok(ExitCode::from(EXIT_REPLAY_MISMATCH));
        }
        Err(e) => return Err(e.into()),
    };
    for d in &r.damage {
        eprintln!(
            "replay: damaged frame ending at byte {}: {} (skipped)",
            d.offset, d.what
        );
    }
    for p in r
        .problems
        .iter()
        .filter(|p| p.kind != crate::replay::ProblemKind::DamagedFrame)
    {
        eprintln!("replay: {p}");
    }
    if r.problem_count > MAX_LISTED as u64 {
        eprintln!(
            "replay: ... {} problems in all (the first {MAX_LISTED} listed)",
            r.problem_count
        );
    }
    if r.footer_missing {
        eprintln!("replay: no intact truth footer: beam tilt figures unavailable (shown as 0)");
    }
    if json {
        println!("{}", serde_json::to_string(&r.summary)?);
    } else {
        print_summary(&r.summary, &r.scenario)?;
    }
    eprintln!(
        "replay: {} frames read, {} replayed, {} replies compared, {} differ{}; {:.0} frames/s",
        r.frames_read,
        r.frames_replayed,
        r.compared,
        r.mismatches,
        r.first_mismatch_seq
            .map(|q| format!(" (first at seq {q})"))
            .unwrap_or_default(),
        r.frames_read as f64 / r.wall_s.max(1e-9)
    );
    if !r.verified() {
        eprintln!(
            "replay: NOT VERIFIED: {} problem(s) in {}; the summary covers the intact part only",
            r.problem_count.max(1),
            file.display()
        );
        return Ok(ExitCode::from(EXIT_REPLAY_MISMATCH));
    }
    eprintln!(
        "replay: verified: header and footer seals, config frame, {} frames in order, every reply bit-identical",
        r.frames_read
    );
    Ok(ExitCode::SUCCESS)
}

/// `comcal montecarlo` arguments.
#[derive(Debug, Clone)]
pub struct McRequest {
    /// Scenario and overrides.
    pub overrides: Overrides,
    /// Runs.
    pub runs: u64,
    /// Campaign seed.
    pub seed: u64,
    /// Shard range "A..B".
    pub seed_range: Option<String>,
    /// Shard output.
    pub out: Option<PathBuf>,
    /// JSON output.
    pub json: bool,
    /// No progress bar.
    pub quiet: bool,
}

/// Failed runs `print_stats` lists before "and N more".
const FAILED_LISTED: usize = 20;

fn print_stats(st: &McStats) -> Result<(), StdoutError> {
    println!(
        "Monte Carlo: scenario {}, campaign seed {}, {} runs ({} ok, {} failed)",
        st.scenario, st.seed, st.runs, st.runs_ok, st.runs_failed
    );
    if st.runs_failed > 0 {
        let by: Vec<String> = st
            .failed_by_status
            .iter()
            .map(|(name, n)| format!("{n} {name}"))
            .collect();
        println!("  failed runs, not in the statistics: {}", by.join(", "));
        for f in st.failed_runs.iter().take(FAILED_LISTED) {
            println!(
                "    run {:>4} seed {:>20}: {}: {}",
                f.index,
                f.seed,
                f.status.name(),
                f.status
            );
        }
        if st.failed_runs.len() > FAILED_LISTED {
            println!("    and {} more", st.failed_runs.len() - FAILED_LISTED);
        }
    }
    let Some(e) = &st.errors else {
        println!("  no run produced a valid estimate: no statistics");
        return Ok(());
    };
    println!("  statistics over the {} ok runs:", st.runs_ok);
    println!("  mean error         {} um", v3(e.mean_error_um));
    println!("  RMS error per axis {} um", v3(e.rms_error_axis_um));
    println!("  mean 1-sigma       {} um", v3(e.mean_sigma_um));
    println!("  RMS error          {:.2} um", e.rms_error_um);
    println!(
        "  within 3 sigma on every axis: {} of {} ok runs",
        e.runs_within_3_sigma, st.runs_ok
    );
    println!(
        "  worst beam tilt    primary {:.2} nrad, secondary {:.2} nrad",
        e.max_tilt_nrad.primary, e.max_tilt_nrad.secondary
    );
    println!("  frames rejected    {}", e.frames_rejected);
    Ok(())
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
    let range = match &req.seed_range {
        Some(r) => montecarlo::parse_range(r).map_err(err)?,
        None => {
            if req.runs == 0 {
                return Err(err("--runs must be at least 1"));
            }
            (0, req.runs)
        }
    };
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
            "  run {:>4} seed {:>20}: error {} um, 1-sigma {} um, max tilt {:.2}/{:.2} nrad",
            r.index,
            r.seed,
            v3(r.summary.error_um),
            v3(r.summary.sigma_um),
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
pub fn merge(files: &[PathBuf], json: bool) -> Result<ExitCode, CliError> {
    let mut shards = Vec::new();
    for f in files {
        shards.push((f.display().to_string(), montecarlo::read_shard(f)?));
    }
    let st = montecarlo::merge(&shards)?;
    report_stats(&st, json)
}

/// `comcal bench`: the performance figures.
pub fn bench(duration_s: f64, runs: u64) -> Result<ExitCode, CliError> {
    let mut s = crate::scenario::paper();
    s.duration_s = duration_s;
    let dir = std::env::temp_dir().join(format!("comcal-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let log = dir.join("bench.tlm");
    let r = sil::run(&s, &RunOptions::default())?;
    println!(
        "run (paper, {:.0} s, no log): {:.2} s wall, simulated/wall ratio {:.0}",
        duration_s, r.summary.wall_s, r.summary.sim_wall_ratio
    );
    if stdout_closed() {
        let _ = std::fs::remove_dir_all(&dir);
        return Ok(ExitCode::SUCCESS);
    }
    let r = sil::run(
        &s,
        &RunOptions {
            log: Some(log.clone()),
            ..RunOptions::default()
        },
    )?;
    println!(
        "run (paper, {:.0} s, with log): {:.2} s wall, simulated/wall ratio {:.0}",
        duration_s, r.summary.wall_s, r.summary.sim_wall_ratio
    );
    if stdout_closed() {
        let _ = std::fs::remove_dir_all(&dir);
        return Ok(ExitCode::SUCCESS);
    }
    let t = Instant::now();
    let rep = replay_file(&log)?;
    let wall = t.elapsed().as_secs_f64();
    println!(
        "replay: {} frames ({} replayed) in {:.2} s: {:.0} frames/s ({} replies compared, {} differ, verified: {})",
        rep.frames_read,
        rep.frames_replayed,
        wall,
        rep.frames_read as f64 / wall.max(1e-9),
        rep.compared,
        rep.mismatches,
        rep.verified()
    );
    if stdout_closed() {
        let _ = std::fs::remove_dir_all(&dir);
        return Ok(ExitCode::SUCCESS);
    }
    let t = Instant::now();
    let shard = montecarlo::campaign(&s, 1, (0, runs), &|| {})?;
    let wall = t.elapsed().as_secs_f64();
    println!(
        "montecarlo: {} runs of {:.0} s on {} threads in {:.2} s: {:.2} runs/s",
        shard.runs.len(),
        duration_s,
        rayon::current_num_threads(),
        wall,
        shard.runs.len() as f64 / wall.max(1e-9)
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(ExitCode::SUCCESS)
}

/// Figures 11-14 of the paper for one run; figure 13 (without outlier
/// removal) and the single-model curves come from re-running the same
/// scenario and seed with the outlier test off.
pub fn write_plots(dir: &Path, s: &Scenario, r: &RunResult) -> Result<Vec<PathBuf>, CliError> {
    std::fs::create_dir_all(dir).map_err(|e| err(format!("{}: {e}", dir.display())))?;
    let Some(series) = &r.series else {
        return Ok(Vec::new());
    };
    let n = 4000;
    let limit = s.onboard.theta_max_rad * 1e9;
    let t_end = series.t_s.last().copied().unwrap_or(0.0);
    let tilt = |f: fn(&crate::sil::TiltPair) -> f64| {
        decimate(
            &series
                .t_s
                .iter()
                .zip(&series.tilt_nrad)
                .map(|(t, p)| (*t, f(p)))
                .collect::<Vec<_>>(),
            n,
        )
    };
    let mut out = Vec::new();
    let p = dir.join(PLOT_FILES[0]);
    draw(
        &p,
        &[Panel {
            title: format!(
                "Figure 11: beam tilt from the line of sight ({}, seed {})",
                s.name, s.seed
            ),
            x_label: "time (s)".into(),
            y_label: "beam tilt (nrad)".into(),
            series: vec![
                Series::new("primary", tilt(|p| p.primary)),
                Series::new("secondary", tilt(|p| p.secondary)),
                Series::thin("limit 10 nrad", vec![(0.0, limit), (t_end, limit)]),
            ],
            y_range: Some((0.0, limit * 1.2)),
        }],
    )?;
    out.push(p);

    let truth = s.truth.primary.com_offset_m;
    let axes = ["X", "Y", "Z"];
    let err_series = |est: &[protocol::EstimateFrame],
                      pick: fn(&protocol::EstimateFrame) -> protocol::ModelEstimate,
                      i: usize| {
        let pts: Vec<(f64, f64)> = est
            .iter()
            .map(|e| (e.t_ns as f64 * 1e-9, (pick(e).d_m[i] - truth[i]) * 1e6))
            .collect();
        let sig: Vec<(f64, f64)> = est
            .iter()
            .map(|e| (e.t_ns as f64 * 1e-9, pick(e).sigma_m[i] * 1e6))
            .collect();
        (pts, sig)
    };
    let fused = |e: &protocol::EstimateFrame| e.fused;
    let accel = |e: &protocol::EstimateFrame| e.accel;
    let dynm = |e: &protocol::EstimateFrame| e.dynamics;
    // Skip the first estimates, whose prior-sized sigma would flatten the axes.
    let est: Vec<_> = series
        .estimates
        .iter()
        .filter(|e| e.t_ns as f64 * 1e-9 > 100.0)
        .copied()
        .collect();
    let mut panels = Vec::new();
    for (i, name) in axes.iter().enumerate() {
        let (pts, sig) = err_series(&est, fused, i);
        let neg: Vec<(f64, f64)> = sig.iter().map(|(t, s)| (*t, -s)).collect();
        panels.push(Panel {
            title: format!("Figure 12: fused estimation error, {name} axis"),
            x_label: "time (s)".into(),
            y_label: format!("error {name} (um)"),
            series: vec![
                Series::new("fused error", pts),
                Series::thin("+1 sigma", sig),
                Series::thin("-1 sigma", neg),
            ],
            y_range: None,
        });
    }
    let p = dir.join(PLOT_FILES[1]);
    draw(&p, &panels)?;
    out.push(p);

    let mut no_outlier = s.clone();
    no_outlier.onboard.outlier_significance = 0.0;
    let r2 = sil::run(
        &no_outlier,
        &RunOptions {
            record_series: true,
            ..RunOptions::default()
        },
    )?;
    let est2: Vec<_> = r2
        .series
        .map(|x| x.estimates)
        .unwrap_or_default()
        .into_iter()
        .filter(|e| e.t_ns as f64 * 1e-9 > 100.0)
        .collect();
    let mut panels = Vec::new();
    for (i, name) in axes.iter().enumerate() {
        panels.push(Panel {
            title: format!("Figure 13: {name} error with and without outlier removal"),
            x_label: "time (s)".into(),
            y_label: format!("error {name} (um)"),
            series: vec![
                Series::new("with outlier removal", err_series(&est, fused, i).0),
                Series::new("without", err_series(&est2, fused, i).0),
            ],
            y_range: None,
        });
    }
    let p = dir.join(PLOT_FILES[2]);
    draw(&p, &panels)?;
    out.push(p);

    let mut panels = Vec::new();
    for (i, name) in axes.iter().enumerate() {
        panels.push(Panel {
            title: format!("Figure 14: {name} error, single models against fused"),
            x_label: "time (s)".into(),
            y_label: format!("error {name} (um)"),
            series: vec![
                Series::new("fused", err_series(&est, fused, i).0),
                Series::new("accelerometer model", err_series(&est, accel, i).0),
                Series::thin("dynamics model", err_series(&est, dynm, i).0),
            ],
            y_range: None,
        });
    }
    let p = dir.join(PLOT_FILES[3]);
    draw(&p, &panels)?;
    out.push(p);
    Ok(out)
}
