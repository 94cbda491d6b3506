//! Model classes (system identification) and the models they fit.
//!
//! A model predicts the next *model state* from the current one and a control. The model state
//! starts with the n observed states; models with memory (ARX, ARMLP) or a lifting (Koopman)
//! append more. Rolling out a model with recorded controls is `s_{t+1} = f(s_t, u_t)`.

use crate::data::{Dataset, System, Trajectory};
use crate::space::{ConfigSpace, Configuration, ValidConfig};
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
    /// Fits a model to `train` under a configuration `space()` checked. Deterministic given
    /// `seed`. An `Err` here is a failed trial (e.g. too little data for the history asked).
    fn fit(&self, train: &Dataset, config: &ValidConfig, seed: u64) -> Result<Box<dyn Model>>;
    /// Rebuilds a model from what `Model::parameters` returned.
    fn load(
        &self,
        system: &System,
        config: &ValidConfig,
        parameters: &serde_json::Value,
    ) -> Result<Box<dyn Model>>;

    /// `fit` for a configuration not yet checked: checks it against `space()` first.
    fn fit_checked(
        &self,
        train: &Dataset,
        config: &Configuration,
        seed: u64,
    ) -> Result<Box<dyn Model>> {
        self.fit(train, &self.space().check(config)?, seed)
    }

    /// `load` for a configuration not yet checked.
    fn load_checked(
        &self,
        system: &System,
        config: &Configuration,
        parameters: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        self.load(system, &self.space().check(config)?, parameters)
    }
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

    /// Scratch values `predict_with` and `predict_with_f32` need for a batch of `rows`. The
    /// caller owns the scratch (a `Workspace`), so a control loop allocates it once.
    fn workspace_len(&self, rows: usize) -> usize {
        let _ = rows;
        0
    }
    /// Next model states of a batch: `states` is rows × d, `controls` rows × m, `out` rows × d,
    /// with `work` at least `workspace_len(rows)` long. Allocates nothing.
    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], work: &mut [f64]);
    /// `predict_with` with single-precision arithmetic where the model has it (an MLP's
    /// matrix products: about 1e-7 relative error, twice the speed), for sampling planners
    /// whose noise dwarfs the rounding. A row's result never depends on the rest of the batch.
    fn predict_with_f32(
        &self,
        states: &[f64],
        controls: &[f64],
        out: &mut [f64],
        work: &mut [f64],
    ) {
        self.predict_with(states, controls, out, work)
    }
    /// The fitted parameters, enough for `ModelClass::load` to rebuild the model.
    fn parameters(&self) -> serde_json::Value;

    fn linear_form(&self) -> Option<LinearForm> {
        None
    }

    /// Scratch values `jacobians_with` needs.
    fn jacobians_workspace_len(&self) -> usize {
        let (d, m) = (self.state_dim(), self.system().m());
        finite_difference_workspace_len(d, m) + self.workspace_len(finite_difference_rows(d, m))
    }
    /// Next state with its Jacobians: `a` = ∂s⁺/∂s (d×d), `b` = ∂s⁺/∂u (d×m), row-major, with
    /// `work` at least `jacobians_workspace_len()` long. The default differentiates
    /// `predict_with` numerically (central differences).
    fn jacobians_with(
        &self,
        state: &[f64],
        control: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
        work: &mut [f64],
    ) {
        finite_difference_jacobians(self, state, control, next, a, b, work);
    }

    /// `predict_with` with a scratch of its own: for one-off calls, not control loops.
    fn predict_batch(&self, states: &[f64], controls: &[f64], out: &mut [f64]) {
        let rows = states.len() / self.state_dim().max(1);
        let mut work = vec![0.0; self.workspace_len(rows)];
        self.predict_with(states, controls, out, &mut work)
    }
    /// `predict_with_f32` with a scratch of its own.
    fn predict_batch_f32(&self, states: &[f64], controls: &[f64], out: &mut [f64]) {
        let rows = states.len() / self.state_dim().max(1);
        let mut work = vec![0.0; self.workspace_len(rows)];
        self.predict_with_f32(states, controls, out, &mut work)
    }
    /// `jacobians_with` with a scratch of its own.
    fn jacobians(
        &self,
        state: &[f64],
        control: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
    ) {
        let mut work = vec![0.0; self.jacobians_workspace_len()];
        self.jacobians_with(state, control, next, a, b, &mut work)
    }
}

/// Caller-owned scratch for a model's calls, sized once for batches of up to `rows` rows and
/// for Jacobians; a planner keeps one per thread of work.
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    buf: Vec<f64>,
}

impl Workspace {
    pub fn new<M: Model + ?Sized>(model: &M, rows: usize) -> Self {
        let len = model
            .workspace_len(rows)
            .max(model.jacobians_workspace_len());
        Workspace {
            buf: vec![0.0; len],
        }
    }

    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.buf
    }
}

/// The first `len` values of a caller's scratch, with a message naming the call when the
/// caller sized it for a smaller batch.
pub fn scratch<'w>(work: &'w mut [f64], len: usize, call: &str) -> &'w mut [f64] {
    let have = work.len();
    assert!(
        have >= len,
        "{call}: the workspace holds {have} values, the call needs {len}"
    );
    &mut work[..len]
}

/// Rows of the central-difference batch: the point and ± each of d + m coordinates.
pub fn finite_difference_rows(d: usize, m: usize) -> usize {
    1 + 2 * (d + m)
}

/// Scratch of `finite_difference_jacobians` beside the model's own: the batch's states,
/// controls and predictions.
pub fn finite_difference_workspace_len(d: usize, m: usize) -> usize {
    finite_difference_rows(d, m) * (2 * d + m)
}

/// Central differences of `predict_with` in one batch of 1 + 2(d + m) rows; `work` is at least
/// `finite_difference_workspace_len(d, m)` plus the model's `workspace_len` of that batch.
pub fn finite_difference_jacobians<M: Model + ?Sized>(
    model: &M,
    state: &[f64],
    control: &[f64],
    next: &mut [f64],
    a: &mut [f64],
    b: &mut [f64],
    work: &mut [f64],
) {
    let (d, m) = (state.len(), control.len());
    let rows = finite_difference_rows(d, m);
    let own = finite_difference_workspace_len(d, m);
    scratch(work, own, "finite_difference_jacobians");
    let (buffers, model_work) = work.split_at_mut(own);
    let (xs, rest) = buffers.split_at_mut(rows * d);
    let (us, out) = rest.split_at_mut(rows * m);
    let step = |v: f64| 1e-6 * v.abs().max(1.0);
    for r in 0..rows {
        xs[r * d..(r + 1) * d].copy_from_slice(state);
        us[r * m..(r + 1) * m].copy_from_slice(control);
    }
    for i in 0..d + m {
        for (k, sign) in [1.0, -1.0].into_iter().enumerate() {
            let r = 1 + 2 * i + k;
            if i < d {
                xs[r * d + i] += sign * step(state[i]);
            } else {
                us[r * m + (i - d)] += sign * step(control[i - d]);
            }
        }
    }
    model.predict_with(xs, us, out, model_work);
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
