//! Physics of the Rapier simulator against analytic references. Run in release:
//! `cargo test -p mpcfolio-sim-rapier --release -- --nocapture` shows the measured figures.

mod common;

use common::{chain, chain_urdf, from_spong, parse, to_spong, Rod, Spong};
use mpcfolio_core::plugin::{SimSession, Simulator, StepStatus};
use mpcfolio_sim_rapier::{JointSpring, LinkForces, RapierOptions, RapierSimulator};
use std::sync::Arc;

const G: f64 = 9.81;

fn acrobot_rods() -> [Rod; 2] {
    [Rod::uniform(1.0, 1.0), Rod::uniform(1.0, 1.0)]
}

fn options(dt: f64, substeps: usize) -> RapierOptions {
    RapierOptions {
        dt,
        substeps,
        gravity: [0.0, 0.0, -G],
        ..RapierOptions::default()
    }
}

/// Max |θ_rapier − θ_spong| over `steps` steps of dt from x0 under constant torques.
fn acrobot_error(
    sim: &RapierSimulator,
    x0: [f64; 4],
    u: &[f64],
    tau: [f64; 2],
    steps: usize,
) -> f64 {
    let dt = sim.system().dt;
    let spong = Spong::new(acrobot_rods()[0], acrobot_rods()[1], G);
    let mut session = sim.session().unwrap();
    let mut x = x0.to_vec();
    let mut next = vec![0.0; 4];
    let mut s = to_spong(&x0);
    let h = 1e-5;
    let per_step = (dt / h).round() as usize;
    let mut worst: f64 = 0.0;
    for _ in 0..steps {
        assert_eq!(session.step(&x, u, &mut next), StepStatus::Ok);
        for _ in 0..per_step {
            s = spong.rk4(s, tau, h);
        }
        let reference = from_spong(s);
        worst = worst
            .max((next[0] - reference[0]).abs())
            .max((next[1] - reference[1]).abs());
        x.copy_from_slice(&next);
    }
    worst
}

#[test]
fn acrobot_matches_spong_equations() {
    let rods = acrobot_rods();
    let x0 = [0.5, -0.3, 0.0, 0.0];
    let mut chosen = f64::NAN;
    for substeps in [10, 20, 50, 100] {
        let sim = chain(&rods, options(0.01, substeps));
        let err = acrobot_error(&sim, x0, &[], [0.0; 2], 100);
        println!(
            "acrobot vs Spong, 1 s from θ = (0.5, −0.3): dt 0.01, {substeps} substeps: \
             max error {err:.2e} rad"
        );
        if substeps == 20 {
            chosen = err;
        }
    }
    assert!(chosen < 1e-3, "max error {chosen} rad with 20 substeps");

    // Rapier's own solver substeps (4 iterations per Rapier step, forces held per step)
    // integrate as finely as 4× our substeps.
    let sim = chain(
        &rods,
        RapierOptions {
            solver_iterations: 4,
            ..options(0.01, 5)
        },
    );
    let err = acrobot_error(&sim, x0, &[], [0.0; 2], 100);
    println!("  5 substeps × 4 Rapier solver iterations: max error {err:.2e} rad");
    assert!(err < 1e-3, "{err}");
}

#[test]
fn acrobot_large_swing_and_torque_match_spong() {
    let rods = acrobot_rods();
    // Spong's q = (0.5, −0.3): link 1 above the horizontal.
    let x0 = from_spong([0.5, -0.3, 0.0, 0.0]);
    for substeps in [50, 100] {
        let sim = chain(&rods, options(0.01, substeps));
        let err = acrobot_error(&sim, x0, &[], [0.0; 2], 100);
        println!(
            "acrobot vs Spong, 1 s from Spong q = (0.5, −0.3): dt 0.01, {substeps} substeps: \
             max error {err:.2e} rad"
        );
        if substeps == 100 {
            assert!(err < 1e-3, "{err}");
        }
    }

    // The acrobot proper: torque at the elbow only (a control on j2, a reaction on link 1),
    // from the hanging start; first-order convergence shows the torque is the right one.
    let mut errors = Vec::new();
    for substeps in [20, 50, 100] {
        let err = elbow_torque_error(substeps, [0.5, -0.3, 0.0, 0.0]);
        println!(
            "acrobot with elbow torque 1.5 N·m vs Spong, 1 s from θ = (0.5, −0.3), {substeps} \
             substeps: max error {err:.2e} rad"
        );
        errors.push(err);
    }
    assert!(errors[1] < 1e-3, "{errors:?}");
    assert!(errors[2] < 0.6 * errors[1], "no convergence: {errors:?}");
}

