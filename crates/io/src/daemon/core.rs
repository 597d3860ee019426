//! The daemon's core: a pure state machine between the sources and the sinks.
//! A message (topic, payload bytes, receive time) goes in; decoded,
//! windowed and analysed results come out, and the metrics are updated. No
//! network, file or clock: time is the `recv_ns` that comes with each
//! message, so a live run and a replay of its recording give the same
//! results.

use super::config::{Asset, Direction, PayloadFormat, Sensor, Settings};
use super::metrics::Metrics;
use crate::ingest::{DecodeLimits, Decoded, Decoder, JsonV1, SparkplugB, SpeedSample};
use crate::labels;
use rotortwin_model::model::Rotor;
use rotortwin_monitor::monitor::defects::{from_contact, DefectFrequencies};
use rotortwin_monitor::monitor::indicators::{indicators_and_spectrum, IndicatorConfig, Indicators};
use rotortwin_monitor::monitor::pipeline::{Event, SensorPipeline};
use rotortwin_monitor::twin::map::SensitivityMap;
use rotortwin_monitor::twin::AssetTwin;
use serde::Serialize;
use std::collections::HashMap;
use std::sync::Arc;

/// One message as it arrived.
#[derive(Debug, Clone, Copy)]
pub struct Incoming<'a> {
    pub topic: &'a str,
    pub payload: &'a [u8],
    /// When it was received (UTC ns): wall clock live, log time in replay.
    pub recv_ns: i64,
}

/// The indicators of one rotor direction of a window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisReport {
    pub direction: Direction,
    #[serde(flatten)]
    pub indicators: Indicators,
}

/// The per-window result that sinks publish and tests compare.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WindowReport {
    pub asset: String,
    pub sensor: String,
    /// The paper's 1-based node number.
    pub node: usize,
    pub t0_ns: i64,
    pub fs_hz: f64,
    pub samples: usize,
    pub speed_rpm: f64,
    /// "measured" or "fixed" (configured, or the measurement went stale).
    pub speed_source: &'static str,
    pub axes: Vec<AxisReport>,
}

