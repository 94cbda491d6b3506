//! Scoring models: one-step and k-step RMSE as the reference defines them, and the k-fold
//! cross-validation and holdout protocols over trajectories.

use crate::data::{self, Dataset};
use crate::plugin::{Model, ModelClass};
use crate::space::Configuration;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// How a configuration is scored on a dataset.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Protocol {
    /// k-fold cross-validation by trajectory with a fixed shuffle seed; the score is the mean
    /// of the fold scores (the reference's default, k = 3).
    KFold { folds: usize, seed: u64 },
    /// One split by trajectory with this fraction held out.
    Holdout { fraction: f64, seed: u64 },
    /// The last `trajectories` trajectories are the validation set, the others the training
    /// set: an experiment's train/validation split, written in that order.
    Validation { trajectories: usize },
}

/// RMSE of `horizon`-step predictions (recorded controls) over every start t ≥ history − 1
/// with t + horizon < T: per dimension, and the total sqrt(Σ_dims MSE_dim) (reference §4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rmse {
    pub total: f64,
    pub per_dim: Vec<f64>,
    pub predictions: usize,
}

pub fn rmse(model: &dyn Model, test: &Dataset, horizon: usize) -> Result<Rmse> {
    if horizon == 0 {
        return Err(Error::invalid(
            "evaluation",
            "horizon",
            "must be at least 1",
        ));
    }
    let (n, m, d) = (test.system().n(), test.system().m(), model.state_dim());
    let first = model.history().saturating_sub(1);
    let mut starts = Vec::new();
    for (i, traj) in test.trajectories().iter().enumerate() {
        for t in first..traj.len().saturating_sub(horizon) {
            starts.push((i, t));
        }
    }
    if starts.is_empty() {
        return Err(Error::invalid(
            "evaluation",
            "test data",
            format!(
                "trajectories are too short for {horizon}-step predictions with a history of {}",
                model.history()
            ),
        ));
    }
    let rows = starts.len();
    let trajs = test.trajectories();
    let mut states = vec![0.0; rows * d];
    for (r, &(i, t)) in starts.iter().enumerate() {
        model.state_at(&trajs[i], t, &mut states[r * d..(r + 1) * d]);
    }
    let mut controls = vec![0.0; rows * m];
    let mut next = vec![0.0; rows * d];
    let mut work = vec![0.0; model.workspace_len(rows)];
    for k in 0..horizon {
        for (r, &(i, t)) in starts.iter().enumerate() {
            controls[r * m..(r + 1) * m].copy_from_slice(trajs[i].control(t + k));
        }
        model.predict_with(&states, &controls, &mut next, &mut work);
        std::mem::swap(&mut states, &mut next);
    }
    let mut sse = vec![0.0; n];
    for (r, &(i, t)) in starts.iter().enumerate() {
        let truth = trajs[i].state(t + horizon);
        for j in 0..n {
            sse[j] += (states[r * d + j] - truth[j]).powi(2);
        }
    }
    let per_dim: Vec<f64> = sse.iter().map(|s| (s / rows as f64).sqrt()).collect();
    let total = (sse.iter().sum::<f64>() / rows as f64).sqrt();
    if !total.is_finite() {
        return Err(Error::invalid(
            "evaluation",
            "predictions",
            "the model's predictions are not finite",
        ));
    }
    Ok(Rmse {
        total,
        per_dim,
        predictions: rows,
    })
}

/// The result of scoring one configuration under a protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub score: f64,
    pub fold_scores: Vec<f64>,
}

/// The (train, test) trajectory index sets of a protocol; errors name the protocol's limit.
pub fn splits(protocol: &Protocol, count: usize) -> Result<Vec<data::Fold>> {
    match *protocol {
        Protocol::KFold { folds, seed } => {
            if count < folds {
                return Err(Error::invalid(
                    "cross-validation",
                    "folds",
                    format!(
                        "{folds} folds need at least {folds} trajectories, the data have {count}"
                    ),
                ));
            }
            data::k_fold(count, folds, seed)
        }
        Protocol::Holdout { fraction, seed } => Ok(vec![data::holdout(count, fraction, seed)?]),
        Protocol::Validation { trajectories } => {
            if trajectories == 0 || trajectories >= count {
                return Err(Error::invalid(
                    "validation split",
                    "trajectories",
                    format!(
                        "{trajectories} validation trajectories need 1 ≤ k < {count}, the data's \
                         trajectories"
                    ),
                ));
            }
            Ok(vec![data::Fold {
                train: (0..count - trajectories).collect(),
                test: (count - trajectories..count).collect(),
            }])
        }
    }
}

pub fn evaluate(
    class: &dyn ModelClass,
    config: &Configuration,
    data: &Dataset,
    protocol: &Protocol,
    horizon: usize,
    seed: u64,
) -> Result<Evaluation> {
    let config = class.space().check(config)?;
    let mut fold_scores = Vec::new();
    for fold in splits(protocol, data.trajectories().len())? {
        let model = class.fit(&data.subset(&fold.train), &config, seed)?;
        fold_scores.push(rmse(model.as_ref(), &data.subset(&fold.test), horizon)?.total);
    }
    Ok(Evaluation {
        score: fold_scores.iter().sum::<f64>() / fold_scores.len() as f64,
        fold_scores,
    })
}
