//! Writes that fail part-way: a file-size limit (`ulimit -f`) and a full disk (a tiny tmpfs).
//! Afterwards no target is half-written, no temporary is left, and the next run works.

mod common;

use common::p;
use std::path::Path;
use std::process::Command;

fn generate_args(out: &Path) -> Vec<String> {
    [
        "data",
        "generate",
        "--benchmark",
        "cartpole-swingup",
        "--trajs",
        "50",
        "--steps",
        "100",
        "--seed",
        "1",
        "-o",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([p(out).to_string()])
    .collect()
}

/// Nothing but the files named in `keep` is in `dir`.
fn only(dir: &Path, keep: &[&str]) {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, keep, "left behind in {}", dir.display());
}

#[test]
fn a_file_size_limit_fails_the_write_cleanly_and_the_next_run_works() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out.npz");
    let command = format!(
        "ulimit -f 8; exec {} {}",
        env!("CARGO_BIN_EXE_mpcfolio"),
        generate_args(&out).join(" ")
    );
    let o = Command::new("bash")
        .args(["-c", &command])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("out.npz"), "{stderr}");
    only(tmp.path(), &[]);
    let o = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args(generate_args(&out))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    only(tmp.path(), &["out.npz"]);
}

#[test]
fn a_full_disk_fails_the_write_cleanly_and_the_next_run_works() {
    let tmp = tempfile::tempdir().unwrap();
    let disk = tmp.path().join("disk");
    std::fs::create_dir(&disk).unwrap();
    let mount = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs", p(&disk)])
        .output()
        .unwrap();
    assert!(
        mount.status.success(),
        "a tiny tmpfs is needed (root may mount one on this machine): {}",
        String::from_utf8_lossy(&mount.stderr)
    );
    struct Unmount<'a>(&'a Path);
    impl Drop for Unmount<'_> {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(self.0).status();
        }
    }
    let _unmount = Unmount(&disk);
    let out = disk.join("out.npz");
    let o = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args(generate_args(&out))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    only(&disk, &[]);
    // A smaller dataset fits: the next run works.
    let small = disk.join("small.npz");
    let o = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args([
            "data",
            "generate",
            "--benchmark",
            "cartpole-swingup",
            "--trajs",
            "2",
            "--steps",
            "10",
            "--seed",
            "1",
            "-o",
            p(&small),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    only(&disk, &["small.npz"]);
}
