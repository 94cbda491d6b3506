//! Gaussian-process model classes: `GP` (exact GP regression) and `ApproximateGP` (a sparse
//! variational GP, as AutoMPC's class of that name).
//!
//! Both learn one independent GP per state dimension j on standardised inputs
//! z = ((x, u) − mean)/std and standardised targets y_j = (Δx_j − mean_j)/std_j, with a
//! constant mean c_j, and predict x⁺ = x + std ∘ μ(z) + mean. The model is deterministic: it
//! predicts the posterior (predictive) mean only. That mean is a kernel expansion
//! μ_j(z) = c_j + Σ_i w_ji k_j(z, ζ_ji) over centres ζ (the training inputs for the exact GP,
//! the learned inducing points for the sparse one), so prediction, analytic Jacobians
//! (∂μ/∂z = Σ_i w_i ∂k(z, ζ_i)/∂z, chained through both standardisations) and saving are
//! shared here. See `exact` and `svgp` for the fits.

mod exact;
mod kernel;
mod lbfgs;
mod linalg;
mod svgp;
#[cfg(test)]
mod tests;

pub use exact::{ExactGp, FIT_EVALUATIONS, MAX_ROWS};
pub use kernel::KernelKind;
pub use svgp::{ApproximateGp, BATCH_SIZE, EPOCHS};

use crate::common::{from_row_major, to_row_major, Pairs, Standardizer};
use kernel::Kernel;
use mpcfolio_core::data::{System, Trajectory};
use mpcfolio_core::plugin::{scratch, Model, ModelClass};
use mpcfolio_core::{Error, Result};
use nalgebra::DMatrix;
use serde_json::json;
use std::sync::Arc;

pub fn classes() -> Vec<Arc<dyn ModelClass>> {
    vec![Arc::new(ApproximateGp), Arc::new(ExactGp)]
}

/// Standardised training data: inputs Z (rows × D, row-major) and per-output targets.
struct Training {
    rows: usize,
    dim: usize,
    inputs: Standardizer,
    outputs: Standardizer,
    z: Vec<f64>,
    /// y[j] = standardised Δx_j over the rows.
    y: Vec<Vec<f64>>,
}

impl Training {
    fn new(pairs: &Pairs) -> Self {
        let (rows, n, m) = (pairs.x.nrows(), pairs.x.ncols(), pairs.u.ncols());
        let dim = n + m;
        let xu = DMatrix::from_fn(rows, dim, |r, c| {
            if c < n {
                pairs.x[(r, c)]
            } else {
                pairs.u[(r, c - n)]
            }
        });
        let dx = &pairs.next - &pairs.x;
        let inputs = Standardizer::fit(&xu);
        let outputs = Standardizer::fit(&dx);
        let mut z = to_row_major(&xu);
        for row in z.chunks_exact_mut(dim) {
            for (c, v) in row.iter_mut().enumerate() {
                *v = (*v - inputs.mean[c]) / inputs.scale[c];
            }
        }
        let y = (0..n)
            .map(|j| {
                dx.column(j)
                    .iter()
                    .map(|v| (v - outputs.mean[j]) / outputs.scale[j])
                    .collect()
            })
            .collect();
        Training {
            rows,
            dim,
            inputs,
            outputs,
            z,
            y,
        }
    }
}

/// One output's posterior mean: c + Σ_i w_i k(z, centre_i).
#[derive(Clone, Debug, PartialEq)]
struct KernelMean {
    kernel: Kernel,
    constant: f64,
    weights: Vec<f64>,
    /// Index into `GpModel::centres`.
    centres: usize,
}

impl KernelMean {
    #[inline]
    fn value(&self, centres: &[f64], z: &[f64]) -> f64 {
        let mut s = 0.0;
        for (w, c) in self.weights.iter().zip(centres.chunks_exact(z.len())) {
            s += w * self.kernel.eval(z, c);
        }
        self.constant + s
    }

    /// The value (bit-identical to `value`) and ∂μ/∂z added into `grad`.
    #[inline]
    fn value_grad(&self, centres: &[f64], z: &[f64], grad: &mut [f64]) -> f64 {
        let mut s = 0.0;
        for (w, c) in self.weights.iter().zip(centres.chunks_exact(z.len())) {
            s += w * self.kernel.eval_add_grad(z, c, *w, grad);
        }
        self.constant + s
    }
}

/// The fitted model of both classes.
struct GpModel {
    system: System,
    /// "GP" or "ApproximateGP", checked on load.
    class: &'static str,
    inputs: Standardizer,
    outputs: Standardizer,
    /// Row-major centre sets (rows × D): one shared set (exact GP) or one per output.
    centres: Vec<Vec<f64>>,
    means: Vec<KernelMean>,
    /// Fit summaries kept in the saved parameters (not needed to predict).
    diagnostics: serde_json::Value,
}

impl GpModel {
    fn standardise(&self, x: &[f64], u: &[f64], z: &mut [f64]) {
        let n = x.len();
        self.inputs.apply(x, &mut z[..n]);
        for k in 0..u.len() {
            z[n + k] = (u[k] - self.inputs.mean[n + k]) / self.inputs.scale[n + k];
        }
    }

