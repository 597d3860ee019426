//! Health metrics: a small registry of counters and gauges with bounded
//! labels, rendered in the Prometheus text exposition format (0.0.4).
//!
//! Naming convention (docs/ingest.md, "Metrics"): one `rotortwin_` prefix,
//! base units in the name (`_seconds`, `_meters`, `_meters_per_second`,
//! `_hertz`, `_bytes`), `_total` for counters, and labels only from bounded
//! sets: asset, node, axis, line, outcome, reason, kind, severity, check,
//! parameter. Every family is a variant of [`Counter`] or [`Gauge`] with its
//! help text, so a metric cannot be emitted under a name nobody documented:
//! the compiler checks every name, once.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::{Arc, Mutex};

/// Whether a family is a counter or a gauge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MetricType {
    Counter,
    Gauge,
}

macro_rules! families {
    ($ty:ident, $kind:ident, $(($variant:ident, $name:literal, $help:literal)),* $(,)?) => {
        #[doc = concat!("Every declared ", stringify!($kind), " family: a name that is not here cannot be emitted.")]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum $ty {
            $(#[doc = $help] $variant),*
        }
        impl $ty {
            pub const ALL: &'static [$ty] = &[$($ty::$variant),*];
            pub fn name(self) -> &'static str {
                match self {
                    $($ty::$variant => $name),*
                }
            }
            pub fn help(self) -> &'static str {
                match self {
                    $($ty::$variant => $help),*
                }
            }
        }
    };
}
families!(
    Counter,
    counter,
    (
        MqttConnectionsTotal,
        "rotortwin_mqtt_connections_total",
        "Successful MQTT connections (ConnAck received)."
    ),
    (
        MqttDisconnectsTotal,
        "rotortwin_mqtt_disconnects_total",
        "MQTT connection errors and disconnects."
    ),
    (
        MqttAcksTotal,
        "rotortwin_mqtt_acks_total",
        "Acknowledgements of received QoS 1/2 messages, sent after the store's commit, by outcome (sent; deferred: the client's queue was full, sent at the next commit; dropped: the connection was lost first, and the broker resends)."
    ),
    (
        IngestMessagesTotal,
        "rotortwin_ingest_messages_total",
        "Messages received, by outcome (accepted, decode_error, unknown_topic, sensor_mismatch, control; Sparkplug B also command and other_device)."
    ),
    (
        DecodeErrorsTotal,
        "rotortwin_decode_errors_total",
        "Rejected payloads by asset and reason."
    ),
    (
        IngestBlocksTotal,
        "rotortwin_ingest_blocks_total",
        "Sample blocks by asset, node and outcome (accepted, duplicate, reordered)."
    ),
    (
        IngestSamplesTotal,
        "rotortwin_ingest_samples_total",
        "Samples accepted per asset and node (per axis)."
    ),
    (
        IngestMissingBlocksTotal,
        "rotortwin_ingest_missing_blocks_total",
        "Blocks that never arrived (gaps in seq)."
    ),
    (
        IngestDiscontinuitiesTotal,
        "rotortwin_ingest_discontinuities_total",
        "Time jumps or sample-rate changes that broke a window."
    ),
    (
        WindowsTotal,
        "rotortwin_windows_total",
        "Analysis windows processed per asset and node."
    ),
    (
        SpeedReadingsTotal,
        "rotortwin_speed_readings_total",
        "Speed readings accepted per asset."
    ),
    (
        RecordingMessagesTotal,
        "rotortwin_recording_messages_total",
        "Messages written to the MCAP recording."
    ),
    (
        RecordingBytesTotal,
        "rotortwin_recording_bytes_total",
        "Payload bytes written to the MCAP recording (before compression)."
    ),
    (
        RecordingFilesTotal,
        "rotortwin_recording_files_total",
        "MCAP files opened by the recorder (rotation)."
    ),
    (
        RecordingErrorsTotal,
        "rotortwin_recording_errors_total",
        "Recording errors by reason."
    ),
    (
        ReplayErrorsTotal,
        "rotortwin_replay_errors_total",
        "Replay errors by reason (corrupt, truncated, io, open)."
    ),
    (
        HealthPublishesTotal,
        "rotortwin_health_publishes_total",
        "Health JSON messages published, by outcome."
    ),
    (
        AlarmTransitionsTotal,
        "rotortwin_alarm_transitions_total",
        "Alarm state transitions by kind, severity and new state."
    ),
    (
        AlarmEventsTotal,
        "rotortwin_alarm_events_total",
        "Alarm events by outcome (journaled; handed to the MQTT client; confirmed: back from the broker; republished: sent again after a crash or a connection without the session; dropped: past the backlog, in the journal only)."
    ),
    (
        ClockStepsTotal,
        "rotortwin_clock_steps_total",
        "Steps of the wall clock against the monotonic clock of more than 1 s, seen by the analysis thread (the no-data checks and shelves move with them)."
    ),
    (
        SparkplugRebirthRequestsTotal,
        "rotortwin_sparkplug_rebirth_requests_total",
        "Sparkplug B rebirth requests (NCMD Node Control/Rebirth) sent, by edge node and reason (unborn, seq_gap, unknown_alias, no_birth)."
    ),
    (
        TwinPredictionsTotal,
        "rotortwin_twin_predictions_total",
        "Windows the twin predicted, by source (live, map) and start (cold, warm; map: none)."
    ),
);

