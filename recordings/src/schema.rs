//! The recording schema: topics, the `mpcrl.v1` protobuf messages and their embedded descriptors.
//!
//! Every project message is a prost struct whose field numbers are mirrored, field by field, in a
//! hand-built [`prost_types::FileDescriptorProto`] ([`file_descriptor_set`]). The serialized
//! `FileDescriptorSet` is the MCAP schema data (encoding `protobuf`), so generic tools (Foxglove, the
//! Python `mcap-protobuf-support` decoder, rerun's MCAP importer) decode every message without a
//! `.proto` file. The Foxglove well-known messages (`foxglove.FrameTransforms`,
//! `foxglove.SceneUpdate`, `foxglove.CompressedImage`) come with their descriptors from the
//! `foxglove` crate.
//!
//! Arrays are flat, packed `repeated float` in row-major order; the leading dimension is the env.
//! One message per control step carries every env (never one message per body), which is what
//! keeps a 256-env humanoid recording under 1 KB per env per control step.

use prost::Message;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{
    DescriptorProto, EnumDescriptorProto, EnumValueDescriptorProto, FieldDescriptorProto,
    FileDescriptorProto, FileDescriptorSet,
};

/// Version of the recording schema, written to the `run` metadata record as `schema_version`.
///
/// Readers accept any file whose major version is at most [`SCHEMA_VERSION_MAJOR`]; a newer major
/// version is refused with [`crate::RecordingError::NewerSchema`]. Minor versions only add fields.
pub const SCHEMA_VERSION: &str = "1.0";
/// Major part of [`SCHEMA_VERSION`].
pub const SCHEMA_VERSION_MAJOR: u32 = 1;
/// Protobuf package of the project messages.
pub const PROTO_PACKAGE: &str = "mpcrl.v1";
/// File name of the project's protobuf file inside the embedded descriptor set.
pub const PROTO_FILE: &str = "mpcrl/v1/recording.proto";

/// MCAP topics written by [`crate::Recorder`].
pub mod topic {
    /// Body names per env (latched: written once, at log time 0).
    pub const BODY_NAMES: &str = "/sim/body_names";
    /// Packed poses of every body of every env ([`super::BodyStates`]).
    pub const BODIES: &str = "/sim/bodies";
    /// Reward term names and initial weights (latched: written once).
    pub const TERM_NAMES: &str = "/learn/term_names";
    /// Raw per-env reward term values and current weights ([`super::RewardTerms`]).
    pub const REWARD_TERMS: &str = "/learn/reward_terms";
    /// Per-env landmark rewards ([`super::LandmarkRewards`]).
    pub const LANDMARK_REWARDS: &str = "/learn/landmark_rewards";
    /// Training iteration metrics ([`super::IterationMetrics`]).
    pub const ITERATION: &str = "/learn/iteration";
    /// MPC plans of every env solved at this step ([`super::MpcPlans`]).
    pub const MPC_PLAN: &str = "/mpc/plan";
    /// Discrete events ([`super::Event`]).
    pub const EVENTS: &str = "/events";
    /// Foxglove `FrameTransforms` for the 3D panel (optional, selected envs).
    pub const TF: &str = "/tf";
    /// Foxglove `SceneUpdate` (optional: cubes, spheres, cylinders, arrows, lines).
    pub const SCENE: &str = "/scene";
    /// Rendered frames as Foxglove `CompressedImage` (PNG).
    pub const FRAMES: &str = "/render/frame";
}

/// Latched list of body names, in the order of [`BodyStates`] (`mpcrl.v1.BodyNames`).
#[derive(Clone, PartialEq, Message)]
pub struct BodyNames {
    /// Body names, `bodies_per_env` of them.
    #[prost(string, repeated, tag = "1")]
    pub names: Vec<String>,
}

/// Poses of every body of every env at one control step (`mpcrl.v1.BodyStates`).
#[derive(Clone, PartialEq, Message)]
pub struct BodyStates {
    /// Number of envs.
    #[prost(uint32, tag = "1")]
    pub num_envs: u32,
    /// Number of bodies per env.
    #[prost(uint32, tag = "2")]
    pub bodies_per_env: u32,
    /// World-frame body positions in metres, `[env][body][xyz]`.
    #[prost(float, repeated, tag = "3")]
    pub position_m: Vec<f32>,
    /// `world_from_body` rotations as unit quaternions, `[env][body][xyzw]`.
    #[prost(float, repeated, tag = "4")]
    pub orientation_xyzw: Vec<f32>,
}

/// Latched reward term names and their initial weights (`mpcrl.v1.TermNames`).
#[derive(Clone, PartialEq, Message)]
pub struct TermNames {
    /// Term names, in the column order of [`RewardTerms::raw`].
    #[prost(string, repeated, tag = "1")]
    pub names: Vec<String>,
    /// Initial weights, one per term.
    #[prost(float, repeated, tag = "2")]
    pub weights: Vec<f32>,
}

