//! Empirical observation normalisation through the runner: after one iteration the actor and
//! critic normalisers hold the mean and population variance of exactly the observations that
//! followed each env step (rsl_rl's update point), recomputed here in f64 from a recording
//! wrapper env; with normalisation off there is no normaliser.

use mpcrl_learn::rl::classic::CartPole;
use mpcrl_learn::rl::config::PpoConfig;
use mpcrl_learn::rl::runner::OnPolicyRunner;
use mpcrl_learn::rl::vec_env::{EnvSpec, StepResult, VecEnv};

struct Recording {
    inner: CartPole,
    actor: Vec<f32>,
    critic: Vec<f32>,
}

impl VecEnv for Recording {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }
    fn reset_all(&mut self, seed: u64) {
        self.inner.reset_all(seed);
    }
    fn observations(&self, group: &str) -> Option<&[f32]> {
        self.inner.observations(group)
    }
    fn step(&mut self, actions: &[f32]) -> StepResult<'_> {
        let _ = self.inner.step(actions);
        self.actor
            .extend_from_slice(self.inner.observations("actor").unwrap_or(&[]));
        self.critic
            .extend_from_slice(self.inner.observations("critic").unwrap_or(&[]));
        self.inner.step_result()
    }
}

fn moments(x: &[f32], dim: usize) -> (Vec<f64>, Vec<f64>) {
    let n = (x.len() / dim) as f64;
    let mut mean = vec![0.0; dim];
    for row in x.chunks(dim) {
        for (m, &v) in mean.iter_mut().zip(row) {
            *m += v as f64 / n;
        }
    }
    let mut var = vec![0.0; dim];
    for row in x.chunks(dim) {
        for ((s, &v), &m) in var.iter_mut().zip(row).zip(&mean) {
            *s += (v as f64 - m).powi(2) / n;
        }
    }
    (mean, var)
}

#[test]
fn normalisers_track_the_observations_after_each_step() {
    let mut cfg = PpoConfig::default();
    cfg.num_steps_per_env = 10;
    cfg.actor.hidden_dims = vec![8];
    cfg.critic.hidden_dims = vec![8];
    cfg.actor.obs_normalization = true;
    cfg.critic.obs_normalization = true;
    let mut env = Recording {
        inner: CartPole::new(32, 50),
        actor: Vec::new(),
        critic: Vec::new(),
    };
    let mut runner = OnPolicyRunner::new(env.spec(), cfg.clone(), 4).expect("runner");
    runner.learn_iteration(&mut env).expect("iteration");
    let p = runner.policy();
    for (name, norm, data, dim) in [
        ("actor", p.actor_normalizer.as_ref(), &env.actor, 4),
        ("critic", p.critic_normalizer.as_ref(), &env.critic, 5),
    ] {
        let norm = norm.expect("normaliser enabled");
        assert_eq!(norm.count, 320, "{name}: 10 steps × 32 envs");
        let (mean, var) = moments(data, dim);
        for d in 0..dim {
            assert!(
                (norm.mean[d] as f64 - mean[d]).abs() < 1e-5,
                "{name} mean[{d}]"
            );
            assert!(
                (norm.var[d] as f64 - var[d]).abs() < 1e-5 * var[d].max(1e-3),
                "{name} var[{d}]: {} vs {}",
                norm.var[d],
                var[d]
            );
        }
    }
    cfg.actor.obs_normalization = false;
    cfg.critic.obs_normalization = false;
    let plain = OnPolicyRunner::new(env.spec(), cfg, 4).expect("runner");
    assert!(
        plain.policy().actor_normalizer.is_none() && plain.policy().critic_normalizer.is_none()
    );
}

/// The rollout's actions, log-probabilities and means were computed with the normaliser
/// statistics of the collection; the update must see the same normalised observations, so its
/// first forward pass (taken before any gradient step) reproduces them: KL ≈ 0. With the
/// statistics updated during the rollout and the raw observations re-normalised at update
/// time, the first mini-batch of a fresh run saw a KL of order 1e-2 from the statistics alone.
#[test]
fn first_update_forward_pass_sees_the_collection_policy() {
    let mut cfg = PpoConfig::default();
    cfg.num_steps_per_env = 16;
    cfg.actor.hidden_dims = vec![16];
    cfg.critic.hidden_dims = vec![16];
    cfg.actor.obs_normalization = true;
    cfg.critic.obs_normalization = true;
    cfg.algorithm.num_learning_epochs = 1;
    cfg.algorithm.num_mini_batches = 1;
    let mut env = CartPole::new(64, 50);
    let mut runner = OnPolicyRunner::new(env.spec(), cfg, 4).expect("runner");
    for it in 0..3 {
        let m = runner.learn_iteration(&mut env).expect("iteration");
        // rsl_rl's KL adds 1e-5 inside its log, so an unchanged 1-D policy reads ≈ 1.0e-5.
        assert!(
            m.update.kl.abs() < 2e-5,
            "iteration {it}: KL {} before the first gradient step",
            m.update.kl
        );
    }
}
