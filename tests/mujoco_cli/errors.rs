use super::*;

#[test]
fn bad_names_and_numbers_are_one_clear_error() {
    gym_assets();
    let sb = Sandbox::new();
    let cases: &[(&[&str], &[&str])] = &[
        (
            &[
                "data",
                "generate",
                "--benchmark",
                "HopperHugeThigh",
                "-o",
                "x.npz",
            ],
            &[
                "--benchmark",
                "HopperHugeThigh",
                "unknown benchmark",
                "HopperBigThigh",
            ],
        ),
        (
            &[
                "variants",
                "write",
                "--robot",
                "robotx",
                "--gravity",
                "1",
                "-o",
                "x.xml",
            ],
            &["--robot", "robotx", "unknown robot", "Hopper"],
        ),
        (
            &[
                "variants", "write", "--robot", "hopper", "--part", "tail", "--scale", "1.25",
                "-o", "x.xml",
            ],
            &["--part", "tail", "Hopper", "Thigh"],
        ),
        (
            &[
                "variants", "write", "--robot", "ant", "--part", "thigh", "--scale", "1.25", "-o",
                "x.xml",
            ],
            &["--part", "Ant has no morphology variants"],
        ),
        (
            &[
                "variants", "write", "--robot", "hopper", "--part", "thigh", "--scale", "0", "-o",
                "x.xml",
            ],
            &["--scale", "got 0"],
        ),
        (
            &[
                "variants",
                "write",
                "--robot",
                "hopper",
                "--part",
                "thigh",
                "--scale=-1",
                "-o",
                "x.xml",
            ],
            &["--scale", "got -1"],
        ),
        (
            &[
                "variants", "write", "--robot", "hopper", "--part", "thigh", "--scale", "inf",
                "-o", "x.xml",
            ],
            &["--scale", "got inf"],
        ),
        (
            &[
                "variants",
                "write",
                "--robot",
                "hopper",
                "--gravity",
                "nan",
                "-o",
                "x.xml",
            ],
            &["--gravity", "finite", "NaN"],
        ),
        (
            &[
                "variants",
                "write",
                "--robot",
                "hopper",
                "--gravity",
                "inf",
                "-o",
                "x.xml",
            ],
            &["--gravity", "finite", "inf"],
        ),
        (
            &[
                "variants",
                "write",
                "--robot",
                "hopper",
                "--gravity=-inf",
                "-o",
                "x.xml",
            ],
            &["--gravity", "finite", "-inf"],
        ),
        (
            &["variants", "write", "--robot", "hopper", "-o", "x.xml"],
            &["--gravity", "--part"],
        ),
        (
            &[
                "data",
                "generate",
                "--benchmark",
                "Hopper",
                "--substeps",
                "0",
                "-o",
                "x.npz",
            ],
            &["Hopper", "--substeps", "got 0"],
        ),
        (
            &[
                "data",
                "generate",
                "--benchmark",
                "HopperBigThigh",
                "--jobs",
                "0",
                "-o",
                "x.npz",
            ],
            &["--jobs", "at least 1"],
        ),
    ];
    for (args, needles) in cases {
        let o = sb.run(args);
        assert_user_error(args, &o, needles);
    }
    let args = [
        "data",
        "generate",
        "--benchmark",
        "Hopper",
        "--on-unstable",
        "bogus",
        "-o",
        "x.npz",
    ];
    let o = sb.run(&args);
    assert_usage_error(
        &args,
        &o,
        &["--on-unstable", "bogus", "fail", "drop", "truncate"],
    );
    let args = [
        "variants", "write", "--robot", "hopper", "--scale", "2", "-o", "x.xml",
    ];
    let o = sb.run(&args);
    assert_usage_error(&args, &o, &["--part"]);
    let left: Vec<_> = std::fs::read_dir(sb.path()).unwrap().collect();
    assert!(left.is_empty(), "nothing is written on error: {left:?}");
}

