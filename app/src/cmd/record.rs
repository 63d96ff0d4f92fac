//! `mpcrl record`: a headless, seeded rollout of a task written to MCAP, and the [`McapHook`]
//! that `train` and `record` attach to a [`ManagerEnv`] to stream its steps into a recording.
//!
//! Log time is simulation time: policy step `s` is written at `s · step_dt` in integer
//! nanoseconds, so two runs of the same seed produce the same timestamps.
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::{Arc, Mutex, MutexGuard};

use anyhow::Context as _;
use clap::Args;
use mpcrl_learn::env::config::TaskConfig;
use mpcrl_learn::env::manager_env::{ManagerEnv, StepHook, StepView};
use mpcrl_learn::env::tasks;
use mpcrl_learn::rl::vec_env::VecEnv;
use mpcrl_recordings::{
    Event, IterationMetrics, PlanBatch, Recorder, RecorderOptions, RecordingError,
    RecordingSummary, RunHeader, SolveStatus,
};

/// Record a headless, seeded rollout of a task (zero actions = the default pose under PD, or a
/// trained policy) to an MCAP file.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// Registered task name (or alias), e.g. `MPC-Guided-Locomotion-Biped`.
    pub task: String,
    /// Policy checkpoint (`model_<i>.pt`); without it the robot holds its default pose under PD.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Seed of the envs (overrides `agent.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Policy steps to record.
    #[arg(long)]
    pub steps: u64,
    /// Output MCAP file.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Add off-screen rendered frames of all envs (PNG, `/render/frame`) every `--render-every`
    /// policy steps (software Vulkan/GL is enough; no display needed).
    #[arg(long)]
    pub render: bool,
    /// Policy steps between rendered frames (with `--render`).
    #[arg(long, default_value_t = 5)]
    pub render_every: u64,
    /// Size of rendered frames, `WIDTHxHEIGHT` in pixels (with `--render`).
    #[arg(long, default_value = "640x360", value_parser = parse_size)]
    pub render_size: (u32, u32),
    /// The rerun sink flags.
    #[command(flatten)]
    pub rerun: RerunArgs,
    /// Dotted config overrides, e.g. `--env.scene.num-envs 4`.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub overrides: Vec<String>,
}

impl RecordArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let mut cfg = tasks::resolve(&self.task, &self.overrides)
            .with_context(|| format!("task {}", self.task))?;
        if let Some(seed) = self.seed {
            cfg.agent.seed = seed;
        }
        if self.checkpoint.is_some() {
            tasks::to_play_mode(&mut cfg);
        }
        let render = self.render.then_some(RenderFrames {
            every_steps: self.render_every.max(1),
            size_px: self.render_size,
        });
        let rerun = self.rerun.options(&cfg.task)?;
        let summary = record_rollout(
            &cfg,
            self.checkpoint.as_deref(),
            self.steps,
            &self.output,
            render,
            rerun.as_ref(),
        )?;
        let total: u64 = summary.messages_per_topic.values().sum();
        println!(
            "recorded {} policy steps of {} envs to {}: {} messages in {} chunks, {} bytes",
            self.steps,
            cfg.env.scene.num_envs,
            self.output.display(),
            total,
            summary.chunks,
            summary.file_bytes
        );
        Ok(ExitCode::SUCCESS)
    }
}

/// `--rerun [ADDR]`, `--rerun-save PATH`, `--rerun-max-envs N`: the rerun sink flags of `mpcrl
/// record` and `mpcrl gui` (`train` and `play` take the same flags next to dotted overrides).
#[derive(Debug, Clone, clap::Args)]
pub struct RerunArgs {
    /// Also stream to a rerun viewer: bare `--rerun` connects to
    /// `rerun+http://127.0.0.1:9876/proxy` (spawning the `rerun` on PATH, bound to 127.0.0.1, when
    /// nothing listens there); `--rerun ADDR` connects to ADDR.
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = mpcrl_app::rerun_sink::DEFAULT_VIEWER_URL)]
    pub rerun: Option<String>,
    /// Also write a rerun recording (`.rrd`).
    #[arg(long, value_name = "FILE.rrd")]
    pub rerun_save: Option<PathBuf>,
    /// Envs logged to rerun (the first ones).
    #[arg(long, default_value_t = mpcrl_app::rerun_sink::DEFAULT_MAX_ENVS)]
    pub rerun_max_envs: usize,
}

