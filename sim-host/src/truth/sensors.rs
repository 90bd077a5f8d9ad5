//! Sensors (docs/design.md, "Sensors"): the gyro, tilt and star tracker are
//! instantaneous at t; the accelerometer and angular-acceleration outputs at
//! t are averages over the step that ended at t (before the first step they
//! are the instantaneous values with the thrusters off). Every sensor draws
//! its noise from a stream of its own.

use super::config::SensorNoise;
use super::pointing::BeamTilt;
use nalgebra::{UnitQuaternion, Vector3};
use protocol::units::NS_PER_S;
use rand::RngExt;
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;

/// One spacecraft's sensor sample: the wire's sensor frame, so the truth
/// and the link share one type. The truth fills `t_ns` from its clock, `seq`
/// with 0 and `valid` with every sensor; the link numbers the frames.
pub use protocol::SensorFrame as SensorSample;

/// The accelerometer's bias on one spacecraft, m/s^2: `b0 + rate t + walk`.
#[derive(Debug, Clone)]
pub(super) struct AccelBias {
    b0_m_s2: Vector3<f64>,
    rate_m_s3: Vector3<f64>,
    walk_m_s2: Vector3<f64>,
    rng_walk: Pcg64,
}

impl AccelBias {
    /// Draw the constant part and the drift rate from their own stream;
    /// the walk has a stream of its own so that its steps leave the others
    /// as they were.
    pub(super) fn draw(n: &SensorNoise, mut rng_draw: Pcg64, rng_walk: Pcg64) -> Self {
        let mut g = |sigma: f64| -> Vector3<f64> {
            Vector3::from_fn(|_, _| sigma * rng_draw.sample::<f64, _>(StandardNormal))
        };
        Self {
            b0_m_s2: g(n.accel_bias_m_s2),
            rate_m_s3: g(n.accel_bias_drift_m_s3),
            walk_m_s2: Vector3::zeros(),
            rng_walk,
        }
    }

    /// The bias at `t_s`; advances the walk by one step of `dt_s`.
    pub(super) fn sample(&mut self, t_s: f64, dt_s: f64, walk_m_s2_rt_s: f64) -> Vector3<f64> {
        let b = self.b0_m_s2 + self.rate_m_s3 * t_s + self.walk_m_s2;
        if walk_m_s2_rt_s > 0.0 {
            let step = walk_m_s2_rt_s * dt_s.sqrt();
            let rng = &mut self.rng_walk;
            self.walk_m_s2 += Vector3::from_fn(|_, _| step * rng.sample::<f64, _>(StandardNormal));
        }
        b
    }
}

/// One spacecraft's sensor noise streams and accelerometer bias.
#[derive(Debug, Clone)]
pub(super) struct Sensors {
    rng_gyro: Pcg64,
    rng_ang_accel: Pcg64,
    rng_accel: Pcg64,
    rng_glitch: Pcg64,
    /// Accelerometer bias: constant part, drift rate and the walk so far.
    accel_bias: AccelBias,
    rng_tilt: Pcg64,
    /// The second telescope's tilt sensor (drawn only on a spacecraft
    /// that has one, so a pair's streams are as they were).
    rng_tilt2: Pcg64,
    rng_star: Pcg64,
}

/// What the sensors of one spacecraft see at a sample time.
#[derive(Debug, Clone, Copy)]
pub(super) struct SensorInput {
    /// Sample time, s.
    pub t_s: f64,
    /// Control step, s (for the bias walk).
    pub dt_s: f64,
    /// True body rate, rad/s.
    pub omega_rad_s: Vector3<f64>,
    /// True angular acceleration averaged over the last step, rad/s^2.
    pub avg_omega_dot: Vector3<f64>,
    /// True accelerometer reading averaged over the last step, m/s^2.
    pub avg_accel: Vector3<f64>,
    /// True attitude, body to inertial.
    pub q_bn: UnitQuaternion<f64>,
    /// True beam tilt.
    pub tilt: BeamTilt,
    /// True tilt of the second telescope's beam, if it has one.
    pub tilt2: Option<BeamTilt>,
}

impl Sensors {
    /// The streams of one spacecraft, `rng(what)` giving the stream named
    /// `what` (the bias draws its constant part and drift at once).
    pub(super) fn new(noise: &SensorNoise, rng: impl Fn(&str) -> Pcg64) -> Self {
        Self {
            rng_gyro: rng("gyro"),
            rng_ang_accel: rng("angaccel"),
            rng_accel: rng("accel"),
            rng_glitch: rng("accel_glitch"),
            accel_bias: AccelBias::draw(noise, rng("accel_bias"), rng("accel_bias_walk")),
            rng_tilt: rng("tilt"),
            rng_tilt2: rng("tilt2"),
            rng_star: rng("star"),
        }
    }

    /// One sample (draws noise; advances the bias walk).
    pub(super) fn sample(&mut self, n: &SensorNoise, x: &SensorInput) -> SensorSample {
        let g = |rng: &mut Pcg64, sigma: f64| -> Vector3<f64> {
            Vector3::from_fn(|_, _| sigma * rng.sample::<f64, _>(StandardNormal))
        };
        let gyro = x.omega_rad_s + g(&mut self.rng_gyro, n.gyro_rad_s);
        let wd = x.avg_omega_dot + g(&mut self.rng_ang_accel, n.ang_accel_rad_s2);
        let mut acc = x.avg_accel + g(&mut self.rng_accel, n.accel_m_s2);
        // Its own stream, drawn only when glitches are on, so turning
        // them on leaves every other noise sample as it was.
        if n.accel_glitch_rate > 0.0 && self.rng_glitch.random::<f64>() < n.accel_glitch_rate {
            acc += g(&mut self.rng_glitch, n.accel_glitch_m_s2);
        }
        acc += self
            .accel_bias
            .sample(x.t_s, x.dt_s, n.accel_bias_walk_m_s2_rt_s);
        let tn = g(&mut self.rng_tilt, n.tilt_rad);
        let (tilt2_rad, valid) = match x.tilt2 {
            Some(t2) => {
                let tn2 = g(&mut self.rng_tilt2, n.tilt_rad);
                (
                    [t2.about_y_rad + tn2.x, t2.about_z_rad + tn2.y],
                    protocol::valid::ALL | protocol::valid::TILT2,
                )
            }
            None => ([0.0; 2], protocol::valid::ALL),
        };
        let dth = g(&mut self.rng_star, n.star_rad);
        let q_star = x.q_bn * UnitQuaternion::from_scaled_axis(dth);
        let q = q_star.quaternion();
        let mut star_q_bn = [q.i, q.j, q.k, q.w];
        // Keep the sign convention q4 >= 0 at the boundary.
        if star_q_bn[3] < 0.0 {
            star_q_bn = star_q_bn.map(|x| -x);
        }
        SensorSample {
            seq: 0,
            t_ns: (x.t_s * NS_PER_S).round() as u64,
            gyro_rad_s: gyro.into(),
            ang_accel_rad_s2: wd.into(),
            accel_m_s2: acc.into(),
            tilt_rad: [x.tilt.about_y_rad + tn.x, x.tilt.about_z_rad + tn.y],
            tilt2_rad,
            star_q_bn,
            valid,
            flown: [protocol::Flown::Command; protocol::FLOWN_HISTORY],
        }
    }
}
