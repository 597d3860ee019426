//! The scripted drift of a scenario: the clearance and eccentricity
//! courses over the session, and a bearing's own clearance course.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A parameter's course over the session (fractions 0..1 of the captures).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Course {
    /// "constant", "ramp" (linear from `start` to `end`) or "step" (at `start`).
    pub kind: String,
    pub from: f64,
    #[serde(default)]
    pub to: Option<f64>,
    #[serde(default)]
    pub start: f64,
    #[serde(default = "one")]
    pub end: f64,
}

fn one() -> f64 {
    1.0
}

impl Course {
    pub fn at(&self, frac: f64) -> f64 {
        let to = self.to.unwrap_or(self.from);
        match self.kind.as_str() {
            "ramp" => {
                let w = ((frac - self.start) / (self.end - self.start).max(1e-9)).clamp(0.0, 1.0);
                self.from + w * (to - self.from)
            }
            "step" => {
                if frac >= self.start {
                    to
                } else {
                    self.from
                }
            }
            _ => self.from,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriftSpec {
    /// Clearance of both bearings [um].
    pub clearance_um: Course,
    /// Roller eccentricity [m].
    pub eccentricity_m: Course,
    /// A bearing's own clearance course [um], by the bearing's number ("1",
    /// "2"), instead of `clearance_um` for that bearing (wear at one bearing).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub bearing_clearance_um: BTreeMap<String, Course>,
}

impl Default for DriftSpec {
    fn default() -> Self {
        DriftSpec {
            clearance_um: Course {
                kind: "constant".into(),
                from: 10.0,
                to: None,
                start: 0.0,
                end: 1.0,
            },
            eccentricity_m: Course {
                kind: "constant".into(),
                from: 0.1,
                to: None,
                start: 0.0,
                end: 1.0,
            },
            bearing_clearance_um: BTreeMap::new(),
        }
    }
}
