//! Greedy portfolio: a hand-checked example and properties on random matrices.

use mpcfolio_core::portfolio::{
    BuildOptions, Candidate, CsvOptions, FailedCells, GreedyOptions, NormalisedMatrix,
    PerformanceMatrix, Portfolio, TieBreak,
};
use proptest::prelude::*;

fn names(prefix: &str, n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("{prefix}{i}")).collect()
}

fn performance(rows: Vec<Vec<f64>>) -> PerformanceMatrix {
    let c = rows[0].len();
    PerformanceMatrix::new(
        names("d", rows.len()),
        names("c", c).into_iter().map(Candidate::named).collect(),
        rows,
    )
    .unwrap()
}

/// Raw rows are a_d + b_d·N for the normalised matrix N below, so that min–max normalisation
/// must recover N exactly:
///
/// ```text
///        c1    c2    c3    c4    c5        raw = a + b·N
/// d1:   0     1     0.5   0.25  1          a = 10,  b = 4
/// d2:   1     0.25  0     0.5   0.75       a = 0.5, b = 2
/// d3:   0.5   1     0     0.25  1          a = −3,  b = 8
/// d4:   1     0.75  1     0.5   0          a = 100, b = 40
/// d5:   0.75  0.25  1     0     0.5        a = 0,   b = 1
/// ```
///
/// Greedy by hand (objective = mean over the 5 datasets of min(current, column)):
/// 1. column means: c1 3.25/5 = 0.65, c2 0.65, c3 2.5/5 = 0.5, c4 1.5/5 = 0.3, c5 0.65 → c4, 0.3;
///    current = (0.25, 0.5, 0.25, 0.5, 0).
/// 2. c1: (0, .5, .25, .5, 0) = 1.25/5 = 0.25; c2: (.25, .25, .25, .5, 0) = 0.25;
///    c3: (.25, 0, 0, .5, 0) = 0.15; c5: (.25, .5, .25, 0, 0) = 0.2 → c3, 0.15;
///    current = (0.25, 0, 0, 0.5, 0).
/// 3. c1: (0, 0, 0, .5, 0) = 0.1; c2: (.25, 0, 0, .5, 0) = 0.15; c5: (.25, 0, 0, 0, 0) = 0.05
///    → c5, 0.05; current = (0.25, 0, 0, 0, 0).
/// 4. c1: 0; c2: 0.05 → c1, 0 — the objective is 0, so greedy stops at four members.
///
/// Every step has a unique minimum, so the seed does not matter. Brute force agrees at size 2
/// ({c3, c4} = 0.15; the next best pairs are 0.2) and size 3 ({c3, c4, c5} = 0.05).
const HAND_RAW: [[f64; 5]; 5] = [
    [10.0, 14.0, 12.0, 11.0, 14.0],
    [2.5, 1.0, 0.5, 1.5, 2.0],
    [1.0, 5.0, -3.0, -1.0, 5.0],
    [140.0, 130.0, 140.0, 120.0, 100.0],
    [0.75, 0.25, 1.0, 0.0, 0.5],
];
const HAND_NORMALISED: [[f64; 5]; 5] = [
    [0.0, 1.0, 0.5, 0.25, 1.0],
    [1.0, 0.25, 0.0, 0.5, 0.75],
    [0.5, 1.0, 0.0, 0.25, 1.0],
    [1.0, 0.75, 1.0, 0.5, 0.0],
    [0.75, 0.25, 1.0, 0.0, 0.5],
];

fn close(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
}

