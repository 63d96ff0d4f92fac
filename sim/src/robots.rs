//! The project's shipped robot models (MJCF under `sim/models/`, embedded at compile time) and
//! the Themis gain table of spec §3.2.

use crate::error::MjcfError;
use crate::mjcf::parse_mjcf;
use crate::model::{PdGains, RobotModel};

/// MJCF text of the compact 12-joint biped (`sim/models/biped12.xml`).
pub const BIPED_MJCF: &str = include_str!("../models/biped12.xml");
/// MJCF text of the Themis-class 28-joint humanoid (`sim/models/themis28.xml`).
pub const THEMIS_MJCF: &str = include_str!("../models/themis28.xml");

/// The compact 12-joint biped (≈ 30 kg) for fast CPU training.
pub fn biped() -> Result<RobotModel, MjcfError> {
    parse_mjcf(BIPED_MJCF, "sim/models/biped12.xml")
}

/// The project's Themis-class humanoid: 28 actuated hinges in spec §3.1 order, ≈ 37.8 kg,
/// standing root height ≈ 1.17 m, seven sole contact spheres per foot, spec §3.2 gains.
pub fn themis() -> Result<RobotModel, MjcfError> {
    parse_mjcf(THEMIS_MJCF, "sim/models/themis28.xml")
}

/// Spec §3.2 motor table by Themis joint name: (kp, kd, τ_max).
pub fn themis_gains(joint_name: &str) -> Option<PdGains> {
    let n = joint_name.to_ascii_uppercase();
    let (kp, kd, t) = if n.starts_with("HIP_YAW") || n.starts_with("HIP_ROLL") {
        (35.0, 5.0, 67.0)
    } else if n.starts_with("HIP_PITCH") || n.starts_with("KNEE") {
        (35.0, 8.0, 180.0)
    } else if n.starts_with("ANKLE") {
        (20.0, 3.0, 36.0)
    } else if n.starts_with("SHOULDER") || n.starts_with("ELBOW") || n.starts_with("WRIST") {
        (15.0, 2.0, 20.0)
    } else if n.starts_with("HEAD") {
        (10.0, 1.0, 10.5)
    } else {
        return None;
    };
    Some(PdGains {
        kp_nm_per_rad: kp,
        kd_nms_per_rad: kd,
        effort_limit_nm: t,
    })
}

/// Spec §3.1 walking default pose by Themis joint name (rad).
pub fn themis_walking_pose(joint_name: &str) -> f32 {
    let n = joint_name.to_ascii_uppercase();
    let right = n.ends_with("_R");
    match n.trim_end_matches("_R").trim_end_matches("_L") {
        "HIP_PITCH" => -0.2,
        "KNEE_PITCH" => 0.5,
        "ANKLE_PITCH" => -0.3,
        "SHOULDER_PITCH" => 0.2,
        "SHOULDER_ROLL" => {
            if right {
                -0.25
            } else {
                0.25
            }
        }
        "SHOULDER_YAW" => {
            if right {
                0.1
            } else {
                -0.1
            }
        }
        "ELBOW_PITCH" => 1.2,
        _ => 0.0,
    }
}

/// Loads an external Themis MJCF (e.g. the reference file, which has no actuators) and applies
/// the spec's gain table and walking default pose.
pub fn load_themis_reference(path: impl AsRef<std::path::Path>) -> Result<RobotModel, MjcfError> {
    let mut m = crate::mjcf::load_mjcf_file(path)?;
    m.apply_gain_table(themis_gains);
    for j in &mut m.joints {
        j.default_pos_rad = themis_walking_pose(&j.name);
    }
    Ok(m)
}
