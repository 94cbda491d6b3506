//! The MLP and ARMLP model classes (AutoMPC's `MLP`, and its autoregressive variant).
//!
//! Both learn the state change: the network maps standardised inputs [s, u] to the
//! standardised Δx = x_{t+1} − x_t, and the model predicts x_t + Δx. The MLP's model state is
//! the observation (s = x_t); ARMLP's is `common::history_state`, the k latest states and the
//! k−1 controls before u_t, so it predicts x_{t+1} from that history and u_t. Training is
//! `nn::train` with the reference's fixed settings (200 epochs, batch 64, Adam, SmoothL1,
//! single precision).

use crate::common::{history_state, Standardizer};
use crate::nn::{self, Activation, Architecture, Inference, Network, Precision, TrainSettings};
use mpcfolio_core::data::{Dataset, System};
use mpcfolio_core::plugin::{scratch, Model, ModelCapabilities, ModelClass, Transitions};
use mpcfolio_core::space::{ConfigSpace, FromValid, ValidConfig};
use mpcfolio_core::{rng, Error, Result};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The reference's fixed number of epochs.
pub const DEFAULT_EPOCHS: usize = 200;
/// The reference's fixed minibatch size.
pub const BATCH_SIZE: usize = 64;
/// Rows per inference pass, so a huge batch needs bounded scratch memory.
const PREDICT_CHUNK: usize = 256;

pub fn classes() -> Vec<Arc<dyn ModelClass>> {
    vec![Arc::new(MlpClass::mlp()), Arc::new(MlpClass::armlp())]
}

/// MLP or ARMLP. The number of epochs is a fixed setting of the class, not a hyperparameter;
/// `with_epochs` shortens it for tests and benchmarks.
#[derive(Clone, Debug)]
pub struct MlpClass {
    autoregressive: bool,
    epochs: usize,
}

impl MlpClass {
    pub fn mlp() -> Self {
        MlpClass {
            autoregressive: false,
            epochs: DEFAULT_EPOCHS,
        }
    }

    pub fn armlp() -> Self {
        MlpClass {
            autoregressive: true,
            epochs: DEFAULT_EPOCHS,
        }
    }

    pub fn with_epochs(mut self, epochs: usize) -> Self {
        self.epochs = epochs;
        self
    }

    pub fn epochs(&self) -> usize {
        self.epochs
    }
}

mpcfolio_core::hyperparameters! {
    /// AutoMPC's MLP space: hidden_size_k is active iff n_hidden_layers ≥ k, through IN
    /// conditions as in the reference.
    #[derive(Clone, Debug, PartialEq)]
    pub struct MlpHyperparameters {
        n_hidden_layers: String = categorical(["1", "2", "3", "4"]).default("2"),
        hidden_size_1: usize = int(16, 256).default(128),
        hidden_size_2: Option<usize> = int(16, 256).default(128)
            if n_hidden_layers in ["2", "3", "4"],
        hidden_size_3: Option<usize> = int(16, 256).default(128) if n_hidden_layers in ["3", "4"],
        hidden_size_4: Option<usize> = int(16, 256).default(128) if n_hidden_layers in ["4"],
        nonlintype: Activation = categorical(["relu", "tanh", "sigmoid", "selu"]).default("relu"),
        lr: f64 = float(1e-5, 1.0).log().default(1e-3),
        batchnorm: bool = categorical(["false", "true"]).default("false"),
    }
}

mpcfolio_core::hyperparameters! {
    /// What ARMLP adds to the MLP's space.
    #[derive(Clone, Debug, PartialEq)]
    pub struct HistoryHyperparameters {
        /// States and controls of the last `history` steps feed the network.
        history: usize = int(1, 10).default(4),
    }
}

impl FromValid for Activation {
    fn read(config: &ValidConfig, name: &str) -> Result<Self> {
        let choice = config.choice(name)?;
        Activation::parse(choice).ok_or_else(|| {
            Error::invalid(
                "MLP configuration",
                name,
                format!("unknown nonlinearity `{choice}`"),
            )
        })
    }
}

/// The network and training settings of one checked configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct MlpConfig {
    pub hidden: Vec<usize>,
    pub activation: Activation,
    pub lr: f64,
    pub batchnorm: bool,
    /// 1 for the MLP.
    pub history: usize,
}

impl MlpConfig {
    /// The settings of a configuration that `space(autoregressive)` checked.
    pub fn from_configuration(config: &ValidConfig, autoregressive: bool) -> Result<Self> {
        let h = MlpHyperparameters::from_configuration(config)?;
        // The conditions make hidden_size_k present exactly for k ≤ n_hidden_layers.
        let hidden = [h.hidden_size_2, h.hidden_size_3, h.hidden_size_4];
        Ok(MlpConfig {
            hidden: std::iter::once(h.hidden_size_1)
                .chain(hidden.into_iter().flatten())
                .collect(),
            activation: h.nonlintype,
            lr: h.lr,
            batchnorm: h.batchnorm,
            history: if autoregressive {
                HistoryHyperparameters::from_configuration(config)?.history
            } else {
                1
            },
        })
    }
}