#[test]
fn missing_assets_point_to_the_fetch_script() {
    let sb = Sandbox::new();
    let missing = sb.path().join("no-such-dir");
    let env = [("MPCFOLIO_GYM_ASSETS", missing.as_path())];
    let cases: [&[&str]; 3] = [
        &[
            "data",
            "generate",
            "--benchmark",
            "HopperBigThigh",
            "--trajs",
            "2",
            "--steps",
            "5",
            "-o",
            "x.npz",
        ],
        &[
            "variants",
            "write",
            "--robot",
            "hopper",
            "--gravity",
            "1.5",
            "-o",
            "x.xml",
        ],
        &[
            "data",
            "generate",
            "--benchmark",
            "Pusher",
            "--substeps",
            "2",
            "-o",
            "x.npz",
        ],
    ];
    for args in cases {
        let o = sb.run_env(&env, args);
        assert_user_error(
            args,
            &o,
            &["no-such-dir", "fetch-gym-assets", "MPCFOLIO_GYM_ASSETS"],
        );
    }
    assert!(!sb.path().join("x.npz").exists() && !sb.path().join("x.xml").exists());

    // Listing still works and says why a robot is unavailable; the analytic benchmarks run.
    let o = sb.run_env(&env, &["benchmarks", "list", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lines: Vec<Value> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let hopper = lines.iter().find(|v| v["name"] == "Hopper").unwrap();
    assert!(
        hopper["unavailable"]
            .as_str()
            .unwrap()
            .contains("fetch-gym-assets"),
        "{hopper}"
    );
    let cartpole = lines
        .iter()
        .find(|v| v["name"] == "cartpole-swingup")
        .unwrap();
    assert!(cartpole.get("unavailable").is_none(), "{cartpole}");
    let o = sb.run_env(&env, &["variants", "list"]);
    assert!(o.status.success());
    let listed = String::from_utf8(o.stdout).unwrap();
    assert_eq!(listed.lines().filter(|l| !l.contains("-urdf")).count(), 57);
    let o = sb.run_env(
        &env,
        &[
            "data",
            "generate",
            "--benchmark",
            "cartpole-swingup",
            "--trajs",
            "2",
            "--steps",
            "5",
            "-o",
            "c.npz",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_modified_asset_is_rejected_by_its_hash() {
    let assets = gym_assets();
    let sb = Sandbox::new();
    let copy = sb.path().join("assets");
    std::fs::create_dir(&copy).unwrap();
    for entry in std::fs::read_dir(&assets).unwrap() {
        let entry = entry.unwrap();
        if entry.file_type().unwrap().is_file() {
            std::fs::copy(entry.path(), copy.join(entry.file_name())).unwrap();
        }
    }
    let env = [("MPCFOLIO_GYM_ASSETS", copy.as_path())];
    // The untouched copy works.
    let args = [
        "data",
        "generate",
        "--benchmark",
        "HopperBigThigh",
        "--trajs",
        "2",
        "--steps",
        "5",
        "-o",
        "x.npz",
    ];
    let o = sb.run_env(&env, &args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_file(sb.path().join("x.npz")).unwrap();

    let hopper = copy.join("hopper.xml");
    let mut text = std::fs::read(&hopper).unwrap();
    text.push(b' ');
    std::fs::write(&hopper, text).unwrap();
    let o = sb.run_env(&env, &args);
    assert_user_error(&args, &o, &["hopper.xml", "SHA-256", "fetch-gym-assets"]);
    assert!(!sb.path().join("x.npz").exists());
    let args = [
        "variants",
        "write",
        "--robot",
        "hopper",
        "--gravity",
        "1.5",
        "-o",
        "x.xml",
    ];
    let o = sb.run_env(&env, &args);
    assert_user_error(&args, &o, &["hopper.xml", "SHA-256"]);
    assert!(!sb.path().join("x.xml").exists());
    // Other robots are not affected.
    let o = sb.run_env(
        &env,
        &[
            "data",
            "generate",
            "--benchmark",
            "Walker2d",
            "--trajs",
            "2",
            "--steps",
            "5",
            "-o",
            "w.npz",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn pusher_moving_goal_draws_the_goal_and_takes_absolute_paths() {
    gym_assets();
    let sb = Sandbox::new();
    let goals = |benchmark: &str| {
        let out = sb.path().join(format!("{benchmark}.npz"));
        sb.generate(benchmark, p(&out), &[]);
        let v = sb.info(p(&out));
        assert_eq!(v["provenance"]["benchmark"], benchmark);
        let names: Vec<&str> = v["system"]["state_names"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap())
            .collect();
        let at = |name: &str| names.iter().position(|n| *n == name).unwrap();
        let (gy, gx) = (at("qpos.goal_slidey"), at("qpos.goal_slidex"));
        let (s, _, o) = read_npz(&out);
        initial_states_of(&s, &o, names.len())
            .into_iter()
            .map(|x0| (x0[gy], x0[gx]))
            .collect::<Vec<_>>()
    };
    let stock = goals("Pusher");
    assert!(stock.iter().all(|&g| g == (0.0, 0.0)), "{stock:?}");
    let moving = goals("PusherMovingGoal");
    assert!(moving.iter().all(|&g| g != (0.0, 0.0)), "{moving:?}");
    assert!(moving.windows(2).all(|w| w[0] != w[1]), "{moving:?}");
}
