//! URDF robot descriptions: read and check them, write them back, walk their joint tree, and
//! rescale links into morphology variants. The types are urdf-rs's ([`urdf_rs::Robot`] and its
//! parts); this module adds the checks and edits urdf-rs does not make.
//!
//! What urdf-rs 0.10 does that matters here, and what this module does about it:
//! - Reading keeps only `<link>` (its `<inertial>`, `<visual>` and `<collision>`), `<joint>` and
//!   `<material>`. `<gazebo>`, `<transmission>`, comments, `xmlns` and unknown elements are
//!   dropped, so writing is a re-serialisation, not a splice like [`crate::mjcf`].
//! - A link without `<inertial>` reads as mass 0 with a zero inertia at the link origin
//!   ([`urdf_rs::Inertial::default`]); there is no `Option`. [`validate`] therefore takes an
//!   all-zero inertial to mean "none", [`parse_urdf`] (which sees the text) rejects a written
//!   `<inertial>` of mass 0, and [`write_urdf`] leaves all-zero inertials out instead of writing
//!   zeros (which would turn "no inertial" into "mass 0" for other readers).
//! - A joint without `<limit>` reads as lower = upper = effort = velocity = 0. [`validate`]
//!   rejects that for revolute and prismatic joints (URDF requires a limit there; urdf-rs would
//!   lock the joint at 0), and [`write_urdf`] leaves it out for the other joint types.
//! - A number list such as `xyz="1 x 2 3"` reads as `1 2 3`: words that are not numbers are
//!   skipped. [`parse_urdf`] checks every number attribute before urdf-rs sees the text.
//! - urdf-rs's errors name no element ("missing field `child`"); [`parse_urdf`] checks the
//!   structure first, so the usual mistakes are reported with the element and the line.
//! - A root element other than `<robot>` is read as an empty robot; [`parse_urdf`] rejects it.
//! - `urdf_rs::write_to_string` fails on any material with a `<texture>`; [`write_urdf`] writes
//!   textures.
//! - Numbers are written in Rust's shortest round-trip form without exponent (`1e-20` becomes
//!   `0.00000000000000000001`), so write → read gives back the same `f64`s.
//! - Capsules (`<capsule radius length>`, not in the URDF standard) are read and written.
//! - The types do not implement `PartialEq` (only `Vec3`, `Vec4`, `JointType` and `JointLimit`
//!   do); compare robots by their `Debug` text.

use std::collections::{HashMap, HashSet};
use std::fmt::Write as _;
use std::path::Path;

use mpcfolio_core::{Error, Result};
use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};
use quick_xml::{Reader, Writer};
use urdf_rs::{Geometry, Inertia, Inertial, Joint, JointLimit, JointType, Link, Pose, Robot};

use crate::mjcf::position;

/// Parse the URDF text `text` and [`validate`] it. `source_name` names the file in errors.
///
/// Before urdf-rs reads the text, the XML is checked for what urdf-rs would misread or report
/// without naming the element: the root must be `<robot>`; links and joints need their names,
/// joints their `type`, `<parent link>` and `<child link>`, inertials their `<mass>` and all six
/// `<inertia>` values, visuals and collisions one `<geometry>` holding one shape; every number
/// attribute must be all numbers, as many as it takes. A written `<inertial>` must have a
/// positive mass even when its inertia is zero too (which [`validate`] alone cannot tell from
/// no inertial).
///
/// Mesh geometries are accepted; [`check_geometry_supported`] rejects them for simulation.
pub fn parse_urdf(source_name: &str, text: &str) -> Result<Robot> {
    let outline = Outline::read(source_name, text)?;
    let robot = urdf_rs::read_from_string(text).map_err(|e| {
        Error::invalid(
            source_name,
            "urdf",
            format!("urdf-rs cannot read the file: {e}"),
        )
    })?;
    check(source_name, &robot, |link| {
        outline.links_with_inertial.contains(&link.name) || !is_absent(&link.inertial)
    })?;
    Ok(robot)
}

/// Read the URDF file at `path` with [`parse_urdf`]; errors name the path.
pub fn read_urdf(path: &Path) -> Result<Robot> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_urdf(&path.display().to_string(), &text)
}