/// Raw per-env reward term values of one control step and the weights in force (`mpcrl.v1.RewardTerms`).
#[derive(Clone, PartialEq, Message)]
pub struct RewardTerms {
    /// Number of envs.
    #[prost(uint32, tag = "1")]
    pub num_envs: u32,
    /// Raw (unweighted) term values, `[env][term]`.
    #[prost(float, repeated, tag = "2")]
    pub raw: Vec<f32>,
    /// Weights in force at this step, one per term (live edits show up here).
    #[prost(float, repeated, tag = "3")]
    pub weights: Vec<f32>,
}

/// Per-env landmark rewards of one control step (`mpcrl.v1.LandmarkRewards`).
#[derive(Clone, PartialEq, Message)]
pub struct LandmarkRewards {
    /// Number of envs.
    #[prost(uint32, tag = "1")]
    pub num_envs: u32,
    /// Number of landmarks per env.
    #[prost(uint32, tag = "2")]
    pub num_landmarks: u32,
    /// Landmark rewards, `[env][landmark]`.
    #[prost(float, repeated, tag = "3")]
    pub reward: Vec<f32>,
}

/// Solve status of one MPC problem (`mpcrl.v1.SolveStatus`). Non-convergence is data, not an error.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum SolveStatus {
    /// Not set (a reader of a newer file may see this for unknown values).
    Unspecified = 0,
    /// Converged within tolerance.
    Solved = 1,
    /// Stopped at the iteration limit.
    MaxIterations = 2,
    /// A NaN or infinity appeared in the iterates.
    NumericalError = 3,
    /// The problem was detected infeasible.
    Infeasible = 4,
}

/// MPC plans of the envs solved at one step (`mpcrl.v1.MpcPlans`).
#[derive(Clone, PartialEq, Message)]
pub struct MpcPlans {
    /// Number of plans in this message (= `env_ids.len()`).
    #[prost(uint32, tag = "1")]
    pub num_envs: u32,
    /// Horizon length N (inputs per plan; states per plan are N + 1).
    #[prost(uint32, tag = "2")]
    pub horizon: u32,
    /// State dimension.
    #[prost(uint32, tag = "3")]
    pub state_dim: u32,
    /// Input dimension.
    #[prost(uint32, tag = "4")]
    pub input_dim: u32,
    /// Landmarks per plan.
    #[prost(uint32, tag = "5")]
    pub num_landmarks: u32,
    /// Env index of each plan.
    #[prost(uint32, repeated, tag = "6")]
    pub env_ids: Vec<u32>,
    /// Predicted states, `[plan][k = 0..=N][state]`.
    #[prost(float, repeated, tag = "7")]
    pub predicted_states: Vec<f32>,
    /// Predicted inputs, `[plan][k = 0..N][input]`.
    #[prost(float, repeated, tag = "8")]
    pub predicted_inputs: Vec<f32>,
    /// Landmark states, `[plan][landmark][state]`.
    #[prost(float, repeated, tag = "9")]
    pub landmarks: Vec<f32>,
    /// Solve status per plan.
    #[prost(enumeration = "SolveStatus", repeated, tag = "10")]
    pub status: Vec<i32>,
    /// Solver iterations per plan.
    #[prost(uint32, repeated, tag = "11")]
    pub iterations: Vec<u32>,
    /// Final primal residual per plan.
    #[prost(float, repeated, tag = "12")]
    pub primal_residual: Vec<f32>,
    /// Final dual residual per plan.
    #[prost(float, repeated, tag = "13")]
    pub dual_residual: Vec<f32>,
}

/// One named scalar (`mpcrl.v1.Scalar`).
#[derive(Clone, PartialEq, Message)]
pub struct Scalar {
    /// Name of the scalar.
    #[prost(string, tag = "1")]
    pub name: String,
    /// Value.
    #[prost(double, tag = "2")]
    pub value: f64,
}

/// Metrics of one training iteration (`mpcrl.v1.IterationMetrics`).
#[derive(Clone, PartialEq, Message)]
pub struct IterationMetrics {
    /// Iteration index (0-based).
    #[prost(uint64, tag = "1")]
    pub iteration: u64,
    /// Env steps collected so far, all envs together.
    #[prost(uint64, tag = "2")]
    pub env_steps: u64,
    /// Mean undiscounted episode return of episodes finished in this iteration.
    #[prost(double, tag = "3")]
    pub mean_episode_return: f64,
    /// Mean episode length in control steps.
    #[prost(double, tag = "4")]
    pub mean_episode_length: f64,
    /// PPO surrogate (policy) loss.
    #[prost(double, tag = "5")]
    pub policy_loss: f64,
    /// Value function loss.
    #[prost(double, tag = "6")]
    pub value_loss: f64,
    /// Mean policy entropy.
    #[prost(double, tag = "7")]
    pub entropy: f64,
    /// Approximate KL divergence between old and new policy.
    #[prost(double, tag = "8")]
    pub approx_kl: f64,
    /// Learning rate used.
    #[prost(double, tag = "9")]
    pub learning_rate: f64,
    /// Further named metrics.
    #[prost(message, repeated, tag = "10")]
    pub extra: Vec<Scalar>,
}

