//! Taiji-1-style Kalman filter, Rauch-Tung-Striebel smoother and
//! chi-square innovation elimination.
//!
//! Taiji-1 calibrated its COM offset in orbit from the gravitational
//! reference sensor's data with an extended Kalman filter combined with a
//! Rauch-Tung-Striebel smoother, using a chi-square test to eliminate
//! outliers, cross-checked by a nonlinear least-squares estimate (Wei et
//! al., "Calibration of the in-orbit center-of-mass of TaiJi-1",
//! arXiv:2307.01724).
//!
//! Here the state is `x = [l, beta, alpha]` (internal units of [`super`])
//! and the measurement `z_k = a_k - F_k / m = H_k x + n_k`,
//! `H_k = [A_k, I, t_k I]`, with `A_k` built from the measured gyro and
//! angular-acceleration output (or Euler's equation, see
//! [`OmegaDotSource`]). Since `A_k` is a function of measured data, not of
//! the state, the measurement is linear in `x`: the EKF's Jacobian is `H_k`
//! itself, its linearisation is exact, and a linear Kalman filter is the
//! EKF of this model (an EKF is needed only when attitude or rates are
//! states too). The transition is the identity (`l` and `alpha` constant,
//! `beta` a random walk of the accelerometer bias, optionally `l` a random
//! walk), so `x_{k+1|k} = x_{k|k}` and `P_{k+1|k} = P_{k|k} + Q_k` with `Q_k`
//! diagonal.
//!
//! - Forward pass: predict, then gate: the normalised innovation squared
//!   `nu^T S^-1 nu`, `S = H P H^T + R`, above the 3-dof chi-square critical
//!   value at the given significance eliminates the sample (no update;
//!   counted); otherwise the three axes update one after another in Joseph
//!   form (R is diagonal, so this is the vector update). The lever-arm
//!   weight of a measured `w_dot` takes `l` from the filter before the
//!   update (the batch iterates it on its own solution instead, so the two
//!   agree exactly only without that term).
//! - Backward pass (RTS): `C_k = P_{k|k} P_{k+1|k}^-1`,
//!   `x_{k|N} = x_{k|k} + C_k (x_{k+1|N} - x_{k+1|k})`,
//!   `P_{k|N} = P_{k|k} + C_k (P_{k+1|N} - P_{k+1|k}) C_k^T`. Only
//!   `x_{k|k}` and `P_{k|k}` are stored (36,000 steps: about 26 MB);
//!   `P_{k+1|k}` is recomputed from the diagonal `Q_k`.
//!
//! Reported: the smoothed `l` at the first sample (hence `d = -l`) and its
//! smoothed covariance. With no process noise on `l` it equals the forward
//! filter's final estimate (a constant is the same at every time).

use super::{
    check_samples, chi2_3dof_critical, linearise, noise_variance_units, Cov, MethodError,
    MethodEstimate, MethodModel, MethodSample, OmegaDotSource, Prior, State, ACC_UNITS_PER_M_S2,
};
use nalgebra::{Matrix3, Vector3};
use protocol::units::UM_PER_M;

/// Samples the filter needs at least (as the batch: 9 states, 3 axes).
pub const MIN_SAMPLES: usize = 4;

/// How the filter runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfOptions {
    /// Source of `w_dot` in the regressor.
    pub source: OmegaDotSource,
    /// Initial state (zero) uncertainty.
    pub prior: Prior,
    /// Let `beta` walk at the model's `bias_walk_m_s2_rt_s` (else constant).
    pub bias_walk: bool,
    /// Random-walk density of `l`, m per sqrt(s); 0 for a constant offset.
    pub l_walk_m_rt_s: f64,
    /// Significance of the chi-square (3 dof) innovation elimination, e.g.
    /// 0.001; `None`: every sample is used.
    pub elimination_significance: Option<f64>,
}

impl Default for EkfOptions {
    fn default() -> Self {
        Self {
            source: OmegaDotSource::Measured,
            prior: Prior::DIFFUSE,
            bias_walk: true,
            l_walk_m_rt_s: 0.0,
            elimination_significance: Some(1e-3),
        }
    }
}

