//! Internal events, after Vector's `internal_events`: each thing worth
//! telling an operator is one type whose [`InternalEvent::emit`] writes its
//! log line and updates its metrics together, so the two cannot drift apart.
//! The core and the shell emit them into the core's [`Metrics`].

use super::core::WindowReport;
use super::metrics::{Counter, Gauge, Labels, Metrics};
use crate::labels;
use rotortwin_monitor::twin::{AlarmEvent, AssetTwin, TwinStep};
use std::fmt::Display;

mod host;
pub use host::{ClockStepped, EventsDelivered, RebirthRequested, SparkplugDevice};

/// A thing that happened: its log line and its metrics.
pub trait InternalEvent {
    fn emit(self, m: &mut Metrics);
}

fn asset_node(asset: &str, node: usize) -> Labels {
    labels!["asset" => asset, "node" => node]
}

/// The daemon started (`version` is the crate version).
pub struct Started {
    pub version: &'static str,
}

impl InternalEvent for Started {
    fn emit(self, m: &mut Metrics) {
        m.set(Gauge::BuildInfo, labels!["version" => self.version], 1.0);
    }
}

/// What became of one received message (`rotortwin_ingest_messages_total`).
pub struct MessageOutcome {
    /// accepted, decode_error, unknown_topic, sensor_mismatch or control.
    pub outcome: &'static str,
}

impl InternalEvent for MessageOutcome {
    fn emit(self, m: &mut Metrics) {
        m.inc(
            Counter::IngestMessagesTotal,
            labels!["outcome" => self.outcome],
            1.0,
        );
    }
}

/// What a rejected payload was meant to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PayloadKind {
    Sensor,
    Speed,
    Command,
}

/// A payload that was not decoded: counted by reason, logged, skipped.
pub struct PayloadRejected<'a> {
    pub asset: &'a str,
    pub topic: &'a str,
    pub kind: PayloadKind,
    pub reason: &'static str,
    /// The decoder's error, when there is one.
    pub error: Option<&'a dyn Display>,
}

impl InternalEvent for PayloadRejected<'_> {
    fn emit(self, m: &mut Metrics) {
        let error = self.error.map(|e| e.to_string()).unwrap_or_default();
        match self.kind {
            PayloadKind::Command => {
                tracing::warn!(topic = self.topic, error = %error, "alarm command rejected");
            }
            PayloadKind::Speed if self.error.is_some() => {
                tracing::debug!(asset = %self.asset, topic = self.topic, error = %error, "speed payload rejected");
            }
            PayloadKind::Sensor if self.error.is_some() => {
                tracing::debug!(asset = %self.asset, topic = self.topic, error = %error, "payload rejected");
            }
            _ => {}
        }
        if self.kind != PayloadKind::Command {
            MessageOutcome {
                outcome: "decode_error",
            }
            .emit(m);
        }
        m.inc(
            Counter::DecodeErrorsTotal,
            labels!["asset" => self.asset, "reason" => self.reason],
            1.0,
        );
    }
}

/// A speed reading was taken.
pub struct SpeedAccepted<'a> {
    pub asset: &'a str,
    pub speed_rpm: f64,
}

impl InternalEvent for SpeedAccepted<'_> {
    fn emit(self, m: &mut Metrics) {
        MessageOutcome { outcome: "accepted" }.emit(m);
        m.inc(Counter::SpeedReadingsTotal, labels!["asset" => self.asset], 1.0);
        m.set(
            Gauge::ShaftSpeedHertz,
            labels!["asset" => self.asset],
            self.speed_rpm / 60.0,
        );
    }
}

/// A block's message was accepted for a sensor's pipeline.
pub struct BlockReceived<'a> {
    pub asset: &'a str,
    pub node: usize,
    /// Receive time minus the time of the block's last sample [s].
    pub lag_s: f64,
}

impl InternalEvent for BlockReceived<'_> {
    fn emit(self, m: &mut Metrics) {
        MessageOutcome { outcome: "accepted" }.emit(m);
        m.set(
            Gauge::IngestLagSeconds,
            asset_node(self.asset, self.node),
            self.lag_s,
        );
    }
}

/// What the per-sensor pipeline made of a block.
pub enum BlockEvent {
    /// Taken into the stream with this many samples per axis.
    Accepted {
        samples: usize,
    },
    Duplicate,
    Reordered,
    /// Blocks that never arrived.
    Lost {
        missing: u64,
    },
    /// A time jump or sample-rate change restarted the window.
    Discontinuity {
        seq: u64,
        jump_ns: i64,
    },
}

