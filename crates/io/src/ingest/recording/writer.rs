//! Writing sessions: MCAP files with rotation by size or time.

use super::{ChannelKind, SessionError, SessionHeader};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Compression, WriteOptions, Writer};
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Recording settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderOptions {
    pub zstd_level: u32,
    pub chunk_bytes: u64,
    /// Start a new file once this many message bytes went into the current one.
    pub rotate_bytes: Option<u64>,
    /// Start a new file once the current one spans this long (by log time).
    pub rotate_ns: Option<u64>,
    /// Keep only this many files on disk, deleting the oldest at rotation
    /// (the journal); None keeps every file (a recording).
    pub keep_files: Option<usize>,
}

/// How long a recorder that failed to write waits before it opens a new
/// file (a full disk is not retried on every message).
pub const RETRY_AFTER_FAILURE_NS: u64 = 10_000_000_000;

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions {
            zstd_level: 3,
            chunk_bytes: 1 << 20,
            rotate_bytes: None,
            rotate_ns: None,
            keep_files: None,
        }
    }
}

struct OpenFile {
    path: PathBuf,
    writer: Writer<BufWriter<File>>,
    /// The same open file, for `sync_data` after a chunk is flushed.
    sync: File,
    /// Messages written since the last commit.
    dirty: bool,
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
    /// After a failed write or commit: no new file before this log time.
    retry_at_ns: Option<u64>,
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
            retry_at_ns: None,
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
        let open = |source| SessionError::Open {
            path: path.clone(),
            source,
        };
        let f = File::create(&path).map_err(open)?;
        let sync = f.try_clone().map_err(open)?;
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
        self.prune();
        self.file = Some(OpenFile {
            path,
            writer,
            sync,
            dirty: false,
            channels: HashMap::new(),
            sequence: 0,
            bytes: 0,
            first_log_ns: None,
        });
        Ok(())
    }

    /// Deletes the oldest files beyond `keep_files`.
    fn prune(&mut self) {
        let Some(keep) = self.opts.keep_files else {
            return;
        };
        while self.files.len() > keep.max(1) {
            let old = self.files.remove(0);
            if let Err(e) = std::fs::remove_file(&old) {
                tracing::warn!(file = %old.display(), error = %e, "cannot delete an old journal file");
            }
        }
    }

    /// A failed write or commit: the file is given up (a writer that failed
    /// once is not trusted with more), and a new one is tried after
    /// [`RETRY_AFTER_FAILURE_NS`].
    fn fail(&mut self, now_ns: u64, e: SessionError) -> SessionError {
        if let Some(f) = self.file.take() {
            // Best effort: what the disk still takes of the summary.
            drop(f);
        }
        self.retry_at_ns = Some(now_ns.saturating_add(RETRY_AFTER_FAILURE_NS));
        e
    }

    /// Makes everything written so far durable: the open chunk is finished
    /// and written, and the file synced (`fdatasync`). A reader of the file
    /// after a crash finds every committed message. Nothing to do when
    /// nothing was written since the last commit.
    pub fn commit(&mut self, now_ns: u64) -> Result<(), SessionError> {
        let Some(f) = self.file.as_mut().filter(|f| f.dirty) else {
            return Ok(());
        };
        let path = f.path.clone();
        let r = f
            .writer
            .flush()
            .map_err(|source| SessionError::Write {
                path: path.clone(),
                source,
            })
            .and_then(|_| {
                f.sync
                    .sync_data()
                    .map_err(|source| SessionError::Io { path, source })
            });
        match r {
            Ok(()) => {
                f.dirty = false;
                Ok(())
            }
            Err(e) => Err(self.fail(now_ns, e)),
        }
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
            f.sync.sync_data().map_err(|source| SessionError::Io {
                path: f.path.clone(),
                source,
            })?;
        }
        Ok(())
    }

    /// Records one message as received. After a failure nothing is written
    /// (an error is returned) until [`RETRY_AFTER_FAILURE_NS`] have passed
    /// in log time; then a new file is opened.
    pub fn write(&mut self, topic: &str, log_time_ns: u64, payload: &[u8]) -> Result<(), SessionError> {
        if let Some(at) = self.retry_at_ns {
            if log_time_ns < at {
                return Err(SessionError::Suspended {
                    path: self.path_for(self.index),
                    retry_in_s: (at - log_time_ns) as f64 * 1e-9,
                });
            }
            self.retry_at_ns = None;
        }
        self.write_inner(topic, log_time_ns, payload)
            .map_err(|e| self.fail(log_time_ns, e))
    }

    fn write_inner(&mut self, topic: &str, log_time_ns: u64, payload: &[u8]) -> Result<(), SessionError> {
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
        // A Sparkplug edge node's other topics (births, deaths, commands)
        // come through its wildcard subscription: same encoding.
        let kind = self
            .kinds
            .get(topic)
            .copied()
            .unwrap_or(if topic.starts_with("spBv1.0/") {
                ChannelKind::SparkplugB
            } else {
                ChannelKind::Unknown
            });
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
        f.dirty = true;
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