/// A window's accelerations mapped to rotor directions (sign applied), for
/// the twin.
#[derive(Debug, Clone, PartialEq)]
pub struct MappedWindow {
    pub asset: usize,
    pub sensor: usize,
    pub t0_ns: i64,
    pub fs_hz: f64,
    pub accel: Vec<(Direction, Vec<f64>)>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    Window(Box<WindowReport>, Box<MappedWindow>),
    Speed {
        asset: usize,
        speed_rpm: f64,
    },
    /// The twin's result for a window (with its alarm transitions).
    Twin(Box<rotortwin_monitor::twin::TwinStep>),
    /// Alarm transitions not tied to a window (no data, acknowledgements).
    Alarms(Vec<rotortwin_monitor::twin::AlarmEvent>),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Route {
    Sensor(usize, usize),
    Speed(usize),
    /// An operator command for an asset's alarms.
    Command(usize, Verb),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verb {
    Ack,
    Shelve,
}

/// An operator command on `<prefix>/<asset>/alarms/ack` or `/alarms/shelve`
/// (a JSON object; `rotortwin ack` sends the same).
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Command {
    #[serde(default)]
    pub kind: Option<rotortwin_monitor::twin::Kind>,
    #[serde(default)]
    pub severity: Option<rotortwin_monitor::twin::Severity>,
    pub by: String,
    #[serde(default)]
    pub comment: String,
    /// Shelve only: for how long [s].
    #[serde(default)]
    pub duration_s: Option<f64>,
}

struct SensorState {
    cfg: Sensor,
    decoder: Box<dyn Decoder + Send>,
    pipeline: SensorPipeline,
    /// Contact model of the bearing at the sensor's node (or bearing 1).
    bearing: rotortwin_model::model::HertzContact,
    last_recv_ns: Option<i64>,
    last_sample_ns: Option<i64>,
    /// (missing, blocks) counters at the previous window, for per-window loss.
    at_last_window: (u64, u64),
}

struct AssetState {
    cfg: Asset,
    sensors: Vec<SensorState>,
    speed: Option<SpeedSample>,
    speed_decoder: Box<dyn Decoder + Send>,
    indicator: IndicatorConfig,
    last: Vec<Option<WindowReport>>,
}

/// The health summary of one asset (published as JSON, retained).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AssetHealth {
    pub asset: String,
    pub time_ns: i64,
    pub speed_rpm: f64,
    pub speed_source: &'static str,
    pub sensors: Vec<SensorHealth>,
    /// Estimates, conformance and alarms (when the asset has a twin).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub twin: Option<serde_json::Value>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorHealth {
    pub sensor: String,
    pub node: usize,
    /// "ok", "no_data" (nothing yet) or "stale" (nothing for 3 windows).
    pub status: &'static str,
    pub last_recv_ns: Option<i64>,
    pub lag_s: Option<f64>,
    pub blocks: u64,
    pub windows: u64,
    pub missing_blocks: u64,
    pub duplicates: u64,
    pub discontinuities: u64,
    pub last_window: Option<WindowReport>,
}

fn decoder(format: PayloadFormat, limits: DecodeLimits) -> Box<dyn Decoder + Send> {
    match format {
        PayloadFormat::JsonV1 => Box::new(JsonV1 { limits }),
        PayloadFormat::SparkplugB => Box::new(SparkplugB::new(limits)),
    }
}

pub struct Core {
    assets: Vec<AssetState>,
    routes: HashMap<String, Route>,
    pub metrics: Metrics,
    twins: Vec<Option<AssetTwin>>,
}

impl Core {
    pub fn new(s: &Settings) -> Self {
        let mut routes = HashMap::new();
        let mut assets = Vec::new();
        let mut metrics = Metrics::new();
        metrics.set(
            "rotortwin_build_info",
            labels!["version" => env!("CARGO_PKG_VERSION")],
            1.0,
        );
        for (ai, a) in s.assets.iter().enumerate() {
            let rotor = Rotor::from_machine(&a.machine.file);
            let sensors = a
                .sensors
                .iter()
                .enumerate()
                .map(|(si, sc)| {
                    for t in sc.format.topics(&sc.topic) {
                        routes.insert(t, Route::Sensor(ai, si));
                    }
                    let bearing = rotor
                        .bearing_at_or_first(sc.node)
                        .map(|b| b.contact)
                        .expect("a validated machine has bearings");
                    SensorState {
                        cfg: sc.clone(),
                        decoder: decoder(sc.format, s.limits),
                        pipeline: SensorPipeline::new(a.pipeline),
                        bearing,
                        last_recv_ns: None,
                        last_sample_ns: None,
                        at_last_window: (0, 0),
                    }
                })
                .collect::<Vec<_>>();
            if let Some(t) = &a.speed_topic {
                for t in a.speed_format.topics(t) {
                    routes.insert(t, Route::Speed(ai));
                }
            }
            for (verb, name) in [(Verb::Ack, "ack"), (Verb::Shelve, "shelve")] {
                routes.insert(
                    format!("{}/{}/alarms/{name}", s.topic_prefix, a.name),
                    Route::Command(ai, verb),
                );
            }
            let n = sensors.len();
            assets.push(AssetState {
                indicator: IndicatorConfig {
                    group: a.group,
                    foundation: a.foundation,
                    gear_teeth: a.machine.file.gear.gear_teeth,
                    envelope_band_hz: a.envelope_band_hz,
                    search_bins: a.search_bins,
                },
                cfg: a.clone(),
                sensors,
                speed: None,
                speed_decoder: decoder(a.speed_format, s.limits),
                last: vec![None; n],
            });
        }
        let twins = assets.iter().map(|_| None).collect();
        Core {
            assets,
            routes,
            metrics,
            twins,
        }
    }

    /// A core with the twin of each asset that has a map (in asset order).
    pub fn with_twins(s: &Settings, maps: Vec<Option<Arc<SensitivityMap>>>) -> Self {
        let mut core = Core::new(s);
        for (ai, (a, map)) in s.assets.iter().zip(maps).enumerate() {
            let (Some(map), Some(si)) = (map, a.twin_sensor) else {
                continue;
            };
            if !a.twin.enabled {
                continue;
            }
            let node = a.sensors[si].node;
            let lines = rotortwin_monitor::twin::map::lines_at(&a.machine.file, node, map.spec.nominal_rpm());
            let b = rotortwin_monitor::monitor::iso::boundaries_mm_per_s(a.group, a.foundation);
            core.twins[ai] = Some(AssetTwin::new(
                &a.name,
                a.twin.clone(),
                map,
                lines,
                rotortwin_monitor::twin::model::nominal(&a.machine.file),
                (b[1], b[2]),
            ));
        }
        for ai in 0..core.twins.len() {
            core.twin_metrics(ai);
        }
        core
    }

    pub fn twin(&self, asset: usize) -> Option<&AssetTwin> {
        self.twins.get(asset).and_then(Option::as_ref)
    }

    pub fn twin_mut(&mut self, asset: usize) -> Option<&mut AssetTwin> {
        self.twins.get_mut(asset).and_then(Option::as_mut)
    }

    pub fn asset_index(&self, name: &str) -> Option<usize> {
        self.assets.iter().position(|a| a.cfg.name == name)
    }

