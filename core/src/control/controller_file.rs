//! The controller file: a model, a cost and an optimizer configuration for one benchmark —
//! what `control eval` runs and what the control tuner writes for its incumbent.

use crate::control::closed_loop::{self, Episode, Rollout, SimulatorPlant, TrueDynamics};
use crate::control::cost::{Cost, GaussRegCost, QuadraticCost};
use crate::control::rounded::Rounded;
use crate::control::Ocp;
use crate::data::System;
use crate::fsutil::write_atomic_bytes;
use crate::plugin::{Benchmark, Controller, Model, Registry};
use crate::tune::model_file::ModelFile;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub const FORMAT: &str = "mpcfolio-controller";

/// The controller file at `path`: a `tune control` run directory's controller.json, or the
/// file itself.
pub fn controller_path(path: &Path) -> PathBuf {
    if path.is_dir() {
        path.join("controller.json")
    } else {
        path.to_path_buf()
    }
}

/// Where the controller's model comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum ModelSource {
    /// The benchmark's own simulator (a baseline, and a test of the optimizers).
    TrueDynamics,
    /// A saved model (`model.json` or a tuning run directory); relative paths are relative to
    /// the controller file.
    File { path: PathBuf },
}

/// Per-dimension weights: one number per state or control, in order, or an object by name
/// (names left out get `default`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Weights {
    List(Vec<f64>),
    ByName(serde_json::Map<String, serde_json::Value>),
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuadraticSpec {
    pub q: Weights,
    pub r: Weights,
    pub f: Weights,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<Weights>,
    /// The GaussRegTransformer's term, added to the stage cost.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gauss_reg: Option<GaussRegSpec>,
}

/// w·(x−μ)ᵀΣ⁻¹(x−μ), as fitted on the controller's SysID data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaussRegSpec {
    /// w·Σ⁻¹: n rows of n numbers.
    pub precision: Vec<Vec<f64>>,
    /// μ, one number per state.
    pub mean: Vec<f64>,
}

