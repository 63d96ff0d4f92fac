//! The manager-based env end to end on the real simulator and planner (4 envs, short runs):
//! observation layout, MPC solve cadence and plan history, time-out truncation, live reward
//! weights, and bit-identical determinism for a seed.
use mpcrl_learn::env::manager_env::ManagerEnv;
use mpcrl_learn::env::tasks;
use mpcrl_learn::rl::vec_env::VecEnv;

fn args(s: &[&str]) -> Vec<String> {
    s.iter().map(|x| x.to_string()).collect()
}

fn small(task: &str, extra: &[&str]) -> ManagerEnv {
    let mut a = args(&[
        "--env.scene.num-envs",
        "4",
        "--agent.algorithm.num-mini-batches",
        "1",
    ]);
    a.extend(args(extra));
    let cfg = tasks::resolve(task, &a).unwrap();
    ManagerEnv::new(&cfg).unwrap()
}

#[test]
fn observation_layout_matches_the_spec_groups() {
    let env = small("MPC-Guided-Locomotion-Biped", &[]);
    let s = env.spec();
    let j = s.action_dim;
    assert_eq!(j, 12, "biped has 12 joints");
    // Actor: gyro 3 + gravity 3 + q 12 + q̇ 12 + action 12 + command 3 + clock 2 = 47.
    assert_eq!(s.group("actor").unwrap().dim, 3 + 3 + 3 * j + 3 + 2);
    // Critic: + lin vel 3, foot heights 2, air 2, contact 2, forces 6, MPC refs 6, no noise.
    assert_eq!(
        s.group("critic").unwrap().dim,
        3 + 3 + 3 + 3 * j + 3 + 2 + 2 + 2 + 6 + 2 + 3 + 3
    );
    assert_eq!(
        env.observations("actor").unwrap().len(),
        4 * s.group("actor").unwrap().dim
    );
    assert_eq!(s.max_episode_steps, 1000);
    // Gravity at rest points down in the base frame (critic has no noise).
    let c = env.observations("critic").unwrap();
    assert!((c[8] + 1.0).abs() < 0.05, "projected gravity z = {}", c[8]);
}

#[test]
fn mpc_solves_every_five_steps_and_keeps_plans() {
    let mut env = small(
        "MPC-Guided-Locomotion-Biped",
        &["--env.events.push-robot.enabled", "False"],
    );
    let a = vec![0.0; 4 * env.spec().action_dim];
    // Construction solved once (step 0); steps 1…11 solve at 5 and 10.
    for _ in 0..11 {
        let r = env.step(&a);
        assert!(r.rewards.iter().all(|x| x.is_finite()));
    }
    let m = env.mpc().unwrap();
    for e in 0..4 {
        let h = m.history(e).unwrap();
        if env.episode_step(e) == 11 {
            assert_eq!(h.len(), 3, "env {e}: solves at steps 0, 5, 10");
            let times: Vec<f64> = h.iter().map(|p| p.solved_at_secs).collect();
            assert!(
                (times[1] - 0.1).abs() < 1e-6 && (times[2] - 0.2).abs() < 1e-6,
                "{times:?}"
            );
            assert_eq!(h.latest().unwrap().horizon(), 10);
        }
    }
    let log = env.drain_log();
    let names: Vec<&str> = log.iter().map(|(n, _)| n.as_str()).collect();
    assert!(names.contains(&"Mpc/failure_rate"), "{names:?}");
    // The critic's MPC reference is the plan CoM relative to the CoM: small for a standing robot.
    let t = env.reward_terms();
    assert_eq!(t.names.first().map(String::as_str), Some("mpc_com"));
    let v = t.raw_value(0, 0).unwrap();
    assert!(v > 0.0 && v <= 1.0, "mpc_com raw = {v}");
}

