//! Sessions on disk: MCAP recording and bounded-memory replay.
//!
//! A recording holds every received message verbatim (payload bytes as they
//! came off the wire), one channel per topic with its schema and message
//! encoding, in zstd-compressed chunks. A metadata record `rotortwin.session`
//! holds the daemon config and the SHA-256 of each machine file; the machine
//! files themselves are attachments. Replay reads the file linearly with
//! mcap's sans-io reader and a record-length limit, so memory stays bounded
//! whatever the file claims, and messages come back in the order they were
//! received, which makes replay through the same decode path bit for bit.

use mcap::records::{MessageHeader, Metadata};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Attachment, Compression, WriteOptions, Writer};
use prost::Message as _;
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// JSON Schemas of rotortwin's JSON formats, as recorded in MCAP schemas.
pub const ACCEL_V1_SCHEMA: &str = include_str!("../../../../configs/schemas/accel-block-v1.schema.json");
pub const SPEED_V1_SCHEMA: &str = include_str!("../../../../configs/schemas/speed-v1.schema.json");

/// How a topic's messages are encoded, for its MCAP channel and schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ChannelKind {
    AccelJsonV1,
    SpeedJsonV1,
    SparkplugB,
    /// A topic nobody configured: recorded without a schema.
    Unknown,
}

impl ChannelKind {
    /// (schema name, schema encoding, schema data, message encoding).
    fn schema(self) -> Option<(&'static str, &'static str, Vec<u8>, &'static str)> {
        match self {
            ChannelKind::AccelJsonV1 => Some((
                "rotortwin.AccelBlockV1",
                "jsonschema",
                ACCEL_V1_SCHEMA.as_bytes().to_vec(),
                "json",
            )),
            ChannelKind::SpeedJsonV1 => Some((
                "rotortwin.SpeedV1",
                "jsonschema",
                SPEED_V1_SCHEMA.as_bytes().to_vec(),
                "json",
            )),
            ChannelKind::SparkplugB => Some((
                "org.eclipse.tahu.protobuf.Payload",
                "protobuf",
                sparkplug_descriptor_set(),
                "protobuf",
            )),
            ChannelKind::Unknown => None,
        }
    }
}

/// A binary `FileDescriptorSet` of the Sparkplug B subset rotortwin reads
/// (`src/ingest/sparkplug.rs`), built in code so no protoc is needed. MCAP's
/// protobuf schema encoding requires one.
pub fn sparkplug_descriptor_set() -> Vec<u8> {
    use prost_types::field_descriptor_proto::{Label, Type};
    use prost_types::{
        DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet, OneofDescriptorProto,
    };
    let field =
        |name: &str, number: i32, ty: Type, type_name: Option<&str>, label: Label, oneof: Option<i32>| {
            FieldDescriptorProto {
                name: Some(name.into()),
                number: Some(number),
                label: Some(label as i32),
                r#type: Some(ty as i32),
                type_name: type_name.map(Into::into),
                oneof_index: oneof,
                ..Default::default()
            }
        };
    use Label::{Optional as O, Repeated as R};
    let metric = DescriptorProto {
        name: Some("Metric".into()),
        field: vec![
            field("name", 1, Type::String, None, O, None),
            field("alias", 2, Type::Uint64, None, O, None),
            field("timestamp", 3, Type::Uint64, None, O, None),
            field("datatype", 4, Type::Uint32, None, O, None),
            field("is_historical", 5, Type::Bool, None, O, None),
            field("is_transient", 6, Type::Bool, None, O, None),
            field("is_null", 7, Type::Bool, None, O, None),
            field("int_value", 10, Type::Uint32, None, O, Some(0)),
            field("long_value", 11, Type::Uint64, None, O, Some(0)),
            field("float_value", 12, Type::Float, None, O, Some(0)),
            field("double_value", 13, Type::Double, None, O, Some(0)),
            field("boolean_value", 14, Type::Bool, None, O, Some(0)),
            field("string_value", 15, Type::String, None, O, Some(0)),
            field("bytes_value", 16, Type::Bytes, None, O, Some(0)),
        ],
        oneof_decl: vec![OneofDescriptorProto {
            name: Some("value".into()),
            ..Default::default()
        }],
        ..Default::default()
    };
    let payload = DescriptorProto {
        name: Some("Payload".into()),
        field: vec![
            field("timestamp", 1, Type::Uint64, None, O, None),
            field(
                "metrics",
                2,
                Type::Message,
                Some(".org.eclipse.tahu.protobuf.Payload.Metric"),
                R,
                None,
            ),
            field("seq", 3, Type::Uint64, None, O, None),
            field("uuid", 4, Type::String, None, O, None),
            field("body", 5, Type::Bytes, None, O, None),
        ],
        nested_type: vec![metric],
        ..Default::default()
    };
    FileDescriptorSet {
        file: vec![FileDescriptorProto {
            name: Some("sparkplug_b.proto".into()),
            package: Some("org.eclipse.tahu.protobuf".into()),
            message_type: vec![payload],
            syntax: Some("proto2".into()),
            ..Default::default()
        }],
    }
    .encode_to_vec()
}

