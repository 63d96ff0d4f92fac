//! The robot description shared by the loader, the physics worlds, the sensors and the renderer.
//!
//! A [`RobotModel`] is a kinematic tree of rigid bodies (index 0 is the floating base; every
//! body's parent has a smaller index). Bodies that MJCF attaches without a joint are welded into
//! their parent by the loader, so every body after the root carries exactly one joint.

use serde::{Deserialize, Serialize};

use crate::math::{Mat3x3, Pose3};

/// Primitive shape of a geom, in the geom's own frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ShapeKind {
    /// Axis-aligned box with the given half extents (x, y, z), metres.
    Box {
        /// Half extents along the shape frame's x, y, z axes, metres.
        half_extents_m: [f32; 3],
    },
    /// Sphere centred at the shape origin.
    Sphere {
        /// Radius, metres.
        radius_m: f32,
    },
    /// Capsule along the shape frame's z axis.
    Capsule {
        /// Radius, metres.
        radius_m: f32,
        /// Half length of the cylindrical part (end-cap centres at ±half_length), metres.
        half_length_m: f32,
    },
    /// Cylinder along the shape frame's z axis.
    Cylinder {
        /// Radius, metres.
        radius_m: f32,
        /// Half height, metres.
        half_length_m: f32,
    },
}

/// One geometric primitive attached to a body: drawn if `visual`, simulated if `collides`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapeModel {
    /// Geom name from the MJCF (empty when unnamed).
    pub name: String,
    /// Shape and size.
    pub kind: ShapeKind,
    /// Pose of the shape frame in the body frame.
    pub body_from_shape: Pose3,
    /// Colour, linear RGBA in [0, 1].
    pub rgba: [f32; 4],
    /// Whether the shape collides with the ground (robot parts never collide with each other).
    pub collides: bool,
    /// Whether the app should draw it (MJCF groups 0–2 are visible).
    pub visual: bool,
    /// Sliding friction coefficient.
    pub friction: f32,
    /// `Some(mesh name)` when this primitive stands in for a mesh geom (see the loader's warning).
    pub replaces_mesh: Option<String>,
}

/// A named frame on a body (feet, hands, IMU).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SiteModel {
    /// Site name.
    pub name: String,
    /// Index of the body carrying the site.
    pub body: usize,
    /// Pose of the site in that body's frame.
    pub body_from_site: Pose3,
}

/// How a body is attached to its parent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum BodyJoint {
    /// The floating base (6 DoF, root only).
    Free,
    /// A fixed base (root only, welded to the world).
    Fixed,
    /// A hinge; the value indexes [`RobotModel::joints`].
    Hinge {
        /// Index into [`RobotModel::joints`].
        joint: usize,
    },
    /// An unactuated ball joint (3 DoF), centred at `anchor_body_m` in the child body frame.
    Ball {
        /// Joint name.
        name: String,
        /// Joint centre in the child body frame, metres.
        anchor_body_m: [f32; 3],
        /// Armature per DoF, kg·m².
        armature_kgm2: f32,
        /// Viscous damping per DoF, N·m·s/rad.
        damping_nms_per_rad: f32,
    },
}

/// A rigid body with its inertial properties and shapes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BodyModel {
    /// Body name.
    pub name: String,
    /// Parent body index (`None` for the root).
    pub parent: Option<usize>,
    /// Pose of this body in its parent's frame at zero joint angles (for the root: the world pose
    /// of the MJCF file, used as the reset pose).
    pub parent_from_body: Pose3,
    /// How the body attaches to its parent.
    pub joint: BodyJoint,
    /// Mass, kg (including any welded child bodies).
    pub mass_kg: f32,
    /// Centre of mass in the body frame, metres.
    pub com_body_m: [f32; 3],
    /// Inertia tensor about the centre of mass, in body-frame axes, kg·m².
    pub inertia_com_body_kgm2: Mat3x3,
    /// Geometric primitives (visual and/or collision) in the body frame.
    pub shapes: Vec<ShapeModel>,
    /// Names of the jointless MJCF bodies welded into this one.
    pub welded_bodies: Vec<String>,
}

/// PD gains and effort limit of one position actuator: τ = clip(kp (q* − q) − kd q̇, ±effort).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PdGains {
    /// Proportional gain, N·m/rad.
    pub kp_nm_per_rad: f32,
    /// Derivative gain, N·m·s/rad.
    pub kd_nms_per_rad: f32,
    /// Symmetric torque limit, N·m.
    pub effort_limit_nm: f32,
}