/// A pipeline event of one sensor.
pub struct Block<'a> {
    pub asset: &'a str,
    pub node: usize,
    pub event: BlockEvent,
}

impl InternalEvent for Block<'_> {
    fn emit(self, m: &mut Metrics) {
        let l = asset_node(self.asset, self.node);
        let outcome = |mut l: Labels, o: &str| {
            l.push(("outcome", o.to_string()));
            l
        };
        match self.event {
            BlockEvent::Accepted { samples } => {
                m.inc(Counter::IngestBlocksTotal, outcome(l.clone(), "accepted"), 1.0);
                m.inc(Counter::IngestSamplesTotal, l, samples as f64);
            }
            BlockEvent::Duplicate => m.inc(Counter::IngestBlocksTotal, outcome(l, "duplicate"), 1.0),
            BlockEvent::Reordered => m.inc(Counter::IngestBlocksTotal, outcome(l, "reordered"), 1.0),
            BlockEvent::Lost { missing } => {
                tracing::info!(asset = %self.asset, node = self.node, missing, "blocks lost");
                m.inc(Counter::IngestMissingBlocksTotal, l, missing as f64);
            }
            BlockEvent::Discontinuity { seq, jump_ns } => {
                tracing::info!(asset = %self.asset, node = self.node, seq, jump_ns, "time discontinuity; window restarted");
                m.inc(Counter::IngestDiscontinuitiesTotal, l, 1.0);
            }
        }
    }
}

/// A window was analysed: its indicators as gauges.
pub struct WindowAnalysed<'a> {
    pub report: &'a WindowReport,
    /// The analysis' compute time [s].
    pub cpu_s: f64,
}

impl InternalEvent for WindowAnalysed<'_> {
    fn emit(self, m: &mut Metrics) {
        let r = self.report;
        let an = asset_node(&r.asset, r.node);
        m.inc(Counter::WindowsTotal, an.clone(), 1.0);
        m.set(
            Gauge::WindowProcessingSeconds,
            labels!["asset" => r.asset],
            self.cpu_s,
        );
        m.set(
            Gauge::ShaftSpeedHertz,
            labels!["asset" => r.asset],
            r.speed_rpm / 60.0,
        );
        for ax in &r.axes {
            let mut l = an.clone();
            l.push(("axis", ax.direction.label().to_string()));
            let i = &ax.indicators;
            m.set(
                Gauge::AccelerationRmsMetersPerSecondSquared,
                l.clone(),
                i.acceleration_rms_m_per_s2,
            );
            m.set(
                Gauge::VelocityRmsMetersPerSecond,
                l.clone(),
                i.velocity_rms_m_per_s,
            );
            m.set(Gauge::Iso20816Zone, l.clone(), i.iso_zone.number() as f64);
            let defects = [
                ("bpfo", &i.bpfo),
                ("bpfi", &i.bpfi),
                ("bsf", &i.bsf),
                ("ftf", &i.ftf),
            ]
            .map(|(n, d)| {
                (
                    n,
                    d.spectrum.amplitude_m_per_s2,
                    Some(d.envelope.amplitude_m_per_s2),
                )
            });
            let lines = [
                ("1x", i.one_x.amplitude_m_per_s2, None),
                ("mesh", i.gear_mesh.amplitude_m_per_s2, None),
            ]
            .into_iter()
            .chain(defects);
            for (line, amp, env) in lines {
                let mut ll = l.clone();
                ll.push(("line", line.to_string()));
                m.set(Gauge::LineAmplitudeMetersPerSecondSquared, ll.clone(), amp);
                if let Some(env) = env {
                    m.set(Gauge::EnvelopeAmplitudeMetersPerSecondSquared, ll, env);
                }
            }
        }
    }
}

/// The twin followed a window.
pub struct TwinStepped<'a> {
    pub step: &'a TwinStep,
    /// The twin's compute time for the window [s].
    pub lag_s: f64,
}

