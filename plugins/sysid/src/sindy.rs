//! SINDy: sparse regression of the dynamics on a library of candidate functions of [x, u]
//! (Brunton, Proctor & Kutz 2016), fitted with pysindy's sequentially thresholded least squares.
//!
//! Library Θ(v), v = [x, u] (q = n + m inputs), in this order: the constant 1; every v_i;
//! if `trig_basis`, for k = 1..=trig_freq: sin(k·v_i) for every i, then cos(k·v_i) for every i;
//! if `poly_basis`, for d = 2..=poly_degree: v_i^d for every i, or with `poly_cross_terms` every
//! monomial of total degree d (v_i·v_j, v_i²·v_j, …, pure powers included, each once).
//!
//! Time modes (as AutoMPC's `time_mode`):
//! - `discrete`: x_{t+1} = Ξ·Θ(x_t, u_t), fitted on the pairs (pysindy `discrete_time=True`);
//! - `continuous`: x_{t+1} = x_t + dt·Ξ·Θ(x_t, u_t), Ξ fitted to the forward difference
//!   (x_{t+1} − x_t)/dt, so the one-step predictor is exactly what was fitted.
//!
//! STLSQ (pysindy `STLSQ(threshold, alpha=0.05, max_iter=20)`, `unbias=True`), per output:
//! ridge solve (ΘᵀΘ + αI)ξ = Θᵀy on the current support (sklearn `ridge_regression`, objective
//! ‖y − Θξ‖² + α‖ξ‖², no 1/N), zero every |ξ_j| < threshold, repeat until the support stops
//! changing or 20 iterations; then refit the surviving support by plain least squares (pysindy's
//! unbias step), so α only influences which terms survive. No column normalisation (pysindy's
//! `normalize_columns=False` default): the threshold acts on raw coefficient magnitudes.
//!
//! Differences from the reference (AutoMPC + pysindy), on purpose:
//! - the constant term is in the library (AutoMPC's `CustomLibrary` has `include_bias=False`);
//!   STLSQ drops it when it is below the threshold;
//! - `poly_cross_terms` offers "true" (AutoMPC's space only has "false"; the reference's spec
//!   lists optional cross terms) and gives each monomial once (AutoMPC's cross-term basis also
//!   repeats the pure powers);
//! - `continuous` uses the forward difference instead of pysindy's default centred
//!   `FiniteDifference(order=2)`: the centred derivative estimates ẋ(t), which is not what
//!   x_t + dt·f predicts one step ahead;
//! - Jacobians are analytic and correct for every term (AutoMPC's `PolyBasisFunction.grad_func`
//!   returns nothing, so its SINDy Jacobians fail whenever the polynomial basis is on).
//!
//! The fit accumulates only ΘᵀΘ, ΘᵀY (one pass, no stored design matrix); every STLSQ step
//! works on sub-blocks of that p×p Gram matrix.

use crate::linalg::{accumulate_columns, copy, solve_spd, NormalEquations, LSTSQ_RIDGE};
use mpcfolio_core::data::{Dataset, System, Trajectory};
use mpcfolio_core::plugin::{scratch, Model, ModelCapabilities, ModelClass};
use mpcfolio_core::space::{ConfigSpace, FromValid, ValidConfig};
use mpcfolio_core::{Error, Result};
use nalgebra::DMatrix;
use std::sync::Arc;

/// pysindy's STLSQ defaults that AutoMPC keeps.
const STLSQ_ALPHA: f64 = 0.05;
const STLSQ_MAX_ITER: usize = 20;
/// pysindy's support test after the iterations (`ind_ = |coef| > 1e-14`).
const SUPPORT_EPS: f64 = 1e-14;

pub fn classes() -> Vec<Arc<dyn ModelClass>> {
    vec![Arc::new(Sindy)]
}

// ---- the library, shared with Koopman's lifting ----

/// One candidate function of the input vector v.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Term {
    Constant,
    Linear(usize),
    /// v_i^e, e ≥ 2.
    Power(usize, i32),
    /// Π v_i^e over distinct i (a cross term).
    Product(Vec<(usize, i32)>),
    /// sin(k·v_i).
    Sin(usize, f64),
    /// cos(k·v_i).
    Cos(usize, f64),
}

