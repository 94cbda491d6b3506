//! `ApproximateGP`: a stochastic variational GP (SVGP; Hensman, Fusi & Lawrence 2013;
//! Hensman, Matthews & Ghahramani 2015), one per state dimension, as AutoMPC's
//! ApproximateGPModel does with GPyTorch's `VariationalStrategy`.
//!
//! Per output, on standardised data: RBF kernel with ARD lengthscales and scale,
//! k(a, b) = σ² exp(−½ Σ_d (a_d − b_d)²/ℓ_d²); constant mean c; Gaussian likelihood with
//! σ_n² = exp(θ_n) + 1e-4 (GPyTorch's default noise floor). M = min(induce_count, rows)
//! inducing points Z (learned; initialised from M distinct training rows drawn with the
//! seed, the same rows for every output) carry u = f(Z) in GPyTorch's
//! whitened form u = L v, L Lᵀ = K_ZZ + 10⁻⁶ I, with q(v) = N(m, S), S = L_S L_Sᵀ (L_S lower
//! triangular, unconstrained) and prior p(v) = N(0, I). With a = L⁻¹ k_Z(x) the marginal
//! q(f(x)) is N(μ, s²), μ = c + aᵀm, s² = σ² − aᵀa + aᵀSa, and the minibatch ELBO that GPyTorch's
//! `VariationalELBO` returns is
//!   F = (1/B) Σ_{i∈batch} [−½ log 2πσ_n² − ((y_i − μ_i)² + s_i²)/(2σ_n²)] − KL(q(v) ‖ p(v))/N,
//!   KL = ½ (tr S + mᵀm − M − log |S|)
//! (the bound L₃ of Hensman et al. 2013, §3, in the whitened form of Hensman et al. 2015,
//! §3). Adam (PyTorch's defaults, the configured
//! learning rate) ascends F for `EPOCHS` passes over seeded shuffles in batches of
//! `BATCH_SIZE`, jointly in m, L_S, log ℓ, log σ², c, log σ_n² and Z, with the analytic
//! gradients of `batch_elbo` (derived there). Prediction: μ(x) = c + k_Z(x)ᵀ w, w = L⁻ᵀ m.
//!
//! Departures from the reference: the lengthscales are ARD (AutoMPC's RBF kernel has one
//! lengthscale per output); hyperparameters are log-parameterised (GPyTorch uses softplus),
//! starting from GPyTorch's initial values (ℓ = σ² = σ_n² = softplus(0) = ln 2, m = 0, L_S = I);
//! each output has its own noise (GPyTorch's multitask likelihood adds a shared one); the
//! inducing points start at random training rows rather than the first rows (which are the
//! first trajectory's first steps, all close together). At the default learning rate the
//! per-epoch ELBO oscillates (Adam overshoots once the noise has shrunk); the model is the
//! last iterate, as in the reference. Like the reference, 20 epochs are
//! few optimiser steps on small data sets (one step per epoch below 1025 rows), so there the
//! model is under-fitted; the exact `GP` suits small data.

use super::kernel::{Kernel, KernelKind};
use super::linalg::{cholesky_in_place, inverse_lower, solve_lower_transpose};
use super::{GpModel, KernelMean, Training};
use crate::common::Pairs;
use mpcfolio_core::data::{Dataset, System};
use mpcfolio_core::plugin::{Model, ModelCapabilities, ModelClass};
use mpcfolio_core::space::{ConfigSpace, ValidConfig};
use mpcfolio_core::{rng, Error, Result};
use nalgebra::{DMatrix, DVector};
use rand::seq::SliceRandom;
use serde_json::json;

/// Passes over the training data (the reference's `n_train_iters`).
pub const EPOCHS: usize = 20;
/// Minibatch size (the reference's `batch_size`).
pub const BATCH_SIZE: usize = 1024;
const NOISE_FLOOR: f64 = 1e-4;
/// Added to K_ZZ's diagonal; raised tenfold (up to 1e-2) if the factorisation fails.
const JITTER: f64 = 1e-6;

pub struct ApproximateGp;

mpcfolio_core::hyperparameters! {
    /// The approximate GP's hyperparameters (the reference's `ApproximateGP`).
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct SvgpHyperparameters {
        induce_count: usize = int(50, 200).default(100),
        learning_rate: f64 = float(1e-5, 10.0).default(0.1),
    }
}

impl ModelClass for ApproximateGp {
    fn name(&self) -> &str {
        "ApproximateGP"
    }

