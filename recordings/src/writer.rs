//! The streaming [`Recorder`]: chunked, zstd-compressed MCAP that survives SIGKILL.
//!
//! Chunks are built in memory and written whole when they close (the MCAP writer runs with
//! seeking disabled, so no placeholder chunk length is ever left on disk), straight to the file
//! without a user-space buffer. A chunk closes when it reaches [`RecorderOptions::chunk_size_bytes`],
//! when it spans [`RecorderOptions::max_chunk_sim_ns`] of sim time or
//! [`RecorderOptions::max_chunk_wall_secs`] of wall time, and on every [`Recorder::flush`]. A process
//! killed at any moment therefore leaves every closed chunk readable.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use foxglove::Encode;
use foxglove::messages as fg;
use prost::Message;

use crate::error::RecordingError;
use crate::schema::{self, topic};
use crate::schema::{
    BodyNames, BodyStates, Event, IterationMetrics, LandmarkRewards, MpcPlans, RewardTerms,
    SolveStatus, TermNames,
};

/// Name of the MCAP metadata record holding the [`RunHeader`].
pub const RUN_METADATA: &str = "run";
/// Name of the attachment holding the resolved config.
pub const CONFIG_ATTACHMENT: &str = "config.toml";

/// What a recording is of: written once, as the `run` metadata record (and `config.toml` attachment).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunHeader {
    /// Registered task name, e.g. `humanoid-walk`.
    pub task: String,
    /// The resolved config as TOML text.
    pub config_toml: String,
    /// Seeds of the run (master seed first).
    pub seeds: Vec<u64>,
    /// Number of envs; every per-env array is `num_envs` rows.
    pub num_envs: u32,
    /// Control step in seconds.
    pub dt_secs: f64,
    /// Git revision of the code that wrote the file (empty if unknown).
    pub git_rev: String,
    /// Body names of one env, in the order of the body arrays (latched on `/sim/body_names`).
    pub body_names: Vec<String>,
    /// Reward term names, in the column order of the reward arrays (latched on `/learn/term_names`).
    pub term_names: Vec<String>,
    /// Initial reward term weights, one per term.
    pub term_weights: Vec<f32>,
    /// Further `key = value` pairs for the metadata record.
    pub extra: BTreeMap<String, String>,
}

/// Tuning of the [`Recorder`]; every field has a documented default.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderOptions {
    /// Close a chunk once its uncompressed size exceeds this many bytes. Default 1 MiB.
    pub chunk_size_bytes: u64,
    /// Close a chunk once it spans this much sim time (ns). Default 1 s (50 control steps at 50 Hz).
    pub max_chunk_sim_ns: u64,
    /// Close a chunk once it has been open this long in wall time (s); `None` disables. Default 2 s.
    /// Disable it (with `wall_clock_publish_time = false`) for byte-identical files.
    pub max_chunk_wall_secs: Option<f64>,
    /// zstd level. Default 3.
    pub zstd_level: u32,
    /// Write the wall clock (ns since the Unix epoch) as `publish_time`; otherwise `publish_time` =
    /// `log_time`. Default true.
    pub wall_clock_publish_time: bool,
    /// Envs whose bodies [`Recorder::log_bodies`] also writes as Foxglove `FrameTransforms` on
    /// `/tf` (frames `env{e}/{body}` under `world`). Default: none (the packed `/sim/bodies` is the
    /// canonical store; a transform per body costs ≈ 100 B).
    pub tf_envs: Vec<u32>,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            chunk_size_bytes: 1 << 20,
            max_chunk_sim_ns: 1_000_000_000,
            max_chunk_wall_secs: Some(2.0),
            zstd_level: 3,
            wall_clock_publish_time: true,
            tf_envs: Vec::new(),
        }
    }
}

impl RecorderOptions {
    /// Options for byte-identical output: no wall-clock chunk budget, `publish_time = log_time`.
    pub fn deterministic() -> Self {
        Self {
            max_chunk_wall_secs: None,
            wall_clock_publish_time: false,
            ..Self::default()
        }
    }
}

/// One batch of MPC plans (the envs solved at one step), as plain slices.
#[derive(Clone, Copy, Debug)]
pub struct PlanBatch<'a> {
    /// Horizon N.
    pub horizon: u32,
    /// State dimension.
    pub state_dim: u32,
    /// Input dimension.
    pub input_dim: u32,
    /// Landmarks per plan.
    pub num_landmarks: u32,
    /// Env of each plan.
    pub env_ids: &'a [u32],
    /// `[plan][k = 0..=N][state]`.
    pub predicted_states: &'a [f32],
    /// `[plan][k = 0..N][input]`.
    pub predicted_inputs: &'a [f32],
    /// `[plan][landmark][state]`.
    pub landmarks: &'a [f32],
    /// Status per plan.
    pub status: &'a [SolveStatus],
    /// Iterations per plan.
    pub iterations: &'a [u32],
    /// Primal residual per plan.
    pub primal_residual: &'a [f32],
    /// Dual residual per plan.
    pub dual_residual: &'a [f32],
}

