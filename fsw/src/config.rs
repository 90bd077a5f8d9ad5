//! The configuration frame translated to the flight software's domain
//! types, in one place: the maneuver's and the estimator's configurations
//! are built field by field from the frame alone (no preset is overwritten),
//! and the excitation plan is fitted to the thrusters here.

use crate::estimation::EstimatorConfig;
use crate::maneuver::excitation::{Window, MAX_WINDOWS};
use crate::maneuver::{Channel, ExcitationPlan, ManeuverConfig, Waveform};
use protocol::{AxisExcitation, ConfigFrame, ExcitationWindow, FloatType, Role};

/// Why a configuration that is in range cannot be flown (what named). Its
/// own type, so that this module depends on nothing that depends on it;
/// the onboard loop reports it as `OnboardError::BadConfig`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnflyableConfig(pub &'static str);

impl core::fmt::Display for UnflyableConfig {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "configuration cannot be flown: {}", self.0)
    }
}

impl core::error::Error for UnflyableConfig {}

impl Default for EstimatorConfig {
    /// The paper's spacecraft and tuning (the preset
    /// `protocol::ConfigFrame::paper`), as the flight software translates it.
    fn default() -> Self {
        estimator_config(&ConfigFrame::paper(Role::Primary))
    }
}

impl ManeuverConfig {
    /// The paper scenario with the default layout, J = diag(1020, 1823,
    /// 1018), 10 Hz, plane normal +Z inertial, and the given plan.
    pub fn paper(plan: ExcitationPlan) -> Self {
        let frame = ConfigFrame::paper(Role::Primary);
        Self {
            plan,
            ..maneuver_config(&frame)
        }
    }
}

/// The float type this flight software runs in.
pub fn float_type<T>() -> FloatType {
    if core::mem::size_of::<T>() == core::mem::size_of::<f32>() {
        FloatType::F32
    } else {
        FloatType::F64
    }
}

/// A channel shape in whole periods: the span from the start to the stop
/// (the earlier of its own and the excitation's end) is cut to a whole
/// number of periods, and the ramp at each end is `ramp_periods` periods,
/// at most half the span. A ramp over whole periods leaves no rate
/// behind (docs/design.md, "Excitation windows"); a ramp over a fraction of
/// one leaves a drift the MPC then has to fight.
fn whole_period_shape(
    waveform: Waveform,
    amplitude: f64,
    period_s: f64,
    phase_rad: f64,
    start_s: f64,
    stop_s: f64,
    ramp_periods: f64,
) -> Channel {
    if waveform == Waveform::Off || period_s.is_nan() || period_s <= 0.0 {
        return Channel::OFF;
    }
    let (stop_s, ramp_periods) = if stop_s.is_finite() {
        let periods = libm::floor((stop_s - start_s) / period_s + 1e-9).max(0.0);
        (
            start_s + periods * period_s,
            ramp_periods.min(libm::floor(periods * 0.5)),
        )
    } else {
        (stop_s, ramp_periods)
    };
    Channel {
        waveform,
        amplitude,
        period_s,
        phase_rad,
        start_s,
        ramp_s: ramp_periods * period_s,
        stop_s,
    }
}

/// A fixed channel: its ramp in seconds rounded up to whole periods, its
/// stop at the excitation's end.
fn channel(a: &AxisExcitation, end_s: f64) -> Channel {
    let periods = if a.period_s > 0.0 {
        libm::ceil(a.ramp_s / a.period_s - 1e-9).max(0.0)
    } else {
        0.0
    };
    whole_period_shape(
        a.waveform,
        a.amplitude,
        a.period_s,
        a.phase_rad,
        a.start_s,
        end_s,
        periods,
    )
}

/// A window of the designed maneuver.
fn window(w: &ExcitationWindow, end_s: f64) -> Window {
    Window {
        target: w.channel.index(),
        shape: whole_period_shape(
            w.waveform,
            w.amplitude,
            w.period_s,
            w.phase_rad,
            w.start_s,
            w.stop_s.min(end_s),
            f64::from(w.ramp_periods),
        ),
        noise_weights: w.noise_weights,
    }
}

