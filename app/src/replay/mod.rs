//! Replay of recordings: open an MCAP written by `mpcrl record` / `mpcrl train`, index it by
//! control step, and produce for any step the same immutable [`Frame`] the live session
//! publishes (body poses of every env, the selected env's MPC plan with landmarks and planned
//! contact forces, reward terms, landmark rewards, solver status).
//!
//! Geometry comes from the resolved task config stored in the recording: the same task/robot
//! gives the same [`visuals_of`], so the replayed robot looks exactly like the live one. What a
//! recording does not hold is reported in [`Replay::warnings`] and left empty in the frames
//! (a degraded replay), never invented:
//!
//! - the plan overlay is rebuilt from `/mpc/plan` through the learn crate's own
//!   [`PlanHistory::landmark_targets`], so landmark positions and weights are those of the live
//!   env; the CoM the landmark errors are measured from is the one recorded at the last solve
//!   (stage 0 of the newest plan), because `/sim/bodies` holds body poses, not the CoM;
//! - planned forces are drawn at the foot sites computed from the recorded foot body poses;
//! - footholds (landing targets) and measured contact forces are not recorded by
//!   `mpcrl record` (schema 1.0), so replays show neither.
//!
//! [`render`] writes PNGs of a recorded run (`mpcrl render run.mcap`).

pub mod render;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Quat, Vec3};
use mpcrl_learn::env::config::{LandmarkMode, TaskConfig};
use mpcrl_learn::env::plan::{Landmarks, PlanHistory, PlanQuantity, PlanRecord};
use mpcrl_recordings::schema::{self, topic};
use mpcrl_recordings::{Payload, Reader, RecordingError, RunInfo, Survival};

use crate::render::{Pose, Rgba, Shape};
use crate::session::{BodyVisual, Frame, Landmark, SolverView, visuals_of};

/// Width σ of the CoM landmark reward `exp(−e²/σ²)` the inspector shows, as in the live
/// session (`session::learn_env`: the `mpc_com` term's σ = 1 m).
pub const COM_LANDMARK_SIGMA_M: f32 = 1.0;

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file could not be read (missing, not MCAP, corrupt, newer schema); names the file.
    #[error("replay: cannot read recording {path}: {cause}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the reader said (in the message, not chained, so CLIs print it once).
        cause: Box<RecordingError>,
    },
    /// The recording holds no `/sim/bodies` message, so there is nothing to show.
    #[error(
        "replay: recording {path} has no {topic} messages (expected one per control step; channels found: {channels})"
    )]
    NoBodies {
        /// The file.
        path: PathBuf,
        /// The topic that is missing.
        topic: &'static str,
        /// Topics that are in the file.
        channels: String,
    },
    /// A message's arrays do not match its declared shape.
    #[error(
        "replay: recording {path}, topic {topic} at t = {log_time_ns} ns: field {field} has {found} values, expected {expected}"
    )]
    Shape {
        /// The file.
        path: PathBuf,
        /// Topic.
        topic: &'static str,
        /// Log time of the message.
        log_time_ns: u64,
        /// Field.
        field: &'static str,
        /// Values found.
        found: usize,
        /// Values expected.
        expected: usize,
    },
    /// A step index outside the recording.
    #[error("replay: step index {index} outside the recording {path} (0..{len})")]
    NoSuchStep {
        /// The file.
        path: PathBuf,
        /// Index asked for.
        index: usize,
        /// Steps held.
        len: usize,
    },
}

/// One recorded control step.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedStep {
    /// Control step (log time / dt).
    pub step: u64,
    /// Position of this step among the file's `/sim/bodies` messages (0, 1, …).
    pub ordinal: u64,
    /// Log time in ns (= sim time).
    pub log_time_ns: u64,
    /// Positions `[env][body][xyz]`.
    pub position_m: Vec<f32>,
    /// Orientations `[env][body][xyzw]`.
    pub orientation_xyzw: Vec<f32>,
    /// Raw reward terms `[env][term]` (empty when not recorded at this step).
    pub term_raw: Vec<f32>,
    /// Term weights in force.
    pub term_weights: Vec<f32>,
    /// Recorded landmark rewards `[env][landmark]`, with the landmark count.
    pub landmark_rewards: Option<(u32, Vec<f32>)>,
}

