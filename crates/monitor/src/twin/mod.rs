//! The twin in step with the data, per asset: conformance of the measured
//! window with the model's prediction (the paper's 5 % / 10 % tolerances),
//! drift estimation of bearing clearance and roller eccentricity, sensor
//! health, and the alarms. Pure: windows and time come in as values.
//!
//! The model itself runs ahead of time: [`map::SensitivityMap`] holds its
//! features over a grid of speed, clearance and eccentricity; per window the
//! twin interpolates it at the measured speed and current estimates.

pub mod estimator;
pub mod features;
pub mod map;
pub mod model;
pub mod sensitivity;

use crate::alarm::{Alarm, AlarmConfig, Direction, State, Transition};
use estimator::{fit, FitConfig, Tracker, DETECT_SNR};
use features::Features;
use map::SensitivityMap;
use model::Params;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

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
    /// Consecutive windows to raise and to clear a machine alarm.
    pub persistence: u32,
    /// Consecutive failing (passing) windows to raise (clear) conformance lost.
    pub conformance_persistence: u32,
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
    /// Drift filters: change of the clearance wear rate per window^2, and
    /// the eccentricity random walk per window.
    pub clearance_rate_change_um: f64,
    pub eccentricity_walk_mm: f64,
    /// Relative model-form error of each feature in the fit.
    pub model_floor: f64,
    /// Latch alarms (stay active until acknowledged and reset).
    pub latch: bool,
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
            frequency_tolerance: 0.05,
            amplitude_tolerance: 0.05,
            time_amplitude_tolerance: 0.10,
            amplitude_check_snr: 20.0,
            dead_axis_rms_m_per_s2: 0.003,
            saturation_m_per_s2: 156.9,
            max_loss_ratio: 0.2,
            no_data_s: 60.0,
            clearance_rate_change_um: 0.3,
            eccentricity_walk_mm: 0.1,
            model_floor: 0.05,
            latch: false,
        }
    }
}

/// One conformance check of a window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    pub name: &'static str,
    pub measured: f64,
    pub predicted: f64,
    /// |measured - predicted| / predicted.
    pub ratio: f64,
    pub tolerance: f64,
    pub pass: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Conformance {
    pub checks: Vec<Check>,
    pub pass: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    pub value: f64,
    pub sigma: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimates {
    pub clearance_um: Estimate,
    pub eccentricity_m: Estimate,
}

/// An alarm transition.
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

/// What one window did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TwinStep {
    pub asset: String,
    pub t0_ns: i64,
    /// None when the sensor was faulty (not evaluated).
    pub conformance: Option<Conformance>,
    pub estimates: Estimates,
    pub sensor_fault: Option<&'static str>,
    pub events: Vec<AlarmEvent>,
}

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
}

fn lenient_tracker<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Tracker>, D::Error> {
    let v = serde_json::Value::deserialize(d)?;
    Ok(serde_json::from_value::<Tracker>(v)
        .ok()
        .filter(Tracker::is_valid))
}

/// The longest shelve an operator may ask for [s]: 30 days.
pub const MAX_SHELVE_S: f64 = 30.0 * 86_400.0;

/// One rotor direction of the twin's sensor in a window: the samples
/// [m/s^2], their Hann amplitude spectrum and RMS (mean removed), as the
/// window's indicators computed them.
#[derive(Debug, Clone, Copy)]
pub struct Axis<'a> {
    pub samples: &'a [f64],
    pub spectrum: &'a rotortwin_model::analysis::Spectrum,
    pub rms_m_per_s2: f64,
}

pub struct AssetTwin {
    pub asset: String,
    pub cfg: TwinSettings,
    map: Arc<SensitivityMap>,
    lines: features::Lines,
    nominal: Params,
    tracker: Tracker,
    alarms: Vec<(Kind, Severity, Alarm)>,
    pub windows: u64,
    pub passes: u64,
    pub evaluated: u64,
    last_window_ns: Option<i64>,
    last_step: Option<TwinStep>,
}

fn alarm(limit: f64, deadband: f64, n: u32, latch: bool) -> Alarm {
    Alarm::new(AlarmConfig {
        limit,
        deadband,
        direction: Direction::Above,
        raise_count: n.max(1),
        clear_count: n.max(1),
        latch,
    })
}

