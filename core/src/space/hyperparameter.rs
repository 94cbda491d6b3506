//! Hyperparameter definitions and their mapping to and from the unit vector encoding.

use rand::seq::SliceRandom;
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};

use super::value::Value;
use crate::rng::Rng;
use crate::{Error, Result};

/// ConfigSpace rounds computed float defaults to 13 decimal places (`ROUND_PLACES`, via
/// numpy's `rint(x * 1e13) / 1e13`); we do the same so default configurations compare equal.
/// A literal, because `10f64.powi(13)` is not exact.
const DEFAULT_ROUND_SCALE: f64 = 1e13;

/// The vector value of a constant. ConfigSpace 1.x encodes an active constant as 1.0.
pub(crate) const CONSTANT_VECTOR: f64 = 1.0;

const ERROR_CONTEXT: &str = "configuration space";

/// What values a hyperparameter takes.
#[derive(Clone, Debug, PartialEq)]
pub enum Domain {
    /// Uniform on `[lower, upper]`, or log-uniform when `log`.
    Float { lower: f64, upper: f64, log: bool },
    /// Uniform on the integers of `[lower, upper]`, or log-uniform when `log`.
    Int { lower: i64, upper: i64, log: bool },
    /// Unordered choices, sampled uniformly or by `weights` (relative, need not sum to 1).
    Categorical {
        choices: Vec<Value>,
        weights: Option<Vec<f64>>,
    },
    /// Ordered choices.
    Ordinal { sequence: Vec<Value> },
    /// A single value.
    Constant { value: Value },
}

/// How the surrogate should treat a vector column.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ColumnKind {
    /// An ordered column with values in `[lower, upper]`: `[0, 1]` for floats and ints,
    /// `[0, k-1]` for ordinals.
    Continuous { lower: f64, upper: f64 },
    /// An unordered column holding an index in `0..choices` (a constant is one choice).
    Categorical { choices: usize },
}

impl ColumnKind {
    pub fn is_categorical(&self) -> bool {
        matches!(self, ColumnKind::Categorical { .. })
    }
}

/// One hyperparameter: a name, a domain and an optional default (resolved by the space:
/// first choice for categorical and ordinal, highest weight when weighted, midpoint for
/// numbers — in log space when log, ints rounded half to even as numpy does).
#[derive(Clone, Debug, PartialEq)]
pub struct Hyperparameter {
    name: String,
    domain: Domain,
    default: Option<Value>,
    meta: Option<serde_json::Value>,
    /// A builder call that does not fit the domain (e.g. `.log()` on a categorical), reported
    /// when the space is built so the chain stays infallible.
    misuse: Option<String>,
}

impl Hyperparameter {
    pub fn new(name: impl Into<String>, domain: Domain) -> Self {
        Hyperparameter {
            name: name.into(),
            domain,
            default: None,
            meta: None,
            misuse: None,
        }
    }

    pub fn float(name: impl Into<String>, lower: f64, upper: f64) -> Self {
        Self::new(
            name,
            Domain::Float {
                lower,
                upper,
                log: false,
            },
        )
    }

    pub fn int(name: impl Into<String>, lower: i64, upper: i64) -> Self {
        Self::new(
            name,
            Domain::Int {
                lower,
                upper,
                log: false,
            },
        )
    }

    pub fn categorical<V: Into<Value>>(
        name: impl Into<String>,
        choices: impl IntoIterator<Item = V>,
    ) -> Self {
        Self::new(
            name,
            Domain::Categorical {
                choices: choices.into_iter().map(Into::into).collect(),
                weights: None,
            },
        )
    }

    /// A categorical over `[false, true]`, default `false`.
    pub fn boolean(name: impl Into<String>) -> Self {
        Self::categorical(name, [false, true])
    }

    pub fn ordinal<V: Into<Value>>(
        name: impl Into<String>,
        sequence: impl IntoIterator<Item = V>,
    ) -> Self {
        Self::new(
            name,
            Domain::Ordinal {
                sequence: sequence.into_iter().map(Into::into).collect(),
            },
        )
    }

    pub fn constant(name: impl Into<String>, value: impl Into<Value>) -> Self {
        Self::new(
            name,
            Domain::Constant {
                value: value.into(),
            },
        )
    }

    /// Log scale, for float and int hyperparameters.
    pub fn log(mut self) -> Self {
        match &mut self.domain {
            Domain::Float { log, .. } | Domain::Int { log, .. } => *log = true,
            _ => self.misuse = Some("log scale applies only to float and int".into()),
        }
        self
    }

