//! The rerun SDK side of [`super::RerunSink`] (cargo feature `rerun`, on by default).
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use mpcrl_learn::env::manager_env::{StepHook, StepView};
use mpcrl_sim::{RobotModel, ShapeKind};
use re_sdk::{EntityPath, EntityPathPart, RecordingStream, RecordingStreamBuilder, TimeCell};
use re_sdk_types::archetypes::{
    Arrows3D, Boxes3D, Capsules3D, Cylinders3D, Ellipsoids3D, LineStrips3D, Points3D, Scalars,
    TextLog, Transform3D, ViewCoordinates,
};
use re_sdk_types::components::Color;
use re_sdk_types::datatypes::Quaternion;

use super::{
    APPLICATION_ID, RerunOptions, RerunSinkError, RerunTarget, iteration_scalars, parse_viewer_url,
};

/// How long the end of a run waits for the sink to drain (a viewer that went away must not hang
/// the run).
const FLUSH_TIMEOUT: Duration = Duration::from_secs(10);

/// Chunk batching of `.rrd` files: every flush writes one chunk (with its own Arrow schema) per
/// entity, so the SDK default (a flush every 200 ms) made a 16-env record run 12× its MCAP size;
/// files are not watched live, so flush every 2 s or 8 MiB (the viewer connection keeps the SDK's
/// low-latency default).
const FILE_BATCHING: re_sdk::log::ChunkBatcherConfig = re_sdk::log::ChunkBatcherConfig {
    flush_tick: Duration::from_secs(2),
    flush_num_bytes: 8 * 1024 * 1024,
    ..re_sdk::log::ChunkBatcherConfig::DEFAULT
};

/// Entity paths of one logged env, built once from the model.
struct EnvPaths {
    bodies: Vec<EntityPath>,
    com_path: EntityPath,
    footholds: EntityPath,
    iterations: EntityPath,
    residual: EntityPath,
    planned_forces: EntityPath,
    contact_forces: EntityPath,
    reward_terms: Vec<EntityPath>,
    reward_total: EntityPath,
}

fn path(parts: &[&str]) -> EntityPath {
    EntityPath::new(parts.iter().map(|p| EntityPathPart::new(*p)).collect())
}

impl EnvPaths {
    fn new(env: usize, model: &RobotModel, term_names: &[String]) -> Self {
        let e = env.to_string();
        let e = e.as_str();
        Self {
            bodies: model
                .bodies
                .iter()
                .map(|b| path(&["envs", e, "bodies", &b.name]))
                .collect(),
            com_path: path(&["envs", e, "mpc", "com_path"]),
            footholds: path(&["envs", e, "mpc", "footholds"]),
            iterations: path(&["envs", e, "mpc", "iterations"]),
            residual: path(&["envs", e, "mpc", "residual"]),
            planned_forces: path(&["envs", e, "mpc", "planned_forces"]),
            contact_forces: path(&["envs", e, "contact_forces"]),
            reward_terms: term_names
                .iter()
                .map(|t| path(&["envs", e, "reward", t]))
                .collect(),
            reward_total: path(&["envs", e, "reward", "total"]),
        }
    }
}

/// The state behind a sink and its hooks.
struct Inner {
    /// `None` once finished or switched off after a failure.
    rec: Option<RecordingStream>,
    target: String,
    max_envs: usize,
    force_scale_m_per_n: f32,
    /// Built on the first step (from the env's model and term names).
    envs: Vec<EnvPaths>,
    /// Foot indices `[left, right]` into `Sensors::feet` (the plan's force order).
    feet_left_right: Option<[usize; 2]>,
    /// Control step in integer ns (`sim_time` = global step × this).
    step_dt_ns: Option<u64>,
    /// The first failure, reported once.
    error: Option<String>,
}

impl Inner {
    /// Reports `e` once on stderr and switches the sink off; the run goes on.
    fn fail(&mut self, e: &RerunSinkError) {
        if self.error.is_none() {
            eprintln!("warning: rerun: {e}; rerun logging is off, the run goes on");
            tracing::warn!("rerun sink off: {e}");
            self.error = Some(e.to_string());
        }
        self.rec = None;
    }

