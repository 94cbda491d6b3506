//! The standard normal density, distribution and log-distribution, plus the complementary error
//! function and its scaled form `erfcx(x) = exp(x²)·erfc(x)`.
//!
//! Written here rather than taken from `statrs` because the acquisition functions need the
//! *scaled* tail (`erfcx`, Mills' ratio) to stay finite and accurate where `Φ(z)` itself underflows
//! (z < −38); `statrs` offers only `erfc`, and it would pull in a linear-algebra stack for two
//! functions. Accuracy, checked against mpmath in the tests: relative error below 1e-14.

use std::f64::consts::{FRAC_1_SQRT_2, PI};

/// 1/√π.
const FRAC_1_SQRT_PI: f64 = 0.564_189_583_547_756_3;
/// ln √(2π).
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;
/// Below this, erf comes from its Taylor series; above, erfcx from its continued fraction. The
/// series is accurate to ~1e-15 up to 1.5 and the fraction needs at most ~90 terms from 1.5 on.
const SERIES_LIMIT: f64 = 1.5;

/// erf(x) = (2/√π)·e^{−x²}·Σ_{n≥0} 2ⁿ x^{2n+1}/(2n+1)!! (Abramowitz & Stegun 7.1.6): all terms are
/// positive, so there is no cancellation. Returns the sum S, so that erf(x) = 2/√π·e^{−x²}·S.
fn erf_series_sum(x: f64) -> f64 {
    let x2 = x * x;
    let mut term = x;
    let mut sum = x;
    let mut n = 0.0;
    loop {
        term *= 2.0 * x2 / (2.0 * n + 3.0);
        sum += term;
        n += 1.0;
        if term <= 1e-17 * sum {
            return sum;
        }
    }
}

/// erfcx(x) for x ≥ SERIES_LIMIT by the continued fraction (A&S 7.1.14)
/// √π·erfcx(x) = 1/(x + (1/2)/(x + (2/2)/(x + (3/2)/(x + …)))), evaluated by modified Lentz.
fn erfcx_continued_fraction(x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let mut f = x;
    let mut c = f;
    let mut d = 0.0;
    for n in 1..2000 {
        let a = f64::from(n) * 0.5;
        d = x + a * d;
        if d == 0.0 {
            d = TINY;
        }
        c = x + a / c;
        if c == 0.0 {
            c = TINY;
        }
        d = 1.0 / d;
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() < 1e-16 {
            break;
        }
    }
    FRAC_1_SQRT_PI / f
}

/// The scaled complementary error function exp(x²)·erfc(x); finite for all x ≥ −26.
pub fn erfcx(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        // erfc(−x) = 2 − erfc(x)  ⇒  erfcx(x) = 2e^{x²} − erfcx(−x).
        return 2.0 * (x * x).exp() - erfcx(-x);
    }
    if x == f64::INFINITY {
        return 0.0;
    }
    if x > 1e8 {
        // Leading asymptotic term; the next one is relatively 1/(2x²) < 1e-16.
        return FRAC_1_SQRT_PI / x;
    }
    if x < SERIES_LIMIT {
        // e^{x²}(1 − erf x) = e^{x²} − (2/√π)·S.
        (x * x).exp() - 2.0 * FRAC_1_SQRT_PI * erf_series_sum(x)
    } else {
        erfcx_continued_fraction(x)
    }
}

/// The complementary error function erfc(x) = 1 − erf(x).
pub fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    if x < SERIES_LIMIT {
        1.0 - 2.0 * FRAC_1_SQRT_PI * (-x * x).exp() * erf_series_sum(x)
    } else if x > 27.3 {
        0.0 // below the smallest subnormal
    } else {
        erfcx(x) * (-x * x).exp()
    }
}

/// Standard normal density φ(z).
pub fn pdf(z: f64) -> f64 {
    ln_pdf(z).exp()
}

/// ln φ(z) = −z²/2 − ln √(2π).
pub fn ln_pdf(z: f64) -> f64 {
    -0.5 * z * z - LN_SQRT_2PI
}

/// Standard normal distribution Φ(z) = erfc(−z/√2)/2.
pub fn cdf(z: f64) -> f64 {
    0.5 * erfc(-z * FRAC_1_SQRT_2)
}

