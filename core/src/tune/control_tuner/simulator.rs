//! Control tuning with the benchmark's own simulator as the controller's model ("true
//! dynamics"): no data, no surrogates and no model part. Every trial is one closed-loop episode
//! on the simulator, planned with the simulator, and its task score is what BO minimises (plus
//! λ·progress). It is the low-fidelity inner loop of co-design, and the baseline of what a
//! perfect model would give.

use super::*;

/// The `run.json` format of a simulator-planned control tuning.
pub const SIMULATOR_RUN_FORMAT: &str = "mpcfolio-control-run-simulator/1";

/// What a simulator-planned tuning was asked to do. Everything but `iterations` must match on
/// `--resume`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimulatorTuningSpec {
    pub benchmark: String,
    pub iterations: usize,
    pub optimizers: Vec<String>,
    pub init: Init,
    pub seed: u64,
    /// Tunable goal, state bounds and rounding (GaussReg needs data and is refused).
    #[serde(default)]
    pub transformers: Transformers,
    /// (Partial) joint configurations evaluated first, in order, instead of the `init` design.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warm_start: Vec<serde_json::Value>,
    /// λ of score + λ·progress; progress scales every state by 1, so that runs on different
    /// bodies (co-design) weigh distance alike.
    #[serde(default)]
    pub progress_weight: f64,
    /// The planner's simulator steps per time step (None: the benchmark's own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan_substeps: Option<usize>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SimulatorRunManifest {
    pub format: String,
    pub mpcfolio_version: String,
    pub spec: SimulatorTuningSpec,
    pub optimizers: Vec<ClassInfo>,
}

impl Manifest for SimulatorRunManifest {
    const FORMAT: &'static str = SIMULATOR_RUN_FORMAT;

    fn format(&self) -> &str {
        &self.format
    }

    fn iterations(&self) -> usize {
        self.spec.iterations
    }

    fn check_resume(&self, asked: &Self, same: &Same) -> Result<()> {
        let (old, new) = (&self.spec, &asked.spec);
        same.text("benchmark", old.benchmark.clone(), new.benchmark.clone())?;
        same.json("optimizers", &self.optimizers, &asked.optimizers)?;
        same.json("init", &old.init, &new.init)?;
        same.json("seed", &old.seed, &new.seed)?;
        same.json("transformers", &old.transformers, &new.transformers)?;
        same.json("warm_start", &old.warm_start, &new.warm_start)?;
        same.json(
            "progress_weight",
            &old.progress_weight,
            &new.progress_weight,
        )?;
        same.json("plan_substeps", &old.plan_substeps, &new.plan_substeps)
    }
}

/// Creates (or, with `resume`, reopens) the run directory and tunes a simulator-planned
/// controller until `spec.iterations` trials have finished. Writes `controller.json` (model
/// `true-dynamics`), `incumbent.json` and `report.md`.
pub fn tune_control_on_simulator(
    dir: &Path,
    resume: bool,
    spec: &SimulatorTuningSpec,
    registry: &Registry,
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(Event),
) -> Result<ControlSummary> {
    if spec.iterations == 0 {
        return Err(Error::invalid(
            CONTEXT,
            "iterations",
            "must be at least 1, got 0",
        ));
    }
    if !(spec.progress_weight.is_finite() && spec.progress_weight >= 0.0) {
        return Err(Error::invalid(
            CONTEXT,
            "progress_weight",
            format!("must be finite and ≥ 0, got {}", spec.progress_weight),
        ));
    }
    if spec.plan_substeps == Some(0) {
        return Err(Error::invalid(
            CONTEXT,
            "plan_substeps",
            "must be at least 1, got 0",
        ));
    }
    if spec.transformers.gauss_reg {
        return Err(Error::invalid(CONTEXT, "gauss_reg", GAUSS_REG_NEEDS_DATA));
    }
    let bench = registry.benchmark(&spec.benchmark)?;
    let optimizers = select_optimizers(registry, &spec.optimizers)?;
    let trials = SimulatorTrials::new(
        bench.as_ref(),
        spec.progress_weight,
        spec.plan_substeps,
        spec.seed,
        spec.transformers.clone(),
    )?;
    let space = trials.space(bench.as_ref(), &optimizers)?;
    let system = trials.system.clone();
    let goal = task_goal(&bench.task(), system.n());
    let mut spec = spec.clone();
    spec.optimizers = optimizers.iter().map(|o| o.name().to_string()).collect();
    let spec = &spec;
    let manifest = SimulatorRunManifest {
        format: SIMULATOR_RUN_FORMAT.into(),
        mpcfolio_version: env!("CARGO_PKG_VERSION").into(),
        spec: spec.clone(),
        optimizers: info_of(optimizers.iter().map(|o| (o.name(), o.version()))),
    };
    let (mut run, _) = RunDir::<ControlTrialRecord>::open(dir, resume, &manifest)?;
    let dir = &run.path.clone();
    let initial_design = open_initial_design(dir, &space, &spec.warm_start, || {
        Ok(match spec.init {
            Init::Sobol => InitialDesign::smac_sobol(&space, spec.iterations),
            Init::Default => InitialDesign::Default,
        })
    })?;
    let space_size = space.len();
    progress(Event::Stage(format!(
        "controller: {} trials over {space_size} hyperparameters, planned with the simulator \
         of {}",
        spec.iterations, spec.benchmark
    )));
    let mut opt = BoOptimizer::new(space, Settings::new(spec.seed, initial_design))?;
    let objective = SimulatorObjective {
        benchmark: &spec.benchmark,
        trials,
    };
    let Finished {
        records: all,
        best,
        resumed,
    } = run_controller_trials(
        &mut run,
        &mut opt,
        spec.iterations,
        &objective,
        executor,
        progress,
    )?;
    let choice = split_config(&best.config, &system)?;
    let controller_path = dir.join("controller.json");
    controller_file(
        &spec.benchmark,
        &choice,
        &system,
        &choice.goal(&goal),
        None,
        &spec.transformers,
        ModelSource::TrueDynamics,
        spec.seed,
    )
    .write(&controller_path)?;
    let incumbent = ControlIncumbent {
        trial: best.id,
        config: best.config.clone(),
        model: "true-dynamics".into(),
        optimizer: best.optimizer.clone(),
        score: best.score.expect("the incumbent succeeded"),
        true_score: best.true_score,
        controller: "controller.json".into(),
        controller_model: String::new(),
    };
    write_json(&dir.join("incumbent.json"), &incumbent)?;
    write_atomic_bytes(
        &dir.join("report.md"),
        simulator_report(spec, &all, &incumbent).as_bytes(),
    )?;
    Ok(ControlSummary {
        trials: all,
        incumbent,
        controller_path,
        resumed,
        surrogates: Vec::new(),
        space_size,
    })
}