/// Check that `robot` is one tree of links with physical inertials. `source_name` names the file
/// in errors, which name the link or joint and what is wrong:
///
/// - there is at least one link; link names and joint names are non-empty and unique;
/// - every joint's parent and child link exists; each link is the child of at most one joint; no
///   joints form a cycle (the error names one joint of it, the first in the file); exactly one
///   link is no joint's child (the root);
/// - every link with an inertial (one that is not all zeros: urdf-rs reads a missing
///   `<inertial>` as all zeros) has a finite mass > 0 and a finite inertia tensor that is positive
///   definite (Cholesky) and whose principal moments satisfy the triangle inequality (none
///   exceeds the sum of the other two, up to 1e-9 of the trace), as MuJoCo also demands;
/// - all origins are finite; primitive geometries have finite sizes > 0, mesh scales are finite
///   and non-zero;
/// - revolute, continuous, prismatic and planar joints have a finite, non-zero axis; no limit is
///   NaN; revolute and prismatic joints have a `<limit>` with lower ≤ upper.
///
/// All joint types urdf-rs knows are accepted (planar, floating and spherical too); see
/// [`actuated_joints`]. Meshes are accepted; see [`check_geometry_supported`].
pub fn validate(source_name: &str, robot: &Robot) -> Result<()> {
    check(source_name, robot, |link| !is_absent(&link.inertial))
}

/// Reject geometries our simulator cannot load: every visual and collision geometry must be a
/// box, cylinder, sphere or capsule. The error names the link and the first mesh file. Separate
/// from [`validate`] so that a URDF with meshes can still be read, rescaled and written.
pub fn check_geometry_supported(source_name: &str, robot: &Robot) -> Result<()> {
    let mut meshes = robot.links.iter().flat_map(|link| {
        let visuals = link
            .visual
            .iter()
            .enumerate()
            .map(move |(i, v)| (shape_field(link, "visual", i, &v.name), &v.geometry));
        let collisions = link
            .collision
            .iter()
            .enumerate()
            .map(move |(i, c)| (shape_field(link, "collision", i, &c.name), &c.geometry));
        visuals
            .chain(collisions)
            .filter_map(|(field, geometry)| match geometry {
                Geometry::Mesh { filename, .. } => Some((field, filename)),
                _ => None,
            })
    });
    let Some((field, filename)) = meshes.next() else {
        return Ok(());
    };
    let mut message =
        format!("mesh geometry cannot be loaded: {filename}; use box, cylinder, sphere or capsule");
    let more = meshes.count();
    if more > 0 {
        write!(message, " ({more} more mesh geometries in the file)").expect("String write");
    }
    Err(Error::invalid(source_name, field, message))
}

/// The joints that move: all but the fixed ones (revolute, continuous, prismatic, and planar,
/// floating or spherical if present; mimic joints included), in [`joint_order`].
pub fn actuated_joints(robot: &Robot) -> Vec<&Joint> {
    joint_order(robot)
        .into_iter()
        .map(|j| &robot.joints[j])
        .filter(|joint| joint.joint_type != JointType::Fixed)
        .collect()
}

/// The indices into `robot.joints` in depth-first order from the root: every joint comes after
/// the joint into its parent link, each subtree is contiguous, and siblings keep their order in
/// the file. For a robot that passes [`validate`] every joint appears once; otherwise the trees
/// of all root links are walked in link order and joints on a cycle are left out.
pub fn joint_order(robot: &Robot) -> Vec<usize> {
    let mut children: HashMap<&str, Vec<usize>> = HashMap::new();
    for (j, joint) in robot.joints.iter().enumerate() {
        children.entry(&joint.parent.link).or_default().push(j);
    }
    let child_links: HashSet<&str> = robot.joints.iter().map(|j| j.child.link.as_str()).collect();
    let mut order = Vec::with_capacity(robot.joints.len());
    let mut visited = vec![false; robot.joints.len()];
    for root in robot
        .links
        .iter()
        .filter(|link| !child_links.contains(link.name.as_str()))
    {
        let mut stack: Vec<usize> = children
            .get(root.name.as_str())
            .map(|c| c.iter().rev().copied().collect())
            .unwrap_or_default();
        while let Some(j) = stack.pop() {
            if std::mem::replace(&mut visited[j], true) {
                continue;
            }
            order.push(j);
            if let Some(next) = children.get(robot.joints[j].child.link.as_str()) {
                stack.extend(next.iter().rev());
            }
        }
    }
    order
}

/// The name of the root link: the first link that is no joint's child.
///
/// # Panics
/// If every link is some joint's child, or there are no links ([`validate`] rules both out).
pub fn root_link(robot: &Robot) -> &str {
    let child_links: HashSet<&str> = robot.joints.iter().map(|j| j.child.link.as_str()).collect();
    robot
        .links
        .iter()
        .map(|link| link.name.as_str())
        .find(|name| !child_links.contains(name))
        .expect("the robot has a root link (validate checks this)")
}