#[test]
fn episodes_time_out_as_truncations_and_weights_change_live() {
    let mut env = small(
        "Locomotion-Biped",
        &[
            "--env.episode-length-secs",
            "0.1",
            "--env.events.push-robot.enabled",
            "False",
        ],
    );
    let a = vec![0.0; 4 * env.spec().action_dim];
    let mut truncated = 0;
    for _ in 0..5 {
        let r = env.step(&a);
        truncated += r.truncated.iter().filter(|t| **t).count();
        assert!(
            r.terminated
                .iter()
                .zip(r.truncated)
                .all(|(a, b)| !(*a && *b))
        );
    }
    // 0.1 s = 5 policy steps → every standing env times out at step 5 (none fell).
    assert_eq!(truncated, 4);
    assert_eq!(env.episode_step(0), 0, "auto-reset");
    let log = env.drain_log();
    assert!(
        log.iter()
            .any(|(n, v)| n == "Episode_Termination/time_out" && (*v - 1.0).abs() < 1e-9),
        "{log:?}"
    );
    assert!(log.iter().any(|(n, _)| n == "Episode_Reward/upright"));
    assert!(env.set_reward_weight("upright", 0.0));
    let i = env
        .reward_terms()
        .names
        .iter()
        .position(|n| n == "upright")
        .unwrap();
    assert_eq!(env.reward_terms().weights[i], 0.0);
}

#[test]
fn same_seed_is_bit_identical() {
    let run = || {
        let mut env = small("MPC-Guided-Locomotion-Biped", &["--seed", "3"]);
        let n = env.spec().action_dim * 4;
        let mut out = Vec::new();
        for k in 0..12 {
            let a: Vec<f32> = (0..n).map(|i| (0.1 * (i + k) as f32).sin() * 0.3).collect();
            let r = env.step(&a);
            out.extend(r.rewards.iter().map(|x| x.to_bits()));
        }
        out.extend(
            env.observations("critic")
                .unwrap()
                .iter()
                .map(|x| x.to_bits()),
        );
        out
    };
    assert_eq!(run(), run());
}

#[test]
fn live_and_rebuild_edits_apply_and_restart_edits_are_refused() {
    use mpcrl_learn::env::config::LandmarkMode;
    use mpcrl_learn::env::params::{ParamClass, param_class, param_specs};
    let mut env = small("MPC-Guided-Locomotion-Biped", &[]);
    assert_eq!(
        env.apply_edit("env.rewards.mpc_com.weight", "0.5").unwrap(),
        ParamClass::Live
    );
    assert_eq!(env.reward_terms().weights[0], 0.5);
    // The biped MPC preset is time-aligned; switching to plan mode is a live edit.
    assert_eq!(
        env.config().env.mpc.landmark_mode,
        LandmarkMode::TimeAligned
    );
    assert_eq!(
        env.apply_edit("--env.mpc.landmark-mode", "plan").unwrap(),
        ParamClass::Live
    );
    assert_eq!(env.config().env.mpc.landmark_mode, LandmarkMode::Plan);
    assert_eq!(
        env.apply_edit("env.commands.twist.ranges.lin_vel_x_m_s", "[0.0, 0.5]")
            .unwrap(),
        ParamClass::Live
    );
    assert_eq!(
        env.config().env.commands.twist.ranges.lin_vel_x_m_s,
        [0.0, 0.5]
    );
    assert_eq!(
        env.apply_edit("env.mpc.params.horizon_steps", "12")
            .unwrap(),
        ParamClass::Rebuild
    );
    let a = vec![0.0; 4 * env.spec().action_dim];
    for _ in 0..6 {
        env.step(&a);
    }
    let h = env.mpc().unwrap().history(0).unwrap();
    assert_eq!(
        h.latest().unwrap().horizon(),
        12,
        "the rebuilt planner plans 12 stages"
    );
    let e = env.apply_edit("env.scene.num_envs", "8").unwrap_err();
    assert!(
        e.to_string().contains("env.scene.num_envs") && e.to_string().contains("restart"),
        "{e}"
    );
    let e = env
        .apply_edit("env.rewards.mpc_com.weight", "heavy")
        .unwrap_err();
    assert!(e.to_string().contains("a number"), "{e}");
    assert_eq!(param_class("env.decimation"), ParamClass::Restart);
    let specs = param_specs(env.config());
    assert!(
        specs
            .iter()
            .any(|s| s.path == "env.mpc.params.horizon_steps" && s.class == ParamClass::Rebuild)
    );
    assert!(
        specs
            .iter()
            .any(|s| s.path == "env.rewards.pose.weight" && s.class == ParamClass::Live)
    );
}

