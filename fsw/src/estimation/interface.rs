//! What the estimator takes: its configuration, one step's input, and why
//! it refuses either.

use super::chi2;
use super::kf::KfError;
pub use protocol::FusionWeights;
use protocol::MAX_THRUSTERS;

/// Where the accelerometer model's regressor and the dynamics model take
/// `omega_dot` from: the wire's types, one definition.
pub use protocol::{DynOmegaDotSource, OmegaDotSource};

/// Estimator configuration (SI units, f64).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    /// Inertia about the COM, body axes (kg m^2), symmetric positive definite.
    pub inertia_kg_m2: [[f64; 3]; 3],
    /// Spacecraft mass (kg).
    pub mass_kg: f64,
    /// Accelerometer white noise per sample (m/s^2).
    pub sigma_accel_m_s2: f64,
    /// Angular-acceleration output noise per sample (rad/s^2).
    pub sigma_ang_accel_rad_s2: f64,
    /// Gyro noise per sample (rad/s).
    pub sigma_gyro_rad_s: f64,
    /// Thrust noise per firing thruster per sample (N).
    pub thrust_noise_n: f64,
    /// Multiplier on the per-axis thrust-noise variance of
    /// [`EstimatorInput::firing_axes`] (1.0: as given).
    pub thrust_noise_axis_fraction: f64,
    /// Moment arm of a thruster about the COM (m), for the thrust-noise
    /// torque in the dynamics model.
    pub thruster_arm_m: f64,
    /// Source of `omega_dot` in the accelerometer regressor.
    pub omega_dot_source: OmegaDotSource,
    /// Source of the measured `omega_dot` in the dynamics model.
    pub dyn_omega_dot_source: DynOmegaDotSource,
    /// Run the paper's per-sample inversions (eqs. 50, 52) with outlier
    /// rejection and `H = I` preprocessing, and fuse those.
    pub per_sample_inversion: bool,
    /// Fusion weights.
    pub fusion: FusionWeights,
    /// Significance of the innovation gate (e.g. 0.001); `None` disables it.
    pub gate_significance: Option<f64>,
    /// Random walk of `d` (m^2/s); 0 for a constant state.
    pub process_noise_d_m2_s: f64,
    /// Random walk of the accelerometer bias `beta` ((m/s^2)^2/s).
    pub process_noise_bias_m2_s5: f64,
    /// Significance of the Mahalanobis outlier test (eq. 57).
    pub outlier_significance: f64,
    /// Length of the outlier buffer (at most 256).
    pub outlier_window: usize,
    /// Results buffered before the outlier test starts.
    pub outlier_min_samples: usize,
    /// Initial 1-sigma of each component of `d` (m).
    pub initial_sigma_d_m: f64,
    /// Initial 1-sigma of the accelerometer bias `beta` (m/s^2).
    pub initial_sigma_bias_m_s2: f64,
    /// Initial 1-sigma of the accelerometer drift rate `alpha` (m/s^3).
    pub initial_sigma_drift_m_s3: f64,
    /// Net force below which the dynamics model is not updated (N).
    pub min_net_force_n: f64,
    /// Thruster directions of the layout (body, unit), the first
    /// `n_thrusters` of them.
    pub thruster_dirs: [[f64; 3]; MAX_THRUSTERS],
    /// Thruster positions of the layout (body, from the nominal COM, m),
    /// the first `n_thrusters` of them: the attitude-response model's
    /// thrust-noise torque.
    pub thruster_pos_m: [[f64; 3]; MAX_THRUSTERS],
    /// Thrusters in the layout.
    pub n_thrusters: usize,
    /// Beam-tilt sensor noise per sample (rad), pitch and yaw.
    pub sigma_tilt_rad: f64,
    /// Random-walk density of the disturbance acceleration's rate in the
    /// attitude-response model (rad/s^3 per sqrt(s)).
    pub attitude_disturbance_walk_rad_s3_rt_s: f64,
    /// 1-sigma of each thruster's direction error, rad (0: exact).
    pub thruster_misalignment_known_rad: f64,
    /// 1-sigma of each thruster's relative scale error (0: exact).
    pub thruster_scale_known: f64,
    /// 1-sigma of one per-sample accelerometer result in the `H = I`
    /// preprocessing filter (m; the paper's s1 = 1e-6).
    pub paper_sigma_accel_m: f64,
    /// Same for the dynamics model (m; the paper's s2 = 1e-5).
    pub paper_sigma_dyn_m: f64,
    /// The second telescope's line of sight from body +X about body +Z,
    /// rad (`None`: one telescope): with it the attitude-response model
    /// takes roll from the two tilts ([`EstimatorInput::roll_rad`]).
    pub beam2_azimuth_rad: Option<f64>,
}

