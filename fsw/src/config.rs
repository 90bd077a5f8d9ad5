//! The configuration frame translated to the flight software's domain
//! types, in one place: the maneuver's and the estimator's configurations
//! are built field by field from the frame alone (no preset is overwritten),
//! and the excitation plan is fitted to the thrusters here.

use crate::estimation::EstimatorConfig;
use crate::maneuver::{Channel, ExcitationPlan, ManeuverConfig, Waveform};
use crate::onboard::OnboardError;
use protocol::{AxisExcitation, ConfigFrame, FloatType, Role};

/// The float type this flight software runs in.
pub fn float_type<T>() -> FloatType {
    if core::mem::size_of::<T>() == core::mem::size_of::<f32>() {
        FloatType::F32
    } else {
        FloatType::F64
    }
}

fn channel(a: &AxisExcitation, stop_s: f64) -> Channel {
    Channel {
        waveform: a.waveform,
        amplitude: a.amplitude,
        period_s: a.period_s,
        phase_rad: a.phase_rad,
        start_s: a.start_s,
        ramp_s: a.ramp_s,
        stop_s,
    }
}

/// The maneuver configuration a configuration frame asks for.
pub fn maneuver_config(c: &ConfigFrame) -> ManeuverConfig {
    let t = &c.tuning;
    let dt_s = c.dt_ns as f64 * 1e-9;
    let stop = t.excitation_end_s;
    let [ex, ey, ez] = &t.excitation;
    let [fx, fy, fz] = &t.force_excitation;
    ManeuverConfig {
        dt_s,
        inertia_kgm2: c.inertia_kg_m2,
        thrusters: c.thrusters.clone(),
        plan: ExcitationPlan {
            torque: [channel(ex, stop), channel(ey, stop), channel(ez, stop)],
            force: [channel(fx, stop), channel(fy, stop), channel(fz, stop)],
        },
        theta_max_rad: t.theta_max_rad,
        plane_normal_inertial: c.plane_normal_inertial,
        orbit_rate_rad_s: c.orbit_rate_rad_s,
        natural_freq_rad_s: [
            t.roll_bandwidth_rad_s,
            t.control_bandwidth_rad_s,
            t.control_bandwidth_rad_s,
        ],
        damping: t.damping,
        tilt_noise_rad: c.sigma_tilt_rad,
        star_noise_rad: c.sigma_star_rad,
        // Two thrusters of a couple on the assumed arm, each with the
        // per-thruster thrust noise, in quadrature.
        torque_noise_nm: c.sigma_thrust_n * core::f64::consts::SQRT_2 * t.observer_torque_arm_m,
        bias_walk_rad_s2: t.disturbance_walk_rad_s2,
        initial_disturbance_nm: c.disturbance_ff_nm,
        mpc_enabled: t.mpc_enabled,
        mpc_horizon_s: f64::from(t.mpc_horizon_steps) * dt_s,
        mpc_tail_s: f64::from(t.mpc_tail_steps) * dt_s,
        mpc_margin_rad: t.mpc_margin_rad,
        mpc_capture_rad_s: t.mpc_capture_rad_s,
        hold_only: c.role == Role::Secondary,
    }
}

/// The estimator configuration a configuration frame asks for.
pub fn estimator_config(c: &ConfigFrame) -> EstimatorConfig {
    let t = &c.tuning;
    let arm_m = c
        .thrusters
        .iter()
        .map(|t| libm::sqrt(t.r_m.iter().map(|x| x * x).sum::<f64>()))
        .fold(0.0_f64, f64::max);
    let significance = (t.outlier_significance > 0.0).then_some(t.outlier_significance);
    EstimatorConfig {
        inertia_kg_m2: c.inertia_kg_m2,
        mass_kg: c.mass_kg,
        sigma_accel_m_s2: c.sigma_accel_m_s2,
        sigma_ang_accel_rad_s2: c.sigma_ang_accel_rad_s2,
        sigma_gyro_rad_s: c.sigma_gyro_rad_s,
        sigma_thrust_n: c.sigma_thrust_n,
        thrust_noise_axis_fraction: t.thrust_noise_axis_fraction,
        thruster_arm_m: arm_m,
        omega_dot_source: t.omega_dot_source,
        dyn_omega_dot_source: t.dyn_omega_dot_source,
        per_sample_inversion: t.per_sample_inversion,
        fusion: t.fusion,
        gate_significance: significance,
        process_noise_d_m2_s: t.process_noise_d_m2_s,
        process_noise_bias_m2_s5: t.accel_bias_walk_m_s2_rt_s * t.accel_bias_walk_m_s2_rt_s,
        // With the test off, the gate is off; the buffered test (used only
        // by the per-sample inversion) keeps the paper's significance.
        outlier_significance: significance.unwrap_or(PAPER_OUTLIER_SIGNIFICANCE),
        outlier_window: usize::from(t.outlier_window),
        outlier_min_samples: usize::from(t.outlier_min_samples),
        initial_sigma_d_m: t.prior_sigma_d_m,
        initial_sigma_bias_m_s2: t.prior_sigma_bias_m_s2,
        initial_sigma_drift_m_s3: t.prior_sigma_drift_m_s3,
        min_net_force_n: t.min_net_force_n,
        paper_sigma_accel_m: t.paper_sigma_accel_m,
        paper_sigma_dyn_m: t.paper_sigma_dyn_m,
    }
}