/// An RGBA colour, components in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rgba(pub [f32; 4]);

/// A primitive of a Foxglove scene entity (world frame, metres).
#[derive(Clone, Debug, PartialEq)]
pub enum ScenePrimitive {
    /// A box.
    Cube {
        /// Centre.
        center_m: [f32; 3],
        /// `world_from_box` rotation, xyzw.
        orientation_xyzw: [f32; 4],
        /// Edge lengths.
        size_m: [f32; 3],
        /// Colour.
        color: Rgba,
    },
    /// A sphere (ellipsoid).
    Sphere {
        /// Centre.
        center_m: [f32; 3],
        /// Diameters along x, y, z.
        size_m: [f32; 3],
        /// Colour.
        color: Rgba,
    },
    /// A cylinder along its local z axis.
    Cylinder {
        /// Centre.
        center_m: [f32; 3],
        /// `world_from_cylinder` rotation, xyzw.
        orientation_xyzw: [f32; 4],
        /// Diameter x, diameter y, length z.
        size_m: [f32; 3],
        /// Colour.
        color: Rgba,
    },
    /// An arrow from `start_m` to `end_m` (e.g. a contact force).
    Arrow {
        /// Tail.
        start_m: [f32; 3],
        /// Tip.
        end_m: [f32; 3],
        /// Shaft diameter.
        shaft_diameter_m: f32,
        /// Colour.
        color: Rgba,
    },
    /// A polyline (e.g. a predicted CoM trajectory).
    Line {
        /// Points.
        points_m: Vec<[f32; 3]>,
        /// Line thickness in metres.
        thickness_m: f32,
        /// Colour.
        color: Rgba,
    },
}

/// One entity of a scene update (usually one per env).
#[derive(Clone, Debug, PartialEq)]
pub struct SceneEntityInput {
    /// Entity id, e.g. `env3/contacts`.
    pub id: String,
    /// Primitives.
    pub primitives: Vec<ScenePrimitive>,
}

/// What [`Recorder::finish`] reports.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordingSummary {
    /// Messages written per topic.
    pub messages_per_topic: BTreeMap<String, u64>,
    /// Chunks written.
    pub chunks: usize,
    /// Size of the finished file in bytes.
    pub file_bytes: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Chan {
    BodyNames,
    Bodies,
    TermNames,
    RewardTerms,
    LandmarkRewards,
    Iteration,
    MpcPlan,
    Events,
    Tf,
    Scene,
    Frames,
}

impl Chan {
    fn topic(self) -> &'static str {
        match self {
            Chan::BodyNames => topic::BODY_NAMES,
            Chan::Bodies => topic::BODIES,
            Chan::TermNames => topic::TERM_NAMES,
            Chan::RewardTerms => topic::REWARD_TERMS,
            Chan::LandmarkRewards => topic::LANDMARK_REWARDS,
            Chan::Iteration => topic::ITERATION,
            Chan::MpcPlan => topic::MPC_PLAN,
            Chan::Events => topic::EVENTS,
            Chan::Tf => topic::TF,
            Chan::Scene => topic::SCENE,
            Chan::Frames => topic::FRAMES,
        }
    }

    /// Schema name and data.
    fn schema(self, project_set: &[u8]) -> (String, Cow<'static, [u8]>) {
        let project = |name: &str| (schema::full_name(name), Cow::Owned(project_set.to_vec()));
        let foxglove = |s: Option<foxglove::Schema>, fallback: &str| match s {
            Some(s) => (s.name, s.data),
            None => (fallback.to_string(), Cow::Borrowed(&[][..])),
        };
        match self {
            Chan::BodyNames => project("BodyNames"),
            Chan::Bodies => project("BodyStates"),
            Chan::TermNames => project("TermNames"),
            Chan::RewardTerms => project("RewardTerms"),
            Chan::LandmarkRewards => project("LandmarkRewards"),
            Chan::Iteration => project("IterationMetrics"),
            Chan::MpcPlan => project("MpcPlans"),
            Chan::Events => project("Event"),
            Chan::Tf => foxglove(
                fg::FrameTransforms::get_schema(),
                "foxglove.FrameTransforms",
            ),
            Chan::Scene => foxglove(fg::SceneUpdate::get_schema(), "foxglove.SceneUpdate"),
            Chan::Frames => foxglove(
                fg::CompressedImage::get_schema(),
                "foxglove.CompressedImage",
            ),
        }
    }

    fn latched(self) -> bool {
        matches!(self, Chan::BodyNames | Chan::TermNames)
    }
}

