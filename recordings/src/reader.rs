//! The tolerant streaming [`Reader`]: complete and truncated files, chunk by chunk.
//!
//! The reader walks the file front to back (it never needs the summary section, so a file whose
//! writer was killed reads the same way as a finished one). Each chunk is decompressed and its CRC
//! checked before any of its messages is handed out, so a message is only ever yielded from a
//! complete, intact chunk. Memory use is one chunk, whatever the file size.
//!
//! A file that ends early (mid-record, mid-chunk, or without footer) is *truncated*: iteration
//! stops cleanly after the last complete chunk and [`Reader::survival`] says how much survived.
//! Anything else that is wrong (bad magic, a CRC mismatch, a malformed record, an undeclared
//! channel, a schema version from the future) is a [`RecordingError`], never a panic.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::McapError;
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::error::RecordingError;
use crate::schema::SCHEMA_VERSION_MAJOR;
use crate::writer::RUN_METADATA;

/// Largest uncompressed chunk the reader accepts (the writer closes chunks at 1 MiB by default).
pub const MAX_CHUNK_UNCOMPRESSED_BYTES: u64 = 256 << 20;
/// Bytes read from the file per read call.
const READ_BLOCK_BYTES: usize = 1 << 20;

/// The `run` metadata of a recording, parsed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunInfo {
    /// Schema version, e.g. `1.0`.
    pub schema_version: String,
    /// Version of the crate that wrote the file.
    pub crate_version: String,
    /// Task name.
    pub task: String,
    /// Git revision of the writer (may be empty).
    pub git_rev: String,
    /// Resolved config, TOML text.
    pub config_toml: String,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Number of envs.
    pub num_envs: u32,
    /// Control step in seconds.
    pub dt_secs: f64,
    /// Every key of the metadata record, including the ones above.
    pub all: BTreeMap<String, String>,
}

/// A channel declared in the file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Channel id.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Schema name, e.g. `mpcrl.v1.BodyStates` (empty without schema).
    pub schema_name: String,
    /// Schema encoding (`protobuf`).
    pub schema_encoding: String,
    /// Message encoding (`protobuf`).
    pub message_encoding: String,
    /// Channel metadata (`latched = true` for name channels).
    pub metadata: BTreeMap<String, String>,
    /// Schema data (a serialized `FileDescriptorSet` for protobuf channels).
    pub schema_data: Arc<[u8]>,
}

/// One message as stored: its channel and its encoded bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedMessage {
    /// The channel.
    pub channel: Arc<ChannelInfo>,
    /// Per-channel sequence number.
    pub sequence: u32,
    /// Log time = sim time in ns.
    pub log_time_ns: u64,
    /// Publish time (wall clock ns, or = log time in deterministic recordings).
    pub publish_time_ns: u64,
    /// Encoded protobuf bytes.
    pub data: Vec<u8>,
}

impl RecordedMessage {
    /// Decodes the payload as `M`; `path` only names the file in the error.
    pub fn decode<M: prost::Message + Default>(&self, path: &Path) -> Result<M, RecordingError> {
        M::decode(self.data.as_slice()).map_err(|source| RecordingError::Decode {
            path: path.to_path_buf(),
            topic: self.channel.topic.clone(),
            schema: self.channel.schema_name.clone(),
            log_time_ns: self.log_time_ns,
            source,
        })
    }
}

/// A decoded message of any schema this crate writes (for replay and viewers).
#[derive(Clone, Debug, PartialEq)]
pub enum Payload {
    /// `/sim/body_names`.
    BodyNames(crate::schema::BodyNames),
    /// `/sim/bodies`.
    Bodies(crate::schema::BodyStates),
    /// `/learn/term_names`.
    TermNames(crate::schema::TermNames),
    /// `/learn/reward_terms`.
    RewardTerms(crate::schema::RewardTerms),
    /// `/learn/landmark_rewards`.
    LandmarkRewards(crate::schema::LandmarkRewards),
    /// `/mpc/plan`.
    MpcPlans(crate::schema::MpcPlans),
    /// `/learn/iteration`.
    Iteration(crate::schema::IterationMetrics),
    /// `/events`.
    Event(crate::schema::Event),
    /// `/tf`.
    FrameTransforms(foxglove::messages::FrameTransforms),
    /// `/scene`.
    SceneUpdate(foxglove::messages::SceneUpdate),
    /// `/render/frame`.
    Image(foxglove::messages::CompressedImage),
    /// A schema this crate does not know: the raw bytes.
    Unknown(Vec<u8>),
}

