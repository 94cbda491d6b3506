//! The plugin traits and the registry. The core never names a concrete plugin: built-ins
//! register through the same `Registry` calls that dynamically loaded plugins will use.

pub mod conformance;
mod model;
mod optimizer;

pub use model::{
    finite_difference_jacobians, finite_difference_rows, finite_difference_workspace_len,
    padded_row, scratch, LinearForm, Model, ModelCapabilities, ModelClass, Transitions, Workspace,
};
pub use optimizer::{ControlStep, Controller, OptimizerClass, OptimizerNeeds, SolveStatus};

use crate::control::Task;
use crate::data::System;
use crate::rng::Rng;
use crate::space::{ConfigSpace, Configuration};
use crate::{Error, Result};
use std::path::Path;
use std::sync::Arc;

/// What one simulator step reports. An unstable step is data, not an error.
#[derive(Clone, Debug, PartialEq)]
pub enum StepStatus {
    Ok,
    Unstable(String),
}

/// A simulator of a system's true dynamics, shareable between threads; each thread steps
/// through its own `SimSession`, which owns the per-thread scratch state.
pub trait Simulator: Send + Sync {
    fn name(&self) -> &str;
    fn system(&self) -> &System;
    /// Box bounds of each control, in `system().control_names` order.
    fn control_bounds(&self) -> &[(f64, f64)];
    fn session(&self) -> Result<Box<dyn SimSession + '_>>;
}

/// A kind of simulator that opens model files (e.g. MuJoCo and MJCF files), so a robot can be a
/// file and a task rather than code.
pub trait SimulatorClass: Send + Sync {
    fn name(&self) -> &str;
    fn version(&self) -> &str;
    fn description(&self) -> &str;
    /// Options of `open` (e.g. substeps per time step).
    fn space(&self) -> ConfigSpace;
    /// A simulator of the model in `path` under a valid configuration of `space()`.
    fn open(&self, path: &Path, config: &Configuration) -> Result<Arc<dyn Simulator>>;
}

pub trait SimSession {
    /// x_{t+1} = f(x_t, u_t) over one time step `dt`, written into `x_next`.
    fn step(&mut self, x: &[f64], u: &[f64], x_next: &mut [f64]) -> StepStatus;
}

/// The per-step reward r(x_t, u_t, x_{t+1}) of a task scored as offset − Σ r; it may hold
/// per-thread scratch (e.g. simulator data for forward kinematics).
pub trait StepReward {
    fn reward(&mut self, x: &[f64], u: &[f64], x_next: &[f64]) -> f64;
}

/// A robot with its task and its data-generation distribution.
pub trait Benchmark: Send + Sync {
    fn name(&self) -> &str;
    /// Empty when the benchmark is versioned with the crate that registers it.
    fn version(&self) -> &str {
        ""
    }
    fn description(&self) -> &str;
    /// The true dynamics. May fail when it needs files that are missing (e.g. robot models).
    fn simulator(&self) -> Result<&dyn Simulator>;
    fn task(&self) -> Task;
    /// Initial state of a trajectory in a generated dataset.
    fn sample_data_initial_state(&self, rng: &mut Rng, x0: &mut [f64]);
    /// The reward of a `TaskScore::RewardSum` task; None for tasks scored on states alone.
    fn step_reward(&self) -> Result<Option<Box<dyn StepReward + '_>>> {
        Ok(None)
    }
    /// The family this benchmark belongs to and its change, e.g. ("Hopper", "BigThigh").
    fn variant_of(&self) -> Option<(&str, &str)> {
        None
    }
    /// The same benchmark with `substeps` simulator steps per time step (dt changes with it).
    fn with_substeps(&self, substeps: usize) -> Result<Arc<dyn Benchmark>> {
        Err(Error::invalid(
            self.name(),
            "substeps",
            format!("this benchmark has a fixed integration, cannot use {substeps} substeps"),
        ))
    }
}

/// Where a registered plugin came from, for listings and clash messages.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    BuiltIn(&'static str),
    Library(std::path::PathBuf),
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Source::BuiltIn(krate) => write!(f, "built-in ({krate})"),
            Source::Library(p) => write!(f, "{}", p.display()),
        }
    }
}

