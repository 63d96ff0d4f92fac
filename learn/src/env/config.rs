//! The typed task configuration: one root [`TaskConfig`] tree (serde + TOML,
//! `deny_unknown_fields` everywhere), its documented defaults and [`TaskConfig::validate`],
//! which reports the dotted path of the first bad value.
//!
//! Layout (mjlab's env cfg + rsl_rl's runner cfg):
//!
//! ```toml
//! task = "MPC-Guided-Locomotion-Biped"
//! [env]            # decimation, episode_length_secs
//! [env.scene]      # robot, num_envs, physics_dt_secs
//! [env.commands.twist] / [env.commands.gait]
//! [env.observations.actor.terms.<name>]   # kind = "...", noise = 0.05
//! [env.actions.joint_pos]                 # scale
//! [env.rewards.<name>]                    # weight = 2.0, term = { kind = "mpc_com", w = 1.0 }
//! [env.terminations.<name>]               # kind = "bad_orientation", limit_angle_rad = 1.22
//! [env.events.*] / [env.curriculum] / [env.mpc]
//! [agent]          # run settings; [agent.policy], [agent.algorithm]
//! ```
use serde::{Deserialize, Serialize};

use super::error::ConfigError;
use super::term_map::TermMap;

/// Root of a task's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// The registered task this config was resolved from (informational; default "").
    pub task: String,
    /// The environment: scene, managers, MPC.
    pub env: EnvConfig,
    /// The learner and run settings.
    pub agent: AgentConfig,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            task: String::new(),
            env: EnvConfig::default(),
            agent: AgentConfig::default(),
        }
    }
}

/// Which robot a scene holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotKind {
    /// The 12-joint biped of `mpcrl-sim` (`robots::biped()`).
    Biped,
    /// Westwood THEMIS, 28 actuated joints (`robots::themis()`).
    Themis,
}

impl RobotKind {
    /// Lower-case name used in configs and messages.
    pub fn name(self) -> &'static str {
        match self {
            Self::Biped => "biped",
            Self::Themis => "themis",
        }
    }
}

/// The environment part of a task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Robot, env count, physics step.
    pub scene: SceneConfig,
    /// Physics steps per policy step. Default 4 (200 Hz physics → 50 Hz policy, spec §3.3).
    pub decimation: u32,
    /// Episode length before a time-out (truncation). Default 20 s (1000 policy steps).
    pub episode_length_secs: f32,
    /// Velocity command and gait clock.
    pub commands: CommandsConfig,
    /// Observation groups `actor` and `critic`.
    pub observations: ObservationsConfig,
    /// The joint-position action.
    pub actions: ActionsConfig,
    /// Reward terms in order: name → weight and term.
    pub rewards: TermMap<RewardEntry>,
    /// Termination terms in order.
    pub terminations: TermMap<TerminationTerm>,
    /// Reset, interval (push) and startup (randomisation) events.
    pub events: EventsConfig,
    /// Command-range curriculum.
    pub curriculum: CurriculumConfig,
    /// The MPC command term and landmark settings.
    pub mpc: MpcTermConfig,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            scene: SceneConfig::default(),
            decimation: 4,
            episode_length_secs: 20.0,
            commands: CommandsConfig::default(),
            observations: ObservationsConfig::default(),
            actions: ActionsConfig::default(),
            rewards: TermMap::new(),
            terminations: TermMap::new(),
            events: EventsConfig::default(),
            curriculum: CurriculumConfig::default(),
            mpc: MpcTermConfig::default(),
        }
    }
}

impl EnvConfig {
    /// Seconds per policy step: `physics_dt_secs × decimation`.
    pub fn step_dt_secs(&self) -> f32 {
        self.scene.physics_dt_secs * self.decimation as f32
    }
    /// Episode length in policy steps (rounded).
    pub fn max_episode_steps(&self) -> u32 {
        let steps = (self.episode_length_secs / self.step_dt_secs()).round();
        if steps.is_finite() && steps >= 1.0 {
            steps as u32
        } else {
            1
        }
    }
}

/// Scene settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// The robot. Default biped.
    pub robot: RobotKind,
    /// Number of parallel envs. Default 64.
    pub num_envs: usize,
    /// Physics step. Default 0.005 s (spec §3.3).
    pub physics_dt_secs: f32,
    /// rapier joint representation: `multibody` (default; 1 solver iteration, 2 PGS
    /// iterations) or `impulse` (4 × 4, warm-started joints: 2.3× faster on the 28-joint
    /// Themis-class tree, but its 0.05-kg ankle link goes unstable under random targets;
    /// see `sim/README.md`, "Impulse joints").
    pub joint_representation: mpcrl_sim::JointRepresentation,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            robot: RobotKind::Biped,
            num_envs: 64,
            physics_dt_secs: 0.005,
            joint_representation: mpcrl_sim::JointRepresentation::Multibody,
        }
    }
}

/// Commands: body-frame twist and the gait clock.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct CommandsConfig {
    /// The body-frame velocity command (mjlab `UniformVelocityCommand`).
    pub twist: VelocityCommandConfig,
    /// The gait phase clock (spec §1.7).
    pub gait: GaitConfig,
}

/// Ranges of the velocity command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VelocityRanges {
    /// Forward speed [m/s]. Default [−0.5, 1.0] (spec §3.4 training range).
    pub lin_vel_x_m_s: [f32; 2],
    /// Lateral speed [m/s]. Default [−0.75, 0.75].
    pub lin_vel_y_m_s: [f32; 2],
    /// Yaw rate [rad/s]. Default [−1, 1].
    pub ang_vel_z_rad_s: [f32; 2],
    /// Heading targets of heading-controlled envs [rad]. Default [−π, π].
    pub heading_rad: [f32; 2],
}

impl Default for VelocityRanges {
    fn default() -> Self {
        Self {
            lin_vel_x_m_s: [-0.5, 1.0],
            lin_vel_y_m_s: [-0.75, 0.75],
            ang_vel_z_rad_s: [-1.0, 1.0],
            heading_rad: [-std::f32::consts::PI, std::f32::consts::PI],
        }
    }
}

/// The velocity command term.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VelocityCommandConfig {
    /// Resampling interval, drawn uniformly per env [s]. Default [3, 8].
    pub resampling_time_range_secs: [f32; 2],
    /// Fraction of resamples that command standing (all zero). Default 0.1.
    pub rel_standing_envs: f32,
    /// Fraction of resamples that are heading-controlled. Default 0.3.
    pub rel_heading_envs: f32,
    /// ω_z = clip(stiffness · wrap(heading_target − heading)). Default 0.5.
    pub heading_control_stiffness: f32,
    /// Sampling ranges.
    pub ranges: VelocityRanges,
}

impl Default for VelocityCommandConfig {
    fn default() -> Self {
        Self {
            resampling_time_range_secs: [3.0, 8.0],
            rel_standing_envs: 0.1,
            rel_heading_envs: 0.3,
            heading_control_stiffness: 0.5,
            ranges: VelocityRanges::default(),
        }
    }
}