fn elbow_torque_error(substeps: usize, x0: [f64; 4]) -> f64 {
    let rods = acrobot_rods();
    let sim = chain(
        &rods,
        RapierOptions {
            controls: vec!["j2".into()],
            ..options(0.01, substeps)
        },
    );
    assert_eq!(sim.state_joint_names(), ["j2", "j1"]);
    // State order is (q.j2, q.j1, qd.j2, qd.j1): permute to and from (j1, j2).
    let spong = Spong::new(rods[0], rods[1], G);
    let mut session = sim.session().unwrap();
    let mut x = vec![x0[1], x0[0], x0[3], x0[2]];
    let mut next = vec![0.0; 4];
    let mut s = to_spong(&x0);
    let mut worst: f64 = 0.0;
    for _ in 0..100 {
        assert_eq!(session.step(&x, &[1.5], &mut next), StepStatus::Ok);
        for _ in 0..1000 {
            s = spong.rk4(s, [0.0, 1.5], 1e-5);
        }
        let r = from_spong(s);
        worst = worst
            .max((next[1] - r[0]).abs())
            .max((next[0] - r[1]).abs());
        x.copy_from_slice(&next);
    }
    worst
}

#[test]
fn energy_is_conserved_without_damping_or_torque() {
    let rods = acrobot_rods();
    let spong = Spong::new(rods[0], rods[1], G);
    let x0 = [0.5, -0.3, 0.0, 0.0];
    for substeps in [10, 20] {
        let sim = chain(&rods, options(0.01, substeps));
        let mut session = sim.rapier_session();
        let e0 = session.total_energy(&x0);
        // Our energy (potential zero at z = 0 = joint 1) equals Spong's.
        let reference = spong.energy(to_spong(&x0));
        assert!(
            (e0 - reference).abs() < 1e-4 * reference.abs(),
            "{e0} vs {reference}"
        );
        // Drift relative to the energy above the resting state (the swing's energy), a
        // stricter scale than |E| whose zero is arbitrary.
        let e_rest = spong.energy(to_spong(&[0.0; 4]));
        let swing = e0 - e_rest;
        let mut x = x0.to_vec();
        let mut next = vec![0.0; 4];
        let mut drift: f64 = 0.0;
        for _ in 0..500 {
            assert_eq!(session.step(&x, &[], &mut next), StepStatus::Ok);
            x.copy_from_slice(&next);
            let e = session.total_energy(&x);
            drift = drift.max((e - e0).abs());
        }
        println!(
            "energy over 5 s, dt 0.01, {substeps} substeps: max |E − E0| = {drift:.2e} J = \
             {:.3} % of the swing energy {swing:.3} J ({:.4} % of |E0| = {:.3} J)",
            100.0 * drift / swing,
            100.0 * drift / e0.abs(),
            e0.abs()
        );
        assert!(drift < 0.01 * swing, "drift {drift} J of {swing} J");
    }
}

