//! The flight-software boundary: frames in, frames out.
//!
//! [`Onboard`] is the whole onboard loop behind one call per frame: a
//! configuration frame builds the maneuver and the estimator; each sensor
//! frame runs the estimator on the step that just ended (with the command
//! that was applied over it), then the maneuver for the next step, and
//! answers with a command frame and, when due, an estimate frame. [`Link`]
//! puts the wire codec around it, so the simulator (in process) and the
//! firmware (over a UART) run byte for byte the same code.
//!
//! [`Onboard::estimation_only`] (and [`Link::estimation_only`]) is the same
//! loop on the ground, on recorded telemetry: the maneuver does not run,
//! and each sensor frame is followed by the command frame that answered it
//! in flight, which is what the estimator then takes as flown over the
//! step after it. On a recording of this flight software the estimates are
//! bit for bit the ones it sent in flight (but for their pointing margin,
//! which only the maneuver predicts: `+inf`, "none", as with the MPC off).

use crate::config::{estimator_config, fit_plan_to_thrusters, maneuver_config, UnflyableConfig};
use crate::estimation::{self, EstimateSummary, Estimator, EstimatorError, EstimatorInput};
use crate::maneuver::{
    missed_steps_between, Maneuver, ManeuverError, ManeuverInput, ManeuverOutput, MAX_THRUSTERS,
};
use crate::math::lit;
use nalgebra::RealField;
use protocol::{
    command_flags, health, valid, CommandFrame, ConfigError, ConfigFrame, EstimateFrame,
    FaultFrame, Frame, FrameKind, Mode, ModelEstimate, Role, SensorFrame, StreamDecoder,
};

mod recorded;
mod reply;
use reply::{command_frame, fault_frame};

/// Why a frame could not be acted on. The onboard state is unchanged by a
/// frame that returns an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum OnboardError {
    /// A sensor frame arrived before any configuration.
    NotConfigured,
    /// A frame kind the flight software does not take (command, estimate).
    UnexpectedFrame(FrameKind),
    /// The configuration frame has a value out of range (field and range named).
    Config(ConfigError),
    /// The configuration is in range but cannot be flown (what named).
    BadConfig(&'static str),
    /// The maneuver rejected its configuration or input.
    Maneuver(ManeuverError),
    /// The estimator rejected its configuration.
    Estimator(EstimatorError),
    /// Sensor time did not increase.
    TimeNotIncreasing,
    /// A sensor frame numbered at or below the last one taken: a duplicate
    /// or a frame overtaken on the link. It is not acted on and not
    /// answered (its number was answered already, or is past).
    StaleSequence,
    /// In estimation-only mode, a command frame that does not answer the
    /// sensor frame just taken (none taken since the last command, or
    /// another sequence number).
    CommandOutOfStep,
}

impl core::fmt::Display for OnboardError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotConfigured => f.write_str("sensor frame before configuration"),
            Self::UnexpectedFrame(k) => write!(f, "unexpected frame kind {k:?}"),
            Self::Config(e) => write!(f, "configuration {e}"),
            Self::BadConfig(what) => write!(f, "configuration cannot be flown: {what}"),
            Self::Maneuver(e) => write!(f, "maneuver: {e}"),
            Self::Estimator(e) => write!(f, "estimator: {e}"),
            Self::TimeNotIncreasing => f.write_str("sensor time not increasing"),
            Self::StaleSequence => f.write_str("sensor frame duplicated or out of order"),
            Self::CommandOutOfStep => {
                f.write_str("command frame answers no sensor frame just taken (estimation-only)")
            }
        }
    }
}

impl core::error::Error for OnboardError {}

impl From<UnflyableConfig> for OnboardError {
    fn from(e: UnflyableConfig) -> Self {
        Self::BadConfig(e.0)
    }
}

/// What a frame produced.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Replies {
    /// Command for the next step.
    pub command: Option<CommandFrame>,
    /// Estimate, when one is due.
    pub estimate: Option<EstimateFrame>,
    /// A thruster fault this frame's step detected (once per run).
    pub fault: Option<FaultFrame>,
}

