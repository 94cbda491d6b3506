//! The Gym robots on MuJoCo: compiled masses of the variants against benchmarks.md §3, gravity,
//! our step against a plain C loop, determinism and common random numbers, rewards, and
//! unstable trajectories. Needs the Gym model files (scripts/fetch-gym-assets.sh).

use mpcfolio_benchmarks::generate::{generate, GenerateSpec, OnUnstable};
use mpcfolio_benchmarks::inputs::InputKind;
use mpcfolio_benchmarks::mujoco::{self, MujocoBenchmark, Variant};
use mpcfolio_core::control::Task;
use mpcfolio_core::data::Dataset;
use mpcfolio_core::plugin::{Benchmark, Simulator, StepStatus};
use mpcfolio_core::rng::Rng;
use mpcfolio_core::Result;
use mpcfolio_sim_mujoco::ObjectKind;
use std::path::Path;

fn benchmark(name: &str) -> MujocoBenchmark {
    mujoco::all()
        .into_iter()
        .find(|b| b.name() == name)
        .unwrap_or_else(|| panic!("no benchmark {name}"))
}

fn masses(name: &str) -> (Vec<(String, f64)>, f64) {
    let b = benchmark(name);
    let model = b
        .mujoco()
        .expect("gym assets (run scripts/fetch-gym-assets.sh)")
        .model();
    let named: Vec<(String, f64)> = model
        .body_masses()
        .iter()
        .enumerate()
        .skip(1)
        .map(|(i, m)| (model.name(ObjectKind::Body, i).unwrap(), *m))
        .collect();
    let total = named.iter().map(|(_, m)| m).sum();
    (named, total)
}

fn mass_of(list: &[(String, f64)], body: &str) -> f64 {
    list.iter().find(|(n, _)| n == body).unwrap().1
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn variant_masses_match_the_catalogue() {
    let (stock, total) = masses("Hopper");
    assert!(close(mass_of(&stock, "thigh"), 4.058, 1e-3), "{stock:?}");
    assert!(close(total, 15.82, 1e-2), "{total}");

    let (big, total_big) = masses("HopperBigThigh");
    let ratio = mass_of(&big, "thigh") / mass_of(&stock, "thigh");
    assert!(close(ratio, 1.613, 1e-3), "BigThigh ratio {ratio}");
    assert!(close(total_big, 18.31, 1e-2), "{total_big}");
    for body in ["torso", "leg", "foot"] {
        assert_eq!(
            mass_of(&big, body),
            mass_of(&stock, body),
            "{body} must not change"
        );
    }

    let (small_torso, total) = masses("HopperSmallTorso");
    assert!(close(mass_of(&stock, "torso"), 3.665, 1e-3));
    let r = mass_of(&small_torso, "torso") / mass_of(&stock, "torso");
    assert!(close(r, 0.542, 1e-3), "SmallTorso ratio {r}");
    assert!(close(total, 14.14, 1e-2), "{total}");

    let (small_leg, _) = masses("HopperSmallLeg");
    assert!(close(mass_of(&stock, "leg"), 2.781, 1e-3));
    let r = mass_of(&small_leg, "leg") / mass_of(&stock, "leg");
    assert!(close(r, 0.549, 1e-3), "SmallLeg ratio {r}");

    // HalfCheetah's settotalmass="14" rescales the other bodies.
    let (cheetah, total) = masses("HalfCheetah");
    let (cheetah_big, total_big) = masses("HalfCheetahBigThigh");
    assert!(close(total, 14.0, 1e-9) && close(total_big, 14.0, 1e-9));
    for (body, m) in &cheetah {
        let r = mass_of(&cheetah_big, body) / m;
        let expected = if body.ends_with("thigh") {
            1.624
        } else {
            0.831
        };
        assert!(
            close(r, expected, 1e-3),
            "{body}: ratio {r}, expected {expected}"
        );
    }
}

#[test]
fn gravity_variants_fall_at_their_gravity() {
    for (name, g) in [
        ("Hopper", -9.81),
        ("HopperGravityHalf", -4.905),
        ("HopperGravityOneAndHalf", -14.715),
        ("Walker2dGravityThreeQuarters", -7.3575),
        ("HumanoidGravityOneAndQuarter", -12.2625),
    ] {
        let b = benchmark(name);
        let sim = b.mujoco().unwrap();
        assert!(close(sim.model().gravity()[2], g, 1e-12), "{name}");
        if !name.starts_with("Hopper") {
            continue;
        }
        // Lifted 2 m, at rest, no torque: every body falls freely, so the root's vertical
        // velocity after one step of dt is g·dt.
        let mut x = b.task().initial_state;
        x[1] += 2.0;
        let mut next = vec![0.0; x.len()];
        let mut s = sim.session().unwrap();
        assert_eq!(s.step(&x, &[0.0; 3], &mut next), StepStatus::Ok);
        let nq = sim.model().nq();
        let vz = next[nq + 1];
        let dt = sim.system().dt;
        assert!(
            close(vz, g * dt, 1e-9 * dt.max(1.0)),
            "{name}: vz {vz}, g·dt {}",
            g * dt
        );
    }
}

fn spec(trajectories: usize, steps: usize, seed: u64) -> GenerateSpec {
    GenerateSpec {
        trajectories,
        steps,
        seed,
        input: InputKind::Uniform,
        on_unstable: OnUnstable::Fail,
    }
}

fn write_f64(path: &Path, values: impl Iterator<Item = f64>) {
    let bytes: Vec<u8> = values.flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap();
}

/// Compiles bench/peers/mujoco_loop.c (the benchmark's C peer) into `dir`.
fn c_loop(dir: &Path) -> std::path::PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/peers/mujoco_loop.c");
    let exe = dir.join("mujoco_loop");
    let status = std::process::Command::new("gcc")
        .args(["-O2", "-o"])
        .arg(&exe)
        .arg(&src)
        .arg("-lmujoco")
        .status()
        .expect("gcc runs");
    assert!(status.success(), "compiling {}", src.display());
    exe
}

