//! The joint space of a controller: model, cost weights and optimizer, and the split of a
//! configuration into its parts.

use super::*;

/// The model part of the joint space.
#[derive(Clone, Copy)]
pub enum ModelPart<'a> {
    /// End-to-end: AutoSelect over these classes.
    Tuned(&'a [Arc<dyn ModelClass>]),
    /// Two-stage: a fixed model of this class (no model hyperparameters).
    Fixed(&'a dyn ModelClass),
    /// The controller plans with the benchmark's own simulator (no model hyperparameters; it
    /// is not linear).
    Simulator,
}

/// Hyperparameter names of the cost weights, in dimension order.
#[derive(Clone, Debug, PartialEq)]
pub struct CostNames {
    pub q: Vec<String>,
    pub f: Vec<String>,
    pub r: Vec<String>,
    /// `<x>_goal`, present in a space only for the tunable goal dimensions.
    pub goal: Vec<String>,
}

/// Dimension names made safe for hyperparameter names (see the module docs): letters, digits,
/// `_`, `.` and `-` are kept, any other character becomes `_`, and a name already taken gets
/// `_<index>` appended.
pub fn sanitise_names(names: &[String]) -> Vec<String> {
    let mut out: Vec<String> = Vec::with_capacity(names.len());
    for (i, name) in names.iter().enumerate() {
        let mut s: String = name
            .chars()
            .map(|c| {
                if c.is_alphanumeric() || matches!(c, '_' | '.' | '-') {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        if s.is_empty() {
            s = format!("dim{i}");
        }
        while out.contains(&s) {
            s = format!("{s}_{i}");
        }
        out.push(s);
    }
    out
}

pub fn cost_names(system: &System) -> CostNames {
    let states = sanitise_names(&system.state_names);
    let controls = sanitise_names(&system.control_names);
    CostNames {
        q: states.iter().map(|s| format!("{s}_Q")).collect(),
        f: states.iter().map(|s| format!("{s}_F")).collect(),
        r: controls.iter().map(|s| format!("{s}_R")).collect(),
        goal: states.iter().map(|s| format!("{s}_goal")).collect(),
    }
}

pub(super) fn weight(name: &str) -> Hyperparameter {
    Hyperparameter::float(name, 1e-3, 1e4).log().default(1.0)
}

pub(super) fn compatible(optimizer: &dyn OptimizerClass, class: &dyn ModelClass) -> bool {
    !optimizer.needs().linear_model || class.capabilities().linear
}

/// The optimizers a model part can use, and the others with the reason they are left out.
pub struct UsableOptimizers {
    pub usable: Vec<Arc<dyn OptimizerClass>>,
    /// (optimizer, why), e.g. LQR when no class is linear.
    pub left_out: Vec<(String, String)>,
}

/// Splits `optimizers` into those that pair with at least one of the model part's classes and
/// the others.
pub fn usable_optimizers(
    model: ModelPart<'_>,
    optimizers: &[Arc<dyn OptimizerClass>],
) -> UsableOptimizers {
    let mut usable = Vec::new();
    let mut left_out = Vec::new();
    for o in optimizers {
        let ok = match model {
            ModelPart::Tuned(classes) => classes.iter().any(|c| compatible(o.as_ref(), c.as_ref())),
            ModelPart::Fixed(class) => compatible(o.as_ref(), class),
            ModelPart::Simulator => !o.needs().linear_model,
        };
        if ok {
            usable.push(o.clone());
        } else {
            let why = match model {
                ModelPart::Tuned(_) => {
                    "needs a linear model and none of the classes is linear".to_string()
                }
                ModelPart::Fixed(class) => format!(
                    "needs a linear model and the fixed model ({}) is not linear",
                    class.name()
                ),
                ModelPart::Simulator => {
                    "needs a linear model and the simulator is not linear".to_string()
                }
            };
            left_out.push((o.name().to_string(), why));
        }
    }
    UsableOptimizers { usable, left_out }
}

/// The joint controller space (see the module docs). Optimizers that cannot be paired with any
/// class are left out of the `optimizer` categorical (see [`usable_optimizers`]); none usable is
/// an error. The default optimizer is iLQR when usable, else the first one compatible with the
/// default model class.
pub fn control_space(
    model: ModelPart<'_>,
    system: &System,
    optimizers: &[Arc<dyn OptimizerClass>],
) -> Result<ConfigSpace> {
    control_space_with(model, system, optimizers, &Transformers::default(), &[])
}

/// The state index of a named state, or an error naming `field`.
pub(super) fn state_index(system: &System, field: &str, state: &str) -> Result<usize> {
    system
        .state_names
        .iter()
        .position(|n| n == state)
        .ok_or_else(|| {
            Error::invalid(
                CONTEXT,
                format!("{field} {state}"),
                format!(
                    "not a state of the benchmark; known: {}",
                    system.state_names.join(", ")
                ),
            )
        })
}

/// [`control_space`] with the optional transformers; `goal` is the task's (the default of a
/// tunable goal dimension).
pub fn control_space_with(
    model: ModelPart<'_>,
    system: &System,
    optimizers: &[Arc<dyn OptimizerClass>],
    transformers: &Transformers,
    goal: &[f64],
) -> Result<ConfigSpace> {
    if optimizers.is_empty() {
        return Err(Error::invalid(
            "controller space",
            "optimizers",
            "no optimizer is registered or chosen",
        ));
    }
    let UsableOptimizers { usable, left_out } = usable_optimizers(model, optimizers);
    if usable.is_empty() {
        let why: Vec<String> = left_out
            .iter()
            .map(|(o, why)| format!("{o} {why}"))
            .collect();
        return Err(Error::invalid(
            "controller space",
            "optimizers",
            format!("no optimizer can be used: {}", why.join("; ")),
        ));
    }
    let classes: Vec<&dyn ModelClass> = match model {
        ModelPart::Tuned(classes) => {
            if classes.is_empty() {
                return Err(Error::invalid(
                    "controller space",
                    "classes",
                    "no model class chosen",
                ));
            }
            classes.iter().map(|c| c.as_ref()).collect()
        }
        ModelPart::Fixed(class) => vec![class],
        ModelPart::Simulator => Vec::new(),
    };
    for o in &usable {
        if let Some(c) = classes.iter().find(|c| c.name() == o.name()) {
            return Err(Error::invalid(
                "controller space",
                o.name(),
                format!(
                    "is the name of both an optimizer and a model class ({}): their \
                     hyperparameters would share a prefix",
                    c.name()
                ),
            ));
        }
    }
    // Defaults: the first class, and iLQR (or the first optimizer that pairs with it); when
    // no optimizer pairs with the first class, the first compatible pair.
    let mut default_class = 0;
    let pick = |class: &dyn ModelClass| {
        usable
            .iter()
            .position(|o| {
                o.name().eq_ignore_ascii_case(DEFAULT_OPTIMIZER) && compatible(o.as_ref(), class)
            })
            .or_else(|| usable.iter().position(|o| compatible(o.as_ref(), class)))
    };
    let default_optimizer = match classes.first().map(|c| pick(*c)) {
        // With the simulator every usable optimizer pairs: iLQR, or the first.
        None => usable
            .iter()
            .position(|o| o.name().eq_ignore_ascii_case(DEFAULT_OPTIMIZER))
            .unwrap_or(0),
        Some(Some(o)) => o,
        Some(None) => {
            let (c, o) = classes
                .iter()
                .enumerate()
                .find_map(|(i, c)| pick(*c).map(|o| (i, o)))
                .expect("a usable optimizer pairs with some class");
            default_class = c;
            o
        }
    };

    let mut builder = ConfigSpace::builder();
    builder.name("Controller");
    if let ModelPart::Tuned(classes) = model {
        let names: Vec<&str> = classes.iter().map(|c| c.name()).collect();
        builder
            .add(Hyperparameter::categorical(MODEL, names.clone()).default(names[default_class]));
        for class in classes {
            builder.add_subspace(class.name(), &class.space(), MODEL, class.name());
        }
    }
    let names = cost_names(system);
    for (q, f) in names.q.iter().zip(&names.f) {
        builder.add(weight(q)).add(weight(f));
    }
    for r in &names.r {
        builder.add(weight(r));
    }
    for g in &transformers.tunable_goal {
        let i = state_index(system, "tunable_goal", &g.state)?;
        if !(g.lower.is_finite() && g.upper.is_finite() && g.lower < g.upper) {
            return Err(Error::invalid(
                CONTEXT,
                format!("tunable_goal {}", g.state),
                format!("needs finite lower < upper, got [{}, {}]", g.lower, g.upper),
            ));
        }
        let default = goal.get(i).copied().unwrap_or(0.0).clamp(g.lower, g.upper);
        builder.add(Hyperparameter::float(&names.goal[i], g.lower, g.upper).default(default));
    }
    if transformers.gauss_reg {
        builder.add(Hyperparameter::categorical(GAUSS_REG, vec!["false", "true"]).default("false"));
        builder
            .add(
                Hyperparameter::float(GAUSS_REG_WEIGHT, 1e-3, 1e4)
                    .log()
                    .default(1.0),
            )
            .condition(Condition::equals(GAUSS_REG_WEIGHT, GAUSS_REG, "true"));
    }
    if !transformers.state_bounds.is_empty() {
        for b in &transformers.state_bounds {
            state_index(system, "state_bounds", &b.state)?;
        }
        builder.add(
            Hyperparameter::categorical(STATE_BOUNDS, vec!["delete", "keep"]).default("delete"),
        );
    }
    let optimizer_names: Vec<&str> = usable.iter().map(|o| o.name()).collect();
    builder.add(
        Hyperparameter::categorical(OPTIMIZER, optimizer_names.clone())
            .default(optimizer_names[default_optimizer]),
    );
    for o in &usable {
        builder.add_subspace(o.name(), &o.space(), OPTIMIZER, o.name());
    }
    for o in &usable {
        let needs = o.needs();
        if transformers.gauss_reg && needs.quadratic_cost {
            builder.forbid(Forbidden::and([
                Forbidden::equals(OPTIMIZER, o.name()),
                Forbidden::equals(GAUSS_REG, "true"),
            ]));
        }
        if !transformers.state_bounds.is_empty() && !needs.handles_state_bounds {
            builder.forbid(Forbidden::and([
                Forbidden::equals(OPTIMIZER, o.name()),
                Forbidden::equals(STATE_BOUNDS, "keep"),
            ]));
        }
    }
    if let ModelPart::Tuned(classes) = model {
        for o in &usable {
            for c in classes {
                if !compatible(o.as_ref(), c.as_ref()) {
                    builder.forbid(Forbidden::and([
                        Forbidden::equals(OPTIMIZER, o.name()),
                        Forbidden::equals(MODEL, c.name()),
                    ]));
                }
            }
        }
    }
    builder.build()
}

/// A joint configuration taken apart.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerChoice {
    /// The model class and its own configuration (None with a fixed model).
    pub model: Option<(String, Configuration)>,
    pub q: Vec<f64>,
    pub f: Vec<f64>,
    pub r: Vec<f64>,
    pub optimizer: String,
    /// The optimizer's own (unprefixed) configuration.
    pub optimizer_config: Configuration,
    /// Tuned goal values: (state index, goal).
    pub goal: Vec<(usize, f64)>,
    /// The GaussRegTransformer's weight, when it is on.
    pub gauss_reg: Option<f64>,
    /// The state bounds stay in the optimizer's problem (`state_bounds` = keep).
    pub bounds_in_ocp: bool,
}

impl ControllerChoice {
    /// The task's goal with the tuned dimensions replaced.
    pub fn goal(&self, task_goal: &[f64]) -> Vec<f64> {
        let mut goal = task_goal.to_vec();
        for &(i, v) in &self.goal {
            goal[i] = v;
        }
        goal
    }
}

pub fn split_config(config: &Configuration, system: &System) -> Result<ControllerChoice> {
    let model = if config.contains(MODEL) {
        let (class, own) = autoselect::split(config)?;
        Some((class.to_string(), own))
    } else {
        None
    };
    let names = cost_names(system);
    let get = |name: &String| -> Result<f64> {
        config.get(name).and_then(|v| v.as_f64()).ok_or_else(|| {
            Error::invalid("controller configuration", name, "missing or not a number")
        })
    };
    let q = names.q.iter().map(get).collect::<Result<Vec<_>>>()?;
    let f = names.f.iter().map(get).collect::<Result<Vec<_>>>()?;
    let r = names.r.iter().map(get).collect::<Result<Vec<_>>>()?;
    let optimizer = config
        .get(OPTIMIZER)
        .and_then(|v| v.as_str())
        .ok_or_else(|| {
            Error::invalid(
                "controller configuration",
                OPTIMIZER,
                "missing or not an optimizer name",
            )
        })?
        .to_string();
    let prefix = format!("{optimizer}:");
    let optimizer_config = config
        .iter()
        .filter_map(|(name, value)| {
            name.strip_prefix(&prefix)
                .map(|n| (n.to_string(), value.clone()))
        })
        .collect();
    let goal = names
        .goal
        .iter()
        .enumerate()
        .filter(|(_, name)| config.contains(name))
        .map(|(i, name)| get(name).map(|v| (i, v)))
        .collect::<Result<Vec<_>>>()?;
    let gauss_reg = match config.get(GAUSS_REG).and_then(|v| v.as_str()) {
        Some("true") => Some(get(&GAUSS_REG_WEIGHT.to_string())?),
        _ => None,
    };
    let bounds_in_ocp = config.get(STATE_BOUNDS).and_then(|v| v.as_str()) == Some("keep");
    Ok(ControllerChoice {
        model,
        q,
        f,
        r,
        optimizer,
        optimizer_config,
        goal,
        gauss_reg,
        bounds_in_ocp,
    })
}

/// The goal of the cost: what the task's score asks for (see the module docs).
pub fn task_goal(task: &Task, n: usize) -> Vec<f64> {
    let mut goal = vec![0.0; n];
    match &task.score {
        TaskScore::ThresholdSeconds { dims, goal: g, .. } => {
            for (&i, v) in dims.iter().zip(g) {
                if i < n {
                    goal[i] = *v;
                }
            }
        }
        TaskScore::StepsOutsideBox { lower, upper } => {
            for (i, (lo, hi)) in lower.iter().zip(upper).enumerate().take(n) {
                if lo.is_finite() && hi.is_finite() {
                    goal[i] = 0.5 * (lo + hi);
                }
            }
        }
        TaskScore::RewardSum { .. } => {}
    }
    goal
}

/// numpy's quantile 0.5 (linear): the middle value, or the mean of the middle two.
pub use crate::stats::try_median as median;
