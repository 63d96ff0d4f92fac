//! egui panels and the eframe app: a thin shell over the session core.
//!
//! [`WorkbenchApp`] shows the 3D viewport, the parameter editor, reward curves, the landmark
//! inspector and solver status; every shortcut, menu entry and the help overlay come from the
//! one [`Command`] table.

use eframe::egui;
mod commands;
mod panels;
pub mod replay_view;
mod viewport;

use std::sync::Arc;
use std::time::Instant;

use eframe::egui_wgpu;
use egui::RichText;
use glam::Vec3;

pub use commands::{Command, Menu};
pub use panels::{
    CURVE_CAPACITY, CurvesPanel, EnvSort, InspectorPanel, ParamsPanel, SolverPanel, View,
};
pub use viewport::{MAX_PUSH_N_S, PUSH_N_S_PER_POINT, Viewport};

use crate::session::{
    Frame, Session, SessionCommand, SessionEnv, SessionError, SessionHandle, build_env,
    build_env_with_policy,
};

/// How `mpcrl gui` starts.
#[derive(Debug, Clone, PartialEq)]
pub struct GuiOptions {
    /// Task name.
    pub task: String,
    /// Env count.
    pub num_envs: u32,
    /// Seed.
    pub seed: u64,
    /// Start running instead of paused.
    pub start_running: bool,
    /// Close after this many seconds (smoke tests).
    pub quit_after_secs: Option<f64>,
    /// Step as fast as possible instead of at `speed × real time` (training-style throughput).
    pub free_run: bool,
    /// Run the session thread without opening a window (the headless baseline for `free_run`).
    pub no_window: bool,
    /// Redraw rate while running (default [`DEFAULT_MAX_FPS`]).
    pub max_fps: f64,
    /// Policy checkpoint driving a learn task (zero actions without it).
    pub checkpoint: Option<std::path::PathBuf>,
    /// Close the window (or end the window-less run) when a training session's run ends.
    pub exit_when_finished: bool,
}

/// What a GUI run did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuiReport {
    /// Control steps the session took.
    pub steps: u64,
    /// Wall time from session start to window close.
    pub wall_secs: f64,
    /// UI frames drawn (0 without a window).
    pub ui_frames: u64,
    /// Seconds spent building the UI and submitting the viewport render, over all frames.
    pub ui_busy_secs: f64,
}

/// Why the GUI could not run.
#[derive(Debug, thiserror::Error)]
pub enum GuiError {
    /// The session could not be built.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// eframe failed (no display, no adapter).
    #[error("gui: eframe failed: {0} (is DISPLAY or WAYLAND_DISPLAY set?)")]
    Eframe(String),
}

/// Where the app's session lives.
pub enum SessionLink {
    /// On the UI thread, stepped once per UI frame (deterministic; kittest tests).
    Inline(Box<Session>),
    /// On its own thread (the real app).
    Threaded(SessionHandle),
}

impl std::fmt::Debug for SessionLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Inline(s) => f.debug_tuple("Inline").field(s).finish(),
            Self::Threaded(h) => f.debug_tuple("Threaded").field(h).finish(),
        }
    }
}

impl SessionLink {
    fn send(&mut self, command: SessionCommand) {
        match self {
            Self::Inline(s) => s.submit(command),
            Self::Threaded(h) => {
                if let Err(e) = h.send(command) {
                    tracing::warn!("{e}");
                }
            }
        }
    }

    /// Inline: one boundary (apply commands, step if running). Threaded: nothing to do.
    fn pump(&mut self) -> Option<Arc<Frame>> {
        match self {
            Self::Inline(s) => {
                s.tick();
                Some(s.shared_frame())
            }
            Self::Threaded(h) => Some(h.latest()),
        }
    }

    /// The inline session (tests).
    pub fn inline(&self) -> Option<&Session> {
        match self {
            Self::Inline(s) => Some(s),
            Self::Threaded(_) => None,
        }
    }
}

/// Velocity command increments of the WASD/QE keys.
pub const COMMAND_STEP_MPS: f32 = 0.1;
/// Yaw-rate increment of Q/E.
pub const COMMAND_STEP_RAD_PER_S: f32 = 0.2;
/// Impulse of the P key, forward in the env's world frame.
pub const KEY_PUSH_N_S: f32 = 30.0;

/// Default redraw rate while the session runs.
pub const DEFAULT_MAX_FPS: f64 = 30.0;