/// The maneuver configuration a configuration frame asks for.
pub fn maneuver_config(c: &ConfigFrame) -> ManeuverConfig {
    let t = &c.tuning;
    let dt_s = c.dt_ns as f64 * 1e-9;
    let stop = t.excitation_end_s;
    let [ex, ey, ez] = &t.excitation;
    let [fx, fy, fz] = &t.force_excitation;
    let mut windows = [Window::OFF; MAX_WINDOWS];
    for (slot, w) in windows.iter_mut().zip(t.windows.iter()) {
        *slot = window(w, stop);
    }
    ManeuverConfig {
        dt_s,
        inertia_kg_m2: c.inertia_kg_m2,
        thrusters: c.thrusters.clone(),
        plan: ExcitationPlan {
            torque: [channel(ex, stop), channel(ey, stop), channel(ez, stop)],
            force: [channel(fx, stop), channel(fy, stop), channel(fz, stop)],
            windows,
        },
        theta_max_rad: t.theta_max_rad,
        plane_normal_inertial: c.plane_normal_inertial,
        orbit_rate_rad_s: c.orbit_rate_rad_s,
        // With a second telescope roll tilts a beam and is measured at the
        // tilts' nrad noise, so it closes like pitch and yaw.
        natural_freq_rad_s: [
            if c.beam2_azimuth_rad.is_some() {
                t.control_bandwidth_rad_s
            } else {
                t.roll_bandwidth_rad_s
            },
            t.control_bandwidth_rad_s,
            t.control_bandwidth_rad_s,
        ],
        damping: t.damping,
        tilt_noise_rad: c.sigma_tilt_rad,
        star_noise_rad: c.sigma_star_rad,
        gyro_noise_rad_s: c.sigma_gyro_rad_s,
        // Two thrusters of a couple on the assumed arm, each with the
        // per-thruster thrust noise, in quadrature.
        torque_noise_nm: c.thrust_noise_n * core::f64::consts::SQRT_2 * t.observer_torque_arm_m,
        bias_walk_rad_s2: t.disturbance_walk_rad_s2,
        initial_disturbance_nm: c.disturbance_ff_nm,
        mpc_enabled: t.mpc_enabled,
        mpc_horizon_s: f64::from(t.mpc_horizon_steps) * dt_s,
        mpc_tail_s: f64::from(t.mpc_tail_steps) * dt_s,
        mpc_margin_rad: t.mpc_margin_rad,
        guard_tube: t.guard_tube,
        mpc_capture_rad_s: t.mpc_capture_rad_s,
        hold_only: c.role == Role::Secondary,
        monitor: crate::maneuver::fdir::MonitorConfig {
            dt_s,
            mass_kg: c.mass_kg,
            thrust_noise_n: c.thrust_noise_n,
            accel_noise_m_s2: c.sigma_accel_m_s2,
            scale_sigma: t.thruster_scale_known,
            misalignment_rad: t.thruster_misalignment_known_rad,
            tilt_noise_rad: c.sigma_tilt_rad,
        },
        beam2_azimuth_rad: c.beam2_azimuth_rad,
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
        thrust_noise_n: c.thrust_noise_n,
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
        thruster_dirs: per_thruster(c, |t| t.dir),
        thruster_pos_m: per_thruster(c, |t| t.r_m),
        n_thrusters: c.thrusters.len(),
        sigma_tilt_rad: c.sigma_tilt_rad,
        attitude_disturbance_walk_rad_s3_rt_s: t.attitude_disturbance_walk_rad_s3_rt_s,
        thruster_misalignment_known_rad: t.thruster_misalignment_known_rad,
        thruster_scale_known: t.thruster_scale_known,
        paper_sigma_accel_m: t.paper_sigma_accel_m,
        paper_sigma_dyn_m: t.paper_sigma_dyn_m,
        beam2_azimuth_rad: c.beam2_azimuth_rad,
    }
}