/// One recorded plan of one env.
#[derive(Debug, Clone, PartialEq)]
struct EnvPlan {
    step: u64,
    /// Stage-0 state (measured CoM at the solve).
    com0_m: [f32; 3],
    record: PlanRecord,
    status: i32,
    iterations: u32,
}

/// What an event was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplayEventKind {
    /// Envs were reset.
    Reset,
    /// A push.
    Push,
    /// A parameter edit.
    ParamEdit,
    /// A checkpoint was written.
    Checkpoint,
    /// A NaN was detected.
    NanDetected,
    /// Another kind (a newer schema).
    Other,
}

/// An event of the recording, for the timeline.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayEvent {
    /// Control step.
    pub step: u64,
    /// Sim time.
    pub sim_time_secs: f64,
    /// Kind.
    pub kind: ReplayEventKind,
    /// Envs concerned.
    pub env_ids: Vec<u32>,
    /// One line for the timeline, e.g. `param_edit env.rewards.x.weight 1 -> 2`.
    pub text: String,
}

/// One recorded PPO iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayIteration {
    /// Control step it was logged at.
    pub step: u64,
    /// The metrics.
    pub metrics: schema::IterationMetrics,
}

/// Foot site of the recorded model: its body and the site's pose in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FootSite {
    body: usize,
    body_from_site: Pose,
}

/// MPC settings needed to rebuild landmarks.
#[derive(Debug, Clone, PartialEq)]
struct MpcSettings {
    landmarks: Landmarks,
    mode: LandmarkMode,
    history_len: usize,
    plan_dt_secs: f32,
}

/// A recording indexed by control step.
#[derive(Debug, Clone)]
pub struct Replay {
    path: PathBuf,
    run: RunInfo,
    survival: Survival,
    warnings: Vec<String>,
    config: Option<TaskConfig>,
    bodies: Arc<Vec<BodyVisual>>,
    visual_body: Vec<usize>,
    body_names: Vec<String>,
    bodies_per_env: usize,
    term_names: Arc<Vec<String>>,
    num_envs: u32,
    step_dt_secs: f64,
    steps: Vec<RecordedStep>,
    /// Per env, its plans in step order.
    plans: Vec<Vec<EnvPlan>>,
    /// Per env, the steps it was reset at.
    resets: Vec<Vec<u64>>,
    events: Vec<ReplayEvent>,
    iterations: Vec<ReplayIteration>,
    feet: Vec<FootSite>,
    mpc: Option<MpcSettings>,
    has_plan_channel: bool,
    recorded_steps: u64,
}

/// Default [`ReplayOptions::max_steps`]: 20 000 held steps (≈ 6 KB each for 4 biped envs with
/// plans, ≈ 120 MB; `app/README.md` "Design decisions").
pub const DEFAULT_MAX_STEPS: usize = 20_000;

/// How much of a recording a [`Replay`] holds in memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReplayOptions {
    /// Most steps held; a longer recording holds every 2nd, 4th, … step (the stride doubles
    /// whenever the count would exceed this), with the plans those steps need. Default
    /// [`DEFAULT_MAX_STEPS`].
    pub max_steps: usize,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        Self {
            max_steps: DEFAULT_MAX_STEPS,
        }
    }
}

/// The last of the sorted `steps` at or before `step`.
fn last_at_or_before(steps: &[u64], step: u64) -> Option<u64> {
    let n = steps.partition_point(|&r| r <= step);
    n.checked_sub(1).and_then(|i| steps.get(i)).copied()
}

/// Keeps, per env, the plans some held step's history needs (the last `cap` plans at or before
/// it, since the env's last reset) and every plan after the last held step (later steps may
/// need them).
fn prune_plans(plans: &mut [Vec<EnvPlan>], resets: &[Vec<u64>], held: &[RecordedStep], cap: usize) {
    let last_held = held.last().map_or(0, |s| s.step);
    for (env, list) in plans.iter_mut().enumerate() {
        let mut keep = vec![false; list.len()];
        let env_resets = resets.get(env).map_or(&[][..], Vec::as_slice);
        for s in held {
            let end = list.partition_point(|p| p.step <= s.step);
            let reset = last_at_or_before(env_resets, s.step);
            let after_reset = reset.map_or(0, |r| list.partition_point(|p| p.step < r));
            let start = end.saturating_sub(cap).max(after_reset).min(end);
            for k in keep.get_mut(start..end).into_iter().flatten() {
                *k = true;
            }
        }
        let mut i = 0;
        list.retain(|p| {
            let k = keep.get(i).copied().unwrap_or(true) || p.step > last_held;
            i += 1;
            k
        });
    }
}

