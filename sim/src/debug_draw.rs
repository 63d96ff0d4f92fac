//! Debug drawing without a renderer: scenes emit primitives through [`DebugDraw`]; the app draws
//! them and the recorder stores them. Every method has a no-op default.

use serde::{Deserialize, Serialize};

use crate::math::Pose3;
use crate::sensors::Sensors;

/// Linear RGBA colour in [0, 1].
pub type Rgba = [f32; 4];

/// A sink for debug primitives; positions are world frame, metres.
pub trait DebugDraw {
    /// A line segment.
    fn line(&mut self, _from_world_m: [f32; 3], _to_world_m: [f32; 3], _color: Rgba) {}
    /// An arrow from `from` to `to`.
    fn arrow(&mut self, _from_world_m: [f32; 3], _to_world_m: [f32; 3], _color: Rgba) {}
    /// A sphere.
    fn sphere(&mut self, _center_world_m: [f32; 3], _radius_m: f32, _color: Rgba) {}
    /// An oriented box.
    fn cuboid(&mut self, _world_from_box: Pose3, _half_extents_m: [f32; 3], _color: Rgba) {}
    /// A text label anchored at a world point.
    fn text(&mut self, _anchor_world_m: [f32; 3], _text: &str, _color: Rgba) {}
}

/// The sink that draws nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoDebugDraw;

impl DebugDraw for NoDebugDraw {}

/// One recorded primitive.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum DebugPrimitive {
    /// See [`DebugDraw::line`].
    Line {
        /// Start, m.
        from_world_m: [f32; 3],
        /// End, m.
        to_world_m: [f32; 3],
        /// Colour.
        color: Rgba,
    },
    /// See [`DebugDraw::arrow`].
    Arrow {
        /// Tail, m.
        from_world_m: [f32; 3],
        /// Tip, m.
        to_world_m: [f32; 3],
        /// Colour.
        color: Rgba,
    },
    /// See [`DebugDraw::sphere`].
    Sphere {
        /// Centre, m.
        center_world_m: [f32; 3],
        /// Radius, m.
        radius_m: f32,
        /// Colour.
        color: Rgba,
    },
    /// See [`DebugDraw::cuboid`].
    Cuboid {
        /// Box pose.
        world_from_box: Pose3,
        /// Half extents, m.
        half_extents_m: [f32; 3],
        /// Colour.
        color: Rgba,
    },
    /// See [`DebugDraw::text`].
    Text {
        /// Anchor, m.
        anchor_world_m: [f32; 3],
        /// Label.
        text: String,
        /// Colour.
        color: Rgba,
    },
}

/// A sink that keeps every primitive (for recorders and tests).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DebugRecorder {
    /// Primitives in emission order.
    pub primitives: Vec<DebugPrimitive>,
}

impl DebugDraw for DebugRecorder {
    fn line(&mut self, from_world_m: [f32; 3], to_world_m: [f32; 3], color: Rgba) {
        self.primitives.push(DebugPrimitive::Line {
            from_world_m,
            to_world_m,
            color,
        });
    }
    fn arrow(&mut self, from_world_m: [f32; 3], to_world_m: [f32; 3], color: Rgba) {
        self.primitives.push(DebugPrimitive::Arrow {
            from_world_m,
            to_world_m,
            color,
        });
    }
    fn sphere(&mut self, center_world_m: [f32; 3], radius_m: f32, color: Rgba) {
        self.primitives.push(DebugPrimitive::Sphere {
            center_world_m,
            radius_m,
            color,
        });
    }
    fn cuboid(&mut self, world_from_box: Pose3, half_extents_m: [f32; 3], color: Rgba) {
        self.primitives.push(DebugPrimitive::Cuboid {
            world_from_box,
            half_extents_m,
            color,
        });
    }
    fn text(&mut self, anchor_world_m: [f32; 3], text: &str, color: Rgba) {
        self.primitives.push(DebugPrimitive::Text {
            anchor_world_m,
            text: text.to_string(),
            color,
        });
    }
}

/// Colour of contact-force arrows.
pub const CONTACT_FORCE_COLOR: Rgba = [1.0, 0.35, 0.1, 1.0];
/// Colour of the CoM marker and its ground projection.
pub const COM_COLOR: Rgba = [0.1, 0.6, 1.0, 1.0];

/// Draws what the sim knows about one env: a contact-force arrow at each foot in contact
/// (`newtons_to_m` metres per newton), the CoM as a sphere and its vertical projection line.
pub fn draw_sensors(sensors: &Sensors, newtons_to_m: f32, draw: &mut dyn DebugDraw) {
    for foot in &sensors.feet {
        if foot.in_contact {
            let p = foot.pos_world_m;
            let f = foot.contact_force_world_n;
            let tip = [
                p[0] + f[0] * newtons_to_m,
                p[1] + f[1] * newtons_to_m,
                p[2] + f[2] * newtons_to_m,
            ];
            draw.arrow(p, tip, CONTACT_FORCE_COLOR);
        }
    }
    let c = sensors.com_world_m;
    draw.sphere(c, 0.03, COM_COLOR);
    draw.line(c, [c[0], c[1], 0.0], COM_COLOR);
}
