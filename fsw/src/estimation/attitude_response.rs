//! Attitude-response dynamics model: the COM from the way the spacecraft
//! turns under a net force (beyond the paper; the physics of its eqs.
//! 22-23).
//!
//! The thrusters' torque about the true COM is `tau_nom - d x F_net`
//! (eq. 23 in the lever-arm order, see [`super::dyn_model`]), so a net
//! force commanded with no torque about the nominal point still turns the
//! spacecraft, with angular acceleration `J^-1 (F_net x d)`. The paper's
//! dynamics model looks for that term in the angular-acceleration output,
//! whose 1e-6 rad/s^2 of noise is five orders of magnitude above it (2e-4 N
//! x 200 um / 1823 kg m^2 = 2.2e-11 rad/s^2). This model integrates the
//! same torque balance twice and compares it with the beam-tilt angles,
//! whose 0.5 nrad resolve it: the limit is then the thrust noise's own
//! torque, which white per sample averages down over a net-force window.
//!
//! With one telescope, pitch (Y) and yaw (Z) only: roll sees only the star
//! tracker (5 urad), which carries nothing at this level, and the three
//! components of `d` are all observable from pitch and yaw (a force along
//! X gives `d_y` and `d_z`, along Y or Z gives `d_x`). With a second
//! telescope (the triangle's primary, [`TriangleResponse`]) roll is read
//! from the two beams' tilts at 0.65 nrad (60 deg), and roll (X) is a
//! third axis with its own torque balance: a force along Y then also
//! gives `d_z`, along Z `d_y`, on the axis of least inertia.
//!
//! State, per axis `i` in (pitch, yaw[, roll]): the angle from the line of sight
//! `theta_i` (nrad), its rate `omega_i` (nrad/s), the disturbance
//! acceleration `b_i` (nrad/s^2: gravity gradient, solar pressure, the
//! gyroscopic torque and the line of sight's own turning, which the loop's
//! feed-forward leaves) and its rate `b_dot_i` (nrad/s^3: those torques
//! drift smoothly over an orbit), then the COM offset `d` (um). Over a
//! step of length `dt` the commanded torque `tau` and the net force `F`
//! are held (zero-order hold, as the thrusters hold them), so
//! `theta_i'' = [J^-1 tau]_i + b_i + b_dot_i s + [J^-1 (F x d)]_i + w_i`
//! integrates exactly; `w` is the thrust noise of the firing thrusters,
//! white per step, torque `sum_k n_k (r_k x u_k)` with `n_k` of 1-sigma
//! `sigma_thrust`. The measurement is the tilt pair, `z = (theta_y,
//! theta_z) + v` with `v` of 1-sigma `sigma_tilt`; in the triangle also
//! the roll the two tilts give, `theta_x = (cos a tilt_y - tilt2_y) / sin
//! a` (`maneuver::control::roll_from_tilts_rad`), whose noise is `(cos a
//! v_y - v2_y) / sin a`: variance `sigma_tilt^2 (1 + cos^2 a) / sin^2 a`
//! and covariance `sigma_tilt^2 cos a / sin a` with the pitch tilt's
//! ([`roll_noise`]).

use nalgebra::{Matrix3, RealField, SMatrix, SVector, Vector2, Vector3};

use super::accel_model::LOCKOUT_SAMPLES;
use super::consider::thruster_error_covariance;
use super::kf::{ConstantKf, KfCounters, KfError, UpdateReport};
use crate::math::{lit, skew};
use protocol::units::{NRAD_PER_RAD, UM_PER_M};
use protocol::MAX_THRUSTERS;

/// Number of states with one telescope: four per axis (pitch, yaw), then
/// `d`.
pub const STATES: usize = 11;
/// Number of states with two: four per axis (pitch, yaw, roll), then `d`.
pub const STATES_TRIANGLE: usize = 15;

