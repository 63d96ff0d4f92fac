//! [`TrainTaskEnv`]: a learn task *being trained* (`mpcrl gui <task> --train`). A PPO
//! [`Trainer`] of `mpcrl-learn` runs on its own thread, exactly as `mpcrl train` runs it (same
//! run directory, config, checkpoints, metrics, curves; the caller attaches the recording); the
//! session sees the training envs through this [`SessionEnv`].
//!
//! The trainer thread and the session meet at env-step boundaries: [`Trainer::run_iteration_with`]
//! calls a gate before every env step of a rollout, and the gate waits there for the session's
//! next request. A `Step` request lets exactly one env step run (with the session's pushes and
//! command applied first); `Frame` and `Edit` requests are answered at the boundary (a frame of
//! the shown envs, a live reward-weight edit through `ManagerEnv::apply_edit`). So a paused
//! session really stops the trainer (it blocks in the gate), a single step is one env step, and
//! speed pacing is the session thread's pacing of `Step` requests. The PPO update runs between
//! the last step of a rollout and the next boundary, so the session waits for it there.
//!
//! Viewers never block the trainer: frames are built only when the session publishes one
//! (at most every [`TRAIN_PUBLISH_INTERVAL_SECS`]), and only as the trainer reaches a boundary.
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use mpcrl_learn::env::config::{LandmarkMode, TaskConfig};
use mpcrl_learn::env::manager_env::ManagerEnv;
use mpcrl_learn::env::tasks;
use mpcrl_learn::env::train::{self, IterationReport, TrainSummary, Trainer};
use mpcrl_learn::rl::vec_env::VecEnv;
use mpcrl_recordings::Event;
use mpcrl_sim::Push;

use super::SessionError;
use super::env::{SessionEnv, StepInputs};
use super::frame::{BodyVisual, Frame, IterationPoint, TrainingState, TrainingView};
use super::learn_env::{reward_weight_params, set_param_literal, write_learn_frame};
use super::params::ParamSpec;
use super::sim_env::visuals_of;

/// Shortest interval between two frames the session publishes while training runs: each frame
/// is built by the trainer thread at a boundary, so this bounds what viewers cost the trainer.
pub const TRAIN_PUBLISH_INTERVAL_SECS: f64 = 1.0 / 15.0;

fn env_err(e: impl std::fmt::Display) -> SessionError {
    SessionError::Env {
        reason: e.to_string(),
    }
}

/// What the trainer thread reports to its owner besides frames: iteration metrics (for the
/// recording), live changes applied to the training env, and the end of the run. Called on the
/// trainer thread. `mpcrl gui --train` writes these into the run's `recording.mcap` with the
/// same recorder `mpcrl train` uses.
pub trait TrainObserver: Send {
    /// After every iteration, with the env (as `mpcrl train`'s progress callback).
    fn on_iteration(&mut self, report: &IterationReport<'_>, env: &mut ManagerEnv);
    /// A live change (parameter edit, push) applied at env step `global_step`.
    fn on_event(&mut self, global_step: u64, event: &Event);
    /// The run ended (`Err` names why training stopped early).
    fn on_finish(&mut self, summary: Result<&TrainSummary, &str>);
}

/// An observer that ignores everything.
#[derive(Debug, Default)]
pub struct NoObserver;

impl TrainObserver for NoObserver {
    fn on_iteration(&mut self, _: &IterationReport<'_>, _: &mut ManagerEnv) {}
    fn on_event(&mut self, _: u64, _: &Event) {}
    fn on_finish(&mut self, _: Result<&TrainSummary, &str>) {}
}

/// The resolved training config of `mpcrl gui <task> --train`: the task preset (or, with
/// `checkpoint`, the config saved beside it and `agent.resume` from that checkpoint), then
/// `--envs`, `--seed` and the dotted `overrides` (as `mpcrl train` takes them).
///
/// Errors name the problem: `task` is not a learn task (the app's `stand`, `biped-stand`,
/// `themis-stand` have no trainer), the checkpoint belongs to another task, or an override is
/// bad.
pub fn resolve_train_config(
    task: &str,
    num_envs: Option<u32>,
    seed: Option<u64>,
    checkpoint: Option<&Path>,
    overrides: &[String],
) -> Result<TaskConfig, SessionError> {
    if tasks::canonical_task_name(task).is_none() {
        return Err(SessionError::UnknownTask {
            task: format!("{task} (--train needs a learn task)"),
            known: tasks::TASKS.join(", "),
        });
    }
    let mut all: Vec<String> = Vec::new();
    if let Some(n) = num_envs {
        all.extend(["--env.scene.num-envs".to_string(), n.to_string()]);
    }
    if let Some(s) = seed {
        all.extend(["--agent.seed".to_string(), s.to_string()]);
    }
    if let Some(ck) = checkpoint {
        let run = ck.parent().map(Path::to_path_buf).unwrap_or_default();
        let file = ck
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        all.extend([
            "--agent.resume".to_string(),
            "True".to_string(),
            "--agent.load-run".to_string(),
            run.display().to_string(),
            "--agent.load-checkpoint".to_string(),
            file,
        ]);
    }
    all.extend(overrides.iter().cloned());
    let cfg = match checkpoint {
        Some(ck) => {
            if !ck.is_file() {
                return Err(SessionError::Env {
                    reason: format!("--checkpoint {}: no such file", ck.display()),
                });
            }
            train::config_for_checkpoint(task, ck, &all).map_err(env_err)?
        }
        None => tasks::resolve(task, &all).map_err(env_err)?,
    };
    Ok(cfg)
}

/// Everything a training session needs: the resolved config, its env (with any recording hook
/// attached), where the run goes, and who hears about iterations and edits.
pub struct TrainSetup {
    /// The resolved config (see [`resolve_train_config`]).
    pub cfg: TaskConfig,
    /// The env built from `cfg`.
    pub env: ManagerEnv,
    /// The runs root (`runs/`), where a resumed run looks for its checkpoint.
    pub runs_dir: PathBuf,
    /// This run's directory (from `train::new_run_dir`).
    pub run_dir: PathBuf,
    /// Receives iteration metrics, live events and the end of the run.
    pub observer: Box<dyn TrainObserver>,
}

impl std::fmt::Debug for TrainSetup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrainSetup")
            .field("task", &self.cfg.task)
            .field("run_dir", &self.run_dir)
            .finish_non_exhaustive()
    }
}