/// What was applied over the step that the next sensor frame closes.
#[derive(Debug, Clone, Copy)]
struct Applied {
    torque_nm: [f64; 3],
    force_n: [f64; 3],
    n_firing: u8,
    thrust_n: [f64; protocol::MAX_THRUSTERS],
}

impl Applied {
    /// No thrust at all.
    const NOTHING: Applied = Applied {
        torque_nm: [0.0; 3],
        force_n: [0.0; 3],
        n_firing: 0,
        thrust_n: [0.0; protocol::MAX_THRUSTERS],
    };

    /// A command as flown. Which axes its thrusts land on is found only
    /// for the one that flew, when the estimator takes it ([`firing_axes`]).
    fn of(
        thrust_n: [f64; MAX_THRUSTERS],
        torque_nm: [f64; 3],
        force_n: [f64; 3],
        n_firing: u8,
    ) -> Self {
        Self {
            torque_nm,
            force_n,
            n_firing,
            thrust_n,
        }
    }
}

#[derive(Debug, Clone)]
struct Active<T: RealField + Copy> {
    role: Role,
    maneuver: Maneuver<T>,
    estimator: Option<Estimator<T>>,
    estimate_every: u16,
    since_estimate: u16,
    dt_s: f64,
    /// What the last command flies over its step, what it planned for the
    /// step after, and what the command before planned for its step (see
    /// [`protocol::Flown`]).
    applied: Option<Applied>,
    applied_next: Option<Applied>,
    applied_alt: Option<Applied>,
    last: ManeuverOutput,
    last_t_ns: Option<u64>,
    last_seq: Option<u32>,
    sticky_health: u16,
    min_margin_rad: f64,
    plan_scale: f64,
    dir_squares: heapless::Vec<[T; 3], MAX_THRUSTERS>,
    /// Estimation-only: a sensor frame was taken and its command has not
    /// come yet.
    command_due: bool,
}

/// The onboard loop.
#[derive(Debug, Clone, Default)]
pub struct Onboard<T: RealField + Copy> {
    active: Option<Active<T>>,
    /// The maneuver does not run; recorded command frames say what flew
    /// (module doc).
    estimation_only: bool,
}

/// Say in the command whether an estimate frame, a fault frame, or both
/// follow it: a link reads them from here.
fn mark_estimate_follows(mut r: Replies) -> Replies {
    if let Some(c) = r.command.as_mut() {
        if r.estimate.is_some() {
            c.flags |= command_flags::ESTIMATE_FOLLOWS;
        }
        if r.fault.is_some() {
            c.flags |= command_flags::FAULT_FOLLOWS;
        }
    }
    r
}

fn wire_estimate(m: &estimation::ModelEstimate) -> ModelEstimate {
    ModelEstimate {
        d_m: m.d_m,
        sigma_m: m.sigma_m,
    }
}

impl<T: RealField + Copy> Onboard<T> {
    /// Not configured: every sensor frame is answered by an idle command.
    pub const fn new() -> Self {
        Self {
            active: None,
            estimation_only: false,
        }
    }

    /// The estimator alone, on recorded telemetry: configuration, then
    /// each sensor frame followed by the command frame that answered it
    /// (module doc). Sensor frames get no reply; a command frame is
    /// answered by the estimate frame when one is due.
    pub const fn estimation_only() -> Self {
        Self {
            active: None,
            estimation_only: true,
        }
    }

    /// The current estimate, if this is a configured primary.
    pub fn summary(&self) -> Option<EstimateSummary> {
        self.active
            .as_ref()
            .and_then(|a| a.estimator.as_ref())
            .map(Estimator::estimate)
    }

    /// Act on one decoded frame.
    pub fn handle(&mut self, frame: &Frame) -> Result<Replies, OnboardError> {
        match frame {
            Frame::Config(c) => self.configure(c).map(|()| Replies::default()),
            Frame::Sensor(s) if self.estimation_only => self.sense_recorded(s),
            Frame::Command(c) if self.estimation_only => self.take_command(c),
            Frame::Sensor(s) => self.sense(s).map(mark_estimate_follows),
            other => Err(OnboardError::UnexpectedFrame(other.kind())),
        }
    }

