//! What every optimizer shares: reading configurations, checking a model against an OCP,
//! control-bound helpers and the trajectory cost J = Σ_t dt·l(x_t, u_t) + φ(x_H).

use mpcfolio_core::control::cost::{Cost, CostDerivatives, QuadraticCost};
use mpcfolio_core::control::Ocp;
use mpcfolio_core::plugin::Model;
use mpcfolio_core::{Error, Result};
use std::sync::Arc;

/// Dimensions of a planning problem: n observed states, m controls, d model-state entries.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Dims {
    pub n: usize,
    pub m: usize,
    pub d: usize,
}

/// Checks that the model, the cost and the bounds agree on n and m.
pub(crate) fn dims(optimizer: &str, model: &dyn Model, ocp: &Ocp) -> Result<Dims> {
    let system = model.system();
    let (n, m, d) = (system.n(), system.m(), model.state_dim());
    if ocp.cost.n() != n || ocp.cost.m() != m {
        return Err(Error::invalid(
            optimizer,
            "OCP",
            format!(
                "the cost has {} states and {} controls, the model {n} and {m}",
                ocp.cost.n(),
                ocp.cost.m()
            ),
        ));
    }
    if ocp.control_bounds.len() != m {
        return Err(Error::invalid(
            optimizer,
            "OCP",
            format!(
                "{} control bounds for {m} controls",
                ocp.control_bounds.len()
            ),
        ));
    }
    if d < n {
        return Err(Error::invalid(
            optimizer,
            "model",
            format!("model state of {d} entries is shorter than the {n} observed states"),
        ));
    }
    if m == 0 {
        return Err(Error::invalid(
            optimizer,
            "model",
            "the system has no controls",
        ));
    }
    Ok(Dims { n, m, d })
}

/// Clamps u into the bounds in place.
#[inline]
pub(crate) fn clamp(u: &mut [f64], bounds: &[(f64, f64)]) {
    for (v, (lo, hi)) in u.iter_mut().zip(bounds) {
        *v = v.clamp(*lo, *hi);
    }
}

/// A control scale per dimension: `fraction` of (hi − lo) when the bound is finite and not
/// empty, else `unbounded` (an absolute scale).
pub(crate) fn range_scale(bounds: &[(f64, f64)], fraction: f64, unbounded: f64) -> Vec<f64> {
    bounds
        .iter()
        .map(|(lo, hi)| {
            let w = hi - lo;
            if w.is_finite() && w > 0.0 {
                fraction * w
            } else {
                unbounded
            }
        })
        .collect()
}

/// The trajectory cost of states x_0..x_H (rows of d) and controls u_0..u_{H−1}; non-finite
/// states give +∞.
pub(crate) fn trajectory_cost(
    cost: &dyn Cost,
    dt: f64,
    (n, m, d): (usize, usize, usize),
    xs: &[f64],
    us: &[f64],
) -> f64 {
    let h = us.len() / m;
    let mut j = 0.0;
    for t in 0..h {
        j += dt * cost.stage(&xs[t * d..t * d + n], &us[t * m..(t + 1) * m]);
    }
    j += cost.terminal(&xs[h * d..h * d + n]);
    if j.is_finite() {
        j
    } else {
        f64::INFINITY
    }
}

pub(crate) fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// `u` = zero clamped into the bounds, the cold start of every optimizer.
pub(crate) fn zero_control(u: &mut [f64], bounds: &[(f64, f64)]) {
    u.fill(0.0);
    clamp(u, bounds);
}

/// The OCP's cost with an allocation-free fast path for quadratic costs (whose own `stage`
/// builds a scratch vector per call): the same arithmetic in the same order, so the same bits.
pub(crate) struct CostFn {
    cost: Arc<dyn Cost>,
    quad: Option<QuadraticCost>,
}

impl CostFn {
    pub fn new(cost: &Arc<dyn Cost>) -> Self {
        CostFn {
            cost: cost.clone(),
            quad: cost.as_quadratic().cloned(),
        }
    }
}

/// (x − g)ᵀW(x − g), summed as `QuadraticCost` does.
#[inline]
fn form_about(w: &[f64], x: &[f64], g: &[f64]) -> f64 {
    let n = g.len();
    let mut s = 0.0;
    for i in 0..n {
        let mut row = 0.0;
        for j in 0..n {
            row += w[i * n + j] * (x[j] - g[j]);
        }
        s += (x[i] - g[i]) * row;
    }
    s
}

#[inline]
fn form(w: &[f64], v: &[f64]) -> f64 {
    let n = v.len();
    let mut s = 0.0;
    for i in 0..n {
        let mut row = 0.0;
        for j in 0..n {
            row += w[i * n + j] * v[j];
        }
        s += v[i] * row;
    }
    s
}

impl Cost for CostFn {
    fn n(&self) -> usize {
        self.cost.n()
    }
    fn m(&self) -> usize {
        self.cost.m()
    }
    fn stage(&self, x: &[f64], u: &[f64]) -> f64 {
        match &self.quad {
            Some(q) => form_about(&q.q, x, &q.goal) + form(&q.r, u),
            None => self.cost.stage(x, u),
        }
    }
    fn terminal(&self, x: &[f64]) -> f64 {
        match &self.quad {
            Some(q) => form_about(&q.f, x, &q.goal),
            None => self.cost.terminal(x),
        }
    }
    fn stage_derivatives(&self, x: &[f64], u: &[f64], d: &mut CostDerivatives) -> bool {
        self.cost.stage_derivatives(x, u, d)
    }
    fn terminal_derivatives(&self, x: &[f64], d: &mut CostDerivatives) -> bool {
        self.cost.terminal_derivatives(x, d)
    }
    fn as_quadratic(&self) -> Option<&QuadraticCost> {
        self.quad.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_quadratic_cost_is_bit_identical() {
        let q = QuadraticCost::new(
            vec![1.3, 0.2, -0.1, 2.0],
            vec![0.7, 0.1, 0.1, 0.3],
            vec![3.0, 0.0, 0.5, 1.0],
            vec![0.25, -1.5],
        )
        .unwrap();
        let cost: Arc<dyn Cost> = Arc::new(q.clone());
        let fast = CostFn::new(&cost);
        for (x, u) in [([0.1, 0.2], [0.3, -0.4]), ([-7.5, 1e3], [1e-3, 20.0])] {
            assert_eq!(fast.stage(&x, &u).to_bits(), q.stage(&x, &u).to_bits());
            assert_eq!(fast.terminal(&x).to_bits(), q.terminal(&x).to_bits());
        }
    }
}
