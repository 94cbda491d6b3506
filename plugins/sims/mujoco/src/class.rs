//! MuJoCo as a `SimulatorClass`: opens any MJCF file, so a robot can be a file and a task.

use crate::{MjModel, MujocoSimulator};
use mpcfolio_core::plugin::{Simulator, SimulatorClass};
use mpcfolio_core::space::{ConfigSpace, Configuration};
use mpcfolio_core::{Error, Result};
use std::path::Path;
use std::sync::Arc;

pub struct MujocoClass;

mpcfolio_core::hyperparameters! {
    /// How a MuJoCo simulator is opened.
    #[derive(Clone, Debug, PartialEq)]
    pub struct MujocoSettings {
        /// Physics steps per control step.
        substeps: usize = int(1, 1000).default(1),
        /// Controls without a ctrlrange get [−b, b]; 0 refuses such controls.
        unlimited_control_bound: f64 = float(0.0, 1e6).default(0.0),
    }
}

impl SimulatorClass for MujocoClass {
    fn name(&self) -> &str {
        "mujoco"
    }
    fn version(&self) -> &str {
        env!("CARGO_PKG_VERSION")
    }
    fn description(&self) -> &str {
        "MuJoCo 2.2 on an MJCF file; the state is (qpos, qvel, act), the controls its actuators"
    }
    fn space(&self) -> ConfigSpace {
        let mut b = MujocoSettings::space().to_builder();
        b.name("mujoco");
        b.build().expect("the MuJoCo space is valid")
    }
    fn open(&self, path: &Path, config: &Configuration) -> Result<Arc<dyn Simulator>> {
        // Options left out take their defaults.
        let space = self.space();
        let mut full = space.default_configuration();
        for (name, value) in config.iter() {
            full.insert(name, value.clone());
        }
        let checked = space.check(&full).map_err(|e| e.in_file(path))?;
        let settings = MujocoSettings::from_configuration(&checked).map_err(|e| e.in_file(path))?;
        let (substeps, bound) = (settings.substeps, settings.unlimited_control_bound);
        let name = path
            .file_stem()
            .and_then(|s| s.to_str())
            .ok_or_else(|| Error::invalid(path.display().to_string(), "file name", "not UTF-8"))?;
        let model = MjModel::from_file(path)?;
        let default_bounds = (bound > 0.0).then_some((-bound, bound));
        Ok(Arc::new(MujocoSimulator::new(
            name,
            model,
            substeps,
            default_bounds,
        )?))
    }
}
