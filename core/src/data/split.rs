//! Seeded splits by trajectory index. Trajectories never straddle a split, so a model is never
//! scored on steps of a trajectory it was fitted on.

use crate::rng::seeded;
use crate::{Error, Result};
use rand::seq::SliceRandom;
use rand::Rng as _;

/// Indices into a dataset's trajectories.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Fold {
    pub train: Vec<usize>,
    pub test: Vec<usize>,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ThreeWaySplit {
    pub train: Vec<usize>,
    pub validation: Vec<usize>,
    pub test: Vec<usize>,
}

fn shuffled(count: usize, seed: u64) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..count).collect();
    idx.shuffle(&mut seeded(seed));
    idx
}

/// k folds over a seeded shuffle; fold sizes differ by at most one and every index is tested
/// exactly once.
pub fn k_fold(count: usize, k: usize, seed: u64) -> Result<Vec<Fold>> {
    if k < 2 || k > count {
        return Err(Error::invalid(
            "k-fold split",
            "folds",
            format!("{k} folds need 2 ≤ k ≤ {count} trajectories"),
        ));
    }
    let idx = shuffled(count, seed);
    let mut folds = Vec::with_capacity(k);
    let mut start = 0;
    for f in 0..k {
        let size = count / k + usize::from(f < count % k);
        let mut test: Vec<usize> = idx[start..start + size].to_vec();
        let mut train: Vec<usize> = idx[..start]
            .iter()
            .chain(&idx[start + size..])
            .copied()
            .collect();
        test.sort_unstable();
        train.sort_unstable();
        folds.push(Fold { train, test });
        start += size;
    }
    Ok(folds)
}

/// One train/test split with `test_fraction` of the trajectories (rounded, at least one each).
pub fn holdout(count: usize, test_fraction: f64, seed: u64) -> Result<Fold> {
    if !(test_fraction > 0.0 && test_fraction < 1.0) {
        return Err(Error::invalid(
            "holdout split",
            "test_fraction",
            format!("must lie in (0, 1), got {test_fraction}"),
        ));
    }
    if count < 2 {
        return Err(Error::invalid(
            "holdout split",
            "trajectories",
            format!("{count} trajectory cannot be split"),
        ));
    }
    let n_test = ((count as f64 * test_fraction).round() as usize).clamp(1, count - 1);
    let idx = shuffled(count, seed);
    let mut test = idx[..n_test].to_vec();
    let mut train = idx[n_test..].to_vec();
    test.sort_unstable();
    train.sort_unstable();
    Ok(Fold { train, test })
}

/// Train/validation/test by fractions (the paper's 70/15/15). Validation and test sizes are
/// rounded down with a minimum of one each; the train set takes the rest.
pub fn train_validation_test(
    count: usize,
    validation_fraction: f64,
    test_fraction: f64,
    seed: u64,
) -> Result<ThreeWaySplit> {
    for (field, f) in [
        ("validation_fraction", validation_fraction),
        ("test_fraction", test_fraction),
    ] {
        if !(f > 0.0 && f < 1.0) {
            return Err(Error::invalid(
                "three-way split",
                field,
                format!("must lie in (0, 1), got {f}"),
            ));
        }
    }
    if validation_fraction + test_fraction >= 1.0 {
        return Err(Error::invalid(
            "three-way split",
            "fractions",
            format!(
                "validation {validation_fraction} + test {test_fraction} leave no training data"
            ),
        ));
    }
    if count < 3 {
        return Err(Error::invalid(
            "three-way split",
            "trajectories",
            format!("{count} trajectories cannot be split three ways"),
        ));
    }
    let n_val = ((count as f64 * validation_fraction).floor() as usize).max(1);
    let n_test = ((count as f64 * test_fraction).floor() as usize).max(1);
    if n_val + n_test >= count {
        return Err(Error::invalid(
            "three-way split",
            "trajectories",
            format!("{count} trajectories leave none for training"),
        ));
    }
    let idx = shuffled(count, seed);
    let mut validation = idx[..n_val].to_vec();
    let mut test = idx[n_val..n_val + n_test].to_vec();
    let mut train = idx[n_val + n_test..].to_vec();
    for v in [&mut train, &mut validation, &mut test] {
        v.sort_unstable();
    }
    Ok(ThreeWaySplit {
        train,
        validation,
        test,
    })
}