/// An ordered list of terms over `inputs` variables. The layout is fixed (constant, linear,
/// trig blocks, polynomial blocks), which `eval` exploits: copies for the linear block, one
/// `sin_cos` per trig pair, and each power as the previous degree's value times v_i.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Basis {
    terms: Vec<Term>,
    inputs: usize,
    constant: bool,
    trig: u32,
    poly: u32,
    cross: bool,
}

impl Basis {
    /// Constant (if asked), identity, trig (sin then cos per frequency), then polynomial terms,
    /// AutoMPC's order after the constant.
    pub fn new(inputs: usize, constant: bool, poly: PolyOption, trig: Option<u32>) -> Self {
        let mut terms = Vec::new();
        if constant {
            terms.push(Term::Constant);
        }
        terms.extend((0..inputs).map(Term::Linear));
        if let Some(freq) = trig {
            for k in 1..=freq {
                terms.extend((0..inputs).map(|i| Term::Sin(i, k as f64)));
                terms.extend((0..inputs).map(|i| Term::Cos(i, k as f64)));
            }
        }
        if let Some((degree, cross)) = poly {
            for d in 2..=degree as usize {
                if cross {
                    let mut idx = vec![0usize; d];
                    monomials(inputs, 0, 0, &mut idx, &mut terms);
                } else {
                    terms.extend((0..inputs).map(|i| Term::Power(i, d as i32)));
                }
            }
        }
        Basis {
            terms,
            inputs,
            constant,
            trig: trig.unwrap_or(0),
            poly: poly.map_or(0, |p| p.0),
            cross: poly.is_some_and(|p| p.1),
        }
    }

    pub fn len(&self) -> usize {
        self.terms.len()
    }

    /// Term k at v (the same floating-point operations as `eval`).
    #[inline]
    pub fn value(&self, k: usize, v: &[f64]) -> f64 {
        match &self.terms[k] {
            Term::Constant => 1.0,
            Term::Linear(i) => v[*i],
            Term::Power(i, e) => power(v[*i], *e),
            Term::Product(f) => f.iter().map(|&(i, e)| power(v[i], e)).product(),
            Term::Sin(i, k) => (k * v[*i]).sin_cos().0,
            Term::Cos(i, k) => (k * v[*i]).sin_cos().1,
        }
    }

    /// Where the linear block (v itself) sits in the output of `eval`.
    pub fn linear_offset(&self) -> usize {
        usize::from(self.constant)
    }

    /// Every term's value at v.
    #[inline]
    pub fn eval(&self, v: &[f64], out: &mut [f64]) {
        let lin = self.linear_offset();
        copy(&mut out[lin..lin + self.inputs], v);
        self.eval_from_linear(out);
    }

    /// Every term's value, with v already written at `linear_offset()` of `out` (callers fill
    /// it from separate x and u without an intermediate buffer).
    #[inline]
    pub fn eval_from_linear(&self, out: &mut [f64]) {
        if self.constant {
            out[0] = 1.0;
        }
        if self.trig > 0 || self.poly >= 2 {
            self.eval_nonlinear(out);
        }
    }

    fn eval_nonlinear(&self, out: &mut [f64]) {
        let q = self.inputs;
        let lin = self.linear_offset();
        let (head, rest) = out.split_at_mut(lin + q);
        let v = &head[lin..];
        let mut k = 0; // position in `rest`
        for f in 1..=self.trig {
            let f = f as f64;
            for (i, &x) in v.iter().enumerate() {
                let (s, c) = (f * x).sin_cos();
                rest[k + i] = s;
                rest[k + q + i] = c;
            }
            k += 2 * q;
        }
        if self.cross {
            for (o, j) in rest[k..].iter_mut().zip(lin + q + k..) {
                *o = self.value(j, v);
            }
        } else if self.poly >= 2 {
            // Degree 2 from v, each further degree from the previous block.
            for i in 0..q {
                rest[k + i] = v[i] * v[i];
            }
            for _ in 3..=self.poly {
                let (done, next) = rest.split_at_mut(k + q);
                let prev = &done[k..];
                for i in 0..q {
                    next[i] = prev[i] * v[i];
                }
                k += q;
            }
        }
    }