/// The gait phase clock (spec §1.7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaitConfig {
    /// Gait period. Default 0.9 s.
    pub period_secs: f32,
    /// Stance fraction per foot used by the MPC schedule. Default 0.5.
    pub duty_factor: f32,
    /// The clock runs when ‖v_cmd,xy‖ + |ω_cmd| exceeds this. Default 0.1.
    pub moving_threshold: f32,
    /// Per-step decay of the phase toward 0 while standing. Default 0.95.
    pub standing_decay: f32,
}

impl Default for GaitConfig {
    fn default() -> Self {
        Self {
            period_secs: 0.9,
            duty_factor: 0.5,
            moving_threshold: 0.1,
            standing_decay: 0.95,
        }
    }
}

/// One observation term: what it reads and its uniform noise half-width.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObsEntry {
    /// The quantity.
    pub kind: ObsKind,
    /// Uniform noise U(−noise, noise) added when the group's noise is on. Default 0.
    #[serde(default)]
    pub noise: f32,
}

/// Observation quantities (dimensions for a robot with `J` joints and 2 feet).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObsKind {
    /// IMU gyro, base frame (3).
    BaseAngVel,
    /// Base linear velocity, base frame (3). Privileged.
    BaseLinVel,
    /// Gravity direction in the base frame (3).
    ProjectedGravity,
    /// q − q_default (J).
    JointPosRel,
    /// q̇ (J).
    JointVel,
    /// The previous raw action (J).
    LastAction,
    /// The body-frame velocity command (v_x, v_y, ω_z) (3).
    VelocityCommand,
    /// (sin φ, cos φ) of the gait clock (2).
    GaitClock,
    /// Foot heights above ground, left/right (2).
    FootHeight,
    /// Current air time per foot (2).
    FootAirTime,
    /// Contact flags per foot (2).
    FootContact,
    /// World contact force per foot, sign·ln(1+|f|) per component (6).
    FootContactForce,
    /// ĉ(τ) − c: the MPC CoM reference at the elapsed time relative to the CoM (3).
    MpcComRef,
    /// k̂(τ): the MPC angular-momentum reference (3).
    MpcKRef,
}

/// One observation group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObsGroupConfig {
    /// Whether noise is added (training); `play`/`eval` switch it off.
    pub enable_noise: bool,
    /// Terms, concatenated in order.
    pub terms: TermMap<ObsEntry>,
}

impl Default for ObsGroupConfig {
    fn default() -> Self {
        Self {
            enable_noise: false,
            terms: TermMap::new(),
        }
    }
}

/// The observation groups.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationsConfig {
    /// Deployable group (spec §3.5 actor, noise on).
    pub actor: ObsGroupConfig,
    /// Privileged group (no noise).
    pub critic: ObsGroupConfig,
}

fn obs(kind: ObsKind, noise: f32) -> ObsEntry {
    ObsEntry { kind, noise }
}

impl Default for ObservationsConfig {
    /// Spec §3.5: actor = gyro, gravity, joint pos/vel, last action, command, clock;
    /// critic adds base linear velocity, foot states and the MPC references.
    fn default() -> Self {
        use ObsKind::*;
        let actor: TermMap<ObsEntry> = [
            ("base_ang_vel", obs(BaseAngVel, 0.2)),
            ("projected_gravity", obs(ProjectedGravity, 0.05)),
            ("joint_pos", obs(JointPosRel, 0.01)),
            ("joint_vel", obs(JointVel, 1.5)),
            ("actions", obs(LastAction, 0.0)),
            ("command", obs(VelocityCommand, 0.0)),
            ("gait_clock", obs(GaitClock, 0.0)),
        ]
        .into_iter()
        .map(|(n, e)| (n.to_string(), e))
        .collect();
        let critic: TermMap<ObsEntry> = [
            ("base_lin_vel", obs(BaseLinVel, 0.0)),
            ("base_ang_vel", obs(BaseAngVel, 0.0)),
            ("projected_gravity", obs(ProjectedGravity, 0.0)),
            ("joint_pos", obs(JointPosRel, 0.0)),
            ("joint_vel", obs(JointVel, 0.0)),
            ("actions", obs(LastAction, 0.0)),
            ("command", obs(VelocityCommand, 0.0)),
            ("foot_height", obs(FootHeight, 0.0)),
            ("foot_air_time", obs(FootAirTime, 0.0)),
            ("foot_contact", obs(FootContact, 0.0)),
            ("foot_contact_forces", obs(FootContactForce, 0.0)),
            ("gait_clock", obs(GaitClock, 0.0)),
            ("mpc_com_ref", obs(MpcComRef, 0.0)),
            ("mpc_k_ref", obs(MpcKRef, 0.0)),
        ]
        .into_iter()
        .map(|(n, e)| (n.to_string(), e))
        .collect();
        Self {
            actor: ObsGroupConfig {
                enable_noise: true,
                terms: actor,
            },
            critic: ObsGroupConfig {
                enable_noise: false,
                terms: critic,
            },
        }
    }
}

/// The action terms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ActionsConfig {
    /// q_target = q_default + scale · a.
    pub joint_pos: JointPositionActionConfig,
}

/// Joint-position action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointPositionActionConfig {
    /// Scale from raw action to radians. Default 0.5 (spec §3.2).
    pub scale: f32,
    /// Raw actions are clipped to ±clip before scaling. Default 100 (effectively off, as mjlab).
    pub clip: f32,
    /// A phase-clock stepping pattern added to the targets, q* = q⁰ + scale·a + ff(φ, cmd),
    /// so that the policy learns a residual around stepping in place instead of discovering
    /// stepping. Default none. The policy's own action (the residual) is what the action
    /// observation, `action_rate_l2` and an exported actor see; a deployed controller adds the
    /// same ff, a fixed function of the gait clock and the command (no MPC).
    pub gait_feedforward: GaitFeedforwardConfig,
}

/// `gait_feedforward`: ff_j = b_side(φ)·offset_j, with the swing bump
/// b = max(0, sin(φ + 2π·o_side)) of the gait clock (the half in which the MPC schedule swings
/// that foot), offset_j from the first pattern of `swing_offsets_rad` contained in the joint
/// name, side from the name's suffix; zero while standing (s_cmd ≤ `command_threshold`), where
/// the clock also decays to rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaitFeedforwardConfig {
    /// Add the feedforward. Default false.
    pub enabled: bool,
    /// Mid-swing offset from the default pose [rad] by joint-name pattern (case-insensitive).
    /// Default: the `gait_reference` fold halved (hip_pitch −0.15, knee +0.3, ankle_pitch
    /// −0.15: ≈ 4 cm of foot lift on the biped, foot flat); the full fold played open loop
    /// makes the biped fall within ≈ 2 s.
    pub swing_offsets_rad: TermMap<f32>,
    /// Name suffixes (case-insensitive) of the (left, right) leg's joints. Default ("_l", "_r").
    pub side_suffixes: [String; 2],
    /// Phase offsets (left, right) of the swing bump. Default (0.5, 0.0), as `foot_gait`.
    pub offsets: [f32; 2],
    /// No feedforward while s_cmd ≤ this [m/s or rad/s]. Default 0.1.
    pub command_threshold: f32,
}

impl Default for GaitFeedforwardConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            swing_offsets_rad: [("hip_pitch", -0.15), ("knee", 0.3), ("ankle_pitch", -0.15)]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            side_suffixes: ["_l".to_string(), "_r".to_string()],
            offsets: [0.5, 0.0],
            command_threshold: 0.1,
        }
    }
}

