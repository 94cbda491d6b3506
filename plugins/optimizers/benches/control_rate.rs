//! Control steps per second of iLQR and MPPI on the cart-pole swing-up task, planning with the
//! true dynamics and with a trained MLP (AutoMPC's default 2 × 128 relu network). iLQR runs on
//! one thread; MPPI and CEM roll their paths out on rayon's pool (every core; `--threads N`).
//!
//! cargo bench -p mpcfolio-optimizers --bench control_rate -- [--epochs 50] [--trajs 100]
//!     [--no-mlp] [--count] [--threads N]
//!
//! Each row is one closed-loop episode of the task (200 steps on the true simulator); the rate
//! is steps / total time inside `Controller::control`. `--count` also reports model calls per
//! step (through a counting wrapper, which adds a little overhead).

use mpcfolio_core::control::closed_loop::{self, Episode, SimulatorPlant, TrueDynamics};
use mpcfolio_core::control::cost::QuadraticCost;
use mpcfolio_core::control::Ocp;
use mpcfolio_core::plugin::{
    Benchmark, ControlStep, Controller, Model, ModelClass, OptimizerClass,
};
use mpcfolio_core::space::Value;
use mpcfolio_optimizers::{cem::Cem, ilqr::Ilqr, mppi::Mppi};
use std::sync::Arc;
use std::time::Instant;

fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

/// Counts solver iterations of the wrapped controller.
struct Tally<'a> {
    inner: &'a mut dyn Controller,
    iterations: usize,
    steps: usize,
}

impl Controller for Tally<'_> {
    fn reset(&mut self) {
        self.inner.reset();
    }
    fn control(&mut self, z: &[f64], u: &mut [f64]) -> ControlStep {
        let s = self.inner.control(z, u);
        self.iterations += s.iterations;
        self.steps += 1;
        s
    }
}

/// Counts and times model calls.
struct Counted {
    inner: Arc<dyn Model>,
    stats: std::sync::Mutex<[f64; 4]>,
}

impl Model for Counted {
    fn system(&self) -> &mpcfolio_core::data::System {
        self.inner.system()
    }
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }
    fn state_at(&self, traj: &mpcfolio_core::data::Trajectory, t: usize, out: &mut [f64]) {
        self.inner.state_at(traj, t, out)
    }
    fn workspace_len(&self, rows: usize) -> usize {
        self.inner.workspace_len(rows)
    }
    fn jacobians_workspace_len(&self) -> usize {
        self.inner.jacobians_workspace_len()
    }
    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], work: &mut [f64]) {
        let t = Instant::now();
        self.inner.predict_with(states, controls, out, work);
        let mut s = self.stats.lock().unwrap();
        s[0] += 1.0;
        s[1] += t.elapsed().as_secs_f64();
    }
    fn parameters(&self) -> serde_json::Value {
        self.inner.parameters()
    }
    fn jacobians_with(
        &self,
        z: &[f64],
        u: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
        work: &mut [f64],
    ) {
        let t = Instant::now();
        self.inner.jacobians_with(z, u, next, a, b, work);
        let mut s = self.stats.lock().unwrap();
        s[2] += 1.0;
        s[3] += t.elapsed().as_secs_f64();
    }
}

fn paper_cost() -> QuadraticCost {
    QuadraticCost::diagonal(
        &[47.4, 0.128, 2.32, 0.041],
        &[0.0206],
        &[3.82, 1.52, 47.6, 7.24],
        &[0.0; 4],
    )
    .unwrap()
}

fn row(
    label: &str,
    bench: &Arc<dyn Benchmark>,
    model: Arc<dyn Model>,
    class: &dyn OptimizerClass,
    changes: &[(&str, Value)],
) {
    let count = std::env::args().any(|a| a == "--count");
    let counted = Arc::new(Counted {
        inner: model.clone(),
        stats: Default::default(),
    });
    let model: Arc<dyn Model> = if count { counted.clone() } else { model };
    let mut cfg = class.space().default_configuration();
    for (k, v) in changes {
        cfg.insert(*k, v.clone());
    }
    let ocp = Ocp::new(Arc::new(paper_cost()), vec![(-20.0, 20.0)], None, 0.05).unwrap();
    let built = Instant::now();
    let mut c = class.build_checked(&cfg, model.clone(), ocp, 0).unwrap();
    let build_ms = built.elapsed().as_secs_f64() * 1e3;
    let sim = bench.simulator().unwrap();
    let mut plant = SimulatorPlant::new(sim.system().clone(), sim.session().unwrap());
    let task = bench.task();
    let mut tally = Tally {
        inner: c.as_mut(),
        iterations: 0,
        steps: 0,
    };
    let r = closed_loop::run(
        &mut plant,
        &mut tally,
        Episode {
            task: &task,
            model: model.as_ref(),
            state_bounds: None,
            reward: None,
            deadline: None,
        },
    )
    .unwrap();
    let total: f64 = r.solve_seconds.iter().sum();
    let mut sorted = r.solve_seconds.clone();
    sorted.sort_by(f64::total_cmp);
    let p95 = sorted[(sorted.len() * 95 / 100).min(sorted.len() - 1)];
    println!(
        "{label:<44} {:>9.0} steps/s  mean {:>7.3} ms  p95 {:>7.3} ms  iters/step {:>5.2}  \
         score {:>5.2}  build {:.1} ms",
        r.steps() as f64 / total,
        total / r.steps() as f64 * 1e3,
        p95 * 1e3,
        tally.iterations as f64 / tally.steps.max(1) as f64,
        r.score,
        build_ms
    );
    if count {
        let s = counted.stats.lock().unwrap();
        let steps = r.steps() as f64;
        println!(
            "    per step: {:.0} predict calls ({:.3} ms), {:.0} jacobian calls ({:.3} ms)",
            s[0] / steps,
            s[1] / steps * 1e3,
            s[2] / steps,
            s[3] / steps * 1e3
        );
    }
}