/// One vector per thruster of the layout, zero beyond it.
fn per_thruster(
    c: &ConfigFrame,
    f: impl Fn(&protocol::ThrusterSpec) -> [f64; 3],
) -> [[f64; 3]; protocol::MAX_THRUSTERS] {
    let mut out = [[0.0; 3]; protocol::MAX_THRUSTERS];
    for (o, t) in out.iter_mut().zip(c.thrusters.iter()) {
        *o = f(t);
    }
    out
}

/// Significance of the paper's buffered outlier test (eq. 57) when the
/// innovation gate is off.
pub const PAPER_OUTLIER_SIGNIFICANCE: f64 = 0.01;

/// First refuses a layout that cannot hold the attitude ([`check_authority`]).
/// Then scales the excitation plan so that its peak wrench, in every sign
/// combination of the channels running together, is within `share` (the
/// tuning's `plan_capability_share`) of what the thrusters can make; a plan
/// that fits is left whole. The MPC predicts the motion the plan commands;
/// a plan the allocator has to cut is a plan the MPC mispredicts, and the
/// cone breaks (measured: a coning plan at 0.8 s that asked for 8e-4 N m
/// of pitch ran 13 nrad out of a 10 nrad cone). The feasible wrenches are
/// a convex polytope, so checking the corners of the peak box is enough;
/// the set of shapes running only grows at a start, so the peak boxes at
/// the starts cover the whole plan. Returns the scale applied (1 when the
/// plan fits).
pub fn fit_plan_to_thrusters(m: &mut ManeuverConfig, share: f64) -> Result<f64, UnflyableConfig> {
    let alloc = crate::maneuver::Allocator::<f64>::new(&m.thrusters)
        .map_err(|_| UnflyableConfig("thrusters: not a usable layout"))?;
    check_authority(&alloc)?;
    if m.hold_only {
        return Ok(1.0);
    }
    let mut worst = 1.0_f64;
    let mut seen: heapless::Vec<u32, { 6 + MAX_WINDOWS }> = heapless::Vec::new();
    for (_, start) in m.plan.shapes() {
        let t = start.start_s;
        let mut active = 0u32;
        let mut peak = [0.0_f64; 6];
        for (i, (k, ch)) in m.plan.shapes().enumerate() {
            if ch.is_active(t) {
                active |= 1 << i;
                if let Some(p) = peak.get_mut(k) {
                    *p += libm::fabs(ch.amplitude);
                }
            }
        }
        if active == 0 || seen.contains(&active) {
            continue;
        }
        let _ = seen.push(active);
        worst = worst.min(corner_scale(&alloc, &peak, share)?);
    }
    if worst < 1.0 {
        for (_, ch) in m.plan.shapes_mut() {
            ch.amplitude *= worst;
        }
    }
    Ok(worst)
}

/// The largest scale of the peak box `peak` (torque N m, force N) whose
/// every corner is within `share` of the thrusters' capability.
///
/// The same answer as allocating all 64 sign combinations in full, for
/// less: a channel with no peak has no sign to flip (its two corners are
/// the same wrench), so only the corners of the channels with a peak are
/// tried, and a corner is first asked only whether it fits (phase 1 of the
/// simplex), which makes its scale 1; the full allocation, with its
/// bisection towards the largest feasible fraction, runs only for a corner
/// that does not. The one difference: a corner that fits but whose
/// minimum-thrust solve would have run out of its iteration budget no
/// longer refuses the plan.
fn corner_scale(
    alloc: &crate::maneuver::Allocator<f64>,
    peak: &[f64; 6],
    share: f64,
) -> Result<f64, UnflyableConfig> {
    let refused = |_| UnflyableConfig("excitation plan not allocatable");
    let p = |i: usize| peak.get(i).copied().unwrap_or(0.0) / share;
    let signed: u32 = (0..6).filter(|&i| p(i) != 0.0).map(|i| 1 << i).sum();
    let mut worst = 1.0_f64;
    for corner in (0u32..64).filter(|c| c & !signed == 0) {
        let sign = |bit: u32| if corner & (1 << bit) == 0 { 1.0 } else { -1.0 };
        let t = nalgebra::Vector3::new(sign(0) * p(0), sign(1) * p(1), sign(2) * p(2));
        let f = nalgebra::Vector3::new(sign(3) * p(3), sign(4) * p(4), sign(5) * p(5));
        if alloc.fits(&f, &t).map_err(refused)? {
            continue;
        }
        worst = worst.min(alloc.allocate(&f, &t).map_err(refused)?.scale);
    }
    Ok(worst)
}

