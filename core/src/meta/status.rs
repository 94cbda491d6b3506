//! `meta status`: where a META directory stands, read without taking its lock (a run may be
//! appending to it right now).

use super::pipeline::{distinct, CandidateRecord, CellRecord, CANDIDATES_LOG, MATRIX_LOG};
use super::plan::MetaPlan;
use crate::tune::model_tuner::TrialRecord;
use crate::tune::store::read_records;
use crate::Result;
use std::path::Path;

#[derive(Clone, Debug, PartialEq)]
pub struct DatasetProgress {
    pub name: String,
    pub trials: usize,
    pub spent_s: f64,
    pub done: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub struct MetaStatus {
    pub plan: MetaPlan,
    /// `candidates`, `matrix`, `portfolios` or `done`.
    pub stage: &'static str,
    pub datasets: Vec<DatasetProgress>,
    pub distinct_candidates: Option<usize>,
    pub duplicates: usize,
    pub cells_done: usize,
    pub cells_failed: usize,
    /// Known once the candidates are; estimated as datasets² before.
    pub cells_total: usize,
    pub mean_trial_s: Option<f64>,
    pub mean_cell_s: Option<f64>,
    /// Compute seconds still to spend (divide by the number of workers for wall time).
    pub remaining_s: Option<f64>,
    pub portfolios: Vec<(usize, bool)>,
}

pub fn status(meta: &Path) -> Result<MetaStatus> {
    let plan = MetaPlan::read(meta)?;
    let records: Vec<CandidateRecord> = read_records(&meta.join(CANDIDATES_LOG))?;
    let mut datasets = Vec::new();
    let (mut all_trials, mut all_spent) = (0usize, 0.0f64);
    for d in &plan.datasets {
        let trials: Vec<TrialRecord> =
            read_records(&meta.join("candidates").join(&d.name).join("trials.jsonl"))?;
        let spent: f64 = trials.iter().map(|t| t.wall_s).sum();
        all_trials += trials.len();
        all_spent += spent;
        datasets.push(DatasetProgress {
            name: d.name.clone(),
            trials: trials.len(),
            spent_s: spent,
            done: records.iter().any(|r| r.name == d.name),
        });
    }
    let mean_trial_s = (all_trials > 0).then(|| all_spent / all_trials as f64);
    let candidates_done = datasets.iter().all(|d| d.done);
    let set = candidates_done.then(|| distinct(&records));
    let cells: Vec<CellRecord> = read_records(&meta.join(MATRIX_LOG))?;
    let n = plan.datasets.len();
    let cells_total = set.as_ref().map_or(n * n, |s| n * s.candidates.len());
    let mean_cell_s = (!cells.is_empty())
        .then(|| cells.iter().map(|c| c.wall_s).sum::<f64>() / cells.len() as f64);
    let portfolios: Vec<(usize, bool)> = plan
        .sizes
        .iter()
        .map(|&k| (k, meta.join(format!("portfolio-{k}.json")).exists()))
        .collect();
    let remaining_s = mean_trial_s.map(|per_trial| {
        let tuning: f64 = datasets
            .iter()
            .filter(|d| !d.done)
            .map(|d| {
                let by_trials = plan.budget.iterations.saturating_sub(d.trials) as f64 * per_trial;
                match plan.budget.time_per_dataset_s {
                    Some(budget) => by_trials.min((budget - d.spent_s).max(0.0)),
                    None => by_trials,
                }
            })
            .sum();
        let per_cell = mean_cell_s.unwrap_or(per_trial);
        tuning + cells_total.saturating_sub(cells.len()) as f64 * per_cell
    });
    let stage = if !candidates_done {
        "candidates"
    } else if cells.len() < cells_total {
        "matrix"
    } else if portfolios.iter().any(|(_, written)| !written) {
        "portfolios"
    } else {
        "done"
    };
    Ok(MetaStatus {
        stage,
        distinct_candidates: set.as_ref().map(|s| s.candidates.len()),
        duplicates: set.as_ref().map_or(0, |s| s.dropped_duplicates.len()),
        cells_done: cells.len(),
        cells_failed: cells.iter().filter(|c| c.score.is_none()).count(),
        cells_total,
        mean_trial_s,
        mean_cell_s,
        remaining_s,
        portfolios,
        datasets,
        plan,
    })
}
