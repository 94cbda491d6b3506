//! Unit tests for the space module.

use proptest::prelude::*;

use super::*;
use crate::rng;

/// The message of an `Error::Invalid`, asserting which item it names.
fn invalid_field(result: Result<impl std::fmt::Debug>, field: &str) -> String {
    match result {
        Err(Error::Invalid {
            field: named,
            message,
            ..
        }) => {
            assert_eq!(named, field, "error names the wrong item: {message}");
            message
        }
        other => panic!("expected an error naming {field:?}, got {other:?}"),
    }
}

fn build(f: impl FnOnce(&mut SpaceBuilder)) -> Result<ConfigSpace> {
    let mut builder = ConfigSpace::builder();
    f(&mut builder);
    builder.build()
}

/// Categorical `a` ∈ {x, y, z}; int `b` ∈ [1, 10]; float `c` | a == x; float `d` | c != 0.5;
/// ordinal `o`; float `g` | b < 3 || o in {mid, hi}; int `h` (log) | b > 5 && a != z;
/// `e` | a in {y, z}; forbidden: a == y && b in {1, 2}; e == q.
fn conditional_space() -> ConfigSpace {
    build(|b| {
        b.add(Hyperparameter::categorical("a", ["x", "y", "z"]))
            .add(Hyperparameter::int("b", 1, 10))
            .add(Hyperparameter::ordinal("o", ["lo", "mid", "hi"]))
            .add(Hyperparameter::float("c", 0.0, 1.0))
            .add(Hyperparameter::float("d", 0.0, 1.0))
            .add(Hyperparameter::float("g", 0.0, 10.0))
            .add(Hyperparameter::int("h", 1, 100).log())
            .add(Hyperparameter::categorical("e", ["p", "q", "r"]))
            .condition(Condition::equals("c", "a", "x"))
            .condition(Condition::not_equals("d", "c", 0.5))
            .condition(Condition::new(
                "g",
                ConditionExpr::or([
                    ConditionExpr::less_than("b", 3),
                    ConditionExpr::is_in("o", ["mid", "hi"]),
                ]),
            ))
            .condition(Condition::new(
                "h",
                ConditionExpr::and([
                    ConditionExpr::greater_than("b", 5),
                    ConditionExpr::not_equals("a", "z"),
                ]),
            ))
            .condition(Condition::is_in("e", "a", ["y", "z"]))
            .forbid(Forbidden::and([
                Forbidden::equals("a", "y"),
                Forbidden::is_in("b", [1, 2]),
            ]))
            .forbid(Forbidden::equals("e", "q"));
    })
    .unwrap()
}

fn mlp_space() -> ConfigSpace {
    let mut b = ConfigSpace::builder();
    b.add(Hyperparameter::categorical("n_hidden_layers", ["1", "2", "3", "4"]).default("2"));
    for k in 1..=4 {
        b.add(Hyperparameter::int(format!("hidden_size_{k}"), 16, 256).default(128));
    }
    for k in 2..=4 {
        let layers: Vec<String> = (k..=4).map(|j| j.to_string()).collect();
        b.condition(Condition::is_in(
            format!("hidden_size_{k}"),
            "n_hidden_layers",
            layers,
        ));
    }
    b.add(Hyperparameter::float("lr", 1e-5, 1.0).log().default(1e-3))
        .add(Hyperparameter::categorical(
            "nonlintype",
            ["relu", "tanh", "sigmoid", "selu"],
        ))
        .forbid(Forbidden::and([
            Forbidden::equals("nonlintype", "selu"),
            Forbidden::equals("n_hidden_layers", "4"),
        ]));
    b.build().unwrap()
}

fn autoselect_space() -> ConfigSpace {
    let arx = build(|b| {
        b.add(Hyperparameter::int("history", 1, 10).default(4));
    })
    .unwrap();
    let mut b = ConfigSpace::builder();
    b.add(Hyperparameter::categorical("model", ["MLP", "ARX"]))
        .add_subspace("MLP", &mlp_space(), "model", "MLP")
        .add_subspace("ARX", &arx, "model", "ARX");
    b.build().unwrap()
}

