//! Regression kernels shared by ARX, SINDy and Koopman: normal equations accumulated in blocks
//! of rows, equilibrated Cholesky least squares and ridge, Lasso by coordinate descent on the
//! Gram matrix, and the small matrix functions the stable Koopman fit needs.
//!
//! Every fit here only needs XᵀX, XᵀY and diag(YᵀY), so design matrices are never stored:
//! rows are written into a small cache-resident block, and each full block is folded into the
//! sums by one matrix product. The row-level helpers (`copy`, `accumulate_columns`) exist
//! because model rows are a handful of numbers, where a `memcpy` call or a length division
//! costs more than the arithmetic.

use nalgebra::{DMatrix, DMatrixView, DVector, Dyn, SymmetricEigen};

/// Rows per block: a block (128 × (p + q) numbers) stays in L1/L2 while it is multiplied.
const BLOCK: usize = 128;

/// Relative ridge on the equilibrated (unit-diagonal) normal matrix: 1e-12·trace/p. It only
/// touches directions whose squared singular value is ~1e-12 of the largest, i.e. exact or
/// near rank deficiency (collinear histories, duplicated features); grown ×100 until Cholesky
/// succeeds.
pub const LSTSQ_RIDGE: f64 = 1e-12;

/// Sums of a linear regression Y ≈ X·W over rows: XᵀX (p×p), XᵀY (p×q), diag(YᵀY), row count.
/// Rows are staged as [x, y] in a row-major block V (BLOCK × (p+q)); each full block adds
/// Xᵀ·[X Y] (p × (p+q)) to the accumulator with one `gemm` (nalgebra hands Dyn products with
/// every side > 5 to `matrixmultiply`, which picks AVX/FMA kernels at run time), reading the
/// block through strides, so nothing is transposed. For p ≤ 5, where nalgebra would not use
/// `matrixmultiply`, the product is Vᵀ·V ((p+q)², still one call). diag(YᵀY) is summed apart.
pub struct NormalEquations {
    p: usize,
    q: usize,
    /// Xᵀ·[X Y] (p × (p+q)), or Vᵀ·V ((p+q)²) when `square`.
    gram: DMatrix<f64>,
    square: bool,
    yty: Vec<f64>,
    rows: usize,
    stage: Vec<f64>,
    fill: usize,
}

/// The finished sums.
pub struct Normal {
    pub xtx: DMatrix<f64>,
    pub xty: DMatrix<f64>,
    pub yty: Vec<f64>,
    pub rows: usize,
}

impl NormalEquations {
    pub fn new(p: usize, q: usize) -> Self {
        let square = p <= 5;
        NormalEquations {
            p,
            q,
            gram: DMatrix::zeros(if square { p + q } else { p }, p + q),
            square,
            yty: vec![0.0; q],
            rows: 0,
            stage: vec![0.0; BLOCK * (p + q)],
            fill: 0,
        }
    }

    /// Adds one row: `fill(x, y)` writes its p features and q targets.
    #[inline]
    pub fn push(&mut self, fill: impl FnOnce(&mut [f64], &mut [f64])) {
        let w = self.p + self.q;
        let row = &mut self.stage[self.fill * w..(self.fill + 1) * w];
        let (x, y) = row.split_at_mut(self.p);
        fill(x, y);
        self.fill += 1;
        if self.fill == BLOCK {
            self.flush();
        }
    }

    fn flush(&mut self) {
        let (p, w, b) = (self.p, self.p + self.q, self.fill);
        if b == 0 {
            return;
        }
        let block = &self.stage[..b * w];
        // The same buffer as V (b × w, row stride w) and as Vᵀ (w × b, column-major).
        let v = DMatrixView::from_slice_with_strides_generic(block, Dyn(b), Dyn(w), Dyn(w), Dyn(1));
        if self.square {
            let vt = DMatrixView::from_slice(block, w, b);
            self.gram.gemm(1.0, &vt, &v, 1.0);
        } else {
            let xt =
                DMatrixView::from_slice_with_strides_generic(block, Dyn(p), Dyn(b), Dyn(1), Dyn(w));
            self.gram.gemm(1.0, &xt, &v, 1.0);
        }
        for row in block.chunks_exact(w) {
            for (acc, y) in self.yty.iter_mut().zip(&row[p..]) {
                *acc += y * y;
            }
        }
        self.rows += b;
        self.fill = 0;
    }