impl RecordedMessage {
    /// Decodes the payload by its schema name; `path` only names the file in errors.
    pub fn payload(&self, path: &Path) -> Result<Payload, RecordingError> {
        Ok(match self.channel.schema_name.as_str() {
            "mpcrl.v1.BodyNames" => Payload::BodyNames(self.decode(path)?),
            "mpcrl.v1.BodyStates" => Payload::Bodies(self.decode(path)?),
            "mpcrl.v1.TermNames" => Payload::TermNames(self.decode(path)?),
            "mpcrl.v1.RewardTerms" => Payload::RewardTerms(self.decode(path)?),
            "mpcrl.v1.LandmarkRewards" => Payload::LandmarkRewards(self.decode(path)?),
            "mpcrl.v1.MpcPlans" => Payload::MpcPlans(self.decode(path)?),
            "mpcrl.v1.IterationMetrics" => Payload::Iteration(self.decode(path)?),
            "mpcrl.v1.Event" => Payload::Event(self.decode(path)?),
            "foxglove.FrameTransforms" => Payload::FrameTransforms(self.decode(path)?),
            "foxglove.SceneUpdate" => Payload::SceneUpdate(self.decode(path)?),
            "foxglove.CompressedImage" => Payload::Image(self.decode(path)?),
            _ => Payload::Unknown(self.data.clone()),
        })
    }
}

/// Which messages [`Reader`] yields. Default: every topic, all times.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ReadFilter {
    /// Topics to yield; `None` = all.
    pub topics: Option<BTreeSet<String>>,
    /// First log time (ns, inclusive).
    pub start_ns: u64,
    /// Last log time (ns, inclusive).
    pub end_ns: u64,
}

impl Default for ReadFilter {
    fn default() -> Self {
        Self {
            topics: None,
            start_ns: 0,
            end_ns: u64::MAX,
        }
    }
}

impl ReadFilter {
    /// Only these topics.
    pub fn topics<S: AsRef<str>>(topics: &[S]) -> Self {
        Self {
            topics: Some(topics.iter().map(|t| t.as_ref().to_string()).collect()),
            ..Self::default()
        }
    }

    /// Restricts to log times in `[start_ns, end_ns]`.
    pub fn between(mut self, start_ns: u64, end_ns: u64) -> Self {
        self.start_ns = start_ns;
        self.end_ns = end_ns;
        self
    }

    fn accepts(&self, topic: &str, log_time_ns: u64) -> bool {
        log_time_ns >= self.start_ns
            && log_time_ns <= self.end_ns
            && self.topics.as_ref().is_none_or(|t| t.contains(topic))
    }
}

/// How much of a file was read, and whether it was complete.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Survival {
    /// The footer and end magic were read: the writer finished the file.
    pub complete: bool,
    /// The file ended early (killed writer, copy cut short); reading stopped at the last complete chunk.
    pub truncated: bool,
    /// Complete chunks read.
    pub complete_chunks: u64,
    /// Messages in the complete chunks (all topics, before filtering).
    pub messages: u64,
    /// Log-time range of those messages (ns).
    pub time_range_ns: Option<(u64, u64)>,
    /// Log-time range of the last complete chunk (ns).
    pub last_chunk_time_range_ns: Option<(u64, u64)>,
    /// Bytes of the file.
    pub file_bytes: u64,
}

/// Streaming reader of one recording; iterate it for [`RecordedMessage`]s.
pub struct Reader {
    path: PathBuf,
    file: File,
    linear: LinearReader,
    run: RunInfo,
    schemas: BTreeMap<u16, (String, String, Arc<[u8]>)>,
    channels: BTreeMap<u16, Arc<ChannelInfo>>,
    pending: VecDeque<RecordedMessage>,
    filter: ReadFilter,
    survival: Survival,
    done: bool,
    eof: bool,
}

impl std::fmt::Debug for Reader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reader")
            .field("path", &self.path)
            .field("survival", &self.survival)
            .finish()
    }
}

