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
use super::core::{Action, Body, Core, Incoming, Input};
use super::events::{
    AcksSent, HealthPublished, MqttConnected, MqttDisconnected, RecordFailed, Recorded, ShellStarted,
};
use super::metrics::MetricsSnapshot;
use super::store::{Store, Stored};
use super::DaemonError;
use crate::clock::wall_now_ns;
use crate::ingest::mqtt::{self, Ack, Publisher, SourceEvent, Will};
use crate::ingest::{ChannelKind, Recorder, SessionHeader};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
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

fn recorder_for(
    s: &Settings,
    out: &Path,
    opts: crate::ingest::RecorderOptions,
) -> Result<Recorder, DaemonError> {
    Recorder::create(out, opts, session_header(s), channel_kinds(s)).map_err(|source| {
        DaemonError::Recording {
            path: out.to_path_buf(),
            source,
        }
    })
}

/// Writes window reports as JSON lines.
pub use super::sink::WindowSink;

/// What the analysis thread is handed, in order.
enum Work {
    Source(SourceEvent),
    /// The health interval.
    Health,
    /// The group commit's interval.
    Commit,
    /// Shutdown: the final health once what is queued before it is done;
    /// then the sender is answered.
    Drain(oneshot::Sender<()>),
}

/// The analysis thread: it owns the core and carries out its actions.
struct Shell {
    core: Core,
    publisher: Option<Publisher>,
    /// For the acknowledgements' async sends from this (non-runtime) thread.
    runtime: tokio::runtime::Handle,
    state_file: PathBuf,
    store: Store,
    windows: Option<WindowSink>,
    busy_since_ns: Arc<AtomicI64>,
    snapshot: MetricsSnapshot,
    /// Metrics changed since the last snapshot, and when that was taken.
    dirty: bool,
    snapshot_at: std::time::Instant,
    summary: RunSummary,
}

/// The longest the scrape's copy of the metrics lags a busy core.
const SNAPSHOT_EVERY: std::time::Duration = std::time::Duration::from_millis(250);

impl Shell {
    fn on_work(&mut self, w: Work) {
        match w {
            Work::Source(SourceEvent::Connected { session_present }) => {
                self.core.emit(MqttConnected { session_present })
            }
            Work::Source(SourceEvent::Disconnected { error, retry_in_ms }) => {
                // What was received stays stored; its acknowledgements belong
                // to the lost connection (the broker resends those messages).
                self.commit();
                let forgotten = self.store.forget_owed();
                self.core.emit(AcksSent {
                    sent: 0,
                    dropped: forgotten,
                });
                self.core.emit(MqttDisconnected {
                    error: &error,
                    retry_in_ms,
                })
            }
            Work::Source(SourceEvent::Message {
                topic,
                payload,
                recv_ns,
                retain,
                ack,
            }) => {
                self.busy_since_ns.store(wall_now_ns(), Ordering::Relaxed);
                self.summary.messages += 1;
                if self.core.records(&topic, retain) {
                    self.record(&topic, recv_ns, &payload);
                }
                let incoming = Incoming {
                    topic: &topic,
                    payload: &payload,
                    recv_ns,
                    retain,
                };
                let actions = self.core.handle(Input::Message(incoming), recv_ns);
                self.carry_out(actions);
                if let Some(a) = ack {
                    self.store.owe(a);
                    if self.store.due() {
                        self.commit();
                    }
                }
                self.busy_since_ns.store(0, Ordering::Relaxed);
            }
            Work::Health => self.health(),
            Work::Commit => self.commit(),
            Work::Drain(done) => {
                self.commit();
                self.health();
                let _ = done.send(());
            }
        }
        self.dirty = true;
    }

    /// The analysis thread's loop: the work in order until the queue
    /// closes, then the summary.
    fn serve(mut self, mut work_rx: mpsc::Receiver<Work>) -> RunSummary {
        while let Some(w) = work_rx.blocking_recv() {
            self.on_work(w);
            // The scrape's copy of the metrics: as soon as the queue is
            // empty, and while it is not, at most every SNAPSHOT_EVERY (a
            // copy of every series per message cost a whole core with 50
            // assets, docs/performance.md "Fleet").
            if work_rx.is_empty() || self.snapshot_at.elapsed() >= SNAPSHOT_EVERY {
                self.publish_snapshot();
            }
        }
        self.finish()
    }

    /// Publishes the scrape's copy of the metrics if they changed.
    fn publish_snapshot(&mut self) {
        if self.dirty {
            self.snapshot.publish(self.core.metrics());
            self.dirty = false;
        }
        self.snapshot_at = std::time::Instant::now();
    }

