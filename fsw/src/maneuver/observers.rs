//! The attitude observers: the measurements they take (roll from the star
//! tracker or the two tilts, pitch and yaw from the tilt), the pause a
//! tilt dropout starts, the gyro that measures an axis' rate while its
//! angle sensor is out, and the history kept to run them again once a
//! thruster fault is isolated.

use nalgebra::{Matrix3, RealField, RowVector3, Vector2, Vector3};

use super::allocation::Allocator;
use super::control::{self, AxisLoop};
use super::excitation::sin_cos_quarter;
use super::fdir;
use super::interface::{ManeuverConfig, ManeuverInput};
use super::knowledge::ThrustKnowledge;
use crate::math::lit;
use crate::time::single;

/// How long the excitation stays paused after the tilt sensor is back, s:
/// the pitch and yaw observers ran open loop through the dropout and need
/// a few of their time constants to settle before the MPC can trust their
/// prediction again (resuming at once took the beam to 11.8 nrad after a
/// 10 s dropout).
pub const RESUME_SETTLE_S: f64 = 5.0;

/// Samples of observer history kept for the replay after an isolation:
/// enough to reach back to the onset of the slowest isolation.
pub(super) const HISTORY: usize = fdir::MAX_ISOLATE_SAMPLES as usize + 2;

/// What the observers took from a sample.
#[derive(Debug, Clone, Copy)]
pub(super) struct Sensed<T: RealField + Copy> {
    /// The sample's angles (roll, pitch tilt, yaw tilt), rad, and whether
    /// the observers used them (roll's sensor, tilt).
    pub(super) meas_rad: Vector3<T>,
    pub(super) valid: [bool; 2],
    /// Pitch and yaw innovations (zero without a tilt sample), rad.
    pub(super) innovation: Vector2<T>,
    /// Until when the excitation is paused, s.
    pub(super) paused_until_s: Option<f64>,
    /// The covariance each axis carries after the sample (see
    /// [`Observers::carried`]).
    pub(super) carried: [Option<Matrix3<T>>; 3],
}

/// One axis' observer noise model, for the covariance it carries while its
/// angle sensor is out: the steady-state posterior covariance of `[angle,
/// rate, bias]` it starts from (the same Riccati solution its steady gain
/// comes from), the process noise of a step, and the angle sensor's
/// variance.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AxisNoise<T: RealField + Copy> {
    pub(super) post: Matrix3<T>,
    pub(super) q: Matrix3<T>,
    pub(super) r_angle: T,
}

impl AxisNoise<f64> {
    fn to<T: RealField + Copy>(self) -> AxisNoise<T> {
        AxisNoise {
            post: self.post.map(lit),
            q: self.q.map(lit),
            r_angle: lit(self.r_angle),
        }
    }
}

/// The three axes' [`AxisNoise`] for control step `dt_s`, their
/// acceleration noise per sample `sigma_alpha` (rad/s^2), the bias walk
/// `sigma_bias` (rad/s^2 per sample) and their angle sensors' noise
/// `sigma_meas` (rad): the model [`control::steady_covariances`] designs
/// their gains from. `None` where it finds no solution.
pub(super) fn axis_noises(
    dt_s: f64,
    sigma_alpha: [f64; 3],
    sigma_bias: f64,
    sigma_meas: [f64; 3],
) -> Option<[AxisNoise<f64>; 3]> {
    let g = Vector3::new(0.5 * dt_s * dt_s, dt_s, 0.0);
    let h = RowVector3::new(1.0, 0.0, 0.0);
    let mut out = [AxisNoise {
        post: Matrix3::zeros(),
        q: Matrix3::zeros(),
        r_angle: 0.0,
    }; 3];
    for ((o, sa), sm) in out.iter_mut().zip(sigma_alpha).zip(sigma_meas) {
        let (p, s, _) = control::steady_covariances(dt_s, sa, sigma_bias, sm)?;
        let ph = p * h.transpose();
        o.post = p - ph * ph.transpose() / s;
        o.q = g * g.transpose() * (sa * sa)
            + Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, sigma_bias * sigma_bias));
        o.r_angle = sm * sm;
    }
    Some(out)
}

