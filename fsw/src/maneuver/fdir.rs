//! Thruster fault detection and isolation from the net force.
//!
//! The accelerometer measures the spacecraft's non-gravitational
//! acceleration. Times the mass, less the force the allocation commanded
//! over the same step, what is left is the thrust noise (0.3 uN per firing
//! thruster), the accelerometer's own noise (0.25 uN equivalent), what the
//! thrusters' scale and direction errors leave (1% of 100 uN at most),
//! solar pressure and the accelerometer bias (together tens of uN, but
//! nearly constant), and any thruster that does not do what it was told.
//!
//! # Steps: a stuck thruster
//! A thruster stuck on or off changes the residual by up to its full
//! thrust, along its own direction, from one sample to the next. The
//! monitor keeps a slow baseline of the residual (100 s, frozen while a
//! step is pending) for the constant part, and declares a step when
//! [`CONFIRM_S`] of samples in a row depart from it by more than
//! [`STEP_SHARE`] of the smallest maximum thrust (20 uN in the benchmark
//! layout), each within [`SAME_DIRECTION_COS`] of the first. One sample is
//! not enough: a 300-sigma accelerometer glitch is 74 uN. Nor are two: at
//! 1% of samples spiked at 50 sigma (21 uN), two spikes in a row in about
//! the same direction came in 5 of 64 runs of an hour.
//!
//! A smaller step that lasts (a stuck-off thruster the loop asks for only
//! a little at a time) is caught by a slow (1 s) average of the departure
//! going over [`SLOW_LIMIT_N`], the average then standing for the samples.
//!
//! The step is *detected* then (the excitation stops at once), and
//! *isolated* when the evidence says which thruster it is: the step's
//! direction names the thrusters along it (stuck on) or against it (stuck
//! off); a candidate must also fit the commands it had (a stuck-on
//! thruster adds its maximum less its command, a stuck-off one takes away
//! its command). Thrusters along one axis differ by their torque, so among
//! those the one whose torque best explains the attitude loop's tilt
//! innovations since the onset is chosen, once it leads the next by
//! [`ISOLATE_SIGMAS`] standard deviations of the tilt noise, or after
//! [`ISOLATE_MAX_S`] whatever the lead. In the benchmark
//! layout a stuck-on thruster and the stuck-off thruster opposite it push
//! the same way with the same yaw torque and opposite pitch torques, half
//! the yaw's: two samples cannot tell them apart, five can. No candidate:
//! the fault is [`FaultKind::Unisolated`].
//!
//! A stuck-off thruster asked for less than the slow limit is found by a
//! sequential test per thruster on what its commands took away
//! ([`stuck_off`]), which names it too.
//!
//! # Noise: a noisy thruster
//! The residual's departure from the baseline, squared and divided by the
//! variance predicted from the firing thrusters, the accelerometer and the
//! thrusters' knowledge errors, is averaged over about 10 s, from 12 s
//! after the start ([`INIT_S`] and [`NOISE_WARMUP_S`]). A sample above
//! [`NOISE_SKIP`] is left out: an accelerometer glitch is tens to
//! hundreds of sigmas, a noisy thruster's samples a few (capping them at
//! 25 instead let 1% of 50-sigma glitches raise the average past the
//! limit in 18 of 64 runs). Above [`NOISE_LIMIT`] the thrust noise is
//! declared out of family. Noise on
//! one thruster cannot be told from noise on another along the same axis,
//! so no thruster is isolated; the response is to stop exciting.

use nalgebra::{Matrix3, RealField, Vector2, Vector3};

use super::allocation::{Allocator, MAX_THRUSTERS};
use crate::math::{lit, to_f64};

pub mod stuck_off;

pub use protocol::FaultKind;