    /// Time passing (the daemon's tick; every message in a replay): the
    /// twins' no-data checks.
    pub fn tick(&mut self, now_ns: i64) -> Vec<Output> {
        let mut out = Vec::new();
        for ai in 0..self.twins.len() {
            let ev = match &mut self.twins[ai] {
                Some(t) => t.on_time(now_ns),
                None => continue,
            };
            if !ev.is_empty() {
                self.alarm_metrics(&ev);
                self.twin_metrics(ai);
                out.push(Output::Alarms(ev));
            }
        }
        out
    }

    /// Acknowledges alarms of an asset (all kinds/severities when None).
    pub fn acknowledge(
        &mut self,
        asset: usize,
        kind: Option<rotortwin_monitor::twin::Kind>,
        severity: Option<rotortwin_monitor::twin::Severity>,
        by: &str,
        comment: &str,
        now_ns: i64,
    ) -> Vec<rotortwin_monitor::twin::AlarmEvent> {
        let ev = match self.twin_mut(asset) {
            Some(t) => t.acknowledge(kind, severity, by, comment, now_ns),
            None => return Vec::new(),
        };
        self.alarm_metrics(&ev);
        self.twin_metrics(asset);
        ev
    }

    /// The retained alarm state of an asset (published on
    /// `<prefix>/<asset>/alarms`).
    pub fn alarm_state(&self, ai: usize, now_ns: i64) -> Option<serde_json::Value> {
        let t = self.twin(ai)?;
        let alarms: Vec<serde_json::Value> = t
            .alarms()
            .iter()
            .map(|(k, sv, a)| {
                serde_json::json!({
                    "kind": k, "severity": sv, "state": a.state, "active": a.active(),
                    "condition": a.condition, "raised_ns": a.raised_ns, "cleared_ns": a.cleared_ns,
                    "shelved_until_ns": a.shelved_until_ns, "suppressed": a.suppressed,
                    "last_ack": a.last_ack, "value": a.value, "limit": a.cfg.limit,
                })
            })
            .collect();
        Some(serde_json::json!({
            "asset": t.asset, "time_ns": now_ns, "estimates": t.estimates(),
            "conformance_pass_ratio": Some(t.pass_ratio()).filter(|v| v.is_finite()),
            "windows": t.windows, "alarms": alarms,
        }))
    }

    /// Every twin's state, for the state directory.
    pub fn snapshots(&self) -> Vec<(String, rotortwin_monitor::twin::Snapshot)> {
        self.twins
            .iter()
            .flatten()
            .map(|t| (t.asset.clone(), t.snapshot()))
            .collect()
    }

    /// Restores twins' states by asset name; unknown assets are ignored.
    pub fn restore(&mut self, snaps: Vec<(String, rotortwin_monitor::twin::Snapshot)>) {
        for (name, snap) in snaps {
            if let Some(ai) = self.asset_index(&name) {
                if let Some(t) = self.twin_mut(ai) {
                    t.restore(snap);
                }
                self.twin_metrics(ai);
            }
        }
    }