    /// Calls `f(i, ∂θ_k/∂v_i)` for each input the term depends on.
    #[inline]
    pub fn partials(&self, k: usize, v: &[f64], mut f: impl FnMut(usize, f64)) {
        match &self.terms[k] {
            Term::Constant => {}
            Term::Linear(i) => f(*i, 1.0),
            Term::Power(i, e) => f(*i, *e as f64 * power(v[*i], e - 1)),
            Term::Product(factors) => {
                for (a, &(i, e)) in factors.iter().enumerate() {
                    let rest: f64 = factors
                        .iter()
                        .enumerate()
                        .filter(|&(b, _)| b != a)
                        .map(|(_, &(j, g))| power(v[j], g))
                        .product();
                    let own = if e == 1 { 1.0 } else { power(v[i], e - 1) };
                    f(i, e as f64 * own * rest);
                }
            }
            Term::Sin(i, k) => f(*i, k * (k * v[*i]).cos()),
            Term::Cos(i, k) => f(*i, -k * (k * v[*i]).sin()),
        }
    }

    /// A readable name of term k over the inputs' names (saved with the parameters, so a
    /// load with a different library is caught).
    pub fn name(&self, k: usize, names: &[&str]) -> String {
        let freq = |k: f64| format!("{k}");
        match &self.terms[k] {
            Term::Constant => "1".into(),
            Term::Linear(i) => names[*i].to_string(),
            Term::Power(i, e) => format!("{}^{e}", names[*i]),
            Term::Product(f) => f
                .iter()
                .map(|&(i, e)| {
                    if e == 1 {
                        names[i].to_string()
                    } else {
                        format!("{}^{e}", names[i])
                    }
                })
                .collect::<Vec<_>>()
                .join("*"),
            Term::Sin(i, k) => format!("sin({} {})", freq(*k), names[*i]),
            Term::Cos(i, k) => format!("cos({} {})", freq(*k), names[*i]),
        }
    }
}

/// x^e by repeated multiplication, ((x·x)·x)…, the order `Basis::eval` builds powers in.
#[inline]
fn power(x: f64, e: i32) -> f64 {
    let mut r = x;
    for _ in 1..e {
        r *= x;
    }
    r
}

/// Monomials of total degree idx.len() over `inputs` variables with non-decreasing indices
/// (each monomial once), in lexicographic order.
fn monomials(inputs: usize, pos: usize, start: usize, idx: &mut [usize], out: &mut Vec<Term>) {
    if pos == idx.len() {
        let mut factors: Vec<(usize, i32)> = Vec::new();
        for &i in idx.iter() {
            match factors.last_mut() {
                Some((j, e)) if *j == i => *e += 1,
                _ => factors.push((i, 1)),
            }
        }
        out.push(if factors.len() == 1 {
            Term::Power(factors[0].0, factors[0].1)
        } else {
            Term::Product(factors)
        });
        return;
    }
    for i in start..inputs {
        idx[pos] = i;
        monomials(inputs, pos + 1, i, idx, out);
    }
}

/// Polynomial basis: (degree, cross terms), if on.
pub(crate) type PolyOption = Option<(u32, bool)>;

/// The polynomial and trig options shared by SINDy and Koopman, from their typed settings: a
/// degree or frequency is present exactly when its basis is on (a space condition).
pub(crate) fn basis_options(
    poly_degree: Option<usize>,
    cross: bool,
    trig_freq: Option<usize>,
) -> (PolyOption, Option<u32>) {
    // Degrees and frequencies are small ints of the space (at most 8).
    (
        poly_degree.map(|d| (d as u32, cross)),
        trig_freq.map(|f| f as u32),
    )
}

