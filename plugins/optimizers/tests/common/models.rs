//! Small hand-written models for tests: linear, a pendulum, and a wrapper that breaks on cue.
#![allow(dead_code)]
// Row-major matrix arithmetic reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use mpcfolio_core::data::{System, Trajectory};
use mpcfolio_core::plugin::{LinearForm, Model};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// z⁺ = A z + B u + c (row-major), allocation-free.
pub struct Linear {
    pub system: System,
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub c: Vec<f64>,
}

impl Linear {
    pub fn new(a: Vec<f64>, b: Vec<f64>, c: Vec<f64>, dt: f64) -> Self {
        let n = c.len();
        let m = b.len() / n;
        let states: Vec<String> = (0..n).map(|i| format!("x{i}")).collect();
        let controls: Vec<String> = (0..m).map(|i| format!("u{i}")).collect();
        let s: Vec<&str> = states.iter().map(String::as_str).collect();
        let u: Vec<&str> = controls.iter().map(String::as_str).collect();
        Linear {
            system: System::new(&s, &u, dt).unwrap(),
            a,
            b,
            c,
        }
    }

    /// p⁺ = p + dt·v + dt²/2·u, v⁺ = v + dt·u, plus c.
    pub fn double_integrator(dt: f64, c: [f64; 2]) -> Self {
        Self::new(
            vec![1.0, dt, 0.0, 1.0],
            vec![0.5 * dt * dt, dt],
            c.to_vec(),
            dt,
        )
    }
}

impl Model for Linear {
    fn system(&self) -> &System {
        &self.system
    }
    fn state_dim(&self) -> usize {
        self.c.len()
    }
    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        out.copy_from_slice(traj.state(t));
    }
    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], _work: &mut [f64]) {
        let d = self.c.len();
        let m = self.b.len() / d;
        for ((z, u), y) in states
            .chunks(d)
            .zip(controls.chunks(m))
            .zip(out.chunks_mut(d))
        {
            for i in 0..d {
                let mut s = self.c[i];
                for j in 0..d {
                    s += self.a[i * d + j] * z[j];
                }
                for j in 0..m {
                    s += self.b[i * m + j] * u[j];
                }
                y[i] = s;
            }
        }
    }
    fn parameters(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
    fn linear_form(&self) -> Option<LinearForm> {
        Some(LinearForm {
            a: self.a.clone(),
            b: self.b.clone(),
            c: self.c.clone(),
        })
    }
    fn jacobians_with(
        &self,
        z: &[f64],
        u: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
        _work: &mut [f64],
    ) {
        self.predict_batch(z, u, next);
        a.copy_from_slice(&self.a);
        b.copy_from_slice(&self.b);
    }
}

/// θ⁺ = θ + dt·ω, ω⁺ = ω + dt·(g·sin θ − 0.1·ω + u), θ = 0 upright; allocation-free with
/// analytic Jacobians.
pub struct Pendulum {
    pub system: System,
}

impl Pendulum {
    pub fn new() -> Self {
        Pendulum {
            system: System::new(&["theta", "omega"], &["u"], 0.05).unwrap(),
        }
    }
}

impl Model for Pendulum {
    fn system(&self) -> &System {
        &self.system
    }
    fn state_dim(&self) -> usize {
        2
    }
    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        out.copy_from_slice(traj.state(t));
    }
    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], _work: &mut [f64]) {
        let dt = 0.05;
        for ((z, u), y) in states.chunks(2).zip(controls).zip(out.chunks_mut(2)) {
            y[0] = z[0] + dt * z[1];
            y[1] = z[1] + dt * (9.8 * z[0].sin() - 0.1 * z[1] + u);
        }
    }
    fn parameters(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
    fn jacobians_with(
        &self,
        z: &[f64],
        u: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
        _work: &mut [f64],
    ) {
        let dt = 0.05;
        self.predict_batch(z, u, next);
        a.copy_from_slice(&[1.0, dt, dt * 9.8 * z[0].cos(), 1.0 - 0.1 * dt]);
        b.copy_from_slice(&[0.0, dt]);
    }
}

/// A model that predicts NaN once `broken` is set.
pub struct Breakable<M> {
    pub inner: M,
    pub broken: Arc<AtomicBool>,
}

impl<M: Model> Breakable<M> {
    pub fn new(inner: M) -> (Self, Arc<AtomicBool>) {
        let flag = Arc::new(AtomicBool::new(false));
        (
            Breakable {
                inner,
                broken: flag.clone(),
            },
            flag,
        )
    }
    fn is_broken(&self) -> bool {
        self.broken.load(Ordering::SeqCst)
    }
}

impl<M: Model> Model for Breakable<M> {
    fn system(&self) -> &System {
        self.inner.system()
    }
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }
    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        self.inner.state_at(traj, t, out)
    }
    fn workspace_len(&self, rows: usize) -> usize {
        self.inner.workspace_len(rows)
    }
    fn jacobians_workspace_len(&self) -> usize {
        self.inner.jacobians_workspace_len()
    }
    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], work: &mut [f64]) {
        self.inner.predict_with(states, controls, out, work);
        if self.is_broken() {
            out.fill(f64::NAN);
        }
    }
    fn parameters(&self) -> serde_json::Value {
        serde_json::Value::Null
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
        self.inner.jacobians_with(z, u, next, a, b, work);
        if self.is_broken() {
            next.fill(f64::NAN);
            a.fill(f64::NAN);
        }
    }
}
