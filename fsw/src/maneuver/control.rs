//! Attitude loop kept closed during calibration.
//!
//! Per axis (small angles, the axes decouple: the gyroscopic term is fed
//! forward from the model) a three-state observer `[theta, omega, b]` (angle
//! error from the line-of-sight frame, its rate, and a constant disturbance
//! acceleration such as the gravity-gradient torque over J) is propagated with
//! the known applied torque and corrected by the angle sensor: the beam tilt
//! sensors for pitch (Y) and yaw (Z), the star tracker for roll (X), or with
//! a second telescope the two beams' tilts ([`roll_from_tilts_rad`]). The
//! observer gain is the steady-state Kalman gain for the thrust-noise torque
//! and the sensor noise. The law is
//! `alpha = s alpha_exc - kp (theta - theta_ref) - kd (omega - omega_ref) - b`
//! with `kp = wn^2`, `kd = 2 zeta wn`: the excitation is fed forward and its
//! free-body motion is the reference, so the loop tracks the excitation
//! instead of fighting it; `-b` is the integral action that cancels the
//! constant gravity-gradient torque (about 4e-7 N m about Z). With the
//! default bias random walk (1e-12 rad/s^2 per sample) the bias pole of the
//! observer sits at 0.997 per step: a 33 s time constant (1e-13 gave 330 s).
//! A step of the disturbance that a change of the commanded thrusts makes
//! through thrusters known only roughly is taken faster: the observers
//! carry a covariance from it (`knowledge.rs`).
//!
//! # Why the rate comes from an observer, not the gyro
//! A derivative gain `kd J = 2 * 0.7 * 0.4 * 1823 = 1.0e3 N m s` times the
//! gyro noise of 1e-8 rad/s gives 1e-5 N m of torque noise per sample, thirty
//! times the thrust-noise torque (about 3e-7 N m): the gyro would be the
//! loudest noise source in a nrad loop. The gyro measures an axis' rate
//! only while its angle sensor is out (`observers.rs`).
//!
//! # Bandwidth
//! Thrust noise: 0.3 uN per firing thruster at about 1 m arm, a few firing:
//! `sigma_tau ~ 6e-7 N m` per 0.1 s sample, `sigma_alpha = sigma_tau / J ~
//! 3.3e-10 rad/s^2` on pitch, intensity `q = sigma_alpha^2 dt ~ 1.1e-20
//! rad^2/s^3`. Left open this random-walks the angle by `sigma_alpha dt^2
//! N^1.5 / sqrt(3)` = 30 nrad in 60 s. A second-order loop holds the error to
//! `sqrt(q / (4 zeta wn^3))` from the torque noise and about `sigma_m
//! sqrt(2 B dt)` from a 0.5 nrad tilt-sensor noise with noise bandwidth
//! `B = wn (1 + 4 zeta^2) / (8 zeta)` (Hz, rad/s over 2 pi is absorbed in the
//! estimate). At `wn = 0.4 rad/s`, `zeta = 0.7`: 0.25 nrad + 0.1 nrad, so the
//! jitter is about 0.3 nrad rms; at 0.1 rad/s the torque term alone is 2 nrad.
//! 0.4 rad/s is far below the excitation frequencies (2 pi / 1.27..1.70 s =
//! 3.7..4.9 rad/s), whose motion is fed forward anyway. Roll sees the 5 urad
//! star tracker and has no pointing limit: it gets a low bandwidth (0.05
//! rad/s) so its sensor noise does not become torque noise. With a second
//! telescope roll tilts that beam and is measured by the tilts (0.65 nrad at
//! 60 deg), so it closes at the control bandwidth like pitch and yaw.

use nalgebra::{Quaternion, RealField, Vector3};

use crate::math::lit;

/// Steady-state Kalman gain `[k_theta, k_omega, k_bias]` of the three-state
/// per-axis model (`F` constant-acceleration with a constant bias, white
/// acceleration noise `sigma_alpha` per sample, bias random walk
/// `sigma_bias` per sample, angle noise `sigma_meas`), in f64 (done once at
/// configuration): `K = P H^T / (H P H^T + r)` from the predicted
/// covariance `P` of [`dare_predicted_covariance`]. `None` if that finds no
/// stabilising solution.
///
/// No closed form: the acceleration noise enters through `[dt^2/2, dt, 0]`
/// and the bias walk through the third state, a process noise of rank two,
/// where the closed forms of the alpha-beta-gamma filters hold for one
/// noise (the Wiener-process acceleration); so the Riccati equation is
/// solved by doubling, as for any size.
pub fn steady_kalman_gain(
    dt_s: f64,
    sigma_alpha: f64,
    sigma_bias: f64,
    sigma_meas: f64,
) -> Option<[f64; 3]> {
    steady_covariances(dt_s, sigma_alpha, sigma_bias, sigma_meas).map(|(_, _, k)| k)
}

