//! CEM: the cross-entropy method over open-loop control sequences (as in PETS-style MPC).
//!
//! Each step: start from the shifted mean of the previous step (u = 0 clamped at the first
//! step) and the initial std, `init_std`·(hi − lo) per control (`init_std` absolute for an
//! unbounded control). Then `iterations` times: sample `population` sequences
//! clamp(μ + s ⊙ ε) (sample 0 is μ itself), roll them out together (one `predict_batch` per
//! time step), keep the ⌈elites·population⌉ cheapest (at least 2), and refit μ and s as their
//! mean and standard deviation. The first control of μ is applied, and μ shifts by one step
//! (last control repeated) to warm-start the next step.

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

pub struct Cem;

mpcfolio_core::hyperparameters! {
    /// CEM's settings, as read from a configuration.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct CemSettings {
        horizon: usize = int(5, 30).default(20),
        population: usize = int(50, 1000).default(200),
        /// Fraction of the population kept as elites.
        elites: f64 = float(0.05, 0.5).default(0.1),
        iterations: usize = int(1, 10).default(4),
        /// Initial std as a fraction of each control's range hi − lo.
        init_std: f64 = float(0.05, 1.0).default(0.5),
    }
}

impl CemSettings {
    fn elite_count(&self) -> usize {
        ((self.elites * self.population as f64).ceil() as usize).clamp(2, self.population)
    }
}

impl OptimizerClass for Cem {
    fn name(&self) -> &str {
        "CEM"
    }
    fn version(&self) -> &str {
        env!("CARGO_PKG_VERSION")
    }
    fn description(&self) -> &str {
        "cross-entropy method: refits a Gaussian over control sequences to the cheapest \
         sampled rollouts; any cost"
    }
    fn space(&self) -> ConfigSpace {
        CemSettings::space()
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
        let settings = CemSettings::from_configuration(config)?;
        Ok(Box::new(CemController::new(settings, model, ocp, seed)?))
    }
}

pub struct CemController {
    settings: CemSettings,
    model: Arc<dyn Model>,
    ocp: Ocp,
    dims: Dims,
    seed: u64,
    rng: Rng,
    init_std: Vec<f64>,
    mean: Vec<f64>,
    std: Vec<f64>,
    sequences: Vec<f64>,
    costs: Vec<f64>,
    order: Vec<usize>,
    rollout: BatchRollout,
    cost: common::CostFn,
    plan_age: Option<usize>,
}

impl CemController {
    pub fn new(settings: CemSettings, model: Arc<dyn Model>, ocp: Ocp, seed: u64) -> Result<Self> {
        let dims = dims("CEM", model.as_ref(), &ocp)?;
        let (h, k, m) = (settings.horizon, settings.population, dims.m);
        let init_std =
            common::range_scale(&ocp.control_bounds, settings.init_std, settings.init_std);
        let rollout = BatchRollout::new(model.as_ref(), dims, k, h);
        let mut c = CemController {
            settings,
            model,
            dims,
            seed,
            rng: rng::seeded(seed),
            init_std,
            mean: vec![0.0; h * m],
            std: vec![0.0; h * m],
            sequences: vec![0.0; k * h * m],
            costs: vec![0.0; k],
            order: (0..k).collect(),
            rollout,
            cost: common::CostFn::new(&ocp.cost),
            plan_age: None,
            ocp,
        };
        c.reset();
        Ok(c)
    }

    /// The mean control sequence (H × m).
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }
}

impl Controller for CemController {
    fn reset(&mut self) {
        self.rng = rng::seeded(self.seed);
        for t in self.mean.chunks_mut(self.dims.m) {
            common::zero_control(t, &self.ocp.control_bounds);
        }
        self.plan_age = None;
    }

    fn control(&mut self, z: &[f64], u: &mut [f64]) -> ControlStep {
        let (h, k, m) = (self.settings.horizon, self.settings.population, self.dims.m);
        let hm = h * m;
        let bounds = &self.ocp.control_bounds;
        if !common::all_finite(z) {
            return ControlStep {
                status: SolveStatus::Failed(format!("non-finite model state {z:?}")),
                iterations: 0,
            };
        }
        let elites = self.settings.elite_count();
        for (s, s0) in self
            .std
            .chunks_mut(m)
            .zip(std::iter::repeat(&self.init_std))
        {
            s.copy_from_slice(s0);
        }
        let mut improved = false;
        let mut iterations = 0;

        for _ in 0..self.settings.iterations {
            iterations += 1;
            self.sequences[..hm].copy_from_slice(&self.mean);
            for p in 1..k {
                let seq = &mut self.sequences[p * hm..(p + 1) * hm];
                for (i, v) in seq.iter_mut().enumerate() {
                    let e: f64 = StandardNormal.sample(&mut self.rng);
                    *v = self.mean[i] + self.std[i] * e;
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
            if alive == 0 {
                break;
            }
            // From the identity each time, so the elites' order (and the rounding of their
            // mean) never depends on earlier steps.
            for (i, o) in self.order.iter_mut().enumerate() {
                *o = i;
            }
            let costs = &self.costs;
            self.order
                .select_nth_unstable_by(elites - 1, |a, b| costs[*a].total_cmp(&costs[*b]));
            let chosen = &self.order[..elites];
            let usable = chosen.iter().filter(|&&p| costs[p].is_finite()).count();
            if usable == 0 {
                break;
            }
            // Refit over the finite elites only.
            self.mean.fill(0.0);
            self.std.fill(0.0);
            for &p in chosen.iter().filter(|&&p| costs[p].is_finite()) {
                let seq = &self.sequences[p * hm..(p + 1) * hm];
                for (a, v) in self.mean.iter_mut().zip(seq) {
                    *a += v;
                }
            }
            let inv = 1.0 / usable as f64;
            self.mean.iter_mut().for_each(|a| *a *= inv);
            for &p in chosen.iter().filter(|&&p| costs[p].is_finite()) {
                let seq = &self.sequences[p * hm..(p + 1) * hm];
                for ((s, v), mu) in self.std.iter_mut().zip(seq).zip(&self.mean) {
                    *s += (v - mu) * (v - mu);
                }
            }
            self.std.iter_mut().for_each(|s| *s = (*s * inv).sqrt());
            improved = true;
        }
        let status = if improved {
            self.plan_age = Some(1);
            SolveStatus::Solved
        } else {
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
                        iterations,
                    }
                }
            }
        };
        u.copy_from_slice(&self.mean[..m]);
        clamp(u, bounds);
        self.mean.copy_within(m.., 0);
        self.mean.copy_within((h - 2) * m..(h - 1) * m, (h - 1) * m);
        ControlStep { status, iterations }
    }
}