    // Out of line: inlined, its temporaries sat in the frame that every
    // sensor frame runs through too (measured on the Cortex-M4F with
    // `.ci/fsw-cost`: the control steps' stack high-water 72 KB inlined,
    // 41 KB out of line).
    #[inline(never)]
    fn configure(&mut self, c: &ConfigFrame) -> Result<(), OnboardError> {
        c.validate().map_err(OnboardError::Config)?;
        if c.tuning.float != crate::config::float_type::<T>() {
            return Err(OnboardError::BadConfig(
                "tuning.float: the frame asks for a float type this flight software was not built for",
            ));
        }
        let mut mcfg = maneuver_config(c);
        let plan_scale = fit_plan_to_thrusters(&mut mcfg, c.tuning.plan_capability_share)?;
        // The configuration in force is dropped, and the new one built where
        // it stays: beside the old one it needed room for both on the stack
        // (21 KB in f32), which is the firmware's RAM. What the checks above
        // refuse leaves the old one running; a build that fails below leaves
        // none (every sensor frame is then answered idle, asking for a
        // configuration).
        self.active = None;
        let prepared = Maneuver::prepare(&mcfg).map_err(OnboardError::Maneuver)?;
        let a = self.active.insert(Active {
            role: c.role,
            maneuver: Maneuver::from_prepared(&mcfg, prepared),
            estimator: None,
            estimate_every: c.tuning.estimate_every_steps,
            since_estimate: 0,
            dt_s: c.dt_ns as f64 * 1e-9,
            applied: None,
            applied_next: None,
            applied_alt: None,
            last: ManeuverOutput {
                thrust_n: [0.0; MAX_THRUSTERS],
                n_thrusters: 0,
                torque_cmd_nm: [0.0; 3],
                force_cmd_n: [0.0; 3],
                n_firing: 0,
                excitation_scale: 0.0,
                axis_scale: [0.0; 3],
                predicted_margin_rad: c.tuning.theta_max_rad,
                saturated: false,
                excitation_stopped: false,
                new_fault: None,
                fault_hold: false,
                next: None,
                fallback_thrust_n: None,
            },
            last_t_ns: None,
            last_seq: None,
            sticky_health: 0,
            min_margin_rad: f64::INFINITY,
            plan_scale,
            dir_squares: dir_squares(c),
            command_due: false,
        });
        if c.role == Role::Primary {
            if let Err(e) = Estimator::new_in(&mut a.estimator, &estimator_config(c)) {
                self.active = None;
                return Err(OnboardError::Estimator(e));
            }
        }
        Ok(())
    }

