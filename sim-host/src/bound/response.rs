//! The attitude-response channel of the executed bound (docs/design.md,
//! "The bound of what was executed"): what the beam tilts could tell of `d`
//! through the torque a net force makes about the true COM.
//!
//! The thrusters' torque about the true COM is `tau_nom + F_net x d`, so per
//! body axis `i` in (pitch Y, yaw Z), and roll X where two beams measure it,
//! with the commanded torque and the net force held over the step,
//!
//! `theta_i'' = u_i + b_i + b_dot_i s + [J^-1 (F_net x d)]_i + w_i`,
//!
//! `u` the known commanded response (it moves no covariance), `b + b_dot s`
//! the smooth disturbance the truth's gravity gradient, solar pressure and
//! gyroscopic torque make (its walk a model choice, 0 by default: the
//! truth's disturbances do not walk), `w` the thrust noise's torque
//! `J^-1 sum_k n_k (r_k x u_k)` over the thrusters that fired, white per
//! step and correlated between the axes. The tilt sensor measures
//! `theta_y, theta_z` with the truth's white noise; a second telescope at
//! azimuth `a` (the triangle's primary) measures `-sin a theta_x + cos a
//! theta_y` with its own, which is what carries roll. For this
//! linear-Gaussian model the bound is the Kalman covariance; this recursion
//! computes it from the truth's configuration alone, apart from the onboard
//! filter (`fsw/src/estimation/attitude_response.rs`).
//!
//! Left out: the correlation of a thruster's noise between this channel
//! and the accelerometer's (the same `n_k` pushes the test mass and turns
//! the spacecraft); the two are fused as independent, as the onboard
//! fusion does. Roll in a pair, which only the star tracker sees; the
//! second beam's `theta_z`, which the onboard model does not take either.

use super::linalg::{all_finite, joseph_covariance_sparse, mul_sparse, skew};
use super::model::{BoundError, BoundModel};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use protocol::units::{NRAD_PER_RAD, UM_PER_M};

/// `J^-1 (F x d)` [rad/s^2 for d in m] times this is nrad/s^2 for `d` in um.
const RESPONSE_UNITS: f64 = NRAD_PER_RAD / UM_PER_M;
/// The body axis of each attitude axis in state order: pitch (Y), yaw (Z),
/// then roll (X) when a second beam measures it.
const BODY_AXIS: [usize; 3] = [1, 2, 0];

/// States of `AX` attitude axes: `theta, omega, b, b_dot` for pitch, yaw
/// (and roll) (nrad, nrad/s, nrad/s^2, nrad/s^3), then `d` (um); `N = 4 AX
/// + 3`.
type Cov<const N: usize> = SMatrix<f64, N, N>;
type Row<const N: usize> = SVector<f64, N>;

/// Prior 1-sigma of the attitude states (nrad, nrad/s, nrad/s^2,
/// nrad/s^3): 0.1 mrad, 10 urad/s, 1 urad/s^2 (1e-3 N m on 1000 kg m^2),
/// 1 nrad/s^3, each far beyond what a calibration flies in, so that the
/// first tilts set them and the bound is the data's.
const PRIOR_SIGMA: [f64; 4] = [1e5, 1e4, 1e3, 1.0];

/// The channel in a pair (pitch and yaw) and in the triangle (roll too).
pub(super) type PairResponse = ResponseBound<2, 11>;
pub(super) type TriangleResponse = ResponseBound<3, 15>;

/// The channel as the primary's telescopes make it.
#[derive(Debug, Clone)]
pub(super) enum Response {
    /// Each boxed: 3 and 5.6 KB, built once a run.
    Pair(Box<PairResponse>),
    Triangle(Box<TriangleResponse>),
}

impl Response {
    /// Roll is counted when the model has a second beam.
    pub(super) fn new(model: &BoundModel) -> Result<Self, BoundError> {
        Ok(match model.beam2_azimuth_rad {
            None => Self::Pair(Box::new(PairResponse::new(model, None)?)),
            Some(a) => Self::Triangle(Box::new(TriangleResponse::new(model, Some(a))?)),
        })
    }

    /// [`ResponseBound::add`].
    pub(super) fn add(
        &mut self,
        model: &BoundModel,
        t_s: f64,
        thrust_n: &[f64],
    ) -> Result<(), BoundError> {
        match self {
            Self::Pair(r) => r.add(model, t_s, thrust_n),
            Self::Triangle(r) => r.add(model, t_s, thrust_n),
        }
    }

