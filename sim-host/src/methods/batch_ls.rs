//! GRACE-style batch weighted least squares of the COM offset.
//!
//! GRACE and GRACE Follow-On calibrate their COM offset on the ground:
//! during a CoM calibration maneuver the spacecraft is shaken in attitude
//! about each axis in turn, and the accelerometer data of the whole
//! maneuver, with the angular rates and accelerations from the star
//! cameras and the attitude data, are fitted at once by least squares to
//! the lever-arm observation equations (see e.g. Wang et al., "Estimation
//! of the Center of Mass of GRACE-Type Gravity Satellites", Remote Sensing
//! 14(16):4030, 2022).
//!
//! Here: the 9 unknowns `x = [l, beta, alpha]` of
//! `a_k - F_k / m = A_k l + beta + alpha t_k + n_k` (module doc of
//! [`super`]) from all samples at once, `A_k` from the measured gyro and
//! angular-acceleration output (or Euler's equation, see
//! [`OmegaDotSource`]), each axis weighted by its noise variance. The normal
//! equations `N x = b`, `N = sum H_k^T R_k^-1 H_k (+ P0^-1)`,
//! `b = sum H_k^T R_k^-1 z_k`, are accumulated in the internal units of
//! [`super`], equilibrated by their diagonal and solved by Cholesky; the
//! formal covariance is `N^-1`. An optional rejection pass drops samples
//! whose normalised residual `e_k^T R_k^-1 e_k` exceeds the 3-dof
//! chi-square critical value and solves again, until the set of rejected
//! samples no longer changes (a sample rejected on an early solution comes
//! back if the later one fits it).
//!
//! The bias is `beta + alpha t` over the whole batch: the model's bias
//! random walk is not modelled (as in the GRACE-style fit), so over runs
//! long enough for the walk to matter the formal sigma is optimistic; the
//! [`super::ekf_rts`] filter carries the walk.

use super::{
    check_samples, chi2_3dof_critical, linearise, noise_variance_units, Cov, Linearised,
    MethodError, MethodEstimate, MethodModel, MethodSample, OmegaDotSource, Prior, State,
    ACC_UNITS_PER_M_S2, S_PER_TIME_UNIT,
};
use nalgebra::Vector3;

/// Samples the batch needs at least: 9 unknowns over 3 axes, and one
/// sample more so that the residuals carry information.
pub const MIN_SAMPLES: usize = 4;

/// Smallest pivot of the equilibrated normal matrix (whose diagonal is 1)
/// accepted as non-singular: below it the maneuver leaves a combination of
/// states unobserved to f64 precision.
const MIN_PIVOT: f64 = 1e-13;

/// How the batch is solved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchOptions {
    /// Source of `w_dot` in the regressor.
    pub source: OmegaDotSource,
    /// A Gaussian prior on the states (`None`: pure least squares, the
    /// GRACE-style estimate; `Some` to compare with a Kalman filter started
    /// from the same prior).
    pub prior: Option<Prior>,
    /// Significance of the chi-square (3 dof) residual rejection, e.g.
    /// 0.0027 for the 3-sigma equivalent; `None`: no rejection.
    pub rejection_significance: Option<f64>,
    /// Solutions at most (rejection and the lever-arm weight of the
    /// measured `w_dot` are iterated).
    pub max_iterations: usize,
}

impl Default for BatchOptions {
    fn default() -> Self {
        Self {
            source: OmegaDotSource::Measured,
            prior: None,
            rejection_significance: None,
            max_iterations: 10,
        }
    }
}

/// The full batch solution.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchSolution {
    /// The COM offset estimate.
    pub estimate: MethodEstimate,
    /// Bias `beta` at the first sample, m/s^2.
    pub beta_m_s2: [f64; 3],
    /// Bias drift rate `alpha`, m/s^3.
    pub alpha_m_s3: [f64; 3],
    /// Weighted residual sum of squares over the samples used.
    pub chi2: f64,
    /// Its degrees of freedom (`3 n - 9`; the prior is not counted).
    pub dof: usize,
    /// Solutions computed.
    pub iterations: usize,
    /// Indices of the rejected samples, increasing.
    pub rejected: Vec<usize>,
}

/// [`solve`], the offset estimate only.
pub fn estimate(
    samples: &[MethodSample],
    model: &MethodModel,
    opts: &BatchOptions,
) -> Result<MethodEstimate, MethodError> {
    solve(samples, model, opts).map(|s| s.estimate)
}

