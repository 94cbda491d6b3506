use super::*;

#[test]
fn joint_space_structure_defaults_and_forbidden_pairs() {
    let classes: Vec<Arc<dyn ModelClass>> = vec![Arc::new(Lin), Arc::new(Scaled)];
    let optimizers: Vec<Arc<dyn OptimizerClass>> =
        vec![Arc::new(Pd("PD")), Arc::new(LinGain), Arc::new(NanOpt)];
    let system = di_system();
    let space = control_space(ModelPart::Tuned(&classes), &system, &optimizers).unwrap();
    let mut names: Vec<&str> = space.names().collect();
    names.sort();
    assert_eq!(
        names,
        [
            "Lin:ridge",
            "LinGain:k",
            "PD:kd",
            "PD:kp",
            "Scaled:fail",
            "Scaled:gain",
            "model",
            "optimizer",
            "u_R",
            "v_F",
            "v_Q",
            "x_F",
            "x_Q"
        ]
    );
    assert_eq!(choices(&space, "model"), ["Lin", "Scaled"]);
    assert_eq!(choices(&space, "optimizer"), ["PD", "LinGain", "NaN"]);
    // Cost weights: log [1e-3, 1e4], default 1.
    for w in ["x_Q", "x_F", "v_Q", "v_F", "u_R"] {
        let hp = space.get(w).unwrap();
        assert!(
            matches!(hp.domain(), Domain::Float { lower, upper, log: true } if *lower == 1e-3 && *upper == 1e4),
            "{w}: {hp:?}"
        );
        assert_eq!(hp.default_value(), Value::Float(1.0));
    }
    // Defaults: the first class and (no iLQR here) the first optimizer.
    let default = space.default_configuration();
    assert_eq!(default["model"].as_str(), Some("Lin"));
    assert_eq!(default["optimizer"].as_str(), Some("PD"));
    // Sub-spaces are conditioned on their choice.
    assert!(space.is_active(&default, "PD:kp"));
    assert!(!space.is_active(&default, "LinGain:k"));
    assert!(!space.is_active(&default, "Scaled:gain"));
    // The one incompatible pair is forbidden, and never sampled; the compatible ones are.
    assert_eq!(space.forbiddens().len(), 1);
    let bad = default
        .clone()
        .with("model", "Scaled")
        .with("Scaled:gain", 1.0)
        .with("Scaled:fail", "no")
        .with("optimizer", "LinGain")
        .with("LinGain:k", 1.0);
    let mut bad = bad;
    bad.remove("Lin:ridge");
    bad.remove("PD:kp");
    bad.remove("PD:kd");
    let err = space.validate(&bad).unwrap_err().to_string();
    assert!(err.contains("forbidden"), "{err}");
    let mut rng = mpcfolio_core::rng::seeded(1);
    let mut seen = std::collections::BTreeSet::new();
    for c in space.sample_n(&mut rng, 2000) {
        let pair = (
            c["model"].as_str().unwrap().to_string(),
            c["optimizer"].as_str().unwrap().to_string(),
        );
        assert_ne!(pair, ("Scaled".to_string(), "LinGain".to_string()));
        seen.insert(pair);
    }
    assert_eq!(seen.len(), 5, "every allowed pair is sampled: {seen:?}");

    // split_config takes a configuration apart.
    let choice = split_config(&default, &system).unwrap();
    assert_eq!(choice.model.as_ref().unwrap().0, "Lin");
    assert_eq!(choice.optimizer, "PD");
    assert_eq!(
        (choice.q, choice.f, choice.r),
        (vec![1.0; 2], vec![1.0; 2], vec![1.0])
    );
    assert_eq!(choice.optimizer_config.len(), 2);

    // iLQR is the default optimizer when registered.
    let with_ilqr: Vec<Arc<dyn OptimizerClass>> = vec![Arc::new(Pd("PD")), Arc::new(Pd("iLQR"))];
    let s = control_space(ModelPart::Tuned(&classes), &system, &with_ilqr).unwrap();
    assert_eq!(
        s.default_configuration()["optimizer"].as_str(),
        Some("iLQR")
    );
    assert!(s.get("iLQR:horizon").is_none() && s.get("iLQR:kp").is_some());

    // A fixed model (two-stage): no model part; optimizers it cannot serve are left out.
    let fixed = control_space(ModelPart::Fixed(&Scaled), &system, &optimizers).unwrap();
    assert!(fixed.get("model").is_none() && fixed.get("Lin:ridge").is_none());
    assert_eq!(choices(&fixed, "optimizer"), ["PD", "NaN"]);
    let fixed = control_space(ModelPart::Fixed(&Lin), &system, &optimizers).unwrap();
    assert_eq!(choices(&fixed, "optimizer"), ["PD", "LinGain", "NaN"]);
    assert!(fixed.forbiddens().is_empty());

    // No usable optimizer is an error naming it; a first class the default optimizer cannot
    // serve moves the model's default.
    let only_linear: Vec<Arc<dyn OptimizerClass>> = vec![Arc::new(LinGain)];
    let nonlinear: Vec<Arc<dyn ModelClass>> = vec![Arc::new(Scaled)];
    let err = control_space(ModelPart::Tuned(&nonlinear), &system, &only_linear)
        .unwrap_err()
        .to_string();
    assert!(err.contains("LinGain") && err.contains("linear"), "{err}");
    let reversed: Vec<Arc<dyn ModelClass>> = vec![Arc::new(Scaled), Arc::new(Lin)];
    let s = control_space(ModelPart::Tuned(&reversed), &system, &only_linear).unwrap();
    assert_eq!(s.default_configuration()["model"].as_str(), Some("Lin"));

    // Dimension names that the space's conventions forbid are sanitised, deterministically.
    let odd = System::new(&["pos x", "vel:x", "θ"], &["force|N"], DT).unwrap();
    let s = control_space(ModelPart::Fixed(&Lin), &odd, &optimizers).unwrap();
    for n in ["pos_x_Q", "vel_x_F", "θ_Q", "force_N_R"] {
        assert!(
            s.get(n).is_some(),
            "{n} missing: {:?}",
            s.names().collect::<Vec<_>>()
        );
    }
    assert_eq!(
        sanitise_names(&["a b".into(), "a_b".into()]),
        ["a_b", "a_b_1"]
    );
    let c = s
        .default_configuration()
        .with("vel_x_Q", 7.0)
        .with("force_N_R", 0.5);
    let choice = split_config(&c, &odd).unwrap();
    assert_eq!((choice.q[1], choice.r[0]), (7.0, 0.5));
}
