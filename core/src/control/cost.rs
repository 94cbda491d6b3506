//! Costs of an optimal control problem (reference.md §3): quadratic, threshold, box-threshold,
//! and sums. A trajectory's cost is integrated: J = Σ_t dt·l(x_t, u_t) + φ(x_T).
//!
//! Costs see the observation x (the first n entries of a model state) and the control u.

use crate::{Error, Result};

/// Derivatives of a stage cost at (x, u), row-major: lx (n), lu (m), lxx (n×n), luu (m×m),
/// lux (m×n).
#[derive(Clone, Debug, Default)]
pub struct CostDerivatives {
    pub lx: Vec<f64>,
    pub lu: Vec<f64>,
    pub lxx: Vec<f64>,
    pub luu: Vec<f64>,
    pub lux: Vec<f64>,
}

impl CostDerivatives {
    pub fn new(n: usize, m: usize) -> Self {
        CostDerivatives {
            lx: vec![0.0; n],
            lu: vec![0.0; m],
            lxx: vec![0.0; n * n],
            luu: vec![0.0; m * m],
            lux: vec![0.0; m * n],
        }
    }
}

pub trait Cost: Send + Sync {
    fn n(&self) -> usize;
    fn m(&self) -> usize;
    /// l(x, u), per unit time.
    fn stage(&self, x: &[f64], u: &[f64]) -> f64;
    /// φ(x_T).
    fn terminal(&self, x: &[f64]) -> f64;
    /// Gradient and Hessian of l at (x, u); None when the cost is not differentiable
    /// (threshold costs), for sampling optimizers only.
    fn stage_derivatives(&self, x: &[f64], u: &[f64], d: &mut CostDerivatives) -> bool;
    /// Gradient (`lx`) and Hessian (`lxx`) of φ at x; false when not differentiable.
    fn terminal_derivatives(&self, x: &[f64], d: &mut CostDerivatives) -> bool;
    /// The quadratic form, when the cost is one (LQR needs it).
    fn as_quadratic(&self) -> Option<&QuadraticCost> {
        None
    }
}

/// (x−g)ᵀQ(x−g) + uᵀRu per unit time, terminal (x−g)ᵀF(x−g); Q, F n×n and R m×m, row-major.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QuadraticCost {
    pub q: Vec<f64>,
    pub r: Vec<f64>,
    pub f: Vec<f64>,
    pub goal: Vec<f64>,
}

fn check_weights(what: &str, w: &[f64], len: usize) -> Result<()> {
    if w.len() != len {
        return Err(Error::invalid(
            "cost",
            what,
            format!("needs {len} entries, got {}", w.len()),
        ));
    }
    if let Some((i, v)) = w.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::invalid(
            "cost",
            format!("{what}[{i}]"),
            format!("must be finite, got {v}"),
        ));
    }
    Ok(())
}

impl QuadraticCost {
    /// Diagonal weights (the QuadCostTransformer's form); each must be finite and ≥ 0.
    pub fn diagonal(q: &[f64], r: &[f64], f: &[f64], goal: &[f64]) -> Result<Self> {
        for (what, w) in [("Q", q), ("R", r), ("F", f)] {
            if let Some((i, v)) = w
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
            {
                return Err(Error::invalid(
                    "cost",
                    format!("{what}[{i}]"),
                    format!("a weight must be finite and ≥ 0, got {v}"),
                ));
            }
        }
        let diag = |w: &[f64]| {
            let k = w.len();
            let mut m = vec![0.0; k * k];
            for i in 0..k {
                m[i * k + i] = w[i];
            }
            m
        };
        Self::new(diag(q), diag(r), diag(f), goal.to_vec())
    }

    pub fn new(q: Vec<f64>, r: Vec<f64>, f: Vec<f64>, goal: Vec<f64>) -> Result<Self> {
        let n = goal.len();
        let m = (r.len() as f64).sqrt() as usize;
        check_weights("Q", &q, n * n)?;
        check_weights("F", &f, n * n)?;
        check_weights("R", &r, m * m)?;
        check_weights("goal", &goal, n)?;
        Ok(QuadraticCost { q, r, f, goal })
    }

    /// (x−g)ᵀW(x−g) without allocating (optimizers call it in their inner loops).
    fn error_form(w: &[f64], x: &[f64], g: &[f64], n: usize) -> f64 {
        let mut s = 0.0;
        for i in 0..n {
            let mut row = 0.0;
            for j in 0..n {
                row += w[i * n + j] * (x[j] - g[j]);
            }
            s += (x[i] - g[i]) * row;
        }
        s
    }

