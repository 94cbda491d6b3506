//! Steps per second of revolute chains: a raw Rapier peer against our `RapierSimulator`
//! session (continuing its own output, and cold from a state that differs every step).
//!
//! `cargo bench -p mpcfolio-sim-rapier --bench rapier_rate`
//!
//! * **raw**: the same chain built directly with Rapier's API (`MultibodyJointSet`, revolute
//!   joints about y, the same masses and inertias, no colliders, the same integration
//!   parameters), stepping `PhysicsPipeline::step` and applying the joint torques as our
//!   crate does (equal and opposite torques on each joint's child and parent, reset every
//!   step), but never setting the state: it simply continues.
//! * **ours, continuing**: a `RapierSession` stepping its own output.
//! * **ours, cold**: the same trajectory, but each step's input has its last f64 bit flipped,
//!   so it is not the session's last output and goes through the set-state path (it rounds to
//!   the same f32 state, so without contacts the trajectory is bit-for-bit the continuing
//!   one, which the bench checks).
//!
//! One step = one Rapier pipeline step (dt 1 ms, 1 substep, 1 solver iteration). The paths
//! are measured in interleaved blocks (each block from the same initial state, on a fresh
//! world or session); the table shows the median rate over the blocks and the min–max spread.
//!
//! Environment: `RAPIER_RATE_REPS` (blocks per path, default 15), `RAPIER_RATE_STEPS` (steps
//! per block, default 5000), `RAPIER_RATE_ONLY` (`raw`, `cont` or `cold`: measure one path
//! only, for profiling), `RAPIER_RATE_LINKS` (e.g. `10`: one chain only),
//! `RAPIER_RATE_VARIANTS=1` (also measure raw peers with other Rapier settings).

use mpcfolio_core::plugin::{SimSession, StepStatus};
use mpcfolio_sim_rapier::{RapierOptions, RapierSimulator};
use rapier3d::prelude::*;
use std::hint::black_box;
use std::time::Instant;

const DT: f64 = 0.001;
const GRAVITY: f64 = 9.81;
const MASS: f64 = 1.0;
const LENGTH: f64 = 0.3;

/// Inertia of a uniform rod about its centre, across the rod.
fn rod_inertia() -> f64 {
    MASS * LENGTH * LENGTH / 12.0
}

/// A serial chain `world` → link1 → … → linkN with continuous joints about y, hanging along
/// −z at q = 0 (the chain of the physics tests, with uniform 1 kg, 0.3 m rods).
fn chain_urdf(links: usize) -> String {
    let i = rod_inertia();
    let mut s = String::from("<robot name=\"chain\">\n  <link name=\"world\"/>\n");
    for n in 1..=links {
        s += &format!(
            "  <link name=\"link{n}\"><inertial><origin xyz=\"0 0 {}\"/><mass value=\"{MASS}\"/>\
             <inertia ixx=\"{i}\" ixy=\"0\" ixz=\"0\" iyy=\"{i}\" iyz=\"0\" izz=\"{}\"/>\
             </inertial></link>\n",
            -LENGTH / 2.0,
            i * 0.01
        );
        let parent = if n == 1 {
            "world".to_string()
        } else {
            format!("link{}", n - 1)
        };
        let z = if n == 1 { 0.0 } else { -LENGTH };
        s += &format!(
            "  <joint name=\"j{n}\" type=\"continuous\"><parent link=\"{parent}\"/>\
             <child link=\"link{n}\"/><origin xyz=\"0 0 {z}\"/><axis xyz=\"0 1 0\"/>\
             <limit effort=\"5\" velocity=\"100\"/></joint>\n"
        );
    }
    s + "</robot>\n"
}

/// The initial state: joint 1 at 0.5 rad, the rest hanging, at rest.
fn initial_state(links: usize) -> Vec<f64> {
    let mut x = vec![0.0; 2 * links];
    x[0] = 0.5;
    x
}

/// Constant joint torques, within the effort limit, alternating in sign.
fn torques(links: usize) -> Vec<f64> {
    (0..links)
        .map(|i| if i % 2 == 0 { 0.3 } else { -0.2 })
        .collect()
}

