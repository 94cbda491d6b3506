//! Model tuning: Bayesian optimisation over the AutoSelect space (or a subset of classes), each
//! configuration scored by cross-validation in an isolated worker, every finished trial on disk
//! before the next result is awaited, and `--resume` continuing a run without repeating or
//! losing a trial.
//!
//! Run directory:
//! - `run.json`: what was asked (data path and hash, classes and versions, protocol, seed,
//!   iterations, initial design), the space, and the mpcfolio version;
//! - `proposals.jsonl`: each configuration as it was proposed (id, config, origin);
//! - `trials.jsonl`: one line per finished trial (config, score, folds, status, message,
//!   wall time, worker);
//! - `incumbent.json`, `model.json` (the incumbent retrained on all data) and `report.md`.

use super::autoselect::{self, autoselect_space};
use super::bo_run::{
    refit, run_bo, write_json, Budget, Finished, LoggedTrial, Objective, RunDir, TrialProgress,
};
use super::evaluate::Protocol;
use super::jobs::{DataRef, Job, JobResult};
use super::model_file::{model_path, ModelFile};
use super::worker::Executor;
use crate::bo::optimizer::{BoOptimizer, InitialDesign, Origin, Settings, Status, Trial};
use crate::data::Dataset;
use crate::fsutil::write_atomic_bytes;
use crate::plugin::{ModelClass, Registry};
use crate::space::{ConfigSpace, Configuration};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub use super::bo_run::{best, time_spent, Proposal};

mod report;
mod run_dir;

pub const RUN_FORMAT: &str = "mpcfolio-model-tuning";

/// What a tuning run was asked to do. Everything but `iterations` must match on `--resume`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelTuningSpec {
    pub iterations: usize,
    pub classes: Vec<String>,
    pub protocol: Protocol,
    pub horizon: usize,
    pub seed: u64,
    pub initial_design: InitialDesign,
    /// Where the initial design's members came from, if a portfolio.
    pub portfolio: Option<String>,
    /// Stop proposing once the finished trials' wall times sum to this many seconds (compute
    /// time, so the budget does not depend on `--jobs` and survives a resume).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_budget_s: Option<f64>,
    /// Retrain the incumbent on all data and write `model.json` at the end (the meta pipeline
    /// needs only the incumbent's configuration).
    #[serde(default = "yes")]
    pub retrain: bool,
}

fn yes() -> bool {
    true
}

