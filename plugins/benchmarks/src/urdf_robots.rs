//! mpcfolio's URDF robots on Rapier (`spec/benchmarks.md` §5; no reference exists), their
//! gravity and Big/Small variants, and benchmarks built from a user's own URDF file.

use mpcfolio_core::control::{Task, TaskScore};
use mpcfolio_core::plugin::{Benchmark, Simulator, StepReward};
use mpcfolio_core::rng::Rng;
use mpcfolio_core::{Error, Result};
use mpcfolio_sim_rapier::{JointSpring, LinkForces, RapierOptions, RapierSimulator};
use mpcfolio_urdf::urdf_rs;
use rand::Rng as _;
use std::f64::consts::PI;
use std::path::Path;
use std::sync::{Arc, OnceLock};

use crate::mujoco::{GRAVITY_FACTORS, SIZE_FACTORS, STANDARD_GRAVITY};

/// How a robot's data trajectories start: per state dimension, a uniform range.
type InitialRanges = fn(n_joints: usize) -> Vec<(f64, f64)>;

/// One of our URDF robots.
pub struct UrdfRobot {
    pub name: &'static str,
    pub file: &'static str,
    text: &'static str,
    pub description: &'static str,
    pub controls: &'static [&'static str],
    pub dt: f64,
    pub substeps: usize,
    ground: Option<f64>,
    water: bool,
    spring: Option<(f64, f64)>,
    /// Named parts of the morphology variants and their links.
    pub parts: &'static [(&'static str, &'static [&'static str])],
    /// The root link moves freely (its pose and twist lead the state).
    floating: bool,
    task: fn() -> Task,
    /// The per-step reward of a `TaskScore::RewardSum` task.
    reward: Option<RewardFn>,
    initial: InitialRanges,
}

/// r(x_t, u_t, x_{t+1}) of a reward-scored task.
pub type RewardFn = fn(x: &[f64], u: &[f64], x_next: &[f64]) -> f64;

struct Reward(RewardFn);

impl StepReward for Reward {
    fn reward(&mut self, x: &[f64], u: &[f64], x_next: &[f64]) -> f64 {
        (self.0)(x, u, x_next)
    }
}

/// The quadruped's state: torso pose (7), 8 joint angles, torso twist (6), 8 joint rates.
const QUADRUPED_JOINTS: usize = 8;
const QUADRUPED_STAND: f64 = 0.32;

/// Gym Ant's reward: forward speed of the torso + 1 while healthy (torso height in
/// [0.15, 1] m, not upside down) − 0.5·Σ(u/2)² (torques bounded by ±2 N·m).
fn quadruped_reward(_x: &[f64], u: &[f64], x_next: &[f64]) -> f64 {
    let vx = x_next[7 + QUADRUPED_JOINTS];
    let z = x_next[2];
    // Upright when the body z axis points up: 1 − 2(qx² + qy²) > 0.
    let up = 1.0 - 2.0 * (x_next[4] * x_next[4] + x_next[5] * x_next[5]);
    let healthy = (0.15..=1.0).contains(&z) && up > 0.0;
    let ctrl: f64 = u.iter().map(|v| (v / 2.0) * (v / 2.0)).sum();
    vx + if healthy { 1.0 } else { 0.0 } - 0.5 * ctrl
}

fn quadruped_initial(joints: usize) -> Vec<(f64, f64)> {
    let mut ranges = vec![
        (0.0, 0.0),
        (0.0, 0.0),
        (QUADRUPED_STAND, QUADRUPED_STAND),
        (1.0, 1.0),
        (0.0, 0.0),
        (0.0, 0.0),
        (0.0, 0.0),
    ];
    ranges.extend(vec![(-0.1, 0.1); joints]);
    ranges.extend(vec![(0.0, 0.0); 6 + joints]);
    ranges
}

fn threshold(dims: &[usize], goal: &[f64], threshold: f64) -> TaskScore {
    TaskScore::ThresholdSeconds {
        dims: dims.to_vec(),
        goal: goal.to_vec(),
        threshold,
    }
}