#[test]
fn a_step_equals_a_plain_c_loop() {
    let dir = tempfile::tempdir().unwrap();
    let exe = c_loop(dir.path());
    for name in ["Hopper", "HalfCheetah", "Ant"] {
        let b = benchmark(name);
        let sim = b.mujoco().unwrap();
        let d = generate(&b, &spec(4, 40, 7), &|| {}).unwrap().dataset;
        let init = dir.path().join("init.bin");
        let controls = dir.path().join("controls.bin");
        let out = dir.path().join("out.bin");
        write_f64(
            &init,
            d.trajectories().iter().flat_map(|t| t.state(0).to_vec()),
        );
        write_f64(
            &controls,
            d.trajectories().iter().flat_map(|t| t.controls.clone()),
        );
        let model_path = mpcfolio_benchmarks::gym_assets::assets_dir().join(b.robot().file);
        let run = std::process::Command::new(&exe)
            .arg(&model_path)
            .arg(sim.substeps().to_string())
            .args(["4", "40"])
            .args([&init, &controls, &out])
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let c: Vec<f64> = std::fs::read(&out)
            .unwrap()
            .chunks(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
            .collect();
        let ours: Vec<f64> = d
            .trajectories()
            .iter()
            .flat_map(|t| t.states.clone())
            .collect();
        assert_eq!(ours.len(), c.len());
        let same = ours.iter().zip(&c).all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "{name}: our states differ from the C loop's");
    }
}

fn first_rows(d: &Dataset) -> Vec<Vec<f64>> {
    d.trajectories()
        .iter()
        .map(|t| t.state(0).to_vec())
        .collect()
}

#[test]
fn seeded_generation_is_deterministic_and_variants_share_random_numbers() {
    let hopper = benchmark("Hopper");
    let a = generate(&hopper, &spec(6, 30, 100), &|| {})
        .unwrap()
        .dataset;
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = one_thread
        .install(|| generate(&hopper, &spec(6, 30, 100), &|| {}))
        .unwrap()
        .dataset;
    assert_eq!(a.content_hash(), b.content_hash());
    let other = generate(&hopper, &spec(6, 30, 101), &|| {})
        .unwrap()
        .dataset;
    assert_ne!(a.content_hash(), other.content_hash());
    for variant in ["HopperBigThigh", "HopperGravityHalf"] {
        let v = generate(&benchmark(variant), &spec(6, 30, 100), &|| {})
            .unwrap()
            .dataset;
        assert_eq!(first_rows(&v), first_rows(&a), "{variant}: initial states");
        for (tv, ta) in v.trajectories().iter().zip(a.trajectories()) {
            assert_eq!(tv.controls, ta.controls, "{variant}: controls");
        }
        assert_ne!(
            v.content_hash(),
            a.content_hash(),
            "{variant} changes the dynamics"
        );
    }
}

