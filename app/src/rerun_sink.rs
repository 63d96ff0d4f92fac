//! The rerun sink: streams a learn env's steps into a rerun recording (`.rrd` file or a running
//! viewer over gRPC), with the same entity tree as the MCAP recordings.
//!
//! Entity tree (env `i` in `0..max_envs`; `<body>` a model body name, `<term>` a reward term):
//!
//! | entity | archetype | when |
//! |---|---|---|
//! | `/` | `ViewCoordinates` (right-handed, z up) | static |
//! | `envs/<i>/bodies/<body>` | `Transform3D` `world_from_body` (translation m, quaternion xyzw) | every step |
//! | `envs/<i>/bodies/<body>/shapes/<k>` | `Transform3D` `body_from_shape` + `Boxes3D` / `Ellipsoids3D` / `Capsules3D` / `Cylinders3D` | static, first step |
//! | `envs/<i>/mpc/com_path` | `LineStrips3D`: measured CoM, then the planned CoM of stages 1…N (m) | every MPC solve |
//! | `envs/<i>/mpc/footholds` | `Points3D`: the plan's first touchdown per foot (m) | every MPC solve |
//! | `envs/<i>/mpc/iterations`, `envs/<i>/mpc/residual` | `Scalars` | every MPC solve |
//! | `envs/<i>/mpc/planned_forces` | `Arrows3D` at the feet, the plan's foot forces now (`force_scale_m_per_n`) | every step with a plan |
//! | `envs/<i>/contact_forces` | `Arrows3D` at the feet, measured ground contact forces | every step |
//! | `envs/<i>/reward/<term>` | `Scalars`: raw (unweighted) term value, as `/learn/reward_terms` | every step |
//! | `envs/<i>/reward/total` | `Scalars`: the env's step reward | every step |
//! | `events` | `TextLog`: resets, parameter edits, checkpoints | when they happen |
//! | `train/<metric>` | `Scalars`: training curves (`log_iteration`) | every iteration |
//!
//! Timelines: `step` (global policy step, sequence), `sim_time` (global step × control dt as a
//! duration in integer ns, the MCAP log time), and `iteration` on the training curves.
//!
//! Failure policy (the MCAP recorder's): a failure to create the file, reach the viewer or log
//! is reported once on stderr and the sink switches itself off; the run goes on.
//!
//! The SDK part lives in `rerun_sink/sdk.rs` behind the default cargo feature `rerun`; without
//! it (`--no-default-features`, no arrow/rerun in the build) the same API exists and every sink
//! reports once that rerun was not built in.
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

#[cfg(not(feature = "rerun"))]
mod disabled;
#[cfg(feature = "rerun")]
mod sdk;

#[cfg(not(feature = "rerun"))]
pub use disabled::{RerunHook, RerunSink};
#[cfg(feature = "rerun")]
pub use sdk::{RerunHook, RerunSink};

/// The viewer address `--rerun` connects to when given no value (the viewer's default gRPC
/// proxy, on the loopback interface).
pub const DEFAULT_VIEWER_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Application id of every mpcrl recording (what the viewer groups recordings by).
pub const APPLICATION_ID: &str = "mpcrl";

/// Default number of envs logged (the first ones), as the training MCAP recording.
pub const DEFAULT_MAX_ENVS: usize = 4;

/// Default arrow length per newton of force: 1 m per 600 N, as the workbench overlays.
pub const DEFAULT_FORCE_SCALE_M_PER_N: f32 = 1.0 / 600.0;

/// Where the recording goes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum RerunTarget {
    /// Stream to a viewer's gRPC proxy, e.g. `rerun+http://127.0.0.1:9876/proxy`. When nothing
    /// listens there, the host is the loopback interface and a `rerun` binary is on `PATH`, a
    /// viewer bound to 127.0.0.1 on that port is spawned first.
    Connect {
        /// `rerun+http://HOST:PORT/proxy`.
        url: String,
    },
    /// Write an `.rrd` file.
    Save {
        /// The file (created or truncated).
        path: PathBuf,
    },
}

impl std::fmt::Display for RerunTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Connect { url } => write!(f, "viewer {url}"),
            Self::Save { path } => write!(f, "file {}", path.display()),
        }
    }
}

/// Options of a [`RerunSink`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RerunOptions {
    /// Where to send the recording.
    pub target: RerunTarget,
    /// Envs `0..max_envs` are logged (default [`DEFAULT_MAX_ENVS`]; at least 1).
    #[serde(default = "default_max_envs")]
    pub max_envs: usize,
    /// Arrow length per newton for planned and measured forces, m/N (default
    /// [`DEFAULT_FORCE_SCALE_M_PER_N`]).
    #[serde(default = "default_force_scale")]
    pub force_scale_m_per_n: f32,
    /// Recording name shown by the viewer (default: none; the CLI passes the task name).
    #[serde(default)]
    pub recording_name: Option<String>,
}

fn default_max_envs() -> usize {
    DEFAULT_MAX_ENVS
}

fn default_force_scale() -> f32 {
    DEFAULT_FORCE_SCALE_M_PER_N
}