    fn form(w: &[f64], v: &[f64], n: usize) -> f64 {
        let mut s = 0.0;
        for i in 0..n {
            let mut row = 0.0;
            for j in 0..n {
                row += w[i * n + j] * v[j];
            }
            s += v[i] * row;
        }
        s
    }
}

// Row-major matrix arithmetic reads best with explicit indices.
#[allow(clippy::needless_range_loop)]
impl Cost for QuadraticCost {
    fn n(&self) -> usize {
        self.goal.len()
    }
    fn m(&self) -> usize {
        (self.r.len() as f64).sqrt() as usize
    }
    fn stage(&self, x: &[f64], u: &[f64]) -> f64 {
        let n = self.n();
        Self::error_form(&self.q, x, &self.goal, n) + Self::form(&self.r, u, self.m())
    }
    fn terminal(&self, x: &[f64]) -> f64 {
        Self::error_form(&self.f, x, &self.goal, self.n())
    }
    fn stage_derivatives(&self, x: &[f64], u: &[f64], d: &mut CostDerivatives) -> bool {
        let (n, m) = (self.n(), self.m());
        for i in 0..n {
            let mut g = 0.0;
            for j in 0..n {
                // ∂/∂x of eᵀQe = (Q + Qᵀ)e.
                g += (self.q[i * n + j] + self.q[j * n + i]) * (x[j] - self.goal[j]);
                d.lxx[i * n + j] = self.q[i * n + j] + self.q[j * n + i];
            }
            d.lx[i] = g;
        }
        for i in 0..m {
            let mut g = 0.0;
            for j in 0..m {
                g += (self.r[i * m + j] + self.r[j * m + i]) * u[j];
                d.luu[i * m + j] = self.r[i * m + j] + self.r[j * m + i];
            }
            d.lu[i] = g;
        }
        d.lux.fill(0.0);
        true
    }
    fn terminal_derivatives(&self, x: &[f64], d: &mut CostDerivatives) -> bool {
        let n = self.n();
        for i in 0..n {
            let mut g = 0.0;
            for j in 0..n {
                g += (self.f[i * n + j] + self.f[j * n + i]) * (x[j] - self.goal[j]);
                d.lxx[i * n + j] = self.f[i * n + j] + self.f[j * n + i];
            }
            d.lx[i] = g;
        }
        true
    }
    fn as_quadratic(&self) -> Option<&QuadraticCost> {
        Some(self)
    }
}

/// The GaussRegTransformer's cost (reference §3): a quadratic cost plus
/// w·(x−μ)ᵀΣ⁻¹(x−μ) per unit time, with μ and Σ the mean and covariance of the data's states —
/// a pull towards where the model has seen data. P = w·Σ⁻¹ is stored; the terminal cost is the
/// quadratic's alone.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaussRegCost {
    pub quadratic: QuadraticCost,
    /// w·Σ⁻¹, n × n row-major.
    pub precision: Vec<f64>,
    pub mean: Vec<f64>,
}

/// Covariance ridge, relative to the mean variance: a constant state dimension (zero variance)
/// must not make Σ singular.
const COVARIANCE_RIDGE: f64 = 1e-6;

