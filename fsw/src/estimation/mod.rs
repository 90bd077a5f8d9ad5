//! Onboard COM identification (paper section 3).
//!
//! One entry point, [`Estimator`]: feed it one decoded sensor frame plus the
//! command that was applied ([`EstimatorInput`]) per control step, read the
//! current estimate with its 1-sigma and health ([`EstimateSummary`]).
//!
//! Default pipeline (what the physics allows: docs/design.md, "Estimator"):
//! - accelerometer model ([`accel_model`]): a 9-state Kalman filter over
//!   `[l, alpha, beta]` with `H_k = [A_k, t_k I, I]`, the regressor built
//!   from `omega_dot = J^-1 (tau_cmd - omega x J omega)` (the measured
//!   angular acceleration is 10-650x noisier than the maneuver's own
//!   `omega_dot`, and errors in the regressor shrink the estimate);
//! - dynamics model ([`dyn_model`]): a 3-state filter over `d` with
//!   `H = [F_net x]`, informative only under a net force;
//! - innovation gate at a chi-square critical value ([`chi2`]) as the
//!   per-measurement outlier test;
//! - inverse-variance fusion ([`fusion`]) from each model's covariance.
//!
//! Paper-literal options: the measured `omega_dot` in the regressor, the
//! per-sample inversions (eq. 50 and the minimum-norm reading of eq. 52)
//! with Mahalanobis outlier rejection on the buffered results of both models
//! ([`outlier`]) and `H = I` Kalman preprocessing, and fixed fusion weights.
//!
//! Sign convention: `d` is the offset from the nominal to the true COM
//! (body, m); the test mass sits at the nominal COM, so `l = -d`.

pub mod accel_model;
pub mod attitude_response;
mod build;
pub mod chi2;
pub mod consider;
pub mod dyn_model;
pub mod fusion;
mod interface;
pub mod kf;
pub mod outlier;
pub mod scaling;
mod summary;
pub mod ud;
mod ud_factor;

use nalgebra::{Matrix3, RealField, Vector3};

use crate::math::{lit, to_f64, vec3_from_f64};
use crate::time::{single, Instant};
use accel_model::{per_sample_inversion, rotation_regressor, AccelModel};
use attitude_response::{AnyResponse, ResponseGates};
use dyn_model::{
    euler_angular_acceleration, min_norm_offset, torque_residual, DirectFilter, DynModel,
};
pub use interface::{
    DynOmegaDotSource, EstimatorConfig, EstimatorError, EstimatorInput, FusionWeights,
    OmegaDotSource,
};
use outlier::{OutlierFilter, OutlierVerdict};
use protocol::MAX_THRUSTERS;
use summary::{model_estimate, with_counters};
pub use summary::{EstimateSummary, ModelEstimate};

/// Health bits of [`EstimateSummary::health`].
pub mod health {
    /// No accelerometer update has been accepted yet.
    pub const NO_ACCEL_DATA: u16 = 1 << 0;
    /// The last step had no net force: the dynamics model got no information.
    pub const DYN_NO_NET_FORCE: u16 = 1 << 1;
    /// The dynamics model's 1-sigma is still above half its prior on some
    /// axis: its information is negligible.
    pub const DYN_WEAK_INFORMATION: u16 = 1 << 2;
    /// The innovation gate rejected the last accelerometer update.
    pub const ACCEL_GATED: u16 = 1 << 3;
    /// The innovation gate rejected the last dynamics update.
    pub const DYN_GATED: u16 = 1 << 4;
    /// A filter update failed at the last step (state kept).
    pub const FILTER_ERROR: u16 = 1 << 5;
    /// The per-sample inversion found `A` singular at the last step.
    pub const INVERSION_SINGULAR: u16 = 1 << 6;
    /// The outlier test rejected a result at the last step.
    pub const OUTLIER_REJECTED: u16 = 1 << 7;
    /// Fusion failed; the fused estimate is the accelerometer model's.
    pub const FUSION_FALLBACK: u16 = 1 << 8;
    /// The last frame was marked invalid and skipped.
    pub const INVALID_FRAME: u16 = 1 << 9;
    /// A model's innovations no longer fit its own covariance (running
    /// mean of its normalised innovation squared over about
    /// [`super::CONSISTENCY_WINDOW`] samples above [`super::NIS_LIMIT`]
    /// times its degrees of freedom): the fusion leaves it out.
    pub const FUSION_EXCLUDED: u16 = 1 << 10;
}

