//! The elementwise passes of training and inference: bias and activation, batch
//! normalisation, activation derivatives, column sums and the Adam update.
//!
//! Each pass is written branch-free over slices so the compiler vectorises it, and compiled
//! twice by `multiversioned!`: for the baseline target and with AVX2, chosen at run time. Both
//! builds do the same operations in the same order, and Rust never fuses a·b + c into an FMA
//! on its own, so they round identically: the choice changes speed, never results. The
//! exponential is our own (below) because libm's `exp`/`tanh` are scalar calls that would
//! otherwise cost more than the matrix products of a tanh network.

use super::net::{Activation, BN_EPS};

// SELU's constants (Klambauer et al. 2017; torch.nn.SELU).
pub(crate) const SELU_ALPHA: f64 = 1.673_263_242_354_377_3;
pub(crate) const SELU_SCALE: f64 = 1.050_700_987_355_480_5;

/// 1.5·2⁵²: adding it to |v| < 2⁵¹ rounds v to an integer held in the low mantissa bits.
const SHIFTER: f64 = 6_755_399_441_055_744.0;
const LOG2E: f64 = std::f64::consts::LOG2_E;
/// ln 2 split so that k·LN2_HI is exact for |k| < 2¹¹ (Cody–Waite; fdlibm's constants).
const LN2_HI: f64 = 6.931_471_803_691_238e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
/// 1/n! for n = 2..=13, the Taylor coefficients of expm1 after the linear term.
const INV_FACT: [f64; 12] = [
    1.0 / 2.0,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5040.0,
    1.0 / 40320.0,
    1.0 / 362_880.0,
    1.0 / 3_628_800.0,
    1.0 / 39_916_800.0,
    1.0 / 479_001_600.0,
    1.0 / 6_227_020_800.0,
];

#[inline(always)]
fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    let x = if x < lo { lo } else { x };
    if x > hi {
        hi
    } else {
        x
    }
}

/// (2ᵏ, expm1(r)) with x = k·ln 2 + r, |r| ≤ ½ln 2, for x clamped to [−700, 700] (beyond
/// which every use here has saturated). expm1(r) is its Taylor series to r¹³: the
/// truncation error is below 4e-18 relative on |r| ≤ 0.35.
#[inline(always)]
fn exp_parts(x: f64) -> (f64, f64) {
    let x = clamp(x, -700.0, 700.0);
    let t = x * LOG2E + SHIFTER;
    let k = t - SHIFTER;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // t = SHIFTER + k exactly, so the bit patterns differ by k; 2ᵏ from its exponent field.
    let kbits = t.to_bits().wrapping_sub(SHIFTER.to_bits());
    let scale = f64::from_bits(kbits.wrapping_add(1023) << 52);
    let mut q = INV_FACT[11];
    for c in INV_FACT[..11].iter().rev() {
        q = q * r + c;
    }
    (scale, r + r * r * q)
}

/// eˣ (a few ulp; 0 below e⁻⁷⁰⁰ and e⁷⁰⁰ above 700).
#[inline(always)]
pub(crate) fn exp(x: f64) -> f64 {
    let (scale, p) = exp_parts(x);
    scale + scale * p
}

/// eˣ − 1 without cancellation near 0: 2ᵏ·expm1(r) + (2ᵏ − 1).
#[inline(always)]
pub(crate) fn expm1(x: f64) -> f64 {
    let (scale, p) = exp_parts(x);
    (scale - 1.0) + scale * p
}

#[inline(always)]
pub(crate) fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + exp(-x))
}

/// tanh|x| = −e/(2 + e) with e = expm1(−2|x|), then x's sign: accurate near 0, exactly ±1
/// once |x| > 19.
#[inline(always)]
pub(crate) fn tanh(x: f64) -> f64 {
    let e = expm1(-2.0 * x.abs());
    (-e / (2.0 + e)).copysign(x)
}

#[inline(always)]
pub(crate) fn selu(x: f64) -> f64 {
    let negative = SELU_SCALE * SELU_ALPHA * expm1(x);
    if x > 0.0 {
        SELU_SCALE * x
    } else {
        negative
    }
}

#[inline(always)]
fn relu(x: f64) -> f64 {
    if x > 0.0 {
        x
    } else {
        0.0
    }
}

