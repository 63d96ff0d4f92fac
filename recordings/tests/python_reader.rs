//! The official Python `mcap` + `mcap-protobuf-support` reader decodes every channel of a
//! recording from its embedded descriptors, with the same values the Rust side wrote.

mod common;

use std::collections::BTreeMap;

use common::{TempDir, python_mcap_available, python_read};
use mpcrl_recordings::synthetic::{SyntheticSpec, write_synthetic};
use mpcrl_recordings::{
    BodyNames, BodyStates, Event, IterationMetrics, LandmarkRewards, MpcPlans, Reader,
    RecordedMessage, RewardTerms, TermNames,
};

/// Rust mirror of the Python checker's `numeric_sum` for the project messages.
fn rust_sum(m: &RecordedMessage, path: &std::path::Path) -> Option<f64> {
    let f = |v: &[f32]| v.iter().map(|x| f64::from(*x)).sum::<f64>();
    let u = |v: &[u32]| v.iter().map(|x| f64::from(*x)).sum::<f64>();
    let s = |v: &[String]| v.iter().map(|x| x.len() as f64).sum::<f64>();
    Some(match m.channel.schema_name.as_str() {
        "mpcrl.v1.BodyNames" => s(&m.decode::<BodyNames>(path).ok()?.names),
        "mpcrl.v1.TermNames" => {
            let t = m.decode::<TermNames>(path).ok()?;
            s(&t.names) + f(&t.weights)
        }
        "mpcrl.v1.BodyStates" => {
            let b = m.decode::<BodyStates>(path).ok()?;
            f64::from(b.num_envs)
                + f64::from(b.bodies_per_env)
                + f(&b.position_m)
                + f(&b.orientation_xyzw)
        }
        "mpcrl.v1.RewardTerms" => {
            let r = m.decode::<RewardTerms>(path).ok()?;
            f64::from(r.num_envs) + f(&r.raw) + f(&r.weights)
        }
        "mpcrl.v1.LandmarkRewards" => {
            let l = m.decode::<LandmarkRewards>(path).ok()?;
            f64::from(l.num_envs) + f64::from(l.num_landmarks) + f(&l.reward)
        }
        "mpcrl.v1.MpcPlans" => {
            let p = m.decode::<MpcPlans>(path).ok()?;
            [
                p.num_envs,
                p.horizon,
                p.state_dim,
                p.input_dim,
                p.num_landmarks,
            ]
            .iter()
            .map(|x| f64::from(*x))
            .sum::<f64>()
                + u(&p.env_ids)
                + f(&p.predicted_states)
                + f(&p.predicted_inputs)
                + f(&p.landmarks)
                + p.status.iter().map(|x| f64::from(*x)).sum::<f64>()
                + u(&p.iterations)
                + f(&p.primal_residual)
                + f(&p.dual_residual)
        }
        "mpcrl.v1.IterationMetrics" => {
            let i = m.decode::<IterationMetrics>(path).ok()?;
            i.iteration as f64
                + i.env_steps as f64
                + i.mean_episode_return
                + i.mean_episode_length
                + i.policy_loss
                + i.value_loss
                + i.entropy
                + i.approx_kl
                + i.learning_rate
                + i.extra
                    .iter()
                    .map(|x| x.name.len() as f64 + x.value)
                    .sum::<f64>()
        }
        "mpcrl.v1.Event" => {
            let e = m.decode::<Event>(path).ok()?;
            f64::from(e.kind)
                + u(&e.env_ids)
                + (e.name.len() + e.value.len() + e.previous_value.len()) as f64
                + f(&e.vector)
        }
        _ => return None,
    })
}