fn uniform_positions(n: usize, q: f64, qd: f64) -> Vec<(f64, f64)> {
    (0..2 * n)
        .map(|i| if i < n { (-q, q) } else { (-qd, qd) })
        .collect()
}

pub static URDF_ROBOTS: [UrdfRobot; 6] = [
    UrdfRobot {
        name: "cartpole-urdf",
        file: "cartpole.urdf",
        text: include_str!("../robots/cartpole.urdf"),
        description: "cart-pole on Rapier: force on the cart, swing-up (hinge = 0 upright)",
        controls: &["slider"],
        dt: 0.05,
        substeps: 10,
        ground: None,
        water: false,
        spring: None,
        parts: &[("cart", &["cart"]), ("pole", &["pole"])],
        // State: q.slider, q.hinge, qd.slider, qd.hinge.
        floating: false,
        reward: None,
        task: || Task {
            initial_state: vec![0.0, PI, 0.0, 0.0],
            steps: 200,
            score: threshold(&[1, 3, 0], &[0.0, 0.0, 0.0], 0.2),
        },
        initial: |_| vec![(0.0, 0.0), (-1.0, 1.0), (0.0, 0.0), (0.0, 0.0)],
    },
    UrdfRobot {
        name: "acrobot-urdf",
        file: "acrobot.urdf",
        text: include_str!("../robots/acrobot.urdf"),
        description: "acrobot on Rapier (Spong's parameters): elbow torque, swing-up from hanging",
        controls: &["elbow"],
        dt: 0.05,
        substeps: 20,
        ground: None,
        water: false,
        spring: None,
        parts: &[("link1", &["link1"]), ("link2", &["link2"])],
        // State: q.elbow, q.shoulder, qd.elbow, qd.shoulder; upright is shoulder = π.
        floating: false,
        reward: None,
        task: || Task {
            initial_state: vec![0.0; 4],
            steps: 200,
            score: threshold(&[1, 0, 3, 2], &[PI, 0.0, 0.0, 0.0], 0.5),
        },
        initial: |_| vec![(-PI, PI), (-PI, PI), (-1.0, 1.0), (-1.0, 1.0)],
    },
    UrdfRobot {
        name: "reacher3-urdf",
        file: "reacher3.urdf",
        text: include_str!("../robots/reacher3.urdf"),
        description: "planar 3-link reacher on Rapier: a torque per joint, reach a posture",
        controls: &["joint1", "joint2", "joint3"],
        dt: 0.02,
        substeps: 4,
        ground: None,
        water: false,
        spring: None,
        parts: &[
            ("link1", &["link1"]),
            ("link2", &["link2"]),
            ("link3", &["link3"]),
        ],
        floating: false,
        reward: None,
        task: || Task {
            initial_state: vec![0.0; 6],
            steps: 200,
            score: threshold(&[0, 1, 2], &[1.0, -0.8, 0.5], 0.1),
        },
        initial: |n| uniform_positions(n, PI, 0.5),
    },
    UrdfRobot {
        name: "hopper-urdf",
        file: "hopper.urdf",
        text: include_str!("../robots/hopper.urdf"),
        description: "planar hopper on Rapier with ground contact: hip, knee and ankle torques; \
                      stay up",
        controls: &["thigh_joint", "leg_joint", "foot_joint"],
        dt: 0.008,
        substeps: 4,
        ground: Some(0.0),
        water: false,
        spring: None,
        parts: &[
            ("torso", &["torso"]),
            ("thigh", &["thigh"]),
            ("leg", &["leg"]),
            ("foot", &["foot"]),
        ],
        // State: thigh, leg, foot, rootx, rootz, rooty, then velocities; fallen when the torso
        // drops 0.55 m or pitches more than 0.5 rad.
        floating: false,
        reward: None,
        task: || {
            let mut lower = vec![f64::NEG_INFINITY; 12];
            let mut upper = vec![f64::INFINITY; 12];
            lower[4] = -0.55;
            lower[5] = -0.5;
            upper[5] = 0.5;
            Task {
                initial_state: vec![0.0; 12],
                steps: 200,
                score: TaskScore::StepsOutsideBox { lower, upper },
            }
        },
        initial: |n| uniform_positions(n, 0.005, 0.005),
    },
    UrdfRobot {
        name: "soft-arm-urdf",
        file: "soft_arm.urdf",
        text: include_str!("../robots/soft_arm.urdf"),
        description: "underwater soft arm on Rapier (simulated stand-in for the paper's \
                      underwater soft robot): 10 sprung segments, buoyancy and drag, two torques",
        controls: &["bend0", "bend5"],
        dt: 0.05,
        substeps: 10,
        ground: None,
        water: true,
        spring: Some((0.05, 0.005)),
        parts: &[
            (
                "base",
                &["segment0", "segment1", "segment2", "segment3", "segment4"],
            ),
            (
                "tip",
                &["segment5", "segment6", "segment7", "segment8", "segment9"],
            ),
        ],
        // Bend the base and tip halves to a target shape.
        floating: false,
        reward: None,
        task: || Task {
            initial_state: vec![0.0; 20],
            steps: 200,
            score: threshold(&[0, 1], &[0.4, -0.4], 0.1),
        },
        initial: |n| uniform_positions(n, 0.2, 0.0),
    },
    UrdfRobot {
        name: "quadruped-urdf",
        file: "quadruped.urdf",
        text: include_str!("../robots/quadruped.urdf"),
        description: "quadruped on Rapier with a floating torso and ground contact: hip and knee \
                      torques on four legs; walk forward (Gym Ant's reward)",
        controls: &[
            "fl_hip", "fl_knee", "fr_hip", "fr_knee", "hl_hip", "hl_knee", "hr_hip", "hr_knee",
        ],
        dt: 0.02,
        substeps: 10,
        ground: Some(0.0),
        water: false,
        spring: None,
        parts: &[
            ("torso", &["torso"]),
            ("thighs", &["fl_thigh", "fr_thigh", "hl_thigh", "hr_thigh"]),
            ("shins", &["fl_shin", "fr_shin", "hl_shin", "hr_shin"]),
        ],
        floating: true,
        reward: Some(quadruped_reward),
        task: || {
            let mut initial_state = vec![0.0; 2 * QUADRUPED_JOINTS + 13];
            initial_state[2] = QUADRUPED_STAND;
            initial_state[3] = 1.0;
            Task {
                initial_state,
                steps: 200,
                score: TaskScore::RewardSum { offset: 200.0 },
            }
        },
        initial: quadruped_initial,
    },
];

