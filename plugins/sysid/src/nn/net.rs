//! The network: dense layers with an optional batch normalisation before each activation,
//! PyTorch's default initialisation, inference on batches and analytic input Jacobians.

use super::infer::Inference;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

/// BatchNorm1d's ε (PyTorch default).
pub const BN_EPS: f64 = 1e-5;
/// BatchNorm1d's running-average momentum (PyTorch default).
pub const BN_MOMENTUM: f64 = 0.1;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    Relu,
    Tanh,
    Sigmoid,
    Selu,
}

impl Activation {
    pub const ALL: [Activation; 4] = [
        Activation::Relu,
        Activation::Tanh,
        Activation::Sigmoid,
        Activation::Selu,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Activation::Relu => "relu",
            Activation::Tanh => "tanh",
            Activation::Sigmoid => "sigmoid",
            Activation::Selu => "selu",
        }
    }

    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Architecture {
    pub inputs: usize,
    pub hidden: Vec<usize>,
    pub outputs: usize,
    pub activation: Activation,
    pub batchnorm: bool,
}

/// Where one layer's parameters sit in the flat parameter vector.
#[derive(Clone, Debug)]
pub(crate) struct Layer {
    pub inputs: usize,
    pub outputs: usize,
    /// outputs × inputs, row-major (PyTorch's `weight`).
    pub w: usize,
    pub b: usize,
    /// BatchNorm's γ and β (hidden layers with batch normalisation only).
    pub bn: Option<(usize, usize)>,
}

impl Layer {
    /// The weight in a parameter vector laid out as `Network::params` (of any element type).
    pub(crate) fn weight<'a, T>(&self, params: &'a [T]) -> &'a [T] {
        &params[self.w..self.w + self.outputs * self.inputs]
    }

    pub(crate) fn bias<'a, T>(&self, params: &'a [T]) -> &'a [T] {
        &params[self.b..self.b + self.outputs]
    }
}

/// A multilayer perceptron: `hidden.len()` blocks of Linear → [BatchNorm1d] → activation,
/// then a Linear output layer (AutoMPC's `ForwardNet`). All trainable parameters live in one
/// flat vector so the optimiser is a single loop.
#[derive(Clone, Debug)]
pub struct Network {
    pub(crate) arch: Architecture,
    /// Hidden layers, then the output layer.
    pub(crate) layers: Vec<Layer>,
    pub(crate) params: Vec<f64>,
    /// Per hidden layer (batch normalisation only).
    pub(crate) running_mean: Vec<Vec<f64>>,
    pub(crate) running_var: Vec<Vec<f64>>,
}

impl Network {
    /// Parameters laid out, all zero (BatchNorm γ one), running statistics at (0, 1).
    fn zeroed(arch: &Architecture) -> Network {
        let mut layers = Vec::new();
        let mut size = 0;
        let mut inputs = arch.inputs;
        let sizes = arch.hidden.iter().copied().chain([arch.outputs]);
        for (l, outputs) in sizes.enumerate() {
            let hidden = l < arch.hidden.len();
            let w = size;
            let b = w + outputs * inputs;
            size = b + outputs;
            let bn = (hidden && arch.batchnorm).then(|| {
                size += 2 * outputs;
                (b + outputs, b + 2 * outputs)
            });
            layers.push(Layer {
                inputs,
                outputs,
                w,
                b,
                bn,
            });
            inputs = outputs;
        }
        let mut params = vec![0.0; size];
        for layer in &layers {
            if let Some((gamma, _)) = layer.bn {
                params[gamma..gamma + layer.outputs].fill(1.0);
            }
        }
        let stats = |v: f64| {
            if arch.batchnorm {
                arch.hidden.iter().map(|&h| vec![v; h]).collect()
            } else {
                Vec::new()
            }
        };
        Network {
            arch: arch.clone(),
            layers,
            params,
            running_mean: stats(0.0),
            running_var: stats(1.0),
        }
    }

    /// PyTorch's default initialisation: `nn.Linear.reset_parameters` draws the weight by
    /// `kaiming_uniform_(a=√5)`, i.e. U(−b, b) with b = gain·√(3/fan_in), gain = √(2/(1+a²)),
    /// so b = 1/√fan_in, and the bias from U(−1/√fan_in, 1/√fan_in); BatchNorm1d starts at
    /// γ = 1, β = 0, running mean 0 and variance 1.
    pub fn new(arch: &Architecture, rng: &mut mpcfolio_core::rng::Rng) -> Network {
        let mut net = Network::zeroed(arch);
        for layer in &net.layers {
            let bound = 1.0 / (layer.inputs as f64).sqrt();
            let end = layer.b + layer.outputs;
            for p in &mut net.params[layer.w..end] {
                *p = rng.random_range(-bound..bound);
            }
        }
        net
    }

    pub fn architecture(&self) -> &Architecture {
        &self.arch
    }

    pub fn parameter_count(&self) -> usize {
        self.params.len()
    }

