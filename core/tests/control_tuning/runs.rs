use super::*;

#[test]
fn a_run_writes_its_directory_and_a_controller_that_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let dir = tmp.path().join("run");
    let summary = run(&dir, false, &spec(6), &registry, &data, &data_path).unwrap();
    for f in [
        "run.json",
        "space.json",
        "surrogate-data.npz",
        "sysid-data.npz",
        "surrogate/run.json",
        "surrogate/model.json",
        "surrogates/bootstrap-1.json",
        "surrogates/bootstrap-2.json",
        "surrogates.json",
        "proposals.jsonl",
        "trials.jsonl",
        "incumbent.json",
        "controller.json",
        "controller-model.json",
        "report.md",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    // The split: disjoint halves covering the data.
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    let half = |k: &str| -> Vec<u64> {
        manifest["split"][k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect()
    };
    let (s, i) = (half("surrogate"), half("sysid"));
    assert_eq!((s.len(), i.len()), (4, 4));
    let mut all: Vec<u64> = s.iter().chain(&i).copied().collect();
    all.sort();
    assert_eq!(all, (0..8).collect::<Vec<_>>());
    let set: SurrogateSet =
        serde_json::from_str(&std::fs::read_to_string(dir.join("surrogates.json")).unwrap())
            .unwrap();
    let names: Vec<&str> = set.surrogates.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["tuned", "bootstrap-1", "bootstrap-2"]);
    assert!(set.surrogates[1..]
        .iter()
        .all(|s| s.trajectories.len() == 4));
    assert_eq!(
        std::fs::read_to_string(dir.join("surrogate/trials.jsonl"))
            .unwrap()
            .lines()
            .count(),
        2
    );

    let records = trials(&dir);
    assert_eq!(records.len(), 6);
    assert_eq!(summary.trials.len(), 6);
    for r in &records {
        assert_eq!(r.status, Status::Success, "{r:?}");
        assert_eq!(r.surrogate_scores.len(), 3);
        let plants: Vec<&str> = r.surrogates.iter().map(|e| e.plant.as_str()).collect();
        assert_eq!(
            plants,
            [
                "surrogate:tuned",
                "surrogate:bootstrap-1",
                "surrogate:bootstrap-2"
            ]
        );
        let mut sorted = r.surrogate_scores.clone();
        sorted.sort_by(f64::total_cmp);
        assert_eq!(r.score, Some(sorted[1]), "the median of three");
        assert!(r.true_score.is_some() && r.true_dynamics.is_some());
        assert!(r.mean_solve_s.unwrap() >= 0.0 && r.wall_s > 0.0);
        assert!(!(r.model == "Scaled" && r.optimizer == "LinGain"));
        assert_eq!(r.config["model"].as_str(), Some(r.model.as_str()));
    }
    let best = records
        .iter()
        .filter_map(|r| r.score)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(summary.incumbent.score, best);

    // The controller file builds and, on the true dynamics, scores what its trial logged.
    let path = dir.join("controller.json");
    let file = ControllerFile::read(&path).unwrap();
    assert_eq!(file.optimizer.name, summary.incumbent.optimizer);
    let bench = registry.benchmark("di").unwrap();
    let mut built = file.build(&registry, bench.clone(), &path).unwrap();
    let sim = bench.simulator().unwrap();
    let mut plant = SimulatorPlant::new(di_system(), sim.session().unwrap());
    let task = bench.task();
    let rollout = closed_loop::run(
        &mut plant,
        built.controller.as_mut(),
        Episode {
            task: &task,
            model: built.model.as_ref(),
            state_bounds: None,
            reward: None,
            deadline: None,
        },
    )
    .unwrap();
    let penalty = if rollout.termination.infeasible() {
        INFEASIBLE_PENALTY
    } else {
        0.0
    };
    assert_eq!(Some(rollout.score + penalty), summary.incumbent.true_score);
}