/// Session → trainer, answered at a step boundary.
enum Request {
    /// Run one env step with these inputs; answered with `Reply::Boundary` at the next one.
    Step(StepInputs),
    /// A frame of the current state with `selected_env`'s plan.
    Frame(u32),
    /// A live edit (`ManagerEnv::apply_edit` literal).
    Edit { path: String, value: f64 },
    /// Finish the current iteration without further gating, then end the run.
    Stop,
}

/// Trainer → session.
enum Reply {
    Boundary(BoundaryInfo),
    Frame(Box<Frame>),
    Edited(Result<Vec<ParamSpec>, String>),
}

/// What the session learns at each boundary.
struct BoundaryInfo {
    global_step: u64,
    training: Arc<TrainingView>,
    error: Option<String>,
}

/// State the trainer thread keeps between boundaries.
struct GateState {
    observer: Box<dyn TrainObserver>,
    requests: Receiver<Request>,
    replies: Sender<Reply>,
    mode: LandmarkMode,
    visual_body: Vec<usize>,
    training: Arc<TrainingView>,
    /// A `Reply::Boundary` is owed (the session asked for a step or is starting).
    owed: bool,
    /// The session is gone or asked to stop: no more gating.
    stopping: bool,
    /// The command applied to the selected env, if the user set one.
    applied_command: Option<(u32, [f32; 3])>,
    last_error: Option<String>,
}

impl GateState {
    fn info(&self, env: &ManagerEnv) -> BoundaryInfo {
        BoundaryInfo {
            global_step: env.global_step(),
            training: Arc::clone(&self.training),
            error: self.last_error.clone(),
        }
    }

    /// At a boundary: answer the owed step, then serve requests until the next step (true) or
    /// a stop (false). `live` is false once training has ended: steps are refused then.
    fn serve(&mut self, env: &mut ManagerEnv, live: bool) -> Option<StepInputs> {
        if self.stopping {
            return None;
        }
        if self.owed {
            self.owed = false;
            if self.replies.send(Reply::Boundary(self.info(env))).is_err() {
                self.stopping = true;
                return None;
            }
        }
        loop {
            let Ok(req) = self.requests.recv() else {
                self.stopping = true;
                return None;
            };
            let reply = match req {
                Request::Step(inputs) => {
                    if live {
                        self.owed = true;
                        return Some(inputs);
                    }
                    Reply::Boundary(self.info(env))
                }
                Request::Frame(selected) => {
                    let mut frame = Frame::default();
                    write_learn_frame(env, self.mode, &self.visual_body, selected, &mut frame);
                    Reply::Frame(Box::new(frame))
                }
                Request::Edit { path, value } => Reply::Edited(self.edit(env, &path, value, live)),
                Request::Stop => {
                    self.stopping = true;
                    return None;
                }
            };
            if self.replies.send(reply).is_err() {
                self.stopping = true;
                return None;
            }
        }
    }

