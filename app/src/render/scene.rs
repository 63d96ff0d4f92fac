//! What the renderer draws: primitive shapes with world poses and colours, line lists and a camera.
//!
//! World frame: right-handed, z up, metres. Cylinders and capsules have their axis along the
//! shape's local z axis.

use glam::{Mat4, Quat, Vec2, Vec3};

/// A linear-RGB colour with alpha in `[0, 1]` (the renderer encodes to sRGB on output).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rgba(pub [f32; 4]);

impl Rgba {
    /// An opaque colour from linear RGB components.
    pub const fn rgb(r: f32, g: f32, b: f32) -> Self {
        Self([r, g, b, 1.0])
    }

    /// An opaque colour from 8-bit sRGB components (what colour pickers and PNG viewers show).
    pub fn from_srgb8(r: u8, g: u8, b: u8) -> Self {
        Self([
            srgb8_to_linear(r),
            srgb8_to_linear(g),
            srgb8_to_linear(b),
            1.0,
        ])
    }

    /// The 8-bit sRGB value the renderer writes for this colour when it is drawn unlit.
    pub fn to_srgb8(self) -> [u8; 3] {
        let [r, g, b, _] = self.0;
        [linear_to_srgb8(r), linear_to_srgb8(g), linear_to_srgb8(b)]
    }

    /// Linear interpolation between two colours, `t` clamped to `[0, 1]`.
    pub fn lerp(self, other: Self, t: f32) -> Self {
        let t = t.clamp(0.0, 1.0);
        let mut out = [0.0; 4];
        for (o, (a, b)) in out.iter_mut().zip(self.0.iter().zip(other.0.iter())) {
            *o = a + (b - a) * t;
        }
        Self(out)
    }
}

fn srgb8_to_linear(c: u8) -> f32 {
    let c = f32::from(c) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear_to_srgb8(c: f32) -> u8 {
    let c = c.clamp(0.0, 1.0);
    let s = if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    // In [0, 255] after the clamp, so the cast cannot truncate out of range.
    (s * 255.0).round() as u8
}

/// A primitive shape in its own frame (centred on the origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// An axis-aligned box with the given half extents.
    Box {
        /// Half extents along local x, y, z.
        half_extents_m: Vec3,
    },
    /// A sphere.
    Sphere {
        /// Radius.
        radius_m: f32,
    },
    /// A capsule along local z: a cylinder of `2 * half_height_m` capped by two hemispheres.
    Capsule {
        /// Radius of the cylinder and the caps.
        radius_m: f32,
        /// Half the length of the cylindrical part (cap centres at `±half_height_m`).
        half_height_m: f32,
    },
    /// A cylinder along local z.
    Cylinder {
        /// Radius.
        radius_m: f32,
        /// Half the length along z.
        half_height_m: f32,
    },
}

/// A rigid pose: `world_from_shape` maps shape-frame points to world points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position of the shape origin in the world frame.
    pub translation_m: Vec3,
    /// Orientation of the shape frame in the world frame.
    pub rotation: Quat,
}

impl Pose {
    /// The identity pose.
    pub const IDENTITY: Self = Self {
        translation_m: Vec3::ZERO,
        rotation: Quat::IDENTITY,
    };

    /// A pure translation.
    pub fn from_translation(translation_m: Vec3) -> Self {
        Self {
            translation_m,
            rotation: Quat::IDENTITY,
        }
    }

    /// The pose as a 4×4 matrix.
    pub fn to_mat4(self) -> Mat4 {
        Mat4::from_rotation_translation(self.rotation, self.translation_m)
    }

    /// `self ∘ local`: the world pose of something placed at `local` in this pose's frame.
    pub fn compose(self, local: Pose) -> Pose {
        Pose {
            translation_m: self.translation_m + self.rotation * local.translation_m,
            rotation: self.rotation * local.rotation,
        }
    }
}

/// One shape placed in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeInstance {
    /// The shape in its own frame.
    pub shape: Shape,
    /// Where it is.
    pub world_from_shape: Pose,
    /// Its colour (lit by the scene light).
    pub color: Rgba,
}

/// A line segment in world coordinates, drawn one pixel wide on top of the shapes (overlays
/// such as a CoM plan stay visible inside the body).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineSegment {
    /// Start point.
    pub start_m: Vec3,
    /// End point.
    pub end_m: Vec3,
    /// Colour (unlit).
    pub color: Rgba,
}

/// The ground: an infinite-looking plane `z = height_m` with a procedural grid, drawn out to
/// `half_size_m` from the origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundGrid {
    /// Height of the plane.
    pub height_m: f32,
    /// Grid cell size (default 1 m).
    pub cell_m: f32,
    /// Half the side length of the drawn square (default 50 m).
    pub half_size_m: f32,
    /// Plane colour.
    pub color: Rgba,
    /// Grid line colour.
    pub line_color: Rgba,
}

