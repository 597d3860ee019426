//! Test harness for the end-to-end daemon tests: a real Mosquitto broker on a
//! free loopback port, the `rotortwin` binary as a child process, a test
//! publisher, and synthetic sensor blocks.
//!
//! Mosquitto is found through `ROTORTWIN_MOSQUITTO`, then `PATH`, then
//! `/usr/sbin/mosquitto` (Debian's package). `.ci/run` installs it. When it
//! is absent, [`Mosquitto::start`] returns None and the broker tests print
//! why and return: `cargo test` passes on a machine without the package,
//! and CI (which has it) runs them.
#![allow(dead_code)]

pub mod cache;

mod ratchet;
pub use ratchet::{known_open, Ratchet};
pub mod plants;
pub mod sessions;

use std::f64::consts::PI;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A missing optional test dependency: a skip, or a failure when
/// `ROTORTWIN_REQUIRE_E2E` is set (as .ci/run does).
pub fn skip(why: &str) {
    if std::env::var_os("ROTORTWIN_REQUIRE_E2E").is_some() {
        panic!("ROTORTWIN_REQUIRE_E2E is set but {why}");
    }
    eprintln!("SKIPPED: {why}");
}

pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

pub fn wait_port(port: u16, timeout: Duration) -> bool {
    let t = Instant::now();
    while t.elapsed() < timeout {
        if TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

pub fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

pub fn find_mosquitto() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("ROTORTWIN_MOSQUITTO") {
        return Some(PathBuf::from(p));
    }
    if let Ok(path) = std::env::var("PATH") {
        for d in path.split(':') {
            let p = Path::new(d).join("mosquitto");
            if p.is_file() {
                return Some(p);
            }
        }
    }
    let p = PathBuf::from("/usr/sbin/mosquitto");
    p.is_file().then_some(p)
}

pub struct Mosquitto {
    bin: PathBuf,
    child: Option<Child>,
    pub port: u16,
    /// TLS listener with password authentication (when started with TLS).
    pub tls_port: Option<u16>,
    conf: PathBuf,
    _dir: tempfile::TempDir,
}

pub const TLS_USER: &str = "rotortwin";
pub const TLS_PASSWORD: &str = "s3cret-test-only";

impl Mosquitto {
    /// Starts a broker: a plain anonymous listener, and with `tls` a second
    /// listener with TLS and a password file.
    pub fn start(tls: bool) -> Option<Mosquitto> {
        Mosquitto::start_with(tls, false)
    }

    /// A broker that keeps its sessions and queued messages on disk across
    /// restarts (`persistence true`, saved on every change), with queues
    /// deep enough for a minute of the tests' rates (docs/deploy.md).
    pub fn start_persistent() -> Option<Mosquitto> {
        Mosquitto::start_with(false, true)
    }

    fn start_with(tls: bool, persistent: bool) -> Option<Mosquitto> {
        let Some(bin) = find_mosquitto() else {
            skip("mosquitto not found (apt-get install mosquitto; .ci/run installs it)");
            return None;
        };
        let dir = tempfile::tempdir().unwrap();
        let port = free_port();
        // Started as root, mosquitto drops to user `mosquitto`, which could not
        // read the password file in our private temp dir: stay who we are.
        let me = Command::new("id")
            .arg("-un")
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_default();
        let user = if me.is_empty() {
            String::new()
        } else {
            format!("user {me}\n")
        };
        let persistence = if persistent {
            format!(
                "persistence true\npersistence_location {}/\nautosave_on_changes true\nautosave_interval 1\n",
                dir.path().display()
            )
        } else {
            "persistence false\n".to_string()
        };
        let mut conf = format!(
            "{user}per_listener_settings true\n{persistence}max_queued_messages 10000\nmax_inflight_messages 20\n\
             log_dest stderr\nlog_type error\nlog_type warning\n\
             listener {port} 127.0.0.1\nallow_anonymous true\n"
        );
        let mut tls_port = None;
        if tls {
            let p = free_port();
            let pw = dir.path().join("passwd");
            let st = Command::new(bin.with_file_name("mosquitto_passwd"))
                .args(["-c", "-b"])
                .arg(&pw)
                .args([TLS_USER, TLS_PASSWORD])
                .status();
            let pw_ok = st.map(|s| s.success()).unwrap_or(false);
            if !pw_ok {
                // Debian puts mosquitto_passwd in /usr/bin beside /usr/sbin/mosquitto.
                let st = Command::new("mosquitto_passwd")
                    .args(["-c", "-b"])
                    .arg(&pw)
                    .args([TLS_USER, TLS_PASSWORD])
                    .status()
                    .expect("mosquitto_passwd (package mosquitto) is needed for the TLS test");
                assert!(st.success());
            }
            let f = fixtures().join("tls");
            conf += &format!(
                "listener {p} 127.0.0.1\nallow_anonymous false\npassword_file {}\ncafile {}\ncertfile {}\nkeyfile {}\n",
                pw.display(),
                f.join("ca.pem").display(),
                f.join("server.pem").display(),
                f.join("server.key").display()
            );
            tls_port = Some(p);
        }
        let conf_path = dir.path().join("mosquitto.conf");
        std::fs::write(&conf_path, conf).unwrap();
        let mut m = Mosquitto {
            bin,
            child: None,
            port,
            tls_port,
            conf: conf_path,
            _dir: dir,
        };
        m.restart();
        Some(m)
    }

    /// Kills the broker at once (SIGKILL): no goodbye to the clients.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Stops the broker with SIGTERM (it saves its database) and waits.
    pub fn stop_gracefully(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = Command::new("kill").args(["-TERM", &c.id().to_string()]).status();
            let _ = c.wait();
        }
    }

    /// (Re)starts the broker on the same ports.
    pub fn restart(&mut self) {
        if self.child.is_some() {
            self.kill();
        }
        let child = Command::new(&self.bin)
            .arg("-c")
            .arg(&self.conf)
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start mosquitto");
        self.child = Some(child);
        assert!(
            wait_port(self.port, Duration::from_secs(10)),
            "mosquitto did not listen"
        );
        if let Some(p) = self.tls_port {
            assert!(
                wait_port(p, Duration::from_secs(10)),
                "mosquitto TLS listener did not come up"
            );
        }
    }
}

