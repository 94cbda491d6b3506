//! Covariance functions on standardised inputs, with the derivatives the fits and the
//! Jacobians need. Formulas: Rasmussen & Williams (2006), §4.2 (squared exponential eq. 4.9;
//! Matérn ν = 1/2, 3/2, 5/2 from eqs. 4.14 and 4.17; rational quadratic eq. 4.19; periodic
//! eq. 4.31 in GPyTorch's multi-dimensional form; the dot-product kernel of §4.2.2 with ARD
//! weights), all with ARD lengthscales r² = Σ_d (a_d − b_d)²/ℓ_d² (R&W eq. 5.1).

use mpcfolio_core::{Error, Result};
use serde::{Deserialize, Serialize};

/// The covariance families of the exact GP (the ApproximateGP uses `Rbf`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KernelKind {
    Rbf,
    Matern12,
    Matern32,
    Matern52,
    Rq,
    Periodic,
    Linear,
}

impl KernelKind {
    pub const ALL: [KernelKind; 7] = [
        KernelKind::Rbf,
        KernelKind::Matern12,
        KernelKind::Matern32,
        KernelKind::Matern52,
        KernelKind::Rq,
        KernelKind::Periodic,
        KernelKind::Linear,
    ];

    pub fn name(self) -> &'static str {
        match self {
            KernelKind::Rbf => "rbf",
            KernelKind::Matern12 => "matern12",
            KernelKind::Matern32 => "matern32",
            KernelKind::Matern52 => "matern52",
            KernelKind::Rq => "rq",
            KernelKind::Periodic => "periodic",
            KernelKind::Linear => "linear",
        }
    }

    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .ok_or_else(|| {
                Error::invalid(
                    "configuration",
                    "kernel",
                    format!("unknown kernel `{name}`"),
                )
            })
    }

    /// Number of (log-scale) kernel hyperparameters for `dim` inputs; see `Kernel::to_log`.
    pub fn n_params(self, dim: usize) -> usize {
        match self {
            KernelKind::Linear => dim,
            KernelKind::Rq | KernelKind::Periodic => dim + 2,
            _ => dim + 1,
        }
    }
}

/// A kernel with its hyperparameters in natural units.
///
/// Stationary kinds: k(a, b) = σ² f(r²), r² = Σ_d (a_d − b_d)²/ℓ_d². Periodic:
/// k = σ² exp(−2 Σ_d sin²(π(a_d − b_d)/p)/ℓ_d²). Linear: k = Σ_d v_d a_d b_d (the weights v_d
/// are stored in `lengthscales`; there is no separate scale, it would be redundant).
#[derive(Clone, Debug, PartialEq)]
pub struct Kernel {
    pub kind: KernelKind,
    /// ℓ_d (ARD lengthscales), or v_d for the linear kernel.
    pub lengthscales: Vec<f64>,
    /// σ² (output scale); 1 and unused for the linear kernel.
    pub variance: f64,
    /// α of the rational quadratic, the period p of the periodic kernel, else 1 (unused).
    pub shape: f64,
    /// 1/ℓ_d² (or v_d for linear), derived; kept so every path computes it the same way.
    inv: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct KernelJson {
    kind: KernelKind,
    lengthscales: Vec<f64>,
    variance: f64,
    shape: f64,
}

/// f(r²) and df/d(r²) of a unit-variance stationary kernel.
#[inline(always)]
fn profile(kind: KernelKind, r2: f64, alpha: f64) -> (f64, f64) {
    match kind {
        KernelKind::Rbf => {
            let f = (-0.5 * r2).exp();
            (f, -0.5 * f)
        }
        KernelKind::Matern12 => {
            let r = r2.sqrt();
            let f = (-r).exp();
            // At r = 0 the profile has a kink; 0 is the symmetric (central) derivative.
            (f, if r > 0.0 { -0.5 * f / r } else { 0.0 })
        }
        KernelKind::Matern32 => {
            let s = (3.0 * r2).sqrt();
            let e = (-s).exp();
            ((1.0 + s) * e, -1.5 * e)
        }
        KernelKind::Matern52 => {
            let s = (5.0 * r2).sqrt();
            let e = (-s).exp();
            ((1.0 + s + s * s / 3.0) * e, -(5.0 / 6.0) * (1.0 + s) * e)
        }
        KernelKind::Rq => {
            // ln_1p keeps b^(−α) accurate when α is large and b = 1 + r²/2α close to 1.
            let t = r2 / (2.0 * alpha);
            let f = (-alpha * t.ln_1p()).exp();
            (f, -0.5 * f / (1.0 + t))
        }
        KernelKind::Periodic | KernelKind::Linear => unreachable!("not a stationary profile"),
    }
}

impl Kernel {
    pub fn new(kind: KernelKind, lengthscales: Vec<f64>, variance: f64, shape: f64) -> Self {
        let inv = match kind {
            KernelKind::Linear => lengthscales.clone(),
            _ => lengthscales.iter().map(|l| 1.0 / (l * l)).collect(),
        };
        Kernel {
            kind,
            lengthscales,
            variance,
            shape,
            inv,
        }
    }

