//! Compatibility with the real ConfigSpace package: the fixtures in
//! `tests/fixtures/configspace/` were written by `scripts/gen_configspace_fixtures.py` with
//! ConfigSpace 1.2.0 (`basic`, `conditional`, `autoselect`) and 0.6.1 (`legacy_autompc`).
//!
//! Convention differences checked explicitly here:
//! - NEQ on an inactive parent: ConfigSpace treats the child as active, we do not
//!   (`conditional`'s last configuration).
//! - ConfigSpace rounds float values to 13 decimal places but keeps the unrounded vector,
//!   so values and vectors agree with ours to about 1e-9, not bit for bit.
//! - ConfigSpace 0.x encoded ints with a half-step, `(v - l + 0.5) / (u - l + 1)`, and
//!   constants as 0; we (and 1.x) use `(v - l) / (u - l)` and 1.

use std::path::PathBuf;

use mpcfolio_core::space::{
    Condition, ConditionExpr, ConfigSpace, Configuration, Domain, Forbidden, Hyperparameter,
    SpaceBuilder, Value,
};
use serde_json::Value as Json;

const TOLERANCE: f64 = 1e-8;

fn fixture_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/configspace")
}

fn read_json(name: &str) -> Json {
    let path = fixture_dir().join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

struct Fixture {
    name: &'static str,
    json: Json,
    expected: Json,
    space: ConfigSpace,
}

fn load(name: &'static str) -> Fixture {
    let json = read_json(&format!("{name}.json"));
    let expected = read_json(&format!("{name}.expected.json"));
    let space = ConfigSpace::from_configspace_json(&json)
        .unwrap_or_else(|e| panic!("{name}: ConfigSpace's file does not load: {e}"));
    Fixture {
        name,
        json,
        expected,
        space,
    }
}

fn value(json: &Json) -> Value {
    Value::from_json(json).unwrap_or_else(|| panic!("{json} is not a scalar"))
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= TOLERANCE * a.abs().max(b.abs()).max(1.0)
}

fn values_close(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Float(x), Value::Float(y)) => close(*x, *y),
        _ => a == b,
    }
}

fn expected_vector(json: &Json) -> Vec<f64> {
    json.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

fn assert_vectors_close(ours: &[f64], theirs: &[f64], what: &str) {
    assert_eq!(ours.len(), theirs.len(), "{what}");
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert!(
            a.is_nan() && b.is_nan() || close(*a, *b),
            "{what}: column {i}: ours {a}, ConfigSpace {b}"
        );
    }
}

