//! The Cramer-Rao bound of what was executed (docs/design.md, "The bound
//! of what was executed").
//!
//! The flight software reports a 1-sigma computed from what it believes
//! about its own measurements. This module computes, from the truth alone,
//! the smallest covariance any unbiased estimator of the same linear model
//! could reach on the data the run actually produced: the posterior
//! Cramer-Rao bound of
//!
//! `a_k = A_k l + alpha t_k + beta_k + n_k`, `A = [omega_dot x] + [omega x]^2`,
//!
//! with `omega_dot` the truth's executed step-averaged angular acceleration,
//! the noise the truth's own accelerometer white noise plus the thrust noise
//! of the thrusters that fired, and `beta` walking as the truth's bias
//! walks. For a linear-Gaussian model that bound is the Kalman covariance,
//! so a covariance-only recursion computes it; no state is estimated.
//!
//! Beside it, the attitude-response channel (`response`): what the beam
//! tilts tell of `d` through the torque `F_net x d` of a net force about
//! the true COM. The two are fused by their informations on `l`
//! ([`CrBound::sigma_l_um`]).
//!
//! It is written apart from the onboard filter on purpose (own scaling,
//! own regressor, own noise model from the truth's configuration), so that
//! an error in one does not show up in both.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

mod linalg;
mod model;
mod response;

pub use linalg::skew;
use linalg::{
    all_finite, joseph_covariance_n, joseph_covariance_sparse_symmetric, mul_sparse, SparseRow,
};
pub use model::{BoundError, BoundModel, BoundPrior};
// `l` is carried in um.
use protocol::units::UM_PER_M;

/// Acceleration units per m/s^2: accelerations are carried in 1e-10 m/s^2,
/// where the accelerometer's white noise is of order one.
const ACC_UNITS_PER_M_S2: f64 = 1e10;
/// Seconds per time unit: time is carried in ks from the first sample, so
/// that `alpha t` and `beta` have comparable columns over an hour's run.
const S_PER_TIME_UNIT: f64 = 1e3;
/// `A` [1/s^2] times this maps `l` [um] to acceleration units.
const REGRESSOR_UNITS: f64 = ACC_UNITS_PER_M_S2 / UM_PER_M;

/// Covariance of `[l (um), alpha (1e-10 m/s^2 per ks), beta (1e-10 m/s^2)]`.
type Cov = SMatrix<f64, 9, 9>;
/// One scalar measurement's row of `H`.
type Row = SVector<f64, 9>;

/// One executed control step as the bound takes it (body axes).
#[derive(Debug, Clone, Copy)]
pub struct ExecutedStep<'a> {
    /// Time of the sample that averages the step (its end), s.
    pub t_s: f64,
    /// Angular acceleration averaged over the step, rad/s^2.
    pub omega_dot_rad_s2: [f64; 3],
    /// Body rate at the start of the step, rad/s.
    pub omega_start_rad_s: [f64; 3],
    /// Body rate at the end of the step, rad/s.
    pub omega_end_rad_s: [f64; 3],
    /// Thrust commands held over the step, N (layout order).
    pub thrust_n: &'a [f64],
}

/// `[omega_dot x] + ([omega_0 x]^2 + [omega_1 x]^2) / 2`, 1/s^2: the
/// regressor of a step-averaged accelerometer sample, from the step's
/// angular acceleration and its two end rates. The bound and the host-side
/// methods (`crate::methods::regressor`) both take it from here.
pub fn averaged_regressor(
    omega_dot_rad_s2: &Vector3<f64>,
    omega_start_rad_s: &Vector3<f64>,
    omega_end_rad_s: &Vector3<f64>,
) -> Matrix3<f64> {
    let w0 = skew(omega_start_rad_s);
    let w1 = skew(omega_end_rad_s);
    skew(omega_dot_rad_s2) + (w0 * w0 + w1 * w1) * 0.5
}

/// `A` of the step-averaged sample, 1/s^2: `[omega_dot x]` of the
/// step-averaged angular acceleration, and `[omega x]^2` averaged over the
/// step's two ends, since the truth's sample averages the kinematic
/// acceleration over them the same way (`World::step`).
pub fn step_regressor(s: &ExecutedStep<'_>) -> Matrix3<f64> {
    averaged_regressor(
        &Vector3::from(s.omega_dot_rad_s2),
        &Vector3::from(s.omega_start_rad_s),
        &Vector3::from(s.omega_end_rad_s),
    )
}

/// Root of the mean of the squares of the three components.
pub fn rms3(v: [f64; 3]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / 3.0).sqrt()
}