/// What the filter and smoother give.
#[derive(Debug, Clone, PartialEq)]
pub struct EkfRtsOutput {
    /// Smoothed offset at the first sample, with its smoothed covariance.
    pub smoothed_first: MethodEstimate,
    /// The forward filter's estimate after the last sample.
    pub forward_final: MethodEstimate,
    /// Smoothed bias `beta` at the first sample, m/s^2.
    pub smoothed_beta_first_m_s2: [f64; 3],
    /// Indices of the eliminated samples, increasing.
    pub rejected: Vec<usize>,
}

/// [`run`], the smoothed offset at the first sample only.
pub fn estimate(
    samples: &[MethodSample],
    model: &MethodModel,
    opts: &EkfOptions,
) -> Result<MethodEstimate, MethodError> {
    run(samples, model, opts).map(|o| o.smoothed_first)
}

/// Diagonal process noise over `dt_s`, internal units.
fn process_noise(model: &MethodModel, opts: &EkfOptions, dt_s: f64) -> State {
    let ql = (opts.l_walk_m_rt_s * UM_PER_M).powi(2) * dt_s;
    let qb = if opts.bias_walk {
        (model.bias_walk_m_s2_rt_s * ACC_UNITS_PER_M_S2).powi(2) * dt_s
    } else {
        0.0
    };
    State::from_fn(|i, _| match i {
        0..=2 => ql,
        3..=5 => qb,
        _ => 0.0,
    })
}

/// Filter forward, smooth backward (module doc).
pub fn run(
    samples: &[MethodSample],
    model: &MethodModel,
    opts: &EkfOptions,
) -> Result<EkfRtsOutput, MethodError> {
    model.check()?;
    check_samples(samples, MIN_SAMPLES)?;
    if !(opts.l_walk_m_rt_s.is_finite() && opts.l_walk_m_rt_s >= 0.0) {
        return Err(MethodError::InvalidModel("l_walk_m_rt_s"));
    }
    let gate = opts
        .elimination_significance
        .map(chi2_3dof_critical)
        .transpose()?;
    let t0 = samples.first().map_or(0.0, |s| s.t_s);

    let mut x = State::zeros();
    let mut p = Cov::from_diagonal(&opts.prior.variances()?);
    let mut xs: Vec<State> = Vec::with_capacity(samples.len());
    let mut ps: Vec<Cov> = Vec::with_capacity(samples.len());
    let mut rejected = Vec::new();
    let mut last_t = t0;
    for (k, s) in samples.iter().enumerate() {
        let q = process_noise(model, opts, s.t_s - last_t);
        for i in 0..9 {
            p[(i, i)] += q[i];
        }
        last_t = s.t_s;
        let m = linearise(s, model, opts.source, t0)?;
        let l_guess = Vector3::new(x[0], x[1], x[2]);
        let r = noise_variance_units(s, model, opts.source, &l_guess);
        let nu = m.z - m.h * x;
        let keep = match gate {
            None => true,
            Some(g) => {
                let s_mat = m.h * p * m.h.transpose() + Matrix3::from_diagonal(&r);
                let chol = s_mat.cholesky().ok_or(MethodError::Singular)?;
                nu.dot(&chol.solve(&nu)) <= g
            }
        };
        if keep {
            for axis in 0..3 {
                let h = m.h.row(axis).transpose();
                let innovation = m.z[axis] - h.dot(&x);
                joseph_update(&mut x, &mut p, &h, r[axis], innovation);
            }
        } else {
            rejected.push(k);
        }
        if !(x.iter().all(|v| v.is_finite()) && p.iter().all(|v| v.is_finite())) {
            return Err(MethodError::NonFiniteResult);
        }
        xs.push(x);
        ps.push(p);
    }
    let used = samples.len() - rejected.len();
    if used < MIN_SAMPLES {
        return Err(MethodError::TooFewSamples {
            got: used,
            need: MIN_SAMPLES,
        });
    }
    let forward_final = MethodEstimate::from_state(&x, &p, used, rejected.len());

    let (x_s, p_s) = smooth_back(samples, model, opts, &xs, &ps, (x, p))?;
    Ok(EkfRtsOutput {
        smoothed_first: MethodEstimate::from_state(&x_s, &p_s, used, rejected.len()),
        forward_final,
        smoothed_beta_first_m_s2: [3, 4, 5].map(|i| x_s[i] / ACC_UNITS_PER_M_S2),
        rejected,
    })
}