fn space(autoregressive: bool) -> ConfigSpace {
    let mlp = MlpHyperparameters::space();
    if !autoregressive {
        return mlp;
    }
    let mut b = mlp.to_builder();
    b.add_all(
        HistoryHyperparameters::space()
            .hyperparameters()
            .iter()
            .cloned(),
    );
    b.build().expect("the ARMLP space is valid")
}

/// The standardised training arrays of a dataset: inputs [s_t, u_t] (rows × (d+m)) and the
/// state changes Δx = x_{t+1} − x_t (rows × n), each column standardised (population
/// standard deviation, as `np.std`), with the standardisers that undo it.
pub struct TrainingData {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub rows: usize,
    pub input: Standardizer,
    pub output: Standardizer,
}

pub fn training_data(data: &Dataset, history: usize) -> Result<TrainingData> {
    let (n, m) = (data.system().n(), data.system().m());
    let d = state_dim(n, m, history);
    let pairs = Transitions::new(data, history)?;
    let rows = pairs.index.len();
    let trajs = data.trajectories();
    let mut inputs = DMatrix::zeros(rows, d + m);
    let mut deltas = DMatrix::zeros(rows, n);
    let mut s = vec![0.0; d];
    for (r, &(i, t)) in pairs.index.iter().enumerate() {
        let traj = &trajs[i];
        history_state(traj, t, history, n, m, &mut s);
        for (j, v) in s.iter().chain(traj.control(t)).enumerate() {
            inputs[(r, j)] = *v;
        }
        for j in 0..n {
            deltas[(r, j)] = traj.state(t + 1)[j] - traj.state(t)[j];
        }
    }
    let input = Standardizer::fit(&inputs);
    let output = Standardizer::fit(&deltas);
    let standardised = |matrix: &DMatrix<f64>, st: &Standardizer| {
        let cols = matrix.ncols();
        let mut flat = vec![0.0; rows * cols];
        let mut row = vec![0.0; cols];
        for r in 0..rows {
            row.iter_mut()
                .zip(matrix.row(r).iter())
                .for_each(|(a, b)| *a = *b);
            st.apply(&row, &mut flat[r * cols..(r + 1) * cols]);
        }
        flat
    };
    Ok(TrainingData {
        x: standardised(&inputs, &input),
        y: standardised(&deltas, &output),
        rows,
        input,
        output,
    })
}

fn state_dim(n: usize, m: usize, history: usize) -> usize {
    history * n + (history - 1) * m
}

impl ModelClass for MlpClass {
    fn name(&self) -> &str {
        if self.autoregressive {
            "ARMLP"
        } else {
            "MLP"
        }
    }

    fn version(&self) -> &str {
        // 2: Adam's moments in single precision, subnormals flushed, the gemm crate's kernels
        // (results differ from 1 in the last bits: matrices of 1 and 2 are not mixed).
        // 3: training in single precision, as PyTorch trains (the saved layout is unchanged).
        "3"
    }

    fn description(&self) -> &str {
        if self.autoregressive {
            "Multilayer perceptron over a history of states and controls, predicting the state \
             change (AutoMPC's ARMLP)"
        } else {
            "Multilayer perceptron predicting the state change from the state and control \
             (AutoMPC's MLP)"
        }
    }

    fn space(&self) -> ConfigSpace {
        space(self.autoregressive)
    }

    fn capabilities(&self) -> ModelCapabilities {
        ModelCapabilities {
            analytic_jacobians: true,
            linear: false,
            history: self.autoregressive,
        }
    }

    fn fit(&self, train: &Dataset, config: &ValidConfig, seed: u64) -> Result<Box<dyn Model>> {
        let cfg = MlpConfig::from_configuration(config, self.autoregressive)?;
        let data = training_data(train, cfg.history)?;
        let failed = |message: &str| Error::invalid(self.name(), "training", message);
        if cfg.batchnorm && data.rows < 2 {
            return Err(failed("batch normalisation needs at least two transitions"));
        }
        let system = train.system().clone();
        let arch = Architecture {
            inputs: data.input.mean.len(),
            hidden: cfg.hidden.clone(),
            outputs: system.n(),
            activation: cfg.activation,
            batchnorm: cfg.batchnorm,
        };
        let mut rng = rng::seeded(seed);
        let mut net = Network::new(&arch, &mut rng);
        let settings = TrainSettings {
            epochs: self.epochs,
            batch_size: BATCH_SIZE,
            lr: cfg.lr,
            precision: Precision::Single,
        };
        nn::train(&mut net, &data.x, &data.y, &settings, &mut rng);
        if !net.is_finite() {
            return Err(failed("training diverged (non-finite weights)"));
        }
        Ok(Box::new(MlpModel::new(
            system,
            cfg.history,
            data.input,
            data.output,
            net,
        )))
    }

