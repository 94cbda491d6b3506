//! URDF → an immutable description of one Rapier world (bodies, colliders, one multibody),
//! which every session clones into its own world.

use crate::session::RapierSession;
use crate::{LinkForces, RapierOptions};
use ::nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use mpcfolio_core::data::System;
use mpcfolio_core::plugin::{SimSession, Simulator};
use mpcfolio_core::{Error, Result};
use rapier3d::prelude::*;
use std::collections::HashMap;
use std::sync::Arc;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum DofKind {
    Revolute,
    Prismatic,
}

/// One moving joint (one degree of freedom), in state order.
#[derive(Clone, Debug)]
pub(crate) struct Dof {
    pub joint: String,
    pub kind: DofKind,
    /// Multibody link ids of the joint's child and parent links.
    pub link: usize,
    pub parent_link: usize,
    pub child_body: RigidBodyHandle,
    pub parent_body: RigidBodyHandle,
    /// False when the parent is a fixed root (a reaction on it would do nothing).
    pub parent_moves: bool,
    /// Index of the coordinate in Rapier's 6-vector of joint coordinates (3 = AngX, 0 = LinX).
    pub axis: usize,
    /// Index in the multibody's generalized velocity vector.
    pub dof: usize,
    /// The joint at q = 0 with its spring: setting a state copies it, then displaces it by q,
    /// so the coordinates are exactly x whatever the session ran before.
    pub neutral: MultibodyJoint,
}

#[derive(Clone, Debug)]
pub(crate) struct LinkInfo {
    pub name: String,
    pub body: RigidBodyHandle,
    /// Multibody link id.
    pub link: usize,
    /// False for a root link fixed to the world.
    pub moves: bool,
}

/// The free root of a floating-base robot: its pose and twist lead the state.
///
/// Rapier integrates a free root's coordinates with the root body's centre-of-mass velocity
/// but rotates it about the body origin, which agree only when the two coincide. So the Rapier
/// root frame sits at the root link's centre of mass (`com`, in the URDF link frame, same
/// orientation); the state speaks of the URDF link frame and the conversions stay in the
/// session.
#[derive(Clone, Debug)]
pub(crate) struct FloatingBase {
    pub com: [f64; 3],
    /// The root link's index in `RapierSimulator::links` (URDF order) and its Rapier body.
    pub link: usize,
    pub body: RigidBodyHandle,
}

/// (w, x, y, z) as a unit quaternion; the identity for a zero or non-finite one.
pub(crate) fn unit_quaternion(q: &[f64]) -> UnitQuaternion<f64> {
    let q = Quaternion::new(q[0], q[1], q[2], q[3]);
    let norm = q.norm();
    if norm > 0.0 && norm.is_finite() {
        UnitQuaternion::new_unchecked(q / norm)
    } else {
        UnitQuaternion::identity()
    }
}

impl FloatingBase {
    /// The Rapier root pose and generalized velocity (centre-of-mass velocity, angular
    /// velocity) of a base pose [x, y, z, qw, qx, qy, qz] and twist [v_origin; ω].
    pub fn to_rapier(&self, pose: &[f64], twist: &[f64]) -> (Pose, [Real; 6]) {
        let q = unit_quaternion(&pose[3..7]);
        let c = q * Vector3::from(self.com);
        let w = Vector3::new(twist[3], twist[4], twist[5]);
        let wc = w.cross(&c);
        let position = [0, 1, 2].map(|k| pose[k] + c[k]);
        let rotation =
            Rotation::from_xyzw(q.i as Real, q.j as Real, q.k as Real, q.w as Real).normalize();
        let mut velocity = [0.0; 6];
        for k in 0..3 {
            velocity[k] = (twist[k] + wc[k]) as Real;
            velocity[3 + k] = w[k] as Real;
        }
        (Pose::from_parts(vector(position), rotation), velocity)
    }

    /// The inverse of `to_rapier`, from the free root joint's coordinates and velocity.
    pub fn read_rapier(
        &self,
        coords: SpatialVector,
        rotation: Rotation,
        velocity: &[Real],
        pose: &mut [f64],
        twist: &mut [f64],
    ) {
        let q = unit_quaternion(&[
            rotation.w as f64,
            rotation.x as f64,
            rotation.y as f64,
            rotation.z as f64,
        ]);
        let c = q * Vector3::from(self.com);
        let w = Vector3::from_fn(|k, _| velocity[3 + k] as f64);
        let wc = w.cross(&c);
        for k in 0..3 {
            pose[k] = coords[k] as f64 - c[k];
            twist[k] = velocity[k] as f64 - wc[k];
            twist[3 + k] = w[k];
        }
        pose[3..7].copy_from_slice(&[q.w, q.i, q.j, q.k]);
    }
}

