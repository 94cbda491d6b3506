//! mpcfolio's own JSON format for configuration spaces (the serde form of
//! [`ConfigSpace`]). Every hyperparameter's default is written explicitly; `log`, `default`,
//! `weights`, `meta`, `name`, `conditions` and `forbiddens` may be omitted when reading.
//!
//! ```
//! use mpcfolio_core::space::{ConfigSpace, Value};
//! let space: ConfigSpace = serde_json::from_str(r#"{
//!   "mpcfolio_space": 1,
//!   "name": "example",
//!   "hyperparameters": [
//!     {"type": "float", "name": "lr", "lower": 1e-05, "upper": 1.0, "log": true, "default": 0.001},
//!     {"type": "int", "name": "width", "lower": 16, "upper": 256, "log": false, "default": 136},
//!     {"type": "categorical", "name": "kind", "choices": ["a", "b"], "weights": [1.0, 3.0], "default": "b"},
//!     {"type": "ordinal", "name": "size", "sequence": ["s", "m", "l"], "default": "s"},
//!     {"type": "constant", "name": "solver", "value": "ipopt", "meta": {"note": "free-form"}}
//!   ],
//!   "conditions": [
//!     {"child": "width", "when": {"op": "equals", "parent": "kind", "value": "b"}},
//!     {"child": "lr", "when": {"op": "or", "of": [
//!       {"op": "less_than", "parent": "size", "value": "l"},
//!       {"op": "in", "parent": "kind", "values": ["a"]}]}}
//!   ],
//!   "forbiddens": [
//!     {"op": "and", "of": [{"op": "equals", "name": "kind", "value": "a"},
//!                          {"op": "in", "name": "size", "values": ["s", "m"]}]}
//!   ]
//! }"#).unwrap();
//! assert_eq!(space.default_configuration()["width"], Value::Int(136));
//! assert_eq!(serde_json::from_value::<ConfigSpace>(space.to_json()).unwrap(), space);
//! ```
//!
//! Condition ops: `equals`, `not_equals`, `less_than`, `greater_than`, `in`, `and`, `or`;
//! forbidden ops: `equals`, `in`, `and`, `or`.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::condition::{Condition, ConditionExpr, Forbidden};
use super::hyperparameter::{Domain, Hyperparameter};
use super::value::Value;
use super::ConfigSpace;
use crate::{Error, Result};

/// The version written in `mpcfolio_space`.
pub const FORMAT_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpaceJson {
    mpcfolio_space: u32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    hyperparameters: Vec<HyperparameterJson>,
    #[serde(default)]
    conditions: Vec<ConditionJson>,
    #[serde(default)]
    forbiddens: Vec<ForbiddenJson>,
}

#[derive(Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum HyperparameterJson {
    Float {
        name: String,
        lower: f64,
        upper: f64,
        #[serde(default)]
        log: bool,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        default: Option<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        meta: Option<serde_json::Value>,
    },
    Int {
        name: String,
        lower: i64,
        upper: i64,
        #[serde(default)]
        log: bool,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        default: Option<i64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        meta: Option<serde_json::Value>,
    },
    Categorical {
        name: String,
        choices: Vec<Value>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        weights: Option<Vec<f64>>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        default: Option<Value>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        meta: Option<serde_json::Value>,
    },
    Ordinal {
        name: String,
        sequence: Vec<Value>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        default: Option<Value>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        meta: Option<serde_json::Value>,
    },
    Constant {
        name: String,
        value: Value,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        meta: Option<serde_json::Value>,
    },
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConditionJson {
    child: String,
    when: ExprJson,
}

#[derive(Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
enum ExprJson {
    Equals { parent: String, value: Value },
    NotEquals { parent: String, value: Value },
    LessThan { parent: String, value: Value },
    GreaterThan { parent: String, value: Value },
    In { parent: String, values: Vec<Value> },
    And { of: Vec<ExprJson> },
    Or { of: Vec<ExprJson> },
}

