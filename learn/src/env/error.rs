//! Errors of the environment layer: configuration (with the dotted path of the offending field)
//! and environment construction.
use thiserror::Error;

/// A configuration problem, always naming the dotted path of the field and what was expected.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    /// A TOML document could not be parsed or did not match the typed schema.
    #[error("config: cannot read {source_name}: {message}")]
    Parse {
        /// Where the document came from (a file path, "preset <task>", "override").
        source_name: String,
        /// The parser's message (contains the key path and line for schema errors).
        message: String,
    },
    /// A dotted override names a path that does not exist in the task config.
    #[error("config: unknown override path `{path}` (no field `{segment}` under `{parent}`)")]
    UnknownPath {
        /// The full dotted path as normalised (snake_case).
        path: String,
        /// The first segment that does not exist.
        segment: String,
        /// The path of the table that was searched (`<root>` for the top level).
        parent: String,
    },
    /// A dotted override is malformed (e.g. a flag without a value).
    #[error("config: bad override `{flag}`: {message}")]
    BadOverride {
        /// The flag as given on the command line.
        flag: String,
        /// What is wrong with it.
        message: String,
    },
    /// A field holds a value outside its valid range.
    #[error("config: `{path}` = {got}: expected {expected}")]
    Invalid {
        /// Dotted path of the field.
        path: String,
        /// The value found, printed.
        got: String,
        /// The valid range or form.
        expected: String,
    },
    /// No task is registered under this name.
    #[error("unknown task `{name}`; registered tasks: {known}")]
    UnknownTask {
        /// The name asked for.
        name: String,
        /// Comma-separated registered names.
        known: String,
    },
}

/// A problem building or running an environment.
#[derive(Debug, Error)]
pub enum EnvError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A term needs something the robot does not have (e.g. a joint or body name).
    #[error("env `{task}`: term `{term}` needs {needs}, which robot `{robot}` lacks")]
    MissingRobotPart {
        /// The task name.
        task: String,
        /// The term (dotted config path).
        term: String,
        /// What is missing.
        needs: String,
        /// The robot name.
        robot: String,
    },
    /// A buffer handed in has the wrong length.
    #[error("env: `{what}` has length {got}, expected {expected}")]
    Shape {
        /// The buffer.
        what: String,
        /// Its length.
        got: usize,
        /// The expected length.
        expected: usize,
    },
    /// The simulator refused to build the scene.
    #[error("env: simulator: {0}")]
    Sim(String),
    /// The MPC planner refused to build.
    #[error("env: mpc planner: {0}")]
    Mpc(String),
    /// The learner (PPO runner, checkpoint, export) failed.
    #[error("env: learner: {0}")]
    Learner(String),
    /// Reading or writing a run directory failed.
    #[error("env: {path}: {message}")]
    Io {
        /// The file or folder.
        path: String,
        /// The OS message.
        message: String,
    },
}
