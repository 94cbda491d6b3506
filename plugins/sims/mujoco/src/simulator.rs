//! The `Simulator` plugin over a shared model: one `Data` per session (thread).

use crate::model::{Data, MjModel};
use mpcfolio_core::data::System;
use mpcfolio_core::plugin::{SimSession, Simulator, StepStatus};
use mpcfolio_core::{Error, Result};

pub struct MujocoSimulator {
    name: String,
    model: MjModel,
    system: System,
    bounds: Vec<(f64, f64)>,
    substeps: usize,
}

impl MujocoSimulator {
    /// One step = `substeps` MuJoCo steps, dt = substeps × timestep. Unlimited controls need
    /// `default_bounds` for data generation.
    pub fn new(
        name: &str,
        model: MjModel,
        substeps: usize,
        default_bounds: Option<(f64, f64)>,
    ) -> Result<Self> {
        if substeps == 0 {
            return Err(Error::invalid(
                name,
                "substeps",
                "must be at least 1, got 0",
            ));
        }
        let bounds = model
            .control_ranges()
            .into_iter()
            .enumerate()
            .map(|(i, r)| {
                r.or(default_bounds).ok_or_else(|| {
                    Error::invalid(
                        model.source(),
                        format!("actuator {i} ctrlrange"),
                        "the control is not limited and no bounds were given",
                    )
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let states = model.state_names();
        let controls = model.control_names();
        let dt = model.timestep() * substeps as f64;
        let system = System::new(
            &states.iter().map(String::as_str).collect::<Vec<_>>(),
            &controls.iter().map(String::as_str).collect::<Vec<_>>(),
            dt,
        )
        .map_err(|e| e.in_file(model.source()))?;
        Ok(MujocoSimulator {
            name: name.to_string(),
            model,
            system,
            bounds,
            substeps,
        })
    }

    pub fn model(&self) -> &MjModel {
        &self.model
    }

    pub fn substeps(&self) -> usize {
        self.substeps
    }

    pub fn mujoco_session(&self) -> Result<MujocoSession<'_>> {
        Ok(MujocoSession {
            data: Data::new(&self.model)?,
            last: vec![f64::NAN; self.model.state_len()],
            substeps: self.substeps,
        })
    }
}

impl Simulator for MujocoSimulator {
    fn name(&self) -> &str {
        &self.name
    }
    fn system(&self) -> &System {
        &self.system
    }
    fn control_bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }
    fn session(&self) -> Result<Box<dyn SimSession + '_>> {
        Ok(Box::new(self.mujoco_session()?))
    }
}

pub struct MujocoSession<'m> {
    data: Data<'m>,
    /// The state this session produced last: a step from it continues the solver's warm start,
    /// a step from anywhere else starts cold, so x_{t+1} depends on (x_t, u_t) and the history
    /// of this trajectory only, never on another trajectory that ran on the same thread.
    last: Vec<f64>,
    substeps: usize,
}

impl<'m> MujocoSession<'m> {
    pub fn data(&mut self) -> &mut Data<'m> {
        &mut self.data
    }
}

impl SimSession for MujocoSession<'_> {
    fn step(&mut self, x: &[f64], u: &[f64], x_next: &mut [f64]) -> StepStatus {
        let continuing = x
            .iter()
            .zip(&self.last)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        if !continuing {
            self.data.clear_warmstart();
            self.data.set_state(x);
        }
        self.data.ctrl().copy_from_slice(u);
        match self.data.step(self.substeps) {
            Ok(()) => {
                self.data.state(x_next);
                self.last.copy_from_slice(x_next);
                StepStatus::Ok
            }
            Err(why) => {
                self.data.state(x_next);
                self.last.fill(f64::NAN);
                StepStatus::Unstable(why.to_string())
            }
        }
    }
}