impl ModelTuningSpec {
    /// A cold-started (Sobol) spec with the defaults of `tune model`.
    pub fn sobol(
        space: &ConfigSpace,
        classes: &[String],
        iterations: usize,
        protocol: Protocol,
        seed: u64,
    ) -> Self {
        ModelTuningSpec {
            iterations,
            classes: classes.to_vec(),
            protocol,
            horizon: 1,
            seed,
            initial_design: InitialDesign::smac_sobol(space, iterations),
            portfolio: None,
            time_budget_s: None,
            retrain: true,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassInfo {
    pub name: String,
    pub version: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ModelRunManifest {
    pub format: String,
    pub version: u32,
    pub mpcfolio_version: String,
    pub data: DataRef,
    pub trajectories: usize,
    pub rows: usize,
    pub spec: ModelTuningSpec,
    pub classes: Vec<ClassInfo>,
    pub space: serde_json::Value,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    pub id: u64,
    pub config: Configuration,
    pub origin: Origin,
    pub class: String,
    pub status: Status,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fold_scores: Vec<f64>,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub message: String,
    pub wall_s: f64,
    pub worker: u32,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Incumbent {
    pub trial: u64,
    pub config: Configuration,
    pub class: String,
    pub score: f64,
    /// The incumbent retrained on all data (absent when the run was asked not to retrain).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
}

/// What the host sees after each finished trial.
pub type Progress<'a> = TrialProgress<'a, TrialRecord>;

pub struct Summary {
    pub trials: Vec<TrialRecord>,
    pub incumbent: Incumbent,
    pub model_path: Option<PathBuf>,
    /// Trials found on disk when the run was resumed.
    pub resumed: usize,
}

/// The classes of the reference's AutoSelect space (28 hyperparameters), in its order: what
/// `--models auto` tunes, and the space reference portfolios live in.
pub const AUTO_CLASSES: [&str; 5] = ["MLP", "ARX", "Koopman", "SINDy", "ApproximateGP"];

/// Resolves `--models`: `auto` (the reference's AutoSelect classes), `all` (every registered
/// class) or a list of names (case-insensitive).
pub fn select_classes(registry: &Registry, names: &[String]) -> Result<Vec<Arc<dyn ModelClass>>> {
    match names {
        [one] if one == "auto" => AUTO_CLASSES
            .iter()
            .map(|n| registry.model_class(n))
            .collect(),
        [one] if one == "all" => Ok(registry.model_classes().map(|(c, _)| c.clone()).collect()),
        _ => names.iter().map(|n| registry.model_class(n)).collect(),
    }
}

/// The members of a portfolio's configurations that fit `space`; the others are returned as
/// (index, reason) so the host can say which were skipped.
pub fn fit_portfolio(
    space: &ConfigSpace,
    members: &[serde_json::Value],
) -> (Vec<Configuration>, Vec<(usize, String)>) {
    let mut fit = Vec::new();
    let mut skipped = Vec::new();
    for (i, json) in members.iter().enumerate() {
        match space.configuration_from_json(json) {
            Ok(c) => fit.push(c),
            Err(e) => skipped.push((i, e.to_string())),
        }
    }
    (fit, skipped)
}

/// Creates (or, with `resume`, reopens) the run directory and tunes until `spec.iterations`
/// trials have finished.
#[allow(clippy::too_many_arguments)]
pub fn tune_models(
    dir: &Path,
    resume: bool,
    spec: &ModelTuningSpec,
    classes: &[Arc<dyn ModelClass>],
    data: &Dataset,
    data_path: &Path,
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(Progress),
) -> Result<Summary> {
    if spec.iterations == 0 {
        return Err(Error::invalid(
            "tune model",
            "iterations",
            "must be at least 1, got 0",
        ));
    }
    let space = autoselect_space(classes)?;
    let data_ref = DataRef {
        path: std::fs::canonicalize(data_path).map_err(|e| Error::io(data_path, e))?,
        hash: data.content_hash(),
    };
    let manifest = ModelRunManifest {
        format: RUN_FORMAT.into(),
        version: 1,
        mpcfolio_version: env!("CARGO_PKG_VERSION").into(),
        data: data_ref.clone(),
        trajectories: data.trajectories().len(),
        rows: data.total_steps(),
        spec: spec.clone(),
        classes: classes
            .iter()
            .map(|c| ClassInfo {
                name: c.name().into(),
                version: c.version().into(),
            })
            .collect(),
        space: space.to_json(),
    };
    let (mut run, old) = RunDir::open(dir, resume, &manifest)?;
    // A resumed run keeps the design it started with (its size may follow the first --iters).
    let initial_design = old.map_or(spec.initial_design.clone(), |m| m.spec.initial_design);
    let mut opt = BoOptimizer::new(space, Settings::new(spec.seed, initial_design))?;
    let objective = CrossValidation {
        data: &data_ref,
        spec,
    };
    let budget = Budget {
        iterations: spec.iterations,
        seconds: spec.time_budget_s,
    };
    let Finished {
        records: all,
        best,
        resumed,
    } = run_bo(&mut run, &mut opt, budget, &objective, executor, progress)?;
    let model_path = if spec.retrain {
        let model_path = dir.join("model.json");
        let (class, own) = autoselect::split(&best.config)?;
        if let Err(message) = refit(executor, class, own, data_ref, spec.seed, &model_path)? {
            return Err(Error::invalid(
                dir.display().to_string(),
                "model.json",
                format!(
                    "retraining the incumbent (trial {}) on all data failed: {message}",
                    best.id
                ),
            ));
        }
        Some(model_path)
    } else {
        None
    };
    let incumbent = Incumbent {
        trial: best.id,
        config: best.config.clone(),
        class: best.class.clone(),
        score: best.score.expect("the incumbent succeeded"),
        model: model_path.as_ref().map(|_| "model.json".to_string()),
    };
    write_json(&dir.join("incumbent.json"), &incumbent)?;
    write_atomic_bytes(
        &dir.join("report.md"),
        report::report(&manifest, &all, &incumbent).as_bytes(),
    )?;
    Ok(Summary {
        trials: all,
        incumbent,
        model_path,
        resumed,
    })
}

/// The model tuner's objective: a configuration's cross-validation (or holdout) score.
struct CrossValidation<'a> {
    data: &'a DataRef,
    spec: &'a ModelTuningSpec,
}

impl Objective for CrossValidation<'_> {
    type Record = TrialRecord;

    fn job(&self, trial: &Trial) -> Result<Job> {
        let (class, own) = autoselect::split(&trial.config)?;
        Ok(Job::Evaluate {
            id: trial.id,
            class: class.to_string(),
            config: own,
            data: self.data.clone(),
            protocol: self.spec.protocol,
            horizon: self.spec.horizon,
            seed: self.spec.seed,
        })
    }

    fn record(&self, trial: &Trial, result: JobResult) -> Result<TrialRecord> {
        let class = autoselect::split(&trial.config)?.0.to_string();
        let (status, score, fold_scores, message) = result.outcome.as_score();
        Ok(TrialRecord {
            id: result.id,
            config: trial.config.clone(),
            origin: trial.origin,
            class,
            status,
            score,
            fold_scores,
            message,
            wall_s: result.wall_s,
            worker: result.worker,
        })
    }
}

impl LoggedTrial for TrialRecord {
    fn id(&self) -> u64 {
        self.id
    }
    fn status(&self) -> Status {
        self.status
    }
    fn score(&self) -> Option<f64> {
        self.score
    }
    fn wall_s(&self) -> f64 {
        self.wall_s
    }
}

/// The saved model of a run directory or file, checked against the data's system.
pub fn load_model(
    registry: &Registry,
    path: &Path,
    data: &Dataset,
) -> Result<(ModelFile, Box<dyn crate::plugin::Model>)> {
    let file_path = model_path(path);
    let file = ModelFile::read(&file_path)?;
    let model = file.load(registry, &file_path, Some(data.system()))?;
    Ok((file, model))
}