    /// [`ResponseBound::cov_d`].
    pub(super) fn cov_d(&self) -> Matrix3<f64> {
        match self {
            Self::Pair(r) => r.cov_d(),
            Self::Triangle(r) => r.cov_d(),
        }
    }
}

/// The covariance of the attitude-response channel's states so far.
#[derive(Debug, Clone)]
pub(super) struct ResponseBound<const AX: usize, const N: usize> {
    /// Two covariances, `p[cur]` the one so far: a step writes the other
    /// and makes it current only once it is finite, so that an error
    /// changes nothing without a copy of the N x N in and out.
    p: [Cov<N>; 2],
    cur: usize,
    /// `Phi P` of the step in progress.
    phi_p: Cov<N>,
    /// `J^-1`, 1/(kg m^2).
    jinv: Matrix3<f64>,
    /// Each thruster's arm `r_k x u_k`, m.
    arms: Vec<Vector3<f64>>,
    /// `sigma_tilt^2`, nrad^2.
    var_tilt: f64,
    /// `walk^2` of `b_dot`, (nrad/s^3)^2 per s.
    var_walk: f64,
    /// The second beam's tilt row, `(cos a, -sin a)` on pitch's and roll's
    /// `theta` (`None` in a pair).
    beam2_row: Option<(f64, f64)>,
    last_t_s: Option<f64>,
}

impl<const AX: usize, const N: usize> ResponseBound<AX, N> {
    /// Index of `d_x`.
    const D0: usize = 4 * AX;

    /// The prior, `d` at the bound's diffuse `sigma_l_m`; roll (`AX = 3`)
    /// only with the second beam's azimuth, rad.
    pub(super) fn new(
        model: &BoundModel,
        beam2_azimuth_rad: Option<f64>,
    ) -> Result<Self, BoundError> {
        let shape_ok =
            N == 4 * AX + 3 && (AX == 2 || AX == 3) && beam2_azimuth_rad.is_some() == (AX == 3);
        if !shape_ok || beam2_azimuth_rad.is_some_and(|a| !a.is_finite() || a.sin() == 0.0) {
            return Err(BoundError::InvalidModel("beam2_azimuth_rad"));
        }
        let jinv = Matrix3::from(model.inertia_kg_m2)
            .transpose()
            .try_inverse()
            .filter(|m| m.iter().all(|x| x.is_finite()))
            .ok_or(BoundError::InvalidModel("inertia_kg_m2"))?;
        let sd = model.prior.sigma_l_m * UM_PER_M;
        let diag = Row::<N>::from_fn(|i, _| match i {
            i if i < Self::D0 => PRIOR_SIGMA[i % 4] * PRIOR_SIGMA[i % 4],
            _ => sd * sd,
        });
        let tilt = model.sigma_tilt_rad * NRAD_PER_RAD;
        let walk = model.attitude_disturbance_walk_rad_s3_rt_s * NRAD_PER_RAD;
        let p = Cov::<N>::from_diagonal(&diag);
        Ok(Self {
            p: [p, p],
            cur: 0,
            phi_p: Cov::<N>::zeros(),
            jinv,
            arms: model
                .thrusters
                .iter()
                .map(|t| Vector3::from(t.r_m).cross(&Vector3::from(t.dir)))
                .collect(),
            var_tilt: tilt * tilt,
            var_walk: walk * walk,
            beam2_row: beam2_azimuth_rad.map(|a| (a.cos(), -a.sin())),
            last_t_s: None,
        })
    }

