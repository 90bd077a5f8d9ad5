//! The guard's tube: how far the beam can be pushed off the predicted
//! path by what the prediction does not know, step by step over the
//! horizon, from the configuration alone (see `docs/guard.md`). Computed
//! and used only with `ManeuverConfig::guard_tube` on; it is off by
//! default (the designed triangle does not fly within 9 nrad with it).
//!
//! The guard predicts from the estimated state with the plan and the
//! loop's gains; the truth departs from that prediction by
//! - the **estimate's error** at the start (the observer's steady-state
//!   posterior covariance of angle, rate and bias, from the same Riccati
//!   solution its gain comes from),
//! - the **thrust noise** of every step until then (the observer's own
//!   torque-noise model, `sigma_alpha = torque_noise / J` per sample, and
//!   the bias walk),
//! - the **other spacecraft's share** of the beam: it holds on a loop of
//!   the same design, so its steady-state jitter (the first two terms at
//!   their limit) is added in quadrature,
//! - one **lost command frame**: the step then flies the command planned
//!   for it one step earlier ([`protocol::Flown::Next`]), which lacks that
//!   step's measurement update, `(kp k_theta + kd k_omega + k_bias)` times
//!   the innovation (1-sigma `sqrt(H P H^T + r)`), held over one step and
//!   then braked by the loop.
//!
//! The Gaussian terms are propagated as a covariance through the
//! deviation's closed loop (the loop as if it fed back the true state:
//! what it does once the observer has caught up) and taken at
//! [`TUBE_SIGMAS`] of the per-beam standard deviation `sqrt(var_y +
//! var_z)`; the lost frame's response is a bound at the same sigmas of the
//! innovation, its running peak, added linearly. The bound at step `j` is
//! the running maximum, so it never shrinks along the horizon.
//!
//! A stuck thruster until its detection is computed too
//! ([`fault_excursion_rad`]) but is not in the tube: at the benchmark's
//! 100 uN it is about 8 nrad over the 0.4 s detection, so reserving it
//! would leave no excitation (see `docs/guard.md`).

use nalgebra::{Matrix3, Vector3};

use super::control::steady_covariances;
use super::interface::ManeuverConfig;
use super::mpc::MAX_HORIZON;

/// Confidence of the tube, in standard deviations of each Gaussian term
/// (per beam, per step: for equal variances on the two axes the disc of
/// radius `3 sqrt(2) sigma` holds `1 - exp(-9)` = 99.988% of the
/// deviations).
pub const TUBE_SIGMAS: f64 = 3.0;

/// Steps the tube is tabulated for; past the last the bound is held (it
/// has converged: the loop's deviation settles in about 15 s at 0.4
/// rad/s, and its growth past 6.4 s is under 3% of the bound).
pub const TUBE_STEPS: usize = MAX_HORIZON;

/// One axis of the loop as the tube sees it.
#[derive(Debug, Clone, Copy)]
pub struct TubeAxis {
    /// Control step, s.
    pub dt_s: f64,
    /// Proportional and derivative gains, 1/s^2 and 1/s.
    pub kp: f64,
    /// Derivative gain, 1/s.
    pub kd: f64,
    /// Thrust-noise angular acceleration per sample, rad/s^2.
    pub sigma_alpha: f64,
    /// Bias random walk per sample, rad/s^2.
    pub sigma_bias: f64,
    /// Angle-sensor noise per sample, rad.
    pub sigma_meas: f64,
}

/// The tube's terms of one axis at a step: variances (rad^2) and the
/// lost frame's bound (rad).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AxisTerms {
    /// Variance of the angle from the thrust noise since the start.
    pub noise_var: f64,
    /// Variance of the angle from the start's estimate error, propagated.
    pub estimate_var: f64,
    /// Steady-state variance of the other spacecraft's holding loop.
    pub other_var: f64,
    /// One lost command's angle, at [`TUBE_SIGMAS`], running peak, rad.
    pub lost_rad: f64,
}

/// The deviation's one-step map on `[theta, omega, bias error]`: the
/// double integrator under `-kp theta - kd omega`, the bias error acting
/// as an acceleration the loop does not cancel.
fn deviation_map(a: &TubeAxis) -> Matrix3<f64> {
    let (dt, h) = (a.dt_s, 0.5 * a.dt_s * a.dt_s);
    Matrix3::new(
        1.0 - a.kp * h,
        dt - a.kd * h,
        h,
        -(a.kp * dt),
        1.0 - a.kd * dt,
        dt,
        0.0,
        0.0,
        1.0,
    )
}

