//! Koopman: a linear model z_{t+1} = A·z_t + B·u_t in lifted coordinates z = ψ(x).
//!
//! Lifting ψ of the state only (controls are not lifted, so the model stays linear in u and LQR
//! applies), in AutoMPC's order: x itself (so the observation leads the model state), then if
//! `trig_basis` sin(k·x_i) for every i and cos(k·x_i) for every i, k = 1..=trig_freq, then if
//! `poly_basis` x_i^d for every i, d = 2..=poly_degree. `poly_cross_terms` and
//! `trig_interaction` only offer "false", as in AutoMPC without `allow_cross_terms`.
//!
//! [A B] is fitted on the lifted pairs (ψ(x_t), u_t) → ψ(x_{t+1}) by `method`:
//! - `lstsq`: least squares (normal equations, equilibrated Cholesky, 1e-12 relative ridge;
//!   the reference takes `Y·pinv([Z; U])`).
//! - `lasso`: per lifted output, sklearn's Lasso objective (1/(2N))‖y − [Z U]w‖² + α‖w‖₁ by
//!   cyclic coordinate descent on the Gram matrix (`max_iter` 1000, `tol` 1e-4 as sklearn's
//!   defaults), α = `lasso_alpha`. Without intercept: the reference calls `Lasso()` with its
//!   default `fit_intercept=True` and then drops `intercept_`, so its predictions carry a bias;
//!   we fit the model it actually uses.
//! - `stable`: ρ(A) < 1 by the SOC parametrisation of Mamakoukas et al. (2020), as the
//!   reference's `stabilize_discrete`: A = S⁻¹·O·P·S with S ≻ 0, O orthogonal and P symmetric
//!   with eigenvalues in [0, 1 − 1e-6], so ρ(A) ≤ ‖O·P‖₂ ≤ 1 − 1e-6 (the reference allows
//!   exactly 1); B free. Minimises the training residual by projected fast gradient (see
//!   `stabilize` and `soc` for the differences from the reference: the least-squares fit is
//!   kept when already stable, unit-RMS scaled coordinates, a Lyapunov-based start, the
//!   gradient at the extrapolated point as in standard FGM, 100 iterations instead of 30).
//!   The objective comes from Gram matrices as ½·tr(Δ·G·Δᵀ), Δ = [A B] − [A B]_ls,
//!   G = [Z; U][Z; U]ᵀ/N (exact around the least-squares solution and free of
//!   cancellation), so an iteration costs O(d³) whatever the data size.
//!
//! Model state = z; `state_at` lifts x_t. The predicted next state's lifted coordinates are
//! A·z + B·u, not ψ of the predicted x (the reference does the same), so a rollout stays linear.

use crate::common::to_row_major;
use crate::linalg::{
    accumulate_columns, columns_times, copy, lasso_gram, least_squares, orthogonal_factor, polar,
    project_psd, NormalEquations,
};
use crate::sindy::{basis_options, Basis};
use mpcfolio_core::data::{Dataset, System, Trajectory};
use mpcfolio_core::plugin::{LinearForm, Model, ModelCapabilities, ModelClass};
use mpcfolio_core::space::{ConfigSpace, ValidConfig};
use mpcfolio_core::{Error, Result};
use nalgebra::DMatrix;
use std::sync::Arc;

/// sklearn `Lasso` defaults the reference keeps.
const LASSO_MAX_ITER: usize = 1000;
const LASSO_TOL: f64 = 1e-4;
/// Upper bound on the eigenvalues of P in the stable fit: ρ(A) ≤ this.
pub const STABLE_RADIUS: f64 = 1.0 - 1e-6;

pub fn classes() -> Vec<Arc<dyn ModelClass>> {
    vec![Arc::new(Koopman)]
}

pub struct Koopman;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Method {
    Lstsq,
    Lasso(f64),
    Stable,
}

