//! Off-screen and on-screen wgpu renderer of primitive scenes.
//!
//! [`RenderScene`] is the input (shapes with world poses and colours, line lists, a ground grid,
//! an [`OrbitCamera`]); [`Renderer`] draws it into an off-screen texture, which the GUI shows as
//! an egui image and the CLI reads back and writes as PNG.

pub mod frame_scene;
mod gpu;
pub mod mesh;
pub mod offline;
mod scene;

pub use frame_scene::{
    ViewOptions, draw_offset_m, env_offset_m, overview_camera, scene_from_frame,
};
pub use gpu::{COLOR_FORMAT, DrawStats, Renderer, write_png};
pub use scene::{
    GroundGrid, LineSegment, MAX_PITCH_RAD, OrbitCamera, Pose, RenderScene, Rgba, Shape,
    ShapeInstance,
};

/// Why rendering failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No wgpu adapter: on a machine without a GPU install lavapipe (`mesa-vulkan-drivers`).
    #[error(
        "render: no wgpu adapter found ({0}); install mesa-vulkan-drivers (lavapipe) or set WGPU_BACKEND=gl"
    )]
    NoAdapter(String),
    /// The adapter refused to create a device.
    #[error("render: could not create a wgpu device: {0}")]
    NoDevice(String),
    /// The requested target size is zero or above the device limit.
    #[error(
        "render: target size {width_px}x{height_px} px is invalid (expected 1..={max_px} per side)"
    )]
    BadSize {
        /// Requested width.
        width_px: u32,
        /// Requested height.
        height_px: u32,
        /// Device limit per side.
        max_px: u32,
    },
    /// Read-back was asked for before anything was rendered.
    #[error("render: no target yet (call render first)")]
    NoTarget,
    /// Mapping the read-back buffer failed.
    #[error("render: read-back failed: {0}")]
    ReadBack(String),
    /// Writing a PNG failed.
    #[error("render: could not write PNG {path}: {reason}")]
    WritePng {
        /// The file.
        path: String,
        /// The encoder's or file system's message.
        reason: String,
    },
}
