//! Greedy portfolio construction (Auto-sklearn 2.0, Feurer et al. 2022, Alg. 1; reference §5.4).
//!
//! The objective of a portfolio P over normalised losses L ∈ [0, 1]^{D×C} is
//!
//!   obj(P) = (1/D) Σ_d min(1, min_{c ∈ P} L[d, c]),   obj(∅) = 1,
//!
//! the mean over datasets of the best loss the portfolio reaches, starting from loss 1.0. Greedy
//! adds, one at a time, the unused candidate minimising obj(P ∪ {c}).
//!
//! What greedy guarantees: the gain F(P) = 1 − obj(P) is monotone submodular (a facility-location
//! function), so by Nemhauser, Wolsey & Fisher (1978) the greedy portfolio of size k satisfies
//! F(greedy_k) ≥ (1 − (1 − 1/k)^k)·F(OPT_k) ≥ (1 − 1/e)·F(OPT_k). The bound is on the gain, not
//! the loss: in loss terms obj(greedy_k) ≤ 1 − (1 − (1 − 1/k)^k)(1 − obj(OPT_k)), which for k = 2
//! is 1/4 + (3/4)·obj(OPT_2). Greedy is exactly optimal for k = 1 only; for k = 2 it can miss the
//! optimum (see `greedy_is_not_optimal_at_size_two` in the tests).

use super::matrix::NormalisedMatrix;
use crate::rng::seeded;
use crate::{Error, Result};
use rand::seq::SliceRandom;

/// How equal objectives are broken.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TieBreak {
    /// Candidates are scanned in one seeded random permutation and the first minimum wins
    /// (Auto-sklearn).
    #[default]
    SeededPermutation,
    /// The lowest candidate index wins.
    FirstIndex,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct GreedyOptions {
    /// Requested portfolio size; above the number of candidates, all of them.
    pub size: usize,
    pub seed: u64,
    pub tie_break: TieBreak,
    /// Stop as soon as the objective is 0 (reference §5.4), even below `size`. With `false` the
    /// remaining candidates are added in tie-break order (each with objective 0).
    pub stop_at_zero: bool,
}

impl GreedyOptions {
    /// The reference's settings: seeded-permutation ties, stop at objective 0.
    pub fn new(size: usize, seed: u64) -> Self {
        GreedyOptions {
            size,
            seed,
            tie_break: TieBreak::SeededPermutation,
            stop_at_zero: true,
        }
    }
}

/// Members in the order added and the objective after each addition (non-increasing).
#[derive(Clone, Debug, PartialEq)]
pub struct GreedyResult {
    pub order: Vec<usize>,
    pub objectives: Vec<f64>,
}

/// Enumeration limit for [`NormalisedMatrix::brute_force_best`].
const MAX_SUBSETS: u128 = 5_000_000;

impl NormalisedMatrix {
    /// obj(members) (module docs); 1.0 for no members. Repeated members are harmless.
    pub fn objective(&self, members: &[usize]) -> f64 {
        let sum: f64 = (0..self.n_datasets())
            .map(|d| {
                let row = self.row(d);
                members.iter().fold(1.0_f64, |cur, &c| cur.min(row[c]))
            })
            .sum();
        sum / self.n_datasets() as f64
    }

    /// The greedy portfolio. Never repeats a candidate; stops at `min(size, candidates)` members
    /// or, with `stop_at_zero`, once the objective is 0.
    pub fn greedy(&self, options: &GreedyOptions) -> GreedyResult {
        let n = self.n_candidates();
        let n_d = self.n_datasets();
        let size = options.size.min(n);
        let mut scan: Vec<usize> = (0..n).collect();
        if options.tie_break == TieBreak::SeededPermutation {
            scan.shuffle(&mut seeded(options.seed));
        }
        let mut current = vec![1.0_f64; n_d];
        let mut used = vec![false; n];
        let mut result = GreedyResult {
            order: Vec::with_capacity(size),
            objectives: Vec::with_capacity(size),
        };
        while result.order.len() < size {
            if options.stop_at_zero && result.objectives.last().is_some_and(|&o| o <= 0.0) {
                break;
            }
            let mut best: Option<(usize, f64)> = None;
            for &c in &scan {
                if used[c] {
                    continue;
                }
                // Same arithmetic, in the same dataset order, as `objective`, so the numbers
                // agree exactly.
                let sum: f64 = (0..n_d).map(|d| current[d].min(self.get(d, c))).sum();
                let obj = sum / n_d as f64;
                if best.is_none() || matches!(best, Some((_, b)) if obj < b) {
                    best = Some((c, obj));
                }
            }
            let Some((c, obj)) = best else { break };
            used[c] = true;
            for (d, cur) in current.iter_mut().enumerate() {
                *cur = cur.min(self.get(d, c));
            }
            result.order.push(c);
            result.objectives.push(obj);
        }
        result
    }