#[derive(Debug, Error)]
pub enum SessionError {
    #[error("cannot open `{path}`: {source}; check the path and permissions")]
    Open { path: PathBuf, source: std::io::Error },
    #[error("I/O error on `{path}`: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("`{path}` is not a valid MCAP file or is corrupt: {source}")]
    Corrupt { path: PathBuf, source: mcap::McapError },
    #[error("`{path}` ends early (truncated after {messages} messages); the complete part was read")]
    Truncated { path: PathBuf, messages: u64 },
    #[error("MCAP write error on `{path}`: {source}")]
    Write { path: PathBuf, source: mcap::McapError },
}

impl SessionError {
    /// Bounded label for metrics.
    pub fn reason(&self) -> &'static str {
        match self {
            SessionError::Open { .. } => "open",
            SessionError::Io { .. } => "io",
            SessionError::Corrupt { .. } => "corrupt",
            SessionError::Truncated { .. } => "truncated",
            SessionError::Write { .. } => "write",
        }
    }
}

/// One recorded message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordedMessage {
    pub topic: String,
    /// When rotortwin received it (UTC ns).
    pub log_time_ns: u64,
    pub payload: Vec<u8>,
}

/// What a recording says about itself.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SessionHeader {
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments: (name, media type, bytes).
    pub attachments: Vec<(String, String, Vec<u8>)>,
}

/// Recording settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderOptions {
    pub zstd_level: u32,
    pub chunk_bytes: u64,
    /// Start a new file once this many message bytes went into the current one.
    pub rotate_bytes: Option<u64>,
    /// Start a new file once the current one spans this long (by log time).
    pub rotate_ns: Option<u64>,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions {
            zstd_level: 3,
            chunk_bytes: 1 << 20,
            rotate_bytes: None,
            rotate_ns: None,
        }
    }
}

struct OpenFile {
    path: PathBuf,
    writer: Writer<BufWriter<File>>,
    channels: HashMap<String, u16>,
    sequence: u32,
    bytes: u64,
    first_log_ns: Option<u64>,
}

/// Writes sessions to MCAP, rotating by size or time. The first file is
/// exactly `out`; later ones are `out` with `-001`, `-002`, ... before the
/// extension.
pub struct Recorder {
    out: PathBuf,
    opts: RecorderOptions,
    header: SessionHeader,
    kinds: HashMap<String, ChannelKind>,
    file: Option<OpenFile>,
    index: u32,
    /// Every file written so far.
    pub files: Vec<PathBuf>,
    pub messages: u64,
    pub bytes: u64,
}

impl Recorder {
    /// `kinds` maps each configured topic to its encoding; `header` is
    /// written into every file.
    pub fn create(
        out: &Path,
        opts: RecorderOptions,
        header: SessionHeader,
        kinds: HashMap<String, ChannelKind>,
    ) -> Result<Self, SessionError> {
        let mut r = Recorder {
            out: out.to_path_buf(),
            opts,
            header,
            kinds,
            file: None,
            index: 0,
            files: Vec::new(),
            messages: 0,
            bytes: 0,
        };
        r.open_next()?;
        Ok(r)
    }

    fn path_for(&self, index: u32) -> PathBuf {
        if index == 0 {
            return self.out.clone();
        }
        let stem = self
            .out
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let ext = self
            .out
            .extension()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or("mcap".into());
        self.out.with_file_name(format!("{stem}-{index:03}.{ext}"))
    }