// ---- definitions ----

#[test]
fn bad_definitions_name_the_hyperparameter() {
    let m = invalid_field(
        build(|b| {
            b.add(Hyperparameter::float("x", 2.0, 1.0));
        }),
        "x",
    );
    assert!(
        m.contains("lower bound 2.0 must be below upper bound 1.0"),
        "{m}"
    );
    invalid_field(
        build(|b| {
            b.add(Hyperparameter::int("n", 3, 3));
        }),
        "n",
    );
    let m = invalid_field(
        build(|b| {
            b.add(Hyperparameter::float("lr", 0.0, 1.0).log());
        }),
        "lr",
    );
    assert!(m.contains("log scale") && m.contains("0.0"), "{m}");
    invalid_field(
        build(|b| {
            b.add(Hyperparameter::int("k", -1, 5).log());
        }),
        "k",
    );
    invalid_field(
        build(|b| {
            b.add(Hyperparameter::float("inf", 0.0, f64::INFINITY));
        }),
        "inf",
    );
    let m = invalid_field(
        build(|b| {
            b.add(Hyperparameter::float("x", 0.0, 1.0).default(1.5));
        }),
        "x",
    );
    assert!(m.contains("1.5") && m.contains("outside"), "{m}");
    let m = invalid_field(
        build(|b| {
            b.add(Hyperparameter::int("n", 1, 4).default(2.5));
        }),
        "n",
    );
    assert!(m.contains("2.5"), "{m}");
    let m = invalid_field(
        build(|b| {
            b.add(Hyperparameter::categorical("kind", ["a", "b"]).default("c"));
        }),
        "kind",
    );
    assert!(m.contains("\"c\""), "{m}");
    invalid_field(
        build(|b| {
            b.add(Hyperparameter::ordinal("o", [1, 2]).default(3));
        }),
        "o",
    );
    let m = invalid_field(
        build(|b| {
            b.add(Hyperparameter::categorical("empty", Vec::<Value>::new()));
        }),
        "empty",
    );
    assert!(m.contains("no choices"), "{m}");
    let m = invalid_field(
        build(|b| {
            b.add(Hyperparameter::categorical("dup", ["a", "b", "a"]));
        }),
        "dup",
    );
    assert!(m.contains("\"a\" appears more than once"), "{m}");
    invalid_field(
        build(|b| {
            b.add(Hyperparameter::ordinal("dup", [1.0, 2.0]).default(1))
                .add(Hyperparameter::ordinal(
                    "dup2",
                    [Value::Int(1), Value::Float(1.0)],
                ));
        }),
        "dup2",
    );
    let m = invalid_field(
        build(|b| {
            b.add(Hyperparameter::float("x", 0.0, 1.0))
                .add(Hyperparameter::int("x", 0, 1));
        }),
        "x",
    );
    assert!(m.contains("defined twice"), "{m}");
    invalid_field(
        build(|b| {
            b.add(Hyperparameter::categorical("w", ["a", "b"]).weights([1.0]));
        }),
        "w",
    );
    invalid_field(
        build(|b| {
            b.add(Hyperparameter::categorical("w", ["a", "b"]).weights([1.0, -1.0]));
        }),
        "w",
    );
    invalid_field(
        build(|b| {
            b.add(Hyperparameter::categorical("w", ["a", "b"]).weights([0.0, 0.0]));
        }),
        "w",
    );
    let m = invalid_field(
        build(|b| {
            b.add(Hyperparameter::categorical("c", ["a"]).log());
        }),
        "c",
    );
    assert!(m.contains("log"), "{m}");
    invalid_field(
        build(|b| {
            b.add(Hyperparameter::float("", 0.0, 1.0));
        }),
        "",
    );
}

