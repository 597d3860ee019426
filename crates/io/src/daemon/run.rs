//! The daemon's event loop: a thin shuttle between the network and the core.
//!
//! ```text
//!  MQTT task ──SourceEvent──▶ forwarder ──Work──▶ analysis thread (owns the Core)
//!      ▲                                   ▲        │ handle(input, now) -> actions
//!      │ try_publish                       │        ▼
//!      └──────────── actions: publish ─────┼─── recorder (MCAP), windows sink, state file
//!  health tick ──Work::Health──────────────┘        │ metrics snapshot after each input
//!                                                   ▼
//!                                   /metrics HTTP task (reads the snapshot, never the core)
//! ```
//!
//! The analysis thread owns the core: no lock is shared with the I/O tasks.
//! A QoS 1 message is acknowledged only after it is analysed and durably
//! stored ([`super::store`]).
//! Shutdown (SIGTERM, SIGINT or `--duration-s`): notify STOPPING, stop
//! taking messages, let the analysis thread work through every one already
//! received, commit, acknowledge and publish the final health, disconnect,
//! then close the recording.

use super::config::Settings;
use super::core::{Core, Input};
use super::events::ShellStarted;
use super::metrics::MetricsSnapshot;
use super::shell::{start_store, Shell, Work};
use super::DaemonError;
use crate::clock::wall_now_ns;
use crate::ingest::mqtt::{self, SourceEvent, Will};
use crate::ingest::{ChannelKind, SessionHeader};
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc, oneshot, watch};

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

/// A retained presence message: online on every connection, offline at a
/// clean stop and, for the last of them, as the connection's will.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Presence {
    pub topic: String,
    pub online: Vec<u8>,
    pub offline: Vec<u8>,
}

impl Presence {
    /// `<prefix>/_daemon/<client_id>/online`; with a Sparkplug host id, then
    /// its STATE (Sparkplug 3.0, section 7.1), which takes the will: a
    /// connection has one, and Sparkplug edge nodes rely on it.
    pub(super) fn of(prefix: &str, m: &mqtt::MqttSettings, now_ns: i64) -> Vec<Presence> {
        let mut p = vec![Presence {
            topic: format!("{prefix}/_daemon/{}/online", m.client_id),
            online: b"true".to_vec(),
            offline: b"false".to_vec(),
        }];
        if let Some(id) = &m.sparkplug_host_id {
            let ms = (now_ns.max(0) / 1_000_000) as u64;
            use rotortwin_codec::sparkplug::host::state_payload;
            p.push(Presence {
                topic: format!("spBv1.0/STATE/{id}"),
                online: state_payload(true, ms),
                offline: state_payload(false, ms),
            });
        }
        p
    }

