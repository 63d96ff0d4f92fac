//! Typed simulator configuration (serde, unknown fields rejected). Every default is documented
//! on its field and comes from spec §3.3/§3.6 or from the rapier measurements in
//! `shared/spec/compute.md` §2.

use serde::{Deserialize, Serialize};

/// Configuration of a [`crate::BatchSim`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics time step, s. Default 0.005 (200 Hz).
    pub physics_dt_secs: f32,
    /// Physics steps per control step. Default 4 (50 Hz control).
    pub decimation: u32,
    /// rapier `num_solver_iterations`. Default 1 (multibody: each iteration rebuilds the mass
    /// matrix; 1 held the stand at a quarter of the default's cost).
    pub solver_iterations: usize,
    /// rapier `num_internal_pgs_iterations`. Default 2 (1 let feet creep ~10 cm in a 5 s
    /// stand; 2 cut it to < 2 cm at no measurable cost, see README).
    pub internal_pgs_iterations: usize,
    /// rapier `num_internal_stabilization_iterations` (the unbiased position-correction pass).
    /// Default 1 (rapier's default).
    pub stabilization_iterations: usize,
    /// How the robot's joints are simulated. Default multibody (see [`JointRepresentation`]).
    pub joint_representation: JointRepresentation,
    /// rapier `warmstart_joints`: start each step's joint impulses from the last step's.
    /// Default false (rapier's default; [`SimConfig::impulse_joints`] sets it).
    pub warmstart_joints: bool,
    /// Gravity magnitude along −z, m/s². Default 9.81.
    pub gravity_mps2: f32,
    /// Action scale: `q* = q_default + scale · a`. Default 0.5 (spec §3.2).
    pub action_scale: f32,
    /// Friction of every robot collider when randomisation is off; `None` keeps the model's
    /// per-geom values. Default `None`.
    pub friction: Option<f32>,
    /// Ground shape. Default flat.
    pub ground: GroundConfig,
    /// Domain randomisation at each reset. Default off.
    pub randomization: RandomizationConfig,
    /// Random pushes. Default off.
    pub pushes: PushConfig,
    /// Reset pose perturbation. Default none (base at the model's pose, joints at default).
    pub reset: ResetConfig,
    /// Normal-force threshold for a foot's contact flag, N. Default 1.0.
    pub contact_threshold_n: f32,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            physics_dt_secs: 0.005,
            decimation: 4,
            solver_iterations: 1,
            internal_pgs_iterations: 2,
            stabilization_iterations: 1,
            joint_representation: JointRepresentation::Multibody,
            warmstart_joints: false,
            gravity_mps2: 9.81,
            action_scale: 0.5,
            friction: None,
            ground: GroundConfig::default(),
            randomization: RandomizationConfig::default(),
            pushes: PushConfig::default(),
            reset: ResetConfig::default(),
            contact_threshold_n: 1.0,
        }
    }
}

impl SimConfig {
    /// This configuration with impulse joints at the solver settings that hold a PD stand
    /// (4 solver iterations × 4 internal PGS iterations, warm-started joints; compute.md §2:
    /// 4:1, 2:4 and 1:8 fell, 8:1 and 4:2 sagged).
    pub fn impulse_joints(mut self) -> Self {
        self.joint_representation = JointRepresentation::Impulse;
        self.solver_iterations = 4;
        self.internal_pgs_iterations = 4;
        self.warmstart_joints = true;
        self
    }
}

/// Joint representation in rapier.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum JointRepresentation {
    /// Reduced coordinates (`MultibodyJointSet`): joints are exact, the PD motors are implicit,
    /// armature and damping are the model's; each solver iteration rebuilds the dense mass
    /// matrix, so the cost grows quickly with the joint count. Holds a stand at 1 iteration.
    #[default]
    Multibody,
    /// Maximal coordinates (`ImpulseJointSet`): every body is free and the joints are
    /// constraints solved with the contacts. Cheaper per iteration on large trees, needs
    /// ≈ 4 × 4 iterations to hold a stand ([`SimConfig::impulse_joints`]). Joint damping is
    /// added to the motor's damping; joint armature is not simulated (rapier's impulse joints
    /// have none).
    Impulse,
}

