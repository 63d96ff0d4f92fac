//! Replay of a recording made by the real `mpcrl record`:
//! - the frame at every step has exactly the body poses the MCAP holds at that step, read
//!   independently with `mpcrl_recordings::Reader`;
//! - at an MPC solve step the replayed frame's plan (CoM path, landmarks, planned forces) equals
//!   the live env's frame (`write_learn_frame` on the same seeded env stepped to that step), and
//!   a render of the replayed frame equals the render of the live frame within the golden-PNG
//!   pixel tolerance;
//! - `mpcrl render run.mcap` writes one PNG per `--every` recorded steps at `--size`;
//! - a non-MCAP file gives an error naming it; a truncated file replays its complete prefix.
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, OnceLock};

use mpcrl_app::render::{Renderer, ViewOptions, overview_camera, scene_from_frame};
use mpcrl_app::replay::{Replay, ReplayError};
use mpcrl_app::session::{Frame, visuals_of, write_learn_frame};
use mpcrl_learn::env::manager_env::{ManagerEnv, robot_model};
use mpcrl_learn::rl::vec_env::VecEnv;
use mpcrl_recordings::{Payload, Reader, schema::topic};

const STEPS: u64 = 12;
const ENVS: usize = 2;
const SEED: u64 = 3;
/// The golden-PNG tolerance of `tests/render_scene.rs`.
const CHANNEL_TOLERANCE: u8 = 12;
const MAX_DIFFERENT_FRACTION: f64 = 0.002;

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("mpcrl-replay-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// One recording per test process, made by the real binary.
fn recording() -> &'static Path {
    static FILE: OnceLock<PathBuf> = OnceLock::new();
    FILE.get_or_init(|| {
        let file = dir().join("run.mcap");
        let out = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
            .args(["record", "MPC-Guided-Locomotion-Biped", "--seed"])
            .arg(SEED.to_string())
            .args(["--steps", &STEPS.to_string(), "-o"])
            .arg(&file)
            .args(["--env.scene.num-envs", &ENVS.to_string()])
            .output()
            .expect("run mpcrl record");
        assert!(
            out.status.success(),
            "mpcrl record failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        file
    })
}

fn renderer_or_skip() -> Option<Renderer> {
    match Renderer::headless() {
        Ok(r) => Some(r),
        Err(e) if std::env::var("MPCRL_REQUIRE_PYTHON_CHECKS").as_deref() != Ok("1") => {
            eprintln!("skipping the render comparison: {e}");
            None
        }
        Err(e) => panic!("{e}"),
    }
}

/// One `/sim/bodies` message: log time, positions, orientations.
type BodyMessage = (u64, Vec<f32>, Vec<f32>);

/// `/sim/bodies` and the steps with an `/mpc/plan`, read straight from the file.
fn recorded_bodies(file: &Path) -> (Vec<BodyMessage>, Vec<u64>) {
    let mut bodies = Vec::new();
    let mut plan_times = Vec::new();
    let mut reader = Reader::open(file).expect("open");
    while let Some(m) = reader.next_message().expect("message") {
        match m.payload(file).expect("decode") {
            Payload::Bodies(b) => bodies.push((m.log_time_ns, b.position_m, b.orientation_xyzw)),
            Payload::MpcPlans(_) => plan_times.push(m.log_time_ns),
            _ => {}
        }
    }
    (bodies, plan_times)
}

#[test]
fn replayed_frames_hold_exactly_the_recorded_body_poses() {
    let file = recording();
    let replay = Replay::open(file).expect("replay");
    assert!(replay.warnings().iter().all(|w| !w.contains("spheres")));
    let (bodies, _) = recorded_bodies(file);
    assert_eq!(bodies.len(), STEPS as usize);
    assert_eq!(replay.len(), STEPS as usize);
    let cfg = replay.config().expect("config stored in the recording");
    let model = robot_model(cfg.env.scene.robot).expect("model");
    let (visuals, visual_body) = visuals_of(&model);
    let nb = model.bodies.len();
    for (index, (t_ns, pos, rot)) in bodies.iter().enumerate() {
        let frame = replay.frame_at(index, 1).expect("frame");
        // Steps are numbered from 1; log time = step · 20 ms.
        assert_eq!(frame.step, index as u64 + 1);
        assert_eq!(*t_ns, frame.step * 20_000_000);
        assert_eq!(frame.num_envs, ENVS as u32);
        assert_eq!(frame.selected_env, 1);
        assert_eq!(frame.bodies.len(), visuals.len());
        assert_eq!(frame.body_poses.len(), ENVS * visuals.len());
        for env in 0..ENVS {
            for (v, &b) in visual_body.iter().enumerate() {
                let i = env * nb + b;
                let got = frame.body_poses[env * visuals.len() + v];
                assert_eq!(got.translation_m.to_array(), pos[i * 3..i * 3 + 3]);
                let q = glam::Quat::from_slice(&rot[i * 4..i * 4 + 4]).normalize();
                assert_eq!(got.rotation, q, "step {}, env {env}, body {b}", frame.step);
            }
        }
    }
    // Cost of one scrub (informational; speed targets live in benchmarks, not tests).
    let started = std::time::Instant::now();
    for index in 0..replay.len() {
        std::hint::black_box(replay.frame_at(index, 1).expect("frame"));
    }
    eprintln!(
        "frame_at: {:.1} us per frame ({} envs)",
        started.elapsed().as_secs_f64() * 1e6 / replay.len() as f64,
        ENVS
    );
    assert!(matches!(
        replay.frame_at(STEPS as usize, 0),
        Err(ReplayError::NoSuchStep { .. })
    ));
}

fn image_difference(a: &image::RgbaImage, b: &image::RgbaImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    let differ = a
        .pixels()
        .zip(b.pixels())
        .filter(|(p, q)| {
            p.0.iter()
                .zip(q.0.iter())
                .any(|(x, y)| x.abs_diff(*y) > CHANNEL_TOLERANCE)
        })
        .count();
    differ as f64 / f64::from(a.width() * a.height())
}

/// The frame the live session draws for env `selected` of `env` (as `mpcrl gui` does).
fn live_frame(
    env: &ManagerEnv,
    visuals: &Arc<Vec<mpcrl_app::session::BodyVisual>>,
    visual_body: &[usize],
    selected: u32,
) -> Frame {
    let cfg = env.config();
    let mut live = Frame {
        env_name: cfg.task.clone(),
        num_envs: ENVS as u32,
        selected_env: selected,
        bodies: visuals.clone(),
        ..Frame::default()
    };
    write_learn_frame(
        env,
        cfg.env.mpc.landmark_mode,
        visual_body,
        selected,
        &mut live,
    );
    live
}

#[test]
fn replayed_solve_step_matches_the_live_frame_and_renders_the_same() {
    let file = recording();
    let replay = Replay::open(file).expect("replay");
    let (_, plan_times) = recorded_bodies(file);
    // The last solve step of the run (the MPC runs every 5 policy steps).
    let solve_step = plan_times.last().copied().expect("a plan") / 20_000_000;
    assert!(
        solve_step > 1,
        "a solve after the first, so histories hold several plans"
    );
    let cfg = replay.config().expect("config").clone();
    let mut env = ManagerEnv::new(&cfg).expect("env");
    env.reset_all(cfg.agent.seed);
    let zeros = vec![0.0f32; env.spec().num_envs * env.spec().action_dim];
    for _ in 0..solve_step {
        env.step(&zeros);
    }
    let (visuals, visual_body) = visuals_of(env.model());
    let selected = 1;
    let mut live = live_frame(&env, &Arc::new(visuals), &visual_body, selected);
    let index = replay.index_of_step(solve_step);
    let replayed = replay.frame_at(index, selected).expect("frame");
    assert_eq!(replayed.step, solve_step);
    assert_eq!(replayed.body_poses, live.body_poses);
    assert_eq!(replayed.term_raw, live.term_raw);
    assert_eq!(replayed.term_weights, live.term_weights);
    assert!(!live.plan.com_path_m.is_empty(), "the live env has a plan");
    assert_eq!(replayed.plan.com_path_m, live.plan.com_path_m);
    assert_eq!(replayed.plan.landmarks, live.plan.landmarks);
    assert_eq!(replayed.landmark_rewards, live.landmark_rewards);
    assert_eq!(
        replayed.plan.planned_forces_n.len(),
        live.plan.planned_forces_n.len()
    );
    for ((pa, fa), (pb, fb)) in replayed
        .plan
        .planned_forces_n
        .iter()
        .zip(&live.plan.planned_forces_n)
    {
        assert_eq!(fa, fb, "planned force");
        assert!((*pa - *pb).length() < 1e-4, "foot site {pa} vs sensor {pb}");
    }
    let solver = replayed.solver.as_ref().expect("solver view");
    let live_solver = live.solver.as_ref().expect("live solver");
    assert_eq!(solver.status, live_solver.status);
    assert_eq!(solver.iterations, live_solver.iterations);

    let Some(mut renderer) = renderer_or_skip() else {
        return;
    };
    // Footholds and measured forces are not in schema-1.0 recordings (see app/README.md).
    live.plan.footholds_m.clear();
    live.plan.measured_forces_n.clear();
    let options = ViewOptions::default();
    let camera = overview_camera(ENVS as u32, options.env_spacing_m);
    let mut draw = |f: &Frame| {
        renderer
            .render(&scene_from_frame(f, &camera, &options), 320, 240)
            .expect("render");
        renderer.read_back().expect("read back")
    };
    let a = draw(&replayed);
    let b = draw(&live);
    let diff = image_difference(&a, &b);
    eprintln!(
        "replayed vs live render: {:.4} % of the pixels differ",
        diff * 100.0
    );
    assert!(
        diff <= MAX_DIFFERENT_FRACTION,
        "{:.3} % of the pixels differ",
        diff * 100.0
    );
    // The overlays are drawn: without them the image changes.
    let bare = ViewOptions {
        overlays: false,
        ..options
    };
    renderer
        .render(&scene_from_frame(&replayed, &camera, &bare), 320, 240)
        .expect("render");
    let c = renderer.read_back().expect("read back");
    assert!(image_difference(&a, &c) > 0.0, "overlays visible");
}

/// The biped MPC preset rewards in time-aligned mode, whose landmarks read older plans, the
/// plans solved when the envs were initialised among them: at every recorded step the replay's
/// rebuilt landmarks equal the live env's.
#[test]
fn replayed_landmarks_match_the_live_env_at_every_step() {
    use mpcrl_learn::env::config::LandmarkMode;
    let file = recording();
    let replay = Replay::open(file).expect("replay");
    let cfg = replay.config().expect("config").clone();
    assert_eq!(cfg.env.mpc.landmark_mode, LandmarkMode::TimeAligned);
    let mut env = ManagerEnv::new(&cfg).expect("env");
    env.reset_all(cfg.agent.seed);
    let zeros = vec![0.0f32; env.spec().num_envs * env.spec().action_dim];
    let (visuals, visual_body) = visuals_of(env.model());
    let visuals = Arc::new(visuals);
    let mut compared = 0;
    for step in 1..=STEPS {
        env.step(&zeros);
        for selected in 0..ENVS as u32 {
            let live = live_frame(&env, &visuals, &visual_body, selected);
            let replayed = replay
                .frame_at(replay.index_of_step(step), selected)
                .expect("frame");
            assert_eq!(replayed.step, step);
            assert!(
                !live.plan.landmarks.is_empty(),
                "step {step}: the live env has landmarks"
            );
            // Positions, stages and weights; the error and reward need the CoM at this step,
            // which the recording has only at solves (compared in the test above).
            let key = |f: &Frame| {
                f.plan
                    .landmarks
                    .iter()
                    .map(|l| (l.stage, l.position_m, l.weight))
                    .collect::<Vec<_>>()
            };
            assert_eq!(key(&replayed), key(&live), "step {step}, env {selected}");
            compared += 1;
        }
    }
    assert_eq!(compared, STEPS as usize * ENVS);
}

#[test]
fn render_cli_writes_one_png_per_every_k_steps() {
    let file = recording();
    let out = dir().join("frames");
    let run = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .arg("render")
        .arg(file)
        .arg("--out")
        .arg(&out)
        .args(["--every", "5", "--env", "1", "--size", "160x120"])
        .output()
        .expect("run mpcrl render");
    assert!(
        run.status.success(),
        "mpcrl render run.mcap failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    // Indices 0, 5, 10 of 12 recorded steps.
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .expect("frames dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    );
    let first = image::open(out.join("frame_00000.png"))
        .expect("png")
        .to_rgba8();
    let last = image::open(out.join("frame_00002.png"))
        .expect("png")
        .to_rgba8();
    assert_eq!(first.dimensions(), (160, 120));
    assert_ne!(
        first, last,
        "different recorded steps give different images"
    );
}

#[test]
fn non_mcap_and_truncated_files() {
    let d = dir();
    let bad = d.join("not-a-recording.mcap");
    std::fs::write(&bad, b"this is not an MCAP file at all").expect("write");
    let err = Replay::open(&bad).expect_err("garbage is refused");
    assert!(err.to_string().contains("not-a-recording.mcap"), "{err}");
    let run = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .arg("render")
        .arg(&bad)
        .arg("--out")
        .arg(d.join("bad-frames"))
        .output()
        .expect("run mpcrl render");
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("not-a-recording.mcap"), "{stderr}");
    let missing = Replay::open(d.join("missing.mcap")).expect_err("missing file");
    assert!(missing.to_string().contains("missing.mcap"), "{missing}");
}

#[test]
fn synthetic_recording_replays_degraded_and_truncated_copies_replay_a_prefix() {
    use mpcrl_recordings::synthetic::{SyntheticSpec, body_poses, write_synthetic};
    let d = dir();
    let spec = SyntheticSpec::default();
    let file = d.join("synthetic.mcap");
    write_synthetic(&file, &spec).expect("synthetic");
    let full = Replay::open(&file).expect("replay");
    // Not a task config: bodies are spheres, and the replay says so.
    assert!(
        full.warnings().iter().any(|w| w.contains("spheres")),
        "{:?}",
        full.warnings()
    );
    assert_eq!(full.len(), spec.steps as usize);
    // Synthetic step s is logged at s · dt, starting at 0.
    for index in [0usize, 37, 119] {
        let frame = full.frame_at(index, 0).expect("frame");
        assert_eq!(frame.step, index as u64);
        let (pos, quat) = body_poses(&spec, index as u64);
        assert_eq!(frame.body_poses.len(), pos.len() / 3);
        for (i, p) in frame.body_poses.iter().enumerate() {
            assert_eq!(p.translation_m.to_array(), pos[i * 3..i * 3 + 3]);
            let q = glam::Quat::from_slice(&quat[i * 4..i * 4 + 4]).normalize();
            assert_eq!(p.rotation, q);
        }
        // Recorded landmark rewards are used as they are.
        assert_eq!(frame.landmarks_per_env, spec.num_landmarks);
        assert_eq!(
            frame.landmark_rewards.len(),
            (spec.num_envs * spec.num_landmarks) as usize
        );
    }
    // The events of the synthetic run, at their steps.
    let events: Vec<(u64, String)> = full
        .events()
        .iter()
        .map(|e| (e.step, e.text.clone()))
        .collect();
    assert!(
        events.contains(&(45, "edit reward.mpc_com.weight 1.0 -> 0.75".to_string())),
        "{events:?}"
    );
    assert!(
        events
            .iter()
            .any(|(s, t)| *s == 30 && t.starts_with("push env 3"))
    );
    assert!(
        events
            .iter()
            .any(|(s, t)| *s == 100 && t.starts_with("NaN in mpc.admm"))
    );

    // A cut copy replays a prefix of the full recording, with a warning.
    let bytes = std::fs::read(&file).expect("read");
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).expect("write");
    let truncated = Replay::open(&cut).expect("a truncated file replays");
    assert!(truncated.survival().truncated);
    assert!(truncated.warnings().iter().any(|w| w.contains("truncated")));
    assert!(!truncated.is_empty() && truncated.len() < full.len());
    for i in 0..truncated.len() {
        assert_eq!(
            truncated.frame_at(i, 0).expect("frame").body_poses,
            full.frame_at(i, 0).expect("frame").body_poses
        );
    }
    // Cut before the first chunk: nothing to replay, and the error names the file and topic.
    std::fs::write(&cut, &bytes[..bytes.len().min(600)]).expect("write");
    match Replay::open(&cut) {
        Err(e @ ReplayError::NoBodies { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains("cut.mcap") && text.contains(topic::BODIES),
                "{text}"
            );
        }
        Err(e @ ReplayError::Read { .. }) => assert!(e.to_string().contains("cut.mcap"), "{e}"),
        other => panic!("expected an error, got {other:?}"),
    }
}

#[test]
fn long_recordings_hold_every_kth_step_with_the_plans_they_need() {
    use mpcrl_app::replay::ReplayOptions;
    use mpcrl_recordings::synthetic::{SyntheticSpec, write_synthetic};
    let file = dir().join("synthetic-decimated.mcap");
    let spec = SyntheticSpec::default();
    write_synthetic(&file, &spec).expect("synthetic");
    let full = Replay::open(&file).expect("replay");
    let small = Replay::open_with(&file, &ReplayOptions { max_steps: 50 }).expect("replay");
    // 120 steps, cap 50: at 51 held the stride doubles to 2 (26 held), at 101 steps to 4.
    let held: Vec<u64> = small.steps().iter().map(|s| s.step).collect();
    let expected: Vec<u64> = (0..spec.steps).step_by(4).collect();
    assert_eq!(held, expected);
    assert_eq!(small.recorded_steps(), spec.steps);
    assert!(small.warnings().iter().any(|w| w.contains("every 4th")));
    // Every held step's frame (poses, terms, landmark rewards, plan) equals the full replay's.
    for (i, &step) in held.iter().enumerate() {
        let a = comparable(small.frame_at(i, 2).expect("frame"));
        let b = comparable(full.frame_at(full.index_of_step(step), 2).expect("frame"));
        assert_eq!(a, b, "step {step}");
    }
    // The same on the real biped recording (plans rebuilt through PlanHistory).
    let biped_full = Replay::open(recording()).expect("replay");
    let biped = Replay::open_with(recording(), &ReplayOptions { max_steps: 4 }).expect("replay");
    assert!(biped.len() <= 4 && biped.len() >= 2);
    for (i, s) in biped.steps().iter().enumerate() {
        let a = comparable(biped.frame_at(i, 1).expect("frame"));
        let b = comparable(
            biped_full
                .frame_at(biped_full.index_of_step(s.step), 1)
                .expect("frame"),
        );
        assert_eq!(a, b, "step {}", s.step);
    }
}

/// The frame with the unrecorded solve time (NaN, which never equals itself) set to 0.
fn comparable(mut f: Frame) -> Frame {
    if let Some(s) = f.solver.as_mut() {
        assert!(s.solve_time_secs.is_nan(), "solve times are not recorded");
        s.solve_time_secs = 0.0;
    }
    f
}

#[test]
fn a_recording_with_only_bodies_replays_the_real_robot_without_overlays() {
    use mpcrl_recordings::{Recorder, RunHeader};
    // The biped run's header (config, names) with nothing but three steps of its body poses.
    let full = Replay::open(recording()).expect("replay");
    let run = full.run().clone();
    let file = dir().join("bodies-only.mcap");
    let header = RunHeader {
        task: run.task.clone(),
        config_toml: run.config_toml.clone(),
        seeds: run.seeds.clone(),
        num_envs: run.num_envs,
        dt_secs: run.dt_secs,
        body_names: full.body_names().to_vec(),
        ..RunHeader::default()
    };
    let mut rec = Recorder::create(&file, header).expect("create");
    for s in full.steps().iter().take(3) {
        rec.log_bodies(s.log_time_ns, &s.position_m, &s.orientation_xyzw)
            .expect("bodies");
    }
    rec.finish().expect("finish");
    let bare = Replay::open(&file).expect("a degraded replay, not an error");
    let warnings = bare.warnings().join("\n");
    assert!(warnings.contains(topic::MPC_PLAN), "{warnings}");
    assert!(warnings.contains(topic::REWARD_TERMS), "{warnings}");
    assert!(!warnings.contains("spheres"), "{warnings}");
    let a = bare.frame_at(2, 1).expect("frame");
    let b = full.frame_at(2, 1).expect("frame");
    assert_eq!(a.bodies, b.bodies, "the same robot geometry");
    assert_eq!(a.body_poses, b.body_poses);
    assert!(a.plan.com_path_m.is_empty() && a.solver.is_none() && a.term_raw.is_empty());
    assert!(a.landmark_rewards.is_empty());
}
