//! The host side of Sparkplug B 3.0 for the edge nodes rotortwin reads:
//! what a Sparkplug Host Application keeps per edge node (Sparkplug 3.0,
//! section 5: "Host Applications"), as a pure state machine.
//!
//! - An NBIRTH makes the node online, with its `bdSeq` and the payload
//!   `seq` the node's next message must carry.
//! - An NDEATH takes it offline, unless its `bdSeq` is not the current
//!   birth's: that is the will of an older session, delivered late, and it
//!   is ignored.
//! - Every other message of the node carries the next `seq` (0-255,
//!   wrapping, across all its devices). A gap, or data from a node not seen
//!   born since the host started, means the host's view of the node may be
//!   wrong: it asks for a rebirth (NCMD `Node Control/Rebirth` = true, QoS
//!   0), at most once per [`REBIRTH_INTERVAL_NS`] per node.
//! - The decoders ask for one too when a DDATA names an alias, or leaves out
//!   a datatype, that no DBIRTH declared ([`crate::DecodeError::needs_rebirth`]).
//!
//! To see every `seq` of a node the host subscribes to all its topics,
//! `spBv1.0/<group>/+/<edge>/#` ([`Nodes::subscription`]).

use super::{datatype, metric, Metric, Payload};
use prost::Message;
use std::collections::HashMap;

/// The least time between two rebirth requests to one node [ns]: a node
/// answers within a second; asking again sooner only floods it.
pub const REBIRTH_INTERVAL_NS: i64 = 10_000_000_000;

/// What a message of a tracked node is, for the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seen {
    /// NBIRTH or NDEATH: every device of the node is to hear of it.
    Node,
    /// An NDEATH of an earlier session (its `bdSeq` is not the birth's).
    StaleDeath,
    /// A device's message (DBIRTH, DDATA, DDEATH): routed by its topic.
    Device,
    /// NDATA: no samples, nothing to do.
    Other,
    /// NCMD or DCMD: a command to the node (a host's, ours included).
    Command,
}

/// A rebirth request to publish: QoS 0, not retained (Sparkplug 3.0,
/// NCMD).
#[derive(Debug, Clone, PartialEq)]
pub struct Rebirth {
    pub topic: String,
    pub payload: Vec<u8>,
    /// Why: `unborn`, `seq_gap` or a decode error's reason.
    pub reason: &'static str,
}

#[derive(Debug, Clone, Default)]
struct Node {
    born: bool,
    bd_seq: Option<u64>,
    next_seq: Option<u64>,
    last_request_ns: Option<i64>,
}

/// The edge nodes rotortwin reads, by `group/edge`.
#[derive(Debug, Clone, Default)]
pub struct Nodes {
    nodes: HashMap<String, Node>,
}

/// `(group, message type, edge, device)` of a Sparkplug topic with a group.
fn parts(topic: &str) -> Option<(&str, &str, &str, Option<&str>)> {
    super::parse_topic(topic).filter(|(group, ..)| !group.is_empty())
}

/// The top-level `seq` (field 3, a varint) of a payload, read off the wire
/// without decoding the metrics.
fn payload_seq(b: &[u8]) -> Option<u64> {
    let mut seq = None;
    super::walk_fields(b, |field, v| {
        if field == 3 && v.is_some() {
            seq = v;
        }
        seq.is_some()
    });
    seq
}

/// The `bdSeq` metric of a birth or death certificate.
fn bd_seq(payload: &[u8]) -> Option<u64> {
    let p = Payload::decode(payload).ok()?;
    p.metrics
        .iter()
        .find(|m| m.name.as_deref() == Some("bdSeq"))
        .and_then(|m| match m.value {
            Some(metric::Value::LongValue(v)) => Some(v),
            Some(metric::Value::IntValue(v)) => Some(v.into()),
            _ => None,
        })
}