    pub fn finish(mut self) -> Normal {
        self.flush();
        let (p, q) = (self.p, self.q);
        // Symmetrise: gemm's two triangles can differ in the last bit.
        let g = &self.gram;
        let xtx = DMatrix::from_fn(p, p, |i, j| {
            let (a, b) = (i.min(j), i.max(j));
            g[(a, b)]
        });
        Normal {
            xtx,
            xty: g.view((0, p), (p, q)).into_owned(),
            yty: self.yty,
            rows: self.rows,
        }
    }
}

/// Dot product: a plain sequential sum for short vectors (model rows of a few entries, where
/// loop set-up dominates), eight fixed accumulators otherwise (vectorises). The summation
/// order depends only on the length, so results are reproducible.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    if a.len() < 16 {
        let mut s = 0.0;
        for (x, y) in a.iter().zip(b) {
            s += x * y;
        }
        return s;
    }
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// out += Σ_j x_j·(column j of W), with Wᵀ given row-major (`wt[j·o..(j+1)·o]` = column j,
/// o = out.len()). The outputs are independent accumulation chains, so a model row of a few
/// entries runs at throughput instead of at the add latency of one dot product per output;
/// each output still sums over j in order. (Index arithmetic rather than `chunks_exact`, whose
/// length division per call costs more than a small row.)
#[inline]
pub fn accumulate_columns(wt: &[f64], x: &[f64], out: &mut [f64]) {
    let o = out.len();
    for (j, &xj) in x.iter().enumerate() {
        let col = &wt[j * o..(j + 1) * o];
        for i in 0..o {
            out[i] += xj * col[i];
        }
    }
}

/// out = W·x (the first column initialises, so no separate zero fill).
#[inline]
pub fn columns_times(wt: &[f64], x: &[f64], out: &mut [f64]) {
    let o = out.len();
    let Some((&x0, rest)) = x.split_first() else {
        for v in out.iter_mut() {
            *v = 0.0;
        }
        return;
    };
    for i in 0..o {
        out[i] = x0 * wt[i];
    }
    accumulate_columns(&wt[o..], rest, out);
}

/// `dst.copy_from_slice(src)` with the short lengths of state and control rows written out as
/// straight-line moves: a library `memcpy` call per 4-element row costs more than the row's
/// work. (Loops or `copy_from_slice` per length get merged back into one variable-size call.)
#[inline(always)]
pub fn copy(dst: &mut [f64], src: &[f64]) {
    macro_rules! arms {
        ($($k:literal => [$($i:literal)*])*) => {
            match src.len() {
                0 => {}
                $($k => {
                    let (d, s) = (&mut dst[..$k], &src[..$k]);
                    $(d[$i] = s[$i];)*
                })*
                _ => dst.copy_from_slice(src),
            }
        };
    }
    arms!(
        1 => [0]
        2 => [0 1]
        3 => [0 1 2]
        4 => [0 1 2 3]
        5 => [0 1 2 3 4]
        6 => [0 1 2 3 4 5]
        7 => [0 1 2 3 4 5 6]
        8 => [0 1 2 3 4 5 6 7]
    )
}

