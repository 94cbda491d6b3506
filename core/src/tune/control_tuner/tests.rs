use super::*;

#[test]
fn names_are_sanitised_deterministically() {
    let names: Vec<String> = ["theta", "a b", "a_b", "x:y", "θ̇", "a b"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let s = sanitise_names(&names);
    assert_eq!(s[0], "theta");
    assert_eq!(s[1], "a_b");
    assert_eq!(s[2], "a_b_2");
    assert_eq!(s[3], "x_y");
    assert!(!s[4].contains(':'));
    assert_eq!(s[5], "a_b_5");
    assert_eq!(s, sanitise_names(&names));
    let unique: std::collections::BTreeSet<&String> = s.iter().collect();
    assert_eq!(unique.len(), s.len());
}

#[test]
fn quantile_is_numpys_linear_quantile() {
    // Expected values from numpy.quantile.
    use crate::stats::{quantile, try_quantile};
    assert_eq!(quantile(&[3.0], 0.75), 3.0);
    assert_eq!(quantile(&[3.0, 1.0, 2.0], 0.75), 2.5);
    assert_eq!(quantile(&[4.0, 1.0, 2.0, 3.0], 0.75), 3.25);
    assert!((quantile(&[2.4, 2.45, 10.0], 0.75) - 6.225).abs() < 1e-12);
    assert!((quantile(&[1.0, 5.0], 0.1) - 1.4).abs() < 1e-12);
    assert_eq!(quantile(&[2.0, 9.0, 4.0], 1.0), 9.0);
    assert_eq!(quantile(&[2.0, 9.0, 4.0], 0.0), 2.0);
    assert_eq!(try_quantile(&[], 0.75), None);
}

#[test]
fn median_is_numpy_quantile_half() {
    assert_eq!(median(&[3.0]), Some(3.0));
    assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
    assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
    assert_eq!(median(&[]), None);
}

#[test]
fn goals_follow_the_task() {
    let t = |score| Task {
        initial_state: vec![0.0; 3],
        steps: 1,
        score,
    };
    assert_eq!(
        task_goal(
            &t(TaskScore::ThresholdSeconds {
                dims: vec![2, 0],
                goal: vec![1.5, -1.0],
                threshold: 0.1
            }),
            3
        ),
        vec![-1.0, 0.0, 1.5]
    );
    assert_eq!(
        task_goal(
            &t(TaskScore::StepsOutsideBox {
                lower: vec![-1.0, f64::NEG_INFINITY, 0.0],
                upper: vec![3.0, 1.0, 2.0]
            }),
            3
        ),
        vec![1.0, 0.0, 1.0]
    );
}
