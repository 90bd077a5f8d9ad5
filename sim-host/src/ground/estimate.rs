//! `comcal estimate`: the flight software's estimator on a telemetry CSV,
//! through the same encoded frames as in flight, and the host methods
//! (batch least squares, Kalman filter with RTS smoother) beside it.
//!
//! The flight software is [`fsw::Link::estimation_only`]: it takes the
//! configuration frame the run derived from the scenario, then each of the
//! primary's sensor frames followed by the command frame that answered it,
//! encoded as on the wire; the maneuver does not run, the recorded
//! commands say what flew. The host methods take the same rows, paired as
//! `methods::samples_from_log` pairs a log's frames.

use super::read::{Row, Telemetry};
use crate::error::SimError;
use crate::link::Wire;
use crate::methods::{
    batch_ls, ekf_rts, MethodEstimate, MethodModel, MethodSample, OmegaDotSource, SampleSeries,
    BATCH_REJECTION_SIGNIFICANCE,
};
use crate::report::{RunSummary, Tally, TruthFooter};
use crate::scenario::FswFloat;
use crate::truth::World;
use protocol::{Frame, StreamDecoder};
use std::time::Instant;

/// A host method run beside the flight software's estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HostMethod {
    /// Batch least squares, angular acceleration from the commanded torque.
    BatchTorque,
    /// Batch least squares, measured angular acceleration.
    BatchMeasured,
    /// Kalman filter, RTS smoother, chi-square elimination.
    EkfRts,
}

impl HostMethod {
    /// Every method, in the order printed.
    pub const ALL: [HostMethod; 3] = [Self::BatchTorque, Self::BatchMeasured, Self::EkfRts];

    /// Its key in the JSON.
    pub fn key(self) -> &'static str {
        match self {
            Self::BatchTorque => "batch_ls_commanded_torque",
            Self::BatchMeasured => "batch_ls_measured",
            Self::EkfRts => "ekf_rts",
        }
    }

    /// What it is, for a reader.
    pub fn title(self) -> &'static str {
        match self {
            Self::BatchTorque => {
                "batch least squares (angular acceleration from the commanded torque)"
            }
            Self::BatchMeasured => "batch least squares (measured angular acceleration)",
            Self::EkfRts => "Kalman filter + RTS smoother + chi-square elimination",
        }
    }

    fn run(self, samples: &[MethodSample], model: &MethodModel) -> Result<MethodEstimate, String> {
        let batch = |source| batch_ls::BatchOptions {
            source,
            rejection_significance: Some(BATCH_REJECTION_SIGNIFICANCE),
            ..batch_ls::BatchOptions::default()
        };
        let r = match self {
            Self::BatchTorque => {
                batch_ls::estimate(samples, model, &batch(OmegaDotSource::EulerFromTorque))
            }
            Self::BatchMeasured => {
                batch_ls::estimate(samples, model, &batch(OmegaDotSource::Measured))
            }
            Self::EkfRts => ekf_rts::estimate(
                samples,
                model,
                &ekf_rts::EkfOptions {
                    source: OmegaDotSource::EulerFromTorque,
                    ..ekf_rts::EkfOptions::default()
                },
            ),
        };
        r.map_err(|e| e.to_string())
    }
}

/// What `comcal estimate` found.
#[derive(Debug, Clone)]
pub struct GroundEstimate {
    /// The summary as a run's, from the flight software's frames (its
    /// truth figures zero: see [`GroundEstimate::truth_known`]).
    pub summary: RunSummary,
    /// Whether the file carried the true offset (else the error is unknown).
    pub truth_known: bool,
    /// Every estimate frame the flight software sent.
    pub estimates: Vec<protocol::EstimateFrame>,
    /// The primary's measured beam tilts per row: time (s), tilt of its
    /// first and second telescope (nrad, NaN where it has none or the
    /// sample is not valid).
    pub sensor_tilt_nrad: Vec<(f64, [f64; 2])>,
    /// Each host method's estimate, or why it failed.
    pub methods: Vec<(HostMethod, Result<MethodEstimate, String>)>,
    /// Rows of the primary.
    pub primary_rows: usize,
}

/// The flight software's link in estimation-only mode, of the scenario's
/// float type.
enum GroundLink {
    F32(Box<fsw::Link<f32>>),
    F64(Box<fsw::Link<f64>>),
}

impl GroundLink {
    fn new(float: FswFloat) -> Self {
        match float {
            FswFloat::F32 => Self::F32(Box::new(fsw::Link::estimation_only())),
            FswFloat::F64 => Self::F64(Box::new(fsw::Link::estimation_only())),
        }
    }

    fn push(&mut self, bytes: &[u8], out: &mut [u8]) -> usize {
        match self {
            Self::F32(l) => l.push(bytes, out),
            Self::F64(l) => l.push(bytes, out),
        }
    }

    fn counters(&self) -> fsw::LinkCounters {
        match self {
            Self::F32(l) => l.counters(),
            Self::F64(l) => l.counters(),
        }
    }

    fn last_error(&self) -> Option<fsw::OnboardError> {
        match self {
            Self::F32(l) => l.last_error(),
            Self::F64(l) => l.last_error(),
        }
    }
}