const INERTIA_URDF: &str = r#"<robot name="tensor">
  <link name="base"/>
  <link name="arm">
    <inertial>
      <origin xyz="0.1 -0.05 0.2" rpy="0.3 -0.2 0.7"/>
      <mass value="2.5"/>
      <inertia ixx="0.04" ixy="0.003" ixz="-0.002" iyy="0.05" iyz="0.004" izz="0.03"/>
    </inertial>
  </link>
  <link name="tip">
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="0.4"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.003"/>
    </inertial>
    <collision><geometry><cylinder radius="0.02" length="0.1"/></geometry></collision>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="3" velocity="5"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="arm"/><child link="tip"/><origin xyz="0 0 0.4" rpy="0 1.5707963 0"/>
    <axis xyz="1 0 0"/><limit lower="-0.1" upper="0.3" effort="20" velocity="1"/>
    <dynamics damping="0.7"/>
  </joint>
</robot>"#;

fn rpy_matrix(rpy: [f64; 3]) -> [[f64; 3]; 3] {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

/// The URDF inertial of a link in the link frame: R·I·Rᵀ.
fn urdf_inertia(link: &urdf_rs::Link) -> [[f64; 3]; 3] {
    let i = &link.inertial.inertia;
    let m = [
        [i.ixx, i.ixy, i.ixz],
        [i.ixy, i.iyy, i.iyz],
        [i.ixz, i.iyz, i.izz],
    ];
    let r = rpy_matrix(link.inertial.origin.rpy.0);
    std::array::from_fn(|a| {
        std::array::from_fn(|b| {
            (0..3)
                .flat_map(|k| (0..3).map(move |l| (k, l)))
                .map(|(k, l)| r[a][k] * m[k][l] * r[b][l])
                .sum()
        })
    })
}

fn check_masses(sim: &RapierSimulator, robot: &urdf_rs::Robot) {
    for link in &robot.links {
        let mass = sim.link_mass(&link.name).unwrap();
        assert!(
            (mass - link.inertial.mass.value).abs() <= 1e-6 * link.inertial.mass.value,
            "{}: mass {mass} vs {}",
            link.name,
            link.inertial.mass.value
        );
        let com = sim.link_com(&link.name).unwrap();
        for (a, b) in com.iter().zip(link.inertial.origin.xyz.0) {
            assert!((a - b).abs() < 1e-6, "{}: com {com:?}", link.name);
        }
        let want = urdf_inertia(link);
        let got = sim.link_inertia(&link.name).unwrap();
        let scale = want.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        for a in 0..3 {
            for b in 0..3 {
                assert!(
                    (got[a][b] - want[a][b]).abs() <= 1e-5 * scale.max(1e-12),
                    "{}: inertia {got:?} vs {want:?}",
                    link.name
                );
            }
        }
    }
}

#[test]
fn masses_and_inertias_match_the_urdf() {
    let mut robot = parse(INERTIA_URDF);
    let sim = RapierSimulator::from_urdf("t", "tensor.urdf", &robot, options(0.01, 10)).unwrap();
    check_masses(&sim, &robot);
    assert_eq!(sim.link_mass("nope"), None);
    assert_eq!(sim.link_inertia("nope"), None);

    // A link scaled by s: mass × s³, inertia × s⁵ (by hand), rebuilt.
    let s: f64 = 1.7;
    let arm = robot.links.iter_mut().find(|l| l.name == "arm").unwrap();
    arm.inertial.mass.value *= s.powi(3);
    let i = &mut arm.inertial.inertia;
    for v in [
        &mut i.ixx, &mut i.ixy, &mut i.ixz, &mut i.iyy, &mut i.iyz, &mut i.izz,
    ] {
        *v *= s.powi(5);
    }
    let scaled = RapierSimulator::from_urdf("t", "tensor.urdf", &robot, options(0.01, 10)).unwrap();
    check_masses(&scaled, &robot);
    let ratio = scaled.link_mass("arm").unwrap() / sim.link_mass("arm").unwrap();
    assert!((ratio - s.powi(3)).abs() < 1e-5, "{ratio}");
    let ratio = scaled.link_inertia("arm").unwrap()[2][2] / sim.link_inertia("arm").unwrap()[2][2];
    assert!((ratio - s.powi(5)).abs() < 1e-4, "{ratio}");
}

fn run(session: &mut dyn SimSession, x0: &[f64], u: &[f64], steps: usize) -> Vec<f64> {
    let mut x = x0.to_vec();
    let mut next = vec![0.0; x0.len()];
    for _ in 0..steps {
        assert_eq!(session.step(&x, u, &mut next), StepStatus::Ok);
        x.copy_from_slice(&next);
    }
    x
}

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

fn check_determinism(sim: &RapierSimulator, x: &[f64], u: &[f64], other_x: &[f64]) {
    let n = x.len();
    let mut a = sim.session().unwrap();
    let mut b = sim.session().unwrap();
    let (mut x1, mut x2) = (vec![0.0; n], vec![0.0; n]);
    // Same (x, u) twice on one session, and on another session.
    assert_eq!(a.step(x, u, &mut x1), StepStatus::Ok);
    assert_eq!(a.step(x, u, &mut x2), StepStatus::Ok);
    assert_eq!(bits(&x1), bits(&x2), "same session");
    assert_eq!(b.step(x, u, &mut x2), StepStatus::Ok);
    assert_eq!(bits(&x1), bits(&x2), "two sessions");
    // After another trajectory on the session, a cold step from x equals a fresh one.
    run(&mut *a, other_x, u, 30);
    assert_eq!(a.step(x, u, &mut x2), StepStatus::Ok);
    assert_eq!(bits(&x1), bits(&x2), "after another trajectory");
    // Sessions on other threads agree.
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..2)
            .map(|_| {
                scope.spawn(|| {
                    let mut s = sim.session().unwrap();
                    let mut out = vec![0.0; n];
                    assert_eq!(s.step(x, u, &mut out), StepStatus::Ok);
                    run(&mut *s, &out, u, 20)
                })
            })
            .collect();
        let results: Vec<_> = handles.into_iter().map(|h| h.join().unwrap()).collect();
        assert_eq!(bits(&results[0]), bits(&results[1]), "threads");
    });
}