/// The bound so far: the covariance of `[l, alpha, beta]` of the
/// accelerometer channel after every step given, in the internal units of
/// the module doc, and the attitude-response channel's beside it
/// (`response`), the two fused in [`CrBound::sigma_l_um`].
#[derive(Debug, Clone)]
pub struct CrBound {
    model: BoundModel,
    p: Cov,
    response: response::Response,
    t0_s: Option<f64>,
    last_t_s: Option<f64>,
    samples: u64,
}

impl CrBound {
    /// The bound before any sample: the prior.
    pub fn new(model: BoundModel) -> Result<Self, BoundError> {
        model.check()?;
        let pr = model.prior;
        let sl = pr.sigma_l_m * UM_PER_M;
        let sa = pr.sigma_alpha_m_s3 * ACC_UNITS_PER_M_S2 * S_PER_TIME_UNIT;
        let sb = pr.sigma_beta_m_s2 * ACC_UNITS_PER_M_S2;
        let diag = Row::from_fn(|i, _| match i {
            0..=2 => sl * sl,
            3..=5 => sa * sa,
            _ => sb * sb,
        });
        Ok(Self {
            response: response::Response::new(&model)?,
            model,
            p: Cov::from_diagonal(&diag),
            t0_s: None,
            last_t_s: None,
            samples: 0,
        })
    }

    /// Add one executed step's sample: the bias walks from the previous
    /// sample to this one, then the three axes update one after another
    /// (their noise is independent). On error nothing is changed.
    pub fn add(&mut self, s: &ExecutedStep<'_>) -> Result<(), BoundError> {
        let inputs = [s.omega_dot_rad_s2, s.omega_start_rad_s, s.omega_end_rad_s];
        if !(s.t_s.is_finite() && inputs.iter().flatten().all(|x| x.is_finite())) {
            return Err(BoundError::NonFiniteInput);
        }
        if self.last_t_s.is_some_and(|t| s.t_s <= t) {
            return Err(BoundError::TimeNotIncreasing);
        }
        let r_m2_s4 = self.model.noise_variance_m2_s4(s.thrust_n)?;
        let t0 = self.t0_s.unwrap_or(s.t_s);
        let t_units = (s.t_s - t0) / S_PER_TIME_UNIT;
        let a = step_regressor(s) * REGRESSOR_UNITS;
        let mut p = self.p;
        if let Some(t_prev) = self.last_t_s {
            let walk = self.model.bias_walk_m_s2_rt_s * ACC_UNITS_PER_M_S2;
            let q = walk * walk * (s.t_s - t_prev);
            for i in 6..9 {
                p[(i, i)] += q;
            }
        }
        for axis in 0..3 {
            let sparse = [
                (0, a[(axis, 0)]),
                (1, a[(axis, 1)]),
                (2, a[(axis, 2)]),
                (3 + axis, t_units),
                (6 + axis, 1.0),
            ];
            let r = r_m2_s4[axis] * ACC_UNITS_PER_M_S2 * ACC_UNITS_PER_M_S2;
            joseph_update(&mut p, &sparse, r);
        }
        if !all_finite(&p) {
            return Err(BoundError::NonFiniteCovariance { t_s: s.t_s });
        }
        // Changes nothing on error either, so the two commit together.
        self.response.add(&self.model, s.t_s, s.thrust_n)?;
        self.p = p;
        self.t0_s = Some(t0);
        self.last_t_s = Some(s.t_s);
        self.samples += 1;
        Ok(())
    }

    /// The bound on each component of `l` (equally of `d = -l`), um, of
    /// both channels fused: their informations on `l` added, each channel's
    /// own nuisance states (drift and bias; attitude, rate and disturbance)
    /// marginalised first, and the prior on `l`, which each carries, counted
    /// once. The noises of the two are taken as independent (the module doc
    /// of `response` says what that leaves out).
    pub fn sigma_l_um(&self) -> Result<[f64; 3], BoundError> {
        let info = |c: Matrix3<f64>| {
            c.cholesky()
                .map(|ch| ch.inverse())
                .ok_or(BoundError::NotPositiveDefinite)
        };
        let sl = self.model.prior.sigma_l_m * UM_PER_M;
        let prior_info = Matrix3::identity() / (sl * sl);
        let accel = info(self.p.fixed_view::<3, 3>(0, 0).into_owned())?;
        let resp = info(self.response.cov_d())?;
        let fused = info(accel + resp - prior_info)?;
        let out = [0, 1, 2].map(|i| fused[(i, i)].max(0.0).sqrt());
        if out.iter().all(|x| x.is_finite()) {
            Ok(out)
        } else {
            Err(BoundError::NotPositiveDefinite)
        }
    }