    /// Publishes each online (or offline) message, retained.
    pub(super) fn announce(all: &[Presence], publisher: &mqtt::Publisher, online: bool) {
        for p in all {
            let body = if online { &p.online } else { &p.offline };
            let _ = publisher.try_publish(&p.topic, body.clone(), true);
        }
    }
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
    // The text as written, less its secrets: a recording is shared.
    md.insert(
        "config".to_string(),
        crate::ingest::mqtt::config::redacted(&s.text),
    );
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

/// Writes window reports as JSON lines.
pub use super::sink::WindowSink;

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

/// The core with its twins, its state restored from the state directory.
fn start_core(s: &Settings, opts: &RunOptions) -> Result<Core, DaemonError> {
    // The twins' model maps first (cached in the state directory; the first
    // start computes them, with progress reported to the caller).
    let quiet = super::twin::Quiet;
    let inner: &dyn super::twin::Progress = opts.progress.as_deref().unwrap_or(&quiet);
    let mut core = super::twin::core_with_twins(s, &super::notify::StartProgress::new(inner))?;
    if let Some(snaps) = super::state::load(&s.state_dir.join("alarms.json")) {
        core.restore(snaps);
    }
    core.resume(&super::state::load_sequences(&s.state_dir.join("sequences.json")));
    core.emit(ShellStarted {
        start_time_s: wall_now_ns() as f64 * 1e-9,
    });
    Ok(core)
}

/// The metrics endpoint (first: a bad address fails the start, not later).
async fn start_http(
    s: &Settings,
    snapshot: &MetricsSnapshot,
    stop: &watch::Receiver<bool>,
) -> Result<Option<tokio::task::JoinHandle<()>>, DaemonError> {
    let Some(addr) = s.metrics_listen else {
        return Ok(None);
    };
    let listen = |source| DaemonError::Listen { addr, source };
    let l = super::http::bind(addr).await.map_err(listen)?;
    let bound = l.local_addr().map_err(listen)?;
    tracing::info!(address = %bound, "metrics at http://{bound}/metrics");
    let limits = super::http::Limits {
        // The analysis thread publishes at least every health interval.
        stale_after: Duration::from_secs_f64((3.0 * s.health_interval_s).max(30.0)),
        ..Default::default()
    };
    let mut rx = stop.clone();
    Ok(Some(tokio::spawn(super::http::serve(
        l,
        snapshot.clone(),
        limits,
        async move {
            let _ = rx.wait_for(|v| *v).await;
        },
    ))))
}

/// Moves the source's events into the analysis thread's queue until intake
/// stops (shutdown). Then it hands over everything already received, says
/// so on `drained`, and from there on discards what still arrives: those
/// messages are not acknowledged, so the broker keeps them for the session,
/// while the source goes on polling to publish and disconnect.
fn forward(
    mut rx: mpsc::Receiver<SourceEvent>,
    tx: mpsc::Sender<Work>,
    mut intake_stop: watch::Receiver<bool>,
    drained: oneshot::Sender<()>,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        loop {
            tokio::select! {
                biased;
                r = intake_stop.changed() => {
                    if r.is_err() || *intake_stop.borrow() {
                        break;
                    }
                }
                ev = rx.recv() => {
                    let sent = match ev {
                        Some(ev) => tx.send(Work::Source(ev)).await.is_ok(),
                        None => false,
                    };
                    if !sent {
                        let _ = drained.send(());
                        return;
                    }
                }
            }
        }
        while let Ok(ev) = rx.try_recv() {
            if tx.send(Work::Source(ev)).await.is_err() {
                break;
            }
        }
        let _ = drained.send(());
        let mut discarded = 0u64;
        while let Some(ev) = rx.recv().await {
            discarded += u64::from(matches!(ev, SourceEvent::Message { .. }));
        }
        if discarded > 0 {
            tracing::info!(
                discarded,
                "messages after the intake stopped left to the broker's session"
            );
        }
    })
}

/// Until a signal or the deadline: health ticks into the queue, and the
/// watchdog pinged while the analysis thread is not stuck on one message.
async fn event_loop(s: &Settings, work: &mpsc::Sender<Work>, busy: &AtomicI64, duration: Option<Duration>) {
    let watchdog = sd_notify::watchdog_enabled();
    let mut wd_tick = tokio::time::interval(watchdog.map(|d| d / 2).unwrap_or(Duration::from_secs(3600)));
    let mut health_tick = tokio::time::interval(Duration::from_secs_f64(s.health_interval_s));
    let mut commit_tick = tokio::time::interval(super::store::COMMIT_EVERY);
    commit_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let deadline = async {
        match duration {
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
            _ = commit_tick.tick() => {
                // A full queue has a commit coming: each due message asks.
                let _ = work.try_send(Work::Commit);
            }
            _ = health_tick.tick() => {
                if work.try_send(Work::Health).is_err() {
                    tracing::debug!("analysis queue full; health tick skipped");
                }
            }
            _ = wd_tick.tick(), if watchdog.is_some() => {
                let since = busy.load(Ordering::Relaxed);
                let limit = watchdog.map(|d| d.as_nanos() as i64 / 2).unwrap_or(i64::MAX);
                if since == 0 || crate::clock::mono_now_ns() - since < limit {
                    let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
                } else {
                    tracing::error!("analysis thread stuck; withholding the watchdog ping");
                }
            }
        }
    }
}

/// Lets the analysis thread work through what is queued and publish the
/// final health (bounded), then closes its queue.
async fn drain(work: mpsc::Sender<Work>) {
    let (done_tx, done_rx) = oneshot::channel();
    if tokio::time::timeout(Duration::from_secs(5), work.send(Work::Drain(done_tx)))
        .await
        .is_ok_and(|r| r.is_ok())
    {
        let _ = tokio::time::timeout(Duration::from_secs(10), done_rx).await;
    }
}