/// How the fitted map advances the state (see the module notes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimeMode {
    Discrete,
    Continuous,
}

impl FromValid for TimeMode {
    fn read(config: &ValidConfig, name: &str) -> Result<Self> {
        match config.choice(name)? {
            "discrete" => Ok(TimeMode::Discrete),
            "continuous" => Ok(TimeMode::Continuous),
            other => Err(Error::invalid(
                "configuration",
                name,
                format!("expected discrete or continuous, got {other:?}"),
            )),
        }
    }
}

mpcfolio_core::hyperparameters! {
    /// AutoMPC's SINDy space (`SINDy:` rows of bench/peers/README.md), with
    /// `poly_cross_terms` ∈ {false, true} instead of {false}; like AutoMPC it is not
    /// conditioned on `poly_basis` (it has no effect without the polynomial basis).
    #[derive(Clone, Debug, PartialEq)]
    pub struct SindyHyperparameters {
        time_mode: TimeMode = categorical(["discrete", "continuous"]).default("discrete"),
        /// Bounded by the space, so a checked configuration needs no second look.
        threshold: f64 = float(1e-5, 10.0).log().default(1e-2),
        poly_basis: bool = categorical(["true", "false"]).default("false"),
        poly_degree: Option<usize> = int(2, 8).default(3) if poly_basis in ["true"],
        poly_cross_terms: bool = categorical(["false", "true"]).default("false"),
        trig_basis: bool = categorical(["true", "false"]).default("false"),
        trig_freq: Option<usize> = int(1, 8).default(1) if trig_basis in ["true"],
        /// AutoMPC's only value; kept so its configurations read unchanged.
        trig_interaction: Option<bool> = categorical(["false"]).default("false")
            if trig_basis in ["true"],
    }
}

// ---- the class ----

pub struct Sindy;

struct Options {
    continuous: bool,
    threshold: f64,
    basis: Basis,
}

/// Terms of the library `Basis::new` builds, counted without building it.
pub(crate) fn term_count(
    inputs: usize,
    constant: bool,
    poly: PolyOption,
    trig: Option<u32>,
) -> u128 {
    let q = inputs as u128;
    let binomial = |n: u128, k: u128| (1..=k).fold(1u128, |acc, i| acc * (n + 1 - i) / i);
    let mut count = u128::from(constant) + q + trig.map_or(0, |f| 2 * q * u128::from(f));
    if let Some((degree, cross)) = poly {
        for d in 2..=u128::from(degree) {
            count += if cross { binomial(q + d - 1, d) } else { q };
        }
    }
    count
}

/// The most memory one fit may take: a library beyond it (degree-8 cross terms over 24
/// inputs have 10.5 million terms) is a failed trial at once, not a worker the kernel kills.
const MAX_FIT_BYTES: u128 = 4 << 30;

fn check_library_size(system: &System, config: &ValidConfig, rows: usize) -> Result<()> {
    let h = SindyHyperparameters::from_configuration(config)?;
    let (poly, trig) = basis_options(h.poly_degree, h.poly_cross_terms, h.trig_freq);
    let p = term_count(system.n() + system.m(), true, poly, trig);
    let rows = rows as u128;
    // The design matrix and a scaled copy (dual form), or the Gram matrix, a sub-block and
    // its factor; about 100 bytes per term for the library itself.
    let bytes = 100 * p
        + if p > rows {
            2 * 8 * rows * p
        } else {
            3 * 8 * p * p
        };
    if bytes > MAX_FIT_BYTES {
        return Err(Error::invalid(
            "SINDy",
            "library",
            format!(
                "{p} terms on {rows} transitions need about {:.1} GB, more than the {} GB one \
                 fit may use: lower poly_degree or trig_freq, or turn poly_cross_terms off",
                bytes as f64 / f64::from(1u32 << 30),
                MAX_FIT_BYTES >> 30
            ),
        ));
    }
    Ok(())
}

