//! A robot plugin: a benchmark built from an MJCF file (`robot.xml`, compiled into the
//! library so the plugin is one file) with a task and a data-generation distribution.
//!
//! The task: from hanging at rest, swing the arm to the horizontal pose (shoulder at π/2,
//! elbow straight) and hold it; the score is the seconds spent more than 0.1 rad away.

use mpcfolio_core::control::{Task, TaskScore};
use mpcfolio_core::plugin::{Benchmark, Simulator};
use mpcfolio_core::rng::Rng;
use mpcfolio_core::{Error, Result};
use mpcfolio_sim_mujoco::{MjModel, MujocoSimulator};
use rand::Rng as _;
use std::sync::{Arc, OnceLock};

mpcfolio_plugin_kit::export_plugins! {
    benchmarks: [
        Arc::new(Arm::new("two-link-arm", 2)) as Arc<dyn Benchmark>,
        // A variant family member: the same robot with its payload doubled at the tip.
        Arc::new(Arm::new("two-link-arm-heavy-tip", 2).heavy_tip()) as Arc<dyn Benchmark>,
    ],
}

const MJCF: &str = include_str!("../robot.xml");
/// The goal pose: shoulder at π/2 (arm horizontal), elbow straight.
const GOAL: [f64; 2] = [std::f64::consts::FRAC_PI_2, 0.0];

pub struct Arm {
    name: String,
    substeps: usize,
    heavy_tip: bool,
    simulator: OnceLock<std::result::Result<MujocoSimulator, String>>,
}

impl Arm {
    pub fn new(name: &str, substeps: usize) -> Self {
        Arm {
            name: name.to_string(),
            substeps,
            heavy_tip: false,
            simulator: OnceLock::new(),
        }
    }

    pub fn heavy_tip(mut self) -> Self {
        self.heavy_tip = true;
        self
    }

    fn build(&self) -> Result<MujocoSimulator> {
        // A variant is an edit of the MJCF text (here a denser lower link).
        let xml = if self.heavy_tip {
            MJCF.replace(
                r#"<geom name="lower" fromto="0 0 0 0 0 -0.4"/>"#,
                r#"<geom name="lower" fromto="0 0 0 0 0 -0.4" density="1000"/>"#,
            )
        } else {
            MJCF.to_string()
        };
        let model = MjModel::from_xml("robot.xml", &xml)?;
        MujocoSimulator::new(&self.name, model, self.substeps, None)
    }

    fn mujoco(&self) -> Result<&MujocoSimulator> {
        self.simulator
            .get_or_init(|| self.build().map_err(|e| e.to_string()))
            .as_ref()
            .map_err(|m| Error::invalid(&self.name, "robot.xml", m.clone()))
    }
}

impl Benchmark for Arm {
    fn name(&self) -> &str {
        &self.name
    }
    fn version(&self) -> &str {
        env!("CARGO_PKG_VERSION")
    }
    fn description(&self) -> &str {
        if self.heavy_tip {
            "two-link arm from robot.xml with a doubled lower-link density: swing up and hold"
        } else {
            "two-link arm from robot.xml: swing up to horizontal and hold"
        }
    }
    fn simulator(&self) -> Result<&dyn Simulator> {
        Ok(self.mujoco()?)
    }
    fn task(&self) -> Task {
        // State: (shoulder, elbow) angles then velocities.
        Task {
            initial_state: vec![0.0; 4],
            steps: 150,
            score: TaskScore::ThresholdSeconds {
                dims: vec![0, 1],
                goal: GOAL.to_vec(),
                threshold: 0.1,
            },
        }
    }
    fn sample_data_initial_state(&self, rng: &mut Rng, x0: &mut [f64]) {
        // Anywhere in the reachable range, moving slowly: data should cover the task's path.
        x0[0] = rng.random_range(-0.5..2.0);
        x0[1] = rng.random_range(-1.0..1.0);
        x0[2] = rng.random_range(-0.5..0.5);
        x0[3] = rng.random_range(-0.5..0.5);
    }
    fn variant_of(&self) -> Option<(&str, &str)> {
        self.heavy_tip.then_some(("two-link-arm", "HeavyTip"))
    }
    fn with_substeps(&self, substeps: usize) -> Result<Arc<dyn Benchmark>> {
        let arm = Arm::new(&self.name, substeps);
        Ok(Arc::new(if self.heavy_tip { arm.heavy_tip() } else { arm }))
    }
}