fn ours(links: usize) -> RapierSimulator {
    let robot = urdf_rs::read_from_string(&chain_urdf(links)).expect("the bench URDF parses");
    RapierSimulator::from_urdf(
        "chain",
        "chain.urdf",
        &robot,
        RapierOptions {
            dt: DT,
            substeps: 1,
            solver_iterations: 1,
            gravity: [0.0, 0.0, -GRAVITY],
            controls: (1..=links).map(|n| format!("j{n}")).collect(),
            ..RapierOptions::default()
        },
    )
    .expect("the bench chain builds")
}

/// The integration parameters of our session (see `RapierSimulator::from_urdf`).
fn our_params() -> IntegrationParameters {
    IntegrationParameters {
        dt: DT as Real,
        num_solver_iterations: 1,
        normalized_max_linear_velocity: Real::MAX,
        max_ccd_substeps: 0,
        ..IntegrationParameters::default()
    }
}

/// The raw Rapier chain (never stepped: every block clones it).
#[derive(Clone)]
struct RawTemplate {
    bodies: RigidBodySet,
    multibodies: MultibodyJointSet,
    /// Per joint: child body, parent body, whether the parent moves, child and parent link ids.
    joints: Vec<(RigidBodyHandle, RigidBodyHandle, bool, usize, usize)>,
    index: MultibodyIndex,
}

fn raw_template(links: usize, x0: &[f64]) -> RawTemplate {
    let mut bodies = RigidBodySet::new();
    let mut multibodies = MultibodyJointSet::new();
    let i = rod_inertia() as Real;
    let root = bodies.insert(RigidBodyBuilder::fixed());
    let mut handles = vec![root];
    for n in 1..=links {
        let body = RigidBodyBuilder::dynamic()
            .can_sleep(false)
            .linear_damping(0.0)
            .angular_damping(0.0)
            .translation(Vector::new(0.0, 0.0, -LENGTH as Real * (n - 1) as Real))
            .additional_mass_properties(MassProperties::new(
                Vector::new(0.0, 0.0, -(LENGTH / 2.0) as Real),
                MASS as Real,
                Vector::new(i, i, i * 0.01),
            ));
        let child = bodies.insert(body);
        let z = if n == 1 { 0.0 } else { -LENGTH as Real };
        let joint = RevoluteJointBuilder::new(Vector::Y)
            .local_anchor1(Vector::new(0.0, 0.0, z))
            .contacts_enabled(false);
        multibodies
            .insert(handles[n - 1], child, joint, false)
            .expect("Rapier accepts the joint");
        handles.push(child);
    }
    let colliders = ColliderSet::new();
    for &h in &handles {
        bodies[h].recompute_mass_properties_from_colliders(&colliders);
    }
    let index = multibodies
        .rigid_body_link(root)
        .expect("the root is in the multibody")
        .multibody;
    let link_id = |mbs: &MultibodyJointSet, h| mbs.rigid_body_link(h).expect("in").id;
    let joints: Vec<_> = (1..=links)
        .map(|n| {
            (
                handles[n],
                handles[n - 1],
                n > 1,
                link_id(&multibodies, handles[n]),
                link_id(&multibodies, handles[n - 1]),
            )
        })
        .collect();
    {
        let mb = multibodies.get_multibody_mut(index).expect("exists");
        mb.set_self_contacts_enabled(false);
        mb.forward_kinematics(&bodies, true);
        // No joint damping (Rapier's default is 0.1 on angular DoFs).
        mb.damping_mut().fill(0.0);
        // The initial state, once (the blocks then simply continue).
        for (k, &(_, _, _, link, _)) in joints.iter().enumerate() {
            let link = mb.link_mut(link).expect("link");
            link.joint.apply_displacement(&[x0[k] as Real]);
        }
        let dofs: Vec<usize> = joints
            .iter()
            .map(|&(_, _, _, link, _)| mb.link(link).expect("link").assembly_id())
            .collect();
        let mut v = mb.generalized_velocity_mut();
        for (k, &dof) in dofs.iter().enumerate() {
            v[dof] = x0[links + k] as Real;
        }
        mb.forward_kinematics(&bodies, false);
        mb.update_rigid_bodies(&mut bodies, true);
    }
    RawTemplate {
        bodies,
        multibodies,
        joints,
        index,
    }
}

