//! Rollout storage and generalised advantage estimation (rsl_rl `RolloutStorage`).
//!
//! All arrays are step-major then env-major: transition `(t, e)` of a `[T × N × d]` array starts
//! at `(t·N + e)·d`. Observations are stored raw; normalisation is applied at update time.

use crate::rl::error::{RlResult, shape_err};

/// One iteration's transitions.
#[derive(Debug, Clone)]
pub struct RolloutStorage {
    /// Envs per step (N).
    pub num_envs: usize,
    /// Steps per env (T).
    pub num_steps: usize,
    /// Actor observation width.
    pub actor_obs_dim: usize,
    /// Critic observation width.
    pub critic_obs_dim: usize,
    /// Action width.
    pub action_dim: usize,
    /// `[T × N × actor_obs_dim]` raw actor observations.
    pub actor_obs: Vec<f32>,
    /// `[T × N × critic_obs_dim]` raw critic observations.
    pub critic_obs: Vec<f32>,
    /// `[T × N × A]` sampled actions.
    pub actions: Vec<f32>,
    /// `[T × N]` rewards, time-out bootstrap already added.
    pub rewards: Vec<f32>,
    /// `[T × N]` 1 where the episode ended (terminated or timed out) after this step.
    pub dones: Vec<f32>,
    /// `[T × N]` value estimates of the observations acted on.
    pub values: Vec<f32>,
    /// `[T × N]` log-probabilities of the sampled actions.
    pub log_probs: Vec<f32>,
    /// `[T × N × A]` action means.
    pub mu: Vec<f32>,
    /// `[T × N × A]` action standard deviations.
    pub sigma: Vec<f32>,
    /// `[T × N]` GAE returns (after [`RolloutStorage::compute_returns`]).
    pub returns: Vec<f32>,
    /// `[T × N]` advantages (normalised when asked).
    pub advantages: Vec<f32>,
    /// Transitions stored so far this iteration.
    pub step: usize,
}

/// One step's transition for all envs.
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    /// `[N × actor_obs_dim]`.
    pub actor_obs: &'a [f32],
    /// `[N × critic_obs_dim]`.
    pub critic_obs: &'a [f32],
    /// `[N × A]`.
    pub actions: &'a [f32],
    /// `[N]` (bootstrap included).
    pub rewards: &'a [f32],
    /// `[N]` 0/1.
    pub dones: &'a [f32],
    /// `[N]`.
    pub values: &'a [f32],
    /// `[N]`.
    pub log_probs: &'a [f32],
    /// `[N × A]`.
    pub mu: &'a [f32],
    /// `[N × A]`.
    pub sigma: &'a [f32],
}

fn put(dst: &mut [f32], step: usize, src: &[f32], what: &str) -> RlResult<()> {
    let n = src.len();
    let d = dst
        .get_mut(step * n..(step + 1) * n)
        .ok_or_else(|| shape_err(what, n, 0))?;
    d.copy_from_slice(src);
    Ok(())
}

impl RolloutStorage {
    /// Zeroed storage.
    pub fn new(
        num_envs: usize,
        num_steps: usize,
        actor_obs_dim: usize,
        critic_obs_dim: usize,
        action_dim: usize,
    ) -> Self {
        let tn = num_envs * num_steps;
        Self {
            num_envs,
            num_steps,
            actor_obs_dim,
            critic_obs_dim,
            action_dim,
            actor_obs: vec![0.0; tn * actor_obs_dim],
            critic_obs: vec![0.0; tn * critic_obs_dim],
            actions: vec![0.0; tn * action_dim],
            rewards: vec![0.0; tn],
            dones: vec![0.0; tn],
            values: vec![0.0; tn],
            log_probs: vec![0.0; tn],
            mu: vec![0.0; tn * action_dim],
            sigma: vec![0.0; tn * action_dim],
            returns: vec![0.0; tn],
            advantages: vec![0.0; tn],
            step: 0,
        }
    }

    /// Samples per iteration (`T·N`).
    pub fn batch_size(&self) -> usize {
        self.num_envs * self.num_steps
    }

