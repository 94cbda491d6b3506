//! The Gym MuJoCo robots of `spec/benchmarks.md` §2 and the gym-extensions variants of §3.
//! Models load lazily, so listing benchmarks works without the model files.

use crate::gym_assets;
use mpcfolio_core::control::{Task, TaskScore};
use mpcfolio_core::plugin::{Benchmark, Simulator, StepReward};
use mpcfolio_core::rng::Rng;
use mpcfolio_core::{Error, Result};
use mpcfolio_sim_mujoco::{Data, MjModel, MujocoSimulator, ObjectKind};
use mpcfolio_urdf::mjcf::{rewrite_mjcf, MjcfEdits};
use rand::Rng as _;
use rand_distr::{Distribution, Normal};
use std::sync::{Arc, OnceLock};

/// Standard gravity of the stock models, m/s².
pub const STANDARD_GRAVITY: f64 = 9.81;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Noise {
    Uniform(f64),
    Normal(f64),
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Reset {
    /// qpos0 + noise, qvel + noise; the root x (and y) coordinates start at exactly 0.
    Noisy {
        qpos: Noise,
        qvel: Noise,
        zero_root: usize,
    },
    /// Arm at qpos0 + U(±0.1), target uniform in the disc r < 0.2, qvel U(±0.005), target still.
    Reacher,
    /// Arm at qpos0, the object away from the goal, qvel U(±0.005), object and goal still.
    Pusher { moving_goal: bool },
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Reward {
    /// w_x·(x′ − x)/dt − c‖u‖² + alive, x = qpos[0].
    Forward { ctrl: f64, alive: f64 },
    /// 1.25·(com_x′ − com_x)/dt − 0.1‖u‖² + 5.
    HumanoidForward,
    /// z′_root/dt − 0.1‖u‖² + 1 (gym's impact cost needs contact forces; left out).
    Standup,
    /// +1 while the pole stays within |θ| ≤ 0.2 (gym ends the episode there).
    PoleUp,
    /// 10 − (0.01 x_tip² + (y_tip − 2)²) − (1e-3 v1² + 5e-3 v2²).
    DoublePole,
    /// −‖tip − target‖ − ‖u‖².
    Reach,
    /// −‖obj − goal‖ − 0.1‖u‖² − 0.5‖obj − tip‖² (as benchmarks.md §2 states it).
    Push,
}

/// One Gym robot.
pub struct Robot {
    pub name: &'static str,
    pub file: &'static str,
    pub frame_skip: usize,
    reset: Reset,
    reward: Reward,
    /// Body parts of the morphology variants and their geoms (benchmarks.md §3).
    pub parts: &'static [(&'static str, &'static [&'static str])],
    pub gravity_variants: bool,
}

const fn noisy(qpos: Noise, qvel: Noise, zero_root: usize) -> Reset {
    Reset::Noisy {
        qpos,
        qvel,
        zero_root,
    }
}

use Noise::{Normal as N, Uniform as U};