impl RerunArgs {
    /// The sink options these flags ask for (see [`rerun_options`]).
    pub fn options(
        &self,
        task: &str,
    ) -> anyhow::Result<Option<mpcrl_app::rerun_sink::RerunOptions>> {
        rerun_options(
            self.rerun.clone(),
            self.rerun_save.clone(),
            self.rerun_max_envs,
            task,
        )
    }
}

/// The rerun sink options of `--rerun [ADDR]` / `--rerun-save PATH` (at most one of them), with
/// the task as the recording name; `None` when neither is given.
pub fn rerun_options(
    connect: Option<String>,
    save: Option<PathBuf>,
    max_envs: usize,
    task: &str,
) -> anyhow::Result<Option<mpcrl_app::rerun_sink::RerunOptions>> {
    use mpcrl_app::rerun_sink::{RerunOptions, RerunTarget, parse_viewer_url};
    let target = match (connect, save) {
        (None, None) => return Ok(None),
        (Some(_), Some(_)) => anyhow::bail!(
            "--rerun and --rerun-save are exclusive: stream to a viewer or write a file"
        ),
        (Some(url), None) => {
            parse_viewer_url(&url)?;
            RerunTarget::Connect { url }
        }
        (None, Some(path)) => RerunTarget::Save { path },
    };
    if max_envs == 0 {
        anyhow::bail!("--rerun-max-envs 0: expected at least 1 env");
    }
    Ok(Some(RerunOptions {
        max_envs,
        recording_name: Some(task.to_string()),
        ..RerunOptions::new(target)
    }))
}

/// `WIDTHxHEIGHT` in pixels, 16..=4096 per side (`--render-size`, `mpcrl render --size`).
pub(crate) fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let bad = || format!("expected WIDTHxHEIGHT in pixels, e.g. 640x360, got `{text}`");
    let (w, h) = text.split_once('x').ok_or_else(bad)?;
    let (w, h) = (
        w.trim().parse::<u32>().map_err(|_| bad())?,
        h.trim().parse::<u32>().map_err(|_| bad())?,
    );
    if !(16..=4096).contains(&w) || !(16..=4096).contains(&h) {
        return Err(format!(
            "frame size {w}x{h} outside 16..=4096 pixels per side"
        ));
    }
    Ok((w, h))
}

/// Off-screen frames to add to a recording.
#[derive(Debug, Clone, Copy)]
pub struct RenderFrames {
    /// Policy steps between frames.
    pub every_steps: u64,
    /// Width and height in pixels.
    pub size_px: (u32, u32),
}

/// Renders all envs of `env` (grid view, MPC overlays of env 0) to PNG bytes.
struct FrameRenderer {
    renderer: mpcrl_app::render::Renderer,
    camera: mpcrl_app::render::OrbitCamera,
    options: mpcrl_app::render::ViewOptions,
    visual_body: Vec<usize>,
    frame: mpcrl_app::session::Frame,
    mode: mpcrl_learn::env::config::LandmarkMode,
    size_px: (u32, u32),
}

