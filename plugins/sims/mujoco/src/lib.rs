//! MuJoCo 2.2 as an mpcfolio simulator, through our own small FFI (`sys`, generated once by
//! bindgen and committed) and a C shim that owns MuJoCo's error and warning handlers.
#![deny(clippy::undocumented_unsafe_blocks)]

mod class;
mod model;
mod simulator;
pub mod sys;

pub use class::MujocoClass;
pub use model::HEADER_VERSION;
pub use model::{init, last_warning, library_version, Data, Instability, MjModel, ObjectKind};
pub use simulator::{MujocoSession, MujocoSimulator};

use mpcfolio_core::plugin::{Registry, Source};
use std::sync::Arc;

/// Registers the MuJoCo simulator class.
pub fn register(registry: &mut Registry) -> mpcfolio_core::Result<()> {
    registry.register_simulator(
        Arc::new(MujocoClass),
        Source::BuiltIn(env!("CARGO_PKG_NAME")),
    )
}
