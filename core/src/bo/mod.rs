//! Bayesian optimisation: surrogates, acquisition functions, initial designs.
//!
//! Everything here works on *encoded* configurations: rows of `f64`, one column per
//! hyperparameter, as ConfigSpace's vector form — numeric values scaled to [0, 1], categorical
//! values as the choice index 0..k−1, NaN for an inactive (conditioned-out) hyperparameter. The
//! configuration-space module maps between these rows and configurations.
//!
//! - [`Surrogate`], [`RandomForest`]: SMAC-style random forest (see [`forest`] for what matches
//!   pyrfr and what does not).
//! - [`Acquisition`]: EI and SMAC's LogEI, numerically safe; see [`acquisition`].
//! - [`sobol_points`], [`random_points`]: initial designs in [0, 1)^d.
//! - [`impute_failed_costs`], [`LogScaledCosts`], [`log_costs`]: turning trial results into the
//!   responses the surrogate is fitted on.
//!
//! How SMAC 1.x's HPO facade (the reference) chains these, for the optimiser: costs of successful
//! trials → `RunHistory2EPM4LogScaledCost` ([`LogScaledCosts`]) → forest with `log_y` (the
//! [`ForestOptions`] default) → LogEI with η = the transformed cost of the incumbent (SMAC 1.x uses
//! the forest's lowest predicted mean over evaluated configurations, `predict_x_best`).

pub mod acquisition;
pub mod costs;
pub mod design;
pub mod forest;
pub mod normal;
pub mod optimizer;
pub mod run_dir;

pub use acquisition::{
    expected_improvement, ln_expected_improvement, ln_lognormal_expected_improvement,
    lognormal_expected_improvement, Acquisition,
};
pub use costs::{
    impute_failed_costs, log_costs, worst_observed, FailurePenalty, LogScaledCosts,
    MINIMAL_COST_FOR_LOG,
};
pub use design::{random_points, sobol_points, MAX_SOBOL_POINTS};
pub use forest::{FeatureKind, ForestOptions, RandomForest, SplitThreshold, VERY_SMALL_NUMBER};

use crate::{Error, Result};

/// A borrowed matrix of encoded rows: nested vectors or one flat row-major buffer (cheaper for
/// the ~10⁴ candidate rows an acquisition maximiser scores at once).
#[derive(Clone, Copy, Debug)]
pub enum Rows<'a> {
    Nested(&'a [Vec<f64>]),
    Flat { data: &'a [f64], n_cols: usize },
}

impl<'a> Rows<'a> {
    /// A flat row-major matrix of `data.len() / n_cols` rows.
    pub fn flat(data: &'a [f64], n_cols: usize) -> Result<Self> {
        if data.len().checked_rem(n_cols) != Some(0) {
            return Err(Error::invalid(
                "rows",
                "n_cols",
                format!("{} values do not form rows of {n_cols}", data.len()),
            ));
        }
        Ok(Rows::Flat { data, n_cols })
    }

    pub fn len(&self) -> usize {
        match *self {
            Rows::Nested(rows) => rows.len(),
            Rows::Flat { data, n_cols } => data.len() / n_cols,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row `i`; panics when out of range, like slice indexing.
    #[inline]
    pub fn row(&self, i: usize) -> &'a [f64] {
        match *self {
            Rows::Nested(rows) => &rows[i],
            Rows::Flat { data, n_cols } => &data[i * n_cols..(i + 1) * n_cols],
        }
    }
}

impl<'a> From<&'a [Vec<f64>]> for Rows<'a> {
    fn from(rows: &'a [Vec<f64>]) -> Self {
        Rows::Nested(rows)
    }
}

impl<'a> From<&'a Vec<Vec<f64>>> for Rows<'a> {
    fn from(rows: &'a Vec<Vec<f64>>) -> Self {
        Rows::Nested(rows)
    }
}

/// A regression model with predictive uncertainty, fitted on encoded rows.
pub trait Surrogate {
    /// (Re)fits on rows `x` and finite responses `y` (one per row).
    fn fit(&mut self, x: Rows<'_>, y: &[f64]) -> Result<()>;

    /// Predictive means and variances (variances > 0), one per row.
    fn predict(&self, x: Rows<'_>) -> Result<(Vec<f64>, Vec<f64>)>;
}
