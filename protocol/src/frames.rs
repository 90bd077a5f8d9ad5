//! Every frame that crosses between flight software and simulator.
//!
//! Units are SI and carried in field names. Vectors are in the body frame of
//! the spacecraft that sends or receives the frame (+X along the laser line
//! of sight, +Z normal to the constellation plane) unless the name says `_n`
//! (inertial). Quaternions are scalar-last `[q1 q2 q3 q4]`, body to inertial.
//! Time is `u64` nanoseconds since scenario start.
//!
//! Floats on the wire are `f64` so that the wire never limits accuracy; the
//! flight software converts to its own float type (`f32` or `f64`) inside.

use crate::config::{OnboardTuning, MAX_WINDOWS};
use heapless::Vec;
use serde::{Deserialize, Serialize};

/// Most thrusters a layout may have.
pub const MAX_THRUSTERS: usize = 16;

/// Sensor validity bits in [`SensorFrame::valid`].
pub mod valid {
    /// Gyro sample is valid.
    pub const GYRO: u8 = 1 << 0;
    /// Angular-acceleration output is valid.
    pub const ANG_ACCEL: u8 = 1 << 1;
    /// Accelerometer sample is valid.
    pub const ACCEL: u8 = 1 << 2;
    /// Beam-tilt sensor sample is valid.
    pub const TILT: u8 = 1 << 3;
    /// Star-tracker attitude is valid.
    pub const STAR: u8 = 1 << 4;
    /// Every sensor a spacecraft with one telescope has.
    pub const ALL: u8 = GYRO | ANG_ACCEL | ACCEL | TILT | STAR;
    /// The second telescope's tilt sensor sample is valid (set only on a
    /// spacecraft with two telescopes, which has it beside [`ALL`]).
    pub const TILT2: u8 = 1 << 5;
}

/// One control step of sensor data, simulator to flight software.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct SensorFrame {
    /// Sequence number, incremented by one per frame sent.
    pub seq: u32,
    /// Sample time, ns since scenario start.
    pub t_ns: u64,
    /// Body rate relative to inertial, body axes, rad/s (instantaneous).
    pub gyro_rad_s: [f64; 3],
    /// Angular-acceleration output, body axes, rad/s^2 (mean over the last step).
    pub ang_accel_rad_s2: [f64; 3],
    /// Accelerometer: test mass relative to its housing, body axes, m/s^2
    /// (mean over the last step).
    pub accel_m_s2: [f64; 3],
    /// Beam tilt from the line of sight about body Y and Z, rad.
    pub tilt_rad: [f64; 2],
    /// The second telescope's beam tilt from its line of sight, about its
    /// own y and z axes (z the body Z, the constellation-plane normal; x
    /// the telescope's line of sight; y = z x x), rad: a body rotation
    /// `theta` gives `[theta . y, theta . z]`, as `tilt_rad` does for the
    /// first. Zero, with [`valid::TILT2`] clear, on a spacecraft with one
    /// telescope.
    pub tilt2_rad: [f64; 2],
    /// Star-tracker attitude, body to inertial, scalar last.
    pub star_q_bn: [f64; 4],
    /// Validity bits, see [`valid`].
    pub valid: u8,
    /// What the thrusters flew over the step this frame closes (`[0]`)
    /// and the [`FLOWN_HISTORY`]` - 1` steps before it, so that a flight
    /// software that missed frames knows what flew over their steps too.
    pub flown: [Flown; FLOWN_HISTORY],
}

/// Steps a sensor frame says the thrusters flew ([`SensorFrame::flown`]).
pub const FLOWN_HISTORY: usize = 4;

