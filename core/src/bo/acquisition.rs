//! Acquisition functions for minimisation: expected improvement (EI) and SMAC's "LogEI", the
//! expected improvement in cost space when the surrogate models log costs.
//!
//! Both come in a linear form (what SMAC computes and maximises) and an `ln_` form that stays
//! finite and ordered far from the incumbent, where the linear value underflows to 0.
//!
//! Edge cases, chosen so that a maximiser never sees NaN from finite inputs:
//! - σ = 0 (or σ so small that z overflows): the limit of the formula, max(η − μ − ξ, 0) for EI and
//!   max(e^{η−ξ} − e^μ, 0) for LogEI. (SMAC returns 0 there; the limit is the honest value.)
//! - |z| large: tails evaluated through Mills' ratio (`normal::mills_lower`), never Φ − Φ.
//! - Negative variances (rounding) are treated as 0. NaN inputs give NaN.

use super::normal::{cdf, ln_cdf, ln_mills_lower, ln_pdf, mills_lower, pdf};

/// Which acquisition function to maximise. `xi` is the exploration offset ξ ≥ 0 (SMAC's `par`,
/// default 0).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Acquisition {
    /// Expected improvement on the modelled quantity; `eta` is the best value in that space.
    Ei { xi: f64 },
    /// SMAC's LogEI: the model predicts log costs, `eta` is the best *log* cost, and the value is
    /// the expected improvement of the cost itself (a log-normal predictive distribution).
    LogEi { xi: f64 },
}

impl Default for Acquisition {
    /// SMAC 1.x's HPO facade: LogEI with ξ = 0.
    fn default() -> Self {
        Acquisition::LogEi { xi: 0.0 }
    }
}

impl Acquisition {
    /// The acquisition value for a predictive mean and variance, given the incumbent value `eta`.
    pub fn value(&self, mean: f64, var: f64, eta: f64) -> f64 {
        match *self {
            Acquisition::Ei { xi } => expected_improvement(mean, var, eta, xi),
            Acquisition::LogEi { xi } => lognormal_expected_improvement(mean, var, eta, xi),
        }
    }

    /// ln of [`Acquisition::value`]; −∞ exactly where the value is 0.
    pub fn ln_value(&self, mean: f64, var: f64, eta: f64) -> f64 {
        match *self {
            Acquisition::Ei { xi } => ln_expected_improvement(mean, var, eta, xi),
            Acquisition::LogEi { xi } => ln_lognormal_expected_improvement(mean, var, eta, xi),
        }
    }

    /// [`Acquisition::value`] over a batch of predictions.
    pub fn values(&self, means: &[f64], vars: &[f64], eta: f64) -> Vec<f64> {
        assert_eq!(
            means.len(),
            vars.len(),
            "means and variances differ in length"
        );
        means
            .iter()
            .zip(vars)
            .map(|(&m, &v)| self.value(m, v, eta))
            .collect()
    }
}

/// τ(z) = zΦ(z) + φ(z), the EI of a unit-variance prediction; τ > 0 for all finite z.
fn tau(z: f64) -> f64 {
    if z >= -1.0 {
        z * cdf(z) + pdf(z)
    } else {
        pdf(z) * tau_tail_factor(z)
    }
}

/// ln τ(z).
fn ln_tau(z: f64) -> f64 {
    if z >= -1.0 {
        tau(z).ln()
    } else {
        ln_pdf(z) + tau_tail_factor(z).ln()
    }
}

/// For z < −1: τ(z)/φ(z) = 1 + z·r(z) with r Mills' ratio. Past |z| = 10 the difference loses
/// more than two digits, so use its asymptotic series 1/t² − 3/t⁴ + 15/t⁶ − … (t = −z; A&S 26.2.12),
/// summed until the terms stop shrinking.
fn tau_tail_factor(z: f64) -> f64 {
    let t = -z;
    if t <= 10.0 {
        return 1.0 + z * mills_lower(z);
    }
    let inv_t2 = 1.0 / (t * t);
    let mut term = inv_t2;
    let mut sum = 0.0;
    let mut k = 1.0;
    loop {
        sum += term;
        let next = -term * (2.0 * k + 1.0) * inv_t2;
        if next.abs() >= term.abs() || next.abs() < 1e-17 * sum.abs() {
            return sum + next;
        }
        term = next;
        k += 1.0;
    }
}

