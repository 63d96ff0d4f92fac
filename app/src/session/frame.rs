//! The immutable snapshots the session publishes for viewers, and the event log.

use std::sync::Arc;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::params::{ParamClass, ParamSpec};
use crate::render::{Pose, Rgba, Shape};

/// A body's visual: its shape in the body frame and colour. Fixed for a session.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyVisual {
    /// Body name (e.g. `torso`).
    pub name: String,
    /// Shape in the body frame.
    pub shape: Shape,
    /// Shape placement in the body frame.
    pub body_from_shape: Pose,
    /// Colour.
    pub color: Rgba,
}

/// One MPC landmark of the selected env's plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Landmark {
    /// Plan stage the landmark sits at.
    pub stage: u32,
    /// Predicted position in the env's world frame.
    pub position_m: Vec3,
    /// Reward weight of this landmark.
    pub weight: f32,
    /// Distance from the landmark's reference.
    pub error_m: f32,
    /// Its reward term value `exp(-(error/sigma)^2)` in `[0, 1]`.
    pub reward: f32,
}

/// The plan of one env: predicted CoM path, landmarks, footholds and contact forces.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlanView {
    /// Predicted CoM positions over the horizon, stage 0 first, env world frame.
    pub com_path_m: Vec<Vec3>,
    /// Landmarks along the path.
    pub landmarks: Vec<Landmark>,
    /// Planned footholds.
    pub footholds_m: Vec<Vec3>,
    /// Planned contact forces `(application point, force)` in newtons.
    pub planned_forces_n: Vec<(Vec3, Vec3)>,
    /// Measured contact forces `(application point, force)` in newtons.
    pub measured_forces_n: Vec<(Vec3, Vec3)>,
}

/// What produced the plan and how the last solve went.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SolverView {
    /// Solver name (e.g. `closed-loop LIP rollout`).
    pub solver: String,
    /// Status text of the last solve (e.g. `Solved`).
    pub status: String,
    /// Iterations of the last solve (0 for a closed-form rollout).
    pub iterations: u32,
    /// Wall time of the last solve.
    pub solve_time_secs: f64,
}

/// What happened, for the event log the recorder writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EventKind {
    /// A parameter changed.
    ParamEdit {
        /// Dotted path.
        path: String,
        /// Value before.
        old: f64,
        /// Value after.
        new: f64,
        /// How it was applied.
        class: ParamClass,
    },
    /// All envs were reset with this seed.
    Reset {
        /// Seed used.
        seed: u64,
    },
    /// A push was applied to one env.
    Push {
        /// Env index.
        env: u32,
        /// Horizontal impulse.
        impulse_n_s: [f32; 3],
    },
    /// The command velocity changed.
    CommandVelocity {
        /// Forward, lateral velocity and yaw rate (m/s, m/s, rad/s).
        twist: [f32; 3],
    },
    /// The run was paused or resumed.
    Pause {
        /// Whether the session is paused now.
        paused: bool,
    },
    /// The playback speed changed.
    Speed {
        /// Simulated seconds per wall second.
        speed: f32,
    },
    /// Another env was selected.
    SelectEnv {
        /// Env index.
        env: u32,
    },
}

/// One entry of the event log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionEvent {
    /// Control step at whose start the event applied.
    pub step: u64,
    /// Simulated time then.
    pub sim_time_secs: f64,
    /// What happened.
    pub kind: EventKind,
}

