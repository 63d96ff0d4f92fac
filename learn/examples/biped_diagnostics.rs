//! Diagnostics of the biped tasks: per-term raw reward means, base angular velocity, tilt,
//! falls and foot heights over a rollout with zero actions (default pose) or a checkpoint's
//! deterministic policy.
//!
//! `cargo run --release -p mpcrl-learn --example biped_diagnostics -- <task> [steps] [checkpoint]
//! [--dotted.overrides …]`; `MPCRL_DIAG_NOISE_STD=0.3` adds N(0, σ²) exploration noise to every
//! action, as PPO's rollouts do; `MPCRL_DIAG_WRITE_CONFIG=path.toml` writes the resolved config.
use mpcrl_learn::env::config::{GaitReferenceParams, RewardEntry, RewardTerm};
use mpcrl_learn::env::manager_env::ManagerEnv;
use mpcrl_learn::env::rewards::{gait_reference_offset, swing_bumps};
use mpcrl_learn::env::tasks;
use mpcrl_learn::env::train;
use mpcrl_learn::rl::vec_env::VecEnv;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let task = args
        .first()
        .cloned()
        .unwrap_or_else(|| "Locomotion-Biped".to_string());
    let positional: Vec<&String> = args
        .iter()
        .skip(1)
        .take_while(|a| !a.starts_with("--"))
        .collect();
    let steps: usize = positional
        .first()
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(200);
    let checkpoint = positional.get(1).map(std::path::PathBuf::from);
    let overrides: Vec<String> = args.iter().skip(1 + positional.len()).cloned().collect();
    let cfg = tasks::resolve(&task, &overrides)?;
    if let Ok(path) = std::env::var("MPCRL_DIAG_WRITE_CONFIG") {
        std::fs::write(&path, tasks::to_toml_string(&cfg)?)?;
    }
    let mut env = ManagerEnv::new(&cfg)?;
    // MPCRL_DIAG_GAIT_REFERENCE=1: add the `gait_reference` term's joint reference (open loop,
    // from the phase clock of the actor observation) to every action.
    let reference = match (
        std::env::var("MPCRL_DIAG_GAIT_REFERENCE").as_deref(),
        cfg.env.rewards.get("gait_reference"),
    ) {
        (
            Ok("1"),
            Some(RewardEntry {
                term: RewardTerm::GaitReference(p),
                ..
            }),
        ) => Some(p.clone()),
        (Ok("1"), _) => return Err(format!("{task} has no gait_reference term").into()),
        _ => None,
    };
    let noise_std: f32 = std::env::var("MPCRL_DIAG_NOISE_STD")
        .ok()
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(0.0);
    let mut rng = mpcrl_learn::rl::rng::Rng::seed_from_u64(7);
    let runner = match &checkpoint {
        Some(p) => Some(train::load_policy(p)?),
        None => None,
    };
    let n = env.spec().num_envs;
    let a_dim = env.spec().action_dim;
    let names = env.reward_terms().names.clone();
    let mut raw_sum = vec![0.0f64; names.len()];
    let (mut w_xy_sq, mut w_z_sq, mut tilt, mut base_h, mut foot_h_max, mut count) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0u64);
    let (mut falls, mut timeouts, mut reward) = (0u64, 0u64, 0.0f64);
    for _ in 0..steps {
        let mut a = match &runner {
            Some(r) => r.act_inference(env.observations("actor").unwrap_or(&[]), n)?,
            None => vec![0.0; n * a_dim],
        };
        for x in a.iter_mut() {
            *x += noise_std * rng.normal_f32();
        }
        if let Some(p) = &reference {
            add_gait_reference(&env, p, &mut a);
        }
        let r = env.step(&a);
        falls += r.terminated.iter().filter(|t| **t).count() as u64;
        timeouts += r.truncated.iter().filter(|t| **t).count() as u64;
        reward += r.rewards.iter().map(|x| *x as f64).sum::<f64>();
        let table = env.reward_terms();
        for e in 0..n {
            for (t, s) in raw_sum.iter_mut().enumerate() {
                *s += table.raw_value(e, t).unwrap_or(0.0) as f64;
            }
            if let Some(f) = env.frame(e) {
                let w = f.base_ang_vel_base();
                w_xy_sq += (w[0] * w[0] + w[1] * w[1]) as f64;
                w_z_sq += (w[2] * w[2]) as f64;
                tilt += f.tilt_rad() as f64;
                base_h += f.base_pos_m[2] as f64;
                foot_h_max += f.feet.iter().map(|ft| ft.pos_m[2]).fold(f32::MIN, f32::max) as f64;
                count += 1;
            }
        }
    }
    if let (Some(f), Some(plan)) = (
        env.frame(0),
        env.mpc()
            .and_then(|m| m.history(0))
            .and_then(|h| h.latest()),
    ) {
        println!(
            "env 0: measured foot forces {:?} / {:?} N, planned u0 {:?}, planned mass·g check Σf_z = {:.1} N",
            f.feet[0].force_n,
            f.feet[1].force_n,
            plan.foot_forces_n.first(),
            plan.foot_forces_n
                .first()
                .map(|u| u[0][2] + u[1][2])
                .unwrap_or(0.0)
        );
    }
    let c = count.max(1) as f64;
    println!(
        "task {task}, {n} envs × {steps} steps, policy {:?}, action noise σ {noise_std}",
        checkpoint
    );
    println!(
        "falls {falls}, time-outs {timeouts}, mean step reward {:.4}",
        reward / c
    );
    println!(
        "rms |ω_xy| {:.3} rad/s, rms ω_z {:.3} rad/s, mean tilt {:.3} rad, base z {:.3} m, higher foot z {:.3} m",
        (w_xy_sq / c).sqrt(),
        (w_z_sq / c).sqrt(),
        tilt / c,
        base_h / c,
        foot_h_max / c
    );
    for (name, s) in names.iter().zip(raw_sum) {
        println!("  raw {name:<24} {:>12.5}", s / c);
    }
    for (k, v) in env.drain_log() {
        println!("  log {k:<36} {v:.5}");
    }
    Ok(())
}

/// Adds the open-loop gait reference (offset / action scale) to each env's action.
fn add_gait_reference(env: &ManagerEnv, p: &GaitReferenceParams, actions: &mut [f32]) {
    let n = env.spec().num_envs;
    let a_dim = env.spec().action_dim;
    let scale = env.config().env.actions.joint_pos.scale;
    let names: Vec<String> = env.model().joints.iter().map(|j| j.name.clone()).collect();
    let Some(obs) = env.observations("actor") else {
        return;
    };
    let od = obs.len() / n.max(1);
    for e in 0..n {
        // The actor observation ends with the clock (sin φ, cos φ).
        let (Some(s), Some(c)) = (obs.get(e * od + od - 2), obs.get(e * od + od - 1)) else {
            continue;
        };
        let phase = s.atan2(*c);
        let moving = env.command_speed(e) > p.command_threshold;
        let bumps = swing_bumps(phase, p.offsets, moving);
        for (j, name) in names.iter().enumerate().take(a_dim) {
            if let Some(a) = actions.get_mut(e * a_dim + j) {
                *a += gait_reference_offset(p, Some(name), bumps) / scale;
            }
        }
    }
}
