//! What a restart must keep of a twin: its filters, alarms and counts.

use super::estimator::Tracker;
use super::reference::Reference;
use super::split::SplitState;
use super::vocabulary::{Kind, Severity};
use crate::alarm::Alarm;
use serde::{Deserialize, Serialize};

/// What a restart must keep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// None when the state file's filter state is of another version or
    /// malformed: the alarms are still restored, the filters start afresh.
    #[serde(default, deserialize_with = "lenient_tracker")]
    pub tracker: Option<Tracker>,
    pub alarms: Vec<(Kind, Severity, Alarm)>,
    pub windows: u64,
    pub passes: u64,
    pub evaluated: u64,
    /// The uncommissioned twin's provisional reference (or its learning so
    /// far): a restart must not learn a new one from a machine that has
    /// worn since. None in older files, or when malformed.
    #[serde(default, deserialize_with = "lenient_reference")]
    pub reference: Option<Reference>,
    /// The reference the filters' state is relative to: a commissioning's
    /// id or "uncommissioned" (None in files older than commissioning).
    #[serde(default)]
    pub reference_id: Option<String>,
    /// The two-bearing filters and references, with a sensor at each
    /// bearing (None in older files, with one sensor, or when malformed).
    #[serde(
        default,
        deserialize_with = "lenient_split",
        skip_serializing_if = "Option::is_none"
    )]
    pub split: Option<SplitState>,
    /// When the twin's sensor last gave a window (UTC ns): a sensor silent
    /// through a restart is still alarmed (None in older files).
    #[serde(default)]
    pub last_window_ns: Option<i64>,
    /// The twin sensor's learnt schedule (None in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<super::schedule::Schedule>,
    /// Whether the sensor alarm's condition is the sensor's silence.
    #[serde(default)]
    pub silent: bool,
    /// When the last window the filters took started (data time, ns): the
    /// next window's time step (None in older files: the next takes none).
    #[serde(default)]
    pub last_fit_t0_ns: Option<i64>,
    /// The last window counted as an independent capture (empty in older
    /// files: the next window counts).
    #[serde(default)]
    pub evidence: super::evidence::Evidence,
    /// The last window counted as a fresh measurement (non-overlapping).
    #[serde(default)]
    pub measured: super::evidence::Evidence,
}

fn lenient_split<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<SplitState>, D::Error> {
    let v = serde_json::Value::deserialize(d)?;
    Ok(serde_json::from_value::<SplitState>(v).ok())
}

fn lenient_reference<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Reference>, D::Error> {
    let v = serde_json::Value::deserialize(d)?;
    Ok(serde_json::from_value::<Reference>(v)
        .ok()
        .filter(Reference::is_valid))
}

fn lenient_tracker<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Tracker>, D::Error> {
    let v = serde_json::Value::deserialize(d)?;
    Ok(serde_json::from_value::<Tracker>(v)
        .ok()
        .filter(Tracker::is_valid))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_file_from_another_version_should_keep_its_alarms_and_drop_the_filters() {
        // The 0.1 Kalman-filter state: no clearance grid.
        let old = r#"{"tracker": {"c": [1e-5, 0.0], "pc": [[1e-12, 0.0], [0.0, 1e-14]], "e": 0.1,
            "pe": 1e-8, "q": [3e-7, 1e-4], "updates": 40},
            "alarms": [], "windows": 40, "passes": 39, "evaluated": 40}"#;
        let s: Snapshot = serde_json::from_str(old).unwrap();
        assert!(s.tracker.is_none());
        assert_eq!((s.windows, s.passes), (40, 39));
    }

    #[test]
    fn a_malformed_filter_state_should_be_refused_not_used() {
        let p = crate::twin::model::Params {
            clearance_m: 10e-6,
            eccentricity_m: 0.1,
        };
        let t = Tracker::new(p, [30e-6, 1e-3], [0.3e-6, 0.1e-3], 100e-6);
        assert!(t.is_valid());
        let mut v = serde_json::to_value(&t).unwrap();
        // A grid whose cells do not match its size would index out of range.
        v["grid"]["nc"] = serde_json::json!(5000);
        let snap = serde_json::json!({"tracker": v, "alarms": [], "windows": 1, "passes": 1, "evaluated": 1});
        let s: Snapshot = serde_json::from_value(snap).unwrap();
        assert!(s.tracker.is_none());
        let good = serde_json::json!({"tracker": serde_json::to_value(&t).unwrap(), "alarms": [],
            "windows": 1, "passes": 1, "evaluated": 1});
        let s: Snapshot = serde_json::from_value(good).unwrap();
        assert_eq!(s.tracker, Some(t));
    }
}
