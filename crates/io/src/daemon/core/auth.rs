//! Operator command authentication: HMAC-SHA256 with a per-operator key,
//! a timestamp and a nonce (docs/reliability.md, "Commands").
//!
//! A command carries `by` (the operator), `ts_ms` (its send time, UTC ms),
//! `nonce` (16 random bytes, hex) and `mac`, the hex HMAC-SHA256 under the
//! operator's key of [`signed_text`]: the topic (so the asset and the verb),
//! every field of the command, the time and the nonce, one per line. The
//! daemon takes a command only when the operator is known, the time is
//! within `max_age_s` of the receipt (either way: a clock ahead is as
//! suspect as one behind), the nonce was not seen within that window, and
//! the MAC checks out (in constant time, by the `hmac` crate). Anything
//! else changes nothing and is counted with its reason.
//!
//! Pure: the keys come in from the config, time comes in with the message.

use hmac::{Hmac, Mac};
use sha2::Sha256;
use std::collections::{BTreeMap, HashSet, VecDeque};

type HmacSha256 = Hmac<Sha256>;

/// The fields a MAC covers, as the sender wrote them.
#[derive(Debug, Clone, PartialEq)]
pub struct Signed<'a> {
    pub topic: &'a str,
    pub by: &'a str,
    /// Serde labels of the alarm kind and severity, or "".
    pub kind: &'a str,
    pub severity: &'a str,
    pub duration_s: Option<f64>,
    pub comment: &'a str,
    pub ts_ms: i64,
    pub nonce: &'a str,
}

/// The text the MAC is computed over.
pub fn signed_text(s: &Signed<'_>) -> String {
    let d = s.duration_s.map(|d| format!("{d:?}")).unwrap_or_default();
    format!(
        "rotortwin-command-v1\n{}\n{}\n{}\n{}\n{d}\n{}\n{}\n{}",
        s.topic, s.by, s.kind, s.severity, s.ts_ms, s.nonce, s.comment
    )
}

/// The hex MAC of a command under `key` (what `rotortwin ack` sends).
pub fn sign(key: &[u8], s: &Signed<'_>) -> String {
    let mut m = HmacSha256::new_from_slice(key).expect("HMAC takes a key of any length");
    m.update(signed_text(s).as_bytes());
    hex::encode(m.finalize().into_bytes())
}

/// Why a command was refused (the metrics' `reason`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refused {
    /// No keys are configured: every command is refused.
    Disabled,
    /// `ts_ms`, `nonce` or `mac` is missing.
    Unsigned,
    UnknownOperator,
    /// The time is further than `max_age_s` from the receipt.
    Expired,
    /// The nonce was seen within the window.
    Replayed,
    BadMac,
}

impl Refused {
    pub fn reason(self) -> &'static str {
        match self {
            Refused::Disabled => "commands_disabled",
            Refused::Unsigned => "unauthenticated",
            Refused::UnknownOperator => "unknown_operator",
            Refused::Expired => "expired",
            Refused::Replayed => "replayed",
            Refused::BadMac => "bad_mac",
        }
    }
}

/// The most nonces kept; past it the oldest go (they are older than the
/// window anyway unless commands come faster than this per window).
const MAX_NONCES: usize = 65_536;

/// The keys and the nonces seen.
#[derive(Debug, Clone, Default)]
pub struct Verifier {
    keys: BTreeMap<String, Vec<u8>>,
    max_age_ns: i64,
    seen: VecDeque<(i64, String)>,
    seen_set: HashSet<String>,
}

impl Verifier {
    pub fn new(keys: BTreeMap<String, Vec<u8>>, max_age_s: f64) -> Self {
        Verifier {
            keys,
            max_age_ns: (max_age_s * 1e9) as i64,
            ..Default::default()
        }
    }

    /// Whether any operator may send commands.
    pub fn has_keys(&self) -> bool {
        !self.keys.is_empty()
    }