/// The one-step transition of `[angle, rate, bias]` ([`AxisLoop::propagate`]).
fn transition<T: RealField + Copy>(dt: T) -> Matrix3<T> {
    let (z, o) = (T::zero(), T::one());
    Matrix3::new(o, dt, dt * dt * lit::<T>(0.5), z, o, dt, z, z, o)
}

/// A Kalman measurement update of `ax` with covariance `p` (predicted):
/// `h` picks what is measured (angle or rate), `z` its value, `r` its
/// variance. Returns the covariance after, the gain and the innovation.
fn kalman_update<T: RealField + Copy>(
    ax: &mut AxisLoop<T>,
    p: &Matrix3<T>,
    h: &RowVector3<T>,
    z: T,
    r: T,
) -> (Matrix3<T>, Vector3<T>, T) {
    let ph = p * h.transpose();
    let s = (h * ph).x + r;
    let k = ph / s;
    let innov = z - (h * Vector3::new(ax.theta, ax.omega, ax.bias)).x;
    ax.correct(innov, [k.x, k.y, k.z]);
    let after = p - k * ph.transpose();
    ((after + after.transpose()) * lit::<T>(0.5), k, innov)
}

/// How close a carried gain must come to the steady one, relative, before
/// the axis goes back to its steady gain.
const STEADY_GAIN_TOL: f64 = 1e-3;

/// The observers' state besides the loops themselves.
#[derive(Debug, Clone)]
pub(super) struct Observers<T: RealField + Copy> {
    /// The excitation is paused until then (a tilt dropout), s.
    pub(super) paused_until_s: Option<f64>,
    /// The last [`HISTORY`] samples, oldest overwritten first.
    pub(super) history: [ObserverStep<T>; HISTORY],
    pub(super) history_head: usize,
    /// Control step, s.
    pub(super) dt_s: f64,
    /// The second telescope's `cos a`, `sin a` (`None`: one telescope):
    /// with it roll is measured by the two tilts.
    pub(super) beam2_f64: Option<(f64, f64)>,
    /// Each axis' noise model ([`AxisNoise`]).
    pub(super) noise: [AxisNoise<T>; 3],
    /// The gyro's variance per sample, (rad/s)^2.
    pub(super) r_gyro: T,
    /// The line of sight's rate about the plane normal, rad/s: the gyro
    /// measures the body's inertial rate, the observers the rate from the
    /// line-of-sight frame.
    pub(super) orbit_rate_rad_s: f64,
    /// The covariance an axis carries from the first sample its angle
    /// sensor is out (started from the steady posterior), through the
    /// dropout (propagated, and updated by the gyro's rate), and after it
    /// (updated by the angle again) until its gain is back within
    /// [`STEADY_GAIN_TOL`] of the steady one; `None`: the steady gain.
    /// Without the gyro the dropout propagated on the model alone, and the
    /// first angle after it was taken at the steady gain, made for an
    /// estimate a hundred times better than the one the dropout left.
    pub(super) carried: [Option<Matrix3<T>>; 3],
    /// The disturbance jump the last change of the commanded thrusts can
    /// make through the thrusters' knowledge (`knowledge.rs`): added to
    /// an axis' bias variance, it has the axis carry its covariance.
    pub(super) knowledge: ThrustKnowledge<T>,
}

/// What the attitude observers did at one sample, kept so that once a
/// thruster fault is isolated they can be run again from its onset with
/// the fault's torque in the model: until then they had propagated
/// without it, and the rate they lag by is what carries the beam out.
#[derive(Debug, Clone, Copy)]
pub(super) struct ObserverStep<T: RealField + Copy> {
    /// Sample time, s.
    pub(super) t_s: f64,
    /// The sample's angles (roll, pitch tilt, yaw tilt), rad, and whether
    /// the observers used them (star tracker, tilt).
    pub(super) meas_rad: Vector3<T>,
    pub(super) valid: [bool; 2],
    /// The fault monitor's force departure at the sample, N.
    pub(super) departure_n: Vector3<T>,
    /// Angle, rate and disturbance per axis after the sample's update.
    pub(super) state: [[T; 3]; 3],
    /// Acceleration applied over the step that starts here, rad/s^2.
    pub(super) applied_rad_s2: Vector3<T>,
}

