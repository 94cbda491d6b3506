//! Direct transcription: the OCP over the horizon as a nonlinear program in the states *and*
//! the controls, solved by sequential quadratic programming (SQP) with a trust region, each QP
//! by the interior-point solver Clarabel. The only optimizer that enforces state bounds.
//!
//! The nonlinear program, from the current model state z_0 (fixed), over z_1..z_H (d entries
//! each, observation x_t = z_t[..n]) and u_0..u_{H−1}:
//!
//!   min  J = Σ_{t<H} dt·l(x_t, u_t) + φ(x_H)
//!   s.t. z_{t+1} = f(z_t, u_t),        t = 0..H−1,
//!        lo_u ≤ u_t ≤ hi_u,            t = 0..H−1   (control bounds),
//!        lo_x ≤ x_t ≤ hi_x,            t = 1..H     (state bounds, when the OCP has them).
//!
//! One SQP iteration at the guess (z̄, ū) solves, for w = (δu_0..δu_{H−1}, δz_1..δz_H),
//!
//!   min  gᵀw + ½ wᵀ(H + εI)w
//!   s.t. δz_{t+1} = A_t δz_t + B_t δu_t + (f(z̄_t, ū_t) − z̄_{t+1}),   δz_0 = 0,
//!        max(lo_u − ū_t, −Δ) ≤ δu_t ≤ min(hi_u − ū_t, Δ),
//!        lo_x − x̄_t ≤ δx_t ≤ hi_x − x̄_t,
//!
//! with A_t, B_t from `Model::jacobians` at (z̄_t, ū_t); g and H the gradient and Hessian of J
//! (dt·l_x, dt·l_u, φ_x; dt·[l_xx l_uxᵀ; l_ux l_uu] per stage and φ_xx, on the observation
//! block, zero beyond it). Each stage's and the terminal Hessian block is made positive
//! semidefinite by clipping its negative eigenvalues to zero (a Gauss–Newton-like convexification;
//! quadratic costs are untouched), and the ridge ε = 1e-8 on every variable keeps the QP
//! strictly convex (a proximal term on the step, so the SQP's fixed points are unaffected).
//! The QP goes to Clarabel with an upper-triangular CSC P and a CSC A: the dynamics rows as a
//! `ZeroConeT`, the finite bounds as a `NonnegativeConeT` (bounds at ±∞ are left out).
//!
//! Globalisation: the step is judged on the ℓ₁ merit function
//!
//!   M(z, u) = J(z, u) + ν (Σ_t ‖f(z_t, u_t) − z_{t+1}‖₁ + Σ_t ‖max(0, x_t − hi_x, lo_x − x_t)‖₁),
//!
//! with ν = max(ν, 1.5‖λ‖_∞) from the QP's multipliers λ of the dynamics and state-bound rows
//! (the exact-penalty condition). The predicted reduction is −(gᵀw + ½wᵀ(H + εI)w) + ν·(the
//! current infeasibility, which the linearised constraints remove); with ρ = actual/predicted,
//! a step is accepted when ρ > 1e-4 (Δ doubles, up to its initial value, when ρ > 0.75, and
//! halves when ρ < 0.25) and rejected otherwise (Δ ← Δ/4). The trust region Δ on δu starts
//! at the width of each control's bounds (1e3 when unbounded). A solve stops after
//! `iterations` QPs, on a predicted reduction below 1e-12·(1 + |M|) (the step is taken), or
//! on a step below 1e-10.
//!
//! Warm start: the previous plan shifted by the steps since it was made (z̄_0 the current state,
//! the last control repeated and its state predicted); without a plan, u = 0 clamped into the
//! bounds, rolled out. The first control of the final iterate is applied (clamped).
//!
//! Failures: a QP Clarabel does not report `Solved` or `AlmostSolved` (infeasible state
//! bounds, numerical trouble), or non-finite Jacobians or cost derivatives, make the step a
//! `Fallback` to the previous plan's next control, or `Failed` when no plan is left (none yet,
//! or all H of its controls used).
//!
//! The QP's sparsity pattern is fixed per controller, so one Clarabel solver is set up on the
//! first QP and updated in place after that (`QpWorkspace`): a control step allocates nothing
//! of ours; Clarabel's `solve` itself allocates once per call.