/// The body axis of each modelled axis in state order: pitch (Y), yaw
/// (Z), then roll (X) when two beams measure it.
const BODY_AXIS: [usize; 3] = [1, 2, 0];

/// The first state of axis `a` (0: pitch, 1: yaw, 2: roll).
const fn axis0(a: usize) -> usize {
    4 * a
}

/// The model with one telescope (pitch, yaw).
pub type PairResponse<T> = AttitudeResponse<T, 2, STATES>;
/// The model with two (pitch, yaw, roll).
pub type TriangleResponse<T> = AttitudeResponse<T, 3, STATES_TRIANGLE>;

/// Noise of the roll the two tilts give (`theta_x = (cos a tilt_y -
/// tilt2_y) / sin a`, each tilt of variance `var_tilt`, independent): its
/// variance and its covariance with the pitch tilt, `(var_tilt (1 + cos^2
/// a) / sin^2 a, var_tilt cos a / sin a)`.
pub fn roll_noise(var_tilt: f64, cos_a: f64, sin_a: f64) -> (f64, f64) {
    (
        var_tilt * (1.0 + cos_a * cos_a) / (sin_a * sin_a),
        var_tilt * cos_a / sin_a,
    )
}

/// Prior of everything but `d`: wide enough for any attitude the loop
/// holds on entry (10 urad, 1 urad/s) and any disturbance a calibration
/// would run in (10 nrad/s^2 is 1e-5 N m on 1000 kg m^2, twenty times the
/// gravity-gradient torque), so the first tilt samples set them.
const PRIOR_SIGMA: [f64; 4] = [1e4, 1e3, 10.0, 1e-3];

/// The prior variances of the attitude states of every axis, in state
/// order (at start-up and at a re-opening).
fn attitude_prior<T: RealField + Copy, const N: usize>() -> [T; N] {
    core::array::from_fn(|k| {
        let s = PRIOR_SIGMA.get(k % 4).copied().unwrap_or(0.0);
        lit(s * s)
    })
}

/// What the model needs to know of the spacecraft, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeResponseConfig {
    /// Inverse inertia about the COM, body (1/(kg m^2)).
    pub inertia_inv: [[f64; 3]; 3],
    /// Thrusters in the layout.
    pub n_thrusters: usize,
    /// Thrust noise per firing thruster per step (N).
    pub thrust_noise_n: f64,
    /// Tilt noise per sample (rad).
    pub sigma_tilt_rad: f64,
    /// Random walk of `b_dot` (rad/s^3 per sqrt(s)).
    pub disturbance_walk_rad_s3_rt_s: f64,
    /// Prior 1-sigma of each component of `d` (m).
    pub prior_sigma_d_m: f64,
    /// Thruster directions (body, unit), the first `n_thrusters` of them.
    pub thruster_dir: [[f64; 3]; MAX_THRUSTERS],
    /// Thruster positions (body, m), the first `n_thrusters` of them.
    pub thruster_pos_m: [[f64; 3]; MAX_THRUSTERS],
    /// 1-sigma of each thruster's direction error the model carries, rad.
    pub misalignment_known_rad: f64,
    /// 1-sigma of each thruster's scale error the model carries.
    pub scale_known: f64,
    /// The second telescope's line of sight from body +X about body +Z,
    /// rad: `Some` for [`TriangleResponse`] (roll measured), `None` for
    /// [`PairResponse`].
    pub beam2_azimuth_rad: Option<f64>,
}

/// Columns of the consider sensitivity: three error components per
/// thruster (as in [`super::consider`]).
pub const COLUMNS: usize = 3 * MAX_THRUSTERS;

