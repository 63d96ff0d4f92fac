//! Checkpoints: the complete training state of an [`OnPolicyRunner`] (and optionally of its
//! env) in one file, so that a resumed run continues bit-identically.
//!
//! Files are named like rsl_rl's (`model_<iterations completed>.pt`, see [`checkpoint_file_name`])
//! but use our own format, not a PyTorch pickle:
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic `MPCRLCK1` |
//! | 4 | format version, u32 LE (currently 1) |
//! | 8 | header length `H`, u64 LE |
//! | `H` | UTF-8 JSON [`CheckpointHeader`]: config, seed, iteration, RNG state, Adam scalars, episode statistics (floats as IEEE bit patterns, so they round-trip exactly), and the list of array sections |
//! | … | each section's `len` f32 values, little-endian, in header order: `actor.params`, `critic.params`, `std`, `adam.m`, `adam.v`, then `actor_normalizer.mean`/`.var` and `critic_normalizer.mean`/`.var` when enabled |
//! | `env_state_len` | the env's [`VecEnv::save_state`] bytes (may be 0) |
//!
//! The MLP parameter layout inside `actor.params` / `critic.params` is documented in
//! [`crate::rl::nn`].

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use crate::rl::config::PpoConfig;
use crate::rl::error::{RlError, RlResult};
use crate::rl::nn::{MlpShape, Network};
use crate::rl::normalizer::EmpiricalNormalizer;
use crate::rl::rng::{Rng, RngState};
use crate::rl::runner::{EpisodeTracker, OnPolicyRunner};
use crate::rl::vec_env::{EnvSpec, VecEnv};

/// File magic.
pub const MAGIC: &[u8; 8] = b"MPCRLCK1";
/// Format version written by this build.
pub const FORMAT_VERSION: u32 = 1;

/// `model_<iteration>.pt`, rsl_rl's checkpoint name.
pub fn checkpoint_file_name(iteration: u32) -> String {
    format!("model_{iteration}.pt")
}

/// One array section of a checkpoint.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Section {
    /// Section name, e.g. `actor.params`.
    pub name: String,
    /// Number of f32 values.
    pub len: usize,
}

/// The JSON header of a checkpoint.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointHeader {
    /// Training configuration.
    pub config: PpoConfig,
    /// Runner seed.
    pub seed: u64,
    /// Iterations completed.
    pub iteration: u32,
    /// Env steps collected.
    pub total_env_steps: u64,
    /// Env spec the runner was built for.
    pub env_num_envs: usize,
    /// Action width.
    pub env_action_dim: usize,
    /// Actor network shape.
    pub actor_shape: MlpShape,
    /// Critic network shape.
    pub critic_shape: MlpShape,
    /// Runner RNG.
    pub rng: RngState,
    /// Adam learning rate (`f32::to_bits`).
    pub adam_lr_bits: u32,
    /// Adam steps taken.
    pub adam_step: u64,
    /// Samples seen by the actor normaliser.
    pub actor_normalizer_count: Option<u64>,
    /// Samples seen by the critic normaliser.
    pub critic_normalizer_count: Option<u64>,
    /// Whether the env had been reset when saved.
    pub env_started: bool,
    /// Per-env current episode return (`f64::to_bits`).
    pub episode_cur_reward_bits: Vec<u64>,
    /// Per-env current episode length.
    pub episode_cur_length: Vec<u32>,
    /// Recent episode returns (`f64::to_bits`), oldest first.
    pub episode_rewards_bits: Vec<u64>,
    /// Recent episode lengths (`f64::to_bits`), oldest first.
    pub episode_lengths_bits: Vec<u64>,
    /// Array sections following the header, in order.
    pub sections: Vec<Section>,
    /// Bytes of env state after the sections (0 when the env did not save any).
    pub env_state_len: usize,
}

