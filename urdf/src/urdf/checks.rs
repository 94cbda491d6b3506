//! The checks of a parsed robot that urdf-rs does not make: the tree, inertials, poses,
//! geometry and joint limits, with errors that name the link or joint.

use super::*;

/// [`validate`], with `has_inertial` telling which links have an `<inertial>` to check.
pub(super) fn check(
    source_name: &str,
    robot: &Robot,
    has_inertial: impl Fn(&Link) -> bool,
) -> Result<()> {
    check_tree(source_name, robot)?;
    check_parts(source_name, robot, has_inertial)
}

/// [`validate_tree`]: names non-empty and unique, every joint's links present, one parent
/// joint per link, no cycle, one root.
pub(super) fn check_tree(source_name: &str, robot: &Robot) -> Result<()> {
    let bad = |field: String, message: String| fail(source_name, field, message);
    if robot.links.is_empty() {
        return bad("robot".into(), "the robot has no links".into());
    }

    // Names.
    let mut link_index: HashMap<&str, usize> = HashMap::new();
    for (i, link) in robot.links.iter().enumerate() {
        if link.name.is_empty() {
            return bad(
                format!("link #{}", i + 1),
                "the link's name is empty".into(),
            );
        }
        if link_index.insert(&link.name, i).is_some() {
            let count = robot.links.iter().filter(|l| l.name == link.name).count();
            return bad(
                format!("link {:?}", link.name),
                format!("link name {:?} appears {count} times", link.name),
            );
        }
    }
    let mut joint_names: HashSet<&str> = HashSet::new();
    for (j, joint) in robot.joints.iter().enumerate() {
        if joint.name.is_empty() {
            return bad(
                format!("joint #{}", j + 1),
                "the joint's name is empty".into(),
            );
        }
        if !joint_names.insert(&joint.name) {
            let count = robot.joints.iter().filter(|k| k.name == joint.name).count();
            return bad(
                format!("joint {:?}", joint.name),
                format!("joint name {:?} appears {count} times", joint.name),
            );
        }
    }

    // The tree: parents and children exist, one parent joint per link, no cycle, one root.
    let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
    let mut parent_link: Vec<usize> = Vec::with_capacity(robot.joints.len());
    for (j, joint) in robot.joints.iter().enumerate() {
        let find = |end: &str, link: &str| match link_index.get(link) {
            Some(&i) => Ok(i),
            None => fail(
                source_name,
                format!("joint {:?} {end}", joint.name),
                format!("no link named {link:?}; {}", known_links(robot)),
            ),
        };
        let parent = find("parent", &joint.parent.link)?;
        let child = find("child", &joint.child.link)?;
        if let Some(first) = parent_joint[child] {
            return bad(
                format!("link {:?}", joint.child.link),
                format!(
                    "the link is the child of two joints, {:?} and {:?}; a link has at most \
                     one parent joint",
                    robot.joints[first].name, joint.name
                ),
            );
        }
        parent_joint[child] = Some(j);
        parent_link.push(parent);
    }
    // With one parent per link, walking up from any link reaches a root or runs into a cycle.
    let mut done = vec![false; robot.links.len()];
    let mut on_path = vec![false; robot.links.len()];
    for start in 0..robot.links.len() {
        let mut path = Vec::new();
        let mut at = start;
        while !done[at] {
            if on_path[at] {
                let from = path.iter().position(|&l| l == at).expect("on the path");
                return Err(cycle_error(
                    source_name,
                    robot,
                    &path[from..],
                    &parent_joint,
                ));
            }
            on_path[at] = true;
            path.push(at);
            match parent_joint[at] {
                Some(j) => at = parent_link[j],
                None => break,
            }
        }
        for l in path {
            on_path[l] = false;
            done[l] = true;
        }
    }
    let roots: Vec<&str> = robot
        .links
        .iter()
        .zip(&parent_joint)
        .filter(|(_, parent)| parent.is_none())
        .map(|(link, _)| link.name.as_str())
        .collect();
    if roots.len() > 1 {
        return bad(
            format!("link {:?}", roots[1]),
            format!(
                "the robot has {} root links (no joint's child): {}; a URDF is one tree \
                 with one root",
                roots.len(),
                quoted(&roots)
            ),
        );
    }
    Ok(())
}