    fn set_step_time(rec: &RecordingStream, global_step: u64, step_dt_ns: u64) {
        rec.set_time_sequence("step", i64::try_from(global_step).unwrap_or(i64::MAX));
        let ns = i64::try_from(global_step.saturating_mul(step_dt_ns)).unwrap_or(i64::MAX);
        rec.set_time("sim_time", TimeCell::from_duration_nanos(ns));
    }

    /// The stream and the number of logged envs for a log at `view`'s step: logs the static
    /// data on first use and sets the step's time. `None` once the stream is gone.
    fn begin(
        &mut self,
        view: &StepView<'_>,
    ) -> Result<Option<(RecordingStream, usize)>, RerunSinkError> {
        let Some(rec) = self.rec.clone() else {
            return Ok(None);
        };
        let num_envs = self.max_envs.min(view.sim.num_envs());
        if self.envs.is_empty() {
            self.first_step(&rec, view, num_envs)?;
        }
        let step_dt_ns = *self
            .step_dt_ns
            .get_or_insert_with(|| step_dt_ns(view.step_dt_secs));
        Self::set_step_time(&rec, view.global_step, step_dt_ns);
        Ok(Some((rec, num_envs)))
    }

    fn log_step(&mut self, view: &StepView<'_>) -> Result<(), RerunSinkError> {
        let Some((rec, num_envs)) = self.begin(view)? else {
            return Ok(());
        };
        let log = |entity: &EntityPath, a: &dyn re_sdk::AsComponents| {
            rec.log(entity.clone(), a)
                .map_err(|source| RerunSinkError::Log {
                    entity: entity.to_string(),
                    source,
                })
        };
        let terms = view.terms.num_terms();
        for (env, paths) in self.envs.iter().enumerate().take(num_envs) {
            let poses = view.sim.body_poses(env).unwrap_or(&[]);
            for (pose, entity) in poses.iter().zip(&paths.bodies) {
                log(
                    entity,
                    &Transform3D::from_translation_rotation(
                        pose.translation_m,
                        Quaternion::from_xyzw(pose.rotation_xyzw),
                    ),
                )?;
            }
            for (t, entity) in paths.reward_terms.iter().enumerate().take(terms) {
                if let Some(v) = view.terms.raw_value(env, t) {
                    log(entity, &Scalars::single(f64::from(v)))?;
                }
            }
            if let Some(r) = view.rewards.get(env) {
                log(&paths.reward_total, &Scalars::single(f64::from(*r)))?;
            }
            let Some(sensors) = view.sim.sensors(env) else {
                continue;
            };
            let feet_pos: Vec<[f32; 3]> = sensors.feet.iter().map(|f| f.pos_world_m).collect();
            let scale = self.force_scale_m_per_n;
            let measured: Vec<[f32; 3]> = sensors
                .feet
                .iter()
                .map(|f| f.contact_force_world_n.map(|c| c * scale))
                .collect();
            log(
                &paths.contact_forces,
                &Arrows3D::from_vectors(measured)
                    .with_origins(feet_pos.clone())
                    .with_colors([Color::from_rgb(230, 60, 50)]),
            )?;
            let plan = view.plans.and_then(|h| h.get(env)).and_then(|h| h.latest());
            let Some(plan) = plan else { continue };
            if let Some([left, right]) = self.feet_left_right {
                let forces = plan.forces_at(f64::from(sensors.time_secs));
                let origins: Vec<[f32; 3]> = [left, right]
                    .iter()
                    .filter_map(|i| feet_pos.get(*i).copied())
                    .collect();
                if origins.len() == 2 {
                    log(
                        &paths.planned_forces,
                        &Arrows3D::from_vectors(forces.map(|f| f.map(|c| c * scale)))
                            .with_origins(origins)
                            .with_colors([Color::from_rgb(60, 200, 90)]),
                    )?;
                }
            }
            if view.mpc_solved {
                log_solved_plan(&rec, paths, sensors.com_world_m, plan, view, env)?;
            }
        }
        let resets: Vec<String> = view
            .reset_envs
            .iter()
            .filter(|e| **e < num_envs)
            .map(|e| e.to_string())
            .collect();
        if !resets.is_empty() {
            let text = format!("reset env {}", resets.join(", "));
            log(&path(&["events"]), &TextLog::new(text))?;
        }
        Ok(())
    }

