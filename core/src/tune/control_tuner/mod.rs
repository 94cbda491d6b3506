//! Control tuning (reference §3–4): Bayesian optimisation of a whole controller — the model
//! that the controller plans with, its quadratic cost and its optimizer — scored in closed loop
//! on surrogate models of the true dynamics.
//!
//! **Protocol.** The data are split 50/50 by trajectory (seeded by the run's seed, recorded in
//! `run.json`) into *surrogate* data and *SysID* data. A surrogate model is tuned on the
//! surrogate half with the model tuner (AutoSelect, 3-fold CV, one-step RMSE) and its
//! incumbent fitted on that half; with `bootstraps = B` (2 by default) the incumbent
//! configuration is also fitted on B bootstrap resamples of the surrogate half's trajectories.
//! A controller configuration is evaluated in a worker (isolated, with the run's time-out):
//! its model is fitted on the SysID half, its cost and optimizer built, and the task run in
//! closed loop on every surrogate (in parallel). A surrogate's score is the task score, plus
//! [`INFEASIBLE_PENALTY`] when the episode ends early (state out of bounds or non-finite, the
//! surrogate unstable); the trial's score is a quantile over surrogates (numpy's, linear):
//! `surrogate_quantile`, 0.5 in the reference (the median), 0.75 by default here, so that a
//! controller only some surrogates rate well ranks below one they all do. The same controller
//! also runs on the benchmark's true dynamics; that score (same definition) is logged, never
//! used for selection. A job given a deadline (its worker's time limit) stops an episode whose
//! pace cannot meet its share of the time left, and the trial is timed out.
//! A fitting failure, a controller that cannot be built, a controller that produces no usable
//! control (e.g. NaN) on a surrogate, and a non-finite score are failed trials with a reason.
//!
//! **Modes.** `end-to-end`: one joint space of model, cost and optimizer. `two-stage`: the
//! controller's model is first tuned on the SysID half with the model tuner (one-step RMSE),
//! then fixed; BO tunes cost and optimizer only.
//!
//! **Joint space** ([`control_space`]): the model part (AutoSelect's categorical `model` with
//! `"<Class>:"` sub-spaces; absent in two-stage mode), the QuadCostTransformer (`<x>_Q`, `<x>_F`
//! per state, `<u>_R` per control, each float log [1e-3, 1e4], default 1), and a categorical
//! `optimizer` with each optimizer's space under `"<Optimizer>:"`. Pairs of an optimizer that
//! needs a linear model with a class that is not linear are `Forbidden`. Dimension names are
//! used as they are when made of letters, digits, `_`, `.` and `-`; any other character (a
//! space, `:` — the sub-space separator —, `|`, …) becomes `_`, and when two dimensions of the
//! same kind then share a name, the later one gets `_<index>` appended (index = its position in
//! the system). The cost's goal is the task's: the goal of a threshold score's dimensions, the
//! midpoint of a box score's finite bounds, else 0.
//!
//! **Run directory** (`RUN/`):
//! - `run.json`: what was asked (benchmark, data path and hash, mode, classes, optimizers and
//!   their versions, surrogate settings, seed, iterations) and the split (indices, hashes);
//! - `surrogate-data.npz`, `sysid-data.npz`: the two halves;
//! - `surrogate/`: the surrogate's model-tuning run (its `model.json` is the tuned surrogate);
//! - `surrogates/bootstrap-<k>.json`: bootstrap surrogates; `surrogates.json` lists every
//!   surrogate and is written when they are all fitted (a resumed run reuses them);
//! - `sysid-model/` (two-stage): the model-tuning run of the controller's fixed model;
//! - `space.json`: the joint space and the initial design;
//! - `proposals.jsonl`, `trials.jsonl`: append-only logs as in model tuning;
//! - `incumbent.json`, `controller.json` (for `control eval --controller RUN`),
//!   `controller-model.json` (the incumbent's model, fitted on the SysID half as in its trial)
//!   and `report.md`.

use super::autoselect::{self, MODEL};
use super::bo_run::{
    read_json, refit, run_bo, write_json, Budget, Finished, LoggedTrial, Manifest, Objective,
    RunDir, Same,
};
use super::evaluate::Protocol;
use super::model_file::ModelFile;
use super::model_tuner::{tune_models, ClassInfo, ModelTuningSpec, Progress};
use super::worker::{DataRef, Executor, Job, JobResult, Outcome};
use crate::bo::optimizer::{
    initial_configurations, BoOptimizer, InitialDesign, Origin, Settings, Status, Trial,
};
use crate::control::closed_loop::{
    self, Episode, ModelPlant, Rollout, SimulatorPlant, Termination, TrueDynamics,
};
use crate::control::controller_file::{
    self, ControllerFile, GaussRegSpec, ModelSource, OptimizerSpec, QuadraticSpec, Weights,
};
use crate::control::cost::{Cost, GaussRegCost, QuadraticCost};
use crate::control::rounded::Rounded;
use crate::control::{Ocp, Task, TaskScore};
use crate::data::{self, read_npz, write_npz, Dataset, System};
use crate::fsutil::write_atomic_bytes;
use crate::plugin::{Benchmark, Model, ModelClass, OptimizerClass, Registry};
use crate::space::{Condition, ConfigSpace, Configuration, Forbidden, Hyperparameter};
use crate::{Error, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Instant, SystemTime};

