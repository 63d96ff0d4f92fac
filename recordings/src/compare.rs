//! Tolerance-based comparison of two recordings, streamed side by side.
//!
//! Messages are paired per topic by their order on that topic (the n-th `/sim/bodies` message of
//! `a` against the n-th of `b`). Every message is flattened into named fields (`position_m`,
//! `raw`, `predicted_states`, ...); per topic and field the report holds the max abs and RMS
//! difference and the first divergence (log time, env, element). A value pair is within tolerance
//! when `|a − b| ≤ abs + rel · max(|a|, |b|)` (two NaNs, or two equal infinities, are equal).
//! Text and byte fields must match exactly. A different log time, a different array length or a
//! different message count is a divergence too.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};

use foxglove::messages as fg;

use crate::error::RecordingError;
use crate::reader::{ReadFilter, Reader, RecordedMessage, Survival};
use crate::schema::{
    BodyNames, BodyStates, Event, IterationMetrics, LandmarkRewards, MpcPlans, RewardTerms,
    TermNames,
};

/// Absolute and relative tolerance of one field. Defaults: exact (`abs = 0`, `rel = 0`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Tolerance {
    /// Absolute tolerance.
    #[serde(default)]
    pub abs: f64,
    /// Relative tolerance (of the larger magnitude).
    #[serde(default)]
    pub rel: f64,
}

impl Tolerance {
    /// Whether `a` and `b` agree.
    #[inline]
    pub fn accepts(&self, a: f64, b: f64) -> bool {
        if a == b || (a.is_nan() && b.is_nan()) {
            return true;
        }
        let d = (a - b).abs();
        // A NaN against a number, or opposite or lone infinities, never agree.
        d.is_finite() && d <= self.abs + self.rel * a.abs().max(b.abs())
    }
}

/// Tolerance override of one field of a topic.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct FieldTolerance {
    /// Absolute tolerance (default: the topic's).
    pub abs: Option<f64>,
    /// Relative tolerance (default: the topic's).
    pub rel: Option<f64>,
    /// Skip this field. Default false.
    #[serde(default)]
    pub ignore: bool,
}

/// Tolerances of one topic.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct TopicTolerance {
    /// Absolute tolerance of every field (default: the file-wide one).
    pub abs: Option<f64>,
    /// Relative tolerance of every field (default: the file-wide one).
    pub rel: Option<f64>,
    /// Skip the whole topic (e.g. `/render/frame`). Default false.
    #[serde(default)]
    pub ignore: bool,
    /// Per-field overrides.
    #[serde(default)]
    pub fields: BTreeMap<String, FieldTolerance>,
}

/// Tolerances of a comparison, usually read from TOML:
///
/// ```toml
/// abs = 0.0            # every field of every topic (default 0: exact)
/// rel = 0.0
/// [topics."/sim/bodies"]
/// abs = 1e-5
/// [topics."/sim/bodies".fields.orientation_xyzw]
/// abs = 1e-4
/// [topics."/render/frame"]
/// ignore = true
/// ```
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Tolerances {
    /// Absolute tolerance of every field. Default 0.
    #[serde(default)]
    pub abs: f64,
    /// Relative tolerance of every field. Default 0.
    #[serde(default)]
    pub rel: f64,
    /// Per-topic overrides.
    #[serde(default)]
    pub topics: BTreeMap<String, TopicTolerance>,
}

impl Tolerances {
    /// Exact comparison of everything.
    pub fn exact() -> Self {
        Self::default()
    }