/// The joints whose parent is the link named `link`, in file order.
pub fn children_of<'a>(robot: &'a Robot, link: &str) -> Vec<&'a Joint> {
    robot
        .joints
        .iter()
        .filter(|joint| joint.parent.link == link)
        .collect()
}

/// Write `robot` as URDF text, with urdf-rs's serialiser and three repairs (see the module
/// documentation): all-zero inertials (urdf-rs's "no inertial") are left out, so are all-zero
/// limits of joints that are neither revolute nor prismatic (urdf-rs's "no limit"), and material
/// textures are written. Reading the text back gives the same `Robot`.
///
/// The robot is not validated. Errors (naming the robot) come from urdf-rs's serialiser.
pub fn write_urdf(robot: &Robot) -> Result<String> {
    let context = format!("robot {:?}", robot.name);
    // urdf-rs cannot serialise a texture; take them out and put them back into its output.
    let mut bare = robot.clone();
    let mut textures = Vec::new();
    let visual_materials = bare
        .links
        .iter_mut()
        .flat_map(|link| link.visual.iter_mut())
        .filter_map(|visual| visual.material.as_mut());
    // urdf-rs writes the materials of visuals (links in order) and then the robot's materials.
    for material in visual_materials.chain(bare.materials.iter_mut()) {
        textures.push(material.texture.take().map(|t| t.filename));
    }
    let xml = urdf_rs::write_to_string(&bare).map_err(|e| {
        Error::invalid(
            &context,
            "urdf",
            format!("urdf-rs cannot write the robot: {e}"),
        )
    })?;
    tidy(&xml, robot, &textures).map_err(|message| {
        Error::invalid(
            &context,
            "urdf",
            format!("cannot rewrite urdf-rs's output: {message}"),
        )
    })
}

/// Scale the links named `links` by `factor` (finite, > 0), as if each were built `factor` times
/// as large from the same material. For each named link:
///
/// - every visual and collision geometry: box size, cylinder and capsule radius and length,
///   sphere radius × factor; a mesh's `scale` × factor (a mesh without one gets
///   `factor factor factor`);
/// - the `xyz` of its visual, collision and inertial origins × factor (orientations unchanged);
/// - its mass × factor³ (same density) and every inertia tensor entry × factor⁵ (mass × length²);
/// - the `origin.xyz` of every joint whose *parent* is the link × factor: the link grew, and its
///   children stay attached at its (moved) end.
///
/// Unchanged: the joint into the link (its origin lies in the parent's frame), joint axes,
/// limits (also of prismatic joints) and dynamics, and all other links. A link without inertial
/// stays without. Listing two links that are joined scales the joint between them once.
///
/// Errors (the robot is then left as it was): a factor that is not finite and > 0; a name that is
/// no link (the error lists the links there are) or is listed twice; a value that would overflow
/// or underflow to 0. `source_name` names the file in errors.
pub fn scale_links(
    source_name: &str,
    robot: &mut Robot,
    links: &[&str],
    factor: f64,
) -> Result<()> {
    if !(factor.is_finite() && factor > 0.0) {
        return Err(Error::invalid(
            source_name,
            links_field(links),
            format!("scale factor {factor} must be finite and > 0"),
        ));
    }
    let mut named: HashSet<&str> = HashSet::new();
    for &name in links {
        if !robot.links.iter().any(|link| link.name == name) {
            return Err(Error::invalid(
                source_name,
                format!("link {name:?}"),
                format!("no link named {name:?}; {}", known_links(robot)),
            ));
        }
        if !named.insert(name) {
            return Err(Error::invalid(
                source_name,
                format!("link {name:?}"),
                "the link is listed twice",
            ));
        }
    }

    let mut scaled = robot.clone();
    let mut spoiled: Option<String> = None;
    for link in scaled
        .links
        .iter_mut()
        .filter(|link| named.contains(link.name.as_str()))
    {
        let mut scale = Scaler::default();
        scale_link(link, factor, &mut scale);
        if scale.spoiled && spoiled.is_none() {
            spoiled = Some(format!("link {:?}", link.name));
        }
    }
    for joint in scaled
        .joints
        .iter_mut()
        .filter(|joint| named.contains(joint.parent.link.as_str()))
    {
        let mut scale = Scaler::default();
        scale.all(&mut joint.origin.xyz.0, factor);
        if scale.spoiled && spoiled.is_none() {
            spoiled = Some(format!("joint {:?} origin", joint.name));
        }
    }
    if let Some(field) = spoiled {
        return Err(Error::invalid(
            source_name,
            field,
            format!(
                "scaling by {} makes a value overflow or underflow to 0",
                mpcfolio_core::number::short(factor)
            ),
        ));
    }
    *robot = scaled;
    Ok(())
}