/// What the model cannot separate from the thrusters' errors: a thruster
/// `j` that pushes with `f_j (u_j + eps_j)` instead of `f_j u_j` (`eps_j`
/// two direction components of 1-sigma `sigma_dir` and one along `u_j` of
/// 1-sigma `sigma_scale`, constant over the run) adds the torque
/// `f_j r_j x eps_j`, which a net-force window turns into exactly the
/// signature of `d x F_net` (the same thrusters make both). The filter does
/// not estimate the errors (a Schmidt consider filter): it carries their
/// covariance `C` and the cross-covariance `P_xe` of its state with them.
/// With `x' = Phi x + B eps + ...` (`B` the torque of each error component
/// integrated like the thrust noise) the prediction adds `Phi P_xe B^T +
/// B P_xe^T Phi^T + B C B^T` to the state covariance and makes `P_xe' =
/// Phi P_xe + B C`; an update, whose tilt does not depend on `eps`
/// directly, makes `P_xe <- (I - K H) P_xe`. The gain then knows how far
/// its own torque balance can be off (at 1e-2 of scale error, far further
/// than the thrust noise), and the covariance of `d` it reports includes
/// what the errors leave.
#[derive(Debug, Clone)]
struct Consider<T: RealField + Copy, const S: usize> {
    /// `P_xe`, internal state units per unit error.
    pxe: SMatrix<T, S, COLUMNS>,
    /// `C_j`, dimensionless.
    cov: [Matrix3<T>; MAX_THRUSTERS],
    /// `[r_j x]`, m.
    skew_r: [Matrix3<T>; MAX_THRUSTERS],
}

/// The attitude-response filter over `AX` axes (2: pitch, yaw; 3: and
/// roll) and `S = 4 AX + 3` states.
#[derive(Debug, Clone)]
pub struct AttitudeResponse<T: RealField + Copy, const AX: usize = 2, const S: usize = STATES> {
    kf: ConstantKf<T, S>,
    /// Rows Y, Z (and X) of `J^-1`, nrad/s^2 per N m.
    jinv_yz: SMatrix<T, AX, 3>,
    /// Each thruster's torque arm `r_k x u_k` (m), zero beyond the layout.
    arms: [Vector3<T>; MAX_THRUSTERS],
    n_thrusters: usize,
    /// `sigma_thrust^2`, N^2.
    var_thrust: T,
    /// `sigma_tilt^2`, nrad^2.
    var_tilt: T,
    /// The roll measurement's variance and its covariance with the pitch
    /// tilt ([`roll_noise`]), nrad^2; zero with one telescope.
    roll_noise: (T, T),
    /// `walk^2`, (nrad/s^3)^2 per s.
    var_walk: T,
    /// `None` when the thrusters are taken as exact.
    consider: Option<Consider<T, S>>,
    /// Times the attitude states were re-opened after a lock-out.
    reopened: u32,
}

impl<T: RealField + Copy, const AX: usize, const S: usize> AttitudeResponse<T, AX, S> {
    /// Index of `d_x`; `d_y`, `d_z` follow.
    const D0: usize = 4 * AX;

    /// A filter at rest with the priors above and `d = 0`.
    pub fn new(cfg: &AttitudeResponseConfig) -> Result<Self, KfError> {
        let mut m = Self::blank();
        m.init(cfg)?;
        Ok(m)
    }

    /// Nothing configured yet: only a place for [`AttitudeResponse::init`]
    /// to fill (the estimator builds its models where they stay).
    pub(crate) fn blank() -> Self {
        Self {
            kf: ConstantKf::blank(),
            jinv_yz: SMatrix::zeros(),
            arms: [Vector3::zeros(); MAX_THRUSTERS],
            n_thrusters: 0,
            var_thrust: T::zero(),
            var_tilt: T::zero(),
            roll_noise: (T::zero(), T::zero()),
            var_walk: T::zero(),
            consider: None,
            reopened: 0,
        }
    }