    /// Parses TOML text; `path` names the source in errors.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, RecordingError> {
        toml::from_str(text).map_err(|source| RecordingError::Tolerances {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads a TOML file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, RecordingError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| RecordingError::Io {
            path: path.to_path_buf(),
            action: "read",
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    fn topic_ignored(&self, topic: &str) -> bool {
        self.topics.get(topic).is_some_and(|t| t.ignore)
    }

    /// The tolerance of `field` on `topic`, `None` if ignored.
    pub fn for_field(&self, topic: &str, field: &str) -> Option<Tolerance> {
        let t = self.topics.get(topic);
        if t.is_some_and(|t| t.ignore) {
            return None;
        }
        let f = t.and_then(|t| t.fields.get(field));
        if f.is_some_and(|f| f.ignore) {
            return None;
        }
        let abs = f
            .and_then(|f| f.abs)
            .or_else(|| t.and_then(|t| t.abs))
            .unwrap_or(self.abs);
        let rel = f
            .and_then(|f| f.rel)
            .or_else(|| t.and_then(|t| t.rel))
            .unwrap_or(self.rel);
        Some(Tolerance { abs, rel })
    }
}

/// Where two recordings first disagree on one field.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    /// Log time of the message (ns; of `a` when the times differ).
    pub log_time_ns: u64,
    /// Index of the message on its topic.
    pub message_index: u64,
    /// Env of the element, for per-env arrays.
    pub env: Option<u32>,
    /// Element index in the flat array.
    pub element: usize,
    /// Value in `a` (NaN for text/shape mismatches).
    pub a: f64,
    /// Value in `b`.
    pub b: f64,
    /// What differs, in words, for shape, count and text mismatches.
    pub note: String,
}

/// Result for one field of one topic.
#[derive(Clone, Debug, PartialEq)]
pub struct FieldReport {
    /// Field name (`position_m`, `log_time_ns`, ...).
    pub field: String,
    /// Tolerance applied.
    pub tolerance: Tolerance,
    /// Value pairs compared.
    pub compared: u64,
    /// Pairs outside tolerance (shape and text mismatches count one per message).
    pub outside: u64,
    /// Max |a − b| over compared pairs (NaN-vs-number pairs count as infinite).
    pub max_abs: f64,
    /// Root mean square of a − b over compared pairs whose difference is finite.
    pub rms: f64,
    /// The first pair outside tolerance.
    pub first_divergence: Option<Divergence>,
    sum_sq: f64,
    finite: u64,
}

impl FieldReport {
    fn new(field: &str, tolerance: Tolerance) -> Self {
        Self {
            field: field.to_string(),
            tolerance,
            compared: 0,
            outside: 0,
            max_abs: 0.0,
            rms: 0.0,
            first_divergence: None,
            sum_sq: 0.0,
            finite: 0,
        }
    }

    /// Whether every pair was within tolerance.
    pub fn within(&self) -> bool {
        self.outside == 0
    }

    fn diverge(&mut self, d: Divergence) {
        self.outside += 1;
        if self.first_divergence.is_none() {
            self.first_divergence = Some(d);
        }
    }
}

/// Result for one topic.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicReport {
    /// Topic.
    pub topic: String,
    /// Messages on the topic in `a`.
    pub messages_a: u64,
    /// Messages on the topic in `b`.
    pub messages_b: u64,
    /// Per field, in first-seen order.
    pub fields: Vec<FieldReport>,
    /// Topic skipped by the tolerances.
    pub ignored: bool,
}

impl TopicReport {
    /// Whether counts match and every field is within tolerance.
    pub fn within(&self) -> bool {
        self.ignored
            || (self.messages_a == self.messages_b && self.fields.iter().all(FieldReport::within))
    }

    /// The earliest divergence over all fields (by log time, then field order).
    pub fn first_divergence(&self) -> Option<(&str, &Divergence)> {
        self.fields
            .iter()
            .filter_map(|f| f.first_divergence.as_ref().map(|d| (f.field.as_str(), d)))
            .min_by_key(|(_, d)| (d.log_time_ns, d.message_index))
    }
}

/// Result of [`compare`].
#[derive(Clone, Debug, PartialEq)]
pub struct CompareReport {
    /// First file.
    pub a: PathBuf,
    /// Second file.
    pub b: PathBuf,
    /// Per topic, in topic order.
    pub topics: Vec<TopicReport>,
    /// Survival of `a`.
    pub survival_a: Survival,
    /// Survival of `b`.
    pub survival_b: Survival,
    /// The resolved configs differ (informational; does not fail the comparison).
    pub config_differs: bool,
    /// Encoded payload bytes read from both files.
    pub payload_bytes: u64,
}

impl CompareReport {
    /// Whether everything is within tolerance.
    pub fn within_tolerance(&self) -> bool {
        self.topics.iter().all(TopicReport::within)
    }

