//! Conditions (when a hyperparameter is active) and forbidden clauses (combinations that
//! are not allowed), plus their compiled forms that evaluate on encoded vectors.

use std::fmt;

use super::value::Value;

/// `child` is active iff `when` holds. A comparison with an inactive parent never holds, so
/// a child of an inactive parent is inactive (for OR: unless another branch holds with an
/// active parent).
#[derive(Clone, Debug, PartialEq)]
pub struct Condition {
    pub child: String,
    pub when: ConditionExpr,
}

/// The test on parents that activates a child.
#[derive(Clone, Debug, PartialEq)]
pub enum ConditionExpr {
    Equals {
        parent: String,
        value: Value,
    },
    NotEquals {
        parent: String,
        value: Value,
    },
    /// Parent below `value`; the parent must be orderable (float, int, ordinal).
    LessThan {
        parent: String,
        value: Value,
    },
    /// Parent above `value`; the parent must be orderable (float, int, ordinal).
    GreaterThan {
        parent: String,
        value: Value,
    },
    In {
        parent: String,
        values: Vec<Value>,
    },
    And(Vec<ConditionExpr>),
    Or(Vec<ConditionExpr>),
}

impl Condition {
    pub fn new(child: impl Into<String>, when: ConditionExpr) -> Self {
        Condition {
            child: child.into(),
            when,
        }
    }

    pub fn equals(
        child: impl Into<String>,
        parent: impl Into<String>,
        value: impl Into<Value>,
    ) -> Self {
        Self::new(child, ConditionExpr::equals(parent, value))
    }

    pub fn not_equals(
        child: impl Into<String>,
        parent: impl Into<String>,
        value: impl Into<Value>,
    ) -> Self {
        Self::new(child, ConditionExpr::not_equals(parent, value))
    }

    pub fn less_than(
        child: impl Into<String>,
        parent: impl Into<String>,
        value: impl Into<Value>,
    ) -> Self {
        Self::new(child, ConditionExpr::less_than(parent, value))
    }

    pub fn greater_than(
        child: impl Into<String>,
        parent: impl Into<String>,
        value: impl Into<Value>,
    ) -> Self {
        Self::new(child, ConditionExpr::greater_than(parent, value))
    }

    pub fn is_in<V: Into<Value>>(
        child: impl Into<String>,
        parent: impl Into<String>,
        values: impl IntoIterator<Item = V>,
    ) -> Self {
        Self::new(child, ConditionExpr::is_in(parent, values))
    }

    /// The distinct parents named in this condition, in order of appearance.
    pub fn parents(&self) -> Vec<&str> {
        let mut parents = Vec::new();
        self.when.collect_parents(&mut parents);
        parents
    }
}

impl ConditionExpr {
    pub fn equals(parent: impl Into<String>, value: impl Into<Value>) -> Self {
        ConditionExpr::Equals {
            parent: parent.into(),
            value: value.into(),
        }
    }

    pub fn not_equals(parent: impl Into<String>, value: impl Into<Value>) -> Self {
        ConditionExpr::NotEquals {
            parent: parent.into(),
            value: value.into(),
        }
    }

    pub fn less_than(parent: impl Into<String>, value: impl Into<Value>) -> Self {
        ConditionExpr::LessThan {
            parent: parent.into(),
            value: value.into(),
        }
    }

    pub fn greater_than(parent: impl Into<String>, value: impl Into<Value>) -> Self {
        ConditionExpr::GreaterThan {
            parent: parent.into(),
            value: value.into(),
        }
    }

    pub fn is_in<V: Into<Value>>(
        parent: impl Into<String>,
        values: impl IntoIterator<Item = V>,
    ) -> Self {
        ConditionExpr::In {
            parent: parent.into(),
            values: values.into_iter().map(Into::into).collect(),
        }
    }

    pub fn and(parts: impl IntoIterator<Item = ConditionExpr>) -> Self {
        ConditionExpr::And(parts.into_iter().collect())
    }

    pub fn or(parts: impl IntoIterator<Item = ConditionExpr>) -> Self {
        ConditionExpr::Or(parts.into_iter().collect())
    }

    fn collect_parents<'a>(&'a self, out: &mut Vec<&'a str>) {
        match self {
            ConditionExpr::Equals { parent, .. }
            | ConditionExpr::NotEquals { parent, .. }
            | ConditionExpr::LessThan { parent, .. }
            | ConditionExpr::GreaterThan { parent, .. }
            | ConditionExpr::In { parent, .. } => {
                if !out.contains(&parent.as_str()) {
                    out.push(parent);
                }
            }
            ConditionExpr::And(parts) | ConditionExpr::Or(parts) => {
                for part in parts {
                    part.collect_parents(out);
                }
            }
        }
    }

    /// Renames every parent (for prefixed subspaces).
    pub(crate) fn rename(&mut self, rename: &impl Fn(&str) -> String) {
        match self {
            ConditionExpr::Equals { parent, .. }
            | ConditionExpr::NotEquals { parent, .. }
            | ConditionExpr::LessThan { parent, .. }
            | ConditionExpr::GreaterThan { parent, .. }
            | ConditionExpr::In { parent, .. } => *parent = rename(parent),
            ConditionExpr::And(parts) | ConditionExpr::Or(parts) => {
                for part in parts {
                    part.rename(rename);
                }
            }
        }
    }
}

