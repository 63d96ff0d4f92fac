//! Typed PPO/runner configuration with rsl_rl 5.0.1 / MPC-RL defaults
//! (`shared/spec/seed0-mpcrl.md` §5), strict parsing and dotted-path errors.
//!
//! Parsing goes through [`PpoConfig::from_toml_str`] / [`PpoConfig::from_json_str`], which overlay
//! the given keys on the defaults and report unknown keys and wrong types with their dotted path
//! (`algorithm.clip_param`), then run [`PpoConfig::validate`]. [`PpoConfig::set_dotted`] applies
//! one `path = value` override (for CLI flags such as `--agent.algorithm.learning_rate 3e-4`).

use crate::rl::error::{RlError, RlResult};
use crate::rl::nn::Activation;

/// Learning-rate schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    /// Constant learning rate.
    Fixed,
    /// rsl_rl's KL-adaptive rule: ÷1.5 when KL > 2·desired, ×1.5 when KL < desired/2, clamped
    /// to `[min_learning_rate, max_learning_rate]`.
    Adaptive,
}

/// Actor network and Gaussian head.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActorConfig {
    /// Hidden widths. Default `[512, 256, 128]`.
    pub hidden_dims: Vec<usize>,
    /// Hidden activation. Default `elu`.
    pub activation: Activation,
    /// Empirical observation normalisation of the actor input. Default `false` (mjlab default).
    pub obs_normalization: bool,
    /// Initial action standard deviation (rsl_rl "scalar" std: std itself is the parameter).
    /// Default `1.0`.
    pub init_noise_std: f32,
}

impl Default for ActorConfig {
    fn default() -> Self {
        Self {
            hidden_dims: vec![512, 256, 128],
            activation: Activation::Elu,
            obs_normalization: false,
            init_noise_std: 1.0,
        }
    }
}

/// Critic network.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CriticConfig {
    /// Hidden widths. Default `[512, 256, 128]`.
    pub hidden_dims: Vec<usize>,
    /// Hidden activation. Default `elu`.
    pub activation: Activation,
    /// Empirical observation normalisation of the critic input. Default `false`.
    pub obs_normalization: bool,
}

impl Default for CriticConfig {
    fn default() -> Self {
        Self {
            hidden_dims: vec![512, 256, 128],
            activation: Activation::Elu,
            obs_normalization: false,
        }
    }
}

/// PPO hyper-parameters (rsl_rl `PPO` arguments).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlgorithmConfig {
    /// Initial learning rate. Default `1e-3`.
    pub learning_rate: f32,
    /// Schedule. Default `adaptive`.
    pub schedule: LrSchedule,
    /// Target KL of the adaptive schedule. Default `0.01`.
    pub desired_kl: f32,
    /// Lower clamp of the adaptive learning rate. Default `1e-5`.
    pub min_learning_rate: f32,
    /// Upper clamp of the adaptive learning rate. Default `1e-2`.
    pub max_learning_rate: f32,
    /// Discount γ. Default `0.99`.
    pub gamma: f32,
    /// GAE λ. Default `0.95`.
    pub lam: f32,
    /// Ratio and value clip ε. Default `0.2`.
    pub clip_param: f32,
    /// Clipped value loss. Default `true`.
    pub use_clipped_value_loss: bool,
    /// Value-loss coefficient. Default `1.0`.
    pub value_loss_coef: f32,
    /// Entropy coefficient. Default `0.01` (MPC-RL override of mjlab's 0.005).
    pub entropy_coef: f32,
    /// Gradient-norm clip over actor, critic and std together. Default `1.0`.
    pub max_grad_norm: f32,
    /// Passes over each rollout. Default `5`.
    pub num_learning_epochs: usize,
    /// Mini-batches per epoch. Default `4`.
    pub num_mini_batches: usize,
    /// Normalise advantages per mini-batch instead of over the whole rollout. Default `false`.
    pub normalize_advantage_per_mini_batch: bool,
    /// Left–right mirror symmetry (rsl_rl `symmetry_cfg`). Default off.
    pub symmetry: SymmetryConfig,
}

/// Mirror-symmetry options of the PPO update ([`crate::rl::symmetry`]).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SymmetryConfig {
    /// Follow every mini-batch by its mirror image (rsl_rl `use_data_augmentation`): twice the
    /// samples per gradient step, from the env's mirror maps. Default `false`.
    pub data_augmentation: bool,
}

impl Default for AlgorithmConfig {
    fn default() -> Self {
        Self {
            learning_rate: 1e-3,
            schedule: LrSchedule::Adaptive,
            desired_kl: 0.01,
            min_learning_rate: 1e-5,
            max_learning_rate: 1e-2,
            gamma: 0.99,
            lam: 0.95,
            clip_param: 0.2,
            use_clipped_value_loss: true,
            value_loss_coef: 1.0,
            entropy_coef: 0.01,
            max_grad_norm: 1.0,
            num_learning_epochs: 5,
            num_mini_batches: 4,
            normalize_advantage_per_mini_batch: false,
            symmetry: SymmetryConfig::default(),
        }
    }
}