/// The rest of [`validate`]: inertials, origins, geometries and joint limits.
fn check_parts(
    source_name: &str,
    robot: &Robot,
    has_inertial: impl Fn(&Link) -> bool,
) -> Result<()> {
    let bad = |field: String, message: String| fail(source_name, field, message);
    // Links: inertials, origins, geometries.
    for link in &robot.links {
        let field = format!("link {:?}", link.name);
        if has_inertial(link) {
            let inertial = &link.inertial;
            let mass = inertial.mass.value;
            if !(mass.is_finite() && mass > 0.0) {
                return bad(
                    format!("{field} mass"),
                    format!("mass {mass} must be finite and > 0"),
                );
            }
            if let Some(message) = inertia_problem(&inertial.inertia) {
                return bad(format!("{field} inertia"), message);
            }
            if let Some(message) = pose_problem(&inertial.origin) {
                return bad(format!("{field} inertial origin"), message);
            }
        }
        let visuals = link.visual.iter().enumerate().map(|(i, v)| {
            (
                shape_field(link, "visual", i, &v.name),
                &v.origin,
                &v.geometry,
            )
        });
        let collisions = link.collision.iter().enumerate().map(|(i, c)| {
            (
                shape_field(link, "collision", i, &c.name),
                &c.origin,
                &c.geometry,
            )
        });
        for (field, origin, geometry) in visuals.chain(collisions) {
            if let Some(message) = pose_problem(origin) {
                return bad(format!("{field} origin"), message);
            }
            if let Some(message) = geometry_problem(geometry) {
                return bad(format!("{field} geometry"), message);
            }
        }
    }

    // Joints: origins, axes, limits.
    for joint in &robot.joints {
        let field = format!("joint {:?}", joint.name);
        if let Some(message) = pose_problem(&joint.origin) {
            return bad(format!("{field} origin"), message);
        }
        let has_axis = matches!(
            joint.joint_type,
            JointType::Revolute | JointType::Continuous | JointType::Prismatic | JointType::Planar
        );
        let axis = joint.axis.xyz.0;
        if has_axis && !(axis.iter().all(|a| a.is_finite()) && axis.iter().any(|&a| a != 0.0)) {
            return bad(
                format!("{field} axis"),
                format!(
                    "axis {} {} {} must be finite and non-zero",
                    axis[0], axis[1], axis[2]
                ),
            );
        }
        let limit = &joint.limit;
        let values = [
            limit.lower,
            limit.upper,
            limit.effort,
            limit.velocity,
            limit.acceleration,
            limit.deceleration,
            limit.jerk,
        ];
        if values.iter().any(|v| v.is_nan()) {
            return bad(format!("{field} limit"), "a limit is NaN".into());
        }
        // urdf-rs writes a non-finite limit as absent, which only URDF 1.2 reads back as
        // unbounded.
        if !is_version_1_2(robot) {
            let named = [
                ("lower", limit.lower),
                ("upper", limit.upper),
                ("effort", limit.effort),
                ("velocity", limit.velocity),
            ];
            if let Some((name, value)) = named.iter().find(|(_, v)| !v.is_finite()) {
                return bad(
                    format!("{field} limit {name}"),
                    format!(
                        "{name} {value} is not finite; before URDF 1.2 every limit is a number \
                         (URDF 1.2 leaves an unbounded one out)"
                    ),
                );
            }
        }
        // URDF's effort and velocity are magnitudes: the bound is ±effort.
        for (name, value) in [("effort", limit.effort), ("velocity", limit.velocity)] {
            if value < 0.0 {
                return bad(
                    format!("{field} limit {name}"),
                    format!("{name} {value} is negative; URDF gives the magnitude of the bound"),
                );
            }
        }
        if matches!(joint.joint_type, JointType::Revolute | JointType::Prismatic) {
            if *limit == JointLimit::default() {
                return bad(
                    format!("{field} limit"),
                    format!(
                        "a {} joint needs a <limit> (lower, upper, effort, velocity); urdf-rs \
                         reads a missing one as all zeros, which locks the joint",
                        joint_type_name(&joint.joint_type)
                    ),
                );
            }
            if limit.lower > limit.upper {
                return bad(
                    format!("{field} limit"),
                    format!("lower {} is above upper {}", limit.lower, limit.upper),
                );
            }
        }
    }
    Ok(())
}