    /// The health interval: the twins' no-data checks and their alarm
    /// events, then the retained health JSON.
    fn health(&mut self) {
        let actions = self.core.handle(Input::Health, wall_now_ns());
        self.carry_out(actions);
    }

    fn record(&mut self, topic: &str, recv_ns: i64, payload: &[u8]) {
        match self.store.write(topic, recv_ns, payload) {
            Stored::Written { rotated_to } => self.core.emit(Recorded {
                bytes: payload.len(),
                rotated_to: rotated_to.as_deref(),
            }),
            Stored::Failed(e) => self.core.emit(RecordFailed {
                reason: e.reason(),
                error: &e,
            }),
            Stored::Nowhere => {}
        }
    }

    /// The group commit: the store made durable, then the acknowledgements
    /// it released, in receive order.
    fn commit(&mut self) {
        let (acks, err) = self.store.commit(wall_now_ns());
        if let Some(e) = err {
            self.core.emit(RecordFailed {
                reason: e.reason(),
                error: &e,
            });
        }
        if acks.is_empty() {
            return;
        }
        let (sent, dropped) = self.send_acks(&acks);
        self.core.emit(AcksSent { sent, dropped });
    }

    /// Hands the acknowledgements to the MQTT client, waiting for room in
    /// its queue (bounded: a client that takes none for a second is not
    /// connected, and the broker resends what is not acknowledged).
    fn send_acks(&self, acks: &[Ack]) -> (usize, usize) {
        let Some(p) = &self.publisher else {
            return (0, acks.len());
        };
        let mut sent = 0;
        for a in acks {
            // The timer is made inside the runtime's context.
            let r = self
                .runtime
                .block_on(async { tokio::time::timeout(Duration::from_secs(1), p.ack(*a)).await });
            match r {
                Ok(Ok(())) => sent += 1,
                _ => break,
            }
        }
        (sent, acks.len() - sent)
    }

    fn publish(&self, topic: &str, payload: Vec<u8>, retain: bool) -> Result<(), mqtt::PublishError> {
        match &self.publisher {
            Some(p) => p.try_publish(topic, payload, retain),
            None => Ok(()),
        }
    }

    /// Carries out the core's actions, in order.
    fn carry_out(&mut self, actions: Vec<Action>) {
        for a in actions {
            match a {
                Action::Window(r) => {
                    self.summary.windows += 1;
                    if let Some(w) = &mut self.windows {
                        if let Err(e) = w.write(&r) {
                            tracing::error!(error = %e, "cannot write the window report");
                        }
                    }
                }
                Action::Twin(_) => self.summary.twin_windows += 1,
                Action::AlarmTransition { topic, event } => {
                    let payload = serde_json::to_vec(&event).unwrap_or_default();
                    if let Err(err) = self.publish(&topic, payload, false) {
                        tracing::warn!(error = %err, "alarm event not published (queue full or disconnected)");
                    }
                }
                Action::Publish { topic, retain, body } => {
                    let r = self.publish(&topic, body.to_json(), retain);
                    if let Body::Health(_) = body {
                        self.core.emit(HealthPublished {
                            error: r.as_ref().err().map(|e| e as &dyn std::fmt::Display),
                        });
                    }
                }
                Action::PersistState(snaps) => super::state::save(&self.state_file, &snaps),
            }
        }
    }

    fn finish(mut self) -> RunSummary {
        self.commit();
        self.publish_snapshot();
        // The filters have moved since the last alarm transition saved them:
        // a restart carries on from here.
        let snaps = self.core.snapshots();
        if !snaps.is_empty() {
            super::state::save(&self.state_file, &snaps);
        }
        if let Some(w) = &mut self.windows {
            let _ = w.flush();
        }
        let (files, messages) = self.store.finish();
        self.summary.recorded_messages = messages;
        match files {
            Ok(files) => self.summary.recorded_files = files,
            Err(e) => tracing::error!(error = %e, "cannot close the recording"),
        }
        self.summary
    }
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
    core.emit(ShellStarted {
        start_time_s: wall_now_ns() as f64 * 1e-9,
    });
    Ok(core)
}

