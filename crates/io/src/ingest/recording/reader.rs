//! Reading sessions linearly with bounded memory and checked lengths.

use super::{RecordedMessage, SessionError, SessionHeader};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::HashMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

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
    fn keep_in_header(&mut self, size: usize) -> bool {
        if self.header_bytes.saturating_add(size) <= self.opts.record_limit_bytes {
            self.header_bytes += size;
            true
        } else {
            self.header_records_skipped += 1;
            tracing::warn!(file = %self.path.display(), size, "recording header over its bound; record not kept");
            false
        }
    }

    /// The next message that passes the filters; None at the end of the
    /// file; an error (then None) on a corrupt or truncated file.
    pub fn next_message(&mut self) -> Option<Result<RecordedMessage, SessionError>> {
        while !self.done {
            let step = match self.reader.next_event() {
                None => Step::End,
                Some(Err(source)) => Step::Failed(self.corrupt(source)),
                Some(Ok(LinearReadEvent::ReadRequest(need))) => self.fill(need),
                Some(Ok(LinearReadEvent::Record { opcode, data })) => {
                    // Only the records replay uses are parsed, and only after
                    // their length prefixes are checked against the record:
                    // mcap 0.26 reserves a string's claimed length before
                    // reading it, so a hostile 60-byte record could ask for
                    // gigabytes (found by fuzz/fuzz_targets/replay_mcap.rs).
                    if !matches!(opcode, OP_CHANNEL | OP_MESSAGE | OP_ATTACHMENT | OP_METADATA) {
                        continue;
                    }
                    if !lengths_fit(opcode, data) {
                        Step::Failed(self.corrupt(mcap::McapError::UnexpectedEof))
                    } else {
                        match mcap::parse_record(opcode, data) {
                            Ok(rec) => {
                                let rec = rec.into_owned();
                                self.on_record(rec)
                            }
                            Err(source) => Step::Failed(self.corrupt(source)),
                        }
                    }
                }
            };
            match step {
                Step::Next => {}
                Step::Message(m) => return Some(Ok(m)),
                Step::End => self.done = true,
                Step::Failed(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
        None
    }

    fn corrupt(&self, source: mcap::McapError) -> SessionError {
        SessionError::Corrupt {
            path: self.path.clone(),
            source,
        }
    }

    /// Reads what the reader asked for; a premature end is an error.
    fn fill(&mut self, need: usize) -> Step {
        let buf = self.reader.insert(need);
        match self.input.read(buf) {
            Ok(0) => {
                self.reader.notify_read(0);
                // The reader reports a premature end as an error on the next
                // event; a clean end returns None.
                match self.reader.next_event() {
                    None => Step::End,
                    Some(_) => Step::Failed(SessionError::Truncated {
                        path: self.path.clone(),
                        messages: self.messages,
                    }),
                }
            }
            Ok(n) => {
                self.reader.notify_read(n);
                Step::Next
            }
            Err(source) => Step::Failed(SessionError::Io {
                path: self.path.clone(),
                source,
            }),
        }
    }

    /// A parsed record: a channel, header data, or a message to yield.
    fn on_record(&mut self, rec: mcap::records::Record<'static>) -> Step {
        match rec {
            mcap::records::Record::Channel(c) => {
                let pass = self.opts.topics.as_ref().is_none_or(|t| t.contains(&c.topic));
                self.channels.insert(c.id, (c.topic, pass));
            }
            mcap::records::Record::Metadata(m) => {
                let size = m.name.len() + m.metadata.iter().map(|(k, v)| k.len() + v.len()).sum::<usize>();
                if self.keep_in_header(size) {
                    self.header.metadata.insert(m.name, m.metadata);
                }
            }
            mcap::records::Record::Attachment { header, data, .. } => {
                let size = header.name.len() + header.media_type.len() + data.len();
                if self.keep_in_header(size) {
                    self.header
                        .attachments
                        .push((header.name, header.media_type, data.into_owned()));
                }
            }
            mcap::records::Record::Message { header, data } => {
                let Some((topic, pass)) = self.channels.get(&header.channel_id) else {
                    return Step::Failed(self.corrupt(mcap::McapError::UnknownChannel(
                        header.sequence,
                        header.channel_id,
                    )));
                };
                let t = header.log_time;
                if !pass
                    || self.opts.start_ns.is_some_and(|s| t < s)
                    || self.opts.end_ns.is_some_and(|e| t >= e)
                {
                    return Step::Next;
                }
                self.messages += 1;
                return Step::Message(RecordedMessage {
                    topic: topic.clone(),
                    log_time_ns: t,
                    payload: data.into_owned(),
                });
            }
            _ => {}
        }
        Step::Next
    }
}

/// What one event of the linear reader gave.
enum Step {
    Next,
    Message(RecordedMessage),
    End,
    Failed(SessionError),
}

impl<R: Read> Iterator for SessionReader<R> {
    type Item = Result<RecordedMessage, SessionError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_message()
    }
}

pub(super) const OP_CHANNEL: u8 = 0x04;
pub(super) const OP_MESSAGE: u8 = 0x05;
pub(super) const OP_ATTACHMENT: u8 = 0x09;
pub(super) const OP_METADATA: u8 = 0x0C;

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
