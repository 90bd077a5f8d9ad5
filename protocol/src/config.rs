//! The onboard configuration, one type: everything the flight software uses
//! that does not follow from the vehicle and its ephemeris. A scenario's
//! `[onboard]` table is this type, the configuration frame carries it whole,
//! and the flight software translates it to its own domain types in one
//! module (`fsw::config`). The paper's values are one named preset,
//! [`OnboardTuning::paper`].

use heapless::Vec;
use serde::{Deserialize, Serialize};

// The excitation and estimator choices the tuning is made of live here,
// with the tuning: the configuration frame carries the tuning, so the
// frames depend on this module and not the other way round.

/// Excitation waveform of one axis (paper section 2.2.3).
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Waveform {
    /// No excitation on this axis.
    #[default]
    Off,
    /// `a sin(2 pi t / T + phase)`.
    Sine,
    /// `a cos(2 pi t / T + phase)`.
    Cosine,
    /// `+a` for the first half period, `-a` for the second (shifted by phase).
    Square,
}

/// Excitation plan of one body axis.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AxisExcitation {
    /// Waveform.
    pub waveform: Waveform,
    /// Amplitude: N m on a torque channel, N on a force channel.
    pub amplitude: f64,
    /// Period, s.
    pub period_s: f64,
    /// Phase, rad.
    pub phase_rad: f64,
    /// Time the axis switches on (stepwise activation), s.
    pub start_s: f64,
    /// Linear ramp of the amplitude from zero after `start_s`, s (0: none).
    pub ramp_s: f64,
}

/// Most excitation windows a configuration may carry.
pub const MAX_WINDOWS: usize = 6;

/// What an excitation window drives: a torque about a body axis (about
/// the nominal COM) or a net force along one.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ExcitationChannel {
    /// Torque about body X (roll), N m.
    #[default]
    TorqueX,
    /// Torque about body Y (pitch), N m.
    TorqueY,
    /// Torque about body Z (yaw), N m.
    TorqueZ,
    /// Force along body X, N.
    ForceX,
    /// Force along body Y, N.
    ForceY,
    /// Force along body Z, N.
    ForceZ,
}

impl ExcitationChannel {
    /// Index in `[torque x, y, z, force x, y, z]`.
    pub const fn index(self) -> usize {
        match self {
            Self::TorqueX => 0,
            Self::TorqueY => 1,
            Self::TorqueZ => 2,
            Self::ForceX => 3,
            Self::ForceY => 4,
            Self::ForceZ => 5,
        }
    }
}

/// One window of a designed maneuver: a waveform on one channel from
/// `start_s` to `stop_s`, its amplitude ramped up over the first
/// `ramp_periods` whole periods and down over the last ones (the window is
/// cut to a whole number of periods), and, while it runs, the weights the
/// thruster allocation puts on thrust noise landing on each accelerometer
/// axis (time sharing: a window says which thruster groups should carry
/// it).
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExcitationWindow {
    /// Channel driven.
    pub channel: ExcitationChannel,
    /// Waveform.
    pub waveform: Waveform,
    /// Amplitude: N m on a torque channel, N on a force channel.
    pub amplitude: f64,
    /// Period, s.
    pub period_s: f64,
    /// Phase, rad.
    pub phase_rad: f64,
    /// Window opens, s.
    pub start_s: f64,
    /// Window closes, s (infinite: at the end of the excitation).
    pub stop_s: f64,
    /// Whole periods of linear ramp at each end.
    pub ramp_periods: u16,
    /// Cost per unit thrust, relative to the thrust itself, of the noise a
    /// thruster puts on accelerometer axis X, Y, Z (its direction cosines
    /// squared times these), added to the allocation's cost while the
    /// window runs; zero everywhere is the minimum-thrust allocation.
    pub noise_weights: [f64; 3],
}

/// Source of the angular acceleration in the accelerometer-model regressor.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
pub enum OmegaDotSource {
    /// From the known commanded torque, J and the gyro (default).
    CommandedTorque,
    /// From the measured angular-acceleration output (the paper's reading).
    Measured,
}

/// How the two models' estimates are weighted in the fusion.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
#[serde(deny_unknown_fields)]
pub enum FusionWeights {
    /// Inverse of each model's own covariance.
    Covariance,
    /// Fixed standard deviations s1 (accelerometer) and s2 (dynamics), m.
    Fixed {
        /// Accelerometer-model standard deviation, m.
        s1_m: f64,
        /// Dynamics-model standard deviation, m.
        s2_m: f64,
    },
}

/// Float type the flight software runs in.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum FloatType {
    /// Single precision (the Cortex-M4F's FPU).
    F32,
    /// Double precision (software double on the M4F).
    #[default]
    F64,
}

impl core::fmt::Display for FloatType {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::F32 => "f32",
            Self::F64 => "f64",
        })
    }
}