impl Default for JointPositionActionConfig {
    fn default() -> Self {
        Self {
            scale: 0.5,
            clip: 100.0,
            gait_feedforward: GaitFeedforwardConfig::default(),
        }
    }
}

/// One reward entry: its weight and its term. The manager computes
/// `value × weight × step_dt` and keeps `value` (raw, per env) and `weight` separately.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardEntry {
    /// Weight w_i (sign included: penalties with positive values have negative weights).
    pub weight: f32,
    /// The term.
    pub term: RewardTerm,
}

/// Exponential landmark tracking parameter: exp(−Σ_ℓ α_ℓ · w · ‖e_ℓ‖²).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LandmarkExpParams {
    /// Error weight w = σ⁻². Defaults per term: mpc_com 1, mpc_lin_vel 4, mpc_ang_vel 2.
    pub w: f32,
}

impl Default for LandmarkExpParams {
    fn default() -> Self {
        Self { w: 1.0 }
    }
}

/// `mpc_ang_mom` parameters (spec §4.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcAngMomParams {
    /// Weight of the angular-momentum error. Default 1.
    pub w_k: f32,
    /// Weight of the angular-momentum-rate error. Default 0.01.
    pub w_k_rate: f32,
    /// Per-axis weights of the k error. Default (1, 1, 1).
    pub q_k: [f32; 3],
    /// Per-axis weights of the k̇ error. Default (0.1, 0.1, 0.05).
    pub q_k_rate: [f32; 3],
}

impl Default for MpcAngMomParams {
    fn default() -> Self {
        Self {
            w_k: 1.0,
            w_k_rate: 0.01,
            q_k: [1.0; 3],
            q_k_rate: [0.1, 0.1, 0.05],
        }
    }
}

/// A Gaussian width σ (or σ²) parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SigmaParams {
    /// σ in the term's unit. Defaults per term: mpc_foot 0.2 m, foot_flat_orientation 0.15.
    pub sigma: f32,
}

impl Default for SigmaParams {
    fn default() -> Self {
        Self { sigma: 0.2 }
    }
}

/// Exponential velocity tracking: exp(−e²/std_sq).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackParams {
    /// The denominator. Defaults: track_lin_vel 0.25, track_ang_vel 0.5, upright 0.2.
    pub std_sq: f32,
}

impl Default for TrackParams {
    fn default() -> Self {
        Self { std_sq: 0.25 }
    }
}

/// A term active only above a command-speed threshold s_cmd = ‖v_cmd,xy‖ + |ω_cmd|.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GatedParams {
    /// Threshold on s_cmd. Defaults per term (spec §4.2): 0.05 or 0.1.
    pub command_threshold: f32,
}

impl Default for GatedParams {
    fn default() -> Self {
        Self {
            command_threshold: 0.1,
        }
    }
}

/// Foot height terms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FootHeightParams {
    /// Target height. Defaults: foot_clearance 0.15 m, foot_swing_height 0.10 m.
    pub target_height_m: f32,
    /// Active when s_cmd exceeds this. Default 0.05.
    pub command_threshold: f32,
}

impl Default for FootHeightParams {
    fn default() -> Self {
        Self {
            target_height_m: 0.15,
            command_threshold: 0.05,
        }
    }
}

/// `foot_gait` parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FootGaitParams {
    /// Desired stance iff sin(φ + 2π·offset) < threshold. Default 0.5.
    pub stance_threshold: f32,
    /// Phase offsets (left, right). Default (0.5, 0.0): the right foot is the reference.
    pub offsets: [f32; 2],
    /// 0 when s_cmd ≤ this. Default 0.1.
    pub command_threshold: f32,
}

impl Default for FootGaitParams {
    fn default() -> Self {
        Self {
            stance_threshold: 0.5,
            offsets: [0.5, 0.0],
            command_threshold: 0.1,
        }
    }
}

/// `gait_reference` parameters: a phase-clock joint reference for the swing leg.
///
/// q_ref,j = q⁰_j + b_side(φ)·offset_j with the swing bump b = max(0, sin(φ + 2π·o_side)) (the
/// MPC clock's swing half, peaking mid-swing), offset_j from the first pattern of
/// `swing_offsets_rad` contained in the joint name, side from the name's suffix. The value is
/// exp(−‖q − q_ref‖/σ) over all joints; while standing (s_cmd ≤ `command_threshold`) the
/// reference is the default pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaitReferenceParams {
    /// Mid-swing offset from the default pose [rad] by joint-name pattern (case-insensitive).
    /// Defaults, for hip/knee/ankle pitch axes along +y (the shipped models): hip_pitch −0.3,
    /// knee +0.6, ankle_pitch −0.3 (a fold that lifts the biped's foot ≈ 8 cm, keeps it flat
    /// and under the hip).
    pub swing_offsets_rad: TermMap<f32>,
    /// Name suffixes (case-insensitive) of the (left, right) leg's joints. Default ("_l", "_r").
    pub side_suffixes: [String; 2],
    /// Phase offsets (left, right) of the swing bump. Default (0.5, 0.0), as `foot_gait`.
    pub offsets: [f32; 2],
    /// Length scale σ [rad] of exp(−‖q − q_ref‖/σ). Default 0.5.
    pub sigma_rad: f32,
    /// Reference = default pose when s_cmd ≤ this. Default 0.1.
    pub command_threshold: f32,
}

impl Default for GaitReferenceParams {
    fn default() -> Self {
        Self {
            swing_offsets_rad: [("hip_pitch", -0.3), ("knee", 0.6), ("ankle_pitch", -0.3)]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            side_suffixes: ["_l".to_string(), "_r".to_string()],
            offsets: [0.5, 0.0],
            sigma_rad: 0.5,
            command_threshold: 0.1,
        }
    }
}

/// `pose` parameters: σ per joint by speed regime.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseParams {
    /// s_cmd below this is "standing". Default 0.05.
    pub walking_threshold: f32,
    /// s_cmd at or above this is "running". Default 1.5.
    pub running_threshold: f32,
    /// σ (standing, walking, running) [rad] by joint-name pattern; the first pattern contained
    /// in the joint name wins. Defaults: spec §4.2's table.
    pub sigma_rad: TermMap<[f32; 3]>,
    /// σ for joints no pattern matches. Default (0.1, 0.2, 0.3).
    pub default_sigma_rad: [f32; 3],
}

impl Default for PoseParams {
    fn default() -> Self {
        let sigma_rad: TermMap<[f32; 3]> = [
            ("hip_pitch", [0.025, 0.1, 0.25]),
            ("hip_roll", [0.15, 0.15, 0.25]),
            ("hip_yaw", [0.15, 0.15, 0.25]),
            ("knee", [0.05, 0.35, 0.6]),
            ("ankle", [0.05, 0.15, 0.20]),
            ("shoulder", [0.05, 0.2, 0.35]),
            ("elbow", [0.05, 0.2, 0.35]),
            ("wrist", [0.1, 0.3, 0.4]),
            ("head", [0.05, 0.1, 0.15]),
        ]
        .into_iter()
        .map(|(n, s)| (n.to_string(), s))
        .collect();
        Self {
            walking_threshold: 0.05,
            running_threshold: 1.5,
            sigma_rad,
            default_sigma_rad: [0.1, 0.2, 0.3],
        }
    }
}

