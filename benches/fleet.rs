//! Fleet throughput (issue 12): one daemon serving many assets, each with two
//! two-axis housing accelerometers at 2560 Hz (bearing 1 at node 2, bearing 2
//! at node 9), through decode, the per-sensor pipeline, the window
//! indicators and the twin.
//!
//! - `cargo bench --bench fleet -- replay [--assets 50] [--seconds 60]
//!   [--prediction map|live|none]`: writes the fleet's session to MCAP and
//!   replays it through one core, as `rotortwin replay` does, and prints the
//!   real-time factor and the memory per asset.
//! - `cargo bench --bench fleet -- live [--assets 50] [--minutes 10]
//!   [--binary target/release/rotortwin]`: starts Mosquitto and the daemon
//!   (`rotortwin run`, build it first with `cargo build --release`),
//!   publishes every sensor's blocks at the real pace with QoS 1, then
//!   compares what the daemon counted with what was published, and prints
//!   the share of a core each stage used and the daemon's memory.
//!
//! The signals are the model's (one 0.6 s settled run per bearing housing at
//! the nominal state), with independent A302-like noise per sensor, so every
//! sensor's stream differs. Each block is 256 samples (0.1 s), JSON v1 in g.
//! Figures and commands are in docs/performance.md ("Fleet").

use rotortwin::daemon::replay::{replay_with, ReplaySettings};
use rotortwin::daemon::twin::{maps, Quiet};
use rotortwin::daemon::{config, Core};
use rotortwin::ingest::{ChannelKind, Recorder, RecorderOptions, SessionHeader};
use rotortwin::twin::model::{nominal, sensor_accel, Probe, RunSpec};
use std::collections::HashMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const FS_HZ: f64 = 2560.0;
const BLOCK: usize = 256;
/// An A302-like noise floor: 25 ug/sqrt(Hz) over 1280 Hz [m/s^2 RMS].
const NOISE_M_PER_S2: f64 = 25e-6 * 9.80665 * 35.777;
const T0_NS: i64 = 1_765_000_000_000_000_000;

struct Args {
    mode: String,
    assets: usize,
    seconds: f64,
    prediction: String,
    binary: PathBuf,
}

fn args() -> Args {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut a = Args {
        mode: "replay".into(),
        assets: 50,
        seconds: 60.0,
        prediction: "map".into(),
        binary: root.join("target/release/rotortwin"),
    };
    let mut it = std::env::args().skip(1).filter(|s| s != "--bench");
    while let Some(k) = it.next() {
        let mut val = || it.next().unwrap_or_else(|| panic!("{k} needs a value"));
        match k.as_str() {
            "replay" | "live" => a.mode = k.clone(),
            "--assets" => a.assets = val().parse().expect("--assets N"),
            "--seconds" => a.seconds = val().parse().expect("--seconds S"),
            "--minutes" => a.seconds = 60.0 * val().parse::<f64>().expect("--minutes M"),
            "--prediction" => a.prediction = val(),
            "--binary" => a.binary = PathBuf::from(val()),
            other => panic!("unknown argument {other}: see the header of benches/fleet.rs"),
        }
    }
    a
}

/// Sensor `k` (0 or 1) of asset `i`: its id and topic.
fn sensor(i: usize, k: usize) -> (String, String) {
    let id = format!("A302-{:03}{}", i + 1, ["a", "b"][k]);
    let topic = format!("fleet/mill-{:03}/{id}/accel", i + 1);
    (id, topic)
}

/// The daemon config of the fleet: `assets` assets, each with a sensor at
/// each bearing housing, the fixed nominal speed, and the twin on the first.
fn config_text(dir: &Path, assets: usize, prediction: &str, mqtt_port: u16, metrics_port: u16) -> String {
    let machine = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/szlh420.toml");
    let mut t = format!(
        "[daemon]\nstate_dir = \"{0}/state\"\ncache_dir = \"{1}\"\nhealth_interval_s = 10.0\nqueue_capacity = 4096\n\n\
         [mqtt]\nhost = \"127.0.0.1\"\nport = {mqtt_port}\nprotocol = \"5\"\nclient_id = \"rotortwin-fleet\"\n\
         clean_session = false\nkeep_alive_s = 30\n\n\
         # The broker has no in-flight cap for this client: commit every 100 ms.\n\
         [record]\ncommit_at_messages = 2000\n\n[metrics]\nenabled = true\nlisten = \"127.0.0.1:{metrics_port}\"\n",
        dir.display(),
        // The maps outlive a run (one computation, ~20 s, for every run).
        Path::new(env!("CARGO_MANIFEST_DIR")).join("target/fleet-map-cache").display()
    );
    for i in 0..assets {
        let twin = match prediction {
            "none" => "[asset.twin]\nenabled = false\n".to_string(),
            p => format!("[asset.twin]\nprediction = \"{p}\"\n"),
        };
        t += &format!(
            "\n[[asset]]\nname = \"mill-{:03}\"\nmachine = \"{}\"\n[asset.speed]\nfixed_rpm = 300.0\n{twin}",
            i + 1,
            machine.display()
        );
        for (k, node) in [(0, 2), (1, 9)] {
            let (id, topic) = sensor(i, k);
            t += &format!(
                "[[asset.sensor]]\nid = \"{id}\"\ntopic = \"{topic}\"\nformat = \"json-v1\"\nnode = {node}\n\
                 location = \"pedestal\"\naxes = {{ x = \"+x\", y = \"+y\" }}\n"
            );
        }
    }
    t
}