fn io_err(path: &Path, source: std::io::Error) -> RlError {
    RlError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn ck_err(path: &Path, message: String) -> RlError {
    RlError::Checkpoint {
        path: path.to_path_buf(),
        message,
    }
}

/// A checkpoint read back from disk; turn it into a runner with [`Checkpoint::into_runner`].
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// The header.
    pub header: CheckpointHeader,
    /// Sections by name, in file order.
    pub arrays: Vec<(String, Vec<f32>)>,
    /// The env state bytes, if any were saved.
    pub env_state: Option<Vec<u8>>,
    /// Where it was read from.
    pub path: PathBuf,
}

impl Checkpoint {
    /// Reads and checks a checkpoint file.
    pub fn read(path: &Path) -> RlResult<Self> {
        let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
        let head = bytes.get(..20).ok_or_else(|| {
            ck_err(
                path,
                format!(
                    "file is {} bytes, shorter than the 20-byte preamble",
                    bytes.len()
                ),
            )
        })?;
        if head.get(..8) != Some(MAGIC.as_slice()) {
            return Err(ck_err(
                path,
                "magic: expected `MPCRLCK1` (not an mpcrl checkpoint)".to_string(),
            ));
        }
        let mut v = [0u8; 4];
        v.copy_from_slice(head.get(8..12).unwrap_or(&[0; 4]));
        let version = u32::from_le_bytes(v);
        if version != FORMAT_VERSION {
            return Err(ck_err(
                path,
                format!("format version: expected {FORMAT_VERSION}, got {version}"),
            ));
        }
        let mut h = [0u8; 8];
        h.copy_from_slice(head.get(12..20).unwrap_or(&[0; 8]));
        let hlen = usize::try_from(u64::from_le_bytes(h)).unwrap_or(usize::MAX);
        let hbytes = bytes.get(20..20usize.saturating_add(hlen)).ok_or_else(|| {
            ck_err(
                path,
                format!("header: expected {hlen} bytes, file truncated"),
            )
        })?;
        let header: CheckpointHeader = serde_json::from_slice(hbytes)
            .map_err(|e| ck_err(path, format!("header JSON: {e}")))?;
        let mut pos = 20 + hlen;
        let mut arrays = Vec::with_capacity(header.sections.len());
        for s in &header.sections {
            let nbytes = s.len.saturating_mul(4);
            let raw = bytes.get(pos..pos.saturating_add(nbytes)).ok_or_else(|| {
                ck_err(
                    path,
                    format!(
                        "section `{}`: expected {} f32 values, file truncated",
                        s.name, s.len
                    ),
                )
            })?;
            let vals = raw
                .chunks_exact(4)
                .map(|c| <[u8; 4]>::try_from(c).map_or(f32::NAN, f32::from_le_bytes))
                .collect();
            arrays.push((s.name.clone(), vals));
            pos += nbytes;
        }
        let env_bytes = bytes
            .get(pos..pos.saturating_add(header.env_state_len))
            .ok_or_else(|| {
                ck_err(
                    path,
                    format!(
                        "env state: expected {} bytes, file truncated",
                        header.env_state_len
                    ),
                )
            })?;
        if pos + header.env_state_len != bytes.len() {
            return Err(ck_err(
                path,
                format!(
                    "file length: expected {} bytes, got {}",
                    pos + header.env_state_len,
                    bytes.len()
                ),
            ));
        }
        let env_state = (header.env_state_len > 0).then(|| env_bytes.to_vec());
        Ok(Self {
            header,
            arrays,
            env_state,
            path: path.to_path_buf(),
        })
    }

    fn take(&mut self, name: &str, len: usize) -> RlResult<Vec<f32>> {
        let pos = self
            .arrays
            .iter()
            .position(|(n, _)| n == name)
            .ok_or_else(|| ck_err(&self.path, format!("section `{name}`: missing")))?;
        let (_, v) = self.arrays.swap_remove(pos);
        if v.len() != len {
            return Err(ck_err(
                &self.path,
                format!(
                    "section `{name}`: expected {len} values for this network, got {}",
                    v.len()
                ),
            ));
        }
        Ok(v)
    }

