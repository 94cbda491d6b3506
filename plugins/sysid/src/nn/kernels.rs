//! The elementwise passes of training and inference: bias and activation, batch
//! normalisation, activation derivatives, column sums and the Adam update.
//!
//! Each pass is written branch-free over slices so the compiler vectorises it, and compiled
//! twice by `multiversioned!`: for the baseline target and with AVX2, chosen at run time. Both
//! builds do the same operations in the same order, and Rust never fuses a·b + c into an FMA
//! on its own, so they round identically: the choice changes speed, never results. Each is
//! generic over the element type (`Scalar`: f32 for training, f64 for inference).

use super::net::{Activation, BN_EPS};
use super::scalar::{relu, selu, sigmoid, tanh, Scalar, SELU_ALPHA, SELU_SCALE};

/// One activation over every entry of `z` after z ← z·scale + shift (per column) when
/// `affine` is given, after z ← z + bias otherwise; `bias` and `affine` have one entry per
/// column. Dispatches once per call so each arm is its own vectorised loop.
#[inline(always)]
fn affine_map<T: Scalar>(
    z: &mut [T],
    bias: &[T],
    affine: Option<(&[T], &[T])>,
    f: impl Fn(T) -> T,
) {
    let h = bias.len();
    for row in z.chunks_exact_mut(h) {
        match affine {
            None => row.iter_mut().zip(bias).for_each(|(v, &b)| *v = f(*v + b)),
            Some((scale, shift)) => {
                for (((v, &b), &a), &s) in row.iter_mut().zip(bias).zip(scale).zip(shift) {
                    *v = f((*v + b) * a + s);
                }
            }
        }
    }
}

multiversioned! {
    /// z ← f(z + b), or f((z + b)·scale + shift) with an eval-mode batch normalisation.
    pub(crate) fn bias_activation<T: Scalar>(
        z: &mut [T],
        bias: &[T],
        affine: Option<(&[T], &[T])>,
        activation: Activation,
    ) {
        match activation {
            Activation::Relu => affine_map(z, bias, affine, relu),
            Activation::Tanh => affine_map(z, bias, affine, tanh),
            Activation::Sigmoid => affine_map(z, bias, affine, sigmoid),
            Activation::Selu => affine_map(z, bias, affine, selu),
        }
    }
}

multiversioned! {
    /// z ← z + b (the output layer).
    pub(crate) fn add_bias<T: Scalar>(z: &mut [T], bias: &[T]) {
        for row in z.chunks_exact_mut(bias.len()) {
            row.iter_mut().zip(bias).for_each(|(v, &b)| *v += b);
        }
    }
}

multiversioned! {
    /// out[j] = Σ_rows data[row][j] for a row-major matrix with out.len() columns.
    pub(crate) fn column_sums<T: Scalar>(data: &[T], out: &mut [T]) {
        out.fill(T::ZERO);
        let cols = out.len();
        for row in data.chunks_exact(cols) {
            out.iter_mut().zip(row).for_each(|(s, &v)| *s += v);
        }
    }
}

multiversioned! {
    /// g ← g ⊙ f′, with f′ in terms of the activation's output a (as PyTorch's backward for
    /// relu, tanh and sigmoid): relu 1[a>0], tanh 1−a², sigmoid a(1−a), selu λ if a>0 else
    /// a+λα (= λα·eˣ).
    pub(crate) fn activation_backward<T: Scalar>(a: &[T], g: &mut [T], activation: Activation) {
        let pairs = g.iter_mut().zip(a);
        let (zero, one) = (T::ZERO, T::ONE);
        match activation {
            Activation::Relu => pairs.for_each(|(g, &a)| *g = if a > zero { *g } else { zero }),
            Activation::Tanh => pairs.for_each(|(g, &a)| *g *= one - a * a),
            Activation::Sigmoid => pairs.for_each(|(g, &a)| *g *= a * (one - a)),
            Activation::Selu => {
                let (scale, scale_alpha) = (T::of(SELU_SCALE), T::of(SELU_SCALE * SELU_ALPHA));
                pairs.for_each(|(g, &a)| {
                    let slope = a + scale_alpha;
                    *g *= if a > zero { scale } else { slope }
                })
            }
        }
    }
}

/// Per-column statistics of one batch-normalised layer (training mode).
pub(crate) struct BatchStats<'a, T> {
    pub mean: &'a mut [T],
    /// The biased batch variance (what normalises; the running average takes the unbiased).
    pub var: &'a mut [T],
    pub invstd: &'a mut [T],
}

