//! The twin's reference (commissioned or provisional) as it enters each
//! window: the fit's errors and corrections, the alarms' sigma gate, the
//! uncommissioned twin's learning, and the unexplained lines against the
//! live prediction.

use super::AssetTwin;
use super::TwinWindow;
use crate::twin::estimator::FitConfig;
use crate::twin::features::Features;
use crate::twin::lines;
use crate::twin::reference::{self, Reference};

impl AssetTwin {
    /// The one-sensor fit's feature errors and corrections: the
    /// reference's ([`Reference::fit_config`]), with the support band's
    /// further error (`support_band_floor`) added in quadrature.
    ///
    /// The two-bearing fit (`split`) takes the references' own. With this
    /// error there (measured 2026-12-17) plant C's bearing-1 wear read
    /// 46.0 um for 75 and raised no danger alarm at all (45.0 um and a
    /// danger 13 captures early without it), while plant D read 85.9 um
    /// (88.0), plant A 72.0 (72.3) and the own model 82.4 (83.3): a missed
    /// danger weighs more than those.
    ///
    /// With a reference, the fit also takes its sensitivity error
    /// (`sensitivity_error`, [`FitConfig::with_sensitivity`]) from the
    /// reference's state to the filter's.
    pub(super) fn fit_config(&self, speed_rpm: f64) -> FitConfig {
        let cfg = self
            .reference
            .fit_config(&self.cfg, speed_rpm)
            .with_support_band_floor(self.cfg.support_band_floor);
        match self.reference.correction() {
            Some(c) => {
                let ln = |p| self.map.predict(speed_rpm, p).ln_values();
                cfg.with_sensitivity(self.cfg.sensitivity_error, ln(self.tracker.params()), ln(c.state))
            }
            None => cfg,
        }
    }

    /// How fast a feature's error grows outside the reference's speeds.
    pub(super) fn speed_floor_per_pct(&self) -> f64 {
        self.reference.speed_floor_per_pct(&self.cfg)
    }

    /// How many sigmas past its limit a drift estimate must be.
    pub(super) fn alarm_sigmas(&self) -> f64 {
        match self.reference.is_commissioned() {
            true => self.cfg.drift_alarm_sigmas,
            false => self.cfg.uncommissioned_alarm_sigmas,
        }
    }

    /// Uncommissioned and still learning: adds the window's residuals
    /// against the model at the nominal state, when it is an independent
    /// capture (`independent`: the windows of one stretch share their
    /// model-form error, whose spread the reference learns), and when
    /// enough are in, makes them the provisional reference. True while
    /// learning (this window included): the window is not fitted and
    /// raises no alarm.
    pub(super) fn learn(&mut self, m: &Features, speed_rpm: f64, independent: bool) -> bool {
        if !matches!(self.reference, Reference::Learning { .. }) {
            return false;
        }
        if !independent {
            return true;
        }
        let r = reference::residuals(speed_rpm, m, &self.map.predict(speed_rpm, self.nominal));
        self.learning_windows += 1;
        let (alert, _) = self.iso_limits_mm_s;
        self.reference.learn(r, self.nominal, alert);
        if let Some(c) = self.reference.correction() {
            tracing::info!(asset = %self.asset, windows = self.learning_windows, offsets = ?c.offset,
                "uncommissioned: the first windows are the provisional reference (commission the asset for alarms relative to a checked baseline)");
        }
        true
    }

    /// The window's measured lines that the live prediction lacks.
    pub(super) fn track_lines(&mut self, w: &TwinWindow<'_>) {
        let Some(live) = self.live.as_ref() else {
            return;
        };
        let independent = self.evidence.counted(w.t0_ns);
        let (px, py) = live.window();
        for (d, (axis, p)) in [(&w.x, px), (&w.y, py)].into_iter().enumerate() {
            let ps = rotortwin_model::analysis::amplitude_spectrum(
                &p,
                w.fs_hz,
                rotortwin_model::analysis::Window::Hann,
            );
            let found = lines::unexplained(axis.spectrum, &ps);
            self.unexplained
                .update(d, &found, axis.spectrum.resolution_hz, independent);
        }
    }
}
