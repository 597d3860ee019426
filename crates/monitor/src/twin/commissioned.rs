//! What a commissioning gives the twin of an asset (the commissioning
//! itself, from a healthy baseline, is [`crate::twin::commission`]): the
//! residual the calibrated model cannot explain, per feature, as a
//! correction with its uncertainty; the machine's known state at
//! installation; and the ISO velocity alert from the baseline.
//!
//! A commissioned twin predicts `model x exp(offset)` for each feature, so
//! that the healthy baseline is its reference and drift is read from the
//! features relative to it, through the calibrated model's sensitivities.
//! Its fit takes each feature's error as `hypot(model_floor, spread)`: the
//! baseline's own window-to-window spread, never less than the floor.

use super::features::N;
use super::model::Params;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Correction {
    /// ln(measured / calibrated model) of each feature at the commissioned
    /// state, as a polynomial in the relative speed `ds = speed / ref - 1`:
    /// `offset + slope[0] ds + slope[1] ds^2`, fitted over the baseline's
    /// windows (each at its own speed). A plant's mounting resonance or
    /// supports move its lines' ratio to the model with speed (15-30 %
    /// over +-3 % of speed on the test plants), so a constant would leave
    /// that as drift.
    pub offset: [f64; N],
    pub slope: [[f64; 2]; N],
    /// The speed `ds` is relative to, and the range of the baseline's
    /// speeds [r/min]: outside it the correction is held at its end and the
    /// feature's error grows ([`Correction::floor_at`]).
    pub speed_ref_rpm: f64,
    pub speed_range_rpm: [f64; 2],
    /// Whether each feature was detected in enough baseline windows to be
    /// corrected; one that was not is fitted with the wide floor.
    pub corrected: [bool; N],
    /// The standard error of each offset.
    pub offset_sigma: [f64; N],
    /// For a feature the baseline did not detect (not `corrected`): the
    /// median over the baseline's windows of ln(detection bound / model),
    /// when it is below 0. The model predicted a line the plant did not
    /// show, so the plant's line is at most at the bound: the prediction
    /// is scaled down to it (the correction is an upper bound, not a
    /// measured ratio). None: the model too stayed under the bound.
    #[serde(default)]
    pub ceiling: [Option<f64>; N],
    /// For a feature the baseline did not detect while the model put it
    /// far under the detection bound (`reference::UNRESOLVED_RATIO`): the
    /// median noise level under it over the baseline's windows [feature
    /// units]. The plant's line at the commissioned state lies somewhere
    /// under it, whatever the model says, so the fit takes the model's
    /// error of that feature as this much in absolute terms
    /// (`FitConfig::absolute`): the feature says little while the model
    /// puts it under the noise (a varying-compliance line in its notch near
    /// the stated clearance), and counts in full once the line stands well
    /// above it. None: resolved, or checked by the censoring.
    #[serde(default)]
    pub unresolved: [Option<f64>; N],
    /// The healthy baseline's window-to-window spread of that log ratio
    /// about the polynomial.
    pub spread: [f64; N],
    /// The machine's state at installation (the baseline's).
    pub state: Params,
    /// The ISO 20816-3 velocity alert from the baseline [mm/s]: baseline +
    /// 0.25 x the zone-B limit, at most 1.25 x it.
    pub iso_alert_mm_s: f64,
    /// Which commissioning this is (the SHA-256 of its file's content
    /// without this field), for the summary, the health JSON and the logs.
    pub id: String,
}

/// The error of a feature the reference has no correction for.
pub const UNCORRECTED_FLOOR: f64 = 0.25;

impl Correction {
    /// The log correction of each feature at a speed: the polynomial
    /// within the baseline's speeds, continued along its tangent outside
    /// them (a mounting resonance or a support mode moves a line's ratio to
    /// the model smoothly with speed; a quadratic extrapolated would not be
    /// trusted, a constant is wrong by the trend).
    pub fn offset_at(&self, speed_rpm: f64) -> [f64; N] {
        let [lo, hi] = self.speed_range_rpm;
        let r = self.speed_ref_rpm;
        let edge = speed_rpm.clamp(lo, hi.max(lo));
        let (de, dx) = (edge / r - 1.0, (speed_rpm - edge) / r);
        let mut o = [0.0; N];
        for i in 0..N {
            if self.corrected[i] {
                let [b, c] = self.slope[i];
                o[i] = self.offset[i] + b * de + c * de * de + (b + 2.0 * c * de) * dx;
            } else if let Some(v) = self.ceiling[i] {
                o[i] = v.min(0.0);
            }
        }
        o
    }

