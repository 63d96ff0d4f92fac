//! The headless session core: owns the env (and later the trainer, policy and recorder), applies
//! commands at step boundaries, logs every change as an event and publishes immutable
//! [`Frame`]s. GUI, CLI and any later front end are thin shells over it; nothing here depends on
//! egui.
//!
//! Use it inline ([`Session::submit`] + [`Session::tick`], deterministic, what tests and the
//! kittest GUI tests do) or on its own thread ([`SessionHandle::spawn`]).

mod env;
mod frame;
mod learn_env;
mod params;
mod sim_env;
mod thread;
mod train_env;

use std::collections::VecDeque;
use std::sync::Arc;

use glam::Vec3;

pub use env::{GRAVITY_MPS2, SessionEnv, StandConfig, StandEnv, StepInputs};
pub use frame::{
    BodyVisual, EventKind, Frame, IterationPoint, Landmark, PlanView, RECENT_EVENTS, SessionEvent,
    SolverView, TrainingState, TrainingView,
};
pub use learn_env::{LearnTaskEnv, write_learn_frame};
pub use params::{ParamClass, ParamSpec};
pub use sim_env::{KICK_INTERVAL_SECS, SimStandEnv, visuals_of};
pub use thread::SessionHandle;
pub use train_env::{
    NoObserver, TRAIN_PUBLISH_INTERVAL_SECS, TrainObserver, TrainSetup, TrainTaskEnv,
    resolve_train_config,
};

/// Errors of session commands (reported in the next frame's `last_error`, never a panic).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SessionError {
    /// The parameter path is not declared by the env.
    #[error("session: unknown parameter `{path}` (see the parameter editor for declared paths)")]
    UnknownParam {
        /// The path asked for.
        path: String,
    },
    /// The value is outside the declared range, not finite, or not an integer where one is needed.
    #[error("session: parameter `{path}` = {value} rejected (expected {min}..={max}{})", if *integer { ", an integer" } else { "" })]
    ParamOutOfRange {
        /// The path.
        path: String,
        /// The rejected value.
        value: f64,
        /// Smallest accepted value.
        min: f64,
        /// Largest accepted value.
        max: f64,
        /// Whether an integer was required.
        integer: bool,
    },
    /// An env index beyond the env count.
    #[error("session: env {env} does not exist (expected 0..{num_envs})")]
    NoSuchEnv {
        /// The index asked for.
        env: u32,
        /// Env count.
        num_envs: u32,
    },
    /// No task of that name.
    #[error("session: unknown task `{task}` (known: {known})")]
    UnknownTask {
        /// The name asked for.
        task: String,
        /// Registered names.
        known: String,
    },
    /// The env's own library failed (model load, sim construction).
    #[error("session: env failed: {reason}")]
    Env {
        /// The library's message.
        reason: String,
    },
    /// The session thread is gone.
    #[error("session: the session thread has stopped")]
    Stopped,
}

/// What a viewer or the CLI can ask of the session. Everything is applied at the next step
/// boundary, in the order submitted.
#[derive(Debug, Clone, PartialEq)]
pub enum SessionCommand {
    /// Pause or resume.
    SetPaused(bool),
    /// Flip pause.
    TogglePause,
    /// Advance exactly one control step (pauses first if running).
    StepOnce,
    /// Set the playback speed (simulated seconds per wall second, clamped to [1/32, 8]).
    SetSpeed(f32),
    /// Step as fast as possible (true) instead of at `speed` × real time (false); setting a
    /// speed turns it off.
    SetFreeRun(bool),
    /// Double the speed.
    SpeedUp,
    /// Halve the speed.
    SpeedDown,
    /// Reset every env with the session seed plus the reset count.
    Reset,
    /// Select an env (for the plan overlay and the inspector).
    SelectEnv(u32),
    /// Select the next env (wraps).
    NextEnv,
    /// Select the previous env (wraps).
    PrevEnv,
    /// Push one env with a horizontal impulse.
    Push {
        /// Env index.
        env: u32,
        /// Impulse (z is ignored).
        impulse_n_s: Vec3,
    },
    /// Set the command velocity (forward, lateral m/s; yaw rate rad/s).
    SetCommandTwist([f32; 3]),
    /// Set a parameter by path.
    EditParam {
        /// Dotted path.
        path: String,
        /// New value.
        value: f64,
    },
}

/// Task names [`build_env`] knows.
pub const TASKS: [&str; 3] = ["stand", "biped-stand", "themis-stand"];

/// Build a registered task's env. `stand`: [`StandEnv`] (pendulum humanoids with a plan and
/// landmarks); `biped-stand`, `themis-stand`: [`SimStandEnv`] (the rapier robots of `mpcrl-sim`
/// holding their default pose under PD).
pub fn build_env(
    task: &str,
    num_envs: u32,
    seed: u64,
) -> Result<Box<dyn SessionEnv>, SessionError> {
    build_env_with_policy(task, num_envs, seed, None)
}