    fn alarm_metrics(&mut self, ev: &[rotortwin_monitor::twin::AlarmEvent]) {
        for e in ev {
            let tr = serde_json::to_value(e.transition)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default();
            self.metrics.inc(
                "rotortwin_alarm_transitions_total",
                labels!["asset" => e.asset.clone(), "kind" => e.kind.label(), "severity" => e.severity.label(), "transition" => tr],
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

    fn twin_metrics(&mut self, ai: usize) {
        let Some(t) = self.twins.get(ai).and_then(Option::as_ref) else {
            return;
        };
        let asset = t.asset.clone();
        let est = t.estimates();
        let m = &mut self.metrics;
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
            m.set(
                "rotortwin_estimate",
                labels!["asset" => asset.clone(), "parameter" => p],
                v,
            );
            m.set(
                "rotortwin_estimate_sigma",
                labels!["asset" => asset.clone(), "parameter" => p],
                sg,
            );
        }
        for (k, sv, a) in t.alarms() {
            let l = labels!["asset" => asset.clone(), "kind" => k.label(), "severity" => sv.label()];
            m.set(
                "rotortwin_alarm_active",
                l.clone(),
                if a.active() { 1.0 } else { 0.0 },
            );
            m.set(
                "rotortwin_alarm_unacknowledged",
                l,
                if a.unacknowledged() { 1.0 } else { 0.0 },
            );
        }
        if let Some(c) = t.last_step().and_then(|s| s.conformance.as_ref()) {
            for ch in &c.checks {
                let l = labels!["asset" => asset.clone(), "check" => ch.name];
                m.set("rotortwin_conformance_ratio", l.clone(), ch.ratio);
                m.set("rotortwin_conformance_pass", l, if ch.pass { 1.0 } else { 0.0 });
            }
        }
    }

    /// Every topic to subscribe to.
    pub fn topics(&self) -> Vec<String> {
        let mut t: Vec<String> = self.routes.keys().cloned().collect();
        t.sort();
        t
    }

    /// The speed in use at `now_ns` and where it came from.
    fn speed(a: &AssetState, now_ns: i64) -> (f64, &'static str) {
        match a.speed {
            Some(s) if now_ns.abs_diff(s.t_ns) <= a.cfg.speed_stale_ns.max(0) as u64 => {
                (s.speed_rpm, "measured")
            }
            _ => (a.cfg.fixed_rpm, "fixed"),
        }
    }

    fn outcome(&mut self, outcome: &str) {
        self.metrics.inc(
            "rotortwin_ingest_messages_total",
            labels!["outcome" => outcome],
            1.0,
        );
    }

    /// Handles one message. Bad input is counted and skipped; it never
    /// panics and never disturbs the state of other sensors.
    pub fn handle(&mut self, m: Incoming<'_>) -> Vec<Output> {
        let Some(&route) = self.routes.get(m.topic) else {
            self.outcome("unknown_topic");
            return Vec::new();
        };
        match route {
            Route::Speed(ai) => self.handle_speed(ai, m),
            Route::Sensor(ai, si) => self.handle_sensor(ai, si, m),
            Route::Command(ai, verb) => self.handle_command(ai, verb, m),
        }
    }

    /// An operator command: acknowledge, or shelve for a while. Handled
    /// here, not in the event loop, so that a replay of a recording applies
    /// the recorded commands as the live run did.
    fn handle_command(&mut self, ai: usize, verb: Verb, m: Incoming<'_>) -> Vec<Output> {
        let asset = self.assets[ai].cfg.name.clone();
        let cmd: Command = match serde_json::from_slice(m.payload) {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!(topic = m.topic, error = %e, "alarm command rejected");
                self.metrics.inc(
                    "rotortwin_decode_errors_total",
                    labels!["asset" => asset, "reason" => "command"],
                    1.0,
                );
                return Vec::new();
            }
        };
        let now = m.recv_ns;
        let events = match verb {
            Verb::Ack => {
                tracing::info!(asset, by = %cmd.by, kind = ?cmd.kind, severity = ?cmd.severity, comment = %cmd.comment, "acknowledgement");
                self.acknowledge(ai, cmd.kind, cmd.severity, &cmd.by, &cmd.comment, now)
            }
            Verb::Shelve => {
                let (Some(k), Some(sv), Some(d)) = (cmd.kind, cmd.severity, cmd.duration_s) else {
                    tracing::warn!(topic = m.topic, "shelve needs kind, severity and duration_s");
                    return Vec::new();
                };
                let Some(until) = AssetTwin::shelve_until(now, d) else {
                    tracing::warn!(
                        topic = m.topic,
                        duration_s = d,
                        max_s = rotortwin_monitor::twin::MAX_SHELVE_S,
                        "shelve duration_s out of range"
                    );
                    return Vec::new();
                };
                tracing::info!(asset, by = %cmd.by, kind = ?k, severity = ?sv, duration_s = d, "shelved");
                let ev = match self.twin_mut(ai) {
                    Some(t) => t.shelve(k, sv, until, now),
                    None => return Vec::new(),
                };
                self.alarm_metrics(&ev);
                self.twin_metrics(ai);
                ev
            }
        };
        if events.is_empty() {
            Vec::new()
        } else {
            vec![Output::Alarms(events)]
        }
    }

    fn decode_error(&mut self, ai: usize, reason: &'static str) {
        self.outcome("decode_error");
        let asset = self.assets[ai].cfg.name.clone();
        self.metrics.inc(
            "rotortwin_decode_errors_total",
            labels!["asset" => asset, "reason" => reason],
            1.0,
        );
    }

    fn handle_speed(&mut self, ai: usize, m: Incoming<'_>) -> Vec<Output> {
        let decoded = self.assets[ai].speed_decoder.decode(m.topic, m.payload);
        match decoded {
            Ok(Decoded::Speed(s)) => {
                self.outcome("accepted");
                let a = &mut self.assets[ai];
                a.speed = Some(s);
                let asset = a.cfg.name.clone();
                self.metrics.inc(
                    "rotortwin_speed_readings_total",
                    labels!["asset" => asset.clone()],
                    1.0,
                );
                self.metrics.set(
                    "rotortwin_shaft_speed_hertz",
                    labels!["asset" => asset],
                    s.speed_rpm / 60.0,
                );
                vec![Output::Speed {
                    asset: ai,
                    speed_rpm: s.speed_rpm,
                }]
            }
            Ok(Decoded::Control) => {
                self.outcome("control");
                Vec::new()
            }
            Ok(Decoded::Accel(_)) => {
                self.decode_error(ai, "not_speed");
                Vec::new()
            }
            Err(e) => {
                tracing::debug!(asset = %self.assets[ai].cfg.name, topic = m.topic, error = %e, "speed payload rejected");
                self.decode_error(ai, e.reason());
                Vec::new()
            }
        }
    }

    fn handle_sensor(&mut self, ai: usize, si: usize, m: Incoming<'_>) -> Vec<Output> {
        let decoded = self.assets[ai].sensors[si].decoder.decode(m.topic, m.payload);
        let block = match decoded {
            Ok(Decoded::Accel(b)) => b,
            Ok(Decoded::Control) => {
                self.outcome("control");
                return Vec::new();
            }
            Ok(Decoded::Speed(_)) => {
                self.decode_error(ai, "not_accel");
                return Vec::new();
            }
            Err(e) => {
                tracing::debug!(asset = %self.assets[ai].cfg.name, topic = m.topic, error = %e, "payload rejected");
                self.decode_error(ai, e.reason());
                return Vec::new();
            }
        };
        let a = &mut self.assets[ai];
        let asset = a.cfg.name.clone();
        let s = &mut a.sensors[si];
        let node = s.cfg.node.to_string();
        if block.sensor != s.cfg.id {
            // A block from another sensor on this topic: never mix streams.
            self.metrics.inc(
                "rotortwin_ingest_messages_total",
                labels!["outcome" => "sensor_mismatch"],
                1.0,
            );
            return Vec::new();
        }
        self.metrics.inc(
            "rotortwin_ingest_messages_total",
            labels!["outcome" => "accepted"],
            1.0,
        );
        let n = block.len();
        let end_ns = block.end_ns();
        s.last_recv_ns = Some(m.recv_ns);
        s.last_sample_ns = Some(end_ns);
        self.metrics.set(
            "rotortwin_ingest_lag_seconds",
            labels!["asset" => asset.clone(), "node" => node.clone()],
            m.recv_ns.saturating_sub(end_ns) as f64 * 1e-9,
        );
        let events = s.pipeline.push(block);
        let node_num = s.cfg.node;
        let mut out = Vec::new();
        let al = || labels!["asset" => asset.clone(), "node" => node.clone()];
        let mut accepted = true;
        for e in events {
            match e {
                Event::Duplicate { .. } => {
                    accepted = false;
                    let mut l = al();
                    l.push(("outcome", "duplicate".into()));
                    self.metrics.inc("rotortwin_ingest_blocks_total", l, 1.0);
                }
                Event::Reordered { .. } => {
                    let mut l = al();
                    l.push(("outcome", "reordered".into()));
                    self.metrics.inc("rotortwin_ingest_blocks_total", l, 1.0);
                }
                Event::Gap { missing } => {
                    tracing::info!(asset = %asset, node = node_num, missing, "blocks lost");
                    self.metrics
                        .inc("rotortwin_ingest_missing_blocks_total", al(), missing as f64);
                }
                Event::Discontinuity { seq, jump_ns } => {
                    tracing::info!(asset = %asset, node = node_num, seq, jump_ns, "time discontinuity; window restarted");
                    self.metrics
                        .inc("rotortwin_ingest_discontinuities_total", al(), 1.0);
                }
                Event::Window(w) => {
                    let started = std::time::Instant::now();
                    let (speed_rpm, source) = Self::speed(&self.assets[ai], w.t0_ns);
                    let a = &self.assets[ai];
                    let s = &a.sensors[si];
                    let shaft_hz = speed_rpm / 60.0;
                    let defects: DefectFrequencies = from_contact(&s.bearing, shaft_hz);
                    let mut axes = Vec::new();
                    let mut accel = Vec::new();
                    // Each axis' spectrum, kept for the twin (it reads its
                    // features from the same spectra).
                    let mut spectra = Vec::new();
                    for map in &s.cfg.axes {
                        let Some(x) = &w.axes[map.sensor_axis] else {
                            continue;
                        };
                        let x: Vec<f64> = x.iter().map(|v| v * map.sign).collect();
                        let (ind, spec) =
                            indicators_and_spectrum(&x, w.fs_hz, shaft_hz, &defects, &a.indicator);
                        axes.push(AxisReport {
                            direction: map.direction,
                            indicators: ind,
                        });
                        accel.push((map.direction, x));
                        spectra.push(spec);
                    }
                    let report = WindowReport {
                        asset: asset.clone(),
                        sensor: s.cfg.id.clone(),
                        node: s.cfg.node,
                        t0_ns: w.t0_ns,
                        fs_hz: w.fs_hz,
                        samples: w.axes.iter().flatten().map(Vec::len).next().unwrap_or(0),
                        speed_rpm,
                        speed_source: source,
                        axes,
                    };
                    self.window_metrics(&report, started.elapsed().as_secs_f64());
                    self.assets[ai].last[si] = Some(report.clone());
                    if self.assets[ai].cfg.twin_sensor == Some(si) && self.twins[ai].is_some() {
                        let c = self.assets[ai].sensors[si].pipeline.counters;
                        let (m0, b0) = self.assets[ai].sensors[si].at_last_window;
                        self.assets[ai].sensors[si].at_last_window = (c.missing_blocks, c.blocks);
                        // The samples, spectrum and RMS of a rotor direction.
                        let get = |d: Direction| {
                            let i = accel.iter().position(|(dd, _)| *dd == d)?;
                            Some(rotortwin_monitor::twin::Axis {
                                samples: accel[i].1.as_slice(),
                                spectrum: &spectra[i],
                                rms_m_per_s2: report.axes[i].indicators.acceleration_rms_m_per_s2,
                            })
                        };
                        let vmax = report
                            .axes
                            .iter()
                            .map(|a| a.indicators.velocity_rms_m_per_s)
                            .fold(0.0, f64::max);
                        if let (Some(x), Some(y)) = (get(Direction::X), get(Direction::Y)) {
                            let twin_started = std::time::Instant::now();
                            let twin = self.twins[ai].as_mut().expect("checked");
                            let step = twin.on_window(rotortwin_monitor::twin::TwinWindow {
                                t0_ns: w.t0_ns,
                                x,
                                y,
                                fs_hz: w.fs_hz,
                                speed_rpm,
                                velocity_rms_m_per_s: vmax,
                                lost_blocks: c.missing_blocks - m0,
                                received_blocks: c.blocks - b0,
                                recv_ns: m.recv_ns,
                            });
                            self.metrics.set(
                                "rotortwin_twin_lag_seconds",
                                labels!["asset" => asset.clone()],
                                twin_started.elapsed().as_secs_f64(),
                            );
                            if tracing::enabled!(tracing::Level::DEBUG) {
                                let failed: Vec<String> = step
                                    .conformance
                                    .iter()
                                    .flat_map(|c| c.checks.iter())
                                    .filter(|c| !c.pass)
                                    .map(|c| format!("{}={:.3}/{:.3}", c.name, c.measured, c.predicted))
                                    .collect();
                                tracing::debug!(
                                    asset = %asset,
                                    t0_ns = w.t0_ns,
                                    clearance_um = step.estimates.clearance_um.value,
                                    clearance_sigma_um = step.estimates.clearance_um.sigma,
                                    eccentricity_m = step.estimates.eccentricity_m.value,
                                    fault = ?step.sensor_fault,
                                    failed = ?failed,
                                    "twin step"
                                );
                            }
                            self.alarm_metrics(&step.events);
                            self.twin_metrics(ai);
                            out.push(Output::Twin(Box::new(step)));
                        }
                    }
                    out.push(Output::Window(
                        Box::new(report),
                        Box::new(MappedWindow {
                            asset: ai,
                            sensor: si,
                            t0_ns: w.t0_ns,
                            fs_hz: w.fs_hz,
                            accel,
                        }),
                    ));
                }
            }
        }
        if accepted {
            let mut l = al();
            l.push(("outcome", "accepted".into()));
            self.metrics.inc("rotortwin_ingest_blocks_total", l, 1.0);
            self.metrics.inc("rotortwin_ingest_samples_total", al(), n as f64);
        }
        out
    }

    fn window_metrics(&mut self, r: &WindowReport, cpu_s: f64) {
        let m = &mut self.metrics;
        let an = labels!["asset" => r.asset.clone(), "node" => r.node];
        m.inc("rotortwin_windows_total", an.clone(), 1.0);
        m.set(
            "rotortwin_window_processing_seconds",
            labels!["asset" => r.asset.clone()],
            cpu_s,
        );
        m.set(
            "rotortwin_shaft_speed_hertz",
            labels!["asset" => r.asset.clone()],
            r.speed_rpm / 60.0,
        );
        for ax in &r.axes {
            let l = || {
                let mut l = an.clone();
                l.push(("axis", ax.direction.label().to_string()));
                l
            };
            let i = &ax.indicators;
            m.set(
                "rotortwin_acceleration_rms_meters_per_second_squared",
                l(),
                i.acceleration_rms_m_per_s2,
            );
            m.set(
                "rotortwin_velocity_rms_meters_per_second",
                l(),
                i.velocity_rms_m_per_s,
            );
            m.set("rotortwin_iso20816_zone", l(), i.iso_zone.number() as f64);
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
                let mut ll = l();
                ll.push(("line", line.to_string()));
                m.set(
                    "rotortwin_line_amplitude_meters_per_second_squared",
                    ll.clone(),
                    amp,
                );
                if let Some(env) = env {
                    m.set("rotortwin_envelope_amplitude_meters_per_second_squared", ll, env);
                }
            }
        }
    }

