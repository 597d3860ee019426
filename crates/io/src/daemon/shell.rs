//! The analysis thread: it owns the core, and carries out what the core
//! returns (publish, record, acknowledge, persist), in order. Nothing here
//! is async; the tasks in [`super::run`] feed it through one queue.

use super::core::{Action, Body, Core, Incoming, Input};
use super::events::{AcksSent, HealthPublished, MqttConnected, MqttDisconnected, RecordFailed, Recorded};
use super::metrics::MetricsSnapshot;
use super::run::{channel_kinds, session_header, RunOptions, RunSummary, WindowSink};
use super::store::{Store, Stored};
use super::{DaemonError, Settings};
use crate::clock::wall_now_ns;
use crate::ingest::mqtt::{Ack, Publisher, SourceEvent};
use crate::ingest::Recorder;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc, oneshot};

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

/// What the analysis thread is handed, in order.
pub(super) enum Work {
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
pub(super) struct Shell {
    core: Core,
    publisher: Publisher,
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
    inject: super::faults::Injected,
    outbox: super::outbox::Outbox,
    /// Alarm events are waiting for the MQTT client (said once).
    backlog: bool,
    /// The MQTT connection is up: alarm events are handed over only then
    /// (a client reconnecting without its session drops what it holds).
    connected: bool,
    /// Published (retained) on every connection: a will the broker sent
    /// while the connection was down is put right.
    presence: Vec<super::run::Presence>,
    /// Steps of the wall clock, and the receipts put on it.
    clock: crate::clock::StepDetector,
}

/// The longest the scrape's copy of the metrics lags a busy core.
const SNAPSHOT_EVERY: std::time::Duration = std::time::Duration::from_millis(250);

impl Shell {
    pub(super) fn new(
        core: Core,
        publisher: Publisher,
        store: Store,
        windows: Option<WindowSink>,
        busy_since_ns: Arc<AtomicI64>,
        snapshot: MetricsSnapshot,
        state_file: PathBuf,
    ) -> Shell {
        Shell {
            core,
            publisher,
            runtime: tokio::runtime::Handle::current(),
            store,
            windows,
            busy_since_ns,
            snapshot,
            dirty: false,
            snapshot_at: std::time::Instant::now(),
            summary: RunSummary::default(),
            inject: super::faults::Injected::from_env(),
            outbox: super::outbox::Outbox::open(&state_file.with_file_name("events.jsonl")),
            backlog: false,
            connected: false,
            state_file,
            presence: Vec::new(),
            clock: Default::default(),
        }
    }

    pub(super) fn with_presence(mut self, presence: Vec<super::run::Presence>) -> Self {
        self.presence = presence;
        self
    }

    /// Reads the wall clock (plus an injected step, in the fault campaign)
    /// against the monotonic one; a step is handed to the core, and
    /// recorded, before anything timed on the new clock.
    fn read_clock(&mut self) -> i64 {
        let wall = wall_now_ns().saturating_add(self.inject.clock_offset_ns(self.summary.messages));
        if let Some(delta_ns) = self.clock.observe(wall, std::time::Instant::now()) {
            let actions = self.core.handle(Input::ClockStep { delta_ns }, wall);
            let marker = serde_json::json!({ "delta_ns": delta_ns }).to_string();
            self.record(super::core::CLOCK_STEP_TOPIC, wall, marker.as_bytes());
            self.carry_out(actions);
        }
        wall
    }

