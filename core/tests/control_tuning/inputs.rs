use super::*;

#[test]
fn bad_inputs_are_refused_before_any_trial() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let err = |s: &ControlTuningSpec, d: &Dataset, name: &str| {
        let dir = tmp.path().join(name);
        let e = run(&dir, false, s, &registry, d, &data_path)
            .err()
            .unwrap()
            .to_string();
        assert!(!dir.join("trials.jsonl").exists(), "{name}: {e}");
        e
    };
    // Data of another system: the message names both.
    let other_system = System::new(&["p", "q"], &["u"], DT).unwrap();
    let other = Dataset::new(
        other_system.clone(),
        data.trajectories()
            .iter()
            .map(|t| {
                Trajectory::new(
                    &other_system,
                    (0..t.len()).flat_map(|i| t.state(i).to_vec()).collect(),
                    (0..t.len()).flat_map(|i| t.control(i).to_vec()).collect(),
                )
                .unwrap()
            })
            .collect(),
        Provenance::default(),
    )
    .unwrap();
    let e = err(&spec(2), &other, "system");
    assert!(
        e.contains("\"p\"") && e.contains("\"x\"") && e.contains("di"),
        "{e}"
    );
    let e = err(&spec(0), &data, "iters");
    // Core names the spec's fields (the host maps them to --iters, --surrogate-iters).
    assert!(e.contains("iterations"), "{e}");
    let mut s = spec(2);
    s.surrogate_iterations = 0;
    assert!(err(&s, &data, "siters").contains("surrogate_iterations"));
    let mut s = spec(2);
    s.benchmark = "nope".into();
    assert!(err(&s, &data, "bench").contains("unknown benchmark"));
    let mut s = spec(2);
    s.optimizers = vec!["Quantum".into()];
    assert!(err(&s, &data, "opt").contains("unknown optimizer"));
    let mut s = spec(2);
    s.optimizers = vec!["LinGain".into()];
    s.classes = vec!["Scaled".into()];
    assert!(err(&s, &data, "pair").contains("needs a linear model"));
    let e = err(&spec(2), &dataset(4), "few");
    assert!(e.contains("at least 6 trajectories"), "{e}");
    let mut s = spec(2);
    s.progress_weight = -0.5;
    let e = err(&s, &data, "lambda");
    assert!(e.contains("progress_weight") && e.contains("-0.5"), "{e}");
}

#[test]
fn a_progress_cost_needs_a_goal_set() {
    let data = dataset(8);
    let reward = Task {
        initial_state: vec![0.0, 0.0],
        steps: 10,
        score: TaskScore::RewardSum { offset: 10.0 },
    };
    let mut s = spec(2);
    s.progress_weight = 0.1;
    let e = progress_cost(&s, &reward, &data).unwrap_err().to_string();
    assert!(
        e.contains("progress_weight") && e.contains("0.1") && e.contains("no goal set"),
        "{e}"
    );
    s.progress_weight = 0.0;
    assert_eq!(progress_cost(&s, &reward, &data).unwrap(), None);
    // Scales are the data's state ranges.
    s.progress_weight = 0.1;
    let di = registry().benchmark("di").unwrap().task();
    let cost = progress_cost(&s, &di, &data).unwrap().unwrap();
    let (ranges, _) = data.ranges();
    for (scale, (lo, hi)) in cost.scale.iter().zip(&ranges) {
        assert!(*scale > 0.0 && (scale - (hi - lo)).abs() < 1e-12);
    }
}

fn all_transformers() -> Transformers {
    Transformers {
        gauss_reg: true,
        tunable_goal: vec![GoalRange {
            state: "x".into(),
            lower: -0.5,
            upper: 0.5,
        }],
        state_bounds: vec![StateBound {
            state: "x".into(),
            lower: -10.0,
            upper: 10.0,
        }],
        round: true,
    }
}