    /// Propagate over the step that ended at `t_s` under these held
    /// commands (the first call only starts the clock), then take the tilts
    /// sampled at its end. On error nothing is changed.
    pub(super) fn add(
        &mut self,
        model: &BoundModel,
        t_s: f64,
        thrust_n: &[f64],
    ) -> Result<(), BoundError> {
        let step = self
            .last_t_s
            .map(|t_prev| self.transition(model, t_s - t_prev, thrust_n));
        let [p0, p1] = &mut self.p;
        let (from, p) = if self.cur == 0 {
            (&*p0, p1)
        } else {
            (&*p1, p0)
        };
        if let Some((phi, q)) = step {
            // `Phi P Phi^T = Phi (Phi P)^T` (P symmetric), each product
            // over `Phi`'s non-zeros rather than dense (the dense pair
            // added 13% to a run's CPU time), the second reading `Phi P`'s
            // rows in place of its transpose's columns, then `Q` added at
            // its non-zeros.
            phi.left(from, &mut self.phi_p);
            phi.left_of_transpose(&self.phi_p, p);
            q.add_to(p);
        } else {
            *p = *from;
        }
        if self.var_tilt > 0.0 {
            for axis in 0..2 {
                // `h = e_i`: `P h` is `P`'s column `i` and `h . P h` its
                // diagonal entry, exactly as the dense products give them.
                let i = 4 * axis;
                let ph: Row<N> = p.column(i).into_owned();
                let s = p[(i, i)] + self.var_tilt;
                joseph_covariance_sparse(p, &[(i, 1.0)], &ph, &(ph / s), self.var_tilt);
            }
            if let Some((on_pitch, on_roll)) = self.beam2_row {
                second_beam_update(p, &[(0, on_pitch), (8, on_roll)], self.var_tilt);
            }
        }
        if !all_finite(p) {
            return Err(BoundError::NonFiniteCovariance { t_s });
        }
        self.cur = 1 - self.cur;
        self.last_t_s = Some(t_s);
        Ok(())
    }

    /// `Phi` and `Q` of one step of length `dt_s`: the held net force makes
    /// `d` drive the attitude axes, the firing thrusters' noise is a held
    /// random acceleration, and `b_dot` walks.
    fn transition(
        &self,
        model: &BoundModel,
        dt_s: f64,
        thrust_n: &[f64],
    ) -> (Transition<AX>, Noise<AX>) {
        let mut force_n = Vector3::zeros();
        let mut w = SMatrix::<f64, AX, AX>::zeros();
        let rows = |v: Vector3<f64>| {
            let a = self.jinv * v;
            SVector::<f64, AX>::from_fn(|i, _| a[BODY_AXIS[i]])
        };
        let var_thrust = model.thrust_noise_n * model.thrust_noise_n;
        for ((spec, arm), &c) in model.thrusters.iter().zip(&self.arms).zip(thrust_n) {
            let f = c.clamp(0.0, spec.max_n);
            if f > 0.0 {
                force_n += Vector3::from(spec.dir) * f;
                let g = rows(*arm) * NRAD_PER_RAD;
                w += g * g.transpose() * var_thrust;
            }
        }
        let jf = self.jinv * skew(&force_n) * RESPONSE_UNITS;
        let (dt2, dt3) = (dt_s * dt_s / 2.0, dt_s * dt_s * dt_s / 6.0);
        let mut phi = Transition {
            dt_s,
            dt2,
            dt3,
            drive: [[[0.0; 3]; 2]; AX],
        };
        for (drive, &row) in phi.drive.iter_mut().zip(&BODY_AXIS) {
            for j in 0..3 {
                drive[0][j] = jf[(row, j)] * dt2;
                drive[1][j] = jf[(row, j)] * dt_s;
            }
        }
        let q = Noise {
            gamma: [dt2, dt_s],
            w,
            walk: self.var_walk * dt_s,
        };
        (phi, q)
    }

    /// The covariance of `d` (um^2), which is that of `l = -d`.
    pub(super) fn cov_d(&self) -> Matrix3<f64> {
        self.p().fixed_view::<3, 3>(Self::D0, Self::D0).into_owned()
    }

    /// The covariance so far.
    fn p(&self) -> &Cov<N> {
        if self.cur == 0 {
            &self.p[0]
        } else {
            &self.p[1]
        }
    }
}

/// The second beam's tilt, `h` on pitch's and roll's `theta` (roll's is
/// state 8, after pitch's and yaw's four), folded in with its own noise.
fn second_beam_update<const N: usize>(p: &mut Cov<N>, h: &[(usize, f64)], var_tilt: f64) {
    let ph = mul_sparse(p, h);
    let s: f64 = h.iter().map(|&(j, hj)| hj * ph[j]).sum::<f64>() + var_tilt;
    joseph_covariance_sparse(p, h, &ph, &(ph / s), var_tilt);
}

/// `Q` of one step by its non-zero entries: per axis pair `(a, b)` the
/// held noise acceleration's `w[(a, b)]` through `gamma = [dt^2/2, dt]`
/// into `theta, omega`, and `b_dot`'s walk on its diagonal.
struct Noise<const AX: usize> {
    gamma: [f64; 2],
    w: SMatrix<f64, AX, AX>,
    walk: f64,
}

