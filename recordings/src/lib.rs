//! # mpcrl-recordings
//!
//! MCAP recordings of mpcrl runs: the schema (protobuf messages with their descriptors embedded,
//! Foxglove well-known schemas for 3D), a streaming [`Recorder`] that survives SIGKILL, a tolerant
//! streaming [`Reader`], a tolerance-based [`compare`] and [`inspect`]. A leaf crate: it depends on
//! no other workspace crate. See `recordings/README.md` for the file format and design numbers.
//!
//! ```no_run
//! use mpcrl_recordings::{Recorder, RunHeader, Reader};
//! # fn main() -> Result<(), mpcrl_recordings::RecordingError> {
//! let header = RunHeader { num_envs: 2, body_names: vec!["pelvis".into()], ..Default::default() };
//! let mut rec = Recorder::create("run.mcap", header)?;
//! rec.log_bodies(20_000_000, &[0.0; 6], &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])?;
//! rec.flush()?; // at an episode / iteration boundary
//! rec.finish()?;
//! for msg in Reader::open("run.mcap")? {
//!     let msg = msg?;
//!     println!("{} at {} ns", msg.channel.topic, msg.log_time_ns);
//! }
//! # Ok(()) }
//! ```

pub mod compare;
pub mod error;
pub mod reader;
pub mod schema;
pub mod synthetic;
pub mod writer;

pub use compare::{
    CompareReport, Divergence, FieldReport, Tolerance, Tolerances, TopicReport, compare,
};
pub use error::RecordingError;
pub use reader::{
    ChannelInfo, InspectReport, Payload, ReadFilter, Reader, RecordedMessage, RunInfo, Survival,
    TopicStats, inspect, recover,
};
pub use schema::{
    BodyNames, BodyStates, Event, EventKind, IterationMetrics, LandmarkRewards, MpcPlans,
    RewardTerms, SCHEMA_VERSION, Scalar, SolveStatus, TermNames, topic,
};
pub use synthetic::{Perturbation, SyntheticSpec, write_synthetic};
pub use writer::{
    PlanBatch, Recorder, RecorderOptions, RecordingSummary, Rgba, RunHeader, SceneEntityInput,
    ScenePrimitive,
};

/// Foxglove message types used on `/tf`, `/scene` and `/render/frame` (re-exported for readers).
pub use foxglove::messages as foxglove_messages;
