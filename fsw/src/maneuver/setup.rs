//! Building the maneuver from its configuration: the checks, the
//! observer design and the capture bandwidths the thrusters can give
//! ([`prepare`]); `Maneuver::from_prepared` composes the jobs' states
//! from what it found.

use nalgebra::{Matrix3, RealField, Vector3};

use super::allocation::Allocator;
use super::control::{steady_kalman_gain, AxisLoop};
use super::couples::Couples;
use super::excitation::ExcitationPlan;
use super::fdir;
use super::guard::misallocation::Misallocation;
use super::interface::{ManeuverConfig, ManeuverError};
use super::mpc::{MAX_HORIZON, MAX_TAIL};
use super::observers::{axis_noises, AxisNoise};
use super::tube::{guard_inv_radii, TUBE_STEPS};
use crate::math::{all_finite, lit, to_f64};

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
    pub(super) couples: Couples<T>,
    pub(super) monitor: fdir::ThrusterMonitor<T>,
    pub(super) axes: [AxisLoop<T>; 3],
    pub(super) capture: [f64; 2],
    pub(super) capture_roll: f64,
    /// The guard's inverse radius per predicted step (the tube), `None`
    /// with the tube off.
    pub(super) inv_radius: Option<[f64; TUBE_STEPS]>,
    /// Each axis' noise model for the covariance it carries through a
    /// sensor dropout.
    pub(super) noise: [AxisNoise<f64>; 3],
    /// The guard's allocation-error term, `None` with thrusters known
    /// well enough (`guard/misallocation.rs`).
    pub(super) misalloc: Option<Misallocation<T>>,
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
    let couples = Couples::new(&alloc)?;
    let monitor =
        fdir::ThrusterMonitor::new(&cfg.monitor, &alloc).ok_or(ManeuverError::BadConfig)?;
    let axes = axis_loops(cfg, &jf, &jf_inv)?;
    let sigma_alpha =
        [0, 1, 2].map(|k| cfg.torque_noise_nm / jf.get((k, k)).copied().unwrap_or(f64::NAN));
    let noise = axis_noises(
        cfg.dt_s,
        sigma_alpha,
        cfg.bias_walk_rad_s2,
        sensor_noise_rad(cfg),
    )
    .ok_or(ManeuverError::ObserverDesign)?;
    let [capture_roll, capture_y, capture_z] = capture_rates(cfg, &jf, &alloc)?;
    let capture = [capture_y, capture_z];
    // Off, the tube is not computed at all: the configuration then does
    // (and can fail on) exactly what it did before the tube.
    let inv_radius = if cfg.guard_tube {
        let j_diag = [0, 1, 2].map(|k| jf.get((k, k)).copied().unwrap_or(f64::NAN));
        let radii = guard_inv_radii(cfg, j_diag, sensor_noise_rad(cfg), beam2_trig(cfg));
        Some(radii.ok_or(ManeuverError::ObserverDesign)?)
    } else {
        None
    };
    let j_diag = [0, 1, 2].map(|k| jf.get((k, k)).copied().unwrap_or(f64::NAN));
    let post_bias = [0, 1, 2].map(|k| noise.get(k).map_or(f64::INFINITY, |n| n.post.m33));
    let misalloc = Misallocation::new(cfg, &alloc, j_diag, post_bias, sensor_noise_rad(cfg));
    Ok(Prepared {
        misalloc,
        h,
        tl,
        jf,
        jf_inv,
        nn,
        alloc,
        couples,
        monitor,
        axes,
        capture,
        capture_roll,
        inv_radius,
        noise,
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
///
/// The authority is searched with the maneuver's own allocator, in the
/// flight width: the f32 firmware then links no f64 simplex for it, and
/// its 160 probes (pitch and yaw, both signs, 40 halvings) in soft double
/// were 84 M of the 106 M instructions of a configuration. f64 is the
/// same computation as before (the same layout gives the same allocator).
fn capture_rates<T: RealField + Copy>(
    cfg: &ManeuverConfig,
    jf: &Matrix3<f64>,
    alloc: &Allocator<T>,
) -> Result<[f64; 3], ManeuverError> {
    let rho = cfg.theta_max_rad - cfg.mpc_margin_rad;
    let roll = match beam2_trig(cfg) {
        Some(trig) => capture_rate(cfg, jf, alloc, 0, roll_cone_rad(rho, trig))?,
        None => cfg.mpc_capture_rad_s,
    };
    Ok([
        roll,
        capture_rate(cfg, jf, alloc, 1, rho)?,
        capture_rate(cfg, jf, alloc, 2, rho)?,
    ])
}

fn capture_rate<T: RealField + Copy>(
    cfg: &ManeuverConfig,
    jf: &Matrix3<f64>,
    alloc: &Allocator<T>,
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
/// is a lower bound, not the largest). In f32 the halvings stop where no
/// float is left between the bounds (after about 24 of the 40; f64 never
/// gets there: its 40 halvings of `[lo, 4 lo]` leave about 2^-38 lo,
/// some 2^14 ulps).
fn couple_authority_nm<T: RealField + Copy>(
    alloc: &Allocator<T>,
    axis: usize,
) -> Result<f64, ManeuverError> {
    let ten_nm = lit::<T>(10.0);
    let mut worst = f64::INFINITY;
    for sign in [T::one(), -T::one()] {
        let torque = |size: T| {
            let mut t = Vector3::zeros();
            if let Some(v) = t.get_mut(axis) {
                *v = sign * size;
            }
            t
        };
        // Start from what the allocator finds for a far larger probe.
        let probe = alloc.allocate(&Vector3::zeros(), &torque(ten_nm))?;
        let (mut lo, mut hi) = (probe.scale * ten_nm, ten_nm);
        hi = hi.min(lit::<T>(4.0) * lo.max(lit(f64::MIN_POSITIVE)));
        for _ in 0..40 {
            let mid = (lo + hi) * lit::<T>(0.5);
            if mid <= lo || mid >= hi {
                break;
            }
            if alloc.fits(&Vector3::zeros(), &torque(mid))? {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        worst = worst.min(to_f64(lo));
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
        cfg.gyro_noise_rad_s,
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

/// The angle sensors' noise per sample (roll, pitch, yaw), rad: see
/// [`axis_loops`].
pub(super) fn sensor_noise_rad(cfg: &ManeuverConfig) -> [f64; 3] {
    let roll_noise_rad = match beam2_trig(cfg) {
        Some((cos_a, sin_a)) => {
            cfg.tilt_noise_rad * libm::sqrt(1.0 + cos_a * cos_a) / libm::fabs(sin_a)
        }
        None => cfg.star_noise_rad,
    };
    [roll_noise_rad, cfg.tilt_noise_rad, cfg.tilt_noise_rad]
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
    let meas = sensor_noise_rad(cfg);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maneuver::allocation::default_layout;

    /// Every thruster whose torque about `axis` has the sign `sign`, at full
    /// thrust, N m: an upper bound from the geometry alone, which the paper
    /// layout reaches about every axis (couples that cancel in force and
    /// in the other torques: 3e-4, 3e-4 and 4e-4 N m).
    fn geometric_bound_nm(axis: usize, sign: f64) -> f64 {
        default_layout()
            .iter()
            .map(|s| {
                let d = Vector3::from(s.dir).normalize();
                let tau = Vector3::from(s.r_m).cross(&d).get(axis).copied();
                (tau.unwrap_or(0.0) * sign).max(0.0) * s.max_n
            })
            .sum()
    }

    /// The capture search finds the largest couple in the flight width:
    /// f64 to 1e-6, f32 to 2e-3 (phase 1's tolerance, see the allocation
    /// tests). f32 once found 2.64e-3 N m about X, 8.8 times it.
    #[test]
    fn couple_authority_is_the_largest_couple_in_both_widths() -> Result<(), ManeuverError> {
        let a64 = Allocator::<f64>::new(&default_layout()).map_err(ManeuverError::from)?;
        let a32 = Allocator::<f32>::new(&default_layout()).map_err(ManeuverError::from)?;
        for axis in 0..3 {
            let bound = geometric_bound_nm(axis, 1.0).min(geometric_bound_nm(axis, -1.0));
            let (c64, c32) = (
                couple_authority_nm(&a64, axis)?,
                couple_authority_nm(&a32, axis)?,
            );
            assert!(
                (c64 / bound - 1.0).abs() <= 1e-6 && (c32 / bound - 1.0).abs() <= 2e-3,
                "axis {axis}: f64 {c64:e}, f32 {c32:e}, largest {bound:e} N m"
            );
        }
        Ok(())
    }

    /// The capture rates the thrusters allow, uncapped (a configured
    /// capture far above them), are the analytic `sqrt(rho a) / rho` with
    /// `a = 0.8 authority / J` for a plan with no reference rate, in both
    /// widths.
    #[test]
    fn capture_rates_agree_across_widths() -> Result<(), ManeuverError> {
        let mut cfg = ManeuverConfig::paper(super::super::excitation::ExcitationPlan::NONE);
        cfg.mpc_capture_rad_s = 1e3;
        let jf = inertia_f64(&cfg);
        let rho = cfg.theta_max_rad - cfg.mpc_margin_rad;
        let a64 = Allocator::<f64>::new(&cfg.thrusters).map_err(ManeuverError::from)?;
        let a32 = Allocator::<f32>::new(&cfg.thrusters).map_err(ManeuverError::from)?;
        let r64 = capture_rates(&cfg, &jf, &a64)?;
        let r32 = capture_rates(&cfg, &jf, &a32)?;
        for axis in 1..3 {
            let bound = geometric_bound_nm(axis, 1.0).min(geometric_bound_nm(axis, -1.0));
            let jkk = jf.get((axis, axis)).copied().unwrap_or(f64::NAN);
            let a = CAPTURE_AUTHORITY_SHARE * bound / jkk;
            let want = libm::sqrt(rho * a) / rho;
            let at = |r: &[f64; 3]| r.get(axis).copied().unwrap_or(f64::NAN);
            let (w64, w32) = (at(&r64), at(&r32));
            // The rate goes as the square root of the authority.
            assert!(
                (w64 / want - 1.0).abs() <= 1e-6 && (w32 / want - 1.0).abs() <= 1e-3,
                "axis {axis}: f64 {w64:e}, f32 {w32:e}, analytic {want:e} rad/s"
            );
        }
        Ok(())
    }
}