/// Soft joint limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitParams {
    /// Fraction of the joint range that is "soft". Default 0.9.
    pub soft_ratio: f32,
}

impl Default for LimitParams {
    fn default() -> Self {
        Self { soft_ratio: 0.9 }
    }
}

/// Minimum distance parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DistanceParams {
    /// Distance [m]. Default 0.15 (feet_too_near).
    pub min_distance_m: f32,
}

impl Default for DistanceParams {
    fn default() -> Self {
        Self {
            min_distance_m: 0.15,
        }
    }
}

/// A parameterless term.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct NoParams {}

/// Reward terms (closed enum: a typo in `kind` fails at load). Formulas in spec §4; the value
/// stored per env is the raw f_i (before weight and dt).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RewardTerm {
    /// exp(−Σ_ℓ α_ℓ w ‖c_t − ĉ_ℓ‖²), CoM vs MPC landmarks.
    MpcCom(LandmarkExpParams),
    /// exp(−Σ_ℓ α_ℓ w ‖v_t − l̂_ℓ/m‖²), CoM velocity vs MPC momentum / mass.
    MpcLinVel(LandmarkExpParams),
    /// exp(−Σ_ℓ α_ℓ w ‖ω_t − Ī⁻¹k̂_ℓ‖²), base angular velocity vs MPC.
    MpcAngVel(LandmarkExpParams),
    /// −Σ_ℓ α_ℓ [w_k Σ q_k (k − k̂_ℓ)² + w_k̇ Σ q_k̇ (k̇ − k̂̇_ℓ)²].
    MpcAngMom(MpcAngMomParams),
    /// Mean over swinging feet with a planned touchdown of exp(−‖p_xy − p̂_xy‖²/σ²).
    MpcFoot(SigmaParams),
    /// −√(mean of (f − f̂)² over both feet' 3-D forces).
    MpcGrf(NoParams),
    /// exp(−((v_cmd,xy − v^b_xy)² + v^b_z²)/std_sq).
    TrackLinVel(TrackParams),
    /// exp(−((ω_cmd − ω^b_z)² + ‖ω^b_xy‖²)/std_sq).
    TrackAngVel(TrackParams),
    /// exp(−‖g_xy^base‖²/std_sq).
    Upright(TrackParams),
    /// exp(−mean_j (q_j − q⁰_j)²/σ_j²) with σ by speed regime.
    Pose(PoseParams),
    /// Σ_j violation of the soft joint limits [rad].
    DofPosLimits(LimitParams),
    /// ‖a_t − a_{t−1}‖².
    ActionRateL2(NoParams),
    /// Σ_feet |z_f − target|·‖v_f,xy‖ when moving.
    FootClearance(FootHeightParams),
    /// At each touchdown (peak height/target − 1)² when moving.
    FootSwingHeight(FootHeightParams),
    /// Σ_feet ‖F‖ at first contact.
    SoftLanding(NoParams),
    /// mean_feet 1[contact = desired stance] when moving.
    FootGait(FootGaitParams),
    /// exp(−‖q − q_ref(φ)‖/σ): the joints against a phase-clock swing-leg reference.
    GaitReference(GaitReferenceParams),
    /// Σ_j (q_j − q⁰_j)² when s_cmd < threshold.
    StandStill(GatedParams),
    /// mean_feet exp(−2(q_x² + q_y²)/σ) of the foot orientation quaternion.
    FootFlatOrientation(SigmaParams),
    /// max(0, d_min − d_xy(feet)).
    FeetTooNear(DistanceParams),
    /// ‖k_G‖², the exact centroidal angular momentum.
    AngularMomentum(NoParams),
    /// ‖ω_xy^{base, world}‖².
    BodyAngVel(NoParams),
    /// Σ stance feet ‖v_f,xy‖² when moving.
    FootSlip(GatedParams),
    /// 1 per step alive (not in the spec's stacks; available for experiments).
    Alive(NoParams),
}

impl RewardTerm {
    /// The `kind` string of this term.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::MpcCom(_) => "mpc_com",
            Self::MpcLinVel(_) => "mpc_lin_vel",
            Self::MpcAngVel(_) => "mpc_ang_vel",
            Self::MpcAngMom(_) => "mpc_ang_mom",
            Self::MpcFoot(_) => "mpc_foot",
            Self::MpcGrf(_) => "mpc_grf",
            Self::TrackLinVel(_) => "track_lin_vel",
            Self::TrackAngVel(_) => "track_ang_vel",
            Self::Upright(_) => "upright",
            Self::Pose(_) => "pose",
            Self::DofPosLimits(_) => "dof_pos_limits",
            Self::ActionRateL2(_) => "action_rate_l2",
            Self::FootClearance(_) => "foot_clearance",
            Self::FootSwingHeight(_) => "foot_swing_height",
            Self::SoftLanding(_) => "soft_landing",
            Self::FootGait(_) => "foot_gait",
            Self::GaitReference(_) => "gait_reference",
            Self::StandStill(_) => "stand_still",
            Self::FootFlatOrientation(_) => "foot_flat_orientation",
            Self::FeetTooNear(_) => "feet_too_near",
            Self::AngularMomentum(_) => "angular_momentum",
            Self::BodyAngVel(_) => "body_ang_vel",
            Self::FootSlip(_) => "foot_slip",
            Self::Alive(_) => "alive",
        }
    }
    /// True for terms that read the MPC plan.
    pub fn needs_mpc(&self) -> bool {
        matches!(
            self,
            Self::MpcCom(_)
                | Self::MpcLinVel(_)
                | Self::MpcAngVel(_)
                | Self::MpcAngMom(_)
                | Self::MpcFoot(_)
                | Self::MpcGrf(_)
        )
    }
}

/// Termination terms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TerminationTerm {
    /// Episode length reached: a truncation (the learner bootstraps).
    TimeOut,
    /// Tilt of the base z axis from vertical exceeds the limit. Spec: 70° = 1.2217 rad.
    BadOrientation {
        /// Limit [rad].
        limit_angle_rad: f32,
    },
    /// A listed body touches the ground (spec: trunk and both tibias). Body names are matched
    /// as substrings of the robot's body names.
    IllegalContact {
        /// Body-name patterns.
        bodies: Vec<String>,
    },
    /// The base falls below a height (a fall detector that needs no contact sensing).
    BaseHeightBelow {
        /// Height [m].
        min_height_m: f32,
    },
}

/// Events: reset, interval pushes and startup randomisation (spec §3.6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct EventsConfig {
    /// Base pose at reset.
    pub reset_base: ResetBaseConfig,
    /// Interval pushes.
    pub push_robot: PushConfig,
    /// Startup domain randomisation.
    pub startup: StartupRandomisationConfig,
}

/// Base pose randomisation at reset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ResetBaseConfig {
    /// Half-width of the x, y offset. Default 0.5 m.
    pub xy_half_range_m: f32,
    /// Height added to the standing height, range. Default [0.01, 0.05] m.
    pub z_offset_range_m: [f32; 2],
    /// Half-width of the yaw. Default π.
    pub yaw_half_range_rad: f32,
}