/// A box bound on one state: an episode that leaves it ends infeasible.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateBound {
    pub state: String,
    pub lower: f64,
    pub upper: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerSpec {
    pub name: String,
    /// Hyperparameters by name; the ones left out take the optimizer's defaults.
    #[serde(default)]
    pub config: serde_json::Map<String, serde_json::Value>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerFile {
    pub format: String,
    pub benchmark: String,
    pub model: ModelSource,
    pub cost: QuadraticSpec,
    pub optimizer: OptimizerSpec,
    #[serde(default)]
    pub seed: u64,
    /// The task's state bounds (states not named are unbounded).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub state_bounds: Vec<StateBound>,
    /// The bounds stay in the optimizer's problem (KeepBounds: only optimizers that enforce
    /// state bounds); otherwise they are dropped from it (DeleteBounds) and only end episodes.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub bounds_in_ocp: bool,
    /// Round the controls to integers (the Rounded wrapper).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub round: bool,
}

/// Per-state (lower, upper) bounds from named bounds; None when there are none.
pub fn resolve_state_bounds(
    context: &str,
    bounds: &[StateBound],
    names: &[String],
) -> Result<Option<Vec<(f64, f64)>>> {
    if bounds.is_empty() {
        return Ok(None);
    }
    let mut out = vec![(f64::NEG_INFINITY, f64::INFINITY); names.len()];
    for b in bounds {
        let i = names.iter().position(|n| *n == b.state).ok_or_else(|| {
            Error::invalid(
                context,
                format!("state_bounds.{}", b.state),
                format!("not a state of the benchmark; known: {}", names.join(", ")),
            )
        })?;
        if b.lower.is_nan() || b.upper.is_nan() || b.lower > b.upper {
            return Err(Error::invalid(
                context,
                format!("state_bounds.{}", b.state),
                format!("need lower ≤ upper, got [{}, {}]", b.lower, b.upper),
            ));
        }
        out[i] = (b.lower, b.upper);
    }
    Ok(Some(out))
}

fn resolve(
    context: &str,
    field: &str,
    w: &Weights,
    names: &[String],
    default: f64,
) -> Result<Vec<f64>> {
    match w {
        Weights::List(v) => {
            if v.len() != names.len() {
                return Err(Error::invalid(
                    context,
                    field,
                    format!(
                        "{} values for {} dimensions ({}): the controller does not match the \
                         benchmark",
                        v.len(),
                        names.len(),
                        names.join(", ")
                    ),
                ));
            }
            Ok(v.clone())
        }
        Weights::ByName(map) => {
            let mut out = vec![default; names.len()];
            for (k, v) in map {
                let i = names.iter().position(|n| n == k).ok_or_else(|| {
                    Error::invalid(
                        context,
                        format!("{field}.{k}"),
                        format!(
                            "not a dimension of the benchmark; known: {}",
                            names.join(", ")
                        ),
                    )
                })?;
                out[i] = v.as_f64().ok_or_else(|| {
                    Error::invalid(
                        context,
                        format!("{field}.{k}"),
                        format!("{v} is not a number"),
                    )
                })?;
            }
            Ok(out)
        }
    }
}

/// A controller ready to run, with what it was built from.
pub struct BuiltController {
    pub model: Arc<dyn Model>,
    pub ocp: Ocp,
    pub controller: Box<dyn Controller>,
    /// The task's state bounds, for the episode's feasibility.
    pub state_bounds: Option<Vec<(f64, f64)>>,
}

impl BuiltController {
    /// One episode of `task` on the benchmark's true dynamics (its simulator, scored with its
    /// step reward where it has one).
    pub fn run_on(
        &mut self,
        benchmark: &dyn Benchmark,
        task: &crate::control::Task,
    ) -> Result<Rollout> {
        let sim = benchmark.simulator()?;
        let mut plant = SimulatorPlant::new(sim.system().clone(), sim.session()?);
        let mut reward = benchmark.step_reward()?;
        let episode = Episode {
            task,
            model: self.model.as_ref(),
            state_bounds: self.state_bounds.as_deref(),
            reward: reward.as_deref_mut(),
            deadline: None,
        };
        closed_loop::run(&mut plant, self.controller.as_mut(), episode)
    }
}

impl ControllerFile {
    /// The cost weights given by name that leave dimensions out (those weigh 0), as
    /// `cost.q: omega, dx`, so a caller can say so: a left-out name is often a typo'd one.
    pub fn unweighted(&self, system: &System) -> Vec<String> {
        let spec = &self.cost;
        [
            ("cost.q", &spec.q, &system.state_names),
            ("cost.f", &spec.f, &system.state_names),
            ("cost.r", &spec.r, &system.control_names),
        ]
        .into_iter()
        .filter_map(|(field, weights, names)| match weights {
            Weights::ByName(map) => {
                let missing: Vec<&str> = names
                    .iter()
                    .filter(|n| !map.contains_key(n.as_str()))
                    .map(String::as_str)
                    .collect();
                (!missing.is_empty()).then(|| format!("{field}: {}", missing.join(", ")))
            }
            Weights::List(_) => None,
        })
        .collect()
    }

    pub fn read(path: &Path) -> Result<ControllerFile> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let file: ControllerFile = serde_json::from_str(&text).map_err(|e| {
            Error::invalid(path.display().to_string(), "controller file", e.to_string())
        })?;
        if file.format != FORMAT {
            return Err(Error::invalid(
                path.display().to_string(),
                "format",
                format!("`{}` is not {FORMAT}", file.format),
            ));
        }
        Ok(file)
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).expect("controller files serialise");
        write_atomic_bytes(path, text.as_bytes())
    }

    /// Builds the controller for `benchmark` (which must match the file's dimensions).
    pub fn build(
        &self,
        registry: &Registry,
        benchmark: Arc<dyn Benchmark>,
        file_path: &Path,
    ) -> Result<BuiltController> {
        let context = file_path.display().to_string();
        let system = benchmark.simulator()?.system().clone();
        let model: Arc<dyn Model> = match &self.model {
            ModelSource::TrueDynamics => Arc::new(TrueDynamics::new(benchmark.clone())?),
            ModelSource::File { path } => {
                let path = if path.is_relative() {
                    file_path.parent().unwrap_or(Path::new(".")).join(path)
                } else {
                    path.clone()
                };
                let path = crate::tune::model_file::model_path(&path);
                let file = ModelFile::read(&path)?;
                Arc::from(file.load(registry, &path, Some(&system))?)
            }
        };
        let q = resolve(&context, "cost.q", &self.cost.q, &system.state_names, 0.0)?;
        let f = resolve(&context, "cost.f", &self.cost.f, &system.state_names, 0.0)?;
        let r = resolve(&context, "cost.r", &self.cost.r, &system.control_names, 0.0)?;
        let goal = match &self.cost.goal {
            Some(g) => resolve(&context, "cost.goal", g, &system.state_names, 0.0)?,
            None => vec![0.0; system.n()],
        };
        let quadratic =
            QuadraticCost::diagonal(&q, &r, &f, &goal).map_err(|e| e.in_file(file_path))?;
        let cost: Arc<dyn Cost> = match &self.cost.gauss_reg {
            None => Arc::new(quadratic),
            Some(g) => {
                let n = system.n();
                if g.precision.len() != n || g.precision.iter().any(|row| row.len() != n) {
                    return Err(Error::invalid(
                        &context,
                        "cost.gauss_reg.precision",
                        format!("must be {n} rows of {n} numbers (one per state)"),
                    ));
                }
                let precision = g.precision.iter().flatten().copied().collect();
                Arc::new(
                    GaussRegCost::new(quadratic, precision, g.mean.clone())
                        .map_err(|e| e.in_file(file_path))?,
                )
            }
        };
        let state_bounds = resolve_state_bounds(&context, &self.state_bounds, &system.state_names)?;
        if self.bounds_in_ocp && state_bounds.is_none() {
            return Err(Error::invalid(
                &context,
                "bounds_in_ocp",
                "is true but the file has no state_bounds",
            ));
        }
        let sim = benchmark.simulator()?;
        let ocp = Ocp::new(
            cost,
            sim.control_bounds().to_vec(),
            state_bounds.clone().filter(|_| self.bounds_in_ocp),
            system.dt,
        )?;
        let optimizer = registry
            .optimizer(&self.optimizer.name)
            .map_err(|e| e.in_file(file_path))?;
        let space = optimizer.space();
        let mut config = crate::space::Configuration::new();
        for (k, v) in &self.optimizer.config {
            let value = crate::space::Value::from_json(v).ok_or_else(|| {
                Error::invalid(
                    &context,
                    format!("optimizer.config.{k}"),
                    format!("{v} is not a string, number or bool"),
                )
            })?;
            if space.get(k).is_none() {
                let known: Vec<&str> = space.names().collect();
                return Err(Error::invalid(
                    &context,
                    format!("optimizer.config.{k}"),
                    format!(
                        "not a hyperparameter of {}; known: {}",
                        optimizer.name(),
                        known.join(", ")
                    ),
                ));
            }
            config.insert(k.as_str(), value);
        }
        // The given values, then defaults for whatever they leave active and unset (columns
        // are in condition order, so one pass settles every parent before its children).
        for hp in space.hyperparameters() {
            if config.get(hp.name()).is_none() && space.is_active(&config, hp.name()) {
                config.insert(hp.name(), hp.default_value());
            }
        }
        let config = space.check(&config).map_err(|e| e.in_file(file_path))?;
        let needs = optimizer.needs();
        if needs.linear_model && model.linear_form().is_none() {
            return Err(Error::invalid(
                &context,
                "optimizer",
                format!(
                    "{} needs a linear model; this model is nonlinear",
                    optimizer.name()
                ),
            ));
        }
        if self.bounds_in_ocp && !needs.handles_state_bounds {
            return Err(Error::invalid(
                &context,
                "bounds_in_ocp",
                format!(
                    "{} does not enforce state bounds: drop them from its problem \
                     (bounds_in_ocp: false)",
                    optimizer.name()
                ),
            ));
        }
        let mut controller = optimizer.build(&config, model.clone(), ocp.clone(), self.seed)?;
        if self.round {
            controller = Box::new(Rounded::new(controller, &ocp.control_bounds));
        }
        Ok(BuiltController {
            model,
            ocp,
            controller,
            state_bounds,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_left_out_of_named_weights_are_listed() {
        let file: ControllerFile = serde_json::from_value(serde_json::json!({
            "format": FORMAT,
            "benchmark": "cartpole-swingup",
            "model": {"kind": "true-dynamics"},
            "cost": {
                "q": {"theta": 1.0, "x": 1.0},
                "f": [1.0, 1.0, 1.0, 1.0],
                "r": {"u": 0.1}
            },
            "optimizer": {"name": "iLQR"}
        }))
        .unwrap();
        let system = System::new(&["theta", "omega", "x", "dx"], &["u"], 0.05).unwrap();
        assert_eq!(file.unweighted(&system), vec!["cost.q: omega, dx"]);
    }
}
