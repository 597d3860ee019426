//! The fault campaign's load and bad-input runs, live through Mosquitto
//! (figures in docs/reliability.md):
//! - overload: five times the configured sensor message rate for a minute
//!   (`ROTORTWIN_OVERLOAD_S`), with the twin on: nothing lost, the peak RSS
//!   under the unit's MemoryHigh, every alarm transition published;
//! - mutated payloads (`ROTORTWIN_MUTATED`, 10 000 in CI, 100 000 in the long
//!   form): JSON v1 and Sparkplug B blocks with bytes flipped, cut, doubled
//!   and spliced; no panic, and every message accounted for.

use crate::common::*;
use rotortwin::daemon::replay::{replay_with, ReplaySettings};
use rotortwin::daemon::{config, Action, Core};
use std::time::{Duration, Instant};

const JSON_TOPIC: &str = "bs951/gw-01/A302-0017/accel";

/// Every outcome of `rotortwin_ingest_messages_total` but `command` (the
/// daemon's own Sparkplug rebirth requests, which come back to it).
fn accounted(scrape: &str) -> f64 {
    scrape
        .lines()
        .filter(|l| l.starts_with("rotortwin_ingest_messages_total{") && !l.contains("\"command\""))
        .filter_map(|l| l.rsplit(' ').next()?.parse::<f64>().ok())
        .sum()
}

#[test]
fn five_times_the_sensor_rate_for_a_minute_should_lose_nothing_stay_under_512_mib_and_publish_every_transition(
) {
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let mqtt = format!(
        "[mqtt]\nport = {}\nprotocol = \"5\"\nclient_id = \"rt-overload\"\nreconnect_max_ms = 1000",
        broker.port
    );
    let cfg = write_config_twin(dir.path(), &mqtt, mport, "", true);
    let settings = config::load(&cfg).unwrap();
    let maps = rotortwin::daemon::twin::maps(&settings, &rotortwin::daemon::twin::Quiet).unwrap();

    // The A302 at 2560 Hz in blocks of 256 sends 10 blocks/s: five times
    // that. The 40 Hz line grows halfway (ISO 20816 velocity from zone A
    // to D), so alarms are raised under load.
    let rate = 5.0 * FS / BLOCK as f64;
    let seconds = run_size("ROTORTWIN_OVERLOAD_S", 60.0);
    let n = (rate * seconds) as u64;
    let msgs: Vec<(String, Vec<u8>)> = (0..n)
        .map(|s| {
            let tones = if s < n / 2 {
                [(600.0, 2.0), (40.0, 0.5)]
            } else {
                [(600.0, 2.0), (40.0, 4.0)]
            };
            (
                JSON_TOPIC.to_string(),
                json_block("A302-0017", s, &tones).into_bytes(),
            )
        })
        .collect();

    let (events, _h) = collect_events(broker.port, "rotortwin/mill-1/alarms/events");
    let rec = dir.path().join("overload.mcap");
    let mut d = Daemon::start(&cfg, mport, &["--record", rec.to_str().unwrap()]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(120), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(500));
    let start = Instant::now();
    publish_paced(broker.port, &msgs, Some(rate));
    let sent_s = start.elapsed().as_secs_f64();
    let accepted = r#"rotortwin_ingest_messages_total{outcome="accepted"}"#;
    d.wait_metric(accepted, Duration::from_secs(60), |v| v >= n as f64);
    let behind_s = start.elapsed().as_secs_f64() - sent_s;
    std::thread::sleep(Duration::from_secs(2));
    let rss = d.peak_rss_mib();
    let m = d.scrape();
    assert_eq!(accounted(&m), n as f64, "{m}");
    assert_eq!(metric_in(&m, accepted), n as f64, "every block taken");
    let disconnects = metric_in(&m, "rotortwin_mqtt_disconnects_total");
    assert!(d.stop().success());
    std::thread::sleep(Duration::from_millis(500));
    assert!(rss > 0.0 && rss < 512.0, "peak RSS {rss:.0} MiB");

    // Every transition the core made was published: the subscriber saw the
    // replay of the run's own recording, transition for transition.
    let live = events.lock().unwrap().clone();
    let mut want = Vec::new();
    let rep = replay_with(
        Core::with_twins(&settings, maps),
        &rec,
        &ReplaySettings::default(),
        |a, _| {
            if let Action::AlarmTransition { event, .. } = a {
                want.push(serde_json::to_value(event).unwrap());
            }
        },
    )
    .unwrap();
    assert_eq!(rep.messages, n, "every block recorded");
    let key = |e: &serde_json::Value| {
        (
            e["kind"].to_string(),
            e["severity"].to_string(),
            e["transition"].to_string(),
        )
    };
    assert!(!want.is_empty(), "the load raised no alarm to check");
    assert_eq!(
        live.iter().map(key).collect::<Vec<_>>(),
        want.iter().map(key).collect::<Vec<_>>()
    );
    let journal = std::fs::read_to_string(dir.path().join("state/events.jsonl")).unwrap();
    assert_eq!(journal.lines().count(), want.len(), "events.jsonl");
    eprintln!(
        "overload: {n} blocks at {rate} /s in {sent_s:.1} s, all accepted {behind_s:.2} s after the last was sent; \
         peak RSS {rss:.0} MiB; {} alarm transitions, all published; {disconnects} disconnects",
        live.len()
    );
}