impl Default for ResetBaseConfig {
    fn default() -> Self {
        Self {
            xy_half_range_m: 0.5,
            z_offset_range_m: [0.01, 0.05],
            yaw_half_range_rad: std::f32::consts::PI,
        }
    }
}

/// Interval pushes: add a random base velocity every U(interval) seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PushConfig {
    /// Pushes on. Default true (off in play/eval).
    pub enabled: bool,
    /// Interval range. Default [1, 3] s.
    pub interval_range_secs: [f32; 2],
    /// Half-width of Δv_x, Δv_y. Default 0.5 m/s.
    pub lin_vel_xy_m_s: f32,
    /// Half-width of Δv_z. Default 0.4 m/s.
    pub lin_vel_z_m_s: f32,
    /// Half-width of Δω roll/pitch. Default 0.52 rad/s.
    pub ang_vel_rp_rad_s: f32,
    /// Half-width of Δω yaw. Default 0.78 rad/s.
    pub ang_vel_yaw_rad_s: f32,
}

impl Default for PushConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            interval_range_secs: [1.0, 3.0],
            lin_vel_xy_m_s: 0.5,
            lin_vel_z_m_s: 0.4,
            ang_vel_rp_rad_s: 0.52,
            ang_vel_yaw_rad_s: 0.78,
        }
    }
}

/// Startup randomisation (spec §3.6), applied once per env at construction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartupRandomisationConfig {
    /// Randomisation on. Default true.
    pub enabled: bool,
    /// Foot friction, absolute. Default [0.3, 1.2].
    pub foot_friction_range: [f32; 2],
    /// Encoder bias half-width per joint. Default 0.015 rad.
    pub encoder_bias_rad: f32,
    /// Base CoM offset half-width x, y. Default 0.025 m.
    pub base_com_offset_xy_m: f32,
    /// Base CoM offset half-width z. Default 0.03 m.
    pub base_com_offset_z_m: f32,
    /// PD gain scale range. Default [0.8, 1.2].
    pub pd_gain_scale_range: [f32; 2],
    /// Body mass scale range. Default [0.8, 1.2].
    pub mass_scale_range: [f32; 2],
}

impl Default for StartupRandomisationConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            foot_friction_range: [0.3, 1.2],
            encoder_bias_rad: 0.015,
            base_com_offset_xy_m: 0.025,
            base_com_offset_z_m: 0.03,
            pd_gain_scale_range: [0.8, 1.2],
            mass_scale_range: [0.8, 1.2],
        }
    }
}

/// Curricula: stages switched on by the global policy-step count (per env; a resumed run
/// continues the count from its checkpoint's iteration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct CurriculumConfig {
    /// Stages in increasing `start_step`; the last stage whose start has passed sets the
    /// command ranges. Default none (the spec uses a single stage from the first step).
    pub command_stages: Vec<CommandStage>,
    /// Stages in increasing `start_step`; the last stage whose start has passed sets the
    /// multiplier on the interval pushes (`env.events.push_robot`): their times and random
    /// draws stay the same, only their size changes. Before the first stage the scale is 1.
    /// Default none.
    pub push_stages: Vec<PushStage>,
}

/// One push-curriculum stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PushStage {
    /// Global policy step (per env) at which the stage starts.
    pub start_step: u64,
    /// Multiplier on every interval push's velocity change from then on (≥ 0).
    pub scale: f32,
}

/// One curriculum stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandStage {
    /// Global policy step (per env) at which the stage starts.
    pub start_step: u64,
    /// Command ranges from then on.
    pub ranges: VelocityRanges,
    /// Share of standing envs from then on (`None`: `commands.twist.rel_standing_envs`).
    /// Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rel_standing_envs: Option<f32>,
}

/// How landmark rewards match realised states with plans.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LandmarkMode {
    /// Current state vs the latest plan at fixed fractions of its horizon (the released code).
    Plan,
    /// Current state vs what earlier plans predicted for now (the paper's wording, spec §8.1).
    TimeAligned,
}

/// The MPC command term (spec §1.6–1.11) and the landmark settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcTermConfig {
    /// Run the planner. Default true; pure-RL presets switch it off.
    pub enabled: bool,
    /// Solve every this many policy steps (global counter). Default 5 → 10 Hz.
    pub run_every_n_steps: u32,
    /// Landmark matching mode. Default `plan`.
    pub landmark_mode: LandmarkMode,
    /// Landmark fractions of the horizon. Default (0, 0.25, 0.5, 0.75, 1).
    pub landmark_fractions: Vec<f32>,
    /// Tapered landmark weights α. Default (0.5, 0.25, 0.15, 0.07, 0.03).
    pub landmark_alphas: Vec<f32>,
    /// Plans kept per env for time-aligned mode; 0 = ⌈N·dt / (run_every·step_dt)⌉ + 1.
    pub plan_history: usize,
    /// Replace `params.mass_kg` and `params.nominal_com_height_m` by the robot's nominal mass
    /// and standing CoM height when the env is built. Default true.
    pub sync_to_robot: bool,
    /// The centroidal MPC (`mpcrl-mpc`): horizon, dt, weights, bounds, solver settings.
    /// Default: Themis values (spec §1); biped presets use `CentroidalParams::compact_biped()`.
    /// Its gait period and duty factor must equal `env.commands.gait`'s.
    pub params: mpcrl_mpc::CentroidalParams,
}

impl Default for MpcTermConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            run_every_n_steps: 5,
            landmark_mode: LandmarkMode::Plan,
            landmark_fractions: vec![0.0, 0.25, 0.5, 0.75, 1.0],
            landmark_alphas: vec![0.5, 0.25, 0.15, 0.07, 0.03],
            plan_history: 0,
            sync_to_robot: true,
            params: mpcrl_mpc::CentroidalParams::themis(),
        }
    }
}

impl MpcTermConfig {
    /// Plans kept per env: the configured number, or enough to cover one horizon.
    pub fn plan_history_len(&self, step_dt_secs: f32) -> usize {
        if self.plan_history > 0 {
            return self.plan_history;
        }
        let solve_period = self.run_every_n_steps.max(1) as f32 * step_dt_secs;
        let horizon = self.params.horizon_steps as f32 * self.params.dt_secs as f32;
        // The small offset keeps an exact ratio (0.7 s / 0.1 s) from rounding up in f32.
        let n = (horizon / solve_period.max(1e-6) - 1e-4).ceil();
        if n.is_finite() && n >= 1.0 {
            n as usize + 1
        } else {
            2
        }
    }
}