/// Streaming MCAP writer of one run. See the module docs for the durability guarantee.
pub struct Recorder {
    writer: Option<mcap::Writer<File>>,
    path: PathBuf,
    header: RunHeader,
    options: RecorderOptions,
    project_set: Vec<u8>,
    channels: BTreeMap<Chan, (u16, u32)>,
    counts: BTreeMap<&'static str, u64>,
    chunk_first_sim_ns: Option<u64>,
    chunk_opened: Instant,
    chunks: usize,
    scratch: Vec<u8>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("counts", &self.counts)
            .finish()
    }
}

fn shape_check(
    topic: &'static str,
    field: &'static str,
    got: usize,
    expected: usize,
    shape: impl FnOnce() -> String,
) -> Result<(), RecordingError> {
    if got == expected {
        Ok(())
    } else {
        Err(RecordingError::Shape {
            topic,
            field,
            expected,
            got,
            shape: shape(),
        })
    }
}

fn fg_time(time_ns: u64) -> Result<fg::Timestamp, RecordingError> {
    let sec = u32::try_from(time_ns / 1_000_000_000)
        .map_err(|_| RecordingError::TimeOutOfRange { time_ns })?;
    // nsec < 1e9, so it fits u32 and normalisation cannot overflow.
    let nsec = u32::try_from(time_ns % 1_000_000_000)
        .map_err(|_| RecordingError::TimeOutOfRange { time_ns })?;
    fg::Timestamp::new_checked(sec, nsec).ok_or(RecordingError::TimeOutOfRange { time_ns })
}

fn fg_vec(v: [f32; 3]) -> fg::Vector3 {
    fg::Vector3 {
        x: f64::from(v[0]),
        y: f64::from(v[1]),
        z: f64::from(v[2]),
    }
}

fn fg_quat(q: [f32; 4]) -> fg::Quaternion {
    fg::Quaternion {
        x: f64::from(q[0]),
        y: f64::from(q[1]),
        z: f64::from(q[2]),
        w: f64::from(q[3]),
    }
}

fn fg_color(c: Rgba) -> fg::Color {
    fg::Color {
        r: f64::from(c.0[0]),
        g: f64::from(c.0[1]),
        b: f64::from(c.0[2]),
        a: f64::from(c.0[3]),
    }
}

fn fg_pose(p: [f32; 3], q: [f32; 4]) -> fg::Pose {
    fg::Pose {
        position: Some(fg_vec(p)),
        orientation: Some(fg_quat(q)),
    }
}

/// Rotation taking +x to the direction `d` (unit or zero), as xyzw.
fn quat_from_x_to(d: [f32; 3]) -> [f32; 4] {
    let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if norm <= f32::EPSILON || !norm.is_finite() {
        return [0.0, 0.0, 0.0, 1.0];
    }
    let (x, y, z) = (d[0] / norm, d[1] / norm, d[2] / norm);
    // q = normalize(1 + x·d, x × d) with x = (1, 0, 0): axis (0, -z, y).
    let w = 1.0 + x;
    if w <= 1e-6 {
        return [0.0, 0.0, 1.0, 0.0]; // 180° about z
    }
    let (qx, qy, qz) = (0.0, -z, y);
    let n = (w * w + qy * qy + qz * qz).sqrt();
    [qx / n, qy / n, qz / n, w / n]
}

impl Recorder {
    /// Creates `path` (truncating it) with default [`RecorderOptions`] and writes the header.
    pub fn create(path: impl AsRef<Path>, header: RunHeader) -> Result<Self, RecordingError> {
        Self::create_with_options(path, header, RecorderOptions::default())
    }

