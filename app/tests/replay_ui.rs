//! egui_kittest tests of the replay window (`mpcrl gui --replay`) on CPU, no display:
//! scrubbing the timeline slider to index k shows recorded step k (the frame's step, the
//! timeline's step label and the poses of that step); → steps one recorded step, Space plays and
//! pauses, Tab switches env in the inspector; clicking an event in the list jumps to its step;
//! a full render with the viewport is saved as an artefact.
use std::path::PathBuf;
use std::process::Command;

use eframe::egui;
use egui::accesskit::Role;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use mpcrl_app::gui::replay_view::ReplayApp;
use mpcrl_app::replay::Replay;

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("mpcrl-replay-ui-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// A 20-step, 2-env recording of the MPC-guided biped by the real `mpcrl record`.
fn recorded() -> PathBuf {
    static FILE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    FILE.get_or_init(record).clone()
}

fn record() -> PathBuf {
    let file = dir().join("run.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args(["record", "MPC-Guided-Locomotion-Biped", "--seed", "5"])
        .args(["--steps", "20", "-o"])
        .arg(&file)
        .args(["--env.scene.num-envs", "2"])
        .output()
        .expect("run mpcrl record");
    assert!(
        out.status.success(),
        "mpcrl record failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    file
}

fn harness(file: &std::path::Path, viewport: bool) -> Harness<'static, ReplayApp> {
    let mut app = ReplayApp::open(file).expect("replay");
    app.show_viewport = viewport;
    Harness::builder()
        .with_size(egui::Vec2::new(1400.0, 900.0))
        .build_ui_state(|ui, app: &mut ReplayApp| app.show(ui, None), app)
}

fn step_label(step: u64) -> String {
    format!("step {step}  t = ")
}

#[test]
fn scrubbing_to_index_k_shows_recorded_step_k() {
    let file = recorded();
    let replay = Replay::open(&file).expect("replay");
    let mut h = harness(&file, false);
    h.run_steps(2);
    assert_eq!(h.state().frame.step, 1, "opens at the first recorded step");
    h.get_by_label_contains(&step_label(1));

    let k = 13usize;
    h.get_by_role_and_label(Role::Slider, "timeline")
        .set_value_accesskit(k as f64);
    h.run_steps(3);
    let step = replay.step_number(k).expect("step");
    assert_eq!(h.state().index, k);
    assert_eq!(h.state().frame.step, step);
    h.get_by_label_contains(&step_label(step));
    let expected = replay.frame_at(k, 0).expect("frame");
    assert_eq!(h.state().frame.body_poses, expected.body_poses);

    // → steps one recorded step; Space plays and pauses.
    h.key_press(egui::Key::ArrowRight);
    h.run_steps(2);
    assert_eq!(h.state().frame.step, step + 1);
    h.get_by_label_contains(&step_label(step + 1));
    h.key_press(egui::Key::Space);
    h.run_steps(1);
    assert!(h.state().playing);
    h.key_press(egui::Key::Space);
    h.run_steps(1);
    assert!(!h.state().playing);

    // Tab selects the next env: the inspector and the frame follow.
    h.get_by_label_contains("env 0 of 2");
    h.key_press(egui::Key::Tab);
    h.run_steps(2);
    assert_eq!(h.state().frame.selected_env, 1);
    h.get_by_label_contains("env 1 of 2");
    // The MPC-guided task has landmarks: the inspector lists them for the replayed plan.
    assert!(!h.state().frame.plan.landmarks.is_empty());
    h.get_by_label("L0");
}

#[test]
fn clicking_an_event_jumps_to_its_step() {
    use mpcrl_recordings::synthetic::{SyntheticSpec, write_synthetic};
    let file = dir().join("synthetic.mcap");
    write_synthetic(&file, &SyntheticSpec::default()).expect("synthetic");
    let mut h = harness(&file, false);
    h.run_steps(2);
    h.get_by_label_contains("edit reward.mpc_com.weight 1.0 -> 0.75")
        .click();
    h.run_steps(3);
    assert_eq!(h.state().frame.step, 45);
    h.get_by_label_contains(&step_label(45));
    // The synthetic config is not a task: the window says the replay is degraded.
    h.get_by_label("degraded");
}

#[test]
fn replay_window_renders_with_the_viewport() {
    let file = recorded();
    let mut h = Harness::builder()
        .with_size(egui::Vec2::new(1280.0, 800.0))
        .wgpu()
        .build_ui_state(
            |ui, app: &mut ReplayApp| app.show(ui, None),
            ReplayApp::open(&file).expect("replay"),
        );
    // A step after the second MPC solve, so the plan overlays are in the artefact.
    h.state_mut().seek(12);
    h.run_steps(3);
    assert!(!h.state().frame.plan.com_path_m.is_empty());
    match h.render() {
        Ok(image) => {
            let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("replay_ui.png");
            image.save(&out).expect("save artefact");
            let colours: std::collections::HashSet<[u8; 4]> = image.pixels().map(|p| p.0).collect();
            assert!(
                colours.len() > 50,
                "a drawn window ({} colours)",
                colours.len()
            );
        }
        Err(e) if std::env::var("MPCRL_REQUIRE_PYTHON_CHECKS").as_deref() != Ok("1") => {
            eprintln!("skipping the render: {e}");
        }
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn playback_advances_by_recorded_time_also_when_every_kth_step_is_held() {
    use mpcrl_app::replay::ReplayOptions;
    use mpcrl_recordings::synthetic::{SyntheticSpec, write_synthetic};
    let file = dir().join("synthetic-play.mcap");
    write_synthetic(&file, &SyntheticSpec::default()).expect("synthetic");
    // All 120 steps held, 20 ms each: 0.1 s of wall time at 1x = 5 steps.
    let mut app = ReplayApp::open(&file).expect("replay");
    app.execute(mpcrl_app::gui::Command::TogglePause);
    assert!(app.playing);
    app.advance_by(0.1 + 1e-9);
    assert_eq!(app.index, 5);
    app.execute(mpcrl_app::gui::Command::SpeedUp);
    assert_eq!(app.speed, 2.0);
    app.advance_by(0.05 + 1e-9);
    assert_eq!(app.index, 10, "2x: 0.05 s = 5 steps");
    // Every 4th step held (max_steps 50): 80 ms per held step.
    let small = Replay::open_with(&file, &ReplayOptions { max_steps: 50 }).expect("replay");
    let mut app = ReplayApp::new(small).expect("app");
    app.execute(mpcrl_app::gui::Command::TogglePause);
    app.advance_by(0.1);
    assert_eq!(app.index, 1, "0.1 s reaches the held step at 80 ms");
    app.advance_by(0.06 + 1e-9);
    assert_eq!(app.index, 2, "the 20 ms left over carry: 160 ms");
    // At the end playback stops.
    app.advance_by(100.0);
    assert_eq!(app.index, app.replay.len() - 1);
    assert!(!app.playing);
}
