//! What the thrusters' knowledge leaves in the attitude observers'
//! disturbance: a thruster flown `1 + s` times its command along a
//! direction turned by `delta u` from the catalogue gives, per newton, the
//! torque error `s (r x u) + r x delta u`, a constant of the run. The
//! disturbance acceleration the observers estimate (their bias state) thus
//! holds `sum_k e_k f_k / J` besides the gravity-gradient torque, and
//! where the commanded thrusts `f_k` change, it jumps: by `sum_k e_k
//! delta f_k / J`. The observers model their disturbance as a slow random
//! walk (33 s), so at a net-force window's switch (2e-4 N through 1%
//! scale errors: a few 1e-6 N m) the loop's integral action took some 30 s
//! to absorb a step it should have met in one second, and the beam went
//! to 61 nrad on `dual-channel-misaligned`.
//!
//! With `s_k ~ N(0, sigma_s)` and the two components of `delta u_k` along
//! the perpendiculars of `u_k` each `N(0, sigma_m)` (the configuration's
//! knowledge, `thruster_scale_known` and `thruster_misalignment_known_rad`),
//! drawn independently per thruster, the jump of axis `i`'s acceleration
//! has the variance
//! `sum_k delta f_k^2 (sigma_s^2 (r_k x u_k)_i^2 + sigma_m^2 (|w|^2 - (w . u_k)^2)) / J_ii^2`,
//! `w = e_i x r_k` (the torque `(r x delta u)_i = w . delta u`, and
//! `delta u` spans the plane perpendicular to `u_k`). That variance is
//! added to the bias' covariance before the step it flies over, and the
//! observer carries its covariance (the time-varying gain,
//! `observers.rs`) until the gain is back to the steady one: its estimate
//! follows the new disturbance in about a second.
//!
//! The thrusts' errors are one draw per run, so the jumps of successive
//! steps are not independent, as this model takes them: it overstates how
//! far the disturbance can wander, which makes the filter quicker, not
//! overconfident. Where the thrusts go back and forth every step (the
//! excitation's square-wave couples) the filter is then kept agile; what
//! it left over the cone on `dual-channel-misaligned` was in those
//! windows, the couples' periodic error no disturbance state follows, and
//! the guard takes it off its radius (`guard/misallocation.rs`). A jump
//! below the
//! bias' own steady posterior standard deviation is left to the steady
//! filter, which already allows for it: thrusters known to 1e-5 never
//! reach it (a 4e-4 N switch at 1e-5 moves pitch's disturbance by 2e-12
//! rad/s^2, against the steady 1.6e-11 of the paper's pitch), so the
//! flight of well-known thrusters is the steady filter's, unchanged.

use nalgebra::{Matrix3, RealField, Vector3};

use super::allocation::MAX_THRUSTERS;
use super::interface::ManeuverConfig;
use crate::math::lit;

/// The disturbance jump a change of the commanded thrusts can make.
#[derive(Debug, Clone)]
pub(super) struct ThrustKnowledge<T: RealField + Copy> {
    /// Per thruster, each axis' acceleration variance per N^2 of thrust
    /// change, (rad/s^2 / N)^2.
    coef: [Vector3<T>; MAX_THRUSTERS],
    /// Per axis, the steady filter's posterior bias variance: a jump
    /// below it is left to the steady filter, (rad/s^2)^2.
    floor: Vector3<T>,
    /// The thrusts of the last step, N.
    last_n: [T; MAX_THRUSTERS],
    /// The bias variance to add before the step just commanded is taken
    /// into the observers (at the next sample), (rad/s^2)^2.
    pub(super) pending: Vector3<T>,
}

impl<T: RealField + Copy> ThrustKnowledge<T> {
    /// The coefficients of `cfg`'s thrusters at its knowledge, with the
    /// inertia's diagonal `j_kg_m2` and each axis' steady posterior bias
    /// variance `post_bias`. With no knowledge error every coefficient is
    /// zero and nothing is ever added.
    pub(super) fn new(cfg: &ManeuverConfig, j_kg_m2: [f64; 3], post_bias: [f64; 3]) -> Self {
        let (ss, sm) = (cfg.monitor.scale_sigma, cfg.monitor.misalignment_rad);
        let mut coef = [Vector3::zeros(); MAX_THRUSTERS];
        for (c, t) in coef.iter_mut().zip(cfg.thrusters.iter()) {
            let (r, u) = (Vector3::from(t.r_m), Vector3::from(t.dir));
            let tau = r.cross(&u);
            let axis = |e: Vector3<f64>, ji: f64| {
                let w = e.cross(&r);
                let (ti, wu) = (tau.dot(&e), w.dot(&u));
                (ss * ss * ti * ti + sm * sm * (w.norm_squared() - wu * wu)) / (ji * ji)
            };
            let [jx, jy, jz] = j_kg_m2;
            *c = Vector3::new(
                lit(axis(Vector3::x(), jx)),
                lit(axis(Vector3::y(), jy)),
                lit(axis(Vector3::z(), jz)),
            );
        }
        Self {
            coef,
            floor: Vector3::from(post_bias.map(lit)),
            last_n: [T::zero(); MAX_THRUSTERS],
            pending: Vector3::zeros(),
        }
    }