    /// The accelerometer channel's bound alone on each component of `l`, um.
    pub fn accel_sigma_l_um(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| self.p[(i, i)].max(0.0).sqrt())
    }

    /// The attitude-response channel's bound alone on each component of
    /// `d`, um.
    pub fn response_sigma_d_um(&self) -> [f64; 3] {
        let c = self.response.cov_d();
        [0, 1, 2].map(|i| c[(i, i)].max(0.0).sqrt())
    }

    /// Samples taken.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The model in use.
    pub fn model(&self) -> &BoundModel {
        &self.model
    }
}

/// One scalar measurement `h x + noise(r)` folded into `p` in Joseph form,
/// `(I - k h) P (I - k h)^T + r k k^T`, then re-symmetrised: the diffuse
/// prior makes the first updates cancel many digits, and this form keeps
/// `p` symmetric and positive semi-definite through that. A measurement
/// whose innovation variance is not positive (zero noise on a direction
/// already known exactly) carries nothing more and is skipped; one that is
/// not finite leaves `p` non-finite for the caller to refuse.
///
/// The products are associated so that no 9 x 9 x 9 product is formed (it
/// ran three times per step and was most of the bound's cost): `(I - k h)
/// P = P - k (P h)^T` (P is symmetric, and `P h` is at hand from the gain),
/// then `X (I - k h)^T = X - (X h) k^T`. Term for term the same Joseph
/// expression (not the optimal-gain shortcut `(I - k h) P`), so it keeps
/// the form's robustness; only the rounding differs from the dense product.
///
/// `h` is given by its non-zero entries (five of nine: the regressor row,
/// the drift's time and the bias's 1), and the products run over those
/// alone in the dense products' order (`linalg::joseph_covariance_sparse`),
/// so the numbers are the dense form's; `p` is symmetric to the bit, so
/// one triangle is formed (`linalg::joseph_covariance_sparse_symmetric`),
/// the same numbers.
fn joseph_update(p: &mut Cov, sparse: SparseRow<'_>, r: f64) {
    let ph = mul_sparse(p, sparse);
    let mut h = Row::zeros();
    for &(j, hj) in sparse {
        h[j] = hj;
    }
    let s = h.dot(&ph) + r;
    if s.is_finite() && s <= 0.0 {
        return;
    }
    joseph_covariance_sparse_symmetric(p, sparse, &ph, &(ph / s), r);
}

