//! Co-design of the URDF robots: designs applied to the URDF, validated, checked for
//! overlapping parts, and simulated under the robot's own task.

use mpcfolio_benchmarks::design::designers;
use mpcfolio_core::codesign::{DesignParam, Designer, ParamKind, ParamScale};

fn param(name: &str, kind: ParamKind, targets: &[&str]) -> DesignParam {
    DesignParam {
        name: name.into(),
        kind,
        targets: targets.iter().map(|t| t.to_string()).collect(),
        lower: 0.1,
        upper: 10.0,
        scale: ParamScale::Log,
        default: None,
    }
}

fn designer(robot: &str) -> impl Designer {
    designers()
        .into_iter()
        .find(|d| d.robot() == robot)
        .unwrap()
}

#[test]
fn every_stock_robot_is_a_feasible_default_design() {
    let mut registry = mpcfolio_core::plugin::Registry::new();
    mpcfolio_benchmarks::register(&mut registry).unwrap();
    for d in designers() {
        let tmp = tempfile::tempdir().unwrap();
        let r = d.realise(&[], &[], tmp.path()).unwrap();
        assert!(r.total_mass > 0.0, "{}", d.robot());
        let design = d.benchmark("design:test", &r.file).unwrap();
        let stock = registry.benchmark(d.robot()).unwrap();
        assert_eq!(
            format!("{:?}", design.task()),
            format!("{:?}", stock.task()),
            "{}",
            d.robot()
        );
        assert_eq!(
            design.simulator().unwrap().system(),
            stock.simulator().unwrap().system()
        );
    }
}

#[test]
fn a_longer_pole_changes_the_simulated_dynamics_and_keeps_the_task() {
    let d = designer("cartpole-urdf");
    let tmp = tempfile::tempdir().unwrap();
    let params = [
        param("pole_length", ParamKind::Length, &["pole"]),
        param("effort", ParamKind::Effort, &["slider"]),
    ];
    let stock = d
        .realise(&params, &[1.0, 1.0], &tmp.path().join("a"))
        .unwrap();
    let long = d
        .realise(&params, &[2.0, 0.5], &tmp.path().join("b"))
        .unwrap();
    // The stretched pole is twice as heavy; the slider's effort limit halves.
    assert!((long.total_mass - (stock.total_mass + 0.1)).abs() < 1e-12);
    assert_eq!(stock.total_effort, 20.0);
    assert_eq!(long.total_effort, 10.0);
    assert_eq!(long.link_lengths, vec![("pole".to_string(), 2.0)]);
    let (a, b) = (
        d.benchmark("a", &stock.file).unwrap(),
        d.benchmark("b", &long.file).unwrap(),
    );
    let (sa, sb) = (a.simulator().unwrap(), b.simulator().unwrap());
    assert_eq!(sb.control_bounds(), &[(-10.0, 10.0)]);
    // From the same state, a longer pole falls more slowly.
    let x = [0.0, 0.3, 0.0, 0.0];
    let step = |s: &dyn mpcfolio_core::plugin::Simulator| {
        let mut session = s.session().unwrap();
        let mut y = [0.0; 4];
        session.step(&x, &[0.0], &mut y);
        y[3]
    };
    let (fast, slow) = (step(sa), step(sb));
    assert!(fast > slow && slow > 0.0, "{fast} vs {slow}");
}

#[test]
fn overlapping_parts_and_bad_targets_are_errors() {
    let d = designer("acrobot-urdf");
    let tmp = tempfile::tempdir().unwrap();
    // Halving link1 pulls link2 (hanging from link1's end) up towards the shoulder; it still
    // does not reach the base, so nothing overlaps...
    let params = [param("l1", ParamKind::Length, &["link1"])];
    d.realise(&params, &[0.5], tmp.path()).unwrap();
    // ...and an unknown part or joint names the parameter and the target.
    let e = d
        .check("design.toml", &[param("x", ParamKind::Scale, &["wing"])])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("design.toml") && e.contains("param (x).targets \"wing\""),
        "{e}"
    );
    let e = d
        .check(
            "design.toml",
            &[param("x", ParamKind::Effort, &["shoulder"])],
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("not actuated"), "{e}");
    // Two non-adjacent links at the same place overlap.
    let urdf = mpcfolio_urdf::parse_urdf(
        "three.urdf",
        r#"<robot name="three">
          <link name="a"><visual><geometry><box size="0.2 0.2 0.2"/></geometry></visual></link>
          <link name="b"><visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual></link>
          <link name="c"><visual><geometry><box size="0.2 0.2 0.2"/></geometry></visual></link>
          <joint name="ab" type="fixed"><parent link="a"/><child link="b"/>
            <origin xyz="0 0 1"/></joint>
          <joint name="bc" type="fixed"><parent link="b"/><child link="c"/>
            <origin xyz="0 0 -1"/></joint>
        </robot>"#,
    )
    .unwrap();
    assert_eq!(
        mpcfolio_sim_rapier::overlapping_links("three.urdf", &urdf).unwrap(),
        vec![("a".to_string(), "c".to_string())]
    );
}
