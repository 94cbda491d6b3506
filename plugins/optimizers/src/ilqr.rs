//! iLQR (Li & Todorov 2004; Tassa, Erez & Todorov 2012; box constraints of Tassa, Mansard &
//! Todorov 2014) over the model state z, with the cost on its observation block.
//!
//! One solve, from the current model state z_0:
//! 1. Warm start: the previous plan's controls shifted by the steps since it was made (last
//!    control repeated); u = 0 clamped into the bounds when there is none. Roll it out.
//! 2. Iterate at most `max_iter` times:
//!    - Jacobians A_t, B_t from `Model::jacobians` and cost derivatives (dt·l_x, dt·l_u,
//!      dt·l_xx, dt·l_uu, dt·l_ux on the first n entries of z, zero beyond; φ_x, φ_xx).
//!    - Backward pass: Q-function expansion with Levenberg–Marquardt regularisation
//!      Q_uu + μI; the control step k_t solves the box QP min ½δuᵀQ̃_uuδu + Q_uᵀδu over
//!      lower − ū_t ≤ δu ≤ upper − ū_t (projected Newton, `boxqp`), and the feedback rows of
//!      the controls clamped at the solution are zero: K_t = −Q̃_ff⁻¹ Q_ux,f. A non-PD free
//!      block or a non-finite expansion raises μ (μ ← max(μ_min, μΔ), Δ ← max(Δ₀, ΔΔ₀),
//!      Δ₀ = 1.6) and repeats the backward pass; success lowers it (Δ ← min(1/Δ₀, Δ/Δ₀),
//!      μ ← μΔ, or 0 below μ_min = 1e-6). V is updated with the unregularised Q.
//!    - Forward pass with backtracking α ∈ {1, ½, ¼, …, 2⁻¹⁰}:
//!      u_t = clamp(ū_t + α k_t + K_t (x_t − x̄_t)); the first α that lowers the cost is
//!      accepted (non-finite rollouts never are). Within a solve the search starts at twice
//!      the last accepted α (at 1 on the first iteration and after a failed search), which
//!      saves rollouts on models whose Newton steps are routinely cut (ReLU networks). No α:
//!      μ is raised.
//!    - Stop on a relative cost change below `tolerance` (1e-3 by default, [`TOLERANCE`]),
//!      on a small step (mean_t max_j |k_tj|/(|ū_tj| + 1) < 1e-4 with μ < 1e-5), or when μ
//!      exceeds 1e10; `max_iter` is a cap.
//! 3. The plan (x̄, ū, K) is kept. With `frequency` k > 1 the next k − 1 steps apply
//!    u = clamp(ū_j + K_j (z − x̄_j)) from it (0 iterations) instead of solving.
//!
//! Non-finite values: a non-finite state in a line-search rollout rejects that α; a
//! non-finite expansion counts as a failed backward pass. A non-finite *first* rollout (the
//! warm start itself) makes the step a `Fallback` to the previous plan's next control (with its
//! feedback), or `Failed` when no plan is left (none yet, or all H of its controls used).
//!
//! Every buffer is allocated at build; a control step allocates nothing (except the message of
//! a Fallback or Failed status, and whatever the model and cost allocate themselves).

// Row-major matrix arithmetic reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use crate::boxqp::BoxQp;
use crate::common::{self, clamp, dims, Dims};
use mpcfolio_core::control::cost::CostDerivatives;
use mpcfolio_core::control::Ocp;
use mpcfolio_core::plugin::{
    ControlStep, Controller, Model, OptimizerClass, OptimizerNeeds, SolveStatus, Workspace,
};
use mpcfolio_core::space::{ConfigSpace, ValidConfig};
use mpcfolio_core::{Error, Result};
use std::sync::Arc;

/// Relative cost change under which a solve has converged (the default of
/// `IlqrSettings::tolerance`). Loose on purpose: the solve is warm-started at every step, so
/// unfinished work carries over; on the cart-pole swing-up 1e-6 gave the same scores at about
/// three times the iterations (`benches/control_rate.rs`).
pub const TOLERANCE: f64 = 1e-3;
const MU_MIN: f64 = 1e-6;
const MU_MAX: f64 = 1e10;
const DELTA0: f64 = 1.6;
const LINE_SEARCH_STEPS: usize = 11;