pub const RUN_FORMAT: &str = "mpcfolio-control-tuning";

/// Added to an episode's task score when it ends before the task's last step.
pub use crate::control::closed_loop::INFEASIBLE_PENALTY;
pub use crate::tune::jobs::{
    ControlJob, ControlMeasurements, EpisodeSummary, GoalRange, ProgressCost, SurrogateRef,
    Transformers,
};

/// Cross-validation folds of the surrogate's (and, two-stage, the model's) tuning.
pub const SURROGATE_FOLDS: usize = 3;

/// The surrogate's tuning budget by default (`tune control --help` says why).
pub const DEFAULT_SURROGATE_ITERATIONS: usize = 20;

/// Bootstrap surrogates by default beside the tuned one (`tune control --help` says why).
pub const DEFAULT_BOOTSTRAPS: usize = 2;

/// The categorical that chooses the optimizer.
pub const OPTIMIZER: &str = "optimizer";

/// The default optimizer of the joint space, when registered.
pub const DEFAULT_OPTIMIZER: &str = "iLQR";

const CONTEXT: &str = "tune control";

/// How the controller's model is chosen.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Serialize,
    Deserialize,
    strum::EnumString,
    strum::Display,
    strum::VariantNames,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
pub enum Mode {
    /// One joint space: model, cost and optimizer.
    EndToEnd,
    /// Tune the model by one-step RMSE first, then fix it and tune cost and optimizer.
    TwoStage,
}

/// The initial design of the controller's BO.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Serialize,
    Deserialize,
    strum::EnumString,
    strum::Display,
    strum::VariantNames,
)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum Init {
    /// Sobol points, SMAC's size rule (min(10·#hyperparameters, iterations / 4)).
    Sobol,
    /// Only the default configuration.
    Default,
}

/// What a control-tuning run was asked to do. Everything but `iterations` must match on
/// `--resume`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlTuningSpec {
    pub benchmark: String,
    pub mode: Mode,
    pub iterations: usize,
    /// The controller's model classes (two-stage: the classes the model is tuned over).
    pub classes: Vec<String>,
    pub optimizers: Vec<String>,
    /// The classes the surrogate is tuned over (the reference: AutoSelect).
    pub surrogate_classes: Vec<String>,
    pub surrogate_iterations: usize,
    /// Two-stage: the trials of the model's tuning (ignored end-to-end).
    pub model_iterations: usize,
    pub bootstraps: usize,
    /// A trial's score over its surrogates: this quantile (numpy's, linear) of their scores.
    /// 0.5 is the reference's median; runs from before it was offered read 0.5.
    #[serde(default = "reference_quantile")]
    pub surrogate_quantile: f64,
    pub init: Init,
    pub seed: u64,
    /// The optional transformers of the joint space.
    #[serde(default)]
    pub transformers: Transformers,
    /// Warm start: (partial) joint configurations evaluated first, in order, instead of the
    /// `init` design (see [`complete_member`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warm_start: Vec<serde_json::Value>,
    /// Where `warm_start` came from (a file, or the shipped control portfolio), for messages.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub warm_start_source: String,
    /// A model portfolio (AutoSelect configurations, in order): the surrogate's and the
    /// two-stage model's tuning evaluate its members first, and the controller's initial
    /// design takes its model part from them (without a `warm_start`). Members outside a
    /// space are left out of that space's design.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub model_portfolio: Vec<serde_json::Value>,
    /// The surrogate's (and a two-stage model's) tuning scores h-step open-loop RMSE: a
    /// controller exploits a model's multi-step errors, which one-step RMSE (h = 1, the
    /// reference) does not see. Runs from before it was offered read 1.
    #[serde(default = "one_step")]
    pub surrogate_horizon: usize,
    /// λ of the BO objective score + λ·progress (see [`DEFAULT_PROGRESS_WEIGHT`]); 0 is the
    /// reference's objective, the task score alone. Runs from before it was offered read 0.
    #[serde(default)]
    pub progress_weight: f64,
}

fn one_step() -> usize {
    1
}

fn reference_quantile() -> f64 {
    REFERENCE_SURROGATE_QUANTILE
}

/// The reference's aggregate over surrogates: the median.
pub const REFERENCE_SURROGATE_QUANTILE: f64 = 0.5;

/// The default aggregate over surrogates, a pessimistic quantile: with three surrogates it
/// lies halfway between the middle score and the worst, so a controller that only one or two
/// surrogates rate well ranks below one they all do (`tune control --help` says why).
pub const DEFAULT_SURROGATE_QUANTILE: f64 = 0.75;