/// Rows per second of one `predict_batch` / `predict_batch_f32` call on 1,000 states.
fn batch_rates(model: &dyn Model) {
    let (d, m, rows) = (model.state_dim(), model.system().m(), 1000);
    let states: Vec<f64> = (0..rows * d).map(|i| (i as f64 * 0.37).sin()).collect();
    let controls: Vec<f64> = (0..rows * m).map(|i| (i as f64 * 0.11).cos()).collect();
    let mut out = vec![0.0; rows * d];
    let mut time = |f32: bool| {
        let reps = 200;
        let t = Instant::now();
        for _ in 0..reps {
            if f32 {
                model.predict_batch_f32(&states, &controls, &mut out);
            } else {
                model.predict_batch(&states, &controls, &mut out);
            }
        }
        t.elapsed().as_secs_f64() / (reps * rows) as f64
    };
    let (f64_row, f32_row) = (time(false), time(true));
    println!(
        "MLP batch of {rows}: predict_batch {:.3} µs/row, predict_batch_f32 {:.3} µs/row ({:.2}×)",
        f64_row * 1e6,
        f32_row * 1e6,
        f64_row / f32_row
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    // MPPI and CEM roll their paths out on rayon's pool; `--threads 1` is one core.
    if let Some(threads) = arg(&args, "--threads") {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads.parse().unwrap())
            .build_global()
            .unwrap();
    }
    let epochs: usize = arg(&args, "--epochs").map_or(50, |v| v.parse().unwrap());
    let trajs: usize = arg(&args, "--trajs").map_or(100, |v| v.parse().unwrap());
    let bench: Arc<dyn Benchmark> = Arc::new(
        mpcfolio_benchmarks::analytic::all()
            .into_iter()
            .find(|b| b.name() == "cartpole-swingup")
            .unwrap(),
    );
    let truth: Arc<dyn Model> = Arc::new(TrueDynamics::new(bench.clone()).unwrap());
    let mut models = vec![("true dynamics", truth)];
    if !args.iter().any(|a| a == "--no-mlp") {
        use mpcfolio_benchmarks::generate::{generate, GenerateSpec};
        let data = generate(
            bench.as_ref(),
            &GenerateSpec {
                trajectories: trajs,
                steps: 200,
                seed: 0,
                input: Default::default(),
                on_unstable: Default::default(),
            },
            &|| {},
        )
        .unwrap()
        .dataset;
        let class = mpcfolio_sysid::mlp::MlpClass::mlp().with_epochs(epochs);
        let started = Instant::now();
        let mlp = class
            .fit_checked(&data, &class.space().default_configuration(), 0)
            .unwrap();
        println!(
            "MLP (2 × 128 relu) fitted on {trajs} × 200 steps, {epochs} epochs, in {:.1} s",
            started.elapsed().as_secs_f64()
        );
        let mlp: Arc<dyn Model> = Arc::from(mlp);
        batch_rates(mlp.as_ref());
        models.push(("MLP", mlp));
    }
    for (name, model) in &models {
        let h = |v: i64| Value::Int(v);
        row(
            &format!("iLQR H 20 max_iter 20 / {name}"),
            &bench,
            model.clone(),
            &Ilqr,
            &[],
        );
        row(
            &format!("iLQR H 25 max_iter 20 (paper) / {name}"),
            &bench,
            model.clone(),
            &Ilqr,
            &[("horizon", h(25))],
        );
        row(
            &format!("MPPI 1000 paths H 20 / {name}"),
            &bench,
            model.clone(),
            &Mppi,
            &[("num_path", h(1000)), ("sigma", Value::Float(0.3))],
        );
        row(
            &format!("MPPI 200 paths H 20 (defaults) / {name}"),
            &bench,
            model.clone(),
            &Mppi,
            &[],
        );
        row(
            &format!("CEM defaults / {name}"),
            &bench,
            model.clone(),
            &Cem,
            &[],
        );
    }
}