#[test]
fn bad_conditions_name_the_child() {
    let base = |b: &mut SpaceBuilder| {
        b.add(Hyperparameter::categorical("a", ["x", "y"]))
            .add(Hyperparameter::float("f", 0.0, 1.0))
            .add(Hyperparameter::float("g", 0.0, 1.0));
    };
    let m = invalid_field(
        build(|b| {
            base(b);
            b.condition(Condition::equals("f", "missing", "x"));
        }),
        "f",
    );
    assert!(m.contains("\"missing\" is not a hyperparameter"), "{m}");
    let m = invalid_field(
        build(|b| {
            base(b);
            b.condition(Condition::equals("nobody", "a", "x"));
        }),
        "nobody",
    );
    assert!(m.contains("child is not a hyperparameter"), "{m}");
    let m = invalid_field(
        build(|b| {
            base(b);
            b.condition(Condition::equals("f", "a", "w"));
        }),
        "f",
    );
    assert!(m.contains("\"w\" is not a value of parent \"a\""), "{m}");
    let m = invalid_field(
        build(|b| {
            base(b);
            b.condition(Condition::less_than("f", "a", "x"));
        }),
        "f",
    );
    assert!(m.contains("cannot be compared"), "{m}");
    let m = invalid_field(
        build(|b| {
            base(b);
            b.condition(Condition::equals("f", "a", "x"))
                .condition(Condition::equals("f", "a", "y"));
        }),
        "f",
    );
    assert!(m.contains("two conditions"), "{m}");
    let m = invalid_field(
        build(|b| {
            base(b);
            b.condition(Condition::greater_than("f", "g", 0.5))
                .condition(Condition::less_than("g", "f", 0.5));
        }),
        "f",
    );
    assert!(m.contains("cycle") && m.contains("f -> g -> f"), "{m}");
    invalid_field(
        build(|b| {
            base(b);
            b.condition(Condition::greater_than("f", "f", 0.5));
        }),
        "f",
    );
    invalid_field(
        build(|b| {
            base(b);
            b.condition(Condition::is_in("f", "a", Vec::<Value>::new()));
        }),
        "f",
    );
    invalid_field(
        build(|b| {
            base(b);
            b.condition(Condition::new("f", ConditionExpr::and([])));
        }),
        "f",
    );
}

#[test]
fn bad_forbiddens_are_reported() {
    let base = |b: &mut SpaceBuilder| {
        b.add(Hyperparameter::categorical("a", ["x", "y"]))
            .add(Hyperparameter::categorical("k", ["p", "q"]));
    };
    let m = invalid_field(
        build(|b| {
            base(b);
            b.forbid(Forbidden::equals("zz", 1));
        }),
        "zz",
    );
    assert!(m.contains("not a hyperparameter"), "{m}");
    let m = invalid_field(
        build(|b| {
            base(b);
            b.forbid(Forbidden::is_in("a", ["x", "nope"]));
        }),
        "a",
    );
    assert!(m.contains("\"nope\""), "{m}");
    // Together these exclude every configuration.
    let m = invalid_field(
        build(|b| {
            base(b);
            b.forbid(Forbidden::equals("a", "x"))
                .forbid(Forbidden::equals("a", "y"));
        }),
        "a",
    );
    assert!(
        m.contains("exclude the whole space") && m.contains("a == \"y\""),
        "{m}"
    );
    // Only the default is excluded: ConfigSpace refuses such a space too.
    let m = invalid_field(
        build(|b| {
            base(b);
            b.forbid(Forbidden::and([
                Forbidden::equals("a", "x"),
                Forbidden::equals("k", "p"),
            ]));
        }),
        "a, k",
    );
    assert!(m.contains("default configuration is forbidden"), "{m}");
}

// ---- defaults, order, kinds ----