/// The workbench.
#[derive(Debug)]
pub struct WorkbenchApp {
    /// The session.
    pub link: SessionLink,
    /// Newest frame.
    pub frame: Arc<Frame>,
    /// The 3D viewport.
    pub viewport: Viewport,
    /// Parameter editor.
    pub params: ParamsPanel,
    /// Reward curves.
    pub curves: CurvesPanel,
    /// Landmark inspector.
    pub inspector: InspectorPanel,
    /// Solver status.
    pub solver: SolverPanel,
    /// Whether the help overlay is open.
    pub show_help: bool,
    /// Draw the 3D viewport (off in UI tests that only drive panels).
    pub show_viewport: bool,
    started: Instant,
    quit_after_secs: Option<f64>,
    /// Redraw rate while the session runs on its thread (default 30).
    pub max_fps: f64,
    /// UI frames drawn so far.
    pub frames_drawn: Arc<std::sync::atomic::AtomicU64>,
    /// Microseconds spent inside [`WorkbenchApp::show`] (panels + viewport render submit).
    pub ui_busy_micros: Arc<std::sync::atomic::AtomicU64>,
    /// Close the window once a training session's run has ended.
    pub exit_when_finished: bool,
    pending: Vec<SessionCommand>,
}

impl WorkbenchApp {
    /// An app over a session link.
    pub fn new(link: SessionLink) -> Self {
        let frame = match &link {
            SessionLink::Inline(s) => s.shared_frame(),
            SessionLink::Threaded(h) => h.latest(),
        };
        let mut viewport = Viewport::default();
        viewport.camera =
            crate::render::overview_camera(frame.num_envs, viewport.options.env_spacing_m);
        Self {
            link,
            frame,
            viewport,
            params: ParamsPanel::default(),
            curves: CurvesPanel::default(),
            inspector: InspectorPanel::default(),
            solver: SolverPanel,
            show_help: false,
            show_viewport: true,
            started: Instant::now(),
            quit_after_secs: None,
            max_fps: DEFAULT_MAX_FPS,
            frames_drawn: Arc::default(),
            ui_busy_micros: Arc::default(),
            exit_when_finished: false,
            pending: Vec::new(),
        }
    }

    /// An app with an inline session over `task` (what the UI tests use).
    pub fn inline(task: &str, num_envs: u32, seed: u64) -> Result<Self, SessionError> {
        let env = build_env(task, num_envs, seed)?;
        Ok(Self::new(SessionLink::Inline(Box::new(Session::new(
            env, seed,
        )))))
    }

    /// Run a workbench command.
    pub fn execute(&mut self, command: Command) {
        let f = &self.frame;
        let [vx, vy, wz] = f.command_twist;
        let twist = |t: [f32; 3]| SessionCommand::SetCommandTwist(t);
        let session_cmd = match command {
            Command::TogglePause => Some(SessionCommand::TogglePause),
            Command::StepOnce => Some(SessionCommand::StepOnce),
            Command::SpeedDown => Some(SessionCommand::SpeedDown),
            Command::SpeedUp => Some(SessionCommand::SpeedUp),
            Command::Reset => Some(SessionCommand::Reset),
            Command::NextEnv => Some(SessionCommand::NextEnv),
            Command::PrevEnv => Some(SessionCommand::PrevEnv),
            Command::Push => Some(SessionCommand::Push {
                env: f.selected_env,
                impulse_n_s: Vec3::new(KEY_PUSH_N_S, 0.0, 0.0),
            }),
            Command::CommandForward => Some(twist([vx + COMMAND_STEP_MPS, vy, wz])),
            Command::CommandBackward => Some(twist([vx - COMMAND_STEP_MPS, vy, wz])),
            Command::CommandLeft => Some(twist([vx, vy + COMMAND_STEP_MPS, wz])),
            Command::CommandRight => Some(twist([vx, vy - COMMAND_STEP_MPS, wz])),
            Command::CommandYawLeft => Some(twist([vx, vy, wz + COMMAND_STEP_RAD_PER_S])),
            Command::CommandYawRight => Some(twist([vx, vy, wz - COMMAND_STEP_RAD_PER_S])),
            Command::CommandStop => Some(twist([0.0; 3])),
            Command::ToggleFollow => {
                self.viewport.options.follow = !self.viewport.options.follow;
                None
            }
            Command::ToggleAllEnvs => {
                self.viewport.options.all_envs = !self.viewport.options.all_envs;
                None
            }
            Command::ToggleOverlays => {
                self.viewport.options.overlays = !self.viewport.options.overlays;
                None
            }
            Command::ToggleHelp => {
                self.show_help = !self.show_help;
                None
            }
        };
        if let Some(c) = session_cmd {
            self.pending.push(c);
        }
    }

    fn handle_shortcuts(&mut self, ctx: &egui::Context) {
        for c in commands::pressed_commands(ctx) {
            self.execute(c);
        }
    }

