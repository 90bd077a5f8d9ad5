//! Building the maneuver from its configuration: the checks, the
//! observer design and the capture bandwidths the thrusters can give
//! ([`prepare`]); `Maneuver::from_prepared` composes the jobs' states
//! from what it found.

use nalgebra::{Matrix3, RealField, Vector3};

use super::allocation::Allocator;
use super::control::{steady_kalman_gain, AxisLoop};
use super::excitation::ExcitationPlan;
use super::fdir;
use super::interface::{ManeuverConfig, ManeuverError};
use super::mpc::{MAX_HORIZON, MAX_TAIL};
use crate::math::{all_finite, lit};

/// What [`prepare`] found: the parts of a maneuver whose building can
/// fail.
#[derive(Debug)]
pub(crate) struct Prepared<T: RealField + Copy> {
    pub(super) h: usize,
    pub(super) tl: usize,
    pub(super) jf: Matrix3<f64>,
    pub(super) jf_inv: Matrix3<f64>,
    pub(super) nn: f64,
    pub(super) alloc: Allocator<T>,
    pub(super) monitor: fdir::ThrusterMonitor<T>,
    pub(super) axes: [AxisLoop<T>; 3],
    pub(super) capture: [f64; 2],
    pub(super) capture_roll: f64,
}

/// Everything of `Maneuver::new` that can fail; `Maneuver::from_prepared`
/// cannot. Apart, so that a caller can build the maneuver where it
/// stays: a `?` in the same expression made the whole maneuver (8 KB in
/// f32) a temporary on the configuration's stack.
pub(super) fn prepare<T: RealField + Copy>(
    cfg: &ManeuverConfig,
) -> Result<Prepared<T>, ManeuverError> {
    check_config(cfg)?;
    let (h, tl) = mpc_steps(cfg)?;
    let jf = inertia_f64(cfg);
    let jf_inv = jf.try_inverse().ok_or(ManeuverError::SingularInertia)?;
    let n = Vector3::from(cfg.plane_normal_inertial);
    let nn = n.norm();
    if nn <= 0.0 {
        return Err(ManeuverError::BadConfig);
    }
    let alloc = Allocator::new(&cfg.thrusters)?;
    let monitor =
        fdir::ThrusterMonitor::new(&cfg.monitor, &alloc).ok_or(ManeuverError::BadConfig)?;
    let axes = axis_loops(cfg, &jf, &jf_inv)?;
    let [capture_roll, capture_y, capture_z] = capture_rates(cfg, &jf)?;
    let capture = [capture_y, capture_z];
    Ok(Prepared {
        h,
        tl,
        jf,
        jf_inv,
        nn,
        alloc,
        monitor,
        axes,
        capture,
        capture_roll,
    })
}

/// Share of an axis' pure-couple authority the capture may ask for; the
/// rest is left to the feedback.
const CAPTURE_AUTHORITY_SHARE: f64 = 0.8;

/// The capture bandwidth of pitch and yaw the thrusters can give. The
/// MPC's stop tail assumes that a dropped excitation reference is
/// captured with `-ws^2 theta_ref - 2 ws omega_ref`; from the worst
/// reference the plan can leave inside the cone (`rho`, and the peak
/// reference rate of the shapes running together, flown inside it) that
/// must stay within the axis' authority, so `ws^2 rho + 2 ws omega_max
/// <= share * authority` caps `ws`. A stop check that assumed more
/// capture than the thrusters make would accept plans it cannot stop.
// One allocator for the three axes: one per axis cost 0.5 KB more of
// the configuring stack on the target (f32).
fn capture_rates(cfg: &ManeuverConfig, jf: &Matrix3<f64>) -> Result<[f64; 3], ManeuverError> {
    let alloc = Allocator::<f64>::new(&cfg.thrusters)?;
    let rho = cfg.theta_max_rad - cfg.mpc_margin_rad;
    let roll = match beam2_trig(cfg) {
        Some(trig) => capture_rate(cfg, jf, &alloc, 0, roll_cone_rad(rho, trig))?,
        None => cfg.mpc_capture_rad_s,
    };
    Ok([
        roll,
        capture_rate(cfg, jf, &alloc, 1, rho)?,
        capture_rate(cfg, jf, &alloc, 2, rho)?,
    ])
}

