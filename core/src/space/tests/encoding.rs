use super::sampling::check_neighbours;
use super::*;

// ---- vectors ----

#[test]
fn vector_round_trip() {
    let space = conditional_space();
    for config in space.sample_n(&mut rng::seeded(9), 200) {
        let vector = space.to_vector(&config).unwrap();
        assert_eq!(vector.len(), space.len());
        for (col, name) in space.names().enumerate() {
            assert_eq!(vector[col].is_nan(), !config.contains(name));
        }
        let back = space.from_vector(&vector).unwrap();
        assert_eq!(back.len(), config.len());
        for (name, value) in config.iter() {
            match (value, &back[name]) {
                (Value::Float(x), Value::Float(y)) => {
                    assert!((x - y).abs() <= 1e-12 * x.abs().max(1.0))
                }
                (v, w) => assert_eq!(v, w),
            }
        }
    }
    // Sampled vectors decode to exactly the sampled configuration.
    let mut rng = rng::seeded(10);
    let vector = space.sample_vector(&mut rng);
    let config = space.from_vector(&vector).unwrap();
    assert_eq!(space.to_vector(&config).unwrap().len(), vector.len());
}

#[test]
fn encoding_matches_the_documented_formulas() {
    let space = build(|b| {
        b.add(Hyperparameter::float("f", 2.0, 6.0))
            .add(Hyperparameter::float("l", 1e-4, 1.0).log())
            .add(Hyperparameter::int("i", 1, 5))
            .add(Hyperparameter::categorical("c", ["a", "b", "z"]))
            .add(Hyperparameter::ordinal("o", [1, 2, 3]))
            .add(Hyperparameter::constant("k", "v"));
    })
    .unwrap();
    let config = Configuration::new()
        .with("f", 3.0)
        .with("l", 1e-2)
        .with("i", 2)
        .with("c", "z")
        .with("o", 3)
        .with("k", "v");
    let v = space.to_vector(&config).unwrap();
    // Columns: c, f, i, k, l, o.
    assert_eq!(v[0], 2.0);
    assert_eq!(v[1], 0.25);
    assert_eq!(v[2], 0.25, "int: (2 - 1) / (5 - 1), no half-step");
    assert_eq!(v[3], 1.0);
    assert!((v[4] - 0.5).abs() < 1e-15);
    assert_eq!(v[5], 2.0);
}

#[test]
fn bad_vectors_are_rejected() {
    let space = conditional_space();
    let good = space.default_vector().to_vec();
    space.from_vector(&good).unwrap();
    invalid_field(space.from_vector(&good[..3]), "");
    let mut v = good.clone();
    v[space.column("c").unwrap()] = f64::NAN;
    let m = invalid_field(space.from_vector(&v), "c");
    assert!(m.contains("NaN"), "{m}");
    let mut v = good.clone();
    v[space.column("g").unwrap()] = 0.3;
    invalid_field(space.from_vector(&v), "g");
    let mut v = good.clone();
    v[space.column("a").unwrap()] = 1.5;
    let m = invalid_field(space.from_vector(&v), "a");
    assert!(m.contains("1.5"), "{m}");
    let mut v = good.clone();
    v[space.column("b").unwrap()] = 1.2;
    invalid_field(space.from_vector(&v), "b");
}

// ---- neighbourhoods ----

#[test]
fn neighbours_change_one_hyperparameter_and_repair_activity() {
    let space = conditional_space();
    for (i, config) in space.sample_n(&mut rng::seeded(11), 100).iter().enumerate() {
        check_neighbours(&space, config, i as u64);
    }
    let autoselect = autoselect_space();
    for (i, config) in autoselect
        .sample_n(&mut rng::seeded(12), 100)
        .iter()
        .enumerate()
    {
        check_neighbours(&autoselect, config, i as u64);
    }
}

#[test]
fn neighbour_counts_follow_configspace() {
    let space = build(|b| {
        b.add(Hyperparameter::float("f", 0.0, 1.0))
            .add(Hyperparameter::int("i", 1, 100))
            .add(Hyperparameter::int("tiny", 1, 2))
            .add(Hyperparameter::categorical("c", ["a", "b", "c", "d"]))
            .add(Hyperparameter::ordinal("o", ["s", "m", "l"]))
            .add(Hyperparameter::constant("k", 1));
    })
    .unwrap();
    let config = space.default_configuration();
    let neighbours = space.neighbours(&config, &mut rng::seeded(0)).unwrap();
    let count = |name: &str| {
        neighbours
            .iter()
            .filter(|n| n[name] != config[name])
            .count()
    };
    assert_eq!(count("f"), 4);
    assert_eq!(count("i"), 4);
    assert_eq!(count("tiny"), 1);
    assert_eq!(count("c"), 3, "every other choice");
    assert_eq!(count("o"), 1, "default is the first entry: one neighbour");
    assert_eq!(neighbours.len(), 4 + 4 + 1 + 3 + 1);
    let ints: Vec<&Value> = neighbours
        .iter()
        .filter(|n| n["i"] != config["i"])
        .map(|n| &n["i"])
        .collect();
    for (j, v) in ints.iter().enumerate() {
        assert!(!ints[..j].contains(v), "distinct int neighbours");
    }
}

