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
/// With a finite stop the amplitude ramps down over the last `ramp_s`
/// before it as it ramped up after the start; [`crate::config`] cuts every
/// span to whole periods and rounds every ramp up to whole periods, so a
/// ramp from rest ends at rest (a linear ramp of a zero-mean periodic
/// wave over whole periods leaves no net rate) and the stop leaves no
/// rate behind either.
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
    /// Linear ramp of the amplitude from 0 over this time, s (0: none),
    /// and back to 0 over the same time before a finite stop.
    pub ramp_s: f64,
    /// Deactivation time, s (`f64::INFINITY`: never; any value <= start:
    /// the channel never runs).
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

    /// True while the channel runs (on, started, not stopped).
    pub fn is_active(&self, t_s: f64) -> bool {
        self.waveform != Waveform::Off && t_s >= self.start_s && t_s < self.stop_s
    }

    /// Bound on the rate the channel's reference motion can reach on an
    /// axis of inertia `j_kg_m2` while its angle stays within `rho_rad`,
    /// rad/s: `|a| T / 4` bounds the square (whose rate is a triangle of
    /// that peak) and the sine and cosine (`|a| T / (2 pi)`) alike, and an
    /// oscillation of period `T` inside `rho` moves at most `8 rho / T` (the
    /// square's triangle rate against its parabolic angle; `2 pi rho / T`
    /// for a sinusoid).
    pub fn peak_rate_bound_rad_s(&self, j_kg_m2: f64, rho_rad: f64) -> f64 {
        if self.waveform == Waveform::Off {
            0.0
        } else {
            let free = libm::fabs(self.amplitude) / j_kg_m2 * self.period_s * 0.25;
            free.min(8.0 * rho_rad / self.period_s)
        }
    }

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

    /// Start no earlier than `t_s`: a channel already running then (a
    /// configuration taken mid-plan, as after a restart) opens again at
    /// its first whole period from `t_s` on, with its phase kept and its
    /// ramp flown again from rest, so that its start leaves the rate its
    /// first start left; one whose stop comes first never runs. A channel that
    /// starts at or after `t_s`, or is off, is left as it is.
    pub fn start_no_earlier_than(&mut self, t_s: f64) {
        if self.waveform == Waveform::Off
            || self.start_s >= t_s
            || self.period_s.is_nan()
            || self.period_s <= 0.0
        {
            return;
        }
        let periods = libm::ceil((t_s - self.start_s) / self.period_s);
        let start_s = self.start_s + periods * self.period_s;
        if start_s >= self.stop_s {
            self.waveform = Waveform::Off;
        } else {
            self.start_s = start_s;
        }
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
            // Up after the start, down before the stop (infinite: never).
            (s / self.ramp_s)
                .min((self.stop_s - t_s) / self.ramp_s)
                .min(1.0)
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

/// Most windows a plan holds (the protocol's limit).
pub const MAX_WINDOWS: usize = protocol::MAX_WINDOWS;

/// One window of a designed maneuver: a channel shape on one of the six
/// channels, and the allocation's noise weights while it runs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Window {
    /// `0..3`: torque about body X, Y, Z; `3..6`: force along X, Y, Z.
    pub target: usize,
    /// Its shape, start, ramps and stop.
    pub shape: Channel,
    /// Allocation cost of thrust noise on accelerometer axis X, Y, Z.
    pub noise_weights: [f64; 3],
}

impl Window {
    /// A window that never runs.
    pub const OFF: Window = Window {
        target: 0,
        shape: Channel::OFF,
        noise_weights: [0.0; 3],
    };
}

/// The excitation plan: three torque channels (body X, Y, Z, about the
/// nominal COM), three force channels (body X, Y, Z), and the windows of a
/// designed maneuver on top. A plain struct; [`crate::config`] maps the
/// wire configuration frame to it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ExcitationPlan {
    /// Torque channels, N m.
    pub torque: [Channel; 3],
    /// Force channels, N (a net force is what lets the dynamics model see d).
    pub force: [Channel; 3],
    /// Windows (unused ones are [`Window::OFF`]).
    pub windows: [Window; MAX_WINDOWS],
}

impl ExcitationPlan {
    /// No excitation.
    pub const NONE: ExcitationPlan = ExcitationPlan {
        torque: [Channel::OFF; 3],
        force: [Channel::OFF; 3],
        windows: [Window::OFF; MAX_WINDOWS],
    };

    /// True when every channel and window is valid.
    pub fn is_valid(&self) -> bool {
        self.torque
            .iter()
            .chain(self.force.iter())
            .chain(self.windows.iter().map(|w| &w.shape))
            .all(Channel::is_valid)
            && self
                .windows
                .iter()
                .all(|w| w.target < 6 && w.noise_weights.iter().all(|v| v.is_finite() && *v >= 0.0))
    }

