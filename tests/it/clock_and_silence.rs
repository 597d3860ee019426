//! Time, live, with the twin on: the daemon's wall clock stepping an hour
//! either way raises no alarm transition, and a sensor that goes silent is
//! alarmed within `no_data_s` + 10 s, live and through a restart
//! (issue 14's fault campaign; figures in docs/reliability.md).

use crate::common::*;
use rotortwin::daemon::replay::{replay_with, ReplaySettings};
use rotortwin::daemon::{config, Action, Core};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The bundled healthy session's messages.
fn baseline() -> Vec<(String, Vec<u8>)> {
    let session = Path::new(env!("CARGO_MANIFEST_DIR")).join("replay/baseline.mcap");
    session_messages(&session)
}

/// A twin config on `broker`, its map built into the shared cache first (so
/// the daemon starts from it). With `every_10_s` its sensor is configured
/// to send a capture every 10 s (`capture_interval_s`), so its silence is
/// alarmed at the floor, `no_data_s` (60 s): the bundled baseline it is
/// fed takes a capture every 12 h, whose learnt schedule would wait 36 h
/// (and configured so, a replay of the baseline itself is silent between
/// its captures).
fn twin_config(dir: &Path, broker: u16, mport: u16, client: &str, every_10_s: bool) -> PathBuf {
    let mqtt = format!(
        "[mqtt]\nport = {broker}\nprotocol = \"5\"\nclient_id = \"{client}\"\nreconnect_max_ms = 1000"
    );
    let cfg = write_config_twin(dir, &mqtt, mport, "", true);
    let interval = if every_10_s {
        "\ncapture_interval_s = 10.0"
    } else {
        ""
    };
    let text = std::fs::read_to_string(&cfg).unwrap().replacen(
        "axes = { x = \"+x\", y = \"+y\" }",
        &format!("axes = {{ x = \"+x\", y = \"+y\" }}{interval}"),
        1,
    );
    std::fs::write(&cfg, text).unwrap();
    let settings = config::load(&cfg).unwrap();
    rotortwin::daemon::twin::maps(&settings, &rotortwin::daemon::twin::Quiet).unwrap();
    cfg
}

/// (kind, severity, transition) of each event, in order.
fn transitions(events: &[serde_json::Value]) -> Vec<(String, String, String)> {
    events
        .iter()
        .map(|e| {
            let s = |k: &str| e[k].as_str().unwrap_or_default().to_string();
            (s("kind"), s("severity"), s("transition"))
        })
        .collect()
}

fn publish_all(port: u16, msgs: &[(String, Vec<u8>)]) {
    for chunk in msgs.chunks(100) {
        publish(port, chunk);
    }
}

#[test]
fn a_wall_clock_step_of_an_hour_either_way_should_raise_no_alarm_transition() {
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let cfg = twin_config(dir.path(), broker.port, mport, "rt-clock", false);
    let settings = config::load(&cfg).unwrap();
    let maps = rotortwin::daemon::twin::maps(&settings, &rotortwin::daemon::twin::Quiet).unwrap();
    let msgs = baseline();
    let n = msgs.len();

    // The reference: the same session replayed, no clock step.
    let mut want = Vec::new();
    let session = Path::new(env!("CARGO_MANIFEST_DIR")).join("replay/baseline.mcap");
    replay_with(
        Core::with_twins(&settings, maps.clone()),
        &session,
        &ReplaySettings::default(),
        |a, _| {
            if let Action::AlarmTransition { event, .. } = a {
                want.push(serde_json::to_value(event).unwrap());
            }
        },
    )
    .unwrap();

    let (events, _h) = collect_events(broker.port, "rotortwin/mill-1/alarms/events");
    // An hour forward a third of the way in, and back at two thirds.
    let steps = format!(
        "clock-step-after-messages={}:+3600,clock-step-after-messages={}:-3600",
        n / 3,
        2 * n / 3
    );
    let rec = dir.path().join("stepped.mcap");
    let mut d = Daemon::start_with_env(
        &cfg,
        mport,
        &["--record", rec.to_str().unwrap()],
        &[("ROTORTWIN_FAULT_INJECT", steps.as_ref())],
    );
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(120), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(500));
    // A pause at each step, so health ticks (the no-data checks) run on
    // the stepped clock before the next window: unshifted, the forward step
    // reads as an hour of silence there.
    let accepted = r#"rotortwin_ingest_messages_total{outcome="accepted"}"#;
    for (a, b) in [(0, n / 3), (n / 3, 2 * n / 3), (2 * n / 3, n)] {
        publish_all(broker.port, &msgs[a..b]);
        d.wait_metric(accepted, Duration::from_secs(90), |v| v >= b as f64);
        std::thread::sleep(Duration::from_secs(2));
    }
    assert_eq!(d.metric("rotortwin_clock_steps_total"), 2.0, "{}", d.scrape());
    assert!(d.stop().success());
    std::thread::sleep(Duration::from_millis(500));
    let live = events.lock().unwrap().clone();
    assert_eq!(
        transitions(&live),
        transitions(&want),
        "live with two clock steps vs replay without"
    );
    eprintln!(
        "clock steps +1 h / -1 h over {n} messages: {} alarm transitions live, {} in the replay",
        live.len(),
        want.len()
    );

    // The recording holds the steps (the hour's jump in its log times
    // starts a new file): replayed file after file, it steps where the run
    // did and gives the run's transitions.
    let mut files = vec![rec.clone()];
    files.extend(
        (1..)
            .map(|i| dir.path().join(format!("stepped-{i:03}.mcap")))
            .take_while(|p| p.exists()),
    );
    let mut again = Vec::new();
    let mut core = Core::with_twins(&settings, maps);
    let mut replayed = 0;
    for f in &files {
        let rep = replay_with(core, f, &ReplaySettings::default(), |a, _| {
            if let Action::AlarmTransition { event, .. } = a {
                again.push(serde_json::to_value(event).unwrap());
            }
        })
        .unwrap();
        replayed += rep.messages;
        core = rep.core;
    }
    assert_eq!(core.metrics().get("rotortwin_clock_steps_total", &[]), Some(2.0));
    assert_eq!(replayed, n as u64, "{files:?}");
    assert_eq!(transitions(&again), transitions(&live));
}