#[test]
fn themis_task_has_the_spec_dimensions() {
    // Spec §3.5: actor 95 dims, critic 116 dims for the 28-joint robot.
    let mut env = small(
        "Mjlab-MPC-Guided-Locomotion-Themis",
        &["--env.scene.num-envs", "2"],
    );
    assert_eq!(env.spec().action_dim, 28);
    assert_eq!(env.spec().group("actor").unwrap().dim, 95);
    assert_eq!(env.spec().group("critic").unwrap().dim, 116);
    let a = vec![0.0; 2 * 28];
    for _ in 0..6 {
        let r = env.step(&a);
        assert!(r.rewards.iter().all(|x| x.is_finite()));
    }
    assert_eq!(env.mpc().unwrap().history(0).unwrap().len(), 2);
}

#[test]
fn time_aligned_mode_runs_end_to_end_and_differs_from_plan_mode() {
    let raw = |mode: &str| {
        let mut env = small(
            "MPC-Guided-Locomotion-Biped",
            &["--env.mpc.landmark-mode", mode, "--seed", "5"],
        );
        let a = vec![0.0; 4 * env.spec().action_dim];
        for _ in 0..12 {
            let r = env.step(&a);
            assert!(r.rewards.iter().all(|x| x.is_finite()));
        }
        let t = env.reward_terms();
        (0..t.num_terms())
            .filter(|&i| t.kinds[i].starts_with("mpc_"))
            .map(|i| t.raw_value(0, i).unwrap())
            .collect::<Vec<f32>>()
    };
    let plan = raw("plan");
    let aligned = raw("time_aligned");
    assert_eq!(plan.len(), 6);
    assert!(plan.iter().chain(&aligned).all(|v| v.is_finite()));
    // At step 12 the aligned landmarks read the plans of steps 5 and 10 at other times than
    // the latest plan's fixed fractions, so at least the CoM term differs.
    assert_ne!(plan[0], aligned[0], "plan {plan:?} vs aligned {aligned:?}");
}

#[test]
fn push_curriculum_scales_the_interval_pushes_by_stage() {
    let build = |pushes: bool, stages: &[(u64, f32)]| {
        let mut cfg = tasks::resolve(
            "Locomotion-Biped",
            &args(&[
                "--env.scene.num-envs",
                "2",
                "--env.events.startup.enabled",
                "False",
            ]),
        )
        .unwrap();
        cfg.env.events.push_robot.enabled = pushes;
        cfg.env.events.push_robot.interval_range_secs = [0.1, 0.2];
        cfg.env.curriculum.push_stages = stages
            .iter()
            .map(|&(start_step, scale)| mpcrl_learn::env::config::PushStage { start_step, scale })
            .collect();
        ManagerEnv::new(&cfg).unwrap()
    };
    let base_positions = |env: &mut ManagerEnv, steps: usize| {
        let a = vec![0.0; 2 * env.spec().action_dim];
        let mut out = Vec::new();
        for _ in 0..steps {
            env.step(&a);
            for e in 0..2 {
                out.extend(env.frame(e).unwrap().base_pos_m.map(f32::to_bits));
            }
        }
        out
    };
    // Scale 0 from the start: the pushes fire (same draws) but the robots move exactly as
    // with pushes off; at full scale they move differently.
    let zero = base_positions(&mut build(true, &[(0, 0.0)]), 25);
    let off = base_positions(&mut build(false, &[]), 25);
    let full = base_positions(&mut build(true, &[]), 25);
    assert!(zero == off, "scale-0 pushes changed the motion");
    assert!(
        zero != full,
        "full-scale pushes every 0.1–0.2 s changed nothing"
    );
    // The stage switches at its start step and is logged.
    let mut env = build(true, &[(0, 0.0), (6, 0.5)]);
    let a = vec![0.0; 2 * env.spec().action_dim];
    for k in 0..10 {
        env.step(&a);
        let want = if env.global_step() >= 6 { 0.5 } else { 0.0 };
        assert_eq!(env.sim().config().pushes.scale, want, "after step {k}");
    }
    let log = env.drain_log();
    assert_eq!(
        log.iter()
            .find(|(n, _)| n == "Curriculum/push_scale")
            .map(|(_, v)| *v),
        Some(0.5)
    );
}

