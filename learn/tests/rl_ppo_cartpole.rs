//! PPO solves the continuous-force CartPole (`mpcrl_learn::rl::classic`): with 200-step
//! episodes the best return is 200 (a random policy gets ≈ 20); we require the stochastic
//! training policy's mean return over the last 100 episodes to reach ≥ 195 within 150
//! iterations (64 envs × 32 steps = 2048 env steps per iteration, ≤ 307k steps; about a second
//! in release), and its deterministic (mean-action) policy to balance for the full 200 steps in
//! ≥ 90 % of 64 fresh episodes.

use mpcrl_learn::rl::classic::CartPole;
use mpcrl_learn::rl::config::PpoConfig;
use mpcrl_learn::rl::runner::OnPolicyRunner;
use mpcrl_learn::rl::vec_env::VecEnv;

fn small_config() -> PpoConfig {
    let mut c = PpoConfig::default();
    c.num_steps_per_env = 32;
    c.actor.hidden_dims = vec![32, 32];
    c.critic.hidden_dims = vec![32, 32];
    c.algorithm.entropy_coef = 0.0;
    c
}

#[test]
fn ppo_solves_cartpole() {
    solve(small_config());
}

/// The same with every mini-batch followed by its mirror image (x, ẋ, θ, θ̇, force → negated).
#[test]
fn ppo_with_mirror_augmentation_solves_cartpole() {
    let mut c = small_config();
    c.algorithm.symmetry.data_augmentation = true;
    solve(c);
}

fn solve(config: PpoConfig) {
    let mut env = CartPole::new(64, 200);
    let mut runner = OnPolicyRunner::new(env.spec(), config, 42).expect("runner");
    let mut best = 0.0f64;
    let mut solved_at = None;
    for it in 0..150 {
        let m = runner.learn_iteration(&mut env).expect("iteration");
        let r = m.mean_episode_reward.unwrap_or(0.0);
        if it % 10 == 0 {
            println!(
                "it {it} reward {r:.1} len {:?} lr {:.2e} kl {:.4} std {:.3} vloss {:.3}",
                m.mean_episode_length,
                m.update.learning_rate,
                m.update.kl,
                m.mean_action_std,
                m.update.value_loss
            );
        }
        best = best.max(r);
        if r >= 195.0 {
            solved_at = Some(it);
            break;
        }
    }
    println!("best mean return {best:.1}, solved at {solved_at:?}");
    assert!(
        solved_at.is_some(),
        "mean return stayed below 195 (best {best:.1})"
    );

    // Deterministic evaluation on fresh episodes.
    let mut eval = CartPole::new(64, 200);
    eval.reset_all(12345);
    let mut alive = vec![true; 64];
    for _ in 0..200 {
        let obs = eval.observations("actor").expect("actor obs").to_vec();
        let act = runner.act_inference(&obs, 64).expect("act");
        let r = eval.step(&act);
        for (a, &t) in alive.iter_mut().zip(r.terminated) {
            if t {
                *a = false;
            }
        }
    }
    let survived = alive.iter().filter(|&&a| a).count();
    println!("deterministic policy balanced {survived}/64 episodes for 200 steps");
    assert!(
        survived >= 58,
        "only {survived}/64 episodes survived 200 steps"
    );
}