    /// From the log-parameter vector: [log ℓ_1..D, log σ², (log α | log p)], or
    /// [log v_1..D] for the linear kernel.
    pub fn from_log(kind: KernelKind, dim: usize, theta: &[f64]) -> Self {
        debug_assert_eq!(theta.len(), kind.n_params(dim));
        let lengthscales: Vec<f64> = theta[..dim].iter().map(|t| t.exp()).collect();
        match kind {
            KernelKind::Linear => Kernel::new(kind, lengthscales, 1.0, 1.0),
            KernelKind::Rq | KernelKind::Periodic => {
                Kernel::new(kind, lengthscales, theta[dim].exp(), theta[dim + 1].exp())
            }
            _ => Kernel::new(kind, lengthscales, theta[dim].exp(), 1.0),
        }
    }

    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(KernelJson {
            kind: self.kind,
            lengthscales: self.lengthscales.clone(),
            variance: self.variance,
            shape: self.shape,
        })
        .expect("a kernel serialises")
    }

    pub fn from_json(value: &serde_json::Value, dim: usize) -> Result<Self> {
        let k: KernelJson = serde_json::from_value(value.clone())
            .map_err(|e| Error::invalid("model parameters", "kernel", e.to_string()))?;
        if k.lengthscales.len() != dim {
            return Err(Error::invalid(
                "model parameters",
                "kernel",
                format!("{} lengthscales, expected {dim}", k.lengthscales.len()),
            ));
        }
        Ok(Kernel::new(k.kind, k.lengthscales, k.variance, k.shape))
    }

    /// k(a, b).
    #[inline]
    pub fn eval(&self, a: &[f64], b: &[f64]) -> f64 {
        match self.kind {
            KernelKind::Linear => (0..a.len()).map(|d| self.inv[d] * a[d] * b[d]).sum(),
            KernelKind::Periodic => {
                let w = std::f64::consts::PI / self.shape;
                let mut e = 0.0;
                for d in 0..a.len() {
                    let s = (w * (a[d] - b[d])).sin();
                    e += s * s * self.inv[d];
                }
                self.variance * (-2.0 * e).exp()
            }
            kind => {
                let mut r2 = 0.0;
                for d in 0..a.len() {
                    let t = a[d] - b[d];
                    r2 += t * t * self.inv[d];
                }
                self.variance * profile(kind, r2, self.shape).0
            }
        }
    }

    /// k(a, b), adding `weight`·∂k(a, b)/∂a to `grad` (the posterior mean's Jacobian).
    #[inline]
    pub fn eval_add_grad(&self, a: &[f64], b: &[f64], weight: f64, grad: &mut [f64]) -> f64 {
        match self.kind {
            KernelKind::Linear => {
                let mut k = 0.0;
                for d in 0..a.len() {
                    k += self.inv[d] * a[d] * b[d];
                    grad[d] += weight * self.inv[d] * b[d];
                }
                k
            }
            KernelKind::Periodic => {
                let w = std::f64::consts::PI / self.shape;
                let mut e = 0.0;
                for d in 0..a.len() {
                    let s = (w * (a[d] - b[d])).sin();
                    e += s * s * self.inv[d];
                }
                let k = self.variance * (-2.0 * e).exp();
                // ∂k/∂a_d = −k · (2π/(p ℓ_d²)) · sin(2π(a_d − b_d)/p).
                for d in 0..a.len() {
                    let s2 = (2.0 * w * (a[d] - b[d])).sin();
                    grad[d] -= weight * k * 2.0 * w * self.inv[d] * s2;
                }
                k
            }
            kind => {
                let mut r2 = 0.0;
                for d in 0..a.len() {
                    let t = a[d] - b[d];
                    r2 += t * t * self.inv[d];
                }
                let (f, df) = profile(kind, r2, self.shape);
                // ∂k/∂a_d = σ² f'(r²) · 2(a_d − b_d)/ℓ_d².
                let c = weight * self.variance * df * 2.0;
                for d in 0..a.len() {
                    grad[d] += c * (a[d] - b[d]) * self.inv[d];
                }
                self.variance * f
            }
        }
    }

