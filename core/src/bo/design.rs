//! Initial designs in the unit cube [0, 1)^d, before any configuration space is involved.
//!
//! SMAC's `SobolDesign` draws a scrambled Sobol sequence (scipy's `qmc.Sobol(scramble=True)`); we
//! use the `sobol_burley` crate's Owen-scrambled Sobol sequence (Burley 2020, hash-based Owen
//! scrambling), which keeps the net property: the first 2^m points put exactly one point in each
//! of the 2^m equal slices of every axis.

use crate::rng::Rng;
use crate::{Error, Result};
use rand::Rng as _;

/// `sobol_burley` indexes at most 2^16 points per sequence.
pub const MAX_SOBOL_POINTS: usize = 1 << 16;

/// Dimensions `sobol_burley` provides per seed; beyond, dimension blocks use derived seeds
/// ("padding", as the crate documents), independent of each other.
const SOBOL_DIMS: usize = sobol_burley::NUM_DIMENSIONS as usize;

/// The first `n` points of a seeded, scrambled Sobol sequence in [0, 1)^`dim`.
pub fn sobol_points(n: usize, dim: usize, seed: u64) -> Result<Vec<Vec<f64>>> {
    if n > MAX_SOBOL_POINTS {
        return Err(Error::invalid(
            "sobol design",
            "n",
            format!("{n} points requested, at most {MAX_SOBOL_POINTS}"),
        ));
    }
    // Fold the 64-bit seed into the crate's 32-bit one.
    let base = (seed ^ (seed >> 32)) as u32;
    Ok((0..n as u32)
        .map(|i| {
            (0..dim)
                .map(|j| {
                    let block = (j / SOBOL_DIMS) as u32;
                    let s = base.wrapping_add(block.wrapping_mul(0x9E37_79B9));
                    f64::from(sobol_burley::sample(i, (j % SOBOL_DIMS) as u32, s))
                })
                .collect()
        })
        .collect())
}

/// `n` independent uniform points in [0, 1)^`dim`.
pub fn random_points(n: usize, dim: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| (0..dim).map(|_| rng.random::<f64>()).collect())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;

    #[test]
    fn sobol_in_range_deterministic_distinct() {
        let a = sobol_points(200, 28, 5).unwrap();
        assert_eq!(a.len(), 200);
        assert!(a
            .iter()
            .all(|p| p.len() == 28 && p.iter().all(|&v| (0.0..1.0).contains(&v))));
        assert_eq!(a, sobol_points(200, 28, 5).unwrap());
        assert_ne!(a, sobol_points(200, 28, 6).unwrap());
        for i in 0..a.len() {
            for j in 0..i {
                assert_ne!(a[i], a[j], "points {i} and {j} coincide");
            }
        }
        // A prefix of a longer design is the shorter design.
        assert_eq!(sobol_points(10, 28, 5).unwrap(), a[..10].to_vec());
    }

    #[test]
    fn sobol_is_stratified() {
        // 2^5 points: one per slice of width 1/32 on every axis (a (0, 5, 1)-net per axis).
        let pts = sobol_points(32, 300, 9).unwrap();
        for j in [0, 1, 7, 255, 256, 299] {
            let mut slots: Vec<usize> = pts.iter().map(|p| (p[j] * 32.0) as usize).collect();
            slots.sort_unstable();
            assert_eq!(slots, (0..32).collect::<Vec<_>>(), "axis {j}");
        }
    }

    #[test]
    fn sobol_limits() {
        assert!(sobol_points(MAX_SOBOL_POINTS + 1, 2, 0).is_err());
        assert_eq!(sobol_points(3, 0, 0).unwrap(), vec![Vec::<f64>::new(); 3]);
        assert!(sobol_points(0, 4, 0).unwrap().is_empty());
    }

    #[test]
    fn random_points_in_range_and_seeded() {
        let a = random_points(50, 3, &mut seeded(1));
        assert!(a.iter().flatten().all(|&v| (0.0..1.0).contains(&v)));
        assert_eq!(a, random_points(50, 3, &mut seeded(1)));
        assert_ne!(a, random_points(50, 3, &mut seeded(2)));
    }
}
