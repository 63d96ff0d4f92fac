//! A vectorised classic-control task for testing learners: CartPole with a continuous force
//! action (the Gym/Barto–Sutton–Anderson dynamics, explicit Euler, τ = 0.02 s).
//!
//! - Action `[1]`: force = `clamp(a, −1, 1) · 10 N` on the cart.
//! - Observation group `actor` `[4]`: cart position (m), cart velocity (m/s), pole angle (rad,
//!   0 = upright), pole angular velocity (rad/s).
//! - Observation group `critic` `[5]`: the actor's four plus the privileged episode-time fraction
//!   `step / max_episode_steps` (lets the critic see the coming time-out).
//! - Reward 1 per step (the terminal step included); termination when `|θ| > 12°` or
//!   `|x| > 2.4 m`; time-out after `max_episode_steps`. The best return is `max_episode_steps`.
//! - Reset: all four states uniform in `[−0.05, 0.05]`, drawn from a per-env RNG seeded from
//!   the reset seed and the env index.

use crate::rl::rng::{Rng, RngState};
use crate::rl::vec_env::{EnvSpec, ObsGroupSpec, StepResult, VecEnv};

const GRAVITY_MPS2: f32 = 9.8;
const CART_MASS_KG: f32 = 1.0;
const POLE_MASS_KG: f32 = 0.1;
const POLE_HALF_LENGTH_M: f32 = 0.5;
const FORCE_MAX_N: f32 = 10.0;
const DT_SECS: f32 = 0.02;
const THETA_LIMIT_RAD: f32 = 12.0 * std::f32::consts::PI / 180.0;
const X_LIMIT_M: f32 = 2.4;

/// `num_envs` independent cart-poles.
#[derive(Debug, Clone)]
pub struct CartPole {
    spec: EnvSpec,
    /// `[N × 4]`: x, ẋ, θ, θ̇.
    state: Vec<f32>,
    steps: Vec<u32>,
    rngs: Vec<Rng>,
    actor_obs: Vec<f32>,
    critic_obs: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    log_terminated: u64,
    log_truncated: u64,
}

impl CartPole {
    /// `num_envs` cart-poles with episodes of `max_episode_steps` steps, reset from seed 0.
    pub fn new(num_envs: usize, max_episode_steps: u32) -> Self {
        let spec = EnvSpec {
            num_envs,
            action_dim: 1,
            obs_groups: vec![
                ObsGroupSpec {
                    name: "actor".to_string(),
                    dim: 4,
                    terms: vec![
                        ("cart_pos_m".to_string(), 1),
                        ("cart_vel_mps".to_string(), 1),
                        ("pole_angle_rad".to_string(), 1),
                        ("pole_ang_vel_radps".to_string(), 1),
                    ],
                },
                ObsGroupSpec {
                    name: "critic".to_string(),
                    dim: 5,
                    terms: vec![
                        ("cart_pos_m".to_string(), 1),
                        ("cart_vel_mps".to_string(), 1),
                        ("pole_angle_rad".to_string(), 1),
                        ("pole_ang_vel_radps".to_string(), 1),
                        ("episode_time_fraction".to_string(), 1),
                    ],
                },
            ],
            step_dt_secs: DT_SECS,
            max_episode_steps,
        };
        let mut env = Self {
            spec,
            state: vec![0.0; num_envs * 4],
            steps: vec![0; num_envs],
            rngs: Vec::new(),
            actor_obs: vec![0.0; num_envs * 4],
            critic_obs: vec![0.0; num_envs * 5],
            rewards: vec![0.0; num_envs],
            terminated: vec![false; num_envs],
            truncated: vec![false; num_envs],
            log_terminated: 0,
            log_truncated: 0,
        };
        env.reset_all(0);
        env
    }

    fn reset_env(&mut self, e: usize) {
        let (Some(rng), Some(s), Some(step)) = (
            self.rngs.get_mut(e),
            self.state.get_mut(e * 4..e * 4 + 4),
            self.steps.get_mut(e),
        ) else {
            return;
        };
        for v in s.iter_mut() {
            *v = rng.uniform_range_f32(-0.05, 0.05);
        }
        *step = 0;
    }