/// The steady state of [`steady_kalman_gain`]'s filter: the predicted
/// covariance `P`, the innovation variance `s = H P H^T + r` and the gain
/// (the guard's tube, `tube.rs`, takes the first two as the estimate's
/// error and what a lost command frame misses).
pub fn steady_covariances(
    dt_s: f64,
    sigma_alpha: f64,
    sigma_bias: f64,
    sigma_meas: f64,
) -> Option<(nalgebra::Matrix3<f64>, f64, [f64; 3])> {
    use nalgebra::{Matrix3, RowVector3};
    let f = Matrix3::new(1.0, dt_s, 0.5 * dt_s * dt_s, 0.0, 1.0, dt_s, 0.0, 0.0, 1.0);
    let g = Vector3::new(0.5 * dt_s * dt_s, dt_s, 0.0);
    let q = g * g.transpose() * (sigma_alpha * sigma_alpha)
        + Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, sigma_bias * sigma_bias));
    let h = RowVector3::new(1.0, 0.0, 0.0);
    let r = sigma_meas * sigma_meas;
    let p = dare_predicted_covariance(&f, &q, &h, r)?;
    let s = (h * p * h.transpose()).x + r;
    let k = p * h.transpose() / s;
    (s.is_finite() && s > 0.0 && k.iter().all(|v| v.is_finite())).then_some((p, s, [k.x, k.y, k.z]))
}

/// Doublings [`dare_predicted_covariance`] may take: `k` of them stand for
/// `2^k` steps of the Riccati recursion, so 64 are far beyond any observer
/// that settles at all (the slowest here, a bias pole at 0.9999 a step,
/// converges in about 20).
const MAX_DOUBLINGS: usize = 64;

/// The predicted (a priori) steady-state covariance of a filter with one
/// measurement, the stabilising solution of the discrete algebraic
/// Riccati equation
/// `P = F P F^T - F P H^T (H P H^T + r)^-1 H P F^T + Q`,
/// by the structure-preserving doubling algorithm (Chu, Fan, Lin and Wang
/// 2004) on its dual control form `X = A^T X (I + G X)^-1 A + Q` with
/// `A = F^T`, `G = H^T H / r`:
/// `W = I + G_k H_k`, `A_k+1 = A_k W^-1 A_k`,
/// `G_k+1 = G_k + A_k W^-1 G_k A_k^T`, `H_k+1 = H_k + A_k^T H_k W^-1 A_k`,
/// from `A_0 = A`, `G_0 = G`, `H_0 = Q`; `H_k` is the `2^k`-th iterate of
/// the Riccati recursion from `P = 0`, so it converges quadratically where
/// the fixed-point recursion converges at the square of the slowest
/// closed-loop pole a step (a bias pole at 0.997 took tens of thousands of
/// iterations to 1e-12). Stops when a doubling moves no element of `H` by
/// more than 1e-15 of its largest; `None` if it does not within
/// [`MAX_DOUBLINGS`], or meets a singular `W` or a non-finite value.
pub fn dare_predicted_covariance<const N: usize>(
    f: &nalgebra::SMatrix<f64, N, N>,
    q: &nalgebra::SMatrix<f64, N, N>,
    h: &nalgebra::SMatrix<f64, 1, N>,
    r: f64,
) -> Option<nalgebra::SMatrix<f64, N, N>>
where
    nalgebra::Const<N>: nalgebra::DimMin<nalgebra::Const<N>, Output = nalgebra::Const<N>>,
{
    use nalgebra::SMatrix;
    if !(r.is_finite() && r > 0.0) {
        return None;
    }
    let mut a = f.transpose();
    let mut g = h.transpose() * h / r;
    let mut x = *q;
    for _ in 0..MAX_DOUBLINGS {
        // The inverse (closed form up to 4 x 4), not an LU solve: nalgebra's
        // LU keeps a panic path in the firmware (`.ci/no-panic`).
        let w_inv = (SMatrix::<f64, N, N>::identity() + g * x).try_inverse()?;
        let w_inv_a = w_inv * a;
        let w_inv_g = w_inv * g;
        let x_next = x + a.transpose() * x * w_inv_a;
        let g_next = g + a * w_inv_g * a.transpose();
        a *= w_inv_a;
        let x_next = (x_next + x_next.transpose()) * 0.5;
        g = (g_next + g_next.transpose()) * 0.5;
        if !x_next.iter().chain(g.iter()).all(|v| v.is_finite()) {
            return None;
        }
        let step = (x_next - x).amax();
        x = x_next;
        if step <= 1e-15 * x.amax() {
            return Some(x);
        }
    }
    None
}