// Row-major matrix arithmetic reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use crate::common::{self, clamp, dims, Dims};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};
use mpcfolio_core::control::cost::CostDerivatives;
use mpcfolio_core::control::Ocp;
use mpcfolio_core::plugin::{
    ControlStep, Controller, Model, OptimizerClass, OptimizerNeeds, SolveStatus, Workspace,
};
use mpcfolio_core::space::{ConfigSpace, ValidConfig};
use mpcfolio_core::{Error, Result};
use nalgebra::DMatrix;
use std::sync::Arc;

/// The proximal ridge on every QP variable.
pub const RIDGE: f64 = 1e-8;
/// The trust region on controls without finite bounds.
const UNBOUNDED_RADIUS: f64 = 1e3;

pub struct DirectTranscription;

mpcfolio_core::hyperparameters! {
    /// Direct transcription's settings, as read from a configuration.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub struct DtSettings {
        horizon: usize = int(1, 30).default(10),
        /// SQP iterations (QPs) per control step, at most.
        iterations: usize = int(1, 20).default(5),
    }
}

impl OptimizerClass for DirectTranscription {
    fn name(&self) -> &str {
        "DirectTranscription"
    }
    fn version(&self) -> &str {
        env!("CARGO_PKG_VERSION")
    }
    fn description(&self) -> &str {
        "direct transcription solved by trust-region SQP with Clarabel QPs; enforces control \
         and state bounds, warm-started from the shifted previous solution"
    }
    fn space(&self) -> ConfigSpace {
        DtSettings::space()
    }
    fn needs(&self) -> OptimizerNeeds {
        OptimizerNeeds {
            differentiable_cost: true,
            handles_state_bounds: true,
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
        let settings = DtSettings::from_configuration(config)?;
        Ok(Box::new(DtController::new(settings, model, ocp)?))
    }
}

/// What the last solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DtStats {
    /// QPs solved, of which steps accepted.
    pub iterations: usize,
    pub accepted: usize,
    /// Merit of the warm start and of the final iterate.
    pub initial_merit: f64,
    pub merit: f64,
    /// The final penalty weight ν.
    pub penalty: f64,
}

pub struct DtController {
    settings: DtSettings,
    model: Arc<dyn Model>,
    ocp: Ocp,
    cost: common::CostFn,
    dims: Dims,
    lower: Vec<f64>,
    upper: Vec<f64>,
    radius0: Vec<f64>,
    radius: Vec<f64>,
    // The iterate: states (H+1)×d (z_0 the current state), controls H×m.
    zs: Vec<f64>,
    us: Vec<f64>,
    // A candidate.
    zs_new: Vec<f64>,
    us_new: Vec<f64>,
    // The last solve's plan and the steps since it was made.
    plan_zs: Vec<f64>,
    plan_us: Vec<f64>,
    plan_step: Option<usize>,
    // Linearisation: f(z̄_t, ū_t), A_t, B_t.
    fz: Vec<f64>,
    fa: Vec<f64>,
    fb: Vec<f64>,
    stage: Vec<CostDerivatives>,
    terminal: CostDerivatives,
    pred: Vec<f64>,
    /// The model's scratch: a batch of H rows, and Jacobians.
    work: Workspace,
    stats: DtStats,
    qp: QpWorkspace,
}