/// Samples over which a model's innovation statistics are averaged
/// (exponentially) for the fusion's consistency check.
pub const CONSISTENCY_WINDOW: f64 = 600.0;
/// [`CONSISTENCY_WINDOW`] as a count.
const WINDOW_SAMPLES: u32 = CONSISTENCY_WINDOW as u32;
/// A model whose mean NIS per degree of freedom exceeds this is left out
/// of the fusion. For a consistent model the mean over 600 samples of a
/// chi-square per degree of freedom is 1 with a 1-sigma of about 0.05
/// (2 or 3 degrees of freedom), so 1.5 is ten sigmas off: a model that
/// passes is fused, one whose innovation variance is 1.5 times what its
/// covariance says is not.
pub const NIS_LIMIT: f64 = 1.5;
/// Each sample's NIS per degree of freedom is capped at this before it is
/// averaged, so that outliers (which the gate rejects) cannot push a
/// consistent model out: a spike in 1% of the samples adds at most 0.03.
pub const NIS_CAP: f64 = 4.0;

/// Running mean of a model's NIS per degree of freedom (capped), every
/// update counted (a gated one too: a gate rejecting sample after sample
/// is the inconsistency itself). In `T`: in f64 the operations it had in
/// f64; in f32 the mean's rounding (a few 1e-8 a sample, forgotten over
/// the window) is nothing against the 0.5 between a consistent model's 1
/// and [`NIS_LIMIT`], which is all it is read for.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Consistency<T> {
    mean: T,
    samples: u32,
}

impl<T: RealField + Copy> Consistency<T> {
    fn new() -> Self {
        Self {
            mean: T::one(),
            samples: 0,
        }
    }

    fn add(&mut self, nis: T, dof: T) {
        if !nis.is_finite() {
            return;
        }
        self.samples = self.samples.saturating_add(1);
        // Plain mean until the window is full, then exponential.
        let w = T::one() / count::<T>(self.samples.min(WINDOW_SAMPLES));
        self.mean += w * ((nis / dof).min(lit(NIS_CAP)) - self.mean);
    }

    /// Too few samples say nothing: a model is trusted until its window
    /// is full.
    fn fits(&self) -> bool {
        self.samples < WINDOW_SAMPLES || self.mean <= lit(NIS_LIMIT)
    }
}

/// A count in `T`: in f64 `f64::from(n)` as before; in f32 the hardware
/// conversion (exact to 2^24) rather than a software-double one.
fn count<T: RealField + Copy>(n: u32) -> T {
    if single::<T>() {
        nalgebra::convert(n as f32)
    } else {
        lit(f64::from(n))
    }
}

/// The configuration's noise figures a step uses, in `T`, made once: the
/// step multiplies them in `T`, so in f64 it does the operations it did
/// on the same values (the f64 build's numbers do not move) and in f32
/// no software double.
#[derive(Debug, Clone, Copy)]
struct StepNoise<T> {
    /// Accelerometer white noise variance, (m/s^2)^2.
    sigma_accel_m2_s4: T,
    /// Thrust noise per firing thruster over the mass, m/s^2.
    thrust_accel_m_s2: T,
    /// [`EstimatorConfig::thrust_noise_axis_fraction`].
    axis_fraction: T,
    /// Thrust noise times the thruster arm, N m.
    thrust_torque_nm: T,
    /// [`EstimatorConfig::process_noise_d_m2_s`].
    q_d_m2_s: T,
    /// [`EstimatorConfig::process_noise_bias_m2_s5`].
    q_bias_m2_s5: T,
    /// [`EstimatorConfig::min_net_force_n`].
    min_net_force_n: T,
    /// [`EstimatorConfig::sigma_ang_accel_rad_s2`].
    sigma_ang_accel_rad_s2: T,
    /// [`EstimatorConfig::sigma_gyro_rad_s`].
    sigma_gyro_rad_s: T,
    /// A quarter of the prior variance of `d`, m^2: where the dynamics
    /// model's information is still weak.
    weak_variance_m2: T,
}