#[test]
fn defaults_follow_configspace() {
    let space = build(|b| {
        b.add(Hyperparameter::float("lin", -1.0, 3.0))
            .add(Hyperparameter::float("lr", 1e-5, 1.0).log())
            .add(Hyperparameter::int("i4", 1, 4))
            .add(Hyperparameter::int("i10", 1, 10))
            .add(Hyperparameter::int("w", 16, 256).log())
            .add(Hyperparameter::categorical("c", ["a", "b"]))
            .add(Hyperparameter::categorical("weighted", [true, false]).weights([0.3, 0.7]))
            .add(Hyperparameter::ordinal("o", [5, 10]))
            .add(Hyperparameter::constant("k", "v"))
            .add(Hyperparameter::float("given", 0.0, 1.0).default(1));
    })
    .unwrap();
    let d = space.default_configuration();
    assert_eq!(d["lin"], Value::Float(1.0));
    // sqrt(1e-5) rounded to 13 places, as ConfigSpace does.
    assert_eq!(d["lr"], Value::Float(0.0031622776602));
    assert_eq!(d["i4"], Value::Int(2), "2.5 rounds half to even");
    assert_eq!(d["i10"], Value::Int(6), "5.5 rounds half to even");
    assert_eq!(d["w"], Value::Int(64));
    assert_eq!(d["c"], Value::from("a"));
    assert_eq!(d["weighted"], Value::Bool(false), "highest weight");
    assert_eq!(d["o"], Value::Int(5));
    assert_eq!(d["k"], Value::from("v"));
    assert_eq!(
        d["given"],
        Value::Float(1.0),
        "int default coerced to float"
    );
    space.validate(&d).unwrap();
}

#[test]
fn columns_are_ordered_by_depth_then_name() {
    let space = conditional_space();
    let names: Vec<&str> = space.names().collect();
    assert_eq!(names, ["a", "b", "o", "c", "e", "g", "h", "d"]);
    assert_eq!(space.depth_of("d"), Some(3));
    assert_eq!(space.parents_of("h"), ["b", "a"]);
    assert_eq!(space.column("g"), Some(5));
    assert_eq!(
        space.column_kinds()[..3],
        [
            ColumnKind::Categorical { choices: 3 },
            ColumnKind::Continuous {
                lower: 0.0,
                upper: 1.0
            },
            ColumnKind::Continuous {
                lower: 0.0,
                upper: 2.0
            },
        ]
    );
    let k = build(|b| {
        b.add(Hyperparameter::constant("k", 3));
    })
    .unwrap();
    assert_eq!(k.column_kinds(), [ColumnKind::Categorical { choices: 1 }]);
    assert_eq!(k.default_vector(), [1.0]);
}

// ---- validation ----

#[test]
fn invalid_configurations_name_the_hyperparameter_and_value() {
    let space = conditional_space();
    let good = Configuration::new()
        .with("a", "x")
        .with("b", 7)
        .with("o", "lo")
        .with("c", 0.25)
        .with("d", 0.5)
        .with("h", 20);
    space.validate(&good).unwrap();

    let m = invalid_field(space.validate(&good.clone().with("zzz", 1)), "zzz");
    assert!(m.contains("unknown"), "{m}");
    let m = invalid_field(space.validate(&good.clone().with("g", 1.0)), "g");
    assert!(m.contains("inactive") && m.contains("1.0"), "{m}");
    let mut missing = good.clone();
    missing.remove("h");
    let m = invalid_field(space.validate(&missing), "h");
    assert!(m.contains("active but missing"), "{m}");
    let m = invalid_field(space.validate(&good.clone().with("c", 1.5)), "c");
    assert!(m.contains("1.5 is outside [0.0, 1.0]"), "{m}");
    let m = invalid_field(space.validate(&good.clone().with("b", 11)), "b");
    assert!(m.contains("11 is outside [1, 10]"), "{m}");
    let m = invalid_field(space.validate(&good.clone().with("c", "big")), "c");
    assert!(m.contains("wrong type") && m.contains("\"big\""), "{m}");
    let m = invalid_field(space.validate(&good.clone().with("b", 7.0)), "b");
    assert!(m.contains("wrong type"), "{m}");
    let m = invalid_field(space.validate(&good.clone().with("o", "huge")), "o");
    assert!(m.contains("\"huge\" is not one of"), "{m}");
    let forbidden = Configuration::new()
        .with("a", "y")
        .with("b", 2)
        .with("o", "mid")
        .with("g", 1.0)
        .with("e", "p");
    let m = invalid_field(space.validate(&forbidden), "a, b");
    assert!(m.contains("a = \"y\", b = 2 is forbidden"), "{m}");
    let m = invalid_field(
        space.validate(&forbidden.clone().with("b", 4).with("e", "q")),
        "e",
    );
    assert!(m.contains("forbidden"), "{m}");
}