mpcfolio_core::hyperparameters! {
    /// AutoMPC's Koopman space (`Koopman:` rows of bench/peers/README.md).
    #[derive(Clone, Debug, PartialEq)]
    pub struct KoopmanHyperparameters {
        method: String = categorical(["lstsq", "lasso", "stable"]).default("lstsq"),
        /// Bounded by the space, so a checked configuration needs no second look.
        lasso_alpha: Option<f64> = float(1e-10, 1e2).log().default(1.0) if method in ["lasso"],
        poly_basis: bool = categorical(["true", "false"]).default("false"),
        poly_degree: Option<usize> = int(2, 8).default(3) if poly_basis in ["true"],
        poly_cross_terms: Option<bool> = categorical(["false"]).default("false")
            if poly_basis in ["true"],
        trig_basis: bool = categorical(["true", "false"]).default("false"),
        trig_freq: Option<usize> = int(1, 8).default(1) if trig_basis in ["true"],
        trig_interaction: Option<bool> = categorical(["false"]).default("false")
            if trig_basis in ["true"],
    }
}

fn options(system: &System, config: &ValidConfig) -> Result<(Method, Basis)> {
    let h = KoopmanHyperparameters::from_configuration(config)?;
    let method = match (h.method.as_str(), h.lasso_alpha) {
        ("lstsq", _) => Method::Lstsq,
        ("lasso", Some(alpha)) => Method::Lasso(alpha),
        ("stable", _) => Method::Stable,
        (other, _) => {
            return Err(Error::invalid(
                "configuration",
                "method",
                format!("expected lstsq, lasso (with lasso_alpha) or stable, got {other:?}"),
            ))
        }
    };
    // Only "false" is offered for cross terms (the module notes say why).
    let (poly, trig) = basis_options(h.poly_degree, false, h.trig_freq);
    Ok((method, Basis::new(system.n(), false, poly, trig)))
}

impl ModelClass for Koopman {
    fn name(&self) -> &str {
        "Koopman"
    }

    fn version(&self) -> &str {
        "1.0.0"
    }

    fn description(&self) -> &str {
        "linear model in lifted state coordinates (identity, polynomial, trigonometric), \
         fitted by least squares, Lasso or a stability-constrained least squares"
    }

    fn space(&self) -> ConfigSpace {
        KoopmanHyperparameters::space()
    }

    fn capabilities(&self) -> ModelCapabilities {
        ModelCapabilities {
            analytic_jacobians: true,
            linear: true,
            history: false,
        }
    }

    fn fit(&self, train: &Dataset, config: &ValidConfig, _seed: u64) -> Result<Box<dyn Model>> {
        let system = train.system();
        let (method, basis) = options(system, config)?;
        let (n, m, d) = (system.n(), system.m(), basis.len());
        // Lift each state once per trajectory, then accumulate [z_t, u_t] → z_{t+1}.
        let mut ne = NormalEquations::new(d + m, d);
        let mut lifted = Vec::new();
        for traj in train.trajectories() {
            let len = traj.len();
            lifted.resize(len * d, 0.0);
            let (xs, us) = (&traj.states, &traj.controls);
            for t in 0..len {
                basis.eval(&xs[t * n..(t + 1) * n], &mut lifted[t * d..(t + 1) * d]);
            }
            for t in 0..len.saturating_sub(1) {
                ne.push(|row, y| {
                    copy(&mut row[..d], &lifted[t * d..(t + 1) * d]);
                    copy(&mut row[d..], &us[t * m..(t + 1) * m]);
                    copy(y, &lifted[(t + 1) * d..(t + 2) * d]);
                });
            }
        }
        let normal = ne.finish();
        if normal.rows == 0 {
            return Err(Error::invalid(
                "Koopman",
                "training data",
                "no transitions (every trajectory has a single row)",
            ));
        }
        let ls = || least_squares(&normal.xtx, &normal.xty).transpose();
        let ab = match method {
            Method::Lstsq => ls(),
            Method::Lasso(alpha) => {
                let mut ab = DMatrix::zeros(d, d + m);
                for i in 0..d {
                    let c: Vec<f64> = normal.xty.column(i).iter().copied().collect();
                    let w = lasso_gram(
                        &normal.xtx,
                        &c,
                        normal.yty[i],
                        normal.rows,
                        alpha,
                        LASSO_MAX_ITER,
                        LASSO_TOL,
                    );
                    for (j, v) in w.into_iter().enumerate() {
                        ab[(i, j)] = v;
                    }
                }
                ab
            }
            Method::Stable => {
                let g = &normal.xtx / normal.rows as f64;
                stabilize(&ls(), &g, d)
            }
        };
        Ok(Box::new(KoopmanModel::new(system.clone(), basis, ab)))
    }

