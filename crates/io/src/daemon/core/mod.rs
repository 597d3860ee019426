//! The daemon's core: a pure state machine between the sources and the
//! sinks, in the manner of rumqttc's `MqttState`. An [`Input`] goes in with
//! the time as a value; the [`Action`]s to carry out come back, and the
//! shell (live: `run`; recordings: `replay`) carries them out. Nothing here
//! touches the network, a file or the wall clock, and nothing reaches back
//! into the core from outside: a live run and a replay of its recording give
//! the same results.
//!
//! By concern: [`sensor`] (decode, pipeline, indicators, the twin's step),
//! [`commands`] (operator acknowledgements and shelves), [`health`] (the
//! typed health and alarm state), and `super::events` (each event's log
//! line and metrics).

pub mod auth;
mod commands;
pub use commands::Command;
pub mod health;
mod sensor;
mod split;
use split::split_of;
mod sparkplug;
#[cfg(test)]
pub(crate) mod tests;

use super::config::{Asset, Commissioning, Sensor, Settings};
use super::events::{AlarmTransitioned, InternalEvent, PayloadKind, PayloadRejected, Started, TwinGauges};
use super::metrics::Metrics;
use super::twin::SplitMaps;
use crate::clock::Stopwatch;
use crate::ingest::{DecodeLimits, Decoder, SpeedSample};
use health::{AlarmState, AssetHealth};
use rotortwin_codec::PayloadFormat;
use rotortwin_model::model::{HertzContact, Rotor};
use rotortwin_monitor::monitor::indicators::{IndicatorConfig, Indicators};
use rotortwin_monitor::monitor::mounting::Direction;
use rotortwin_monitor::monitor::mounting::Location;
use rotortwin_monitor::monitor::pipeline::SensorPipeline;
use rotortwin_monitor::twin::live::LivePredictor;
use rotortwin_monitor::twin::map::SensitivityMap;
use rotortwin_monitor::twin::model::{Probe, RunSpec};
use rotortwin_monitor::twin::schedule::Schedule;
use rotortwin_monitor::twin::settings::Prediction;
use rotortwin_monitor::twin::{AlarmEvent, AssetTwin, Snapshot, TwinStep};
use serde::Serialize;
use std::collections::HashMap;
use std::sync::Arc;

/// The recording's channel of the daemon's clock steps (JSON
/// `{"delta_ns": N}`), which a replay hands to the core as
/// [`Input::ClockStep`].
pub const CLOCK_STEP_TOPIC: &str = "_rotortwin/clock_step";

/// The recording's marker of a command the core refused (`{"topic",
/// "reason", "bytes"}`): the recording keeps the verdict on every command,
/// the taken ones as themselves. A replay passes over it.
pub const COMMAND_REFUSED_TOPIC: &str = "_rotortwin/command_refused";

/// One message as it arrived.
#[derive(Debug, Clone, Copy)]
pub struct Incoming<'a> {
    pub topic: &'a str,
    pub payload: &'a [u8],
    /// When it was received (UTC ns): wall clock live, log time in replay.
    pub recv_ns: i64,
    /// Delivered as a retained message (live only; a recording keeps no
    /// retained command: see [`Core::records`]).
    pub retain: bool,
}

/// What the core is told. Time comes with each input.
#[derive(Debug, Clone, Copy)]
pub enum Input<'a> {
    /// The shell is up: publish the (restored) retained alarm state.
    Start,
    /// A message from a source.
    Message(Incoming<'a>),
    /// Time passing: the twins' no-data checks (replay sends one after every
    /// message).
    Tick,
    /// The health interval: the no-data checks, then each asset's retained
    /// health.
    Health,
    /// The clock the shell reads stepped by `delta_ns` against the
    /// monotonic clock (an NTP step, a manual `date`): every later time is
    /// on the new clock. Recorded, so a replay steps where the run did.
    ClockStep { delta_ns: i64 },
}

