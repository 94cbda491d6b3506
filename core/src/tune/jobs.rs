//! The units of work as the executor moves them: jobs, their data references and their
//! results. Plain data: the executor layer (`worker`, `slurm`) knows these and no tuner.

use crate::bo::optimizer::Status;
use crate::control::controller_file::StateBound;
use crate::space::Configuration;
use crate::tune::evaluate::Protocol;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DataRef {
    pub path: PathBuf,
    /// The content hash the host saw; a worker refuses data that changed since.
    pub hash: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "job")]
pub enum Job {
    /// Score a configuration under a protocol.
    Evaluate {
        id: u64,
        class: String,
        config: Configuration,
        data: DataRef,
        protocol: Protocol,
        horizon: usize,
        seed: u64,
    },
    /// Fit on all the data and write a model file.
    Fit {
        id: u64,
        class: String,
        config: Configuration,
        data: DataRef,
        seed: u64,
        out: PathBuf,
    },
    /// Fit on the trajectories at these indices (repeats allowed: a bootstrap resample) and
    /// write a model file.
    FitSubset {
        id: u64,
        class: String,
        config: Configuration,
        data: DataRef,
        trajectories: Vec<usize>,
        seed: u64,
        out: PathBuf,
    },
    /// Score a controller configuration in closed loop (control tuning); the result carries
    /// `JobResult::control`.
    Control(ControlJob),
}

impl Job {
    pub fn id(&self) -> u64 {
        match self {
            Job::Evaluate { id, .. } | Job::Fit { id, .. } | Job::FitSubset { id, .. } => *id,
            Job::Control(c) => c.id,
        }
    }

    pub(crate) fn data(&self) -> Option<&DataRef> {
        match self {
            Job::Evaluate { data, .. } | Job::Fit { data, .. } | Job::FitSubset { data, .. } => {
                Some(data)
            }
            Job::Control(c) => c.sysid.as_ref(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "outcome")]
pub enum Outcome {
    Scored { score: f64, fold_scores: Vec<f64> },
    Fitted { path: PathBuf },
    Failed { status: Status, message: String },
}

impl Outcome {
    /// An evaluation's outcome as a trial records it: status, score, fold scores and message. A
    /// non-finite score is a crashed evaluation.
    pub fn as_score(&self) -> (Status, Option<f64>, Vec<f64>, String) {
        match self {
            Outcome::Scored { score, fold_scores } if score.is_finite() => (
                Status::Success,
                Some(*score),
                fold_scores.clone(),
                String::new(),
            ),
            Outcome::Scored { score, .. } => (
                Status::Crashed,
                None,
                vec![],
                format!("non-finite score {score}"),
            ),
            Outcome::Failed { status, message } => (*status, None, vec![], message.clone()),
            Outcome::Fitted { .. } => (
                Status::Crashed,
                None,
                vec![],
                "a fit result for an evaluation".into(),
            ),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobResult {
    pub id: u64,
    pub outcome: Outcome,
    pub wall_s: f64,
    /// Process id of the worker that ran it (0 in process).
    pub worker: u32,
    /// What a control evaluation measured (its episodes), also when it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control: Option<ControlMeasurements>,
}

/// A tunable goal dimension: `<x>_goal` float in [lower, upper], default the task's goal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GoalRange {
    pub state: String,
    pub lower: f64,
    pub upper: f64,
}

/// The joint space's optional transformers (reference §3), beside the QuadCostTransformer.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transformers {
    /// Offer the GaussRegTransformer: `gauss_reg` ∈ {false, true} and, when true,
    /// `GaussReg:reg_weight` float log [1e-3, 1e4] (default 1); LQR is forbidden with it (its
    /// cost is no longer one quadratic).
    #[serde(default)]
    pub gauss_reg: bool,
    /// States whose goal is tuned.
    #[serde(default)]
    pub tunable_goal: Vec<GoalRange>,
    /// The task's state bounds: episodes that leave them end infeasible, and `state_bounds` ∈
    /// {delete, keep} chooses whether the optimizer's problem holds them (keep is forbidden
    /// with optimizers that do not enforce state bounds).
    #[serde(default)]
    pub state_bounds: Vec<StateBound>,
    /// Every controller is wrapped in the Rounded wrapper (integer controls).
    #[serde(default)]
    pub round: bool,
}

/// A surrogate as a job sees it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurrogateRef {
    pub name: String,
    pub path: PathBuf,
}

/// One controller evaluation, run by a worker (`Job::Control`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlJob {
    pub id: u64,
    pub benchmark: String,
    /// A configuration of the joint space.
    pub config: Configuration,
    /// The SysID half: the configuration's model is fitted on it (None when the controller
    /// plans with the simulator).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sysid: Option<DataRef>,
    /// The controller plans with the benchmark's own simulator (`TrueDynamics`), and the trial
    /// is scored on the true-dynamics episode (no surrogates, no model part).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub plan_on_simulator: bool,
    /// Planning with the simulator: its steps per time step (a coarser integration plans
    /// faster; the episode runs at the benchmark's own). None: the benchmark's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan_substeps: Option<usize>,
    /// Two-stage: the fixed model file (the configuration then has no model part).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed_model: Option<PathBuf>,
    pub surrogates: Vec<SurrogateRef>,
    /// Also run on the benchmark's simulator (logged, not scored).
    pub true_dynamics: bool,
    pub seed: u64,
    #[serde(default)]
    pub transformers: Transformers,
    /// The dense term of the BO objective; None: the objective is the task score alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub progress: Option<ProgressCost>,
    /// The quantile over surrogates that scores the trial; None: the median.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surrogate_quantile: Option<f64>,
}

/// BO minimises score + weight · progress on each surrogate, where progress is the task's
/// time-integrated scaled distance to its goal set (`Task::progress`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProgressCost {
    pub weight: f64,
    /// Each state's scale: its range over the tuning data (1 where the data do not vary).
    pub scale: Vec<f64>,
}

/// One closed-loop episode of a trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// `surrogate:<name>` or `true-dynamics`.
    pub plant: String,
    /// The task score plus the penalty when infeasible; None when not finite.
    pub score: Option<f64>,
    pub task_score: Option<f64>,
    /// `Task::progress` of the episode, when the job asked for it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub progress: Option<f64>,
    pub infeasible: bool,
    /// How the episode ended (`closed_loop::Termination` as JSON).
    pub termination: serde_json::Value,
    pub steps: usize,
    pub mean_solve_s: f64,
    pub fallbacks: usize,
    /// Control energy Σ‖u‖²·dt over the episode (absent in runs from before it was logged).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub energy: Option<f64>,
}

/// What a control evaluation measured besides its score (also for failed trials, as far as it
/// got).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControlMeasurements {
    /// The controller's model class.
    pub model: String,
    pub optimizer: String,
    pub surrogates: Vec<EpisodeSummary>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_dynamics: Option<EpisodeSummary>,
    /// Mean wall time of a control step over the surrogate episodes, s.
    pub mean_solve_s: f64,
    /// Time spent fitting the configuration's model, s.
    pub fit_s: f64,
}
