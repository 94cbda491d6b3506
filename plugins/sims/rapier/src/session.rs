//! One thread's Rapier world and the step x_{t+1} = f(x_t, u_t).

use crate::builder::{array, vector, DofKind, RapierSimulator, Template};
use mpcfolio_core::plugin::{SimSession, Simulator, StepStatus};
use rapier3d::prelude::*;

/// Everything Rapier steps, owned by one session.
struct World {
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad_phase: DefaultBroadPhase,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibodies: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
}

impl World {
    fn new(template: &Template) -> World {
        World {
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: DefaultBroadPhase::default(),
            narrow_phase: NarrowPhase::new(),
            bodies: template.bodies.clone(),
            colliders: template.colliders.clone(),
            impulse_joints: ImpulseJointSet::new(),
            multibodies: template.multibodies.clone(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
        }
    }
}

/// A session: its own Rapier world, cloned from the simulator's description.
pub struct RapierSession<'s> {
    sim: &'s RapierSimulator,
    world: World,
    /// The state this session produced last: a step from it continues Rapier's warm starts
    /// (contact impulses, contact manifolds); a step from anywhere else starts cold from a
    /// freshly cloned world when the world has colliders, so x_{t+1} depends on (x_t, u_t) and
    /// this trajectory's history only, never on another trajectory run on the same session.
    last: Vec<f64>,
    /// No Rapier step has run since the world was cloned.
    fresh: bool,
    /// A step went non-finite: Rapier may have disabled bodies, so the world must be recloned.
    tainted: bool,
    /// Whether user forces are set on the bodies (they persist until reset).
    forces_set: bool,
    tau: Vec<Real>,
    /// The multibody's link poses are stale: the state was set without Rapier's forward
    /// kinematics (the next Rapier step starts with its own), and `poses` holds them instead.
    stale_poses: bool,
    /// World poses of the multibody links (by link id) while `stale_poses`.
    poses: Vec<Pose>,
}

impl<'s> RapierSession<'s> {
    pub(crate) fn new(sim: &'s RapierSimulator) -> Self {
        RapierSession {
            sim,
            world: World::new(&sim.template),
            last: vec![f64::NAN; sim.system().n()],
            fresh: true,
            tainted: false,
            forces_set: false,
            tau: vec![0.0; sim.system().m()],
            stale_poses: false,
            poses: Vec::with_capacity(sim.links.len()),
        }
    }

    fn multibody(&self) -> &Multibody {
        self.world
            .multibodies
            .get_multibody(self.sim.template.multibody)
            .expect("the multibody exists")
    }

    /// Sets joint positions and velocities from x. Each joint is reset to its neutral copy and
    /// displaced by q, so the coordinates are exactly f32(x) whatever ran before (no
    /// `q_old + (q − q_old)` rounding).
    ///
    /// Rapier's step starts with its own forward kinematics (writing the link poses and world
    /// mass properties to the bodies), and its solver sets the bodies' velocities from the
    /// generalized ones (J·q̇) before the dynamics read them (only the sleep bookkeeping sees
    /// the old ones, and our bodies never sleep). So without colliders the step needs nothing
    /// but the coordinates, and `apply_forces` needs the link poses for the torque axes: they
    /// go to `poses` (forward kinematics without Rapier's Jacobians, which are O(links²)).
    /// `kinematics` (or link forces, which read the Jacobians, or colliders) runs Rapier's
    /// forward kinematics instead; with colliders the body poses follow, with Rapier's change
    /// tracking, which moves the colliders for the step's contacts. Either way the step's
    /// result is bit-for-bit the same.
    ///
    /// A floating base's pose goes to the root body: Rapier's step (and the forward kinematics
    /// here) takes a free root's joint coordinates from its body's pose.
    fn set_state(&mut self, x: &[f64], kinematics: bool) {
        let sim = self.sim;
        let (bq, bv) = sim.base_len();
        let nq = bq + sim.dofs.len();
        let world = &mut self.world;
        let root_pose = sim.floating.as_ref().map(|base| {
            let (pose, twist) = base.to_rapier(&x[..7], &x[nq..nq + 6]);
            world.bodies[base.body].set_position(pose, false);
            (pose, twist)
        });
        let mb = world
            .multibodies
            .get_multibody_mut(self.sim.template.multibody)
            .expect("the multibody exists");
        for (i, dof) in self.sim.dofs.iter().enumerate() {
            let link = mb.link_mut(dof.link).expect("link exists");
            link.joint = dof.neutral;
            link.joint.apply_displacement(&[x[bq + i] as Real]);
        }
        {
            let mut v = mb.generalized_velocity_mut();
            if let Some((_, twist)) = root_pose {
                for (k, t) in twist.iter().enumerate() {
                    v[k] = *t;
                }
            }
            for (i, dof) in self.sim.dofs.iter().enumerate() {
                v[dof.dof] = x[nq + bv + i] as Real;
            }
        }
        if kinematics || sim.has_colliders || sim.link_forces.is_some() {
            mb.forward_kinematics(&world.bodies, root_pose.is_some());
            if sim.has_colliders {
                mb.update_rigid_bodies(&mut world.bodies, false);
            }
            self.stale_poses = false;
        } else {
            // Rapier's forward kinematics without the Jacobians (links come after their parent).
            self.poses.clear();
            for link in mb.links() {
                let local = link.joint().body_to_parent();
                let pose = match (link.parent_id(), root_pose) {
                    (Some(parent), _) => self.poses[parent] * local,
                    (None, Some((root, _))) => root,
                    (None, None) => local,
                };
                self.poses.push(pose);
            }
            self.stale_poses = true;
        }
    }

