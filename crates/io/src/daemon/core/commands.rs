//! Operator commands on `<prefix>/<asset>/alarms/ack` and `/alarms/shelve`:
//! acknowledge, or shelve for a while. Handled in the core, not in the
//! event loop, so that a replay of a recording applies the recorded
//! commands as the live run did.

use super::auth::{Refused, Signed, Verifier};
use super::{Core, Incoming};
use crate::daemon::events::PayloadKind;
use rotortwin_monitor::twin::{AlarmEvent, AssetTwin, Kind, Severity, MAX_SHELVE_S};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Verb {
    Ack,
    Shelve,
}

impl Verb {
    /// Each verb with the last level of its topic.
    pub(super) const ALL: [(Verb, &'static str); 2] = [(Verb::Ack, "ack"), (Verb::Shelve, "shelve")];
}

/// How commands are checked.
#[derive(Debug, Clone)]
pub(super) enum Policy {
    /// Live: each command's HMAC, time and nonce (no keys: none is taken).
    Verify(Verifier),
    /// Replay: the recording holds only the commands taken live.
    Recorded,
}

/// An operator command (a JSON object; `rotortwin ack` sends the same).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Command {
    #[serde(default)]
    pub kind: Option<Kind>,
    #[serde(default)]
    pub severity: Option<Severity>,
    pub by: String,
    #[serde(default)]
    pub comment: String,
    /// Shelve only: for how long [s].
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// Authentication (daemon::core::auth): send time [UTC ms], a nonce
    /// (hex) and the hex HMAC-SHA256.
    #[serde(default)]
    pub ts_ms: Option<i64>,
    #[serde(default)]
    pub nonce: Option<String>,
    #[serde(default)]
    pub mac: Option<String>,
}

impl Command {
    /// Signs the command for `topic` with the operator's key, as sent at
    /// `ts_ms` with `nonce` (what `rotortwin ack` does): the MAC covers the
    /// same fields [`Command::authenticate`] checks.
    pub fn sign(&mut self, key: &[u8], topic: &str, ts_ms: i64, nonce: String) {
        let mac = super::auth::sign(key, &self.signed(topic, ts_ms, &nonce));
        (self.ts_ms, self.nonce, self.mac) = (Some(ts_ms), Some(nonce), Some(mac));
    }

    /// Checks the command under the policy.
    fn authenticate(&self, policy: &mut Policy, topic: &str, now_ns: i64) -> Result<(), Refused> {
        let Policy::Verify(v) = policy else {
            return Ok(());
        };
        if !v.has_keys() {
            return Err(Refused::Disabled);
        }
        let (Some(ts_ms), Some(nonce), Some(mac)) = (self.ts_ms, &self.nonce, &self.mac) else {
            return Err(Refused::Unsigned);
        };
        v.verify(&self.signed(topic, ts_ms, nonce), mac, now_ns)
    }

    fn signed<'a>(&'a self, topic: &'a str, ts_ms: i64, nonce: &'a str) -> Signed<'a> {
        Signed {
            topic,
            by: &self.by,
            kind: self.kind.map(Kind::label).unwrap_or(""),
            severity: self.severity.map(Severity::label).unwrap_or(""),
            duration_s: self.duration_s,
            comment: &self.comment,
            ts_ms,
            nonce,
        }
    }
}

impl Core {
    pub(super) fn handle_command(&mut self, ai: usize, verb: Verb, m: Incoming<'_>) -> Vec<AlarmEvent> {
        self.last_command_refused = None;
        // A retained command was sent before this subscription, perhaps long
        // ago, and the broker hands it to every new one: applying it would
        // acknowledge or shelve again on every reconnect.
        if m.retain {
            self.reject(ai, m.topic, PayloadKind::Command, "retained", None);
            return Vec::new();
        }
        let cmd: Command = match serde_json::from_slice(m.payload) {
            Ok(c) => c,
            Err(e) => {
                self.reject(ai, m.topic, PayloadKind::Command, "command", Some(&e));
                return Vec::new();
            }
        };
        if let Err(r) = cmd.authenticate(&mut self.commands, m.topic, m.recv_ns) {
            let by = format!("refused a command said to be by `{}`", cmd.by);
            self.reject(ai, m.topic, PayloadKind::Command, r.reason(), Some(&by));
            return Vec::new();
        }
        let events = match verb {
            Verb::Ack => self.acknowledge(ai, &cmd, m.recv_ns),
            Verb::Shelve => self.shelve(ai, &cmd, m),
        };
        if !events.is_empty() {
            self.twin_gauges(ai);
        }
        events
    }

    fn acknowledge(&mut self, ai: usize, cmd: &Command, now: i64) -> Vec<AlarmEvent> {
        let asset = &self.assets[ai].cfg.name;
        tracing::info!(asset, by = %cmd.by, kind = ?cmd.kind, severity = ?cmd.severity, comment = %cmd.comment, "acknowledgement");
        match &mut self.assets[ai].twin {
            Some(t) => t.acknowledge(cmd.kind, cmd.severity, &cmd.by, &cmd.comment, now),
            None => Vec::new(),
        }
    }

    fn shelve(&mut self, ai: usize, cmd: &Command, m: Incoming<'_>) -> Vec<AlarmEvent> {
        let now = m.recv_ns;
        let (Some(k), Some(sv), Some(d)) = (cmd.kind, cmd.severity, cmd.duration_s) else {
            tracing::warn!(topic = m.topic, "shelve needs kind, severity and duration_s");
            return Vec::new();
        };
        let Some(until) = AssetTwin::shelve_until(now, d) else {
            tracing::warn!(
                topic = m.topic,
                duration_s = d,
                max_s = MAX_SHELVE_S,
                "shelve duration_s out of range"
            );
            return Vec::new();
        };
        let asset = &self.assets[ai].cfg.name;
        tracing::info!(asset, by = %cmd.by, kind = ?k, severity = ?sv, duration_s = d, "shelved");
        match &mut self.assets[ai].twin {
            Some(t) => t.shelve(k, sv, until, now),
            None => Vec::new(),
        }
    }
}