impl<T: RealField + Copy> StepNoise<T> {
    fn of(cfg: &EstimatorConfig) -> Self {
        let sa = lit::<T>(cfg.sigma_accel_m_s2);
        Self {
            sigma_accel_m2_s4: sa * sa,
            thrust_accel_m_s2: lit::<T>(cfg.thrust_noise_n) / lit::<T>(cfg.mass_kg),
            axis_fraction: lit(cfg.thrust_noise_axis_fraction),
            thrust_torque_nm: lit::<T>(cfg.thrust_noise_n) * lit::<T>(cfg.thruster_arm_m),
            q_d_m2_s: lit(cfg.process_noise_d_m2_s),
            q_bias_m2_s5: lit(cfg.process_noise_bias_m2_s5),
            min_net_force_n: lit(cfg.min_net_force_n),
            sigma_ang_accel_rad_s2: lit(cfg.sigma_ang_accel_rad_s2),
            sigma_gyro_rad_s: lit(cfg.sigma_gyro_rad_s),
            weak_variance_m2: lit(0.25 * cfg.initial_sigma_d_m * cfg.initial_sigma_d_m),
        }
    }
}

/// The instant of a sample at `t_s`: in f32 with its nanoseconds
/// ([`crate::time::ns_from_s`], integer only), which the f32 build's time arithmetic
/// uses; in f64 the seconds alone, as before.
fn sample_instant<T>(t_s: f64) -> Instant {
    if single::<T>() {
        Instant::from_s(t_s)
    } else {
        Instant { s: t_s, ns: 0 }
    }
}

/// `now - last`, s, in `T`: in f64 the seconds' difference as before; in
/// f32 the nanoseconds' (exact) over 1e9 (exact in f32), one rounding.
fn elapsed_s<T: RealField + Copy>(last: Instant, now: Instant) -> T {
    if single::<T>() {
        let dt_ns = now.ns.saturating_sub(last.ns);
        nalgebra::convert(dt_ns as f32 / 1e9_f32)
    } else {
        lit(now.s - last.s)
    }
}

/// `now` is after `last`: in f32 by the nanoseconds, in f64 by the
/// seconds (two seconds less than half a nanosecond apart are the same
/// instant in f32: the frames' times are whole nanoseconds).
fn after<T>(now: Instant, last: Instant) -> bool {
    if single::<T>() {
        now.ns > last.ns
    } else {
        now.s > last.s
    }
}

/// Paper-literal per-sample path of one model.
#[derive(Debug, Clone)]
struct InversionPath<T: RealField + Copy> {
    filter: DirectFilter<T>,
    rejected_outlier: u32,
    errors: u32,
}

/// The onboard COM estimator.
#[derive(Debug, Clone)]
pub struct Estimator<T: RealField + Copy> {
    cfg: EstimatorConfig,
    j: Matrix3<T>,
    j_inv: Matrix3<T>,
    gate: Option<T>,
    accel: AccelModel<T>,
    dynamics: DynModel<T>,
    attitude: AnyResponse<T>,
    attitude_gates: ResponseGates<T>,
    noise: StepNoise<T>,
    fit_accel: Consistency<T>,
    fit_dyn: Consistency<T>,
    inv_accel: InversionPath<T>,
    inv_dyn: InversionPath<T>,
    outliers: OutlierFilter<T>,
    last: Option<Instant>,
    prev_gyro: Option<Vector3<T>>,
    health: u16,
    frames: u32,
    invalid_frames: u32,
}

impl<T: RealField + Copy> Estimator<T> {
    /// True when the dynamics model is the attitude response.
    fn attitude_response(&self) -> bool {
        self.cfg.dyn_omega_dot_source == DynOmegaDotSource::AttitudeResponse
    }