/// One activation over every entry of `z` after z ← z·scale + shift (per column) when
/// `affine` is given, after z ← z + bias otherwise; `bias` and `affine` have one entry per
/// column. Dispatches once per call so each arm is its own vectorised loop.
#[inline(always)]
fn affine_map(
    z: &mut [f64],
    bias: &[f64],
    affine: Option<(&[f64], &[f64])>,
    f: impl Fn(f64) -> f64,
) {
    let h = bias.len();
    for row in z.chunks_exact_mut(h) {
        match affine {
            None => row.iter_mut().zip(bias).for_each(|(v, b)| *v = f(*v + b)),
            Some((scale, shift)) => {
                for (((v, b), a), s) in row.iter_mut().zip(bias).zip(scale).zip(shift) {
                    *v = f((*v + b) * a + s);
                }
            }
        }
    }
}

multiversioned! {
    /// z ← f(z + b), or f((z + b)·scale + shift) with an eval-mode batch normalisation.
    pub(crate) fn bias_activation(
        z: &mut [f64],
        bias: &[f64],
        affine: Option<(&[f64], &[f64])>,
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
    pub(crate) fn add_bias(z: &mut [f64], bias: &[f64]) {
        for row in z.chunks_exact_mut(bias.len()) {
            row.iter_mut().zip(bias).for_each(|(v, b)| *v += b);
        }
    }
}

multiversioned! {
    /// out[j] = Σ_rows data[row][j] for a row-major matrix with out.len() columns.
    pub(crate) fn column_sums(data: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        let cols = out.len();
        for row in data.chunks_exact(cols) {
            out.iter_mut().zip(row).for_each(|(s, v)| *s += v);
        }
    }
}

multiversioned! {
    /// g ← g ⊙ f′, with f′ in terms of the activation's output a (as PyTorch's backward for
    /// relu, tanh and sigmoid): relu 1[a>0], tanh 1−a², sigmoid a(1−a), selu λ if a>0 else
    /// a+λα (= λα·eˣ).
    pub(crate) fn activation_backward(a: &[f64], g: &mut [f64], activation: Activation) {
        let pairs = g.iter_mut().zip(a);
        match activation {
            Activation::Relu => pairs.for_each(|(g, &a)| *g = if a > 0.0 { *g } else { 0.0 }),
            Activation::Tanh => pairs.for_each(|(g, &a)| *g *= 1.0 - a * a),
            Activation::Sigmoid => pairs.for_each(|(g, &a)| *g *= a * (1.0 - a)),
            Activation::Selu => pairs.for_each(|(g, &a)| {
                let slope = a + SELU_SCALE * SELU_ALPHA;
                *g *= if a > 0.0 { SELU_SCALE } else { slope }
            }),
        }
    }
}

/// Per-column statistics of one batch-normalised layer (training mode).
pub(crate) struct BatchStats<'a> {
    pub mean: &'a mut [f64],
    /// The biased batch variance (what normalises; the running average takes the unbiased).
    pub var: &'a mut [f64],
    pub invstd: &'a mut [f64],
}

