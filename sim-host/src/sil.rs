//! Software-in-the-loop: the truth drives the flight software only through
//! encoded protocol frames, the same bytes a UART would carry.
//!
//! Each control step: sample both spacecraft's sensors, send each its sensor
//! frame, read back its command (and estimate) frames, apply the commands
//! over the step. Every frame of the primary's link is recorded to the
//! telemetry log; the secondary only holds its pointing, so its frames are
//! counted but not logged (they carry no estimate).

use crate::output::{check_distinct, AtomicFile, OutputError};
use crate::scenario::{FswFloat, Scenario, ScenarioError};
use crate::status::RunStatus;
use crate::telemetry::{LogError, LogWriter};
use crate::truth::{write_truth_csv_header, TruthError, World};
use fsw::onboard::{Link, MAX_REPLY_BYTES};
use protocol::{
    command_flags, health, valid, DecodeError, EstimateFrame, Frame, Mode, Role, SensorFrame,
    StreamDecoder,
};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Why a run stopped.
#[derive(Debug)]
pub enum SimError {
    /// The scenario is unusable.
    Scenario(ScenarioError),
    /// The truth refused its configuration or a command.
    Truth(TruthError),
    /// A file could not be written.
    Io(String),
    /// The telemetry log failed.
    Log(LogError),
    /// The flight-software link failed.
    Link(String),
    /// An output file could not be written, or may not be.
    Output(OutputError),
}

impl std::fmt::Display for SimError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Scenario(e) => write!(f, "{e}"),
            Self::Truth(e) => write!(f, "truth model: {e}"),
            Self::Io(e) => write!(f, "{e}"),
            Self::Log(e) => write!(f, "{e}"),
            Self::Link(e) => write!(f, "flight-software link: {e}"),
            Self::Output(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SimError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Scenario(e) => Some(e),
            Self::Truth(e) => Some(e),
            Self::Log(e) => e.source(),
            Self::Output(e) => e.source(),
            Self::Io(_) | Self::Link(_) => None,
        }
    }
}

impl From<OutputError> for SimError {
    fn from(e: OutputError) -> Self {
        Self::Output(e)
    }
}

impl From<ScenarioError> for SimError {
    fn from(e: ScenarioError) -> Self {
        Self::Scenario(e)
    }
}
impl From<TruthError> for SimError {
    fn from(e: TruthError) -> Self {
        Self::Truth(e)
    }
}
impl From<LogError> for SimError {
    fn from(e: LogError) -> Self {
        Self::Log(e)
    }
}

/// A flight software reached through bytes.
pub trait FswLink {
    /// Send one encoded frame; append every reply byte to `reply`.
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError>;
}

/// The flight software in this process, behind its own codec.
#[derive(Debug)]
pub struct InProcess {
    link: FloatLink,
    out: Vec<u8>,
}

#[derive(Debug)]
enum FloatLink {
    F32(Box<Link<f32>>),
    F64(Box<Link<f64>>),
}

impl InProcess {
    /// A fresh, unconfigured flight software of the given float type.
    pub fn new(float: FswFloat) -> Self {
        let link = match float {
            FswFloat::F32 => FloatLink::F32(Box::default()),
            FswFloat::F64 => FloatLink::F64(Box::default()),
        };
        Self {
            link,
            out: vec![0u8; MAX_REPLY_BYTES],
        }
    }
}

impl FswLink for InProcess {
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError> {
        let n = match &mut self.link {
            FloatLink::F32(l) => l.push(request, &mut self.out),
            FloatLink::F64(l) => l.push(request, &mut self.out),
        };
        reply.extend_from_slice(self.out.get(..n).unwrap_or(&[]));
        Ok(())
    }
}

/// Where a run writes what it records.
#[derive(Debug, Default, Clone)]
pub struct RunOptions {
    /// Telemetry log file.
    pub log: Option<PathBuf>,
    /// Truth CSV file.
    pub truth_csv: Option<PathBuf>,
    /// Keep time series for plots.
    pub record_series: bool,
    /// Called with the fraction done, now and then.
    pub progress: Option<fn(f64)>,
}

