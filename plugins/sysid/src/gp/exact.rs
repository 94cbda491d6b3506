//! `GP`: exact GP regression, one GP per state dimension (Rasmussen & Williams 2006, ch. 2 and
//! 5; R&W below).
//!
//! Per output, on standardised data: y = c + f + ε, f ~ GP(0, k) with the configured kernel
//! (ARD lengthscales; see `kernel`), ε ~ N(0, σ_n²) with σ_n² = exp(θ_n) + 1e-4, GPyTorch's
//! default noise floor. The floor matters on noise-free simulator data: at 1e-6 the fitted
//! weights α grow until rounding makes the posterior mean visibly rough at the scale of a
//! finite-difference step (the conformance check's Jacobians then disagree by ~1e-3).
//!
//! The hyperparameters θ = (log kernel parameters, log noise, c) maximise the log marginal
//! likelihood (R&W eq. 2.30)
//!   log p(y | θ) = −½ rᵀ K_y⁻¹ r − ½ log |K_y| − (N/2) log 2π,  r = y − c, K_y = K + σ_n² I,
//! with its analytic gradient (R&W eq. 5.9) ∂/∂θ_p = ½ tr((ααᵀ − K_y⁻¹) ∂K_y/∂θ_p), α = K_y⁻¹ r,
//! and ∂/∂c = 1ᵀα. The optimiser is box-bounded L-BFGS (`lbfgs`): each of three starting
//! values (`starts`) gets `PROBE_EVALUATIONS` evaluations on an evenly spaced subset of at
//! most `PROBE_ROWS` rows (cheap: the cost is cubic in the rows), then the best point
//! continues on all rows for at most `FIT_EVALUATIONS` evaluations (fewer once it stalls,
//! see `TOLERANCE`).
//!
//! Prediction is the posterior mean c + k(z, X) α (R&W eq. 2.25, with the constant mean).
//! Exact GPs cost O(N³) time and O(N²) memory, so fitting refuses more than `MAX_ROWS`
//! training rows; ApproximateGP handles more data.

use super::kernel::{Kernel, KernelKind};
use super::lbfgs::{self, Objective};
use super::linalg::{
    cholesky_in_place, inverse_lower_into, solve_lower, solve_lower_transpose,
    spd_inverse_lower_into,
};
use super::{GpModel, KernelMean, Training};
use crate::common::Pairs;
use mpcfolio_core::data::{Dataset, System};
use mpcfolio_core::plugin::{Model, ModelCapabilities, ModelClass};
use mpcfolio_core::space::{ConfigSpace, ValidConfig};
use mpcfolio_core::{Error, Result};
use nalgebra::DMatrix;
use serde_json::json;

/// The largest training set the exact GP accepts: at N = 2000 one evaluation with gradient
/// takes about 0.35 s and the cart-pole fit (4 state dimensions) about 40 s.
pub const MAX_ROWS: usize = 2000;
/// Marginal-likelihood evaluations (Cholesky factorisations) on all rows per state dimension.
pub const FIT_EVALUATIONS: usize = 50;
/// Evaluations each starting value gets, on at most `PROBE_ROWS` rows, before the best
/// one continues.
const PROBE_EVALUATIONS: usize = 10;
const PROBE_ROWS: usize = 300;
/// Stop when five accepted steps together raise log p(y | θ)/N by less than this, relative
/// to 1 + |log p(y | θ)/N| (at N = 1000 about 0.004 in log p: no visible change in the mean).
const TOLERANCE: f64 = 1e-6;
const NOISE_FLOOR: f64 = 1e-4;

pub struct ExactGp;

mpcfolio_core::hyperparameters! {
    /// The exact GP's hyperparameters: its kernel.
    #[derive(Clone, Debug, PartialEq)]
    pub struct ExactGpHyperparameters {
        kernel: String = categorical(KernelKind::ALL.map(KernelKind::name)).default("rbf"),
    }
}

impl ModelClass for ExactGp {
    fn name(&self) -> &str {
        "GP"
    }