impl Drop for Mosquitto {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The daemon as a child process.
pub struct Daemon {
    child: Option<Child>,
    pub metrics: SocketAddr,
}

impl Daemon {
    pub fn start(config: &Path, metrics_port: u16, extra: &[&str]) -> Daemon {
        Daemon::start_with_env(config, metrics_port, extra, &[])
    }

    /// As [`Daemon::start`], with variables added to its environment.
    pub fn start_with_env(
        config: &Path,
        metrics_port: u16,
        extra: &[&str],
        env: &[(&str, &std::ffi::OsStr)],
    ) -> Daemon {
        let child = Command::new(env!("CARGO_BIN_EXE_rotortwin"))
            .args(["run", "--config"])
            .arg(config)
            .args(extra)
            .envs(env.iter().copied())
            .env("RUST_LOG", "info")
            .stdout(Stdio::inherit())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start rotortwin");
        let d = Daemon {
            child: Some(child),
            metrics: SocketAddr::from(([127, 0, 0, 1], metrics_port)),
        };
        assert!(
            wait_port(metrics_port, Duration::from_secs(20)),
            "metrics endpoint did not come up"
        );
        d
    }

    /// The daemon's process id.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// The daemon's peak resident memory so far (VmHWM) [MiB].
    pub fn peak_rss_mib(&self) -> f64 {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.pid())).unwrap_or_default();
        status
            .lines()
            .find_map(|l| l.strip_prefix("VmHWM:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
            .map_or(0.0, |kb| kb / 1024.0)
    }

    pub fn scrape(&self) -> String {
        rotortwin::daemon::http::get(self.metrics, "/metrics").unwrap_or_default()
    }

    /// The value of a series (labels as written in the exposition), or 0.
    pub fn metric(&self, series: &str) -> f64 {
        metric_in(&self.scrape(), series)
    }

    /// Waits until `pred(value of series)` holds.
    pub fn wait_metric(&self, series: &str, timeout: Duration, pred: impl Fn(f64) -> bool) -> f64 {
        let t = Instant::now();
        loop {
            let v = self.metric(series);
            if pred(v) {
                return v;
            }
            if t.elapsed() > timeout {
                panic!(
                    "timed out waiting on {series} (last value {v})\n{}",
                    self.scrape()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The exit status, if it has exited within `timeout`.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let t = Instant::now();
        let c = self.child.as_mut()?;
        while t.elapsed() < timeout {
            if let Some(st) = c.try_wait().unwrap() {
                self.child = None;
                return Some(st);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    /// SIGKILL: no shutdown of any kind, as an OOM kill or a power cut.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Waits until the series has not changed for `quiet` (and is above 0).
    pub fn wait_settled(&self, series: &str, quiet: Duration, timeout: Duration) -> f64 {
        let t = Instant::now();
        let (mut last, mut since) = (self.metric(series), Instant::now());
        while t.elapsed() < timeout {
            std::thread::sleep(Duration::from_millis(100));
            let v = self.metric(series);
            if v != last {
                (last, since) = (v, Instant::now());
            } else if v > 0.0 && since.elapsed() >= quiet {
                break;
            }
        }
        last
    }

    /// SIGTERM, then wait for a clean exit.
    pub fn stop(&mut self) -> std::process::ExitStatus {
        let mut c = self.child.take().expect("running");
        let _ = Command::new("kill").args(["-TERM", &c.id().to_string()]).status();
        let t = Instant::now();
        loop {
            if let Some(st) = c.try_wait().unwrap() {
                return st;
            }
            if t.elapsed() > Duration::from_secs(30) {
                let _ = c.kill();
                panic!("rotortwin did not stop within 30 s of SIGTERM");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

pub fn metric_in(text: &str, series: &str) -> f64 {
    text.lines()
        .find_map(|l| {
            l.strip_prefix(series)
                .and_then(|r| r.strip_prefix(' '))
                .and_then(|v| v.trim().parse().ok())
        })
        .unwrap_or(0.0)
}

/// The Sparkplug B sensor of the end-to-end tests (node 9, on its edge
/// node bs951-01), and its `[[asset.sensor]]` table.
pub const SP_TOPIC: &str = "spBv1.0/plant/DDATA/bs951-01/A302-0018";

pub fn sparkplug_sensor() -> String {
    format!(
        "[[asset.sensor]]\nid = \"A302-0018\"\nformat = \"sparkplug-b\"\ntopic = \"{SP_TOPIC}\"\nnode = 9\naxes = {{ x = \"-x\" }}\n"
    )
}

pub const FS: f64 = 2560.0;
pub const BLOCK: usize = 256;
pub const T0_NS: i64 = 1_765_000_000_000_000_000;

/// Samples of a sum of tones (Hz, m/s^2) at sample index i.
pub fn tone(tones: &[(f64, f64)], i: usize) -> f64 {
    let t = i as f64 / FS;
    tones.iter().map(|(f, a)| a * (2.0 * PI * f * t).sin()).sum()
}

/// A JSON v1 block `seq` of a two-axis sensor (y carries half the x tones).
pub fn json_block(sensor: &str, seq: u64, tones: &[(f64, f64)]) -> String {
    let i0 = seq as usize * BLOCK;
    let t0 = T0_NS + (i0 as f64 * 1e9 / FS).round() as i64;
    let x: Vec<String> = (0..BLOCK)
        .map(|k| format!("{:.9}", tone(tones, i0 + k)))
        .collect();
    let y: Vec<String> = (0..BLOCK)
        .map(|k| format!("{:.9}", 0.5 * tone(tones, i0 + k)))
        .collect();
    format!(
        r#"{{"sensor":"{sensor}","seq":{seq},"t0_ns":{t0},"fs_hz":{FS},"unit":"m/s2","x":[{}],"y":[{}]}}"#,
        x.join(","),
        y.join(",")
    )
}

/// A Sparkplug B DDATA payload of the same block.
pub fn sparkplug_block(sensor: &str, seq: u64, tones: &[(f64, f64)]) -> Vec<u8> {
    let i0 = seq as usize * BLOCK;
    let t0 = T0_NS + (i0 as f64 * 1e9 / FS).round() as i64;
    let x: Vec<f64> = (0..BLOCK).map(|k| tone(tones, i0 + k)).collect();
    let b = rotortwin::ingest::AccelBlock {
        sensor: sensor.into(),
        seq,
        t0_ns: t0,
        fs_hz: FS,
        axes: [Some(x), None, None],
    };
    rotortwin::ingest::sparkplug::encode_block(&b, (t0 / 1_000_000) as u64, false)
}

/// Every message of a recorded session as (topic, payload), in order.
pub fn session_messages(path: &Path) -> Vec<(String, Vec<u8>)> {
    rotortwin::ingest::SessionReader::open(path, rotortwin::ingest::ReplayOptions::default())
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.topic, m.payload)
        })
        .collect()
}

/// Publishes every message at QoS 1 and waits for all acknowledgements.
pub fn publish(port: u16, msgs: &[(String, Vec<u8>)]) {
    publish_paced(port, msgs, None)
}

/// As [`publish`], at most `per_s` messages a second (None: at once).
pub fn publish_paced(port: u16, msgs: &[(String, Vec<u8>)], per_s: Option<f64>) {
    publish_with(port, msgs, per_s, false)
}

/// As [`publish_paced`], through broker restarts: the publisher keeps its
/// session (clean_session off), reconnects, and resends what the broker
/// had not acknowledged. Returns once every message is acknowledged.
pub fn publish_through_restarts(port: u16, msgs: &[(String, Vec<u8>)], per_s: f64) {
    publish_with(port, msgs, Some(per_s), true)
}

fn publish_with(port: u16, msgs: &[(String, Vec<u8>)], per_s: Option<f64>, through_restarts: bool) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let id = format!("test-pub-{}", free_port());
        let mut o = rumqttc::MqttOptions::new(id, "127.0.0.1", port);
        o.set_max_packet_size(8 << 20, 8 << 20)
            .set_keep_alive(Duration::from_secs(if through_restarts { 5 } else { 30 }))
            .set_clean_session(!through_restarts);
        let (client, mut el) = rumqttc::AsyncClient::new(o, 64);
        let n = msgs.len();
        let c2 = client.clone();
        let msgs = msgs.to_vec();
        let feeder = tokio::spawn(async move {
            let start = tokio::time::Instant::now();
            for (i, (t, p)) in msgs.into_iter().enumerate() {
                if let Some(r) = per_s {
                    tokio::time::sleep_until(start + Duration::from_secs_f64(i as f64 / r)).await;
                }
                c2.publish(t, rumqttc::QoS::AtLeastOnce, false, p).await.unwrap();
            }
        });
        let mut acked = 0;
        // The sending time itself, and a minute (five through restarts).
        let sending_s = per_s.map_or(n as f64 / 1000.0, |r| n as f64 / r);
        let slack_s = if through_restarts { 300.0 } else { 60.0 };
        let deadline = Instant::now() + Duration::from_secs_f64(sending_s + slack_s);
        while acked < n {
            assert!(
                Instant::now() < deadline,
                "publisher: only {acked} of {n} acknowledged"
            );
            match tokio::time::timeout(Duration::from_secs(10), el.poll()).await {
                Ok(Ok(rumqttc::Event::Incoming(rumqttc::Packet::PubAck(_)))) => acked += 1,
                Ok(Ok(_)) => {}
                // The broker is restarting: poll again after a pause.
                Ok(Err(_)) | Err(_) if through_restarts => {
                    tokio::time::sleep(Duration::from_millis(100)).await
                }
                Ok(Err(e)) => panic!("publisher connection failed: {e}"),
                Err(_) => panic!("publisher stalled after {acked} acks"),
            }
        }
        feeder.await.unwrap();
        let _ = client.disconnect().await;
        let _ = tokio::time::timeout(Duration::from_millis(200), el.poll()).await;
    });
}

/// A daemon config for the tests, written into `dir`.
pub fn write_config(dir: &Path, mqtt: &str, metrics_port: u16, extra_sensors: &str) -> PathBuf {
    write_config_twin(dir, mqtt, metrics_port, extra_sensors, false)
}

/// The twin's model map is cached in one folder for all tests.
pub fn twin_cache() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("twin-cache")
}

/// As `write_config`, with the twin on (windows of 4096, as the bundled
/// sessions) or off.
pub fn write_config_twin(
    dir: &Path,
    mqtt: &str,
    metrics_port: u16,
    extra_sensors: &str,
    twin: bool,
) -> PathBuf {
    let machine = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/szlh420.toml");
    let text = format!(
        r#"
[daemon]
state_dir = "{state}"
cache_dir = "{cache}"
health_interval_s = 0.5

{mqtt}

[metrics]
listen = "127.0.0.1:{metrics_port}"

[[asset]]
name = "mill-1"
machine = "{machine}"
[asset.speed]
topic = "plant/mill-1/speed"
[asset.analysis]
window_samples = {window}
overlap = 0.5
[asset.twin]
enabled = {twin}

[[asset.sensor]]
id = "A302-0017"
topic = "bs951/gw-01/A302-0017/accel"
node = 2
axes = {{ x = "+x", y = "+y" }}
{extra_sensors}
"#,
        state = dir.join("state").display(),
        cache = twin_cache().display(),
        machine = machine.display(),
        window = if twin { 4096 } else { 1024 },
    );
    let p = dir.join("rotortwin.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// A run's size: `short` in CI, or what the long form sets in `var`
/// (docs/reliability.md, tests/fault_campaign_long.sh).
pub fn run_size<T: std::str::FromStr>(var: &str, short: T) -> T {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(short)
}

/// The operator of the tests' signed commands, and its key.
pub const OPERATOR: &str = "test-operator";
pub const OPERATOR_KEY: &str = "9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08";

/// Gives the config at `cfg` a keys file (`operators.toml` beside it, mode
/// 600) with [`OPERATOR`]'s key, so that `rotortwin ack` can sign.
pub fn add_operator_keys(cfg: &Path) {
    let keys = cfg.with_file_name("operators.toml");
    std::fs::write(&keys, format!("[operators]\n{OPERATOR} = \"{OPERATOR_KEY}\"\n")).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&keys, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    let text = std::fs::read_to_string(cfg).unwrap() + "\n[commands]\nkeys_file = \"operators.toml\"\n";
    std::fs::write(cfg, text).unwrap();
}

/// `rotortwin ack` on mill-1 of the daemon at `cfg`, signed as
/// [`OPERATOR`], for `kind` and `severity`, with `more` arguments (a
/// comment, a shelve); asserts that it succeeds.
pub fn operator_command(cfg: &Path, kind: &str, severity: &str, more: &[&str]) {
    let mut args = vec![
        "ack",
        "--config",
        cfg.to_str().unwrap(),
        "--asset",
        "mill-1",
        "--kind",
        kind,
        "--severity",
        severity,
        "--by",
        OPERATOR,
    ];
    args.extend_from_slice(more);
    let (st, out) = rotortwin(&args);
    assert!(st.success(), "{out}");
}

/// Publishes one retained message at QoS 1 and waits for its PUBACK.
pub fn publish_retained(port: u16, topic: &str, payload: &[u8]) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let o = rumqttc::MqttOptions::new(format!("test-retain-{}", free_port()), "127.0.0.1", port);
        let (client, mut el) = rumqttc::AsyncClient::new(o, 4);
        client
            .publish(topic, rumqttc::QoS::AtLeastOnce, true, payload.to_vec())
            .await
            .unwrap();
        loop {
            match tokio::time::timeout(Duration::from_secs(10), el.poll()).await {
                Ok(Ok(rumqttc::Event::Incoming(rumqttc::Packet::PubAck(_)))) => break,
                Ok(Ok(_)) => {}
                other => panic!("retained publish on {topic}: {other:?}"),
            }
        }
        let _ = client.disconnect().await;
    });
}

/// Subscribes and returns the first message on `topic` (a retained one
/// arrives at once), or None after `timeout`.
pub fn first_message(port: u16, topic: &str, timeout: Duration) -> Option<Vec<u8>> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut o = rumqttc::MqttOptions::new(format!("test-sub-{}", free_port()), "127.0.0.1", port);
        o.set_max_packet_size(8 << 20, 8 << 20);
        let (client, mut el) = rumqttc::AsyncClient::new(o, 16);
        client.subscribe(topic, rumqttc::QoS::AtLeastOnce).await.unwrap();
        let r = tokio::time::timeout(timeout, async {
            loop {
                match el.poll().await {
                    Ok(rumqttc::Event::Incoming(rumqttc::Packet::Publish(p))) => {
                        return Some(p.payload.to_vec())
                    }
                    Ok(_) => {}
                    Err(_) => return None,
                }
            }
        })
        .await
        .ok()
        .flatten();
        let _ = client.disconnect().await;
        r
    })
}

