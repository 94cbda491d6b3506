//! End-to-end: URDF robots from the command line — ours by name, a user's own file with no
//! code, their variants, and every bad URDF named precisely.

mod common;

use common::{ok, p, user_error};
use std::path::{Path, PathBuf};

fn robots() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("plugins/benchmarks/robots")
}

fn info(file: &Path) -> serde_json::Value {
    serde_json::from_str(&ok(&["data", "info", p(file), "--json"])).unwrap()
}

#[test]
fn our_urdf_robots_generate_data() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a.npz");
    ok(&[
        "data",
        "generate",
        "--benchmark",
        "acrobot-urdf-big-link2",
        "--trajs",
        "3",
        "--steps",
        "20",
        "--seed",
        "4",
        "--jobs",
        "2",
        "-o",
        p(&out),
    ]);
    let i = info(&out);
    assert_eq!(i["system"]["state_names"][0], "q.elbow");
    assert_eq!(i["system"]["dt"], 0.05);
    assert_eq!(i["provenance"]["variant"], "acrobot-urdf/big-link2");
    let listed = ok(&["benchmarks", "list"]);
    for name in [
        "cartpole-urdf",
        "acrobot-urdf",
        "reacher3-urdf",
        "hopper-urdf",
        "soft-arm-urdf",
        "quadruped-urdf",
    ] {
        assert!(listed.lines().any(|l| l == name), "{name}");
    }
    assert!(listed.contains("simulated stand-in"));
    let variants = ok(&["variants", "list"]);
    assert!(variants.contains("hopper-urdf-small-foot"));
    assert!(variants.contains("soft-arm-urdf-gravity-one-and-quarter"));
}

#[test]
fn a_users_urdf_needs_no_code() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("u.npz");
    let urdf = robots().join("cartpole.urdf");
    ok(&[
        "data",
        "generate",
        "--urdf",
        p(&urdf),
        "--controls",
        "slider",
        "--dt",
        "0.02",
        "--substeps",
        "5",
        "--trajs",
        "4",
        "--steps",
        "30",
        "--seed",
        "1",
        "-o",
        p(&out),
    ]);
    let i = info(&out);
    let names: Vec<&str> = i["system"]["state_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(names, ["q.slider", "q.hinge", "qd.slider", "qd.hinge"]);
    assert_eq!(i["system"]["control_names"][0], "slider");
    assert_eq!(i["system"]["dt"], 0.02);
    // The cart's <limit effort="20"> bounds the force unless --control-bounds is given.
    let ranges = &i["control_ranges"]["slider"];
    assert!(ranges[0].as_f64().unwrap() >= -20.0 && ranges[1].as_f64().unwrap() <= 20.0);
    ok(&[
        "data",
        "generate",
        "--urdf",
        p(&urdf),
        "--controls",
        "slider",
        "--control-bounds",
        "-1,1",
        "--trajs",
        "2",
        "--steps",
        "10",
        "-o",
        p(&out),
    ]);
    let r = &info(&out)["control_ranges"]["slider"];
    assert!(r[0].as_f64().unwrap() >= -1.0 && r[1].as_f64().unwrap() <= 1.0);
}

