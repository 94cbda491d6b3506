//! The experiment's tables (`results.json`, `table.md`): per dataset and method the mean ± std
//! of the test RMSE over seeds, the gain over the baseline with Welch's p-value, the median
//! best-so-far curve, and the control table. A failed cell is counted and listed with its
//! reason, never dropped from a row silently.

use super::run::{CellResult, CellStatus, ControlResult};
use super::spec::{ExperimentSpec, MethodKind};
use crate::stats::{gain_percent, mean, median, std, welch};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub name: String,
    pub note: String,
    pub baseline: Option<String>,
    /// What control methods are compared with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control_baseline: Option<String>,
    pub alpha: f64,
    pub cells_done: usize,
    pub cells_total: usize,
    pub rows: Vec<Row>,
    pub control: Vec<ControlRow>,
}

/// Seeds that failed, with their reasons.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    pub seed: u64,
    pub reason: String,
}

/// What a row's values are.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// A model method's incumbent on the test set.
    #[default]
    TestRmse,
    /// A control method's incumbent controller on the true dynamics.
    TaskScore,
}

impl Metric {
    pub fn label(self) -> &'static str {
        match self {
            Metric::TestRmse => "test RMSE",
            Metric::TaskScore => "task score",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub dataset: String,
    pub method: String,
    #[serde(default)]
    pub metric: Metric,
    /// Seeds with a value.
    pub seeds: Vec<u64>,
    /// The test RMSE or task score of each seed in `seeds`.
    #[serde(alias = "test_rmse")]
    pub values: Vec<f64>,
    pub failed: Vec<Failure>,
    pub mean: Option<f64>,
    pub std: Option<f64>,
    /// Over the baseline's mean, in % (positive: lower than the baseline's).
    pub gain_percent: Option<f64>,
    /// Welch's two-sided p-value against the baseline.
    pub p_value: Option<f64>,
    pub significant: Option<bool>,
    /// Median over seeds of the best validation RMSE so far (a control method: the incumbent's
    /// task score), by trial.
    pub median_curve: Vec<Option<f64>>,
    /// Each seed's curve.
    pub curves: Vec<Vec<Option<f64>>>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlRow {
    pub dataset: String,
    pub benchmark: String,
    pub method: String,
    pub seeds: Vec<u64>,
    pub scores: Vec<f64>,
    pub failed: Vec<Failure>,
    pub mean: Option<f64>,
    pub std: Option<f64>,
}

pub fn summarise(spec: &ExperimentSpec, cells: &[(CellResult, Option<ControlResult>)]) -> Summary {
    let baseline = spec.baseline().map(str::to_string);
    let mut rows = Vec::new();
    let mut control = Vec::new();
    for d in &spec.datasets {
        for m in spec.methods_of(d) {
            let here: Vec<&(CellResult, Option<ControlResult>)> = cells
                .iter()
                .filter(|(c, _)| c.dataset == d.name() && c.method == m.name)
                .collect();
            let metric = match m.kind {
                MethodKind::Model => Metric::TestRmse,
                MethodKind::Control => Metric::TaskScore,
            };
            let mut row = Row {
                dataset: d.name().to_string(),
                method: m.name.clone(),
                metric,
                seeds: Vec::new(),
                values: Vec::new(),
                failed: Vec::new(),
                mean: None,
                std: None,
                gain_percent: None,
                p_value: None,
                significant: None,
                median_curve: Vec::new(),
                curves: Vec::new(),
            };
            for (c, _) in &here {
                let value = match metric {
                    Metric::TestRmse => c.test_rmse,
                    Metric::TaskScore => c.task_score,
                };
                match (c.status, value) {
                    (CellStatus::Done, Some(r)) => {
                        row.seeds.push(c.seed);
                        row.values.push(r);
                    }
                    _ => row.failed.push(Failure {
                        seed: c.seed,
                        reason: c.reason.clone(),
                    }),
                }
                if !c.curve.is_empty() {
                    row.curves.push(c.curve.clone());
                }
            }
            if !row.values.is_empty() {
                row.mean = Some(mean(&row.values));
                row.std = Some(std(&row.values));
            }
            row.median_curve = median_curve(&row.curves);
            rows.push(row);
            let mut crow = ControlRow {
                dataset: d.name().to_string(),
                benchmark: String::new(),
                method: m.name.clone(),
                seeds: Vec::new(),
                scores: Vec::new(),
                failed: Vec::new(),
                mean: None,
                std: None,
            };
            for (c, r) in &here {
                let Some(r) = r else { continue };
                crow.benchmark = r.benchmark.clone();
                match (r.status, r.score) {
                    (CellStatus::Done, Some(s)) => {
                        crow.seeds.push(c.seed);
                        crow.scores.push(s);
                    }
                    _ => crow.failed.push(Failure {
                        seed: c.seed,
                        reason: r.reason.clone(),
                    }),
                }
            }
            if !crow.scores.is_empty() {
                crow.mean = Some(mean(&crow.scores));
                crow.std = Some(std(&crow.scores));
            }
            if !crow.benchmark.is_empty() {
                control.push(crow);
            }
        }
    }
    let control_baseline = spec.control_baseline().map(str::to_string);
    for (b, metric) in [
        (&baseline, Metric::TestRmse),
        (&control_baseline, Metric::TaskScore),
    ] {
        let Some(b) = b else { continue };
        let base: Vec<(String, Vec<f64>, Option<f64>)> = rows
            .iter()
            .filter(|r| &r.method == b)
            .map(|r| (r.dataset.clone(), r.values.clone(), r.mean))
            .collect();
        for row in rows
            .iter_mut()
            .filter(|r| &r.method != b && r.metric == metric)
        {
            let Some((_, values, Some(bm))) = base.iter().find(|(d, _, _)| *d == row.dataset)
            else {
                continue;
            };
            if let Some(m) = row.mean {
                row.gain_percent = Some(gain_percent(*bm, m));
            }
            if let Some(w) = welch(values, &row.values) {
                row.p_value = Some(w.p);
                row.significant = Some(w.p < spec.alpha);
            }
        }
    }
    let cells_total = spec.cells().len();
    Summary {
        name: spec.name.clone(),
        note: spec.note.clone(),
        baseline,
        control_baseline,
        alpha: spec.alpha,
        cells_done: cells.len(),
        cells_total,
        rows,
        control,
    }
}

/// The median over seeds at each trial, over the seeds that have reached it.
fn median_curve(curves: &[Vec<Option<f64>>]) -> Vec<Option<f64>> {
    let len = curves.iter().map(Vec::len).max().unwrap_or(0);
    (0..len)
        .map(|i| {
            let v: Vec<f64> = curves
                .iter()
                .filter_map(|c| c.get(i).copied().flatten())
                .collect();
            (!v.is_empty()).then(|| median(&v))
        })
        .collect()
}

fn num(v: Option<f64>) -> String {
    v.map_or("—".into(), |v| format!("{v:.4}"))
}

impl Row {
    /// The best-so-far median at trial `k` (1-based), or the last one reached.
    pub fn median_at(&self, k: usize) -> Option<f64> {
        self.median_curve
            .get(k.saturating_sub(1))
            .or(self.median_curve.last())
            .copied()
            .flatten()
    }
}

impl Summary {
    pub fn markdown(&self) -> String {
        let mut out = format!("# Experiment `{}`\n\n", self.name);
        if !self.note.is_empty() {
            out.push_str(&format!("{}\n\n", self.note));
        }
        out.push_str(&format!(
            "{} of {} cells finished.\n\n",
            self.cells_done, self.cells_total
        ));
        for metric in [Metric::TestRmse, Metric::TaskScore] {
            let rows: Vec<&Row> = self.rows.iter().filter(|r| r.metric == metric).collect();
            if rows.is_empty() {
                continue;
            }
            let (what, baseline) = match metric {
                Metric::TestRmse => (
                    "Test RMSE of the incumbent (refitted on training and validation data)",
                    &self.baseline,
                ),
                Metric::TaskScore => (
                    "Tuned controllers (`kind = \"control\"`): the incumbent's task score on \
                     the true dynamics (lower is better)",
                    &self.control_baseline,
                ),
            };
            out.push_str(&format!(
                "{what}, mean ± std over seeds; gain and Welch's p-value against {} (α = {}).\n\n",
                baseline.as_deref().unwrap_or("no baseline"),
                self.alpha
            ));
            out.push_str(&format!(
                "| dataset | method | seeds | {} | gain % | p | median best at 10 | failed |\n\
                 |---|---|---|---|---|---|---|---|\n",
                metric.label()
            ));
            for r in rows {
                let value = match (r.mean, r.std) {
                    (Some(m), Some(s)) => format!("{m:.4} ± {s:.4}"),
                    _ => "—".into(),
                };
                let p = match (r.p_value, r.significant) {
                    (Some(p), Some(true)) => format!("**{p:.3}**"),
                    (Some(p), _) => format!("{p:.3}"),
                    _ => "—".into(),
                };
                let failed = r
                    .failed
                    .iter()
                    .map(|f| format!("seed {}: {}", f.seed, f.reason.replace('|', "/")))
                    .collect::<Vec<_>>()
                    .join("; ");
                out.push_str(&format!(
                    "| {} | {} | {} | {value} | {} | {p} | {} | {failed} |\n",
                    r.dataset,
                    r.method,
                    r.seeds.len(),
                    r.gain_percent.map_or("—".into(), |g| format!("{g:+.2}")),
                    num(r.median_at(10)),
                ));
            }
            out.push('\n');
        }
        if !self.control.is_empty() {
            out.push_str(
                "## Control\n\nThe tuned model with the fixed controller, scored on the true \
                 dynamics (lower is better), mean ± std over seeds.\n\n\
                 | dataset | benchmark | method | seeds | score | failed |\n|---|---|---|---|---|---|\n",
            );
            for c in &self.control {
                let score = match (c.mean, c.std) {
                    (Some(m), Some(s)) => format!("{m:.3} ± {s:.3}"),
                    _ => "—".into(),
                };
                let failed = c
                    .failed
                    .iter()
                    .map(|f| format!("seed {}: {}", f.seed, f.reason.replace('|', "/")))
                    .collect::<Vec<_>>()
                    .join("; ");
                out.push_str(&format!(
                    "| {} | {} | {} | {} | {score} | {failed} |\n",
                    c.dataset,
                    c.benchmark,
                    c.method,
                    c.seeds.len()
                ));
            }
        }
        out
    }
}