    fn menu_bar(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            for (menu, title) in [
                (Menu::Sim, "Sim"),
                (Menu::View, "View"),
                (Menu::Command, "Command"),
                (Menu::Help, "Help"),
            ] {
                ui.menu_button(title, |ui| {
                    for c in Command::ALL.into_iter().filter(|c| c.menu() == menu) {
                        let button = egui::Button::new(c.label()).shortcut_text(c.shortcut_text());
                        if ui.add(button).on_hover_text(c.tooltip()).clicked() {
                            self.execute(c);
                            ui.close();
                        }
                    }
                });
            }
            ui.separator();
            let f = &self.frame;
            let state = if f.paused {
                RichText::new("PAUSED")
                    .strong()
                    .color(egui::Color32::from_rgb(230, 180, 60))
            } else {
                RichText::new("RUNNING")
                    .strong()
                    .color(egui::Color32::from_rgb(90, 200, 110))
            };
            ui.label(state);
            if ui
                .button(if f.paused { "Run" } else { "Pause" })
                .on_hover_text(Command::TogglePause.tooltip())
                .clicked()
            {
                self.execute(Command::TogglePause);
            }
            if ui
                .button("Step")
                .on_hover_text(Command::StepOnce.tooltip())
                .clicked()
            {
                self.execute(Command::StepOnce);
            }
            let f = &self.frame;
            ui.label(format!("step {}  t = {:.2} s", f.step, f.sim_time_secs));
            ui.label(format!(
                "speed {}x (actual {:.2}x)",
                f.speed, f.measured_speed
            ))
            .on_hover_text("target vs measured real-time factor");
            ui.label(format!(
                "env {}/{}  {}",
                f.selected_env, f.num_envs, f.env_name
            ));
            ui.label(format!(
                "cmd [{:.1} m/s, {:.1} m/s, {:.1} rad/s]",
                f.command_twist[0], f.command_twist[1], f.command_twist[2]
            ));
            let mut fast = f.free_run;
            if ui
                .checkbox(&mut fast, "max speed")
                .on_hover_text(
                    "step as fast as possible instead of speed x real time ([ and ] set a speed)",
                )
                .changed()
            {
                self.pending.push(SessionCommand::SetFreeRun(fast));
            }
            if let Some(t) = &f.training {
                ui.separator();
                let state = match &t.state {
                    crate::session::TrainingState::Running => RichText::new("TRAINING").strong(),
                    crate::session::TrainingState::Finished { .. } => {
                        RichText::new("TRAINED").strong()
                    }
                    crate::session::TrainingState::Failed(_) => RichText::new("TRAINING FAILED")
                        .strong()
                        .color(egui::Color32::from_rgb(230, 90, 80)),
                };
                ui.label(state);
                ui.label(format!(
                    "it {}/{}  {} env steps  {:.0} steps/s",
                    t.iteration, t.max_iterations, t.total_env_steps, t.steps_per_sec
                ))
                .on_hover_text(format!("run directory: {}", t.run_dir));
            }
        });
    }

    fn help_overlay(&mut self, ctx: &egui::Context) {
        let mut open = self.show_help;
        egui::Window::new("Keyboard shortcuts")
            .open(&mut open)
            .collapsible(false)
            .show(ctx, |ui| {
                egui::Grid::new("help_grid").striped(true).show(ui, |ui| {
                    commands::shortcut_rows(ui);
                    ui.monospace("ctrl-drag");
                    ui.label("push the robot under the cursor");
                    ui.end_row();
                });
            });
        self.show_help = open;
    }

    /// One UI frame (what `eframe::App::ui` calls), given eframe's wgpu state if any.
    pub fn show(&mut self, ui: &mut egui::Ui, render_state: Option<&egui_wgpu::RenderState>) {
        let ctx = ui.ctx().clone();
        let show_started = Instant::now();
        self.frames_drawn
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.handle_shortcuts(&ctx);
        for c in self.pending.drain(..) {
            self.link.send(c);
        }
        if let Some(f) = self.link.pump() {
            self.frame = f;
        }
        let frame = Arc::clone(&self.frame);
        let mut commands = Vec::new();
        egui::Panel::top("menu").show(ui, |ui| self.menu_bar(ui));
        egui::Panel::left("params")
            .resizable(true)
            .default_size(330.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical()
                    .id_salt("params_scroll")
                    .show(ui, |ui| self.params.ui(ui, &frame, &mut commands));
            });
        egui::Panel::right("inspector")
            .resizable(true)
            .default_size(300.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical()
                    .id_salt("inspector_scroll")
                    .show(ui, |ui| {
                        self.solver.ui(ui, &frame, &mut commands);
                        ui.separator();
                        self.inspector.ui(ui, &frame, &mut commands);
                    });
            });
        egui::Panel::bottom("curves")
            .resizable(true)
            .default_size(190.0)
            .show(ui, |ui| self.curves.ui(ui, &frame, &mut commands));
        egui::CentralPanel::default().show(ui, |ui| {
            if self.show_viewport {
                self.viewport.ui(ui, &frame, render_state, &mut commands);
            } else {
                ui.label("viewport hidden");
            }
        });
        self.help_overlay(&ctx);
        for c in commands {
            self.link.send(c);
        }
        let timed_out = self
            .quit_after_secs
            .is_some_and(|limit| self.started.elapsed().as_secs_f64() >= limit);
        if timed_out || (self.exit_when_finished && training_ended(&frame)) {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
        let busy = show_started.elapsed().as_micros() as u64;
        self.ui_busy_micros
            .fetch_add(busy, std::sync::atomic::Ordering::Relaxed);
        // The session advances on its own thread; redraw at most ~30 Hz while it runs so the
        // software rasterizer leaves CPU to the sim (README "Design decisions").
        if matches!(self.link, SessionLink::Inline(_)) {
            ctx.request_repaint();
        } else if !frame.paused {
            ctx.request_repaint_after(std::time::Duration::from_secs_f64(
                1.0 / self.max_fps.clamp(0.1, 240.0),
            ));
        } else {
            ctx.request_repaint_after(std::time::Duration::from_millis(100));
        }
    }
}