fn pose_of(position: &[f32], orientation: &[f32]) -> Pose {
    match (position, orientation) {
        ([x, y, z, ..], [qx, qy, qz, qw, ..]) => Pose {
            translation_m: Vec3::new(*x, *y, *z),
            rotation: Quat::from_xyzw(*qx, *qy, *qz, *qw).normalize(),
        },
        _ => Pose::IDENTITY,
    }
}

/// A visual per body where the config cannot be used: a small grey sphere at each body origin.
fn fallback_visuals(names: &[String]) -> (Vec<BodyVisual>, Vec<usize>) {
    let visuals = names
        .iter()
        .enumerate()
        .map(|(i, n)| BodyVisual {
            name: if i == 0 { "pelvis".into() } else { n.clone() },
            shape: Shape::Sphere { radius_m: 0.05 },
            body_from_shape: Pose::IDENTITY,
            color: Rgba::rgb(0.6, 0.6, 0.65),
        })
        .collect();
    (visuals, (0..names.len()).collect())
}

fn event_kind(kind: i32) -> ReplayEventKind {
    match schema::EventKind::try_from(kind) {
        Ok(schema::EventKind::Reset) => ReplayEventKind::Reset,
        Ok(schema::EventKind::Push) => ReplayEventKind::Push,
        Ok(schema::EventKind::ParamEdit) => ReplayEventKind::ParamEdit,
        Ok(schema::EventKind::Checkpoint) => ReplayEventKind::Checkpoint,
        Ok(schema::EventKind::NanDetected) => ReplayEventKind::NanDetected,
        _ => ReplayEventKind::Other,
    }
}

fn event_text(e: &schema::Event, kind: ReplayEventKind) -> String {
    let envs = if e.env_ids.is_empty() {
        String::new()
    } else {
        format!(
            " env {}",
            e.env_ids
                .iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(",")
        )
    };
    match kind {
        ReplayEventKind::Reset => format!("reset{envs}"),
        ReplayEventKind::Push => format!("push{envs} {} {:?} N", e.name, e.vector),
        ReplayEventKind::ParamEdit => {
            format!("edit {} {} -> {}", e.name, e.previous_value, e.value)
        }
        ReplayEventKind::Checkpoint => format!("checkpoint {}", e.name),
        ReplayEventKind::NanDetected => format!("NaN in {}{envs}", e.name),
        ReplayEventKind::Other => format!("event {} {}{envs}", e.kind, e.name),
    }
}

/// A sim pose as a render pose (the session's `sim_env::to_pose` is private to the session).
fn sim_pose(p: &mpcrl_sim::Pose3) -> Pose {
    pose_of(&p.translation_m, &p.rotation_xyzw)
}

/// Index of the foot site whose name contains `side` (as the learn env picks its feet).
fn foot_site(model: &mpcrl_sim::RobotModel, side: &str) -> Option<FootSite> {
    model
        .foot_sites
        .iter()
        .filter_map(|&i| model.sites.get(i))
        .find(|s| s.name.to_ascii_lowercase().contains(side))
        .map(|s| FootSite {
            body: s.body,
            body_from_site: sim_pose(&s.body_from_site),
        })
}