/// Beam tilt of each spacecraft, nrad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct TiltPair {
    /// Primary spacecraft.
    pub primary: f64,
    /// Secondary spacecraft.
    pub secondary: f64,
}

/// One model's estimate in the summary, um.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct ModelSummary {
    /// Estimate, um.
    pub estimate_um: [f64; 3],
    /// Error against the truth, um.
    pub error_um: [f64; 3],
    /// Reported 1-sigma, um.
    pub sigma_um: [f64; 3],
}

/// Truth-side figures the frames do not carry; the log's footer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TruthFooter {
    /// True COM offset, um.
    pub truth_um: [f64; 3],
    /// Largest beam tilt over the run, nrad.
    pub max_tilt_nrad: TiltPair,
    /// Largest angle between the primary beam and the reversed secondary
    /// beam (the paper's x^T y' relative measure), nrad.
    pub max_relative_nrad: f64,
    /// Samples with a beam tilt above theta_max, both spacecraft.
    pub samples_over_limit: u64,
    /// Thrust commands clamped to [0, max] by the truth.
    pub clamped_commands: u64,
    /// Frames of the secondary's link refused, undecodable or unanswered.
    pub secondary_frames_rejected: u64,
}

/// What a run reports (`--json` prints this object).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct RunSummary {
    /// How the run ended; only an `ok` run's estimate is valid.
    #[serde(flatten)]
    pub status: RunStatus,
    /// Health bits of the last estimate frame.
    pub fsw_health: u16,
    /// Their names.
    pub fsw_health_flags: Vec<String>,
    /// Every health bit seen in any estimate frame of the run.
    pub fsw_health_seen: Vec<String>,
    /// Fraction of accelerometer samples the innovation gate rejected.
    pub gate_rejection_fraction: f64,
    /// Largest such fraction over one window of [`GATE_WINDOW_ESTIMATES`]
    /// estimate frames.
    pub max_window_rejection_fraction: f64,
    /// False when some window rejected more than [`MISFIT_FACTOR`] times
    /// the gate's significance: the filter's model stopped fitting.
    pub innovations_fit: bool,
    /// Scenario name.
    pub scenario: String,
    /// Master seed.
    pub seed: u64,
    /// Flight-software float type.
    pub fsw_float: String,
    /// Fused estimate, um.
    pub estimate_um: [f64; 3],
    /// True offset, um.
    pub truth_um: [f64; 3],
    /// Fused estimate minus truth, um.
    pub error_um: [f64; 3],
    /// Fused 1-sigma, um.
    pub sigma_um: [f64; 3],
    /// RMS over the axes of the fused error, um.
    pub rms_error_um: f64,
    /// Accelerometer-model estimate.
    pub accel_model: ModelSummary,
    /// Dynamics-model estimate.
    pub dynamics_model: ModelSummary,
    /// Largest beam tilt, nrad.
    pub max_tilt_nrad: TiltPair,
    /// Largest relative beam angle (x^T y'), nrad.
    pub max_relative_nrad: f64,
    /// Samples over the pointing limit (both spacecraft).
    pub samples_over_limit: u64,
    /// Frames sent to the primary's flight software.
    pub frames_sent: u64,
    /// Frames from it, command and estimate.
    pub frames_received: u64,
    /// Frames rejected on either side of the primary's link.
    pub frames_rejected: u64,
    /// Why, by reason.
    pub rejected_by_reason: BTreeMap<String, u64>,
    /// Frames of the secondary's link refused, undecodable or unanswered.
    pub secondary_frames_rejected: u64,
    /// Thrust commands the truth clamped to [0, max].
    pub clamped_commands: u64,
    /// Commands whose wanted wrench the allocator had to scale down.
    pub saturated_commands: u64,
    /// Accelerometer-model samples accepted.
    pub updates_accel: u32,
    /// Accelerometer-model samples rejected as outliers.
    pub outliers_accel: u32,
    /// Dynamics-model samples rejected as outliers.
    pub outliers_dyn: u32,
    /// Smallest predicted pointing margin, nrad.
    pub min_margin_nrad: f64,
    /// Mean excitation scale the MPC kept.
    pub mean_excitation_scale: f64,
    /// Simulated time, s.
    pub sim_s: f64,
    /// Wall time, s.
    pub wall_s: f64,
    /// Simulated seconds per wall second.
    pub sim_wall_ratio: f64,
}

