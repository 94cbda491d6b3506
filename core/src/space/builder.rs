//! Building a space: checking definitions, ordering columns and compiling conditions.

use std::collections::{HashMap, HashSet};
use std::sync::Arc;

use super::condition::{Compiled, Condition, ConditionExpr, Forbidden, Test};
use super::hyperparameter::Hyperparameter;
use super::value::Value;
use super::{ConfigSpace, ERROR_CONTEXT};
use crate::rng;
use crate::{Error, Result};

/// Samples tried when checking that the forbidden clauses leave room to sample.
const FEASIBILITY_SAMPLES: usize = 1000;

/// Collects hyperparameters, conditions and forbidden clauses; [`SpaceBuilder::build`] checks
/// them all and returns the space. Methods take `&mut self` so both chains and loops work:
///
/// ```
/// use mpcfolio_core::space::{Condition, ConfigSpace, Hyperparameter};
/// let space = ConfigSpace::builder()
///     .add(Hyperparameter::float("lr", 1e-5, 1.0).log().default(1e-3))
///     .add(Hyperparameter::categorical("kind", ["a", "b"]))
///     .add(Hyperparameter::int("width", 16, 256))
///     .condition(Condition::equals("width", "kind", "b"))
///     .build()
///     .unwrap();
/// assert_eq!(space.len(), 3);
/// ```
#[derive(Clone, Debug, Default)]
pub struct SpaceBuilder {
    name: Option<String>,
    hyperparameters: Vec<Hyperparameter>,
    conditions: Vec<Condition>,
    forbiddens: Vec<Forbidden>,
}

