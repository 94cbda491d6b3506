//! MPPI: model predictive path integral control (Williams et al. 2017, "Information
//! theoretic MPC for model-based reinforcement learning"), one sampling update per step.
//!
//! Each step: draw K noise sequences ε_k (H × m, Gaussian, std σ·w_j per control where w_j is
//! the half-width (hi − lo)/2 of control j's bounds, or σ itself when the bound is infinite),
//! form v_k = clamp(U + ε_k) (path 0 keeps ε = 0, the nominal itself), roll all K paths out
//! together (one `predict_batch` of K rows per time step), cost each path
//! S_k = Σ_t dt·l(x_t, v_t) + φ(x_H), weight w_k ∝ exp(−(S_k − S_min)/λ) and set
//! U ← Σ_k w_k v_k (= U + Σ w_k ε̃_k with the clamped noise ε̃, so U stays in bounds). The
//! first control of U is applied and U shifts by one step (the last control repeated).
//!
//! Differences from AutoMPC's MPPI: σ is a standard deviation (AutoMPC's `sigma` is a
//! variance in units of u_max²), no λ·uᵀΣ⁻¹ε term is added to S (the OCP's own control cost
//! penalises effort), the cold start is u = 0 (AutoMPC draws it at random), and the
//! temperature is called `lambda` (AutoMPC: `lmda`).
//!
//! Randomness: a ChaCha8 stream seeded by the build seed and rewound by `reset`, so every
//! episode of a controller draws the same noise.

use crate::common::{self, clamp, dims, Dims};
use crate::sampling::BatchRollout;
use mpcfolio_core::control::Ocp;
use mpcfolio_core::plugin::{
    ControlStep, Controller, Model, OptimizerClass, OptimizerNeeds, SolveStatus,
};
use mpcfolio_core::rng::{self, Rng};
use mpcfolio_core::space::{ConfigSpace, ValidConfig};
use mpcfolio_core::Result;
use rand_distr::{Distribution, StandardNormal};
use std::sync::Arc;

pub struct Mppi;

mpcfolio_core::hyperparameters! {
    /// MPPI's settings, as read from a configuration.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct MppiSettings {
        horizon: usize = int(5, 30).default(20),
        /// Noise standard deviation in units of each control's half-width.
        sigma: f64 = float(1e-4, 2.0).log().default(1.0),
        lambda: f64 = float(0.1, 2.0).default(1.0),
        num_path: usize = int(100, 1000).default(200),
    }
}

impl OptimizerClass for Mppi {
    fn name(&self) -> &str {
        "MPPI"
    }
    fn version(&self) -> &str {
        env!("CARGO_PKG_VERSION")
    }
    fn description(&self) -> &str {
        "model predictive path integral control: a sampling planner over num_path noisy \
         control sequences, averaged with weights exp(−cost/λ); any cost"
    }
    fn space(&self) -> ConfigSpace {
        MppiSettings::space()
    }
    fn needs(&self) -> OptimizerNeeds {
        OptimizerNeeds::default()
    }
    fn build(
        &self,
        config: &ValidConfig,
        model: Arc<dyn Model>,
        ocp: Ocp,
        seed: u64,
    ) -> Result<Box<dyn Controller>> {
        let settings = MppiSettings::from_configuration(config)?;
        Ok(Box::new(MppiController::new(settings, model, ocp, seed)?))
    }
}

pub struct MppiController {
    settings: MppiSettings,
    model: Arc<dyn Model>,
    ocp: Ocp,
    dims: Dims,
    seed: u64,
    rng: Rng,
    /// Noise std per control.
    scale: Vec<f64>,
    /// The nominal sequence U (H × m).
    nominal: Vec<f64>,
    /// Clamped perturbed sequences v_k (K × H × m).
    sequences: Vec<f64>,
    costs: Vec<f64>,
    rollout: BatchRollout,
    cost: common::CostFn,
    /// Steps since the last successful update; None before the first one.
    plan_age: Option<usize>,
}

