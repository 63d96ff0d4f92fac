//! The on-policy driver (rsl_rl `OnPolicyRunner`): collects `num_steps_per_env` steps from a
//! [`VecEnv`], computes GAE returns, runs the PPO update, tracks episode statistics and reports
//! [`IterationMetrics`] per iteration.
//!
//! Determinism: all randomness (initial weights, action noise, mini-batch permutations) comes
//! from one [`Rng`] seeded with the runner seed; every reduction runs in a fixed order, so the
//! same seed, env and thread count give bit-identical training.

use std::collections::VecDeque;
use std::ops::ControlFlow;
use std::time::Instant;

use crate::rl::config::PpoConfig;
use crate::rl::error::{RlError, RlResult, shape_err};
use crate::rl::ppo::{ActorCritic, MIN_STD, Ppo, UpdateStats};
use crate::rl::rng::Rng;
use crate::rl::storage::{RolloutStorage, Transition};
use crate::rl::vec_env::{EnvSpec, VecEnv};

/// Episodes kept for the reward/length means (rsl_rl: 100).
pub const EPISODE_WINDOW: usize = 100;

/// What one iteration reports.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IterationMetrics {
    /// Iterations completed, this one included (1-based).
    pub iteration: u32,
    /// Env steps (transitions over all envs) so far.
    pub total_env_steps: u64,
    /// PPO losses, KL, learning rate and gradient norm of this iteration's update.
    pub update: UpdateStats,
    /// Mean action std after the update.
    pub mean_action_std: f32,
    /// Mean undiscounted return over the last [`EPISODE_WINDOW`] finished episodes.
    pub mean_episode_reward: Option<f64>,
    /// Mean length (policy steps) over the last [`EPISODE_WINDOW`] finished episodes.
    pub mean_episode_length: Option<f64>,
    /// Episodes that ended during this iteration.
    pub episodes_finished: u32,
    /// Mean per-step reward over this iteration's rollout (without the time-out bootstrap).
    pub mean_step_reward: f64,
    /// Scalars from [`VecEnv::drain_log`].
    pub env_log: Vec<(String, f64)>,
    /// Seconds spent collecting the rollout (env steps + acting + storage).
    pub collection_secs: f64,
    /// Of `collection_secs`, the seconds spent inside [`VecEnv::step`] (sim, MPC, rewards).
    pub env_step_secs: f64,
    /// Seconds spent computing returns and updating.
    pub learn_secs: f64,
    /// Env steps per second over the whole iteration.
    pub steps_per_sec: f64,
}

/// Per-env running episode sums and the recent-episode windows.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EpisodeTracker {
    /// Current episode's return per env.
    pub cur_reward: Vec<f64>,
    /// Current episode's length per env.
    pub cur_length: Vec<u32>,
    /// Returns of the last finished episodes (oldest first).
    pub rewards: VecDeque<f64>,
    /// Lengths of the last finished episodes (oldest first).
    pub lengths: VecDeque<f64>,
}

impl EpisodeTracker {
    fn new(num_envs: usize) -> Self {
        Self {
            cur_reward: vec![0.0; num_envs],
            cur_length: vec![0; num_envs],
            rewards: VecDeque::new(),
            lengths: VecDeque::new(),
        }
    }

    fn mean(q: &VecDeque<f64>) -> Option<f64> {
        (!q.is_empty()).then(|| q.iter().sum::<f64>() / q.len() as f64)
    }
}

/// PPO training driver over a [`VecEnv`].
#[derive(Debug, Clone)]
pub struct OnPolicyRunner {
    pub(crate) config: PpoConfig,
    pub(crate) spec: EnvSpec,
    pub(crate) seed: u64,
    pub(crate) ppo: Ppo,
    pub(crate) storage: RolloutStorage,
    pub(crate) rng: Rng,
    pub(crate) iteration: u32,
    pub(crate) total_env_steps: u64,
    pub(crate) env_started: bool,
    pub(crate) episodes: EpisodeTracker,
}

