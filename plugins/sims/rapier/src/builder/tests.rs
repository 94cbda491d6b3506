use super::*;

#[test]
fn rpy_quaternion_and_matrix_agree() {
    for rpy in [
        [0.3, -0.2, 0.7],
        [std::f64::consts::FRAC_PI_2, 0.0, 0.0],
        [-2.0, 1.2, 3.0],
    ] {
        let q = rpy_quat(rpy);
        let m = rpy_matrix(rpy);
        for e in [Vector::X, Vector::Y, Vector::Z] {
            let got = array(q * e);
            let e = array(e);
            for (r, g) in m.iter().zip(got) {
                let want: f64 = (0..3).map(|k| r[k] * e[k]).sum();
                assert!((g - want).abs() < 1e-6, "{rpy:?}: {g} vs {want}");
            }
        }
    }
}

#[test]
fn psd_check() {
    assert!(is_psd(&[[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]]));
    assert!(!is_psd(&[
        [1.0, 2.0, 0.0],
        [2.0, 1.0, 0.0],
        [0.0, 0.0, 1.0]
    ]));
    assert!(!is_psd(&[
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0]
    ]));
}
