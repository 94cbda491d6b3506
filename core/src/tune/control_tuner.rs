//! Control tuning (reference §3–4): Bayesian optimisation of a whole controller — the model
//! that the controller plans with, its quadratic cost and its optimizer — scored in closed loop
//! on surrogate models of the true dynamics.
//!
//! **Protocol.** The data are split 50/50 by trajectory (seeded by the run's seed, recorded in
//! `run.json`) into *surrogate* data and *SysID* data. A surrogate model is tuned on the
//! surrogate half with the model tuner (AutoSelect, 3-fold CV, one-step RMSE) and its
//! incumbent fitted on that half; with `bootstraps = B` the incumbent configuration is also
//! fitted on B bootstrap resamples of the surrogate half's trajectories. A controller
//! configuration is evaluated in a worker (isolated, with the run's time-out): its model is
//! fitted on the SysID half, its cost and optimizer built, and the benchmark's task run in
//! closed loop on every surrogate (in parallel). A surrogate's score is the task score, plus
//! [`INFEASIBLE_PENALTY`] when the episode ends early (state out of bounds or non-finite, the
//! surrogate unstable); the trial's score is the median over surrogates (numpy's quantile 0.5:
//! the mean of the middle two for an even count). The same controller also runs on the
//! benchmark's true dynamics; that score (same definition) is logged, never used for selection.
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
use super::evaluate::Protocol;
use super::model_file::ModelFile;
use super::model_tuner::{
    restore_run, tune_models, ClassInfo, LoggedTrial, ModelTuningSpec, Progress, Proposal,
};
use super::store::{DirLock, JsonLog};
use super::worker::{DataRef, Executor, Job, JobResult, Outcome};
use crate::bo::optimizer::{
    initial_configurations, InitialDesign, Optimizer, Origin, Settings, Status,
};
use crate::control::closed_loop::{
    self, Episode, ModelPlant, Rollout, SimulatorPlant, Termination,
};
use crate::control::controller_file::{
    self, ControllerFile, GaussRegSpec, ModelSource, OptimizerSpec, QuadraticSpec, StateBound,
    Weights,
};
use crate::control::cost::{Cost, GaussRegCost, QuadraticCost};
use crate::control::rounded::Rounded;
use crate::control::{Ocp, Task, TaskScore};
use crate::data::{self, read_npz, write_npz, Dataset, System};
use crate::fsutil::write_atomic_bytes;
use crate::plugin::{Model, ModelClass, OptimizerClass, Registry};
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

/// Cross-validation folds of the surrogate's (and, two-stage, the model's) tuning.
pub const SURROGATE_FOLDS: usize = 3;

/// The categorical that chooses the optimizer.
pub const OPTIMIZER: &str = "optimizer";

/// The default optimizer of the joint space, when registered.
pub const DEFAULT_OPTIMIZER: &str = "iLQR";

const CONTEXT: &str = "tune control";

/// How the controller's model is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// One joint space: model, cost and optimizer.
    EndToEnd,
    /// Tune the model by one-step RMSE first, then fix it and tune cost and optimizer.
    TwoStage,
}

impl std::str::FromStr for Mode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "end-to-end" => Ok(Mode::EndToEnd),
            "two-stage" => Ok(Mode::TwoStage),
            other => Err(Error::invalid(
                CONTEXT,
                "mode",
                format!("`{other}` is not end-to-end or two-stage"),
            )),
        }
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Mode::EndToEnd => "end-to-end",
            Mode::TwoStage => "two-stage",
        })
    }
}

/// The initial design of the controller's BO.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Init {
    /// Sobol points, SMAC's size rule (min(10·#hyperparameters, iterations / 4)).
    Sobol,
    /// Only the default configuration.
    Default,
}

impl std::str::FromStr for Init {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "sobol" => Ok(Init::Sobol),
            "default" => Ok(Init::Default),
            other => Err(Error::invalid(
                CONTEXT,
                "init",
                format!("`{other}` is not sobol or default"),
            )),
        }
    }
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
    pub init: Init,
    pub seed: u64,
    /// The optional transformers of the joint space.
    #[serde(default)]
    pub transformers: Transformers,
    /// Warm start: (partial) joint configurations evaluated first, in order, instead of the
    /// `init` design (see [`complete_member`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warm_start: Vec<serde_json::Value>,
    /// A model portfolio (AutoSelect configurations, in order): the surrogate's and the
    /// two-stage model's tuning evaluate its members first, and the controller's initial
    /// design takes its model part from them (without a `warm_start`). Members outside a
    /// space are left out of that space's design.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub model_portfolio: Vec<serde_json::Value>,
}