    fn read_state(&self, x: &mut [f64]) {
        let (bq, bv) = self.sim.base_len();
        let nq = bq + self.sim.dofs.len();
        let mb = self.multibody();
        let v = mb.generalized_velocity();
        if let Some(base) = &self.sim.floating {
            let root = mb.root().joint();
            let (pose, twist) = x.split_at_mut(nq);
            base.read_rapier(
                root.coords(),
                root.joint_rot(),
                &v.as_slice()[..6],
                &mut pose[..7],
                &mut twist[..6],
            );
        }
        for (i, dof) in self.sim.dofs.iter().enumerate() {
            let link = mb.link(dof.link).expect("link exists");
            x[bq + i] = link.joint().coords()[dof.axis] as f64;
            x[nq + bv + i] = v[dof.dof] as f64;
        }
    }

    /// Sets the user forces of one Rapier step: the controls as equal and opposite wrenches on
    /// each joint's child and parent (a pure generalized force on that joint alone), plus the
    /// link forces at the centres of mass.
    fn apply_forces(&mut self) {
        let sim = self.sim;
        let world = &mut self.world;
        if self.forces_set {
            for link in sim.links.iter().filter(|l| l.moves) {
                let body = &mut world.bodies[link.body];
                body.reset_forces(false);
                body.reset_torques(false);
            }
            self.forces_set = false;
        }
        let mb = world
            .multibodies
            .get_multibody(sim.template.multibody)
            .expect("the multibody exists");
        let poses = &self.poses;
        let stale = self.stale_poses;
        let pose = |link: usize| {
            if stale {
                poses[link]
            } else {
                *mb.link(link).expect("link exists").local_to_world()
            }
        };
        for (dof, &tau) in sim.dofs.iter().zip(&self.tau) {
            if tau == 0.0 {
                continue;
            }
            let axis =
                pose(dof.parent_link).rotation * dof.neutral.data.local_frame1.rotation * Vector::X;
            match dof.kind {
                DofKind::Revolute => {
                    world.bodies[dof.child_body].add_torque(axis * tau, false);
                    if dof.parent_moves {
                        world.bodies[dof.parent_body].add_torque(-axis * tau, false);
                    }
                }
                DofKind::Prismatic => {
                    // The reaction acts on the parent along the same line (through the child's
                    // centre of mass), so it adds no moment about any other joint.
                    let force = axis * tau;
                    world.bodies[dof.child_body].add_force(force, false);
                    if dof.parent_moves {
                        let child_com = com(&world.bodies, &pose(dof.link), dof.child_body);
                        let parent_com =
                            com(&world.bodies, &pose(dof.parent_link), dof.parent_body);
                        let parent_body = &mut world.bodies[dof.parent_body];
                        parent_body.add_force(-force, false);
                        parent_body.add_torque(-(child_com - parent_com).cross(force), false);
                    }
                }
            }
            self.forces_set = true;
        }
        if let Some(forces) = &sim.link_forces {
            // set_state ran Rapier's forward kinematics: the Jacobians are current.
            debug_assert!(!stale);
            for link in sim.links.iter().filter(|l| l.moves) {
                let position = com(&world.bodies, &pose(link.link), link.body);
                let (velocity, _) = link_velocity(mb, link.link);
                let f = forces.forces(&link.name, array(position), array(velocity));
                if f != [0.0; 3] {
                    world.bodies[link.body].add_force(vector(f), false);
                    self.forces_set = true;
                }
            }
        }
    }

    fn rapier_step(&mut self) {
        let t = &self.sim.template;
        let w = &mut self.world;
        w.pipeline.step(
            t.gravity,
            &t.params,
            &mut w.islands,
            &mut w.broad_phase,
            &mut w.narrow_phase,
            &mut w.bodies,
            &mut w.colliders,
            &mut w.impulse_joints,
            &mut w.multibodies,
            &mut w.soft_bodies,
            &mut w.ccd,
            &(),
            &(),
        );
        self.fresh = false;
        self.stale_poses = false;
    }