    /// Creates `path` (truncating it) and writes the `run` metadata, the config attachment and the
    /// latched name channels.
    pub fn create_with_options(
        path: impl AsRef<Path>,
        header: RunHeader,
        options: RecorderOptions,
    ) -> Result<Self, RecordingError> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|source| RecordingError::Io {
            path: path.clone(),
            action: "create",
            source,
        })?;
        shape_check(
            topic::TERM_NAMES,
            "term_weights",
            header.term_weights.len(),
            header.term_names.len(),
            || "one weight per term name".to_string(),
        )?;
        let write_options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(options.zstd_level)
            .compression_threads(0)
            .chunk_size(Some(options.chunk_size_bytes))
            .disable_seeking(true)
            .profile("")
            .library(format!("mpcrl-recordings/{}", env!("CARGO_PKG_VERSION")));
        let mcap_err = |stage, source| RecordingError::Mcap {
            path: path.clone(),
            stage,
            source,
        };
        let mut writer = write_options
            .create(file)
            .map_err(|e| mcap_err("create", e))?;

        let mut meta = header.extra.clone();
        meta.insert("schema_version".into(), schema::SCHEMA_VERSION.into());
        meta.insert("crate_version".into(), env!("CARGO_PKG_VERSION").into());
        meta.insert("task".into(), header.task.clone());
        meta.insert("git_rev".into(), header.git_rev.clone());
        meta.insert("config_toml".into(), header.config_toml.clone());
        meta.insert(
            "seeds".into(),
            header
                .seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(","),
        );
        meta.insert("num_envs".into(), header.num_envs.to_string());
        meta.insert("dt_secs".into(), format!("{:?}", header.dt_secs));
        writer
            .write_metadata(&mcap::records::Metadata {
                name: RUN_METADATA.into(),
                metadata: meta,
            })
            .map_err(|e| mcap_err("write run metadata", e))?;
        writer
            .attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: CONFIG_ATTACHMENT.into(),
                media_type: "application/toml".into(),
                data: Cow::Borrowed(header.config_toml.as_bytes()),
            })
            .map_err(|e| mcap_err("write config attachment", e))?;

        let mut rec = Self {
            writer: Some(writer),
            path,
            options,
            project_set: schema::file_descriptor_set(),
            channels: BTreeMap::new(),
            counts: BTreeMap::new(),
            chunk_first_sim_ns: None,
            chunk_opened: Instant::now(),
            chunks: 0,
            scratch: Vec::new(),
            header,
        };
        if !rec.header.body_names.is_empty() {
            let msg = BodyNames {
                names: rec.header.body_names.clone(),
            };
            rec.write_msg(Chan::BodyNames, 0, &msg)?;
        }
        if !rec.header.term_names.is_empty() {
            let msg = TermNames {
                names: rec.header.term_names.clone(),
                weights: rec.header.term_weights.clone(),
            };
            rec.write_msg(Chan::TermNames, 0, &msg)?;
        }
        Ok(rec)
    }

    /// The run header this recorder was created with.
    pub fn header(&self) -> &RunHeader {
        &self.header
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn closed(&self) -> RecordingError {
        RecordingError::Closed {
            path: self.path.clone(),
        }
    }

    fn channel(&mut self, chan: Chan) -> Result<(u16, u32), RecordingError> {
        if let Some(c) = self.channels.get(&chan) {
            return Ok(*c);
        }
        let (name, data) = chan.schema(&self.project_set);
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.closed());
        };
        let path = &self.path;
        let mcap_err = |source| RecordingError::Mcap {
            path: path.clone(),
            stage: "add channel",
            source,
        };
        let schema_id = writer
            .add_schema(&name, "protobuf", &data)
            .map_err(mcap_err)?;
        let mut metadata = BTreeMap::new();
        if chan.latched() {
            metadata.insert("latched".to_string(), "true".to_string());
        }
        let id = writer
            .add_channel(schema_id, chan.topic(), "protobuf", &metadata)
            .map_err(mcap_err)?;
        self.channels.insert(chan, (id, 0));
        Ok((id, 0))
    }

    fn write_msg<M: Message>(
        &mut self,
        chan: Chan,
        time_ns: u64,
        msg: &M,
    ) -> Result<(), RecordingError> {
        self.scratch.clear();
        self.scratch.reserve(msg.encoded_len());
        msg.encode_raw(&mut self.scratch);
        self.write_encoded(chan, time_ns)
    }

    fn write_encoded(&mut self, chan: Chan, time_ns: u64) -> Result<(), RecordingError> {
        let (id, sequence) = self.channel(chan)?;
        let publish_time = if self.options.wall_clock_publish_time {
            SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(time_ns, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        } else {
            time_ns
        };
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence,
            log_time: time_ns,
            publish_time,
        };
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.closed());
        };
        if let Err(source) = writer.write_to_known_channel(&header, &self.scratch) {
            self.writer = None;
            return Err(RecordingError::Mcap {
                path: self.path.clone(),
                stage: "write message",
                source,
            });
        }
        if let Some(c) = self.channels.get_mut(&chan) {
            c.1 = c.1.wrapping_add(1);
        }
        *self.counts.entry(chan.topic()).or_insert(0) += 1;
        let first = *self.chunk_first_sim_ns.get_or_insert(time_ns);
        let sim_due = time_ns.saturating_sub(first) >= self.options.max_chunk_sim_ns;
        let wall_due = self
            .options
            .max_chunk_wall_secs
            .is_some_and(|limit| self.chunk_opened.elapsed().as_secs_f64() >= limit);
        if sim_due || wall_due {
            self.flush()?;
        }
        Ok(())
    }

    /// Logs the poses of every body of every env (`/sim/bodies`), and the Foxglove transforms of
    /// [`RecorderOptions::tf_envs`] (`/tf`).
    ///
    /// `position_m` is `[env][body][xyz]` (world frame), `orientation_xyzw` is `[env][body][xyzw]`
    /// (`world_from_body`), with `num_envs` rows and `bodies_per_env = body_names.len()` (or, with no
    /// body names in the header, inferred from the length).
    pub fn log_bodies(
        &mut self,
        time_ns: u64,
        position_m: &[f32],
        orientation_xyzw: &[f32],
    ) -> Result<(), RecordingError> {
        let envs = self.header.num_envs as usize;
        let bodies = if self.header.body_names.is_empty() {
            position_m.len() / (3 * envs.max(1))
        } else {
            self.header.body_names.len()
        };
        shape_check(
            topic::BODIES,
            "position_m",
            position_m.len(),
            envs * bodies * 3,
            || format!("num_envs {envs} × bodies_per_env {bodies} × 3"),
        )?;
        shape_check(
            topic::BODIES,
            "orientation_xyzw",
            orientation_xyzw.len(),
            envs * bodies * 4,
            || format!("num_envs {envs} × bodies_per_env {bodies} × 4"),
        )?;
        let msg = BodyStates {
            num_envs: self.header.num_envs,
            bodies_per_env: u32::try_from(bodies).unwrap_or(u32::MAX),
            position_m: position_m.to_vec(),
            orientation_xyzw: orientation_xyzw.to_vec(),
        };
        self.write_msg(Chan::Bodies, time_ns, &msg)?;
        if !self.options.tf_envs.is_empty() {
            let tf_envs = self.options.tf_envs.clone();
            self.log_frame_transforms(time_ns, &tf_envs, position_m, orientation_xyzw, bodies)?;
        }
        Ok(())
    }

    fn log_frame_transforms(
        &mut self,
        time_ns: u64,
        envs: &[u32],
        position_m: &[f32],
        orientation_xyzw: &[f32],
        bodies: usize,
    ) -> Result<(), RecordingError> {
        let timestamp = Some(fg_time(time_ns)?);
        let mut transforms = Vec::with_capacity(envs.len() * bodies);
        for &env in envs {
            for body in 0..bodies {
                let row = env as usize * bodies + body;
                let (Some(p), Some(q)) = (
                    position_m.get(row * 3..row * 3 + 3),
                    orientation_xyzw.get(row * 4..row * 4 + 4),
                ) else {
                    continue;
                };
                let name = self
                    .header
                    .body_names
                    .get(body)
                    .cloned()
                    .unwrap_or_else(|| format!("body{body}"));
                transforms.push(fg::FrameTransform {
                    timestamp,
                    parent_frame_id: "world".into(),
                    child_frame_id: format!("env{env}/{name}"),
                    translation: Some(fg::Vector3 {
                        x: f64::from(p[0]),
                        y: f64::from(p[1]),
                        z: f64::from(p[2]),
                    }),
                    rotation: Some(fg::Quaternion {
                        x: f64::from(q[0]),
                        y: f64::from(q[1]),
                        z: f64::from(q[2]),
                        w: f64::from(q[3]),
                    }),
                });
            }
        }
        self.write_msg(Chan::Tf, time_ns, &fg::FrameTransforms { transforms })
    }

    /// Logs raw (unweighted) reward term values `[env][term]` and the weights in force (`/learn/reward_terms`).
    pub fn log_reward_terms(
        &mut self,
        time_ns: u64,
        raw: &[f32],
        weights: &[f32],
    ) -> Result<(), RecordingError> {
        let envs = self.header.num_envs as usize;
        let terms = if self.header.term_names.is_empty() {
            weights.len()
        } else {
            self.header.term_names.len()
        };
        shape_check(topic::REWARD_TERMS, "weights", weights.len(), terms, || {
            "one per term".into()
        })?;
        shape_check(topic::REWARD_TERMS, "raw", raw.len(), envs * terms, || {
            format!("num_envs {envs} × num_terms {terms}")
        })?;
        let msg = RewardTerms {
            num_envs: self.header.num_envs,
            raw: raw.to_vec(),
            weights: weights.to_vec(),
        };
        self.write_msg(Chan::RewardTerms, time_ns, &msg)
    }

    /// Logs per-env landmark rewards `[env][landmark]` (`/learn/landmark_rewards`).
    pub fn log_landmark_rewards(
        &mut self,
        time_ns: u64,
        num_landmarks: u32,
        reward: &[f32],
    ) -> Result<(), RecordingError> {
        let envs = self.header.num_envs as usize;
        shape_check(
            topic::LANDMARK_REWARDS,
            "reward",
            reward.len(),
            envs * num_landmarks as usize,
            || format!("num_envs {envs} × num_landmarks {num_landmarks}"),
        )?;
        let msg = LandmarkRewards {
            num_envs: self.header.num_envs,
            num_landmarks,
            reward: reward.to_vec(),
        };
        self.write_msg(Chan::LandmarkRewards, time_ns, &msg)
    }

    /// Logs the MPC plans of the envs solved at this step (`/mpc/plan`).
    pub fn log_mpc_plans(
        &mut self,
        time_ns: u64,
        batch: &PlanBatch<'_>,
    ) -> Result<(), RecordingError> {
        let plans = batch.env_ids.len();
        let (n, nx, nu, nl) = (
            batch.horizon as usize,
            batch.state_dim as usize,
            batch.input_dim as usize,
            batch.num_landmarks as usize,
        );
        let t = topic::MPC_PLAN;
        shape_check(
            t,
            "predicted_states",
            batch.predicted_states.len(),
            plans * (n + 1) * nx,
            || format!("plans {plans} × (horizon {n} + 1) × state_dim {nx}"),
        )?;
        shape_check(
            t,
            "predicted_inputs",
            batch.predicted_inputs.len(),
            plans * n * nu,
            || format!("plans {plans} × horizon {n} × input_dim {nu}"),
        )?;
        shape_check(
            t,
            "landmarks",
            batch.landmarks.len(),
            plans * nl * nx,
            || format!("plans {plans} × num_landmarks {nl} × state_dim {nx}"),
        )?;
        shape_check(t, "status", batch.status.len(), plans, || {
            "one per plan".into()
        })?;
        shape_check(t, "iterations", batch.iterations.len(), plans, || {
            "one per plan".into()
        })?;
        shape_check(
            t,
            "primal_residual",
            batch.primal_residual.len(),
            plans,
            || "one per plan".into(),
        )?;
        shape_check(t, "dual_residual", batch.dual_residual.len(), plans, || {
            "one per plan".into()
        })?;
        let msg = MpcPlans {
            num_envs: u32::try_from(plans).unwrap_or(u32::MAX),
            horizon: batch.horizon,
            state_dim: batch.state_dim,
            input_dim: batch.input_dim,
            num_landmarks: batch.num_landmarks,
            env_ids: batch.env_ids.to_vec(),
            predicted_states: batch.predicted_states.to_vec(),
            predicted_inputs: batch.predicted_inputs.to_vec(),
            landmarks: batch.landmarks.to_vec(),
            status: batch.status.iter().map(|s| *s as i32).collect(),
            iterations: batch.iterations.to_vec(),
            primal_residual: batch.primal_residual.to_vec(),
            dual_residual: batch.dual_residual.to_vec(),
        };
        self.write_msg(Chan::MpcPlan, time_ns, &msg)
    }

    /// Logs the metrics of one training iteration (`/learn/iteration`).
    pub fn log_iteration(
        &mut self,
        time_ns: u64,
        metrics: &IterationMetrics,
    ) -> Result<(), RecordingError> {
        self.write_msg(Chan::Iteration, time_ns, metrics)
    }

    /// Logs an event (`/events`); see the constructors on [`Event`].
    pub fn log_event(&mut self, time_ns: u64, event: &Event) -> Result<(), RecordingError> {
        self.write_msg(Chan::Events, time_ns, event)
    }

    /// Logs a rendered frame as a Foxglove `CompressedImage` with format `png` (`/render/frame`).
    pub fn log_frame_png(
        &mut self,
        time_ns: u64,
        frame_id: &str,
        png: &[u8],
    ) -> Result<(), RecordingError> {
        let msg = fg::CompressedImage {
            timestamp: Some(fg_time(time_ns)?),
            frame_id: frame_id.to_string(),
            data: foxglove::bytes::Bytes::copy_from_slice(png),
            format: "png".into(),
        };
        self.write_msg(Chan::Frames, time_ns, &msg)
    }

    /// Logs a Foxglove `SceneUpdate` with one entity per input (`/scene`), in the `world` frame.
    pub fn log_scene(
        &mut self,
        time_ns: u64,
        entities: &[SceneEntityInput],
    ) -> Result<(), RecordingError> {
        let timestamp = Some(fg_time(time_ns)?);
        let mut out = Vec::with_capacity(entities.len());
        for e in entities {
            let mut entity = fg::SceneEntity {
                timestamp,
                frame_id: "world".into(),
                id: e.id.clone(),
                ..Default::default()
            };
            for p in &e.primitives {
                match p {
                    ScenePrimitive::Cube {
                        center_m,
                        orientation_xyzw,
                        size_m,
                        color,
                    } => entity.cubes.push(fg::CubePrimitive {
                        pose: Some(fg_pose(*center_m, *orientation_xyzw)),
                        size: Some(fg_vec(*size_m)),
                        color: Some(fg_color(*color)),
                    }),
                    ScenePrimitive::Sphere {
                        center_m,
                        size_m,
                        color,
                    } => entity.spheres.push(fg::SpherePrimitive {
                        pose: Some(fg_pose(*center_m, [0.0, 0.0, 0.0, 1.0])),
                        size: Some(fg_vec(*size_m)),
                        color: Some(fg_color(*color)),
                    }),
                    ScenePrimitive::Cylinder {
                        center_m,
                        orientation_xyzw,
                        size_m,
                        color,
                    } => entity.cylinders.push(fg::CylinderPrimitive {
                        pose: Some(fg_pose(*center_m, *orientation_xyzw)),
                        size: Some(fg_vec(*size_m)),
                        bottom_scale: 1.0,
                        top_scale: 1.0,
                        color: Some(fg_color(*color)),
                    }),
                    ScenePrimitive::Arrow {
                        start_m,
                        end_m,
                        shaft_diameter_m,
                        color,
                    } => {
                        let d = [
                            end_m[0] - start_m[0],
                            end_m[1] - start_m[1],
                            end_m[2] - start_m[2],
                        ];
                        let length = f64::from((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
                        let head_length = (0.2 * length).min(4.0 * f64::from(*shaft_diameter_m));
                        entity.arrows.push(fg::ArrowPrimitive {
                            pose: Some(fg_pose(*start_m, quat_from_x_to(d))),
                            shaft_length: (length - head_length).max(0.0),
                            shaft_diameter: f64::from(*shaft_diameter_m),
                            head_length,
                            head_diameter: 2.0 * f64::from(*shaft_diameter_m),
                            color: Some(fg_color(*color)),
                        })
                    }
                    ScenePrimitive::Line {
                        points_m,
                        thickness_m,
                        color,
                    } => entity.lines.push(fg::LinePrimitive {
                        r#type: fg::line_primitive::Type::LineStrip as i32,
                        pose: Some(fg_pose([0.0; 3], [0.0, 0.0, 0.0, 1.0])),
                        thickness: f64::from(*thickness_m),
                        scale_invariant: false,
                        points: points_m
                            .iter()
                            .map(|p| fg::Point3 {
                                x: f64::from(p[0]),
                                y: f64::from(p[1]),
                                z: f64::from(p[2]),
                            })
                            .collect(),
                        color: Some(fg_color(*color)),
                        colors: Vec::new(),
                        indices: Vec::new(),
                    }),
                }
            }
            out.push(entity);
        }
        self.write_msg(
            Chan::Scene,
            time_ns,
            &fg::SceneUpdate {
                deletions: Vec::new(),
                entities: out,
            },
        )
    }

    /// Closes the open chunk and hands it to the OS: everything logged so far survives a SIGKILL.
    /// Call it at episode and iteration boundaries.
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.closed());
        };
        if let Err(source) = writer.flush() {
            self.writer = None;
            return Err(RecordingError::Mcap {
                path: self.path.clone(),
                stage: "flush",
                source,
            });
        }
        if self.chunk_first_sim_ns.take().is_some() {
            self.chunks += 1;
        }
        self.chunk_opened = Instant::now();
        Ok(())
    }

    /// Closes the last chunk and writes the summary, footer and end magic.
    pub fn finish(mut self) -> Result<RecordingSummary, RecordingError> {
        let Some(mut writer) = self.writer.take() else {
            return Err(self.closed());
        };
        let summary = writer.finish().map_err(|source| RecordingError::Mcap {
            path: self.path.clone(),
            stage: "finish",
            source,
        })?;
        drop(writer);
        let file_bytes = std::fs::metadata(&self.path)
            .map_err(|source| RecordingError::Io {
                path: self.path.clone(),
                action: "stat",
                source,
            })?
            .len();
        Ok(RecordingSummary {
            messages_per_topic: self
                .counts
                .iter()
                .map(|(k, v)| ((*k).to_string(), *v))
                .collect(),
            chunks: summary.chunk_indexes.len(),
            file_bytes,
        })
    }
}

