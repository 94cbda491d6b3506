use super::*;

/// A two-link acrobot hanging from a base fixed to the world; the material, comment and
/// `<gazebo>` element exercise what urdf-rs keeps and drops.
const ACROBOT: &str = r#"<?xml version="1.0"?>
<!-- A two-link acrobot hanging from a fixed base. -->
<robot name="acrobot">
  <material name="blue">
    <color rgba="0 0 0.8 1"/>
  </material>
  <link name="world"/>
  <link name="base">
    <visual>
      <geometry><box size="0.2 0.2 0.2"/></geometry>
    </visual>
  </link>
  <joint name="world_to_base" type="fixed">
    <parent link="world"/>
    <child link="base"/>
    <origin xyz="0 0 2" rpy="0 0 0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.5"/>
      <mass value="1"/>
      <inertia ixx="0.08395833333" ixy="0" ixz="0" iyy="0.08395833333" iyz="0" izz="0.00125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5"/>
      <geometry><cylinder radius="0.05" length="1"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.5"/>
      <geometry><cylinder radius="0.05" length="1"/></geometry>
    </collision>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1" upper="3.1" effort="0" velocity="20"/>
    <dynamics damping="0.05"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.5"/>
      <mass value="1"/>
      <inertia ixx="0.08395833333" ixy="0" ixz="0" iyy="0.08395833333" iyz="0" izz="0.00125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5"/>
      <geometry><cylinder radius="0.05" length="1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.5"/>
      <geometry><cylinder radius="0.05" length="1"/></geometry>
    </collision>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -1"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1" upper="3.1" effort="1" velocity="20"/>
  </joint>
  <gazebo reference="link1"><material>Gazebo/Blue</material></gazebo>
</robot>
"#;

/// A cart on a prismatic rail, a capsule pole on a continuous hinge.
const CARTPOLE: &str = r#"<robot name="cartpole">
  <link name="rail">
    <visual><geometry><box size="4 0.05 0.05"/></geometry></visual>
  </link>
  <link name="cart">
    <inertial>
      <mass value="1"/>
      <inertia ixx="0.004167" ixy="0" ixz="0" iyy="0.008333" iyz="0" izz="0.010833"/>
    </inertial>
    <collision><geometry><box size="0.3 0.2 0.1"/></geometry></collision>
  </link>
  <joint name="slider" type="prismatic">
    <parent link="rail"/>
    <child link="cart"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" effort="100" velocity="10"/>
  </joint>
  <link name="pole">
    <inertial>
      <origin xyz="0 0 0.5" rpy="0.1 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.00834" ixy="0.000005" ixz="0" iyy="0.00834" iyz="0" izz="0.00002"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5"/>
      <geometry><capsule radius="0.02" length="1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 1"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="hinge" type="continuous">
    <parent link="cart"/>
    <child link="pole"/>
    <origin xyz="0 0 0.05"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>
"#;

/// A hand drawn by meshes, one with a scale and one without.
const MESH_ARM: &str = r#"<robot name="arm">
  <link name="base"/>
  <link name="hand">
    <inertial>
      <mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://arm/meshes/hand.stl" scale="0.001 0.001 0.001"/></geometry>
    </visual>
    <collision name="hand_hull">
      <origin xyz="0 0 0.02"/>
      <geometry><mesh filename="meshes/hand_collision.stl"/></geometry>
    </collision>
  </link>
  <joint name="wrist" type="fixed">
    <parent link="base"/>
    <child link="hand"/>
  </joint>
</robot>
"#;

/// A branching tree whose joints are listed out of tree order.
const WALKER: &str = r#"<robot name="walker">
  <link name="torso"><visual><geometry><box size="0.3 0.2 0.5"/></geometry></visual></link>
  <link name="left_thigh"/>
  <link name="left_shin"/>
  <link name="right_thigh"/>
  <link name="right_shin"/>
  <link name="head"/>
  <joint name="right_knee" type="continuous">
    <parent link="right_thigh"/><child link="right_shin"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="left_hip" type="continuous">
    <parent link="torso"/><child link="left_thigh"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="right_hip" type="continuous">
    <parent link="torso"/><child link="right_thigh"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="left_knee" type="continuous">
    <parent link="left_thigh"/><child link="left_shin"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="neck" type="fixed">
    <parent link="torso"/><child link="head"/>
  </joint>
</robot>
"#;

