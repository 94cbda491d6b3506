//! Configuration spaces with ConfigSpace semantics.
//!
//! A [`ConfigSpace`] holds [`Hyperparameter`]s (uniform float and int, optionally log scale;
//! categorical; ordinal; constant), [`Condition`]s that decide when a hyperparameter is
//! active, and [`Forbidden`] clauses. Build one with [`ConfigSpace::builder`]; nest spaces
//! with [`SpaceBuilder::add_subspace`] (`"<prefix>:<name>"`, as AutoSelect's `MLP:lr`).
//!
//! **Activity.** A hyperparameter without a condition is always active; one with a condition
//! is active iff the condition holds, where a comparison with an inactive parent never holds.
//! A [`Configuration`] holds exactly the active hyperparameters.
//!
//! **Vector encoding** (what the surrogate sees), identical to ConfigSpace 1.x's
//! `Configuration.get_array()`:
//! - float: `(x - lower) / (upper - lower)`, of logarithms when log;
//! - int: the same, without a half-step: `lower` → 0, `upper` → 1 (ConfigSpace 0.x used
//!   `(x - lower + 0.5) / (upper - lower + 1)`; files from 0.x load fine, only their recorded
//!   vectors differ);
//! - categorical and ordinal: the index of the value, `0..k-1`;
//! - constant: 1.0 (ConfigSpace 1.x; 0.x used 0.0);
//! - inactive: NaN.
//!
//! Columns are ordered by depth (1 for unconditioned hyperparameters, else 1 + the deepest
//! parent), ties by name in byte order — ConfigSpace 1.x's order, so parents come before
//! children and the columns match ConfigSpace's. [`ConfigSpace::column_kinds`] tells the
//! surrogate which columns are categorical.
//!
//! **Differences from ConfigSpace** (the first two tested in
//! `core/tests/configspace_compat.rs`, the rest in this module's tests):
//! - ConfigSpace evaluates `NotEquals` on an inactive parent as true (NaN != v), so a child
//!   of an inactive parent can be active there; here it is inactive.
//! - ConfigSpace rounds float values it reads from a vector to 13 decimal places; we keep
//!   the full value (computed defaults are rounded the same way, so defaults agree).
//! - Random streams are ours (ChaCha8), so a seed gives other samples and neighbours than
//!   in ConfigSpace; the distributions are the same (log ints: log-uniform over
//!   `[lower - 0.5, upper + 0.5]`, rounded).
//! - Float bounds are not rounded; `q` (quantisation) in old files is dropped, as
//!   ConfigSpace 1.x does; normal and beta distributions and the forbidden relations
//!   (`CLAUSE_*`, `RELATION_*`) are not supported and fail to load with a clear error.
//!
//! **JSON.** Our own format is the serde form of [`ConfigSpace`] (see [`json`]); ConfigSpace's
//! own format is read by [`ConfigSpace::from_configspace_json`] (1.x `to_json()` and the older
//! `read_and_write.json.write` with `json_format_version`) and written by
//! [`ConfigSpace::to_configspace_json`] as ConfigSpace 1.x writes it.

mod builder;
mod condition;
mod configspace_json;
mod declare;
mod hyperparameter;
pub mod json;
mod neighbours;
#[cfg(test)]
mod tests;
mod valid;
mod value;

use std::collections::HashMap;
use std::sync::Arc;

pub use builder::SpaceBuilder;
pub use condition::{Condition, ConditionExpr, Forbidden};
pub use configspace_json::CONFIGSPACE_RELEASE;
pub use declare::FromValid;
pub use hyperparameter::{ColumnKind, Domain, Hyperparameter};
pub use neighbours::NeighbourhoodOptions;
pub use valid::ValidConfig;
pub use value::{Configuration, Value};

use crate::rng::Rng;
use crate::{Error, Result};
use condition::Compiled;

const ERROR_CONTEXT: &str = "configuration space";
const CONFIG_CONTEXT: &str = "configuration";

/// Rejection-sampling rounds before [`ConfigSpace::sample`] gives up and returns the default
/// configuration. Building checked that valid samples are not rare, so this is unreachable in
/// practice; it only bounds the loop.
const MAX_SAMPLE_ROUNDS: usize = 100_000;