pub struct Ilqr;

mpcfolio_core::hyperparameters! {
    /// iLQR's space: what `IlqrSettings` reads from a configuration.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct IlqrHyperparameters {
        horizon: usize = int(5, 25).default(20),
        /// A cap: a solve stops earlier when it converges.
        max_iter: usize = int(10, 50).default(20),
        /// Re-solve every `frequency` steps.
        frequency: usize = int(1, 5).default(1),
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IlqrSettings {
    pub horizon: usize,
    /// A cap: a solve stops earlier when it converges.
    pub max_iter: usize,
    /// Re-solve every `frequency` steps.
    pub frequency: usize,
    /// Relative cost change that ends a solve (not a hyperparameter; [`TOLERANCE`]).
    pub tolerance: f64,
}

impl IlqrSettings {
    pub fn new(horizon: usize, max_iter: usize, frequency: usize) -> Self {
        IlqrSettings {
            horizon,
            max_iter,
            frequency,
            tolerance: TOLERANCE,
        }
    }

    pub fn from_configuration(config: &ValidConfig) -> Result<Self> {
        let h = IlqrHyperparameters::from_configuration(config)?;
        Ok(IlqrSettings::new(h.horizon, h.max_iter, h.frequency))
    }
}

impl OptimizerClass for Ilqr {
    fn name(&self) -> &str {
        "iLQR"
    }
    fn version(&self) -> &str {
        env!("CARGO_PKG_VERSION")
    }
    fn description(&self) -> &str {
        "iterative LQR with box-constrained controls, Levenberg–Marquardt regularisation and \
         a backtracking line search, warm-started from the shifted previous plan"
    }
    fn space(&self) -> ConfigSpace {
        IlqrHyperparameters::space()
    }
    fn needs(&self) -> OptimizerNeeds {
        OptimizerNeeds {
            differentiable_cost: true,
            ..Default::default()
        }
    }
    fn build(
        &self,
        config: &ValidConfig,
        model: Arc<dyn Model>,
        ocp: Ocp,
        _seed: u64,
    ) -> Result<Box<dyn Controller>> {
        let settings = IlqrSettings::from_configuration(config)?;
        Ok(Box::new(IlqrController::new(settings, model, ocp)?))
    }
}

/// Why a solve stopped iterating.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    Converged,
    MaxIterations,
    /// The regularisation grew past its cap without progress.
    Stalled,
    /// Model Jacobians or cost derivatives were non-finite along the nominal trajectory.
    NonFiniteDerivatives,
}

/// What the last solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveStats {
    /// Why it stopped; None before the first solve and after a Fallback or Failed warm start.
    pub stop: Option<Stop>,
    /// J of the warm start and of the final plan.
    pub initial_cost: f64,
    pub cost: f64,
    /// Backward passes attempted (the iterations reported), of which failed (μ raised).
    pub iterations: usize,
    pub backward_failures: usize,
    /// Forward rollouts (warm start and line search) and line searches that found no α.
    pub rollouts: usize,
    pub line_search_failures: usize,
}

pub struct IlqrController {
    settings: IlqrSettings,
    model: Arc<dyn Model>,
    ocp: Ocp,
    dims: Dims,
    lower: Vec<f64>,
    upper: Vec<f64>,
    // The current iterate and a line-search candidate: states (H+1)×d, controls H×m.
    xs: Vec<f64>,
    us: Vec<f64>,
    xs_new: Vec<f64>,
    us_new: Vec<f64>,
    // The last solve's plan.
    plan_xs: Vec<f64>,
    plan_us: Vec<f64>,
    plan_kfb: Vec<f64>,
    /// Steps since the plan was made; None without a plan.
    plan_step: Option<usize>,
    // Linearisation: A_t (d×d), B_t (d×m), cost derivatives.
    fa: Vec<f64>,
    fb: Vec<f64>,
    stage: Vec<CostDerivatives>,
    terminal: CostDerivatives,
    // Policy: k_t (m), K_t (m×d).
    kff: Vec<f64>,
    kfb: Vec<f64>,
    // Backward-pass scratch.
    vx: Vec<f64>,
    vxx: Vec<f64>,
    qx: Vec<f64>,
    qu: Vec<f64>,
    qxx: Vec<f64>,
    quu: Vec<f64>,
    quu_reg: Vec<f64>,
    qux: Vec<f64>,
    va: Vec<f64>,
    vb: Vec<f64>,
    quk: Vec<f64>,
    qk: Vec<f64>,
    lo_t: Vec<f64>,
    hi_t: Vec<f64>,
    next: Vec<f64>,
    dx: Vec<f64>,
    /// The model's scratch: one-row predictions and Jacobians.
    work: Workspace,
    qp: BoxQp,
    mu: f64,
    delta: f64,
    stats: SolveStats,
    cost: common::CostFn,
}

