//! What a replay found, as one typed summary (the `rotortwin replay --json`
//! line): counts, the twin's verdict and estimates, and the alarms, each
//! raise paired with the clear that ended it.

use super::core::health::CommissioningReport;
use super::replay::Replay;
use rotortwin_monitor::alarm::Transition;
use rotortwin_monitor::twin::lines::UnexplainedLine;
use rotortwin_monitor::twin::live::LiveStats;
use rotortwin_monitor::twin::{AlarmEvent, Estimates, Kind, Severity};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// One alarm of a session: when it was raised and, if it was, cleared.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlarmRecord {
    pub asset: String,
    pub kind: Kind,
    pub severity: Severity,
    pub raised_ns: i64,
    pub cleared_ns: Option<i64>,
}

/// Alarm transitions paired into records: a raise opens one, the next clear
/// of the same asset, kind and severity closes the latest open one;
/// acknowledgements, resets and shelving change nothing, and a clear with
/// nothing open is ignored.
#[derive(Debug, Clone, Default)]
pub struct AlarmLog {
    records: Vec<AlarmRecord>,
}

impl AlarmLog {
    pub fn push(&mut self, e: &AlarmEvent) {
        match e.transition {
            Transition::Raised => self.records.push(AlarmRecord {
                asset: e.asset.clone(),
                kind: e.kind,
                severity: e.severity,
                raised_ns: e.time_ns,
                cleared_ns: None,
            }),
            Transition::Cleared => {
                if let Some(r) = self.records.iter_mut().rev().find(|r| {
                    r.asset == e.asset
                        && r.kind == e.kind
                        && r.severity == e.severity
                        && r.cleared_ns.is_none()
                }) {
                    r.cleared_ns = Some(e.time_ns);
                }
            }
            _ => {}
        }
    }

    /// The records in the order the alarms were raised.
    pub fn records(&self) -> &[AlarmRecord] {
        &self.records
    }

    pub fn into_records(self) -> Vec<AlarmRecord> {
        self.records
    }
}

/// The summary of a replay. Serialised, it is the `--json` line of
/// `rotortwin replay`; its fields keep that line's order.
#[derive(Debug, Clone, Serialize)]
pub struct ReplaySummary {
    pub session: String,
    pub messages: u64,
    pub windows: u64,
    /// Windows whose conformance checks all passed, over windows evaluated
    /// (null without a twin).
    pub conformance_pass_ratio: Option<f64>,
    pub estimates: Option<Estimates>,
    /// What the twin was relative to: its commissioning (id and file) or
    /// none (null without a twin).
    pub commissioning: Option<CommissioningReport>,
    /// The twin's unexplained lines at the end (docs/twin.md).
    pub unexplained_lines: Vec<UnexplainedLine>,
    pub alarms: Vec<AlarmRecord>,
    pub twin_windows: u64,
    /// The twin's live prediction (null without a twin or with
    /// `prediction = "map"`).
    pub live_prediction: Option<LiveStats>,
    /// The recorded time the session spans, and it over the wall time.
    pub session_s: f64,
    pub realtime_factor: f64,
    pub wall_s: f64,
    pub decode_errors: BTreeMap<String, u64>,
    pub missing_blocks: u64,
    pub error: Option<String>,
    /// The session's `rotortwin.session` metadata `synthetic` value, if any.
    pub synthetic: Option<String>,
}

