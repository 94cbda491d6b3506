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
//! are measured in interleaved blocks, in a rotating order, each block from the same initial
//! state on a fresh world or session. The table shows the median rate over the blocks (wall
//! clock, and this thread's CPU time, which leaves out time other processes took from the
//! core), the min–max spread of the wall rates, the ratios to the raw peer, and the heap
//! allocations per step (counted by a thread-local counting allocator); then JSON lines.
//!
//! Environment: `RAPIER_RATE_REPS` (blocks per path, default 21), `RAPIER_RATE_STEPS` (steps
//! per block, default 2000), `RAPIER_RATE_ONLY` (`raw`, `cont` or `cold`: measure one path
//! only, for profiling), `RAPIER_RATE_LINKS` (e.g. `10`: one chain only),
//! `RAPIER_RATE_VARIANTS=1` (also measure raw peers with other Rapier settings, against the
//! raw peer with ours).

use mpcfolio_core::plugin::{SimSession, StepStatus};
use mpcfolio_sim_rapier::{RapierOptions, RapierSimulator};
use rapier3d::prelude::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;
use std::time::Instant;

/// Counts this thread's heap allocations (a thread-local counter: no atomics in the timed
/// loops).
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count_allocation() {
    // `try_with`: the counter may be gone while the thread shuts down.
    let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_allocation();
        System.alloc(layout)
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count_allocation();
        System.alloc_zeroed(layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_allocation();
        System.realloc(ptr, layout, new_size)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// This thread's CPU time in seconds, where the OS tells it: unlike the wall clock it leaves
/// out the time other processes ran on this core.
#[cfg(target_os = "linux")]
fn thread_cpu_time() -> Option<f64> {
    #[repr(C)]
    struct Timespec {
        tv_sec: i64,
        tv_nsec: i64,
    }
    extern "C" {
        fn clock_gettime(clock: i32, tp: *mut Timespec) -> i32;
    }
    const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
    let mut t = Timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid timespec (64-bit time_t and long on the Linux targets we run).
    let ok = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut t) } == 0;
    ok.then_some(t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9)
}

#[cfg(not(target_os = "linux"))]
fn thread_cpu_time() -> Option<f64> {
    None
}

/// A timer of one block: wall clock and thread CPU time.
struct Timer {
    wall: Instant,
    cpu: Option<f64>,
}

impl Timer {
    fn start() -> Timer {
        let cpu = thread_cpu_time();
        Timer {
            wall: Instant::now(),
            cpu,
        }
    }
    /// (steps per wall second, steps per CPU second).
    fn rates(&self, steps: usize) -> (f64, Option<f64>) {
        let wall = self.wall.elapsed().as_secs_f64();
        let cpu = thread_cpu_time()
            .zip(self.cpu)
            .map(|(end, start)| end - start);
        (
            steps as f64 / wall,
            cpu.filter(|&c| c > 0.0).map(|c| steps as f64 / c),
        )
    }
}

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
            let axis = mb
                .link(parent_link)
                .expect("link")
                .local_to_world()
                .rotation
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

/// One timed block of `steps` steps from the initial state.
struct Block {
    /// Steps per wall-clock second.
    wall: f64,
    /// Steps per CPU second of this thread.
    cpu: Option<f64>,
    /// Heap allocations per step.
    allocations: f64,
    /// The state after the block.
    end: Vec<f64>,
}

fn block_raw(t: &RawTemplate, params: IntegrationParameters, u: &[f64], steps: usize) -> Block {
    let mut raw = Raw::new(t, params, u);
    let allocations = allocations();
    let timer = Timer::start();
    for _ in 0..steps {
        raw.step();
    }
    let (wall, cpu) = timer.rates(steps);
    let allocations = (self::allocations() - allocations) as f64 / steps as f64;
    black_box(&raw.bodies);
    Block {
        wall,
        cpu,
        allocations,
        end: raw.state(),
    }
}

