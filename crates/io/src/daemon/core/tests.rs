use super::sensor::mapped_axes;
use super::*;
use crate::daemon::config;
use rotortwin_monitor::monitor::pipeline::Window;
use std::f64::consts::PI;
use std::path::Path;

/// The test asset: mill-1 on the bundled machine file, one two-axis
/// sensor at node 2 (y mapped to -y), with `speed` as its `[asset.speed]`
/// table and `extra` after it.
pub(crate) fn settings_with(speed: &str, extra: &str) -> Settings {
    let text = format!(
        r#"
[[asset]]
name = "mill-1"
machine = "szlh420.toml"
[asset.speed]
{speed}
{extra}
[[asset.sensor]]
id = "A302-0017"
topic = "bs951/A302-0017/accel"
node = 2
axes = {{ x = "+x", y = "-y" }}
"#
    );
    config::from_text(
        &text,
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/x.toml"),
    )
    .unwrap()
}

/// The test asset with a JSON speed topic and windows of 1024 samples.
pub(crate) fn settings() -> Settings {
    settings_with(
        r#"topic = "plant/mill-1/speed""#,
        "[asset.analysis]\nwindow_samples = 1024\noverlap = 0.0",
    )
}

fn block_json(seq: u64, n: usize, amp: f64) -> String {
    let fs = 2560.0;
    let t0 = (seq as f64 * n as f64 / fs * 1e9) as i64;
    let x: Vec<String> = (0..n)
        .map(|i| {
            let t = (seq as usize * n + i) as f64 / fs;
            format!("{:.12}", amp * (2.0 * PI * 160.0 * t).sin())
        })
        .collect();
    format!(
        r#"{{"sensor":"A302-0017","seq":{seq},"t0_ns":{t0},"fs_hz":2560.0,"unit":"m/s2","x":[{0}],"y":[{0}]}}"#,
        x.join(",")
    )
}

fn feed(core: &mut Core, topic: &str, payload: &str) -> Vec<Action> {
    feed_as(core, topic, payload, false)
}

fn feed_as(core: &mut Core, topic: &str, payload: &str, retain: bool) -> Vec<Action> {
    core.handle(
        Input::Message(Incoming {
            topic,
            payload: payload.as_bytes(),
            recv_ns: 0,
            retain,
        }),
        0,
    )
}

