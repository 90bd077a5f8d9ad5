//! Software-in-the-loop: the truth drives the flight software only through
//! encoded protocol frames, the same bytes a UART would carry.
//!
//! Each control step: sample both spacecraft's sensors, send each its sensor
//! frame, read back its command (and estimate) frames, apply the commands
//! over the step. Every frame of the primary's link is recorded to the
//! telemetry log; the secondary only holds its pointing, so its frames are
//! counted but not logged (they carry no estimate).

use crate::link::Wire;
use crate::output::{check_distinct, AtomicFile, OutputError};
use crate::scenario::Scenario;
use crate::status::RunStatus;
use crate::telemetry::LogWriter;
use crate::truth::{write_truth_csv_header, World};
use protocol::{command_flags, valid, Frame, Mode, Role, SensorFrame, StreamDecoder};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use crate::error::SimError;
pub use crate::link::{FswLink, InProcess};
pub use crate::report::{
    health_names, ModelSummary, RunResult, RunSeries, RunSummary, Tally, TiltPair, TruthFooter,
    GATE_WINDOW_ESTIMATES, MISFIT_FACTOR,
};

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