/// URDF 1.2 (unbounded limits), textures, named visuals and collisions, escaped names.
const TEXTURED: &str = r#"<robot name="textured &amp; odd" version="1.2">
  <material name="wood"><texture filename="wood &amp; grain.png"/></material>
  <link name="base">
    <visual name="skin">
      <geometry><sphere radius="0.1"/></geometry>
      <material name="painted"><color rgba="1 0 0 1"/><texture filename="paint.png"/></material>
    </visual>
  </link>
  <link name="arm &lt;1&gt;">
    <inertial>
      <origin xyz="0.00000000000000000001 0.1 123456789.123456789"/>
      <mass value="0.30000000000000004"/>
      <inertia ixx="1e-3" ixy="-1e-5" ixz="2e-5" iyy="1.5e-3" iyz="0" izz="2e-3"/>
    </inertial>
    <collision name="c"><geometry><box size="0.1 0.1 1"/></geometry></collision>
  </link>
  <joint name="j" type="revolute">
    <parent link="base"/>
    <child link="arm &lt;1&gt;"/>
    <axis xyz="0 0 1"/>
    <limit velocity="2"/>
    <mimic joint="j" multiplier="1"/>
  </joint>
</robot>
"#;

fn parse(text: &str) -> Robot {
    parse_urdf("t.urdf", text).unwrap()
}

fn error(text: &str) -> String {
    parse_urdf("t.urdf", text).unwrap_err().to_string()
}

fn find_link<'a>(robot: &'a Robot, name: &str) -> &'a Link {
    robot.links.iter().find(|l| l.name == name).unwrap()
}

fn find_joint<'a>(robot: &'a Robot, name: &str) -> &'a Joint {
    robot.joints.iter().find(|j| j.name == name).unwrap()
}

fn names(joints: &[&Joint]) -> Vec<String> {
    joints.iter().map(|j| j.name.clone()).collect()
}

/// A link with a valid inertial and a box.
fn link(name: &str) -> String {
    format!(
        r#"<link name="{name}"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial><visual><geometry><box size="1 1 1"/></geometry></visual></link>"#
    )
}

fn joint(name: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="continuous"><parent link="{parent}"/><child link="{child}"/><axis xyz="0 0 1"/></joint>"#
    )
}

fn robot(parts: &[String]) -> String {
    format!("<robot name=\"r\">{}</robot>", parts.concat())
}

/// A one-link robot whose link has this inertial body.
fn inertial(mass: &str, inertia: &str) -> String {
    format!(
        r#"<robot name="r"><link name="a"><inertial><mass value="{mass}"/><inertia {inertia}/></inertial></link></robot>"#
    )
}

/// Every number of the links and joints, a mesh without scale counted as scale 1.
fn numbers(robot: &Robot) -> Vec<f64> {
    fn pose(out: &mut Vec<f64>, pose: &Pose) {
        out.extend(pose.xyz.0);
        out.extend(pose.rpy.0);
    }
    fn geometry(out: &mut Vec<f64>, geometry: &Geometry) {
        match geometry {
            Geometry::Box { size } => out.extend(size.0),
            Geometry::Cylinder { radius, length } | Geometry::Capsule { radius, length } => {
                out.extend([*radius, *length])
            }
            Geometry::Sphere { radius } => out.push(*radius),
            Geometry::Mesh { scale, .. } => out.extend(scale.map_or([1.0; 3], |s| s.0)),
        }
    }
    let mut out = Vec::new();
    for link in &robot.links {
        let i = &link.inertial;
        pose(&mut out, &i.origin);
        out.push(i.mass.value);
        let t = &i.inertia;
        out.extend([t.ixx, t.iyy, t.izz, t.ixy, t.ixz, t.iyz]);
        for v in &link.visual {
            pose(&mut out, &v.origin);
            geometry(&mut out, &v.geometry);
        }
        for c in &link.collision {
            pose(&mut out, &c.origin);
            geometry(&mut out, &c.geometry);
        }
    }
    for joint in &robot.joints {
        pose(&mut out, &joint.origin);
        out.extend(joint.axis.xyz.0);
        let l = &joint.limit;
        out.extend([l.lower, l.upper, l.effort, l.velocity]);
    }
    out
}

#[test]
fn the_acrobot_reads_as_written() {
    let robot = parse(ACROBOT);
    assert_eq!(robot.name, "acrobot");
    let links: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    assert_eq!(links, ["world", "base", "link1", "link2"]);
    let link1 = find_link(&robot, "link1");
    assert_eq!(link1.inertial.mass.value, 1.0);
    assert_eq!(link1.inertial.origin.xyz.0, [0.0, 0.0, -0.5]);
    assert!(matches!(
        link1.visual[0].geometry,
        Geometry::Cylinder { radius, length } if radius == 0.05 && length == 1.0
    ));
    // No <inertial> reads as all zeros.
    assert!(is_absent(&find_link(&robot, "base").inertial));
    let elbow = find_joint(&robot, "elbow");
    assert_eq!(elbow.joint_type, JointType::Revolute);
    assert_eq!(elbow.origin.xyz.0, [0.0, 0.0, -1.0]);
    assert_eq!((elbow.limit.lower, elbow.limit.upper), (-3.1, 3.1));
    assert_eq!(robot.materials.len(), 1);
    check_geometry_supported("t.urdf", &robot).unwrap();
}

