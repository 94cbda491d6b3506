//! The box-constrained QP of Tassa, Mansard & Todorov 2014 ("Control-limited differential
//! dynamic programming"): minimise ½xᵀHx + gᵀx subject to lower ≤ x ≤ upper by projected
//! Newton steps with an Armijo line search, warm-started. The free set at the solution and
//! the Cholesky factor of H restricted to it give iLQR's feedback rows (clamped rows are zero).
//!
//! Sizes are the number of controls m (small); all buffers are preallocated.

// Row-major matrix arithmetic reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

const MAX_ITER: usize = 100;
const MIN_GRAD: f64 = 1e-8;
const MIN_REL_IMPROVE: f64 = 1e-8;
const STEP_DEC: f64 = 0.6;
const MIN_STEP: f64 = 1e-22;
const ARMIJO: f64 = 0.1;

pub(crate) struct BoxQp {
    m: usize,
    /// The solution.
    pub x: Vec<f64>,
    grad: Vec<f64>,
    search: Vec<f64>,
    candidate: Vec<f64>,
    clamped: Vec<bool>,
    old_clamped: Vec<bool>,
    /// Indices of the free dimensions at the solution; `chol` factors H over them.
    free: Vec<usize>,
    chol: Vec<f64>,
    rhs: Vec<f64>,
}

/// In-place Cholesky of the k × k block `a` (row-major, stride k): lower triangle L with
/// A = L Lᵀ. False when A is not positive definite.
fn cholesky(a: &mut [f64], k: usize) -> bool {
    for j in 0..k {
        let mut s = a[j * k + j];
        for p in 0..j {
            s -= a[j * k + p] * a[j * k + p];
        }
        if !(s > 0.0 && s.is_finite()) {
            return false;
        }
        let l = s.sqrt();
        a[j * k + j] = l;
        for i in j + 1..k {
            let mut s = a[i * k + j];
            for p in 0..j {
                s -= a[i * k + p] * a[j * k + p];
            }
            a[i * k + j] = s / l;
        }
    }
    true
}

/// Solves L Lᵀ y = b in place (L from `cholesky`).
fn chol_solve(l: &[f64], k: usize, b: &mut [f64]) {
    for i in 0..k {
        let mut s = b[i];
        for p in 0..i {
            s -= l[i * k + p] * b[p];
        }
        b[i] = s / l[i * k + i];
    }
    for i in (0..k).rev() {
        let mut s = b[i];
        for p in i + 1..k {
            s -= l[p * k + i] * b[p];
        }
        b[i] = s / l[i * k + i];
    }
}

fn value(h: &[f64], g: &[f64], x: &[f64], m: usize) -> f64 {
    let mut v = 0.0;
    for i in 0..m {
        let mut hx = 0.0;
        for j in 0..m {
            hx += h[i * m + j] * x[j];
        }
        v += x[i] * (g[i] + 0.5 * hx);
    }
    v
}

impl BoxQp {
    pub fn new(m: usize) -> Self {
        BoxQp {
            m,
            x: vec![0.0; m],
            grad: vec![0.0; m],
            search: vec![0.0; m],
            candidate: vec![0.0; m],
            clamped: vec![false; m],
            old_clamped: vec![false; m],
            free: Vec::with_capacity(m),
            chol: vec![0.0; m * m],
            rhs: vec![0.0; m],
        }
    }

    fn gradient(&mut self, h: &[f64], g: &[f64]) {
        let m = self.m;
        for i in 0..m {
            let mut s = g[i];
            for j in 0..m {
                s += h[i * m + j] * self.x[j];
            }
            self.grad[i] = s;
        }
    }

    /// Factors H over the free set (`clamped` false); false when that block is not PD.
    fn factor_free(&mut self, h: &[f64]) -> bool {
        let m = self.m;
        self.free.clear();
        for i in 0..m {
            if !self.clamped[i] {
                self.free.push(i);
            }
        }
        let k = self.free.len();
        for (a, &i) in self.free.iter().enumerate() {
            for (b, &j) in self.free.iter().enumerate() {
                self.chol[a * k + b] = h[i * m + j];
            }
        }
        cholesky(&mut self.chol[..k * k], k)
    }

    fn set_clamped(&mut self, lower: &[f64], upper: &[f64]) {
        for i in 0..self.m {
            self.clamped[i] = (self.x[i] == lower[i] && self.grad[i] > 0.0)
                || (self.x[i] == upper[i] && self.grad[i] < 0.0);
        }
    }