    fn version(&self) -> &str {
        "1"
    }

    fn description(&self) -> &str {
        "Sparse variational Gaussian process (SVGP, whitened, learned inducing points) of the \
         standardised state change, one per state dimension: ARD RBF kernel with scale, \
         constant mean, Gaussian noise; minibatch ELBO ascended by Adam (20 epochs, batch \
         1024); predicts the predictive mean."
    }

    fn space(&self) -> ConfigSpace {
        SvgpHyperparameters::space()
    }

    fn capabilities(&self) -> ModelCapabilities {
        ModelCapabilities {
            analytic_jacobians: true,
            linear: false,
            history: false,
        }
    }

    fn fit(&self, train: &Dataset, config: &ValidConfig, seed: u64) -> Result<Box<dyn Model>> {
        let h = SvgpHyperparameters::from_configuration(config)?;
        let settings = Settings {
            inducing: h.induce_count,
            learning_rate: h.learning_rate,
            epochs: EPOCHS,
            batch: BATCH_SIZE,
        };
        let pairs = Pairs::new(train)?;
        let data = Training::new(&pairs);
        let fits = fit_all(&data, &settings, seed)?;
        let elbo: Vec<f64> = fits
            .iter()
            .map(|f| f.trace.last().copied().unwrap_or(f64::NAN))
            .collect();
        let noise: Vec<f64> = fits.iter().map(|f| f.noise).collect();
        let mut centres = Vec::new();
        let mut means = Vec::new();
        for (j, fit) in fits.into_iter().enumerate() {
            centres.push(fit.inducing);
            means.push(KernelMean {
                kernel: fit.kernel,
                constant: fit.constant,
                weights: fit.weights,
                centres: j,
            });
        }
        Ok(Box::new(GpModel {
            system: train.system().clone(),
            class: "ApproximateGP",
            inputs: data.inputs,
            outputs: data.outputs,
            centres,
            means,
            diagnostics: json!({ "final_epoch_elbo": elbo, "noise": noise }),
        }))
    }

    fn load(
        &self,
        system: &System,
        _config: &ValidConfig,
        parameters: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        Ok(Box::new(GpModel::load(
            "ApproximateGP",
            system,
            parameters,
        )?))
    }
}

pub(super) struct Settings {
    pub inducing: usize,
    pub learning_rate: f64,
    pub epochs: usize,
    pub batch: usize,
}

pub(super) struct OutputFit {
    pub kernel: Kernel,
    pub constant: f64,
    pub noise: f64,
    /// Row-major M × D.
    pub inducing: Vec<f64>,
    /// w = L⁻ᵀ m.
    pub weights: Vec<f64>,
    /// Mean minibatch ELBO of each epoch.
    pub trace: Vec<f64>,
}

/// Fits every output with one seeded choice of initial inducing rows and one seeded batch
/// schedule (the outputs are independent, as GPyTorch's batched model with its summed loss).
pub(super) fn fit_all(data: &Training, settings: &Settings, seed: u64) -> Result<Vec<OutputFit>> {
    let (rows, d) = (data.rows, data.dim);
    let count = settings.inducing.clamp(1, rows);
    let mut rng = rng::seeded(seed);
    let chosen = rand::seq::index::sample(&mut rng, rows, count);
    let mut init = Vec::with_capacity(count * d);
    for r in chosen.iter() {
        init.extend_from_slice(&data.z[r * d..(r + 1) * d]);
    }
    let schedule: Vec<Vec<usize>> = (0..settings.epochs)
        .map(|_| {
            let mut p: Vec<usize> = (0..rows).collect();
            p.shuffle(&mut rng);
            p
        })
        .collect();
    data.y
        .iter()
        .map(|y| fit_output(&data.z, d, y, &init, &schedule, settings))
        .collect()
}

/// Where each parameter block sits in one output's flat parameter vector θ.
#[derive(Clone, Copy, Debug)]
pub(super) struct Layout {
    pub m: usize,
    pub d: usize,
}