/// One raw Rapier world.
struct Raw {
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
    joints: Vec<(RigidBodyHandle, RigidBodyHandle, bool, usize, usize)>,
    index: MultibodyIndex,
    params: IntegrationParameters,
    gravity: Vector,
    tau: Vec<Real>,
}

impl Raw {
    fn new(t: &RawTemplate, params: IntegrationParameters, tau: &[f64]) -> Raw {
        Raw {
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: DefaultBroadPhase::default(),
            narrow_phase: NarrowPhase::new(),
            bodies: t.bodies.clone(),
            colliders: ColliderSet::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibodies: t.multibodies.clone(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            joints: t.joints.clone(),
            index: t.index,
            params,
            gravity: Vector::new(0.0, 0.0, -GRAVITY as Real),
            tau: tau.iter().map(|&t| t as Real).collect(),
        }
    }

    /// One Rapier step under the joint torques, applied as our crate applies them.
    fn step(&mut self) {
        let mb = self
            .multibodies
            .get_multibody(self.index)
            .expect("the multibody exists");
        // Every moving link is the child of one joint.
        for &(child, _, _, _, _) in &self.joints {
            let body = &mut self.bodies[child];
            body.reset_forces(false);
            body.reset_torques(false);
        }
        for (&(child, parent, parent_moves, link, parent_link), &tau) in
            self.joints.iter().zip(&self.tau)
        {
            let frame1 = mb.link(link).expect("link").joint.data.local_frame1;
            let axis = mb.link(parent_link).expect("link").local_to_world().rotation
                * frame1.rotation
                * Vector::X;
            self.bodies[child].add_torque(axis * tau, false);
            if parent_moves {
                self.bodies[parent].add_torque(-axis * tau, false);
            }
        }
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibodies,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    fn state(&self) -> Vec<f64> {
        let mb = self.multibodies.get_multibody(self.index).expect("exists");
        let v = mb.generalized_velocity();
        let n = self.joints.len();
        let mut x = vec![0.0; 2 * n];
        for (k, &(_, _, _, link, _)) in self.joints.iter().enumerate() {
            let link = mb.link(link).expect("link");
            x[k] = link.joint().coords()[3] as f64;
            x[n + k] = v[link.assembly_id()] as f64;
        }
        x
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Path {
    Raw,
    Continuing,
    Cold,
}

impl Path {
    fn key(self) -> &'static str {
        match self {
            Path::Raw => "raw",
            Path::Continuing => "cont",
            Path::Cold => "cold",
        }
    }
    fn label(self) -> &'static str {
        match self {
            Path::Raw => "raw Rapier peer",
            Path::Continuing => "ours, continuing",
            Path::Cold => "ours, cold (set-state every step)",
        }
    }
}

/// One timed block: `steps` steps from `x0`; the rate (steps/s) and the final state.
fn block_raw(t: &RawTemplate, params: IntegrationParameters, u: &[f64], steps: usize) -> (f64, Vec<f64>) {
    let mut raw = Raw::new(t, params, u);
    let start = Instant::now();
    for _ in 0..steps {
        raw.step();
    }
    let elapsed = start.elapsed().as_secs_f64();
    black_box(&raw.bodies);
    (steps as f64 / elapsed, raw.state())
}

fn block_ours(
    sim: &RapierSimulator,
    x0: &[f64],
    u: &[f64],
    steps: usize,
    cold: bool,
) -> (f64, Vec<f64>) {
    let mut session = sim.rapier_session();
    let mut x = x0.to_vec();
    let mut next = vec![0.0; x.len()];
    let start = Instant::now();
    for _ in 0..steps {
        let status = session.step(&x, u, &mut next);
        debug_assert_eq!(status, StepStatus::Ok);
        black_box(&status);
        std::mem::swap(&mut x, &mut next);
        if cold {
            // Not the session's last output, but the same f32 state.
            x[0] = f64::from_bits(x[0].to_bits() ^ 1);
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    if cold {
        x[0] = f64::from_bits(x[0].to_bits() ^ 1);
    }
    (steps as f64 / elapsed, x)
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

struct Stats {
    median: f64,
    min: f64,
    max: f64,
}

fn stats(rates: &[f64]) -> Stats {
    let mut r = rates.to_vec();
    r.sort_by(|a, b| a.total_cmp(b));
    let mid = r.len() / 2;
    let median = if r.len() % 2 == 1 {
        r[mid]
    } else {
        0.5 * (r[mid - 1] + r[mid])
    };
    Stats {
        median,
        min: r[0],
        max: r[r.len() - 1],
    }
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// Raw peers with other Rapier settings (same chain, torques and dt).
fn variants() -> Vec<(&'static str, IntegrationParameters)> {
    let ours = our_params();
    vec![
        ("raw, our params (as above)", ours),
        (
            "raw, IntegrationParameters::default() but dt and 1 solver iteration",
            IntegrationParameters {
                dt: DT as Real,
                num_solver_iterations: 1,
                ..IntegrationParameters::default()
            },
        ),
        (
            "raw, our params + max_ccd_substeps 1 (CCD on)",
            IntegrationParameters {
                max_ccd_substeps: 1,
                ..ours
            },
        ),
        (
            "raw, our params + 0 internal stabilization iterations",
            IntegrationParameters {
                num_internal_stabilization_iterations: 0,
                ..ours
            },
        ),
        (
            "raw, our params + 0 internal PGS iterations",
            IntegrationParameters {
                num_internal_pgs_iterations: 0,
                ..ours
            },
        ),
        (
            "raw, our params + 4 solver iterations (Rapier's default)",
            IntegrationParameters {
                num_solver_iterations: 4,
                ..ours
            },
        ),
    ]
}

fn main() {
    let reps = env_usize("RAPIER_RATE_REPS", 15).max(1);
    let steps = env_usize("RAPIER_RATE_STEPS", 5000).max(1);
    let only = std::env::var("RAPIER_RATE_ONLY").ok();
    let chains: Vec<usize> = match std::env::var("RAPIER_RATE_LINKS") {
        Ok(v) => v.split(',').filter_map(|s| s.trim().parse().ok()).collect(),
        Err(_) => vec![3, 10],
    };
    let with_variants = std::env::var("RAPIER_RATE_VARIANTS").is_ok_and(|v| v == "1");
    let paths: Vec<Path> = [Path::Raw, Path::Continuing, Path::Cold]
        .into_iter()
        .filter(|p| only.as_deref().is_none_or(|o| o == p.key()))
        .collect();

    let mut table = Vec::new();
    let mut json = Vec::new();
    let mut notes = Vec::new();
    for &links in &chains {
        let sim = ours(links);
        let x0 = initial_state(links);
        let u = torques(links);
        let raw_t = raw_template(links, &x0);
        // Warm-up (page faults, caches, CPU frequency).
        for &p in &paths {
            match p {
                Path::Raw => drop(block_raw(&raw_t, our_params(), &u, steps / 5 + 1)),
                Path::Continuing => drop(block_ours(&sim, &x0, &u, steps / 5 + 1, false)),
                Path::Cold => drop(block_ours(&sim, &x0, &u, steps / 5 + 1, true)),
            }
        }
        let mut rates: Vec<Vec<f64>> = vec![Vec::new(); paths.len()];
        let mut ends: Vec<Vec<f64>> = vec![Vec::new(); paths.len()];
        for _ in 0..reps {
            for (k, &p) in paths.iter().enumerate() {
                let (rate, end) = match p {
                    Path::Raw => block_raw(&raw_t, our_params(), &u, steps),
                    Path::Continuing => block_ours(&sim, &x0, &u, steps, false),
                    Path::Cold => block_ours(&sim, &x0, &u, steps, true),
                };
                rates[k].push(rate);
                ends[k] = end;
            }
        }
        let find = |p: Path| paths.iter().position(|&q| q == p);
        let raw_median = find(Path::Raw).map(|k| stats(&rates[k]).median);
        for (k, &p) in paths.iter().enumerate() {
            let s = stats(&rates[k]);
            let ratio = raw_median.filter(|_| p != Path::Raw).map(|r| s.median / r);
            table.push(format!(
                "| {links} | {} | {:.0} | {:.0}–{:.0} | {} |",
                p.label(),
                s.median,
                s.min,
                s.max,
                ratio.map_or("—".to_string(), |r| format!("{r:.2}"))
            ));
            json.push(format!(
                "{{\"bench\":\"rapier_rate\",\"links\":{links},\"path\":\"{}\",\"steps_per_s\":{:.1},\
                 \"min\":{:.1},\"max\":{:.1},\"blocks\":{reps},\"steps_per_block\":{steps}{}}}",
                p.key(),
                s.median,
                s.min,
                s.max,
                ratio.map_or(String::new(), |r| format!(",\"ratio_to_raw\":{r:.4}"))
            ));
        }
        // Sanity: the three paths simulate the same chain.
        if let (Some(r), Some(c)) = (find(Path::Raw), find(Path::Continuing)) {
            notes.push(format!(
                "{links}-link chain: after {steps} steps ({:.1} s) raw and ours differ by at most \
                 {:.2e} (f32 rounding of differently built but equal chains)",
                steps as f64 * DT,
                max_diff(&ends[r], &ends[c])
            ));
        }
        if let (Some(c), Some(k)) = (find(Path::Continuing), find(Path::Cold)) {
            let same = ends[c]
                .iter()
                .zip(&ends[k])
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{links}-link chain: cold and continuing must agree bit for bit");
            notes.push(format!(
                "{links}-link chain: cold and continuing end states are bit-for-bit equal"
            ));
        }
        if with_variants {
            let vs = variants();
            let mut vrates: Vec<Vec<f64>> = vec![Vec::new(); vs.len()];
            let mut vends: Vec<Vec<f64>> = vec![Vec::new(); vs.len()];
            for _ in 0..reps {
                for (k, (_, params)) in vs.iter().enumerate() {
                    let (rate, end) = block_raw(&raw_t, *params, &u, steps);
                    vrates[k].push(rate);
                    vends[k] = end;
                }
            }
            let base = stats(&vrates[0]).median;
            for (k, (name, _)) in vs.iter().enumerate() {
                let s = stats(&vrates[k]);
                table.push(format!(
                    "| {links} | {name} | {:.0} | {:.0}–{:.0} | {:.2} × raw, Δx {:.1e} |",
                    s.median,
                    s.min,
                    s.max,
                    s.median / base,
                    max_diff(&vends[k], &vends[0])
                ));
                json.push(format!(
                    "{{\"bench\":\"rapier_rate\",\"links\":{links},\"path\":\"raw_variant\",\
                     \"variant\":\"{name}\",\"steps_per_s\":{:.1},\"min\":{:.1},\"max\":{:.1},\
                     \"ratio_to_raw\":{:.4},\"max_state_diff\":{:e}}}",
                    s.median,
                    s.min,
                    s.max,
                    s.median / base,
                    max_diff(&vends[k], &vends[0])
                ));
            }
        }
    }

    println!(
        "\nRapier step rate: revolute chains (1 kg, 0.3 m rods), dt {DT} s, 1 Rapier step per \
         step, 1 solver iteration, torques on every joint; median over {reps} blocks of {steps} \
         steps\n"
    );
    println!("| links | path | steps/s (median) | min–max | ours/raw |");
    println!("| ---: | --- | ---: | ---: | ---: |");
    for row in &table {
        println!("{row}");
    }
    println!();
    for note in &notes {
        println!("{note}");
    }
    println!();
    for line in &json {
        println!("{line}");
    }
}
