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

fn robot_with_cycle() -> String {
    robot(&[
        link("a"),
        link("b"),
        joint("j1", "a", "b"),
        joint("j2", "b", "a"),
    ])
}

mod checks;
mod scale;
mod stretch;
mod topology;