/// One axis' tube, step by step ([`AxisTube::next`]): the deviation's
/// covariances and the lost frame's impulse response as they stand.
/// Stepped rather than tabulated, so that building the guard's radii
/// keeps three of these (about 1 KB) on the configuring stack, not three
/// 64-step tables (6 KB).
#[derive(Debug, Clone, Copy)]
pub struct AxisTube {
    m: Matrix3<f64>,
    q: Matrix3<f64>,
    noise: Matrix3<f64>,
    est: Matrix3<f64>,
    impulse: Vector3<f64>,
    lost_accel: f64,
    peak: AxisTerms,
}

impl AxisTube {
    /// The tube of one axis at the start, or `None` when the observer
    /// design finds no steady state or the loop none.
    pub fn new(a: &TubeAxis) -> Option<Self> {
        let (p_prior, s, gain) =
            steady_covariances(a.dt_s, a.sigma_alpha, a.sigma_bias, a.sigma_meas)?;
        let h = Vector3::new(1.0, 0.0, 0.0);
        let ph = p_prior * h;
        let p_post = p_prior - ph * ph.transpose() / s;
        let m = deviation_map(a);
        let g = Vector3::new(0.5 * a.dt_s * a.dt_s, a.dt_s, 0.0);
        let q_thrust = g * g.transpose() * (a.sigma_alpha * a.sigma_alpha);
        let q =
            q_thrust + Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, a.sigma_bias * a.sigma_bias));
        // The command a lost frame misses: the update's change of the law.
        let [k0, k1, k2] = gain;
        let lost_accel = TUBE_SIGMAS * libm::fabs(a.kp * k0 + a.kd * k1 + k2) * libm::sqrt(s);
        // The other spacecraft's loop at its steady state: the thrust
        // noise's covariance at its limit, `C = M C M^T + Q` by doubling
        // (without the bias walk, which its own observer follows: its bias
        // error is part of its estimate's), plus its estimate's angle
        // error.
        let other = steady_noise_var(&m, &q_thrust)? + p_post.m11;
        Some(Self {
            m,
            q,
            noise: Matrix3::zeros(),
            est: p_post,
            impulse: g,
            lost_accel,
            peak: AxisTerms {
                other_var: other,
                ..AxisTerms::default()
            },
        })
    }

    /// The terms at the next predicted step (running peaks), or `None`
    /// once one is not finite.
    pub fn next(&mut self) -> Option<AxisTerms> {
        let m = self.m;
        self.noise = m * self.noise * m.transpose() + self.q;
        self.est = m * self.est * m.transpose();
        let p = &mut self.peak;
        p.noise_var = p.noise_var.max(self.noise.m11);
        p.estimate_var = p.estimate_var.max(self.est.m11);
        p.lost_rad = p.lost_rad.max(libm::fabs(self.impulse.x) * self.lost_accel);
        self.impulse = m * self.impulse;
        let t = *p;
        (t.noise_var.is_finite()
            && t.estimate_var.is_finite()
            && t.other_var.is_finite()
            && t.lost_rad.is_finite())
        .then_some(t)
    }
}

/// The tube's terms of one axis for steps `1..=TUBE_STEPS` (entry `j - 1`
/// is the deviation at predicted step `j`), or `None` when the observer
/// design finds no steady state.
#[cfg(test)]
pub fn axis_terms(a: &TubeAxis) -> Option<[AxisTerms; TUBE_STEPS]> {
    let mut tube = AxisTube::new(a)?;
    let mut out = [AxisTerms::default(); TUBE_STEPS];
    for o in out.iter_mut() {
        *o = tube.next()?;
    }
    Some(out)
}

/// The angle variance of the stationary solution of `C = M C M^T + Q`
/// (Smith's doubling: `C_2k = C_k + M_k C_k M_k^T`, `M_2k = M_k^2`), or
/// `None` when `M` is not stable.
fn steady_noise_var(m: &Matrix3<f64>, q: &Matrix3<f64>) -> Option<f64> {
    let (mut a, mut c) = (*m, *q);
    for _ in 0..64 {
        let next = c + a * c * a.transpose();
        a *= a;
        let step = (next - c).amax();
        c = next;
        if !c.iter().all(|v| v.is_finite()) {
            return None;
        }
        if step <= 1e-15 * c.amax() {
            return Some(c.m11);
        }
    }
    None
}

