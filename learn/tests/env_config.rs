//! Task configs: presets, TOML round trip, dotted overrides, rejection of unknown keys and bad
//! values with the dotted path.
use mpcrl_learn::env::config::{LandmarkMode, RewardTerm, RobotKind, TaskConfig};
use mpcrl_learn::env::error::ConfigError;
use mpcrl_learn::env::tasks::{self, TASKS, canonical_task_name};

fn args(s: &[&str]) -> Vec<String> {
    s.iter().map(|x| x.to_string()).collect()
}

#[test]
fn every_preset_validates_and_round_trips_through_toml_in_order() {
    for name in TASKS {
        let cfg = tasks::preset(name).unwrap();
        cfg.validate().unwrap();
        let text = tasks::to_toml_string(&cfg).unwrap();
        let back = tasks::from_toml_str(&text, "round trip").unwrap();
        assert_eq!(back, cfg, "{name}");
        // Term order survives (it is the term index and plot order).
        let names: Vec<&str> = back.env.rewards.names().collect();
        let orig: Vec<&str> = cfg.env.rewards.names().collect();
        assert_eq!(names, orig);
    }
}

#[test]
fn presets_have_the_spec_reward_stacks() {
    let mpc = tasks::preset("MPC-Guided-Locomotion-Biped").unwrap();
    let w = |c: &TaskConfig, n: &str| c.env.rewards.get(n).map(|e| e.weight);
    assert_eq!(w(&mpc, "mpc_com"), Some(2.0));
    assert_eq!(w(&mpc, "mpc_lin_vel"), Some(2.0));
    assert_eq!(w(&mpc, "mpc_ang_mom"), Some(0.05));
    assert_eq!(w(&mpc, "mpc_foot"), Some(1.0));
    assert_eq!(w(&mpc, "mpc_grf"), Some(0.002));
    assert_eq!(w(&mpc, "track_linear_velocity"), None);
    assert_eq!(
        mpc.env.mpc.landmark_alphas,
        vec![0.5, 0.25, 0.15, 0.07, 0.03]
    );
    assert_eq!(mpc.env.mpc.run_every_n_steps, 5);
    assert_eq!(mpc.env.scene.robot, RobotKind::Biped);
    let rl = tasks::preset("Locomotion-Biped").unwrap();
    assert_eq!(w(&rl, "track_linear_velocity"), Some(2.0));
    assert_eq!(w(&rl, "mpc_com"), None);
    assert!(!rl.env.mpc.enabled);
    // The shared regularisation is identical in both.
    for name in [
        "upright",
        "pose",
        "action_rate_l2",
        "foot_gait",
        "stand_still",
    ] {
        assert_eq!(
            mpc.env.rewards.get(name),
            rl.env.rewards.get(name),
            "{name}"
        );
    }
    assert_eq!(
        tasks::preset("MPC-Guided-Locomotion-Themis")
            .unwrap()
            .env
            .scene
            .robot,
        RobotKind::Themis
    );
}

#[test]
fn seed_task_names_are_aliases() {
    assert_eq!(
        canonical_task_name("Mjlab-MPC-Guided-Locomotion-Themis"),
        Some("MPC-Guided-Locomotion-Themis")
    );
    assert_eq!(
        canonical_task_name("Mjlab-Locomotion-Themis"),
        Some("Locomotion-Themis")
    );
    let e = tasks::preset("Mjlab-Velocity-Flat-G1").unwrap_err();
    assert!(matches!(e, ConfigError::UnknownTask { .. }));
    assert!(e.to_string().contains("MPC-Guided-Locomotion-Biped"), "{e}");
}

#[test]
fn seed_command_lines_apply() {
    let cfg = tasks::resolve(
        "Mjlab-MPC-Guided-Locomotion-Themis",
        &args(&[
            "--env.scene.num-envs",
            "8",
            "--agent.max-iterations",
            "10",
            "--seed",
            "7",
            "--agent.resume",
            "True",
            "--agent.load-run",
            "2026-12-12_20-00-00",
            "--agent.load-checkpoint",
            "model_5.pt",
            "--env.rewards.mpc_com.weight",
            "3.5",
            "--env.rewards.mpc-com.term.w",
            "2",
            "--env.mpc.landmark-mode",
            "time_aligned",
            "--agent.policy.actor_hidden_dims",
            "64,32",
            "--agent.algorithm.num_mini_batches=2",
        ]),
    )
    .unwrap();
    assert_eq!(cfg.env.scene.num_envs, 8);
    assert_eq!(cfg.agent.max_iterations, 10);
    assert_eq!(cfg.agent.seed, 7);
    assert!(cfg.agent.resume);
    assert_eq!(cfg.agent.load_run, "2026-12-12_20-00-00");
    assert_eq!(cfg.agent.load_checkpoint, "model_5.pt");
    let e = cfg.env.rewards.get("mpc_com").unwrap();
    assert_eq!(e.weight, 3.5);
    assert_eq!(
        e.term,
        RewardTerm::MpcCom(mpcrl_learn::env::config::LandmarkExpParams { w: 2.0 })
    );
    assert_eq!(cfg.env.mpc.landmark_mode, LandmarkMode::TimeAligned);
    assert_eq!(cfg.agent.policy.actor_hidden_dims, vec![64, 32]);
    assert_eq!(cfg.agent.algorithm.num_mini_batches, 2);
}