/// A warm-start member completed to a configuration of `space`: its values over the default
/// configuration, then every hyperparameter its choices leave inactive dropped and every one
/// they activate without a value set to its default — so a member may give only, say, the
/// cost weights and the optimizer. A name outside the space or a value outside its domain is
/// an error naming it.
pub fn complete_member(space: &ConfigSpace, member: &serde_json::Value) -> Result<Configuration> {
    space.complete_from_json(member, false)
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
pub struct RunManifest {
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
    /// The SysID half: the configuration's model is fitted on it.
    pub sysid: DataRef,
    /// Two-stage: the fixed model file (the configuration then has no model part).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed_model: Option<PathBuf>,
    pub surrogates: Vec<SurrogateRef>,
    /// Also run on the benchmark's simulator (logged, not scored).
    pub true_dynamics: bool,
    pub seed: u64,
    #[serde(default)]
    pub transformers: Transformers,
}

/// One closed-loop episode of a trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// `surrogate:<name>` or `true-dynamics`.
    pub plant: String,
    /// The task score plus the penalty when infeasible; None when not finite.
    pub score: Option<f64>,
    pub task_score: Option<f64>,
    pub infeasible: bool,
    /// How the episode ended (`closed_loop::Termination` as JSON).
    pub termination: serde_json::Value,
    pub steps: usize,
    pub mean_solve_s: f64,
    pub fallbacks: usize,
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

/// One finished trial (`trials.jsonl`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlTrialRecord {
    pub id: u64,
    pub config: Configuration,
    pub origin: Origin,
    pub model: String,
    pub optimizer: String,
    pub status: Status,
    /// The median over surrogates of the (penalised) task score.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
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
    fn score(&self) -> Option<f64> {
        self.score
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

// ---------------------------------------------------------------------------------------------
// The joint space.

/// The model part of the joint space.
#[derive(Clone, Copy)]
pub enum ModelPart<'a> {
    /// End-to-end: AutoSelect over these classes.
    Tuned(&'a [Arc<dyn ModelClass>]),
    /// Two-stage: a fixed model of this class (no model hyperparameters).
    Fixed(&'a dyn ModelClass),
}

/// Hyperparameter names of the cost weights, in dimension order.
#[derive(Clone, Debug, PartialEq)]
pub struct CostNames {
    pub q: Vec<String>,
    pub f: Vec<String>,
    pub r: Vec<String>,
    /// `<x>_goal`, present in a space only for the tunable goal dimensions.
    pub goal: Vec<String>,
}

/// Dimension names made safe for hyperparameter names (see the module docs): letters, digits,
/// `_`, `.` and `-` are kept, any other character becomes `_`, and a name already taken gets
/// `_<index>` appended.
pub fn sanitise_names(names: &[String]) -> Vec<String> {
    let mut out: Vec<String> = Vec::with_capacity(names.len());
    for (i, name) in names.iter().enumerate() {
        let mut s: String = name
            .chars()
            .map(|c| {
                if c.is_alphanumeric() || matches!(c, '_' | '.' | '-') {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        if s.is_empty() {
            s = format!("dim{i}");
        }
        while out.contains(&s) {
            s = format!("{s}_{i}");
        }
        out.push(s);
    }
    out
}

pub fn cost_names(system: &System) -> CostNames {
    let states = sanitise_names(&system.state_names);
    let controls = sanitise_names(&system.control_names);
    CostNames {
        q: states.iter().map(|s| format!("{s}_Q")).collect(),
        f: states.iter().map(|s| format!("{s}_F")).collect(),
        r: controls.iter().map(|s| format!("{s}_R")).collect(),
        goal: states.iter().map(|s| format!("{s}_goal")).collect(),
    }
}

fn weight(name: &str) -> Hyperparameter {
    Hyperparameter::float(name, 1e-3, 1e4).log().default(1.0)
}

fn compatible(optimizer: &dyn OptimizerClass, class: &dyn ModelClass) -> bool {
    !optimizer.needs().linear_model || class.capabilities().linear
}

/// The optimizers a model part can use, and the others with the reason they are left out.
pub struct UsableOptimizers {
    pub usable: Vec<Arc<dyn OptimizerClass>>,
    /// (optimizer, why), e.g. LQR when no class is linear.
    pub left_out: Vec<(String, String)>,
}

/// Splits `optimizers` into those that pair with at least one of the model part's classes and
/// the others.
pub fn usable_optimizers(
    model: ModelPart<'_>,
    optimizers: &[Arc<dyn OptimizerClass>],
) -> UsableOptimizers {
    let mut usable = Vec::new();
    let mut left_out = Vec::new();
    for o in optimizers {
        let ok = match model {
            ModelPart::Tuned(classes) => classes.iter().any(|c| compatible(o.as_ref(), c.as_ref())),
            ModelPart::Fixed(class) => compatible(o.as_ref(), class),
        };
        if ok {
            usable.push(o.clone());
        } else {
            let why = match model {
                ModelPart::Tuned(_) => {
                    "needs a linear model and none of the classes is linear".to_string()
                }
                ModelPart::Fixed(class) => format!(
                    "needs a linear model and the fixed model ({}) is not linear",
                    class.name()
                ),
            };
            left_out.push((o.name().to_string(), why));
        }
    }
    UsableOptimizers { usable, left_out }
}

/// The joint controller space (see the module docs). Optimizers that cannot be paired with any
/// class are left out of the `optimizer` categorical (see [`usable_optimizers`]); none usable is
/// an error. The default optimizer is iLQR when usable, else the first one compatible with the
/// default model class.
pub fn control_space(
    model: ModelPart<'_>,
    system: &System,
    optimizers: &[Arc<dyn OptimizerClass>],
) -> Result<ConfigSpace> {
    control_space_with(model, system, optimizers, &Transformers::default(), &[])
}

/// The state index of a named state, or an error naming `field`.
fn state_index(system: &System, field: &str, state: &str) -> Result<usize> {
    system
        .state_names
        .iter()
        .position(|n| n == state)
        .ok_or_else(|| {
            Error::invalid(
                CONTEXT,
                format!("{field} {state}"),
                format!(
                    "not a state of the benchmark; known: {}",
                    system.state_names.join(", ")
                ),
            )
        })
}

/// [`control_space`] with the optional transformers; `goal` is the task's (the default of a
/// tunable goal dimension).
pub fn control_space_with(
    model: ModelPart<'_>,
    system: &System,
    optimizers: &[Arc<dyn OptimizerClass>],
    transformers: &Transformers,
    goal: &[f64],
) -> Result<ConfigSpace> {
    if optimizers.is_empty() {
        return Err(Error::invalid(
            "controller space",
            "optimizers",
            "no optimizer is registered or chosen",
        ));
    }
    let UsableOptimizers { usable, left_out } = usable_optimizers(model, optimizers);
    if usable.is_empty() {
        let why: Vec<String> = left_out
            .iter()
            .map(|(o, why)| format!("{o} {why}"))
            .collect();
        return Err(Error::invalid(
            "controller space",
            "optimizers",
            format!("no optimizer can be used: {}", why.join("; ")),
        ));
    }
    let classes: Vec<&dyn ModelClass> = match model {
        ModelPart::Tuned(classes) => {
            if classes.is_empty() {
                return Err(Error::invalid(
                    "controller space",
                    "classes",
                    "no model class chosen",
                ));
            }
            classes.iter().map(|c| c.as_ref()).collect()
        }
        ModelPart::Fixed(class) => vec![class],
    };
    for o in &usable {
        if let Some(c) = classes.iter().find(|c| c.name() == o.name()) {
            return Err(Error::invalid(
                "controller space",
                o.name(),
                format!(
                    "is the name of both an optimizer and a model class ({}): their \
                     hyperparameters would share a prefix",
                    c.name()
                ),
            ));
        }
    }
    // Defaults: the first class, and iLQR (or the first optimizer that pairs with it); when
    // no optimizer pairs with the first class, the first compatible pair.
    let mut default_class = 0;
    let pick = |class: &dyn ModelClass| {
        usable
            .iter()
            .position(|o| {
                o.name().eq_ignore_ascii_case(DEFAULT_OPTIMIZER) && compatible(o.as_ref(), class)
            })
            .or_else(|| usable.iter().position(|o| compatible(o.as_ref(), class)))
    };
    let default_optimizer = match pick(classes[0]) {
        Some(o) => o,
        None => {
            let (c, o) = classes
                .iter()
                .enumerate()
                .find_map(|(i, c)| pick(*c).map(|o| (i, o)))
                .expect("a usable optimizer pairs with some class");
            default_class = c;
            o
        }
    };

    let mut builder = ConfigSpace::builder();
    builder.name("Controller");
    if let ModelPart::Tuned(classes) = model {
        let names: Vec<&str> = classes.iter().map(|c| c.name()).collect();
        builder
            .add(Hyperparameter::categorical(MODEL, names.clone()).default(names[default_class]));
        for class in classes {
            builder.add_subspace(class.name(), &class.space(), MODEL, class.name());
        }
    }
    let names = cost_names(system);
    for (q, f) in names.q.iter().zip(&names.f) {
        builder.add(weight(q)).add(weight(f));
    }
    for r in &names.r {
        builder.add(weight(r));
    }
    for g in &transformers.tunable_goal {
        let i = state_index(system, "tunable_goal", &g.state)?;
        if !(g.lower.is_finite() && g.upper.is_finite() && g.lower < g.upper) {
            return Err(Error::invalid(
                CONTEXT,
                format!("tunable_goal {}", g.state),
                format!("needs finite lower < upper, got [{}, {}]", g.lower, g.upper),
            ));
        }
        let default = goal.get(i).copied().unwrap_or(0.0).clamp(g.lower, g.upper);
        builder.add(Hyperparameter::float(&names.goal[i], g.lower, g.upper).default(default));
    }
    if transformers.gauss_reg {
        builder.add(Hyperparameter::categorical(GAUSS_REG, vec!["false", "true"]).default("false"));
        builder
            .add(
                Hyperparameter::float(GAUSS_REG_WEIGHT, 1e-3, 1e4)
                    .log()
                    .default(1.0),
            )
            .condition(Condition::equals(GAUSS_REG_WEIGHT, GAUSS_REG, "true"));
    }
    if !transformers.state_bounds.is_empty() {
        for b in &transformers.state_bounds {
            state_index(system, "state_bounds", &b.state)?;
        }
        builder.add(
            Hyperparameter::categorical(STATE_BOUNDS, vec!["delete", "keep"]).default("delete"),
        );
    }
    let optimizer_names: Vec<&str> = usable.iter().map(|o| o.name()).collect();
    builder.add(
        Hyperparameter::categorical(OPTIMIZER, optimizer_names.clone())
            .default(optimizer_names[default_optimizer]),
    );
    for o in &usable {
        builder.add_subspace(o.name(), &o.space(), OPTIMIZER, o.name());
    }
    for o in &usable {
        let needs = o.needs();
        if transformers.gauss_reg && needs.quadratic_cost {
            builder.forbid(Forbidden::and([
                Forbidden::equals(OPTIMIZER, o.name()),
                Forbidden::equals(GAUSS_REG, "true"),
            ]));
        }
        if !transformers.state_bounds.is_empty() && !needs.handles_state_bounds {
            builder.forbid(Forbidden::and([
                Forbidden::equals(OPTIMIZER, o.name()),
                Forbidden::equals(STATE_BOUNDS, "keep"),
            ]));
        }
    }
    if let ModelPart::Tuned(classes) = model {
        for o in &usable {
            for c in classes {
                if !compatible(o.as_ref(), c.as_ref()) {
                    builder.forbid(Forbidden::and([
                        Forbidden::equals(OPTIMIZER, o.name()),
                        Forbidden::equals(MODEL, c.name()),
                    ]));
                }
            }
        }
    }
    builder.build()
}

/// A joint configuration taken apart.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerChoice {
    /// The model class and its own configuration (None with a fixed model).
    pub model: Option<(String, Configuration)>,
    pub q: Vec<f64>,
    pub f: Vec<f64>,
    pub r: Vec<f64>,
    pub optimizer: String,
    /// The optimizer's own (unprefixed) configuration.
    pub optimizer_config: Configuration,
    /// Tuned goal values: (state index, goal).
    pub goal: Vec<(usize, f64)>,
    /// The GaussRegTransformer's weight, when it is on.
    pub gauss_reg: Option<f64>,
    /// The state bounds stay in the optimizer's problem (`state_bounds` = keep).
    pub bounds_in_ocp: bool,
}

impl ControllerChoice {
    /// The task's goal with the tuned dimensions replaced.
    pub fn goal(&self, task_goal: &[f64]) -> Vec<f64> {
        let mut goal = task_goal.to_vec();
        for &(i, v) in &self.goal {
            goal[i] = v;
        }
        goal
    }
}

pub fn split_config(config: &Configuration, system: &System) -> Result<ControllerChoice> {
    let model = if config.contains(MODEL) {
        let (class, own) = autoselect::split(config)?;
        Some((class.to_string(), own))
    } else {
        None
    };
    let names = cost_names(system);
    let get = |name: &String| -> Result<f64> {
        config.get(name).and_then(|v| v.as_f64()).ok_or_else(|| {
            Error::invalid("controller configuration", name, "missing or not a number")
        })
    };
    let q = names.q.iter().map(get).collect::<Result<Vec<_>>>()?;
    let f = names.f.iter().map(get).collect::<Result<Vec<_>>>()?;
    let r = names.r.iter().map(get).collect::<Result<Vec<_>>>()?;
    let optimizer = config
        .get(OPTIMIZER)
        .and_then(|v| v.as_str())
        .ok_or_else(|| {
            Error::invalid(
                "controller configuration",
                OPTIMIZER,
                "missing or not an optimizer name",
            )
        })?
        .to_string();
    let prefix = format!("{optimizer}:");
    let optimizer_config = config
        .iter()
        .filter_map(|(name, value)| {
            name.strip_prefix(&prefix)
                .map(|n| (n.to_string(), value.clone()))
        })
        .collect();
    let goal = names
        .goal
        .iter()
        .enumerate()
        .filter(|(_, name)| config.contains(name))
        .map(|(i, name)| get(name).map(|v| (i, v)))
        .collect::<Result<Vec<_>>>()?;
    let gauss_reg = match config.get(GAUSS_REG).and_then(|v| v.as_str()) {
        Some("true") => Some(get(&GAUSS_REG_WEIGHT.to_string())?),
        _ => None,
    };
    let bounds_in_ocp = config.get(STATE_BOUNDS).and_then(|v| v.as_str()) == Some("keep");
    Ok(ControllerChoice {
        model,
        q,
        f,
        r,
        optimizer,
        optimizer_config,
        goal,
        gauss_reg,
        bounds_in_ocp,
    })
}

/// The goal of the cost: what the task's score asks for (see the module docs).
pub fn task_goal(task: &Task, n: usize) -> Vec<f64> {
    let mut goal = vec![0.0; n];
    match &task.score {
        TaskScore::ThresholdSeconds { dims, goal: g, .. } => {
            for (&i, v) in dims.iter().zip(g) {
                if i < n {
                    goal[i] = *v;
                }
            }
        }
        TaskScore::StepsOutsideBox { lower, upper } => {
            for (i, (lo, hi)) in lower.iter().zip(upper).enumerate().take(n) {
                if lo.is_finite() && hi.is_finite() {
                    goal[i] = 0.5 * (lo + hi);
                }
            }
        }
        TaskScore::RewardSum { .. } => {}
    }
    goal
}

/// numpy's quantile 0.5 (linear): the middle value, or the mean of the middle two.
pub fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let k = v.len();
    Some(if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    })
}

// ---------------------------------------------------------------------------------------------
// Evaluating one configuration (in a worker).

struct CachedModel {
    path: PathBuf,
    len: u64,
    modified: Option<SystemTime>,
    class: String,
    model: Arc<dyn Model>,
}

/// Loaded surrogates and fixed models, per worker process: a worker loads each file once.
static MODEL_CACHE: Mutex<Vec<CachedModel>> = Mutex::new(Vec::new());
const MODEL_CACHE_SIZE: usize = 32;

/// A model file's model and class, loaded once per worker.
fn load_model_cached(
    registry: &Registry,
    path: &Path,
    system: &System,
) -> Result<(Arc<dyn Model>, String)> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    let (len, modified) = (meta.len(), meta.modified().ok());
    {
        let cache = MODEL_CACHE.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(c) = cache
            .iter()
            .find(|c| c.path == path && c.len == len && c.modified == modified)
        {
            return Ok((c.model.clone(), c.class.clone()));
        }
    }
    let file = ModelFile::read(path)?;
    let model: Arc<dyn Model> = Arc::from(file.load(registry, path, Some(system))?);
    let mut cache = MODEL_CACHE.lock().unwrap_or_else(|e| e.into_inner());
    cache.retain(|c| c.path != path);
    if cache.len() >= MODEL_CACHE_SIZE {
        cache.remove(0);
    }
    cache.push(CachedModel {
        path: path.to_path_buf(),
        len,
        modified,
        class: file.class.clone(),
        model: model.clone(),
    });
    Ok((model, file.class))
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn summarise(plant: String, r: &Rollout) -> EpisodeSummary {
    let infeasible = r.termination.infeasible();
    let score = r.penalised_score();
    EpisodeSummary {
        plant,
        score: finite(score),
        task_score: finite(r.score),
        infeasible,
        termination: serde_json::to_value(&r.termination).expect("terminations serialise"),
        steps: r.steps(),
        mean_solve_s: r.mean_solve_seconds(),
        fallbacks: r.fallbacks.len(),
    }
}

/// The GaussRegTransformer's cost of a choice (its quadratic plus the term fitted on the
/// states of `sysid`), or the plain quadratic when the transformer is off.
fn gauss_reg_cost(
    choice: &ControllerChoice,
    goal: &[f64],
    sysid: &Dataset,
) -> Result<std::result::Result<GaussRegCost, QuadraticCost>> {
    let quadratic = QuadraticCost::diagonal(&choice.q, &choice.r, &choice.f, goal)?;
    let Some(weight) = choice.gauss_reg else {
        return Ok(Err(quadratic));
    };
    let states = sysid
        .trajectories()
        .iter()
        .flat_map(|t| (0..t.len()).map(move |i| t.state(i)));
    GaussRegCost::fit(quadratic, states, weight).map(Ok)
}

/// The cost of a choice: its quadratic, plus the GaussRegTransformer's term when on.
fn controller_cost(
    choice: &ControllerChoice,
    goal: &[f64],
    sysid: &Dataset,
) -> Result<Arc<dyn Cost>> {
    Ok(match gauss_reg_cost(choice, goal, sysid)? {
        Ok(c) => Arc::new(c),
        Err(quadratic) => Arc::new(quadratic),
    })
}

/// Scores one controller configuration (see the module docs). Never an error: failures are
/// `Outcome::Failed` with the reason, and whatever was measured before.
pub fn evaluate_control(
    registry: &Registry,
    job: &ControlJob,
    sysid: &Dataset,
) -> (Outcome, Option<ControlMeasurements>) {
    let failed = |status: Status, message: String, m: Option<ControlMeasurements>| {
        (Outcome::Failed { status, message }, m)
    };
    let crashed = |e: Error| failed(Status::Crashed, e.to_string(), None);
    let bench = match registry.benchmark(&job.benchmark) {
        Ok(b) => b,
        Err(e) => return crashed(e),
    };
    let sim = match bench.simulator() {
        Ok(s) => s,
        Err(e) => return crashed(e),
    };
    let system = sim.system().clone();
    let choice = match split_config(&job.config, &system) {
        Ok(c) => c,
        Err(e) => return failed(Status::Invalid, e.to_string(), None),
    };
    let mut measured = ControlMeasurements {
        optimizer: choice.optimizer.clone(),
        ..Default::default()
    };

    // The controller's model: fitted on the SysID half, or the fixed one.
    let started = Instant::now();
    let model: Arc<dyn Model> = match (&job.fixed_model, &choice.model) {
        (Some(path), _) => match load_model_cached(registry, path, &system) {
            Ok((m, class)) => {
                measured.model = class;
                m
            }
            Err(e) => return crashed(e),
        },
        (None, Some((class, own))) => {
            measured.model = class.clone();
            let class = match registry.model_class(class) {
                Ok(c) => c,
                Err(e) => return failed(Status::Invalid, e.to_string(), Some(measured)),
            };
            match class.fit(sysid, own, job.seed) {
                Ok(m) => Arc::from(m),
                Err(e) => {
                    return failed(
                        Status::Crashed,
                        format!("fitting {} on the SysID half failed: {e}", class.name()),
                        Some(measured),
                    )
                }
            }
        }
        (None, None) => {
            return failed(
                Status::Invalid,
                "the configuration has no model part and the job no fixed model".into(),
                None,
            )
        }
    };
    measured.fit_s = started.elapsed().as_secs_f64();

    let surrogates = match job
        .surrogates
        .iter()
        .map(|s| load_model_cached(registry, &s.path, &system).map(|(m, _)| m))
        .collect::<Result<Vec<_>>>()
    {
        Ok(s) => s,
        Err(e) => return failed(Status::Crashed, e.to_string(), Some(measured)),
    };

    let optimizer = match registry.optimizer(&choice.optimizer) {
        Ok(o) => o,
        Err(e) => return failed(Status::Invalid, e.to_string(), Some(measured)),
    };
    let optimizer_config = match optimizer.space().canonical(&choice.optimizer_config) {
        Ok(c) => c,
        Err(e) => return failed(Status::Invalid, e.to_string(), Some(measured)),
    };
    if optimizer.needs().linear_model && model.linear_form().is_none() {
        let message = format!(
            "{} needs a linear model; the {} model is not linear",
            optimizer.name(),
            measured.model
        );
        return failed(Status::Invalid, message, Some(measured));
    }
    let task = bench.task();
    let goal = choice.goal(&task_goal(&task, system.n()));
    let state_bounds = match controller_file::resolve_state_bounds(
        CONTEXT,
        &job.transformers.state_bounds,
        &system.state_names,
    ) {
        Ok(b) => b,
        Err(e) => return failed(Status::Invalid, e.to_string(), Some(measured)),
    };
    let ocp = match controller_cost(&choice, &goal, sysid).and_then(|cost| {
        Ocp::new(
            cost,
            sim.control_bounds().to_vec(),
            state_bounds.clone().filter(|_| choice.bounds_in_ocp),
            system.dt,
        )
    }) {
        Ok(o) => o,
        Err(e) => return failed(Status::Invalid, e.to_string(), Some(measured)),
    };

    // Every surrogate, then the true dynamics, in parallel; each with its own controller.
    let plants: Vec<Option<&Arc<dyn Model>>> = surrogates
        .iter()
        .map(Some)
        .chain(job.true_dynamics.then_some(None))
        .collect();
    let rollouts: Vec<std::result::Result<Rollout, (Status, String)>> = plants
        .par_iter()
        .map(|plant| {
            let mut controller = optimizer
                .build(&optimizer_config, model.clone(), ocp.clone(), job.seed)
                .map_err(|e| {
                    (
                        Status::Invalid,
                        format!("building the {} controller failed: {e}", optimizer.name()),
                    )
                })?;
            if job.transformers.round {
                controller = Box::new(Rounded::new(controller, &ocp.control_bounds));
            }
            let crash = |e: Error| (Status::Crashed, e.to_string());
            let mut reward = bench.step_reward().map_err(crash)?;
            let episode = Episode {
                task: &task,
                model: model.as_ref(),
                state_bounds: state_bounds.as_deref(),
                reward: reward.as_deref_mut(),
            };
            match plant {
                Some(surrogate) => {
                    let mut p = ModelPlant::new(surrogate.as_ref());
                    closed_loop::run(&mut p, controller.as_mut(), episode).map_err(crash)
                }
                None => {
                    let session = sim.session().map_err(crash)?;
                    let mut p = SimulatorPlant::new(system.clone(), session);
                    closed_loop::run(&mut p, controller.as_mut(), episode).map_err(crash)
                }
            }
        })
        .collect();
    let mut first_failure = None;
    let (mut solve_total, mut steps_total) = (0.0, 0);
    for (i, r) in rollouts.into_iter().enumerate() {
        let name = match job.surrogates.get(i) {
            Some(s) => format!("surrogate:{}", s.name),
            None => "true-dynamics".to_string(),
        };
        match r {
            Ok(rollout) => {
                let summary = summarise(name.clone(), &rollout);
                if i < job.surrogates.len() {
                    solve_total += rollout.solve_seconds.iter().sum::<f64>();
                    steps_total += rollout.steps();
                    if first_failure.is_none() {
                        if let Termination::ControllerFailed { step, reason } = &rollout.termination
                        {
                            first_failure = Some((
                                Status::Crashed,
                                format!("the controller failed on {name} at step {step}: {reason}"),
                            ));
                        } else if summary.score.is_none() {
                            first_failure = Some((
                                Status::Crashed,
                                format!("the score on {name} is not finite ({})", rollout.score),
                            ));
                        }
                    }
                    measured.surrogates.push(summary);
                } else {
                    measured.true_dynamics = Some(summary);
                }
            }
            Err((status, message)) => {
                if i < job.surrogates.len() && first_failure.is_none() {
                    first_failure = Some((status, format!("{name}: {message}")));
                }
            }
        }
    }
    measured.mean_solve_s = solve_total / steps_total.max(1) as f64;
    if let Some((status, message)) = first_failure {
        return failed(status, message, Some(measured));
    }
    let scores: Vec<f64> = measured.surrogates.iter().filter_map(|s| s.score).collect();
    match median(&scores) {
        Some(score) => (
            Outcome::Scored {
                score,
                fold_scores: scores,
            },
            Some(measured),
        ),
        None => failed(
            Status::Invalid,
            "the job has no surrogate to score on".into(),
            Some(measured),
        ),
    }
}

// ---------------------------------------------------------------------------------------------
// The run.

/// Optimizers that `--optimizers auto` leaves out: baselines, not controllers worth tuning.
pub const BASELINE_OPTIMIZERS: [&str; 1] = ["Zero"];

/// Resolves `--optimizers`: `auto` (every registered optimizer but the baselines), `all`
/// (every registered optimizer) or a list of names (case-insensitive).
pub fn select_optimizers(
    registry: &Registry,
    names: &[String],
) -> Result<Vec<Arc<dyn OptimizerClass>>> {
    let all = registry.optimizers().map(|(o, _)| o.clone());
    let chosen: Vec<Arc<dyn OptimizerClass>> = match names {
        [one] if one == "all" => all.collect(),
        [one] if one == "auto" => all
            .filter(|o| {
                !BASELINE_OPTIMIZERS
                    .iter()
                    .any(|b| o.name().eq_ignore_ascii_case(b))
            })
            .collect(),
        _ => names
            .iter()
            .map(|n| registry.optimizer(n))
            .collect::<Result<Vec<_>>>()?,
    };
    if chosen.is_empty() {
        return Err(Error::invalid(
            CONTEXT,
            "optimizers",
            "no optimizer is registered",
        ));
    }
    Ok(chosen)
}

fn info_of<'a>(items: impl Iterator<Item = (&'a str, &'a str)>) -> Vec<ClassInfo> {
    items
        .map(|(name, version)| ClassInfo {
            name: name.into(),
            version: version.into(),
        })
        .collect()
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::invalid(path.display().to_string(), "contents", e.to_string()))
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    write_atomic_bytes(path, &serde_json::to_vec_pretty(value).expect("serialises"))
}

/// Runs jobs on the executor, keeping it full; results in completion order.
fn run_all(executor: &mut dyn Executor, jobs: Vec<Job>) -> Result<Vec<JobResult>> {
    let mut queue: VecDeque<Job> = jobs.into();
    let mut results = Vec::new();
    while !queue.is_empty() || executor.running() > 0 {
        while executor.running() < executor.capacity() {
            let Some(job) = queue.pop_front() else { break };
            executor.submit(job)?;
        }
        results.push(executor.wait()?);
    }
    Ok(results)
}

fn check_spec(spec: &ControlTuningSpec) -> Result<()> {
    let positive = |field: &str, v: usize| {
        if v == 0 {
            Err(Error::invalid(CONTEXT, field, "must be at least 1, got 0"))
        } else {
            Ok(())
        }
    };
    positive("iterations", spec.iterations)?;
    positive("surrogate_iterations", spec.surrogate_iterations)?;
    if spec.mode == Mode::TwoStage {
        positive("model_iterations", spec.model_iterations)?;
    }
    Ok(())
}

/// The run's split of `data`: seeded 50/50 by trajectory, with the checks of the stages.
pub fn split_data(data: &Dataset, mode: Mode, seed: u64) -> Result<(Vec<usize>, Vec<usize>)> {
    let count = data.trajectories().len();
    let need = |half: &str, have: usize, what: &str| {
        Err(Error::invalid(
            CONTEXT,
            "data",
            format!(
                "the {half} half has {have} trajector{} of the data's {count}; {what} needs at \
                 least {SURROGATE_FOLDS}: give at least {} trajectories",
                if have == 1 { "y" } else { "ies" },
                2 * SURROGATE_FOLDS
            ),
        ))
    };
    if count < 2 {
        return need("surrogate", 0, "3-fold cross-validation of the surrogate");
    }
    let fold = data::holdout(count, 0.5, seed)?;
    let (surrogate, sysid) = (fold.test, fold.train);
    if surrogate.len() < SURROGATE_FOLDS {
        return need(
            "surrogate",
            surrogate.len(),
            "cross-validation of the surrogate",
        );
    }
    if mode == Mode::TwoStage && sysid.len() < SURROGATE_FOLDS {
        return need(
            "SysID",
            sysid.len(),
            "cross-validation of the two-stage model",
        );
    }
    Ok((surrogate, sysid))
}

/// Checks that the data were recorded on the benchmark's system.
pub fn check_system(
    data: &Dataset,
    data_path: &Path,
    benchmark: &str,
    system: &System,
) -> Result<()> {
    let d = data.system();
    if d != system {
        return Err(Error::invalid(
            data_path.display().to_string(),
            "system",
            format!(
                "the data have states {:?}, controls {:?}, dt {}; the benchmark {benchmark} has \
                 states {:?}, controls {:?}, dt {}",
                d.state_names,
                d.control_names,
                d.dt,
                system.state_names,
                system.control_names,
                system.dt
            ),
        ));
    }
    Ok(())
}

fn compare_manifests(context: &str, old: &RunManifest, new: &RunManifest) -> Result<()> {
    let same = |field: &str, a: String, b: String| -> Result<()> {
        if a == b {
            Ok(())
        } else {
            Err(Error::invalid(
                context,
                field,
                format!(
                    "the run was started with {a}, this command asks for {b}; resume with the \
                     same arguments"
                ),
            ))
        }
    };
    same("data.hash", old.data.hash.clone(), new.data.hash.clone())?;
    same(
        "benchmark",
        old.spec.benchmark.clone(),
        new.spec.benchmark.clone(),
    )?;
    same("mode", old.spec.mode.to_string(), new.spec.mode.to_string())?;
    same("classes", json(&old.classes), json(&new.classes))?;
    same(
        "surrogate_classes",
        json(&old.surrogate_classes),
        json(&new.surrogate_classes),
    )?;
    same("optimizers", json(&old.optimizers), json(&new.optimizers))?;
    same(
        "surrogate_iterations",
        old.spec.surrogate_iterations.to_string(),
        new.spec.surrogate_iterations.to_string(),
    )?;
    if new.spec.mode == Mode::TwoStage {
        same(
            "model_iterations",
            old.spec.model_iterations.to_string(),
            new.spec.model_iterations.to_string(),
        )?;
    }
    same(
        "bootstraps",
        old.spec.bootstraps.to_string(),
        new.spec.bootstraps.to_string(),
    )?;
    same("init", json(&old.spec.init), json(&new.spec.init))?;
    same("seed", old.spec.seed.to_string(), new.spec.seed.to_string())?;
    same("split", json(&old.split), json(&new.split))?;
    Ok(())
}

/// JSON text of anything serialisable, for comparisons in messages.
fn json<T: Serialize>(value: &T) -> String {
    serde_json::to_string(value).expect("serialises")
}

/// Creates or reopens the run directory: checks a resumed run's arguments, takes the lock,
/// writes `run.json` (a larger `iterations` is recorded).
fn open_run(dir: &Path, resume: bool, manifest: &RunManifest) -> Result<DirLock> {
    let run_path = dir.join("run.json");
    let context = run_path.display().to_string();
    if run_path.exists() {
        if !resume {
            return Err(Error::invalid(
                &context,
                "resume",
                "this directory holds a run already: resume it to continue, or choose another \
                 run directory",
            ));
        }
        let old: RunManifest = read_json(&run_path)?;
        if old.format != RUN_FORMAT {
            return Err(Error::invalid(
                &context,
                "format",
                format!(
                    "`{}` is not a control-tuning run ({RUN_FORMAT})",
                    old.format
                ),
            ));
        }
        compare_manifests(&context, &old, manifest)?;
        let lock = DirLock::acquire(dir)?;
        if old.spec.iterations != manifest.spec.iterations {
            write_json(&run_path, manifest)?;
        }
        Ok(lock)
    } else {
        if resume
            && dir.exists()
            && std::fs::read_dir(dir)
                .map(|mut d| d.next().is_some())
                .unwrap_or(false)
        {
            return Err(Error::invalid(
                &context,
                "run",
                "missing: nothing to resume here",
            ));
        }
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let lock = DirLock::acquire(dir)?;
        write_json(&run_path, manifest)?;
        Ok(lock)
    }
}

/// Writes a half of the data unless already there; returns its reference.
fn write_half(dir: &Path, name: &str, half: &Dataset) -> Result<DataRef> {
    let path = dir.join(name);
    let hash = half.content_hash();
    let current = path.exists()
        && read_npz(&path)
            .map(|d| d.content_hash() == hash)
            .unwrap_or(false);
    if !current {
        write_npz(half, &path)?;
    }
    Ok(DataRef { path, hash })
}

fn model_spec(
    classes: &[Arc<dyn ModelClass>],
    iterations: usize,
    seed: u64,
    portfolio: &[serde_json::Value],
) -> Result<ModelTuningSpec> {
    let space = autoselect::autoselect_space(classes)?;
    let names: Vec<String> = classes.iter().map(|c| c.name().to_string()).collect();
    let protocol = Protocol::KFold {
        folds: SURROGATE_FOLDS,
        seed,
    };
    let mut spec = ModelTuningSpec::sobol(&space, &names, iterations, protocol, seed);
    let (fit, _) = super::model_tuner::fit_portfolio(&space, portfolio);
    if !fit.is_empty() {
        spec.portfolio = Some(format!("{} members of the model portfolio", fit.len()));
        spec.initial_design = InitialDesign::List {
            configurations: fit,
        };
    }
    Ok(spec)
}

/// The controller's initial design with its model part (the hyperparameters of
/// `model_space`) from the portfolio: design point i keeps the base design's (Sobol or
/// default) cost and optimizer and takes member i's model, so there are max(base, members)
/// points.
fn with_portfolio_models(
    space: &ConfigSpace,
    model_space: &ConfigSpace,
    base: Vec<Configuration>,
    members: &[Configuration],
) -> Result<Vec<Configuration>> {
    if members.is_empty() || base.is_empty() {
        return Ok(base);
    }
    let n = base.len().max(members.len());
    let joined = |own: &Configuration, member: &Configuration| {
        let mut json: serde_json::Map<String, serde_json::Value> = own
            .iter()
            .filter(|(name, _)| model_space.get(name).is_none())
            .map(|(name, value)| (name.to_string(), value.to_json()))
            .collect();
        for (name, value) in member.iter() {
            json.insert(name.to_string(), value.to_json());
        }
        complete_member(space, &serde_json::Value::Object(json))
    };
    let mut design = Vec::with_capacity(n);
    for i in 0..n {
        let own = &base[i % base.len()];
        let Some(member) = members.get(i) else {
            design.push(own.clone());
            continue;
        };
        // A forbidden pair (LQR with a nonlinear model, say): the next base points' cost and
        // optimizer, then the member's model with the defaults; else the base point alone.
        let point = (0..base.len())
            .map(|k| &base[(i + k) % base.len()])
            .find_map(|b| joined(b, member).ok())
            .or_else(|| joined(&space.default_configuration(), member).ok())
            .unwrap_or_else(|| own.clone());
        design.push(point);
    }
    Ok(design)
}

/// The seed of the k-th bootstrap resample (k ≥ 1).
fn bootstrap_seed(seed: u64, k: usize) -> u64 {
    use rand::Rng as _;
    crate::rng::stream(seed, 0xB007_0000 + k as u64).random()
}

#[allow(clippy::too_many_arguments)]
fn surrogate_stage(
    dir: &Path,
    spec: &ControlTuningSpec,
    classes: &[Arc<dyn ModelClass>],
    half: &Dataset,
    half_ref: &DataRef,
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(Event),
) -> Result<SurrogateSet> {
    let list = dir.join("surrogates.json");
    if list.exists() {
        let set: SurrogateSet = read_json(&list)?;
        progress(Event::Stage(format!(
            "surrogates: {} reused from {}",
            set.surrogates.len(),
            list.display()
        )));
        return Ok(set);
    }
    let sub = dir.join("surrogate");
    progress(Event::Stage(format!(
        "surrogate: tuning over {} ({} trials, {SURROGATE_FOLDS}-fold CV on {} trajectories)",
        spec.surrogate_classes.join(", "),
        spec.surrogate_iterations,
        half.trajectories().len()
    )));
    let tuned = tune_models(
        &sub,
        sub.join("run.json").exists(),
        &model_spec(
            classes,
            spec.surrogate_iterations,
            spec.seed,
            &spec.model_portfolio,
        )?,
        classes,
        half,
        &half_ref.path,
        executor,
        &mut |p| {
            progress(Event::ModelTrial {
                stage: "surrogate",
                progress: p,
            })
        },
    )?;
    let (class, own) = autoselect::split(&tuned.incumbent.config)?;
    let (class, own) = (class.to_string(), own);
    let mut surrogates = vec![SurrogateInfo {
        name: "tuned".into(),
        path: PathBuf::from("surrogate").join("model.json"),
        class: class.clone(),
        config: own.clone(),
        trajectories: vec![],
    }];
    let mut failed = Vec::new();
    if spec.bootstraps > 0 {
        progress(Event::Stage(format!(
            "surrogates: fitting {} bootstrap resamples of the tuned {class}",
            spec.bootstraps
        )));
        std::fs::create_dir_all(dir.join("surrogates"))
            .map_err(|e| Error::io(dir.join("surrogates"), e))?;
        let mut jobs = Vec::new();
        let mut infos = BTreeMap::new();
        for k in 1..=spec.bootstraps {
            let indices = data::bootstrap(half.trajectories().len(), bootstrap_seed(spec.seed, k))?;
            let rel = PathBuf::from("surrogates").join(format!("bootstrap-{k}.json"));
            if !dir.join(&rel).exists() {
                jobs.push(Job::FitSubset {
                    id: k as u64,
                    class: class.clone(),
                    config: own.clone(),
                    data: half_ref.clone(),
                    trajectories: indices.clone(),
                    seed: spec.seed,
                    out: dir.join(&rel),
                });
            }
            infos.insert(
                k,
                SurrogateInfo {
                    name: format!("bootstrap-{k}"),
                    path: rel,
                    class: class.clone(),
                    config: own.clone(),
                    trajectories: indices,
                },
            );
        }
        for r in run_all(executor, jobs)? {
            if let Outcome::Failed { message, .. } = r.outcome {
                let k = r.id as usize;
                progress(Event::Stage(format!(
                    "warning: bootstrap surrogate {k} could not be fitted and is left out: {message}"
                )));
                infos.remove(&k);
                failed.push((k, message));
            }
        }
        failed.sort();
        surrogates.extend(infos.into_values());
    }
    let set = SurrogateSet { surrogates, failed };
    write_json(&list, &set)?;
    Ok(set)
}

fn sysid_model_stage(
    dir: &Path,
    spec: &ControlTuningSpec,
    classes: &[Arc<dyn ModelClass>],
    half: &Dataset,
    half_ref: &DataRef,
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(Event),
) -> Result<PathBuf> {
    let sub = dir.join("sysid-model");
    let model = sub.join("model.json");
    if sub.join("incumbent.json").exists() && model.exists() {
        progress(Event::Stage(format!(
            "two-stage: the controller's model reused from {}",
            model.display()
        )));
        return Ok(model);
    }
    progress(Event::Stage(format!(
        "two-stage: tuning the controller's model over {} ({} trials, {SURROGATE_FOLDS}-fold CV on \
         the {} SysID trajectories)",
        spec.classes.join(", "),
        spec.model_iterations,
        half.trajectories().len()
    )));
    tune_models(
        &sub,
        sub.join("run.json").exists(),
        &model_spec(
            classes,
            spec.model_iterations,
            spec.seed,
            &spec.model_portfolio,
        )?,
        classes,
        half,
        &half_ref.path,
        executor,
        &mut |p| {
            progress(Event::ModelTrial {
                stage: "sysid-model",
                progress: p,
            })
        },
    )?;
    Ok(model)
}

#[derive(Serialize, Deserialize)]
struct SpaceFile {
    space: serde_json::Value,
    initial_design: InitialDesign,
}

fn best<'a>(
    records: impl Iterator<Item = &'a ControlTrialRecord>,
) -> Option<&'a ControlTrialRecord> {
    records
        .filter(|r| r.status == Status::Success)
        .min_by(|a, b| {
            a.score
                .unwrap_or(f64::INFINITY)
                .total_cmp(&b.score.unwrap_or(f64::INFINITY))
                .then(a.id.cmp(&b.id))
        })
}