    fn open_next(&mut self) -> Result<(), SessionError> {
        let path = self.path_for(self.index);
        self.index += 1;
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|source| SessionError::Open {
                path: parent.to_path_buf(),
                source,
            })?;
        }
        let f = File::create(&path).map_err(|source| SessionError::Open {
            path: path.clone(),
            source,
        })?;
        let werr = |p: &Path| {
            let p = p.to_path_buf();
            move |source| SessionError::Write { path: p, source }
        };
        let mut writer = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_level(self.opts.zstd_level)
            .compression_threads(0)
            .chunk_size(Some(self.opts.chunk_bytes))
            .profile("")
            .library(concat!("rotortwin ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(f))
            .map_err(werr(&path))?;
        for (name, map) in &self.header.metadata {
            writer
                .write_metadata(&Metadata {
                    name: name.clone(),
                    metadata: map.clone(),
                })
                .map_err(werr(&path))?;
        }
        for (name, media_type, data) in &self.header.attachments {
            writer
                .attach(&Attachment {
                    log_time: 0,
                    create_time: 0,
                    name: name.clone(),
                    media_type: media_type.clone(),
                    data: Cow::Borrowed(data),
                })
                .map_err(werr(&path))?;
        }
        self.files.push(path.clone());
        self.file = Some(OpenFile {
            path,
            writer,
            channels: HashMap::new(),
            sequence: 0,
            bytes: 0,
            first_log_ns: None,
        });
        Ok(())
    }

    fn close_current(&mut self) -> Result<(), SessionError> {
        if let Some(mut f) = self.file.take() {
            f.writer.finish().map_err(|source| SessionError::Write {
                path: f.path.clone(),
                source,
            })?;
            let mut inner = f.writer.into_inner();
            inner.flush().map_err(|source| SessionError::Io {
                path: f.path.clone(),
                source,
            })?;
        }
        Ok(())
    }

    /// Records one message as received.
    pub fn write(&mut self, topic: &str, log_time_ns: u64, payload: &[u8]) -> Result<(), SessionError> {
        let rotate = self.file.as_ref().is_some_and(|f| {
            let by_size = self
                .opts
                .rotate_bytes
                .is_some_and(|b| f.bytes > 0 && f.bytes + payload.len() as u64 > b);
            let by_time = self
                .opts
                .rotate_ns
                .zip(f.first_log_ns)
                .is_some_and(|(span, first)| log_time_ns.saturating_sub(first) >= span);
            by_size || by_time
        });
        if rotate || self.file.is_none() {
            self.close_current()?;
            self.open_next()?;
        }
        let kind = self.kinds.get(topic).copied().unwrap_or(ChannelKind::Unknown);
        let f = self.file.as_mut().expect("a file is open");
        let path = f.path.clone();
        let werr = |source| SessionError::Write {
            path: path.clone(),
            source,
        };
        let channel_id = match f.channels.get(topic) {
            Some(&id) => id,
            None => {
                let (schema_id, encoding) = match kind.schema() {
                    Some((name, enc, data, msg_enc)) => {
                        (f.writer.add_schema(name, enc, &data).map_err(werr)?, msg_enc)
                    }
                    None => (0, "application/octet-stream"),
                };
                let id = f
                    .writer
                    .add_channel(schema_id, topic, encoding, &BTreeMap::new())
                    .map_err(werr)?;
                f.channels.insert(topic.to_string(), id);
                id
            }
        };
        f.writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id,
                    sequence: f.sequence,
                    log_time: log_time_ns,
                    publish_time: log_time_ns,
                },
                payload,
            )
            .map_err(werr)?;
        f.sequence = f.sequence.wrapping_add(1);
        f.bytes += payload.len() as u64;
        f.first_log_ns.get_or_insert(log_time_ns);
        self.messages += 1;
        self.bytes += payload.len() as u64;
        Ok(())
    }

    /// Finishes the current file (summary, footer) and flushes it to disk.
    pub fn finish(mut self) -> Result<Vec<PathBuf>, SessionError> {
        self.close_current()?;
        Ok(std::mem::take(&mut self.files))
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // `finish` is the way to close a recording and see its errors; this
        // only keeps an early exit from leaving a file without its footer.
        let _ = self.close_current();
    }
}

