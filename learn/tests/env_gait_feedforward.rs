//! `actions.joint_pos.gait_feedforward`: the simulator's joint targets are the default pose
//! plus scale × the policy action plus the hand-computed swing fold of the gait clock, the
//! action observation keeps the policy's own action, and a standing command adds nothing.
use mpcrl_learn::env::config::GaitFeedforwardConfig;
use mpcrl_learn::env::manager_env::ManagerEnv;
use mpcrl_learn::env::tasks;
use mpcrl_learn::rl::vec_env::VecEnv;

fn env_with_feedforward(command: [f32; 3]) -> ManagerEnv {
    let args: Vec<String> = ["--env.scene.num-envs", "2", "--env.mpc.enabled", "false"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut cfg = tasks::resolve("Locomotion-Biped", &args).unwrap();
    cfg.env.actions.joint_pos.gait_feedforward = GaitFeedforwardConfig {
        enabled: true,
        ..GaitFeedforwardConfig::default()
    };
    cfg.env.events.push_robot.enabled = false;
    let mut env = ManagerEnv::new(&cfg).unwrap();
    for e in 0..2 {
        env.commands_mut().set_fixed(e, Some(command));
    }
    env
}

/// The default fold by hand: hip pitch −0.15, knee +0.3, ankle pitch −0.15 rad at mid-swing,
/// left swing bump max(0, sin(φ + π)), right max(0, sin φ).
fn expected_offset(name: &str, phase: f32) -> f32 {
    let n = name.to_ascii_lowercase();
    let bump = if n.ends_with("_l") {
        (phase + std::f32::consts::PI).sin().max(0.0)
    } else if n.ends_with("_r") {
        phase.sin().max(0.0)
    } else {
        return 0.0;
    };
    let off = if n.contains("hip_pitch") {
        -0.15
    } else if n.contains("knee") {
        0.3
    } else if n.contains("ankle_pitch") {
        -0.15
    } else {
        0.0
    };
    off * bump
}

#[test]
fn targets_are_default_plus_action_plus_the_swing_fold() {
    let mut env = env_with_feedforward([0.5, 0.0, 0.0]);
    let nj = env.spec().action_dim;
    let scale = env.config().env.actions.joint_pos.scale;
    let names: Vec<String> = env.model().joints.iter().map(|j| j.name.clone()).collect();
    let q0 = env.model().default_joint_pos_rad();
    let mut saw_fold = false;
    for k in 0..40 {
        // A small, different action per joint and step.
        let a: Vec<f32> = (0..2 * nj)
            .map(|i| 0.1 * ((k * 7 + i) as f32 * 0.37).sin())
            .collect();
        let phases = [env.gait_phase_rad(0), env.gait_phase_rad(1)];
        env.step(&a);
        for e in 0..2 {
            let s = env.sim().sensors(e).unwrap();
            for j in 0..nj {
                let ff = expected_offset(&names[j], phases[e]);
                saw_fold |= ff.abs() > 0.1;
                let want = q0[j] + scale * a[e * nj + j] + ff;
                assert!(
                    (s.joint_target_rad[j] - want).abs() < 1e-5,
                    "step {k} env {e} {}: target {} want {want}",
                    names[j],
                    s.joint_target_rad[j]
                );
            }
        }
    }
    assert!(saw_fold, "the clock never reached a swing peak");
}

#[test]
fn action_observation_is_the_policy_action_and_standing_adds_nothing() {
    let mut env = env_with_feedforward([0.0, 0.0, 0.0]);
    let nj = env.spec().action_dim;
    let scale = env.config().env.actions.joint_pos.scale;
    let q0 = env.model().default_joint_pos_rad();
    let a: Vec<f32> = (0..2 * nj).map(|i| 0.05 * i as f32 - 0.3).collect();
    for _ in 0..10 {
        env.step(&a);
    }
    let s = env.sim().sensors(1).unwrap();
    for j in 0..nj {
        let want = q0[j] + scale * a[nj + j];
        assert!((s.joint_target_rad[j] - want).abs() < 1e-5, "joint {j}");
    }
    // Actor layout: gyro 3, gravity 3, q 12, q̇ 12, then the last action.
    let od = env.spec().group("actor").unwrap().dim;
    let obs = env.observations("actor").unwrap();
    for j in 0..nj {
        assert_eq!(obs[od + 30 + j], a[nj + j], "last_action obs of joint {j}");
    }
}

#[test]
fn biped_presets_use_it_and_dotted_flags_switch_it() {
    let a = |s: &[&str]| s.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    for task in ["Locomotion-Biped", "MPC-Guided-Locomotion-Biped"] {
        let on = tasks::preset(task).unwrap();
        assert!(on.env.actions.joint_pos.gait_feedforward.enabled, "{task}");
        let off = tasks::resolve(
            task,
            &a(&["--env.actions.joint-pos.gait-feedforward.enabled", "false"]),
        )
        .unwrap();
        assert!(
            !off.env.actions.joint_pos.gait_feedforward.enabled,
            "{task}"
        );
    }
    let themis = tasks::resolve(
        "Locomotion-Themis",
        &a(&["--env.actions.joint-pos.gait-feedforward.enabled", "true"]),
    )
    .unwrap();
    assert!(
        !tasks::preset("Locomotion-Themis")
            .unwrap()
            .env
            .actions
            .joint_pos
            .gait_feedforward
            .enabled
    );
    assert!(themis.env.actions.joint_pos.gait_feedforward.enabled);
    let err = tasks::resolve(
        "Locomotion-Biped",
        &a(&[
            "--env.actions.joint-pos.gait-feedforward.command-threshold",
            "-1",
        ]),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("env.actions.joint_pos.gait_feedforward.command_threshold"),
        "{err}"
    );
}