/// As [`build_env`]; `task` may also be a registered `mpcrl-learn` task (or alias, e.g.
/// `MPC-Guided-Locomotion-Biped`), driven by the policy of `checkpoint` or by zero actions.
pub fn build_env_with_policy(
    task: &str,
    num_envs: u32,
    seed: u64,
    checkpoint: Option<&std::path::Path>,
) -> Result<Box<dyn SessionEnv>, SessionError> {
    if !(1..=1024).contains(&num_envs) {
        return Err(SessionError::ParamOutOfRange {
            path: "env.num_envs".into(),
            value: f64::from(num_envs),
            min: 1.0,
            max: 1024.0,
            integer: true,
        });
    }
    match task {
        "stand" => Ok(Box::new(StandEnv::new(
            StandConfig {
                num_envs,
                ..StandConfig::default()
            },
            seed,
        ))),
        "biped-stand" => Ok(Box::new(SimStandEnv::new("biped", num_envs, seed)?)),
        "themis-stand" => Ok(Box::new(SimStandEnv::new("themis", num_envs, seed)?)),
        _ if mpcrl_learn::env::tasks::canonical_task_name(task).is_some() => Ok(Box::new(
            LearnTaskEnv::new(task, num_envs, seed, checkpoint)?,
        )),
        _ => Err(SessionError::UnknownTask {
            task: task.to_owned(),
            known: format!(
                "{}, {}",
                TASKS.join(", "),
                mpcrl_learn::env::tasks::TASKS.join(", ")
            ),
        }),
    }
}

/// Speeds the `[`/`]` ladder moves between.
pub const SPEED_RANGE: (f32, f32) = (1.0 / 32.0, 8.0);

/// The session core.
pub struct Session {
    env: Box<dyn SessionEnv>,
    seed: u64,
    resets: u64,
    step: u64,
    sim_time_secs: f64,
    paused: bool,
    speed: f32,
    free_run: bool,
    measured_speed: f32,
    selected_env: u32,
    command_twist: [f32; 3],
    pending: VecDeque<SessionCommand>,
    steps_requested: u64,
    impulses: Vec<(u32, Vec3)>,
    events: Vec<SessionEvent>,
    last_error: Option<String>,
}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("env", &self.env.name())
            .field("step", &self.step)
            .field("paused", &self.paused)
            .finish_non_exhaustive()
    }
}

impl Session {
    /// A session over `env`, reset with `seed`, starting paused at speed 1.
    pub fn new(mut env: Box<dyn SessionEnv>, seed: u64) -> Self {
        env.reset(seed);
        Self {
            env,
            seed,
            resets: 0,
            step: 0,
            sim_time_secs: 0.0,
            paused: true,
            speed: 1.0,
            free_run: false,
            measured_speed: 0.0,
            selected_env: 0,
            command_twist: [0.0; 3],
            pending: VecDeque::new(),
            steps_requested: 0,
            impulses: Vec::new(),
            events: Vec::new(),
            last_error: None,
        }
    }

    /// Queue a command for the next step boundary.
    pub fn submit(&mut self, command: SessionCommand) {
        self.pending.push_back(command);
    }

    /// Control steps taken.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Whether paused.
    pub fn is_paused(&self) -> bool {
        self.paused
    }

    /// Playback speed.
    pub fn speed(&self) -> f32 {
        self.speed
    }

    /// Whether the session steps as fast as it can (see [`SessionCommand::SetFreeRun`]).
    pub fn is_free_run(&self) -> bool {
        self.free_run
    }

    /// The env.
    pub fn env(&self) -> &dyn SessionEnv {
        self.env.as_ref()
    }

    /// The full event log.
    pub fn events(&self) -> &[SessionEvent] {
        &self.events
    }

    /// Current value of a parameter.
    pub fn param(&self, path: &str) -> Option<f64> {
        self.env
            .params()
            .into_iter()
            .find(|p| p.path == path)
            .map(|p| p.value)
    }

    /// Record the real-time factor the thread measured (shown in frames).
    pub(crate) fn set_measured_speed(&mut self, speed: f32) {
        self.measured_speed = speed;
    }

    fn log(&mut self, kind: EventKind) {
        self.events.push(SessionEvent {
            step: self.step,
            sim_time_secs: self.sim_time_secs,
            kind,
        });
    }