#[test]
fn hand_checked_five_by_five() {
    let m = performance(HAND_RAW.iter().map(|r| r.to_vec()).collect());
    let n = m.normalise(FailedCells::WorstInRow).unwrap();
    assert_eq!(
        n.rows(),
        HAND_NORMALISED
            .iter()
            .map(|r| r.to_vec())
            .collect::<Vec<_>>()
    );
    for seed in 0..10 {
        let g = n.greedy(&GreedyOptions::new(5, seed));
        assert_eq!(g.order, vec![3, 2, 4, 0], "seed {seed}");
        assert!(
            close(&g.objectives, &[0.3, 0.15, 0.05, 0.0]),
            "{:?}",
            g.objectives
        );
    }
    // Without the stop at 0, the last candidate follows with objective 0.
    let o = GreedyOptions {
        stop_at_zero: false,
        ..GreedyOptions::new(5, 0)
    };
    let g = n.greedy(&o);
    assert_eq!(g.order, vec![3, 2, 4, 0, 1]);
    assert_eq!(g.objectives[4], 0.0);
    let (pair, obj) = n.brute_force_best(2).unwrap();
    assert_eq!(pair, vec![2, 3]);
    assert!((obj - 0.15).abs() < 1e-12);
    let (triple, obj) = n.brute_force_best(3).unwrap();
    assert_eq!(triple, vec![2, 3, 4]);
    assert!((obj - 0.05).abs() < 1e-12);
}

#[test]
fn hand_checked_through_csv_and_file() {
    let mut text = String::from("dataset,c1,c2,c3,c4,c5\n");
    for (d, row) in HAND_RAW.iter().enumerate() {
        let cells: Vec<String> = row.iter().map(|v| v.to_string()).collect();
        text.push_str(&format!("d{},{}\n", d + 1, cells.join(",")));
    }
    let m =
        PerformanceMatrix::parse_csv(text.as_bytes(), "hand.csv", CsvOptions::default()).unwrap();
    let p = Portfolio::build(&m, &BuildOptions::new(10, 3)).unwrap();
    assert_eq!(p.member_names(), ["c4", "c3", "c5", "c1"]);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("portfolio.json");
    p.write(&path).unwrap();
    assert_eq!(Portfolio::read(&path).unwrap(), p);
}

/// Scores mixing small integers (many ties) and arbitrary values; D ∈ 1..=6, C ∈ 1..=7.
fn raw_matrix() -> impl Strategy<Value = Vec<Vec<f64>>> {
    (1usize..=6, 1usize..=7).prop_flat_map(|(d, c)| {
        let cell = prop_oneof![(0u8..4).prop_map(f64::from), -10.0..10.0f64];
        prop::collection::vec(prop::collection::vec(cell, c), d)
    })
}

fn normalised(rows: Vec<Vec<f64>>) -> NormalisedMatrix {
    performance(rows)
        .normalise(FailedCells::WorstInRow)
        .unwrap()
}

