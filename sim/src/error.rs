//! Error types of the crate.

/// Errors from reading an MJCF file. Every variant names the file; element errors also name the
/// element and its line.
#[derive(Debug, thiserror::Error)]
pub enum MjcfError {
    /// The file could not be read.
    #[error("{file}: cannot read MJCF file: {source}")]
    Io {
        /// Path of the file.
        file: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not well-formed XML.
    #[error("{file}:{line}:{column}: malformed XML: {message}")]
    Xml {
        /// Path or label of the file.
        file: String,
        /// 1-based line.
        line: u32,
        /// 1-based column.
        column: u32,
        /// Parser message.
        message: String,
    },
    /// An element is missing something, has a bad value, or uses an unsupported feature.
    #[error("{file}:{line}: <{element}>: {message}")]
    Element {
        /// Path or label of the file.
        file: String,
        /// Element name, with its `name` attribute when it has one.
        element: String,
        /// 1-based line of the element's start tag.
        line: u32,
        /// What is wrong and what was expected.
        message: String,
    },
}

/// Errors from building or driving a [`crate::BatchSim`].
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A slice passed to the simulator has the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    BadLength {
        /// Which argument.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// An environment index is out of range.
    #[error("env index {env} out of range (num_envs = {num_envs})")]
    BadEnv {
        /// The index.
        env: usize,
        /// Number of environments.
        num_envs: usize,
    },
    /// A configuration value is invalid.
    #[error("sim config field `{field}`: {message}")]
    Config {
        /// Field path, e.g. `physics_dt_secs`.
        field: &'static str,
        /// What was expected.
        message: String,
    },
    /// The model cannot be turned into a rapier world.
    #[error("robot model `{model}`: {message}")]
    Model {
        /// Model name.
        model: String,
        /// What is wrong.
        message: String,
    },
    /// Building the rayon thread pool failed.
    #[error("rayon thread pool with {threads} threads: {message}")]
    ThreadPool {
        /// Requested threads.
        threads: usize,
        /// Error text.
        message: String,
    },
}