/// The Joseph covariance of one scalar update with gain `k` and `P h`
/// already at hand, re-symmetrised, associated as [`joseph_update`] says.
/// Shared with the host-side EKF (`crate::methods::ekf_rts`); each caller
/// keeps its own rule for a measurement that carries nothing.
pub fn joseph_covariance(p: &mut Cov, h: &Row, ph: &Row, k: &Row, r: f64) {
    joseph_covariance_n(p, h, ph, k, r);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::truth::ThrusterSpec;

    const SIGMA_M_S2: f64 = 4e-10;

    fn model(thrusters: Vec<ThrusterSpec>) -> BoundModel {
        BoundModel {
            sigma_accel_m_s2: SIGMA_M_S2,
            thrust_noise_n: 0.3e-6,
            mass_kg: 600.0,
            thrusters,
            bias_walk_m_s2_rt_s: 0.0,
            inertia_kg_m2: [[1020.0, 0.0, 0.0], [0.0, 1823.0, 0.0], [0.0, 0.0, 1018.0]],
            sigma_tilt_rad: 0.5e-9,
            attitude_disturbance_walk_rad_s3_rt_s: 0.0,
            beam2_azimuth_rad: None,
            prior: BoundPrior::DIFFUSE,
        }
    }

    fn thruster(dir: [f64; 3]) -> ThrusterSpec {
        ThrusterSpec {
            r_m: [1.0, 0.0, 0.0],
            dir,
            max_n: 1e-4,
        }
    }

    /// Yaw acceleration +a for `m` steps, -a for `m`, ..., over `n` steps
    /// (a whole number of periods), no rate, commands `thrust_n` held.
    fn square_wave(b: &mut CrBound, a: f64, m: usize, n: usize, thrust_n: &[f64]) {
        for k in 0..n {
            let sign = if (k / m).is_multiple_of(2) { 1.0 } else { -1.0 };
            let step = ExecutedStep {
                t_s: 0.1 * (k + 1) as f64,
                omega_dot_rad_s2: [0.0, 0.0, sign * a],
                omega_start_rad_s: [0.0; 3],
                omega_end_rad_s: [0.0; 3],
                thrust_n,
            };
            assert_eq!(b.add(&step), Ok(()));
        }
    }

    /// The exact bound of the square wave, um, for white noise `sigma`.
    ///
    /// Yaw `w` gives `wd x l = (-w l_y, w l_x, 0)`: axis X observes `l_y`
    /// and axis Y `l_x` through the regressor `u_k = -+a s_k`, each beside
    /// its own drift `t_k` and bias `1`. With the bias and drift
    /// marginalised the information on `l_y` is `(|u|^2 - (u.t~)^2/|t~|^2)
    /// / sigma^2`, `t~` the centred time: `u` has zero sum, so it is
    /// orthogonal to the bias column, and over whole periods of half-length
    /// `m` `sum s_k k = -m N / 2`, so `(u.t~)^2/|t~|^2 = 3 a^2 m^2 N /
    /// (N^2 - 1)`, about 1e-6 of `|u|^2 = N a^2` here.
    fn expected_um(sigma_m_s2: f64, a: f64, m: usize, n: usize) -> f64 {
        let (m, n) = (m as f64, n as f64);
        let info = n * a * a * (1.0 - 3.0 * m * m / (n * n - 1.0));
        sigma_m_s2 / info.sqrt() * UM_PER_M
    }

    #[test]
    fn a_yaw_square_wave_bounds_l_x_and_l_y_at_sigma_over_a_root_n() {
        let (a, m, n) = (1e-6, 5, 6000);
        let Ok(mut b) = CrBound::new(model(Vec::new())) else {
            unreachable!("the test model is valid")
        };
        square_wave(&mut b, a, m, n, &[]);
        let got = b.accel_sigma_l_um();
        let want = expected_um(SIGMA_M_S2, a, m, n);
        let naive = SIGMA_M_S2 / (a * (n as f64).sqrt()) * UM_PER_M;
        for (axis, g) in got.iter().take(2).enumerate() {
            assert!(
                (g / want - 1.0).abs() < 1e-8,
                "l[{axis}]: bound {g} um, exact {want} um"
            );
            assert!((g / naive - 1.0).abs() < 0.02, "{g} vs {naive}");
        }
        // l_z never enters A = [wd x] with wd along z: it keeps its prior.
        let prior_um = BoundPrior::DIFFUSE.sigma_l_m * UM_PER_M;
        assert!((got[2] / prior_um - 1.0).abs() < 1e-12, "{}", got[2]);
        assert_eq!(b.samples(), n as u64);
    }

    #[test]
    fn thrusters_pushing_along_x_add_their_noise_to_r_x_only() {
        let dirs = vec![
            thruster([1.0, 0.0, 0.0]),
            thruster([-1.0, 0.0, 0.0]),
            thruster([0.0, 1.0, 0.0]),
            thruster([0.0, 0.0, 1.0]),
        ];
        let mdl = model(dirs);
        // Two X thrusters fire; the Y one is off, the Z one commanded below
        // zero is clamped off by the truth and silent too.
        let cmd = [2e-5, 1e-6, 0.0, -3e-6];
        let Ok(r) = mdl.noise_variance_m2_s4(&cmd) else {
            unreachable!("four commands for four thrusters")
        };
        let s2 = SIGMA_M_S2 * SIGMA_M_S2;
        let per = (mdl.thrust_noise_n / mdl.mass_kg).powi(2);
        assert!((r[0] - (s2 + 2.0 * per)).abs() < 1e-12 * s2, "{r:?}");
        assert_eq!([r[1], r[2]], [s2, s2]);
        assert_eq!(
            mdl.noise_variance_m2_s4(&cmd[..3]),
            Err(BoundError::ThrustLength {
                expected: 4,
                got: 3
            })
        );

        // Seen in the bound: X observes l_y under yaw, so only l_y loosens,
        // by the root of the variance ratio; l_x (seen on Y) is as before.
        let (a, m, n) = (1e-6, 5, 6000);
        let Ok(mut b) = CrBound::new(mdl) else {
            unreachable!("the test model is valid")
        };
        square_wave(&mut b, a, m, n, &cmd);
        let got = b.accel_sigma_l_um();
        let want_y = expected_um(r[0].sqrt(), a, m, n);
        let want_x = expected_um(SIGMA_M_S2, a, m, n);
        assert!((got[1] / want_y - 1.0).abs() < 1e-8, "{got:?} vs {want_y}");
        assert!((got[0] / want_x - 1.0).abs() < 1e-8, "{got:?} vs {want_x}");
    }

    /// Without process noise the recursion must equal the batch Fisher
    /// information `P0^-1 + sum H^T R^-1 H`, inverted, on a signal with
    /// every term of `A` (rates included) and uneven noise.
    #[test]
    fn the_recursion_equals_the_batch_information() {
        let mut mdl = model(vec![thruster([0.0, 0.6, 0.8])]);
        mdl.prior = BoundPrior {
            sigma_l_m: 1e-3,
            sigma_alpha_m_s3: 1e-9,
            sigma_beta_m_s2: 1e-6,
        };
        let Ok(mut b) = CrBound::new(mdl.clone()) else {
            unreachable!("the test model is valid")
        };
        let p0 = b.p;
        let mut info = p0.try_inverse().unwrap_or_else(Cov::zeros);
        for k in 0..400 {
            let t = 0.1 * (k + 1) as f64;
            let fire = [if k % 3 == 0 { 1e-5 } else { 0.0 }];
            let s = ExecutedStep {
                t_s: t,
                omega_dot_rad_s2: [2e-6 * (0.7 * t).sin(), 1e-6 * (1.3 * t).cos(), 3e-6],
                omega_start_rad_s: [1e-3, -2e-3, 5e-4],
                omega_end_rad_s: [1.1e-3, -2e-3, 4e-4],
                thrust_n: &fire,
            };
            assert_eq!(b.add(&s), Ok(()));
            let a = step_regressor(&s) * REGRESSOR_UNITS;
            let r = mdl.noise_variance_m2_s4(&fire).unwrap_or([f64::NAN; 3]);
            for axis in 0..3 {
                let mut h = Row::zeros();
                for j in 0..3 {
                    h[j] = a[(axis, j)];
                }
                h[3 + axis] = (t - 0.1) / S_PER_TIME_UNIT;
                h[6 + axis] = 1.0;
                info += h * h.transpose() / (r[axis] * ACC_UNITS_PER_M_S2 * ACC_UNITS_PER_M_S2);
            }
        }
        let batch = info.try_inverse().unwrap_or_else(Cov::zeros);
        for i in 0..3 {
            let (rec, bat) = (b.p[(i, i)], batch[(i, i)]);
            assert!((rec / bat - 1.0).abs() < 1e-8, "l[{i}]: {rec} vs {bat}");
        }
    }

    /// A walking bias takes some of the information: a little for a walk
    /// slow against the square wave (the wave is nearly orthogonal to it),
    /// all of it for a bias free to jump between samples.
    #[test]
    fn a_walking_bias_takes_information_from_l() {
        let (a, m, n) = (1e-6, 5, 3000);
        let walking = |rate: f64| {
            let mut mdl = model(Vec::new());
            mdl.bias_walk_m_s2_rt_s = rate;
            let Ok(mut b) = CrBound::new(mdl) else {
                unreachable!("the test models are valid")
            };
            square_wave(&mut b, a, m, n, &[]);
            b.accel_sigma_l_um()
        };
        let (still, slow, free) = (walking(0.0), walking(1e-11), walking(1e-3));
        let prior_um = BoundPrior::DIFFUSE.sigma_l_m * UM_PER_M;
        for i in 0..2 {
            assert!(slow[i] > still[i] * (1.0 + 1e-5), "{slow:?} vs {still:?}");
            assert!(slow[i] < still[i] * 1.01, "{slow:?} vs {still:?}");
            assert!(free[i] > 0.9 * prior_um, "{free:?}");
        }
    }

    #[test]
    fn bad_input_is_refused_and_changes_nothing() {
        let Ok(mut b) = CrBound::new(model(Vec::new())) else {
            unreachable!("the test model is valid")
        };
        let mut s = ExecutedStep {
            t_s: 1.0,
            omega_dot_rad_s2: [1e-6, 0.0, 0.0],
            omega_start_rad_s: [0.0; 3],
            omega_end_rad_s: [0.0; 3],
            thrust_n: &[],
        };
        assert_eq!(b.add(&s), Ok(()));
        let before = b.p;
        assert_eq!(b.add(&s), Err(BoundError::TimeNotIncreasing));
        s.t_s = 2.0;
        s.omega_dot_rad_s2[1] = f64::NAN;
        assert_eq!(b.add(&s), Err(BoundError::NonFiniteInput));
        s.omega_dot_rad_s2 = [1e300; 3];
        assert!(matches!(
            b.add(&s),
            Err(BoundError::NonFiniteCovariance { .. })
        ));
        assert_eq!(b.p, before);
        assert_eq!(b.samples(), 1);
        let mut bad = model(Vec::new());
        bad.mass_kg = 0.0;
        assert!(matches!(
            CrBound::new(bad),
            Err(BoundError::InvalidModel("mass_kg"))
        ));
    }
}