    /// The configuration in use.
    pub fn config(&self) -> &EstimatorConfig {
        &self.cfg
    }

    /// Process one control step. A non-finite input or a time that does not
    /// increase returns an error and changes nothing. Numerical failures of
    /// a model (a singular `A`, a failed update) keep that model's state,
    /// are counted per model and flagged in the health bits; the step still
    /// returns `Ok` so that the other model runs.
    pub fn step(&mut self, input: &EstimatorInput<T>) -> Result<(), EstimatorError> {
        let now = sample_instant::<T>(input.t_s);
        self.check_input(input, now)?;
        let keep = self.health & health::NO_ACCEL_DATA;
        let dt_s: Option<T> = self.last.map(|last| elapsed_s(last, now));
        // The thrusters acted whether or not the gyro and accelerometer
        // sample is usable, so the attitude response is carried over every
        // step; only its update needs the tilt.
        let mut attitude_flags = 0;
        if self.attitude_response() {
            self.step_attitude(input, dt_s, &mut attitude_flags);
        }
        if !input.valid {
            self.skip_invalid_frame(now, keep | attitude_flags);
            return Ok(());
        }
        let mut flags = keep | attitude_flags;
        let omega: Vector3<T> = vec3_from_f64(input.gyro_rad_s);
        // The accel and ang-accel samples average the step just ended: take
        // omega at its middle when the previous gyro sample is known.
        let omega_mid = self
            .prev_gyro
            .map_or(omega, |p| (p + omega) * lit::<T>(0.5));
        let tau: Vector3<T> = vec3_from_f64(input.torque_cmd_nm);
        let f_net: Vector3<T> = vec3_from_f64(input.force_cmd_n);
        let ang_accel: Vector3<T> = vec3_from_f64(input.ang_accel_rad_s2);

        // Accelerometer model.
        let a_mat = self.accel_regressor(&omega_mid, &tau, &ang_accel);
        let a_meas = vec3_from_f64::<T>(input.accel_m_s2) - f_net / lit::<T>(self.cfg.mass_kg);
        let r_acc = self.accel_noise_variance(input.firing_axes);
        if let Some(dt) = dt_s {
            self.predict_models(dt, &mut flags);
        }
        self.update_accel(now, &a_meas, &a_mat, r_acc, &input.thrust_n, &mut flags);

        // Dynamics model: measured omega_dot.
        let omega_dot_meas = self.measured_omega_dot(&omega, &ang_accel, dt_s);
        let has_force = f_net.norm() > self.noise.min_net_force_n;
        if !has_force {
            flags |= health::DYN_NO_NET_FORCE;
        }
        let y = omega_dot_meas.map(|(wd, _)| torque_residual(&self.j, &omega_mid, &wd, &tau));
        if let (Some(y), Some((_, sig)), true, false) =
            (y, omega_dot_meas, has_force, self.attitude_response())
        {
            let r = self.dynamics_noise_covariance(sig, input.n_firing);
            self.update_dynamics(&y, &f_net, &r, &mut flags);
        }

        // Paper-literal per-sample paths.
        if self.cfg.per_sample_inversion {
            self.invert_accel_sample(now, &a_mat, &a_meas, &mut flags);
            if let (Some(y), true) = (y, has_force) {
                self.invert_dynamics_sample(&f_net, &y, &mut flags);
            }
        }

        if self.dynamics_information_weak() {
            flags |= health::DYN_WEAK_INFORMATION;
        }
        self.health = flags;
        self.frames = self.frames.saturating_add(1);
        self.last = Some(now);
        self.prev_gyro = Some(omega);
        Ok(())
    }