fn block_ours(sim: &RapierSimulator, x0: &[f64], u: &[f64], steps: usize, cold: bool) -> Block {
    let mut session = sim.rapier_session();
    let mut x = x0.to_vec();
    let mut next = vec![0.0; x.len()];
    let allocations = allocations();
    let timer = Timer::start();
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
    let (wall, cpu) = timer.rates(steps);
    let allocations = (self::allocations() - allocations) as f64 / steps as f64;
    if cold {
        x[0] = f64::from_bits(x[0].to_bits() ^ 1);
    }
    Block {
        wall,
        cpu,
        allocations,
        end: x,
    }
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

fn measure(
    path: Path,
    sim: &RapierSimulator,
    raw: &RawTemplate,
    x0: &[f64],
    u: &[f64],
    steps: usize,
) -> Block {
    match path {
        Path::Raw => block_raw(raw, our_params(), u, steps),
        Path::Continuing => block_ours(sim, x0, u, steps, false),
        Path::Cold => block_ours(sim, x0, u, steps, true),
    }
}

/// Median and spread of the blocks of one path.
struct Summary {
    wall: Stats,
    cpu: Option<Stats>,
    allocations: f64,
}

fn summarize(blocks: &[Block]) -> Summary {
    let wall: Vec<f64> = blocks.iter().map(|b| b.wall).collect();
    let cpu: Option<Vec<f64>> = blocks.iter().map(|b| b.cpu).collect();
    Summary {
        wall: stats(&wall),
        cpu: cpu.map(|c| stats(&c)),
        allocations: blocks.iter().map(|b| b.allocations).sum::<f64>() / blocks.len() as f64,
    }
}

fn main() {
    let reps = env_usize("RAPIER_RATE_REPS", 21).max(1);
    let steps = env_usize("RAPIER_RATE_STEPS", 2000).max(1);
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
    let mut variant_table = Vec::new();
    let mut json = Vec::new();
    let mut notes = Vec::new();
    for &links in &chains {
        let sim = ours(links);
        let x0 = initial_state(links);
        let u = torques(links);
        let raw_t = raw_template(links, &x0);

        // Sanity: the paths simulate the same chain (raw vs ours over 0.1 s, before the
        // chaotic chain amplifies f32 rounding), and cold equals continuing bit for bit.
        let short = 100;
        let raw_end = block_raw(&raw_t, our_params(), &u, short).end;
        let cont_end = block_ours(&sim, &x0, &u, short, false).end;
        notes.push(format!(
            "{links}-link chain: after {short} steps ({:.1} s) raw and ours differ by {:.1e} \
             at most (f32 rounding: the raw chain is built with other calls)",
            short as f64 * DT,
            max_diff(&raw_end, &cont_end)
        ));

        // Warm-up (page faults, caches, CPU frequency).
        for &p in &paths {
            black_box(measure(p, &sim, &raw_t, &x0, &u, steps / 4 + 1));
        }
        let mut blocks: Vec<Vec<Block>> = paths.iter().map(|_| Vec::new()).collect();
        for rep in 0..reps {
            // Interleaved, in a rotating order, so slow phases of the machine hit every path.
            for j in 0..paths.len() {
                let k = (j + rep) % paths.len();
                blocks[k].push(measure(paths[k], &sim, &raw_t, &x0, &u, steps));
            }
        }
        let find = |p: Path| paths.iter().position(|&q| q == p);
        let summaries: Vec<Summary> = blocks.iter().map(|b| summarize(b)).collect();
        let raw = find(Path::Raw).map(|k| &summaries[k]);
        for (k, &p) in paths.iter().enumerate() {
            let s = &summaries[k];
            let ratio = raw
                .filter(|_| p != Path::Raw)
                .map(|r| s.wall.median / r.wall.median);
            let cpu_ratio = raw
                .filter(|_| p != Path::Raw)
                .and_then(|r| Some(s.cpu.as_ref()?.median / r.cpu.as_ref()?.median));
            let opt = |v: Option<f64>, digits: usize| {
                v.map_or("—".to_string(), |v| format!("{v:.digits$}"))
            };
            table.push(format!(
                "| {links} | {} | {:.0} | {:.0}–{:.0} | {} | {} | {} | {:.1} |",
                p.label(),
                s.wall.median,
                s.wall.min,
                s.wall.max,
                opt(s.cpu.as_ref().map(|c| c.median), 0),
                opt(ratio, 2),
                opt(cpu_ratio, 2),
                s.allocations
            ));
            let field = |name: &str, v: Option<f64>| {
                v.map_or(String::new(), |v| format!(",\"{name}\":{v:.4}"))
            };
            json.push(format!(
                "{{\"bench\":\"rapier_rate\",\"links\":{links},\"path\":\"{}\",\
                 \"steps_per_s\":{:.1},\"min\":{:.1},\"max\":{:.1}{}{}{},\
                 \"allocations_per_step\":{:.2},\"blocks\":{reps},\"steps_per_block\":{steps}}}",
                p.key(),
                s.wall.median,
                s.wall.min,
                s.wall.max,
                field("steps_per_cpu_s", s.cpu.as_ref().map(|c| c.median)),
                field("ratio_to_raw", ratio),
                field("cpu_ratio_to_raw", cpu_ratio),
                s.allocations
            ));
        }
        if let (Some(c), Some(k)) = (find(Path::Continuing), find(Path::Cold)) {
            let (a, b) = (&blocks[c][0].end, &blocks[k][0].end);
            let same = a.iter().zip(b).all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(
                same,
                "{links}-link chain: cold and continuing must agree bit for bit"
            );
            notes.push(format!(
                "{links}-link chain: cold and continuing end states are bit-for-bit equal"
            ));
        }

        if with_variants {
            let vs = variants();
            let mut vblocks: Vec<Vec<Block>> = vs.iter().map(|_| Vec::new()).collect();
            for rep in 0..reps {
                for j in 0..vs.len() {
                    let k = (j + rep) % vs.len();
                    vblocks[k].push(block_raw(&raw_t, vs[k].1, &u, steps));
                }
            }
            let vsum: Vec<Summary> = vblocks.iter().map(|b| summarize(b)).collect();
            for (k, (name, params)) in vs.iter().enumerate() {
                let s = &vsum[k];
                let ratio = s.wall.median / vsum[0].wall.median;
                let cpu_ratio = s
                    .cpu
                    .as_ref()
                    .zip(vsum[0].cpu.as_ref())
                    .map(|(a, b)| a.median / b.median);
                // Against the raw peer with our settings, over the same 0.1 s.
                let diff = max_diff(&block_raw(&raw_t, *params, &u, short).end, &raw_end);
                variant_table.push(format!(
                    "| {links} | {name} | {:.0} | {:.0}–{:.0} | {:.2} | {} | {diff:.1e} |",
                    s.wall.median,
                    s.wall.min,
                    s.wall.max,
                    ratio,
                    cpu_ratio.map_or("—".to_string(), |r| format!("{r:.2}")),
                ));
                json.push(format!(
                    "{{\"bench\":\"rapier_rate\",\"links\":{links},\"path\":\"raw_variant\",\
                     \"variant\":\"{name}\",\"steps_per_s\":{:.1},\"min\":{:.1},\"max\":{:.1},\
                     \"ratio_to_raw\":{ratio:.4},\"max_state_diff_0_1s\":{diff:e}}}",
                    s.wall.median, s.wall.min, s.wall.max,
                ));
            }
        }
    }

    println!(
        "\nRapier step rate: revolute chains (1 kg, 0.3 m rods), dt {DT} s, 1 Rapier step per \
         step, 1 solver iteration, torques on every joint, no colliders; median over {reps} \
         interleaved blocks of {steps} steps\n"
    );
    println!(
        "| links | path | steps/s (median) | min–max | steps/CPU-s | ours/raw | ours/raw (CPU) \
         | allocs/step |"
    );
    println!("| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |");
    for row in &table {
        println!("{row}");
    }
    if !variant_table.is_empty() {
        println!("\nRaw peers with other Rapier settings (ratios to the raw peer with ours):\n");
        println!("| links | variant | steps/s (median) | min–max | ratio | ratio (CPU) | max Δx after 0.1 s |");
        println!("| ---: | --- | ---: | ---: | ---: | ---: | ---: |");
        for row in &variant_table {
            println!("{row}");
        }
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
