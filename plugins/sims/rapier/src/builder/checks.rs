//! The checks and orderings `RapierSimulator::from_urdf` starts with: the link tree, the
//! inertials, the state order and the control bounds and joint springs of the options.

use super::*;

/// The checked link tree (`mpcfolio_urdf::validate_tree`), with its indices.
pub(super) struct LinkTree<'a> {
    pub link_index: HashMap<&'a str, usize>,
    pub joint_names: HashMap<&'a str, usize>,
    /// The joints out of each link.
    pub children: Vec<Vec<usize>>,
    pub root: usize,
    /// `mpcfolio_urdf::joint_order`: depth-first from the root.
    pub order: Vec<usize>,
}

/// The link tree, checked and ordered (depth-first) as every URDF user of ours does, and the
/// joint types and origins this simulator supports.
pub(super) fn link_tree<'a>(source: &str, robot: &'a urdf_rs::Robot) -> Result<LinkTree<'a>> {
    mpcfolio_urdf::validate_tree(source, robot)?;
    let link_index: HashMap<&str, usize> = robot
        .links
        .iter()
        .enumerate()
        .map(|(i, link)| (link.name.as_str(), i))
        .collect();
    let joint_names: HashMap<&str, usize> = robot
        .joints
        .iter()
        .enumerate()
        .map(|(j, joint)| (joint.name.as_str(), j))
        .collect();
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
    for (j, joint) in robot.joints.iter().enumerate() {
        let field = || format!("joint `{}`", joint.name);
        children[link_index[joint.parent.link.as_str()]].push(j);
        match joint.joint_type {
            urdf_rs::JointType::Revolute
            | urdf_rs::JointType::Continuous
            | urdf_rs::JointType::Prismatic
            | urdf_rs::JointType::Fixed => {}
            ref other => {
                return Err(Error::invalid(
                    source,
                    field(),
                    format!(
                        "{other:?} joints are not supported (revolute, continuous, prismatic \
                         and fixed are)"
                    ),
                ))
            }
        }
        if !finite3(joint.origin.xyz.0) || !finite3(joint.origin.rpy.0) {
            return Err(Error::invalid(source, field(), "non-finite origin"));
        }
    }
    let root = link_index[mpcfolio_urdf::root_link(robot)];
    Ok(LinkTree {
        link_index,
        joint_names,
        children,
        root,
        // Joints from the root to the leaves (a parent's joint before its children's).
        order: mpcfolio_urdf::joint_order(robot),
    })
}

/// Each link's mass and the mass of its subtree (a moving joint must carry some), with the
/// inertials checked: finite, mass ≥ 0, a positive semi-definite tensor.
pub(super) fn link_masses(
    source: &str,
    robot: &urdf_rs::Robot,
    tree: &LinkTree,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let mut masses = vec![0.0; robot.links.len()];
    for (l, link) in robot.links.iter().enumerate() {
        let field = || format!("link `{}` <inertial>", link.name);
        let inertial = &link.inertial;
        let m = inertial.mass.value;
        if !(m.is_finite() && m >= 0.0) {
            return Err(Error::invalid(
                source,
                field(),
                format!("mass must be a finite number >= 0, got {m}"),
            ));
        }
        let i = inertia_matrix(&inertial.inertia);
        if !i.iter().all(|v| v.is_finite())
            || !finite3(inertial.origin.xyz.0)
            || !finite3(inertial.origin.rpy.0)
        {
            return Err(Error::invalid(
                source,
                field(),
                "non-finite inertia or origin",
            ));
        }
        if !is_psd(&i) {
            return Err(Error::invalid(
                source,
                field(),
                "the inertia tensor is not positive semi-definite",
            ));
        }
        masses[l] = m;
    }
    // Mass carried by each link's subtree: a moving joint must carry some.
    let mut subtree = masses.clone();
    for &j in tree.order.iter().rev() {
        let joint = &robot.joints[j];
        let child = tree.link_index[joint.child.link.as_str()];
        let parent = tree.link_index[joint.parent.link.as_str()];
        subtree[parent] += subtree[child];
    }
    Ok((masses, subtree))
}

