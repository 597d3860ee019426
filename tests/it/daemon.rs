//! End-to-end tests of the daemon against a real Mosquitto broker on
//! loopback: windows, spectra and metrics from published blocks; bad input
//! counted; record then replay identical; broker restart; TLS with a
//! password. See tests/it/common/mod.rs for how the broker is found.

use crate::common::*;
use std::f64::consts::PI;
use std::path::Path;
use std::time::Duration;

const JSON_TOPIC: &str = "bs951/gw-01/A302-0017/accel";
/// Gear mesh at 300 r/min x 120 teeth = 600 Hz (bin 240 of 1024 at 2560 Hz)
/// and a 40 Hz line (bin 16): on-bin tones, so Hann amplitude is exact.
const TONES: [(f64, f64); 2] = [(600.0, 2.0), (40.0, 0.5)];

fn read_windows(p: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn messages(seqs: std::ops::Range<u64>) -> Vec<(String, Vec<u8>)> {
    seqs.map(|s| {
        (
            JSON_TOPIC.to_string(),
            json_block("A302-0017", s, &TONES).into_bytes(),
        )
    })
    .collect()
}

#[test]
fn live_blocks_through_mosquitto_should_give_windows_spectra_metrics_and_replay_identically() {
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let mqtt = format!(
        "[mqtt]\nport = {}\nprotocol = \"5\"\nclient_id = \"rt-live\"\nreconnect_max_ms = 1000",
        broker.port
    );
    let cfg = write_config(dir.path(), &mqtt, mport, &sparkplug_sensor());
    // A limit that one bad block exceeds.
    let text = std::fs::read_to_string(&cfg).unwrap() + "\n";
    let text = text.replace("[metrics]", "[limits]\nmax_samples_per_axis = 2048\n\n[metrics]");
    std::fs::write(&cfg, text).unwrap();
    let rec = dir.path().join("live.mcap");
    let live = dir.path().join("live.jsonl");
    let mut d = Daemon::start(
        &cfg,
        mport,
        &[
            "--record",
            rec.to_str().unwrap(),
            "--windows-out",
            live.to_str().unwrap(),
        ],
    );
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(20), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(500)); // SUBACK

    let mut msgs: Vec<(String, Vec<u8>)> = vec![(
        "plant/mill-1/speed".into(),
        format!(r#"{{"t_ns":{T0_NS},"speed_rpm":300.0}}"#).into_bytes(),
    )];
    let bad_unit_base = r#"{"sensor":"A302-0017","seq":1,"t0_ns":0,"unit":"m/s2","#;
    let bad: Vec<String> = vec![
        "{not json".into(),
        r#"{"sensor":"A302-0017","seq":"seven","t0_ns":0,"fs_hz":2560.0,"unit":"g","x":[1]}"#.into(),
        format!(r#"{bad_unit_base}"fs_hz":0.0,"x":[1.0]}}"#),
        format!(r#"{bad_unit_base}"fs_hz":-2560.0,"x":[1.0]}}"#),
        format!(r#"{bad_unit_base}"fs_hz":2560.0,"x":[1.0,2.0],"y":[1.0]}}"#),
        format!(r#"{bad_unit_base}"fs_hz":2560.0,"x":[NaN]}}"#),
        format!(r#"{bad_unit_base}"fs_hz":2560.0,"x":[1e999]}}"#),
        format!(
            r#"{bad_unit_base}"fs_hz":2560.0,"x":[{}]}}"#,
            vec!["0.0"; 3000].join(",")
        ),
    ];
    let mut blocks = messages(0..40);
    blocks.swap(10, 11); // out of order
    blocks.insert(20, blocks[3].clone()); // duplicate
    for (i, b) in blocks.into_iter().enumerate() {
        if let Some(p) = bad.get(i) {
            msgs.push((JSON_TOPIC.into(), p.clone().into_bytes()));
        }
        msgs.push(b);
    }
    let birth = rotortwin::ingest::sparkplug::Payload {
        timestamp: Some(1),
        seq: Some(0),
        ..Default::default()
    };
    use prost::Message;
    msgs.push((SP_TOPIC.replace("DDATA", "DBIRTH"), birth.encode_to_vec()));
    for s in 0..40 {
        msgs.push((SP_TOPIC.into(), sparkplug_block("A302-0018", s, &TONES)));
    }
    // A time jump at the end: counted, and it starts a new window.
    let mut jump: serde_json::Value = serde_json::from_str(&json_block("A302-0017", 40, &TONES)).unwrap();
    jump["t0_ns"] = serde_json::json!(T0_NS + 60_000_000_000);
    msgs.push((JSON_TOPIC.into(), jump.to_string().into_bytes()));
    publish(broker.port, &msgs);

    let n = msgs.len() as f64;
    d.wait_metric(
        r#"rotortwin_windows_total{asset="mill-1",node="9"}"#,
        Duration::from_secs(20),
        |v| v >= 19.0,
    );
    let m = d.scrape();
    let total: f64 = ["accepted", "decode_error", "control"]
        .iter()
        .map(|o| metric_in(&m, &format!("rotortwin_ingest_messages_total{{outcome=\"{o}\"}}")))
        .sum();
    assert_eq!(total, n, "every published message is accounted for\n{m}");
    for (reason, want) in [
        ("malformed", 3.0),
        ("schema", 1.0),
        ("bad_sample_rate", 2.0),
        ("unequal_axes", 1.0),
        ("too_many_samples", 1.0),
    ] {
        let got = metric_in(
            &m,
            &format!("rotortwin_decode_errors_total{{asset=\"mill-1\",reason=\"{reason}\"}}"),
        );
        assert_eq!(got, want, "{reason}\n{m}");
    }
    let b = |o: &str| {
        metric_in(
            &m,
            &format!("rotortwin_ingest_blocks_total{{asset=\"mill-1\",node=\"2\",outcome=\"{o}\"}}"),
        )
    };
    assert_eq!(
        (b("accepted"), b("duplicate"), b("reordered")),
        (41.0, 1.0, 1.0),
        "{m}"
    );
    assert_eq!(
        metric_in(
            &m,
            r#"rotortwin_ingest_discontinuities_total{asset="mill-1",node="2"}"#
        ),
        1.0
    );
    assert_eq!(
        metric_in(&m, r#"rotortwin_windows_total{asset="mill-1",node="2"}"#),
        19.0
    );
    assert_eq!(
        metric_in(&m, r#"rotortwin_shaft_speed_hertz{asset="mill-1"}"#),
        5.0
    );
    assert!(m.contains("rotortwin_build_info{version=\""), "{m}");

    let status = d.stop();
    assert!(status.success(), "{status}");

    // Windows: 40 blocks of 256 = 10240 samples, windows of 1024 with hop 512.
    let w = read_windows(&live);
    let node2: Vec<_> = w.iter().filter(|w| w["node"] == 2).collect();
    let node9: Vec<_> = w.iter().filter(|w| w["node"] == 9).collect();
    assert_eq!((node2.len(), node9.len()), (19, 19));
    let v_expect =
        ((2.0 / (2.0 * PI * 600.0)).powi(2) + (0.5 / (2.0 * PI * 40.0)).powi(2)).sqrt() / 2f64.sqrt();
    for win in node2.iter().chain(&node9) {
        assert_eq!(win["speed_source"], "measured");
        for ax in win["axes"].as_array().unwrap() {
            let scale = if ax["direction"] == "y" { 0.5 } else { 1.0 };
            let mesh = ax["gear_mesh"]["amplitude_m_per_s2"].as_f64().unwrap();
            assert!((mesh / (2.0 * scale) - 1.0).abs() < 0.01, "mesh line {mesh}");
            assert!((ax["gear_mesh"]["frequency_hz"].as_f64().unwrap() - 600.0).abs() < 0.5);
            let v = ax["velocity_rms_m_per_s"].as_f64().unwrap();
            assert!(
                (v / (v_expect * scale) - 1.0).abs() < 0.01,
                "velocity RMS {v} vs {}",
                v_expect * scale
            );
            // 1.46 mm/s on x (zone B, above the 1.4 mm/s A/B boundary of group 2
            // rigid), 0.73 mm/s on y (zone A).
            assert_eq!(ax["iso_zone"], if v * 1e3 >= 1.4 { "B" } else { "A" });
        }
    }

    // The retained health JSON carries the final state.
    let h = first_message(broker.port, "rotortwin/mill-1/health", Duration::from_secs(5))
        .expect("retained health");
    let h: serde_json::Value = serde_json::from_slice(&h).unwrap();
    assert_eq!(h["asset"], "mill-1");
    assert_eq!(h["sensors"][0]["windows"], 19);
    assert_eq!(h["sensors"][1]["windows"], 19);

    // Round trip: the recording replays to the same windows, byte for byte.
    let replayed = dir.path().join("replay.jsonl");
    let (st, out) = rotortwin(&[
        "replay",
        "--config",
        cfg.to_str().unwrap(),
        rec.to_str().unwrap(),
        "--windows-out",
        replayed.to_str().unwrap(),
        "--json",
    ]);
    assert!(st.success());
    let summary: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(summary["messages"].as_f64().unwrap(), n);
    assert_eq!(summary["windows"], 38);
    assert_eq!(
        std::fs::read(&live).unwrap(),
        std::fs::read(&replayed).unwrap(),
        "replay differs from live"
    );
}

#[test]
fn the_daemon_should_resubscribe_after_a_broker_restart_and_record_every_delivered_message() {
    let Some(mut broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    // MQTT 3.1.1 here (5 in the other tests), persistent session requested;
    // the restarted broker has no persistence, so the session is gone and
    // the daemon must subscribe again.
    let mqtt = format!(
        "[mqtt]\nport = {}\nprotocol = \"3.1.1\"\nclient_id = \"rt-restart\"\nreconnect_initial_ms = 50\nreconnect_max_ms = 400",
        broker.port
    );
    let cfg = write_config(dir.path(), &mqtt, mport, "");
    let rec = dir.path().join("restart.mcap");
    let mut d = Daemon::start(&cfg, mport, &["--record", rec.to_str().unwrap()]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(20), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(500));
    publish(broker.port, &messages(0..30));
    d.wait_metric(
        r#"rotortwin_ingest_messages_total{outcome="accepted"}"#,
        Duration::from_secs(20),
        |v| v == 30.0,
    );

    broker.kill();
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(20), |v| v == 0.0);
    std::thread::sleep(Duration::from_millis(800)); // a few failed reconnects (backoff)
    broker.restart();
    d.wait_metric("rotortwin_mqtt_connections_total", Duration::from_secs(20), |v| {
        v >= 2.0
    });
    std::thread::sleep(Duration::from_millis(500));
    publish(broker.port, &messages(30..60));
    d.wait_metric(
        r#"rotortwin_ingest_messages_total{outcome="accepted"}"#,
        Duration::from_secs(20),
        |v| v == 60.0,
    );
    assert!(d.metric("rotortwin_mqtt_disconnects_total") >= 1.0);
    assert!(d.stop().success());

    let mut rd = rotortwin::ingest::SessionReader::open(&rec, Default::default()).unwrap();
    let got: Vec<Vec<u8>> = rd.by_ref().map(|m| m.unwrap().payload).collect();
    let want: Vec<Vec<u8>> = messages(0..60).into_iter().map(|(_, p)| p).collect();
    assert_eq!(got.len(), 60);
    assert_eq!(got, want, "the recording holds every delivered message, in order");
    let md = &rd.header.metadata["rotortwin.session"];
    assert!(md["config"].contains("rt-restart"));
    assert_eq!(md["machine_sha256.mill-1"].len(), 64);
    assert_eq!(rd.header.attachments[0].0, "machine/mill-1.toml");
}

#[test]
fn the_daemon_should_connect_over_tls_with_a_password() {
    let Some(broker) = Mosquitto::start(true) else {
        return;
    };
    let tls_port = broker.tls_port.unwrap();
    let dir = tempfile::tempdir().unwrap();
    let pw = dir.path().join("mqtt-password");
    std::fs::write(&pw, format!("{TLS_PASSWORD}\n")).unwrap();
    let ca = fixtures().join("tls/ca.pem");
    let mport = free_port();
    let mqtt = format!(
        "[mqtt]\nport = {tls_port}\nprotocol = \"5\"\nclient_id = \"rt-tls\"\nusername = \"{TLS_USER}\"\npassword_file = \"{}\"\n\
         [mqtt.tls]\nca_file = \"{}\"",
        pw.display(),
        ca.display()
    );
    let cfg = write_config(dir.path(), &mqtt, mport, "");
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(20), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(500));
    // The test publisher uses the plain listener of the same broker.
    publish(broker.port, &messages(0..10));
    d.wait_metric(
        r#"rotortwin_windows_total{asset="mill-1",node="2"}"#,
        Duration::from_secs(20),
        |v| v == 4.0,
    );
    assert!(d.stop().success());

    // A wrong password is refused: never connected, retried with backoff.
    std::fs::write(&pw, "wrong\n").unwrap();
    let mport = free_port();
    let cfg = write_config(dir.path(), &mqtt, mport, "");
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_disconnects_total", Duration::from_secs(20), |v| {
        v >= 2.0
    });
    assert_eq!(d.metric("rotortwin_mqtt_connections_total"), 0.0);
    assert!(d.stop().success());
}
