//! LQR on a linear (affine) model z⁺ = A z + B u + c with a quadratic cost.
//!
//! The affine term and the goal are handled with the augmented state ẑ = [z; 1]:
//!
//!   ẑ⁺ = Â ẑ + B̂ u,  Â = [A c; 0 1],  B̂ = [B; 0],
//!   (x − g)ᵀQ(x − g) = ẑᵀ SᵀQS ẑ  with S = [I_n 0 −g] (n × (d+1)),
//!
//! so the cost weighs only the observation block (Q and F padded with zeros beyond n) and the
//! optimal control is u = −K ẑ = −K_z z − k_1, with no equilibrium to solve for (which need not
//! exist when the goal is not a steady state). Stage weights are dt·Q and dt·R, as the
//! trajectory cost J = Σ dt·l + φ integrates them.
//!
//! Gains are computed once, at build (the model is time-invariant and the horizon recedes):
//! - finite horizon H: P_H = F̂, then H steps of the Riccati recursion backwards; K = K_0.
//! - infinite horizon: the same recursion from P = dt·Q̂ until the gain stops changing
//!   and P stop changing (max |ΔK| ≤ 1e-10·max(1, max |K|), the same for P), or an error after
//!   100 000 iterations or on a non-finite P (an unstabilisable model). The [1, 1] entry of P is
//!   left out of the test: it grows without bound when the goal costs something to hold (the
//!   constant mode is uncontrollable), and the gain never depends on it.
//!
//! A control step is then one matrix-vector product, clamped into the bounds.

use crate::common::{self, clamp, dims};
use mpcfolio_core::control::Ocp;
use mpcfolio_core::plugin::{
    ControlStep, Controller, Model, OptimizerClass, OptimizerNeeds, SolveStatus,
};
use mpcfolio_core::space::{ConfigSpace, ValidConfig};
use mpcfolio_core::{Error, Result};
use nalgebra::DMatrix;
use std::sync::Arc;

/// Iterations of the infinite-horizon recursion before giving up.
pub const MAX_DARE_ITERATIONS: usize = 100_000;

pub struct Lqr;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Horizon {
    Finite(usize),
    Infinite,
}

mpcfolio_core::hyperparameters! {
    /// LQR's space: a finite horizon (and its length) or the infinite-horizon recursion.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub struct LqrHyperparameters {
        finite_horizon: bool = categorical(["true", "false"]).default("true"),
        horizon: Option<usize> = int(1, 1000).default(10) if finite_horizon in ["true"],
    }
}

impl Horizon {
    pub fn from_configuration(config: &ValidConfig) -> Result<Self> {
        let h = LqrHyperparameters::from_configuration(config)?;
        Ok(match (h.finite_horizon, h.horizon) {
            (true, Some(steps)) => Horizon::Finite(steps),
            (true, None) => {
                return Err(Error::invalid(
                    "configuration",
                    "horizon",
                    "is missing with finite_horizon true",
                ))
            }
            (false, _) => Horizon::Infinite,
        })
    }
}

/// The solved problem on the augmented state ẑ = [z; 1] (D = d + 1 entries).
#[derive(Clone, Debug)]
pub struct LqrSolution {
    /// K (m × D, row-major): u = −K ẑ before clamping.
    pub gain: Vec<f64>,
    /// The cost-to-go matrix P (D × D) the gain came from: P_0 (finite) or the fixed point.
    pub value: Vec<f64>,
    /// Riccati steps taken.
    pub iterations: usize,
}

impl OptimizerClass for Lqr {
    fn name(&self) -> &str {
        "LQR"
    }
    fn version(&self) -> &str {
        env!("CARGO_PKG_VERSION")
    }
    fn description(&self) -> &str {
        "linear-quadratic regulator for linear models and quadratic costs: finite-horizon \
         Riccati recursion or the infinite-horizon DARE, gains computed once"
    }
    fn space(&self) -> ConfigSpace {
        LqrHyperparameters::space()
    }
    fn needs(&self) -> OptimizerNeeds {
        OptimizerNeeds {
            linear_model: true,
            quadratic_cost: true,
            ..Default::default()
        }
    }
    fn build(
        &self,
        config: &ValidConfig,
        model: Arc<dyn Model>,
        ocp: Ocp,
        _seed: u64,
    ) -> Result<Box<dyn Controller>> {
        let horizon = Horizon::from_configuration(config)?;
        let solution = solve(model.as_ref(), &ocp, horizon)?;
        let m = ocp.m();
        Ok(Box::new(LqrController {
            gain: solution.gain,
            d: model.state_dim(),
            m,
            bounds: ocp.control_bounds,
        }))
    }
}