/// Solve the batch (module doc). Errors: non-finite or unordered samples,
/// fewer than [`MIN_SAMPLES`] (before or after rejection), a singular
/// normal matrix (a state the maneuver does not observe), an invalid model
/// or option.
pub fn solve(
    samples: &[MethodSample],
    model: &MethodModel,
    opts: &BatchOptions,
) -> Result<BatchSolution, MethodError> {
    model.check()?;
    check_samples(samples, MIN_SAMPLES)?;
    let gate = opts
        .rejection_significance
        .map(chi2_3dof_critical)
        .transpose()?;
    let prior_info = opts
        .prior
        .map(|p| p.variances().map(|v| v.map(|x| 1.0 / x)))
        .transpose()?;
    let t0 = samples.first().map_or(0.0, |s| s.t_s);
    let lin = samples
        .iter()
        .map(|s| linearise(s, model, opts.source, t0))
        .collect::<Result<Vec<_>, _>>()?;

    let mut accepted = vec![true; samples.len()];
    let mut l_guess_um = Vector3::zeros();
    let mut iterations = 0;
    loop {
        iterations += 1;
        let used = accepted.iter().filter(|&&a| a).count();
        if used < MIN_SAMPLES {
            return Err(MethodError::TooFewSamples {
                got: used,
                need: MIN_SAMPLES,
            });
        }
        let variances: Vec<Vector3<f64>> = samples
            .iter()
            .map(|s| noise_variance_units(s, model, opts.source, &l_guess_um))
            .collect();
        let (x, p) = normal_solve(&lin, &variances, &accepted, prior_info.as_ref())?;
        let nis: Vec<f64> = lin
            .iter()
            .zip(&variances)
            .map(|(m, r)| normalised_residual(m, r, &x))
            .collect();
        let next: Vec<bool> = match gate {
            Some(g) => nis.iter().map(|&q| q <= g).collect(),
            None => accepted.clone(),
        };
        let l_now = Vector3::new(x[0], x[1], x[2]);
        // The lever-arm weight depends on l only through the measured
        // w_dot's noise; once l has settled to well inside its sigma the
        // weights have too.
        let settled = match opts.source {
            OmegaDotSource::Measured if model.sigma_ang_accel_rad_s2 > 0.0 => {
                (0..3).all(|i| (l_now[i] - l_guess_um[i]).abs() <= 1e-3 * p[(i, i)].sqrt())
            }
            _ => true,
        };
        l_guess_um = l_now;
        if (next == accepted && settled) || iterations >= opts.max_iterations.max(1) {
            return Ok(solution(&x, &p, &nis, &accepted, iterations));
        }
        accepted = next;
    }
}

/// The solution at the state `x`, covariance `p`, over the samples
/// `accepted` (whose normalised residuals are in `nis`).
fn solution(
    x: &State,
    p: &Cov,
    nis: &[f64],
    accepted: &[bool],
    iterations: usize,
) -> BatchSolution {
    let used = accepted.iter().filter(|&&a| a).count();
    let chi2 = nis
        .iter()
        .zip(accepted)
        .filter(|(_, &a)| a)
        .map(|(q, _)| q)
        .sum();
    let rejected: Vec<usize> = accepted
        .iter()
        .enumerate()
        .filter(|(_, &a)| !a)
        .map(|(i, _)| i)
        .collect();
    let estimate = MethodEstimate::from_state(x, p, used, rejected.len());
    BatchSolution {
        estimate,
        beta_m_s2: [3, 4, 5].map(|i| x[i] / ACC_UNITS_PER_M_S2),
        alpha_m_s3: [6, 7, 8].map(|i| x[i] / (ACC_UNITS_PER_M_S2 * S_PER_TIME_UNIT)),
        chi2,
        dof: (3 * used).saturating_sub(9),
        iterations,
        rejected,
    }
}

/// `e^T R^-1 e` of one sample at the state `x`, `e = z - H x`.
fn normalised_residual(m: &Linearised, r: &Vector3<f64>, x: &State) -> f64 {
    let e = m.z - m.h * x;
    (0..3).map(|i| e[i] * e[i] / r[i]).sum()
}

