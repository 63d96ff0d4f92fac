//! The 3D viewport: draws the session frame through [`crate::render::Renderer`] into a texture
//! shown as an egui image. With eframe's wgpu device the texture stays on the GPU (registered
//! as a native egui texture); without one (kittest, glow) a headless renderer reads it back.

use eframe::egui;
use std::sync::Arc;

use eframe::epaint::mutex::RwLock;
use std::time::Instant;

use eframe::egui_wgpu;
use egui::{Color32, Pos2, Rect, Sense, Vec2};
use glam::Vec3;

use crate::render::{
    OrbitCamera, RenderError, Renderer, ViewOptions, draw_offset_m, scene_from_frame,
};
use crate::session::{Frame, SessionCommand};

enum Backend {
    Native {
        renderer: Renderer,
        egui: Arc<RwLock<egui_wgpu::Renderer>>,
        texture: Option<(egui::TextureId, u64)>,
    },
    Cpu {
        renderer: Renderer,
        texture: Option<egui::TextureHandle>,
    },
    Unavailable(String),
}

/// Newton-seconds of push per point of ctrl-drag.
pub const PUSH_N_S_PER_POINT: f32 = 0.2;
/// Largest push a drag applies.
pub const MAX_PUSH_N_S: f32 = 100.0;

/// The viewport state: camera, view options, renderer and the push being dragged.
pub struct Viewport {
    /// The orbit camera (left-drag orbits, right- or shift-drag pans, scroll zooms).
    pub camera: OrbitCamera,
    /// Layout and overlays.
    pub options: ViewOptions,
    backend: Option<Backend>,
    push_drag: Option<(u32, Pos2)>,
    /// Seconds the last render took (CPU side, including submit).
    pub last_render_secs: f64,
    /// Size in pixels of the last render.
    pub last_size_px: [u32; 2],
    /// What the shown texture was drawn from: session state, camera, options, size. While
    /// nothing changes (paused, camera still) the texture is reused instead of re-rendered.
    drawn_from: Option<(DrawKey, egui::TextureId)>,
    /// Renders skipped because nothing had changed.
    pub reused_frames: u64,
}

/// Everything that changes what the viewport shows between steps is an event, so
/// `(step, event_count)` identifies the session state.
type DrawKey = ((u64, usize), OrbitCamera, ViewOptions, u32, u32);

impl std::fmt::Debug for Viewport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Viewport")
            .field("camera", &self.camera)
            .field("options", &self.options)
            .finish_non_exhaustive()
    }
}

impl Default for Viewport {
    fn default() -> Self {
        Self {
            camera: OrbitCamera::default(),
            options: ViewOptions::default(),
            backend: None,
            push_drag: None,
            last_render_secs: 0.0,
            last_size_px: [0, 0],
            drawn_from: None,
            reused_frames: 0,
        }
    }
}

fn init_backend(render_state: Option<&egui_wgpu::RenderState>) -> Backend {
    if let Some(rs) = render_state {
        let renderer = Renderer::from_device(rs.device.clone(), rs.queue.clone(), &rs.adapter);
        return Backend::Native {
            renderer,
            egui: Arc::clone(&rs.renderer),
            texture: None,
        };
    }
    match Renderer::headless() {
        Ok(renderer) => Backend::Cpu {
            renderer,
            texture: None,
        },
        Err(e) => Backend::Unavailable(e.to_string()),
    }
}

impl Viewport {
    /// The adapter the viewport renders with, once it has drawn.
    pub fn adapter(&self) -> Option<&str> {
        match &self.backend {
            Some(Backend::Native { renderer, .. } | Backend::Cpu { renderer, .. }) => {
                Some(renderer.adapter_summary())
            }
            _ => None,
        }
    }