/// Solves (G + alpha·I)·W = C for symmetric positive semi-definite G by Cholesky of the
/// equilibrated matrix D(G + αI)D + λI, D = diag(G_jj + α)^(-1/2), λ from `LSTSQ_RIDGE`.
/// Equilibration makes the jitter scale-free and keeps Cholesky stable when features differ in
/// scale by many orders (x vs x⁸). A column with G_jj + α = 0 gets coefficient 0.
pub fn solve_spd(g: &DMatrix<f64>, c: &DMatrix<f64>, alpha: f64) -> DMatrix<f64> {
    let p = g.nrows();
    if p == 0 {
        return DMatrix::zeros(0, c.ncols());
    }
    let d: Vec<f64> = (0..p)
        .map(|j| {
            let v = g[(j, j)] + alpha;
            if v > 0.0 && v.is_finite() {
                1.0 / v.sqrt()
            } else {
                0.0
            }
        })
        .collect();
    let scaled = DMatrix::from_fn(p, p, |i, j| {
        let v = g[(i, j)] + if i == j { alpha } else { 0.0 };
        v * d[i] * d[j]
    });
    let rhs = DMatrix::from_fn(p, c.ncols(), |i, k| c[(i, k)] * d[i]);
    let mut lambda = LSTSQ_RIDGE;
    loop {
        let mut m = scaled.clone();
        for j in 0..p {
            m[(j, j)] += lambda;
        }
        if let Some(chol) = m.cholesky() {
            let mut w = chol.solve(&rhs);
            for i in 0..p {
                for k in 0..w.ncols() {
                    w[(i, k)] *= d[i];
                }
            }
            if w.iter().all(|v| v.is_finite()) {
                return w;
            }
        }
        if lambda > 1.0 {
            // Not reachable for finite input (unit diagonal + λ ≥ 1 is diagonally dominant
            // enough); a non-finite Gram gets zero coefficients rather than a panic.
            return DMatrix::zeros(p, c.ncols());
        }
        lambda *= 100.0;
    }
}

/// Least squares from normal equations (`solve_spd` without ridge).
pub fn least_squares(g: &DMatrix<f64>, c: &DMatrix<f64>) -> DMatrix<f64> {
    solve_spd(g, c, 0.0)
}

/// Lasso for one target by cyclic coordinate descent on the Gram matrix, minimising
/// sklearn's objective (1/(2N))·‖y − Xw‖² + α‖w‖₁ without intercept. This is sklearn's
/// `enet_coordinate_descent_gram` with l2 = 0: coordinates in order, stopping when the largest
/// coordinate change is below tol·max|w| and the duality gap is below tol·yᵀy (the gap is
/// also checked at the last sweep), as `Lasso(tol=1e-4, max_iter=1000)` does.
/// `g` = XᵀX, `c` = Xᵀy, `yy` = yᵀy, `rows` = N.
pub fn lasso_gram(
    g: &DMatrix<f64>,
    c: &[f64],
    yy: f64,
    rows: usize,
    alpha: f64,
    max_iter: usize,
    tol: f64,
) -> Vec<f64> {
    let p = g.nrows();
    let a = alpha * rows as f64; // sklearn scales α by N for the unnormalised objective
    let gap_tol = tol * yy;
    let mut w = vec![0.0; p];
    let mut h = vec![0.0; p]; // H = G·w, kept up to date
    for sweep in 0..max_iter {
        let (mut w_max, mut dw_max) = (0.0f64, 0.0f64);
        for j in 0..p {
            let gjj = g[(j, j)];
            if gjj == 0.0 {
                continue;
            }
            let old = w[j];
            let tmp = c[j] - h[j] + gjj * old;
            let new = tmp.signum() * (tmp.abs() - a).max(0.0) / gjj;
            w[j] = new;
            if new != old {
                let delta = new - old;
                for (hi, gij) in h.iter_mut().zip(g.column(j).iter()) {
                    *hi += delta * gij;
                }
            }
            dw_max = dw_max.max((new - old).abs());
            w_max = w_max.max(new.abs());
        }
        if w_max == 0.0 || dw_max / w_max < tol || sweep + 1 == max_iter {
            // Duality gap of the unnormalised problem ½‖y − Xw‖² + a‖w‖₁.
            let dual_norm = (0..p).map(|j| (c[j] - h[j]).abs()).fold(0.0, f64::max);
            let cw = dot(c, &w);
            let r2 = (yy + dot(&w, &h) - 2.0 * cw).max(0.0);
            let (konst, mut gap) = if dual_norm > a {
                let k = a / dual_norm;
                (k, 0.5 * r2 * (1.0 + k * k))
            } else {
                (1.0, r2)
            };
            gap += a * w.iter().map(|v| v.abs()).sum::<f64>() - konst * yy + konst * cw;
            if gap < gap_tol {
                break;
            }
        }
    }
    w
}