impl SpaceBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    /// The space's name (ConfigSpace's `name`; optional).
    pub fn name(&mut self, name: impl Into<String>) -> &mut Self {
        self.name = Some(name.into());
        self
    }

    pub fn add(&mut self, hyperparameter: Hyperparameter) -> &mut Self {
        self.hyperparameters.push(hyperparameter);
        self
    }

    pub fn add_all(
        &mut self,
        hyperparameters: impl IntoIterator<Item = Hyperparameter>,
    ) -> &mut Self {
        self.hyperparameters.extend(hyperparameters);
        self
    }

    /// A child's activation condition; each child has at most one (combine with
    /// [`ConditionExpr::and`] / [`ConditionExpr::or`]).
    pub fn condition(&mut self, condition: Condition) -> &mut Self {
        self.conditions.push(condition);
        self
    }

    pub fn forbid(&mut self, forbidden: Forbidden) -> &mut Self {
        self.forbiddens.push(forbidden);
        self
    }

    /// Adds every hyperparameter of `sub` as `"<prefix>:<name>"`, active only when `parent`
    /// equals `value`, with `sub`'s conditions and forbidden clauses renamed alike. As in
    /// ConfigSpace's `add_configuration_space`, the `parent == value` condition goes on the
    /// sub's unconditioned hyperparameters only; the others depend on those, so every one
    /// is active iff `parent == value` and its own condition holds (the AND of the two).
    pub fn add_subspace(
        &mut self,
        prefix: &str,
        sub: &ConfigSpace,
        parent: &str,
        value: impl Into<Value>,
    ) -> &mut Self {
        let value = value.into();
        let rename = |name: &str| format!("{prefix}:{name}");
        for hp in sub.hyperparameters() {
            let new_name = rename(hp.name());
            if sub.condition_of(hp.name()).is_none() {
                self.conditions
                    .push(Condition::equals(new_name.clone(), parent, value.clone()));
            }
            self.hyperparameters.push(hp.clone().with_name(new_name));
        }
        for condition in sub.conditions() {
            let mut when = condition.when.clone();
            when.rename(&rename);
            self.conditions
                .push(Condition::new(rename(&condition.child), when));
        }
        for forbidden in sub.forbiddens() {
            let mut forbidden = forbidden.clone();
            forbidden.rename(&rename);
            self.forbiddens.push(forbidden);
        }
        self
    }

    /// Checks everything and builds the space. Errors name the offending hyperparameter:
    /// bad bounds or choices, a default outside the domain, a duplicate name, a condition on
    /// a missing hyperparameter or with an illegal value, a second condition on one child, a
    /// cycle of conditions, a forbidden clause on a missing hyperparameter, a forbidden
    /// default configuration (as ConfigSpace), or forbidden clauses that exclude (nearly)
    /// the whole space (no valid configuration among 1000 samples).
    pub fn build(&self) -> Result<ConfigSpace> {
        let declared = self.checked_hyperparameters()?;
        let by_name: HashMap<&str, usize> = declared
            .iter()
            .enumerate()
            .map(|(i, hp)| (hp.name(), i))
            .collect();

        let mut condition_of: Vec<Option<Condition>> = vec![None; declared.len()];
        for condition in &self.conditions {
            let child = *by_name.get(condition.child.as_str()).ok_or_else(|| {
                Error::invalid(
                    ERROR_CONTEXT,
                    &condition.child,
                    format!("condition {condition}: the child is not a hyperparameter"),
                )
            })?;
            let checked = Condition::new(
                condition.child.clone(),
                check_expr(&condition.when, condition, &declared, &by_name)?,
            );
            if let Some(existing) = &condition_of[child] {
                return Err(Error::invalid(
                    ERROR_CONTEXT,
                    &condition.child,
                    format!(
                        "has two conditions ({existing} and {condition}); combine them with \
                         ConditionExpr::and or ConditionExpr::or"
                    ),
                ));
            }
            condition_of[child] = Some(checked);
        }

        let parents_by_decl: Vec<Vec<usize>> = condition_of
            .iter()
            .map(|c| {
                c.as_ref().map_or_else(Vec::new, |c| {
                    c.parents().iter().map(|p| by_name[p]).collect()
                })
            })
            .collect();
        let depth = depths(&declared, &parents_by_decl)?;

        // Columns: parents before children (by depth), then by name, as ConfigSpace 1.x.
        let mut order: Vec<usize> = (0..declared.len()).collect();
        order.sort_by(|&a, &b| (depth[a], declared[a].name()).cmp(&(depth[b], declared[b].name())));
        let column_of_decl: Vec<usize> = {
            let mut column = vec![0; order.len()];
            for (col, &decl) in order.iter().enumerate() {
                column[decl] = col;
            }
            column
        };

        let hyperparameters: Vec<Hyperparameter> =
            order.iter().map(|&d| declared[d].clone()).collect();
        let columns: HashMap<String, usize> = hyperparameters
            .iter()
            .enumerate()
            .map(|(col, hp)| (hp.name().to_string(), col))
            .collect();
        let conditions_by_column: Vec<Option<Condition>> =
            order.iter().map(|&d| condition_of[d].clone()).collect();
        let compiled_conditions = conditions_by_column
            .iter()
            .map(|c| {
                c.as_ref()
                    .map(|c| compile_expr(&c.when, &hyperparameters, &columns))
            })
            .collect();
        let parents = order
            .iter()
            .map(|&d| {
                parents_by_decl[d]
                    .iter()
                    .map(|&p| column_of_decl[p])
                    .collect()
            })
            .collect();

        let mut forbiddens = Vec::with_capacity(self.forbiddens.len());
        let mut compiled_forbiddens = Vec::with_capacity(self.forbiddens.len());
        for forbidden in &self.forbiddens {
            let checked = check_forbidden(forbidden, forbidden, &hyperparameters, &columns)?;
            compiled_forbiddens.push(compile_forbidden(&checked, &hyperparameters, &columns));
            forbiddens.push(checked);
        }

        let default_units: Vec<f64> = hyperparameters
            .iter()
            .map(|hp| {
                hp.encode(&hp.default_value())
                    .expect("defaults were checked against their domains")
            })
            .collect();
        let kinds = hyperparameters
            .iter()
            .map(Hyperparameter::column_kind)
            .collect();
        let names: Vec<Arc<str>> = hyperparameters.iter().map(|hp| hp.name().into()).collect();
        let depth = order.iter().map(|&d| depth[d]).collect();

        let mut space = ConfigSpace {
            name: self.name.clone(),
            hyperparameters,
            names,
            columns,
            conditions: conditions_by_column,
            forbiddens,
            compiled_conditions,
            compiled_forbiddens,
            parents,
            depth,
            kinds,
            default_units,
            default_vector: Vec::new(),
        };
        let mut default_vector = space.default_units.clone();
        space.repair_activity(&mut default_vector);
        space.default_vector = default_vector;
        space.check_forbiddens_leave_room()?;
        if let Some(at) = space.violated_forbidden(&space.default_vector) {
            return Err(Error::invalid(
                ERROR_CONTEXT,
                space.forbidden_names(at),
                format!(
                    "the default configuration is forbidden by {}",
                    space.forbiddens[at]
                ),
            ));
        }
        Ok(space)
    }

    /// Each hyperparameter checked, names distinct, defaults resolved and made explicit.
    fn checked_hyperparameters(&self) -> Result<Vec<Hyperparameter>> {
        let mut seen: HashSet<&str> = HashSet::new();
        let mut out = Vec::with_capacity(self.hyperparameters.len());
        for hp in &self.hyperparameters {
            hp.check()?;
            if !seen.insert(hp.name()) {
                return Err(Error::invalid(ERROR_CONTEXT, hp.name(), "is defined twice"));
            }
            let default = hp.default_value();
            out.push(hp.clone().with_default_option(Some(default)));
        }
        Ok(out)
    }
}

