//! Excitation generator (paper section 2.2.3): sine, cosine and square waves
//! per axis, stepwise activation (each axis or force channel switched on at
//! its own start time), and the reference motion each waveform produces on a
//! free rigid body, so that the attitude loop tracks it instead of fighting
//! it.

use core::f64::consts::PI;

use nalgebra::{RealField, Vector3};

use crate::math::vec3_from_f64;
use crate::time::{ns_from_s, single, Instant};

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

    /// [`Channel::value`] at `t_ns` nanoseconds, in `f32` and integer
    /// time: the f32 flight build's form, with no `f64` arithmetic (on the
    /// Cortex-M4F each would be a software routine, and each `f64` cosine
    /// about 2,900 instructions). The phase is reduced exactly, in whole
    /// nanoseconds modulo the period, before one `f32` sine or cosine of an
    /// angle within a quarter turn ([`sin_cos_quarter`]); the channel's
    /// `f64` fields are read through [`ns_from_s`] and the wire boundary's
    /// `f64` to `f32` conversion. The square wave's sign is decided in
    /// integers, so its samples at an edge all fall the same side of it.
    pub fn value_f32(&self, t_ns: i64) -> f32 {
        if self.waveform == Waveform::Off {
            return 0.0;
        }
        let s_ns = t_ns.saturating_sub(ns_from_s(self.start_s));
        let stop_ns = ns_from_s(self.stop_s);
        let period_ns = ns_from_s(self.period_s);
        if s_ns < 0 || t_ns >= stop_ns || period_ns <= 0 {
            return 0.0;
        }
        let ramp_ns = ns_from_s(self.ramp_s);
        let ramp = if ramp_ns > 0 {
            let r = ramp_ns as f32;
            (s_ns as f32 / r)
                .min(stop_ns.saturating_sub(t_ns) as f32 / r)
                .min(1.0)
        } else {
            1.0
        };
        // The phase as a delay in whole nanoseconds, within one period.
        let phase_turns = self.phase_rad as f32 * core::f32::consts::FRAC_1_PI * 0.5;
        let phase_turns = phase_turns - libm::floorf(phase_turns);
        let phase_ns = libm::roundf(phase_turns * period_ns as f32) as i64;
        let within = |x: i64| x.checked_rem(period_ns).unwrap_or(0);
        // Both below the period: their sum does not overflow.
        let r_ns = within(within(s_ns) + within(phase_ns));
        let w = match self.waveform {
            Waveform::Off => 0.0,
            Waveform::Sine => sin_cos_of_phase(r_ns, period_ns).0,
            Waveform::Cosine => sin_cos_of_phase(r_ns, period_ns).1,
            Waveform::Square => {
                if 2 * r_ns < period_ns {
                    1.0
                } else {
                    -1.0
                }
            }
        };
        self.amplitude as f32 * ramp * w
    }
}

