//! mpcfolio's built-in optimizers: LQR, iLQR, MPPI, CEM, Zero and direct transcription.
//!
//! Each is an `OptimizerClass` with the reference's configuration space (reference.md §3;
//! CEM has its own) that builds a `Controller` for an OCP on a model. Controllers plan over
//! the model state z (whose first n entries are the observation the cost sees), clamp every
//! control into the OCP's bounds, and allocate their buffers once, at build (a control step
//! allocates nothing of its own; `tests/alloc.rs` counts), except direct transcription, whose
//! QPs are built per step. Only direct transcription enforces state bounds
//! (`OptimizerNeeds::handles_state_bounds` is false for the others).
//!
//! - [`lqr`]: finite- or infinite-horizon LQR on a linear model and a quadratic cost.
//! - [`ilqr`]: box-constrained iLQR with Levenberg–Marquardt regularisation.
//! - [`mppi`]: model predictive path integral control (sampling, any cost).
//! - [`cem`]: the cross-entropy method (sampling, any cost).
//! - [`zero`]: u = 0.
//! - [`dt`]: direct transcription by trust-region SQP with Clarabel QPs (control and state
//!   bounds).

mod boxqp;
pub mod cem;
mod common;
pub mod dt;
pub mod ilqr;
pub mod lqr;
pub mod mppi;
mod sampling;
pub mod zero;

use mpcfolio_core::plugin::{OptimizerClass, Registry, Source};
use mpcfolio_core::Result;
use std::sync::Arc;

/// Every built-in optimizer.
pub fn optimizers() -> Vec<Arc<dyn OptimizerClass>> {
    vec![
        Arc::new(lqr::Lqr),
        Arc::new(ilqr::Ilqr),
        Arc::new(mppi::Mppi),
        Arc::new(cem::Cem),
        Arc::new(zero::Zero),
        Arc::new(dt::DirectTranscription),
    ]
}

pub fn register(registry: &mut Registry) -> Result<()> {
    for optimizer in optimizers() {
        registry.register_optimizer(optimizer, Source::BuiltIn(env!("CARGO_PKG_NAME")))?;
    }
    Ok(())
}