/// Replay filters and bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOptions {
    /// Only these topics (all when None).
    pub topics: Option<Vec<String>>,
    /// Log-time range [start, end) in UTC ns.
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    /// Largest record (or chunk buffer) the reader will allocate.
    pub record_limit_bytes: usize,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            topics: None,
            start_ns: None,
            end_ns: None,
            record_limit_bytes: 64 << 20,
        }
    }
}

/// Reads a recording linearly, in file order, with bounded memory.
pub struct SessionReader<R: Read> {
    path: PathBuf,
    input: R,
    reader: LinearReader,
    opts: ReplayOptions,
    /// channel id -> topic, and whether the topic passes the filter.
    channels: HashMap<u16, (String, bool)>,
    pub header: SessionHeader,
    /// Bytes kept in `header` so far: metadata and attachments together are
    /// bounded by `record_limit_bytes`, as each record is.
    header_bytes: usize,
    /// Metadata and attachment records not kept for that bound.
    pub header_records_skipped: u64,
    pub messages: u64,
    done: bool,
}

impl SessionReader<File> {
    pub fn open(path: &Path, opts: ReplayOptions) -> Result<Self, SessionError> {
        let f = File::open(path).map_err(|source| SessionError::Open {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self::new(path, f, opts))
    }
}

impl<R: Read> SessionReader<R> {
    pub fn new(path: &Path, input: R, opts: ReplayOptions) -> Self {
        let reader = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_record_length_limit(opts.record_limit_bytes)
                .with_validate_chunk_crcs(true)
                // Check a chunk's CRC before yielding any of its messages, so a
                // corrupt chunk gives an error, never altered messages.
                .with_prevalidate_chunk_crcs(true),
        );
        SessionReader {
            path: path.to_path_buf(),
            input,
            reader,
            opts,
            channels: HashMap::new(),
            header: SessionHeader::default(),
            header_bytes: 0,
            header_records_skipped: 0,
            messages: 0,
            done: false,
        }
    }

    /// Whether a metadata or attachment record of `size` bytes still fits
    /// the header's bound (a file of many large attachments would otherwise
    /// grow the reader's memory without limit); counts it when not.
    fn keep_in_header(kept: &mut usize, skipped: &mut u64, limit: usize, path: &Path, size: usize) -> bool {
        if kept.saturating_add(size) <= limit {
            *kept += size;
            true
        } else {
            *skipped += 1;
            tracing::warn!(file = %path.display(), size, "recording header over its bound; record not kept");
            false
        }
    }