    /// [`AttitudeResponse::new`] in place; after an error `self` is not a
    /// usable filter (the estimator then drops it).
    pub(crate) fn init(&mut self, cfg: &AttitudeResponseConfig) -> Result<(), KfError> {
        let sd = cfg.prior_sigma_d_m * UM_PER_M;
        let mut p0 = SMatrix::<T, S, S>::zeros();
        for (i, v) in attitude_prior::<T, S>()
            .into_iter()
            .take(Self::D0)
            .enumerate()
        {
            set(&mut p0, i, i, v);
        }
        for i in Self::D0..S {
            if let Some(v) = p0.get_mut((i, i)) {
                *v = lit(sd * sd);
            }
        }
        let jinv = Matrix3::from_fn(|i, j| {
            cfg.inertia_inv
                .get(i)
                .and_then(|r| r.get(j))
                .map_or(f64::NAN, |v| v * NRAD_PER_RAD)
        });
        let mut arms = [Vector3::zeros(); MAX_THRUSTERS];
        for ((o, r), u) in arms
            .iter_mut()
            .zip(cfg.thruster_pos_m.iter())
            .zip(cfg.thruster_dir.iter())
            .take(cfg.n_thrusters)
        {
            let a = Vector3::from(*r).cross(&Vector3::from(*u));
            if !a.iter().all(|v| v.is_finite()) {
                return Err(KfError::NonFiniteInput);
            }
            *o = a.map(lit);
        }
        let tilt = cfg.sigma_tilt_rad * NRAD_PER_RAD;
        let walk = cfg.disturbance_walk_rad_s3_rt_s * NRAD_PER_RAD;
        // Roll is modelled exactly when two beams measure it.
        let roll = match cfg.beam2_azimuth_rad {
            Some(a) if AX == 3 => {
                let (c, s) = (libm::cos(a), libm::sin(a));
                (s != 0.0).then(|| roll_noise(tilt * tilt, c, s))
            }
            None if AX == 2 => Some((0.0, 0.0)),
            _ => None,
        };
        let ok = jinv.iter().all(|v| v.is_finite())
            && tilt.is_finite()
            && tilt > 0.0
            && walk.is_finite()
            && cfg.n_thrusters <= MAX_THRUSTERS
            && S == 4 * AX + 3
            && roll.is_some_and(|(v, c)| v.is_finite() && c.is_finite());
        let Some((roll_var, roll_cov)) = roll.filter(|_| ok) else {
            return Err(KfError::NonFiniteInput);
        };
        self.kf.init(SVector::zeros(), p0)?;
        self.jinv_yz = SMatrix::<f64, AX, 3>::from_fn(|i, j| {
            BODY_AXIS
                .get(i)
                .and_then(|&r| jinv.get((r, j)))
                .copied()
                .unwrap_or(f64::NAN)
        })
        .map(lit);
        self.arms = arms;
        self.n_thrusters = cfg.n_thrusters;
        self.var_thrust = lit(cfg.thrust_noise_n * cfg.thrust_noise_n);
        self.var_tilt = lit(tilt * tilt);
        self.roll_noise = (lit(roll_var), lit(roll_cov));
        self.var_walk = lit(walk * walk);
        self.init_consider(cfg)?;
        self.reopened = 0;
        Ok(())
    }

    /// The consider state, built where it stays; `None` when both sigmas
    /// are zero (then nothing is computed and the model is what it is
    /// without it).
    fn init_consider(&mut self, cfg: &AttitudeResponseConfig) -> Result<(), KfError> {
        let (sd, ss) = (cfg.misalignment_known_rad, cfg.scale_known);
        if !(sd.is_finite() && ss.is_finite() && sd >= 0.0 && ss >= 0.0) {
            return Err(KfError::NonFiniteInput);
        }
        if sd == 0.0 && ss == 0.0 {
            self.consider = None;
            return Ok(());
        }
        let c = self.consider.insert(Consider {
            pxe: SMatrix::zeros(),
            cov: [Matrix3::zeros(); MAX_THRUSTERS],
            skew_r: [Matrix3::zeros(); MAX_THRUSTERS],
        });
        for ((cv, k), (d, r)) in c
            .cov
            .iter_mut()
            .zip(c.skew_r.iter_mut())
            .zip(cfg.thruster_dir.iter().zip(cfg.thruster_pos_m.iter()))
            .take(cfg.n_thrusters)
        {
            *cv = thruster_error_covariance(d, sd, ss)
                .ok_or(KfError::NonFiniteInput)?
                .map(lit);
            *k = skew(&Vector3::from(*r)).map(lit);
        }
        Ok(())
    }

