//! The ranges a configuration frame must lie in for the flight software to
//! fly it. One check, used by the flight software when a configuration frame
//! arrives and by the simulator before it simulates anything, so the two
//! cannot disagree about what is flyable. Also the physical range of a
//! sensor frame's samples ([`sensor_frame_in_range`]), which the flight
//! software checks on every one.
//!
//! The limits are those of the flight software's models, not of the wire:
//! for example the attitude loop is discretised at the control step, so its
//! natural frequency times the step must stay well below 1.

use crate::config::{AxisExcitation, ExcitationWindow, FusionWeights, Waveform};
use crate::frames::{ConfigFrame, Role, SensorFrame, ThrusterSpec};

/// Longest MPC horizon the flight software can hold, control steps.
pub const MAX_MPC_HORIZON_STEPS: u16 = 64;
/// Longest MPC stop tail the flight software can hold, control steps.
pub const MAX_MPC_TAIL_STEPS: u16 = 160;
/// Longest outlier-test buffer the flight software can hold, results.
pub const MAX_OUTLIER_WINDOW: u16 = 256;
/// Shortest control step, ns (100 Hz).
pub const MIN_DT_NS: u64 = 10_000_000;
/// Longest control step, ns (5 Hz): the sensor noise levels are per sample
/// and the loop gains are designed for a step of this order.
pub const MAX_DT_NS: u64 = 200_000_000;
/// Largest loop natural frequency times the control step: above it the
/// discrete loop no longer behaves like the continuous design.
pub const MAX_BANDWIDTH_STEP: f64 = 0.5;
/// Largest pointing limit, rad: the cone is evaluated in small-angle forms.
pub const MAX_THETA_MAX_RAD: f64 = 1e-3;
/// Largest thruster lever arm, m.
pub const MAX_ARM_M: f64 = 10.0;
/// Largest thrust of one thruster, N (micro-propulsion).
pub const MAX_THRUST_N: f64 = 1.0;
/// Tolerance on the unit length of a direction (squared norm within this of 1).
pub const UNIT_TOLERANCE: f64 = 1e-6;
/// Largest orbit rate, rad/s (low Earth orbit is about 1.1e-3 rad/s; the
/// 1e5 km orbit 2e-5 rad/s).
pub const MAX_ORBIT_RATE_RAD_S: f64 = 1e-2;
/// Largest disturbance torque fed forward, N m per axis (gravity gradient
/// is about 4e-7 N m here; a value the f32 flight software cannot hold,
/// 1e258 say, is a corrupt frame, not a disturbance).
pub const MAX_DISTURBANCE_FF_NM: f64 = 1e-2;

/// Largest body rate a sensor frame may carry on an axis, rad/s. A
/// drag-free spacecraft in science mode turns at the orbit rate (about
/// 2e-5 rad/s on the 1e5 km orbit); the limit only keeps nonsense out.
pub const MAX_SENSOR_RATE_RAD_S: f64 = 1.0;
/// Largest angular acceleration a sensor frame may carry, rad/s^2.
pub const MAX_SENSOR_ANG_ACCEL_RAD_S2: f64 = 1.0;
/// Largest accelerometer sample, m/s^2 (micro-newton thrusters give about
/// 1e-7 m/s^2).
pub const MAX_SENSOR_ACCEL_M_S2: f64 = 1.0;
/// Largest beam tilt a sensor frame may carry, rad (the cone is 10 nrad and
/// the tilt sensor's range is microradians).
pub const MAX_SENSOR_TILT_RAD: f64 = 0.1;
/// Largest departure of the star tracker's quaternion from unit squared
/// norm.
pub const MAX_STAR_NORM_ERROR: f64 = 1e-2;

