//! From trial results to surrogate responses: imputing failed trials, and SMAC's cost transforms.
//!
//! SMAC 1.x feeds a crashed trial's sentinel cost (2³¹ − 1) straight into its model (reference
//! §4); here a failed trial gets the worst observed cost, or a documented penalty above it, so the
//! surrogate only ever sees finite costs on the scale of the real ones.
//!
//! The transforms, exactly as SMAC 1.x `smac/runhistory/runhistory2epm.py` defines them:
//! - `RunHistory2EPM4LogScaledCost` (the HPO facade's, so the reference's): with min, max and the
//!   5th percentile p of the costs fitted on,
//!   lower = min − (p − min) − 1e-10; if lower == max then lower ·= 1 − 1e-10;
//!   y = ln((c − lower)/(max − lower)).  The shift keeps every fitted cost strictly above `lower`.
//!   [`LogScaledCosts`].
//! - `RunHistory2EPM4LogCost`: if any cost is ≤ 0, costs below 1e-5 are raised to 1e-5; then
//!   y = ln(c). [`log_costs`]. (SMAC 0.x used log10 here.)

use crate::{Error, Result};

/// SMAC's `MINIMAL_COST_FOR_LOG`.
pub const MINIMAL_COST_FOR_LOG: f64 = 1e-5;

/// SMAC's `VERY_SMALL_NUMBER`.
const VERY_SMALL_NUMBER: f64 = 1e-10;

/// What a failed trial (crash, time-out, non-finite cost) is scored as when fitting the surrogate.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailurePenalty {
    /// The worst successful cost so far.
    WorstObserved,
    /// worst + fraction·scale, scale = worst − best (or |worst| when all successes are equal, or 1
    /// when that is 0): strictly worse than any success, still on their scale.
    AboveWorst { fraction: f64 },
}

/// The worst (largest) finite cost among successful trials (`Some(cost)`); `None` if there is none.
pub fn worst_observed(costs: &[Option<f64>]) -> Option<f64> {
    costs
        .iter()
        .flatten()
        .copied()
        .filter(|c| c.is_finite())
        .reduce(f64::max)
}

/// Costs for the surrogate: successes as they are, failures (`None` or a non-finite cost) replaced
/// per `penalty`. `None` if no trial succeeded (nothing to impute from; propose randomly instead).
pub fn impute_failed_costs(costs: &[Option<f64>], penalty: FailurePenalty) -> Option<Vec<f64>> {
    let worst = worst_observed(costs)?;
    let fill = match penalty {
        FailurePenalty::WorstObserved => worst,
        FailurePenalty::AboveWorst { fraction } => {
            let best = costs
                .iter()
                .flatten()
                .copied()
                .filter(|c| c.is_finite())
                .reduce(f64::min)
                .unwrap_or(worst);
            let scale = if worst > best {
                worst - best
            } else if worst != 0.0 {
                worst.abs()
            } else {
                1.0
            };
            worst + fraction.max(0.0) * scale
        }
    };
    Some(
        costs
            .iter()
            .map(|c| match c {
                Some(c) if c.is_finite() => *c,
                _ => fill,
            })
            .collect(),
    )
}

/// SMAC's `RunHistory2EPM4LogCost` (see module docs, including its quirk that the 1e-5 floor
/// applies only when some cost is ≤ 0).
pub fn log_costs(costs: &[f64]) -> Vec<f64> {
    let floor = costs.iter().any(|&c| c <= 0.0);
    costs
        .iter()
        .map(|&c| {
            if floor && c < MINIMAL_COST_FOR_LOG {
                MINIMAL_COST_FOR_LOG.ln()
            } else {
                c.ln()
            }
        })
        .collect()
}

/// numpy's default (`linear`) percentile of sorted data, p in [0, 100].
fn percentile_linear(sorted: &[f64], p: f64) -> f64 {
    let pos = p / 100.0 * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let frac = pos - lo as f64;
    match sorted.get(lo + 1) {
        Some(&hi) => sorted[lo] + frac * (hi - sorted[lo]),
        None => sorted[lo],
    }
}

/// SMAC's `RunHistory2EPM4LogScaledCost`, fitted on the costs the surrogate is trained on.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LogScaledCosts {
    pub min: f64,
    pub max: f64,
    /// 5th percentile (SMAC's `scale_perc`).
    pub percentile: f64,
    /// The shifted lower end: costs map to ln((c − lower)/(max − lower)).
    pub lower: f64,
}