    /// Rebuilds the runner for an env shaped like `env_spec`. When `env` is given and the file
    /// holds an env state, the env is restored from it too (bit-identical resume); otherwise
    /// the env will be re-seeded at the next iteration.
    pub fn into_runner(
        mut self,
        env_spec: &EnvSpec,
        env: Option<&mut dyn VecEnv>,
    ) -> RlResult<OnPolicyRunner> {
        let h = self.header.clone();
        if env_spec.num_envs != h.env_num_envs || env_spec.action_dim != h.env_action_dim {
            return Err(ck_err(
                &self.path,
                format!(
                    "env shape: saved for {} envs × {} actions, env has {} × {}",
                    h.env_num_envs, h.env_action_dim, env_spec.num_envs, env_spec.action_dim
                ),
            ));
        }
        let mut runner = OnPolicyRunner::new(env_spec, h.config.clone(), h.seed)?;
        let policy = &mut runner.ppo.policy;
        if policy.actor.shape() != &h.actor_shape || policy.critic.shape() != &h.critic_shape {
            return Err(ck_err(
                &self.path,
                format!(
                    "network shape: saved actor {:?} / critic {:?}, env and config give {:?} / {:?}",
                    h.actor_shape,
                    h.critic_shape,
                    policy.actor.shape(),
                    policy.critic.shape()
                ),
            ));
        }
        let na = policy.actor.params().len();
        let nc = policy.critic.params().len();
        let a_dim = policy.std.len();
        let actor = self.take("actor.params", na)?;
        policy.actor.params_mut().copy_from_slice(&actor);
        let critic = self.take("critic.params", nc)?;
        policy.critic.params_mut().copy_from_slice(&critic);
        policy.std = self.take("std", a_dim)?;
        let total = na + nc + a_dim;
        runner.ppo.optimizer.m = self.take("adam.m", total)?;
        runner.ppo.optimizer.v = self.take("adam.v", total)?;
        runner.ppo.optimizer.lr = f32::from_bits(h.adam_lr_bits);
        runner.ppo.optimizer.step = h.adam_step;
        let load_norm = |ck: &mut Self,
                         slot: &mut Option<EmpiricalNormalizer>,
                         prefix: &str,
                         count: Option<u64>|
         -> RlResult<()> {
            match (slot.as_mut(), count) {
                (Some(n), Some(c)) => {
                    let d = n.dim();
                    n.mean = ck.take(&format!("{prefix}.mean"), d)?;
                    n.var = ck.take(&format!("{prefix}.var"), d)?;
                    n.count = c;
                    Ok(())
                }
                (None, None) => Ok(()),
                _ => Err(ck_err(
                    &ck.path,
                    format!("{prefix}: enabled in the config but not saved, or vice versa"),
                )),
            }
        };
        let policy = &mut runner.ppo.policy;
        load_norm(
            &mut self,
            &mut policy.actor_normalizer,
            "actor_normalizer",
            h.actor_normalizer_count,
        )?;
        load_norm(
            &mut self,
            &mut policy.critic_normalizer,
            "critic_normalizer",
            h.critic_normalizer_count,
        )?;
        runner.rng = Rng::from_state(h.rng);
        runner.iteration = h.iteration;
        runner.total_env_steps = h.total_env_steps;
        if h.episode_cur_reward_bits.len() != env_spec.num_envs
            || h.episode_cur_length.len() != env_spec.num_envs
        {
            return Err(ck_err(
                &self.path,
                format!("episode statistics: expected {} envs", env_spec.num_envs),
            ));
        }
        runner.episodes = EpisodeTracker {
            cur_reward: h
                .episode_cur_reward_bits
                .iter()
                .map(|&b| f64::from_bits(b))
                .collect(),
            cur_length: h.episode_cur_length.clone(),
            rewards: h
                .episode_rewards_bits
                .iter()
                .map(|&b| f64::from_bits(b))
                .collect::<VecDeque<_>>(),
            lengths: h
                .episode_lengths_bits
                .iter()
                .map(|&b| f64::from_bits(b))
                .collect::<VecDeque<_>>(),
        };
        runner.env_started = false;
        if let (Some(env), Some(state)) = (env, self.env_state.as_ref())
            && h.env_started
        {
            env.load_state(state).map_err(RlError::EnvState)?;
            runner.env_started = true;
        }
        Ok(runner)
    }
}

