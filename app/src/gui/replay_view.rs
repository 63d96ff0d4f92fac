//! `mpcrl gui --replay run.mcap`: the workbench over a recording instead of a live session.
//!
//! [`ReplayApp`] reuses the live viewport ([`Viewport`]), the landmark inspector and the solver
//! panel (they take the same [`Frame`], built by [`Replay::frame_at`]), adds a timeline
//! (slider over the recorded steps, play/pause, step back/forward, the recording's events as
//! ticks and as a clickable list) and reward-term curves over the whole recording with a cursor
//! at the shown step. Shortcuts come from the same [`Command`] table as the live workbench;
//! commands that change a running sim (push, command velocity) do nothing in a replay.

use std::sync::Arc;
use std::time::Instant;

use eframe::egui;
use eframe::egui_wgpu;
use egui::{Color32, RichText};
use egui_plot::{Legend, Line, Plot, VLine};

use super::{Command, InspectorPanel, SolverPanel, View, Viewport};
use crate::replay::{Replay, ReplayError, ReplayEventKind};
use crate::session::{Frame, SessionCommand};

/// Playback speeds offered by `[` / `]` (recorded seconds per wall second), as the live session.
pub const REPLAY_SPEEDS: [f32; 9] = [
    1.0 / 32.0,
    1.0 / 16.0,
    1.0 / 8.0,
    0.25,
    0.5,
    1.0,
    2.0,
    4.0,
    8.0,
];

/// Most points per curve in the reward plot (longer recordings are subsampled evenly).
pub const REPLAY_CURVE_POINTS: usize = 2000;

/// The replay workbench.
#[derive(Debug)]
pub struct ReplayApp {
    /// The indexed recording.
    pub replay: Arc<Replay>,
    /// Index of the shown step in [`Replay::steps`].
    pub index: usize,
    /// Selected env.
    pub selected_env: u32,
    /// Playing (advancing at `speed` × recorded time) or paused.
    pub playing: bool,
    /// Playback speed (recorded seconds per wall second).
    pub speed: f32,
    /// The frame of the shown step.
    pub frame: Arc<Frame>,
    /// The 3D viewport (the live one).
    pub viewport: Viewport,
    /// Landmark inspector (the live one).
    pub inspector: InspectorPanel,
    /// Solver status (the live one).
    pub solver: SolverPanel,
    /// Whether the help overlay is open.
    pub show_help: bool,
    /// Draw the 3D viewport (off in UI tests that only drive panels).
    pub show_viewport: bool,
    /// Close after this many seconds (smoke tests).
    pub quit_after_secs: Option<f64>,
    /// Last error (e.g. a frame that could not be built), shown in the menu bar.
    pub last_error: Option<String>,
    /// Weighted reward term curves, mean over envs: `[term] -> [(t, v)]`.
    curves: Vec<Vec<[f64; 2]>>,
    /// Landmark reward curves of one env over the recording: `(env, [landmark] -> [(t, r)])`.
    landmark_curves: Option<(u32, Vec<Vec<[f64; 2]>>)>,
    shown: Option<(usize, u32)>,
    play_debt_secs: f64,
    last_tick: Option<Instant>,
    started: Instant,
}

fn term_curves(replay: &Replay) -> Vec<Vec<[f64; 2]>> {
    let n_terms = replay.term_names().len();
    let steps = replay.steps();
    let stride = steps.len().div_ceil(REPLAY_CURVE_POINTS).max(1);
    let mut out = vec![Vec::new(); n_terms];
    for s in steps.iter().step_by(stride) {
        if s.term_raw.is_empty() {
            continue;
        }
        let envs = s.term_raw.len() / n_terms.max(1);
        let t = s.log_time_ns as f64 * 1e-9;
        for (term, curve) in out.iter_mut().enumerate() {
            let w = f64::from(s.term_weights.get(term).copied().unwrap_or(0.0));
            let sum: f64 = (0..envs)
                .map(|e| f64::from(s.term_raw.get(e * n_terms + term).copied().unwrap_or(0.0)))
                .sum();
            curve.push([t, w * sum / envs.max(1) as f64]);
        }
    }
    out
}