    /// The plans solved when the envs were initialised (t = 0), as the MCAP recorder writes
    /// them: one CoM path, footholds and solver scalars per env.
    fn log_initial_plans(&mut self, view: &StepView<'_>) -> Result<(), RerunSinkError> {
        if !view.mpc_solved {
            return Ok(());
        }
        let Some((rec, num_envs)) = self.begin(view)? else {
            return Ok(());
        };
        for (env, paths) in self.envs.iter().enumerate().take(num_envs) {
            let (Some(sensors), Some(plan)) = (
                view.sim.sensors(env),
                view.plans.and_then(|h| h.get(env)).and_then(|h| h.latest()),
            ) else {
                continue;
            };
            log_solved_plan(&rec, paths, sensors.com_world_m, plan, view, env)?;
        }
        Ok(())
    }

    /// Static data: view coordinates and every logged env's body shapes.
    fn first_step(
        &mut self,
        rec: &RecordingStream,
        view: &StepView<'_>,
        num_envs: usize,
    ) -> Result<(), RerunSinkError> {
        let model = view.sim.model();
        let log_static = |entity: &EntityPath, a: &dyn re_sdk::AsComponents| {
            rec.log_static(entity.clone(), a)
                .map_err(|source| RerunSinkError::Log {
                    entity: entity.to_string(),
                    source,
                })
        };
        log_static(&EntityPath::root(), &ViewCoordinates::RIGHT_HAND_Z_UP())?;
        self.envs = (0..num_envs)
            .map(|e| EnvPaths::new(e, model, &view.terms.names))
            .collect();
        for paths in &self.envs {
            for (body, entity) in model.bodies.iter().zip(&paths.bodies) {
                for (k, shape) in body.shapes.iter().filter(|s| s.visual).enumerate() {
                    let parts: Vec<EntityPathPart> = entity
                        .iter()
                        .cloned()
                        .chain([
                            EntityPathPart::new("shapes"),
                            EntityPathPart::new(k.to_string()),
                        ])
                        .collect();
                    let shape_path = EntityPath::new(parts);
                    let p = &shape.body_from_shape;
                    log_static(
                        &shape_path,
                        &Transform3D::from_translation_rotation(
                            p.translation_m,
                            Quaternion::from_xyzw(p.rotation_xyzw),
                        ),
                    )?;
                    let color = [srgb_color(shape.rgba)];
                    match shape.kind {
                        ShapeKind::Box { half_extents_m } => log_static(
                            &shape_path,
                            &Boxes3D::from_half_sizes([half_extents_m]).with_colors(color),
                        )?,
                        ShapeKind::Sphere { radius_m } => log_static(
                            &shape_path,
                            &Ellipsoids3D::from_radii([radius_m]).with_colors(color),
                        )?,
                        // rerun's capsule runs from its origin to +z·length; ours is centred.
                        ShapeKind::Capsule {
                            radius_m,
                            half_length_m,
                        } => log_static(
                            &shape_path,
                            &Capsules3D::from_lengths_and_radii([2.0 * half_length_m], [radius_m])
                                .with_translations([[0.0, 0.0, -half_length_m]])
                                .with_colors(color),
                        )?,
                        ShapeKind::Cylinder {
                            radius_m,
                            half_length_m,
                        } => log_static(
                            &shape_path,
                            &Cylinders3D::from_lengths_and_radii([2.0 * half_length_m], [radius_m])
                                .with_colors(color),
                        )?,
                    }
                }
            }
        }
        if let Some(sensors) = view.sim.sensors(0) {
            let find = |side: &str| {
                sensors
                    .feet
                    .iter()
                    .position(|f| f.site.to_ascii_lowercase().contains(side))
            };
            if let (Some(l), Some(r)) = (find("left"), find("right")) {
                self.feet_left_right = Some([l, r]);
            }
        }
        Ok(())
    }
}

