//! Training's dense kernel: C = A·B (+ β·C) with strided A and B, through the `gemm` crate,
//! whose kernels make a 3-fold MLP cell ~12 % faster than matrixmultiply's on the
//! (64 × 128 × 128) products of minibatch training (BENCHMARKS.md); training's batches have
//! fixed shapes, so it needs no row independence. Products of a few rows skip the crate,
//! whose setup would cost more than the product.

use super::scalar::Scalar;

/// A strided view of a matrix: element (i, j) is `data[i * rs + j * cs]`.
pub struct View<'a, T> {
    pub data: &'a [T],
    pub rs: usize,
    pub cs: usize,
}

// By hand: derives would require T: Clone, which a shared view does not need.
impl<T> Clone for View<'_, T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for View<'_, T> {}

impl<'a, T> View<'a, T> {
    /// Row-major with `cols` columns.
    pub fn rows(data: &'a [T], cols: usize) -> Self {
        View {
            data,
            rs: cols,
            cs: 1,
        }
    }

    /// The transpose of a row-major matrix with `cols` columns.
    pub fn transposed(data: &'a [T], cols: usize) -> Self {
        View {
            data,
            rs: 1,
            cs: cols,
        }
    }

    fn fits(&self, rows: usize, cols: usize) -> bool {
        rows == 0 || cols == 0 || (rows - 1) * self.rs + (cols - 1) * self.cs < self.data.len()
    }
}

