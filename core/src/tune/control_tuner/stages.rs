//! The stages before BO: the surrogate models, the two-stage SysID model, and turning trials
//! into records and controller files.

use super::*;

pub(super) fn model_spec(
    classes: &[Arc<dyn ModelClass>],
    iterations: usize,
    seed: u64,
    portfolio: &[serde_json::Value],
    horizon: usize,
) -> Result<ModelTuningSpec> {
    let space = autoselect::autoselect_space(classes)?;
    let names: Vec<String> = classes.iter().map(|c| c.name().to_string()).collect();
    let protocol = Protocol::KFold {
        folds: SURROGATE_FOLDS,
        seed,
    };
    let mut spec = ModelTuningSpec::sobol(&space, &names, iterations, protocol, seed);
    spec.horizon = horizon;
    let (fit, _) = crate::tune::model_tuner::fit_portfolio(&space, portfolio);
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
pub(super) fn with_portfolio_models(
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
pub(super) fn bootstrap_seed(seed: u64, k: usize) -> u64 {
    use rand::Rng as _;
    crate::rng::stream(seed, 0xB007_0000 + k as u64).random()
}

#[allow(clippy::too_many_arguments)]
pub(super) fn surrogate_stage(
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
            spec.surrogate_horizon,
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

pub(super) fn sysid_model_stage(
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
            spec.surrogate_horizon,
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
pub(super) struct SpaceFile {
    pub(super) space: serde_json::Value,
    pub(super) initial_design: InitialDesign,
}

/// A controller trial's record from its unit's result; `quantile` aggregates its surrogates'
/// task scores as the job aggregated their objectives.
pub(super) fn record_of(
    trial: &Trial,
    result: JobResult,
    system: &System,
    fixed_class: Option<&str>,
    quantile: f64,
) -> Result<ControlTrialRecord> {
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
    // The objective is what BO was told; the score stays the reference's task score.
    let surrogate_scores: Vec<f64> = m.surrogates.iter().filter_map(|s| s.score).collect();
    // Planning with the simulator there are no surrogates: its episode is the scored one.
    let scored: Vec<&EpisodeSummary> = if m.surrogates.is_empty() {
        m.true_dynamics.iter().collect()
    } else {
        m.surrogates.iter().collect()
    };
    let scored_scores: Vec<f64> = scored.iter().filter_map(|s| s.score).collect();
    let with_progress = scored.iter().any(|s| s.progress.is_some());
    let (score, objective) = match score {
        Some(objective) if with_progress => (
            crate::stats::try_quantile(&scored_scores, quantile),
            Some(objective),
        ),
        other => (other, None),
    };
    Ok(ControlTrialRecord {
        id: result.id,
        config: trial.config.clone(),
        origin: trial.origin,
        model,
        optimizer: choice.optimizer,
        status,
        score,
        objective,
        surrogate_scores,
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
    model: ModelSource,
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
        model,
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

/// The run's initial design: the one recorded in `space.json` when resuming (the space must
/// not have changed), else the warm-start members when there are any, else `cold()`; a new
/// design is recorded before it is used.
pub(super) fn open_initial_design(
    dir: &Path,
    space: &ConfigSpace,
    warm_start: &[serde_json::Value],
    cold: impl FnOnce() -> Result<InitialDesign>,
) -> Result<InitialDesign> {
    let space_path = dir.join("space.json");
    if space_path.exists() {
        let old: SpaceFile = read_json(&space_path)?;
        if old.space != space.to_json() {
            return Err(Error::invalid(
                space_path.display().to_string(),
                "space",
                "the joint space differs from the one the run started with (a model class or \
                 optimizer changed its space): start a new run",
            ));
        }
        return Ok(old.initial_design);
    }
    let design = if warm_start.is_empty() {
        cold()?
    } else {
        InitialDesign::List {
            configurations: warm_start
                .iter()
                .enumerate()
                .map(|(i, m)| {
                    complete_member(space, m).map_err(|e| {
                        Error::invalid(CONTEXT, format!("warm-start member {i}"), e.to_string())
                    })
                })
                .collect::<Result<Vec<_>>>()?,
        }
    };
    write_json(
        &space_path,
        &SpaceFile {
            space: space.to_json(),
            initial_design: design.clone(),
        },
    )?;
    Ok(design)
}
