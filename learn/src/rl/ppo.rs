//! PPO (rsl_rl 5.0.1 semantics): the Gaussian actor-critic, the clipped surrogate / clipped value
//! / entropy loss with its hand-written gradient, the KL-adaptive learning rate and the
//! epochs × mini-batches update.

use crate::rl::config::{AlgorithmConfig, LrSchedule, PpoConfig};
use crate::rl::error::{RlError, RlResult, shape_err};
use crate::rl::nn::{Adam, Mlp, MlpShape, Network, clip_grad_norm};
use crate::rl::normalizer::EmpiricalNormalizer;
use crate::rl::rng::Rng;
use crate::rl::storage::{RolloutStorage, normalize};
use crate::rl::symmetry::Symmetry;

/// `0.5·ln(2π)`.
const HALF_LN_TAU: f32 = 0.918_938_5;
/// Floor applied to the std parameter inside the loss (its gradient is 0 below it).
pub const MIN_STD: f32 = 1e-6;

/// Actor MLP (obs → action mean), state-independent std parameter, critic MLP (obs → value)
/// and the optional observation normalisers.
#[derive(Debug, Clone)]
pub struct ActorCritic {
    /// Actor network, `actor_obs_dim → action_dim`.
    pub actor: Mlp,
    /// Critic network, `critic_obs_dim → 1`.
    pub critic: Mlp,
    /// Per-action standard deviation (the parameter itself, rsl_rl "scalar" type).
    pub std: Vec<f32>,
    /// Actor observation normaliser, when enabled.
    pub actor_normalizer: Option<EmpiricalNormalizer>,
    /// Critic observation normaliser, when enabled.
    pub critic_normalizer: Option<EmpiricalNormalizer>,
}

/// Gradient buffers matching an [`ActorCritic`]'s parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct ActorCriticGrads {
    /// `∂L/∂actor params`.
    pub actor: Vec<f32>,
    /// `∂L/∂critic params`.
    pub critic: Vec<f32>,
    /// `∂L/∂std`.
    pub std: Vec<f32>,
}

impl ActorCriticGrads {
    /// Sets all gradients to 0.
    pub fn zero(&mut self) {
        self.actor.iter_mut().for_each(|v| *v = 0.0);
        self.critic.iter_mut().for_each(|v| *v = 0.0);
        self.std.iter_mut().for_each(|v| *v = 0.0);
    }
}

/// One mini-batch of `size` samples (observations already normalised).
#[derive(Debug, Clone, Copy)]
pub struct MiniBatch<'a> {
    /// Samples.
    pub size: usize,
    /// `[B × actor_obs_dim]`.
    pub actor_obs: &'a [f32],
    /// `[B × critic_obs_dim]`.
    pub critic_obs: &'a [f32],
    /// `[B × A]` actions taken.
    pub actions: &'a [f32],
    /// `[B]` log-probabilities at collection time.
    pub old_log_probs: &'a [f32],
    /// `[B × A]` means at collection time.
    pub old_mu: &'a [f32],
    /// `[B × A]` stds at collection time.
    pub old_sigma: &'a [f32],
    /// `[B]` values at collection time.
    pub target_values: &'a [f32],
    /// `[B]` GAE returns.
    pub returns: &'a [f32],
    /// `[B]` advantages.
    pub advantages: &'a [f32],
    /// The leading rows the KL statistic (adaptive learning rate) is taken over: `size`, or the
    /// original samples of a mirror-augmented batch, whose mirror images are judged against the
    /// mirror of the old policy and would report its asymmetry as policy change (as rsl_rl).
    pub kl_rows: usize,
}

/// The loss terms of one mini-batch.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LossTerms {
    /// Clipped surrogate loss (mean).
    pub surrogate: f32,
    /// (Clipped) value loss (mean).
    pub value: f32,
    /// Mean entropy of the current policy.
    pub entropy: f32,
    /// `surrogate + value_loss_coef·value − entropy_coef·entropy`.
    pub total: f32,
    /// Mean KL between the collection-time policy (`old_mu`, `old_sigma`) and the current one,
    /// from the same forward pass (as rsl_rl computes it for the adaptive schedule).
    pub kl: f32,
}

/// Gradient share of `max(a, b)` going to `a` (PyTorch: ½ each on ties).
fn max_share(a: f32, b: f32) -> f32 {
    if a > b {
        1.0
    } else if a < b {
        0.0
    } else {
        0.5
    }
}

