//! Onboard time in whole nanoseconds: what the f32 flight build does its
//! time arithmetic in. The wire carries seconds as `f64`; on a
//! single-precision FPU every `f64` add is a software routine of about a
//! hundred instructions, and an `f32` time runs out of digits within
//! minutes (at 3600 s its step is 0.24 ms). An `i64` count of
//! nanoseconds is exact over 292 years, and its sums and remainders are
//! integer instructions.

/// Nanoseconds in a second.
pub const NS_PER_S: i64 = 1_000_000_000;

/// Bits of an `f64`'s stored fraction.
const FRACTION_BITS: u32 = 52;
const FRACTION_MASK: u64 = (1 << FRACTION_BITS) - 1;
/// The exponent bias plus the fraction's bits: `x = m 2^(e - 1075)`.
const EXPONENT_OFFSET: i32 = 1075;

/// `x` seconds in whole nanoseconds, rounded to the nearest (halves away
/// from zero), from the `f64`'s bits alone: no floating-point instruction,
/// so no software double on a single-precision FPU. The infinities and
/// anything beyond the `i64` range saturate at `+-i64::MAX`; NaN gives 0
/// (the callers check their times for NaN before).
// Out of line: its 128-bit product is some 300 bytes of Thumb code, and
// the excitation reads every time of a channel through it.
#[inline(never)]
pub fn ns_from_s(x: f64) -> i64 {
    let bits = x.to_bits();
    let negative = bits >> 63 != 0;
    let biased = (bits >> FRACTION_BITS) & 0x7ff;
    let fraction = bits & FRACTION_MASK;
    if biased == 0x7ff && fraction != 0 {
        return 0;
    }
    let magnitude = if biased == 0x7ff {
        i64::MAX
    } else {
        let (mantissa, biased) = if biased == 0 {
            (fraction, 1)
        } else {
            (fraction | (1 << FRACTION_BITS), biased)
        };
        // `biased` < 2^11, so the conversion cannot fail.
        let e = i32::try_from(biased).unwrap_or(0) - EXPONENT_OFFSET;
        // The exact product, below 2^83.
        let product = u128::from(mantissa) * u128::from(NS_PER_S.unsigned_abs());
        let scaled = if e >= 0 {
            // Beyond 2^40 s the result is past the i64 range anyway.
            if e > 40 {
                u128::MAX
            } else {
                product << e
            }
        } else {
            let shift = e.unsigned_abs();
            if shift > 100 {
                0
            } else {
                (product + (1u128 << (shift - 1))) >> shift
            }
        };
        i64::try_from(scaled).unwrap_or(i64::MAX)
    };
    if negative {
        -magnitude
    } else {
        magnitude
    }
}

/// True when the flight software runs in `f32` (a single-precision FPU),
/// which does its time arithmetic in [`Instant::ns`].
pub fn single<T>() -> bool {
    core::mem::size_of::<T>() == core::mem::size_of::<f32>()
}

/// An instant of the maneuver's clock, both ways: the wire's seconds,
/// which the f64 build computes with (so its numbers stay those of the
/// f64 expressions), and whole nanoseconds, which the f32 build computes
/// with (no software double). Made once where a time enters; the two
/// name the same instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Instant {
    /// Seconds; NaN for an instant the f32 build made, which never reads it.
    pub s: f64,
    /// Whole nanoseconds.
    pub ns: i64,
}

impl Instant {
    /// The instant `t_s` seconds, its nanoseconds from the bits
    /// ([`ns_from_s`]).
    pub fn from_s(t_s: f64) -> Self {
        Self {
            s: t_s,
            ns: ns_from_s(t_s),
        }
    }

    /// `j` steps of `dt` after `self`, in the arithmetic of the float
    /// type `T`: `s + dt j` in f64 (the f64 build's expression), `ns + dt
    /// j` in integers in f32, which leaves the seconds NaN rather than pay
    /// a software-double multiply and add for them.
    pub fn after<T>(self, dt: Instant, j: u32) -> Self {
        let ns = self.ns.saturating_add(dt.ns.saturating_mul(i64::from(j)));
        let s = if single::<T>() {
            f64::NAN
        } else {
            self.s + dt.s * f64::from(j)
        };
        Self { s, ns }
    }

    /// `self` is `prev + dt` to 1e-6 `dt`: in seconds in f64, in
    /// nanoseconds in f32 (1e-6 of a 0.1 s step is 100 ns).
    pub fn follows<T>(self, prev: Instant, dt: Instant) -> bool {
        if single::<T>() {
            let gap_ns = self.ns.saturating_sub(prev.ns.saturating_add(dt.ns));
            gap_ns.unsigned_abs() <= dt.ns.unsigned_abs() / 1_000_000
        } else {
            libm::fabs(self.s - (prev.s + dt.s)) <= 1e-6 * dt.s
        }
    }
}

