//! Minibatch training: shuffled batches, the Huber (SmoothL1) loss, backpropagation through
//! dense, batch-normalisation and activation layers, and Adam. Every buffer is allocated once
//! per fit, before the first epoch. A fit runs in the precision its settings name, on a copy
//! of the parameters in that type, and writes them back to the network (f64) at the end.

use super::gemm::{gemm_train, View};
use super::kernels::{self, AdamStep, BatchStats};
use super::net::{Network, BN_MOMENTUM};
use super::scalar::Scalar;
use mpcfolio_core::rng::Rng;
use rand::seq::SliceRandom;

/// The fixed training settings (AutoMPC's: 200 epochs, batch 64, Adam at the tuned rate,
/// single precision).
#[derive(Clone, Debug, PartialEq)]
pub struct TrainSettings {
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    pub precision: Precision,
}

/// The element type of training's products and activations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// f32, as PyTorch trains: twice the SIMD width of f64 in every product.
    Single,
    Double,
}

/// What training reports: the mean minibatch loss of each epoch.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrainReport {
    pub epoch_loss: Vec<f64>,
    pub steps: usize,
}

/// Huber loss with δ = β = 1, mean over all entries (torch.nn.SmoothL1Loss):
/// ℓ(d) = ½d² if |d| < 1 else |d| − ½; ∂ℓ/∂d = clamp(d, −1, 1).
pub fn huber_loss(prediction: &[f64], target: &[f64]) -> f64 {
    let sum: f64 = prediction
        .iter()
        .zip(target)
        .map(|(&p, &t)| huber(p - t))
        .sum();
    sum / prediction.len().max(1) as f64
}

#[inline]
fn huber<T: Scalar>(d: T) -> T {
    let half = T::of(0.5);
    if d.abs() < T::ONE {
        half * d * d
    } else {
        d.abs() - half
    }
}

/// Adam as torch.optim.Adam (no weight decay, no AMSGrad), β = (0.9, 0.999), ε = 1e-8, its
/// moments in single precision (see `kernels::adam_update`):
/// m ← m + (1−β₁)(g − m); v ← β₂v + (1−β₂)g²; p ← p − (lr/(1−β₁ᵗ))·m / (√v/√(1−β₂ᵗ) + ε).
pub(crate) struct Adam {
    lr: f64,
    m: Vec<f32>,
    v: Vec<f32>,
    t: i32,
}

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const ADAM_EPS: f32 = 1e-8;

impl Adam {
    pub(crate) fn new(lr: f64, size: usize) -> Self {
        Adam {
            lr,
            m: vec![0.0; size],
            v: vec![0.0; size],
            t: 0,
        }
    }

    pub(crate) fn step<T: Scalar>(&mut self, params: &mut [T], grad: &[T]) {
        self.t = self.t.saturating_add(1);
        let step = AdamStep {
            one_minus_beta1: (1.0 - BETA1) as f32,
            beta2: BETA2 as f32,
            one_minus_beta2: (1.0 - BETA2) as f32,
            eps: ADAM_EPS,
            step: (self.lr / (1.0 - BETA1.powi(self.t))) as f32,
            inv_bc2_sqrt: (1.0 / (1.0 - BETA2.powi(self.t)).sqrt()) as f32,
        };
        kernels::adam_update(params, grad, &mut self.m, &mut self.v, step);
    }
}

/// The buffers of one training step for batches of up to `batch` rows, in type T.
pub(crate) struct Workspace<T> {
    batch: usize,
    pub(crate) x: Vec<T>,
    pub(crate) y: Vec<T>,
    /// Per hidden layer: the activation output (batch × width).
    acts: Vec<Vec<T>>,
    /// Per hidden layer with batch normalisation: x̂ = (z − μ)/σ, the batch mean and
    /// biased variance, and 1/σ.
    xhat: Vec<Vec<T>>,
    mean: Vec<Vec<T>>,
    var: Vec<Vec<T>>,
    invstd: Vec<Vec<T>>,
    out: Vec<T>,
    /// Gradient w.r.t. the current layer's output, and the next one down.
    g: Vec<T>,
    g_next: Vec<T>,
    /// ∂loss/∂parameters, laid out as `Network::params`.
    pub(crate) grad: Vec<T>,
}