/// Time series a run keeps for plots.
#[derive(Debug, Clone, Default)]
pub struct RunSeries {
    /// Time, s.
    pub t_s: Vec<f64>,
    /// Beam tilt, nrad.
    pub tilt_nrad: Vec<TiltPair>,
    /// Estimate frames as received.
    pub estimates: Vec<EstimateFrame>,
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The summary.
    pub summary: RunSummary,
    /// Time series, if asked for.
    pub series: Option<RunSeries>,
}

/// Folds the primary link's frames into the summary figures; shared by
/// run and replay so both report the same way.
#[derive(Debug, Default, Clone)]
pub struct Tally {
    /// Frames sent to the flight software.
    pub frames_sent: u64,
    /// Frames from it.
    pub frames_received: u64,
    /// Rejections by reason.
    pub rejected: BTreeMap<String, u64>,
    /// Last estimate.
    pub last_estimate: Option<EstimateFrame>,
    /// Smallest margin seen, rad.
    pub min_margin_rad: f64,
    /// Sum and count of the excitation scale.
    pub scale_sum: f64,
    /// Commands counted.
    pub commands: u64,
    /// Commands the allocator had to scale (saturated thrusters).
    pub saturated: u64,
    /// Every estimate, when series are kept.
    pub estimates: Option<Vec<EstimateFrame>>,
    /// Commands sent in mode `Idle` (the flight software not configured).
    pub idle_commands: u64,
    /// Health bits of every estimate frame, or-ed.
    pub health_seen: u16,
    /// Cumulative (accepted, rejected) accelerometer samples at the last
    /// estimate frames, oldest first, over [`GATE_WINDOW_ESTIMATES`].
    pub gate_window: std::collections::VecDeque<(u32, u32)>,
    /// Largest fraction of samples the gate rejected over one window.
    pub max_window_rejection: f64,
}

/// Estimate frames in the window over which the gate's rejection rate is
/// watched (360 frames: 6 minutes at the default schedule, 3600 samples).
pub const GATE_WINDOW_ESTIMATES: usize = 360;

/// A window that rejects more than this many times the gate's significance
/// means the filter's model no longer fits its innovations (at 1% and 3600
/// samples, five times is 30 standard deviations above the expected count).
pub const MISFIT_FACTOR: f64 = 5.0;

impl Tally {
    /// An empty tally.
    pub fn new(keep_estimates: bool) -> Self {
        Self {
            min_margin_rad: f64::INFINITY,
            estimates: keep_estimates.then(Vec::new),
            ..Self::default()
        }
    }

    /// Count one rejection.
    pub fn reject(&mut self, why: &str) {
        *self.rejected.entry(why.to_string()).or_insert(0) += 1;
    }

    /// Count one frame from the flight software; returns the thrusts of a
    /// command frame.
    pub fn received(&mut self, f: Result<Frame, DecodeError>) -> Option<Vec<f64>> {
        match f {
            Err(e) => {
                self.reject(&format!("fsw->sim decode: {e}"));
                None
            }
            Ok(Frame::Command(c)) => {
                self.frames_received += 1;
                if c.flags & command_flags::INPUT_REJECTED != 0 {
                    self.reject("sim->fsw refused by flight software");
                }
                self.commands += 1;
                if c.mode == Mode::Idle {
                    self.idle_commands += 1;
                }
                if c.flags & command_flags::SATURATED != 0 {
                    self.saturated += 1;
                }
                self.scale_sum += c.excitation_scale;
                Some(c.thrust_n.to_vec())
            }
            Ok(Frame::Estimate(e)) => {
                self.frames_received += 1;
                self.min_margin_rad = self.min_margin_rad.min(e.pointing_margin_rad);
                self.health_seen |= e.health;
                self.watch_gate(e.updates_accel, e.outliers_accel);
                if let Some(v) = self.estimates.as_mut() {
                    v.push(e);
                }
                self.last_estimate = Some(e);
                None
            }
            Ok(other) => {
                self.reject(&format!("fsw->sim unexpected {:?} frame", other.kind()));
                None
            }
        }
    }

