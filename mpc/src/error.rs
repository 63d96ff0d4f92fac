//! Error type of the crate.

/// Formats an optional stage index for error messages (`" stage 3"` or nothing).
fn stage_suffix(stage: &Option<usize>) -> String {
    match stage {
        Some(k) => format!(" stage {k}"),
        None => String::new(),
    }
}

/// Errors of problem construction, validation, JSON I/O and configuration.
///
/// Solver non-convergence and NaN inputs are *not* errors: they are reported per env as a
/// [`crate::SolveStatus`].
#[derive(Debug, thiserror::Error)]
pub enum MpcError {
    /// A vector or matrix has the wrong length.
    #[error("env {env}: field `{field}`{}: expected length {expected}, got {got}", stage_suffix(.stage))]
    Dimension {
        /// Env index in the batch.
        env: usize,
        /// Field name as spelled in the JSON format.
        field: &'static str,
        /// Stage index, where the field is per stage.
        stage: Option<usize>,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A value is out of its allowed range (negative weight, lower bound above upper bound, ...).
    #[error("env {env}: field `{field}`{} index {index}: {reason}", stage_suffix(.stage))]
    Value {
        /// Env index in the batch.
        env: usize,
        /// Field name as spelled in the JSON format.
        field: &'static str,
        /// Stage index, where the field is per stage.
        stage: Option<usize>,
        /// Component index inside the vector.
        index: usize,
        /// What was expected.
        reason: String,
    },
    /// Envs of one batch disagree on a shared dimension.
    #[error(
        "env {env}: field `{field}` is {got} but env 0 has {expected} (all envs of a batch share nx, nu, horizon_steps)"
    )]
    BatchMismatch {
        /// Env index in the batch.
        env: usize,
        /// Dimension name.
        field: &'static str,
        /// Value of env 0 (or of the solver).
        expected: usize,
        /// Value of this env.
        got: usize,
    },
    /// Number of problems or inputs does not match the solver's env count.
    #[error("{what}: expected {expected} envs, got {got}")]
    EnvCount {
        /// Which call.
        what: &'static str,
        /// Env count of the solver.
        expected: usize,
        /// Count passed.
        got: usize,
    },
    /// Env index out of range.
    #[error("env index {index} out of range (num_envs = {num_envs})")]
    EnvIndex {
        /// Index passed.
        index: usize,
        /// Number of envs.
        num_envs: usize,
    },
    /// Invalid configuration value.
    #[error("config field `{field}`: {reason}")]
    Config {
        /// Field name.
        field: &'static str,
        /// What was expected.
        reason: String,
    },
    /// JSON (de)serialization failed.
    #[error("JSON {context}: {error}")]
    Json {
        /// What was being read or written.
        context: String,
        /// Underlying error (in the message, not chained, so it prints once).
        error: serde_json::Error,
    },
    /// File I/O failed.
    #[error("{path}: {error}")]
    Io {
        /// File path.
        path: String,
        /// Underlying error (in the message, not chained, so it prints once).
        error: std::io::Error,
    },
    /// The Clarabel reference could not be set up.
    #[error("env {env}: Clarabel setup failed: {message}")]
    Reference {
        /// Env index.
        env: usize,
        /// Clarabel's message.
        message: String,
    },
}
