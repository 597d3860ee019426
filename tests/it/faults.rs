//! The fault campaign's short form (docs/reliability.md): the daemon against
//! a real Mosquitto broker, faults injected, and every message the broker
//! counted as delivered accounted for. See tests/it/common/mod.rs for how the
//! broker is found.

use crate::common::*;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

const TOPIC: &str = "bs951/gw-01/A302-0017/accel";
const TONES: [(f64, f64); 2] = [(600.0, 2.0), (40.0, 0.5)];
const ACCEPTED: &str = r#"rotortwin_ingest_messages_total{outcome="accepted"}"#;

fn messages(seqs: std::ops::Range<u64>) -> Vec<(String, Vec<u8>)> {
    seqs.map(|s| (TOPIC.to_string(), json_block("A302-0017", s, &TONES).into_bytes()))
        .collect()
}

/// How often each block's `seq` is in a recording; a recording cut short
/// by a kill gives what it has before the damage.
fn recorded_seqs(files: &[&Path]) -> BTreeMap<u64, u32> {
    let mut n = BTreeMap::new();
    for f in files {
        let Ok(rd) = rotortwin::ingest::SessionReader::open(f, Default::default()) else {
            continue;
        };
        for m in rd.map_while(Result::ok) {
            let v: serde_json::Value = serde_json::from_slice(&m.payload).unwrap();
            *n.entry(v["seq"].as_u64().unwrap()).or_default() += 1;
        }
    }
    n
}

/// Kills per run: 5 in CI; the long form sets ROTORTWIN_FAULT_ROUNDS=20.
fn rounds() -> usize {
    run_size("ROTORTWIN_FAULT_ROUNDS", 5)
}

#[test]
fn a_daemon_sigkilled_again_and_again_under_load_should_lose_no_message_the_broker_counted_as_delivered() {
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    // A persistent session (the default: clean_session = false).
    let cfg = broker_config(&broker, dir.path(), "rt-kill", mport);
    let state = dir.path().join("state/alarms.json");
    let kills = rounds();
    // 100 blocks a second, ten times one sensor's rate, for about 1.6 s per
    // kill: the daemon is killed while it receives.
    let n = 160 * kills as u64 + 200;
    let port = broker.port;
    let mut files = Vec::new();
    let mut publisher = None;
    for k in 0..kills {
        let rec = dir.path().join(format!("run-{k}.mcap"));
        let d = Daemon::start(&cfg, mport, &["--record", rec.to_str().unwrap()]);
        d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(20), |v| v == 1.0);
        if k == 0 {
            std::thread::sleep(Duration::from_millis(300));
            // Every one is acknowledged by the broker before `publish_paced`
            // returns: delivered, as far as the sensor gateway knows.
            publisher = Some(std::thread::spawn(move || {
                publish_paced(port, &messages(0..n), Some(100.0))
            }));
        }
        d.wait_metric(ACCEPTED, Duration::from_secs(30), |v| v >= 20.0);
        // A kill at a different point of the commit cycle each time.
        std::thread::sleep(Duration::from_millis(300 + 137 * k as u64 % 500));
        let mut d = d;
        d.kill();
        files.push(rec);
        if let Ok(text) = std::fs::read_to_string(&state) {
            serde_json::from_str::<serde_json::Value>(&text)
                .unwrap_or_else(|e| panic!("alarms.json damaged after kill {k}: {e}\n{text}"));
        }
    }
    let rec = dir.path().join("run-last.mcap");
    let mut d = Daemon::start(&cfg, mport, &["--record", rec.to_str().unwrap()]);
    publisher.unwrap().join().unwrap();
    d.wait_settled(ACCEPTED, Duration::from_secs(2), Duration::from_secs(60));
    // The numbering carried over the kills: nothing the broker resent or
    // kept reads as a gap.
    let false_gaps = d.metric(r#"rotortwin_ingest_missing_blocks_total{asset="mill-1",node="2"}"#);
    assert!(d.stop().success());
    assert_eq!(false_gaps, 0.0, "blocks counted missing after the last restart");
    files.push(rec);

    let per_file: Vec<usize> = files
        .iter()
        .map(|f| recorded_seqs(&[f.as_path()]).len())
        .collect();
    for (f, c) in files.iter().zip(&per_file) {
        assert!(
            rotortwin::ingest::SessionReader::open(f, Default::default()).is_ok(),
            "{} ({c} messages) is not readable",
            f.display()
        );
    }
    let paths: Vec<&Path> = files.iter().map(|f| f.as_path()).collect();
    let all = recorded_seqs(&paths);
    let missing: Vec<u64> = (0..n).filter(|s| !all.contains_key(s)).collect();
    let duplicated: u32 = all.values().map(|&c| c - 1).sum();
    eprintln!(
        "{kills} kills, {n} blocks published (broker-acked): recorded per run {per_file:?}; \
         {} missing, {duplicated} recorded twice",
        missing.len()
    );
    assert!(
        missing.is_empty(),
        "blocks the broker delivered but no recording holds: {missing:?}"
    );
}