impl FrameRenderer {
    fn new(env: &ManagerEnv, cfg: &TaskConfig, size_px: (u32, u32)) -> anyhow::Result<Self> {
        let renderer =
            mpcrl_app::render::Renderer::headless().context("creating the off-screen renderer")?;
        let (visuals, visual_body) = mpcrl_app::session::visuals_of(env.model());
        let num_envs = u32::try_from(env.spec().num_envs).context("env count")?;
        let options = mpcrl_app::render::ViewOptions {
            all_envs: true,
            follow: false,
            ..Default::default()
        };
        let camera = mpcrl_app::render::overview_camera(num_envs, options.env_spacing_m);
        let frame = mpcrl_app::session::Frame {
            env_name: cfg.task.clone(),
            num_envs,
            control_dt_secs: f64::from(env.spec().step_dt_secs),
            bodies: Arc::new(visuals),
            term_names: Arc::new(env.reward_terms().names.clone()),
            ..Default::default()
        };
        Ok(Self {
            renderer,
            camera,
            options,
            visual_body,
            frame,
            mode: cfg.env.mpc.landmark_mode,
            size_px,
        })
    }

    fn png(&mut self, env: &ManagerEnv) -> anyhow::Result<Vec<u8>> {
        mpcrl_app::session::write_learn_frame(
            env,
            self.mode,
            &self.visual_body,
            0,
            &mut self.frame,
        );
        let scene = mpcrl_app::render::scene_from_frame(&self.frame, &self.camera, &self.options);
        self.renderer
            .render(&scene, self.size_px.0, self.size_px.1)?;
        let image = self.renderer.read_back()?;
        let mut png = Vec::new();
        image
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .context("encoding a frame as PNG")?;
        Ok(png)
    }
}

/// Runs `steps` policy steps of `cfg` (zero actions, or the deterministic actions of
/// `checkpoint`) and records them to `output` with deterministic recorder options; with
/// `render`, off-screen frames of all envs are added; with `rerun`, the steps also go to a rerun
/// sink (a rerun failure is reported once and the rollout goes on).
pub fn record_rollout(
    cfg: &TaskConfig,
    checkpoint: Option<&Path>,
    steps: u64,
    output: &Path,
    render: Option<RenderFrames>,
    rerun: Option<&mpcrl_app::rerun_sink::RerunOptions>,
) -> anyhow::Result<RecordingSummary> {
    let mut env = ManagerEnv::new(cfg).context("building the environment")?;
    let runner = match checkpoint {
        Some(ck) => {
            let runner = mpcrl_learn::env::train::load_policy(ck)
                .with_context(|| format!("loading checkpoint {}", ck.display()))?;
            mpcrl_learn::env::train::check_policy_fits(&env, &runner, ck)?;
            Some(runner)
        }
        None => None,
    };
    let mut frames = match render {
        Some(r) => Some((FrameRenderer::new(&env, cfg, r.size_px)?, r.every_steps)),
        None => None,
    };
    let handle = McapHandle::create(output, &env, cfg, RecorderOptions::deterministic(), None)?;
    env.add_hook(Box::new(handle.hook()));
    let sink = rerun.map(mpcrl_app::rerun_sink::RerunSink::open);
    if let Some(sink) = &sink {
        env.add_hook(Box::new(sink.hook()));
    }
    env.reset_all(cfg.agent.seed);
    let n = env.spec().num_envs;
    let zeros = vec![0.0f32; n * env.spec().action_dim];
    for _ in 0..steps {
        let actions = match &runner {
            Some(r) => {
                let obs = env.observations("actor").unwrap_or(&[]).to_vec();
                r.act_inference(&obs, n).context("policy inference")?
            }
            None => zeros.clone(),
        };
        env.step(&actions);
        handle.check()?;
        if let Some((fr, every)) = frames.as_mut() {
            let step = env.global_step();
            if step % *every == 0 {
                let png = fr.png(&env)?;
                handle.log_frame_png(step, &png)?;
            }
        }
    }
    drop(env);
    if let Some(sink) = sink {
        // A failure was already reported once on stderr; the MCAP recording is still finished.
        let _ = sink.finish();
    }
    handle.finish()
}

/// The recorder shared between the [`McapHook`] inside an env and the code that owns the run.
struct Shared {
    recorder: Option<Recorder>,
    /// The first write error; later steps are skipped once one happened.
    error: Option<RecordingError>,
    step_dt_ns: u64,
    bodies_per_env: usize,
    /// Envs `0..recorded_envs` are written.
    recorded_envs: usize,
    positions: Vec<f32>,
    orientations: Vec<f32>,
}