/// Expected improvement for minimisation (Jones, Schonlau & Welch 1998, eq. 15, with the ξ offset
/// of Lizotte 2008): EI = (η − μ − ξ)Φ(z) + σφ(z) = σ·τ(z), z = (η − μ − ξ)/σ.
pub fn expected_improvement(mean: f64, var: f64, eta: f64, xi: f64) -> f64 {
    let d = eta - mean - xi;
    if d.is_nan() || var.is_nan() {
        return f64::NAN;
    }
    let sigma = var.max(0.0).sqrt();
    let z = d / sigma;
    if sigma == 0.0 || !z.is_finite() {
        return d.max(0.0); // the σ → 0 limit
    }
    sigma * tau(z)
}

/// ln of [`expected_improvement`]: ln σ + ln τ(z), finite wherever σ > 0.
pub fn ln_expected_improvement(mean: f64, var: f64, eta: f64, xi: f64) -> f64 {
    let d = eta - mean - xi;
    let sigma = var.max(0.0).sqrt();
    let z = d / sigma;
    if d.is_nan() || var.is_nan() || sigma == 0.0 || !z.is_finite() {
        return expected_improvement(mean, var, eta, xi).ln();
    }
    sigma.ln() + ln_tau(z)
}

/// SMAC's LogEI (Hutter, Hoos, Leyton-Brown & Murphy 2009, "An experimental investigation of
/// model-based parameter optimisation", the closed form of E\[I_exp\]): with the model predicting
/// log cost Y ~ N(μ, σ²) and f = η − ξ the best log cost,
///
///   E[max(e^f − e^Y, 0)] = e^f Φ(v) − e^{μ + σ²/2} Φ(v − σ),   v = (f − μ)/σ.
///
/// Evaluated without forming e^{σ²/2}: since e^{μ+σ²/2}Φ(v−σ) = e^f φ(v) r(v−σ) (r = Φ/φ),
/// EI = e^f g with g = Φ(v) − φ(v) r(v − σ):
/// - v ≤ 0: g = φ(v)(r(v) − r(v − σ)), both ratios bounded;
/// - v > 0: g = −expm1(X) − Φ(−v), X = ln φ(v) + ln r(v − σ) < 0.
pub fn lognormal_expected_improvement(mean: f64, var: f64, eta: f64, xi: f64) -> f64 {
    match lognormal_parts(mean, var, eta, xi) {
        LogNormalEi::Limit(value) => value,
        LogNormalEi::Tail { f, ln_phi_v, rdiff } => (f + ln_phi_v).exp() * rdiff,
        LogNormalEi::Body { f, g, .. } => f.exp() * g,
    }
}

/// ln of [`lognormal_expected_improvement`].
pub fn ln_lognormal_expected_improvement(mean: f64, var: f64, eta: f64, xi: f64) -> f64 {
    match lognormal_parts(mean, var, eta, xi) {
        LogNormalEi::Limit(value) => value.ln(),
        LogNormalEi::Tail { f, ln_phi_v, rdiff } => f + ln_phi_v + rdiff.ln(),
        LogNormalEi::Body { f, ln_g, .. } => f + ln_g,
    }
}

enum LogNormalEi {
    Limit(f64),
    /// EI = exp(f + ln φ(v)) · rdiff.
    Tail {
        f: f64,
        ln_phi_v: f64,
        rdiff: f64,
    },
    /// EI = exp(f) · g.
    Body {
        f: f64,
        g: f64,
        ln_g: f64,
    },
}