    fn edit(
        &mut self,
        env: &mut ManagerEnv,
        path: &str,
        value: f64,
        live: bool,
    ) -> Result<Vec<ParamSpec>, String> {
        if !live {
            return Err(format!(
                "{path}: training has ended, the env no longer changes"
            ));
        }
        let old = reward_weight_params(env)
            .into_iter()
            .find(|p| p.path == path)
            .map(|p| p.value);
        let literal = set_param_literal(env, path, value).map_err(|e| e.to_string())?;
        let previous = old.map(|v| format!("{v}")).unwrap_or_default();
        self.observer.on_event(
            env.global_step(),
            &Event::param_edit(path, &literal, &previous),
        );
        Ok(reward_weight_params(env))
    }

    /// Applies the session's pushes and command to the env before its step.
    fn apply_inputs(&mut self, env: &mut ManagerEnv, inputs: &StepInputs) {
        let mass_kg = env.model().total_mass_kg().max(1e-3);
        for (e, impulse) in &inputs.impulses_n_s {
            let dv = *impulse / mass_kg;
            let push = Push::Velocity {
                delta_linvel_world_mps: [dv.x, dv.y, dv.z],
                delta_angvel_world_radps: [0.0; 3],
            };
            match env.push(*e as usize, push) {
                Ok(()) => {
                    // The recording's push events carry a force; an impulse over one control
                    // step is that mean force.
                    let dt = f64::from(env.spec().step_dt_secs).max(1e-6) as f32;
                    let force = [impulse.x / dt, impulse.y / dt, impulse.z / dt];
                    self.observer
                        .on_event(env.global_step(), &Event::push(&[*e], "base", force));
                }
                Err(err) => self.last_error = Some(err.to_string()),
            }
        }
        // The user's command goes to the selected env only, and only once they set one: the
        // other envs keep training on sampled commands. A zero command hands the env back to
        // the sampler.
        let sel = inputs.selected_env;
        let wanted = (inputs.command_twist != [0.0; 3]).then_some((sel, inputs.command_twist));
        if wanted != self.applied_command {
            if let Some((old_env, _)) = self.applied_command {
                env.commands_mut().set_fixed(old_env as usize, None);
            }
            if let Some((e, twist)) = wanted {
                env.commands_mut().set_fixed(e as usize, Some(twist));
            }
            self.applied_command = wanted;
        }
    }

    fn record_iteration(&mut self, r: &IterationReport<'_>) {
        let m = r.metrics;
        let mut view = (*self.training).clone();
        view.iteration = r.iteration;
        view.total_env_steps = m.total_env_steps;
        view.steps_per_sec = m.steps_per_sec;
        view.elapsed_secs = r.elapsed_secs;
        view.history.push(IterationPoint {
            iteration: r.iteration,
            total_env_steps: m.total_env_steps,
            mean_episode_reward: m.mean_episode_reward,
            mean_step_reward: m.mean_step_reward,
            terms: m
                .env_log
                .iter()
                .filter_map(|(name, v)| {
                    name.strip_prefix("Episode_Reward/")
                        .map(|t| (t.to_string(), *v))
                })
                .collect(),
        });
        self.training = Arc::new(view);
    }

    fn set_state(&mut self, state: TrainingState) {
        let mut view = (*self.training).clone();
        view.state = state;
        self.training = Arc::new(view);
    }
}

fn lock(state: &Mutex<GateState>) -> std::sync::MutexGuard<'_, GateState> {
    state
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Serves a finished (or failed) run: frames of the final state, steps answered without
/// stepping, edits refused; returns when the session stops or goes away.
fn serve_final(state: &Mutex<GateState>, env: &mut ManagerEnv) {
    let mut st = lock(state);
    while !st.stopping {
        if st.serve(env, false).is_none() {
            break;
        }
    }
}

