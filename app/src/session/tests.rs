//! Session behaviour: boundaries, pause/step, parameter classes, determinism, the thread.

use std::time::{Duration, Instant};

use glam::Vec3;

use super::*;

fn quiet_env(num_envs: u32) -> Box<dyn SessionEnv> {
    Box::new(StandEnv::new(
        StandConfig {
            num_envs,
            perturbation_std_mps2: 0.0,
            ..StandConfig::default()
        },
        7,
    ))
}

fn lean(session: &Session, env: u32) -> glam::Vec2 {
    // Read the lean back from the published pose: the pelvis sits over the feet, tilted by the lean.
    let frame = session.frame();
    let pelvis_index = frame
        .bodies
        .iter()
        .position(|b| b.name == "pelvis")
        .expect("pelvis");
    let poses = frame.env_poses(env);
    let pelvis = poses[pelvis_index].translation_m;
    // Pelvis offset is (0, 0, 0.93) in the base frame; tilt by atan(|lean|/h) about the feet.
    let h = 1.0f32;
    let horizontal = glam::Vec2::new(pelvis.x, pelvis.y);
    let sin_t = horizontal.length() / 0.93;
    let angle = sin_t.clamp(-1.0, 1.0).asin();
    if horizontal.length() < 1e-9 {
        glam::Vec2::ZERO
    } else {
        horizontal.normalize() * h * angle.tan()
    }
}

#[test]
fn pause_and_step_advance_exactly_one_control_step() {
    let mut s = Session::new(quiet_env(2), 1);
    assert!(s.is_paused());
    assert!(!s.tick(), "paused session must not step");
    s.submit(SessionCommand::StepOnce);
    assert!(s.tick());
    assert_eq!(s.step_count(), 1);
    for _ in 0..5 {
        assert!(!s.tick());
    }
    assert_eq!(s.step_count(), 1, "one StepOnce is one step");
    let f = s.frame();
    assert!((f.sim_time_secs - 0.02).abs() < 1e-8, "{}", f.sim_time_secs);
    // Running steps every tick; StepOnce while running pauses after one more step.
    s.submit(SessionCommand::SetPaused(false));
    assert!(s.tick() && s.tick());
    assert_eq!(s.step_count(), 3);
    s.submit(SessionCommand::StepOnce);
    assert!(s.tick());
    assert!(!s.tick());
    assert_eq!(s.step_count(), 4);
    assert!(s.is_paused());
}

#[test]
fn live_edit_applies_at_the_next_boundary_and_is_logged() {
    let mut s = Session::new(quiet_env(1), 3);
    s.submit(SessionCommand::StepOnce);
    s.tick();
    s.submit(SessionCommand::EditParam {
        path: "rewards.upright.weight".into(),
        value: 2.5,
    });
    // Not applied until the boundary.
    assert_eq!(s.param("rewards.upright.weight"), Some(1.0));
    assert!(s.events().is_empty());
    s.apply_pending();
    assert_eq!(s.param("rewards.upright.weight"), Some(2.5));
    assert_eq!(s.frame().term_weights[0], 2.5);
    let e = s.events().last().expect("edit event");
    assert_eq!(e.step, 1);
    assert_eq!(
        e.kind,
        EventKind::ParamEdit {
            path: "rewards.upright.weight".into(),
            old: 1.0,
            new: 2.5,
            class: ParamClass::Live
        }
    );
}

/// Turning the balance law off at a boundary makes the very next step follow the free
/// pendulum `x(t) = x0 cosh(ωt) + (v0/ω) sinh(ωt)`, ω = sqrt(g/h), from rest.
#[test]
fn gain_edit_takes_effect_on_the_next_step_matching_the_free_pendulum() {
    let mut s = Session::new(quiet_env(1), 11);
    let x0 = lean(&s, 0);
    assert!(x0.length() > 1e-4, "reset gives a small random lean");
    s.submit(SessionCommand::EditParam {
        path: "pd.kp_per_s2".into(),
        value: 0.0,
    });
    s.submit(SessionCommand::EditParam {
        path: "pd.kd_per_s".into(),
        value: 0.0,
    });
    s.submit(SessionCommand::StepOnce);
    s.tick();
    let x1 = lean(&s, 0);
    let omega = (GRAVITY_MPS2 / 1.0).sqrt();
    let expected = x0 * (omega * 0.02).cosh();
    // Semi-implicit Euler with 5 ms substeps vs the exact solution: within 0.5 %.
    assert!(
        (x1 - expected).length() <= 0.005 * expected.length(),
        "x1 {x1} vs {expected}"
    );
    assert!(x1.length() > x0.length(), "the free pendulum falls");
}