#[test]
fn transformers_extend_the_space_and_reach_the_controller_file() {
    let system = di_system();
    let classes: Vec<Arc<dyn ModelClass>> = vec![Arc::new(Lin), Arc::new(Scaled)];
    let optimizers: Vec<Arc<dyn OptimizerClass>> = vec![Arc::new(Pd("PD"))];
    let t = all_transformers();
    let space = control_space_with(
        ModelPart::Tuned(&classes),
        &system,
        &optimizers,
        &t,
        &[0.2, 0.0],
    )
    .unwrap();
    for name in [GAUSS_REG, GAUSS_REG_WEIGHT, "x_goal", STATE_BOUNDS] {
        assert!(space.get(name).is_some(), "{name} missing");
    }
    assert!(space.get("v_goal").is_none());
    let default = space.default_configuration();
    assert_eq!(default["x_goal"].as_f64(), Some(0.2));
    assert!(
        !default.contains(GAUSS_REG_WEIGHT),
        "inactive while gauss_reg is false"
    );
    // PD does not enforce state bounds: keeping them in its problem is forbidden.
    let keep = default.clone().with(STATE_BOUNDS, "keep");
    assert!(space.validate(&keep).is_err());
    let on = default
        .clone()
        .with(GAUSS_REG, "true")
        .with(GAUSS_REG_WEIGHT, 3.0)
        .with("x_goal", -0.25);
    space.validate(&on).unwrap();
    let choice = split_config(&on, &system).unwrap();
    assert_eq!(choice.gauss_reg, Some(3.0));
    assert_eq!(choice.goal, [(0, -0.25)]);
    assert_eq!(choice.goal(&[0.2, 0.0]), [-0.25, 0.0]);
    assert!(!choice.bounds_in_ocp);
    // A goal range or a bound on a state that does not exist is named.
    let mut bad = all_transformers();
    bad.tunable_goal[0].state = "y".into();
    let err = control_space_with(
        ModelPart::Tuned(&classes),
        &system,
        &optimizers,
        &bad,
        &[0.0; 2],
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("tunable_goal y") && err.contains("x, v"),
        "{err}"
    );

    // A whole run: every trial leaves the bounds out of PD's problem; the controller file
    // holds the fitted GaussReg term, the bounds and the rounding, and builds.
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(12);
    let data_path = write_data(tmp.path(), &data);
    let mut s = spec(6);
    s.optimizers = vec!["PD".into()];
    s.bootstraps = 0;
    s.transformers = all_transformers();
    let dir = tmp.path().join("run");
    run(&dir, false, &s, &registry, &data, &data_path).unwrap();
    let records = trials(&dir);
    assert_eq!(records.len(), 6);
    assert!(records
        .iter()
        .all(|r| r.config.get(STATE_BOUNDS).and_then(|v| v.as_str()) == Some("delete")));
    // A trial with the GaussReg term on fits it on the SysID data and scores.
    let job = ControlJob {
        id: 99,
        benchmark: "di".into(),
        config: on.clone(),
        sysid: Some(DataRef {
            path: data_path.clone(),
            hash: data.content_hash(),
        }),
        plan_on_simulator: false,
        plan_substeps: None,
        fixed_model: None,
        surrogates: vec![SurrogateRef {
            name: "tuned".into(),
            path: dir.join("surrogate/model.json"),
        }],
        true_dynamics: true,
        seed: 0,
        progress: None,
        transformers: all_transformers(),
        surrogate_quantile: None,
    };
    let (outcome, _) = evaluate_control(&registry, &job, Some(&data), None);
    assert!(matches!(outcome, Outcome::Scored { .. }), "{outcome:?}");
    let path = dir.join("controller.json");
    let file = ControllerFile::read(&path).unwrap();
    assert!(file.round && !file.bounds_in_ocp);
    assert_eq!(file.state_bounds, all_transformers().state_bounds);
    let incumbent = records
        .iter()
        .filter(|r| r.score.is_some())
        .min_by(|a, b| a.score.partial_cmp(&b.score).unwrap())
        .unwrap();
    let gauss_on = incumbent.config.get(GAUSS_REG).and_then(|v| v.as_str()) == Some("true");
    assert_eq!(file.cost.gauss_reg.is_some(), gauss_on);
    let bench = registry.benchmark("di").unwrap();
    let mut built = file.build(&registry, bench, &path).unwrap();
    assert_eq!(
        built.state_bounds,
        Some(vec![(-10.0, 10.0), (f64::NEG_INFINITY, f64::INFINITY)])
    );
    let mut u = [0.5];
    built.controller.control(&[1.3, -0.2], &mut u);
    assert_eq!(u[0], u[0].round(), "rounded: {u:?}");
}