/// Where the dynamics model takes its measured angular acceleration from.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
pub enum DynOmegaDotSource {
    /// The angular-acceleration output (averaged over the step).
    AngularAccelOutput,
    /// Gyro differences `(omega_k - omega_{k-1}) / dt`.
    GyroDifference,
    /// No measured angular acceleration: the torque balance is integrated
    /// against the beam-tilt angles (the attitude response to a net
    /// force), which see `d x F_net` far better than any rate sensor.
    AttitudeResponse,
}

/// Everything the flight software is told beyond the vehicle and its
/// ephemeris. Units in the field names; the ranges are in
/// [`crate::ConfigFrame::validate`]. Every key is required in a scenario:
/// a tuning key left out must not fly as a default nobody chose. The one
/// exception is [`OnboardTuning::guard_tube`], whose default (off) is the
/// guard every scenario written before the key flew.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OnboardTuning {
    /// Float type the flight software must run in; one built for another
    /// refuses the configuration.
    pub float: FloatType,
    /// Torque excitation of the calibrating spacecraft about body X (roll),
    /// Y (pitch), Z (yaw); amplitudes in N m.
    pub excitation: [AxisExcitation; 3],
    /// Net-force excitation along body X, Y, Z; amplitudes in N.
    pub force_excitation: [AxisExcitation; 3],
    /// Excitation windows (a designed maneuver), on top of the channels
    /// above; at most [`MAX_WINDOWS`].
    pub windows: Vec<ExcitationWindow, MAX_WINDOWS>,
    /// Time the excitation ends, s (infinite: never). Every channel and
    /// window ramps down over its ramp before it (the simulator sets it to
    /// the end of the run at the latest).
    pub excitation_end_s: f64,
    /// Share of the thrusters' capability the excitation plan may take; the
    /// rest is left to the attitude loop.
    pub plan_capability_share: f64,
    /// Pointing limit theta_max, rad.
    pub theta_max_rad: f64,
    /// MPC guard on (off: the excitation is applied unguarded).
    pub mpc_enabled: bool,
    /// Margin the MPC keeps below theta_max, rad.
    pub mpc_margin_rad: f64,
    /// The guard's tube (docs/guard.md): on, each predicted step is kept
    /// within theta_max less the larger of `mpc_margin_rad` and a bound,
    /// computed at configuration, on what the prediction does not know;
    /// off (the default), within theta_max - `mpc_margin_rad`. Off by
    /// default: with it `comcal design --triangle` finds no schedule that
    /// flies within 9 nrad (docs/guard.md, "Off by default").
    #[serde(default)]
    pub guard_tube: bool,
    /// MPC prediction horizon, control steps.
    pub mpc_horizon_steps: u16,
    /// MPC stop tail: prediction after the horizon with the excitation
    /// dropped, control steps.
    pub mpc_tail_steps: u16,
    /// Bandwidth of the capture reference used when the excitation stops
    /// (critically damped, fed forward), rad/s.
    pub mpc_capture_rad_s: f64,
    /// Attitude-loop natural frequency for pitch and yaw, rad/s.
    pub control_bandwidth_rad_s: f64,
    /// Attitude-loop natural frequency for roll, rad/s.
    pub roll_bandwidth_rad_s: f64,
    /// Attitude-loop damping ratio.
    pub damping: f64,
    /// Random walk of the attitude observer's disturbance acceleration per
    /// sample, rad/s^2 (sets how fast its integral action learns).
    pub disturbance_walk_rad_s2: f64,
    /// Lever arm the observer assumes for a thrust-noise couple, m: its
    /// torque noise is the per-thruster thrust noise times sqrt(2) times
    /// this arm.
    pub observer_torque_arm_m: f64,
    /// Regressor angular-acceleration source of the accelerometer model.
    pub omega_dot_source: OmegaDotSource,
    /// Measured angular-acceleration source of the dynamics model.
    pub dyn_omega_dot_source: DynOmegaDotSource,
    /// Run the paper's per-sample inversions (eqs. 50, 52) and fuse those.
    pub per_sample_inversion: bool,
    /// Fusion weights (eqs. 53-54).
    pub fusion: FusionWeights,
    /// Significance of the innovation gate and of the outlier test; 0 turns
    /// both off.
    pub outlier_significance: f64,
    /// Length of the outlier test's buffer, results (at most 256).
    pub outlier_window: u16,
    /// Results buffered before the outlier test starts.
    pub outlier_min_samples: u16,
    /// Prior 1-sigma of each COM component, m.
    pub prior_sigma_d_m: f64,
    /// Prior 1-sigma of each component of the accelerometer bias, m/s^2.
    pub prior_sigma_bias_m_s2: f64,
    /// Prior 1-sigma of each component of the accelerometer drift rate, m/s^3.
    pub prior_sigma_drift_m_s3: f64,
    /// Random walk allowed to the COM, m^2/s (0: a constant COM).
    pub process_noise_d_m2_s: f64,
    /// Random-walk density the accelerometer model allows its bias, m/s^2
    /// per sqrt(s) (0: a constant bias and drift). The preset's covers the
    /// accelerometer's own walk and solar pressure turning in the body frame
    /// (docs/design.md, "Sensors").
    pub accel_bias_walk_m_s2_rt_s: f64,
    /// Share of each firing thruster's noise that lands on the axis it
    /// pushes along, in the accelerometer model's noise.
    pub thrust_noise_axis_fraction: f64,
    /// Net force below which the dynamics model is not updated, N.
    pub min_net_force_n: f64,
    /// 1-sigma of one per-sample accelerometer-model result in the paper's
    /// `H = I` preprocessing filter, m (the paper's s1).
    pub paper_sigma_accel_m: f64,
    /// The same for the dynamics model, m (the paper's s2).
    pub paper_sigma_dyn_m: f64,
    /// Send an estimate frame every this many control steps.
    pub estimate_every_steps: u16,
    /// How well the thrusters' directions are known: 1-sigma of each
    /// thruster's misalignment from its catalogued direction, rad (0: the
    /// catalogue is taken as exact). The accelerometer model carries what
    /// it cannot separate from these errors in its covariance.
    pub thruster_misalignment_known_rad: f64,
    /// How well the thrusters' scale is known: 1-sigma of each thruster's
    /// relative thrust error (0: exact).
    pub thruster_scale_known: f64,
    /// Random-walk density of the rate of change of the disturbance
    /// acceleration that the attitude-response model allows, rad/s^3 per
    /// sqrt(s): the gravity-gradient and solar torques drift slowly and
    /// smoothly, and anything faster would be taken from the `d x F_net`
    /// signal it has to find.
    pub attitude_disturbance_walk_rad_s3_rt_s: f64,
}