impl Layout {
    /// Variational mean m (M).
    pub fn mean(&self) -> std::ops::Range<usize> {
        0..self.m
    }
    /// L_S, M × M column-major; the strict upper triangle stays 0.
    pub fn chol(&self) -> std::ops::Range<usize> {
        self.m..self.m + self.m * self.m
    }
    /// log ℓ (D).
    pub fn log_ell(&self) -> std::ops::Range<usize> {
        let s = self.m + self.m * self.m;
        s..s + self.d
    }
    pub fn log_var(&self) -> usize {
        self.m + self.m * self.m + self.d
    }
    pub fn constant(&self) -> usize {
        self.log_var() + 1
    }
    pub fn log_noise(&self) -> usize {
        self.log_var() + 2
    }
    /// Z, M × D row-major.
    pub fn z(&self) -> std::ops::Range<usize> {
        let s = self.log_var() + 3;
        s..s + self.m * self.d
    }
    pub fn len(&self) -> usize {
        self.z().end
    }

    /// GPyTorch's initial state: m = 0, L_S = I, ℓ = σ² = σ_n² − floor = ln 2, c = 0.
    pub fn initial(&self, inducing: &[f64]) -> Vec<f64> {
        let mut theta = vec![0.0; self.len()];
        for a in 0..self.m {
            theta[self.chol().start + a * self.m + a] = 1.0;
        }
        let ln2 = std::f64::consts::LN_2.ln();
        theta[self.log_ell()].fill(ln2);
        theta[self.log_var()] = ln2;
        theta[self.log_noise()] = ln2;
        theta[self.z()].copy_from_slice(inducing);
        theta
    }

    /// Keeps the log-parameters finite under large learning rates.
    fn clamp(&self, theta: &mut [f64]) {
        for v in &mut theta[self.log_ell()] {
            *v = v.clamp(f64::ln(1e-3), f64::ln(1e4));
        }
        let clamp = |v: &mut f64, lo: f64, hi: f64| *v = v.clamp(lo, hi);
        clamp(&mut theta[self.log_var()], f64::ln(1e-6), f64::ln(1e6));
        clamp(&mut theta[self.log_noise()], f64::ln(1e-8), f64::ln(1e3));
        clamp(&mut theta[self.constant()], -1e3, 1e3);
    }

    fn kernel(&self, theta: &[f64]) -> Kernel {
        Kernel::new(
            KernelKind::Rbf,
            theta[self.log_ell()].iter().map(|v| v.exp()).collect(),
            theta[self.log_var()].exp(),
            1.0,
        )
    }
}

/// K_ZZ (without jitter) and the Cholesky factor of K_ZZ + jitter·I.
fn inducing_factor(
    kernel: &Kernel,
    z: &[f64],
    m: usize,
    d: usize,
) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let kzz = DMatrix::from_fn(m, m, |a, b| {
        kernel.eval(&z[a * d..(a + 1) * d], &z[b * d..(b + 1) * d])
    });
    let mut jitter = JITTER;
    while jitter <= 1e-2 {
        let mut l = kzz.clone();
        for a in 0..m {
            l[(a, a)] += jitter;
        }
        if cholesky_in_place(&mut l) {
            return Some((kzz, l));
        }
        jitter *= 10.0;
    }
    None
}

/// The minibatch ELBO F of the module docs at θ for the batch (x: B × D row-major, y: B) of a
/// data set of `total` rows, and, if asked, ∂F/∂θ (every block, laid out as θ).
///
/// Gradient (a_i the columns of A = L⁻¹K_ZX, Q = S − I, β = 1/σ_n², r_i = y_i − μ_i):
/// ∂F/∂μ_i = βr_i/B, ∂F/∂s_i² = −β/(2B) =: δ; ∂F/∂m = A ∂F/∂μ − m/N;
/// ∂F/∂L_S = tril(2δ AAᵀ L_S − (L_S − diag(1/L_S,aa))/N); ∂F/∂A = G = m (∂F/∂μ)ᵀ + 2δ QA.
/// Through A = L⁻¹K_ZX: ∂F/∂K_ZX = L⁻ᵀG and ∂F/∂L = −L⁻ᵀGAᵀ, hence with P = Lᵀ ∂F/∂L = −GAᵀ
/// = −m (A ∂F/∂μ)ᵀ − 2δ Q AAᵀ, the Cholesky adjoint (Murray 2016, "Differentiation of the
/// Cholesky decomposition", §3) ∂F/∂K_ZZ = sym(L⁻ᵀ Φ(P) L⁻¹), Φ = lower triangle with
/// halved diagonal. Finally through the RBF entries: ∂k/∂log σ² = k, ∂k/∂log ℓ_d =
/// k (a_d − b_d)²/ℓ_d², ∂k/∂a_d = −k (a_d − b_d)/ℓ_d², plus the s² term's own σ² (k(x, x) = σ²).
///
/// A itself is never formed: with w = L⁻ᵀm and R = L⁻ᵀQL⁻¹, μ_i = c + k_iᵀw,
/// s_i² = σ² + k_iᵀRk_i, ∂F/∂K_ZX = w (∂F/∂μ)ᵀ + 2δ RK_ZX and AAᵀ = L⁻¹(K_ZX K_ZXᵀ)L⁻ᵀ, so a
/// batch costs two M×M×B products (RK_ZX and K_ZX K_ZXᵀ).
#[cfg(test)]
pub(super) fn batch_elbo(
    layout: Layout,
    theta: &[f64],
    x: &[f64],
    y: &[f64],
    total: usize,
    grad: Option<&mut [f64]>,
) -> Option<f64> {
    batch_elbo_in(&mut Workspace::default(), layout, theta, x, y, total, grad)
}