/// One axis of the attitude loop.
#[derive(Debug, Clone, Copy)]
pub struct AxisLoop<T: RealField + Copy> {
    /// Estimated angle from the LOS frame, rad.
    pub theta: T,
    /// Estimated rate relative to the LOS frame, rad/s.
    pub omega: T,
    /// Estimated constant disturbance acceleration, rad/s^2.
    pub bias: T,
    /// Reference angle (free-body motion of the applied excitation), rad.
    pub theta_ref: T,
    /// Reference rate, rad/s.
    pub omega_ref: T,
    gain: [T; 3],
    /// Proportional gain `wn^2`, 1/s^2.
    pub kp: T,
    /// Derivative gain `2 zeta wn`, 1/s.
    pub kd: T,
    dt: T,
    initialised: bool,
}

impl<T: RealField + Copy> AxisLoop<T> {
    /// New loop with observer gain `gain` and controller `wn`, `zeta`.
    pub fn new(gain: [f64; 3], wn_rad_s: f64, zeta: f64, dt_s: f64) -> Self {
        let z = T::zero();
        Self {
            theta: z,
            omega: z,
            bias: z,
            theta_ref: z,
            omega_ref: z,
            gain: gain.map(lit),
            kp: lit(wn_rad_s * wn_rad_s),
            kd: lit(2.0 * zeta * wn_rad_s),
            dt: lit(dt_s),
            initialised: false,
        }
    }

    /// Measurement update with the angle `meas_rad` (the first one sets the
    /// angle directly); returns the innovation, rad (0 for the first).
    pub fn update(&mut self, meas_rad: T) -> T {
        if !self.initialised {
            self.theta = meas_rad;
            self.initialised = true;
            return T::zero();
        }
        let innov = meas_rad - self.theta;
        let [k0, k1, k2] = self.gain;
        self.theta += k0 * innov;
        self.omega += k1 * innov;
        self.bias += k2 * innov;
        innov
    }

    /// The steady observer gain `[k_theta, k_omega, k_bias]`.
    pub fn gain(&self) -> [T; 3] {
        self.gain
    }

    /// Whether a first angle has set the estimate.
    pub fn initialised(&self) -> bool {
        self.initialised
    }

    /// Correct angle, rate and bias by the gain `k` times `innov` (a
    /// measurement update with a gain other than the steady one: the
    /// covariance an axis carries through a sensor dropout).
    pub fn correct(&mut self, innov: T, k: [T; 3]) {
        let [k0, k1, k2] = k;
        self.theta += k0 * innov;
        self.omega += k1 * innov;
        self.bias += k2 * innov;
    }

    /// Commanded angular acceleration for the fed-forward excitation
    /// acceleration `alpha_exc` (already scaled), rad/s^2.
    pub fn command(&self, alpha_exc: T) -> T {
        alpha_exc
            - self.kp * (self.theta - self.theta_ref)
            - self.kd * (self.omega - self.omega_ref)
            - self.bias
    }

    /// [`AxisLoop::command`] with the gains `kp` (1/s^2) and `kd` (1/s) in
    /// place of the loop's own (the faster recovery after a thruster
    /// fault).
    pub fn command_with(&self, alpha_exc: T, kp: T, kd: T) -> T {
        alpha_exc
            - kp * (self.theta - self.theta_ref)
            - kd * (self.omega - self.omega_ref)
            - self.bias
    }

    /// Zero-order-hold propagation over one step with the acceleration the
    /// thrusters actually produce (`alpha_applied`, without the bias) and the
    /// excitation acceleration that drives the reference.
    pub fn propagate(&mut self, alpha_applied: T, alpha_exc: T) {
        let half_dt2 = self.dt * self.dt * lit::<T>(0.5);
        let a = alpha_applied + self.bias;
        self.theta += self.omega * self.dt + a * half_dt2;
        self.omega += a * self.dt;
        self.theta_ref += self.omega_ref * self.dt + alpha_exc * half_dt2;
        self.omega_ref += alpha_exc * self.dt;
    }

