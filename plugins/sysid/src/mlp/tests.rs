use super::*;
use crate::common::cartpole;
use mpcfolio_core::plugin::conformance::check_model_class;
use mpcfolio_core::space::{Configuration, Value};

fn config(class: &MlpClass, changes: &[(&str, Value)]) -> Configuration {
    let mut c = class.space().default_configuration();
    for (name, value) in changes {
        c.insert(*name, value.clone());
    }
    // Inactive sizes must be absent for the configuration to be valid.
    let layers: usize = c["n_hidden_layers"].as_str().unwrap().parse().unwrap();
    for k in layers + 1..=4 {
        c.remove(&format!("hidden_size_{k}"));
    }
    for k in 2..=layers {
        let name = format!("hidden_size_{k}");
        if !c.contains(&name) {
            c.insert(name, 128);
        }
    }
    c
}

fn s(v: &str) -> Value {
    Value::from(v)
}

#[test]
fn mlp_space_matches_the_reference() {
    let space = MlpClass::mlp().space();
    let names: Vec<&str> = space.names().collect();
    for name in [
        "n_hidden_layers",
        "hidden_size_1",
        "hidden_size_2",
        "hidden_size_3",
        "hidden_size_4",
        "nonlintype",
        "lr",
        "batchnorm",
    ] {
        assert!(names.contains(&name), "{name} missing from {names:?}");
    }
    assert_eq!(space.len(), 8);
    let default = space.default_configuration();
    assert_eq!(default["n_hidden_layers"], s("2"));
    assert_eq!(default["hidden_size_1"], Value::Int(128));
    assert_eq!(default["hidden_size_2"], Value::Int(128));
    assert!(!default.contains("hidden_size_3"));
    assert_eq!(default["nonlintype"], s("relu"));
    assert_eq!(default["lr"], Value::Float(1e-3));
    assert_eq!(default["batchnorm"], s("false"));
    assert!(space.get("lr").unwrap().is_log());
    let four = config(&MlpClass::mlp(), &[("n_hidden_layers", s("4"))]);
    space.validate(&four).unwrap();
    for k in 1..=4 {
        assert!(space.is_active(&four, &format!("hidden_size_{k}")));
    }
    let one = config(&MlpClass::mlp(), &[("n_hidden_layers", s("1"))]);
    assert!(!space.is_active(&one, "hidden_size_2"));
    let ar = MlpClass::armlp().space();
    assert_eq!(ar.len(), 9);
    assert_eq!(ar.default_configuration()["history"], Value::Int(4));
    assert_eq!(MlpClass::armlp().name(), "ARMLP");
    let names: Vec<String> = classes().iter().map(|c| c.name().to_string()).collect();
    assert_eq!(names, ["MLP", "ARMLP"]);
}

#[test]
fn mlp_conformance_across_configurations() {
    let data = cartpole(10, 30, 1);
    let class = MlpClass::mlp().with_epochs(3);
    let mut configs = Vec::new();
    for act in ["relu", "tanh", "sigmoid", "selu"] {
        configs.push(config(
            &class,
            &[
                ("n_hidden_layers", s("1")),
                ("hidden_size_1", Value::Int(24)),
                ("nonlintype", s(act)),
            ],
        ));
    }
    configs.push(config(
        &class,
        &[
            ("n_hidden_layers", s("4")),
            ("hidden_size_1", Value::Int(40)),
            ("hidden_size_2", Value::Int(17)),
            ("hidden_size_3", Value::Int(64)),
            ("hidden_size_4", Value::Int(16)),
            ("nonlintype", s("tanh")),
        ],
    ));
    configs.push(config(
        &class,
        &[("batchnorm", s("true")), ("nonlintype", s("sigmoid"))],
    ));
    configs.push(config(
        &class,
        &[
            ("n_hidden_layers", s("4")),
            ("batchnorm", s("true")),
            ("nonlintype", s("selu")),
            ("lr", Value::Float(1e-2)),
        ],
    ));
    check_model_class(&class, &data, &configs).unwrap();
}

#[test]
fn armlp_conformance_across_histories() {
    let data = cartpole(10, 30, 1);
    let class = MlpClass::armlp().with_epochs(3);
    let configs = vec![
        config(&class, &[("history", Value::Int(1))]),
        config(
            &class,
            &[
                ("history", Value::Int(5)),
                ("nonlintype", s("tanh")),
                ("n_hidden_layers", s("1")),
            ],
        ),
        config(
            &class,
            &[
                ("history", Value::Int(5)),
                ("batchnorm", s("true")),
                ("nonlintype", s("selu")),
            ],
        ),
    ];
    check_model_class(&class, &data, &configs).unwrap();
}