impl ConfigSpace {
    /// Fails when no sampled configuration avoids the forbidden clauses.
    fn check_forbiddens_leave_room(&self) -> Result<()> {
        if self.compiled_forbiddens.is_empty() {
            return Ok(());
        }
        let mut rng = rng::seeded(0);
        let mut vector = vec![f64::NAN; self.len()];
        for _ in 0..FEASIBILITY_SAMPLES {
            self.draw_vector(&mut rng, &mut vector);
            if self.violated_forbidden(&vector).is_none() {
                return Ok(());
            }
        }
        let clauses: Vec<String> = self.forbiddens.iter().map(ToString::to_string).collect();
        let names: Vec<&str> = (0..self.forbiddens.len())
            .flat_map(|i| self.forbidden_name_list(i))
            .collect();
        Err(Error::invalid(
            ERROR_CONTEXT,
            dedup_join(&names),
            format!(
                "the forbidden clauses exclude the whole space (no valid configuration in \
                 {FEASIBILITY_SAMPLES} samples): {}",
                clauses.join("; ")
            ),
        ))
    }
}

pub(crate) fn dedup_join(names: &[&str]) -> String {
    let mut unique: Vec<&str> = Vec::new();
    for name in names {
        if !unique.contains(name) {
            unique.push(name);
        }
    }
    unique.join(", ")
}