pub static ROBOTS: [Robot; 11] = [
    Robot {
        name: "Ant",
        file: "ant.xml",
        frame_skip: 5,
        reset: noisy(U(0.1), N(0.1), 1),
        reward: Reward::Forward {
            ctrl: 0.5,
            alive: 1.0,
        },
        parts: &[],
        gravity_variants: false,
    },
    Robot {
        name: "HalfCheetah",
        file: "half_cheetah.xml",
        frame_skip: 5,
        reset: noisy(U(0.1), N(0.1), 1),
        reward: Reward::Forward {
            ctrl: 0.1,
            alive: 0.0,
        },
        parts: &[
            ("Torso", &["torso"]),
            ("Thigh", &["fthigh", "bthigh"]),
            ("Leg", &["fshin", "bshin"]),
            ("Foot", &["ffoot", "bfoot"]),
            ("Head", &["head"]),
        ],
        gravity_variants: true,
    },
    Robot {
        name: "Hopper",
        file: "hopper.xml",
        frame_skip: 4,
        reset: noisy(U(0.005), U(0.005), 1),
        reward: Reward::Forward {
            ctrl: 1e-3,
            alive: 1.0,
        },
        parts: &[
            ("Torso", &["torso_geom"]),
            ("Thigh", &["thigh_geom"]),
            ("Leg", &["leg_geom"]),
            ("Foot", &["foot_geom"]),
        ],
        gravity_variants: true,
    },
    Robot {
        name: "Humanoid",
        file: "humanoid.xml",
        frame_skip: 5,
        reset: noisy(U(0.01), U(0.01), 1),
        reward: Reward::HumanoidForward,
        parts: &[
            ("Torso", &["torso1", "uwaist", "lwaist"]),
            ("Thigh", &["right_thigh1", "left_thigh1", "butt"]),
            ("Leg", &["right_shin1", "left_shin1"]),
            ("Foot", &["left_foot", "right_foot"]),
            ("Head", &["head"]),
            (
                "Arm",
                &["right_uarm1", "right_larm", "left_uarm1", "left_larm"],
            ),
            ("Hand", &["left_hand", "right_hand"]),
        ],
        gravity_variants: true,
    },
    Robot {
        name: "HumanoidStandup",
        file: "humanoidstandup.xml",
        frame_skip: 5,
        reset: noisy(U(0.01), U(0.01), 1),
        reward: Reward::Standup,
        parts: &[],
        gravity_variants: false,
    },
    Robot {
        name: "InvertedDoublePendulum",
        file: "inverted_double_pendulum.xml",
        frame_skip: 5,
        reset: noisy(U(0.1), N(0.1), 0),
        reward: Reward::DoublePole,
        parts: &[],
        gravity_variants: false,
    },
    Robot {
        name: "InvertedPendulum",
        file: "inverted_pendulum.xml",
        frame_skip: 2,
        reset: noisy(U(0.01), U(0.01), 0),
        reward: Reward::PoleUp,
        parts: &[],
        gravity_variants: false,
    },
    Robot {
        name: "Reacher",
        file: "reacher.xml",
        frame_skip: 2,
        reset: Reset::Reacher,
        reward: Reward::Reach,
        parts: &[],
        gravity_variants: false,
    },
    Robot {
        name: "Swimmer",
        file: "swimmer.xml",
        frame_skip: 4,
        reset: noisy(U(0.1), U(0.1), 2),
        reward: Reward::Forward {
            ctrl: 1e-4,
            alive: 0.0,
        },
        parts: &[],
        gravity_variants: false,
    },
    Robot {
        name: "Walker2d",
        file: "walker2d.xml",
        frame_skip: 4,
        reset: noisy(U(0.005), U(0.005), 1),
        reward: Reward::Forward {
            ctrl: 1e-3,
            alive: 1.0,
        },
        parts: &[
            ("Torso", &["torso_geom"]),
            ("Thigh", &["thigh_geom", "thigh_left_geom"]),
            ("Leg", &["leg_geom", "leg_left_geom"]),
            ("Foot", &["foot_geom", "foot_left_geom"]),
        ],
        gravity_variants: true,
    },
    Robot {
        name: "Pusher",
        file: "pusher.xml",
        frame_skip: 5,
        reset: Reset::Pusher { moving_goal: false },
        reward: Reward::Push,
        parts: &[],
        gravity_variants: false,
    },
];

/// Gravity factors of the variants and their names (benchmarks.md §3).
pub const GRAVITY_FACTORS: [(&str, f64); 4] = [
    ("Half", 0.5),
    ("ThreeQuarters", 0.75),
    ("OneAndQuarter", 1.25),
    ("OneAndHalf", 1.5),
];

/// Morphology sizes of the variants.
pub const SIZE_FACTORS: [(&str, f64); 2] = [("Big", 1.25), ("Small", 0.75)];

pub fn robot(name: &str) -> Result<&'static Robot> {
    ROBOTS
        .iter()
        .find(|r| r.name.eq_ignore_ascii_case(name) || r.file == format!("{name}.xml"))
        .ok_or_else(|| {
            let known: Vec<&str> = ROBOTS.iter().map(|r| r.name).collect();
            Error::invalid(
                "--robot",
                name,
                format!("unknown robot; known: {}", known.join(", ")),
            )
        })
}

/// A change to a stock robot.
#[derive(Clone, Debug, PartialEq)]
pub enum Variant {
    Stock,
    /// g = factor · (−9.81) along z.
    Gravity {
        label: String,
        factor: f64,
    },
    /// Every number of the `size` of the part's geoms × factor.
    Morphology {
        label: String,
        part: String,
        geoms: Vec<String>,
        factor: f64,
    },
    /// Pusher with the goal drawn at reset.
    MovingGoal,
}