    fn load(
        &self,
        system: &System,
        config: &ValidConfig,
        parameters: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        let (_, basis) = options(system, config)?;
        let (d, m) = (basis.len(), system.m());
        let read = |key: &str| -> Result<Vec<f64>> {
            serde_json::from_value(parameters[key].clone())
                .map_err(|_| Error::invalid("Koopman parameters", key, "missing or malformed"))
        };
        let a = crate::common::from_row_major(d, d, &read("A")?, "A")?;
        let b = crate::common::from_row_major(d, m, &read("B")?, "B")?;
        let mut ab = DMatrix::zeros(d, d + m);
        ab.view_mut((0, 0), (d, d)).copy_from(&a);
        ab.view_mut((0, d), (d, m)).copy_from(&b);
        Ok(Box::new(KoopmanModel::new(system.clone(), basis, ab)))
    }
}

// ---- the stable fit (SOC, Mamakoukas et al. 2020) ----

/// The SOC iterate: A = S⁻¹·O·P·S and the control matrix C.
#[derive(Clone)]
struct Soc {
    s: DMatrix<f64>,
    o: DMatrix<f64>,
    p: DMatrix<f64>,
    c: DMatrix<f64>,
}

impl Soc {
    fn a(&self) -> Option<DMatrix<f64>> {
        let s_inv = self.s.clone().cholesky()?.inverse();
        Some(s_inv * &self.o * &self.p * &self.s)
    }

    fn axpy(&self, step: f64, g: &Soc) -> Soc {
        Soc {
            s: &self.s - &g.s * step,
            o: &self.o - &g.o * step,
            p: &self.p - &g.p * step,
            c: &self.c - &g.c * step,
        }
    }

    /// self + beta·(self − prev): the FGM extrapolation.
    fn extrapolate(&self, prev: &Soc, beta: f64) -> Soc {
        let e = |x: &DMatrix<f64>, y: &DMatrix<f64>| x + (x - y) * beta;
        Soc {
            s: e(&self.s, &prev.s),
            o: e(&self.o, &prev.o),
            p: e(&self.p, &prev.p),
            c: e(&self.c, &prev.c),
        }
    }

    /// Projection onto the feasible set: S ⪰ 1e-15·I, O orthogonal, 0 ⪯ P ⪯ STABLE_RADIUS·I.
    fn project(self) -> Soc {
        Soc {
            s: project_psd(&self.s, 1e-15, f64::INFINITY),
            o: orthogonal_factor(&self.o),
            p: project_psd(&self.p, 0.0, STABLE_RADIUS),
            c: self.c,
        }
    }
}

/// ½·tr(Δ·G·Δᵀ), Δ = [A C] − [A C]_ls, and its gradient with respect to [A C].
fn excess(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    ls: &DMatrix<f64>,
    g: &DMatrix<f64>,
    d: usize,
) -> (f64, DMatrix<f64>) {
    let mut delta = ls.clone() * -1.0;
    let m = ls.ncols() - d;
    {
        let mut left = delta.view_mut((0, 0), (d, d));
        left += a;
    }
    {
        let mut right = delta.view_mut((0, d), (d, m));
        right += c;
    }
    let grad = &delta * g;
    let value = 0.5 * delta.component_mul(&grad).sum();
    (value, grad)
}