/// The backward (RTS) pass from the filter's final pair `last` over the
/// forward pairs `xs`, `ps`: the smoothed pair at the first sample.
fn smooth_back(
    samples: &[MethodSample],
    model: &MethodModel,
    opts: &EkfOptions,
    xs: &[State],
    ps: &[Cov],
    last: (State, Cov),
) -> Result<(State, Cov), MethodError> {
    // (x_s, p_s) is the smoothed pair at step k+1.
    let (mut x_s, mut p_s) = last;
    for k in (0..samples.len().saturating_sub(1)).rev() {
        let (Some(xk), Some(pk), Some(next)) = (xs.get(k), ps.get(k), samples.get(k + 1)) else {
            return Err(MethodError::NonFiniteResult);
        };
        let q = process_noise(
            model,
            opts,
            next.t_s - samples.get(k).map_or(next.t_s, |s| s.t_s),
        );
        if q.iter().all(|&v| v == 0.0) {
            // P_{k+1|k} = P_{k|k}: C = I, and the smoothed pair carries
            // back unchanged (exactly, not to rounding).
            continue;
        }
        let mut p_pred = *pk;
        for i in 0..9 {
            p_pred[(i, i)] += q[i];
        }
        let chol = p_pred.cholesky().ok_or(MethodError::Singular)?;
        // C^T = P_{k+1|k}^-1 P_{k|k} (both symmetric).
        let c = chol.solve(pk).transpose();
        x_s = xk + c * (x_s - xk);
        let ps_new = pk + c * (p_s - p_pred) * c.transpose();
        p_s = (ps_new + ps_new.transpose()) * 0.5;
    }
    if !(x_s.iter().all(|v| v.is_finite()) && p_s.iter().all(|v| v.is_finite())) {
        return Err(MethodError::NonFiniteResult);
    }
    Ok((x_s, p_s))
}

/// One scalar measurement `h x + noise(r)` with innovation `innovation`
/// folded into `(x, p)`; the covariance in Joseph form,
/// `(I - k h) P (I - k h)^T + r k k^T`, re-symmetrised: the diffuse prior
/// makes the first updates cancel many digits, and this form keeps `p`
/// symmetric positive semi-definite through that. A measurement whose
/// innovation variance is not positive carries nothing and is skipped.
fn joseph_update(x: &mut State, p: &mut Cov, h: &State, r: f64, innovation: f64) {
    let ph = *p * h;
    let s = h.dot(&ph) + r;
    if !(s.is_finite() && s > 0.0) {
        return;
    }
    let k = ph / s;
    *x += k * innovation;
    crate::bound::joseph_covariance(p, h, &ph, &k, r);
}

#[cfg(test)]
mod tests {
    use super::super::batch_ls::{self, BatchOptions};
    use super::super::synth::{self, Synth};
    use super::*;

    fn no_gate() -> EkfOptions {
        EkfOptions {
            elimination_significance: None,
            ..EkfOptions::default()
        }
    }

    /// A prior wide enough that its pull on a noise-free estimate is far
    /// below the 1e-6 um asked (1 m on l).
    const WIDE: Prior = Prior {
        sigma_l_m: 1.0,
        sigma_beta_m_s2: 1e-3,
        sigma_alpha_m_s3: 1e-6,
    };

    #[test]
    fn noise_free_data_recovers_d_to_a_micro_micrometre() {
        let cfg = Synth::default();
        let (samples, model) = synth::generate(&cfg, None);
        let opts = EkfOptions {
            prior: WIDE,
            ..EkfOptions::default()
        };
        let Ok(out) = run(&samples, &model, &opts) else {
            unreachable!("the synthetic run is observable")
        };
        for est in [out.smoothed_first, out.forward_final] {
            for i in 0..3 {
                let err = est.d_um[i] - cfg.d_um[i];
                assert!(err.abs() < 1e-6, "d[{i}] off by {err} um");
            }
        }
        for i in 0..3 {
            assert!((out.smoothed_beta_first_m_s2[i] - cfg.beta_m_s2[i]).abs() < 1e-15);
        }
        assert!(out.rejected.is_empty(), "{:?}", out.rejected);
    }

    #[test]
    fn noisy_estimates_are_within_4_sigma_and_sigma_matches_the_scatter() {
        let cfg = Synth::default();
        let mut z2 = Vec::new();
        for seed in 0..50 {
            let (samples, model) = synth::generate(&cfg, Some(seed));
            let Ok(est) = estimate(&samples, &model, &no_gate()) else {
                unreachable!("the synthetic run is observable")
            };
            for i in 0..3 {
                let z = (est.d_um[i] - cfg.d_um[i]) / est.sigma_um[i];
                assert!(z.abs() < 4.0, "seed {seed} axis {i}: {z} sigma");
                z2.push(z * z);
            }
        }
        let rms = (z2.iter().sum::<f64>() / z2.len() as f64).sqrt();
        assert!((rms - 1.0).abs() < 0.25, "RMS error / sigma = {rms}");
    }

