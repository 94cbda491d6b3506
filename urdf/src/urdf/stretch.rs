//! Design edits besides uniform scaling: stretching a link along its own axis, and changing a
//! link's mass at the same shape.

use super::*;
use nalgebra::{Matrix3, Rotation3, Vector3};

/// The axis a link is stretched along, in the link's frame: towards its one child joint, or
/// else towards its centre of mass (a pole's or a last link's length runs from the joint to
/// the tip). None when the link has several children or neither points anywhere.
pub fn link_axis(robot: &Robot, link: &str) -> Option<Vector3<f64>> {
    let children: Vec<&Joint> = robot
        .joints
        .iter()
        .filter(|j| j.parent.link == link)
        .collect();
    let towards = match children.as_slice() {
        [one] => Vector3::from(one.origin.xyz.0),
        [] => Vector3::from(
            robot
                .links
                .iter()
                .find(|l| l.name == link)?
                .inertial
                .origin
                .xyz
                .0,
        ),
        _ => return None,
    };
    let norm = towards.norm();
    (norm > 0.0 && norm.is_finite()).then(|| towards / norm)
}

fn rotation(pose: &Pose) -> Rotation3<f64> {
    let [r, p, y] = pose.rpy.0;
    Rotation3::from_euler_angles(r, p, y)
}

/// Stretch the links named `links` by `factor` along each one's [`link_axis`] `a`, at the same
/// density, as the affine map S = 1 + (factor − 1)·a·aᵀ applied to the body:
///
/// - geometry: the box side, or the cylinder or capsule length, that lies along `a` × factor
///   (a geometry whose frame has no axis along `a`, a cylinder or capsule across it, or a sphere
///   cannot be stretched and is an error); a mesh's scale along `a` × factor;
/// - the `xyz` of visual, collision and inertial origins, and of the child joint's origin, ↦ S·xyz;
/// - mass × factor (the volume grows by factor);
/// - inertia: with C = ½·tr(I)·1 − I the second moment about the centre of mass (in the
///   inertial frame, where a is Rᵀa), C′ = factor·S C S and I′ = tr(C′)·1 − C′.
///
/// Errors leave the robot as it was. `source_name` names the file in errors.
pub fn stretch_links(
    source_name: &str,
    robot: &mut Robot,
    links: &[&str],
    factor: f64,
) -> Result<()> {
    check_factor(source_name, links, "length", factor)?;
    let mut stretched = robot.clone();
    for &name in links {
        let axis = link_axis(robot, name).ok_or_else(|| {
            Error::invalid(
                source_name,
                format!("link {name:?}"),
                if robot.links.iter().any(|l| l.name == name) {
                    "has no axis to stretch along (it needs one child joint, or a centre of \
                     mass off its origin)"
                        .to_string()
                } else {
                    format!("no link named {name:?}; {}", known_links(robot))
                },
            )
        })?;
        let s = Matrix3::identity() + (factor - 1.0) * axis * axis.transpose();
        let map = |xyz: &mut urdf_rs::Vec3| xyz.0 = (s * Vector3::from(xyz.0)).into();
        let link = stretched
            .links
            .iter_mut()
            .find(|l| l.name == name)
            .expect("link_axis found it");
        for (origin, geometry) in link
            .visual
            .iter_mut()
            .map(|v| (&mut v.origin, &mut v.geometry))
            .chain(
                link.collision
                    .iter_mut()
                    .map(|c| (&mut c.origin, &mut c.geometry)),
            )
        {
            let local = rotation(origin).inverse() * axis;
            stretch_geometry(geometry, &local, factor).map_err(|why| {
                Error::invalid(source_name, format!("link {name:?} geometry"), why)
            })?;
            map(&mut origin.xyz);
        }
        let inertial = &mut link.inertial;
        map(&mut inertial.origin.xyz);
        inertial.mass.value *= factor;
        let a = rotation(&inertial.origin).inverse() * axis;
        let s_local = Matrix3::identity() + (factor - 1.0) * a * a.transpose();
        let i = &inertial.inertia;
        let inertia = Matrix3::new(
            i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
        );
        let c = 0.5 * inertia.trace() * Matrix3::identity() - inertia;
        let c2 = factor * s_local * c * s_local;
        let i2 = c2.trace() * Matrix3::identity() - c2;
        inertial.inertia = Inertia {
            ixx: i2[(0, 0)],
            iyy: i2[(1, 1)],
            izz: i2[(2, 2)],
            ixy: i2[(0, 1)],
            ixz: i2[(0, 2)],
            iyz: i2[(1, 2)],
        };
        for joint in stretched
            .joints
            .iter_mut()
            .filter(|j| j.parent.link == name)
        {
            map(&mut joint.origin.xyz);
        }
    }
    validate(source_name, &stretched)?;
    *robot = stretched;
    Ok(())
}

/// The geometry's local axis index along `local` (a unit vector), if it is one of x, y, z.
fn aligned_axis(local: &Vector3<f64>) -> Option<usize> {
    (0..3).find(|&k| (local[k].abs() - 1.0).abs() < 1e-9)
}

fn stretch_geometry(
    geometry: &mut Geometry,
    local: &Vector3<f64>,
    factor: f64,
) -> std::result::Result<(), String> {
    let k = aligned_axis(local).ok_or_else(|| {
        "no axis of its frame lies along the link's axis, so the shape cannot be stretched"
            .to_string()
    })?;
    match geometry {
        Geometry::Box { size } => size.0[k] *= factor,
        Geometry::Cylinder { length, .. } | Geometry::Capsule { length, .. } if k == 2 => {
            *length *= factor
        }
        Geometry::Cylinder { .. } | Geometry::Capsule { .. } => {
            return Err(
                "a cylinder or capsule lies across the link's axis: stretching it \
                        would not keep its shape"
                    .into(),
            )
        }
        Geometry::Sphere { .. } => {
            return Err("a sphere cannot be stretched (it would become an ellipsoid)".into())
        }
        Geometry::Mesh { scale, .. } => {
            scale.get_or_insert(urdf_rs::Vec3([1.0; 3])).0[k] *= factor;
        }
    }
    Ok(())
}

/// Multiply the mass and inertia of the links named `links` by `factor` (a denser or lighter
/// material, the same shape).
pub fn scale_link_masses(
    source_name: &str,
    robot: &mut Robot,
    links: &[&str],
    factor: f64,
) -> Result<()> {
    check_factor(source_name, links, "mass", factor)?;
    let mut changed = robot.clone();
    for &name in links {
        let link = changed
            .links
            .iter_mut()
            .find(|l| l.name == name)
            .ok_or_else(|| {
                Error::invalid(
                    source_name,
                    format!("link {name:?}"),
                    format!("no link named {name:?}; {}", known_links(robot)),
                )
            })?;
        let inertial = &mut link.inertial;
        inertial.mass.value *= factor;
        let i = &mut inertial.inertia;
        for v in [
            &mut i.ixx, &mut i.iyy, &mut i.izz, &mut i.ixy, &mut i.ixz, &mut i.iyz,
        ] {
            *v *= factor;
        }
    }
    validate(source_name, &changed)?;
    *robot = changed;
    Ok(())
}

/// A factor of an edit (`what`: scale, length, mass) must be finite and > 0.
pub(super) fn check_factor(
    source_name: &str,
    links: &[&str],
    what: &str,
    factor: f64,
) -> Result<()> {
    if factor.is_finite() && factor > 0.0 {
        return Ok(());
    }
    Err(Error::invalid(
        source_name,
        links_field(links),
        format!("{what} factor {factor} must be finite and > 0"),
    ))
}