/// The test config on `broker` over MQTT 5 (a persistent session, the
/// default), with `extra` lines in its `[mqtt]` table.
fn broker_config_with(
    broker: &Mosquitto,
    dir: &Path,
    client_id: &str,
    mport: u16,
    extra: &str,
) -> std::path::PathBuf {
    let mqtt = format!(
        "[mqtt]\nport = {}\nprotocol = \"5\"\nclient_id = \"{client_id}\"\nreconnect_max_ms = 500\n{extra}",
        broker.port
    );
    write_config(dir, &mqtt, mport, "")
}

fn broker_config(broker: &Mosquitto, dir: &Path, client_id: &str, mport: u16) -> std::path::PathBuf {
    broker_config_with(broker, dir, client_id, mport, "")
}

#[test]
fn a_panic_on_the_analysis_thread_should_end_the_process_so_that_systemd_restarts_it() {
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let cfg = broker_config(&broker, dir.path(), "rt-panic", mport);
    let inject = std::ffi::OsString::from("panic-after-messages=5");
    let mut d = Daemon::start_with_env(&cfg, mport, &[], &[("ROTORTWIN_FAULT_INJECT", &inject)]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(20), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(300));
    publish(broker.port, &messages(0..10));
    // Before: the thread died, the endpoint and the MQTT client lived on,
    // and the daemon looked healthy while it analysed nothing.
    let st = d
        .wait_exit(Duration::from_secs(10))
        .expect("the process ends after a panic");
    assert!(!st.success(), "{st}");
    eprintln!("after the injected panic: {st}");
}

#[test]
fn a_stuck_analysis_thread_should_stop_the_watchdog_pings() {
    use std::os::unix::net::UnixDatagram;
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let cfg = broker_config(&broker, dir.path(), "rt-stuck", mport);
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
    let inject = std::ffi::OsString::from("stall-after-messages=5");
    // WatchdogSec=1: a ping every half second while all is well.
    let usec = std::ffi::OsString::from("1000000");
    let env = [
        ("ROTORTWIN_FAULT_INJECT", inject.as_os_str()),
        ("NOTIFY_SOCKET", sock_path.as_os_str()),
        ("WATCHDOG_USEC", usec.as_os_str()),
    ];
    let d = Daemon::start_with_env(&cfg, mport, &[], &env);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(20), |v| v == 1.0);
    let pings = |for_: Duration| {
        let t = std::time::Instant::now();
        let mut buf = [0u8; 512];
        let mut n = 0;
        while t.elapsed() < for_ {
            if let Ok(k) = sock.recv(&mut buf) {
                n += String::from_utf8_lossy(&buf[..k])
                    .lines()
                    .filter(|l| *l == "WATCHDOG=1")
                    .count();
            }
        }
        n
    };
    let healthy = pings(Duration::from_secs(2));
    publish(broker.port, &messages(0..10));
    // The stall starts at the 5th message; the ping is withheld once a piece
    // of work has taken half the watchdog interval.
    pings(Duration::from_millis(1500));
    let stuck = pings(Duration::from_secs(3));
    eprintln!("watchdog pings: {healthy} in 2 s healthy, {stuck} in 3 s stuck");
    assert!(healthy >= 3, "{healthy}");
    assert_eq!(stuck, 0, "systemd would not see the analysis thread stuck");
}

