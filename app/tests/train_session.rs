//! `mpcrl gui <task> --train`: the session core owning a PPO trainer.
//!
//! Checked against independent references: the trainer's own env (its term table, through the
//! frames it builds), a real MCAP file read back with `mpcrl_recordings::Reader`, the run
//! directory `mpcrl train` writes (same files, bit-identical checkpoint for the same config),
//! and the env-step counter of the trainer's `ManagerEnv`.
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use eframe::egui;
use egui_kittest::Harness;
use mpcrl_app::gui::{Command as UiCommand, SessionLink, WorkbenchApp};
use mpcrl_app::session::{
    EventKind, Session, SessionCommand, SessionHandle, TrainObserver, TrainSetup, TrainTaskEnv,
    resolve_train_config,
};
use mpcrl_learn::env::manager_env::ManagerEnv;
use mpcrl_learn::env::train::{self, IterationReport, TrainSummary};
use mpcrl_recordings::{Event, Payload, Reader, Recorder, RunHeader};

const TASK: &str = "MPC-Guided-Locomotion-Biped";

fn tmp_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

/// Two envs, four steps per rollout: an iteration is 8 env steps.
fn small_overrides(iterations: u32) -> Vec<String> {
    [
        "--agent.num-steps-per-env",
        "4",
        "--agent.max-iterations",
        &iterations.to_string(),
        "--agent.algorithm.num-mini-batches",
        "1",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// Writes what the trainer reports into `recording.mcap` with the recordings crate's own
/// writer (the CLI's recorder lives in the binary; its wiring is checked by the CLI test below).
struct TestRecorder {
    rec: Option<Recorder>,
    dt_ns: u64,
}

impl TrainObserver for TestRecorder {
    fn on_iteration(&mut self, r: &IterationReport<'_>, env: &mut ManagerEnv) {
        if let Some(rec) = self.rec.as_mut() {
            let m = mpcrl_recordings::IterationMetrics {
                iteration: u64::from(r.iteration),
                env_steps: r.metrics.total_env_steps,
                ..Default::default()
            };
            rec.log_iteration(env.global_step() * self.dt_ns, &m)
                .expect("log iteration");
        }
    }
    fn on_event(&mut self, global_step: u64, event: &Event) {
        if let Some(rec) = self.rec.as_mut() {
            rec.log_event(global_step * self.dt_ns, event)
                .expect("log event");
        }
    }
    fn on_finish(&mut self, _summary: Result<&TrainSummary, &str>) {
        if let Some(rec) = self.rec.take() {
            rec.finish().expect("finish recording");
        }
    }
}

fn start(name: &str, iterations: u32) -> (TrainTaskEnv, PathBuf) {
    let runs = tmp_dir(name);
    let cfg = resolve_train_config(TASK, Some(2), Some(3), None, &small_overrides(iterations))
        .expect("config");
    let env = ManagerEnv::new(&cfg).expect("env");
    let run_dir = train::new_run_dir(&cfg, &runs).expect("run dir");
    let header = RunHeader {
        task: cfg.task.clone(),
        num_envs: 2,
        dt_secs: 0.02,
        term_names: env.reward_terms().names.clone(),
        term_weights: env.reward_terms().weights.clone(),
        ..RunHeader::default()
    };
    let rec = Recorder::create(run_dir.join("recording.mcap"), header).expect("recorder");
    let setup = TrainSetup {
        cfg,
        env,
        runs_dir: runs,
        run_dir: run_dir.clone(),
        observer: Box::new(TestRecorder {
            rec: Some(rec),
            dt_ns: 20_000_000,
        }),
    };
    (TrainTaskEnv::start(setup).expect("trainer starts"), run_dir)
}

#[test]
fn a_training_session_completes_an_iteration_and_the_curves_panel_gains_a_point() {
    let (env, run_dir) = start("train_curves", 3);
    let session = Session::new(Box::new(env), 3);
    let mut app = WorkbenchApp::new(SessionLink::Inline(Box::new(session)));
    app.show_viewport = false;
    let mut h = Harness::builder()
        .with_size(egui::Vec2::new(1400.0, 900.0))
        .build_ui_state(|ui, app: &mut WorkbenchApp| app.show(ui, None), app);
    h.run_steps(2);
    assert_eq!(
        h.state().curves.training_points(),
        0,
        "paused: no iteration yet"
    );
    h.state_mut().execute(UiCommand::TogglePause);
    // One UI frame = one env step inline; an iteration is 4 steps (+ the update).
    let mut frames = 0;
    while h.state().curves.training_points() == 0 && frames < 40 {
        h.run_steps(1);
        frames += 1;
    }
    assert_eq!(
        h.state().curves.training_points(),
        1,
        "one iteration after {frames} UI frames"
    );
    let frame = h.state().frame.clone();
    let t = frame.training.as_ref().expect("training view");
    assert_eq!(t.iteration, 1);
    assert_eq!(t.total_env_steps, 8, "2 envs × 4 steps");
    assert_eq!(frame.trainer_global_step, Some(4));
    // The curve of a reward term is the iteration's Episode_Reward/<term>, as metrics.csv has it.
    let term = frame.term_names.first().expect("a term").clone();
    let pts = h.state().curves.training_curve(&term);
    let from_metrics = t.history[0]
        .terms
        .iter()
        .find(|(n, _)| *n == term)
        .map(|(_, v)| *v);
    assert_eq!(pts.first().map(|p| p[1]), from_metrics);
    let csv = std::fs::read_to_string(run_dir.join("metrics.csv")).expect("metrics.csv");
    assert_eq!(csv.lines().count(), 2, "header + one iteration row:\n{csv}");
}

#[test]
fn a_weight_edit_reaches_the_trainer_env_and_is_an_event_in_the_recording() {
    let (env, run_dir) = start("train_edit", 1);
    let mut session = Session::new(Box::new(env), 3);
    let path = "env.rewards.mpc_com.weight";
    let before = session.param(path).expect("mpc_com weight");
    let term = session
        .frame()
        .term_names
        .iter()
        .position(|n| n == "mpc_com")
        .expect("mpc_com term");
    let new = before * 0.5 + 0.25;
    // Two steps in, then the edit at the boundary.
    for _ in 0..2 {
        session.submit(SessionCommand::StepOnce);
        assert!(session.tick());
    }
    session.submit(SessionCommand::Reset);
    session.apply_pending();
    let refused = session.frame().last_error.unwrap_or_default();
    assert!(
        refused.contains("reset is not available while training"),
        "{refused}"
    );
    assert!(
        session
            .events()
            .iter()
            .all(|e| !matches!(e.kind, EventKind::Reset { .. }))
    );
    session.submit(SessionCommand::EditParam {
        path: path.into(),
        value: new,
    });
    session.apply_pending();
    let frame = session.frame();
    assert!(
        frame
            .last_error
            .as_deref()
            .unwrap_or_default()
            .contains("reset"),
        "only the reset error"
    );
    assert_eq!(session.param(path), Some(new));
    // term_weights come from the trainer's own env (its term table).
    assert_eq!(
        frame.term_weights[term], new as f32,
        "the trainer's env weight"
    );
    // Finish the run: two more steps complete the iteration, then the trainer ends.
    let mut steps = 2;
    while session
        .frame()
        .training
        .as_ref()
        .is_some_and(|t| t.state.is_running())
    {
        session.submit(SessionCommand::StepOnce);
        assert!(session.tick(), "a step while training runs");
        steps += 1;
        assert!(steps <= 4, "one iteration is 4 steps");
    }
    assert_eq!(steps, 4);
    session.submit(SessionCommand::StepOnce);
    assert!(!session.tick(), "no step once the run has ended");
    let t = session.frame().training.clone().expect("training view");
    assert!(!t.state.is_running(), "{:?}", t.state);
    drop(session);
    let file = run_dir.join("recording.mcap");
    let (messages, _, _) = Reader::open(&file).expect("open").read_all().expect("read");
    let edits: Vec<(u64, Event)> = messages
        .iter()
        .filter_map(|m| match m.payload(&file) {
            Ok(Payload::Event(e)) if e.name == path => Some((m.log_time_ns, e)),
            _ => None,
        })
        .collect();
    assert_eq!(edits.len(), 1, "one edit event");
    let (t_ns, e) = &edits[0];
    assert_eq!(e.kind, mpcrl_recordings::EventKind::ParamEdit as i32);
    assert_eq!(e.value.parse::<f64>().ok(), Some(new));
    assert_eq!(e.previous_value.parse::<f64>().ok(), Some(before));
    assert_eq!(*t_ns, 2 * 20_000_000, "logged at env step 2");
    assert!(
        run_dir.join("model_1.pt").is_file(),
        "the run wrote its checkpoint"
    );
}

fn wait_for(handle: &SessionHandle, what: &str, ok: impl Fn(&mpcrl_app::session::Frame) -> bool) {
    let t0 = Instant::now();
    while !ok(&handle.latest()) {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn pause_stops_the_trainer_and_step_advances_exactly_one_env_step() {
    let (env, _) = start("train_pause", 50);
    let handle = SessionHandle::spawn(Session::new(Box::new(env), 3));
    // Paused from the start: the trainer waits at its first boundary.
    std::thread::sleep(Duration::from_millis(300));
    handle.send(SessionCommand::SetPaused(true)).expect("send");
    wait_for(&handle, "a frame", |f| f.trainer_global_step.is_some());
    assert_eq!(handle.latest().trainer_global_step, Some(0));
    handle.send(SessionCommand::StepOnce).expect("send");
    wait_for(&handle, "one step", |f| f.step == 1);
    assert_eq!(handle.latest().trainer_global_step, Some(1));
    // Run, then pause: the trainer's step counter stops.
    handle.send(SessionCommand::SetFreeRun(true)).expect("send");
    handle.send(SessionCommand::SetPaused(false)).expect("send");
    wait_for(&handle, "running", |f| f.step >= 10);
    handle.send(SessionCommand::SetPaused(true)).expect("send");
    wait_for(&handle, "paused", |f| f.paused);
    let g0 = handle.latest().trainer_global_step.expect("step");
    std::thread::sleep(Duration::from_millis(400));
    handle.send(SessionCommand::SelectEnv(1)).expect("send");
    wait_for(&handle, "selection", |f| f.selected_env == 1);
    let f = handle.latest();
    assert_eq!(f.trainer_global_step, Some(g0), "no env step while paused");
    assert_eq!(f.step, g0, "every session step is one trainer env step");
    handle.send(SessionCommand::StepOnce).expect("send");
    wait_for(&handle, "one more step", |f| f.step == g0 + 1);
    assert_eq!(handle.latest().trainer_global_step, Some(g0 + 1));
}

#[test]
fn bad_train_combinations_are_refused_with_a_clear_error() {
    // A checkpoint trained on another task: its config.toml names that task.
    let dir = tmp_dir("train_bad_ck");
    let other = mpcrl_learn::env::tasks::preset("Locomotion-Biped").expect("preset");
    std::fs::write(
        dir.join("config.toml"),
        mpcrl_learn::env::tasks::to_toml_string(&other).expect("toml"),
    )
    .expect("write");
    let ck = dir.join("model_5.pt");
    std::fs::write(&ck, b"not read before the task check").expect("write");
    let err = resolve_train_config(TASK, None, None, Some(&ck), &[])
        .expect_err("other task's checkpoint")
        .to_string();
    assert!(
        err.contains("Locomotion-Biped") && err.contains(TASK),
        "names both tasks: {err}"
    );
    let err = resolve_train_config("stand", None, None, None, &[])
        .expect_err("no trainer for stand")
        .to_string();
    assert!(err.contains("--train needs a learn task"), "{err}");
    let err = resolve_train_config(
        TASK,
        None,
        None,
        Some(Path::new("/nonexistent/model_1.pt")),
        &[],
    )
    .expect_err("missing checkpoint")
    .to_string();
    assert!(err.contains("/nonexistent/model_1.pt"), "{err}");
}

fn mpcrl() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mpcrl"))
}

fn only_run(runs: &Path) -> PathBuf {
    let exp = runs.join(TASK);
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&exp)
        .expect("experiment dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    assert_eq!(dirs.len(), 1, "{dirs:?}");
    dirs.remove(0)
}

#[test]
fn cli_train_without_a_window_writes_the_run_mpcrl_train_writes() {
    let gui_runs = tmp_dir("train_cli_gui");
    let cli_runs = tmp_dir("train_cli_train");
    let mut common: Vec<String> = vec![
        "--env.scene.num-envs".into(),
        "2".into(),
        "--seed".into(),
        "4".into(),
    ];
    common.extend(small_overrides(2).into_iter().skip(4));
    common.extend(["--agent.num-steps-per-env".into(), "4".into()]);
    let out = mpcrl()
        .args([
            "gui",
            TASK,
            "--train",
            "--no-window",
            "--exit-after-iterations",
            "2",
            "--runs-dir",
        ])
        .arg(&gui_runs)
        .args(&common)
        .output()
        .expect("mpcrl gui");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("env steps/s"), "{stdout}");
    let out = mpcrl()
        .args([
            "train",
            TASK,
            "--no-progress",
            "--agent.max-iterations",
            "2",
            "--runs-dir",
        ])
        .arg(&cli_runs)
        .args(&common)
        .output()
        .expect("mpcrl train");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (g, c) = (only_run(&gui_runs), only_run(&cli_runs));
    for f in ["config.toml", "metrics.csv", "model_2.pt", "recording.mcap"] {
        assert!(g.join(f).is_file(), "gui run lacks {f}");
    }
    assert!(g.join("curves").is_dir());
    assert_eq!(
        std::fs::read_to_string(g.join("config.toml")).expect("config"),
        std::fs::read_to_string(c.join("config.toml")).expect("config"),
        "same resolved config"
    );
    assert_eq!(
        std::fs::read(g.join("model_2.pt")).expect("ck"),
        std::fs::read(c.join("model_2.pt")).expect("ck"),
        "no edits, same config: the trained checkpoint is bit-identical to mpcrl train's"
    );
    let file = g.join("recording.mcap");
    let (messages, _, _) = Reader::open(&file).expect("open").read_all().expect("read");
    let iterations = messages
        .iter()
        .filter(|m| matches!(m.payload(&file), Ok(Payload::Iteration(_))))
        .count();
    assert_eq!(iterations, 2, "iteration metrics in the recording");

    let out = mpcrl()
        .args(["gui", "stand", "--train", "--no-window"])
        .output()
        .expect("mpcrl gui stand --train");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--train needs a learn task"), "{stderr}");
}
