//! The core as a Sparkplug B host application (Sparkplug 3.0): every
//! message of an edge node that feeds a configured sensor or speed source
//! goes past the node tracker ([`rotortwin_codec::sparkplug::host`]) before
//! it is routed. The node's births and deaths reach every decoder of the
//! node; a `seq` gap, data from a node not seen born, or data that needs a
//! birth the decoder does not have, asks the node for a rebirth
//! ([`Action::Sparkplug`]).

use super::{Action, Core, Incoming, Route};
use crate::daemon::events::{InternalEvent, MessageOutcome, RebirthRequested, SparkplugDevice};
use rotortwin_codec::sparkplug::host::{Nodes, Rebirth, Seen};
use rotortwin_codec::{Control, DecodeError, Decoded};
use std::collections::HashMap;

/// The tracked edge nodes and who hears their births and deaths.
#[derive(Default)]
pub(super) struct Host {
    nodes: Nodes,
    /// The sensors and speed sources of each node, by `group/edge`.
    members: HashMap<String, Vec<Route>>,
}

impl Host {
    /// The host of the Sparkplug streams among `streams` (topic, route).
    pub(super) fn new(streams: &[(String, Route)]) -> Self {
        let nodes = Nodes::new(streams.iter().map(|(t, _)| t.as_str()));
        let mut members: HashMap<String, Vec<Route>> = HashMap::new();
        for (t, r) in streams {
            if let Some(k) = Nodes::node_key(t) {
                let m = members.entry(k).or_default();
                if !m.contains(r) {
                    m.push(*r);
                }
            }
        }
        Host { nodes, members }
    }

    /// Whether `topic` is of a tracked node (its wildcard covers it).
    pub(super) fn covers(&self, topic: &str) -> bool {
        Nodes::node_key(topic).is_some_and(|k| self.members.contains_key(&k))
    }

    /// The subscriptions that see all of each node's messages.
    pub(super) fn subscriptions(&self) -> Vec<String> {
        self.nodes.subscriptions()
    }
}

impl Core {
    /// Takes a message of a tracked node: Some(()) when the message is dealt
    /// with here, None when it is a device's, to route by its topic.
    pub(super) fn sparkplug_message(&mut self, m: Incoming<'_>, out: &mut Vec<Action>) -> Option<()> {
        let (seen, rebirth) = self.sparkplug.nodes.observe(m.topic, m.payload, m.recv_ns)?;
        if let Some(r) = rebirth {
            self.push_rebirth(r, out);
        }
        let outcome = match seen {
            Seen::Device => return None,
            Seen::Node => {
                self.node_lifecycle(m);
                "control"
            }
            Seen::StaleDeath | Seen::Other => "control",
            Seen::Command => "command",
        };
        self.emit(MessageOutcome { outcome });
        Some(())
    }

    /// An NBIRTH or NDEATH, handed to each decoder of the node: until a
    /// device's own birth, none of its aliases hold.
    fn node_lifecycle(&mut self, m: Incoming<'_>) {
        let Some(key) = Nodes::node_key(m.topic) else {
            return;
        };
        for route in self.sparkplug.members.get(&key).cloned().unwrap_or_default() {
            match route {
                Route::Sensor(ai, si) => {
                    let r = self.assets[ai].sensors[si].decoder.decode(m.topic, m.payload);
                    if let Ok(Decoded::Control(c)) = r {
                        self.device_control(ai, si, c);
                    }
                }
                Route::Speed(ai) => {
                    let _ = self.assets[ai].speed_decoder.decode(m.topic, m.payload);
                }
                Route::Command(..) | Route::EventEcho | Route::HostState => {}
            }
        }
    }

    /// A birth or death that concerns a sensor: whether it is online.
    pub(super) fn device_control(&mut self, ai: usize, si: usize, c: Control) {
        let online = match c {
            Control::DeviceBirth => true,
            Control::DeviceDeath | Control::NodeDeath | Control::NodeBirth => false,
            Control::Other => return,
        };
        let a = &mut self.assets[ai];
        let s = &mut a.sensors[si];
        s.online = Some(online);
        SparkplugDevice {
            asset: &a.cfg.name,
            sensor: &s.cfg.id,
            node: s.cfg.node,
            online,
            cause: c,
        }
        .emit(&mut self.metrics);
    }

