//! Joint co-design (`mode = joint`): one BO over a space that holds both the design's
//! parameters (named `design:<name>`) and the controller's (cost weights, optimizer and its
//! settings). Each trial is one design with one controller: the design is written and checked,
//! and its controller runs one closed-loop episode planned with the design's own simulator.
//! The budget is the nested mode's episodes, designs × inner iterations, so the two modes
//! compare at equal simulation cost. A design that is infeasible (a constraint broken, a
//! validation failed) is answered at once by [`ScreenedExecutor`], no controller run.
//!
//! Each trial is a record of `designs.jsonl` (its design's parameters as `config`, its
//! controller as `controller`), so the finalists, the Pareto front and the report are the
//! nested mode's; a finalist's re-tuning starts from its own trial's controller.

use super::run::{CodesignSpec, DesignRecord, DesignStatus};
use super::{design_benchmark_name, Designer, Realised};
use crate::bo::optimizer::{BoOptimizer, InitialDesign, Settings, Status, Trial};
use crate::plugin::Registry;
use crate::space::{ConfigSpace, Configuration};
use crate::tune::bo_run::{run_bo, Budget, Finished, Objective, RunDir, TrialProgress};
use crate::tune::control_tuner::{complete_member, select_optimizers, SimulatorTrials};
use crate::tune::worker::{Executor, Job, JobResult, Outcome};
use crate::Result;
use std::cell::RefCell;
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;

/// The prefix of the design's hyperparameters in the joint space.
pub const DESIGN_HYPERPARAMETER: &str = "design:";

/// The joint space: the design's hyperparameters, prefixed, then the controller's with their
/// conditions and forbidden clauses.
pub fn joint_space(design: &ConfigSpace, control: &ConfigSpace) -> Result<ConfigSpace> {
    let mut b = ConfigSpace::builder();
    b.name("Design and controller");
    for hp in design.hyperparameters() {
        b.add(
            hp.clone()
                .with_name(format!("{DESIGN_HYPERPARAMETER}{}", hp.name())),
        );
    }
    b.add_all(control.hyperparameters().iter().cloned());
    for c in control.conditions() {
        b.condition(c.clone());
    }
    for f in control.forbiddens() {
        b.forbid(f.clone());
    }
    b.build()
}

/// A joint configuration's design part (with the design file's names) and controller part.
pub fn split_joint(config: &Configuration) -> (Configuration, Configuration) {
    let mut design = Configuration::new();
    let mut controller = Configuration::new();
    for (name, value) in config.iter() {
        match name.strip_prefix(DESIGN_HYPERPARAMETER) {
            Some(p) => design.insert(p, value.clone()),
            None => controller.insert(name, value.clone()),
        };
    }
    (design, controller)
}

/// An executor that answers the trials of infeasible designs itself (`Invalid`, with the
/// reason), so that no controller runs on them, and passes every other job on.
struct ScreenedExecutor<'a> {
    inner: &'a mut dyn Executor,
    refused: &'a RefCell<BTreeMap<u64, String>>,
    answered: VecDeque<JobResult>,
}

impl Executor for ScreenedExecutor<'_> {
    fn capacity(&self) -> usize {
        self.inner.capacity()
    }

    fn submit(&mut self, job: Job) -> Result<()> {
        let id = job.id();
        match self.refused.borrow().get(&id) {
            Some(reason) => {
                self.answered.push_back(JobResult {
                    id,
                    outcome: Outcome::Failed {
                        status: Status::Invalid,
                        message: reason.clone(),
                    },
                    wall_s: 0.0,
                    worker: 0,
                    control: None,
                });
                Ok(())
            }
            None => self.inner.submit(job),
        }
    }

    fn wait(&mut self) -> Result<JobResult> {
        match self.answered.pop_front() {
            Some(r) => Ok(r),
            None => self.inner.wait(),
        }
    }

    fn running(&self) -> usize {
        self.inner.running() + self.answered.len()
    }
}

struct JointObjective<'a> {
    root: &'a Path,
    spec: &'a CodesignSpec,
    designer: &'a dyn Designer,
    trials: &'a SimulatorTrials,
    /// Trials whose design is infeasible, with the reason.
    refused: &'a RefCell<BTreeMap<u64, String>>,
    /// What each submitted trial's design weighs (for its record).
    realised: RefCell<BTreeMap<u64, Realised>>,
}

pub(super) fn design_dir(id: u64) -> String {
    format!("designs/{id:03}")
}

