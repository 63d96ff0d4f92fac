//! Trains PPO on the vectorised CartPole, saves a checkpoint and exports the actor to ONNX:
//! `cargo run --release -p mpcrl-learn --example cartpole [-- OUT_DIR]` (default: a temp dir).
//! A tour of the RL core's API: config, runner, callback, checkpoint, inference, export.

use std::ops::ControlFlow;
use std::path::PathBuf;

use mpcrl_learn::rl::checkpoint::checkpoint_file_name;
use mpcrl_learn::rl::classic::CartPole;
use mpcrl_learn::rl::config::PpoConfig;
use mpcrl_learn::rl::runner::OnPolicyRunner;
use mpcrl_learn::rl::vec_env::VecEnv;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("mpcrl-cartpole"));
    std::fs::create_dir_all(&out)?;
    let cfg = PpoConfig::from_toml_str(
        "num_steps_per_env = 32\n[actor]\nhidden_dims = [32, 32]\n[critic]\nhidden_dims = [32, 32]\n\
         [algorithm]\nentropy_coef = 0.0\n",
    )?;
    let mut env = CartPole::new(64, 200);
    let mut runner = OnPolicyRunner::new(env.spec(), cfg, 42)?;
    runner.learn(&mut env, 100, |m, _runner, _env| {
        println!(
            "it {:3}  steps {:6}  return {:6.1}  lr {:.1e}  kl {:.4}  value loss {:.3}  {:.0} steps/s",
            m.iteration,
            m.total_env_steps,
            m.mean_episode_reward.unwrap_or(0.0),
            m.update.learning_rate,
            m.update.kl,
            m.update.value_loss,
            m.steps_per_sec
        );
        if m.mean_episode_reward.unwrap_or(0.0) >= 195.0 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })?;
    let ckpt = out.join(checkpoint_file_name(runner.iteration()));
    runner.save_checkpoint(&ckpt, Some(&env))?;
    let onnx = out.join("policy.onnx");
    runner.export_onnx(&onnx)?;
    let obs = env.observations("actor").unwrap_or(&[]).to_vec();
    let actions = runner.act_inference(&obs, env.spec().num_envs)?;
    println!(
        "wrote {} and {}; first actions {:?}",
        ckpt.display(),
        onnx.display(),
        &actions[..4]
    );
    Ok(())
}