/// Ground model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum GroundConfig {
    /// A half-space `z ≤ 0`.
    #[default]
    Flat,
    /// No ground (free fall / floating tests).
    None,
    /// A rough height-field centred at the origin, heights uniform in
    /// `[0, amplitude_m]` drawn from `seed` (the same terrain in every env).
    HeightField {
        /// Extent along x and y, m.
        size_m: [f32; 2],
        /// Number of grid cells along x and y.
        cells: [usize; 2],
        /// Maximum height, m.
        amplitude_m: f32,
        /// Terrain seed.
        seed: u64,
    },
}

/// Domain randomisation ranges (spec §3.6); each range is `[lo, hi]`, sampled uniformly per env
/// at every reset from that env's RNG.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomizationConfig {
    /// Master switch. Default false.
    pub enabled: bool,
    /// Absolute friction of all robot colliders. Default [0.3, 1.2].
    pub friction: [f32; 2],
    /// Scale of every body's mass and inertia (one draw per body). Default [0.8, 1.2].
    pub link_mass_scale: [f32; 2],
    /// Half-range of the base CoM offset along x, y, z, m. Default [0.025, 0.025, 0.03].
    pub base_com_offset_m: [f32; 3],
    /// Scale of every joint's kp (one draw per joint). Default [0.8, 1.2].
    pub kp_scale: [f32; 2],
    /// Scale of every joint's kd (one draw per joint). Default [0.8, 1.2].
    pub kd_scale: [f32; 2],
}

impl Default for RandomizationConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            friction: [0.3, 1.2],
            link_mass_scale: [0.8, 1.2],
            base_com_offset_m: [0.025, 0.025, 0.03],
            kp_scale: [0.8, 1.2],
            kd_scale: [0.8, 1.2],
        }
    }
}

/// Random pushes on the base at intervals.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PushConfig {
    /// Master switch. Default false.
    pub enabled: bool,
    /// Time between pushes, uniform in `[lo, hi]` s. Default [1, 3].
    pub interval_secs: [f32; 2],
    /// What a random push is. Default: velocity change per spec §3.6.
    pub mode: RandomPush,
    /// Multiplier on every random push's velocity change or force (a push curriculum changes
    /// it while training runs: `BatchSim::set_push_scale`). The random draws and the push
    /// times do not depend on it, so a run's RNG streams are the same at every scale.
    /// Default 1.
    pub scale: f32,
}

impl Default for PushConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            interval_secs: [1.0, 3.0],
            mode: RandomPush::default(),
            scale: 1.0,
        }
    }
}

/// Distribution of one random push.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum RandomPush {
    /// Add a velocity change to the base: each component uniform in ±max (world frame).
    Velocity {
        /// Max |Δv| per axis x, y, z, m/s. Spec: [0.5, 0.5, 0.4].
        max_linvel_mps: [f32; 3],
        /// Max |Δω| per axis roll, pitch, yaw, rad/s. Spec: [0.52, 0.52, 0.78].
        max_angvel_radps: [f32; 3],
    },
    /// A horizontal force on the base in a uniformly random direction.
    Force {
        /// Magnitude uniform in `[lo, hi]`, N.
        magnitude_n: [f32; 2],
        /// How long the force acts, s.
        duration_secs: f32,
    },
}

impl Default for RandomPush {
    fn default() -> Self {
        RandomPush::Velocity {
            max_linvel_mps: [0.5, 0.5, 0.4],
            max_angvel_radps: [0.52, 0.52, 0.78],
        }
    }
}

/// Perturbation of the reset pose (spec §3.6 "reset" row; default all zero).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ResetConfig {
    /// Place a floating-base robot so that its lowest collision shape touches the ground
    /// (plus `base_z_m`), instead of using the model's root height. Default true.
    pub snap_to_ground: bool,
    /// Base x, y offset uniform in ±this, m. Spec: 0.5.
    pub base_xy_m: f32,
    /// Extra base height uniform in `[lo, hi]`, m. Spec: [0.01, 0.05].
    pub base_z_m: [f32; 2],
    /// Base yaw uniform in ±this, rad. Spec: π.
    pub yaw_rad: f32,
    /// Joint position noise uniform in ±this around the default, rad. Spec: 0.
    pub joint_pos_rad: f32,
}

impl Default for ResetConfig {
    fn default() -> Self {
        Self {
            snap_to_ground: true,
            base_xy_m: 0.0,
            base_z_m: [0.0, 0.0],
            yaw_rad: 0.0,
            joint_pos_rad: 0.0,
        }
    }
}