/// Solves the LQR problem of `ocp` on `model` (see the module's documentation).
pub fn solve(model: &dyn Model, ocp: &Ocp, horizon: Horizon) -> Result<LqrSolution> {
    let dm = dims("LQR", model, ocp)?;
    let (n, m, d) = (dm.n, dm.m, dm.d);
    let form = model.linear_form().ok_or_else(|| {
        Error::invalid(
            "LQR",
            "model",
            "needs a linear model (one with a linear form z⁺ = A z + B u + c); this model \
             is not linear, use iLQR, MPPI or CEM instead",
        )
    })?;
    let quad = ocp.cost.as_quadratic().ok_or_else(|| {
        Error::invalid(
            "LQR",
            "cost",
            "needs a quadratic cost (x − g)ᵀQ(x − g) + uᵀRu with terminal (x − g)ᵀF(x − g)",
        )
    })?;
    if form.a.len() != d * d || form.b.len() != d * m || form.c.len() != d {
        return Err(Error::invalid(
            "LQR",
            "model",
            format!(
                "linear form of shape A {}, B {}, c {} for d = {d}, m = {m}",
                form.a.len(),
                form.b.len(),
                form.c.len()
            ),
        ));
    }
    if !(common::all_finite(&form.a) && common::all_finite(&form.b) && common::all_finite(&form.c))
    {
        return Err(Error::invalid(
            "LQR",
            "model",
            "the linear form is not finite",
        ));
    }
    let big = d + 1;
    let mut a = DMatrix::<f64>::zeros(big, big);
    let mut b = DMatrix::<f64>::zeros(big, m);
    for i in 0..d {
        for j in 0..d {
            a[(i, j)] = form.a[i * d + j];
        }
        a[(i, d)] = form.c[i];
        for j in 0..m {
            b[(i, j)] = form.b[i * m + j];
        }
    }
    a[(d, d)] = 1.0;
    let mut s = DMatrix::<f64>::zeros(n, big);
    for i in 0..n {
        s[(i, i)] = 1.0;
        s[(i, d)] = -quad.goal[i];
    }
    let sym = |w: &[f64], k: usize| {
        let w = DMatrix::from_row_slice(k, k, w);
        (&w + w.transpose()) * 0.5
    };
    let dt = ocp.dt;
    let q = s.transpose() * sym(&quad.q, n) * &s * dt;
    let f = s.transpose() * sym(&quad.f, n) * &s;
    let r = sym(&quad.r, m) * dt;

    // One Riccati step: K = (R + B̂ᵀPB̂)⁻¹ B̂ᵀPÂ, P' = Q + KᵀRK + (Â − B̂K)ᵀP(Â − B̂K).
    let step = |p: &DMatrix<f64>| -> Result<(DMatrix<f64>, DMatrix<f64>)> {
        let g = &r + b.transpose() * p * &b;
        let h = b.transpose() * p * &a;
        let k = match g.clone().cholesky() {
            Some(ch) => ch.solve(&h),
            None => {
                g.pseudo_inverse(1e-12)
                    .map_err(|e| Error::invalid("LQR", "Riccati recursion", e.to_string()))?
                    * h
            }
        };
        let acl = &a - &b * &k;
        let next = &q + k.transpose() * &r * &k + acl.transpose() * p * &acl;
        let next = (&next + next.transpose()) * 0.5;
        if !(k.iter().all(|v| v.is_finite()) && next.iter().all(|v| v.is_finite())) {
            return Err(Error::invalid(
                "LQR",
                "Riccati recursion",
                "became non-finite (is the model stabilisable?)",
            ));
        }
        Ok((k, next))
    };

    let (k, p, iterations) = match horizon {
        Horizon::Finite(h) => {
            if h == 0 {
                return Err(Error::invalid("LQR", "horizon", "must be at least 1"));
            }
            let mut p = f;
            let mut k = DMatrix::zeros(m, big);
            for _ in 0..h {
                let (k_next, p_next) = step(&p)?;
                k = k_next;
                p = p_next;
            }
            (k, p, h)
        }
        Horizon::Infinite => {
            let mut p = q.clone();
            let mut k = DMatrix::<f64>::zeros(m, big);
            let mut done = None;
            for it in 1..=MAX_DARE_ITERATIONS {
                let (k_next, p_next) = step(&p)?;
                let gain_change = (&k_next - &k).amax();
                let gain_size = k_next.amax().max(1.0);
                // P without its [1, 1] entry (which may grow without bound).
                let (mut value_change, mut value_size) = (0.0f64, 1.0f64);
                for i in 0..big {
                    for j in 0..big {
                        if i < d || j < d {
                            value_change = value_change.max((p_next[(i, j)] - p[(i, j)]).abs());
                            value_size = value_size.max(p_next[(i, j)].abs());
                        }
                    }
                }
                k = k_next;
                p = p_next;
                if it > 1 && gain_change <= 1e-10 * gain_size && value_change <= 1e-10 * value_size
                {
                    done = Some(it);
                    break;
                }
            }
            let it = done.ok_or_else(|| {
                Error::invalid(
                    "LQR",
                    "infinite horizon",
                    format!(
                        "the Riccati iteration did not converge in {MAX_DARE_ITERATIONS} \
                         iterations (is the model stabilisable and the cost detectable?); \
                         try finite_horizon = true"
                    ),
                )
            })?;
            (k, p, it)
        }
    };
    let mut gain = vec![0.0; m * big];
    for i in 0..m {
        for j in 0..big {
            gain[i * big + j] = k[(i, j)];
        }
    }
    let mut value = vec![0.0; big * big];
    for i in 0..big {
        for j in 0..big {
            value[i * big + j] = p[(i, j)];
        }
    }
    Ok(LqrSolution {
        gain,
        value,
        iterations,
    })
}

pub struct LqrController {
    gain: Vec<f64>,
    d: usize,
    m: usize,
    bounds: Vec<(f64, f64)>,
}

impl Controller for LqrController {
    fn reset(&mut self) {}

    fn control(&mut self, z: &[f64], u: &mut [f64]) -> ControlStep {
        if !common::all_finite(z) {
            return ControlStep {
                status: SolveStatus::Failed(format!("non-finite model state {z:?}")),
                iterations: 0,
            };
        }
        let big = self.d + 1;
        for (i, ui) in u.iter_mut().enumerate().take(self.m) {
            let row = &self.gain[i * big..(i + 1) * big];
            let mut v = row[self.d];
            for (kj, zj) in row.iter().zip(z) {
                v += kj * zj;
            }
            *ui = -v;
        }
        clamp(u, &self.bounds);
        ControlStep {
            status: SolveStatus::Solved,
            iterations: 0,
        }
    }
}