/// Publishes the first part of the healthy session, then nothing: the
/// sensor alarm is raised within no_data_s + 10 s of the last message,
/// with the daemon running throughout, and with it restarted during the
/// silence.
#[test]
fn a_sensor_silent_for_120_s_should_be_alarmed_within_no_data_s_plus_10_s_live_and_through_a_restart() {
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let msgs = baseline();
    let part = &msgs[..msgs.len() / 3];
    let no_data_s = 60.0;
    let mut report = Vec::new();
    for restart in [false, true] {
        let dir = tempfile::tempdir().unwrap();
        let mport = free_port();
        let client = format!("rt-silent-{restart}");
        let cfg = twin_config(dir.path(), broker.port, mport, &client, true);
        let topic = "rotortwin/mill-1/alarms/events";
        let (events, _h) = collect_events(broker.port, topic);
        let mut d = Daemon::start(&cfg, mport, &[]);
        d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(120), |v| v == 1.0);
        std::thread::sleep(Duration::from_millis(500));
        publish_all(broker.port, part);
        let accepted = r#"rotortwin_ingest_messages_total{outcome="accepted"}"#;
        d.wait_metric(accepted, Duration::from_secs(60), |v| v >= part.len() as f64);
        let silent_from = Instant::now();
        if restart {
            std::thread::sleep(Duration::from_secs(5));
            assert!(d.stop().success());
            d = Daemon::start(&cfg, mport, &[]);
            d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(60), |v| v == 1.0);
        }
        let sensor_raised = || {
            events
                .lock()
                .unwrap()
                .iter()
                .any(|e| e["kind"] == "sensor" && e["transition"] == "raised")
        };
        while !sensor_raised() && silent_from.elapsed() < Duration::from_secs(120) {
            std::thread::sleep(Duration::from_millis(200));
        }
        let after = silent_from.elapsed().as_secs_f64();
        assert!(
            sensor_raised(),
            "no sensor alarm in 120 s of silence (restart: {restart})"
        );
        assert!(
            after <= no_data_s + 10.0,
            "the sensor alarm came {after:.1} s into the silence (restart: {restart})"
        );
        assert!(
            after >= no_data_s - 5.0,
            "the sensor alarm came early, at {after:.1} s"
        );
        // Nothing but the sensor alarm (and what the healthy data gave).
        let machine: Vec<_> = events
            .lock()
            .unwrap()
            .iter()
            .filter(|e| e["kind"] != "sensor" && e["transition"] == "raised")
            .cloned()
            .collect();
        assert!(machine.is_empty(), "{machine:?}");
        report.push(format!(
            "restart {restart}: alarmed {after:.1} s into the silence"
        ));
        assert!(d.stop().success());
    }
    eprintln!("sensor silence, no_data_s = {no_data_s}: {}", report.join("; "));
}