impl IlqrController {
    pub fn new(settings: IlqrSettings, model: Arc<dyn Model>, ocp: Ocp) -> Result<Self> {
        let dm = dims("iLQR", model.as_ref(), &ocp)?;
        let (n, m, d, h) = (dm.n, dm.m, dm.d, settings.horizon);
        if h == 0 || settings.max_iter == 0 || settings.frequency == 0 {
            return Err(Error::invalid(
                "iLQR",
                "configuration",
                "horizon, max_iter and frequency must be at least 1",
            ));
        }
        if settings.tolerance.is_nan() || settings.tolerance < 0.0 {
            return Err(Error::invalid(
                "iLQR",
                "tolerance",
                format!("must be ≥ 0, got {}", settings.tolerance),
            ));
        }
        // The cost must be twice differentiable (checked at the goal-free point 0).
        let mut probe = CostDerivatives::new(n, m);
        let (x0, u0) = (vec![0.0; n], vec![0.0; m]);
        if !ocp.cost.stage_derivatives(&x0, &u0, &mut probe)
            || !ocp.cost.terminal_derivatives(&x0, &mut probe)
        {
            return Err(Error::invalid(
                "iLQR",
                "cost",
                "needs a differentiable cost (threshold costs are not); use MPPI or CEM",
            ));
        }
        let (lower, upper) = ocp.control_bounds.iter().copied().unzip();
        Ok(IlqrController {
            settings,
            work: Workspace::new(model.as_ref(), 1),
            model,
            dims: dm,
            lower,
            upper,
            xs: vec![0.0; (h + 1) * d],
            us: vec![0.0; h * m],
            xs_new: vec![0.0; (h + 1) * d],
            us_new: vec![0.0; h * m],
            plan_xs: vec![0.0; (h + 1) * d],
            plan_us: vec![0.0; h * m],
            plan_kfb: vec![0.0; h * m * d],
            plan_step: None,
            fa: vec![0.0; h * d * d],
            fb: vec![0.0; h * d * m],
            stage: (0..h).map(|_| CostDerivatives::new(n, m)).collect(),
            terminal: CostDerivatives::new(n, m),
            kff: vec![0.0; h * m],
            kfb: vec![0.0; h * m * d],
            vx: vec![0.0; d],
            vxx: vec![0.0; d * d],
            qx: vec![0.0; d],
            qu: vec![0.0; m],
            qxx: vec![0.0; d * d],
            quu: vec![0.0; m * m],
            quu_reg: vec![0.0; m * m],
            qux: vec![0.0; m * d],
            va: vec![0.0; d * d],
            vb: vec![0.0; d * m],
            quk: vec![0.0; m * d],
            qk: vec![0.0; m],
            lo_t: vec![0.0; m],
            hi_t: vec![0.0; m],
            next: vec![0.0; d],
            dx: vec![0.0; d],
            qp: BoxQp::new(m),
            mu: 0.0,
            delta: 1.0,
            stats: SolveStats::default(),
            cost: common::CostFn::new(&ocp.cost),
            ocp,
        })
    }

