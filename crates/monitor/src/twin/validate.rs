//! Checks of the `[asset.twin]` config table.

use super::TwinSettings;
use rotortwin_model::machine::checks::Checks;

impl TwinSettings {
    /// Checks the thresholds and tolerances; keys are relative to `issues`'
    /// prefix (`clearance_alert_um`, ...).
    pub fn validate(&self, issues: &mut Checks) {
        for (key, v) in [
            ("clearance_alert_um", self.clearance_alert_um),
            ("clearance_danger_um", self.clearance_danger_um),
            ("eccentricity_alert_mm", self.eccentricity_alert_mm),
            ("eccentricity_danger_mm", self.eccentricity_danger_mm),
            ("frequency_tolerance", self.frequency_tolerance),
            ("amplitude_tolerance", self.amplitude_tolerance),
            ("time_amplitude_tolerance", self.time_amplitude_tolerance),
            ("dead_axis_rms_m_per_s2", self.dead_axis_rms_m_per_s2),
            ("saturation_m_per_s2", self.saturation_m_per_s2),
            ("no_data_s", self.no_data_s),
            ("independence_s", self.independence_s),
            ("model_floor", self.model_floor),
            ("sample_rate_hz", self.sample_rate_hz),
            ("wear_rate_walk_um_per_day", self.wear_rate_walk_um_per_day),
            ("eccentricity_walk_mm_per_day", self.eccentricity_walk_mm_per_day),
            ("live_speed_step_rpm", self.live_speed_step_rpm),
        ] {
            issues.positive(key, v, "use a positive number");
        }
        for (key, v) in [
            ("uncommissioned_alarm_sigmas", self.uncommissioned_alarm_sigmas),
            ("drift_alarm_sigmas", self.drift_alarm_sigmas),
            ("support_band_floor", self.support_band_floor),
            ("sensitivity_error", self.sensitivity_error),
            ("speed_floor_per_pct", self.speed_floor_per_pct),
            (
                "uncommissioned_speed_floor_per_pct",
                self.uncommissioned_speed_floor_per_pct,
            ),
        ] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                issues.push(
                    key,
                    format!("{v} is not between 0 and 10"),
                    "use the default (1.5, 0, 1, 0.3, 0.1, 0.02)",
                );
            }
        }
        if self.clearance_danger_um <= self.clearance_alert_um {
            issues.push(
                "clearance_danger_um",
                "danger must be above alert",
                "e.g. clearance_alert_um = 40, clearance_danger_um = 70",
            );
        }
        if self.eccentricity_danger_mm <= self.eccentricity_alert_mm {
            issues.push(
                "eccentricity_danger_mm",
                "danger must be above alert",
                "e.g. eccentricity_alert_mm = 0.5, eccentricity_danger_mm = 1.5",
            );
        }
        if self.uncommissioned_learning_captures == 0 {
            issues.push(
                "uncommissioned_learning_captures",
                "the provisional reference needs at least one window",
                "use 5",
            );
        }
        if self.persistence == 0 || self.conformance_persistence == 0 {
            issues.push("persistence", "persistence counts start at 1", "use 3");
        }
    }
}
