//! The element types of training: f32 (what the MLP class trains in, as PyTorch trains
//! AutoMPC's networks) and f64 (for checks that need double precision, such as finite
//! differences). The vector exponential each type needs is here, since libm's `exp` is a
//! scalar call that would otherwise cost more than the matrix products of a tanh network.

use std::iter::Sum;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

pub trait Scalar:
    Copy
    + Default
    + PartialOrd
    + Send
    + Sync
    + 'static
    + std::fmt::Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
    + Sum
{
    const ZERO: Self;
    const ONE: Self;
    /// `v` rounded to this type (exact for f64).
    fn of(v: f64) -> Self;
    fn to_f64(self) -> f64;
    fn abs(self) -> Self;
    fn sqrt(self) -> Self;
    fn copysign(self, sign: Self) -> Self;
    /// (2ᵏ, expm1(r)) with x = k·ln 2 + r, |r| ≤ ½ln 2, for x clamped to where every use here
    /// has saturated.
    fn exp_parts(self) -> (Self, Self);
}

#[inline(always)]
fn clamp<T: Scalar>(x: T, lo: T, hi: T) -> T {
    let x = if x < lo { lo } else { x };
    if x > hi {
        hi
    } else {
        x
    }
}

/// ln 2 split so that k·LN2_HI is exact for the k each type reaches (Cody–Waite; fdlibm's
/// constants for f64, Cephes' for f32).
const LN2_HI_F64: f64 = 6.931_471_803_691_238e-1;
const LN2_LO_F64: f64 = 1.908_214_929_270_587_7e-10;
const LN2_HI_F32: f32 = 355.0 / 512.0; // 0.693359375, nine significant bits
const LN2_LO_F32: f32 = -2.121_944_4e-4;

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

impl Scalar for f64 {
    const ZERO: f64 = 0.0;
    const ONE: f64 = 1.0;

    #[inline(always)]
    fn of(v: f64) -> f64 {
        v
    }

    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }

    #[inline(always)]
    fn abs(self) -> f64 {
        f64::abs(self)
    }

    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }

    #[inline(always)]
    fn copysign(self, sign: f64) -> f64 {
        f64::copysign(self, sign)
    }

    /// On [−700, 700]; expm1(r) is its Taylor series to r¹³, whose truncation error is below
    /// 4e-18 relative on |r| ≤ 0.35.
    #[inline(always)]
    fn exp_parts(self) -> (f64, f64) {
        // 1.5·2⁵²: adding it to |v| < 2⁵¹ rounds v to an integer held in the low mantissa bits.
        const SHIFTER: f64 = 6_755_399_441_055_744.0;
        let x = clamp(self, -700.0, 700.0);
        let t = x * std::f64::consts::LOG2_E + SHIFTER;
        let k = t - SHIFTER;
        let r = (x - k * LN2_HI_F64) - k * LN2_LO_F64;
        // t = SHIFTER + k exactly, so the bit patterns differ by k; 2ᵏ from its exponent field.
        let kbits = t.to_bits().wrapping_sub(SHIFTER.to_bits());
        let scale = f64::from_bits(kbits.wrapping_add(1023) << 52);
        let mut q = INV_FACT[11];
        for c in INV_FACT[..11].iter().rev() {
            q = q * r + c;
        }
        (scale, r + r * r * q)
    }
}

impl Scalar for f32 {
    const ZERO: f32 = 0.0;
    const ONE: f32 = 1.0;

    #[inline(always)]
    fn of(v: f64) -> f32 {
        v as f32
    }

    #[inline(always)]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }

    #[inline(always)]
    fn abs(self) -> f32 {
        f32::abs(self)
    }

    #[inline(always)]
    fn sqrt(self) -> f32 {
        f32::sqrt(self)
    }

    #[inline(always)]
    fn copysign(self, sign: f32) -> f32 {
        f32::copysign(self, sign)
    }

    /// On [−87, 87] (e⁸⁷ is near f32's largest, e⁻⁸⁷ above its smallest normal); expm1(r) is
    /// its Taylor series to r⁸, whose truncation error is below 2e-9 relative on |r| ≤ 0.35.
    #[inline(always)]
    fn exp_parts(self) -> (f32, f32) {
        // 1.5·2²³, as for f64.
        const SHIFTER: f32 = 12_582_912.0;
        let x = clamp(self, -87.0, 87.0);
        let t = x * std::f32::consts::LOG2_E + SHIFTER;
        let k = t - SHIFTER;
        let r = (x - k * LN2_HI_F32) - k * LN2_LO_F32;
        let kbits = t.to_bits().wrapping_sub(SHIFTER.to_bits());
        let scale = f32::from_bits(kbits.wrapping_add(127) << 23);
        let mut q = INV_FACT[6] as f32;
        for c in INV_FACT[..6].iter().rev() {
            q = q * r + *c as f32;
        }
        (scale, r + r * r * q)
    }
}

