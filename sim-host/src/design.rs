//! `comcal design`: the excitation chosen from its information.
//!
//! The accelerometer model sees `l` through `omega_dot x l`: yaw shows
//! `l_x` on accelerometer Y and `l_y` on X, roll `l_z` on Y and `l_y` on Z,
//! pitch `l_z` on X and `l_x` on Z. Every firing thruster puts its own
//! noise on the accelerometer axis it pushes along, whatever its thrust, so
//! which thrusters make a couple decides which of those channels stay clean
//! (docs/design.md, "The designed maneuver").
//!
//! The search, deterministic and bounded:
//! 1. Phases: a set of body axes excited together by square couples at a
//!    share `e` of what the thruster group they may use can make, with one
//!    accelerometer axis made costly for the allocation (or none). A phase
//!    is probed by a short software-in-the-loop run of the real flight
//!    software (seed fixed): the Cramer-Rao bound of what it executed
//!    (`crate::bound`) gives its information rate per axis, and the true
//!    beam tilt of both spacecraft its pointing cost.
//! 2. Schedules: one phase, or two phases in time sharing (the fraction on
//!    a grid of 1/20), over the maneuver's duration; the predicted bound
//!    adds the phases' information. Phases whose probe tilted a beam beyond
//!    the design limit are not used.
//! 3. The net-force channel: one more probe flies net-force square waves
//!    (along X, then Y) with the attitude-response dynamics model, whose
//!    own sigma (it sits on its thrust-noise bound) gives that channel's
//!    information rate. Every schedule is also ranked with a share of the
//!    time handed to it at the end (the two channels use the same
//!    thrusters, so they share time, not authority).
//! 4. The best schedule is written as a scenario and flown once over the
//!    whole duration; its executed bound and tilt are reported. If that
//!    flight leaves the design limit, the next schedule is flown instead.

use crate::error::SimError;
use crate::scenario::{self, net_force_windows, Scenario, EXCITATION_START_S};
use crate::sil::{self, RunOptions};
use fsw::Allocator;
use nalgebra::Vector3;
use protocol::units::{NRAD_PER_RAD, UN_PER_N};
use protocol::{ExcitationChannel, ExcitationWindow, ThrusterSpec, Waveform};
use rayon::prelude::*;
use serde::Serialize;
use std::f64::consts::PI;

mod both;
mod phase;
pub use phase::Phase;
use phase::{largest_fraction, NOISE_WEIGHT};

/// Why a design failed.
#[derive(Debug)]
pub enum DesignError {
    /// A probe or the verifying flight failed.
    Sim(SimError),
    /// The layout cannot be allocated.
    Layout(fsw::AllocationError),
    /// No schedule kept both beams in the cone.
    NoSchedule {
        /// Schedules flown.
        flown: usize,
        /// Phases probed.
        probes: usize,
        /// Phases within the probe's tilt limit.
        admissible: usize,
    },
}

impl std::fmt::Display for DesignError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Sim(e) => write!(f, "design: {e}"),
            Self::Layout(e) => write!(f, "design: thruster layout: {e}"),
            Self::NoSchedule {
                flown,
                probes,
                admissible,
            } => write!(
                f,
                "design: none of the {flown} best schedules kept both beams in the cone over the whole maneuver ({admissible} of {probes} phases passed their probe)"
            ),
        }
    }
}

impl std::error::Error for DesignError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Sim(e) => Some(e),
            Self::Layout(e) => Some(e),
            Self::NoSchedule { .. } => None,
        }
    }
}

impl From<SimError> for DesignError {
    fn from(e: SimError) -> Self {
        Self::Sim(e)
    }
}

/// What to design for.
#[derive(Debug, Clone)]
pub struct DesignRequest {
    /// Thrust noise per firing thruster, N.
    pub thrust_noise_n: f64,
    /// Maneuver duration, s.
    pub duration_s: f64,
    /// Simulated length of each phase probe, s.
    pub probe_s: f64,
    /// Largest true beam tilt a probe may show, rad (the cone less a margin
    /// for the jitter a longer flight adds).
    pub tilt_limit_rad: f64,
    /// Seed of every probe and of the verifying flight.
    pub seed: u64,
    /// Name of the scenario written.
    pub name: String,
    /// The constellation flown: a triangle's maneuver must keep the
    /// primary's second beam in the cone too.
    pub constellation: crate::truth::Constellation,
    /// The scenario the design starts from, before the fields above are
    /// set in it (`design --set`); none: the paper's.
    pub base: Option<Scenario>,
}

impl DesignRequest {
    /// The defaults: 0.3 uN, 3600 s, 200 s probes, 8 nrad, seed 2026.
    pub fn new(thrust_noise_n: f64) -> Self {
        Self {
            thrust_noise_n,
            duration_s: 3600.0,
            probe_s: 200.0,
            tilt_limit_rad: 8e-9,
            seed: 2026,
            name: "designed".into(),
            constellation: crate::truth::Constellation::Pair,
            base: None,
        }
    }
}

