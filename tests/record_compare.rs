//! Golden record-and-compare: the recording in `tests/golden/` is regenerated and compared within
//! `tests/golden/tolerances.toml`. Today the golden run is the deterministic synthetic recording;
//! the lead adds the seeded `mpcrl record` run beside it once the RL env exists.

use std::path::PathBuf;

use mpcrl_recordings::synthetic::{Perturbation, SyntheticSpec, write_synthetic};
use mpcrl_recordings::{Reader, Tolerances, compare, inspect, topic};

fn golden(file: &str) -> PathBuf {
    manifest_dir().join("golden").join(file)
}

fn temp(file: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mpcrl-record-compare-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(file)
}

#[test]
fn golden_synthetic_recording_is_reproduced_within_tolerance() {
    let tolerances = Tolerances::from_file(golden("tolerances.toml")).expect("tolerances.toml");
    let fresh = temp("synthetic.mcap");
    write_synthetic(&fresh, &SyntheticSpec::default()).expect("record");
    let report = compare(golden("synthetic.mcap"), &fresh, &tolerances).expect("compare");
    assert!(report.within_tolerance(), "golden run moved:\n{report}");
    assert!(report.survival_a.complete);
    let summary = inspect(golden("synthetic.mcap")).expect("inspect");
    assert_eq!(summary.run.schema_version, mpcrl_recordings::SCHEMA_VERSION);
    assert!(
        summary
            .topics
            .iter()
            .any(|t| t.topic == topic::MPC_PLAN && t.messages == 24)
    );
    let _ = std::fs::remove_file(&fresh);
}

#[test]
fn golden_compare_catches_a_behaviour_change() {
    let tolerances = Tolerances::from_file(golden("tolerances.toml")).expect("tolerances.toml");
    let moved = temp("moved.mcap");
    let p = Perturbation {
        step: 64,
        env: 3,
        body: 0,
        delta_m: 1e-3,
    };
    write_synthetic(
        &moved,
        &SyntheticSpec {
            perturbation: Some(p),
            ..SyntheticSpec::default()
        },
    )
    .expect("record");
    let report = compare(golden("synthetic.mcap"), &moved, &tolerances).expect("compare");
    assert!(!report.within_tolerance());
    let (t, field, d) = report.first_divergence().expect("divergence");
    assert_eq!(
        (t, field, d.env, d.message_index),
        (topic::BODIES, "position_m", Some(3), 64)
    );
    let _ = std::fs::remove_file(&moved);
    // The golden file itself reads cleanly, chunk by chunk.
    let (messages, _, survival) = Reader::open(golden("synthetic.mcap"))
        .expect("open")
        .read_all()
        .expect("read");
    assert!(
        survival.complete && !survival.truncated && messages.len() == survival.messages as usize
    );
}

/// The package directory: Cargo's run-time value first, which stays right when a build cache
/// made at another checkout path is reused, else the compile-time one.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(
        || env!("CARGO_MANIFEST_DIR").into(),
        std::path::PathBuf::from,
    )
}
