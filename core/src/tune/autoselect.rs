//! The AutoSelect space: a categorical `model` over model classes, each class's own space
//! nested under it with the prefix `"<Class>:"` (reference §2). Portfolio members live here.

use crate::plugin::ModelClass;
use crate::space::{ConfigSpace, Configuration, Hyperparameter};
use crate::{Error, Result};
use std::sync::Arc;

pub const MODEL: &str = "model";

pub fn autoselect_space(classes: &[Arc<dyn ModelClass>]) -> Result<ConfigSpace> {
    if classes.is_empty() {
        return Err(Error::invalid(
            "AutoSelect space",
            "classes",
            "no model class chosen",
        ));
    }
    let names: Vec<&str> = classes.iter().map(|c| c.name()).collect();
    let mut builder = ConfigSpace::builder();
    builder
        .name("AutoSelect")
        .add(Hyperparameter::categorical(MODEL, names));
    for class in classes {
        builder.add_subspace(class.name(), &class.space(), MODEL, class.name());
    }
    builder.build()
}

/// The chosen class and its own (unprefixed) configuration.
pub fn split(config: &Configuration) -> Result<(&str, Configuration)> {
    let class = config.get(MODEL).and_then(|v| v.as_str()).ok_or_else(|| {
        Error::invalid(
            "AutoSelect configuration",
            MODEL,
            "missing or not a class name",
        )
    })?;
    let prefix = format!("{class}:");
    let own = config
        .iter()
        .filter_map(|(name, value)| {
            name.strip_prefix(&prefix)
                .map(|n| (n.to_string(), value.clone()))
        })
        .collect();
    Ok((class, own))
}

/// The AutoSelect form of a class's own configuration.
pub fn join(class: &str, own: &Configuration) -> Configuration {
    let mut out = Configuration::new().with(MODEL, class);
    for (name, value) in own.iter() {
        out.insert(format!("{class}:{name}"), value.clone());
    }
    out
}