impl Variant {
    pub fn suffix(&self) -> String {
        match self {
            Variant::Stock => String::new(),
            Variant::Gravity { label, .. } => format!("Gravity{label}"),
            Variant::Morphology { label, part, .. } => format!("{label}{part}"),
            Variant::MovingGoal => "MovingGoal".into(),
        }
    }

    pub fn describe(&self) -> String {
        match self {
            Variant::Stock => "stock model".into(),
            Variant::Gravity { factor, .. } => {
                let g = -factor * STANDARD_GRAVITY;
                format!("gravity × {factor} ({g:.4} m/s²)")
            }
            Variant::Morphology { geoms, factor, .. } => {
                format!("size of {} × {factor}", geoms.join(", "))
            }
            Variant::MovingGoal => "goal drawn at reset".into(),
        }
    }

    /// The MJCF edits that make this variant from the stock file.
    pub fn edits(&self) -> MjcfEdits {
        match self {
            Variant::Gravity { factor, .. } => MjcfEdits {
                gravity: Some([0.0, 0.0, -factor * STANDARD_GRAVITY]),
                ..MjcfEdits::default()
            },
            Variant::Morphology { geoms, factor, .. } => MjcfEdits {
                geom_size_scales: geoms.iter().map(|g| (g.clone(), *factor)).collect(),
                ..MjcfEdits::default()
            },
            Variant::Stock | Variant::MovingGoal => MjcfEdits::default(),
        }
    }
}

/// Every variant of `robot` the paper's catalogue names.
pub fn catalogue(robot: &Robot) -> Vec<Variant> {
    let mut out = vec![Variant::Stock];
    if robot.gravity_variants {
        for (label, factor) in GRAVITY_FACTORS {
            out.push(Variant::Gravity {
                label: label.into(),
                factor,
            });
        }
    }
    for (part, geoms) in robot.parts {
        for (label, factor) in SIZE_FACTORS {
            out.push(Variant::Morphology {
                label: label.into(),
                part: part.to_string(),
                geoms: geoms.iter().map(|g| g.to_string()).collect(),
                factor,
            });
        }
    }
    if robot.name == "Pusher" {
        out.push(Variant::MovingGoal);
    }
    out
}

/// The stock or rewritten MJCF text of a robot variant, and the name errors use.
pub fn variant_mjcf(robot: &Robot, variant: &Variant) -> Result<(String, String)> {
    let (path, text) = gym_assets::read_model(robot.file)?;
    let source = path.display().to_string();
    match variant {
        Variant::Stock | Variant::MovingGoal => Ok((source, text)),
        // Gravity is set on the compiled model (benchmarks.md §3); the rewrite is equivalent.
        Variant::Gravity { .. } => Ok((source, text)),
        Variant::Morphology { .. } => {
            let rewritten = rewrite_mjcf(&source, &text, &variant.edits())?;
            Ok((format!("{source} ({})", variant.suffix()), rewritten))
        }
    }
}

pub struct MujocoBenchmark {
    name: String,
    description: String,
    robot: &'static Robot,
    variant: Variant,
    substeps: usize,
    simulator: OnceLock<std::result::Result<MujocoSimulator, String>>,
}

impl MujocoBenchmark {
    pub fn new(robot: &'static Robot, variant: Variant, substeps: Option<usize>) -> Self {
        let substeps = substeps.unwrap_or(robot.frame_skip);
        let name = format!("{}{}", robot.name, variant.suffix());
        let description = format!(
            "MuJoCo {} (gym {} {}), {}, {substeps} substeps per step",
            robot.name,
            gym_assets::GYM_VERSION,
            robot.file,
            variant.describe()
        );
        MujocoBenchmark {
            name,
            description,
            robot,
            variant,
            substeps,
            simulator: OnceLock::new(),
        }
    }