#[test]
fn unknown_override_path_is_named() {
    let e = tasks::resolve("Locomotion-Biped", &args(&["--env.scene.num-env", "8"])).unwrap_err();
    assert_eq!(
        e,
        ConfigError::UnknownPath {
            path: "env.scene.num_env".into(),
            segment: "num_env".into(),
            parent: "env.scene".into()
        }
    );
}

#[test]
fn bad_values_are_rejected_with_the_dotted_path() {
    let cases: &[(&[&str], &str)] = &[
        (&["--env.scene.num-envs", "0"], "env.scene.num_envs"),
        (
            &["--env.mpc.run-every-n-steps", "0"],
            "env.mpc.run_every_n_steps",
        ),
        (
            &["--env.commands.twist.rel-standing-envs", "1.5"],
            "env.commands.twist.rel_standing_envs",
        ),
        (
            &["--env.rewards.pose.term.sigma_rad.knee", "[0.1, -1, 0.2]"],
            "env.rewards.pose.term.sigma_rad.knee[1]",
        ),
        (
            &["--agent.load-checkpoint", "model_5"],
            "agent.load_checkpoint",
        ),
        (
            &["--env.mpc.landmark-alphas", "[0.5, 0.5]"],
            "env.mpc.landmark_alphas",
        ),
        (&["--agent.resume", "maybe"], "agent.resume"),
        (
            &["--agent.algorithm.num-mini-batches", "100000"],
            "agent.algorithm.num_mini_batches",
        ),
    ];
    for (a, path) in cases {
        let e = tasks::resolve("MPC-Guided-Locomotion-Biped", &args(a)).unwrap_err();
        assert!(e.to_string().contains(&format!("`{path}`")), "{a:?}: {e}");
    }
    // MPC terms without an MPC.
    let e = tasks::resolve(
        "MPC-Guided-Locomotion-Biped",
        &args(&["--env.mpc.enabled", "False"]),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("env.mpc.enabled") && e.to_string().contains("mpc_com"),
        "{e}"
    );
}

#[test]
fn toml_files_reject_unknown_keys_with_their_path() {
    let mut text = tasks::to_toml_string(&tasks::preset("Locomotion-Biped").unwrap()).unwrap();
    text = text.replacen(
        "episode_length_secs = ",
        "decimations = 4\nepisode_length_secs = ",
        1,
    );
    assert!(text.contains("decimations = 4"));
    let e = tasks::from_toml_str(&text, "bad.toml").unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("bad.toml") && msg.contains("decimations"),
        "{msg}"
    );
    // Unknown field inside a reward term's parameters.
    let text = r#"
[env.rewards.mpc_com]
weight = 1.0
term = { kind = "mpc_com", w = 1.0, sigma = 2.0 }
"#;
    let e = tasks::from_toml_str(text, "t.toml").unwrap_err();
    assert!(e.to_string().contains("sigma"), "{e}");
    let text = r#"
[env.rewards.x]
weight = 1.0
term = { kind = "mpc_comm" }
"#;
    let e = tasks::from_toml_str(text, "t.toml").unwrap_err();
    assert!(e.to_string().contains("mpc_comm"), "{e}");
}

#[test]
fn push_stages_are_validated_with_their_path() {
    let mut cfg = tasks::resolve("Locomotion-Biped", &[]).unwrap();
    use mpcrl_learn::env::config::PushStage;
    cfg.env.curriculum.push_stages = vec![
        PushStage {
            start_step: 10,
            scale: 0.5,
        },
        PushStage {
            start_step: 5,
            scale: 1.0,
        },
    ];
    let e = cfg.validate().unwrap_err().to_string();
    assert!(
        e.contains("env.curriculum.push_stages[1].start_step"),
        "{e}"
    );
    cfg.env.curriculum.push_stages = vec![PushStage {
        start_step: 0,
        scale: -1.0,
    }];
    let e = cfg.validate().unwrap_err().to_string();
    assert!(e.contains("env.curriculum.push_stages[0].scale"), "{e}");
}