/// Multiplies numbers and remembers whether a result left the finite non-zero range the input
/// was in.
#[derive(Default)]
struct Scaler {
    spoiled: bool,
}

impl Scaler {
    fn one(&mut self, value: &mut f64, factor: f64) {
        let scaled = *value * factor;
        if !scaled.is_finite() || (scaled == 0.0 && *value != 0.0) {
            self.spoiled = true;
        }
        *value = scaled;
    }

    fn all(&mut self, values: &mut [f64], factor: f64) {
        for value in values {
            self.one(value, factor);
        }
    }

    fn geometry(&mut self, geometry: &mut Geometry, factor: f64) {
        match geometry {
            Geometry::Box { size } => self.all(&mut size.0, factor),
            Geometry::Cylinder { radius, length } | Geometry::Capsule { radius, length } => {
                self.one(radius, factor);
                self.one(length, factor);
            }
            Geometry::Sphere { radius } => self.one(radius, factor),
            Geometry::Mesh { scale, .. } => {
                let scale = scale.get_or_insert(urdf_rs::Vec3([1.0; 3]));
                self.all(&mut scale.0, factor);
            }
        }
    }
}

fn scale_link(link: &mut Link, factor: f64, scale: &mut Scaler) {
    for visual in &mut link.visual {
        scale.geometry(&mut visual.geometry, factor);
        scale.all(&mut visual.origin.xyz.0, factor);
    }
    for collision in &mut link.collision {
        scale.geometry(&mut collision.geometry, factor);
        scale.all(&mut collision.origin.xyz.0, factor);
    }
    let inertial = &mut link.inertial;
    scale.all(&mut inertial.origin.xyz.0, factor);
    scale.one(&mut inertial.mass.value, factor.powi(3));
    let i = &mut inertial.inertia;
    let s5 = factor.powi(5);
    for value in [
        &mut i.ixx, &mut i.iyy, &mut i.izz, &mut i.ixy, &mut i.ixz, &mut i.iyz,
    ] {
        scale.one(value, s5);
    }
}

/// True for urdf-rs's reading of a link without `<inertial>`: everything zero.
fn is_absent(inertial: &Inertial) -> bool {
    let i = &inertial.inertia;
    inertial.mass.value == 0.0
        && [i.ixx, i.iyy, i.izz, i.ixy, i.ixz, i.iyz]
            .iter()
            .chain(inertial.origin.xyz.iter())
            .chain(inertial.origin.rpy.iter())
            .all(|&v| v == 0.0)
}