fn trainer_main(trainer: Result<Trainer, String>, state: GateState) {
    let state = Mutex::new(state);
    let mut trainer = match trainer {
        Ok(t) => t,
        Err(e) => {
            // No env to show: answer the owed boundary with the error.
            let mut st = lock(&state);
            st.observer.on_finish(Err(&e));
            st.last_error = Some(e.clone());
            st.set_state(TrainingState::Failed(e));
            let info = BoundaryInfo {
                global_step: 0,
                training: Arc::clone(&st.training),
                error: st.last_error.clone(),
            };
            let _ = st.replies.send(Reply::Boundary(info));
            return;
        }
    };
    let mut failure: Option<String> = None;
    while !trainer.is_done() && !lock(&state).stopping {
        let mut gate = |env: &mut ManagerEnv| {
            let mut st = lock(&state);
            if let Some(inputs) = st.serve(env, true) {
                st.apply_inputs(env, &inputs);
            }
        };
        let mut progress = |r: &IterationReport<'_>, env: &mut ManagerEnv| {
            let mut st = lock(&state);
            st.observer.on_iteration(r, env);
            st.record_iteration(r);
        };
        if let Err(e) = trainer.run_iteration_with(Some(&mut gate), &mut progress) {
            failure = Some(e.to_string());
            break;
        }
    }
    if let Some(e) = failure {
        {
            let mut st = lock(&state);
            st.observer.on_finish(Err(&e));
            st.last_error = Some(e.clone());
            st.set_state(TrainingState::Failed(e));
        }
        serve_final(&state, trainer.env_mut());
        return;
    }
    match trainer.finish_keep_env() {
        Ok((summary, mut env)) => {
            {
                let mut st = lock(&state);
                st.observer.on_finish(Ok(&summary));
                st.set_state(TrainingState::Finished {
                    run_dir: summary.run_dir.display().to_string(),
                    last_checkpoint: summary.last_checkpoint.display().to_string(),
                    wall_secs: summary.wall_secs,
                    total_env_steps: summary.total_env_steps,
                });
            }
            serve_final(&state, &mut env);
        }
        Err(e) => {
            let e = e.to_string();
            let mut st = lock(&state);
            st.observer.on_finish(Err(&e));
            st.last_error = Some(e.clone());
            st.set_state(TrainingState::Failed(e));
            if st.owed {
                let info = BoundaryInfo {
                    global_step: 0,
                    training: Arc::clone(&st.training),
                    error: st.last_error.clone(),
                };
                let _ = st.replies.send(Reply::Boundary(info));
            }
        }
    }
}

/// A learn task being trained, as the session sees it (see the module docs).
pub struct TrainTaskEnv {
    name: String,
    num_envs: u32,
    control_dt_secs: f64,
    visuals: Arc<Vec<BodyVisual>>,
    term_names: Arc<Vec<String>>,
    params: Vec<ParamSpec>,
    requests: Sender<Request>,
    replies: Receiver<Reply>,
    thread: Option<JoinHandle<()>>,
    training: Arc<TrainingView>,
    global_step: u64,
    /// The last frame the trainer built, shown once the trainer thread is gone.
    last_frame: RefCell<Option<Box<Frame>>>,
    last_error: Option<String>,
    alive: bool,
}

impl std::fmt::Debug for TrainTaskEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrainTaskEnv")
            .field("name", &self.name)
            .field("global_step", &self.global_step)
            .finish_non_exhaustive()
    }
}

impl TrainTaskEnv {
    /// Starts the trainer thread on `setup` and waits until it stands at its first step
    /// boundary (learner built, `config.toml` and `metrics.csv` written, envs reset).
    pub fn start(setup: TrainSetup) -> Result<Self, SessionError> {
        let TrainSetup {
            cfg,
            env,
            runs_dir,
            run_dir,
            observer,
        } = setup;
        let (visuals, visual_body) = visuals_of(env.model());
        let term_names = Arc::new(env.reward_terms().names.clone());
        let params = reward_weight_params(&env);
        let num_envs = u32::try_from(env.spec().num_envs).unwrap_or(u32::MAX);
        let control_dt_secs = f64::from(env.spec().step_dt_secs);
        let (req_tx, req_rx) = mpsc::channel();
        let (rep_tx, rep_rx) = mpsc::channel();
        let training = Arc::new(TrainingView {
            run_dir: run_dir.display().to_string(),
            max_iterations: cfg.agent.max_iterations,
            ..TrainingView::default()
        });
        let state = GateState {
            observer,
            requests: req_rx,
            replies: rep_tx,
            mode: cfg.env.mpc.landmark_mode,
            visual_body,
            training: Arc::clone(&training),
            owed: true,
            stopping: false,
            applied_command: None,
            last_error: None,
        };
        let name = cfg.task.clone();
        let thread = std::thread::Builder::new()
            .name("mpcrl-trainer".into())
            .spawn(move || {
                let trainer =
                    Trainer::new(&cfg, env, &runs_dir, run_dir).map_err(|e| e.to_string());
                trainer_main(trainer, state);
            })
            .map_err(|e| env_err(format!("starting the trainer thread: {e}")))?;
        let mut me = Self {
            name,
            num_envs,
            control_dt_secs,
            visuals: Arc::new(visuals),
            term_names,
            params,
            requests: req_tx,
            replies: rep_rx,
            thread: Some(thread),
            training,
            global_step: 0,
            last_frame: RefCell::new(None),
            last_error: None,
            alive: true,
        };
        me.await_boundary();
        if let TrainingState::Failed(e) = &me.training.state {
            return Err(env_err(format!("training could not start: {e}")));
        }
        Ok(me)
    }