#[test]
fn a_model_portfolio_starts_the_surrogate_and_the_controller_design() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let dir = tmp.path().join("run");
    // 12 trials: a Sobol design of 3 points (SMAC's rule: a quarter of the budget).
    let mut spec = spec(12);
    let scaled = serde_json::json!({"model": "Scaled", "Scaled:gain": 0.75, "Scaled:fail": "no"});
    let lin = serde_json::json!({"model": "Lin", "Lin:ridge": 0.5});
    // Scaled is not a surrogate class: the surrogate's design keeps only the Lin member.
    spec.model_portfolio = vec![scaled.clone(), lin.clone()];
    run(&dir, false, &spec, &registry, &data, &data_path).unwrap();
    let surrogate: Vec<serde_json::Value> =
        std::fs::read_to_string(dir.join("surrogate/trials.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
    let first = surrogate.iter().find(|t| t["id"] == 0).unwrap();
    assert_eq!(first["config"], lin);
    // The controller's first design points take their models from the members, in order,
    // and their costs and optimizers from the Sobol design.
    let records = trials(&dir);
    let by_id = |id: u64| records.iter().find(|t| t.id == id).unwrap();
    for (id, member) in [(0, &scaled), (1, &lin)] {
        let config = by_id(id).config.to_json();
        for (name, value) in member.as_object().unwrap() {
            assert_eq!(&config[name], value, "trial {id}: {name}");
        }
    }
    assert_ne!(
        by_id(0).config.to_json()["x_Q"],
        by_id(1).config.to_json()["x_Q"],
        "the cost weights come from the Sobol points"
    );
}

#[test]
fn a_portfolio_model_forbidden_with_every_optimizer_leaves_its_design_point_as_it_was() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let dir = tmp.path().join("run");
    let mut spec = spec(12);
    // Scaled is forbidden with LinGain, the only optimizer here.
    spec.optimizers = vec!["LinGain".into()];
    let scaled = serde_json::json!({"model": "Scaled", "Scaled:gain": 0.75, "Scaled:fail": "no"});
    let lin = serde_json::json!({"model": "Lin", "Lin:ridge": 0.5});
    spec.model_portfolio = vec![scaled, lin.clone()];
    run(&dir, false, &spec, &registry, &data, &data_path).unwrap();
    let records = trials(&dir);
    let by_id = |id: u64| {
        records
            .iter()
            .find(|t| t.id == id)
            .unwrap()
            .config
            .to_json()
    };
    assert_ne!(
        by_id(0)["model"],
        "Scaled",
        "the forbidden member is not forced in"
    );
    assert_eq!(by_id(1)["model"], "Lin");
    assert_eq!(by_id(1)["Lin:ridge"], lin["Lin:ridge"]);
}

#[test]
fn resume_after_a_kill_continues_like_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let whole = tmp.path().join("whole");
    run(&whole, false, &spec(7), &registry, &data, &data_path).unwrap();

    let cut = tmp.path().join("cut");
    run(&cut, false, &spec(4), &registry, &data, &data_path).unwrap();
    // The kill: the fourth trial's result was lost (its proposal stays) and a line was torn.
    let log = cut.join("trials.jsonl");
    let text = std::fs::read_to_string(&log).unwrap();
    let kept: Vec<&str> = text.lines().take(3).collect();
    std::fs::write(&log, format!("{}\n{{\"id\": 3, \"conf", kept.join("\n"))).unwrap();
    let bootstrap = cut.join("surrogates/bootstrap-1.json");
    let before = std::fs::metadata(&bootstrap).unwrap().modified().unwrap();

    let err = run(&cut, false, &spec(7), &registry, &data, &data_path)
        .err()
        .unwrap()
        .to_string();
    // Core names its field; the host shows it as --resume.
    assert!(err.contains("resume"), "{err}");
    let mut other = spec(7);
    other.bootstraps = 1;
    let err = run(&cut, true, &other, &registry, &data, &data_path)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("bootstraps"), "{err}");

    let resumed = run(&cut, true, &spec(7), &registry, &data, &data_path).unwrap();
    assert_eq!(resumed.resumed, 3);
    let (a, b) = (trials(&whole), trials(&cut));
    assert_eq!(b.len(), 7);
    let ids: std::collections::BTreeSet<u64> = b.iter().map(|t| t.id).collect();
    assert_eq!(ids.len(), 7, "no trial repeated");
    let key = |t: &ControlTrialRecord| {
        (
            t.id,
            t.config.clone(),
            t.status,
            t.score,
            t.surrogate_scores.clone(),
            t.true_score,
        )
    };
    let mut a: Vec<_> = a.iter().map(key).collect();
    let mut b: Vec<_> = b.iter().map(key).collect();
    a.sort_by_key(|k| k.0);
    b.sort_by_key(|k| k.0);
    assert_eq!(a, b, "the resumed run is the uninterrupted one");
    // The surrogates were reused, not refitted or retuned.
    assert_eq!(
        std::fs::metadata(&bootstrap).unwrap().modified().unwrap(),
        before
    );
    assert_eq!(
        std::fs::read_to_string(cut.join("surrogate/trials.jsonl"))
            .unwrap()
            .lines()
            .count(),
        2
    );
}