/// Learner and run settings (rsl_rl `OnPolicyRunnerCfg` names).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    /// Runs go to `runs/<experiment_name>/<timestamp>/`. Default "" = the task name.
    pub experiment_name: String,
    /// Suffix appended to the run directory name. Default "".
    pub run_name: String,
    /// Seed of envs and learner. Default 42.
    pub seed: u64,
    /// Worker threads (0 = all cores). Same seed and thread count → bit-identical runs.
    pub num_threads: usize,
    /// PPO iterations. Default 1500.
    pub max_iterations: u32,
    /// Rollout steps per env per iteration. Default 24.
    pub num_steps_per_env: usize,
    /// Checkpoint every this many iterations (and at the end). Default 50.
    pub save_interval: u32,
    /// Stop after this much wall-clock time with a final checkpoint; 0 = no limit. Default 0
    /// (the biped presets set 3300 s so a default run ends within the hour).
    pub max_wall_secs: f64,
    /// Resume from a checkpoint. Default false.
    pub resume: bool,
    /// Run directory name to resume from (under the experiment); "" = the latest.
    pub load_run: String,
    /// Checkpoint file within the run, e.g. `model_100.pt`; "" = the latest.
    pub load_checkpoint: String,
    /// Actor and critic networks.
    pub policy: PolicyConfig,
    /// PPO hyper-parameters.
    pub algorithm: AlgorithmConfig,
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self {
            experiment_name: String::new(),
            run_name: String::new(),
            seed: 42,
            num_threads: 0,
            max_iterations: 1500,
            num_steps_per_env: 24,
            save_interval: 50,
            max_wall_secs: 0.0,
            resume: false,
            load_run: String::new(),
            load_checkpoint: String::new(),
            policy: PolicyConfig::default(),
            algorithm: AlgorithmConfig::default(),
        }
    }
}

/// Network settings (spec §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    /// Actor hidden sizes. Default 512-256-128.
    pub actor_hidden_dims: Vec<usize>,
    /// Critic hidden sizes. Default 512-256-128.
    pub critic_hidden_dims: Vec<usize>,
    /// Initial action std. Default 1.0.
    pub init_noise_std: f32,
    /// Empirical observation normalisation. Default false (mjlab).
    pub empirical_normalization: bool,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            actor_hidden_dims: vec![512, 256, 128],
            critic_hidden_dims: vec![512, 256, 128],
            init_noise_std: 1.0,
            empirical_normalization: false,
        }
    }
}

/// PPO hyper-parameters (spec §5, rsl_rl names).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlgorithmConfig {
    /// Default 1e-3.
    pub learning_rate: f32,
    /// "adaptive" (KL rule) or "fixed". Default adaptive.
    pub schedule: String,
    /// Default 5.
    pub num_learning_epochs: usize,
    /// Default 4.
    pub num_mini_batches: usize,
    /// Default 0.2.
    pub clip_param: f32,
    /// Default 0.99.
    pub gamma: f32,
    /// Default 0.95.
    pub lam: f32,
    /// Default 1.0.
    pub value_loss_coef: f32,
    /// Default 0.01.
    pub entropy_coef: f32,
    /// Default 0.01.
    pub desired_kl: f32,
    /// Default 1.0.
    pub max_grad_norm: f32,
    /// Default true.
    pub use_clipped_value_loss: bool,
    /// Left–right mirror augmentation (rsl_rl `symmetry_cfg`): `data_augmentation = true`
    /// follows every mini-batch by its mirror image (`learn/src/env/mirror.rs`). Default off.
    pub symmetry: crate::rl::config::SymmetryConfig,
}

impl Default for AlgorithmConfig {
    fn default() -> Self {
        Self {
            learning_rate: 1e-3,
            schedule: "adaptive".to_string(),
            num_learning_epochs: 5,
            num_mini_batches: 4,
            clip_param: 0.2,
            gamma: 0.99,
            lam: 0.95,
            value_loss_coef: 1.0,
            entropy_coef: 0.01,
            desired_kl: 0.01,
            max_grad_norm: 1.0,
            use_clipped_value_loss: true,
            symmetry: crate::rl::config::SymmetryConfig::default(),
        }
    }
}

fn invalid(path: impl Into<String>, got: impl std::fmt::Display, expected: &str) -> ConfigError {
    ConfigError::Invalid {
        path: path.into(),
        got: got.to_string(),
        expected: expected.to_string(),
    }
}

fn check_pos(path: &str, v: f32) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(path, v, "a finite number > 0"))
    }
}

/// Curriculum stages must start in increasing order; the error names the first that does not.
fn check_increasing_starts(
    path: &str,
    starts: impl Iterator<Item = u64>,
) -> Result<(), ConfigError> {
    let mut last = 0u64;
    for (i, start) in starts.enumerate() {
        if start < last {
            return Err(invalid(
                format!("{path}[{i}].start_step"),
                start,
                "stages in increasing start_step",
            ));
        }
        last = start;
    }
    Ok(())
}

fn check_nonneg(path: &str, v: f32) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(path, v, "a finite number ≥ 0"))
    }
}

fn check_unit(path: &str, v: f32) -> Result<(), ConfigError> {
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(invalid(path, v, "a fraction in [0, 1]"))
    }
}

fn check_range(path: &str, r: [f32; 2]) -> Result<(), ConfigError> {
    if r[0].is_finite() && r[1].is_finite() && r[0] <= r[1] {
        Ok(())
    } else {
        Err(invalid(
            path,
            format!("[{}, {}]", r[0], r[1]),
            "[low, high] with low ≤ high",
        ))
    }
}

