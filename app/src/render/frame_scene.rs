//! Turns a session [`Frame`] into a [`RenderScene`]: all envs on a grid (or one), the selected
//! env's plan overlays, the command arrow and a follow camera.

use glam::{Vec2, Vec3};

use super::scene::{OrbitCamera, Pose, RenderScene, Rgba, Shape};
use crate::session::Frame;

/// How the viewport lays out and decorates a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewOptions {
    /// Draw every env on a square grid (true) or only the selected one (false).
    pub all_envs: bool,
    /// Distance between neighbouring envs on the grid (default 2 m).
    pub env_spacing_m: f32,
    /// Keep the camera target on the selected env's pelvis.
    pub follow: bool,
    /// Draw the selected env's plan, landmarks, footholds, forces and command.
    pub overlays: bool,
    /// Metres of arrow per newton of contact force (default 1/600: body weight ≈ 1 m).
    pub force_scale_m_per_n: f32,
}

impl Default for ViewOptions {
    fn default() -> Self {
        Self {
            all_envs: true,
            env_spacing_m: 2.0,
            follow: false,
            overlays: true,
            force_scale_m_per_n: 1.0 / 600.0,
        }
    }
}

/// Overlay colours (sRGB values in the comments are what a PNG shows for unlit lines).
pub mod colors {
    use super::Rgba;
    /// CoM path of the plan.
    pub const COM_PATH: Rgba = Rgba::rgb(0.0, 0.85, 1.0);
    /// Landmark with the lowest weight.
    pub const LANDMARK_LOW: Rgba = Rgba::rgb(0.15, 0.3, 1.0);
    /// Landmark with the highest weight.
    pub const LANDMARK_HIGH: Rgba = Rgba::rgb(1.0, 0.35, 0.0);
    /// Planned footholds.
    pub const FOOTHOLD: Rgba = Rgba::rgb(1.0, 1.0, 1.0);
    /// MPC (planned) contact forces.
    pub const PLANNED_FORCE: Rgba = Rgba::rgb(0.1, 1.0, 0.2);
    /// Measured contact forces.
    pub const MEASURED_FORCE: Rgba = Rgba::rgb(1.0, 0.1, 0.1);
    /// Command velocity arrow.
    pub const COMMAND: Rgba = Rgba::rgb(1.0, 0.9, 0.0);
    /// Ring around the selected env.
    pub const SELECTION: Rgba = Rgba::rgb(1.0, 0.9, 0.0);
}

/// Grid offset of env `env` among `num_envs` (row-major, square grid centred on the origin).
pub fn env_offset_m(env: u32, num_envs: u32, spacing_m: f32) -> Vec3 {
    let cols = (num_envs.max(1) as f32).sqrt().ceil().max(1.0) as u32;
    let rows = num_envs.max(1).div_ceil(cols);
    let (c, r) = (env % cols, env / cols);
    let centre = Vec2::new((cols - 1) as f32, (rows - 1) as f32) * 0.5;
    let p = (Vec2::new(c as f32, r as f32) - centre) * spacing_m;
    Vec3::new(p.x, p.y, 0.0)
}

fn pelvis_pose(frame: &Frame, env: u32) -> Option<Pose> {
    let index = frame
        .bodies
        .iter()
        .position(|b| b.name == "pelvis")
        .unwrap_or(0);
    frame.env_poses(env).get(index).copied()
}

/// The world-frame offset at which `env` is drawn under `options`.
pub fn draw_offset_m(frame: &Frame, env: u32, options: &ViewOptions) -> Vec3 {
    if options.all_envs {
        env_offset_m(env, frame.num_envs, options.env_spacing_m)
    } else {
        Vec3::ZERO
    }
}