/// Period of the square couples on pitch and yaw (the cone's axes), s:
/// candidates, each a whole number of 0.1 s steps per half period.
const CONE_PERIODS_S: [f64; 2] = [0.4, 0.6];
/// Period of the roll couple in a pair, s: roll turns the beam about
/// itself, so only the thrusters bound it, and a slow square keeps its rate
/// small.
const ROLL_PERIOD_S: f64 = 4.0;
/// Periods of the roll couple in a triangle, s: there roll tilts the second
/// beam by sin 60 deg of itself, so it is bounded by the cone as pitch and
/// yaw are (`a T^2 / 32` of tilt for the square: 4.4 nrad at 0.6 s for the
/// full 1.9e-7 rad/s^2 about X, 99 nrad at 4 s).
const TRIANGLE_ROLL_PERIODS_S: [f64; 2] = [0.4, 0.6];
/// Shares of a group's capability a couple may take; the rest is the
/// attitude loop's.
const SHARES: [f64; 4] = [0.90, 0.95, 0.98, 0.99];
/// Whole periods of ramp at each end of a window.
const RAMP_PERIODS: u16 = 5;
/// Time-sharing fractions are multiples of this.
const FRACTION_STEP: u32 = 20;
/// Least share of its lone amplitude an axis of a set must keep.
const MIN_SHARE_OF_ALONE: f64 = 0.1;
/// Margin the verifying flight keeps below the cone, rad: other seeds
/// jitter differently.
const FLIGHT_MARGIN_RAD: f64 = 1e-9;
/// Schedules flown in full before giving up.
const MAX_VERIFY: usize = 4;

/// A probed phase.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Probe {
    /// The phase.
    pub phase: Phase,
    /// Information per second of excitation on each component of `l`,
    /// 1/(um^2 s).
    pub info_per_s: [f64; 3],
    /// Largest true beam tilt of either spacecraft in the probe, nrad.
    pub max_tilt_nrad: f64,
}

/// The net-force channel's probe.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ForceProbe {
    /// Information per second of net-force excitation on each component
    /// of `d`, 1/(um^2 s), from the attitude-response model's sigma.
    pub info_per_s: [f64; 3],
    /// What that information gives over the whole excitation time, um.
    pub alone_um: [f64; 3],
    /// Largest true beam tilt of either spacecraft in the probe, nrad.
    pub max_tilt_nrad: f64,
}

/// A schedule: one or two phases and the fraction of the time on the first.
#[derive(Debug, Clone, Serialize)]
pub struct Schedule {
    /// The phases, in time order.
    pub phases: Vec<Phase>,
    /// Fraction of the excitation time on each (of what the net-force
    /// channel leaves).
    pub fractions: Vec<f64>,
    /// Fraction of the excitation time handed to the net-force channel at
    /// the end (0: none).
    pub force_fraction: f64,
    /// Predicted bound per axis, um.
    pub predicted_um: [f64; 3],
    /// Its RMS over the axes, um.
    pub predicted_rms_um: f64,
}

/// The result of a design.
#[derive(Debug, Clone, Serialize)]
pub struct Design {
    /// The schedule flown.
    pub schedule: Schedule,
    /// The scenario that flies it.
    #[serde(skip)]
    pub scenario: Scenario,
    /// Bound of the verifying flight, um, and its RMS.
    pub flown_bound_um: [f64; 3],
    /// Its RMS, um.
    pub flown_bound_rms_um: f64,
    /// Largest true beam tilt of the verifying flight (both spacecraft), nrad.
    pub flown_max_tilt_nrad: f64,
    /// Phases probed, and how many passed the tilt limit.
    pub probes: usize,
    /// Probes within the tilt limit.
    pub probes_admissible: usize,
    /// The net-force channel's probe.
    pub force_probe: ForceProbe,
    /// The best schedule that gives the net-force channel a share of the
    /// time, for comparison (the flown one if that is it).
    pub best_shared: Option<Schedule>,
}

/// Length of the net-force probe, s: five periods on each of X and Y.
const FORCE_PROBE_S: f64 = 620.0;
/// Length of the probe of a phase with a net force beside its couples, s:
/// seven force periods, so that the force's square wave is told from the
/// disturbance and its rate, which the bound takes as unknown. Measured
/// (`comcal design --both`, 0.3 uN, on a loaded machine): probed for 420
/// and 620 s, the designs flew bounds of 11.08 and 11.10 um RMS, at 23.9
/// and 29.6 CPU-s.
const BOTH_PROBE_S: f64 = 420.0;
/// Shares of the excitation time the net-force channel is offered.
const FORCE_FRACTIONS: [f64; 5] = [0.05, 0.1, 0.2, 0.3, 0.5];

/// Probe the net-force channel: its windows alone over the probe, the
/// attitude-response model on.
fn probe_force(base: &Scenario) -> Result<ForceProbe, SimError> {
    let mut s = base.clone();
    s.duration_s = FORCE_PROBE_S;
    s.onboard.dyn_omega_dot_source = protocol::DynOmegaDotSource::AttitudeResponse;
    for w in net_force_windows(EXCITATION_START_S, FORCE_PROBE_S) {
        let _ = s.onboard.windows.push(w);
    }
    let r = sil::run(&s, &RunOptions::default())?;
    let sm = &r.summary;
    let t = FORCE_PROBE_S - EXCITATION_START_S;
    let info_per_s = sm.dynamics_model.sigma_um.map(|sg| 1.0 / (sg * sg * t));
    let excitation_s = base.duration_s - EXCITATION_START_S;
    Ok(ForceProbe {
        info_per_s,
        alone_um: info_per_s.map(|i| 1.0 / (i * excitation_s).sqrt()),
        max_tilt_nrad: probe_tilt_nrad(sm),
    })
}

