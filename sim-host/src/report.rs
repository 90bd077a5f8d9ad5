//! What a run reports: the summary (`--json`), the truth footer of the log,
//! the time series kept for plots, and the [`Tally`] that folds the primary
//! link's frames into the summary (shared by run and replay).

use crate::scenario::Scenario;
use crate::status::RunStatus;
use protocol::units::{NRAD_PER_RAD, UM_PER_M};
use protocol::{command_flags, health, DecodeError, EstimateFrame, Frame, Mode};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Beam tilt of each spacecraft, nrad: the worst of its beams.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TiltPair {
    /// Primary spacecraft.
    pub primary: f64,
    /// Secondary spacecraft (in a triangle: the worst of the secondary's
    /// and the tertiary's, the two that only hold their pointing).
    pub secondary: f64,
}

/// One beam over a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct BeamReport {
    /// The beam, named by its link: `A->B` is A's telescope towards B (A
    /// the primary, B the secondary, C the tertiary).
    pub beam: String,
    /// Largest tilt from its line of sight, nrad.
    pub max_tilt_nrad: f64,
    /// Samples with its tilt above theta_max.
    pub samples_over_limit: u64,
    /// First and last sample time over theta_max, s (none: never).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub over_limit_s: Option<[f64; 2]>,
}

impl BeamReport {
    /// A beam not yet flown.
    pub fn named(beam: &str) -> Self {
        Self {
            beam: beam.into(),
            ..Self::default()
        }
    }
}

/// One link's relative measure over a run (eqs. 13-15).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct LinkRelative {
    /// The link, `A-B`.
    pub link: String,
    /// Largest angle between one end's beam and the other's reversed, nrad.
    pub max_relative_nrad: f64,
}

/// One model's estimate in the summary, um.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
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
    /// Samples with a beam tilt above theta_max, every beam.
    pub samples_over_limit: u64,
    /// Every beam (empty in a log recorded before beams were reported).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub beams: Vec<BeamReport>,
    /// Every link's relative measure (empty likewise).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub links_relative: Vec<LinkRelative>,
    /// Thrust commands clamped to [0, max] by the truth.
    pub clamped_commands: u64,
    /// Frames of the secondary's link refused, undecodable or unanswered.
    pub secondary_frames_rejected: u64,
    /// Cramer-Rao bound on each component of the offset from the executed
    /// maneuver and the truth's noise (`crate::bound`), um; zeros in a log
    /// recorded before the bound was.
    #[serde(default)]
    pub bound_um: [f64; 3],
    /// When each beam was over theta_max (none: never).
    #[serde(default, skip_serializing_if = "OverLimitTimes::is_empty")]
    pub over_limit_s: OverLimitTimes,
    /// The faults the truth flew, and those the secondary's flight software
    /// reported (the primary's are frames of the log).
    #[serde(default, skip_serializing_if = "FaultReport::is_empty")]
    pub faults: FaultReport,
    /// What each spacecraft's link and its command discipline did (none:
    /// a perfect link and no restart).
    #[serde(default, skip_serializing_if = "LinkReport::is_quiet")]
    pub link: LinkReport,
}

/// One spacecraft's link over a run: what the link did to the frames,
/// and what the simulator's side did about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct LinkSide {
    /// What the link did, both ways (see `crate::link_faults`).
    pub link: crate::link_faults::LinkCounts,
    /// Replies that did not decode (a bit flip on the way down).
    pub replies_undecodable: u64,
    /// Commands not applied because one numbered as high or higher was
    /// already (a duplicate, or one overtaken on the link).
    pub commands_ignored: u64,
    /// Steps whose command did not come, flown on the plan the command
    /// before gave for them (`protocol::Flown::Next`).
    pub steps_on_next: u64,
    /// Steps whose command did not come, two or more after the last one
    /// taken, flown on its brake or its hold (`protocol::Flown::Brake`,
    /// `protocol::Flown::Hold`).
    #[serde(default)]
    pub steps_on_hold: u64,
    /// Steps flown with no thrust: no command, and none taken recently
    /// enough to cover them.
    pub steps_without_thrust: u64,
    /// Restarts of the flight software, s.
    pub restarts_s: Vec<f64>,
    /// Configuration frames sent again because the flight software asked, s.
    pub configs_resent_s: Vec<f64>,
}

impl LinkSide {
    fn is_quiet(&self) -> bool {
        *self == Self::default()
    }
}

/// Both spacecraft's links.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct LinkReport {
    /// The calibrating spacecraft's.
    pub primary: LinkSide,
    /// The holding spacecraft's.
    pub secondary: LinkSide,
}

impl LinkReport {
    /// Nothing happened on either link.
    pub fn is_quiet(&self) -> bool {
        self.primary.is_quiet() && self.secondary.is_quiet()
    }