    pub fn default(mut self, value: impl Into<Value>) -> Self {
        self.default = Some(value.into());
        self
    }

    /// Sampling weights of a categorical's choices.
    pub fn weights(mut self, weights: impl IntoIterator<Item = f64>) -> Self {
        match &mut self.domain {
            Domain::Categorical { weights: w, .. } => *w = Some(weights.into_iter().collect()),
            _ => self.misuse = Some("weights apply only to categorical".into()),
        }
        self
    }

    /// Free-form user data, kept and written (ConfigSpace's `meta`).
    pub fn meta(mut self, meta: serde_json::Value) -> Self {
        self.meta = Some(meta);
        self
    }

    pub(crate) fn with_name(mut self, name: String) -> Self {
        self.name = name;
        self
    }

    pub(crate) fn with_meta(mut self, meta: Option<serde_json::Value>) -> Self {
        self.meta = meta;
        self
    }

    pub(crate) fn with_default_option(mut self, default: Option<Value>) -> Self {
        self.default = default;
        self
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    pub fn meta_data(&self) -> Option<&serde_json::Value> {
        self.meta.as_ref()
    }

    pub fn is_log(&self) -> bool {
        matches!(
            self.domain,
            Domain::Float { log: true, .. } | Domain::Int { log: true, .. }
        )
    }

    /// The default given explicitly, if any (in a built space every default is explicit).
    pub fn explicit_default(&self) -> Option<&Value> {
        self.default.as_ref()
    }

    /// The effective default (see the type's docs). For an invalid definition it may be
    /// meaningless; the space checks definitions before using it.
    pub fn default_value(&self) -> Value {
        if let Some(given) = &self.default {
            return self.coerce(given).unwrap_or_else(|| given.clone());
        }
        match &self.domain {
            Domain::Float { lower, upper, log } => {
                let mid = unit_to_float(0.5, *lower, *upper, *log);
                let scale = DEFAULT_ROUND_SCALE;
                Value::Float(((mid * scale).round_ties_even() / scale).clamp(*lower, *upper))
            }
            Domain::Int { lower, upper, log } => Value::Int(unit_to_int(0.5, *lower, *upper, *log)),
            Domain::Categorical { choices, weights } => {
                let at = weights.as_ref().map_or(0, |w| first_argmax(w));
                choices.get(at).cloned().unwrap_or(Value::Int(0))
            }
            Domain::Ordinal { sequence } => sequence.first().cloned().unwrap_or(Value::Int(0)),
            Domain::Constant { value } => value.clone(),
        }
    }

    /// ConfigSpace's JSON type name.
    pub fn type_name(&self) -> &'static str {
        match self.domain {
            Domain::Float { .. } => "uniform_float",
            Domain::Int { .. } => "uniform_int",
            Domain::Categorical { .. } => "categorical",
            Domain::Ordinal { .. } => "ordinal",
            Domain::Constant { .. } => "constant",
        }
    }

    /// Number of distinct values (`None` for floats).
    pub fn size(&self) -> Option<usize> {
        match &self.domain {
            Domain::Float { .. } => None,
            Domain::Int { lower, upper, .. } => usize::try_from(upper.abs_diff(*lower))
                .ok()
                .and_then(|d| d.checked_add(1)),
            Domain::Categorical { choices, .. } => Some(choices.len()),
            Domain::Ordinal { sequence } => Some(sequence.len()),
            Domain::Constant { .. } => Some(1),
        }
    }

    /// Whether conditions may compare this hyperparameter with `<` and `>`.
    pub fn is_orderable(&self) -> bool {
        matches!(
            self.domain,
            Domain::Float { .. } | Domain::Int { .. } | Domain::Ordinal { .. }
        )
    }

    pub fn column_kind(&self) -> ColumnKind {
        match &self.domain {
            Domain::Float { .. } | Domain::Int { .. } => ColumnKind::Continuous {
                lower: 0.0,
                upper: 1.0,
            },
            Domain::Ordinal { sequence } => ColumnKind::Continuous {
                lower: 0.0,
                upper: sequence.len().saturating_sub(1) as f64,
            },
            Domain::Categorical { choices, .. } => ColumnKind::Categorical {
                choices: choices.len(),
            },
            Domain::Constant { .. } => ColumnKind::Categorical { choices: 1 },
        }
    }

    fn invalid(&self, message: impl Into<String>) -> Error {
        Error::invalid(ERROR_CONTEXT, &self.name, message)
    }

