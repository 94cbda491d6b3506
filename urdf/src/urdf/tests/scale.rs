use super::*;

#[test]
fn scaling_a_link_scales_its_geometry_mass_inertia_and_child_joints() {
    let original = parse(ACROBOT);
    let mut robot = original.clone();
    let s = 1.5;
    scale_links("a.urdf", &mut robot, &["link1"], s).unwrap();
    let (was, now) = (find_link(&original, "link1"), find_link(&robot, "link1"));
    assert_eq!(now.inertial.mass.value, was.inertial.mass.value * s.powi(3));
    let (a, b) = (&was.inertial.inertia, &now.inertial.inertia);
    let s5 = s.powi(5);
    assert_eq!(
        [b.ixx, b.iyy, b.izz, b.ixy, b.ixz, b.iyz],
        [
            a.ixx * s5,
            a.iyy * s5,
            a.izz * s5,
            a.ixy * s5,
            a.ixz * s5,
            a.iyz * s5
        ]
    );
    assert_eq!(now.inertial.origin.xyz.0, [0.0, 0.0, -0.5 * s]);
    for geometry in [&now.visual[0].geometry, &now.collision[0].geometry] {
        let Geometry::Cylinder { radius, length } = geometry else {
            panic!("{geometry:?}");
        };
        assert_eq!((*radius, *length), (0.05 * s, 1.0 * s));
    }
    assert_eq!(now.visual[0].origin.xyz.0, [0.0, 0.0, -0.5 * s]);
    assert_eq!(now.collision[0].origin.xyz.0, [0.0, 0.0, -0.5 * s]);
    // The child joint moves with the link's end; the joint into the link does not.
    assert_eq!(find_joint(&robot, "elbow").origin.xyz.0, [0.0, 0.0, -s]);
    for name in ["world_to_base", "shoulder"] {
        assert_eq!(
            format!("{:?}", find_joint(&robot, name)),
            format!("{:?}", find_joint(&original, name))
        );
    }
    // Axes and limits of the child joint stay.
    let (was, now) = (find_joint(&original, "elbow"), find_joint(&robot, "elbow"));
    assert_eq!(now.axis.xyz, was.axis.xyz);
    assert_eq!(now.limit, was.limit);
    // Other links are untouched.
    for name in ["world", "base", "link2"] {
        assert_eq!(
            format!("{:?}", find_link(&robot, name)),
            format!("{:?}", find_link(&original, name))
        );
    }
    validate("a.urdf", &robot).unwrap();
}

#[test]
fn scaling_boxes_capsules_spheres_and_meshes() {
    let original = parse(CARTPOLE);
    let mut robot = original.clone();
    scale_links("c.urdf", &mut robot, &["cart", "pole"], 2.0).unwrap();
    let cart = find_link(&robot, "cart");
    assert!(
        matches!(cart.collision[0].geometry, Geometry::Box { size } if size.0 == [0.6, 0.4, 0.2])
    );
    let pole = find_link(&robot, "pole");
    assert!(matches!(
        pole.visual[0].geometry,
        Geometry::Capsule { radius, length } if radius == 0.04 && length == 2.0
    ));
    assert!(matches!(pole.collision[0].geometry, Geometry::Sphere { radius } if radius == 0.1));
    assert_eq!(pole.collision[0].origin.xyz.0, [0.0, 0.0, 2.0]);
    // Orientations stay.
    assert_eq!(pole.inertial.origin.rpy.0, [0.1, 0.0, 0.0]);
    assert_eq!(pole.inertial.origin.xyz.0, [0.0, 0.0, 1.0]);
    assert_eq!(pole.inertial.inertia.ixy, 0.000005 * 32.0);
    // The hinge's parent is the cart: it moves. The slider's limits stay.
    assert_eq!(find_joint(&robot, "hinge").origin.xyz.0, [0.0, 0.0, 0.1]);
    assert_eq!(
        find_joint(&robot, "slider").limit,
        find_joint(&original, "slider").limit
    );
    assert_eq!(
        format!("{:?}", find_link(&robot, "rail")),
        format!("{:?}", find_link(&original, "rail"))
    );

    let mut arm = parse(MESH_ARM);
    scale_links("arm.urdf", &mut arm, &["hand"], 2.0).unwrap();
    let hand = find_link(&arm, "hand");
    let Geometry::Mesh { scale, .. } = &hand.visual[0].geometry else {
        panic!()
    };
    assert_eq!(scale.unwrap().0, [0.002; 3]);
    let Geometry::Mesh { scale, .. } = &hand.collision[0].geometry else {
        panic!()
    };
    assert_eq!(scale.unwrap().0, [2.0; 3]);
    assert_eq!(hand.collision[0].origin.xyz.0, [0.0, 0.0, 0.04]);
    // A link without inertial stays without.
    scale_links("arm.urdf", &mut arm, &["base"], 3.0).unwrap();
    assert!(is_absent(&find_link(&arm, "base").inertial));
    assert!(!write_urdf(&arm).unwrap().contains("<mass value=\"0\"/>"));
}

