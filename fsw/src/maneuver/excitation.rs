//! Excitation generator (paper section 2.2.3): sine, cosine and square waves
//! per axis, stepwise activation (each axis or force channel switched on at
//! its own start time), and the reference motion each waveform produces on a
//! free rigid body, so that the attitude loop tracks it instead of fighting
//! it.

use core::f64::consts::PI;

/// Shape of one excitation channel (the wire type: `Off`, `Sine`,
/// `Cosine`, `Square`).
pub use protocol::Waveform;

/// One channel of the plan: `s = t - start_s` is the time since activation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Channel {
    /// Waveform.
    pub waveform: Waveform,
    /// Amplitude: N m for a torque channel, N for a force channel.
    pub amplitude: f64,
    /// Period, s (> 0 when the channel is on).
    pub period_s: f64,
    /// Phase, rad.
    pub phase_rad: f64,
    /// Activation time, s (stepwise activation: give each channel its own).
    pub start_s: f64,
    /// Linear ramp of the amplitude from 0 over this time, s (0: none).
    pub ramp_s: f64,
    /// Deactivation time, s (`f64::INFINITY` or any value <= start: never).
    pub stop_s: f64,
}

impl Channel {
    /// Channel that is always off.
    pub const OFF: Channel = Channel {
        waveform: Waveform::Off,
        amplitude: 0.0,
        period_s: 1.0,
        phase_rad: 0.0,
        start_s: 0.0,
        ramp_s: 0.0,
        stop_s: f64::INFINITY,
    };

    /// True when the parameters are usable (finite, positive period when on).
    pub fn is_valid(&self) -> bool {
        let on = self.waveform != Waveform::Off;
        self.amplitude.is_finite()
            && self.phase_rad.is_finite()
            && self.start_s.is_finite()
            && self.ramp_s.is_finite()
            && self.ramp_s >= 0.0
            && !self.stop_s.is_nan()
            && (!on || (self.period_s.is_finite() && self.period_s > 0.0))
    }

    /// Value at time `t_s` (N m or N).
    pub fn value(&self, t_s: f64) -> f64 {
        let s = t_s - self.start_s;
        if self.waveform == Waveform::Off || s < 0.0 {
            return 0.0;
        }
        // A stop at or before the start means the channel never runs.
        if t_s >= self.stop_s {
            return 0.0;
        }
        let ramp = if self.ramp_s > 0.0 {
            (s / self.ramp_s).min(1.0)
        } else {
            1.0
        };
        let arg = 2.0 * PI * s / self.period_s + self.phase_rad;
        let w = match self.waveform {
            Waveform::Off => 0.0,
            Waveform::Sine => libm::sin(arg),
            Waveform::Cosine => libm::cos(arg),
            Waveform::Square => {
                let frac = arg / (2.0 * PI) - libm::floor(arg / (2.0 * PI));
                if frac < 0.5 {
                    1.0
                } else {
                    -1.0
                }
            }
        };
        self.amplitude * ramp * w
    }
}

/// The excitation plan: three torque channels (body X, Y, Z, about the
/// nominal COM) and three force channels (body X, Y, Z). A plain struct; the
/// lead maps the wire configuration frame to it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ExcitationPlan {
    /// Torque channels, N m.
    pub torque: [Channel; 3],
    /// Force channels, N (a net force is what lets the dynamics model see d).
    pub force: [Channel; 3],
}

impl ExcitationPlan {
    /// No excitation.
    pub const NONE: ExcitationPlan = ExcitationPlan {
        torque: [Channel::OFF; 3],
        force: [Channel::OFF; 3],
    };

    /// True when every channel is valid.
    pub fn is_valid(&self) -> bool {
        self.torque
            .iter()
            .chain(self.force.iter())
            .all(Channel::is_valid)
    }

    /// Torque at `t_s`, N m.
    pub fn torque_nm(&self, t_s: f64) -> [f64; 3] {
        let [a, b, c] = &self.torque;
        [a.value(t_s), b.value(t_s), c.value(t_s)]
    }

    /// Force at `t_s`, N.
    pub fn force_n(&self, t_s: f64) -> [f64; 3] {
        let [a, b, c] = &self.force;
        [a.value(t_s), b.value(t_s), c.value(t_s)]
    }
}