/// The base scenario every design starts from: the paper's spacecraft and
/// offset at this thrust noise, the onboard tuning scaled to the noise as
/// in table 3, no excitation.
pub fn base_scenario(req: &DesignRequest) -> Scenario {
    let mut s = req.base.clone().unwrap_or_else(scenario::paper);
    s.name = req.name.clone();
    s.seed = req.seed;
    s.duration_s = req.duration_s;
    s.truth.primary.thrust_noise_n = req.thrust_noise_n;
    s.truth.secondary.thrust_noise_n = req.thrust_noise_n;
    s.truth.constellation = req.constellation;
    let k = (req.thrust_noise_n / protocol::presets::PAPER_THRUST_NOISE_N).sqrt();
    s.onboard.control_bandwidth_rad_s *= k.max(1.0);
    s.onboard.mpc_margin_rad *= k.max(1.0);
    s.onboard.excitation = [protocol::AXIS_OFF; 3];
    // The shares above already leave the attitude loop its part.
    s.onboard.plan_capability_share = 1.0;
    s.onboard.windows.clear();
    s
}

/// Noise cost of one thruster under `w`.
fn noise_cost(spec: &ThrusterSpec, w: &[f64; 3]) -> f64 {
    let n = spec.dir.iter().map(|v| v * v).sum::<f64>().sqrt();
    spec.dir
        .iter()
        .zip(w.iter())
        .map(|(d, wi)| wi * (d / n) * (d / n))
        .sum()
}

/// Whether every sign corner of the torque box `tau` is made without
/// saturating and, under `w`, by cheap thrusters only.
fn box_is_cheap(
    alloc: &Allocator<f64>,
    layout: &[ThrusterSpec],
    w: &[f64; 3],
    tau: &[f64; 3],
) -> bool {
    (0u32..8).all(|corner| {
        let sign = |b: u32| if corner & (1 << b) == 0 { 1.0 } else { -1.0 };
        let t = Vector3::new(sign(0) * tau[0], sign(1) * tau[1], sign(2) * tau[2]);
        alloc.allocate(&Vector3::zeros(), &t).is_ok_and(|a| {
            a.scale >= 1.0
                && layout
                    .iter()
                    .zip(a.forces_n.iter())
                    .all(|(s, f)| *f <= 0.0 || noise_cost(s, w) < 0.5)
        })
    })
}

/// The largest factor `g` in [0, 1] with the box `g * tau` cheap (bisection).
fn cheap_factor(
    alloc: &Allocator<f64>,
    layout: &[ThrusterSpec],
    w: &[f64; 3],
    tau: &[f64; 3],
) -> f64 {
    // 2^-40 of a 1 N m probe: 1e-12 N m, well below a micro-newton couple.
    largest_fraction(40, |g| box_is_cheap(alloc, layout, w, &tau.map(|v| v * g)))
}

/// How the axes of a set share the cheap thrusters: all scaled together,
/// and each order of priority (the first axis takes all it can alone, the
/// next what is left, and so on). `alone` holds each axis' amplitude alone
/// (zero: not in the set).
fn axis_shares(
    alloc: &Allocator<f64>,
    layout: &[ThrusterSpec],
    w: &[f64; 3],
    alone: &[f64; 3],
) -> Vec<[f64; 3]> {
    let g = cheap_factor(alloc, layout, w, alone);
    let mut v = vec![alone.map(|t| t * g)];
    let axes: Vec<usize> = (0..3).filter(|k| alone[*k] > 0.0).collect();
    if axes.len() < 2 {
        return v;
    }
    let orders: Vec<Vec<usize>> = match axes.as_slice() {
        [a, b] => vec![vec![*a, *b], vec![*b, *a]],
        _ => vec![
            vec![0, 1, 2],
            vec![0, 2, 1],
            vec![1, 0, 2],
            vec![1, 2, 0],
            vec![2, 0, 1],
            vec![2, 1, 0],
        ],
    };
    for order in orders {
        let mut amp = [0.0; 3];
        for k in order {
            // The largest fraction of this axis' lone amplitude that fits
            // beside the axes already placed.
            let lo = largest_fraction(30, |g| {
                let mut trial = amp;
                trial[k] = alone[k] * g;
                box_is_cheap(alloc, layout, w, &trial)
            });
            amp[k] = alone[k] * lo;
        }
        // An axis left with less than a tenth of what it makes alone is
        // not excited in any useful sense: that order adds no candidate.
        let all_on = amp
            .iter()
            .zip(alone.iter())
            .all(|(a, b)| (*b > 0.0) == (*a >= MIN_SHARE_OF_ALONE * *b && *a > 0.0));
        if all_on && !v.contains(&amp) {
            v.push(amp);
        }
    }
    v
}

