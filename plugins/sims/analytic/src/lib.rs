//! Analytic ODE simulators (no simulator library): the dynamics of `spec/benchmarks.md` §1,
//! integrated with explicit Euler or classical RK4 under a zero-order hold on u.

use mpcfolio_core::data::System;
use mpcfolio_core::plugin::{SimSession, Simulator, StepStatus};
use mpcfolio_core::Result;

/// Continuous-time dynamics ẋ = f(x, u).
pub trait Ode: Send + Sync {
    fn deriv(&self, x: &[f64], u: &[f64], dx: &mut [f64]);
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Integrator {
    /// x ← x + dt·f(x, u): the reference's own discretisation for cart-pole and the integrator.
    Euler,
    /// `substeps` classical RK4 steps of dt/substeps each.
    Rk4 { substeps: usize },
}

pub struct OdeSimulator<O: Ode> {
    name: String,
    system: System,
    bounds: Vec<(f64, f64)>,
    ode: O,
    integrator: Integrator,
}

impl<O: Ode> OdeSimulator<O> {
    pub fn new(
        name: &str,
        system: System,
        bounds: Vec<(f64, f64)>,
        ode: O,
        integrator: Integrator,
    ) -> Self {
        assert_eq!(bounds.len(), system.m(), "one bound per control");
        OdeSimulator {
            name: name.into(),
            system,
            bounds,
            ode,
            integrator,
        }
    }

    pub fn ode(&self) -> &O {
        &self.ode
    }
}

impl<O: Ode> Simulator for OdeSimulator<O> {
    fn name(&self) -> &str {
        &self.name
    }
    fn system(&self) -> &System {
        &self.system
    }
    fn control_bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }
    fn session(&self) -> Result<Box<dyn SimSession + '_>> {
        let n = self.system.n();
        Ok(Box::new(OdeSession {
            sim: self,
            k: [vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]],
            tmp: vec![0.0; n],
            cur: vec![0.0; n],
        }))
    }
}

/// out = x + a·k.
fn offset(out: &mut [f64], x: &[f64], a: f64, k: &[f64]) {
    for ((o, x), k) in out.iter_mut().zip(x).zip(k) {
        *o = x + a * k;
    }
}

/// Preallocated RK4 stages, so stepping never allocates.
struct OdeSession<'a, O: Ode> {
    sim: &'a OdeSimulator<O>,
    k: [Vec<f64>; 4],
    tmp: Vec<f64>,
    cur: Vec<f64>,
}

impl<O: Ode> SimSession for OdeSession<'_, O> {
    fn step(&mut self, x: &[f64], u: &[f64], x_next: &mut [f64]) -> StepStatus {
        let dt = self.sim.system.dt;
        let ode = &self.sim.ode;
        match self.sim.integrator {
            Integrator::Euler => {
                ode.deriv(x, u, &mut self.k[0]);
                offset(x_next, x, dt, &self.k[0]);
            }
            Integrator::Rk4 { substeps } => {
                let h = dt / substeps as f64;
                self.cur.copy_from_slice(x);
                for _ in 0..substeps {
                    let [k1, k2, k3, k4] = &mut self.k;
                    ode.deriv(&self.cur, u, k1);
                    offset(&mut self.tmp, &self.cur, 0.5 * h, k1);
                    ode.deriv(&self.tmp, u, k2);
                    offset(&mut self.tmp, &self.cur, 0.5 * h, k2);
                    ode.deriv(&self.tmp, u, k3);
                    offset(&mut self.tmp, &self.cur, h, k3);
                    ode.deriv(&self.tmp, u, k4);
                    for (i, c) in self.cur.iter_mut().enumerate() {
                        *c += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                    }
                }
                x_next.copy_from_slice(&self.cur);
            }
        }
        if x_next.iter().all(|v| v.is_finite()) {
            StepStatus::Ok
        } else {
            StepStatus::Unstable("non-finite state".into())
        }
    }
}

/// Cart-pole with the control as cart acceleration; state (θ, ω, x, ẋ), θ = 0 upright.
/// θ̇ = ω, ω̇ = g·sinθ/L − b·ω/(m·L²) + u·cosθ/L, ẍ = u.
#[derive(Clone, Debug)]
pub struct CartPole {
    pub g: f64,
    pub m: f64,
    pub l: f64,
    pub b: f64,
}

impl Default for CartPole {
    fn default() -> Self {
        CartPole {
            g: 9.8,
            m: 1.0,
            l: 1.0,
            b: 1.0,
        }
    }
}

impl Ode for CartPole {
    fn deriv(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        let (theta, omega, xdot) = (x[0], x[1], x[3]);
        dx[0] = omega;
        dx[1] = self.g * theta.sin() / self.l - self.b * omega / (self.m * self.l * self.l)
            + u[0] * theta.cos() / self.l;
        dx[2] = xdot;
        dx[3] = u[0];
    }
}

/// Pendulum with torque u; state (θ, ω), θ = 0 upright. With φ = θ + π (hanging-down angle),
/// φ̈ = (u − b·φ̇)/(m·L²) − g·sinφ/L, i.e. θ̈ = (u − b·ω)/(m·L²) + g·sinθ/L.
#[derive(Clone, Debug)]
pub struct Pendulum {
    pub g: f64,
    pub m: f64,
    pub l: f64,
    pub b: f64,
}

