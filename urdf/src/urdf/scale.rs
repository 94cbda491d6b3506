//! Rescaling links into morphology variants.

use super::*;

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
    super::stretch::check_factor(source_name, links, "scale", factor)?;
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
pub(super) struct Scaler {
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

pub(super) fn scale_link(link: &mut Link, factor: f64, scale: &mut Scaler) {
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
