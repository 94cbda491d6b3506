//! The fitted network's eval-mode inference, for the model calls of a control loop: batched
//! forward passes in f64 or with f32 products, and analytic input Jacobians. Everything it
//! needs is made once, when the model is built (transposed weights, f32 copies, the eval-mode
//! batch-normalisation maps), and every call runs in a caller's workspace, so a control step
//! allocates nothing.
//!
//! The products are [`rows_product`]: unpacked register blocks over B's contiguous rows,
//! which allocate nothing (a packing GEMM allocates its panels on every call), and in which
//! a row's result never depends on the other rows of the batch.

use super::kernels;
use super::net::Network;

/// Below this many outputs a layer's product is dot products (`dots_product`); from it on,
/// register blocks over its columns (`rows_product`).
const NARROW: usize = 16;

/// One layer's weights as its product reads them, in f64 and f32: Wᵀ (inputs × outputs,
/// row-major) for `rows_product`, or W itself (outputs × inputs) for a narrow layer's dots.
#[derive(Clone, Debug)]
struct Weights {
    transposed: bool,
    w: Vec<f64>,
    w32: Vec<f32>,
}

impl Weights {
    /// out (rows × outputs) = x (rows × inputs) · Wᵀ.
    fn product(&self, rows: usize, inputs: usize, outputs: usize, x: &[f64], out: &mut [f64]) {
        let multiply = if self.transposed {
            rows_product_f64
        } else {
            dots_product_f64
        };
        multiply(rows, inputs, outputs, x, &self.w, out);
    }

    /// `product` in f32.
    fn product_f32(&self, rows: usize, inputs: usize, outputs: usize, x: &[f32], out: &mut [f32]) {
        let multiply = if self.transposed {
            rows_product_f32
        } else {
            dots_product_f32
        };
        multiply(rows, inputs, outputs, x, &self.w32, out);
    }
}

/// Per layer its weights and, for hidden layers with batch normalisation, the eval-mode
/// affine map (scale, shift).
#[derive(Clone, Debug)]
pub struct Inference {
    weights: Vec<Weights>,
    affine: Vec<Option<(Vec<f64>, Vec<f64>)>>,
    widest: usize,
    hidden_total: usize,
}

impl Inference {
    pub fn new(net: &Network) -> Self {
        let weights = net
            .layers
            .iter()
            .map(|layer| {
                let w = net.weight(layer);
                let (o, i) = (layer.outputs, layer.inputs);
                let transposed = o >= NARROW;
                let w: Vec<f64> = if transposed {
                    (0..i * o).map(|x| w[(x % o) * i + x / o]).collect()
                } else {
                    w.to_vec()
                };
                let w32 = w.iter().map(|&v| v as f32).collect();
                Weights { transposed, w, w32 }
            })
            .collect();
        let affine = (0..net.layers.len())
            .map(|l| {
                let h = net.layers[l].outputs;
                net.layers[l].bn.map(|_| {
                    let (mut scale, mut shift) = (vec![0.0; h], vec![0.0; h]);
                    net.eval_affine(l, &mut scale, &mut shift);
                    (scale, shift)
                })
            })
            .collect();
        let layers = &net.layers;
        Inference {
            weights,
            affine,
            widest: layers
                .iter()
                .map(|l| l.inputs.max(l.outputs))
                .max()
                .unwrap_or(0),
            hidden_total: layers[..layers.len() - 1].iter().map(|l| l.outputs).sum(),
        }
    }

    /// Scratch of `predict` (every hidden activation) and of `predict_f32` (an f32 input and
    /// product, and an f64 activation, each rows × widest) for `rows` inputs.
    pub fn workspace_len(&self, rows: usize) -> usize {
        let f32_pair = (rows * self.widest).div_ceil(2) * 2;
        (rows * self.hidden_total).max(f32_pair + rows * self.widest)
    }

    /// Scratch of `jacobian`: one row's activations and two outputs × widest products.
    pub fn jacobian_workspace_len(&self, net: &Network) -> usize {
        self.hidden_total + 2 * net.arch.outputs * self.widest
    }

