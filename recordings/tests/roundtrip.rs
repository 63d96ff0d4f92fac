//! Round trip of every message type through the Recorder and the Reader, plus header, schema
//! version refusal, filters and byte-determinism.

mod common;

use std::collections::BTreeMap;

use common::TempDir;
use mpcrl_recordings::foxglove_messages as fg;
use mpcrl_recordings::synthetic::{SyntheticSpec, write_synthetic};
use mpcrl_recordings::{
    BodyNames, BodyStates, Event, EventKind, IterationMetrics, LandmarkRewards, MpcPlans,
    PlanBatch, ReadFilter, Reader, Recorder, RecorderOptions, RecordingError, RewardTerms, Rgba,
    RunHeader, Scalar, SceneEntityInput, ScenePrimitive, SolveStatus, TermNames, topic,
};

fn header() -> RunHeader {
    RunHeader {
        task: "humanoid-walk".into(),
        config_toml: "[env]\nnum_envs = 2\n[ppo]\nlr = 3e-4\n".into(),
        seeds: vec![42, 7],
        num_envs: 2,
        dt_secs: 0.02,
        git_rev: "abc123".into(),
        body_names: vec!["pelvis".into(), "torso".into()],
        term_names: vec!["alive".into(), "mpc_com".into(), "action_rate".into()],
        term_weights: vec![1.0, 0.5, -0.01],
        extra: BTreeMap::from([("note".to_string(), "unit test".to_string())]),
    }
}