impl<T: Scalar> Workspace<T> {
    pub(crate) fn new(net: &Network, batch: usize) -> Self {
        let arch = &net.arch;
        let widest = arch
            .hidden
            .iter()
            .copied()
            .chain([arch.outputs])
            .max()
            .unwrap_or(0);
        let per_hidden = |rows: usize| -> Vec<Vec<T>> {
            arch.hidden
                .iter()
                .map(|&h| vec![T::ZERO; rows * h])
                .collect()
        };
        let bn = |rows: usize| {
            if arch.batchnorm {
                per_hidden(rows)
            } else {
                Vec::new()
            }
        };
        Workspace {
            batch,
            x: vec![T::ZERO; batch * arch.inputs],
            y: vec![T::ZERO; batch * arch.outputs],
            acts: per_hidden(batch),
            xhat: bn(batch),
            mean: bn(1),
            var: bn(1),
            invstd: bn(1),
            out: vec![T::ZERO; batch * arch.outputs],
            g: vec![T::ZERO; batch * widest],
            g_next: vec![T::ZERO; batch * widest],
            grad: vec![T::ZERO; net.params.len()],
        }
    }

    /// Training-mode forward pass, loss and backward pass on the first `rows` rows of `x`
    /// and `y`, with `net`'s layout and the parameter values `params`; leaves ∂loss/∂params
    /// in `grad` and the batch statistics for `update_running_stats`. Returns the loss.
    pub(crate) fn loss_and_grad(&mut self, net: &Network, params: &[T], rows: usize) -> f64 {
        assert!(rows > 0 && rows <= self.batch);
        let hidden = net.arch.hidden.len();
        let activation = net.arch.activation;
        // ---- forward ----
        for l in 0..hidden {
            let layer = &net.layers[l];
            let h = layer.outputs;
            let (done, rest) = self.acts.split_at_mut(l);
            let input = if l == 0 {
                &self.x[..]
            } else {
                &done[l - 1][..]
            };
            let act = &mut rest[0][..rows * h];
            let (weight, bias) = (layer.weight(params), layer.bias(params));
            match layer.bn {
                None => {
                    linear(input, weight, rows, layer.inputs, act);
                    kernels::bias_activation(act, bias, None, activation);
                }
                Some((g, b)) => {
                    // z goes to x̂'s buffer and is normalised there.
                    let z = &mut self.xhat[l][..rows * h];
                    linear(input, weight, rows, layer.inputs, z);
                    let stats = BatchStats {
                        mean: &mut self.mean[l],
                        var: &mut self.var[l],
                        invstd: &mut self.invstd[l],
                    };
                    let (gamma, beta) = (&params[g..g + h], &params[b..b + h]);
                    kernels::batchnorm_forward(z, bias, stats, gamma, beta, act, activation);
                }
            }
        }
        let layer = &net.layers[hidden];
        let n = layer.outputs;
        let last = if hidden == 0 {
            &self.x[..]
        } else {
            &self.acts[hidden - 1][..]
        };
        let out = &mut self.out[..rows * n];
        linear(last, layer.weight(params), rows, layer.inputs, out);
        kernels::add_bias(out, layer.bias(params));
        let count = T::of((rows * n) as f64);
        let (lo, hi) = (-T::ONE, T::ONE);
        let mut loss = 0.0;
        for ((orow, yrow), grow) in out
            .chunks_exact_mut(n)
            .zip(self.y.chunks_exact(n))
            .zip(self.g.chunks_exact_mut(n))
        {
            for j in 0..n {
                let d = orow[j] - yrow[j];
                loss += huber(d).to_f64();
                let clamped = if d < lo {
                    lo
                } else if d > hi {
                    hi
                } else {
                    d
                };
                grow[j] = clamped / count;
            }
        }
        // ---- backward ----
        self.dense_backward(net, params, hidden, rows);
        for l in (0..hidden).rev() {
            let layer = &net.layers[l];
            let h = layer.outputs;
            let dy = &mut self.g[..rows * h];
            kernels::activation_backward(&self.acts[l][..rows * h], dy, activation);
            if let Some((g, b)) = layer.bn {
                let (dgamma, dbeta) = self.grad[g..b + h].split_at_mut(h);
                kernels::batchnorm_backward(
                    dy,
                    &self.xhat[l][..rows * h],
                    &params[g..g + h],
                    &self.invstd[l],
                    dgamma,
                    dbeta,
                );
            }
            self.dense_backward(net, params, l, rows);
        }
        loss / (rows * n) as f64
    }

    /// Layer `l`'s weight and bias gradients from `g` (∂loss/∂z of that layer, rows × outputs),
    /// and ∂loss/∂input into `g` (skipped for the first layer, whose input is data).
    fn dense_backward(&mut self, net: &Network, params: &[T], l: usize, rows: usize) {
        let layer = &net.layers[l];
        let (k, h) = (layer.inputs, layer.outputs);
        let dz = &self.g[..rows * h];
        let input = if l == 0 {
            &self.x[..rows * k]
        } else {
            &self.acts[l - 1][..rows * k]
        };
        // dW (h × k) = dzᵀ · input; db = Σ_rows dz.
        gemm_train(
            h,
            rows,
            k,
            View::transposed(dz, h),
            View::rows(input, k),
            T::ZERO,
            &mut self.grad[layer.w..layer.b],
            k,
        );
        kernels::column_sums(dz, &mut self.grad[layer.b..layer.b + h]);
        if l > 0 {
            // ∂loss/∂input (rows × k) = dz · W.
            gemm_train(
                rows,
                h,
                k,
                View::rows(dz, h),
                View::rows(layer.weight(params), k),
                T::ZERO,
                &mut self.g_next,
                k,
            );
            std::mem::swap(&mut self.g, &mut self.g_next);
        }
    }