/// Significance of the paper's buffered outlier test (eq. 57) when the
/// innovation gate is off.
pub const PAPER_OUTLIER_SIGNIFICANCE: f64 = 0.01;

/// First refuses a layout that cannot hold the attitude ([`check_authority`]).
/// Then scales the excitation plan so that its peak wrench, in every sign
/// combination of the axes, is within `share` (the tuning's `plan_capability_share`) of what the
/// thrusters can make. The MPC predicts the motion the plan commands; a
/// plan the allocator has to cut is a plan the MPC mispredicts, and the cone
/// breaks (measured: a coning plan at 0.8 s that asked for 8e-4 N m of
/// pitch ran 13 nrad out of a 10 nrad cone). The feasible wrenches are a
/// convex polytope, so checking the corners of the plan's peak box is
/// enough. Returns the scale applied (1 when the plan fits).
pub fn fit_plan_to_thrusters(m: &mut ManeuverConfig, share: f64) -> Result<f64, OnboardError> {
    let alloc = crate::maneuver::Allocator::<f64>::new(&m.thrusters)
        .map_err(|_| OnboardError::BadConfig("thrusters: not a usable layout"))?;
    check_authority(&alloc)?;
    if m.hold_only {
        return Ok(1.0);
    }
    let peak = |c: &Channel| {
        if c.waveform == Waveform::Off {
            0.0
        } else {
            libm::fabs(c.amplitude)
        }
    };
    let tau = m.plan.torque.each_ref().map(peak);
    let force = m.plan.force.each_ref().map(peak);
    let mut worst = f64::INFINITY;
    for corner in 0u32..64 {
        let sign = |bit: u32| if corner & (1 << bit) == 0 { 1.0 } else { -1.0 };
        let t = nalgebra::Vector3::new(sign(0) * tau[0], sign(1) * tau[1], sign(2) * tau[2]);
        let f = nalgebra::Vector3::new(sign(3) * force[0], sign(4) * force[1], sign(5) * force[2]);
        let a = alloc
            .allocate(&f, &t)
            .map_err(|_| OnboardError::BadConfig("excitation plan not allocatable"))?;
        worst = worst.min(a.scale);
    }
    let scale = (share * worst).min(1.0);
    if scale < 1.0 {
        for ch in m.plan.torque.iter_mut().chain(m.plan.force.iter_mut()) {
            ch.amplitude *= scale;
        }
    }
    Ok(scale)
}

/// Torque the attitude loop must be able to make about every body axis in
/// both signs without saturating, N m: a layout that cannot is refused at
/// configuration rather than failing every step later.
pub const MIN_HOLD_TORQUE_NM: f64 = 1e-6;

/// Refuse a layout that cannot hold the attitude: the thrusters push only
/// one way, so a layout may make +tau about an axis and not -tau.
pub fn check_authority(alloc: &crate::maneuver::Allocator<f64>) -> Result<(), OnboardError> {
    let zero = nalgebra::Vector3::zeros();
    for k in 0..6 {
        let mut t = nalgebra::Vector3::<f64>::zeros();
        if let Some(v) = t.get_mut(k % 3) {
            *v = if k < 3 {
                MIN_HOLD_TORQUE_NM
            } else {
                -MIN_HOLD_TORQUE_NM
            };
        }
        let ok = alloc.allocate(&zero, &t).is_ok_and(|a| a.scale >= 1.0);
        if !ok {
            return Err(OnboardError::BadConfig(
                "thrusters: cannot make a torque about every body axis in both signs",
            ));
        }
    }
    Ok(())
}