    /// Checks the definition: bounds, log scale, choices, weights and the default.
    pub fn check(&self) -> Result<()> {
        if self.name.is_empty() {
            return Err(self.invalid("hyperparameter name is empty"));
        }
        if let Some(misuse) = &self.misuse {
            return Err(self.invalid(misuse.clone()));
        }
        match &self.domain {
            Domain::Float { lower, upper, log } => {
                if !lower.is_finite() || !upper.is_finite() {
                    return Err(
                        self.invalid(format!("bounds must be finite, got [{lower:?}, {upper:?}]"))
                    );
                }
                check_bounds(self, *lower < *upper, *lower > 0.0, *log, [lower, upper])?;
            }
            Domain::Int { lower, upper, log } => {
                check_bounds(self, lower < upper, *lower > 0, *log, [lower, upper])?;
            }
            Domain::Categorical { choices, weights } => {
                check_choices(self, choices)?;
                if let Some(weights) = weights {
                    check_weights(self, choices.len(), weights)?;
                }
            }
            Domain::Ordinal { sequence } => check_choices(self, sequence)?,
            Domain::Constant { value } => {
                if matches!(value, Value::Float(x) if !x.is_finite()) {
                    return Err(self.invalid(format!("constant {value} is not finite")));
                }
            }
        }
        if let Some(given) = &self.default {
            let coerced = self.coerce(given).unwrap_or_else(|| given.clone());
            self.encode(&coerced)
                .map_err(|problem| self.invalid(format!("default {problem}")))?;
        }
        Ok(())
    }

    /// `value` in this hyperparameter's own representation when it denotes a legal value
    /// loosely (an int for a float, an integral float for an int, a number equal to a numeric
    /// choice); used for definitions and JSON, where number types are not reliable.
    pub(crate) fn coerce(&self, value: &Value) -> Option<Value> {
        match (&self.domain, value) {
            (Domain::Float { .. }, Value::Int(i)) => Some(Value::Float(*i as f64)),
            (Domain::Float { .. }, Value::Float(_)) => Some(value.clone()),
            (Domain::Int { .. }, Value::Float(x))
                if x.fract() == 0.0 && x.abs() < 9.007_199_254_740_992e15 =>
            {
                Some(Value::Int(*x as i64))
            }
            (Domain::Int { .. }, Value::Int(_)) => Some(value.clone()),
            (Domain::Categorical { choices, .. }, _)
            | (Domain::Ordinal { sequence: choices }, _) => choices
                .iter()
                .find(|c| *c == value)
                .or_else(|| choices.iter().find(|c| c.loosely_equals(value)))
                .cloned(),
            (Domain::Constant { value: constant }, _) => {
                constant.loosely_equals(value).then(|| constant.clone())
            }
            _ => None,
        }
    }

    /// The vector value of a legal `value` of the exact type; the error describes the problem
    /// ("value 2.0 is outside [0.0, 1.0]"), to be prefixed with what the value was.
    pub(crate) fn encode(&self, value: &Value) -> std::result::Result<f64, String> {
        match (&self.domain, value) {
            (Domain::Float { lower, upper, log }, Value::Float(x)) => {
                if x.is_finite() && *lower <= *x && *x <= *upper {
                    Ok(float_to_unit(*x, *lower, *upper, *log))
                } else {
                    Err(format!("{value} is outside [{lower:?}, {upper:?}]"))
                }
            }
            (Domain::Int { lower, upper, log }, Value::Int(i)) => {
                if lower <= i && i <= upper {
                    Ok(float_to_unit(*i as f64, *lower as f64, *upper as f64, *log))
                } else {
                    Err(format!("{value} is outside [{lower}, {upper}]"))
                }
            }
            (Domain::Categorical { choices, .. }, _)
            | (Domain::Ordinal { sequence: choices }, _) => choices
                .iter()
                .position(|c| c == value)
                .map(|i| i as f64)
                .ok_or_else(|| format!("{value} is not one of {}", list(choices))),
            (Domain::Constant { value: constant }, _) if constant == value => Ok(CONSTANT_VECTOR),
            (Domain::Constant { value: constant }, _) => {
                Err(format!("{value} is not the constant {constant}"))
            }
            (Domain::Float { .. }, _) => Err(format!(
                "{value} has the wrong type: expected a float, got {}",
                value.type_name()
            )),
            (Domain::Int { .. }, _) => Err(format!(
                "{value} has the wrong type: expected an int, got {}",
                value.type_name()
            )),
        }
    }