/// Run the estimation-only flight software and the host methods on `t`.
pub fn estimate(t: &Telemetry) -> Result<GroundEstimate, SimError> {
    let started = Instant::now();
    let s = &t.scenario;
    let world = World::new(&s.truth, s.seed)?;
    let config = Frame::Config(s.config_frame_for(0, &world)?);
    let mut g = Ground {
        link: GroundLink::new(s.onboard.float),
        configured: false,
        wire: Wire::new(),
        out: vec![0u8; fsw::MAX_REPLY_BYTES],
        dec: StreamDecoder::new(),
        tally: Tally::new(true),
    };
    let primary: Vec<&Row> = t.rows.iter().filter(|r| r.craft == 0).collect();
    let mut sensor_tilt_nrad = Vec::with_capacity(primary.len());
    for r in &primary {
        g.row(r, &config, s.onboard.float)?;
        sensor_tilt_nrad.push((
            r.sensor.t_ns as f64 * 1e-9,
            super::timeseries::measured_tilt_nrad(&r.sensor),
        ));
    }
    let mut tally = g.tally;
    // The last frame opens one more step, which the run flew too.
    let dt_ns = (s.truth.dt_s * protocol::units::NS_PER_S).round() as u64;
    let sim_s = primary
        .last()
        .map_or(0.0, |r| (r.sensor.t_ns + dt_ns) as f64 * 1e-9);
    let truth = TruthFooter {
        truth_um: t.truth_um.unwrap_or_default(),
        ..TruthFooter::default()
    };
    let summary = tally.summary(s, &truth, sim_s, started.elapsed().as_secs_f64());
    let samples = method_samples(s, &primary);
    let model = MethodModel::from_scenario(s);
    let methods = HostMethod::ALL
        .iter()
        .map(|m| (*m, m.run(&samples, &model)))
        .collect();
    Ok(GroundEstimate {
        summary,
        truth_known: t.truth_um.is_some(),
        estimates: tally.estimates.take().unwrap_or_default(),
        sensor_tilt_nrad,
        methods,
        primary_rows: primary.len(),
    })
}

/// The estimation-only flight software as `estimate` drives it.
struct Ground {
    link: GroundLink,
    /// Whether it has its configuration (not before the first row, nor
    /// after a restart until the flight software took its own again).
    configured: bool,
    wire: Wire,
    out: Vec<u8>,
    dec: StreamDecoder,
    tally: Tally,
}

impl Ground {
    /// One row: its sensor frame, then the command that answered it. A
    /// command asking for the configuration (`CONFIG_NEEDED`) says the
    /// flight software had lost it (a restart) and took nothing of the
    /// row: the ground one restarts too, and is configured again before
    /// the first row the flight software took after it.
    fn row(&mut self, r: &Row, config: &Frame, float: FswFloat) -> Result<(), SimError> {
        let lost = r
            .command
            .as_ref()
            .is_some_and(|c| c.flags & protocol::command_flags::CONFIG_NEEDED != 0);
        if lost {
            if self.configured {
                self.link = GroundLink::new(float);
                self.configured = false;
            }
            if let Some(c) = &r.command {
                let _ = self.tally.received(&Ok(Frame::Command(c.clone())));
            }
            return Ok(());
        }
        if !self.configured {
            let bytes = self.wire.encode(config)?;
            self.link.push(bytes, &mut self.out);
            self.tally.frames_sent += 1;
            self.configured = true;
        }
        let bytes = self.wire.encode(&Frame::Sensor(r.sensor))?;
        let n = self.link.push(bytes, &mut self.out);
        self.tally.frames_sent += 1;
        refused(&self.link, n, r)?;
        let Some(c) = &r.command else {
            return Ok(());
        };
        // The recorded command is the run's: counted as the run counted it.
        let _ = self.tally.received(&Ok(Frame::Command(c.clone())));
        let bytes = self.wire.encode(&Frame::Command(c.clone()))?;
        let n = self.link.push(bytes, &mut self.out);
        self.tally.frames_sent += 1;
        let tally = &mut self.tally;
        self.dec.push_each(self.out.get(..n).unwrap_or(&[]), |f| {
            let _ = tally.received(f);
        });
        if self.link.counters().refused > 0 {
            return Err(refusal(&self.link, r));
        }
        Ok(())
    }
}

/// A sensor frame is answered only when refused (estimation-only mode
/// answers commands, not sensor frames).
fn refused(link: &GroundLink, reply_len: usize, r: &Row) -> Result<(), SimError> {
    if reply_len > 0 || link.counters().refused > 0 {
        return Err(refusal(link, r));
    }
    Ok(())
}

fn refusal(link: &GroundLink, r: &Row) -> SimError {
    let why = link
        .last_error()
        .map_or_else(|| "refused".to_string(), |e| e.to_string());
    SimError::Link(
        format!(
            "the flight software refused the frames of line {}: {why}",
            r.line
        )
        .into(),
    )
}

/// The host methods' samples: each sensor frame pairs with the command
/// held over the step it closes, the last one received before it (zero
/// thrust for the first), as `methods::samples_from_log` pairs them.
fn method_samples(s: &crate::scenario::Scenario, rows: &[&Row]) -> Vec<MethodSample> {
    let mut series = SampleSeries::new(s.truth.primary.thrusters.clone());
    for r in rows {
        series.sensor(&r.sensor);
        if let Some(c) = &r.command {
            series.command(&c.thrust_n);
        }
    }
    series.samples
}