#[test]
fn every_message_type_round_trips_with_its_values() {
    let dir = TempDir::new("roundtrip");
    let path = dir.path("all.mcap");
    let options = RecorderOptions {
        tf_envs: vec![1],
        ..RecorderOptions::deterministic()
    };
    let mut rec = Recorder::create_with_options(&path, header(), options).expect("create");
    let pos = [0.0, 0.1, 1.0, 0.0, 0.2, 1.3, 2.0, 0.1, 1.0, 2.0, 0.2, 1.3];
    let quat = [
        0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.6, 0.8, 0.0, 0.6, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0,
    ];
    rec.log_bodies(20_000_000, &pos, &quat).expect("bodies");
    let raw = [1.0, 0.25, -3.0, 1.0, 0.5, f32::NAN];
    rec.log_reward_terms(20_000_000, &raw, &[1.0, 0.5, -0.01])
        .expect("terms");
    rec.log_landmark_rewards(20_000_000, 2, &[0.9, 0.8, 0.7, 0.6])
        .expect("landmarks");
    // One plan (env 1), N = 2, nx = 2, nu = 1, 1 landmark.
    let plan = PlanBatch {
        horizon: 2,
        state_dim: 2,
        input_dim: 1,
        num_landmarks: 1,
        env_ids: &[1],
        predicted_states: &[0.0, 1.0, 0.5, 1.5, 1.0, 2.0],
        predicted_inputs: &[10.0, 20.0],
        landmarks: &[1.0, 2.0],
        status: &[SolveStatus::MaxIterations],
        iterations: &[50],
        primal_residual: &[1e-3],
        dual_residual: &[2e-3],
    };
    rec.log_mpc_plans(100_000_000, &plan).expect("plans");
    let metrics = IterationMetrics {
        iteration: 3,
        env_steps: 4096,
        mean_episode_return: 12.5,
        mean_episode_length: 300.0,
        policy_loss: -0.02,
        value_loss: 0.7,
        entropy: 1.2,
        approx_kl: 0.01,
        learning_rate: 3e-4,
        extra: vec![Scalar {
            name: "clip_fraction".into(),
            value: 0.12,
        }],
    };
    rec.log_iteration(480_000_000, &metrics).expect("iteration");
    let events = [
        Event::reset(&[0, 1]),
        Event::push(&[1], "pelvis", [50.0, -10.0, 0.0]),
        Event::param_edit("reward.alive.weight", "2.0", "1.0"),
        Event::checkpoint("ckpt/it3.safetensors"),
        Event::nan_detected("ppo.update", &[0]),
    ];
    for (i, e) in events.iter().enumerate() {
        rec.log_event(500_000_000 + i as u64, e).expect("event");
    }
    let png = mpcrl_recordings::synthetic::tiny_png(2, 2, |x, y| [x as u8 * 200, y as u8 * 100, 7]);
    rec.log_frame_png(600_000_000, "camera", &png)
        .expect("frame");
    let scene = vec![SceneEntityInput {
        id: "env0/contacts".into(),
        primitives: vec![
            ScenePrimitive::Arrow {
                start_m: [0.0; 3],
                end_m: [0.0, 0.0, 0.5],
                shaft_diameter_m: 0.02,
                color: Rgba([1.0, 0.0, 0.0, 1.0]),
            },
            ScenePrimitive::Cube {
                center_m: [1.0, 0.0, 0.5],
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                size_m: [0.2; 3],
                color: Rgba([0.0, 1.0, 0.0, 1.0]),
            },
            ScenePrimitive::Sphere {
                center_m: [0.0, 1.0, 0.5],
                size_m: [0.1; 3],
                color: Rgba([0.0, 0.0, 1.0, 1.0]),
            },
            ScenePrimitive::Cylinder {
                center_m: [0.0, 0.0, 0.0],
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                size_m: [0.1, 0.1, 0.4],
                color: Rgba([1.0; 4]),
            },
            ScenePrimitive::Line {
                points_m: vec![[0.0; 3], [1.0, 1.0, 1.0]],
                thickness_m: 0.01,
                color: Rgba([1.0; 4]),
            },
        ],
    }];
    rec.log_scene(600_000_000, &scene).expect("scene");
    let summary = rec.finish().expect("finish");
    assert_eq!(summary.messages_per_topic.get(topic::EVENTS), Some(&5));

    let reader = Reader::open(&path).expect("open");
    let run = reader.run().clone();
    assert_eq!(run.schema_version, mpcrl_recordings::SCHEMA_VERSION);
    assert_eq!(run.crate_version, env!("CARGO_PKG_VERSION"));
    assert_eq!(run.task, "humanoid-walk");
    assert_eq!(run.seeds, vec![42, 7]);
    assert_eq!(run.num_envs, 2);
    assert_eq!(run.dt_secs, 0.02);
    assert_eq!(run.git_rev, "abc123");
    assert_eq!(run.config_toml, header().config_toml);
    assert_eq!(run.all.get("note").map(String::as_str), Some("unit test"));
    let (messages, _, survival) = reader.read_all().expect("read");
    assert!(survival.complete && !survival.truncated, "{survival:?}");
    let by_topic = |t: &str| {
        messages
            .iter()
            .filter(|m| m.channel.topic == t)
            .collect::<Vec<_>>()
    };
    let p = path.as_path();

    let names: BodyNames = by_topic(topic::BODY_NAMES)[0].decode(p).expect("decode");
    assert_eq!(names.names, vec!["pelvis", "torso"]);
    let terms: TermNames = by_topic(topic::TERM_NAMES)[0].decode(p).expect("decode");
    assert_eq!(terms.names, vec!["alive", "mpc_com", "action_rate"]);
    assert_eq!(terms.weights, vec![1.0, 0.5, -0.01]);
    assert_eq!(
        by_topic(topic::BODY_NAMES)[0]
            .channel
            .metadata
            .get("latched")
            .map(String::as_str),
        Some("true")
    );

    let bodies: BodyStates = by_topic(topic::BODIES)[0].decode(p).expect("decode");
    assert_eq!((bodies.num_envs, bodies.bodies_per_env), (2, 2));
    assert_eq!(bodies.position_m, pos);
    assert_eq!(bodies.orientation_xyzw, quat);
    assert_eq!(by_topic(topic::BODIES)[0].log_time_ns, 20_000_000);
    assert_eq!(
        by_topic(topic::BODIES)[0].channel.schema_name,
        "mpcrl.v1.BodyStates"
    );

    let rewards: RewardTerms = by_topic(topic::REWARD_TERMS)[0].decode(p).expect("decode");
    assert_eq!(rewards.raw[..5], raw[..5]);
    assert!(rewards.raw[5].is_nan());
    assert_eq!(rewards.weights, vec![1.0, 0.5, -0.01]);
    let landmarks: LandmarkRewards = by_topic(topic::LANDMARK_REWARDS)[0]
        .decode(p)
        .expect("decode");
    assert_eq!((landmarks.num_envs, landmarks.num_landmarks), (2, 2));
    assert_eq!(landmarks.reward, vec![0.9, 0.8, 0.7, 0.6]);

    let plans: MpcPlans = by_topic(topic::MPC_PLAN)[0].decode(p).expect("decode");
    assert_eq!(
        (
            plans.num_envs,
            plans.horizon,
            plans.state_dim,
            plans.input_dim,
            plans.num_landmarks
        ),
        (1, 2, 2, 1, 1)
    );
    assert_eq!(plans.env_ids, vec![1]);
    assert_eq!(plans.predicted_states, plan.predicted_states);
    assert_eq!(plans.predicted_inputs, plan.predicted_inputs);
    assert_eq!(plans.landmarks, plan.landmarks);
    assert_eq!(plans.status, vec![SolveStatus::MaxIterations as i32]);
    assert_eq!(plans.iterations, vec![50]);
    assert_eq!(
        (plans.primal_residual[0], plans.dual_residual[0]),
        (1e-3, 2e-3)
    );

    let got: IterationMetrics = by_topic(topic::ITERATION)[0].decode(p).expect("decode");
    assert_eq!(got, metrics);

    let got_events: Vec<Event> = by_topic(topic::EVENTS)
        .iter()
        .map(|m| m.decode(p).expect("decode"))
        .collect();
    assert_eq!(got_events, events);
    let kinds: Vec<EventKind> = got_events
        .iter()
        .map(|e| EventKind::try_from(e.kind).expect("known kind"))
        .collect();
    assert_eq!(
        kinds,
        [
            EventKind::Reset,
            EventKind::Push,
            EventKind::ParamEdit,
            EventKind::Checkpoint,
            EventKind::NanDetected
        ]
    );

    let frame: fg::CompressedImage = by_topic(topic::FRAMES)[0].decode(p).expect("decode");
    assert_eq!(
        (frame.format.as_str(), frame.frame_id.as_str()),
        ("png", "camera")
    );
    assert_eq!(frame.data.as_ref(), png.as_slice());
    assert_eq!(
        by_topic(topic::FRAMES)[0].channel.schema_name,
        "foxglove.CompressedImage"
    );

    let tf: fg::FrameTransforms = by_topic(topic::TF)[0].decode(p).expect("decode");
    assert_eq!(tf.transforms.len(), 2, "env 1's two bodies");
    assert_eq!(tf.transforms[1].child_frame_id, "env1/torso");
    assert_eq!(tf.transforms[1].parent_frame_id, "world");
    let t = tf.transforms[1].translation.expect("translation");
    assert_eq!((t.x, t.y, t.z), (2.0, f64::from(0.2f32), f64::from(1.3f32)));
    let q = tf.transforms[1].rotation.expect("rotation");
    assert_eq!((q.x, q.w), (1.0, 0.0));

    let update: fg::SceneUpdate = by_topic(topic::SCENE)[0].decode(p).expect("decode");
    let e = &update.entities[0];
    assert_eq!(e.id, "env0/contacts");
    assert_eq!(
        (
            e.arrows.len(),
            e.cubes.len(),
            e.spheres.len(),
            e.cylinders.len(),
            e.lines.len()
        ),
        (1, 1, 1, 1, 1)
    );
    let arrow = &e.arrows[0];
    // 0.5 m arrow: head = min(0.2 · 0.5, 4 · 0.02) = 0.08, shaft = 0.42.
    assert!(
        (arrow.head_length - 0.08).abs() < 1e-6 && (arrow.shaft_length - 0.42).abs() < 1e-6,
        "{arrow:?}"
    );
    assert_eq!(e.lines[0].points.len(), 2);

    // The generic decoder picks the right type for every topic.
    use mpcrl_recordings::Payload;
    for m in &messages {
        let payload = m.payload(p).expect("payload");
        let ok = match m.channel.topic.as_str() {
            topic::BODY_NAMES => matches!(payload, Payload::BodyNames(_)),
            topic::BODIES => matches!(payload, Payload::Bodies(ref b) if b.position_m == pos),
            topic::TERM_NAMES => matches!(payload, Payload::TermNames(_)),
            topic::REWARD_TERMS => matches!(payload, Payload::RewardTerms(_)),
            topic::LANDMARK_REWARDS => matches!(payload, Payload::LandmarkRewards(_)),
            topic::MPC_PLAN => matches!(payload, Payload::MpcPlans(ref x) if x == &plans),
            topic::ITERATION => matches!(payload, Payload::Iteration(ref x) if x == &metrics),
            topic::EVENTS => matches!(payload, Payload::Event(_)),
            topic::TF => matches!(payload, Payload::FrameTransforms(ref x) if x == &tf),
            topic::SCENE => matches!(payload, Payload::SceneUpdate(ref x) if x == &update),
            topic::FRAMES => matches!(payload, Payload::Image(ref x) if x == &frame),
            _ => false,
        };
        assert!(ok, "{}: {payload:?}", m.channel.topic);
    }
}