/// The world every session starts from (cloned, never stepped).
pub(crate) struct Template {
    pub bodies: RigidBodySet,
    pub colliders: ColliderSet,
    pub multibodies: MultibodyJointSet,
    pub multibody: MultibodyIndex,
    pub params: IntegrationParameters,
    pub gravity: Vector,
}

/// A URDF robot on Rapier (fixed or floating base). Shareable between threads; each `session()` clones the
/// template world, so rollouts on different threads never share Rapier state.
pub struct RapierSimulator {
    name: String,
    source: String,
    system: System,
    bounds: Vec<(f64, f64)>,
    options: RapierOptions,
    state_joints: Vec<String>,
    pub(crate) template: Template,
    pub(crate) links: Vec<LinkInfo>,
    pub(crate) dofs: Vec<Dof>,
    pub(crate) has_colliders: bool,
    pub(crate) link_forces: Option<Arc<dyn LinkForces>>,
    pub(crate) floating: Option<FloatingBase>,
}

/// A URDF `rpy` (fixed axes x, y, z: R = Rz(yaw)·Ry(pitch)·Rx(roll), nalgebra's Euler
/// convention).
fn rpy_rotation(rpy: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2])
}

fn rpy_quat(rpy: [f64; 3]) -> Rotation {
    let q = rpy_rotation(rpy);
    Rotation::from_xyzw(q.i as Real, q.j as Real, q.k as Real, q.w as Real).normalize()
}

pub(crate) fn vector(v: [f64; 3]) -> Vector {
    Vector::new(v[0] as Real, v[1] as Real, v[2] as Real)
}

pub(crate) fn array(v: Vector) -> [f64; 3] {
    [v.x as f64, v.y as f64, v.z as f64]
}

fn pose(p: &urdf_rs::Pose) -> Pose {
    Pose::from_parts(vector(p.xyz.0), rpy_quat(p.rpy.0))
}

fn finite3(v: [f64; 3]) -> bool {
    v.iter().all(|c| c.is_finite())
}

/// The URDF inertia tensor as a symmetric matrix in its own (inertial origin) frame.
fn inertia_matrix(i: &urdf_rs::Inertia) -> Matrix3<f64> {
    Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    )
}

/// Positive semi-definite: the smallest eigenvalue at least −1e-9 of the trace's scale
/// (a tolerance for rounding).
fn is_psd(m: &Matrix3<f64>) -> bool {
    let scale = m.diagonal().abs().sum().max(f64::MIN_POSITIVE);
    m.symmetric_eigenvalues().min() >= -1e-9 * scale
}

/// The collider shapes of one link (in the link frame), or an error naming link and file.
fn link_shapes(source: &str, link: &urdf_rs::Link) -> Result<Vec<(SharedShape, Pose)>> {
    let field = || format!("link `{}` <collision>", link.name);
    let positive = |what: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(v as Real)
        } else {
            Err(Error::invalid(
                source,
                field(),
                format!("{what} must be a finite number > 0, got {v}"),
            ))
        }
    };
    let mut shapes = Vec::new();
    for collision in &link.collision {
        if !finite3(collision.origin.xyz.0) || !finite3(collision.origin.rpy.0) {
            return Err(Error::invalid(source, field(), "non-finite origin"));
        }
        let origin = pose(&collision.origin);
        let (shape, local) = match &collision.geometry {
            urdf_rs::Geometry::Box { size } => (
                SharedShape::cuboid(
                    positive("box size x", size[0])? / 2.0,
                    positive("box size y", size[1])? / 2.0,
                    positive("box size z", size[2])? / 2.0,
                ),
                Pose::IDENTITY,
            ),
            // URDF cylinders and capsules lie along z; Rapier's cylinder lies along y, so a
            // quarter turn about x takes its y axis onto z.
            urdf_rs::Geometry::Cylinder { radius, length } => (
                SharedShape::cylinder(
                    positive("cylinder length", *length)? / 2.0,
                    positive("cylinder radius", *radius)?,
                ),
                Pose::from_rotation(Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2)),
            ),
            urdf_rs::Geometry::Capsule { radius, length } => (
                SharedShape::capsule_z(
                    positive("capsule length", *length)? / 2.0,
                    positive("capsule radius", *radius)?,
                ),
                Pose::IDENTITY,
            ),
            urdf_rs::Geometry::Sphere { radius } => (
                SharedShape::ball(positive("sphere radius", *radius)?),
                Pose::IDENTITY,
            ),
            urdf_rs::Geometry::Mesh { filename, .. } => {
                return Err(Error::invalid(
                    source,
                    field(),
                    format!(
                        "mesh geometry `{filename}` is not supported by the Rapier simulator; \
                         use box, cylinder, sphere or capsule collision shapes"
                    ),
                ))
            }
        };
        shapes.push((shape, origin * local));
    }
    Ok(shapes)
}

