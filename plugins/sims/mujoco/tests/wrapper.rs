//! The safe wrapper on small inline models: loading and its errors, state round trips,
//! determinism, and instability reported as data instead of a process exit.

use mpcfolio_core::plugin::{Simulator, StepStatus};
use mpcfolio_sim_mujoco::{Data, Instability, MjModel, MujocoSimulator, ObjectKind};

const PENDULUM: &str = r#"<mujoco model="pendulum">
  <option timestep="0.01" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="pole" pos="0 0 1">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0.05"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.05" density="1000"/>
    </body>
  </worldbody>
  <actuator><motor name="torque" joint="hinge" ctrlrange="-2 2" ctrllimited="true"/></actuator>
</mujoco>"#;

/// A slider whose motor has an absurd gear: any control blows the acceleration up.
const UNSTABLE: &str = r#"<mujoco model="unstable">
  <option timestep="0.01" gravity="0 0 0"/>
  <worldbody>
    <body name="block">
      <joint name="slide" type="slide" axis="1 0 0"/>
      <geom type="box" size="0.1 0.1 0.1" mass="1e-9"/>
    </body>
  </worldbody>
  <actuator><motor joint="slide" gear="1e300" ctrlrange="-1 1" ctrllimited="true"/></actuator>
</mujoco>"#;

#[test]
fn version_and_dimensions() {
    mpcfolio_sim_mujoco::init().unwrap();
    assert_eq!(mpcfolio_sim_mujoco::library_version(), 222);
    let m = MjModel::from_xml("pendulum.xml", PENDULUM).unwrap();
    assert_eq!((m.nq(), m.nv(), m.nu(), m.na()), (1, 1, 1, 0));
    assert_eq!(m.state_names(), ["qpos.hinge", "qvel.hinge"]);
    assert_eq!(m.control_names(), ["torque"]);
    assert_eq!(m.control_ranges(), [Some((-2.0, 2.0))]);
    assert_eq!(m.timestep(), 0.01);
    assert!(m.id(ObjectKind::Geom, "rod").is_some());
    assert!(m
        .require(ObjectKind::Body, "nope")
        .unwrap_err()
        .to_string()
        .contains("nope"));
    // Capsule of radius 0.05 and length 0.5 at density 1000.
    let r: f64 = 0.05;
    let mass = 1000.0 * std::f64::consts::PI * r * r * (0.5 + 4.0 / 3.0 * r);
    assert!((m.body_masses()[1] - mass).abs() < 1e-9);
}