/// Kind of an [`Event`] (`mpcrl.v1.EventKind`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum EventKind {
    /// Not set.
    Unspecified = 0,
    /// Envs were reset (`env_ids`).
    Reset = 1,
    /// A push was applied (`env_ids`, `vector` = force in N, world frame; `name` = body).
    Push = 2,
    /// A parameter was edited (`name` = key, `value` = new value, `previous_value`).
    ParamEdit = 3,
    /// A checkpoint was written (`name` = path).
    Checkpoint = 4,
    /// A NaN was detected (`name` = where, `env_ids`).
    NanDetected = 5,
}

/// A discrete event (`mpcrl.v1.Event`).
#[derive(Clone, PartialEq, Message)]
pub struct Event {
    /// Kind of event.
    #[prost(enumeration = "EventKind", tag = "1")]
    pub kind: i32,
    /// Envs concerned (empty = all or none, depending on kind).
    #[prost(uint32, repeated, tag = "2")]
    pub env_ids: Vec<u32>,
    /// Name: parameter key, checkpoint path, body pushed, stage where a NaN appeared.
    #[prost(string, tag = "3")]
    pub name: String,
    /// New value (TOML literal) of a parameter edit.
    #[prost(string, tag = "4")]
    pub value: String,
    /// Previous value (TOML literal) of a parameter edit.
    #[prost(string, tag = "5")]
    pub previous_value: String,
    /// Numeric payload (push force in N, world frame).
    #[prost(float, repeated, tag = "6")]
    pub vector: Vec<f32>,
}

/// Names (without package) of the project message types, in descriptor order.
pub const MESSAGE_NAMES: [&str; 9] = [
    "BodyNames",
    "BodyStates",
    "TermNames",
    "RewardTerms",
    "LandmarkRewards",
    "MpcPlans",
    "Scalar",
    "IterationMetrics",
    "Event",
];

fn field(name: &str, number: i32, ty: Type, repeated: bool) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.to_string()),
        number: Some(number),
        label: Some(if repeated {
            Label::Repeated
        } else {
            Label::Optional
        } as i32),
        r#type: Some(ty as i32),
        json_name: Some(json_name(name)),
        ..Default::default()
    }
}

fn typed_field(
    name: &str,
    number: i32,
    ty: Type,
    type_name: &str,
    repeated: bool,
) -> FieldDescriptorProto {
    FieldDescriptorProto {
        type_name: Some(format!(".{PROTO_PACKAGE}.{type_name}")),
        ..field(name, number, ty, repeated)
    }
}

fn json_name(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    let mut upper = false;
    for c in name.chars() {
        if c == '_' {
            upper = true;
        } else if upper {
            out.extend(c.to_uppercase());
            upper = false;
        } else {
            out.push(c);
        }
    }
    out
}

fn message(name: &str, fields: Vec<FieldDescriptorProto>) -> DescriptorProto {
    DescriptorProto {
        name: Some(name.to_string()),
        field: fields,
        ..Default::default()
    }
}

