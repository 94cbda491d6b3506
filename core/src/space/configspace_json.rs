//! ConfigSpace's own JSON format: read as ConfigSpace 1.x's `to_json()` and the older
//! `read_and_write.json.write` (0.4–0.6, with `json_format_version`, `default`, `q`,
//! `probabilities`) write it; written as ConfigSpace 1.x writes it.

use serde_json::{json, Map, Value as Json};

use super::condition::{Condition, ConditionExpr, Forbidden};
use super::hyperparameter::{Domain, Hyperparameter};
use super::value::Value;
use super::ConfigSpace;
use crate::{Error, Result};

/// The ConfigSpace release whose writer [`ConfigSpace::to_configspace_json`] reproduces,
/// written as `python_module_version`.
pub const CONFIGSPACE_RELEASE: &str = "1.2.0";
/// ConfigSpace 1.x's `format_version`.
const FORMAT_VERSION: f64 = 0.4;

const CONTEXT: &str = "ConfigSpace JSON";

fn invalid(field: impl Into<String>, message: impl Into<String>) -> Error {
    Error::invalid(CONTEXT, field, message)
}

fn field<'a>(object: &'a Map<String, Json>, key: &str, owner: &str) -> Result<&'a Json> {
    object
        .get(key)
        .ok_or_else(|| invalid(owner, format!("missing field {key:?}")))
}

fn string(object: &Map<String, Json>, key: &str, owner: &str) -> Result<String> {
    field(object, key, owner)?
        .as_str()
        .map(str::to_string)
        .ok_or_else(|| invalid(owner, format!("field {key:?} is not a string")))
}

fn scalar(json: &Json, key: &str, owner: &str) -> Result<Value> {
    Value::from_json(json).ok_or_else(|| {
        invalid(
            owner,
            format!("field {key:?}: {json} is not a string, number or bool"),
        )
    })
}

fn scalars(object: &Map<String, Json>, key: &str, owner: &str) -> Result<Vec<Value>> {
    field(object, key, owner)?
        .as_array()
        .ok_or_else(|| invalid(owner, format!("field {key:?} is not a list")))?
        .iter()
        .map(|v| scalar(v, key, owner))
        .collect()
}

fn number(object: &Map<String, Json>, key: &str, owner: &str) -> Result<f64> {
    field(object, key, owner)?
        .as_f64()
        .ok_or_else(|| invalid(owner, format!("field {key:?} is not a number")))
}

/// ConfigSpace rounds int bounds with `np.rint`; integral floats are accepted.
fn integer(object: &Map<String, Json>, key: &str, owner: &str) -> Result<i64> {
    let json = field(object, key, owner)?;
    json.as_i64()
        .or_else(|| json.as_f64().filter(|x| x.fract() == 0.0).map(|x| x as i64))
        .ok_or_else(|| invalid(owner, format!("field {key:?}: {json} is not an integer")))
}

fn flag(object: &Map<String, Json>, key: &str, owner: &str) -> Result<bool> {
    match object.get(key) {
        None | Some(Json::Null) => Ok(false),
        Some(Json::Bool(b)) => Ok(*b),
        Some(other) => Err(invalid(
            owner,
            format!("field {key:?}: {other} is not a bool"),
        )),
    }
}

/// `default_value` (1.x) or `default` (0.x); absent or null means "use the usual default".
fn default_of(object: &Map<String, Json>, owner: &str) -> Result<Option<Value>> {
    match object
        .get("default_value")
        .or_else(|| object.get("default"))
    {
        None | Some(Json::Null) => Ok(None),
        Some(json) => scalar(json, "default_value", owner).map(Some),
    }
}

fn hyperparameter_from(json: &Json) -> Result<Hyperparameter> {
    let object = json
        .as_object()
        .ok_or_else(|| invalid("hyperparameters", format!("{json} is not an object")))?;
    let name = string(object, "name", "hyperparameters")?;
    let kind = string(object, "type", &name)?;
    // ConfigSpace 0.x's quantisation (dropped in 1.0): sampling and BO would ignore it, and
    // the tuned value would not be one the user's space allows.
    if let Some(q) = object.get("q").filter(|q| !q.is_null()) {
        return Err(invalid(
            &name,
            format!(
                "field \"q\": {q}: quantised hyperparameters (ConfigSpace 0.x) are not \
                 supported; drop `q`, or use an integer or ordinal hyperparameter"
            ),
        ));
    }
    let domain = match kind.as_str() {
        "uniform_float" => Domain::Float {
            lower: number(object, "lower", &name)?,
            upper: number(object, "upper", &name)?,
            log: flag(object, "log", &name)?,
        },
        "uniform_int" => Domain::Int {
            lower: integer(object, "lower", &name)?,
            upper: integer(object, "upper", &name)?,
            log: flag(object, "log", &name)?,
        },
        "categorical" => {
            let weights = match object
                .get("weights")
                .or_else(|| object.get("probabilities"))
            {
                None | Some(Json::Null) => None,
                Some(Json::Array(ws)) => Some(
                    ws.iter()
                        .map(|w| {
                            w.as_f64().ok_or_else(|| {
                                invalid(&name, format!("weight {w} is not a number"))
                            })
                        })
                        .collect::<Result<Vec<f64>>>()?,
                ),
                Some(other) => {
                    return Err(invalid(&name, format!("weights {other} is not a list")))
                }
            };
            Domain::Categorical {
                choices: scalars(object, "choices", &name)?,
                weights,
            }
        }
        "ordinal" => Domain::Ordinal {
            sequence: scalars(object, "sequence", &name)?,
        },
        "constant" => Domain::Constant {
            value: scalar(field(object, "value", &name)?, "value", &name)?,
        },
        other => {
            return Err(invalid(
                &name,
                format!("hyperparameter type {other:?} is not supported"),
            ))
        }
    };
    let default = match domain {
        Domain::Constant { .. } => None,
        _ => default_of(object, &name)?,
    };
    let meta = object.get("meta").filter(|m| !m.is_null()).cloned();
    Ok(Hyperparameter::new(name, domain)
        .with_default_option(default)
        .with_meta(meta))
}