enum Step {
    /// A record other than a chunk, owned.
    Record(Record<'static>),
    /// A chunk record.
    Chunk(mcap::records::ChunkHeader, Vec<u8>),
    /// The file ended cleanly.
    End,
    /// The file ended inside a record.
    Truncated,
}

fn parse_version_major(path: &Path, version: &str) -> Result<u32, RecordingError> {
    version
        .split('.')
        .next()
        .and_then(|m| m.trim().parse::<u32>().ok())
        .ok_or_else(|| RecordingError::BadRunHeader {
            path: path.to_path_buf(),
            field: "schema_version",
            problem: format!("`{version}` is not `MAJOR.MINOR`"),
        })
}

fn parse_run(path: &Path, all: BTreeMap<String, String>) -> Result<RunInfo, RecordingError> {
    let bad = |field: &'static str, problem: String| RecordingError::BadRunHeader {
        path: path.to_path_buf(),
        field,
        problem,
    };
    let get = |k: &str| all.get(k).cloned().unwrap_or_default();
    let schema_version = all
        .get("schema_version")
        .cloned()
        .ok_or_else(|| bad("schema_version", "missing (expected e.g. `1.0`)".into()))?;
    let major = parse_version_major(path, &schema_version)?;
    if major > SCHEMA_VERSION_MAJOR {
        return Err(RecordingError::NewerSchema {
            path: path.to_path_buf(),
            found: schema_version,
            supported: SCHEMA_VERSION_MAJOR,
        });
    }
    let seeds_text = get("seeds");
    let seeds = seeds_text
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| {
            s.trim().parse::<u64>().map_err(|e| {
                bad(
                    "seeds",
                    format!("`{s}`: {e} (expected comma-separated u64)"),
                )
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let num_envs_text = get("num_envs");
    let num_envs = if num_envs_text.is_empty() {
        0
    } else {
        num_envs_text
            .parse::<u32>()
            .map_err(|e| bad("num_envs", format!("`{num_envs_text}`: {e} (expected u32)")))?
    };
    let dt_text = get("dt_secs");
    let dt_secs = if dt_text.is_empty() {
        0.0
    } else {
        dt_text
            .parse::<f64>()
            .map_err(|e| bad("dt_secs", format!("`{dt_text}`: {e} (expected seconds)")))?
    };
    Ok(RunInfo {
        schema_version,
        crate_version: get("crate_version"),
        task: get("task"),
        git_rev: get("git_rev"),
        config_toml: get("config_toml"),
        seeds,
        num_envs,
        dt_secs,
        all,
    })
}

impl Reader {
    /// Opens `path` and reads up to the `run` metadata record; yields every message.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, RecordingError> {
        Self::open_filtered(path, ReadFilter::default())
    }

    /// Opens `path` and reads up to the `run` metadata record; yields the messages `filter` accepts.
    pub fn open_filtered(
        path: impl AsRef<Path>,
        filter: ReadFilter,
    ) -> Result<Self, RecordingError> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(|source| RecordingError::Io {
            path: path.clone(),
            action: "open",
            source,
        })?;
        let file_bytes = file
            .metadata()
            .map_err(|source| RecordingError::Io {
                path: path.clone(),
                action: "stat",
                source,
            })?
            .len();
        // A record longer than the rest of the file reads as truncation (UnexpectedEof); the limit
        // only stops absurd lengths. The buffer grows with what is actually read, never with the
        // declared length.
        let limit = usize::try_from(MAX_CHUNK_UNCOMPRESSED_BYTES).unwrap_or(usize::MAX);
        let options = LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_record_length_limit(limit);
        let mut reader = Self {
            path,
            file,
            linear: LinearReader::new_with_options(options),
            run: RunInfo::default(),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            pending: VecDeque::new(),
            filter,
            survival: Survival {
                file_bytes,
                ..Survival::default()
            },
            done: false,
            eof: false,
        };
        loop {
            match reader.step()? {
                Step::Record(Record::Metadata(m)) if m.name == RUN_METADATA => {
                    reader.run = parse_run(&reader.path, m.metadata)?;
                    return Ok(reader);
                }
                Step::Record(record) => reader.absorb(record)?,
                Step::Chunk(..) | Step::End | Step::Truncated => {
                    return Err(RecordingError::MissingRunHeader {
                        path: reader.path.clone(),
                    });
                }
            }
        }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The `run` metadata.
    pub fn run(&self) -> &RunInfo {
        &self.run
    }

    /// Channels declared so far (all of them once iteration has ended).
    pub fn channels(&self) -> impl Iterator<Item = &ChannelInfo> {
        self.channels.values().map(AsRef::as_ref)
    }

    /// How much has been read so far; final once iteration has ended.
    pub fn survival(&self) -> &Survival {
        &self.survival
    }

    fn mcap_err(&self, stage: &'static str, source: McapError) -> RecordingError {
        RecordingError::Mcap {
            path: self.path.clone(),
            stage,
            source,
        }
    }

    /// Next raw record from the file.
    fn step(&mut self) -> Result<Step, RecordingError> {
        loop {
            let event = match self.linear.next_event() {
                None => return Ok(Step::End),
                Some(Err(McapError::UnexpectedEof)) => return Ok(Step::Truncated),
                // A seeking MCAP writer that was killed mid-chunk leaves its placeholder length.
                Some(Err(McapError::RecordTooLarge { len: u64::MAX, .. })) => {
                    return Ok(Step::Truncated);
                }
                Some(Err(McapError::BadMagic))
                    if self.survival.messages == 0 && self.run.schema_version.is_empty() =>
                {
                    return Err(RecordingError::NotMcap {
                        path: self.path.clone(),
                    });
                }
                Some(Err(e)) => {
                    return Err(RecordingError::Mcap {
                        path: self.path.clone(),
                        stage: "read record",
                        source: e,
                    });
                }
                Some(Ok(event)) => event,
            };
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    if self.eof {
                        // The reader asked again after EOF was notified: it is inside a record.
                        return Ok(Step::Truncated);
                    }
                    let want = need.clamp(1, READ_BLOCK_BYTES);
                    let buf = self.linear.insert(want);
                    let n = loop {
                        match self.file.read(buf) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                            Err(source) => {
                                return Err(RecordingError::Io {
                                    path: self.path.clone(),
                                    action: "read",
                                    source,
                                });
                            }
                        }
                    };
                    if n == 0 {
                        self.eof = true;
                    }
                    self.linear.notify_read(n);
                }
                LinearReadEvent::Record { data, opcode } => {
                    let record = match mcap::parse_record(opcode, data) {
                        Ok(r) => r,
                        Err(e) => {
                            return Err(RecordingError::Mcap {
                                path: self.path.clone(),
                                stage: "parse record",
                                source: e,
                            });
                        }
                    };
                    return Ok(match record {
                        Record::Chunk { header, data } => Step::Chunk(header, data.into_owned()),
                        other => Step::Record(other.into_owned()),
                    });
                }
            }
        }
    }

    /// Handles a non-message record (schema, channel, footer, ...).
    fn absorb(&mut self, record: Record<'static>) -> Result<(), RecordingError> {
        match record {
            Record::Schema { header, data } => {
                let data: Arc<[u8]> = Arc::from(data.as_ref());
                self.schemas
                    .insert(header.id, (header.name, header.encoding, data));
            }
            Record::Channel(c) => {
                let (schema_name, schema_encoding, schema_data) = if c.schema_id == 0 {
                    (String::new(), String::new(), Arc::from(&[][..]))
                } else {
                    self.schemas.get(&c.schema_id).cloned().ok_or_else(|| {
                        self.mcap_err(
                            "read channel",
                            McapError::UnknownSchema(c.topic.clone(), c.schema_id),
                        )
                    })?
                };
                let info = ChannelInfo {
                    id: c.id,
                    topic: c.topic,
                    schema_name,
                    schema_encoding,
                    message_encoding: c.message_encoding,
                    metadata: c.metadata,
                    schema_data,
                };
                if self.channels.get(&c.id).is_none_or(|old| **old != info) {
                    self.channels.insert(c.id, Arc::new(info));
                }
            }
            Record::Footer(_) => self.survival.complete = true,
            Record::Message { header, data } => {
                // An unchunked message (foreign writers); counted like a one-message chunk.
                let msg = self.message(header, data.into_owned())?;
                self.note_messages(&[msg.log_time_ns]);
                if self.filter.accepts(&msg.channel.topic, msg.log_time_ns) {
                    self.pending.push_back(msg);
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn message(
        &self,
        header: mcap::records::MessageHeader,
        data: Vec<u8>,
    ) -> Result<RecordedMessage, RecordingError> {
        let channel = self
            .channels
            .get(&header.channel_id)
            .cloned()
            .ok_or_else(|| RecordingError::UnknownChannel {
                path: self.path.clone(),
                channel_id: header.channel_id,
                log_time_ns: header.log_time,
            })?;
        Ok(RecordedMessage {
            channel,
            sequence: header.sequence,
            log_time_ns: header.log_time,
            publish_time_ns: header.publish_time,
            data,
        })
    }

    fn note_messages(&mut self, times: &[u64]) {
        let (Some(&lo), Some(&hi)) = (times.iter().min(), times.iter().max()) else {
            return;
        };
        self.survival.messages += times.len() as u64;
        self.survival.time_range_ns = Some(match self.survival.time_range_ns {
            None => (lo, hi),
            Some((a, b)) => (a.min(lo), b.max(hi)),
        });
    }

    /// Decodes one chunk completely (CRC checked) before any of its messages is queued.
    fn read_chunk(
        &mut self,
        header: mcap::records::ChunkHeader,
        data: Vec<u8>,
    ) -> Result<(), RecordingError> {
        if header.uncompressed_size > MAX_CHUNK_UNCOMPRESSED_BYTES {
            return Err(RecordingError::ChunkTooLarge {
                path: self.path.clone(),
                chunk_index: self.survival.complete_chunks,
                size: header.uncompressed_size,
                limit: MAX_CHUNK_UNCOMPRESSED_BYTES,
            });
        }
        let (start, end) = (header.message_start_time, header.message_end_time);
        let chunk_index = self.survival.complete_chunks;
        let corrupt = |problem: String| RecordingError::CorruptChunk {
            path: self.path.clone(),
            chunk_index,
            problem,
        };
        let compressed_len = usize::try_from(header.compressed_size).unwrap_or(usize::MAX);
        let Some(compressed) = data.get(..compressed_len) else {
            return Err(corrupt(format!(
                "compressed size {} exceeds the record ({} bytes)",
                header.compressed_size,
                data.len()
            )));
        };
        // Decompress and check the CRC ourselves, under our size limit, before parsing any record:
        // record lengths inside an unchecked chunk are untrusted.
        let expected_len = usize::try_from(header.uncompressed_size).unwrap_or(usize::MAX);
        let plain: Vec<u8> = match header.compression.as_str() {
            "" => compressed.to_vec(),
            "zstd" => zstd::bulk::decompress(compressed, expected_len)
                .map_err(|e| corrupt(format!("zstd: {e}")))?,
            other => {
                return Err(corrupt(format!(
                    "compression `{other}` is not supported (expected `zstd` or none)"
                )));
            }
        };
        if plain.len() != expected_len {
            return Err(corrupt(format!(
                "decompressed to {} bytes, header says {}",
                plain.len(),
                expected_len
            )));
        }
        if header.uncompressed_crc != 0 {
            let crc = crc32fast::hash(&plain);
            if crc != header.uncompressed_crc {
                return Err(corrupt(format!(
                    "CRC {crc:08X}, header says {:08X}",
                    header.uncompressed_crc
                )));
            }
        }
        let plain_header = mcap::records::ChunkHeader {
            compression: String::new(),
            compressed_size: header.uncompressed_size,
            uncompressed_crc: 0,
            ..header
        };
        let chunk = mcap::read::ChunkReader::new(plain_header, &plain)
            .map_err(|e| self.mcap_err("open chunk", e))?;
        let mut records = Vec::new();
        for record in chunk {
            records.push(
                record
                    .map_err(|e| self.mcap_err("read chunk", e))?
                    .into_owned(),
            );
        }
        let mut times = Vec::new();
        let mut out = Vec::new();
        for record in records {
            match record {
                Record::Message { header, data } => {
                    let msg = self.message(header, data.into_owned())?;
                    times.push(msg.log_time_ns);
                    if self.filter.accepts(&msg.channel.topic, msg.log_time_ns) {
                        out.push(msg);
                    }
                }
                other => self.absorb(other)?,
            }
        }
        self.survival.complete_chunks += 1;
        self.survival.last_chunk_time_range_ns = Some((start, end));
        self.note_messages(&times);
        self.pending.extend(out);
        Ok(())
    }

    /// Next message accepted by the filter, `Ok(None)` at the end (clean or truncated).
    pub fn next_message(&mut self) -> Result<Option<RecordedMessage>, RecordingError> {
        loop {
            if let Some(m) = self.pending.pop_front() {
                return Ok(Some(m));
            }
            if self.done {
                return Ok(None);
            }
            let step = match self.step() {
                Ok(s) => s,
                Err(e) => {
                    self.done = true;
                    return Err(e);
                }
            };
            let result = match step {
                Step::End => {
                    self.done = true;
                    Ok(())
                }
                Step::Truncated => {
                    self.done = true;
                    self.survival.truncated = true;
                    Ok(())
                }
                Step::Chunk(header, data) => self.read_chunk(header, data),
                Step::Record(record) => self.absorb(record),
            };
            if let Err(e) = result {
                self.done = true;
                return Err(e);
            }
        }
    }

    /// Reads to the end and returns every accepted message (convenience for tests and small files).
    pub fn read_all(mut self) -> Result<(Vec<RecordedMessage>, RunInfo, Survival), RecordingError> {
        let mut out = Vec::new();
        while let Some(m) = self.next_message()? {
            out.push(m);
        }
        Ok((out, self.run, self.survival))
    }
}

impl Iterator for Reader {
    type Item = Result<RecordedMessage, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_message().transpose()
    }
}

/// Per-topic counts and time range, as [`inspect`] reports them.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicStats {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema_name: String,
    /// Messages.
    pub messages: u64,
    /// Bytes of encoded payload.
    pub payload_bytes: u64,
    /// First and last log time (ns).
    pub time_range_ns: Option<(u64, u64)>,
    /// Whether the channel is latched (written once).
    pub latched: bool,
}

/// What `mpcrl inspect` prints.
#[derive(Clone, Debug, PartialEq)]
pub struct InspectReport {
    /// The file.
    pub path: PathBuf,
    /// Its `run` metadata.
    pub run: RunInfo,
    /// Per topic, in topic order.
    pub topics: Vec<TopicStats>,
    /// How much of the file survived.
    pub survival: Survival,
}

/// Reads the whole file once (streaming) and summarises it.
pub fn inspect(path: impl AsRef<Path>) -> Result<InspectReport, RecordingError> {
    let mut reader = Reader::open(path)?;
    let mut stats: BTreeMap<String, TopicStats> = BTreeMap::new();
    while let Some(m) = reader.next_message()? {
        let s = stats
            .entry(m.channel.topic.clone())
            .or_insert_with(|| TopicStats {
                topic: m.channel.topic.clone(),
                schema_name: m.channel.schema_name.clone(),
                messages: 0,
                payload_bytes: 0,
                time_range_ns: None,
                latched: m
                    .channel
                    .metadata
                    .get("latched")
                    .is_some_and(|v| v == "true"),
            });
        s.messages += 1;
        s.payload_bytes += m.data.len() as u64;
        s.time_range_ns = Some(match s.time_range_ns {
            None => (m.log_time_ns, m.log_time_ns),
            Some((a, b)) => (a.min(m.log_time_ns), b.max(m.log_time_ns)),
        });
    }
    for c in reader.channels() {
        stats.entry(c.topic.clone()).or_insert_with(|| TopicStats {
            topic: c.topic.clone(),
            schema_name: c.schema_name.clone(),
            messages: 0,
            payload_bytes: 0,
            time_range_ns: None,
            latched: c.metadata.get("latched").is_some_and(|v| v == "true"),
        });
    }
    Ok(InspectReport {
        path: reader.path.clone(),
        run: reader.run.clone(),
        topics: stats.into_values().collect(),
        survival: reader.survival.clone(),
    })
}

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

impl std::fmt::Display for InspectReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = &self.survival;
        writeln!(f, "{}", self.path.display())?;
        writeln!(
            f,
            "  schema {}  written by mpcrl-recordings {}  git {}",
            self.run.schema_version,
            self.run.crate_version,
            if self.run.git_rev.is_empty() {
                "-"
            } else {
                &self.run.git_rev
            }
        )?;
        let seeds: Vec<String> = self.run.seeds.iter().map(u64::to_string).collect();
        writeln!(
            f,
            "  task {}  envs {}  dt {} s  seeds [{}]",
            if self.run.task.is_empty() {
                "-"
            } else {
                &self.run.task
            },
            self.run.num_envs,
            self.run.dt_secs,
            seeds.join(", ")
        )?;
        let status = if s.complete {
            "complete".to_string()
        } else if s.truncated {
            format!(
                "TRUNCATED: {} complete chunks survived, last ends at {:.3} s",
                s.complete_chunks,
                s.last_chunk_time_range_ns.map_or(0.0, |r| secs(r.1))
            )
        } else {
            "no footer".to_string()
        };
        writeln!(
            f,
            "  {} bytes, {} messages in {} chunks, {status}",
            s.file_bytes, s.messages, s.complete_chunks
        )?;
        if let Some((a, b)) = s.time_range_ns {
            writeln!(f, "  time {:.3} s .. {:.3} s", secs(a), secs(b))?;
        }
        writeln!(
            f,
            "  {:<30} {:<28} {:>9} {:>12} {:>21}",
            "topic", "schema", "messages", "bytes", "time (s)"
        )?;
        for t in &self.topics {
            let range = t.time_range_ns.map_or("-".to_string(), |(a, b)| {
                format!("{:.3} .. {:.3}", secs(a), secs(b))
            });
            let name = if t.latched {
                format!("{} (latched)", t.topic)
            } else {
                t.topic.clone()
            };
            writeln!(
                f,
                "  {:<30} {:<28} {:>9} {:>12} {:>21}",
                name, t.schema_name, t.messages, t.payload_bytes, range
            )?;
        }
        if !self.run.config_toml.is_empty() {
            writeln!(f, "  config:")?;
            for line in self.run.config_toml.lines() {
                writeln!(f, "    {line}")?;
            }
        }
        Ok(())
    }
}

