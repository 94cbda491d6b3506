//! The optimal control problem an optimizer solves at every step.

use crate::control::cost::Cost;
use crate::{Error, Result};
use std::sync::Arc;

#[derive(Clone)]
pub struct Ocp {
    pub cost: Arc<dyn Cost>,
    /// Box bounds of each control.
    pub control_bounds: Vec<(f64, f64)>,
    /// Box bounds of the observation, when the problem has them (only direct transcription
    /// enforces them; the closed loop ends an episode that leaves them as infeasible).
    pub state_bounds: Option<Vec<(f64, f64)>>,
    /// Time step, s: stage costs are integrated as Σ dt·l.
    pub dt: f64,
}

impl Ocp {
    pub fn new(
        cost: Arc<dyn Cost>,
        control_bounds: Vec<(f64, f64)>,
        state_bounds: Option<Vec<(f64, f64)>>,
        dt: f64,
    ) -> Result<Self> {
        if control_bounds.len() != cost.m() {
            return Err(Error::invalid(
                "OCP",
                "control bounds",
                format!("{} bounds for {} controls", control_bounds.len(), cost.m()),
            ));
        }
        if let Some((i, b)) = control_bounds
            .iter()
            .enumerate()
            .find(|(_, (lo, hi))| lo.is_nan() || hi.is_nan() || lo > hi)
        {
            return Err(Error::invalid(
                "OCP",
                format!("control bound {i}"),
                format!("needs lower ≤ upper, got {b:?}"),
            ));
        }
        if let Some(sb) = &state_bounds {
            if sb.len() != cost.n() {
                return Err(Error::invalid(
                    "OCP",
                    "state bounds",
                    format!("{} bounds for {} states", sb.len(), cost.n()),
                ));
            }
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::invalid(
                "OCP",
                "dt",
                format!("must be > 0, got {dt}"),
            ));
        }
        Ok(Ocp {
            cost,
            control_bounds,
            state_bounds,
            dt,
        })
    }

    pub fn n(&self) -> usize {
        self.cost.n()
    }

    pub fn m(&self) -> usize {
        self.cost.m()
    }

    /// Clamps u into the control bounds in place.
    pub fn clamp_control(&self, u: &mut [f64]) {
        for (v, (lo, hi)) in u.iter_mut().zip(&self.control_bounds) {
            *v = v.clamp(*lo, *hi);
        }
    }

    pub fn state_feasible(&self, x: &[f64]) -> bool {
        match &self.state_bounds {
            None => x.iter().all(|v| v.is_finite()),
            Some(b) => x
                .iter()
                .zip(b)
                .all(|(v, (lo, hi))| v.is_finite() && v >= lo && v <= hi),
        }
    }
}