fn capture_rate(
    cfg: &ManeuverConfig,
    jf: &Matrix3<f64>,
    alloc: &Allocator<f64>,
    axis: usize,
    rho: f64,
) -> Result<f64, ManeuverError> {
    let jkk = jf.get((axis, axis)).copied().unwrap_or(f64::NAN);
    let omega_max = peak_reference_rate(&cfg.plan, axis, jkk, rho);
    let authority = couple_authority_nm(alloc, axis)? / jkk;
    let a = CAPTURE_AUTHORITY_SHARE * authority;
    let ws = (libm::sqrt(omega_max * omega_max + rho * a) - omega_max) / rho;
    if !(ws.is_finite() && ws > 0.0) {
        return Err(ManeuverError::BadConfig);
    }
    Ok(cfg.mpc_capture_rad_s.min(ws))
}

/// `cos a`, `sin a` of the second telescope, if there is one.
pub(super) fn beam2_trig(cfg: &ManeuverConfig) -> Option<(f64, f64)> {
    cfg.beam2_azimuth_rad.map(|a| (libm::cos(a), libm::sin(a)))
}

/// How far roll can be off the LOS with both beams inside `rho`: beam
/// 2 is tilted by `-sin a theta_x + cos a theta_y` with `|theta_y| <=
/// rho`, so `|theta_x| <= rho (1 + |cos a|) / |sin a|`, rad.
fn roll_cone_rad(rho: f64, (cos_a, sin_a): (f64, f64)) -> f64 {
    rho * (1.0 + libm::fabs(cos_a)) / libm::fabs(sin_a)
}

/// The largest sum of the shapes' reference-rate bounds on `axis` over
/// the sets of shapes that run together (the set only grows at a start,
/// so the starts cover them all), rad/s.
fn peak_reference_rate(plan: &ExcitationPlan, axis: usize, j_kg_m2: f64, rho: f64) -> f64 {
    plan.shapes()
        .map(|(_, at)| {
            plan.shapes()
                .filter(|(k, ch)| *k == axis && ch.is_active(at.start_s))
                .map(|(_, ch)| ch.peak_rate_bound_rad_s(j_kg_m2, rho))
                .sum::<f64>()
        })
        .fold(0.0, f64::max)
}

/// The largest pure couple about body `axis` in both signs, N m, by
/// bisection on its size (the allocator's own answer beyond capability
/// is a lower bound, not the largest).
fn couple_authority_nm(alloc: &Allocator<f64>, axis: usize) -> Result<f64, ManeuverError> {
    let mut worst = f64::INFINITY;
    for sign in [1.0, -1.0] {
        let torque = |size: f64| {
            let mut t = Vector3::zeros();
            if let Some(v) = t.get_mut(axis) {
                *v = sign * size;
            }
            t
        };
        // Start from what the allocator finds for a far larger probe.
        let probe = alloc.allocate(&Vector3::zeros(), &torque(10.0))?;
        let (mut lo, mut hi) = (probe.scale * 10.0, 10.0_f64);
        hi = hi.min(4.0 * lo.max(f64::MIN_POSITIVE));
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if alloc.fits(&Vector3::zeros(), &torque(mid))? {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        worst = worst.min(lo);
    }
    Ok(worst)
}

/// Everything the maneuver divides by or takes a root of must be finite
/// and positive, and the noise margin must leave some cone to fly in:
/// checked once here so that no step can meet a NaN from the configuration.
fn check_config(cfg: &ManeuverConfig) -> Result<(), ManeuverError> {
    let scalars = [
        cfg.dt_s,
        cfg.theta_max_rad,
        cfg.orbit_rate_rad_s,
        cfg.damping,
        cfg.tilt_noise_rad,
        cfg.star_noise_rad,
        cfg.torque_noise_nm,
        cfg.bias_walk_rad_s2,
        cfg.mpc_horizon_s,
        cfg.mpc_tail_s,
        cfg.mpc_margin_rad,
        cfg.mpc_capture_rad_s,
    ];
    let positive = [
        cfg.dt_s,
        cfg.theta_max_rad,
        cfg.damping,
        cfg.tilt_noise_rad,
        cfg.star_noise_rad,
        cfg.mpc_capture_rad_s,
    ];
    if !all_finite(&scalars)
        || positive.iter().any(|v| *v <= 0.0)
        || !cfg
            .natural_freq_rad_s
            .iter()
            .all(|v| v.is_finite() && *v > 0.0)
        || !cfg.inertia_kg_m2.iter().flatten().all(|v| v.is_finite())
        || !all_finite(&cfg.plane_normal_inertial)
        || !all_finite(&cfg.initial_disturbance_nm)
        || !cfg.plan.is_valid()
        || cfg.mpc_margin_rad < 0.0
        || cfg.mpc_margin_rad >= cfg.theta_max_rad
        || cfg.torque_noise_nm <= 0.0
        || cfg.bias_walk_rad_s2 < 0.0
        || cfg
            .beam2_azimuth_rad
            .is_some_and(|a| !(a.is_finite() && libm::fabs(libm::sin(a)) >= 0.1))
    {
        return Err(ManeuverError::BadConfig);
    }
    Ok(())
}

/// The MPC horizon and stop tail in control steps: the guard's buffers are
/// sized at compile time, so a configuration asking for more is refused
/// rather than truncated.
fn mpc_steps(cfg: &ManeuverConfig) -> Result<(usize, usize), ManeuverError> {
    let steps = |s: f64| libm::round(s / cfg.dt_s);
    let (h, tl) = (steps(cfg.mpc_horizon_s), steps(cfg.mpc_tail_s));
    if !(0.0..=MAX_HORIZON as f64).contains(&h) || !(0.0..=MAX_TAIL as f64).contains(&tl) {
        return Err(ManeuverError::BadConfig);
    }
    Ok((h as usize, tl as usize))
}

/// The inertia in f64: the observer design and the inverse are done at
/// full precision whatever the flight width.
fn inertia_f64(cfg: &ManeuverConfig) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| {
        cfg.inertia_kg_m2
            .get(r)
            .and_then(|row| row.get(c))
            .copied()
            .unwrap_or(f64::NAN)
    })
}

