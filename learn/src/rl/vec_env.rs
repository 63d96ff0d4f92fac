//! The contract between environments and learners (rsl_rl's `VecEnv`, typed).
//!
//! Conventions:
//! - Arrays are flat, env-major: an observation group of dimension `d` is `[num_envs × d]`.
//! - `step` applies one policy step to every env, computes rewards and done flags, auto-resets
//!   the envs that are done, and leaves the observations of the *next* step (post-reset for the
//!   envs that were reset) readable through [`VecEnv::observations`].
//! - `terminated` means a real terminal state (no bootstrap); `truncated` means a time-out: the
//!   learner bootstraps with the value of the observation it acted on (rsl_rl's `time_outs`).

/// One named observation group (`"actor"` is deployable, `"critic"` may be privileged).
#[derive(Debug, Clone, PartialEq)]
pub struct ObsGroupSpec {
    /// Group name (`"actor"`, `"critic"`, …).
    pub name: String,
    /// Flat dimension of one env's observation.
    pub dim: usize,
    /// Names of the terms that make up the group, in order, with their dimensions.
    pub terms: Vec<(String, usize)>,
}

/// Static facts about a vectorised env.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvSpec {
    /// Envs stepped together.
    pub num_envs: usize,
    /// Action values per env.
    pub action_dim: usize,
    /// The observation groups the env provides.
    pub obs_groups: Vec<ObsGroupSpec>,
    /// Seconds of simulated time per policy step.
    pub step_dt_secs: f32,
    /// Episode length in policy steps (time-out).
    pub max_episode_steps: u32,
}

impl EnvSpec {
    /// The spec of one observation group, by name.
    pub fn group(&self, name: &str) -> Option<&ObsGroupSpec> {
        self.obs_groups.iter().find(|g| g.name == name)
    }
}

/// What one step returns; the slices point into the env's preallocated buffers.
#[derive(Debug)]
pub struct StepResult<'a> {
    /// `[num_envs]` total reward of this step (already weighted and scaled by the env).
    pub rewards: &'a [f32],
    /// `[num_envs]` true where the episode ended in a terminal state.
    pub terminated: &'a [bool],
    /// `[num_envs]` true where the episode ended by time-out.
    pub truncated: &'a [bool],
}

/// A batch of environments stepped together.
pub trait VecEnv {
    /// Static facts (env count, action and observation sizes).
    fn spec(&self) -> &EnvSpec;
    /// Resets every env from `seed` (deterministic for the same seed and env count).
    fn reset_all(&mut self, seed: u64);
    /// Current observations of a group, `[num_envs × dim]`, or `None` for an unknown group.
    fn observations(&self, group: &str) -> Option<&[f32]>;
    /// Applies `actions` (`[num_envs × action_dim]`) and advances one policy step.
    fn step(&mut self, actions: &[f32]) -> StepResult<'_>;
    /// Scalars to log since the last call (e.g. `Episode_Reward/<term>` means over the episodes
    /// that ended), sorted by name. Drains the accumulators.
    fn drain_log(&mut self) -> Vec<(String, f64)> {
        Vec::new()
    }
    /// The env's left–right mirror maps (actor observations, critic observations, actions), for
    /// symmetry augmentation; an error saying why (the default) when the env has none.
    fn symmetry(&self) -> Result<crate::rl::symmetry::Symmetry, String> {
        Err("this env defines no mirror symmetry".to_string())
    }
    /// The env's complete dynamic state (bodies, RNGs, episode counters, observation buffers)
    /// as opaque bytes, for checkpoints that resume bit-identically; `None` (the default) when
    /// the env does not support it, in which case a resumed run re-seeds the env instead.
    fn save_state(&self) -> Option<Vec<u8>> {
        None
    }
    /// Restores what [`VecEnv::save_state`] returned; the error text says what did not match.
    fn load_state(&mut self, _bytes: &[u8]) -> Result<(), String> {
        Err("this env cannot restore a saved state".to_string())
    }
}