fn check_against_python(path: &std::path::Path, mode: &str) -> (serde_json::Value, usize) {
    let py = python_read(path, mode);
    let (messages, _, _) = Reader::open(path).expect("open").read_all().expect("read");
    let mut by_topic: BTreeMap<String, Vec<&RecordedMessage>> = BTreeMap::new();
    for m in &messages {
        by_topic.entry(m.channel.topic.clone()).or_default().push(m);
    }
    let topics = py["topics"].as_object().expect("topics object");
    assert_eq!(
        topics.keys().cloned().collect::<Vec<_>>(),
        by_topic.keys().cloned().collect::<Vec<_>>()
    );
    for (topic, rust) in &by_topic {
        let t = &topics[topic];
        assert_eq!(
            t["count"].as_u64(),
            Some(rust.len() as u64),
            "{topic}: message count"
        );
        assert_eq!(
            t["schema"].as_str(),
            Some(rust[0].channel.schema_name.as_str()),
            "{topic}"
        );
        assert_eq!(
            t["type"].as_str(),
            Some(rust[0].channel.schema_name.as_str()),
            "{topic}: decoded type"
        );
        let sums = t["sums"].as_array().expect("sums");
        let times = t["times"].as_array().expect("times");
        for (i, m) in rust.iter().enumerate() {
            assert_eq!(times[i].as_u64(), Some(m.log_time_ns), "{topic} #{i}");
            if let Some(expected) = rust_sum(m, path) {
                let got = sums[i].as_f64().unwrap_or(f64::NAN);
                if expected.is_finite() {
                    assert!(
                        (got - expected).abs() <= 1e-9 * expected.abs().max(1.0),
                        "{topic} #{i}: python {got} vs rust {expected}"
                    );
                }
            }
        }
    }
    (py, messages.len())
}

#[test]
fn python_decodes_every_channel_of_a_complete_recording() {
    if !python_mcap_available("python_decodes_every_channel_of_a_complete_recording") {
        return;
    }
    let dir = TempDir::new("py-full");
    let path = dir.path("full.mcap");
    write_synthetic(&path, &SyntheticSpec::default()).expect("write");
    let (py, n) = check_against_python(&path, "seeking");
    assert!(py["error"].is_null(), "{}", py["error"]);
    let topics = py["topics"].as_object().expect("topics");
    // Every channel the writer has, Foxglove ones included.
    for t in [
        "/sim/body_names",
        "/sim/bodies",
        "/learn/term_names",
        "/learn/reward_terms",
        "/learn/landmark_rewards",
        "/learn/iteration",
        "/mpc/plan",
        "/events",
        "/tf",
        "/scene",
        "/render/frame",
    ] {
        assert!(topics.contains_key(t), "python did not see {t}");
    }
    assert_eq!(topics["/tf"]["type"], "foxglove.FrameTransforms");
    assert_eq!(topics["/scene"]["type"], "foxglove.SceneUpdate");
    assert_eq!(topics["/render/frame"]["type"], "foxglove.CompressedImage");
    assert!(n > 500);
}

#[test]
fn python_streams_a_truncated_recording_up_to_its_last_complete_chunk() {
    if !python_mcap_available("python_streams_a_truncated_recording_up_to_its_last_complete_chunk")
    {
        return;
    }
    let dir = TempDir::new("py-cut");
    let path = dir.path("full.mcap");
    write_synthetic(&path, &SyntheticSpec::default()).expect("write");
    let bytes = std::fs::read(&path).expect("read");
    let cut = dir.path("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 5]).expect("write cut");
    let (py, n) = check_against_python(&cut, "stream");
    assert!(n > 0, "something survived");
    assert!(
        !py["error"].is_null(),
        "the python reader reports the cut at the end"
    );
    // After `recover`, the default (seeking) Python reader opens it and reads the same messages.
    let fixed = dir.path("fixed.mcap");
    mpcrl_recordings::recover(&cut, &fixed).expect("recover");
    let (py_fixed, n_fixed) = check_against_python(&fixed, "seeking");
    assert!(py_fixed["error"].is_null(), "{}", py_fixed["error"]);
    assert_eq!(n_fixed, n);
}