multiversioned! {
    /// BatchNorm1d in training mode (Ioffe & Szegedy 2015; torch.nn.BatchNorm1d): μ and the
    /// biased σ² over the batch, x̂ = (z − μ)/√(σ² + ε) left in `z`, and
    /// act = f(γ·x̂ + β), all for z = input·Wᵀ + b.
    pub(crate) fn batchnorm_forward<T: Scalar>(
        z: &mut [T],
        bias: &[T],
        stats: BatchStats<T>,
        gamma: &[T],
        beta: &[T],
        act: &mut [T],
        activation: Activation,
    ) {
        let h = bias.len();
        let rows = T::of((z.len() / h) as f64);
        let BatchStats { mean, var, invstd } = stats;
        mean.fill(T::ZERO);
        for row in z.chunks_exact_mut(h) {
            for ((v, &b), m) in row.iter_mut().zip(bias).zip(mean.iter_mut()) {
                *v += b;
                *m += *v;
            }
        }
        mean.iter_mut().for_each(|m| *m /= rows);
        var.fill(T::ZERO);
        for row in z.chunks_exact(h) {
            for ((s, &v), &m) in var.iter_mut().zip(row).zip(mean.iter()) {
                *s += (v - m) * (v - m);
            }
        }
        let eps = T::of(BN_EPS);
        for (s, i) in var.iter_mut().zip(invstd.iter_mut()) {
            *s /= rows;
            *i = T::ONE / (*s + eps).sqrt();
        }
        let (mean, invstd) = (&*mean, &*invstd);
        match activation {
            Activation::Relu => normalise(z, act, mean, invstd, gamma, beta, relu),
            Activation::Tanh => normalise(z, act, mean, invstd, gamma, beta, tanh),
            Activation::Sigmoid => normalise(z, act, mean, invstd, gamma, beta, sigmoid),
            Activation::Selu => normalise(z, act, mean, invstd, gamma, beta, selu),
        }
    }
}

/// z ← x̂ = (z − μ)·(1/σ); act ← f(γ·x̂ + β).
#[inline(always)]
fn normalise<T: Scalar>(
    z: &mut [T],
    act: &mut [T],
    mean: &[T],
    invstd: &[T],
    gamma: &[T],
    beta: &[T],
    f: impl Fn(T) -> T,
) {
    let h = mean.len();
    for (zrow, arow) in z.chunks_exact_mut(h).zip(act.chunks_exact_mut(h)) {
        for (((((v, a), &m), &i), &g), &b) in zrow
            .iter_mut()
            .zip(arow.iter_mut())
            .zip(mean)
            .zip(invstd)
            .zip(gamma)
            .zip(beta)
        {
            *v = (*v - m) * i;
            *a = f(*v * g + b);
        }
    }
}

multiversioned! {
    /// BatchNorm1d's backward pass: dγ = Σ dy·x̂, dβ = Σ dy and
    /// dz = γ/σ · (dy − dβ/B − x̂·dγ/B), in place of dy.
    pub(crate) fn batchnorm_backward<T: Scalar>(
        dy: &mut [T],
        xhat: &[T],
        gamma: &[T],
        invstd: &[T],
        dgamma: &mut [T],
        dbeta: &mut [T],
    ) {
        let h = gamma.len();
        let inv_rows = T::ONE / T::of((dy.len() / h) as f64);
        dgamma.fill(T::ZERO);
        dbeta.fill(T::ZERO);
        for (drow, xrow) in dy.chunks_exact(h).zip(xhat.chunks_exact(h)) {
            for (((dg, db), &d), &x) in dgamma.iter_mut().zip(dbeta.iter_mut()).zip(drow).zip(xrow) {
                *dg += d * x;
                *db += d;
            }
        }
        for (drow, xrow) in dy.chunks_exact_mut(h).zip(xhat.chunks_exact(h)) {
            for (((((d, &x), &g), &i), &dg), &db) in drow
                .iter_mut()
                .zip(xrow)
                .zip(gamma)
                .zip(invstd)
                .zip(dgamma.iter())
                .zip(dbeta.iter())
            {
                *d = g * i * (*d - db * inv_rows - x * dg * inv_rows);
            }
        }
    }
}

/// Adam's hyperparameters (torch.optim.Adam defaults) and the step's bias corrections.
#[derive(Clone, Copy)]
pub(crate) struct AdamStep {
    /// 1 − β₁, β₂ and 1 − β₂, each rounded once from double (1 − β₂ taken in single
    /// precision would lose five digits to cancellation).
    pub one_minus_beta1: f32,
    pub beta2: f32,
    pub one_minus_beta2: f32,
    pub eps: f32,
    /// lr / (1 − β₁ᵗ).
    pub step: f32,
    /// 1 / √(1 − β₂ᵗ).
    pub inv_bc2_sqrt: f32,
}

multiversioned! {
    /// m ← m + (1−β₁)(g − m) (torch's lerp); v ← β₂v + (1−β₂)g²;
    /// p ← p − step · m / (√v/√(1−β₂ᵗ) + ε).
    ///
    /// The moments and the step are single precision, as PyTorch keeps them for the f32
    /// networks AutoMPC trains, whatever the parameters' type. Gradients below 1e-17 and
    /// moments below 1e-30 are flushed to 0 (what flush-to-zero hardware does): a dead unit's
    /// moments otherwise decay through the subnormal range, where every operation takes a
    /// microcode assist of ~100 cycles; this pass was a quarter of all training time. The
    /// flushed terms move a parameter by less than lr·1e-10.
    pub(crate) fn adam_update<T: Scalar>(
        params: &mut [T],
        grad: &[T],
        m: &mut [f32],
        v: &mut [f32],
        s: AdamStep,
    ) {
        let flush = T::of(1e-17);
        for (((p, &g), m), v) in params.iter_mut().zip(grad).zip(m.iter_mut()).zip(v.iter_mut()) {
            let g = if g.abs() < flush { 0.0 } else { g.to_f64() as f32 };
            let m_new = *m + (g - *m) * s.one_minus_beta1;
            let v_new = *v * s.beta2 + s.one_minus_beta2 * g * g;
            *m = if m_new.abs() < 1e-30 { 0.0 } else { m_new };
            *v = if v_new < 1e-30 { 0.0 } else { v_new };
            *p -= T::of(f64::from(s.step * *m / (v.sqrt() * s.inv_bc2_sqrt + s.eps)));
        }
    }
}