    /// The summary from the tally, the truth footer and the timing.
    pub fn summary(
        &self,
        s: &Scenario,
        truth: &TruthFooter,
        sim_s: f64,
        wall_s: f64,
    ) -> RunSummary {
        let e = self.last_estimate.unwrap_or(EstimateFrame {
            seq: 0,
            t_ns: 0,
            accel: Default::default(),
            dynamics: Default::default(),
            fused: Default::default(),
            test_ratio_accel: 0.0,
            test_ratio_dyn: 0.0,
            updates_accel: 0,
            outliers_accel: 0,
            outliers_dyn: 0,
            pointing_margin_rad: f64::NAN,
            excitation_scale: 0.0,
            health: 0,
        });
        let um = |v: [f64; 3]| v.map(|x| x * 1e6);
        let model = |m: &protocol::ModelEstimate| {
            let est = um(m.d_m);
            ModelSummary {
                estimate_um: est,
                error_um: [0, 1, 2].map(|i| est[i] - truth.truth_um[i]),
                sigma_um: um(m.sigma_m),
            }
        };
        let fused = model(&e.fused);
        let rms = (fused.error_um.iter().map(|x| x * x).sum::<f64>() / 3.0).sqrt();
        RunSummary {
            status: self.status(),
            fsw_health: e.health,
            fsw_health_flags: health_names(e.health),
            fsw_health_seen: health_names(self.health_seen),
            gate_rejection_fraction: {
                let n = f64::from(e.updates_accel) + f64::from(e.outliers_accel);
                if n > 0.0 {
                    f64::from(e.outliers_accel) / n
                } else {
                    0.0
                }
            },
            max_window_rejection_fraction: self.max_window_rejection,
            innovations_fit: s.onboard.outlier_significance <= 0.0
                || self.max_window_rejection <= MISFIT_FACTOR * s.onboard.outlier_significance,
            scenario: s.name.clone(),
            seed: s.seed,
            fsw_float: s.onboard.float.to_string(),
            estimate_um: fused.estimate_um,
            truth_um: truth.truth_um,
            error_um: fused.error_um,
            sigma_um: fused.sigma_um,
            rms_error_um: rms,
            accel_model: model(&e.accel),
            dynamics_model: model(&e.dynamics),
            max_tilt_nrad: truth.max_tilt_nrad,
            max_relative_nrad: truth.max_relative_nrad,
            samples_over_limit: truth.samples_over_limit,
            frames_sent: self.frames_sent,
            frames_received: self.frames_received,
            frames_rejected: self.rejected.values().sum(),
            rejected_by_reason: self.rejected.clone(),
            secondary_frames_rejected: truth.secondary_frames_rejected,
            clamped_commands: truth.clamped_commands,
            saturated_commands: self.saturated,
            updates_accel: e.updates_accel,
            outliers_accel: e.outliers_accel,
            outliers_dyn: e.outliers_dyn,
            min_margin_nrad: self.min_margin_rad * 1e9,
            mean_excitation_scale: if self.commands > 0 {
                self.scale_sum / self.commands as f64
            } else {
                0.0
            },
            sim_s,
            wall_s,
            sim_wall_ratio: if wall_s > 0.0 {
                sim_s / wall_s
            } else {
                f64::INFINITY
            },
        }
    }
}

