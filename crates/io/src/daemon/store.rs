//! Where a received message is made durable before the broker is told it
//! arrived: the recording (`--record`, `[record] enabled`) or, with
//! recording off, a short rolling journal under `<state_dir>/journal`.
//!
//! The daemon analyses each message as it comes, writes it to the store, and
//! owes the broker its acknowledgement. A group commit (the open chunk
//! written and the file synced) then releases the acknowledgements owed, in
//! receive order. So every message the broker counts as delivered is on disk
//! and was analysed; a message whose acknowledgement a crash swallowed is
//! resent to the persistent session and shows as a duplicate, not a loss.
//!
//! A commit happens every [`COMMIT_EVERY`], as soon as `commit_at_messages`
//! ([`COMMIT_AT_PENDING`] by default) acknowledgements are owed (the broker
//! sends no more than its in-flight window before it hears back), and at
//! shutdown.
//!
//! When the store cannot write (a full disk), the message was still analysed:
//! its acknowledgement is released at the next commit, and the failure is
//! counted (`rotortwin_recording_errors_total`) and logged. Holding it back
//! would stop the monitor as well as the recording.

use crate::ingest::mqtt::Ack;
use crate::ingest::recording::SessionError;
use crate::ingest::Recorder;
use std::path::PathBuf;
use std::time::Duration;

/// The longest an acknowledgement waits on its commit.
pub const COMMIT_EVERY: Duration = Duration::from_millis(100);

/// The default of `[record] commit_at_messages`: commit at once when this
/// many acknowledgements are owed, below Mosquitto's default in-flight
/// window of 20 messages per client.
pub const COMMIT_AT_PENDING: usize = 16;

/// What one message's recording did.
#[derive(Debug)]
pub enum Stored {
    /// Written; the path when it opened a new file (rotation).
    Written {
        rotated_to: Option<PathBuf>,
    },
    Failed(SessionError),
    /// No store is configured.
    Nowhere,
}

/// The store and the acknowledgements that wait on it.
pub struct Store {
    recorder: Option<Recorder>,
    owed: Vec<Ack>,
    /// Released by a commit, not yet taken by the MQTT client.
    unsent: Vec<Ack>,
    commit_at: usize,
}

impl Store {
    /// `recorder` is the recording or the journal; None keeps nothing, and
    /// a commit only releases the acknowledgements (with the sequence
    /// numbers saved, as after every commit). A commit is due once
    /// `commit_at` acknowledgements are owed (`[record] commit_at_messages`).
    pub fn new(recorder: Option<Recorder>, commit_at: usize) -> Self {
        Store {
            recorder,
            owed: Vec::new(),
            unsent: Vec::new(),
            commit_at: commit_at.max(1),
        }
    }

    /// Writes one message as received.
    pub fn write(&mut self, topic: &str, recv_ns: i64, payload: &[u8]) -> Stored {
        let Some(r) = &mut self.recorder else {
            return Stored::Nowhere;
        };
        let files = r.files.len();
        match r.write(topic, recv_ns.max(0) as u64, payload) {
            Ok(()) => Stored::Written {
                rotated_to: r.files.last().filter(|_| r.files.len() > files).cloned(),
            },
            Err(e) => Stored::Failed(e),
        }
    }

    /// Owes the broker this message's acknowledgement (after `write`).
    pub fn owe(&mut self, ack: Ack) {
        self.owed.push(ack);
    }

    /// Whether enough is owed to commit before the next tick.
    pub fn due(&self) -> bool {
        self.owed.len() >= self.commit_at
    }

    /// The connection that the owed acknowledgements belong to is gone: the
    /// broker resends those messages to the session, and acknowledging
    /// their old packet ids on a new connection could acknowledge others.
    pub fn forget_owed(&mut self) -> usize {
        std::mem::take(&mut self.unsent).len() + std::mem::take(&mut self.owed).len()
    }

    /// Acknowledgements a commit released that the MQTT client could not
    /// take yet (its request queue was full): they go first, in order, at
    /// the next commit. Dropping them instead would leave the broker's
    /// in-flight window full of messages it never resends on this
    /// connection, and delivery would stop.
    pub fn give_back(&mut self, rest: Vec<Ack>) {
        self.unsent = rest;
    }

    /// Makes everything written durable and returns the acknowledgements it
    /// released, in receive order, with the commit's error if it failed.
    pub fn commit(&mut self, now_ns: i64) -> (Vec<Ack>, Option<SessionError>) {
        let err = match &mut self.recorder {
            Some(r) => r.commit(now_ns.max(0) as u64).err(),
            None => None,
        };
        let mut acks = std::mem::take(&mut self.unsent);
        acks.append(&mut self.owed);
        (acks, err)
    }

    /// Closes the store (after a last commit by the caller): the files
    /// written and the number of messages.
    pub fn finish(mut self) -> (Result<Vec<PathBuf>, SessionError>, u64) {
        match self.recorder.take() {
            Some(r) => {
                let n = r.messages;
                (r.finish(), n)
            }
            None => (Ok(Vec::new()), 0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::{RecorderOptions, SessionHeader, SessionReader};
    use std::collections::HashMap;

    fn ack(pkid: u16) -> Ack {
        Ack { pkid, qos: 1 }
    }

    #[test]
    fn a_committed_message_should_be_readable_from_a_file_that_was_never_closed() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.mcap");
        let r = Recorder::create(
            &p,
            RecorderOptions::default(),
            SessionHeader::default(),
            HashMap::new(),
        )
        .unwrap();
        let mut s = Store::new(Some(r), COMMIT_AT_PENDING);
        for i in 0..5u16 {
            assert!(matches!(s.write("t", i as i64, b"{}"), Stored::Written { .. }));
            s.owe(ack(i));
        }
        let (acks, err) = s.commit(10);
        assert!(err.is_none());
        assert_eq!(
            acks,
            (0..5).map(ack).collect::<Vec<_>>(),
            "released in receive order"
        );
        // A copy of the file as a crash would leave it: no summary, no
        // footer, the committed chunk on disk.
        let crashed = dir.path().join("crashed.mcap");
        std::fs::copy(&p, &crashed).unwrap();
        let got: Vec<_> = SessionReader::open(&crashed, Default::default())
            .unwrap()
            .filter_map(Result::ok)
            .collect();
        assert_eq!(got.len(), 5);
        // Written but not committed: not yet on disk, and nothing released.
        s.write("t", 11, b"{}");
        assert!(s.owed.is_empty());
        drop(s);
    }

    #[test]
    fn without_a_store_a_commit_should_still_release_what_is_owed() {
        let mut s = Store::new(None, COMMIT_AT_PENDING);
        assert!(matches!(s.write("t", 0, b"x"), Stored::Nowhere));
        s.owe(ack(7));
        let (acks, err) = s.commit(0);
        assert_eq!(acks, vec![ack(7)]);
        assert!(err.is_none());
    }

    #[test]
    fn a_store_should_commit_before_the_brokers_in_flight_window_fills() {
        let dir = tempfile::tempdir().unwrap();
        let r = Recorder::create(
            &dir.path().join("s.mcap"),
            RecorderOptions::default(),
            SessionHeader::default(),
            HashMap::new(),
        )
        .unwrap();
        let mut s = Store::new(Some(r), COMMIT_AT_PENDING);
        for i in 0..COMMIT_AT_PENDING as u16 {
            assert!(!s.due(), "due after {i}");
            s.write("t", i as i64, b"{}");
            s.owe(ack(i));
        }
        assert!(s.due());
        assert_eq!(s.forget_owed(), COMMIT_AT_PENDING);
        assert!(!s.due());
    }
}