/// [`validate`], with `has_inertial` telling which links have an `<inertial>` to check.
fn check(source_name: &str, robot: &Robot, has_inertial: impl Fn(&Link) -> bool) -> Result<()> {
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

fn fail<T>(source_name: &str, field: String, message: String) -> Result<T> {
    Err(Error::invalid(source_name, field, message))
}

fn cycle_error(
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
fn inertia_problem(i: &Inertia) -> Option<String> {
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

fn pose_problem(pose: &Pose) -> Option<String> {
    let (xyz, rpy) = (pose.xyz.0, pose.rpy.0);
    if xyz.iter().chain(&rpy).all(|v| v.is_finite()) {
        return None;
    }
    Some(format!(
        "xyz {} {} {} rpy {} {} {} must be finite",
        xyz[0], xyz[1], xyz[2], rpy[0], rpy[1], rpy[2]
    ))
}

fn geometry_problem(geometry: &Geometry) -> Option<String> {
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

fn joint_type_name(joint_type: &JointType) -> &'static str {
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
fn shape_field(link: &Link, kind: &str, index: usize, name: &Option<String>) -> String {
    match name {
        Some(name) => format!("link {:?} {kind} {name:?}", link.name),
        None => format!("link {:?} {kind} #{}", link.name, index + 1),
    }
}

fn links_field(links: &[&str]) -> String {
    match links {
        [] => "links (none)".into(),
        [one] => format!("link {one:?}"),
        many => format!("links {}", quoted(many)),
    }
}

fn quoted(names: &[&str]) -> String {
    let quoted: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
    quoted.join(", ")
}

fn known_links(robot: &Robot) -> String {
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

/// Rewrite urdf-rs's output `xml` of `robot` (whose textures were taken out, in the order urdf-rs
/// writes materials): leave out all-zero inertials and all-zero limits of joints that need none,
/// write `<link/>` for links left empty, put the textures back, add an XML declaration.
fn tidy(
    xml: &str,
    robot: &Robot,
    textures: &[Option<String>],
) -> std::result::Result<String, String> {
    let mut reader = Reader::from_str(xml);
    reader.config_mut().trim_text(true);
    let mut out = Writer::new_with_indent(Vec::new(), b' ', 2);
    let io = |e: std::io::Error| e.to_string();
    out.write_event(Event::Decl(BytesDecl::new("1.0", None, None)))
        .map_err(io)?;
    // Element names from the root down to the current element.
    let mut open: Vec<Vec<u8>> = Vec::new();
    let (mut links, mut joints, mut materials) = (0usize, 0usize, 0usize);
    // A `<link>` start tag not yet written: it becomes `<link/>` if nothing follows inside.
    let mut pending: Option<BytesStart<'static>> = None;
    loop {
        let event = reader.read_event().map_err(|e| e.to_string())?;
        let (tag, is_empty) = match event {
            Event::Start(tag) => (tag, false),
            Event::Empty(tag) => (tag, true),
            Event::End(end) => {
                let in_link = open.len() == 2 && open[1] == b"link";
                open.pop();
                match pending.take() {
                    Some(link) if in_link => out.write_event(Event::Empty(link)),
                    Some(link) => {
                        out.write_event(Event::Start(link)).map_err(io)?;
                        out.write_event(Event::End(end))
                    }
                    None => out.write_event(Event::End(end)),
                }
                .map_err(io)?;
                continue;
            }
            Event::Eof => break,
            Event::Text(text) if text.is_empty() => continue,
            other => {
                if let Some(link) = pending.take() {
                    out.write_event(Event::Start(link)).map_err(io)?;
                }
                out.write_event(other).map_err(io)?;
                continue;
            }
        };
        let name = tag.name().as_ref().to_vec();
        let top = open.get(1).map(Vec::as_slice);
        let skip = match (open.len(), top, name.as_slice()) {
            (2, Some(b"link"), b"inertial") => is_absent(&robot.links[links - 1].inertial),
            (2, Some(b"joint"), b"limit") => {
                let joint = &robot.joints[joints - 1];
                !matches!(joint.joint_type, JointType::Revolute | JointType::Prismatic)
                    && joint.limit == JointLimit::default()
            }
            _ => false,
        };
        if skip {
            if !is_empty {
                reader.read_to_end(tag.name()).map_err(|e| e.to_string())?;
            }
            continue;
        }
        if let Some(link) = pending.take() {
            out.write_event(Event::Start(link)).map_err(io)?;
        }
        match (open.len(), name.as_slice()) {
            (1, b"link") => links += 1,
            (1, b"joint") => joints += 1,
            _ => {}
        }
        if name == b"material" {
            let texture = textures.get(materials).cloned().flatten();
            materials += 1;
            if let Some(filename) = texture {
                let texture =
                    BytesStart::new("texture").with_attributes([("filename", filename.as_str())]);
                out.write_event(Event::Start(tag.borrow())).map_err(io)?;
                out.write_event(Event::Empty(texture)).map_err(io)?;
                if is_empty {
                    out.write_event(Event::End(BytesEnd::new("material")))
                        .map_err(io)?;
                } else {
                    open.push(name);
                }
                continue;
            }
        }
        if is_empty {
            out.write_event(Event::Empty(tag)).map_err(io)?;
        } else if open.len() == 1 && name == b"link" {
            pending = Some(tag.into_owned());
            open.push(name);
        } else {
            out.write_event(Event::Start(tag)).map_err(io)?;
            open.push(name);
        }
    }
    if materials != textures.len() {
        return Err(format!(
            "{materials} <material> elements for {} materials",
            textures.len()
        ));
    }
    let mut text = String::from_utf8(out.into_inner()).map_err(|e| e.to_string())?;
    text.push('\n');
    Ok(text)
}

/// Number attributes urdf-rs reads: (element, attribute, how many numbers). urdf-rs skips words
/// of a list that are not numbers; [`Outline::read`] rejects them.
const NUMBER_ATTRS: &[(&str, &str, usize)] = &[
    ("origin", "xyz", 3),
    ("origin", "rpy", 3),
    ("origin", "quat_xyzw", 4),
    ("axis", "xyz", 3),
    ("box", "size", 3),
    ("mesh", "scale", 3),
    ("color", "rgba", 4),
    ("mass", "value", 1),
    ("inertia", "ixx", 1),
    ("inertia", "ixy", 1),
    ("inertia", "ixz", 1),
    ("inertia", "iyy", 1),
    ("inertia", "iyz", 1),
    ("inertia", "izz", 1),
    ("sphere", "radius", 1),
    ("cylinder", "radius", 1),
    ("cylinder", "length", 1),
    ("capsule", "radius", 1),
    ("capsule", "length", 1),
    ("limit", "lower", 1),
    ("limit", "upper", 1),
    ("limit", "effort", 1),
    ("limit", "velocity", 1),
    ("limit", "acceleration", 1),
    ("limit", "deceleration", 1),
    ("limit", "jerk", 1),
    ("dynamics", "damping", 1),
    ("dynamics", "friction", 1),
    ("calibration", "rising", 1),
    ("calibration", "falling", 1),
    ("mimic", "multiplier", 1),
    ("mimic", "offset", 1),
    ("safety_controller", "soft_lower_limit", 1),
    ("safety_controller", "soft_upper_limit", 1),
    ("safety_controller", "k_position", 1),
    ("safety_controller", "k_velocity", 1),
];

/// Attributes urdf-rs cannot do without (`<limit velocity>` only before URDF 1.2).
const REQUIRED_ATTRS: &[(&str, &str)] = &[
    ("link", "name"),
    ("joint", "name"),
    ("joint", "type"),
    ("material", "name"),
    ("parent", "link"),
    ("child", "link"),
    ("mass", "value"),
    ("inertia", "ixx"),
    ("inertia", "ixy"),
    ("inertia", "ixz"),
    ("inertia", "iyy"),
    ("inertia", "iyz"),
    ("inertia", "izz"),
    ("box", "size"),
    ("sphere", "radius"),
    ("cylinder", "radius"),
    ("cylinder", "length"),
    ("capsule", "radius"),
    ("capsule", "length"),
    ("mesh", "filename"),
    ("color", "rgba"),
    ("texture", "filename"),
    ("mimic", "joint"),
    ("safety_controller", "k_velocity"),
];

/// (element, child element, at least, at most) for the elements urdf-rs reads.
const CHILD_COUNTS: &[(&str, &str, usize, usize)] = &[
    ("link", "inertial", 0, 1),
    ("inertial", "origin", 0, 1),
    ("inertial", "mass", 1, 1),
    ("inertial", "inertia", 1, 1),
    ("visual", "origin", 0, 1),
    ("visual", "geometry", 1, 1),
    ("visual", "material", 0, 1),
    ("collision", "origin", 0, 1),
    ("collision", "geometry", 1, 1),
    ("joint", "origin", 0, 1),
    ("joint", "parent", 1, 1),
    ("joint", "child", 1, 1),
    ("joint", "axis", 0, 1),
    ("joint", "limit", 0, 1),
    ("joint", "calibration", 0, 1),
    ("joint", "dynamics", 0, 1),
    ("joint", "mimic", 0, 1),
    ("joint", "safety_controller", 0, 1),
    ("material", "color", 0, 1),
    ("material", "texture", 0, 1),
];

const SHAPES: &[&str] = &["box", "cylinder", "capsule", "sphere", "mesh"];

/// What the text check found out that the `Robot` does not tell.
struct Outline {
    /// Links (by name) with an `<inertial>` element.
    links_with_inertial: HashSet<String>,
}

/// One open element during the text check.
struct Frame {
    name: String,
    /// Where its start tag begins.
    start: usize,
    /// Whether urdf-rs reads it (and so its attributes and children are checked).
    read: bool,
    /// Its child elements so far.
    children: Vec<String>,
}

impl Outline {
    /// Check the XML of a URDF file for what urdf-rs would misread or report without naming the
    /// element (see [`parse_urdf`]).
    fn read(source_name: &str, text: &str) -> Result<Self> {
        let xml_error = |at: usize, what: &str| {
            Error::invalid(
                source_name,
                "xml",
                format!("{}: {what}", position(text, at)),
            )
        };
        let mut reader = Reader::from_str(text);
        let mut open: Vec<Frame> = Vec::new();
        // `link "name"`, `joint "name"` or `material "name"`: the element of the robot the
        // current element belongs to.
        let mut owner = String::new();
        // The name attribute of that element.
        let mut owner_name = String::new();
        let mut seen_root = false;
        let mut version_1_2 = false;
        let mut links_with_inertial = HashSet::new();
        loop {
            let event = reader
                .read_event()
                .map_err(|e| xml_error(reader.error_position() as usize, &e.to_string()))?;
            let end = reader.buffer_position() as usize;
            let (tag, is_empty, start) = match &event {
                Event::Start(tag) => (tag, false, end - tag.len() - "<>".len()),
                Event::Empty(tag) => (tag, true, end - tag.len() - "</>".len()),
                Event::End(_) => {
                    let frame = open.pop().expect("quick-xml matches end tags");
                    check_children(source_name, text, &owner, &open, &frame)?;
                    continue;
                }
                Event::GeneralRef(reference) if open.is_empty() => {
                    return Err(xml_error(
                        end - reference.len() - "&;".len(),
                        "text outside the root element",
                    ));
                }
                Event::Text(chars) if open.is_empty() => {
                    let chars = String::from_utf8_lossy(chars);
                    if !chars.trim_start_matches('\u{feff}').trim().is_empty() {
                        return Err(xml_error(
                            end - chars.len(),
                            "text outside the root element",
                        ));
                    }
                    continue;
                }
                Event::Eof => break,
                _ => continue,
            };
            let name = String::from_utf8_lossy(tag.name().as_ref()).into_owned();
            let mut attrs: HashMap<String, String> = HashMap::new();
            for attr in tag.attributes() {
                let attr = attr.map_err(|e| xml_error(start, &e.to_string()))?;
                let key = String::from_utf8_lossy(attr.key.as_ref()).into_owned();
                let raw = std::str::from_utf8(&attr.value)
                    .map_err(|e| xml_error(start, &e.to_string()))?;
                let value = quick_xml::escape::unescape(raw)
                    .map_err(|e| xml_error(start, &e.to_string()))?
                    .into_owned();
                attrs.insert(key, value);
            }

            let read = match open.len() {
                0 => {
                    if seen_root {
                        return Err(xml_error(start, &format!("a second root element <{name}>")));
                    }
                    if name != "robot" {
                        return Err(xml_error(
                            start,
                            &format!("the root element is <{name}>, not <robot>"),
                        ));
                    }
                    seen_root = true;
                    version_1_2 = at_least_1_2(attrs.get("version").map(String::as_str));
                    true
                }
                1 => {
                    let read = matches!(name.as_str(), "link" | "joint" | "material");
                    if read {
                        let Some(element_name) = attrs.get("name") else {
                            return Err(Error::invalid(
                                source_name,
                                name.as_str(),
                                format!("{}: a <{name}> without a name", position(text, start)),
                            ));
                        };
                        owner = format!("{name} {element_name:?}");
                        owner_name.clone_from(element_name);
                    }
                    read
                }
                _ => {
                    let parent = open.last().expect("inside the root");
                    // urdf-rs reads only these children of a link and ignores the rest.
                    parent.read
                        && (open.len() != 2
                            || parent.name != "link"
                            || matches!(name.as_str(), "inertial" | "visual" | "collision"))
                }
            };
            if let Some(parent) = open.last_mut() {
                parent.children.push(name.clone());
            }
            if open.len() == 2 && open[1].name == "link" && name == "inertial" {
                links_with_inertial.insert(owner_name.clone());
            }
            let frame = Frame {
                name,
                start,
                read,
                children: Vec::new(),
            };
            if read && !open.is_empty() {
                check_attrs(
                    source_name,
                    text,
                    &owner,
                    &open,
                    &frame,
                    &attrs,
                    version_1_2,
                )?;
            }
            if is_empty {
                check_children(source_name, text, &owner, &open, &frame)?;
            } else {
                open.push(frame);
            }
        }
        if let Some(frame) = open.last() {
            return Err(xml_error(
                frame.start,
                &format!("<{}> is never closed", frame.name),
            ));
        }
        if !seen_root {
            return Err(Error::invalid(
                source_name,
                "xml",
                "no <robot> root element",
            ));
        }
        Ok(Outline {
            links_with_inertial,
        })
    }
}

/// The field for an element: its owner and the path below it, e.g. `link "a" visual/origin`.
fn element_field(owner: &str, open: &[Frame], element: &str) -> String {
    if open.len() <= 1 {
        return owner.to_string();
    }
    let mut path: Vec<&str> = open[2..].iter().map(|f| f.name.as_str()).collect();
    path.push(element);
    format!("{owner} {}", path.join("/"))
}

fn check_attrs(
    source_name: &str,
    text: &str,
    owner: &str,
    open: &[Frame],
    frame: &Frame,
    attrs: &HashMap<String, String>,
    version_1_2: bool,
) -> Result<()> {
    let element = frame.name.as_str();
    let field = element_field(owner, open, element);
    let at = position(text, frame.start);
    for &(_, attr) in REQUIRED_ATTRS.iter().filter(|(e, _)| *e == element) {
        if !attrs.contains_key(attr) {
            return Err(Error::invalid(
                source_name,
                field,
                format!("{at}: <{element}> has no {attr} attribute"),
            ));
        }
    }
    if element == "limit" && !version_1_2 && !attrs.contains_key("velocity") {
        return Err(Error::invalid(
            source_name,
            field,
            format!("{at}: <limit> has no velocity attribute (required before URDF 1.2)"),
        ));
    }
    for &(_, attr, count) in NUMBER_ATTRS.iter().filter(|(e, _, _)| *e == element) {
        let Some(value) = attrs.get(attr) else {
            continue;
        };
        let words: Vec<&str> = value.split_ascii_whitespace().collect();
        let problem = if let Some(word) = words.iter().find(|w| w.parse::<f64>().is_err()) {
            Some(format!("{word:?} is not a number"))
        } else if let Some(word) = words.iter().find(|w| overflows(w)) {
            Some(format!("{word:?} is out of range"))
        } else if words.len() != count {
            Some(format!("{} numbers where {count} belong", words.len()))
        } else {
            None
        };
        if let Some(problem) = problem {
            return Err(Error::invalid(
                source_name,
                format!("{field} {attr}"),
                format!("{at}: {attr} {value:?}: {problem}"),
            ));
        }
    }
    Ok(())
}

/// True for a URDF `version` of 1.2 or later.
fn at_least_1_2(version: Option<&str>) -> bool {
    version.is_some_and(|v| {
        v.trim().split_once('.').is_some_and(|(major, minor)| {
            matches!(
                (major.parse::<u32>(), minor.parse::<u32>()),
                (Ok(major), Ok(minor)) if (major, minor) >= (1, 2)
            )
        })
    })
}

fn is_version_1_2(robot: &Robot) -> bool {
    at_least_1_2(robot.version.as_deref())
}

/// A number such as `1e309` that reads as infinite without saying so (`inf` is left to the
/// checks of the quantity it gives).
fn overflows(word: &str) -> bool {
    let spelled = word.trim_start_matches(['+', '-']).to_ascii_lowercase();
    word.parse::<f64>().is_ok_and(f64::is_infinite) && !spelled.starts_with("inf")
}

fn check_children(
    source_name: &str,
    text: &str,
    owner: &str,
    open: &[Frame],
    frame: &Frame,
) -> Result<()> {
    if !frame.read || open.is_empty() {
        return Ok(());
    }
    let element = frame.name.as_str();
    let field = || element_field(owner, open, element);
    let at = || position(text, frame.start);
    let count = |child: &str| frame.children.iter().filter(|c| *c == child).count();
    for &(_, child, least, most) in CHILD_COUNTS.iter().filter(|(e, ..)| *e == element) {
        let n = count(child);
        if n < least {
            return Err(Error::invalid(
                source_name,
                field(),
                format!("{}: <{element}> has no <{child}>", at()),
            ));
        }
        if n > most {
            return Err(Error::invalid(
                source_name,
                field(),
                format!(
                    "{}: <{element}> has {n} <{child}> elements; at most {most}",
                    at()
                ),
            ));
        }
    }
    if element == "geometry" {
        match frame.children.as_slice() {
            [shape] if SHAPES.contains(&shape.as_str()) => {}
            [other] => {
                return Err(Error::invalid(
                    source_name,
                    field(),
                    format!(
                        "{}: <{other}> is no geometry urdf-rs knows (box, cylinder, capsule, \
                         sphere, mesh)",
                        at()
                    ),
                ))
            }
            children => {
                return Err(Error::invalid(
                    source_name,
                    field(),
                    format!(
                        "{}: <geometry> holds {} elements; it holds one shape",
                        at(),
                        children.len()
                    ),
                ))
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