    /// Acceleration of the capture reference at `ws` rad/s (see
    /// [`crate::maneuver::mpc::capture_accel`]), rad/s^2.
    pub fn capture_accel(&self, ws: T) -> T {
        crate::maneuver::mpc::capture_accel(self.theta_ref, self.omega_ref, ws)
    }
}

/// Roll error about body X from the star tracker (`q_bn`, body to inertial)
/// and the constellation-plane normal `n` (inertial): with body +Z meant to
/// lie along `n`, a roll `phi` puts `n` at `(., sin phi, cos phi)` in body
/// axes, so `phi = atan2(n_b.y, n_b.z)`. `None` for a zero quaternion.
pub fn roll_error_rad<T: RealField + Copy>(
    q_bn: &Quaternion<T>,
    n_inertial: &Vector3<T>,
) -> Option<T> {
    let uq = nalgebra::UnitQuaternion::try_new(*q_bn, T::default_epsilon())?;
    let n_b = uq.inverse_transform_vector(n_inertial);
    Some(n_b.y.atan2(n_b.z))
}

/// Roll about body X from the two telescopes' tilts about their own y
/// axes: the first reads `theta_y`, the second (line of sight at `a` from
/// +X about +Z) `-sin a theta_x + cos a theta_y`, so `theta_x = (cos a
/// tilt_y - tilt2_y) / sin a`, positive for a positive rotation about +X
/// like [`roll_error_rad`]. Its noise is `sigma_tilt sqrt(1 + cos^2 a) /
/// |sin a|`, rad; computed in f64 at the boundary, before the difference of
/// two nrad tilts meets an f32.
pub fn roll_from_tilts_rad(tilt_y_rad: f64, tilt2_y_rad: f64, cos_a: f64, sin_a: f64) -> f64 {
    (cos_a * tilt_y_rad - tilt2_y_rad) / sin_a
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Riccati recursion the gain was designed by until the doubling,
    /// from the same wide prior: stopped as it was when a step moved the
    /// gain by less than 1e-12 of itself (`to_fixed_point` false; up to
    /// 200,000 steps), or run on until a step no longer changes the
    /// covariance (up to 4,000,000).
    fn gain_by_iteration(
        dt_s: f64,
        sa: f64,
        sb: f64,
        sm: f64,
        to_fixed_point: bool,
    ) -> Option<[f64; 3]> {
        use nalgebra::{Matrix3, RowVector3};
        let f = Matrix3::new(1.0, dt_s, 0.5 * dt_s * dt_s, 0.0, 1.0, dt_s, 0.0, 0.0, 1.0);
        let g = Vector3::new(0.5 * dt_s * dt_s, dt_s, 0.0);
        let q = g * g.transpose() * (sa * sa)
            + Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, sb * sb));
        let h = RowVector3::new(1.0, 0.0, 0.0);
        let r = sm * sm;
        let mut p = Matrix3::from_diagonal(&Vector3::new(r * 1e4, r * 1e2, r));
        let mut k_prev = Vector3::zeros();
        let steps = if to_fixed_point { 4_000_000 } else { 200_000 };
        for it in 0..steps {
            let pp = f * p * f.transpose() + q;
            let s = (h * pp * h.transpose()).x + r;
            let k = pp * h.transpose() / s;
            let p_prev = p;
            p = (Matrix3::identity() - k * h) * pp;
            p = (p + p.transpose()) * 0.5;
            if to_fixed_point && p == p_prev {
                return Some([k.x, k.y, k.z]);
            }
            let converged = !to_fixed_point
                && (k - k_prev)
                    .iter()
                    .zip(k.iter())
                    .all(|(d, kv)| d.abs() <= 1e-12 * kv.abs().max(1e-300));
            if it > 100 && converged {
                return Some([k.x, k.y, k.z]);
            }
            k_prev = k;
        }
        None
    }

    /// The doubling's gain is the fixed point of the Riccati recursion, on
    /// the noises the flight software designs for (pitch and yaw on the
    /// tilts, roll on the star tracker or on two tilts; the paper's thrust
    /// noise and three times it; bias walks from 1e-13 to 1e-11), to 1e-12.
    /// The recursion as it was stopped (a step moving the gain by less than
    /// 1e-12 of itself) was up to 5e-8 short of it on the star tracker's
    /// slow bias pole, and closer on the tilts': the doubling's gain is the
    /// more accurate, and moves the flight's last bits.
    #[test]
    fn the_doubling_gives_the_gain_the_riccati_iteration_converges_to() {
        let mut worst_as_stopped = 0.0_f64;
        for sa in [2.3e-10, 4.2e-10, 7e-10] {
            for sb in [1e-13, 1e-12, 1e-11] {
                for sm in [0.5e-9, 0.65e-9, 5e-6] {
                    let fixed = gain_by_iteration(0.1, sa, sb, sm, true);
                    let stopped = gain_by_iteration(0.1, sa, sb, sm, false);
                    let new = steady_kalman_gain(0.1, sa, sb, sm);
                    assert!(
                        fixed.is_some() && stopped.is_some() && new.is_some(),
                        "{sa} {sb} {sm}: {fixed:?} {stopped:?} {new:?}"
                    );
                    let (Some(fixed), Some(stopped), Some(new)) = (fixed, stopped, new) else {
                        continue;
                    };
                    for ((f, s), n) in fixed.iter().zip(stopped.iter()).zip(new.iter()) {
                        assert!(
                            (f - n).abs() <= 1e-12 * f.abs(),
                            "{sa} {sb} {sm}: {fixed:?} {new:?}"
                        );
                        worst_as_stopped = worst_as_stopped.max((s - n).abs() / f.abs());
                    }
                }
            }
        }
        assert!(worst_as_stopped < 1e-6, "{worst_as_stopped}");
    }

    /// Scalar: `x = a^2 x r / (x + r) + q`, whose positive root is
    /// `(b + sqrt(b^2 + 4 q r)) / 2` with `b = q - (1 - a^2) r`: a random
    /// walk (a = 1), a stable and an unstable state.
    #[test]
    fn the_doubling_solves_the_scalar_riccati_equation_in_closed_form() {
        for (a, q, r) in [
            (1.0, 1e-4, 1.0),
            (0.9, 2.0, 0.5),
            (1.2, 1e-20, 2.5e-19),
            (1.0, 1e-24, 2.5e-19),
        ] {
            let p = dare_predicted_covariance(
                &nalgebra::SMatrix::<f64, 1, 1>::new(a),
                &nalgebra::SMatrix::<f64, 1, 1>::new(q),
                &nalgebra::SMatrix::<f64, 1, 1>::new(1.0),
                r,
            );
            let b = q - (1.0 - a * a) * r;
            let want = 0.5 * (b + (b * b + 4.0 * q * r).sqrt());
            let got = p.map_or(f64::NAN, |p| p.x);
            assert!(
                (got - want).abs() <= 1e-13 * want,
                "a {a} q {q} r {r}: {got} vs {want}"
            );
        }
    }

    /// Two states, position and velocity with white acceleration noise
    /// (`Q = g g^T sigma_w^2`, `g = [T^2/2, T]`) and position noise
    /// `sigma_v`: the steady-state alpha-beta filter's gains in closed form
    /// from the tracking index `l = sigma_w T^2 / sigma_v` (Kalata; Bar-Shalom,
    /// Li and Kirubarajan, *Estimation with Applications to Tracking and
    /// Navigation*, sec. 6.5): `alpha = -(l^2 + 8 l - (l + 4) sqrt(l^2 +
    /// 8 l)) / 8`, `beta = (l^2 + 4 l - l sqrt(l^2 + 8 l)) / 4`, and
    /// `K = [alpha, beta / T]`.
    #[test]
    fn the_doubling_gives_the_alpha_beta_filter_of_the_closed_form() {
        use nalgebra::{Matrix2, RowVector2, Vector2};
        for (t, sw, sv) in [
            (0.1, 3.3e-10, 0.5e-9),
            (1.0, 1.0, 1.0),
            (0.5, 0.01, 3.0),
            (0.1, 1e-6, 5e-6),
        ] {
            let f = Matrix2::new(1.0, t, 0.0, 1.0);
            let g = Vector2::new(0.5 * t * t, t);
            let q = g * g.transpose() * (sw * sw);
            let h = RowVector2::new(1.0, 0.0);
            let p = dare_predicted_covariance(&f, &q, &h, sv * sv);
            assert!(p.is_some(), "{t} {sw} {sv}");
            let Some(p) = p else { continue };
            let k = p * h.transpose() / ((h * p * h.transpose()).x + sv * sv);
            let l = sw * t * t / sv;
            let root = (l * l + 8.0 * l).sqrt();
            let alpha = -(l * l + 8.0 * l - (l + 4.0) * root) / 8.0;
            let beta = (l * l + 4.0 * l - l * root) / 4.0;
            assert!(
                (k.x - alpha).abs() <= 1e-9 * alpha,
                "{t} {sw} {sv}: alpha {} vs {alpha}",
                k.x
            );
            assert!(
                (k.y - beta / t).abs() <= 1e-9 * beta / t,
                "{t} {sw} {sv}: beta/T {} vs {}",
                k.y,
                beta / t
            );
        }
    }

    /// No stabilising solution to find: a state no measurement sees
    /// that the noise drives and that grows (`F = diag(1, 1.1)`, `H = [1
    /// 0]`) is refused, not answered with a number.
    #[test]
    fn an_undetectable_growing_state_has_no_gain() {
        use nalgebra::{Matrix2, RowVector2};
        let p = dare_predicted_covariance(
            &Matrix2::new(1.0, 0.0, 0.0, 1.1),
            &Matrix2::identity(),
            &RowVector2::new(1.0, 0.0),
            1.0,
        );
        assert!(p.is_none(), "{p:?}");
        assert!(steady_kalman_gain(0.1, 3.3e-10, 1e-12, 0.0).is_none());
        assert!(steady_kalman_gain(0.1, 3.3e-10, 1e-12, f64::NAN).is_none());
    }

    #[test]
    fn kalman_gain_converges_and_is_stable() {
        let k = steady_kalman_gain(0.1, 3.3e-10, 1e-12, 0.5e-9);
        assert!(k.is_some());
        let k = k.unwrap_or([0.0; 3]);
        assert!(k.iter().all(|v| *v > 0.0 && v.is_finite()));
        // Error dynamics (I - K H) F must be stable: spectral radius < 1.
        let f = nalgebra::Matrix3::new(1.0, 0.1, 0.005, 0.0, 1.0, 0.1, 0.0, 0.0, 1.0);
        let kh = nalgebra::Matrix3::new(k[0], 0.0, 0.0, k[1], 0.0, 0.0, k[2], 0.0, 0.0);
        let a = (nalgebra::Matrix3::identity() - kh) * f;
        let radius = a
            .complex_eigenvalues()
            .iter()
            .fold(0.0_f64, |m, c| m.max((c.re * c.re + c.im * c.im).sqrt()));
        assert!(radius < 0.999, "{radius}");
    }

    /// The roll the tilts measure agrees in sign and size with the star
    /// tracker's [`roll_error_rad`] for the same body rotation, the tilts
    /// taken from the rotated lines of sight themselves (not the small-angle
    /// formula the measurement inverts).
    #[test]
    fn roll_from_tilts_matches_the_star_tracker_roll() {
        use nalgebra::UnitQuaternion;
        for a_deg in [60.0_f64, -60.0, 120.0, 30.0, -150.0] {
            let a = a_deg.to_radians();
            let (c, s) = (a.cos(), a.sin());
            let x2 = Vector3::new(c, s, 0.0);
            let (z2, y2) = (Vector3::z(), Vector3::new(-s, c, 0.0));
            for rot in [
                Vector3::new(3e-9, 0.0, 0.0),
                Vector3::new(-2e-9, 1e-9, 0.5e-9),
                Vector3::new(7e-9, -4e-9, 2e-9),
            ] {
                let q = UnitQuaternion::from_scaled_axis(rot);
                // A rotation about y tips the line of sight towards -z, one
                // about z towards +y (tilt = [about y, about z]).
                let b1 = q.transform_vector(&Vector3::x());
                let b2 = q.transform_vector(&x2);
                let tilt_y = -b1.z;
                let tilt2_y = -b2.dot(&z2);
                assert!((b2.dot(&y2) - rot.z).abs() < 1e-15);
                let roll = roll_from_tilts_rad(tilt_y, tilt2_y, c, s);
                let star = roll_error_rad(q.quaternion(), &Vector3::z()).unwrap_or(f64::NAN);
                assert!(
                    (roll - star).abs() < 1e-6 * rot.x.abs() + 1e-16,
                    "a {a_deg}: {roll} vs star {star}"
                );
                assert!((roll - rot.x).abs() < 1e-6 * rot.x.abs() + 1e-16);
            }
        }
    }

    #[test]
    fn roll_error_sign() {
        // Body rotated by +1e-3 rad about X relative to the plane frame.
        let uq = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 1e-3_f64);
        let r = roll_error_rad(uq.quaternion(), &Vector3::z());
        assert!(r.is_some_and(|v| (v - 1e-3).abs() < 1e-12));
    }
}