proptest! {
    #[test]
    fn size_one_equals_brute_force(rows in raw_matrix(), seed in 0u64..1000) {
        let n = normalised(rows);
        let g = n.greedy(&GreedyOptions::new(1, seed));
        let (_, best) = n.brute_force_best(1).unwrap();
        prop_assert_eq!(g.objectives[0], best);
    }

    /// Size 2 and 3: greedy is bracketed by the optimum and the Nemhauser–Wolsey–Fisher bound on
    /// the gain 1 − obj, and its second pick is the best partner for its first.
    #[test]
    fn sizes_two_and_three_within_submodular_bound(rows in raw_matrix(), seed in 0u64..1000) {
        let n = normalised(rows);
        let c = n.n_candidates();
        for k in 2..=3usize {
            if k > c {
                break;
            }
            let o = GreedyOptions { stop_at_zero: false, ..GreedyOptions::new(k, seed) };
            let g = n.greedy(&o);
            let greedy = *g.objectives.last().unwrap();
            let (_, opt) = n.brute_force_best(k).unwrap();
            let factor = 1.0 - (1.0 - 1.0 / k as f64).powi(k as i32);
            prop_assert!(opt <= greedy + 1e-12, "k {}: opt {} > greedy {}", k, opt, greedy);
            prop_assert!(
                1.0 - greedy >= factor * (1.0 - opt) - 1e-12,
                "k {}: gain {} < {} × {}", k, 1.0 - greedy, factor, 1.0 - opt
            );
            if k == 2 {
                let first = g.order[0];
                let best_partner = (0..c)
                    .filter(|&j| j != first)
                    .map(|j| n.objective(&[first, j]))
                    .fold(f64::INFINITY, f64::min);
                prop_assert_eq!(greedy, best_partner);
            }
        }
    }

    #[test]
    fn objective_non_increasing_no_duplicates(
        rows in raw_matrix(), seed in 0u64..1000, size in 0usize..10, stop in any::<bool>(),
        first_index in any::<bool>(),
    ) {
        let n = normalised(rows);
        let tie_break = if first_index { TieBreak::FirstIndex } else { TieBreak::SeededPermutation };
        let o = GreedyOptions { size, seed, tie_break, stop_at_zero: stop };
        let g = n.greedy(&o);
        prop_assert_eq!(g.order.len(), g.objectives.len());
        let mut seen = std::collections::HashSet::new();
        prop_assert!(g.order.iter().all(|c| seen.insert(*c)), "duplicate in {:?}", g.order);
        for w in g.objectives.windows(2) {
            prop_assert!(w[1] <= w[0]);
        }
        for i in 0..g.order.len() {
            prop_assert_eq!(g.objectives[i], n.objective(&g.order[..=i]));
            prop_assert!((0.0..=1.0).contains(&g.objectives[i]));
        }
        let expected = size.min(n.n_candidates());
        if stop {
            prop_assert!(g.order.len() <= expected);
            if g.order.len() < expected {
                prop_assert_eq!(*g.objectives.last().unwrap(), 0.0);
            }
            // The stopping run is a prefix of the non-stopping one.
            let full = n.greedy(&GreedyOptions { stop_at_zero: false, ..o });
            prop_assert_eq!(&full.order[..g.order.len()], &g.order[..]);
        } else {
            prop_assert_eq!(g.order.len(), expected);
        }
        prop_assert_eq!(n.greedy(&o), g, "deterministic under the seed");
    }

    #[test]
    fn size_above_candidates_returns_all_distinct(rows in raw_matrix(), seed in 0u64..1000) {
        let n = normalised(rows);
        let c = n.n_candidates();
        let o = GreedyOptions { stop_at_zero: false, ..GreedyOptions::new(c + 5, seed) };
        let g = n.greedy(&o);
        let mut sorted = g.order.clone();
        sorted.sort_unstable();
        prop_assert_eq!(sorted, (0..c).collect::<Vec<_>>());
        // Every row's minimum normalises to 0, so all candidates together reach 0.
        prop_assert_eq!(*g.objectives.last().unwrap(), 0.0);
    }

    #[test]
    fn failed_cells_never_leave_the_unit_interval(
        rows in raw_matrix(), mask in prop::collection::vec(any::<bool>(), 42),
        fraction in 0.0..2.0f64, penalise in any::<bool>(),
    ) {
        let c = rows[0].len();
        // Fail cells per the mask, keeping one finite score per row.
        let rows: Vec<Vec<f64>> = rows
            .into_iter()
            .enumerate()
            .map(|(d, row)| {
                row.into_iter()
                    .enumerate()
                    .map(|(j, v)| if j != d % c && mask[(d * 7 + j) % 42] { f64::NAN } else { v })
                    .collect()
            })
            .collect();
        let policy = if penalise { FailedCells::WorstPlus { fraction } } else { FailedCells::WorstInRow };
        let n = performance(rows.clone()).normalise(policy).unwrap();
        for (d, row) in rows.iter().enumerate() {
            let l = n.row(d);
            prop_assert!(l.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
            prop_assert!(l.contains(&0.0), "the best score normalises to 0");
            let worst_finite = row.iter().copied().filter(|v| v.is_finite()).fold(f64::MIN, f64::max);
            for (j, &v) in row.iter().enumerate() {
                if v.is_nan() {
                    // A failure is never better than any finite score in its row.
                    let worst_j = row.iter().position(|&x| x == worst_finite).unwrap();
                    prop_assert!(l[j] >= l[worst_j]);
                }
            }
        }
    }

    #[test]
    fn portfolio_file_roundtrips(rows in raw_matrix(), seed in 0u64..1000, size in 0usize..8) {
        let p = Portfolio::build(&performance(rows), &BuildOptions::new(size, seed)).unwrap();
        let text = p.to_json_string();
        prop_assert_eq!(Portfolio::from_json_str(&text, "p.json").unwrap(), p);
    }
}