/// Runs the rotortwin binary to completion; returns (status, stdout).
pub fn rotortwin(args: &[&str]) -> (std::process::ExitStatus, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rotortwin"))
        .args(args)
        .stderr(Stdio::inherit())
        .output()
        .expect("run rotortwin");
    (out.status, String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Collects every JSON message on `topic` (for up to 240 s, or until a
/// plain `stop` payload) on a thread of its own.
pub fn collect_events(
    port: u16,
    topic: &str,
) -> (
    std::sync::Arc<std::sync::Mutex<Vec<serde_json::Value>>>,
    std::thread::JoinHandle<()>,
) {
    collect_events_as(port, topic, None)
}

/// As [`collect_events`]; with a client id, on a kept session (clean
/// session off) that rides out broker restarts and gets what the broker
/// queued for it meanwhile, for up to 600 s.
pub fn collect_events_as(
    port: u16,
    topic: &str,
    kept_session: Option<&str>,
) -> (
    std::sync::Arc<std::sync::Mutex<Vec<serde_json::Value>>>,
    std::thread::JoinHandle<()>,
) {
    let out = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let o2 = out.clone();
    let topic = topic.to_string();
    let id = kept_session.map_or_else(|| format!("test-events-{}", free_port()), str::to_string);
    let kept = kept_session.is_some();
    let lasts_s = if kept { 600 } else { 240 };
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let h = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            let mut opts = rumqttc::MqttOptions::new(id, "127.0.0.1", port);
            opts.set_keep_alive(Duration::from_secs(5))
                .set_clean_session(!kept);
            let (client, mut el) = rumqttc::AsyncClient::new(opts, 64);
            client.subscribe(&topic, rumqttc::QoS::AtLeastOnce).await.unwrap();
            let end = tokio::time::Instant::now() + Duration::from_secs(lasts_s);
            while tokio::time::Instant::now() < end {
                match tokio::time::timeout(Duration::from_secs(1), el.poll()).await {
                    Ok(Ok(rumqttc::Event::Incoming(rumqttc::Packet::SubAck(_)))) => {
                        let _ = ready_tx.send(());
                    }
                    Ok(Ok(rumqttc::Event::Incoming(rumqttc::Packet::Publish(p)))) => {
                        if let Ok(v) = serde_json::from_slice(&p.payload) {
                            o2.lock().unwrap().push(v);
                        }
                        if p.payload.as_ref() == b"stop" {
                            break;
                        }
                    }
                    Ok(Err(_)) => tokio::time::sleep(Duration::from_millis(100)).await,
                    _ => {}
                }
            }
        });
    });
    // Subscribed before the test goes on: nothing published after is missed.
    let _ = ready_rx.recv_timeout(Duration::from_secs(10));
    (out, h)
}