impl ActorCritic {
    /// Builds the networks for the given input widths, drawing initial weights from `rng`
    /// (actor first, then critic).
    pub fn new(
        config: &PpoConfig,
        actor_obs_dim: usize,
        critic_obs_dim: usize,
        action_dim: usize,
        rng: &mut Rng,
    ) -> Self {
        let actor = Mlp::new(
            MlpShape {
                input_dim: actor_obs_dim,
                hidden_dims: config.actor.hidden_dims.clone(),
                output_dim: action_dim,
                activation: config.actor.activation,
            },
            rng,
        );
        let critic = Mlp::new(
            MlpShape {
                input_dim: critic_obs_dim,
                hidden_dims: config.critic.hidden_dims.clone(),
                output_dim: 1,
                activation: config.critic.activation,
            },
            rng,
        );
        Self {
            actor,
            critic,
            std: vec![config.actor.init_noise_std; action_dim],
            actor_normalizer: config
                .actor
                .obs_normalization
                .then(|| EmpiricalNormalizer::new(actor_obs_dim)),
            critic_normalizer: config
                .critic
                .obs_normalization
                .then(|| EmpiricalNormalizer::new(critic_obs_dim)),
        }
    }

    /// Action width.
    pub fn action_dim(&self) -> usize {
        self.std.len()
    }

    /// Zeroed gradient buffers.
    pub fn zero_grads(&self) -> ActorCriticGrads {
        ActorCriticGrads {
            actor: vec![0.0; self.actor.params().len()],
            critic: vec![0.0; self.critic.params().len()],
            std: vec![0.0; self.std.len()],
        }
    }

    /// Total parameter count (actor + critic + std).
    pub fn num_params(&self) -> usize {
        self.actor.params().len() + self.critic.params().len() + self.std.len()
    }

    /// Normalised copy of raw actor observations.
    pub fn normalize_actor_obs(&self, obs: &[f32]) -> Vec<f32> {
        let mut x = obs.to_vec();
        if let Some(n) = &self.actor_normalizer {
            n.normalize_in_place(&mut x);
        }
        x
    }

    /// Normalised copy of raw critic observations.
    pub fn normalize_critic_obs(&self, obs: &[f32]) -> Vec<f32> {
        let mut x = obs.to_vec();
        if let Some(n) = &self.critic_normalizer {
            n.normalize_in_place(&mut x);
        }
        x
    }

    /// Deterministic action (the Gaussian mean) for raw actor observations `[batch × dim]`.
    pub fn act_inference(&self, actor_obs: &[f32], batch: usize) -> RlResult<Vec<f32>> {
        let x = self.normalize_actor_obs(actor_obs);
        let mut out = Vec::new();
        self.actor.forward(&x, batch, &mut out)?;
        Ok(out)
    }

    /// Values `[batch]` for raw critic observations.
    pub fn evaluate(&self, critic_obs: &[f32], batch: usize) -> RlResult<Vec<f32>> {
        let x = self.normalize_critic_obs(critic_obs);
        let mut out = Vec::new();
        self.critic.forward(&x, batch, &mut out)?;
        Ok(out)
    }

