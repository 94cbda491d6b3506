//! End-to-end tests of the data commands: round trips through our reader and NumPy's, and one
//! clear error line with exit code 2 for each kind of bad input.

use npyz::npz::NpzWriter;
use npyz::zip::write::FileOptions;
use npyz::WriterBuilder;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn mpcfolio(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Asserts exit code 2 and a single error line on stderr mentioning every `needle`.
fn assert_user_error(out: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one error line expected, got: {stderr}");
    for n in needles {
        assert!(lines[0].contains(n), "`{n}` missing from: {}", lines[0]);
    }
}

fn generate(dir: &Path, benchmark: &str, extra: &[&str]) -> PathBuf {
    let out = dir.join(format!("{benchmark}.npz"));
    let mut args = vec![
        "data",
        "generate",
        "--benchmark",
        benchmark,
        "--trajs",
        "7",
        "--steps",
        "30",
        "--seed",
        "5",
        "-o",
        path(&out),
    ];
    args.extend_from_slice(extra);
    let o = mpcfolio(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn numpy_available() -> bool {
    Command::new("python3")
        .args(["-c", "import numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

#[test]
fn generate_and_info_for_every_benchmark_and_input() {
    let dir = tempfile::tempdir().unwrap();
    let list = mpcfolio(&["benchmarks", "list", "--json"]);
    assert!(list.status.success());
    let names: Vec<String> = String::from_utf8(list.stdout)
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["name"]
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    for expected in [
        "cartpole-swingup",
        "cartpole-swingup-v2",
        "pendulum-swingup",
        "double-integrator",
    ] {
        assert!(
            names.iter().any(|n| n == expected),
            "{expected} missing from {names:?}"
        );
    }
    for input in ["uniform", "prbs", "random-walk", "multisine"] {
        let f = generate(dir.path(), "pendulum-swingup", &["--input", input]);
        let info = mpcfolio(&["data", "info", "--json", path(&f)]);
        assert!(info.status.success());
        let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
        assert_eq!(v["trajectories"], 7);
        assert_eq!(v["rows"], 210);
        assert_eq!(v["provenance"]["generator"], input);
        assert_eq!(v["provenance"]["seed"], 5);
        assert_eq!(v["hash"].as_str().unwrap().len(), 64);
        let u = &v["control_ranges"]["u"];
        assert!(u[0].as_f64().unwrap() >= -10.0 && u[1].as_f64().unwrap() <= 10.0);
    }
    let text = mpcfolio(&[
        "data",
        "info",
        path(&generate(dir.path(), "cartpole-swingup", &[])),
    ]);
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(
        text.contains("trajectories: 7") && text.contains("benchmark cartpole-swingup"),
        "{text}"
    );
}

#[test]
fn numpy_reads_our_files() {
    // Fails loudly: a silent skip would hide that the NumPy view went unchecked.
    assert!(
        numpy_available(),
        "numpy is not importable: scripts/setup.sh installs it"
    );
    let dir = tempfile::tempdir().unwrap();
    let f = generate(dir.path(), "cartpole-swingup", &[]);
    let script = r#"
import json, sys, numpy as np
f = np.load(sys.argv[1])
s, u, o = f["states"], f["controls"], f["offsets"]
meta = json.loads(str(f["meta"]))
assert s.shape == (210, 4) and s.dtype == np.float64, s.shape
assert u.shape == (210, 1) and u.dtype == np.float64
assert o.dtype == np.int64 and list(o) == list(range(0, 211, 30)), o
assert meta["state_names"] == ["theta", "omega", "x", "dx"] and meta["dt"] == 0.05
assert meta["provenance"]["benchmark"] == "cartpole-swingup"
# Euler step of the first trajectory by hand: x1 = x0 + dt * f(x0, u0).
th, om, x, dx = s[0]; a = u[0, 0]
om1 = om + 0.05 * (9.8 * np.sin(th) - om + a * np.cos(th))
assert abs(s[1, 1] - om1) < 1e-12 and abs(s[1, 0] - (th + 0.05 * om)) < 1e-12
assert np.all(u[o[1:] - 1] == 0.0)
print("ok")
"#;
    let out = Command::new("python3")
        .args(["-c", script, path(&f)])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // And a file NumPy writes is read by us.
    let theirs = dir.path().join("numpy.npz");
    let script = r#"
import json, sys, numpy as np
meta = json.dumps({"format": "mpcfolio-dataset", "version": 1, "state_names": ["q"], "control_names": ["f"], "dt": 0.1})
np.savez(sys.argv[1], states=np.arange(6.0).reshape(6, 1), controls=np.ones((6, 1)), offsets=np.array([0, 2, 6]), meta=np.array(meta))
"#;
    let out = Command::new("python3")
        .args(["-c", script, path(&theirs)])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let info = mpcfolio(&["data", "info", "--json", path(&theirs)]);
    assert!(
        info.status.success(),
        "{}",
        String::from_utf8_lossy(&info.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(v["trajectories"], 2);
    assert_eq!(v["length"]["max"], 4);
}

#[test]
fn csv_import_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("rec.csv");
    std::fs::write(&csv, "run,time,pos,vel,force\na,0,0,1,0.5\na,0.02,0.02,1,0.5\nb,0,1,0,0\nb,0.02,1,0,0\nb,0.04,1,0,0\n").unwrap();
    let out = dir.path().join("rec.npz");
    let o = mpcfolio(&[
        "data",
        "import-csv",
        path(&csv),
        "--controls",
        "force",
        "--trajectory-column",
        "run",
        "--time-column",
        "time",
        "-o",
        path(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let info = mpcfolio(&["data", "info", "--json", path(&out)]);
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(
        v["system"]["state_names"],
        serde_json::json!(["pos", "vel"])
    );
    assert_eq!(v["system"]["dt"], 0.02);
    assert_eq!(v["trajectories"], 2);

    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "pos,force\n1,0\n2,zero\n").unwrap();
    let o = mpcfolio(&[
        "data",
        "import-csv",
        path(&bad),
        "--controls",
        "force",
        "--dt",
        "0.1",
        "-o",
        path(&out),
    ]);
    assert_user_error(&o, &["bad.csv", "line 3", "`force`", "`zero`"]);
    let o = mpcfolio(&[
        "data",
        "import-csv",
        path(&bad),
        "--controls",
        "torque",
        "--dt",
        "0.1",
        "-o",
        path(&out),
    ]);
    assert_user_error(&o, &["bad.csv", "column `torque`", "missing"]);
}

fn write_raw_npz(
    p: &Path,
    states: &[f64],
    n: u64,
    controls: &[f64],
    m: u64,
    offsets: &[i64],
    meta: &str,
) {
    let rows = states.len() as u64 / n;
    let mut npz = NpzWriter::create(p).unwrap();
    let mut a = npz
        .array::<f64>("states", FileOptions::default())
        .unwrap()
        .default_dtype()
        .shape(&[rows, n])
        .begin_nd()
        .unwrap();
    a.extend(states.iter().copied()).unwrap();
    a.finish().unwrap();
    let crow = (controls.len() as u64).checked_div(m).unwrap_or(0);
    let mut a = npz
        .array::<f64>("controls", FileOptions::default())
        .unwrap()
        .default_dtype()
        .shape(&[crow, m])
        .begin_nd()
        .unwrap();
    a.extend(controls.iter().copied()).unwrap();
    a.finish().unwrap();
    let mut a = npz
        .array::<i64>("offsets", FileOptions::default())
        .unwrap()
        .default_dtype()
        .shape(&[offsets.len() as u64])
        .begin_nd()
        .unwrap();
    a.extend(offsets.iter().copied()).unwrap();
    a.finish().unwrap();
    let ty: npyz::TypeStr = format!("<U{}", meta.chars().count()).parse().unwrap();
    let mut a = npz
        .array::<str>("meta", FileOptions::default())
        .unwrap()
        .dtype(npyz::DType::Plain(ty))
        .shape(&[])
        .begin_nd()
        .unwrap();
    a.push(meta).unwrap();
    a.finish().unwrap();
}

const META: &str = r#"{"format":"mpcfolio-dataset","version":1,"state_names":["a","b"],"control_names":["u"],"dt":0.1}"#;

#[test]
fn bad_dataset_files_are_one_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let info = |p: &Path| mpcfolio(&["data", "info", path(p)]);

    let nan = d.join("nan.npz");
    write_raw_npz(
        &nan,
        &[0.0, 1.0, f64::NAN, 3.0],
        2,
        &[0.0, 0.0],
        1,
        &[0, 2],
        META,
    );
    assert_user_error(
        &info(&nan),
        &["nan.npz", "states[trajectory 0, row 1, `a`]", "NaN"],
    );

    let inf = d.join("inf.npz");
    write_raw_npz(
        &inf,
        &[0.0, 1.0, 2.0, 3.0],
        2,
        &[f64::INFINITY, 0.0],
        1,
        &[0, 2],
        META,
    );
    assert_user_error(
        &info(&inf),
        &["inf.npz", "controls[trajectory 0, row 0, `u`]", "inf"],
    );

    let ragged = d.join("ragged.npz");
    write_raw_npz(&ragged, &[0.0; 6], 2, &[0.0; 3], 1, &[0, 2], META);
    assert_user_error(&info(&ragged), &["ragged.npz", "offsets", "3 rows"]);

    let mismatch = d.join("mismatch.npz");
    write_raw_npz(&mismatch, &[0.0; 6], 2, &[0.0; 2], 1, &[0, 3], META);
    assert_user_error(&info(&mismatch), &["mismatch.npz", "controls", "2 rows"]);

    let names = d.join("names.npz");
    write_raw_npz(&names, &[0.0; 9], 3, &[0.0; 3], 1, &[0, 3], META);
    assert_user_error(&info(&names), &["names.npz", "states", "shape [3, 3]"]);

    let short = d.join("short.npz");
    write_raw_npz(&short, &[0.0; 6], 2, &[0.0; 3], 1, &[0, 1, 3], META);
    assert_user_error(&info(&short), &["short.npz", "trajectory 0", "at least 2"]);

    let good = generate(d, "double-integrator", &[]);
    let bytes = std::fs::read(&good).unwrap();
    let truncated = d.join("truncated.npz");
    std::fs::write(&truncated, &bytes[..bytes.len() - 40]).unwrap();
    assert_user_error(&info(&truncated), &["truncated.npz"]);

    let text = d.join("text.npz");
    std::fs::write(&text, "states,controls\n").unwrap();
    assert_user_error(&info(&text), &["text.npz", "not a readable .npz"]);

    assert_user_error(&info(&d.join("absent.npz")), &["absent.npz"]);
}

#[test]
fn bad_generate_arguments_are_one_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.npz");
    let o = mpcfolio(&[
        "data",
        "generate",
        "--benchmark",
        "cartpole-swingdown",
        "-o",
        path(&out),
    ]);
    assert_user_error(
        &o,
        &[
            "--benchmark",
            "cartpole-swingdown",
            "unknown benchmark",
            "cartpole-swingup",
        ],
    );
    let o = mpcfolio(&[
        "data",
        "generate",
        "--benchmark",
        "cartpole-swingup",
        "--trajs",
        "0",
        "-o",
        path(&out),
    ]);
    assert_user_error(&o, &["--trajs", "got 0"]);
    let o = mpcfolio(&[
        "data",
        "generate",
        "--benchmark",
        "cartpole-swingup",
        "--steps",
        "0",
        "-o",
        path(&out),
    ]);
    assert_user_error(&o, &["--steps", "got 0"]);
    let o = mpcfolio(&[
        "data",
        "generate",
        "--benchmark",
        "cartpole-swingup",
        "--trajs",
        "-3",
        "-o",
        path(&out),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("-3"));
    let o = mpcfolio(&[
        "data",
        "generate",
        "--benchmark",
        "cartpole-swingup",
        "--input",
        "chirp",
        "-o",
        path(&out),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("chirp"));
    assert!(!out.exists(), "nothing is written on error");
    // Output into a missing directory fails without leaving anything behind.
    let o = mpcfolio(&[
        "data",
        "generate",
        "--benchmark",
        "cartpole-swingup",
        "-o",
        path(&dir.path().join("no/such/x.npz")),
    ]);
    assert_user_error(&o, &["no/such"]);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// NumPy refuses a damaged archive (Bad CRC-32); so must we, for `savez` and
/// `savez_compressed` files alike, naming the file and the array.
#[test]
fn damaged_archives_are_refused_as_numpy_refuses_them() {
    assert!(
        numpy_available(),
        "numpy is needed for this check (scripts/setup.sh installs it)"
    );
    let dir = tempfile::tempdir().unwrap();
    let ours = generate(dir.path(), "cartpole-swingup", &[]);
    for (name, save) in [("plain", "savez"), ("compressed", "savez_compressed")] {
        let f = dir.path().join(format!("{name}.npz"));
        let damage = format!(
            r#"
import numpy as np, zipfile, sys
src = np.load({ours:?})
np.{save}({f:?}, **{{k: src[k] for k in src.files}})
z = zipfile.ZipFile({f:?})
info = z.getinfo("states.npy")
data = bytearray(open({f:?}, "rb").read())
start = info.header_offset + 30 + len(info.filename) + len(info.extra)
at = start + info.compress_size // 2
data[at] ^= 0x10
data[at + 1] ^= 0x01
open({f:?}, "wb").write(data)
try:
    np.load({f:?})["states"]
    sys.exit("numpy read the damaged file")
except Exception as e:
    print(type(e).__name__, e)
"#,
            ours = path(&ours),
            f = path(&f)
        );
        let out = Command::new("python3")
            .args(["-c", &damage])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_user_error(
            &mpcfolio(&["data", "info", path(&f)]),
            &[&format!("{name}.npz"), "states"],
        );
    }
}
