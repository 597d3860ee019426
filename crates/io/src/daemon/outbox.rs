//! Alarm events on their way to the broker. Each event is appended to a
//! journal (`<state_dir>/events.jsonl`, synced with the group commit), then
//! handed to the MQTT client in order. An event the client does not take
//! (its request queue is full, as while the broker is away) waits here and
//! is handed over at the next commit; nothing is dropped. Before, the event
//! was dropped with a WARN when the client's 256-slot queue was full.
//!
//! The journal is the plant's alarm history: one JSON line per transition
//! (`{"topic": ..., "event": {...}}`), rotated to `events.jsonl.1` at
//! [`JOURNAL_MAX_BYTES`].

use std::collections::VecDeque;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The journal is rotated (one old copy kept) past this size.
pub const JOURNAL_MAX_BYTES: u64 = 16_000_000;

/// Events held for the client at most; past it the oldest go (with an
/// error): a broker away for that many transitions has bigger problems,
/// and the journal still has them.
pub const MAX_PENDING: usize = 100_000;

pub struct Outbox {
    path: PathBuf,
    journal: Option<File>,
    journal_bytes: u64,
    unsynced: bool,
    pending: VecDeque<(String, Vec<u8>)>,
    dropped: u64,
}

impl Outbox {
    /// Opens (appends to) the journal; without one the events are still
    /// queued and retried, only not journaled.
    pub fn open(path: &Path) -> Outbox {
        let journal = path
            .parent()
            .map(std::fs::create_dir_all)
            .transpose()
            .and_then(|_| std::fs::OpenOptions::new().create(true).append(true).open(path));
        let journal = match journal {
            Ok(f) => Some(f),
            Err(e) => {
                tracing::error!(error = %e, file = %path.display(), "cannot open the alarm event journal");
                None
            }
        };
        let journal_bytes = journal
            .as_ref()
            .and_then(|f| f.metadata().ok())
            .map_or(0, |m| m.len());
        Outbox {
            path: path.to_path_buf(),
            journal,
            journal_bytes,
            unsynced: false,
            pending: VecDeque::new(),
            dropped: 0,
        }
    }

    /// Journals an event and queues it for the client.
    pub fn push(&mut self, topic: &str, event: &impl serde::Serialize) {
        let payload = serde_json::to_vec(event).unwrap_or_default();
        self.journal_line(topic, &payload);
        if self.pending.len() >= MAX_PENDING {
            self.pending.pop_front();
            self.dropped += 1;
            tracing::error!(
                dropped = self.dropped,
                "alarm event backlog full; the oldest left to the journal only"
            );
        }
        self.pending.push_back((topic.to_string(), payload));
    }

    /// `{"topic": ..., "event": <the payload as published>}`: the event is
    /// serialised once, for the client and the journal.
    fn journal_line(&mut self, topic: &str, payload: &[u8]) {
        let Some(f) = &mut self.journal else { return };
        let mut line = b"{\"topic\":".to_vec();
        line.extend(serde_json::to_vec(topic).unwrap_or_default());
        line.extend_from_slice(b",\"event\":");
        line.extend_from_slice(payload);
        line.extend_from_slice(b"}\n");
        match f.write_all(&line) {
            Ok(()) => {
                self.journal_bytes += line.len() as u64;
                self.unsynced = true;
            }
            Err(e) => tracing::error!(error = %e, "cannot append to the alarm event journal"),
        }
        if self.journal_bytes > JOURNAL_MAX_BYTES {
            self.rotate();
        }
    }

    fn rotate(&mut self) {
        self.sync();
        let old = self.path.with_extension("jsonl.1");
        if std::fs::rename(&self.path, &old).is_ok() {
            *self = Outbox {
                pending: std::mem::take(&mut self.pending),
                dropped: self.dropped,
                ..Outbox::open(&self.path)
            };
        }
    }

    /// Makes the journal durable (with the group commit).
    pub fn sync(&mut self) {
        if let (true, Some(f)) = (self.unsynced, &self.journal) {
            if let Err(e) = f.sync_data() {
                tracing::error!(error = %e, "cannot sync the alarm event journal");
            }
            self.unsynced = false;
        }
    }

    /// Hands the waiting events to `publish`, oldest first, until it refuses
    /// one (which stays first in line). Returns how many it took.
    pub fn flush<E>(&mut self, mut publish: impl FnMut(&str, Vec<u8>) -> Result<(), E>) -> usize {
        let mut n = 0;
        while let Some((topic, payload)) = self.pending.front() {
            if publish(topic, payload.clone()).is_err() {
                break;
            }
            self.pending.pop_front();
            n += 1;
        }
        n
    }

    /// Events waiting for the client.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_event_the_client_refuses_should_wait_and_go_out_in_order_later() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("state/events.jsonl");
        let mut o = Outbox::open(&p);
        let mut sent: Vec<String> = Vec::new();
        for i in 0..5 {
            o.push("t", &serde_json::json!({ "i": i }));
        }
        // The client takes two, then its queue is full.
        let mut room = 2;
        let took = o.flush(|_, b| {
            if room == 0 {
                return Err(());
            }
            room -= 1;
            sent.push(String::from_utf8(b).unwrap());
            Ok(())
        });
        assert_eq!((took, o.pending()), (2, 3));
        // Room again: the rest, in order, nothing lost.
        o.flush(|_, b| {
            sent.push(String::from_utf8(b).unwrap());
            Ok::<_, ()>(())
        });
        let want: Vec<String> = (0..5).map(|i| format!("{{\"i\":{i}}}")).collect();
        assert_eq!(sent, want);
        // Every event is in the journal, whole lines.
        o.sync();
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text.lines().count(), 5);
        let first: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
        assert_eq!(first["event"]["i"], 0);
        assert_eq!(first["topic"], "t");
    }
}
