//! Our URDF robots on Rapier: every benchmark simulates deterministically, variants share their
//! robot's random numbers, scaled links carry the scaled mass and inertia, gravity variants
//! accelerate accordingly, and the soft arm's water forces balance and damp it.

use mpcfolio_benchmarks::generate::{generate, GenerateSpec, OnUnstable};
use mpcfolio_benchmarks::inputs::InputKind;
use mpcfolio_benchmarks::urdf_robots::{self, UrdfBenchmark};
use mpcfolio_core::plugin::{Benchmark, StepStatus};

fn spec(trajectories: usize, steps: usize, seed: u64) -> GenerateSpec {
    GenerateSpec {
        trajectories,
        steps,
        seed,
        input: InputKind::Uniform,
        on_unstable: OnUnstable::Fail,
    }
}

fn find(name: &str) -> UrdfBenchmark {
    urdf_robots::all()
        .unwrap()
        .into_iter()
        .find(|b| b.name() == name)
        .unwrap_or_else(|| panic!("no benchmark {name}"))
}

#[test]
fn every_urdf_benchmark_simulates_deterministically() {
    let all = urdf_robots::all().unwrap();
    // 5 robots with fixed bases (51 benchmarks) and the quadruped (4 gravity + 6 part variants).
    assert_eq!(all.len(), 62);
    for b in &all {
        let d = generate(b, &spec(3, 20, 9), &|| {}).unwrap().dataset;
        let again = generate(b, &spec(3, 20, 9), &|| {}).unwrap().dataset;
        assert_eq!(d.content_hash(), again.content_hash(), "{}", b.name());
        assert!(d
            .trajectories()
            .iter()
            .all(|t| t.states.iter().all(|v| v.is_finite())));
        assert_eq!(b.task().initial_state.len(), d.system().n(), "{}", b.name());
    }
}

#[test]
fn variants_share_initial_states_and_controls() {
    for (base, variant) in [
        ("acrobot-urdf", "acrobot-urdf-big-link2"),
        ("hopper-urdf", "hopper-urdf-gravity-half"),
        ("soft-arm-urdf", "soft-arm-urdf-small-tip"),
    ] {
        let a = generate(&find(base), &spec(4, 30, 100), &|| {})
            .unwrap()
            .dataset;
        let v = generate(&find(variant), &spec(4, 30, 100), &|| {})
            .unwrap()
            .dataset;
        for (ta, tv) in a.trajectories().iter().zip(v.trajectories()) {
            assert_eq!(ta.state(0), tv.state(0), "{variant}");
            assert_eq!(ta.controls, tv.controls, "{variant}");
        }
        assert_ne!(
            a.content_hash(),
            v.content_hash(),
            "{variant} changes the dynamics"
        );
        assert_eq!(
            v.provenance.variant.as_deref().map(|s| s.starts_with(base)),
            Some(true)
        );
    }
}

#[test]
fn scaled_links_have_scaled_mass_and_inertia() {
    let stock = find("hopper-urdf");
    let big = find("hopper-urdf-big-thigh");
    let (s, b) = (stock.rapier().unwrap(), big.rapier().unwrap());
    let factor: f64 = 1.25;
    let ratio = b.link_mass("thigh").unwrap() / s.link_mass("thigh").unwrap();
    assert!((ratio - factor.powi(3)).abs() < 1e-5, "mass ratio {ratio}");
    let (is, ib) = (
        s.link_inertia("thigh").unwrap(),
        b.link_inertia("thigh").unwrap(),
    );
    for k in 0..3 {
        let r = ib[k][k] / is[k][k];
        assert!((r - factor.powi(5)).abs() < 1e-4, "inertia ratio {r}");
    }
    for link in ["torso", "leg", "foot"] {
        assert_eq!(b.link_mass(link), s.link_mass(link), "{link}");
    }
}

#[test]
fn gravity_variants_accelerate_in_proportion() {
    // The acrobot released from horizontal: after a short step its shoulder speed scales with g.
    let speed = |name: &str| {
        let b = find(name);
        let sim = b.rapier().unwrap();
        let mut s = mpcfolio_core::plugin::Simulator::session(sim).unwrap();
        let x = [0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0];
        let mut next = [0.0; 4];
        assert_eq!(s.step(&x, &[0.0], &mut next), StepStatus::Ok);
        next[3]
    };
    let stock = speed("acrobot-urdf");
    assert!(stock < 0.0, "falls back towards hanging: {stock}");
    for (name, factor) in [
        ("acrobot-urdf-gravity-half", 0.5),
        ("acrobot-urdf-gravity-one-and-half", 1.5),
    ] {
        let r = speed(name) / stock;
        assert!((r - factor).abs() < 0.01 * factor, "{name}: ratio {r}");
    }
}