/// Water density, kg/m³, and the linear drag per segment, N·s/m.
const WATER_DENSITY: f64 = 1000.0;
const DRAG: f64 = 0.2;

/// Buoyancy (ρ_w·V·|g| up, against gravity) and linear drag on each segment of the soft arm.
struct Water {
    volumes: Vec<(String, f64)>,
    gravity: [f64; 3],
}

impl LinkForces for Water {
    fn forces(&self, link: &str, _position: [f64; 3], velocity: [f64; 3]) -> [f64; 3] {
        let volume = self
            .volumes
            .iter()
            .find(|(l, _)| l == link)
            .map_or(0.0, |(_, v)| *v);
        let mut f = [0.0; 3];
        for k in 0..3 {
            f[k] = -WATER_DENSITY * volume * self.gravity[k] - DRAG * velocity[k];
        }
        f
    }
}

/// Volume of a link's collision primitives, m³.
fn link_volume(link: &urdf_rs::Link) -> f64 {
    link.collision
        .iter()
        .map(|c| match &c.geometry {
            urdf_rs::Geometry::Box { size } => size[0] * size[1] * size[2],
            urdf_rs::Geometry::Cylinder { radius, length } => PI * radius * radius * length,
            urdf_rs::Geometry::Capsule { radius, length } => {
                PI * radius * radius * (length + 4.0 / 3.0 * radius)
            }
            urdf_rs::Geometry::Sphere { radius } => 4.0 / 3.0 * PI * radius.powi(3),
            urdf_rs::Geometry::Mesh { .. } => 0.0,
        })
        .sum()
}

/// A change to one of our URDF robots.
#[derive(Clone, Debug, PartialEq)]
pub enum UrdfVariant {
    Stock,
    Gravity {
        label: String,
        factor: f64,
    },
    Morphology {
        label: String,
        part: String,
        links: Vec<String>,
        factor: f64,
    },
}