impl RerunOptions {
    /// Options for `target` with the documented defaults.
    pub fn new(target: RerunTarget) -> Self {
        Self {
            target,
            max_envs: DEFAULT_MAX_ENVS,
            force_scale_m_per_n: DEFAULT_FORCE_SCALE_M_PER_N,
            recording_name: None,
        }
    }
}

/// What can go wrong in the sink; each names the target or entity and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum RerunSinkError {
    /// The viewer address is not a rerun gRPC proxy URL.
    #[error("rerun viewer address `{url}`: expected rerun+http://HOST:PORT/proxy ({reason})")]
    BadUrl {
        /// The address given.
        url: String,
        /// Why it was refused.
        reason: String,
    },
    /// No viewer listens at the address and none could be spawned.
    #[error(
        "no rerun viewer at {url} ({reason}); start one with `rerun --bind 127.0.0.1 --port {port}` or use --rerun-save FILE"
    )]
    NoViewer {
        /// The address.
        url: String,
        /// The port in it.
        port: u16,
        /// What failed.
        reason: String,
    },
    /// This binary was built without the `rerun` cargo feature of `mpcrl-app`.
    #[error(
        "rerun {target}: this mpcrl was built without the `rerun` feature (cargo build --release -p mpcrl-app --features rerun)"
    )]
    NotBuilt {
        /// The target asked for.
        target: String,
    },
    /// The recording stream could not be created (file not creatable, bad URL).
    #[cfg(feature = "rerun")]
    #[error("opening the rerun {target}: {source}")]
    Open {
        /// The target.
        target: String,
        /// The SDK's error.
        #[source]
        source: re_sdk::RecordingStreamError,
    },
    /// Logging an entity failed.
    #[cfg(feature = "rerun")]
    #[error("logging rerun entity {entity}: {source}")]
    Log {
        /// The entity path.
        entity: String,
        /// The SDK's error.
        #[source]
        source: re_sdk::RecordingStreamError,
    },
    /// Draining the sink at the end of the run failed or timed out.
    #[error("flushing the rerun {target}: {message}")]
    Flush {
        /// The target.
        target: String,
        /// The SDK's message.
        message: String,
    },
}

/// Checks `url` is `rerun+http(s)://HOST:PORT/proxy` and returns host and port.
pub fn parse_viewer_url(url: &str) -> Result<(String, u16), RerunSinkError> {
    let bad = |reason: &str| RerunSinkError::BadUrl {
        url: url.to_string(),
        reason: reason.to_string(),
    };
    let rest = url
        .strip_prefix("rerun+http://")
        .or_else(|| url.strip_prefix("rerun+https://"))
        .ok_or_else(|| bad("the scheme must be rerun+http or rerun+https"))?;
    let authority = rest
        .strip_suffix("/proxy")
        .ok_or_else(|| bad("the path must be /proxy"))?;
    let (host, port) = authority
        .rsplit_once(':')
        .ok_or_else(|| bad("a port is required"))?;
    let port: u16 = port
        .parse()
        .map_err(|_| bad("the port must be a number in 1..=65535"))?;
    if host.is_empty() || port == 0 {
        return Err(bad("host and a non-zero port are required"));
    }
    Ok((host.to_string(), port))
}

/// The `train/…` names and values of one iteration's metrics.
pub fn iteration_scalars(m: &mpcrl_recordings::IterationMetrics) -> Vec<(String, f64)> {
    let mut out = vec![
        ("env_steps".to_string(), m.env_steps as f64),
        ("mean_episode_return".to_string(), m.mean_episode_return),
        ("mean_episode_length".to_string(), m.mean_episode_length),
        ("policy_loss".to_string(), m.policy_loss),
        ("value_loss".to_string(), m.value_loss),
        ("entropy".to_string(), m.entropy),
        ("approx_kl".to_string(), m.approx_kl),
        ("learning_rate".to_string(), m.learning_rate),
    ];
    out.extend(m.extra.iter().map(|s| (s.name.clone(), s.value)));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viewer_urls_are_checked() {
        assert_eq!(
            parse_viewer_url(DEFAULT_VIEWER_URL).ok(),
            Some(("127.0.0.1".to_string(), 9876))
        );
        for bad in [
            "http://127.0.0.1:9876/proxy",
            "rerun+http://127.0.0.1/proxy",
            "rerun+http://127.0.0.1:9876",
            "rerun+http://127.0.0.1:99999/proxy",
            "rerun+http://:9876/proxy",
        ] {
            let e = parse_viewer_url(bad).expect_err(bad);
            assert!(e.to_string().contains(bad), "{e}");
        }
    }

    #[test]
    fn options_have_documented_defaults_and_reject_unknown_fields() {
        let o: RerunOptions =
            toml::from_str("[target.save]\npath = \"x.rrd\"\n").expect("minimal options");
        assert_eq!(
            o,
            RerunOptions::new(RerunTarget::Save {
                path: "x.rrd".into()
            })
        );
        assert!(
            toml::from_str::<RerunOptions>("max_env = 2\n[target.save]\npath = \"x\"\n").is_err()
        );
    }
}
