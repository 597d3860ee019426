//! A continuous stream live (the plant-time issue's smoke test): two
//! minutes of a healthy mill's accelerometer, a block every 0.1 s and a
//! window every 0.8 s, published to a real Mosquitto broker at the
//! recorded pace while `rotortwin run` follows it. The schedule learns a
//! stream, nothing is alarmed, every message is taken and every window
//! analysed.

use crate::common::sessions::{generate, scenario};
use crate::common::*;
use std::time::{Duration, Instant};

#[test]
#[ignore = "validation tier (docs/testing.md): a 2-minute stream at its recorded pace"]
fn a_two_minute_stream_at_its_recorded_pace_should_be_followed_live_and_raise_nothing() {
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // Two 60 s captures 0.5 s apart: one stretch of data (a gap shorter
    // than 1.5 windows), 120.5 s in all.
    let stream = scenario("baseline", |s| {
        s.name = "stream-2min".into();
        s.session.captures = 2;
        s.session.capture_samples = 153_600;
        s.session.capture_interval_s = 60.5;
    });
    let session = generate(&stream, dir.path());
    let msgs = session_messages(&session);
    let mport = free_port();
    let mqtt = format!(
        "[mqtt]\nport = {}\nprotocol = \"5\"\nclient_id = \"rt-stream\"\nreconnect_max_ms = 1000",
        broker.port
    );
    let cfg = write_config_twin(dir.path(), &mqtt, mport, "", true);
    let settings = rotortwin::daemon::config::load(&cfg).unwrap();
    rotortwin::daemon::twin::maps(&settings, &rotortwin::daemon::twin::Quiet).unwrap();
    let (events, _h) = collect_events(broker.port, "rotortwin/mill-1/alarms/events");
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(120), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(500));
    // The recorded pace: the messages spread over the session's 120.5 s.
    let started = Instant::now();
    publish_paced(broker.port, &msgs, Some(msgs.len() as f64 / 120.5));
    let took = started.elapsed().as_secs_f64();
    assert!((110.0..150.0).contains(&took), "published in {took:.1} s");
    let n = msgs.len() as f64;
    let accepted = d.wait_metric(
        r#"rotortwin_ingest_messages_total{outcome="accepted"}"#,
        Duration::from_secs(60),
        |v| v >= n,
    );
    assert_eq!(accepted, n);
    std::thread::sleep(Duration::from_secs(3));
    let h = first_message(broker.port, "rotortwin/mill-1/health", Duration::from_secs(5))
        .expect("retained health");
    let h: serde_json::Value = serde_json::from_slice(&h).unwrap();
    let s = &h["sensors"][0];
    println!(
        "stream: {n} messages in {took:.1} s; health {}; schedule {}; windows {}",
        s["status"], s["schedule"], s["windows"]
    );
    // The stream has ended by now: late (silent past 1.5 of its hops, a
    // data-quality status), never stale (past no_data_s, an alarm).
    assert!(["ok", "late"].contains(&s["status"].as_str().unwrap()), "{s}");
    assert_eq!(s["schedule"]["interval_source"], "learnt", "{s}");
    // Its hops, a block's 0.1 s; silent after the floor, no_data_s.
    let interval = s["schedule"]["interval_s"].as_f64().unwrap();
    assert!((interval - 0.1).abs() < 0.01, "{interval}");
    assert_eq!(s["schedule"]["silent_after_s"].as_f64(), Some(60.0));
    // A window every 0.8 s over 120.5 s, less those the 1 % lost blocks
    // broke (each loss drops the windows that span it).
    let windows = s["windows"].as_f64().unwrap();
    assert!((100.0..=150.0).contains(&windows), "{windows} windows");
    let ev = events.lock().unwrap().clone();
    assert!(ev.is_empty(), "no alarm transition on a healthy stream: {ev:?}");
    d.kill();
}
