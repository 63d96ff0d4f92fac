//! Errors of the recordings crate. Every message names the file, topic or field concerned and,
//! where there is one, the expected value.

use std::path::PathBuf;

/// Everything that can go wrong writing, reading or comparing a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be created, opened, read or written.
    #[error("{path}: {action} failed: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done (`create`, `open`, `read`, `write`).
        action: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP library rejected a record or a write.
    #[error("{path}: MCAP {stage}: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The stage: `write`, `flush`, `finish`, `read record`, `read chunk`, ...
        stage: &'static str,
        /// The MCAP error.
        #[source]
        source: mcap::McapError,
    },
    /// The file does not start with the MCAP magic bytes.
    #[error(
        "{path}: not an MCAP file (expected the 8 magic bytes 89 4D 43 41 50 30 0D 0A at offset 0)"
    )]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The file has no `run` metadata record before its first message.
    #[error(
        "{path}: no `run` metadata record before the first chunk (expected one written by mpcrl-recordings)"
    )]
    MissingRunHeader {
        /// The file.
        path: PathBuf,
    },
    /// A field of the `run` metadata record is missing or malformed.
    #[error("{path}: `run` metadata field `{field}`: {problem}")]
    BadRunHeader {
        /// The file.
        path: PathBuf,
        /// The field.
        field: &'static str,
        /// What is wrong, with the expected form.
        problem: String,
    },
    /// The file was written with a newer major schema version than this reader understands.
    #[error(
        "{path}: schema version {found} is newer than this reader supports (major {supported}); \
         upgrade mpcrl to read it"
    )]
    NewerSchema {
        /// The file.
        path: PathBuf,
        /// The version in the file.
        found: String,
        /// The supported major version.
        supported: u32,
    },
    /// A message failed to decode as its schema.
    #[error(
        "{path}: message on `{topic}` at log time {log_time_ns} ns does not decode as {schema}: {source}"
    )]
    Decode {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The schema name.
        schema: String,
        /// Log time of the message.
        log_time_ns: u64,
        /// The protobuf error.
        #[source]
        source: prost::DecodeError,
    },
    /// A chunk declares a size above the reader's limit (corrupt length field or a foreign file).
    #[error(
        "{path}: chunk #{chunk_index} declares {size} uncompressed bytes, above the limit of {limit}"
    )]
    ChunkTooLarge {
        /// The file.
        path: PathBuf,
        /// Index of the chunk (0-based) in the file.
        chunk_index: u64,
        /// Declared uncompressed size.
        size: u64,
        /// The limit.
        limit: u64,
    },
    /// A chunk does not decompress to what its header promises (size, CRC, compression).
    #[error("{path}: chunk #{chunk_index} is corrupt: {problem}")]
    CorruptChunk {
        /// The file.
        path: PathBuf,
        /// Index of the chunk (0-based) in the file.
        chunk_index: u64,
        /// What is wrong, with the expected value.
        problem: String,
    },
    /// A message references a channel that was never declared.
    #[error(
        "{path}: message at log time {log_time_ns} ns references undeclared channel id {channel_id}"
    )]
    UnknownChannel {
        /// The file.
        path: PathBuf,
        /// The channel id.
        channel_id: u16,
        /// Log time of the message.
        log_time_ns: u64,
    },
    /// An argument of a `log_*` call has the wrong length.
    #[error("{topic}: field `{field}` has {got} values, expected {expected} ({shape})")]
    Shape {
        /// The topic being logged.
        topic: &'static str,
        /// The field.
        field: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
        /// The expected shape in words, e.g. `num_envs × bodies_per_env × 3`.
        shape: String,
    },
    /// A `log_*` call came after `finish()` or after a failed write.
    #[error("{path}: recorder is closed (finish() was called or an earlier write failed)")]
    Closed {
        /// The file.
        path: PathBuf,
    },
    /// A log time does not fit a Foxglove timestamp (u32 seconds).
    #[error("log time {time_ns} ns does not fit a foxglove.Timestamp (at most u32::MAX seconds)")]
    TimeOutOfRange {
        /// The log time.
        time_ns: u64,
    },
    /// The tolerance file is malformed.
    #[error("{path}: tolerances: {source}")]
    Tolerances {
        /// The file (or `<string>`).
        path: PathBuf,
        /// The TOML error.
        #[source]
        source: toml::de::Error,
    },
}