    /// BatchNorm1d's running averages after a training step on `rows` rows:
    /// r ← (1 − 0.1)·r + 0.1·batch value, with the unbiased batch variance.
    pub(crate) fn update_running_stats(&self, net: &mut Network, rows: usize) {
        if !net.arch.batchnorm || rows < 2 {
            return;
        }
        let unbias = rows as f64 / (rows - 1) as f64;
        for l in 0..net.arch.hidden.len() {
            for (r, m) in net.running_mean[l].iter_mut().zip(&self.mean[l]) {
                *r = (1.0 - BN_MOMENTUM) * *r + BN_MOMENTUM * m.to_f64();
            }
            for (r, v) in net.running_var[l].iter_mut().zip(&self.var[l]) {
                *r = (1.0 - BN_MOMENTUM) * *r + BN_MOMENTUM * v.to_f64() * unbias;
            }
        }
    }
}

/// z (rows × outputs) = input (rows × inputs) · Wᵀ, with W outputs × inputs (row-major).
fn linear<T: Scalar>(input: &[T], w: &[T], rows: usize, inputs: usize, z: &mut [T]) {
    let h = w.len() / inputs;
    gemm_train(
        rows,
        inputs,
        h,
        View::rows(input, inputs),
        View::transposed(w, inputs),
        T::ZERO,
        z,
        h,
    );
}

/// Trains `net` on `x` (rows × inputs) → `y` (rows × outputs), both row-major: each epoch
/// shuffles the rows and steps through minibatches of `batch_size`, the last one partial (a
/// DataLoader with `shuffle=True, drop_last=False`). With batch normalisation a final batch
/// of one row is skipped, since its variance is undefined (PyTorch raises an error there).
pub fn train(
    net: &mut Network,
    x: &[f64],
    y: &[f64],
    settings: &TrainSettings,
    rng: &mut Rng,
) -> TrainReport {
    match settings.precision {
        Precision::Single => train_in::<f32>(net, x, y, settings, rng),
        Precision::Double => train_in::<f64>(net, x, y, settings, rng),
    }
}

fn train_in<T: Scalar>(
    net: &mut Network,
    x: &[f64],
    y: &[f64],
    settings: &TrainSettings,
    rng: &mut Rng,
) -> TrainReport {
    let (inputs, outputs) = (net.arch.inputs, net.arch.outputs);
    let rows = x.len() / inputs.max(1);
    assert_eq!(x.len(), rows * inputs, "x is not rows × inputs");
    assert_eq!(y.len(), rows * outputs, "y does not match x");
    let convert = |v: &[f64]| -> Vec<T> { v.iter().map(|&v| T::of(v)).collect() };
    let (x, y, mut params) = (convert(x), convert(y), convert(&net.params));
    let batch = settings.batch_size.clamp(1, rows.max(1));
    let mut ws = Workspace::<T>::new(net, batch);
    let mut adam = Adam::new(settings.lr, net.params.len());
    let mut order: Vec<usize> = (0..rows).collect();
    let mut report = TrainReport {
        epoch_loss: Vec::with_capacity(settings.epochs),
        steps: 0,
    };
    for _ in 0..settings.epochs {
        order.shuffle(rng);
        let (mut total, mut batches) = (0.0, 0usize);
        for chunk in order.chunks(batch) {
            let b = chunk.len();
            if net.arch.batchnorm && b < 2 {
                continue;
            }
            for (i, &r) in chunk.iter().enumerate() {
                ws.x[i * inputs..(i + 1) * inputs]
                    .copy_from_slice(&x[r * inputs..(r + 1) * inputs]);
                ws.y[i * outputs..(i + 1) * outputs]
                    .copy_from_slice(&y[r * outputs..(r + 1) * outputs]);
            }
            total += ws.loss_and_grad(net, &params, b);
            batches += 1;
            ws.update_running_stats(net, b);
            adam.step(&mut params, &ws.grad);
        }
        report.steps += batches;
        report.epoch_loss.push(if batches > 0 {
            total / batches as f64
        } else {
            f64::NAN
        });
    }
    for (p, v) in net.params.iter_mut().zip(&params) {
        *p = v.to_f64();
    }
    report
}