#[test]
fn the_soft_arm_hangs_still_and_its_bends_decay() {
    let b = find("soft-arm-urdf");
    let sim = b.rapier().unwrap();
    let mut s = mpcfolio_core::plugin::Simulator::session(sim).unwrap();
    let n = 20;
    let mut x: Vec<f64> = vec![0.0; n];
    let mut next = vec![0.0; n];
    for _ in 0..20 {
        assert_eq!(s.step(&x, &[0.0, 0.0], &mut next), StepStatus::Ok);
        x.copy_from_slice(&next);
    }
    assert!(
        x.iter().all(|v| v.abs() < 1e-4),
        "straight and at rest: {x:?}"
    );
    // Bent and released: springs, buoyancy and drag bring it back.
    let mut x: Vec<f64> = vec![0.0; n];
    x[0] = 0.5;
    x[5] = -0.5;
    let start: f64 = x.iter().map(|v| v.abs()).sum();
    for _ in 0..200 {
        assert_eq!(s.step(&x, &[0.0, 0.0], &mut next), StepStatus::Ok);
        x.copy_from_slice(&next);
    }
    let end: f64 = x.iter().map(|v| v.abs()).sum();
    assert!(end < 0.5 * start, "bend {start} → {end}");
}

#[test]
fn the_hopper_lands_on_the_ground() {
    // Dropped from rest with no torque: it ends on the ground, neither floating nor sinking.
    let b = find("hopper-urdf");
    let sim = b.rapier().unwrap();
    let mut s = mpcfolio_core::plugin::Simulator::session(sim).unwrap();
    let mut x = vec![0.0; 12];
    x[4] = 0.2;
    let mut next = vec![0.0; 12];
    let mut lowest = f64::INFINITY;
    for _ in 0..400 {
        assert_eq!(s.step(&x, &[0.0; 3], &mut next), StepStatus::Ok);
        x.copy_from_slice(&next);
        lowest = lowest.min(x[4]);
    }
    // q.rootz = 0 puts the foot 0.04 m above the ground; everything lies above −1.25 + radius.
    assert!(lowest > -1.25, "sank: {lowest}");
    assert!(x[4] < 0.0, "came down: {}", x[4]);
}

/// The quadruped held in its standing posture by joint PD control for `steps` steps; returns
/// the lowest torso height and the score's reward sum.
fn quadruped_stand(b: &UrdfBenchmark, steps: usize) -> (f64, f64, Vec<f64>) {
    let sim = b.rapier().unwrap();
    let mut s = mpcfolio_core::plugin::Simulator::session(sim).unwrap();
    let mut reward = b.step_reward().unwrap().expect("reward-scored");
    let mut x = b.task().initial_state;
    let n = x.len();
    let mut next = vec![0.0; n];
    let mut lowest = f64::INFINITY;
    let mut total = 0.0;
    for _ in 0..steps {
        // Joint angles at 7..15, rates at 21..29.
        let u: Vec<f64> = (0..8)
            .map(|j| (-3.0 * x[7 + j] - 0.03 * x[21 + j]).clamp(-2.0, 2.0))
            .collect();
        assert_eq!(s.step(&x, &u, &mut next), StepStatus::Ok);
        total += reward.reward(&x, &u, &next);
        x.copy_from_slice(&next);
        lowest = lowest.min(x[2]);
    }
    (lowest, total, x)
}

#[test]
fn the_quadruped_stands_on_its_floating_torso() {
    let b = find("quadruped-urdf");
    assert_eq!(b.rapier().unwrap().floating_base(), Some("torso"));
    let (lowest, total, x) = quadruped_stand(&b, 200);
    println!("quadruped standing 4 s: lowest torso {lowest:.4} m, reward sum {total:.2}");
    // The legs carry it at about its standing height, upright and in place.
    assert!(lowest > 0.25, "sagged to {lowest}");
    assert!(x[0].abs() < 0.05 && x[1].abs() < 0.05, "wandered: {x:?}");
    assert!(x[3] > 0.99, "tilted: {x:?}");
    // Healthy all the time, nearly still, small torques: Σ r ≈ 200, the score ≈ 0.
    assert!((total - 200.0).abs() < 5.0, "{total}");

    // Unpowered, it collapses onto the ground but stays above it.
    let sim = b.rapier().unwrap();
    let mut s = mpcfolio_core::plugin::Simulator::session(sim).unwrap();
    let mut x = b.task().initial_state;
    let mut next = x.clone();
    let mut lowest = f64::INFINITY;
    for _ in 0..200 {
        assert_eq!(s.step(&x, &[0.0; 8], &mut next), StepStatus::Ok);
        x.copy_from_slice(&next);
        lowest = lowest.min(x[2]);
    }
    println!(
        "quadruped unpowered: lowest torso {lowest:.4} m, end {:.4} m",
        x[2]
    );
    assert!(x[2] < 0.2, "should fold: {}", x[2]);
    assert!(lowest > 0.0, "sank through the ground: {lowest}");
}

#[test]
fn heavier_gravity_sags_the_standing_quadruped_more() {
    let (stock, _, _) = quadruped_stand(&find("quadruped-urdf"), 100);
    let (heavy, _, _) = quadruped_stand(&find("quadruped-urdf-gravity-one-and-half"), 100);
    assert!(heavy < stock, "stock {stock}, heavy {heavy}");
}