    /// k(a, b) with ∂k/∂θ written to `grad` for the log-parameters of `from_log`.
    #[inline]
    pub fn eval_param_grad(&self, a: &[f64], b: &[f64], grad: &mut [f64]) -> f64 {
        let dim = a.len();
        match self.kind {
            KernelKind::Linear => {
                let mut k = 0.0;
                for d in 0..dim {
                    let t = self.inv[d] * a[d] * b[d];
                    grad[d] = t;
                    k += t;
                }
                k
            }
            KernelKind::Periodic => {
                let w = std::f64::consts::PI / self.shape;
                let mut e = 0.0;
                for d in 0..dim {
                    let s = (w * (a[d] - b[d])).sin();
                    e += s * s * self.inv[d];
                }
                let k = self.variance * (-2.0 * e).exp();
                let mut dp = 0.0;
                for d in 0..dim {
                    let u = w * (a[d] - b[d]);
                    let s = u.sin();
                    // ∂k/∂log ℓ_d = k · 4 sin²u_d/ℓ_d².
                    grad[d] = k * 4.0 * s * s * self.inv[d];
                    // ∂E/∂log p = −Σ 2 u_d sin(2u_d)/ℓ_d², E the exponent's sum.
                    dp += 2.0 * u * (2.0 * u).sin() * self.inv[d];
                }
                grad[dim] = k;
                grad[dim + 1] = k * dp;
                k
            }
            kind => {
                let mut r2 = 0.0;
                for d in 0..dim {
                    let t = a[d] - b[d];
                    r2 += t * t * self.inv[d];
                }
                let (f, df) = profile(kind, r2, self.shape);
                let k = self.variance * f;
                // ∂r²/∂log ℓ_d = −2 (a_d − b_d)²/ℓ_d².
                let c = -2.0 * self.variance * df;
                for d in 0..dim {
                    let t = a[d] - b[d];
                    grad[d] = c * t * t * self.inv[d];
                }
                grad[dim] = k;
                if kind == KernelKind::Rq {
                    let alpha = self.shape;
                    let t = r2 / (2.0 * alpha);
                    // ∂k/∂log α = k (−α ln b + r²/(2b)), b = 1 + r²/(2α).
                    grad[dim + 1] = k * (-alpha * t.ln_1p() + r2 / (2.0 * (1.0 + t)));
                }
                k
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn theta(kind: KernelKind, dim: usize) -> Vec<f64> {
        (0..kind.n_params(dim))
            .map(|i| 0.3 * (i as f64 + 1.0).sin() - 0.1)
            .collect()
    }

    #[test]
    fn gp_kernel_derivatives_match_finite_differences() {
        let (a, b) = ([0.3, -0.7, 1.1], [-0.2, 0.4, 0.9]);
        for kind in KernelKind::ALL {
            let th = theta(kind, 3);
            let k = Kernel::from_log(kind, 3, &th);
            let mut g = vec![0.0; th.len()];
            let v = k.eval_param_grad(&a, &b, &mut g);
            assert!((v - k.eval(&a, &b)).abs() < 1e-15);
            for p in 0..th.len() {
                let h = 1e-6;
                let mut tp = th.clone();
                tp[p] += h;
                let mut tm = th.clone();
                tm[p] -= h;
                let fd = (Kernel::from_log(kind, 3, &tp).eval(&a, &b)
                    - Kernel::from_log(kind, 3, &tm).eval(&a, &b))
                    / (2.0 * h);
                assert!((fd - g[p]).abs() < 1e-7, "{kind:?} θ{p}: {} vs {fd}", g[p]);
            }
            let mut gx = vec![0.0; 3];
            let v2 = k.eval_add_grad(&a, &b, 2.0, &mut gx);
            assert_eq!(v2, k.eval(&a, &b));
            for d in 0..3 {
                let h = 1e-6;
                let (mut ap, mut am) = (a, a);
                ap[d] += h;
                am[d] -= h;
                let fd = (k.eval(&ap, &b) - k.eval(&am, &b)) / (2.0 * h);
                assert!((2.0 * fd - gx[d]).abs() < 1e-7, "{kind:?} x{d}");
            }
        }
    }
}