impl eframe::App for WorkbenchApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let rs = frame.wgpu_render_state().cloned();
        self.show(ui, rs.as_ref());
    }
}

/// Whether the frame is of a training session whose run has ended.
fn training_ended(frame: &Frame) -> bool {
    frame
        .training
        .as_ref()
        .is_some_and(|t| !t.state.is_running())
}

/// Open the workbench window (blocks until it closes), or with `no_window` just run the session
/// thread for `quit_after_secs`.
pub fn run_native(options: GuiOptions) -> Result<GuiReport, GuiError> {
    let env = build_env_with_policy(
        &options.task,
        options.num_envs,
        options.seed,
        options.checkpoint.as_deref(),
    )?;
    run_native_with_env(options, env)
}

/// As [`run_native`] on an env the caller built (`mpcrl gui --train` passes a
/// [`crate::session::TrainTaskEnv`]); `options.task`, `num_envs` and `checkpoint` are not used.
/// Without a window and with `exit_when_finished`, it runs until the training run ends (or
/// `quit_after_secs`, if given, passes).
pub fn run_native_with_env(
    options: GuiOptions,
    env: Box<dyn SessionEnv>,
) -> Result<GuiReport, GuiError> {
    let mut session = Session::new(env, options.seed);
    if options.start_running || options.free_run {
        session.submit(SessionCommand::SetPaused(false));
    }
    if options.free_run {
        session.submit(SessionCommand::SetFreeRun(true));
    }
    let handle = SessionHandle::spawn(session);
    let counter = handle.step_counter();
    let started = Instant::now();
    if options.no_window {
        let limit = match (options.quit_after_secs, options.exit_when_finished) {
            (Some(s), _) => s.max(0.0),
            (None, true) => f64::INFINITY,
            (None, false) => 5.0,
        };
        while started.elapsed().as_secs_f64() < limit {
            if options.exit_when_finished && training_ended(&handle.latest()) {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let steps = counter.load(std::sync::atomic::Ordering::Relaxed);
        drop(handle);
        return Ok(GuiReport {
            steps,
            wall_secs: started.elapsed().as_secs_f64(),
            ui_frames: 0,
            ui_busy_secs: 0.0,
        });
    }
    let mut app = WorkbenchApp::new(SessionLink::Threaded(handle));
    app.quit_after_secs = options.quit_after_secs;
    app.max_fps = options.max_fps;
    app.exit_when_finished = options.exit_when_finished;
    let frames_drawn = Arc::clone(&app.frames_drawn);
    let ui_busy = Arc::clone(&app.ui_busy_micros);
    let native = native_options("mpcrl workbench");
    eframe::run_native(
        "mpcrl workbench",
        native,
        Box::new(move |_cc| Ok(Box::new(app))),
    )
    .map_err(|e| GuiError::Eframe(e.to_string()))?;
    Ok(GuiReport {
        steps: counter.load(std::sync::atomic::Ordering::Relaxed),
        wall_secs: started.elapsed().as_secs_f64(),
        ui_frames: frames_drawn.load(std::sync::atomic::Ordering::Relaxed),
        ui_busy_secs: ui_busy.load(std::sync::atomic::Ordering::Relaxed) as f64 * 1e-6,
    })
}

/// The eframe window of the workbench and the replay viewer: 1440×900, wgpu renderer.
pub(crate) fn native_options(title: &str) -> eframe::NativeOptions {
    eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1440.0, 900.0])
            .with_title(title),
        renderer: eframe::Renderer::Wgpu,
        ..eframe::NativeOptions::default()
    }
}