/// A condition's expression; `child` is the child every part must name.
fn expr_from(json: &Json, child: &str) -> Result<ConditionExpr> {
    let object = json
        .as_object()
        .ok_or_else(|| invalid(child, format!("condition {json} is not an object")))?;
    let kind = string(object, "type", child)?;
    if let Some(named) = object.get("child").and_then(Json::as_str) {
        if named != child {
            return Err(invalid(
                child,
                format!("a conjunction part names another child, {named:?}"),
            ));
        }
    }
    let parent = || string(object, "parent", child);
    let value = || scalar(field(object, "value", child)?, "value", child);
    let parts = || -> Result<Vec<ConditionExpr>> {
        field(object, "conditions", child)?
            .as_array()
            .ok_or_else(|| invalid(child, "field \"conditions\" is not a list"))?
            .iter()
            .map(|part| expr_from(part, child))
            .collect()
    };
    Ok(match kind.as_str() {
        "EQ" => ConditionExpr::Equals {
            parent: parent()?,
            value: value()?,
        },
        "NEQ" => ConditionExpr::NotEquals {
            parent: parent()?,
            value: value()?,
        },
        "LT" => ConditionExpr::LessThan {
            parent: parent()?,
            value: value()?,
        },
        "GT" => ConditionExpr::GreaterThan {
            parent: parent()?,
            value: value()?,
        },
        "IN" => ConditionExpr::In {
            parent: parent()?,
            values: scalars(object, "values", child)?,
        },
        "AND" => ConditionExpr::And(parts()?),
        "OR" => ConditionExpr::Or(parts()?),
        other => {
            return Err(invalid(
                child,
                format!("condition type {other:?} is not supported"),
            ))
        }
    })
}

fn condition_from(json: &Json) -> Result<Condition> {
    let object = json
        .as_object()
        .ok_or_else(|| invalid("conditions", format!("{json} is not an object")))?;
    let child = string(object, "child", "conditions")?;
    let when = expr_from(json, &child)?;
    Ok(Condition::new(child, when))
}

fn forbidden_from(json: &Json) -> Result<Forbidden> {
    let object = json
        .as_object()
        .ok_or_else(|| invalid("forbiddens", format!("{json} is not an object")))?;
    let kind = string(object, "type", "forbiddens")?;
    let name = || string(object, "name", "forbiddens");
    let clauses = || -> Result<Vec<Forbidden>> {
        field(object, "clauses", "forbiddens")?
            .as_array()
            .ok_or_else(|| invalid("forbiddens", "field \"clauses\" is not a list"))?
            .iter()
            .map(forbidden_from)
            .collect()
    };
    Ok(match kind.as_str() {
        "EQUALS" => {
            let name = name()?;
            let value = scalar(field(object, "value", &name)?, "value", &name)?;
            Forbidden::Equals { name, value }
        }
        "IN" => {
            let name = name()?;
            let values = scalars(object, "values", &name)?;
            Forbidden::In { name, values }
        }
        "AND" => Forbidden::And(clauses()?),
        "OR" => Forbidden::Or(clauses()?),
        other => {
            return Err(invalid(
                "forbiddens",
                format!("forbidden clause type {other:?} is not supported"),
            ))
        }
    })
}

fn list<'a>(object: &'a Map<String, Json>, key: &str) -> Result<&'a [Json]> {
    match object.get(key) {
        None | Some(Json::Null) => Ok(&[]),
        Some(Json::Array(items)) => Ok(items),
        Some(other) => Err(invalid(key, format!("{other} is not a list"))),
    }
}

fn values_json(values: &[Value]) -> Json {
    Json::Array(values.iter().map(Value::to_json).collect())
}