#[test]
fn config_attachment_and_metadata_are_readable_by_mcap_itself() {
    let dir = TempDir::new("attach");
    let path = dir.path("a.mcap");
    Recorder::create(&path, header())
        .expect("create")
        .finish()
        .expect("finish");
    let bytes = std::fs::read(&path).expect("read");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("has summary");
    let index = summary.attachment_indexes.first().expect("one attachment");
    assert_eq!(index.name, "config.toml");
    let attachment = mcap::read::attachment(&bytes, index).expect("attachment");
    assert_eq!(attachment.data.as_ref(), header().config_toml.as_bytes());
    let meta = mcap::read::metadata(&bytes, summary.metadata_indexes.first().expect("metadata"))
        .expect("metadata");
    assert_eq!(meta.name, "run");
    assert_eq!(
        meta.metadata.get("schema_version").map(String::as_str),
        Some("1.0")
    );
    assert_eq!(meta.metadata.get("seeds").map(String::as_str), Some("42,7"));
}

fn write_with_version(path: &std::path::Path, version: &str) {
    let file = std::fs::File::create(path).expect("create");
    let mut w = mcap::WriteOptions::new()
        .create(std::io::BufWriter::new(file))
        .expect("writer");
    let metadata = BTreeMap::from([("schema_version".to_string(), version.to_string())]);
    w.write_metadata(&mcap::records::Metadata {
        name: "run".into(),
        metadata,
    })
    .expect("metadata");
    w.finish().expect("finish");
}