/// Build the scene for `frame`; `camera` is the user's orbit camera (its target is replaced by
/// the selected env's pelvis when following).
pub fn scene_from_frame(frame: &Frame, camera: &OrbitCamera, options: &ViewOptions) -> RenderScene {
    let mut scene = RenderScene {
        camera: *camera,
        ..RenderScene::default()
    };
    let n_bodies = frame.bodies.len();
    let envs: Vec<u32> = if options.all_envs {
        (0..frame.num_envs).collect()
    } else {
        vec![frame.selected_env]
    };
    scene.shapes.reserve(envs.len() * n_bodies);
    for &env in &envs {
        let offset = draw_offset_m(frame, env, options);
        for (body, pose) in frame.bodies.iter().zip(frame.env_poses(env)) {
            let world = Pose {
                translation_m: pose.translation_m + offset,
                rotation: pose.rotation,
            }
            .compose(body.body_from_shape);
            scene.push_shape(body.shape, world, body.color);
        }
    }
    let selected = frame.selected_env;
    let offset = draw_offset_m(frame, selected, options);
    let pelvis = pelvis_pose(frame, selected);
    if options.follow {
        if let Some(p) = pelvis {
            scene.camera.target_m = p.translation_m + offset;
        }
    }
    if let Some(p) = pelvis {
        if options.all_envs && frame.num_envs > 1 {
            let centre = Vec3::new(p.translation_m.x, p.translation_m.y, 0.01)
                + Vec3::new(offset.x, offset.y, 0.0);
            let ring: Vec<Vec3> = (0..=32)
                .map(|i| {
                    let a = std::f32::consts::TAU * i as f32 / 32.0;
                    centre + Vec3::new(a.cos(), a.sin(), 0.0) * 0.45
                })
                .collect();
            scene.push_polyline(&ring, colors::SELECTION);
        }
    }
    if !options.overlays {
        return scene;
    }
    let plan = &frame.plan;
    let path: Vec<Vec3> = plan.com_path_m.iter().map(|p| *p + offset).collect();
    scene.push_polyline(&path, colors::COM_PATH);
    let max_weight = plan
        .landmarks
        .iter()
        .map(|l| l.weight)
        .fold(0.0f32, f32::max);
    let min_weight = plan
        .landmarks
        .iter()
        .map(|l| l.weight)
        .fold(f32::INFINITY, f32::min);
    for l in &plan.landmarks {
        let t = if max_weight > min_weight {
            (l.weight - min_weight) / (max_weight - min_weight)
        } else {
            1.0
        };
        let color = colors::LANDMARK_LOW.lerp(colors::LANDMARK_HIGH, t);
        let at = l.position_m + offset;
        scene.push_shape(
            Shape::Sphere { radius_m: 0.035 },
            Pose::from_translation(at),
            color,
        );
        // A diamond on top, so landmarks inside the body stay visible; bigger = heavier.
        let r = 0.04 + 0.06 * t;
        let ring = [
            at + Vec3::X * r,
            at + Vec3::Z * r,
            at - Vec3::X * r,
            at - Vec3::Z * r,
            at + Vec3::X * r,
        ];
        scene.push_polyline(&ring, color);
        scene.push_line(at - Vec3::Y * r, at + Vec3::Y * r, color);
    }
    for f in &plan.footholds_m {
        scene.push_shape(
            Shape::Cylinder {
                radius_m: 0.07,
                half_height_m: 0.004,
            },
            Pose::from_translation(*f + offset + Vec3::new(0.0, 0.0, 0.004)),
            colors::FOOTHOLD,
        );
    }
    let k = options.force_scale_m_per_n;
    // Planned and measured forces side by side (3 cm apart) so both stay visible when equal.
    for (at, force) in &plan.planned_forces_n {
        let a = *at + offset + Vec3::new(-0.015, 0.0, 0.0);
        scene.push_arrow(a, a + *force * k, colors::PLANNED_FORCE);
    }
    for (at, force) in &plan.measured_forces_n {
        let a = *at + offset + Vec3::new(0.015, 0.0, 0.0);
        scene.push_arrow(a, a + *force * k, colors::MEASURED_FORCE);
    }
    if let Some(p) = pelvis {
        let [vx, vy, yaw_rate] = frame.command_twist;
        let heading = p.rotation * Vec3::X;
        let yaw = heading.y.atan2(heading.x);
        let (s, c) = yaw.sin_cos();
        let v = Vec3::new(c * vx - s * vy, s * vx + c * vy, 0.0);
        let start = p.translation_m + offset + Vec3::new(0.0, 0.0, 0.9);
        if v.length() > 1e-3 {
            scene.push_arrow(start, start + v, colors::COMMAND);
        }
        if yaw_rate.abs() > 1e-3 {
            // A quarter arc whose sweep direction shows the yaw-rate sign.
            let arc: Vec<Vec3> = (0..=12)
                .map(|i| {
                    let a = yaw + yaw_rate.signum() * std::f32::consts::FRAC_PI_2 * i as f32 / 12.0;
                    start + Vec3::new(a.cos(), a.sin(), 0.0) * 0.3
                })
                .collect();
            scene.push_polyline(&arc, colors::COMMAND);
        }
    }
    scene
}

/// A camera that frames every env of a grid of `num_envs` at `spacing_m`.
pub fn overview_camera(num_envs: u32, spacing_m: f32) -> OrbitCamera {
    let cols = (num_envs.max(1) as f32).sqrt().ceil();
    let extent_m = cols * spacing_m;
    OrbitCamera {
        target_m: Vec3::new(0.0, 0.0, 0.6),
        distance_m: (extent_m * 1.5).max(4.0),
        pitch_rad: 0.6,
        ..OrbitCamera::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_offsets_are_distinct_and_centred() {
        let n = 10;
        let offsets: Vec<Vec3> = (0..n).map(|e| env_offset_m(e, n, 2.0)).collect();
        for (i, a) in offsets.iter().enumerate() {
            for b in offsets.iter().skip(i + 1) {
                assert!((*a - *b).length() >= 2.0 - 1e-5);
            }
        }
        // 4 columns × 3 rows: corners at ±3 m in x, ±2 m in y.
        assert_eq!(env_offset_m(0, n, 2.0), Vec3::new(-3.0, -2.0, 0.0));
        assert_eq!(env_offset_m(9, n, 2.0), Vec3::new(-1.0, 2.0, 0.0));
    }
}
