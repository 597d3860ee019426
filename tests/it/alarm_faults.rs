//! The fault campaign with the twin on (docs/reliability.md): the alarm
//! state and the alarm events through SIGKILLs and broker restarts.
//! - SIGKILL under load: `alarms.json` parses after every kill, and the
//!   active alarms and the shelve it holds are the daemon's again after the
//!   restart; every journaled event reaches a subscriber.
//! - Broker restarts with persistence while the alarms come and go: every
//!   journaled event reaches a subscriber with a kept session, and every
//!   event is confirmed (seen back from the broker) by the daemon.

use crate::common::*;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::time::{Duration, Instant};

const TOPIC: &str = "bs951/gw-01/A302-0017/accel";
const EVENTS: &str = "rotortwin/mill-1/alarms/events";
const ISO_ALERT: &str = r#"rotortwin_alarm_active{asset="mill-1",kind="iso20816",severity="alert"}"#;
const ACCEPTED: &str = r#"rotortwin_ingest_messages_total{outcome="accepted"}"#;

/// Blocks whose 40 Hz line (ISO 20816 velocity) is low (zone A) or high
/// (zone D) by turns of `period` blocks; the first `healthy` are low.
fn blocks(n: u64, healthy: u64, period: u64) -> Vec<(String, Vec<u8>)> {
    (0..n)
        .map(|s| {
            let high = s >= healthy && ((s - healthy) / period).is_multiple_of(2);
            let a40 = if high { 4.0 } else { 0.5 };
            let block = json_block("A302-0017", s, &[(600.0, 2.0), (40.0, a40)]);
            (TOPIC.to_string(), block.into_bytes())
        })
        .collect()
}

fn twin_config(broker: &Mosquitto, dir: &Path, client_id: &str, mport: u16) -> std::path::PathBuf {
    let mqtt = format!(
        "[mqtt]\nport = {}\nprotocol = \"5\"\nclient_id = \"{client_id}\"\nreconnect_initial_ms = 50\nreconnect_max_ms = 500",
        broker.port
    );
    let cfg = write_config_twin(dir, &mqtt, mport, "", true);
    add_operator_keys(&cfg);
    // The map is computed (or loaded) once, so the daemon starts from the
    // test cache.
    let settings = rotortwin::daemon::config::load(&cfg).unwrap();
    rotortwin::daemon::twin::maps(&settings, &rotortwin::daemon::twin::Quiet).unwrap();
    cfg
}

/// The saved alarms of mill-1: (kind, severity) -> (active, shelved).
fn saved_alarms(state: &Path) -> BTreeMap<(String, String), (bool, bool)> {
    let text = std::fs::read_to_string(state).expect("alarms.json");
    let v: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("alarms.json damaged: {e}\n{text}"));
    let alarms = v[0][1]["alarms"].as_array().expect("mill-1's alarms");
    alarms
        .iter()
        .map(|a| {
            let st = a[2]["state"].as_str().unwrap_or("");
            let active = st == "unacknowledged" || st == "acknowledged";
            let shelved = !a[2]["shelved_until_ns"].is_null();
            let key = (
                a[0].as_str().unwrap().to_string(),
                a[1].as_str().unwrap().to_string(),
            );
            (key, (active, shelved))
        })
        .collect()
}

/// The active alarms the daemon's metrics show.
fn active_in(scrape: &str) -> BTreeSet<(String, String)> {
    scrape
        .lines()
        .filter(|l| l.starts_with("rotortwin_alarm_active{") && l.ends_with(" 1"))
        .map(|l| {
            let label = |k: &str| {
                let from = l.find(&format!("{k}=\"")).unwrap() + k.len() + 2;
                l[from..].split('"').next().unwrap().to_string()
            };
            (label("kind"), label("severity"))
        })
        .collect()
}

/// The events journaled (their numbers), and how often a subscriber saw
/// each: 0 lost means every journaled number seen at least once.
fn events_delivered(state_dir: &Path, seen: &[serde_json::Value]) -> (Vec<u64>, Vec<u64>, usize) {
    let journal = std::fs::read_to_string(state_dir.join("events.jsonl")).unwrap();
    let journaled: Vec<u64> = journal
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["seq"]
                .as_u64()
                .unwrap()
        })
        .collect();
    let mut count: BTreeMap<u64, usize> = BTreeMap::new();
    for e in seen {
        *count
            .entry(e["event_seq"].as_u64().expect("numbered"))
            .or_default() += 1;
    }
    let lost: Vec<u64> = journaled
        .iter()
        .copied()
        .filter(|s| !count.contains_key(s))
        .collect();
    let dup = count.values().map(|&c| c - 1).sum();
    (journaled, lost, dup)
}