    /// The attitude-response model's step: the torque and force the
    /// thrusters held over the step just ended, then the tilt at its end.
    fn step_attitude(&mut self, input: &EstimatorInput<T>, dt_s: Option<T>, flags: &mut u16) {
        if let Some(dt) = dt_s.map(to_f64) {
            let tau: Vector3<T> = vec3_from_f64(input.torque_cmd_nm);
            let f: Vector3<T> = vec3_from_f64(input.force_cmd_n);
            if self
                .attitude
                .propagate(dt, &tau, &f, &input.thrust_n)
                .is_err()
            {
                *flags |= health::FILTER_ERROR;
            }
        }
        if input.tilt_valid {
            match self
                .attitude
                .update(&input.tilt_rad, input.roll_rad, self.attitude_gates)
            {
                Ok((rep, dof)) => {
                    // The degrees of freedom through f32, exact for 2 and
                    // 3: no double in the f32 build's step.
                    self.fit_dyn.add(rep.nis, nalgebra::convert(f32::from(dof)));
                    if !rep.accepted {
                        *flags |= health::DYN_GATED;
                    }
                }
                Err(_) => *flags |= health::FILTER_ERROR,
            }
        }
    }

    /// Refusing a bad input before anything is touched is what lets a
    /// caller retry or skip the frame with the estimator exactly as it was.
    fn check_input(&self, input: &EstimatorInput<T>, now: Instant) -> Result<(), EstimatorError> {
        let finite = crate::math::all_finite(&[input.t_s])
            && crate::math::all_finite(&input.gyro_rad_s)
            && crate::math::all_finite(&input.ang_accel_rad_s2)
            && crate::math::all_finite(&input.accel_m_s2)
            && crate::math::all_finite(&input.torque_cmd_nm)
            && crate::math::all_finite(&input.force_cmd_n)
            && crate::math::all_finite(&input.thrust_n)
            && crate::math::all_finite(&input.tilt_rad)
            && input.roll_rad.is_none_or(f64::is_finite);
        if !finite {
            return Err(EstimatorError::NonFiniteInput);
        }
        if self.last.is_some_and(|last| !after::<T>(now, last)) {
            return Err(EstimatorError::NonIncreasingTime);
        }
        Ok(())
    }

    /// An invalid frame carries no information, but its time still orders
    /// the next one, and the gyro difference must not span it.
    fn skip_invalid_frame(&mut self, now: Instant, keep: u16) {
        self.invalid_frames = self.invalid_frames.saturating_add(1);
        self.health = keep | health::INVALID_FRAME;
        self.last = Some(now);
        self.prev_gyro = None;
    }

    /// The regressor `A` of the accelerometer model, from the `omega_dot`
    /// source the configuration chose (the commanded torque's by default:
    /// the measured one is far noisier than the maneuver's own, and noise
    /// in a regressor biases the estimate towards zero).
    fn accel_regressor(
        &self,
        omega_mid: &Vector3<T>,
        tau: &Vector3<T>,
        ang_accel: &Vector3<T>,
    ) -> Matrix3<T> {
        let omega_dot_reg = match self.cfg.omega_dot_source {
            OmegaDotSource::CommandedTorque => {
                euler_angular_acceleration(&self.j, &self.j_inv, omega_mid, tau)
            }
            OmegaDotSource::Measured => *ang_accel,
        };
        rotation_regressor(omega_mid, &omega_dot_reg)
    }

    /// Per-axis accelerometer noise variance: the thrusters' net-force noise
    /// reaches the accelerometer axis by axis, as the firing thrusters point.
    fn accel_noise_variance(&self, firing_axes: [T; 3]) -> [T; 3] {
        let n = &self.noise;
        let st = n.thrust_accel_m_s2;
        firing_axes.map(|share| n.sigma_accel_m2_s4 + share * n.axis_fraction * st * st)
    }

    /// Both recursive models are propagated over the same interval so that
    /// their covariances stay comparable for the fusion; a failure keeps the
    /// state and is only flagged.
    fn predict_models(&mut self, dt: T, flags: &mut u16) {
        let (q_d, q_bias) = (self.noise.q_d_m2_s, self.noise.q_bias_m2_s5);
        if self.accel.predict(dt, q_d, q_bias).is_err() || self.dynamics.predict(dt, q_d).is_err() {
            *flags |= health::FILTER_ERROR;
        }
    }