impl<const AX: usize> Noise<AX> {
    /// `m + Q`, in place: at `Q`'s non-zeros the same sums as the dense
    /// `m + Q`, and elsewhere the dense sum adds `+0.0`, which changes no
    /// entry that is not `-0.0`; [`Transition::left`]'s entries never are.
    fn add_to<const N: usize>(&self, m: &mut Cov<N>) {
        for a in 0..AX {
            let i = 4 * a;
            for b in 0..AX {
                for (pa, ga) in self.gamma.iter().enumerate() {
                    for (pb, gb) in self.gamma.iter().enumerate() {
                        m[(i + pa, 4 * b + pb)] += ga * gb * self.w[(a, b)];
                    }
                }
            }
            m[(i + 3, i + 3)] += self.walk;
        }
    }
}

/// `Phi` of one step by its non-zero entries: per axis, `theta, omega, b,
/// b_dot` a cubic in the step (`theta` row `1, dt, dt^2/2, dt^3/6`, `omega`
/// row `1, dt, dt^2/2`, `b` row `1, dt`, `b_dot` row `1`), `theta` and
/// `omega` driven by `d` (`drive[axis][0]` the `theta` row's `G dt^2/2`,
/// `drive[axis][1]` the `omega` row's `G dt`), and `d` held.
struct Transition<const AX: usize> {
    dt_s: f64,
    dt2: f64,
    dt3: f64,
    drive: [[[f64; 3]; 2]; AX],
}

impl<const AX: usize> Transition<AX> {
    /// `Phi m` into `out`, each entry the sum over the row's non-zeros in
    /// ascending column order, from zero, as a dense product skipping
    /// zeros sums it (for a finite `m`).
    fn left<const N: usize>(&self, m: &Cov<N>, out: &mut Cov<N>) {
        for (o, c) in out.data.0.iter_mut().zip(&m.data.0) {
            self.column(c, o);
        }
    }

    /// `Phi m^T` into `out`, as [`Transition::left`] of `m`'s transpose:
    /// each column of `m^T` gathered from a row of `m`.
    fn left_of_transpose<const N: usize>(&self, m: &Cov<N>, out: &mut Cov<N>) {
        for (j, o) in out.data.0.iter_mut().enumerate() {
            let mut c = [0.0; N];
            for (ck, mk) in c.iter_mut().zip(&m.data.0) {
                if let Some(&x) = mk.get(j) {
                    *ck = x;
                }
            }
            self.column(&c, o);
        }
    }