    /// A decode error that a rebirth would cure asks for one.
    pub(super) fn rebirth_if_needed(&mut self, m: Incoming<'_>, e: &DecodeError, out: &mut Vec<Action>) {
        if e.needs_rebirth() {
            if let Some(r) = self.sparkplug.nodes.request(m.topic, e.reason(), m.recv_ns) {
                self.push_rebirth(r, out);
            }
        }
    }

    fn push_rebirth(&mut self, r: Rebirth, out: &mut Vec<Action>) {
        RebirthRequested {
            topic: &r.topic,
            reason: r.reason,
        }
        .emit(&mut self.metrics);
        out.push(Action::Sparkplug {
            topic: r.topic,
            payload: r.payload,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Action, Core, Incoming, Input};
    use crate::daemon::config;
    use rotortwin_codec::sparkplug::{datatype, encode_block, metric, Metric, Payload};
    use rotortwin_codec::AccelBlock;
    use std::path::Path;

    const DDATA: &str = "spBv1.0/plant/DDATA/bs951-01/A302-0018";
    const DBIRTH: &str = "spBv1.0/plant/DBIRTH/bs951-01/A302-0018";
    const NBIRTH: &str = "spBv1.0/plant/NBIRTH/bs951-01";
    const NDEATH: &str = "spBv1.0/plant/NDEATH/bs951-01";

    fn core() -> Core {
        let text = format!(
            r#"
[[asset]]
name = "mill-1"
machine = "szlh420.toml"
[asset.analysis]
window_samples = 1024
overlap = 0.0
[[asset.sensor]]
id = "A302-0018"
format = "sparkplug-b"
topic = "{DDATA}"
node = 9
axes = {{ x = "-x" }}
"#
        );
        let s = config::from_text(
            &text,
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/x.toml"),
        )
        .unwrap();
        Core::new(&s)
    }

    fn feed(core: &mut Core, topic: &str, payload: &[u8], t_s: i64) -> Vec<Action> {
        let now = 1_700_000_000_000_000_000 + t_s * 1_000_000_000;
        core.handle(
            Input::Message(Incoming {
                topic,
                payload,
                recv_ns: now,
                retain: false,
            }),
            now,
        )
    }

    fn certificate(seq: Option<u64>, bd_seq: u64, with_aliases: bool) -> Vec<u8> {
        let mut metrics = vec![Metric {
            name: Some("bdSeq".into()),
            datatype: Some(datatype::INT64),
            value: Some(metric::Value::LongValue(bd_seq)),
            ..Default::default()
        }];
        if with_aliases {
            metrics = ["accel/x", "fs_hz", "block_seq", "t0_ns"]
                .iter()
                .zip([
                    datatype::FLOAT_ARRAY,
                    datatype::DOUBLE,
                    datatype::UINT64,
                    datatype::INT64,
                ])
                .enumerate()
                .map(|(i, (n, dt))| Metric {
                    name: Some(n.to_string()),
                    alias: Some(i as u64 + 1),
                    datatype: Some(dt),
                    ..Default::default()
                })
                .collect();
        }
        Payload {
            timestamp: Some(1),
            metrics,
            seq,
            ..Default::default()
        }
        .encode_to_vec()
    }

    /// Block `n` by alias only, without datatypes, with payload `seq`.
    fn bare_block(n: u64, seq: u64) -> Vec<u8> {
        let x: Vec<u8> = (0..256)
            .flat_map(|i| ((i as f32 * 0.1).sin()).to_le_bytes())
            .collect();
        let t0 = 1_700_000_000_000_000_000i64 + n as i64 * 100_000_000;
        let v = [
            metric::Value::BytesValue(x),
            metric::Value::DoubleValue(2560.0),
            metric::Value::LongValue(n),
            metric::Value::LongValue(t0 as u64),
        ];
        Payload {
            timestamp: Some(1),
            metrics: v
                .into_iter()
                .enumerate()
                .map(|(i, value)| Metric {
                    alias: Some(i as u64 + 1),
                    value: Some(value),
                    ..Default::default()
                })
                .collect(),
            seq: Some(seq),
            ..Default::default()
        }
        .encode_to_vec()
    }

    fn rebirths(a: &[Action]) -> usize {
        a.iter()
            .filter(
                |a| matches!(a, Action::Sparkplug { topic, .. } if topic == "spBv1.0/plant/NCMD/bs951-01"),
            )
            .count()
    }

    use prost::Message;

    #[test]
    fn births_deaths_and_gaps_should_steer_aliases_online_state_and_rebirth_requests() {
        let mut c = core();
        // Data before any birth: refused (its aliases mean nothing) and a
        // rebirth asked for.
        assert_eq!(rebirths(&feed(&mut c, DDATA, &bare_block(0, 7), 0)), 1);
        let m = c.metrics();
        assert_eq!(
            m.sum("rotortwin_decode_errors_total", &[("reason", "unknown_alias")]),
            1.0
        );
        // The rebirth: NBIRTH then DBIRTH, then data by alias only.
        assert_eq!(
            rebirths(&feed(&mut c, NBIRTH, &certificate(Some(0), 3, false), 1)),
            0
        );
        assert_eq!(
            rebirths(&feed(&mut c, DBIRTH, &certificate(Some(1), 0, true), 1)),
            0
        );
        assert_eq!(c.health(0)[0].sensors[0].online, Some(true));
        for n in 1..=4 {
            assert_eq!(rebirths(&feed(&mut c, DDATA, &bare_block(n, n + 1), 2)), 0);
        }
        assert_eq!(c.health(0)[0].sensors[0].blocks, 4);
        // A lost message (payload seq 6 -> 8): the node is asked again.
        assert_eq!(rebirths(&feed(&mut c, DDATA, &bare_block(5, 7), 20)), 1);
        // An NDEATH of an older session changes nothing; the current one
        // takes the device offline and its aliases with it.
        feed(&mut c, NDEATH, &certificate(None, 2, false), 21);
        assert_eq!(c.health(0)[0].sensors[0].online, Some(true));
        feed(&mut c, DDATA, &bare_block(6, 8), 21);
        assert_eq!(c.health(0)[0].sensors[0].blocks, 6);
        feed(&mut c, NDEATH, &certificate(None, 3, false), 22);
        assert_eq!(c.health(0)[0].sensors[0].online, Some(false));
        let a = feed(&mut c, DDATA, &bare_block(7, 9), 40);
        assert_eq!(c.health(0)[0].sensors[0].blocks, 6, "old aliases after a death");
        assert_eq!(rebirths(&a), 1);
        // Our own NCMD comes back through the node's wildcard: a command.
        feed(&mut c, "spBv1.0/plant/NCMD/bs951-01", &[], 41);
        let m = c.metrics();
        assert_eq!(
            m.get("rotortwin_ingest_messages_total", &[("outcome", "command")]),
            Some(1.0)
        );
        assert_eq!(
            m.get("rotortwin_ingest_messages_total", &[("outcome", "control")]),
            Some(4.0)
        );
        assert_eq!(m.sum("rotortwin_sparkplug_rebirth_requests_total", &[]), 3.0);
        assert_eq!(
            m.get(
                "rotortwin_sparkplug_device_online",
                &[("asset", "mill-1"), ("node", "9"), ("sensor", "A302-0018")]
            ),
            Some(0.0)
        );
    }

    #[test]
    fn another_device_of_the_node_should_be_counted_as_such_and_self_describing_data_taken() {
        let mut c = core();
        let b = AccelBlock {
            sensor: "A302-0018".into(),
            seq: 0,
            t0_ns: 1_700_000_000_000_000_000,
            fs_hz: 2560.0,
            axes: [Some(vec![0.1; 256]), None, None],
        };
        // Names and datatypes in the data: taken without a birth (and the
        // node, never seen born, asked for one).
        assert_eq!(rebirths(&feed(&mut c, DDATA, &encode_block(&b, 1, true), 0)), 1);
        assert_eq!(c.health(0)[0].sensors[0].blocks, 1);
        feed(
            &mut c,
            "spBv1.0/plant/DDATA/bs951-01/A302-0099",
            &encode_block(&b, 1, true),
            0,
        );
        assert_eq!(
            c.metrics()
                .get("rotortwin_ingest_messages_total", &[("outcome", "other_device")]),
            Some(1.0)
        );
    }
}
