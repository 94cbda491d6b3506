use super::*;

#[test]
fn masses_must_be_finite_and_positive() {
    let unit = r#"ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1""#;
    for (mass, shown) in [("0", "0"), ("-2.5", "-2.5"), ("nan", "NaN"), ("inf", "inf")] {
        assert_eq!(
            error(&inertial(mass, unit)),
            format!("t.urdf: link \"a\" mass: mass {shown} must be finite and > 0")
        );
    }
    // A written <inertial> of all zeros is mass 0 too, though validate cannot tell it from
    // no <inertial> at all (urdf-rs reads both as zeros).
    let zeros = r#"ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0""#;
    let text = inertial("0", zeros);
    assert_eq!(
        error(&text),
        "t.urdf: link \"a\" mass: mass 0 must be finite and > 0"
    );
    let robot = urdf_rs::read_from_string(&text).unwrap();
    validate("t.urdf", &robot).unwrap();
    // validate on edited robots.
    let mut robot = parse(ACROBOT);
    robot.links[2].inertial.mass.value = -1.0;
    let e = validate("t.urdf", &robot).unwrap_err().to_string();
    assert_eq!(
        e,
        "t.urdf: link \"link1\" mass: mass -1 must be finite and > 0"
    );
}

#[test]
fn inertia_must_be_positive_definite_and_physical() {
    let e = error(&inertial(
        "1",
        r#"ixx="1" ixy="2" ixz="0" iyy="1" iyz="0" izz="1""#,
    ));
    assert_eq!(
        e,
        "t.urdf: link \"a\" inertia: inertia ixx 1 iyy 1 izz 1 ixy 2 ixz 0 iyz 0 is not \
             positive definite"
    );
    for bad in [
        r#"ixx="-1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1""#,
        r#"ixx="1" ixy="0" ixz="0" iyy="0" iyz="0" izz="1""#,
        r#"ixx="1" ixy="0" ixz="0" iyy="1" iyz="1" izz="1""#,
        r#"ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0""#,
    ] {
        let e = error(&inertial("1", bad));
        assert!(e.starts_with("t.urdf: link \"a\" inertia: "), "{e}");
        assert!(e.ends_with("is not positive definite"), "{bad}: {e}");
    }
    let e = error(&inertial(
        "1",
        r#"ixx="1" ixy="0" ixz="0" iyy="nan" iyz="0" izz="1""#,
    ));
    assert!(e.ends_with("has a value that is not finite"), "{e}");
    // Positive definite, but izz exceeds ixx + iyy.
    let e = error(&inertial(
        "1",
        r#"ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="3""#,
    ));
    assert!(e.starts_with("t.urdf: link \"a\" inertia: "), "{e}");
    assert!(e.contains("triangle inequality"), "{e}");
    // Also when the tensor is not diagonal: principal moments 0.2, 1 and 1.5 about axes
    // turned by 45 degrees about z.
    let e = error(&inertial(
        "1",
        r#"ixx="0.6" ixy="-0.4" ixz="0" iyy="0.6" iyz="0" izz="1.5""#,
    ));
    assert!(e.contains("triangle inequality"), "{e}");
    // The boundary cases pass: a flat plate (izz = ixx + iyy) and the same rotated.
    parse(&inertial(
        "1",
        r#"ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="2""#,
    ));
    parse(&inertial(
        "1",
        r#"ixx="0.6" ixy="-0.4" ixz="0" iyy="0.6" iyz="0" izz="1.2""#,
    ));
}

