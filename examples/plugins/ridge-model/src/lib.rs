//! A model-class plugin: ridge regression of the next state on the state, the control and a
//! constant, x⁺ = A·x + B·u + c, fitted by the regularised normal equations
//! (ZᵀZ + αI)W = ZᵀY with Z = [x, u, 1] (the constant unpenalised). With `delta` it regresses
//! x⁺ − x instead, which keeps A near I for small time steps.

use mpcfolio_core::data::{Dataset, System, Trajectory};
use mpcfolio_core::plugin::{LinearForm, Model, ModelCapabilities, ModelClass, Transitions};
use mpcfolio_core::space::{ConfigSpace, ValidConfig};
use mpcfolio_core::{Error, Result};
use std::sync::Arc;

mpcfolio_plugin_kit::export_plugins! {
    model_classes: [Arc::new(Ridge) as Arc<dyn ModelClass>],
}

pub struct Ridge;

// Each hyperparameter is declared once: the space and the typed reader come from this list.
mpcfolio_core::hyperparameters! {
    #[derive(Clone, Debug, PartialEq)]
    pub struct RidgeSettings {
        /// The ridge weight α.
        alpha: f64 = float(1e-8, 1e3).log().default(1e-4),
        /// Regress x⁺ − x instead of x⁺.
        delta: bool = boolean().default(true),
    }
}

impl ModelClass for Ridge {
    fn name(&self) -> &str {
        "Ridge"
    }
    fn version(&self) -> &str {
        env!("CARGO_PKG_VERSION")
    }
    fn description(&self) -> &str {
        "ridge regression x⁺ = A·x + B·u + c (a linear model, from a plugin)"
    }
    fn space(&self) -> ConfigSpace {
        let mut b = RidgeSettings::space().to_builder();
        b.name("Ridge");
        b.build().expect("the Ridge space is valid")
    }
    fn capabilities(&self) -> ModelCapabilities {
        ModelCapabilities {
            analytic_jacobians: true,
            linear: true,
            history: false,
        }
    }

    fn fit(&self, train: &Dataset, config: &ValidConfig, _seed: u64) -> Result<Box<dyn Model>> {
        // The host checked the configuration against `space()`.
        let RidgeSettings { alpha, delta } = RidgeSettings::from_configuration(config)?;
        let system = train.system();
        let (n, m) = (system.n(), system.m());
        let k = n + m + 1;
        // Normal equations, accumulated row by row: G = ZᵀZ + αI, H = ZᵀY.
        let mut g = vec![0.0; k * k];
        let mut h = vec![0.0; k * n];
        let mut z = vec![0.0; k];
        for (i, t) in Transitions::new(train, 1)?.index {
            let traj = &train.trajectories()[i];
            z[..n].copy_from_slice(traj.state(t));
            z[n..n + m].copy_from_slice(traj.control(t));
            z[k - 1] = 1.0;
            let (x, next) = (traj.state(t), traj.state(t + 1));
            for r in 0..k {
                for c in 0..k {
                    g[r * k + c] += z[r] * z[c];
                }
                for j in 0..n {
                    let y = if delta { next[j] - x[j] } else { next[j] };
                    h[r * n + j] += z[r] * y;
                }
            }
        }
        for r in 0..k - 1 {
            g[r * k + r] += alpha;
        }
        let w = solve_spd(&mut g, &h, k, n).ok_or_else(|| {
            Error::invalid(
                "Ridge",
                "alpha",
                format!("{alpha}: the regularised normal equations are singular"),
            )
        })?;
        // W is k×n: rows of x, u and the constant; A = Wₓᵀ (+ I), B = Wᵤᵀ, c = w₁.
        let mut a = vec![0.0; n * n];
        let mut b = vec![0.0; n * m];
        let mut c = vec![0.0; n];
        for j in 0..n {
            for i in 0..n {
                a[j * n + i] = w[i * n + j] + if delta && i == j { 1.0 } else { 0.0 };
            }
            for i in 0..m {
                b[j * m + i] = w[(n + i) * n + j];
            }
            c[j] = w[(k - 1) * n + j];
        }
        Ok(Box::new(RidgeModel {
            system: system.clone(),
            form: LinearForm { a, b, c },
        }))
    }

    fn load(
        &self,
        system: &System,
        _config: &ValidConfig,
        parameters: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        let (n, m) = (system.n(), system.m());
        let field = |name: &str, len: usize| -> Result<Vec<f64>> {
            let values: Vec<f64> = parameters
                .get(name)
                .and_then(|v| v.as_array())
                .map(|a| a.iter().filter_map(|v| v.as_f64()).collect())
                .unwrap_or_default();
            if values.len() != len {
                return Err(Error::invalid(
                    "Ridge parameters",
                    name,
                    format!("{} numbers, expected {len}", values.len()),
                ));
            }
            Ok(values)
        };
        Ok(Box::new(RidgeModel {
            system: system.clone(),
            form: LinearForm {
                a: field("a", n * n)?,
                b: field("b", n * m)?,
                c: field("c", n)?,
            },
        }))
    }
}

/// Solves G·W = H for W (k×r) by Cholesky of the symmetric positive definite G (k×k,
/// overwritten); None when G is not positive definite.
fn solve_spd(g: &mut [f64], h: &[f64], k: usize, r: usize) -> Option<Vec<f64>> {
    for j in 0..k {
        let mut d = g[j * k + j];
        for p in 0..j {
            d -= g[j * k + p] * g[j * k + p];
        }
        if d <= 0.0 || !d.is_finite() {
            return None;
        }
        let d = d.sqrt();
        g[j * k + j] = d;
        for i in j + 1..k {
            let mut s = g[i * k + j];
            for p in 0..j {
                s -= g[i * k + p] * g[j * k + p];
            }
            g[i * k + j] = s / d;
        }
    }
    let mut w = h.to_vec();
    for col in 0..r {
        // L·y = h, then Lᵀ·w = y.
        for i in 0..k {
            let mut s = w[i * r + col];
            for p in 0..i {
                s -= g[i * k + p] * w[p * r + col];
            }
            w[i * r + col] = s / g[i * k + i];
        }
        for i in (0..k).rev() {
            let mut s = w[i * r + col];
            for p in i + 1..k {
                s -= g[p * k + i] * w[p * r + col];
            }
            w[i * r + col] = s / g[i * k + i];
        }
    }
    Some(w)
}

pub struct RidgeModel {
    system: System,
    form: LinearForm,
}

impl Model for RidgeModel {
    fn system(&self) -> &System {
        &self.system
    }
    fn state_dim(&self) -> usize {
        self.system.n()
    }
    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        out.copy_from_slice(traj.state(t));
    }
    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], _work: &mut [f64]) {
        let (n, m) = (self.system.n(), self.system.m());
        let LinearForm { a, b, c } = &self.form;
        for ((x, u), next) in states
            .chunks_exact(n)
            .zip(controls.chunks_exact(m.max(1)))
            .zip(out.chunks_exact_mut(n))
        {
            for i in 0..n {
                let ax: f64 = (0..n).map(|j| a[i * n + j] * x[j]).sum();
                let bu: f64 = (0..m).map(|j| b[i * m + j] * u[j]).sum();
                next[i] = ax + bu + c[i];
            }
        }
    }
    fn parameters(&self) -> serde_json::Value {
        serde_json::json!({"a": self.form.a, "b": self.form.b, "c": self.form.c})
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
        self.predict_batch(state, control, next);
        a.copy_from_slice(&self.form.a);
        b.copy_from_slice(&self.form.b);
    }
}