/// Every candidate phase for this layout, in the constellation `c`.
pub fn candidate_phases(
    layout: &[ThrusterSpec],
    c: crate::truth::Constellation,
) -> Result<Vec<Phase>, DesignError> {
    let roll_periods: &[f64] = if c.is_pair() {
        &[ROLL_PERIOD_S]
    } else {
        &TRIANGLE_ROLL_PERIODS_S
    };
    let mut alloc = Allocator::<f64>::new(layout).map_err(DesignError::Layout)?;
    // Far beyond any layout; the boxes are scaled down to what is cheap.
    const PROBE_NM: f64 = 1.0;
    let mut out = Vec::new();
    let weights = [
        [0.0; 3],
        [NOISE_WEIGHT, 0.0, 0.0],
        [0.0, NOISE_WEIGHT, 0.0],
        [0.0, 0.0, NOISE_WEIGHT],
    ];
    for w in weights {
        alloc.set_noise_weights(&w);
        for axes in 1u32..8 {
            let on = |k: u32| axes & (1 << k) != 0;
            // Each axis alone first, then the set together.
            let mut tau = [0.0; 3];
            for (k, t) in tau.iter_mut().enumerate() {
                if on(k as u32) {
                    let mut probe = [0.0; 3];
                    probe[k] = PROBE_NM;
                    *t = PROBE_NM * cheap_factor(&alloc, layout, &w, &probe);
                }
            }
            if (0..3).any(|k| on(k) && tau[k as usize] <= 0.0) {
                continue;
            }
            let cone = on(1) || on(2);
            let periods: &[f64] = if cone {
                &CONE_PERIODS_S
            } else {
                &CONE_PERIODS_S[..1]
            };
            let rolls = if on(0) {
                roll_periods
            } else {
                &roll_periods[..1]
            };
            for amp in axis_shares(&alloc, layout, &w, &tau) {
                for &share in SHARES.iter() {
                    for &cone_period_s in periods {
                        for &roll_period_s in rolls {
                            out.push(Phase {
                                amplitude_nm: amp.map(|t| t * share),
                                cone_period_s,
                                roll_period_s,
                                noise_weights: w,
                                share,
                                force_n: [0.0; 3],
                            });
                        }
                    }
                }
            }
        }
    }
    Ok(out)
}

/// The both-at-once phases of `rotation` on this layout
/// (`comcal design --both`; see `design/both.rs`).
pub fn both_at_once_phases(
    layout: &[ThrusterSpec],
    rotation: &[Phase],
) -> Result<Vec<Phase>, DesignError> {
    both::phases(layout, rotation).map_err(DesignError::Layout)
}

/// Every phase `comcal design` probes: the rotation phases, and with
/// `both` their both-at-once variants after them (one place, so that the
/// CLI and the Python binding search the same set).
pub fn search_phases(
    layout: &[ThrusterSpec],
    c: crate::truth::Constellation,
    both: bool,
) -> Result<Vec<Phase>, DesignError> {
    let mut phases = candidate_phases(layout, c)?;
    if both {
        let extra = both_at_once_phases(layout, &phases)?;
        phases.extend(extra);
    }
    Ok(phases)
}

/// The windows of `phase` from `start_s` to `stop_s`: square couples, the
/// cone's axes phased so that no sample falls on a switching edge (a half
/// step off it), the roll one on its slow period; the phase's weights on
/// its first window (they add over the windows running).
pub fn phase_windows(phase: &Phase, start_s: f64, stop_s: f64, dt_s: f64) -> Vec<ExcitationWindow> {
    let channels = [
        ExcitationChannel::TorqueX,
        ExcitationChannel::TorqueY,
        ExcitationChannel::TorqueZ,
    ];
    let mut v = Vec::new();
    for (k, (&amp, ch)) in phase.amplitude_nm.iter().zip(channels).enumerate() {
        if amp <= 0.0 {
            continue;
        }
        let period_s = if k == 0 {
            phase.roll_period_s
        } else {
            phase.cone_period_s
        };
        // The slow roll of a pair ramps over one period; a fast one, as
        // the cone's axes do.
        let slow_roll = k == 0 && period_s >= ROLL_PERIOD_S;
        // sign(cos) centred on the start, shifted by half a step when a
        // quarter period is not a whole number of steps plus a half.
        let quarter_steps = period_s / 4.0 / dt_s;
        let shift = if (quarter_steps - quarter_steps.round()).abs() < 1e-9 {
            0.0
        } else {
            PI * dt_s / period_s
        };
        v.push(ExcitationWindow {
            channel: ch,
            waveform: Waveform::Square,
            amplitude: amp,
            period_s,
            phase_rad: PI / 2.0 - shift,
            start_s,
            stop_s,
            ramp_periods: if slow_roll { 1 } else { RAMP_PERIODS },
            noise_weights: if v.is_empty() {
                phase.noise_weights
            } else {
                [0.0; 3]
            },
        });
    }
    let forces = [
        ExcitationChannel::ForceX,
        ExcitationChannel::ForceY,
        ExcitationChannel::ForceZ,
    ];
    for (&amp, channel) in phase.force_n.iter().zip(forces) {
        if amp > 0.0 {
            // As the net-force channel's own windows: no ramp, a step of
            // `d x F_net` being what the tilt must see.
            v.push(ExcitationWindow {
                channel,
                waveform: Waveform::Square,
                amplitude: amp,
                period_s: scenario::NET_FORCE_PERIOD_S,
                phase_rad: 0.0,
                start_s,
                stop_s,
                ramp_periods: 0,
                noise_weights: [0.0; 3],
            });
        }
    }
    v
}

/// Excitation time of a window list's shortest ramped span, s (what the
/// information rate is divided by).
fn effective_s(phase: &Phase, span_s: f64) -> f64 {
    let ramp = f64::from(RAMP_PERIODS) * phase.cone_period_s;
    (span_s - ramp).max(1e-3)
}

/// Probe one phase.
fn probe(base: &Scenario, phase: &Phase, req: &DesignRequest) -> Result<Probe, SimError> {
    let mut s = base.clone();
    let probe_s = if phase.has_force() {
        BOTH_PROBE_S.max(req.probe_s)
    } else {
        req.probe_s
    };
    s.duration_s = probe_s;
    if phase.has_force() {
        s.onboard.dyn_omega_dot_source = protocol::DynOmegaDotSource::AttitudeResponse;
    }
    for w in phase_windows(phase, EXCITATION_START_S, f64::INFINITY, base.truth.dt_s) {
        let _ = s.onboard.windows.push(w);
    }
    let r = sil::run(&s, &RunOptions::default())?;
    let sm = &r.summary;
    let t_eff = effective_s(phase, probe_s - EXCITATION_START_S);
    let info_per_s = sm.bound_um.map(|b| 1.0 / (b * b * t_eff));
    Ok(Probe {
        phase: *phase,
        info_per_s,
        max_tilt_nrad: probe_tilt_nrad(sm),
    })
}