/// Owner side of a recording attached to an env: write iteration metrics and events, check for
/// write errors, and finish the file.
#[derive(Clone)]
pub struct McapHandle {
    shared: Arc<Mutex<Shared>>,
}

impl std::fmt::Debug for McapHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapHandle").finish_non_exhaustive()
    }
}

impl McapHandle {
    /// Creates `path` with a header describing `env` and `cfg` (resolved config, seed, bodies,
    /// reward terms). Only the first `max_envs` envs are recorded (all when `None`): a training
    /// run of hundreds of envs records a few of them at every step.
    pub fn create(
        path: &Path,
        env: &ManagerEnv,
        cfg: &TaskConfig,
        options: RecorderOptions,
        max_envs: Option<usize>,
    ) -> anyhow::Result<Self> {
        let num_envs = env.spec().num_envs;
        let recorded_envs = max_envs.map_or(num_envs, |m| m.clamp(1, num_envs.max(1)));
        let model = env.model();
        let terms = env.reward_terms();
        let config_toml = tasks::to_toml_string(cfg).context("serialising the resolved config")?;
        // The f32 step (0.02) widened to f64 reads 0.0199999995…; keep microsecond precision.
        let step_dt_secs = (f64::from(env.spec().step_dt_secs) * 1e6).round() / 1e6;
        let header = RunHeader {
            task: cfg.task.clone(),
            config_toml,
            seeds: vec![cfg.agent.seed],
            num_envs: u32::try_from(recorded_envs).context("env count")?,
            dt_secs: step_dt_secs,
            git_rev: option_env!("MPCRL_GIT_REV").unwrap_or_default().to_string(),
            body_names: model.bodies.iter().map(|b| b.name.clone()).collect(),
            term_names: terms.names.clone(),
            term_weights: terms.weights.clone(),
            extra: [("total_envs".to_string(), num_envs.to_string())]
                .into_iter()
                .collect(),
        };
        let recorder = Recorder::create_with_options(path, header, options)
            .with_context(|| format!("creating recording {}", path.display()))?;
        let shared = Shared {
            recorder: Some(recorder),
            error: None,
            step_dt_ns: (step_dt_secs * 1e9).round() as u64,
            bodies_per_env: model.bodies.len(),
            recorded_envs,
            positions: Vec::new(),
            orientations: Vec::new(),
        };
        Ok(Self {
            shared: Arc::new(Mutex::new(shared)),
        })
    }