/// The default λ: progress is in seconds × scaled distance, so λ = 0.1 moves a trial's
/// objective by a tenth of a second per second spent one data range away from the goal set.
/// Controllers that all fail are then ranked by how close they came, while the threshold
/// score, in steps of dt, still decides between controllers that succeed. On cart-pole a
/// pole left hanging has progress ≈ 1.74 (the data's angle spans 16.9 rad), so the term is
/// weak there (BENCHMARKS.md, "A dense objective").
pub const DEFAULT_PROGRESS_WEIGHT: f64 = 0.1;

/// A warm-start member completed to a configuration of `space`: its values over the default
/// configuration, then every hyperparameter its choices leave inactive dropped and every one
/// they activate without a value set to its default — so a member may give only, say, the
/// cost weights and the optimizer. A name outside the space or a value outside its domain is
/// an error naming it.
pub fn complete_member(space: &ConfigSpace, member: &serde_json::Value) -> Result<Configuration> {
    space.complete_from_json(member, false)
}

/// The GaussRegTransformer's switch, its weight, and the bounds transformer's categorical.
pub const GAUSS_REG: &str = "gauss_reg";
pub const GAUSS_REG_WEIGHT: &str = "GaussReg:reg_weight";
pub const STATE_BOUNDS: &str = "state_bounds";

/// The 50/50 split by trajectory, as recorded in `run.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Split {
    pub seed: u64,
    /// Trajectory indices of the input data in the surrogate half…
    pub surrogate: Vec<usize>,
    /// …and in the SysID half.
    pub sysid: Vec<usize>,
    pub surrogate_hash: String,
    pub sysid_hash: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ControlRunManifest {
    pub format: String,
    pub version: u32,
    pub mpcfolio_version: String,
    pub data: DataRef,
    pub trajectories: usize,
    pub rows: usize,
    pub spec: ControlTuningSpec,
    pub classes: Vec<ClassInfo>,
    pub surrogate_classes: Vec<ClassInfo>,
    pub optimizers: Vec<ClassInfo>,
    pub split: Split,
}

/// A surrogate model in the run directory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurrogateInfo {
    /// `tuned` or `bootstrap-<k>`.
    pub name: String,
    /// Relative to the run directory.
    pub path: PathBuf,
    pub class: String,
    /// The class's own configuration.
    pub config: Configuration,
    /// Indices into the surrogate half it was fitted on (a bootstrap resample), or empty for
    /// the whole half.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub trajectories: Vec<usize>,
}

/// `surrogates.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurrogateSet {
    pub surrogates: Vec<SurrogateInfo>,
    /// Bootstrap fits that failed (k, message); the run goes on with the others.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failed: Vec<(usize, String)>,
}

/// One finished trial (`trials.jsonl`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlTrialRecord {
    pub id: u64,
    pub config: Configuration,
    pub origin: Origin,
    pub model: String,
    pub optimizer: String,
    pub status: Status,
    /// The surrogate quantile (`ControlTuningSpec::surrogate_quantile`) of the (penalised)
    /// task scores.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
    /// What BO minimised: the surrogate quantile of score + λ·progress (absent when λ is
    /// 0: then it is `score`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective: Option<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub surrogate_scores: Vec<f64>,
    /// On the true dynamics (logged, not used for selection).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_score: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_solve_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub surrogates: Vec<EpisodeSummary>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_dynamics: Option<EpisodeSummary>,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub message: String,
    pub wall_s: f64,
    pub worker: u32,
}

impl LoggedTrial for ControlTrialRecord {
    fn id(&self) -> u64 {
        self.id
    }
    fn status(&self) -> Status {
        self.status
    }
    /// BO's objective (the task score when the run has no progress term).
    fn score(&self) -> Option<f64> {
        self.objective.or(self.score)
    }
    fn wall_s(&self) -> f64 {
        self.wall_s
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ControlIncumbent {
    pub trial: u64,
    pub config: Configuration,
    pub model: String,
    pub optimizer: String,
    pub score: f64,
    pub true_score: Option<f64>,
    pub controller: String,
    pub controller_model: String,
}

/// What the host sees while a run goes on.
pub enum Event<'a> {
    /// A stage begins or is skipped (one line for the user).
    Stage(String),
    /// A model-tuning trial of a stage (`surrogate` or `sysid-model`) finished.
    ModelTrial {
        stage: &'static str,
        progress: Progress<'a>,
    },
    /// A controller trial finished.
    Trial {
        finished: usize,
        total: usize,
        last: &'a ControlTrialRecord,
        incumbent: Option<&'a ControlTrialRecord>,
    },
}

pub struct ControlSummary {
    pub trials: Vec<ControlTrialRecord>,
    pub incumbent: ControlIncumbent,
    pub controller_path: PathBuf,
    /// Trials found on disk when the run was resumed.
    pub resumed: usize,
    pub surrogates: Vec<SurrogateInfo>,
    pub space_size: usize,
}

mod driver;
mod episodes;
pub mod portfolio;
mod setup;
mod simulator;
mod space;
mod stages;
pub use driver::*;
pub use episodes::*;
pub use setup::*;
pub use simulator::*;
pub use space::*;
pub use stages::*;

#[cfg(test)]
mod tests;