#[test]
fn reset_distributions_follow_the_spec() {
    let mut rng: Rng = mpcfolio_core::rng::seeded(3);
    for b in mujoco::all() {
        let sim = b.mujoco().unwrap();
        let n = sim.system().n();
        let nq = sim.model().nq();
        let reference = b.task().initial_state;
        let mut x0 = vec![0.0; n];
        for _ in 0..20 {
            b.sample_data_initial_state(&mut rng, &mut x0);
            assert!(x0.iter().all(|v| v.is_finite()));
            match b.robot().name {
                "Hopper" | "Walker2d" => {
                    assert_eq!(x0[0], 0.0);
                    for (x, r) in x0.iter().zip(&reference).skip(1) {
                        assert!((x - r).abs() <= 0.005, "{}", b.name());
                    }
                }
                "Swimmer" => assert_eq!(&x0[..2], &[0.0, 0.0]),
                "Reacher" => {
                    let target = &x0[nq - 2..nq];
                    assert!(target[0].hypot(target[1]) < 0.2);
                    assert_eq!(&x0[n - 2..], &[0.0, 0.0]);
                }
                "Pusher" => {
                    let (object, goal) = (&x0[nq - 4..nq - 2], &x0[nq - 2..nq]);
                    assert!((object[0] - goal[0]).hypot(object[1] - goal[1]) > 0.17);
                    if b.variant() == &Variant::MovingGoal {
                        assert!((-0.2..=0.0).contains(&goal[0]) && (-0.1..=0.3).contains(&goal[1]));
                    } else {
                        assert_eq!(goal, &[0.0, 0.0]);
                    }
                    assert_eq!(&x0[n - 4..], &[0.0; 4]);
                }
                _ => {}
            }
        }
    }
}

fn rollout_score(b: &MujocoBenchmark, controls: impl Fn(usize) -> Vec<f64>) -> f64 {
    let sim = b.mujoco().unwrap();
    let task: Task = b.task();
    let (n, m) = (sim.system().n(), sim.system().m());
    let mut states = task.initial_state.clone();
    let mut us = Vec::new();
    let mut s = sim.session().unwrap();
    let mut next = vec![0.0; n];
    for t in 0..task.steps {
        let u = controls(t);
        let x = states[t * n..(t + 1) * n].to_vec();
        assert_eq!(
            s.step(&x, &u, &mut next),
            StepStatus::Ok,
            "{} step {t}",
            b.name()
        );
        states.extend_from_slice(&next);
        us.extend(u);
    }
    let mut reward = b.step_reward().unwrap().unwrap();
    task.score_rollout(&states, &us, (n, m), sim.system().dt, Some(reward.as_mut()))
        .unwrap()
}

#[test]
fn rewards_score_known_behaviour() {
    // An inverted pendulum left alone from upright falls: +1 only while |θ| ≤ 0.2.
    let ip = benchmark("InvertedPendulum");
    let score = rollout_score(&ip, |_| vec![0.0]);
    assert!(score > 0.0 && score < 200.0, "{score}");
    // The double pendulum balanced at qpos0 collects 10 − (y_tip − 2)² per step at first.
    let idp = benchmark("InvertedDoublePendulum");
    let mut r = idp.step_reward().unwrap().unwrap();
    let x = idp.task().initial_state;
    let upright = r.reward(&x, &[0.0], &x);
    assert!(upright > 9.0 && upright < 10.0, "{upright}");
    // Every robot scores finitely under zero and random controls.
    let mut rng: Rng = mpcfolio_core::rng::seeded(1);
    for b in mujoco::all()
        .iter()
        .filter(|b| b.variant() == &Variant::Stock)
    {
        let m = b.mujoco().unwrap().system().m();
        let bounds = b.mujoco().unwrap().control_bounds().to_vec();
        let zero = rollout_score(b, |_| vec![0.0; m]);
        assert!(zero.is_finite(), "{}", b.name());
        let random: Vec<Vec<f64>> = (0..200)
            .map(|_| {
                bounds
                    .iter()
                    .map(|(lo, hi)| rand::Rng::random_range(&mut rng, *lo..*hi))
                    .collect()
            })
            .collect();
        let score = rollout_score(b, |t| random[t].clone());
        assert!(score.is_finite(), "{}", b.name());
    }
    // Hopper: +1 alive per step and forward progress; the control cost is tiny.
    let hopper = benchmark("Hopper");
    let mut r = hopper.step_reward().unwrap().unwrap();
    let x = hopper.task().initial_state;
    let mut ahead = x.clone();
    ahead[0] += 0.008;
    assert!(close(r.reward(&x, &[0.0; 3], &ahead), 2.0, 1e-12));
    assert!(close(r.reward(&x, &[1.0, 1.0, 1.0], &x), 1.0 - 3e-3, 1e-12));
}