/// eˣ (a few ulp; saturating beyond the clamp of `exp_parts`).
#[inline(always)]
pub(crate) fn exp<T: Scalar>(x: T) -> T {
    let (scale, p) = x.exp_parts();
    scale + scale * p
}

/// eˣ − 1 without cancellation near 0: 2ᵏ·expm1(r) + (2ᵏ − 1).
#[inline(always)]
pub(crate) fn expm1<T: Scalar>(x: T) -> T {
    let (scale, p) = x.exp_parts();
    (scale - T::ONE) + scale * p
}

#[inline(always)]
pub(crate) fn sigmoid<T: Scalar>(x: T) -> T {
    T::ONE / (T::ONE + exp(-x))
}

/// tanh|x| = −e/(2 + e) with e = expm1(−2|x|), then x's sign: accurate near 0, exactly ±1
/// once |x| is large (19 in f64, 9 in f32).
#[inline(always)]
pub(crate) fn tanh<T: Scalar>(x: T) -> T {
    let e = expm1(T::of(-2.0) * x.abs());
    (-e / (T::of(2.0) + e)).copysign(x)
}

// SELU's constants (Klambauer et al. 2017; torch.nn.SELU).
pub(crate) const SELU_ALPHA: f64 = 1.673_263_242_354_377_3;
pub(crate) const SELU_SCALE: f64 = 1.050_700_987_355_480_5;

#[inline(always)]
pub(crate) fn selu<T: Scalar>(x: T) -> T {
    let negative = T::of(SELU_SCALE * SELU_ALPHA) * expm1(x);
    if x > T::ZERO {
        T::of(SELU_SCALE) * x
    } else {
        negative
    }
}

#[inline(always)]
pub(crate) fn relu<T: Scalar>(x: T) -> T {
    if x > T::ZERO {
        x
    } else {
        T::ZERO
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// |a − b| in units of the larger's last place at precision `eps`.
    fn ulps(a: f64, b: f64, eps: f64, tiny: f64) -> f64 {
        if a == b {
            return 0.0;
        }
        (a - b).abs() / (eps * a.abs().max(b.abs()).max(tiny))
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
                *w = w.max(ulps(ours, libm, f64::EPSILON, f64::MIN_POSITIVE));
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

    /// The f32 functions against libm's f64 ones, in f32 ulp, over the range where networks
    /// live and past the clamps.
    #[test]
    fn mlp_single_precision_exponentials_match_libm() {
        let mut worst = [0.0f64; 5];
        for i in 0..=200_000 {
            let x = (-40.0 + 80.0 * i as f64 / 200_000.0) as f32;
            let small = x * 1e-6;
            let (xd, sd) = (f64::from(x), f64::from(small));
            for (w, (ours, libm)) in worst.iter_mut().zip([
                (exp(x), xd.exp()),
                (expm1(x), xd.exp_m1()),
                (expm1(small), sd.exp_m1()),
                (tanh(x), xd.tanh()),
                (sigmoid(x), 1.0 / (1.0 + (-xd).exp())),
            ]) {
                let eps = f64::from(f32::EPSILON);
                *w = w.max(ulps(
                    f64::from(ours),
                    libm,
                    eps,
                    f64::from(f32::MIN_POSITIVE),
                ));
            }
        }
        assert!(
            worst.iter().all(|&w| w < 4.0),
            "worst errors in f32 ulp: {worst:?}"
        );
        assert_eq!(exp(-100.0f32), exp(-87.0f32));
        assert!(exp(-87.0f32) >= f32::MIN_POSITIVE && exp(87.0f32).is_finite());
        assert_eq!(tanh(10.0f32), 1.0);
        assert_eq!(tanh(-10.0f32), -1.0);
        assert_eq!(tanh(0.0f32), 0.0);
        assert_eq!(sigmoid(100.0f32), 1.0);
        assert_eq!(expm1(-100.0f32), -1.0);
        let selu_ref = SELU_SCALE * SELU_ALPHA * (-1f64).exp_m1();
        assert!((f64::from(selu(-1.0f32)) - selu_ref).abs() < 4e-7);
    }
}
