//! mpcfolio's benchmarks: robots with their tasks and data distributions, and the data
//! generator.

pub mod analytic;
pub mod design;
pub mod generate;
pub mod gym_assets;
pub mod inputs;
pub mod mujoco;
pub mod paper;
pub mod urdf_robots;

use mpcfolio_core::plugin::{Registry, Source};
use mpcfolio_core::Result;
use std::sync::Arc;

/// Registers every built-in benchmark.
pub fn register(registry: &mut Registry) -> Result<()> {
    for b in analytic::all() {
        registry.register_benchmark(Arc::new(b), Source::BuiltIn(env!("CARGO_PKG_NAME")))?;
    }
    for b in mujoco::all() {
        registry.register_benchmark(Arc::new(b), Source::BuiltIn(env!("CARGO_PKG_NAME")))?;
    }
    for b in urdf_robots::all()? {
        registry.register_benchmark(Arc::new(b), Source::BuiltIn(env!("CARGO_PKG_NAME")))?;
    }
    for d in design::designers() {
        registry.register_designer(Arc::new(d), Source::BuiltIn(env!("CARGO_PKG_NAME")))?;
    }
    Ok(())
}