    /// Loss of one mini-batch and its gradient, added to `grads` (zero them first). The
    /// adaptive-KL step is not part of this (see [`Ppo::update`]).
    pub fn loss_and_grad(
        &mut self,
        mb: &MiniBatch<'_>,
        algo: &AlgorithmConfig,
        grads: &mut ActorCriticGrads,
    ) -> RlResult<LossTerms> {
        let b = mb.size;
        let a_dim = self.action_dim();
        let checks = [
            ("minibatch actions", mb.actions.len(), b * a_dim),
            ("minibatch old_log_probs", mb.old_log_probs.len(), b),
            ("minibatch target_values", mb.target_values.len(), b),
            ("minibatch returns", mb.returns.len(), b),
            ("minibatch advantages", mb.advantages.len(), b),
        ];
        for (what, got, expected) in checks {
            if got != expected {
                return Err(shape_err(what, expected, got));
            }
        }
        let inv_b = 1.0 / b.max(1) as f32;
        let sigma: Vec<f32> = self.std.iter().map(|s| s.max(MIN_STD)).collect();
        let log_sigma_sum: f32 = sigma.iter().map(|s| s.ln()).sum();
        let entropy = a_dim as f32 * (0.5 + HALF_LN_TAU) + log_sigma_sum;

        // Actor: surrogate gradient w.r.t. mu and sigma.
        let mu = self.actor.forward_train(mb.actor_obs, b)?.to_vec();
        let kl_rows = mb.kl_rows.min(b);
        let kl = if mb.old_mu.len() == b * a_dim && mb.old_sigma.len() == b * a_dim && kl_rows > 0 {
            let n = kl_rows * a_dim;
            mean_kl(&mu[..n], &sigma, &mb.old_mu[..n], &mb.old_sigma[..n], a_dim)
        } else {
            0.0
        };
        let mut grad_mu = vec![0.0f32; b * a_dim];
        let mut grad_sigma = vec![0.0f64; a_dim];
        let eps = algo.clip_param;
        let mut surrogate_sum = 0.0f64;
        for i in 0..b {
            let (Some(mu_i), Some(act_i), Some(gmu_i)) = (
                mu.get(i * a_dim..(i + 1) * a_dim),
                mb.actions.get(i * a_dim..(i + 1) * a_dim),
                grad_mu.get_mut(i * a_dim..(i + 1) * a_dim),
            ) else {
                return Err(shape_err("minibatch rows", b, i));
            };
            let mut sq = 0.0f32;
            for ((&m, &a), &s) in mu_i.iter().zip(act_i).zip(&sigma) {
                let z = (a - m) / s;
                sq += z * z;
            }
            let logp = -0.5 * sq - log_sigma_sum - a_dim as f32 * HALF_LN_TAU;
            let old = mb.old_log_probs.get(i).copied().unwrap_or(0.0);
            let adv = mb.advantages.get(i).copied().unwrap_or(0.0);
            let ratio = (logp - old).exp();
            let clipped = ratio.clamp(1.0 - eps, 1.0 + eps);
            let s1 = -adv * ratio;
            let s2 = -adv * clipped;
            surrogate_sum += s1.max(s2) as f64;
            let w1 = max_share(s1, s2);
            let inside = if ratio >= 1.0 - eps && ratio <= 1.0 + eps {
                1.0
            } else {
                0.0
            };
            let d_ratio = -adv * (w1 + (1.0 - w1) * inside);
            // (A zero upstream gradient stays zero even when the ratio overflowed to ∞.)
            let d_logp = if d_ratio == 0.0 {
                0.0
            } else {
                inv_b * d_ratio * ratio
            };
            for (((g, &m), &a), (s, gs)) in gmu_i
                .iter_mut()
                .zip(mu_i)
                .zip(act_i)
                .zip(sigma.iter().zip(grad_sigma.iter_mut()))
            {
                let diff = a - m;
                *g = d_logp * diff / (s * s);
                *gs += (d_logp * (diff * diff / (s * s * s) - 1.0 / s)) as f64;
            }
        }
        self.actor.backward(&grad_mu, &mut grads.actor)?;
        for ((g, &gs), (&raw, &s)) in grads
            .std
            .iter_mut()
            .zip(&grad_sigma)
            .zip(self.std.iter().zip(&sigma))
        {
            if raw >= MIN_STD {
                *g += gs as f32 - algo.entropy_coef / s;
            }
        }

        // Critic: (clipped) value loss.
        let values = self.critic.forward_train(mb.critic_obs, b)?.to_vec();
        let mut grad_v = vec![0.0f32; b];
        let mut value_sum = 0.0f64;
        for (i, gv) in grad_v.iter_mut().enumerate() {
            let (Some(&v), Some(&ret), Some(&old_v)) =
                (values.get(i), mb.returns.get(i), mb.target_values.get(i))
            else {
                return Err(shape_err("minibatch values", b, i));
            };
            let l1 = (v - ret) * (v - ret);
            let dl1 = 2.0 * (v - ret);
            let (loss, dloss) = if algo.use_clipped_value_loss {
                let delta = v - old_v;
                let vc = old_v + delta.clamp(-eps, eps);
                let l2 = (vc - ret) * (vc - ret);
                let inside = if delta >= -eps && delta <= eps {
                    1.0
                } else {
                    0.0
                };
                let dl2 = 2.0 * (vc - ret) * inside;
                let w1 = max_share(l1, l2);
                (l1.max(l2), w1 * dl1 + (1.0 - w1) * dl2)
            } else {
                (l1, dl1)
            };
            value_sum += loss as f64;
            *gv = algo.value_loss_coef * inv_b * dloss;
        }
        self.critic.backward(&grad_v, &mut grads.critic)?;

        let surrogate = (surrogate_sum / b.max(1) as f64) as f32;
        let value = (value_sum / b.max(1) as f64) as f32;
        Ok(LossTerms {
            surrogate,
            value,
            entropy,
            total: surrogate + algo.value_loss_coef * value - algo.entropy_coef * entropy,
            kl,
        })
    }
}