    /// The first accepted accelerometer update is what clears
    /// `NO_ACCEL_DATA`; a gated or failed one leaves the state as it was.
    fn update_accel(
        &mut self,
        now: Instant,
        a_meas: &Vector3<T>,
        a_mat: &Matrix3<T>,
        r_acc: [T; 3],
        thrust_n: &[f64; MAX_THRUSTERS],
        flags: &mut u16,
    ) {
        match self
            .accel
            .update(now, a_meas, a_mat, r_acc, self.gate, thrust_n)
        {
            Ok(rep) => {
                self.fit_accel.add(rep.nis, lit(3.0));
                if rep.accepted {
                    *flags &= !health::NO_ACCEL_DATA;
                } else {
                    *flags |= health::ACCEL_GATED;
                }
            }
            Err(_) => *flags |= health::FILTER_ERROR,
        }
    }

    /// The dynamics model needs a measured `omega_dot` and its 1-sigma;
    /// the gyro difference has none until two consecutive valid frames.
    fn measured_omega_dot(
        &self,
        omega: &Vector3<T>,
        ang_accel: &Vector3<T>,
        dt_s: Option<T>,
    ) -> Option<(Vector3<T>, T)> {
        match self.cfg.dyn_omega_dot_source {
            DynOmegaDotSource::AngularAccelOutput => {
                Some((*ang_accel, self.noise.sigma_ang_accel_rad_s2))
            }
            DynOmegaDotSource::GyroDifference => match (self.prev_gyro, dt_s) {
                (Some(p), Some(dt)) if dt > T::zero() => Some((
                    (omega - p) / dt,
                    lit::<T>(core::f64::consts::SQRT_2) * self.noise.sigma_gyro_rad_s / dt,
                )),
                _ => None,
            },
            // No rate sensor: the paper's per-sample path gets nothing.
            DynOmegaDotSource::AttitudeResponse => None,
        }
    }

    /// Covariance of the torque residual: `R = J (sig^2 I) J^T` plus the
    /// thrust-noise torque of the firing thrusters.
    fn dynamics_noise_covariance(&self, sig: T, n_firing: u8) -> Matrix3<T> {
        let tn = self.noise.thrust_torque_nm;
        let n = count::<T>(u32::from(n_firing));
        self.j * self.j.transpose() * (sig * sig)
            + Matrix3::identity() * (n * self.noise.axis_fraction * tn * tn)
    }

    /// A gated or failed dynamics update keeps the state and is flagged.
    fn update_dynamics(
        &mut self,
        y: &Vector3<T>,
        f_net: &Vector3<T>,
        r: &Matrix3<T>,
        flags: &mut u16,
    ) {
        match self.dynamics.update(y, f_net, r, self.gate) {
            Ok(rep) if rep.accepted => {}
            Ok(_) => *flags |= health::DYN_GATED,
            Err(_) => *flags |= health::FILTER_ERROR,
        }
    }

    /// Paper-literal accelerometer path: the drift the recursive filter
    /// estimates is removed first, since a per-sample inversion cannot
    /// separate it from `A l`; a singular `A` is counted, not fatal.
    fn invert_accel_sample(
        &mut self,
        now: Instant,
        a_mat: &Matrix3<T>,
        a_meas: &Vector3<T>,
        flags: &mut u16,
    ) {
        let a_rota = a_meas - self.accel.drift_m_s2(now);
        match per_sample_inversion(a_mat, &a_rota) {
            Ok(l) => self.feed_inversion(true, &(-l), flags),
            Err(_) => {
                self.inv_accel.errors = self.inv_accel.errors.saturating_add(1);
                *flags |= health::INVERSION_SINGULAR;
            }
        }
    }

    /// Paper-literal dynamics path: one torque residual fixes `d` only up to
    /// its component along the net force, so the minimum-norm solution is
    /// the one taken; none exists without a usable force (counted).
    fn invert_dynamics_sample(&mut self, f_net: &Vector3<T>, y: &Vector3<T>, flags: &mut u16) {
        match min_norm_offset(f_net, y) {
            Some(d) => self.feed_inversion(false, &d, flags),
            None => self.inv_dyn.errors = self.inv_dyn.errors.saturating_add(1),
        }
    }