impl Tally {
    fn watch_gate(&mut self, accepted: u32, rejected: u32) {
        self.gate_window.push_back((accepted, rejected));
        if self.gate_window.len() > GATE_WINDOW_ESTIMATES {
            self.gate_window.pop_front();
        }
        if self.gate_window.len() == GATE_WINDOW_ESTIMATES {
            if let (Some(first), Some(last)) = (self.gate_window.front(), self.gate_window.back()) {
                let acc = f64::from(last.0.saturating_sub(first.0));
                let rej = f64::from(last.1.saturating_sub(first.1));
                if acc + rej > 0.0 {
                    self.max_window_rejection = self.max_window_rejection.max(rej / (acc + rej));
                }
            }
        }
    }

    /// What the frames say of the run: a flight software that answered
    /// every frame idle never took its configuration; a run whose last
    /// estimate is missing, not finite or built on no sample has none.
    pub fn status(&self) -> RunStatus {
        if self.commands > 0 && self.idle_commands == self.commands {
            return RunStatus::ConfigRefused(
                "the primary's flight software answered every frame idle: it did not take its configuration".into(),
            );
        }
        let Some(e) = self.last_estimate else {
            return RunStatus::NoEstimate("no estimate frame was received".into());
        };
        let values = e.fused.d_m.iter().chain(e.fused.sigma_m.iter());
        if !values.clone().all(|x| x.is_finite()) || e.fused.sigma_m.iter().any(|x| *x <= 0.0) {
            return RunStatus::NoEstimate(
                "the last estimate or its sigma is not finite and positive".into(),
            );
        }
        if e.updates_accel == 0 {
            return RunStatus::NoEstimate("the accelerometer model accepted no sample".into());
        }
        RunStatus::Ok
    }
}

/// Names of the estimate frame's health bits that are set.
pub fn health_names(bits: u16) -> Vec<String> {
    [
        (health::ACCEL_ACTIVE, "accel_active"),
        (health::DYN_UNINFORMATIVE, "dyn_uninformative"),
        (health::STEP_ERROR, "step_error"),
        (health::COVARIANCE_FAULT, "covariance_fault"),
        (health::EXCITATION_STOPPED, "excitation_stopped"),
        (health::INPUT_REJECTED, "input_rejected"),
    ]
    .iter()
    .filter(|(b, _)| bits & b != 0)
    .map(|(_, n)| (*n).to_string())
    .collect()
}

/// An encoding buffer reused across frames (no allocation or zeroing per frame).
struct Wire {
    buf: Vec<u8>,
    len: usize,
}

impl Wire {
    fn new() -> Self {
        Self {
            buf: vec![0; protocol::MAX_ENCODED],
            len: 0,
        }
    }

    fn encode(&mut self, frame: &Frame) -> Result<&[u8], SimError> {
        self.len =
            protocol::encode(frame, &mut self.buf).map_err(|e| SimError::Link(e.to_string()))?;
        Ok(self.bytes())
    }

    fn bytes(&self) -> &[u8] {
        self.buf.get(..self.len).unwrap_or(&[])
    }
}

/// Run a scenario with the in-process flight software.
pub fn run(s: &Scenario, opts: &RunOptions) -> Result<RunResult, SimError> {
    let mut links = [
        InProcess::new(s.onboard.float),
        InProcess::new(s.onboard.float),
    ];
    run_with(s, opts, &mut links)
}

/// Run a scenario against two flight-software links (primary, secondary),
/// after validating it.
pub fn run_with<L: FswLink>(
    s: &Scenario,
    opts: &RunOptions,
    links: &mut [L; 2],
) -> Result<RunResult, SimError> {
    s.validate()?;
    simulate(s, opts, links)
}

