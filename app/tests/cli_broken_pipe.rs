//! A reader that closes the pipe early (`mpcrl inspect run.mcap | head -1`) ends `mpcrl`
//! quietly with exit 0, without a panic message.
use std::process::{Command, Stdio};

#[test]
fn closed_stdout_is_not_a_panic() {
    let golden = manifest_dir().join("../tests/golden/synthetic.mcap");
    let mut child = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .arg("inspect")
        .arg(&golden)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn mpcrl inspect");
    // Close the read end before mpcrl (still starting up) writes anything.
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stderr.contains("panicked"),
        "no panic on a closed pipe: {stderr}"
    );
    assert_eq!(out.status.code(), Some(0), "{stderr}");
}

/// The package directory: Cargo's run-time value first, which stays right when a build cache
/// made at another checkout path is reused, else the compile-time one.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(
        || env!("CARGO_MANIFEST_DIR").into(),
        std::path::PathBuf::from,
    )
}