    /// The earliest divergence over all topics: (topic, field, divergence).
    pub fn first_divergence(&self) -> Option<(&str, &str, &Divergence)> {
        self.topics
            .iter()
            .filter(|t| !t.ignored)
            .filter_map(|t| t.first_divergence().map(|(f, d)| (t.topic.as_str(), f, d)))
            .min_by_key(|(_, _, d)| d.log_time_ns)
    }
}

/// Flattened values of one field of one message.
enum Values<'m> {
    F32(&'m [f32]),
    F64(Vec<f64>),
    U32(&'m [u32]),
    I32(&'m [i32]),
    Text(Vec<&'m str>),
    Bytes(&'m [u8]),
}

/// One field: values plus how elements map to envs.
struct Field<'m> {
    name: &'static str,
    values: Values<'m>,
    /// Elements per env row (0 = not per env).
    row_len: usize,
    /// Env of each row (None = row index).
    row_envs: Option<&'m [u32]>,
}

fn f<'m>(name: &'static str, values: Values<'m>) -> Field<'m> {
    Field {
        name,
        values,
        row_len: 0,
        row_envs: None,
    }
}

fn per_env<'m>(
    name: &'static str,
    values: &'m [f32],
    row_len: usize,
    row_envs: Option<&'m [u32]>,
) -> Field<'m> {
    Field {
        name,
        values: Values::F32(values),
        row_len,
        row_envs,
    }
}

/// A decoded message of a known schema, owning its data.
enum Decoded {
    BodyNames(BodyNames),
    Bodies(BodyStates),
    TermNames(TermNames),
    RewardTerms(RewardTerms),
    Landmarks(LandmarkRewards),
    Plans(MpcPlans),
    Iteration(IterationMetrics),
    Event(Event),
    Tf(fg::FrameTransforms),
    Raw(Vec<u8>),
}

fn decode(msg: RecordedMessage, path: &Path) -> Result<Decoded, RecordingError> {
    Ok(match msg.channel.schema_name.as_str() {
        "mpcrl.v1.BodyNames" => Decoded::BodyNames(msg.decode(path)?),
        "mpcrl.v1.BodyStates" => Decoded::Bodies(msg.decode(path)?),
        "mpcrl.v1.TermNames" => Decoded::TermNames(msg.decode(path)?),
        "mpcrl.v1.RewardTerms" => Decoded::RewardTerms(msg.decode(path)?),
        "mpcrl.v1.LandmarkRewards" => Decoded::Landmarks(msg.decode(path)?),
        "mpcrl.v1.MpcPlans" => Decoded::Plans(msg.decode(path)?),
        "mpcrl.v1.IterationMetrics" => Decoded::Iteration(msg.decode(path)?),
        "mpcrl.v1.Event" => Decoded::Event(msg.decode(path)?),
        "foxglove.FrameTransforms" => Decoded::Tf(msg.decode(path)?),
        _ => Decoded::Raw(msg.data),
    })
}

fn fields(d: &Decoded) -> Vec<Field<'_>> {
    match d {
        Decoded::BodyNames(m) => vec![f(
            "names",
            Values::Text(m.names.iter().map(String::as_str).collect()),
        )],
        Decoded::Bodies(m) => {
            let b = m.bodies_per_env as usize;
            vec![
                f(
                    "bodies_per_env",
                    Values::U32(std::slice::from_ref(&m.bodies_per_env)),
                ),
                per_env("position_m", &m.position_m, b * 3, None),
                per_env("orientation_xyzw", &m.orientation_xyzw, b * 4, None),
            ]
        }
        Decoded::TermNames(m) => vec![
            f(
                "names",
                Values::Text(m.names.iter().map(String::as_str).collect()),
            ),
            f("weights", Values::F32(&m.weights)),
        ],
        Decoded::RewardTerms(m) => {
            vec![
                per_env("raw", &m.raw, m.weights.len(), None),
                f("weights", Values::F32(&m.weights)),
            ]
        }
        Decoded::Landmarks(m) => vec![per_env("reward", &m.reward, m.num_landmarks as usize, None)],
        Decoded::Plans(m) => {
            let (n, nx, nu, nl) = (
                m.horizon as usize,
                m.state_dim as usize,
                m.input_dim as usize,
                m.num_landmarks as usize,
            );
            let ids = Some(m.env_ids.as_slice());
            vec![
                f("env_ids", Values::U32(&m.env_ids)),
                per_env("predicted_states", &m.predicted_states, (n + 1) * nx, ids),
                per_env("predicted_inputs", &m.predicted_inputs, n * nu, ids),
                per_env("landmarks", &m.landmarks, nl * nx, ids),
                Field {
                    name: "status",
                    values: Values::I32(&m.status),
                    row_len: 1,
                    row_envs: ids,
                },
                Field {
                    name: "iterations",
                    values: Values::U32(&m.iterations),
                    row_len: 1,
                    row_envs: ids,
                },
                per_env("primal_residual", &m.primal_residual, 1, ids),
                per_env("dual_residual", &m.dual_residual, 1, ids),
            ]
        }
        Decoded::Iteration(m) => {
            let mut out = vec![
                f("iteration", Values::F64(vec![m.iteration as f64])),
                f("env_steps", Values::F64(vec![m.env_steps as f64])),
                f(
                    "mean_episode_return",
                    Values::F64(vec![m.mean_episode_return]),
                ),
                f(
                    "mean_episode_length",
                    Values::F64(vec![m.mean_episode_length]),
                ),
                f("policy_loss", Values::F64(vec![m.policy_loss])),
                f("value_loss", Values::F64(vec![m.value_loss])),
                f("entropy", Values::F64(vec![m.entropy])),
                f("approx_kl", Values::F64(vec![m.approx_kl])),
                f("learning_rate", Values::F64(vec![m.learning_rate])),
            ];
            out.push(f(
                "extra.names",
                Values::Text(m.extra.iter().map(|s| s.name.as_str()).collect()),
            ));
            out.push(f(
                "extra.values",
                Values::F64(m.extra.iter().map(|s| s.value).collect()),
            ));
            out
        }
        Decoded::Event(m) => vec![
            f("kind", Values::I32(std::slice::from_ref(&m.kind))),
            f("env_ids", Values::U32(&m.env_ids)),
            f(
                "text",
                Values::Text(vec![
                    m.name.as_str(),
                    m.value.as_str(),
                    m.previous_value.as_str(),
                ]),
            ),
            f("vector", Values::F32(&m.vector)),
        ],
        Decoded::Tf(m) => {
            let mut translation = Vec::with_capacity(m.transforms.len() * 3);
            let mut rotation = Vec::with_capacity(m.transforms.len() * 4);
            for t in &m.transforms {
                let v = t.translation.unwrap_or_default();
                translation.extend([v.x, v.y, v.z]);
                let q = t.rotation.unwrap_or_default();
                rotation.extend([q.x, q.y, q.z, q.w]);
            }
            vec![
                f(
                    "child_frame_id",
                    Values::Text(
                        m.transforms
                            .iter()
                            .map(|t| t.child_frame_id.as_str())
                            .collect(),
                    ),
                ),
                f("translation", Values::F64(translation)),
                f("rotation", Values::F64(rotation)),
            ]
        }
        Decoded::Raw(bytes) => vec![f("payload", Values::Bytes(bytes))],
    }
}

struct TopicState {
    report: TopicReport,
    index: BTreeMap<&'static str, usize>,
    queue_a: VecDeque<RecordedMessage>,
    queue_b: VecDeque<RecordedMessage>,
    paired: u64,
    /// Log time of the first message that found no partner after the other file ended.
    unpaired_time: Option<u64>,
}

fn field_report<'s>(
    state: &'s mut TopicState,
    name: &'static str,
    tolerances: &Tolerances,
) -> Option<&'s mut FieldReport> {
    let topic = state.report.topic.as_str();
    let tol = tolerances.for_field(topic, name)?;
    let i = match state.index.get(name) {
        Some(i) => *i,
        None => {
            state.report.fields.push(FieldReport::new(name, tol));
            let i = state.report.fields.len() - 1;
            state.index.insert(name, i);
            i
        }
    };
    state.report.fields.get_mut(i)
}