#[test]
fn newer_major_schema_is_refused_with_a_clear_error() {
    let dir = TempDir::new("version");
    let path = dir.path("v2.mcap");
    write_with_version(&path, "2.0");
    let err = Reader::open(&path).expect_err("newer major");
    assert!(
        matches!(err, RecordingError::NewerSchema { ref found, supported: 1, .. } if found == "2.0"),
        "{err:?}"
    );
    let text = err.to_string();
    assert!(
        text.contains("v2.mcap") && text.contains("2.0") && text.contains("major 1"),
        "{text}"
    );
    // A newer minor version of the same major is read.
    write_with_version(&path, "1.7");
    assert_eq!(
        Reader::open(&path)
            .expect("minor is fine")
            .run()
            .schema_version,
        "1.7"
    );
    write_with_version(&path, "one");
    assert!(matches!(
        Reader::open(&path),
        Err(RecordingError::BadRunHeader {
            field: "schema_version",
            ..
        })
    ));
}

#[test]
fn a_file_without_run_header_or_magic_is_an_error() {
    let dir = TempDir::new("nohdr");
    let path = dir.path("plain.mcap");
    let file = std::fs::File::create(&path).expect("create");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(file)).expect("writer");
    w.finish().expect("finish");
    drop(w);
    assert!(matches!(
        Reader::open(&path),
        Err(RecordingError::MissingRunHeader { .. })
    ));
    std::fs::write(&path, b"not an mcap file at all").expect("write");
    let err = Reader::open(&path).expect_err("bad magic");
    assert!(matches!(err, RecordingError::NotMcap { .. }), "{err:?}");
    let missing = dir.path("missing.mcap");
    assert!(matches!(
        Reader::open(&missing),
        Err(RecordingError::Io { action: "open", .. })
    ));
}