fn kebab(label: &str) -> String {
    let mut out = String::new();
    for (i, c) in label.chars().enumerate() {
        if c.is_uppercase() && i > 0 {
            out.push('-');
        }
        out.extend(c.to_lowercase());
    }
    out
}

impl UrdfVariant {
    pub fn suffix(&self) -> String {
        match self {
            UrdfVariant::Stock => String::new(),
            UrdfVariant::Gravity { label, .. } => format!("-gravity-{}", kebab(label)),
            UrdfVariant::Morphology { label, part, .. } => {
                format!("-{}-{part}", kebab(label))
            }
        }
    }

    pub fn describe(&self) -> String {
        match self {
            UrdfVariant::Stock => "stock robot".into(),
            UrdfVariant::Gravity { factor, .. } => {
                let g = -factor * STANDARD_GRAVITY;
                format!("gravity × {factor} ({g:.4} m/s²)")
            }
            UrdfVariant::Morphology { links, factor, .. } => format!(
                "links {} × {factor} (geometry, child joints; mass × s³, inertia × s⁵)",
                links.join(", ")
            ),
        }
    }
}

/// Every variant of a URDF robot: 4 gravity factors and Big/Small of each part.
pub fn catalogue(robot: &UrdfRobot) -> Vec<UrdfVariant> {
    let mut out = vec![UrdfVariant::Stock];
    for (label, factor) in GRAVITY_FACTORS {
        out.push(UrdfVariant::Gravity {
            label: label.into(),
            factor,
        });
    }
    for (part, links) in robot.parts {
        for (label, factor) in SIZE_FACTORS {
            out.push(UrdfVariant::Morphology {
                label: label.into(),
                part: part.to_string(),
                links: links.iter().map(|l| l.to_string()).collect(),
                factor,
            });
        }
    }
    out
}

pub fn robot(name: &str) -> Option<&'static UrdfRobot> {
    URDF_ROBOTS
        .iter()
        .find(|r| r.name.eq_ignore_ascii_case(name))
}

/// The parsed URDF of one of our robots.
pub fn parse_robot(robot: &UrdfRobot) -> Result<urdf_rs::Robot> {
    mpcfolio_urdf::parse_urdf(robot.file, robot.text)
}

/// The links a `--part` names: one of the robot's parts, or any link of the URDF.
pub fn part_links(
    source: &str,
    urdf: &urdf_rs::Robot,
    parts: &[(&str, &[&str])],
    part: &str,
) -> Result<Vec<String>> {
    if let Some((_, links)) = parts.iter().find(|(p, _)| p.eq_ignore_ascii_case(part)) {
        return Ok(links.iter().map(|l| l.to_string()).collect());
    }
    if urdf.links.iter().any(|l| l.name == part) {
        return Ok(vec![part.to_string()]);
    }
    let mut known: Vec<&str> = parts.iter().map(|(p, _)| *p).collect();
    known.extend(urdf.links.iter().map(|l| l.name.as_str()));
    known.dedup();
    Err(Error::invalid(
        source,
        format!("part `{part}`"),
        format!("no such part or link; known: {}", known.join(", ")),
    ))
}

/// What a URDF benchmark simulates: ours, or a user's file.
#[derive(Clone)]
pub struct UrdfSetup {
    pub name: String,
    pub description: String,
    pub source: String,
    pub urdf: Arc<urdf_rs::Robot>,
    pub options: RapierOptions,
    pub task: Task,
    /// Uniform ranges of a data trajectory's initial state.
    pub initial_ranges: Vec<(f64, f64)>,
    pub variant_of: Option<(String, String)>,
    /// The per-step reward when the task is reward-scored.
    pub reward: Option<RewardFn>,
}

pub struct UrdfBenchmark {
    setup: UrdfSetup,
    simulator: OnceLock<std::result::Result<RapierSimulator, String>>,
}

impl UrdfBenchmark {
    pub fn new(setup: UrdfSetup) -> Self {
        UrdfBenchmark {
            setup,
            simulator: OnceLock::new(),
        }
    }

