//! MuJoCo 2.2 as an mpcfolio simulator, through our own small FFI (`sys`, generated once by
//! bindgen and committed) and a C shim that owns MuJoCo's error and warning handlers.

mod model;
mod simulator;
pub mod sys;

pub use model::HEADER_VERSION;
pub use model::{init, last_warning, library_version, Data, Instability, Model, ObjectKind};
pub use simulator::{MujocoSession, MujocoSimulator};