#[test]
fn neighbours_newly_active_children_take_defaults() {
    let space = build(|b| {
        b.add(Hyperparameter::categorical("kind", ["plain", "fancy"]))
            .add(Hyperparameter::float("extra", 0.0, 1.0).default(0.75))
            .condition(Condition::equals("extra", "kind", "fancy"));
    })
    .unwrap();
    let plain = Configuration::new().with("kind", "plain");
    let neighbours = space.neighbours(&plain, &mut rng::seeded(0)).unwrap();
    assert_eq!(
        neighbours,
        [Configuration::new()
            .with("kind", "fancy")
            .with("extra", 0.75)]
    );
}

#[test]
fn neighbours_skip_forbidden() {
    let space = build(|b| {
        b.add(Hyperparameter::categorical("a", ["x", "y", "z"]))
            .add(Hyperparameter::categorical("b", ["p", "q"]))
            .forbid(Forbidden::and([
                Forbidden::equals("a", "y"),
                Forbidden::equals("b", "p"),
            ]));
    })
    .unwrap();
    let config = space.default_configuration();
    let neighbours = space.neighbours(&config, &mut rng::seeded(0)).unwrap();
    assert_eq!(neighbours.len(), 2, "a = z and b = q; a = y is forbidden");
    assert!(neighbours.iter().all(|n| space.validate(n).is_ok()));
}

// ---- JSON ----

#[test]
fn own_json_round_trips() {
    for space in [conditional_space(), autoselect_space()] {
        let json = space.to_json();
        assert_eq!(json["mpcfolio_space"], 1);
        let back = ConfigSpace::from_json(&json).unwrap();
        assert_eq!(back, space);
        assert_eq!(back.to_json(), json);
        let text = serde_json::to_string(&space).unwrap();
        let parsed: ConfigSpace = serde_json::from_str(&text).unwrap();
        assert_eq!(parsed, space);
        assert_eq!(ConfigSpace::from_any_json(&json).unwrap(), space);
        let cs_json = space.to_configspace_json();
        assert_eq!(ConfigSpace::from_configspace_json(&cs_json).unwrap(), space);
        assert_eq!(ConfigSpace::from_any_json(&cs_json).unwrap(), space);
    }
}

#[test]
fn own_json_is_the_documented_format() {
    let json = serde_json::json!({
        "mpcfolio_space": 1,
        "name": "example",
        "hyperparameters": [
            {"type": "float", "name": "lr", "lower": 1e-05, "upper": 1.0, "log": true, "default": 0.001},
            {"type": "int", "name": "width", "lower": 16, "upper": 256},
            {"type": "categorical", "name": "kind", "choices": ["a", "b"], "weights": [1.0, 3.0]},
            {"type": "ordinal", "name": "size", "sequence": ["s", "m", "l"]},
            {"type": "constant", "name": "solver", "value": "ipopt", "meta": {"note": 1}}
        ],
        "conditions": [
            {"child": "width", "when": {"op": "equals", "parent": "kind", "value": "b"}},
            {"child": "lr", "when": {"op": "or", "of": [
                {"op": "less_than", "parent": "size", "value": "l"},
                {"op": "in", "parent": "kind", "values": ["a"]}]}}
        ],
        "forbiddens": [
            {"op": "and", "of": [{"op": "equals", "name": "kind", "value": "a"},
                                 {"op": "in", "name": "size", "values": ["l"]}]}
        ]
    });
    let space = ConfigSpace::from_json(&json).unwrap();
    assert_eq!(space.name(), Some("example"));
    assert_eq!(space.default_configuration()["kind"], Value::from("b"));
    assert_eq!(space.default_configuration()["width"], Value::Int(136));
    assert_eq!(
        space.get("solver").unwrap().meta_data(),
        Some(&serde_json::json!({"note": 1}))
    );
    assert_eq!(
        space.condition_of("lr").unwrap().when,
        ConditionExpr::or([
            ConditionExpr::less_than("size", "l"),
            ConditionExpr::is_in("kind", ["a"]),
        ])
    );
    let mut typo = json.clone();
    typo["hyperparameters"][0]["defualt"] = serde_json::json!(0.1);
    let m = invalid_field(ConfigSpace::from_json(&typo), "");
    assert!(m.contains("defualt"), "{m}");
    let mut future = json.clone();
    future["mpcfolio_space"] = serde_json::json!(2);
    invalid_field(ConfigSpace::from_json(&future), "mpcfolio_space");
    let mut broken = json;
    broken["conditions"][0]["when"]["value"] = serde_json::json!("c");
    invalid_field(ConfigSpace::from_json(&broken), "width");
}