/// Continuing from a session's own output vs starting cold from the same state on a fresh
/// session: the largest difference after `steps` more steps.
fn warm_start_effect(sim: &RapierSimulator, x0: &[f64], u: &[f64], steps: usize) -> f64 {
    let mut warm = sim.session().unwrap();
    let mid = run(&mut *warm, x0, u, steps);
    let warm_end = run(&mut *warm, &mid, u, steps);
    let mut cold = sim.session().unwrap();
    let cold_end = run(&mut *cold, &mid, u, steps);
    warm_end
        .iter()
        .zip(&cold_end)
        .fold(0.0, |m, (a, b)| m.max((a - b).abs()))
}

#[test]
fn steps_are_deterministic() {
    let rods = [Rod::uniform(1.0, 0.5); 3];
    let sim = chain(
        &rods,
        RapierOptions {
            controls: vec!["j2".into(), "j1".into()],
            ..options(0.01, 10)
        },
    );
    let x = [0.3, -0.2, 0.4, 1.0, -0.5, 0.2];
    check_determinism(&sim, &x, &[0.7, -0.4], &[1.0, 0.5, -0.5, 0.0, 2.0, -1.0]);
    let diff = warm_start_effect(&sim, &x, &[0.7, -0.4], 50);
    println!("no contacts: continuing vs cold start from the same state differ by {diff:e}");
    assert_eq!(diff, 0.0, "without contacts a cold start is exact");

    // With ground contact (the world is recloned on a cold start).
    let sim = dropper(Some(0.0));
    check_determinism(&sim, &[0.3, 0.0], &[], &[0.5, -1.0]);
    let diff = warm_start_effect(&sim, &[0.3, 0.0], &[], 40);
    println!(
        "box on the ground: continuing vs cold start from the same state differ by {diff:.2e} \
         after 40 more steps"
    );
    let sim = foot_pendulum();
    let mut session = sim.session().unwrap();
    let touching = run(&mut *session, &[1.2, 0.0], &[], 40);
    check_determinism(&sim, &touching, &[], &[1.0, 0.5]);
    for steps in [25, 30, 40] {
        let diff = warm_start_effect(&sim, &[1.2, 0.0], &[], steps);
        println!(
            "box foot swinging into the ground: continuing vs cold start from the state after \
             {steps} steps differ by {diff:.2e} after {steps} more steps (contact warm start)"
        );
    }
}

