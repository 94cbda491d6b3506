//! Helpers the end-to-end tests share: run the binary, expect success or a user error.
// Each test binary compiles this module and uses a subset of it.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

pub fn mpcfolio(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// The binary with `MPCFOLIO_TEST_FAULT` set: its workers hang or abort on chosen jobs (see
/// `mpcfolio_core::tune::worker::TestFault`), so a test needs no timing.
pub fn mpcfolio_with_fault(fault: &str, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args(args)
        .env("MPCFOLIO_TEST_FAULT", fault)
        .output()
        .expect("the binary runs")
}

pub fn ok(args: &[&str]) -> String {
    let o = mpcfolio(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

pub fn user_error(args: &[&str], needles: &[&str]) {
    let o = mpcfolio(args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "`{n}` missing from: {stderr}");
    }
}

pub fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}