/// C (m×n, row-major with row stride `ldc`) = A (m×k) · B (k×n) + β·C, for training: with
/// β = 0, C's old contents are never read. A row's result may depend on the product's shape
/// (inference uses `infer::rows_product`, where it does not).
#[allow(clippy::too_many_arguments)]
pub fn gemm_train<T: Scalar>(
    m: usize,
    k: usize,
    n: usize,
    a: View<T>,
    b: View<T>,
    beta: T,
    c: &mut [T],
    ldc: usize,
) {
    if trivial(m, k, n, a, b, beta, c, ldc) {
        return;
    }
    // SAFETY: `trivial` checked that every element the product touches is inside the slices,
    // and C (a unique borrow) cannot alias A or B. `gemm` computes dst ← α·dst + β·lhs·rhs,
    // reading dst only when asked to.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            ldc as isize,
            beta != T::ZERO,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            beta,
            T::ONE,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Checks the operands' bounds, then does the products that need no packing (empty, k = 0,
/// or a few rows); true when nothing is left to do.
#[allow(clippy::too_many_arguments)]
fn trivial<T: Scalar>(
    m: usize,
    k: usize,
    n: usize,
    a: View<T>,
    b: View<T>,
    beta: T,
    c: &mut [T],
    ldc: usize,
) -> bool {
    if m == 0 || n == 0 {
        return true;
    }
    assert!(a.fits(m, k) && b.fits(k, n), "gemm operand out of bounds");
    assert!(
        ldc >= n && (m - 1) * ldc + n <= c.len(),
        "gemm output out of bounds"
    );
    if m <= SMALL_ROWS {
        small_gemm(m, k, n, a, b, beta, c, ldc);
        return true;
    }
    if k == 0 {
        for row in c.chunks_mut(ldc).take(m) {
            for v in &mut row[..n] {
                *v = if beta == T::ZERO { T::ZERO } else { beta * *v };
            }
        }
        return true;
    }
    false
}

/// Up to this many rows, `small_gemm` instead of packing.
const SMALL_ROWS: usize = 4;

multiversioned! {
    /// Without packing. When B's rows are contiguous, C's rows are built together in
    /// register blocks of 8 columns (each B element loaded once); otherwise each entry is
    /// a dot product.
    fn small_gemm<T: Scalar>(m: usize, k: usize, n: usize, a: View<T>, b: View<T>, beta: T, c: &mut [T], ldc: usize) {
        if b.cs == 1 {
            match m {
                1 => row_block::<T, 1>(k, n, a, b, beta, c, ldc),
                2 => row_block::<T, 2>(k, n, a, b, beta, c, ldc),
                3 => row_block::<T, 3>(k, n, a, b, beta, c, ldc),
                _ => row_block::<T, 4>(k, n, a, b, beta, c, ldc),
            }
            return;
        }
        for i in 0..m {
            let row = &mut c[i * ldc..i * ldc + n];
            for (j, v) in row.iter_mut().enumerate() {
                let s = if b.rs == 1 && a.cs == 1 {
                    dot(&a.data[i * a.rs..i * a.rs + k], &b.data[j * b.cs..j * b.cs + k])
                } else {
                    (0..k).map(|p| a.data[i * a.rs + p * a.cs] * b.data[p * b.rs + j * b.cs]).sum()
                };
                *v = if beta == T::ZERO { s } else { s + beta * *v };
            }
        }
    }
}

/// C's M rows (M ≤ 4) for B with contiguous rows, 8 columns at a time held in registers.
#[inline(always)]
fn row_block<T: Scalar, const M: usize>(
    k: usize,
    n: usize,
    a: View<T>,
    b: View<T>,
    beta: T,
    c: &mut [T],
    ldc: usize,
) {
    const W: usize = 8;
    let store = |v: &mut T, s: T| *v = if beta == T::ZERO { s } else { s + beta * *v };
    let full = n / W * W;
    for j0 in (0..full).step_by(W) {
        let mut acc = [[T::ZERO; W]; M];
        for p in 0..k {
            let brow: &[T; W] = b.data[p * b.rs + j0..][..W].try_into().expect("W columns");
            for (i, acc) in acc.iter_mut().enumerate() {
                let x = a.data[i * a.rs + p * a.cs];
                for l in 0..W {
                    acc[l] += x * brow[l];
                }
            }
        }
        for (i, acc) in acc.iter().enumerate() {
            let row = &mut c[i * ldc + j0..i * ldc + j0 + W];
            row.iter_mut().zip(acc).for_each(|(v, s)| store(v, *s));
        }
    }
    for i in 0..M {
        for j in full..n {
            let s = (0..k)
                .map(|p| a.data[i * a.rs + p * a.cs] * b.data[p * b.rs + j])
                .sum();
            store(&mut c[i * ldc + j], s);
        }
    }
}

#[inline(always)]
fn dot<T: Scalar>(x: &[T], y: &[T]) -> T {
    let mut acc = [T::ZERO; 8];
    let (xc, yc) = (x.chunks_exact(8), y.chunks_exact(8));
    let tail: T = xc
        .remainder()
        .iter()
        .zip(yc.remainder())
        .map(|(&a, &b)| a * b)
        .sum();
    for (xs, ys) in xc.zip(yc) {
        for l in 0..8 {
            acc[l] += xs[l] * ys[l];
        }
    }
    acc.into_iter().sum::<T>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mlp_gemm_matches_naive_product_for_every_layout() {
        for (m, k, n) in [(7, 5, 3), (3, 19, 6), (1, 4, 2)] {
            check(m, k, n);
        }
    }

    #[test]
    fn mlp_gemm_in_single_precision_matches_double() {
        let (m, k, n) = (70, 37, 29);
        let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.7).sin()).collect();
        let b: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.3).cos()).collect();
        let mut c = vec![0.0; m * n];
        gemm_train(
            m,
            k,
            n,
            View::rows(&a, k),
            View::rows(&b, n),
            0.0,
            &mut c,
            n,
        );
        let to32 = |v: &[f64]| v.iter().map(|&v| v as f32).collect::<Vec<f32>>();
        let (a32, b32) = (to32(&a), to32(&b));
        let mut c32 = vec![1.0f32; m * n];
        gemm_train(
            m,
            k,
            n,
            View::rows(&a32, k),
            View::rows(&b32, n),
            0.0,
            &mut c32,
            n,
        );
        for (x, y) in c.iter().zip(&c32) {
            assert!((x - f64::from(*y)).abs() < 1e-5, "{x} vs {y}");
        }
    }

    fn check(m: usize, k: usize, n: usize) {
        let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.7).sin()).collect();
        let b: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.3).cos()).collect();
        let naive = |i: usize, j: usize| (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum::<f64>();
        // Each of A and B stored row-major or as the transpose of a row-major matrix.
        let at: Vec<f64> = (0..k * m).map(|x| a[(x % m) * k + x / m]).collect();
        let bt: Vec<f64> = (0..n * k).map(|x| b[(x % k) * n + x / k]).collect();
        let (ar, ac) = (View::rows(&a, k), View::transposed(&at, m));
        let (br, bc) = (View::rows(&b, n), View::transposed(&bt, k));
        for (av, bv) in [(ar, br), (ar, bc), (ac, br), (ac, bc)] {
            {
                let product = gemm_train;
                let mut c = vec![1.0; m * n];
                product(m, k, n, av, bv, 0.5, &mut c, n);
                for i in 0..m {
                    for j in 0..n {
                        assert!((c[i * n + j] - naive(i, j) - 0.5).abs() < 1e-12);
                    }
                }
            }
        }
    }
}