/// What the thrusters flew over a control step. A command answers the
/// sensor frame of its step and flies over that step; when none has come
/// by then (lost on the link), the thruster electronics fly the fallback
/// of the last command they took, by the steps since it (its age): at age
/// 1 its `next_thrust_n`, at ages 2 to [`BRAKE_STEPS`] + 1 its
/// `brake_thrust_n`, up to age [`FALLBACK_STEPS`] its `hold_thrust_n`,
/// and after that nothing (zero
/// thrust) until a command comes. A held command is the "last safe one"
/// only for the step it was computed for (with an excitation that
/// alternates every step, holding the last command flew the same half of
/// the couple twice and took the beam to 120 nrad).
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Flown {
    /// The command that answered the step's own sensor frame.
    #[default]
    Command,
    /// The `next_thrust_n` of the command of the step before.
    Next,
    /// No thrust.
    Nothing,
    /// The `brake_thrust_n` of the command 2 to [`BRAKE_STEPS`] + 1 steps
    /// before.
    Brake,
    /// The `hold_thrust_n` of the last command taken, [`BRAKE_STEPS`] + 2
    /// to [`FALLBACK_STEPS`] steps before.
    Hold,
}

/// Steps a command's brake flies ([`Flown::Brake`]): two, because the
/// excitation builds its rate over two steps of one sign at up to the
/// authority of a pure couple (2e-4 N m on every axis of the paper's
/// layout), and taking it out in one step asked for twice that (the
/// brake cut short, the beam at 10.7 nrad on `fault-link-noise`).
pub const BRAKE_STEPS: u32 = 2;

/// The last step after a command that its fallback covers, should every
/// command after it be lost ([`Flown`]): 5 s at 10 Hz.
pub const FALLBACK_STEPS: u32 = 50;

/// What the flight software is doing.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Not configured yet: no thrust.
    Idle,
    /// Holding the pointing, no excitation.
    Hold,
    /// Calibrating: excitation on, estimators running.
    Calibrate,
    /// Excitation stopped because no admissible command existed.
    ExcitationStopped,
}

/// Command flag bits in [`CommandFrame::flags`].
pub mod command_flags {
    /// The allocator saturated and scaled the wanted wrench.
    pub const SATURATED: u8 = 1 << 0;
    /// The MPC scaled the excitation below its plan.
    pub const EXCITATION_SCALED: u8 = 1 << 1;
    /// The sensor frame was rejected (non-finite or invalid); the command
    /// is the last good one.
    pub const INPUT_REJECTED: u8 = 1 << 2;
    /// An estimate frame follows this command in the same reply: a link
    /// reads it from here, and keeps no copy of the estimate schedule.
    pub const ESTIMATE_FOLLOWS: u8 = 1 << 3;
    /// A thruster fault was detected (a [`super::FaultFrame`] said which and
    /// when): the excitation is off for good and the allocation flies
    /// without the failed thruster.
    pub const FAULT_HOLD: u8 = 1 << 4;
    /// A fault frame follows this command (after the estimate, if one
    /// follows too) in the same reply.
    pub const FAULT_FOLLOWS: u8 = 1 << 5;
    /// The flight software has no configuration (it was never given one,
    /// or it restarted and lost it): it commands no thrust and asks for
    /// its configuration again.
    pub const CONFIG_NEEDED: u8 = 1 << 6;
}

/// Per-thruster force commands for the next step, flight software to simulator.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct CommandFrame {
    /// Sequence number of the sensor frame this command answers.
    pub seq: u32,
    /// Time at which the command starts to apply, ns.
    pub t_ns: u64,
    /// Mode of the flight software.
    pub mode: Mode,
    /// Force per thruster, N, each in [0, max]; zero means off.
    pub thrust_n: Vec<f64, MAX_THRUSTERS>,
    /// What to fly over the step after, should its command not come
    /// ([`Flown::Next`]): the plan's next excitation and the feedback on
    /// the predicted state, N, each in [0, max]; empty: nothing.
    pub next_thrust_n: Vec<f64, MAX_THRUSTERS>,
    /// What to fly two and three steps after ([`BRAKE_STEPS`]), should
    /// the commands of the steps after this one not come
    /// ([`Flown::Brake`]): the excitation off and the body's predicted
    /// rate from the line of sight taken out over those steps, the
    /// disturbance and the gyroscopic torque fed forward, N.
    /// Single precision: 6e-12 N of rounding at the 1e-4 N a thruster
    /// gives, against its 3e-7 N of noise, for half the bytes.
    pub brake_thrust_n: Vec<f32, MAX_THRUSTERS>,
    /// What to fly from four to [`FALLBACK_STEPS`] steps after, should
    /// every command after this one be lost ([`Flown::Hold`]): the body
    /// held at rest, the disturbance and the gyroscopic torque fed
    /// forward, N, single precision.
    pub hold_thrust_n: Vec<f32, MAX_THRUSTERS>,
    /// Excitation scale applied by the MPC, 0..=1.
    pub excitation_scale: f64,
    /// Bits of [`command_flags`].
    pub flags: u8,
}