/// Everything the [`crate::rl::runner::OnPolicyRunner`] needs (rsl_rl's `train_cfg`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Transitions collected per env per iteration. Default `24`.
    pub num_steps_per_env: usize,
    /// Iterations of a training run. Default `10000` (mjlab config default).
    pub max_iterations: u32,
    /// Save a checkpoint every this many iterations. Default `500`.
    pub save_interval: u32,
    /// Observation group the actor reads. Default `"actor"`.
    pub actor_obs_group: String,
    /// Observation group the critic reads. Default `"critic"`.
    pub critic_obs_group: String,
    /// Actor network and action distribution.
    pub actor: ActorConfig,
    /// Critic network.
    pub critic: CriticConfig,
    /// PPO hyper-parameters.
    pub algorithm: AlgorithmConfig,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            num_steps_per_env: 24,
            max_iterations: 10_000,
            save_interval: 500,
            actor_obs_group: "actor".to_string(),
            critic_obs_group: "critic".to_string(),
            actor: ActorConfig::default(),
            critic: CriticConfig::default(),
            algorithm: AlgorithmConfig::default(),
        }
    }
}

fn bad(path: &str, message: String) -> RlError {
    RlError::Config {
        path: path.to_string(),
        message,
    }
}

fn positive(path: &str, v: f32) -> RlResult<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(path, format!("must be a finite number > 0, got {v}")))
    }
}

fn non_negative(path: &str, v: f32) -> RlResult<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(bad(path, format!("must be a finite number ≥ 0, got {v}")))
    }
}

fn unit_interval(path: &str, v: f32) -> RlResult<()> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(bad(path, format!("must lie in [0, 1], got {v}")))
    }
}

fn count(path: &str, v: usize) -> RlResult<()> {
    if v >= 1 {
        Ok(())
    } else {
        Err(bad(path, "must be ≥ 1, got 0".to_string()))
    }
}

fn widths(path: &str, dims: &[usize]) -> RlResult<()> {
    match dims.iter().position(|&d| d == 0) {
        Some(i) => Err(bad(
            &format!("{path}[{i}]"),
            "layer width must be ≥ 1, got 0".to_string(),
        )),
        None => Ok(()),
    }
}

impl PpoConfig {
    /// Checks every value's range; the error names the dotted key and the expected range.
    pub fn validate(&self) -> RlResult<()> {
        count("num_steps_per_env", self.num_steps_per_env)?;
        if self.save_interval == 0 {
            return Err(bad("save_interval", "must be ≥ 1, got 0".to_string()));
        }
        if self.actor_obs_group.is_empty() {
            return Err(bad(
                "actor_obs_group",
                "must name an observation group".to_string(),
            ));
        }
        if self.critic_obs_group.is_empty() {
            return Err(bad(
                "critic_obs_group",
                "must name an observation group".to_string(),
            ));
        }
        widths("actor.hidden_dims", &self.actor.hidden_dims)?;
        positive("actor.init_noise_std", self.actor.init_noise_std)?;
        widths("critic.hidden_dims", &self.critic.hidden_dims)?;
        let a = &self.algorithm;
        positive("algorithm.learning_rate", a.learning_rate)?;
        positive("algorithm.desired_kl", a.desired_kl)?;
        positive("algorithm.min_learning_rate", a.min_learning_rate)?;
        positive("algorithm.max_learning_rate", a.max_learning_rate)?;
        if a.min_learning_rate > a.max_learning_rate {
            return Err(bad(
                "algorithm.min_learning_rate",
                format!(
                    "must be ≤ algorithm.max_learning_rate ({}), got {}",
                    a.max_learning_rate, a.min_learning_rate
                ),
            ));
        }
        unit_interval("algorithm.gamma", a.gamma)?;
        unit_interval("algorithm.lam", a.lam)?;
        positive("algorithm.clip_param", a.clip_param)?;
        non_negative("algorithm.value_loss_coef", a.value_loss_coef)?;
        non_negative("algorithm.entropy_coef", a.entropy_coef)?;
        positive("algorithm.max_grad_norm", a.max_grad_norm)?;
        count("algorithm.num_learning_epochs", a.num_learning_epochs)?;
        count("algorithm.num_mini_batches", a.num_mini_batches)?;
        Ok(())
    }

    /// Parses TOML, overlaying the given keys on the defaults (missing keys keep their
    /// defaults), then validates.
    pub fn from_toml_str(text: &str) -> RlResult<Self> {
        let user: toml::Table = toml::from_str(text).map_err(|e| RlError::Parse(e.to_string()))?;
        Self::from_overlay(toml::Value::Table(user))
    }

    /// Parses JSON like [`PpoConfig::from_toml_str`] (e.g. a run directory's resolved config).
    pub fn from_json_str(text: &str) -> RlResult<Self> {
        let json: serde_json::Value =
            serde_json::from_str(text).map_err(|e| RlError::Parse(e.to_string()))?;
        let user = toml::Value::try_from(json).map_err(|e| RlError::Parse(e.to_string()))?;
        Self::from_overlay(user)
    }