/// The jobs and records of simulator-planned trials, whatever benchmark each trial runs on:
/// one closed-loop episode planned with the benchmark's own simulator. Co-design's joint mode
/// gives every trial its own design's benchmark.
pub struct SimulatorTrials {
    /// The system every trial's benchmark shares (state and control names).
    pub system: System,
    pub progress: Option<ProgressCost>,
    pub plan_substeps: Option<usize>,
    pub seed: u64,
    pub transformers: Transformers,
}

impl SimulatorTrials {
    /// For `benchmark`'s task and system, with λ = `progress_weight` (every state scaled by 1,
    /// so that trials on different bodies weigh distance alike).
    pub fn new(
        benchmark: &dyn Benchmark,
        progress_weight: f64,
        plan_substeps: Option<usize>,
        seed: u64,
        transformers: Transformers,
    ) -> Result<SimulatorTrials> {
        let system = benchmark.simulator()?.system().clone();
        let n = system.n();
        let progress = progress_term(
            progress_weight,
            benchmark.name(),
            &benchmark.task(),
            &system.state_names,
            || vec![1.0; n],
        )?;
        Ok(SimulatorTrials {
            system,
            progress,
            plan_substeps,
            seed,
            transformers,
        })
    }

    /// The controller's space (no model part) for `benchmark`'s task.
    pub fn space(
        &self,
        benchmark: &dyn Benchmark,
        optimizers: &[Arc<dyn OptimizerClass>],
    ) -> Result<ConfigSpace> {
        control_space_with(
            ModelPart::Simulator,
            &self.system,
            optimizers,
            &self.transformers,
            &task_goal(&benchmark.task(), self.system.n()),
        )
    }

    /// The job of trial `id`: `config` (a controller) on `benchmark`.
    pub fn job(&self, id: u64, benchmark: &str, config: &Configuration) -> Job {
        Job::Control(ControlJob {
            id,
            benchmark: benchmark.to_string(),
            config: config.clone(),
            sysid: None,
            plan_on_simulator: true,
            plan_substeps: self.plan_substeps,
            fixed_model: None,
            surrogates: Vec::new(),
            true_dynamics: true,
            seed: self.seed,
            transformers: self.transformers.clone(),
            progress: self.progress.clone(),
            surrogate_quantile: None,
        })
    }

    /// The record of a trial whose configuration is its controller.
    pub fn record(&self, trial: &Trial, result: JobResult) -> Result<ControlTrialRecord> {
        let mut record = record_of(
            trial,
            result,
            &self.system,
            None,
            REFERENCE_SURROGATE_QUANTILE,
        )?;
        record.model = "true-dynamics".into();
        Ok(record)
    }
}

struct SimulatorObjective<'a> {
    benchmark: &'a str,
    trials: SimulatorTrials,
}

impl Objective for SimulatorObjective<'_> {
    type Record = ControlTrialRecord;

    fn job(&self, trial: &Trial) -> Result<Job> {
        Ok(self.trials.job(trial.id, self.benchmark, &trial.config))
    }

    fn record(&self, trial: &Trial, result: JobResult) -> Result<ControlTrialRecord> {
        self.trials.record(trial, result)
    }
}

fn simulator_report(
    spec: &SimulatorTuningSpec,
    trials: &[ControlTrialRecord],
    incumbent: &ControlIncumbent,
) -> String {
    let succeeded = trials.iter().filter(|t| t.score.is_some()).count();
    let mut best = f64::INFINITY;
    let curve: Vec<String> = trials
        .iter()
        .map(|t| {
            best = best.min(t.score.unwrap_or(f64::INFINITY));
            format!("{best:.4}")
        })
        .collect();
    format!(
        "# Control tuning report (planned with the simulator)\n\n- benchmark: {}, seed {}\n- \
         optimizers: {}\n- trials: {} ({succeeded} succeeded)\n\n**Incumbent**: trial {} ({}), \
         score {:.4}\n\n```json\n{}\n```\n\nBest score so far by trial: {}\n",
        spec.benchmark,
        spec.seed,
        spec.optimizers.join(", "),
        trials.len(),
        incumbent.trial,
        incumbent.optimizer,
        incumbent.score,
        serde_json::to_string_pretty(&incumbent.config).expect("serialises"),
        curve.join(" ")
    )
}