impl Replay {
    /// Opens and indexes `path` (complete or truncated) with the default [`ReplayOptions`].
    /// Errors name the file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, ReplayError> {
        Self::open_with(path, &ReplayOptions::default())
    }

    /// Opens and indexes `path`, holding at most `options.max_steps` steps.
    pub fn open_with(path: impl AsRef<Path>, options: &ReplayOptions) -> Result<Self, ReplayError> {
        let path = path.as_ref().to_path_buf();
        let read_err = |cause| ReplayError::Read {
            path: path.clone(),
            cause: Box::new(cause),
        };
        let mut reader = Reader::open(&path).map_err(read_err)?;
        let run = reader.run().clone();
        let mut warnings = Vec::new();
        if run.schema_version != schema::SCHEMA_VERSION {
            warnings.push(format!(
                "recording schema {} (this build writes {}); unknown fields are skipped",
                run.schema_version,
                schema::SCHEMA_VERSION
            ));
        }
        let step_dt_secs = if run.dt_secs > 0.0 {
            run.dt_secs
        } else {
            warnings.push("run header has no dt_secs; assuming 0.02 s per control step".into());
            0.02
        };
        let dt_ns = (step_dt_secs * 1e9).round().max(1.0);
        let step_of = |t_ns: u64| (t_ns as f64 / dt_ns).round() as u64;

        // The stored config gives the geometry and the MPC settings.
        let config = if run.config_toml.trim().is_empty() {
            warnings.push("no resolved config in the run header: bodies drawn as spheres".into());
            None
        } else {
            match mpcrl_learn::env::tasks::from_toml_str(&run.config_toml, "recording config") {
                Ok(c) => Some(c),
                Err(e) => {
                    warnings.push(format!(
                        "stored config is not a task config ({e}): bodies drawn as spheres"
                    ));
                    None
                }
            }
        };
        let mpc = config.as_ref().filter(|c| c.env.mpc.enabled).map(|c| {
            let m = &c.env.mpc;
            MpcSettings {
                landmarks: Landmarks {
                    fractions: m.landmark_fractions.clone(),
                    alphas: m.landmark_alphas.clone(),
                },
                mode: m.landmark_mode,
                history_len: m.plan_history_len(step_dt_secs as f32),
                plan_dt_secs: m.params.dt_secs as f32,
            }
        });
        let plan_dt = mpc.as_ref().map_or(0.1, |m| m.plan_dt_secs);
        let history_cap = mpc.as_ref().map_or(1, |m| m.history_len);
        let num_envs = run.num_envs.max(1);
        let n_envs = num_envs as usize;
        let max_steps = options.max_steps.max(2);

        let mut body_names: Vec<String> = Vec::new();
        let mut term_names: Vec<String> = Vec::new();
        let mut steps: Vec<RecordedStep> = Vec::new();
        let mut plans: Vec<Vec<EnvPlan>> = vec![Vec::new(); n_envs];
        let mut resets: Vec<Vec<u64>> = vec![Vec::new(); n_envs];
        let mut events: Vec<ReplayEvent> = Vec::new();
        let mut iterations = Vec::new();
        let mut topics = std::collections::BTreeSet::new();
        let mut stride: u64 = 1;
        let mut ordinal: u64 = 0;
        while let Some(m) = reader.next_message().map_err(read_err)? {
            if !topics.contains(&m.channel.topic) {
                topics.insert(m.channel.topic.clone());
            }
            let t = m.log_time_ns;
            match m.payload(&path).map_err(read_err)? {
                Payload::BodyNames(n) => body_names = n.names,
                Payload::TermNames(n) => term_names = n.names,
                Payload::Bodies(b) => {
                    let expected = b.num_envs as usize * b.bodies_per_env as usize;
                    for (field, found, per) in [
                        ("position_m", b.position_m.len(), 3),
                        ("orientation_xyzw", b.orientation_xyzw.len(), 4),
                    ] {
                        if found != expected * per {
                            return Err(ReplayError::Shape {
                                path,
                                topic: topic::BODIES,
                                log_time_ns: t,
                                field,
                                found,
                                expected: expected * per,
                            });
                        }
                    }
                    if ordinal.is_multiple_of(stride) {
                        steps.push(RecordedStep {
                            step: step_of(t),
                            ordinal,
                            log_time_ns: t,
                            position_m: b.position_m,
                            orientation_xyzw: b.orientation_xyzw,
                            term_raw: Vec::new(),
                            term_weights: Vec::new(),
                            landmark_rewards: None,
                        });
                    }
                    ordinal += 1;
                    if steps.len() > max_steps {
                        // Hold every other step from here on (memory stays bounded).
                        stride *= 2;
                        steps.retain(|s| s.ordinal.is_multiple_of(stride));
                        prune_plans(&mut plans, &resets, &steps, history_cap);
                    } else if ordinal.is_multiple_of(4096) && stride > 1 {
                        prune_plans(&mut plans, &resets, &steps, history_cap);
                    }
                }
                // Reward terms and landmark rewards follow their step's bodies (same log time).
                Payload::RewardTerms(r) => {
                    if let Some(s) = steps.last_mut().filter(|s| s.log_time_ns == t) {
                        s.term_raw = r.raw;
                        s.term_weights = r.weights;
                    }
                }
                Payload::LandmarkRewards(l) => {
                    if let Some(s) = steps.last_mut().filter(|s| s.log_time_ns == t) {
                        s.landmark_rewards = Some((l.num_landmarks, l.reward));
                    }
                }
                Payload::MpcPlans(p) => {
                    Self::split_plans(&path, step_of(t), t, step_dt_secs, plan_dt, &p, &mut plans)?
                }
                Payload::Event(e) => {
                    let kind = event_kind(e.kind);
                    let step = step_of(t);
                    if kind == ReplayEventKind::Reset {
                        for &id in &e.env_ids {
                            if let Some(r) = resets.get_mut(id as usize) {
                                r.push(step);
                            }
                        }
                    }
                    events.push(ReplayEvent {
                        step,
                        sim_time_secs: t as f64 * 1e-9,
                        kind,
                        text: event_text(&e, kind),
                        env_ids: e.env_ids,
                    });
                }
                Payload::Iteration(metrics) => iterations.push(ReplayIteration {
                    step: step_of(t),
                    metrics,
                }),
                _ => {}
            }
        }
        if stride > 1 {
            prune_plans(&mut plans, &resets, &steps, history_cap);
            warnings.push(format!(
                "{ordinal} recorded steps: holding every {stride}th ({} steps, ReplayOptions::max_steps = {max_steps})",
                steps.len()
            ));
        }
        let survival = reader.survival().clone();
        if survival.truncated {
            warnings.push(format!(
                "recording is truncated (no footer): replaying the {} complete chunks",
                survival.complete_chunks
            ));
        }
        if steps.is_empty() {
            return Err(ReplayError::NoBodies {
                path,
                topic: topic::BODIES,
                channels: topics.into_iter().collect::<Vec<_>>().join(", "),
            });
        }
        let first = steps.first().map_or(0, |s| s.position_m.len());
        let bodies_per_env = first / 3 / n_envs;
        if body_names.len() != bodies_per_env {
            if !body_names.is_empty() {
                warnings.push(format!(
                    "{} names {} bodies but /sim/bodies holds {bodies_per_env} per env; using generic names",
                    topic::BODY_NAMES,
                    body_names.len()
                ));
            } else {
                warnings.push(format!(
                    "no {} channel; bodies are unnamed",
                    topic::BODY_NAMES
                ));
            }
            body_names = (0..bodies_per_env).map(|i| format!("body{i}")).collect();
        }
        if !topics.contains(topic::REWARD_TERMS) {
            warnings.push(format!(
                "no {} channel: no reward curves",
                topic::REWARD_TERMS
            ));
        }
        let model = config.as_ref().and_then(|c| {
            match mpcrl_learn::env::manager_env::robot_model(c.env.scene.robot) {
                Ok(m) if m.bodies.len() == bodies_per_env => Some(m),
                Ok(m) => {
                    warnings.push(format!(
                        "robot {} has {} bodies but the recording {bodies_per_env}: bodies drawn as spheres",
                        c.env.scene.robot.name(),
                        m.bodies.len()
                    ));
                    None
                }
                Err(e) => {
                    warnings.push(format!("robot model: {e}: bodies drawn as spheres"));
                    None
                }
            }
        });
        let (visuals, visual_body) = match &model {
            Some(m) => visuals_of(m),
            None => fallback_visuals(&body_names),
        };
        let feet: Vec<FootSite> = model
            .as_ref()
            .map(|m| {
                ["left", "right"]
                    .iter()
                    .filter_map(|s| foot_site(m, s))
                    .collect()
            })
            .unwrap_or_default();
        let has_plan_channel = topics.contains(topic::MPC_PLAN);
        if !has_plan_channel && mpc.is_some() {
            warnings.push(format!("no {} channel: no plan overlays", topic::MPC_PLAN));
        }
        Ok(Self {
            path,
            run,
            survival,
            warnings,
            config,
            bodies: Arc::new(visuals),
            visual_body,
            body_names,
            bodies_per_env,
            term_names: Arc::new(term_names),
            num_envs,
            step_dt_secs,
            steps,
            plans,
            resets,
            events,
            iterations,
            feet,
            mpc,
            has_plan_channel,
            recorded_steps: ordinal,
        })
    }

    fn split_plans(
        path: &Path,
        step: u64,
        log_time_ns: u64,
        step_dt_secs: f64,
        plan_dt_secs: f32,
        p: &schema::MpcPlans,
        out: &mut [Vec<EnvPlan>],
    ) -> Result<(), ReplayError> {
        let n = p.horizon as usize;
        let nx = p.state_dim as usize;
        let nu = p.input_dim as usize;
        let plans = p.env_ids.len();
        let shape = |field, found, expected| ReplayError::Shape {
            path: path.to_path_buf(),
            topic: topic::MPC_PLAN,
            log_time_ns,
            field,
            found,
            expected,
        };
        if p.predicted_states.len() != plans * (n + 1) * nx {
            return Err(shape(
                "predicted_states",
                p.predicted_states.len(),
                plans * (n + 1) * nx,
            ));
        }
        if p.predicted_inputs.len() != plans * n * nu {
            return Err(shape(
                "predicted_inputs",
                p.predicted_inputs.len(),
                plans * n * nu,
            ));
        }
        if nx < 3 {
            return Ok(());
        }
        // The step's env time, as the live env computes it (f32 step widened to f64).
        let solved_at_secs = step as f64 * f64::from(step_dt_secs as f32);
        for (i, &env) in p.env_ids.iter().enumerate() {
            let states = p
                .predicted_states
                .get(i * (n + 1) * nx..(i + 1) * (n + 1) * nx)
                .unwrap_or(&[]);
            let inputs = p
                .predicted_inputs
                .get(i * n * nu..(i + 1) * n * nu)
                .unwrap_or(&[]);
            let xyz = |k: usize, off: usize| -> [f32; 3] {
                let s = states.get(k * nx + off..k * nx + off + 3).unwrap_or(&[]);
                match s {
                    [a, b, c] => [*a, *b, *c],
                    _ => [f32::NAN; 3],
                }
            };
            let com0_m = xyz(0, 0);
            let com_m: Vec<[f32; 3]> = (1..=n).map(|k| xyz(k, 0)).collect();
            let ang_mom: Vec<[f32; 3]> = if nx >= 9 {
                (1..=n).map(|k| xyz(k, 6)).collect()
            } else {
                vec![[0.0; 3]; n]
            };
            let foot_forces_n: Vec<[[f32; 3]; 2]> = (0..n)
                .map(|k| {
                    let u = inputs.get(k * nu..(k + 1) * nu).unwrap_or(&[]);
                    match u {
                        [a, b, c, d, e, f, ..] => [[*a, *b, *c], [*d, *e, *f]],
                        _ => [[0.0; 3]; 2],
                    }
                })
                .collect();
            let record = PlanRecord {
                solved_at_secs,
                dt_secs: plan_dt_secs,
                ang_mom_rate: PlanRecord::rates_from(&ang_mom, plan_dt_secs),
                com_m,
                // l/m is not recoverable without the (randomised) mass; no overlay uses it.
                vel_m_s: vec![[0.0; 3]; n],
                ang_mom,
                foot_forces_n,
                landing_targets_m: [None, None],
            };
            let Some(list) = out.get_mut(env as usize) else {
                continue;
            };
            // A plan re-logged without a new solve is the same plan, not a new one.
            if list
                .last()
                .is_some_and(|l: &EnvPlan| l.record.com_m == record.com_m && l.com0_m == com0_m)
            {
                continue;
            }
            list.push(EnvPlan {
                step,
                com0_m,
                record,
                status: p.status.get(i).copied().unwrap_or(0),
                iterations: p.iterations.get(i).copied().unwrap_or(0),
            });
        }
        Ok(())
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The run header.
    pub fn run(&self) -> &RunInfo {
        &self.run
    }

    /// How much of the file was read (truncated files replay what they hold).
    pub fn survival(&self) -> &Survival {
        &self.survival
    }

    /// What this replay cannot show, one line each (empty for a complete replay).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The task config stored in the recording, if it parsed.
    pub fn config(&self) -> Option<&TaskConfig> {
        self.config.as_ref()
    }

    /// `/sim/bodies` messages in the file (≥ [`Replay::len`] when the replay holds every k-th).
    pub fn recorded_steps(&self) -> u64 {
        self.recorded_steps
    }

    /// Number of held control steps.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// True when no step is recorded (never for an opened replay).
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// Recorded envs.
    pub fn num_envs(&self) -> u32 {
        self.num_envs
    }

    /// Control period.
    pub fn step_dt_secs(&self) -> f64 {
        self.step_dt_secs
    }

    /// Body names of one env, as recorded.
    pub fn body_names(&self) -> &[String] {
        &self.body_names
    }

    /// Reward term names.
    pub fn term_names(&self) -> &[String] {
        &self.term_names
    }

    /// The recorded steps, in time order.
    pub fn steps(&self) -> &[RecordedStep] {
        &self.steps
    }

    /// The control step of index `index`.
    pub fn step_number(&self, index: usize) -> Option<u64> {
        self.steps.get(index).map(|s| s.step)
    }

    /// The index of control step `step`, or of the nearest recorded one before it.
    pub fn index_of_step(&self, step: u64) -> usize {
        match self.steps.binary_search_by_key(&step, |s| s.step) {
            Ok(i) => i,
            Err(i) => i.saturating_sub(1),
        }
    }

    /// Events, in time order.
    pub fn events(&self) -> &[ReplayEvent] {
        &self.events
    }

    /// PPO iterations logged in the recording.
    pub fn iterations(&self) -> &[ReplayIteration] {
        &self.iterations
    }

    /// Whether the recording has an `/mpc/plan` channel.
    pub fn has_plans(&self) -> bool {
        self.has_plan_channel
    }

    /// The plan history env `env` had after step `step`: its plans since its last reset, at
    /// most the configured history length.
    fn history_at(&self, env: u32, step: u64) -> (PlanHistory, Option<&EnvPlan>) {
        let cap = self.mpc.as_ref().map_or(1, |m| m.history_len);
        let mut h = PlanHistory::new(cap);
        let Some(list) = self.plans.get(env as usize) else {
            return (h, None);
        };
        let last_reset = self
            .resets
            .get(env as usize)
            .and_then(|r| last_at_or_before(r, step));
        let end = list.partition_point(|p| p.step <= step);
        let start = list.partition_point(|p| last_reset.is_some_and(|r| p.step < r));
        let live = list.get(start.min(end)..end).unwrap_or(&[]);
        let from = live.len().saturating_sub(cap);
        for p in live.get(from..).unwrap_or(&[]) {
            h.push(p.record.clone());
        }
        (h, live.last())
    }

    fn landmark_targets(&self, h: &PlanHistory, t_secs: f64) -> Vec<(f32, [f32; 3])> {
        let mut out = Vec::new();
        if let Some(m) = &self.mpc {
            h.landmark_targets(m.mode, &m.landmarks, PlanQuantity::Com, t_secs, &mut out);
        }
        out
    }

    /// Landmarks per env in the frames' `landmark_rewards` at step index `index`.
    pub fn landmarks_per_env(&self, index: usize) -> u32 {
        match self
            .steps
            .get(index)
            .and_then(|s| s.landmark_rewards.as_ref())
        {
            Some((n, _)) => *n,
            None if self.has_plan_channel => self
                .mpc
                .as_ref()
                .map_or(0, |m| u32::try_from(m.landmarks.alphas.len()).unwrap_or(0)),
            None => 0,
        }
    }

    /// Landmark rewards of env `env` at step index `index`: the recorded ones, or
    /// `exp(−e²/σ²)` of the rebuilt CoM landmarks with e measured from the CoM of the last solve.
    /// Empty for an unknown index or env.
    pub fn landmark_rewards_of(&self, index: usize, env: u32) -> Vec<f32> {
        let Some(s) = self.steps.get(index) else {
            return Vec::new();
        };
        if env >= self.num_envs {
            return Vec::new();
        }
        if let Some((n, r)) = &s.landmark_rewards {
            let n = *n as usize;
            let start = env as usize * n;
            return r.get(start..start + n).unwrap_or(&[]).to_vec();
        }
        let per_env = self.landmarks_per_env(index) as usize;
        if per_env == 0 {
            return Vec::new();
        }
        let t_secs = s.step as f64 * f64::from(self.step_dt_secs as f32);
        let (h, last) = self.history_at(env, s.step);
        let targets = self.landmark_targets(&h, t_secs);
        let com = last.map_or(Vec3::ZERO, |p| Vec3::from(p.com0_m));
        (0..per_env)
            .map(|l| {
                targets.get(l).map_or(0.0, |(_, t)| {
                    landmark_reward((com - Vec3::from(*t)).length())
                })
            })
            .collect()
    }

    /// The frame the live session would publish after the step at `index`, with `selected_env`
    /// selected (clamped to the recorded envs).
    pub fn frame_at(&self, index: usize, selected_env: u32) -> Result<Frame, ReplayError> {
        let s = self
            .steps
            .get(index)
            .ok_or_else(|| ReplayError::NoSuchStep {
                path: self.path.clone(),
                index,
                len: self.steps.len(),
            })?;
        let selected_env = selected_env.min(self.num_envs.saturating_sub(1));
        let nb = self.bodies_per_env;
        let world_from_body = |env: u32, body: usize| -> Pose {
            let i = env as usize * nb + body;
            pose_of(
                s.position_m.get(i * 3..i * 3 + 3).unwrap_or(&[]),
                s.orientation_xyzw.get(i * 4..i * 4 + 4).unwrap_or(&[]),
            )
        };
        let mut frame = Frame {
            env_name: self.run.task.clone(),
            step: s.step,
            sim_time_secs: s.log_time_ns as f64 * 1e-9,
            control_dt_secs: self.step_dt_secs,
            num_envs: self.num_envs,
            paused: true,
            speed: 1.0,
            selected_env,
            bodies: Arc::clone(&self.bodies),
            term_names: Arc::clone(&self.term_names),
            term_weights: s.term_weights.clone(),
            term_raw: s.term_raw.clone(),
            event_count: self.events.partition_point(|e| e.step <= s.step),
            ..Frame::default()
        };
        frame
            .body_poses
            .reserve(self.num_envs as usize * self.visual_body.len());
        for env in 0..self.num_envs {
            for &b in &self.visual_body {
                frame.body_poses.push(world_from_body(env, b));
            }
        }
        let t_secs = s.step as f64 * f64::from(self.step_dt_secs as f32);
        // Landmark rewards: recorded ones, else from the rebuilt landmarks of every env.
        frame.landmarks_per_env = self.landmarks_per_env(index);
        for env in 0..self.num_envs {
            frame
                .landmark_rewards
                .extend(self.landmark_rewards_of(index, env));
        }
        // The selected env's plan.
        let (h, last) = self.history_at(selected_env, s.step);
        if let (Some(latest), Some(last)) = (h.latest(), last) {
            let com = Vec3::from(last.com0_m);
            frame.plan.com_path_m = std::iter::once(com)
                .chain(latest.com_m.iter().map(|c| Vec3::from(*c)))
                .collect();
            if let Some(m) = &self.mpc {
                let stages = m.landmarks.stage_positions(latest.horizon());
                for (i, (alpha, target)) in
                    self.landmark_targets(&h, t_secs).into_iter().enumerate()
                {
                    let error_m = (com - Vec3::from(target)).length();
                    frame.plan.landmarks.push(Landmark {
                        stage: stages.get(i).map_or(0, |s| s.round() as u32 + 1),
                        position_m: Vec3::from(target),
                        weight: alpha,
                        error_m,
                        reward: landmark_reward(error_m),
                    });
                }
            }
            let forces = latest.forces_at(t_secs);
            for (foot, f) in self.feet.iter().zip(forces) {
                let at = world_from_body(selected_env, foot.body)
                    .compose(foot.body_from_site)
                    .translation_m;
                frame.plan.planned_forces_n.push((at, Vec3::from(f)));
            }
            let status = schema::SolveStatus::try_from(last.status)
                .map_or_else(|_| format!("status {}", last.status), |s| format!("{s:?}"));
            frame.solver = Some(SolverView {
                solver: format!(
                    "pi^n MPC (recorded at step {}; solve time not recorded)",
                    last.step
                ),
                status,
                iterations: last.iterations,
                solve_time_secs: f64::NAN,
            });
        }
        Ok(frame)
    }
}

/// The inspector's landmark reward `exp(−e²/σ²)`, σ = [`COM_LANDMARK_SIGMA_M`].
fn landmark_reward(error_m: f32) -> f32 {
    (-(error_m * error_m) / (COM_LANDMARK_SIGMA_M * COM_LANDMARK_SIGMA_M)).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_of_normalises_and_tolerates_short_slices() {
        let p = pose_of(&[1.0, 2.0, 3.0], &[0.0, 0.0, 0.0, 2.0]);
        assert_eq!(p.translation_m, Vec3::new(1.0, 2.0, 3.0));
        assert!((p.rotation.w - 1.0).abs() < 1e-6);
        assert_eq!(pose_of(&[1.0], &[]), Pose::IDENTITY);
    }

    #[test]
    fn landmark_reward_matches_hand_values() {
        assert!((landmark_reward(0.0) - 1.0).abs() < 1e-7);
        // exp(-0.25) = 0.7788007830714049
        assert!((landmark_reward(0.5) - 0.778_800_8).abs() < 1e-6);
    }
}