    pub fn setup(&self) -> &UrdfSetup {
        &self.setup
    }

    pub fn rapier(&self) -> Result<&RapierSimulator> {
        self.simulator
            .get_or_init(|| {
                RapierSimulator::from_urdf(
                    &self.setup.name,
                    &self.setup.source,
                    &self.setup.urdf,
                    self.setup.options.clone(),
                )
                .map_err(|e| e.to_string())
            })
            .as_ref()
            .map_err(|message| Error::invalid(&self.setup.name, "robot", message.clone()))
    }
}

impl Benchmark for UrdfBenchmark {
    fn name(&self) -> &str {
        &self.setup.name
    }
    fn description(&self) -> &str {
        &self.setup.description
    }
    fn simulator(&self) -> Result<&dyn Simulator> {
        Ok(self.rapier()?)
    }
    fn task(&self) -> Task {
        self.setup.task.clone()
    }
    fn sample_data_initial_state(&self, rng: &mut Rng, x0: &mut [f64]) {
        for (x, (lo, hi)) in x0.iter_mut().zip(&self.setup.initial_ranges) {
            *x = if lo == hi {
                *lo
            } else {
                rng.random_range(*lo..*hi)
            };
        }
    }
    fn step_reward(&self) -> Result<Option<Box<dyn StepReward + '_>>> {
        Ok(self
            .setup
            .reward
            .map(|r| Box::new(Reward(r)) as Box<dyn StepReward>))
    }
    fn variant_of(&self) -> Option<(&str, &str)> {
        self.setup
            .variant_of
            .as_ref()
            .map(|(b, c)| (b.as_str(), c.as_str()))
    }
    fn with_substeps(&self, substeps: usize) -> Result<Arc<dyn Benchmark>> {
        if substeps == 0 {
            return Err(Error::invalid(
                &self.setup.name,
                "--substeps",
                "must be at least 1, got 0",
            ));
        }
        let mut setup = self.setup.clone();
        setup.options.substeps = substeps;
        setup.description = format!("{} ({substeps} substeps)", setup.description);
        Ok(Arc::new(UrdfBenchmark::new(setup)))
    }
}

/// The benchmark of one of our robots under a variant.
pub fn benchmark(robot: &'static UrdfRobot, variant: &UrdfVariant) -> Result<UrdfBenchmark> {
    let mut urdf = parse_robot(robot)?;
    let mut gravity = [0.0, 0.0, -STANDARD_GRAVITY];
    match variant {
        UrdfVariant::Stock => {}
        UrdfVariant::Gravity { factor, .. } => gravity[2] *= factor,
        UrdfVariant::Morphology { links, factor, .. } => {
            let names: Vec<&str> = links.iter().map(String::as_str).collect();
            mpcfolio_urdf::scale_links(robot.file, &mut urdf, &names, *factor)?;
        }
    }
    let name = format!("{}{}", robot.name, variant.suffix());
    let description = format!("{}; {}", robot.description, variant.describe());
    let variant_of = (variant != &UrdfVariant::Stock)
        .then(|| (robot.name.to_string(), variant.suffix()[1..].to_string()));
    Ok(robot_benchmark(
        robot,
        urdf,
        gravity,
        name,
        description,
        variant_of,
    ))
}

/// The benchmark of one of our robots with its URDF changed (a variant or a co-design
/// design): the robot's task, controls, springs and water, on this URDF's links.
pub fn robot_benchmark(
    robot: &'static UrdfRobot,
    urdf: urdf_rs::Robot,
    gravity: [f64; 3],
    name: String,
    description: String,
    variant_of: Option<(String, String)>,
) -> UrdfBenchmark {
    let joints = mpcfolio_urdf::actuated_joints(&urdf).len();
    let mut options = RapierOptions {
        dt: robot.dt,
        substeps: robot.substeps,
        gravity,
        controls: robot.controls.iter().map(|c| c.to_string()).collect(),
        ground: robot.ground,
        floating_base: robot.floating,
        ..RapierOptions::default()
    };
    if let Some((stiffness, damping)) = robot.spring {
        options.joint_springs = mpcfolio_urdf::actuated_joints(&urdf)
            .iter()
            .map(|j| JointSpring {
                joint: j.name.clone(),
                stiffness,
                damping,
            })
            .collect();
    }
    if robot.water {
        options.link_forces = Some(Arc::new(Water {
            volumes: urdf
                .links
                .iter()
                .map(|l| (l.name.clone(), link_volume(l)))
                .collect(),
            gravity,
        }));
    }
    UrdfBenchmark::new(UrdfSetup {
        description,
        variant_of,
        name,
        source: robot.file.to_string(),
        urdf: Arc::new(urdf),
        options,
        task: (robot.task)(),
        initial_ranges: (robot.initial)(joints),
        reward: robot.reward,
    })
}