/// Pairs of links whose shapes overlap at the URDF pose (every joint at 0), by parry3d's
/// intersection test on the shapes the simulator builds: each link's collision shapes, or its
/// visual ones when it has none (a robot simulated without contacts still must not have parts
/// inside each other). A link and its parent are left out: they meet at their joint by
/// construction. Mesh geometry is refused as in [`RapierSimulator::from_urdf`].
pub fn overlapping_links(source: &str, robot: &urdf_rs::Robot) -> Result<Vec<(String, String)>> {
    let mut world: HashMap<&str, Pose> = HashMap::new();
    world.insert(mpcfolio_urdf::root_link(robot), Pose::IDENTITY);
    // Joints may come in any order: sweep until every reachable child is placed.
    loop {
        let mut placed = false;
        for j in &robot.joints {
            if let (Some(parent), false) = (
                world.get(j.parent.link.as_str()).copied(),
                world.contains_key(j.child.link.as_str()),
            ) {
                world.insert(&j.child.link, parent * pose(&j.origin));
                placed = true;
            }
        }
        if !placed {
            break;
        }
    }
    let mut shapes: Vec<(&str, Vec<(SharedShape, Pose)>)> = Vec::new();
    for link in &robot.links {
        let Some(at) = world.get(link.name.as_str()) else {
            continue;
        };
        let mut solid = link.clone();
        if solid.collision.is_empty() {
            solid.collision = link
                .visual
                .iter()
                .map(|v| urdf_rs::Collision {
                    name: v.name.clone(),
                    origin: v.origin.clone(),
                    geometry: v.geometry.clone(),
                })
                .collect();
        }
        let placed = link_shapes(source, &solid)?
            .into_iter()
            .map(|(shape, local)| (shape, *at * local))
            .collect();
        shapes.push((&link.name, placed));
    }
    let adjacent = |a: &str, b: &str| {
        robot.joints.iter().any(|j| {
            (j.parent.link == a && j.child.link == b) || (j.parent.link == b && j.child.link == a)
        })
    };
    let mut out = Vec::new();
    for (i, (a, sa)) in shapes.iter().enumerate() {
        for (b, sb) in &shapes[i + 1..] {
            if adjacent(a, b) {
                continue;
            }
            let hit = sa.iter().any(|(ga, pa)| {
                sb.iter().any(|(gb, pb)| {
                    rapier3d::parry::query::intersection_test(pa, ga.as_ref(), pb, gb.as_ref())
                        .is_ok_and(|r| r.intersecting)
                })
            });
            if hit {
                out.push((a.to_string(), b.to_string()));
            }
        }
    }
    Ok(out)
}