    /// Carry the state over a step of `dt_s` in which the thrusters held
    /// the torque `torque_nm` (body, about the nominal COM, N m), the net
    /// force `force_n` (body, N) and each thruster its force `thrust_n`
    /// (a thruster at 0 is off and adds no noise).
    pub fn propagate(
        &mut self,
        dt_s: f64,
        torque_nm: &Vector3<T>,
        force_n: &Vector3<T>,
        thrust_n: &[f64; MAX_THRUSTERS],
    ) -> Result<(), KfError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(KfError::NonFiniteInput);
        }
        let dt = lit::<T>(dt_s);
        let half = lit::<T>(0.5);
        let dt2 = dt * dt * half;
        let dt3 = dt * dt * dt / lit::<T>(6.0);
        // nrad/s^2 from the commanded torque, and per um of d (F x d with
        // d in um is 1e-6 N m per um).
        let u: SVector<T, AX> = self.jinv_yz * torque_nm;
        let c: SMatrix<T, AX, 3> = self.jinv_yz * skew(force_n) * lit::<T>(1.0 / UM_PER_M);
        let mut phi = SMatrix::<T, S, S>::identity();
        let mut inc = SVector::<T, S>::zeros();
        for a in 0..AX {
            let (th, om, b, bd) = (axis0(a), axis0(a) + 1, axis0(a) + 2, axis0(a) + 3);
            let ua = u.get(a).copied().unwrap_or_else(T::zero);
            set(&mut phi, th, om, dt);
            set(&mut phi, th, b, dt2);
            set(&mut phi, th, bd, dt3);
            set(&mut phi, om, b, dt);
            set(&mut phi, om, bd, dt2);
            set(&mut phi, b, bd, dt);
            for k in 0..3 {
                let ck = c.get((a, k)).copied().unwrap_or_else(T::zero);
                set(&mut phi, th, Self::D0 + k, dt2 * ck);
                set(&mut phi, om, Self::D0 + k, dt * ck);
            }
            if let Some(v) = inc.get_mut(th) {
                *v = dt2 * ua;
            }
            if let Some(v) = inc.get_mut(om) {
                *v = dt * ua;
            }
        }
        let mut q = self.process_noise(dt, thrust_n);
        match self.consider.as_mut() {
            Some(c) => {
                let next_pxe = c.propagate(&phi, &self.jinv_yz, dt, thrust_n, &mut q);
                self.kf.propagate(&phi, &inc, &q)?;
                c.pxe = next_pxe;
                Ok(())
            }
            None => self.kf.propagate(&phi, &inc, &q),
        }
    }

    /// Thrust noise of the firing thrusters, held over the step (input
    /// `G = (dt^2/2, dt)` per axis, correlated between the axes as the
    /// arms make it), and the integrated random walk of the disturbance.
    fn process_noise(&self, dt: T, thrust_n: &[f64; MAX_THRUSTERS]) -> SMatrix<T, S, S> {
        let mut sig_tau = Matrix3::<T>::zeros();
        for (arm, f) in self.arms.iter().zip(thrust_n.iter()).take(self.n_thrusters) {
            if *f > 0.0 {
                sig_tau += arm * arm.transpose();
            }
        }
        let sig_alpha: SMatrix<T, AX, AX> =
            self.jinv_yz * sig_tau * self.jinv_yz.transpose() * self.var_thrust;
        let g = [dt * dt * lit::<T>(0.5), dt];
        let mut q = SMatrix::<T, S, S>::zeros();
        for a in 0..AX {
            for b in 0..AX {
                let s = sig_alpha.get((a, b)).copied().unwrap_or_else(T::zero);
                for (i, gi) in g.iter().enumerate() {
                    for (j, gj) in g.iter().enumerate() {
                        set(&mut q, axis0(a) + i, axis0(b) + j, *gi * *gj * s);
                    }
                }
            }
        }
        // White noise of density walk^2 on d(b_dot)/dt, integrated.
        let w = self.var_walk;
        for a in 0..AX {
            let (b, bd) = (axis0(a) + 2, axis0(a) + 3);
            set(&mut q, b, b, w * dt * dt * dt / lit::<T>(3.0));
            set(&mut q, b, bd, w * dt * dt * lit::<T>(0.5));
            set(&mut q, bd, b, w * dt * dt * lit::<T>(0.5));
            set(&mut q, bd, bd, w * dt);
        }
        q
    }

    /// Update with `M` measurements of the angles, `z = H x + v` with `v`
    /// of covariance `r` (nrad, nrad^2); rejected when `gate` is given
    /// (chi-square, `M` degrees of freedom) and the NIS exceeds it.
    fn update_with<const M: usize>(
        &mut self,
        z: &SVector<T, M>,
        h: &SMatrix<T, M, S>,
        r: &SMatrix<T, M, M>,
        gate: Option<T>,
    ) -> Result<UpdateReport<T>, KfError> {
        let (rep, k) = self.kf.update_with_gain(z, h, r, gate)?;
        if let (Some(c), Some(k)) = (self.consider.as_mut(), k) {
            let hp: SMatrix<T, M, COLUMNS> = h * c.pxe;
            c.pxe -= k * hp;
        }
        if self.kf.gated_in_a_row() >= LOCKOUT_SAMPLES {
            self.reopen_attitude();
        }
        Ok(rep)
    }

    /// Lock-out recovery, as the accelerometer model's: after
    /// [`LOCKOUT_SAMPLES`] gated tilts in a row the angle, rate and
    /// disturbance states no longer follow the beam (measured: one sample
    /// gated in the first two seconds, while those states still converge,
    /// left a run gating 40% of its tilts for 1400 s) and nothing brings
    /// them back, since a gated sample corrects nothing. They are re-opened
    /// to their prior, their correlations with `d` and the thrusters'
    /// errors dropped; `d` keeps its estimate and covariance, which the
    /// samples before the lock-out earned.
    fn reopen_attitude(&mut self) {
        let prior = attitude_prior::<T, S>();
        self.kf
            .reopen_states(0, prior.get(..Self::D0).unwrap_or(&[]));
        if let Some(c) = self.consider.as_mut() {
            for i in 0..Self::D0 {
                c.pxe.row_mut(i).fill(T::zero());
            }
        }
        self.reopened = self.reopened.saturating_add(1);
    }

    /// Times the attitude states were re-opened after a lock-out.
    pub fn reopened(&self) -> u32 {
        self.reopened
    }

    /// `d` (m) and its covariance (m^2).
    pub fn d_m(&self) -> (Vector3<T>, Matrix3<T>) {
        let s = lit::<T>(1.0 / UM_PER_M);
        let x = self.kf.state();
        let p = self.kf.covariance();
        let d0 = Self::D0;
        let d = Vector3::from_fn(|i, _| x.get(d0 + i).copied().unwrap_or_else(T::zero) * s);
        let c = Matrix3::from_fn(|i, j| {
            p.get((d0 + i, d0 + j)).copied().unwrap_or_else(T::zero) * (s * s)
        });
        (d, c)
    }

    /// The underlying filter (internal units: nrad, s, um).
    pub fn filter(&self) -> &ConstantKf<T, S> {
        &self.kf
    }
}