    /// Draw the viewport into all of `ui`'s remaining space.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        frame: &Frame,
        render_state: Option<&egui_wgpu::RenderState>,
        commands: &mut Vec<SessionCommand>,
    ) {
        let size = ui.available_size().max(Vec2::splat(16.0));
        let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
        let ppp = ui.ctx().pixels_per_point();
        let w_px = ((rect.width() * ppp).round() as u32).max(1);
        let h_px = ((rect.height() * ppp).round() as u32).max(1);

        let ctrl = ui.input(|i| i.modifiers.command || i.modifiers.ctrl);
        let shift = ui.input(|i| i.modifiers.shift);
        if response.drag_started_by(egui::PointerButton::Primary) && ctrl {
            if let Some(pos) = response.interact_pointer_pos() {
                self.push_drag = self.pick_env(frame, rect, pos).map(|env| (env, pos));
            }
        }
        if let Some((env, start)) = self.push_drag {
            if let Some(now) = ui.input(|i| i.pointer.interact_pos()) {
                ui.painter().line_segment(
                    [start, now],
                    egui::Stroke::new(2.0, Color32::from_rgb(255, 120, 40)),
                );
            }
            if response.drag_stopped() {
                if let Some(end) = response
                    .interact_pointer_pos()
                    .or_else(|| ui.input(|i| i.pointer.latest_pos()))
                {
                    let impulse = self.drag_to_impulse(end - start);
                    if impulse.length() > 0.5 {
                        commands.push(SessionCommand::Push {
                            env,
                            impulse_n_s: impulse,
                        });
                    }
                }
                self.push_drag = None;
            }
        } else if response.dragged_by(egui::PointerButton::Secondary)
            || (response.dragged_by(egui::PointerButton::Primary) && shift)
        {
            let d = response.drag_delta();
            self.options.follow = false;
            self.camera.pan(d.x, d.y, rect.height());
        } else if response.dragged_by(egui::PointerButton::Primary) {
            let d = response.drag_delta();
            self.camera.orbit(-d.x * 0.008, d.y * 0.008);
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.camera.zoom((-scroll * 0.002).exp());
            }
        }

        let scene = scene_from_frame(frame, &self.camera, &self.options);
        if self.options.follow {
            self.camera.target_m = scene.camera.target_m;
        }
        let key: DrawKey = (
            (frame.step, frame.event_count),
            self.camera,
            self.options,
            w_px,
            h_px,
        );
        let reusable = self.drawn_from.filter(|(k, _)| *k == key).map(|(_, id)| id);
        let drawn = if let Some(id) = reusable {
            self.reused_frames += 1;
            Some(id)
        } else {
            let backend = self
                .backend
                .get_or_insert_with(|| init_backend(render_state));
            let started = Instant::now();
            let drawn = match draw(backend, ui.ctx(), &scene, w_px, h_px) {
                Ok(id) => Some(id),
                Err(e) => {
                    ui.painter().text(
                        rect.center(),
                        egui::Align2::CENTER_CENTER,
                        e,
                        egui::FontId::proportional(14.0),
                        Color32::LIGHT_RED,
                    );
                    None
                }
            };
            self.last_render_secs = started.elapsed().as_secs_f64();
            self.drawn_from = drawn.map(|id| (key, id));
            drawn
        };
        self.last_size_px = [w_px, h_px];
        if let Some(id) = drawn {
            let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
            ui.painter().image(id, rect, uv, Color32::WHITE);
        }
        let info = format!(
            "{} envs | {}x{} px | {:.1} ms{}",
            frame.num_envs,
            w_px,
            h_px,
            self.last_render_secs * 1e3,
            if self.options.follow {
                " | following"
            } else {
                ""
            }
        );
        ui.painter().text(
            rect.left_top() + Vec2::new(6.0, 4.0),
            egui::Align2::LEFT_TOP,
            info,
            egui::FontId::monospace(11.0),
            Color32::from_gray(200),
        );
        response.on_hover_text_at_pointer(
            "drag: orbit, right/shift-drag: pan, scroll: zoom, ctrl-drag a robot: push",
        );
    }

    /// The env whose pelvis projects nearest to `pos` (within 80 points).
    fn pick_env(&self, frame: &Frame, rect: Rect, pos: Pos2) -> Option<u32> {
        let pelvis = frame
            .bodies
            .iter()
            .position(|b| b.name == "pelvis")
            .unwrap_or(0);
        let envs: Vec<u32> = if self.options.all_envs {
            (0..frame.num_envs).collect()
        } else {
            vec![frame.selected_env]
        };
        let mut best: Option<(u32, f32)> = None;
        for env in envs {
            let Some(p) = frame.env_poses(env).get(pelvis) else {
                continue;
            };
            let world = p.translation_m + draw_offset_m(frame, env, &self.options);
            let w = rect.width().max(1.0) as u32;
            let h = rect.height().max(1.0) as u32;
            let Some(px) = self.camera.project_to_pixel(world, w, h) else {
                continue;
            };
            let d = (rect.min + Vec2::new(px.x, px.y)).distance(pos);
            if d < 80.0 && best.is_none_or(|(_, bd)| d < bd) {
                best = Some((env, d));
            }
        }
        best.map(|(env, _)| env)
    }

    /// A screen drag as a horizontal impulse: right on screen = camera right, up = away.
    pub fn drag_to_impulse(&self, drag: Vec2) -> Vec3 {
        let forward = self.camera.target_m - self.camera.eye_m();
        let forward = Vec3::new(forward.x, forward.y, 0.0).normalize_or_zero();
        let right = forward.cross(Vec3::Z);
        let impulse = (right * drag.x - forward * drag.y) * PUSH_N_S_PER_POINT;
        impulse.clamp_length_max(MAX_PUSH_N_S)
    }
}

