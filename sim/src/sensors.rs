//! Per-env sensor readings: f32, SI units, frames in the names (world = z up, body = base link).

use serde::{Deserialize, Serialize};

use crate::math::Pose3;

/// Contact and pose of one foot site.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FootSensor {
    /// Site name.
    pub site: String,
    /// Site position in the world, m.
    pub pos_world_m: [f32; 3],
    /// Site orientation `world_from_site`, quaternion `[x, y, z, w]`.
    pub quat_world_xyzw: [f32; 4],
    /// Total ground contact force on the foot body, world frame, N (impulse / dt of the last
    /// physics step).
    pub contact_force_world_n: [f32; 3],
    /// Moment of the contact forces about the site position, world frame, N·m.
    pub contact_torque_world_nm: [f32; 3],
    /// Whether the normal (z) force exceeds the config's threshold.
    pub in_contact: bool,
}

/// Everything the sim measures for one env after a control step.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Sensors {
    /// Simulated time since the last reset, s.
    pub time_secs: f32,
    /// Base (root body) origin in the world, m.
    pub base_pos_world_m: [f32; 3],
    /// Base orientation `world_from_base`, quaternion `[x, y, z, w]`.
    pub base_quat_world_xyzw: [f32; 4],
    /// Velocity of the base origin, world frame, m/s.
    pub base_linvel_world_mps: [f32; 3],
    /// Base angular velocity, world frame, rad/s.
    pub base_angvel_world_radps: [f32; 3],
    /// Velocity of the base origin, base frame, m/s.
    pub base_linvel_body_mps: [f32; 3],
    /// Base angular velocity, base frame, rad/s.
    pub base_angvel_body_radps: [f32; 3],
    /// Gyro: angular velocity in the IMU site frame (base frame when there is no IMU site), rad/s.
    pub imu_angvel_radps: [f32; 3],
    /// Unit gravity direction in the base frame (`[0, 0, −1]` when upright).
    pub projected_gravity_body: [f32; 3],
    /// Joint positions in action order, rad.
    pub joint_pos_rad: Vec<f32>,
    /// Joint velocities in action order, rad/s.
    pub joint_vel_radps: Vec<f32>,
    /// PD torque at the current state and target, clipped to the effort limit, N·m.
    pub joint_torque_nm: Vec<f32>,
    /// Current PD targets, rad.
    pub joint_target_rad: Vec<f32>,
    /// Feet in the model's `foot_sites` order (`[right, left]`).
    pub feet: Vec<FootSensor>,
    /// Hand site positions in the world, m (`[right, left]`).
    pub hand_pos_world_m: Vec<[f32; 3]>,
    /// Whole-body centre of mass in the world, m.
    pub com_world_m: [f32; 3],
    /// Whole-body linear momentum, world frame, kg·m/s.
    pub linear_momentum_world_kgmps: [f32; 3],
    /// Centroidal angular momentum (about the CoM), world frame, kg·m²/s.
    pub angular_momentum_com_world_kgm2ps: [f32; 3],
    /// Total mass (after randomisation), kg.
    pub total_mass_kg: f32,
    /// Per body (model order): touches the ground.
    pub body_ground_contact: Vec<bool>,
    /// Whether any state is NaN or infinite (the env should be reset).
    pub non_finite: bool,
}

impl Sensors {
    /// Tilt of the base z axis from the world z axis, rad.
    pub fn tilt_rad(&self) -> f32 {
        let g = self.projected_gravity_body;
        (-g[2]).clamp(-1.0, 1.0).acos()
    }

    /// Base pose `world_from_base`.
    pub fn world_from_base(&self) -> Pose3 {
        Pose3 {
            translation_m: self.base_pos_world_m,
            rotation_xyzw: self.base_quat_world_xyzw,
        }
    }

    /// Sum of the feet's contact forces, world frame, N.
    pub fn total_foot_force_world_n(&self) -> [f32; 3] {
        let mut f = [0.0; 3];
        for foot in &self.feet {
            for (a, b) in f.iter_mut().zip(foot.contact_force_world_n) {
                *a += b;
            }
        }
        f
    }
}
