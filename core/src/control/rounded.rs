//! The Rounded wrapper (reference §3): another controller's controls rounded to integers, for
//! actuators that take whole numbers (steps, discrete gears).

use crate::plugin::{ControlStep, Controller};

pub struct Rounded {
    inner: Box<dyn Controller>,
    /// The integers inside each control's bounds: [⌈lo⌉, ⌊hi⌋].
    range: Vec<(f64, f64)>,
}

impl Rounded {
    /// Wraps `inner`; a control whose bounds hold no integer stays at its nearest bound.
    pub fn new(inner: Box<dyn Controller>, control_bounds: &[(f64, f64)]) -> Self {
        let range = control_bounds
            .iter()
            .map(|&(lo, hi)| {
                let (a, b) = (lo.ceil(), hi.floor());
                if a <= b {
                    (a, b)
                } else {
                    (lo, hi)
                }
            })
            .collect();
        Rounded { inner, range }
    }
}

impl Controller for Rounded {
    fn reset(&mut self) {
        self.inner.reset();
    }

    fn control(&mut self, z: &[f64], u: &mut [f64]) -> ControlStep {
        let step = self.inner.control(z, u);
        for (v, &(lo, hi)) in u.iter_mut().zip(&self.range) {
            // Round half away from zero, then into the integers the bounds allow.
            *v = v.round().clamp(lo, hi);
        }
        step
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plugin::SolveStatus;

    struct Fixed(Vec<f64>);
    impl Controller for Fixed {
        fn reset(&mut self) {}
        fn control(&mut self, _z: &[f64], u: &mut [f64]) -> ControlStep {
            u.copy_from_slice(&self.0);
            ControlStep {
                status: SolveStatus::Solved,
                iterations: 1,
            }
        }
    }

    #[test]
    fn rounds_into_the_integers_of_the_bounds() {
        let inner = Box::new(Fixed(vec![1.4, -2.5, 3.9, 0.2]));
        let mut r = Rounded::new(inner, &[(-5.0, 5.0), (-5.0, 5.0), (-1.0, 3.5), (0.3, 0.7)]);
        let mut u = [0.0; 4];
        assert_eq!(r.control(&[], &mut u).status, SolveStatus::Solved);
        // 3.9 rounds to 4 but 3 is the largest integer ≤ 3.5; (0.3, 0.7) holds no integer.
        assert_eq!(u, [1.0, -3.0, 3.0, 0.3]);
    }
}