/// Runs the daemon until a signal or the duration ends.
pub async fn run(s: Settings, opts: RunOptions) -> Result<RunSummary, DaemonError> {
    let Some(mut mqtt_settings) = s.mqtt.clone() else {
        return Err(DaemonError::NoBroker { path: s.path.clone() });
    };
    super::faults::exit_on_panic();
    let mut core = start_core(&s, &opts)?;
    let topics = core.topics();
    let store = start_store(&s, &opts)?;
    let windows = opts.windows_out.as_deref().map(WindowSink::create).transpose()?;
    let snapshot = MetricsSnapshot::default();
    snapshot.publish(core.metrics());
    let (stop_tx, stop_rx) = watch::channel(false);
    let http = start_http(&s, &snapshot, &stop_rx).await?;

    let (src_tx, src_rx) = mpsc::channel::<SourceEvent>(s.queue_capacity);
    mqtt_settings.queue_bytes = s.queue_bytes;
    mqtt_settings.receive_maximum = s.queue_capacity.min(u16::MAX as usize) as u16;
    let (work_tx, work_rx) = mpsc::channel::<Work>(64);
    let presence = Presence::of(&s.topic_prefix, &mqtt_settings, wall_now_ns());
    let will = presence.last().map(|p| Will {
        topic: p.topic.clone(),
        payload: p.offline.clone(),
    });
    let (publisher, mqtt_task) = mqtt::spawn(mqtt_settings, topics.clone(), will, src_tx, stop_rx.clone());
    tracing::info!(topics = ?topics, "subscribing");
    let (intake_tx, intake_rx) = watch::channel(false);
    let (drained_tx, drained_rx) = oneshot::channel();
    let forwarder = forward(src_rx, work_tx.clone(), intake_rx, drained_tx);

    let busy = Arc::new(AtomicI64::new(0));
    // Retained state right away: a restart shows the restored alarms.
    let start = core.handle(Input::Start, wall_now_ns());
    let mut shell = Shell::new(
        core,
        publisher.clone(),
        store,
        windows,
        busy.clone(),
        snapshot,
        s.state_dir.join("alarms.json"),
    )
    .with_presence(presence.clone());
    shell.carry_out(start);
    let analysis = std::thread::Builder::new()
        .name("rotortwin-core".into())
        .spawn(move || shell.serve(work_rx))
        .map_err(DaemonError::Thread)?;

    let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
    Presence::announce(&presence, &publisher, true);
    event_loop(&s, &work_tx, &busy, opts.duration).await;

    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    // Every message already received is analysed, stored and acknowledged
    // before the final health and the disconnect.
    let _ = intake_tx.send(true);
    let _ = tokio::time::timeout(Duration::from_secs(10), drained_rx).await;
    drain(work_tx).await;
    Presence::announce(&presence, &publisher, false);
    // The final health among what the client still holds: a fixed pause
    // here lost it under load (a clean-clone CI run of 2026-12-18).
    mqtt::close(&publisher, mqtt_task, &stop_tx).await;
    let _ = stop_tx.send(true);
    drop(publisher);
    let _ = tokio::time::timeout(Duration::from_secs(5), forwarder).await;
    let summary = tokio::task::spawn_blocking(move || analysis.join())
        .await
        .map_err(|_| DaemonError::Panicked)?
        .map_err(|_| DaemonError::Panicked)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_should_carry_the_config_without_its_inline_password() {
        let text = r#"
[mqtt]
username = "line-1"
password = "hunter2"

[[asset]]
name = "mill-1"
machine = "szlh420.toml"
[asset.speed]
topic = "plant/mill-1/speed"
[[asset.sensor]]
id = "A302-0017"
topic = "bs951/A302-0017/accel"
node = 2
axes = { x = "+x", y = "-y" }
"#;
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/x.toml");
        let s = crate::daemon::config::from_text(text, &path).unwrap();
        let h = session_header(&s);
        let all: Vec<&String> = h.metadata.values().flat_map(|m| m.values()).collect();
        assert!(all.iter().all(|v| !v.contains("hunter2")), "{all:?}");
        let config = h.metadata.values().find_map(|m| m.get("config")).unwrap();
        assert!(
            config.contains("username = \"line-1\"") && config.contains("<redacted>"),
            "{config}"
        );
    }
}