impl ReplaySummary {
    /// The summary of replay `r` of `session` over a config of `assets`
    /// assets. The twin's figures (pass ratio, estimates, windows) are those
    /// of the first asset that has a twin only; the counts and alarms cover
    /// every asset.
    pub fn new(session: &Path, r: &Replay, assets: usize, alarms: Vec<AlarmRecord>) -> Self {
        let decode_errors: BTreeMap<String, u64> = r
            .core
            .metrics()
            .sum_by("rotortwin_decode_errors_total", "reason")
            .into_iter()
            .map(|(k, v)| (k, v as u64))
            .collect();
        let first = (0..assets).find(|&i| r.core.twin(i).is_some());
        let twin = first.and_then(|i| r.core.twin(i));
        ReplaySummary {
            session: session.display().to_string(),
            messages: r.messages,
            windows: r.windows,
            conformance_pass_ratio: twin.map(|t| t.pass_ratio()).filter(|v| v.is_finite()),
            estimates: twin.map(|t| t.estimates()),
            commissioning: first.and_then(|i| r.core.commissioning_report(i)),
            unexplained_lines: twin
                .and_then(|t| t.last_step())
                .map(|s| s.unexplained_lines.clone())
                .unwrap_or_default(),
            alarms,
            twin_windows: twin.map(|t| t.windows).unwrap_or(0),
            live_prediction: twin.and_then(|t| t.live_stats()),
            session_s: r.session_s,
            realtime_factor: r.session_s / r.wall.as_secs_f64().max(1e-9),
            wall_s: r.wall.as_secs_f64(),
            decode_errors,
            missing_blocks: r.core.metrics().sum("rotortwin_ingest_missing_blocks_total", &[]) as u64,
            error: r.error.clone(),
            synthetic: r
                .header
                .metadata
                .get("rotortwin.session")
                .and_then(|m| m.get("synthetic").cloned()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::events::{PayloadKind, PayloadRejected};
    use crate::daemon::Core;
    use crate::ingest::SessionHeader;
    use rotortwin_monitor::alarm::State;
    use std::time::Duration;

    fn event(
        asset: &str,
        kind: Kind,
        severity: Severity,
        transition: Transition,
        time_ns: i64,
    ) -> AlarmEvent {
        AlarmEvent {
            asset: asset.into(),
            kind,
            severity,
            transition,
            state: State::Normal,
            time_ns,
            value: None,
            limit: 1.0,
        }
    }

    fn log(events: &[AlarmEvent]) -> Vec<AlarmRecord> {
        let mut l = AlarmLog::default();
        for e in events {
            l.push(e);
        }
        l.into_records()
    }

    #[test]
    fn a_raise_and_its_clear_should_make_one_closed_record() {
        let r = log(&[
            event("m1", Kind::Clearance, Severity::Alert, Transition::Raised, 10),
            event(
                "m1",
                Kind::Clearance,
                Severity::Alert,
                Transition::Acknowledged,
                15,
            ),
            event("m1", Kind::Clearance, Severity::Alert, Transition::Cleared, 20),
        ]);
        assert_eq!(r.len(), 1);
        assert_eq!((r[0].raised_ns, r[0].cleared_ns), (10, Some(20)));
    }

    #[test]
    fn a_raise_never_cleared_should_stay_open_and_a_stray_clear_should_change_nothing() {
        let r = log(&[
            event("m1", Kind::Sensor, Severity::Danger, Transition::Cleared, 5),
            event("m1", Kind::Sensor, Severity::Danger, Transition::Raised, 10),
            event("m1", Kind::Sensor, Severity::Alert, Transition::Cleared, 20),
            event("m1", Kind::Clearance, Severity::Danger, Transition::Cleared, 21),
        ]);
        assert_eq!(r.len(), 1);
        assert_eq!((r[0].raised_ns, r[0].cleared_ns), (10, None));
    }

    #[test]
    fn two_assets_should_pair_their_own_transitions_and_a_clear_should_close_the_latest_raise() {
        let k = Kind::Eccentricity;
        let r = log(&[
            event("m1", k, Severity::Alert, Transition::Raised, 10),
            event("m2", k, Severity::Alert, Transition::Raised, 11),
            event("m2", k, Severity::Alert, Transition::Cleared, 30),
            event("m1", k, Severity::Alert, Transition::Cleared, 40),
            event("m1", k, Severity::Alert, Transition::Raised, 50),
            event("m1", k, Severity::Alert, Transition::Cleared, 60),
        ]);
        let got: Vec<(&str, i64, Option<i64>)> = r
            .iter()
            .map(|x| (x.asset.as_str(), x.raised_ns, x.cleared_ns))
            .collect();
        assert_eq!(
            got,
            [("m1", 10, Some(40)), ("m2", 11, Some(30)), ("m1", 50, Some(60))]
        );
    }

    #[test]
    fn the_summary_json_should_keep_the_replay_lines_fields_and_names() {
        let s = crate::daemon::core::tests::settings();
        let mut core = Core::new(&s);
        for reason in ["json", "json", "seq"] {
            core.emit(PayloadRejected {
                asset: "mill-1",
                topic: "t",
                kind: PayloadKind::Sensor,
                reason,
                error: None,
            });
        }
        let mut header = SessionHeader::default();
        header.metadata.insert(
            "rotortwin.session".into(),
            BTreeMap::from([("synthetic".to_string(), "true".to_string())]),
        );
        let r = Replay {
            core,
            header,
            messages: 7,
            windows: 3,
            error: Some("truncated".into()),
            wall: Duration::from_millis(1500),
            session_s: 30.0,
        };
        let alarms = log(&[event(
            "mill-1",
            Kind::Iso20816,
            Severity::Danger,
            Transition::Raised,
            9,
        )]);
        let sm = ReplaySummary::new(Path::new("a/b.mcap"), &r, s.assets.len(), alarms);
        assert_eq!(
            serde_json::to_string(&sm).unwrap(),
            r#"{"session":"a/b.mcap","messages":7,"windows":3,"conformance_pass_ratio":null,"estimates":null,"commissioning":null,"unexplained_lines":[],"alarms":[{"asset":"mill-1","kind":"iso20816","severity":"danger","raised_ns":9,"cleared_ns":null}],"twin_windows":0,"live_prediction":null,"session_s":30.0,"realtime_factor":20.0,"wall_s":1.5,"decode_errors":{"json":2,"seq":1},"missing_blocks":0,"error":"truncated","synthetic":"true"}"#
        );
    }
}