#[test]
fn rebuild_keeps_state_and_restart_resizes() {
    let mut s = Session::new(quiet_env(3), 5);
    s.submit(SessionCommand::StepOnce);
    s.tick();
    let before = s.frame();
    s.submit(SessionCommand::EditParam {
        path: "mpc.horizon_steps".into(),
        value: 40.0,
    });
    s.apply_pending();
    let after = s.frame();
    assert_eq!(
        before.body_poses, after.body_poses,
        "rebuild keeps env state"
    );
    assert_eq!(after.plan.com_path_m.len(), 41);
    assert_eq!(before.plan.com_path_m.len(), 26);
    s.submit(SessionCommand::SelectEnv(2));
    s.submit(SessionCommand::EditParam {
        path: "env.num_envs".into(),
        value: 2.0,
    });
    s.apply_pending();
    let f = s.frame();
    assert_eq!(f.num_envs, 2);
    assert_eq!(f.body_poses.len(), 2 * f.bodies.len());
    assert_eq!(f.selected_env, 1, "selection clamps to the new env count");
    assert!(matches!(
        s.events().last().map(|e| &e.kind),
        Some(EventKind::ParamEdit {
            class: ParamClass::Restart,
            ..
        })
    ));
}

#[test]
fn bad_edits_are_reported_not_applied() {
    let mut s = Session::new(quiet_env(1), 5);
    s.submit(SessionCommand::EditParam {
        path: "env.num_envs".into(),
        value: 2.5,
    });
    s.submit(SessionCommand::EditParam {
        path: "pd.kp_per_s2".into(),
        value: f64::NAN,
    });
    s.submit(SessionCommand::EditParam {
        path: "no.such".into(),
        value: 1.0,
    });
    s.submit(SessionCommand::SelectEnv(9));
    s.apply_pending();
    assert!(s.events().is_empty());
    assert_eq!(s.param("env.num_envs"), Some(1.0));
    let err = s.frame().last_error.expect("error reported");
    assert!(err.contains("env 9 does not exist"), "{err}");
}

#[test]
fn push_moves_the_pushed_env_along_the_impulse() {
    let mut s = Session::new(quiet_env(2), 9);
    s.submit(SessionCommand::EditParam {
        path: "pd.kp_per_s2".into(),
        value: 0.0,
    });
    s.submit(SessionCommand::EditParam {
        path: "pd.kd_per_s".into(),
        value: 0.0,
    });
    let l0 = [lean(&s, 0), lean(&s, 1)];
    // 60 kg: 6 N s is a 0.1 m/s kick along +y.
    s.submit(SessionCommand::Push {
        env: 1,
        impulse_n_s: Vec3::new(0.0, 6.0, 0.0),
    });
    s.submit(SessionCommand::StepOnce);
    s.tick();
    let d0 = lean(&s, 0) - l0[0];
    let d1 = lean(&s, 1) - l0[1];
    // The kick adds about 0.1 m/s * 0.02 s = 2 mm of lean along y on top of the free fall.
    assert!(
        (d1.y - d0.y - 0.002).abs() < 2e-4,
        "pushed {d1} vs unpushed {d0}"
    );
    assert!(matches!(
        s.events().last().map(|e| &e.kind),
        Some(EventKind::Push { env: 1, .. })
    ));
}

#[test]
fn same_seed_same_commands_same_frames() {
    let run = || {
        let mut s = Session::new(Box::new(StandEnv::new(StandConfig::default(), 42)), 42);
        s.submit(SessionCommand::SetPaused(false));
        s.submit(SessionCommand::SetCommandTwist([0.5, 0.0, 0.2]));
        for i in 0..50 {
            if i == 20 {
                s.submit(SessionCommand::Push {
                    env: 3,
                    impulse_n_s: Vec3::new(10.0, 0.0, 0.0),
                });
            }
            s.tick();
        }
        s.frame()
    };
    let (a, b) = (run(), run());
    assert_eq!(a.body_poses, b.body_poses);
    assert_eq!(a.term_raw, b.term_raw);
}