families!(
    Gauge,
    gauge,
    (BuildInfo, "rotortwin_build_info", "Build information; the value is always 1."),
    (StartTimeSeconds, "rotortwin_start_time_seconds", "Start time of the daemon, UTC seconds since the epoch."),
    (MqttConnected, "rotortwin_mqtt_connected", "1 while connected to the MQTT broker, else 0."),
    (IngestLagSeconds, "rotortwin_ingest_lag_seconds", "Receive time minus the time of the last sample of the latest block."),
    (WindowProcessingSeconds, "rotortwin_window_processing_seconds", "CPU time of the latest window's analysis."),
    (ShaftSpeedHertz, "rotortwin_shaft_speed_hertz", "Shaft speed used for the analysis (r/min / 60)."),
    (AccelerationRmsMetersPerSecondSquared, "rotortwin_acceleration_rms_meters_per_second_squared", "Acceleration RMS of the latest window."),
    (VelocityRmsMetersPerSecond, "rotortwin_velocity_rms_meters_per_second", "Velocity RMS over 10-1000 Hz (ISO 20816) of the latest window."),
    (Iso20816Zone, "rotortwin_iso20816_zone", "ISO 20816-3 zone of the latest window: 1=A, 2=B, 3=C, 4=D."),
    (LineAmplitudeMetersPerSecondSquared, "rotortwin_line_amplitude_meters_per_second_squared", "Spectral amplitude of acceleration at a line (1x, mesh, bpfo, bpfi, bsf, ftf)."),
    (EnvelopeAmplitudeMetersPerSecondSquared, "rotortwin_envelope_amplitude_meters_per_second_squared", "Envelope-spectrum amplitude at a bearing defect line."),
    (ConformanceRatio, "rotortwin_conformance_ratio", "Twin conformance: |predicted - measured| / measured for a check."),
    (ConformancePass, "rotortwin_conformance_pass", "1 when the conformance check is within its tolerance, else 0."),
    (Estimate, "rotortwin_estimate", "Drift estimate of a parameter in base units (clearance_meters: the larger bearing's with a sensor at each; eccentricity_meters; bearing_clearance_meters with a bearing label, with a sensor at each bearing)."),
    (EstimateSigma, "rotortwin_estimate_sigma", "One standard deviation of the estimate, base units."),
    (AlarmActive, "rotortwin_alarm_active", "1 while an alarm is active (unacknowledged or acknowledged), else 0."),
    (AlarmUnacknowledged, "rotortwin_alarm_unacknowledged", "1 while an alarm waits for acknowledgement, else 0."),
    (TwinUnexplainedLines, "rotortwin_twin_unexplained_lines", "Measured lines the model does not predict, persisting in the latest window (reported, never alarmed)."),
    (TwinPedestalWeight, "rotortwin_twin_pedestal_weight", "With a sensor at each bearing, commissioned with pedestal hypotheses: each hypothesis's weight in the two-bearing fit (bearing = the pedestal it changes, none for the machine file's; factor on its stiffness)."),
    (TwinReference, "rotortwin_twin_reference", "1 for the reference the twin predicts relative to (reference = commissioned, learning or provisional), 0 for the others."),
    (TwinLagSeconds, "rotortwin_twin_lag_seconds", "The twin's compute time for the last window, on the analysis thread (its lag behind the window's indicators)."),
    (TwinPredictionSeconds, "rotortwin_twin_prediction_seconds", "Compute time of the last window's live model run (0 when the map predicted it)."),
    (AlarmEventsUnconfirmed, "rotortwin_alarm_events_unconfirmed", "Alarm events handed to the MQTT client and not yet back from the broker."),
    (SparkplugDeviceOnline, "rotortwin_sparkplug_device_online", "1 while a Sparkplug B sensor is born, 0 after its or its edge node's death (or its node's rebirth, until its own)."),
);