    fn apply(&mut self, command: SessionCommand) -> Result<(), SessionError> {
        let num_envs = self.env.num_envs();
        match command {
            SessionCommand::SetPaused(p) => {
                if p != self.paused {
                    self.paused = p;
                    self.log(EventKind::Pause { paused: p });
                }
            }
            SessionCommand::TogglePause => {
                self.paused = !self.paused;
                self.log(EventKind::Pause {
                    paused: self.paused,
                });
            }
            SessionCommand::StepOnce => {
                if !self.paused {
                    self.paused = true;
                    self.log(EventKind::Pause { paused: true });
                }
                self.steps_requested += 1;
            }
            SessionCommand::SetSpeed(s) => self.set_speed(s),
            SessionCommand::SetFreeRun(f) => self.free_run = f,
            SessionCommand::SpeedUp => self.set_speed(self.speed * 2.0),
            SessionCommand::SpeedDown => self.set_speed(self.speed * 0.5),
            SessionCommand::Reset => {
                if let Some(reason) = self.env.reset_refusal() {
                    return Err(SessionError::Env { reason });
                }
                self.resets += 1;
                let seed = self.seed.wrapping_add(self.resets);
                self.env.reset(seed);
                self.log(EventKind::Reset { seed });
            }
            SessionCommand::SelectEnv(env) => {
                if env >= num_envs {
                    return Err(SessionError::NoSuchEnv { env, num_envs });
                }
                self.select(env);
            }
            SessionCommand::NextEnv => self.select((self.selected_env + 1) % num_envs.max(1)),
            SessionCommand::PrevEnv => {
                self.select((self.selected_env + num_envs.max(1) - 1) % num_envs.max(1))
            }
            SessionCommand::Push { env, impulse_n_s } => {
                if env >= num_envs {
                    return Err(SessionError::NoSuchEnv { env, num_envs });
                }
                let impulse = Vec3::new(impulse_n_s.x, impulse_n_s.y, 0.0);
                self.impulses.push((env, impulse));
                self.log(EventKind::Push {
                    env,
                    impulse_n_s: impulse.to_array(),
                });
            }
            SessionCommand::SetCommandTwist(twist) => {
                let twist = twist.map(|v| {
                    if v.is_finite() {
                        v.clamp(-5.0, 5.0)
                    } else {
                        0.0
                    }
                });
                if twist != self.command_twist {
                    self.command_twist = twist;
                    self.log(EventKind::CommandVelocity { twist });
                }
            }
            SessionCommand::EditParam { path, value } => {
                let specs = self.env.params();
                let Some(spec) = specs.iter().find(|p| p.path == path) else {
                    return Err(SessionError::UnknownParam { path });
                };
                spec.validate(value)?;
                let (old, class) = (spec.value, spec.class);
                if old != value {
                    self.env.set_param(&path, value)?;
                    if class == ParamClass::Restart {
                        self.selected_env =
                            self.selected_env.min(self.env.num_envs().saturating_sub(1));
                    }
                    self.log(EventKind::ParamEdit {
                        path,
                        old,
                        new: value,
                        class,
                    });
                }
            }
        }
        Ok(())
    }

    fn select(&mut self, env: u32) {
        if env != self.selected_env {
            self.selected_env = env;
            self.log(EventKind::SelectEnv { env });
        }
    }

    fn set_speed(&mut self, speed: f32) {
        self.free_run = false;
        let s = if speed.is_finite() {
            speed.clamp(SPEED_RANGE.0, SPEED_RANGE.1)
        } else {
            1.0
        };
        if s != self.speed {
            self.speed = s;
            self.log(EventKind::Speed { speed: s });
        }
    }

    /// Apply every queued command (this is the step boundary).
    pub fn apply_pending(&mut self) {
        while let Some(cmd) = self.pending.pop_front() {
            match self.apply(cmd) {
                Ok(()) => {}
                Err(e) => self.last_error = Some(e.to_string()),
            }
        }
    }

    /// Whether [`Session::tick`] would step now (running, or a single step was asked for).
    pub fn wants_step(&self) -> bool {
        (!self.paused || self.steps_requested > 0) && !self.env.is_finished()
    }

    /// One boundary: apply queued commands, then advance one control step if running or a
    /// single step was requested. Returns whether a step was taken.
    pub fn tick(&mut self) -> bool {
        self.apply_pending();
        if !self.wants_step() {
            return false;
        }
        self.steps_requested = self.steps_requested.saturating_sub(1);
        let inputs = StepInputs {
            command_twist: self.command_twist,
            impulses_n_s: std::mem::take(&mut self.impulses),
            selected_env: self.selected_env,
        };
        self.env.step(&inputs);
        self.step += 1;
        self.sim_time_secs += self.env.control_dt_secs();
        true
    }

    /// A snapshot of the current state.
    pub fn frame(&self) -> Frame {
        let mut frame = Frame {
            env_name: self.env.name().to_owned(),
            step: self.step,
            sim_time_secs: self.sim_time_secs,
            control_dt_secs: self.env.control_dt_secs(),
            num_envs: self.env.num_envs(),
            paused: self.paused,
            speed: self.speed,
            measured_speed: if self.paused {
                0.0
            } else {
                self.measured_speed
            },
            selected_env: self.selected_env,
            command_twist: self.command_twist,
            bodies: self.env.bodies(),
            term_names: self.env.term_names(),
            params: self.env.params(),
            recent_events: self
                .events
                .iter()
                .rev()
                .take(RECENT_EVENTS)
                .rev()
                .cloned()
                .collect(),
            event_count: self.events.len(),
            last_error: self.last_error.clone(),
            free_run: self.free_run,
            ..Frame::default()
        };
        self.env.write_frame(self.selected_env, &mut frame);
        frame
    }

    /// A snapshot behind an `Arc`, for sharing with viewers.
    pub fn shared_frame(&self) -> Arc<Frame> {
        Arc::new(self.frame())
    }
}

#[cfg(test)]
mod tests;