#[derive(Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
enum ForbiddenJson {
    Equals { name: String, value: Value },
    In { name: String, values: Vec<Value> },
    And { of: Vec<ForbiddenJson> },
    Or { of: Vec<ForbiddenJson> },
}

fn hyperparameter_to_json(hp: &Hyperparameter) -> HyperparameterJson {
    let name = hp.name().to_string();
    let meta = hp.meta_data().cloned();
    let default = hp.default_value();
    match hp.domain().clone() {
        Domain::Float { lower, upper, log } => HyperparameterJson::Float {
            name,
            lower,
            upper,
            log,
            default: default.as_f64(),
            meta,
        },
        Domain::Int { lower, upper, log } => HyperparameterJson::Int {
            name,
            lower,
            upper,
            log,
            default: default.as_i64(),
            meta,
        },
        Domain::Categorical { choices, weights } => HyperparameterJson::Categorical {
            name,
            choices,
            weights,
            default: Some(default),
            meta,
        },
        Domain::Ordinal { sequence } => HyperparameterJson::Ordinal {
            name,
            sequence,
            default: Some(default),
            meta,
        },
        Domain::Constant { value } => HyperparameterJson::Constant { name, value, meta },
    }
}

fn hyperparameter_from_json(json: HyperparameterJson) -> Hyperparameter {
    let (hp, default, meta) = match json {
        HyperparameterJson::Float {
            name,
            lower,
            upper,
            log,
            default,
            meta,
        } => (
            Hyperparameter::new(name, Domain::Float { lower, upper, log }),
            default.map(Value::Float),
            meta,
        ),
        HyperparameterJson::Int {
            name,
            lower,
            upper,
            log,
            default,
            meta,
        } => (
            Hyperparameter::new(name, Domain::Int { lower, upper, log }),
            default.map(Value::Int),
            meta,
        ),
        HyperparameterJson::Categorical {
            name,
            choices,
            weights,
            default,
            meta,
        } => (
            Hyperparameter::new(name, Domain::Categorical { choices, weights }),
            default,
            meta,
        ),
        HyperparameterJson::Ordinal {
            name,
            sequence,
            default,
            meta,
        } => (
            Hyperparameter::new(name, Domain::Ordinal { sequence }),
            default,
            meta,
        ),
        HyperparameterJson::Constant { name, value, meta } => (
            Hyperparameter::new(name, Domain::Constant { value }),
            None,
            meta,
        ),
    };
    hp.with_default_option(default).with_meta(meta)
}

fn expr_to_json(expr: &ConditionExpr) -> ExprJson {
    match expr.clone() {
        ConditionExpr::Equals { parent, value } => ExprJson::Equals { parent, value },
        ConditionExpr::NotEquals { parent, value } => ExprJson::NotEquals { parent, value },
        ConditionExpr::LessThan { parent, value } => ExprJson::LessThan { parent, value },
        ConditionExpr::GreaterThan { parent, value } => ExprJson::GreaterThan { parent, value },
        ConditionExpr::In { parent, values } => ExprJson::In { parent, values },
        ConditionExpr::And(parts) => ExprJson::And {
            of: parts.iter().map(expr_to_json).collect(),
        },
        ConditionExpr::Or(parts) => ExprJson::Or {
            of: parts.iter().map(expr_to_json).collect(),
        },
    }
}

fn expr_from_json(json: ExprJson) -> ConditionExpr {
    match json {
        ExprJson::Equals { parent, value } => ConditionExpr::Equals { parent, value },
        ExprJson::NotEquals { parent, value } => ConditionExpr::NotEquals { parent, value },
        ExprJson::LessThan { parent, value } => ConditionExpr::LessThan { parent, value },
        ExprJson::GreaterThan { parent, value } => ConditionExpr::GreaterThan { parent, value },
        ExprJson::In { parent, values } => ConditionExpr::In { parent, values },
        ExprJson::And { of } => ConditionExpr::And(of.into_iter().map(expr_from_json).collect()),
        ExprJson::Or { of } => ConditionExpr::Or(of.into_iter().map(expr_from_json).collect()),
    }
}