fn hyperparameter_to(hp: &Hyperparameter) -> Json {
    let meta = hp.meta_data().cloned().unwrap_or(Json::Null);
    let default = hp.default_value().to_json();
    match hp.domain() {
        Domain::Float { lower, upper, log } => json!({
            "type": "uniform_float", "name": hp.name(), "lower": lower, "upper": upper,
            "default_value": default, "log": log, "meta": meta,
        }),
        Domain::Int { lower, upper, log } => json!({
            "type": "uniform_int", "name": hp.name(), "lower": lower, "upper": upper,
            "default_value": default, "log": log, "meta": meta,
        }),
        Domain::Categorical { choices, weights } => json!({
            "type": "categorical", "name": hp.name(), "choices": values_json(choices),
            "weights": weights, "default_value": default, "meta": meta,
        }),
        Domain::Ordinal { sequence } => json!({
            "type": "ordinal", "name": hp.name(), "sequence": values_json(sequence),
            "default_value": default, "meta": meta,
        }),
        Domain::Constant { value } => json!({
            "type": "constant", "name": hp.name(), "value": value.to_json(), "meta": meta,
        }),
    }
}

fn expr_to(expr: &ConditionExpr, child: &str) -> Json {
    let binary = |kind: &str, parent: &str, value: &Value| json!({"type": kind, "child": child, "parent": parent, "value": value.to_json()});
    match expr {
        ConditionExpr::Equals { parent, value } => binary("EQ", parent, value),
        ConditionExpr::NotEquals { parent, value } => binary("NEQ", parent, value),
        ConditionExpr::LessThan { parent, value } => binary("LT", parent, value),
        ConditionExpr::GreaterThan { parent, value } => binary("GT", parent, value),
        ConditionExpr::In { parent, values } => json!({
            "type": "IN", "child": child, "parent": parent, "values": values_json(values),
        }),
        ConditionExpr::And(parts) | ConditionExpr::Or(parts) => json!({
            "type": if matches!(expr, ConditionExpr::And(_)) { "AND" } else { "OR" },
            "child": child,
            "conditions": parts.iter().map(|p| expr_to(p, child)).collect::<Vec<_>>(),
        }),
    }
}

fn forbidden_to(forbidden: &Forbidden) -> Json {
    match forbidden {
        Forbidden::Equals { name, value } => {
            json!({"type": "EQUALS", "name": name, "value": value.to_json()})
        }
        Forbidden::In { name, values } => {
            json!({"type": "IN", "name": name, "values": values_json(values)})
        }
        Forbidden::And(clauses) | Forbidden::Or(clauses) => json!({
            "type": if matches!(forbidden, Forbidden::And(_)) { "AND" } else { "OR" },
            "clauses": clauses.iter().map(forbidden_to).collect::<Vec<_>>(),
        }),
    }
}

impl ConfigSpace {
    /// A space from ConfigSpace's JSON (1.x `to_json()` or 0.x `json.write`). Unknown keys
    /// are ignored, `q` is dropped (as ConfigSpace 1.x does), and unsupported types (normal
    /// and beta distributions, forbidden relations) are errors naming the item.
    pub fn from_configspace_json(json: &Json) -> Result<ConfigSpace> {
        let object = json
            .as_object()
            .ok_or_else(|| invalid("", "a configuration space must be a JSON object"))?;
        let mut builder = ConfigSpace::builder();
        if let Some(name) = object.get("name").and_then(Json::as_str) {
            builder.name(name);
        }
        if object.get("hyperparameters").is_none() {
            return Err(invalid("hyperparameters", "missing"));
        }
        for hp in list(object, "hyperparameters")? {
            builder.add(hyperparameter_from(hp)?);
        }
        for condition in list(object, "conditions")? {
            builder.condition(condition_from(condition)?);
        }
        for forbidden in list(object, "forbiddens")? {
            builder.forbid(forbidden_from(forbidden)?);
        }
        builder.build()
    }

    /// [`ConfigSpace::from_configspace_json`] from text.
    pub fn from_configspace_json_str(text: &str) -> Result<ConfigSpace> {
        let json: Json =
            serde_json::from_str(text).map_err(|e| invalid("", format!("not JSON: {e}")))?;
        Self::from_configspace_json(&json)
    }

    /// This space as ConfigSpace 1.x's `to_json()` writes it: hyperparameters in column
    /// order, conditions in their children's column order, forbidden clauses as given.
    pub fn to_configspace_json(&self) -> Json {
        json!({
            "name": self.name(),
            "hyperparameters": self.hyperparameters().iter().map(hyperparameter_to).collect::<Vec<_>>(),
            "conditions": self.conditions().map(|c| expr_to(&c.when, &c.child)).collect::<Vec<_>>(),
            "forbiddens": self.forbiddens().iter().map(forbidden_to).collect::<Vec<_>>(),
            "python_module_version": CONFIGSPACE_RELEASE,
            "format_version": FORMAT_VERSION,
        })
    }
}
