//! A stuck-off thruster that is asked for only a little: one sequential
//! test per thruster.
//!
//! A thruster stuck off takes away exactly what it was commanded, along
//! its own direction. When the loop asks it for a few uN, the departure
//! never reaches the step threshold (20 uN) and its slow average stays
//! under [`super::SLOW_LIMIT_N`]; on the holding secondary of
//! `fault-secondary-stuck-off` the fault then went unnamed for minutes
//! while the loop pushed on the dead thruster and the beam drifted out.
//! What the command history knows is how much was taken away at every
//! sample: for thruster `k` commanded `c` the departure along `-u_k` is
//! `c` if it is stuck off and 0 if not. The log-likelihood ratio of those
//! two, with the noise `sigma` along `u_k`, is `c (y - c/2) / sigma^2`
//! per sample (`y` the departure along `-u_k`); a CUSUM (the sum, reset
//! at 0 from below) crosses [`LIMIT`] when the evidence is decisive, and
//! an idle thruster adds nothing. Each thruster's test is its own
//! isolation: two thrusters along one axis are told apart by their
//! commands, which differ from sample to sample.
//!
//! What the test allows for:
//! - the thrusters' scale and direction knowledge is a bias that stays,
//!   not a noise: up to `KNOWLEDGE_SIGMAS` of it, summed over the
//!   commanded thrusts, is taken off `y` before the test;
//! - a glitch: `y` is clipped to [`OUTLIER_SIGMAS`] beyond either
//!   hypothesis, and no sample adds more than a third of the limit, so
//!   that at least three samples make a detection, as for a step;
//! - thrust noise out of family: the variance is scaled up by the noise
//!   statistic when it is above 1.
//!
//! The monitor runs the tests once its baseline has warmed up, as it does
//! the noise test: before, a glitch among the baseline's first samples
//! biases it by about what a thruster asked for a fraction of a uN takes
//! away.

use nalgebra::{RealField, Vector3};

use super::super::allocation::{Allocator, MAX_THRUSTERS};
use crate::math::lit;

/// Log-likelihood ratio at which a thruster is declared stuck off.
pub const LIMIT: f64 = 30.0;
/// Departure beyond either hypothesis, in standard deviations, at which a
/// sample is clipped.
pub const OUTLIER_SIGMAS: f64 = 4.0;
/// Least share of [`LIMIT`] a single sample's ratio may add, inverted: at
/// least this many samples make a detection.
pub const LEAST_SAMPLES: f64 = 3.0;

/// The per-thruster tests.
#[derive(Debug, Clone, Copy)]
pub(super) struct StuckOff<T: RealField + Copy> {
    llr: [T; MAX_THRUSTERS],
    /// When each test last left 0, s.
    onset_t_s: [f64; MAX_THRUSTERS],
}

/// The noise model one sample is tested with.
#[derive(Debug, Clone, Copy)]
pub(super) struct Noise<T> {
    /// Accelerometer noise per axis as force, N^2.
    pub(super) var_accel_axis_n2: T,
    /// Thrust noise per firing thruster, N^2.
    pub(super) var_thrust_n2: T,
    /// Relative knowledge variance of a commanded thrust, at its allowed
    /// sigmas.
    pub(super) var_knowledge: T,
    /// The noise statistic's inflation (at least 1).
    pub(super) inflation: T,
}

impl<T: RealField + Copy> StuckOff<T> {
    pub(super) fn new() -> Self {
        Self {
            llr: [T::zero(); MAX_THRUSTERS],
            onset_t_s: [0.0; MAX_THRUSTERS],
        }
    }