#[derive(Default)]
pub struct Registry {
    benchmarks: Vec<(Arc<dyn Benchmark>, Source)>,
    model_classes: Vec<(Arc<dyn ModelClass>, Source)>,
    optimizers: Vec<(Arc<dyn OptimizerClass>, Source)>,
    simulators: Vec<(Arc<dyn SimulatorClass>, Source)>,
    designers: Vec<(Arc<dyn crate::codesign::Designer>, Source)>,
}

impl Registry {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn register_benchmark(
        &mut self,
        benchmark: Arc<dyn Benchmark>,
        source: Source,
    ) -> Result<()> {
        if let Some((_, other)) = self
            .benchmarks
            .iter()
            .find(|(b, _)| b.name() == benchmark.name())
        {
            return Err(Error::invalid(
                "plugin registry",
                format!("benchmark `{}`", benchmark.name()),
                format!("registered by both {other} and {source}"),
            ));
        }
        self.benchmarks.push((benchmark, source));
        Ok(())
    }

    /// A robot whose morphology co-design can change.
    pub fn register_designer(
        &mut self,
        designer: Arc<dyn crate::codesign::Designer>,
        source: Source,
    ) -> Result<()> {
        if let Some((_, other)) = self
            .designers
            .iter()
            .find(|(d, _)| d.robot() == designer.robot())
        {
            return Err(Error::invalid(
                "plugin registry",
                format!("designer `{}`", designer.robot()),
                format!("registered by both {other} and {source}"),
            ));
        }
        self.designers.push((designer, source));
        Ok(())
    }

    pub fn designer(&self, robot: &str) -> Result<Arc<dyn crate::codesign::Designer>> {
        self.designers
            .iter()
            .find(|(d, _)| d.robot().eq_ignore_ascii_case(robot))
            .map(|(d, _)| d.clone())
            .ok_or_else(|| {
                let known: Vec<&str> = self.designers.iter().map(|(d, _)| d.robot()).collect();
                unknown("co-design robot", robot, &known, "mpcfolio codesign --help")
            })
    }

    /// `design:<robot>:<path>`: the benchmark of a design's robot file, as co-design wrote it
    /// (so that workers, Slurm tasks and `control eval` resolve a design by name).
    fn design_benchmark(&self, name: &str, rest: &str) -> Result<Arc<dyn Benchmark>> {
        let Some((robot, path)) = rest.split_once(':') else {
            return Err(Error::invalid(
                "benchmark",
                name,
                "a design benchmark is named design:<robot>:<robot file>",
            ));
        };
        self.designer(robot)?
            .benchmark(name, std::path::Path::new(path))
    }

    pub fn register_model_class(
        &mut self,
        class: Arc<dyn ModelClass>,
        source: Source,
    ) -> Result<()> {
        if let Some((_, other)) = self
            .model_classes
            .iter()
            .find(|(c, _)| c.name() == class.name())
        {
            return Err(Error::invalid(
                "plugin registry",
                format!("model class `{}`", class.name()),
                format!("registered by both {other} and {source}"),
            ));
        }
        self.model_classes.push((class, source));
        Ok(())
    }

    pub fn model_classes(&self) -> impl Iterator<Item = (&Arc<dyn ModelClass>, &Source)> {
        self.model_classes.iter().map(|(c, s)| (c, s))
    }

    /// A model class by name, case-insensitively (`mlp` finds `MLP`).
    pub fn model_class(&self, name: &str) -> Result<Arc<dyn ModelClass>> {
        self.model_classes
            .iter()
            .find(|(c, _)| c.name().eq_ignore_ascii_case(name))
            .map(|(c, _)| c.clone())
            .ok_or_else(|| {
                let known: Vec<&str> = self.model_classes.iter().map(|(c, _)| c.name()).collect();
                unknown("model class", name, &known, "mpcfolio plugins list")
            })
    }

