//! A network's eval-mode forward pass with single-precision matrix products, for sampling
//! planners that roll out thousands of paths per control step: `sgemm` runs twice as many
//! lanes per instruction as `dgemm`, and its rounding (~1e-7 relative) is far below their
//! sampling noise. Bias, batch normalisation and activations stay in f64 (the same kernels
//! as `Network::predict`).

use super::kernels;
use super::net::Network;

/// The f32 weights of every layer (outputs × inputs, row-major) and each hidden layer's
/// eval-mode batch-normalisation affine map.
#[derive(Clone, Debug)]
pub struct SinglePrecision {
    weights: Vec<Vec<f32>>,
    affine: Vec<Option<(Vec<f64>, Vec<f64>)>>,
}

/// Buffers of one forward pass, reused across calls.
#[derive(Default)]
pub struct SingleScratch {
    input: Vec<f32>,
    product: Vec<f32>,
    act: Vec<f64>,
}

impl SinglePrecision {
    pub fn new(net: &Network) -> Self {
        let weights = net
            .layers
            .iter()
            .map(|layer| net.weight(layer).iter().map(|&w| w as f32).collect())
            .collect();
        let affine = (0..net.layers.len())
            .map(|l| {
                net.layers[l].bn.map(|_| {
                    let (mut scale, mut shift) = (Vec::new(), Vec::new());
                    net.eval_affine(l, &mut scale, &mut shift);
                    (scale, shift)
                })
            })
            .collect();
        SinglePrecision { weights, affine }
    }

    /// `Network::predict` of `rows` inputs with f32 products: out (rows × outputs).
    pub fn predict(
        &self,
        net: &Network,
        x: &[f64],
        rows: usize,
        out: &mut [f64],
        scratch: &mut SingleScratch,
    ) {
        let last = net.layers.len() - 1;
        scratch.input.clear();
        scratch
            .input
            .extend(x[..rows * net.layers[0].inputs].iter().map(|&v| v as f32));
        for (l, layer) in net.layers.iter().enumerate() {
            scratch.product.resize(rows * layer.outputs, 0.0);
            // SAFETY: A is rows × inputs (row-major), B = Wᵀ with W outputs × inputs
            // (row-major), C rows × outputs; every slice holds exactly those elements.
            unsafe {
                matrixmultiply::sgemm(
                    rows,
                    layer.inputs,
                    layer.outputs,
                    1.0,
                    scratch.input.as_ptr(),
                    layer.inputs as isize,
                    1,
                    self.weights[l].as_ptr(),
                    1,
                    layer.inputs as isize,
                    0.0,
                    scratch.product.as_mut_ptr(),
                    layer.outputs as isize,
                    1,
                );
            }
            let z = if l == last {
                &mut out[..rows * layer.outputs]
            } else {
                scratch.act.resize(rows * layer.outputs, 0.0);
                &mut scratch.act[..]
            };
            for (v, &p) in z.iter_mut().zip(&scratch.product) {
                *v = p as f64;
            }
            if l == last {
                kernels::add_bias(z, net.bias(layer));
            } else {
                let affine = self.affine[l].as_ref().map(|(a, s)| (&a[..], &s[..]));
                kernels::bias_activation(z, net.bias(layer), affine, net.arch.activation);
                scratch.input.clear();
                scratch.input.extend(z.iter().map(|&v| v as f32));
            }
        }
    }
}
