//! The daemon's event loop: a thin shuttle between the network and the core.
//!
//! ```text
//!  MQTT task ──SourceEvent──▶ processor thread ──▶ recorder (MCAP), windows sink
//!      ▲                         │ locks Core per message (pure state machine)
//!      │ try_publish             ▼
//!  health task ◀──────── Arc<Mutex<Core>> ───────▶ /metrics HTTP task
//! ```
//!
//! The analysis runs on its own thread, off the I/O tasks. Shutdown (SIGTERM,
//! SIGINT or `--duration-s`): notify STOPPING, let the queue drain, publish
//! the final health, disconnect, then close the recording.

use super::config::Settings;
use super::core::{Core, Incoming, Output, WindowReport};
use crate::ingest::mqtt::{self, Publisher, SourceEvent, Will};
use crate::ingest::{ChannelKind, Recorder, SessionHeader};
use crate::labels;
use anyhow::Context;
use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use tokio::sync::{mpsc, watch};

#[derive(Clone, Default)]
pub struct RunOptions {
    /// Where the start-up's map computation reports progress (None: quiet).
    pub progress: Option<Arc<dyn super::twin::Progress>>,
    /// Record to this file (overrides `record.enabled` and its folder).
    pub record_out: Option<PathBuf>,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Write each window's report as a JSON line here.
    pub windows_out: Option<PathBuf>,
}

#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    pub messages: u64,
    pub windows: u64,
    pub twin_windows: u64,
    pub recorded_files: Vec<PathBuf>,
    pub recorded_messages: u64,
}

pub fn now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

/// Each configured topic's MCAP channel kind.
pub fn channel_kinds(s: &Settings) -> HashMap<String, ChannelKind> {
    use rotortwin_codec::PayloadFormat;
    let mut k = HashMap::new();
    for a in &s.assets {
        for sn in &a.sensors {
            let kind = match sn.format {
                PayloadFormat::JsonV1 => ChannelKind::AccelJsonV1,
                PayloadFormat::SparkplugB => ChannelKind::SparkplugB,
            };
            for t in sn.format.topics(&sn.topic) {
                k.insert(t, kind);
            }
        }
        if let Some(t) = &a.speed_topic {
            let kind = match a.speed_format {
                PayloadFormat::JsonV1 => ChannelKind::SpeedJsonV1,
                PayloadFormat::SparkplugB => ChannelKind::SparkplugB,
            };
            for t in a.speed_format.topics(t) {
                k.insert(t, kind);
            }
        }
    }
    k
}

/// The metadata and attachments written into every recording: the daemon
/// config, and each machine file with its SHA-256.
pub fn session_header(s: &Settings) -> SessionHeader {
    let mut md = BTreeMap::new();
    md.insert("config".to_string(), s.text.clone());
    md.insert("config_path".to_string(), s.path.display().to_string());
    md.insert(
        "rotortwin_version".to_string(),
        env!("CARGO_PKG_VERSION").to_string(),
    );
    md.insert("synthetic".to_string(), "false".to_string());
    let mut attachments = Vec::new();
    for a in &s.assets {
        md.insert(
            format!("machine_sha256.{}", a.name),
            a.machine.source_sha256.clone(),
        );
        md.insert(
            format!("machine_path.{}", a.name),
            a.machine.path.display().to_string(),
        );
        // The bytes the daemon loaded (and hashed), not the file as it is
        // now: it may have been edited since.
        attachments.push((
            format!("machine/{}.toml", a.name),
            "application/toml".to_string(),
            a.machine.source.clone(),
        ));
    }
    SessionHeader {
        metadata: BTreeMap::from([("rotortwin.session".to_string(), md)]),
        attachments,
    }
}

fn recorder_for(s: &Settings, out: &Path) -> anyhow::Result<Recorder> {
    Recorder::create(out, s.record.options.clone(), session_header(s), channel_kinds(s))
        .with_context(|| format!("cannot start the recording at {}", out.display()))
}