    /// The current plan: states x̄ ((H+1) × d), controls ū (H × m) and feedback gains K
    /// (H × m × d), and the steps since it was made (None before the first solve).
    pub fn plan(&self) -> (&[f64], &[f64], &[f64], Option<usize>) {
        (&self.plan_xs, &self.plan_us, &self.plan_kfb, self.plan_step)
    }

    /// What the last solve did.
    pub fn last_solve(&self) -> &SolveStats {
        &self.stats
    }

    fn cost_of(&self, xs: &[f64], us: &[f64]) -> f64 {
        let Dims { n, m, d } = self.dims;
        common::trajectory_cost(&self.cost, self.ocp.dt, (n, m, d), xs, us)
    }

    /// u = clamp(ū_j + K_j (z − x̄_j)) from the stored plan.
    fn apply_plan(&self, j: usize, z: &[f64], u: &mut [f64]) {
        let Dims { m, d, .. } = self.dims;
        for i in 0..m {
            let mut v = self.plan_us[j * m + i];
            let row = &self.plan_kfb[(j * m + i) * d..(j * m + i + 1) * d];
            for c in 0..d {
                v += row[c] * (z[c] - self.plan_xs[j * d + c]);
            }
            u[i] = v;
        }
        clamp(u, &self.ocp.control_bounds);
    }

    /// Rolls out `us` open loop from z into `xs`; false at the first non-finite state.
    fn rollout_nominal(&mut self, z: &[f64]) -> bool {
        let Dims { m, d, .. } = self.dims;
        self.xs[..d].copy_from_slice(z);
        for t in 0..self.settings.horizon {
            let (done, rest) = self.xs.split_at_mut((t + 1) * d);
            self.model.predict_with(
                &done[t * d..],
                &self.us[t * m..(t + 1) * m],
                &mut rest[..d],
                self.work.as_mut_slice(),
            );
            if !common::all_finite(&rest[..d]) {
                return false;
            }
        }
        true
    }

    /// Forward pass with step α into the candidate buffers; its cost (+∞ if non-finite).
    fn forward(&mut self, alpha: f64) -> f64 {
        let Dims { m, d, .. } = self.dims;
        self.xs_new[..d].copy_from_slice(&self.xs[..d]);
        for t in 0..self.settings.horizon {
            for c in 0..d {
                self.dx[c] = self.xs_new[t * d + c] - self.xs[t * d + c];
            }
            for i in 0..m {
                let mut v = self.us[t * m + i] + alpha * self.kff[t * m + i];
                let row = &self.kfb[(t * m + i) * d..(t * m + i + 1) * d];
                for c in 0..d {
                    v += row[c] * self.dx[c];
                }
                self.us_new[t * m + i] = v.clamp(self.lower[i], self.upper[i]);
            }
            let (done, rest) = self.xs_new.split_at_mut((t + 1) * d);
            self.model.predict_with(
                &done[t * d..],
                &self.us_new[t * m..(t + 1) * m],
                &mut rest[..d],
                self.work.as_mut_slice(),
            );
            if !common::all_finite(&rest[..d]) {
                return f64::INFINITY;
            }
        }
        self.cost_of(&self.xs_new, &self.us_new)
    }

    /// Linearises the dynamics and expands the cost along (xs, us); false if non-finite.
    fn derivatives(&mut self) -> bool {
        let Dims { n, m, d } = self.dims;
        let cost = self.ocp.cost.as_ref();
        for t in 0..self.settings.horizon {
            let x = &self.xs[t * d..(t + 1) * d];
            let u = &self.us[t * m..(t + 1) * m];
            let a = &mut self.fa[t * d * d..(t + 1) * d * d];
            let b = &mut self.fb[t * d * m..(t + 1) * d * m];
            self.model
                .jacobians_with(x, u, &mut self.next, a, b, self.work.as_mut_slice());
            if !(common::all_finite(a) && common::all_finite(b)) {
                return false;
            }
            let l = &mut self.stage[t];
            if !cost.stage_derivatives(&x[..n], u, l) {
                return false;
            }
            if !(common::all_finite(&l.lx)
                && common::all_finite(&l.lu)
                && common::all_finite(&l.lxx)
                && common::all_finite(&l.luu)
                && common::all_finite(&l.lux))
            {
                return false;
            }
        }
        let h = self.settings.horizon;
        let x = &self.xs[h * d..h * d + n];
        cost.terminal_derivatives(x, &mut self.terminal)
            && common::all_finite(&self.terminal.lx)
            && common::all_finite(&self.terminal.lxx)
    }