fn record_of(
    opt: &Optimizer,
    result: JobResult,
    system: &System,
    fixed_class: Option<&str>,
) -> Result<ControlTrialRecord> {
    let trial = opt.trials().get(result.id as usize).ok_or_else(|| {
        Error::invalid(
            "tuner",
            format!("trial {}", result.id),
            "a result for an unknown trial",
        )
    })?;
    let choice = split_config(&trial.config, system)?;
    let model = match (fixed_class, &choice.model) {
        (Some(c), _) => c.to_string(),
        (None, Some((c, _))) => c.clone(),
        (None, None) => String::new(),
    };
    let measured = result.control;
    let (status, score, message) = match (&result.outcome, &measured) {
        (Outcome::Scored { score, .. }, Some(_)) if score.is_finite() => {
            (Status::Success, Some(*score), String::new())
        }
        (Outcome::Scored { score, .. }, Some(_)) => {
            (Status::Crashed, None, format!("non-finite score {score}"))
        }
        (Outcome::Scored { .. }, None) => (
            Status::Crashed,
            None,
            "a score without the control measurements".into(),
        ),
        (Outcome::Failed { status, message }, _) => (*status, None, message.clone()),
        (Outcome::Fitted { .. }, _) => (
            Status::Crashed,
            None,
            "a fit result for a controller evaluation".into(),
        ),
    };
    let m = measured.unwrap_or_default();
    Ok(ControlTrialRecord {
        id: result.id,
        config: trial.config.clone(),
        origin: trial.origin,
        model,
        optimizer: choice.optimizer,
        status,
        score,
        surrogate_scores: m.surrogates.iter().filter_map(|s| s.score).collect(),
        true_score: m.true_dynamics.as_ref().and_then(|t| t.score),
        mean_solve_s: (!m.surrogates.is_empty()).then_some(m.mean_solve_s),
        surrogates: m.surrogates,
        true_dynamics: m.true_dynamics,
        message,
        wall_s: result.wall_s,
        worker: result.worker,
    })
}