/// One model's COM estimate.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct ModelEstimate {
    /// COM offset d, body axes, m (nominal COM to true COM).
    pub d_m: [f64; 3],
    /// 1-sigma of each component, m.
    pub sigma_m: [f64; 3],
}

/// Estimator health bits in [`EstimateFrame::health`].
pub mod health {
    /// The accelerometer model has accepted at least one update.
    pub const ACCEL_ACTIVE: u16 = 1 << 0;
    /// The dynamics model has negligible information (net force about zero).
    pub const DYN_UNINFORMATIVE: u16 = 1 << 1;
    /// An estimator step failed since the last estimate frame.
    pub const STEP_ERROR: u16 = 1 << 2;
    /// A covariance failed its symmetry or positive-definite check.
    pub const COVARIANCE_FAULT: u16 = 1 << 3;
    /// The excitation was stopped by the MPC.
    pub const EXCITATION_STOPPED: u16 = 1 << 4;
    /// The input sensor frame was rejected.
    pub const INPUT_REJECTED: u16 = 1 << 5;
    /// The accelerometer model's drift states were re-opened at least once
    /// after a lock-out (its gate rejected sample after sample).
    pub const ACCEL_REOPENED: u16 = 1 << 6;
    /// The fused estimate leaves a model out: its innovations no longer
    /// fit its own covariance.
    pub const FUSION_EXCLUDED: u16 = 1 << 7;
    /// A thruster fault was detected since the last estimate frame.
    pub const FAULT_DETECTED: u16 = 1 << 8;
}

/// What the thruster monitor concluded ([`FaultFrame::kind`]).
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// One thruster delivers far more than it was commanded.
    ThrusterStuckOn,
    /// One commanded thruster delivers nothing.
    ThrusterStuckOff,
    /// The thrust noise is far above its configured level.
    ThrustNoise,
    /// A force step no single thruster explains.
    Unisolated,
}

/// A detected fault, flight software to simulator: sent once, in the reply
/// to the sensor frame that isolated it.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct FaultFrame {
    /// Sequence number of the sensor frame that isolated the fault.
    pub seq: u32,
    /// Its sample time, ns.
    pub t_ns: u64,
    /// Sample time of the first sensor frame that showed the fault, ns.
    pub onset_t_ns: u64,
    /// Sample time of the frame that detected it, ns: the excitation
    /// stopped there (the frame's own `t_ns` is when the fault was
    /// isolated, at or after this).
    pub detected_t_ns: u64,
    /// What it is.
    pub kind: FaultKind,
    /// Layout index of the failed thruster; `u8::MAX` when none was
    /// isolated.
    pub thruster: u8,
    /// Size of the unexplained force step, N (for a noise fault: the
    /// ratio of the observed to the configured noise variance).
    pub magnitude: f64,
}

/// Current COM estimate, flight software to simulator.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct EstimateFrame {
    /// Sequence number of the sensor frame this estimate includes.
    pub seq: u32,
    /// Time of the last included sample, ns.
    pub t_ns: u64,
    /// Accelerometer-model estimate.
    pub accel: ModelEstimate,
    /// Dynamics-model estimate.
    pub dynamics: ModelEstimate,
    /// Fused estimate (eqs. 53-54).
    pub fused: ModelEstimate,
    /// Last innovation test ratio of the accelerometer model (NIS / gate).
    pub test_ratio_accel: f64,
    /// Last innovation test ratio of the dynamics model (NIS / gate).
    pub test_ratio_dyn: f64,
    /// Updates accepted by the accelerometer model.
    pub updates_accel: u32,
    /// Accelerometer-model measurements rejected as outliers.
    pub outliers_accel: u32,
    /// Dynamics-model measurements rejected as outliers.
    pub outliers_dyn: u32,
    /// Predicted pointing margin over the MPC horizon, rad (theta_max minus
    /// the largest predicted tilt; negative means a predicted violation).
    pub pointing_margin_rad: f64,
    /// Excitation scale applied, 0..=1.
    pub excitation_scale: f64,
    /// Bits of [`health`].
    pub health: u16,
}