impl DtController {
    pub fn new(settings: DtSettings, model: Arc<dyn Model>, ocp: Ocp) -> Result<Self> {
        let dm = dims("DirectTranscription", model.as_ref(), &ocp)?;
        let (n, m, d, h) = (dm.n, dm.m, dm.d, settings.horizon);
        if h == 0 || settings.iterations == 0 {
            return Err(Error::invalid(
                "DirectTranscription",
                "configuration",
                "horizon and iterations must be at least 1",
            ));
        }
        let mut probe = CostDerivatives::new(n, m);
        let (x0, u0) = (vec![0.0; n], vec![0.0; m]);
        if !ocp.cost.stage_derivatives(&x0, &u0, &mut probe)
            || !ocp.cost.terminal_derivatives(&x0, &mut probe)
        {
            return Err(Error::invalid(
                "DirectTranscription",
                "cost",
                "needs a differentiable cost (threshold costs are not); use MPPI or CEM",
            ));
        }
        let (lower, upper) = ocp.control_bounds.iter().copied().unzip();
        let radius0 = common::range_scale(&ocp.control_bounds, 1.0, UNBOUNDED_RADIUS);
        let qp = QpWorkspace::new(dm, h, &ocp);
        Ok(DtController {
            settings,
            cost: common::CostFn::new(&ocp.cost),
            work: Workspace::new(model.as_ref(), h),
            model,
            ocp,
            dims: dm,
            lower,
            upper,
            radius: radius0.clone(),
            radius0,
            zs: vec![0.0; (h + 1) * d],
            us: vec![0.0; h * m],
            zs_new: vec![0.0; (h + 1) * d],
            us_new: vec![0.0; h * m],
            plan_zs: vec![0.0; (h + 1) * d],
            plan_us: vec![0.0; h * m],
            plan_step: None,
            fz: vec![0.0; h * d],
            fa: vec![0.0; h * d * d],
            fb: vec![0.0; h * d * m],
            stage: (0..h).map(|_| CostDerivatives::new(n, m)).collect(),
            terminal: CostDerivatives::new(n, m),
            pred: vec![0.0; h * d],
            stats: DtStats::default(),
            qp,
        })
    }

    /// The last solve's plan: states (H+1)×d, controls H×m, and the steps since it was made.
    pub fn plan(&self) -> (&[f64], &[f64], Option<usize>) {
        (&self.plan_zs, &self.plan_us, self.plan_step)
    }

    pub fn last_solve(&self) -> &DtStats {
        &self.stats
    }

    /// The warm start for model state z.
    fn warm_start(&mut self, z: &[f64]) {
        let Dims { m, d, .. } = self.dims;
        let h = self.settings.horizon;
        self.zs[..d].copy_from_slice(z);
        match self.plan_step {
            Some(k) => {
                let s = k + 1;
                for t in 0..h {
                    let j = (t + s).min(h - 1);
                    self.us[t * m..(t + 1) * m].copy_from_slice(&self.plan_us[j * m..(j + 1) * m]);
                }
                for t in 1..h {
                    let j = (t + s).min(h);
                    self.zs[t * d..(t + 1) * d].copy_from_slice(&self.plan_zs[j * d..(j + 1) * d]);
                }
                // The last state: predicted from the one before it.
                let (done, rest) = self.zs.split_at_mut(h * d);
                self.model.predict_with(
                    &done[(h - 1) * d..],
                    &self.us[(h - 1) * m..],
                    &mut rest[..d],
                    self.work.as_mut_slice(),
                );
                for t in 0..h {
                    clamp(&mut self.us[t * m..(t + 1) * m], &self.ocp.control_bounds);
                }
            }
            None => {
                for t in 0..h {
                    common::zero_control(
                        &mut self.us[t * m..(t + 1) * m],
                        &self.ocp.control_bounds,
                    );
                }
                for t in 0..h {
                    let (done, rest) = self.zs.split_at_mut((t + 1) * d);
                    self.model.predict_with(
                        &done[t * d..],
                        &self.us[t * m..(t + 1) * m],
                        &mut rest[..d],
                        self.work.as_mut_slice(),
                    );
                }
            }
        }
        // A non-finite guess (a diverging rollout) restarts from the current state held.
        if !common::all_finite(&self.zs) {
            for t in 1..=h {
                self.zs.copy_within(0..d, t * d);
            }
        }
    }

    /// Cost, infeasibility (defects and state-bound violations, ℓ₁) of a trajectory.
    fn evaluate(&mut self, candidate: bool) -> (f64, f64) {
        let Dims { n, m, d } = self.dims;
        let h = self.settings.horizon;
        let (zs, us) = if candidate {
            (&self.zs_new, &self.us_new)
        } else {
            (&self.zs, &self.us)
        };
        self.model
            .predict_with(&zs[..h * d], us, &mut self.pred, self.work.as_mut_slice());
        let j = common::trajectory_cost(&self.cost, self.ocp.dt, (n, m, d), zs, us);
        let mut infeasibility = 0.0;
        for t in 0..h {
            for i in 0..d {
                infeasibility += (self.pred[t * d + i] - zs[(t + 1) * d + i]).abs();
            }
        }
        if let Some(sb) = &self.ocp.state_bounds {
            for t in 1..=h {
                for (i, (lo, hi)) in sb.iter().enumerate() {
                    let x = zs[t * d + i];
                    infeasibility += (x - hi).max(lo - x).max(0.0);
                }
            }
        }
        if !infeasibility.is_finite() {
            infeasibility = f64::INFINITY;
        }
        (j, infeasibility)
    }

