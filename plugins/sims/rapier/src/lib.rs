//! URDF robots simulated on Rapier 0.36 as reduced-coordinate multibodies
//! (`MultibodyJointSet`), behind the `Simulator` plugin traits.
//!
//! * The URDF root link is fixed to the world, or free (`RapierOptions::floating_base`: 6
//!   DoFs, its pose and twist lead the state); every other link is a dynamic body of one
//!   multibody, joined by its URDF joint (revolute, continuous, prismatic or fixed).
//! * Masses and inertias come from the URDF `<inertial>` elements (mass, origin, full tensor,
//!   diagonalized by `MassProperties::with_inertia_matrix`); colliders (from `<collision>`
//!   boxes, cylinders, spheres and capsules, used only for ground contact) have zero density.
//!   A collision mesh is an error (even without a ground); `<visual>` elements are ignored.
//! * Joint limits of revolute and prismatic joints are Rapier joint limits. Joint springs and
//!   dampers (`JointSpring`, URDF `<dynamics damping>`) use Rapier's implicit multibody joint
//!   springs (`MultibodyJoint::set_spring`) and per-DoF damping (`Multibody::damping_mut`).
//!   `<dynamics friction>`, mimic joints and velocity limits are ignored.
//! * State = [base pose], joint positions of the controlled joints (in `controls` order),
//!   then of the other moving joints (URDF order), then [base twist] and the velocities in
//!   the same order: `q.<joint>`, `qd.<joint>`. A floating base's pose is
//!   `q.<root>.{x,y,z,qw,qx,qy,qz}`, its twist `qd.<root>.{vx,vy,vz,wx,wy,wz}` (URDF root link
//!   origin; world axes), as MuJoCo's free joint but with the angular velocity in world axes.
//!   Controls are generalized forces (torque or force) on the named joints.
//! * Angles follow the URDF convention: a positive angle rotates the child right-handedly
//!   about the joint `<axis>`, a positive prismatic position moves it along the axis, and zero
//!   is the pose the URDF describes.
//!
//! The builder is our own, not `rapier3d-urdf` 0.36: that crate reads urdf-rs 0.9 (we use
//! 0.10), drops mesh colliders silently (a log line), ignores `<dynamics>` and effort limits,
//! rewrites the link tree (it merges empty fixed links) so links and joints no longer map one
//! to one to names, and leaves Rapier's default joint damping (0.1 on every angular DoF) in
//! place, which would add friction that no URDF asked for.
//!
//! Rapier runs in `f32` (`rapier3d`, not `rapier3d-f64`); our interface is `f64`. All
//! conversions between our arrays and Rapier's glam/nalgebra types stay in this crate.

mod builder;
mod session;

pub use builder::{overlapping_links, RapierSimulator};
pub use session::RapierSession;

use std::sync::Arc;

/// External forces on the links, e.g. buoyancy and drag of a soft arm in water.
pub trait LinkForces: Send + Sync {
    /// The world-frame force on `link` at its centre of mass, given the world position and
    /// velocity of that centre of mass. Called for every moving link before each Rapier step.
    fn forces(&self, link: &str, position: [f64; 3], velocity: [f64; 3]) -> [f64; 3];
}

/// A passive joint spring and damper: τ = −stiffness·q − damping·q̇ on `joint`.
#[derive(Clone, Debug, PartialEq)]
pub struct JointSpring {
    pub joint: String,
    /// N·m/rad (revolute) or N/m (prismatic); the rest position is q = 0.
    pub stiffness: f64,
    /// N·m·s/rad or N·s/m, added to the URDF `<dynamics damping>` of the joint.
    pub damping: f64,
}

/// How to simulate a URDF robot.
#[derive(Clone)]
pub struct RapierOptions {
    /// Time between two states, s.
    pub dt: f64,
    /// Rapier steps per time step; each is dt/substeps long.
    pub substeps: usize,
    /// Rapier solver iterations per Rapier step. Rapier's solver substeps its dynamics once
    /// per iteration, with the external forces (controls, `link_forces`) held from the start of
    /// the step. 1 (the default) re-evaluates every force at every integration step; raise it
    /// only for stiff contacts.
    pub solver_iterations: usize,
    /// World-frame gravity, m/s² (URDF robots are z-up: [0, 0, −9.81]).
    pub gravity: [f64; 3],
    /// The actuated joints (non-fixed URDF joints), in control order.
    pub controls: Vec<String>,
    /// Per-control (lower, upper) generalized force bounds; None = ±`<limit effort>`.
    pub control_bounds: Option<Vec<(f64, f64)>>,
    /// Height of a ground plane z = ground (normal +z); None = no ground and no colliders.
    pub ground: Option<f64>,
    /// Coulomb friction coefficient of link colliders and the ground.
    pub ground_friction: f64,
    /// Passive springs and dampers on joints.
    pub joint_springs: Vec<JointSpring>,
    /// External forces on links, applied before each Rapier step.
    pub link_forces: Option<Arc<dyn LinkForces>>,
    /// The root link moves freely (6 DoFs, its pose and twist lead the state) instead of
    /// being fixed to the world.
    pub floating_base: bool,
}

impl Default for RapierOptions {
    fn default() -> Self {
        RapierOptions {
            dt: 0.01,
            substeps: 10,
            solver_iterations: 1,
            gravity: [0.0, 0.0, -9.81],
            controls: Vec::new(),
            control_bounds: None,
            ground: None,
            ground_friction: 1.0,
            joint_springs: Vec::new(),
            link_forces: None,
            floating_base: false,
        }
    }
}

impl std::fmt::Debug for RapierOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RapierOptions")
            .field("dt", &self.dt)
            .field("substeps", &self.substeps)
            .field("solver_iterations", &self.solver_iterations)
            .field("gravity", &self.gravity)
            .field("controls", &self.controls)
            .field("control_bounds", &self.control_bounds)
            .field("ground", &self.ground)
            .field("ground_friction", &self.ground_friction)
            .field("joint_springs", &self.joint_springs)
            .field("floating_base", &self.floating_base)
            .field(
                "link_forces",
                &self.link_forces.as_ref().map(|_| "dyn LinkForces"),
            )
            .finish()
    }
}