/// Free-rigid-body reference angle from rest at activation for a cosine
/// torque `tau cos(Omega s + phase)` on an axis of inertia `j`:
/// `theta(s) = a/Omega^2 (cos(phase) - cos(Omega s + phase)) - a s
/// sin(phase)/Omega`, `a = tau/j`. With phase 0 this is the bounded
/// `a/Omega^2 (1 - cos(Omega s))`; a sine (phase -pi/2) gives the drifting
/// `a s/Omega - a/Omega^2 sin(Omega s)`.
pub fn cosine_reference_rad(
    tau_nm: f64,
    j_kgm2: f64,
    period_s: f64,
    phase_rad: f64,
    s: f64,
) -> f64 {
    if s <= 0.0 {
        return 0.0;
    }
    let a = tau_nm / j_kgm2;
    let w = 2.0 * PI / period_s;
    a / (w * w) * (libm::cos(phase_rad) - libm::cos(w * s + phase_rad))
        - a * s * libm::sin(phase_rad) / w
}

/// Free-rigid-body reference angle from rest for a square torque `+tau` for
/// `T/2` then `-tau` for `T/2` (phase 0): a piecewise parabola whose rate
/// returns to zero each period, so the angle climbs by `a T^2 / 4` per
/// period (it drifts, the worst of the three in table 1).
pub fn square_reference_rad(tau_nm: f64, j_kgm2: f64, period_s: f64, s: f64) -> f64 {
    if s <= 0.0 {
        return 0.0;
    }
    let a = tau_nm / j_kgm2;
    let h = 0.5 * period_s;
    let n = libm::floor(s / period_s);
    let r = s - n * period_s;
    let per_period = a * h * h;
    let within = if r < h {
        0.5 * a * r * r
    } else {
        let u = r - h;
        0.5 * a * h * h + a * h * u - 0.5 * a * u * u
    };
    n * per_period + within
}

#[cfg(test)]
mod tests {
    use super::*;

    fn integrate(ch: &Channel, j: f64, t_end: f64, dt: f64) -> f64 {
        // Midpoint-sampled double integration: second order in dt, so it
        // converges to the continuous reference (left-point ZOH would carry
        // an O(dt) velocity bias a(0) dt / 2).
        let (mut th, mut w, mut t) = (0.0, 0.0, 0.0);
        while t < t_end - 0.5 * dt {
            let a = ch.value(t + 0.5 * dt) / j;
            th += w * dt + 0.5 * a * dt * dt;
            w += a * dt;
            t += dt;
        }
        th
    }

    #[test]
    fn closed_form_references_match_integration() {
        for (wf, phase) in [
            (Waveform::Cosine, 0.0),
            (Waveform::Cosine, 0.7),
            (Waveform::Sine, 0.0),
        ] {
            let ch = Channel {
                waveform: wf,
                amplitude: 2e-4,
                period_s: 16.0,
                phase_rad: phase,
                ..Channel::OFF
            };
            let ref_phase = if wf == Waveform::Sine {
                phase - PI / 2.0
            } else {
                phase
            };
            let num = integrate(&ch, 1823.0, 37.0, 1e-4);
            let ana = cosine_reference_rad(2e-4, 1823.0, 16.0, ref_phase, 37.0);
            assert!(
                (num - ana).abs() < 1e-5 * ana.abs().max(1e-9),
                "{wf:?}: {num} vs {ana}"
            );
        }
        let ch = Channel {
            waveform: Waveform::Square,
            amplitude: 2e-4,
            period_s: 16.0,
            ..Channel::OFF
        };
        let num = integrate(&ch, 1823.0, 37.0, 1e-4);
        let ana = square_reference_rad(2e-4, 1823.0, 16.0, 37.0);
        assert!((num - ana).abs() < 1e-5 * ana.abs(), "{num} vs {ana}");
    }

    #[test]
    fn stepwise_activation_and_ramp() {
        let ch = Channel {
            waveform: Waveform::Cosine,
            amplitude: 1.0,
            period_s: 4.0,
            start_s: 10.0,
            ramp_s: 2.0,
            ..Channel::OFF
        };
        assert_eq!(ch.value(9.99), 0.0);
        assert!((ch.value(11.0) - 0.5 * libm::cos(PI / 2.0)).abs() < 1e-12);
        assert!((ch.value(14.0) - 1.0).abs() < 1e-12);
    }
}