#[test]
fn a_gap_that_spans_a_restart_should_be_counted_and_a_block_taken_before_it_refused() {
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let cfg = broker_config(&broker, dir.path(), "rt-gap", mport);
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(20), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(300));
    publish(broker.port, &messages(0..20));
    d.wait_metric(ACCEPTED, Duration::from_secs(20), |v| v == 20.0);
    // Killed: only what the commits saved is known after it.
    std::thread::sleep(Duration::from_millis(300));
    d.kill();
    let mut d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(20), |v| v == 1.0);
    // Blocks 20..30 never reached the broker (a gateway that lost them);
    // block 19 comes again after 30..40 (a gateway that resent it). A
    // fresh numbering would start at 30 and see neither.
    let mut again = messages(30..40);
    again.extend(messages(19..20));
    publish(broker.port, &again);
    d.wait_metric(ACCEPTED, Duration::from_secs(20), |v| v == 11.0);
    let blocks = |o: &str| {
        d.metric(&format!(
            "rotortwin_ingest_blocks_total{{asset=\"mill-1\",node=\"2\",outcome=\"{o}\"}}"
        ))
    };
    let missing = d.metric(r#"rotortwin_ingest_missing_blocks_total{asset="mill-1",node="2"}"#);
    let (accepted, duplicate) = (blocks("accepted"), blocks("duplicate"));
    eprintln!("after the restart: {accepted} blocks accepted, {duplicate} duplicate, {missing} missing");
    assert!(d.stop().success());
    assert_eq!(missing, 10.0, "the 10 blocks lost while the daemon was away");
    assert_eq!(duplicate, 1.0, "block 19 was taken before the restart");
}

/// Seconds of HTTP load: 10 in CI; the long form sets
/// ROTORTWIN_HTTP_LOAD_S=60 (docs/reliability.md).
fn http_load_s() -> u64 {
    run_size("ROTORTWIN_HTTP_LOAD_S", 10)
}

#[test]
fn a_thousand_idle_connections_and_200_scrapes_a_second_should_not_slow_ingest() {
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    use std::sync::Arc;
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let cfg = broker_config(&broker, dir.path(), "rt-http", mport);
    let d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(20), |v| v == 1.0);
    let secs = http_load_s();
    let stop = Arc::new(AtomicBool::new(false));
    let addr = d.metrics;
    // 1000 clients that connect and never send a request; each one the
    // server drops (after its 5 s header timeout) connects again.
    let idle = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut socks: Vec<std::net::TcpStream> = (0..1000)
                .filter_map(|_| std::net::TcpStream::connect(addr).ok())
                .collect();
            let held = socks.len();
            let mut reconnects = 0u64;
            while !stop.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(500));
                for s in socks.iter_mut() {
                    s.set_nonblocking(true).unwrap();
                    let mut b = [0u8; 1];
                    if matches!(std::io::Read::read(s, &mut b), Ok(0)) {
                        if let Ok(n) = std::net::TcpStream::connect(addr) {
                            *s = n;
                            reconnects += 1;
                        }
                    }
                }
            }
            (held, reconnects)
        })
    };
    let (ok, failed) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let scraper = {
        let (stop, ok, failed) = (stop.clone(), ok.clone(), failed.clone());
        std::thread::spawn(move || {
            let start = std::time::Instant::now();
            let mut i = 0u32;
            while !stop.load(Ordering::Relaxed) {
                let due = start + Duration::from_millis(5 * i as u64);
                if let Some(w) = due.checked_duration_since(std::time::Instant::now()) {
                    std::thread::sleep(w);
                }
                match rotortwin::daemon::http::get_with_status(addr, "/metrics") {
                    Ok((200, _)) => ok.fetch_add(1, Ordering::Relaxed),
                    _ => failed.fetch_add(1, Ordering::Relaxed),
                };
                i += 1;
            }
        })
    };
    // Two sensors' worth of blocks (20 a second) for the whole load.
    let n = 20 * secs;
    let started = std::time::Instant::now();
    publish_paced(broker.port, &messages(0..n), Some(20.0));
    let accepted = d.wait_metric(ACCEPTED, Duration::from_secs(10), |v| v == n as f64);
    let lag = started.elapsed().as_secs_f64() - secs as f64;
    stop.store(true, Ordering::Relaxed);
    scraper.join().unwrap();
    let (held, reconnects) = idle.join().unwrap();
    let windows = d.metric(r#"rotortwin_windows_total{asset="mill-1",node="2"}"#);
    let disconnects = d.metric("rotortwin_mqtt_disconnects_total");
    let (ok, failed) = (ok.load(Ordering::Relaxed), failed.load(Ordering::Relaxed));
    eprintln!(
        "{secs} s: {held} idle connections held ({reconnects} reconnects), {ok} scrapes ok and {failed} failed \
         ({:.0}/s); {accepted} of {n} blocks accepted, {windows} windows, done {lag:.2} s after the last was sent; \
         {disconnects} MQTT disconnects",
        (ok + failed) as f64 / secs as f64
    );
    // Windows of 1024 samples, hop 512, blocks of 256: one window every two
    // blocks after the first four.
    let want = ((n - 4) / 2 + 1) as f64;
    assert!(
        (windows - want).abs() <= 0.05 * want,
        "{windows} windows, want {want}"
    );
    assert_eq!(disconnects, 0.0);
    assert_eq!(held, 1000);
    assert!(
        failed * 100 <= ok + failed,
        "{failed} of {} scrapes failed",
        ok + failed
    );
}