/// V·clamp(Λ, lo, hi)·Vᵀ of the symmetric part of `q`: the nearest (Frobenius) symmetric
/// matrix with eigenvalues in [lo, hi].
pub fn project_psd(q: &DMatrix<f64>, lo: f64, hi: f64) -> DMatrix<f64> {
    let sym = (q + q.transpose()) * 0.5;
    let eig = SymmetricEigen::new(sym);
    let vals = DVector::from_iterator(
        eig.eigenvalues.len(),
        eig.eigenvalues.iter().map(|&l| l.clamp(lo, hi)),
    );
    let v = &eig.eigenvectors;
    v * DMatrix::from_diagonal(&vals) * v.transpose()
}

/// Polar decomposition a = O·P (O orthogonal, P symmetric PSD) from the SVD a = UΣVᵀ:
/// O = UVᵀ, P = VΣVᵀ.
pub fn polar(a: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
    let svd = a.clone().svd(true, true);
    let u = svd.u.expect("requested U");
    let vt = svd.v_t.expect("requested Vᵀ");
    let o = &u * &vt;
    let p = vt.transpose() * DMatrix::from_diagonal(&svd.singular_values) * &vt;
    (o, p)
}

/// The orthogonal factor of the polar decomposition (the nearest orthogonal matrix).
pub fn orthogonal_factor(a: &DMatrix<f64>) -> DMatrix<f64> {
    polar(a).0
}

