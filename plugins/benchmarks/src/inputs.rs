//! Excitation signals for data generation, each drawn from a seeded generator within the
//! control bounds.

use mpcfolio_core::rng::Rng;
use rand::Rng as _;
use rand_distr::{Distribution, Normal};

#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Default,
    strum::EnumString,
    strum::Display,
    strum::IntoStaticStr,
    strum::VariantNames,
)]
#[strum(serialize_all = "kebab-case")]
pub enum InputKind {
    /// i.i.d. uniform within the bounds at every step (the reference's default).
    #[default]
    Uniform,
    /// Pseudo-random binary sequence: each control sits at its lower or upper bound and
    /// switches with probability 1/`PRBS_MEAN_DWELL` per step.
    Prbs,
    /// u₀ uniform, then u_{t+1} = clip(u_t + ε), ε ~ N(0, (0.1·(hi − lo))²).
    RandomWalk,
    /// A sum of `MULTISINE_TONES` sines with random frequencies (up to a quarter of the sample
    /// rate) and phases, scaled so its peak spans the bounds.
    Multisine,
}

pub const PRBS_MEAN_DWELL: f64 = 5.0;
pub const RANDOM_WALK_STEP: f64 = 0.1;
pub const MULTISINE_TONES: usize = 5;

impl InputKind {
    pub const ALL: [InputKind; 4] = [
        InputKind::Uniform,
        InputKind::Prbs,
        InputKind::RandomWalk,
        InputKind::Multisine,
    ];

    pub fn name(self) -> &'static str {
        self.into()
    }
}

/// Fills `controls` (steps × m, row-major) for one trajectory. The last row stays zero: it is
/// never applied.
pub fn fill(
    kind: InputKind,
    bounds: &[(f64, f64)],
    steps: usize,
    rng: &mut Rng,
    controls: &mut [f64],
) {
    let m = bounds.len();
    debug_assert_eq!(controls.len(), steps * m);
    let applied = steps.saturating_sub(1);
    match kind {
        InputKind::Uniform => {
            for t in 0..applied {
                for (j, (lo, hi)) in bounds.iter().enumerate() {
                    controls[t * m + j] = rng.random_range(*lo..=*hi);
                }
            }
        }
        InputKind::Prbs => {
            for (j, (lo, hi)) in bounds.iter().enumerate() {
                let mut high = rng.random_bool(0.5);
                for t in 0..applied {
                    if t > 0 && rng.random_bool(1.0 / PRBS_MEAN_DWELL) {
                        high = !high;
                    }
                    controls[t * m + j] = if high { *hi } else { *lo };
                }
            }
        }
        InputKind::RandomWalk => {
            for (j, (lo, hi)) in bounds.iter().enumerate() {
                let step = Normal::new(0.0, RANDOM_WALK_STEP * (hi - lo)).expect("finite bounds");
                let mut u = rng.random_range(*lo..=*hi);
                for t in 0..applied {
                    controls[t * m + j] = u;
                    u = (u + step.sample(rng)).clamp(*lo, *hi);
                }
            }
        }
        InputKind::Multisine => {
            for (j, (lo, hi)) in bounds.iter().enumerate() {
                // Frequencies in cycles per step, from one cycle per trajectory to 1/4.
                let tones: Vec<(f64, f64)> = (0..MULTISINE_TONES)
                    .map(|_| {
                        let f = rng.random_range((1.0 / applied.max(1) as f64).min(0.25)..=0.25);
                        (f, rng.random_range(0.0..std::f64::consts::TAU))
                    })
                    .collect();
                let signal = |t: usize| -> f64 {
                    tones
                        .iter()
                        .map(|(f, p)| (std::f64::consts::TAU * f * t as f64 + p).sin())
                        .sum()
                };
                let peak = (0..applied).map(|t| signal(t).abs()).fold(0.0, f64::max);
                let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo));
                for t in 0..applied {
                    let s = if peak > 0.0 { signal(t) / peak } else { 0.0 };
                    controls[t * m + j] = (mid + half * s).clamp(*lo, *hi);
                }
            }
        }
    }
    for v in &mut controls[applied * m..] {
        *v = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpcfolio_core::rng::seeded;

    #[test]
    fn every_kind_stays_in_bounds_and_is_seeded() {
        let bounds = [(-2.0, 3.0), (0.0, 1.0)];
        for kind in InputKind::ALL {
            let mut a = vec![0.0; 200 * 2];
            let mut b = vec![0.0; 200 * 2];
            fill(kind, &bounds, 200, &mut seeded(1), &mut a);
            fill(kind, &bounds, 200, &mut seeded(1), &mut b);
            assert_eq!(a, b, "{kind:?} is deterministic");
            for t in 0..199 {
                for (j, (lo, hi)) in bounds.iter().enumerate() {
                    let v = a[t * 2 + j];
                    assert!(*lo <= v && v <= *hi, "{kind:?} t={t} {v}");
                }
            }
            assert_eq!(&a[398..], &[0.0, 0.0], "the unused last row is zero");
            let distinct: std::collections::BTreeSet<u64> = a.iter().map(|v| v.to_bits()).collect();
            assert!(distinct.len() > 2, "{kind:?} varies");
            assert_eq!(kind.name().parse::<InputKind>().unwrap(), kind);
        }
        assert!("sine".parse::<InputKind>().is_err());
    }

    #[test]
    fn prbs_uses_only_the_bounds_and_multisine_spans_them() {
        let bounds = [(-1.0, 1.0)];
        let mut p = vec![0.0; 500];
        fill(InputKind::Prbs, &bounds, 500, &mut seeded(2), &mut p);
        assert!(p[..499].iter().all(|v| *v == -1.0 || *v == 1.0));
        let switches = p[..499].windows(2).filter(|w| w[0] != w[1]).count();
        // Mean dwell 5 steps: about 100 switches in 500 steps.
        assert!((60..140).contains(&switches), "{switches}");
        let mut s = vec![0.0; 500];
        fill(InputKind::Multisine, &bounds, 500, &mut seeded(2), &mut s);
        let peak = s[..499].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!((peak - 1.0).abs() < 1e-12);
    }
}