/// One loop per axis (roll, pitch, yaw): each observer is designed for its
/// own sensor (star tracker on roll, tilt on pitch and yaw) and its own
/// inertia, and the integral action starts from the modelled disturbance
/// so that it does not have to converge to it in flight. With a second
/// telescope roll's sensor is the two tilts ([`control::roll_from_tilts_rad`]),
/// whose noise is `sigma_tilt sqrt(1 + cos^2 a) / |sin a|` (0.65 nrad at
/// 60 deg for 0.5 nrad tilts, against the star tracker's 5 urad).
fn axis_loops<T: RealField + Copy>(
    cfg: &ManeuverConfig,
    jf: &Matrix3<f64>,
    jf_inv: &Matrix3<f64>,
) -> Result<[AxisLoop<T>; 3], ManeuverError> {
    let roll_noise_rad = match beam2_trig(cfg) {
        Some((cos_a, sin_a)) => {
            cfg.tilt_noise_rad * libm::sqrt(1.0 + cos_a * cos_a) / libm::fabs(sin_a)
        }
        None => cfg.star_noise_rad,
    };
    let meas = [roll_noise_rad, cfg.tilt_noise_rad, cfg.tilt_noise_rad];
    let mut axes = [AxisLoop::new([0.0; 3], 1.0, 1.0, cfg.dt_s); 3];
    for (k, ax) in axes.iter_mut().enumerate() {
        let jkk = jf.get((k, k)).copied().unwrap_or(f64::NAN);
        if jkk.is_nan() || jkk <= 0.0 {
            return Err(ManeuverError::BadConfig);
        }
        let sigma_a = cfg.torque_noise_nm / jkk;
        let m = meas.get(k).copied().unwrap_or(f64::NAN);
        let g = steady_kalman_gain(cfg.dt_s, sigma_a, cfg.bias_walk_rad_s2, m)
            .ok_or(ManeuverError::ObserverDesign)?;
        let wn = cfg.natural_freq_rad_s.get(k).copied().unwrap_or(f64::NAN);
        *ax = AxisLoop::new(g, wn, cfg.damping, cfg.dt_s);
    }
    let b0 = jf_inv * Vector3::from(cfg.initial_disturbance_nm);
    for (ax, b) in axes.iter_mut().zip(b0.iter()) {
        ax.bias = lit(*b);
    }
    Ok(axes)
}
