//! The twin's alarm vocabulary: what an alarm is about ([`Kind`]), how bad
//! ([`Severity`]), and the event a transition makes ([`AlarmEvent`]).

use crate::alarm::{State, Transition};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    Conformance,
    Clearance,
    Eccentricity,
    Iso20816,
    Sensor,
}

impl Kind {
    pub fn label(self) -> &'static str {
        match self {
            Kind::Conformance => "conformance",
            Kind::Clearance => "clearance",
            Kind::Eccentricity => "eccentricity",
            Kind::Iso20816 => "iso20816",
            Kind::Sensor => "sensor",
        }
    }

    /// Machine alarms are suppressed while the sensor is faulty.
    pub fn is_machine(self) -> bool {
        self != Kind::Sensor
    }

    /// The factor from the SI quantity the twin evaluates to the unit an
    /// alarm of this kind keeps its limits and values in: the operator's
    /// unit, as in the config (`clearance_alert_um`, `eccentricity_alert_mm`,
    /// the ISO 20816 zones in mm/s), the events and the state file.
    /// Conformance and sensor alarms evaluate a flag (0 or 1).
    pub fn alarm_unit_per_si(self) -> f64 {
        match self {
            Kind::Conformance | Kind::Sensor => 1.0,
            // m -> um.
            Kind::Clearance => 1e6,
            // m -> mm; m/s -> mm/s.
            Kind::Eccentricity | Kind::Iso20816 => 1e3,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    Alert,
    Danger,
}

impl Severity {
    pub fn label(self) -> &'static str {
        match self {
            Severity::Alert => "alert",
            Severity::Danger => "danger",
        }
    }
}

/// An alarm transition. `value` and `limit` are in the alarm's unit (see
/// [`Kind::alarm_unit_per_si`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlarmEvent {
    pub asset: String,
    pub kind: Kind,
    pub severity: Severity,
    pub transition: Transition,
    pub state: State,
    pub time_ns: i64,
    pub value: Option<f64>,
    pub limit: f64,
}