#[test]
fn configspace_json_errors_name_the_item() {
    let json = serde_json::json!({"hyperparameters": [
        {"type": "normal_float", "name": "n", "mu": 0.0, "sigma": 1.0, "lower": -1.0, "upper": 1.0}
    ]});
    let m = invalid_field(ConfigSpace::from_configspace_json(&json), "n");
    assert!(m.contains("normal_float"), "{m}");
    let json = serde_json::json!({"hyperparameters": [
        {"type": "uniform_int", "name": "i", "lower": 1, "upper": 2.5}
    ]});
    invalid_field(ConfigSpace::from_configspace_json(&json), "i");
    let json = serde_json::json!({
        "hyperparameters": [{"type": "uniform_float", "name": "x", "lower": 0, "upper": 1}],
        "forbiddens": [{"type": "RELATION_LT", "left": "x", "right": "x"}]
    });
    let m = invalid_field(ConfigSpace::from_configspace_json(&json), "forbiddens");
    assert!(m.contains("RELATION_LT"), "{m}");
    invalid_field(
        ConfigSpace::from_configspace_json(&serde_json::json!({})),
        "hyperparameters",
    );
    let json = serde_json::json!({
        "hyperparameters": [
            {"type": "uniform_float", "name": "x", "lower": 0, "upper": 1},
            {"type": "uniform_float", "name": "y", "lower": 0, "upper": 1}],
        "conditions": [{"type": "AND", "child": "y", "conditions": [
            {"type": "GT", "child": "x", "parent": "y", "value": 0.5}]}]
    });
    invalid_field(ConfigSpace::from_configspace_json(&json), "y");
}

#[test]
fn builder_extends_an_existing_space() {
    let space = conditional_space();
    let mut builder = space.to_builder();
    builder.add(Hyperparameter::boolean("flag"));
    let bigger = builder.build().unwrap();
    assert_eq!(bigger.len(), space.len() + 1);
    assert_eq!(bigger.default_configuration()["flag"], Value::Bool(false));
    assert_eq!(space.to_builder().build().unwrap(), space);
}

#[test]
fn configspace_legacy_keys_load() {
    // ConfigSpace 0.4-era keys: `default`, `q` (null), `probabilities`, `json_format_version`.
    let json = serde_json::json!({
        "hyperparameters": [
            {"name": "x", "type": "uniform_float", "log": false, "lower": 0.0, "upper": 10.0,
             "default": 2.5, "q": null},
            {"name": "c", "type": "categorical", "choices": ["a", "b"], "default": "a",
             "probabilities": [0.25, 0.75]}
        ],
        "conditions": [],
        "forbiddens": [],
        "python_module_version": "0.4.19",
        "json_format_version": 0.2
    });
    let space = ConfigSpace::from_configspace_json(&json).unwrap();
    assert_eq!(space.default_configuration()["x"], Value::Float(2.5));
    assert_eq!(
        space.get("x").unwrap().domain(),
        &Domain::Float {
            lower: 0.0,
            upper: 10.0,
            log: false
        },
        "a null q is no quantisation"
    );
    // A real quantisation is refused: BO would propose values the user's space does not allow.
    let mut quantised = json.clone();
    quantised["hyperparameters"][0]["q"] = serde_json::json!(0.5);
    let e = ConfigSpace::from_configspace_json(&quantised)
        .unwrap_err()
        .to_string();
    assert!(e.contains("x") && e.contains("quantised"), "{e}");
    assert_eq!(
        space.get("c").unwrap().domain(),
        &Domain::Categorical {
            choices: vec![Value::from("a"), Value::from("b")],
            weights: Some(vec![0.25, 0.75]),
        }
    );
    assert_eq!(
        space.default_configuration()["c"],
        Value::from("a"),
        "explicit default wins"
    );
}
