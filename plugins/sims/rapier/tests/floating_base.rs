//! Floating-base robots: the free root's pose and twist against free-fall, torque-free
//! rotation and energy conservation. Run in release.

mod common;

use common::parse;
use mpcfolio_core::plugin::{Simulator, StepStatus};
use mpcfolio_sim_rapier::{RapierOptions, RapierSimulator};

const G: f64 = 9.81;

/// A box body (mass 2) whose centre of mass sits `com` from its link origin, optionally with
/// a pendulum arm on a hinge about y.
fn body_urdf(com: [f64; 3], arm: bool) -> String {
    let arm = if arm {
        r#"
  <link name="arm">
    <inertial><origin xyz="0 0 -0.25"/><mass value="0.5"/>
      <inertia ixx="0.0105" iyy="0.0105" izz="0.0005" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 -0.25"/><geometry><cylinder radius="0.03" length="0.5"/></geometry></collision>
  </link>
  <joint name="hinge" type="continuous">
    <parent link="body"/><child link="arm"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit effort="5" velocity="10"/>
  </joint>"#
    } else {
        ""
    };
    format!(
        r#"<robot name="floater">
  <link name="body">
    <inertial><origin xyz="{} {} {}"/><mass value="2"/>
      <inertia ixx="0.02" iyy="0.05" izz="0.06" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.4 0.3 0.2"/></geometry></collision>
  </link>{arm}
</robot>"#,
        com[0], com[1], com[2]
    )
}

fn floater(
    com: [f64; 3],
    arm: bool,
    gravity: f64,
    dt: f64,
    ground: Option<f64>,
) -> RapierSimulator {
    RapierSimulator::from_urdf(
        "floater",
        "floater.urdf",
        &parse(&body_urdf(com, arm)),
        RapierOptions {
            dt,
            substeps: 10,
            gravity: [0.0, 0.0, -gravity],
            controls: if arm { vec!["hinge".into()] } else { vec![] },
            floating_base: true,
            ground,
            ..RapierOptions::default()
        },
    )
    .unwrap()
}

fn run(sim: &RapierSimulator, x0: &[f64], u: &[f64], steps: usize) -> Vec<Vec<f64>> {
    let mut session = sim.session().unwrap();
    let mut xs = vec![x0.to_vec()];
    let mut next = vec![0.0; x0.len()];
    for _ in 0..steps {
        let status = session.step(xs.last().unwrap(), u, &mut next);
        assert_eq!(status, StepStatus::Ok);
        xs.push(next.clone());
    }
    xs
}

/// v rotated by the unit quaternion (w, x, y, z).
fn rotate(q: &[f64], v: [f64; 3]) -> [f64; 3] {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    [0, 1, 2].map(|i| (0..3).map(|k| r[i][k] * v[k]).sum())
}

#[test]
fn state_names_lead_with_the_base() {
    let sim = floater([0.0; 3], true, G, 0.01, None);
    assert_eq!(sim.floating_base(), Some("body"));
    let names = &sim.system().state_names;
    assert_eq!(
        names,
        &[
            "q.body.x",
            "q.body.y",
            "q.body.z",
            "q.body.qw",
            "q.body.qx",
            "q.body.qy",
            "q.body.qz",
            "q.hinge",
            "qd.body.vx",
            "qd.body.vy",
            "qd.body.vz",
            "qd.body.wx",
            "qd.body.wy",
            "qd.body.wz",
            "qd.hinge"
        ]
    );
    let fixed = RapierSimulator::from_urdf(
        "fixed",
        "floater.urdf",
        &parse(&body_urdf([0.0; 3], true)),
        RapierOptions {
            controls: vec!["hinge".into()],
            ..RapierOptions::default()
        },
    )
    .unwrap();
    assert_eq!(fixed.floating_base(), None);
    assert_eq!(fixed.system().state_names, ["q.hinge", "qd.hinge"]);
}

#[test]
fn a_free_body_falls_and_keeps_its_spin() {
    // Tilted, moving sideways: z(t) = z0 − g t²/2, x(t) = x0 + v t, orientation fixed.
    let com = [0.05, -0.02, 0.03];
    let sim = floater(com, false, G, 0.01, None);
    let h = (0.3f64 / 2.0).sin();
    let x0 = [
        0.1,
        0.2,
        5.0,
        (0.3f64 / 2.0).cos(),
        h,
        0.0,
        0.0,
        0.5,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ];
    let xs = run(&sim, &x0, &[], 100);
    let end = xs.last().unwrap();
    let t = 1.0;
    // Rapier's symplectic Euler with sub-step h: v_n = −g h n, z_n = z0 − g h² n(n+1)/2,
    // which is g h t / 2 below the continuous z0 − g t²/2.
    let (h, n) = (0.001, 1000.0);
    let discrete = 5.0 - G * h * h * n * (n + 1.0) / 2.0;
    println!(
        "free fall 1 s: z {:.6} (symplectic Euler {discrete:.6}, continuous {:.6})",
        end[2],
        5.0 - 0.5 * G * t * t
    );
    assert!((end[2] - discrete).abs() < 1e-4, "{end:?}");
    assert!((end[0] - 0.6).abs() < 1e-4, "{end:?}");
    assert!((end[1] - 0.2).abs() < 1e-4, "{end:?}");
    assert!((end[9] + G * t).abs() < 1e-3, "{end:?}");
    for k in 3..7 {
        assert!(
            (end[k] - x0[k]).abs() < 1e-5,
            "orientation drifted: {end:?}"
        );
    }
}