/// rsl_rl's KL estimate between the stored and current diagonal Gaussians, per sample:
/// `Σ_a ln(σ/σ_old + 1e-5) + (σ_old² + (μ_old − μ)²) / (2σ²) − ½`. Returns the batch mean.
pub fn mean_kl(mu: &[f32], sigma: &[f32], old_mu: &[f32], old_sigma: &[f32], a_dim: usize) -> f32 {
    if a_dim == 0 || mu.is_empty() {
        return 0.0;
    }
    let b = mu.len() / a_dim;
    let mut sum = 0.0f64;
    for i in 0..b {
        let mut kl = 0.0f32;
        for a in 0..a_dim {
            let j = i * a_dim + a;
            let (Some(&m), Some(&s), Some(&mo), Some(&so)) =
                (mu.get(j), sigma.get(a), old_mu.get(j), old_sigma.get(j))
            else {
                continue;
            };
            kl += (s / so + 1e-5).ln() + (so * so + (mo - m) * (mo - m)) / (2.0 * s * s) - 0.5;
        }
        sum += kl as f64;
    }
    (sum / b.max(1) as f64) as f32
}

/// rsl_rl's adaptive rule: `lr / 1.5` when `kl > 2·desired_kl`, `lr · 1.5` when
/// `0 < kl < desired_kl / 2`, else unchanged; clamped to `[min_learning_rate, max_learning_rate]`.
pub fn adapt_learning_rate(lr: f32, kl: f32, algo: &AlgorithmConfig) -> f32 {
    if kl > algo.desired_kl * 2.0 {
        (lr / 1.5).max(algo.min_learning_rate)
    } else if kl < algo.desired_kl / 2.0 && kl > 0.0 {
        (lr * 1.5).min(algo.max_learning_rate)
    } else {
        lr
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::config::PpoConfig;

    #[test]
    fn adaptive_learning_rate_rule() {
        let algo = AlgorithmConfig::default(); // desired 0.01, clamp [1e-5, 1e-2]
        assert_eq!(adapt_learning_rate(1e-3, 0.03, &algo), 1e-3 / 1.5); // 0.03 > 0.02
        assert_eq!(adapt_learning_rate(1e-3, 0.001, &algo), 1e-3 * 1.5); // 0.001 < 0.005
        assert_eq!(adapt_learning_rate(1e-3, 0.01, &algo), 1e-3); // inside the band
        assert_eq!(adapt_learning_rate(1e-3, 0.0, &algo), 1e-3); // kl = 0: unchanged
        assert_eq!(adapt_learning_rate(1.2e-5, 0.5, &algo), 1e-5); // 8e-6 clamped up
        assert_eq!(adapt_learning_rate(9e-3, 1e-4, &algo), 1e-2); // 1.35e-2 clamped down
    }

    fn tiny_update(adv_value: f32) -> (Vec<f32>, Vec<f32>, UpdateStats) {
        let mut cfg = PpoConfig::default();
        cfg.actor.hidden_dims = vec![4];
        cfg.critic.hidden_dims = vec![4];
        cfg.algorithm.num_mini_batches = 2;
        cfg.algorithm.num_learning_epochs = 2;
        let mut rng = Rng::seed_from_u64(3);
        let policy = ActorCritic::new(&cfg, 3, 3, 2, &mut rng);
        let before = policy.actor.params().to_vec();
        let mut st = RolloutStorage::new(4, 2, 3, 3, 2);
        st.actor_obs = (0..24).map(|i| i as f32 * 0.1).collect();
        st.critic_obs = st.actor_obs.clone();
        st.actions = (0..16).map(|i| (i as f32 * 0.37).sin()).collect();
        st.mu = vec![0.0; 16];
        st.sigma = vec![1.0; 16];
        st.log_probs = vec![-2.0; 8];
        st.values = vec![0.0; 8];
        st.returns = vec![1.0; 8];
        st.advantages = vec![adv_value; 8];
        st.step = 2;
        let mut ppo = Ppo::new(policy, cfg.algorithm.clone());
        let stats = ppo.update(&st, &mut rng).expect("update");
        (before, ppo.policy.actor.params().to_vec(), stats)
    }

    /// 4 envs × 2 steps, 3 observation and 2 action dims, asymmetric old σ.
    fn rollout(num_envs: usize) -> RolloutStorage {
        let n = num_envs * 2;
        let mut st = RolloutStorage::new(num_envs, 2, 3, 3, 2);
        st.actor_obs = (0..n * 3).map(|i| (i as f32 * 0.61).sin()).collect();
        st.critic_obs = (0..n * 3).map(|i| (i as f32 * 0.23).cos()).collect();
        st.actions = (0..n * 2).map(|i| (i as f32 * 0.37).sin()).collect();
        st.mu = (0..n * 2).map(|i| 0.2 * (i as f32 * 0.71).cos()).collect();
        st.sigma = (0..n).flat_map(|_| [0.5, 1.2]).collect();
        st.log_probs = (0..n).map(|i| -2.0 - 0.1 * i as f32).collect();
        st.values = (0..n).map(|i| 0.05 * i as f32).collect();
        st.returns = (0..n).map(|i| 1.0 + 0.1 * i as f32).collect();
        st.advantages = (0..n).map(|i| (i as f32 * 1.3).sin()).collect();
        st.step = 2;
        st
    }

    #[test]
    fn augmentation_equals_training_on_the_explicitly_mirrored_batch() {
        use crate::rl::symmetry::{SignedPermutation, Symmetry};
        let mut cfg = PpoConfig::default();
        cfg.actor.hidden_dims = vec![5];
        cfg.critic.hidden_dims = vec![5];
        cfg.algorithm.num_mini_batches = 1;
        cfg.algorithm.num_learning_epochs = 1;
        let mut rng = Rng::seed_from_u64(9);
        let policy = ActorCritic::new(&cfg, 3, 3, 2, &mut rng);
        // Observation mirror (a, b, c) → (−a, c, b); action mirror (u, v) → (v, u).
        let mirror_maps = || {
            Some(Symmetry {
                actor_obs: SignedPermutation::new(vec![0, 2, 1], vec![-1.0, 1.0, 1.0]).unwrap(),
                critic_obs: SignedPermutation::new(vec![0, 2, 1], vec![-1.0, 1.0, 1.0]).unwrap(),
                actions: SignedPermutation::new(vec![1, 0], vec![1.0, 1.0]).unwrap(),
            })
        };
        let st = rollout(4);
        // The same rollout with its mirror image appended as four more envs, written by hand.
        let mut big = rollout(8);
        let n = 8;
        big.actor_obs = st.actor_obs.clone();
        big.critic_obs = st.critic_obs.clone();
        for r in 0..n {
            let (a, c) = (
                &st.actor_obs[r * 3..r * 3 + 3],
                &st.critic_obs[r * 3..r * 3 + 3],
            );
            big.actor_obs.extend_from_slice(&[-a[0], a[2], a[1]]);
            big.critic_obs.extend_from_slice(&[-c[0], c[2], c[1]]);
        }
        big.actions = st.actions.clone();
        big.mu = st.mu.clone();
        big.sigma = st.sigma.clone();
        for r in 0..n {
            big.actions
                .extend_from_slice(&[st.actions[r * 2 + 1], st.actions[r * 2]]);
            big.mu.extend_from_slice(&[st.mu[r * 2 + 1], st.mu[r * 2]]);
            big.sigma
                .extend_from_slice(&[st.sigma[r * 2 + 1], st.sigma[r * 2]]);
        }
        for (dst, src) in [
            (&mut big.log_probs, &st.log_probs),
            (&mut big.values, &st.values),
            (&mut big.returns, &st.returns),
            (&mut big.advantages, &st.advantages),
        ] {
            *dst = src.iter().chain(src.iter()).copied().collect();
        }

        // A fixed learning rate for the equality: the adaptive rule reads the KL, which the
        // augmented update takes over the original samples only (checked below).
        cfg.algorithm.schedule = LrSchedule::Fixed;
        let mut algo = cfg.algorithm.clone();
        algo.symmetry.data_augmentation = true;
        let mut with_aug = Ppo::new(policy.clone(), algo.clone());
        let missing = with_aug
            .update(&st, &mut Rng::seed_from_u64(1))
            .unwrap_err()
            .to_string();
        assert!(missing.contains("mirror maps"), "{missing}");
        with_aug.symmetry = mirror_maps();
        let a = with_aug.update(&st, &mut Rng::seed_from_u64(1)).unwrap();
        let mut plain = Ppo::new(policy.clone(), cfg.algorithm.clone());
        let b = plain.update(&big, &mut Rng::seed_from_u64(1)).unwrap();
        assert_eq!(a.num_updates, 1);
        let close = |x: &[f32], y: &[f32]| x.iter().zip(y).all(|(p, q)| (p - q).abs() < 1e-5);
        assert!(close(
            with_aug.policy.actor.params(),
            plain.policy.actor.params()
        ));
        assert!(close(
            with_aug.policy.critic.params(),
            plain.policy.critic.params()
        ));
        assert!(close(&with_aug.policy.std, &plain.policy.std));
        assert!(
            (a.surrogate_loss - b.surrogate_loss).abs() < 1e-5,
            "{a:?} vs {b:?}"
        );
        // And it is a different update from the plain one on the original rollout alone.
        let mut alone = Ppo::new(policy.clone(), cfg.algorithm.clone());
        alone.update(&st, &mut Rng::seed_from_u64(1)).unwrap();
        assert!(!close(
            alone.policy.actor.params(),
            plain.policy.actor.params()
        ));
        // Adaptive schedule: the augmented update's KL is the original samples' KL (the same as
        // an update on the original rollout alone), not the whole batch's.
        let mut adaptive = algo.clone();
        adaptive.schedule = LrSchedule::Adaptive;
        let mut with_aug = Ppo::new(policy.clone(), adaptive.clone());
        with_aug.symmetry = mirror_maps();
        let ka = with_aug.update(&st, &mut Rng::seed_from_u64(1)).unwrap().kl;
        adaptive.symmetry.data_augmentation = false;
        let kb = Ppo::new(policy.clone(), adaptive.clone())
            .update(&st, &mut Rng::seed_from_u64(1))
            .unwrap()
            .kl;
        let kc = Ppo::new(policy, adaptive)
            .update(&big, &mut Rng::seed_from_u64(1))
            .unwrap()
            .kl;
        assert!(
            (ka - kb).abs() < 1e-7 && (ka - kc).abs() > 1e-4,
            "{ka} {kb} {kc}"
        );
    }

    #[test]
    fn nonfinite_gradients_are_skipped_and_counted() {
        let (before, after, stats) = tiny_update(1.0);
        assert_eq!(stats.num_updates, 4);
        assert_eq!(stats.skipped_nonfinite_steps, 0);
        assert_ne!(before, after, "finite data moves the parameters");
        let (before, after, stats) = tiny_update(f32::NAN);
        assert_eq!(stats.skipped_nonfinite_steps, 4);
        assert_eq!(
            before, after,
            "NaN advantages must not touch the parameters"
        );
        assert!(
            stats.surrogate_loss.is_nan(),
            "the NaN stays visible in the metrics"
        );
    }

    #[test]
    fn kl_of_identical_policies_is_zero_and_matches_closed_form() {
        // Same Gaussians: Σ ln(1 + 1e-5) ≈ 2e-5 for two dims (rsl_rl's 1e-5 guard).
        let kl = mean_kl(&[0.1, 0.2], &[0.5, 2.0], &[0.1, 0.2], &[0.5, 2.0], 2);
        assert!((kl - 2.0 * (1.0f32 + 1e-5).ln()).abs() < 1e-7);
        // One dim, σ = 1, σ_old = 2, μ − μ_old = 1: ln(0.5 + 1e-5) + (4 + 1)/2 − 0.5 = 1.30686.
        let kl = mean_kl(&[1.0], &[1.0], &[0.0], &[2.0], 1);
        assert!((kl - ((0.5f32 + 1e-5).ln() + 2.0)).abs() < 1e-6, "{kl}");
    }
}

/// What one PPO update reports (means over all mini-batch steps).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct UpdateStats {
    /// Mean value loss.
    pub value_loss: f32,
    /// Mean surrogate loss.
    pub surrogate_loss: f32,
    /// Mean policy entropy.
    pub entropy: f32,
    /// Mean KL between collection-time and current policy (adaptive schedule only, else 0).
    pub kl: f32,
    /// Learning rate after the update.
    pub learning_rate: f32,
    /// Mean gradient norm before clipping.
    pub grad_norm: f32,
    /// Gradient steps taken (mini-batches processed).
    pub num_updates: u32,
    /// Mini-batch steps whose gradient was not finite and that were therefore not applied.
    #[serde(default)]
    pub skipped_nonfinite_steps: u32,
}