/// Writes window reports as JSON lines.
pub struct WindowSink(std::io::BufWriter<std::fs::File>);

impl WindowSink {
    pub fn create(p: &Path) -> anyhow::Result<Self> {
        let f = std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?;
        Ok(WindowSink(std::io::BufWriter::new(f)))
    }
    pub fn write(&mut self, r: &WindowReport) -> std::io::Result<()> {
        serde_json::to_writer(&mut self.0, r)?;
        self.0.write_all(b"\n")
    }
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()
    }
}

/// What the processor thread owns.
/// Where alarm transitions go: MQTT events and retained state, and the
/// state file that a restart reads back.
pub struct AlarmSink {
    pub publisher: Option<Publisher>,
    pub prefix: String,
    pub state_file: PathBuf,
}

impl AlarmSink {
    pub fn emit(&self, core: &mut Core, events: &[rotortwin_monitor::twin::AlarmEvent], now: i64) {
        if events.is_empty() {
            return;
        }
        let mut assets: Vec<usize> = Vec::new();
        for e in events {
            if let Some(p) = &self.publisher {
                let topic = format!("{}/{}/alarms/events", self.prefix, e.asset);
                if let Err(err) = p.try_publish(&topic, serde_json::to_vec(e).unwrap_or_default(), false) {
                    tracing::warn!(error = %err, "alarm event not published (queue full or disconnected)");
                }
            }
            if let Some(ai) = core.asset_index(&e.asset) {
                if !assets.contains(&ai) {
                    assets.push(ai);
                }
            }
        }
        for ai in assets {
            self.publish_state(core, ai, now);
        }
        self.persist(core);
    }

    pub fn publish_state(&self, core: &Core, ai: usize, now: i64) {
        let (Some(p), Some(state)) = (&self.publisher, core.alarm_state(ai, now)) else {
            return;
        };
        let asset = state["asset"].as_str().unwrap_or_default().to_string();
        let _ = p.try_publish(
            &format!("{}/{asset}/alarms", self.prefix),
            serde_json::to_vec(&state).unwrap_or_default(),
            true,
        );
    }

    pub fn persist(&self, core: &Core) {
        let snaps = core.snapshots();
        match serde_json::to_vec(&snaps) {
            Ok(b) => {
                if let Err(e) = super::twin::write_atomic(&self.state_file, &b) {
                    tracing::error!(error = %e, file = %self.state_file.display(), "cannot persist the alarm state");
                }
            }
            Err(e) => tracing::error!(error = %e, "cannot serialise the alarm state"),
        }
    }

    /// Reads back the persisted state (missing or unreadable: fresh state).
    pub fn restore(&self, core: &mut Core) {
        let Ok(bytes) = std::fs::read(&self.state_file) else {
            return;
        };
        match serde_json::from_slice::<Vec<(String, rotortwin_monitor::twin::Snapshot)>>(&bytes) {
            Ok(snaps) => {
                tracing::info!(file = %self.state_file.display(), assets = snaps.len(), "alarm state restored");
                core.restore(snaps);
            }
            Err(e) => {
                tracing::warn!(error = %e, file = %self.state_file.display(), "alarm state unreadable; starting fresh")
            }
        }
    }
}

struct Processor {
    sink: AlarmSink,
    core: Arc<Mutex<Core>>,
    recorder: Option<Recorder>,
    windows: Option<WindowSink>,
    busy_since_ns: Arc<AtomicI64>,
    summary: RunSummary,
}