#[test]
fn single_precision_batches_agree_with_double() {
    let data = cartpole(10, 30, 1);
    let class = MlpClass::armlp().with_epochs(3);
    for changes in [
        vec![("history", Value::Int(2))],
        vec![
            ("history", Value::Int(3)),
            ("batchnorm", s("true")),
            ("nonlintype", s("tanh")),
            ("n_hidden_layers", s("3")),
        ],
    ] {
        let model = class
            .fit_checked(&data, &config(&class, &changes), 0)
            .unwrap();
        let (d, m, rows) = (model.state_dim(), 1, 600);
        let states: Vec<f64> = (0..rows * d).map(|i| (i as f64 * 0.37).sin()).collect();
        let controls: Vec<f64> = (0..rows * m).map(|i| 5.0 * (i as f64).cos()).collect();
        let (mut a, mut b) = (vec![0.0; rows * d], vec![0.0; rows * d]);
        model.predict_batch(&states, &controls, &mut a);
        model.predict_batch_f32(&states, &controls, &mut b);
        // The change x⁺ − x agrees to f32 rounding; the history rows are copied exactly.
        let mut worst: f64 = 0.0;
        for r in 0..rows {
            for j in 0..d {
                let (x, da, db) = (states[r * d + j], a[r * d + j], b[r * d + j]);
                if j >= 4 {
                    assert_eq!(da, db);
                }
                let scale = (da - x).abs().max(1e-3);
                worst = worst.max((da - db).abs() / scale);
            }
        }
        assert!(worst < 1e-4, "{changes:?}: relative difference {worst}");
        // A row's result does not depend on its batch.
        let mut one = vec![0.0; d];
        model.predict_batch_f32(&states[d * 300..d * 301], &controls[300..301], &mut one);
        assert_eq!(one, b[d * 300..d * 301]);
    }
}

/// One-step RMSE of a model over every transition of `data`.
fn one_step_rmse(model: &dyn Model, data: &Dataset) -> f64 {
    let (n, d) = (data.system().n(), model.state_dim());
    let (mut se, mut count) = (0.0, 0);
    for traj in data.trajectories() {
        for t in 0..traj.len() - 1 {
            let mut s = vec![0.0; d];
            model.state_at(traj, t, &mut s);
            let mut next = vec![0.0; d];
            model.predict_batch(&s, traj.control(t), &mut next);
            for (p, x) in next[..n].iter().zip(traj.state(t + 1)) {
                se += (p - x).powi(2);
            }
            count += 1;
        }
    }
    (se / count as f64).sqrt()
}

#[test]
fn mlp_learns_cart_pole_dynamics() {
    let train = cartpole(30, 60, 3);
    let test = cartpole(5, 60, 4);
    // The "no change" baseline x⁺ = x.
    let (mut se, mut count) = (0.0, 0);
    for traj in test.trajectories() {
        for t in 0..traj.len() - 1 {
            for j in 0..4 {
                se += (traj.state(t + 1)[j] - traj.state(t)[j]).powi(2);
            }
            count += 1;
        }
    }
    let baseline = (se / count as f64).sqrt();
    for class in [MlpClass::mlp(), MlpClass::armlp()] {
        let class = class.with_epochs(100);
        let model = class
            .fit_checked(&train, &class.space().default_configuration(), 0)
            .unwrap();
        let rmse = one_step_rmse(model.as_ref(), &test);
        assert!(
            rmse < 0.3 * baseline,
            "{}: one-step RMSE {rmse} vs no-change baseline {baseline}",
            class.name()
        );
    }
}

#[test]
fn mlp_load_rejects_a_mismatched_configuration() {
    let data = cartpole(4, 20, 1);
    let class = MlpClass::mlp().with_epochs(1);
    let default = class.space().default_configuration();
    let model = class.fit_checked(&data, &default, 1).unwrap();
    let params = model.parameters();
    let other = config(&class, &[("nonlintype", s("tanh"))]);
    let err = class
        .load_checked(data.system(), &other, &params)
        .err()
        .unwrap();
    assert!(err.to_string().contains("does not match"), "{err}");
    class
        .load_checked(data.system(), &default, &params)
        .unwrap();
    assert!(class
        .load_checked(data.system(), &default, &serde_json::json!({}))
        .is_err());
}

#[test]
fn mlp_fit_is_seeded() {
    let data = cartpole(4, 20, 1);
    let class = MlpClass::mlp().with_epochs(2);
    let default = class.space().default_configuration();
    let p = |seed| {
        class
            .fit_checked(&data, &default, seed)
            .unwrap()
            .parameters()
    };
    assert_eq!(p(5), p(5));
    assert_ne!(p(5), p(6));
}

#[test]
fn mlp_huge_learning_rate_fails_cleanly_or_stays_finite() {
    let data = cartpole(4, 20, 1);
    let class = MlpClass::mlp().with_epochs(5);
    let c = config(
        &class,
        &[("lr", Value::Float(1.0)), ("batchnorm", s("true"))],
    );
    if let Ok(model) = class.fit_checked(&data, &c, 0) {
        let traj = &data.trajectories()[0];
        let mut s = vec![0.0; 4];
        model.state_at(traj, 0, &mut s);
        let mut next = vec![0.0; 4];
        model.predict_batch(&s, traj.control(0), &mut next);
        assert!(next.iter().all(|v| v.is_finite()));
    }
}