/// One thruster: where it sits, which way it pushes, how hard it can.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ThrusterSpec {
    /// Position from the nominal COM, body axes, m.
    pub r_m: [f64; 3],
    /// Unit direction of the force on the spacecraft, body axes.
    pub dir: [f64; 3],
    /// Maximum force, N.
    pub max_n: f64,
}

/// Role of the spacecraft this flight software runs on.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Calibrating spacecraft: excitation and estimation.
    Primary,
    /// Holds its pointing only.
    Secondary,
}

/// Everything the onboard side must know, so one scenario configures both
/// sides: the vehicle as the flight software knows it, its ephemeris, its
/// sensors' noise, and the whole onboard tuning.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct ConfigFrame {
    /// Role of this spacecraft.
    pub role: Role,
    /// Control step, ns.
    pub dt_ns: u64,
    /// Inertia about the nominal COM, body axes, kg m^2, row major.
    pub inertia_kg_m2: [[f64; 3]; 3],
    /// Mass, kg.
    pub mass_kg: f64,
    /// Thruster layout.
    pub thrusters: Vec<ThrusterSpec, MAX_THRUSTERS>,
    /// Constellation-plane normal, inertial axes (unit).
    pub plane_normal_inertial: [f64; 3],
    /// Rotation rate of the line of sight about the plane normal, rad/s.
    pub orbit_rate_rad_s: f64,
    /// The second telescope's line of sight, body-fixed in the
    /// constellation plane: its angle from body +X about body +Z, rad
    /// (about 60 degrees in a triangle); `None` for a spacecraft with one
    /// telescope.
    pub beam2_azimuth_rad: Option<f64>,
    /// Modelled constant disturbance torque (gravity gradient from the
    /// ephemeris), body axes, N m: fed forward so the attitude loop does not
    /// wait for its integral action to learn it.
    pub disturbance_ff_nm: [f64; 3],
    /// Accelerometer noise, 1-sigma per sample, m/s^2.
    pub sigma_accel_m_s2: f64,
    /// Angular-acceleration output noise, 1-sigma per sample, rad/s^2.
    pub sigma_ang_accel_rad_s2: f64,
    /// Gyro noise, 1-sigma per sample, rad/s.
    pub sigma_gyro_rad_s: f64,
    /// Beam-tilt sensor noise, 1-sigma per sample, rad.
    pub sigma_tilt_rad: f64,
    /// Star-tracker noise, 1-sigma per axis per sample, rad.
    pub sigma_star_rad: f64,
    /// Thrust noise per firing thruster, 1-sigma per sample, N.
    pub thrust_noise_n: f64,
    /// Everything else the flight software uses.
    pub tuning: OnboardTuning,
}

/// Any frame, tagged by kind on the wire.
// No allocator on the flight side, so the large config variant cannot be boxed.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Frame {
    /// Sensor data, simulator to flight software.
    Sensor(SensorFrame),
    /// Thruster commands, flight software to simulator.
    Command(CommandFrame),
    /// COM estimate, flight software to simulator.
    Estimate(EstimateFrame),
    /// Configuration, simulator to flight software.
    Config(ConfigFrame),
    /// A detected fault, flight software to simulator.
    Fault(FaultFrame),
}

/// Frame kind tag, the second byte of every frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum FrameKind {
    /// [`SensorFrame`].
    Sensor = 1,
    /// [`CommandFrame`].
    Command = 2,
    /// [`EstimateFrame`].
    Estimate = 3,
    /// [`ConfigFrame`].
    Config = 4,
    /// [`FaultFrame`].
    Fault = 5,
}