impl Processor {
    fn on_event(&mut self, ev: SourceEvent) {
        let mut core = self.core.lock().unwrap_or_else(|p| p.into_inner());
        match ev {
            SourceEvent::Connected { session_present } => {
                tracing::info!(session_present, "connected to the MQTT broker");
                core.metrics.set("rotortwin_mqtt_connected", vec![], 1.0);
                core.metrics.inc("rotortwin_mqtt_connections_total", vec![], 1.0);
            }
            SourceEvent::Disconnected { error, retry_in_ms } => {
                tracing::warn!(%error, retry_in_ms, "MQTT connection lost; retrying");
                core.metrics.set("rotortwin_mqtt_connected", vec![], 0.0);
                core.metrics.inc("rotortwin_mqtt_disconnects_total", vec![], 1.0);
            }
            SourceEvent::Message {
                topic,
                payload,
                recv_ns,
            } => {
                self.busy_since_ns.store(now_ns(), Ordering::Relaxed);
                self.summary.messages += 1;
                if let Some(r) = &mut self.recorder {
                    let files = r.files.len();
                    match r.write(&topic, recv_ns.max(0) as u64, &payload) {
                        Ok(()) => {
                            core.metrics
                                .inc("rotortwin_recording_messages_total", vec![], 1.0);
                            core.metrics
                                .inc("rotortwin_recording_bytes_total", vec![], payload.len() as f64);
                            if r.files.len() > files {
                                tracing::info!(file = %r.files.last().map(|p| p.display().to_string()).unwrap_or_default(), "recording rotated");
                                core.metrics.inc("rotortwin_recording_files_total", vec![], 1.0);
                            }
                        }
                        Err(e) => {
                            tracing::error!(error = %e, "recording failed for a message");
                            core.metrics.inc(
                                "rotortwin_recording_errors_total",
                                labels!["reason" => e.reason()],
                                1.0,
                            );
                        }
                    }
                }
                let outs = core.handle(Incoming {
                    topic: &topic,
                    payload: &payload,
                    recv_ns,
                });
                let mut events = Vec::new();
                for o in outs {
                    match o {
                        Output::Window(r, _) => {
                            self.summary.windows += 1;
                            if let Some(w) = &mut self.windows {
                                if let Err(e) = w.write(&r) {
                                    tracing::error!(error = %e, "cannot write the window report");
                                }
                            }
                        }
                        Output::Twin(step) => {
                            self.summary.twin_windows += 1;
                            events.extend(step.events);
                        }
                        Output::Alarms(ev) => events.extend(ev),
                        Output::Speed { .. } => {}
                    }
                }
                self.sink.emit(&mut core, &events, recv_ns);
                drop(core);
                self.busy_since_ns.store(0, Ordering::Relaxed);
            }
        }
    }

    fn finish(mut self) -> RunSummary {
        if let Some(w) = &mut self.windows {
            let _ = w.flush();
        }
        if let Some(r) = self.recorder.take() {
            self.summary.recorded_messages = r.messages;
            match r.finish() {
                Ok(files) => self.summary.recorded_files = files,
                Err(e) => tracing::error!(error = %e, "cannot close the recording"),
            }
        }
        self.summary
    }
}

fn health_json(core: &Core, now: i64) -> Vec<(String, Vec<u8>)> {
    core.health(now)
        .into_iter()
        .map(|h| {
            let asset = h.asset.clone();
            (asset, serde_json::to_vec(&h).unwrap_or_default())
        })
        .collect()
}

/// The health tick: the twins' no-data checks, their alarm events (published
/// and persisted), then the retained health JSON. It takes the core's lock
/// (which the analysis thread holds for a whole window) and writes the state
/// file, so it runs on a blocking thread, not on the runtime's.
async fn publish_health(core: &Arc<Mutex<Core>>, publisher: &Publisher, prefix: &str, state_file: &Path) {
    let core = core.clone();
    let sink = AlarmSink {
        publisher: Some(publisher.clone()),
        prefix: prefix.to_string(),
        state_file: state_file.to_path_buf(),
    };
    let _ = tokio::task::spawn_blocking(move || {
        let mut c = core.lock().unwrap_or_else(|p| p.into_inner());
        let now = now_ns();
        // Time passing without data: the twins' no-data checks.
        let mut events = Vec::new();
        for o in c.tick(now) {
            if let Output::Alarms(ev) = o {
                events.extend(ev);
            }
        }
        sink.emit(&mut c, &events, now);
        let Some(publisher) = &sink.publisher else {
            return;
        };
        for (asset, body) in health_json(&c, now) {
            let outcome = match publisher.try_publish(&format!("{}/{asset}/health", sink.prefix), body, true)
            {
                Ok(()) => "ok",
                Err(e) => {
                    tracing::debug!(error = %e, "health not published");
                    "dropped"
                }
            };
            c.metrics.inc(
                "rotortwin_health_publishes_total",
                labels!["outcome" => outcome],
                1.0,
            );
        }
    })
    .await;
}

