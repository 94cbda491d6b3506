//! The saved-model file: everything needed to rebuild a fitted model and to know where it came
//! from. JSON with exact float round trips.

use crate::data::System;
use crate::fsutil::write_atomic_bytes;
use crate::plugin::{Model, Registry};
use crate::space::Configuration;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const FORMAT: &str = "mpcfolio-model";

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ModelFile {
    pub format: String,
    pub version: u32,
    pub class: String,
    pub class_version: String,
    /// The class's own configuration (unprefixed).
    pub config: Configuration,
    pub system: System,
    pub dataset_hash: String,
    pub seed: u64,
    pub parameters: serde_json::Value,
}

impl ModelFile {
    pub fn write(&self, path: &Path) -> Result<()> {
        write_atomic_bytes(
            path,
            &serde_json::to_vec(self).expect("model files serialise"),
        )
    }

    pub fn read(path: &Path) -> Result<ModelFile> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let file: ModelFile = serde_json::from_str(&text)
            .map_err(|e| Error::invalid(path.display().to_string(), "model file", e.to_string()))?;
        if file.format != FORMAT {
            return Err(Error::invalid(
                path.display().to_string(),
                "format",
                format!("`{}` is not {FORMAT}", file.format),
            ));
        }
        Ok(file)
    }

    /// Rebuilds the model; errors when its class is not registered or it was fitted to
    /// another system than `expect` (when given).
    pub fn load(
        &self,
        registry: &Registry,
        path: &Path,
        expect: Option<&System>,
    ) -> Result<Box<dyn Model>> {
        if let Some(system) = expect {
            if system != &self.system {
                return Err(Error::invalid(
                    path.display().to_string(),
                    "system",
                    format!(
                        "the model was fitted to states {:?}, controls {:?}, dt {}; the data have states {:?}, controls {:?}, dt {}",
                        self.system.state_names,
                        self.system.control_names,
                        self.system.dt,
                        system.state_names,
                        system.control_names,
                        system.dt
                    ),
                ));
            }
        }
        let class = registry
            .model_class(&self.class)
            .map_err(|e| e.in_file(path))?;
        // Parameters are the class's own layout; another version may read them differently.
        if class.version() != self.class_version {
            return Err(Error::invalid(
                path.display().to_string(),
                "class_version",
                format!(
                    "the model was saved by {} version {}, and this build has version {}: \
                     fit it again (e.g. `mpcfolio tune model` with the same configuration)",
                    self.class,
                    self.class_version,
                    class.version()
                ),
            ));
        }
        let config = class
            .space()
            .check(&self.config)
            .map_err(|e| e.in_file(path))?;
        class
            .load(&self.system, &config, &self.parameters)
            .map_err(|e| e.in_file(path))
    }
}

/// The model file of a model file or a run directory (its `model.json`).
pub fn model_path(path: &Path) -> PathBuf {
    if path.is_dir() {
        path.join("model.json")
    } else {
        path.to_path_buf()
    }
}
