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

/// The tree part of [`validate`] alone, for a simulator with its own rules for the parts:
/// names non-empty and unique, every joint's parent and child links present, at most one
/// parent joint per link, no cycle, one root link. After it, [`joint_order`] lists every
/// joint once and [`root_link`] is the root.
pub fn validate_tree(source_name: &str, robot: &Robot) -> Result<()> {
    checks::check_tree(source_name, robot)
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

mod checks;
mod scale;
mod stretch;
mod text;
mod write;
use checks::*;
pub use scale::scale_links;
pub use stretch::{link_axis, scale_link_masses, stretch_links};
use text::*;
use write::*;

#[cfg(test)]
mod tests;
