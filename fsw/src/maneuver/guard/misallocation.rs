//! The guard's allocation-error term: what the thrusters' knowledge lets
//! the excitation's own thrusts push the beam off the guard's prediction,
//! which flies the catalogue's thrusters (`docs/guard.md`, "The
//! allocation's knowledge").
//!
//! A thruster flown `1 + s` times its command along a direction turned by
//! `delta u` gives per newton the torque error `e_k = s (r x u) + r x
//! delta u`, one draw of the run; `knowledge.rs` has the variance of each
//! axis' acceleration error per newton of a thruster, `c_ik`. The
//! excitation's torque about axis `a` is flown, while no thrust reaches
//! its bound, by the allocator's pure couple of that sign scaled by the
//! torque (the couples `couples.rs` finds, probed here alike), so per
//! rad/s^2 of excitation the thrusts are `J_aa f_a,sign` and axis `i`'s
//! acceleration error has the standard deviation `sigma_ia,sign = sqrt(sum_k
//! c_ik (J_aa f_a,sign,k)^2)`. The positive and the negative couple fire
//! different thrusters, so their errors are independent draws: per guarded
//! axis the error is `sum_a,sign eps_ia,sign alpha_a,sign(t)`, with
//! `alpha_a,+ = max(alpha_a, 0)` and `alpha_a,- = max(-alpha_a, 0)`.
//!
//! The observers' disturbance state absorbs what of it holds still: each
//! axis' steady filter takes a step of disturbance to `1/e` of it in `n_i`
//! samples (from its own gain), so the part absorbed is taken as the
//! running mean of `alpha_a,sign` over that time, and what is left over
//! the horizon is `u_m = alpha_a,sign(t + m) - mean` (a square wave about
//! its mean). Its response through the loop of axis `i` (the tube's
//! deviation map without the bias state, fed from rest) is `R_j`, and
//! step `j`'s deviation from the prediction has the variance `sum
//! sigma_ia,sign^2 R_j^2`, summed per beam over the axes that tilt it, and
//! taken at [`TUBE_SIGMAS`]; the bound is the running maximum over the
//! horizon, held over the stop tail. It is subtracted from the radius the
//! guard keeps each step in (the tube's, or the fixed one).
//!
//! Roll's excitation counts though it is not guarded with one telescope:
//! its couples fire thrusters whose arms also turn yaw and pitch (a 0.5 m
//! roll arm beside a 1 m yaw arm), and their scale errors are what carried
//! `dual-channel-misaligned` over the cone.
//!
//! Computed at the unscaled plan (the scale only shrinks pitch and yaw's
//! share). Not covered: the feedback's and the net force's thrusts (the
//! net-force windows' switches are `knowledge.rs`'s), a thrust at its
//! bound (the couple no longer scales), the other spacecraft's errors.
//! Off (`None`) when no thruster at full thrust can move any axis'
//! disturbance by the steady filter's own bias standard deviation, the
//! floor `knowledge.rs` leaves to the steady filter: thrusters known
//! exactly or to 1e-5 then fly as before, bit for bit.

use nalgebra::{Matrix2, RealField, Vector2, Vector3};

use super::super::allocation::Allocator;
use super::super::control::steady_covariances;
use super::super::interface::ManeuverConfig;
use super::super::knowledge::ThrustKnowledge;
use super::super::mpc::MAX_HORIZON;
use super::super::tube::{TUBE_SIGMAS, TUBE_STEPS};
use crate::math::{lit, to_f64};

/// Torque the couples are probed with, N m: as `couples.rs`'s, well inside
/// the authority and far above the rounding.
const PROBE_NM: f64 = 1.0e-6;

/// Longest absorption time searched, samples (the paper's 33 s is 330).
const MAX_ABSORB_STEPS: u32 = 1 << 14;

/// `1/e`: a literal, so the configuration links no `exp`.
const INV_E: f64 = 0.367_879_441_171_442_3;