pub(super) fn fail<T>(source_name: &str, field: String, message: String) -> Result<T> {
    Err(Error::invalid(source_name, field, message))
}

pub(super) fn cycle_error(
    source_name: &str,
    robot: &Robot,
    cycle: &[usize],
    parent_joint: &[Option<usize>],
) -> Error {
    // `cycle` runs from child to parent; list the joints from parent to child.
    let mut joints: Vec<usize> = cycle
        .iter()
        .rev()
        .map(|&l| parent_joint[l].expect("a link on a cycle has a parent joint"))
        .collect();
    let first = (0..joints.len())
        .min_by_key(|&k| joints[k])
        .expect("a cycle has a joint");
    joints.rotate_left(first);
    let shown: Vec<String> = joints
        .iter()
        .map(|&j| {
            let joint = &robot.joints[j];
            format!(
                "{:?} ({} -> {})",
                joint.name, joint.parent.link, joint.child.link
            )
        })
        .collect();
    Error::invalid(
        source_name,
        format!("joint {:?}", robot.joints[joints[0]].name),
        format!("the joints form a cycle: {}", shown.join(", ")),
    )
}

/// What is wrong with an inertia tensor, if anything.
pub(super) fn inertia_problem(i: &Inertia) -> Option<String> {
    let shown = || {
        format!(
            "inertia ixx {} iyy {} izz {} ixy {} ixz {} iyz {}",
            i.ixx, i.iyy, i.izz, i.ixy, i.ixz, i.iyz
        )
    };
    let values = [i.ixx, i.iyy, i.izz, i.ixy, i.ixz, i.iyz];
    if values.iter().any(|v| !v.is_finite()) {
        return Some(format!("{} has a value that is not finite", shown()));
    }
    // Cholesky factorisation of [[ixx ixy ixz] [ixy iyy iyz] [ixz iyz izz]]. The values are
    // finite; an overflow on the way makes a pivot -inf or NaN, which fails its test.
    let positive_definite = (|| {
        if i.ixx <= 0.0 {
            return false;
        }
        let l11 = i.ixx.sqrt();
        let (l21, l31) = (i.ixy / l11, i.ixz / l11);
        let d2 = i.iyy - l21 * l21;
        if d2 <= 0.0 {
            return false;
        }
        let l32 = (i.iyz - l31 * l21) / d2.sqrt();
        i.izz - l31 * l31 - l32 * l32 > 0.0
    })();
    if !positive_definite {
        return Some(format!("{} is not positive definite", shown()));
    }
    // The principal moments satisfy the triangle inequality exactly when the second-moment
    // tensor S = trace(I)/2 * E - I (the integral of r r^T dm) is positive semidefinite, that
    // is, when all its principal minors are >= 0 (here: up to rounding, 1e-9 of the trace).
    let t = i.ixx + i.iyy + i.izz;
    let tol = 1e-9 * t;
    let (a, b, c) = (
        (i.iyy + i.izz - i.ixx) / 2.0,
        (i.ixx + i.izz - i.iyy) / 2.0,
        (i.ixx + i.iyy - i.izz) / 2.0,
    );
    let minors_ok = a >= -tol
        && b >= -tol
        && c >= -tol
        && a * b - i.ixy * i.ixy >= -tol * t
        && a * c - i.ixz * i.ixz >= -tol * t
        && b * c - i.iyz * i.iyz >= -tol * t
        && a * b * c
            - a * i.iyz * i.iyz
            - b * i.ixz * i.ixz
            - c * i.ixy * i.ixy
            - 2.0 * i.ixy * i.ixz * i.iyz
            >= -tol * t * t;
    if !minors_ok {
        return Some(format!(
            "{} is not physical: its principal moments break the triangle inequality (none may \
             exceed the sum of the other two)",
            shown()
        ));
    }
    None
}