    /// Training progress as of the last boundary.
    pub fn training(&self) -> &Arc<TrainingView> {
        &self.training
    }

    /// The trainer's env steps (`ManagerEnv::global_step`) as of the last boundary.
    pub fn global_step(&self) -> u64 {
        self.global_step
    }

    fn await_boundary(&mut self) {
        loop {
            match self.replies.recv() {
                Ok(Reply::Boundary(info)) => {
                    self.global_step = info.global_step;
                    self.training = info.training;
                    if info.error.is_some() {
                        self.last_error = info.error;
                    }
                    return;
                }
                // Stale answers cannot happen (one request at a time); skip defensively.
                Ok(_) => continue,
                Err(_) => {
                    self.alive = false;
                    return;
                }
            }
        }
    }

    fn request(&self, req: Request) -> Option<Reply> {
        if !self.alive {
            return None;
        }
        self.requests.send(req).ok()?;
        self.replies.recv().ok()
    }
}

impl SessionEnv for TrainTaskEnv {
    fn name(&self) -> &str {
        &self.name
    }

    fn num_envs(&self) -> u32 {
        self.num_envs
    }

    fn control_dt_secs(&self) -> f64 {
        self.control_dt_secs
    }

    fn bodies(&self) -> Arc<Vec<BodyVisual>> {
        Arc::clone(&self.visuals)
    }

    fn term_names(&self) -> Arc<Vec<String>> {
        Arc::clone(&self.term_names)
    }

    fn params(&self) -> Vec<ParamSpec> {
        self.params.clone()
    }

    fn set_param(&mut self, path: &str, value: f64) -> Result<(), SessionError> {
        match self.request(Request::Edit {
            path: path.to_owned(),
            value,
        }) {
            Some(Reply::Edited(Ok(params))) => {
                self.params = params;
                Ok(())
            }
            Some(Reply::Edited(Err(reason))) => Err(SessionError::Env { reason }),
            _ => Err(SessionError::Stopped),
        }
    }

    fn reset(&mut self, _seed: u64) {
        // The trainer owns episode resets (the session refuses Reset through `reset_refusal`);
        // `Session::new` calls this once before anything ran: nothing to do.
    }

    fn reset_refusal(&self) -> Option<String> {
        Some("reset is not available while training (the trainer resets episodes)".into())
    }

    fn step(&mut self, inputs: &StepInputs) {
        if !self.alive || !self.training.state.is_running() {
            return;
        }
        if self.requests.send(Request::Step(inputs.clone())).is_err() {
            self.alive = false;
            return;
        }
        self.await_boundary();
    }

    fn write_frame(&self, selected_env: u32, frame: &mut Frame) {
        let fresh = match self.request(Request::Frame(selected_env)) {
            Some(Reply::Frame(f)) => Some(f),
            _ => None,
        };
        let mut cache = self.last_frame.borrow_mut();
        if let Some(f) = fresh {
            *cache = Some(f);
        }
        if let Some(f) = cache.as_ref() {
            frame.body_poses.clone_from(&f.body_poses);
            frame.term_weights.clone_from(&f.term_weights);
            frame.term_raw.clone_from(&f.term_raw);
            frame.landmark_rewards.clone_from(&f.landmark_rewards);
            frame.landmarks_per_env = f.landmarks_per_env;
            frame.plan.clone_from(&f.plan);
            frame.solver.clone_from(&f.solver);
        }
        frame.training = Some(Arc::clone(&self.training));
        frame.trainer_global_step = Some(self.global_step);
        if frame.last_error.is_none() {
            frame.last_error.clone_from(&self.last_error);
        }
    }

    fn is_finished(&self) -> bool {
        !self.alive || !self.training.state.is_running()
    }

    fn min_publish_interval_secs(&self) -> f64 {
        TRAIN_PUBLISH_INTERVAL_SECS
    }
}

impl Drop for TrainTaskEnv {
    fn drop(&mut self) {
        // Let the trainer finish its iteration, write the last checkpoint and curves.
        let _ = self.requests.send(Request::Stop);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