/// Accumulate and solve the normal equations over the accepted samples:
/// the state and its covariance `N^-1`.
fn normal_solve(
    lin: &[Linearised],
    variances: &[Vector3<f64>],
    accepted: &[bool],
    prior_info: Option<&State>,
) -> Result<(State, Cov), MethodError> {
    let mut n = Cov::zeros();
    let mut b = State::zeros();
    for ((m, r), _) in lin.iter().zip(variances).zip(accepted).filter(|(_, &a)| a) {
        // R is diagonal: sum over axes of h_i h_i^T / r_i.
        for axis in 0..3 {
            let h = m.h.row(axis).transpose();
            let w = 1.0 / r[axis];
            n += h * h.transpose() * w;
            b += h * (m.z[axis] * w);
        }
    }
    if let Some(info) = prior_info {
        for i in 0..9 {
            n[(i, i)] += info[i];
        }
    }
    // Equilibrate so the Cholesky pivots measure observability, not units.
    let mut dscale = State::zeros();
    for i in 0..9 {
        let d = n[(i, i)];
        if !(d.is_finite() && d > 0.0) {
            return Err(if d.is_finite() {
                MethodError::Singular
            } else {
                MethodError::NonFiniteResult
            });
        }
        dscale[i] = 1.0 / d.sqrt();
    }
    let ne = Cov::from_fn(|r, c| n[(r, c)] * dscale[r] * dscale[c]);
    let chol = ne.cholesky().ok_or(MethodError::Singular)?;
    let min_pivot = (0..9)
        .map(|i| chol.l_dirty()[(i, i)].powi(2))
        .fold(f64::INFINITY, f64::min);
    if min_pivot.is_nan() || min_pivot <= MIN_PIVOT {
        return Err(MethodError::Singular);
    }
    let be = b.component_mul(&dscale);
    let x = chol.solve(&be).component_mul(&dscale);
    let inv = chol.inverse();
    let p = Cov::from_fn(|r, c| inv[(r, c)] * dscale[r] * dscale[c]);
    let p = (p + p.transpose()) * 0.5;
    if !(x.iter().all(|v| v.is_finite()) && p.iter().all(|v| v.is_finite())) {
        return Err(MethodError::NonFiniteResult);
    }
    Ok((x, p))
}

#[cfg(test)]
mod tests {
    use super::super::synth::{self, Synth};
    use super::*;

    #[test]
    fn noise_free_data_recovers_d_to_a_micro_micrometre() {
        let cfg = Synth::default();
        let (samples, model) = synth::generate(&cfg, None);
        let Ok(sol) = solve(&samples, &model, &BatchOptions::default()) else {
            unreachable!("the synthetic batch is observable")
        };
        for i in 0..3 {
            let err = sol.estimate.d_um[i] - cfg.d_um[i];
            assert!(err.abs() < 1e-6, "d[{i}] off by {err} um");
            assert!(sol.estimate.sigma_um[i] > 0.0);
        }
        for i in 0..3 {
            assert!((sol.beta_m_s2[i] - cfg.beta_m_s2[i]).abs() < 1e-15);
            assert!((sol.alpha_m_s3[i] - cfg.alpha_m_s3[i]).abs() < 1e-17);
        }
        assert_eq!(sol.estimate.samples_used, samples.len());
        assert!(sol.chi2 < 1e-12, "chi2 {}", sol.chi2);
    }

    #[test]
    fn noisy_estimates_are_within_4_sigma_and_sigma_matches_the_scatter() {
        let cfg = Synth::default();
        let mut z2 = Vec::new();
        for seed in 0..50 {
            let (samples, model) = synth::generate(&cfg, Some(seed));
            let Ok(sol) = solve(&samples, &model, &BatchOptions::default()) else {
                unreachable!("the synthetic batch is observable")
            };
            for i in 0..3 {
                let z = (sol.estimate.d_um[i] - cfg.d_um[i]) / sol.estimate.sigma_um[i];
                assert!(z.abs() < 4.0, "seed {seed} axis {i}: {z} sigma");
                z2.push(z * z);
            }
            // The weights are the noise's: chi2 per dof near 1.
            let red = sol.chi2 / sol.dof as f64;
            assert!((red - 1.0).abs() < 0.1, "seed {seed}: reduced chi2 {red}");
        }
        let rms = (z2.iter().sum::<f64>() / z2.len() as f64).sqrt();
        assert!((rms - 1.0).abs() < 0.25, "RMS error / sigma = {rms}");
    }

