//! Batched rollouts of many control sequences, shared by MPPI and CEM: one `predict_batch`
//! call per time step over all paths (k × d states), so a model with a fast batch (an MLP)
//! pays its per-call overhead H times per solve, not k·H times.

// Path-indexed buffers read best with explicit indices.
#![allow(clippy::needless_range_loop)]

use crate::common::Dims;
use mpcfolio_core::control::cost::Cost;
use mpcfolio_core::plugin::Model;

/// Preallocated buffers for `paths` rollouts of `horizon` steps.
pub(crate) struct BatchRollout {
    dims: Dims,
    paths: usize,
    horizon: usize,
    states: Vec<f64>,
    next: Vec<f64>,
    controls: Vec<f64>,
    dead: Vec<bool>,
}

impl BatchRollout {
    pub fn new(dims: Dims, paths: usize, horizon: usize) -> Self {
        BatchRollout {
            dims,
            paths,
            horizon,
            states: vec![0.0; paths * dims.d],
            next: vec![0.0; paths * dims.d],
            controls: vec![0.0; paths * dims.m],
            dead: vec![false; paths],
        }
    }

    /// Costs J_k = Σ_t dt·l(x_t, u_t) + φ(x_H) of every path from z0 under `sequences`
    /// (path-major: paths × horizon × m). A path whose state turns non-finite costs +∞ (and is
    /// then rolled on from z0, so the model never sees NaN inputs). Returns how many paths
    /// stayed finite.
    pub fn evaluate(
        &mut self,
        model: &dyn Model,
        cost: &dyn Cost,
        dt: f64,
        z0: &[f64],
        sequences: &[f64],
        costs: &mut [f64],
    ) -> usize {
        let Dims { n, m, d } = self.dims;
        let (k, h) = (self.paths, self.horizon);
        debug_assert_eq!(sequences.len(), k * h * m);
        for row in self.states.chunks_mut(d) {
            row.copy_from_slice(z0);
        }
        costs.fill(0.0);
        self.dead.fill(false);
        for t in 0..h {
            for p in 0..k {
                let at = (p * h + t) * m;
                self.controls[p * m..(p + 1) * m].copy_from_slice(&sequences[at..at + m]);
                if !self.dead[p] {
                    let x = &self.states[p * d..p * d + n];
                    costs[p] += dt * cost.stage(x, &self.controls[p * m..(p + 1) * m]);
                }
            }
            model.predict_batch(&self.states, &self.controls, &mut self.next);
            std::mem::swap(&mut self.states, &mut self.next);
            for p in 0..k {
                let row = &mut self.states[p * d..(p + 1) * d];
                if !self.dead[p] && !row.iter().all(|v| v.is_finite()) {
                    self.dead[p] = true;
                }
                if self.dead[p] {
                    row.copy_from_slice(z0);
                }
            }
        }
        let mut alive = 0;
        for p in 0..k {
            if !self.dead[p] {
                costs[p] += cost.terminal(&self.states[p * d..p * d + n]);
            }
            if self.dead[p] || !costs[p].is_finite() {
                costs[p] = f64::INFINITY;
            } else {
                alive += 1;
            }
        }
        alive
    }
}