/// One packet over `max_packet_bytes`, then good blocks: ingest carries on.
fn an_oversized_packet_should_not_stop_ingest(protocol: &str) {
    let Some(broker) = Mosquitto::start(false) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let mqtt = format!(
        "[mqtt]\nport = {}\nprotocol = \"{protocol}\"\nclient_id = \"rt-big-{}\"\nreconnect_initial_ms = 50\nreconnect_max_ms = 500\nmax_packet_bytes = 65536",
        broker.port,
        protocol.replace('.', "")
    );
    let cfg = write_config(dir.path(), &mqtt, mport, "");
    let d = Daemon::start(&cfg, mport, &[]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(20), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(300));
    let mut msgs = messages(0..5);
    msgs.push((TOPIC.to_string(), vec![b' '; 200_000]));
    msgs.extend(messages(5..10));
    let sent = std::time::Instant::now();
    publish(broker.port, &msgs);
    // Blocks taken (not messages: a redelivered block counts once).
    let blocks = r#"rotortwin_ingest_blocks_total{asset="mill-1",node="2",outcome="accepted"}"#;
    let back = d.wait_metric(blocks, Duration::from_secs(5), |v| v == 10.0);
    let took = sent.elapsed().as_secs_f64();
    let before = d.metric("rotortwin_mqtt_disconnects_total");
    std::thread::sleep(Duration::from_secs(1));
    let after = d.metric("rotortwin_mqtt_disconnects_total");
    eprintln!(
        "MQTT {protocol}: {back} of 10 good blocks within {took:.2} s of an oversized packet; \
         {before} disconnects, {after} a second later"
    );
    assert_eq!(
        after, before,
        "the connection keeps dropping: the broker resends the packet"
    );
}

#[test]
fn an_oversized_packet_on_mqtt_5_should_not_stop_ingest() {
    an_oversized_packet_should_not_stop_ingest("5");
}

#[test]
fn an_oversized_packet_on_mqtt_3_1_1_should_not_stop_ingest() {
    an_oversized_packet_should_not_stop_ingest("3.1.1");
}

/// Broker restarts per run: 5 in CI; the long form sets
/// ROTORTWIN_BROKER_RESTARTS=20.
fn broker_restarts() -> usize {
    run_size("ROTORTWIN_BROKER_RESTARTS", 5)
}