/// The M × B buffers of a batch, kept between batches (allocating them each time costs
/// page faults comparable to the arithmetic).
#[derive(Default)]
pub(super) struct Workspace {
    kzx: DMatrix<f64>,
    kzx_t: DMatrix<f64>,
    rk: DMatrix<f64>,
    /// [1, X, X²] of the batch and [1, Z, Z²] (see `contract`).
    xs: DMatrix<f64>,
    zs: DMatrix<f64>,
}

impl Workspace {
    fn shape(&mut self, m: usize, b: usize) {
        if self.kzx.shape() != (m, b) {
            self.kzx = DMatrix::zeros(m, b);
            self.kzx_t = DMatrix::zeros(b, m);
            self.rk = DMatrix::zeros(m, b);
        }
    }
}

/// Adds the RBF chain rule of Σ_aj E_aj k(z_a, c_j) (E = ∂F/∂K ∘ K, M × J) to the gradients:
/// ∂/∂log σ² += ΣE, ∂/∂log ℓ_d += Σ_aj E_aj (z_ad − c_jd)²/ℓ_d², ∂/∂z_ad −= twice ·
/// Σ_j E_aj (z_ad − c_jd)/ℓ_d², expanded so that the sums over j are one product E·[1 C C²]
/// (`ones_c_c2`, J × (1 + 2D)).
fn contract(
    e: &DMatrix<f64>,
    ones_c_c2: &DMatrix<f64>,
    z: &[f64],
    inv: &[f64],
    twice: f64,
    grads: (&mut f64, &mut [f64], &mut [f64]),
) {
    let (g_var, g_ell, g_z) = grads;
    let (m, d) = (e.nrows(), inv.len());
    let sums = e * ones_c_c2;
    for a in 0..m {
        let total = sums[(a, 0)];
        *g_var += total;
        for k in 0..d {
            let (za, ec, ec2) = (z[a * d + k], sums[(a, 1 + k)], sums[(a, 1 + d + k)]);
            let first = za * total - ec;
            let second = za * za * total - 2.0 * za * ec + ec2;
            g_ell[k] += second * inv[k];
            g_z[a * d + k] -= twice * first * inv[k];
        }
    }
}

/// [1, C, C²] for rows c_j of a row-major J × D slice.
fn ones_c_c2(c: &[f64], d: usize, out: &mut DMatrix<f64>) {
    let j = c.len() / d;
    if out.shape() != (j, 1 + 2 * d) {
        *out = DMatrix::zeros(j, 1 + 2 * d);
    }
    out.column_mut(0).fill(1.0);
    for r in 0..j {
        for k in 0..d {
            let v = c[r * d + k];
            out[(r, 1 + k)] = v;
            out[(r, 1 + d + k)] = v * v;
        }
    }
}

