//! ARX: autoregression with exogenous input. With history k,
//!
//!   x_{t+1} = W·φ_t,  φ_t = [x_t, …, x_{t−k+1}, u_{t−1}, …, u_{t−k+1}, 1, u_t],
//!
//! one least-squares fit per output dimension (AutoMPC's feature order). The model state is
//! `common::history_state` s_t = [x_t, …, x_{t−k+1}, u_{t−1}, …, u_{t−k+1}] (k·n + (k−1)·m),
//! so the model is affine in (s, u): s⁺ = A·s + B·u + c, where the first n rows of (A, B, c)
//! are W and the rest shift the history (x_{t+1} on top, u_t into the control history).
//!
//! Fit: normal equations WᵀΦᵀΦ = ΦᵀX⁺ accumulated in one pass over the rows t = k−1..T−2 of
//! every trajectory (rows whose history lies inside the trajectory; `Transitions`' rule), solved
//! by Cholesky after equilibration with a 1e-12 relative ridge (`linalg::LSTSQ_RIDGE`), which
//! only matters for rank-deficient histories (e.g. noise-free linear data, where x_t is a
//! combination of x_{t−1} and u_{t−1}). The reference uses `numpy.linalg.lstsq` (minimum
//! norm); both give the same predictions on the data's span.

use crate::common::to_row_major;
use crate::linalg::{accumulate_columns, copy, least_squares, NormalEquations};
use mpcfolio_core::data::{Dataset, System, Trajectory};
use mpcfolio_core::plugin::{LinearForm, Model, ModelCapabilities, ModelClass};
use mpcfolio_core::space::{ConfigSpace, ValidConfig};
use mpcfolio_core::{Error, Result};
use nalgebra::DMatrix;
use std::sync::Arc;

pub fn classes() -> Vec<Arc<dyn ModelClass>> {
    vec![Arc::new(Arx)]
}

pub struct Arx;

mpcfolio_core::hyperparameters! {
    /// ARX's hyperparameters: the rows of history in the model state.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub struct ArxSettings {
        history: usize = int(1, 10).default(4),
    }
}

fn history(config: &ValidConfig) -> Result<usize> {
    Ok(ArxSettings::from_configuration(config)?.history)
}

impl ModelClass for Arx {
    fn name(&self) -> &str {
        "ARX"
    }

    fn version(&self) -> &str {
        "1.0.0"
    }

    fn description(&self) -> &str {
        "autoregression with exogenous input: x_{t+1} linear in the last `history` states and \
         controls, fitted by least squares"
    }

    fn space(&self) -> ConfigSpace {
        ArxSettings::space()
    }

    fn capabilities(&self) -> ModelCapabilities {
        ModelCapabilities {
            analytic_jacobians: true,
            linear: true,
            history: true,
        }
    }

    fn fit(&self, train: &Dataset, config: &ValidConfig, _seed: u64) -> Result<Box<dyn Model>> {
        let k = history(config)?;
        let system = train.system();
        let (n, m) = (system.n(), system.m());
        let longest = train.trajectories().iter().map(Trajectory::len).max();
        if longest.unwrap_or(0) < k + 1 {
            return Err(Error::invalid(
                "ARX",
                "history",
                format!(
                    "a history of {k} needs trajectories of at least {} rows, the longest has {}",
                    k + 1,
                    longest.unwrap_or(0)
                ),
            ));
        }
        let d = k * n + (k - 1) * m;
        let p = d + 1 + m;
        let mut ne = NormalEquations::new(p, n);
        for traj in train.trajectories() {
            for t in k - 1..traj.len().saturating_sub(1) {
                ne.push(|phi, y| {
                    history_rows(traj, t, k, n, m, &mut phi[..d]);
                    phi[d] = 1.0;
                    copy(&mut phi[d + 1..], &traj.controls[t * m..(t + 1) * m]);
                    copy(y, &traj.states[(t + 1) * n..(t + 2) * n]);
                });
            }
        }
        let normal = ne.finish();
        // Solving for Wᵀ (p × n): every output shares one factorisation.
        let w = least_squares(&normal.xtx, &normal.xty).transpose();
        Ok(Box::new(ArxModel::new(system.clone(), k, w)))
    }

    fn load(
        &self,
        system: &System,
        config: &ValidConfig,
        parameters: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        let k = history(config)?;
        if parameters["history"].as_u64() != Some(k as u64) {
            return Err(Error::invalid(
                "ARX parameters",
                "history",
                format!("saved for another history than the configuration's {k}"),
            ));
        }
        let (n, m) = (system.n(), system.m());
        let p = k * n + (k - 1) * m + 1 + m;
        let coef: Vec<f64> =
            serde_json::from_value(parameters["coefficients"].clone()).map_err(|_| {
                Error::invalid("ARX parameters", "coefficients", "missing or malformed")
            })?;
        let w = crate::common::from_row_major(n, p, &coef, "coefficients")?;
        Ok(Box::new(ArxModel::new(system.clone(), k, w)))
    }
}