/// Step threshold, as a share of the smallest maximum thrust.
pub const STEP_SHARE: f64 = 0.2;
/// Gain per sample of the slow average of the departure (about 1 s).
pub const SLOW_GAIN: f64 = 0.1;
/// Slow average above which a small step counts as one, N. A stuck-off
/// thruster the attitude loop asks for only a little at a time never
/// departs by the step threshold three samples in a row; flown at 200 s of
/// the designed maneuver, thruster 0 stuck off did so for 3.2 s while the
/// loop, pushing on the dead thruster, let the beam reach 131 nrad. Each
/// sample enters the average clipped to the step threshold, so that a
/// glitch moves it by at most 2 uN.
pub const SLOW_LIMIT_N: f64 = 8e-6;
/// How long samples in a row over the threshold make a step, s (three
/// samples at 10 Hz).
pub const CONFIRM_S: f64 = 0.3;
/// Lead of the best candidate over the next, in standard deviations of
/// its score, that isolates it.
pub const ISOLATE_SIGMAS: f64 = 3.0;
/// Time since the onset after which the best candidate is taken whatever
/// its lead, s, or [`MAX_ISOLATE_SAMPLES`] samples if fewer.
pub const ISOLATE_MAX_S: f64 = 1.0;
/// Most samples an isolation waits: the maneuver keeps this many (and
/// two more) of its observers' history to replay from the onset, a
/// buffer sized at compile time (ten samples is [`ISOLATE_MAX_S`] at 10
/// Hz; a shorter step waits ten samples, as it did when the window was
/// counted in samples).
pub const MAX_ISOLATE_SAMPLES: u8 = 10;
/// Least cosine between a pending step's samples and its first.
pub const SAME_DIRECTION_COS: f64 = 0.9;
/// Least cosine between a step and a candidate thruster's direction.
pub const ISOLATE_COS: f64 = 0.9;
/// Least ratio of the step to what a candidate's commands explain, and
/// the most (its inverse).
pub const ISOLATE_FIT: f64 = 0.5;
/// Time constant of the residual's baseline, s.
pub const BASELINE_TIME_S: f64 = 100.0;
/// How long samples are averaged into the first baseline before any
/// test, s.
pub const INIT_S: f64 = 2.0;
/// How long the baseline runs before the noise test starts, s. The
/// baseline is a
/// running mean until it has [`BASELINE_TIME_S`] of samples (an EWMA
/// after), so that a glitch among its first samples fades as `1/n`: a
/// 50-sigma glitch among the first 20 biased it by 1 uN, which alone
/// raised the noise statistic to 2.8 and stopped a nominal run.
pub const NOISE_WARMUP_S: f64 = 10.0;
/// Averaging time of the noise statistic, s.
pub const NOISE_TIME_S: f64 = 10.0;
/// A sample whose normalised square is above this is a glitch, left out
/// of the noise statistic (a 5x noisy thruster's samples pass it up to
/// 2.5 of their own sigmas).
pub const NOISE_SKIP: f64 = 25.0;
/// The thrusters' scale and direction errors are drawn once and stay:
/// over a run a thruster's error is one draw, not a fresh one per sample,
/// and a draw of 2-3 sigmas is common among twelve thrusters. The noise
/// statistic allows them this many of their sigmas (at 1 sigma, the
/// thrusters misaligned by 1e-3 rad and mis-scaled by 1e-2 of
/// `dual-channel-misaligned` stopped 23 of 64 nominal runs).
pub const KNOWLEDGE_SIGMAS: f64 = 3.0;
/// Noise statistic above which the thrust noise is out of family (a
/// consistent residual averages 1).
pub const NOISE_LIMIT: f64 = 2.0;

/// The monitor's time windows in samples of the configured control step,
/// each the nearest whole number of samples (at least one).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Windows {
    /// [`CONFIRM_S`].
    confirm: u8,
    /// [`ISOLATE_MAX_S`], at most [`MAX_ISOLATE_SAMPLES`].
    isolate_max: u8,
    /// [`INIT_S`].
    init: u32,
    /// [`NOISE_WARMUP_S`].
    noise_warmup: u32,
}