/// A checked configuration space. Column order, index maps and compiled conditions are fixed
/// at build time so sampling, encoding and neighbourhoods do no name lookups.
#[derive(Clone, Debug)]
pub struct ConfigSpace {
    name: Option<String>,
    /// In column order, with explicit defaults.
    hyperparameters: Vec<Hyperparameter>,
    names: Vec<Arc<str>>,
    columns: HashMap<String, usize>,
    /// Per column: its condition, with values in the parent's own types.
    conditions: Vec<Option<Condition>>,
    forbiddens: Vec<Forbidden>,
    compiled_conditions: Vec<Option<Compiled>>,
    compiled_forbiddens: Vec<Compiled>,
    parents: Vec<Vec<usize>>,
    depth: Vec<usize>,
    kinds: Vec<ColumnKind>,
    /// Per column: the encoded default, used when a column becomes active.
    default_units: Vec<f64>,
    default_vector: Vec<f64>,
}

impl PartialEq for ConfigSpace {
    /// Same name, hyperparameters (in column order), conditions and forbidden clauses.
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
            && self.hyperparameters == other.hyperparameters
            && self.conditions == other.conditions
            && self.forbiddens == other.forbiddens
    }
}

impl ConfigSpace {
    pub fn builder() -> SpaceBuilder {
        SpaceBuilder::new()
    }

    /// A builder holding this space's definitions, to extend it.
    pub fn to_builder(&self) -> SpaceBuilder {
        let mut builder = SpaceBuilder::new();
        if let Some(name) = &self.name {
            builder.name(name.clone());
        }
        builder.add_all(self.hyperparameters.iter().cloned());
        for condition in self.conditions() {
            builder.condition(condition.clone());
        }
        for forbidden in &self.forbiddens {
            builder.forbid(forbidden.clone());
        }
        builder
    }

    pub fn name(&self) -> Option<&str> {
        self.name.as_deref()
    }

    /// Number of hyperparameters (= vector columns).
    pub fn len(&self) -> usize {
        self.hyperparameters.len()
    }

    pub fn is_empty(&self) -> bool {
        self.hyperparameters.is_empty()
    }

    /// Names in column order.
    pub fn names(&self) -> impl ExactSizeIterator<Item = &str> {
        self.names.iter().map(|n| &**n)
    }

    /// Hyperparameters in column order, defaults explicit.
    pub fn hyperparameters(&self) -> &[Hyperparameter] {
        &self.hyperparameters
    }

    pub fn get(&self, name: &str) -> Option<&Hyperparameter> {
        self.column(name).map(|c| &self.hyperparameters[c])
    }