/// What the shell is to do, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// A window's indicators (the windows sink, the replay summary).
    Window(Box<WindowReport>),
    /// The twin's result for a window.
    Twin(Box<TwinStep>),
    /// An alarm transition, to publish on `topic` (not retained).
    AlarmTransition { topic: String, event: AlarmEvent },
    /// A retained state message.
    Publish { topic: String, retain: bool, body: Body },
    /// Save the twins' state, so a restart resumes it.
    PersistState(Vec<(String, Snapshot)>),
    /// A Sparkplug B command to an edge node (a rebirth request): published
    /// at QoS 0, not retained, as Sparkplug 3.0 requires of an NCMD.
    Sparkplug { topic: String, payload: Vec<u8> },
    /// An alarm event came back from the broker on an events topic with
    /// its `event_seq` (the outbox tells whether it is one of ours).
    EventEchoed { seq: u64, payload: Vec<u8> },
    /// The broker holds an offline STATE for this Sparkplug host while it
    /// runs (an old connection's will, delivered late): the shell
    /// publishes the online STATE again, as Sparkplug 3.0 asks of a host.
    HostStateOffline,
}

/// Where an asset's alarm events are published (and come back from).
fn events_topic(prefix: &str, asset: &str) -> String {
    format!("{prefix}/{asset}/alarms/events")
}

/// An event back from the broker: its number, if it has one (events of a
/// daemon before numbering, or a stranger's, are ignored). Retained or
/// not, it says only that the broker holds it.
fn event_echo(m: Incoming<'_>) -> Option<Action> {
    #[derive(serde::Deserialize)]
    struct Numbered {
        event_seq: u64,
    }
    let n: Numbered = serde_json::from_slice(m.payload).ok()?;
    Some(Action::EventEchoed {
        seq: n.event_seq,
        payload: m.payload.to_vec(),
    })
}

/// Whether a Sparkplug STATE payload (`{"online": bool, "timestamp": ms}`)
/// says offline.
fn host_state_offline(payload: &[u8]) -> bool {
    #[derive(serde::Deserialize)]
    struct State {
        online: bool,
    }
    serde_json::from_slice::<State>(payload).is_ok_and(|s| !s.online)
}

/// A typed message body, serialised at the edge ([`Body::to_json`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Body {
    AlarmState(Box<AlarmState>),
    Health(Box<AssetHealth>),
}

impl Body {
    pub fn to_json(&self) -> Vec<u8> {
        serde_json::to_vec(self).unwrap_or_default()
    }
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

/// One sensor's place in its stream, saved with every group commit
/// (`<state_dir>/sequences.json`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SequencePoint {
    pub asset: String,
    pub sensor: String,
    pub resume: rotortwin_monitor::monitor::pipeline::Resume,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Route {
    Sensor(usize, usize),
    Speed(usize),
    /// An operator command for an asset's alarms.
    Command(usize, commands::Verb),
    /// The asset's own alarm events, back from the broker: the proof that
    /// the broker has them (the shell's outbox confirms them).
    EventEcho,
    /// The daemon's own Sparkplug host STATE (`mqtt.sparkplug_host_id`).
    HostState,
}

struct SensorState {
    cfg: Sensor,
    decoder: Box<dyn Decoder + Send>,
    pipeline: SensorPipeline,
    /// Contact model of the bearing at the sensor's node (or bearing 1).
    bearing: HertzContact,
    last_recv_ns: Option<i64>,
    last_sample_ns: Option<i64>,
    /// Sparkplug B: whether the device is born and not dead since (None
    /// before its first birth or death, and for JSON streams).
    online: Option<bool>,
    /// (missing, blocks) counters at the previous window, for per-window loss.
    at_last_window: (u64, u64),
    /// Its capture schedule (the health's `late` and `stale`).
    schedule: Schedule,
    last_window: Option<WindowReport>,
}

struct AssetState {
    cfg: Asset,
    sensors: Vec<SensorState>,
    speed: Option<SpeedSample>,
    speed_decoder: Box<dyn Decoder + Send>,
    indicator: IndicatorConfig,
    twin: Option<AssetTwin>,
}

impl AssetState {
    /// The speed in use at `now_ns` and where it came from.
    fn speed(&self, now_ns: i64) -> (f64, &'static str) {
        match self.speed {
            Some(s) if now_ns.abs_diff(s.t_ns) <= self.cfg.speed_stale_ns.max(0) as u64 => {
                (s.speed_rpm, "measured")
            }
            _ => (self.cfg.fixed_rpm, "fixed"),
        }
    }
}

fn decoder(format: PayloadFormat, limits: DecodeLimits) -> Box<dyn Decoder + Send> {
    rotortwin_codec::decoder(format, limits)
}

pub struct Core {
    assets: Vec<AssetState>,
    routes: HashMap<String, Route>,
    metrics: Metrics,
    topic_prefix: String,
    /// Measures compute time (the window and twin-lag gauges); injected so
    /// the core reads no clock of its own.
    stopwatch: Stopwatch,
    /// How operator commands are checked.
    commands: commands::Policy,
    /// Why the last command handled was refused; None when it was taken
    /// (it is recorded only then, and the verdict otherwise).
    last_command_refused: Option<&'static str>,
    /// The Sparkplug B edge nodes of the streams.
    sparkplug: sparkplug::Host,
    /// Carry out no alarm transition ([`Core::measuring_only`]).
    measuring_only: bool,
}

impl Core {
    /// A core without twins, timing its work with the monotonic clock.
    pub fn new(s: &Settings) -> Self {
        let mut routes = HashMap::new();
        let mut streams = Vec::new();
        let assets = s
            .assets
            .iter()
            .enumerate()
            .map(|(ai, a)| Self::asset_state(s, ai, a, &mut routes, &mut streams))
            .collect();
        if let Some(id) = s.mqtt.as_ref().and_then(|m| m.sparkplug_host_id.as_ref()) {
            routes.insert(format!("spBv1.0/STATE/{id}"), Route::HostState);
        }
        let mut metrics = Metrics::new();
        Started {
            version: env!("CARGO_PKG_VERSION"),
        }
        .emit(&mut metrics);
        Core {
            assets,
            routes,
            metrics,
            topic_prefix: s.topic_prefix.clone(),
            stopwatch: Stopwatch::monotonic(),
            commands: commands::Policy::Verify(auth::Verifier::new(
                s.commands.keys.0.clone(),
                s.commands.max_age_s,
            )),
            last_command_refused: None,
            sparkplug: sparkplug::Host::new(&streams),
            measuring_only: false,
        }
    }