    /// Eval-mode forward pass of `rows` inputs (rows × inputs, row-major) into `out`
    /// (rows × outputs); the hidden activations stay at the start of `work`.
    pub fn predict(
        &self,
        net: &Network,
        x: &[f64],
        rows: usize,
        out: &mut [f64],
        work: &mut [f64],
    ) {
        let last = net.layers.len() - 1;
        let acts = &mut work[..rows * self.hidden_total];
        let mut start = 0;
        for (l, layer) in net.layers.iter().enumerate() {
            let (done, rest) = acts.split_at_mut(start);
            let input = if l == 0 {
                &x[..rows * layer.inputs]
            } else {
                &done[start - rows * layer.inputs..]
            };
            let z = if l == last {
                &mut out[..rows * layer.outputs]
            } else {
                &mut rest[..rows * layer.outputs]
            };
            self.weights[l].product(rows, layer.inputs, layer.outputs, input, z);
            self.finish(net, l, z);
            start += rows * layer.outputs;
        }
    }

    /// `predict` with the products in f32 (inputs rounded to f32 per layer); bias, batch
    /// normalisation and activations stay in f64.
    pub fn predict_f32(
        &self,
        net: &Network,
        x: &[f64],
        rows: usize,
        out: &mut [f64],
        work: &mut [f64],
    ) {
        let last = net.layers.len() - 1;
        let pair = (rows * self.widest).div_ceil(2) * 2;
        let (singles, act) = work[..self.workspace_len(rows)].split_at_mut(pair);
        let (input, product) = singles.split_at_mut(pair / 2);
        let input: &mut [f32] = bytemuck::cast_slice_mut(input);
        let product: &mut [f32] = bytemuck::cast_slice_mut(product);
        for (v, &s) in input.iter_mut().zip(&x[..rows * net.layers[0].inputs]) {
            *v = s as f32;
        }
        for (l, layer) in net.layers.iter().enumerate() {
            let (i, o) = (rows * layer.inputs, rows * layer.outputs);
            self.weights[l].product_f32(
                rows,
                layer.inputs,
                layer.outputs,
                &input[..i],
                &mut product[..o],
            );
            let z = if l == last {
                &mut out[..o]
            } else {
                &mut act[..o]
            };
            for (v, &p) in z.iter_mut().zip(&product[..o]) {
                *v = p as f64;
            }
            self.finish(net, l, z);
            if l != last {
                for (v, &s) in input.iter_mut().zip(&*z) {
                    *v = s as f32;
                }
            }
        }
    }

    /// Bias, then (hidden layers) batch normalisation and the activation.
    fn finish(&self, net: &Network, l: usize, z: &mut [f64]) {
        let layer = &net.layers[l];
        if l == net.layers.len() - 1 {
            kernels::add_bias(z, net.bias(layer));
        } else {
            let affine = self.affine[l].as_ref().map(|(a, s)| (&a[..], &s[..]));
            kernels::bias_activation(z, net.bias(layer), affine, net.arch.activation);
        }
    }

    /// The output at one input `x` and ∂output/∂input (outputs × inputs, row-major), by the
    /// chain rule from the output back: J = W_L · diag(f′_L ⊙ α_L) · W_{L−1} ⋯ diag(f′_1 ⊙ α_1)
    /// · W_1, with α the eval-mode batch-normalisation scale (1 without it).
    pub fn jacobian(
        &self,
        net: &Network,
        x: &[f64],
        out: &mut [f64],
        jac: &mut [f64],
        work: &mut [f64],
    ) {
        let n = net.arch.outputs;
        let (acts, products) =
            work[..self.jacobian_workspace_len(net)].split_at_mut(self.hidden_total);
        self.predict(net, x, 1, out, acts);
        let (g, tmp) = products.split_at_mut(n * self.widest);
        let (mut g, mut tmp) = (g, tmp);
        let output = &net.layers[net.layers.len() - 1];
        g[..n * output.inputs].copy_from_slice(net.weight(output));
        let mut end = self.hidden_total;
        for l in (0..net.layers.len() - 1).rev() {
            let layer = &net.layers[l];
            let h = layer.outputs;
            let act = &acts[end - h..end];
            end -= h;
            for row in g[..n * h].chunks_exact_mut(h) {
                kernels::activation_backward(act, row, net.arch.activation);
                if let Some((scale, _)) = &self.affine[l] {
                    row.iter_mut().zip(scale).for_each(|(v, a)| *v *= a);
                }
            }
            // g (n × h) · W_l (h × inputs, row-major: B's rows contiguous).
            rows_product_f64(
                n,
                h,
                layer.inputs,
                &g[..n * h],
                net.weight(layer),
                &mut tmp[..n * layer.inputs],
            );
            std::mem::swap(&mut g, &mut tmp);
        }
        jac.copy_from_slice(&g[..n * net.arch.inputs]);
    }
}