/// x′ = 2x + 0.01u for x > 0 (diverging), x′ = x/2 + 0.01u otherwise; unstable once |x′| > 100.
struct Diverging {
    system: mpcfolio_core::data::System,
}

struct DivergingSession;

impl mpcfolio_core::plugin::SimSession for DivergingSession {
    fn step(&mut self, x: &[f64], u: &[f64], next: &mut [f64]) -> StepStatus {
        next[0] = if x[0] > 0.0 { 2.0 * x[0] } else { 0.5 * x[0] } + 0.01 * u[0];
        if next[0].abs() > 100.0 {
            StepStatus::Unstable("|x| > 100".into())
        } else {
            StepStatus::Ok
        }
    }
}

impl Simulator for Diverging {
    fn name(&self) -> &str {
        "diverging"
    }
    fn system(&self) -> &mpcfolio_core::data::System {
        &self.system
    }
    fn control_bounds(&self) -> &[(f64, f64)] {
        &[(-1.0, 1.0)]
    }
    fn session(&self) -> Result<Box<dyn mpcfolio_core::plugin::SimSession + '_>> {
        Ok(Box::new(DivergingSession))
    }
}

impl Benchmark for Diverging {
    fn name(&self) -> &str {
        "diverging"
    }
    fn description(&self) -> &str {
        "unstable from positive initial states"
    }
    fn simulator(&self) -> Result<&dyn Simulator> {
        Ok(self)
    }
    fn task(&self) -> Task {
        Task {
            initial_state: vec![0.0],
            steps: 10,
            score: mpcfolio_core::control::TaskScore::RewardSum { offset: 0.0 },
        }
    }
    fn sample_data_initial_state(&self, rng: &mut Rng, x0: &mut [f64]) {
        x0[0] = rand::Rng::random_range(rng, -1.0..1.0);
    }
}

#[test]
fn unstable_trajectories_fail_drop_or_truncate_by_choice() {
    let b = Diverging {
        system: mpcfolio_core::data::System::new(&["x"], &["u"], 0.1).unwrap(),
    };
    let mut s = spec(40, 30, 5);
    let e = generate(&b, &s, &|| {}).unwrap_err().to_string();
    assert!(
        e.contains("trajectory") && e.contains("step") && e.contains("unstable"),
        "{e}"
    );

    s.on_unstable = OnUnstable::Drop;
    let dropped = generate(&b, &s, &|| {}).unwrap();
    assert!(!dropped.unstable.is_empty());
    assert_eq!(
        dropped.dataset.trajectories().len() + dropped.unstable.len(),
        40
    );
    for t in dropped.dataset.trajectories() {
        assert!(t.state(0)[0] <= 0.0 && t.len() == 30);
    }
    let recorded = &dropped.dataset.provenance.extra["unstable"];
    assert_eq!(recorded.as_array().unwrap().len(), dropped.unstable.len());

    s.on_unstable = OnUnstable::Truncate;
    let truncated = generate(&b, &s, &|| {}).unwrap();
    assert_eq!(truncated.unstable.len(), dropped.unstable.len());
    let short: Vec<_> = truncated
        .dataset
        .trajectories()
        .iter()
        .filter(|t| t.len() < 30)
        .collect();
    assert!(!short.is_empty());
    for t in &short {
        assert!(t.states.iter().all(|x| x.abs() <= 100.0));
    }
    for u in &truncated.unstable {
        let kept = u.action == "truncate";
        assert!(kept || u.step == 0, "{u:?}");
    }
}