/// Names, types, defaults and parents as ConfigSpace reports them.
fn check_definitions(f: &Fixture) {
    let order: Vec<&str> = f.expected["order"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    let ours: Vec<&str> = f.space.names().collect();
    assert_eq!(ours, order, "{}: column order", f.name);
    for (name, info) in f.expected["hyperparameters"].as_object().unwrap() {
        let hp = f.space.get(name).unwrap();
        assert_eq!(hp.type_name(), info["type"], "{}: {name}", f.name);
        assert_eq!(
            hp.default_value(),
            value(&info["default"]),
            "{}: {name} default",
            f.name
        );
        let mut parents = f.space.parents_of(name);
        parents.sort_unstable();
        let mut theirs: Vec<&str> = info["parents"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p.as_str().unwrap())
            .collect();
        theirs.sort_unstable();
        assert_eq!(parents, theirs, "{}: parents of {name}", f.name);
    }
}

fn check_default_configuration(f: &Fixture) {
    let ours = f.space.default_configuration();
    let theirs = f.expected["default_configuration"].as_object().unwrap();
    assert_eq!(ours.len(), theirs.len(), "{}: {ours}", f.name);
    for (name, json) in theirs {
        assert_eq!(
            ours.get(name),
            Some(&value(json)),
            "{}: default {name}",
            f.name
        );
    }
    assert_eq!(
        f.space
            .configuration_from_json(&f.expected["default_configuration"])
            .unwrap(),
        ours
    );
}

/// Our encoding of ConfigSpace's recorded configurations equals its `get_array()`, and our
/// decoding of its vectors gives its values.
fn check_configurations(f: &Fixture) {
    for (i, record) in f.expected["configurations"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        let what = format!("{} configuration {i}", f.name);
        let quirk: Vec<&str> = record["active_with_inactive_parent"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap())
            .collect();
        let mut theirs = expected_vector(&record["vector"]);
        let mut values = record["values"].clone();
        if !quirk.is_empty() {
            // ConfigSpace keeps these active although a parent is inactive; we reject them…
            let err = f
                .space
                .configuration_from_json(&values)
                .unwrap_err()
                .to_string();
            assert!(
                err.contains(quirk[0]) && err.contains("inactive"),
                "{what}: {err}"
            );
            // …and agree on everything else once they are dropped.
            for name in &quirk {
                values.as_object_mut().unwrap().remove(*name);
                theirs[f.space.column(name).unwrap()] = f64::NAN;
            }
        }
        let config = f
            .space
            .configuration_from_json(&values)
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        let vector = f.space.to_vector(&config).unwrap();
        assert_vectors_close(&vector, &theirs, &what);

        let mut active: Vec<&str> = f.space.active_names(&vector);
        active.sort_unstable();
        let mut expected_active: Vec<&str> = record["active"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap())
            .filter(|n| !quirk.contains(n))
            .collect();
        expected_active.sort_unstable();
        assert_eq!(active, expected_active, "{what}: active set");

        let decoded = f.space.from_vector(&theirs).unwrap();
        assert_eq!(decoded.len(), config.len(), "{what}");
        for (name, v) in config.iter() {
            assert!(
                values_close(&decoded[name], v),
                "{what}: {name}: {} vs {v}",
                decoded[name]
            );
        }
    }
}

/// Written as ConfigSpace writes it, read back identical.
fn check_round_trip(f: &Fixture, written_by_1x: bool) {
    let written = f.space.to_configspace_json();
    if written_by_1x {
        assert_eq!(
            written, f.json,
            "{}: our writer differs from ConfigSpace's",
            f.name
        );
    }
    let back = ConfigSpace::from_configspace_json(&written).unwrap();
    assert_eq!(back, f.space, "{}", f.name);
    assert_eq!(back.to_configspace_json(), written, "{}", f.name);
    let text = serde_json::to_string_pretty(&written).unwrap();
    assert_eq!(
        ConfigSpace::from_configspace_json_str(&text).unwrap(),
        f.space
    );
    // And through our own format.
    assert_eq!(ConfigSpace::from_json(&f.space.to_json()).unwrap(), f.space);
}

fn check_all(name: &'static str) -> Fixture {
    let f = load(name);
    check_definitions(&f);
    check_default_configuration(&f);
    check_configurations(&f);
    check_round_trip(&f, !name.starts_with("legacy"));
    f
}

fn space(f: impl FnOnce(&mut SpaceBuilder)) -> ConfigSpace {
    let mut b = ConfigSpace::builder();
    f(&mut b);
    b.build().unwrap()
}

#[test]
fn basic_matches_configspace() {
    let f = check_all("basic");
    let ours = space(|b| {
        b.add(Hyperparameter::float("lr", 1e-5, 1.0).log())
            .add(Hyperparameter::float("momentum", 0.0, 1.0).default(0.9))
            .add(Hyperparameter::float("offset", -3.0, 5.0))
            .add(Hyperparameter::int("layers", 1, 4))
            .add(Hyperparameter::int("width", 16, 256).log())
            .add(Hyperparameter::int("history", 1, 10).default(4))
            .add(Hyperparameter::categorical(
                "activation",
                ["relu", "tanh", "sigmoid", "selu"],
            ))
            .add(
                Hyperparameter::categorical(
                    "mixed",
                    [Value::Int(1), Value::Float(2.5), Value::from("s")],
                )
                .default(2.5),
            )
            .add(Hyperparameter::categorical("flag", [true, false]).weights([0.3, 0.7]))
            .add(Hyperparameter::ordinal("size", ["small", "medium", "large"]).default("medium"))
            .add(Hyperparameter::ordinal("degree", [1, 2, 4, 8]))
            .add(Hyperparameter::constant("solver", "ipopt"))
            .add(Hyperparameter::constant("epochs", 200));
    });
    assert_eq!(
        ours, f.space,
        "the same space built in Rust, defaults computed by us"
    );
    assert_eq!(ours.to_configspace_json(), f.json);
}

#[test]
fn conditional_matches_configspace() {
    let f = check_all("conditional");
    let ours = space(|b| {
        b.add(Hyperparameter::categorical("a", ["x", "y", "z"]))
            .add(Hyperparameter::int("b", 1, 10))
            .add(Hyperparameter::ordinal("o", ["lo", "mid", "hi"]))
            .add(Hyperparameter::float("c", 0.0, 1.0))
            .add(Hyperparameter::float("d", 0.0, 1.0))
            .add(Hyperparameter::float("g", 0.0, 10.0))
            .add(Hyperparameter::int("h", 1, 100).log())
            .add(Hyperparameter::categorical("e", ["p", "q"]))
            .condition(Condition::equals("c", "a", "x"))
            .condition(Condition::not_equals("d", "c", 0.5))
            .condition(Condition::new(
                "g",
                ConditionExpr::or([
                    ConditionExpr::less_than("b", 3),
                    ConditionExpr::is_in("o", ["hi", "mid"]),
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
            // In the order ConfigSpace writes them.
            .forbid(Forbidden::and([
                Forbidden::equals("a", "y"),
                Forbidden::is_in("b", [1, 2]),
            ]))
            .forbid(Forbidden::and([
                Forbidden::equals("o", "hi"),
                Forbidden::equals("e", "p"),
            ]))
            .forbid(Forbidden::equals("e", "q"));
    });
    assert_eq!(ours, f.space);
    assert_eq!(ours.to_configspace_json(), f.json);
}

#[test]
fn neq_on_an_inactive_parent_is_inactive_here() {
    let f = load("conditional");
    let last = f.expected["configurations"]
        .as_array()
        .unwrap()
        .last()
        .unwrap();
    assert_eq!(
        last["active_with_inactive_parent"],
        serde_json::json!(["d"])
    );
    let config = Configuration::new()
        .with("a", "y")
        .with("b", 7)
        .with("o", "lo")
        .with("h", 20)
        .with("e", "p");
    assert!(!f.space.is_active(&config, "c"));
    assert!(!f.space.is_active(&config, "d"), "ConfigSpace says active");
    f.space.validate(&config).unwrap();
}

fn mlp(history: bool, forbid_selu_batchnorm: bool) -> ConfigSpace {
    space(|b| {
        b.add(Hyperparameter::categorical("n_hidden_layers", ["1", "2", "3", "4"]).default("2"));
        for k in 1..=4 {
            b.add(Hyperparameter::int(format!("hidden_size_{k}"), 16, 256).default(128));
        }
        b.add(Hyperparameter::categorical(
            "nonlintype",
            ["relu", "tanh", "sigmoid", "selu"],
        ))
        .add(Hyperparameter::float("lr", 1e-5, 1.0).log().default(1e-3))
        .add(Hyperparameter::categorical("batchnorm", ["false", "true"]));
        if history {
            b.add(Hyperparameter::int("history", 1, 10).default(4));
        }
        for k in 2..=4 {
            let layers: Vec<String> = (k..=4).map(|j| j.to_string()).collect();
            b.condition(Condition::is_in(
                format!("hidden_size_{k}"),
                "n_hidden_layers",
                layers,
            ));
        }
        if forbid_selu_batchnorm {
            b.forbid(Forbidden::and([
                Forbidden::equals("nonlintype", "selu"),
                Forbidden::equals("batchnorm", "true"),
            ]));
        }
    })
}

fn basis(b: &mut SpaceBuilder) {
    b.add(Hyperparameter::categorical("poly_basis", ["false", "true"]))
        .add(Hyperparameter::int("poly_degree", 2, 8).default(3))
        .add(Hyperparameter::categorical("trig_basis", ["false", "true"]))
        .add(Hyperparameter::int("trig_freq", 1, 8).default(1))
        .condition(Condition::equals("poly_degree", "poly_basis", "true"))
        .condition(Condition::equals("trig_freq", "trig_basis", "true"));
}

#[test]
fn autoselect_matches_configspace() {
    let f = check_all("autoselect");
    let sindy = space(|b| {
        b.add(Hyperparameter::categorical(
            "time_mode",
            ["discrete", "continuous"],
        ))
        .add(
            Hyperparameter::float("threshold", 1e-5, 10.0)
                .log()
                .default(1e-2),
        );
        basis(b);
    });
    let koopman = space(|b| {
        b.add(Hyperparameter::categorical(
            "method",
            ["lstsq", "lasso", "stable"],
        ))
        .add(
            Hyperparameter::float("lasso_alpha", 1e-10, 1e2)
                .log()
                .default(1.0),
        )
        .condition(Condition::equals("lasso_alpha", "method", "lasso"));
        basis(b);
    });
    let arx = space(|b| {
        b.add(Hyperparameter::int("history", 1, 10).default(4));
    });
    let gp = space(|b| {
        b.add(Hyperparameter::int("induce_count", 50, 200).default(100))
            .add(Hyperparameter::float("learning_rate", 1e-5, 10.0).default(0.1));
    });
    let subs = [
        ("MLP", mlp(false, true)),
        ("ARMLP", mlp(true, false)),
        ("SINDy", sindy),
        ("ARX", arx),
        ("Koopman", koopman),
        ("ApproximateGP", gp),
    ];
    let ours = space(|b| {
        b.add(Hyperparameter::categorical(
            "model",
            subs.iter().map(|(n, _)| *n),
        ));
        for (name, sub) in &subs {
            b.add_subspace(name, sub, "model", *name);
        }
    });
    assert_eq!(ours.len(), 33);
    assert_eq!(
        ours, f.space,
        "add_subspace builds what add_configuration_space does"
    );
    assert_eq!(ours.to_configspace_json(), f.json);
    assert!(ours
        .default_configuration()
        .names()
        .all(|n| n == "model" || n.starts_with("MLP:")));
}

/// ConfigSpace 0.6's format (`default`, `json_format_version`, no `meta`) loads; its vectors
/// differ from ours exactly by the documented int and constant conventions.
#[test]
fn legacy_configspace_files_load_and_differ_only_by_encoding_conventions() {
    let f = load("legacy_autompc");
    assert!(f.json.get("json_format_version").is_some());
    check_definitions(&f);
    check_default_configuration(&f);
    assert_eq!(
        f.space.default_configuration()["flag"],
        Value::Bool(true),
        "explicit default kept"
    );
    check_round_trip(&f, false);

    for (i, record) in f.expected["configurations"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        let what = format!("legacy configuration {i}");
        let config = f.space.configuration_from_json(&record["values"]).unwrap();
        let ours = f.space.to_vector(&config).unwrap();
        let theirs = expected_vector(&record["vector"]);
        for (col, hp) in f.space.hyperparameters().iter().enumerate() {
            let (a, b) = (ours[col], theirs[col]);
            if a.is_nan() || b.is_nan() {
                assert!(a.is_nan() && b.is_nan(), "{what}: {}", hp.name());
                continue;
            }
            match hp.domain() {
                Domain::Int { lower, upper, log } => {
                    assert!(!log, "the fixture has linear ints only");
                    let v = config[hp.name()].as_i64().unwrap();
                    let half_step = (v - lower) as f64 + 0.5;
                    let width = (upper - lower + 1) as f64;
                    assert!(
                        (b - half_step / width).abs() < 1e-6,
                        "{what}: {} legacy",
                        hp.name()
                    );
                    assert!(close(a, (v - lower) as f64 / (upper - lower) as f64));
                }
                Domain::Constant { .. } => assert_eq!((a, b), (1.0, 0.0), "{what}"),
                _ => assert!(close(a, b), "{what}: {}: {a} vs {b}", hp.name()),
            }
        }
    }
}
