//! `--executor slurm` end to end on a real single-node Slurm (scripts/slurm-local.sh): the same
//! trials and matrix as local, a cancelled task, a killed driver, Slurm's time limit, and the
//! bad inputs of the cluster issue. Each test starts its own cluster, on its own ports, and a
//! guard stops it (by PID) even when the test fails.

mod common;

use common::{generate as data, ok, p, trials};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

struct Cluster {
    dir: PathBuf,
}

impl Cluster {
    /// A cluster whose ports are looked for from `port` up (distinct per test, so tests that
    /// start clusters at the same moment do not race for a port).
    fn start(port: u16) -> Cluster {
        let dir = tempfile::Builder::new()
            .prefix("sl.")
            .tempdir_in("/tmp")
            .unwrap()
            .keep();
        let cluster = Cluster { dir };
        let out = Command::new("bash")
            .arg(script())
            .arg("start")
            .arg(&cluster.dir)
            .env("SLURM_LOCAL_PORT", port.to_string())
            .output()
            .expect("bash runs");
        assert!(
            out.status.success(),
            "the test cluster did not start (scripts/setup.sh installs Slurm): {}",
            String::from_utf8_lossy(&out.stderr)
        );
        cluster
    }

    fn conf(&self) -> PathBuf {
        self.dir.join("slurm.conf")
    }

    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", self.conf());
        c
    }

    fn mpcfolio(&self, args: &[&str], fault: Option<&str>) -> Output {
        let mut c = self.command(env!("CARGO_BIN_EXE_mpcfolio"));
        c.args(args);
        if let Some(f) = fault {
            c.env("MPCFOLIO_TEST_FAULT", f);
        }
        c.output().expect("the binary runs")
    }

    fn ok(&self, args: &[&str]) -> String {
        let o = self.mpcfolio(args, None);
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stderr).into_owned()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(script())
            .arg("stop")
            .arg(&self.dir)
            .output();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/slurm-local.sh")
}

/// The fields of a trial that do not depend on where or when it ran.
fn essence(t: &Value) -> (u64, String, String, String) {
    (
        t["id"].as_u64().unwrap(),
        t["config"].to_string(),
        t["status"].to_string(),
        t["score"].to_string(),
    )
}

fn tune_args<'a>(data: &'a Path, run: &'a Path, iters: &'a str, jobs: &'a str) -> Vec<&'a str> {
    vec![
        "tune",
        "model",
        "--data",
        p(data),
        "--models",
        "arx,sindy,koopman",
        "--iters",
        iters,
        "--jobs",
        jobs,
        "--portfolio",
        "none",
        "--seed",
        "3",
        "--out",
        p(run),
    ]
}

#[test]
fn slurm_tuning_equals_local_trial_for_trial() {
    let cluster = Cluster::start(17100);
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "pendulum-swingup", "8", "1");
    let local = tmp.path().join("local");
    let slurm = tmp.path().join("slurm");
    // One unit at a time: BO's proposals after the initial design depend on the order results
    // come back, which only a single slot fixes.
    ok(&tune_args(&train, &local, "20", "1"));
    let mut args = tune_args(&train, &slurm, "20", "1");
    args.extend(["--executor", "slurm", "--slurm-batch", "1"]);
    cluster.ok(&args);
    let (a, b) = (trials(&local), trials(&slurm));
    assert_eq!(a.len(), 20);
    let a: Vec<_> = a.iter().map(essence).collect();
    let b: Vec<_> = b.iter().map(essence).collect();
    assert_eq!(a, b);
    // Each trial ran in a Slurm task, which wrote its result into the run directory.
    let results = std::fs::read_dir(slurm.join("slurm/jobs"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .ends_with(".result.json")
        })
        .count();
    assert_eq!(results, 21, "20 trials and the incumbent's fit");
    let local_model = std::fs::read_to_string(local.join("model.json")).unwrap();
    let slurm_model = std::fs::read_to_string(slurm.join("model.json")).unwrap();
    assert_eq!(local_model, slurm_model);
}

