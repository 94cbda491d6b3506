//! Batched rollouts of many control sequences, shared by MPPI and CEM: one
//! `predict_batch_f32` call per time step over a chunk of paths (k × d states), so a model
//! with a fast batch (an MLP) pays its per-call overhead H times per chunk, not k·H times.
//! Chunks of `CHUNK_PATHS` paths run in parallel on rayon's pool; the chunking is fixed, so
//! the costs never depend on the number of threads.

// Path-indexed buffers read best with explicit indices.
#![allow(clippy::needless_range_loop)]

use crate::common::Dims;
use mpcfolio_core::control::cost::Cost;
use mpcfolio_core::plugin::{Model, Workspace};
use rayon::prelude::*;

/// Paths per parallel chunk: large enough that a chunk's batch keeps the matrix products
/// efficient, small enough that 1,000 paths spread over every core.
const CHUNK_PATHS: usize = 128;

/// Preallocated buffers of one chunk of paths.
struct Chunk {
    paths: usize,
    states: Vec<f64>,
    next: Vec<f64>,
    controls: Vec<f64>,
    dead: Vec<bool>,
    /// The model's scratch for a batch of this chunk's paths.
    work: Workspace,
}

/// Preallocated buffers for `paths` rollouts of `horizon` steps.
pub(crate) struct BatchRollout {
    dims: Dims,
    horizon: usize,
    chunks: Vec<Chunk>,
}

impl BatchRollout {
    pub fn new(model: &dyn Model, dims: Dims, paths: usize, horizon: usize) -> Self {
        let chunks = (0..paths)
            .step_by(CHUNK_PATHS)
            .map(|start| {
                let k = (paths - start).min(CHUNK_PATHS);
                Chunk {
                    paths: k,
                    states: vec![0.0; k * dims.d],
                    next: vec![0.0; k * dims.d],
                    controls: vec![0.0; k * dims.m],
                    dead: vec![false; k],
                    work: Workspace::new(model, k),
                }
            })
            .collect();
        BatchRollout {
            dims,
            horizon,
            chunks,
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
        let (dims, h) = (self.dims, self.horizon);
        let per_path = h * dims.m;
        debug_assert_eq!(sequences.len(), costs.len() * per_path);
        let run = |(chunk, (sequences, costs)): (&mut Chunk, (&[f64], &mut [f64]))| {
            chunk.evaluate(dims, h, model, cost, dt, z0, sequences, costs)
        };
        if self.chunks.len() == 1 {
            return run((&mut self.chunks[0], (sequences, costs)));
        }
        self.chunks
            .par_iter_mut()
            .zip(
                sequences
                    .par_chunks(CHUNK_PATHS * per_path)
                    .zip(costs.par_chunks_mut(CHUNK_PATHS)),
            )
            .map(run)
            .sum()
    }
}

impl Chunk {
    #[allow(clippy::too_many_arguments)]
    fn evaluate(
        &mut self,
        dims: Dims,
        h: usize,
        model: &dyn Model,
        cost: &dyn Cost,
        dt: f64,
        z0: &[f64],
        sequences: &[f64],
        costs: &mut [f64],
    ) -> usize {
        let Dims { n, m, d } = dims;
        let k = self.paths;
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
            model.predict_with_f32(
                &self.states,
                &self.controls,
                &mut self.next,
                self.work.as_mut_slice(),
            );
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