impl LogScaledCosts {
    pub fn fit(costs: &[f64]) -> Result<Self> {
        if costs.is_empty() {
            return Err(Error::invalid(
                "log-scaled costs",
                "costs",
                "no costs to fit",
            ));
        }
        if let Some(c) = costs.iter().find(|c| !c.is_finite()) {
            return Err(Error::invalid(
                "log-scaled costs",
                "costs",
                format!("cost {c} is not finite; impute failed trials first"),
            ));
        }
        let mut sorted = costs.to_vec();
        sorted.sort_by(f64::total_cmp);
        let (min, max) = (sorted[0], sorted[sorted.len() - 1]);
        let percentile = percentile_linear(&sorted, 5.0);
        let mut lower = min - (percentile - min) - VERY_SMALL_NUMBER;
        if lower == max {
            lower *= 1.0 - 1e-10;
        }
        // Our guard, beyond SMAC: for equal costs whose magnitude swallows both offsets (or that
        // are negative, where SMAC's ·(1 − 1e-10) moves `lower` *above* them), keep max > lower.
        if max - lower <= 0.0 {
            lower = max - (max.abs() * 1e-10).max(VERY_SMALL_NUMBER);
        }
        Ok(LogScaledCosts {
            min,
            max,
            percentile,
            lower,
        })
    }

    /// ln((c − lower)/(max − lower)). A cost at or below `lower` (possible only for costs not in
    /// the fitted set) maps to ln of the smallest positive f64 instead of NaN.
    pub fn transform(&self, cost: f64) -> f64 {
        let scaled = (cost - self.lower) / (self.max - self.lower);
        scaled.max(f64::MIN_POSITIVE).ln()
    }

    pub fn transform_all(&self, costs: &[f64]) -> Vec<f64> {
        costs.iter().map(|&c| self.transform(c)).collect()
    }

    /// Back to cost space: lower + e^y·(max − lower).
    pub fn inverse(&self, y: f64) -> f64 {
        self.lower + y.exp() * (self.max - self.lower)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_trials_get_worst_or_penalty() {
        let costs = [Some(2.0), None, Some(5.0), Some(f64::INFINITY), Some(3.0)];
        assert_eq!(worst_observed(&costs), Some(5.0));
        assert_eq!(
            impute_failed_costs(&costs, FailurePenalty::WorstObserved).unwrap(),
            vec![2.0, 5.0, 5.0, 5.0, 3.0]
        );
        // 5 + 0.1·(5 − 2).
        let v = impute_failed_costs(&costs, FailurePenalty::AboveWorst { fraction: 0.1 }).unwrap();
        assert_eq!(v, vec![2.0, 5.3, 5.0, 5.3, 3.0]);
        // All successes equal: scale |worst|; zero: scale 1.
        let v = impute_failed_costs(
            &[Some(4.0), None],
            FailurePenalty::AboveWorst { fraction: 0.5 },
        );
        assert_eq!(v.unwrap(), vec![4.0, 6.0]);
        let v = impute_failed_costs(
            &[Some(0.0), None],
            FailurePenalty::AboveWorst { fraction: 0.5 },
        );
        assert_eq!(v.unwrap(), vec![0.0, 0.5]);
        assert_eq!(
            impute_failed_costs(&[None, Some(f64::NAN)], FailurePenalty::WorstObserved),
            None
        );
    }

    #[test]
    fn log_scaled_matches_smac() {
        // numpy: perc = np.percentile([1, 2, 3, 4, 10], 5) = 1.2; lower = 1 − 0.2 − 1e-10.
        let costs = [3.0, 1.0, 10.0, 2.0, 4.0];
        let t = LogScaledCosts::fit(&costs).unwrap();
        assert!((t.percentile - 1.2).abs() < 1e-15);
        assert!((t.lower - (0.8 - 1e-10)).abs() < 1e-15);
        let y = t.transform_all(&costs);
        let want = |c: f64| ((c - t.lower) / (10.0 - t.lower)).ln();
        for (c, y) in costs.iter().zip(&y) {
            assert_eq!(*y, want(*c));
            assert!((t.inverse(*y) - c).abs() < 1e-12);
        }
        assert_eq!(y[2], 0.0, "the maximum maps to ln 1");
        assert!(y.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn log_scaled_degenerate_inputs_stay_finite() {
        for costs in [
            vec![7.0],
            vec![3.0, 3.0],
            vec![-1e9, -1e9],
            vec![1e20, 1e20],
            vec![0.0],
        ] {
            let t = LogScaledCosts::fit(&costs).unwrap();
            assert!(t.max > t.lower, "{costs:?}");
            assert!(
                t.transform_all(&costs).iter().all(|v| v.is_finite()),
                "{costs:?}"
            );
        }
        assert!(LogScaledCosts::fit(&[]).is_err());
        assert!(LogScaledCosts::fit(&[1.0, f64::NAN]).is_err());
        let t = LogScaledCosts::fit(&[1.0, 2.0]).unwrap();
        assert!(t.transform(-5.0).is_finite());
    }

    #[test]
    fn log_costs_quirk() {
        assert_eq!(log_costs(&[1e-7, 1.0]), vec![(1e-7_f64).ln(), 0.0]);
        assert_eq!(
            log_costs(&[1e-7, 0.0, 1.0]),
            vec![MINIMAL_COST_FOR_LOG.ln(), MINIMAL_COST_FOR_LOG.ln(), 0.0]
        );
    }
}