#[test]
fn batched_tasks_give_each_trial_its_own_score() {
    let cluster = Cluster::start(17120);
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "pendulum-swingup", "8", "1");
    let run = tmp.path().join("run");
    let mut args = tune_args(&train, &run, "24", "2");
    args.extend(["--executor", "slurm", "--slurm-batch", "6"]);
    cluster.ok(&args);
    let records = trials(&run);
    assert_eq!(records.len(), 24);
    // Several units shared a task.
    let lists: Vec<String> = std::fs::read_dir(run.join("slurm"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "list"))
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    assert!(
        lists
            .iter()
            .any(|l| l.lines().any(|t| t.split('\t').count() > 1)),
        "{lists:?}"
    );
    // A batched trial scores what `model score` gives its configuration alone.
    for t in records.iter().filter(|t| t["status"] == "success").take(3) {
        let mut config = t["config"].as_object().unwrap().clone();
        config.insert("model".into(), t["class"].clone());
        let config = Value::Object(config).to_string();
        let out = ok(&[
            "model",
            "score",
            "--data",
            p(&train),
            "--config",
            &config,
            "--seed",
            "3",
            "--json",
        ]);
        let scored: Value = serde_json::from_str(&out).unwrap();
        assert_eq!(scored["score"], t["score"], "{config}");
    }
}