    fn write_obs(&mut self) {
        let max = self.spec.max_episode_steps.max(1) as f32;
        for e in 0..self.spec.num_envs {
            let (Some(s), Some(a), Some(c), Some(&k)) = (
                self.state.get(e * 4..e * 4 + 4),
                self.actor_obs.get_mut(e * 4..e * 4 + 4),
                self.critic_obs.get_mut(e * 5..e * 5 + 5),
                self.steps.get(e),
            ) else {
                continue;
            };
            a.copy_from_slice(s);
            if let Some(c4) = c.get_mut(..4) {
                c4.copy_from_slice(s);
            }
            if let Some(t) = c.get_mut(4) {
                *t = k as f32 / max;
            }
        }
    }
}

impl CartPole {
    /// The rewards and done flags of the last [`VecEnv::step`] (for wrapper envs).
    pub fn step_result(&self) -> StepResult<'_> {
        StepResult {
            rewards: &self.rewards,
            terminated: &self.terminated,
            truncated: &self.truncated,
        }
    }
}

impl VecEnv for CartPole {
    /// Reflection through the track's centre: x, ẋ, θ, θ̇ and the force all change sign; the
    /// critic's episode-time fraction does not.
    fn symmetry(&self) -> Result<crate::rl::symmetry::Symmetry, String> {
        use crate::rl::symmetry::{SignedPermutation, Symmetry};
        let neg = |n: usize, keep: usize| {
            SignedPermutation::new(
                (0..n + keep).collect(),
                (0..n + keep)
                    .map(|i| if i < n { -1.0 } else { 1.0 })
                    .collect(),
            )
        };
        Ok(Symmetry {
            actor_obs: neg(4, 0).map_err(|e| e.to_string())?,
            critic_obs: neg(4, 1).map_err(|e| e.to_string())?,
            actions: neg(1, 0).map_err(|e| e.to_string())?,
        })
    }

    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset_all(&mut self, seed: u64) {
        let n = self.spec.num_envs;
        self.rngs = (0..n)
            .map(|e| Rng::seed_from_u64(seed ^ (e as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)))
            .collect();
        for e in 0..n {
            self.reset_env(e);
        }
        self.write_obs();
    }

    fn observations(&self, group: &str) -> Option<&[f32]> {
        match group {
            "actor" => Some(&self.actor_obs),
            "critic" => Some(&self.critic_obs),
            _ => None,
        }
    }