    #[test]
    fn an_injected_100_sigma_outlier_is_rejected_and_counted() {
        let cfg = Synth {
            outlier: Some((1234, 100.0)),
            ..Synth::default()
        };
        let (samples, model) = synth::generate(&cfg, Some(7));
        let opts = BatchOptions {
            rejection_significance: Some(1e-4),
            ..BatchOptions::default()
        };
        let Ok(sol) = solve(&samples, &model, &opts) else {
            unreachable!("the synthetic batch is observable")
        };
        assert!(sol.rejected.contains(&1234), "{:?}", sol.rejected);
        assert_eq!(sol.estimate.samples_rejected, sol.rejected.len());
        assert_eq!(
            sol.estimate.samples_used + sol.estimate.samples_rejected,
            samples.len()
        );
        // At 1e-4 over 3000 samples, about 0.3 good samples are expected out.
        assert!(sol.rejected.len() <= 3, "{:?}", sol.rejected);
        // Without the pass the outlier stays in and the fit says so.
        let Ok(plain) = solve(&samples, &model, &BatchOptions::default()) else {
            unreachable!("the synthetic batch is observable")
        };
        assert_eq!(plain.estimate.samples_rejected, 0);
        assert!(
            plain.chi2 > sol.chi2 + 1e4,
            "{} vs {}",
            plain.chi2,
            sol.chi2
        );
    }

    /// Errors in variables: output noise on `w_dot` twice its signal's RMS
    /// shrinks the measured-regressor estimate to about a third
    /// (`var(w_dot) / (var(w_dot) + sigma^2)` = 2 / (2 + 4)), which its
    /// formal sigma does not show; Euler's equation from the torque is
    /// unbiased on the same data.
    #[test]
    fn a_noisy_w_dot_attenuates_the_measured_regressor_but_not_euler() {
        let cfg = Synth {
            sigma_ang_accel_rad_s2: 2e-6,
            n: 6000,
            ..Synth::default()
        };
        let (samples, model) = synth::generate(&cfg, Some(11));
        let euler = BatchOptions {
            source: OmegaDotSource::EulerFromTorque,
            ..BatchOptions::default()
        };
        let (Ok(meas), Ok(eul)) = (
            estimate(&samples, &model, &BatchOptions::default()),
            estimate(&samples, &model, &euler),
        ) else {
            unreachable!("the synthetic batch is observable")
        };
        for i in 0..3 {
            let ratio = meas.d_um[i] / cfg.d_um[i];
            assert!((ratio - 1.0 / 3.0).abs() < 0.1, "axis {i}: ratio {ratio}");
            assert!(
                (cfg.d_um[i] - meas.d_um[i]).abs() > 10.0 * meas.sigma_um[i],
                "axis {i}: the bias hides in the formal sigma"
            );
            let z = (eul.d_um[i] - cfg.d_um[i]) / eul.sigma_um[i];
            assert!(z.abs() < 4.0, "axis {i}: Euler {z} sigma");
        }
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        let cfg = Synth::default();
        let (mut samples, model) = synth::generate(&cfg, Some(1));
        let opts = BatchOptions::default();
        assert!(matches!(
            solve(&samples[..3], &model, &opts),
            Err(MethodError::TooFewSamples { got: 3, need: 4 })
        ));
        samples[10].accel_m_s2[1] = f64::NAN;
        assert!(matches!(
            solve(&samples, &model, &opts),
            Err(MethodError::NonFiniteSample { index: 10 })
        ));
        samples[10].accel_m_s2[1] = 0.0;
        samples[11].t_s = samples[10].t_s;
        assert!(matches!(
            solve(&samples, &model, &opts),
            Err(MethodError::TimeNotIncreasing { index: 11 })
        ));
        // No rotation at all: l is unobservable.
        let (mut still, _) = synth::generate(&cfg, Some(1));
        for s in &mut still {
            s.gyro_rad_s = [0.0; 3];
            s.gyro_start_rad_s = [0.0; 3];
            s.ang_accel_rad_s2 = [0.0; 3];
        }
        assert!(matches!(
            solve(&still, &model, &opts),
            Err(MethodError::Singular)
        ));
        let mut bad = model;
        bad.mass_kg = 0.0;
        assert!(matches!(
            solve(&still, &bad, &opts),
            Err(MethodError::InvalidModel("mass_kg"))
        ));
    }
}