    fn load(
        &self,
        system: &System,
        config: &ValidConfig,
        parameters: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        let cfg = MlpConfig::from_configuration(config, self.autoregressive)?;
        let invalid = |message: String| Error::invalid("MLP parameters", self.name(), message);
        let saved = Saved::deserialize(parameters).map_err(|e| invalid(e.to_string()))?;
        let net = Network::from_json(&saved.network).map_err(invalid)?;
        let (n, m) = (system.n(), system.m());
        let inputs = state_dim(n, m, cfg.history) + m;
        let arch = net.architecture();
        let expected = Architecture {
            inputs,
            hidden: cfg.hidden.clone(),
            outputs: n,
            activation: cfg.activation,
            batchnorm: cfg.batchnorm,
        };
        if saved.history != cfg.history || *arch != expected {
            return Err(invalid(format!(
                "saved network (history {}, {arch:?}) does not match the configuration \
                 (history {}, {expected:?})",
                saved.history, cfg.history
            )));
        }
        let sizes_ok = |s: &Standardizer, len: usize| s.mean.len() == len && s.scale.len() == len;
        if !sizes_ok(&saved.input, inputs) || !sizes_ok(&saved.output, n) {
            return Err(invalid("standardiser sizes do not match the system".into()));
        }
        Ok(Box::new(MlpModel::new(
            system.clone(),
            cfg.history,
            saved.input,
            saved.output,
            net,
        )))
    }
}

#[derive(Serialize, Deserialize)]
struct Saved {
    history: usize,
    input: Standardizer,
    output: Standardizer,
    network: serde_json::Value,
}

struct MlpModel {
    system: System,
    history: usize,
    n: usize,
    m: usize,
    /// The model state's length.
    d: usize,
    input: Standardizer,
    output: Standardizer,
    net: Network,
    /// What inference needs beside the network, made once.
    inference: Inference,
}

impl MlpModel {
    fn new(
        system: System,
        history: usize,
        input: Standardizer,
        output: Standardizer,
        net: Network,
    ) -> Self {
        let (n, m) = (system.n(), system.m());
        MlpModel {
            d: state_dim(n, m, history),
            system,
            history,
            n,
            m,
            input,
            output,
            inference: Inference::new(&net),
            net,
        }
    }

    /// Scratch of `chunked` beside the network's own: [s, u], its standardised rows and the
    /// network's outputs for one chunk.
    fn chunk_len(&self, rows: usize) -> usize {
        let chunk = rows.min(PREDICT_CHUNK);
        let inputs = self.d + self.m;
        inputs + chunk * (inputs + self.n)
    }

    /// `predict_with` with `forward(z, rows, y, work)` as the network: chunks of
    /// `PREDICT_CHUNK` rows, so a row's prediction never depends on the batch it came in.
    fn chunked(
        &self,
        states: &[f64],
        controls: &[f64],
        out: &mut [f64],
        work: &mut [f64],
        forward: impl Fn(&[f64], usize, &mut [f64], &mut [f64]),
    ) {
        let (n, m, d) = (self.n, self.m, self.d);
        let rows = states.len() / d;
        assert!(
            states.len() == rows * d && controls.len() == rows * m && out.len() == rows * d,
            "predict_batch: buffers are not rows × {d}, rows × {m}, rows × {d}"
        );
        let inputs = d + m;
        let chunk = rows.min(PREDICT_CHUNK);
        let (own, net_work) = work.split_at_mut(self.chunk_len(rows));
        let (raw, rest) = own.split_at_mut(inputs);
        let (z, y) = rest.split_at_mut(chunk * inputs);
        for start in (0..rows).step_by(PREDICT_CHUNK.max(1)) {
            let len = (rows - start).min(PREDICT_CHUNK);
            for r in 0..len {
                let i = start + r;
                self.standardise(
                    &states[i * d..(i + 1) * d],
                    &controls[i * m..(i + 1) * m],
                    raw,
                    &mut z[r * inputs..(r + 1) * inputs],
                );
            }
            forward(&z[..len * inputs], len, &mut y[..len * n], net_work);
            for r in 0..len {
                let i = start + r;
                self.advance(
                    &states[i * d..(i + 1) * d],
                    &controls[i * m..(i + 1) * m],
                    &y[r * n..(r + 1) * n],
                    &mut out[i * d..(i + 1) * d],
                );
            }
        }
    }