    pub fn robot(&self) -> &'static Robot {
        self.robot
    }

    pub fn variant(&self) -> &Variant {
        &self.variant
    }

    fn build(&self) -> Result<MujocoSimulator> {
        let (source, text) = variant_mjcf(self.robot, &self.variant)?;
        let mut model = MjModel::from_xml(&source, &text)?;
        if let Variant::Gravity { factor, .. } = self.variant {
            model.set_gravity([0.0, 0.0, -factor * STANDARD_GRAVITY])?;
        }
        MujocoSimulator::new(&self.name, model, self.substeps, None)
    }

    pub fn mujoco(&self) -> Result<&MujocoSimulator> {
        self.simulator
            .get_or_init(|| self.build().map_err(|e| e.to_string()))
            .as_ref()
            .map_err(|message| Error::invalid(&self.name, "robot model", message.clone()))
    }
}

fn noise(rng: &mut Rng, kind: Noise) -> f64 {
    match kind {
        Noise::Uniform(a) => rng.random_range(-a..a),
        Noise::Normal(s) => Normal::new(0.0, s).expect("positive scale").sample(rng),
    }
}

impl Benchmark for MujocoBenchmark {
    fn name(&self) -> &str {
        &self.name
    }
    fn description(&self) -> &str {
        &self.description
    }
    fn simulator(&self) -> Result<&dyn Simulator> {
        Ok(self.mujoco()?)
    }

    /// From the model's reference pose qpos0 at rest, scored over 200 steps.
    fn task(&self) -> Task {
        let initial_state = match self.mujoco() {
            Ok(sim) => reference_state(sim.model()),
            Err(_) => Vec::new(),
        };
        Task {
            initial_state,
            steps: 200,
            score: TaskScore::RewardSum { offset: 200.0 },
        }
    }

    /// The robot's Gym reset distribution. Variants of a robot draw exactly the same numbers,
    /// so their datasets share initial states and control sequences (common random numbers).
    fn sample_data_initial_state(&self, rng: &mut Rng, x0: &mut [f64]) {
        let sim = self
            .mujoco()
            .expect("data generation asked for the simulator first");
        let model = sim.model();
        let (nq, nv) = (model.nq(), model.nv());
        x0.copy_from_slice(&reference_state(model));
        let reset = match (self.robot.reset, &self.variant) {
            (Reset::Pusher { .. }, Variant::MovingGoal) => Reset::Pusher { moving_goal: true },
            (r, _) => r,
        };
        match reset {
            Reset::Noisy {
                qpos,
                qvel,
                zero_root,
            } => {
                for x in &mut x0[..nq] {
                    *x += noise(rng, qpos);
                }
                for x in &mut x0[nq..nq + nv] {
                    *x += noise(rng, qvel);
                }
                x0[..zero_root].fill(0.0);
            }
            Reset::Reacher => {
                for x in &mut x0[..nq - 2] {
                    *x += rng.random_range(-0.1..0.1);
                }
                let target = loop {
                    let g: [f64; 2] = [rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2)];
                    if g[0].hypot(g[1]) < 0.2 {
                        break g;
                    }
                };
                x0[nq - 2..nq].copy_from_slice(&target);
                for x in &mut x0[nq..nq + nv - 2] {
                    *x += rng.random_range(-0.005..0.005);
                }
                x0[nq + nv - 2..nq + nv].fill(0.0);
            }
            Reset::Pusher { moving_goal } => {
                let goal = if moving_goal {
                    [rng.random_range(-0.2..0.0), rng.random_range(-0.1..0.3)]
                } else {
                    [0.0, 0.0]
                };
                let object = loop {
                    let c: [f64; 2] = [rng.random_range(-0.3..0.0), rng.random_range(-0.2..0.2)];
                    if (c[0] - goal[0]).hypot(c[1] - goal[1]) > 0.17 {
                        break c;
                    }
                };
                x0[nq - 4..nq - 2].copy_from_slice(&object);
                x0[nq - 2..nq].copy_from_slice(&goal);
                for x in &mut x0[nq..nq + nv - 4] {
                    *x += rng.random_range(-0.005..0.005);
                }
                x0[nq + nv - 4..nq + nv].fill(0.0);
            }
        }
    }

    fn step_reward(&self) -> Result<Option<Box<dyn StepReward + '_>>> {
        let sim = self.mujoco()?;
        let model = sim.model();
        let bodies = |names: &[&str]| -> Result<Vec<usize>> {
            names
                .iter()
                .map(|n| model.require(ObjectKind::Body, n))
                .collect()
        };
        let points = match self.robot.reward {
            Reward::Reach => bodies(&["fingertip", "target"])?,
            Reward::Push => bodies(&["tips_arm", "object", "goal"])?,
            Reward::DoublePole => vec![model.require(ObjectKind::Site, "tip")?],
            _ => Vec::new(),
        };
        Ok(Some(Box::new(GymReward {
            kind: self.robot.reward,
            dt: sim.system().dt,
            nq: model.nq(),
            data: Data::new(model)?,
            points,
        })))
    }

    fn variant_of(&self) -> Option<(&str, &str)> {
        match self.variant {
            Variant::Stock => None,
            _ => Some((self.robot.name, &self.name[self.robot.name.len()..])),
        }
    }

    fn with_substeps(&self, substeps: usize) -> Result<Arc<dyn Benchmark>> {
        if substeps == 0 {
            return Err(Error::invalid(
                &self.name,
                "--substeps",
                "must be at least 1, got 0",
            ));
        }
        Ok(Arc::new(MujocoBenchmark::new(
            self.robot,
            self.variant.clone(),
            Some(substeps),
        )))
    }
}