/// The controller file of a configuration.
#[allow(clippy::too_many_arguments)]
pub fn controller_file(
    benchmark: &str,
    choice: &ControllerChoice,
    system: &System,
    goal: &[f64],
    gauss_reg: Option<&GaussRegCost>,
    transformers: &Transformers,
    model: PathBuf,
    seed: u64,
) -> ControllerFile {
    let by_name = |names: &[String], w: &[f64]| {
        Weights::ByName(
            names
                .iter()
                .zip(w)
                .map(|(n, v)| (n.clone(), serde_json::json!(v)))
                .collect(),
        )
    };
    let config = match choice.optimizer_config.to_json() {
        serde_json::Value::Object(map) => map,
        _ => Default::default(),
    };
    ControllerFile {
        format: controller_file::FORMAT.into(),
        benchmark: benchmark.into(),
        model: ModelSource::File { path: model },
        cost: QuadraticSpec {
            q: by_name(&system.state_names, &choice.q),
            r: by_name(&system.control_names, &choice.r),
            f: by_name(&system.state_names, &choice.f),
            goal: Some(Weights::List(goal.to_vec())),
            gauss_reg: gauss_reg.map(|g| GaussRegSpec {
                precision: g
                    .precision
                    .chunks(system.n())
                    .map(|row| row.to_vec())
                    .collect(),
                mean: g.mean.clone(),
            }),
        },
        optimizer: OptimizerSpec {
            name: choice.optimizer.clone(),
            config,
        },
        seed,
        state_bounds: transformers.state_bounds.clone(),
        bounds_in_ocp: choice.bounds_in_ocp,
        round: transformers.round,
    }
}

