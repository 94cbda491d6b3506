//! The tuning loop ([`tune_control`]) and its report.

use super::*;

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
        let context = if spec.warm_start_source.is_empty() {
            CONTEXT
        } else {
            &spec.warm_start_source
        };
        for (i, m) in spec.warm_start.iter().enumerate() {
            complete_member(&space, m).map_err(|e| {
                Error::invalid(context, format!("warm-start member {i}"), e.to_string())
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
    let manifest = ControlRunManifest {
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
    let (mut run, _) = RunDir::<ControlTrialRecord>::open(dir, resume, &manifest)?;
    let dir = &run.path.clone();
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
    // Warm-start members that give no model (a control portfolio's never do) plan with the
    // tuned surrogate's configuration, refitted on the SysID half: the best model by CV on
    // this robot's data, where the space's default model is a guess.
    let warm_start = match (&model_part, set.surrogates.first()) {
        (ModelPart::Tuned(classes), Some(s)) if classes.iter().any(|c| c.name() == s.class) => {
            with_model(&spec.warm_start, &autoselect::join(&s.class, &s.config))
        }
        _ => spec.warm_start.clone(),
    };
    let initial_design = open_initial_design(dir, &space, &warm_start, || {
        let base = match spec.init {
            Init::Sobol => InitialDesign::smac_sobol(&space, spec.iterations),
            Init::Default => InitialDesign::Default,
        };
        Ok(match model_part {
            ModelPart::Tuned(classes) if !spec.model_portfolio.is_empty() => {
                let model_space = autoselect::autoselect_space(classes)?;
                let (models, _) =
                    crate::tune::model_tuner::fit_portfolio(&model_space, &spec.model_portfolio);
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
        })
    })?;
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

    let progress_term = progress_cost(spec, &bench.task(), data)?;
    let mut opt = BoOptimizer::new(space, Settings::new(spec.seed, initial_design))?;
    let fixed_name = fixed_class.as_ref().map(|c| c.name().to_string());
    let objective = ControllerObjective {
        spec,
        system: &system,
        sysid: &sysid_ref,
        fixed_model: fixed_model.as_ref(),
        fixed_class: fixed_name.as_deref(),
        surrogates: &surrogates,
        progress: progress_term.as_ref(),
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
            let fitted = refit(
                executor,
                class,
                own.clone(),
                sysid_ref.clone(),
                spec.seed,
                &model_out,
            )?;
            if let Err(message) = fitted {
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
    let gauss_reg = gauss_reg_cost(&choice, &goal, Some(&sysid_half))?.ok();
    let controller_path = dir.join("controller.json");
    controller_file(
        &spec.benchmark,
        &choice,
        &system,
        &goal,
        gauss_reg.as_ref(),
        &spec.transformers,
        ModelSource::File {
            path: PathBuf::from("controller-model.json"),
        },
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

/// BO over controller trials until `iterations` have finished, each one reported as an
/// [`Event::Trial`]: the loop both control tuners share.
pub(super) fn run_controller_trials<O: Objective<Record = ControlTrialRecord>>(
    run: &mut RunDir<ControlTrialRecord>,
    opt: &mut BoOptimizer,
    iterations: usize,
    objective: &O,
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(Event),
) -> Result<Finished<ControlTrialRecord>> {
    let budget = Budget {
        iterations,
        seconds: None,
    };
    run_bo(run, opt, budget, objective, executor, &mut |p| {
        progress(Event::Trial {
            finished: p.finished,
            total: p.total,
            last: p.last,
            incumbent: p.incumbent,
        })
    })
}

/// The control tuner's objective: a joint configuration's closed-loop score on the surrogates
/// (and, logged beside it, on the true dynamics).
struct ControllerObjective<'a> {
    spec: &'a ControlTuningSpec,
    system: &'a System,
    sysid: &'a DataRef,
    fixed_model: Option<&'a PathBuf>,
    fixed_class: Option<&'a str>,
    surrogates: &'a [SurrogateRef],
    progress: Option<&'a ProgressCost>,
}

impl Objective for ControllerObjective<'_> {
    type Record = ControlTrialRecord;

    fn job(&self, trial: &Trial) -> Result<Job> {
        Ok(Job::Control(ControlJob {
            id: trial.id,
            benchmark: self.spec.benchmark.clone(),
            config: trial.config.clone(),
            sysid: Some(self.sysid.clone()),
            plan_on_simulator: false,
            plan_substeps: None,
            fixed_model: self.fixed_model.cloned(),
            surrogates: self.surrogates.to_vec(),
            true_dynamics: true,
            seed: self.spec.seed,
            transformers: self.spec.transformers.clone(),
            progress: self.progress.cloned(),
            surrogate_quantile: (self.spec.surrogate_quantile != REFERENCE_SURROGATE_QUANTILE)
                .then_some(self.spec.surrogate_quantile),
        }))
    }

    fn record(&self, trial: &Trial, result: JobResult) -> Result<ControlTrialRecord> {
        record_of(
            trial,
            result,
            self.system,
            self.fixed_class,
            self.spec.surrogate_quantile,
        )
    }
}

pub(super) fn report(
    manifest: &ControlRunManifest,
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
    out.push_str(&ranking_line(trials));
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

/// Spearman's ρ between the surrogate and the true-dynamics score over the trials that have
/// both: whether the surrogate ranks controllers as the real system does.
pub fn surrogate_ranking(trials: &[ControlTrialRecord]) -> (Option<f64>, usize) {
    let (surrogate, truth): (Vec<f64>, Vec<f64>) = trials
        .iter()
        .filter_map(|t| Some((t.score?, t.true_score?)))
        .unzip();
    (crate::stats::spearman(&surrogate, &truth), surrogate.len())
}

fn ranking_line(trials: &[ControlTrialRecord]) -> String {
    match surrogate_ranking(trials) {
        (Some(rho), n) => format!(
            "\n**Ranking**: Spearman's ρ between surrogate and true-dynamics scores over {n} \
             trials: {rho:.3}\n"
        ),
        (None, n) => format!(
            "\n**Ranking**: Spearman's ρ is undefined over {n} trials (fewer than two, or one \
             side scored every trial the same)\n"
        ),
    }
}

/// `members` with `model`'s keys added to each member that has no `model` key.
pub fn with_model(members: &[serde_json::Value], model: &Configuration) -> Vec<serde_json::Value> {
    members
        .iter()
        .map(|m| match m {
            serde_json::Value::Object(o) if !o.contains_key(MODEL) => {
                let mut o = o.clone();
                for (k, v) in model.iter() {
                    o.insert(k.to_string(), v.to_json());
                }
                serde_json::Value::Object(o)
            }
            other => other.clone(),
        })
        .collect()
}