    /// A core that only measures, for a replay whose windows are all it is
    /// for (commissioning's baseline, replayed by an uncommissioned twin):
    /// its alarms' transitions are carried out nowhere: not logged,
    /// counted, published or persisted. The twins run as in any core,
    /// alarm state machines included, so what they measure is the same.
    pub fn measuring_only(mut self) -> Self {
        self.measuring_only = true;
        self
    }

    /// An asset's state; its routes go into `routes`, and those of its
    /// Sparkplug streams into `streams` as well.
    fn asset_state(
        s: &Settings,
        ai: usize,
        a: &Asset,
        routes: &mut HashMap<String, Route>,
        streams: &mut Vec<(String, Route)>,
    ) -> AssetState {
        let rotor = Rotor::from_machine(&a.machine.file);
        let sensors = a
            .sensors
            .iter()
            .enumerate()
            .map(|(si, sc)| {
                for t in sc.format.topics(&sc.topic) {
                    if sc.format == PayloadFormat::SparkplugB {
                        streams.push((t.clone(), Route::Sensor(ai, si)));
                    }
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
                    online: None,
                    at_last_window: (0, 0),
                    schedule: Schedule::new(sc.schedule, a.twin.no_data_s),
                    last_window: None,
                }
            })
            .collect::<Vec<_>>();
        if let Some(t) = &a.speed_topic {
            for t in a.speed_format.topics(t) {
                if a.speed_format == PayloadFormat::SparkplugB {
                    streams.push((t.clone(), Route::Speed(ai)));
                }
                routes.insert(t, Route::Speed(ai));
            }
        }
        for (verb, name) in commands::Verb::ALL {
            routes.insert(
                format!("{}/{}/alarms/{name}", s.topic_prefix, a.name),
                Route::Command(ai, verb),
            );
        }
        routes.insert(events_topic(&s.topic_prefix, &a.name), Route::EventEcho);
        AssetState {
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
            twin: None,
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
            let (machine, _) = a.twin_machine();
            let lines = rotortwin_monitor::twin::map::lines_at(machine, node, map.spec.nominal_rpm());
            let b = rotortwin_monitor::monitor::iso::boundaries_mm_per_s(a.group, a.foundation);
            let sensor = &a.sensors[si];
            let live = (a.twin.prediction == Prediction::Live).then(|| {
                let probe = Probe {
                    node,
                    pedestal: sensor.location == Location::Pedestal,
                };
                let run = RunSpec {
                    fs_hz: map.spec.fs_hz,
                    samples: map.spec.samples,
                    settle_s: map.spec.settle_s,
                    oversample: map.spec.oversample,
                    fast_integrator: true,
                };
                LivePredictor::new(Arc::new(machine.clone()), probe, run, a.twin.live_speed_step_rpm)
            });
            let mut twin = AssetTwin::new(
                &a.name,
                a.twin.clone(),
                map,
                lines,
                rotortwin_monitor::twin::model::nominal(&a.machine.file),
                (b[1], b[2]),
            )
            .with_schedule(sensor.schedule);
            if let Commissioning::Active(c) = &a.commissioning {
                twin = twin.commissioned(c.correction.clone());
            }
            if let Some(live) = live {
                twin = twin.with_live(live);
            }
            twin.set_clock(core.stopwatch.clock());
            core.assets[ai].twin = Some(twin);
        }
        for ai in 0..core.assets.len() {
            core.twin_gauges(ai);
        }
        core
    }