impl Event {
    /// Envs were reset.
    pub fn reset(env_ids: &[u32]) -> Self {
        Self::of(schema::EventKind::Reset, env_ids, "")
    }

    /// A push of `force_n` (world frame, N) on `body` of the given envs.
    pub fn push(env_ids: &[u32], body: &str, force_n: [f32; 3]) -> Self {
        Self {
            vector: force_n.to_vec(),
            ..Self::of(schema::EventKind::Push, env_ids, body)
        }
    }

    /// Parameter `key` changed from `previous` to `value` (TOML literals).
    pub fn param_edit(key: &str, value: &str, previous: &str) -> Self {
        Self {
            value: value.into(),
            previous_value: previous.into(),
            ..Self::of(schema::EventKind::ParamEdit, &[], key)
        }
    }

    /// A checkpoint was written to `path`.
    pub fn checkpoint(path: &str) -> Self {
        Self::of(schema::EventKind::Checkpoint, &[], path)
    }

    /// A NaN was detected in `stage` for the given envs.
    pub fn nan_detected(stage: &str, env_ids: &[u32]) -> Self {
        Self::of(schema::EventKind::NanDetected, env_ids, stage)
    }

    fn of(kind: schema::EventKind, env_ids: &[u32], name: &str) -> Self {
        Self {
            kind: kind as i32,
            env_ids: env_ids.to_vec(),
            name: name.into(),
            value: String::new(),
            previous_value: String::new(),
            vector: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrow_rotation_maps_x_onto_the_direction() {
        for d in [
            [0.0, 0.0, 2.0],
            [0.0, -1.0, 0.0],
            [1.0, 1.0, 1.0],
            [-1.0, 0.0, 0.0],
            [0.3, -0.2, 0.9],
        ] {
            let q = quat_from_x_to(d);
            // Rotate (1, 0, 0) by q: v' = v + 2w(q×v) + 2 q×(q×v).
            let (x, y, z, w) = (q[0], q[1], q[2], q[3]);
            let rx = 1.0 - 2.0 * (y * y + z * z);
            let ry = 2.0 * (x * y + w * z);
            let rz = 2.0 * (x * z - w * y);
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            for (a, b) in [rx, ry, rz].iter().zip(d.iter().map(|c| c / n)) {
                assert!(
                    (a - b).abs() < 1e-5,
                    "{d:?}: {q:?} maps x to {:?}",
                    [rx, ry, rz]
                );
            }
        }
    }

    #[test]
    fn recorder_can_move_to_a_sim_thread() {
        fn assert_send<T: Send>() {}
        assert_send::<Recorder>();
    }

    #[test]
    fn options_parse_from_toml_with_documented_defaults() {
        let o: RecorderOptions =
            toml::from_str("zstd_level = 1\ntf_envs = [0, 3]").expect("parses");
        assert_eq!(o.zstd_level, 1);
        assert_eq!(o.tf_envs, vec![0, 3]);
        assert_eq!(o.chunk_size_bytes, 1 << 20);
        assert_eq!(o.max_chunk_sim_ns, 1_000_000_000);
        assert_eq!(o.max_chunk_wall_secs, Some(2.0));
        assert!(toml::from_str::<RecorderOptions>("chunk_size = 5").is_err());
    }

    #[test]
    fn shape_errors_name_topic_field_and_expected_length() {
        let dir = std::env::temp_dir().join(format!("mpcrl-rec-shape-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let header = RunHeader {
            num_envs: 2,
            body_names: vec!["a".into(), "b".into()],
            ..Default::default()
        };
        let mut rec = Recorder::create(dir.join("s.mcap"), header).expect("create");
        let err = rec
            .log_bodies(0, &[0.0; 11], &[0.0; 16])
            .expect_err("wrong length");
        let text = err.to_string();
        assert!(
            text.contains("/sim/bodies")
                && text.contains("position_m")
                && text.contains("expected 12"),
            "{text}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
