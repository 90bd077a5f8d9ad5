//! Chi-square critical values (the thresholds of the innovation gate and of
//! the outlier test, paper eqs. 55-57), computed rather than tabulated so
//! that any significance and any number of degrees of freedom can be chosen.
//!
//! Computed once at configuration time, in `f64`, with libm only (no_std).
//! The quantile solves `Q(k/2, x/2) = significance` for `x`, with `Q` the
//! regularised upper incomplete gamma function, from a Wilson-Hilferty start
//! by Newton steps safeguarded by bisection.

/// Why a critical value could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Chi2Error {
    /// The significance is not in the open interval (0, 1).
    InvalidSignificance,
    /// The number of degrees of freedom is zero.
    InvalidDof,
    /// The root finder did not converge (not expected for valid input).
    NoConvergence,
}

impl core::fmt::Display for Chi2Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::InvalidSignificance => f.write_str("significance must lie in (0, 1)"),
            Self::InvalidDof => f.write_str("degrees of freedom must be at least 1"),
            Self::NoConvergence => f.write_str("chi-square quantile did not converge"),
        }
    }
}

/// `exp(-x + a ln x - lgamma(a))`, the common prefactor of both expansions.
fn gamma_prefactor(a: f64, x: f64) -> f64 {
    libm::exp(-x + a * libm::log(x) - libm::lgamma(a))
}

/// Regularised upper incomplete gamma function `Q(a, x) = 1 - P(a, x)`,
/// computed directly in the upper tail so that small significances keep
/// their relative precision.
pub fn regularized_upper_gamma(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    if x < a + 1.0 {
        // Series for P.
        let mut term = 1.0 / a;
        let mut sum = term;
        let mut n = 1.0;
        while n < 10_000.0 {
            term *= x / (a + n);
            sum += term;
            if libm::fabs(term) < libm::fabs(sum) * 1e-17 {
                break;
            }
            n += 1.0;
        }
        1.0 - sum * gamma_prefactor(a, x)
    } else {
        // Modified Lentz continued fraction for Q.
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        let mut i = 1.0;
        while i < 10_000.0 {
            let an = -i * (i - a);
            b += 2.0;
            d = an * d + b;
            if libm::fabs(d) < tiny {
                d = tiny;
            }
            c = b + an / c;
            if libm::fabs(c) < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if libm::fabs(del - 1.0) < 1e-16 {
                break;
            }
            i += 1.0;
        }
        gamma_prefactor(a, x) * h
    }
}

/// Chi-square upper-tail probability `P(X > x)` for `dof` degrees of freedom.
pub fn chi2_sf(x: f64, dof: u32) -> f64 {
    regularized_upper_gamma(f64::from(dof) / 2.0, x / 2.0)
}

/// Chi-square density, the derivative used by the Newton steps.
fn chi2_pdf(x: f64, dof: u32) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let k2 = f64::from(dof) / 2.0;
    libm::exp((k2 - 1.0) * libm::log(x) - x / 2.0 - k2 * core::f64::consts::LN_2 - libm::lgamma(k2))
}

/// Standard normal upper quantile, Abramowitz and Stegun 26.2.23 (error below
/// 4.5e-4): good enough for a starting point.
fn normal_upper_quantile(p: f64) -> f64 {
    let (q, sign) = if p > 0.5 { (1.0 - p, -1.0) } else { (p, 1.0) };
    let t = libm::sqrt(-2.0 * libm::log(q));
    let z = t
        - (2.515_517 + 0.802_853 * t + 0.010_328 * t * t)
            / (1.0 + 1.432_788 * t + 0.189_269 * t * t + 0.001_308 * t * t * t);
    sign * z
}

/// The chi-square critical value `x` with `P(X > x) = significance` for
/// `dof` degrees of freedom (e.g. 7.815 for dof 3 at significance 0.05).
pub fn chi2_critical(significance: f64, dof: u32) -> Result<f64, Chi2Error> {
    if !(significance > 0.0 && significance < 1.0) {
        return Err(Chi2Error::InvalidSignificance);
    }
    if dof == 0 {
        return Err(Chi2Error::InvalidDof);
    }
    let k = f64::from(dof);
    // Wilson-Hilferty start.
    let z = normal_upper_quantile(significance);
    let h = 2.0 / (9.0 * k);
    let wh = k * libm::pow(1.0 - h + z * libm::sqrt(h), 3.0);
    let mut x = if wh > 0.0 { wh } else { k * 0.1 };
    // Bracket: f(x) = sf(x) - significance is decreasing in x.
    let mut lo = 0.0;
    let mut hi = x.max(1.0);
    let mut guard = 0;
    while chi2_sf(hi, dof) > significance {
        lo = hi;
        hi *= 2.0;
        guard += 1;
        if guard > 200 {
            return Err(Chi2Error::NoConvergence);
        }
    }
    if x <= lo || x >= hi {
        x = 0.5 * (lo + hi);
    }
    for _ in 0..200 {
        let f = chi2_sf(x, dof) - significance;
        if f > 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        let dfdx = -chi2_pdf(x, dof);
        let mut next = if dfdx < 0.0 { x - f / dfdx } else { f64::NAN };
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if libm::fabs(next - x) <= 1e-14 * x || (hi - lo) <= 1e-14 * hi {
            return Ok(next);
        }
        x = next;
    }
    Err(Chi2Error::NoConvergence)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    /// Published table values (e.g. NIST/SEMATECH e-Handbook, table 1.3.6.7.4).
    #[test]
    fn matches_published_table() {
        let table: [(f64, u32, f64); 12] = [
            (0.05, 1, 3.841),
            (0.01, 1, 6.635),
            (0.05, 2, 5.991),
            (0.05, 3, 7.815),
            (0.01, 3, 11.345),
            (0.001, 3, 16.266),
            (0.05, 6, 12.592),
            (0.01, 6, 16.812),
            (0.05, 9, 16.919),
            (0.01, 9, 21.666),
            (0.95, 3, 0.352),
            (0.05, 100, 124.342),
        ];
        for (sig, dof, want) in table {
            let got = chi2_critical(sig, dof);
            assert!(
                matches!(got, Ok(v) if rel(v, want) < 1e-3),
                "dof {dof} sig {sig}: {got:?} vs {want}"
            );
        }
    }

    #[test]
    fn dof_two_is_closed_form() {
        // For 2 dof the tail is exp(-x/2): x = -2 ln(significance).
        for sig in [0.5, 0.1, 0.01, 1e-6] {
            let got = chi2_critical(sig, 2);
            let want = -2.0 * sig.ln();
            assert!(
                matches!(got, Ok(v) if rel(v, want) < 1e-10),
                "{got:?} vs {want}"
            );
        }
    }

    #[test]
    fn rejects_bad_arguments() {
        assert_eq!(chi2_critical(0.0, 3), Err(Chi2Error::InvalidSignificance));
        assert_eq!(chi2_critical(1.0, 3), Err(Chi2Error::InvalidSignificance));
        assert_eq!(
            chi2_critical(f64::NAN, 3),
            Err(Chi2Error::InvalidSignificance)
        );
        assert_eq!(chi2_critical(0.05, 0), Err(Chi2Error::InvalidDof));
    }
}