    /// Gives each twin whose asset has a sensor at each bearing its
    /// two-bearing fit, with that asset's two-sensor map (`splits`, in
    /// asset order; `twin::split_maps`).
    pub fn with_splits(mut self, s: &Settings, splits: Vec<Option<SplitMaps>>) -> Self {
        for (ai, (a, map)) in s.assets.iter().zip(splits).enumerate() {
            let (Some(map), Some(pair), Some(own)) = (map, a.split_sensors, a.twin_sensor) else {
                continue;
            };
            let Some(twin) = self.assets[ai].twin.take() else {
                continue;
            };
            let split = split_of(a, map);
            let own = usize::from(pair[1] == own);
            self.assets[ai].twin = Some(twin.with_split(split, own));
        }
        self
    }

    /// Times the core's work with `stopwatch` instead (a fixed one makes
    /// the timing gauges deterministic).
    pub fn with_stopwatch(mut self, stopwatch: Stopwatch) -> Self {
        for twin in self.assets.iter_mut().filter_map(|a| a.twin.as_mut()) {
            twin.set_clock(stopwatch.clock());
        }
        self.stopwatch = stopwatch;
        self
    }

    pub fn metrics(&self) -> &Metrics {
        &self.metrics
    }

    /// Emits an event of the shell (MQTT, recording, publishing) into the
    /// core's metrics, so that one registry holds every series.
    pub fn emit(&mut self, event: impl InternalEvent) {
        event.emit(&mut self.metrics);
    }

    pub fn twin(&self, asset: usize) -> Option<&AssetTwin> {
        self.assets.get(asset).and_then(|a| a.twin.as_ref())
    }

    /// What an asset's twin is relative to (None: no twin).
    pub fn commissioning_report(&self, asset: usize) -> Option<health::CommissioningReport> {
        let a = self.assets.get(asset)?;
        Some(health::CommissioningReport::of(&a.cfg, a.twin.as_ref()?))
    }

    fn asset_index(&self, name: &str) -> Option<usize> {
        self.assets.iter().position(|a| a.cfg.name == name)
    }

    /// Every topic to subscribe to: each route's, and for a Sparkplug
    /// stream its edge node's wildcard, which covers the stream's topics.
    pub fn topics(&self) -> Vec<String> {
        let sparkplug = self.sparkplug.subscriptions();
        let mut t: Vec<String> = self
            .routes
            .keys()
            .filter(|k| !self.sparkplug.covers(k))
            .cloned()
            .chain(sparkplug)
            .collect();
        t.sort();
        t
    }

    /// Handles one input at `now_ns`. Bad input is counted and skipped; it
    /// never panics and never disturbs the state of other sensors.
    pub fn handle(&mut self, input: Input<'_>, now_ns: i64) -> Vec<Action> {
        let mut out = Vec::new();
        let events = match input {
            Input::Start => {
                for ai in 0..self.assets.len() {
                    out.extend(self.alarm_state_action(ai, now_ns));
                }
                return out;
            }
            Input::Message(m) => self.handle_message(m, &mut out),
            Input::Tick => self.no_data(now_ns),
            Input::ClockStep { delta_ns } => {
                self.clock_step(delta_ns);
                return out;
            }
            Input::Health => {
                let ev = self.no_data(now_ns);
                let mut out = self.alarm_actions(ev, now_ns);
                out.extend(self.health_actions(now_ns));
                return out;
            }
        };
        out.extend(self.alarm_actions(events, now_ns));
        out
    }