impl FrameKind {
    /// The kind for a tag byte, if known.
    pub fn from_tag(tag: u8) -> Option<Self> {
        match tag {
            1 => Some(Self::Sensor),
            2 => Some(Self::Command),
            3 => Some(Self::Estimate),
            4 => Some(Self::Config),
            5 => Some(Self::Fault),
            _ => None,
        }
    }
}

impl Frame {
    /// This frame's kind tag.
    pub fn kind(&self) -> FrameKind {
        match self {
            Frame::Sensor(_) => FrameKind::Sensor,
            Frame::Command(_) => FrameKind::Command,
            Frame::Estimate(_) => FrameKind::Estimate,
            Frame::Config(_) => FrameKind::Config,
            Frame::Fault(_) => FrameKind::Fault,
        }
    }
}

// Worst-case postcard sizes. postcard writes f64 as 8 bytes, u8 and bool as
// 1, u16 as a varint of at most 3, u32 at most 5, u64 at most 10, enum
// variant tags as varints (1 byte below 128), sequence lengths as varints.
const F64: usize = 8;
const F32: usize = 4;
const U8: usize = 1;
const U16: usize = 3;
const U32: usize = 5;
const U64: usize = 10;
const TAG: usize = 1;
const LEN16: usize = 1;

/// Largest postcard payload of a [`SensorFrame`], bytes.
pub const SENSOR_MAX_PAYLOAD: usize = U32 + U64 + 17 * F64 + U8 + FLOWN_HISTORY * TAG;
/// Largest postcard payload of a [`CommandFrame`], bytes.
pub const COMMAND_MAX_PAYLOAD: usize = U32
    + U64
    + TAG
    + 2 * (LEN16 + MAX_THRUSTERS * F64)
    + 2 * (LEN16 + MAX_THRUSTERS * F32)
    + F64
    + U8;
const MODEL_ESTIMATE: usize = 6 * F64;
/// Largest postcard payload of an [`EstimateFrame`], bytes.
pub const ESTIMATE_MAX_PAYLOAD: usize =
    U32 + U64 + 3 * MODEL_ESTIMATE + 2 * F64 + 3 * U32 + 2 * F64 + U16;
const THRUSTER: usize = 7 * F64;
const AXIS: usize = TAG + 5 * F64;
const WINDOW: usize = 2 * TAG + 5 * F64 + U16 + 3 * F64;
const TUNING: usize = TAG // float
    + 6 * AXIS
    + LEN16
    + MAX_WINDOWS * WINDOW
    + 3 * F64 // excitation_end_s, plan_capability_share, theta_max_rad
    + U8 // mpc_enabled
    + F64
    + U8 // guard_tube
    + 2 * U16
    + 6 * F64 // capture, bandwidths, damping, disturbance walk, arm
    + 2 * TAG // omega-dot sources
    + U8 // per_sample_inversion
    + (TAG + 2 * F64) // fusion
    + F64
    + 2 * U16
    + 9 * F64 // priors, process noises, axis fraction, min force, paper sigmas
    + U16
    + 2 * F64 // thruster knowledge
    + F64; // attitude-response disturbance walk
/// Largest postcard payload of a [`FaultFrame`], bytes.
pub const FAULT_MAX_PAYLOAD: usize = U32 + 3 * U64 + TAG + U8 + F64;
/// Largest postcard payload of a [`ConfigFrame`], bytes.
pub const CONFIG_MAX_PAYLOAD: usize = TAG
    + U64
    + 9 * F64
    + F64
    + LEN16
    + MAX_THRUSTERS * THRUSTER
    + 3 * F64
    + F64
    + TAG
    + F64
    + 3 * F64
    + 6 * F64
    + TUNING;

/// Largest payload of any frame kind, bytes.
pub const MAX_PAYLOAD: usize = max(
    max(SENSOR_MAX_PAYLOAD, COMMAND_MAX_PAYLOAD),
    max(ESTIMATE_MAX_PAYLOAD, CONFIG_MAX_PAYLOAD),
);

const fn max(a: usize, b: usize) -> usize {
    if a > b {
        a
    } else {
        b
    }
}
