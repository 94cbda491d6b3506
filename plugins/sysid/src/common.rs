//! Pieces every model class shares: transition matrices from a dataset, standardisation, and
//! the conversions between flat row-major buffers and nalgebra matrices (nalgebra stays inside
//! this crate).

use mpcfolio_core::data::{Dataset, Trajectory};
use mpcfolio_core::plugin::{padded_row, Transitions};
use mpcfolio_core::{Error, Result};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// One-step training pairs of a Markov model: X = [x_t, u_t] rows, Y = x_{t+1} rows.
pub struct Pairs {
    pub x: DMatrix<f64>,
    pub u: DMatrix<f64>,
    pub next: DMatrix<f64>,
}

impl Pairs {
    pub fn new(data: &Dataset) -> Result<Self> {
        let t = Transitions::new(data, 1)?;
        let (n, m) = (data.system().n(), data.system().m());
        let rows = t.index.len();
        let trajs = data.trajectories();
        let x = DMatrix::from_fn(rows, n, |r, c| trajs[t.index[r].0].state(t.index[r].1)[c]);
        let u = DMatrix::from_fn(rows, m, |r, c| trajs[t.index[r].0].control(t.index[r].1)[c]);
        let next = DMatrix::from_fn(rows, n, |r, c| {
            trajs[t.index[r].0].state(t.index[r].1 + 1)[c]
        });
        Ok(Pairs { x, u, next })
    }
}

/// Rows t+1−k..=t of a trajectory stacked newest first: [x_t, …, x_{t−k+1}, u_{t−1}, …,
/// u_{t−k+1}], with rows before the first padded as `Model::state_at` documents. The history
/// state of ARX and ARMLP (length k·n + (k−1)·m).
pub fn history_state(traj: &Trajectory, t: usize, k: usize, n: usize, m: usize, out: &mut [f64]) {
    debug_assert_eq!(out.len(), k * n + (k - 1) * m);
    for back in 0..k {
        let (x, _) = padded_row(traj, t, back);
        out[back * n..(back + 1) * n].copy_from_slice(x);
    }
    for back in 1..k {
        let (_, u) = padded_row(traj, t, back);
        let dst = &mut out[k * n + (back - 1) * m..k * n + back * m];
        match u {
            Some(u) => dst.copy_from_slice(u),
            None => dst.fill(0.0),
        }
    }
}

/// Per-column affine standardisation z = (v − mean)/scale; a constant column gets scale 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Standardizer {
    pub mean: Vec<f64>,
    pub scale: Vec<f64>,
}

impl Standardizer {
    pub fn fit(data: &DMatrix<f64>) -> Self {
        let rows = data.nrows().max(1) as f64;
        let mut mean = Vec::with_capacity(data.ncols());
        let mut scale = Vec::with_capacity(data.ncols());
        for col in data.column_iter() {
            let mu = col.sum() / rows;
            let var = col.iter().map(|v| (v - mu).powi(2)).sum::<f64>() / rows;
            mean.push(mu);
            scale.push(if var.sqrt() > 1e-12 { var.sqrt() } else { 1.0 });
        }
        Standardizer { mean, scale }
    }

    pub fn apply(&self, v: &[f64], out: &mut [f64]) {
        for i in 0..v.len() {
            out[i] = (v[i] - self.mean[i]) / self.scale[i];
        }
    }

    pub fn invert(&self, z: &[f64], out: &mut [f64]) {
        for i in 0..z.len() {
            out[i] = z[i] * self.scale[i] + self.mean[i];
        }
    }
}

/// A flat row-major buffer from a matrix (for `LinearForm` and saved parameters).
pub fn to_row_major(a: &DMatrix<f64>) -> Vec<f64> {
    let mut out = Vec::with_capacity(a.len());
    for r in 0..a.nrows() {
        out.extend(a.row(r).iter());
    }
    out
}

pub fn from_row_major(rows: usize, cols: usize, data: &[f64], what: &str) -> Result<DMatrix<f64>> {
    if data.len() != rows * cols {
        return Err(Error::invalid(
            "model parameters",
            what,
            format!("{} values, expected {rows}×{cols}", data.len()),
        ));
    }
    Ok(DMatrix::from_row_slice(rows, cols, data))
}

/// A config value as f64 (ints and floats), or an error naming the hyperparameter.
/// Test data: cart-pole trajectories from the benchmark generator.
#[cfg(test)]
pub fn cartpole(trajectories: usize, steps: usize, seed: u64) -> Dataset {
    use mpcfolio_benchmarks::generate::{generate, GenerateSpec};
    let bench = mpcfolio_benchmarks::analytic::all()
        .into_iter()
        .find(|b| mpcfolio_core::plugin::Benchmark::name(b) == "cartpole-swingup")
        .expect("cart-pole is built in");
    generate(
        &bench,
        &GenerateSpec {
            trajectories,
            steps,
            seed,
            input: Default::default(),
            on_unstable: Default::default(),
        },
        &|| {},
    )
    .expect("generation works")
    .dataset
}
