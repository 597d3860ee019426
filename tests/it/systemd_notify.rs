//! The daemon's start under systemd (`Type=notify`): a cold start computes
//! the twin's model map, which can take longer than systemd's default 90 s
//! start timeout, so it keeps extending the timeout with progress until it
//! is ready. CI has no systemd as PID 1; a NOTIFY_SOCKET of the test's own
//! stands in for it.

use crate::common::*;
use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn a_cold_start_should_extend_the_start_timeout_with_progress_before_ready() {
    let dir = tempfile::tempdir().unwrap();
    // No broker is needed: READY=1 comes once the core is up, and the MQTT
    // source keeps retrying its (closed) port in the background.
    let mqtt = format!("[mqtt]\nport = {}\nreconnect_max_ms = 1000", free_port());
    let cfg = write_config_twin(dir.path(), &mqtt, free_port(), "", true);
    // An empty cache of its own: the map is computed.
    let cold = dir.path().join("cold-cache");
    let text = std::fs::read_to_string(&cfg).unwrap().replace(
        &format!("cache_dir = \"{}\"", twin_cache().display()),
        &format!("cache_dir = \"{}\"", cold.display()),
    );
    assert!(text.contains("cold-cache"));
    std::fs::write(&cfg, text).unwrap();

    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_rotortwin"))
        .args(["run", "--config"])
        .arg(&cfg)
        .args(["--duration-s", "1"])
        .env("NOTIFY_SOCKET", &sock_path)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let mut before_ready = Vec::new();
    let mut ready_after = None;
    let mut buf = [0u8; 4096];
    while started.elapsed() < Duration::from_secs(600) {
        let Ok(n) = sock.recv(&mut buf) else {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            continue;
        };
        let msg = String::from_utf8_lossy(&buf[..n]).into_owned();
        if msg.lines().any(|l| l == "READY=1") {
            ready_after = Some(started.elapsed());
            break;
        }
        before_ready.push((started.elapsed(), msg));
    }
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
    let ready_after = ready_after.expect("READY=1 was sent");
    let extends: Vec<&(Duration, String)> = before_ready
        .iter()
        .filter(|(_, m)| m.contains("EXTEND_TIMEOUT_USEC=60000000"))
        .collect();
    println!(
        "READY after {ready_after:?}; {} messages before it, {} extensions",
        before_ready.len(),
        extends.len()
    );
    // The first at the map's start, then every 5 s of progress: the map
    // takes longer than 5 s even in release builds (17.7 s on 2 cores).
    assert!(extends.len() >= 2, "{before_ready:?}");
    assert!(
        extends[0].0 < Duration::from_secs(10),
        "the first comes at once: {:?}",
        extends[0].0
    );
    for w in extends.windows(2) {
        assert!(
            w[1].0 - w[0].0 < Duration::from_secs(30),
            "a gap in the extensions: {before_ready:?}"
        );
    }
    assert!(
        extends.iter().all(|(_, m)| m.contains("STATUS=starting: ")),
        "{before_ready:?}"
    );
    // The map was computed into the cold cache (a warm start loads it).
    assert!(std::fs::read_dir(&cold).unwrap().count() > 0);
}