/// The element types of `rows_product`.
trait Real: Copy + Default + PartialEq + std::ops::Add<Output = Self> {
    fn fused(self, b: Self, c: Self) -> Self;
}

impl Real for f64 {
    #[inline(always)]
    fn fused(self, b: f64, c: f64) -> f64 {
        self.mul_add(b, c)
    }
}

impl Real for f32 {
    #[inline(always)]
    fn fused(self, b: f32, c: f32) -> f32 {
        self.mul_add(b, c)
    }
}

multiversioned! {
    /// C (m × n) = A (m × k) · B (k × n), all row-major and dense.
    pub(crate) fn rows_product_f64(m: usize, k: usize, n: usize, a: &[f64], b: &[f64], c: &mut [f64]) {
        rows_product::<f64, 8, 32>(m, k, n, a, b, c)
    }
}

multiversioned! {
    /// `rows_product_f64` in f32.
    pub(crate) fn rows_product_f32(m: usize, k: usize, n: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
        rows_product::<f32, 16, 64>(m, k, n, a, b, c)
    }
}

multiversioned! {
    /// C (m × n) = A (m × k) · Wᵀ with W (n × k, row-major): one dot product per entry, for
    /// layers too narrow for register blocks over columns (a network's few outputs).
    pub(crate) fn dots_product_f64(m: usize, k: usize, n: usize, a: &[f64], w: &[f64], c: &mut [f64]) {
        dots_product::<f64>(m, k, n, a, w, c)
    }
}

multiversioned! {
    /// `dots_product_f64` in f32.
    pub(crate) fn dots_product_f32(m: usize, k: usize, n: usize, a: &[f32], w: &[f32], c: &mut [f32]) {
        dots_product::<f32>(m, k, n, a, w, c)
    }
}

/// C = A·B in blocks of 4 rows × W columns held in registers (single rows: 1 × W1, so that
/// a lone row still has as many independent sums in flight), each B row loaded once per
/// block. Every entry is the fused sum Σ_p a_ip·b_pj in p order whatever the block (terms
/// with a_ip = 0 skipped), so a row's result does not depend on the rows around it.
#[inline(always)]
fn rows_product<T: Real, const W: usize, const W1: usize>(
    m: usize,
    k: usize,
    n: usize,
    a: &[T],
    b: &[T],
    c: &mut [T],
) {
    assert!(
        a.len() >= m * k && b.len() >= k * n && c.len() >= m * n,
        "rows_product: operands out of bounds"
    );
    let mut i = 0;
    while i + 4 <= m {
        block::<T, 4, W>(k, n, &a[i * k..], b, &mut c[i * n..]);
        i += 4;
    }
    while i < m {
        block::<T, 1, W1>(k, n, &a[i * k..], b, &mut c[i * n..]);
        i += 1;
    }
}

#[inline(always)]
fn block<T: Real, const M: usize, const W: usize>(
    k: usize,
    n: usize,
    a: &[T],
    b: &[T],
    c: &mut [T],
) {
    let full = n / W * W;
    for j0 in (0..full).step_by(W) {
        let mut acc = [[T::default(); W]; M];
        for p in 0..k {
            let brow: &[T; W] = b[p * n + j0..][..W].try_into().expect("W columns");
            accumulate(&mut acc, a, k, p, brow);
        }
        for (r, acc) in acc.iter().enumerate() {
            c[r * n + j0..r * n + j0 + W].copy_from_slice(acc);
        }
    }
    if full < n {
        // The last columns: B's rows copied into a zero-padded block, so the sums run the
        // same way.
        let width = n - full;
        let mut acc = [[T::default(); W]; M];
        let mut padded = [T::default(); W];
        for p in 0..k {
            padded[..width].copy_from_slice(&b[p * n + full..p * n + n]);
            accumulate(&mut acc, a, k, p, &padded);
        }
        for (r, acc) in acc.iter().enumerate() {
            c[r * n + full..r * n + n].copy_from_slice(&acc[..width]);
        }
    }
}