    fn handle_message(&mut self, m: Incoming<'_>, out: &mut Vec<Action>) -> Vec<AlarmEvent> {
        if self.sparkplug_message(m, out).is_some() {
            return Vec::new();
        }
        let Some(&route) = self.routes.get(m.topic) else {
            // A device of a tracked Sparkplug node that no sensor reads is
            // the node's business, not a misrouted message.
            let outcome = if self.sparkplug.covers(m.topic) {
                "other_device"
            } else {
                "unknown_topic"
            };
            self.emit(super::events::MessageOutcome { outcome });
            return Vec::new();
        };
        match route {
            Route::Speed(ai) => {
                self.handle_speed(ai, m, out);
                Vec::new()
            }
            Route::Sensor(ai, si) => self.handle_sensor(ai, si, m, out),
            Route::Command(ai, verb) => self.handle_command(ai, verb, m),
            Route::EventEcho => {
                out.extend(event_echo(m));
                Vec::new()
            }
            Route::HostState => {
                if host_state_offline(m.payload) {
                    tracing::warn!(
                        topic = m.topic,
                        "the broker holds an offline STATE for this host; publishing online again"
                    );
                    out.push(Action::HostStateOffline);
                }
                Vec::new()
            }
        }
    }

    /// Moves the times kept on the daemon's clock by a step of it. The
    /// samples' own times (the gateway's clock) do not move.
    fn clock_step(&mut self, delta_ns: i64) {
        super::events::ClockStepped { delta_ns }.emit(&mut self.metrics);
        for a in &mut self.assets {
            for s in &mut a.sensors {
                if let Some(t) = &mut s.last_recv_ns {
                    *t = t.saturating_add(delta_ns);
                }
            }
            if let Some(sp) = &mut a.speed {
                // Its staleness is judged on the daemon's clock.
                sp.t_ns = sp.t_ns.saturating_add(delta_ns);
            }
            if let Some(t) = &mut a.twin {
                t.shift_clock(delta_ns);
            }
        }
    }

    /// The twins' no-data checks at `now_ns`.
    fn no_data(&mut self, now_ns: i64) -> Vec<AlarmEvent> {
        let mut events = Vec::new();
        for ai in 0..self.assets.len() {
            let ev = match &mut self.assets[ai].twin {
                Some(t) => t.on_time(now_ns),
                None => continue,
            };
            if !ev.is_empty() {
                self.twin_gauges(ai);
                events.extend(ev);
            }
        }
        events
    }

    /// The actions for alarm transitions: each published, the retained
    /// state of each asset concerned, then the state to persist.
    fn alarm_actions(&mut self, events: Vec<AlarmEvent>, now_ns: i64) -> Vec<Action> {
        if events.is_empty() || self.measuring_only {
            return Vec::new();
        }
        let mut out = Vec::new();
        let mut assets: Vec<usize> = Vec::new();
        for event in events {
            AlarmTransitioned { event: &event }.emit(&mut self.metrics);
            if let Some(ai) = self.asset_index(&event.asset) {
                if !assets.contains(&ai) {
                    assets.push(ai);
                }
            }
            out.push(Action::AlarmTransition {
                topic: events_topic(&self.topic_prefix, &event.asset),
                event,
            });
        }
        for ai in assets {
            out.extend(self.alarm_state_action(ai, now_ns));
        }
        out.push(Action::PersistState(self.snapshots()));
        out
    }

    fn alarm_state_action(&self, ai: usize, now_ns: i64) -> Option<Action> {
        let state = self.alarm_state(ai, now_ns)?;
        Some(Action::Publish {
            topic: format!("{}/{}/alarms", self.topic_prefix, state.asset),
            retain: true,
            body: Body::AlarmState(Box::new(state)),
        })
    }