/// Creates (or, with `resume`, reopens) the run directory and tunes the controller until
/// `spec.iterations` trials have finished. `spec`'s class and optimizer names are resolved in
/// `registry` (case-insensitively; the manifest records their registered names).
#[allow(clippy::too_many_arguments)]
pub fn tune_control(
    dir: &Path,
    resume: bool,
    spec: &ControlTuningSpec,
    registry: &Registry,
    data: &Dataset,
    data_path: &Path,
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(Event),
) -> Result<ControlSummary> {
    check_spec(spec)?;
    let bench = registry.benchmark(&spec.benchmark)?;
    let sim = bench.simulator()?;
    let system = sim.system().clone();
    check_system(data, data_path, &spec.benchmark, &system)?;
    let resolve = |names: &[String]| -> Result<Vec<Arc<dyn ModelClass>>> {
        names.iter().map(|n| registry.model_class(n)).collect()
    };
    let classes = resolve(&spec.classes)?;
    let surrogate_classes = resolve(&spec.surrogate_classes)?;
    if classes.is_empty() || surrogate_classes.is_empty() {
        return Err(Error::invalid(CONTEXT, "classes", "no model class chosen"));
    }
    let optimizers = select_optimizers(registry, &spec.optimizers)?;
    if spec.mode == Mode::EndToEnd {
        // Space errors (no usable optimizer, name clashes) before any work.
        let space = control_space_with(
            ModelPart::Tuned(&classes),
            &system,
            &optimizers,
            &spec.transformers,
            &task_goal(&bench.task(), system.n()),
        )?;
        for (i, m) in spec.warm_start.iter().enumerate() {
            complete_member(&space, m).map_err(|e| {
                Error::invalid(CONTEXT, format!("warm-start member {i}"), e.to_string())
            })?;
        }
    }
    let mut spec = spec.clone();
    spec.classes = classes.iter().map(|c| c.name().to_string()).collect();
    spec.surrogate_classes = surrogate_classes
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    spec.optimizers = optimizers.iter().map(|o| o.name().to_string()).collect();
    let spec = &spec;

    let (surrogate_idx, sysid_idx) = split_data(data, spec.mode, spec.seed)?;
    let surrogate_half = data.subset(&surrogate_idx);
    let sysid_half = data.subset(&sysid_idx);
    let manifest = RunManifest {
        format: RUN_FORMAT.into(),
        version: 1,
        mpcfolio_version: env!("CARGO_PKG_VERSION").into(),
        data: DataRef {
            path: std::fs::canonicalize(data_path).map_err(|e| Error::io(data_path, e))?,
            hash: data.content_hash(),
        },
        trajectories: data.trajectories().len(),
        rows: data.total_steps(),
        spec: spec.clone(),
        classes: info_of(classes.iter().map(|c| (c.name(), c.version()))),
        surrogate_classes: info_of(surrogate_classes.iter().map(|c| (c.name(), c.version()))),
        optimizers: info_of(optimizers.iter().map(|o| (o.name(), o.version()))),
        split: Split {
            seed: spec.seed,
            surrogate: surrogate_idx.clone(),
            sysid: sysid_idx.clone(),
            surrogate_hash: surrogate_half.content_hash(),
            sysid_hash: sysid_half.content_hash(),
        },
    };
    let _lock = open_run(dir, resume, &manifest)?;
    let dir = &std::fs::canonicalize(dir).map_err(|e| Error::io(dir, e))?;
    progress(Event::Stage(format!(
        "data: {} trajectories, {} for the surrogate and {} for system identification",
        data.trajectories().len(),
        surrogate_idx.len(),
        sysid_idx.len()
    )));
    let surrogate_ref = write_half(dir, "surrogate-data.npz", &surrogate_half)?;
    let sysid_ref = write_half(dir, "sysid-data.npz", &sysid_half)?;

    let set = surrogate_stage(
        dir,
        spec,
        &surrogate_classes,
        &surrogate_half,
        &surrogate_ref,
        executor,
        progress,
    )?;
    let surrogates: Vec<SurrogateRef> = set
        .surrogates
        .iter()
        .map(|s| SurrogateRef {
            name: s.name.clone(),
            path: dir.join(&s.path),
        })
        .collect();

    let (fixed_model, fixed_class) = match spec.mode {
        Mode::EndToEnd => (None, None),
        Mode::TwoStage => {
            let path = sysid_model_stage(
                dir,
                spec,
                &classes,
                &sysid_half,
                &sysid_ref,
                executor,
                progress,
            )?;
            let class = ModelFile::read(&path)?.class;
            (Some(path), Some(registry.model_class(&class)?))
        }
    };
    let model_part = match &fixed_class {
        Some(c) => ModelPart::Fixed(c.as_ref()),
        None => ModelPart::Tuned(&classes),
    };
    let space = control_space_with(
        model_part,
        &system,
        &optimizers,
        &spec.transformers,
        &task_goal(&bench.task(), system.n()),
    )?;
    for (o, why) in &usable_optimizers(model_part, &optimizers).left_out {
        progress(Event::Stage(format!("optimizer {o} is left out: it {why}")));
    }
    let space_path = dir.join("space.json");
    let initial_design = if space_path.exists() {
        let old: SpaceFile = read_json(&space_path)?;
        if old.space != space.to_json() {
            return Err(Error::invalid(
                space_path.display().to_string(),
                "space",
                "the joint space differs from the one the run started with (a model class or \
                 optimizer changed its space): start a new run",
            ));
        }
        old.initial_design
    } else {
        let design = if !spec.warm_start.is_empty() {
            InitialDesign::List {
                configurations: spec
                    .warm_start
                    .iter()
                    .enumerate()
                    .map(|(i, m)| {
                        complete_member(&space, m).map_err(|e| {
                            Error::invalid(CONTEXT, format!("warm-start member {i}"), e.to_string())
                        })
                    })
                    .collect::<Result<Vec<_>>>()?,
            }
        } else {
            let base = match spec.init {
                Init::Sobol => InitialDesign::smac_sobol(&space, spec.iterations),
                Init::Default => InitialDesign::Default,
            };
            match model_part {
                ModelPart::Tuned(classes) if !spec.model_portfolio.is_empty() => {
                    let model_space = autoselect::autoselect_space(classes)?;
                    let (models, _) =
                        super::model_tuner::fit_portfolio(&model_space, &spec.model_portfolio);
                    let configurations =
                        initial_configurations(&space, &Settings::new(spec.seed, base))?;
                    InitialDesign::List {
                        configurations: with_portfolio_models(
                            &space,
                            &model_space,
                            configurations,
                            &models,
                        )?,
                    }
                }
                _ => base,
            }
        };
        write_json(
            &space_path,
            &SpaceFile {
                space: space.to_json(),
                initial_design: design.clone(),
            },
        )?;
        design
    };
    let space_size = space.len();
    progress(Event::Stage(format!(
        "controller: {} trials over {space_size} hyperparameters ({} mode; optimizers {}; {} \
         surrogate{})",
        spec.iterations,
        spec.mode,
        space
            .get(OPTIMIZER)
            .map(|h| match h.domain() {
                crate::space::Domain::Categorical { choices, .. } => choices
                    .iter()
                    .map(|c| c.as_str().map_or_else(|| c.to_string(), str::to_string))
                    .collect::<Vec<_>>()
                    .join(", "),
                _ => String::new(),
            })
            .unwrap_or_default(),
        surrogates.len(),
        if surrogates.len() == 1 { "" } else { "s" }
    )));

    let (mut proposals, old_proposals) = JsonLog::open::<Proposal>(&dir.join("proposals.jsonl"))?;
    let (mut trials, old_trials) = JsonLog::open::<ControlTrialRecord>(&dir.join("trials.jsonl"))?;
    let mut opt = Optimizer::new(space, Settings::new(spec.seed, initial_design))?;
    let (records, mut requeue) =
        restore_run(&mut opt, &proposals, &old_proposals, &trials, old_trials)?;
    let mut records: BTreeMap<u64, ControlTrialRecord> = records;
    let resumed = records.len();
    let total = spec.iterations;
    let mut asked = opt.trials().len();
    let mut exhausted = false;
    let fixed_name = fixed_class.as_ref().map(|c| c.name().to_string());
    while records.len() < total {
        while executor.running() < executor.capacity()
            && ((asked < total && !exhausted) || !requeue.is_empty())
        {
            let trial = match requeue.pop_front() {
                Some(t) => t,
                None => {
                    let Some(t) = opt.try_ask()? else {
                        exhausted = true;
                        break;
                    };
                    proposals.append(&Proposal {
                        id: t.id,
                        config: t.config.clone(),
                        origin: t.origin,
                    })?;
                    asked += 1;
                    t
                }
            };
            executor.submit(Job::Control(ControlJob {
                id: trial.id,
                benchmark: spec.benchmark.clone(),
                config: trial.config.clone(),
                sysid: sysid_ref.clone(),
                fixed_model: fixed_model.clone(),
                surrogates: surrogates.clone(),
                true_dynamics: true,
                seed: spec.seed,
                transformers: spec.transformers.clone(),
            }))?;
        }
        if executor.running() == 0 {
            break;
        }
        let result = executor.wait()?;
        let id = result.id;
        let record = record_of(&opt, result, &system, fixed_name.as_deref())?;
        opt.tell(record.id, record.status, record.score)?;
        trials.append(&record)?;
        records.insert(record.id, record);
        progress(Event::Trial {
            finished: records.len(),
            total,
            last: &records[&id],
            incumbent: best(records.values()),
        });
    }

    let all: Vec<ControlTrialRecord> = records.into_values().collect();
    let best = best(all.iter()).cloned().ok_or_else(|| {
        Error::invalid(
            dir.display().to_string(),
            "trials",
            format!(
                "none of the {} trials succeeded; see trials.jsonl for their messages",
                all.len()
            ),
        )
    })?;
    let choice = split_config(&best.config, &system)?;
    let model_out = dir.join("controller-model.json");
    match (&fixed_model, &choice.model) {
        (Some(path), _) => {
            let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
            write_atomic_bytes(&model_out, &bytes)?;
        }
        (None, Some((class, own))) => {
            progress(Event::Stage(format!(
                "fitting the incumbent's {class} on the SysID half"
            )));
            executor.submit(Job::Fit {
                id: u64::MAX,
                class: class.clone(),
                config: own.clone(),
                data: sysid_ref.clone(),
                seed: spec.seed,
                out: model_out.clone(),
            })?;
            if let Outcome::Failed { message, .. } = executor.wait()?.outcome {
                return Err(Error::invalid(
                    dir.display().to_string(),
                    "controller-model.json",
                    format!(
                        "refitting the incumbent's model (trial {}) failed: {message}",
                        best.id
                    ),
                ));
            }
        }
        (None, None) => unreachable!("an end-to-end configuration has a model part"),
    }
    let goal = choice.goal(&task_goal(&bench.task(), system.n()));
    let gauss_reg = gauss_reg_cost(&choice, &goal, &sysid_half)?.ok();
    let controller_path = dir.join("controller.json");
    controller_file(
        &spec.benchmark,
        &choice,
        &system,
        &goal,
        gauss_reg.as_ref(),
        &spec.transformers,
        PathBuf::from("controller-model.json"),
        spec.seed,
    )
    .write(&controller_path)?;
    // What `control eval` will do with it; a file that does not build is worth a warning.
    let builds = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        ControllerFile::read(&controller_path)
            .and_then(|f| f.build(registry, bench.clone(), &controller_path))
            .map(|_| ())
    }));
    match builds {
        Ok(Ok(())) => {}
        Ok(Err(e)) => progress(Event::Stage(format!(
            "warning: {} does not build: {e}",
            controller_path.display()
        ))),
        Err(_) => progress(Event::Stage(format!(
            "warning: building {} panicked",
            controller_path.display()
        ))),
    }
    let incumbent = ControlIncumbent {
        trial: best.id,
        config: best.config.clone(),
        model: best.model.clone(),
        optimizer: best.optimizer.clone(),
        score: best.score.expect("the incumbent succeeded"),
        true_score: best.true_score,
        controller: "controller.json".into(),
        controller_model: "controller-model.json".into(),
    };
    write_json(&dir.join("incumbent.json"), &incumbent)?;
    write_atomic_bytes(
        &dir.join("report.md"),
        report(&manifest, &set, &all, &incumbent).as_bytes(),
    )?;
    Ok(ControlSummary {
        trials: all,
        incumbent,
        controller_path,
        resumed,
        surrogates: set.surrogates,
        space_size,
    })
}