/// `count` trajectory indices drawn with replacement (a bootstrap resample).
pub fn bootstrap(count: usize, seed: u64) -> Result<Vec<usize>> {
    if count == 0 {
        return Err(Error::invalid(
            "bootstrap",
            "trajectories",
            "nothing to resample",
        ));
    }
    let mut rng = seeded(seed);
    Ok((0..count).map(|_| rng.random_range(0..count)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    #[test]
    fn k_fold_partitions() {
        for (count, k) in [(10, 3), (7, 7), (100, 3), (5, 2)] {
            let folds = k_fold(count, k, 42).unwrap();
            assert_eq!(folds.len(), k);
            let mut tested: Vec<usize> = Vec::new();
            for f in &folds {
                let tr: BTreeSet<_> = f.train.iter().collect();
                assert!(
                    f.test.iter().all(|i| !tr.contains(i)),
                    "train and test overlap"
                );
                assert_eq!(f.train.len() + f.test.len(), count);
                assert!(f.test.len() == count / k || f.test.len() == count / k + 1);
                tested.extend(&f.test);
            }
            tested.sort_unstable();
            assert_eq!(tested, (0..count).collect::<Vec<_>>());
            assert_eq!(folds, k_fold(count, k, 42).unwrap());
        }
        assert_ne!(k_fold(100, 3, 1).unwrap(), k_fold(100, 3, 2).unwrap());
        assert!(k_fold(3, 4, 0).is_err());
        assert!(k_fold(3, 1, 0).is_err());
    }

    #[test]
    fn holdout_sizes_and_determinism() {
        let f = holdout(100, 0.25, 3).unwrap();
        assert_eq!((f.train.len(), f.test.len()), (75, 25));
        assert!(f.test.iter().all(|i| !f.train.contains(i)));
        assert_eq!(f, holdout(100, 0.25, 3).unwrap());
        let tiny = holdout(2, 0.01, 0).unwrap();
        assert_eq!((tiny.train.len(), tiny.test.len()), (1, 1));
        assert!(holdout(10, 1.0, 0).is_err());
        assert!(holdout(1, 0.5, 0).is_err());
    }

    #[test]
    fn three_way_is_70_15_15() {
        let s = train_validation_test(100, 0.15, 0.15, 9).unwrap();
        assert_eq!(
            (s.train.len(), s.validation.len(), s.test.len()),
            (70, 15, 15)
        );
        let all: BTreeSet<_> = s.train.iter().chain(&s.validation).chain(&s.test).collect();
        assert_eq!(
            all.len(),
            100,
            "the three parts are disjoint and cover everything"
        );
        assert_eq!(s, train_validation_test(100, 0.15, 0.15, 9).unwrap());
        let small = train_validation_test(10, 0.15, 0.15, 9).unwrap();
        assert_eq!(
            (small.train.len(), small.validation.len(), small.test.len()),
            (8, 1, 1)
        );
        assert!(train_validation_test(100, 0.5, 0.5, 0).is_err());
        assert!(train_validation_test(2, 0.15, 0.15, 0).is_err());
    }

    #[test]
    fn bootstrap_draws_with_replacement() {
        let b = bootstrap(1000, 5).unwrap();
        assert_eq!(b.len(), 1000);
        assert!(b.iter().all(|&i| i < 1000));
        let distinct: BTreeSet<_> = b.iter().collect();
        // Expected distinct fraction is 1 − 1/e ≈ 0.632.
        assert!((550..720).contains(&distinct.len()), "{}", distinct.len());
        assert_eq!(b, bootstrap(1000, 5).unwrap());
        assert_ne!(b, bootstrap(1000, 6).unwrap());
        assert!(bootstrap(0, 0).is_err());
    }
}