/// Whether every sample of a sensor frame is finite and within the limits
/// above. A finite value is not enough: the f32 flight software converts
/// each sample, and 1e300 rad of tilt is infinity there, which once in the
/// attitude observer never leaves it (found by `tests/tests/frame_mutation.rs`).
pub fn sensor_frame_in_range(s: &SensorFrame) -> bool {
    let within = |v: &[f64], max: f64| v.iter().all(|x| within_bits(*x, max));
    let q2: f64 = s.star_q_bn.iter().map(|x| x * x).sum();
    within(&s.gyro_rad_s, MAX_SENSOR_RATE_RAD_S)
        && within(&s.ang_accel_rad_s2, MAX_SENSOR_ANG_ACCEL_RAD_S2)
        && within(&s.accel_m_s2, MAX_SENSOR_ACCEL_M_S2)
        && within(&s.tilt_rad, MAX_SENSOR_TILT_RAD)
        && within(&s.tilt2_rad, MAX_SENSOR_TILT_RAD)
        && q2.is_finite()
        && abs(q2 - 1.0) <= MAX_STAR_NORM_ERROR
}

/// `x.is_finite() && |x| <= max` for a finite `max >= 0`, on the bits:
/// with the sign cleared, the bit patterns of the non-negative doubles
/// order as their values, and the infinities and every NaN lie above
/// every finite one. The same answer with no floating-point instruction,
/// which on the f32 firmware's single-precision FPU saves a software
/// double comparison per sample (a test checks the edges).
fn within_bits(x: f64, max: f64) -> bool {
    x.to_bits() & !(1u64 << 63) <= max.to_bits()
}

/// Smallest angle between the two telescopes' lines of sight (or between
/// one and the other reversed), rad: asin(0.1). The roll is read from the
/// second telescope's tilt divided by the sine of that angle, so nearly
/// parallel telescopes would amplify the tilt noise without bound.
pub const MIN_BEAM2_ANGLE_RAD: f64 = 0.100_167_421_161_559_8;

/// Largest thruster misalignment the configuration may claim to know, rad
/// (beyond it the small-angle error model of the estimator does not hold).
pub const MAX_MISALIGNMENT_KNOWN_RAD: f64 = 0.1;
/// Largest relative thrust-scale sigma the configuration may claim.
pub const MAX_SCALE_KNOWN: f64 = 0.5;

/// Which element of a configuration frame is out of range, and what range
/// it must lie in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConfigError {
    /// The [`ConfigFrame`] field.
    pub field: &'static str,
    /// Element of an array field (thruster, excitation channel), if any.
    pub index: Option<u8>,
    /// Member of that element (for example `dir` of a thruster), if any.
    pub member: Option<&'static str>,
    /// The allowed range, in words with units.
    pub allowed: &'static str,
}

impl ConfigError {
    const fn field(field: &'static str, allowed: &'static str) -> Self {
        Self {
            field,
            index: None,
            member: None,
            allowed,
        }
    }

    const fn member(
        field: &'static str,
        index: usize,
        member: &'static str,
        allowed: &'static str,
    ) -> Self {
        Self {
            field,
            index: Some(index as u8),
            member: Some(member),
            allowed,
        }
    }
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.field)?;
        if let Some(i) = self.index {
            write!(f, "[{i}]")?;
        }
        if let Some(m) = self.member {
            write!(f, ".{m}")?;
        }
        write!(f, ": must be {}", self.allowed)
    }
}

impl core::error::Error for ConfigError {}

fn check(ok: bool, e: ConfigError) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(e)
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn abs(x: f64) -> f64 {
    if x < 0.0 {
        -x
    } else {
        x
    }
}

fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

/// An inertia tensor that a rigid body can have: finite, symmetric, positive
/// definite (leading minors), and its diagonal obeying the triangle
/// inequality (J_xx = integral of y^2 + z^2 and so on, so each diagonal
/// element is at most the sum of the other two, in any body frame).
pub fn is_physical_inertia(j: &[[f64; 3]; 3]) -> bool {
    let [[a, b, c], [d, e, f], [g, h, i]] = *j;
    if !finite(&[a, b, c, d, e, f, g, h, i]) {
        return false;
    }
    let scale = a + e + i;
    let sym_tol = 1e-9 * abs(scale);
    let symmetric = abs(b - d) <= sym_tol && abs(c - g) <= sym_tol && abs(f - h) <= sym_tol;
    let minor2 = a * e - b * d;
    let det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
    let triangle = a <= e + i && e <= a + i && i <= a + e;
    symmetric && a > 0.0 && minor2 > 0.0 && det > 0.0 && triangle
}