/// A probe's pointing cost: the larger true beam tilt of the two
/// spacecraft, nrad, or infinity when the run failed or left the cone
/// (such a probe is never used).
fn probe_tilt_nrad(sm: &crate::report::RunSummary) -> f64 {
    if sm.status.is_ok() && sm.samples_over_limit == 0 {
        sm.max_tilt_nrad.primary.max(sm.max_tilt_nrad.secondary)
    } else {
        f64::INFINITY
    }
}

/// The predicted bound of `probes` sharing the excitation time in
/// `fractions` of what `force_fraction` leaves them, the rest on the
/// net-force channel, um. The two channels' information adds: their noise
/// is the thrust noise of different windows.
fn predict(
    probes: &[&Probe],
    fractions: &[f64],
    force: (&ForceProbe, f64),
    excitation_s: f64,
) -> [f64; 3] {
    let (fp, g) = force;
    let mut info = fp.info_per_s.map(|r| g * excitation_s * r);
    for (p, f) in probes.iter().zip(fractions.iter()) {
        for (i, r) in info.iter_mut().zip(p.info_per_s.iter()) {
            *i += (1.0 - g) * f * excitation_s * r;
        }
    }
    info.map(|i| 1.0 / i.sqrt())
}

/// The best of every schedule of one or two admissible phases, with and
/// without a share for the net-force channel (if its probe stayed within
/// the tilt limit): the `MAX_VERIFY` best, best first, and the best that
/// gives the net-force channel a share.
///
/// Every schedule is ranked as it is enumerated and only those two are
/// kept: 330 admissible phases make 6.2 million schedules, which held as a
/// list to sort took 1.9 GB. Ties keep the enumeration order, as the
/// stable sort of the whole list did.
fn schedules(probes: &[Probe], force: &ForceProbe, req: &DesignRequest) -> Ranked {
    let limit = req.tilt_limit_rad * NRAD_PER_RAD;
    let ok: Vec<&Probe> = probes.iter().filter(|p| p.max_tilt_nrad <= limit).collect();
    let excitation_s = req.duration_s - EXCITATION_START_S;
    let shares: Vec<f64> = if force.max_tilt_nrad <= limit {
        std::iter::once(0.0).chain(FORCE_FRACTIONS).collect()
    } else {
        vec![0.0]
    };
    let mut ranked = Ranked::default();
    let mut push = |ps: &[&Probe], fr: &[f64]| {
        for g in &shares {
            let pred = predict(ps, fr, (force, *g), excitation_s);
            let rms = crate::bound::rms3(pred);
            if rms.is_finite() {
                ranked.offer(rms, *g > 0.0, || Schedule {
                    phases: ps.iter().map(|p| p.phase).collect(),
                    fractions: fr.to_vec(),
                    force_fraction: *g,
                    predicted_um: pred,
                    predicted_rms_um: rms,
                });
            }
        }
    };
    for (i, a) in ok.iter().enumerate() {
        push(&[a], &[1.0]);
        for b in ok.iter().skip(i + 1) {
            for k in 1..FRACTION_STEP {
                let f = f64::from(k) / f64::from(FRACTION_STEP);
                push(&[a, b], &[f, 1.0 - f]);
            }
        }
    }
    ranked
}

/// The schedules [`schedules`] keeps of all it ranks.
#[derive(Debug, Default)]
struct Ranked {
    /// The `MAX_VERIFY` best, best first.
    best: Vec<Schedule>,
    /// The best with a share for the net-force channel.
    best_shared: Option<Schedule>,
}

impl Ranked {
    /// Rank a schedule of RMS bound `rms_um` (um), built by `make` only
    /// when it is kept. Offered in enumeration order, so a schedule tying
    /// one kept goes after it.
    fn offer(&mut self, rms_um: f64, shared: bool, make: impl FnOnce() -> Schedule) {
        let beats = |kept: &Schedule| rms_um.total_cmp(&kept.predicted_rms_um).is_lt();
        let into_best = self.best.len() < MAX_VERIFY || self.best.last().is_some_and(beats);
        let into_shared = shared && self.best_shared.as_ref().is_none_or(beats);
        if !(into_best || into_shared) {
            return;
        }
        let sched = make();
        if into_shared {
            self.best_shared = Some(sched.clone());
        }
        if into_best {
            let at = self
                .best
                .partition_point(|kept| !rms_um.total_cmp(&kept.predicted_rms_um).is_lt());
            self.best.insert(at, sched);
            self.best.truncate(MAX_VERIFY);
        }
    }
}