fn report(
    manifest: &RunManifest,
    set: &SurrogateSet,
    trials: &[ControlTrialRecord],
    incumbent: &ControlIncumbent,
) -> String {
    let spec = &manifest.spec;
    let mut out = String::new();
    out.push_str("# Control tuning report\n\n");
    out.push_str(&format!(
        "- benchmark: {}, mode {}, seed {}\n- data: `{}` ({} trajectories, {} rows, hash {}); \
         {} for the surrogate, {} for system identification\n- surrogates: {} ({}), tuned over \
         {} in {} trials\n- optimizers: {}\n- trials: {}\n\n",
        spec.benchmark,
        spec.mode,
        spec.seed,
        manifest.data.path.display(),
        manifest.trajectories,
        manifest.rows,
        &manifest.data.hash[..16.min(manifest.data.hash.len())],
        manifest.split.surrogate.len(),
        manifest.split.sysid.len(),
        set.surrogates.len(),
        set.surrogates
            .iter()
            .map(|s| format!("{} {}", s.name, s.class))
            .collect::<Vec<_>>()
            .join(", "),
        spec.surrogate_classes.join(", "),
        spec.surrogate_iterations,
        manifest
            .optimizers
            .iter()
            .map(|o| format!("{} {}", o.name, o.version))
            .collect::<Vec<_>>()
            .join(", "),
        trials.len()
    ));
    out.push_str(&format!(
        "**Incumbent**: trial {} ({} + {}), surrogate score {:.4}, true-dynamics score {}\n\n\
         ```json\n{}\n```\n\n",
        incumbent.trial,
        incumbent.model,
        incumbent.optimizer,
        incumbent.score,
        incumbent
            .true_score
            .map_or("-".to_string(), |s| format!("{s:.4}")),
        serde_json::to_string_pretty(&incumbent.config).expect("serialises")
    ));
    out.push_str(
        "| model | optimizer | trials | succeeded | best surrogate score | its true score |\n\
         |---|---|---|---|---|---|\n",
    );
    let mut groups: BTreeMap<(&str, &str), (usize, usize, Option<&ControlTrialRecord>)> =
        BTreeMap::new();
    for t in trials {
        let e = groups
            .entry((&t.model, &t.optimizer))
            .or_insert((0, 0, None));
        e.0 += 1;
        if let Some(s) = t.score {
            e.1 += 1;
            if e.2.is_none_or(|b| s < b.score.unwrap_or(f64::INFINITY)) {
                e.2 = Some(t);
            }
        }
    }
    for ((model, optimizer), (n, ok, b)) in groups {
        let fmt = |v: Option<f64>| v.map_or("-".to_string(), |s| format!("{s:.4}"));
        out.push_str(&format!(
            "| {model} | {optimizer} | {n} | {ok} | {} | {} |\n",
            fmt(b.and_then(|b| b.score)),
            fmt(b.and_then(|b| b.true_score))
        ));
    }
    out.push_str("\nBest surrogate score so far by trial: ");
    let mut best = f64::INFINITY;
    let curve: Vec<String> = trials
        .iter()
        .map(|t| {
            best = best.min(t.score.unwrap_or(f64::INFINITY));
            format!("{best:.4}")
        })
        .collect();
    out.push_str(&curve.join(" "));
    out.push('\n');
    out
}

#[cfg(test)]
mod tests;