/// [qpos0; 0]: the model's reference pose at rest.
fn reference_state(model: &MjModel) -> Vec<f64> {
    let mut data = match Data::new(model) {
        Ok(d) => d,
        Err(_) => return vec![0.0; model.state_len()],
    };
    data.reset();
    let mut x = vec![0.0; model.state_len()];
    data.state(&mut x);
    x
}

/// Gym's per-step rewards, computed on (x, u, x′); positions come from forward kinematics of x′.
struct GymReward<'m> {
    kind: Reward,
    dt: f64,
    nq: usize,
    data: Data<'m>,
    points: Vec<usize>,
}

fn squared_norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum()
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    squared_norm(&[a[0] - b[0], a[1] - b[1], a[2] - b[2]]).sqrt()
}

impl GymReward<'_> {
    fn pose(&mut self, x: &[f64]) -> bool {
        self.data.qpos().copy_from_slice(&x[..self.nq]);
        self.data.kinematics().is_ok()
    }
}

impl StepReward for GymReward<'_> {
    fn reward(&mut self, x: &[f64], u: &[f64], x_next: &[f64]) -> f64 {
        let ctrl = squared_norm(u);
        let nq = self.nq;
        match self.kind {
            Reward::Forward { ctrl: c, alive } => (x_next[0] - x[0]) / self.dt - c * ctrl + alive,
            Reward::HumanoidForward => {
                if !self.pose(x) {
                    return f64::NAN;
                }
                let before = self.data.robot_com()[0];
                if !self.pose(x_next) {
                    return f64::NAN;
                }
                let after = self.data.robot_com()[0];
                1.25 * (after - before) / self.dt - 0.1 * ctrl + 5.0
            }
            Reward::Standup => x_next[2] / self.dt - 0.1 * ctrl + 1.0,
            Reward::PoleUp => f64::from(u8::from(x_next[1].abs() <= 0.2)),
            Reward::DoublePole => {
                if !self.pose(x_next) {
                    return f64::NAN;
                }
                let [tx, _, ty] = self.data.site_position(self.points[0]);
                let (v1, v2) = (x_next[nq + 1], x_next[nq + 2]);
                10.0 - (0.01 * tx * tx + (ty - 2.0).powi(2)) - (1e-3 * v1 * v1 + 5e-3 * v2 * v2)
            }
            Reward::Reach => {
                if !self.pose(x_next) {
                    return f64::NAN;
                }
                let tip = self.data.body_position(self.points[0]);
                let target = self.data.body_position(self.points[1]);
                -distance(tip, target) - ctrl
            }
            Reward::Push => {
                if !self.pose(x_next) {
                    return f64::NAN;
                }
                let tip = self.data.body_position(self.points[0]);
                let object = self.data.body_position(self.points[1]);
                let goal = self.data.body_position(self.points[2]);
                -distance(object, goal) - 0.1 * ctrl - 0.5 * distance(object, tip).powi(2)
            }
        }
    }
}

/// Every MuJoCo benchmark: the 11 robots, 16 gravity and 40 morphology variants and
/// PusherMovingGoal.
pub fn all() -> Vec<MujocoBenchmark> {
    ROBOTS
        .iter()
        .flat_map(|r| {
            catalogue(r)
                .into_iter()
                .map(move |v| MujocoBenchmark::new(r, v, None))
        })
        .collect()
}