/// The scenario flying `sched`.
pub fn schedule_scenario(base: &Scenario, sched: &Schedule, description: String) -> Scenario {
    let mut s = base.clone();
    s.description = description;
    let excitation_s = s.duration_s - EXCITATION_START_S;
    let g = sched.force_fraction;
    let rotation_end = if g > 0.0 {
        (EXCITATION_START_S + (1.0 - g) * excitation_s).round()
    } else {
        f64::INFINITY
    };
    let rotation_s = (1.0 - g) * excitation_s;
    let mut t = EXCITATION_START_S;
    let n = sched.phases.len();
    for (i, (p, f)) in sched.phases.iter().zip(sched.fractions.iter()).enumerate() {
        let stop = if i + 1 == n {
            rotation_end
        } else {
            (t + f * rotation_s).round()
        };
        for w in phase_windows(p, t, stop, s.truth.dt_s) {
            let _ = s.onboard.windows.push(w);
        }
        t = stop;
    }
    if g > 0.0 || sched.phases.iter().any(Phase::has_force) {
        s.onboard.dyn_omega_dot_source = protocol::DynOmegaDotSource::AttitudeResponse;
    }
    if g > 0.0 {
        for w in net_force_windows(rotation_end, s.duration_s) {
            let _ = s.onboard.windows.push(w);
        }
    }
    s
}

/// Design the maneuver: probe every phase of `phases` (the caller's
/// [`candidate_phases`] of the base scenario's layout, so that it knows how
/// many before the work starts; in parallel, `tick` after each), rank the
/// schedules, fly the best in full.
pub fn design(
    req: &DesignRequest,
    phases: &[Phase],
    tick: &(dyn Fn() + Sync),
) -> Result<Design, DesignError> {
    let base = base_scenario(req);
    let probes: Result<Vec<Probe>, SimError> = phases
        .par_iter()
        .map(|p| {
            let r = probe(&base, p, req);
            tick();
            r
        })
        .collect();
    let probes = probes?;
    let force_probe = probe_force(&base)?;
    let limit = req.tilt_limit_rad * NRAD_PER_RAD;
    let admissible = probes.iter().filter(|p| p.max_tilt_nrad <= limit).count();
    let Ranked { best, best_shared } = schedules(&probes, &force_probe, req);
    for sched in best {
        let description = format!(
            "Designed by `comcal design` for {:.1} uN thrust noise, {:.0} s{}: predicted bound {:.1} um RMS",
            req.thrust_noise_n * UN_PER_N,
            req.duration_s,
            if req.constellation.is_pair() {
                ""
            } else {
                ", in the triangle (every beam of the three spacecraft in the cone)"
            },
            sched.predicted_rms_um
        );
        let s = schedule_scenario(&base, &sched, description);
        let r = sil::run(&s, &RunOptions::default())?;
        let sm = &r.summary;
        let tilt = sm.max_tilt_nrad.primary.max(sm.max_tilt_nrad.secondary);
        let cone = s.onboard.theta_max_rad - FLIGHT_MARGIN_RAD;
        if sm.status.is_ok() && sm.samples_over_limit == 0 && tilt <= cone * NRAD_PER_RAD {
            return Ok(Design {
                schedule: sched,
                scenario: s,
                flown_bound_um: sm.bound_um,
                flown_bound_rms_um: sm.bound_rms_um,
                flown_max_tilt_nrad: tilt,
                probes: probes.len(),
                probes_admissible: admissible,
                force_probe,
                best_shared,
            });
        }
    }
    Err(DesignError::NoSchedule {
        flown: MAX_VERIFY,
        probes: probes.len(),
        admissible,
    })
}

#[cfg(test)]
mod tests {
    use super::both::{BOTH_SHARE, FORCE_SHARE};
    use super::*;

    fn layout() -> Vec<ThrusterSpec> {
        protocol::paper_thruster_layout().to_vec()
    }

    fn find(phases: &[Phase], axes: [bool; 3], w: [f64; 3], share: f64) -> Vec<[f64; 3]> {
        phases
            .iter()
            .filter(|p| {
                p.noise_weights == w
                    && p.share == share
                    && p.amplitude_nm
                        .iter()
                        .zip(axes)
                        .all(|(a, on)| (*a > 0.0) == on)
            })
            .map(|p| p.amplitude_nm)
            .collect()
    }

    /// Keeping the best schedules as they are ranked picks what sorting
    /// the whole list picked: the four best in order and the best shared,
    /// ties (duplicate probes, so many) in enumeration order.
    #[test]
    fn ranking_as_enumerated_keeps_what_the_full_sort_kept() {
        let req = DesignRequest::new(3e-7);
        let force = ForceProbe {
            info_per_s: [2e-7, 3e-7, 1e-7],
            alone_um: [0.0; 3],
            max_tilt_nrad: 1.0,
        };
        let probes: Vec<Probe> = (0..24u32)
            .map(|i| {
                let r = f64::from((i * 7919) % 11 + 1);
                Probe {
                    phase: Phase {
                        amplitude_nm: [f64::from(i), 0.0, 0.0],
                        cone_period_s: 0.4,
                        roll_period_s: 4.0,
                        noise_weights: [0.0; 3],
                        share: 0.9,
                        force_n: [0.0; 3],
                    },
                    info_per_s: [1e-6 * r, 1e-6 * (12.0 - r), 1e-6 * (r % 3.0 + 1.0)],
                    max_tilt_nrad: if i % 5 == 4 { 9.0 } else { 1.0 },
                }
            })
            .collect();
        // The former way: every schedule listed, then sorted stably.
        let ok: Vec<&Probe> = probes.iter().filter(|p| p.max_tilt_nrad <= 8.0).collect();
        let excitation_s = req.duration_s - EXCITATION_START_S;
        let mut all = Vec::new();
        let mut push = |ps: &[&Probe], fr: &[f64]| {
            for g in std::iter::once(0.0).chain(FORCE_FRACTIONS) {
                let pred = predict(ps, fr, (&force, g), excitation_s);
                let ids: Vec<f64> = ps.iter().map(|p| p.phase.amplitude_nm[0]).collect();
                all.push((crate::bound::rms3(pred), g, ids, fr.to_vec(), pred));
            }
        };
        for (i, a) in ok.iter().enumerate() {
            push(&[a], &[1.0]);
            for b in ok.iter().skip(i + 1) {
                for k in 1..FRACTION_STEP {
                    let f = f64::from(k) / f64::from(FRACTION_STEP);
                    push(&[a, b], &[f, 1.0 - f]);
                }
            }
        }
        all.sort_by(|x, y| x.0.total_cmp(&y.0));
        let key = |s: &Schedule| {
            let ids: Vec<f64> = s.phases.iter().map(|p| p.amplitude_nm[0]).collect();
            (
                s.predicted_rms_um,
                s.force_fraction,
                ids,
                s.fractions.clone(),
                s.predicted_um,
            )
        };
        let ranked = schedules(&probes, &force, &req);
        let got: Vec<_> = ranked.best.iter().map(key).collect();
        assert_eq!(got, all.get(..MAX_VERIFY).unwrap_or_default().to_vec());
        // Ties there are, so the order among them is tested.
        assert!(all.windows(2).any(|w| w[0].0 == w[1].0 && w[0].2 != w[1].2));
        let shared = all.iter().find(|s| s.1 > 0.0).cloned();
        assert_eq!(ranked.best_shared.as_ref().map(key), shared);
    }