    fn version(&self) -> &str {
        "1"
    }

    fn description(&self) -> &str {
        "Exact Gaussian-process regression of the standardised state change, one GP per state \
         dimension, with a choice of kernel (ARD), output scale, Gaussian noise and constant \
         mean fitted by maximising the log marginal likelihood (L-BFGS, analytic gradients); \
         predicts the posterior mean. At most 2000 training rows."
    }

    fn space(&self) -> ConfigSpace {
        ExactGpHyperparameters::space()
    }

    fn capabilities(&self) -> ModelCapabilities {
        ModelCapabilities {
            analytic_jacobians: true,
            linear: false,
            history: false,
        }
    }

    fn fit(&self, train: &Dataset, config: &ValidConfig, _seed: u64) -> Result<Box<dyn Model>> {
        let kind = KernelKind::parse(&ExactGpHyperparameters::from_configuration(config)?.kernel)?;
        let pairs = Pairs::new(train)?;
        let rows = pairs.x.nrows();
        if rows > MAX_ROWS {
            return Err(Error::invalid(
                "GP",
                "training data",
                format!(
                    "{rows} training rows exceed the exact GP's limit of {MAX_ROWS} (its fit \
                     costs O(N³) time and O(N²) memory); ApproximateGP handles more data"
                ),
            ));
        }
        let data = Training::new(&pairs);
        let mut means = Vec::new();
        let (mut mll, mut noise, mut evaluations) = (Vec::new(), Vec::new(), Vec::new());
        for y in &data.y {
            let fit = fit_output(kind, &data.z, data.dim, y)?;
            mll.push(fit.log_marginal_likelihood);
            noise.push(fit.noise);
            evaluations.push(fit.evaluations);
            means.push(KernelMean {
                kernel: fit.kernel,
                constant: fit.constant,
                weights: fit.weights,
                centres: 0,
            });
        }
        Ok(Box::new(GpModel {
            system: train.system().clone(),
            class: "GP",
            inputs: data.inputs,
            outputs: data.outputs,
            centres: vec![data.z],
            means,
            diagnostics: json!({
                "log_marginal_likelihood": mll,
                "noise": noise,
                "evaluations": evaluations,
            }),
        }))
    }

    fn load(
        &self,
        system: &System,
        _config: &ValidConfig,
        parameters: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        Ok(Box::new(GpModel::load("GP", system, parameters)?))
    }
}

/// One output's fit.
pub(super) struct OutputFit {
    pub kernel: Kernel,
    pub constant: f64,
    pub noise: f64,
    /// α = K_y⁻¹ (y − c).
    pub weights: Vec<f64>,
    pub log_marginal_likelihood: f64,
    /// log p(y | θ) at the start of the final L-BFGS run and after each accepted step.
    #[allow(dead_code)] // read by the tests
    pub trace: Vec<f64>,
    pub evaluations: usize,
}

pub(super) fn fit_output(kind: KernelKind, z: &[f64], dim: usize, y: &[f64]) -> Result<OutputFit> {
    let rows = y.len();
    let stride = rows.div_ceil(PROBE_ROWS);
    let (sub_z, sub_y): (Vec<f64>, Vec<f64>) = if stride > 1 {
        let picked: Vec<usize> = (0..rows).step_by(stride).collect();
        (
            picked
                .iter()
                .flat_map(|&r| z[r * dim..(r + 1) * dim].iter().copied())
                .collect(),
            picked.iter().map(|&r| y[r]).collect(),
        )
    } else {
        (z.to_vec(), y.to_vec())
    };
    let mut probe_mll = Mll::new(kind, &sub_z, dim, &sub_y);
    let (lower, upper) = probe_mll.bounds();
    let mut best: Option<lbfgs::Outcome> = None;
    for start in probe_mll.starts() {
        if let Some(out) = lbfgs::minimise(
            &mut probe_mll,
            &start,
            &lower,
            &upper,
            PROBE_EVALUATIONS,
            TOLERANCE,
        ) {
            if best.as_ref().is_none_or(|b| out.f < b.f) {
                best = Some(out);
            }
        }
    }
    let no_start = || {
        Error::invalid(
            "GP",
            "training data",
            "the kernel matrix is not positive definite at any starting value",
        )
    };
    let probe = best.ok_or_else(no_start)?;
    let mut mll = Mll::new(kind, z, dim, y);
    let out = lbfgs::minimise(
        &mut mll,
        &probe.x,
        &lower,
        &upper,
        FIT_EVALUATIONS,
        TOLERANCE,
    )
    .ok_or_else(no_start)?;
    let (kernel, noise, constant) = mll.split(&out.x);
    let factor = mll.factor(&out.x).expect("the optimum evaluated before");
    Ok(OutputFit {
        kernel,
        constant,
        noise,
        weights: factor.alpha,
        log_marginal_likelihood: factor.mll,
        trace: out.trace.iter().map(|f| -f * rows as f64).collect(),
        evaluations: out.evaluations,
    })
}