    /// Every shape with its target (`0..6`), the fixed channels first.
    pub fn shapes(&self) -> impl Iterator<Item = (usize, &Channel)> + '_ {
        self.torque
            .iter()
            .chain(self.force.iter())
            .enumerate()
            .chain(self.windows.iter().map(|w| (w.target, &w.shape)))
    }

    /// Every shape starts no earlier than `t_s`
    /// ([`Channel::start_no_earlier_than`]).
    pub fn start_no_earlier_than(&mut self, t_s: f64) {
        for (_, c) in self.shapes_mut() {
            c.start_no_earlier_than(t_s);
        }
    }

    /// Every shape, mutable, with its target.
    pub fn shapes_mut(&mut self) -> impl Iterator<Item = (usize, &mut Channel)> + '_ {
        self.torque
            .iter_mut()
            .chain(self.force.iter_mut())
            .enumerate()
            .chain(self.windows.iter_mut().map(|w| (w.target, &mut w.shape)))
    }

    /// The six channel values at `t_s` (torque N m, then force N).
    fn values(&self, t_s: f64, from: usize) -> [f64; 3] {
        let mut v = [0.0; 3];
        for (k, ch) in self.shapes() {
            if let Some(slot) = k.checked_sub(from).and_then(|i| v.get_mut(i)) {
                *slot += ch.value(t_s);
            }
        }
        v
    }

    /// Torque at `t_s`, N m.
    pub fn torque_nm(&self, t_s: f64) -> [f64; 3] {
        self.values(t_s, 0)
    }

    /// Force at `t_s`, N.
    pub fn force_n(&self, t_s: f64) -> [f64; 3] {
        self.values(t_s, 3)
    }

    /// The allocation's noise weights at `t_s`: the sum over the windows
    /// running then (zero when none runs: minimum thrust).
    pub fn noise_weights(&self, t_s: f64) -> [f64; 3] {
        let mut w = [0.0; 3];
        for win in self.windows.iter().filter(|w| w.shape.is_active(t_s)) {
            for (a, b) in w.iter_mut().zip(win.noise_weights.iter()) {
                *a += *b;
            }
        }
        w
    }
}

/// Free-rigid-body reference angle from rest at activation for a cosine
/// torque `tau cos(Omega s + phase)` on an axis of inertia `j`:
/// `theta(s) = a/Omega^2 (cos(phase) - cos(Omega s + phase)) - a s
/// sin(phase)/Omega`, `a = tau/j`. With phase 0 this is the bounded
/// `a/Omega^2 (1 - cos(Omega s))`; a sine (phase -pi/2) gives the drifting
/// `a s/Omega - a/Omega^2 sin(Omega s)`.
// The analytic references are the tests' independent model of the
// excitation; the flight software itself never needs them.
#[cfg(test)]
pub fn cosine_reference_rad(
    tau_nm: f64,
    j_kg_m2: f64,
    period_s: f64,
    phase_rad: f64,
    s: f64,
) -> f64 {
    if s <= 0.0 {
        return 0.0;
    }
    let a = tau_nm / j_kg_m2;
    let w = 2.0 * PI / period_s;
    a / (w * w) * (libm::cos(phase_rad) - libm::cos(w * s + phase_rad))
        - a * s * libm::sin(phase_rad) / w
}