/// One hinge joint, in action order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointModel {
    /// Joint name.
    pub name: String,
    /// Index of the child body the joint moves.
    pub body: usize,
    /// Unit rotation axis in the child body frame.
    pub axis_body: [f32; 3],
    /// Joint anchor in the child body frame, metres.
    pub anchor_body_m: [f32; 3],
    /// Position limits `[lower, upper]`, rad (`None` = unlimited).
    pub range_rad: Option<[f32; 2]>,
    /// Default (standing) position, rad: the PD target for a zero action and the reset pose.
    pub default_pos_rad: f32,
    /// Reflected rotor inertia added to the joint's diagonal, kg·m².
    pub armature_kgm2: f32,
    /// Viscous joint damping, N·m·s/rad.
    pub damping_nms_per_rad: f32,
    /// Dry friction from the MJCF (`frictionloss`, N·m); recorded but not simulated.
    pub frictionloss_nm: f32,
    /// PD gains (zero gains = passive joint).
    pub pd: PdGains,
    /// Whether an MJCF `<position>` actuator (or a gain table) drives this joint.
    pub actuated: bool,
}

/// A complete robot: bodies, joints in action order, sites and loader warnings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotModel {
    /// Model name (MJCF `<mujoco model=…>`).
    pub name: String,
    /// Bodies; index 0 is the root, parents precede children.
    pub bodies: Vec<BodyModel>,
    /// Hinge joints in actuator/action order (actuated first, in `<actuator>` order).
    pub joints: Vec<JointModel>,
    /// All sites.
    pub sites: Vec<SiteModel>,
    /// Indices into `sites` of the feet, `[right, left]` when both exist.
    pub foot_sites: Vec<usize>,
    /// Indices into `sites` of the hands, `[right, left]` when both exist.
    pub hand_sites: Vec<usize>,
    /// Index into `sites` of the IMU site, if any.
    pub imu_site: Option<usize>,
    /// Warnings produced while loading (mesh approximations, ignored elements).
    pub warnings: Vec<String>,
}

impl RobotModel {
    /// Sum of all body masses, kg.
    pub fn total_mass_kg(&self) -> f32 {
        self.bodies.iter().map(|b| b.mass_kg).sum()
    }

    /// Number of hinge joints (= action dimension).
    pub fn num_joints(&self) -> usize {
        self.joints.len()
    }

    /// Index of the joint with this name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Index of the body with this name.
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// Index of the site with this name.
    pub fn site_index(&self, name: &str) -> Option<usize> {
        self.sites.iter().position(|s| s.name == name)
    }

    /// Default joint positions in action order, rad.
    pub fn default_joint_pos_rad(&self) -> Vec<f32> {
        self.joints.iter().map(|j| j.default_pos_rad).collect()
    }

    /// Joint names in action order.
    pub fn joint_names(&self) -> Vec<&str> {
        self.joints.iter().map(|j| j.name.as_str()).collect()
    }

    /// Sets the default pose from `(joint name, rad)` pairs; returns the names that matched no
    /// joint.
    pub fn set_default_pose(&mut self, pose: &[(&str, f32)]) -> Vec<String> {
        let mut missing = Vec::new();
        for (name, q) in pose {
            match self.joints.iter_mut().find(|j| j.name == *name) {
                Some(j) => j.default_pos_rad = *q,
                None => missing.push((*name).to_string()),
            }
        }
        missing
    }

    /// Assigns PD gains from a rule keyed by joint name (`None` keeps the joint's gains);
    /// returns how many joints changed. Used for MJCF files without `<actuator>` elements.
    pub fn apply_gain_table(&mut self, rule: impl Fn(&str) -> Option<PdGains>) -> usize {
        let mut n = 0;
        for j in &mut self.joints {
            if let Some(g) = rule(&j.name) {
                j.pd = g;
                j.actuated = true;
                n += 1;
            }
        }
        n
    }

    /// The root body's pose in the world at load time (the MJCF root `pos`/`quat`).
    pub fn root_pose_world(&self) -> Pose3 {
        self.bodies
            .first()
            .map(|b| b.parent_from_body)
            .unwrap_or_default()
    }

    /// Joint-position targets from normalised actions: `q* = q_default + scale · a`.
    /// Extra actions are ignored; missing ones count as zero.
    pub fn targets_from_actions(&self, actions: &[f32], scale: f32, out_rad: &mut [f32]) {
        for (i, (o, j)) in out_rad.iter_mut().zip(&self.joints).enumerate() {
            *o = j.default_pos_rad + scale * actions.get(i).copied().unwrap_or(0.0);
        }
    }
}

/// The spec's gain rule from an effective inertia: `kp = J ω²`, `kd = 2 ζ J ω`.
///
/// `omega_n_rad_s` is the closed-loop natural frequency (rad/s), `damping_ratio` ζ.
pub fn gains_from_effective_inertia(
    effective_inertia_kgm2: f32,
    omega_n_rad_s: f32,
    damping_ratio: f32,
    effort_limit_nm: f32,
) -> PdGains {
    PdGains {
        kp_nm_per_rad: effective_inertia_kgm2 * omega_n_rad_s * omega_n_rad_s,
        kd_nms_per_rad: 2.0 * damping_ratio * effective_inertia_kgm2 * omega_n_rad_s,
        effort_limit_nm,
    }
}
