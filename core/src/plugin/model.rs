//! Model classes (system identification) and the models they fit.
//!
//! A model predicts the next *model state* from the current one and a control. The model state
//! starts with the n observed states; models with memory (ARX, ARMLP) or a lifting (Koopman)
//! append more. Rolling out a model with recorded controls is `s_{t+1} = f(s_t, u_t)`.

use crate::data::{Dataset, System, Trajectory};
use crate::space::{ConfigSpace, Configuration};
use crate::{Error, Result};

/// What a model class can offer beyond prediction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ModelCapabilities {
    /// Jacobians are analytic (otherwise the trait's finite differences serve).
    pub analytic_jacobians: bool,
    /// The fitted model is linear (affine) in its state and control: `linear_form` is `Some`.
    pub linear: bool,
    /// The model state holds past observations or controls.
    pub history: bool,
}

pub trait ModelClass: Send + Sync {
    /// The class name, also its prefix in the AutoSelect space (`MLP:lr`).
    fn name(&self) -> &str;
    fn version(&self) -> &str;
    fn description(&self) -> &str;
    /// The class's own configuration space, with the reference's ranges and defaults.
    fn space(&self) -> ConfigSpace;
    fn capabilities(&self) -> ModelCapabilities;
    /// Fits a model to `train` under a valid configuration of `space()`. Deterministic given
    /// `seed`. An `Err` here is a failed trial (e.g. too little data for the history asked).
    fn fit(&self, train: &Dataset, config: &Configuration, seed: u64) -> Result<Box<dyn Model>>;
    /// Rebuilds a model from what `Model::parameters` returned.
    fn load(
        &self,
        system: &System,
        config: &Configuration,
        parameters: &serde_json::Value,
    ) -> Result<Box<dyn Model>>;
}

/// x⁺ = A·s + B·u + c over the model state s (row-major A: d×d, B: d×m).
#[derive(Clone, Debug, PartialEq)]
pub struct LinearForm {
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub c: Vec<f64>,
}

pub trait Model: Send + Sync {
    fn system(&self) -> &System;
    /// d ≥ n; the first n entries of a model state are the observation.
    fn state_dim(&self) -> usize;
    /// Rows the model state summarises: the state at row t uses rows t+1−history..=t.
    fn history(&self) -> usize {
        1
    }
    /// The model state at row `t` of a trajectory. Rows before the first count as copies of
    /// the first state with zero control, so every t is valid (closed loops start that way).
    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]);
    /// Next model states of a batch: `states` is rows × d, `controls` rows × m, `out` rows × d.
    fn predict_batch(&self, states: &[f64], controls: &[f64], out: &mut [f64]);
    /// `predict_batch` with single-precision arithmetic where the model has it (an MLP's
    /// matrix products: about 1e-7 relative error, twice the speed), for sampling planners
    /// whose noise dwarfs the rounding. A row's result never depends on the rest of the batch.
    fn predict_batch_f32(&self, states: &[f64], controls: &[f64], out: &mut [f64]) {
        self.predict_batch(states, controls, out)
    }
    /// The fitted parameters, enough for `ModelClass::load` to rebuild the model.
    fn parameters(&self) -> serde_json::Value;

    fn linear_form(&self) -> Option<LinearForm> {
        None
    }

    /// Next state with its Jacobians: `a` = ∂s⁺/∂s (d×d), `b` = ∂s⁺/∂u (d×m), row-major.
    /// The default differentiates `predict_batch` numerically (central differences).
    fn jacobians(
        &self,
        state: &[f64],
        control: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
    ) {
        finite_difference_jacobians(self, state, control, next, a, b);
    }
}

/// Central differences of `predict_batch` in one batch of 1 + 2(d + m) rows.
pub fn finite_difference_jacobians<M: Model + ?Sized>(
    model: &M,
    state: &[f64],
    control: &[f64],
    next: &mut [f64],
    a: &mut [f64],
    b: &mut [f64],
) {
    let (d, m) = (state.len(), control.len());
    let rows = 1 + 2 * (d + m);
    let mut xs = Vec::with_capacity(rows * d);
    let mut us = Vec::with_capacity(rows * m);
    let step = |v: f64| 1e-6 * v.abs().max(1.0);
    xs.extend_from_slice(state);
    us.extend_from_slice(control);
    for i in 0..d + m {
        for sign in [1.0, -1.0] {
            let mut x = state.to_vec();
            let mut u = control.to_vec();
            if i < d {
                x[i] += sign * step(state[i]);
            } else {
                u[i - d] += sign * step(control[i - d]);
            }
            xs.extend(x);
            us.extend(u);
        }
    }
    let mut out = vec![0.0; rows * d];
    model.predict_batch(&xs, &us, &mut out);
    next.copy_from_slice(&out[..d]);
    for i in 0..d + m {
        let h = if i < d {
            step(state[i])
        } else {
            step(control[i - d])
        };
        let plus = &out[(1 + 2 * i) * d..(2 + 2 * i) * d];
        let minus = &out[(2 + 2 * i) * d..(3 + 2 * i) * d];
        for r in 0..d {
            let g = (plus[r] - minus[r]) / (2.0 * h);
            if i < d {
                a[r * d + i] = g;
            } else {
                b[r * m + (i - d)] = g;
            }
        }
    }
}

/// Training pairs of a dataset for a model with `history` rows of memory: for each trajectory
/// and each t in history−1..T−1, the rows t+1−history..=t (padded as `Model::state_at` says)
/// and the next state x_{t+1}.
pub struct Transitions {
    /// The visited (trajectory, t) pairs, in order.
    pub index: Vec<(usize, usize)>,
}

impl Transitions {
    pub fn new(data: &Dataset, history: usize) -> Result<Self> {
        let mut index = Vec::new();
        for (i, traj) in data.trajectories().iter().enumerate() {
            let first = history.saturating_sub(1);
            for t in first..traj.len().saturating_sub(1) {
                index.push((i, t));
            }
        }
        if index.is_empty() {
            return Err(Error::invalid(
                "training data",
                "trajectories",
                format!("no transitions: trajectories are too short for a history of {history}"),
            ));
        }
        Ok(Transitions { index })
    }
}

/// The state at row `t − back` of a trajectory with the padding rule of `Model::state_at`:
/// (state, control) of that row, or (first state, zeros) before the first row.
pub fn padded_row(traj: &Trajectory, t: usize, back: usize) -> (&[f64], Option<&[f64]>) {
    if back > t {
        (traj.state(0), None)
    } else {
        (traj.state(t - back), Some(traj.control(t - back)))
    }
}