    /// Every parameter and running statistic is finite (a diverged fit is not).
    pub fn is_finite(&self) -> bool {
        self.params
            .iter()
            .chain(self.running_mean.iter().flatten())
            .chain(self.running_var.iter().flatten())
            .all(|v| v.is_finite())
    }

    pub(crate) fn weight(&self, layer: &Layer) -> &[f64] {
        layer.weight(&self.params)
    }

    pub(crate) fn bias(&self, layer: &Layer) -> &[f64] {
        layer.bias(&self.params)
    }

    /// Eval-mode batch normalisation as an affine map per channel, as PyTorch's CPU kernel
    /// computes it: α = γ/√(running_var + ε), y = z·α + (β − running_mean·α). Writes the
    /// layer's first `outputs` entries of `scale` and `shift` (none without normalisation).
    pub(crate) fn eval_affine(&self, l: usize, scale: &mut [f64], shift: &mut [f64]) {
        let layer = &self.layers[l];
        if let Some((g, b)) = layer.bn {
            for j in 0..layer.outputs {
                let alpha = self.params[g + j] / (self.running_var[l][j] + BN_EPS).sqrt();
                scale[j] = alpha;
                shift[j] = self.params[b + j] - self.running_mean[l][j] * alpha;
            }
        }
    }

    /// Eval-mode forward pass of `rows` inputs (rows × inputs, row-major) into `out`
    /// (rows × outputs), with scratch of its own: for one-off calls (a fitted model keeps an
    /// `Inference` and a workspace instead).
    pub fn predict(&self, x: &[f64], rows: usize, out: &mut [f64]) {
        let inference = Inference::new(self);
        let mut work = vec![0.0; inference.workspace_len(rows)];
        inference.predict(self, x, rows, out, &mut work);
    }

    pub fn to_json(&self) -> serde_json::Value {
        let layers = self
            .layers
            .iter()
            .enumerate()
            .map(|(l, layer)| {
                let bn = layer.bn.map(|(g, b)| SavedNorm {
                    weight: self.params[g..g + layer.outputs].to_vec(),
                    bias: self.params[b..b + layer.outputs].to_vec(),
                    running_mean: self.running_mean[l].clone(),
                    running_var: self.running_var[l].clone(),
                });
                SavedLayer {
                    weight: self.weight(layer).to_vec(),
                    bias: self.bias(layer).to_vec(),
                    batchnorm: bn,
                }
            })
            .collect();
        serde_json::to_value(Saved {
            architecture: self.arch.clone(),
            layers,
        })
        .expect("network parameters serialise")
    }

    pub fn from_json(value: &serde_json::Value) -> Result<Network, String> {
        let saved = Saved::deserialize(value).map_err(|e| e.to_string())?;
        let mut net = Network::zeroed(&saved.architecture);
        if saved.layers.len() != net.layers.len() {
            return Err(format!(
                "{} layers saved, the architecture has {}",
                saved.layers.len(),
                net.layers.len()
            ));
        }
        let check = |what: &str, l: usize, got: usize, want: usize| {
            if got == want {
                Ok(())
            } else {
                Err(format!("layer {l} {what}: {got} values, expected {want}"))
            }
        };
        for (l, saved) in saved.layers.iter().enumerate() {
            let layer = net.layers[l].clone();
            let h = layer.outputs;
            check("weight", l, saved.weight.len(), h * layer.inputs)?;
            check("bias", l, saved.bias.len(), h)?;
            net.params[layer.w..layer.b].copy_from_slice(&saved.weight);
            net.params[layer.b..layer.b + h].copy_from_slice(&saved.bias);
            match (layer.bn, &saved.batchnorm) {
                (Some((g, b)), Some(bn)) => {
                    check("batchnorm weight", l, bn.weight.len(), h)?;
                    check("batchnorm bias", l, bn.bias.len(), h)?;
                    check("running mean", l, bn.running_mean.len(), h)?;
                    check("running var", l, bn.running_var.len(), h)?;
                    net.params[g..g + h].copy_from_slice(&bn.weight);
                    net.params[b..b + h].copy_from_slice(&bn.bias);
                    net.running_mean[l].clone_from(&bn.running_mean);
                    net.running_var[l].clone_from(&bn.running_var);
                }
                (None, None) => {}
                _ => return Err(format!("layer {l}: batch normalisation does not match")),
            }
        }
        Ok(net)
    }
}

/// The saved form mirrors PyTorch's `state_dict`: weights are outputs × inputs, row-major.
#[derive(Serialize, Deserialize)]
struct Saved {
    architecture: Architecture,
    layers: Vec<SavedLayer>,
}

#[derive(Serialize, Deserialize)]
struct SavedLayer {
    weight: Vec<f64>,
    bias: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    batchnorm: Option<SavedNorm>,
}

#[derive(Serialize, Deserialize)]
struct SavedNorm {
    weight: Vec<f64>,
    bias: Vec<f64>,
    running_mean: Vec<f64>,
    running_var: Vec<f64>,
}
