//! Builds plugin crates of this workspace as cdylibs for the end-to-end tests, with the same
//! profile and target directory as the test binary (so their dependencies are already built).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// The target directory and profile of this test run, from where cargo put the binary.
fn target_and_profile() -> (PathBuf, String) {
    let exe = Path::new(env!("CARGO_BIN_EXE_mpcfolio"));
    let profile_dir = exe.parent().expect("target/<profile>");
    let target = profile_dir.parent().expect("target");
    let profile = profile_dir
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    (target.to_path_buf(), profile)
}

fn cargo_build(package: &str, extra: &[&str]) -> (PathBuf, String) {
    static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
    let _guard = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (target, profile) = target_and_profile();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "--locked", "-p", package])
        .args(extra)
        .env("CARGO_TARGET_DIR", &target)
        .current_dir(env!("CARGO_MANIFEST_DIR"));
    if profile == "release" {
        cmd.arg("--release");
    }
    let out = cmd.output().expect("cargo runs");
    assert!(
        out.status.success(),
        "building {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    (target, profile)
}

/// `cargo build -p <package>` as a cdylib; the path of the library it wrote.
#[allow(dead_code)] // not every test binary uses it
pub fn build(package: &str) -> PathBuf {
    let (target, profile) = cargo_build(package, &[]);
    let file = format!(
        "{}{}{}",
        std::env::consts::DLL_PREFIX,
        package.replace('-', "_"),
        std::env::consts::DLL_SUFFIX
    );
    let lib = target.join(&profile).join(file);
    assert!(lib.is_file(), "{} was not built", lib.display());
    lib
}

/// The cdylib examples of `package` (`cargo build --examples`), by name.
#[allow(dead_code)] // not every test binary uses it
pub fn build_examples(package: &str, names: &[&str]) -> Vec<PathBuf> {
    let (target, profile) = cargo_build(package, &["--examples"]);
    names
        .iter()
        .map(|name| {
            let file = format!(
                "{}{name}{}",
                std::env::consts::DLL_PREFIX,
                std::env::consts::DLL_SUFFIX
            );
            let lib = target.join(&profile).join("examples").join(file);
            assert!(lib.is_file(), "{} was not built", lib.display());
            lib
        })
        .collect()
}

/// A fresh plugin directory holding copies of `libs`.
#[allow(dead_code)] // not every test binary uses it
pub fn plugin_dir(parent: &Path, name: &str, libs: &[&Path]) -> PathBuf {
    let dir = parent.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    for lib in libs {
        std::fs::copy(lib, dir.join(lib.file_name().unwrap())).unwrap();
    }
    dir
}