impl GaussRegCost {
    /// μ and Σ (unbiased, as `numpy.cov`) of `states` (rows of n values), P = w·(Σ + εI)⁻¹.
    pub fn fit<'a>(
        quadratic: QuadraticCost,
        states: impl IntoIterator<Item = &'a [f64]>,
        weight: f64,
    ) -> Result<Self> {
        let n = quadratic.n();
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(Error::invalid(
                "GaussRegTransformer",
                "reg_weight",
                format!("must be finite and ≥ 0, got {weight}"),
            ));
        }
        let rows: Vec<&[f64]> = states.into_iter().collect();
        if rows.len() < 2 {
            return Err(Error::invalid(
                "GaussRegTransformer",
                "data",
                format!("needs at least 2 states, got {}", rows.len()),
            ));
        }
        let mut mean = vec![0.0; n];
        for r in &rows {
            for (m, v) in mean.iter_mut().zip(*r) {
                *m += v / rows.len() as f64;
            }
        }
        let mut cov = nalgebra::DMatrix::<f64>::zeros(n, n);
        for r in &rows {
            let e = nalgebra::DVector::from_iterator(n, r.iter().zip(&mean).map(|(v, m)| v - m));
            cov.ger(1.0 / (rows.len() - 1) as f64, &e, &e, 1.0);
        }
        if !cov.iter().all(|v| v.is_finite()) {
            return Err(Error::invalid(
                "GaussRegTransformer",
                "data",
                "the states' covariance is not finite",
            ));
        }
        let ridge = COVARIANCE_RIDGE * (cov.trace() / n as f64).max(1e-12);
        for i in 0..n {
            cov[(i, i)] += ridge;
        }
        let inverse = cov
            .cholesky()
            .ok_or_else(|| {
                Error::invalid(
                    "GaussRegTransformer",
                    "data",
                    "the states' covariance is not positive definite",
                )
            })?
            .inverse();
        let precision = (0..n * n)
            .map(|k| weight * inverse[(k / n, k % n)])
            .collect();
        Ok(GaussRegCost {
            quadratic,
            precision,
            mean,
        })
    }

    pub fn new(quadratic: QuadraticCost, precision: Vec<f64>, mean: Vec<f64>) -> Result<Self> {
        let n = quadratic.n();
        check_weights("gauss_reg.precision", &precision, n * n)?;
        check_weights("gauss_reg.mean", &mean, n)?;
        Ok(GaussRegCost {
            quadratic,
            precision,
            mean,
        })
    }
}

// Row-major matrix arithmetic reads best with explicit indices.
#[allow(clippy::needless_range_loop)]
impl Cost for GaussRegCost {
    fn n(&self) -> usize {
        self.quadratic.n()
    }
    fn m(&self) -> usize {
        self.quadratic.m()
    }
    fn stage(&self, x: &[f64], u: &[f64]) -> f64 {
        self.quadratic.stage(x, u)
            + QuadraticCost::error_form(&self.precision, x, &self.mean, self.n())
    }
    fn terminal(&self, x: &[f64]) -> f64 {
        self.quadratic.terminal(x)
    }
    fn stage_derivatives(&self, x: &[f64], u: &[f64], d: &mut CostDerivatives) -> bool {
        self.quadratic.stage_derivatives(x, u, d);
        let (n, p) = (self.n(), &self.precision);
        for i in 0..n {
            let mut g = 0.0;
            for j in 0..n {
                g += (p[i * n + j] + p[j * n + i]) * (x[j] - self.mean[j]);
                d.lxx[i * n + j] += p[i * n + j] + p[j * n + i];
            }
            d.lx[i] += g;
        }
        true
    }
    fn terminal_derivatives(&self, x: &[f64], d: &mut CostDerivatives) -> bool {
        self.quadratic.terminal_derivatives(x, d)
    }
}

/// 1 per unit time when max over `dims` of |x_i − g_i| exceeds `threshold` (not differentiable).
#[derive(Clone, Debug, PartialEq)]
pub struct ThresholdCost {
    pub n: usize,
    pub m: usize,
    pub dims: Vec<usize>,
    pub goal: Vec<f64>,
    pub threshold: f64,
}

impl Cost for ThresholdCost {
    fn n(&self) -> usize {
        self.n
    }
    fn m(&self) -> usize {
        self.m
    }
    fn stage(&self, x: &[f64], _u: &[f64]) -> f64 {
        let outside = self
            .dims
            .iter()
            .zip(&self.goal)
            .any(|(&i, g)| (x[i] - g).abs() > self.threshold);
        f64::from(u8::from(outside))
    }
    fn terminal(&self, _x: &[f64]) -> f64 {
        0.0
    }
    fn stage_derivatives(&self, _: &[f64], _: &[f64], _: &mut CostDerivatives) -> bool {
        false
    }
    fn terminal_derivatives(&self, _: &[f64], _: &mut CostDerivatives) -> bool {
        false
    }
}