    /// Jacobians and cost derivatives along the iterate; false when any is non-finite.
    fn linearise(&mut self) -> bool {
        let Dims { n, m, d } = self.dims;
        let h = self.settings.horizon;
        for t in 0..h {
            let z = &self.zs[t * d..(t + 1) * d];
            let u = &self.us[t * m..(t + 1) * m];
            self.model.jacobians_with(
                z,
                u,
                &mut self.fz[t * d..(t + 1) * d],
                &mut self.fa[t * d * d..(t + 1) * d * d],
                &mut self.fb[t * d * m..(t + 1) * d * m],
                self.work.as_mut_slice(),
            );
            let l = &mut self.stage[t];
            if !(self.ocp.cost.stage_derivatives(&z[..n], u, l)
                && common::all_finite(&l.lx)
                && common::all_finite(&l.lu)
                && common::all_finite(&l.lxx)
                && common::all_finite(&l.luu)
                && common::all_finite(&l.lux))
            {
                return false;
            }
        }
        let x = &self.zs[h * d..h * d + n];
        self.ocp.cost.terminal_derivatives(x, &mut self.terminal)
            && common::all_finite(&self.terminal.lx)
            && common::all_finite(&self.terminal.lxx)
            && common::all_finite(&self.fz)
            && common::all_finite(&self.fa)
            && common::all_finite(&self.fb)
    }