#[test]
fn a_users_urdf_can_have_a_floating_base() {
    // Our quadruped's file as a user's: a free torso starting 0.32 m up, ground at 0.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("q.npz");
    let urdf = robots().join("quadruped.urdf");
    ok(&[
        "data",
        "generate",
        "--urdf",
        p(&urdf),
        "--controls",
        "fl_hip,fr_hip,hl_hip,hr_hip",
        "--floating-base",
        "0.32",
        "--ground",
        "0",
        "--dt",
        "0.02",
        "--trajs",
        "2",
        "--steps",
        "20",
        "-o",
        p(&out),
    ]);
    let i = info(&out);
    let names: Vec<&str> = i["system"]["state_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(names.len(), 7 + 8 + 6 + 8);
    assert_eq!(
        &names[..8],
        [
            "q.torso.x",
            "q.torso.y",
            "q.torso.z",
            "q.torso.qw",
            "q.torso.qx",
            "q.torso.qy",
            "q.torso.qz",
            "q.fl_hip"
        ]
    );
    assert_eq!(names[15], "qd.torso.vx");
    // The controlled hips come first, then the knees in URDF order.
    assert_eq!(
        &names[8..12],
        ["q.fr_hip", "q.hl_hip", "q.hr_hip", "q.fl_knee"]
    );
    let z = &i["state_ranges"]["q.torso.z"];
    assert!(z[1].as_f64().unwrap() <= 0.33, "{z}");
    user_error(
        &[
            "data",
            "generate",
            "--urdf",
            p(&urdf),
            "--controls",
            "fl_hip",
            "--floating-base",
            "nan",
            "-o",
            p(&out),
        ],
        &["--floating-base", "NaN", "quadruped.urdf"],
    );
}

#[test]
fn urdf_variants_are_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("big.urdf");
    ok(&[
        "variants",
        "write",
        "--robot",
        "acrobot-urdf",
        "--part",
        "link2",
        "--scale",
        "1.25",
        "-o",
        p(&out),
    ]);
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains(r#"<mass value="1.953125"/>"#), "{text}");
    assert!(text.contains(r#"length="1.25""#));
    // The written file is a valid robot to simulate.
    let data = dir.path().join("d.npz");
    ok(&[
        "data",
        "generate",
        "--urdf",
        p(&out),
        "--controls",
        "elbow",
        "--trajs",
        "2",
        "--steps",
        "10",
        "-o",
        p(&data),
    ]);
    let own = dir.path().join("own.urdf");
    ok(&[
        "variants",
        "write",
        "--urdf",
        p(&robots().join("reacher3.urdf")),
        "--part",
        "link3",
        "--scale",
        "0.75",
        "-o",
        p(&own),
    ]);
    assert!(std::fs::read_to_string(&own)
        .unwrap()
        .contains(r#"length="0.15"#));
}

const GOOD_LINK: &str = r#"<link name="a"><inertial><origin xyz="0 0 0"/><mass value="1"/>
  <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>"#;

fn robot(body: &str) -> String {
    format!(r#"<robot name="r"><link name="world"/>{body}</robot>"#)
}

fn joint(name: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
  <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#
    )
}

#[test]
fn bad_urdfs_name_the_element() {
    let dir = tempfile::tempdir().unwrap();
    let link_b = GOOD_LINK.replace(r#"name="a""#, r#"name="b""#);
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "missing parent",
            robot(&format!("{GOOD_LINK}{}", joint("j", "ghost", "a"))),
            vec!["joint \"j\"", "ghost"],
        ),
        (
            "cycle",
            robot(&format!(
                "{GOOD_LINK}{link_b}{}{}",
                joint("j1", "a", "b"),
                joint("j2", "b", "a")
            )),
            vec!["cycle"],
        ),
        (
            "zero mass",
            robot(&format!(
                "{}{}",
                GOOD_LINK.replace(r#"<mass value="1"/>"#, r#"<mass value="0"/>"#),
                joint("j", "world", "a")
            )),
            vec!["link \"a\"", "mass"],
        ),
        (
            "not positive definite",
            robot(&format!(
                "{}{}",
                GOOD_LINK.replace(r#"ixy="0""#, r#"ixy="2""#),
                joint("j", "world", "a")
            )),
            vec!["link \"a\"", "inertia"],
        ),
        (
            "mesh",
            robot(&format!(
                r#"<link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  <collision><geometry><mesh filename="meshes/arm.stl"/></geometry></collision></link>{}"#,
                joint("j", "world", "a")
            )),
            vec!["meshes/arm.stl"],
        ),
    ];
    for (what, text, needles) in cases {
        let file = dir.path().join(format!("{}.urdf", what.replace(' ', "-")));
        std::fs::write(&file, text).unwrap();
        let mut all = needles.clone();
        all.push(p(&file));
        user_error(
            &[
                "data",
                "generate",
                "--urdf",
                p(&file),
                "--controls",
                "j",
                "--trajs",
                "1",
                "--steps",
                "5",
                "-o",
                p(&dir.path().join("x.npz")),
            ],
            &all,
        );
    }
    let acrobot = robots().join("acrobot.urdf");
    user_error(
        &[
            "data",
            "generate",
            "--urdf",
            p(&acrobot),
            "--controls",
            "wrist",
            "-o",
            p(&dir.path().join("x.npz")),
        ],
        &["wrist", "shoulder, elbow"],
    );
    user_error(
        &[
            "variants",
            "write",
            "--urdf",
            p(&acrobot),
            "--part",
            "link9",
            "--scale",
            "1.25",
            "-o",
            p(&dir.path().join("x.urdf")),
        ],
        &["link9", "link1"],
    );
    user_error(
        &[
            "variants",
            "write",
            "--robot",
            "acrobot-urdf",
            "--part",
            "link1",
            "--scale",
            "0",
            "-o",
            p(&dir.path().join("x.urdf")),
        ],
        &["--scale"],
    );
    user_error(
        &[
            "variants",
            "write",
            "--robot",
            "acrobot-urdf",
            "--gravity",
            "1.5",
            "-o",
            p(&dir.path().join("x.urdf")),
        ],
        &["simulator option"],
    );
    assert!(!dir.path().join("x.npz").exists() && !dir.path().join("x.urdf").exists());
}