    /// Appends one step; errors when full or on a shape mismatch.
    pub fn add(&mut self, t: &Transition<'_>) -> RlResult<()> {
        if self.step >= self.num_steps {
            return Err(shape_err(
                "rollout storage steps (full)",
                self.num_steps,
                self.step + 1,
            ));
        }
        let n = self.num_envs;
        let checks = [
            (
                "transition actor_obs",
                t.actor_obs.len(),
                n * self.actor_obs_dim,
            ),
            (
                "transition critic_obs",
                t.critic_obs.len(),
                n * self.critic_obs_dim,
            ),
            ("transition actions", t.actions.len(), n * self.action_dim),
            ("transition rewards", t.rewards.len(), n),
            ("transition dones", t.dones.len(), n),
            ("transition values", t.values.len(), n),
            ("transition log_probs", t.log_probs.len(), n),
            ("transition mu", t.mu.len(), n * self.action_dim),
            ("transition sigma", t.sigma.len(), n * self.action_dim),
        ];
        for (what, got, expected) in checks {
            if got != expected {
                return Err(shape_err(what, expected, got));
            }
        }
        let s = self.step;
        put(&mut self.actor_obs, s, t.actor_obs, "actor_obs")?;
        put(&mut self.critic_obs, s, t.critic_obs, "critic_obs")?;
        put(&mut self.actions, s, t.actions, "actions")?;
        put(&mut self.rewards, s, t.rewards, "rewards")?;
        put(&mut self.dones, s, t.dones, "dones")?;
        put(&mut self.values, s, t.values, "values")?;
        put(&mut self.log_probs, s, t.log_probs, "log_probs")?;
        put(&mut self.mu, s, t.mu, "mu")?;
        put(&mut self.sigma, s, t.sigma, "sigma")?;
        self.step += 1;
        Ok(())
    }

    /// Empties the storage for the next iteration.
    pub fn clear(&mut self) {
        self.step = 0;
    }

    /// GAE returns and advantages from `last_values` (`[N]`, the value of the observation after
    /// the last step); optionally normalises advantages over the whole rollout
    /// (`(A − mean) / (std_unbiased + 1e-8)`).
    pub fn compute_returns(
        &mut self,
        last_values: &[f32],
        gamma: f32,
        lam: f32,
        normalize_advantages: bool,
    ) -> RlResult<()> {
        let (ret, adv) = compute_gae(
            &self.rewards,
            &self.dones,
            &self.values,
            last_values,
            self.num_envs,
            gamma,
            lam,
        )?;
        self.returns = ret;
        self.advantages = adv;
        if normalize_advantages {
            normalize(&mut self.advantages);
        }
        Ok(())
    }
}

/// `(x − mean) / (std + 1e-8)` with the unbiased std (PyTorch's `Tensor.std()`), f64 moments.
pub fn normalize(x: &mut [f32]) {
    let n = x.len();
    if n == 0 {
        return;
    }
    let mean = x.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
    let denom = (n.max(2) - 1) as f64;
    let var = x.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / denom;
    let std = var.sqrt();
    x.iter_mut()
        .for_each(|v| *v = ((*v as f64 - mean) / (std + 1e-8)) as f32);
}

/// rsl_rl's GAE over `[T × N]` arrays: for `t = T−1 … 0`,
/// `δ_t = r_t + γ·(1 − d_t)·V_{t+1} − V_t`, `A_t = δ_t + γλ·(1 − d_t)·A_{t+1}`,
/// `R_t = A_t + V_t`, with `V_T = last_values`. Returns `(returns, advantages)`.
pub fn compute_gae(
    rewards: &[f32],
    dones: &[f32],
    values: &[f32],
    last_values: &[f32],
    num_envs: usize,
    gamma: f32,
    lam: f32,
) -> RlResult<(Vec<f32>, Vec<f32>)> {
    let tn = rewards.len();
    if num_envs == 0 || tn % num_envs != 0 {
        return Err(shape_err(
            "gae rewards (multiple of num_envs)",
            num_envs,
            tn,
        ));
    }
    if dones.len() != tn {
        return Err(shape_err("gae dones", tn, dones.len()));
    }
    if values.len() != tn {
        return Err(shape_err("gae values", tn, values.len()));
    }
    if last_values.len() != num_envs {
        return Err(shape_err("gae last_values", num_envs, last_values.len()));
    }
    let t_len = tn / num_envs;
    let mut returns = vec![0.0f32; tn];
    let mut advantages = vec![0.0f32; tn];
    for e in 0..num_envs {
        let mut adv = 0.0f32;
        for t in (0..t_len).rev() {
            let i = t * num_envs + e;
            let next_value = if t + 1 == t_len {
                last_values.get(e).copied().unwrap_or(0.0)
            } else {
                values.get(i + num_envs).copied().unwrap_or(0.0)
            };
            let (Some(&r), Some(&d), Some(&v)) = (rewards.get(i), dones.get(i), values.get(i))
            else {
                continue;
            };
            let not_done = 1.0 - d;
            let delta = r + not_done * gamma * next_value - v;
            adv = delta + not_done * gamma * lam * adv;
            if let (Some(ret), Some(a)) = (returns.get_mut(i), advantages.get_mut(i)) {
                *ret = adv + v;
                *a = *ret - v;
            }
        }
    }
    Ok((returns, advantages))
}
