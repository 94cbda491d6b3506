//! A small box-projected L-BFGS minimiser (Nocedal & Wright 2006, Alg. 7.4 two-loop recursion
//! with the initial scaling of eq. 7.20) and a backtracking Armijo line search. Objectives
//! may fail (e.g. a Cholesky factorisation breaks down): a failed trial point is treated as
//! +∞ and the step is shortened.

/// What the objective offers: a value (which may fail) and, at an accepted point, its gradient.
pub trait Objective {
    type Point;
    /// f(x), with whatever the gradient will need; `None` when x is infeasible.
    fn value(&mut self, x: &[f64]) -> Option<(f64, Self::Point)>;
    /// ∇f at a point `value` accepted.
    fn gradient(&mut self, x: &[f64], at: &Self::Point) -> Vec<f64>;
}

pub struct Outcome {
    pub x: Vec<f64>,
    pub f: f64,
    /// f at the start and after every accepted step (non-increasing).
    pub trace: Vec<f64>,
    /// Objective evaluations used.
    pub evaluations: usize,
}

const MEMORY: usize = 10;
const ARMIJO: f64 = 1e-4;

/// Accepted steps over which progress is judged.
const WINDOW: usize = 5;

/// Minimises from `x0` within the box [lower, upper] with at most `budget` evaluations of
/// `value` (the first included). Stops early when the projected gradient vanishes or the last
/// `WINDOW` accepted steps together lowered f by less than `tolerance`·(1 + |f|). `None` if
/// f(x0) itself fails.
pub fn minimise<O: Objective>(
    objective: &mut O,
    x0: &[f64],
    lower: &[f64],
    upper: &[f64],
    budget: usize,
    tolerance: f64,
) -> Option<Outcome> {
    let project = |x: &mut [f64]| {
        for i in 0..x.len() {
            x[i] = x[i].clamp(lower[i], upper[i]);
        }
    };
    let mut x = x0.to_vec();
    project(&mut x);
    let (mut f, point) = objective.value(&x)?;
    let mut g = objective.gradient(&x, &point);
    let mut evaluations = 1;
    let mut trace = vec![f];
    let mut history: Vec<(Vec<f64>, Vec<f64>, f64)> = Vec::new();
    while evaluations < budget {
        let mut d = direction(&g, &history);
        if dot(&d, &g) >= 0.0 {
            history.clear();
            d = g.iter().map(|v| -v).collect();
        }
        if history.is_empty() {
            // First step (or after a reset): a unit step in the largest coordinate.
            let big = d.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if big > 1.0 {
                d.iter_mut().for_each(|v| *v /= big);
            }
        }
        let mut t = 1.0;
        let mut accepted = None;
        while evaluations < budget {
            let mut trial: Vec<f64> = x.iter().zip(&d).map(|(a, b)| a + t * b).collect();
            project(&mut trial);
            let step: Vec<f64> = trial.iter().zip(&x).map(|(a, b)| a - b).collect();
            let decrease = dot(&g, &step);
            if decrease >= 0.0 {
                // The projection left no descent along d.
                break;
            }
            evaluations += 1;
            if let Some((ft, pt)) = objective.value(&trial) {
                if ft <= f + ARMIJO * decrease {
                    accepted = Some((trial, ft, pt, step));
                    break;
                }
            }
            t *= 0.5;
            if t < 1e-10 {
                break;
            }
        }
        let Some((xn, fnew, pt, s)) = accepted else {
            if history.is_empty() {
                break;
            }
            // Retry once from steepest descent before giving up.
            history.clear();
            continue;
        };
        let gn = objective.gradient(&xn, &pt);
        let y: Vec<f64> = gn.iter().zip(&g).map(|(a, b)| a - b).collect();
        let sy = dot(&s, &y);
        if sy > 1e-12 * norm(&s) * norm(&y) {
            if history.len() == MEMORY {
                history.remove(0);
            }
            history.push((s, y, 1.0 / sy));
        }
        let change = f - fnew;
        x = xn;
        f = fnew;
        g = gn;
        trace.push(f);
        let projected_gradient = (0..x.len())
            .map(|i| {
                let stuck_low = x[i] <= lower[i] && g[i] > 0.0;
                let stuck_high = x[i] >= upper[i] && g[i] < 0.0;
                if stuck_low || stuck_high {
                    0.0
                } else {
                    g[i].abs()
                }
            })
            .fold(0.0, f64::max);
        let stalled = trace.len() > WINDOW
            && trace[trace.len() - 1 - WINDOW] - f <= tolerance * (1.0 + f.abs());
        if projected_gradient < 1e-6 || change <= 1e-12 * (1.0 + f.abs()) || stalled {
            break;
        }
    }
    Some(Outcome {
        x,
        f,
        trace,
        evaluations,
    })
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// −H∇f by the two-loop recursion.
fn direction(g: &[f64], history: &[(Vec<f64>, Vec<f64>, f64)]) -> Vec<f64> {
    let mut q: Vec<f64> = g.to_vec();
    let mut alphas = vec![0.0; history.len()];
    for (i, (s, y, rho)) in history.iter().enumerate().rev() {
        let a = rho * dot(s, &q);
        alphas[i] = a;
        q.iter_mut().zip(y).for_each(|(qv, yv)| *qv -= a * yv);
    }
    if let Some((s, y, _)) = history.last() {
        let gamma = dot(s, y) / dot(y, y);
        q.iter_mut().for_each(|v| *v *= gamma);
    }
    for (i, (s, y, rho)) in history.iter().enumerate() {
        let b = rho * dot(y, &q);
        q.iter_mut()
            .zip(s)
            .for_each(|(qv, sv)| *qv += (alphas[i] - b) * sv);
    }
    q.iter_mut().for_each(|v| *v = -*v);
    q
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Rosenbrock;
    impl Objective for Rosenbrock {
        type Point = ();
        fn value(&mut self, x: &[f64]) -> Option<(f64, ())> {
            Some((
                (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2),
                (),
            ))
        }
        fn gradient(&mut self, x: &[f64], _: &()) -> Vec<f64> {
            vec![
                -2.0 * (1.0 - x[0]) - 400.0 * x[0] * (x[1] - x[0] * x[0]),
                200.0 * (x[1] - x[0] * x[0]),
            ]
        }
    }

    #[test]
    fn gp_lbfgs_minimises_rosenbrock_within_a_box() {
        let out = minimise(
            &mut Rosenbrock,
            &[-1.2, 1.0],
            &[-5.0; 2],
            &[5.0; 2],
            500,
            0.0,
        )
        .unwrap();
        assert!((out.x[0] - 1.0).abs() < 1e-3 && (out.x[1] - 1.0).abs() < 1e-3);
        assert!(out.trace.windows(2).all(|w| w[1] <= w[0]));
        let boxed = minimise(
            &mut Rosenbrock,
            &[-1.2, 0.5],
            &[-5.0; 2],
            &[0.5, 5.0],
            500,
            0.0,
        )
        .unwrap();
        assert!((boxed.x[0] - 0.5).abs() < 1e-6, "{:?}", boxed.x);
    }
}