/// `common::history_state` on the raw row-major buffers (no per-row `Trajectory::state`
/// index arithmetic); the same padding: rows before the first are x_0 with zero control.
#[inline]
fn history_rows(traj: &Trajectory, t: usize, k: usize, n: usize, m: usize, out: &mut [f64]) {
    let (xs, us) = (&traj.states, &traj.controls);
    for back in 0..k {
        let r = t.saturating_sub(back);
        copy(&mut out[back * n..(back + 1) * n], &xs[r * n..(r + 1) * n]);
    }
    for back in 1..k {
        let dst = &mut out[k * n + (back - 1) * m..k * n + back * m];
        if back > t {
            dst.fill(0.0);
        } else {
            copy(dst, &us[(t - back) * m..(t - back + 1) * m]);
        }
    }
}

struct ArxModel {
    system: System,
    k: usize,
    /// W, n × p with p = d + 1 + m, row-major.
    w: Vec<f64>,
    /// Wᵀ row-major (W's columns contiguous), for `accumulate_columns`.
    wt: Vec<f64>,
    /// The linear form over the model state, built once: the Jacobians are its A and B.
    form: LinearForm,
}

impl ArxModel {
    fn new(system: System, k: usize, w: DMatrix<f64>) -> Self {
        let mut model = ArxModel {
            system,
            k,
            wt: to_row_major(&w.transpose()),
            w: to_row_major(&w),
            form: LinearForm {
                a: Vec::new(),
                b: Vec::new(),
                c: Vec::new(),
            },
        };
        model.form = model.build_form();
        model
    }

    fn d(&self) -> usize {
        let (n, m) = (self.system.n(), self.system.m());
        self.k * n + (self.k - 1) * m
    }

    /// s⁺ for one row: x⁺ = W·[s, 1, u] on top, then the shifted history.
    #[inline]
    fn step(&self, s: &[f64], u: &[f64], out: &mut [f64]) {
        let (n, m, k, d) = (self.system.n(), self.system.m(), self.k, self.d());
        // x⁺ = c + W_s·s + W_u·u, over W's columns.
        let x_next = &mut out[..n];
        copy(x_next, &self.wt[d * n..(d + 1) * n]);
        accumulate_columns(&self.wt[..d * n], s, x_next);
        accumulate_columns(&self.wt[(d + 1) * n..], u, x_next);
        // x_t..x_{t−k+2} move down one block.
        out[n..k * n].copy_from_slice(&s[..(k - 1) * n]);
        if k > 1 {
            let c = k * n;
            copy(&mut out[c..c + m], u);
            out[c + m..d].copy_from_slice(&s[c..d - m]);
        }
    }

    fn build_form(&self) -> LinearForm {
        let (n, m, k, d) = (self.system.n(), self.system.m(), self.k, self.d());
        let p = d + 1 + m;
        let mut a = vec![0.0; d * d];
        let mut b = vec![0.0; d * m];
        let mut c = vec![0.0; d];
        for i in 0..n {
            let row = &self.w[i * p..(i + 1) * p];
            a[i * d..i * d + d].copy_from_slice(&row[..d]);
            c[i] = row[d];
            b[i * m..(i + 1) * m].copy_from_slice(&row[d + 1..]);
        }
        for r in n..k * n {
            a[r * d + (r - n)] = 1.0;
        }
        if k > 1 {
            let base = k * n;
            for j in 0..m {
                b[(base + j) * m + j] = 1.0;
            }
            for r in base + m..d {
                a[r * d + (r - m)] = 1.0;
            }
        }
        LinearForm { a, b, c }
    }
}

impl Model for ArxModel {
    fn system(&self) -> &System {
        &self.system
    }

    fn state_dim(&self) -> usize {
        self.d()
    }

    fn history(&self) -> usize {
        self.k
    }

    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        history_rows(traj, t, self.k, self.system.n(), self.system.m(), out);
    }

    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], _work: &mut [f64]) {
        let (d, m) = (self.d(), self.system.m());
        for r in 0..states.len() / d {
            self.step(
                &states[r * d..(r + 1) * d],
                &controls[r * m..(r + 1) * m],
                &mut out[r * d..(r + 1) * d],
            );
        }
    }

    fn parameters(&self) -> serde_json::Value {
        serde_json::json!({ "history": self.k, "coefficients": self.w })
    }

    fn linear_form(&self) -> Option<LinearForm> {
        Some(self.form.clone())
    }

    fn jacobians_with(
        &self,
        state: &[f64],
        control: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
        _work: &mut [f64],
    ) {
        self.step(state, control, next);
        a.copy_from_slice(&self.form.a);
        b.copy_from_slice(&self.form.b);
    }
}

#[cfg(test)]
pub(crate) mod tests;