/// The expression with parents checked and values coerced to the parents' own types.
fn check_expr(
    expr: &ConditionExpr,
    condition: &Condition,
    hps: &[Hyperparameter],
    by_name: &HashMap<&str, usize>,
) -> Result<ConditionExpr> {
    let problem = |message: String| {
        Error::invalid(
            ERROR_CONTEXT,
            &condition.child,
            format!("condition {condition}: {message}"),
        )
    };
    let parent_of = |parent: &str| -> Result<&Hyperparameter> {
        if parent == condition.child {
            return Err(problem(format!(
                "conditions form a cycle: {parent} -> {parent}"
            )));
        }
        by_name
            .get(parent)
            .map(|&i| &hps[i])
            .ok_or_else(|| problem(format!("parent {parent:?} is not a hyperparameter")))
    };
    let legal = |hp: &Hyperparameter, value: &Value| -> Result<Value> {
        hp.coerce(value)
            .filter(|v| hp.encode(v).is_ok())
            .ok_or_else(|| problem(format!("{value} is not a value of parent {:?}", hp.name())))
    };
    let orderable = |hp: &Hyperparameter| -> Result<()> {
        if hp.is_orderable() {
            Ok(())
        } else {
            Err(problem(format!(
                "parent {:?} is {} and cannot be compared with < or >",
                hp.name(),
                hp.type_name()
            )))
        }
    };
    Ok(match expr {
        ConditionExpr::Equals { parent, value } => ConditionExpr::Equals {
            parent: parent.clone(),
            value: legal(parent_of(parent)?, value)?,
        },
        ConditionExpr::NotEquals { parent, value } => ConditionExpr::NotEquals {
            parent: parent.clone(),
            value: legal(parent_of(parent)?, value)?,
        },
        ConditionExpr::LessThan { parent, value } => {
            let hp = parent_of(parent)?;
            orderable(hp)?;
            ConditionExpr::LessThan {
                parent: parent.clone(),
                value: legal(hp, value)?,
            }
        }
        ConditionExpr::GreaterThan { parent, value } => {
            let hp = parent_of(parent)?;
            orderable(hp)?;
            ConditionExpr::GreaterThan {
                parent: parent.clone(),
                value: legal(hp, value)?,
            }
        }
        ConditionExpr::In { parent, values } => {
            let hp = parent_of(parent)?;
            if values.is_empty() {
                return Err(problem("IN with no values".into()));
            }
            ConditionExpr::In {
                parent: parent.clone(),
                values: values.iter().map(|v| legal(hp, v)).collect::<Result<_>>()?,
            }
        }
        ConditionExpr::And(parts) | ConditionExpr::Or(parts) => {
            if parts.is_empty() {
                return Err(problem("a conjunction with no parts".into()));
            }
            let parts = parts
                .iter()
                .map(|p| check_expr(p, condition, hps, by_name))
                .collect::<Result<Vec<_>>>()?;
            if matches!(expr, ConditionExpr::And(_)) {
                ConditionExpr::And(parts)
            } else {
                ConditionExpr::Or(parts)
            }
        }
    })
}

fn check_forbidden(
    forbidden: &Forbidden,
    whole: &Forbidden,
    hps: &[Hyperparameter],
    columns: &HashMap<String, usize>,
) -> Result<Forbidden> {
    let hp_of = |name: &str| -> Result<&Hyperparameter> {
        columns.get(name).map(|&c| &hps[c]).ok_or_else(|| {
            Error::invalid(
                ERROR_CONTEXT,
                name,
                format!("forbidden clause {whole}: not a hyperparameter"),
            )
        })
    };
    let legal = |hp: &Hyperparameter, value: &Value| -> Result<Value> {
        hp.coerce(value)
            .filter(|v| hp.encode(v).is_ok())
            .ok_or_else(|| {
                Error::invalid(
                    ERROR_CONTEXT,
                    hp.name(),
                    format!("forbidden clause {whole}: {value} is not a value of it"),
                )
            })
    };
    Ok(match forbidden {
        Forbidden::Equals { name, value } => Forbidden::Equals {
            name: name.clone(),
            value: legal(hp_of(name)?, value)?,
        },
        Forbidden::In { name, values } => {
            let hp = hp_of(name)?;
            if values.is_empty() {
                return Err(Error::invalid(
                    ERROR_CONTEXT,
                    name,
                    format!("forbidden clause {whole}: IN with no values"),
                ));
            }
            Forbidden::In {
                name: name.clone(),
                values: values.iter().map(|v| legal(hp, v)).collect::<Result<_>>()?,
            }
        }
        Forbidden::And(clauses) | Forbidden::Or(clauses) => {
            if clauses.is_empty() {
                return Err(Error::invalid(
                    ERROR_CONTEXT,
                    "",
                    format!("forbidden clause {whole}: a conjunction with no clauses"),
                ));
            }
            let clauses = clauses
                .iter()
                .map(|c| check_forbidden(c, whole, hps, columns))
                .collect::<Result<Vec<_>>>()?;
            if matches!(forbidden, Forbidden::And(_)) {
                Forbidden::And(clauses)
            } else {
                Forbidden::Or(clauses)
            }
        }
    })
}