impl RapierSimulator {
    /// Builds the simulator of `robot`; `source` names the URDF file in errors.
    pub fn from_urdf(
        name: &str,
        source: &str,
        robot: &urdf_rs::Robot,
        options: RapierOptions,
    ) -> Result<RapierSimulator> {
        validate_options(name, &options)?;

        let tree = checks::link_tree(source, robot)?;
        let (masses, subtree) = checks::link_masses(source, robot, &tree)?;
        let (moving, state_order) =
            checks::state_order(source, robot, &tree, &options, &masses, &subtree)?;
        let floating = options.floating_base;
        let bounds = checks::control_bounds(name, source, robot, &options, &state_order)?;
        let springs = checks::joint_springs(name, source, robot, &tree, &options, &moving)?;
        let LinkTree {
            link_index,
            root,
            order,
            ..
        } = tree;

        // --- Colliders (checked even without a ground, so a file fails the same way). ---
        let shapes = robot
            .links
            .iter()
            .map(|link| link_shapes(source, link))
            .collect::<Result<Vec<_>>>()?;

        // --- The Rapier world. ---
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut multibodies = MultibodyJointSet::new();
        let mut handles = vec![RigidBodyHandle::invalid(); robot.links.len()];
        let mut poses = vec![Pose::IDENTITY; robot.links.len()];
        // URDF link frame → Rapier body frame: the identity, except at a free root, whose
        // Rapier frame sits at its centre of mass (see `FloatingBase`).
        let mut shifts = vec![Pose::IDENTITY; robot.links.len()];
        let mut floating = floating.then(|| FloatingBase {
            com: robot.links[root].inertial.origin.xyz.0,
            link: root,
            body: RigidBodyHandle::invalid(),
        });
        let root_body = match &floating {
            Some(base) => {
                shifts[root] = Pose::from_translation(-vector(base.com));
                RigidBodyBuilder::dynamic()
            }
            None => RigidBodyBuilder::fixed(),
        };
        handles[root] = bodies.insert(link_body(
            &robot.links[root],
            root_body,
            poses[root],
            shifts[root],
        ));
        if let Some(base) = &mut floating {
            base.body = handles[root];
        }
        for &j in &order {
            let joint = &robot.joints[j];
            let parent = link_index[joint.parent.link.as_str()];
            let child = link_index[joint.child.link.as_str()];
            let origin = shifts[parent] * pose(&joint.origin);
            poses[child] = poses[parent] * origin;
            handles[child] = bodies.insert(link_body(
                &robot.links[child],
                RigidBodyBuilder::dynamic(),
                poses[child],
                shifts[child],
            ));
            let joint_built = multibody_joint(source, joint, origin)?;
            multibodies
                .insert(handles[parent], handles[child], joint_built, false)
                .ok_or_else(|| {
                    Error::invalid(
                        source,
                        format!("joint `{}`", joint.name),
                        "Rapier refused the multibody joint",
                    )
                })?;
        }
        if order.is_empty() {
            // A lone free body: Rapier builds a multibody only from a joint, so weld a massless
            // body to the root (it adds nothing to the mass matrix).
            let weld = bodies.insert(RigidBodyBuilder::dynamic().can_sleep(false));
            multibodies
                .insert(
                    handles[root],
                    weld,
                    GenericJointBuilder::new(JointAxesMask::LOCKED_FIXED_AXES)
                        .contacts_enabled(false)
                        .build(),
                    false,
                )
                .expect("a fixed joint between two new bodies");
        }
        let has_colliders = options.ground.is_some();
        if let Some(height) = options.ground {
            add_ground(
                height,
                options.ground_friction,
                shapes,
                &shifts,
                &handles,
                &mut bodies,
                &mut colliders,
            );
        }

        // Rapier folds the additional mass properties into a body's mass lazily (at the first
        // step); do it now, so accessors and a state's energy see them before any step.
        for &handle in &handles {
            let body = bodies.get_mut(handle).expect("body exists");
            body.recompute_mass_properties_from_colliders(&colliders);
        }

        // --- The multibody: fix the root, then find links and DoFs. ---
        let root_id = *multibodies
            .rigid_body_link(handles[root])
            .expect("the root is in the multibody");
        let index = root_id.multibody;
        {
            let mb = multibodies
                .get_multibody_mut(index)
                .expect("the multibody exists");
            mb.set_self_contacts_enabled(false);
            // Resolves the root (a fixed one's 6 free DoFs go away; a free one keeps them as
            // the first 6) and the link poses.
            mb.forward_kinematics(&bodies, true);
            mb.update_rigid_bodies(&mut bodies, true);
            // Rapier damps every angular DoF by 0.1 by default; a free root is undamped.
            if floating.is_some() {
                for dof in 0..6 {
                    mb.damping_mut()[dof] = 0.0;
                }
            }
        }
        let dofs: Vec<(usize, DofKind, usize, usize, usize)> = state_order
            .iter()
            .map(|&j| {
                let joint = &robot.joints[j];
                let parent = link_index[joint.parent.link.as_str()];
                let child = link_index[joint.child.link.as_str()];
                if joint.joint_type == urdf_rs::JointType::Prismatic {
                    (j, DofKind::Prismatic, 0, child, parent)
                } else {
                    (j, DofKind::Revolute, 3, child, parent)
                }
            })
            .collect();
        let mut built = Vec::with_capacity(dofs.len());
        for (j, kind, axis, child, parent) in dofs {
            let joint = &robot.joints[j];
            let link = multibodies.rigid_body_link(handles[child]).expect("in").id;
            let parent_link = multibodies.rigid_body_link(handles[parent]).expect("in").id;
            let mb = multibodies.get_multibody_mut(index).expect("exists");
            let (stiffness, spring_damping) = springs.get(&j).copied().unwrap_or((0.0, 0.0));
            let damping = spring_damping + joint.dynamics.as_ref().map_or(0.0, |d| d.damping);
            let mb_link = mb.link_mut(link).expect("link exists");
            mb_link.joint.set_spring(axis, stiffness as Real, 0.0);
            let neutral = mb_link.joint;
            let dof = mb_link.assembly_id();
            debug_assert_eq!(neutral.ndofs(), 1);
            // Replaces Rapier's default damping (0.1 on angular DoFs) on every DoF.
            mb.damping_mut()[dof] = damping as Real;
            built.push(Dof {
                joint: joint.name.clone(),
                kind,
                link,
                parent_link,
                child_body: handles[child],
                parent_body: handles[parent],
                parent_moves: parent != root || floating.is_some(),
                axis,
                dof,
                neutral,
            });
        }
        let mb = multibodies.get_multibody(index).expect("exists");
        let base_dofs = if floating.is_some() { 6 } else { 0 };
        assert_eq!(
            mb.ndofs(),
            base_dofs + built.len(),
            "every DoF of the multibody is a state"
        );
        let links = robot
            .links
            .iter()
            .enumerate()
            .map(|(l, link)| LinkInfo {
                name: link.name.clone(),
                body: handles[l],
                link: multibodies.rigid_body_link(handles[l]).expect("in").id,
                moves: l != root || floating.is_some(),
            })
            .collect();

        let params = IntegrationParameters {
            dt: (options.dt / options.substeps as f64) as Real,
            num_solver_iterations: options.solver_iterations,
            // Report blow-ups instead of capping speeds at 400 m/s.
            normalized_max_linear_velocity: Real::MAX,
            // No CCD: the steps are short and CCD would add motion clamping.
            max_ccd_substeps: 0,
            ..IntegrationParameters::default()
        };

        let gravity = vector(options.gravity);
        let state_joints: Vec<String> = built.iter().map(|d| d.joint.clone()).collect();
        let root_name = &robot.links[root].name;
        let base = |prefix: &str, parts: &[&str]| -> Vec<String> {
            match floating {
                Some(_) => parts
                    .iter()
                    .map(|p| format!("{prefix}.{root_name}.{p}"))
                    .collect(),
                None => Vec::new(),
            }
        };
        let mut state_names = base("q", &["x", "y", "z", "qw", "qx", "qy", "qz"]);
        state_names.extend(state_joints.iter().map(|j| format!("q.{j}")));
        state_names.extend(base("qd", &["vx", "vy", "vz", "wx", "wy", "wz"]));
        state_names.extend(state_joints.iter().map(|j| format!("qd.{j}")));
        let system = System::new(
            &state_names.iter().map(String::as_str).collect::<Vec<_>>(),
            &options
                .controls
                .iter()
                .map(String::as_str)
                .collect::<Vec<_>>(),
            options.dt,
        )
        .map_err(|e| e.in_file(source))?;
        Ok(RapierSimulator {
            name: name.to_string(),
            source: source.to_string(),
            system,
            bounds,
            link_forces: options.link_forces.clone(),
            options,
            state_joints,
            template: Template {
                bodies,
                colliders,
                multibodies,
                multibody: index,
                params,
                gravity,
            },
            links,
            dofs: built,
            has_colliders,
            floating,
        })
    }
}

