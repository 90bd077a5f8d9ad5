//! The footer's truth figures against what the header and the recorded
//! frames can say of them. The frames carry no truth: the beam tilts, the
//! bound, the clamped commands and the secondary's side cannot be
//! re-derived, only checked where the frames bound them, and are reported
//! as recorded, not verified.
//!
//! What is checked: the faults the footer says were flown are the header
//! scenario's; the primary's restarts are the ones replayed; and the
//! primary's tilt sensor, whose noise sigma the header gives (and the
//! config frame carries, so it is checked too), bounds its true beam tilt
//! from below: a measured tilt `m` means a true tilt of at least `m - 7
//! sigma` (a 2-D Gaussian exceeds 7 sigma once in 4e10 samples), so a
//! footer claiming less, or fewer samples over the limit than the frames
//! prove, is contradicted.

use crate::report::{InjectedFault, TruthFooter};
use crate::scenario::Scenario;
use protocol::units::NRAD_PER_RAD;
use protocol::{valid, SensorFrame};

/// Noise sigmas beyond which a measured tilt is taken as proof.
pub(super) const NOISE_BOUND_SIGMAS: f64 = 7.0;

/// The summary figures that come from the footer alone, as `--json` names
/// them: recorded by the run, not verified by the replay.
pub const RECORDED_NOT_VERIFIED: &[&str] = &[
    "bound_um",
    "bound_rms_um",
    "max_tilt_nrad",
    "max_relative_nrad",
    "samples_over_limit",
    "over_limit_s",
    "beams",
    "worst_beam",
    "links_relative",
    "clamped_commands",
    "secondary_frames_rejected",
    "link",
];

/// What the primary's recorded tilt sensor proves of its true beam tilt.
#[derive(Debug, Clone, Default)]
pub(super) struct PointingWitness {
    /// The noise radius beyond which a measurement is proof, rad.
    noise_bound_rad: f64,
    theta_max_rad: f64,
    /// The true tilt was at least this at some sample, rad, and its seq.
    at_least_rad: f64,
    at_least_seq: Option<u32>,
    /// Samples at which the true tilt was surely over theta_max.
    surely_over: u64,
}

impl PointingWitness {
    pub(super) fn new(s: &Scenario) -> Self {
        Self {
            noise_bound_rad: NOISE_BOUND_SIGMAS * s.truth.noise.tilt_rad,
            theta_max_rad: s.onboard.theta_max_rad,
            ..Self::default()
        }
    }

    /// A sensor frame, each sample once. The frame at t = 0 carries the
    /// pointing before the first step, which the footer does not record.
    pub(super) fn sensor(&mut self, f: &SensorFrame) {
        if f.t_ns == 0 {
            return;
        }
        for (bit, tilt) in [(valid::TILT, f.tilt_rad), (valid::TILT2, f.tilt2_rad)] {
            if f.valid & bit == 0 {
                continue;
            }
            let least = tilt[0].hypot(tilt[1]) - self.noise_bound_rad;
            if least > self.at_least_rad {
                self.at_least_rad = least;
                self.at_least_seq = Some(f.seq);
            }
            if least > self.theta_max_rad {
                self.surely_over += 1;
            }
        }
    }

    /// What in the footer the sensor frames contradict.
    pub(super) fn contradictions(&self, truth: &TruthFooter) -> Vec<String> {
        let mut out = Vec::new();
        let claimed_rad = truth.max_tilt_nrad.primary / NRAD_PER_RAD;
        if let Some(seq) = self
            .at_least_seq
            .filter(|_| claimed_rad < self.at_least_rad)
        {
            out.push(format!(
                "the footer's largest primary beam tilt {:.2} nrad is less than the recorded tilt sensor proves: at least {:.2} nrad at sensor frame seq {seq} (measured, less {NOISE_BOUND_SIGMAS} noise sigmas)",
                truth.max_tilt_nrad.primary,
                self.at_least_rad * NRAD_PER_RAD
            ));
        }
        if truth.samples_over_limit < self.surely_over {
            out.push(format!(
                "the footer's {} samples over the limit are fewer than the recorded tilt sensor proves: at least {} over {:.2} nrad",
                truth.samples_over_limit,
                self.surely_over,
                self.theta_max_rad * NRAD_PER_RAD
            ));
        }
        out
    }
}

/// What in the footer's fault report the header and the replay
/// contradict: the faults flown must be the header scenario's, the
/// primary's restarts the ones replayed.
pub(super) fn fault_contradictions(
    truth: &TruthFooter,
    s: &Scenario,
    restarts_s: &[f64],
) -> Vec<String> {
    let mut out = Vec::new();
    let want: Vec<InjectedFault> = s.truth.faults.iter().map(InjectedFault::of).collect();
    if truth.faults.injected != want {
        out.push(format!(
            "the footer's faults flown ({}) are not the header scenario's ({})",
            names(&truth.faults.injected),
            names(&want)
        ));
    }
    if truth.link.primary.restarts_s != restarts_s {
        out.push(format!(
            "the footer's restarts of the primary at {:?} s are not the replayed ones at {restarts_s:?} s",
            truth.link.primary.restarts_s
        ));
    }
    out
}

fn names(f: &[InjectedFault]) -> String {
    if f.is_empty() {
        return "none".into();
    }
    f.iter()
        .map(|f| format!("{} {} at {} s", f.spacecraft, f.kind, f.start_s))
        .collect::<Vec<_>>()
        .join(", ")
}