/// The control step in integer ns, as the MCAP recorder computes it (the f32 step widened to
/// f64 and rounded to microseconds first).
fn step_dt_ns(step_dt_secs: f32) -> u64 {
    let secs = (f64::from(step_dt_secs) * 1e6).round() / 1e6;
    (secs * 1e9).round().max(0.0) as u64
}

/// Linear RGBA in [0, 1] → rerun's sRGB colour with linear alpha.
fn srgb_color(rgba: [f32; 4]) -> Color {
    let enc = |c: f32| {
        let c = c.clamp(0.0, 1.0);
        let s = if c <= 0.003_130_8 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        };
        (s * 255.0).round().clamp(0.0, 255.0) as u8
    };
    let a = (rgba[3].clamp(0.0, 1.0) * 255.0).round() as u8;
    Color::from_unmultiplied_rgba(enc(rgba[0]), enc(rgba[1]), enc(rgba[2]), a)
}

fn is_loopback(host: &str) -> bool {
    matches!(host, "127.0.0.1" | "localhost" | "[::1]")
}

/// A `rerun` executable on `PATH`, if any.
fn rerun_on_path() -> Option<PathBuf> {
    let paths = std::env::var_os("PATH")?;
    std::env::split_paths(&paths)
        .map(|d| d.join("rerun"))
        .find(|p| p.is_file())
}

/// Whether something accepts TCP connections on `127.0.0.1:port` (within 300 ms).
fn listening(port: u16) -> bool {
    let addr = std::net::SocketAddr::from(([127, 0, 0, 1], port));
    std::net::TcpStream::connect_timeout(&addr, Duration::from_millis(300)).is_ok()
}

/// Logs a learn env into rerun. Cheap to clone; every clone and every [`RerunHook`] feed the
/// same recording. See the module docs for the entity tree.
#[derive(Clone)]
pub struct RerunSink {
    inner: Arc<Mutex<Inner>>,
}

impl std::fmt::Debug for RerunSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = self.lock();
        f.debug_struct("RerunSink")
            .field("target", &s.target)
            .field("active", &s.rec.is_some())
            .finish_non_exhaustive()
    }
}

impl RerunSink {
    /// Opens the target; any failure (file not creatable, no viewer, bad address) is an error.
    pub fn try_open(options: &RerunOptions) -> Result<Self, RerunSinkError> {
        let target = options.target.to_string();
        let mut builder = RecordingStreamBuilder::new(APPLICATION_ID).default_enabled(true);
        if let Some(name) = &options.recording_name {
            builder = builder.recording_name(name.clone());
        }
        let open_err = |source| RerunSinkError::Open {
            target: target.clone(),
            source,
        };
        let rec = match &options.target {
            RerunTarget::Save { path } => builder
                .batcher_config(FILE_BATCHING)
                .save(path)
                .map_err(open_err)?,
            RerunTarget::Connect { url } => {
                let (host, port) = parse_viewer_url(url)?;
                if is_loopback(&host) && !listening(port) {
                    spawn_viewer(url, port)?;
                }
                builder.connect_grpc_opts(url.clone()).map_err(open_err)?
            }
        };
        // Wall-clock `log_time` would make two runs of one seed differ and costs 8 B per row;
        // `sim_time` and `step` are the timelines.
        rec.set_log_time_enabled(false);
        Ok(Self {
            inner: Arc::new(Mutex::new(Inner {
                rec: Some(rec),
                target,
                max_envs: options.max_envs.max(1),
                force_scale_m_per_n: options.force_scale_m_per_n,
                envs: Vec::new(),
                feet_left_right: None,
                step_dt_ns: None,
                error: None,
            })),
        })
    }