    #[test]
    fn the_filter_without_process_noise_is_the_batch_and_the_smoother_its_final() {
        let cfg = Synth::default();
        let (samples, model) = synth::generate(&cfg, Some(3));
        let kf_opts = EkfOptions {
            bias_walk: false,
            ..no_gate()
        };
        let ls_opts = BatchOptions {
            prior: Some(kf_opts.prior),
            ..BatchOptions::default()
        };
        let (Ok(kf), Ok(ls)) = (
            run(&samples, &model, &kf_opts),
            batch_ls::estimate(&samples, &model, &ls_opts),
        ) else {
            unreachable!("the synthetic run is observable")
        };
        for i in 0..3 {
            let sig = ls.sigma_um[i];
            let dd = kf.forward_final.d_um[i] - ls.d_um[i];
            assert!(
                dd.abs() < 1e-6 * sig,
                "axis {i}: KF - LS = {dd} um, sigma {sig}"
            );
            let ds = kf.forward_final.sigma_um[i] / sig - 1.0;
            assert!(ds.abs() < 1e-6, "axis {i}: sigma ratio - 1 = {ds}");
            for j in 0..3 {
                let dc = kf.forward_final.cov_um2[i][j] - ls.cov_um2[i][j];
                assert!(dc.abs() < 1e-6 * sig * ls.sigma_um[j], "cov {i}{j}");
            }
            assert_eq!(kf.smoothed_first.d_um[i], kf.forward_final.d_um[i]);
        }

        // With the bias walking but l constant, the smoother's l at the
        // first sample is still the filter's final l...
        let walking = Synth {
            walk_m_s2_rt_s: 1e-11,
            ..cfg
        };
        let (samples, model) = synth::generate(&walking, Some(3));
        let Ok(kf) = run(&samples, &model, &no_gate()) else {
            unreachable!("the synthetic run is observable")
        };
        for i in 0..3 {
            let sig = kf.forward_final.sigma_um[i];
            let dd = kf.smoothed_first.d_um[i] - kf.forward_final.d_um[i];
            assert!(
                dd.abs() < 1e-6 * sig,
                "axis {i}: smoothed - final = {dd} um"
            );
            let ds = kf.smoothed_first.sigma_um[i] / sig - 1.0;
            assert!(ds.abs() < 1e-6, "axis {i}: sigma ratio - 1 = {ds}");
        }
        // ... and it is not once l may walk (the check can fail).
        let l_walks = EkfOptions {
            l_walk_m_rt_s: 1e-7,
            ..no_gate()
        };
        let Ok(kf) = run(&samples, &model, &l_walks) else {
            unreachable!("the synthetic run is observable")
        };
        let differs = (0..3).any(|i| {
            (kf.smoothed_first.d_um[i] - kf.forward_final.d_um[i]).abs()
                > 1e-3 * kf.forward_final.sigma_um[i]
        });
        assert!(differs, "{:?} vs {:?}", kf.smoothed_first, kf.forward_final);
    }

    #[test]
    fn an_injected_100_sigma_outlier_is_eliminated_and_counted() {
        let cfg = Synth {
            outlier: Some((1234, 100.0)),
            ..Synth::default()
        };
        let (samples, model) = synth::generate(&cfg, Some(7));
        let opts = EkfOptions {
            elimination_significance: Some(1e-4),
            ..EkfOptions::default()
        };
        let Ok(out) = run(&samples, &model, &opts) else {
            unreachable!("the synthetic run is observable")
        };
        assert!(out.rejected.contains(&1234), "{:?}", out.rejected);
        assert!(out.rejected.len() <= 3, "{:?}", out.rejected);
        let est = out.smoothed_first;
        assert_eq!(est.samples_rejected, out.rejected.len());
        assert_eq!(est.samples_used + est.samples_rejected, samples.len());
        for i in 0..3 {
            let z = (est.d_um[i] - cfg.d_um[i]) / est.sigma_um[i];
            assert!(z.abs() < 4.0, "axis {i}: {z} sigma");
        }
    }
}