fn moving_names(robot: &urdf_rs::Robot, moving: &[usize]) -> String {
    moving
        .iter()
        .map(|&j| robot.joints[j].name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The moving joints (file order) and the state order (the controls first, in their order,
/// then the other moving joints), each checked: it moves some mass, has a finite non-zero axis
/// and a damping ≥ 0; a floating root must carry mass.
pub(super) fn state_order(
    source: &str,
    robot: &urdf_rs::Robot,
    tree: &LinkTree,
    options: &RapierOptions,
    masses: &[f64],
    subtree: &[f64],
) -> Result<(Vec<usize>, Vec<usize>)> {
    let moving: Vec<usize> = (0..robot.joints.len())
        .filter(|&j| robot.joints[j].joint_type != urdf_rs::JointType::Fixed)
        .collect();
    let mut state_order: Vec<usize> = Vec::with_capacity(moving.len());
    for control in &options.controls {
        let j = tree
            .joint_names
            .get(control.as_str())
            .copied()
            .filter(|j| moving.contains(j))
            .ok_or_else(|| {
                Error::invalid(
                    source,
                    format!("control `{control}`"),
                    format!(
                        "not a moving (non-fixed) joint of the robot; its moving joints: {}",
                        moving_names(robot, &moving)
                    ),
                )
            })?;
        if state_order.contains(&j) {
            return Err(Error::invalid(
                source,
                format!("control `{control}`"),
                "appears twice",
            ));
        }
        state_order.push(j);
    }
    let others: Vec<usize> = moving
        .iter()
        .copied()
        .filter(|j| !state_order.contains(j))
        .collect();
    state_order.extend(others);
    let floating = options.floating_base;
    if state_order.is_empty() && !floating {
        return Err(Error::invalid(
            source,
            "robot",
            "has no moving joints (revolute, continuous or prismatic) and no floating base",
        ));
    }
    if floating {
        // The free root must carry mass: its own, or that of links welded to it.
        let mut welded = masses[tree.root];
        let mut stack = vec![tree.root];
        while let Some(l) = stack.pop() {
            for &j in &tree.children[l] {
                if robot.joints[j].joint_type == urdf_rs::JointType::Fixed {
                    let child = tree.link_index[robot.joints[j].child.link.as_str()];
                    welded += masses[child];
                    stack.push(child);
                }
            }
        }
        if welded <= 0.0 {
            return Err(Error::invalid(
                source,
                format!("root link `{}` <inertial>", robot.links[tree.root].name),
                "a floating base needs mass on its root link (or on links fixed to it)",
            ));
        }
    }
    for &j in &state_order {
        let joint = &robot.joints[j];
        let child = tree.link_index[joint.child.link.as_str()];
        if subtree[child] <= 0.0 {
            return Err(Error::invalid(
                source,
                format!("joint `{}`", joint.name),
                format!(
                    "moves link `{}` and its descendants, which have no mass",
                    joint.child.link
                ),
            ));
        }
        let axis = joint.axis.xyz.0;
        if !finite3(axis) || axis.iter().all(|&a| a == 0.0) {
            return Err(Error::invalid(
                source,
                format!("joint `{}` <axis>", joint.name),
                format!("must be a finite non-zero vector, got {axis:?}"),
            ));
        }
        if let Some(d) = &joint.dynamics {
            if !(d.damping.is_finite() && d.damping >= 0.0) {
                return Err(Error::invalid(
                    source,
                    format!("joint `{}` <dynamics damping>", joint.name),
                    format!("must be a finite number >= 0, got {}", d.damping),
                ));
            }
        }
    }
    Ok((moving, state_order))
}

/// The controls' bounds: the options' own, or each control joint's effort limit.
pub(super) fn control_bounds(
    name: &str,
    source: &str,
    robot: &urdf_rs::Robot,
    options: &RapierOptions,
    state_order: &[usize],
) -> Result<Vec<(f64, f64)>> {
    Ok(match &options.control_bounds {
        Some(bounds) => {
            if bounds.len() != options.controls.len() {
                return Err(Error::invalid(
                    name,
                    "control_bounds",
                    format!(
                        "{} bounds for {} controls",
                        bounds.len(),
                        options.controls.len()
                    ),
                ));
            }
            for (control, &(lo, hi)) in options.controls.iter().zip(bounds) {
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(Error::invalid(
                        name,
                        format!("control_bounds of `{control}`"),
                        format!("need finite lower <= upper, got ({lo}, {hi})"),
                    ));
                }
            }
            bounds.clone()
        }
        None => state_order[..options.controls.len()]
            .iter()
            .map(|&j| {
                let joint = &robot.joints[j];
                let effort = joint.limit.effort;
                if effort.is_finite() && effort > 0.0 {
                    Ok((-effort, effort))
                } else {
                    Err(Error::invalid(
                        source,
                        format!("joint `{}`", joint.name),
                        "is a control but has no <limit effort>, and no control_bounds \
                         were given",
                    ))
                }
            })
            .collect::<Result<Vec<_>>>()?,
    })
}

/// The options' joint springs by joint index, checked.
pub(super) fn joint_springs(
    name: &str,
    source: &str,
    robot: &urdf_rs::Robot,
    tree: &LinkTree,
    options: &RapierOptions,
    moving: &[usize],
) -> Result<HashMap<usize, (f64, f64)>> {
    let mut springs: HashMap<usize, (f64, f64)> = HashMap::new();
    for spring in &options.joint_springs {
        let field = || format!("joint spring `{}`", spring.joint);
        let j = tree
            .joint_names
            .get(spring.joint.as_str())
            .copied()
            .filter(|j| moving.contains(j))
            .ok_or_else(|| {
                Error::invalid(
                    name,
                    field(),
                    format!(
                        "not a moving (non-fixed) joint of {source}; its moving joints: {}",
                        moving_names(robot, moving)
                    ),
                )
            })?;
        if !(spring.stiffness.is_finite()
            && spring.stiffness >= 0.0
            && spring.damping.is_finite()
            && spring.damping >= 0.0)
        {
            return Err(Error::invalid(
                name,
                field(),
                format!(
                    "stiffness and damping must be finite numbers >= 0, got {} and {}",
                    spring.stiffness, spring.damping
                ),
            ));
        }
        if springs
            .insert(j, (spring.stiffness, spring.damping))
            .is_some()
        {
            return Err(Error::invalid(name, field(), "appears twice"));
        }
    }
    Ok(springs)
}