/// A family of either type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    Counter(Counter),
    Gauge(Gauge),
}

impl Family {
    pub fn name(self) -> &'static str {
        match self {
            Family::Counter(c) => c.name(),
            Family::Gauge(g) => g.name(),
        }
    }
    pub fn help(self) -> &'static str {
        match self {
            Family::Counter(c) => c.help(),
            Family::Gauge(g) => g.help(),
        }
    }
    pub fn metric_type(self) -> MetricType {
        match self {
            Family::Counter(_) => MetricType::Counter,
            Family::Gauge(_) => MetricType::Gauge,
        }
    }
}

/// Every family in the order of the exposition (and of docs/ingest.md).
pub const FAMILIES: &[Family] = &[
    Family::Gauge(Gauge::BuildInfo),
    Family::Gauge(Gauge::StartTimeSeconds),
    Family::Gauge(Gauge::MqttConnected),
    Family::Counter(Counter::MqttConnectionsTotal),
    Family::Counter(Counter::MqttDisconnectsTotal),
    Family::Counter(Counter::MqttAcksTotal),
    Family::Counter(Counter::IngestMessagesTotal),
    Family::Counter(Counter::DecodeErrorsTotal),
    Family::Counter(Counter::IngestBlocksTotal),
    Family::Counter(Counter::IngestSamplesTotal),
    Family::Counter(Counter::IngestMissingBlocksTotal),
    Family::Counter(Counter::IngestDiscontinuitiesTotal),
    Family::Gauge(Gauge::IngestLagSeconds),
    Family::Counter(Counter::WindowsTotal),
    Family::Gauge(Gauge::WindowProcessingSeconds),
    Family::Gauge(Gauge::ShaftSpeedHertz),
    Family::Counter(Counter::SpeedReadingsTotal),
    Family::Gauge(Gauge::AccelerationRmsMetersPerSecondSquared),
    Family::Gauge(Gauge::VelocityRmsMetersPerSecond),
    Family::Gauge(Gauge::Iso20816Zone),
    Family::Gauge(Gauge::LineAmplitudeMetersPerSecondSquared),
    Family::Gauge(Gauge::EnvelopeAmplitudeMetersPerSecondSquared),
    Family::Counter(Counter::RecordingMessagesTotal),
    Family::Counter(Counter::RecordingBytesTotal),
    Family::Counter(Counter::RecordingFilesTotal),
    Family::Counter(Counter::RecordingErrorsTotal),
    Family::Counter(Counter::ReplayErrorsTotal),
    Family::Counter(Counter::HealthPublishesTotal),
    Family::Gauge(Gauge::ConformanceRatio),
    Family::Gauge(Gauge::ConformancePass),
    Family::Gauge(Gauge::Estimate),
    Family::Gauge(Gauge::EstimateSigma),
    Family::Gauge(Gauge::AlarmActive),
    Family::Gauge(Gauge::AlarmUnacknowledged),
    Family::Counter(Counter::AlarmTransitionsTotal),
    Family::Counter(Counter::AlarmEventsTotal),
    Family::Gauge(Gauge::AlarmEventsUnconfirmed),
    Family::Gauge(Gauge::TwinLagSeconds),
    Family::Gauge(Gauge::TwinReference),
    Family::Gauge(Gauge::TwinPedestalWeight),
    Family::Gauge(Gauge::TwinUnexplainedLines),
    Family::Gauge(Gauge::TwinPredictionSeconds),
    Family::Counter(Counter::TwinPredictionsTotal),
    Family::Counter(Counter::SparkplugRebirthRequestsTotal),
    Family::Counter(Counter::ClockStepsTotal),
    Family::Gauge(Gauge::SparkplugDeviceOnline),
];

