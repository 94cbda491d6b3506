//! Optimizer plugins: from a configuration, a model and an OCP to a controller that is asked for
//! one control per step.

use crate::control::Ocp;
use crate::plugin::Model;
use crate::space::{ConfigSpace, Configuration, ValidConfig};
use crate::Result;
use std::sync::Arc;

/// What an optimizer requires of the model and the cost; the tuner forbids the other pairs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct OptimizerNeeds {
    /// A model with a `linear_form` (LQR).
    pub linear_model: bool,
    /// A quadratic cost (LQR).
    pub quadratic_cost: bool,
    /// Cost derivatives (iLQR, direct transcription).
    pub differentiable_cost: bool,
    /// Enforces state bounds itself (only direct transcription).
    pub handles_state_bounds: bool,
}

pub trait OptimizerClass: Send + Sync {
    fn name(&self) -> &str;
    fn version(&self) -> &str;
    fn description(&self) -> &str;
    fn space(&self) -> ConfigSpace;
    fn needs(&self) -> OptimizerNeeds;
    /// A controller for `ocp` on `model` under a configuration `space()` checked; `seed`
    /// drives any sampling.
    fn build(
        &self,
        config: &ValidConfig,
        model: Arc<dyn Model>,
        ocp: Ocp,
        seed: u64,
    ) -> Result<Box<dyn Controller>>;

    /// `build` for a configuration not yet checked: checks it against `space()` first.
    fn build_checked(
        &self,
        config: &Configuration,
        model: Arc<dyn Model>,
        ocp: Ocp,
        seed: u64,
    ) -> Result<Box<dyn Controller>> {
        self.build(&self.space().check(config)?, model, ocp, seed)
    }
}

/// How a control was obtained.
#[derive(Clone, Debug, PartialEq)]
pub enum SolveStatus {
    Solved,
    /// The solve failed; the controller used its previous plan instead (the reason).
    Fallback(String),
    /// No usable control (e.g. NaN with nothing to fall back on): the episode ends as failed.
    Failed(String),
}

#[derive(Clone, Debug, PartialEq)]
pub struct ControlStep {
    pub status: SolveStatus,
    /// Solver iterations spent on this step (0 when the plan was reused).
    pub iterations: usize,
}

pub trait Controller: Send {
    /// Forgets warm starts: the next call starts a new episode.
    fn reset(&mut self);
    /// The control u (m entries, within the OCP's bounds) at model state z.
    fn control(&mut self, z: &[f64], u: &mut [f64]) -> ControlStep;
}