impl InternalEvent for TwinStepped<'_> {
    fn emit(self, m: &mut Metrics) {
        let step = self.step;
        m.set(Gauge::TwinLagSeconds, labels!["asset" => step.asset], self.lag_s);
        if let Some(p) = &step.prediction {
            m.set(
                Gauge::TwinPredictionSeconds,
                labels!["asset" => step.asset],
                p.compute_s,
            );
            let start = match (p.source, p.cold_start) {
                ("map", _) => "none",
                (_, true) => "cold",
                (_, false) => "warm",
            };
            m.inc(
                Counter::TwinPredictionsTotal,
                labels!["asset" => step.asset, "source" => p.source, "start" => start],
                1.0,
            );
        }
        if tracing::enabled!(tracing::Level::DEBUG) {
            let failed: Vec<String> = step
                .conformance
                .iter()
                .flat_map(|c| c.checks.iter())
                .filter(|c| !c.pass)
                .map(|c| format!("{}={:.3}/{:.3}", c.name, c.measured, c.predicted))
                .collect();
            tracing::debug!(
                asset = %step.asset,
                t0_ns = step.t0_ns,
                clearance_um = step.estimates.clearance_um.value,
                clearance_sigma_um = step.estimates.clearance_um.sigma,
                eccentricity_m = step.estimates.eccentricity_m.value,
                fault = ?step.sensor_fault,
                failed = ?failed,
                "twin step"
            );
        }
    }
}

/// An alarm changed state.
pub struct AlarmTransitioned<'a> {
    pub event: &'a AlarmEvent,
}

impl InternalEvent for AlarmTransitioned<'_> {
    fn emit(self, m: &mut Metrics) {
        let e = self.event;
        let tr = serde_json::to_value(e.transition)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        m.inc(
            Counter::AlarmTransitionsTotal,
            labels!["asset" => e.asset, "kind" => e.kind.label(), "severity" => e.severity.label(), "transition" => tr],
            1.0,
        );
        tracing::warn!(
            asset = %e.asset,
            kind = e.kind.label(),
            severity = e.severity.label(),
            transition = ?e.transition,
            state = ?e.state,
            value = ?e.value,
            limit = e.limit,
            "alarm"
        );
    }
}

/// A twin's state as gauges: estimates, alarms, the last conformance.
pub struct TwinGauges<'a> {
    pub twin: &'a AssetTwin,
}

impl InternalEvent for TwinGauges<'_> {
    fn emit(self, m: &mut Metrics) {
        let t = self.twin;
        let asset = t.asset.as_str();
        let est = t.estimates();
        for (p, v, sg) in [
            (
                "clearance_meters",
                est.clearance_um.value * 1e-6,
                est.clearance_um.sigma * 1e-6,
            ),
            (
                "eccentricity_meters",
                est.eccentricity_m.value,
                est.eccentricity_m.sigma,
            ),
        ] {
            let l = labels!["asset" => asset, "parameter" => p];
            m.set(Gauge::Estimate, l.clone(), v);
            m.set(Gauge::EstimateSigma, l, sg);
        }
        for b in &est.bearings {
            let n = b.bearing.to_string();
            let l =
                labels!["asset" => asset, "bearing" => n.as_str(), "parameter" => "bearing_clearance_meters"];
            m.set(Gauge::Estimate, l.clone(), b.clearance_um.value * 1e-6);
            m.set(Gauge::EstimateSigma, l, b.clearance_um.sigma * 1e-6);
        }
        for h in &est.pedestals {
            let (n, f) = (
                h.bearing.map_or("none".into(), |b| b.to_string()),
                format!("{:.2}", h.factor),
            );
            let l = labels!["asset" => asset, "bearing" => n.as_str(), "factor" => f.as_str()];
            m.set(Gauge::TwinPedestalWeight, l, h.weight);
        }
        let unexplained = t.last_step().map_or(0, |s| s.unexplained_lines.len());
        m.set(
            Gauge::TwinUnexplainedLines,
            labels!["asset" => asset],
            unexplained as f64,
        );
        let current = t.reference().name();
        for r in ["commissioned", "learning", "provisional"] {
            let l = labels!["asset" => asset, "reference" => r];
            m.set(Gauge::TwinReference, l, f64::from(u8::from(r == current)));
        }
        for (k, sv, a) in t.alarms() {
            let l = labels!["asset" => asset, "kind" => k.label(), "severity" => sv.label()];
            m.set(Gauge::AlarmActive, l.clone(), f64::from(u8::from(a.active())));
            m.set(
                Gauge::AlarmUnacknowledged,
                l,
                f64::from(u8::from(a.unacknowledged())),
            );
        }
        if let Some(c) = t.last_step().and_then(|s| s.conformance.as_ref()) {
            for ch in &c.checks {
                let l = labels!["asset" => asset, "check" => ch.name];
                m.set(Gauge::ConformanceRatio, l.clone(), ch.ratio);
                m.set(Gauge::ConformancePass, l, f64::from(u8::from(ch.pass)));
            }
        }
    }
}

/// The MQTT connection came up.
pub struct MqttConnected {
    pub session_present: bool,
}

