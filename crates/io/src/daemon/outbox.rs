//! Alarm events on their way to the broker, and the proof that they got
//! there.
//!
//! Each event is numbered (`event_seq`, one sequence per state folder,
//! carried on across restarts), appended to a journal
//! (`<state_dir>/events.jsonl`, synced with the group commit), then handed
//! to the MQTT client in order, at QoS 1, while connected. An event the
//! client does not take waits here and is handed over at the next commit.
//!
//! **Confirmation.** The daemon subscribes to its own event topics: an
//! event that comes back from the broker is in the broker's hands, and is
//! confirmed. The lowest unconfirmed number, and the lowest not yet handed
//! over, are kept in `<state_dir>/events.confirmed`. After a crash, the events of the journal
//! from that number on (handed to the client, perhaps never sent) are
//! published again; so are the unconfirmed ones when the broker answers a
//! reconnection without the session (the client then drops what it held).
//! A republished event carries its first `event_seq`, so a consumer can
//! drop the duplicate. If no event ever came back (for instance an ACL
//! without read on the events topic), a start publishes again only the
//! events never handed over: the daemon cannot tell whether the handed ones
//! got through.
//!
//! The journal is the plant's alarm history: one JSON line per transition
//! (`{"seq": n, "topic": ..., "event": {...}}`), rotated to
//! `events.jsonl.1` at [`JOURNAL_MAX_BYTES`].

use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The journal is rotated (one old copy kept) past this size.
pub const JOURNAL_MAX_BYTES: u64 = 16_000_000;

/// Events held for the client at most; past it the oldest go (with an
/// error): a broker away for that many transitions has bigger problems,
/// and the journal still has them.
pub const MAX_PENDING: usize = 100_000;

/// At a start, at most this many unconfirmed events of the journal are
/// published again (the newest).
pub const MAX_REPUBLISH: usize = 1000;

/// One numbered event, as published.
#[derive(Debug, Clone, PartialEq)]
struct Entry {
    seq: u64,
    topic: String,
    payload: Vec<u8>,
}

/// What became of the events since the last look (for the metrics).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Tally {
    pub journaled: u64,
    pub handed: u64,
    pub confirmed: u64,
    pub republished: u64,
    pub dropped: u64,
}

pub struct Outbox {
    path: PathBuf,
    journal: Option<File>,
    journal_bytes: u64,
    unsynced: bool,
    next_seq: u64,
    /// Not yet handed to the client, oldest (lowest number) first.
    pending: VecDeque<Entry>,
    /// Handed to the client, not yet seen back from the broker.
    handed: BTreeMap<u64, Entry>,
    /// The mark as last saved (None: never saved).
    saved_mark: Option<Mark>,
    /// Confirmations work here: an event came back, now or in an earlier
    /// run.
    confirming: bool,
    tally: Tally,
}

/// A journal line as read back.
#[derive(serde::Deserialize)]
struct Line<'a> {
    #[serde(default)]
    seq: Option<u64>,
    #[serde(borrow)]
    topic: std::borrow::Cow<'a, str>,
    #[serde(borrow)]
    event: &'a serde_json::value::RawValue,
}

/// `{"event_seq":n,` spliced before the event's own fields, which keep
/// their order.
fn numbered(seq: u64, event: &impl serde::Serialize) -> Vec<u8> {
    let body = serde_json::to_vec(event).unwrap_or_default();
    let mut out = format!("{{\"event_seq\":{seq}").into_bytes();
    match body.as_slice() {
        [b'{', b'}'] => out.push(b'}'),
        [b'{', rest @ ..] => {
            out.push(b',');
            out.extend_from_slice(rest);
        }
        // Not an object: carried whole.
        _ => {
            out.extend_from_slice(b",\"event\":");
            out.extend_from_slice(&body);
            out.push(b'}');
        }
    }
    out
}

/// Reads the journal (the rotated copy first): the next number, and the
/// entries numbered `from` on (the newest [`MAX_REPUBLISH`]).
fn read_journal(path: &Path, from: Option<u64>) -> (u64, VecDeque<Entry>) {
    let mut next = 0;
    let mut tail = VecDeque::new();
    for p in [path.with_extension("jsonl.1"), path.to_path_buf()] {
        let Ok(text) = std::fs::read(&p) else { continue };
        // A line cut short by a crash (the last) does not parse: skipped.
        for line in text.split(|&b| b == b'\n').filter(|l| !l.is_empty()) {
            let Ok(l) = serde_json::from_slice::<Line>(line) else {
                continue;
            };
            let Some(seq) = l.seq else { continue };
            next = next.max(seq + 1);
            if from.is_some_and(|f| seq >= f) {
                if tail.len() == MAX_REPUBLISH {
                    tail.pop_front();
                }
                tail.push_back(Entry {
                    seq,
                    topic: l.topic.into_owned(),
                    payload: l.event.get().as_bytes().to_vec(),
                });
            }
        }
    }
    (next, tail)
}