#[test]
fn broker_restarts_with_persistence_while_the_sensors_publish_should_lose_nothing() {
    let Some(mut broker) = Mosquitto::start_persistent() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let cfg = broker_config_with(
        &broker,
        dir.path(),
        "rt-restarts",
        mport,
        "reconnect_initial_ms = 50",
    );
    let rec = dir.path().join("restarts.mcap");
    let mut d = Daemon::start(&cfg, mport, &["--record", rec.to_str().unwrap()]);
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(20), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(300));
    let restarts = broker_restarts();
    let n = 40 * restarts as u64 + 40;
    let port = broker.port;
    let publisher = std::thread::spawn(move || publish_through_restarts(port, &messages(0..n), 20.0));
    for _ in 0..restarts {
        std::thread::sleep(Duration::from_millis(1500));
        broker.stop_gracefully();
        std::thread::sleep(Duration::from_millis(300));
        broker.restart();
    }
    publisher.join().unwrap();
    let blocks = r#"rotortwin_ingest_blocks_total{asset="mill-1",node="2",outcome="accepted"}"#;
    let accepted = d.wait_metric(blocks, Duration::from_secs(30), |v| v == n as f64);
    let missing = d.metric(r#"rotortwin_ingest_missing_blocks_total{asset="mill-1",node="2"}"#);
    let dup = d.metric(r#"rotortwin_ingest_blocks_total{asset="mill-1",node="2",outcome="duplicate"}"#);
    let connections = d.metric("rotortwin_mqtt_connections_total");
    assert!(d.stop().success());
    let all = recorded_seqs(&[&rec]);
    let lost: Vec<u64> = (0..n).filter(|s| !all.contains_key(s)).collect();
    eprintln!(
        "{restarts} broker restarts, {n} blocks published: {accepted} accepted, {missing} missing, \
         {dup} duplicates, {connections} connections; {} not recorded",
        lost.len()
    );
    assert!(lost.is_empty(), "{lost:?}");
    assert_eq!(missing, 0.0);
}

/// How long the broker or the daemon stays away: 10 s in CI; the long
/// form sets ROTORTWIN_ABSENCE_S=60.
fn absence_s() -> u64 {
    run_size("ROTORTWIN_ABSENCE_S", 10)
}

#[test]
fn a_broker_down_at_start_and_a_daemon_away_with_its_session_kept_should_lose_nothing() {
    let Some(mut broker) = Mosquitto::start_persistent() else {
        return;
    };
    let away = Duration::from_secs(absence_s());
    // The broker is down when the daemon starts, and for `away` after.
    broker.stop_gracefully();
    let dir = tempfile::tempdir().unwrap();
    let mport = free_port();
    let cfg = broker_config(&broker, dir.path(), "rt-away", mport);
    let rec1 = dir.path().join("away-1.mcap");
    let mut d = Daemon::start(&cfg, mport, &["--record", rec1.to_str().unwrap()]);
    std::thread::sleep(away);
    broker.restart();
    d.wait_metric("rotortwin_mqtt_connected", Duration::from_secs(30), |v| v == 1.0);
    std::thread::sleep(Duration::from_millis(300));
    // Then the daemon is away (a clean stop, its session kept) while the
    // sensors publish for `away`.
    let per_s = 20.0;
    let n = (per_s * away.as_secs_f64()) as u64 * 2;
    let port = broker.port;
    let publisher = std::thread::spawn(move || publish_through_restarts(port, &messages(0..n), per_s));
    std::thread::sleep(away / 2);
    assert!(d.stop().success());
    std::thread::sleep(away);
    let rec2 = dir.path().join("away-2.mcap");
    let mut d = Daemon::start(&cfg, mport, &["--record", rec2.to_str().unwrap()]);
    publisher.join().unwrap();
    d.wait_settled(ACCEPTED, Duration::from_secs(2), Duration::from_secs(60));
    let missing = d.metric(r#"rotortwin_ingest_missing_blocks_total{asset="mill-1",node="2"}"#);
    assert!(d.stop().success());
    let all = recorded_seqs(&[&rec1, &rec2]);
    let lost: Vec<u64> = (0..n).filter(|s| !all.contains_key(s)).collect();
    eprintln!(
        "broker down {away:?} at start, daemon away {away:?}: {n} blocks published, {} recorded, {} lost, \
         {missing} counted missing",
        all.len(),
        lost.len()
    );
    assert!(lost.is_empty(), "{lost:?}");
    assert_eq!(missing, 0.0);
}
