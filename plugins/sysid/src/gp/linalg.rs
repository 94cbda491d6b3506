//! Dense symmetric positive-definite algebra for the GPs, blocked so that nearly all the flops
//! run through nalgebra's `gemm` (matrixmultiply). nalgebra's own `cholesky().inverse()` is
//! column-by-column and ~10× slower at N = 1000, which decides the exact GP's fit time.

use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut};

/// Block size: large enough for gemm to reach its speed, small enough for the unblocked parts.
const BLOCK: usize = 64;

/// Overwrites the lower triangle of `a` (SPD; the upper triangle is never read) with its
/// Cholesky factor L (A = L Lᵀ) and zeroes the upper triangle. Right-looking blocked
/// algorithm (Golub & Van Loan 2013, §4.2). `false` when a pivot is not positive.
pub fn cholesky_in_place(a: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    debug_assert_eq!(n, a.ncols());
    let mut k = 0;
    while k < n {
        let b = BLOCK.min(n - k);
        if !cholesky_unblocked(a.view_mut((k, k), (b, b))) {
            return false;
        }
        let rest = n - k - b;
        if rest > 0 {
            // Panel: L21 = A21 L11⁻ᵀ.
            let l11_inv_t = inverse_lower(a.view((k, k), (b, b))).transpose();
            let a21 = a.view((k + b, k), (rest, b)).clone_owned();
            let mut l21 = DMatrix::zeros(rest, b);
            l21.gemm(1.0, &a21, &l11_inv_t, 0.0);
            a.view_mut((k + b, k), (rest, b)).copy_from(&l21);
            // Trailing update of the lower triangle only: A22 −= L21 L21ᵀ, one block column
            // at a time so the upper triangle costs nothing.
            let l21_t = l21.transpose();
            let mut j = 0;
            while j < rest {
                let bj = BLOCK.min(rest - j);
                let mut target = a.view_mut((k + b + j, k + b + j), (rest - j, bj));
                target.gemm(-1.0, &l21.rows(j, rest - j), &l21_t.columns(j, bj), 1.0);
                j += bj;
            }
        }
        k += b;
    }
    for j in 1..n {
        for i in 0..j {
            a[(i, j)] = 0.0;
        }
    }
    true
}

fn cholesky_unblocked(mut a: DMatrixViewMut<f64>) -> bool {
    let n = a.nrows();
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= a[(j, k)] * a[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let l = d.sqrt();
        a[(j, j)] = l;
        for i in j + 1..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= a[(i, k)] * a[(j, k)];
            }
            a[(i, j)] = s / l;
        }
    }
    true
}

/// L⁻¹ of a lower-triangular L (only its lower triangle is read).
pub fn inverse_lower(l: DMatrixView<f64>) -> DMatrix<f64> {
    let mut out = DMatrix::zeros(l.nrows(), l.nrows());
    inverse_lower_into(l, &mut out);
    out
}

fn inverse_lower_unblocked(l: DMatrixView<f64>) -> DMatrix<f64> {
    let n = l.nrows();
    let mut x = DMatrix::zeros(n, n);
    for j in 0..n {
        x[(j, j)] = 1.0 / l[(j, j)];
        for i in j + 1..n {
            let mut s = 0.0;
            for k in j..i {
                s += l[(i, k)] * x[(k, j)];
            }
            x[(i, j)] = -s / l[(i, i)];
        }
    }
    x
}

/// L⁻¹ into `out` (n × n, overwritten), by block rows: X_II = L_II⁻¹ and, for C < I,
/// X_IC = −X_II Σ_{C ≤ K < I} L_IK X_KC, one product per block pair, n³/3 flops in all.
pub fn inverse_lower_into(l: DMatrixView<f64>, out: &mut DMatrix<f64>) {
    let n = l.nrows();
    if out.shape() != (n, n) {
        *out = DMatrix::zeros(n, n);
    } else {
        out.fill(0.0);
    }
    let mut sum = DMatrix::zeros(BLOCK, BLOCK);
    let mut i0 = 0;
    while i0 < n {
        let bi = BLOCK.min(n - i0);
        let x_ii = inverse_lower_unblocked(l.view((i0, i0), (bi, bi)));
        out.view_mut((i0, i0), (bi, bi)).copy_from(&x_ii);
        let mut c0 = 0;
        while c0 < i0 {
            let bc = BLOCK.min(i0 - c0);
            let mut t = sum.view_mut((0, 0), (bi, bc));
            t.gemm(
                1.0,
                &l.view((i0, c0), (bi, i0 - c0)),
                &out.view((c0, c0), (i0 - c0, bc)),
                0.0,
            );
            let t = t.clone_owned();
            out.view_mut((i0, c0), (bi, bc)).gemm(-1.0, &x_ii, &t, 0.0);
            c0 += bc;
        }
        i0 += bi;
    }
}

/// The lower triangle of A⁻¹ = L⁻ᵀ L⁻¹ from `l_inv` = L⁻¹ (upper triangle left zero).
#[cfg(test)]
pub fn spd_inverse_lower(l_inv: &DMatrix<f64>) -> DMatrix<f64> {
    let (mut out, mut t) = (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0));
    spd_inverse_lower_into(l_inv, &mut t, &mut out);
    out
}