impl Windows {
    /// `None` for a step so short that a window overflows its count.
    fn new(dt_s: f64) -> Option<Self> {
        let samples = |s: f64| libm::round(s / dt_s).max(1.0);
        let confirm = samples(CONFIRM_S);
        let (init, noise_warmup) = (samples(INIT_S), samples(NOISE_WARMUP_S));
        let fits = |n: f64, max: f64| n.is_finite() && n <= max;
        if !(fits(confirm, f64::from(u8::MAX))
            && fits(init, f64::from(u32::MAX / 2))
            && fits(noise_warmup, f64::from(u32::MAX / 2)))
        {
            return None;
        }
        let isolate_max = samples(ISOLATE_MAX_S).min(f64::from(MAX_ISOLATE_SAMPLES));
        Some(Self {
            confirm: confirm as u8,
            isolate_max: isolate_max as u8,
            init: init as u32,
            noise_warmup: noise_warmup as u32,
        })
    }
}

/// What the monitor concluded, once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// What it is.
    pub kind: FaultKind,
    /// The failed thruster, when one was isolated.
    pub thruster: Option<u8>,
    /// Sample time of the first sample that showed it, s.
    pub onset_t_s: f64,
    /// Sample time of the sample that completed the detection (the
    /// excitation stopped there), s.
    pub detected_t_s: f64,
    /// Sample time of the sample that isolated it, s (the detection's
    /// for a fault that names no thruster).
    pub t_s: f64,
    /// Size of the force step, N; for noise, the noise statistic.
    pub magnitude: f64,
}

/// The monitor's configuration (SI units, f64 at this boundary).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorConfig {
    /// Control step, s.
    pub dt_s: f64,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Thrust noise per firing thruster, 1-sigma per sample, N.
    pub thrust_noise_n: f64,
    /// Accelerometer noise, 1-sigma per axis per sample, m/s^2.
    pub accel_noise_m_s2: f64,
    /// Thruster scale knowledge, 1-sigma.
    pub scale_sigma: f64,
    /// Thruster direction knowledge, 1-sigma per axis, rad.
    pub misalignment_rad: f64,
    /// Tilt-sensor noise, 1-sigma per sample, rad (the isolation's
    /// evidence).
    pub tilt_noise_rad: f64,
}

/// What one step gives the monitor.
#[derive(Debug, Clone, Copy)]
pub struct MonitorInput<'a, T: RealField + Copy> {
    /// Sample time, s.
    pub t_s: f64,
    /// Accelerometer, body, m/s^2 (mean over the step that just ended).
    pub accel_m_s2: Vector3<T>,
    /// Net force the thrusters were expected to give over that step, N.
    pub expected_force_n: Vector3<T>,
    /// The thrusts commanded over that step, N.
    pub thrust_n: &'a [T; MAX_THRUSTERS],
    /// Tilt innovations of the pitch and yaw loops at this sample, rad.
    pub innovation_rad: Vector2<T>,
}

/// Detection state, kept from step to step.
#[derive(Debug, Clone, Copy)]
pub struct ThrusterMonitor<T: RealField + Copy> {
    mass_kg: T,
    threshold_n: T,
    baseline_gain: T,
    noise_gain: T,
    /// Accelerometer noise as force, summed over the axes, N^2.
    var_accel_n2: T,
    var_thrust_n2: T,
    /// Relative knowledge variance of a commanded thrust (scale and both
    /// direction axes).
    var_knowledge: T,
    baseline_n: Vector3<T>,
    seen: u32,
    run: u8,
    first_n: Vector3<T>,
    sum_n: Vector3<T>,
    innovation_rad: Vector2<T>,
    cmd_sum_n: [T; MAX_THRUSTERS],
    onset_t_s: f64,
    noise: T,
    noise_rise_t_s: f64,
    tilt_noise_rad: T,
    /// The residual's departure from its baseline at the last sample, N.
    last_departure_n: Vector3<T>,
    /// The time windows in samples of this control step.
    windows: Windows,
    /// Its slow average, each sample clipped to the step threshold, N.
    slow_n: Vector3<T>,
    /// A step found and not yet isolated: when it was detected.
    detected_t_s: Option<f64>,
    /// The per-thruster stuck-off tests.
    stuck_off: stuck_off::StuckOff<T>,
    detected: Option<Detection>,
}