/// Free-rigid-body reference angle from rest for a square torque `+tau` for
/// `T/2` then `-tau` for `T/2` (phase 0): a piecewise parabola whose rate
/// returns to zero each period, so the angle climbs by `a T^2 / 4` per
/// period (it drifts, the worst of the three in table 1).
#[cfg(test)]
pub fn square_reference_rad(tau_nm: f64, j_kg_m2: f64, period_s: f64, s: f64) -> f64 {
    if s <= 0.0 {
        return 0.0;
    }
    let a = tau_nm / j_kg_m2;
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
        integrate_rate(ch, j, t_end, dt).1
    }

    #[test]
    fn a_channel_started_late_opens_at_a_whole_period_with_its_phase_and_ramp() {
        let ch = Channel {
            waveform: Waveform::Cosine,
            amplitude: 2e-4,
            period_s: 16.0,
            phase_rad: 0.3,
            start_s: 100.0,
            ramp_s: 32.0,
            stop_s: 100.0 + 16.0 * 200.0,
        };
        let mut late = ch;
        late.start_no_earlier_than(1000.5);
        // 57 periods after 100 s is 1012 s, the first at or after 1000.5 s.
        assert_eq!(late.start_s, 100.0 + 57.0 * 16.0);
        assert_eq!(late.value(1011.9), 0.0);
        // From rest again: a quarter of the ramp in, a quarter of the value.
        let t = late.start_s + 8.0;
        assert!((late.value(t) - 0.25 * ch.value(t)).abs() < 1e-12 * ch.amplitude);
        // Past the ramp, the planned wave itself, phase kept.
        for k in 0..50 {
            let t = late.start_s + 32.0 + 3.7 * k as f64;
            assert!((late.value(t) - ch.value(t)).abs() < 1e-12 * ch.amplitude);
        }
        // Its ramp leaves the impulse the first start's ramp left (whole
        // periods later, the same function of the time since the start).
        let impulse = |c: &Channel| {
            let dt = 1e-3;
            let mut sum = 0.0;
            for k in 0..32_000 {
                sum += c.value(c.start_s + (k as f64 + 0.5) * dt) * dt;
            }
            sum
        };
        let (first, again) = (impulse(&ch), impulse(&late));
        assert!(
            (first - again).abs() < 1e-9 * first.abs().max(1e-12),
            "{first} {again}"
        );
        // Started after the stop: never runs; starting later: untouched.
        let mut gone = ch;
        gone.start_no_earlier_than(ch.stop_s - 1.0);
        assert_eq!(gone.waveform, Waveform::Off);
        let mut early = ch;
        early.start_no_earlier_than(50.0);
        assert_eq!(early, ch);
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

    /// Rate and angle of the midpoint-held double integration at `t_end`.
    fn integrate_rate(ch: &Channel, j: f64, t_end: f64, dt: f64) -> (f64, f64) {
        let (mut th, mut w, mut t) = (0.0, 0.0, 0.0);
        while t < t_end - 0.5 * dt {
            let a = ch.value(t + 0.5 * dt) / j;
            th += w * dt + 0.5 * a * dt * dt;
            w += a * dt;
            t += dt;
        }
        (w, th)
    }

    #[test]
    fn whole_period_ramps_start_and_stop_at_rest() {
        // Cosine and the cosine-phased square, ramped over whole periods at
        // both ends: no rate is left after the ramp up (a constant-amplitude
        // wave from there would carry none either) nor after the stop, to
        // the integration's rounding; a ramp over a fraction of a period
        // leaves a rate of the order of the wave's own.
        let j = 1018.0;
        for (wf, phase) in [(Waveform::Cosine, 0.0), (Waveform::Square, PI / 2.0)] {
            let base = Channel {
                waveform: wf,
                amplitude: 4e-4,
                period_s: 0.8,
                phase_rad: phase,
                start_s: 0.0,
                ramp_s: 3.0 * 0.8,
                stop_s: 20.0 * 0.8,
            };
            let peak_rate = 4e-4 / j * 0.8 / 4.0;
            let (w_up, _) = integrate_rate(&base, j, 3.0 * 0.8, 1e-3);
            let (w_end, _) = integrate_rate(&base, j, 25.0 * 0.8, 1e-3);
            assert!(
                w_up.abs() < 1e-3 * peak_rate,
                "{wf:?}: {w_up} after the ramp"
            );
            assert!(
                w_end.abs() < 1e-3 * peak_rate,
                "{wf:?}: {w_end} after the stop"
            );
            assert_eq!(base.value(20.0 * 0.8 + 1e-9), 0.0);
            let fractional = Channel {
                ramp_s: 2.5 * 0.8,
                stop_s: f64::INFINITY,
                ..base
            };
            let (w_frac, _) = integrate_rate(&fractional, j, 2.5 * 0.8, 1e-3);
            assert!(w_frac.abs() > 0.05 * peak_rate, "{wf:?}: {w_frac}");
        }
    }

    #[test]
    fn noise_weights_are_those_of_the_windows_running() {
        let mut plan = ExcitationPlan::NONE;
        let shape = |start_s: f64, stop_s: f64| Channel {
            waveform: Waveform::Square,
            amplitude: 1e-4,
            period_s: 0.6,
            start_s,
            stop_s,
            ..Channel::OFF
        };
        plan.windows[0] = Window {
            target: 2,
            shape: shape(10.0, 20.0),
            noise_weights: [0.0, 5.0, 0.0],
        };
        plan.windows[1] = Window {
            target: 0,
            shape: shape(15.0, 30.0),
            noise_weights: [0.0, 0.0, 2.0],
        };
        assert_eq!(plan.noise_weights(5.0), [0.0; 3]);
        assert_eq!(plan.noise_weights(12.0), [0.0, 5.0, 0.0]);
        assert_eq!(plan.noise_weights(16.0), [0.0, 5.0, 2.0]);
        assert_eq!(plan.noise_weights(25.0), [0.0, 0.0, 2.0]);
        // The window drives its own channel only.
        assert_eq!(plan.torque_nm(12.0 + 0.1)[1], 0.0);
        assert!(plan.torque_nm(12.0 + 0.1)[2] != 0.0);
        assert_eq!(plan.force_n(16.1), [0.0; 3]);
    }
}