    /// Checks a command received at `now_ns`; a command taken has its
    /// nonce remembered.
    pub fn verify(&mut self, s: &Signed<'_>, mac: &str, now_ns: i64) -> Result<(), Refused> {
        if self.keys.is_empty() {
            return Err(Refused::Disabled);
        }
        let key = self.keys.get(s.by).ok_or(Refused::UnknownOperator)?;
        let age = now_ns.saturating_sub(s.ts_ms.saturating_mul(1_000_000));
        if age.unsigned_abs() > self.max_age_ns as u64 {
            return Err(Refused::Expired);
        }
        let mut m = HmacSha256::new_from_slice(key).map_err(|_| Refused::BadMac)?;
        m.update(signed_text(s).as_bytes());
        let mac = hex::decode(mac).map_err(|_| Refused::BadMac)?;
        m.verify_slice(&mac).map_err(|_| Refused::BadMac)?;
        // Only a valid MAC claims a nonce: a forger cannot burn real ones.
        self.forget_before(now_ns - self.max_age_ns);
        if !self.seen_set.insert(s.nonce.to_string()) {
            return Err(Refused::Replayed);
        }
        self.seen.push_back((now_ns, s.nonce.to_string()));
        if self.seen.len() > MAX_NONCES {
            if let Some((_, n)) = self.seen.pop_front() {
                self.seen_set.remove(&n);
            }
        }
        Ok(())
    }

    /// Nonces received before `t_ns` cannot be replayed in time any more.
    fn forget_before(&mut self, t_ns: i64) {
        while self.seen.front().is_some_and(|(t, _)| *t < t_ns) {
            if let Some((_, n)) = self.seen.pop_front() {
                self.seen_set.remove(&n);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NOW_NS: i64 = 1_800_000_000_000_000_000;

    fn cmd(nonce: &str, ts_ms: i64) -> Signed<'_> {
        Signed {
            topic: "rotortwin/mill-1/alarms/shelve",
            by: "alice",
            kind: "clearance",
            severity: "danger",
            duration_s: Some(3600.0),
            comment: "bearing change booked",
            ts_ms,
            nonce,
        }
    }

    fn verifier() -> Verifier {
        Verifier::new(
            BTreeMap::from([("alice".to_string(), b"0123456789abcdef0123".to_vec())]),
            300.0,
        )
    }

    #[test]
    fn a_signed_command_should_be_taken_once_and_its_replay_refused() {
        let mut v = verifier();
        let c = cmd("00aa", NOW_NS / 1_000_000);
        let mac = sign(b"0123456789abcdef0123", &c);
        assert_eq!(v.verify(&c, &mac, NOW_NS), Ok(()));
        assert_eq!(v.verify(&c, &mac, NOW_NS + 1_000_000_000), Err(Refused::Replayed));
    }

    #[test]
    fn any_changed_field_a_wrong_key_or_an_unknown_operator_should_be_refused() {
        let mut v = verifier();
        let c = cmd("01", NOW_NS / 1_000_000);
        let mac = sign(b"0123456789abcdef0123", &c);
        // Another asset or verb (the topic), a longer shelve, another comment.
        for changed in [
            Signed {
                topic: "rotortwin/mill-2/alarms/shelve",
                ..c.clone()
            },
            Signed {
                duration_s: Some(2_592_000.0),
                ..c.clone()
            },
            Signed {
                comment: "",
                ..c.clone()
            },
            Signed {
                severity: "alert",
                ..c.clone()
            },
        ] {
            assert_eq!(
                v.verify(&changed, &mac, NOW_NS),
                Err(Refused::BadMac),
                "{changed:?}"
            );
        }
        let forged = sign(b"not alice's key", &c);
        assert_eq!(v.verify(&c, &forged, NOW_NS), Err(Refused::BadMac));
        assert_eq!(v.verify(&c, "zz", NOW_NS), Err(Refused::BadMac));
        let bob = Signed {
            by: "bob",
            ..c.clone()
        };
        assert_eq!(v.verify(&bob, &mac, NOW_NS), Err(Refused::UnknownOperator));
        // The refusals did not use up the nonce: the real command is taken.
        assert_eq!(v.verify(&c, &mac, NOW_NS), Ok(()));
    }

    #[test]
    fn a_command_older_or_newer_than_the_window_should_be_refused() {
        let mut v = verifier();
        for ts_ms in [NOW_NS / 1_000_000 - 301_000, NOW_NS / 1_000_000 + 301_000] {
            let c = cmd("02", ts_ms);
            let mac = sign(b"0123456789abcdef0123", &c);
            assert_eq!(v.verify(&c, &mac, NOW_NS), Err(Refused::Expired));
        }
    }

    #[test]
    fn without_keys_every_command_should_be_refused() {
        let mut v = Verifier::new(BTreeMap::new(), 300.0);
        let c = cmd("03", NOW_NS / 1_000_000);
        assert_eq!(v.verify(&c, &sign(b"k", &c), NOW_NS), Err(Refused::Disabled));
    }
}
