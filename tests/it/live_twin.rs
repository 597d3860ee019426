//! The twin live: a bundled session's messages published over a real
//! Mosquitto broker at an accelerated pace; `run` raises the same alarms as
//! `replay`; Prometheus shows the estimates and alarm states; a restart of
//! the daemon mid-session keeps the active alarms; acknowledgement works
//! through the CLI and the MQTT command topic.

use crate::common::*;
use rotortwin::alarm::Transition;
use rotortwin::daemon::replay::{replay_with, ReplaySettings};
use rotortwin::daemon::{config, Action, Core};
use rotortwin::ingest::{ReplayOptions, SessionReader};
use std::path::Path;
use std::time::Duration;

fn raised(events: &[serde_json::Value]) -> Vec<(String, String, i64)> {
    let mut v: Vec<(String, String, i64)> = events
        .iter()
        .filter(|e| e["transition"] == "raised")
        .map(|e| {
            (
                e["kind"].as_str().unwrap().to_string(),
                e["severity"].as_str().unwrap().to_string(),
                e["time_ns"].as_i64().unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

/// `promtool check metrics` (Debian's `prometheus` package, installed by
/// .ci/run) on a live scrape: the exposition parses and passes its lint.
fn promtool_check(scrape: &str) {
    use std::io::Write;
    let Ok(mut child) = std::process::Command::new("promtool")
        .args(["check", "metrics"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
    else {
        skip("promtool not found (apt-get install prometheus; .ci/run installs it)");
        return;
    };
    child.stdin.take().unwrap().write_all(scrape.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    let said = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "promtool check metrics failed:\n{said}");
    assert!(said.trim().is_empty(), "promtool has remarks:\n{said}");
    eprintln!(
        "promtool check metrics: clean on {} lines",
        scrape.lines().count()
    );
}

#[test]
fn a_bundled_session_over_mqtt_should_raise_the_replay_alarms_and_survive_a_restart() {
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let mqtt = format!(
        "[mqtt]\nport = {}\nprotocol = \"5\"\nclient_id = \"rt-twin\"\nreconnect_max_ms = 1000",
        broker.port
    );
    let cfg = write_config_twin(dir.path(), &mqtt, mport, "", true);
    // One operator may acknowledge: a key of its own in a private file.
    add_operator_keys(&cfg);
    let settings = config::load(&cfg).unwrap();
    // The model map, computed or loaded once into the shared test cache, so
    // the daemon starts from the cache.
    let maps = rotortwin::daemon::twin::maps(&settings, &rotortwin::daemon::twin::Quiet).unwrap();

    let session = Path::new(env!("CARGO_MANIFEST_DIR")).join("replay/clearance-wear.mcap");
    // Replay: the reference.
    let mut want = Vec::new();
    replay_with(
        Core::with_twins(&settings, maps),
        &session,
        &ReplaySettings::default(),
        |o, _| {
            let ev = match o {
                Action::AlarmTransition { event, .. } => vec![event.clone()],
                _ => return,
            };
            for e in ev.into_iter().filter(|e| e.transition == Transition::Raised) {
                want.push((
                    e.kind.label().to_string(),
                    e.severity.label().to_string(),
                    e.time_ns,
                ));
            }
        },
    )
    .unwrap();
    want.sort();
    assert_eq!(want.len(), 2, "{want:?}");

    let msgs = session_messages(&session);
    // Split at a capture boundary (a speed reading) after 60 % of the session.
    let split = (msgs.len() * 6 / 10..msgs.len())
        .find(|&i| msgs[i].0 == "plant/mill-1/speed")
        .unwrap();

    let (events, _h) = collect_events(broker.port, "rotortwin/mill-1/alarms/events");
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(120), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(500));
    // 600 s of session in a few seconds: an accelerated pace.
    for chunk in msgs[..split].chunks(100) {
        publish(broker.port, chunk);
    }
    let accepted = |d: &Daemon| d.metric(r#"rotortwin_ingest_messages_total{outcome="accepted"}"#);
    let n1 = split as f64;
    d.wait_metric(
        r#"rotortwin_ingest_messages_total{outcome="accepted"}"#,
        Duration::from_secs(60),
        |v| v >= n1,
    );
    let alert = r#"rotortwin_alarm_active{asset="mill-1",kind="clearance",severity="alert"}"#;
    assert_eq!(
        d.metric(alert),
        1.0,
        "the clearance alert is active before the restart\n{}",
        d.scrape()
    );
    let est = d.metric(r#"rotortwin_estimate{asset="mill-1",parameter="clearance_meters"}"#);
    assert!(est > 40e-6 && est < 80e-6, "clearance estimate {est}");
    assert!(d.metric(r#"rotortwin_estimate_sigma{asset="mill-1",parameter="clearance_meters"}"#) > 0.0);
    let windows = d.metric(r#"rotortwin_windows_total{asset="mill-1",node="2"}"#);
    assert!(d.stop().success());
    // A clean stop saves the filters as they are at the stop, not as the
    // last alarm transition left them.
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("state/alarms.json")).unwrap()).unwrap();
    assert_eq!(
        state[0][1]["windows"].as_f64(),
        Some(windows),
        "{}",
        state[0][1]["windows"]
    );

    // Restart: the active alarm is back before any new data.
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(60), |v| v == 1.0);
    assert_eq!(
        d.metric(alert),
        1.0,
        "restart keeps the active alarm\n{}",
        d.scrape()
    );
    assert_eq!(accepted(&d), 0.0);
    std::thread::sleep(Duration::from_millis(500));
    for chunk in msgs[split..].chunks(100) {
        publish(broker.port, chunk);
    }
    let n2 = (msgs.len() - split) as f64;
    d.wait_metric(
        r#"rotortwin_ingest_messages_total{outcome="accepted"}"#,
        Duration::from_secs(60),
        |v| v >= n2,
    );
    let danger = r#"rotortwin_alarm_active{asset="mill-1",kind="clearance",severity="danger"}"#;
    assert_eq!(d.metric(danger), 1.0);
    promtool_check(&d.scrape());
    let unack = r#"rotortwin_alarm_unacknowledged{asset="mill-1",kind="clearance",severity="danger"}"#;
    assert_eq!(d.metric(unack), 1.0);

    // An unsigned acknowledgement, as anyone on the broker could send it,
    // changes nothing.
    publish(
        broker.port,
        &[(
            "rotortwin/mill-1/alarms/ack".to_string(),
            br#"{"by":"test-operator","kind":"clearance","severity":"danger"}"#.to_vec(),
        )],
    );
    d.wait_metric(
        r#"rotortwin_decode_errors_total{asset="mill-1",reason="unauthenticated"}"#,
        Duration::from_secs(10),
        |v| v == 1.0,
    );
    assert_eq!(d.metric(unack), 1.0, "an unsigned command changes nothing");

    // Acknowledge through the CLI (MQTT command topic), signed with the
    // operator's key from the keys file.
    operator_command(
        &cfg,
        "clearance",
        "danger",
        &["--comment", "bearing replacement planned"],
    );
    d.wait_metric(unack, Duration::from_secs(10), |v| v == 0.0);
    assert_eq!(d.metric(danger), 1.0, "acknowledged, still active");
    assert!(d.stop().success());

    std::thread::sleep(Duration::from_millis(500));
    let got = raised(&events.lock().unwrap());
    assert_eq!(got, want, "run (with a restart) raised the same alarms as replay");
    let acked = events
        .lock()
        .unwrap()
        .iter()
        .any(|e| e["transition"] == "acknowledged" && e["kind"] == "clearance");
    assert!(acked, "the acknowledgement was published as an event");
    // The event journal holds every transition published, in order.
    let journal = std::fs::read_to_string(dir.path().join("state/events.jsonl")).unwrap();
    let journaled: Vec<serde_json::Value> = journal
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["event"].clone())
        .collect();
    assert_eq!(
        journaled,
        *events.lock().unwrap(),
        "events.jsonl holds what was published"
    );
    // The journal (the store, with recording off) keeps the verdict on both
    // commands: the refused one as a marker with its reason, the taken one
    // as itself.
    let mut refused = Vec::new();
    let mut taken = 0;
    for f in std::fs::read_dir(dir.path().join("state/journal")).unwrap() {
        let f = f.unwrap().path();
        for m in SessionReader::open(&f, ReplayOptions::default()).unwrap() {
            let m = m.unwrap();
            if m.topic == rotortwin::daemon::core::COMMAND_REFUSED_TOPIC {
                refused.push(serde_json::from_slice::<serde_json::Value>(&m.payload).unwrap());
            }
            taken += usize::from(m.topic == "rotortwin/mill-1/alarms/ack");
        }
    }
    assert_eq!(refused.len(), 1, "{refused:?}");
    assert_eq!(refused[0]["reason"], "unauthenticated");
    assert_eq!(refused[0]["topic"], "rotortwin/mill-1/alarms/ack");
    assert_eq!(taken, 1, "the signed acknowledgement");
    // The retained state carries the acknowledgement for the audit trail.
    let st = first_message(broker.port, "rotortwin/mill-1/alarms", Duration::from_secs(5)).unwrap();
    let st: serde_json::Value = serde_json::from_slice(&st).unwrap();
    let danger = st["alarms"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["kind"] == "clearance" && a["severity"] == "danger")
        .unwrap()
        .clone();
    assert_eq!(danger["state"], "acknowledged");
    assert_eq!(danger["last_ack"]["by"], "test-operator");
}