#[inline]
fn accumulate<T: Copy + Into<f64>>(
    r: &mut FieldReport,
    a: &[T],
    b: &[T],
    env_of: &dyn Fn(usize) -> Option<u32>,
    time: u64,
    index: u64,
) {
    let tol = r.tolerance;
    let mut max_abs = r.max_abs;
    let mut sum_sq = 0.0;
    let mut finite = 0u64;
    for (i, (&x, &y)) in a.iter().zip(b).enumerate() {
        let (x, y): (f64, f64) = (x.into(), y.into());
        if x == y {
            finite += 1;
            continue;
        }
        let d = (x - y).abs();
        if d.is_finite() {
            sum_sq += d * d;
            finite += 1;
            if d > max_abs {
                max_abs = d;
            }
        } else if !(x.is_nan() && y.is_nan()) {
            max_abs = f64::INFINITY;
        }
        if !tol.accepts(x, y) {
            r.diverge(Divergence {
                log_time_ns: time,
                message_index: index,
                env: env_of(i),
                element: i,
                a: x,
                b: y,
                note: String::new(),
            });
        }
    }
    r.max_abs = max_abs;
    r.sum_sq += sum_sq;
    r.finite += finite;
    r.compared += a.len().min(b.len()) as u64;
}

fn compare_pair(
    state: &mut TopicState,
    a: RecordedMessage,
    b: RecordedMessage,
    tolerances: &Tolerances,
    paths: (&Path, &Path),
) -> Result<(), RecordingError> {
    let index = state.paired;
    state.paired += 1;
    let time = a.log_time_ns;
    if let Some(r) = field_report(state, "log_time_ns", tolerances) {
        let (x, y) = (a.log_time_ns as f64, b.log_time_ns as f64);
        r.compared += 1;
        let d = (x - y).abs();
        r.max_abs = r.max_abs.max(d);
        r.sum_sq += d * d;
        r.finite += 1;
        if !r.tolerance.accepts(x, y) {
            r.diverge(Divergence {
                log_time_ns: time,
                message_index: index,
                env: None,
                element: 0,
                a: x,
                b: y,
                note: "log time differs".into(),
            });
        }
    }
    let da = decode(a, paths.0)?;
    let db = decode(b, paths.1)?;
    let fa = fields(&da);
    let fb = fields(&db);
    for (x, y) in fa.iter().zip(&fb) {
        let Some(r) = field_report(state, x.name, tolerances) else {
            continue;
        };
        let (row_len, row_envs) = (x.row_len, x.row_envs);
        let env_of = move |i: usize| -> Option<u32> {
            if row_len == 0 {
                return None;
            }
            let row = i / row_len;
            match row_envs {
                Some(ids) => ids.get(row).copied(),
                None => u32::try_from(row).ok(),
            }
        };
        let (la, lb) = match (&x.values, &y.values) {
            (Values::F32(p), Values::F32(q)) => {
                accumulate(r, p, q, &env_of, time, index);
                (p.len(), q.len())
            }
            (Values::F64(p), Values::F64(q)) => {
                accumulate(r, p, q, &env_of, time, index);
                (p.len(), q.len())
            }
            (Values::U32(p), Values::U32(q)) => {
                accumulate(r, p, q, &env_of, time, index);
                (p.len(), q.len())
            }
            (Values::I32(p), Values::I32(q)) => {
                accumulate(r, p, q, &env_of, time, index);
                (p.len(), q.len())
            }
            (Values::Text(p), Values::Text(q)) => {
                r.compared += 1;
                if let Some(i) = p.iter().zip(q).position(|(s, t)| s != t) {
                    let note = format!(
                        "`{}` vs `{}`",
                        p.get(i).unwrap_or(&""),
                        q.get(i).unwrap_or(&"")
                    );
                    r.diverge(Divergence {
                        log_time_ns: time,
                        message_index: index,
                        env: None,
                        element: i,
                        a: f64::NAN,
                        b: f64::NAN,
                        note,
                    });
                }
                (p.len(), q.len())
            }
            (Values::Bytes(p), Values::Bytes(q)) => {
                r.compared += 1;
                if let Some(i) = p.iter().zip(q.iter()).position(|(s, t)| s != t) {
                    r.diverge(Divergence {
                        log_time_ns: time,
                        message_index: index,
                        env: None,
                        element: i,
                        a: f64::NAN,
                        b: f64::NAN,
                        note: "bytes differ".into(),
                    });
                }
                (p.len(), q.len())
            }
            _ => (0, 1),
        };
        if la != lb {
            r.diverge(Divergence {
                log_time_ns: time,
                message_index: index,
                env: None,
                element: la.min(lb),
                a: la as f64,
                b: lb as f64,
                note: format!("length {la} vs {lb}"),
            });
        }
    }
    if fa.len() != fb.len()
        && let Some(r) = field_report(state, "schema", tolerances)
    {
        r.diverge(Divergence {
            log_time_ns: time,
            message_index: index,
            env: None,
            element: 0,
            a: fa.len() as f64,
            b: fb.len() as f64,
            note: "different schemas".into(),
        });
    }
    Ok(())
}