fn lognormal_parts(mean: f64, var: f64, eta: f64, xi: f64) -> LogNormalEi {
    let f = eta - xi;
    if f.is_nan() || mean.is_nan() || var.is_nan() {
        return LogNormalEi::Limit(f64::NAN);
    }
    let sigma = var.max(0.0).sqrt();
    let v = (f - mean) / sigma;
    if sigma == 0.0 || !v.is_finite() {
        // σ → 0: the cost is e^μ for sure; improvement e^f − e^μ = e^f·(−expm1(μ − f)).
        let value = if mean < f {
            f.exp() * -(mean - f).exp_m1()
        } else {
            0.0
        };
        return LogNormalEi::Limit(value);
    }
    if v <= 0.0 {
        let rdiff = (mills_lower(v) - mills_lower(v - sigma)).max(0.0);
        LogNormalEi::Tail {
            f,
            ln_phi_v: ln_pdf(v),
            rdiff,
        }
    } else {
        let w = v - sigma;
        // For w > 0, ln φ(v) + ln r(w) = ln Φ(w) − σ(v − σ/2), which avoids squaring v and w.
        let x = if w > 0.0 {
            ln_cdf(w) - sigma * (v - 0.5 * sigma)
        } else {
            ln_pdf(v) + ln_mills_lower(w)
        };
        let g = (-x.exp_m1() - cdf(-v)).max(0.0);
        // ln g = ln(1 − (e^X + Φ(−v))): via ln_1p when g is near 1, where ln(g) loses digits.
        let shortfall = x.exp() + cdf(-v);
        let ln_g = if shortfall < 0.5 {
            (-shortfall).ln_1p()
        } else {
            g.ln()
        };
        LogNormalEi::Body { f, g, ln_g }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-300)
    }

    /// Hand computations with Φ(1) = 0.841344746068543, φ(1) = 0.241970724519143,
    /// Φ(−0.5) = 0.308537538725987, φ(0.5) = 0.3520653267643 (tables; mpmath to 15 digits).
    #[test]
    fn ei_hand_values() {
        // μ = 0, σ = 1, η = 0: EI = φ(0) = 1/√(2π).
        assert!(close(
            expected_improvement(0.0, 1.0, 0.0, 0.0),
            0.398_942_280_401_432_7,
            1e-14
        ));
        // η − μ = 1, σ = 1: EI = Φ(1) + φ(1).
        assert!(close(
            expected_improvement(0.0, 1.0, 1.0, 0.0),
            0.841_344_746_068_543 + 0.241_970_724_519_143,
            1e-13
        ));
        // μ = 1, σ = 2, η = 0: z = −0.5, EI = −Φ(−0.5) + 2φ(0.5).
        assert!(close(
            expected_improvement(1.0, 4.0, 0.0, 0.0),
            -0.308_537_538_725_987 + 2.0 * 0.3520653267643,
            1e-13
        ));
        // ξ shifts η: EI(μ=0, η=1, ξ=1) = EI(μ=0, η=0).
        assert_eq!(
            expected_improvement(0.0, 1.0, 1.0, 1.0),
            expected_improvement(0.0, 1.0, 0.0, 0.0)
        );
    }

    #[test]
    fn ei_limits_and_tails() {
        // σ → 0: max(η − μ, 0).
        assert_eq!(expected_improvement(0.0, 0.0, 2.0, 0.0), 2.0);
        assert_eq!(expected_improvement(3.0, 0.0, 2.0, 0.0), 0.0);
        assert_eq!(expected_improvement(0.0, 1e-320, 2.0, 0.0), 2.0);
        assert_eq!(expected_improvement(0.0, -1e-18, 2.0, 0.0), 2.0);
        // z = −40, where φ(z) underflows: ln EI from mpmath.
        let ln = ln_expected_improvement(40.0, 1.0, 0.0, 0.0);
        assert!(close(ln, -808.298_568_356_62, 1e-13), "{ln}");
        assert_eq!(expected_improvement(40.0, 1.0, 0.0, 0.0), 0.0);
        // Large positive z: EI ≈ η − μ.
        assert!(close(expected_improvement(-1e6, 1.0, 0.0, 0.0), 1e6, 1e-15));
        for z in [-1e8, -1e3, -50.0, -10.5, -10.0, -9.9, -1.0, 0.0, 1.0, 1e3] {
            let v = expected_improvement(-z, 1.0, 0.0, 0.0);
            assert!(v >= 0.0 && !v.is_nan(), "z = {z}: {v}");
            assert!(
                ln_expected_improvement(-z, 1.0, 0.0, 0.0).is_finite(),
                "ln at z = {z}"
            );
        }
    }

    #[test]
    fn ei_tail_series_is_continuous() {
        let a = ln_tau(-10.0);
        let b = ln_tau(-10.000_000_001);
        assert!((a - b).abs() < 1e-7, "{a} vs {b}");
    }

    #[test]
    fn ei_is_monotone() {
        // Decreasing in μ, increasing in σ and in η.
        let mut prev = f64::INFINITY;
        for i in 0..200 {
            let mu = -5.0 + 0.1 * f64::from(i);
            let v = expected_improvement(mu, 0.49, 0.0, 0.0);
            assert!(v <= prev, "mu {mu}");
            prev = v;
        }
        let mut prev = 0.0;
        for i in 1..200 {
            let s = 0.05 * f64::from(i);
            let v = expected_improvement(1.0, s * s, 0.0, 0.0);
            assert!(v >= prev, "sigma {s}");
            prev = v;
        }
    }

    /// mpmath, 50 digits, of e^f Φ(v) − e^{μ+σ²/2} Φ(v − σ).
    #[test]
    fn lognormal_ei_hand_values() {
        // μ = 0, σ = 1, η = 0: Φ(0) − e^{1/2}Φ(−1) = 0.5 − 1.6487212707·0.1586552539.
        let want = 0.5 - 0.5_f64.exp() * 0.158_655_253_931_457_05;
        assert!(close(
            lognormal_expected_improvement(0.0, 1.0, 0.0, 0.0),
            want,
            1e-13
        ));
        // μ = 1, σ = 0.5, η = 0.2 (v = −1.6, the tail branch).
        let v = lognormal_expected_improvement(1.0, 0.25, 0.2, 0.0);
        assert!(close(v, 0.011_905_716_813_318_538, 1e-12), "{v}");
        // μ = −1, σ = 0.3, η = 0 (v = 10/3, the body branch).
        let v = lognormal_expected_improvement(-1.0, 0.09, 0.0, 0.0);
        assert!(close(v, 0.6152241643586274, 1e-12), "{v}");
        // Far tail (v = −60), where the linear value underflows.
        let ln = ln_lognormal_expected_improvement(6.0, 0.01, 0.0, 0.0);
        assert!(close(ln, -1_811.412_709_171_460_4, 1e-12), "{ln}");
    }

    #[test]
    fn lognormal_ei_limits() {
        // σ → 0: e^f − e^μ when μ < f.
        let v = lognormal_expected_improvement(0.0, 0.0, 1.0, 0.0);
        assert!(close(v, 1.0_f64.exp() - 1.0, 1e-15));
        assert_eq!(lognormal_expected_improvement(1.0, 0.0, 0.0, 0.0), 0.0);
        // Tiny σ approaches the limit continuously.
        let v = lognormal_expected_improvement(0.0, 1e-20, 1.0, 0.0);
        assert!(close(v, 1.0_f64.exp() - 1.0, 1e-9), "{v}");
        // Huge σ: no overflow from e^{σ²/2}; bounded by e^f.
        for s in [10.0, 1e3, 1e10, 1e100] {
            let v = lognormal_expected_improvement(0.0, s * s, 0.0, 0.0);
            assert!(v.is_finite() && (0.0..=1.0).contains(&v), "σ {s}: {v}");
        }
        for v in [-1e9, -30.0, -1.0, 0.0, 1e-9, 1.0, 30.0, 1e9] {
            let x = lognormal_expected_improvement(-v * 0.1, 0.01, 0.0, 0.0);
            assert!(x >= 0.0 && !x.is_nan(), "v {v}: {x}");
        }
    }

    #[test]
    fn lognormal_ei_is_monotone() {
        let mut prev = f64::INFINITY;
        for i in 0..300 {
            let mu = -6.0 + 0.04 * f64::from(i);
            let v = lognormal_expected_improvement(mu, 0.25, 0.0, 0.0);
            assert!(v <= prev * (1.0 + 1e-12), "mu {mu}: {v} > {prev}");
            prev = v;
        }
        let mut prev = 0.0;
        for i in 1..300 {
            let s = 0.01 * f64::from(i);
            let v = lognormal_expected_improvement(0.5, s * s, 0.0, 0.0);
            assert!(v >= prev * (1.0 - 1e-12), "sigma {s}: {v} < {prev}");
            prev = v;
        }
        // The ln form is monotone deep in the tail, where the linear one is 0.
        let mut prev = f64::INFINITY;
        for i in 0..100 {
            let mu = 5.0 + 0.5 * f64::from(i);
            let v = ln_lognormal_expected_improvement(mu, 0.01, 0.0, 0.0);
            assert!(v.is_finite() && v < prev, "mu {mu}");
            prev = v;
        }
    }

    #[test]
    fn acquisition_enum_dispatches() {
        let a = Acquisition::Ei { xi: 0.0 };
        assert_eq!(
            a.values(&[0.0, 1.0], &[1.0, 1.0], 0.0),
            vec![
                expected_improvement(0.0, 1.0, 0.0, 0.0),
                expected_improvement(1.0, 1.0, 0.0, 0.0)
            ]
        );
        assert_eq!(Acquisition::default(), Acquisition::LogEi { xi: 0.0 });
    }
}