/// A retained command reaches every new subscription, perhaps long after
/// it was sent: it is counted as rejected, applied never, and kept out of
/// the recording so that a replay cannot apply it either. So is a command
/// without a valid signature. Data topics (a speed a PLC keeps retained)
/// are always recorded.
#[test]
fn a_retained_or_unsigned_command_should_be_counted_and_neither_applied_nor_recorded() {
    let mut s = settings();
    let key = b"0123456789abcdef".to_vec();
    s.commands.keys = config::commands::OperatorKeys([("op".to_string(), key.clone())].into());
    let mut core = Core::new(&s);
    let rejected = |c: &Core, reason: &str| {
        c.metrics()
            .get(
                "rotortwin_decode_errors_total",
                &[("asset", "mill-1"), ("reason", reason)],
            )
            .unwrap_or(0.0)
    };
    let ack = "rotortwin/mill-1/alarms/ack";
    let signed = |nonce: &str| {
        let c = auth::Signed {
            topic: ack,
            by: "op",
            kind: "",
            severity: "",
            duration_s: None,
            comment: "",
            ts_ms: 0,
            nonce,
        };
        format!(
            r#"{{"by":"op","ts_ms":0,"nonce":"{nonce}","mac":"{}"}}"#,
            auth::sign(&key, &c)
        )
    };
    // Each refused command leaves its verdict for the recording instead.
    feed_as(&mut core, ack, &signed("01"), true);
    assert_eq!(rejected(&core, "retained"), 1.0);
    assert!(!core.records(ack), "a retained command is not recorded");
    assert_eq!(core.refused_command(ack), Some("retained"));
    feed_as(&mut core, ack, r#"{"by":"op"}"#, false);
    assert_eq!(rejected(&core, "unauthenticated"), 1.0);
    assert!(!core.records(ack), "an unsigned command is not recorded");
    assert_eq!(core.refused_command(ack), Some("unauthenticated"));
    feed_as(&mut core, ack, &signed("01"), false);
    assert!(core.records(ack), "a signed live command is taken and recorded");
    assert_eq!(core.refused_command(ack), None);
    feed_as(&mut core, ack, &signed("01"), false);
    assert_eq!(rejected(&core, "replayed"), 1.0);
    assert!(!core.records(ack));
    assert_eq!(core.refused_command(ack), Some("replayed"));
    assert_eq!(core.refused_command("bs951/A302-0017/accel"), None);
    assert!(core.records("plant/mill-1/speed"));
    assert!(core.records("bs951/A302-0017/accel"));
    // Without keys, no command is taken at all.
    let mut closed = Core::new(&settings());
    feed_as(&mut closed, ack, &signed("02"), false);
    assert_eq!(rejected(&closed, "commands_disabled"), 1.0);
}

#[test]
fn good_blocks_should_give_windows_with_mapped_signs_and_metrics() {
    let mut core = Core::new(&settings());
    let mut windows = Vec::new();
    for seq in 0..8 {
        for o in feed(&mut core, "bs951/A302-0017/accel", &block_json(seq, 256, 2.0)) {
            if let Action::Window(r) = o {
                windows.push(r);
            }
        }
    }
    assert_eq!(windows.len(), 2);
    let r = &windows[0];
    assert_eq!((r.node, r.samples, r.speed_source), (2, 1024, "fixed"));
    let rms = r.axes[0].indicators.acceleration_rms_m_per_s2;
    assert!((rms / (2.0 / 2f64.sqrt()) - 1.0).abs() < 1e-3, "{rms}");
    // y is mapped to -y: the mapped samples are the negated sensor samples.
    let s = settings();
    let w = Window {
        t0_ns: 0,
        fs_hz: 2560.0,
        axes: [Some(vec![1.0, 2.0]), Some(vec![3.0, 4.0]), None],
    };
    let mapped = mapped_axes(&w, &s.assets[0].sensors[0].axes);
    assert_eq!(
        mapped,
        vec![(Direction::X, vec![1.0, 2.0]), (Direction::Y, vec![-3.0, -4.0])]
    );
    let mt = core.metrics();
    assert_eq!(
        mt.get("rotortwin_windows_total", &[("asset", "mill-1"), ("node", "2")]),
        Some(2.0)
    );
    assert_eq!(
        mt.get("rotortwin_ingest_messages_total", &[("outcome", "accepted")]),
        Some(8.0)
    );
}

#[test]
fn bad_input_should_be_counted_by_reason_without_disturbing_good_data() {
    let mut core = Core::new(&settings());
    let t = "bs951/A302-0017/accel";
    let good: Vec<String> = (0..8).map(|s| block_json(s, 256, 1.0)).collect();
    let bad = [
        ("{oops", "malformed"),
        (
            r#"{"sensor":"A302-0017","seq":"x","t0_ns":0,"fs_hz":1.0,"unit":"g","x":[1]}"#,
            "schema",
        ),
        (
            r#"{"sensor":"A302-0017","seq":1,"t0_ns":0,"fs_hz":0.0,"unit":"g","x":[1]}"#,
            "bad_sample_rate",
        ),
        (
            r#"{"sensor":"A302-0017","seq":1,"t0_ns":0,"fs_hz":-5.0,"unit":"g","x":[1]}"#,
            "bad_sample_rate",
        ),
        (
            r#"{"sensor":"A302-0017","seq":1,"t0_ns":0,"fs_hz":5.0,"unit":"g","x":[1,2],"y":[1]}"#,
            "unequal_axes",
        ),
        (
            r#"{"sensor":"A302-0017","seq":1,"t0_ns":0,"fs_hz":5.0,"unit":"g","x":[1e999]}"#,
            "malformed",
        ),
    ];
    let mut clean = Core::new(&settings());
    let mut expect = Vec::new();
    for g in &good {
        expect.extend(feed(&mut clean, t, g));
    }
    let mut got = Vec::new();
    for (i, g) in good.iter().enumerate() {
        if let Some((b, _)) = bad.get(i % bad.len()) {
            got.extend(feed(&mut core, t, b));
        }
        got.extend(feed(&mut core, t, g));
        // Duplicates and an unknown topic between the good blocks.
        got.extend(feed(&mut core, t, g));
        got.extend(feed(&mut core, "nobody/listens/here", g));
    }
    assert_eq!(got, expect, "bad input changed the good results");
    let m = core.metrics();
    for (_, reason) in bad {
        assert!(
            m.get(
                "rotortwin_decode_errors_total",
                &[("asset", "mill-1"), ("reason", reason)]
            )
            .unwrap_or(0.0)
                >= 1.0,
            "{reason} not counted"
        );
    }
    assert_eq!(
        m.get("rotortwin_ingest_messages_total", &[("outcome", "unknown_topic")]),
        Some(8.0)
    );
    assert_eq!(
        m.get(
            "rotortwin_ingest_blocks_total",
            &[("asset", "mill-1"), ("node", "2"), ("outcome", "duplicate")]
        ),
        Some(8.0)
    );
}

#[test]
fn a_measured_speed_should_be_used_until_it_goes_stale() {
    let mut core = Core::new(&settings());
    feed(&mut core, "plant/mill-1/speed", r#"{"t_ns":0,"speed_rpm":290.0}"#);
    let mut w = Vec::new();
    for seq in 0..120 {
        for o in feed(&mut core, "bs951/A302-0017/accel", &block_json(seq, 256, 1.0)) {
            if let Action::Window(r) = o {
                w.push((r.t0_ns, r.speed_rpm, r.speed_source));
            }
        }
    }
    // 12 s of data in windows of 0.4 s; the reading at t = 0 goes stale after 10 s.
    assert_eq!(w[0].1, 290.0);
    assert_eq!(w[0].2, "measured");
    let last = w.last().unwrap();
    assert!(
        last.0 > 10_000_000_000 && last.1 == 300.0 && last.2 == "fixed",
        "{last:?}"
    );
}

#[test]
fn a_sparkplug_speed_topic_should_subscribe_to_all_of_its_edge_node() {
    let s = settings_with(
        "topic = \"spBv1.0/plant/DDATA/edge-1/speed-1\"\nformat = \"sparkplug-b\"",
        "",
    );
    let t = Core::new(&s).topics();
    // The node's wildcard covers the data, birth and death topics, and
    // the node's own births and deaths. The asset's own events come back
    // to confirm them.
    assert_eq!(
        t,
        [
            "bs951/A302-0017/accel",
            "rotortwin/mill-1/alarms/ack",
            "rotortwin/mill-1/alarms/events",
            "rotortwin/mill-1/alarms/shelve",
            "spBv1.0/plant/+/edge-1/#"
        ]
    );
}

#[test]
fn the_health_input_should_return_one_retained_health_publication_per_asset() {
    let mut core = Core::new(&settings());
    for seq in 0..4 {
        feed(&mut core, "bs951/A302-0017/accel", &block_json(seq, 256, 1.0));
    }
    let actions = core.handle(Input::Health, 2_000_000_000);
    assert_eq!(actions.len(), 1, "{actions:?}");
    let Action::Publish { topic, retain, body } = &actions[0] else {
        panic!("{actions:?}");
    };
    assert_eq!((topic.as_str(), *retain), ("rotortwin/mill-1/health", true));
    let Body::Health(h) = body else { panic!("{body:?}") };
    assert_eq!(h.sensors[0].blocks, 4);
    assert_eq!(h.sensors[0].status, "ok");
    let json: serde_json::Value = serde_json::from_slice(&body.to_json()).unwrap();
    assert_eq!(json["asset"], "mill-1");
    assert!(json.get("twin").is_none(), "no twin, no twin state: {json}");
}

#[test]
fn without_a_twin_start_ticks_and_commands_should_ask_for_nothing() {
    let mut core = Core::new(&settings());
    assert!(core.handle(Input::Start, 0).is_empty());
    assert!(core.handle(Input::Tick, 10_000_000_000).is_empty());
    let ack = feed(&mut core, "rotortwin/mill-1/alarms/ack", r#"{"by":"op"}"#);
    assert!(ack.is_empty());
    // A malformed command is counted, not applied.
    feed(&mut core, "rotortwin/mill-1/alarms/shelve", "{oops");
    assert_eq!(
        core.metrics().get(
            "rotortwin_decode_errors_total",
            &[("asset", "mill-1"), ("reason", "command")]
        ),
        Some(1.0)
    );
}

/// A forged block, its seq and t0 both far ahead: rejected (counted as
/// `t0_ahead`), and the real stream goes on with no duplicate and no gap.
/// (Taken, it moved the stream to its numbering, and every real block after
/// it read as a duplicate.)
#[test]
fn a_block_far_ahead_of_its_receipt_should_be_refused_and_the_stream_kept() {
    let mut core = Core::new(&settings());
    let topic = "bs951/A302-0017/accel";
    let block_at = |core: &mut Core, payload: &str, recv_ns: i64| {
        core.handle(
            Input::Message(Incoming {
                topic,
                payload: payload.as_bytes(),
                recv_ns,
                retain: false,
            }),
            recv_ns,
        )
    };
    let blocks_s = 256.0 / 2560.0;
    let mut windows = 0;
    for seq in 0..40u64 {
        let recv = ((seq as f64 + 1.0) * blocks_s * 1e9) as i64 + 5_000_000;
        if seq == 0 {
            // A day ahead, and a million blocks on, before the first real
            // one (a daemon's start, or a sensor's).
            let forged = block_json(1_000_000, 256, 2.0).replace(
                &format!("\"t0_ns\":{}", (1_000_000.0 * blocks_s * 1e9) as i64),
                &format!("\"t0_ns\":{}", recv + 86_400_000_000_000),
            );
            assert!(forged.contains(&format!("{}", recv + 86_400_000_000_000)));
            assert!(block_at(&mut core, &forged, recv).is_empty());
        }
        for a in block_at(&mut core, &block_json(seq, 256, 2.0), recv) {
            windows += usize::from(matches!(a, Action::Window(_)));
        }
    }
    assert_eq!(windows, 10, "40 blocks of 256 are 10 windows of 1024");
    let m = core.metrics();
    assert_eq!(
        m.get(
            "rotortwin_decode_errors_total",
            &[("asset", "mill-1"), ("reason", "t0_ahead")]
        ),
        Some(1.0)
    );
    assert_eq!(
        m.get("rotortwin_ingest_messages_total", &[("outcome", "accepted")]),
        Some(40.0)
    );
}

/// An alarm event back from the broker is handed to the outbox with its
/// number, never recorded and never counted as a received message; one
/// without a number (an older daemon's, a stranger's) is passed over.
#[test]
fn an_own_event_back_from_the_broker_should_be_handed_on_for_its_confirmation_and_not_recorded() {
    let mut core = Core::new(&settings());
    let topic = "rotortwin/mill-1/alarms/events";
    let payload = r#"{"event_seq":7,"asset":"mill-1","kind":"iso20816"}"#;
    assert_eq!(
        feed(&mut core, topic, payload),
        [Action::EventEchoed {
            seq: 7,
            payload: payload.as_bytes().to_vec()
        }]
    );
    assert!(feed(&mut core, topic, r#"{"asset":"mill-1"}"#).is_empty());
    assert!(feed(&mut core, topic, "{oops").is_empty());
    assert!(!core.records(topic));
    let scrape = core.metrics().render();
    assert!(!scrape.contains("rotortwin_ingest_messages_total{"), "{scrape}");
}