    // Out of line too: the link answers from two entry points (`push` and
    // `push_byte`), and with `configure` out of line the compiler inlined
    // this into both (measured: 20 KB more flash in f32).
    #[inline(never)]
    fn sense(&mut self, s: &SensorFrame) -> Result<Replies, OnboardError> {
        let a = self.active.as_mut().ok_or(OnboardError::NotConfigured)?;
        // Sequence first: a duplicate or an overtaken frame also fails the
        // time check, but it is the link's doing, not the clock's.
        if a.last_seq.is_some_and(|q| s.seq <= q) {
            return Err(OnboardError::StaleSequence);
        }
        if a.last_t_ns.is_some_and(|t| s.t_ns <= t) {
            return Err(OnboardError::TimeNotIncreasing);
        }
        let t_s = s.t_ns as f64 * 1e-9;
        let missed = a
            .last_t_ns
            .map(|t| missed_steps_between::<T>(t, s.t_ns, a.dt_s));
        let flew = flew_over_step(a, &s.flown, missed);
        a.last_t_ns = Some(s.t_ns);
        a.last_seq = Some(s.seq);
        let mut flags = 0u8;

        // Out of range (finite is not enough: see the check): neither the
        // estimator nor the maneuver sees it, and the last command holds,
        // as for a sensor the maneuver refuses.
        if protocol::validate::sensor_frame_in_range(s) {
            Self::run_estimator(a, s, t_s, flew);
            Self::run_maneuver(a, s, t_s, &mut flags);
        } else {
            flags |= command_flags::INPUT_REJECTED;
            a.sticky_health |= health::INPUT_REJECTED;
        }
        // A detection is reported once: the held output must not repeat it.
        let fault = a.last.new_fault.take().map(|d| fault_frame(s, &d));
        let out = a.last;
        if fault.is_some() {
            a.sticky_health |= health::FAULT_DETECTED;
        }
        if out.fault_hold {
            flags |= command_flags::FAULT_HOLD;
        }
        a.applied_alt = if missed == Some(0) {
            a.applied_next
        } else {
            None
        };
        a.applied = Some(Applied::of(
            out.thrust_n,
            out.torque_cmd_nm,
            out.force_cmd_n,
            out.n_firing,
        ));
        a.applied_next = out
            .next
            .map(|n| Applied::of(n.thrust_n, n.torque_cmd_nm, n.force_cmd_n, n.n_firing));
        a.min_margin_rad = a.min_margin_rad.min(out.predicted_margin_rad);
        if out.saturated {
            flags |= command_flags::SATURATED;
        }
        // What the plan keeps overall: its fit to the thrusters times the MPC's cut.
        let excitation_scale = out.excitation_scale * a.plan_scale;
        if excitation_scale < 1.0 {
            flags |= command_flags::EXCITATION_SCALED;
        }
        if out.excitation_stopped {
            a.sticky_health |= health::EXCITATION_STOPPED;
        }
        let command = command_frame(s, a.role, &out, excitation_scale, flags);
        let estimate = Self::due_estimate(a, s.seq, s.t_ns, excitation_scale);
        Ok(Replies {
            command: Some(command),
            estimate,
            fault,
        })
    }

    /// The accelerometer sample closes the step over which `applied` acted,
    /// so the estimator runs before the maneuver replaces it; an estimator
    /// error only costs this sample and is reported in the next estimate.
    /// `flew` is what the thrusters flew over that step.
    fn run_estimator(a: &mut Active<T>, s: &SensorFrame, t_s: f64, flew: Option<Applied>) {
        if let (Some(est), Some(applied)) = (a.estimator.as_mut(), flew) {
            let input = EstimatorInput {
                t_s,
                gyro_rad_s: s.gyro_rad_s,
                ang_accel_rad_s2: s.ang_accel_rad_s2,
                accel_m_s2: s.accel_m_s2,
                torque_cmd_nm: applied.torque_nm,
                force_cmd_n: applied.force_n,
                n_firing: applied.n_firing,
                firing_axes: firing_axes(&applied.thrust_n, &a.dir_squares),
                thrust_n: applied.thrust_n,
                tilt_rad: s.tilt_rad,
                tilt_valid: s.valid & valid::TILT != 0,
                roll_rad: roll_from_tilts(est.config().beam2_azimuth_rad, s),
                valid: s.valid & (valid::GYRO | valid::ACCEL) == (valid::GYRO | valid::ACCEL),
            };
            if est.step(&input).is_err() {
                a.sticky_health |= health::STEP_ERROR;
            }
        }
    }

    /// Non-finite sensors: keep the last command rather than drop the
    /// thrusters, and say so.
    fn run_maneuver(a: &mut Active<T>, s: &SensorFrame, t_s: f64, flags: &mut u8) {
        let input = ManeuverInput {
            t_s,
            t_ns: i64::try_from(s.t_ns).unwrap_or(i64::MAX),
            gyro_rad_s: s.gyro_rad_s,
            gyro_valid: s.valid & valid::GYRO != 0,
            tilt_rad: s.tilt_rad,
            star_q_bn: s.star_q_bn,
            valid: s.valid & valid::TILT != 0,
            star_valid: s.valid & valid::STAR != 0,
            tilt2_rad: s.tilt2_rad,
            tilt2_valid: s.valid & valid::TILT2 != 0,
            accel_m_s2: s.accel_m_s2,
            accel_valid: s.valid & valid::ACCEL != 0,
            flown: s.flown,
        };
        match a.maneuver.step(&input) {
            Ok(out) => a.last = out,
            Err(_) => {
                *flags |= command_flags::INPUT_REJECTED;
                a.sticky_health |= health::INPUT_REJECTED;
            }
        }
    }