    /// The step's commanded thrusts `forces_n`: the jump from the last
    /// step's, per axis, becomes [`ThrustKnowledge::pending`] (zero on an
    /// axis where it is below the floor).
    pub(super) fn note(&mut self, forces_n: &[T; MAX_THRUSTERS]) {
        let mut var = Vector3::<T>::zeros();
        for ((c, f), last) in self.coef.iter().zip(forces_n).zip(self.last_n.iter_mut()) {
            let d = *f - *last;
            var += c * (d * d);
            *last = *f;
        }
        for (v, fl) in var.iter_mut().zip(self.floor.iter()) {
            if *v <= *fl {
                *v = T::zero();
            }
        }
        self.pending = var;
    }

    /// `p` with axis `k`'s pending jump added to its bias variance.
    pub(super) fn inflate(&self, k: usize, p: Matrix3<T>) -> Matrix3<T> {
        let mut p = p;
        if let (Some(v), Some(pb)) = (self.pending.get(k), p.get_mut((2, 2))) {
            *pb += *v;
        }
        p
    }

    /// Per thruster, each axis' acceleration variance per N^2 of its
    /// thrust, (rad/s^2 / N)^2 (the guard's allocation term,
    /// `guard/misallocation.rs`).
    pub(super) fn coefficients(&self) -> &[Vector3<T>; MAX_THRUSTERS] {
        &self.coef
    }