fn options(system: &System, config: &ValidConfig) -> Result<Options> {
    let h = SindyHyperparameters::from_configuration(config)?;
    let (poly, trig) = basis_options(h.poly_degree, h.poly_cross_terms, h.trig_freq);
    Ok(Options {
        continuous: h.time_mode == TimeMode::Continuous,
        threshold: h.threshold,
        basis: Basis::new(system.n() + system.m(), true, poly, trig),
    })
}

impl ModelClass for Sindy {
    fn name(&self) -> &str {
        "SINDy"
    }

    fn version(&self) -> &str {
        "1.0.0"
    }

    fn description(&self) -> &str {
        "sparse identification of nonlinear dynamics: STLSQ over a constant, linear, \
         polynomial and trigonometric library of states and controls"
    }

    fn space(&self) -> ConfigSpace {
        SindyHyperparameters::space()
    }

    fn capabilities(&self) -> ModelCapabilities {
        ModelCapabilities {
            analytic_jacobians: true,
            linear: false,
            history: false,
        }
    }

    fn fit(&self, train: &Dataset, config: &ValidConfig, _seed: u64) -> Result<Box<dyn Model>> {
        let system = train.system();
        let (n, m) = (system.n(), system.m());
        let transitions: usize = train
            .trajectories()
            .iter()
            .map(|t| t.len().saturating_sub(1))
            .sum();
        check_library_size(system, config, transitions)?;
        let opts = options(system, config)?;
        let p = opts.basis.len();
        let dt = system.dt;
        let lin = opts.basis.linear_offset();
        let row = |traj: &Trajectory, t: usize, theta: &mut [f64], y: &mut [f64]| {
            let (xs, us) = (&traj.states, &traj.controls);
            let (x, next) = (&xs[t * n..(t + 1) * n], &xs[(t + 1) * n..(t + 2) * n]);
            copy(&mut theta[lin..lin + n], x);
            copy(&mut theta[lin + n..lin + n + m], &us[t * m..(t + 1) * m]);
            opts.basis.eval_from_linear(theta);
            if opts.continuous {
                for i in 0..n {
                    y[i] = (next[i] - x[i]) / dt;
                }
            } else {
                copy(y, next);
            }
        };
        let rows = transitions;
        if rows == 0 {
            return Err(Error::invalid(
                "SINDy",
                "training data",
                "no transitions (every trajectory has a single row)",
            ));
        }
        let coefficients = if p > rows {
            // More terms than transitions (e.g. degree-5 cross terms on a small dataset): the
            // p × p Gram matrix would cost N·p² to build and p³ to factor, so the design matrix
            // is kept and each ridge solve goes through its N × N dual form.
            let mut theta = DMatrix::zeros(rows, p);
            let mut y = DMatrix::zeros(rows, n);
            let (mut t_row, mut y_row) = (vec![0.0; p], vec![0.0; n]);
            let mut r = 0;
            for traj in train.trajectories() {
                for t in 0..traj.len().saturating_sub(1) {
                    t_row.fill(0.0);
                    row(traj, t, &mut t_row, &mut y_row);
                    for (j, v) in t_row.iter().enumerate() {
                        theta[(r, j)] = *v;
                    }
                    for (i, v) in y_row.iter().enumerate() {
                        y[(r, i)] = *v;
                    }
                    r += 1;
                }
            }
            let norms: Vec<f64> = theta.column_iter().map(|c| c.norm_squared()).collect();
            stlsq(p, n, opts.threshold, |idx, target, alpha| {
                dual_ridge(&theta, &y, &norms, idx, target, alpha)
            })
        } else {
            let mut ne = NormalEquations::new(p, n);
            for traj in train.trajectories() {
                for t in 0..traj.len().saturating_sub(1) {
                    ne.push(|theta, y| row(traj, t, theta, y));
                }
            }
            let normal = ne.finish();
            stlsq_gram(&normal.xtx, &normal.xty, opts.threshold)
        };
        Ok(Box::new(SindyModel::new(
            system.clone(),
            opts,
            coefficients,
        )))
    }

