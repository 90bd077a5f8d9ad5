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
}