    /// Solves the QP from the warm start `x0` (clamped into the box). False when H is not
    /// positive definite over the free set (the caller raises its regularisation).
    pub fn solve(
        &mut self,
        h: &[f64],
        g: &[f64],
        lower: &[f64],
        upper: &[f64],
        x0: &[f64],
    ) -> bool {
        let m = self.m;
        for i in 0..m {
            self.x[i] = x0[i].clamp(lower[i], upper[i]);
            if !self.x[i].is_finite() {
                self.x[i] = 0.0f64.clamp(lower[i], upper[i]);
            }
        }
        let mut val = value(h, g, &self.x, m);
        let mut old_val = f64::INFINITY;
        self.clamped.fill(false);
        let mut factored = false;
        for iter in 0..MAX_ITER {
            if iter > 0 && (old_val - val) < MIN_REL_IMPROVE * old_val.abs() {
                break;
            }
            old_val = val;
            self.gradient(h, g);
            self.old_clamped.copy_from_slice(&self.clamped);
            self.set_clamped(lower, upper);
            if self.clamped.iter().all(|&c| c) {
                break;
            }
            if !factored || self.clamped != self.old_clamped {
                if !self.factor_free(h) {
                    return false;
                }
                factored = true;
            }
            let gnorm: f64 = self
                .free
                .iter()
                .map(|&i| self.grad[i] * self.grad[i])
                .sum::<f64>()
                .sqrt();
            if gnorm < MIN_GRAD {
                break;
            }
            // Newton step on the free dimensions with the clamped ones held:
            // search_f = −H_ff⁻¹ (g + H x_clamped)_f − x_f.
            let k = self.free.len();
            for (a, &i) in self.free.iter().enumerate() {
                let mut s = g[i];
                for j in 0..m {
                    if self.clamped[j] {
                        s += h[i * m + j] * self.x[j];
                    }
                }
                self.rhs[a] = s;
            }
            chol_solve(&self.chol[..k * k], k, &mut self.rhs[..k]);
            self.search.fill(0.0);
            for (a, &i) in self.free.iter().enumerate() {
                self.search[i] = -self.rhs[a] - self.x[i];
            }
            let sdotg: f64 = (0..m).map(|i| self.search[i] * self.grad[i]).sum();
            if sdotg >= 0.0 {
                break;
            }
            let mut step = 1.0;
            let mut accepted = false;
            loop {
                for i in 0..m {
                    self.candidate[i] =
                        (self.x[i] + step * self.search[i]).clamp(lower[i], upper[i]);
                }
                let vc = value(h, g, &self.candidate, m);
                if (vc - old_val) / (step * sdotg) >= ARMIJO {
                    val = vc;
                    accepted = true;
                    break;
                }
                step *= STEP_DEC;
                if step < MIN_STEP {
                    break;
                }
            }
            if !accepted {
                break;
            }
            self.x.copy_from_slice(&self.candidate);
        }
        // The free set at the solution, factored for the feedback gains.
        self.gradient(h, g);
        self.set_clamped(lower, upper);
        self.factor_free(h)
    }

    /// Feedback rows K = −H_ff⁻¹ B_f for the free rows of `b` (m × cols, row-major) into
    /// `out` (m × cols); clamped rows are zero.
    pub fn feedback(&mut self, b: &[f64], cols: usize, out: &mut [f64]) {
        out.fill(0.0);
        let k = self.free.len();
        for c in 0..cols {
            for (a, &i) in self.free.iter().enumerate() {
                self.rhs[a] = b[i * cols + c];
            }
            chol_solve(&self.chol[..k * k], k, &mut self.rhs[..k]);
            for (a, &i) in self.free.iter().enumerate() {
                out[i * cols + c] = -self.rhs[a];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force over a fine grid of the 2-D box.
    fn grid_min(h: &[f64], g: &[f64], lo: &[f64], hi: &[f64]) -> (f64, [f64; 2]) {
        let mut best = (f64::INFINITY, [0.0; 2]);
        let steps = 800;
        for a in 0..=steps {
            for b in 0..=steps {
                let x = [
                    lo[0] + (hi[0] - lo[0]) * a as f64 / steps as f64,
                    lo[1] + (hi[1] - lo[1]) * b as f64 / steps as f64,
                ];
                let v = value(h, g, &x, 2);
                if v < best.0 {
                    best = (v, x);
                }
            }
        }
        best
    }

    #[test]
    fn solves_box_qps_like_brute_force() {
        let h = [2.0, 0.9, 0.9, 1.0];
        let cases: [([f64; 2], [f64; 2], [f64; 2]); 4] = [
            ([1.0, -3.0], [-1.0, -1.0], [1.0, 1.0]),
            ([-5.0, -5.0], [-1.0, -1.0], [1.0, 1.0]),
            ([0.1, 0.2], [-1.0, -1.0], [1.0, 1.0]),
            ([3.0, -0.5], [-0.2, 0.0], [0.5, 2.0]),
        ];
        let mut qp = BoxQp::new(2);
        for (g, lo, hi) in cases {
            assert!(qp.solve(&h, &g, &lo, &hi, &[0.0, 0.0]));
            let (v, x) = grid_min(&h, &g, &lo, &hi);
            let got = value(&h, &g, &qp.x, 2);
            assert!(got <= v + 1e-9, "{got} > {v} at {:?} vs {x:?}", qp.x);
            for i in 0..2 {
                assert!(qp.x[i] >= lo[i] && qp.x[i] <= hi[i]);
            }
        }
        // Unconstrained: the Newton solution, and K = −H⁻¹B on all rows.
        assert!(qp.solve(&h, &[1.0, 1.0], &[-1e9; 2], &[1e9; 2], &[0.3, 0.3]));
        let det = 2.0 - 0.81;
        let exact = [-(1.0 - 0.9) / det, -(2.0 - 0.9) / det];
        assert!((qp.x[0] - exact[0]).abs() < 1e-9 && (qp.x[1] - exact[1]).abs() < 1e-9);
        let mut k = [0.0; 2];
        qp.feedback(&[1.0, 0.0], 1, &mut k);
        assert!((k[0] + 1.0 / det).abs() < 1e-12 && (k[1] - 0.9 / det).abs() < 1e-12);
        // Clamped rows get no feedback.
        assert!(qp.solve(&h, &[-10.0, 0.0], &[-1.0, -1.0], &[1.0, 1.0], &[0.0, 0.0]));
        assert_eq!(qp.x[0], 1.0);
        qp.feedback(&[1.0, 1.0], 1, &mut k);
        assert_eq!(k[0], 0.0);
        assert!((k[1] + 1.0).abs() < 1e-12);
        // Not positive definite.
        assert!(!qp.solve(
            &[1.0, 0.0, 0.0, -1.0],
            &[0.0, 0.0],
            &[-1e9; 2],
            &[1e9; 2],
            &[0.0; 2]
        ));
    }
}