/// One thruster's range: on failure, the member out of range and what it
/// must be. The simulator checks its truth layout with the same function.
pub fn check_thruster(t: &ThrusterSpec) -> Result<(), (&'static str, &'static str)> {
    let r2 = t.r_m.iter().map(|x| x * x).sum::<f64>();
    if !(finite(&t.r_m) && r2 <= MAX_ARM_M * MAX_ARM_M) {
        return Err(("r_m", "finite and within 10 m of the nominal COM"));
    }
    let d2 = t.dir.iter().map(|x| x * x).sum::<f64>();
    if !(finite(&t.dir) && abs(d2 - 1.0) <= UNIT_TOLERANCE) {
        return Err(("dir", "a finite unit vector"));
    }
    if !(positive(t.max_n) && t.max_n <= MAX_THRUST_N) {
        return Err(("max_n", "finite, > 0 N and at most 1 N"));
    }
    Ok(())
}

/// The allowed range of the per-thruster thrust noise, in words.
pub const THRUST_NOISE_RANGE: &str =
    "finite, >= 0 N and at most a tenth of the weakest thruster's max_n";

/// Whether a per-thruster thrust noise, N, is in [`THRUST_NOISE_RANGE`] for
/// this layout: a noise above the thrust it rides on is no actuator. The
/// simulator checks its truth with the same function.
pub fn thrust_noise_ok(thrust_noise_n: f64, thrusters: &[ThrusterSpec]) -> bool {
    let weakest = thrusters
        .iter()
        .map(|t| t.max_n)
        .fold(f64::INFINITY, f64::min);
    thrust_noise_n.is_finite() && thrust_noise_n >= 0.0 && thrust_noise_n <= 0.1 * weakest
}

fn check_channel(
    field: &'static str,
    k: usize,
    a: &AxisExcitation,
    dt_s: f64,
) -> Result<(), ConfigError> {
    let m = |member, allowed| ConfigError::member(field, k, member, allowed);
    check(a.amplitude.is_finite(), m("amplitude", "finite"))?;
    check(a.phase_rad.is_finite(), m("phase_rad", "finite"))?;
    check(
        a.start_s.is_finite() && a.start_s >= 0.0,
        m("start_s", "finite and >= 0 s"),
    )?;
    check(
        a.ramp_s.is_finite() && a.ramp_s >= 0.0,
        m("ramp_s", "finite and >= 0 s"),
    )?;
    if a.waveform != Waveform::Off {
        check(
            a.period_s.is_finite() && a.period_s >= 2.0 * dt_s,
            m(
                "period_s",
                "finite and at least two control steps (the Nyquist limit)",
            ),
        )?;
    }
    Ok(())
}

/// Most whole periods a window may ramp over at each end.
pub const MAX_RAMP_PERIODS: u16 = 10_000;

/// Largest allocation noise weight (relative to the cost of thrust).
pub const MAX_NOISE_WEIGHT: f64 = 1e6;

fn check_window(k: usize, w: &ExcitationWindow, dt_s: f64) -> Result<(), ConfigError> {
    let m = |member, allowed| ConfigError::member("tuning.windows", k, member, allowed);
    check(w.amplitude.is_finite(), m("amplitude", "finite"))?;
    check(w.phase_rad.is_finite(), m("phase_rad", "finite"))?;
    check(
        w.period_s.is_finite() && w.period_s >= 2.0 * dt_s,
        m(
            "period_s",
            "finite and at least two control steps (the Nyquist limit)",
        ),
    )?;
    check(
        w.start_s.is_finite() && w.start_s >= 0.0,
        m("start_s", "finite and >= 0 s"),
    )?;
    check(
        w.ramp_periods <= MAX_RAMP_PERIODS,
        m("ramp_periods", "at most 10000 periods"),
    )?;
    let ramps_s = 2.0 * f64::from(w.ramp_periods) * w.period_s;
    check(
        !w.stop_s.is_nan() && w.stop_s - w.start_s >= ramps_s.max(w.period_s),
        m(
            "stop_s",
            "after start_s by at least one period and both ramps (infinite allowed)",
        ),
    )?;
    check(
        w.noise_weights
            .iter()
            .all(|v| v.is_finite() && (0.0..=MAX_NOISE_WEIGHT).contains(v)),
        m("noise_weights", "each finite and in [0, 1e6]"),
    )
}