impl<T: RealField + Copy> ThrusterMonitor<T> {
    /// A monitor for `alloc`'s layout; `None` for a configuration that is
    /// not finite and positive where it must be.
    pub fn new(cfg: &MonitorConfig, alloc: &Allocator<T>) -> Option<Self> {
        let ok = [cfg.dt_s, cfg.mass_kg]
            .iter()
            .all(|v| v.is_finite() && *v > 0.0)
            && [
                cfg.thrust_noise_n,
                cfg.accel_noise_m_s2,
                cfg.scale_sigma,
                cfg.misalignment_rad,
                cfg.tilt_noise_rad,
            ]
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0);
        if !ok {
            return None;
        }
        let mut min_max_n = f64::INFINITY;
        for k in 0..alloc.count() {
            min_max_n = min_max_n.min(to_f64(alloc.max_n(k)?));
        }
        if !(min_max_n.is_finite() && min_max_n > 0.0) {
            return None;
        }
        let windows = Windows::new(cfg.dt_s)?;
        let accel_n = cfg.accel_noise_m_s2 * cfg.mass_kg;
        Some(Self {
            mass_kg: lit(cfg.mass_kg),
            threshold_n: lit(STEP_SHARE * min_max_n),
            baseline_gain: lit((cfg.dt_s / BASELINE_TIME_S).min(1.0)),
            noise_gain: lit((cfg.dt_s / NOISE_TIME_S).min(1.0)),
            var_accel_n2: lit(3.0 * accel_n * accel_n),
            var_thrust_n2: lit(cfg.thrust_noise_n * cfg.thrust_noise_n),
            var_knowledge: lit(KNOWLEDGE_SIGMAS
                * KNOWLEDGE_SIGMAS
                * (cfg.scale_sigma * cfg.scale_sigma
                    + 2.0 * cfg.misalignment_rad * cfg.misalignment_rad)),
            baseline_n: Vector3::zeros(),
            seen: 0,
            run: 0,
            first_n: Vector3::zeros(),
            sum_n: Vector3::zeros(),
            innovation_rad: Vector2::zeros(),
            cmd_sum_n: [T::zero(); MAX_THRUSTERS],
            onset_t_s: 0.0,
            noise: T::one(),
            noise_rise_t_s: 0.0,
            tilt_noise_rad: lit(cfg.tilt_noise_rad),
            last_departure_n: Vector3::zeros(),
            windows,
            slow_n: Vector3::zeros(),
            detected_t_s: None,
            stuck_off: stuck_off::StuckOff::new(),
            detected: None,
        })
    }

    /// The residual's departure from its baseline at the last sample, N:
    /// a stuck thruster's force over the step that sample closed.
    pub fn last_departure_n(&self) -> Vector3<T> {
        self.last_departure_n
    }

    /// When a fault was detected, isolated or not yet: the excitation is
    /// off from then on.
    pub fn detected_t_s(&self) -> Option<f64> {
        self.detected.map(|d| d.detected_t_s).or(self.detected_t_s)
    }

    /// One sample; the isolated fault it completes, if any (once: later
    /// calls return `None` and change nothing). `j_inv` is the inverse
    /// inertia the isolation weighs torques by.
    pub fn step(
        &mut self,
        input: &MonitorInput<'_, T>,
        alloc: &Allocator<T>,
        j_inv: &Matrix3<T>,
    ) -> Option<Detection> {
        if self.detected.is_some() {
            return None;
        }
        let resid_n = input.accel_m_s2 * self.mass_kg - input.expected_force_n;
        if self.seen < self.windows.init {
            self.seen += 1;
            self.baseline_n += (resid_n - self.baseline_n) / lit::<T>(f64::from(self.seen));
            return None;
        }
        let e_n = resid_n - self.baseline_n;
        self.last_departure_n = e_n;
        let e_norm = e_n.norm();
        let clipped = if e_norm > self.threshold_n {
            e_n * (self.threshold_n / e_norm)
        } else {
            e_n
        };
        self.slow_n += (clipped - self.slow_n) * lit::<T>(SLOW_GAIN);
        // Not before the baseline has warmed up, as for the noise test: a
        // glitch among its first samples biases it by a fraction of a uN,
        // which is what a thruster asked for that little would take away
        // (seed 2004309925842225776 of `fault-accel-spikes` named a
        // thruster asked for 0.2 uN stuck off from 2 s).
        let off = if self.warmed_up() {
            let noise = stuck_off::Noise {
                var_accel_axis_n2: self.var_accel_n2 / lit::<T>(3.0),
                var_thrust_n2: self.var_thrust_n2,
                var_knowledge: self.var_knowledge,
                inflation: self.noise.max(T::one()),
            };
            self.stuck_off
                .step(input.t_s, &e_n, input.thrust_n, alloc, &noise)
        } else {
            None
        };
        if self.detected_t_s.is_some() || e_norm > self.threshold_n {
            return self.pending_step(input, e_n, alloc, j_inv);
        }
        if self.slow_n.norm() > lit(SLOW_LIMIT_N) {
            // A small step: its average stands for the sample.
            let slow = self.slow_n;
            return self.pending_step(input, slow, alloc, j_inv);
        }
        if let Some((k, onset_t_s, thrust_n)) = off {
            return self.report(Detection {
                kind: FaultKind::ThrusterStuckOff,
                thruster: Some(k),
                onset_t_s,
                detected_t_s: input.t_s,
                t_s: input.t_s,
                magnitude: to_f64(thrust_n),
            });
        }
        self.run = 0;
        self.seen = self.seen.saturating_add(1);
        let running = T::one() / lit::<T>(f64::from(self.seen));
        self.baseline_n += (resid_n - self.baseline_n) * running.max(self.baseline_gain);
        if !self.warmed_up() {
            return None;
        }
        self.noise_test(input, e_norm)
    }

    /// A sample of a step found or pending: accumulate its evidence; detect
    /// after [`CONFIRM_S`], isolate when the evidence is decisive.
    fn pending_step(
        &mut self,
        input: &MonitorInput<'_, T>,
        e_n: Vector3<T>,
        alloc: &Allocator<T>,
        j_inv: &Matrix3<T>,
    ) -> Option<Detection> {
        if self.detected_t_s.is_none() {
            let same = self.run > 0
                && e_n.dot(&self.first_n)
                    >= lit::<T>(SAME_DIRECTION_COS) * e_n.norm() * self.first_n.norm();
            if !same {
                self.run = 0;
                self.first_n = e_n;
                self.sum_n = Vector3::zeros();
                self.innovation_rad = Vector2::zeros();
                self.cmd_sum_n = [T::zero(); MAX_THRUSTERS];
                self.onset_t_s = input.t_s;
            }
        }
        self.run = self.run.saturating_add(1);
        self.sum_n += e_n;
        self.innovation_rad += input.innovation_rad;
        for (s, c) in self.cmd_sum_n.iter_mut().zip(input.thrust_n.iter()) {
            *s += *c;
        }
        if self.run < self.windows.confirm {
            return None;
        }
        let detected_t_s = *self.detected_t_s.get_or_insert(input.t_s);
        let n = lit::<T>(f64::from(self.run));
        let step_n = self.sum_n / n;
        let (kind, thruster, decisive) = self.isolate(&step_n, n, alloc, j_inv);
        if !(decisive || self.run >= self.windows.isolate_max) {
            return None;
        }
        self.report(Detection {
            kind,
            thruster,
            onset_t_s: self.onset_t_s,
            detected_t_s,
            t_s: input.t_s,
            magnitude: to_f64(step_n.norm()),
        })
    }

    /// The thruster that best explains the step `step_n` (mean over `n`
    /// samples), how, and whether it leads the next candidate decisively.
    fn isolate(
        &self,
        step_n: &Vector3<T>,
        n: T,
        alloc: &Allocator<T>,
        j_inv: &Matrix3<T>,
    ) -> (FaultKind, Option<u8>, bool) {
        let size = step_n.norm();
        let fit = lit::<T>(ISOLATE_FIT);
        // (score, kind, thruster, pitch and yaw accelerations) of the best
        // two.
        type Candidate<T> = (T, FaultKind, usize, Vector2<T>);
        let mut best: Option<Candidate<T>> = None;
        let mut second: Option<Candidate<T>> = None;
        for k in 0..alloc.count() {
            let (Some((u, tau)), Some(max_n), Some(cmd_sum)) =
                (alloc.unit_wrench(k), alloc.max_n(k), self.cmd_sum_n.get(k))
            else {
                continue;
            };
            if max_n <= T::zero() {
                continue;
            }
            let along = step_n.dot(&u);
            let cmd = *cmd_sum / n;
            let (kind, explained, sign) = if along >= lit::<T>(ISOLATE_COS) * size {
                (FaultKind::ThrusterStuckOn, max_n - cmd, T::one())
            } else if -along >= lit::<T>(ISOLATE_COS) * size {
                (FaultKind::ThrusterStuckOff, cmd, -T::one())
            } else {
                continue;
            };
            let magnitude = along.abs();
            if !(magnitude >= fit * explained && magnitude * fit <= explained) {
                continue;
            }
            // The pitch and yaw accelerations this fault gives, against the
            // innovations they left.
            let alpha3 = *j_inv * tau * (sign * magnitude);
            let alpha = Vector2::new(alpha3.y, alpha3.z);
            let c = (alpha.dot(&self.innovation_rad), kind, k, alpha);
            if best.is_none_or(|b| c.0 > b.0) {
                second = best;
                best = Some(c);
            } else if second.is_none_or(|b| c.0 > b.0) {
                second = Some(c);
            }
        }
        let Some((score, kind, k, alpha)) = best else {
            return (FaultKind::Unisolated, None, true);
        };
        // The score is linear in the innovations, each of them noisy at
        // about the tilt noise: the lead's deviation is |alpha_a -
        // alpha_b| sigma sqrt(n).
        let decisive = second.is_none_or(|(s2, _, _, a2)| {
            let sd = (alpha - a2).norm() * self.tilt_noise_rad * n.sqrt();
            score - s2 >= lit::<T>(ISOLATE_SIGMAS) * sd
        });
        (kind, u8::try_from(k).ok(), decisive)
    }

    fn noise_test(&mut self, input: &MonitorInput<'_, T>, e_norm: T) -> Option<Detection> {
        let mut var = self.var_accel_n2;
        for c in input.thrust_n.iter() {
            if *c > T::zero() {
                var += self.var_thrust_n2 + *c * *c * self.var_knowledge;
            }
        }
        if var <= T::zero() {
            return None;
        }
        let z = e_norm * e_norm / var;
        if z > lit(NOISE_SKIP) {
            return None;
        }
        let before = self.noise;
        self.noise += (z - self.noise) * self.noise_gain;
        let half = lit::<T>(0.5 * NOISE_LIMIT);
        if before <= half && self.noise > half {
            self.noise_rise_t_s = input.t_s;
        }
        if self.noise <= lit(NOISE_LIMIT) {
            return None;
        }
        self.report(Detection {
            kind: FaultKind::ThrustNoise,
            thruster: None,
            onset_t_s: self.noise_rise_t_s,
            detected_t_s: input.t_s,
            t_s: input.t_s,
            magnitude: to_f64(self.noise),
        })
    }

    /// Whether the baseline has seen its warm-up samples: the noise and
    /// stuck-off tests run only then.
    fn warmed_up(&self) -> bool {
        self.seen >= self.windows.init + self.windows.noise_warmup
    }

    /// A detection, kept (the monitor reports one fault) and returned.
    fn report(&mut self, d: Detection) -> Option<Detection> {
        self.detected = Some(d);
        Some(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;

    const DT_S: f64 = 0.1;
    const MASS_KG: f64 = 600.0;
    const SIGMA_THRUST_N: f64 = 0.3e-6;
    const SIGMA_ACCEL: f64 = 4.1e-10;

    fn setup() -> (Allocator<f64>, Matrix3<f64>, ThrusterMonitor<f64>) {
        let layout = crate::maneuver::default_layout();
        let alloc = Allocator::<f64>::new(&layout);
        assert!(alloc.is_ok());
        let Ok(alloc) = alloc else { unreachable!() };
        let j_inv = Matrix3::from_diagonal(&Vector3::new(1.0 / 1020.0, 1.0 / 1823.0, 1.0 / 1018.0));
        let cfg = MonitorConfig {
            dt_s: DT_S,
            mass_kg: MASS_KG,
            thrust_noise_n: SIGMA_THRUST_N,
            accel_noise_m_s2: SIGMA_ACCEL,
            scale_sigma: 0.0,
            misalignment_rad: 0.0,
            tilt_noise_rad: 0.5e-9,
        };
        let m = ThrusterMonitor::new(&cfg, &alloc);
        assert!(m.is_some());
        let Some(m) = m else { unreachable!() };
        (alloc, j_inv, m)
    }

    /// A sample of the residual the thrusters `thrust_n` leave, with their
    /// noise times `noise_factor` and the accelerometer's, plus `extra_n`
    /// and a constant 60 uN (bias and solar pressure).
    fn sample(
        rng: &mut rand_pcg::Pcg64,
        alloc: &Allocator<f64>,
        thrust_n: &[f64; MAX_THRUSTERS],
        noise_factor: f64,
        extra_n: Vector3<f64>,
    ) -> Vector3<f64> {
        let mut f = Vector3::new(60e-6, -20e-6, 5e-6) + extra_n;
        for (k, c) in thrust_n.iter().enumerate() {
            if *c > 0.0 {
                let z: f64 = rng.sample(StandardNormal);
                if let Some((u, _)) = alloc.unit_wrench(k) {
                    f += u * (SIGMA_THRUST_N * noise_factor * z);
                }
            }
        }
        let a: [f64; 3] = core::array::from_fn(|_| rng.sample::<f64, _>(StandardNormal));
        f / MASS_KG + Vector3::from(a) * SIGMA_ACCEL
    }

    /// Sample `i`: accelerometer `a` under the thrusts `t` as commanded,
    /// no tilt innovation.
    fn untilted<'a>(
        i: usize,
        a: Vector3<f64>,
        alloc: &Allocator<f64>,
        t: &'a [f64; MAX_THRUSTERS],
    ) -> MonitorInput<'a, f64> {
        MonitorInput {
            t_s: i as f64 * DT_S,
            accel_m_s2: a,
            expected_force_n: alloc.wrench(t).0,
            thrust_n: t,
            innovation_rad: Vector2::zeros(),
        }
    }

    /// A yaw couple of 50 uN on thrusters 0 and 9 (the benchmark layout).
    fn couple() -> [f64; MAX_THRUSTERS] {
        let mut t = [0.0; MAX_THRUSTERS];
        t[0] = 50e-6;
        t[9] = 50e-6;
        t
    }

    #[test]
    fn nominal_noise_and_a_lone_glitch_raise_nothing() {
        let (alloc, j_inv, mut m) = setup();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let t = couple();
        for i in 0..20_000 {
            // A 150 uN glitch every 1000 samples, one sample long.
            let glitch = if i % 1000 == 500 {
                Vector3::new(90e-6, -90e-6, 90e-6)
            } else {
                Vector3::zeros()
            };
            let a = sample(&mut rng, &alloc, &t, 1.0, glitch);
            let input = untilted(i, a, &alloc, &t);
            assert_eq!(m.step(&input, &alloc, &j_inv), None, "sample {i}");
        }
        assert!(m.detected_t_s().is_none());
    }

    /// Thruster 0 gives `delivered_n` instead of what it was told; the
    /// tilt innovations carry its torque. The isolation when it comes.
    fn fly_fault(delivered_n: f64, commanded: [f64; MAX_THRUSTERS]) -> Option<Detection> {
        let (alloc, j_inv, mut m) = setup();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let Some((u0, tau)) = alloc.unit_wrench(0) else {
            unreachable!()
        };
        let step_n = delivered_n - commanded[0];
        // What the fault's torque leaves in the innovations, roughly: the
        // angle it adds grows as t^2.
        let alpha = j_inv * tau * step_n;
        for i in 0..200 {
            let on = i >= 100;
            let extra = if on { u0 * step_n } else { Vector3::zeros() };
            let a = sample(&mut rng, &alloc, &commanded, 1.0, extra);
            let k = (i as f64 - 99.0).max(0.0) * DT_S;
            let innovation = if on {
                Vector2::new(alpha.y, alpha.z) * (0.5 * k * k)
            } else {
                Vector2::zeros()
            };
            let input = MonitorInput {
                t_s: i as f64 * DT_S,
                accel_m_s2: a,
                expected_force_n: alloc.wrench(&commanded).0,
                thrust_n: &commanded,
                innovation_rad: innovation,
            };
            if let Some(d) = m.step(&input, &alloc, &j_inv) {
                assert!(i >= 100, "detected before the fault, at sample {i}");
                return Some(d);
            }
        }
        None
    }

    #[test]
    fn a_stuck_on_thruster_is_told_from_the_stuck_off_one_opposite_by_its_torque() {
        // Thruster 0 (pushing -X at y = +1) stuck at its maximum while told
        // nothing, against thruster 6 (pushing +X at y = +1) stuck off
        // while told 100 uN: the same force and yaw, opposite pitch.
        let mut idle_0 = [0.0; MAX_THRUSTERS];
        idle_0[6] = 100e-6;
        idle_0[3] = 100e-6;
        let d = fly_fault(100e-6, idle_0);
        assert!(d.is_some(), "no detection");
        let Some(d) = d else { return };
        assert_eq!((d.kind, d.thruster), (FaultKind::ThrusterStuckOn, Some(0)));
        assert!(
            d.detected_t_s <= d.t_s && d.t_s - d.onset_t_s <= 1.0,
            "{d:?}"
        );
        assert!((d.magnitude - 100e-6).abs() < 5e-6, "{d:?}");
    }

    #[test]
    fn a_stuck_off_thruster_is_named() {
        let d = fly_fault(0.0, couple());
        assert!(d.is_some(), "no detection");
        let Some(d) = d else { return };
        assert_eq!((d.kind, d.thruster), (FaultKind::ThrusterStuckOff, Some(0)));
    }

    #[test]
    fn five_times_the_thrust_noise_is_found_within_a_minute() {
        let (alloc, j_inv, mut m) = setup();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(13);
        let t = couple();
        let mut found = None;
        for i in 0..2000 {
            let factor = if i >= 1000 { 5.0 } else { 1.0 };
            let a = sample(&mut rng, &alloc, &t, factor, Vector3::zeros());
            let input = untilted(i, a, &alloc, &t);
            if let Some(d) = m.step(&input, &alloc, &j_inv) {
                found = Some((i, d));
                break;
            }
        }
        assert!(found.is_some(), "no detection");
        let Some((i, d)) = found else { return };
        assert!((1000..1600).contains(&i), "found at sample {i}");
        assert_eq!((d.kind, d.thruster), (FaultKind::ThrustNoise, None));
    }
}