multiversioned! {
    /// BatchNorm1d in training mode (Ioffe & Szegedy 2015; torch.nn.BatchNorm1d): μ and the
    /// biased σ² over the batch, x̂ = (z − μ)/√(σ² + ε) left in `z`, and
    /// act = f(γ·x̂ + β), all for z = input·Wᵀ + b.
    pub(crate) fn batchnorm_forward(
        z: &mut [f64],
        bias: &[f64],
        stats: BatchStats,
        gamma: &[f64],
        beta: &[f64],
        act: &mut [f64],
        activation: Activation,
    ) {
        let h = bias.len();
        let rows = (z.len() / h) as f64;
        let BatchStats { mean, var, invstd } = stats;
        mean.fill(0.0);
        for row in z.chunks_exact_mut(h) {
            for ((v, b), m) in row.iter_mut().zip(bias).zip(mean.iter_mut()) {
                *v += b;
                *m += *v;
            }
        }
        mean.iter_mut().for_each(|m| *m /= rows);
        var.fill(0.0);
        for row in z.chunks_exact(h) {
            for ((s, v), m) in var.iter_mut().zip(row).zip(mean.iter()) {
                *s += (v - m) * (v - m);
            }
        }
        for (s, i) in var.iter_mut().zip(invstd.iter_mut()) {
            *s /= rows;
            *i = 1.0 / (*s + BN_EPS).sqrt();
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
fn normalise(
    z: &mut [f64],
    act: &mut [f64],
    mean: &[f64],
    invstd: &[f64],
    gamma: &[f64],
    beta: &[f64],
    f: impl Fn(f64) -> f64,
) {
    let h = mean.len();
    for (zrow, arow) in z.chunks_exact_mut(h).zip(act.chunks_exact_mut(h)) {
        for (((((v, a), m), i), g), b) in zrow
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
    pub(crate) fn batchnorm_backward(
        dy: &mut [f64],
        xhat: &[f64],
        gamma: &[f64],
        invstd: &[f64],
        dgamma: &mut [f64],
        dbeta: &mut [f64],
    ) {
        let h = gamma.len();
        let inv_rows = 1.0 / (dy.len() / h) as f64;
        dgamma.fill(0.0);
        dbeta.fill(0.0);
        for (drow, xrow) in dy.chunks_exact(h).zip(xhat.chunks_exact(h)) {
            for (((dg, db), d), x) in dgamma.iter_mut().zip(dbeta.iter_mut()).zip(drow).zip(xrow) {
                *dg += d * x;
                *db += d;
            }
        }
        for (drow, xrow) in dy.chunks_exact_mut(h).zip(xhat.chunks_exact(h)) {
            for (((((d, x), g), i), dg), db) in drow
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
    /// networks AutoMPC trains; the parameters stay double. Gradients below 1e-17 and moments
    /// below 1e-30 are flushed to 0 (what flush-to-zero hardware does): a dead unit's moments
    /// otherwise decay through the subnormal range, where every operation takes a microcode
    /// assist of ~100 cycles; this pass was a quarter of all training time. The flushed terms
    /// move a parameter by less than lr·1e-10.
    pub(crate) fn adam_update(
        params: &mut [f64],
        grad: &[f64],
        m: &mut [f32],
        v: &mut [f32],
        s: AdamStep,
    ) {
        for (((p, g), m), v) in params.iter_mut().zip(grad).zip(m.iter_mut()).zip(v.iter_mut()) {
            let g = if g.abs() < 1e-17 { 0.0 } else { *g as f32 };
            let m_new = *m + (g - *m) * s.one_minus_beta1;
            let v_new = *v * s.beta2 + s.one_minus_beta2 * g * g;
            *m = if m_new.abs() < 1e-30 { 0.0 } else { m_new };
            *v = if v_new < 1e-30 { 0.0 } else { v_new };
            *p -= f64::from(s.step * *m / (v.sqrt() * s.inv_bc2_sqrt + s.eps));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> f64 {
        if a == b {
            return 0.0;
        }
        (a - b).abs() / (f64::EPSILON * a.abs().max(b.abs()).max(f64::MIN_POSITIVE))
    }

    #[test]
    fn mlp_vector_exponentials_match_libm() {
        let mut worst = [0.0f64; 5];
        for i in 0..=200_000 {
            let x = -40.0 + 80.0 * i as f64 / 200_000.0;
            let small = x * 1e-6;
            for (w, (ours, libm)) in worst.iter_mut().zip([
                (exp(x), x.exp()),
                (expm1(x), x.exp_m1()),
                (expm1(small), small.exp_m1()),
                (tanh(x), x.tanh()),
                (sigmoid(x), 1.0 / (1.0 + (-x).exp())),
            ]) {
                *w = w.max(ulps(ours, libm));
            }
        }
        assert!(
            worst.iter().all(|&w| w < 8.0),
            "worst errors in ulp: {worst:?}"
        );
        assert_eq!(exp(-800.0), exp(-700.0));
        assert_eq!(tanh(25.0), 1.0);
        assert_eq!(tanh(-25.0), -1.0);
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(sigmoid(800.0), 1.0);
        assert!(sigmoid(-800.0) < 1e-300);
        assert_eq!(expm1(-800.0), -1.0);
        assert!((selu(-1.0) - SELU_SCALE * SELU_ALPHA * (-1f64).exp_m1()).abs() < 1e-15);
    }
}
