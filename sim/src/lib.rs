//! mpcrl-sim: rapier robots and batched environments (no rewards). See `sim/README.md`.
//!
//! - [`RobotModel`] from MJCF ([`load_mjcf_file`], [`parse_mjcf`]) or the shipped models in
//!   [`robots`];
//! - [`BatchSim`]: N independent worlds stepped with rayon, per-env seeded randomisation, pushes
//!   and resets, bit-identical for a seed at any thread count;
//! - [`Sensors`]: base state, IMU, joints, foot contact wrenches, CoM and momenta;
//! - rendering support: [`ShapeModel`]s per body plus [`BatchSim::body_poses`], and the
//!   [`DebugDraw`] trait.

pub mod batch;
pub mod bench;

pub mod config;
pub mod debug_draw;
pub mod error;
pub mod math;
pub mod mjcf;
pub mod model;
pub mod rng;
pub mod robots;
pub mod sensors;
mod world;

pub use batch::BatchSim;
pub use config::{
    GroundConfig, JointRepresentation, PushConfig, RandomPush, RandomizationConfig, ResetConfig,
    SimConfig,
};
pub use debug_draw::{DebugDraw, DebugPrimitive, DebugRecorder, NoDebugDraw, Rgba, draw_sensors};
pub use error::{MjcfError, SimError};
pub use math::Pose3;
pub use mjcf::{load_mjcf_file, parse_mjcf};
pub use model::{
    BodyJoint, BodyModel, JointModel, PdGains, RobotModel, ShapeKind, ShapeModel, SiteModel,
    gains_from_effective_inertia,
};
pub use sensors::{FootSensor, Sensors};
pub use world::Push;