impl<T: RealField + Copy> ObserverStep<T> {
    /// The step at `t_s`: what the observers took from its sample, the
    /// monitor's departure at it, their state after it (`next`) and the
    /// acceleration `applied_rad_s2` over the step it starts.
    pub(super) fn new(
        t_s: f64,
        sensed: &Sensed<T>,
        monitor: &fdir::ThrusterMonitor<T>,
        next: &[AxisLoop<T>; 3],
        applied_rad_s2: Vector3<T>,
    ) -> Self {
        Self {
            t_s,
            meas_rad: sensed.meas_rad,
            valid: sensed.valid,
            departure_n: monitor.last_departure_n(),
            state: next.map(|a| [a.theta, a.omega, a.bias]),
            applied_rad_s2,
        }
    }

    pub(super) fn empty() -> Self {
        Self {
            t_s: f64::NAN,
            meas_rad: Vector3::zeros(),
            valid: [false; 2],
            departure_n: Vector3::zeros(),
            state: [[T::zero(); 3]; 3],
            applied_rad_s2: Vector3::zeros(),
        }
    }
}

impl<T: RealField + Copy> Observers<T> {
    /// No history, no pause, no covariance carried, for `cfg`, the second
    /// telescope `beam2_f64` (`cos a`, `sin a`), if any, and the axes'
    /// noise models.
    pub(super) fn new(
        cfg: &ManeuverConfig,
        beam2_f64: Option<(f64, f64)>,
        noise: &[AxisNoise<f64>; 3],
        j_kg_m2: [f64; 3],
    ) -> Self {
        let post_bias = [0, 1, 2].map(|k| noise.get(k).map_or(f64::INFINITY, |n| n.post.m33));
        Self {
            paused_until_s: None,
            history: [ObserverStep::empty(); HISTORY],
            history_head: 0,
            dt_s: cfg.dt_s,
            beam2_f64,
            noise: noise.map(AxisNoise::to),
            r_gyro: lit(cfg.gyro_noise_rad_s * cfg.gyro_noise_rad_s),
            orbit_rate_rad_s: cfg.orbit_rate_rad_s,
            carried: [None; 3],
            knowledge: ThrustKnowledge::new(cfg, j_kg_m2, post_bias),
        }
    }

    /// The rates from the line-of-sight frame the gyro measures: the
    /// frame turns at the orbit rate about the plane normal, in body axes
    /// `(0, sin phi, cos phi)` for the estimated roll `phi` (pitch and
    /// yaw's nrad tilt it by nrad times the orbit rate, nothing), rad/s.
    /// In `T`: f32 takes the 2e-5 rad/s of yaw off at 1e-12 rad/s, against
    /// the gyro's 1e-8 rad/s a sample.
    fn gyro_rates(&self, roll_rad: T, gyro_rad_s: &[f64; 3]) -> [T; 3] {
        let w = lit::<T>(self.orbit_rate_rad_s);
        let [gx, gy, gz] = gyro_rad_s.map(lit::<T>);
        let (sin_roll, cos_roll) = sin_cos(roll_rad);
        [gx, gy - w * sin_roll, gz - w * cos_roll]
    }

