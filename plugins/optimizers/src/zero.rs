//! Zero: u = 0 clamped into the control bounds, the do-nothing baseline.

use crate::common::{self, dims};
use mpcfolio_core::control::Ocp;
use mpcfolio_core::plugin::{
    ControlStep, Controller, Model, OptimizerClass, OptimizerNeeds, SolveStatus,
};
use mpcfolio_core::space::{ConfigSpace, ValidConfig};
use mpcfolio_core::Result;
use std::sync::Arc;

pub struct Zero;

impl OptimizerClass for Zero {
    fn name(&self) -> &str {
        "Zero"
    }
    fn version(&self) -> &str {
        env!("CARGO_PKG_VERSION")
    }
    fn description(&self) -> &str {
        "applies u = 0 (clamped into the control bounds): the do-nothing baseline"
    }
    fn space(&self) -> ConfigSpace {
        ConfigSpace::builder()
            .build()
            .expect("the empty space is valid")
    }
    fn needs(&self) -> OptimizerNeeds {
        OptimizerNeeds::default()
    }
    fn build(
        &self,
        _config: &ValidConfig,
        model: Arc<dyn Model>,
        ocp: Ocp,
        _seed: u64,
    ) -> Result<Box<dyn Controller>> {
        dims("Zero", model.as_ref(), &ocp)?;
        Ok(Box::new(ZeroController {
            bounds: ocp.control_bounds,
        }))
    }
}

pub struct ZeroController {
    bounds: Vec<(f64, f64)>,
}

impl Controller for ZeroController {
    fn reset(&mut self) {}
    fn control(&mut self, _z: &[f64], u: &mut [f64]) -> ControlStep {
        common::zero_control(u, &self.bounds);
        ControlStep {
            status: SolveStatus::Solved,
            iterations: 0,
        }
    }
}