#[test]
fn controls_are_clipped_to_bounds() {
    let rods = [Rod::uniform(1.0, 0.5); 2];
    let sim = chain(
        &rods,
        RapierOptions {
            controls: vec!["j1".into(), "j2".into()],
            ..options(0.01, 5)
        },
    );
    assert_eq!(sim.control_bounds(), [(-5.0, 5.0), (-5.0, 5.0)]);
    let x = [0.2, 0.1, 0.0, 0.0];
    let step = |u: &[f64]| {
        let mut next = vec![0.0; 4];
        assert_eq!(
            sim.session().unwrap().step(&x, u, &mut next),
            StepStatus::Ok
        );
        bits(&next)
    };
    assert_eq!(step(&[100.0, -7.0]), step(&[5.0, -5.0]));
    assert_ne!(step(&[4.0, -5.0]), step(&[5.0, -5.0]));

    let bounded = chain(
        &rods,
        RapierOptions {
            controls: vec!["j1".into()],
            control_bounds: Some(vec![(-1.0, 2.0)]),
            ..options(0.01, 5)
        },
    );
    assert_eq!(bounded.control_bounds(), [(-1.0, 2.0)]);
    let mut s = bounded.session().unwrap();
    let (mut a, mut b) = (vec![0.0; 4], vec![0.0; 4]);
    s.step(&x, &[-3.0], &mut a);
    s.step(&x, &[-1.0], &mut b);
    assert_eq!(bits(&a), bits(&b));

    let status = s.step(&x, &[f64::NAN], &mut a);
    assert!(
        matches!(status, StepStatus::Unstable(ref why) if why.contains("j1")),
        "{status:?}"
    );
    let status = s.step(&[f64::INFINITY, 0.0, 0.0, 0.0], &[0.0], &mut a);
    assert!(
        matches!(status, StepStatus::Unstable(ref why) if why.contains("q.j1")),
        "{status:?}"
    );
    // The session recovers.
    assert_eq!(s.step(&x, &[-1.0], &mut a), StepStatus::Ok);
    assert_eq!(bits(&a), bits(&b));
}