/// Torque the attitude loop must be able to make about every body axis in
/// both signs without saturating, N m: a layout that cannot is refused at
/// configuration rather than failing every step later.
pub const MIN_HOLD_TORQUE_NM: f64 = 1e-6;

/// Refuse a layout that cannot hold the attitude: the thrusters push only
/// one way, so a layout may make +tau about an axis and not -tau.
pub fn check_authority(alloc: &crate::maneuver::Allocator<f64>) -> Result<(), UnflyableConfig> {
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
        let ok = alloc.fits(&zero, &t).unwrap_or(false);
        if !ok {
            return Err(UnflyableConfig(
                "thrusters: cannot make a torque about every body axis in both signs",
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maneuver::Allocator;

    /// The plan fit as it was: every one of the 64 corners allocated in
    /// full.
    fn corner_scale_all_64(alloc: &Allocator<f64>, peak: &[f64; 6], share: f64) -> Option<f64> {
        let mut worst = 1.0_f64;
        let p = |i: usize| peak.get(i).copied().unwrap_or(0.0) / share;
        for corner in 0u32..64 {
            let sign = |bit: u32| if corner & (1 << bit) == 0 { 1.0 } else { -1.0 };
            let t = nalgebra::Vector3::new(sign(0) * p(0), sign(1) * p(1), sign(2) * p(2));
            let f = nalgebra::Vector3::new(sign(3) * p(3), sign(4) * p(4), sign(5) * p(5));
            worst = worst.min(alloc.allocate(&f, &t).ok()?.scale);
        }
        Some(worst)
    }

    /// The corners tried only where a channel has a peak, and allocated in
    /// full only where they do not fit, give the scale of all 64 allocated
    /// in full, to the bit: peak boxes that fit and that do not, with
    /// channels off, on the paper's layout.
    #[test]
    fn the_plan_fit_gives_the_scale_of_all_64_corners_allocated() {
        let frame = ConfigFrame::paper(Role::Primary);
        let alloc = Allocator::<f64>::new(&frame.thrusters);
        assert!(alloc.is_ok());
        let Ok(alloc) = alloc else { return };
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut fitted, mut cut) = (0, 0);
        for _ in 0..200 {
            let mut peak = [0.0; 6];
            for (i, v) in peak.iter_mut().enumerate() {
                if next() < 0.4 {
                    continue;
                }
                // Torques up to 2e-3 N m, forces up to 2e-4 N: some boxes
                // within the layout's capability, some beyond it.
                let top = if i < 3 { 2e-3 } else { 2e-4 };
                *v = top * libm::pow(10.0, -3.0 * next());
            }
            let share = 0.5 + 0.5 * next();
            let old = corner_scale_all_64(&alloc, &peak, share);
            let new = corner_scale(&alloc, &peak, share).ok();
            assert_eq!(
                old.map(f64::to_bits),
                new.map(f64::to_bits),
                "{peak:?} {share}"
            );
            match new {
                Some(s) if s < 1.0 => cut += 1,
                Some(_) => fitted += 1,
                None => {}
            }
        }
        assert!(fitted > 20 && cut > 20, "fitted {fitted}, cut {cut}");
    }
}