impl AssetTwin {
    /// `iso_limits_mm_s`: the B/C and C/D boundaries of the asset's group.
    pub fn new(
        asset: &str,
        cfg: TwinSettings,
        map: Arc<SensitivityMap>,
        lines_at_nominal: features::Lines,
        nominal: Params,
        iso_limits_mm_s: (f64, f64),
    ) -> Self {
        let n = cfg.persistence;
        let l = cfg.latch;
        let alarms = vec![
            (
                Kind::Conformance,
                Severity::Alert,
                alarm(0.5, 0.0, cfg.conformance_persistence, l),
            ),
            (
                Kind::Clearance,
                Severity::Alert,
                alarm(cfg.clearance_alert_um, cfg.clearance_deadband_um, n, l),
            ),
            (
                Kind::Clearance,
                Severity::Danger,
                alarm(cfg.clearance_danger_um, cfg.clearance_deadband_um, n, l),
            ),
            (
                Kind::Eccentricity,
                Severity::Alert,
                alarm(cfg.eccentricity_alert_mm, cfg.eccentricity_deadband_mm, n, l),
            ),
            (
                Kind::Eccentricity,
                Severity::Danger,
                alarm(cfg.eccentricity_danger_mm, cfg.eccentricity_deadband_mm, n, l),
            ),
            (
                Kind::Iso20816,
                Severity::Alert,
                alarm(iso_limits_mm_s.0, 0.1, n, l),
            ),
            (
                Kind::Iso20816,
                Severity::Danger,
                alarm(iso_limits_mm_s.1, 0.1, n, l),
            ),
            (Kind::Sensor, Severity::Alert, alarm(0.5, 0.0, 2, l)),
        ];
        let tracker = Tracker::new(
            nominal,
            [30e-6, 1e-3],
            [
                cfg.clearance_rate_change_um * 1e-6,
                cfg.eccentricity_walk_mm * 1e-3,
            ],
            map.range().0 .1,
        );
        AssetTwin {
            asset: asset.to_string(),
            cfg,
            map,
            lines: lines_at_nominal,
            nominal,
            tracker,
            alarms,
            windows: 0,
            passes: 0,
            evaluated: 0,
            last_window_ns: None,
            last_step: None,
        }
    }

    pub fn estimates(&self) -> Estimates {
        let s = self.tracker.sigma();
        let p = self.tracker.params();
        Estimates {
            clearance_um: Estimate {
                value: p.clearance_m * 1e6,
                sigma: s[0] * 1e6,
            },
            eccentricity_m: Estimate {
                value: p.eccentricity_m,
                sigma: s[1],
            },
        }
    }

    pub fn alarms(&self) -> &[(Kind, Severity, Alarm)] {
        &self.alarms
    }

    pub fn last_step(&self) -> Option<&TwinStep> {
        self.last_step.as_ref()
    }

    pub fn pass_ratio(&self) -> f64 {
        if self.evaluated == 0 {
            f64::NAN
        } else {
            self.passes as f64 / self.evaluated as f64
        }
    }

    fn event(&self, k: Kind, s: Severity, a: &Alarm, t: Transition, now: i64) -> AlarmEvent {
        AlarmEvent {
            asset: self.asset.clone(),
            kind: k,
            severity: s,
            transition: t,
            state: a.state,
            time_ns: now,
            value: a.value,
            limit: a.cfg.limit,
        }
    }

    fn eval(&mut self, kind: Kind, value: f64, now: i64, out: &mut Vec<AlarmEvent>) {
        self.eval_with(kind, value, now, out, Alarm::evaluate);
    }

    fn eval_with(
        &mut self,
        kind: Kind,
        value: f64,
        now: i64,
        out: &mut Vec<AlarmEvent>,
        evaluate: fn(&mut Alarm, f64, i64) -> Vec<Transition>,
    ) {
        for i in 0..self.alarms.len() {
            if self.alarms[i].0 != kind {
                continue;
            }
            let ts = evaluate(&mut self.alarms[i].2, value, now);
            for t in ts {
                let (k, s, a) = &self.alarms[i];
                out.push(self.event(*k, *s, a, t, now));
            }
        }
    }