/// Waits for SIGTERM or SIGINT.
async fn shutdown_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = match signal(SignalKind::terminate()) {
        Ok(s) => s,
        Err(_) => return std::future::pending().await,
    };
    tokio::select! {
        _ = term.recv() => tracing::info!("SIGTERM received; shutting down"),
        _ = tokio::signal::ctrl_c() => tracing::info!("SIGINT received; shutting down"),
    }
}

/// Runs the daemon until a signal or the duration ends.
pub async fn run(s: Settings, opts: RunOptions) -> anyhow::Result<RunSummary> {
    let Some(mqtt_settings) = s.mqtt.clone() else {
        anyhow::bail!(
            "{} has no [mqtt] table; `run` needs a broker (add [mqtt] host = ..., or use `rotortwin replay` for recordings)",
            s.path.display()
        );
    };
    // The twins' model maps first (cached in the state directory; the first
    // start computes them, with a progress bar on a terminal).
    let maps = match &opts.progress {
        Some(p) => super::twin::maps(&s, p.as_ref())?,
        None => super::twin::maps(&s, &super::twin::Quiet)?,
    };
    let mut core0 = Core::with_twins(&s, maps);
    let state_file = s.state_dir.join("alarms.json");
    AlarmSink {
        publisher: None,
        prefix: s.topic_prefix.clone(),
        state_file: state_file.clone(),
    }
    .restore(&mut core0);
    let core = Arc::new(Mutex::new(core0));
    let topics = core.lock().map(|c| c.topics()).unwrap_or_default();
    {
        let mut c = core.lock().unwrap_or_else(|p| p.into_inner());
        c.metrics
            .set("rotortwin_start_time_seconds", vec![], now_ns() as f64 * 1e-9);
        c.metrics.set("rotortwin_mqtt_connected", vec![], 0.0);
    }

    let record_out = match (&opts.record_out, s.record.enabled) {
        (Some(p), _) => Some(p.clone()),
        (None, true) => {
            let dir = &s.record.dir;
            let stamp = now_ns() / 1_000_000_000;
            Some(dir.join(format!("rotortwin-{stamp}.mcap")))
        }
        (None, false) => None,
    };
    let recorder = match &record_out {
        Some(p) => {
            tracing::info!(file = %p.display(), "recording every received message");
            Some(recorder_for(&s, p)?)
        }
        None => None,
    };
    let windows = opts.windows_out.as_deref().map(WindowSink::create).transpose()?;

    // Metrics endpoint first: a bad address fails the start, not later.
    let (stop_tx, stop_rx) = watch::channel(false);
    let http = match s.metrics_listen {
        Some(addr) => {
            let l = super::http::bind(addr).await.with_context(|| {
                format!("cannot listen for metrics on {addr}; change metrics.listen or free the port")
            })?;
            let bound = l.local_addr()?;
            tracing::info!(address = %bound, "metrics at http://{bound}/metrics");
            let core2 = core.clone();
            let render = move || core2.lock().map(|c| c.metrics.render()).unwrap_or_default();
            let mut rx = stop_rx.clone();
            Some(tokio::spawn(super::http::serve(l, render, async move {
                let _ = rx.wait_for(|v| *v).await;
            })))
        }
        None => None,
    };

    let (tx, mut rx) = mpsc::channel::<SourceEvent>(s.queue_capacity);
    let will = Will {
        topic: format!("{}/_daemon/{}/online", s.topic_prefix, mqtt_settings.client_id),
        payload: b"false".to_vec(),
    };
    let online_topic = will.topic.clone();
    let (publisher, mqtt_task) = mqtt::spawn(mqtt_settings, topics.clone(), Some(will), tx, stop_rx.clone());
    tracing::info!(topics = ?topics, "subscribing");

    let busy = Arc::new(AtomicI64::new(0));
    let sink = AlarmSink {
        publisher: Some(publisher.clone()),
        prefix: s.topic_prefix.clone(),
        state_file,
    };
    {
        // Retained state right away: a restart shows the restored alarms.
        let c = core.lock().unwrap_or_else(|p| p.into_inner());
        for ai in 0..s.assets.len() {
            sink.publish_state(&c, ai, now_ns());
        }
    }
    let mut processor = Processor {
        sink,
        core: core.clone(),
        recorder,
        windows,
        busy_since_ns: busy.clone(),
        summary: RunSummary::default(),
    };
    let proc_thread = std::thread::Builder::new()
        .name("rotortwin-core".into())
        .spawn(move || {
            while let Some(ev) = rx.blocking_recv() {
                processor.on_event(ev);
            }
            processor.finish()
        })
        .context("cannot start the analysis thread")?;

    let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
    let _ = publisher.try_publish(&online_topic, b"true".to_vec(), true);
    let watchdog = sd_notify::watchdog_enabled();
    let mut wd_tick = tokio::time::interval(watchdog.map(|d| d / 2).unwrap_or(Duration::from_secs(3600)));
    let mut health_tick = tokio::time::interval(Duration::from_secs_f64(s.health_interval_s));
    let deadline = async {
        match opts.duration {
            Some(d) => tokio::time::sleep(d).await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(deadline);
    let signal = shutdown_signal();
    tokio::pin!(signal);
    loop {
        tokio::select! {
            _ = &mut signal => break,
            _ = &mut deadline => { tracing::info!("duration reached; shutting down"); break }
            _ = health_tick.tick() => publish_health(&core, &publisher, &s.topic_prefix, &s.state_dir.join("alarms.json")).await,
            _ = wd_tick.tick(), if watchdog.is_some() => {
                // Ping only while the analysis thread is not stuck on one message.
                let since = busy.load(Ordering::Relaxed);
                let limit = watchdog.map(|d| d.as_nanos() as i64 / 2).unwrap_or(i64::MAX);
                if since == 0 || now_ns() - since < limit {
                    let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
                } else {
                    tracing::error!("analysis thread stuck; withholding the watchdog ping");
                }
            }
        }
    }

    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    // Drain: wait (bounded) for the analysis thread to catch up.
    for _ in 0..100 {
        if busy.load(Ordering::Relaxed) == 0 {
            tokio::time::sleep(Duration::from_millis(20)).await;
            if busy.load(Ordering::Relaxed) == 0 {
                break;
            }
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    publish_health(
        &core,
        &publisher,
        &s.topic_prefix,
        &s.state_dir.join("alarms.json"),
    )
    .await;
    let _ = publisher.try_publish(&online_topic, b"false".to_vec(), true);
    let _ = tokio::time::timeout(Duration::from_secs(3), publisher.disconnect()).await;
    // Give the event loop a moment to send what is queued, then stop it.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let _ = stop_tx.send(true);
    let _ = tokio::time::timeout(Duration::from_secs(5), mqtt_task).await;
    drop(publisher);
    let summary = tokio::task::spawn_blocking(move || proc_thread.join())
        .await
        .context("analysis thread")?
        .map_err(|_| anyhow::anyhow!("the analysis thread panicked"))?;
    if let Some(h) = http {
        let _ = tokio::time::timeout(Duration::from_secs(2), h).await;
    }
    tracing::info!(
        messages = summary.messages,
        windows = summary.windows,
        recorded = summary.recorded_messages,
        "stopped"
    );
    Ok(summary)
}