/// Compares two recordings within `tolerances`, streaming both (memory: a chunk of each plus any
/// messages one file has ahead of the other on a topic).
pub fn compare(
    a: impl AsRef<Path>,
    b: impl AsRef<Path>,
    tolerances: &Tolerances,
) -> Result<CompareReport, RecordingError> {
    let (pa, pb) = (a.as_ref(), b.as_ref());
    let mut ra = Reader::open_filtered(pa, ReadFilter::default())?;
    let mut rb = Reader::open_filtered(pb, ReadFilter::default())?;
    let config_differs = ra.run().config_toml != rb.run().config_toml;
    let mut topics: BTreeMap<String, TopicState> = BTreeMap::new();
    let mut payload_bytes = 0u64;
    let (mut done_a, mut done_b) = (false, false);
    let new_state = |topic: &str, tolerances: &Tolerances| TopicState {
        report: TopicReport {
            topic: topic.to_string(),
            messages_a: 0,
            messages_b: 0,
            fields: Vec::new(),
            ignored: tolerances.topic_ignored(topic),
        },
        index: BTreeMap::new(),
        queue_a: VecDeque::new(),
        queue_b: VecDeque::new(),
        paired: 0,
        unpaired_time: None,
    };
    while !(done_a && done_b) {
        for side in [0, 1] {
            let other_done = if side == 0 { done_b } else { done_a };
            let (reader, done) = if side == 0 {
                (&mut ra, &mut done_a)
            } else {
                (&mut rb, &mut done_b)
            };
            if *done {
                continue;
            }
            let Some(msg) = reader.next_message()? else {
                *done = true;
                continue;
            };
            payload_bytes += msg.data.len() as u64;
            let topic = msg.channel.topic.clone();
            let state = topics
                .entry(topic.clone())
                .or_insert_with(|| new_state(&topic, tolerances));
            if side == 0 {
                state.report.messages_a += 1;
            } else {
                state.report.messages_b += 1;
            }
            if state.report.ignored {
                continue;
            }
            let (mine, theirs) = if side == 0 {
                (&mut state.queue_a, &mut state.queue_b)
            } else {
                (&mut state.queue_b, &mut state.queue_a)
            };
            match theirs.pop_front() {
                Some(other) => {
                    let (x, y) = if side == 0 {
                        (msg, other)
                    } else {
                        (other, msg)
                    };
                    compare_pair(state, x, y, tolerances, (pa, pb))?;
                }
                // The other file has ended: nothing can pair with this one, so only count it
                // (memory stays bounded when comparing against a truncated file).
                None if other_done => {
                    state.unpaired_time.get_or_insert(msg.log_time_ns);
                }
                None => mine.push_back(msg),
            }
        }
    }
    let mut reports = Vec::with_capacity(topics.len());
    for (_, mut state) in topics {
        if state.report.messages_a != state.report.messages_b && !state.report.ignored {
            let extra = state.queue_a.front().or(state.queue_b.front());
            let time = extra
                .map(|m| m.log_time_ns)
                .or(state.unpaired_time)
                .unwrap_or(0);
            let (ma, mb) = (state.report.messages_a, state.report.messages_b);
            let index = state.paired;
            let mut r = FieldReport::new("message_count", Tolerance::default());
            r.compared = 1;
            r.max_abs = (ma as f64 - mb as f64).abs();
            r.diverge(Divergence {
                log_time_ns: time,
                message_index: index,
                env: None,
                element: 0,
                a: ma as f64,
                b: mb as f64,
                note: format!("{ma} messages vs {mb}"),
            });
            state.report.fields.push(r);
        }
        for r in &mut state.report.fields {
            r.rms = if r.finite == 0 {
                0.0
            } else {
                (r.sum_sq / r.finite as f64).sqrt()
            };
        }
        reports.push(state.report);
    }
    Ok(CompareReport {
        a: pa.to_path_buf(),
        b: pb.to_path_buf(),
        topics: reports,
        survival_a: ra.survival().clone(),
        survival_b: rb.survival().clone(),
        config_differs,
        payload_bytes,
    })
}

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "t = {:.3} s (message {}",
            secs(self.log_time_ns),
            self.message_index
        )?;
        if let Some(env) = self.env {
            write!(f, ", env {env}")?;
        }
        write!(f, ", element {})", self.element)?;
        if self.note.is_empty() {
            write!(f, ": {} vs {}", self.a, self.b)
        } else {
            write!(f, ": {}", self.note)
        }
    }
}