impl Objective for JointObjective<'_> {
    type Record = DesignRecord;

    fn job(&self, trial: &Trial) -> Result<Job> {
        let (design, controller) = split_joint(&trial.config);
        let values = self.spec.design.values(&design)?;
        let ddir = self.root.join(design_dir(trial.id));
        let refuse = |why: String| {
            self.refused.borrow_mut().insert(trial.id, why);
        };
        // A refused trial's job is answered by the screened executor, never run.
        let benchmark = match self
            .designer
            .realise(&self.spec.design.params, &values, &ddir)
        {
            Err(e) => {
                refuse(e.to_string());
                String::new()
            }
            Ok(r) => {
                if let Some(why) = self.spec.design.broken_constraint(&r) {
                    refuse(why);
                }
                let benchmark = design_benchmark_name(self.designer.robot(), &r.file);
                self.realised.borrow_mut().insert(trial.id, r);
                benchmark
            }
        };
        Ok(self.trials.job(trial.id, &benchmark, &controller))
    }

    fn record(&self, trial: &Trial, result: JobResult) -> Result<DesignRecord> {
        let (design, controller) = split_joint(&trial.config);
        let realised = self.realised.borrow_mut().remove(&trial.id);
        let mut record = DesignRecord {
            id: trial.id,
            config: design,
            origin: trial.origin,
            status: DesignStatus::Infeasible,
            reason: String::new(),
            score: None,
            objective: None,
            total_mass: realised.as_ref().map(|r| r.total_mass),
            total_effort: realised.as_ref().map(|r| r.total_effort),
            energy: None,
            inner_curve: Vec::new(),
            warm_started_from: Vec::new(),
            portfolio_start: false,
            cold_curve: Vec::new(),
            episode_steps: 0,
            wall_s: result.wall_s,
            dir: design_dir(trial.id),
            controller: Some(controller.clone()),
        };
        if let Some(why) = self.refused.borrow_mut().remove(&trial.id) {
            record.reason = why;
            return Ok(record);
        }
        let sub = Trial {
            config: controller,
            ..trial.clone()
        };
        let t = self.trials.record(&sub, result)?;
        record.status = match t.status {
            Status::Success => DesignStatus::Success,
            Status::Invalid => DesignStatus::Infeasible,
            _ => DesignStatus::Failed,
        };
        record.reason = t.message.clone();
        record.score = t.score;
        record.objective = t.objective;
        record.inner_curve = vec![t.score];
        if let Some(e) = &t.true_dynamics {
            record.energy = e.energy;
            record.episode_steps = e.steps;
        }
        record.wall_s = t.wall_s;
        Ok(record)
    }
}

/// Runs (or resumes) the joint search in `run`: `total` trials.
#[allow(clippy::too_many_arguments)]
pub(super) fn run_joint(
    run: &mut RunDir<DesignRecord>,
    spec: &CodesignSpec,
    designer: &dyn Designer,
    design_space: &ConfigSpace,
    registry: &Registry,
    executor: &mut dyn Executor,
    total: usize,
    progress: &mut dyn FnMut(TrialProgress<DesignRecord>),
) -> Result<Finished<DesignRecord>> {
    let root = run.path.clone();
    let stock = registry.benchmark(designer.robot())?;
    let trials = SimulatorTrials::new(
        stock.as_ref(),
        spec.progress_weight,
        spec.plan_substeps,
        spec.seed,
        Default::default(),
    )?;
    let optimizers = select_optimizers(registry, &spec.optimizers)?;
    let control_space = trials.space(stock.as_ref(), &optimizers)?;
    let space = joint_space(design_space, &control_space)?;
    // The default design with the default controller, then with each control portfolio
    // member, before the Sobol points.
    let default_design = design_space.default_configuration();
    let mut members = Vec::new();
    let controllers = std::iter::once(Ok(control_space.default_configuration())).chain(
        spec.control_start
            .iter()
            .map(|m| complete_member(&control_space, m)),
    );
    for controller in controllers {
        let mut joint = controller?;
        for (name, value) in default_design.iter() {
            joint.insert(format!("{DESIGN_HYPERPARAMETER}{name}"), value.clone());
        }
        let joint = space.complete_from_json(&joint.to_json(), false)?;
        if !members.contains(&joint) {
            members.push(joint);
        }
    }
    let InitialDesign::Sobol { n } = InitialDesign::smac_sobol(&space, total) else {
        unreachable!("smac_sobol is a Sobol design")
    };
    let n = n.max(members.len()).min(total);
    let initial =
        InitialDesign::portfolio(members, n, InitialDesign::Sobol { n }, &space, spec.seed)?;
    let mut opt = BoOptimizer::new(space, Settings::new(spec.seed, initial))?;
    let refused = RefCell::new(BTreeMap::new());
    let objective = JointObjective {
        root: &root,
        spec,
        designer,
        trials: &trials,
        refused: &refused,
        realised: RefCell::new(BTreeMap::new()),
    };
    let mut screened = ScreenedExecutor {
        inner: executor,
        refused: &refused,
        answered: VecDeque::new(),
    };
    run_bo(
        run,
        &mut opt,
        Budget {
            iterations: total,
            seconds: None,
        },
        &objective,
        &mut screened,
        progress,
    )
}