    /// Kinetic plus gravitational potential energy at x (potential zero at z = 0), from the
    /// Rapier bodies' masses and inertias and the link velocities J·q̇ after setting x.
    pub fn total_energy(&mut self, x: &[f64]) -> f64 {
        assert_eq!(x.len(), self.last.len(), "state length");
        self.set_state(x, true);
        self.last.fill(f64::NAN);
        let g = self.sim.options().gravity;
        let mb = self.multibody();
        let mut energy = 0.0;
        for link in self.sim.links.iter().filter(|l| l.moves) {
            let body = &self.world.bodies[link.body];
            let mprops = &body.mass_properties().local_mprops;
            let m = mprops.mass() as f64;
            let (v, w) = link_velocity(mb, link.link);
            let ltw = mb.link(link.link).expect("link exists").local_to_world();
            let c = array(*ltw * mprops.local_com);
            // ½ ωᵀ I ω with I in the link frame: rotate ω into it.
            let w_local = ltw.rotation.inverse() * w;
            let iw = mprops.reconstruct_inertia_matrix() * w_local;
            let v = array(v);
            energy += 0.5 * m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
                + 0.5 * (w_local.dot(iw) as f64)
                - m * (g[0] * c[0] + g[1] * c[1] + g[2] * c[2]);
        }
        energy
    }
}

/// World position of a link's centre of mass, from the link's world pose.
fn com(bodies: &RigidBodySet, link_to_world: &Pose, body: RigidBodyHandle) -> Vector {
    *link_to_world * bodies[body].mass_properties().local_mprops.local_com
}

/// World linear velocity of a link's centre of mass and its angular velocity: J·q̇ with the
/// body Jacobian of the last forward kinematics.
fn link_velocity(mb: &Multibody, link: usize) -> (Vector, Vector) {
    let j = mb.body_jacobian(link);
    let v = j * mb.generalized_velocity();
    (Vector::new(v[0], v[1], v[2]), Vector::new(v[3], v[4], v[5]))
}

impl SimSession for RapierSession<'_> {
    fn step(&mut self, x: &[f64], u: &[f64], x_next: &mut [f64]) -> StepStatus {
        let sim = self.sim;
        assert_eq!(x.len(), self.last.len(), "state length");
        assert_eq!(x_next.len(), self.last.len(), "next state length");
        assert_eq!(u.len(), self.tau.len(), "control length");
        let names = &sim.system().state_names;
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            x_next.fill(f64::NAN);
            self.last.fill(f64::NAN);
            return StepStatus::Unstable(format!("non-finite state {} = {}", names[i], x[i]));
        }
        if let Some(i) = u.iter().position(|v| !v.is_finite()) {
            x_next.fill(f64::NAN);
            self.last.fill(f64::NAN);
            return StepStatus::Unstable(format!(
                "non-finite control {} = {}",
                sim.system().control_names[i],
                u[i]
            ));
        }
        if sim.floating.is_some() && x[3..7].iter().all(|&q| q == 0.0) {
            x_next.fill(f64::NAN);
            self.last.fill(f64::NAN);
            return StepStatus::Unstable(format!(
                "the base orientation {}..{} is a zero quaternion",
                names[3], names[6]
            ));
        }
        let continuing = x
            .iter()
            .zip(&self.last)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        if !continuing {
            if (sim.has_colliders || self.tainted) && !self.fresh {
                self.world = World::new(&sim.template);
                self.fresh = true;
                self.forces_set = false;
            }
            self.tainted = false;
            self.set_state(x, false);
        }
        for ((tau, &u), &(lo, hi)) in self.tau.iter_mut().zip(u).zip(sim.control_bounds()) {
            *tau = u.clamp(lo, hi) as Real;
        }
        for _ in 0..sim.options().substeps {
            self.apply_forces();
            self.rapier_step();
            let quarantine = self.world.pipeline.quarantine();
            if !quarantine.is_empty() {
                let bodies: Vec<&str> = sim
                    .links
                    .iter()
                    .filter(|l| quarantine.bodies().contains(&l.body))
                    .map(|l| l.name.as_str())
                    .collect();
                self.read_state(x_next);
                self.last.fill(f64::NAN);
                self.tainted = true;
                return StepStatus::Unstable(format!(
                    "Rapier disabled links with non-finite poses or velocities: {}",
                    bodies.join(", ")
                ));
            }
        }
        self.read_state(x_next);
        if let Some(i) = x_next.iter().position(|v| !v.is_finite()) {
            self.last.fill(f64::NAN);
            self.tainted = true;
            return StepStatus::Unstable(format!(
                "non-finite state after the step: {} = {}",
                names[i], x_next[i]
            ));
        }
        self.last.copy_from_slice(x_next);
        StepStatus::Ok
    }
}