    /// Counters of the per-sensor pipelines, for the health JSON.
    pub fn health(&self, now_ns: i64) -> Vec<AssetHealth> {
        self.assets
            .iter()
            .enumerate()
            .map(|(ai, a)| {
                let (speed_rpm, speed_source) = Self::speed(a, now_ns);
                AssetHealth {
                    asset: a.cfg.name.clone(),
                    time_ns: now_ns,
                    speed_rpm,
                    speed_source,
                    sensors: a
                        .sensors
                        .iter()
                        .zip(&a.last)
                        .map(|(s, last)| {
                            let c = s.pipeline.counters;
                            // Stale: nothing for three windows at the sensor's
                            // own rate (and at least 3 s).
                            let window_ns = match s.pipeline.fs_hz() {
                                fs if fs > 0.0 => (a.cfg.pipeline.window_samples as f64 / fs * 1e9) as i64,
                                _ => 0,
                            };
                            let status = match s.last_recv_ns {
                                None => "no_data",
                                Some(t) if now_ns.saturating_sub(t) > 3 * window_ns.max(1_000_000_000) => {
                                    "stale"
                                }
                                Some(_) => "ok",
                            };
                            SensorHealth {
                                sensor: s.cfg.id.clone(),
                                node: s.cfg.node,
                                status,
                                last_recv_ns: s.last_recv_ns,
                                lag_s: s
                                    .last_recv_ns
                                    .zip(s.last_sample_ns)
                                    .map(|(r, t)| (r - t) as f64 * 1e-9),
                                blocks: c.blocks,
                                windows: c.windows,
                                missing_blocks: c.missing_blocks,
                                duplicates: c.duplicates,
                                discontinuities: c.discontinuities,
                                last_window: last.clone(),
                            }
                        })
                        .collect(),
                    twin: self.alarm_state(ai, now_ns),
                }
            })
            .collect()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::daemon::config;
    use std::f64::consts::PI;
    use std::path::Path;

    pub(crate) fn settings() -> Settings {
        let text = r#"
[[asset]]
name = "mill-1"
machine = "szlh420.toml"
[asset.speed]
topic = "plant/mill-1/speed"
[asset.analysis]
window_samples = 1024
overlap = 0.0
[[asset.sensor]]
id = "A302-0017"
topic = "bs951/A302-0017/accel"
node = 2
axes = { x = "+x", y = "-y" }
"#;
        config::parse(
            text,
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/x.toml"),
        )
        .unwrap()
    }

    fn block_json(seq: u64, n: usize, amp: f64) -> String {
        let fs = 2560.0;
        let t0 = (seq as f64 * n as f64 / fs * 1e9) as i64;
        let x: Vec<String> = (0..n)
            .map(|i| {
                let t = (seq as usize * n + i) as f64 / fs;
                format!("{:.12}", amp * (2.0 * PI * 160.0 * t).sin())
            })
            .collect();
        format!(
            r#"{{"sensor":"A302-0017","seq":{seq},"t0_ns":{t0},"fs_hz":2560.0,"unit":"m/s2","x":[{0}],"y":[{0}]}}"#,
            x.join(",")
        )
    }

    fn feed(core: &mut Core, topic: &str, payload: &str) -> Vec<Output> {
        core.handle(Incoming {
            topic,
            payload: payload.as_bytes(),
            recv_ns: 0,
        })
    }

    #[test]
    fn good_blocks_should_give_windows_with_mapped_signs_and_metrics() {
        let mut core = Core::new(&settings());
        let mut windows = Vec::new();
        for seq in 0..8 {
            for o in feed(&mut core, "bs951/A302-0017/accel", &block_json(seq, 256, 2.0)) {
                if let Output::Window(r, m) = o {
                    windows.push((r, m));
                }
            }
        }
        assert_eq!(windows.len(), 2);
        let (r, m) = &windows[0];
        assert_eq!((r.node, r.samples, r.speed_source), (2, 1024, "fixed"));
        // y is mapped to -y: the mapped samples are the negated x samples.
        assert_eq!(m.accel[1].1[5], -m.accel[0].1[5]);
        let rms = r.axes[0].indicators.acceleration_rms_m_per_s2;
        assert!((rms / (2.0 / 2f64.sqrt()) - 1.0).abs() < 1e-3, "{rms}");
        let mt = &core.metrics;
        assert_eq!(
            mt.get("rotortwin_windows_total", &[("asset", "mill-1"), ("node", "2")]),
            Some(2.0)
        );
        assert_eq!(
            mt.get("rotortwin_ingest_messages_total", &[("outcome", "accepted")]),
            Some(8.0)
        );
    }

    #[test]
    fn bad_input_should_be_counted_by_reason_without_disturbing_good_data() {
        let mut core = Core::new(&settings());
        let t = "bs951/A302-0017/accel";
        let good: Vec<String> = (0..8).map(|s| block_json(s, 256, 1.0)).collect();
        let bad = [
            ("{oops", "malformed"),
            (
                r#"{"sensor":"A302-0017","seq":"x","t0_ns":0,"fs_hz":1.0,"unit":"g","x":[1]}"#,
                "schema",
            ),
            (
                r#"{"sensor":"A302-0017","seq":1,"t0_ns":0,"fs_hz":0.0,"unit":"g","x":[1]}"#,
                "bad_sample_rate",
            ),
            (
                r#"{"sensor":"A302-0017","seq":1,"t0_ns":0,"fs_hz":-5.0,"unit":"g","x":[1]}"#,
                "bad_sample_rate",
            ),
            (
                r#"{"sensor":"A302-0017","seq":1,"t0_ns":0,"fs_hz":5.0,"unit":"g","x":[1,2],"y":[1]}"#,
                "unequal_axes",
            ),
            (
                r#"{"sensor":"A302-0017","seq":1,"t0_ns":0,"fs_hz":5.0,"unit":"g","x":[1e999]}"#,
                "malformed",
            ),
        ];
        let mut clean = Core::new(&settings());
        let mut expect = Vec::new();
        for g in &good {
            expect.extend(feed(&mut clean, t, g));
        }
        let mut got = Vec::new();
        for (i, g) in good.iter().enumerate() {
            if let Some((b, _)) = bad.get(i % bad.len()) {
                got.extend(feed(&mut core, t, b));
            }
            got.extend(feed(&mut core, t, g));
            // Duplicates and an unknown topic between the good blocks.
            got.extend(feed(&mut core, t, g));
            got.extend(feed(&mut core, "nobody/listens/here", g));
        }
        assert_eq!(got, expect, "bad input changed the good results");
        let m = &core.metrics;
        for (_, reason) in bad {
            assert!(
                m.get(
                    "rotortwin_decode_errors_total",
                    &[("asset", "mill-1"), ("reason", reason)]
                )
                .unwrap_or(0.0)
                    >= 1.0,
                "{reason} not counted"
            );
        }
        assert_eq!(
            m.get("rotortwin_ingest_messages_total", &[("outcome", "unknown_topic")]),
            Some(8.0)
        );
        assert_eq!(
            m.get(
                "rotortwin_ingest_blocks_total",
                &[("asset", "mill-1"), ("node", "2"), ("outcome", "duplicate")]
            ),
            Some(8.0)
        );
    }

    #[test]
    fn a_measured_speed_should_be_used_until_it_goes_stale() {
        let mut core = Core::new(&settings());
        feed(&mut core, "plant/mill-1/speed", r#"{"t_ns":0,"speed_rpm":290.0}"#);
        let mut w = Vec::new();
        for seq in 0..120 {
            for o in feed(&mut core, "bs951/A302-0017/accel", &block_json(seq, 256, 1.0)) {
                if let Output::Window(r, _) = o {
                    w.push((r.t0_ns, r.speed_rpm, r.speed_source));
                }
            }
        }
        // 12 s of data in windows of 0.4 s; the reading at t = 0 goes stale after 10 s.
        assert_eq!(w[0].1, 290.0);
        assert_eq!(w[0].2, "measured");
        let last = w.last().unwrap();
        assert!(
            last.0 > 10_000_000_000 && last.1 == 300.0 && last.2 == "fixed",
            "{last:?}"
        );
    }

    #[test]
    fn a_sparkplug_speed_topic_should_also_receive_its_birth_certificate() {
        let text = r#"
[[asset]]
name = "mill-1"
machine = "szlh420.toml"
[asset.speed]
topic = "spBv1.0/plant/DDATA/edge-1/speed-1"
format = "sparkplug-b"
[[asset.sensor]]
id = "A302-0017"
topic = "bs951/A302-0017/accel"
node = 2
axes = { x = "+x", y = "-y" }
"#;
        let s = config::parse(
            text,
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/x.toml"),
        )
        .unwrap();
        let t = Core::new(&s).topics();
        assert!(
            t.contains(&"spBv1.0/plant/DDATA/edge-1/speed-1".to_string()),
            "{t:?}"
        );
        assert!(
            t.contains(&"spBv1.0/plant/DBIRTH/edge-1/speed-1".to_string()),
            "{t:?}"
        );
        assert!(t.contains(&"rotortwin/mill-1/alarms/ack".to_string()), "{t:?}");
    }
}