    fn step(&mut self, actions: &[f32]) -> StepResult<'_> {
        let total_mass = CART_MASS_KG + POLE_MASS_KG;
        let pole_ml = POLE_MASS_KG * POLE_HALF_LENGTH_M;
        for e in 0..self.spec.num_envs {
            let a = actions.get(e).copied().unwrap_or(0.0);
            let a = if a.is_finite() {
                a.clamp(-1.0, 1.0)
            } else {
                0.0
            };
            let force = a * FORCE_MAX_N;
            let Some(s) = self
                .state
                .get_mut(e * 4..e * 4 + 4)
                .and_then(|s| <&mut [f32; 4]>::try_from(s).ok())
            else {
                continue;
            };
            let [x, x_dot, th, th_dot] = [s[0], s[1], s[2], s[3]];
            let (sin, cos) = th.sin_cos();
            let temp = (force + pole_ml * th_dot * th_dot * sin) / total_mass;
            let th_acc = (GRAVITY_MPS2 * sin - cos * temp)
                / (POLE_HALF_LENGTH_M * (4.0 / 3.0 - POLE_MASS_KG * cos * cos / total_mass));
            let x_acc = temp - pole_ml * th_acc * cos / total_mass;
            s[0] = x + DT_SECS * x_dot;
            s[1] = x_dot + DT_SECS * x_acc;
            s[2] = th + DT_SECS * th_dot;
            s[3] = th_dot + DT_SECS * th_acc;
            let fell = s[0].abs() > X_LIMIT_M || s[2].abs() > THETA_LIMIT_RAD;
            let step = self.steps.get(e).copied().unwrap_or(0) + 1;
            if let Some(k) = self.steps.get_mut(e) {
                *k = step;
            }
            let timed_out = !fell && step >= self.spec.max_episode_steps;
            if let (Some(r), Some(t), Some(u)) = (
                self.rewards.get_mut(e),
                self.terminated.get_mut(e),
                self.truncated.get_mut(e),
            ) {
                *r = 1.0;
                *t = fell;
                *u = timed_out;
            }
            if fell {
                self.log_terminated += 1;
            }
            if timed_out {
                self.log_truncated += 1;
            }
            if fell || timed_out {
                self.reset_env(e);
            }
        }
        self.write_obs();
        StepResult {
            rewards: &self.rewards,
            terminated: &self.terminated,
            truncated: &self.truncated,
        }
    }

    fn drain_log(&mut self) -> Vec<(String, f64)> {
        let total = (self.log_terminated + self.log_truncated).max(1) as f64;
        let out = vec![
            (
                "Episode_Termination/fell".to_string(),
                self.log_terminated as f64 / total,
            ),
            (
                "Episode_Termination/time_out".to_string(),
                self.log_truncated as f64 / total,
            ),
        ];
        self.log_terminated = 0;
        self.log_truncated = 0;
        out
    }

    fn save_state(&self) -> Option<Vec<u8>> {
        let mut b = Vec::new();
        b.extend_from_slice(&(self.spec.num_envs as u64).to_le_bytes());
        for v in &self.state {
            b.extend_from_slice(&v.to_le_bytes());
        }
        for k in &self.steps {
            b.extend_from_slice(&k.to_le_bytes());
        }
        for r in &self.rngs {
            let st = r.state();
            for w in st.s {
                b.extend_from_slice(&w.to_le_bytes());
            }
            let spare = st.spare_normal_bits.map_or(u64::MAX, u64::from);
            b.extend_from_slice(&spare.to_le_bytes());
        }
        b.extend_from_slice(&self.log_terminated.to_le_bytes());
        b.extend_from_slice(&self.log_truncated.to_le_bytes());
        Some(b)
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let n = self.spec.num_envs;
        let expected = 8 + n * 16 + n * 4 + n * 40 + 16;
        if bytes.len() != expected {
            return Err(format!(
                "cartpole state: expected {expected} bytes for {n} envs, got {}",
                bytes.len()
            ));
        }
        let mut pos = 0usize;
        let mut take = |len: usize| -> Result<&[u8], String> {
            let s = bytes
                .get(pos..pos + len)
                .ok_or_else(|| format!("cartpole state truncated at byte {pos}"))?;
            pos += len;
            Ok(s)
        };
        let u64_at = |s: &[u8]| -> u64 {
            let mut a = [0u8; 8];
            a.copy_from_slice(s);
            u64::from_le_bytes(a)
        };
        let saved_n = u64_at(take(8)?);
        if saved_n != n as u64 {
            return Err(format!(
                "cartpole state: saved for {saved_n} envs, env has {n}"
            ));
        }
        let mut state = vec![0.0f32; n * 4];
        for v in state.iter_mut() {
            let mut a = [0u8; 4];
            a.copy_from_slice(take(4)?);
            *v = f32::from_le_bytes(a);
        }
        let mut steps = vec![0u32; n];
        for k in steps.iter_mut() {
            let mut a = [0u8; 4];
            a.copy_from_slice(take(4)?);
            *k = u32::from_le_bytes(a);
        }
        let mut rngs = Vec::with_capacity(n);
        for _ in 0..n {
            let mut s = [0u64; 4];
            for w in s.iter_mut() {
                *w = u64_at(take(8)?);
            }
            let spare = u64_at(take(8)?);
            rngs.push(Rng::from_state(RngState {
                s,
                spare_normal_bits: u32::try_from(spare).ok(),
            }));
        }
        let log_terminated = u64_at(take(8)?);
        let log_truncated = u64_at(take(8)?);
        self.state = state;
        self.steps = steps;
        self.rngs = rngs;
        self.log_terminated = log_terminated;
        self.log_truncated = log_truncated;
        self.write_obs();
        Ok(())
    }
}
