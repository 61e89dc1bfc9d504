//! Helpers the integration tests share: a fresh temporary directory and running the binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A fresh, empty temporary directory named for the test.
pub fn tmp(prefix: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stackplay-{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Runs `stackplay` with `args` in the project's directory.
pub fn stackplay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_stackplay"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run stackplay")
}

/// Runs `stackplay` and fails the test with its stderr unless it succeeds; returns stdout.
pub fn ok(args: &[&str]) -> Vec<u8> {
    let o = stackplay(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o.stdout
}

/// The VoxSim logs of dataset 122521 (`../shared/voxsim-reference/122521`); fails the
/// test, saying where it looked, when they are absent (CI always has them).
pub fn voxsim_logs() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/voxsim-reference/122521");
    assert!(
        dir.join("122521-2cubes.csv").exists(),
        "the VoxSim reference logs are not at {} (put the project's shared/ folder beside the checkout)",
        dir.display()
    );
    dir
}

/// The VoxSim logs of 122521 imported (`stackplay import-voxsim`) as the dataset `out`.
pub fn imported_voxsim_logs(out: &Path) {
    let logs = voxsim_logs();
    ok(&[
        "import-voxsim",
        s(&logs),
        "--prefix",
        "122521",
        "--out",
        s(out),
    ]);
}

/// A path as a command-line argument.
pub fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}