    /// Take the sample's angles (`meas`, each with its sensor's `valid`)
    /// into `next`: at the steady gain, or with the covariance an axis
    /// carries ([`Observers::carried`]), the gyro's rate standing in for
    /// an angle that is out. Returns the innovations (zero where no angle
    /// was taken) and the covariances carried after the sample.
    fn update_axes(
        &self,
        next: &mut [AxisLoop<T>; 3],
        meas: [T; 3],
        valid: [bool; 3],
        input: &ManeuverInput,
    ) -> ([T; 3], [Option<Matrix3<T>>; 3]) {
        // Only a sample with an angle out takes the gyro.
        let rates = if valid.iter().all(|v| *v) {
            [T::zero(); 3]
        } else {
            self.gyro_rates(next[0].theta, &input.gyro_rad_s)
        };
        let f = transition::<T>(lit(self.dt_s));
        let (z, o) = (T::zero(), T::one());
        let (h_angle, h_rate) = (RowVector3::new(o, z, z), RowVector3::new(z, o, z));
        let mut innovation = [z; 3];
        let mut carried = self.carried;
        let axes = next
            .iter_mut()
            .zip(carried.iter_mut())
            .zip(self.noise.iter());
        for (k, ((((ax, c), n), (m, ok)), (rate, innov))) in axes
            .zip(meas.iter().zip(valid))
            .zip(rates.iter().zip(innovation.iter_mut()))
            .enumerate()
        {
            // A jump of the disturbance since the last sample starts
            // carrying the covariance from the steady posterior.
            let jumps = self.knowledge.jumps(k) && ax.initialised();
            let c0 = if jumps { Some(c.unwrap_or(n.post)) } else { *c };
            match (c0.map(|p| self.knowledge.inflate(k, p)), ok) {
                (None, true) => *innov = ax.update(*m),
                (Some(p), true) => {
                    let p = f * p * f.transpose() + n.q;
                    let (after, k, i) = kalman_update(ax, &p, &h_angle, *m, n.r_angle);
                    *innov = i;
                    let g = Vector3::from(ax.gain());
                    let tol = lit::<T>(STEADY_GAIN_TOL);
                    let steady = (k - g)
                        .iter()
                        .zip(g.iter())
                        .all(|(d, g)| d.abs() <= tol * g.abs());
                    *c = if steady { None } else { Some(after) };
                }
                // Before a first angle there is no estimate to carry.
                (_, false) if !ax.initialised() => {}
                (c1, false) => {
                    let prior = c1.unwrap_or(n.post);
                    let p = f * prior * f.transpose() + n.q;
                    *c = Some(if input.gyro_valid {
                        kalman_update(ax, &p, &h_rate, *rate, self.r_gyro).0
                    } else {
                        p
                    });
                }
            }
        }
        (innovation, carried)
    }

    /// Roll and whether it was measured this sample: the star tracker's
    /// (`star_roll`) with one telescope; with two, from the tilts
    /// ([`control::roll_from_tilts_rad`]), valid only when both are: a tilt dropout
    /// propagates roll open loop as it does pitch and yaw, rather than fall
    /// back to a sensor ten thousand times noisier at a bandwidth designed
    /// for nrad.
    pub(super) fn roll_measurement(&self, star_roll: T, input: &ManeuverInput) -> (T, bool) {
        match self.beam2_f64 {
            None => (star_roll, input.star_valid),
            Some((cos_a, sin_a)) => (
                lit(control::roll_from_tilts_rad(
                    input.tilt_rad[0],
                    input.tilt2_rad[0],
                    cos_a,
                    sin_a,
                )),
                input.valid && input.tilt2_valid,
            ),
        }
    }

    /// Both beams' tilt samples valid (the second only counts when there
    /// is one): without them the excitation pauses.
    pub(super) fn tilts_valid(&self, input: &ManeuverInput) -> bool {
        input.valid && (self.beam2_f64.is_none() || input.tilt2_valid)
    }

    pub(super) fn record(&mut self, step: ObserverStep<T>) {
        if let Some(slot) = self.history.get_mut(self.history_head) {
            *slot = step;
        }
        self.history_head = (self.history_head + 1) % HISTORY;
    }