impl Default for Pendulum {
    fn default() -> Self {
        Pendulum {
            g: 9.8,
            m: 1.0,
            l: 1.0,
            b: 0.1,
        }
    }
}

impl Ode for Pendulum {
    fn deriv(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        dx[0] = x[1];
        dx[1] = (u[0] - self.b * x[1]) / (self.m * self.l * self.l) + self.g * x[0].sin() / self.l;
    }
}

/// ẋ = v, v̇ = u.
#[derive(Clone, Debug, Default)]
pub struct DoubleIntegrator;

impl Ode for DoubleIntegrator {
    fn deriv(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        dx[0] = x[1];
        dx[1] = u[0];
    }
}

pub fn cartpole() -> OdeSimulator<CartPole> {
    OdeSimulator::new(
        "cartpole",
        System::new(&["theta", "omega", "x", "dx"], &["u"], 0.05).expect("valid system"),
        vec![(-20.0, 20.0)],
        CartPole::default(),
        Integrator::Euler,
    )
}

/// RK4 with 10 substeps of 5 ms: error per step far below the data's precision needs.
pub fn pendulum() -> OdeSimulator<Pendulum> {
    OdeSimulator::new(
        "pendulum",
        System::new(&["theta", "omega"], &["u"], 0.05).expect("valid system"),
        vec![(-10.0, 10.0)],
        Pendulum::default(),
        Integrator::Rk4 { substeps: 10 },
    )
}

pub fn double_integrator() -> OdeSimulator<DoubleIntegrator> {
    OdeSimulator::new(
        "double-integrator",
        System::new(&["x", "v"], &["u"], 0.05).expect("valid system"),
        vec![(-10.0, 10.0)],
        DoubleIntegrator,
        Integrator::Euler,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(sim: &dyn Simulator, x: &[f64], u: &[f64]) -> Vec<f64> {
        let mut s = sim.session().unwrap();
        let mut out = vec![0.0; x.len()];
        assert_eq!(s.step(x, u, &mut out), StepStatus::Ok);
        out
    }

    #[test]
    fn cartpole_euler_step_by_hand() {
        // θ=0.5, ω=1, x=2, ẋ=−1, u=3, dt=0.05:
        // ω̇ = 9.8·sin0.5 − 1 + 3·cos0.5 = 4.69835 − 1 + 2.63275 = 6.33110.
        let x1 = step(&cartpole(), &[0.5, 1.0, 2.0, -1.0], &[3.0]);
        let omega_dot = 9.8 * 0.5f64.sin() - 1.0 + 3.0 * 0.5f64.cos();
        assert!((omega_dot - 6.331_10).abs() < 1e-4);
        let expect = [0.5 + 0.05, 1.0 + 0.05 * omega_dot, 2.0 - 0.05, -1.0 + 0.15];
        for (a, b) in x1.iter().zip(expect) {
            assert!((a - b).abs() < 1e-12, "{x1:?}");
        }
    }

    #[test]
    fn double_integrator_step_by_hand() {
        let x1 = step(&double_integrator(), &[10.0, 2.0], &[-4.0]);
        assert_eq!(x1, vec![10.0 + 0.05 * 2.0, 2.0 - 0.05 * 4.0]);
    }

    #[test]
    fn pendulum_matches_small_step_reference_and_conserves_energy() {
        let sim = pendulum();
        // Against a fine Euler integration of the same ODE (10^5 substeps).
        let (x0, u) = ([0.3, -1.0], [2.0]);
        let x1 = step(&sim, &x0, &u);
        let mut x = x0;
        let h = 0.05 / 100_000.0;
        let p = Pendulum::default();
        for _ in 0..100_000 {
            let mut dx = [0.0; 2];
            p.deriv(&x, &u, &mut dx);
            x = [x[0] + h * dx[0], x[1] + h * dx[1]];
        }
        assert!(
            (x1[0] - x[0]).abs() < 1e-5 && (x1[1] - x[1]).abs() < 1e-4,
            "{x1:?} vs {x:?}"
        );
        // Hanging at rest is an equilibrium (θ = π in upright coordinates).
        let down = step(&sim, &[std::f64::consts::PI, 0.0], &[0.0]);
        assert!((down[0] - std::f64::consts::PI).abs() < 1e-9 && down[1].abs() < 1e-9);
        // Without damping and torque, energy ½ω² − g·(1 − cosθ)… is conserved by RK4 closely.
        let undamped = OdeSimulator::new(
            "p",
            sim.system().clone(),
            vec![(-10.0, 10.0)],
            Pendulum {
                b: 0.0,
                ..Pendulum::default()
            },
            Integrator::Rk4 { substeps: 10 },
        );
        let energy = |x: &[f64]| 0.5 * x[1] * x[1] + 9.8 * x[0].cos();
        let mut x = vec![2.0, 0.5];
        let e0 = energy(&x);
        for _ in 0..200 {
            x = step(&undamped, &x, &[0.0]);
        }
        assert!((energy(&x) - e0).abs() < 1e-5, "{} vs {e0}", energy(&x));
    }

    #[test]
    fn non_finite_state_is_reported_as_unstable() {
        let sim = double_integrator();
        let mut s = sim.session().unwrap();
        let mut out = [0.0; 2];
        assert!(matches!(
            s.step(&[f64::MAX, f64::MAX], &[0.0], &mut out),
            StepStatus::Unstable(_)
        ));
    }
}