fn landmark_curves(replay: &Replay, env: u32) -> Vec<Vec<[f64; 2]>> {
    let steps = replay.steps();
    let stride = steps.len().div_ceil(REPLAY_CURVE_POINTS).max(1);
    let mut out: Vec<Vec<[f64; 2]>> = Vec::new();
    for (index, s) in steps.iter().enumerate().step_by(stride) {
        let t = s.log_time_ns as f64 * 1e-9;
        let rewards = replay.landmark_rewards_of(index, env);
        if out.len() < rewards.len() {
            out.resize(rewards.len(), Vec::new());
        }
        for (curve, r) in out.iter_mut().zip(rewards) {
            curve.push([t, f64::from(r)]);
        }
    }
    out
}

impl ReplayApp {
    /// A replay window over an opened recording, at its first step.
    pub fn new(replay: Replay) -> Result<Self, ReplayError> {
        let replay = Arc::new(replay);
        let frame = Arc::new(replay.frame_at(0, 0)?);
        let mut viewport = Viewport::default();
        viewport.camera =
            crate::render::overview_camera(frame.num_envs, viewport.options.env_spacing_m);
        Ok(Self {
            curves: term_curves(&replay),
            landmark_curves: None,
            replay,
            index: 0,
            selected_env: 0,
            playing: false,
            speed: 1.0,
            frame,
            viewport,
            inspector: InspectorPanel::default(),
            solver: SolverPanel,
            show_help: false,
            show_viewport: true,
            quit_after_secs: None,
            last_error: None,
            shown: Some((0, 0)),
            play_debt_secs: 0.0,
            last_tick: None,
            started: Instant::now(),
        })
    }

    /// Opens `path` and makes a replay window.
    pub fn open(path: impl AsRef<std::path::Path>) -> Result<Self, ReplayError> {
        Self::new(Replay::open(path)?)
    }

    fn last_index(&self) -> usize {
        self.replay.len().saturating_sub(1)
    }

    /// Show the step at `index` (clamped to the recording).
    pub fn seek(&mut self, index: usize) {
        self.index = index.min(self.last_index());
        self.play_debt_secs = 0.0;
    }

    fn speed_step(&mut self, up: bool) {
        let i = REPLAY_SPEEDS
            .iter()
            .position(|s| *s >= self.speed)
            .unwrap_or(REPLAY_SPEEDS.len() - 1);
        let j = if up {
            (i + 1).min(REPLAY_SPEEDS.len() - 1)
        } else {
            i.saturating_sub(1)
        };
        self.speed = REPLAY_SPEEDS.get(j).copied().unwrap_or(1.0);
    }

    fn select_env(&mut self, env: u32) {
        self.selected_env = env.min(self.replay.num_envs().saturating_sub(1));
    }

    /// Run a workbench command (the live table; push and command velocity do nothing here).
    pub fn execute(&mut self, command: Command) {
        let n = self.replay.num_envs().max(1);
        match command {
            Command::TogglePause => {
                if !self.playing && self.index >= self.last_index() {
                    self.seek(0);
                }
                self.playing = !self.playing;
            }
            Command::StepOnce => {
                self.playing = false;
                self.seek(self.index + 1);
            }
            Command::SpeedDown => self.speed_step(false),
            Command::SpeedUp => self.speed_step(true),
            Command::Reset => {
                self.playing = false;
                self.seek(0);
            }
            Command::NextEnv => self.select_env((self.selected_env + 1) % n),
            Command::PrevEnv => self.select_env((self.selected_env + n - 1) % n),
            Command::ToggleFollow => {
                self.viewport.options.follow = !self.viewport.options.follow;
            }
            Command::ToggleAllEnvs => {
                self.viewport.options.all_envs = !self.viewport.options.all_envs;
            }
            Command::ToggleOverlays => {
                self.viewport.options.overlays = !self.viewport.options.overlays;
            }
            Command::ToggleHelp => self.show_help = !self.show_help,
            Command::Push
            | Command::CommandForward
            | Command::CommandBackward
            | Command::CommandLeft
            | Command::CommandRight
            | Command::CommandYawLeft
            | Command::CommandYawRight
            | Command::CommandStop => {}
        }
    }