    /// Whether axis `k` has a jump to take.
    pub(super) fn jumps(&self, k: usize) -> bool {
        self.pending.get(k).is_some_and(|v| *v > T::zero())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maneuver::{ExcitationPlan, Maneuver, ManeuverConfig, ManeuverError, ManeuverInput};
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    use rand_pcg::Pcg64;

    const SCALE: f64 = 1e-2;
    const MISALIGN_RAD: f64 = 1e-3;

    fn knowing(scale: f64, misalign_rad: f64) -> ManeuverConfig {
        let mut cfg = ManeuverConfig::paper(ExcitationPlan::NONE);
        cfg.orbit_rate_rad_s = 0.0;
        cfg.monitor.scale_sigma = scale;
        cfg.monitor.misalignment_rad = misalign_rad;
        cfg
    }

    fn j_diag(cfg: &ManeuverConfig) -> [f64; 3] {
        let m = cfg.inertia_kg_m2;
        [m[0][0], m[1][1], m[2][2]]
    }

    /// `u` turned by the rotation vector `v` (Rodrigues).
    fn rotate(u: Vector3<f64>, v: Vector3<f64>) -> Vector3<f64> {
        let a = v.norm();
        if a == 0.0 {
            return u;
        }
        let k = v / a;
        u * a.cos() + k.cross(&u) * a.sin() + k * k.dot(&u) * (1.0 - a.cos())
    }

    /// The coefficients against thrusters drawn as the truth draws them
    /// (a scale `N(0, sigma_s)`, the direction turned by a rotation
    /// vector of two `N(0, sigma_m)` components perpendicular to it,
    /// exactly, not to first order): the variance of each axis' torque
    /// error per newton over 20,000 draws, over `J^2`, within 3% of it.
    #[test]
    fn coefficients_are_the_variance_of_the_drawn_thrusters_torque_error() {
        let cfg = knowing(SCALE, MISALIGN_RAD);
        let j = j_diag(&cfg);
        let kn = ThrustKnowledge::<f64>::new(&cfg, j, [0.0; 3]);
        let mut rng = Pcg64::seed_from_u64(32);
        let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
        const DRAWS: usize = 20_000;
        for (t, c) in cfg.thrusters.iter().zip(kn.coef.iter()) {
            let (r, u) = (Vector3::from(t.r_m), Vector3::from(t.dir));
            let e1 = if u.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let p1 = u.cross(&e1).normalize();
            let p2 = u.cross(&p1);
            let mut var = Vector3::<f64>::zeros();
            for _ in 0..DRAWS {
                let s = SCALE * n();
                let flown = rotate(u, p1 * (MISALIGN_RAD * n()) + p2 * (MISALIGN_RAD * n()));
                let err = r.cross(&(flown * (1.0 + s))) - r.cross(&u);
                var += err.component_mul(&err) / DRAWS as f64;
            }
            for ((v, jk), ck) in var.iter().zip(j).zip(c.iter()) {
                let model = ck * jk * jk;
                assert!(
                    (v / model - 1.0).abs() < 0.03,
                    "thruster at {:?} along {:?}: drawn {v:e}, model {model:e}",
                    t.r_m,
                    t.dir
                );
            }
        }
    }

    /// Thrusters known exactly add nothing, whatever the thrusts do; a
    /// jump below the floor is left to the steady filter.
    #[test]
    fn exact_thrusters_and_small_jumps_add_nothing() {
        let cfg = knowing(0.0, 0.0);
        let j = j_diag(&cfg);
        let mut kn = ThrustKnowledge::<f64>::new(&cfg, j, [0.0; 3]);
        let mut f = [0.0; MAX_THRUSTERS];
        f.iter_mut()
            .take(cfg.thrusters.len())
            .for_each(|v| *v = 1e-4);
        kn.note(&f);
        assert!((0..3).all(|k| !kn.jumps(k)), "{:?}", kn.pending);
        let cfg = knowing(SCALE, MISALIGN_RAD);
        let mut kn = ThrustKnowledge::<f64>::new(&cfg, j, [0.0; 3]);
        kn.note(&f);
        let jump = kn.pending;
        assert!((0..3).all(|k| kn.jumps(k)), "{jump:?}");
        let mut kn = ThrustKnowledge::<f64>::new(&cfg, j, jump.map(|v| v * 1.001).into());
        kn.note(&f);
        assert!((0..3).all(|k| !kn.jumps(k)), "{:?}", kn.pending);
    }

    /// Pitch's observer (the paper's spacecraft) against a truth whose
    /// disturbance jumps when thruster 0 starts firing 1e-4 N, by the
    /// jump's own 1-sigma: with the knowledge its estimate holds the new
    /// disturbance to within a quarter 2 s later; the steady filter (its
    /// 33 s pole) still misses more than three quarters of it.
    #[test]
    fn a_jump_of_the_commanded_thrusts_is_followed_within_seconds() -> Result<(), ManeuverError> {
        let residual = |scale: f64, misalign: f64, jump: f64| -> Result<f64, ManeuverError> {
            let cfg = knowing(scale, misalign);
            let m = Maneuver::<f64>::new(&cfg)?;
            let (mut obs, mut axes) = (m.obs.clone(), m.axes);
            let mut rng = Pcg64::seed_from_u64(7);
            let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
            let dt = cfg.dt_s;
            let mut f = [0.0; MAX_THRUSTERS];
            // Truth: angle, rate, disturbance (the loop is left open: the
            // estimate's error does not depend on a torque both know).
            let (mut x, mut v, mut d) = (0.0, 0.0, 0.0);
            let (k_jump, k_end) = (300u32, 320u32);
            for k in 0..k_end {
                let input = ManeuverInput {
                    t_s: f64::from(k) * dt,
                    t_ns: crate::ns_from_s(f64::from(k) * dt),
                    gyro_rad_s: [0.0; 3],
                    gyro_valid: false,
                    tilt_rad: [x + cfg.tilt_noise_rad * n(), 0.0],
                    star_q_bn: [0.0, 0.0, 0.0, 1.0],
                    valid: true,
                    star_valid: true,
                    tilt2_rad: [0.0; 2],
                    tilt2_valid: false,
                    accel_m_s2: [0.0; 3],
                    accel_valid: false,
                    flown: [protocol::Flown::Command; protocol::FLOWN_HISTORY],
                };
                let sensed = obs.observe(&mut axes, 0.0, &input);
                obs.carried = sensed.carried;
                if k == k_jump {
                    f[0] = 1e-4;
                    d = jump;
                }
                obs.knowledge.note(&f);
                for ax in axes.iter_mut() {
                    ax.propagate(0.0, 0.0);
                }
                x += v * dt + 0.5 * d * dt * dt;
                v += d * dt;
            }
            Ok((axes[1].bias - d).abs() / jump)
        };
        let cfg = knowing(SCALE, MISALIGN_RAD);
        let j = j_diag(&cfg);
        let mut kn = ThrustKnowledge::<f64>::new(&cfg, j, [0.0; 3]);
        let mut f = [0.0; MAX_THRUSTERS];
        f[0] = 1e-4;
        kn.note(&f);
        let jump = kn.pending.y.sqrt();
        assert!(jump > 0.0);
        let (with, without) = (
            residual(SCALE, MISALIGN_RAD, jump)?,
            residual(0.0, 0.0, jump)?,
        );
        assert!(with < 0.25, "with the knowledge: {with}");
        assert!(without > 0.75, "without: {without}");
        Ok(())
    }
}