/// One control step's input: a decoded sensor frame plus the applied
/// command; the wire's values in `f64`, what the flight software derives
/// from them (`firing_axes`) in its float type `T`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorInput<T = f64> {
    /// Sample time (s), strictly increasing.
    pub t_s: f64,
    /// Gyro angular rate at `t_s` (body, rad/s).
    pub gyro_rad_s: [f64; 3],
    /// Angular-acceleration output, average over the step just ended (rad/s^2).
    pub ang_accel_rad_s2: [f64; 3],
    /// Accelerometer output, average over the step just ended (m/s^2).
    pub accel_m_s2: [f64; 3],
    /// Commanded torque (body, about the nominal COM, N m) applied over the
    /// step that the accelerometer sample averages.
    pub torque_cmd_nm: [f64; 3],
    /// Commanded net thruster force over the same step (body, N).
    pub force_cmd_n: [f64; 3],
    /// Number of thrusters firing over the step.
    pub n_firing: u8,
    /// Each thruster's commanded force over the step, N (0 beyond the
    /// layout); the consider covariance weights its error by it.
    pub thrust_n: [f64; MAX_THRUSTERS],
    /// Force noise per body axis over the step, in firing thrusters: the
    /// sum over the firing thrusters of their squared direction cosines
    /// (a thruster pushing along X counts 1 on X and 0 on Y and Z). The
    /// thrust noise variance on axis i is `sigma_thrust^2 * firing_axes[i]`;
    /// `[n_firing; 3]` is the conservative isotropic bound.
    pub firing_axes: [T; 3],
    /// Beam tilt at `t_s` (pitch, yaw; rad): what the attitude-response
    /// model compares its integrated torque balance with.
    pub tilt_rad: [f64; 2],
    /// False when the tilt sensors' sample is not to be used.
    pub tilt_valid: bool,
    /// Roll from the two beams' tilts at `t_s`
    /// (`maneuver::control::roll_from_tilts_rad`), rad; `None` with one
    /// telescope or when either tilt is not valid.
    pub roll_rad: Option<f64>,
    /// False when the frame is not to be used (skipped and counted).
    pub valid: bool,
}

impl EstimatorInput {
    /// The same input for the estimator in the float type `T`: the
    /// derived `firing_axes` rounded to it, the wire's values as they are.
    pub fn in_float<T: nalgebra::RealField + Copy>(&self) -> EstimatorInput<T> {
        EstimatorInput {
            t_s: self.t_s,
            gyro_rad_s: self.gyro_rad_s,
            ang_accel_rad_s2: self.ang_accel_rad_s2,
            accel_m_s2: self.accel_m_s2,
            torque_cmd_nm: self.torque_cmd_nm,
            force_cmd_n: self.force_cmd_n,
            n_firing: self.n_firing,
            thrust_n: self.thrust_n,
            firing_axes: self.firing_axes.map(crate::math::lit),
            tilt_rad: self.tilt_rad,
            tilt_valid: self.tilt_valid,
            roll_rad: self.roll_rad,
            valid: self.valid,
        }
    }
}

/// Why the estimator refused a configuration or an input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum EstimatorError {
    /// A configuration value is out of range (the field is named).
    InvalidConfig(&'static str),
    /// The inertia matrix is not symmetric positive definite.
    InvalidInertia,
    /// A chi-square critical value could not be computed.
    Chi2(chi2::Chi2Error),
    /// A filter could not be initialised.
    Filter(KfError),
    /// An input holds a NaN or an infinity (nothing was changed).
    NonFiniteInput,
    /// `t_s` is not after the previous sample's (nothing was changed).
    NonIncreasingTime,
}

impl core::fmt::Display for EstimatorError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::InvalidConfig(field) => write!(f, "invalid estimator configuration: {field}"),
            Self::InvalidInertia => f.write_str("inertia not symmetric positive definite"),
            Self::Chi2(e) => write!(f, "chi-square: {e}"),
            Self::Filter(e) => write!(f, "filter: {e}"),
            Self::NonFiniteInput => f.write_str("non-finite estimator input"),
            Self::NonIncreasingTime => f.write_str("sample time not increasing"),
        }
    }
}