    /// The next message that passes the filters; None at the end of the
    /// file; an error (then None) on a corrupt or truncated file.
    pub fn next_message(&mut self) -> Option<Result<RecordedMessage, SessionError>> {
        if self.done {
            return None;
        }
        loop {
            let ev = match self.reader.next_event() {
                None => {
                    self.done = true;
                    return None;
                }
                Some(Err(source)) => {
                    self.done = true;
                    return Some(Err(SessionError::Corrupt {
                        path: self.path.clone(),
                        source,
                    }));
                }
                Some(Ok(ev)) => ev,
            };
            match ev {
                LinearReadEvent::ReadRequest(need) => {
                    let buf = self.reader.insert(need);
                    match self.input.read(buf) {
                        Ok(0) => {
                            self.reader.notify_read(0);
                            // The reader reports a premature end as an error on the
                            // next event; a clean end returns None.
                            match self.reader.next_event() {
                                None => {
                                    self.done = true;
                                    return None;
                                }
                                Some(_) => {
                                    self.done = true;
                                    return Some(Err(SessionError::Truncated {
                                        path: self.path.clone(),
                                        messages: self.messages,
                                    }));
                                }
                            }
                        }
                        Ok(n) => self.reader.notify_read(n),
                        Err(source) => {
                            self.done = true;
                            return Some(Err(SessionError::Io {
                                path: self.path.clone(),
                                source,
                            }));
                        }
                    }
                }
                LinearReadEvent::Record { opcode, data } => {
                    // Only the records replay uses are parsed, and only after their
                    // length prefixes are checked against the record: mcap 0.26
                    // reserves a string's claimed length before reading it, so a
                    // hostile 60-byte record could ask for gigabytes (found by
                    // fuzz/fuzz_targets/replay_mcap.rs).
                    if !matches!(opcode, OP_CHANNEL | OP_MESSAGE | OP_ATTACHMENT | OP_METADATA) {
                        continue;
                    }
                    if !lengths_fit(opcode, data) {
                        self.done = true;
                        return Some(Err(SessionError::Corrupt {
                            path: self.path.clone(),
                            source: mcap::McapError::UnexpectedEof,
                        }));
                    }
                    let rec = match mcap::parse_record(opcode, data) {
                        Ok(r) => r,
                        Err(source) => {
                            self.done = true;
                            return Some(Err(SessionError::Corrupt {
                                path: self.path.clone(),
                                source,
                            }));
                        }
                    };
                    match rec {
                        mcap::records::Record::Channel(c) => {
                            let pass = self.opts.topics.as_ref().is_none_or(|t| t.contains(&c.topic));
                            self.channels.insert(c.id, (c.topic, pass));
                        }
                        mcap::records::Record::Metadata(m) => {
                            let size = m.name.len()
                                + m.metadata.iter().map(|(k, v)| k.len() + v.len()).sum::<usize>();
                            if Self::keep_in_header(
                                &mut self.header_bytes,
                                &mut self.header_records_skipped,
                                self.opts.record_limit_bytes,
                                &self.path,
                                size,
                            ) {
                                self.header.metadata.insert(m.name, m.metadata);
                            }
                        }
                        mcap::records::Record::Attachment { header, data, .. } => {
                            let size = header.name.len() + header.media_type.len() + data.len();
                            let keep = Self::keep_in_header(
                                &mut self.header_bytes,
                                &mut self.header_records_skipped,
                                self.opts.record_limit_bytes,
                                &self.path,
                                size,
                            );
                            if keep {
                                self.header.attachments.push((
                                    header.name,
                                    header.media_type,
                                    data.into_owned(),
                                ));
                            }
                        }
                        mcap::records::Record::Message { header, data } => {
                            let Some((topic, pass)) = self.channels.get(&header.channel_id) else {
                                self.done = true;
                                return Some(Err(SessionError::Corrupt {
                                    path: self.path.clone(),
                                    source: mcap::McapError::UnknownChannel(
                                        header.sequence,
                                        header.channel_id,
                                    ),
                                }));
                            };
                            let t = header.log_time;
                            if !pass
                                || self.opts.start_ns.is_some_and(|s| t < s)
                                || self.opts.end_ns.is_some_and(|e| t >= e)
                            {
                                continue;
                            }
                            self.messages += 1;
                            return Some(Ok(RecordedMessage {
                                topic: topic.clone(),
                                log_time_ns: t,
                                payload: data.into_owned(),
                            }));
                        }
                        _ => {}
                    }
                }
            }
        }
    }
}

impl<R: Read> Iterator for SessionReader<R> {
    type Item = Result<RecordedMessage, SessionError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_message()
    }
}

const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_ATTACHMENT: u8 = 0x09;
const OP_METADATA: u8 = 0x0C;

/// Walks a record's fields and checks that every length prefix fits in what
/// is left of the record (MCAP spec: strings and byte arrays are u32-length
/// prefixed, maps u32 byte-length prefixed; attachment data u64).
fn lengths_fit(opcode: u8, data: &[u8]) -> bool {
    struct Cur<'a>(&'a [u8]);
    impl Cur<'_> {
        fn skip(&mut self, n: usize) -> Option<()> {
            self.0 = self.0.get(n..)?;
            Some(())
        }
        fn u32(&mut self) -> Option<usize> {
            let b = self.0.get(..4)?;
            let v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize;
            self.skip(4)?;
            Some(v)
        }
        fn u64(&mut self) -> Option<u64> {
            let b: [u8; 8] = self.0.get(..8)?.try_into().ok()?;
            self.skip(8)?;
            Some(u64::from_le_bytes(b))
        }
        fn string(&mut self) -> Option<()> {
            let n = self.u32()?;
            self.skip(n)
        }
        fn map(&mut self) -> Option<()> {
            let n = self.u32()?;
            let mut inner = Cur(self.0.get(..n)?);
            while !inner.0.is_empty() {
                inner.string()?;
                inner.string()?;
            }
            self.skip(n)
        }
    }
    let mut c = Cur(data);
    let ok = match opcode {
        OP_CHANNEL => (|| {
            c.skip(4)?;
            c.string()?;
            c.string()?;
            c.map()
        })(),
        OP_MESSAGE => c.skip(2 + 4 + 8 + 8),
        OP_ATTACHMENT => (|| {
            c.skip(16)?;
            c.string()?;
            c.string()?;
            let n = c.u64()?;
            c.skip(usize::try_from(n).ok()?)?;
            c.skip(4)
        })(),
        OP_METADATA => (|| {
            c.string()?;
            c.map()
        })(),
        _ => Some(()),
    };
    ok.is_some()
}