#[test]
fn joints_need_limits_axes_and_finite_origins() {
    let revolute = |limit: &str| {
        robot(&[
            link("a"),
            link("b"),
            format!(
                r#"<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>{limit}</joint>"#
            ),
        ])
    };
    let e = error(&revolute(""));
    assert!(
        e.starts_with("t.urdf: joint \"j\" limit: a revolute joint needs a <limit>"),
        "{e}"
    );
    let e = error(&revolute(
        r#"<limit lower="1" upper="-1" effort="1" velocity="1"/>"#,
    ));
    assert_eq!(e, "t.urdf: joint \"j\" limit: lower 1 is above upper -1");
    let e = error(&revolute(
        r#"<limit lower="-1" upper="1" effort="1" velocity="inf"/>"#,
    ));
    assert!(
        e.starts_with("t.urdf: joint \"j\" limit velocity: velocity inf is not finite"),
        "{e}"
    );
    let e = error(&revolute(
        r#"<limit lower="-1" upper="1" effort="-10" velocity="1"/>"#,
    ));
    assert_eq!(
            e,
            "t.urdf: joint \"j\" limit effort: effort -10 is negative; URDF gives the magnitude of the bound"
        );
    parse(&revolute(
        r#"<limit lower="-1" upper="1" effort="1" velocity="1"/>"#,
    ));

    let mut robot = parse(ACROBOT);
    robot.joints[2].axis.xyz.0 = [0.0; 3];
    let e = validate("t.urdf", &robot).unwrap_err().to_string();
    assert_eq!(
        e,
        "t.urdf: joint \"elbow\" axis: axis 0 0 0 must be finite and non-zero"
    );
    let mut robot = parse(ACROBOT);
    robot.joints[1].origin.rpy.0[1] = f64::NAN;
    let e = validate("t.urdf", &robot).unwrap_err().to_string();
    assert!(e.starts_with("t.urdf: joint \"shoulder\" origin: "), "{e}");
    let mut robot = parse(ACROBOT);
    robot.joints[1].limit.upper = f64::NAN;
    let e = validate("t.urdf", &robot).unwrap_err().to_string();
    assert_eq!(e, "t.urdf: joint \"shoulder\" limit: a limit is NaN");
}

#[test]
fn geometry_sizes_must_be_positive() {
    let text = robot(&[r#"<link name="a"><visual><geometry><box size="0 1 1"/></geometry></visual><collision name="hull"><geometry><sphere radius="-1"/></geometry></collision></link>"#.to_string()]);
    assert_eq!(
        error(&text),
        "t.urdf: link \"a\" visual #1 geometry: box size 0 1 1 must be finite and > 0"
    );
    let text = text.replace("0 1 1", "1 1 1");
    assert_eq!(
        error(&text),
        "t.urdf: link \"a\" collision \"hull\" geometry: sphere radius -1 must be finite \
             and > 0"
    );
}

#[test]
fn mesh_geometry_is_rejected_by_name() {
    let robot = parse(MESH_ARM);
    let e = check_geometry_supported("arm.urdf", &robot)
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "arm.urdf: link \"hand\" visual #1: mesh geometry cannot be loaded: \
             package://arm/meshes/hand.stl; use box, cylinder, sphere or capsule (1 more mesh \
             geometries in the file)"
    );
    let mut robot = robot;
    robot.links[1].visual.clear();
    let e = check_geometry_supported("arm.urdf", &robot)
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "arm.urdf: link \"hand\" collision \"hand_hull\": mesh geometry cannot be loaded: \
             meshes/hand_collision.stl; use box, cylinder, sphere or capsule"
    );
    for text in [ACROBOT, CARTPOLE, WALKER, TEXTURED] {
        check_geometry_supported("t.urdf", &parse(text)).unwrap();
    }
}