impl<T: RealField + Copy, const AX: usize, const S: usize> AttitudeResponse<T, AX, S> {
    /// Update with the tilt pair (pitch, yaw), rad; rejected when `gate`
    /// is given (chi-square, 2 degrees of freedom) and the NIS exceeds it.
    /// In the triangle, what a sample without the second tilt gives.
    pub fn update(
        &mut self,
        tilt_rad: &[f64; 2],
        gate: Option<T>,
    ) -> Result<UpdateReport<T>, KfError> {
        let z = Vector2::new(
            lit::<T>(tilt_rad[0] * NRAD_PER_RAD),
            lit::<T>(tilt_rad[1] * NRAD_PER_RAD),
        );
        let mut h = SMatrix::<T, 2, S>::zeros();
        set(&mut h, 0, axis0(0), T::one());
        set(&mut h, 1, axis0(1), T::one());
        let r = SMatrix::<T, 2, 2>::identity() * self.var_tilt;
        self.update_with(&z, &h, &r, gate)
    }
}

impl<T: RealField + Copy> TriangleResponse<T> {
    /// Update with the tilt pair (pitch, yaw) and the roll the two tilts
    /// give, rad, its noise correlated with the pitch tilt's
    /// ([`roll_noise`]); rejected when `gate` is given (chi-square, 3
    /// degrees of freedom) and the NIS exceeds it.
    pub fn update_with_roll(
        &mut self,
        tilt_rad: &[f64; 2],
        roll_rad: f64,
        gate: Option<T>,
    ) -> Result<UpdateReport<T>, KfError> {
        let z = Vector3::new(
            lit::<T>(tilt_rad[0] * NRAD_PER_RAD),
            lit::<T>(tilt_rad[1] * NRAD_PER_RAD),
            lit::<T>(roll_rad * NRAD_PER_RAD),
        );
        let mut h = SMatrix::<T, 3, STATES_TRIANGLE>::zeros();
        for a in 0..3 {
            set(&mut h, a, axis0(a), T::one());
        }
        let (var_roll, cov_pitch_roll) = self.roll_noise;
        let mut r = Matrix3::<T>::identity() * self.var_tilt;
        set(&mut r, 2, 2, var_roll);
        set(&mut r, 0, 2, cov_pitch_roll);
        set(&mut r, 2, 0, cov_pitch_roll);
        self.update_with(&z, &h, &r, gate)
    }
}