impl OnPolicyRunner {
    /// Writes the full training state to `path` (see the module docs for the format); with
    /// `env`, also the env's [`VecEnv::save_state`] when it provides one.
    pub fn save_checkpoint(&self, path: &Path, env: Option<&dyn VecEnv>) -> RlResult<()> {
        let policy = &self.ppo.policy;
        let mut arrays: Vec<(&str, &[f32])> = vec![
            ("actor.params", policy.actor.params()),
            ("critic.params", policy.critic.params()),
            ("std", &policy.std),
            ("adam.m", &self.ppo.optimizer.m),
            ("adam.v", &self.ppo.optimizer.v),
        ];
        if let Some(n) = &policy.actor_normalizer {
            arrays.push(("actor_normalizer.mean", &n.mean));
            arrays.push(("actor_normalizer.var", &n.var));
        }
        if let Some(n) = &policy.critic_normalizer {
            arrays.push(("critic_normalizer.mean", &n.mean));
            arrays.push(("critic_normalizer.var", &n.var));
        }
        let env_state = env.and_then(|e| e.save_state()).unwrap_or_default();
        let header = CheckpointHeader {
            config: self.config.clone(),
            seed: self.seed,
            iteration: self.iteration,
            total_env_steps: self.total_env_steps,
            env_num_envs: self.spec.num_envs,
            env_action_dim: self.spec.action_dim,
            actor_shape: policy.actor.shape().clone(),
            critic_shape: policy.critic.shape().clone(),
            rng: self.rng.state(),
            adam_lr_bits: self.ppo.optimizer.lr.to_bits(),
            adam_step: self.ppo.optimizer.step,
            actor_normalizer_count: policy.actor_normalizer.as_ref().map(|n| n.count),
            critic_normalizer_count: policy.critic_normalizer.as_ref().map(|n| n.count),
            env_started: self.env_started,
            episode_cur_reward_bits: self
                .episodes
                .cur_reward
                .iter()
                .map(|v| v.to_bits())
                .collect(),
            episode_cur_length: self.episodes.cur_length.clone(),
            episode_rewards_bits: self.episodes.rewards.iter().map(|v| v.to_bits()).collect(),
            episode_lengths_bits: self.episodes.lengths.iter().map(|v| v.to_bits()).collect(),
            sections: arrays
                .iter()
                .map(|(n, a)| Section {
                    name: n.to_string(),
                    len: a.len(),
                })
                .collect(),
            env_state_len: env_state.len(),
        };
        let json =
            serde_json::to_vec(&header).map_err(|e| ck_err(path, format!("header JSON: {e}")))?;
        let total: usize = arrays.iter().map(|(_, a)| a.len() * 4).sum();
        let mut out = Vec::with_capacity(20 + json.len() + total + env_state.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(json.len() as u64).to_le_bytes());
        out.extend_from_slice(&json);
        for (_, a) in &arrays {
            for v in a.iter() {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        out.extend_from_slice(&env_state);
        // Write to a temporary sibling, then rename, so a crash never leaves a torn checkpoint.
        let tmp = path.with_extension("pt.tmp");
        std::fs::write(&tmp, &out).map_err(|e| io_err(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))?;
        Ok(())
    }

    /// Resumes training: reads a checkpoint, rebuilds the runner for `env` (its spec) and
    /// restores the env's saved state when the file has one.
    pub fn resume_from_checkpoint(path: &Path, env: &mut dyn VecEnv) -> RlResult<Self> {
        let spec = env.spec().clone();
        Checkpoint::read(path)?.into_runner(&spec, Some(env))
    }

    /// Reads a checkpoint and rebuilds the runner (see [`Checkpoint::into_runner`]).
    pub fn load_checkpoint(
        path: &Path,
        env_spec: &EnvSpec,
        env: Option<&mut dyn VecEnv>,
    ) -> RlResult<Self> {
        Checkpoint::read(path)?.into_runner(env_spec, env)
    }
}