#[test]
fn scaling_by_s_then_by_one_over_s_restores_the_numbers() {
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let robots = [
        (parse(ACROBOT), vec!["link1", "link2", "base", "world"]),
        (parse(CARTPOLE), vec!["rail", "cart", "pole"]),
        (parse(MESH_ARM), vec!["hand", "base"]),
        (parse(TEXTURED), vec!["base", "arm <1>"]),
    ];
    for (original, links) in &robots {
        for _ in 0..50 {
            let s = 0.05 + 20.0 * next();
            let picked: Vec<&str> = links.iter().copied().filter(|_| next() < 0.6).collect();
            let mut robot = original.clone();
            scale_links("t.urdf", &mut robot, &picked, s).unwrap();
            validate("t.urdf", &robot).unwrap();
            scale_links("t.urdf", &mut robot, &picked, 1.0 / s).unwrap();
            let (want, got) = (numbers(original), numbers(&robot));
            assert_eq!(want.len(), got.len());
            for (w, g) in want.iter().zip(&got) {
                let tolerance = 1e-12 * w.abs();
                assert!(
                    (w - g).abs() <= tolerance || (w.is_infinite() && w == g),
                    "{picked:?} x {s}: {w} became {g}"
                );
            }
        }
    }
}

#[test]
fn scaling_errors_name_the_link_and_change_nothing() {
    let original = parse(ACROBOT);
    let mut robot = original.clone();
    let e = scale_links("a.urdf", &mut robot, &["link1", "link3"], 1.2)
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "a.urdf: link \"link3\": no link named \"link3\"; known: world, base, link1, link2"
    );
    for (factor, shown) in [
        (0.0, "0"),
        (-1.0, "-1"),
        (f64::NAN, "NaN"),
        (f64::INFINITY, "inf"),
    ] {
        let e = scale_links("a.urdf", &mut robot, &["link1"], factor)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            format!("a.urdf: link \"link1\": scale factor {shown} must be finite and > 0")
        );
    }
    let e = scale_links("a.urdf", &mut robot, &["link1", "link2"], -1.0)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("a.urdf: links \"link1\", \"link2\": scale factor -1"),
        "{e}"
    );
    let e = scale_links("a.urdf", &mut robot, &["link2", "link2"], 2.0)
        .unwrap_err()
        .to_string();
    assert_eq!(e, "a.urdf: link \"link2\": the link is listed twice");
    let e = scale_links("a.urdf", &mut robot, &["link2"], 1e70)
        .unwrap_err()
        .to_string();
    // The factor in a short form, not in 71 digits.
    assert_eq!(
        e,
        "a.urdf: link \"link2\": scaling by 1e70 makes a value overflow or underflow to 0"
    );
    let e = scale_links("a.urdf", &mut robot, &["link1"], 1e-70)
        .unwrap_err()
        .to_string();
    assert!(e.contains("underflow"), "{e}");
    assert_eq!(format!("{robot:?}"), format!("{original:?}"));
    // No links: nothing to do.
    scale_links("a.urdf", &mut robot, &[], 2.0).unwrap();
    assert_eq!(format!("{robot:?}"), format!("{original:?}"));
}

/// A leading byte-order mark does not shift the line and column of an error.
#[test]
fn a_byte_order_mark_keeps_error_positions() {
    let text = "\u{feff}<robot name=\"r\">\n<link/></robot>";
    let e = parse_urdf("bom.urdf", text).unwrap_err().to_string();
    assert!(e.contains("line 2, column 1"), "{e}");
}