impl Nodes {
    /// Tracks the nodes of these topics (any topic of the node will do).
    pub fn new<'a>(topics: impl IntoIterator<Item = &'a str>) -> Self {
        let nodes = topics
            .into_iter()
            .filter_map(Self::node_key)
            .map(|k| (k, Node::default()))
            .collect();
        Nodes { nodes }
    }

    /// `group/edge` of a Sparkplug topic.
    pub fn node_key(topic: &str) -> Option<String> {
        parts(topic).map(|(g, _, e, _)| format!("{g}/{e}"))
    }

    /// The subscriptions that see every message of the tracked nodes.
    pub fn subscriptions(&self) -> Vec<String> {
        let mut s: Vec<String> = self
            .nodes
            .keys()
            .filter_map(|k| k.split_once('/'))
            .map(|(g, e)| format!("spBv1.0/{g}/+/{e}/#"))
            .collect();
        s.sort();
        s
    }

    /// Whether `topic` is a Sparkplug command (NCMD, DCMD): a host's to an
    /// edge node, ours included, that a node's wildcard brings back.
    pub fn is_command(topic: &str) -> bool {
        matches!(
            parts(topic),
            Some((_, "NCMD", _, None)) | Some((_, "DCMD", _, Some(_)))
        )
    }

    /// Whether a node is online (born, and not dead since).
    pub fn online(&self, key: &str) -> bool {
        self.nodes.get(key).is_some_and(|n| n.born)
    }

    /// Takes note of a message at `now_ns`: None when it is not of a tracked
    /// node; otherwise what it is, and a rebirth request when one is due.
    pub fn observe(&mut self, topic: &str, payload: &[u8], now_ns: i64) -> Option<(Seen, Option<Rebirth>)> {
        let (group, ty, edge, device) = parts(topic)?;
        let node = self.nodes.get_mut(&format!("{group}/{edge}"))?;
        let seq = payload_seq(payload);
        let seen = match (ty, device) {
            ("NBIRTH", None) => {
                node.born = true;
                node.bd_seq = bd_seq(payload);
                node.next_seq = seq.map(|s| (s + 1) % 256);
                return Some((Seen::Node, None));
            }
            ("NDEATH", None) => {
                let stale = matches!((bd_seq(payload), node.bd_seq), (Some(d), Some(b)) if d != b);
                if stale {
                    return Some((Seen::StaleDeath, None));
                }
                node.born = false;
                node.next_seq = None;
                return Some((Seen::Node, None));
            }
            ("NCMD", None) | ("DCMD", Some(_)) => return Some((Seen::Command, None)),
            ("NDATA", None) => Seen::Other,
            (_, Some(_)) => Seen::Device,
            _ => return None,
        };
        let reason = if !node.born {
            Some("unborn")
        } else {
            match (seq, node.next_seq) {
                (Some(s), Some(next)) if s != next => Some("seq_gap"),
                _ => None,
            }
        };
        if let Some(s) = seq {
            node.next_seq = Some((s + 1) % 256);
        }
        let rebirth = reason.and_then(|r| Self::request_for(node, group, edge, r, now_ns));
        Some((seen, rebirth))
    }

    /// A rebirth request for the node of `topic` (a decoder found its birth
    /// missing), unless one went out less than [`REBIRTH_INTERVAL_NS`] ago.
    pub fn request(&mut self, topic: &str, reason: &'static str, now_ns: i64) -> Option<Rebirth> {
        let (group, _, edge, _) = parts(topic)?;
        let node = self.nodes.get_mut(&format!("{group}/{edge}"))?;
        Self::request_for(node, group, edge, reason, now_ns)
    }

    fn request_for(
        node: &mut Node,
        group: &str,
        edge: &str,
        reason: &'static str,
        now_ns: i64,
    ) -> Option<Rebirth> {
        if node
            .last_request_ns
            .is_some_and(|t| now_ns.saturating_sub(t).abs() < REBIRTH_INTERVAL_NS)
        {
            return None;
        }
        node.last_request_ns = Some(now_ns);
        Some(Rebirth {
            topic: format!("spBv1.0/{group}/NCMD/{edge}"),
            payload: rebirth_payload(now_ns),
            reason,
        })
    }
}

/// The NCMD payload that asks an edge node for a rebirth.
pub fn rebirth_payload(now_ns: i64) -> Vec<u8> {
    let ms = (now_ns.max(0) / 1_000_000) as u64;
    Payload {
        timestamp: Some(ms),
        metrics: vec![Metric {
            name: Some("Node Control/Rebirth".into()),
            timestamp: Some(ms),
            datatype: Some(datatype::BOOLEAN),
            value: Some(metric::Value::BooleanValue(true)),
            ..Default::default()
        }],
        seq: None,
        uuid: None,
        body: None,
    }
    .encode_to_vec()
}