/// One beam's bound at a step from the terms of the two axes that tilt it
/// and their weights (1 and 1 for beam 1's pitch and yaw; a second
/// telescope's y tilt weighs roll by `-sin a` and pitch by `cos a`), rad.
pub fn beam_bound_rad(axes: &[(f64, AxisTerms)]) -> f64 {
    let (mut var, mut lost2) = (0.0, 0.0);
    for (w, t) in axes {
        let w2 = w * w;
        var += w2 * (t.noise_var + t.estimate_var + t.other_var);
        lost2 += w2 * t.lost_rad * t.lost_rad;
    }
    TUBE_SIGMAS * libm::sqrt(var) + libm::sqrt(lost2)
}

/// The least radius a step is given, as a share of `rho`: a tube that
/// leaves no room refuses every excited step (the normalised tilt of
/// anything that moves is then far outside), but divides by nothing.
const MIN_RADIUS_SHARE: f64 = 1e-6;

/// The guard's inverse radius per predicted step, `1 / (theta_max -
/// max(b_j, mpc_margin))` ([`super::mpc::Tube`]; the configured margin is
/// kept as a floor), for the configuration: `j_kg_m2` the inertia's
/// diagonal and `meas_rad` the angle sensors' noise (roll, pitch, yaw),
/// `beam2` the second telescope's `(cos a, sin a)`. `None` when an
/// observer has no steady state.
pub fn guard_inv_radii(
    cfg: &ManeuverConfig,
    j_kg_m2: [f64; 3],
    meas_rad: [f64; 3],
    beam2: Option<(f64, f64)>,
) -> Option<[f64; TUBE_STEPS]> {
    let mut tubes = [0usize, 1, 2].map(|k| {
        let wn = cfg.natural_freq_rad_s.get(k).copied()?;
        AxisTube::new(&TubeAxis {
            dt_s: cfg.dt_s,
            kp: wn * wn,
            kd: 2.0 * cfg.damping * wn,
            sigma_alpha: cfg.torque_noise_nm / j_kg_m2.get(k).copied()?,
            sigma_bias: cfg.bias_walk_rad_s2,
            sigma_meas: meas_rad.get(k).copied()?,
        })
    });
    // The configured margin is the least kept, whatever the tube.
    let rho = cfg.theta_max_rad;
    let mut out = [0.0; TUBE_STEPS];
    for o in out.iter_mut() {
        let [x, y, z] = &mut tubes;
        let (x, y, z) = (
            x.as_mut()?.next()?,
            y.as_mut()?.next()?,
            z.as_mut()?.next()?,
        );
        let mut b = beam_bound_rad(&[(1.0, y), (1.0, z)]);
        if let Some((cos_a, sin_a)) = beam2 {
            b = b.max(beam_bound_rad(&[(-sin_a, x), (cos_a, y), (1.0, z)]));
        }
        *o = 1.0 / (rho - b.max(cfg.mpc_margin_rad)).max(MIN_RADIUS_SHARE * rho);
    }
    out.iter().all(|v| v.is_finite() && *v > 0.0).then_some(out)
}