#[test]
fn filters_select_topics_and_time_ranges() {
    let dir = TempDir::new("filter");
    let path = dir.path("s.mcap");
    let spec = SyntheticSpec::default();
    write_synthetic(&path, &spec).expect("write");
    let (all, _, _) = Reader::open(&path).expect("open").read_all().expect("read");
    let filter =
        ReadFilter::topics(&[topic::BODIES, topic::MPC_PLAN]).between(200_000_000, 400_000_000);
    let (some, _, survival) = Reader::open_filtered(&path, filter)
        .expect("open")
        .read_all()
        .expect("read");
    let expected: Vec<_> = all
        .iter()
        .filter(|m| {
            (m.channel.topic == topic::BODIES || m.channel.topic == topic::MPC_PLAN)
                && (200_000_000..=400_000_000).contains(&m.log_time_ns)
        })
        .cloned()
        .collect();
    // Steps 10..=20 of bodies (11) and plans at steps 10, 15, 20 (3).
    assert_eq!(expected.len(), 14);
    assert_eq!(some, expected);
    assert_eq!(
        survival.messages as usize,
        all.len(),
        "survival counts every message, before filtering"
    );
}

#[test]
fn same_spec_gives_byte_identical_files() {
    let dir = TempDir::new("determinism");
    let spec = SyntheticSpec::default();
    write_synthetic(dir.path("a.mcap"), &spec).expect("write a");
    write_synthetic(dir.path("b.mcap"), &spec).expect("write b");
    let a = std::fs::read(dir.path("a.mcap")).expect("a");
    let b = std::fs::read(dir.path("b.mcap")).expect("b");
    assert_eq!(a, b);
    let other = SyntheticSpec { seed: 8, ..spec };
    write_synthetic(dir.path("c.mcap"), &other).expect("write c");
    assert_ne!(a, std::fs::read(dir.path("c.mcap")).expect("c"));
}

#[test]
fn repeated_flushes_and_empty_recordings_are_fine() {
    let dir = TempDir::new("flushes");
    let path = dir.path("f.mcap");
    let mut rec = Recorder::create(&path, header()).expect("create");
    rec.flush().expect("flush with nothing open");
    rec.log_event(0, &Event::reset(&[0])).expect("event");
    rec.flush().expect("flush");
    rec.flush().expect("flush again");
    let summary = rec.finish().expect("finish");
    // Names (2) + event (1).
    assert_eq!(summary.messages_per_topic.values().sum::<u64>(), 3);
    let (messages, _, survival) = Reader::open(&path).expect("open").read_all().expect("read");
    assert_eq!(messages.len(), 3);
    assert!(survival.complete);
    let empty = dir.path("empty.mcap");
    Recorder::create(&empty, RunHeader::default())
        .expect("create")
        .finish()
        .expect("finish");
    let (messages, run, survival) = Reader::open(&empty)
        .expect("open")
        .read_all()
        .expect("read");
    assert!(messages.is_empty() && survival.complete && survival.time_range_ns.is_none());
    assert_eq!(run.num_envs, 0);
}