fn group_dim(spec: &EnvSpec, group: &str, field: &str) -> RlResult<usize> {
    spec.group(group)
        .map(|g| g.dim)
        .ok_or_else(|| RlError::MissingObsGroup {
            group: group.to_string(),
            field: field.to_string(),
            available: spec
                .obs_groups
                .iter()
                .map(|g| g.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })
}

impl OnPolicyRunner {
    /// A runner for envs shaped like `env_spec`; validates `config` and draws the initial
    /// weights from `seed`.
    pub fn new(env_spec: &EnvSpec, config: PpoConfig, seed: u64) -> RlResult<Self> {
        config.validate()?;
        let da = group_dim(env_spec, &config.actor_obs_group, "actor_obs_group")?;
        let dc = group_dim(env_spec, &config.critic_obs_group, "critic_obs_group")?;
        if env_spec.num_envs == 0 {
            return Err(RlError::EnvMismatch(
                "env spec has num_envs = 0".to_string(),
            ));
        }
        if env_spec.action_dim == 0 {
            return Err(RlError::EnvMismatch(
                "env spec has action_dim = 0".to_string(),
            ));
        }
        let mut rng = Rng::seed_from_u64(seed);
        let policy = ActorCritic::new(&config, da, dc, env_spec.action_dim, &mut rng);
        let storage = RolloutStorage::new(
            env_spec.num_envs,
            config.num_steps_per_env,
            da,
            dc,
            env_spec.action_dim,
        );
        Ok(Self {
            ppo: Ppo::new(policy, config.algorithm.clone()),
            storage,
            rng,
            iteration: 0,
            total_env_steps: 0,
            env_started: false,
            episodes: EpisodeTracker::new(env_spec.num_envs),
            spec: env_spec.clone(),
            config,
            seed,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PpoConfig {
        &self.config
    }

    /// The env spec the runner was built for.
    pub fn env_spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// Iterations completed.
    pub fn iteration(&self) -> u32 {
        self.iteration
    }

    /// Env steps collected so far.
    pub fn total_env_steps(&self) -> u64 {
        self.total_env_steps
    }

    /// The seed the runner was created with.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The actor-critic.
    pub fn policy(&self) -> &ActorCritic {
        &self.ppo.policy
    }

    /// The PPO learner (policy, optimiser, settings).
    pub fn ppo(&self) -> &Ppo {
        &self.ppo
    }

    /// Current learning rate.
    pub fn learning_rate(&self) -> f32 {
        self.ppo.optimizer.lr
    }

    /// The rollout storage of the last iteration (returns and advantages included).
    pub fn storage(&self) -> &RolloutStorage {
        &self.storage
    }

    /// Episode statistics.
    pub fn episodes(&self) -> &EpisodeTracker {
        &self.episodes
    }

    /// Deterministic actions (Gaussian means) for raw actor observations `[batch × dim]`.
    pub fn act_inference(&self, actor_obs: &[f32], batch: usize) -> RlResult<Vec<f32>> {
        self.ppo.policy.act_inference(actor_obs, batch)
    }

    /// Tells the runner that the env has been reset (e.g. by the caller or from a restored
    /// env state), so the next iteration does not call [`VecEnv::reset_all`].
    pub fn mark_env_started(&mut self) {
        self.env_started = true;
    }

    fn check_env(&self, env: &dyn VecEnv) -> RlResult<()> {
        let s = env.spec();
        if s.num_envs != self.spec.num_envs || s.action_dim != self.spec.action_dim {
            return Err(RlError::EnvMismatch(format!(
                "runner built for {} envs × {} actions, env has {} × {}",
                self.spec.num_envs, self.spec.action_dim, s.num_envs, s.action_dim
            )));
        }
        for (field, group, dim) in [
            (
                "actor_obs_group",
                &self.config.actor_obs_group,
                self.storage.actor_obs_dim,
            ),
            (
                "critic_obs_group",
                &self.config.critic_obs_group,
                self.storage.critic_obs_dim,
            ),
        ] {
            let d = group_dim(s, group, field)?;
            if d != dim {
                return Err(RlError::EnvMismatch(format!(
                    "observation group `{group}` has dim {d}, runner expects {dim}"
                )));
            }
        }
        Ok(())
    }

    /// One iteration: collect a rollout, compute returns, update. Resets the env (from the
    /// runner seed plus the iteration) before the first iteration unless told otherwise with
    /// [`OnPolicyRunner::mark_env_started`].
    pub fn learn_iteration(&mut self, env: &mut dyn VecEnv) -> RlResult<IterationMetrics> {
        self.check_env(env)?;
        if self.config.algorithm.symmetry.data_augmentation && self.ppo.symmetry.is_none() {
            let sym = env.symmetry().map_err(|why| {
                RlError::Mirror(format!(
                    "algorithm.symmetry.data_augmentation = true, but {why}"
                ))
            })?;
            sym.check_dims(
                self.storage.actor_obs_dim,
                self.storage.critic_obs_dim,
                self.spec.action_dim,
            )?;
            self.ppo.symmetry = Some(sym);
        }
        if !self.env_started {
            env.reset_all(self.seed.wrapping_add(self.iteration as u64));
            self.env_started = true;
        }
        let t0 = Instant::now();
        let n = self.spec.num_envs;
        let a_dim = self.spec.action_dim;
        let gamma = self.config.algorithm.gamma;
        let actor_group = self.config.actor_obs_group.clone();
        let critic_group = self.config.critic_obs_group.clone();
        let mut actions = vec![0.0f32; n * a_dim];
        let mut log_probs = vec![0.0f32; n];
        let mut sigma_rows = vec![0.0f32; n * a_dim];
        let mut rewards = vec![0.0f32; n];
        let mut dones = vec![0.0f32; n];
        let mut reward_sum = 0.0f64;
        let mut episodes_finished = 0u32;
        let mut env_step_secs = 0.0f64;
        self.storage.clear();
        let normalizing = self.ppo.policy.actor_normalizer.is_some()
            || self.ppo.policy.critic_normalizer.is_some();
        let (mut next_actor_obs, mut next_critic_obs) = (Vec::new(), Vec::new());
        for _ in 0..self.config.num_steps_per_env {
            let obs_a = obs(env, &actor_group, n * self.storage.actor_obs_dim)?;
            let obs_c = obs(env, &critic_group, n * self.storage.critic_obs_dim)?;
            let policy = &self.ppo.policy;
            let mu = policy.act_inference(&obs_a, n)?;
            let values = policy.evaluate(&obs_c, n)?;
            let sigma: Vec<f32> = policy.std.iter().map(|s| s.max(MIN_STD)).collect();
            let log_sigma_sum: f32 = sigma.iter().map(|s| s.ln()).sum();
            for e in 0..n {
                let mut sq = 0.0f32;
                for a in 0..a_dim {
                    let j = e * a_dim + a;
                    let (Some(&m), Some(&s), Some(act), Some(sr)) = (
                        mu.get(j),
                        sigma.get(a),
                        actions.get_mut(j),
                        sigma_rows.get_mut(j),
                    ) else {
                        return Err(shape_err("action buffers", n * a_dim, j));
                    };
                    let z = self.rng.normal_f32();
                    *act = m + s * z;
                    *sr = s;
                    let zz = (*act - m) / s;
                    sq += zz * zz;
                }
                if let Some(lp) = log_probs.get_mut(e) {
                    *lp = -0.5 * sq - log_sigma_sum - a_dim as f32 * 0.918_938_5;
                }
            }
            let t_env = Instant::now();
            let step = env.step(&actions);
            env_step_secs += t_env.elapsed().as_secs_f64();
            if step.rewards.len() != n || step.terminated.len() != n || step.truncated.len() != n {
                return Err(shape_err("env step result", n, step.rewards.len()));
            }
            for e in 0..n {
                let (Some(&r), Some(&term), Some(&trunc), Some(&v)) = (
                    step.rewards.get(e),
                    step.terminated.get(e),
                    step.truncated.get(e),
                    values.get(e),
                ) else {
                    continue;
                };
                reward_sum += r as f64;
                // rsl_rl: bootstrap time-outs with the value of the observation acted on.
                let boot = if trunc { gamma * v } else { 0.0 };
                if let (Some(rr), Some(d)) = (rewards.get_mut(e), dones.get_mut(e)) {
                    *rr = r + boot;
                    *d = if term || trunc { 1.0 } else { 0.0 };
                }
                if let (Some(cr), Some(cl)) = (
                    self.episodes.cur_reward.get_mut(e),
                    self.episodes.cur_length.get_mut(e),
                ) {
                    *cr += r as f64;
                    *cl += 1;
                    if term || trunc {
                        self.episodes.rewards.push_back(*cr);
                        self.episodes.lengths.push_back(*cl as f64);
                        *cr = 0.0;
                        *cl = 0;
                        episodes_finished += 1;
                    }
                }
            }
            while self.episodes.rewards.len() > EPISODE_WINDOW {
                self.episodes.rewards.pop_front();
            }
            while self.episodes.lengths.len() > EPISODE_WINDOW {
                self.episodes.lengths.pop_front();
            }
            self.storage.add(&Transition {
                actor_obs: &obs_a,
                critic_obs: &obs_c,
                actions: &actions,
                rewards: &rewards,
                dones: &dones,
                values: &values,
                log_probs: &log_probs,
                mu: &mu,
                sigma: &sigma_rows,
            })?;
            // The normalisers learn from the observations that follow each step (rsl_rl's
            // data), but only after the update: the rollout's actions, means and
            // log-probabilities were taken with this iteration's statistics, and the update
            // re-normalises the stored raw observations, so changing the statistics before
            // it would show PPO a policy change that no gradient step made (KL ≈ 2e-2 on the
            // first update of a fresh CartPole run, enough for the adaptive schedule to cut
            // the learning rate; test `first_update_forward_pass_sees_the_collection_policy`).
            if normalizing {
                next_actor_obs.extend_from_slice(&obs(
                    env,
                    &actor_group,
                    n * self.storage.actor_obs_dim,
                )?);
                next_critic_obs.extend_from_slice(&obs(
                    env,
                    &critic_group,
                    n * self.storage.critic_obs_dim,
                )?);
            }
        }
        let collection_secs = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let obs_c = obs(env, &critic_group, n * self.storage.critic_obs_dim)?;
        let last_values = self.ppo.policy.evaluate(&obs_c, n)?;
        self.storage.compute_returns(
            &last_values,
            gamma,
            self.config.algorithm.lam,
            !self.config.algorithm.normalize_advantage_per_mini_batch,
        )?;
        let update = self.ppo.update(&self.storage, &mut self.rng)?;
        if let Some(nm) = self.ppo.policy.actor_normalizer.as_mut() {
            nm.update(&next_actor_obs);
        }
        if let Some(nm) = self.ppo.policy.critic_normalizer.as_mut() {
            nm.update(&next_critic_obs);
        }
        let learn_secs = t1.elapsed().as_secs_f64();
        let steps = (n * self.config.num_steps_per_env) as u64;
        self.total_env_steps += steps;
        self.iteration += 1;
        let std = &self.ppo.policy.std;
        Ok(IterationMetrics {
            iteration: self.iteration,
            total_env_steps: self.total_env_steps,
            update,
            mean_action_std: std.iter().sum::<f32>() / std.len().max(1) as f32,
            mean_episode_reward: EpisodeTracker::mean(&self.episodes.rewards),
            mean_episode_length: EpisodeTracker::mean(&self.episodes.lengths),
            episodes_finished,
            mean_step_reward: reward_sum / steps.max(1) as f64,
            env_log: env.drain_log(),
            collection_secs,
            env_step_secs,
            learn_secs,
            steps_per_sec: steps as f64 / (collection_secs + learn_secs).max(1e-9),
        })
    }

    /// Runs `num_iterations` iterations, calling `on_iteration` after each; the callback may
    /// save checkpoints, change the env, or stop early with `ControlFlow::Break(())`.
    /// Returns the metrics of the last iteration run.
    pub fn learn<F>(
        &mut self,
        env: &mut dyn VecEnv,
        num_iterations: u32,
        mut on_iteration: F,
    ) -> RlResult<Option<IterationMetrics>>
    where
        F: FnMut(&IterationMetrics, &mut OnPolicyRunner, &mut dyn VecEnv) -> ControlFlow<()>,
    {
        let mut last = None;
        for _ in 0..num_iterations {
            let m = self.learn_iteration(env)?;
            let flow = on_iteration(&m, self, env);
            last = Some(m);
            if flow.is_break() {
                break;
            }
        }
        Ok(last)
    }
}

fn obs(env: &dyn VecEnv, group: &str, expected: usize) -> RlResult<Vec<f32>> {
    let o = env
        .observations(group)
        .ok_or_else(|| RlError::MissingObsGroup {
            group: group.to_string(),
            field: "observations".to_string(),
            available: env
                .spec()
                .obs_groups
                .iter()
                .map(|g| g.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })?;
    if o.len() != expected {
        return Err(shape_err(
            &format!("observations `{group}`"),
            expected,
            o.len(),
        ));
    }
    Ok(o.to_vec())
}