    /// The hook to add to the env with [`ManagerEnv::add_hook`].
    pub fn hook(&self) -> McapHook {
        McapHook {
            shared: Arc::clone(&self.shared),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Shared> {
        self.shared
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Fails with the first write error of the hook, if any.
    pub fn check(&self) -> anyhow::Result<()> {
        let mut s = self.lock();
        match s.error.take() {
            Some(e) => Err(anyhow::Error::new(e).context("writing the recording")),
            None => Ok(()),
        }
    }

    /// Writes one training iteration's metrics at sim time `global_step · dt` and closes the chunk
    /// (iteration boundaries are where a killed run should lose the least).
    pub fn log_iteration(
        &self,
        global_step: u64,
        metrics: &IterationMetrics,
    ) -> anyhow::Result<()> {
        let mut s = self.lock();
        let t = global_step.saturating_mul(s.step_dt_ns);
        if let Some(rec) = s.recorder.as_mut() {
            rec.log_iteration(t, metrics)?;
            rec.flush()?;
        }
        Ok(())
    }

    /// Writes a rendered PNG frame at sim time `global_step · dt` (`/render/frame`).
    pub fn log_frame_png(&self, global_step: u64, png: &[u8]) -> anyhow::Result<()> {
        let mut s = self.lock();
        let t = global_step.saturating_mul(s.step_dt_ns);
        if let Some(rec) = s.recorder.as_mut() {
            rec.log_frame_png(t, "world", png)?;
        }
        Ok(())
    }

    /// Writes an event at sim time `global_step · dt`.
    pub fn log_event(&self, global_step: u64, event: &Event) -> anyhow::Result<()> {
        let mut s = self.lock();
        let t = global_step.saturating_mul(s.step_dt_ns);
        if let Some(rec) = s.recorder.as_mut() {
            rec.log_event(t, event)?;
        }
        Ok(())
    }

    /// Finishes the file (summary, index) and returns what was written.
    pub fn finish(self) -> anyhow::Result<RecordingSummary> {
        let mut s = self.lock();
        if let Some(e) = s.error.take() {
            return Err(anyhow::Error::new(e).context("writing the recording"));
        }
        let rec = s
            .recorder
            .take()
            .context("the recording was already finished")?;
        Ok(rec.finish()?)
    }
}

/// A [`StepHook`] that writes every policy step of an env to MCAP: body poses of all envs,
/// reward terms (raw values and weights), MPC plans when the MPC solved, and reset events.
pub struct McapHook {
    shared: Arc<Mutex<Shared>>,
}

impl McapHook {
    /// Runs `log` on the shared writer unless an earlier write failed; keeps the first error.
    fn log_with(&self, log: impl FnOnce(&mut Shared) -> Result<(), RecordingError>) {
        let mut s = self
            .shared
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if s.error.is_some() {
            return;
        }
        if let Err(e) = log(&mut s) {
            s.error = Some(e);
        }
    }
}

impl StepHook for McapHook {
    fn post_step(&mut self, view: &StepView<'_>) {
        self.log_with(|s| s.log_step(view));
    }

    /// The plans solved when the envs were initialised (at t = 0): time-aligned landmarks
    /// read them for the first 0.7 s, so a replay needs them to rebuild the same landmarks.
    fn post_reset_all(&mut self, view: &StepView<'_>) {
        self.log_with(|s| s.log_initial_plans(view));
    }
}

impl Shared {
    fn log_initial_plans(&mut self, view: &StepView<'_>) -> Result<(), RecordingError> {
        let t = view.global_step.saturating_mul(self.step_dt_ns);
        let num_envs = self.recorded_envs.min(view.sim.num_envs());
        let Some(rec) = self.recorder.as_mut() else {
            return Ok(());
        };
        if let (true, Some(histories)) = (view.mpc_solved, view.plans) {
            log_plans(rec, t, view, histories.get(..num_envs).unwrap_or(histories))?;
        }
        Ok(())
    }

    fn log_step(&mut self, view: &StepView<'_>) -> Result<(), RecordingError> {
        // Steps are numbered from 1 after `step`; the state after step s is at time s·dt.
        let t = view.global_step.saturating_mul(self.step_dt_ns);
        let num_envs = self.recorded_envs.min(view.sim.num_envs());
        self.positions.clear();
        self.orientations.clear();
        for env in 0..num_envs {
            let poses = view.sim.body_poses(env).unwrap_or(&[]);
            for b in 0..self.bodies_per_env {
                let p = poses.get(b).copied().unwrap_or_default();
                self.positions.extend_from_slice(&p.translation_m);
                self.orientations.extend_from_slice(&p.rotation_xyzw);
            }
        }
        let Some(rec) = self.recorder.as_mut() else {
            return Ok(());
        };
        rec.log_bodies(t, &self.positions, &self.orientations)?;
        let terms = view.terms.num_terms();
        let raw = view
            .terms
            .raw
            .get(..num_envs * terms)
            .unwrap_or(&view.terms.raw);
        rec.log_reward_terms(t, raw, &view.terms.weights)?;
        if let (true, Some(histories)) = (view.mpc_solved, view.plans) {
            log_plans(rec, t, view, histories.get(..num_envs).unwrap_or(histories))?;
        }
        let ids: Vec<u32> = view
            .reset_envs
            .iter()
            .filter(|e| **e < num_envs)
            .filter_map(|e| u32::try_from(*e).ok())
            .collect();
        if !ids.is_empty() {
            rec.log_event(t, &Event::reset(&ids))?;
        }
        Ok(())
    }
}

/// Writes the newest plan of every env that has one. States are `[c (m), l (kg·m/s),
/// k (kg·m²/s)]`; stage 0 is the measured centroidal state at the solve, stages 1…N the plan;
/// inputs are the planned foot forces `[left f, right f]` (N); status, iterations and residual
/// come from the planner's last solve.
fn log_plans(
    rec: &mut Recorder,
    t: u64,
    view: &StepView<'_>,
    histories: &[mpcrl_learn::env::plan::PlanHistory],
) -> Result<(), RecordingError> {
    const NX: usize = 9;
    const NU: usize = 6;
    let solves = view.mpc_plans.unwrap_or(&[]);
    let mut status = Vec::new();
    let mut iterations = Vec::new();
    let mut residual = Vec::new();
    let mut env_ids = Vec::new();
    let mut states = Vec::new();
    let mut inputs = Vec::new();
    let mut horizon = None;
    for (env, h) in histories.iter().enumerate() {
        let (Some(plan), Some(sensors)) = (h.latest(), view.sim.sensors(env)) else {
            continue;
        };
        let n = plan.horizon();
        if *horizon.get_or_insert(n) != n {
            continue;
        }
        let Ok(id) = u32::try_from(env) else { continue };
        env_ids.push(id);
        let solve = solves.get(env);
        status.push(solve.map_or(SolveStatus::Unspecified, |p| recorded_status(p.status)));
        iterations.push(solve.map_or(0, |p| p.iterations));
        residual.push(solve.map_or(f32::NAN, |p| p.residual));
        states.extend_from_slice(&sensors.com_world_m);
        states.extend_from_slice(&sensors.linear_momentum_world_kgmps);
        states.extend_from_slice(&sensors.angular_momentum_com_world_kgm2ps);
        let mass_kg = sensors.total_mass_kg;
        for k in 0..n {
            let c = plan.com_m.get(k).copied().unwrap_or([f32::NAN; 3]);
            let v = plan.vel_m_s.get(k).copied().unwrap_or([f32::NAN; 3]);
            let l = plan.ang_mom.get(k).copied().unwrap_or([f32::NAN; 3]);
            states.extend_from_slice(&c);
            states.extend_from_slice(&[v[0] * mass_kg, v[1] * mass_kg, v[2] * mass_kg]);
            states.extend_from_slice(&l);
        }
        for k in 0..n {
            let f = plan
                .foot_forces_n
                .get(k)
                .copied()
                .unwrap_or([[f32::NAN; 3]; 2]);
            inputs.extend_from_slice(&f[0]);
            inputs.extend_from_slice(&f[1]);
        }
    }
    let Some(n) = horizon else { return Ok(()) };
    let batch = PlanBatch {
        horizon: u32::try_from(n).unwrap_or(u32::MAX),
        state_dim: NX as u32,
        input_dim: NU as u32,
        num_landmarks: 0,
        env_ids: &env_ids,
        predicted_states: &states,
        predicted_inputs: &inputs,
        landmarks: &[],
        status: &status,
        iterations: &iterations,
        // π^n MPC reports one combined (primal + dual) residual; it is written as the primal one.
        primal_residual: &residual,
        dual_residual: &vec![f32::NAN; env_ids.len()],
    };
    rec.log_mpc_plans(t, &batch)
}

/// The recording's status code of a planner status.
fn recorded_status(s: mpcrl_mpc::SolveStatus) -> SolveStatus {
    match s {
        mpcrl_mpc::SolveStatus::Solved | mpcrl_mpc::SolveStatus::AlmostSolved => {
            SolveStatus::Solved
        }
        mpcrl_mpc::SolveStatus::MaxIterations => SolveStatus::MaxIterations,
        mpcrl_mpc::SolveStatus::Infeasible => SolveStatus::Infeasible,
        mpcrl_mpc::SolveStatus::NumericalError => SolveStatus::NumericalError,
    }
}