/// The objective at an iterate (∞ if S is not invertible).
fn objective(x: &Soc, ls: &DMatrix<f64>, g: &DMatrix<f64>, d: usize) -> f64 {
    match x.a() {
        Some(a) => excess(&a, &x.c, ls, g, d).0.max(0.0),
        None => f64::INFINITY,
    }
}

/// Gradients of the objective with respect to (S, O, P, C), as in `stable_koopman.gradients`
/// of the reference: with T = S⁻ᵀ·∂f/∂A, ∂S = −T·Aᵀ + Pᵀ·Oᵀ·T, ∂O = T·Sᵀ·Pᵀ, ∂P = Oᵀ·T·Sᵀ.
fn gradients(x: &Soc, ls: &DMatrix<f64>, g: &DMatrix<f64>, d: usize) -> Option<Soc> {
    let s_inv = x.s.clone().cholesky()?.inverse();
    let a = &s_inv * &x.o * &x.p * &x.s;
    let (_, grad) = excess(&a, &x.c, ls, g, d);
    let m = ls.ncols() - d;
    let ga = grad.view((0, 0), (d, d)).into_owned();
    let gc = grad.view((0, d), (d, m)).into_owned();
    let t = s_inv.transpose() * ga;
    Some(Soc {
        s: -(&t * a.transpose()) + x.p.transpose() * x.o.transpose() * &t,
        o: &t * x.s.transpose() * x.p.transpose(),
        p: x.o.transpose() * &t * x.s.transpose(),
        c: gc,
    })
}

/// P solving the discrete Lyapunov equation AᵀPA − P + I = 0 (ρ(A) < 1), by the doubling
/// iteration P ← P + MᵀPM, M ← M², i.e. P = Σ_k (Aᵀ)^k A^k summed in 2^j blocks.
fn lyapunov(a: &DMatrix<f64>) -> DMatrix<f64> {
    let d = a.nrows();
    let mut p = DMatrix::identity(d, d);
    let mut m = a.clone();
    for _ in 0..64 {
        p += m.transpose() * &p * &m;
        m = &m * &m;
        if m.amax() < 1e-18 || !m.amax().is_finite() {
            break;
        }
    }
    (&p + p.transpose()) * 0.5
}

/// The symmetric square root V·√Λ·Vᵀ of a positive definite matrix.
fn sqrt_spd(p: &DMatrix<f64>) -> DMatrix<f64> {
    let eig = nalgebra::SymmetricEigen::new(p.clone());
    let root = DMatrix::from_diagonal(&eig.eigenvalues.map(|l| l.max(0.0).sqrt()));
    &eig.eigenvectors * root * eig.eigenvectors.transpose()
}

/// [A B] with ρ(A) < 1 close, in the training residual, to the least-squares `ls`
/// (d × (d + m)); `g` = [Z; U][Z; U]ᵀ/N.
///
/// - If ρ(A_ls) ≤ `STABLE_RADIUS` already, the least-squares fit is returned: it is the
///   optimum (the reference runs SOC from S = I regardless and can only lose accuracy).
/// - Otherwise SOC runs in coordinates scaled to unit RMS (z̃ = D·z, ũ = D_u·u): the residual
///   of each lifted coordinate counts relative to its scale (unscaled, x³ ~ 10⁶ would drown
///   the error of x itself), and the Gram matrix is equilibrated. ρ is similarity invariant,
///   so ρ(D⁻¹ÃD) = ρ(Ã) < 1 (exactly; an eigen-solver without balancing, applied to the
///   unscaled A of a lift mixing x and x⁸, can report more).
/// - Start: Â = Ã_ls·(0.999/ρ), S = P^½ with P the Lyapunov solution of Â, O·P₀ = polar
///   of S·Â·S⁻¹ (its norm is < 1, so nothing is clipped): A₀ = Â. The reference starts from
///   S = I and clips the singular values of A_ls, a far worse start for non-normal A (on
///   cart-pole with a cubic lift: training RMSE 3874 that way, 0.371 this way, 0.358 for the
///   unconstrained least squares).
fn stabilize(ls: &DMatrix<f64>, g: &DMatrix<f64>, d: usize) -> DMatrix<f64> {
    let m = ls.ncols() - d;
    // Unit-RMS scaling of inputs [z, u] and outputs z.
    let scale: Vec<f64> = (0..d + m)
        .map(|j| {
            let rms = g[(j, j)].sqrt();
            if rms > 0.0 && rms.is_finite() {
                1.0 / rms
            } else {
                1.0
            }
        })
        .collect();
    let ls_s = DMatrix::from_fn(d, d + m, |i, j| ls[(i, j)] * scale[i] / scale[j]);
    let g_s = DMatrix::from_fn(d + m, d + m, |i, j| g[(i, j)] * scale[i] * scale[j]);
    // ρ of the balanced D·A·D⁻¹ (the same eigenvalues; an unbalanced eigen-solver on A with
    // coordinates x and x⁸ side by side reports rounding noise of order ε·‖A‖).
    let rho = crate::linalg::spectral_radius(&ls_s.view((0, 0), (d, d)).into_owned());
    if rho <= STABLE_RADIUS {
        return ls.clone();
    }
    let w = soc(&ls_s, &g_s, d, 0.999 / rho);
    DMatrix::from_fn(d, d + m, |i, j| w[(i, j)] * scale[j] / scale[i])
}