#[test]
fn torque_free_rotation_keeps_the_centre_of_mass_still() {
    // No gravity; spinning about the principal z axis through the centre of mass, which is off
    // the link origin: the origin circles the centre of mass, which stays put.
    let com = [0.1, 0.05, 0.0];
    let sim = floater(com, false, 0.0, 0.01, None);
    let w = 2.0;
    // v_origin = −ω × c for a still centre of mass.
    let x0 = [
        0.0,
        0.0,
        1.0,
        1.0,
        0.0,
        0.0,
        0.0,
        w * com[1],
        -w * com[0],
        0.0,
        0.0,
        0.0,
        w,
    ];
    let xs = run(&sim, &x0, &[], 100);
    let mut worst: f64 = 0.0;
    for x in &xs {
        let c = rotate(&x[3..7], com);
        let centre = [x[0] + c[0], x[1] + c[1], x[2] + c[2]];
        let drift = ((centre[0] - com[0]).powi(2) + (centre[1] - com[1]).powi(2)).sqrt();
        worst = worst.max(drift).max((centre[2] - 1.0).abs());
    }
    let end = xs.last().unwrap();
    // After 1 s at 2 rad/s the body has turned 2 rad about z.
    let angle = 2.0 * end[6].atan2(end[3]);
    println!("torque-free spin 1 s: centre of mass drift {worst:.2e} m, angle {angle:.5} rad");
    assert!(worst < 1e-4, "centre of mass drifted {worst} m");
    assert!((angle - 2.0).abs() < 1e-3, "turned {angle} rad");
    assert!((end[12] - w).abs() < 1e-4);
}

#[test]
fn a_floating_chain_conserves_energy() {
    // No gravity (in free fall symplectic Euler loses ½ m g² h² per sub-step, 0.6 J over
    // these 5 s), no ground, no torque: the base tumbles and the arm swings, trading kinetic
    // energy between them; the total stays.
    let sim = floater([0.02, 0.0, 0.01], true, 0.0, 0.01, None);
    let x0 = [
        0.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.3, 0.0, 1.0, 0.5, -0.7, 0.2, 2.0,
    ];
    let e0 = sim.total_energy(&x0);
    let xs = run(&sim, &x0, &[0.0], 500);
    let worst = xs
        .iter()
        .map(|x| (sim.total_energy(x) - e0).abs())
        .fold(0.0, f64::max);
    let scale = e0.abs().max(1.0);
    println!(
        "floating chain 5 s: energy {e0:.4} J, worst change {worst:.3e} J ({:.3} %)",
        100.0 * worst / scale
    );
    assert!(worst / scale < 0.01, "energy changed by {worst} J of {e0}");
    // The quaternion stays unit.
    let end = xs.last().unwrap();
    let norm: f64 = end[3..7].iter().map(|q| q * q).sum::<f64>().sqrt();
    assert!((norm - 1.0).abs() < 1e-9);
}

#[test]
fn a_joint_torque_turns_the_base_the_other_way() {
    // No gravity: a hinge torque spins the arm one way and the body the other, with zero
    // total angular momentum about y.
    let sim = floater([0.0; 3], true, 0.0, 0.01, None);
    let mut x0 = vec![0.0; 15];
    x0[2] = 1.0;
    x0[3] = 1.0;
    let xs = run(&sim, &x0, &[1.0], 20);
    let end = xs.last().unwrap();
    assert!(end[14] > 0.1, "the arm spins up: {end:?}");
    assert!(
        end[12] < -1e-3 || end[11] < -1e-3,
        "the body turns back: {end:?}"
    );
}

#[test]
fn a_floating_body_lands_on_the_ground() {
    let sim = floater([0.0; 3], false, G, 0.01, Some(0.0));
    let x0 = [
        0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    ];
    let xs = run(&sim, &x0, &[], 200);
    let end = xs.last().unwrap();
    println!("box landed: height {:.4} m (half-height 0.1)", end[2]);
    assert!((end[2] - 0.1).abs() < 0.01, "rests on its face: {end:?}");
    assert!(
        end[7..13].iter().all(|v| v.abs() < 0.05),
        "at rest: {end:?}"
    );
}

#[test]
fn a_zero_quaternion_is_unstable_not_a_panic() {
    let sim = floater([0.0; 3], false, G, 0.01, None);
    let mut session = sim.session().unwrap();
    let x = [0.0; 13];
    let mut next = [0.0; 13];
    match session.step(&x, &[], &mut next) {
        StepStatus::Unstable(reason) => assert!(reason.contains("quaternion"), "{reason}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_massless_free_root_is_an_error() {
    let urdf = r#"<robot name="r">
  <link name="base"/>
  <link name="arm">
    <inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j" type="continuous"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/></joint>
</robot>"#;
    let err = RapierSimulator::from_urdf(
        "r",
        "r.urdf",
        &parse(urdf),
        RapierOptions {
            floating_base: true,
            ..RapierOptions::default()
        },
    )
    .err()
    .expect("an error")
    .to_string();
    assert!(err.contains("r.urdf") && err.contains("base"), "{err}");
}