    /// Spacecraft `which`'s (0 primary, else secondary).
    pub fn side_mut(&mut self, which: usize) -> &mut LinkSide {
        if which == 0 {
            &mut self.primary
        } else {
            &mut self.secondary
        }
    }
}

/// First and last sample time with the beam over theta_max, s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct OverLimitTimes {
    /// The primary's beam.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub primary: Option<[f64; 2]>,
    /// The secondary's beam.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub secondary: Option<[f64; 2]>,
}

impl OverLimitTimes {
    /// Neither beam was ever over.
    pub fn is_empty(&self) -> bool {
        self.primary.is_none() && self.secondary.is_none()
    }

    /// Note a sample at `t_s` over the limit on spacecraft `which` (0, 1).
    pub fn note(&mut self, which: usize, t_s: f64) {
        let slot = if which == 0 {
            &mut self.primary
        } else {
            &mut self.secondary
        };
        *slot = Some(slot.map_or([t_s, t_s], |[first, _]| [first, t_s]));
    }
}

/// One fault the truth flew.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InjectedFault {
    /// `primary`, `secondary` or `tertiary`.
    pub spacecraft: String,
    /// The scenario's kind (`thruster_stuck_on`, ...).
    pub kind: String,
    /// Thruster (layout index), for a thruster fault.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thruster: Option<usize>,
    /// Sensor, for a dropout.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<String>,
    /// Starts, s.
    pub start_s: f64,
    /// Ends, s (none: at the end of the run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_s: Option<f64>,
}

impl InjectedFault {
    /// The report of a scenario fault.
    pub fn of(f: &crate::truth::faults::FaultSpec) -> Self {
        let sensor = match f.kind {
            crate::truth::faults::FaultKind::SensorDropout { sensor } => {
                Some(sensor.name().to_string())
            }
            _ => None,
        };
        Self {
            spacecraft: f.spacecraft.name().into(),
            kind: f.kind.name().into(),
            thruster: f.kind.thruster(),
            sensor,
            start_s: f.start_s,
            end_s: f.end_s(),
        }
    }
}

/// One fault a flight software reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectedFault {
    /// `primary`, `secondary` or `tertiary`.
    pub spacecraft: String,
    /// `thruster_stuck_on`, `thruster_stuck_off`, `thrust_noise` or
    /// `unisolated`.
    pub kind: String,
    /// The thruster it isolated (none: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thruster: Option<u8>,
    /// First sample that showed it, s.
    pub onset_s: f64,
    /// Sample that detected it (the excitation stopped there), s.
    pub detected_s: f64,
    /// Sample that isolated it (the allocation flies without the thruster
    /// from there), s.
    pub isolated_s: f64,
    /// Size of the force step, N (noise: the noise statistic).
    pub magnitude: f64,
}

impl DetectedFault {
    /// The report of a fault frame from spacecraft `spacecraft`.
    pub fn of(spacecraft: &str, f: &protocol::FaultFrame) -> Self {
        let kind = match f.kind {
            protocol::FaultKind::ThrusterStuckOn => "thruster_stuck_on",
            protocol::FaultKind::ThrusterStuckOff => "thruster_stuck_off",
            protocol::FaultKind::ThrustNoise => "thrust_noise",
            protocol::FaultKind::Unisolated => "unisolated",
        };
        Self {
            spacecraft: spacecraft.into(),
            kind: kind.into(),
            thruster: (f.thruster != u8::MAX).then_some(f.thruster),
            onset_s: f.onset_t_ns as f64 * 1e-9,
            detected_s: f.detected_t_ns as f64 * 1e-9,
            isolated_s: f.t_ns as f64 * 1e-9,
            magnitude: f.magnitude,
        }
    }
}

/// Faults flown and faults reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct FaultReport {
    /// What the truth flew.
    #[serde(default)]
    pub injected: Vec<InjectedFault>,
    /// What the flight software reported, in the order it did.
    #[serde(default)]
    pub detected: Vec<DetectedFault>,
}

impl FaultReport {
    /// No fault flown and none reported.
    pub fn is_empty(&self) -> bool {
        self.injected.is_empty() && self.detected.is_empty()
    }
}