/// The SOC fast-gradient loop of the reference (`stabilize_discrete`): backtracking by 1.5
/// (up to 100 trials in the first iteration, 20 later), FGM momentum α₀ = 0.5 with one
/// restart when no descent is found; 100 iterations instead of the reference's 30 (each is
/// O(d³) here, and on cart-pole 30 leave a few % of residual on the table).
fn soc(ls: &DMatrix<f64>, g: &DMatrix<f64>, d: usize, shrink: f64) -> DMatrix<f64> {
    const MAX_ITER: usize = 100;
    const LS_SHRINK: f64 = 1.5;
    const LS_MAX: usize = 20;
    const LS_MAX_FIRST: usize = 100;
    const ALPHA0: f64 = 0.5;
    let m = ls.ncols() - d;
    let a0 = ls.view((0, 0), (d, d)).into_owned() * shrink;
    let s = sqrt_spd(&lyapunov(&a0));
    let start = s
        .clone()
        .cholesky()
        .map(|c| &s * &a0 * c.inverse())
        .map(|m0| (s.clone(), m0))
        .unwrap_or_else(|| (DMatrix::identity(d, d), a0.clone()));
    let (o, p) = polar(&start.1);
    let mut x = Soc {
        s: start.0,
        o,
        p: project_psd(&p, 0.0, STABLE_RADIUS),
        c: ls.view((0, d), (d, m)).into_owned(),
    };
    let cond_sq = |s: &DMatrix<f64>| {
        let e = nalgebra::SymmetricEigen::new(s.clone()).eigenvalues;
        let (lo, hi) = e
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
        (hi / lo).powi(2)
    };
    let mut error = objective(&x, ls, g, d);
    let mut step = 1.0 / cond_sq(&x.s);
    let mut alpha = ALPHA0;
    let mut y = x.clone();
    let mut restarted = false;
    let mut first_inner = 0;
    // The reference stops at ‖E‖ < 1e-12·‖Y‖; here: excess below 1e-24 of the fitted energy.
    let energy = 0.5 * (ls * g).component_mul(ls).sum();
    for i in 1..MAX_ITER {
        if error <= 1e-24 * energy {
            break;
        }
        // An extrapolated S can lose definiteness; then step from the iterate itself.
        let grad = match gradients(&y, ls, g, d) {
            Some(grad) => grad,
            None => {
                y = x.clone();
                match gradients(&y, ls, g, d) {
                    Some(grad) => grad,
                    None => break,
                }
            }
        };
        step *= 2.0;
        let limit = if i == 1 { LS_MAX_FIRST } else { LS_MAX };
        let mut candidate = None;
        let mut inner = 0;
        while inner < limit {
            inner += 1;
            let next = y.axpy(step, &grad).project();
            let e = objective(&next, ls, g, d);
            step /= LS_SHRINK;
            if e <= error {
                candidate = Some((next, e));
                break;
            }
        }
        if i == 1 {
            first_inner = inner;
        }
        let alpha_next = ((alpha.powi(4) + 4.0 * alpha * alpha).sqrt() - alpha * alpha) / 2.0;
        let beta = alpha * (1.0 - alpha) / (alpha * alpha + alpha_next);
        match candidate {
            Some((next, e)) => {
                restarted = false;
                y = next.extrapolate(&x, beta);
                x = next;
                error = e;
                alpha = alpha_next;
            }
            // No descent from the extrapolated point: restart from the iterate once, with the
            // step the first iteration needed; a second failure in a row ends the search.
            None if !restarted => {
                restarted = true;
                y = x.clone();
                alpha = ALPHA0;
                step = 1.0 / cond_sq(&x.s) / LS_SHRINK.powi(first_inner as i32);
            }
            None => break,
        }
    }
    let mut ab = DMatrix::zeros(d, d + m);
    let a = x.a().unwrap_or_else(|| &x.o * &x.p);
    ab.view_mut((0, 0), (d, d)).copy_from(&a);
    ab.view_mut((0, d), (d, m)).copy_from(&x.c);
    ab
}