    fn load(
        &self,
        system: &System,
        config: &ValidConfig,
        parameters: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        let opts = options(system, config)?;
        let bad = |what: &str| Error::invalid("SINDy parameters", what, "missing or malformed");
        let terms: Vec<String> =
            serde_json::from_value(parameters["terms"].clone()).map_err(|_| bad("terms"))?;
        let names = input_names(system);
        let expect: Vec<String> = (0..opts.basis.len())
            .map(|k| opts.basis.name(k, &names))
            .collect();
        if terms != expect {
            return Err(Error::invalid(
                "SINDy parameters",
                "terms",
                "the saved library differs from the configuration's",
            ));
        }
        let coef: Vec<f64> = serde_json::from_value(parameters["coefficients"].clone())
            .map_err(|_| bad("coefficients"))?;
        let coefficients =
            crate::common::from_row_major(system.n(), opts.basis.len(), &coef, "coefficients")?;
        Ok(Box::new(SindyModel::new(
            system.clone(),
            opts,
            coefficients,
        )))
    }
}

fn input_names(system: &System) -> Vec<&str> {
    system
        .state_names
        .iter()
        .chain(&system.control_names)
        .map(String::as_str)
        .collect()
}

/// pysindy's STLSQ for p terms and n outputs. `ridge(support, target, α)` solves
/// (Θ_Sᵀ Θ_S + αI) ξ = Θ_Sᵀ y_target in `solve_spd`'s equilibrated form (α = 0: the unbias step's
/// least squares). Returns Ξ (n × p).
fn stlsq(
    p: usize,
    n: usize,
    threshold: f64,
    ridge: impl Fn(&[usize], usize, f64) -> Vec<f64>,
) -> DMatrix<f64> {
    let mut xi = DMatrix::zeros(n, p);
    for target in 0..n {
        let mut support: Vec<usize> = (0..p).collect();
        let mut coef = vec![0.0; p];
        // pysindy iterates all targets together and stops when no support changes; each
        // target's iteration depends only on its own support, so per-target loops agree.
        for _ in 0..STLSQ_MAX_ITER {
            if support.is_empty() {
                break;
            }
            let w = ridge(&support, target, STLSQ_ALPHA);
            coef.fill(0.0);
            let mut kept = Vec::with_capacity(support.len());
            for (a, &j) in support.iter().enumerate() {
                if w[a].abs() >= threshold {
                    coef[j] = w[a];
                    kept.push(j);
                }
            }
            let changed = kept != support;
            support = kept;
            if !changed {
                break;
            }
        }
        // Unbias: plain least squares on the final support.
        let support: Vec<usize> = (0..p).filter(|&j| coef[j].abs() > SUPPORT_EPS).collect();
        if !support.is_empty() {
            let w = ridge(&support, target, 0.0);
            for (a, &j) in support.iter().enumerate() {
                xi[(target, j)] = w[a];
            }
        }
    }
    xi
}

/// STLSQ on normal equations: G = ΘᵀΘ (p×p), C = ΘᵀY (p×n); each step solves on sub-blocks.
fn stlsq_gram(g: &DMatrix<f64>, c: &DMatrix<f64>, threshold: f64) -> DMatrix<f64> {
    stlsq(g.nrows(), c.ncols(), threshold, |idx, target, alpha| {
        let gs = DMatrix::from_fn(idx.len(), idx.len(), |a, b| g[(idx[a], idx[b])]);
        let cs = DMatrix::from_fn(idx.len(), 1, |a, _| c[(idx[a], target)]);
        solve_spd(&gs, &cs, alpha)
            .column(0)
            .iter()
            .copied()
            .collect()
    })
}