/// Sorted (label, value) pairs.
pub type Labels = Vec<(&'static str, String)>;

/// The registry: family name -> label set -> value.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Metrics {
    values: BTreeMap<&'static str, BTreeMap<Labels, f64>>,
}

fn norm(mut labels: Labels) -> Labels {
    labels.sort();
    labels
}

impl Metrics {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds to a counter (its name is checked by the type: only declared
    /// families exist).
    pub fn inc(&mut self, family: Counter, labels: Labels, by: f64) {
        *self
            .values
            .entry(family.name())
            .or_default()
            .entry(norm(labels))
            .or_insert(0.0) += by;
    }

    pub fn set(&mut self, family: Gauge, labels: Labels, v: f64) {
        self.values
            .entry(family.name())
            .or_default()
            .insert(norm(labels), v);
    }

    /// The value of one series (tests, health JSON).
    pub fn get(&self, name: &str, labels: &[(&str, &str)]) -> Option<f64> {
        let mut want: Vec<(&str, &str)> = labels.to_vec();
        want.sort();
        self.values.get(name)?.iter().find_map(|(l, v)| {
            let have: Vec<(&str, &str)> = l.iter().map(|(k, v)| (*k, v.as_str())).collect();
            (have == want).then_some(*v)
        })
    }

    /// Sum of a family over all its series matching the given labels.
    pub fn sum(&self, name: &str, labels: &[(&str, &str)]) -> f64 {
        self.values
            .get(name)
            .map(|m| {
                m.iter()
                    .filter(|(l, _)| {
                        labels
                            .iter()
                            .all(|(k, v)| l.iter().any(|(lk, lv)| lk == k && lv == v))
                    })
                    .map(|(_, v)| v)
                    .sum()
            })
            .unwrap_or(0.0)
    }

    /// A family's series summed by the value of one label (series without
    /// it are left out).
    pub fn sum_by(&self, name: &str, label: &str) -> BTreeMap<String, f64> {
        let mut out = BTreeMap::new();
        for (l, v) in self.values.get(name).into_iter().flatten() {
            if let Some((_, lv)) = l.iter().find(|(k, _)| *k == label) {
                *out.entry(lv.clone()).or_insert(0.0) += v;
            }
        }
        out
    }

    /// Prometheus text exposition format 0.0.4.
    pub fn render(&self) -> String {
        let mut out = String::new();
        for family in FAMILIES {
            let (name, help) = (family.name(), family.help());
            let Some(series) = self.values.get(name) else {
                continue;
            };
            let _ = writeln!(out, "# HELP {name} {help}");
            let _ = writeln!(
                out,
                "# TYPE {name} {}",
                match family.metric_type() {
                    MetricType::Counter => "counter",
                    MetricType::Gauge => "gauge",
                }
            );
            for (labels, v) in series {
                out.push_str(name);
                if !labels.is_empty() {
                    out.push('{');
                    for (i, (k, val)) in labels.iter().enumerate() {
                        if i > 0 {
                            out.push(',');
                        }
                        let _ = write!(out, "{k}=\"{}\"", escape(val));
                    }
                    out.push('}');
                }
                let _ = writeln!(out, " {}", fmt_value(*v));
            }
        }
        out
    }
}

/// The latest copy of the core's metrics, for the scrape endpoint: the
/// analysis thread publishes one after every input, a scrape renders the
/// copy it finds. Neither waits on the other's work (the lock is held only
/// to swap or clone an `Arc`).
#[derive(Debug, Clone, Default)]
pub struct MetricsSnapshot(Arc<Mutex<(Arc<Metrics>, Option<std::time::Instant>)>>);

impl MetricsSnapshot {
    pub fn publish(&self, m: &Metrics) {
        let copy = Arc::new(m.clone());
        *self.0.lock().unwrap_or_else(|p| p.into_inner()) = (copy, Some(std::time::Instant::now()));
    }