fn confirmed_file(journal: &Path) -> PathBuf {
    journal.with_file_name("events.confirmed")
}

/// Where the events stand, kept in `events.confirmed`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
struct Mark {
    /// The lowest number not seen back from the broker.
    first_unconfirmed: u64,
    /// The lowest number not yet handed to the client.
    first_unhanded: u64,
    /// Whether any event ever came back (else what was handed may or may
    /// not have got through, and is not sent again).
    confirming: bool,
}

impl Mark {
    /// From where a start publishes the journal's events again.
    fn republish_from(self) -> u64 {
        if self.confirming {
            self.first_unconfirmed
        } else {
            self.first_unhanded
        }
    }
}

fn read_mark(journal: &Path) -> Option<Mark> {
    let text = std::fs::read(confirmed_file(journal)).ok()?;
    serde_json::from_slice(&text).ok()
}

/// Whether the file's last byte is not a newline.
fn ends_cut(path: &Path) -> bool {
    use std::os::unix::fs::FileExt;
    let Ok(f) = File::open(path) else { return false };
    let len = f.metadata().map_or(0, |m| m.len());
    let mut last = [b'\n'];
    len > 0 && f.read_exact_at(&mut last, len - 1).is_ok() && last[0] != b'\n'
}

fn open_journal(path: &Path) -> Option<File> {
    let cut = ends_cut(path);
    let journal = path
        .parent()
        .map(std::fs::create_dir_all)
        .transpose()
        .and_then(|_| std::fs::OpenOptions::new().create(true).append(true).open(path));
    match journal {
        Ok(mut f) => {
            // A line cut short by a crash ends here, so the next starts on
            // a line of its own.
            if cut {
                let _ = f.write_all(b"\n");
            }
            Some(f)
        }
        Err(e) => {
            tracing::error!(error = %e, file = %path.display(), "cannot open the alarm event journal");
            None
        }
    }
}

impl Outbox {
    /// Opens (appends to) the journal, carries on its numbering, and queues
    /// again what the broker had not confirmed. Without a journal the
    /// events are still queued and retried, only not journaled.
    pub fn open(path: &Path) -> Outbox {
        let saved_mark = read_mark(path);
        let (next_seq, pending) = read_journal(path, saved_mark.map(Mark::republish_from));
        let journal = open_journal(path);
        let journal_bytes = journal
            .as_ref()
            .and_then(|f| f.metadata().ok())
            .map_or(0, |m| m.len());
        let republished = pending.len() as u64;
        if republished > 0 {
            tracing::warn!(
                events = republished,
                first = pending.front().map(|e| e.seq),
                "alarm events of an earlier run not yet at the broker; published again (same event_seq)"
            );
        }
        Outbox {
            path: path.to_path_buf(),
            journal,
            journal_bytes,
            unsynced: false,
            next_seq,
            pending,
            handed: BTreeMap::new(),
            confirming: saved_mark.is_some_and(|m| m.confirming),
            saved_mark,
            tally: Tally {
                republished,
                ..Tally::default()
            },
        }
    }

    /// Numbers and journals an event, and queues it for the client.
    pub fn push(&mut self, topic: &str, event: &impl serde::Serialize) {
        let seq = self.next_seq;
        self.next_seq += 1;
        let payload = numbered(seq, event);
        self.journal_line(seq, topic, &payload);
        self.tally.journaled += 1;
        if self.pending.len() >= MAX_PENDING {
            self.pending.pop_front();
            self.tally.dropped += 1;
            tracing::error!(
                dropped = self.tally.dropped,
                "alarm event backlog full; the oldest left to the journal only"
            );
        }
        self.pending.push_back(Entry {
            seq,
            topic: topic.to_string(),
            payload,
        });
    }