    /// The error the correction adds to each feature outside the
    /// baseline's speeds (log units; 0 within them and for a feature
    /// without a correction): `per_pct` per % of speed beyond them (the
    /// settings' `speed_floor_per_pct`, or
    /// `uncommissioned_speed_floor_per_pct`), plus what the baseline says
    /// of the feature itself. Past the edge the correction follows its
    /// tangent ([`Correction::offset_at`]), a change no window measured,
    /// so that change counts as its own one-sigma error, |b + 2 c de| dx;
    /// and the quadratic's curvature says how far a tangent departs from
    /// the feature over dx, |c| dx^2 (de: the edge's speed and dx the
    /// distance past it, relative to the reference speed). A feature that
    /// moves fast with speed at the edge (a mounting resonance near a
    /// line) so weighs little where the baseline never went.
    pub fn extrapolation_at(&self, speed_rpm: f64, per_pct: f64) -> [f64; N] {
        let [lo, hi] = self.speed_range_rpm;
        let r = self.speed_ref_rpm;
        let edge = speed_rpm.clamp(lo, hi.max(lo));
        let (de, dx) = (edge / r - 1.0, ((speed_rpm - edge) / r).abs());
        std::array::from_fn(|i| {
            let [b, c] = self.slope[i];
            match self.corrected[i] {
                true => per_pct * 100.0 * dx + (b + 2.0 * c * de).abs() * dx + c.abs() * dx * dx,
                false => 0.0,
            }
        })
    }

    /// The model-form error of each feature at a speed: the baseline's
    /// spread, the offset's standard error and `model_floor` in
    /// quadrature, plus its extrapolation outside the baseline's speeds
    /// ([`Correction::extrapolation_at`]); [`UNCORRECTED_FLOOR`] for a
    /// feature without a correction.
    pub fn floor_at(&self, speed_rpm: f64, model_floor: f64, per_pct: f64) -> [f64; N] {
        let outside = self.extrapolation_at(speed_rpm, per_pct);
        let mut f = [UNCORRECTED_FLOOR.max(model_floor); N];
        for i in 0..N {
            if self.corrected[i] {
                f[i] = model_floor.hypot(self.spread[i]).hypot(self.offset_sigma[i]) + outside[i];
            }
        }
        f
    }

    /// Finite numbers and non-negative spreads (a restored or loaded
    /// correction is checked before use).
    pub fn is_valid(&self) -> bool {
        self.offset
            .iter()
            .chain(&self.offset_sigma)
            .chain(self.ceiling.iter().flatten())
            .all(|v| v.is_finite())
            && self.ceiling.iter().flatten().all(|v| v.abs() < 10.0)
            && self
                .unresolved
                .iter()
                .flatten()
                .all(|v| v.is_finite() && *v >= 0.0)
            && self
                .slope
                .iter()
                .flatten()
                .all(|v| v.is_finite() && v.abs() < 1e4)
            && self.speed_ref_rpm.is_finite()
            && self.speed_ref_rpm > 0.0
            && self.speed_range_rpm.iter().all(|v| v.is_finite())
            && self.speed_range_rpm[0] <= self.speed_range_rpm[1]
            && self.spread.iter().all(|v| v.is_finite() && *v >= 0.0)
            && self.offset.iter().all(|v| v.abs() < 10.0)
            && self.state.clearance_m.is_finite()
            && self.state.eccentricity_m.is_finite()
            && self.iso_alert_mm_s.is_finite()
            && self.iso_alert_mm_s > 0.0
    }
}

/// The ISO 10816-3 / 20816-3 practice for a velocity warning: the
/// baseline plus a quarter of the zone-B upper limit, capped at 1.25 x that
/// limit [mm/s].
pub fn iso_alert_mm_s(baseline_mm_s: f64, zone_b_limit_mm_s: f64) -> f64 {
    (baseline_mm_s + 0.25 * zone_b_limit_mm_s).min(1.25 * zone_b_limit_mm_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_iso_alert_should_be_baseline_plus_a_quarter_of_zone_b_capped_at_one_and_a_quarter() {
        // Group 2 rigid: zone B ends at 2.8 mm/s.
        assert!((iso_alert_mm_s(1.0, 2.8) - 1.7).abs() < 1e-12);
        // A rough baseline: the cap.
        assert!((iso_alert_mm_s(3.0, 2.8) - 3.5).abs() < 1e-12);
    }
}
