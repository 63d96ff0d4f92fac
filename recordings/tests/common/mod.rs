//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// A fresh directory under the system temp dir, removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("mpcrl-rec-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        Self(dir)
    }

    pub fn path(&self, file: &str) -> PathBuf {
        self.0.join(file)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Whether the Python checkers are importable; when not, skip (or fail under
/// `MPCRL_REQUIRE_PYTHON_CHECKS=1`).
pub fn python_mcap_available(test: &str) -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import mcap, mcap_protobuf, google.protobuf"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        if std::env::var("MPCRL_REQUIRE_PYTHON_CHECKS").is_ok_and(|v| v == "1") {
            panic!(
                "{test}: python3 with mcap + mcap-protobuf-support is required (MPCRL_REQUIRE_PYTHON_CHECKS=1)"
            );
        }
        println!(
            "{test}: SKIPPED (python3 mcap / mcap_protobuf not importable; see scripts/requirements-test.txt)"
        );
    }
    ok
}

/// Runs the Python checker script on `file` and returns its stdout (a JSON document).
pub fn python_read(file: &Path, mode: &str) -> serde_json::Value {
    let script = manifest_dir().join("tests/py/read_mcap.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(file)
        .arg(mode)
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "python checker failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("python checker prints JSON")
}

/// The package directory: Cargo's run-time value first, which stays right when a build cache
/// made at another checkout path is reused, else the compile-time one.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(
        || env!("CARGO_MANIFEST_DIR").into(),
        std::path::PathBuf::from,
    )
}