#[test]
fn two_stage_tunes_the_model_first_and_fixes_it() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let dir = tmp.path().join("run");
    let mut s = spec(3);
    s.mode = Mode::TwoStage;
    s.bootstraps = 0;
    let summary = run(&dir, false, &s, &registry, &data, &data_path).unwrap();
    let fixed =
        mpcfolio_core::tune::model_file::ModelFile::read(&dir.join("sysid-model/model.json"))
            .unwrap();
    let records = trials(&dir);
    assert_eq!(records.len(), 3);
    for r in &records {
        assert!(!r.config.contains("model"), "{:?}", r.config);
        assert_eq!(r.model, fixed.class);
        assert_eq!(r.surrogate_scores.len(), 1);
    }
    assert_eq!(
        std::fs::read(dir.join("controller-model.json")).unwrap(),
        std::fs::read(dir.join("sysid-model/model.json")).unwrap()
    );
    assert_eq!(summary.incumbent.model, fixed.class);
    let path = dir.join("controller.json");
    ControllerFile::read(&path)
        .unwrap()
        .build(&registry, registry.benchmark("di").unwrap(), &path)
        .unwrap();
}

#[test]
fn failing_controllers_and_fits_are_failed_trials_with_reasons() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let dir = tmp.path().join("nan");
    let mut s = spec(2);
    s.optimizers = vec!["NaN".into()];
    let err = run(&dir, false, &s, &registry, &data, &data_path)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("none of the 2 trials succeeded"), "{err}");
    let records = trials(&dir);
    assert_eq!(records.len(), 2);
    for r in &records {
        assert_eq!(r.status, Status::Crashed, "{r:?}");
        assert!(r.score.is_none());
        assert!(
            r.message.contains("controller failed on surrogate:tuned")
                && r.message.contains("non-finite control"),
            "{}",
            r.message
        );
        // What was measured is kept: the episodes ended at step 0.
        assert_eq!(r.surrogates.len(), 3);
        assert!(r.surrogates.iter().all(|e| e.infeasible && e.steps == 1));
    }

    // A model that cannot be fitted is a failed trial naming the class and the reason.
    let system = di_system();
    let classes: Vec<Arc<dyn ModelClass>> = vec![Arc::new(Lin), Arc::new(Scaled)];
    let optimizers: Vec<Arc<dyn OptimizerClass>> = vec![Arc::new(Pd("PD"))];
    let space = control_space(ModelPart::Tuned(&classes), &system, &optimizers).unwrap();
    let mut config = space
        .default_configuration()
        .with("model", "Scaled")
        .with("Scaled:gain", 1.0)
        .with("Scaled:fail", "yes");
    config.remove("Lin:ridge");
    space.validate(&config).unwrap();
    let surrogate = dir.join("surrogate/model.json");
    let job = ControlJob {
        id: 0,
        benchmark: "di".into(),
        config: config.clone(),
        sysid: Some(DataRef {
            path: data_path.clone(),
            hash: data.content_hash(),
        }),
        plan_on_simulator: false,
        plan_substeps: None,
        fixed_model: None,
        surrogates: vec![SurrogateRef {
            name: "tuned".into(),
            path: surrogate.clone(),
        }],
        true_dynamics: true,
        seed: 0,
        progress: None,
        transformers: Default::default(),
        surrogate_quantile: None,
    };
    let (outcome, measured) = evaluate_control(&registry, &job, Some(&data), None);
    match outcome {
        Outcome::Failed { status, message } => {
            assert_eq!(status, Status::Crashed);
            assert!(
                message.contains("fitting Scaled on the SysID half failed")
                    && message.contains("asked to fail"),
                "{message}"
            );
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(measured.unwrap().model, "Scaled");
    // The same configuration without the failure scores.
    let job = ControlJob {
        config: config.with("Scaled:fail", "no"),
        ..job
    };
    let (outcome, measured) = evaluate_control(&registry, &job, Some(&data), None);
    assert!(matches!(outcome, Outcome::Scored { .. }), "{outcome:?}");
    let m = measured.unwrap();
    assert_eq!(m.surrogates.len(), 1);
    assert_eq!(m.true_dynamics.unwrap().plant, "true-dynamics");

    // A deadline its episodes cannot meet stops them after a few steps, timed out; a distant
    // one changes nothing.
    let now = std::time::Instant::now();
    let (outcome, measured) = evaluate_control(&registry, &job, Some(&data), Some(now));
    match outcome {
        Outcome::Failed { status, message } => {
            assert_eq!(status, Status::Timeout);
            assert!(message.contains("stopped at step"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    let stopped = &measured.unwrap().surrogates[0];
    assert_eq!(stopped.termination["kind"], "over-time");
    assert!(stopped.steps < bench_steps(&registry), "{stopped:?}");
    let later = now + std::time::Duration::from_secs(3600);
    let (outcome, _) = evaluate_control(&registry, &job, Some(&data), Some(later));
    assert!(matches!(outcome, Outcome::Scored { .. }), "{outcome:?}");
}

fn bench_steps(registry: &mpcfolio_core::plugin::Registry) -> usize {
    registry.benchmark("di").unwrap().task().steps
}

#[test]
fn with_a_progress_weight_bo_minimises_score_plus_weighted_progress() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let dir = tmp.path().join("run");
    let mut s = spec(6);
    s.progress_weight = 0.5;
    s.surrogate_quantile = 0.75;
    let summary = run(&dir, false, &s, &registry, &data, &data_path).unwrap();
    let mut checked = 0;
    for t in trials(&dir).iter().filter(|t| t.status == Status::Success) {
        // Per surrogate: the task score plus λ·progress; the trial's objective is their
        // quantile 0.75, its score the quantile of the task scores alone.
        assert_eq!(t.surrogates.len(), 3, "trial {}", t.id);
        let objectives: Vec<f64> = t
            .surrogates
            .iter()
            .map(|e| e.score.unwrap() + 0.5 * e.progress.unwrap())
            .collect();
        let q = |x: &[f64]| mpcfolio_core::stats::quantile(x, 0.75);
        assert_eq!(t.objective, Some(q(&objectives)), "trial {}", t.id);
        assert_eq!(t.score, Some(q(&t.surrogate_scores)), "trial {}", t.id);
        // Progress is 0 only for an episode that never counts against the score.
        for e in &t.surrogates {
            assert!(e.progress.unwrap() >= 0.0);
            if e.progress.unwrap() == 0.0 {
                assert_eq!(e.task_score, Some(0.0));
            }
        }
        assert!(t.true_dynamics.as_ref().unwrap().progress.is_some());
        checked += 1;
    }
    assert!(checked > 0);
    // The incumbent is the best objective; the report shows its task score.
    let best = trials(&dir)
        .into_iter()
        .filter(|t| t.objective.is_some())
        .min_by(|a, b| a.objective.unwrap().total_cmp(&b.objective.unwrap()))
        .unwrap();
    assert_eq!(summary.incumbent.trial, best.id);
    assert_eq!(summary.incumbent.score, best.score.unwrap());
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("Spearman"), "{report}");
}