/// ln Φ(z), accurate in both tails (finite down to z ≈ −1e154).
pub fn ln_cdf(z: f64) -> f64 {
    if z.is_nan() {
        return f64::NAN;
    }
    if z < -1.0 {
        // Φ(z) = erfcx(w)·e^{−w²}/2 with w = −z/√2 > 0.
        let w = -z * FRAC_1_SQRT_2;
        (0.5 * erfcx(w)).ln() - w * w
    } else {
        // ln(1 − Φ(−z)) keeps precision where Φ(z) ≈ 1.
        (-cdf(-z)).ln_1p()
    }
}

/// Mills' ratio of the lower tail, r(t) = Φ(t)/φ(t), for t ≤ 0: r(t) = √(π/2)·erfcx(−t/√2).
/// Bounded (r(0) = √(π/2), r(t) ≈ 1/|t| as t → −∞), so usable where Φ and φ both underflow.
pub fn mills_lower(t: f64) -> f64 {
    debug_assert!(t <= 0.0 || t.is_nan());
    (0.5 * PI).sqrt() * erfcx(-t * FRAC_1_SQRT_2)
}

/// ln r(t) for any t: ln Φ(t) − ln φ(t), via erfcx where t ≤ 0.
pub fn ln_mills_lower(t: f64) -> f64 {
    if t <= 0.0 {
        mills_lower(t).ln()
    } else {
        ln_cdf(t) - ln_pdf(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    // Reference values from mpmath at 40 digits.
    #[test]
    fn erfc_matches_mpmath() {
        let cases = [
            (0.0, 1.0),
            (0.1, 0.887537083981715),
            (0.5, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_13),
            (1.5, 0.033_894_853_524_689_27),
            (2.0, 0.004_677_734_981_047_266),
            (3.0, 2.209_049_699_858_544e-5),
            (5.0, 1.537_459_794_428_035e-12),
            (10.0, 2.088487583762545e-45),
            (26.0, 5.663_192_408_856_143e-296),
            (-1.0, 1.842_700_792_949_715),
        ];
        for (x, want) in cases {
            assert!(
                rel(erfc(x), want) < 1e-14,
                "erfc({x}) = {} want {want}",
                erfc(x)
            );
        }
    }

    #[test]
    fn erfcx_matches_mpmath() {
        let cases = [
            (0.0, 1.0),
            (0.7, 0.525930337349441),
            (1.49, 0.3232292938008238),
            (1.51, 0.319_956_769_583_332_84),
            (4.0, 0.136_999_457_625_061_39),
            (30.0, 0.018_795_888_861_416_75),
            (1e4, 5.641_895_807_268_084e-5),
            (-0.5, 1.952_360_489_182_557),
        ];
        for (x, want) in cases {
            assert!(
                rel(erfcx(x), want) < 1e-14,
                "erfcx({x}) = {} want {want}",
                erfcx(x)
            );
        }
    }

    #[test]
    fn cdf_and_ln_cdf_match_mpmath() {
        let cases = [
            (-1.0, 0.158_655_253_931_457_05),
            (-3.0, 0.001_349_898_031_630_094_5),
            (1.96, 0.975_002_104_851_779_6),
            (0.0, 0.5),
        ];
        for (z, want) in cases {
            assert!(rel(cdf(z), want) < 1e-14, "cdf({z})");
            assert!(rel(ln_cdf(z), want.ln()) < 1e-14, "ln_cdf({z})");
        }
        // Deep tail: Φ(−40) underflows nowhere in log space.
        assert!(rel(ln_cdf(-40.0), -804.608_442_013_753_8) < 1e-14);
        assert!(rel(ln_cdf(8.0), -6.220_960_574_271_786e-16) < 1e-12);
    }

    #[test]
    fn mills_ratio_tail() {
        // r(t) ≈ 1/|t| − 1/|t|³ + 3/|t|⁵ for large |t|.
        let r = mills_lower(-1e3);
        assert!(rel(r, 1e-3 - 1e-9 + 3e-15) < 1e-14, "{r}");
        assert!(rel(ln_mills_lower(-2.0), (cdf(-2.0) / pdf(-2.0)).ln()) < 1e-14);
        assert!(rel(ln_mills_lower(2.0), (cdf(2.0) / pdf(2.0)).ln()) < 1e-14);
    }
}