    /// One sample: departure `e_n` from the baseline, the thrusts
    /// `thrust_n` that flew. The thruster now declared stuck off, its
    /// onset and the thrust it was last commanded, if any (the largest
    /// ratio among those over the limit).
    pub(super) fn step(
        &mut self,
        t_s: f64,
        e_n: &Vector3<T>,
        thrust_n: &[T; MAX_THRUSTERS],
        alloc: &Allocator<T>,
        noise: &Noise<T>,
    ) -> Option<(u8, f64, T)> {
        let limit = lit::<T>(LIMIT);
        let cap = limit / lit::<T>(LEAST_SAMPLES);
        let clip = lit::<T>(OUTLIER_SIGMAS);
        // The firing thrusters' directions, and what their knowledge
        // allows, once for every test.
        let count = alloc.count().min(MAX_THRUSTERS);
        let mut dirs = [Vector3::zeros(); MAX_THRUSTERS];
        let mut var_known = T::zero();
        let mut bias = T::zero();
        for ((d, c), k) in dirs.iter_mut().zip(thrust_n.iter()).zip(0..count) {
            if let Some((u, _)) = alloc.unit_wrench(k) {
                *d = u;
            }
            if *c > T::zero() {
                var_known += *c * *c * noise.var_knowledge;
                bias += *c;
            }
        }
        let bias = bias * noise.var_knowledge.sqrt();
        let mut best: Option<(usize, T)> = None;
        for (k, ((u, c), (s, on))) in dirs
            .iter()
            .zip(thrust_n.iter())
            .zip(self.llr.iter_mut().zip(self.onset_t_s.iter_mut()))
            .enumerate()
            .take(count)
        {
            let c = *c;
            if c <= T::zero() {
                continue;
            }
            let mut var = noise.var_accel_axis_n2 + var_known;
            for (uj, cj) in dirs.iter().zip(thrust_n.iter()).take(count) {
                if *cj > T::zero() {
                    let along = uj.dot(u);
                    var += noise.var_thrust_n2 * along * along;
                }
            }
            var *= noise.inflation;
            if var <= T::zero() {
                continue;
            }
            let sigma = var.sqrt();
            let y = (-e_n.dot(u) - bias)
                .max(-clip * sigma)
                .min(c + clip * sigma);
            let inc = (c * (y - c * lit::<T>(0.5)) / var).min(cap);
            if *s <= T::zero() && inc > T::zero() {
                *on = t_s;
            }
            *s = (*s + inc).max(T::zero());
            if *s >= limit && best.is_none_or(|(_, b)| *s > b) {
                best = Some((k, *s));
            }
        }
        let (k, _) = best?;
        let onset = self.onset_t_s.get(k).copied()?;
        let c = thrust_n.get(k).copied()?;
        Some((u8::try_from(k).ok()?, onset, c))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{MonitorConfig, MonitorInput, ThrusterMonitor};
    use super::*;
    use nalgebra::{Matrix3, Vector2};
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;

    const DT_S: f64 = 0.1;
    const MASS_KG: f64 = 600.0;
    const SIGMA_THRUST_N: f64 = 0.3e-6;
    const SIGMA_ACCEL: f64 = 4.1e-10;

    /// Fly `n` samples of a hold asking thruster 5 for `c5_n` (with a
    /// small couple on 8 and 11 beside it), thruster 5 giving nothing from
    /// sample `fault_at` on, 1% of samples carrying a 50-sigma spike on
    /// each axis. The sample and detection the monitor gives, if any.
    fn fly(
        c5_n: f64,
        fault_at: usize,
        n: usize,
        seed: u64,
    ) -> Option<(usize, super::super::Detection)> {
        let alloc = Allocator::<f64>::new(&crate::maneuver::default_layout()).ok()?;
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
        let mut m = ThrusterMonitor::new(&cfg, &alloc)?;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        for i in 0..n {
            let mut t = [0.0; MAX_THRUSTERS];
            // The command varies from sample to sample, as a hold's does.
            let wobble: f64 = rng.random_range(0.5..1.5);
            t[5] = c5_n * wobble;
            t[8] = 2e-6;
            t[11] = 2e-6;
            let mut f = Vector3::new(30e-6, -10e-6, 5e-6);
            for (k, c) in t.iter().enumerate() {
                let delivered = if k == 5 && i >= fault_at { 0.0 } else { *c };
                if *c > 0.0 {
                    let (u, _) = alloc.unit_wrench(k)?;
                    let z: f64 = rng.sample(StandardNormal);
                    f += u * (delivered + SIGMA_THRUST_N * z);
                }
            }
            let a: [f64; 3] = core::array::from_fn(|_| {
                let z: f64 = rng.sample(StandardNormal);
                let spike = if rng.random_range(0.0..1.0) < 0.01 {
                    50.0
                } else {
                    0.0
                };
                (z + spike * z.signum()) * SIGMA_ACCEL
            });
            let input = MonitorInput {
                t_s: i as f64 * DT_S,
                accel_m_s2: f / MASS_KG + Vector3::from(a),
                expected_force_n: alloc.wrench(&t).0,
                thrust_n: &t,
                innovation_rad: Vector2::zeros(),
            };
            if let Some(d) = m.step(&input, &alloc, &j_inv) {
                return Some((i, d));
            }
        }
        None
    }

    #[test]
    fn a_thruster_stuck_off_while_asked_for_one_un_is_named_in_seconds() {
        // One uN is a twentieth of the step threshold and an eighth of the
        // slow limit; the ratio's drift is c^2 / 2 sigma^2, about 2 a
        // sample at the hold's noise, so the limit of 30 takes some 15
        // samples.
        for seed in 0..8 {
            let found = fly(1e-6, 200, 2000, seed);
            assert!(found.is_some(), "seed {seed}: not found");
            let Some((i, d)) = found else { return };
            assert!((200..260).contains(&i), "seed {seed}: found at sample {i}");
            assert_eq!(
                (d.kind, d.thruster),
                (protocol::FaultKind::ThrusterStuckOff, Some(5)),
                "seed {seed}"
            );
        }
    }

    #[test]
    fn a_hold_with_spikes_and_no_fault_raises_nothing() {
        // An hour of samples at 1% spikes of 50 sigma, thruster 5 asked for
        // 1 uN and then 10 uN, doing it.
        for (seed, c5) in [(1, 1e-6), (2, 10e-6)] {
            assert_eq!(fly(c5, usize::MAX, 36_000, seed), None, "seed {seed}");
        }
    }
}