/// acc_r ← a_rp · B_p + acc_r for the block's rows r.
#[inline(always)]
fn accumulate<T: Real, const M: usize, const W: usize>(
    acc: &mut [[T; W]; M],
    a: &[T],
    k: usize,
    p: usize,
    brow: &[T; W],
) {
    // A term whose a_rp are all zero adds nothing (up to the sign of a zero sum): a relu
    // layer's activations, and the chain rule's rows through inactive units, are about half
    // zeros, so skipping them halves a lone row's products and a Jacobian's.
    if (0..M).all(|r| a[r * k + p] == T::default()) {
        return;
    }
    for (r, acc) in acc.iter_mut().enumerate() {
        let x = a[r * k + p];
        for l in 0..W {
            acc[l] = x.fused(brow[l], acc[l]);
        }
    }
}

/// Dot products in 8 interleaved fused sums, added in a fixed order.
#[inline(always)]
fn dots_product<T: Real>(m: usize, k: usize, n: usize, a: &[T], w: &[T], c: &mut [T]) {
    assert!(
        a.len() >= m * k && w.len() >= n * k && c.len() >= m * n,
        "dots_product: operands out of bounds"
    );
    for i in 0..m {
        let x = &a[i * k..(i + 1) * k];
        for j in 0..n {
            let y = &w[j * k..(j + 1) * k];
            let mut acc = [T::default(); 8];
            let (xc, yc) = (x.chunks_exact(8), y.chunks_exact(8));
            let (xr, yr) = (xc.remainder(), yc.remainder());
            for (xs, ys) in xc.zip(yc) {
                for l in 0..8 {
                    acc[l] = xs[l].fused(ys[l], acc[l]);
                }
            }
            for (l, (&p, &q)) in xr.iter().zip(yr).enumerate() {
                acc[l] = p.fused(q, acc[l]);
            }
            let s =
                ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
            c[i * n + j] = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_product_is_the_product_and_each_row_is_the_same_in_any_batch() {
        for (m, k, n) in [(7, 5, 3), (9, 19, 21), (1, 4, 2), (4, 128, 16), (6, 3, 40)] {
            let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.7).sin()).collect();
            let b: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.3).cos()).collect();
            let mut c = vec![f64::NAN; m * n];
            rows_product_f64(m, k, n, &a, &b, &mut c);
            for i in 0..m {
                let mut row = vec![0.0; n];
                rows_product_f64(1, k, n, &a[i * k..(i + 1) * k], &b, &mut row);
                assert_eq!(row, c[i * n..(i + 1) * n], "row {i} of {m}×{k}×{n}");
                for j in 0..n {
                    let naive: f64 = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
                    assert!((c[i * n + j] - naive).abs() < 1e-12);
                }
            }
            // The same product as dot products against W = Bᵀ (n × k).
            let w: Vec<f64> = (0..n * k).map(|x| b[(x % k) * n + x / k]).collect();
            let mut d = vec![f64::NAN; m * n];
            dots_product_f64(m, k, n, &a, &w, &mut d);
            for i in 0..m {
                let mut row = vec![0.0; n];
                dots_product_f64(1, k, n, &a[i * k..(i + 1) * k], &w, &mut row);
                assert_eq!(row, d[i * n..(i + 1) * n], "dots row {i} of {m}×{k}×{n}");
            }
            for (x, y) in d.iter().zip(&c) {
                assert!((x - y).abs() < 1e-12);
            }
            let (a32, b32): (Vec<f32>, Vec<f32>) = (
                a.iter().map(|&v| v as f32).collect(),
                b.iter().map(|&v| v as f32).collect(),
            );
            let mut c32 = vec![f32::NAN; m * n];
            rows_product_f32(m, k, n, &a32, &b32, &mut c32);
            for (x, y) in c32.iter().zip(&c) {
                assert!((*x as f64 - y).abs() < 1e-4);
            }
        }
    }
}
