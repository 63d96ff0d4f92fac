//! Errors of the RL core.

use std::path::PathBuf;

/// Everything that can go wrong in `rl`: bad configs, shape mismatches between an env and a
/// learner, and unreadable or mismatched checkpoint/ONNX files.
#[derive(Debug, thiserror::Error)]
pub enum RlError {
    /// A config value is out of range or of the wrong type; `path` is the dotted key.
    #[error("config `{path}`: {message}")]
    Config {
        /// Dotted path of the offending key, e.g. `algorithm.clip_param`.
        path: String,
        /// What was expected and what was found.
        message: String,
    },
    /// A config key that the schema does not have.
    #[error("config `{path}`: unknown key (known keys here: {known})")]
    UnknownKey {
        /// Dotted path of the unknown key.
        path: String,
        /// Comma-separated keys valid at that level.
        known: String,
    },
    /// A config text that is not valid TOML/JSON at all.
    #[error("config: cannot parse: {0}")]
    Parse(String),
    /// The env does not provide an observation group that the config names.
    #[error("env has no observation group `{group}` (config `{field}`; env groups: {available})")]
    MissingObsGroup {
        /// Group name asked for.
        group: String,
        /// Config field that names it.
        field: String,
        /// Comma-separated groups the env has.
        available: String,
    },
    /// A buffer of the wrong length was handed to a network or learner.
    #[error("{what}: expected {expected} values, got {got}")]
    Shape {
        /// Which buffer (e.g. `actor input`).
        what: String,
        /// Expected element count.
        expected: usize,
        /// Actual element count.
        got: usize,
    },
    /// A mirror map (symmetry augmentation) that is not a signed involution.
    #[error("mirror map: {0}")]
    Mirror(String),
    /// The env spec changed between the runner's creation and a step or checkpoint load.
    #[error("env spec mismatch: {0}")]
    EnvMismatch(String),
    /// I/O on a checkpoint or export file.
    #[error("{path}: {source}")]
    Io {
        /// File being read or written.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A checkpoint file that is not in our format, truncated, or from another network shape.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// File being read.
        path: PathBuf,
        /// What is wrong, naming the section/field and the expected value.
        message: String,
    },
    /// The env could not restore a saved env state.
    #[error("env state: {0}")]
    EnvState(String),
}

/// Result alias for the RL core.
pub type RlResult<T> = Result<T, RlError>;

pub(crate) fn shape_err(what: &str, expected: usize, got: usize) -> RlError {
    RlError::Shape {
        what: what.to_string(),
        expected,
        got,
    }
}