    /// The latest copy.
    pub fn get(&self) -> Arc<Metrics> {
        self.0.lock().unwrap_or_else(|p| p.into_inner()).0.clone()
    }

    /// How long ago the analysis thread last published (None: never). It
    /// publishes at least every health interval while it works, so a stale
    /// snapshot means a stuck or dead thread (`/healthz`).
    pub fn age(&self) -> Option<std::time::Duration> {
        self.0
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .1
            .map(|t| t.elapsed())
    }

    pub fn render(&self) -> String {
        self.get().render()
    }
}

fn escape(v: &str) -> String {
    v.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n")
}

fn fmt_value(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v == f64::INFINITY {
        "+Inf".into()
    } else if v == f64::NEG_INFINITY {
        "-Inf".into()
    } else {
        format!("{v}")
    }
}

/// Shorthand for label lists.
#[macro_export]
macro_rules! labels {
    ($($k:literal => $v:expr),* $(,)?) => {
        vec![$(($k, ($v).to_string())),*]
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rendering_should_follow_the_text_format_with_escaped_labels() {
        let mut m = Metrics::new();
        m.inc(
            Counter::DecodeErrorsTotal,
            labels!["reason" => "malformed", "asset" => "mill-1"],
            1.0,
        );
        m.inc(
            Counter::DecodeErrorsTotal,
            labels!["asset" => "mill-1", "reason" => "malformed"],
            2.0,
        );
        m.set(Gauge::BuildInfo, labels!["version" => "a\"b\\c"], 1.0);
        let t = m.render();
        assert!(
            t.contains("# TYPE rotortwin_decode_errors_total counter\n"),
            "{t}"
        );
        assert!(
            t.contains("rotortwin_decode_errors_total{asset=\"mill-1\",reason=\"malformed\"} 3\n"),
            "{t}"
        );
        assert!(
            t.contains("rotortwin_build_info{version=\"a\\\"b\\\\c\"} 1\n"),
            "{t}"
        );
        assert_eq!(
            m.get(
                "rotortwin_decode_errors_total",
                &[("reason", "malformed"), ("asset", "mill-1")]
            ),
            Some(3.0)
        );
        assert_eq!(
            m.sum("rotortwin_decode_errors_total", &[("asset", "mill-1")]),
            3.0
        );
    }

    #[test]
    fn every_family_should_follow_the_naming_convention() {
        assert_eq!(FAMILIES.len(), Counter::ALL.len() + Gauge::ALL.len());
        for family in FAMILIES {
            let (name, help) = (family.name(), family.help());
            assert!(name.starts_with("rotortwin_"), "{name}");
            assert!(!help.is_empty());
            assert_eq!(
                family.metric_type() == MetricType::Counter,
                name.ends_with("_total"),
                "{name}: counters and only counters end in _total"
            );
            assert!(
                name.chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_'),
                "{name}"
            );
        }
    }

    #[test]
    fn sum_by_should_add_a_family_across_other_labels() {
        let mut m = Metrics::new();
        for (asset, reason, n) in [
            ("a", "malformed", 1.0),
            ("b", "malformed", 2.0),
            ("a", "schema", 4.0),
        ] {
            m.inc(
                Counter::DecodeErrorsTotal,
                labels!["asset" => asset, "reason" => reason],
                n,
            );
        }
        let by = m.sum_by("rotortwin_decode_errors_total", "reason");
        assert_eq!(
            by.into_iter().collect::<Vec<_>>(),
            vec![("malformed".to_string(), 3.0), ("schema".to_string(), 4.0)]
        );
        assert!(m.sum_by("rotortwin_decode_errors_total", "node").is_empty());
    }
}
