//! FFI objects as native plugins: what the host registers for a loaded library (and what an
//! optimizer plugin sees of the host's models and costs). Everything coming back is checked:
//! wrong lengths, non-finite metadata and errors become `Err` naming the library file; calls
//! without an error channel (predictions, rewards) report once on stderr and give NaN, which
//! the tuner records as a failed trial.

use crate::convert::*;
use crate::export::{export_model, export_ocp};
use crate::ffi::*;
use abi_stable::std_types::{RResult, RSlice, RSliceMut, RStr};
use mpcfolio_core::control::cost::{Cost, CostDerivatives, QuadraticCost};
use mpcfolio_core::control::{Ocp, Task, TaskScore};
use mpcfolio_core::data::{Dataset, System, Trajectory};
use mpcfolio_core::plugin::{
    Benchmark, ControlStep, Controller, LinearForm, Model, ModelCapabilities, ModelClass,
    OptimizerClass, OptimizerNeeds, SimSession, Simulator, SimulatorClass, SolveStatus, StepReward,
    StepStatus,
};
use mpcfolio_core::rng::Rng;
use mpcfolio_core::space::{ConfigSpace, Configuration, ValidConfig};
use mpcfolio_core::{Error, Result};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// The name, version, description and space accessors every wrapped plugin class shares (the
/// fields of the same names, read from its info JSON at load time).
macro_rules! class_metadata {
    () => {
        fn name(&self) -> &str {
            &self.name
        }
        fn version(&self) -> &str {
            &self.version
        }
        fn description(&self) -> &str {
            &self.description
        }
        fn space(&self) -> ConfigSpace {
            self.space.clone()
        }
    };
}

/// Where FFI objects come from (a library file, or "the host"), for every message about them.
#[derive(Debug)]
pub struct Origin {
    pub label: String,
    warned: AtomicBool,
}

impl Origin {
    pub fn new(label: impl Into<String>) -> Self {
        Origin {
            label: label.into(),
            warned: AtomicBool::new(false),
        }
    }

    pub fn for_file(path: &Path) -> Self {
        Self::new(path.display().to_string())
    }

    fn error(&self, what: impl Into<String>, message: impl Into<String>) -> Error {
        Error::invalid(&self.label, what, message)
    }

    fn call<T>(&self, what: impl FnOnce() -> String, r: FfiResult<T>) -> Result<T> {
        match r {
            RResult::ROk(v) => Ok(v),
            RResult::RErr(e) => Err(self.error(what(), e.as_str())),
        }
    }

    /// Reports a failure of a call that has no error channel; the first one per library only,
    /// so a failing model in a hot loop does not flood the log.
    fn warn(&self, what: &str, message: &str) {
        if !self.warned.swap(true, Ordering::Relaxed) {
            eprintln!(
                "warning: {}: {what}: {message} (later failures of this library are not shown)",
                self.label
            );
        }
    }
}

fn info_json(
    origin: &Origin,
    kind: &str,
    r: FfiResult<abi_stable::std_types::RString>,
) -> Result<serde_json::Value> {
    let text = origin.call(|| format!("{kind} info"), r)?;
    parse_json(&format!("{kind} info"), &text).map_err(|e| origin.error(format!("{kind} info"), e))
}

fn text_field(
    origin: &Origin,
    kind: &str,
    info: &serde_json::Value,
    field: &str,
) -> Result<String> {
    str_field(&format!("{kind} info"), info, field)
        .map(str::to_string)
        .map_err(|e| origin.error(format!("{kind} info"), e))
}

fn name_field(origin: &Origin, kind: &str, info: &serde_json::Value) -> Result<String> {
    let name = text_field(origin, kind, info, "name")?;
    if name.trim().is_empty() || name.contains(char::is_whitespace) {
        return Err(origin.error(
            format!("{kind} info: name"),
            format!("`{name}` is not a name (empty or with spaces)"),
        ));
    }
    Ok(name)
}

fn space(origin: &Origin, kind: &str, name: &str, info: &serde_json::Value) -> Result<ConfigSpace> {
    space_field(&format!("{kind} `{name}` info"), info)
        .map_err(|e| origin.error(format!("{kind} `{name}`"), e))
}

fn config_text(config: &Configuration) -> String {
    config.to_json().to_string()
}

fn check_finite(origin: &Origin, what: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(origin.error(what, format!("entry {i} is {}", values[i]))),
        None => Ok(()),
    }
}

mod benchmark;
mod control;
mod model;
mod sim;

pub use benchmark::DynBenchmark;
pub use control::{import_ocp, DynOptimizer};
pub use model::{DynModel, DynModelClass};
pub use sim::{DynSimulator, DynSimulatorClass};