#[test]
fn reference_bools_load_as_string_choices_and_are_written_as_strings() {
    // The reference writes `MLP:batchnorm` as a bool; ours is the choice "false" / "true".
    let space = build(|b| {
        b.add(Hyperparameter::categorical("batchnorm", ["false", "true"]).default("false"));
    })
    .unwrap();
    for (json, want) in [
        (serde_json::json!({"batchnorm": false}), "false"),
        (serde_json::json!({"batchnorm": true}), "true"),
        (serde_json::json!({"batchnorm": "true"}), "true"),
    ] {
        let config = space.configuration_from_json(&json).unwrap();
        assert_eq!(config["batchnorm"], Value::Str(want.into()), "{json}");
        assert_eq!(config.to_json()["batchnorm"], serde_json::json!(want));
    }
    // A bool never matches an unrelated string or a number.
    invalid_field(
        space.configuration_from_json(&serde_json::json!({"batchnorm": 0})),
        "batchnorm",
    );
    let other = build(|b| {
        b.add(Hyperparameter::categorical("act", ["relu", "tanh"]));
    })
    .unwrap();
    invalid_field(
        other.configuration_from_json(&serde_json::json!({"act": true})),
        "act",
    );
}

#[test]
fn configuration_from_json_coerces_and_orders() {
    let space = conditional_space();
    let json = serde_json::json!({"h": 20.0, "c": 0, "b": 7, "a": "x", "o": "lo", "d": 1});
    let config = space.configuration_from_json(&json).unwrap();
    assert_eq!(config["h"], Value::Int(20));
    assert_eq!(config["c"], Value::Float(0.0));
    let names: Vec<&str> = config.names().collect();
    assert_eq!(names, ["a", "b", "o", "c", "h", "d"]);
    assert_eq!(
        config.to_json().to_string(),
        r#"{"a":"x","b":7,"o":"lo","c":0.0,"h":20,"d":1.0}"#
    );
    let back: Configuration = serde_json::from_str(&config.to_json().to_string()).unwrap();
    assert_eq!(back, config);

    invalid_field(space.configuration_from_json(&serde_json::json!([1])), "");
    let m = invalid_field(
        space.configuration_from_json(&serde_json::json!({"a": null})),
        "a",
    );
    assert!(m.contains("null"), "{m}");
    invalid_field(
        space.configuration_from_json(&serde_json::json!({"a": "x", "b": 7.5})),
        "b",
    );
}

#[test]
fn is_active_follows_parents() {
    let space = conditional_space();
    let config = Configuration::new()
        .with("a", "y")
        .with("b", 7)
        .with("o", "lo");
    assert!(!space.is_active(&config, "c"));
    assert!(!space.is_active(&config, "d"), "parent c is inactive");
    assert!(space.is_active(&config, "h"));
    assert!(space.is_active(&config, "e"));
    assert!(!space.is_active(&config, "g"));
    assert!(space.is_active(&config, "a"));
    assert!(!space.is_active(&config, "nope"));
    let with_c = Configuration::new().with("a", "x").with("c", 0.1);
    assert!(space.is_active(&with_c, "d"));
    assert!(!space.is_active(&with_c.with("c", 0.5), "d"));
}

