//! How hard the MPC plan pulls towards the command: env 0 of the biped MPC preset under a fixed
//! forward command with zero actions (the preset's gait feedforward steps in place), reset
//! facing +x (so world v_x is forward); at every solve, the realised CoM velocity and the
//! plan's velocity at the landmark stages (plan mode samples these).
//! `cargo run --release -p mpcrl-learn --example plan_probe -- VX [STEPS] [overrides…]`
use mpcrl_learn::env::manager_env::ManagerEnv;
use mpcrl_learn::env::tasks;
use mpcrl_learn::rl::vec_env::VecEnv;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let vx: f32 = args.first().map(|s| s.parse()).transpose()?.unwrap_or(1.0);
    let steps: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(100);
    let overrides: Vec<String> = args.iter().skip(2).cloned().collect();
    let mut cfg = tasks::resolve("MPC-Guided-Locomotion-Biped", &overrides)?;
    cfg.env.scene.num_envs = 8;
    cfg.env.events.push_robot.enabled = false;
    cfg.env.events.reset_base.yaw_half_range_rad = 0.0;
    let mut env = ManagerEnv::new(&cfg)?;
    let n = env.spec().num_envs;
    for e in 0..n {
        env.commands_mut().set_fixed(e, Some([vx, 0.0, 0.0]));
    }
    let na = env.spec().action_dim;
    let actions = vec![0.0f32; n * na];
    let mut last = f64::NAN;
    for k in 0..steps {
        env.step(&actions);
        let Some(mpc) = env.mpc() else { break };
        let Some(plan) = mpc.history(0).and_then(|h| h.latest()) else {
            continue;
        };
        if plan.solved_at_secs == last {
            continue;
        }
        last = plan.solved_at_secs;
        let stages = mpc.landmarks().stage_positions(plan.horizon());
        let v = env.frame(0).map(|f| f.com_vel_m_s).unwrap_or_default();
        let vs: Vec<String> = stages
            .iter()
            .map(|s| {
                format!(
                    "{:+.3}",
                    plan.sample(mpcrl_learn::env::plan::PlanQuantity::Vel, *s)[0]
                )
            })
            .collect();
        println!(
            "step {k:4} t {:.2} s  v_x {:+.3}  plan v_x at landmarks {}",
            plan.solved_at_secs,
            v[0],
            vs.join(" ")
        );
    }
    Ok(())
}
