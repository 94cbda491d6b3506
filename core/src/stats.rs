//! Summary statistics: mean, sample standard deviation and median; an experiment table's gain
//! of a method over the baseline and Welch's two-sample t-test (reference §6); and Spearman's
//! rank correlation (how well a surrogate ranks controllers).

use statrs::distribution::{ContinuousCDF, StudentsT};

pub fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Sample standard deviation (n − 1 in the denominator); 0 for one value.
pub fn std(x: &[f64]) -> f64 {
    if x.len() < 2 {
        return 0.0;
    }
    let m = mean(x);
    (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt()
}

/// NaN for no values.
pub fn median(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// numpy's `quantile(x, q)` (linear interpolation between the order statistics at (n − 1)·q);
/// NaN for no values.
pub fn quantile(x: &[f64], q: f64) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let position = (v.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let (low, high) = (position.floor() as usize, position.ceil() as usize);
    v[low] + (v[high] - v[low]) * (position - low as f64)
}

/// The quantile, or None for no values.
pub fn try_quantile(x: &[f64], q: f64) -> Option<f64> {
    (!x.is_empty()).then(|| quantile(x, q))
}

/// The median, or None for no values.
pub fn try_median(x: &[f64]) -> Option<f64> {
    (!x.is_empty()).then(|| median(x))
}

/// Gain in % `method`'s mean over `baseline`'s (lower is better, so positive is a gain).
pub fn gain_percent(baseline: f64, method: f64) -> f64 {
    100.0 * (baseline - method) / baseline
}

/// Welch's t-test of equal means without assuming equal variances: the statistic
/// t = (x̄₁ − x̄₂) / √(s₁²/n₁ + s₂²/n₂), the Welch–Satterthwaite degrees of freedom
/// ν = (s₁²/n₁ + s₂²/n₂)² / ((s₁²/n₁)²/(n₁−1) + (s₂²/n₂)²/(n₂−1)), and the two-sided p-value
/// 2·(1 − F_ν(|t|)). As in SciPy's `ttest_ind(equal_var=False)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Welch {
    pub t: f64,
    pub df: f64,
    pub p: f64,
}

/// `None` when a sample has fewer than 2 values or both have zero variance (SciPy gives NaN).
pub fn welch(a: &[f64], b: &[f64]) -> Option<Welch> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (va, vb) = (std(a).powi(2) / na, std(b).powi(2) / nb);
    let se2 = va + vb;
    if se2 <= 0.0 {
        return None;
    }
    let t = (mean(a) - mean(b)) / se2.sqrt();
    let df = se2.powi(2) / (va.powi(2) / (na - 1.0) + vb.powi(2) / (nb - 1.0));
    let dist = StudentsT::new(0.0, 1.0, df).ok()?;
    let p = (2.0 * (1.0 - dist.cdf(t.abs()))).clamp(0.0, 1.0);
    Some(Welch { t, df, p })
}

/// Ranks 1..n, ties given the mean of the ranks they span (SciPy's `rankdata`, "average").
pub fn ranks(x: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut out = vec![0.0; x.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && x[order[j + 1]] == x[order[i]] {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        for &k in &order[i..=j] {
            out[k] = rank;
        }
        i = j + 1;
    }
    out
}

/// Spearman's ρ: Pearson's correlation of the ranks (SciPy's `spearmanr`). None for fewer than
/// two pairs or when either side is constant (SciPy gives NaN).
pub fn spearman(a: &[f64], b: &[f64]) -> Option<f64> {
    assert_eq!(a.len(), b.len(), "paired samples");
    if a.len() < 2 {
        return None;
    }
    let (ra, rb) = (ranks(a), ranks(b));
    let (ma, mb) = (mean(&ra), mean(&rb));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in ra.iter().zip(&rb) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    (saa > 0.0 && sbb > 0.0).then(|| sab / (saa * sbb).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values from SciPy 1.17's `scipy.stats.ttest_ind(a, b, equal_var=False)`; the CLI test
    /// `experiment_cli` checks the same function against a live SciPy too.
    #[test]
    fn welch_matches_scipy_fixtures() {
        // (a, b, t, df, p)
        type Case = (&'static [f64], &'static [f64], f64, f64, f64);
        let cases: [Case; 3] = [
            (
                &[0.61, 0.59, 0.60, 0.62, 0.58],
                &[0.58, 0.59, 0.57, 0.60, 0.59],
                1.6059101370939322,
                7.274559193954661,
                0.1507126273797048,
            ),
            (
                &[12.9, 13.1, 12.8, 13.4],
                &[12.7, 12.6, 12.9, 12.75, 12.8],
                2.1213203435596353,
                3.8592964824120677,
                0.10370667315118848,
            ),
            (
                &[1.0, 2.0],
                &[1.5, 2.5, 3.5],
                -1.3093073414159544,
                2.8823529411764697,
                0.28502284001427447,
            ),
        ];
        for (a, b, t, df, p) in cases {
            let w = welch(a, b).unwrap();
            assert!((w.t - t).abs() < 1e-9, "t {} vs {t}", w.t);
            assert!((w.df - df).abs() < 1e-9, "df {} vs {df}", w.df);
            assert!((w.p - p).abs() < 1e-9, "p {} vs {p}", w.p);
        }
        assert!(welch(&[1.0, 1.0], &[1.0, 1.0]).is_none());
        assert!(welch(&[1.0], &[1.0, 2.0]).is_none());
    }

    /// Values from SciPy 1.17's `scipy.stats.spearmanr(a, b).statistic`.
    #[test]
    fn spearman_matches_scipy_fixtures() {
        type Case = (&'static [f64], &'static [f64], f64);
        let cases: [Case; 3] = [
            (
                &[10.0, 10.0, 2.4, 3.1, 10.0, 2.9, 5.0],
                &[10.0, 9.5, 2.45, 4.0, 10.0, 2.5, 3.3],
                0.9349469900084572,
            ),
            (
                &[1.0, 2.0, 3.0, 4.0, 5.0],
                &[5.0, 6.0, 7.0, 8.0, 7.0],
                0.8207826816681233,
            ),
            (&[3.0, 1.0, 2.0], &[1.0, 2.0, 3.0], -0.5),
        ];
        for (a, b, rho) in cases {
            let r = spearman(a, b).unwrap();
            assert!((r - rho).abs() < 1e-12, "{r} vs {rho}");
        }
        assert_eq!(ranks(&[2.0, 1.0, 2.0, 0.5]), vec![3.5, 2.0, 3.5, 1.0]);
        assert_eq!(spearman(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]), None);
        assert_eq!(spearman(&[1.0], &[1.0]), None);
    }

    #[test]
    fn summaries() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!((std(&[1.0, 2.0, 3.0]) - 1.0).abs() < 1e-12);
        assert_eq!(gain_percent(2.0, 1.5), 25.0);
    }
}