impl Default for GroundGrid {
    fn default() -> Self {
        Self {
            height_m: 0.0,
            cell_m: 1.0,
            half_size_m: 50.0,
            color: Rgba::from_srgb8(58, 62, 70),
            line_color: Rgba::from_srgb8(96, 102, 112),
        }
    }
}

/// An orbit camera around a target point: yaw about world z, pitch above the horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitCamera {
    /// The point the camera looks at (and orbits around).
    pub target_m: Vec3,
    /// Azimuth of the eye around the target, from +x towards +y.
    pub yaw_rad: f32,
    /// Elevation of the eye above the horizontal plane through the target, clamped to ±1.5 rad.
    pub pitch_rad: f32,
    /// Distance from the target to the eye (clamped to `[0.05, 1e4]` m).
    pub distance_m: f32,
    /// Vertical field of view (default 50°).
    pub fov_y_rad: f32,
    /// Near clip distance (default 0.05 m).
    pub near_m: f32,
    /// Far clip distance (default 500 m).
    pub far_m: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        Self {
            target_m: Vec3::new(0.0, 0.0, 0.8),
            yaw_rad: -2.2,
            pitch_rad: 0.35,
            distance_m: 4.0,
            fov_y_rad: 50f32.to_radians(),
            near_m: 0.05,
            far_m: 500.0,
        }
    }
}

/// Largest elevation magnitude of the orbit camera; keeps the up vector well defined.
pub const MAX_PITCH_RAD: f32 = 1.5;

impl OrbitCamera {
    /// Eye position in the world frame.
    pub fn eye_m(&self) -> Vec3 {
        let (sy, cy) = self.yaw_rad.sin_cos();
        let (sp, cp) = self
            .pitch_rad
            .clamp(-MAX_PITCH_RAD, MAX_PITCH_RAD)
            .sin_cos();
        self.target_m + self.distance_m * Vec3::new(cp * cy, cp * sy, sp)
    }

    /// The view matrix (world → camera, right-handed, camera looks down −z).
    pub fn view_from_world(&self) -> Mat4 {
        glam::camera::rh::view::look_at_mat4(self.eye_m(), self.target_m, Vec3::Z)
    }

    /// The perspective matrix for an aspect ratio width / height (depth 0..1 as in wgpu).
    pub fn clip_from_view(&self, aspect: f32) -> Mat4 {
        let near_m = self.near_m.max(1e-4);
        let far_m = self.far_m.max(near_m * 2.0);
        glam::camera::rh::proj::directx::perspective(
            self.fov_y_rad.clamp(0.01, 3.1),
            aspect.max(1e-3),
            near_m,
            far_m,
        )
    }

    /// `clip_from_view * view_from_world`.
    pub fn clip_from_world(&self, aspect: f32) -> Mat4 {
        self.clip_from_view(aspect) * self.view_from_world()
    }

    /// The pixel (x right, y down, origin at the image's top-left corner, pixel centres at
    /// `i + 0.5`) where a world point appears in a `width_px × height_px` image, or `None` if it
    /// is behind the camera or outside the clip volume.
    pub fn project_to_pixel(&self, point_m: Vec3, width_px: u32, height_px: u32) -> Option<Vec2> {
        let (w, h) = (width_px as f32, height_px as f32);
        let clip = self.clip_from_world(w / h) * point_m.extend(1.0);
        if clip.w <= 0.0 {
            return None;
        }
        let ndc = clip.truncate() / clip.w;
        if ndc.x.abs() > 1.0 || ndc.y.abs() > 1.0 || !(0.0..=1.0).contains(&ndc.z) {
            return None;
        }
        Some(Vec2::new((ndc.x + 1.0) * 0.5 * w, (1.0 - ndc.y) * 0.5 * h))
    }

    /// Rotate the eye around the target.
    pub fn orbit(&mut self, delta_yaw_rad: f32, delta_pitch_rad: f32) {
        self.yaw_rad += delta_yaw_rad;
        self.pitch_rad = (self.pitch_rad + delta_pitch_rad).clamp(-MAX_PITCH_RAD, MAX_PITCH_RAD);
    }

    /// Move the target in the view plane by a drag of `(dx_px, dy_px)` in a viewport
    /// `height_px` tall, so the point under the cursor stays under it at the target's depth.
    pub fn pan(&mut self, dx_px: f32, dy_px: f32, height_px: f32) {
        let metres_per_px =
            2.0 * self.distance_m * (self.fov_y_rad * 0.5).tan() / height_px.max(1.0);
        let forward = (self.target_m - self.eye_m()).normalize_or_zero();
        let right = forward.cross(Vec3::Z).normalize_or_zero();
        let up = right.cross(forward);
        self.target_m += (-dx_px * right + dy_px * up) * metres_per_px;
    }

    /// Multiply the distance by `factor` (< 1 zooms in).
    pub fn zoom(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.distance_m = (self.distance_m * factor).clamp(0.05, 1e4);
        }
    }
}

