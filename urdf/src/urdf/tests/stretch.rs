use super::*;

/// A solid cylinder's inertia about its centre: (m(3r² + L²)/12, same, m r²/2).
fn cylinder(m: f64, r: f64, l: f64) -> [f64; 3] {
    let across = m * (3.0 * r * r + l * l) / 12.0;
    [across, across, m * r * r / 2.0]
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1e-12)
}

#[test]
fn stretching_a_cylinder_link_gives_the_longer_cylinder() {
    let original = parse(ACROBOT);
    let mut robot = original.clone();
    let s = 1.5;
    // link1's axis runs to its one child joint (elbow, at z = -1).
    let axis = link_axis(&robot, "link1").unwrap();
    assert_eq!(axis, nalgebra::Vector3::new(0.0, 0.0, -1.0));
    stretch_links("a.urdf", &mut robot, &["link1"], s).unwrap();
    let now = find_link(&robot, "link1");
    assert!(close(now.inertial.mass.value, 1.0 * s));
    let i = &now.inertial.inertia;
    let want = cylinder(1.0 * s, 0.05, 1.0 * s);
    for (got, want) in [i.ixx, i.iyy, i.izz].iter().zip(want) {
        assert!(close(*got, want), "{got} vs {want}");
    }
    assert_eq!([i.ixy, i.ixz, i.iyz], [0.0; 3]);
    assert_eq!(now.inertial.origin.xyz.0, [0.0, 0.0, -0.5 * s]);
    for geometry in [&now.visual[0].geometry, &now.collision[0].geometry] {
        let Geometry::Cylinder { radius, length } = geometry else {
            panic!("{geometry:?}");
        };
        assert_eq!((*radius, *length), (0.05, 1.0 * s));
    }
    assert_eq!(find_joint(&robot, "elbow").origin.xyz.0, [0.0, 0.0, -s]);
    // link2 has no child: its axis runs to its centre of mass.
    assert_eq!(
        link_axis(&robot, "link2").unwrap(),
        nalgebra::Vector3::new(0.0, 0.0, -1.0)
    );
    assert_eq!(
        format!("{:?}", find_link(&robot, "link2")),
        format!("{:?}", find_link(&original, "link2"))
    );
}

#[test]
fn stretching_what_cannot_be_stretched_is_an_error_that_changes_nothing() {
    let original = parse(ACROBOT);
    let mut robot = original.clone();
    for (links, factor, needle) in [
        (&["nope"][..], 1.5, "no link named"),
        (&["link1"][..], 0.0, "must be finite and > 0"),
        (&["link1"][..], f64::NAN, "must be finite and > 0"),
    ] {
        let e = stretch_links("a.urdf", &mut robot, links, factor).unwrap_err();
        assert!(e.to_string().contains(needle), "{e}");
        assert_eq!(format!("{robot:?}"), format!("{original:?}"));
    }
}

#[test]
fn a_mass_factor_scales_mass_and_inertia_only() {
    let original = parse(ACROBOT);
    let mut robot = original.clone();
    scale_link_masses("a.urdf", &mut robot, &["link2"], 2.5).unwrap();
    let (was, now) = (find_link(&original, "link2"), find_link(&robot, "link2"));
    assert_eq!(now.inertial.mass.value, was.inertial.mass.value * 2.5);
    assert_eq!(now.inertial.inertia.ixx, was.inertial.inertia.ixx * 2.5);
    assert_eq!(now.inertial.inertia.izz, was.inertial.inertia.izz * 2.5);
    assert_eq!(format!("{:?}", now.visual), format!("{:?}", was.visual));
    let e = scale_link_masses("a.urdf", &mut robot, &["link2"], -1.0).unwrap_err();
    assert!(e.to_string().contains("> 0"), "{e}");
}
