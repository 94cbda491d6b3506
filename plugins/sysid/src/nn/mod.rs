//! A small multilayer perceptron, written for the MLP and ARMLP model classes:
//! dense layers, optional batch normalisation, relu/tanh/sigmoid/selu, the Huber (SmoothL1)
//! loss, Adam, PyTorch's default initialisation, and analytic input Jacobians for iLQR/LQR.
//!
//! Training runs in f32 as PyTorch trains AutoMPC's networks (or in f64, for checks); the
//! saved parameters, inference and Jacobians are f64.
//!
//! Why not an ML framework crate: none is lean, able to train and run in f64 as well as
//! f32, fast on one thread for tiny batches and light on dependencies at once (burn and
//! candle bring large dependency trees, tch needs libtorch). These networks are a few dense layers
//! of at most 256 units; their cost is a handful of small GEMMs per step (the `gemm` crate for
//! training, `infer`'s unpacked kernels for inference), so a direct implementation with
//! preallocated buffers beats a framework's per-operation overhead by a wide margin.
//!
//! Semantics follow PyTorch so that results compare with AutoMPC's: see `net` for the
//! layers and initialisation, `train` for the loss, Adam and batching.

/// `pub fn name(args) body`, compiled for the baseline target and for AVX2 with FMA (x86-64),
/// with the second build called when the CPU has both. Kernels that never call `mul_add`
/// round the same in both builds (Rust does not fuse a·b + c on its own); those that do get
/// a correctly rounded fused operation in both (the baseline's is a library call, slow but
/// equal).
macro_rules! multiversioned {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        #[allow(clippy::too_many_arguments)]
        $vis fn $name($($arg: $ty),*) {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn imp($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx2($($arg: $ty),*) {
                    imp($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: the CPU supports AVX2 and FMA, as just checked.
                    return unsafe { avx2($($arg),*) };
                }
            }
            imp($($arg),*)
        }
    };
    // The same for a function generic over one element type.
    ($(#[$m:meta])* $vis:vis fn $name:ident<$t:ident: $bound:path>($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        #[allow(clippy::too_many_arguments)]
        $vis fn $name<$t: $bound>($($arg: $ty),*) {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn imp<$t: $bound>($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx2<$t: $bound>($($arg: $ty),*) {
                    imp::<$t>($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: the CPU supports AVX2 and FMA, as just checked.
                    return unsafe { avx2::<$t>($($arg),*) };
                }
            }
            imp::<$t>($($arg),*)
        }
    };
}

pub mod gemm;
pub mod infer;
mod kernels;
pub mod net;
pub mod scalar;
pub mod train;

pub use infer::Inference;
pub use net::{Activation, Architecture, Network};
pub use scalar::Scalar;
pub use train::{huber_loss, train, Precision, TrainReport, TrainSettings};

#[cfg(test)]
mod tests;