fn build_error(urdf: &str, options: RapierOptions) -> String {
    match RapierSimulator::from_urdf("t", "robot.urdf", &parse(urdf), options) {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn tree_errors_are_those_of_the_urdf_checks() {
    // A cycle, a second parent and a missing link: the builder's tree check is the URDF
    // crate's, word for word.
    let link = |n: &str| {
        format!(
            r#"<link name="{n}"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>"#
        )
    };
    let joint = |n: &str, p: &str, c: &str| {
        format!(
            r#"<joint name="{n}" type="revolute"><parent link="{p}"/><child link="{c}"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="5" velocity="5"/></joint>"#
        )
    };
    let robot = |parts: Vec<String>| format!("<robot name=\"t\">{}</robot>", parts.concat());
    let cases = [
        robot(vec![
            link("a"),
            link("b"),
            joint("j1", "a", "b"),
            joint("j2", "b", "a"),
        ]),
        robot(vec![
            link("a"),
            link("b"),
            link("c"),
            joint("j1", "a", "c"),
            joint("j2", "b", "c"),
        ]),
        robot(vec![link("a"), joint("j1", "a", "nowhere")]),
    ];
    for text in cases {
        let err = build_error(&text, options(0.01, 5));
        let expected = mpcfolio_urdf::validate_tree("robot.urdf", &parse(&text))
            .unwrap_err()
            .to_string();
        assert_eq!(err, expected);
    }
}

#[test]
fn bad_controls_and_meshes_are_errors() {
    let urdf = chain_urdf(&[Rod::uniform(1.0, 0.5); 2], false);
    let err = build_error(
        &urdf,
        RapierOptions {
            controls: vec!["elbow".into()],
            ..options(0.01, 5)
        },
    );
    println!("{err}");
    assert!(
        err.contains("robot.urdf") && err.contains("`elbow`") && err.contains("j1, j2"),
        "{err}"
    );

    let fixed = INERTIA_URDF.replace(
        r#"name="shoulder" type="revolute""#,
        r#"name="shoulder" type="fixed""#,
    );
    let err = build_error(
        &fixed,
        RapierOptions {
            controls: vec!["shoulder".into()],
            ..options(0.01, 5)
        },
    );
    assert!(err.contains("`shoulder`") && err.contains("slide"), "{err}");

    let no_effort = urdf.replace(r#"effort="5" "#, "");
    let err = build_error(
        &no_effort,
        RapierOptions {
            controls: vec!["j2".into()],
            ..options(0.01, 5)
        },
    );
    println!("{err}");
    assert!(
        err.contains("joint `j2`") && err.contains("effort"),
        "{err}"
    );

    let mesh = INERTIA_URDF.replace(
        r#"<cylinder radius="0.02" length="0.1"/>"#,
        r#"<mesh filename="package://arm/tip.stl"/>"#,
    );
    let err = build_error(&mesh, options(0.01, 5));
    println!("{err}");
    assert!(
        err.contains("robot.urdf") && err.contains("link `tip`") && err.contains("tip.stl"),
        "{err}"
    );

    let floating = INERTIA_URDF.replace(r#"type="prismatic""#, r#"type="floating""#);
    let err = build_error(&floating, options(0.01, 5));
    assert!(
        err.contains("joint `slide`") && err.contains("Floating"),
        "{err}"
    );

    let spring = build_error(
        &urdf,
        RapierOptions {
            joint_springs: vec![JointSpring {
                joint: "j9".into(),
                stiffness: 1.0,
                damping: 0.0,
            }],
            ..options(0.01, 5)
        },
    );
    assert!(spring.contains("`j9`"), "{spring}");
}

/// A box on a vertical slider (world → prismatic z → box link), 0.2 m cube, centre at q.
fn dropper(ground: Option<f64>) -> RapierSimulator {
    let urdf = r#"<robot name="dropper">
      <link name="world"/>
      <link name="box">
        <inertial><mass value="2"/><inertia ixx="0.013" ixy="0" ixz="0" iyy="0.013" iyz="0" izz="0.013"/></inertial>
        <collision><geometry><box size="0.2 0.2 0.2"/></geometry></collision>
      </link>
      <joint name="z" type="prismatic">
        <parent link="world"/><child link="box"/><axis xyz="0 0 1"/>
      </joint>
    </robot>"#;
    RapierSimulator::from_urdf(
        "dropper",
        "dropper.urdf",
        &parse(urdf),
        RapierOptions {
            ground,
            ..options(0.01, 10)
        },
    )
    .unwrap()
}

/// A 1 m pendulum with a 0.1 m box foot at its end, over a ground 3 cm above the foot's
/// lowest point.
fn foot_pendulum() -> RapierSimulator {
    RapierSimulator::from_urdf(
        "foot",
        "foot.urdf",
        &parse(&chain_urdf(&[Rod::uniform(1.0, 1.0)], true)),
        RapierOptions {
            ground: Some(-1.02),
            ..options(0.01, 10)
        },
    )
    .unwrap()
}

#[test]
fn a_dropped_box_rests_on_the_ground() {
    let ground = 0.25;
    let sim = dropper(Some(ground));
    let mut session = sim.session().unwrap();
    let x = run(&mut *session, &[1.0, 0.0], &[], 300);
    let bottom = x[0] - 0.1;
    println!(
        "box dropped from 0.65 m above the ground: after 3 s its bottom is {:.1e} m above the \
         ground, speed {:.1e} m/s",
        bottom - ground,
        x[1]
    );
    assert!(
        bottom > ground - 0.005 && bottom < ground + 0.005,
        "bottom at {bottom}"
    );
    assert!(x[1].abs() < 1e-2, "still moving at {}", x[1]);

    // Without a ground it falls freely: z = 1 − g t²/2 (first-order integration error).
    let sim = dropper(None);
    let mut session = sim.session().unwrap();
    let x = run(&mut *session, &[1.0, 0.0], &[], 50);
    let want = 1.0 - G * 0.5 * 0.5 / 2.0;
    assert!((x[0] - want).abs() < 0.01, "{} vs {want}", x[0]);
    assert!((x[1] + G * 0.5).abs() < 1e-4, "{}", x[1]);

    // A box-footed pendulum swinging down onto the ground stops with its foot above it.
    let sim = foot_pendulum();
    let mut session = sim.session().unwrap();
    let x = run(&mut *session, &[1.2, 0.0], &[], 300);
    // Lowest corner of the 0.1 m box centred at the rod's end, tilted by θ.
    let (s, c) = x[0].sin_cos();
    let lowest = -c - 0.05 * (c.abs() + s.abs());
    println!(
        "box foot at rest: angle {:.3} rad, lowest corner {lowest:.4} m (ground −1.02), speed \
         {:.1e} rad/s",
        x[0], x[1]
    );
    assert!(lowest > -1.02 - 0.005, "foot through the ground: {lowest}");
    assert!(
        x[0].abs() > 0.05,
        "the ground must hold the foot up: {}",
        x[0]
    );
    assert!(x[1].abs() < 1e-2, "still moving at {}", x[1]);
}

#[test]
fn prismatic_force_and_its_reaction() {
    // An arm turning about z carries a slider along its x axis (through the shoulder axis).
    // Pushing the tip out must not turn the shoulder: the reaction on the arm acts along the
    // same line, so the angular momentum about z stays zero.
    let urdf = INERTIA_URDF.replace(r#" rpy="0 1.5707963 0""#, "");
    let sim = RapierSimulator::from_urdf(
        "t",
        "tensor.urdf",
        &parse(&urdf),
        RapierOptions {
            controls: vec!["slide".into()],
            gravity: [0.0; 3],
            ..options(0.01, 10)
        },
    )
    .unwrap();
    assert_eq!(sim.state_joint_names(), ["slide", "shoulder"]);
    assert_eq!(
        sim.system().state_names,
        ["q.slide", "q.shoulder", "qd.slide", "qd.shoulder"]
    );
    assert_eq!(sim.system().control_names, ["slide"]);
    assert_eq!(sim.control_bounds(), [(-20.0, 20.0)]);
    let mut session = sim.session().unwrap();
    let x = run(&mut *session, &[0.0; 4], &[2.0], 10);
    // The slide's URDF damping (0.7 N·s/m) slows the 0.4 kg tip: m ẍ = F − c ẋ.
    let (m, c, f, t): (f64, f64, f64, f64) = (0.4, 0.7, 2.0, 0.1);
    let v = f / c * (1.0 - (-c * t / m).exp());
    println!(
        "slide pushed for 0.1 s: qd {:.5} m/s vs analytic {v:.5}; shoulder qd {:.1e} rad/s",
        x[2], x[3]
    );
    assert!((x[2] - v).abs() < 0.01 * v, "{} vs {v}", x[2]);
    assert!(
        x[3].abs() < 1e-5,
        "the reaction turned the shoulder: {}",
        x[3]
    );
}

#[test]
fn joint_springs_and_damping() {
    // One rod, no gravity, a spring and damper on j1: J θ̈ = −k θ − c θ̇.
    let rod = Rod::uniform(1.0, 1.0);
    let (k, c) = (4.0, 0.3);
    let sim = chain(
        &[rod],
        RapierOptions {
            gravity: [0.0; 3],
            joint_springs: vec![JointSpring {
                joint: "j1".into(),
                stiffness: k,
                damping: c,
            }],
            ..options(0.01, 20)
        },
    );
    let inertia = rod.inertia + rod.mass * rod.com * rod.com;
    let (zeta, w0) = (c / (2.0 * (k * inertia).sqrt()), (k / inertia).sqrt());
    let wd = w0 * (1.0 - zeta * zeta).sqrt();
    let mut session = sim.session().unwrap();
    let mut x = vec![0.4, 0.0];
    let mut next = vec![0.0; 2];
    let mut worst: f64 = 0.0;
    for i in 1..=200 {
        session.step(&x, &[], &mut next);
        x.copy_from_slice(&next);
        let t = i as f64 * 0.01;
        let want =
            0.4 * (-zeta * w0 * t).exp() * ((wd * t).cos() + zeta * w0 / wd * (wd * t).sin());
        worst = worst.max((x[0] - want).abs());
    }
    println!("spring-damper joint vs analytic over 2 s: max error {worst:.2e} rad");
    assert!(worst < 4e-3, "{worst}");
}

struct Buoyancy {
    /// Upward force per link equal to its weight, plus linear drag.
    weight: f64,
    drag: f64,
}

impl LinkForces for Buoyancy {
    fn forces(&self, _link: &str, _position: [f64; 3], velocity: [f64; 3]) -> [f64; 3] {
        [
            -self.drag * velocity[0],
            -self.drag * velocity[1],
            self.weight - self.drag * velocity[2],
        ]
    }
}

#[test]
fn link_forces_act_at_the_centres_of_mass() {
    let rods = [Rod::uniform(1.0, 0.5); 3];
    // Buoyancy equal to the weight: the chain floats where it is.
    let sim = chain(
        &rods,
        RapierOptions {
            link_forces: Some(Arc::new(Buoyancy {
                weight: G,
                drag: 0.0,
            })),
            ..options(0.01, 10)
        },
    );
    let mut session = sim.session().unwrap();
    let x0 = [0.8, -0.5, 0.3, 0.0, 0.0, 0.0];
    let x = run(&mut *session, &x0, &[], 100);
    let moved = x
        .iter()
        .zip(&x0)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    println!("weightless chain (buoyancy = weight) after 1 s: moved {moved:.2e}");
    assert!(moved < 1e-4, "{x:?}");
    // Drag takes the energy out of a swing.
    let sim = chain(
        &rods,
        RapierOptions {
            link_forces: Some(Arc::new(Buoyancy {
                weight: 0.0,
                drag: 2.0,
            })),
            ..options(0.01, 10)
        },
    );
    let mut session = sim.rapier_session();
    let e0 = session.total_energy(&x0);
    let x = run(&mut session, &x0, &[], 300);
    let e_rest = session.total_energy(&[0.0; 6]);
    let e = session.total_energy(&x);
    println!(
        "drag: swing energy {:.3} J → {:.3} J after 3 s",
        e0 - e_rest,
        e - e_rest
    );
    assert!(e - e_rest < 0.2 * (e0 - e_rest));
}

#[test]
fn throughput() {
    for links in [3, 10] {
        let rods = vec![Rod::uniform(1.0, 0.3); links];
        let sim = chain(
            &rods,
            RapierOptions {
                controls: vec!["j1".into()],
                ..options(0.001, 1)
            },
        );
        for u in [0.1, 0.0] {
            let mut session = sim.session().unwrap();
            let mut x = vec![0.0; 2 * links];
            x[0] = 0.5;
            let mut next = x.clone();
            let steps = 20_000;
            let start = std::time::Instant::now();
            for _ in 0..steps {
                session.step(&x, &[u], &mut next);
                std::mem::swap(&mut x, &mut next);
            }
            let rate = steps as f64 / start.elapsed().as_secs_f64();
            println!(
                "throughput: {links}-link chain, 1 Rapier step per step, torque {u}: \
                 {rate:.0} steps/s"
            );
        }
    }
}