    fn apply(&mut self, command: SessionCommand) {
        match command {
            SessionCommand::SelectEnv(e) => self.select_env(e),
            SessionCommand::NextEnv => self.execute(Command::NextEnv),
            SessionCommand::PrevEnv => self.execute(Command::PrevEnv),
            SessionCommand::StepOnce => self.execute(Command::StepOnce),
            SessionCommand::TogglePause => self.execute(Command::TogglePause),
            SessionCommand::SetPaused(p) => self.playing = !p,
            _ => {}
        }
    }

    fn handle_shortcuts(&mut self, ctx: &egui::Context) {
        for c in super::commands::pressed_commands(ctx) {
            self.execute(c);
        }
    }

    /// Advance playback by the wall time since the last UI frame.
    fn advance(&mut self) {
        let now = Instant::now();
        let dt = self
            .last_tick
            .map_or(0.0, |t| now.duration_since(t).as_secs_f64());
        self.last_tick = Some(now);
        self.advance_by(dt);
    }

    /// While playing, advance by `wall_secs` of wall time × `speed` of recorded time (to the
    /// last held step at or before it; the remainder carries over). Stops at the end.
    pub fn advance_by(&mut self, wall_secs: f64) {
        if !self.playing {
            return;
        }
        self.play_debt_secs += wall_secs.max(0.0) * f64::from(self.speed);
        // Advance by recorded time, so a replay holding every k-th step plays at the same pace.
        let steps = self.replay.steps();
        let now_ns = steps.get(self.index).map_or(0, |s| s.log_time_ns);
        let target_ns = now_ns.saturating_add((self.play_debt_secs * 1e9) as u64);
        let next = steps
            .partition_point(|s| s.log_time_ns <= target_ns)
            .saturating_sub(1)
            .max(self.index);
        if next > self.index {
            let reached_ns = steps.get(next).map_or(now_ns, |s| s.log_time_ns);
            self.play_debt_secs -= reached_ns.saturating_sub(now_ns) as f64 * 1e-9;
            self.index = next.min(self.last_index());
        }
        if self.index >= self.last_index() {
            self.playing = false;
        }
    }

    fn refresh_frame(&mut self) {
        if self.shown == Some((self.index, self.selected_env)) {
            return;
        }
        match self.replay.frame_at(self.index, self.selected_env) {
            Ok(f) => {
                self.frame = Arc::new(f);
                self.shown = Some((self.index, self.selected_env));
            }
            Err(e) => self.last_error = Some(e.to_string()),
        }
    }