/// The model as the spacecraft's telescopes make it: one (pitch, yaw) or
/// two (roll too), chosen by the configuration's second line of sight.
#[derive(Debug, Clone)]
pub(crate) enum AnyResponse<T: RealField + Copy> {
    Pair(PairResponse<T>),
    Triangle(TriangleResponse<T>),
}

/// The gates of [`AnyResponse::update`]: chi-square at 2 degrees of
/// freedom (the tilt pair) and at 3 (with roll); `None` without a gate.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ResponseGates<T> {
    pub tilts: Option<T>,
    pub with_roll: Option<T>,
}

impl<T: RealField + Copy> AnyResponse<T> {
    /// Nothing configured yet (one telescope until [`AnyResponse::init`]).
    pub(crate) fn blank() -> Self {
        Self::Pair(AttitudeResponse::blank())
    }

    /// The model `cfg` asks for, in place.
    pub(crate) fn init(&mut self, cfg: &AttitudeResponseConfig) -> Result<(), KfError> {
        let two = cfg.beam2_azimuth_rad.is_some();
        if two != matches!(self, Self::Triangle(_)) {
            *self = if two {
                Self::Triangle(AttitudeResponse::blank())
            } else {
                Self::Pair(AttitudeResponse::blank())
            };
        }
        match self {
            Self::Pair(m) => m.init(cfg),
            Self::Triangle(m) => m.init(cfg),
        }
    }

    /// [`AttitudeResponse::propagate`].
    pub(crate) fn propagate(
        &mut self,
        dt_s: f64,
        torque_nm: &Vector3<T>,
        force_n: &Vector3<T>,
        thrust_n: &[f64; MAX_THRUSTERS],
    ) -> Result<(), KfError> {
        match self {
            Self::Pair(m) => m.propagate(dt_s, torque_nm, force_n, thrust_n),
            Self::Triangle(m) => m.propagate(dt_s, torque_nm, force_n, thrust_n),
        }
    }