    /// Run the observers again from the sample before the fault's onset to
    /// this one (`sensed`, `departure_n`), with the torque of the
    /// isolated thruster in each step's applied acceleration: the force
    /// the monitor saw over the step along the thruster's direction, times
    /// its torque arm (from `alloc`, the layout before the fault, and
    /// `j_inv`, the inverse inertia). Only the angle, rate and disturbance
    /// states change (the references follow the excitation, which the
    /// fault did not touch). Nothing happens when the history does not
    /// reach back far enough, or the fault names no thruster.
    pub(super) fn replay(
        &self,
        next: &mut [AxisLoop<T>; 3],
        d: &fdir::Detection,
        sensed: &Sensed<T>,
        departure_n: &Vector3<T>,
        alloc: &Allocator<T>,
        j_inv: &Matrix3<T>,
    ) {
        let (meas_rad, valid) = (&sensed.meas_rad, sensed.valid);
        let Some((u, tau)) = d.thruster.and_then(|k| alloc.unit_wrench(usize::from(k))) else {
            return;
        };
        let fault_alpha = |departure: &Vector3<T>| *j_inv * tau * departure.dot(&u);
        // The sample before the onset, oldest first from there.
        let half = 0.5 * self.dt_s;
        let Some(start) = (0..HISTORY).find(|&i| {
            let j = (self.history_head + i) % HISTORY;
            self.history
                .get(j)
                .is_some_and(|h| (h.t_s - (d.onset_t_s - self.dt_s)).abs() < half)
        }) else {
            return;
        };
        let entry = |i: usize| self.history.get((self.history_head + i) % HISTORY);
        let Some(first) = entry(start) else {
            return;
        };
        let mut axes = *next;
        for (ax, st) in axes.iter_mut().zip(first.state.iter()) {
            [ax.theta, ax.omega, ax.bias] = *st;
        }
        let mut prev = *first;
        for i in start + 1..=HISTORY {
            // The samples after the start, then this one.
            let (meas, valid, departure) = match entry(i).filter(|_| i < HISTORY) {
                Some(h) => (h.meas_rad, h.valid, h.departure_n),
                None => (*meas_rad, valid, *departure_n),
            };
            let alpha = prev.applied_rad_s2 + fault_alpha(&departure);
            let [roll_valid, tilt_valid] = valid;
            for ((k, ax), (a, m)) in axes
                .iter_mut()
                .enumerate()
                .zip(alpha.iter().zip(meas.iter()))
            {
                ax.propagate(*a, T::zero());
                let used = if k == 0 { roll_valid } else { tilt_valid };
                if used {
                    ax.update(*m);
                }
            }
            match entry(i).filter(|_| i < HISTORY) {
                Some(h) => prev = *h,
                None => break,
            }
        }
        for (n, ax) in next.iter_mut().zip(axes.iter()) {
            n.theta = ax.theta;
            n.omega = ax.omega;
            n.bias = ax.bias;
        }
    }

    /// The observers' part of a step: take the sample's measurements into
    /// `next`, and find whether the excitation is to pause.
    pub(super) fn observe(
        &self,
        next: &mut [AxisLoop<T>; 3],
        star_roll: T,
        input: &ManeuverInput,
    ) -> Sensed<T> {
        let (roll, roll_valid) = self.roll_measurement(star_roll, input);
        let [tilt_y, tilt_z] = input.tilt_rad.map(lit::<T>);
        let valid = [roll_valid, input.valid, input.valid];
        let ([_, iy, iz], carried) = self.update_axes(next, [roll, tilt_y, tilt_z], valid, input);
        let paused_until_s = if self.tilts_valid(input) {
            self.paused_until_s
        } else {
            Some(input.t_s + RESUME_SETTLE_S)
        };
        Sensed {
            meas_rad: Vector3::new(roll, tilt_y, tilt_z),
            valid: [roll_valid, input.valid],
            innovation: Vector2::new(iy, iz),
            paused_until_s,
            carried,
        }
    }
}

/// `(sin x, cos x)` in the flight software's float type: libm's in `f64`
/// (the f64 build's numbers as they were); in `f32` the Cephes
/// polynomials of the excitation ([`sin_cos_quarter`]) after taking off
/// the nearest quarter turn in `f32`, since libm's `sinf` and `cosf`
/// evaluate their kernels in `f64`, software double on the M4F. Enough
/// for the gyro's rates: the quarter turn is taken off in two parts of
/// `pi / 2` ([`PIO2_HI_F32`]), to a few 1e-8 rad up to 1e3 rad of roll (an estimated roll is nrad to mrad); the polynomials' 2e-7
/// relative error moves `w sin(roll)` by under 1e-9 rad/s at any orbit
/// rate below 5e-3 rad/s, against the gyro's 1e-8 rad/s a sample.
fn sin_cos<T: RealField + Copy>(x: T) -> (T, T) {
    if !single::<T>() {
        return (x.sin(), x.cos());
    }
    let x = nalgebra::try_convert::<T, f32>(x).unwrap_or(f32::NAN);
    // `as` saturates, and gives 0 for NaN, which then stays NaN.
    let q = (x * core::f32::consts::FRAC_2_PI + 0.5_f32.copysign(x)) as i32;
    let qf = q as f32;
    let r = (x - qf * PIO2_HI_F32) - qf * PIO2_LO_F32;
    let (s, c) = sin_cos_quarter(r);
    let (s, c) = match q & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    };
    (nalgebra::convert(s), nalgebra::convert(c))
}

