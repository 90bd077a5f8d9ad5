//! Paper table 1: open-loop response to the three excitation waveforms.
//!
//! `u` (uN, the paper's units taken at their word) drives a pitch couple with
//! stepwise activation: for u > 0 the +tau_y pair of the default layout (Z
//! thrusters of clusters 0 and 2, k = 2 and 8) fires at u, for u < 0 the
//! -tau_y pair (k = 5 and 11) at |u|, so tau_y = 2 u (1 m arm). No
//! controller, no noise, no disturbances, rest at t = 0.

use super::attitude::{self, AttitudeState, RigidBody};
use super::thrusters::{self, ThrusterSpec};
use nalgebra::{UnitQuaternion, Vector3};
use protocol::units::N_PER_UN;

/// The paper's three waveforms (period `T`, amplitude 100 uN).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wave {
    /// `100 cos(2 pi t / T)`.
    Cosine,
    /// `100 sin(2 pi t / T)`.
    Sine,
    /// `+100` on `[-T/2, 0)`, `-100` on `[0, T/2)`, periodic.
    Square,
}

/// Where in each control step the waveform is sampled for the hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sampling {
    /// At the step start t_k (a plain zero-order hold: half a step late).
    StepStart,
    /// At the step midpoint t_k + dt/2 (no phase lag at the fundamental).
    StepMidpoint,
}

/// The waveform value at `t_s`, uN.
pub fn wave_un(wave: Wave, amplitude_un: f64, period_s: f64, t_s: f64) -> f64 {
    let ph = 2.0 * std::f64::consts::PI * t_s / period_s;
    match wave {
        Wave::Cosine => amplitude_un * ph.cos(),
        Wave::Sine => amplitude_un * ph.sin(),
        Wave::Square => {
            if (t_s / period_s).rem_euclid(1.0) < 0.5 {
                -amplitude_un
            } else {
                amplitude_un
            }
        }
    }
}

/// Thruster commands (N) of the default layout for a pitch command `u_un`.
pub fn pitch_commands_n(u_un: f64) -> [f64; 12] {
    let mut c = [0.0; 12];
    let f = u_un.abs() * N_PER_UN;
    let (a, b) = if u_un >= 0.0 { (2, 8) } else { (5, 11) };
    c[a] = f;
    c[b] = f;
    c
}

/// Maximum rotation angle (rad) from the initial attitude over `duration_s`,
/// checked at every step end, for `wave` driven through `layout`.
#[allow(clippy::too_many_arguments)]
pub fn max_rotation_rad(
    body: &RigidBody,
    layout: &[ThrusterSpec],
    com_offset_m: &Vector3<f64>,
    wave: Wave,
    sampling: Sampling,
    period_s: f64,
    dt_s: f64,
    duration_s: f64,
) -> f64 {
    let q0 = UnitQuaternion::identity();
    let mut st = AttitudeState {
        q_bn: q0,
        omega_rad_s: Vector3::zeros(),
    };
    let mut rng = crate::rng::stream(0, "table1.unused");
    let steps = (duration_s / dt_s).round() as usize;
    let mut max = 0.0_f64;
    for k in 0..steps {
        let t = k as f64 * dt_s;
        let ts = match sampling {
            Sampling::StepStart => t,
            Sampling::StepMidpoint => t + 0.5 * dt_s,
        };
        let cmd = pitch_commands_n(wave_un(wave, 100.0, period_s, ts));
        let out = thrusters::apply(layout, &cmd, com_offset_m, 0.0, &mut rng);
        st = attitude::rk4_step(body, &st, t, dt_s, |_, _, _| out.torque_nm);
        max = max.max(attitude::rotation_angle_rad(&q0, &st.q_bn));
    }
    max
}
