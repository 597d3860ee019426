//! rotortwin as a Sparkplug B 3.0 host, driven through Mosquitto by an edge
//! node written on a third-party client (pysparkplug 0.6.1 from PyPI;
//! tests/sparkplug/edge_node.py says what it sends). Births, DDATA without
//! datatypes, alias-only DDATA, a device death and a node death, rebirth
//! requests answered, and a session without `t0_ns`: the windows and
//! indicators come out right and every control message is counted.

use crate::common::*;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

const HOST_ID: &str = "rotortwin-test";

fn pysparkplug() -> bool {
    let ok = Command::new("python3")
        .args([
            "-c",
            "import pysparkplug; assert pysparkplug.__version__ == '0.6.1'",
        ])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok {
        skip("python3 with pysparkplug 0.6.1 not found (pip install pysparkplug==0.6.1)");
    }
    ok
}

#[test]
fn a_third_party_sparkplug_edge_node_should_be_read_counted_and_asked_for_rebirths() {
    if !pysparkplug() {
        return;
    }
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let mqtt = format!(
        "[mqtt]\nport = {}\nprotocol = \"5\"\nclient_id = \"rt-sparkplug\"\nsparkplug_host_id = \"{HOST_ID}\"",
        broker.port
    );
    let sensor = sparkplug_sensor();
    let cfg = write_config(dir.path(), &mqtt, mport, &sensor);
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(10), |v| v == 1.0);

    let report = dir.path().join("edge.json");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/sparkplug/edge_node.py");
    let st = Command::new("python3")
        .arg(&script)
        .arg(broker.port.to_string())
        .arg(HOST_ID)
        .arg(&report)
        .status()
        .expect("run the edge node");
    assert!(st.success(), "the edge node failed");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let published = &r["published"];
    let n = |k: &str| published[k].as_f64().unwrap();
    // The host's STATE was online, retained, when the node came up.
    assert_eq!(r["state"]["online"], true, "{r}");
    // Two rebirth requests reached the node: after the device's death, and
    // after the seq gap.
    assert_eq!(r["ncmd_rebirths"], 2, "{r}");
    assert_eq!(
        (n("NBIRTH"), n("DBIRTH"), n("DDEATH"), n("NDEATH")),
        (3.0, 3.0, 1.0, 1.0)
    );
    assert_eq!(n("DDATA"), 109.0);

    let series = |outcome: &str| format!("rotortwin_ingest_messages_total{{outcome=\"{outcome}\"}}");
    let total = n("NBIRTH") + n("DBIRTH") + n("DDEATH") + n("NDEATH") + n("DDATA");
    d.wait_settled(
        &series("control"),
        Duration::from_millis(500),
        Duration::from_secs(10),
    );
    let m = d.scrape();
    let got = |s: &str| metric_in(&m, s);
    // Every message is accounted for: 8 births and deaths as control, the
    // 4 blocks sent with the dead device's aliases refused, the rest taken.
    assert_eq!(got(&series("control")), 8.0, "{m}");
    assert_eq!(
        got(r#"rotortwin_decode_errors_total{asset="mill-1",reason="unknown_alias"}"#),
        4.0
    );
    assert_eq!(
        got(&series("accepted")) + got(&series("decode_error")) + got(&series("control")),
        total
    );
    // Our own two NCMDs came back through the node's wildcard.
    assert_eq!(got(&series("command")), 2.0);
    let rebirths = |reason: &str| {
        got(&format!(
            "rotortwin_sparkplug_rebirth_requests_total{{reason=\"{reason}\",topic=\"spBv1.0/plant/NCMD/bs951-01\"}}"
        ))
    };
    assert_eq!((rebirths("unknown_alias"), rebirths("seq_gap")), (1.0, 1.0));
    // 64 contiguous blocks (31 windows of 1024 at a hop of 512), then 40
    // timed by block_seq alone (19): the send-time jitter breaks none.
    assert_eq!(got(r#"rotortwin_windows_total{asset="mill-1",node="9"}"#), 50.0);
    assert_eq!(
        got(r#"rotortwin_ingest_discontinuities_total{asset="mill-1",node="9"}"#),
        0.0
    );
    assert_eq!(
        got(r#"rotortwin_sparkplug_device_online{asset="mill-1",node="9",sensor="A302-0018"}"#),
        0.0,
        "the node's death takes the sensor offline"
    );

    let h = first_message(broker.port, "rotortwin/mill-1/health", Duration::from_secs(5)).expect("health");
    let h: serde_json::Value = serde_json::from_slice(&h).unwrap();
    let s = &h["sensors"][1];
    assert_eq!(s["online"], false, "{s}");
    // The last window is of the t0-less session: a 2 m/s^2 tone at 600 Hz
    // on x, on-bin over 1024 samples, so its RMS is 2/sqrt(2) to f32 precision.
    let rms = s["last_window"]["axes"][0]["acceleration_rms_m_per_s2"]
        .as_f64()
        .unwrap();
    assert!((rms - std::f64::consts::SQRT_2).abs() < 1e-4, "RMS {rms}");
    let t0 = s["last_window"]["t0_ns"].as_i64().unwrap();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as i64;
    assert!(
        (now - t0).abs() < 120_000_000_000,
        "t0 {t0} is not of this session"
    );

    // An offline STATE while the host runs (an old connection's will,
    // delivered late, or anyone's): the host puts the online one back.
    let state_topic = format!("spBv1.0/STATE/{HOST_ID}");
    publish_retained(broker.port, &state_topic, br#"{"online":false,"timestamp":1}"#);
    let t = std::time::Instant::now();
    loop {
        let st = first_message(broker.port, &state_topic, Duration::from_secs(5)).expect("STATE");
        let st: serde_json::Value = serde_json::from_slice(&st).unwrap();
        if st["online"] == true {
            eprintln!(
                "offline STATE answered with online in {:.2} s",
                t.elapsed().as_secs_f64()
            );
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(5),
            "the host left its STATE offline: {st}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }

    assert!(d.stop().success());
    let state = first_message(
        broker.port,
        &format!("spBv1.0/STATE/{HOST_ID}"),
        Duration::from_secs(5),
    )
    .expect("retained STATE");
    let state: serde_json::Value = serde_json::from_slice(&state).unwrap();
    assert_eq!(state["online"], false, "a clean stop leaves the STATE offline");
}