impl ConfigFrame {
    /// Check every value against what the flight software can fly; the
    /// first one out of range is named with its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            (MIN_DT_NS..=MAX_DT_NS).contains(&self.dt_ns),
            ConfigError::field("dt_ns", "10 ms to 200 ms"),
        )?;
        let dt_s = self.dt_ns as f64 * 1e-9;
        check(
            is_physical_inertia(&self.inertia_kg_m2),
            ConfigError::field(
                "inertia_kg_m2",
                "finite, symmetric, positive definite, its diagonal obeying the triangle inequality",
            ),
        )?;
        check(
            positive(self.mass_kg),
            ConfigError::field("mass_kg", "finite and > 0 kg"),
        )?;
        self.validate_thrusters()?;
        for (k, a) in self.tuning.excitation.iter().enumerate() {
            check_channel("tuning.excitation", k, a, dt_s)?;
        }
        for (k, a) in self.tuning.force_excitation.iter().enumerate() {
            check_channel("tuning.force_excitation", k, a, dt_s)?;
        }
        for (k, w) in self.tuning.windows.iter().enumerate() {
            check_window(k, w, dt_s)?;
        }
        check(
            !self.tuning.excitation_end_s.is_nan() && self.tuning.excitation_end_s >= 0.0,
            ConfigError::field("tuning.excitation_end_s", ">= 0 s (infinite allowed)"),
        )?;
        self.validate_pointing(dt_s)?;
        self.validate_estimator()
    }

    fn validate_thrusters(&self) -> Result<(), ConfigError> {
        check(
            self.thrusters.len() >= 2,
            ConfigError::field("thrusters", "at least 2 thrusters (at most 16)"),
        )?;
        for (k, t) in self.thrusters.iter().enumerate() {
            if let Err((member, allowed)) = check_thruster(t) {
                return Err(ConfigError::member("thrusters", k, member, allowed));
            }
        }
        Ok(())
    }

    fn validate_pointing(&self, dt_s: f64) -> Result<(), ConfigError> {
        check(
            positive(self.tuning.theta_max_rad) && self.tuning.theta_max_rad <= MAX_THETA_MAX_RAD,
            ConfigError::field("tuning.theta_max_rad", "finite, > 0 and at most 1e-3 rad"),
        )?;
        check(
            self.tuning.mpc_margin_rad.is_finite()
                && self.tuning.mpc_margin_rad >= 0.0
                && self.tuning.mpc_margin_rad < self.tuning.theta_max_rad,
            ConfigError::field(
                "tuning.mpc_margin_rad",
                "finite, >= 0 and below theta_max_rad",
            ),
        )?;
        check(
            (1..=MAX_MPC_HORIZON_STEPS).contains(&self.tuning.mpc_horizon_steps),
            ConfigError::field("tuning.mpc_horizon_steps", "1 to 64 control steps"),
        )?;
        let bandwidth_ok = |w: f64| positive(w) && w * dt_s <= MAX_BANDWIDTH_STEP;
        check(
            bandwidth_ok(self.tuning.control_bandwidth_rad_s),
            ConfigError::field(
                "tuning.control_bandwidth_rad_s",
                "> 0 rad/s and at most 0.5 / dt_s",
            ),
        )?;
        check(
            bandwidth_ok(self.tuning.roll_bandwidth_rad_s),
            ConfigError::field(
                "tuning.roll_bandwidth_rad_s",
                "> 0 rad/s and at most 0.5 / dt_s",
            ),
        )?;
        let n2 = self
            .plane_normal_inertial
            .iter()
            .map(|x| x * x)
            .sum::<f64>();
        check(
            finite(&self.plane_normal_inertial) && abs(n2 - 1.0) <= UNIT_TOLERANCE,
            ConfigError::field("plane_normal_inertial", "a finite unit vector"),
        )?;
        check(
            self.beam2_azimuth_rad.is_none_or(|a| {
                a.is_finite()
                    && abs(a) >= MIN_BEAM2_ANGLE_RAD
                    && abs(a) <= core::f64::consts::PI - MIN_BEAM2_ANGLE_RAD
            }),
            ConfigError::field(
                "beam2_azimuth_rad",
                "finite, within [-pi, pi] rad, its sine at least 0.1 in size",
            ),
        )?;
        check(
            self.orbit_rate_rad_s.is_finite() && abs(self.orbit_rate_rad_s) <= MAX_ORBIT_RATE_RAD_S,
            ConfigError::field("orbit_rate_rad_s", "finite, at most 0.01 rad/s in size"),
        )?;
        check(
            finite(&self.disturbance_ff_nm)
                && self
                    .disturbance_ff_nm
                    .iter()
                    .all(|x| abs(*x) <= MAX_DISTURBANCE_FF_NM),
            ConfigError::field("disturbance_ff_nm", "finite, at most 0.01 N m per axis"),
        )?;
        check(
            positive(self.sigma_tilt_rad),
            ConfigError::field("sigma_tilt_rad", "finite and > 0 rad"),
        )?;
        check(
            positive(self.sigma_star_rad),
            ConfigError::field("sigma_star_rad", "finite and > 0 rad"),
        )
    }

    fn validate_estimator(&self) -> Result<(), ConfigError> {
        check(
            positive(self.sigma_accel_m_s2),
            ConfigError::field("sigma_accel_m_s2", "finite and > 0 m/s^2"),
        )?;
        check(
            positive(self.sigma_ang_accel_rad_s2),
            ConfigError::field("sigma_ang_accel_rad_s2", "finite and > 0 rad/s^2"),
        )?;
        check(
            positive(self.sigma_gyro_rad_s),
            ConfigError::field("sigma_gyro_rad_s", "finite and > 0 rad/s"),
        )?;
        check(
            thrust_noise_ok(self.thrust_noise_n, &self.thrusters),
            ConfigError::field("thrust_noise_n", THRUST_NOISE_RANGE),
        )?;
        if let FusionWeights::Fixed { s1_m, s2_m } = self.tuning.fusion {
            check(
                positive(s1_m) && positive(s2_m),
                ConfigError::field(
                    "tuning.fusion",
                    "fixed weights s1_m and s2_m finite and > 0 m",
                ),
            )?;
        }
        check(
            self.tuning.outlier_significance == 0.0
                || (self.tuning.outlier_significance > 0.0
                    && self.tuning.outlier_significance <= 0.5),
            ConfigError::field("tuning.outlier_significance", "0 (test off) or in (0, 0.5]"),
        )?;
        check(
            positive(self.tuning.prior_sigma_d_m) && self.tuning.prior_sigma_d_m <= 1.0,
            ConfigError::field("tuning.prior_sigma_d_m", "finite, > 0 and at most 1 m"),
        )?;
        check(
            self.tuning.accel_bias_walk_m_s2_rt_s.is_finite()
                && self.tuning.accel_bias_walk_m_s2_rt_s >= 0.0,
            ConfigError::field(
                "tuning.accel_bias_walk_m_s2_rt_s",
                "finite and >= 0 m/s^2/sqrt(s)",
            ),
        )?;
        check(
            (0.0..MAX_MISALIGNMENT_KNOWN_RAD)
                .contains(&self.tuning.thruster_misalignment_known_rad),
            ConfigError::field(
                "tuning.thruster_misalignment_known_rad",
                "finite, >= 0 and below 0.1 rad",
            ),
        )?;
        check(
            (0.0..MAX_SCALE_KNOWN).contains(&self.tuning.thruster_scale_known),
            ConfigError::field("tuning.thruster_scale_known", "finite, >= 0 and below 0.5"),
        )?;
        check(
            (0.0..1e-9).contains(&self.tuning.attitude_disturbance_walk_rad_s3_rt_s),
            ConfigError::field(
                "tuning.attitude_disturbance_walk_rad_s3_rt_s",
                "finite, >= 0 and below 1e-9 rad/s^3 per sqrt(s)",
            ),
        )?;
        self.validate_tuning_extras()?;
        check(
            self.role == Role::Secondary || self.tuning.estimate_every_steps >= 1,
            ConfigError::field(
                "tuning.estimate_every_steps",
                "at least 1 on the calibrating spacecraft",
            ),
        )
    }

    fn validate_tuning_extras(&self) -> Result<(), ConfigError> {
        let t = &self.tuning;
        let f = ConfigError::field;
        check(
            positive(t.plan_capability_share) && t.plan_capability_share <= 1.0,
            f("tuning.plan_capability_share", "in (0, 1]"),
        )?;
        check(
            t.mpc_tail_steps <= MAX_MPC_TAIL_STEPS,
            f("tuning.mpc_tail_steps", "0 to 160 control steps"),
        )?;
        check(
            positive(t.mpc_capture_rad_s),
            f("tuning.mpc_capture_rad_s", "finite and > 0 rad/s"),
        )?;
        check(
            positive(t.damping) && t.damping <= 2.0,
            f("tuning.damping", "finite, > 0 and at most 2"),
        )?;
        check(
            t.disturbance_walk_rad_s2.is_finite() && t.disturbance_walk_rad_s2 >= 0.0,
            f("tuning.disturbance_walk_rad_s2", "finite and >= 0 rad/s^2"),
        )?;
        check(
            positive(t.observer_torque_arm_m) && t.observer_torque_arm_m <= MAX_ARM_M,
            f(
                "tuning.observer_torque_arm_m",
                "finite, > 0 and at most 10 m",
            ),
        )?;
        check(
            (1..=MAX_OUTLIER_WINDOW).contains(&t.outlier_window),
            f("tuning.outlier_window", "1 to 256 results"),
        )?;
        check(
            t.outlier_min_samples >= 2 && t.outlier_min_samples <= t.outlier_window,
            f(
                "tuning.outlier_min_samples",
                "at least 2 and at most outlier_window",
            ),
        )?;
        for (name, v) in [
            ("tuning.prior_sigma_bias_m_s2", t.prior_sigma_bias_m_s2),
            ("tuning.prior_sigma_drift_m_s3", t.prior_sigma_drift_m_s3),
            ("tuning.paper_sigma_accel_m", t.paper_sigma_accel_m),
            ("tuning.paper_sigma_dyn_m", t.paper_sigma_dyn_m),
        ] {
            check(positive(v), f(name, "finite and > 0"))?;
        }
        for (name, v) in [
            ("tuning.process_noise_d_m2_s", t.process_noise_d_m2_s),
            ("tuning.min_net_force_n", t.min_net_force_n),
        ] {
            check(v.is_finite() && v >= 0.0, f(name, "finite and >= 0"))?;
        }
        check(
            (0.0..=1.0).contains(&t.thrust_noise_axis_fraction),
            f("tuning.thrust_noise_axis_fraction", "in [0, 1]"),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bits check against the float expression it replaces, at each
    /// limit, one representable value either side of it, both signs, and
    /// the specials.
    #[test]
    fn the_bits_check_rejects_what_the_float_check_rejected() {
        let limits = [
            MAX_SENSOR_RATE_RAD_S,
            MAX_SENSOR_ANG_ACCEL_RAD_S2,
            MAX_SENSOR_ACCEL_M_S2,
            MAX_SENSOR_TILT_RAD,
            0.0,
        ];
        for max in limits {
            let b = max.to_bits();
            let values = [
                max,
                f64::from_bits(b + 1),
                f64::from_bits(b.saturating_sub(1)),
                0.0,
                f64::MIN_POSITIVE,
                f64::from_bits(1),
                f64::MAX,
                f64::INFINITY,
                f64::NAN,
                f64::from_bits(0x7ff0_0000_0000_0001),
                f64::from_bits(0x7fff_ffff_ffff_ffff),
                0.5 * max,
                1e300,
            ];
            for x in values.iter().flat_map(|v| [*v, -*v]) {
                let want = x.is_finite() && abs(x) <= max;
                assert_eq!(within_bits(x, max), want, "{x:e} against {max:e}");
            }
            assert!(within_bits(max, max) && within_bits(-max, max));
            assert!(!within_bits(f64::from_bits(b + 1), max));
            assert!(!within_bits(-f64::from_bits(b + 1), max));
        }
    }
}