/// The PPO learner: policy, optimiser and settings.
#[derive(Debug, Clone)]
pub struct Ppo {
    /// Actor, critic, std and normalisers.
    pub policy: ActorCritic,
    /// Adam over `[actor params, critic params, std]` in that order.
    pub optimizer: Adam,
    /// PPO settings.
    pub algo: AlgorithmConfig,
    /// The env's mirror maps, required when `algo.symmetry.data_augmentation` is on (the runner
    /// sets them from [`crate::rl::vec_env::VecEnv::symmetry`]).
    pub symmetry: Option<Symmetry>,
}

/// The rollout arrays a mini-batch is gathered from: the stored ones, or their mirror images.
struct RolloutView<'a> {
    actor_obs: &'a [f32],
    critic_obs: &'a [f32],
    actions: &'a [f32],
    mu: &'a [f32],
    sigma: &'a [f32],
}

/// The mirror image of the whole rollout, normalised with the same statistics as the original.
struct MirroredRollout {
    actor_obs: Vec<f32>,
    critic_obs: Vec<f32>,
    actions: Vec<f32>,
    mu: Vec<f32>,
    sigma: Vec<f32>,
}

impl MirroredRollout {
    fn new(sym: &Symmetry, policy: &ActorCritic, storage: &RolloutStorage) -> RlResult<Self> {
        sym.check_dims(
            storage.actor_obs_dim,
            storage.critic_obs_dim,
            storage.action_dim,
        )?;
        Ok(Self {
            actor_obs: policy.normalize_actor_obs(&sym.actor_obs.apply_rows(&storage.actor_obs)?),
            critic_obs: policy
                .normalize_critic_obs(&sym.critic_obs.apply_rows(&storage.critic_obs)?),
            actions: sym.actions.apply_rows(&storage.actions)?,
            mu: sym.actions.apply_rows(&storage.mu)?,
            sigma: sym.actions.permute_rows(&storage.sigma)?,
        })
    }
    fn view(&self) -> RolloutView<'_> {
        RolloutView {
            actor_obs: &self.actor_obs,
            critic_obs: &self.critic_obs,
            actions: &self.actions,
            mu: &self.mu,
            sigma: &self.sigma,
        }
    }
}