/// `pi / 2` in two parts (Cody and Waite): the first with 8 significant
/// bits, so that `q` times it is exact for `|q| < 2^16` and `x - q hi` is
/// exact near a quarter turn; the second the rest, to an `f32`'s 24 bits.
const PIO2_HI_F32: f32 = 1.570_312_5;
const PIO2_LO_F32: f32 = 4.838_268e-4;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maneuver::{ExcitationPlan, Maneuver, ManeuverConfig, ManeuverError};
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    use rand_pcg::Pcg64;

    /// What one flight through a tilt dropout left: pitch's angle error at
    /// the dropout's last sample and the variance the observer carried for
    /// it, and pitch's angle error `AFTER_S` after the tilt is back.
    struct Flight {
        error_rad: f64,
        carried_var_rad2: f64,
        error_after_rad: f64,
    }

    const AFTER_S: f64 = 2.0;

    /// Pitch and yaw's observers (the paper's spacecraft, no orbit rate)
    /// against a truth drawn from their own model: white acceleration
    /// noise at the design's torque noise over J, a disturbance walking at
    /// the design's bias walk, the tilt at its noise and the gyro at its
    /// own. No control: the estimate's error does not depend on a torque
    /// both know. The tilt for `with_s`, out for `out_s`, back after.
    fn fly(seed: u64, gyro: bool, with_s: f64, out_s: f64) -> Result<Flight, ManeuverError> {
        let mut cfg = ManeuverConfig::paper(ExcitationPlan::NONE);
        cfg.orbit_rate_rad_s = 0.0;
        let m = Maneuver::<f64>::new(&cfg)?;
        let (mut obs, mut axes) = (m.obs.clone(), m.axes);
        let mut rng = Pcg64::seed_from_u64(seed);
        let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
        let dt = cfg.dt_s;
        let j = [cfg.inertia_kg_m2[1][1], cfg.inertia_kg_m2[2][2]];
        let sa = j.map(|jk| cfg.torque_noise_nm / jk);
        // Truth per axis: angle, rate, disturbance.
        let mut x = [[0.0, 0.0, 1e-10], [0.0, 0.0, -2e-10]];
        let (n_with, n_out) = ((with_s / dt).round() as u32, (out_s / dt).round() as u32);
        let n_after = (AFTER_S / dt).round() as u32;
        let mut flight = Flight {
            error_rad: f64::NAN,
            carried_var_rad2: f64::NAN,
            error_after_rad: f64::NAN,
        };
        for k in 0..n_with + n_out + n_after {
            let tilt_valid = k < n_with || k >= n_with + n_out;
            let tilt = [
                x[0][0] + cfg.tilt_noise_rad * n(),
                x[1][0] + cfg.tilt_noise_rad * n(),
            ];
            let g = [x[0][1], x[1][1]].map(|w| w + cfg.gyro_noise_rad_s * n());
            let input = ManeuverInput {
                t_s: f64::from(k) * dt,
                t_ns: crate::time::ns_from_s(f64::from(k) * dt),
                gyro_rad_s: [0.0, g[0], g[1]],
                gyro_valid: gyro,
                tilt_rad: tilt,
                star_q_bn: [0.0, 0.0, 0.0, 1.0],
                valid: tilt_valid,
                star_valid: true,
                tilt2_rad: [0.0; 2],
                tilt2_valid: false,
                accel_m_s2: [0.0; 3],
                accel_valid: false,
                flown: [protocol::Flown::Command; protocol::FLOWN_HISTORY],
            };
            let sensed = obs.observe(&mut axes, 0.0, &input);
            obs.carried = sensed.carried;
            if k + 1 == n_with + n_out {
                flight.error_rad = axes[1].theta - x[0][0];
                flight.carried_var_rad2 = sensed.carried[1].map_or(f64::NAN, |p| p.m11);
            }
            if k + 1 == n_with + n_out + n_after {
                flight.error_after_rad = axes[1].theta - x[0][0];
            }
            for ax in axes.iter_mut() {
                ax.propagate(0.0, 0.0);
            }
            for (xa, s) in x.iter_mut().zip(sa) {
                let a = xa[2] + s * n();
                xa[0] += xa[1] * dt + 0.5 * a * dt * dt;
                xa[1] += a * dt;
                xa[2] += cfg.bias_walk_rad_s2 * n();
            }
        }
        Ok(flight)
    }

    fn rms(v: &[f64]) -> f64 {
        (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt()
    }

    /// Through a 30 s tilt dropout the covariance pitch carries is the
    /// error it makes: the RMS of 300 flights within 15% of the carried
    /// sigma (the RMS of 300 draws is good to 4%), with and without the
    /// gyro; the gyro takes the error down (on the same draws: pitch's
    /// model gives 11.6 nrad without, 9.4 with); and once the tilt is back
    /// the carried gain takes the error back to a nrad within 2 s.
    #[test]
    fn a_dropout_carries_the_covariance_of_its_error_and_the_gyro_narrows_it(
    ) -> Result<(), ManeuverError> {
        let mut by_gyro = [(0.0, 0.0), (0.0, 0.0)];
        for (slot, gyro) in by_gyro.iter_mut().zip([false, true]) {
            let mut errors = [0.0; 300];
            let mut after = [0.0; 300];
            let mut var = 0.0;
            for ((seed, e), a) in (0_u64..).zip(errors.iter_mut()).zip(after.iter_mut()) {
                let f = fly(seed, gyro, 200.0, 30.0)?;
                (*e, *a) = (f.error_rad, f.error_after_rad);
                var += f.carried_var_rad2 / 300.0;
            }
            let (measured, carried) = (rms(&errors), var.sqrt());
            assert!(
                (measured / carried - 1.0).abs() < 0.15,
                "gyro {gyro}: measured {measured:e} rad, carried {carried:e} rad"
            );
            assert!(
                rms(&after) < 1e-9,
                "gyro {gyro}: {:e} rad after",
                rms(&after)
            );
            *slot = (measured, carried);
        }
        let [(open, open_carried), (gyro, gyro_carried)] = by_gyro;
        assert!(gyro < 0.9 * open, "open {open:e} rad, gyro {gyro:e} rad");
        assert!(
            (9e-9..14e-9).contains(&open_carried) && (7e-9..11e-9).contains(&gyro_carried),
            "carried: open {open_carried:e}, gyro {gyro_carried:e} rad"
        );
        Ok(())
    }

    /// The f32 sine and cosine against f64 libm's, from nrad to 1e3 rad
    /// of either sign and at the quarter turns' edges; the f64 build's are
    /// libm's own.
    #[test]
    fn sin_cos_in_f32_is_libm_in_f64_to_3e_7() {
        let mut worst = 0.0_f64;
        let edges = (-8..=8).map(|k| f64::from(k) * core::f64::consts::FRAC_PI_4);
        let spread = (0..2000).map(|i| 1e-9 * libm::pow(1e12, f64::from(i) / 1999.0));
        for x in edges.chain(spread.clone()).chain(spread.map(|x| -x)) {
            let (s, c) = sin_cos(x as f32);
            let x32 = f64::from(x as f32);
            worst = worst
                .max((f64::from(s) - libm::sin(x32)).abs())
                .max((f64::from(c) - libm::cos(x32)).abs());
        }
        assert!(worst < 3e-7, "worst {worst:e}");
        assert_eq!(sin_cos(0.7_f64), (libm::sin(0.7), libm::cos(0.7)));
        let (s, c) = sin_cos(f32::NAN);
        assert!(s.is_nan() && c.is_nan());
    }
}
