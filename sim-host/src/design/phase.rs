//! A phase of a designed maneuver, and what the search over phases
//! shares between its parts.

use serde::Serialize;

/// Noise weight on the costly accelerometer axis.
pub(super) const NOISE_WEIGHT: f64 = 10.0;

/// One phase: which axes run, on which thrusters, how hard.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Phase {
    /// Torque amplitude about body X, Y, Z, N m (0: the axis rests).
    pub amplitude_nm: [f64; 3],
    /// Period of the pitch and yaw couples, s.
    pub cone_period_s: f64,
    /// Period of the roll couple, s.
    pub roll_period_s: f64,
    /// Allocation noise weights (see [`protocol::ExcitationWindow::noise_weights`]).
    pub noise_weights: [f64; 3],
    /// Share of the group's capability taken.
    pub share: f64,
    /// Net force flown at the same time, amplitude along body X, Y, Z, N
    /// (a square wave of `scenario::NET_FORCE_PERIOD_S`; zero: none).
    pub force_n: [f64; 3],
}

impl Phase {
    /// Whether the phase flies a net force beside its couples (then the
    /// attitude-response model is what learns from it).
    pub fn has_force(&self) -> bool {
        self.force_n.iter().any(|f| *f > 0.0)
    }
}

/// The largest `g` in [0, 1] with `fits(g)`, for a `fits` that holds below
/// some threshold: 1 when `fits(1)`, else `bisections` halvings from [0, 1].
pub(super) fn largest_fraction(bisections: u32, fits: impl Fn(f64) -> bool) -> f64 {
    if fits(1.0) {
        return 1.0;
    }
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    for _ in 0..bisections {
        let mid = 0.5 * (lo + hi);
        if fits(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}