    /// The optimal portfolio of `min(size, candidates)` members by exhaustive search (for tests
    /// and small studies): the lexicographically first subset with the lowest objective. Errors
    /// beyond five million subsets.
    pub fn brute_force_best(&self, size: usize) -> Result<(Vec<usize>, f64)> {
        let n = self.n_candidates();
        let k = size.min(n);
        let count = binomial(n as u128, k as u128);
        if count > MAX_SUBSETS {
            return Err(Error::invalid(
                "portfolio",
                "brute force",
                format!("C({n}, {k}) = {count} subsets; at most {MAX_SUBSETS}"),
            ));
        }
        let mut subset: Vec<usize> = (0..k).collect();
        let mut best = (subset.clone(), self.objective(&subset));
        // Next k-combination of 0..n in lexicographic order.
        while let Some(i) = (0..k).rev().find(|&i| subset[i] < n - k + i) {
            subset[i] += 1;
            for j in i + 1..k {
                subset[j] = subset[j - 1] + 1;
            }
            let obj = self.objective(&subset);
            if obj < best.1 {
                best = (subset.clone(), obj);
            }
        }
        Ok(best)
    }
}

fn binomial(n: u128, k: u128) -> u128 {
    (0..k).fold(1u128, |acc, i| acc.saturating_mul(n - i) / (i + 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn matrix(rows: Vec<Vec<f64>>) -> NormalisedMatrix {
        let d = (0..rows.len()).map(|i| format!("d{i}")).collect();
        let c = (0..rows[0].len()).map(|i| format!("c{i}")).collect();
        NormalisedMatrix::from_rows(d, c, rows).unwrap()
    }

    #[test]
    fn greedy_is_not_optimal_at_size_two() {
        // A = (0.4, 0.4) is the best single candidate, but {B, C} is perfect. Greedy: A (0.4), then
        // B or C (0.2); optimum 0. Gain bound: 1 − 0.2 = 0.8 ≥ (3/4)·(1 − 0) holds.
        let m = matrix(vec![vec![0.4, 0.0, 1.0], vec![0.4, 1.0, 0.0]]);
        let g = m.greedy(&GreedyOptions::new(2, 0));
        assert_eq!(g.order[0], 0);
        assert_eq!(g.objectives, vec![0.4, 0.2]);
        let (best, obj) = m.brute_force_best(2).unwrap();
        assert_eq!((best, obj), (vec![1, 2], 0.0));
    }

    #[test]
    fn ties_follow_the_seeded_permutation() {
        // Three identical columns: every choice ties.
        let m = matrix(vec![vec![0.5, 0.5, 0.5], vec![0.0, 0.0, 0.0]]);
        let first = |seed, tie_break| {
            let o = GreedyOptions {
                tie_break,
                ..GreedyOptions::new(1, seed)
            };
            m.greedy(&o).order[0]
        };
        assert!((0..20).all(|s| first(s, TieBreak::FirstIndex) == 0));
        let picks: std::collections::HashSet<usize> = (0..40)
            .map(|s| first(s, TieBreak::SeededPermutation))
            .collect();
        assert_eq!(picks.len(), 3, "different seeds break ties differently");
        assert_eq!(
            first(7, TieBreak::SeededPermutation),
            first(7, TieBreak::SeededPermutation)
        );
    }

    #[test]
    fn edge_sizes() {
        let m = matrix(vec![vec![0.0, 1.0], vec![1.0, 0.0]]);
        assert!(m.greedy(&GreedyOptions::new(0, 0)).order.is_empty());
        assert_eq!(m.brute_force_best(0).unwrap(), (vec![], 1.0));
        assert_eq!(m.brute_force_best(9).unwrap().0, vec![0, 1]);
        let big = matrix(vec![vec![0.0; 60]]);
        assert!(big.brute_force_best(30).is_err());
        assert_eq!(binomial(5, 2), 10);
    }
}