/// The least radius a step is given, as a share of the radius without
/// the term (as the tube's own floor): an error that leaves no room
/// refuses every excited step, but divides by nothing.
const MIN_RADIUS_SHARE: f64 = 1e-6;

/// The term's state: its coefficients, the absorbed means, and the
/// guard's radii of the step.
#[derive(Debug, Clone)]
pub(crate) struct Misallocation<T: RealField + Copy> {
    /// `sigma[i][a][sign]`: 1-sigma of axis `i`'s acceleration error per
    /// rad/s^2 of axis `a`'s excitation of that sign (0 positive),
    /// dimensionless.
    sigma: [[[T; 2]; 3]; 3],
    /// Per axis, the share of the running mean kept per sample, `1 - 1 /
    /// n_i`.
    keep: [T; 3],
    /// `mean[i][a][sign]`: what axis `i`'s disturbance state has absorbed
    /// of the excitation's part, rad/s^2.
    mean: [[[T; 2]; 3]; 3],
    /// The guard's inverse radius per predicted step this step, 1/rad.
    pub(super) inv: [T; TUBE_STEPS],
}

/// The positive and negative parts of `x`.
fn parts<T: RealField + Copy>(x: T) -> [T; 2] {
    let z = T::zero();
    [x.max(z), (-x).max(z)]
}

/// Samples the steady observer of an axis takes to bring a step of
/// disturbance to `1/e` of it: the estimate's error `[angle, rate, bias]`
/// from a unit bias error, predicted and updated with the steady gain.
fn absorb_steps(dt_s: f64, sigma_alpha: f64, sigma_bias: f64, sigma_meas: f64) -> Option<u32> {
    let (_, _, [k0, k1, k2]) = steady_covariances(dt_s, sigma_alpha, sigma_bias, sigma_meas)?;
    let (mut th, mut om, mut b) = (0.0, 0.0, 1.0_f64);
    for n in 1..=MAX_ABSORB_STEPS {
        th += om * dt_s + 0.5 * b * dt_s * dt_s;
        om += b * dt_s;
        let innov = th;
        (th, om, b) = (th - k0 * innov, om - k1 * innov, b - k2 * innov);
        if libm::fabs(b) <= INV_E {
            return Some(n);
        }
    }
    None
}

impl<T: RealField + Copy> Misallocation<T> {
    /// The term for `cfg` with its allocator `alloc`, the inertia's
    /// diagonal `j_kg_m2`, each axis' steady posterior bias variance
    /// `post_bias` and angle-sensor noise `meas_rad`; `None` below the
    /// floor (the module's note) or where the observer has no steady
    /// state.
    pub(crate) fn new(
        cfg: &ManeuverConfig,
        alloc: &Allocator<T>,
        j_kg_m2: [f64; 3],
        post_bias: [f64; 3],
        meas_rad: [f64; 3],
    ) -> Option<Self> {
        let know = ThrustKnowledge::<f64>::new(cfg, j_kg_m2, post_bias);
        let coef = know.coefficients();
        let full = coef.iter().zip(cfg.thrusters.iter()).any(|(c, t)| {
            c.iter()
                .zip(post_bias)
                .any(|(ck, fl)| ck * t.max_n * t.max_n > fl)
        });
        if !full {
            return None;
        }
        let mut sigma = [[[T::zero(); 2]; 3]; 3];
        for (a, ja) in j_kg_m2.iter().enumerate() {
            for (sign, s) in [1.0, -1.0].into_iter().enumerate() {
                let mut torque = Vector3::zeros();
                *torque.get_mut(a)? = lit::<T>(s * PROBE_NM);
                let al = alloc.allocate(&Vector3::zeros(), &torque).ok()?;
                let mut var = Vector3::<f64>::zeros();
                for (c, f) in coef.iter().zip(al.forces_n.iter()) {
                    let per = to_f64(*f) / PROBE_NM * ja;
                    var += c * (per * per);
                }
                for (row, v) in sigma.iter_mut().zip(var.iter()) {
                    *row.get_mut(a)?.get_mut(sign)? = lit(libm::sqrt(*v));
                }
            }
        }
        let mut keep = [T::zero(); 3];
        for ((k, j), m) in keep.iter_mut().zip(j_kg_m2).zip(meas_rad) {
            let sa = cfg.torque_noise_nm / j;
            let n = absorb_steps(cfg.dt_s, sa, cfg.bias_walk_rad_s2, m)?;
            *k = lit(1.0 - 1.0 / f64::from(n));
        }
        Some(Self {
            sigma,
            keep,
            mean: [[[T::zero(); 2]; 3]; 3],
            inv: [T::zero(); TUBE_STEPS],
        })
    }