/// 1 per unit time outside lower ≤ x ≤ upper (not differentiable).
#[derive(Clone, Debug, PartialEq)]
pub struct BoxThresholdCost {
    pub m: usize,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

impl Cost for BoxThresholdCost {
    fn n(&self) -> usize {
        self.lower.len()
    }
    fn m(&self) -> usize {
        self.m
    }
    fn stage(&self, x: &[f64], _u: &[f64]) -> f64 {
        let outside = x
            .iter()
            .zip(self.lower.iter().zip(&self.upper))
            .any(|(v, (lo, hi))| v < lo || v > hi);
        f64::from(u8::from(outside))
    }
    fn terminal(&self, _x: &[f64]) -> f64 {
        0.0
    }
    fn stage_derivatives(&self, _: &[f64], _: &[f64], _: &mut CostDerivatives) -> bool {
        false
    }
    fn terminal_derivatives(&self, _: &[f64], _: &mut CostDerivatives) -> bool {
        false
    }
}

/// Σ_k l_k: differentiable when every term is.
pub struct SumCost {
    pub terms: Vec<Box<dyn Cost>>,
    scratch_n: usize,
    scratch_m: usize,
}

impl SumCost {
    pub fn new(terms: Vec<Box<dyn Cost>>) -> Result<Self> {
        let first = terms
            .first()
            .ok_or_else(|| Error::invalid("cost", "sum", "needs at least one term"))?;
        let (n, m) = (first.n(), first.m());
        if terms.iter().any(|t| t.n() != n || t.m() != m) {
            return Err(Error::invalid(
                "cost",
                "sum",
                "terms of different dimensions",
            ));
        }
        Ok(SumCost {
            terms,
            scratch_n: n,
            scratch_m: m,
        })
    }
}

fn add_into(total: &mut CostDerivatives, part: &CostDerivatives) {
    for (a, b) in [
        (&mut total.lx, &part.lx),
        (&mut total.lu, &part.lu),
        (&mut total.lxx, &part.lxx),
        (&mut total.luu, &part.luu),
        (&mut total.lux, &part.lux),
    ] {
        for (x, y) in a.iter_mut().zip(b) {
            *x += y;
        }
    }
}

fn zero(d: &mut CostDerivatives) {
    for v in [&mut d.lx, &mut d.lu, &mut d.lxx, &mut d.luu, &mut d.lux] {
        v.fill(0.0);
    }
}

impl Cost for SumCost {
    fn n(&self) -> usize {
        self.scratch_n
    }
    fn m(&self) -> usize {
        self.scratch_m
    }
    fn stage(&self, x: &[f64], u: &[f64]) -> f64 {
        self.terms.iter().map(|t| t.stage(x, u)).sum()
    }
    fn terminal(&self, x: &[f64]) -> f64 {
        self.terms.iter().map(|t| t.terminal(x)).sum()
    }
    fn stage_derivatives(&self, x: &[f64], u: &[f64], d: &mut CostDerivatives) -> bool {
        zero(d);
        let mut part = CostDerivatives::new(self.n(), self.m());
        for t in &self.terms {
            if !t.stage_derivatives(x, u, &mut part) {
                return false;
            }
            add_into(d, &part);
        }
        true
    }
    fn terminal_derivatives(&self, x: &[f64], d: &mut CostDerivatives) -> bool {
        zero(d);
        let mut part = CostDerivatives::new(self.n(), self.m());
        for t in &self.terms {
            if !t.terminal_derivatives(x, &mut part) {
                return false;
            }
            add_into(d, &part);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_reg_fits_the_data_and_adds_its_precision() {
        // States (1, 0), (3, 0), (2, 2), (2, −2): μ = (2, 0), Σ = diag(2/3, 8/3).
        let rows = [[1.0, 0.0], [3.0, 0.0], [2.0, 2.0], [2.0, -2.0]];
        let quad = QuadraticCost::diagonal(&[1.0, 0.0], &[0.5], &[1.0, 0.0], &[0.0; 2]).unwrap();
        let c = GaussRegCost::fit(quad.clone(), rows.iter().map(|r| &r[..]), 2.0).unwrap();
        assert_eq!(c.mean, [2.0, 0.0]);
        let want = [2.0 * 1.5, 0.0, 0.0, 2.0 * 0.375];
        for (p, w) in c.precision.iter().zip(want) {
            assert!((p - w).abs() < 1e-5 * w.max(1.0), "{:?}", c.precision);
        }
        // At x = (2, 1), u = 1: the quadratic's 4 + 0.5 plus 2·(1²/(8/3)) = 0.75.
        let x = [2.0, 1.0];
        assert!((c.stage(&x, &[1.0]) - (4.0 + 0.5 + 0.75)).abs() < 1e-5);
        assert_eq!(c.terminal(&x), quad.terminal(&x));
        // Derivatives against central differences.
        let mut d = CostDerivatives::new(2, 1);
        assert!(c.stage_derivatives(&x, &[1.0], &mut d));
        for i in 0..2 {
            let h = 1e-6;
            let (mut a, mut b) = (x, x);
            a[i] += h;
            b[i] -= h;
            let fd = (c.stage(&a, &[1.0]) - c.stage(&b, &[1.0])) / (2.0 * h);
            assert!((d.lx[i] - fd).abs() < 1e-5, "{i}: {} vs {fd}", d.lx[i]);
        }
        assert!((d.lxx[3] - 2.0 * 0.75).abs() < 1e-5);
        // A constant dimension does not make Σ singular; bad weights are named.
        let flat = [[1.0, 5.0], [2.0, 5.0], [3.0, 5.0]];
        assert!(GaussRegCost::fit(quad.clone(), flat.iter().map(|r| &r[..]), 1.0).is_ok());
        let err = GaussRegCost::fit(quad, rows.iter().map(|r| &r[..]), f64::NAN).unwrap_err();
        assert!(err.to_string().contains("reg_weight"), "{err}");
    }

    #[test]
    fn quadratic_cost_and_its_derivatives() {
        let c = QuadraticCost::diagonal(&[2.0, 1.0], &[0.5], &[3.0, 0.0], &[1.0, 0.0]).unwrap();
        // 2·(3−1)² + 1·1² + 0.5·2² = 8 + 1 + 2.
        assert_eq!(c.stage(&[3.0, 1.0], &[2.0]), 11.0);
        assert_eq!(c.terminal(&[3.0, 1.0]), 12.0);
        let mut d = CostDerivatives::new(2, 1);
        assert!(c.stage_derivatives(&[3.0, 1.0], &[2.0], &mut d));
        assert_eq!(d.lx, [8.0, 2.0]);
        assert_eq!(d.lu, [2.0]);
        assert_eq!(d.lxx, [4.0, 0.0, 0.0, 2.0]);
        assert_eq!(d.luu, [1.0]);
        // Finite differences agree with the gradient of a dense, non-symmetric Q.
        let dense = QuadraticCost::new(
            vec![1.0, 0.3, -0.2, 2.0],
            vec![1.0],
            vec![0.0; 4],
            vec![0.5, -0.5],
        )
        .unwrap();
        let (x, u) = ([0.7, 1.3], [0.2]);
        dense.stage_derivatives(&x, &u, &mut d);
        for i in 0..2 {
            let mut p = x;
            let mut q = x;
            p[i] += 1e-6;
            q[i] -= 1e-6;
            let g = (dense.stage(&p, &u) - dense.stage(&q, &u)) / 2e-6;
            assert!((g - d.lx[i]).abs() < 1e-6, "{g} vs {}", d.lx[i]);
        }
    }

    #[test]
    fn bad_weights_are_named() {
        let e = QuadraticCost::diagonal(&[1.0, -1.0], &[1.0], &[1.0, 1.0], &[0.0, 0.0]);
        assert!(e.unwrap_err().to_string().contains("Q[1]"));
        let e = QuadraticCost::diagonal(&[1.0, 1.0], &[f64::NAN], &[1.0, 1.0], &[0.0, 0.0]);
        assert!(e.unwrap_err().to_string().contains("R[0]"));
    }

    #[test]
    fn threshold_costs_count_and_sums_add() {
        let t = ThresholdCost {
            n: 2,
            m: 1,
            dims: vec![0],
            goal: vec![1.0],
            threshold: 0.5,
        };
        assert_eq!(t.stage(&[1.2, 9.0], &[0.0]), 0.0);
        assert_eq!(t.stage(&[2.0, 0.0], &[0.0]), 1.0);
        let b = BoxThresholdCost {
            m: 1,
            lower: vec![-1.0, f64::NEG_INFINITY],
            upper: vec![1.0, f64::INFINITY],
        };
        assert_eq!(b.stage(&[0.0, 100.0], &[0.0]), 0.0);
        assert_eq!(b.stage(&[1.5, 0.0], &[0.0]), 1.0);
        let q = QuadraticCost::diagonal(&[1.0, 0.0], &[0.0], &[0.0, 0.0], &[0.0, 0.0]).unwrap();
        let s = SumCost::new(vec![Box::new(t), Box::new(q.clone())]).unwrap();
        assert_eq!(s.stage(&[2.0, 0.0], &[0.0]), 1.0 + 4.0);
        let mut d = CostDerivatives::new(2, 1);
        assert!(!s.stage_derivatives(&[2.0, 0.0], &[0.0], &mut d));
        let s = SumCost::new(vec![Box::new(q.clone()), Box::new(q)]).unwrap();
        assert!(s.stage_derivatives(&[2.0, 0.0], &[0.0], &mut d));
        assert_eq!(d.lx, [8.0, 0.0]);
    }
}
