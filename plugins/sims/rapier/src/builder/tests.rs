use super::*;

/// URDF's rpy as a matrix, written out: R = Rz(yaw)·Ry(pitch)·Rx(roll).
fn rpy_matrix(rpy: [f64; 3]) -> [[f64; 3]; 3] {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

#[test]
fn rpy_rotations_follow_the_urdf_convention() {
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
        let r = rpy_rotation(rpy).to_rotation_matrix();
        for (a, row) in m.iter().enumerate() {
            for (b, want) in row.iter().enumerate() {
                assert!((r[(a, b)] - want).abs() < 1e-12, "{rpy:?} ({a}, {b})");
            }
        }
    }
}

#[test]
fn psd_check() {
    let m = |v: [f64; 9]| Matrix3::from_row_slice(&v);
    assert!(is_psd(&m([1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0])));
    assert!(!is_psd(&m([1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0])));
    assert!(!is_psd(&m([-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])));
    // Rounding below the tolerance passes.
    assert!(is_psd(&m([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1e-12])));
}