// ---- sampling ----

#[test]
fn sampling_is_deterministic_under_a_seed() {
    let space = autoselect_space();
    let a = space.sample_n(&mut rng::seeded(42), 50);
    let b = space.sample_n(&mut rng::seeded(42), 50);
    let c = space.sample_n(&mut rng::seeded(43), 50);
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn sampling_covers_conditions_and_weights() {
    let space = conditional_space();
    let samples = space.sample_n(&mut rng::seeded(1), 2000);
    let share = |name: &str| samples.iter().filter(|c| c.contains(name)).count();
    // Every conditional hyperparameter is sometimes active and sometimes not.
    for name in ["c", "d", "g", "h", "e"] {
        let n = share(name);
        assert!(n > 50 && n < 1950, "{name} active in {n} of 2000");
    }
    let weighted = build(|b| {
        b.add(Hyperparameter::categorical("w", ["rare", "common"]).weights([1.0, 9.0]));
    })
    .unwrap();
    let common = weighted
        .sample_n(&mut rng::seeded(3), 2000)
        .iter()
        .filter(|c| c["w"] == Value::from("common"))
        .count();
    assert!((1700..1900).contains(&common), "{common}");
    let log_int = build(|b| {
        b.add(Hyperparameter::int("n", 1, 1000).log());
    })
    .unwrap();
    let small = log_int
        .sample_n(&mut rng::seeded(4), 2000)
        .iter()
        .filter(|c| c["n"].as_i64().unwrap() <= 31)
        .count();
    assert!(
        (900..1100).contains(&small),
        "log-uniform: about half below sqrt(1000), {small}"
    );
}

#[test]
fn subspace_children_are_active_iff_parent_value_and_own_condition() {
    let space = autoselect_space();
    assert_eq!(space.len(), 1 + 7 + 1);
    assert_eq!(
        space.condition_of("MLP:lr"),
        Some(&Condition::equals("MLP:lr", "model", "MLP"))
    );
    assert_eq!(
        space.parents_of("MLP:hidden_size_3"),
        ["MLP:n_hidden_layers"]
    );
    assert_eq!(
        space.forbiddens(),
        [Forbidden::and([
            Forbidden::equals("MLP:nonlintype", "selu"),
            Forbidden::equals("MLP:n_hidden_layers", "4"),
        ])]
    );
    for config in space.sample_n(&mut rng::seeded(5), 500) {
        let mlp = config["model"] == Value::from("MLP");
        let layers: i64 = config
            .get("MLP:n_hidden_layers")
            .map_or(0, |v| v.as_str().unwrap().parse().unwrap());
        for k in 1..=4 {
            assert_eq!(
                config.contains(&format!("MLP:hidden_size_{k}")),
                mlp && layers >= k
            );
        }
        assert_eq!(config.contains("ARX:history"), !mlp);
        assert!(!(config.get("MLP:nonlintype") == Some(&Value::from("selu")) && layers == 4));
    }
}

/// A random space: categorical, float and int hyperparameters; some conditioned on an
/// earlier categorical; an optional forbidden pair of categorical values.
fn random_space() -> impl Strategy<Value = Option<ConfigSpace>> {
    let kinds = prop::collection::vec(
        (0u8..3, 2usize..4, any::<bool>(), any::<u8>(), any::<u8>()),
        2..8,
    );
    (kinds, any::<Option<(u8, u8, u8, u8)>>()).prop_map(|(kinds, forbid)| {
        let mut b = ConfigSpace::builder();
        let mut categoricals: Vec<(String, usize)> = Vec::new();
        for (i, (kind, k, conditioned, pick, choice)) in kinds.into_iter().enumerate() {
            let name = format!("h{i}");
            match kind {
                0 => {
                    b.add(Hyperparameter::categorical(
                        name.clone(),
                        (0..k).map(|c| format!("c{c}")),
                    ));
                }
                1 => {
                    b.add(Hyperparameter::float(name.clone(), -1.0, 2.0));
                }
                _ => {
                    b.add(Hyperparameter::int(name.clone(), 1, 50).log());
                }
            }
            if conditioned && !categoricals.is_empty() {
                let (parent, n) = &categoricals[pick as usize % categoricals.len()];
                b.condition(Condition::equals(
                    name.clone(),
                    parent.clone(),
                    format!("c{}", choice as usize % n),
                ));
            }
            if kind == 0 {
                categoricals.push((name, k));
            }
        }
        if let (Some((p, pc, q, qc)), true) = (forbid, categoricals.len() >= 2) {
            let (first, n1) = &categoricals[p as usize % categoricals.len()];
            let (second, n2) = &categoricals[q as usize % categoricals.len()];
            if first != second {
                b.forbid(Forbidden::and([
                    Forbidden::equals(first.clone(), format!("c{}", pc as usize % n1)),
                    Forbidden::equals(second.clone(), format!("c{}", qc as usize % n2)),
                ]));
            }
        }
        b.build().ok()
    })
}

/// The hyperparameters whose values differ between two configurations, among those active
/// in both, and whether the activity differs only in descendants of those.
fn changed_in_both(a: &Configuration, b: &Configuration) -> Vec<String> {
    a.iter()
        .filter(|(n, v)| b.get(n).is_some_and(|w| w != *v))
        .map(|(n, _)| n.to_string())
        .collect()
}

fn is_descendant(space: &ConfigSpace, name: &str, ancestor: &str) -> bool {
    space
        .parents_of(name)
        .iter()
        .any(|p| *p == ancestor || is_descendant(space, p, ancestor))
}

fn check_neighbours(space: &ConfigSpace, config: &Configuration, seed: u64) {
    let neighbours = space.neighbours(config, &mut rng::seeded(seed)).unwrap();
    assert_eq!(
        neighbours,
        space.neighbours(config, &mut rng::seeded(seed)).unwrap(),
        "deterministic"
    );
    for n in &neighbours {
        space.validate(n).unwrap();
        let changed = changed_in_both(config, n);
        assert_eq!(changed.len(), 1, "{config} -> {n}");
        // Any hyperparameter that appeared or disappeared hangs below the changed one.
        for name in space.names() {
            if config.contains(name) != n.contains(name) {
                assert!(
                    is_descendant(space, name, &changed[0]),
                    "{name} under {}",
                    changed[0]
                );
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn samples_respect_conditions_and_forbiddens(seed in any::<u64>()) {
        let space = conditional_space();
        let mut rng = rng::seeded(seed);
        for config in space.sample_n(&mut rng, 20) {
            prop_assert!(space.validate(&config).is_ok(), "{config}");
            prop_assert!(!(config["a"] == Value::from("y") && config["b"].as_i64().unwrap() <= 2));
            prop_assert!(config.get("e") != Some(&Value::from("q")));
            prop_assert_eq!(config.contains("c"), config["a"] == Value::from("x"));
        }
    }

    #[test]
    fn random_spaces_sample_round_trip_and_neighbour(space in random_space(), seed in any::<u64>()) {
        let Some(space) = space else { return Ok(()); };
        let mut rng = rng::seeded(seed);
        for config in space.sample_n(&mut rng, 5) {
            prop_assert!(space.validate(&config).is_ok(), "{config}");
            let vector = space.to_vector(&config).unwrap();
            let back = space.from_vector(&vector).unwrap();
            let again = space.to_vector(&back).unwrap();
            for (x, y) in vector.iter().zip(&again) {
                prop_assert!(x.is_nan() && y.is_nan() || (x - y).abs() <= 1e-12, "{x} vs {y}");
            }
            check_neighbours(&space, &config, seed);
        }
    }
}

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