/// The model's housing accelerations at bearings 1 and 2 [m/s^2], `seconds` long.
fn housing_signals(seconds: f64) -> [(Vec<f64>, Vec<f64>); 2] {
    let f = rotortwin::machine::bundled(&[]).expect("bundled machine file");
    let run = RunSpec {
        fs_hz: FS_HZ,
        samples: (seconds * FS_HZ) as usize,
        settle_s: 0.6,
        oversample: 4,
        fast_integrator: true,
    };
    [2, 9].map(|node| {
        sensor_accel(&f, nominal(&f), 300.0, Probe { node, pedestal: true }, &run).expect("model run")
    })
}

/// A small normal generator (Box-Muller over a 64-bit LCG): independent
/// noise per sensor from its seed.
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// The JSON v1 payload of block `seq` of a sensor (values in g).
fn payload(id: &str, seq: usize, x: &[f64], y: &[f64], noise: &mut Noise) -> Vec<u8> {
    let g = |v: f64, n: &mut Noise| format!("{:.6}", (v + NOISE_M_PER_S2 * n.normal()) / 9.80665);
    let xs: Vec<String> = x.iter().map(|v| g(*v, noise)).collect();
    let ys: Vec<String> = y.iter().map(|v| g(*v, noise)).collect();
    let t0 = T0_NS + (seq * BLOCK) as i64 * 1_000_000_000 / FS_HZ as i64;
    format!(
        r#"{{"sensor":"{id}","seq":{seq},"t0_ns":{t0},"fs_hz":{FS_HZ:.1},"unit":"g","x":[{}],"y":[{}]}}"#,
        xs.join(","),
        ys.join(",")
    )
    .into_bytes()
}

type Signals = std::sync::Arc<[(Vec<f64>, Vec<f64>); 2]>;

/// Every block of the fleet in time order: (arrival time [ns], topic, payload).
fn blocks(assets: usize, sig: Signals) -> impl Iterator<Item = (i64, String, Vec<u8>)> {
    let n = sig[0].0.len() / BLOCK;
    let mut noise: Vec<Noise> = (0..2 * assets).map(|s| Noise(0x5eed + 7919 * s as u64)).collect();
    (0..n).flat_map(move |b| {
        let arrive = T0_NS + ((b + 1) * BLOCK) as i64 * 1_000_000_000 / FS_HZ as i64;
        let r = b * BLOCK..(b + 1) * BLOCK;
        (0..2 * assets)
            .map(|s| {
                let (id, topic) = sensor(s / 2, s % 2);
                let (x, y) = &sig[s % 2];
                let p = payload(&id, b, &x[r.clone()], &y[r.clone()], &mut noise[s]);
                (arrive, topic, p)
            })
            .collect::<Vec<_>>()
    })
}