    /// The value of an encoded column entry; `None` if `x` is not a legal vector value.
    /// Floats and ints accept any `x` in `[0, 1]` (ints round to the nearest integer);
    /// indices must be exact.
    pub(crate) fn decode(&self, x: f64) -> Option<Value> {
        match &self.domain {
            Domain::Float { lower, upper, log } => (0.0..=1.0)
                .contains(&x)
                .then(|| Value::Float(unit_to_float(x, *lower, *upper, *log))),
            Domain::Int { lower, upper, log } => (0.0..=1.0)
                .contains(&x)
                .then(|| Value::Int(unit_to_int(x, *lower, *upper, *log))),
            Domain::Categorical { choices, .. } | Domain::Ordinal { sequence: choices } => {
                index_of(x, choices.len()).map(|i| choices[i].clone())
            }
            Domain::Constant { value } => (x == CONSTANT_VECTOR).then(|| value.clone()),
        }
    }

    /// A random vector value from this hyperparameter's prior.
    pub(crate) fn sample_unit(&self, rng: &mut Rng) -> f64 {
        match &self.domain {
            Domain::Float { .. } => rng.random::<f64>(),
            Domain::Int { lower, upper, log } => {
                let value = if *log {
                    // Log-uniform over [lower - 0.5, upper + 0.5], so the end values get a
                    // full rounding bin like the others.
                    let lo = (*lower as f64 - 0.5).max(f64::MIN_POSITIVE).ln();
                    let hi = (*upper as f64 + 0.5).ln();
                    let x = rng.random_range(lo..hi).exp().round_ties_even() as i64;
                    x.clamp(*lower, *upper)
                } else {
                    rng.random_range(*lower..=*upper)
                };
                float_to_unit(value as f64, *lower as f64, *upper as f64, *log)
            }
            Domain::Categorical { choices, weights } => match weights {
                Some(weights) => weighted_index(weights, rng) as f64,
                None => rng.random_range(0..choices.len()) as f64,
            },
            Domain::Ordinal { sequence } => rng.random_range(0..sequence.len()) as f64,
            Domain::Constant { .. } => CONSTANT_VECTOR,
        }
    }

    /// Vector values near `x`, all different from `x`, as ConfigSpace's one-exchange
    /// neighbourhood: for floats, `numeric` Gaussian steps (sd `stdev`) redrawn when they
    /// leave [0, 1] (ConfigSpace truncates rather than clips, so bounds get no pile-up of
    /// duplicates); for ints, `numeric` distinct integers from such steps, widening the sd
    /// towards 1 when few are found, or every other integer when there are at most `numeric`;
    /// every other choice for a categorical; the adjacent entries for an ordinal.
    pub(crate) fn neighbour_units(
        &self,
        x: f64,
        numeric: usize,
        stdev: f64,
        rng: &mut Rng,
        out: &mut Vec<f64>,
    ) {
        const FLOAT_TRIES: usize = 100;
        const INT_WIDENINGS: usize = 10;
        const INT_DRAWS_PER_NEIGHBOUR: usize = 8;
        out.clear();
        let gaussian_step = |rng: &mut Rng, sd: f64| {
            let step: f64 = StandardNormal.sample(rng);
            x + sd * step
        };
        match &self.domain {
            Domain::Float { .. } => {
                for _ in 0..numeric {
                    let found = (0..FLOAT_TRIES)
                        .map(|_| gaussian_step(rng, stdev))
                        .find(|y| (0.0..=1.0).contains(y) && *y != x);
                    out.extend(found);
                }
            }
            Domain::Int { lower, upper, log } => {
                let current = unit_to_int(x, *lower, *upper, *log);
                let unit =
                    |value: i64| float_to_unit(value as f64, *lower as f64, *upper as f64, *log);
                if (upper.abs_diff(*lower) as u128) <= numeric as u128 {
                    out.extend((*lower..=*upper).filter(|v| *v != current).map(unit));
                    out.shuffle(rng);
                    return;
                }
                'widen: for widening in 0..=INT_WIDENINGS {
                    let sd = stdev + (1.0 - stdev) * widening as f64 / INT_WIDENINGS as f64;
                    for _ in 0..numeric * INT_DRAWS_PER_NEIGHBOUR {
                        let y = gaussian_step(rng, sd);
                        if !(0.0..=1.0).contains(&y) {
                            continue;
                        }
                        let value = unit_to_int(y, *lower, *upper, *log);
                        let u = unit(value);
                        if value != current && !out.contains(&u) {
                            out.push(u);
                            if out.len() == numeric {
                                break 'widen;
                            }
                        }
                    }
                }
            }
            Domain::Categorical { choices, .. } => {
                out.extend((0..choices.len()).map(|i| i as f64).filter(|&i| i != x));
                out.shuffle(rng);
            }
            Domain::Ordinal { sequence } => {
                if x >= 1.0 {
                    out.push(x - 1.0);
                }
                if x + 1.0 < sequence.len() as f64 {
                    out.push(x + 1.0);
                }
                out.shuffle(rng);
            }
            Domain::Constant { .. } => {}
        }
    }
}