#[test]
fn write_then_read_gives_the_same_robot() {
    let mut scaled = parse(CARTPOLE);
    scale_links("c.urdf", &mut scaled, &["cart", "pole"], 1.3).unwrap();
    let robots = [
        ("acrobot", parse(ACROBOT)),
        ("cartpole", parse(CARTPOLE)),
        ("arm", parse(MESH_ARM)),
        ("walker", parse(WALKER)),
        ("textured", parse(TEXTURED)),
        ("scaled cartpole", scaled),
    ];
    for (name, robot) in &robots {
        let text = write_urdf(robot).unwrap();
        let back = parse_urdf(name, &text).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"));
        // urdf-rs's types have no PartialEq; Debug shows every field (f64s exactly).
        assert_eq!(format!("{back:?}"), format!("{robot:?}"), "{name}\n{text}");
        assert_eq!(write_urdf(&back).unwrap(), text, "{name}");
        // urdf-rs alone reads the same from it.
        let plain = urdf_rs::read_from_string(&text).unwrap();
        assert_eq!(format!("{plain:?}"), format!("{robot:?}"), "{name}");
    }
}

#[test]
fn writing_leaves_out_urdf_rs_placeholders_and_keeps_textures() {
    let robot = parse(ACROBOT);
    // What urdf-rs alone writes: an inertial of mass 0 for links that had none, a limit of
    // zeros for the fixed joint.
    let raw = urdf_rs::write_to_string(&robot).unwrap();
    assert_eq!(raw.matches("<mass value=\"0\"/>").count(), 2, "{raw}");
    let text = write_urdf(&robot).unwrap();
    assert!(
        text.starts_with("<?xml version=\"1.0\"?>\n<robot name=\"acrobot\">"),
        "{text}"
    );
    assert!(!text.contains("<mass value=\"0\"/>"), "{text}");
    assert!(text.contains("\n  <link name=\"world\"/>\n"), "{text}");
    assert_eq!(text.matches("<inertial>").count(), 2, "{text}");
    assert_eq!(text.matches("<limit ").count(), 2, "{text}");
    assert!(!text.contains("gazebo"), "{text}");
    let cartpole = write_urdf(&parse(CARTPOLE)).unwrap();
    // The continuous hinge had no limit and gets none.
    assert_eq!(cartpole.matches("<limit ").count(), 1, "{cartpole}");

    let textured = parse(TEXTURED);
    let e = urdf_rs::write_to_string(&textured).unwrap_err().to_string();
    assert!(e.contains("Texture"), "{e}");
    let text = write_urdf(&textured).unwrap();
    assert!(
        text.contains("<texture filename=\"wood &amp; grain.png\"/>"),
        "{text}"
    );
    assert!(text.contains("<texture filename=\"paint.png\"/>"), "{text}");
    // URDF 1.2 limits left unbounded are left out.
    assert!(text.contains("<limit velocity=\"2\"/>"), "{text}");
    let back = parse(&text);
    assert_eq!(
        back.materials[0].texture.as_ref().unwrap().filename,
        "wood & grain.png"
    );
    let skin = &back.links[0].visual[0];
    assert_eq!(skin.name.as_deref(), Some("skin"));
    let painted = skin.material.as_ref().unwrap();
    assert_eq!(painted.texture.as_ref().unwrap().filename, "paint.png");
    assert_eq!(painted.color.as_ref().unwrap().rgba.0, [1.0, 0.0, 0.0, 1.0]);
}