/// Steps lost between two sensor times `t_last_ns` and `t_ns` on a
/// `dt_ns` clock, at most `max_ns / dt_ns` (both rounded to nearest):
/// the integer form of [`crate::maneuver::missed_steps`], for the f32
/// build. The same counts but where the f64 quotient rounds across a
/// half step (a test compares them).
pub fn missed_steps_ns(t_last_ns: i64, t_ns: i64, dt_ns: i64, max_ns: i64) -> u32 {
    if dt_ns <= 0 {
        return 0;
    }
    let rounded = |n: i64| n.saturating_add(dt_ns / 2) / dt_ns;
    let gap_ns = t_ns.saturating_sub(t_last_ns);
    if gap_ns <= 0 {
        return 0;
    }
    let steps = rounded(gap_ns);
    if steps > 1 {
        u32::try_from((steps - 1).min(rounded(max_ns))).unwrap_or(u32::MAX)
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nanoseconds_are_the_rounded_product_of_the_seconds() {
        // Against the f64 product rounded, which has a rounding of its own
        // (up to half a nanosecond below 2^53 ns, 104 days): within 1 ns.
        let mut x = 1.234_567_890_123e-7_f64;
        while x < 9.0e6 {
            for v in [x, -x, 0.1 * x, 3600.0 - x] {
                let want = libm::round(v * 1e9);
                let got = ns_from_s(v) as f64;
                assert!((got - want).abs() <= 1.0, "{v}: {got} {want}");
            }
            x *= 1.37;
        }
        // Exact cases: whole and half nanoseconds, steps of a 10 Hz clock.
        assert_eq!(ns_from_s(0.0), 0);
        assert_eq!(ns_from_s(-0.0), 0);
        assert_eq!(ns_from_s(1.0), NS_PER_S);
        assert_eq!(ns_from_s(0.5e-9), 1);
        assert_eq!(ns_from_s(-0.5e-9), -1);
        assert_eq!(ns_from_s(0.1), 100_000_000);
        assert_eq!(ns_from_s(3599.9), 3_599_900_000_000);
        assert_eq!(ns_from_s(f64::MIN_POSITIVE), 0);
        assert_eq!(ns_from_s(f64::INFINITY), i64::MAX);
        assert_eq!(ns_from_s(f64::NEG_INFINITY), -i64::MAX);
        assert_eq!(ns_from_s(1e300), i64::MAX);
        assert_eq!(ns_from_s(f64::NAN), 0);
        // 292 years fit, 293 do not.
        assert_eq!(ns_from_s(9.2e9), 9_200_000_000 * NS_PER_S);
        assert_eq!(ns_from_s(9.3e9), i64::MAX);
        assert_eq!(ns_from_s(-9.3e9), -i64::MAX);
    }

    /// The integer count against the f64 one on a 0.1 s clock: gaps of
    /// whole steps, gaps off them by up to 0.4 step, and the cap.
    #[test]
    fn missed_steps_in_integers_are_the_f64_count() {
        let dt_s = 0.1;
        let (dt_ns, max_ns) = (ns_from_s(dt_s), ns_from_s(crate::maneuver::MAX_CATCH_UP_S));
        for last in [0_i64, 7, 123_456_789_012, 3_599_900_000_000] {
            for gap in (0..2000).map(|k| k * 37_000_000 + 1) {
                let t = last + gap;
                let want = crate::maneuver::missed_steps(last as f64 * 1e-9, t as f64 * 1e-9, dt_s);
                let off_half = (gap % dt_ns - dt_ns / 2).abs() > 1_000;
                if off_half {
                    assert_eq!(
                        missed_steps_ns(last, t, dt_ns, max_ns),
                        want,
                        "{last} {gap}"
                    );
                }
            }
        }
        assert_eq!(missed_steps_ns(0, 100_000_000, dt_ns, max_ns), 0);
        assert_eq!(missed_steps_ns(0, 200_000_000, dt_ns, max_ns), 1);
        assert_eq!(missed_steps_ns(0, 3_600 * NS_PER_S, dt_ns, max_ns), 600);
        assert_eq!(missed_steps_ns(5, 5, dt_ns, max_ns), 0);
        assert_eq!(missed_steps_ns(5, 0, dt_ns, max_ns), 0);
    }

    /// `after` and `follows` in f32 are integer sums of the nanoseconds;
    /// in f64 they are the f64 expressions.
    #[test]
    fn instants_step_in_the_float_types_arithmetic() {
        let (t, dt) = (Instant::from_s(3599.9), Instant::from_s(0.1));
        let t32 = t.after::<f32>(dt, 63);
        assert_eq!(t32.ns, 3_599_900_000_000 + 63 * 100_000_000);
        assert!(t32.s.is_nan());
        let t64 = t.after::<f64>(dt, 63);
        assert_eq!(t64.s, 3599.9 + 0.1 * 63.0);
        assert_eq!(t64.ns, t32.ns);
        let next = t.after::<f64>(dt, 1);
        assert!(next.follows::<f64>(t, dt) && t32.after::<f32>(dt, 1).follows::<f32>(t32, dt));
        let off = Instant {
            s: 0.0,
            ns: t.ns + dt.ns + 101,
        };
        assert!(!off.follows::<f32>(t, dt));
        let near = Instant {
            s: 0.0,
            ns: t.ns + dt.ns - 100,
        };
        assert!(near.follows::<f32>(t, dt));
    }
}