/// As `spd_inverse_lower`, into `out`, with `t` as scratch for L⁻ᵀ. Block (R, C), R ≥ C, is
/// Σ_{K ≥ R} X_KRᵀ X_KC = (Xᵀ)[R, R..] X[R.., C] (rows of X above R vanish): n³/3 flops.
pub fn spd_inverse_lower_into(l_inv: &DMatrix<f64>, t: &mut DMatrix<f64>, out: &mut DMatrix<f64>) {
    let n = l_inv.nrows();
    if t.shape() != (n, n) {
        *t = DMatrix::zeros(n, n);
    }
    l_inv.transpose_to(t);
    if out.shape() != (n, n) {
        *out = DMatrix::zeros(n, n);
    } else {
        out.fill(0.0);
    }
    let mut c0 = 0;
    while c0 < n {
        let bc = BLOCK.min(n - c0);
        let mut r0 = c0;
        while r0 < n {
            let br = BLOCK.min(n - r0);
            out.view_mut((r0, c0), (br, bc)).gemm(
                1.0,
                &t.view((r0, r0), (br, n - r0)),
                &l_inv.view((r0, c0), (n - r0, bc)),
                0.0,
            );
            r0 += br;
        }
        c0 += bc;
    }
    // Diagonal blocks were computed whole: clear their strict upper parts.
    for c in 1..n {
        for r in (c / BLOCK) * BLOCK..c {
            out[(r, c)] = 0.0;
        }
    }
}

/// Solves L x = b in place (forward substitution).
pub fn solve_lower(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = l.nrows();
    for j in 0..n {
        b[j] /= l[(j, j)];
        let bj = b[j];
        let col = l.column(j);
        for i in j + 1..n {
            b[i] -= col[i] * bj;
        }
    }
}

/// Solves Lᵀ x = b in place (back substitution).
pub fn solve_lower_transpose(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = l.nrows();
    for j in (0..n).rev() {
        let col = l.column(j);
        let mut s = b[j];
        for i in j + 1..n {
            s -= col[i] * b[i];
        }
        b[j] = s / l[(j, j)];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize) -> DMatrix<f64> {
        let x = DMatrix::from_fn(n, 3, |i, j| ((i * 37 + j * 11) % 17) as f64 / 7.0);
        DMatrix::from_fn(n, n, |i, j| {
            let d: f64 = (0..3).map(|c| (x[(i, c)] - x[(j, c)]).powi(2)).sum();
            (-0.5 * d).exp() + if i == j { 0.1 } else { 0.0 }
        })
    }

    #[test]
    fn gp_linalg_blocked_factor_and_inverse_match_nalgebra() {
        for n in [1, 5, 64, 65, 150, 301] {
            let a = spd(n);
            let mut l = a.clone();
            assert!(cholesky_in_place(&mut l));
            let reference = a.clone().cholesky().unwrap().l();
            assert!((&l - &reference).abs().max() < 1e-10, "n = {n}");
            let l_inv = inverse_lower(l.view((0, 0), (n, n)));
            assert!((&l_inv * &l - DMatrix::identity(n, n)).abs().max() < 1e-9);
            let inv = spd_inverse_lower(&l_inv);
            let full = DMatrix::from_fn(n, n, |i, j| inv[(i.max(j), i.min(j))]);
            assert!((&full * &a - DMatrix::identity(n, n)).abs().max() < 1e-8);
            let mut b: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
            let orig = b.clone();
            solve_lower(&l, &mut b);
            solve_lower_transpose(&l, &mut b);
            let back = &a * DMatrix::from_column_slice(n, 1, &b);
            assert!(back.iter().zip(&orig).all(|(x, y)| (x - y).abs() < 1e-9));
        }
        let mut bad = DMatrix::from_element(3, 3, 1.0);
        bad[(2, 2)] = 0.5;
        assert!(!cholesky_in_place(&mut bad));
    }
}

#[cfg(test)]
mod timing {
    use super::*;

    #[test]
    #[ignore]
    fn gp_timing_linalg() {
        for n in [500, 1000, 2000] {
            let x = DMatrix::from_fn(n, 3, |i, j| ((i * 37 + j * 11) % 17) as f64 / 7.0);
            let a = DMatrix::from_fn(n, n, |i, j| {
                let d: f64 = (0..3).map(|c| (x[(i, c)] - x[(j, c)]).powi(2)).sum();
                (-0.5 * d).exp() + if i == j { 0.1 } else { 0.0 }
            });
            let t = std::time::Instant::now();
            let mut l = a.clone();
            assert!(cholesky_in_place(&mut l));
            let t1 = t.elapsed();
            let li = inverse_lower(l.view((0, 0), (n, n)));
            let t2 = t.elapsed();
            let ki = spd_inverse_lower(&li);
            let t3 = t.elapsed();
            eprintln!(
                "n {n}: chol {t1:?} inv_l {:?} k_inv {:?} {}",
                t2 - t1,
                t3 - t2,
                ki[(0, 0)]
            );
        }
    }
}
