//! The session core over a real `mpcrl-learn` task: the MPC-guided biped with its planner.
//! Checked against the spec (§4.1: five landmarks with tapered weights α = 0.5, 0.25, 0.15,
//! 0.07, 0.03; N = 10 plan stages) and against the env's own term table.
use mpcrl_app::session::{ParamClass, Session, SessionCommand, build_env_with_policy};

fn step(session: &mut Session, n: usize) {
    for _ in 0..n {
        session.submit(SessionCommand::StepOnce);
        assert!(session.tick(), "a requested step is taken");
    }
}

#[test]
fn learn_task_frames_carry_the_mpc_plan_and_live_weights() {
    let env = build_env_with_policy("MPC-Guided-Locomotion-Biped", 3, 5, None)
        .expect("learn task builds");
    let mut session = Session::new(env, 5);
    // The MPC solves on the first step of every 5; after 6 steps every env has a plan.
    step(&mut session, 6);
    let frame = session.frame();
    assert_eq!(frame.num_envs, 3);
    assert_eq!(
        frame.body_poses.len(),
        3 * frame.bodies.len(),
        "every env's bodies are posed"
    );
    assert!(frame.body_poses.iter().all(|p| p.translation_m.is_finite()));

    // Plan of the selected env: the measured CoM followed by x̂₁…x̂_N (N = 10).
    assert_eq!(
        frame.plan.com_path_m.len(),
        11,
        "CoM path = measured CoM + 10 predicted stages"
    );
    let weights: Vec<f32> = frame.plan.landmarks.iter().map(|l| l.weight).collect();
    assert_eq!(
        weights,
        vec![0.5, 0.25, 0.15, 0.07, 0.03],
        "tapered landmark weights of spec §4.1"
    );
    for l in &frame.plan.landmarks {
        let expected = (-(l.error_m * l.error_m)).exp(); // σ = 1 m
        assert!(
            (l.reward - expected).abs() < 1e-6,
            "landmark reward = exp(-e²/σ²)"
        );
    }
    assert_eq!(frame.landmarks_per_env, 5);
    assert_eq!(frame.landmark_rewards.len(), 3 * 5);
    assert!(
        frame
            .landmark_rewards
            .iter()
            .all(|r| (0.0..=1.0).contains(r))
    );
    let solver = frame
        .solver
        .as_ref()
        .expect("solver status of the selected env");
    assert!(solver.iterations > 0, "the planner iterated");
    assert_eq!(
        frame.plan.measured_forces_n.len(),
        2,
        "both feet's measured contact forces"
    );

    // A reward weight is a Live parameter: the next frame shows the new weight, the edit is logged.
    let term = frame
        .term_names
        .iter()
        .position(|n| n == "mpc_com")
        .expect("mpc_com term");
    let spec = frame
        .params
        .iter()
        .find(|p| p.path == "env.rewards.mpc_com.weight")
        .expect("weight param");
    assert_eq!(spec.class, ParamClass::Live);
    session.submit(SessionCommand::EditParam {
        path: "env.rewards.mpc_com.weight".into(),
        value: 1.25,
    });
    step(&mut session, 1);
    let frame = session.frame();
    assert_eq!(frame.term_weights.get(term).copied(), Some(1.25));
    assert_eq!(session.param("env.rewards.mpc_com.weight"), Some(1.25));
    assert!(
        session
            .events()
            .iter()
            .any(|e| format!("{:?}", e.kind).contains("env.rewards.mpc_com.weight"))
    );
}

#[test]
fn unknown_tasks_name_the_known_ones() {
    let Err(err) = build_env_with_policy("No-Such-Task", 2, 0, None) else {
        panic!("unknown task accepted")
    };
    let text = err.to_string();
    assert!(
        text.contains("MPC-Guided-Locomotion-Biped") && text.contains("biped-stand"),
        "{text}"
    );
}

#[test]
fn a_checkpoint_policy_drives_the_learn_task() {
    let runs = std::env::temp_dir().join(format!("mpcrl-session-ck-{}", std::process::id()));
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args([
            "train",
            "MPC-Guided-Locomotion-Biped",
            "--env.scene.num-envs",
            "4",
            "--agent.max-iterations",
            "1",
        ])
        .args([
            "--agent.num-steps-per-env",
            "8",
            "--no-progress",
            "--runs-dir",
        ])
        .arg(&runs)
        .status()
        .expect("run mpcrl train");
    assert!(status.success());
    let run = std::fs::read_dir(runs.join("MPC-Guided-Locomotion-Biped"))
        .expect("runs")
        .flatten()
        .next()
        .expect("run");
    let ck = run.path().join("model_1.pt");
    assert!(ck.is_file(), "{}", ck.display());

    // Same seed, same commands, both in play mode: only the actions differ (policy vs zero).
    let mut with_policy = Session::new(
        build_env_with_policy("MPC-Guided-Locomotion-Biped", 2, 9, Some(&ck)).expect("policy env"),
        9,
    );
    let mut zero = Session::new(
        build_env_with_policy("MPC-Guided-Locomotion-Biped", 2, 9, None).expect("env"),
        9,
    );
    step(&mut with_policy, 10);
    step(&mut zero, 10);
    let (a, b) = (with_policy.frame(), zero.frame());
    assert_eq!(a.body_poses.len(), b.body_poses.len());
    let moved = a
        .body_poses
        .iter()
        .zip(&b.body_poses)
        .map(|(p, q)| (p.translation_m - q.translation_m).length())
        .fold(0.0f32, f32::max);
    assert!(
        moved > 1e-4,
        "the policy's actions change the motion (max body offset {moved} m)"
    );
    assert!(a.last_error.is_none(), "{:?}", a.last_error);

    let Err(err) = build_env_with_policy(
        "MPC-Guided-Locomotion-Biped",
        2,
        9,
        Some(&run.path().join("missing.pt")),
    ) else {
        panic!("a missing checkpoint is accepted")
    };
    assert!(
        err.to_string().contains("missing.pt"),
        "the error names the file: {err}"
    );
    let _ = std::fs::remove_dir_all(&runs);
}