impl fmt::Display for ConditionExpr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConditionExpr::Equals { parent, value } => write!(f, "{parent} == {value}"),
            ConditionExpr::NotEquals { parent, value } => write!(f, "{parent} != {value}"),
            ConditionExpr::LessThan { parent, value } => write!(f, "{parent} < {value}"),
            ConditionExpr::GreaterThan { parent, value } => write!(f, "{parent} > {value}"),
            ConditionExpr::In { parent, values } => {
                write!(f, "{parent} in {}", values_list(values))
            }
            ConditionExpr::And(parts) => join(f, parts, " && "),
            ConditionExpr::Or(parts) => join(f, parts, " || "),
        }
    }
}

impl fmt::Display for Condition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} | {}", self.child, self.when)
    }
}

/// A combination of values that no configuration may have. A clause on an inactive
/// hyperparameter never matches.
#[derive(Clone, Debug, PartialEq)]
pub enum Forbidden {
    Equals {
        name: String,
        value: Value,
    },
    In {
        name: String,
        values: Vec<Value>,
    },
    /// All clauses match (ConfigSpace's ForbiddenAndConjunction).
    And(Vec<Forbidden>),
    /// Any clause matches.
    Or(Vec<Forbidden>),
}

impl Forbidden {
    pub fn equals(name: impl Into<String>, value: impl Into<Value>) -> Self {
        Forbidden::Equals {
            name: name.into(),
            value: value.into(),
        }
    }

    pub fn is_in<V: Into<Value>>(
        name: impl Into<String>,
        values: impl IntoIterator<Item = V>,
    ) -> Self {
        Forbidden::In {
            name: name.into(),
            values: values.into_iter().map(Into::into).collect(),
        }
    }

    pub fn and(clauses: impl IntoIterator<Item = Forbidden>) -> Self {
        Forbidden::And(clauses.into_iter().collect())
    }

    pub fn or(clauses: impl IntoIterator<Item = Forbidden>) -> Self {
        Forbidden::Or(clauses.into_iter().collect())
    }

    pub(crate) fn rename(&mut self, rename: &impl Fn(&str) -> String) {
        match self {
            Forbidden::Equals { name, .. } | Forbidden::In { name, .. } => *name = rename(name),
            Forbidden::And(clauses) | Forbidden::Or(clauses) => {
                for clause in clauses {
                    clause.rename(rename);
                }
            }
        }
    }
}

impl fmt::Display for Forbidden {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Forbidden::Equals { name, value } => write!(f, "{name} == {value}"),
            Forbidden::In { name, values } => write!(f, "{name} in {}", values_list(values)),
            Forbidden::And(clauses) => join(f, clauses, " && "),
            Forbidden::Or(clauses) => join(f, clauses, " || "),
        }
    }
}

fn values_list(values: &[Value]) -> String {
    let shown: Vec<String> = values.iter().map(ToString::to_string).collect();
    format!("{{{}}}", shown.join(", "))
}

fn join<T: fmt::Display>(f: &mut fmt::Formatter<'_>, parts: &[T], sep: &str) -> fmt::Result {
    f.write_str("(")?;
    for (i, part) in parts.iter().enumerate() {
        if i > 0 {
            f.write_str(sep)?;
        }
        write!(f, "{part}")?;
    }
    f.write_str(")")
}

/// A condition or forbidden clause over encoded vectors: a leaf tests one column and never
/// holds when that column is NaN (inactive).
#[derive(Clone, Debug)]
pub(crate) enum Compiled {
    Test { column: usize, test: Test },
    All(Vec<Compiled>),
    Any(Vec<Compiled>),
}

#[derive(Clone, Debug)]
pub(crate) enum Test {
    Eq(f64),
    Ne(f64),
    Lt(f64),
    Gt(f64),
    In(Vec<f64>),
}

impl Compiled {
    pub(crate) fn holds(&self, vector: &[f64]) -> bool {
        match self {
            Compiled::Test { column, test } => {
                let x = vector[*column];
                !x.is_nan()
                    && match test {
                        Test::Eq(v) => x == *v,
                        Test::Ne(v) => x != *v,
                        Test::Lt(v) => x < *v,
                        Test::Gt(v) => x > *v,
                        Test::In(vs) => vs.contains(&x),
                    }
            }
            Compiled::All(parts) => parts.iter().all(|p| p.holds(vector)),
            Compiled::Any(parts) => parts.iter().any(|p| p.holds(vector)),
        }
    }

    /// Whether any leaf tests `column`.
    pub(crate) fn mentions(&self, column: usize) -> bool {
        match self {
            Compiled::Test { column: c, .. } => *c == column,
            Compiled::All(parts) | Compiled::Any(parts) => parts.iter().any(|p| p.mentions(column)),
        }
    }
}