/// An immutable snapshot of the session after a step boundary.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frame {
    /// Env name.
    pub env_name: String,
    /// Control steps taken since the session started (resets do not rewind it).
    pub step: u64,
    /// Simulated time.
    pub sim_time_secs: f64,
    /// Control period.
    pub control_dt_secs: f64,
    /// Number of envs.
    pub num_envs: u32,
    /// Whether the session is paused.
    pub paused: bool,
    /// Playback speed (simulated seconds per wall second).
    pub speed: f32,
    /// Real-time factor measured over the last second of stepping (0 when paused).
    pub measured_speed: f32,
    /// Selected env.
    pub selected_env: u32,
    /// Command velocity (forward, lateral m/s; yaw rate rad/s).
    pub command_twist: [f32; 3],
    /// Body visuals, shared across frames.
    pub bodies: Arc<Vec<BodyVisual>>,
    /// World poses, `[num_envs × bodies.len()]`, each env in its own world frame.
    pub body_poses: Vec<Pose>,
    /// Reward term names.
    pub term_names: Arc<Vec<String>>,
    /// Reward term weights, one per term.
    pub term_weights: Vec<f32>,
    /// Raw (unweighted) reward term values, `[num_envs × terms]`.
    pub term_raw: Vec<f32>,
    /// Landmark rewards of every env, `[num_envs × landmarks_per_env]`.
    pub landmark_rewards: Vec<f32>,
    /// Landmarks per env in `landmark_rewards`.
    pub landmarks_per_env: u32,
    /// Plan of the selected env (empty when the env has no planner).
    pub plan: PlanView,
    /// Solver of the selected env, if any.
    pub solver: Option<SolverView>,
    /// Parameters with their current values.
    pub params: Vec<ParamSpec>,
    /// The last events (at most [`RECENT_EVENTS`]).
    pub recent_events: Vec<SessionEvent>,
    /// Total events logged.
    pub event_count: usize,
    /// Last error a command caused (bad parameter value, unknown path), if any.
    pub last_error: Option<String>,
    /// Training progress when the session trains (`mpcrl gui <task> --train`), shared across
    /// frames (rebuilt once per iteration).
    pub training: Option<Arc<TrainingView>>,
    /// Whether the session steps as fast as it can instead of at `speed` × real time.
    pub free_run: bool,
    /// The trainer's env steps (`ManagerEnv::global_step`) when the session trains.
    pub trainer_global_step: Option<u64>,
}

/// One training iteration's metrics, as the curves panel plots them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct IterationPoint {
    /// Iterations completed (1-based).
    pub iteration: u32,
    /// Env steps collected so far.
    pub total_env_steps: u64,
    /// Mean return of the last finished episodes, if any finished.
    pub mean_episode_reward: Option<f64>,
    /// Mean per-step reward of the iteration's rollout.
    pub mean_step_reward: f64,
    /// `Episode_Reward/<term>` of the iteration: mean weighted return per term of the episodes
    /// that ended, `(term, value)`.
    pub terms: Vec<(String, f64)>,
}

/// Where a training run stands.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum TrainingState {
    /// Iterations are being run.
    #[default]
    Running,
    /// The run ended normally (max iterations, wall clock, or the session stopped it).
    Finished {
        /// The run directory.
        run_dir: String,
        /// The last checkpoint written.
        last_checkpoint: String,
        /// Wall-clock seconds of the run.
        wall_secs: f64,
        /// Env steps collected in total.
        total_env_steps: u64,
    },
    /// Training stopped with an error (the message names the stage).
    Failed(String),
}

impl TrainingState {
    /// True while iterations are being run.
    pub fn is_running(&self) -> bool {
        matches!(self, Self::Running)
    }
}

/// Training progress of a training session.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrainingView {
    /// The run directory (config.toml, checkpoints, metrics.csv, curves, recording.mcap).
    pub run_dir: String,
    /// Iterations completed.
    pub iteration: u32,
    /// The run's iteration target (`agent.max_iterations`).
    pub max_iterations: u32,
    /// Env steps collected so far.
    pub total_env_steps: u64,
    /// Env steps per second of the last iteration.
    pub steps_per_sec: f64,
    /// Wall-clock seconds since training started, at the last iteration.
    pub elapsed_secs: f64,
    /// Every iteration so far, oldest first.
    pub history: Vec<IterationPoint>,
    /// Running, finished or failed.
    pub state: TrainingState,
}

/// How many events a frame carries.
pub const RECENT_EVENTS: usize = 32;

impl Frame {
    /// The poses of one env's bodies, or an empty slice for an unknown env.
    pub fn env_poses(&self, env: u32) -> &[Pose] {
        let n = self.bodies.len();
        let start = env as usize * n;
        self.body_poses.get(start..start + n).unwrap_or(&[])
    }

    /// Raw term values of one env.
    pub fn env_terms(&self, env: u32) -> &[f32] {
        let n = self.term_names.len();
        let start = env as usize * n;
        self.term_raw.get(start..start + n).unwrap_or(&[])
    }

    /// Landmark rewards of one env.
    pub fn env_landmark_rewards(&self, env: u32) -> &[f32] {
        let n = self.landmarks_per_env as usize;
        let start = env as usize * n;
        self.landmark_rewards.get(start..start + n).unwrap_or(&[])
    }

    /// A parameter by path.
    pub fn param(&self, path: &str) -> Option<&ParamSpec> {
        self.params.iter().find(|p| p.path == path)
    }
}