/// Each link's collider shapes on its body, and a ground half-space at `height`.
fn add_ground(
    height: f64,
    friction: f64,
    shapes: Vec<Vec<(SharedShape, Pose)>>,
    shifts: &[Pose],
    handles: &[RigidBodyHandle],
    bodies: &mut RigidBodySet,
    colliders: &mut ColliderSet,
) {
    for (l, shapes) in shapes.into_iter().enumerate() {
        for (shape, local) in shapes {
            colliders.insert_with_parent(
                ColliderBuilder::new(shape)
                    .position(shifts[l] * local)
                    .density(0.0)
                    .friction(friction as Real),
                handles[l],
                bodies,
            );
        }
    }
    let ground =
        bodies.insert(RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, height as Real)));
    colliders.insert_with_parent(
        ColliderBuilder::new(SharedShape::halfspace(Vector::Z)).friction(friction as Real),
        ground,
        bodies,
    );
}

/// The Rapier joint of a URDF joint at `origin` (in the parent's body frame), with its limits.
fn multibody_joint(source: &str, joint: &urdf_rs::Joint, origin: Pose) -> Result<GenericJoint> {
    // The joint frame's x axis is the URDF axis, on both sides, so Rapier's joint
    // coordinate is the URDF joint position with the URDF sign.
    let basis = Pose::from_rotation(Rotation::from_rotation_arc(
        Vector::X,
        vector(joint.axis.xyz.0).normalize(),
    ));
    let (locked, axis) = match joint.joint_type {
        urdf_rs::JointType::Fixed => (JointAxesMask::LOCKED_FIXED_AXES, None),
        urdf_rs::JointType::Prismatic => {
            (JointAxesMask::LOCKED_PRISMATIC_AXES, Some(JointAxis::LinX))
        }
        _ => (JointAxesMask::LOCKED_REVOLUTE_AXES, Some(JointAxis::AngX)),
    };
    let mut builder = GenericJointBuilder::new(locked)
        .local_frame1(origin * basis)
        .local_frame2(basis)
        .contacts_enabled(false);
    let limit = &joint.limit;
    if let Some(axis) = axis {
        let limited = matches!(
            joint.joint_type,
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Prismatic
        );
        if limited && limit.lower.is_finite() && limit.upper.is_finite() {
            if limit.lower < limit.upper {
                builder = builder.limits(axis, [limit.lower as Real, limit.upper as Real]);
            } else if limit.lower > limit.upper {
                return Err(Error::invalid(
                    source,
                    format!("joint `{}` <limit>", joint.name),
                    format!("lower {} > upper {}", limit.lower, limit.upper),
                ));
            }
            // lower == upper (urdf-rs's default for an omitted <limit>): no limit.
        }
    }
    Ok(builder.build())
}