    fn suppress_machine(&mut self, on: bool, now: i64, out: &mut Vec<AlarmEvent>) {
        for i in 0..self.alarms.len() {
            if !self.alarms[i].0.is_machine() {
                continue;
            }
            let ts = self.alarms[i].2.set_suppressed(on, now);
            for t in ts {
                let (k, s, a) = &self.alarms[i];
                out.push(self.event(*k, *s, a, t, now));
            }
        }
    }

    fn sensor_condition(&self) -> bool {
        self.alarms
            .iter()
            .any(|(k, _, a)| *k == Kind::Sensor && a.condition)
    }

    /// One window of the twin's sensor: its rotor x and y axes, the speed
    /// in use, the largest velocity RMS of the window [m/s], the blocks lost
    /// and received since the previous window, and when the window's last
    /// block arrived.
    #[allow(clippy::too_many_arguments)]
    pub fn on_window(
        &mut self,
        t0_ns: i64,
        x: Axis<'_>,
        y: Axis<'_>,
        fs_hz: f64,
        speed_rpm: f64,
        velocity_rms_m_per_s: f64,
        lost: u64,
        received: u64,
        recv_ns: i64,
    ) -> TwinStep {
        let now = t0_ns.saturating_add((x.samples.len() as f64 / fs_hz * 1e9) as i64);
        self.windows += 1;
        // No-data is judged on the receiving clock, so an offset sensor
        // clock cannot fake it.
        self.last_window_ns = Some(recv_ns);
        let mut events = Vec::new();
        let sat = x
            .samples
            .iter()
            .chain(y.samples)
            .any(|v| v.abs() >= self.cfg.saturation_m_per_s2);
        let loss = lost as f64 / (lost as f64 + received as f64).max(1.0);
        let fault = if x.rms_m_per_s2 < self.cfg.dead_axis_rms_m_per_s2 {
            Some("dead_axis_x")
        } else if y.rms_m_per_s2 < self.cfg.dead_axis_rms_m_per_s2 {
            Some("dead_axis_y")
        } else if sat {
            Some("saturation")
        } else if loss > self.cfg.max_loss_ratio {
            Some("packet_loss")
        } else {
            None
        };
        self.eval(
            Kind::Sensor,
            if fault.is_some() { 1.0 } else { 0.0 },
            now,
            &mut events,
        );
        let faulty = fault.is_some() || self.sensor_condition();
        self.suppress_machine(faulty, now, &mut events);
        let mut conformance = None;
        if !faulty {
            let lines = features::Lines {
                mesh_hz: self.lines.mesh_hz * speed_rpm / self.nominal_speed(),
                vc_hz: self.lines.vc_hz * speed_rpm / self.nominal_speed(),
            };
            let spectra = [x.spectrum, y.spectrum];
            let m = features::from_spectra(spectra, lines);
            let cfg = FitConfig {
                model_floor: self.cfg.model_floor,
            };
            tracing::trace!(values = ?m.values, noise = ?m.noise, speed_rpm, "twin features");
            if let Some(f) = fit(&self.map, &m, speed_rpm, &cfg, Some(self.tracker.e_belief())) {
                tracing::trace!(fit = ?f, "twin fit");
                self.tracker.update(&f);
            }
            let est = self.tracker.params();
            let pred = self.map.predict(speed_rpm, est);
            let cell = self.map.bracketing(speed_rpm, est);
            let c = self.conformance(&m, &pred, &cell, spectra);
            self.evaluated += 1;
            if c.pass {
                self.passes += 1;
            }
            self.eval(
                Kind::Conformance,
                if c.pass { 0.0 } else { 1.0 },
                now,
                &mut events,
            );
            self.eval(Kind::Clearance, est.clearance_m * 1e6, now, &mut events);
            let de = (est.eccentricity_m - self.nominal.eccentricity_m).abs() * 1e3;
            self.eval(Kind::Eccentricity, de, now, &mut events);
            self.eval(Kind::Iso20816, velocity_rms_m_per_s * 1e3, now, &mut events);
            conformance = Some(c);
        }
        let step = TwinStep {
            asset: self.asset.clone(),
            t0_ns,
            conformance,
            estimates: self.estimates(),
            sensor_fault: fault,
            events,
        };
        self.last_step = Some(step.clone());
        step
    }