    /// The backward pass with regularisation μ; false when Q̃_uu is not PD or a value is
    /// non-finite.
    fn backward(&mut self, mu: f64) -> bool {
        let Dims { n, m, d } = self.dims;
        let dt = self.ocp.dt;
        self.vx.fill(0.0);
        self.vxx.fill(0.0);
        for i in 0..n {
            self.vx[i] = self.terminal.lx[i];
            for j in 0..n {
                self.vxx[i * d + j] = self.terminal.lxx[i * n + j];
            }
        }
        for t in (0..self.settings.horizon).rev() {
            let a = &self.fa[t * d * d..(t + 1) * d * d];
            let b = &self.fb[t * d * m..(t + 1) * d * m];
            let l = &self.stage[t];
            // va = Vxx A, vb = Vxx B.
            for i in 0..d {
                for j in 0..d {
                    let mut s = 0.0;
                    for k in 0..d {
                        s += self.vxx[i * d + k] * a[k * d + j];
                    }
                    self.va[i * d + j] = s;
                }
                for j in 0..m {
                    let mut s = 0.0;
                    for k in 0..d {
                        s += self.vxx[i * d + k] * b[k * m + j];
                    }
                    self.vb[i * m + j] = s;
                }
            }
            // Qx = dt·lx + Aᵀ Vx, Qxx = dt·lxx + Aᵀ Vxx A.
            for j in 0..d {
                let mut s = if j < n { dt * l.lx[j] } else { 0.0 };
                for k in 0..d {
                    s += a[k * d + j] * self.vx[k];
                }
                self.qx[j] = s;
                for c in 0..d {
                    let mut s = if j < n && c < n {
                        dt * l.lxx[j * n + c]
                    } else {
                        0.0
                    };
                    for k in 0..d {
                        s += a[k * d + j] * self.va[k * d + c];
                    }
                    self.qxx[j * d + c] = s;
                }
            }
            // Qu = dt·lu + Bᵀ Vx, Quu = dt·luu + Bᵀ Vxx B, Qux = dt·lux + Bᵀ Vxx A.
            for i in 0..m {
                let mut s = dt * l.lu[i];
                for k in 0..d {
                    s += b[k * m + i] * self.vx[k];
                }
                self.qu[i] = s;
                for j in 0..m {
                    let mut s = dt * l.luu[i * m + j];
                    for k in 0..d {
                        s += b[k * m + i] * self.vb[k * m + j];
                    }
                    self.quu[i * m + j] = s;
                }
                for c in 0..d {
                    let mut s = if c < n { dt * l.lux[i * n + c] } else { 0.0 };
                    for k in 0..d {
                        s += b[k * m + i] * self.va[k * d + c];
                    }
                    self.qux[i * d + c] = s;
                }
            }
            for i in 0..m {
                for j in 0..m {
                    let s = 0.5 * (self.quu[i * m + j] + self.quu[j * m + i]);
                    self.quu_reg[i * m + j] = s + if i == j { mu } else { 0.0 };
                }
            }
            if !(common::all_finite(&self.qx)
                && common::all_finite(&self.qu)
                && common::all_finite(&self.qxx)
                && common::all_finite(&self.quu_reg)
                && common::all_finite(&self.qux))
            {
                return false;
            }
            for i in 0..m {
                let ubar = self.us[t * m + i];
                self.lo_t[i] = self.lower[i] - ubar;
                self.hi_t[i] = self.upper[i] - ubar;
            }
            let k_t = &self.kff[t * m..(t + 1) * m];
            if !self
                .qp
                .solve(&self.quu_reg, &self.qu, &self.lo_t, &self.hi_t, k_t)
            {
                return false;
            }
            self.kff[t * m..(t + 1) * m].copy_from_slice(&self.qp.x);
            let kfb = &mut self.kfb[t * m * d..(t + 1) * m * d];
            self.qp.feedback(&self.qux, d, kfb);
            let k = &self.kff[t * m..(t + 1) * m];
            // quk = Quu K (m×d), qk = Quu k (m).
            for i in 0..m {
                let mut s = 0.0;
                for j in 0..m {
                    s += self.quu[i * m + j] * k[j];
                }
                self.qk[i] = s;
                for c in 0..d {
                    let mut s = 0.0;
                    for j in 0..m {
                        s += self.quu[i * m + j] * kfb[j * d + c];
                    }
                    self.quk[i * d + c] = s;
                }
            }
            // Vx = Qx + Kᵀ Quu k + Kᵀ Qu + Quxᵀ k.
            for c in 0..d {
                let mut s = self.qx[c];
                for i in 0..m {
                    s += kfb[i * d + c] * (self.qk[i] + self.qu[i]) + self.qux[i * d + c] * k[i];
                }
                self.vx[c] = s;
            }
            // Vxx = Qxx + Kᵀ Quu K + Kᵀ Qux + Quxᵀ K, symmetrised.
            for r in 0..d {
                for c in 0..d {
                    let mut s = self.qxx[r * d + c];
                    for i in 0..m {
                        s += kfb[i * d + r] * (self.quk[i * d + c] + self.qux[i * d + c])
                            + self.qux[i * d + r] * kfb[i * d + c];
                    }
                    self.vxx[r * d + c] = s;
                }
            }
            for r in 0..d {
                for c in r + 1..d {
                    let s = 0.5 * (self.vxx[r * d + c] + self.vxx[c * d + r]);
                    self.vxx[r * d + c] = s;
                    self.vxx[c * d + r] = s;
                }
            }
            if !(common::all_finite(&self.vx) && common::all_finite(&self.vxx)) {
                return false;
            }
        }
        true
    }