/// A link's Rapier body with the URDF mass, centre of mass and full inertia tensor (rotated
/// into the link frame; Rapier diagonalizes it into principal inertia and axes).
/// `shift` maps the URDF link frame to the body frame (a translation).
fn link_body(
    link: &urdf_rs::Link,
    body: RigidBodyBuilder,
    pose: Pose,
    shift: Pose,
) -> RigidBodyBuilder {
    let inertial = &link.inertial;
    let r = rpy_rotation(inertial.origin.rpy.0).to_rotation_matrix();
    let i = r.matrix() * inertia_matrix(&inertial.inertia) * r.matrix().transpose();
    let mut builder = body
        .can_sleep(false)
        .linear_damping(0.0)
        .angular_damping(0.0)
        .pose(pose);
    if inertial.mass.value > 0.0 || i.iter().any(|&v| v != 0.0) {
        let columns: [[Real; 3]; 3] = [0, 1, 2].map(|c| [0, 1, 2].map(|r| i[(r, c)] as Real));
        let matrix = Matrix::from_cols_array_2d(&columns);
        builder = builder.additional_mass_properties(MassProperties::with_inertia_matrix(
            shift * vector(inertial.origin.xyz.0),
            inertial.mass.value as Real,
            matrix,
        ));
    }
    builder
}

fn validate_options(name: &str, options: &RapierOptions) -> Result<()> {
    if !(options.dt.is_finite() && options.dt > 0.0) {
        return Err(Error::invalid(
            name,
            "dt",
            format!("must be a finite number > 0, got {}", options.dt),
        ));
    }
    if options.substeps == 0 {
        return Err(Error::invalid(
            name,
            "substeps",
            "must be at least 1, got 0",
        ));
    }
    if options.solver_iterations == 0 {
        return Err(Error::invalid(
            name,
            "solver_iterations",
            "must be at least 1, got 0",
        ));
    }
    if !finite3(options.gravity) {
        return Err(Error::invalid(
            name,
            "gravity",
            format!("must be finite, got {:?}", options.gravity),
        ));
    }
    if let Some(height) = options.ground {
        if !height.is_finite() {
            return Err(Error::invalid(
                name,
                "ground",
                format!("must be finite, got {height}"),
            ));
        }
    }
    if !(options.ground_friction.is_finite() && options.ground_friction >= 0.0) {
        return Err(Error::invalid(
            name,
            "ground_friction",
            format!(
                "must be a finite number >= 0, got {}",
                options.ground_friction
            ),
        ));
    }
    Ok(())
}