fn enumeration(name: &str, values: &[(&str, i32)]) -> EnumDescriptorProto {
    EnumDescriptorProto {
        name: Some(name.to_string()),
        value: values
            .iter()
            .map(|(n, v)| EnumValueDescriptorProto {
                name: Some((*n).to_string()),
                number: Some(*v),
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    }
}

/// The `mpcrl/v1/recording.proto` file descriptor, field for field the prost structs above.
pub fn file_descriptor() -> FileDescriptorProto {
    use Type::{Double, Enum, Float, Message as Msg, String as Str, Uint32, Uint64};
    FileDescriptorProto {
        name: Some(PROTO_FILE.to_string()),
        package: Some(PROTO_PACKAGE.to_string()),
        syntax: Some("proto3".to_string()),
        message_type: vec![
            message("BodyNames", vec![field("names", 1, Str, true)]),
            message(
                "BodyStates",
                vec![
                    field("num_envs", 1, Uint32, false),
                    field("bodies_per_env", 2, Uint32, false),
                    field("position_m", 3, Float, true),
                    field("orientation_xyzw", 4, Float, true),
                ],
            ),
            message(
                "TermNames",
                vec![
                    field("names", 1, Str, true),
                    field("weights", 2, Float, true),
                ],
            ),
            message(
                "RewardTerms",
                vec![
                    field("num_envs", 1, Uint32, false),
                    field("raw", 2, Float, true),
                    field("weights", 3, Float, true),
                ],
            ),
            message(
                "LandmarkRewards",
                vec![
                    field("num_envs", 1, Uint32, false),
                    field("num_landmarks", 2, Uint32, false),
                    field("reward", 3, Float, true),
                ],
            ),
            message(
                "MpcPlans",
                vec![
                    field("num_envs", 1, Uint32, false),
                    field("horizon", 2, Uint32, false),
                    field("state_dim", 3, Uint32, false),
                    field("input_dim", 4, Uint32, false),
                    field("num_landmarks", 5, Uint32, false),
                    field("env_ids", 6, Uint32, true),
                    field("predicted_states", 7, Float, true),
                    field("predicted_inputs", 8, Float, true),
                    field("landmarks", 9, Float, true),
                    typed_field("status", 10, Enum, "SolveStatus", true),
                    field("iterations", 11, Uint32, true),
                    field("primal_residual", 12, Float, true),
                    field("dual_residual", 13, Float, true),
                ],
            ),
            message(
                "Scalar",
                vec![
                    field("name", 1, Str, false),
                    field("value", 2, Double, false),
                ],
            ),
            message(
                "IterationMetrics",
                vec![
                    field("iteration", 1, Uint64, false),
                    field("env_steps", 2, Uint64, false),
                    field("mean_episode_return", 3, Double, false),
                    field("mean_episode_length", 4, Double, false),
                    field("policy_loss", 5, Double, false),
                    field("value_loss", 6, Double, false),
                    field("entropy", 7, Double, false),
                    field("approx_kl", 8, Double, false),
                    field("learning_rate", 9, Double, false),
                    typed_field("extra", 10, Msg, "Scalar", true),
                ],
            ),
            message(
                "Event",
                vec![
                    typed_field("kind", 1, Enum, "EventKind", false),
                    field("env_ids", 2, Uint32, true),
                    field("name", 3, Str, false),
                    field("value", 4, Str, false),
                    field("previous_value", 5, Str, false),
                    field("vector", 6, Float, true),
                ],
            ),
        ],
        enum_type: vec![
            enumeration(
                "SolveStatus",
                &[
                    ("SOLVE_STATUS_UNSPECIFIED", 0),
                    ("SOLVE_STATUS_SOLVED", 1),
                    ("SOLVE_STATUS_MAX_ITERATIONS", 2),
                    ("SOLVE_STATUS_NUMERICAL_ERROR", 3),
                    ("SOLVE_STATUS_INFEASIBLE", 4),
                ],
            ),
            enumeration(
                "EventKind",
                &[
                    ("EVENT_KIND_UNSPECIFIED", 0),
                    ("EVENT_KIND_RESET", 1),
                    ("EVENT_KIND_PUSH", 2),
                    ("EVENT_KIND_PARAM_EDIT", 3),
                    ("EVENT_KIND_CHECKPOINT", 4),
                    ("EVENT_KIND_NAN_DETECTED", 5),
                ],
            ),
        ],
        ..Default::default()
    }
}

/// The serialized `FileDescriptorSet` holding [`file_descriptor`]: the MCAP schema data of every
/// project channel (the schema name selects the message inside it).
pub fn file_descriptor_set() -> Vec<u8> {
    FileDescriptorSet {
        file: vec![file_descriptor()],
    }
    .encode_to_vec()
}

/// Fully qualified protobuf name of a project message, e.g. `mpcrl.v1.BodyStates`.
pub fn full_name(message: &str) -> String {
    format!("{PROTO_PACKAGE}.{message}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptor_names_every_message_with_the_prost_field_numbers() {
        let file = file_descriptor();
        let names: Vec<&str> = file
            .message_type
            .iter()
            .filter_map(|m| m.name.as_deref())
            .collect();
        assert_eq!(names, MESSAGE_NAMES);
        // A message encoded by prost with field 13 set must be a field the descriptor knows.
        let plans = file
            .message_type
            .iter()
            .find(|m| m.name.as_deref() == Some("MpcPlans"));
        let numbers: Vec<i32> = plans
            .map(|m| m.field.iter().filter_map(|f| f.number).collect())
            .unwrap_or_default();
        assert_eq!(numbers, (1..=13).collect::<Vec<_>>());
        assert_eq!(json_name("orientation_xyzw"), "orientationXyzw");
        // The set decodes back to the same descriptor.
        let set = FileDescriptorSet::decode(file_descriptor_set().as_slice()).expect("decodes");
        assert_eq!(set.file, vec![file]);
    }
}