/// Run a scenario that has NOT been validated: what the run's own checks
/// (truth non-finite, flight software idle, no estimate) catch when
/// validation is bypassed. Use [`run_with`].
pub fn simulate<L: FswLink>(
    s: &Scenario,
    opts: &RunOptions,
    links: &mut [L; 2],
) -> Result<RunResult, SimError> {
    let started = Instant::now();
    let mut world = World::new(&s.truth, s.seed)?;
    let header = s.to_toml()?;
    // Outputs appear at their paths only when complete (see `output`).
    let outputs: Vec<&Path> = opts
        .log
        .iter()
        .chain(&opts.truth_csv)
        .map(|p| p.as_path())
        .collect();
    check_distinct(&[], &outputs)?;
    let mut log = match &opts.log {
        Some(p) => Some(LogWriter::new(AtomicFile::create(p)?, &header)?),
        None => None,
    };
    let mut csv = match &opts.truth_csv {
        Some(p) => {
            let mut w = AtomicFile::create(p)?;
            write_truth_csv_header(&mut w).map_err(|e| OutputError::write(p, e))?;
            Some(w)
        }
        None => None,
    };
    let dt_ns = (s.truth.dt_s * 1e9).round() as u64;
    let steps = (s.duration_s / s.truth.dt_s).round() as u64;
    let n_thr = [
        s.truth.primary.thrusters.len(),
        s.truth.secondary.thrusters.len(),
    ];
    let mut tally = Tally::new(opts.record_series);
    let mut sec_rejected = 0u64;
    let mut sec_idle = 0u64;
    let mut non_finite: Option<String> = None;
    let mut truth = TruthFooter {
        truth_um: s.truth.primary.com_offset_m.map(|x| x * 1e6),
        ..TruthFooter::default()
    };
    let mut series = opts.record_series.then(RunSeries::default);
    let mut reply = Vec::with_capacity(2 * protocol::MAX_ENCODED);
    let mut dec = StreamDecoder::new();

    let mut wire = Wire::new();
    for (i, role) in [Role::Primary, Role::Secondary].into_iter().enumerate() {
        let bytes = wire.encode(&Frame::Config(s.config_frame(role, &world)?))?;
        reply.clear();
        let link = links
            .get_mut(i)
            .ok_or_else(|| SimError::Link("no link".into()))?;
        link.exchange(bytes, &mut reply)?;
        if i == 0 {
            tally.frames_sent += 1;
            if let Some(l) = log.as_mut() {
                l.frames(bytes)?;
                l.frames(&reply)?;
            }
        }
    }

    let mut thrust = [vec![0.0; n_thr[0]], vec![0.0; n_thr[1]]];
    let theta_max = s.onboard.theta_max_rad;
    let progress_every = (steps / 200).max(1);
    for k in 0..steps {
        let samples = world.sense();
        let t_ns = k * dt_ns;
        for (i, smp) in samples.iter().enumerate() {
            let frame = Frame::Sensor(SensorFrame {
                seq: u32::try_from(k).unwrap_or(u32::MAX),
                t_ns,
                gyro_rad_s: smp.gyro_rad_s,
                ang_accel_rad_s2: smp.ang_accel_rad_s2,
                accel_m_s2: smp.accel_m_s2,
                tilt_rad: smp.tilt_rad,
                star_q_bn: smp.star_q_bn,
                valid: valid::ALL,
            });
            let bytes = wire.encode(&frame)?;
            reply.clear();
            let link = links
                .get_mut(i)
                .ok_or_else(|| SimError::Link("no link".into()))?;
            link.exchange(bytes, &mut reply)?;
            let mut got_command = false;
            let mut rest: &[u8] = &reply;
            while let (Some(f), r) = dec.push(rest) {
                rest = r;
                if i == 0 {
                    if let Some(t) = tally.received(f) {
                        got_command = true;
                        apply(&mut thrust[0], &t);
                    }
                } else {
                    match f {
                        Ok(Frame::Command(c)) => {
                            got_command = true;
                            sec_idle += u64::from(c.mode == Mode::Idle);
                            if c.flags & command_flags::INPUT_REJECTED != 0 {
                                sec_rejected += 1;
                            }
                            apply(&mut thrust[1], &c.thrust_n);
                        }
                        Ok(_) => {}
                        Err(_) => sec_rejected += 1,
                    }
                }
            }
            if i == 0 {
                tally.frames_sent += 1;
                if !got_command {
                    tally.reject("no command in reply (previous command held)");
                }
                if let Some(l) = log.as_mut() {
                    l.frames(wire.bytes())?;
                    l.frames(&reply)?;
                }
            } else if !got_command {
                sec_rejected += 1;
            }
        }
        let step = world.step(&thrust[0], &thrust[1])?;
        truth.clamped_commands += u64::from(step.clamped);
        let p = world.pointing();
        if let Some(what) = non_finite_truth(&world, &p) {
            non_finite = Some(format!("{what} at t = {:.1} s", world.t_s()));
            break;
        }
        let tilts = TiltPair {
            primary: p.primary.total_rad * 1e9,
            secondary: p.secondary.total_rad * 1e9,
        };
        truth.max_tilt_nrad.primary = truth.max_tilt_nrad.primary.max(tilts.primary);
        truth.max_tilt_nrad.secondary = truth.max_tilt_nrad.secondary.max(tilts.secondary);
        truth.max_relative_nrad = truth.max_relative_nrad.max(p.relative_rad * 1e9);
        truth.samples_over_limit += u64::from(p.primary.total_rad > theta_max)
            + u64::from(p.secondary.total_rad > theta_max);
        if let Some(w) = csv.as_mut() {
            world
                .truth_row()
                .write_csv(w)
                .map_err(|e| SimError::Io(e.to_string()))?;
        }
        if let Some(sr) = series.as_mut() {
            sr.t_s.push(world.t_s());
            sr.tilt_nrad.push(tilts);
        }
        if let Some(cb) = opts.progress {
            if k % progress_every == 0 {
                cb(k as f64 / steps as f64);
            }
        }
    }
    truth.secondary_frames_rejected = sec_rejected;
    let sim_s = (steps * dt_ns) as f64 * 1e-9;
    if let Some(l) = log {
        let footer = serde_json::to_string(&truth).map_err(|e| SimError::Io(e.to_string()))?;
        l.finish(&footer)?.commit()?;
    }
    if let Some(w) = csv {
        w.commit()?;
    }
    let wall_s = started.elapsed().as_secs_f64();
    let mut summary = tally.summary(s, &truth, sim_s, wall_s);
    if let Some(why) = non_finite {
        summary.status = RunStatus::TruthNonFinite(why);
    } else if summary.status.is_ok() && steps > 0 && sec_idle >= steps {
        summary.status = RunStatus::ConfigRefused(
            "the secondary's flight software answered every frame idle: it did not take its configuration".into(),
        );
    }
    if let Some(sr) = series.as_mut() {
        sr.estimates = tally.estimates.take().unwrap_or_default();
    }
    Ok(RunResult { summary, series })
}

/// What part of the truth went non-finite, if any.
fn non_finite_truth(world: &World, p: &crate::truth::PointingTruth) -> Option<&'static str> {
    if !(p.primary.total_rad.is_finite() && p.secondary.total_rad.is_finite()) {
        return Some("beam tilt");
    }
    for which in 0..2 {
        let plant = world.plant(which)?;
        let a = &plant.attitude;
        if !(a.q_bn.coords.iter().all(|x| x.is_finite())
            && a.omega_rad_s.iter().all(|x| x.is_finite()))
        {
            return Some(if which == 0 {
                "primary attitude"
            } else {
                "secondary attitude"
            });
        }
        if !(plant.orbit.r_m.iter().all(|x| x.is_finite())
            && plant.orbit.v_m_s.iter().all(|x| x.is_finite()))
        {
            return Some(if which == 0 {
                "primary orbit"
            } else {
                "secondary orbit"
            });
        }
    }
    None
}

/// Copy a command's thrusts into the held command; a short (idle) command
/// leaves the thrusters it does not name off.
fn apply(held: &mut [f64], thrust_n: &[f64]) {
    for (i, h) in held.iter_mut().enumerate() {
        *h = thrust_n.get(i).copied().unwrap_or(0.0);
    }
}