/// The store: the recording, when one is asked for (`--record` or
/// `record.enabled`), else the journal (unless `record.journal = false`).
fn start_store(s: &Settings, opts: &RunOptions) -> Result<Store, DaemonError> {
    let stamp = wall_now_ns() / 1_000_000_000;
    let record_out = match (&opts.record_out, s.record.enabled) {
        (Some(p), _) => Some(p.clone()),
        (None, true) => Some(s.record.dir.join(format!("rotortwin-{stamp}.mcap"))),
        (None, false) => None,
    };
    if let Some(p) = &record_out {
        tracing::info!(file = %p.display(), "recording every received message");
        return Ok(Store::new(Some(recorder_for(s, p, s.record.options.clone())?)));
    }
    let Some(dir) = &s.record.journal_dir else {
        tracing::info!("no recording and no journal: QoS 1 messages are acknowledged once analysed");
        return Ok(Store::new(None));
    };
    let p = dir.join(format!("journal-{stamp}.mcap"));
    // A journal from an earlier run is kept (it may hold the last messages
    // before a crash) but only the newest files: older ones go.
    prune_journal(dir);
    tracing::info!(file = %p.display(), "journaling received messages (recording is off)");
    Ok(Store::new(Some(recorder_for(s, &p, s.record.journal_options())?)))
}

/// Deletes all but the newest journal files of earlier runs.
fn prune_journal(dir: &Path) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    let mut files: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    // journal-<stamp>[-NNN].mcap: the name order is the time order.
    files.sort();
    let keep = crate::ingest::recording_config::JOURNAL_FILES;
    for old in files.iter().rev().skip(keep) {
        let _ = std::fs::remove_file(old);
    }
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
    let snapshot = snapshot.clone();
    let render = move || snapshot.render();
    let mut rx = stop.clone();
    Ok(Some(tokio::spawn(super::http::serve(l, render, async move {
        let _ = rx.wait_for(|v| *v).await;
    }))))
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
                if since == 0 || wall_now_ns() - since < limit {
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
    let Some(mqtt_settings) = s.mqtt.clone() else {
        return Err(DaemonError::NoBroker { path: s.path.clone() });
    };
    let mut core = start_core(&s, &opts)?;
    let topics = core.topics();
    let store = start_store(&s, &opts)?;
    let windows = opts.windows_out.as_deref().map(WindowSink::create).transpose()?;
    let snapshot = MetricsSnapshot::default();
    snapshot.publish(core.metrics());
    let (stop_tx, stop_rx) = watch::channel(false);
    let http = start_http(&s, &snapshot, &stop_rx).await?;

    let (src_tx, src_rx) = mpsc::channel::<SourceEvent>(s.queue_capacity);
    let (work_tx, work_rx) = mpsc::channel::<Work>(64);
    let will = Will {
        topic: format!("{}/_daemon/{}/online", s.topic_prefix, mqtt_settings.client_id),
        payload: b"false".to_vec(),
    };
    let online_topic = will.topic.clone();
    let (publisher, mqtt_task) =
        mqtt::spawn(mqtt_settings, topics.clone(), Some(will), src_tx, stop_rx.clone());
    tracing::info!(topics = ?topics, "subscribing");
    let (intake_tx, intake_rx) = watch::channel(false);
    let (drained_tx, drained_rx) = oneshot::channel();
    let forwarder = forward(src_rx, work_tx.clone(), intake_rx, drained_tx);

    let busy = Arc::new(AtomicI64::new(0));
    // Retained state right away: a restart shows the restored alarms.
    let start = core.handle(Input::Start, wall_now_ns());
    let mut shell = Shell {
        core,
        publisher: Some(publisher.clone()),
        runtime: tokio::runtime::Handle::current(),
        state_file: s.state_dir.join("alarms.json"),
        store,
        windows,
        busy_since_ns: busy.clone(),
        snapshot,
        dirty: false,
        snapshot_at: std::time::Instant::now(),
        summary: RunSummary::default(),
    };
    shell.carry_out(start);
    let analysis = std::thread::Builder::new()
        .name("rotortwin-core".into())
        .spawn(move || shell.serve(work_rx))
        .map_err(DaemonError::Thread)?;

    let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
    let _ = publisher.try_publish(&online_topic, b"true".to_vec(), true);
    event_loop(&s, &work_tx, &busy, opts.duration).await;

    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    // Every message already received is analysed, stored and acknowledged
    // before the final health and the disconnect.
    let _ = intake_tx.send(true);
    let _ = tokio::time::timeout(Duration::from_secs(10), drained_rx).await;
    drain(work_tx).await;
    let _ = publisher.try_publish(&online_topic, b"false".to_vec(), true);
    let _ = tokio::time::timeout(Duration::from_secs(3), publisher.disconnect()).await;
    // Give the event loop a moment to send what is queued, then stop it.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let _ = stop_tx.send(true);
    let _ = tokio::time::timeout(Duration::from_secs(5), mqtt_task).await;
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