/// The preset's [`OnboardTuning::attitude_disturbance_walk_rad_s3_rt_s`].
pub const DEFAULT_ATTITUDE_DISTURBANCE_WALK_RAD_S3_RT_S: f64 = 1e-17;

/// A channel that does nothing.
pub const AXIS_OFF: AxisExcitation = AxisExcitation {
    waveform: Waveform::Off,
    amplitude: 0.0,
    period_s: 1.0,
    phase_rad: 0.0,
    start_s: 0.0,
    ramp_s: 0.0,
};

impl OnboardTuning {
    /// The paper-consistent tuning, with no excitation: the preset every
    /// built-in scenario starts from.
    pub const fn paper() -> Self {
        Self {
            float: FloatType::F64,
            excitation: [AXIS_OFF; 3],
            force_excitation: [AXIS_OFF; 3],
            windows: Vec::new(),
            excitation_end_s: f64::INFINITY,
            plan_capability_share: 0.9,
            theta_max_rad: 10e-9,
            mpc_enabled: true,
            mpc_margin_rad: 1.5e-9,
            guard_tube: false,
            mpc_horizon_steps: 30,
            mpc_tail_steps: 100,
            mpc_capture_rad_s: 3.0,
            control_bandwidth_rad_s: 0.4,
            roll_bandwidth_rad_s: 0.05,
            damping: 0.7,
            disturbance_walk_rad_s2: 1e-12,
            observer_torque_arm_m: 1.0,
            omega_dot_source: OmegaDotSource::CommandedTorque,
            dyn_omega_dot_source: DynOmegaDotSource::AngularAccelOutput,
            per_sample_inversion: false,
            fusion: FusionWeights::Covariance,
            outlier_significance: 0.01,
            outlier_window: 256,
            outlier_min_samples: 32,
            prior_sigma_d_m: 1e-2,
            prior_sigma_bias_m_s2: 1e-6,
            prior_sigma_drift_m_s3: 1e-9,
            process_noise_d_m2_s: 0.0,
            accel_bias_walk_m_s2_rt_s: 1e-12,
            thrust_noise_axis_fraction: 1.0,
            min_net_force_n: 1e-7,
            paper_sigma_accel_m: 1e-6,
            paper_sigma_dyn_m: 1e-5,
            estimate_every_steps: 10,
            thruster_misalignment_known_rad: 0.0,
            thruster_scale_known: 0.0,
            attitude_disturbance_walk_rad_s3_rt_s: DEFAULT_ATTITUDE_DISTURBANCE_WALK_RAD_S3_RT_S,
        }
    }

    /// This tuning for a spacecraft that only holds its pointing: no
    /// excitation of any kind.
    pub fn hold_only(mut self) -> Self {
        self.excitation = [AXIS_OFF; 3];
        self.force_excitation = [AXIS_OFF; 3];
        self.windows.clear();
        self
    }
}