    /// `{"seq": n, "topic": ..., "event": <the payload as published>}`.
    fn journal_line(&mut self, seq: u64, topic: &str, payload: &[u8]) {
        let Some(f) = &mut self.journal else { return };
        let mut line = format!("{{\"seq\":{seq},\"topic\":").into_bytes();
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
            self.journal = open_journal(&self.path);
            self.journal_bytes = 0;
        }
    }

    /// Makes the journal durable (with the group commit), and saves the
    /// mark if it moved.
    pub fn sync(&mut self) {
        if let (true, Some(f)) = (self.unsynced, &self.journal) {
            if let Err(e) = f.sync_data() {
                tracing::error!(error = %e, "cannot sync the alarm event journal");
            }
            self.unsynced = false;
        }
        let mark = Mark {
            first_unconfirmed: self.first_unconfirmed(),
            first_unhanded: self.pending.front().map_or(self.next_seq, |e| e.seq),
            confirming: self.confirming,
        };
        if self.saved_mark != Some(mark) {
            let body = serde_json::to_vec(&mark).unwrap_or_default();
            match super::state::write_atomic(&confirmed_file(&self.path), &body) {
                Ok(()) => self.saved_mark = Some(mark),
                Err(e) => tracing::error!(error = %e, "cannot save the alarm event mark"),
            }
        }
    }

    /// The lowest number not yet seen back from the broker.
    fn first_unconfirmed(&self) -> u64 {
        let handed = self.handed.keys().next().copied();
        let pending = self.pending.front().map(|e| e.seq);
        handed.into_iter().chain(pending).min().unwrap_or(self.next_seq)
    }

    /// Hands the waiting events to `publish`, oldest first, until it refuses
    /// one (which stays first in line). Returns how many it took.
    pub fn flush<E>(&mut self, mut publish: impl FnMut(&str, Vec<u8>) -> Result<(), E>) -> usize {
        let mut n = 0;
        while let Some(e) = self.pending.front() {
            if publish(&e.topic, e.payload.clone()).is_err() {
                break;
            }
            let e = self.pending.pop_front().expect("a front");
            self.handed.insert(e.seq, e);
            // A broker that never sends the events back (an ACL without
            // read on the events topic) must not grow this without bound;
            // the oldest stay in the journal.
            if self.handed.len() > MAX_PENDING {
                self.handed.pop_first();
            }
            n += 1;
        }
        self.tally.handed += n as u64;
        n
    }

    /// An event came back from the broker: it is in the broker's hands. An
    /// echo that is not one of ours (another publisher on the topic, or a
    /// number already confirmed) changes nothing. Returns whether it was
    /// ours.
    pub fn confirm(&mut self, seq: u64, payload: &[u8]) -> bool {
        let ours = |e: &Entry| e.payload == payload;
        if self.handed.get(&seq).is_some_and(ours) {
            self.handed.remove(&seq);
        } else if let Some(i) = self.pending.iter().position(|e| e.seq == seq && ours(e)) {
            // A republished event whose first publication comes back late.
            self.pending.remove(i);
        } else {
            return false;
        }
        self.tally.confirmed += 1;
        self.confirming = true;
        true
    }

    /// The broker answered a connection without our session: the client
    /// dropped what it held, so every unconfirmed event goes out again,
    /// before the waiting ones.
    pub fn session_lost(&mut self) {
        let again = std::mem::take(&mut self.handed);
        self.tally.republished += again.len() as u64;
        for (_, e) in again.into_iter().rev() {
            self.pending.push_front(e);
        }
    }

    /// Events waiting for the client.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Events handed to the client and not yet confirmed.
    pub fn unconfirmed(&self) -> usize {
        self.handed.len()
    }

    /// What happened since the last call.
    pub fn take_tally(&mut self) -> Tally {
        std::mem::take(&mut self.tally)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seq_of(payload: &[u8]) -> u64 {
        let v: serde_json::Value = serde_json::from_slice(payload).unwrap();
        v["event_seq"].as_u64().unwrap()
    }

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
        let want: Vec<String> = (0..5)
            .map(|i| format!("{{\"event_seq\":{i},\"i\":{i}}}"))
            .collect();
        assert_eq!(sent, want);
        // Every event is in the journal, whole lines.
        o.sync();
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text.lines().count(), 5);
        let first: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
        assert_eq!(first["event"]["i"], 0);
        assert_eq!(first["seq"], 0);
        assert_eq!(first["topic"], "t");
    }

    #[test]
    fn events_handed_over_but_never_seen_back_should_be_published_again_after_a_crash() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("state/events.jsonl");
        let mut o = Outbox::open(&p);
        let mut sent = Vec::new();
        for i in 0..4 {
            o.push("a/alarms/events", &serde_json::json!({ "i": i }));
        }
        o.flush(|_, b| {
            sent.push(b);
            Ok::<_, ()>(())
        });
        // The broker sends back 0 and 1; a stranger's echo of 2 (other
        // bytes) is not a confirmation.
        assert!(o.confirm(0, &sent[0]) && o.confirm(1, &sent[1]));
        assert!(!o.confirm(2, br#"{"event_seq":2,"i":99}"#));
        assert!(!o.confirm(1, &sent[1]), "confirmed once");
        o.sync();
        // The process dies here: 2 and 3 were handed over, not confirmed.
        drop(o);
        let mut o = Outbox::open(&p);
        assert_eq!(o.take_tally().republished, 2);
        let mut again = Vec::new();
        o.flush(|t, b| {
            again.push((t.to_string(), b));
            Ok::<_, ()>(())
        });
        assert_eq!(again.len(), 2);
        assert_eq!(again[0], ("a/alarms/events".to_string(), sent[2].clone()));
        assert_eq!(again[1].1, sent[3], "the same bytes, the same event_seq");
        // The numbering goes on after the journal's last.
        o.push("a/alarms/events", &serde_json::json!({ "i": 4 }));
        let mut next = Vec::new();
        o.flush(|_, b| {
            next.push(b);
            Ok::<_, ()>(())
        });
        assert_eq!(seq_of(&next[0]), 4);
        for (s, b) in [(2, &sent[2]), (3, &sent[3]), (4, &next[0])] {
            assert!(o.confirm(s, b));
        }
        o.sync();
        drop(o);
        let mut o = Outbox::open(&p);
        assert_eq!((o.pending(), o.take_tally().republished), (0, 0), "all confirmed");
    }

    #[test]
    fn a_connection_without_the_session_should_send_the_unconfirmed_events_again_first() {
        let dir = tempfile::tempdir().unwrap();
        let mut o = Outbox::open(&dir.path().join("events.jsonl"));
        let mut sent = Vec::new();
        for i in 0..3 {
            o.push("t", &serde_json::json!({ "i": i }));
        }
        o.flush(|_, b| {
            sent.push(b);
            Ok::<_, ()>(())
        });
        assert!(o.confirm(0, &sent[0]));
        o.push("t", &serde_json::json!({ "i": 3 }));
        o.session_lost();
        let mut order = Vec::new();
        o.flush(|_, b| {
            order.push(seq_of(&b));
            Ok::<_, ()>(())
        });
        assert_eq!(order, [1, 2, 3]);
        assert_eq!(o.take_tally().republished, 2);
    }

    #[test]
    fn without_a_confirmation_ever_only_the_events_never_handed_over_should_go_out_again() {
        // An ACL that never lets the events come back: the daemon cannot
        // tell whether what it handed over got through, and does not flood
        // the plant with copies; what it never handed over surely did not.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("events.jsonl");
        let mut o = Outbox::open(&p);
        o.push("t", &serde_json::json!({ "i": 0 }));
        o.flush(|_, _| Ok::<_, ()>(()));
        // The broker goes away: the next one waits.
        o.push("t", &serde_json::json!({ "i": 1 }));
        o.sync();
        drop(o);
        let mut o = Outbox::open(&p);
        let mut again = Vec::new();
        o.flush(|_, b| {
            again.push(seq_of(&b));
            Ok::<_, ()>(())
        });
        assert_eq!(again, [1]);
    }

    #[test]
    fn a_journal_line_cut_short_by_a_crash_should_be_skipped_and_the_numbering_kept() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("events.jsonl");
        std::fs::write(
            &p,
            "{\"topic\":\"t\",\"event\":{\"old\":true}}\n{\"seq\":7,\"topic\":\"t\",\"event\":{\"event_seq\":7}}\n{\"seq\":8,\"topic\":\"t\",\"ev",
        )
        .unwrap();
        std::fs::write(
            confirmed_file(&p),
            r#"{"first_unconfirmed":7,"first_unhanded":8,"confirming":true}"#,
        )
        .unwrap();
        let mut o = Outbox::open(&p);
        assert_eq!(o.pending(), 1, "7 again; the cut line and the unnumbered one not");
        o.push("t", &serde_json::json!({}));
        let mut got = Vec::new();
        o.flush(|_, b| {
            got.push(String::from_utf8(b).unwrap());
            Ok::<_, ()>(())
        });
        assert_eq!(got, [r#"{"event_seq":7}"#, r#"{"event_seq":8}"#]);
        o.sync();
        let (next, _) = read_journal(&p, None);
        assert_eq!(next, 9, "the line after the cut one reads back");
    }
}