fn draw(
    backend: &mut Backend,
    ctx: &egui::Context,
    scene: &crate::render::RenderScene,
    w: u32,
    h: u32,
) -> Result<egui::TextureId, String> {
    match backend {
        Backend::Native {
            renderer,
            egui,
            texture,
        } => {
            renderer
                .render(scene, w, h)
                .map_err(|e: RenderError| e.to_string())?;
            let generation = renderer.target_generation();
            let view = renderer.target_view().ok_or("render: no target")?;
            let mut egui_renderer = egui.write();
            let id = match *texture {
                Some((id, g)) if g == generation => id,
                Some((id, _)) => {
                    egui_renderer.update_egui_texture_from_wgpu_texture(
                        renderer.device(),
                        view,
                        wgpu::FilterMode::Linear,
                        id,
                    );
                    id
                }
                None => egui_renderer.register_native_texture(
                    renderer.device(),
                    view,
                    wgpu::FilterMode::Linear,
                ),
            };
            *texture = Some((id, generation));
            Ok(id)
        }
        Backend::Cpu { renderer, texture } => {
            let image = renderer
                .render_to_image(scene, w, h)
                .map_err(|e| e.to_string())?;
            let color =
                egui::ColorImage::from_rgba_unmultiplied([w as usize, h as usize], image.as_raw());
            match texture {
                Some(t) => t.set(color, egui::TextureOptions::LINEAR),
                None => {
                    *texture =
                        Some(ctx.load_texture("viewport", color, egui::TextureOptions::LINEAR))
                }
            }
            texture
                .as_ref()
                .map(egui::TextureHandle::id)
                .ok_or_else(|| "no texture".to_owned())
        }
        Backend::Unavailable(reason) => Err(format!("3D viewport unavailable: {reason}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Camera on +x looking at the origin: screen-right is world +y and screen-up (a drag with
    /// negative y) pushes away from the camera, along −x.
    #[test]
    fn drags_map_to_horizontal_impulses_in_the_view() {
        let mut v = Viewport::default();
        v.camera = OrbitCamera {
            target_m: Vec3::ZERO,
            yaw_rad: 0.0,
            pitch_rad: 0.4,
            ..OrbitCamera::default()
        };
        let right = v.drag_to_impulse(Vec2::new(10.0, 0.0));
        assert!(
            (right - Vec3::new(0.0, 10.0 * PUSH_N_S_PER_POINT, 0.0)).length() < 1e-5,
            "{right}"
        );
        let away = v.drag_to_impulse(Vec2::new(0.0, -10.0));
        assert!(
            (away - Vec3::new(-10.0 * PUSH_N_S_PER_POINT, 0.0, 0.0)).length() < 1e-5,
            "{away}"
        );
        let huge = v.drag_to_impulse(Vec2::new(1e6, 0.0));
        assert!((huge.length() - MAX_PUSH_N_S).abs() < 1e-3);
    }
}