    fn raise_mu(&mut self) {
        self.delta = (self.delta * DELTA0).max(DELTA0);
        self.mu = (self.mu * self.delta).max(MU_MIN);
    }

    fn lower_mu(&mut self) {
        self.delta = (self.delta / DELTA0).min(1.0 / DELTA0);
        self.mu = if self.mu * self.delta > MU_MIN {
            self.mu * self.delta
        } else {
            0.0
        };
    }

    /// Mean over t of max_j |k_tj| / (|ū_tj| + 1): Tassa's small-step test.
    fn step_size(&self) -> f64 {
        let m = self.dims.m;
        let h = self.settings.horizon;
        let mut total = 0.0;
        for t in 0..h {
            let mut worst: f64 = 0.0;
            for i in 0..m {
                worst = worst.max(self.kff[t * m + i].abs() / (self.us[t * m + i].abs() + 1.0));
            }
            total += worst;
        }
        total / h as f64
    }

    /// Iterates from the rolled-out nominal of cost `j`: (iterations, why it stopped, cost,
    /// whether any backward pass succeeded).
    fn optimise(&mut self, mut j: f64) -> (usize, Stop, f64, bool) {
        self.mu = 0.0;
        self.delta = 1.0;
        let mut first = 0;
        let mut have_derivatives = false;
        let mut have_policy = false;
        let mut iterations = 0;
        let mut stop = Stop::MaxIterations;
        while iterations < self.settings.max_iter {
            iterations += 1;
            if !have_derivatives {
                if !self.derivatives() {
                    stop = Stop::NonFiniteDerivatives;
                    break;
                }
                have_derivatives = true;
            }
            if !self.backward(self.mu) {
                self.stats.backward_failures += 1;
                have_policy = false;
                self.raise_mu();
                if self.mu > MU_MAX {
                    stop = Stop::Stalled;
                    break;
                }
                continue;
            }
            have_policy = true;
            if self.step_size() < 1e-4 && self.mu < 1e-5 {
                stop = Stop::Converged;
                break;
            }
            let mut accepted = None;
            for e in first..LINE_SEARCH_STEPS {
                let candidate = self.forward(0.5f64.powi(e as i32));
                self.stats.rollouts += 1;
                if candidate < j {
                    accepted = Some(candidate);
                    first = e.saturating_sub(1);
                    break;
                }
            }
            match accepted {
                Some(candidate) => {
                    let change = (j - candidate) / j.abs().max(f64::MIN_POSITIVE);
                    std::mem::swap(&mut self.xs, &mut self.xs_new);
                    std::mem::swap(&mut self.us, &mut self.us_new);
                    j = candidate;
                    have_derivatives = false;
                    self.lower_mu();
                    if change < self.settings.tolerance {
                        stop = Stop::Converged;
                        break;
                    }
                }
                None => {
                    first = 0;
                    self.stats.line_search_failures += 1;
                    self.raise_mu();
                    if self.mu > MU_MAX {
                        stop = Stop::Stalled;
                        break;
                    }
                }
            }
        }
        (iterations, stop, j, have_policy)
    }
}