    /// An estimate every `estimate_every` frames (a primary only). The
    /// sticky health bits and the minimum pointing margin cover every frame
    /// since the last estimate, so they are read and reset here.
    fn due_estimate(
        a: &mut Active<T>,
        seq: u32,
        t_ns: u64,
        excitation_scale: f64,
    ) -> Option<EstimateFrame> {
        let est = a.estimator.as_ref()?;
        a.since_estimate = a.since_estimate.saturating_add(1);
        if !(a.estimate_every > 0 && a.since_estimate >= a.estimate_every) {
            return None;
        }
        a.since_estimate = 0;
        let e = est.estimate();
        let h = wire_health(a.sticky_health, &e);
        a.sticky_health = 0;
        let (accel, dynamics) = if est.config().per_sample_inversion {
            (e.accel_inversion, e.dynamics_inversion)
        } else {
            (e.accel, e.dynamics)
        };
        let estimate = EstimateFrame {
            seq,
            t_ns,
            accel: wire_estimate(&accel),
            dynamics: wire_estimate(&dynamics),
            fused: wire_estimate(&e.fused),
            test_ratio_accel: accel.last_test_ratio,
            test_ratio_dyn: dynamics.last_test_ratio,
            updates_accel: accel.accepted,
            outliers_accel: accel.rejected_gate.saturating_add(accel.rejected_outlier),
            outliers_dyn: dynamics
                .rejected_gate
                .saturating_add(dynamics.rejected_outlier),
            pointing_margin_rad: a.min_margin_rad,
            excitation_scale,
            health: h,
        };
        a.min_margin_rad = f64::INFINITY;
        Some(estimate)
    }
}

/// What the thrusters flew over the step a sensor frame closes, from what
/// it says flew (`flown`) and the control steps no sensor frame closed
/// since the last one (`missed`; none before the first frame): after a
/// lost frame the thrusters fly the last command's plan for the step after
/// it, then nothing.
fn flew_over_step<T: RealField + Copy>(
    a: &Active<T>,
    flown: &[protocol::Flown; protocol::FLOWN_HISTORY],
    missed: Option<u32>,
) -> Option<Applied> {
    use protocol::Flown;
    let nothing = Applied::NOTHING;
    a.applied?;
    let [closing, ..] = *flown;
    Some(match (missed, closing) {
        (None | Some(0), Flown::Command) => a.applied?,
        (None | Some(0), Flown::Next) => a.applied_alt.unwrap_or(nothing),
        (Some(1), Flown::Next | Flown::Command) => a.applied_next.unwrap_or(nothing),
        // A brake or a hold: the estimator was not told its wrench, and
        // the few samples it closes are left out.
        (_, Flown::Brake | Flown::Hold) => return None,
        _ => nothing,
    })
}

/// The squares of the layout's thruster directions' components, the
/// products [`firing_axes`] sums, found once here rather than at every
/// step, in f64 and then in `T` (the f64 build's values as they were).
/// Pushed one by one: `collect` into a `heapless::Vec` panics on
/// overflow, and the two have the same capacity, so nothing is ever left
/// out.
fn dir_squares<T: RealField + Copy>(c: &ConfigFrame) -> heapless::Vec<[T; 3], MAX_THRUSTERS> {
    let mut dirs = heapless::Vec::new();
    for t in &c.thrusters {
        if dirs.push(t.dir.map(|x| lit(x * x))).is_err() {
            break;
        }
    }
    dirs
}

/// Each firing thruster's noise lands on the axes it points along: the
/// estimator weighs each accelerometer axis by the noise it actually got.
/// `f > 0` is read from the bits (positive and not NaN: above +0, at most
/// +inf), which on the f32 firmware saves a software-double comparison
/// per thruster. Summed in `T`: in f64 the sums as before; in f32 a
/// count of a few unit-sized squares, to 1e-7 of the noise variance it
/// weights.
fn firing_axes<T: RealField + Copy>(thrust_n: &[f64], dir_squares: &[[T; 3]]) -> [T; 3] {
    let mut firing_axes = [T::zero(); 3];
    for (f, squares) in thrust_n.iter().zip(dir_squares.iter()) {
        if (1..=f64::INFINITY.to_bits()).contains(&f.to_bits()) {
            for (acc, c2) in firing_axes.iter_mut().zip(squares.iter()) {
                *acc += *c2;
            }
        }
    }
    firing_axes
}