impl TaskConfig {
    /// Checks every value range; the error names the dotted path of the first bad field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let e = &self.env;
        if e.scene.num_envs == 0 {
            return Err(invalid("env.scene.num_envs", 0, "at least 1 env"));
        }
        check_pos("env.scene.physics_dt_secs", e.scene.physics_dt_secs)?;
        if e.decimation == 0 {
            return Err(invalid(
                "env.decimation",
                0,
                "at least 1 physics step per policy step",
            ));
        }
        check_pos("env.episode_length_secs", e.episode_length_secs)?;
        let t = &e.commands.twist;
        check_range(
            "env.commands.twist.resampling_time_range_secs",
            t.resampling_time_range_secs,
        )?;
        check_pos(
            "env.commands.twist.resampling_time_range_secs[0]",
            t.resampling_time_range_secs[0],
        )?;
        check_unit("env.commands.twist.rel_standing_envs", t.rel_standing_envs)?;
        check_unit("env.commands.twist.rel_heading_envs", t.rel_heading_envs)?;
        check_nonneg(
            "env.commands.twist.heading_control_stiffness",
            t.heading_control_stiffness,
        )?;
        validate_ranges("env.commands.twist.ranges", &t.ranges)?;
        let g = &e.commands.gait;
        check_pos("env.commands.gait.period_secs", g.period_secs)?;
        if !(g.duty_factor > 0.0 && g.duty_factor < 1.0) {
            return Err(invalid(
                "env.commands.gait.duty_factor",
                g.duty_factor,
                "in (0, 1)",
            ));
        }
        check_nonneg("env.commands.gait.moving_threshold", g.moving_threshold)?;
        check_unit("env.commands.gait.standing_decay", g.standing_decay)?;
        for (group, cfg) in [
            ("actor", &e.observations.actor),
            ("critic", &e.observations.critic),
        ] {
            if cfg.terms.is_empty() {
                return Err(invalid(
                    format!("env.observations.{group}.terms"),
                    "{}",
                    "at least one observation term",
                ));
            }
            for (name, entry) in cfg.terms.iter() {
                check_nonneg(
                    &format!("env.observations.{group}.terms.{name}.noise"),
                    entry.noise,
                )?;
            }
        }
        check_pos("env.actions.joint_pos.scale", e.actions.joint_pos.scale)?;
        check_pos("env.actions.joint_pos.clip", e.actions.joint_pos.clip)?;
        {
            let ff = &e.actions.joint_pos.gait_feedforward;
            let p = "env.actions.joint_pos.gait_feedforward";
            for (name, v) in ff.swing_offsets_rad.iter() {
                if !v.is_finite() {
                    return Err(invalid(
                        format!("{p}.swing_offsets_rad.{name}"),
                        v,
                        "a finite angle in rad",
                    ));
                }
            }
            for (i, o) in ff.offsets.iter().enumerate() {
                if !o.is_finite() {
                    return Err(invalid(format!("{p}.offsets[{i}]"), o, "a finite phase"));
                }
            }
            check_nonneg(&format!("{p}.command_threshold"), ff.command_threshold)?;
        }
        for (name, entry) in e.rewards.iter() {
            let p = format!("env.rewards.{name}");
            if !entry.weight.is_finite() {
                return Err(invalid(
                    format!("{p}.weight"),
                    entry.weight,
                    "a finite number",
                ));
            }
            validate_reward(&format!("{p}.term"), &entry.term)?;
            if entry.term.needs_mpc() && !e.mpc.enabled {
                return Err(invalid(
                    "env.mpc.enabled",
                    false,
                    &format!(
                        "true, because reward `{name}` ({}) reads MPC plans",
                        entry.term.kind()
                    ),
                ));
            }
        }
        for (name, term) in e.terminations.iter() {
            let p = format!("env.terminations.{name}");
            match term {
                TerminationTerm::TimeOut => {}
                TerminationTerm::BadOrientation { limit_angle_rad } => {
                    if !(*limit_angle_rad > 0.0 && *limit_angle_rad <= std::f32::consts::PI) {
                        return Err(invalid(
                            format!("{p}.limit_angle_rad"),
                            limit_angle_rad,
                            "an angle in (0, π]",
                        ));
                    }
                }
                TerminationTerm::IllegalContact { bodies } => {
                    if bodies.is_empty() {
                        return Err(invalid(
                            format!("{p}.bodies"),
                            "[]",
                            "at least one body name",
                        ));
                    }
                }
                TerminationTerm::BaseHeightBelow { min_height_m } => {
                    check_nonneg(&format!("{p}.min_height_m"), *min_height_m)?;
                }
            }
        }
        let ev = &e.events;
        check_nonneg(
            "env.events.reset_base.xy_half_range_m",
            ev.reset_base.xy_half_range_m,
        )?;
        check_range(
            "env.events.reset_base.z_offset_range_m",
            ev.reset_base.z_offset_range_m,
        )?;
        check_nonneg(
            "env.events.reset_base.yaw_half_range_rad",
            ev.reset_base.yaw_half_range_rad,
        )?;
        check_range(
            "env.events.push_robot.interval_range_secs",
            ev.push_robot.interval_range_secs,
        )?;
        check_pos(
            "env.events.push_robot.interval_range_secs[0]",
            ev.push_robot.interval_range_secs[0],
        )?;
        for (n, v) in [
            ("lin_vel_xy_m_s", ev.push_robot.lin_vel_xy_m_s),
            ("lin_vel_z_m_s", ev.push_robot.lin_vel_z_m_s),
            ("ang_vel_rp_rad_s", ev.push_robot.ang_vel_rp_rad_s),
            ("ang_vel_yaw_rad_s", ev.push_robot.ang_vel_yaw_rad_s),
        ] {
            check_nonneg(&format!("env.events.push_robot.{n}"), v)?;
        }
        let s = &ev.startup;
        check_range(
            "env.events.startup.foot_friction_range",
            s.foot_friction_range,
        )?;
        check_nonneg(
            "env.events.startup.foot_friction_range[0]",
            s.foot_friction_range[0],
        )?;
        check_nonneg("env.events.startup.encoder_bias_rad", s.encoder_bias_rad)?;
        check_nonneg(
            "env.events.startup.base_com_offset_xy_m",
            s.base_com_offset_xy_m,
        )?;
        check_nonneg(
            "env.events.startup.base_com_offset_z_m",
            s.base_com_offset_z_m,
        )?;
        check_range(
            "env.events.startup.pd_gain_scale_range",
            s.pd_gain_scale_range,
        )?;
        check_pos(
            "env.events.startup.pd_gain_scale_range[0]",
            s.pd_gain_scale_range[0],
        )?;
        check_range("env.events.startup.mass_scale_range", s.mass_scale_range)?;
        check_pos(
            "env.events.startup.mass_scale_range[0]",
            s.mass_scale_range[0],
        )?;
        let c = &e.curriculum;
        check_increasing_starts(
            "env.curriculum.command_stages",
            c.command_stages.iter().map(|st| st.start_step),
        )?;
        for (i, st) in c.command_stages.iter().enumerate() {
            validate_ranges(
                &format!("env.curriculum.command_stages[{i}].ranges"),
                &st.ranges,
            )?;
            if let Some(v) = st.rel_standing_envs {
                check_unit(
                    &format!("env.curriculum.command_stages[{i}].rel_standing_envs"),
                    v,
                )?;
            }
        }
        check_increasing_starts(
            "env.curriculum.push_stages",
            c.push_stages.iter().map(|st| st.start_step),
        )?;
        for (i, st) in c.push_stages.iter().enumerate() {
            check_nonneg(&format!("env.curriculum.push_stages[{i}].scale"), st.scale)?;
        }
        let m = &e.mpc;
        if m.run_every_n_steps == 0 {
            return Err(invalid("env.mpc.run_every_n_steps", 0, "at least 1"));
        }
        if m.landmark_fractions.is_empty() || m.landmark_fractions.len() != m.landmark_alphas.len()
        {
            return Err(invalid(
                "env.mpc.landmark_alphas",
                format!("{} weights", m.landmark_alphas.len()),
                &format!(
                    "one weight per landmark fraction ({} fractions, at least one)",
                    m.landmark_fractions.len()
                ),
            ));
        }
        for (i, f) in m.landmark_fractions.iter().enumerate() {
            check_unit(&format!("env.mpc.landmark_fractions[{i}]"), *f)?;
        }
        for (i, a) in m.landmark_alphas.iter().enumerate() {
            check_nonneg(&format!("env.mpc.landmark_alphas[{i}]"), *a)?;
        }
        if m.params.horizon_steps < 2 {
            return Err(invalid(
                "env.mpc.params.horizon_steps",
                m.params.horizon_steps,
                "at least 2",
            ));
        }
        if let Err(err) = m.params.validate() {
            return Err(invalid(
                "env.mpc.params",
                err.to_string(),
                "valid centroidal MPC parameters",
            ));
        }
        if m.enabled {
            if (m.params.gait_period_secs as f32 - g.period_secs).abs() > 1e-6 {
                return Err(invalid(
                    "env.mpc.params.gait_period_secs",
                    m.params.gait_period_secs,
                    &format!("env.commands.gait.period_secs = {}", g.period_secs),
                ));
            }
            if (m.params.duty_factor as f32 - g.duty_factor).abs() > 1e-6 {
                return Err(invalid(
                    "env.mpc.params.duty_factor",
                    m.params.duty_factor,
                    &format!("env.commands.gait.duty_factor = {}", g.duty_factor),
                ));
            }
        }
        let a = &self.agent;
        if a.max_iterations == 0 {
            return Err(invalid("agent.max_iterations", 0, "at least 1"));
        }
        if a.num_steps_per_env == 0 {
            return Err(invalid("agent.num_steps_per_env", 0, "at least 1"));
        }
        if !(a.max_wall_secs.is_finite() && a.max_wall_secs >= 0.0) {
            return Err(invalid(
                "agent.max_wall_secs",
                a.max_wall_secs,
                "seconds ≥ 0 (0 = no limit)",
            ));
        }
        if a.save_interval == 0 {
            return Err(invalid("agent.save_interval", 0, "at least 1"));
        }
        if !a.load_checkpoint.is_empty() && !a.load_checkpoint.ends_with(".pt") {
            return Err(invalid(
                "agent.load_checkpoint",
                &a.load_checkpoint,
                "a checkpoint file name like model_100.pt",
            ));
        }
        for (n, dims) in [
            ("actor_hidden_dims", &a.policy.actor_hidden_dims),
            ("critic_hidden_dims", &a.policy.critic_hidden_dims),
        ] {
            if dims.is_empty() || dims.contains(&0) {
                return Err(invalid(
                    format!("agent.policy.{n}"),
                    format!("{dims:?}"),
                    "at least one hidden layer, each with ≥ 1 unit",
                ));
            }
        }
        check_pos("agent.policy.init_noise_std", a.policy.init_noise_std)?;
        let al = &a.algorithm;
        check_pos("agent.algorithm.learning_rate", al.learning_rate)?;
        if al.schedule != "adaptive" && al.schedule != "fixed" {
            return Err(invalid(
                "agent.algorithm.schedule",
                &al.schedule,
                "\"adaptive\" or \"fixed\"",
            ));
        }
        if al.num_learning_epochs == 0 {
            return Err(invalid(
                "agent.algorithm.num_learning_epochs",
                0,
                "at least 1",
            ));
        }
        let batch = e.scene.num_envs * a.num_steps_per_env;
        if al.num_mini_batches == 0 || al.num_mini_batches > batch {
            return Err(invalid(
                "agent.algorithm.num_mini_batches",
                al.num_mini_batches,
                &format!("between 1 and num_envs × num_steps_per_env = {batch}"),
            ));
        }
        check_pos("agent.algorithm.clip_param", al.clip_param)?;
        check_unit("agent.algorithm.gamma", al.gamma)?;
        check_unit("agent.algorithm.lam", al.lam)?;
        check_nonneg("agent.algorithm.value_loss_coef", al.value_loss_coef)?;
        check_nonneg("agent.algorithm.entropy_coef", al.entropy_coef)?;
        check_pos("agent.algorithm.desired_kl", al.desired_kl)?;
        check_pos("agent.algorithm.max_grad_norm", al.max_grad_norm)?;
        Ok(())
    }
}

