//! Golden record-and-compare of a real seeded run: `mpcrl record` of the MPC-guided biped task
//! (2 envs, 100 policy steps = 2 s, 20 MPC solves, zero actions = default pose under PD) must
//! match `tests/golden/biped_mpc_seed7.mcap` within `tests/golden/run_tolerances.toml`, and a run
//! with another seed must be reported as diverging.
//!
//! Regenerate (only for an intended behaviour change, said in the commit message):
//! `mpcrl record MPC-Guided-Locomotion-Biped --seed 7 --steps 100 -o tests/golden/biped_mpc_seed7.mcap --env.scene.num-envs 2`
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo_root() -> PathBuf {
    manifest_dir().join("..")
}

fn record(seed: u64, out: &Path) {
    let status = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args([
            "record",
            "MPC-Guided-Locomotion-Biped",
            "--seed",
            &seed.to_string(),
            "--steps",
            "100",
            "-o",
        ])
        .arg(out)
        .args(["--env.scene.num-envs", "2"])
        .status()
        .expect("run mpcrl record");
    assert!(status.success(), "mpcrl record failed: {status}");
}

fn compare(a: &Path, b: &Path) -> (i32, String) {
    let tol = repo_root().join("tests/golden/run_tolerances.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .arg("compare")
        .arg(a)
        .arg(b)
        .arg("--tolerances")
        .arg(&tol)
        .output()
        .expect("run mpcrl compare");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code().unwrap_or(-1), text)
}

#[test]
fn seeded_biped_run_matches_the_golden_recording() {
    let dir = std::env::temp_dir().join(format!("mpcrl-golden-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let new = dir.join("seed7.mcap");
    record(7, &new);
    let golden = repo_root().join("tests/golden/biped_mpc_seed7.mcap");
    let (code, text) = compare(&golden, &new);
    assert_eq!(
        code, 0,
        "the seeded run moved away from the golden recording:\n{text}"
    );

    // Another seed gives other commands and resets: compare must notice and say where.
    let other = dir.join("seed8.mcap");
    record(8, &other);
    let (code, text) = compare(&golden, &other);
    assert_eq!(
        code, 1,
        "a different seed must be reported as diverging:\n{text}"
    );
    assert!(
        text.contains("DIFFERS"),
        "the report names the diverging fields:\n{text}"
    );
    assert!(
        text.contains("/sim/bodies"),
        "body poses differ too:\n{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The package directory: Cargo's run-time value first, which stays right when a build cache
/// made at another checkout path is reused, else the compile-time one.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(
        || env!("CARGO_MANIFEST_DIR").into(),
        std::path::PathBuf::from,
    )
}
