//! What the MPC landmark rewards pay for: the biped MPC preset's env with the MPC and the
//! rewards under one fixed forward command VX, driven by a checkpoint's deterministic actor
//! (for example a pure-RL policy that walks at the commanded speed) that is shown its own
//! command v_x (each of POLICY_VX, comma-separated, default 0,0.25,0.5,0.75,1). So the robot
//! walks at several speeds while the reward asks for one, in plan and in time-aligned landmark
//! mode. Prints, per run, the mean world v_x reached (the envs reset facing +x) and the mean raw
//! value and weighted value of every MPC term.
//! `cargo run --release -p mpcrl-learn --example reward_probe -- CHECKPOINT VX [POLICY_VX] [STEPS] [overrides…]`
use mpcrl_learn::env::config::LandmarkMode;
use mpcrl_learn::env::manager_env::ManagerEnv;
use mpcrl_learn::env::tasks;
use mpcrl_learn::env::train;
use mpcrl_learn::rl::vec_env::VecEnv;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(checkpoint) = args.first().map(PathBuf::from) else {
        return Err("usage: reward_probe CHECKPOINT VX [STEPS] [overrides…]".into());
    };
    let vx: f32 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(1.0);
    let policy_vx: Vec<f32> = match args.get(2) {
        Some(list) => list
            .split(',')
            .map(|s| s.parse())
            .collect::<Result<_, _>>()?,
        None => vec![0.0, 0.25, 0.5, 0.75, 1.0],
    };
    let steps: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(500);
    let overrides: Vec<String> = args.iter().skip(4).cloned().collect();
    let mut cfg = tasks::resolve("MPC-Guided-Locomotion-Biped", &overrides)?;
    tasks::to_play_mode(&mut cfg);
    cfg.env.scene.num_envs = 16;
    cfg.env.events.reset_base.yaw_half_range_rad = 0.0;
    let runner = train::load_policy(&checkpoint)?;
    println!("reward command v_x {vx} m/s, {steps} policy steps × 16 envs, pushes and noise off");
    println!(
        "| policy's v_x command | landmark mode | mean v_x | term | raw mean | weight × raw |"
    );
    println!("|---|---|---|---|---|---|");
    for (mode, mode_name) in [
        (LandmarkMode::Plan, "plan"),
        (LandmarkMode::TimeAligned, "time-aligned"),
    ] {
        for &pvx in &policy_vx {
            let mut env = ManagerEnv::new(&cfg)?;
            train::check_policy_fits(&env, &runner, &checkpoint)?;
            env.set_landmark_mode(mode);
            let n = env.spec().num_envs;
            for e in 0..n {
                env.commands_mut().set_fixed(e, Some([vx, 0.0, 0.0]));
            }
            let command_slot = env
                .spec()
                .group("actor")
                .and_then(|g| {
                    let mut offset = 0;
                    for (name, dim) in &g.terms {
                        if name == "command" {
                            return Some((offset, g.dim));
                        }
                        offset += dim;
                    }
                    None
                })
                .ok_or("the actor group has no `command` term")?;
            let terms = env.reward_terms().num_terms();
            let mut sums = vec![0.0f64; terms];
            let mut vx_sum = 0.0f64;
            let mut count = 0u64;
            let mut falls = 0u64;
            for k in 0..steps {
                let mut obs = env.observations("actor").unwrap_or(&[]).to_vec();
                let (offset, dim) = command_slot;
                for e in 0..n {
                    obs[e * dim + offset] = pvx;
                }
                let a = runner.act_inference(&obs, n)?;
                let r = env.step(&a);
                falls += r.terminated.iter().filter(|t| **t).count() as u64;
                // Skip the first second: the plan history fills and the gait starts.
                if k < 50 {
                    continue;
                }
                let table = env.reward_terms();
                for e in 0..n {
                    if env.episode_step(e) == 0 {
                        continue;
                    }
                    for (t, s) in sums.iter_mut().enumerate() {
                        *s += table.raw_value(e, t).unwrap_or(0.0) as f64;
                    }
                    if let Some(f) = env.frame(e) {
                        vx_sum += f.base_lin_vel_world_m_s[0] as f64;
                    }
                    count += 1;
                }
            }
            let c = count.max(1) as f64;
            let table = env.reward_terms();
            let who = format!("{pvx:+.2}");
            let rows = table.kinds.iter().zip(&table.names).zip(&table.weights);
            for (((kind, name), weight), sum) in rows.zip(&sums) {
                if !kind.starts_with("mpc_") {
                    continue;
                }
                let raw = sum / c;
                println!(
                    "| {who} | {mode_name} | {:+.3} | {name} | {raw:.4} | {:+.4} |",
                    vx_sum / c,
                    raw * f64::from(*weight)
                );
            }
            if falls > 0 {
                println!("| {who} | {mode_name} | – | falls | {falls} | – |");
            }
        }
    }
    Ok(())
}