    fn on_work(&mut self, w: Work) {
        let now_ns = self.read_clock();
        match w {
            Work::Source(SourceEvent::Connected { session_present }) => {
                self.core.emit(MqttConnected { session_present });
                super::run::Presence::announce(&self.presence, &self.publisher, true);
                self.connected = true;
                if !session_present {
                    self.outbox.session_lost();
                }
                self.flush_outbox();
            }
            Work::Source(SourceEvent::Disconnected { error, retry_in_ms }) => {
                // What was received stays stored; its acknowledgements belong
                // to the lost connection (the broker resends those messages).
                let forgotten = self.store.forget_owed();
                self.connected = false;
                self.commit();
                self.core.emit(AcksSent {
                    sent: 0,
                    dropped: forgotten,
                    deferred: 0,
                });
                self.core.emit(MqttDisconnected {
                    error: &error,
                    retry_in_ms,
                })
            }
            Work::Source(SourceEvent::Message {
                topic,
                payload,
                recv_at,
                retain,
                ack,
                // Given back to the source's budget at the end of this arm.
                budget: _held,
            }) => {
                self.summary.messages += 1;
                self.inject.at_message(self.summary.messages);
                let recv_ns = self.clock.wall_of(recv_at).unwrap_or(now_ns);
                let incoming = Incoming {
                    topic: &topic,
                    payload: &payload,
                    recv_ns,
                    retain,
                };
                let actions = self.core.handle(Input::Message(incoming), recv_ns);
                // Recorded once handled: a command the core refused is not
                // (a replay applies what the live run took). Before its
                // acknowledgement either way.
                if self.core.records(&topic) {
                    self.record(&topic, recv_ns, &payload);
                } else if let Some(reason) = self.core.refused_command(&topic) {
                    let verdict = serde_json::json!({
                        "topic": topic,
                        "reason": reason,
                        "bytes": payload.len(),
                    });
                    let verdict = verdict.to_string();
                    self.record(super::core::COMMAND_REFUSED_TOPIC, recv_ns, verdict.as_bytes());
                }
                self.carry_out(actions);
                if let Some(a) = ack {
                    self.store.owe(a);
                    if self.store.due() {
                        self.commit();
                    }
                }
            }
            Work::Health => self.health(now_ns),
            Work::Commit => self.commit(),
            Work::Drain(done) => {
                self.commit();
                self.health(now_ns);
                let _ = done.send(());
            }
        }
        self.dirty = true;
    }

    /// The analysis thread's loop: the work in order until the queue
    /// closes, then the summary.
    pub(super) fn serve(mut self, mut work_rx: mpsc::Receiver<Work>) -> RunSummary {
        while let Some(w) = work_rx.blocking_recv() {
            // The watchdog is withheld while one piece of work takes too
            // long: an analysis, a commit's sync, an acknowledgement.
            self.busy_since_ns
                .store(crate::clock::mono_now_ns(), Ordering::Relaxed);
            self.on_work(w);
            self.busy_since_ns.store(0, Ordering::Relaxed);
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
    fn health(&mut self, now_ns: i64) {
        let actions = self.core.handle(Input::Health, now_ns);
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
        self.outbox.sync();
        self.flush_outbox();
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
        // Before the acknowledgements: a block the broker will not resend
        // is never counted missing after a restart.
        super::state::save_sequences(&self.sequences_file(), &self.core.resume_points());
        let (sent, deferred) = self.send_acks(acks);
        self.core.emit(AcksSent {
            sent,
            dropped: 0,
            deferred,
        });
    }

    /// Where the sensors' sequence numbers are saved, beside the alarms.
    fn sequences_file(&self) -> PathBuf {
        self.state_file.with_file_name("sequences.json")
    }

    /// Hands the acknowledgements to the MQTT client, in order, waiting
    /// briefly for room in its queue; what it does not take goes back to
    /// the store for the next commit (never dropped while connected: the
    /// client's queue drains once the polling task, perhaps waiting for
    /// room in the analysis queue, gets to it). Returns (sent, deferred).
    fn send_acks(&mut self, acks: Vec<Ack>) -> (usize, usize) {
        let p = &self.publisher;
        let mut sent = 0;
        for a in &acks {
            // The timer is made inside the runtime's context.
            let r = self
                .runtime
                .block_on(async { tokio::time::timeout(Duration::from_millis(20), p.ack(*a)).await });
            match r {
                Ok(Ok(())) => sent += 1,
                _ => break,
            }
        }
        let rest = acks[sent..].to_vec();
        let deferred = rest.len();
        self.store.give_back(rest);
        (sent, deferred)
    }

    /// Hands the waiting alarm events to the MQTT client, in order; what it
    /// does not take waits for the next commit.
    fn flush_outbox(&mut self) {
        let p = &self.publisher;
        let sent = if self.connected {
            self.outbox.flush(|t, b| p.try_publish(t, b, false))
        } else {
            0
        };
        self.core.emit(super::events::EventsDelivered {
            tally: self.outbox.take_tally(),
            unconfirmed: self.outbox.unconfirmed(),
        });
        match (self.backlog, self.outbox.pending()) {
            (false, 0) | (true, 1..) => {}
            (false, n) => {
                self.backlog = true;
                tracing::warn!(
                    waiting = n,
                    "alarm events wait for the MQTT client (queue full or disconnected)"
                );
            }
            (true, 0) => {
                self.backlog = false;
                tracing::info!(sent, "the waiting alarm events are handed to the MQTT client");
            }
        }
    }

    /// Carries out the core's actions, in order.
    pub(super) fn carry_out(&mut self, actions: Vec<Action>) {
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
                    self.outbox.push(&topic, &event);
                    self.flush_outbox();
                }
                Action::Publish { topic, retain, body } => {
                    let r = self.publisher.try_publish(&topic, body.to_json(), retain);
                    if let Body::Health(_) = body {
                        self.core.emit(HealthPublished {
                            error: r.as_ref().err().map(|e| e as &dyn std::fmt::Display),
                        });
                    }
                }
                Action::PersistState(snaps) => super::state::save(&self.state_file, &snaps),
                Action::EventEchoed { seq, payload } => {
                    self.outbox.confirm(seq, &payload);
                }
                Action::HostStateOffline if self.connected => {
                    super::run::Presence::announce(&self.presence, &self.publisher, true);
                }
                Action::HostStateOffline => {}
                Action::Sparkplug { topic, payload } => {
                    if let Err(e) = self.publisher.try_publish_at(&topic, payload, false, false) {
                        tracing::warn!(error = %e, "Sparkplug rebirth request not sent; the next gap asks again");
                    }
                }
            }
        }
    }