    fn nominal_speed(&self) -> f64 {
        self.map.spec.nominal_rpm()
    }

    /// The checks of paper section 3 on one window:
    /// - peak frequencies within 5 %: the gear-mesh line, and the support
    ///   mode (the model's largest peak in 150-350 Hz, looked for in the
    ///   measured spectrum within +-10 %). Which peak is the largest is not
    ///   a quantity that interpolates: below about 20 um of clearance it
    ///   changes from one grid point to the next. The prediction is the
    ///   peak of whichever grid point of the estimate's cell matches best,
    ///   so the check asks whether the measurement shows a peak the model
    ///   predicts for parameters within that cell;
    /// - peak amplitudes within 5 %: the mesh and varying-compliance lines,
    ///   when they stand `amplitude_check_snr` above the noise (below that
    ///   noise alone moves them by more than the tolerance);
    /// - time-domain amplitude within 10 %: the RMS of the 10-1000 Hz
    ///   acceleration with the noise floor's share removed (the peak value
    ///   is biased upwards by sensor noise that the model does not carry).
    fn conformance(
        &self,
        m: &Features,
        p: &Features,
        cell: &[&Features],
        spectra: [&rotortwin_model::analysis::Spectrum; 2],
    ) -> Conformance {
        let mut checks = Vec::new();
        let c = &self.cfg;
        let mut push = |name: &'static str, meas: f64, pred: f64, tol: f64| {
            let ratio = if pred.abs() > 0.0 {
                (meas - pred).abs() / pred.abs()
            } else {
                f64::INFINITY
            };
            checks.push(Check {
                name,
                measured: meas,
                predicted: pred,
                ratio,
                tolerance: tol,
                pass: ratio <= tol,
            });
        };
        const NAMES: [[&str; 5]; 2] = [
            [
                "mesh_frequency_x",
                "mode_frequency_x",
                "mesh_amplitude_x",
                "vc_amplitude_x",
                "rms_amplitude_x",
            ],
            [
                "mesh_frequency_y",
                "mode_frequency_y",
                "mesh_amplitude_y",
                "vc_amplitude_y",
                "rms_amplitude_y",
            ],
        ];
        for d in 0..2 {
            let snr = |i: usize| m.values[i] / m.noise[i].max(1e-12);
            if snr(d) > DETECT_SNR {
                push(NAMES[d][0], m.mesh_hz[d], p.mesh_hz[d], c.frequency_tolerance);
            }
            if snr(4 + d) > DETECT_SNR {
                let peak_near = |f0: f64| features::largest_bin_hz(spectra[d], 0.9 * f0, 1.1 * f0);
                let best = cell
                    .iter()
                    .filter(|n| n.values[4 + d] > DETECT_SNR * m.noise[4 + d] && n.mode_hz[d] > 0.0)
                    .map(|n| (peak_near(n.mode_hz[d]), n.mode_hz[d]))
                    .min_by(|a, b| ((a.0 - a.1).abs() / a.1).total_cmp(&((b.0 - b.1).abs() / b.1)));
                if let Some((found, f0)) = best {
                    push(NAMES[d][1], found, f0, c.frequency_tolerance);
                }
            }
            // Where the model itself varies from window to window (a
            // non-periodic response), a single window can only be expected
            // within two of its spreads.
            let tol = |base: f64, i: usize| base.max(2.0 * (p.spread[i].exp() - 1.0));
            if snr(d) >= c.amplitude_check_snr {
                push(
                    NAMES[d][2],
                    m.values[d],
                    p.values[d],
                    tol(c.amplitude_tolerance, d),
                );
            }
            if snr(2 + d) >= c.amplitude_check_snr {
                push(
                    NAMES[d][3],
                    m.values[2 + d],
                    p.values[2 + d],
                    tol(c.amplitude_tolerance, 2 + d),
                );
            }
            let rms = (m.values[6 + d].powi(2) - m.noise[6 + d].powi(2)).max(0.0).sqrt();
            push(
                NAMES[d][4],
                rms,
                p.values[6 + d],
                tol(c.time_amplitude_tolerance, 6 + d),
            );
        }
        let pass = checks.iter().all(|c| c.pass);
        Conformance { checks, pass }
    }

    /// Time passing without windows (no data is a sensor fault).
    pub fn on_time(&mut self, now_ns: i64) -> Vec<AlarmEvent> {
        let mut events = Vec::new();
        if let Some(last) = self.last_window_ns {
            if now_ns.saturating_sub(last) as f64 > self.cfg.no_data_s * 1e9 {
                // The silence has lasted no_data_s: persisted already,
                // whatever the sensor alarm's count in windows.
                self.eval_with(Kind::Sensor, 1.0, now_ns, &mut events, Alarm::evaluate_persisted);
                self.suppress_machine(true, now_ns, &mut events);
            }
        }
        events
    }

    /// Operator acknowledgement of one alarm, or all (kind None).
    pub fn acknowledge(
        &mut self,
        kind: Option<Kind>,
        severity: Option<Severity>,
        by: &str,
        comment: &str,
        now: i64,
    ) -> Vec<AlarmEvent> {
        let mut out = Vec::new();
        for i in 0..self.alarms.len() {
            let (k, s, _) = self.alarms[i];
            if kind.is_some_and(|x| x != k) || severity.is_some_and(|x| x != s) {
                continue;
            }
            if let Some(t) = self.alarms[i].2.acknowledge(now, by, comment) {
                let (k, s, a) = &self.alarms[i];
                out.push(self.event(*k, *s, a, t, now));
            }
            if let Some(t) = self.alarms[i].2.reset() {
                let (k, s, a) = &self.alarms[i];
                out.push(self.event(*k, *s, a, t, now));
            }
        }
        out
    }

    /// When a shelve of `duration_s` from `now` ends, or None when the
    /// duration is not a positive number of seconds up to
    /// [`MAX_SHELVE_S`] (a shelved alarm must come back: ISA-18.2 shelving
    /// is time-limited).
    pub fn shelve_until(now: i64, duration_s: f64) -> Option<i64> {
        (duration_s.is_finite() && duration_s > 0.0 && duration_s <= MAX_SHELVE_S)
            .then(|| now.saturating_add((duration_s * 1e9) as i64))
    }

    /// Shelves one alarm until `until_ns`.
    pub fn shelve(&mut self, kind: Kind, severity: Severity, until_ns: i64, now: i64) -> Vec<AlarmEvent> {
        let mut out = Vec::new();
        for i in 0..self.alarms.len() {
            if self.alarms[i].0 == kind && self.alarms[i].1 == severity {
                let t = self.alarms[i].2.shelve(until_ns);
                let (k, s, a) = &self.alarms[i];
                out.push(self.event(*k, *s, a, t, now));
            }
        }
        out
    }

    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            tracker: Some(self.tracker.clone()),
            alarms: self.alarms.clone(),
            windows: self.windows,
            passes: self.passes,
            evaluated: self.evaluated,
        }
    }

    /// Restores a snapshot taken with the same alarm set; alarms whose kind
    /// and severity are not in it keep their fresh state.
    pub fn restore(&mut self, s: Snapshot) {
        // Snapshot's reader has checked it (`lenient_tracker`).
        match s.tracker {
            Some(t) => self.tracker = t,
            None => tracing::warn!(
                asset = %self.asset,
                "the saved drift-filter state is of another version or malformed; the filters start afresh (alarms are restored)"
            ),
        }
        for (k, sv, a) in s.alarms {
            if let Some(slot) = self.alarms.iter_mut().find(|(k2, s2, _)| *k2 == k && *s2 == sv) {
                // Keep the configured limits; take the state.
                let cfg = slot.2.cfg;
                slot.2 = a;
                slot.2.cfg = cfg;
            }
        }
        self.windows = s.windows;
        self.passes = s.passes;
        self.evaluated = s.evaluated;
    }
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
        let p = model::Params {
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

    #[test]
    fn a_shelve_should_be_positive_and_at_most_thirty_days() {
        let now = 1_000;
        assert_eq!(AssetTwin::shelve_until(now, 60.0), Some(now + 60_000_000_000));
        for d in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e30, MAX_SHELVE_S + 1.0] {
            assert_eq!(AssetTwin::shelve_until(now, d), None, "{d}");
        }
        assert!(AssetTwin::shelve_until(i64::MAX - 10, MAX_SHELVE_S).is_some());
    }
}