/// Everything one frame draws.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderScene {
    /// The camera.
    pub camera: OrbitCamera,
    /// Clear colour.
    pub background: Rgba,
    /// The ground plane, if any.
    pub ground: Option<GroundGrid>,
    /// Lit shapes (bodies, markers).
    pub shapes: Vec<ShapeInstance>,
    /// Unlit lines (paths, arrows), drawn on top of the shapes.
    pub lines: Vec<LineSegment>,
    /// Direction *towards* the light in the world frame (normalised when drawn).
    pub light_dir_world: Vec3,
}

impl Default for RenderScene {
    fn default() -> Self {
        Self {
            camera: OrbitCamera::default(),
            background: Rgba::from_srgb8(24, 26, 32),
            ground: Some(GroundGrid::default()),
            shapes: Vec::new(),
            lines: Vec::new(),
            light_dir_world: Vec3::new(0.4, 0.3, 1.0),
        }
    }
}

impl RenderScene {
    /// Add a shape.
    pub fn push_shape(&mut self, shape: Shape, world_from_shape: Pose, color: Rgba) {
        self.shapes.push(ShapeInstance {
            shape,
            world_from_shape,
            color,
        });
    }

    /// Add a line segment.
    pub fn push_line(&mut self, start_m: Vec3, end_m: Vec3, color: Rgba) {
        self.lines.push(LineSegment {
            start_m,
            end_m,
            color,
        });
    }

    /// Add a polyline through `points_m`.
    pub fn push_polyline(&mut self, points_m: &[Vec3], color: Rgba) {
        for pair in points_m.windows(2) {
            if let [a, b] = pair {
                self.push_line(*a, *b, color);
            }
        }
    }

    /// Add an arrow from `start_m` to `end_m` with a four-line head 20 % of its length.
    pub fn push_arrow(&mut self, start_m: Vec3, end_m: Vec3, color: Rgba) {
        let shaft = end_m - start_m;
        let length_m = shaft.length();
        if !(length_m > 1e-6) {
            return;
        }
        self.push_line(start_m, end_m, color);
        let dir = shaft / length_m;
        let side = dir.any_orthonormal_vector();
        let side2 = dir.cross(side);
        let head_m = 0.2 * length_m;
        let back = end_m - dir * head_m;
        for s in [side, -side, side2, -side2] {
            self.push_line(end_m, back + s * (0.4 * head_m), color);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand-derived: yaw 0, pitch 0 puts the eye on +x looking down −x, so screen-right is +y
    /// and screen-up is +z. With a 90° field of view and aspect 1, a point at depth d and
    /// offset (y, z) lands at ndc (y / d, z / d).
    #[test]
    fn projection_matches_hand_computed_pixels() {
        let cam = OrbitCamera {
            target_m: Vec3::ZERO,
            yaw_rad: 0.0,
            pitch_rad: 0.0,
            distance_m: 2.0,
            fov_y_rad: std::f32::consts::FRAC_PI_2,
            near_m: 0.1,
            far_m: 100.0,
        };
        assert!((cam.eye_m() - Vec3::new(2.0, 0.0, 0.0)).length() < 1e-6);
        let px = cam
            .project_to_pixel(Vec3::new(0.0, 1.0, 0.5), 200, 200)
            .expect("in view");
        assert!((px - Vec2::new(150.0, 75.0)).length() < 1e-3, "{px}");
        let centre = cam.project_to_pixel(Vec3::ZERO, 320, 200).expect("in view");
        assert!((centre - Vec2::new(160.0, 100.0)).length() < 1e-3);
        // Behind the eye: not visible.
        assert!(
            cam.project_to_pixel(Vec3::new(3.0, 0.0, 0.0), 200, 200)
                .is_none()
        );
    }

    #[test]
    fn pan_keeps_distance_and_moves_target_sideways() {
        let mut cam = OrbitCamera {
            yaw_rad: 0.0,
            pitch_rad: 0.0,
            target_m: Vec3::ZERO,
            ..OrbitCamera::default()
        };
        let d = cam.distance_m;
        cam.pan(-100.0, 0.0, 400.0);
        // Dragging left by 100 px moves the target +right (+y from this view) by
        // 100 * 2 d tan(fov/2) / 400.
        let expected = 100.0 * 2.0 * d * (cam.fov_y_rad * 0.5).tan() / 400.0;
        assert!(
            (cam.target_m - Vec3::new(0.0, expected, 0.0)).length() < 1e-5,
            "{}",
            cam.target_m
        );
        assert_eq!(cam.distance_m, d);
        cam.orbit(0.0, 10.0);
        assert_eq!(cam.pitch_rad, MAX_PITCH_RAD);
    }

    #[test]
    fn srgb_round_trip() {
        for v in [0u8, 1, 10, 57, 128, 200, 255] {
            assert_eq!(Rgba::from_srgb8(v, v, v).to_srgb8(), [v, v, v]);
        }
    }
}