/// The host's STATE message (Sparkplug 3.0, section 7.1: JSON, retained,
/// QoS 1 on `spBv1.0/STATE/<host_id>`): online in its birth, offline in its
/// will and at a clean stop, with the same timestamp (ms) in both.
pub fn state_payload(online: bool, timestamp_ms: u64) -> Vec<u8> {
    format!("{{\"online\":{online},\"timestamp\":{timestamp_ms}}}").into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    const DATA: &str = "spBv1.0/plant/DDATA/bs951-01/A302-0017";

    fn with_seq(seq: Option<u64>, bd: Option<u64>) -> Vec<u8> {
        Payload {
            timestamp: Some(1),
            metrics: bd
                .map(|v| Metric {
                    name: Some("bdSeq".into()),
                    datatype: Some(datatype::INT64),
                    value: Some(metric::Value::LongValue(v)),
                    ..Default::default()
                })
                .into_iter()
                .collect(),
            seq,
            uuid: None,
            body: None,
        }
        .encode_to_vec()
    }

    #[test]
    fn data_from_a_node_never_seen_born_should_ask_for_one_rebirth_per_interval() {
        let mut n = Nodes::new([DATA]);
        let (seen, r) = n.observe(DATA, &with_seq(Some(4), None), 0).unwrap();
        assert_eq!(seen, Seen::Device);
        let r = r.expect("a rebirth request");
        assert_eq!(
            (r.topic.as_str(), r.reason),
            ("spBv1.0/plant/NCMD/bs951-01", "unborn")
        );
        let p = Payload::decode(r.payload.as_slice()).unwrap();
        assert_eq!(p.metrics[0].name.as_deref(), Some("Node Control/Rebirth"));
        assert_eq!(p.metrics[0].value, Some(metric::Value::BooleanValue(true)));
        // Within the interval: no second request; after it: one.
        assert!(n
            .observe(DATA, &with_seq(Some(5), None), 9_999_999_999)
            .unwrap()
            .1
            .is_none());
        assert!(n
            .observe(DATA, &with_seq(Some(6), None), 10_000_000_000)
            .unwrap()
            .1
            .is_some());
    }

    #[test]
    fn a_seq_gap_after_a_birth_should_ask_for_a_rebirth_and_the_wrap_should_not() {
        let mut n = Nodes::new([DATA]);
        let birth = "spBv1.0/plant/NBIRTH/bs951-01";
        assert_eq!(
            n.observe(birth, &with_seq(Some(254), Some(3)), 0).unwrap(),
            (Seen::Node, None)
        );
        assert!(n.online("plant/bs951-01"));
        assert!(n
            .observe(DATA, &with_seq(Some(255), None), 1)
            .unwrap()
            .1
            .is_none());
        assert!(n.observe(DATA, &with_seq(Some(0), None), 2).unwrap().1.is_none());
        let r = n.observe(DATA, &with_seq(Some(2), None), 3).unwrap().1.unwrap();
        assert_eq!(r.reason, "seq_gap");
    }

    #[test]
    fn a_death_with_an_older_bdseq_should_be_ignored_and_the_current_one_taken() {
        let mut n = Nodes::new([DATA]);
        let (birth, death) = ("spBv1.0/plant/NBIRTH/bs951-01", "spBv1.0/plant/NDEATH/bs951-01");
        n.observe(birth, &with_seq(Some(0), Some(7)), 0);
        assert_eq!(
            n.observe(death, &with_seq(None, Some(6)), 1).unwrap().0,
            Seen::StaleDeath
        );
        assert!(n.online("plant/bs951-01"));
        assert_eq!(
            n.observe(death, &with_seq(None, Some(7)), 2).unwrap().0,
            Seen::Node
        );
        assert!(!n.online("plant/bs951-01"));
    }

    #[test]
    fn other_nodes_and_foreign_topics_should_not_be_tracked() {
        let mut n = Nodes::new([DATA]);
        assert!(n.observe("spBv1.0/plant/DDATA/other/x", &[], 0).is_none());
        assert!(n.observe("bs951/plant/x", &[], 0).is_none());
        assert_eq!(n.subscriptions(), vec!["spBv1.0/plant/+/bs951-01/#".to_string()]);
        assert_eq!(payload_seq(&[0x18, 0x96, 0x01]), Some(150));
        assert_eq!(payload_seq(&[0x18]), None);
    }

    #[test]
    fn the_state_payload_should_be_sparkplug_json() {
        let v: serde_json::Value = serde_json::from_slice(&state_payload(false, 1_700_000_000_000)).unwrap();
        assert_eq!(v["online"], false);
        assert_eq!(v["timestamp"], 1_700_000_000_000u64);
    }
}