/// What a run reports (`--json` prints this object).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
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
    /// Cramer-Rao bound of what was executed on each component, um (the
    /// truth footer's; zeros when the footer is missing or predates it).
    pub bound_um: [f64; 3],
    /// Root of the mean of the squared `bound_um`, um.
    pub bound_rms_um: f64,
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
    /// When each beam was over theta_max (omitted: never).
    #[serde(default, skip_serializing_if = "OverLimitTimes::is_empty")]
    pub over_limit_s: OverLimitTimes,
    /// Every beam, named by its link (`A->B`); empty from a log that
    /// predates them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub beams: Vec<BeamReport>,
    /// The beam with the largest tilt (empty: no beams reported).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub worst_beam: String,
    /// Every link's largest relative measure.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub links_relative: Vec<LinkRelative>,
    /// Faults flown and reported (omitted: none).
    #[serde(default, skip_serializing_if = "FaultReport::is_empty")]
    pub faults: FaultReport,
    /// What each link did to its frames and what the simulator's side did
    /// about it (omitted: a perfect link and no restart).
    #[serde(default, skip_serializing_if = "LinkReport::is_quiet")]
    pub link: LinkReport,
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
    /// Every beam's name (`A->B`) and tilt, nrad (empty from a replayed
    /// log, which holds only the primary's frames).
    pub beam_names: Vec<String>,
    /// See `beam_names`: per sample, the beams in that order.
    pub beam_tilt_nrad: Vec<[f64; crate::truth::world::MAX_BEAMS]>,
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
    /// Every beam's tilt over every sample, in the order of
    /// `summary.beams` (the Monte Carlo's pointing report).
    pub tilt_histograms: Vec<crate::tilt_histogram::TiltHistogram>,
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
    /// Fault frames, in the order they came.
    pub faults: Vec<protocol::FaultFrame>,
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
    pub fn received<'f>(&mut self, f: &'f Result<Frame, DecodeError>) -> Option<&'f [f64]> {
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
                Some(&c.thrust_n)
            }
            Ok(Frame::Estimate(e)) => {
                self.frames_received += 1;
                self.min_margin_rad = self.min_margin_rad.min(e.pointing_margin_rad);
                self.health_seen |= e.health;
                self.watch_gate(e.updates_accel, e.outliers_accel);
                if let Some(v) = self.estimates.as_mut() {
                    v.push(*e);
                }
                self.last_estimate = Some(*e);
                None
            }
            Ok(Frame::Fault(fault)) => {
                self.frames_received += 1;
                self.faults.push(*fault);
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
        let e = self.last_estimate.unwrap_or_else(empty_estimate);
        let um = |v: [f64; 3]| v.map(|x| x * UM_PER_M);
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
            gate_rejection_fraction: gate_rejection_fraction(&e),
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
            bound_um: truth.bound_um,
            bound_rms_um: crate::bound::rms3(truth.bound_um),
            accel_model: model(&e.accel),
            dynamics_model: model(&e.dynamics),
            max_tilt_nrad: truth.max_tilt_nrad,
            max_relative_nrad: truth.max_relative_nrad,
            samples_over_limit: truth.samples_over_limit,
            over_limit_s: truth.over_limit_s,
            beams: truth.beams.clone(),
            worst_beam: worst_beam(&truth.beams),
            links_relative: truth.links_relative.clone(),
            faults: self.fault_report(truth),
            link: truth.link.clone(),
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
            min_margin_nrad: self.min_margin_rad * NRAD_PER_RAD,
            mean_excitation_scale: self.mean_excitation_scale(),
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

/// The beam with the largest tilt ("" for none).
pub fn worst_beam(beams: &[BeamReport]) -> String {
    beams
        .iter()
        .max_by(|a, b| a.max_tilt_nrad.total_cmp(&b.max_tilt_nrad))
        .map(|b| b.beam.clone())
        .unwrap_or_default()
}

impl Tally {
    /// The faults injected, and those detected: the primary's from its
    /// fault frames first, then the other spacecraft's from the truth.
    fn fault_report(&self, truth: &TruthFooter) -> FaultReport {
        FaultReport {
            injected: truth.faults.injected.clone(),
            detected: self
                .faults
                .iter()
                .map(|f| DetectedFault::of("primary", f))
                .chain(truth.faults.detected.iter().cloned())
                .collect(),
        }
    }

    /// Mean excitation scale over the commands, 0 for none.
    fn mean_excitation_scale(&self) -> f64 {
        if self.commands > 0 {
            self.scale_sum / self.commands as f64
        } else {
            0.0
        }
    }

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

/// The estimate a run without any reports: zeros, margin NaN.
fn empty_estimate() -> EstimateFrame {
    EstimateFrame {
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
    }
}

/// Fraction of the accelerometer samples the gate rejected, 0 for none.
fn gate_rejection_fraction(e: &EstimateFrame) -> f64 {
    let n = f64::from(e.updates_accel) + f64::from(e.outliers_accel);
    if n > 0.0 {
        f64::from(e.outliers_accel) / n
    } else {
        0.0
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
        (health::ACCEL_REOPENED, "accel_reopened"),
        (health::FUSION_EXCLUDED, "fusion_excluded"),
        (health::FAULT_DETECTED, "fault_detected"),
    ]
    .iter()
    .filter(|(b, _)| bits & b != 0)
    .map(|(_, n)| (*n).to_string())
    .collect()
}