impl InternalEvent for MqttConnected {
    fn emit(self, m: &mut Metrics) {
        tracing::info!(
            session_present = self.session_present,
            "connected to the MQTT broker"
        );
        m.set(Gauge::MqttConnected, vec![], 1.0);
        m.inc(Counter::MqttConnectionsTotal, vec![], 1.0);
    }
}

/// The MQTT connection failed or dropped.
pub struct MqttDisconnected<'a> {
    pub error: &'a str,
    pub retry_in_ms: u64,
}

impl InternalEvent for MqttDisconnected<'_> {
    fn emit(self, m: &mut Metrics) {
        tracing::warn!(error = %self.error, retry_in_ms = self.retry_in_ms, "MQTT connection lost; retrying");
        m.set(Gauge::MqttConnected, vec![], 0.0);
        m.inc(Counter::MqttDisconnectsTotal, vec![], 1.0);
    }
}

/// A message went into the recording.
pub struct Recorded<'a> {
    pub bytes: usize,
    /// The new file, when this message started one (rotation).
    pub rotated_to: Option<&'a std::path::Path>,
}

impl InternalEvent for Recorded<'_> {
    fn emit(self, m: &mut Metrics) {
        m.inc(Counter::RecordingMessagesTotal, vec![], 1.0);
        m.inc(Counter::RecordingBytesTotal, vec![], self.bytes as f64);
        if let Some(f) = self.rotated_to {
            tracing::info!(file = %f.display(), "recording rotated");
            m.inc(Counter::RecordingFilesTotal, vec![], 1.0);
        }
    }
}

/// Acknowledgements released by a group commit.
pub struct AcksSent {
    pub sent: usize,
    pub dropped: usize,
    /// Not taken by the MQTT client yet: sent at the next commit.
    pub deferred: usize,
}

impl InternalEvent for AcksSent {
    fn emit(self, m: &mut Metrics) {
        if self.sent > 0 {
            m.inc(
                Counter::MqttAcksTotal,
                labels!["outcome" => "sent"],
                self.sent as f64,
            );
        }
        if self.deferred > 0 {
            tracing::debug!(
                deferred = self.deferred,
                "the MQTT client's queue is full; acknowledgements wait for the next commit"
            );
            m.inc(
                Counter::MqttAcksTotal,
                labels!["outcome" => "deferred"],
                self.deferred as f64,
            );
        }
        if self.dropped > 0 {
            tracing::info!(
                dropped = self.dropped,
                "acknowledgements not sent (connection lost); the broker resends those messages"
            );
            m.inc(
                Counter::MqttAcksTotal,
                labels!["outcome" => "dropped"],
                self.dropped as f64,
            );
        }
    }
}

/// A message could not be recorded.
pub struct RecordFailed<'a> {
    pub reason: &'static str,
    pub error: &'a dyn Display,
}

impl InternalEvent for RecordFailed<'_> {
    fn emit(self, m: &mut Metrics) {
        if self.reason == "suspended" {
            tracing::debug!(error = %self.error, "recording suspended for a message");
        } else {
            tracing::error!(error = %self.error, "recording failed for a message");
        }
        m.inc(
            Counter::RecordingErrorsTotal,
            labels!["reason" => self.reason],
            1.0,
        );
    }
}

/// A health message was handed to the MQTT client, or dropped.
pub struct HealthPublished<'a> {
    pub error: Option<&'a dyn Display>,
}

impl InternalEvent for HealthPublished<'_> {
    fn emit(self, m: &mut Metrics) {
        let outcome = match self.error {
            None => "ok",
            Some(e) => {
                tracing::debug!(error = %e, "health not published");
                "dropped"
            }
        };
        m.inc(Counter::HealthPublishesTotal, labels!["outcome" => outcome], 1.0);
    }
}

/// A replay ended early on a damaged recording.
pub struct ReplayStopped<'a> {
    pub reason: &'static str,
    pub error: &'a dyn Display,
}

impl InternalEvent for ReplayStopped<'_> {
    fn emit(self, m: &mut Metrics) {
        tracing::warn!(error = %self.error, "replay stopped early");
        m.inc(Counter::ReplayErrorsTotal, labels!["reason" => self.reason], 1.0);
    }
}

/// The daemon's shell is up (before the first connection).
pub struct ShellStarted {
    /// UTC seconds since the epoch.
    pub start_time_s: f64,
}

impl InternalEvent for ShellStarted {
    fn emit(self, m: &mut Metrics) {
        m.set(Gauge::StartTimeSeconds, vec![], self.start_time_s);
        m.set(Gauge::MqttConnected, vec![], 0.0);
    }
}