fn validate_ranges(p: &str, r: &VelocityRanges) -> Result<(), ConfigError> {
    check_range(&format!("{p}.lin_vel_x_m_s"), r.lin_vel_x_m_s)?;
    check_range(&format!("{p}.lin_vel_y_m_s"), r.lin_vel_y_m_s)?;
    check_range(&format!("{p}.ang_vel_z_rad_s"), r.ang_vel_z_rad_s)?;
    check_range(&format!("{p}.heading_rad"), r.heading_rad)
}

fn validate_reward(p: &str, term: &RewardTerm) -> Result<(), ConfigError> {
    match term {
        RewardTerm::MpcCom(x) | RewardTerm::MpcLinVel(x) | RewardTerm::MpcAngVel(x) => {
            check_nonneg(&format!("{p}.w"), x.w)
        }
        RewardTerm::MpcAngMom(x) => {
            check_nonneg(&format!("{p}.w_k"), x.w_k)?;
            check_nonneg(&format!("{p}.w_k_rate"), x.w_k_rate)?;
            for (i, q) in x.q_k.iter().enumerate() {
                check_nonneg(&format!("{p}.q_k[{i}]"), *q)?;
            }
            for (i, q) in x.q_k_rate.iter().enumerate() {
                check_nonneg(&format!("{p}.q_k_rate[{i}]"), *q)?;
            }
            Ok(())
        }
        RewardTerm::MpcFoot(x) | RewardTerm::FootFlatOrientation(x) => {
            check_pos(&format!("{p}.sigma"), x.sigma)
        }
        RewardTerm::TrackLinVel(x) | RewardTerm::TrackAngVel(x) | RewardTerm::Upright(x) => {
            check_pos(&format!("{p}.std_sq"), x.std_sq)
        }
        RewardTerm::Pose(x) => {
            check_nonneg(&format!("{p}.walking_threshold"), x.walking_threshold)?;
            if x.running_threshold < x.walking_threshold {
                return Err(invalid(
                    format!("{p}.running_threshold"),
                    x.running_threshold,
                    "≥ walking_threshold",
                ));
            }
            for (name, s) in x.sigma_rad.iter() {
                for (i, v) in s.iter().enumerate() {
                    check_pos(&format!("{p}.sigma_rad.{name}[{i}]"), *v)?;
                }
            }
            for (i, v) in x.default_sigma_rad.iter().enumerate() {
                check_pos(&format!("{p}.default_sigma_rad[{i}]"), *v)?;
            }
            Ok(())
        }
        RewardTerm::DofPosLimits(x) => {
            if x.soft_ratio > 0.0 && x.soft_ratio <= 1.0 {
                Ok(())
            } else {
                Err(invalid(
                    format!("{p}.soft_ratio"),
                    x.soft_ratio,
                    "a fraction in (0, 1]",
                ))
            }
        }
        RewardTerm::FootClearance(x) | RewardTerm::FootSwingHeight(x) => {
            check_pos(&format!("{p}.target_height_m"), x.target_height_m)?;
            check_nonneg(&format!("{p}.command_threshold"), x.command_threshold)
        }
        RewardTerm::FootGait(x) => {
            check_nonneg(&format!("{p}.command_threshold"), x.command_threshold)
        }
        RewardTerm::GaitReference(x) => {
            check_pos(&format!("{p}.sigma_rad"), x.sigma_rad)?;
            check_nonneg(&format!("{p}.command_threshold"), x.command_threshold)?;
            for (name, v) in x.swing_offsets_rad.iter() {
                if !v.is_finite() {
                    return Err(invalid(
                        format!("{p}.swing_offsets_rad.{name}"),
                        *v,
                        "a finite angle",
                    ));
                }
            }
            for (i, suffix) in x.side_suffixes.iter().enumerate() {
                if suffix.is_empty() {
                    return Err(invalid(
                        format!("{p}.side_suffixes[{i}]"),
                        format!("{suffix:?}"),
                        "a non-empty suffix",
                    ));
                }
            }
            Ok(())
        }
        RewardTerm::StandStill(x) | RewardTerm::FootSlip(x) => {
            check_nonneg(&format!("{p}.command_threshold"), x.command_threshold)
        }
        RewardTerm::FeetTooNear(x) => {
            check_nonneg(&format!("{p}.min_distance_m"), x.min_distance_m)
        }
        RewardTerm::MpcGrf(_)
        | RewardTerm::ActionRateL2(_)
        | RewardTerm::SoftLanding(_)
        | RewardTerm::AngularMomentum(_)
        | RewardTerm::BodyAngVel(_)
        | RewardTerm::Alive(_) => Ok(()),
    }
}