    /// The tilt pair, and the roll the two tilts give when both were
    /// valid and the model has roll; with the measurements' number (the
    /// NIS's degrees of freedom).
    pub(crate) fn update(
        &mut self,
        tilt_rad: &[f64; 2],
        roll_rad: Option<f64>,
        gates: ResponseGates<T>,
    ) -> Result<(UpdateReport<T>, u8), KfError> {
        match (self, roll_rad) {
            (Self::Pair(m), _) => Ok((m.update(tilt_rad, gates.tilts)?, 2)),
            (Self::Triangle(m), Some(r)) => {
                Ok((m.update_with_roll(tilt_rad, r, gates.with_roll)?, 3))
            }
            (Self::Triangle(m), None) => Ok((m.update(tilt_rad, gates.tilts)?, 2)),
        }
    }

    /// [`AttitudeResponse::d_m`].
    pub(crate) fn d_m(&self) -> (Vector3<T>, Matrix3<T>) {
        match self {
            Self::Pair(m) => m.d_m(),
            Self::Triangle(m) => m.d_m(),
        }
    }

    /// The filter's counters, its last update and the re-openings.
    pub(crate) fn report(&self) -> (KfCounters, Option<UpdateReport<T>>, u32) {
        match self {
            Self::Pair(m) => (m.kf.counters(), m.kf.last_report(), m.reopened),
            Self::Triangle(m) => (m.kf.counters(), m.kf.last_report(), m.reopened),
        }
    }
}

impl<T: RealField + Copy, const S: usize> Consider<T, S> {
    /// The step's `B` (each error component's torque `f_j [r_j x] e` as an
    /// acceleration on each axis, integrated over the step like the
    /// commanded torque): adds the errors' share to the process noise `q`
    /// (from `P_xe` before the step) and returns `P_xe` after it.
    fn propagate<const AX: usize>(
        &self,
        phi: &SMatrix<T, S, S>,
        jinv_yz: &SMatrix<T, AX, 3>,
        dt: T,
        thrust_n: &[f64; MAX_THRUSTERS],
        q: &mut SMatrix<T, S, S>,
    ) -> SMatrix<T, S, COLUMNS> {
        let g = [dt * dt * lit::<T>(0.5), dt];
        let mut b = SMatrix::<T, S, COLUMNS>::zeros();
        for (j, (f, kr)) in thrust_n.iter().zip(self.skew_r.iter()).enumerate() {
            if *f == 0.0 {
                continue;
            }
            let bj: SMatrix<T, AX, 3> = jinv_yz * kr * lit::<T>(*f);
            for a in 0..AX {
                for (i, gi) in g.iter().enumerate() {
                    for e in 0..3 {
                        if let Some(v) = bj.get((a, e)) {
                            set(&mut b, axis0(a) + i, 3 * j + e, *gi * *v);
                        }
                    }
                }
            }
        }
        let mut bc = SMatrix::<T, S, COLUMNS>::zeros();
        for (j, c) in self.cov.iter().enumerate() {
            let bj = b.fixed_view::<S, 3>(0, 3 * j);
            bc.fixed_view_mut::<S, 3>(0, 3 * j).copy_from(&(bj * c));
        }
        let phi_pxe = phi * self.pxe;
        let cross = phi_pxe * b.transpose();
        *q += cross + cross.transpose() + bc * b.transpose();
        phi_pxe + bc
    }
}

/// `m[(i, j)] = v`, out-of-range indices ignored (they cannot occur for
/// the fixed sizes here, and the hot path must not be able to panic).
fn set<T: RealField + Copy, const R: usize, const C: usize>(
    m: &mut SMatrix<T, R, C>,
    i: usize,
    j: usize,
    v: T,
) {
    if let Some(e) = m.get_mut((i, j)) {
        *e = v;
    }
}