    fn menu_bar(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("View", |ui| {
                for c in [
                    Command::ToggleFollow,
                    Command::ToggleAllEnvs,
                    Command::ToggleOverlays,
                    Command::ToggleHelp,
                ] {
                    let b = egui::Button::new(c.label()).shortcut_text(c.shortcut_text());
                    if ui.add(b).on_hover_text(c.tooltip()).clicked() {
                        self.execute(c);
                        ui.close();
                    }
                }
            });
            ui.separator();
            ui.label(
                RichText::new("REPLAY")
                    .strong()
                    .color(Color32::from_rgb(120, 170, 255)),
            );
            ui.label(format!("{}", self.replay.path().display()));
            ui.label(format!(
                "env {}/{}  {}",
                self.frame.selected_env, self.frame.num_envs, self.frame.env_name
            ));
            if !self.replay.warnings().is_empty() {
                ui.label(RichText::new("degraded").color(Color32::from_rgb(230, 180, 60)))
                    .on_hover_text(self.replay.warnings().join("\n"));
            }
            if let Some(e) = &self.last_error {
                ui.label(RichText::new(e).color(Color32::from_rgb(230, 80, 80)));
            }
        });
    }

    fn timeline(&mut self, ui: &mut egui::Ui) {
        let last = self.last_index();
        ui.horizontal(|ui| {
            if ui
                .button(if self.playing { "Pause" } else { "Play" })
                .on_hover_text(Command::TogglePause.tooltip())
                .clicked()
            {
                self.execute(Command::TogglePause);
            }
            if ui
                .button("Back")
                .on_hover_text("one recorded step back")
                .clicked()
            {
                self.playing = false;
                self.seek(self.index.saturating_sub(1));
            }
            if ui
                .button("Step")
                .on_hover_text(Command::StepOnce.tooltip())
                .clicked()
            {
                self.execute(Command::StepOnce);
            }
            ui.label(format!(
                "step {}  t = {:.2} s",
                self.frame.step, self.frame.sim_time_secs
            ));
            ui.label(format!("speed {}x", self.speed));
            ui.label(format!("{} / {} recorded steps", self.index + 1, last + 1));
        });
        let mut index = self.index;
        let width = ui.available_width();
        // Room for the value box and the "timeline" text after the slider.
        ui.spacing_mut().slider_width = (width - 150.0).max(100.0);
        let slider = egui::Slider::new(&mut index, 0..=last)
            .text("timeline")
            .show_value(true);
        let response = ui.add(slider);
        if response.changed() {
            self.playing = false;
            self.seek(index);
        }
        // Event ticks under the slider, at their step's position.
        let rect = response.rect;
        let (tick_rect, _) =
            ui.allocate_exact_size(egui::vec2(rect.width(), 8.0), egui::Sense::hover());
        let steps = self.replay.steps();
        let (first, last_step) = (
            steps.first().map_or(0, |s| s.step),
            steps.last().map_or(1, |s| s.step),
        );
        let span = last_step.saturating_sub(first).max(1) as f32;
        let slider_w = ui.spacing().slider_width.min(tick_rect.width());
        for e in self.replay.events() {
            let x = tick_rect.left() + slider_w * (e.step.saturating_sub(first) as f32 / span);
            ui.painter().line_segment(
                [
                    egui::pos2(x, tick_rect.top()),
                    egui::pos2(x, tick_rect.bottom()),
                ],
                egui::Stroke::new(2.0, event_color(e.kind)),
            );
        }
    }

    fn events_list(&mut self, ui: &mut egui::Ui) {
        ui.heading("Events");
        if self.replay.events().is_empty() {
            ui.label("No events in this recording.");
            return;
        }
        let mut jump = None;
        let events = self.replay.events();
        let row_height = ui.text_style_height(&egui::TextStyle::Body) + 4.0;
        // Only the visible rows are laid out (a training run logs thousands of resets).
        egui::ScrollArea::vertical()
            .max_height(200.0)
            .id_salt("replay_events")
            .show_rows(ui, row_height, events.len(), |ui, rows| {
                for e in events.get(rows).unwrap_or(&[]) {
                    let text = RichText::new(format!("step {:>6}  {}", e.step, e.text))
                        .color(event_color(e.kind));
                    let current = e.step == self.frame.step;
                    if ui.selectable_label(current, text).clicked() {
                        jump = Some(e.step);
                    }
                }
            });
        if let Some(step) = jump {
            self.playing = false;
            let i = self.replay.index_of_step(step);
            self.seek(i);
        }
    }

    fn curves_ui(&mut self, ui: &mut egui::Ui) {
        let env = self.selected_env;
        if self.landmark_curves.as_ref().map(|(e, _)| *e) != Some(env) {
            self.landmark_curves = Some((env, landmark_curves(&self.replay, env)));
        }
        let t_now = self.frame.sim_time_secs;
        let height = ui.available_height().max(80.0);
        ui.columns(2, |cols| {
            if let [left, right] = cols {
                left.horizontal(|ui| {
                    ui.strong("Reward terms");
                    ui.label(
                        RichText::new("weighted, mean over the recorded envs; line = shown step")
                            .small(),
                    );
                });
                Plot::new("replay_reward_curves")
                    .legend(Legend::default())
                    .height(height - 24.0)
                    .show(left, |plot| {
                        for (name, c) in self.replay.term_names().iter().zip(&self.curves) {
                            plot.line(Line::new(format!("{name} (mean)"), c.clone()).width(1.5));
                        }
                        plot.vline(VLine::new("shown step", t_now).color(Color32::WHITE));
                    });
                right.horizontal(|ui| {
                    ui.strong(format!("Landmark rewards, env {env}"));
                    ui.label(RichText::new("over the whole recording").small());
                });
                let curves = self.landmark_curves.as_ref().map(|(_, c)| c.as_slice());
                Plot::new("replay_landmark_curves")
                    .legend(Legend::default())
                    .include_y(0.0)
                    .include_y(1.0)
                    .height(height - 24.0)
                    .show(right, |plot| {
                        for (i, c) in curves.unwrap_or(&[]).iter().enumerate() {
                            plot.line(Line::new(format!("L{i} reward"), c.clone()));
                        }
                        plot.vline(VLine::new("shown step", t_now).color(Color32::WHITE));
                    });
            }
        });
    }

    fn help_overlay(&mut self, ctx: &egui::Context) {
        let mut open = self.show_help;
        egui::Window::new("Keyboard shortcuts")
            .open(&mut open)
            .collapsible(false)
            .show(ctx, |ui| {
                egui::Grid::new("replay_help_grid").striped(true).show(ui, |ui| {
                    super::commands::shortcut_rows(ui);
                });
                ui.label("In a replay, Space plays/pauses, the right arrow steps one recorded step, Backspace rewinds; push and command keys do nothing.");
            });
        self.show_help = open;
    }

    /// One UI frame, given eframe's wgpu state if any.
    pub fn show(&mut self, ui: &mut egui::Ui, render_state: Option<&egui_wgpu::RenderState>) {
        let ctx = ui.ctx().clone();
        self.handle_shortcuts(&ctx);
        self.advance();
        self.refresh_frame();
        let mut commands = Vec::new();
        egui::Panel::top("replay_menu").show(ui, |ui| self.menu_bar(ui));
        egui::Panel::top("replay_timeline").show(ui, |ui| self.timeline(ui));
        let frame = Arc::clone(&self.frame);
        egui::Panel::right("replay_inspector")
            .resizable(true)
            .default_size(320.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical()
                    .id_salt("replay_inspector_scroll")
                    .show(ui, |ui| {
                        self.solver.ui(ui, &frame, &mut commands);
                        ui.separator();
                        self.inspector.ui(ui, &frame, &mut commands);
                        ui.separator();
                        self.events_list(ui);
                        if !self.replay.warnings().is_empty() {
                            ui.separator();
                            ui.heading("Not in this recording");
                            for w in self.replay.warnings() {
                                ui.label(RichText::new(w).small());
                            }
                        }
                    });
            });
        egui::Panel::bottom("replay_curves")
            .resizable(true)
            .default_size(190.0)
            .show(ui, |ui| self.curves_ui(ui));
        egui::CentralPanel::default().show(ui, |ui| {
            if self.show_viewport {
                self.viewport.ui(ui, &frame, render_state, &mut commands);
            } else {
                ui.label("viewport hidden");
            }
        });
        self.help_overlay(&ctx);
        for c in commands {
            self.apply(c);
        }
        if let Some(limit) = self.quit_after_secs
            && self.started.elapsed().as_secs_f64() >= limit
        {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
        if self.playing {
            ctx.request_repaint_after(std::time::Duration::from_secs_f64(1.0 / 30.0));
        } else {
            ctx.request_repaint_after(std::time::Duration::from_millis(100));
        }
    }
}