/// Roll from the two tilts for the attitude-response model, as the guard
/// reads it ([`crate::maneuver::control::roll_from_tilts_rad`]): only with
/// a second telescope and both tilts valid.
fn roll_from_tilts(beam2_azimuth_rad: Option<f64>, s: &SensorFrame) -> Option<f64> {
    let both = valid::TILT | valid::TILT2;
    let a = beam2_azimuth_rad.filter(|_| s.valid & both == both)?;
    Some(crate::maneuver::control::roll_from_tilts_rad(
        s.tilt_rad[0],
        s.tilt2_rad[0],
        libm::cos(a),
        libm::sin(a),
    ))
}

/// The wire's health word: the bits held since the last estimate plus
/// what the estimator's own health says about this one.
fn wire_health(sticky: u16, e: &EstimateSummary) -> u16 {
    let mut h = sticky;
    if e.accel.accepted > 0 {
        h |= health::ACCEL_ACTIVE;
    }
    if e.health & estimation::health::DYN_WEAK_INFORMATION != 0 {
        h |= health::DYN_UNINFORMATIVE;
    }
    if e.health & estimation::health::FILTER_ERROR != 0 {
        h |= health::STEP_ERROR;
    }
    if e.accel.reopened > 0 {
        h |= health::ACCEL_REOPENED;
    }
    if e.health & estimation::health::FUSION_EXCLUDED != 0 {
        h |= health::FUSION_EXCLUDED;
    }
    h
}

/// Encoded replies of one frame: at most a command, an estimate and a
/// fault report (never
/// a configuration frame, the largest kind, so the reply buffer is sized
/// for these two, not twice [`protocol::MAX_ENCODED`]: 3.5 KiB less RAM on the
/// target).
pub const MAX_REPLY_BYTES: usize = protocol::codec::COMMAND_MAX_ENCODED
    + protocol::codec::ESTIMATE_MAX_ENCODED
    + protocol::codec::FAULT_MAX_ENCODED;

/// What the link did with the bytes it was given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkCounters {
    /// Frames decoded and accepted.
    pub frames_in: u32,
    /// Frames that failed to decode (COBS, CRC, version, kind, ...).
    pub decode_errors: u32,
    /// Frames that decoded but were refused ([`OnboardError`]).
    pub refused: u32,
    /// Frames sent.
    pub frames_out: u32,
}

/// The onboard loop behind the wire codec: bytes in, bytes out.
#[derive(Debug, Default)]
pub struct Link<T: RealField + Copy> {
    decoder: StreamDecoder,
    responder: Responder<T>,
}

/// What answers the decoded frames: apart from the decoder, so that the
/// decoder can hand each frame over by reference while the responder
/// answers it ([`StreamDecoder::push_each`]).
#[derive(Debug, Default)]
struct Responder<T: RealField + Copy> {
    onboard: Onboard<T>,
    counters: LinkCounters,
    last_error: Option<OnboardError>,
}

impl<T: RealField + Copy> Link<T> {
    /// A link to an unconfigured onboard loop.
    pub const fn new() -> Self {
        Self::around(Onboard::new())
    }

    /// A link to an unconfigured estimation-only loop
    /// ([`Onboard::estimation_only`]).
    pub const fn estimation_only() -> Self {
        Self::around(Onboard::estimation_only())
    }

    const fn around(onboard: Onboard<T>) -> Self {
        Self {
            decoder: StreamDecoder::new(),
            responder: Responder {
                onboard,
                counters: LinkCounters {
                    frames_in: 0,
                    decode_errors: 0,
                    refused: 0,
                    frames_out: 0,
                },
                last_error: None,
            },
        }
    }

    /// Counters since start.
    pub fn counters(&self) -> LinkCounters {
        self.responder.counters
    }