pub(super) fn pose_problem(pose: &Pose) -> Option<String> {
    let (xyz, rpy) = (pose.xyz.0, pose.rpy.0);
    if xyz.iter().chain(&rpy).all(|v| v.is_finite()) {
        return None;
    }
    Some(format!(
        "xyz {} {} {} rpy {} {} {} must be finite",
        xyz[0], xyz[1], xyz[2], rpy[0], rpy[1], rpy[2]
    ))
}

pub(super) fn geometry_problem(geometry: &Geometry) -> Option<String> {
    let positive = |what: &str, values: &[f64]| {
        if values.iter().all(|v| v.is_finite() && *v > 0.0) {
            return None;
        }
        let shown: Vec<String> = values.iter().map(f64::to_string).collect();
        Some(format!("{what} {} must be finite and > 0", shown.join(" ")))
    };
    match geometry {
        Geometry::Box { size } => positive("box size", &size.0),
        Geometry::Cylinder { radius, length } => positive("cylinder radius", &[*radius])
            .or_else(|| positive("cylinder length", &[*length])),
        Geometry::Capsule { radius, length } => positive("capsule radius", &[*radius])
            .or_else(|| positive("capsule length", &[*length])),
        Geometry::Sphere { radius } => positive("sphere radius", &[*radius]),
        Geometry::Mesh { scale: None, .. } => None,
        Geometry::Mesh {
            scale: Some(scale), ..
        } => {
            if scale.iter().all(|v| v.is_finite() && *v != 0.0) {
                None
            } else {
                Some(format!(
                    "mesh scale {} {} {} must be finite and non-zero",
                    scale[0], scale[1], scale[2]
                ))
            }
        }
    }
}

pub(super) fn joint_type_name(joint_type: &JointType) -> &'static str {
    match joint_type {
        JointType::Revolute => "revolute",
        JointType::Continuous => "continuous",
        JointType::Prismatic => "prismatic",
        JointType::Fixed => "fixed",
        JointType::Floating => "floating",
        JointType::Planar => "planar",
        JointType::Spherical => "spherical",
    }
}

/// `link "a" visual "name"`, or `link "a" collision #2` for an unnamed one (1-based).
pub(super) fn shape_field(link: &Link, kind: &str, index: usize, name: &Option<String>) -> String {
    match name {
        Some(name) => format!("link {:?} {kind} {name:?}", link.name),
        None => format!("link {:?} {kind} #{}", link.name, index + 1),
    }
}

pub(super) fn links_field(links: &[&str]) -> String {
    match links {
        [] => "links (none)".into(),
        [one] => format!("link {one:?}"),
        many => format!("links {}", quoted(many)),
    }
}

pub(super) fn quoted(names: &[&str]) -> String {
    let quoted: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
    quoted.join(", ")
}

pub(super) fn known_links(robot: &Robot) -> String {
    const SHOWN: usize = 12;
    let names: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    if names.is_empty() {
        return "the robot has no links".into();
    }
    let mut text = format!("known: {}", names[..names.len().min(SHOWN)].join(", "));
    if names.len() > SHOWN {
        write!(text, ", ... ({} more)", names.len() - SHOWN).expect("String write");
    }
    text
}