#[test]
fn active_alarms_and_shelves_should_survive_sigkills_under_load_and_every_event_reach_the_broker() {
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let cfg = twin_config(&broker, dir.path(), "rt-alarm-kill", mport);
    let state = dir.path().join("state/alarms.json");
    let kills = run_size("ROTORTWIN_FAULT_ROUNDS", 5);
    // 50 blocks a second (5 x the sensor's rate): 4 s healthy, then the
    // line high for good; about 2.5 s a kill after that.
    let n = 200 + 125 * kills as u64 + 200;
    let msgs = blocks(n, 200, u64::MAX);
    let (seen, _h) = collect_events(broker.port, EVENTS);
    let port = broker.port;
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(120), |v| v == 1.0);
    let publisher = std::thread::spawn(move || publish_paced(port, &msgs, Some(50.0)));
    d.wait_metric(ISO_ALERT, Duration::from_secs(60), |v| v == 1.0);
    operator_command(&cfg, "iso20816", "alert", &["--shelve-s", "3600"]);
    let shelved = Instant::now();
    while !seen.lock().unwrap().iter().any(|e| e["transition"] == "shelved") {
        assert!(shelved.elapsed() < Duration::from_secs(10), "no shelved event");
        std::thread::sleep(Duration::from_millis(50));
    }
    for k in 0..kills {
        std::thread::sleep(Duration::from_millis(700 + 337 * k as u64 % 900));
        let before = active_in(&d.scrape());
        d.kill();
        let saved = saved_alarms(&state);
        let saved_active: BTreeSet<_> = saved
            .iter()
            .filter(|(_, s)| s.0)
            .map(|(k, _)| k.clone())
            .collect();
        assert!(
            before.is_subset(&saved_active),
            "kill {k}: active before {before:?}, saved {saved_active:?}"
        );
        let iso_alert = ("iso20816".to_string(), "alert".to_string());
        // A shelved alarm is hidden and back to normal until the shelve ends.
        assert_eq!(saved[&iso_alert], (false, true), "kill {k}: the shelved alert");
        d = Daemon::start(&cfg, mport, &[]);
        d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(60), |v| v == 1.0);
        let after = active_in(&d.scrape());
        assert!(
            saved_active.is_subset(&after),
            "kill {k}: saved {saved_active:?}, active after the restart {after:?}"
        );
        eprintln!("kill {k}: active {saved_active:?} kept, the iso20816 alert still shelved");
        assert!(
            saved_active.contains(&("iso20816".to_string(), "danger".to_string())),
            "kill {k}: the danger stands while the line is high"
        );
    }
    publisher.join().unwrap();
    d.wait_settled(ACCEPTED, Duration::from_secs(2), Duration::from_secs(60));
    let unconfirmed = d.metric("rotortwin_alarm_events_unconfirmed");
    assert!(d.stop().success());
    std::thread::sleep(Duration::from_secs(1));
    let (journaled, lost, dup) = events_delivered(&dir.path().join("state"), &seen.lock().unwrap());
    let saved = saved_alarms(&state);
    assert_eq!(
        saved[&("iso20816".to_string(), "alert".to_string())],
        (false, true)
    );
    eprintln!(
        "{kills} kills with the twin on: {} events journaled, {} lost, {dup} delivered twice; \
         {unconfirmed} unconfirmed at the stop",
        journaled.len(),
        lost.len()
    );
    assert!(lost.is_empty(), "events journaled but never delivered: {lost:?}");
    assert!(
        journaled.len() >= 3,
        "raised alert, danger, shelved: {journaled:?}"
    );
}