    /// Fills the QP at the iterate with trust region `radius` (per control) into the
    /// workspace and solves it; the step is left in `self.qp.w`.
    fn solve_qp(&mut self, radius: &[f64]) -> std::result::Result<QpStep, QpFailure> {
        let Dims { n, m, d } = self.dims;
        let h = self.settings.horizon;
        let dt = self.ocp.dt;
        let qp = &mut self.qp;
        let nu = h * m;
        let iu = |t: usize, i: usize| t * m + i;
        let iz = |t: usize, j: usize| nu + (t - 1) * d + j;

        // Objective: the stage and terminal blocks, each made positive semi-definite.
        qp.q.fill(0.0);
        let mut entry = 0;
        for t in 0..h {
            let l = &self.stage[t];
            let nx = if t == 0 { 0 } else { n };
            let k = nx + m;
            for i in 0..nx {
                qp.q[iz(t, i)] += dt * l.lx[i];
            }
            for i in 0..m {
                qp.q[iu(t, i)] += dt * l.lu[i];
            }
            for a in 0..k {
                for b in 0..k {
                    let v = match (a < nx, b < nx) {
                        (true, true) => 0.5 * (l.lxx[a * n + b] + l.lxx[b * n + a]),
                        (false, false) => {
                            let (a, b) = (a - nx, b - nx);
                            0.5 * (l.luu[a * m + b] + l.luu[b * m + a])
                        }
                        (false, true) => l.lux[(a - nx) * n + b],
                        (true, false) => l.lux[(b - nx) * n + a],
                    };
                    qp.block[a * k + b] = dt * v;
                }
            }
            entry = qp.write_block(k, entry);
        }
        for i in 0..n {
            qp.q[iz(h, i)] += self.terminal.lx[i];
        }
        for a in 0..n {
            for b in 0..n {
                qp.block[a * n + b] =
                    0.5 * (self.terminal.lxx[a * n + b] + self.terminal.lxx[b * n + a]);
            }
        }
        qp.write_block(n, entry);

        // Constraints A w + s = b: dynamics (s = 0), then bounds (s ≥ 0), in the pattern's
        // order (`QpWorkspace::new`).
        let mut a_at = 0;
        let mut set = |v: f64| {
            qp.a.nzval[qp.a_index[a_at]] = v;
            a_at += 1;
        };
        let mut row = 0;
        for t in 0..h {
            let a_t = &self.fa[t * d * d..(t + 1) * d * d];
            let b_t = &self.fb[t * d * m..(t + 1) * d * m];
            for r in 0..d {
                set(1.0);
                if t > 0 {
                    for c in 0..d {
                        set(-a_t[r * d + c]);
                    }
                }
                for c in 0..m {
                    set(-b_t[r * m + c]);
                }
                qp.b[row] = self.fz[t * d + r] - self.zs[(t + 1) * d + r];
                row += 1;
            }
        }
        if let Some(sb) = &self.ocp.state_bounds {
            for t in 1..=h {
                for (i, (lo, hi)) in sb.iter().enumerate() {
                    let x = self.zs[t * d + i];
                    if hi.is_finite() {
                        set(1.0);
                        qp.b[row] = hi - x;
                        row += 1;
                    }
                    if lo.is_finite() {
                        set(-1.0);
                        qp.b[row] = x - lo;
                        row += 1;
                    }
                }
            }
        }
        for t in 0..h {
            for i in 0..m {
                let u = self.us[t * m + i];
                set(1.0);
                qp.b[row] = (self.upper[i] - u).min(radius[i]);
                set(-1.0);
                qp.b[row + 1] = -(self.lower[i] - u).max(-radius[i]);
                row += 2;
            }
        }
        debug_assert_eq!(row, qp.b.len());

        let solver = match &mut qp.solver {
            Some(solver) => {
                let updated = solver
                    .update_P(&qp.p.nzval)
                    .and_then(|_| solver.update_q(&qp.q))
                    .and_then(|_| solver.update_A(&qp.a.nzval))
                    .and_then(|_| solver.update_b(&qp.b));
                updated.map_err(|e| QpFailure(format!("the QP could not be updated: {e}")))?;
                solver
            }
            None => {
                let settings = DefaultSettings {
                    verbose: false,
                    // Data updates need the problem as given (no rows removed).
                    presolve_enable: false,
                    ..DefaultSettings::default()
                };
                let solver = DefaultSolver::new(&qp.p, &qp.q, &qp.a, &qp.b, &qp.cones, settings)
                    .map_err(|e| QpFailure(format!("the QP could not be set up: {e}")))?;
                qp.solver.insert(solver)
            }
        };
        solver.solve();
        let status = solver.solution.status;
        if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            return Err(QpFailure(format!("the QP was not solved: {status:?}")));
        }
        qp.w.copy_from_slice(&solver.solution.x);
        if !common::all_finite(&qp.w) {
            return Err(QpFailure("the QP's solution is not finite".into()));
        }
        let multiplier = solver.solution.z[..qp.n_eq + qp.n_state]
            .iter()
            .fold(0.0f64, |acc, v| acc.max(v.abs()));
        // gᵀw + ½wᵀPw with P's upper triangle.
        let mut model = 0.0;
        for (k, qk) in qp.q.iter().enumerate() {
            model += qk * qp.w[k];
        }
        for c in 0..qp.nvar {
            for at in qp.p.colptr[c]..qp.p.colptr[c + 1] {
                let r = qp.p.rowval[at];
                let f = if r == c { 0.5 } else { 1.0 };
                model += f * qp.p.nzval[at] * qp.w[r] * qp.w[c];
            }
        }
        Ok(QpStep { multiplier, model })
    }

    /// The SQP loop from the warm start; the QPs solved, or the reason it failed.
    fn optimise(&mut self) -> std::result::Result<usize, String> {
        // The trust region's buffer lives in the controller (no allocation per step).
        let mut radius = std::mem::take(&mut self.radius);
        radius.copy_from_slice(&self.radius0);
        let result = self.sqp(&mut radius);
        self.radius = radius;
        result
    }

    fn sqp(&mut self, radius: &mut [f64]) -> std::result::Result<usize, String> {
        let Dims { m, d, .. } = self.dims;
        let h = self.settings.horizon;
        let nu = h * m;
        let mut penalty = 0.0f64;
        let (mut j, mut infeasibility) = self.evaluate(false);
        self.stats = DtStats {
            initial_merit: j + penalty * infeasibility,
            ..Default::default()
        };
        let mut qps = 0;
        for _ in 0..self.settings.iterations {
            if !self.linearise() {
                return Err("non-finite model Jacobians or cost derivatives".into());
            }
            let step = self.solve_qp(radius).map_err(|QpFailure(e)| e)?;
            qps += 1;
            penalty = penalty.max(1.5 * step.multiplier);
            self.us_new.copy_from_slice(&self.us);
            self.zs_new.copy_from_slice(&self.zs);
            for k in 0..nu {
                self.us_new[k] += self.qp.w[k];
            }
            for k in 0..h * d {
                self.zs_new[d + k] += self.qp.w[nu + k];
            }
            for t in 0..h {
                clamp(
                    &mut self.us_new[t * m..(t + 1) * m],
                    &self.ocp.control_bounds,
                );
            }
            let merit = if infeasibility.is_finite() {
                j + penalty * infeasibility
            } else {
                f64::INFINITY
            };
            let predicted = -step.model + penalty * infeasibility;
            let (j_new, inf_new) = self.evaluate(true);
            let merit_new = j_new + penalty * inf_new;
            let largest = self.qp.w.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let tiny = predicted.is_finite() && predicted <= 1e-12 * (1.0 + merit.abs());
            let rho = (merit - merit_new) / predicted;
            let accept = merit_new.is_finite() && (tiny || !merit.is_finite() || rho > 1e-4);
            if accept {
                std::mem::swap(&mut self.us, &mut self.us_new);
                std::mem::swap(&mut self.zs, &mut self.zs_new);
                (j, infeasibility) = (j_new, inf_new);
                self.stats.accepted += 1;
                if rho > 0.75 {
                    for (r, r0) in radius.iter_mut().zip(&self.radius0) {
                        *r = (2.0 * *r).min(*r0);
                    }
                } else if rho < 0.25 {
                    radius.iter_mut().for_each(|r| *r *= 0.5);
                }
            } else {
                radius.iter_mut().for_each(|r| *r *= 0.25);
            }
            if tiny || largest < 1e-10 {
                break;
            }
        }
        self.stats.iterations = qps;
        self.stats.merit = j + penalty * infeasibility;
        self.stats.penalty = penalty;
        Ok(qps)
    }
}