    #[test]
    fn group_capacities_are_the_couples_of_the_layout() -> Result<(), DesignError> {
        // Benchmark layout: 100 uN thrusters on 1 m arms. A yaw couple by
        // the X-pushing pair alone (Y costly) is 2 x 100 uN x 1 m; by both
        // the X and the Y pairs (no weights) twice that; a roll couple by
        // the Z-pushing pair (Y costly) 2 x 100 uN x 1 m.
        let phases = candidate_phases(&layout(), crate::truth::Constellation::Pair)?;
        // The allocator zeroes commands below MIN_COMMAND_N, so a couple may
        // pass as cheap while a few nanonewtons of it go unmade (6 thrusters
        // on arms under 1.5 m).
        let slack_nm = 9.0 * fsw::MIN_COMMAND_N;
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-7 * b + slack_nm;
        let yaw_x = find(&phases, [false, false, true], [0.0, NOISE_WEIGHT, 0.0], 0.9);
        assert!(
            !yaw_x.is_empty() && yaw_x.iter().all(|a| close(a[2], 0.9 * 2e-4)),
            "{yaw_x:?}"
        );
        let yaw_xy = find(&phases, [false, false, true], [0.0; 3], 0.9);
        assert!(
            !yaw_xy.is_empty() && yaw_xy.iter().all(|a| close(a[2], 0.9 * 4e-4)),
            "{yaw_xy:?}"
        );
        let roll_z = find(&phases, [true, false, false], [0.0, NOISE_WEIGHT, 0.0], 0.9);
        assert!(
            !roll_z.is_empty() && roll_z.iter().all(|a| close(a[0], 0.9 * 2e-4)),
            "{roll_z:?}"
        );
        // Yaw on X and roll on Z use disjoint thrusters: together, each
        // keeps its whole couple.
        let both = find(&phases, [true, false, true], [0.0, NOISE_WEIGHT, 0.0], 0.9);
        assert!(
            both.iter()
                .any(|a| close(a[0], 0.9 * 2e-4) && close(a[2], 0.9 * 2e-4)),
            "{both:?}"
        );
        Ok(())
    }

    #[test]
    fn both_at_once_forces_fit_beside_the_couples() -> Result<(), DesignError> {
        // Benchmark layout: along X only the two thrusters pushing +X (or
        // -X) make a net force, 2 x 100 uN. A yaw couple by the Y group
        // (X costly) leaves them free: the force is FORCE_SHARE of 200 uN.
        let rotation = candidate_phases(&layout(), crate::truth::Constellation::Pair)?;
        let both = both_at_once_phases(&layout(), &rotation)?;
        assert!(!both.is_empty());
        let a = Allocator::<f64>::new(&layout()).map_err(DesignError::Layout)?;
        for p in &both {
            let axes: Vec<usize> = (0..3).filter(|k| p.force_n[*k] > 0.0).collect();
            assert_eq!(axes.len(), 1, "{p:?}");
            assert!(p.has_force() && p.amplitude_nm[0] <= 0.0 && p.share == BOTH_SHARE);
            // Every corner of couples and force made whole, checked on the
            // wrench the thrusts produce.
            for corner in 0u32..16 {
                let sign = |b: u32| if corner & (1 << b) == 0 { 1.0 } else { -1.0 };
                let t = Vector3::new(
                    0.0,
                    sign(1) * p.amplitude_nm[1],
                    sign(2) * p.amplitude_nm[2],
                );
                let f = Vector3::from(p.force_n) * sign(3);
                let al = a.allocate(&f, &t).map_err(DesignError::Layout)?;
                assert!(!al.saturated, "{p:?} corner {corner}");
                assert!((al.force_n - f).norm() <= 1e-10 && (al.torque_nm - t).norm() <= 1e-10);
            }
        }
        let yaw_y_force_x = both
            .iter()
            .find(|p| p.amplitude_nm[1] <= 0.0 && p.noise_weights[0] > 0.0 && p.force_n[0] > 0.0);
        let f = yaw_y_force_x.map(|p| p.force_n[0]).unwrap_or(0.0);
        // To the simplex's tolerance, as the couples' capacities above.
        assert!((f - FORCE_SHARE * 2e-4).abs() <= 1e-7 * 2e-4, "{f}");
        Ok(())
    }