    fn health_actions(&self, now_ns: i64) -> Vec<Action> {
        self.health(now_ns)
            .into_iter()
            .map(|h| Action::Publish {
                topic: format!("{}/{}/health", self.topic_prefix, h.asset),
                retain: true,
                body: Body::Health(Box::new(h)),
            })
            .collect()
    }

    /// The twin's gauges of an asset, after its state changed.
    fn twin_gauges(&mut self, ai: usize) {
        if let Some(t) = self.assets.get(ai).and_then(|a| a.twin.as_ref()) {
            TwinGauges { twin: t }.emit(&mut self.metrics);
        }
    }

    fn reject(
        &mut self,
        ai: usize,
        topic: &str,
        kind: PayloadKind,
        reason: &'static str,
        error: Option<&dyn std::fmt::Display>,
    ) {
        if kind == PayloadKind::Command {
            self.last_command_refused = Some(reason);
        }
        PayloadRejected {
            asset: &self.assets[ai].cfg.name,
            topic,
            kind,
            reason,
            error,
        }
        .emit(&mut self.metrics);
    }

    /// Whether a message, once handled, goes into the recording: all but
    /// the commands the core refused (retained, unauthenticated, replayed,
    /// expired), so that a replay applies exactly what the live run took,
    /// and Sparkplug NCMD/DCMD.
    pub fn records(&self, topic: &str) -> bool {
        if rotortwin_codec::sparkplug::host::Nodes::is_command(topic) {
            // Sparkplug commands carry no data (ours come back through the
            // node's wildcard); a replay has nothing to do with them.
            return false;
        }
        match self.routes.get(topic) {
            // Our own events (in the event journal already) and STATE.
            Some(Route::EventEcho | Route::HostState) => false,
            Some(Route::Command(..)) => self.last_command_refused.is_none(),
            _ => true,
        }
    }

    /// Why the command just handled on `topic` was refused; None when it
    /// was taken, or `topic` is not a command topic. The shell records the
    /// verdict ([`COMMAND_REFUSED_TOPIC`]) where the command would be.
    pub fn refused_command(&self, topic: &str) -> Option<&'static str> {
        match self.routes.get(topic) {
            Some(Route::Command(..)) => self.last_command_refused,
            _ => None,
        }
    }

    /// For a replay: every recorded command was taken live (refused ones are
    /// recorded only as their verdict), so they are applied without the keys. A recording
    /// made before commands were authenticated holds the commands that run
    /// applied.
    pub fn trust_recorded_commands(&mut self) {
        self.commands = commands::Policy::Recorded;
    }

    /// Every twin's state, for the state directory.
    pub fn snapshots(&self) -> Vec<(String, Snapshot)> {
        self.assets
            .iter()
            .filter_map(|a| a.twin.as_ref())
            .map(|t| (t.asset.clone(), t.snapshot()))
            .collect()
    }

    /// Where each sensor's stream stands: (asset, sensor id, point).
    pub fn resume_points(&self) -> Vec<SequencePoint> {
        self.assets
            .iter()
            .flat_map(|a| {
                a.sensors.iter().filter_map(|s| {
                    Some(SequencePoint {
                        asset: a.cfg.name.clone(),
                        sensor: s.cfg.id.clone(),
                        resume: s.pipeline.resume_point()?,
                    })
                })
            })
            .collect()
    }

    /// Carries on each sensor's numbering from a saved point (before any
    /// block): a gap across a restart is counted as missing, a block taken
    /// before it is a duplicate. Unknown sensors are ignored.
    pub fn resume(&mut self, points: &[SequencePoint]) {
        for p in points {
            let Some(ai) = self.asset_index(&p.asset) else {
                continue;
            };
            if let Some(s) = self.assets[ai].sensors.iter_mut().find(|s| s.cfg.id == p.sensor) {
                s.pipeline.resume_from(p.resume);
            }
        }
    }

    /// Restores twins' states by asset name; unknown assets are ignored.
    pub fn restore(&mut self, snaps: Vec<(String, Snapshot)>) {
        for (name, snap) in snaps {
            if let Some(ai) = self.asset_index(&name) {
                if let Some(t) = &mut self.assets[ai].twin {
                    t.restore(snap);
                }
                self.twin_gauges(ai);
            }
        }
    }
}