    /// The excitation `alpha` flown this step (rad/s^2, roll, pitch, yaw)
    /// taken into the absorbed means.
    pub(super) fn note_flown(&mut self, alpha: &Vector3<T>) {
        for (mi, k) in self.mean.iter_mut().zip(self.keep) {
            for (ma, x) in mi.iter_mut().zip(alpha.iter()) {
                for (m, p) in ma.iter_mut().zip(parts(*x)) {
                    *m = *m * k + p * (T::one() - k);
                }
            }
        }
    }

    /// This step's inverse radii ([`Misallocation::inv`]) for the plan's
    /// unscaled excitation over the horizon (`plan`, roll, pitch, yaw),
    /// each axis' loop gains `(kp, kd)`, the beams' weights on the axes
    /// (`beams`) and the radius `base(j)` of predicted step `j` (from 0)
    /// without the term.
    pub(super) fn radii<I: IntoIterator<Item = Vector3<T>>>(
        &mut self,
        plan: I,
        gains: [(T, T); 3],
        dt: T,
        beams: &[[T; 3]],
        base: impl Fn(usize) -> T,
    ) {
        let h = dt * dt * lit::<T>(0.5);
        let maps = gains.map(|(kp, kd)| {
            Matrix2::new(
                T::one() - kp * h,
                dt - kd * h,
                -(kp * dt),
                T::one() - kd * dt,
            )
        });
        let g = Vector2::new(h, dt);
        let sigmas = lit::<T>(TUBE_SIGMAS);
        let share = lit::<T>(MIN_RADIUS_SHARE);
        let inv_at = |j: usize, bound: T| {
            let b = base(j);
            T::one() / (b - bound).max(share * b)
        };
        let mut x = [[[Vector2::<T>::zeros(); 2]; 3]; 3];
        let (mut peak, mut filled) = (T::zero(), 0usize);
        let steps = plan.into_iter().take(MAX_HORIZON.min(TUBE_STEPS));
        for ((j, alpha), o) in steps.enumerate().zip(self.inv.iter_mut()) {
            let mut axis_var = [T::zero(); 3];
            let axes = x.iter_mut().zip(maps.iter());
            let coefs = self.sigma.iter().zip(self.mean.iter());
            for (((xi, m), (si, mi)), v) in axes.zip(coefs).zip(axis_var.iter_mut()) {
                for (((xa, sa), ma), al) in xi.iter_mut().zip(si).zip(mi).zip(alpha.iter()) {
                    for (((xs, ss), ms), p) in xa.iter_mut().zip(sa).zip(ma).zip(parts(*al)) {
                        *xs = m * *xs + g * (p - *ms);
                        let r = xs.x * *ss;
                        *v += r * r;
                    }
                }
            }
            let beam_var = beams
                .iter()
                .map(|w| {
                    w.iter()
                        .zip(axis_var)
                        .fold(T::zero(), |acc, (wk, vk)| acc + *wk * *wk * vk)
                })
                .fold(T::zero(), |a, b| a.max(b));
            peak = peak.max(sigmas * beam_var.sqrt());
            *o = inv_at(j, peak);
            filled = j + 1;
        }
        // Past the horizon (the stop tail) the bound is held.
        for (j, o) in self.inv.iter_mut().enumerate().skip(filled) {
            *o = inv_at(j, peak);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maneuver::{ExcitationPlan, ManeuverConfig};
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    use rand_pcg::Pcg64;

    fn knowing(scale: f64, misalign_rad: f64) -> ManeuverConfig {
        let mut cfg = ManeuverConfig::paper(ExcitationPlan::NONE);
        cfg.monitor.scale_sigma = scale;
        cfg.monitor.misalignment_rad = misalign_rad;
        cfg
    }

    fn term(cfg: &ManeuverConfig) -> Option<Misallocation<f64>> {
        let m = cfg.inertia_kg_m2;
        let alloc = Allocator::<f64>::new(&cfg.thrusters).ok()?;
        // The paper's pitch posterior (docs/guard.md) as every axis' floor.
        let floor = 1.6e-11 * 1.6e-11;
        Misallocation::new(
            cfg,
            &alloc,
            [m[0][0], m[1][1], m[2][2]],
            [floor; 3],
            [0.5e-9; 3],
        )
    }

    /// Exact thrusters and thrusters known to 1e-5 leave the guard as it
    /// was; the 1e-3 rad and 1e-2 of `dual-channel-misaligned` do not.
    #[test]
    fn off_for_well_known_thrusters_on_for_misaligned_ones() {
        assert!(term(&knowing(0.0, 0.0)).is_none());
        assert!(term(&knowing(1e-5, 1e-5)).is_none());
        assert!(term(&knowing(1e-2, 1e-3)).is_some());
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

    /// Each coefficient against the allocator's couple flown by thrusters
    /// drawn as the truth draws them (scale and a turn of the direction,
    /// exactly, not to first order): over 20,000 draws, the standard
    /// deviation of every axis' acceleration error per rad/s^2 of the
    /// excitation of each axis and sign, within 3%.
    #[test]
    fn coefficients_are_the_drawn_thrusters_error_of_the_couples() -> Result<(), &'static str> {
        const SCALE: f64 = 1e-2;
        const MISALIGN_RAD: f64 = 1e-3;
        const DRAWS: usize = 20_000;
        let cfg = knowing(SCALE, MISALIGN_RAD);
        let t = term(&cfg).ok_or("no term")?;
        let alloc = Allocator::<f64>::new(&cfg.thrusters).map_err(|_| "allocator")?;
        let m = cfg.inertia_kg_m2;
        let j = [m[0][0], m[1][1], m[2][2]];
        let mut rng = Pcg64::seed_from_u64(33);
        let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
        for (a, ja) in j.iter().enumerate() {
            for (sign, s) in [1.0, -1.0].into_iter().enumerate() {
                // The thrusts of 1e-9 rad/s^2 about axis `a`.
                let alpha = 1e-9;
                let mut torque = Vector3::zeros();
                *torque.get_mut(a).ok_or("axis")? = s * alpha * ja;
                let al = alloc
                    .allocate(&Vector3::zeros(), &torque)
                    .map_err(|_| "allocate")?;
                let mut var = Vector3::<f64>::zeros();
                for _ in 0..DRAWS {
                    let mut err = Vector3::zeros();
                    for (th, f) in cfg.thrusters.iter().zip(al.forces_n.iter()) {
                        let (r, u) = (Vector3::from(th.r_m), Vector3::from(th.dir));
                        let e1 = if u.x.abs() < 0.9 {
                            Vector3::x()
                        } else {
                            Vector3::y()
                        };
                        let p1 = u.cross(&e1).normalize();
                        let p2 = u.cross(&p1);
                        let flown =
                            rotate(u, p1 * (MISALIGN_RAD * n()) + p2 * (MISALIGN_RAD * n()));
                        err += (r.cross(&(flown * (1.0 + SCALE * n()))) - r.cross(&u)) * *f;
                    }
                    let acc = Vector3::new(err.x / j[0], err.y / j[1], err.z / j[2]) / alpha;
                    var += acc.component_mul(&acc) / DRAWS as f64;
                }
                for (i, v) in var.iter().enumerate() {
                    let model = t
                        .sigma
                        .get(i)
                        .and_then(|r| r.get(a))
                        .and_then(|r| r.get(sign))
                        .copied()
                        .ok_or("coefficient")?;
                    assert!(
                        (v.sqrt() / model - 1.0).abs() < 0.03,
                        "axis {i} from {a} sign {s}: drawn {}, model {model}",
                        v.sqrt()
                    );
                }
            }
        }
        Ok(())
    }

    /// The bound against the double integrator (no feedback): one
    /// coefficient `sigma`, a constant excitation `alpha` from rest with
    /// nothing absorbed leaves step `j` (from 1) at `alpha dt^2 j^2 / 2`,
    /// so its radius is `rho - 3 sigma alpha dt^2 j^2 / 2`, held past the
    /// horizon; once the mean has absorbed it all, the radius is `rho`.
    #[test]
    fn bound_is_the_double_integrators_response_at_three_sigma() {
        let (sigma, alpha, dt, rho) = (0.02, 1e-8, 0.1, 8.5e-9);
        let mut t = Misallocation::<f64> {
            sigma: [[[0.0; 2]; 3]; 3],
            keep: [0.0; 3],
            mean: [[[0.0; 2]; 3]; 3],
            inv: [0.0; TUBE_STEPS],
        };
        // Yaw's error from roll's positive part.
        t.sigma[2][0][0] = sigma;
        let plan = [Vector3::new(alpha, 0.0, 0.0); 10];
        let beam = [[0.0, 1.0, 1.0]];
        t.radii(plan, [(0.0, 0.0); 3], dt, &beam, |_| rho);
        for (j, inv) in t.inv.iter().enumerate() {
            let steps = (j + 1).min(10) as f64;
            let want = rho - TUBE_SIGMAS * sigma * alpha * dt * dt * steps * steps / 2.0;
            assert!(
                (1.0 / inv - want).abs() < 1e-12 * rho,
                "{j}: {} vs {want}",
                1.0 / inv
            );
        }
        // `keep` zero: the mean is the last flown excitation.
        t.note_flown(&Vector3::new(alpha, 0.0, 0.0));
        t.radii(plan, [(0.0, 0.0); 3], dt, &beam, |_| rho);
        assert!(t.inv.iter().all(|inv| (1.0 / inv - rho).abs() < 1e-15));
        // Pitch's own error does not tilt a beam that weighs pitch zero.
        t.sigma = [[[0.0; 2]; 3]; 3];
        t.sigma[1][0][0] = sigma;
        t.mean = [[[0.0; 2]; 3]; 3];
        t.radii(plan, [(0.0, 0.0); 3], dt, &[[0.0, 0.0, 1.0]], |_| rho);
        assert!(t.inv.iter().all(|inv| (1.0 / inv - rho).abs() < 1e-15));
    }

    /// The steady observer's absorption time against a direct run of the
    /// paper's pitch filter on a disturbance step: tens of seconds (the
    /// 33 s `knowledge.rs` names), and longer for a quieter bias walk.
    #[test]
    fn absorption_is_the_steady_filters_time_constant() {
        let n = absorb_steps(0.1, 0.42e-6 / 1823.0, 1e-12, 0.5e-9).unwrap_or(0);
        assert!((150..700).contains(&n), "{n}");
        let slower = absorb_steps(0.1, 0.42e-6 / 1823.0, 1e-13, 0.5e-9).unwrap_or(0);
        assert!(slower > n, "{slower} vs {n}");
    }
}