fn check_bounds<T: std::fmt::Debug>(
    hp: &Hyperparameter,
    ordered: bool,
    positive: bool,
    log: bool,
    [lower, upper]: [T; 2],
) -> Result<()> {
    if !ordered {
        return Err(hp.invalid(format!(
            "lower bound {lower:?} must be below upper bound {upper:?}"
        )));
    }
    if log && !positive {
        return Err(hp.invalid(format!(
            "log scale needs a positive lower bound, got {lower:?}"
        )));
    }
    Ok(())
}

fn check_choices(hp: &Hyperparameter, choices: &[Value]) -> Result<()> {
    if choices.is_empty() {
        return Err(hp.invalid("has no choices"));
    }
    for (i, choice) in choices.iter().enumerate() {
        if matches!(choice, Value::Float(x) if !x.is_finite()) {
            return Err(hp.invalid(format!("choice {choice} is not finite")));
        }
        if choices[..i].iter().any(|c| c.loosely_equals(choice)) {
            return Err(hp.invalid(format!("choice {choice} appears more than once")));
        }
    }
    Ok(())
}

fn check_weights(hp: &Hyperparameter, n_choices: usize, weights: &[f64]) -> Result<()> {
    if weights.len() != n_choices {
        return Err(hp.invalid(format!("{} weights for {n_choices} choices", weights.len())));
    }
    if let Some(w) = weights.iter().find(|w| !w.is_finite() || **w < 0.0) {
        return Err(hp.invalid(format!("weight {w:?} is negative or not finite")));
    }
    if weights.iter().all(|w| *w == 0.0) {
        return Err(hp.invalid("all weights are zero"));
    }
    Ok(())
}

fn list(values: &[Value]) -> String {
    let shown: Vec<String> = values.iter().map(ToString::to_string).collect();
    format!("[{}]", shown.join(", "))
}

fn first_argmax(weights: &[f64]) -> usize {
    let mut best = 0;
    for (i, w) in weights.iter().enumerate() {
        if *w > weights[best] {
            best = i;
        }
    }
    best
}

fn weighted_index(weights: &[f64], rng: &mut Rng) -> usize {
    let total: f64 = weights.iter().sum();
    let mut target = rng.random::<f64>() * total;
    for (i, w) in weights.iter().enumerate() {
        if target < *w {
            return i;
        }
        target -= w;
    }
    // Rounding left `target` past the end: the last choice with weight.
    weights.iter().rposition(|w| *w > 0.0).unwrap_or(0)
}

fn index_of(x: f64, len: usize) -> Option<usize> {
    (x >= 0.0 && x.fract() == 0.0 && x < len as f64).then_some(x as usize)
}

/// ConfigSpace's `normalize`: `(x - lower) / (upper - lower)`, of logs when `log`.
pub(crate) fn float_to_unit(x: f64, lower: f64, upper: f64, log: bool) -> f64 {
    if log {
        let (l, u) = (lower.ln(), upper.ln());
        (x.ln() - l) / (u - l)
    } else {
        (x - lower) / (upper - lower)
    }
}

/// ConfigSpace's `scale`: `x * (upper - lower) + lower` (of logs, then `exp`), clipped.
fn unit_to_float(x: f64, lower: f64, upper: f64, log: bool) -> f64 {
    let value = if log {
        let (l, u) = (lower.ln(), upper.ln());
        (x * (u - l) + l).exp()
    } else {
        x * (upper - lower) + lower
    };
    value.clamp(lower, upper)
}

fn unit_to_int(x: f64, lower: i64, upper: i64, log: bool) -> i64 {
    let value = unit_to_float(x, lower as f64, upper as f64, log).round_ties_even();
    (value as i64).clamp(lower, upper)
}