#[test]
fn the_text_is_checked_before_urdf_rs_reads_it() {
    let cases: &[(&str, &str)] = &[
            ("<mujoco/>", "t.urdf: xml: line 1, column 1 (byte 0): the root element is <mujoco>, not <robot>"),
            ("", "t.urdf: xml: no <robot> root element"),
            ("<robot name=\"r\">\n<link name=\"a\">\n", "<link> is never closed"),
            ("<robot name=\"r\"><link name=\"a\"></robot>", "t.urdf: xml: "),
            ("<robot/><robot/>", "a second root element <robot>"),
            ("hello <robot/>", "text outside the root element"),
            (
                r#"<robot name="r"><link name="a"/><link/></robot>"#,
                "t.urdf: link: line 1, column 33 (byte 32): a <link> without a name",
            ),
            (
                r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="a"/></joint></robot>"#,
                "t.urdf: joint \"j\": line 1, column 49 (byte 48): <joint> has no <child>",
            ),
            (
                r#"<robot name="r"><link name="a"/><joint name="j"><parent link="a"/><child link="a"/></joint></robot>"#,
                "t.urdf: joint \"j\": line 1, column 33 (byte 32): <joint> has no type attribute",
            ),
            (
                r#"<robot name="r"><link name="a"><visual><origin xyz="1 x 2 3"/><geometry><sphere radius="1"/></geometry></visual></link></robot>"#,
                "t.urdf: link \"a\" visual/origin xyz: line 1, column 40 (byte 39): xyz \"1 x 2 3\": \"x\" is not a number",
            ),
            (
                r#"<robot name="r"><link name="a"><visual><origin xyz="1 1e309 2"/><geometry><sphere radius="1"/></geometry></visual></link></robot>"#,
                "xyz \"1 1e309 2\": \"1e309\" is out of range",
            ),
            (
                r#"<robot name="r"><link name="a"><visual><origin xyz="1 2"/><geometry><sphere radius="1"/></geometry></visual></link></robot>"#,
                "xyz \"1 2\": 2 numbers where 3 belong",
            ),
            (
                r#"<robot name="r"><link name="a"><inertial><mass value="1 kg"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link></robot>"#,
                "link \"a\" inertial/mass value: line 1, column 42 (byte 41): value \"1 kg\": \"kg\" is not a number",
            ),
            (
                r#"<robot name="r"><link name="a"><inertial><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link></robot>"#,
                "link \"a\" inertial: line 1, column 32 (byte 31): <inertial> has no <mass>",
            ),
            (
                r#"<robot name="r"><link name="a"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1"/></inertial></link></robot>"#,
                "link \"a\" inertial/inertia: line 1, column 59 (byte 58): <inertia> has no ixy attribute",
            ),
            (
                r#"<robot name="r"><link name="a"><visual><geometry><sphere radius="1"/><box size="1 1 1"/></geometry></visual></link></robot>"#,
                "link \"a\" visual/geometry: line 1, column 40 (byte 39): <geometry> holds 2 elements; it holds one shape",
            ),
            (
                r#"<robot name="r"><link name="a"><visual><geometry><cone radius="1"/></geometry></visual></link></robot>"#,
                "<cone> is no geometry urdf-rs knows",
            ),
            (
                r#"<robot name="r"><link name="a"><visual><origin xyz="0 0 0"/></visual></link></robot>"#,
                "link \"a\" visual: line 1, column 32 (byte 31): <visual> has no <geometry>",
            ),
            (
                r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="0" upper="1"/></joint></robot>"#,
                "joint \"j\" limit: line 1, column 116 (byte 115): <limit> has no velocity attribute (required before URDF 1.2)",
            ),
            (
                r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="ball"><parent link="a"/><child link="b"/></joint></robot>"#,
                "t.urdf: urdf: urdf-rs cannot read the file: custom: unknown variant `ball`",
            ),
        ];
    for (text, want) in cases {
        let e = error(text);
        assert!(e.contains(want), "{text}\nwanted {want:?}\nin     {e:?}");
    }
}

#[test]
fn elements_urdf_rs_ignores_are_not_checked() {
    let text = robot(&[
            link("a"),
            r#"<link name="b"><self_collision_checking><geometry><cone/></geometry></self_collision_checking></link>"#.to_string(),
            joint("j", "a", "b"),
            r#"<transmission name="t"><joint name="j"><hardwareInterface>x</hardwareInterface></joint></transmission>"#.to_string(),
            r#"<gazebo reference="a"><material>Gazebo/Red</material><origin xyz="junk"/></gazebo>"#.to_string(),
        ]);
    let robot = parse(&text);
    assert_eq!(robot.links.len(), 2);
    assert_eq!(robot.joints.len(), 1);
    assert!(robot.materials.is_empty());
}

#[test]
fn read_urdf_names_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("acrobot.urdf");
    std::fs::write(&path, ACROBOT).unwrap();
    let robot = read_urdf(&path).unwrap();
    assert_eq!(format!("{robot:?}"), format!("{:?}", parse(ACROBOT)));

    let missing = dir.path().join("missing.urdf");
    let e = read_urdf(&missing).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e:?}");
    assert!(
        e.to_string().starts_with(&missing.display().to_string()),
        "{e}"
    );

    let bad = dir.path().join("bad.urdf");
    std::fs::write(&bad, robot_with_cycle()).unwrap();
    let e = read_urdf(&bad).unwrap_err().to_string();
    assert!(
        e.starts_with(&format!("{}: joint \"j1\": ", bad.display())),
        "{e}"
    );
}