    pub fn register_optimizer(
        &mut self,
        optimizer: Arc<dyn OptimizerClass>,
        source: Source,
    ) -> Result<()> {
        if let Some((_, other)) = self
            .optimizers
            .iter()
            .find(|(o, _)| o.name() == optimizer.name())
        {
            return Err(Error::invalid(
                "plugin registry",
                format!("optimizer `{}`", optimizer.name()),
                format!("registered by both {other} and {source}"),
            ));
        }
        self.optimizers.push((optimizer, source));
        Ok(())
    }

    pub fn optimizers(&self) -> impl Iterator<Item = (&Arc<dyn OptimizerClass>, &Source)> {
        self.optimizers.iter().map(|(o, s)| (o, s))
    }

    /// An optimizer by name, case-insensitively (`ilqr` finds `iLQR`).
    pub fn optimizer(&self, name: &str) -> Result<Arc<dyn OptimizerClass>> {
        self.optimizers
            .iter()
            .find(|(o, _)| o.name().eq_ignore_ascii_case(name))
            .map(|(o, _)| o.clone())
            .ok_or_else(|| {
                let known: Vec<&str> = self.optimizers.iter().map(|(o, _)| o.name()).collect();
                unknown("optimizer", name, &known, "mpcfolio plugins list")
            })
    }

    pub fn benchmarks(&self) -> impl Iterator<Item = (&Arc<dyn Benchmark>, &Source)> {
        self.benchmarks.iter().map(|(b, s)| (b, s))
    }

    pub fn benchmark(&self, name: &str) -> Result<Arc<dyn Benchmark>> {
        if let Some(rest) = name.strip_prefix(crate::codesign::DESIGN_PREFIX) {
            return self.design_benchmark(name, rest);
        }
        self.benchmarks
            .iter()
            .find(|(b, _)| b.name() == name)
            .map(|(b, _)| b.clone())
            .ok_or_else(|| {
                let known: Vec<&str> = self.benchmarks.iter().map(|(b, _)| b.name()).collect();
                unknown("benchmark", name, &known, "mpcfolio benchmarks list")
            })
    }

    pub fn register_simulator(
        &mut self,
        simulator: Arc<dyn SimulatorClass>,
        source: Source,
    ) -> Result<()> {
        if let Some((_, other)) = self
            .simulators
            .iter()
            .find(|(s, _)| s.name() == simulator.name())
        {
            return Err(Error::invalid(
                "plugin registry",
                format!("simulator `{}`", simulator.name()),
                format!("registered by both {other} and {source}"),
            ));
        }
        self.simulators.push((simulator, source));
        Ok(())
    }

    pub fn simulators(&self) -> impl Iterator<Item = (&Arc<dyn SimulatorClass>, &Source)> {
        self.simulators.iter().map(|(s, src)| (s, src))
    }

    /// A simulator class by name, case-insensitively (`MuJoCo` finds `mujoco`).
    pub fn simulator(&self, name: &str) -> Result<Arc<dyn SimulatorClass>> {
        self.simulators
            .iter()
            .find(|(s, _)| s.name().eq_ignore_ascii_case(name))
            .map(|(s, _)| s.clone())
            .ok_or_else(|| {
                let known: Vec<&str> = self.simulators.iter().map(|(s, _)| s.name()).collect();
                unknown("simulator", name, &known, "mpcfolio plugins list")
            })
    }
}

/// The error for an unknown plugin name: the context is the kind (`benchmark`, …, which the
/// host may rename to the flag the name came from), the field the name. A short list is shown
/// whole; a long one (the 101 benchmarks) by its closest names and the command that lists all.
fn unknown(kind: &str, name: &str, known: &[&str], list: &str) -> Error {
    const WHOLE: usize = 12;
    let message = if known.len() <= WHOLE {
        format!("unknown {kind}; known: {}", known.join(", "))
    } else {
        let lower = name.to_lowercase();
        let mut ranked: Vec<(f64, &str)> = known
            .iter()
            .map(|k| (strsim::jaro_winkler(&lower, &k.to_lowercase()), *k))
            .collect();
        ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
        let closest: Vec<&str> = ranked.iter().take(5).map(|(_, k)| *k).collect();
        format!(
            "unknown {kind}; closest: {} (`{list}` shows all {})",
            closest.join(", "),
            known.len()
        )
    };
    Error::invalid(kind, name, message)
}