    /// True while the dynamics model's variance is still above a quarter of
    /// its prior on some axis (1-sigma above half): it has learnt next to
    /// nothing, and the fusion should not be read as two independent models.
    fn dynamics_information_weak(&self) -> bool {
        let (_, p_dyn) = self.dynamics_d_m();
        let lim = self.noise.weak_variance_m2;
        (0..3).any(|i| p_dyn.get((i, i)).is_none_or(|v| *v > lim))
    }

    /// The dynamics model's `d` (m) and covariance (m^2), from whichever
    /// of the two the configuration runs.
    fn dynamics_d_m(&self) -> (Vector3<T>, Matrix3<T>) {
        if self.attitude_response() {
            self.attitude.d_m()
        } else {
            self.dynamics.d_m()
        }
    }

    fn feed_inversion(&mut self, accel: bool, d: &Vector3<T>, flags: &mut u16) {
        let path = if accel {
            &mut self.inv_accel
        } else {
            &mut self.inv_dyn
        };
        match self.outliers.test(d) {
            Ok(OutlierVerdict::Rejected(_)) => {
                path.rejected_outlier = path.rejected_outlier.saturating_add(1);
                *flags |= health::OUTLIER_REJECTED;
            }
            Ok(_) => {
                if path.filter.update(d).is_err() {
                    *flags |= health::FILTER_ERROR;
                }
            }
            Err(_) => path.errors = path.errors.saturating_add(1),
        }
    }

    /// The current estimates, 1-sigma, counters and health.
    pub fn estimate(&self) -> EstimateSummary {
        let (l, p_l) = self.accel.l_m();
        let d_acc = -l;
        let mut accel = with_counters(
            model_estimate(&d_acc, &p_l),
            self.accel.filter().counters(),
            self.accel.filter().last_report(),
        );
        accel.reopened = self.accel.reopened();
        let (d_dyn, p_dyn) = self.dynamics_d_m();
        let (counters, last, reopened) = if self.attitude_response() {
            self.attitude.report()
        } else {
            let f = self.dynamics.filter();
            (f.counters(), f.last_report(), 0)
        };
        let mut dynamics = with_counters(model_estimate(&d_dyn, &p_dyn), counters, last);
        dynamics.reopened = reopened;
        let inv = |p: &InversionPath<T>| {
            let (d, c) = p.filter.d_m();
            let mut e = with_counters(
                model_estimate(&d, &c),
                p.filter.filter().counters(),
                p.filter.filter().last_report(),
            );
            e.rejected_outlier = p.rejected_outlier;
            e.errors = e.errors.saturating_add(p.errors);
            e
        };
        let accel_inversion = inv(&self.inv_accel);
        let dynamics_inversion = inv(&self.inv_dyn);
        let ((x1, p1), (x2, p2)) = if self.cfg.per_sample_inversion {
            (self.inv_accel.filter.d_m(), self.inv_dyn.filter.d_m())
        } else {
            ((d_acc, p_l), (d_dyn, p_dyn))
        };
        let mut health = self.health;
        // Inverse-covariance fusion is never worse than the better model
        // only while both covariances are true; a model whose own
        // innovations say otherwise is left out (the recursive pair only:
        // the paper-literal path keeps the paper's fixed weights).
        let (fit1, fit2) = if self.cfg.per_sample_inversion {
            (true, true)
        } else {
            (self.fit_accel.fits(), self.fit_dyn.fits())
        };
        let fused = match (fit1, fit2) {
            (true, false) => model_estimate(&x1, &p1),
            (false, true) => model_estimate(&x2, &p2),
            _ => match fusion::fuse(self.cfg.fusion, &x1, &p1, &x2, &p2) {
                Ok((x, p)) => model_estimate(&x, &p),
                Err(_) => {
                    health |= health::FUSION_FALLBACK;
                    model_estimate(&x1, &p1)
                }
            },
        };
        if !(fit1 && fit2) {
            health |= health::FUSION_EXCLUDED;
        }
        EstimateSummary {
            accel,
            dynamics,
            accel_inversion,
            dynamics_inversion,
            fused,
            health,
            frames: self.frames,
            invalid_frames: self.invalid_frames,
        }
    }
}
