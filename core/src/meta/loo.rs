//! `meta evaluate`: leave one dataset out. For each dataset d, the greedy portfolio is rebuilt
//! from the other rows without d's own candidate, and d's loss at size K is the best of the
//! first K members' normalised scores in d's row of the full normalised matrix (every
//! candidate, its own included, sets the row's min–max). No new training is needed.

use super::pipeline::CandidateSet;
use crate::portfolio::{FailedCells, GreedyOptions, NormalisedMatrix, PerformanceMatrix};
use crate::Result;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeldOut {
    pub dataset: String,
    /// Normalised loss at sizes 1, 2, …, `max_size`.
    pub loss: Vec<f64>,
    /// The members chosen without this dataset, in greedy order.
    pub members: Vec<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LeaveOneOut {
    pub max_size: usize,
    pub seed: u64,
    pub held_out: Vec<HeldOut>,
    /// Mean and median over datasets, per size.
    pub mean: Vec<f64>,
    pub median: Vec<f64>,
}

/// The candidates that came from `dataset`: its own and any it duplicated.
fn own_candidates(dataset: &str, set: &CandidateSet) -> Vec<String> {
    let mut own = vec![dataset.to_string()];
    if let Some(d) = set.dropped_duplicates.iter().find(|d| d.name == dataset) {
        own.push(d.duplicate_of.clone());
    }
    own
}

pub fn leave_one_out(
    matrix: &PerformanceMatrix,
    set: &CandidateSet,
    max_size: usize,
    seed: u64,
) -> Result<LeaveOneOut> {
    let full = matrix.normalise(FailedCells::WorstInRow)?;
    let datasets = full.datasets().to_vec();
    let candidates = full.candidates().to_vec();
    let mut held_out = Vec::new();
    for (d, name) in datasets.iter().enumerate() {
        let own = own_candidates(name, set);
        let keep: Vec<usize> = (0..candidates.len())
            .filter(|&c| !own.contains(&candidates[c]))
            .collect();
        let rows: Vec<usize> = (0..datasets.len()).filter(|&r| r != d).collect();
        if keep.is_empty() || rows.is_empty() {
            continue;
        }
        let sub = NormalisedMatrix::from_rows(
            rows.iter().map(|&r| datasets[r].clone()).collect(),
            keep.iter().map(|&c| candidates[c].clone()).collect(),
            rows.iter()
                .map(|&r| keep.iter().map(|&c| full.get(r, c)).collect())
                .collect(),
        )?;
        let greedy = sub.greedy(&GreedyOptions::new(max_size, seed));
        let order: Vec<usize> = greedy.order.iter().map(|&i| keep[i]).collect();
        let mut loss = Vec::with_capacity(max_size);
        let mut best = 1.0_f64;
        for k in 0..max_size {
            // Past the end (the objective reached 0, or too few candidates) the portfolio
            // stays as it is.
            if let Some(&c) = order.get(k) {
                best = best.min(full.get(d, c));
            }
            loss.push(best);
        }
        held_out.push(HeldOut {
            dataset: name.clone(),
            loss,
            members: order.iter().map(|&c| candidates[c].clone()).collect(),
        });
    }
    if held_out.len() < 2 {
        return Err(crate::Error::invalid(
            "leave-one-out",
            "datasets",
            format!(
                "{} of the {} datasets could be held out (each needs another dataset and a \
                 candidate not its own): too few to report",
                held_out.len(),
                datasets.len()
            ),
        ));
    }
    let per_size = |k: usize| -> Vec<f64> { held_out.iter().map(|h| h.loss[k]).collect() };
    let mean = (0..max_size)
        .map(|k| {
            let v = per_size(k);
            v.iter().sum::<f64>() / v.len() as f64
        })
        .collect();
    let median = (0..max_size).map(|k| median(per_size(k))).collect();
    Ok(LeaveOneOut {
        max_size,
        seed,
        held_out,
        mean,
        median,
    })
}

fn median(v: Vec<f64>) -> f64 {
    crate::stats::median(&v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::meta::pipeline::{distinct, CandidateRecord};
    use crate::portfolio::Candidate;
    use crate::space::Configuration;

    fn record(name: &str, x: f64) -> CandidateRecord {
        CandidateRecord {
            name: name.into(),
            class: "ARX".into(),
            config: Configuration::new().with("model", "ARX").with("ARX:x", x),
            score: Some(0.0),
            trials: 1,
            failed_trials: 0,
            spent_s: 0.0,
            stopped_by: "iterations".into(),
            failure: None,
        }
    }

    #[test]
    fn held_out_rows_and_own_candidates_are_left_out() {
        // Three datasets, each with its own best candidate (the diagonal).
        let records = vec![record("a", 1.0), record("b", 2.0), record("c", 3.0)];
        let set = distinct(&records);
        let m = PerformanceMatrix::new(
            vec!["a".into(), "b".into(), "c".into()],
            ["a", "b", "c"]
                .iter()
                .map(|n| Candidate::named(*n))
                .collect(),
            vec![
                vec![0.0, 1.0, 4.0],
                vec![3.0, 0.0, 1.0],
                vec![2.0, 1.0, 0.0],
            ],
        )
        .unwrap();
        let loo = leave_one_out(&m, &set, 2, 0).unwrap();
        // Held out a: greedy over rows b, c and candidates b, c. Normalised rows: b = (1, 0,
        // 1/3), c = (1, 1/2, 0); b scores (0 + 1/2)/2, c scores (1/3 + 0)/2, so c first, then b.
        let a = &loo.held_out[0];
        assert_eq!(a.members, ["c", "b"]);
        // Row a normalised: (0, 1/4, 1): c gives 1, then b gives 1/4.
        assert_eq!(a.loss, vec![1.0, 0.25]);
        assert!(loo.held_out.iter().all(|h| !h.members.contains(&h.dataset)));
        let mean0 = loo.held_out.iter().map(|h| h.loss[0]).sum::<f64>() / 3.0;
        assert_eq!(loo.mean[0], mean0);
    }

    #[test]
    fn median_of_even_and_odd() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