    /// Serialises to pretty JSON (all keys, for run directories and checkpoints).
    pub fn to_json_string(&self) -> RlResult<String> {
        serde_json::to_string_pretty(self).map_err(|e| RlError::Parse(e.to_string()))
    }

    /// Serialises to TOML (all keys).
    pub fn to_toml_string(&self) -> RlResult<String> {
        toml::to_string(self).map_err(|e| RlError::Parse(e.to_string()))
    }

    /// Sets one key by dotted path from its textual value (`"algorithm.gamma"`, `"0.98"`;
    /// lists as TOML arrays, `"[64, 64]"`; strings bare or quoted), then validates.
    pub fn set_dotted(&mut self, path: &str, value: &str) -> RlResult<()> {
        let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
            Ok(t) => t
                .get("v")
                .cloned()
                .unwrap_or_else(|| toml::Value::String(value.to_string())),
            Err(_) => toml::Value::String(value.to_string()),
        };
        let mut overlay = toml::Table::new();
        let mut parts: Vec<&str> = path.split('.').collect();
        let Some(leaf) = parts.pop() else {
            return Err(bad(path, "empty key".to_string()));
        };
        let mut inner = toml::Table::new();
        inner.insert(leaf.to_string(), parsed);
        let mut node = inner;
        while let Some(p) = parts.pop() {
            let mut t = toml::Table::new();
            t.insert(p.to_string(), toml::Value::Table(node));
            node = t;
        }
        overlay.extend(node);
        let base = toml::Value::try_from(&*self).map_err(|e| RlError::Parse(e.to_string()))?;
        let merged = overlay_value(base, toml::Value::Table(overlay), "")?;
        let cfg: PpoConfig = merged
            .try_into()
            .map_err(|e: toml::de::Error| bad(path, e.message().to_string()))?;
        cfg.validate()?;
        *self = cfg;
        Ok(())
    }

    fn from_overlay(user: toml::Value) -> RlResult<Self> {
        let base = toml::Value::try_from(PpoConfig::default())
            .map_err(|e| RlError::Parse(e.to_string()))?;
        let merged = overlay_value(base, user, "")?;
        let cfg: PpoConfig = merged
            .try_into()
            .map_err(|e: toml::de::Error| RlError::Parse(e.message().to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }
}

fn type_name(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "an integer",
        toml::Value::Float(_) => "a float",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a datetime",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

/// Overlays `user` on `base` (which has every key), checking keys and value types by path.
fn overlay_value(base: toml::Value, user: toml::Value, path: &str) -> RlResult<toml::Value> {
    let join = |k: &str| {
        if path.is_empty() {
            k.to_string()
        } else {
            format!("{path}.{k}")
        }
    };
    match (base, user) {
        (toml::Value::Table(mut b), toml::Value::Table(u)) => {
            for (k, uv) in u {
                let Some(bv) = b.remove(&k) else {
                    let known: Vec<&str> = b.keys().map(|s| s.as_str()).collect();
                    return Err(RlError::UnknownKey {
                        path: join(&k),
                        known: known.join(", "),
                    });
                };
                let merged = overlay_value(bv, uv, &join(&k))?;
                b.insert(k, merged);
            }
            Ok(toml::Value::Table(b))
        }
        (toml::Value::Float(_), toml::Value::Integer(i)) => Ok(toml::Value::Float(i as f64)),
        (toml::Value::Array(b), toml::Value::Array(u)) => {
            // Element type follows the default's first element when there is one.
            if let Some(proto) = b.first() {
                for (i, e) in u.iter().enumerate() {
                    if std::mem::discriminant(e) != std::mem::discriminant(proto) {
                        return Err(bad(
                            &format!("{path}[{i}]"),
                            format!("expected {}, got {}", type_name(proto), type_name(e)),
                        ));
                    }
                }
            }
            Ok(toml::Value::Array(u))
        }
        (b, u) => {
            if std::mem::discriminant(&b) != std::mem::discriminant(&u) {
                return Err(bad(
                    path,
                    format!("expected {}, got {}", type_name(&b), type_name(&u)),
                ));
            }
            if let (toml::Value::Integer(_), toml::Value::Integer(i)) = (&b, &u)
                && *i < 0
            {
                return Err(bad(
                    path,
                    format!("must be a non-negative integer, got {i}"),
                ));
            }
            Ok(u)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_match_spec_section_5() {
        let c = PpoConfig::default();
        assert_eq!(c.num_steps_per_env, 24);
        assert_eq!(c.actor.hidden_dims, vec![512, 256, 128]);
        assert_eq!(c.algorithm.num_learning_epochs, 5);
        assert_eq!(c.algorithm.num_mini_batches, 4);
        assert_eq!(c.algorithm.entropy_coef, 0.01);
        c.validate().expect("defaults are valid");
    }
}
