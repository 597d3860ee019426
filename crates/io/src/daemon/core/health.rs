//! The typed health and alarm state the core publishes (retained, as JSON:
//! docs/ingest.md, "Health"). Built from the core's state on request;
//! serialised only at the edge.

use super::{Core, WindowReport};
use crate::daemon::config::{Asset, Commissioning};
use rotortwin_monitor::alarm::{Acknowledgement, State};
use rotortwin_monitor::twin::lines::UnexplainedLine;
use rotortwin_monitor::twin::schedule::{ScheduleReport, Standing};
use rotortwin_monitor::twin::AssetTwin;
use rotortwin_monitor::twin::{Estimates, Kind, Severity};
use serde::Serialize;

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
    pub twin: Option<AlarmState>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorHealth {
    pub sensor: String,
    pub node: usize,
    /// "no_data" (nothing yet), "ok", "late" (a capture did not come:
    /// silent for 1.5 of its schedule's longest gaps) or "stale" (silent
    /// past its schedule's overdue limit; docs/twin.md, "Plant time").
    pub status: &'static str,
    /// Its capture schedule: the interval, learnt or configured, when it
    /// goes stale, and the captures missed.
    pub schedule: ScheduleReport,
    pub last_recv_ns: Option<i64>,
    pub lag_s: Option<f64>,
    /// Sparkplug B: true after the device's birth, false after its (or its
    /// edge node's) death or its node's rebirth until its own; null before
    /// either, and for JSON streams.
    pub online: Option<bool>,
    pub blocks: u64,
    pub windows: u64,
    pub missing_blocks: u64,
    pub duplicates: u64,
    pub discontinuities: u64,
    pub last_window: Option<WindowReport>,
}

/// The retained alarm state of an asset (`<prefix>/<asset>/alarms`).
/// Fields in alphabetical order: the JSON keeps the key order it had when
/// it was built as a `serde_json` map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlarmState {
    pub alarms: Vec<AlarmEntry>,
    pub asset: String,
    /// Whether the twin runs on a commissioning (docs/twin.md).
    pub commissioned: bool,
    pub commissioning: CommissioningReport,
    /// None before the first conformance check.
    pub conformance_pass_ratio: Option<f64>,
    pub estimates: Estimates,
    pub time_ns: i64,
    /// Measured lines the model does not predict (docs/twin.md).
    pub unexplained_lines: Vec<UnexplainedLine>,
    pub windows: u64,
}

/// What an asset's twin is relative to.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CommissioningReport {
    /// The commissioning's id (None: uncommissioned).
    pub id: Option<String>,
    /// Its file (None: uncommissioned, or made in the process).
    pub file: Option<String>,
    /// "commissioned", "learning" (uncommissioned, learning its
    /// provisional reference) or "provisional".
    pub reference: &'static str,
    /// Why a commissioning file in the state directory is not used.
    pub unusable: Option<String>,
}

impl CommissioningReport {
    pub fn of(asset: &Asset, twin: &AssetTwin) -> Self {
        let (file, unusable) = match &asset.commissioning {
            Commissioning::None => (None, None),
            Commissioning::Unusable { file, reason } => (None, Some(format!("{}: {reason}", file.display()))),
            Commissioning::Active(a) => (a.file.as_ref().map(|f| f.display().to_string()), None),
        };
        CommissioningReport {
            id: twin.commissioning().map(|c| c.id.clone()),
            file,
            reference: twin.reference().name(),
            unusable,
        }
    }
}

/// One alarm of an asset, as operators see it (fields alphabetical, as
/// above).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlarmEntry {
    pub active: bool,
    pub cleared_ns: Option<i64>,
    pub condition: bool,
    pub kind: Kind,
    pub last_ack: Option<Acknowledgement>,
    pub limit: f64,
    pub raised_ns: Option<i64>,
    pub severity: Severity,
    pub shelved_until_ns: Option<i64>,
    pub state: State,
    pub suppressed: bool,
    pub value: Option<f64>,
}

impl Core {
    /// The alarm state of an asset's twin (None: the asset has none).
    pub fn alarm_state(&self, ai: usize, now_ns: i64) -> Option<AlarmState> {
        let t = self.twin(ai)?;
        let alarms = t
            .alarms()
            .iter()
            .map(|(kind, severity, a)| AlarmEntry {
                kind: *kind,
                severity: *severity,
                state: a.state,
                active: a.active(),
                condition: a.condition,
                raised_ns: a.raised_ns,
                cleared_ns: a.cleared_ns,
                shelved_until_ns: a.shelved_until_ns,
                suppressed: a.suppressed,
                last_ack: a.last_ack.clone(),
                value: a.value,
                limit: a.cfg.limit,
            })
            .collect();
        Some(AlarmState {
            asset: t.asset.clone(),
            commissioned: t.reference().is_commissioned(),
            commissioning: CommissioningReport::of(&self.assets[ai].cfg, t),
            time_ns: now_ns,
            estimates: t.estimates(),
            conformance_pass_ratio: Some(t.pass_ratio()).filter(|v| v.is_finite()),
            windows: t.windows,
            unexplained_lines: t
                .last_step()
                .map(|s| s.unexplained_lines.clone())
                .unwrap_or_default(),
            alarms,
        })
    }

    /// Each asset's health at `now_ns`.
    pub fn health(&self, now_ns: i64) -> Vec<AssetHealth> {
        self.assets
            .iter()
            .enumerate()
            .map(|(ai, a)| {
                let (speed_rpm, speed_source) = a.speed(now_ns);
                AssetHealth {
                    asset: a.cfg.name.clone(),
                    time_ns: now_ns,
                    speed_rpm,
                    speed_source,
                    sensors: a.sensors.iter().map(|s| sensor_health(s, now_ns)).collect(),
                    twin: self.alarm_state(ai, now_ns),
                }
            })
            .collect()
    }
}

fn sensor_health(s: &super::SensorState, now_ns: i64) -> SensorHealth {
    let c = s.pipeline.counters;
    // Blocks but no window yet: judged from the blocks, as the schedule
    // judges windows (stale after no_data_s of nothing).
    let status = match (s.schedule.standing(now_ns), s.last_recv_ns) {
        (_, None) => "no_data",
        (Standing::NoData, Some(_)) => "ok",
        (Standing::OnTime, _) => "ok",
        (Standing::Late, _) => "late",
        (Standing::Silent, _) => "stale",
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
        online: s.online,
        schedule: s.schedule.report(),
        blocks: c.blocks,
        windows: c.windows,
        missing_blocks: c.missing_blocks,
        duplicates: c.duplicates,
        discontinuities: c.discontinuities,
        last_window: s.last_window.clone(),
    }
}