    /// The vector column of `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.get(name).copied()
    }

    /// Conditions in column order of their children.
    pub fn conditions(&self) -> impl Iterator<Item = &Condition> {
        self.conditions.iter().flatten()
    }

    pub fn condition_of(&self, name: &str) -> Option<&Condition> {
        self.column(name).and_then(|c| self.conditions[c].as_ref())
    }

    /// The hyperparameters `name`'s condition mentions (empty if unconditioned or unknown).
    pub fn parents_of(&self, name: &str) -> Vec<&str> {
        self.column(name)
            .map(|c| self.parents[c].iter().map(|&p| &*self.names[p]).collect())
            .unwrap_or_default()
    }

    /// 1 for unconditioned hyperparameters, else 1 + the deepest parent.
    pub fn depth_of(&self, name: &str) -> Option<usize> {
        self.column(name).map(|c| self.depth[c])
    }

    pub fn forbiddens(&self) -> &[Forbidden] {
        &self.forbiddens
    }

    /// Per vector column: continuous (with its bounds) or categorical with k choices.
    pub fn column_kinds(&self) -> &[ColumnKind] {
        &self.kinds
    }

    /// The configuration of every active hyperparameter's default.
    pub fn default_configuration(&self) -> Configuration {
        // From the default values themselves: decoding their encoding may be off by an ulp.
        let mut config = Configuration::with_capacity(self.len());
        for (col, x) in self.default_vector.iter().enumerate() {
            if !x.is_nan() {
                config.push_unique(
                    self.names[col].clone(),
                    self.hyperparameters[col].default_value(),
                );
            }
        }
        config
    }

    /// The default configuration's vector.
    pub fn default_vector(&self) -> &[f64] {
        &self.default_vector
    }

    /// A random configuration respecting conditions and forbidden clauses.
    pub fn sample(&self, rng: &mut Rng) -> Configuration {
        self.configuration_of_vector(&self.sample_vector(rng))
    }

    pub fn sample_n(&self, rng: &mut Rng, n: usize) -> Vec<Configuration> {
        (0..n).map(|_| self.sample(rng)).collect()
    }

    /// [`ConfigSpace::sample`] in vector form, without building a configuration.
    pub fn sample_vector(&self, rng: &mut Rng) -> Vec<f64> {
        let mut vector = vec![f64::NAN; self.len()];
        for _ in 0..MAX_SAMPLE_ROUNDS {
            self.draw_vector(rng, &mut vector);
            if self.violated_forbidden(&vector).is_none() {
                return vector;
            }
        }
        self.default_vector.clone()
    }

    /// One draw from the priors with conditions applied; forbidden clauses not checked.
    fn draw_vector(&self, rng: &mut Rng, vector: &mut [f64]) {
        // Parents precede children, so each condition sees final parent values.
        for (col, hp) in self.hyperparameters.iter().enumerate() {
            vector[col] = if self.condition_holds(col, vector) {
                hp.sample_unit(rng)
            } else {
                f64::NAN
            };
        }
    }

    fn condition_holds(&self, col: usize, vector: &[f64]) -> bool {
        match &self.compiled_conditions[col] {
            Some(condition) => condition.holds(vector),
            None => true,
        }
    }

    /// Maps a point of the unit cube (one coordinate per column, e.g. a Sobol point) to a
    /// valid vector, as SMAC's initial designs do: numeric columns take the coordinate (ints
    /// round when decoded), choice columns the bin it falls in; inactive columns become NaN.
    /// `None` when the result is forbidden.
    pub fn vector_from_unit_point(&self, point: &[f64]) -> Option<Vec<f64>> {
        assert_eq!(point.len(), self.len(), "one coordinate per hyperparameter");
        let mut vector: Vec<f64> = self
            .hyperparameters
            .iter()
            .zip(point)
            .enumerate()
            .map(|(col, (hp, &u))| {
                let u = u.clamp(0.0, 1.0);
                let bin = |k: usize| ((u * k as f64).floor() as usize).min(k - 1) as f64;
                match hp.domain() {
                    Domain::Float { .. } => u,
                    Domain::Int { .. } => hp
                        .decode(u)
                        .and_then(|v| hp.encode(&v).ok())
                        .unwrap_or(self.default_units[col]),
                    Domain::Categorical { choices, .. } => bin(choices.len()),
                    Domain::Ordinal { sequence } => bin(sequence.len()),
                    Domain::Constant { .. } => self.default_units[col],
                }
            })
            .collect();
        for col in 0..vector.len() {
            if !self.condition_holds(col, &vector) {
                vector[col] = f64::NAN;
            }
        }
        (!self.is_forbidden_vector(&vector)).then_some(vector)
    }

    /// Makes activity consistent after a change: newly active columns take their default,
    /// newly inactive ones become NaN.
    pub(crate) fn repair_activity(&self, vector: &mut [f64]) {
        for col in 0..vector.len() {
            if self.compiled_conditions[col].is_none() {
                continue;
            }
            if self.condition_holds(col, vector) {
                if vector[col].is_nan() {
                    vector[col] = self.default_units[col];
                }
            } else {
                vector[col] = f64::NAN;
            }
        }
    }

    /// The index of the first forbidden clause `vector` matches.
    fn violated_forbidden(&self, vector: &[f64]) -> Option<usize> {
        self.compiled_forbiddens
            .iter()
            .position(|f| f.holds(vector))
    }

    /// Whether an encoded configuration matches a forbidden clause.
    pub fn is_forbidden_vector(&self, vector: &[f64]) -> bool {
        self.violated_forbidden(vector).is_some()
    }

    fn forbidden_name_list(&self, at: usize) -> Vec<&str> {
        let mut names = Vec::new();
        for col in 0..self.len() {
            if self.compiled_forbiddens[at].mentions(col) {
                names.push(&*self.names[col]);
            }
        }
        names
    }

    fn forbidden_names(&self, at: usize) -> String {
        self.forbidden_name_list(at).join(", ")
    }

    /// The configuration of a vector known to be valid.
    fn configuration_of_vector(&self, vector: &[f64]) -> Configuration {
        let mut config = Configuration::with_capacity(self.len());
        for (col, &x) in vector.iter().enumerate() {
            if !x.is_nan() {
                let value = self.hyperparameters[col]
                    .decode(x)
                    .expect("vectors made by the space are legal");
                config.push_unique(self.names[col].clone(), value);
            }
        }
        config
    }

    /// Per column, the configuration's value (None when absent); errors on unknown names.
    fn values_by_column<'a>(&self, config: &'a Configuration) -> Result<Vec<Option<&'a Value>>> {
        let mut values = vec![None; self.len()];
        for (name, value) in config.iter() {
            let col = self.column(name).ok_or_else(|| {
                Error::invalid(
                    CONFIG_CONTEXT,
                    name,
                    format!("unknown hyperparameter (value {value})"),
                )
            })?;
            values[col] = Some(value);
        }
        Ok(values)
    }

    /// Checks a configuration: every name known, exactly the active hyperparameters present,
    /// each value of the right type and in its domain, no forbidden combination. Errors name
    /// the hyperparameter and the value.
    pub fn validate(&self, config: &Configuration) -> Result<()> {
        self.to_vector(config).map(|_| ())
    }

    /// The vector encoding of a valid configuration (see the module docs).
    pub fn to_vector(&self, config: &Configuration) -> Result<Vec<f64>> {
        let values = self.values_by_column(config)?;
        let mut vector = vec![f64::NAN; self.len()];
        for (col, hp) in self.hyperparameters.iter().enumerate() {
            let active = self.condition_holds(col, &vector);
            match (active, values[col]) {
                (true, Some(value)) => {
                    vector[col] = hp.encode(value).map_err(|problem| {
                        Error::invalid(CONFIG_CONTEXT, hp.name(), format!("value {problem}"))
                    })?;
                }
                (true, None) => {
                    return Err(Error::invalid(
                        CONFIG_CONTEXT,
                        hp.name(),
                        "is active but missing",
                    ))
                }
                (false, Some(value)) => {
                    return Err(Error::invalid(
                        CONFIG_CONTEXT,
                        hp.name(),
                        format!(
                            "is inactive (its condition {} does not hold) but set to {value}",
                            self.conditions[col]
                                .as_ref()
                                .map_or(String::new(), |c| c.when.to_string())
                        ),
                    ))
                }
                (false, None) => {}
            }
        }
        if let Some(at) = self.violated_forbidden(&vector) {
            let names = self.forbidden_name_list(at);
            let shown: Vec<String> = names
                .iter()
                .filter_map(|n| config.get(n).map(|v| format!("{n} = {v}")))
                .collect();
            return Err(Error::invalid(
                CONFIG_CONTEXT,
                names.join(", "),
                format!(
                    "{} is forbidden by {}",
                    shown.join(", "),
                    self.forbiddens[at]
                ),
            ));
        }
        Ok(vector)
    }

    /// The configuration of a vector, checked: right length, NaN exactly where inactive,
    /// legal entries (float and int columns in [0, 1], exact indices for categorical and
    /// ordinal, 1.0 for constants), no forbidden combination.
    pub fn from_vector(&self, vector: &[f64]) -> Result<Configuration> {
        if vector.len() != self.len() {
            return Err(Error::invalid(
                CONFIG_CONTEXT,
                "",
                format!(
                    "vector has {} entries, the space has {} hyperparameters",
                    vector.len(),
                    self.len()
                ),
            ));
        }
        let mut config = Configuration::with_capacity(self.len());
        for (col, hp) in self.hyperparameters.iter().enumerate() {
            let x = vector[col];
            match (self.condition_holds(col, vector), x.is_nan()) {
                (true, true) => {
                    return Err(Error::invalid(
                        CONFIG_CONTEXT,
                        hp.name(),
                        "is active but NaN in the vector",
                    ))
                }
                (false, false) => {
                    return Err(Error::invalid(
                        CONFIG_CONTEXT,
                        hp.name(),
                        format!("is inactive but has vector value {x:?}"),
                    ))
                }
                (false, true) => {}
                (true, false) => {
                    let value = hp.decode(x).ok_or_else(|| {
                        Error::invalid(
                            CONFIG_CONTEXT,
                            hp.name(),
                            format!("vector value {x:?} is not legal for {}", hp.type_name()),
                        )
                    })?;
                    config.push_unique(self.names[col].clone(), value);
                }
            }
        }
        if let Some(at) = self.violated_forbidden(vector) {
            return Err(Error::invalid(
                CONFIG_CONTEXT,
                self.forbidden_names(at),
                format!("vector is forbidden by {}", self.forbiddens[at]),
            ));
        }
        Ok(config)
    }

    /// Whether `name` is active given the values `config` holds for its ancestors. Unknown
    /// names are inactive; values that are not legal count as inactive.
    pub fn is_active(&self, config: &Configuration, name: &str) -> bool {
        let Some(target) = self.column(name) else {
            return false;
        };
        let mut vector = vec![f64::NAN; target + 1];
        for col in 0..=target {
            if self.condition_holds(col, &vector) {
                vector[col] = config
                    .get(&self.names[col])
                    .and_then(|v| self.hyperparameters[col].encode(v).ok())
                    // The target's own value does not decide whether it is active.
                    .unwrap_or(if col == target { 0.0 } else { f64::NAN });
            }
        }
        !vector[target].is_nan()
    }

    /// The names active in an encoded configuration, in column order.
    pub fn active_names(&self, vector: &[f64]) -> Vec<&str> {
        vector
            .iter()
            .enumerate()
            .filter(|(_, x)| !x.is_nan())
            .map(|(col, _)| &*self.names[col])
            .collect()
    }

    /// `config` made canonical: loosely typed numbers coerced (an int for a float, an integral
    /// float for an int, a number for an equal numeric choice), entries in column order, then
    /// validated.
    pub fn canonical(&self, config: &Configuration) -> Result<Configuration> {
        let values = self.values_by_column(config)?;
        let mut out = Configuration::with_capacity(config.len());
        for (col, value) in values.iter().enumerate() {
            if let Some(value) = value {
                let hp = &self.hyperparameters[col];
                let value = hp.coerce(value).unwrap_or_else(|| (*value).clone());
                out.push_unique(self.names[col].clone(), value);
            }
        }
        self.validate(&out)?;
        Ok(out)
    }

    /// A partial configuration completed: its values over the default configuration, then
    /// every hyperparameter its choices leave inactive dropped and every one they activate
    /// without a value set to its default. A name outside the space or a value outside its
    /// domain is an error naming it; with `strict`, so is a value given for a hyperparameter
    /// that its configuration leaves inactive.
    pub fn complete_from_json(
        &self,
        json: &serde_json::Value,
        strict: bool,
    ) -> Result<Configuration> {
        let given = values_from_json(json)?;
        if let Some(name) = given.names().find(|n| self.get(n).is_none()) {
            return Err(Error::invalid(
                CONFIG_CONTEXT,
                name,
                format!(
                    "not a hyperparameter of the space{}",
                    self.name().map_or(String::new(), |n| format!(" `{n}`"))
                ),
            ));
        }
        let mut config = self.default_configuration();
        for (name, value) in given.iter() {
            config.insert(name, value.clone());
        }
        // Hyperparameters come in condition order: one pass settles parents before children.
        let mut complete = Configuration::new();
        for hp in self.hyperparameters() {
            if self.is_active(&complete, hp.name()) {
                let value = config
                    .get(hp.name())
                    .cloned()
                    .unwrap_or_else(|| hp.default_value());
                complete.insert(hp.name(), value);
            }
        }
        if strict {
            if let Some(name) = given.names().find(|n| complete.get(n).is_none()) {
                return Err(Error::invalid(
                    CONFIG_CONTEXT,
                    name,
                    "is inactive in this configuration (its condition does not hold)",
                ));
            }
        }
        self.canonical(&complete)
    }

    /// A configuration from a flat JSON object, coerced as [`ConfigSpace::canonical`] and
    /// validated.
    pub fn configuration_from_json(&self, json: &serde_json::Value) -> Result<Configuration> {
        self.canonical(&values_from_json(json)?)
    }
}

/// A flat JSON object's values as a configuration, unchecked against any space.
fn values_from_json(json: &serde_json::Value) -> Result<Configuration> {
    let object = json.as_object().ok_or_else(|| {
        Error::invalid(
            CONFIG_CONTEXT,
            "",
            format!("expected an object of hyperparameter name to value, got {json}"),
        )
    })?;
    let mut config = Configuration::with_capacity(object.len());
    for (name, json_value) in object {
        let value = Value::from_json(json_value).ok_or_else(|| {
            Error::invalid(
                CONFIG_CONTEXT,
                name,
                format!("value {json_value} is not a string, number or bool"),
            )
        })?;
        config.insert(name.as_str(), value);
    }
    Ok(config)
}