fn event_color(kind: ReplayEventKind) -> Color32 {
    match kind {
        ReplayEventKind::ParamEdit => Color32::from_rgb(250, 200, 60),
        ReplayEventKind::Push => Color32::from_rgb(255, 120, 40),
        ReplayEventKind::Reset => Color32::from_rgb(150, 150, 160),
        ReplayEventKind::Checkpoint => Color32::from_rgb(90, 200, 110),
        ReplayEventKind::NanDetected => Color32::from_rgb(230, 60, 60),
        ReplayEventKind::Other => Color32::from_rgb(200, 200, 200),
    }
}

impl eframe::App for ReplayApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let rs = frame.wgpu_render_state().cloned();
        self.show(ui, rs.as_ref());
    }
}

/// Why the replay window could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayGuiError {
    /// The recording could not be replayed (names the file).
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// eframe failed (no display, no adapter).
    #[error("gui --replay: eframe failed: {0} (is DISPLAY or WAYLAND_DISPLAY set?)")]
    Eframe(String),
}

/// Open the replay window on `path` (blocks until it closes).
pub fn run_replay_native(
    path: &std::path::Path,
    quit_after_secs: Option<f64>,
) -> Result<(), ReplayGuiError> {
    let mut app = ReplayApp::open(path)?;
    app.quit_after_secs = quit_after_secs;
    for w in app.replay.warnings() {
        tracing::warn!("{w}");
    }
    let native = super::native_options("mpcrl replay");
    eframe::run_native(
        "mpcrl replay",
        native,
        Box::new(move |_cc| Ok(Box::new(app))),
    )
    .map_err(|e| ReplayGuiError::Eframe(e.to_string()))
}
