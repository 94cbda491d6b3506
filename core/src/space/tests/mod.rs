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

mod encoding;
mod sampling;