    /// Opens the target, or — on failure — reports the error once on stderr and returns a sink
    /// that logs nothing, so the run goes on (the recorder's policy).
    pub fn open(options: &RerunOptions) -> Self {
        match Self::try_open(options) {
            Ok(s) => s,
            Err(e) => {
                let mut inner = Inner {
                    rec: None,
                    target: options.target.to_string(),
                    max_envs: options.max_envs.max(1),
                    force_scale_m_per_n: options.force_scale_m_per_n,
                    envs: Vec::new(),
                    feet_left_right: None,
                    step_dt_ns: None,
                    error: None,
                };
                inner.fail(&e);
                Self {
                    inner: Arc::new(Mutex::new(inner)),
                }
            }
        }
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The [`StepHook`] to add to the env (`ManagerEnv::add_hook(Box::new(sink.hook()))`).
    pub fn hook(&self) -> RerunHook {
        RerunHook {
            inner: Arc::clone(&self.inner),
        }
    }

    /// Whether the sink still logs (false after a reported failure or `finish`).
    pub fn is_active(&self) -> bool {
        self.lock().rec.is_some()
    }

    /// Where the recording goes (`file run.rrd`, `viewer rerun+http://…`).
    pub fn target(&self) -> String {
        self.lock().target.clone()
    }

    /// The first failure, if one was reported.
    pub fn error(&self) -> Option<String> {
        self.lock().error.clone()
    }

    /// Logs named training scalars `train/<name>` at `iteration` (timeline `iteration`), global
    /// step `global_step` (timelines `step` and `sim_time`). Non-finite values are skipped.
    pub fn log_iteration_scalars(
        &self,
        iteration: u64,
        global_step: u64,
        scalars: &[(String, f64)],
    ) {
        let mut s = self.lock();
        let Some(rec) = s.rec.clone() else { return };
        Inner::set_step_time(&rec, global_step, s.step_dt_ns.unwrap_or(0));
        rec.set_time_sequence("iteration", i64::try_from(iteration).unwrap_or(i64::MAX));
        let mut result = Ok(());
        for (name, value) in scalars.iter().filter(|(_, v)| v.is_finite()) {
            let parts: Vec<EntityPathPart> = std::iter::once(EntityPathPart::new("train"))
                .chain(
                    name.split('/')
                        .filter(|p| !p.is_empty())
                        .map(EntityPathPart::new),
                )
                .collect();
            let entity = EntityPath::new(parts);
            if let Err(source) = rec.log(entity.clone(), &Scalars::single(*value)) {
                result = Err(RerunSinkError::Log {
                    entity: entity.to_string(),
                    source,
                });
                break;
            }
        }
        rec.disable_timeline("iteration");
        if let Err(e) = result {
            s.fail(&e);
        }
    }

    /// Logs one iteration's metrics (the same message the MCAP recording's `/learn/iteration`
    /// holds) as `train/<field>` and `train/<extra name>` curves.
    pub fn log_iteration(&self, global_step: u64, metrics: &mpcrl_recordings::IterationMetrics) {
        self.log_iteration_scalars(metrics.iteration, global_step, &iteration_scalars(metrics));
    }

    /// Logs a text event (`events`, e.g. a parameter edit `rewards.upright.weight 1 -> 2`) at
    /// global step `global_step`.
    pub fn log_event(&self, global_step: u64, text: &str) {
        let mut s = self.lock();
        let Some(rec) = s.rec.clone() else { return };
        Inner::set_step_time(&rec, global_step, s.step_dt_ns.unwrap_or(0));
        if let Err(source) = rec.log("events", &TextLog::new(text.to_string())) {
            s.fail(&RerunSinkError::Log {
                entity: "events".into(),
                source,
            });
        }
    }

    /// Drains and closes the recording (the `.rrd` gets its footer). Returns the first failure of
    /// the run, if any (already reported on stderr). Later logging is ignored.
    pub fn finish(&self) -> Result<(), RerunSinkError> {
        let mut s = self.lock();
        if let Some(rec) = s.rec.take() {
            if let Err(e) = rec.flush_with_timeout(FLUSH_TIMEOUT) {
                let err = RerunSinkError::Flush {
                    target: s.target.clone(),
                    message: e.to_string(),
                };
                s.fail(&err);
            }
            // Dropping the last stream handle finalises the file sink.
            drop(rec);
        }
        match &s.error {
            Some(message) => Err(RerunSinkError::Flush {
                target: s.target.clone(),
                message: message.clone(),
            }),
            None => Ok(()),
        }
    }
}

/// Spawns the `rerun` viewer on `PATH` bound to 127.0.0.1:`port` (the SDK's spawn would bind
/// every interface) and waits for it to listen.
fn spawn_viewer(url: &str, port: u16) -> Result<(), RerunSinkError> {
    let no_viewer = |reason: String| RerunSinkError::NoViewer {
        url: url.to_string(),
        port,
        reason,
    };
    let Some(exe) = rerun_on_path() else {
        return Err(no_viewer(
            "nothing listens there and no `rerun` binary is on PATH to spawn".into(),
        ));
    };
    std::process::Command::new(&exe)
        .args(["--bind", "127.0.0.1", "--port", &port.to_string()])
        .arg("--expect-data-soon")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .map_err(|e| no_viewer(format!("spawning {}: {e}", exe.display())))?;
    for _ in 0..50 {
        if listening(port) {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    Err(no_viewer(format!(
        "spawned {} but it did not listen on port {port} within 10 s",
        exe.display()
    )))
}

/// What a solve step logs for env `env`: the CoM path [measured CoM, planned CoM of stages
/// 1…N], the footholds and the solver's iterations and residual.
fn log_solved_plan(
    rec: &RecordingStream,
    paths: &EnvPaths,
    com_world_m: [f32; 3],
    plan: &mpcrl_learn::env::plan::PlanRecord,
    view: &StepView<'_>,
    env: usize,
) -> Result<(), RerunSinkError> {
    let log = |entity: &EntityPath, a: &dyn re_sdk::AsComponents| {
        rec.log(entity.clone(), a)
            .map_err(|source| RerunSinkError::Log {
                entity: entity.to_string(),
                source,
            })
    };
    let strip: Vec<[f32; 3]> = std::iter::once(com_world_m)
        .chain(plan.com_m.iter().copied())
        .collect();
    log(
        &paths.com_path,
        &LineStrips3D::new([strip]).with_colors([Color::from_rgb(40, 200, 220)]),
    )?;
    let footholds: Vec<[f32; 3]> = plan.landing_targets_m.iter().flatten().copied().collect();
    log(
        &paths.footholds,
        &Points3D::new(footholds)
            .with_radii([0.03f32])
            .with_colors([Color::from_rgb(240, 240, 240)]),
    )?;
    if let Some(solve) = view.mpc_plans.and_then(|p| p.get(env)) {
        log(
            &paths.iterations,
            &Scalars::single(f64::from(solve.iterations)),
        )?;
        if solve.residual.is_finite() {
            log(&paths.residual, &Scalars::single(f64::from(solve.residual)))?;
        }
    }
    Ok(())
}

/// The [`StepHook`] side of a [`RerunSink`].
pub struct RerunHook {
    inner: Arc<Mutex<Inner>>,
}

impl RerunHook {
    /// Runs `log` while the stream is open; a failure is reported once and closes it.
    fn log_with(&self, log: impl FnOnce(&mut Inner) -> Result<(), RerunSinkError>) {
        let mut s = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        if s.rec.is_none() {
            return;
        }
        if let Err(e) = log(&mut s) {
            s.fail(&e);
        }
    }
}

impl StepHook for RerunHook {
    fn post_step(&mut self, view: &StepView<'_>) {
        self.log_with(|s| s.log_step(view));
    }

    fn post_reset_all(&mut self, view: &StepView<'_>) {
        self.log_with(|s| s.log_initial_plans(view));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_time_matches_the_recorder_and_colors_are_srgb() {
        // 0.02 s as f32 is 0.0199999995…; the recorder writes 20 ms exactly.
        assert_eq!(step_dt_ns(0.02), 20_000_000);
        // sRGB encoding of linear 0.5 is 0.7354 → 188; 0 and 1 are fixed points.
        assert_eq!(
            srgb_color([0.5, 0.0, 1.0, 0.5]),
            Color::from_unmultiplied_rgba(188, 0, 255, 128)
        );
    }
}