    /// `o = Phi c` for one column.
    #[inline(always)]
    fn column<const N: usize>(&self, c: &[f64; N], o: &mut [f64; N]) {
        let (dt, dt2, dt3) = (self.dt_s, self.dt2, self.dt3);
        let d0 = 4 * AX;
        let d = [c[d0], c[d0 + 1], c[d0 + 2]];
        for (oj, &dj) in o.iter_mut().skip(d0).zip(&d) {
            *oj = 0.0 + dj;
        }
        for (a, drive) in self.drive.iter().enumerate() {
            let i = 4 * a;
            let x = [c[i], c[i + 1], c[i + 2], c[i + 3]];
            let mut theta = 0.0 + x[0] + dt * x[1] + dt2 * x[2] + dt3 * x[3];
            let mut omega = 0.0 + x[1] + dt * x[2] + dt2 * x[3];
            // A zero drive (no net force along it) adds a zero, which
            // leaves the sum as skipping it would: it never is -0.0,
            // having started from +0.0.
            for ((&f_theta, &f_omega), &dj) in drive[0].iter().zip(&drive[1]).zip(&d) {
                theta += f_theta * dj;
                omega += f_omega * dj;
            }
            o[i] = theta;
            o[i + 1] = omega;
            o[i + 2] = 0.0 + x[2] + dt * x[3];
            o[i + 3] = 0.0 + x[3];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{BoundPrior, CrBound, ExecutedStep};
    use super::*;
    use crate::truth::ThrusterSpec;
    use nalgebra::{DMatrix, DVector};

    const N: usize = 11;
    const D0: usize = 8;
    type Cov = super::Cov<N>;

    const DT_S: f64 = 0.1;
    const SIGMA_TILT_RAD: f64 = 0.5e-9;
    const NOISE_N: f64 = 0.3e-6;
    const INERTIA: [[f64; 3]; 3] = [[1020.0, 0.0, 0.0], [0.0, 1823.0, 0.0], [0.0, 0.0, 1018.0]];

    fn spec(r_m: [f64; 3], dir: [f64; 3]) -> ThrusterSpec {
        ThrusterSpec {
            r_m,
            dir,
            max_n: 2e-4,
        }
    }

    /// A force along Y and Z from thruster 0, along -Y from thruster 1 (the
    /// two alternate as a square wave), a small constant X force from
    /// thruster 2: yaw sees `d_x`, pitch and yaw see `d_y` and `d_z`
    /// through the constant part, thruster 0's noise is correlated between
    /// pitch and yaw.
    fn model() -> BoundModel {
        BoundModel {
            sigma_accel_m_s2: 4e-10,
            thrust_noise_n: NOISE_N,
            mass_kg: 600.0,
            thrusters: vec![
                spec([1.0, 0.0, 0.0], [0.0, 0.6, 0.8]),
                spec([1.0, 0.0, 0.0], [0.0, -1.0, 0.0]),
                spec([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
            ],
            bias_walk_m_s2_rt_s: 0.0,
            inertia_kg_m2: INERTIA,
            sigma_tilt_rad: SIGMA_TILT_RAD,
            attitude_disturbance_walk_rad_s3_rt_s: 0.0,
            beam2_azimuth_rad: None,
            prior: BoundPrior {
                sigma_l_m: 1e-3,
                sigma_alpha_m_s3: 1e-6,
                sigma_beta_m_s2: 1e-3,
            },
        }
    }

    /// Commands of step `j` (the step that ends at sample `j + 1`).
    fn thrust(j: usize, half_period: usize) -> [f64; 3] {
        if (j / half_period).is_multiple_of(2) {
            [2e-4, 0.0, 1e-5]
        } else {
            [0.0, 2e-4, 1e-5]
        }
    }

    /// `x` (in the recursion's units) to the tilt samples, and each step's
    /// held noise acceleration to them, written out in closed form:
    /// `theta(t_k) = theta_0 + omega_0 t_k + b t_k^2 / 2 + b_dot t_k^3 / 6 +
    /// sum_{j<k} (G_j d + w_j) (dt^2 / 2 + dt (t_k - t_{j+1}))`.
    fn batch_information(n: usize, half_period: usize) -> DMatrix<f64> {
        let mdl = model();
        let j = Matrix3::from(INERTIA)
            .try_inverse()
            .unwrap_or_else(Matrix3::zeros);
        let steps = n - 1;
        let mut m = DMatrix::<f64>::zeros(2 * n, N);
        let mut l = DMatrix::<f64>::zeros(2 * n, 2 * steps);
        let mut w = DMatrix::<f64>::zeros(2 * steps, 2 * steps);
        for s in 0..steps {
            let cmd = thrust(s, half_period);
            let f: Vector3<f64> = mdl
                .thrusters
                .iter()
                .zip(cmd)
                .map(|(t, c)| Vector3::from(t.dir) * c)
                .sum();
            let mut noise = nalgebra::Matrix2::<f64>::zeros();
            for (t, c) in mdl.thrusters.iter().zip(cmd) {
                if c > 0.0 {
                    let a = j * Vector3::from(t.r_m).cross(&Vector3::from(t.dir)) * 1e9;
                    let yz = nalgebra::Vector2::new(a.y, a.z);
                    noise += yz * yz.transpose() * NOISE_N * NOISE_N;
                }
            }
            for a in 0..2 {
                for b in 0..2 {
                    w[(2 * s + a, 2 * s + b)] = noise[(a, b)];
                }
            }
            // J^-1 (F x d), d in um, nrad/s^2.
            let gm = j * skew(&f) * 1e3;
            for k in (s + 1)..n {
                let c = DT_S * DT_S / 2.0 + DT_S * DT_S * (k - s - 1) as f64;
                for a in 0..2 {
                    for q in 0..3 {
                        m[(2 * k + a, D0 + q)] += gm[(1 + a, q)] * c;
                    }
                    l[(2 * k + a, 2 * s + a)] = c;
                }
            }
        }
        for k in 0..n {
            let t = DT_S * k as f64;
            for a in 0..2 {
                let row = 2 * k + a;
                m[(row, 4 * a)] = 1.0;
                m[(row, 4 * a + 1)] = t;
                m[(row, 4 * a + 2)] = t * t / 2.0;
                m[(row, 4 * a + 3)] = t * t * t / 6.0;
            }
        }
        let tilt_nrad = SIGMA_TILT_RAD * 1e9;
        let sigma = &l * &w * l.transpose()
            + DMatrix::<f64>::identity(2 * n, 2 * n) * (tilt_nrad * tilt_nrad);
        let sigma_inv = sigma
            .cholesky()
            .map(|c| c.inverse())
            .unwrap_or_else(|| DMatrix::zeros(2 * n, 2 * n));
        let sd = mdl.prior.sigma_l_m * UM_PER_M;
        let prior = DVector::from_fn(N, |i, _| {
            let s = if i < D0 { PRIOR_SIGMA[i % 4] } else { sd };
            1.0 / (s * s)
        });
        DMatrix::from_diagonal(&prior) + m.transpose() * sigma_inv * m
    }

    /// `a m`, skipping the zeros of `a`: the dense product the
    /// transition's structured one replaces.
    fn sparse_left(a: &Cov, m: &Cov) -> Cov {
        let mut out = Cov::zeros();
        for i in 0..N {
            for k in 0..N {
                let f = a[(i, k)];
                if f != 0.0 {
                    for j in 0..N {
                        out[(i, j)] += f * m[(k, j)];
                    }
                }
            }
        }
        out
    }

    /// The transition's `Phi` written out densely, as it was built before
    /// it was kept by its non-zeros.
    fn dense(t: &Transition<2>) -> Cov {
        let mut phi = Cov::identity();
        for a in 0..2 {
            let i = 4 * a;
            phi[(i, i + 1)] = t.dt_s;
            phi[(i, i + 2)] = t.dt2;
            phi[(i, i + 3)] = t.dt3;
            phi[(i + 1, i + 2)] = t.dt_s;
            phi[(i + 1, i + 3)] = t.dt2;
            phi[(i + 2, i + 3)] = t.dt_s;
            for j in 0..3 {
                phi[(i, D0 + j)] = t.drive[a][0][j];
                phi[(i + 1, D0 + j)] = t.drive[a][1][j];
            }
        }
        phi
    }

    /// `Phi P Phi^T` by the transition's non-zeros is the dense product's
    /// to the bit, with the net force on (every entry of `Phi` in use) and
    /// off (its `d` columns zero).
    #[test]
    fn the_structured_transition_is_the_dense_product_to_the_bit() {
        let mdl = model();
        let Ok(r) = PairResponse::new(&mdl, None) else {
            unreachable!("the test model is valid")
        };
        let p = Cov::from_fn(|i, j| {
            let x = (i * N + j) as f64;
            (x * 0.37).sin() * 10f64.powi((i + j) as i32 % 9) + if i == j { 1e9 } else { 0.0 }
        });
        let p = (p + p.transpose()) * 0.5;
        for cmd in [[2e-4, 0.0, 1e-5], [0.0; 3], [0.0, 2e-4, 0.0]] {
            let (phi, q) = r.transition(&mdl, 0.1, &cmd);
            let d = dense(&phi);
            let mut q_dense = Cov::zeros();
            q.add_to(&mut q_dense);
            let want = sparse_left(&d, &sparse_left(&d, &p).transpose()) + q_dense;
            let (mut phi_p, mut got) = (Cov::zeros(), Cov::zeros());
            phi.left(&p, &mut phi_p);
            phi.left_of_transpose(&phi_p, &mut got);
            q.add_to(&mut got);
            assert!(
                want.iter()
                    .zip(got.iter())
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{cmd:?}"
            );
        }
    }

    /// The recursion against the batch (generalised least squares)
    /// information of the same samples, whose correlated noise (each step's
    /// thrust noise moves every later tilt) is written out in full.
    #[test]
    fn the_recursion_equals_the_batch_information_with_correlated_noise() {
        let (n, half_period) = (160, 20);
        let mdl = model();
        let Ok(mut r) = PairResponse::new(&mdl, None) else {
            unreachable!("the test model is valid")
        };
        for k in 0..n {
            let cmd = if k == 0 {
                [0.0; 3]
            } else {
                thrust(k - 1, half_period)
            };
            assert_eq!(r.add(&mdl, DT_S * k as f64, &cmd), Ok(()));
        }
        let batch = batch_information(n, half_period)
            .try_inverse()
            .unwrap_or_else(|| DMatrix::zeros(N, N));
        let rec = r.cov_d();
        for i in 0..3 {
            let (a, b) = (rec[(i, i)], batch[(D0 + i, D0 + i)]);
            assert!((a / b - 1.0).abs() < 1e-6, "d[{i}]: {a} vs {b}");
        }
        // The square wave informs d_x (seen on yaw) beyond its 1000 um
        // prior even in these 16 s; d_y and d_z see only the constant X
        // force, which the disturbance absorbs.
        assert!(rec[(0, 0)].sqrt() < 0.7 * 1e3, "{rec}");
    }

    /// Fused with the accelerometer channel: with no net force the tilts
    /// learn nothing of `d` and the fused bound is the accelerometer's to
    /// rounding; with one they add information and the fused bound is
    /// below both channels'.
    #[test]
    fn the_fused_bound_counts_each_channel_once() {
        let steps = |force: bool| {
            let Ok(mut b) = CrBound::new(model()) else {
                unreachable!("the test model is valid")
            };
            for k in 1..=600_usize {
                let sign = if (k / 5).is_multiple_of(2) { 1.0 } else { -1.0 };
                let cmd = if force { thrust(k, 50) } else { [0.0; 3] };
                let s = ExecutedStep {
                    t_s: DT_S * k as f64,
                    omega_dot_rad_s2: [sign * 1e-6, 0.0, sign * 1e-6],
                    omega_start_rad_s: [0.0; 3],
                    omega_end_rad_s: [0.0; 3],
                    thrust_n: &cmd,
                };
                assert_eq!(b.add(&s), Ok(()));
            }
            b
        };
        let quiet = steps(false);
        let Ok(fused) = quiet.sigma_l_um() else {
            unreachable!("positive definite")
        };
        let accel = quiet.accel_sigma_l_um();
        for i in 0..3 {
            assert!(
                (fused[i] / accel[i] - 1.0).abs() < 1e-9,
                "{fused:?} {accel:?}"
            );
        }
        let pushed = steps(true);
        let Ok(fused) = pushed.sigma_l_um() else {
            unreachable!("positive definite")
        };
        let (accel, resp) = (pushed.accel_sigma_l_um(), pushed.response_sigma_d_um());
        for i in 0..3 {
            assert!(
                fused[i] < accel[i].min(resp[i]),
                "{fused:?} {accel:?} {resp:?}"
            );
        }
        // d_x: seen by both; the fused information is the sum of the two
        // marginal informations here, since no other component of either
        // channel is correlated with it at this level.
        let want = 1.0 / (1.0 / (accel[0] * accel[0]) + 1.0 / (resp[0] * resp[0])).sqrt();
        assert!(
            (fused[0] / want - 1.0).abs() < 0.05,
            "{} vs {want}",
            fused[0]
        );
    }

    /// The triangle's recursion (roll from the second beam's tilt, `-sin a
    /// theta_x + cos a theta_y` with its own noise) against the batch
    /// information of the same samples, written out as for the pair; and
    /// roll's share: with the force along Y and Z, `d_y` and `d_z` show on
    /// roll (`F_y d_z - F_z d_y`) and on neither pitch nor yaw, so the
    /// triangle learns them where the pair does not, and `d_x` no worse.
    #[test]
    fn the_triangle_recursion_equals_its_batch_information() {
        const N3: usize = 15;
        const D3: usize = 12;
        let (n, half_period) = (160, 20);
        let azimuth = -std::f64::consts::FRAC_PI_3;
        let (c, s) = (azimuth.cos(), azimuth.sin());
        let mdl = BoundModel {
            beam2_azimuth_rad: Some(azimuth),
            ..model()
        };
        let (Ok(mut tri), Ok(mut pair)) = (
            TriangleResponse::new(&mdl, Some(azimuth)),
            PairResponse::new(&mdl, None),
        ) else {
            unreachable!("the test model is valid")
        };
        for k in 0..n {
            let cmd = if k == 0 {
                [0.0; 3]
            } else {
                thrust(k - 1, half_period)
            };
            assert_eq!(tri.add(&mdl, DT_S * k as f64, &cmd), Ok(()));
            assert_eq!(pair.add(&mdl, DT_S * k as f64, &cmd), Ok(()));
        }
        let j = Matrix3::from(INERTIA)
            .try_inverse()
            .unwrap_or_else(Matrix3::zeros);
        let steps = n - 1;
        // Angles (pitch, yaw, roll) of every sample from the states and
        // from each step's noise acceleration.
        let mut ma = DMatrix::<f64>::zeros(3 * n, N3);
        let mut la = DMatrix::<f64>::zeros(3 * n, 3 * steps);
        let mut w = DMatrix::<f64>::zeros(3 * steps, 3 * steps);
        for st in 0..steps {
            let cmd = thrust(st, half_period);
            let mut f = Vector3::zeros();
            for (t, c) in mdl.thrusters.iter().zip(cmd) {
                f += Vector3::from(t.dir) * c;
                if c > 0.0 {
                    let a = j * Vector3::from(t.r_m).cross(&Vector3::from(t.dir)) * 1e9;
                    let g = Vector3::new(a.y, a.z, a.x);
                    let cov = g * g.transpose() * NOISE_N * NOISE_N;
                    for p in 0..3 {
                        for q in 0..3 {
                            w[(3 * st + p, 3 * st + q)] += cov[(p, q)];
                        }
                    }
                }
            }
            let gm = j * skew(&f) * 1e3;
            for k in (st + 1)..n {
                let lever = DT_S * DT_S / 2.0 + DT_S * DT_S * (k - st - 1) as f64;
                for (a, &row) in BODY_AXIS.iter().enumerate() {
                    for q in 0..3 {
                        ma[(3 * k + a, D3 + q)] += gm[(row, q)] * lever;
                    }
                    la[(3 * k + a, 3 * st + a)] = lever;
                }
            }
        }
        for k in 0..n {
            let t = DT_S * k as f64;
            for a in 0..3 {
                let row = 3 * k + a;
                ma[(row, 4 * a)] = 1.0;
                ma[(row, 4 * a + 1)] = t;
                ma[(row, 4 * a + 2)] = t * t / 2.0;
                ma[(row, 4 * a + 3)] = t * t * t / 6.0;
            }
        }
        // The three tilts of each sample from its three angles.
        let hm = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, c, 0.0, -s);
        let mut sense = DMatrix::<f64>::zeros(3 * n, 3 * n);
        for k in 0..n {
            for p in 0..3 {
                for q in 0..3 {
                    sense[(3 * k + p, 3 * k + q)] = hm[(p, q)];
                }
            }
        }
        let (m, l) = (&sense * ma, &sense * la);
        let tilt_nrad = SIGMA_TILT_RAD * 1e9;
        let sigma = &l * &w * l.transpose()
            + DMatrix::<f64>::identity(3 * n, 3 * n) * (tilt_nrad * tilt_nrad);
        let sigma_inv = sigma
            .cholesky()
            .map(|c| c.inverse())
            .unwrap_or_else(|| DMatrix::zeros(3 * n, 3 * n));
        let sd = mdl.prior.sigma_l_m * UM_PER_M;
        let prior = DVector::from_fn(N3, |i, _| {
            let s = if i < D3 { PRIOR_SIGMA[i % 4] } else { sd };
            1.0 / (s * s)
        });
        let batch = (DMatrix::from_diagonal(&prior) + m.transpose() * sigma_inv * m)
            .try_inverse()
            .unwrap_or_else(|| DMatrix::zeros(N3, N3));
        let (rec, two) = (tri.cov_d(), pair.cov_d());
        for i in 0..3 {
            let (a, b) = (rec[(i, i)], batch[(D3 + i, D3 + i)]);
            assert!((a / b - 1.0).abs() < 1e-6, "d[{i}]: {a} vs {b}");
        }
        assert!(rec[(0, 0)] <= two[(0, 0)] * (1.0 + 1e-9), "{rec} vs {two}");
        // The pair learns nothing of d_y and d_z from these forces (its
        // prior, to the constant X force's share); the triangle does, by
        // the amount the batch above confirms.
        let prior = sd * sd;
        for i in 1..3 {
            assert!((two[(i, i)] / prior - 1.0).abs() < 1e-6, "{two}");
            assert!(rec[(i, i)] < 0.99 * prior, "{rec} vs {two}");
        }
    }
}