/// A small deterministic generator (the PCG multiplier).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// A mutation of `good`: bytes flipped, cut short, a run doubled, bytes of
/// another payload spliced in, or a number made huge.
fn mutate(good: &[u8], other: &[u8], r: &mut Lcg) -> Vec<u8> {
    let mut b = good.to_vec();
    match r.below(6) {
        0 => {
            for _ in 0..=r.below(8) {
                let i = r.below(b.len());
                b[i] ^= 1 << r.below(8);
            }
        }
        1 => b.truncate(r.below(b.len())),
        2 => {
            let (i, len) = (r.below(b.len()), r.below(64));
            let run: Vec<u8> = b[i..(i + len).min(b.len())].to_vec();
            b.splice(i..i, run);
        }
        3 => {
            let (i, j) = (r.below(b.len()), r.below(other.len()));
            let len = r.below(128);
            b.splice(i..i, other[j..(j + len).min(other.len())].iter().copied());
        }
        4 => {
            let i = r.below(b.len());
            b.splice(i..i, b"9999999999999999999999e999".iter().copied());
        }
        _ => {
            for _ in 0..r.below(4) {
                let i = r.below(b.len());
                b[i] = r.next() as u8;
            }
        }
    }
    b
}

#[test]
fn mutated_payloads_through_mosquitto_should_cause_no_panic_and_each_be_accounted_for() {
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let mqtt = format!(
        "[mqtt]\nport = {}\nprotocol = \"5\"\nclient_id = \"rt-mutated\"\nreconnect_max_ms = 1000",
        broker.port
    );
    let sensor = sparkplug_sensor();
    let cfg = write_config(dir.path(), &mqtt, mport, &sensor);
    let n = run_size("ROTORTWIN_MUTATED", 10_000.0) as usize;
    let tones = [(600.0, 2.0), (40.0, 0.5)];
    let mut r = Lcg(0x5eed);
    // One good block in ten, in order; the rest mutations of blocks near it.
    let mut msgs = Vec::with_capacity(n);
    let (mut json_seq, mut sp_seq) = (0u64, 0u64);
    for i in 0..n {
        let sparkplug = i % 2 == 1;
        let (topic, good, other) = if sparkplug {
            let g = sparkplug_block("A302-0018", sp_seq, &tones);
            (SP_TOPIC, g, json_block("A302-0017", sp_seq, &tones).into_bytes())
        } else {
            let g = json_block("A302-0017", json_seq, &tones).into_bytes();
            (JSON_TOPIC, g, sparkplug_block("A302-0018", json_seq, &tones))
        };
        let payload = if i % 10 < 2 {
            if sparkplug {
                sp_seq += 1;
            } else {
                json_seq += 1;
            }
            good
        } else {
            mutate(&good, &other, &mut r)
        };
        msgs.push((topic.to_string(), payload));
    }
    let bytes: usize = msgs.iter().map(|(_, p)| p.len()).sum();
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(30), |v| v == 1.0);
    // In bursts of 2 000, each once the daemon has the one before: the test
    // broker queues at most 10 000 messages for a subscriber and drops the
    // rest (as Mosquitto's max_queued_messages says), which is the broker's
    // loss, not the daemon's.
    let start = Instant::now();
    let mut m = String::new();
    for (k, chunk) in msgs.chunks(2000).enumerate() {
        publish(broker.port, chunk);
        let due = (k * 2000 + chunk.len()) as f64;
        let deadline = Instant::now() + Duration::from_secs(60);
        m = d.scrape();
        while accounted(&m) < due && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(50));
            m = d.scrape();
        }
    }
    let sent_s = start.elapsed().as_secs_f64();
    assert_eq!(accounted(&m), n as f64, "{m}");
    let by = |o: &str| metric_in(&m, &format!("rotortwin_ingest_messages_total{{outcome=\"{o}\"}}"));
    let (accepted, errors) = (by("accepted"), by("decode_error"));
    assert!(errors > n as f64 * 0.3, "only {errors} decode errors of {n}");
    // The good blocks (one in five) all came through, and a few mutated
    // ones that stayed valid.
    assert!(accepted >= (json_seq + sp_seq) as f64 * 0.9, "{accepted}");
    let windows = metric_in(&m, r#"rotortwin_windows_total{asset="mill-1",node="2"}"#);
    assert!(windows > 0.0);
    let rss = d.peak_rss_mib();
    // No panic: a panic aborts the process (docs/reliability.md), and the
    // stop is clean.
    assert!(
        d.stop().success(),
        "the daemon did not survive the mutated payloads"
    );
    let mut reasons: Vec<(String, f64)> = m
        .lines()
        .filter(|l| l.starts_with("rotortwin_decode_errors_total{"))
        .filter_map(|l| {
            let reason = l.split("reason=\"").nth(1)?.split('"').next()?.to_string();
            Some((reason, l.rsplit(' ').next()?.parse().ok()?))
        })
        .collect();
    reasons.sort_by(|a, b| b.1.total_cmp(&a.1));
    eprintln!(
        "mutated: {n} messages ({:.1} MB) published and taken in {sent_s:.1} s; accepted {accepted}, decode errors {errors}, \
         control {}, sensor mismatch {}; windows at node 2: {windows}; peak RSS {rss:.0} MiB; 0 panics; reasons {reasons:?}",
        bytes as f64 / 1e6,
        by("control"),
        by("sensor_mismatch"),
    );
}