#[test]
fn load_errors_carry_mujoco_text() {
    let e = MjModel::from_xml("broken.xml", "<mujoco><worldbody><body></mujoco>").unwrap_err();
    let text = e.to_string();
    assert!(text.starts_with("broken.xml: MJCF:"), "{text}");
    let e = MjModel::from_xml(
        "bad.xml",
        "<mujoco><worldbody><geom type=\"sphere\" size=\"-1\"/></worldbody></mujoco>",
    );
    assert!(e.is_err());
    let e = MjModel::from_file(std::path::Path::new("/nonexistent/robot.xml")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/robot.xml"), "{e}");
}

#[test]
fn options_must_be_valid() {
    let mut m = MjModel::from_xml("pendulum.xml", PENDULUM).unwrap();
    m.set_gravity([0.0, 0.0, -4.905]).unwrap();
    assert_eq!(m.gravity(), [0.0, 0.0, -4.905]);
    let e = m.set_gravity([0.0, 0.0, f64::NAN]).unwrap_err();
    assert!(e.to_string().contains("gravity"), "{e}");
    m.set_timestep(0.005).unwrap();
    assert_eq!(m.timestep(), 0.005);
    assert!(m.set_timestep(0.0).is_err() && m.set_timestep(f64::INFINITY).is_err());
}

#[test]
fn a_step_depends_on_state_and_control_only() {
    let sim = MujocoSimulator::new(
        "pendulum",
        MjModel::from_xml("p.xml", PENDULUM).unwrap(),
        5,
        None,
    )
    .unwrap();
    assert!((sim.system().dt - 0.05).abs() < 1e-15);
    let mut a = sim.session().unwrap();
    let mut b = sim.session().unwrap();
    let mut x = vec![0.3, 0.0];
    let mut next = vec![0.0; 2];
    // Session a runs a trajectory first; b starts cold. Both then step from the same (x, u).
    for t in 0..30 {
        a.step(&x.clone(), &[(t as f64 * 0.3).sin()], &mut next);
        x.copy_from_slice(&next);
    }
    let (x0, u0) = ([1.0, -0.5], [0.7]);
    let (mut ya, mut yb) = (vec![0.0; 2], vec![0.0; 2]);
    assert_eq!(a.step(&x0, &u0, &mut ya), StepStatus::Ok);
    assert_eq!(b.step(&x0, &u0, &mut yb), StepStatus::Ok);
    assert_eq!(ya, yb);
    assert_ne!(ya, x0.to_vec());
    // Gravity pulls the hanging-down-offset pendulum back (θ = 1 rad, no torque bias).
    let mut free = vec![0.0; 2];
    b.step(&[1.0, 0.0], &[0.0], &mut free);
    assert!(free[1] < 0.0, "{free:?}");
}

#[test]
fn state_round_trips_through_data() {
    let m = MjModel::from_xml("p.xml", PENDULUM).unwrap();
    let mut d = Data::new(&m).unwrap();
    d.set_state(&[0.25, -1.5]);
    let mut x = [0.0; 2];
    d.state(&mut x);
    assert_eq!(x, [0.25, -1.5]);
    d.reset();
    d.state(&mut x);
    assert_eq!(x, [0.0, 0.0]);
}

#[test]
fn instability_is_a_status_not_an_exit() {
    let sim = MujocoSimulator::new(
        "unstable",
        MjModel::from_xml("u.xml", UNSTABLE).unwrap(),
        1,
        None,
    )
    .unwrap();
    let mut s = sim.session().unwrap();
    let mut next = vec![0.0; 2];
    match s.step(&[0.0, 0.0], &[1.0], &mut next) {
        StepStatus::Unstable(why) => assert!(
            why.contains("warning") || why.contains("non-finite"),
            "{why}"
        ),
        StepStatus::Ok => panic!("a 1e300 gear must be unstable, got {next:?}"),
    }
    // The session is still usable afterwards.
    assert_eq!(s.step(&[0.0, 0.0], &[0.0], &mut next), StepStatus::Ok);
    let m = MjModel::from_xml("u.xml", UNSTABLE).unwrap();
    let mut d = Data::new(&m).unwrap();
    d.ctrl()[0] = 1.0;
    let e = d.step(1).unwrap_err();
    assert!(
        matches!(e, Instability::Warning(_) | Instability::NonFinite),
        "{e:?}"
    );
    assert!(!std::path::Path::new("MUJOCO_LOG.TXT").exists());
}

#[test]
fn many_models_and_data_load_and_drop() {
    for _ in 0..200 {
        let m = MjModel::from_xml("p.xml", PENDULUM).unwrap();
        let _d1 = Data::new(&m).unwrap();
        let _d2 = Data::new(&m).unwrap();
    }
}

#[test]
fn unlimited_controls_need_bounds() {
    let xml = PENDULUM.replace(" ctrlrange=\"-2 2\" ctrllimited=\"true\"", "");
    let e = MujocoSimulator::new("p", MjModel::from_xml("p.xml", &xml).unwrap(), 1, None)
        .err()
        .unwrap();
    assert!(e.to_string().contains("ctrlrange"), "{e}");
    let s = MujocoSimulator::new(
        "p",
        MjModel::from_xml("p.xml", &xml).unwrap(),
        1,
        Some((-1.0, 1.0)),
    )
    .unwrap();
    assert_eq!(s.control_bounds(), [(-1.0, 1.0)]);
}

/// Ten free boxes, apart at load time; the stack is sized so that MuJoCo compiles the model
/// but overflows once every box overlaps every other.
fn crowded(nstack: usize) -> String {
    let boxes: String = (0..10)
        .map(|i| {
            format!(
                r#"<body pos="{} 0 1"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>"#,
                i
            )
        })
        .collect();
    format!(
        r#"<mujoco model="crowded"><size nstack="{nstack}"/><worldbody>{boxes}</worldbody></mujoco>"#
    )
}

#[test]
fn a_mujoco_error_mid_step_returns_instead_of_exiting() {
    // The smallest stack that compiles (MuJoCo's compiler reports its own overflow as a load
    // error, which is tested here too).
    let (model, nstack) = (100..20_000)
        .step_by(100)
        .find_map(|n| {
            MjModel::from_xml("crowded.xml", &crowded(n))
                .ok()
                .map(|m| (m, n))
        })
        .expect("some stack size compiles");
    let e = MjModel::from_xml("crowded.xml", &crowded(nstack - 100)).unwrap_err();
    assert!(e.to_string().contains("Stack overflow"), "{e}");
    let mut d = Data::new(&model).unwrap();
    d.step(1).expect("apart, the boxes fit the stack");
    // Stack all boxes in one place: 45 box pairs collide.
    let nq = model.nq();
    let mut x = vec![0.0; model.state_len()];
    for b in 0..10 {
        x[7 * b + 2] = 1.0;
        x[7 * b + 3] = 1.0;
    }
    assert_eq!(nq, 70);
    d.set_state(&x);
    match d.step(1) {
        Err(Instability::Error(message)) => {
            assert!(message.to_lowercase().contains("stack"), "{message}")
        }
        other => panic!("expected a MuJoCo error, got {other:?}"),
    }
    // The data was reset and stays usable.
    d.step(1)
        .expect("after the reset the boxes are apart again");
    assert!(!std::path::Path::new("MUJOCO_LOG.TXT").exists());
}

/// A panic's message, for asserting what an out-of-range id reports.
fn panic_message(f: impl FnOnce() + std::panic::UnwindSafe) -> String {
    let err = std::panic::catch_unwind(f).expect_err("an out-of-range id must be caught");
    err.downcast_ref::<String>()
        .cloned()
        .or_else(|| err.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_default()
}

#[test]
fn out_of_range_ids_are_caught_with_the_id_and_the_count() {
    let with_site = PENDULUM.replace(
        r#"<geom name="rod""#,
        r#"<site name="tip" pos="0 0 -0.5"/><geom name="rod""#,
    );
    let m = MjModel::from_xml("pendulum.xml", &with_site).unwrap();
    assert_eq!((m.nbody(), m.nsite(), m.njnt()), (2, 1, 1));
    let mut d = Data::new(&m).unwrap();
    d.kinematics().unwrap();
    // In range: the world body, the pole and its tip.
    assert_eq!(d.body_position(0), [0.0, 0.0, 0.0]);
    assert_eq!(d.body_position(1), [0.0, 0.0, 1.0]);
    assert!((d.site_position(0)[2] - 0.5).abs() < 1e-12);
    assert!(d.body_com(1)[2] < 1.0);
    let d = &d;
    for (what, message) in [
        (
            "body",
            panic_message(|| {
                let _ = d.body_position(2);
            }),
        ),
        (
            "body",
            panic_message(|| {
                let _ = d.body_com(7);
            }),
        ),
        (
            "site",
            panic_message(|| {
                let _ = d.site_position(1);
            }),
        ),
    ] {
        assert!(
            message.contains(&format!("{what} id")) && message.contains("pendulum.xml has"),
            "{message}"
        );
    }
    assert!(panic_message(|| {
        let _ = d.body_position(usize::MAX);
    })
    .contains("has 2"));
    // Names: an id past the count is None, not a read past the table.
    assert_eq!(m.name(ObjectKind::Body, 1).as_deref(), Some("pole"));
    assert_eq!(m.name(ObjectKind::Body, 2), None);
    assert_eq!(m.name(ObjectKind::Site, 5), None);
    assert_eq!(m.name(ObjectKind::Actuator, usize::MAX), None);
    assert_eq!(m.count(ObjectKind::Geom), 1);
}