#[test]
fn evaluation_and_play_ignore_the_training_command_curriculum() {
    use mpcrl_learn::env::config::{CommandStage, TaskConfig, VelocityRanges};
    // A curriculum whose first stage commands nothing but walking forward at 0.5 m/s, with a
    // resample every 0.1 s so that the stage applies within the first steps.
    let mut cfg =
        tasks::resolve("Locomotion-Biped", &args(&["--env.scene.num-envs", "16"])).unwrap();
    cfg.env.commands.twist.resampling_time_range_secs = [0.1, 0.1];
    cfg.env.curriculum.command_stages = vec![CommandStage {
        start_step: 0,
        ranges: VelocityRanges {
            lin_vel_x_m_s: [0.5, 0.5],
            lin_vel_y_m_s: [0.0, 0.0],
            ang_vel_z_rad_s: [0.0, 0.0],
            heading_rad: [0.0, 0.0],
        },
        rel_standing_envs: None,
    }];
    let run = |c: &TaskConfig| {
        let mut env = ManagerEnv::new(c).unwrap();
        let a = vec![0.0; 16 * env.spec().action_dim];
        for _ in 0..8 {
            env.step(&a);
        }
        env.commands().to_vec()
    };
    let trained = run(&cfg);
    assert!(
        trained.iter().all(|c| c[1] == 0.0 && c[2] == 0.0),
        "stage 0 applies in training: {trained:?}"
    );
    // The evaluation draws from its own ranges: lateral and yaw commands appear.
    let full = VelocityRanges::default();
    let c = run(&mpcrl_learn::env::train::velocity_eval_config(
        &cfg,
        full.clone(),
    ));
    assert!(
        c.iter().any(|c| c[1].abs() > 0.05) && c.iter().any(|c| c[2].abs() > 0.05),
        "{c:?}"
    );
    assert!(
        c.iter()
            .all(|c| c[0] >= full.lin_vel_x_m_s[0] && c[0] <= full.lin_vel_x_m_s[1])
    );
    // Play mode likewise: its forward range [−0.75, 1.5] m/s, not the stage's 0.5.
    let mut play = cfg.clone();
    tasks::to_play_mode(&mut play);
    let p = run(&play);
    assert!(p.iter().any(|c| (c[0] - 0.5).abs() > 0.05), "{p:?}");
}

#[test]
fn a_command_stage_sets_the_share_of_standing_envs() {
    use mpcrl_learn::env::config::{CommandStage, VelocityRanges};
    // Forward commands only (v_x ∈ [0.4, 0.6]), resampled every step; no standing envs until
    // step 10, then all standing.
    let mut cfg =
        tasks::resolve("Locomotion-Biped", &args(&["--env.scene.num-envs", "16"])).unwrap();
    cfg.env.commands.twist.resampling_time_range_secs = [0.02, 0.02];
    cfg.env.commands.twist.rel_heading_envs = 0.0;
    let ranges = VelocityRanges {
        lin_vel_x_m_s: [0.4, 0.6],
        lin_vel_y_m_s: [0.0, 0.0],
        ang_vel_z_rad_s: [0.0, 0.0],
        heading_rad: [0.0, 0.0],
    };
    cfg.env.curriculum.command_stages = vec![
        CommandStage {
            start_step: 0,
            ranges: ranges.clone(),
            rel_standing_envs: Some(0.0),
        },
        CommandStage {
            start_step: 10,
            ranges,
            rel_standing_envs: Some(1.0),
        },
    ];
    cfg.validate().unwrap();
    let mut env = ManagerEnv::new(&cfg).unwrap();
    let a = vec![0.0; 16 * env.spec().action_dim];
    for _ in 0..8 {
        env.step(&a);
    }
    assert!(
        env.commands().iter().all(|c| c[0] >= 0.4),
        "stage 0 has no standing envs: {:?}",
        env.commands()
    );
    for _ in 0..6 {
        env.step(&a);
    }
    assert!(
        env.commands().iter().all(|c| *c == [0.0; 3]),
        "stage 1 stands every env: {:?}",
        env.commands()
    );
    // A share outside [0, 1] is an error naming the stage.
    cfg.env.curriculum.command_stages[1].rel_standing_envs = Some(1.5);
    let err = cfg.validate().unwrap_err().to_string();
    assert!(
        err.contains("env.curriculum.command_stages[1].rel_standing_envs"),
        "{err}"
    );
}