impl Controller for IlqrController {
    fn reset(&mut self) {
        self.plan_step = None;
        self.kff.fill(0.0);
        self.stats = SolveStats::default();
    }

    fn control(&mut self, z: &[f64], u: &mut [f64]) -> ControlStep {
        let Dims { m, d, .. } = self.dims;
        let h = self.settings.horizon;
        if z.len() != d || !common::all_finite(z) {
            return ControlStep {
                status: SolveStatus::Failed(format!("bad model state {z:?}")),
                iterations: 0,
            };
        }
        // Between solves: the plan with its feedback.
        if let Some(step) = self.plan_step {
            let j = step + 1;
            if j < self.settings.frequency && j < h {
                self.plan_step = Some(j);
                self.apply_plan(j, z, u);
                return ControlStep {
                    status: SolveStatus::Solved,
                    iterations: 0,
                };
            }
        }
        // Warm start: the plan shifted by the steps since it was made.
        let offset = self.plan_step.map(|s| s + 1);
        match offset {
            Some(off) => {
                for t in 0..h {
                    let src = (t + off).min(h - 1);
                    self.us[t * m..(t + 1) * m]
                        .copy_from_slice(&self.plan_us[src * m..(src + 1) * m]);
                    self.kff[t * m..(t + 1) * m].fill(0.0);
                }
            }
            None => {
                for t in self.us.chunks_mut(m) {
                    common::zero_control(t, &self.ocp.control_bounds);
                }
                self.kff.fill(0.0);
            }
        }
        self.stats = SolveStats {
            rollouts: 1,
            ..SolveStats::default()
        };
        let j0 = if self.rollout_nominal(z) {
            self.cost_of(&self.xs, &self.us)
        } else {
            f64::INFINITY
        };
        if !j0.is_finite() {
            return match offset {
                Some(off) if off < h => {
                    self.plan_step = Some(off);
                    self.apply_plan(off, z, u);
                    ControlStep {
                        status: SolveStatus::Fallback(
                            "the warm-start rollout was non-finite; applied the previous plan"
                                .into(),
                        ),
                        iterations: 0,
                    }
                }
                _ => {
                    self.plan_step = None;
                    ControlStep {
                        status: SolveStatus::Failed(
                            "the first rollout was non-finite and no previous plan is left".into(),
                        ),
                        iterations: 0,
                    }
                }
            };
        }
        self.stats.initial_cost = j0;
        let (iterations, stop, j, have_policy) = self.optimise(j0);
        self.stats.iterations = iterations;
        if !have_policy {
            self.kfb.fill(0.0);
        }
        std::mem::swap(&mut self.plan_xs, &mut self.xs);
        std::mem::swap(&mut self.plan_us, &mut self.us);
        std::mem::swap(&mut self.plan_kfb, &mut self.kfb);
        self.plan_step = Some(0);
        self.stats.stop = Some(stop);
        self.stats.cost = j;
        u.copy_from_slice(&self.plan_us[..m]);
        clamp(u, &self.ocp.control_bounds);
        let status = if stop == Stop::NonFiniteDerivatives && iterations == 1 {
            SolveStatus::Fallback(
                "non-finite derivatives along the warm start; applied it unimproved".into(),
            )
        } else {
            SolveStatus::Solved
        };
        ControlStep { status, iterations }
    }
}