/// Sine and cosine of `2 pi r / p` (`0 <= r < p`, both nanoseconds): the
/// nearest quarter turn `q` is found in integers, `4 r - q p` exactly, and
/// only the rest (within an eighth of a turn) goes to `f32`.
fn sin_cos_of_phase(r_ns: i64, period_ns: i64) -> (f32, f32) {
    // r < p < 2^60 (36 years): 8 r does not overflow.
    let q = (8 * r_ns + period_ns) / (2 * period_ns).max(1);
    let rest = 4 * r_ns - q * period_ns;
    let x = rest as f32 / (4 * period_ns) as f32 * core::f32::consts::TAU;
    let (s, c) = sin_cos_quarter(x);
    match q & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// `(sin x, cos x)` in `f32` for `|x| <= pi / 4`: the single-precision
/// minimax polynomials of the Cephes library (`sinf.c`, `cosf.c`; error
/// below 2e-7 there). libm's `sinf` and `cosf` evaluate their kernels in
/// `f64`, which on a single-precision FPU is software double.
pub(super) fn sin_cos_quarter(x: f32) -> (f32, f32) {
    let z = x * x;
    let s = ((-1.951_529_6e-4 * z + 8.332_161e-3) * z - 1.666_665_5e-1) * z * x + x;
    let c = ((2.443_315_7e-5 * z - 1.388_731_6e-3) * z + 4.166_664_6e-2) * z * z - 0.5 * z + 1.0;
    (s, c)
}

/// The mid-step sample time of the plan, ns: `t - delay_s + dt_s / 2` in
/// integer nanoseconds.
fn mid_step_ns(t: Instant, delay_s: f64, dt_s: f64) -> i64 {
    t.ns.saturating_sub(ns_from_s(delay_s))
        .saturating_add(ns_from_s(dt_s) / 2)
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

    /// The channels `from..from + 3` at the middle of the step starting at
    /// `t` of the plan run `delay_s` behind the clock, in the flight
    /// software's float type: in `f64` exactly as it always was (the
    /// host's numbers), in `f32` in integer time ([`Channel::value_f32`]).
    fn mid_step<T: RealField + Copy>(
        &self,
        t: Instant,
        delay_s: f64,
        dt_s: f64,
        from: usize,
    ) -> Vector3<T> {
        if single::<T>() {
            let t_ns = mid_step_ns(t, delay_s, dt_s);
            let mut v = [0.0_f32; 3];
            for (k, ch) in self.shapes() {
                if let Some(slot) = k.checked_sub(from).and_then(|i| v.get_mut(i)) {
                    *slot += ch.value_f32(t_ns);
                }
            }
            Vector3::new(
                nalgebra::convert(v[0]),
                nalgebra::convert(v[1]),
                nalgebra::convert(v[2]),
            )
        } else {
            vec3_from_f64(self.values(t.s - delay_s + 0.5 * dt_s, from))
        }
    }

    /// Torque over the step starting at `t` of the plan run `delay_s`
    /// behind the clock, sampled at mid-step ([`ExcitationPlan::mid_step`]), N m.
    pub fn torque_mid_step<T: RealField + Copy>(
        &self,
        t: Instant,
        delay_s: f64,
        dt_s: f64,
    ) -> Vector3<T> {
        self.mid_step(t, delay_s, dt_s, 0)
    }

    /// Force over the step starting at `t`, like
    /// [`ExcitationPlan::torque_mid_step`], N.
    pub fn force_mid_step<T: RealField + Copy>(
        &self,
        t: Instant,
        delay_s: f64,
        dt_s: f64,
    ) -> Vector3<T> {
        self.mid_step(t, delay_s, dt_s, 3)
    }

    /// [`ExcitationPlan::noise_weights`] at the middle of the step starting
    /// at `t` of the plan run `delay_s` behind the clock; in `f32` the
    /// windows running are found in integer time.
    pub fn noise_weights_mid_step<T>(&self, t: Instant, delay_s: f64, dt_s: f64) -> [f64; 3] {
        if !single::<T>() {
            return self.noise_weights(t.s - delay_s + 0.5 * dt_s);
        }
        let t_ns = mid_step_ns(t, delay_s, dt_s);
        let mut w: Option<[f64; 3]> = None;
        for win in self.windows.iter().filter(|w| {
            w.shape.waveform != Waveform::Off
                && t_ns >= ns_from_s(w.shape.start_s)
                && t_ns < ns_from_s(w.shape.stop_s)
        }) {
            // The first window's weights taken as they are: no f64 add
            // unless two windows overlap.
            w = Some(match w {
                None => win.noise_weights,
                Some(mut sum) => {
                    for (a, b) in sum.iter_mut().zip(win.noise_weights.iter()) {
                        *a += *b;
                    }
                    sum
                }
            });
        }
        w.unwrap_or([0.0; 3])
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
    fn the_quarter_turn_sine_and_cosine_are_those_of_libm_in_f64() {
        // Every eighth of a turn and between: the reduction to a quarter
        // turn in integers, then the f32 polynomials.
        let period_ns = 16_000_000_007_i64;
        let mut worst = 0.0_f64;
        for k in 0..20_011 {
            let r_ns = k * (period_ns / 20_011);
            let (s, c) = sin_cos_of_phase(r_ns, period_ns);
            let x = 2.0 * PI * r_ns as f64 / period_ns as f64;
            worst = worst
                .max((f64::from(s) - libm::sin(x)).abs())
                .max((f64::from(c) - libm::cos(x)).abs());
        }
        // A few f32 roundings of a value of at most 1.
        assert!(worst < 3e-7, "{worst}");
    }

    #[test]
    fn the_integer_time_form_is_the_channel_value() {
        let cases = [
            (Waveform::Cosine, 0.0, 0.0, f64::INFINITY),
            (Waveform::Cosine, 0.7, 32.0, 3300.0),
            (Waveform::Sine, -2.9, 16.0, 1000.0),
            (Waveform::Sine, 40.0, 0.0, 2000.0),
            (Waveform::Square, PI / 2.0, 32.0, 3300.0),
            (Waveform::Square, 0.3, 0.0, f64::INFINITY),
        ];
        for (waveform, phase_rad, ramp_s, stop_s) in cases {
            let ch = Channel {
                waveform,
                amplitude: 2e-4,
                period_s: 16.3,
                phase_rad,
                start_s: 100.05,
                ramp_s,
                stop_s,
            };
            for k in 0..40_000 {
                let t_ns = k * 100_000_000 + 50_000_000;
                let t_s = t_ns as f64 * 1e-9;
                let want = ch.value(t_s);
                let got = f64::from(ch.value_f32(t_ns));
                if waveform == Waveform::Square {
                    // Off an edge (to the phase's f32 rounding), the same sign.
                    let arg = (t_s - ch.start_s) / ch.period_s + phase_rad / (2.0 * PI);
                    let frac = arg - libm::floor(arg);
                    if (frac - 0.5).abs() < 1e-5 || !(1e-5..=1.0 - 1e-5).contains(&frac) {
                        continue;
                    }
                }
                assert!(
                    (got - want).abs() <= 1e-6 * ch.amplitude,
                    "{waveform:?} phase {phase_rad} at {t_s}: {got} {want}"
                );
            }
        }
    }

    #[test]
    fn a_square_sampled_on_its_edges_sums_to_zero_over_each_period() {
        // The cosine-phased square of period 6 steps sampled at mid-step:
        // two samples a period fall exactly on an edge, and they fall on
        // opposite sides of it.
        let ch = Channel {
            waveform: Waveform::Square,
            amplitude: 1.0,
            period_s: 0.6,
            phase_rad: PI / 2.0,
            ..Channel::OFF
        };
        for period in 0..1000_i64 {
            let sum: f32 = (0..6)
                .map(|k| ch.value_f32((period * 6 + k) * 100_000_000 + 50_000_000))
                .sum();
            assert_eq!(sum, 0.0, "period {period}");
        }
    }

    #[test]
    fn the_f64_flight_software_samples_the_plan_as_before() {
        // The host's numbers: in f64 the mid-step sample is the f64 sum,
        // bit for bit; in f32 the integer-time form, to f32's precision.
        let mut plan = ExcitationPlan::NONE;
        plan.torque[1] = Channel {
            waveform: Waveform::Cosine,
            amplitude: 2e-4,
            period_s: 16.0,
            phase_rad: 0.4,
            start_s: 3.0,
            ramp_s: 32.0,
            stop_s: 3200.0,
        };
        plan.force[2] = Channel {
            waveform: Waveform::Sine,
            amplitude: 1e-4,
            period_s: 23.0,
            ..plan.torque[1]
        };
        plan.windows[0] = Window {
            target: 1,
            shape: Channel {
                waveform: Waveform::Square,
                amplitude: 1e-4,
                period_s: 0.6,
                start_s: 40.0,
                stop_s: 80.0,
                ..Channel::OFF
            },
            noise_weights: [1.0, 2.0, 3.0],
        };
        for k in 0..2000 {
            let (t_s, delay_s, dt_s) = (0.1 * k as f64, 0.3, 0.1);
            let t = t_s - delay_s + 0.5 * dt_s;
            let at = Instant::from_s(t_s);
            let tau: Vector3<f64> = plan.torque_mid_step(at, delay_s, dt_s);
            let force: Vector3<f64> = plan.force_mid_step(at, delay_s, dt_s);
            assert_eq!(<[f64; 3]>::from(tau), plan.torque_nm(t));
            assert_eq!(<[f64; 3]>::from(force), plan.force_n(t));
            let w = plan.noise_weights_mid_step::<f64>(at, delay_s, dt_s);
            assert_eq!(w, plan.noise_weights(t));
            assert_eq!(plan.noise_weights_mid_step::<f32>(at, delay_s, dt_s), w);
            let tau32: Vector3<f32> = plan.torque_mid_step(at, delay_s, dt_s);
            let force32: Vector3<f32> = plan.force_mid_step(at, delay_s, dt_s);
            for (a, b) in tau32.iter().zip(tau.iter()) {
                assert!((f64::from(*a) - b).abs() <= 1e-10, "{t_s}: {a} {b}");
            }
            for (a, b) in force32.iter().zip(force.iter()) {
                assert!((f64::from(*a) - b).abs() <= 1e-10, "{t_s}: {a} {b}");
            }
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