#[test]
fn topology_of_a_chain_and_a_tree() {
    let acrobot = parse(ACROBOT);
    assert_eq!(root_link(&acrobot), "world");
    assert_eq!(joint_order(&acrobot), [0, 1, 2]);
    assert_eq!(names(&actuated_joints(&acrobot)), ["shoulder", "elbow"]);
    assert_eq!(names(&children_of(&acrobot, "link1")), ["elbow"]);
    assert!(children_of(&acrobot, "link2").is_empty());
    assert!(children_of(&acrobot, "nowhere").is_empty());

    let cartpole = parse(CARTPOLE);
    assert_eq!(root_link(&cartpole), "rail");
    assert_eq!(names(&actuated_joints(&cartpole)), ["slider", "hinge"]);
    assert_eq!(cartpole.joints[0].joint_type, JointType::Prismatic);

    let walker = parse(WALKER);
    assert_eq!(root_link(&walker), "torso");
    let order: Vec<&str> = joint_order(&walker)
        .into_iter()
        .map(|j| walker.joints[j].name.as_str())
        .collect();
    assert_eq!(
        order,
        ["left_hip", "left_knee", "right_hip", "right_knee", "neck"]
    );
    assert_eq!(
        names(&actuated_joints(&walker)),
        ["left_hip", "left_knee", "right_hip", "right_knee"]
    );
    assert_eq!(
        names(&children_of(&walker, "torso")),
        ["left_hip", "right_hip", "neck"]
    );
    // Parents before children, for every joint.
    let order = joint_order(&walker);
    for (k, &j) in order.iter().enumerate() {
        let parent = &walker.joints[j].parent.link;
        if let Some(into) = walker.joints.iter().position(|i| &i.child.link == parent) {
            assert!(order[..k].contains(&into));
        }
    }
}

#[test]
fn a_missing_parent_or_child_link_is_named() {
    let text = robot(&[
        link("a"),
        link("b"),
        link("c"),
        joint("j1", "a", "b"),
        joint("j2", "ghost", "c"),
    ]);
    assert_eq!(
        error(&text),
        "t.urdf: joint \"j2\" parent: no link named \"ghost\"; known: a, b, c"
    );
    let text = robot(&[
        link("a"),
        link("b"),
        joint("j1", "a", "b"),
        joint("j2", "b", "c"),
    ]);
    assert_eq!(
        error(&text),
        "t.urdf: joint \"j2\" child: no link named \"c\"; known: a, b"
    );
}

#[test]
fn a_joint_cycle_is_named() {
    // Two links, each the child of the other: no root, a cycle.
    let text = robot(&[
        link("a"),
        link("b"),
        joint("j1", "a", "b"),
        joint("j2", "b", "a"),
    ]);
    assert_eq!(
        error(&text),
        "t.urdf: joint \"j1\": the joints form a cycle: \"j1\" (a -> b), \"j2\" (b -> a)"
    );
    // A loop apart from a proper root.
    let text = robot(&[
        link("root"),
        link("a"),
        link("b"),
        link("c"),
        joint("k", "c", "a"),
        joint("i", "a", "b"),
        joint("h", "b", "c"),
    ]);
    let e = error(&text);
    assert!(
        e.starts_with("t.urdf: joint \"k\": the joints form a cycle: "),
        "{e}"
    );
    assert!(
        e.ends_with("\"k\" (c -> a), \"i\" (a -> b), \"h\" (b -> c)"),
        "{e}"
    );
    // A joint from a link to itself.
    let text = robot(&[
        link("a"),
        link("b"),
        joint("j", "a", "b"),
        joint("self", "b", "b"),
    ]);
    let e = error(&text);
    assert!(
        e.contains("link \"b\": the link is the child of two joints"),
        "{e}"
    );
    let text = robot(&[link("a"), link("b"), joint("self", "b", "b")]);
    assert_eq!(
        error(&text),
        "t.urdf: joint \"self\": the joints form a cycle: \"self\" (b -> b)"
    );
}

#[test]
fn a_link_with_two_parents_or_two_roots_is_an_error() {
    let text = robot(&[
        link("a"),
        link("b"),
        link("c"),
        joint("j1", "a", "c"),
        joint("j2", "b", "c"),
    ]);
    assert_eq!(
        error(&text),
        "t.urdf: link \"c\": the link is the child of two joints, \"j1\" and \"j2\"; a \
             link has at most one parent joint"
    );
    let text = robot(&[link("a"), link("b"), link("c"), joint("j", "a", "b")]);
    let e = error(&text);
    assert!(
        e.starts_with("t.urdf: link \"c\": the robot has 2 root links"),
        "{e}"
    );
    assert!(e.contains("\"a\", \"c\""), "{e}");
    assert_eq!(
        error("<robot name=\"r\"/>"),
        "t.urdf: robot: the robot has no links"
    );
}

#[test]
fn names_must_be_unique() {
    let text = robot(&[link("a"), link("b"), link("a")]);
    assert_eq!(
        error(&text),
        "t.urdf: link \"a\": link name \"a\" appears 2 times"
    );
    let text = robot(&[
        link("a"),
        link("b"),
        link("c"),
        joint("j", "a", "b"),
        joint("j", "a", "c"),
    ]);
    assert_eq!(
        error(&text),
        "t.urdf: joint \"j\": joint name \"j\" appears 2 times"
    );
}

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

fn robot_with_cycle() -> String {
    robot(&[
        link("a"),
        link("b"),
        joint("j1", "a", "b"),
        joint("j2", "b", "a"),
    ])
}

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
