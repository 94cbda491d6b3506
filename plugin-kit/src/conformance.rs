//! The plugin-author kit's conformance checks; the model-class checks live in the core
//! (`mpcfolio_core::plugin::conformance`) so built-ins run the same ones.

pub use mpcfolio_core::plugin::conformance::*;