#[test]
fn thread_steps_on_command_and_returns_the_log() {
    let handle = SessionHandle::spawn(Session::new(quiet_env(2), 1));
    for _ in 0..3 {
        handle.send(SessionCommand::StepOnce).expect("send");
    }
    handle
        .send(SessionCommand::EditParam {
            path: "rewards.effort.weight".into(),
            value: -0.5,
        })
        .expect("send");
    let deadline = Instant::now() + Duration::from_secs(10);
    while handle.latest().event_count < 1 || handle.steps() < 3 {
        assert!(Instant::now() < deadline, "session thread did not step");
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(
        handle.steps(),
        3,
        "paused thread takes exactly the requested steps"
    );
    let frame = handle.latest();
    assert_eq!(frame.step, 3);
    assert_eq!(frame.term_weights[1], -0.5);
    let session = handle.shutdown().expect("join");
    assert_eq!(session.step_count(), 3);
    assert_eq!(session.events().len(), 1);
}

#[test]
fn running_thread_paces_to_real_time() {
    let handle = SessionHandle::spawn(Session::new(quiet_env(1), 1));
    handle.send(SessionCommand::SetPaused(false)).expect("send");
    std::thread::sleep(Duration::from_millis(500));
    let steps = handle.steps();
    // 50 Hz control: about 25 steps in 0.5 s at speed 1; the bounds leave slack for a loaded
    // machine (late steps are caught up, so fewer than 5 means pacing is broken).
    assert!((5..=30).contains(&steps), "{steps} steps in 0.5 s");
    drop(handle);
}

/// The sim adapter: one pose per visual shape, taken from the sim's body poses, and a push on
/// one env moves that env's base along the impulse (the other env is the control).
#[test]
fn sim_stand_env_publishes_sim_poses_and_applies_pushes() {
    let mut s = Session::new(build_env("biped-stand", 2, 4).expect("biped"), 4);
    let f0 = s.frame();
    assert!(!f0.bodies.is_empty());
    assert_eq!(f0.body_poses.len(), 2 * f0.bodies.len());
    assert_eq!(f0.bodies[0].name, "pelvis");
    let z0 = f0.env_poses(0)[0].translation_m.z;
    s.submit(SessionCommand::Push {
        env: 1,
        impulse_n_s: Vec3::new(0.0, 40.0, 0.0),
    });
    for _ in 0..10 {
        s.submit(SessionCommand::StepOnce);
        s.tick();
    }
    let f = s.frame();
    let base = |env: u32| f.env_poses(env)[0].translation_m;
    let d0 = base(0) - f0.env_poses(0)[0].translation_m;
    let d1 = base(1) - f0.env_poses(1)[0].translation_m;
    assert!(
        d1.y - d0.y > 0.02,
        "pushed base moved {d1} vs unpushed {d0}"
    );
    assert!(
        base(0).z > 0.5 * z0,
        "PD keeps the unpushed robot up: z {} from {z0}",
        base(0).z
    );
    assert!(f.env_terms(0).iter().all(|v| v.is_finite()));
}

/// The event log is what the recorder writes: it round-trips through JSON with a `kind` tag.
#[test]
fn event_log_round_trips_through_json() {
    let mut s = Session::new(quiet_env(2), 1);
    s.submit(SessionCommand::EditParam {
        path: "pd.kd_per_s".into(),
        value: 5.0,
    });
    s.submit(SessionCommand::Push {
        env: 1,
        impulse_n_s: Vec3::new(1.0, 2.0, 0.0),
    });
    s.submit(SessionCommand::StepOnce);
    s.tick();
    s.submit(SessionCommand::Reset);
    s.tick();
    let json = serde_json::to_string(s.events()).expect("serialize");
    assert!(
        json.contains(r#""kind":"param_edit""#) && json.contains(r#""class":"live""#),
        "{json}"
    );
    let back: Vec<SessionEvent> = serde_json::from_str(&json).expect("deserialize");
    assert_eq!(back, s.events());
    assert_eq!(back.len(), 3);
    assert_eq!(
        back[2].step, 1,
        "the reset applied at the boundary after step 1"
    );
}
