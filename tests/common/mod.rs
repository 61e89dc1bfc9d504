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

/// A path as a command-line argument.
pub fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}