    fn finish(mut self) -> RunSummary {
        self.commit();
        if self.outbox.pending() > 0 {
            tracing::warn!(
                waiting = self.outbox.pending(),
                "alarm events not handed to the MQTT client before the stop; they are in events.jsonl"
            );
        }
        self.publish_snapshot();
        // The filters have moved since the last alarm transition saved them:
        // a restart carries on from here.
        let snaps = self.core.snapshots();
        if !snaps.is_empty() {
            super::state::save(&self.state_file, &snaps);
        }
        let points = self.core.resume_points();
        if !points.is_empty() {
            super::state::save_sequences(&self.sequences_file(), &points);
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

/// The store: the recording, when one is asked for (`--record` or
/// `record.enabled`), else the journal (unless `record.journal = false`).
pub(super) fn start_store(s: &Settings, opts: &RunOptions) -> Result<Store, DaemonError> {
    let stamp = wall_now_ns() / 1_000_000_000;
    let record_out = match (&opts.record_out, s.record.enabled) {
        (Some(p), _) => Some(p.clone()),
        (None, true) => Some(s.record.dir.join(format!("rotortwin-{stamp}.mcap"))),
        (None, false) => None,
    };
    if let Some(p) = &record_out {
        tracing::info!(file = %p.display(), "recording every received message");
        return Ok(Store::new(
            Some(recorder_for(s, p, s.record.options.clone())?),
            s.record.commit_at_messages,
        ));
    }
    let Some(dir) = &s.record.journal_dir else {
        tracing::info!("no recording and no journal: QoS 1 messages are acknowledged once analysed");
        return Ok(Store::new(None, s.record.commit_at_messages));
    };
    let p = dir.join(format!("journal-{stamp}.mcap"));
    // A journal from an earlier run is kept (it may hold the last messages
    // before a crash) but only the newest files: older ones go.
    prune_journal(dir);
    tracing::info!(file = %p.display(), "journaling received messages (recording is off)");
    Ok(Store::new(
        Some(recorder_for(s, &p, s.record.journal_options())?),
        s.record.commit_at_messages,
    ))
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