// ---- the model ----

struct KoopmanModel {
    system: System,
    basis: Basis,
    /// [A B], d × (d + m), row-major.
    ab: Vec<f64>,
    /// [A B]ᵀ row-major (its columns contiguous), for `accumulate_columns`.
    abt: Vec<f64>,
    /// A (d × d) and B (d × m) apart, built once: they are the Jacobians.
    a: Vec<f64>,
    b: Vec<f64>,
}

impl KoopmanModel {
    fn new(system: System, basis: Basis, ab: DMatrix<f64>) -> Self {
        let mut model = KoopmanModel {
            system,
            basis,
            abt: to_row_major(&ab.transpose()),
            ab: to_row_major(&ab),
            a: Vec::new(),
            b: Vec::new(),
        };
        (model.a, model.b) = model.split();
        model
    }

    #[inline]
    fn step(&self, z: &[f64], u: &[f64], out: &mut [f64]) {
        let d = z.len();
        columns_times(&self.abt[..d * d], z, out);
        accumulate_columns(&self.abt[d * d..], u, out);
    }

    fn split(&self) -> (Vec<f64>, Vec<f64>) {
        let (d, m) = (self.basis.len(), self.system.m());
        let mut a = Vec::with_capacity(d * d);
        let mut b = Vec::with_capacity(d * m);
        for i in 0..d {
            let row = &self.ab[i * (d + m)..(i + 1) * (d + m)];
            a.extend_from_slice(&row[..d]);
            b.extend_from_slice(&row[d..]);
        }
        (a, b)
    }
}

impl Model for KoopmanModel {
    fn system(&self) -> &System {
        &self.system
    }

    fn state_dim(&self) -> usize {
        self.basis.len()
    }

    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        let n = self.system.n();
        self.basis.eval(&traj.states[t * n..(t + 1) * n], out);
    }

    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], _work: &mut [f64]) {
        let (d, m) = (self.basis.len(), self.system.m());
        for r in 0..states.len() / d {
            self.step(
                &states[r * d..(r + 1) * d],
                &controls[r * m..(r + 1) * m],
                &mut out[r * d..(r + 1) * d],
            );
        }
    }

    fn parameters(&self) -> serde_json::Value {
        serde_json::json!({ "A": self.a, "B": self.b })
    }

    fn linear_form(&self) -> Option<LinearForm> {
        Some(LinearForm {
            a: self.a.clone(),
            b: self.b.clone(),
            c: vec![0.0; self.basis.len()],
        })
    }

    fn jacobians_with(
        &self,
        state: &[f64],
        control: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
        _work: &mut [f64],
    ) {
        self.step(state, control, next);
        a.copy_from_slice(&self.a);
        b.copy_from_slice(&self.b);
    }
}

#[cfg(test)]
mod tests;