/// Every URDF benchmark: 6 robots, each with 4 gravity variants and Big/Small of every part.
pub fn all() -> Result<Vec<UrdfBenchmark>> {
    URDF_ROBOTS
        .iter()
        .flat_map(|r| catalogue(r).into_iter().map(move |v| benchmark(r, &v)))
        .collect()
}

/// How to simulate a user's URDF file (`data generate --urdf`).
pub struct UserUrdf<'a> {
    pub path: &'a Path,
    pub controls: &'a [String],
    pub dt: f64,
    pub substeps: usize,
    pub control_bounds: Option<(f64, f64)>,
    pub ground: Option<f64>,
    /// A free root link, starting with its origin at this height.
    pub floating_base: Option<f64>,
}

/// A benchmark from a user's own URDF: torques on the named joints, data from the URDF pose
/// with joint positions U(±0.1), at rest (a floating base upright at its height, at rest). Its
/// task holds the URDF pose (seconds any joint is more than 0.1 from it).
pub fn user_benchmark(spec: &UserUrdf) -> Result<UrdfBenchmark> {
    let source = spec.path.display().to_string();
    let urdf = mpcfolio_urdf::read_urdf(spec.path)?;
    mpcfolio_urdf::check_geometry_supported(&source, &urdf)?;
    if spec.controls.is_empty() {
        return Err(Error::invalid(
            &source,
            "--controls",
            "name at least one joint",
        ));
    }
    let joints = mpcfolio_urdf::actuated_joints(&urdf).len();
    let options = RapierOptions {
        dt: spec.dt,
        substeps: spec.substeps,
        controls: spec.controls.to_vec(),
        control_bounds: spec.control_bounds.map(|b| vec![b; spec.controls.len()]),
        ground: spec.ground,
        floating_base: spec.floating_base.is_some(),
        ..RapierOptions::default()
    };
    if let Some(height) = spec.floating_base {
        if !height.is_finite() {
            return Err(Error::invalid(
                &source,
                "--floating-base",
                format!("the height must be finite, got {height}"),
            ));
        }
    }
    // A floating base's pose (7) and twist (6) lead the positions and the velocities.
    let (base_q, base_v): (Vec<f64>, usize) = match spec.floating_base {
        Some(height) => (vec![0.0, 0.0, height, 1.0, 0.0, 0.0, 0.0], 6),
        None => (Vec::new(), 0),
    };
    let bq = base_q.len();
    let mut initial_state = base_q.clone();
    initial_state.extend(vec![0.0; joints + base_v + joints]);
    let mut initial_ranges: Vec<(f64, f64)> = base_q.iter().map(|&v| (v, v)).collect();
    initial_ranges.extend(vec![(-0.1, 0.1); joints]);
    initial_ranges.extend(vec![(0.0, 0.0); base_v + joints]);
    let name = spec
        .path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "urdf".into());
    let b = UrdfBenchmark::new(UrdfSetup {
        description: format!(
            "{source} on Rapier, torques on {}",
            spec.controls.join(", ")
        ),
        name,
        source,
        urdf: Arc::new(urdf),
        options,
        task: Task {
            initial_state,
            steps: 200,
            score: threshold(
                &(bq..bq + joints).collect::<Vec<_>>(),
                &vec![0.0; joints],
                0.1,
            ),
        },
        initial_ranges,
        variant_of: None,
        reward: None,
    });
    b.rapier()?;
    Ok(b)
}
