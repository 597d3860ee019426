//! The twin's settings (the `[asset.twin]` config table): thresholds in the
//! operator's units, as the config names them; the twin reads them in SI
//! through the methods here, and as alarm configs in each alarm's unit.

use super::vocabulary::{Kind, Severity};
use crate::alarm::{AlarmConfig, Trip};
use serde::{Deserialize, Serialize};

/// Thresholds and tolerances of the twin (the `[asset.twin]` config table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TwinSettings {
    pub enabled: bool,
    /// The sensors' sample rate the model map is made for [Hz].
    pub sample_rate_hz: f64,
    pub clearance_alert_um: f64,
    pub clearance_danger_um: f64,
    pub clearance_deadband_um: f64,
    /// Thresholds on |e - e_nominal|.
    pub eccentricity_alert_mm: f64,
    pub eccentricity_danger_mm: f64,
    pub eccentricity_deadband_mm: f64,
    /// Consecutive independent captures to raise and to clear a machine
    /// alarm (docs/twin.md, "Plant time": in a continuous stream a capture
    /// counts once per `independence_s`).
    pub persistence: u32,
    /// Consecutive failing (passing) independent captures to raise (clear)
    /// conformance lost.
    pub conformance_persistence: u32,
    /// Windows of one continuous stretch of data that start within this
    /// long of the last counted one share its evidence [s]
    /// ([`super::evidence`]).
    pub independence_s: f64,
    /// Paper section 3: spectral peaks within 5 %, time-domain amplitude within 10 %.
    pub frequency_tolerance: f64,
    pub amplitude_tolerance: f64,
    pub time_amplitude_tolerance: f64,
    /// A line's amplitude is checked only when it stands this far above its noise.
    pub amplitude_check_snr: f64,
    /// An axis whose RMS is below this is dead [m/s^2].
    pub dead_axis_rms_m_per_s2: f64,
    /// Samples at or beyond this are saturated [m/s^2] (A302-like: 16 g).
    pub saturation_m_per_s2: f64,
    /// Lost blocks over blocks received, per window, that counts as a fault.
    pub max_loss_ratio: f64,
    /// No window for this long is a sensor fault [s].
    pub no_data_s: f64,
    /// Drift filters, in plant time (docs/twin.md, "Plant time"): how far
    /// the clearance wear rate [um/day] walks over one day (1 sigma; over t
    /// days sqrt(t) times it), and how far the eccentricity walks over one
    /// day [mm].
    pub wear_rate_walk_um_per_day: f64,
    pub eccentricity_walk_mm_per_day: f64,
    /// Relative model-form error of each feature in the fit.
    pub model_floor: f64,
    /// The one-sensor fit's further model-form error of the support band's
    /// two features (band_x, band_y), in log units, added to their other
    /// errors in quadrature (docs/twin.md, "The support band"). The band is
    /// the response around the support mode, which the commissioning's free
    /// parameters do not set (pedestal mass, mountings, the gear's inertia),
    /// and below 20 um it is not a smooth function of clearance: its change
    /// with the state does not carry from the model to a plant. 0 trusts
    /// the band as the other features.
    pub support_band_floor: f64,
    /// The model's relative error in how each feature changes with the
    /// state (docs/twin.md, "The sensitivity error"): a commissioning
    /// measures the features at one state, and the fits and conformance
    /// trust the model's change from there to this fraction, an error that
    /// grows with the distance from the commissioned state. 0.3: the
    /// pedestals' stiffness and mass vary by about +-30 % between plants of
    /// one type and are not all among the commissioning's free
    /// parameters, and the supports' share of a line's change with
    /// clearance moves with them to first order.
    pub sensitivity_error: f64,
    /// Uncommissioned (no commissioning of this asset, docs/twin.md): the
    /// twin's first sound independent captures ([`super::evidence`]) are
    /// its provisional reference, taken as the machine file's nominal state
    /// (its former name `uncommissioned_learning_windows` is read too),
    #[serde(alias = "uncommissioned_learning_windows")]
    pub uncommissioned_learning_captures: u32,
    /// and a drift alarm needs the estimate this many sigmas past its limit.
    pub uncommissioned_alarm_sigmas: f64,
    /// Commissioned: sigmas past its limit a drift estimate needs to count
    /// as past it (0: the estimate itself).
    pub drift_alarm_sigmas: f64,
    /// Outside the speeds of the reference's windows, each feature's error
    /// grows by this (log units) per % of speed (docs/twin.md, "Outside the
    /// baseline's speeds"): commissioned,
    pub speed_floor_per_pct: f64,
    /// and uncommissioned (where the 1.5 sigma gate also holds the alarms).
    pub uncommissioned_speed_floor_per_pct: f64,
    /// Latch alarms (stay active until acknowledged and reset).
    pub latch: bool,
    /// What conformance compares a window with: the model run live for the
    /// window (warm-started from the previous one) or the map's interpolation.
    pub prediction: Prediction,
    /// Live prediction: the model's speed is the measured one rounded to
    /// this step [r/min], so that steady running reuses the cached modal
    /// basis of its speed (a new speed costs an eigendecomposition, ~10 ms).
    pub live_speed_step_rpm: f64,
}

/// The source of the twin's prediction for a window (`prediction` in
/// `[asset.twin]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Prediction {
    /// The model run for the window at its speed and the current estimates,
    /// continued from the previous window; the map when a run fails.
    Live,
    /// The sensitivity map, interpolated.
    Map,
}