/// The negative log marginal likelihood per row, as an L-BFGS objective over
/// θ = [kernel log-parameters, log σ_n², c].
pub(super) struct Mll<'a> {
    pub kind: KernelKind,
    /// Standardised inputs, rows × dim, row-major.
    pub z: &'a [f64],
    pub dim: usize,
    pub y: &'a [f64],
    /// N × N buffers of the gradient (L⁻¹, its transpose, K_y⁻¹), reused between calls.
    scratch: [DMatrix<f64>; 3],
}

impl<'a> Mll<'a> {
    pub fn new(kind: KernelKind, z: &'a [f64], dim: usize, y: &'a [f64]) -> Self {
        let empty = || DMatrix::zeros(0, 0);
        Mll {
            kind,
            z,
            dim,
            y,
            scratch: [empty(), empty(), empty()],
        }
    }
}

pub(super) struct Factor {
    l: DMatrix<f64>,
    alpha: Vec<f64>,
    pub mll: f64,
}

impl Mll<'_> {
    pub fn n_params(&self) -> usize {
        self.kind.n_params(self.dim) + 2
    }

    fn split(&self, theta: &[f64]) -> (Kernel, f64, f64) {
        let p = self.kind.n_params(self.dim);
        (
            Kernel::from_log(self.kind, self.dim, &theta[..p]),
            theta[p].exp() + NOISE_FLOOR,
            theta[p + 1],
        )
    }

    /// Box bounds on θ: wide, only to keep the search away from overflow and singular K.
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let (d, ln) = (self.dim, f64::ln);
        let mut lower = Vec::new();
        let mut upper = Vec::new();
        let mut push = |lo: f64, hi: f64, count: usize| {
            lower.extend(std::iter::repeat_n(lo, count));
            upper.extend(std::iter::repeat_n(hi, count));
        };
        match self.kind {
            KernelKind::Linear => push(ln(1e-8), ln(1e4), d),
            kind => {
                push(ln(1e-2), ln(1e4), d);
                push(ln(1e-6), ln(1e4), 1);
                match kind {
                    KernelKind::Rq => push(ln(1e-3), ln(1e3), 1),
                    KernelKind::Periodic => push(ln(1e-1), ln(1e2), 1),
                    _ => {}
                }
            }
        }
        push(ln(1e-9), ln(10.0), 1);
        push(-10.0, 10.0, 1);
        (lower, upper)
    }

    /// Starting values in standardised units (unit output scale, zero mean): lengthscale 1
    /// with noise 0.1; √D with 1e-2; 3√D with 1e-4 (long lengthscales and little noise suit
    /// smooth, nearly noise-free dynamics). Periodic: period 4, 8, 16 (the standardised data
    /// span about 4); rational quadratic: α = 1; linear: weights 1/D.
    fn starts(&self) -> Vec<Vec<f64>> {
        let d = self.dim;
        let sd = (d as f64).sqrt();
        [(1.0, 0.1, 4.0), (sd, 1e-2, 8.0), (3.0 * sd, 1e-4, 16.0)]
            .iter()
            .map(|&(ell, noise, period)| {
                let mut theta = Vec::with_capacity(self.n_params());
                match self.kind {
                    KernelKind::Linear => {
                        theta.extend(std::iter::repeat_n((1.0 / d as f64).ln(), d))
                    }
                    kind => {
                        theta.extend(std::iter::repeat_n(f64::ln(ell), d));
                        theta.push(0.0);
                        match kind {
                            KernelKind::Rq => theta.push(0.0),
                            KernelKind::Periodic => theta.push(f64::ln(period)),
                            _ => {}
                        }
                    }
                }
                theta.push(f64::ln(noise));
                theta.push(0.0);
                theta
            })
            .collect()
    }

    /// K_y's Cholesky factor, α and log p(y | θ) (R&W eq. 2.30 via Alg. 2.1).
    pub fn factor(&self, theta: &[f64]) -> Option<Factor> {
        let (kernel, noise, c) = self.split(theta);
        let (n, d) = (self.y.len(), self.dim);
        let mut k = DMatrix::zeros(n, n);
        {
            let ks = k.as_mut_slice();
            for j in 0..n {
                let zj = &self.z[j * d..(j + 1) * d];
                for i in j..n {
                    ks[j * n + i] = kernel.eval(&self.z[i * d..(i + 1) * d], zj);
                }
                ks[j * n + j] += noise;
            }
        }
        if !cholesky_in_place(&mut k) {
            return None;
        }
        let mut alpha: Vec<f64> = self.y.iter().map(|v| v - c).collect();
        let fit: f64 = {
            solve_lower(&k, &mut alpha);
            alpha.iter().map(|v| v * v).sum()
        };
        solve_lower_transpose(&k, &mut alpha);
        let log_det: f64 = (0..n).map(|i| k[(i, i)].ln()).sum();
        let mll = -0.5 * fit - log_det - 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
        mll.is_finite().then_some(Factor { l: k, alpha, mll })
    }

    /// ∂ log p(y | θ)/∂θ (R&W eq. 5.9), from the lower triangle of W = ααᵀ − K_y⁻¹.
    pub fn gradient(&mut self, theta: &[f64], at: &Factor) -> Vec<f64> {
        let (kernel, _, _) = self.split(theta);
        let (n, d) = (self.y.len(), self.dim);
        let p = self.kind.n_params(d);
        let [l_inv, t, k_inv] = &mut self.scratch;
        inverse_lower_into(at.l.view((0, 0), (n, n)), l_inv);
        spd_inverse_lower_into(l_inv, t, k_inv);
        let ki = k_inv.as_slice();
        let alpha = &at.alpha;
        let mut grad = vec![0.0; p + 2];
        let mut gk = vec![0.0; p];
        let mut trace_w = 0.0;
        for j in 0..n {
            let zj = &self.z[j * d..(j + 1) * d];
            for i in j..n {
                let w = alpha[i] * alpha[j] - ki[j * n + i];
                // ½ tr(W ∂K) over the lower triangle: off-diagonal pairs count twice.
                let weight = if i == j {
                    trace_w += w;
                    0.5 * w
                } else {
                    w
                };
                kernel.eval_param_grad(&self.z[i * d..(i + 1) * d], zj, &mut gk);
                for (g, v) in grad[..p].iter_mut().zip(&gk) {
                    *g += weight * v;
                }
            }
        }
        grad[p] = 0.5 * trace_w * theta[p].exp();
        grad[p + 1] = alpha.iter().sum();
        grad
    }
}

impl Objective for Mll<'_> {
    type Point = Factor;

    fn value(&mut self, x: &[f64]) -> Option<(f64, Factor)> {
        let f = self.factor(x)?;
        Some((-f.mll / self.y.len() as f64, f))
    }

    fn gradient(&mut self, x: &[f64], at: &Factor) -> Vec<f64> {
        let rows = self.y.len() as f64;
        Mll::gradient(self, x, at)
            .into_iter()
            .map(|g| -g / rows)
            .collect()
    }
}