/// The largest angle a thruster stuck at full thrust puts on an axis
/// before the monitor sees it, `latency_s` after the onset, and the loop
/// then brakes (the running peak of the deviation's response to the
/// acceleration `accel_rad_s2` held for the latency), rad. Not in the
/// tube (see the module's note); the figure `docs/guard.md` quotes.
#[cfg(test)]
pub fn fault_excursion_rad(a: &TubeAxis, accel_rad_s2: f64, latency_s: f64) -> f64 {
    let m = deviation_map(a);
    let g = Vector3::new(0.5 * a.dt_s * a.dt_s, a.dt_s, 0.0) * accel_rad_s2;
    let on_steps = libm::ceil(latency_s / a.dt_s) as usize;
    let mut x = Vector3::zeros();
    let mut peak = 0.0_f64;
    for k in 0..(on_steps + 200) {
        x = m * x + if k < on_steps { g } else { Vector3::zeros() };
        peak = peak.max(libm::fabs(x.x));
    }
    peak
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Entry `j` of a table (the default past its end).
    fn at(t: &[AxisTerms], j: usize) -> AxisTerms {
        t.get(j).copied().unwrap_or_default()
    }

    fn axis(kp: f64, kd: f64) -> TubeAxis {
        TubeAxis {
            dt_s: 0.1,
            kp,
            kd,
            sigma_alpha: 3.3e-10,
            sigma_bias: 1e-12,
            sigma_meas: 0.5e-9,
        }
    }

    #[test]
    fn noise_through_a_double_integrator_is_the_analytic_sum() {
        // No feedback, no bias walk: the angle at step j is the sum of
        // the steps' noise each carried (m + 1/2) dt^2 along, so its
        // variance is sigma^2 dt^4 sum_{m<j} (m + 1/2)^2 = sigma^2 dt^4
        // (j^3 / 3 - j / 12).
        let a = TubeAxis {
            sigma_bias: 0.0,
            ..axis(0.0, 0.0)
        };
        // The observer still has a steady state (it does not depend on the
        // loop); only the other spacecraft's term needs a stable loop, so
        // the sum is checked on the noise alone.
        let m = deviation_map(&a);
        let g = Vector3::new(0.005, 0.1, 0.0);
        let q = g * g.transpose() * (a.sigma_alpha * a.sigma_alpha);
        let mut c = Matrix3::zeros();
        for j in 1..=64_u32 {
            c = m * c * m.transpose() + q;
            let jf = f64::from(j);
            let want = a.sigma_alpha * a.sigma_alpha * 1e-4 * (jf * jf * jf / 3.0 - jf / 12.0);
            assert!(
                (c.m11 - want).abs() <= 1e-12 * want,
                "{j}: {} vs {want}",
                c.m11
            );
        }
        assert!(
            steady_noise_var(&m, &q).is_none(),
            "an open loop has no steady state"
        );
    }

    #[test]
    fn closed_loop_noise_settles_at_the_continuous_limit() {
        // A second-order loop under white acceleration noise of intensity
        // `sigma^2 dt` holds the angle at `sigma^2 dt / (2 kp kd)` (the
        // continuous limit, `q / (4 zeta wn^3)`); at 0.4 rad/s and 0.1 s
        // steps the discrete one is within a few percent.
        let a = axis(0.16, 0.56);
        let t = axis_terms(&a).unwrap_or([AxisTerms::default(); TUBE_STEPS]);
        let want = a.sigma_alpha * a.sigma_alpha * a.dt_s / (2.0 * 0.16 * 0.56);
        let (p, s, _) = steady_covariances(a.dt_s, a.sigma_alpha, a.sigma_bias, a.sigma_meas)
            .unwrap_or((Matrix3::zeros(), 1.0, [0.0; 3]));
        let posterior = p.m11 - p.m11 * p.m11 / s;
        let other = at(&t, 0).other_var - posterior;
        assert!((other / want - 1.0).abs() < 0.05, "{other} vs {want}");
        // The noise term starts at one step's and grows to at most that.
        let first = a.sigma_alpha * a.sigma_alpha * 0.005 * 0.005;
        assert!((at(&t, 0).noise_var / first - 1.0).abs() < 1e-9);
        assert!(t.iter().all(|x| x.noise_var <= at(&t, 0).other_var));
        assert!(t
            .iter()
            .zip(t.iter().skip(1))
            .all(|(a, b)| b.noise_var >= a.noise_var));
        // The estimate's error is the posterior's angle variance, below the
        // sensor's own.
        let e0 = at(&t, 0).estimate_var;
        assert!(e0 > 0.0 && e0 < a.sigma_meas * a.sigma_meas);
    }

    #[test]
    fn lost_frame_is_one_step_of_the_update_then_braked() {
        // The impulse `[h, dt] da` through the loop peaks later than the
        // step it flew: the first entry is the step's own `h da`.
        let a = axis(0.16, 0.56);
        let t = axis_terms(&a).unwrap_or([AxisTerms::default(); TUBE_STEPS]);
        let (_, s, [k0, k1, k2]) =
            steady_covariances(a.dt_s, a.sigma_alpha, a.sigma_bias, a.sigma_meas).unwrap_or((
                Matrix3::zeros(),
                0.0,
                [0.0; 3],
            ));
        let da = TUBE_SIGMAS * (0.16 * k0 + 0.56 * k1 + k2).abs() * s.sqrt();
        assert!((at(&t, 0).lost_rad - 0.005 * da).abs() <= 1e-12 * da);
        assert!(at(&t, TUBE_STEPS - 1).lost_rad > at(&t, 0).lost_rad);
        // Braked: never above the undamped coast `h da + dt da t`.
        for (j, x) in t.iter().enumerate() {
            let coast = da * (0.005 + 0.01 * j as f64);
            assert!(x.lost_rad <= coast * (1.0 + 1e-9));
        }
    }

    #[test]
    fn fault_excursion_is_the_uncompensated_parabola_and_more() {
        // Held for the latency the loop barely acts (0.4 rad/s against
        // 0.4 s): at least half the parabola `a t^2 / 2`, and the rate it
        // leaves carries it further before the loop brakes.
        let a = axis(0.16, 0.56);
        let x = fault_excursion_rad(&a, 1e-7, 0.4);
        let parabola = 0.5 * 1e-7 * 0.16;
        assert!(x > parabola && x < 10.0 * parabola, "{x} vs {parabola}");
    }
}