impl std::fmt::Display for CompareReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "a: {}", self.a.display())?;
        writeln!(f, "b: {}", self.b.display())?;
        for (name, s) in [("a", &self.survival_a), ("b", &self.survival_b)] {
            if s.truncated {
                writeln!(
                    f,
                    "note: {name} is truncated ({} complete chunks, {} messages survived)",
                    s.complete_chunks, s.messages
                )?;
            }
        }
        if self.config_differs {
            writeln!(f, "note: the resolved configs differ")?;
        }
        writeln!(
            f,
            "{:<24} {:<20} {:>10} {:>12} {:>12} {:>10}  first divergence",
            "topic", "field", "compared", "max abs", "rms", "status"
        )?;
        for t in &self.topics {
            if t.ignored {
                writeln!(
                    f,
                    "{:<24} {:<20} {:>10} {:>12} {:>12} {:>10}",
                    t.topic, "*", "-", "-", "-", "ignored"
                )?;
                continue;
            }
            for r in &t.fields {
                let status = if r.within() { "ok" } else { "DIFFERS" };
                let first = r
                    .first_divergence
                    .as_ref()
                    .map_or(String::new(), ToString::to_string);
                writeln!(
                    f,
                    "{:<24} {:<20} {:>10} {:>12.4e} {:>12.4e} {:>10}  {first}",
                    t.topic, r.field, r.compared, r.max_abs, r.rms, status
                )?;
            }
        }
        match self.first_divergence() {
            None => writeln!(f, "within tolerance"),
            Some((topic, field, d)) => writeln!(
                f,
                "NOT within tolerance: first divergence on {topic} field {field} at {d}"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tolerance_is_abs_plus_rel_of_larger_magnitude() {
        let t = Tolerance {
            abs: 0.1,
            rel: 0.01,
        };
        assert!(t.accepts(10.0, 10.2)); // 0.2 <= 0.1 + 0.102
        assert!(!t.accepts(10.0, 10.25)); // 0.25 > 0.1 + 0.1025
        assert!(t.accepts(f64::NAN, f64::NAN));
        assert!(!t.accepts(f64::NAN, 0.0));
        assert!(t.accepts(f64::INFINITY, f64::INFINITY));
        assert!(!t.accepts(f64::INFINITY, f64::NEG_INFINITY));
        assert!(Tolerance::default().accepts(1.5, 1.5));
        assert!(!Tolerance::default().accepts(1.5, 1.5000001));
    }

    #[test]
    fn tolerances_resolve_field_then_topic_then_file() {
        let text = r#"
            abs = 1.0
            rel = 0.5
            [topics."/sim/bodies"]
            abs = 2.0
            [topics."/sim/bodies".fields.position_m]
            rel = 0.25
            [topics."/sim/bodies".fields.orientation_xyzw]
            ignore = true
            [topics."/render/frame"]
            ignore = true
        "#;
        let t = Tolerances::from_toml_str(text, Path::new("t.toml")).expect("parses");
        assert_eq!(
            t.for_field("/sim/bodies", "position_m"),
            Some(Tolerance {
                abs: 2.0,
                rel: 0.25
            })
        );
        assert_eq!(
            t.for_field("/sim/bodies", "bodies_per_env"),
            Some(Tolerance { abs: 2.0, rel: 0.5 })
        );
        assert_eq!(t.for_field("/sim/bodies", "orientation_xyzw"), None);
        assert_eq!(
            t.for_field("/events", "kind"),
            Some(Tolerance { abs: 1.0, rel: 0.5 })
        );
        assert_eq!(t.for_field("/render/frame", "payload"), None);
        let err = Tolerances::from_toml_str("absolute = 1", Path::new("bad.toml"))
            .expect_err("unknown key");
        assert!(err.to_string().contains("bad.toml"), "{err}");
    }
}