    #[test]
    fn a_phase_with_a_force_is_written_with_its_force_window() -> Result<(), DesignError> {
        let req = DesignRequest::new(3e-7);
        let base = base_scenario(&req);
        let rotation = candidate_phases(&base.truth.primary.thrusters, base.truth.constellation)?;
        let both = both_at_once_phases(&base.truth.primary.thrusters, &rotation)?;
        let phase = both.iter().find(|p| p.force_n[2] > 0.0).copied();
        assert!(phase.is_some());
        let Some(phase) = phase else { return Ok(()) };
        let sched = Schedule {
            phases: vec![phase],
            fractions: vec![1.0],
            force_fraction: 0.0,
            predicted_um: [10.0; 3],
            predicted_rms_um: 10.0,
        };
        let s = schedule_scenario(&base, &sched, "test".into());
        assert!(s.validate().is_ok());
        assert_eq!(
            s.onboard.dyn_omega_dot_source,
            protocol::DynOmegaDotSource::AttitudeResponse
        );
        let force: Vec<&ExcitationWindow> = s
            .onboard
            .windows
            .iter()
            .filter(|w| w.channel.index() >= 3)
            .collect();
        assert_eq!(force.len(), 1);
        assert_eq!(force[0].channel, ExcitationChannel::ForceZ);
        assert_eq!(force[0].amplitude, phase.force_n[2]);
        assert_eq!(force[0].period_s, scenario::NET_FORCE_PERIOD_S);
        assert_eq!(force[0].start_s, EXCITATION_START_S);
        Ok(())
    }

    #[test]
    fn a_schedule_sharing_time_with_the_net_force_is_written_as_such() -> Result<(), DesignError> {
        let req = DesignRequest::new(3e-7);
        let base = base_scenario(&req);
        let phases = candidate_phases(&base.truth.primary.thrusters, base.truth.constellation)?;
        let phase = phases.first().copied();
        assert!(phase.is_some());
        let Some(phase) = phase else { return Ok(()) };
        let sched = Schedule {
            phases: vec![phase],
            fractions: vec![1.0],
            force_fraction: 0.2,
            predicted_um: [10.0; 3],
            predicted_rms_um: 10.0,
        };
        let s = schedule_scenario(&base, &sched, "test".into());
        assert!(s.validate().is_ok());
        assert_eq!(
            s.onboard.dyn_omega_dot_source,
            protocol::DynOmegaDotSource::AttitudeResponse
        );
        // 80% of the 3580 s of excitation on the rotation, then the force.
        let split = (EXCITATION_START_S + 0.8 * (base.duration_s - EXCITATION_START_S)).round();
        let (rotation, force): (Vec<&ExcitationWindow>, Vec<&ExcitationWindow>) = s
            .onboard
            .windows
            .iter()
            .partition(|w| w.channel.index() < 3);
        assert!(!rotation.is_empty());
        assert!(rotation
            .iter()
            .all(|w| w.start_s >= EXCITATION_START_S && w.stop_s <= split));
        assert_eq!(force.len(), 2);
        assert_eq!(force[0].channel, ExcitationChannel::ForceX);
        assert_eq!(force[1].channel, ExcitationChannel::ForceY);
        assert_eq!(force[0].start_s, split);
        assert_eq!(force[0].stop_s, force[1].start_s);
        assert_eq!(force[1].stop_s, base.duration_s);
        // No share: the scenario is the rotation alone, as before.
        let alone = schedule_scenario(
            &base,
            &Schedule {
                force_fraction: 0.0,
                ..sched
            },
            "t".into(),
        );
        assert!(alone.onboard.windows.iter().all(|w| w.channel.index() < 3));
        assert_eq!(
            alone.onboard.dyn_omega_dot_source,
            protocol::DynOmegaDotSource::AngularAccelOutput
        );
        Ok(())
    }

    #[test]
    fn no_sample_falls_on_a_switching_edge() {
        // The square's sign flips where (2 pi s / T + phase) / (2 pi) is a
        // multiple of 1/2; the midpoint samples must keep clear of it, or
        // rounding would pick the sign.
        let dt = 0.1;
        let rolls = TRIANGLE_ROLL_PERIODS_S.into_iter().chain([ROLL_PERIOD_S]);
        let pairs = CONE_PERIODS_S
            .into_iter()
            .flat_map(|c| rolls.clone().map(move |r| (c, r)));
        for (cone_period_s, roll_period_s) in pairs {
            let p = Phase {
                amplitude_nm: [1e-4, 1e-4, 1e-4],
                cone_period_s,
                roll_period_s,
                noise_weights: [0.0; 3],
                share: 0.9,
                force_n: [0.0; 3],
            };
            for w in phase_windows(&p, EXCITATION_START_S, f64::INFINITY, dt) {
                let steps = (w.period_s / dt).round() as u32;
                for k in 0..steps {
                    let s = (f64::from(k) + 0.5) * dt;
                    let x = s / w.period_s + w.phase_rad / (2.0 * PI);
                    let to_edge = ((2.0 * x).fract() - 0.5).abs();
                    // Half a step from the edge, in units of half periods.
                    assert!(
                        0.5 - to_edge >= 0.9 * dt / w.period_s,
                        "period {} sample {k}: {}",
                        w.period_s,
                        0.5 - to_edge
                    );
                }
            }
        }
    }
}
