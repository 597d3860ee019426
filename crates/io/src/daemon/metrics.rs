//! Health metrics: a small registry of counters and gauges with bounded
//! labels, rendered in the Prometheus text exposition format (0.0.4).
//!
//! Naming convention (docs/ingest.md, "Metrics"): one `rotortwin_` prefix,
//! base units in the name (`_seconds`, `_meters`, `_meters_per_second`,
//! `_hertz`, `_bytes`), `_total` for counters, and labels only from bounded
//! sets: asset, node, axis, line, outcome, reason, kind, severity, check,
//! parameter. Every family is declared in [`FAMILIES`] with its help text, so
//! a metric cannot be emitted under a name nobody documented.

use std::collections::BTreeMap;
use std::fmt::Write;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Counter,
    Gauge,
}

/// (name, kind, help)
pub const FAMILIES: &[(&str, Kind, &str)] = &[
    (
        "rotortwin_build_info",
        Kind::Gauge,
        "Build information; the value is always 1.",
    ),
    (
        "rotortwin_start_time_seconds",
        Kind::Gauge,
        "Start time of the daemon, UTC seconds since the epoch.",
    ),
    (
        "rotortwin_mqtt_connected",
        Kind::Gauge,
        "1 while connected to the MQTT broker, else 0.",
    ),
    (
        "rotortwin_mqtt_connections_total",
        Kind::Counter,
        "Successful MQTT connections (ConnAck received).",
    ),
    (
        "rotortwin_mqtt_disconnects_total",
        Kind::Counter,
        "MQTT connection errors and disconnects.",
    ),
    (
        "rotortwin_ingest_messages_total",
        Kind::Counter,
        "Messages received, by outcome (accepted, decode_error, unknown_topic, sensor_mismatch, control).",
    ),
    (
        "rotortwin_decode_errors_total",
        Kind::Counter,
        "Rejected payloads by asset and reason.",
    ),
    (
        "rotortwin_ingest_blocks_total",
        Kind::Counter,
        "Sample blocks by asset, node and outcome (accepted, duplicate, reordered).",
    ),
    (
        "rotortwin_ingest_samples_total",
        Kind::Counter,
        "Samples accepted per asset and node (per axis).",
    ),
    (
        "rotortwin_ingest_missing_blocks_total",
        Kind::Counter,
        "Blocks that never arrived (gaps in seq).",
    ),
    (
        "rotortwin_ingest_discontinuities_total",
        Kind::Counter,
        "Time jumps or sample-rate changes that broke a window.",
    ),
    (
        "rotortwin_ingest_lag_seconds",
        Kind::Gauge,
        "Receive time minus the time of the last sample of the latest block.",
    ),
    (
        "rotortwin_windows_total",
        Kind::Counter,
        "Analysis windows processed per asset and node.",
    ),
    (
        "rotortwin_window_processing_seconds",
        Kind::Gauge,
        "CPU time of the latest window's analysis.",
    ),
    (
        "rotortwin_shaft_speed_hertz",
        Kind::Gauge,
        "Shaft speed used for the analysis (r/min / 60).",
    ),
    (
        "rotortwin_speed_readings_total",
        Kind::Counter,
        "Speed readings accepted per asset.",
    ),
    (
        "rotortwin_acceleration_rms_meters_per_second_squared",
        Kind::Gauge,
        "Acceleration RMS of the latest window.",
    ),
    (
        "rotortwin_velocity_rms_meters_per_second",
        Kind::Gauge,
        "Velocity RMS over 10-1000 Hz (ISO 20816) of the latest window.",
    ),
    (
        "rotortwin_iso20816_zone",
        Kind::Gauge,
        "ISO 20816-3 zone of the latest window: 1=A, 2=B, 3=C, 4=D.",
    ),
    (
        "rotortwin_line_amplitude_meters_per_second_squared",
        Kind::Gauge,
        "Spectral amplitude of acceleration at a line (1x, mesh, bpfo, bpfi, bsf, ftf).",
    ),
    (
        "rotortwin_envelope_amplitude_meters_per_second_squared",
        Kind::Gauge,
        "Envelope-spectrum amplitude at a bearing defect line.",
    ),
    (
        "rotortwin_recording_messages_total",
        Kind::Counter,
        "Messages written to the MCAP recording.",
    ),
    (
        "rotortwin_recording_bytes_total",
        Kind::Counter,
        "Payload bytes written to the MCAP recording (before compression).",
    ),
    (
        "rotortwin_recording_files_total",
        Kind::Counter,
        "MCAP files opened by the recorder (rotation).",
    ),
    (
        "rotortwin_recording_errors_total",
        Kind::Counter,
        "Recording errors by reason.",
    ),
    (
        "rotortwin_replay_errors_total",
        Kind::Counter,
        "Replay errors by reason (corrupt, truncated, io, open).",
    ),
    (
        "rotortwin_health_publishes_total",
        Kind::Counter,
        "Health JSON messages published, by outcome.",
    ),
    (
        "rotortwin_conformance_ratio",
        Kind::Gauge,
        "Twin conformance: |predicted - measured| / measured for a check.",
    ),
    (
        "rotortwin_conformance_pass",
        Kind::Gauge,
        "1 when the conformance check is within its tolerance, else 0.",
    ),
    (
        "rotortwin_estimate",
        Kind::Gauge,
        "Drift estimate of a parameter in base units (clearance_meters, eccentricity_meters).",
    ),
    (
        "rotortwin_estimate_sigma",
        Kind::Gauge,
        "One standard deviation of the estimate, base units.",
    ),
    (
        "rotortwin_alarm_active",
        Kind::Gauge,
        "1 while an alarm is active (unacknowledged or acknowledged), else 0.",
    ),
    (
        "rotortwin_alarm_unacknowledged",
        Kind::Gauge,
        "1 while an alarm waits for acknowledgement, else 0.",
    ),
    (
        "rotortwin_alarm_transitions_total",
        Kind::Counter,
        "Alarm state transitions by kind, severity and new state.",
    ),
    (
        "rotortwin_twin_lag_seconds",
        Kind::Gauge,
        "The twin's compute time for the last window, on the analysis thread (its lag behind the window's indicators).",
    ),
];