/// max |λ| over the (complex) eigenvalues of a square matrix.
pub fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    if a.nrows() == 0 {
        return 0.0;
    }
    a.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn normal_of(x: &DMatrix<f64>, y: &DMatrix<f64>) -> Normal {
        let mut ne = NormalEquations::new(x.ncols(), y.ncols());
        for r in 0..x.nrows() {
            ne.push(|xr, yr| {
                for j in 0..x.ncols() {
                    xr[j] = x[(r, j)];
                }
                for k in 0..y.ncols() {
                    yr[k] = y[(r, k)];
                }
            });
        }
        ne.finish()
    }

    fn data(rows: usize) -> (DMatrix<f64>, DMatrix<f64>) {
        let x = DMatrix::from_fn(rows, 3, |r, c| {
            ((r * 7 + c * 3) % 11) as f64 - 5.0 + c as f64
        });
        let w = DMatrix::from_row_slice(3, 2, &[1.0, -2.0, 0.5, 0.0, 3.0, 0.25]);
        let y = &x * &w;
        (x, y)
    }

    #[test]
    fn normal_equations_match_dense_products_across_blocks() {
        let (x, y) = data(3 * BLOCK + 5);
        // p = 3 takes the square Vᵀ·V path, p = 8 the Xᵀ·[X Y] one.
        let wide = DMatrix::from_fn(x.nrows(), 8, |r, c| {
            x[(r, c % 3)] * (1.0 + c as f64) + c as f64
        });
        for x in [x, wide] {
            let ne = normal_of(&x, &y);
            assert_eq!(ne.rows, x.nrows());
            assert!((ne.xtx - x.transpose() * &x).amax() < 1e-9);
            assert!((ne.xty - x.transpose() * &y).amax() < 1e-9);
            assert!((ne.yty[1] - y.column(1).norm_squared()).abs() < 1e-9);
        }
    }

    #[test]
    fn least_squares_recovers_exact_coefficients_and_zero_columns() {
        let (x, y) = data(50);
        let ne = normal_of(&x, &y);
        let w = least_squares(&ne.xtx, &ne.xty);
        let expect = DMatrix::from_row_slice(3, 2, &[1.0, -2.0, 0.5, 0.0, 3.0, 0.25]);
        assert!((w - expect).amax() < 1e-8);
        // An all-zero feature gets a zero coefficient instead of a failure.
        let x0 = DMatrix::from_fn(20, 2, |r, c| if c == 0 { r as f64 } else { 0.0 });
        let y0 = DMatrix::from_fn(20, 1, |r, _| 2.0 * r as f64);
        let ne = normal_of(&x0, &y0);
        let w = least_squares(&ne.xtx, &ne.xty);
        assert!((w[(0, 0)] - 2.0).abs() < 1e-9 && w[(1, 0)] == 0.0);
    }

    #[test]
    fn lasso_zero_for_large_alpha_and_least_squares_for_tiny_alpha() {
        let (x, y) = data(60);
        let ne = normal_of(&x, &y);
        let c: Vec<f64> = ne.xty.column(0).iter().copied().collect();
        let zero = lasso_gram(&ne.xtx, &c, ne.yty[0], ne.rows, 1e6, 1000, 1e-4);
        assert!(zero.iter().all(|&v| v == 0.0));
        let ls = lasso_gram(&ne.xtx, &c, ne.yty[0], ne.rows, 1e-12, 100_000, 1e-12);
        for (a, b) in ls.iter().zip([1.0, 0.5, 3.0]) {
            assert!((a - b).abs() < 1e-6, "{ls:?}");
        }
    }

    #[test]
    fn lasso_on_an_orthogonal_design_is_soft_thresholding() {
        // XᵀX = N·I: the minimiser of (1/(2N))‖y − Xw‖² + α‖w‖₁ is w_j = S(x_jᵀy/N, α).
        let rows = 8;
        let x = DMatrix::from_fn(rows, 2, |r, c| match c {
            0 => 1.0,
            _ => {
                if r % 2 == 0 {
                    1.0
                } else {
                    -1.0
                }
            }
        });
        let y = DMatrix::from_fn(rows, 1, |r, _| 3.0 + if r % 2 == 0 { 0.5 } else { -0.5 });
        let ne = normal_of(&x, &y);
        let c: Vec<f64> = ne.xty.column(0).iter().copied().collect();
        let w = lasso_gram(&ne.xtx, &c, ne.yty[0], rows, 0.2, 1000, 1e-12);
        assert!(
            (w[0] - 2.8).abs() < 1e-12 && (w[1] - 0.3).abs() < 1e-12,
            "{w:?}"
        );
        let w = lasso_gram(&ne.xtx, &c, ne.yty[0], rows, 1.0, 1000, 1e-12);
        assert!((w[0] - 2.0).abs() < 1e-12 && w[1] == 0.0, "{w:?}");
    }

    #[test]
    fn projections_and_spectral_radius() {
        let a = DMatrix::from_row_slice(2, 2, &[1.2, 0.3, -0.1, 0.9]);
        let (o, p) = polar(&a);
        assert!((&o * &p - &a).amax() < 1e-12);
        assert!((o.transpose() * &o - DMatrix::identity(2, 2)).amax() < 1e-12);
        let pp = project_psd(&p, 0.0, 0.5);
        let eig = SymmetricEigen::new(pp).eigenvalues;
        assert!(eig.iter().all(|&l| (-1e-12..=0.5 + 1e-12).contains(&l)));
        let rot = DMatrix::from_row_slice(2, 2, &[0.0, -2.0, 2.0, 0.0]);
        assert!((spectral_radius(&rot) - 2.0).abs() < 1e-12);
    }
}