/// `solve_spd`'s ridge solve from the design matrix Θ (N × p) instead of its Gram matrix.
/// With D = diag(G_jj + α)^(-1/2) and Z = Θ_S D, `solve_spd` solves (ZᵀZ + R) w' = Zᵀy with
/// R = αD² + λI and returns w = D w'. By the push-through identity
/// (ZᵀZ + R)⁻¹Zᵀ = R⁻¹Zᵀ(ZR⁻¹Zᵀ + I)⁻¹, w_j = c_j θ_jᵀ a with c_j = D_j²/r_j and
/// (Σ_j c_j θ_j θ_jᵀ + I) a = y: an N × N system. A support no larger than N is solved on its
/// own Gram matrix as before.
fn dual_ridge(
    theta: &DMatrix<f64>,
    y: &DMatrix<f64>,
    norms: &[f64],
    idx: &[usize],
    target: usize,
    alpha: f64,
) -> Vec<f64> {
    let rows = theta.nrows();
    let target_y = DMatrix::from_iterator(rows, 1, y.column(target).iter().copied());
    if idx.len() <= rows {
        let ts = theta.select_columns(idx);
        let g = ts.transpose() * &ts;
        let c = ts.transpose() * &target_y;
        return solve_spd(&g, &c, alpha).column(0).iter().copied().collect();
    }
    let mut lambda = LSTSQ_RIDGE;
    loop {
        let weights: Vec<f64> = idx
            .iter()
            .map(|&j| {
                let v = norms[j] + alpha;
                let d2 = if v > 0.0 && v.is_finite() {
                    1.0 / v
                } else {
                    0.0
                };
                d2 / (alpha * d2 + lambda)
            })
            .collect();
        let a = DMatrix::from_fn(rows, idx.len(), |i, k| {
            theta[(i, idx[k])] * weights[k].sqrt()
        });
        let mut k = &a * a.transpose();
        for i in 0..rows {
            k[(i, i)] += 1.0;
        }
        if let Some(chol) = k.cholesky() {
            let dual = chol.solve(&target_y);
            let w: Vec<f64> = idx
                .iter()
                .zip(&weights)
                .map(|(&j, c)| c * theta.column(j).dot(&dual.column(0)))
                .collect();
            if w.iter().all(|v| v.is_finite()) {
                return w;
            }
        }
        if lambda > 1.0 {
            return vec![0.0; idx.len()];
        }
        lambda *= 100.0;
    }
}

// ---- the model ----

struct SindyModel {
    system: System,
    opts: Options,
    /// Ξ, n × p.
    coefficients: DMatrix<f64>,
    /// Terms with a nonzero coefficient in some output (for the Jacobians).
    active: Vec<usize>,
    /// Ξᵀ rows (one contiguous column of Ξ per term, `accumulate_columns` layout) of the
    /// constant and linear terms, which prediction applies straight from x and u.
    head: Vec<f64>,
    /// The nonlinear terms prediction evaluates, and their Ξᵀ rows: either every nonlinear
    /// term (`dense`, one structured `eval`) when at least half are nonzero, or only those.
    tail_terms: Vec<usize>,
    tail: Vec<f64>,
    dense: bool,
}

impl SindyModel {
    fn new(system: System, opts: Options, coefficients: DMatrix<f64>) -> Self {
        let (n, p) = (system.n(), coefficients.ncols());
        let nonzero = |k: usize| (0..n).any(|i| coefficients[(i, k)] != 0.0);
        let active: Vec<usize> = (0..p).filter(|&k| nonzero(k)).collect();
        let first_tail = opts.basis.linear_offset() + n + system.m();
        let mut tail_terms: Vec<usize> = (first_tail..p).filter(|&k| nonzero(k)).collect();
        let dense = !tail_terms.is_empty() && 2 * tail_terms.len() >= p - first_tail;
        if dense {
            tail_terms = (first_tail..p).collect();
        }
        let xi = &coefficients;
        let column = |k: usize| (0..n).map(move |i| xi[(i, k)]);
        let head = (0..first_tail).flat_map(column).collect();
        let tail = tail_terms.iter().flat_map(|&k| column(k)).collect();
        SindyModel {
            system,
            opts,
            coefficients,
            active,
            head,
            tail_terms,
            tail,
            dense,
        }
    }