#[test]
fn broker_restarts_while_the_alarms_come_and_go_should_lose_no_alarm_event() {
    let Some(mut broker) = Mosquitto::start_persistent() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let cfg = twin_config(&broker, dir.path(), "rt-alarm-restarts", mport);
    let restarts = run_size("ROTORTWIN_BROKER_RESTARTS", 5);
    // 20 blocks a second; the line goes high and low every 6 s, so alarms
    // are raised and cleared while the broker comes and goes.
    let n = (48 * restarts as u64).max(480);
    let msgs = blocks(n, 60, 120);
    let (seen, _h) = collect_events_as(broker.port, EVENTS, Some("test-events-kept"));
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(120), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(300));
    let port = broker.port;
    let publisher = std::thread::spawn(move || publish_through_restarts(port, &msgs, 20.0));
    let every = Duration::from_secs_f64(n as f64 / 20.0 / (restarts + 1) as f64);
    for _ in 0..restarts {
        std::thread::sleep(every.saturating_sub(Duration::from_millis(300)));
        broker.stop_gracefully();
        std::thread::sleep(Duration::from_millis(300));
        broker.restart();
    }
    publisher.join().unwrap();
    let blocks_ok = r#"rotortwin_ingest_blocks_total{asset="mill-1",node="2",outcome="accepted"}"#;
    d.wait_metric(blocks_ok, Duration::from_secs(60), |v| v == n as f64);
    let missing = d.metric(r#"rotortwin_ingest_missing_blocks_total{asset="mill-1",node="2"}"#);
    // Every event back from the broker, so none waits for a resend.
    let t = Instant::now();
    while d.metric("rotortwin_alarm_events_unconfirmed") > 0.0 && t.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let m = d.scrape();
    let confirmed = metric_in(&m, r#"rotortwin_alarm_events_total{outcome="confirmed"}"#);
    let republished = metric_in(&m, r#"rotortwin_alarm_events_total{outcome="republished"}"#);
    let connections = metric_in(&m, "rotortwin_mqtt_connections_total");
    assert!(d.stop().success());
    std::thread::sleep(Duration::from_secs(2));
    let (journaled, lost, dup) = events_delivered(&dir.path().join("state"), &seen.lock().unwrap());
    eprintln!(
        "{restarts} broker restarts with the twin on: {n} blocks, {missing} missing; {} alarm events \
         journaled, {confirmed} confirmed, {republished} republished, {} lost, {dup} delivered twice; \
         {connections} connections",
        journaled.len(),
        lost.len()
    );
    assert_eq!(missing, 0.0);
    assert!(journaled.len() >= 4, "the alarms came and went: {journaled:?}");
    assert!(lost.is_empty(), "events journaled but never delivered: {lost:?}");
    assert_eq!(
        confirmed,
        journaled.len() as f64,
        "every event seen back by the daemon"
    );
}

/// Whether the journal holds a raised sensor alarm.
fn journal_has_sensor_alarm(state_dir: &Path) -> bool {
    std::fs::read_to_string(state_dir.join("events.jsonl")).is_ok_and(|j| {
        j.lines().any(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap_or_default();
            v["event"]["kind"] == "sensor" && v["event"]["transition"] == "raised"
        })
    })
}

#[test]
fn an_event_raised_while_the_broker_is_away_should_reach_it_after_the_daemon_is_killed() {
    let Some(mut broker) = Mosquitto::start_persistent() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let cfg = twin_config(&broker, dir.path(), "rt-alarm-away", mport);
    // A sensor silent for 3 s is a sensor fault: raised with the broker away.
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("enabled = true\n", "enabled = true\nno_data_s = 3\n");
    std::fs::write(&cfg, text).unwrap();
    let state_dir = dir.path().join("state");
    let (seen, _h) = collect_events_as(broker.port, EVENTS, Some("test-events-away"));
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(120), |v| v == 1.0);
    // The line high: ISO 20816 alarms, confirmed by the broker.
    publish_paced(broker.port, &blocks(120, 0, u64::MAX), Some(50.0));
    d.wait_metric(
        r#"rotortwin_alarm_events_total{outcome="confirmed"}"#,
        Duration::from_secs(30),
        |v| v >= 1.0,
    );
    broker.stop_gracefully();
    let t = Instant::now();
    while !journal_has_sensor_alarm(&state_dir) {
        assert!(t.elapsed() < Duration::from_secs(30), "no sensor alarm journaled");
        std::thread::sleep(Duration::from_millis(100));
    }
    // Journaled, waiting for the broker: the daemon dies now.
    d.kill();
    broker.restart();
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(60), |v| v == 1.0);
    let t = Instant::now();
    let delivered = |seen: &[serde_json::Value]| {
        seen.iter()
            .any(|e| e["kind"] == "sensor" && e["transition"] == "raised")
    };
    while !delivered(&seen.lock().unwrap()) && t.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let republished = d.metric(r#"rotortwin_alarm_events_total{outcome="republished"}"#);
    assert!(d.stop().success());
    std::thread::sleep(Duration::from_secs(1));
    let (journaled, lost, dup) = events_delivered(&state_dir, &seen.lock().unwrap());
    eprintln!(
        "the broker away, the daemon killed: {} events journaled, {republished} republished after the \
         restart, {} lost, {dup} delivered twice",
        journaled.len(),
        lost.len()
    );
    assert!(lost.is_empty(), "events journaled but never delivered: {lost:?}");
    assert!(republished >= 1.0);
}
