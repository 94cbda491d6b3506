//! mpcfolio's built-in model classes: ARX, SINDy, Koopman, MLP, ARMLP and Gaussian processes,
//! each with the reference's configuration space and defaults.

pub mod arx;
pub mod common;
pub mod gp;
pub mod koopman;
pub mod linalg;
pub mod mlp;
pub mod nn;
pub mod sindy;

use mpcfolio_core::plugin::{ModelClass, Registry, Source};
use mpcfolio_core::Result;
use std::sync::Arc;

/// Every built-in model class, in the AutoSelect space's order.
pub fn classes() -> Vec<Arc<dyn ModelClass>> {
    let mut all = Vec::new();
    all.extend(mlp::classes());
    all.extend(arx::classes());
    all.extend(koopman::classes());
    all.extend(sindy::classes());
    all.extend(gp::classes());
    all
}

pub fn register(registry: &mut Registry) -> Result<()> {
    for class in classes() {
        registry.register_model_class(class, Source::BuiltIn(env!("CARGO_PKG_NAME")))?;
    }
    Ok(())
}