/// Resident and peak memory of a process [MiB] (Linux /proc).
fn memory_mib(pid: &str) -> (f64, f64) {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let kb = |key: &str| {
        s.lines()
            .find(|l| l.starts_with(key))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (kb("VmRSS:") / 1024.0, kb("VmHWM:") / 1024.0)
}

fn replay(a: &Args) {
    let dir = tempfile::tempdir().expect("temp dir");
    let text = config_text(dir.path(), a.assets, &a.prediction, 1883, 9464);
    let cfg_path = dir.path().join("fleet.toml");
    std::fs::write(&cfg_path, &text).expect("write config");
    let s = config::from_text(&text, &cfg_path).expect("fleet config");
    let (rss0, _) = memory_mib("self");
    let maps = maps(&s, &Quiet).expect("twin maps");
    let core = if a.prediction == "none" {
        Core::new(&s)
    } else {
        Core::with_twins(&s, maps)
    };
    let (rss1, _) = memory_mib("self");
    let t = Instant::now();
    let session = dir.path().join("fleet.mcap");
    let kinds: HashMap<String, ChannelKind> = (0..2 * a.assets)
        .map(|k| (sensor(k / 2, k % 2).1, ChannelKind::AccelJsonV1))
        .collect();
    let mut rec = Recorder::create(
        &session,
        RecorderOptions::default(),
        SessionHeader::default(),
        kinds,
    )
    .expect("recorder");
    let mut messages = 0u64;
    let sig: Signals = std::sync::Arc::new(housing_signals(a.seconds));
    for (t_ns, topic, p) in blocks(a.assets, sig) {
        rec.write(&topic, t_ns as u64, &p).expect("write block");
        messages += 1;
    }
    rec.finish().expect("finish recording");
    let bytes = std::fs::metadata(&session).map(|m| m.len()).unwrap_or(0);
    println!(
        "fleet session: {} assets x 2 sensors, {:.0} s, {messages} blocks, {:.1} MB (made in {:.1} s)",
        a.assets,
        a.seconds,
        bytes as f64 / 1e6,
        t.elapsed().as_secs_f64()
    );
    let r = replay_with(core, &session, &ReplaySettings::default(), |_, _| {}).expect("replay");
    let (rss2, hwm) = memory_mib("self");
    assert!(r.error.is_none(), "{:?}", r.error);
    let wall = r.wall.as_secs_f64();
    let live = r.core.twin(0).and_then(|t| t.live_stats());
    println!(
        "replay ({} prediction): {} messages, {} windows in {wall:.2} s for {:.1} s recorded: {:.2} x real time on one core",
        a.prediction, r.messages, r.windows, r.session_s, r.session_s / wall
    );
    if let Some(l) = live {
        println!(
            "  live prediction of asset 1: {} windows, {:.1} ms a window on average",
            l.windows,
            1e3 * l.compute_s_total / l.windows.max(1) as f64
        );
    }
    println!(
        "memory: {:.2} MiB per asset when built (maps from the cache, cores, twins), {:.2} MiB per asset after the replay (RSS {rss0:.0} -> {rss1:.0} -> {rss2:.0} MiB, peak {hwm:.0})",
        (rss1 - rss0) / a.assets as f64,
        (rss2 - rss0) / a.assets as f64
    );
}

/// CPU ticks of a process's threads by name (Linux /proc, user + system).
fn thread_ticks(pid: u32) -> HashMap<String, u64> {
    let mut out = HashMap::new();
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return out;
    };
    for t in tasks.flatten() {
        let Ok(stat) = std::fs::read_to_string(t.path().join("stat")) else {
            continue;
        };
        // pid (comm) state ... utime stime: fields 14 and 15, after the ')'.
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let name = stat[open + 1..close].to_string();
        let f: Vec<&str> = stat[close + 2..].split_whitespace().collect();
        let ticks = f.get(11).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0)
            + f.get(12).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
        let group = if name.starts_with("tokio-runtime") {
            "tokio-runtime-worker".into()
        } else {
            name
        };
        *out.entry(group).or_insert(0) += ticks;
    }
    out
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// The daemon's metrics: the sum of every series of `family`.
fn scrape(port: u16, family: &str) -> f64 {
    let Ok(mut s) = std::net::TcpStream::connect(("127.0.0.1", port)) else {
        return f64::NAN;
    };
    let _ = write!(s, "GET /metrics HTTP/1.0\r\nHost: localhost\r\n\r\n");
    let mut body = String::new();
    let _ = s.read_to_string(&mut body);
    body.lines()
        .filter(|l| l.starts_with(family) && l[family.len()..].starts_with(['{', ' ']))
        .filter_map(|l| l.rsplit(' ').next().and_then(|v| v.parse::<f64>().ok()))
        .fold(0.0, |a, v| a + v)
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn live(a: &Args) {
    assert!(
        a.binary.is_file(),
        "{} not found: build it with `cargo build --release` or pass --binary",
        a.binary.display()
    );
    let dir = tempfile::tempdir().expect("temp dir");
    let (mqtt_port, metrics_port) = (free_port(), free_port());
    // What the broker must provide (docs/deploy.md): a queue for a minute of
    // the fleet's messages while the daemon is away, and no cap on in-flight
    // QoS 1 messages per client below the publishers' window.
    let conf = dir.path().join("mosquitto.conf");
    std::fs::write(
        &conf,
        format!(
            "persistence false\nlog_dest stderr\nlog_type error\nlog_type warning\n\
             listener {mqtt_port} 127.0.0.1\nallow_anonymous true\n\
             max_queued_messages {}\nmax_inflight_messages 0\n",
            (2 * a.assets * 10 * 60 * 2).max(1000)
        ),
    )
    .expect("broker config");
    let broker = Killed(
        Command::new(std::env::var_os("ROTORTWIN_MOSQUITTO").unwrap_or_else(|| "/usr/sbin/mosquitto".into()))
            .arg("-c")
            .arg(&conf)
            .stdout(Stdio::null())
            .spawn()
            .expect("mosquitto (apt-get install mosquitto)"),
    );
    std::thread::sleep(Duration::from_millis(500));
    let text = config_text(dir.path(), a.assets, &a.prediction, mqtt_port, metrics_port);
    let cfg = dir.path().join("fleet.toml");
    std::fs::write(&cfg, &text).expect("write config");
    // The maps first (cached in the state dir), so the daemon starts at once.
    let s = config::from_text(&text, &cfg).expect("fleet config");
    let _ = maps(&s, &Quiet).expect("twin maps");
    let daemon = Killed(
        Command::new(&a.binary)
            .args(["run", "--config"])
            .arg(&cfg)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .expect("rotortwin run"),
    );
    std::thread::sleep(Duration::from_secs(3));
    let daemon_pid = daemon.0.id();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .expect("runtime");
    let sig: Signals = std::sync::Arc::new(housing_signals(a.seconds));
    let (d0, b0, p0) = (
        thread_ticks(daemon_pid),
        thread_ticks(broker.0.id()),
        thread_ticks(std::process::id()),
    );
    let started = Instant::now();
    let published = rt.block_on(publish(a, sig, mqtt_port));
    let elapsed = started.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_secs(5));
    let (d1, b1, p1) = (
        thread_ticks(daemon_pid),
        thread_ticks(broker.0.id()),
        thread_ticks(std::process::id()),
    );
    let received = scrape(metrics_port, "rotortwin_ingest_messages_total");
    let blocks = scrape(metrics_port, "rotortwin_ingest_blocks_total");
    let missing = scrape(metrics_port, "rotortwin_ingest_missing_blocks_total");
    let errors = scrape(metrics_port, "rotortwin_decode_errors_total");
    let windows = scrape(metrics_port, "rotortwin_windows_total");
    let (rss, hwm) = memory_mib(&daemon_pid.to_string());
    println!(
        "live through Mosquitto for {elapsed:.0} s: {published} blocks published (QoS 1), {received} received, {blocks} decoded, {missing} missing, {errors} decode errors, {windows} windows; lost: {}",
        published as f64 - blocks
    );
    let share = |a: &HashMap<String, u64>, b: &HashMap<String, u64>, label: &str| {
        let mut names: Vec<&String> = b.keys().collect();
        names.sort();
        for n in names {
            let d = b[n].saturating_sub(*a.get(n).unwrap_or(&0));
            if d > 0 {
                println!(
                    "  {label} {n}: {:.1} % of a core",
                    100.0 * d as f64 / 100.0 / (elapsed + 5.0)
                );
            }
        }
    };
    share(&d0, &d1, "daemon");
    share(&b0, &b1, "broker");
    share(&p0, &p1, "publisher");
    println!(
        "daemon memory: RSS {rss:.0} MiB (peak {hwm:.0}): {:.2} MiB per asset at most",
        rss / a.assets as f64
    );
    drop(daemon);
    drop(broker);
}

