//! Not built yet: this module registers no model class.

use mpcfolio_core::plugin::ModelClass;
use std::sync::Arc;

pub fn classes() -> Vec<Arc<dyn ModelClass>> {
    Vec::new()
}