impl Controller for DtController {
    fn reset(&mut self) {
        self.plan_step = None;
        self.stats = DtStats::default();
    }

    fn control(&mut self, z: &[f64], u: &mut [f64]) -> ControlStep {
        let Dims { m, d, .. } = self.dims;
        let h = self.settings.horizon;
        if z.len() != d || !common::all_finite(z) {
            return self.fallback(
                u,
                "the model state is not finite or of the wrong size".into(),
            );
        }
        self.warm_start(z);
        match self.optimise() {
            Ok(iterations) => {
                u.copy_from_slice(&self.us[..m]);
                clamp(u, &self.ocp.control_bounds);
                if !common::all_finite(u) {
                    return self.fallback(u, "the plan's control is not finite".into());
                }
                self.plan_zs.copy_from_slice(&self.zs);
                self.plan_us.copy_from_slice(&self.us);
                self.plan_step = Some(0);
                debug_assert_eq!(self.plan_us.len(), h * m);
                ControlStep {
                    status: SolveStatus::Solved,
                    iterations,
                }
            }
            Err(reason) => self.fallback(u, reason),
        }
    }
}

impl DtController {
    /// The previous plan's next control, or Failed when none is left.
    fn fallback(&mut self, u: &mut [f64], reason: String) -> ControlStep {
        let m = self.dims.m;
        let h = self.settings.horizon;
        match self.plan_step {
            Some(k) if k + 1 < h => {
                let j = k + 1;
                u.copy_from_slice(&self.plan_us[j * m..(j + 1) * m]);
                clamp(u, &self.ocp.control_bounds);
                self.plan_step = Some(j);
                ControlStep {
                    status: SolveStatus::Fallback(reason),
                    iterations: 0,
                }
            }
            _ => {
                self.plan_step = None;
                common::zero_control(u, &self.ocp.control_bounds);
                ControlStep {
                    status: SolveStatus::Failed(reason),
                    iterations: 0,
                }
            }
        }
    }
}

mod qp;
use qp::{QpFailure, QpStep, QpWorkspace};

#[cfg(test)]
mod tests;