/// Rewrites a (possibly truncated) recording as a finished MCAP with summary and footer: every
/// message of its complete chunks, the same `run` metadata and `config.toml` attachment. Tools that
/// need the summary (the Python seeking reader, Foxglove's fast open) then read it normally.
/// Returns how much of `src` survived.
pub fn recover(src: impl AsRef<Path>, dst: impl AsRef<Path>) -> Result<Survival, RecordingError> {
    let dst = dst.as_ref();
    let mut reader = Reader::open(src)?;
    let mcap_err = |stage, source| RecordingError::Mcap {
        path: dst.to_path_buf(),
        stage,
        source,
    };
    let file = File::create(dst).map_err(|source| RecordingError::Io {
        path: dst.to_path_buf(),
        action: "create",
        source,
    })?;
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .disable_seeking(true)
        .profile("")
        .library(format!(
            "mpcrl-recordings/{} (recovered)",
            env!("CARGO_PKG_VERSION")
        ))
        .create(file)
        .map_err(|e| mcap_err("create", e))?;
    writer
        .write_metadata(&mcap::records::Metadata {
            name: RUN_METADATA.into(),
            metadata: reader.run().all.clone(),
        })
        .map_err(|e| mcap_err("write run metadata", e))?;
    if !reader.run().config_toml.is_empty() {
        writer
            .attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: crate::writer::CONFIG_ATTACHMENT.into(),
                media_type: "application/toml".into(),
                data: std::borrow::Cow::Borrowed(reader.run().config_toml.as_bytes()),
            })
            .map_err(|e| mcap_err("write config attachment", e))?;
    }
    let mut ids: BTreeMap<u16, u16> = BTreeMap::new();
    while let Some(m) = reader.next_message()? {
        let id = match ids.get(&m.channel.id) {
            Some(id) => *id,
            None => {
                let c = &m.channel;
                let schema_id = if c.schema_name.is_empty() {
                    0
                } else {
                    writer
                        .add_schema(&c.schema_name, &c.schema_encoding, &c.schema_data)
                        .map_err(|e| mcap_err("add schema", e))?
                };
                let id = writer
                    .add_channel(schema_id, &c.topic, &c.message_encoding, &c.metadata)
                    .map_err(|e| mcap_err("add channel", e))?;
                ids.insert(c.id, id);
                id
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: m.sequence,
            log_time: m.log_time_ns,
            publish_time: m.publish_time_ns,
        };
        writer
            .write_to_known_channel(&header, &m.data)
            .map_err(|e| mcap_err("write message", e))?;
    }
    writer.finish().map_err(|e| mcap_err("finish", e))?;
    Ok(reader.survival().clone())
}
