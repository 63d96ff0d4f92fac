//! compare: identical runs pass; a perturbation injected at a known step is reported at that
//! step, env and field; tolerances from TOML decide; counts and truncation are divergences.

mod common;

use common::TempDir;
use mpcrl_recordings::synthetic::{Perturbation, SyntheticSpec, step_time_ns, write_synthetic};
use mpcrl_recordings::{Tolerances, compare, topic};

#[test]
fn two_runs_of_the_same_spec_are_within_exact_tolerance() {
    let dir = TempDir::new("cmp-same");
    let spec = SyntheticSpec::default();
    // Different chunking and wall-clock publish times: same content, different bytes.
    write_synthetic(dir.path("a.mcap"), &spec).expect("a");
    let mut b_spec = spec.clone();
    b_spec.options.chunk_size_bytes = 4096;
    b_spec.options.wall_clock_publish_time = true;
    write_synthetic(dir.path("b.mcap"), &b_spec).expect("b");
    assert_ne!(
        std::fs::read(dir.path("a.mcap")).ok(),
        std::fs::read(dir.path("b.mcap")).ok()
    );
    let report =
        compare(dir.path("a.mcap"), dir.path("b.mcap"), &Tolerances::exact()).expect("compare");
    assert!(report.within_tolerance(), "{report}");
    assert!(report.first_divergence().is_none());
    let bodies = report
        .topics
        .iter()
        .find(|t| t.topic == topic::BODIES)
        .expect("bodies topic");
    assert_eq!((bodies.messages_a, bodies.messages_b), (120, 120));
    let pos = bodies
        .fields
        .iter()
        .find(|f| f.field == "position_m")
        .expect("position field");
    assert_eq!(pos.compared, 120 * 4 * 5 * 3);
    assert_eq!((pos.max_abs, pos.rms), (0.0, 0.0));
}

#[test]
fn a_perturbation_is_reported_at_its_step_env_and_field() {
    let dir = TempDir::new("cmp-pert");
    let spec = SyntheticSpec::default();
    write_synthetic(dir.path("a.mcap"), &spec).expect("a");
    let p = Perturbation {
        step: 37,
        env: 2,
        body: 3,
        delta_m: 1e-3,
    };
    write_synthetic(
        dir.path("b.mcap"),
        &SyntheticSpec {
            perturbation: Some(p),
            ..spec.clone()
        },
    )
    .expect("b");
    let report =
        compare(dir.path("a.mcap"), dir.path("b.mcap"), &Tolerances::exact()).expect("compare");
    assert!(!report.within_tolerance());
    let (t, field, d) = report.first_divergence().expect("a divergence");
    assert_eq!((t, field), (topic::BODIES, "position_m"));
    assert_eq!(d.log_time_ns, step_time_ns(37, 0.02));
    assert_eq!(d.message_index, 37);
    assert_eq!(d.env, Some(2));
    assert_eq!(d.element, (2 * 5 + 3) * 3, "x of body 3 of env 2");
    assert!((d.b - d.a - 1e-3).abs() < 1e-6, "{d:?}");
    let bodies = report
        .topics
        .iter()
        .find(|t| t.topic == topic::BODIES)
        .expect("bodies");
    let pos = bodies
        .fields
        .iter()
        .find(|f| f.field == "position_m")
        .expect("position");
    // Steps 37..=119 differ in one element each: 83 values.
    assert_eq!(pos.outside, 83);
    assert!((pos.max_abs - 1e-3).abs() < 1e-6);
    // rms over all 120·60 values: sqrt(83 · 1e-6 / 7200).
    let expected_rms = (83.0 * 1e-6f64 / 7200.0).sqrt();
    assert!(
        (pos.rms - expected_rms).abs() < 1e-3 * expected_rms,
        "{} vs {expected_rms}",
        pos.rms
    );
    // Other topics are unaffected.
    for t in &report.topics {
        if t.topic != topic::BODIES && t.topic != topic::TF && t.topic != topic::SCENE {
            assert!(t.within(), "{} should be unaffected", t.topic);
        }
    }
    let text = report.to_string();
    assert!(
        text.contains("NOT within tolerance")
            && text.contains("env 2")
            && text.contains("t = 0.740 s"),
        "{text}"
    );

    // A TOML tolerance above the perturbation accepts it.
    let tol = Tolerances::from_toml_str(
        "[topics.\"/sim/bodies\"]\nabs = 2e-3\n[topics.\"/tf\"]\nabs = 2e-3\n[topics.\"/scene\"]\nignore = true\n",
        std::path::Path::new("tol.toml"),
    )
    .expect("toml");
    let report = compare(dir.path("a.mcap"), dir.path("b.mcap"), &tol).expect("compare");
    assert!(report.within_tolerance(), "{report}");
}

#[test]
fn a_truncated_run_differs_by_message_count() {
    let dir = TempDir::new("cmp-cut");
    write_synthetic(dir.path("a.mcap"), &SyntheticSpec::default()).expect("a");
    let bytes = std::fs::read(dir.path("a.mcap")).expect("read");
    std::fs::write(dir.path("b.mcap"), &bytes[..bytes.len() / 2]).expect("cut");
    let report =
        compare(dir.path("a.mcap"), dir.path("b.mcap"), &Tolerances::exact()).expect("compare");
    assert!(report.survival_b.truncated);
    assert!(!report.within_tolerance());
    let bodies = report
        .topics
        .iter()
        .find(|t| t.topic == topic::BODIES)
        .expect("bodies");
    let count = bodies
        .fields
        .iter()
        .find(|f| f.field == "message_count")
        .expect("count divergence");
    assert_eq!(count.first_divergence.as_ref().map(|d| d.a), Some(120.0));
    let d = count.first_divergence.as_ref().expect("divergence");
    assert!(d.b < 120.0);
    // The first unpaired message is the one right after b's last: its log time is step b * dt.
    assert_eq!(d.log_time_ns, step_time_ns(d.b as u64, 0.02));
}