    /// The last refusal, if any.
    pub fn last_error(&self) -> Option<OnboardError> {
        self.responder.last_error
    }

    /// The onboard loop.
    pub fn onboard(&self) -> &Onboard<T> {
        &self.responder.onboard
    }

    /// Feed one received byte; when it completes a frame, the replies are
    /// encoded into `out` and their length returned. A refused sensor frame
    /// is answered with an idle, zero-thrust command flagged
    /// `INPUT_REJECTED` (and `CONFIG_NEEDED` when there is no
    /// configuration), so the other side always hears why; a duplicated or
    /// overtaken one ([`OnboardError::StaleSequence`]) is counted and not
    /// answered, since its number was answered already.
    pub fn push_byte(&mut self, byte: u8, out: &mut [u8]) -> usize {
        match self.decoder.push_byte(byte) {
            Some(decoded) => self.responder.answer(&decoded, out),
            None => 0,
        }
    }

    /// Feed a run of bytes; replies of every frame completed are written to
    /// `out` one after another. Returns the bytes written.
    // Out of line: inlined into the firmware's main loop, its 4.8 KB frame
    // sat there for the whole run.
    #[inline(never)]
    pub fn push(&mut self, bytes: &[u8], out: &mut [u8]) -> usize {
        let mut n = 0;
        let responder = &mut self.responder;
        self.decoder.push_each(bytes, |decoded| {
            let dst = out.get_mut(n..).unwrap_or(&mut []);
            n += responder.answer(decoded, dst);
        });
        n
    }
}

impl<T: RealField + Copy> Responder<T> {
    // By reference: a `Frame` is as large as its largest kind (a config
    // frame, about 2 KiB), and every move of one copied all of it, sensor
    // frames included.
    fn answer(&mut self, decoded: &Result<Frame, protocol::DecodeError>, out: &mut [u8]) -> usize {
        let frame = match decoded {
            Ok(f) => f,
            Err(_) => {
                self.counters.decode_errors = self.counters.decode_errors.saturating_add(1);
                return 0;
            }
        };
        let replies = match self.onboard.handle(frame) {
            Ok(r) => {
                self.counters.frames_in = self.counters.frames_in.saturating_add(1);
                r
            }
            Err(e) => {
                self.counters.refused = self.counters.refused.saturating_add(1);
                self.last_error = Some(e);
                let needs_config = if e == OnboardError::NotConfigured {
                    command_flags::CONFIG_NEEDED
                } else {
                    0
                };
                match frame {
                    Frame::Sensor(_) if e == OnboardError::StaleSequence => Replies::default(),
                    Frame::Sensor(s) => Replies {
                        command: Some(CommandFrame {
                            seq: s.seq,
                            t_ns: s.t_ns,
                            mode: Mode::Idle,
                            thrust_n: heapless::Vec::new(),
                            next_thrust_n: heapless::Vec::new(),
                            brake_thrust_n: heapless::Vec::new(),
                            hold_thrust_n: heapless::Vec::new(),
                            excitation_scale: 0.0,
                            flags: command_flags::INPUT_REJECTED | needs_config,
                        }),
                        estimate: None,
                        fault: None,
                    },
                    _ => Replies::default(),
                }
            }
        };
        // One body at a time, encoded from where it is: a reply built into a
        // `Frame` put a config-frame-sized temporary on the stack.
        let mut n = 0;
        if let Some(c) = &replies.command {
            n += self.encode_reply(c, out.get_mut(n..));
        }
        if let Some(e) = &replies.estimate {
            n += self.encode_reply(e, out.get_mut(n..));
        }
        if let Some(f) = &replies.fault {
            n += self.encode_reply(f, out.get_mut(n..));
        }
        n
    }

    /// Encode one reply into `out`; its length (0 when it does not fit).
    fn encode_reply<B: protocol::Body>(&mut self, body: &B, out: Option<&mut [u8]>) -> usize {
        match out.map(|dst| protocol::encode_body(body, dst)) {
            Some(Ok(k)) => {
                self.counters.frames_out = self.counters.frames_out.saturating_add(1);
                k
            }
            _ => 0,
        }
    }
}