pub(super) fn batch_elbo_in(
    ws: &mut Workspace,
    layout: Layout,
    theta: &[f64],
    x: &[f64],
    y: &[f64],
    total: usize,
    grad: Option<&mut [f64]>,
) -> Option<f64> {
    let (m, d, b) = (layout.m, layout.d, y.len());
    ws.shape(m, b);
    let z = &theta[layout.z()];
    let kernel = layout.kernel(theta);
    let var = kernel.variance;
    let c = theta[layout.constant()];
    let noise_free = theta[layout.log_noise()].exp();
    let noise = noise_free + NOISE_FLOOR;
    let (kzz, l) = inducing_factor(&kernel, z, m, d)?;
    let l_inv = inverse_lower(l.view((0, 0), (m, m)));
    let l_inv_t = l_inv.transpose();
    // K_ZX, M × B column-major: column i holds k(z_a, x_i) over a, summed in `Kernel::eval`'s
    // order but vectorised over a (Z's columns contiguous).
    let inv: Vec<f64> = kernel.lengthscales.iter().map(|l| 1.0 / (l * l)).collect();
    let z_cols = DMatrix::from_row_slice(m, d, z);
    for (i, col) in ws.kzx.as_mut_slice().chunks_exact_mut(m).enumerate() {
        col.fill(0.0);
        for (k, zk) in z_cols.as_slice().chunks_exact(m).enumerate() {
            let (xik, ik) = (x[i * d + k], inv[k]);
            for (v, za) in col.iter_mut().zip(zk) {
                let t = za - xik;
                *v += t * t * ik;
            }
        }
        for v in col.iter_mut() {
            *v = var * (-0.5 * *v).exp();
        }
    }
    let kzx = &ws.kzx;
    let ls = DMatrix::from_fn(m, m, |r, col| {
        if r >= col {
            theta[layout.chol().start + col * m + r]
        } else {
            0.0
        }
    });
    let mut q = &ls * ls.transpose();
    for a in 0..m {
        q[(a, a)] -= 1.0;
    }
    let mv = DVector::from_column_slice(&theta[layout.mean()]);
    let w = &l_inv_t * &mv;
    let rmat = &l_inv_t * &q * &l_inv;
    ws.rk.gemm(1.0, &rmat, kzx, 0.0);

    let mut residual = vec![0.0; b];
    let mut variance = vec![0.0; b];
    let mut sum = 0.0;
    let log_norm = -0.5 * (2.0 * std::f64::consts::PI * noise).ln();
    for i in 0..b {
        let (ki, rki) = (kzx.column(i), ws.rk.column(i));
        let mu = c + ki.dot(&w);
        let s2 = var + ki.dot(&rki);
        let r = y[i] - mu;
        residual[i] = r;
        variance[i] = s2;
        sum += log_norm - 0.5 * (r * r + s2) / noise;
    }
    let mut kl = ls.norm_squared() + mv.norm_squared() - m as f64;
    for a in 0..m {
        kl -= 2.0 * ls[(a, a)].abs().ln();
    }
    kl *= 0.5;
    let n = total as f64;
    let elbo = sum / b as f64 - kl / n;
    let Some(grad) = grad else {
        return Some(elbo);
    };
    grad.fill(0.0);
    let bf = b as f64;
    let dmu = DVector::from_iterator(b, residual.iter().map(|r| r / (noise * bf)));
    let delta = -0.5 / (noise * bf);
    grad[layout.constant()] = dmu.sum();
    grad[layout.log_noise()] = noise_free
        * (0..b)
            .map(|i| -0.5 / noise + 0.5 * (residual[i].powi(2) + variance[i]) / (noise * noise))
            .sum::<f64>()
        / bf;
    let adm = &l_inv * (kzx * &dmu);
    for a in 0..m {
        grad[layout.mean().start + a] = adm[a] - mv[a] / n;
    }
    kzx.transpose_to(&mut ws.kzx_t);
    let mut kk = DMatrix::zeros(m, m);
    kk.gemm(1.0, kzx, &ws.kzx_t, 0.0);
    let aat = &l_inv * kk * &l_inv_t;
    let aat_ls = &aat * &ls;
    for col in 0..m {
        for r in col..m {
            let mut g = 2.0 * delta * aat_ls[(r, col)] - ls[(r, col)] / n;
            if r == col {
                g += 1.0 / (ls[(r, r)] * n);
            }
            grad[layout.chol().start + col * m + r] = g;
        }
    }
    // P = −m (A ∂F/∂μ)ᵀ − 2δ Q AAᵀ, Φ(P), ∂F/∂K_ZZ = sym(L⁻ᵀ Φ(P) L⁻¹).
    let mut p = &q * &aat;
    p *= -2.0 * delta;
    p.ger(-1.0, &mv, &adm, 1.0);
    for col in 0..m {
        p[(col, col)] *= 0.5;
        for r in 0..col {
            p[(r, col)] = 0.0;
        }
    }
    let cmat = &l_inv_t * &p * &l_inv;
    let kbar_zz = (&cmat + cmat.transpose()) * 0.5;
    // ∂F/∂K_ZX = w ∂F/∂μᵀ + 2δ RK_ZX, then E = ∂F/∂K_ZX ∘ K_ZX, all in rk's storage.
    let e_zx = &mut ws.rk;
    *e_zx *= 2.0 * delta;
    e_zx.ger(1.0, &w, &dmu, 1.0);
    e_zx.component_mul_assign(kzx);
    ones_c_c2(x, d, &mut ws.xs);
    ones_c_c2(z, d, &mut ws.zs);
    let mut g_var = var * bf * delta;
    let mut g_ell = vec![0.0; d];
    let g_z = &mut grad[layout.z()];
    contract(e_zx, &ws.xs, z, &inv, 1.0, (&mut g_var, &mut g_ell, g_z));
    let e_zz = kbar_zz.component_mul(&kzz);
    contract(&e_zz, &ws.zs, z, &inv, 2.0, (&mut g_var, &mut g_ell, g_z));
    grad[layout.log_var()] = g_var;
    grad[layout.log_ell()].copy_from_slice(&g_ell);
    Some(elbo)
}