/// The run's `submissions.jsonl`: each `sbatch` and each list sent to a lingering task.
fn submissions(run: &Path) -> Vec<Value> {
    std::fs::read_to_string(run.join("slurm/submissions.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn lingering_tasks_take_new_units_through_their_inbox() {
    let cluster = Cluster::start(17300);
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "pendulum-swingup", "8", "1");
    let run = tmp.path().join("run");
    let mut args = tune_args(&train, &run, "30", "2");
    // A long linger: the tasks must end because the driver closes their inboxes, not by
    // waiting it out.
    args.extend(["--executor", "slurm", "--slurm-linger", "60"]);
    cluster.ok(&args);
    let ended = Instant::now();
    assert_eq!(trials(&run).len(), 30);
    let subs = submissions(&run);
    let sbatches = subs.iter().filter(|s| s["inbox"] == false).count();
    let inbox = subs.iter().filter(|s| s["inbox"] == true).count();
    assert!(inbox >= 1, "no unit went through an inbox: {subs:?}");
    assert!(
        sbatches <= 2,
        "{sbatches} sbatch calls for 31 units: {subs:?}"
    );
    // Every unit was handed out once: 30 trials and the incumbent's fit.
    let mut keys: Vec<String> = subs
        .iter()
        .flat_map(|s| s["tasks"].as_array().unwrap().clone())
        .flat_map(|t| t.as_array().unwrap().clone())
        .map(|k| k.as_str().unwrap().to_string())
        .collect();
    let all = keys.len();
    keys.sort();
    keys.dedup();
    assert_eq!((all, keys.len()), (31, 31));
    // The driver closed every inbox at its end, and the tasks left the queue long before the
    // 60 s linger.
    let inboxes: Vec<String> = std::fs::read_dir(run.join("slurm/inbox"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!inboxes.is_empty());
    assert!(
        inboxes.iter().all(|n| n.ends_with(".closed")),
        "{inboxes:?}"
    );
    loop {
        let out = cluster
            .command("squeue")
            .args(["-h", "-o", "%i"])
            .output()
            .unwrap();
        if String::from_utf8_lossy(&out.stdout).trim().is_empty() {
            break;
        }
        assert!(
            ended.elapsed() < Duration::from_secs(30),
            "tasks still queued after the driver ended: {}",
            String::from_utf8_lossy(&out.stdout)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    // With lingering off, each batch is its own sbatch, and no inbox is made.
    let run0 = tmp.path().join("run0");
    let mut args = tune_args(&train, &run0, "12", "2");
    args.extend(["--executor", "slurm", "--slurm-linger", "0"]);
    cluster.ok(&args);
    let subs = submissions(&run0);
    assert!(subs.iter().all(|s| s["inbox"] == false), "{subs:?}");
    assert!(subs.len() > 1);
    assert!(!run0.join("slurm/inbox").exists());
    assert!(cluster
        .mpcfolio(
            &[
                "tune",
                "model",
                "--data",
                p(&train),
                "--out",
                p(&tmp.path().join("bad")),
                "--executor",
                "slurm",
                "--slurm-linger",
                "-1"
            ],
            None
        )
        .status
        .code()
        .is_some_and(|c| c != 0));
}

/// The Slurm task (`ARRAYJOB_TASK`) that holds the unit of trial `id`, once it runs.
fn task_of_trial(cluster: &Cluster, run: &Path, id: u64) -> String {
    let slurm = run.join("slurm");
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        assert!(Instant::now() < deadline, "trial {id} never ran in a task");
        let key = std::fs::read_dir(slurm.join("jobs"))
            .into_iter()
            .flatten()
            .map(|e| e.unwrap().path())
            .filter(|p| p.to_string_lossy().ends_with(".job.json"))
            .find_map(|p| {
                let job: Value = serde_json::from_str(&std::fs::read_to_string(&p).ok()?).ok()?;
                (job["job"]["id"] == id && job["job"]["job"] == "evaluate")
                    .then(|| job["key"].as_str().unwrap().to_string())
            });
        let submissions =
            std::fs::read_to_string(slurm.join("submissions.jsonl")).unwrap_or_default();
        if let Some(key) = key {
            for line in submissions.lines() {
                let s: Value = serde_json::from_str(line).unwrap();
                for (index, keys) in s["tasks"].as_array().unwrap().iter().enumerate() {
                    if keys.as_array().unwrap().iter().any(|k| k == key.as_str()) {
                        let task = format!("{}_{index}", s["array_job"]);
                        let out = cluster
                            .command("squeue")
                            .args(["-h", "-r", "-j", &task, "-o", "%T"])
                            .output()
                            .unwrap();
                        if String::from_utf8_lossy(&out.stdout).trim() == "RUNNING" {
                            return task;
                        }
                    }
                }
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn a_cancelled_task_is_a_failed_trial_and_the_run_goes_on() {
    let cluster = Cluster::start(17140);
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "pendulum-swingup", "8", "1");
    let run = tmp.path().join("run");
    let mut args = tune_args(&train, &run, "8", "2");
    args.extend(["--executor", "slurm", "--slurm-batch", "1"]);
    let mut c = cluster.command(env!("CARGO_BIN_EXE_mpcfolio"));
    c.args(&args).env("MPCFOLIO_TEST_FAULT", "hang:evaluate:2");
    let driver = c.spawn().unwrap();
    let task = task_of_trial(&cluster, &run, 2);
    let out = cluster.command("scancel").arg(&task).output().unwrap();
    assert!(out.status.success());
    let done = driver.wait_with_output().unwrap();
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let records = trials(&run);
    assert_eq!(records.len(), 8);
    let cancelled = records.iter().find(|t| t["id"] == 2).unwrap();
    assert_eq!(cancelled["status"], "crashed", "{cancelled}");
    let message = cancelled["message"].as_str().unwrap();
    assert!(message.contains("Slurm CANCELLED"), "{message}");
    assert!(message.contains(&task), "{message}");
    assert!(records.iter().filter(|t| t["status"] == "success").count() >= 6);
}

#[test]
fn a_driver_killed_with_sigkill_resumes_with_nothing_lost_or_duplicated() {
    let cluster = Cluster::start(17160);
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "pendulum-swingup", "8", "1");
    let run = tmp.path().join("run");
    let mut args = tune_args(&train, &run, "16", "2");
    args.extend(["--executor", "slurm", "--slurm-batch", "1"]);
    let mut c = cluster.command(env!("CARGO_BIN_EXE_mpcfolio"));
    c.args(&args).stderr(std::process::Stdio::null());
    let mut driver = c.spawn().unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while trials(&run).len() < 5 {
        assert!(Instant::now() < deadline, "no trials were recorded");
        std::thread::sleep(Duration::from_millis(100));
    }
    driver.kill().unwrap();
    driver.wait().unwrap();
    let before = trials(&run).len();
    assert!(before < 16);
    args.push("--resume");
    cluster.ok(&args);
    let records = trials(&run);
    let ids: BTreeMap<u64, usize> = records.iter().fold(BTreeMap::new(), |mut m, t| {
        *m.entry(t["id"].as_u64().unwrap()).or_default() += 1;
        m
    });
    assert_eq!(records.len(), 16, "{ids:?}");
    assert!(ids.values().all(|&n| n == 1), "{ids:?}");
    assert_eq!(
        ids.keys().copied().collect::<Vec<_>>(),
        (0..16).collect::<Vec<_>>()
    );
    // Units went to lingering tasks through their inboxes, so a resumed driver adopts those
    // hand-offs too (recorded in the same ledger).
    assert!(submissions(&run).iter().any(|s| s["inbox"] == true));
    // A unit is run once: every result file was written by one task.
    for record in &records[..before] {
        assert_eq!(record["status"], "success", "{record}");
    }
}

#[test]
fn a_unit_past_slurms_time_limit_is_a_timed_out_trial() {
    let cluster = Cluster::start(17180);
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "pendulum-swingup", "8", "1");
    let run = tmp.path().join("run");
    let mut args = tune_args(&train, &run, "4", "2");
    args.extend([
        "--executor",
        "slurm",
        "--slurm-batch",
        "1",
        "--slurm-args",
        "--time=1",
    ]);
    let out = cluster.mpcfolio(&args, Some("hang:evaluate:1"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let records = trials(&run);
    let late = records.iter().find(|t| t["id"] == 1).unwrap();
    assert_eq!(late["status"], "timeout", "{late}");
    assert!(
        late["message"].as_str().unwrap().contains("Slurm TIMEOUT"),
        "{late}"
    );
}

#[test]
fn meta_matrix_on_slurm_equals_local() {
    let cluster = Cluster::start(17200);
    let tmp = tempfile::tempdir().unwrap();
    let mut sets = Vec::new();
    for (i, bench) in [
        "pendulum-swingup",
        "cartpole-swingup",
        "pendulum-swingup",
        "cartpole-swingup",
    ]
    .iter()
    .enumerate()
    {
        sets.push(data(
            tmp.path(),
            &format!("d{i}.npz"),
            bench,
            "6",
            &(10 + i).to_string(),
        ));
    }
    let local = tmp.path().join("meta-local");
    let mut init = vec!["meta", "init", "--datasets"];
    init.extend(sets.iter().map(|s| p(s)));
    init.extend([
        "--iters",
        "6",
        "--models",
        "arx,sindy,koopman",
        "--seed",
        "1",
        "--out",
        p(&local),
    ]);
    ok(&init);
    ok(&["meta", "run", p(&local), "--jobs", "2"]);
    // The same candidates, scored on Slurm: copy the plan and stage 1, drop the matrix.
    let slurm = tmp.path().join("meta-slurm");
    copy_dir(&local, &slurm);
    for f in ["matrix.jsonl", "matrix.csv"] {
        let _ = std::fs::remove_file(slurm.join(f));
    }
    for e in std::fs::read_dir(&slurm).unwrap() {
        let path = e.unwrap().path();
        if path
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with("portfolio-")
        {
            std::fs::remove_file(path).unwrap();
        }
    }
    cluster.ok(&[
        "meta",
        "run",
        p(&slurm),
        "--jobs",
        "2",
        "--executor",
        "slurm",
    ]);
    let cells = |dir: &Path| -> BTreeMap<(String, String), (String, String)> {
        std::fs::read_to_string(dir.join("matrix.jsonl"))
            .unwrap()
            .lines()
            .map(|l| {
                let c: Value = serde_json::from_str(l).unwrap();
                (
                    (c["dataset"].to_string(), c["candidate"].to_string()),
                    (c["status"].to_string(), c["score"].to_string()),
                )
            })
            .collect()
    };
    let (a, b) = (cells(&local), cells(&slurm));
    assert_eq!(
        a.len(),
        4 * a
            .keys()
            .map(|k| &k.1)
            .collect::<std::collections::BTreeSet<_>>()
            .len()
    );
    assert_eq!(a, b);
    assert_eq!(
        std::fs::read_to_string(local.join("matrix.csv")).unwrap(),
        std::fs::read_to_string(slurm.join("matrix.csv")).unwrap()
    );
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

#[test]
fn slurm_bad_inputs_fail_before_anything_is_submitted() {
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "pendulum-swingup", "4", "1");
    let run = tmp.path().join("run");
    let mut args = tune_args(&train, &run, "4", "1");
    args.extend(["--executor", "slurm"]);
    // No sbatch on PATH.
    let out = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args(&args)
        .env("PATH", tmp.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("sbatch not found on PATH"), "{stderr}");
    assert!(!run.join("trials.jsonl").exists());
    // No controller: a configuration whose controller is not running.
    let cluster = Cluster::start(17220);
    let conf = cluster.conf();
    let stopped = Command::new("bash")
        .arg(script())
        .arg("stop")
        .arg(&cluster.dir)
        .output()
        .unwrap();
    assert!(stopped.status.success());
    let out = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args(&args)
        .env("SLURM_CONF", &conf)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("no Slurm controller is reachable"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
}

#[test]
fn slurm_refusals_and_unshared_directories_are_reported() {
    let cluster = Cluster::start(17240);
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "pendulum-swingup", "4", "1");
    let run = tmp.path().join("run");
    let mut args = tune_args(&train, &run, "4", "1");
    args.extend(["--executor", "slurm", "--slurm-args", "--partition=nowhere"]);
    let out = cluster.mpcfolio(&args, None);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    // sbatch's own words.
    assert!(
        stderr.contains("invalid partition specified: nowhere"),
        "{stderr}"
    );

    // A run directory the tasks cannot see: the driver writes into a private mount (its own
    // tmpfs over the run's parent), which slurmd's tasks do not share.
    let private = tmp.path().join("private");
    std::fs::create_dir_all(&private).unwrap();
    let hidden = private.join("run");
    let mut args = tune_args(&train, &hidden, "4", "1");
    args.extend(["--executor", "slurm"]);
    let script = format!(
        "mount -t tmpfs none {} && exec {} \"$@\"",
        p(&private),
        env!("CARGO_BIN_EXE_mpcfolio")
    );
    let out = cluster
        .command("unshare")
        .args(["-m", "--propagation", "private", "sh", "-c", &script, "sh"])
        .args(&args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("not visible to Slurm tasks"), "{stderr}");
    assert!(stderr.contains(p(&hidden)), "{stderr}");
}

#[test]
fn a_job_file_from_another_release_is_refused_with_its_version() {
    let tmp = tempfile::tempdir().unwrap();
    let jobs = tmp.path().join("jobs");
    std::fs::create_dir_all(&jobs).unwrap();
    let job = jobs.join("00aa.job.json");
    std::fs::write(
        &job,
        r#"{"format":"mpcfolio-job","version":1,"mpcfolio_version":"0.0.1-elsewhere",
            "key":"00aa","timeout_s":60,"written_unix":0,
            "job":{"job":"evaluate","id":7}}"#,
    )
    .unwrap();
    let out = common::mpcfolio(&["worker", "--job", p(&job)]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("0.0.1-elsewhere"), "{stderr}");
    let result: Value =
        serde_json::from_str(&std::fs::read_to_string(jobs.join("00aa.result.json")).unwrap())
            .unwrap();
    assert_eq!(result["result"]["id"], 7);
    assert_eq!(result["result"]["outcome"]["status"], "crashed");
    let message = result["result"]["outcome"]["message"].as_str().unwrap();
    assert!(
        message.contains("written by mpcfolio \"0.0.1-elsewhere\""),
        "{message}"
    );
    assert!(message.contains(env!("CARGO_PKG_VERSION")), "{message}");
}

#[test]
fn slurm_control_tuning_equals_local() {
    let cluster = Cluster::start(17260);
    let tmp = tempfile::tempdir().unwrap();
    let d = data(tmp.path(), "d.npz", "double-integrator", "8", "1");
    let (local, slurm) = (tmp.path().join("local"), tmp.path().join("slurm"));
    ok(&common::control_args(&d, &local, "4"));
    let mut slurm_args = common::control_args(&d, &slurm, "4");
    slurm_args.extend(["--executor", "slurm", "--slurm-batch", "1"]);
    cluster.ok(&slurm_args);
    let control = |run: &Path| -> Vec<(String, String, String)> {
        trials(run)
            .iter()
            .map(|t| {
                (
                    t["config"].to_string(),
                    t["status"].to_string(),
                    t["score"].to_string(),
                )
            })
            .collect()
    };
    assert_eq!(control(&local).len(), 4);
    assert_eq!(control(&local), control(&slurm));
    for surrogate in ["surrogate/model.json", "surrogates/bootstrap-1.json"] {
        assert_eq!(
            std::fs::read_to_string(local.join(surrogate)).unwrap(),
            std::fs::read_to_string(slurm.join(surrogate)).unwrap(),
            "{surrogate}"
        );
    }
}

#[test]
fn sigterm_cancels_the_runs_jobs_and_the_run_resumes() {
    let cluster = Cluster::start(17280);
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "pendulum-swingup", "8", "1");
    let run = tmp.path().join("run");
    let mut args = tune_args(&train, &run, "6", "2");
    args.extend(["--executor", "slurm", "--slurm-batch", "1"]);
    let mut c = cluster.command(env!("CARGO_BIN_EXE_mpcfolio"));
    // Trial 3 hangs, so the driver is surely waiting on a running task when the signal comes.
    c.args(&args)
        .env("MPCFOLIO_TEST_FAULT", "hang:evaluate:3")
        .stderr(std::process::Stdio::piped());
    let driver = c.spawn().unwrap();
    let task = task_of_trial(&cluster, &run, 3);
    let pid = driver.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let out = driver.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(143), "{stderr}");
    assert!(stderr.contains("interrupted by signal 15"), "{stderr}");
    // Its tasks are cancelled (the hanging one included), not left computing.
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let q = cluster
            .command("squeue")
            .args(["-h", "-r", "-j", &task, "-o", "%T"])
            .output()
            .unwrap();
        let state = String::from_utf8_lossy(&q.stdout).trim().to_string();
        if state.is_empty() || state == "CANCELLED" {
            break;
        }
        assert!(Instant::now() < deadline, "task {task} is still {state}");
        std::thread::sleep(Duration::from_millis(200));
    }
    // Resumed (without the fault), the run completes with each trial once.
    args.push("--resume");
    cluster.ok(&args);
    let records = trials(&run);
    let mut ids: Vec<u64> = records.iter().map(|t| t["id"].as_u64().unwrap()).collect();
    ids.sort();
    assert_eq!(ids, (0..6).collect::<Vec<_>>());
    assert!(
        records.iter().all(|t| t["status"] == "success"),
        "{records:?}"
    );
}

#[test]
fn an_experiment_on_slurm_gives_the_local_cells() {
    let cluster = Cluster::start(17320);
    let tmp = tempfile::tempdir().unwrap();
    data(tmp.path(), "pendulum.npz", "pendulum-swingup", "14", "4");
    let spec = tmp.path().join("spec.toml");
    std::fs::write(
        &spec,
        r#"name = "lanes"
data_dir = "."
datasets = ["pendulum"]
seeds = [0, 1]
iterations = 5
[[methods]]
name = "BO"
models = ["arx", "sindy"]
[[methods]]
name = "Portfolio-3"
portfolio_size = 3
models = ["arx", "sindy"]
"#,
    )
    .unwrap();
    let run = |exp: &Path, extra: &[&str]| {
        let mut args = vec![
            "experiment",
            "run",
            "--spec",
            p(&spec),
            "--out",
            p(exp),
            "--jobs",
            "2",
        ];
        args.extend(extra);
        cluster.ok(&args);
    };
    let (local, slurm) = (tmp.path().join("local"), tmp.path().join("slurm"));
    run(&local, &[]);
    run(&slurm, &["--executor", "slurm"]);
    // Two lanes, each its own driver, as two cells ran at once locally.
    for lane in ["lane-0", "lane-1"] {
        assert!(slurm
            .join("lanes")
            .join(lane)
            .join("slurm/submissions.jsonl")
            .exists());
    }
    for method in ["BO", "Portfolio-3"] {
        for seed in [0, 1] {
            let cell = |exp: &Path| exp.join(format!("cells/pendulum/{method}/seed-{seed}"));
            let a: Vec<_> = trials(&cell(&local).join("run"))
                .iter()
                .map(essence)
                .collect();
            let b: Vec<_> = trials(&cell(&slurm).join("run"))
                .iter()
                .map(essence)
                .collect();
            assert_eq!(a.len(), 5);
            assert_eq!(a, b, "{method} seed {seed}");
            let result = |exp: &Path| -> Value {
                serde_json::from_str(&std::fs::read_to_string(cell(exp).join("cell.json")).unwrap())
                    .unwrap()
            };
            let (a, b) = (result(&local), result(&slurm));
            assert_eq!(a["status"], "done");
            assert_eq!(a["test_rmse"], b["test_rmse"], "{method} seed {seed}");
        }
    }
}