impl MppiController {
    pub fn new(settings: MppiSettings, model: Arc<dyn Model>, ocp: Ocp, seed: u64) -> Result<Self> {
        let dims = dims("MPPI", model.as_ref(), &ocp)?;
        let (h, k, m) = (settings.horizon, settings.num_path, dims.m);
        // σ · (hi − lo)/2, or σ for an unbounded control.
        let scale = common::range_scale(&ocp.control_bounds, 0.5 * settings.sigma, settings.sigma);
        let rollout = BatchRollout::new(model.as_ref(), dims, k, h);
        let mut c = MppiController {
            settings,
            model,
            dims,
            seed,
            rng: rng::seeded(seed),
            scale,
            nominal: vec![0.0; h * m],
            sequences: vec![0.0; k * h * m],
            costs: vec![0.0; k],
            rollout,
            cost: common::CostFn::new(&ocp.cost),
            plan_age: None,
            ocp,
        };
        c.reset();
        Ok(c)
    }

    /// The nominal control sequence U (H × m), for tests and diagnostics.
    pub fn nominal(&self) -> &[f64] {
        &self.nominal
    }

    fn shift(&mut self) {
        let (h, m) = (self.settings.horizon, self.dims.m);
        self.nominal.copy_within(m.., 0);
        self.nominal
            .copy_within((h - 2) * m..(h - 1) * m, (h - 1) * m);
    }
}

impl Controller for MppiController {
    fn reset(&mut self) {
        self.rng = rng::seeded(self.seed);
        for t in self.nominal.chunks_mut(self.dims.m) {
            common::zero_control(t, &self.ocp.control_bounds);
        }
        self.plan_age = None;
    }

    fn control(&mut self, z: &[f64], u: &mut [f64]) -> ControlStep {
        let (h, k, m) = (self.settings.horizon, self.settings.num_path, self.dims.m);
        let bounds = &self.ocp.control_bounds;
        if !common::all_finite(z) {
            return ControlStep {
                status: SolveStatus::Failed(format!("non-finite model state {z:?}")),
                iterations: 0,
            };
        }
        // Perturbed, clamped sequences; path 0 is the nominal itself.
        self.sequences[..h * m].copy_from_slice(&self.nominal);
        for p in 1..k {
            let seq = &mut self.sequences[p * h * m..(p + 1) * h * m];
            for (i, v) in seq.iter_mut().enumerate() {
                let e: f64 = StandardNormal.sample(&mut self.rng);
                *v = self.nominal[i] + self.scale[i % m] * e;
            }
            for row in seq.chunks_mut(m) {
                clamp(row, bounds);
            }
        }
        let alive = self.rollout.evaluate(
            self.model.as_ref(),
            &self.cost,
            self.ocp.dt,
            z,
            &self.sequences,
            &mut self.costs,
        );
        let status = if alive == 0 {
            match self.plan_age {
                Some(age) if age < h => {
                    self.plan_age = Some(age + 1);
                    SolveStatus::Fallback(
                        "every sampled rollout was non-finite; applied the previous plan".into(),
                    )
                }
                _ => {
                    return ControlStep {
                        status: SolveStatus::Failed(
                            "every sampled rollout was non-finite and no previous plan is left"
                                .into(),
                        ),
                        iterations: 1,
                    }
                }
            }
        } else {
            let best = self.costs.iter().copied().fold(f64::INFINITY, f64::min);
            let mut total = 0.0;
            for c in self.costs.iter_mut() {
                // exp(−∞) = 0 for the dead paths.
                *c = (-(*c - best) / self.settings.lambda).exp();
                total += *c;
            }
            self.nominal.fill(0.0);
            for p in 0..k {
                let w = self.costs[p] / total;
                if w == 0.0 {
                    continue;
                }
                let seq = &self.sequences[p * h * m..(p + 1) * h * m];
                for (a, v) in self.nominal.iter_mut().zip(seq) {
                    *a += w * v;
                }
            }
            self.plan_age = Some(1);
            SolveStatus::Solved
        };
        u.copy_from_slice(&self.nominal[..m]);
        clamp(u, bounds);
        self.shift();
        ControlStep {
            status,
            iterations: 1,
        }
    }
}