/// Adam (Kingma & Ba 2015) with PyTorch's defaults, ascending.
struct Adam {
    first: Vec<f64>,
    second: Vec<f64>,
    steps: i32,
}

impl Adam {
    fn step(&mut self, theta: &mut [f64], grad: &[f64], lr: f64) {
        const B1: f64 = 0.9;
        const B2: f64 = 0.999;
        self.steps += 1;
        let c1 = 1.0 - B1.powi(self.steps);
        let c2 = 1.0 - B2.powi(self.steps);
        for i in 0..theta.len() {
            self.first[i] = B1 * self.first[i] + (1.0 - B1) * grad[i];
            self.second[i] = B2 * self.second[i] + (1.0 - B2) * grad[i] * grad[i];
            theta[i] += lr * (self.first[i] / c1) / ((self.second[i] / c2).sqrt() + 1e-8);
        }
    }
}

fn fit_output(
    z: &[f64],
    d: usize,
    y: &[f64],
    init: &[f64],
    schedule: &[Vec<usize>],
    settings: &Settings,
) -> Result<OutputFit> {
    let layout = Layout {
        m: init.len() / d,
        d,
    };
    let rows = y.len();
    let mut theta = layout.initial(init);
    let mut adam = Adam {
        first: vec![0.0; theta.len()],
        second: vec![0.0; theta.len()],
        steps: 0,
    };
    let mut grad = vec![0.0; theta.len()];
    let mut ws = Workspace::default();
    let batch = settings.batch.max(1).min(rows);
    let mut xb = vec![0.0; batch * d];
    let mut yb = vec![0.0; batch];
    let mut trace = Vec::with_capacity(schedule.len());
    let diverged = |epoch: usize| {
        Error::invalid(
            "ApproximateGP",
            "learning_rate",
            format!(
                "training diverged in epoch {} (non-finite ELBO or a singular inducing \
                 covariance) at learning_rate {}; a smaller learning rate may help",
                epoch + 1,
                settings.learning_rate
            ),
        )
    };
    for (epoch, order) in schedule.iter().enumerate() {
        let mut sum = 0.0;
        let mut count = 0;
        for chunk in order.chunks(batch) {
            for (k, &r) in chunk.iter().enumerate() {
                xb[k * d..(k + 1) * d].copy_from_slice(&z[r * d..(r + 1) * d]);
                yb[k] = y[r];
            }
            let size = chunk.len();
            let f = batch_elbo_in(
                &mut ws,
                layout,
                &theta,
                &xb[..size * d],
                &yb[..size],
                rows,
                Some(&mut grad),
            )
            .ok_or_else(|| diverged(epoch))?;
            if !f.is_finite() || grad.iter().any(|g| !g.is_finite()) {
                return Err(diverged(epoch));
            }
            adam.step(&mut theta, &grad, settings.learning_rate);
            layout.clamp(&mut theta);
            sum += f;
            count += 1;
        }
        trace.push(sum / count as f64);
    }
    let kernel = layout.kernel(&theta);
    let zf = theta[layout.z()].to_vec();
    let (_, l) = inducing_factor(&kernel, &zf, layout.m, d)
        .ok_or_else(|| diverged(schedule.len().saturating_sub(1)))?;
    let mut weights = theta[layout.mean()].to_vec();
    solve_lower_transpose(&l, &mut weights);
    if weights.iter().any(|w| !w.is_finite()) {
        return Err(diverged(schedule.len().saturating_sub(1)));
    }
    Ok(OutputFit {
        kernel,
        constant: theta[layout.constant()],
        noise: theta[layout.log_noise()].exp() + NOISE_FLOOR,
        inducing: zf,
        weights,
        trace,
    })
}