    /// The network's standardised input [s, u] into `z`.
    fn standardise(&self, s: &[f64], u: &[f64], raw: &mut [f64], z: &mut [f64]) {
        raw[..self.d].copy_from_slice(s);
        raw[self.d..].copy_from_slice(u);
        self.input.apply(raw, z);
    }

    /// The next model state from the network's standardised output `y` (= Δx standardised):
    /// x⁺ = x + Δx, then the history shifts by one row, u_t entering it.
    fn advance(&self, s: &[f64], u: &[f64], y: &[f64], next: &mut [f64]) {
        let (n, m, k) = (self.n, self.m, self.history);
        self.output.invert(y, &mut next[..n]);
        for (v, x) in next[..n].iter_mut().zip(s) {
            *v += x;
        }
        if k > 1 {
            next[n..k * n].copy_from_slice(&s[..(k - 1) * n]);
            next[k * n..k * n + m].copy_from_slice(u);
            next[k * n + m..].copy_from_slice(&s[k * n..k * n + (k - 2) * m]);
        }
    }
}

impl Model for MlpModel {
    fn system(&self) -> &System {
        &self.system
    }

    fn state_dim(&self) -> usize {
        self.d
    }

    fn history(&self) -> usize {
        self.history
    }

    fn state_at(&self, traj: &mpcfolio_core::data::Trajectory, t: usize, out: &mut [f64]) {
        history_state(traj, t, self.history, self.n, self.m, out);
    }

    fn workspace_len(&self, rows: usize) -> usize {
        self.chunk_len(rows) + self.inference.workspace_len(rows.min(PREDICT_CHUNK))
    }

    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], work: &mut [f64]) {
        let rows = states.len() / self.d;
        let work = scratch(work, self.workspace_len(rows), "MLP predict");
        self.chunked(states, controls, out, work, |z, rows, y, w| {
            self.inference.predict(&self.net, z, rows, y, w)
        });
    }

    fn predict_with_f32(
        &self,
        states: &[f64],
        controls: &[f64],
        out: &mut [f64],
        work: &mut [f64],
    ) {
        let rows = states.len() / self.d;
        let work = scratch(work, self.workspace_len(rows), "MLP predict_f32");
        self.chunked(states, controls, out, work, |z, rows, y, w| {
            self.inference.predict_f32(&self.net, z, rows, y, w)
        });
    }

    /// [s, u], its standardised form, Δx and the network's Jacobian, beside the network's own.
    fn jacobians_workspace_len(&self) -> usize {
        let inputs = self.d + self.m;
        2 * inputs + self.n * (1 + inputs) + self.inference.jacobian_workspace_len(&self.net)
    }

    fn parameters(&self) -> serde_json::Value {
        serde_json::to_value(Saved {
            history: self.history,
            input: self.input.clone(),
            output: self.output.clone(),
            network: self.net.to_json(),
        })
        .expect("MLP parameters serialise")
    }

    /// Analytic: with v = [s, u], z = (v − μ_in)/σ_in and Δx = σ_out ⊙ net(z) + μ_out,
    /// ∂Δx_i/∂v_j = σ_out,i · J_ij / σ_in,j with J the network's input Jacobian; then
    /// ∂x⁺/∂x = I + ∂Δx/∂x, and the shifted history rows are selections.
    fn jacobians_with(
        &self,
        state: &[f64],
        control: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
        work: &mut [f64],
    ) {
        let (n, m, d, k) = (self.n, self.m, self.d, self.history);
        let inputs = d + m;
        let work = scratch(work, self.jacobians_workspace_len(), "MLP jacobians");
        let (raw, rest) = work.split_at_mut(inputs);
        let (z, rest) = rest.split_at_mut(inputs);
        let (y, rest) = rest.split_at_mut(n);
        let (jac, net_work) = rest.split_at_mut(n * inputs);
        self.standardise(state, control, raw, z);
        self.inference.jacobian(&self.net, z, y, jac, net_work);
        self.advance(state, control, y, next);
        a.fill(0.0);
        b.fill(0.0);
        for i in 0..n {
            for j in 0..inputs {
                let g = self.output.scale[i] * jac[i * inputs + j] / self.input.scale[j];
                if j < d {
                    a[i * d + j] = g;
                } else {
                    b[i * m + (j - d)] = g;
                }
            }
            a[i * d + i] += 1.0;
        }
        if k > 1 {
            for r in n..k * n {
                a[r * d + (r - n)] = 1.0;
            }
            for j in 0..m {
                b[(k * n + j) * m + j] = 1.0;
            }
            for i in 0..(k - 2) * m {
                a[(k * n + m + i) * d + k * n + i] = 1.0;
            }
        }
    }
}

#[cfg(test)]
mod tests;