fn kind_of(name: &str) -> Option<Kind> {
    FAMILIES.iter().find(|f| f.0 == name).map(|f| f.1)
}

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

    /// Adds to a counter. Panics in debug builds on an undeclared name (a
    /// programming error, never outside input).
    pub fn inc(&mut self, name: &'static str, labels: Labels, by: f64) {
        debug_assert_eq!(
            kind_of(name),
            Some(Kind::Counter),
            "{name} is not a declared counter"
        );
        *self
            .values
            .entry(name)
            .or_default()
            .entry(norm(labels))
            .or_insert(0.0) += by;
    }

    pub fn set(&mut self, name: &'static str, labels: Labels, v: f64) {
        debug_assert_eq!(kind_of(name), Some(Kind::Gauge), "{name} is not a declared gauge");
        self.values.entry(name).or_default().insert(norm(labels), v);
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
        for (name, kind, help) in FAMILIES {
            let Some(series) = self.values.get(name) else {
                continue;
            };
            let _ = writeln!(out, "# HELP {name} {help}");
            let _ = writeln!(
                out,
                "# TYPE {name} {}",
                match kind {
                    Kind::Counter => "counter",
                    Kind::Gauge => "gauge",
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
            "rotortwin_decode_errors_total",
            labels!["reason" => "malformed", "asset" => "mill-1"],
            1.0,
        );
        m.inc(
            "rotortwin_decode_errors_total",
            labels!["asset" => "mill-1", "reason" => "malformed"],
            2.0,
        );
        m.set("rotortwin_build_info", labels!["version" => "a\"b\\c"], 1.0);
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
        for (name, kind, help) in FAMILIES {
            assert!(name.starts_with("rotortwin_"), "{name}");
            assert!(!help.is_empty());
            assert_eq!(
                *kind == Kind::Counter,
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
                "rotortwin_decode_errors_total",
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