/// Depth of each hyperparameter: 1 for unconditioned ones, else 1 + the deepest parent
/// (ConfigSpace's `maximum_depth`). Errors on a cycle, naming it.
fn depths(hps: &[Hyperparameter], parents: &[Vec<usize>]) -> Result<Vec<usize>> {
    #[derive(Clone, Copy, PartialEq)]
    enum State {
        New,
        OnPath,
        Done,
    }
    fn visit(
        node: usize,
        parents: &[Vec<usize>],
        state: &mut [State],
        depth: &mut [usize],
        path: &mut Vec<usize>,
    ) -> std::result::Result<(), Vec<usize>> {
        match state[node] {
            State::Done => return Ok(()),
            State::OnPath => {
                let start = path.iter().position(|&n| n == node).unwrap_or(0);
                let mut cycle = path[start..].to_vec();
                cycle.push(node);
                return Err(cycle);
            }
            State::New => {}
        }
        state[node] = State::OnPath;
        path.push(node);
        let mut deepest = 0;
        for &parent in &parents[node] {
            visit(parent, parents, state, depth, path)?;
            deepest = deepest.max(depth[parent]);
        }
        path.pop();
        state[node] = State::Done;
        depth[node] = deepest + 1;
        Ok(())
    }

    let mut state = vec![State::New; hps.len()];
    let mut depth = vec![0; hps.len()];
    let mut path = Vec::new();
    for node in 0..hps.len() {
        if let Err(cycle) = visit(node, parents, &mut state, &mut depth, &mut path) {
            // The path runs child -> parent; show it parent -> child, as conditions read.
            let names: Vec<&str> = cycle.iter().rev().map(|&n| hps[n].name()).collect();
            return Err(Error::invalid(
                ERROR_CONTEXT,
                names[0],
                format!("conditions form a cycle: {}", names.join(" -> ")),
            ));
        }
    }
    Ok(depth)
}

fn encoded(hp: &Hyperparameter, value: &Value) -> f64 {
    hp.encode(value)
        .expect("condition and forbidden values were checked against their domains")
}

fn compile_expr(
    expr: &ConditionExpr,
    hps: &[Hyperparameter],
    columns: &HashMap<String, usize>,
) -> Compiled {
    let leaf = |parent: &str, test: fn(f64) -> Test, value: &Value| {
        let column = columns[parent];
        Compiled::Test {
            column,
            test: test(encoded(&hps[column], value)),
        }
    };
    match expr {
        ConditionExpr::Equals { parent, value } => leaf(parent, Test::Eq, value),
        ConditionExpr::NotEquals { parent, value } => leaf(parent, Test::Ne, value),
        ConditionExpr::LessThan { parent, value } => leaf(parent, Test::Lt, value),
        ConditionExpr::GreaterThan { parent, value } => leaf(parent, Test::Gt, value),
        ConditionExpr::In { parent, values } => {
            let column = columns[parent.as_str()];
            Compiled::Test {
                column,
                test: Test::In(values.iter().map(|v| encoded(&hps[column], v)).collect()),
            }
        }
        ConditionExpr::And(parts) => Compiled::All(
            parts
                .iter()
                .map(|p| compile_expr(p, hps, columns))
                .collect(),
        ),
        ConditionExpr::Or(parts) => Compiled::Any(
            parts
                .iter()
                .map(|p| compile_expr(p, hps, columns))
                .collect(),
        ),
    }
}

fn compile_forbidden(
    forbidden: &Forbidden,
    hps: &[Hyperparameter],
    columns: &HashMap<String, usize>,
) -> Compiled {
    match forbidden {
        Forbidden::Equals { name, value } => {
            let column = columns[name.as_str()];
            Compiled::Test {
                column,
                test: Test::Eq(encoded(&hps[column], value)),
            }
        }
        Forbidden::In { name, values } => {
            let column = columns[name.as_str()];
            Compiled::Test {
                column,
                test: Test::In(values.iter().map(|v| encoded(&hps[column], v)).collect()),
            }
        }
        Forbidden::And(clauses) => Compiled::All(
            clauses
                .iter()
                .map(|c| compile_forbidden(c, hps, columns))
                .collect(),
        ),
        Forbidden::Or(clauses) => Compiled::Any(
            clauses
                .iter()
                .map(|c| compile_forbidden(c, hps, columns))
                .collect(),
        ),
    }
}
