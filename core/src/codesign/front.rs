//! The Pareto front of designs over the task score and the secondary objectives.

/// Indices of the non-dominated points (every objective minimised): a point is dominated when
/// another is no worse in every objective and better in one. Ties (equal points) all stay.
pub fn pareto_front(points: &[Vec<f64>]) -> Vec<usize> {
    let dominates = |a: &[f64], b: &[f64]| {
        a.iter().zip(b).all(|(x, y)| x <= y) && a.iter().zip(b).any(|(x, y)| x < y)
    };
    (0..points.len())
        .filter(|&i| !(0..points.len()).any(|j| j != i && dominates(&points[j], &points[i])))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn front_keeps_the_non_dominated_points() {
        let points = vec![
            vec![1.0, 5.0],
            vec![2.0, 2.0],
            vec![3.0, 3.0], // dominated by [2, 2]
            vec![5.0, 1.0],
            vec![2.0, 2.0], // equal to another point: both stay
            vec![6.0, 6.0],
        ];
        assert_eq!(pareto_front(&points), vec![0, 1, 3, 4]);
        assert_eq!(pareto_front(&[vec![1.0]]), vec![0]);
        assert!(pareto_front(&[]).is_empty());
    }
}