impl Prediction {
    pub fn name(self) -> &'static str {
        match self {
            Prediction::Live => "live",
            Prediction::Map => "map",
        }
    }
}

impl Default for TwinSettings {
    fn default() -> Self {
        TwinSettings {
            enabled: true,
            sample_rate_hz: 2560.0,
            clearance_alert_um: 40.0,
            clearance_danger_um: 70.0,
            clearance_deadband_um: 3.0,
            eccentricity_alert_mm: 0.5,
            eccentricity_danger_mm: 1.5,
            eccentricity_deadband_mm: 0.1,
            persistence: 3,
            conformance_persistence: 5,
            // An hour: the commissioning baseline's captures are taken an
            // hour apart as independent operating samples (docs/twin.md,
            // "Commissioning"), and the mill's feed, moisture and die
            // temperature move over tens of minutes.
            independence_s: 3600.0,
            frequency_tolerance: 0.05,
            amplitude_tolerance: 0.05,
            time_amplitude_tolerance: 0.10,
            amplitude_check_snr: 20.0,
            dead_axis_rms_m_per_s2: 0.003,
            saturation_m_per_s2: 156.9,
            max_loss_ratio: 0.2,
            no_data_s: 60.0,
            // 0.3 um a window of rate change and a 0.1 mm walk a window at
            // the bundled sessions' 12 h a capture, where they were chosen:
            // 0.6 um/day of rate and 0.1 mm over half a day, each times
            // sqrt(2) for a whole day.
            wear_rate_walk_um_per_day: 0.6 * std::f64::consts::SQRT_2,
            eccentricity_walk_mm_per_day: 0.1 * std::f64::consts::SQRT_2,
            model_floor: 0.05,
            support_band_floor: 1.0,
            sensitivity_error: 0.3,
            uncommissioned_learning_captures: 5,
            uncommissioned_alarm_sigmas: 1.5,
            drift_alarm_sigmas: 0.0,
            speed_floor_per_pct: 0.1,
            uncommissioned_speed_floor_per_pct: 0.02,
            latch: false,
            prediction: Prediction::Live,
            live_speed_step_rpm: 0.25,
        }
    }
}

impl TwinSettings {
    /// The wear rate's walk over a day [m/day].
    pub fn wear_rate_walk_m_per_day(&self) -> f64 {
        self.wear_rate_walk_um_per_day * 1e-6
    }

    /// The eccentricity's walk over a day [m].
    pub fn eccentricity_walk_m_per_day(&self) -> f64 {
        self.eccentricity_walk_mm_per_day * 1e-3
    }

    /// Silence longer than this is a sensor fault [ns].
    pub fn no_data_ns(&self) -> f64 {
        self.no_data_s * 1e9
    }

    /// The twin's alarms with their configs, limits in each alarm's unit
    /// ([`Kind::alarm_unit_per_si`]). `iso_limits_mm_s`: the B/C and C/D
    /// boundaries of the asset's group.
    pub fn alarms(&self, iso_limits_mm_s: (f64, f64)) -> Vec<(Kind, Severity, AlarmConfig)> {
        let n = self.persistence;
        let above = |limit: f64, deadband: f64, n: u32| AlarmConfig {
            limit,
            deadband,
            trip: Trip::Above,
            raise_count: n.max(1),
            clear_count: n.max(1),
            latch: self.latch,
        };
        let (c, e) = (
            (
                self.clearance_deadband_um,
                [self.clearance_alert_um, self.clearance_danger_um],
            ),
            (
                self.eccentricity_deadband_mm,
                [self.eccentricity_alert_mm, self.eccentricity_danger_mm],
            ),
        );
        let iso = (0.1, [iso_limits_mm_s.0, iso_limits_mm_s.1]);
        let mut out = vec![(
            Kind::Conformance,
            Severity::Alert,
            above(0.5, 0.0, self.conformance_persistence),
        )];
        for (kind, (deadband, limits)) in [
            (Kind::Clearance, c),
            (Kind::Eccentricity, e),
            (Kind::Iso20816, iso),
        ] {
            for (severity, limit) in [Severity::Alert, Severity::Danger].into_iter().zip(limits) {
                out.push((kind, severity, above(limit, deadband, n)));
            }
        }
        out.push((Kind::Sensor, Severity::Alert, above(0.5, 0.0, 2)));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_alarms_should_be_the_twins_eight_in_their_order_and_units() {
        let s = TwinSettings {
            latch: true,
            ..Default::default()
        };
        let got: Vec<_> = s
            .alarms((2.8, 7.1))
            .into_iter()
            .map(|(k, sv, c)| (k, sv, c.limit, c.deadband, c.raise_count, c.clear_count))
            .collect();
        use Kind::*;
        use Severity::*;
        assert_eq!(
            got,
            vec![
                (Conformance, Alert, 0.5, 0.0, 5, 5),
                (Clearance, Alert, 40.0, 3.0, 3, 3),
                (Clearance, Danger, 70.0, 3.0, 3, 3),
                (Eccentricity, Alert, 0.5, 0.1, 3, 3),
                (Eccentricity, Danger, 1.5, 0.1, 3, 3),
                (Iso20816, Alert, 2.8, 0.1, 3, 3),
                (Iso20816, Danger, 7.1, 0.1, 3, 3),
                (Sensor, Alert, 0.5, 0.0, 2, 2),
            ]
        );
        assert!(s
            .alarms((2.8, 7.1))
            .iter()
            .all(|(_, _, c)| c.latch && c.trip == Trip::Above));
    }
}
