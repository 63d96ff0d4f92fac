//! Per-env robot state as the managers read it, filled from the simulator's sensors once per
//! policy step, plus the per-foot history (air time, swing peak, touchdown) the rewards need.
use super::math::{quat_rotate_inv, sub};

/// One foot, world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FootState {
    /// Contact point / sole site position [m].
    pub pos_m: [f32; 3],
    /// Velocity [m/s].
    pub vel_m_s: [f32; 3],
    /// Orientation `[x, y, z, w]`.
    pub quat_xyzw: [f32; 4],
    /// In contact with the ground.
    pub in_contact: bool,
    /// Ground reaction force on the foot [N].
    pub force_n: [f32; 3],
}

/// One env's robot, world frame unless a name says otherwise.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RobotFrame {
    /// Base (root link) position [m].
    pub base_pos_m: [f32; 3],
    /// world_from_base rotation `[x, y, z, w]`.
    pub base_quat_xyzw: [f32; 4],
    /// Base linear velocity in the world frame [m/s].
    pub base_lin_vel_world_m_s: [f32; 3],
    /// Base angular velocity in the world frame [rad/s].
    pub base_ang_vel_world_rad_s: [f32; 3],
    /// Whole-body CoM [m].
    pub com_m: [f32; 3],
    /// CoM velocity = linear momentum / mass [m/s].
    pub com_vel_m_s: [f32; 3],
    /// Centroidal angular momentum about the CoM [kg·m²/s].
    pub ang_mom_kgm2_s: [f32; 3],
    /// Joint positions [rad] (action order).
    pub joint_pos_rad: Vec<f32>,
    /// Joint velocities [rad/s].
    pub joint_vel_rad_s: Vec<f32>,
    /// Feet (left, right).
    pub feet: [FootState; 2],
    /// A body listed by an `illegal_contact` termination touches the ground.
    pub illegal_contact: bool,
}

impl RobotFrame {
    /// Base linear velocity in the base frame.
    pub fn base_lin_vel_base(&self) -> [f32; 3] {
        quat_rotate_inv(self.base_quat_xyzw, self.base_lin_vel_world_m_s)
    }
    /// Base angular velocity in the base frame (the gyro).
    pub fn base_ang_vel_base(&self) -> [f32; 3] {
        quat_rotate_inv(self.base_quat_xyzw, self.base_ang_vel_world_rad_s)
    }
    /// Gravity direction (0, 0, −1) in the base frame.
    pub fn projected_gravity(&self) -> [f32; 3] {
        quat_rotate_inv(self.base_quat_xyzw, [0.0, 0.0, -1.0])
    }
    /// Tilt of the base z axis from vertical [rad].
    pub fn tilt_rad(&self) -> f32 {
        let g = self.projected_gravity();
        (-g[2]).clamp(-1.0, 1.0).acos()
    }
    /// Foot position relative to the CoM.
    pub fn foot_from_com(&self, foot: usize) -> [f32; 3] {
        self.feet
            .get(foot)
            .map(|f| sub(f.pos_m, self.com_m))
            .unwrap_or([0.0; 3])
    }
}

/// What happened to one foot over the last policy step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FootHistory {
    /// Time since lift-off while in the air, else 0 [s].
    pub air_time_secs: f32,
    /// Highest foot height of the current / last swing [m].
    pub swing_peak_m: f32,
    /// In contact now but not at the previous step (a touchdown).
    pub first_contact: bool,
    /// The peak height of the swing that just ended (valid when `first_contact`).
    pub landed_peak_m: f32,
    /// Contact at the previous step.
    pub was_in_contact: bool,
}

impl FootHistory {
    /// Advances with this step's foot state; `ground_z_m` is the terrain height.
    pub fn update(&mut self, foot: &FootState, step_dt_secs: f32, ground_z_m: f32) {
        let h = foot.pos_m[2] - ground_z_m;
        self.first_contact = foot.in_contact && !self.was_in_contact;
        if foot.in_contact {
            if self.first_contact {
                self.landed_peak_m = self.swing_peak_m;
            }
            self.air_time_secs = 0.0;
            self.swing_peak_m = 0.0;
        } else {
            self.air_time_secs += step_dt_secs;
            self.swing_peak_m = self.swing_peak_m.max(h);
        }
        self.was_in_contact = foot.in_contact;
    }
    /// Reset at episode start (feet on the ground).
    pub fn reset(&mut self) {
        *self = Self {
            was_in_contact: true,
            ..Self::default()
        };
    }
}

/// Static joint facts the managers need.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointInfo {
    /// Names in action order.
    pub names: Vec<String>,
    /// Default positions q⁰ [rad].
    pub default_pos_rad: Vec<f32>,
    /// Position limits, if any [rad].
    pub limits_rad: Vec<Option<[f32; 2]>>,
}