/// Appends the rows `idx` of `src` (`dim` values each) to `dst`.
fn gather_append(src: &[f32], idx: &[usize], dim: usize, dst: &mut Vec<f32>) -> RlResult<()> {
    for &i in idx {
        let row = src
            .get(i * dim..(i + 1) * dim)
            .ok_or_else(|| shape_err("rollout gather", (i + 1) * dim, src.len()))?;
        dst.extend_from_slice(row);
    }
    Ok(())
}

fn gather(src: &[f32], idx: &[usize], dim: usize, dst: &mut Vec<f32>) -> RlResult<()> {
    dst.clear();
    gather_append(src, idx, dim, dst)
}

impl Ppo {
    /// A learner around `policy` with a fresh Adam at `algo.learning_rate`.
    pub fn new(policy: ActorCritic, algo: AlgorithmConfig) -> Self {
        let optimizer = Adam::new(policy.num_params(), algo.learning_rate);
        Self {
            policy,
            optimizer,
            algo,
            symmetry: None,
        }
    }

    /// Runs `num_learning_epochs × num_mini_batches` gradient steps on a full storage whose
    /// returns were computed. One random permutation of the batch is drawn from `rng` and reused
    /// by every epoch (as rsl_rl's `mini_batch_generator` does); samples beyond
    /// `num_mini_batches · ⌊batch / num_mini_batches⌋` are skipped.
    pub fn update(&mut self, storage: &RolloutStorage, rng: &mut Rng) -> RlResult<UpdateStats> {
        let algo = self.algo.clone();
        let batch = storage.batch_size();
        let mb_size = batch / algo.num_mini_batches.max(1);
        if mb_size == 0 {
            return Err(shape_err(
                "rollout batch (≥ num_mini_batches samples)",
                algo.num_mini_batches,
                batch,
            ));
        }
        let a_dim = storage.action_dim;
        let da = storage.actor_obs_dim;
        let dc = storage.critic_obs_dim;
        // Normalise the whole rollout once with the current (frozen) statistics.
        let actor_obs = self.policy.normalize_actor_obs(&storage.actor_obs);
        let critic_obs = self.policy.normalize_critic_obs(&storage.critic_obs);
        let original = RolloutView {
            actor_obs: &actor_obs,
            critic_obs: &critic_obs,
            actions: &storage.actions,
            mu: &storage.mu,
            sigma: &storage.sigma,
        };
        let mirrored = if algo.symmetry.data_augmentation {
            let sym = self.symmetry.as_ref().ok_or_else(|| {
                RlError::Mirror(
                    "algorithm.symmetry.data_augmentation is on but the learner has no mirror maps"
                        .to_string(),
                )
            })?;
            Some(MirroredRollout::new(sym, &self.policy, storage)?)
        } else {
            None
        };
        let views: Vec<RolloutView<'_>> = std::iter::once(original)
            .chain(mirrored.as_ref().map(MirroredRollout::view))
            .collect();
        let copies = views.len();
        let perm = rng.permutation(mb_size * algo.num_mini_batches);
        let mut grads = self.policy.zero_grads();
        let mut stats = UpdateStats::default();
        let (mut ao, mut co, mut act, mut mu_old, mut sig_old) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut lp_old, mut v_old, mut ret, mut adv) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut sum_v, mut sum_s, mut sum_e, mut sum_kl, mut sum_gn) =
            (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for _epoch in 0..algo.num_learning_epochs {
            for m in 0..algo.num_mini_batches {
                let idx = perm
                    .get(m * mb_size..(m + 1) * mb_size)
                    .ok_or_else(|| shape_err("minibatch indices", (m + 1) * mb_size, perm.len()))?;
                for buf in [&mut ao, &mut co, &mut act, &mut mu_old, &mut sig_old] {
                    buf.clear();
                }
                for v in &views {
                    gather_append(v.actor_obs, idx, da, &mut ao)?;
                    gather_append(v.critic_obs, idx, dc, &mut co)?;
                    gather_append(v.actions, idx, a_dim, &mut act)?;
                    gather_append(v.mu, idx, a_dim, &mut mu_old)?;
                    gather_append(v.sigma, idx, a_dim, &mut sig_old)?;
                }
                gather(&storage.advantages, idx, 1, &mut adv)?;
                if algo.normalize_advantage_per_mini_batch {
                    normalize(&mut adv);
                }
                // A mirrored sample keeps its original's old log-probability, value, return and
                // advantage (module docs of `symmetry`).
                gather(&storage.log_probs, idx, 1, &mut lp_old)?;
                gather(&storage.values, idx, 1, &mut v_old)?;
                gather(&storage.returns, idx, 1, &mut ret)?;
                for buf in [&mut lp_old, &mut v_old, &mut ret, &mut adv] {
                    let n = buf.len();
                    for _ in 1..copies {
                        buf.extend_from_within(0..n);
                    }
                }
                let mb = MiniBatch {
                    size: mb_size * copies,
                    actor_obs: &ao,
                    critic_obs: &co,
                    actions: &act,
                    old_log_probs: &lp_old,
                    old_mu: &mu_old,
                    old_sigma: &sig_old,
                    target_values: &v_old,
                    returns: &ret,
                    advantages: &adv,
                    kl_rows: mb_size,
                };
                grads.zero();
                let terms = self.policy.loss_and_grad(&mb, &algo, &mut grads)?;
                // Adaptive learning rate from the KL of this mini-batch's forward pass; it only
                // affects the step below, as in rsl_rl.
                if algo.schedule == LrSchedule::Adaptive {
                    sum_kl += terms.kl as f64;
                    self.optimizer.lr = adapt_learning_rate(self.optimizer.lr, terms.kl, &algo);
                }
                let norm = clip_grad_norm(
                    &mut [&mut grads.actor, &mut grads.critic, &mut grads.std],
                    algo.max_grad_norm,
                );
                if norm.is_finite() {
                    let ActorCritic {
                        actor, critic, std, ..
                    } = &mut self.policy;
                    self.optimizer.step(&mut [
                        (actor.params_mut(), &grads.actor),
                        (critic.params_mut(), &grads.critic),
                        (std.as_mut_slice(), &grads.std),
                    ])?;
                } else {
                    // A NaN/∞ gradient would poison every parameter and both Adam moments;
                    // skip the step and report it instead (rsl_rl would apply it).
                    stats.skipped_nonfinite_steps += 1;
                }
                sum_v += terms.value as f64;
                sum_s += terms.surrogate as f64;
                sum_e += terms.entropy as f64;
                sum_gn += norm as f64;
                stats.num_updates += 1;
            }
        }
        let n = stats.num_updates.max(1) as f64;
        stats.value_loss = (sum_v / n) as f32;
        stats.surrogate_loss = (sum_s / n) as f32;
        stats.entropy = (sum_e / n) as f32;
        stats.kl = (sum_kl / n) as f32;
        stats.grad_norm = (sum_gn / n) as f32;
        stats.learning_rate = self.optimizer.lr;
        Ok(stats)
    }
}