    fn parameters(&self) -> serde_json::Value {
        json!({
            "class": self.class,
            "inputs": self.inputs,
            "outputs": self.outputs,
            "centres": self.centres,
            "means": self.means.iter().map(|m| json!({
                "kernel": m.kernel.to_json(),
                "constant": m.constant,
                "weights": m.weights,
                "centres": m.centres,
            })).collect::<Vec<_>>(),
            "diagnostics": self.diagnostics,
        })
    }

    fn load(class: &'static str, system: &System, p: &serde_json::Value) -> Result<Self> {
        let bad = |what: &str, message: String| Error::invalid("model parameters", what, message);
        let field = |name: &str| p.get(name).ok_or_else(|| bad(name, "missing".into()));
        let parse = |name: &str| -> Result<Standardizer> {
            serde_json::from_value(field(name)?.clone()).map_err(|e| bad(name, e.to_string()))
        };
        let found = field("class")?.as_str().unwrap_or_default();
        if found != class {
            return Err(bad(
                "class",
                format!("parameters of `{found}`, not `{class}`"),
            ));
        }
        let (n, m) = (system.n(), system.m());
        let dim = n + m;
        let inputs = parse("inputs")?;
        let outputs = parse("outputs")?;
        if inputs.mean.len() != dim || inputs.scale.len() != dim {
            return Err(bad("inputs", format!("expected {dim} columns")));
        }
        if outputs.mean.len() != n || outputs.scale.len() != n {
            return Err(bad("outputs", format!("expected {n} columns")));
        }
        let centres: Vec<Vec<f64>> = serde_json::from_value(field("centres")?.clone())
            .map_err(|e| bad("centres", e.to_string()))?;
        let list = field("means")?
            .as_array()
            .ok_or_else(|| bad("means", "not a list".into()))?;
        if list.len() != n {
            return Err(bad(
                "means",
                format!("{} outputs, expected {n}", list.len()),
            ));
        }
        let mut means = Vec::with_capacity(n);
        for item in list {
            let get = |name: &str| item.get(name).ok_or_else(|| bad(name, "missing".into()));
            let kernel = Kernel::from_json(get("kernel")?, dim)?;
            let constant = get("constant")?
                .as_f64()
                .ok_or_else(|| bad("constant", "not a number".into()))?;
            let weights: Vec<f64> = serde_json::from_value(get("weights")?.clone())
                .map_err(|e| bad("weights", e.to_string()))?;
            let index = get("centres")?
                .as_u64()
                .ok_or_else(|| bad("centres", "not an index".into()))?
                as usize;
            let set = centres
                .get(index)
                .ok_or_else(|| bad("centres", format!("no centre set {index}")))?;
            // Checks the shape and that the set is a whole number of rows.
            from_row_major(weights.len(), dim, set, "centres")?;
            means.push(KernelMean {
                kernel,
                constant,
                weights,
                centres: index,
            });
        }
        Ok(GpModel {
            system: system.clone(),
            class,
            inputs,
            outputs,
            centres,
            means,
            diagnostics: p.get("diagnostics").cloned().unwrap_or_default(),
        })
    }
}

impl Model for GpModel {
    fn system(&self) -> &System {
        &self.system
    }

    fn state_dim(&self) -> usize {
        self.system.n()
    }

    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        out.copy_from_slice(traj.state(t));
    }

    /// The standardised input z.
    fn workspace_len(&self, _rows: usize) -> usize {
        self.system.n() + self.system.m()
    }

    /// z and ∂μ/∂z.
    fn jacobians_workspace_len(&self) -> usize {
        2 * (self.system.n() + self.system.m())
    }

    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], work: &mut [f64]) {
        let (n, m) = (self.system.n(), self.system.m());
        let z = scratch(work, n + m, "GP predict");
        for r in 0..states.len() / n {
            let (x, u) = (&states[r * n..(r + 1) * n], &controls[r * m..(r + 1) * m]);
            self.standardise(x, u, z);
            for (j, mean) in self.means.iter().enumerate() {
                let mu = mean.value(&self.centres[mean.centres], z);
                out[r * n + j] = x[j] + mu * self.outputs.scale[j] + self.outputs.mean[j];
            }
        }
    }

    fn parameters(&self) -> serde_json::Value {
        GpModel::parameters(self)
    }

    fn jacobians_with(
        &self,
        state: &[f64],
        control: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
        work: &mut [f64],
    ) {
        let (n, m) = (self.system.n(), self.system.m());
        let (z, grad) = scratch(work, 2 * (n + m), "GP jacobians").split_at_mut(n + m);
        self.standardise(state, control, z);
        for (j, mean) in self.means.iter().enumerate() {
            grad.fill(0.0);
            let mu = mean.value_grad(&self.centres[mean.centres], z, grad);
            let sy = self.outputs.scale[j];
            next[j] = state[j] + mu * sy + self.outputs.mean[j];
            for k in 0..n {
                let identity = if j == k { 1.0 } else { 0.0 };
                a[j * n + k] = identity + sy * grad[k] / self.inputs.scale[k];
            }
            for k in 0..m {
                b[j * m + k] = sy * grad[n + k] / self.inputs.scale[n + k];
            }
        }
    }
}