fn forbidden_to_json(forbidden: &Forbidden) -> ForbiddenJson {
    match forbidden.clone() {
        Forbidden::Equals { name, value } => ForbiddenJson::Equals { name, value },
        Forbidden::In { name, values } => ForbiddenJson::In { name, values },
        Forbidden::And(clauses) => ForbiddenJson::And {
            of: clauses.iter().map(forbidden_to_json).collect(),
        },
        Forbidden::Or(clauses) => ForbiddenJson::Or {
            of: clauses.iter().map(forbidden_to_json).collect(),
        },
    }
}

fn forbidden_from_json(json: ForbiddenJson) -> Forbidden {
    match json {
        ForbiddenJson::Equals { name, value } => Forbidden::Equals { name, value },
        ForbiddenJson::In { name, values } => Forbidden::In { name, values },
        ForbiddenJson::And { of } => {
            Forbidden::And(of.into_iter().map(forbidden_from_json).collect())
        }
        ForbiddenJson::Or { of } => {
            Forbidden::Or(of.into_iter().map(forbidden_from_json).collect())
        }
    }
}

fn space_to_json(space: &ConfigSpace) -> SpaceJson {
    SpaceJson {
        mpcfolio_space: FORMAT_VERSION,
        name: space.name().map(str::to_string),
        hyperparameters: space
            .hyperparameters()
            .iter()
            .map(hyperparameter_to_json)
            .collect(),
        conditions: space
            .conditions()
            .map(|c| ConditionJson {
                child: c.child.clone(),
                when: expr_to_json(&c.when),
            })
            .collect(),
        forbiddens: space.forbiddens().iter().map(forbidden_to_json).collect(),
    }
}

fn space_from_json(json: SpaceJson) -> Result<ConfigSpace> {
    if json.mpcfolio_space != FORMAT_VERSION {
        return Err(Error::invalid(
            "configuration space JSON",
            "mpcfolio_space",
            format!(
                "format version {} is not supported (expected {FORMAT_VERSION})",
                json.mpcfolio_space
            ),
        ));
    }
    let mut builder = ConfigSpace::builder();
    if let Some(name) = json.name {
        builder.name(name);
    }
    builder.add_all(
        json.hyperparameters
            .into_iter()
            .map(hyperparameter_from_json),
    );
    for condition in json.conditions {
        builder.condition(Condition::new(
            condition.child,
            expr_from_json(condition.when),
        ));
    }
    for forbidden in json.forbiddens {
        builder.forbid(forbidden_from_json(forbidden));
    }
    builder.build()
}

impl Serialize for ConfigSpace {
    fn serialize<S: Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        space_to_json(self).serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for ConfigSpace {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        let json = SpaceJson::deserialize(deserializer)?;
        space_from_json(json).map_err(serde::de::Error::custom)
    }
}

impl ConfigSpace {
    /// This space in our own format.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(space_to_json(self)).expect("space JSON has string keys only")
    }

    /// A space from our own format, checked as [`SpaceBuilder::build`](super::SpaceBuilder::build).
    pub fn from_json(json: &serde_json::Value) -> Result<ConfigSpace> {
        let parsed = SpaceJson::deserialize(json)
            .map_err(|e| Error::invalid("configuration space JSON", "", e.to_string()))?;
        space_from_json(parsed)
    }

    /// A space from either format: ours (has `mpcfolio_space`) or ConfigSpace's.
    pub fn from_any_json(json: &serde_json::Value) -> Result<ConfigSpace> {
        if json.get("mpcfolio_space").is_some() {
            Self::from_json(json)
        } else {
            Self::from_configspace_json(json)
        }
    }
}