impl RapierSimulator {
    /// The URDF file name this simulator was built from.
    pub fn source(&self) -> &str {
        &self.source
    }

    pub fn options(&self) -> &RapierOptions {
        &self.options
    }

    /// The joints of the state, in order: `x[i]` is the position of joint i and
    /// `x[n + i]` its velocity, n = `state_joint_names().len()`.
    pub fn state_joint_names(&self) -> &[String] {
        &self.state_joints
    }

    /// The names of the URDF links, in URDF order.
    pub fn link_names(&self) -> impl Iterator<Item = &str> {
        self.links.iter().map(|l| l.name.as_str())
    }

    fn body(&self, link: &str) -> Option<&RigidBody> {
        let info = self.links.iter().find(|l| l.name == link)?;
        self.template.bodies.get(info.body)
    }

    /// The mass of a link's Rapier body (None for an unknown link).
    pub fn link_mass(&self, link: &str) -> Option<f64> {
        self.body(link)
            .map(|b| b.mass_properties().local_mprops.mass() as f64)
    }

    /// The centre of mass of a link's Rapier body in the URDF link frame.
    pub fn link_com(&self, link: &str) -> Option<[f64; 3]> {
        let shift = match &self.floating {
            Some(base) if self.links[base.link].name == link => base.com,
            _ => [0.0; 3],
        };
        self.body(link).map(|b| {
            let c = array(b.mass_properties().local_mprops.local_com);
            [c[0] + shift[0], c[1] + shift[1], c[2] + shift[2]]
        })
    }

    /// The root link when the robot has a floating base: then the state starts with its pose
    /// `q.<root>.{x,y,z,qw,qx,qy,qz}` (URDF link frame in the world, unit quaternion) and its
    /// velocities start with `qd.<root>.{vx,vy,vz,wx,wy,wz}` (the link origin's velocity and
    /// the angular velocity, both in world axes), before the joints'.
    pub fn floating_base(&self) -> Option<&str> {
        let base = self.floating.as_ref()?;
        Some(self.links[base.link].name.as_str())
    }

    /// Lengths of the base parts of the state: (positions, velocities), (7, 6) or (0, 0).
    pub(crate) fn base_len(&self) -> (usize, usize) {
        if self.floating.is_some() {
            (7, 6)
        } else {
            (0, 0)
        }
    }

    /// The inertia tensor about the centre of mass of a link's Rapier body, in the link frame
    /// (rebuilt from Rapier's principal inertia and principal axes).
    pub fn link_inertia(&self, link: &str) -> Option<[[f64; 3]; 3]> {
        self.body(link).map(|b| {
            let m = b
                .mass_properties()
                .local_mprops
                .reconstruct_inertia_matrix();
            let cols = [m.x_axis, m.y_axis, m.z_axis];
            let mut out = [[0.0; 3]; 3];
            for (c, col) in cols.iter().enumerate() {
                for (r, v) in array(*col).into_iter().enumerate() {
                    out[r][c] = v;
                }
            }
            out
        })
    }

    /// Kinetic plus gravitational potential energy at state x (potential zero at z = 0),
    /// from the Rapier bodies' masses, poses and velocities (on a fresh session).
    pub fn total_energy(&self, x: &[f64]) -> f64 {
        self.rapier_session().total_energy(x)
    }

    /// A session on its own Rapier world, cloned from the shared description.
    pub fn rapier_session(&self) -> RapierSession<'_> {
        RapierSession::new(self)
    }
}

impl Simulator for RapierSimulator {
    fn name(&self) -> &str {
        &self.name
    }
    fn system(&self) -> &System {
        &self.system
    }
    fn control_bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }
    fn session(&self) -> Result<Box<dyn SimSession + '_>> {
        Ok(Box::new(self.rapier_session()))
    }
}

mod checks;
use checks::LinkTree;

#[cfg(test)]
mod tests;