/// Publishes every sensor's blocks at the real pace (one block a sensor
/// each 0.1 s) with QoS 1; returns how many the broker acknowledged.
async fn publish(a: &Args, sig: Signals, port: u16) -> u64 {
    use rumqttc::{AsyncClient, Event, MqttOptions, Packet, QoS};
    let mut o = MqttOptions::new("fleet-gateway", "127.0.0.1", port);
    o.set_keep_alive(Duration::from_secs(30));
    o.set_inflight(1000);
    o.set_max_packet_size(1 << 20, 1 << 20);
    let (client, mut events) = AsyncClient::new(o, 4096);
    let acked = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let counter = acked.clone();
    let poll = tokio::spawn(async move {
        loop {
            match events.poll().await {
                Ok(Event::Incoming(Packet::PubAck(_))) => {
                    counter.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
                Ok(_) => {}
                Err(e) => {
                    eprintln!("publisher: {e}");
                    tokio::time::sleep(Duration::from_millis(200)).await;
                }
            }
        }
    });
    let start = tokio::time::Instant::now();
    let mut sent = 0u64;
    let mut next_report = 60.0;
    for (t_ns, topic, p) in blocks(a.assets, sig) {
        let due = Duration::from_nanos((t_ns - T0_NS) as u64);
        tokio::time::sleep_until(start + due).await;
        client
            .publish(topic, QoS::AtLeastOnce, false, p)
            .await
            .expect("publish");
        sent += 1;
        if due.as_secs_f64() >= next_report {
            println!("  {:.0} s: {sent} blocks sent", due.as_secs_f64());
            next_report += 60.0;
        }
    }
    let until = tokio::time::Instant::now() + Duration::from_secs(10);
    while acked.load(std::sync::atomic::Ordering::Relaxed) < sent && tokio::time::Instant::now() < until {
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    poll.abort();
    acked.load(std::sync::atomic::Ordering::Relaxed)
}

fn main() {
    let a = args();
    match a.mode.as_str() {
        "live" => live(&a),
        _ => replay(&a),
    }
}