    /// x⁺ for one row, with scratch `v` (q) and `theta` (p).
    #[inline]
    fn predict_one(&self, x: &[f64], u: &[f64], v: &mut [f64], theta: &mut [f64], out: &mut [f64]) {
        let (n, m) = (x.len(), u.len());
        let lin = self.opts.basis.linear_offset();
        if lin == 1 {
            copy(out, &self.head[..n]);
        } else {
            out.fill(0.0);
        }
        accumulate_columns(&self.head[lin * n..(lin + n) * n], x, out);
        accumulate_columns(&self.head[(lin + n) * n..], u, out);
        if !self.tail_terms.is_empty() {
            let first = lin + n + m;
            if self.dense {
                copy(&mut theta[lin..lin + n], x);
                copy(&mut theta[lin + n..first], u);
                self.opts.basis.eval_from_linear(theta);
                accumulate_columns(&self.tail, &theta[first..], out);
            } else {
                copy(&mut v[..n], x);
                copy(&mut v[n..], u);
                for (slot, &k) in self.tail_terms.iter().enumerate() {
                    let value = [self.opts.basis.value(k, v)];
                    accumulate_columns(&self.tail[slot * n..(slot + 1) * n], &value, out);
                }
            }
        }
        if self.opts.continuous {
            let dt = self.system.dt;
            for (o, xi) in out.iter_mut().zip(x) {
                *o = xi + dt * *o;
            }
        }
    }
}

impl SindyModel {
    /// v = [x, u] and Θ(v) out of a caller's workspace.
    fn buffers<'w>(&self, work: &'w mut [f64]) -> (&'w mut [f64], &'w mut [f64]) {
        let nm = self.system.n() + self.system.m();
        scratch(work, self.workspace_len(1), "SINDy").split_at_mut(nm)
    }
}

impl Model for SindyModel {
    fn system(&self) -> &System {
        &self.system
    }

    fn state_dim(&self) -> usize {
        self.system.n()
    }

    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        let n = out.len();
        copy(out, &traj.states[t * n..(t + 1) * n]);
    }

    /// v = [x, u] and Θ(v), whatever the batch.
    fn workspace_len(&self, _rows: usize) -> usize {
        self.system.n() + self.system.m() + self.opts.basis.len()
    }

    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], work: &mut [f64]) {
        let (n, m) = (self.system.n(), self.system.m());
        let (v, theta) = self.buffers(work);
        for r in 0..states.len() / n {
            self.predict_one(
                &states[r * n..(r + 1) * n],
                &controls[r * m..(r + 1) * m],
                v,
                theta,
                &mut out[r * n..(r + 1) * n],
            );
        }
    }

    fn parameters(&self) -> serde_json::Value {
        let names = input_names(&self.system);
        let terms: Vec<String> = (0..self.opts.basis.len())
            .map(|k| self.opts.basis.name(k, &names))
            .collect();
        serde_json::json!({
            "terms": terms,
            "coefficients": crate::common::to_row_major(&self.coefficients),
        })
    }

    fn jacobians_workspace_len(&self) -> usize {
        self.workspace_len(1)
    }

    /// ∂x⁺/∂(x, u) = Ξ·∂Θ/∂v (discrete), or I + dt·Ξ·∂Θ/∂v and dt·Ξ·∂Θ/∂u (continuous).
    fn jacobians_with(
        &self,
        state: &[f64],
        control: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
        work: &mut [f64],
    ) {
        let (n, m) = (self.system.n(), self.system.m());
        let (v, theta) = self.buffers(work);
        self.predict_one(state, control, v, theta, next);
        copy(&mut v[..n], state);
        copy(&mut v[n..], control);
        a.fill(0.0);
        b.fill(0.0);
        let scale = if self.opts.continuous {
            self.system.dt
        } else {
            1.0
        };
        for &k in &self.active {
            self.opts.basis.partials(k, v, |j, d| {
                for i in 0..n {
                    let w = self.coefficients[(i, k)];
                    if w != 0.0 {
                        if j < n {
                            a[i * n + j] += scale * w * d;
                        } else {
                            b[i * m + (j - n)] += scale * w * d;
                        }
                    }
                }
            });
        }
        if self.opts.continuous {
            for i in 0..n {
                a[i * n + i] += 1.0;
            }
        }
    }
}

#[cfg(test)]
mod tests;