/// A reader over bytes in memory (tests, fuzzing).
pub fn reader_from_bytes(bytes: &[u8], opts: ReplayOptions) -> SessionReader<&[u8]> {
    SessionReader::new(Path::new("<memory>"), bytes, opts)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> SessionHeader {
        let mut md = BTreeMap::new();
        md.insert(
            "rotortwin.session".to_string(),
            BTreeMap::from([("config".to_string(), "x = 1".to_string())]),
        );
        SessionHeader {
            metadata: md,
            attachments: vec![(
                "machine.toml".into(),
                "application/toml".into(),
                b"[shaft]".to_vec(),
            )],
        }
    }

    fn kinds() -> HashMap<String, ChannelKind> {
        HashMap::from([
            ("a".to_string(), ChannelKind::AccelJsonV1),
            ("s".to_string(), ChannelKind::SparkplugB),
        ])
    }

    #[test]
    fn recorded_messages_should_replay_in_order_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("s.mcap");
        let mut r = Recorder::create(&out, RecorderOptions::default(), header(), kinds()).unwrap();
        let msgs: Vec<RecordedMessage> = (0..500u64)
            .map(|i| RecordedMessage {
                topic: ["a", "s", "other"][i as usize % 3].into(),
                log_time_ns: 1000 + i * 7,
                payload: (0..(i % 50)).map(|k| (k * i) as u8).collect(),
            })
            .collect();
        for m in &msgs {
            r.write(&m.topic, m.log_time_ns, &m.payload).unwrap();
        }
        assert_eq!(r.finish().unwrap(), vec![out.clone()]);
        let mut rd = SessionReader::open(&out, ReplayOptions::default()).unwrap();
        let back: Vec<RecordedMessage> = rd.by_ref().map(Result::unwrap).collect();
        assert_eq!(back, msgs);
        assert_eq!(rd.header, header());
    }

    #[test]
    fn attachments_beyond_the_readers_bound_should_be_skipped_and_counted_not_kept() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("s.mcap");
        let mut h = SessionHeader::default();
        for k in 0..3 {
            h.attachments.push((
                format!("a{k}"),
                "application/octet-stream".into(),
                vec![k as u8; 600],
            ));
        }
        let mut r = Recorder::create(&out, RecorderOptions::default(), h, kinds()).unwrap();
        r.write("a", 1, &[1]).unwrap();
        r.finish().unwrap();
        let opts = ReplayOptions {
            record_limit_bytes: 1500,
            ..Default::default()
        };
        let mut rd = SessionReader::open(&out, opts).unwrap();
        let got: Vec<RecordedMessage> = rd.by_ref().map(Result::unwrap).collect();
        // Messages are untouched; two attachments fit 1500 bytes, one is skipped.
        assert_eq!(got.len(), 1);
        assert_eq!(rd.header.attachments.len(), 2);
        assert_eq!(rd.header_records_skipped, 1);
    }

    #[test]
    fn replay_should_filter_by_topic_and_time() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("s.mcap");
        let mut r = Recorder::create(&out, RecorderOptions::default(), header(), kinds()).unwrap();
        for i in 0..100u64 {
            r.write(if i % 2 == 0 { "a" } else { "s" }, i, &[i as u8])
                .unwrap();
        }
        r.finish().unwrap();
        let opts = ReplayOptions {
            topics: Some(vec!["a".into()]),
            start_ns: Some(10),
            end_ns: Some(20),
            ..Default::default()
        };
        let got: Vec<u64> = SessionReader::open(&out, opts)
            .unwrap()
            .map(|m| m.unwrap().log_time_ns)
            .collect();
        assert_eq!(got, vec![10, 12, 14, 16, 18]);
    }

    #[test]
    fn rotation_by_size_should_split_files_and_lose_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("s.mcap");
        let opts = RecorderOptions {
            rotate_bytes: Some(1000),
            ..Default::default()
        };
        let mut r = Recorder::create(&out, opts, header(), kinds()).unwrap();
        for i in 0..100u64 {
            r.write("a", i, &[7u8; 100]).unwrap();
        }
        let files = r.finish().unwrap();
        assert_eq!(files.len(), 10);
        assert_eq!(files[1], dir.path().join("s-001.mcap"));
        let mut n = 0;
        for f in &files {
            let mut rd = SessionReader::open(f, ReplayOptions::default()).unwrap();
            n += rd.by_ref().map(Result::unwrap).count();
            assert_eq!(rd.header, header(), "every file carries the session header");
        }
        assert_eq!(n, 100);
    }

    #[test]
    fn rotation_by_time_should_start_a_file_per_interval() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("t.mcap");
        let opts = RecorderOptions {
            rotate_ns: Some(10),
            ..Default::default()
        };
        let mut r = Recorder::create(&out, opts, SessionHeader::default(), kinds()).unwrap();
        for i in 0..35u64 {
            r.write("a", i, b"{}").unwrap();
        }
        assert_eq!(r.finish().unwrap().len(), 4);
    }

    #[test]
    fn truncated_and_corrupt_files_should_give_errors_after_the_good_part() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("s.mcap");
        let opts = RecorderOptions {
            chunk_bytes: 2000,
            ..Default::default()
        };
        let mut r = Recorder::create(&out, opts, header(), kinds()).unwrap();
        for i in 0..400u64 {
            r.write("a", i, format!("{{\"i\":{i}}}").as_bytes()).unwrap();
        }
        r.finish().unwrap();
        let bytes = std::fs::read(&out).unwrap();
        // Truncated at several points: never a panic; the messages read are a
        // prefix of the recording; the end is an error.
        for cut in [0, 5, 8, 100, bytes.len() / 3, bytes.len() / 2, bytes.len() - 30] {
            let mut rd = reader_from_bytes(&bytes[..cut], ReplayOptions::default());
            let mut good = 0u64;
            let mut err = None;
            for m in rd.by_ref() {
                match m {
                    Ok(m) => {
                        assert_eq!(m.log_time_ns, good);
                        good += 1
                    }
                    Err(e) => err = Some(e.reason()),
                }
            }
            assert!(err.is_some(), "cut at {cut}: no error after {good} messages");
        }
        // Flipped bytes: chunk CRCs catch them.
        let mut st = 3u64;
        for trial in 0..200 {
            let mut b = bytes.clone();
            st = st
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let i = 8 + (st >> 33) as usize % (b.len() - 16);
            b[i] ^= 1 << (trial % 8);
            let mut rd = reader_from_bytes(&b, ReplayOptions::default());
            for m in rd.by_ref().flatten() {
                assert!(m.log_time_ns < 400);
            }
        }
    }

    #[test]
    fn a_metadata_record_claiming_a_huge_string_should_be_corrupt_not_an_allocation() {
        // The fuzzer's find, reduced: a metadata record of 17 bytes whose map
        // entry claims a 2.8 GB string.
        let mut b = b"\x89MCAP0\r\n".to_vec();
        let mut body = Vec::new();
        body.extend_from_slice(&4u32.to_le_bytes());
        body.extend_from_slice(b"name");
        body.extend_from_slice(&13u32.to_le_bytes()); // map of 13 bytes
        body.extend_from_slice(&2_818_572_296u32.to_le_bytes()); // a key "of 2.8 GB"
        body.extend_from_slice(&[0u8; 9]);
        b.push(OP_METADATA);
        b.extend_from_slice(&(body.len() as u64).to_le_bytes());
        b.extend_from_slice(&body);
        let mut rd = reader_from_bytes(&b, ReplayOptions::default());
        let r: Vec<_> = rd.by_ref().collect();
        assert!(
            matches!(r.as_slice(), [Err(SessionError::Corrupt { .. })]),
            "{r:?}"
        );
    }

    #[test]
    fn a_hostile_record_length_should_not_allocate_beyond_the_limit() {
        // Magic, then a record claiming 2^60 bytes.
        let mut b = b"\x89MCAP0\r\n".to_vec();
        b.push(0x01);
        b.extend_from_slice(&(1u64 << 60).to_le_bytes());
        b.extend_from_slice(&[0u8; 64]);
        let mut rd = reader_from_bytes(&b, ReplayOptions::default());
        let r: Vec<_> = rd.by_ref().collect();
        assert!(matches!(r.last(), Some(Err(_))), "{r:?}");
    }
}
