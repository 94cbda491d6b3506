//! Evaluating one controller configuration (in a worker): fit its model, build its controller
//! and run the task in closed loop on every surrogate and on the true dynamics.

use super::*;

pub(super) struct CachedModel {
    path: PathBuf,
    len: u64,
    modified: Option<SystemTime>,
    class: String,
    model: Arc<dyn Model>,
}

/// Loaded surrogates and fixed models, per worker process: a worker loads each file once.
pub(super) static MODEL_CACHE: Mutex<Vec<CachedModel>> = Mutex::new(Vec::new());
pub(super) const MODEL_CACHE_SIZE: usize = 32;

/// A model file's model and class, loaded once per worker.
pub(super) fn load_model_cached(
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

pub(super) fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

pub(super) fn summarise(
    plant: String,
    r: &Rollout,
    task: &Task,
    dt: f64,
    progress: Option<&ProgressCost>,
) -> EpisodeSummary {
    let infeasible = r.termination.infeasible();
    let score = r.penalised_score();
    let n = r.state_names.len();
    EpisodeSummary {
        plant,
        score: finite(score),
        task_score: finite(r.score),
        progress: progress
            .and_then(|p| task.progress(&r.states, n, dt, &p.scale))
            .and_then(finite),
        infeasible,
        termination: serde_json::to_value(&r.termination).expect("terminations serialise"),
        steps: r.steps(),
        mean_solve_s: r.mean_solve_seconds(),
        fallbacks: r.fallbacks.len(),
        energy: finite(r.controls.iter().map(|u| u * u).sum::<f64>() * dt),
    }
}

/// The GaussRegTransformer's cost of a choice (its quadratic plus the term fitted on the
/// states of `sysid`), or the plain quadratic when the transformer is off.
pub(super) fn gauss_reg_cost(
    choice: &ControllerChoice,
    goal: &[f64],
    sysid: Option<&Dataset>,
) -> Result<std::result::Result<GaussRegCost, QuadraticCost>> {
    let quadratic = QuadraticCost::diagonal(&choice.q, &choice.r, &choice.f, goal)?;
    let Some(weight) = choice.gauss_reg else {
        return Ok(Err(quadratic));
    };
    let Some(sysid) = sysid else {
        return Err(Error::invalid(CONTEXT, GAUSS_REG, GAUSS_REG_NEEDS_DATA));
    };
    let states = sysid
        .trajectories()
        .iter()
        .flat_map(|t| (0..t.len()).map(move |i| t.state(i)));
    GaussRegCost::fit(quadratic, states, weight).map(Ok)
}

/// Why GaussReg is refused without data.
pub(super) const GAUSS_REG_NEEDS_DATA: &str =
    "the GaussReg term is fitted on data, and a controller that plans with the simulator has none";

/// The cost of a choice: its quadratic, plus the GaussRegTransformer's term when on.
pub(super) fn controller_cost(
    choice: &ControllerChoice,
    goal: &[f64],
    sysid: Option<&Dataset>,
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
    sysid: Option<&Dataset>,
    deadline: Option<Instant>,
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
        _ if job.plan_on_simulator => {
            measured.model = "true-dynamics".into();
            let planner = match job.plan_substeps {
                Some(k) => bench.with_substeps(k),
                None => Ok(bench.clone()),
            };
            match planner.and_then(TrueDynamics::new) {
                Ok(m) => Arc::new(m),
                Err(e) => return crashed(e),
            }
        }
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
            let Some(sysid) = sysid else {
                return failed(
                    Status::Invalid,
                    "the configuration has a model part and the job no SysID data".into(),
                    Some(measured),
                );
            };
            match class
                .space()
                .check(own)
                .and_then(|own| class.fit(sysid, &own, job.seed))
            {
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
    let optimizer_config = match optimizer.space().check(&choice.optimizer_config) {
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
    // What is left of the job's time, shared by the waves of episodes its threads run: an
    // episode that cannot end within its share would take the job past its deadline.
    let waves = plants.len().div_ceil(rayon::current_num_threads().max(1)) as u32;
    let share = deadline.map(|d| d.saturating_duration_since(Instant::now()) / waves.max(1));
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
                deadline: share.map(|s| Instant::now() + s),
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
        // The episodes BO is told about: the surrogates', or the simulator's when the
        // controller plans with it.
        let scored = i < job.surrogates.len() || job.plan_on_simulator;
        match r {
            Ok(rollout) => {
                let summary = summarise(
                    name.clone(),
                    &rollout,
                    &task,
                    system.dt,
                    job.progress.as_ref(),
                );
                if scored {
                    solve_total += rollout.solve_seconds.iter().sum::<f64>();
                    steps_total += rollout.steps();
                }
                if first_failure.is_none() {
                    if let Termination::OverTime { .. } = &rollout.termination {
                        first_failure =
                            Some((Status::Timeout, format!("{name}: {}", rollout.termination)));
                    }
                }
                if scored && first_failure.is_none() {
                    if let Termination::ControllerFailed { step, reason } = &rollout.termination {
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
                if i < job.surrogates.len() {
                    measured.surrogates.push(summary);
                } else {
                    measured.true_dynamics = Some(summary);
                }
            }
            Err((status, message)) => {
                if scored && first_failure.is_none() {
                    first_failure = Some((status, format!("{name}: {message}")));
                }
            }
        }
    }
    measured.mean_solve_s = solve_total / steps_total.max(1) as f64;
    if let Some((status, message)) = first_failure {
        return failed(status, message, Some(measured));
    }
    let scored: Vec<&EpisodeSummary> = if job.plan_on_simulator {
        measured.true_dynamics.iter().collect()
    } else {
        measured.surrogates.iter().collect()
    };
    // What BO minimises: per scored episode, the score plus the weighted progress (a job with
    // a progress cost whose episode has none is an error, never a silent drop of the term).
    let scores: Vec<f64> = match &job.progress {
        None => scored.iter().filter_map(|s| s.score).collect(),
        Some(p) => {
            let objective: Option<Vec<f64>> = scored
                .iter()
                .map(|s| Some(s.score? + p.weight * s.progress?))
                .collect();
            match objective {
                Some(o) => o,
                None => {
                    return failed(
                        Status::Crashed,
                        "a surrogate episode has no finite progress for the objective".into(),
                        Some(measured),
                    )
                }
            }
        }
    };
    let q = job
        .surrogate_quantile
        .unwrap_or(REFERENCE_SURROGATE_QUANTILE);
    match crate::stats::try_quantile(&scores, q) {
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
