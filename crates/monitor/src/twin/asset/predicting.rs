//! The one-sensor twin's prediction of a window (the live run or the map)
//! and its conformance check against it.

use super::{scaled_lines, AssetTwin, Clock, PredictionReport, TwinWindow};
use crate::twin::conformance::{conformance, Compared, Conformance};
use crate::twin::features::{self, Features};
use crate::twin::model::Params;

impl AssetTwin {
    /// Conformance of a window with the one-sensor prediction at the
    /// estimates `est` (live or the map).
    pub(super) fn conform(
        &mut self,
        w: &TwinWindow<'_>,
        m: &Features,
        est: Params,
        offset: &[f64; features::N],
    ) -> (Conformance, PredictionReport) {
        let speed_rpm = w.speed_rpm;
        let (predicted, report) = self.predict(w.t0_ns, speed_rpm, est, offset);
        if report.source == "live" {
            self.track_lines(w);
        }
        // The support-mode check looks for the peak of the live run first,
        // then of the map's cell (see `conformance`).
        let mut cell = self.map.bracketing(speed_rpm, est);
        if report.source == "live" {
            cell.insert(0, &predicted);
        }
        let uncertainty = match self.reference.correction() {
            Some(c) => super::bearings::with_sensitivity(
                c.extrapolation_at(speed_rpm, self.speed_floor_per_pct()),
                self.cfg.sensitivity_error,
                &self.map.predict(speed_rpm, est),
                &self.map.predict(speed_rpm, c.state),
            ),
            None => [0.0; features::N],
        };
        let compared = Compared {
            measured: m,
            predicted: &predicted,
            cell: &cell,
            spectra: [w.x.spectrum, w.y.spectrum],
            uncertainty,
        };
        (conformance(&self.cfg, &compared), report)
    }

    /// The prediction at the window's speed and the estimates: the live run
    /// when there is a live predictor and its run succeeds, else the map.
    /// The live features take the map's window-to-window spread (one run
    /// gives one window, not its variability).
    fn predict(
        &mut self,
        t0_ns: i64,
        speed_rpm: f64,
        est: Params,
        offset: &[f64; features::N],
    ) -> (Features, PredictionReport) {
        let mut from_map = self.map.predict(speed_rpm, est);
        let correct = |f: &mut Features| {
            for (v, o) in f.values.iter_mut().zip(offset) {
                *v *= o.exp();
            }
        };
        correct(&mut from_map);
        let mut report = PredictionReport::map(speed_rpm);
        // The lines at the speed the model runs at (which the predictor
        // chooses: rounded, with hysteresis).
        let (base, nominal_rpm) = (self.lines, self.map.spec.nominal_rpm());
        let lines_at = move |rpm: f64| scaled_lines(base, rpm / nominal_rpm);
        let now = |c: &Option<Clock>| c.as_ref().map_or(0, |c| c());
        let started = now(&self.clock);
        let Some(live) = self.live.as_mut() else {
            return (from_map, report);
        };
        let run = live.predict(t0_ns, speed_rpm, est, lines_at);
        report.compute_s = now(&self.clock).saturating_sub(started) as f64 * 1e-9;
        live.record_compute(report.compute_s);
        match run {
            Ok(l) => {
                let mut f = l.features;
                correct(&mut f);
                f.spread = from_map.spread;
                report.source = "live";
                report.speed_rpm = l.speed_rpm;
                report.cold_start = l.cold;
                (f, report)
            }
            Err(e) => {
                tracing::warn!(asset = %self.asset, error = %e, "live prediction failed; this window is checked against the map");
                report.fallback = Some(e.to_string());
                (from_map, report)
            }
        }
    }
}
