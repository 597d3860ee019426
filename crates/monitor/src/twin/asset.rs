//! The twin of one asset in step with its data: each window of its sensor
//! is checked for sensor faults, fitted and filtered, checked for
//! conformance with the model, and evaluated by the alarms. Every quantity
//! is SI here; the operator's units are met only in the settings, the
//! alarms ([`Kind::alarm_unit_per_si`]) and [`Estimates`].

use super::bank::AlarmBank;
use super::commission::BaselineWindow;
use super::commissioned::Correction;
use super::conformance::{conformance, Compared, Conformance};
use super::estimator::{days_between, fit, FitConfig, Tracker, PRIOR_SIGMA_M};
use super::evidence::{self, Evidence};
use super::features::{self, Features, Lines};
use super::lines::{LineTracker, UnexplainedLine};
use super::live::{LivePredictor, LiveStats};
use super::map::SensitivityMap;
use super::model::Params;
use super::reference::Reference;
use super::schedule::{Schedule, ScheduleConfig};
use super::sensor::window_fault;
use super::settings::TwinSettings;
use super::snapshot::Snapshot;
use super::split::{BearingClearance, PedestalWeight};
use super::vocabulary::{AlarmEvent, Kind, Severity};
use crate::alarm::Alarm;
use rotortwin_model::analysis::Spectrum;
use serde::Serialize;
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    pub value: f64,
    pub sigma: f64,
}

/// The drift estimates as users read them: clearance in um, eccentricity
/// in m.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Estimates {
    pub clearance_um: Estimate,
    pub eccentricity_m: Estimate,
    /// What the clearance is of: one sensor's fit gives one value for both
    /// bearings ([`bearings::COMBINED`]); with a sensor at each bearing it
    /// is the larger bearing's ([`bearings::LARGEST`]).
    pub clearance_of: &'static str,
    /// Each bearing's clearance, with a sensor at each bearing (empty with
    /// one sensor).
    pub bearings: Vec<BearingClearance>,
    /// With a sensor at each bearing, commissioned with pedestal
    /// hypotheses: each hypothesis's weight, the machine file's first
    /// (empty otherwise).
    pub pedestals: Vec<PedestalWeight>,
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
    /// Where conformance's prediction came from (None when not evaluated).
    pub prediction: Option<PredictionReport>,
    pub events: Vec<AlarmEvent>,
    /// Measured lines the model does not predict, persisting (reported,
    /// never alarmed: `lines`).
    pub unexplained_lines: Vec<UnexplainedLine>,
    /// What the window measured, for a commissioning's baseline (not
    /// published).
    #[serde(skip)]
    pub measured: BaselineWindow,
}

/// The prediction a window was checked against.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredictionReport {
    /// "live" (the model run for the window) or "map" (interpolated).
    pub source: &'static str,
    /// The speed the prediction is for [r/min] (live: the measured speed
    /// rounded to `live_speed_step_rpm`).
    pub speed_rpm: f64,
    /// Compute time of the live run [s] (0 for the map, and without a clock).
    pub compute_s: f64,
    /// The live run started from the static equilibrium (the first window,
    /// or the first after a failure).
    pub cold_start: bool,
    /// Why a live prediction fell back to the map.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fallback: Option<String>,
}

impl PredictionReport {
    /// A prediction interpolated in a map.
    pub fn map(speed_rpm: f64) -> Self {
        PredictionReport {
            source: "map",
            speed_rpm,
            compute_s: 0.0,
            cold_start: false,
            fallback: None,
        }
    }
}

/// A monotonic clock [ns], injected to time the live prediction.
pub type Clock = Arc<dyn Fn() -> u64 + Send + Sync>;

/// The longest shelve an operator may ask for [s]: 30 days.
pub const MAX_SHELVE_S: f64 = 30.0 * 86_400.0;

/// One rotor direction of the twin's sensor in a window: the samples
/// [m/s^2], their Hann amplitude spectrum and RMS (mean removed), as the
/// window's indicators computed them.
#[derive(Debug, Clone, Copy)]
pub struct Axis<'a> {
    pub samples: &'a [f64],
    pub spectrum: &'a Spectrum,
    pub rms_m_per_s2: f64,
}

/// One window of the twin's sensor.
#[derive(Debug, Clone, Copy)]
pub struct TwinWindow<'a> {
    /// When the window's first sample was taken (sensor clock) [ns].
    pub t0_ns: i64,
    /// Its rotor x and y directions.
    pub x: Axis<'a>,
    pub y: Axis<'a>,
    pub fs_hz: f64,
    /// The speed in use [r/min].
    pub speed_rpm: f64,
    /// The largest velocity RMS of the window's axes [m/s].
    pub velocity_rms_m_per_s: f64,
    /// Blocks lost and received since the previous window.
    pub lost_blocks: u64,
    pub received_blocks: u64,
    /// When the window's last block arrived (receiving clock) [ns].
    pub recv_ns: i64,
}

impl TwinWindow<'_> {
    /// When the window ends (sensor clock) [ns]: the time of its events.
    pub fn end_ns(&self) -> i64 {
        self.t0_ns
            .saturating_add((self.x.samples.len() as f64 / self.fs_hz * 1e9) as i64)
    }
}

/// Lines scaled by a ratio of speeds (they are proportional to the speed).
fn scaled_lines(l: Lines, ratio: f64) -> Lines {
    Lines {
        mesh_hz: l.mesh_hz * ratio,
        vc_hz: l.vc_hz * ratio,
    }
}

/// The uncommissioned twin's learning windows (at least one).
fn cfg_learning(cfg: &TwinSettings) -> usize {
    cfg.uncommissioned_learning_captures.max(1) as usize
}

/// How long a sensor has after a restart to be heard from before its
/// silence is alarmed [ns].
pub const RESUME_GRACE_NS: f64 = 10e9;

/// 1 for a true condition, 0 for a false one: the value of a flag alarm.
fn flag(on: bool) -> f64 {
    if on {
        1.0
    } else {
        0.0
    }
}

pub struct AssetTwin {
    pub asset: String,
    pub cfg: TwinSettings,
    map: Arc<SensitivityMap>,
    lines: Lines,
    nominal: Params,
    tracker: Tracker,
    alarms: AlarmBank,
    pub windows: u64,
    pub passes: u64,
    pub evaluated: u64,
    /// Sound windows spent learning the provisional reference (not fitted,
    /// not counted in `evaluated`).
    pub learning_windows: u64,
    last_window_ns: Option<i64>,
    /// Restored from a snapshot and no time seen since: the next
    /// [`AssetTwin::on_time`] marks when the twin came back.
    resuming: bool,
    /// When the twin came back from a snapshot (UTC ns).
    resumed_ns: Option<i64>,
    /// The twin sensor's capture schedule: when its silence is alarmed.
    schedule: Schedule,
    /// The sensor alarm's condition is the sensor's silence (not a window
    /// fault): the next window ends it.
    silent: bool,
    /// When the last window the filters took started (data time): the
    /// next one's time step.
    last_fit_t0_ns: Option<i64>,
    /// The last window counted as an independent capture (of the model's
    /// evidence), and as a fresh measurement (data that does not overlap
    /// the last counted window's).
    evidence: Evidence,
    measured: Evidence,
    last_step: Option<TwinStep>,
    live: Option<LivePredictor>,
    clock: Option<Clock>,
    /// The B/C and C/D boundaries of the asset's ISO group [mm/s].
    iso_limits_mm_s: (f64, f64),
    /// What the predictions are relative to (docs/twin.md, "Commissioning").
    reference: Reference,
    unexplained: LineTracker,
    /// Clearance per bearing, with a sensor at each bearing.
    split: Option<bearings::SplitLink>,
}

impl AssetTwin {
    /// `iso_limits_mm_s`: the B/C and C/D boundaries of the asset's group.
    pub fn new(
        asset: &str,
        cfg: TwinSettings,
        map: Arc<SensitivityMap>,
        lines_at_nominal: Lines,
        nominal: Params,
        iso_limits_mm_s: (f64, f64),
    ) -> Self {
        let alarms = AlarmBank::new(asset, cfg.alarms(iso_limits_mm_s));
        let q = [cfg.wear_rate_walk_m_per_day(), cfg.eccentricity_walk_m_per_day()];
        let tracker = Tracker::new(nominal, PRIOR_SIGMA_M, q, map.range().0 .1);
        let needed = cfg_learning(&cfg);
        let schedule = Schedule::new(ScheduleConfig::default(), cfg.no_data_s);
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
            learning_windows: 0,
            last_window_ns: None,
            resuming: false,
            resumed_ns: None,
            schedule,
            silent: false,
            last_fit_t0_ns: None,
            evidence: Evidence::default(),
            measured: Evidence::default(),
            last_step: None,
            live: None,
            clock: None,
            iso_limits_mm_s,
            reference: Reference::Learning {
                residuals: Vec::new(),
                needed,
            },
            unexplained: LineTracker::default(),
            split: None,
        }
    }

    /// The twin as commissioned: its reference is the healthy baseline
    /// (the correction's offsets), its filters start at the state at
    /// installation, and the ISO alert is the baseline's. Its map and live
    /// model must be the calibrated machine's.
    pub fn commissioned(mut self, c: Correction) -> Self {
        let alert = c.iso_alert_mm_s.min(self.iso_limits_mm_s.1);
        self.alarms = AlarmBank::new(&self.asset, self.cfg.alarms((alert, self.iso_limits_mm_s.1)));
        let q = [
            self.cfg.wear_rate_walk_m_per_day(),
            self.cfg.eccentricity_walk_m_per_day(),
        ];
        self.tracker = Tracker::new(c.state, PRIOR_SIGMA_M, q, self.map.range().0 .1);
        self.nominal = c.state;
        self.reference = Reference::Commissioned(c);
        self
    }

    /// What the twin predicts relative to.
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// The commissioning in use (None: uncommissioned).
    pub fn commissioning(&self) -> Option<&Correction> {
        match &self.reference {
            Reference::Commissioned(c) => Some(c),
            _ => None,
        }
    }

    /// Predicts each window live with `live` (`prediction = "live"`).
    pub fn with_live(mut self, live: LivePredictor) -> Self {
        self.live = Some(live);
        self
    }

    /// Times the live prediction with `clock` (without one it reads 0).
    pub fn set_clock(&mut self, clock: Clock) {
        self.clock = Some(clock);
    }

    /// What the live predictor has done (None: the twin predicts from the map).
    pub fn live_stats(&self) -> Option<LiveStats> {
        self.live.as_ref().map(|l| l.stats)
    }

    pub fn alarms(&self) -> &[(Kind, Severity, Alarm)] {
        self.alarms.alarms()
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

    /// One window of the twin's sensor: sensor faults first (a faulty
    /// sensor suppresses the machine alarms), then, when the sensor is
    /// sound, the fit, conformance and machine alarms.
    pub fn on_window(&mut self, w: TwinWindow<'_>) -> TwinStep {
        let now = w.end_ns();
        self.windows += 1;
        let duration_s = w.x.samples.len() as f64 / w.fs_hz;
        self.on_data(w.recv_ns, w.t0_ns, w.end_ns(), duration_s);
        // No-data is judged on the receiving clock, so an offset sensor
        // clock cannot fake it.
        self.last_window_ns = Some(w.recv_ns);
        // A model-based alarm's evidence is a capture independent of its
        // model-form error (`independence_s`); a measured one's (the
        // sensor's faults, the ISO velocity) data that does not overlap
        // the last counted window's: its noise is its own.
        let stretch = self.schedule.stretch_t0_ns();
        let independent = self.evidence.count(w.t0_ns, stretch, self.cfg.independence_s);
        let fresh = self.measured.count(w.t0_ns, stretch, duration_s);
        let fault = window_fault(&self.cfg, &w);
        // A window ends a silence: the sensor alarm it raised clears at
        // once and this window is judged on its own; a window fault's
        // alarm keeps its persistence.
        let mut events = match std::mem::take(&mut self.silent) {
            true => self
                .alarms
                .evaluate_persisted(Kind::Sensor, flag(fault.is_some()), now),
            false => self
                .alarms
                .evaluate_as(Kind::Sensor, flag(fault.is_some()), now, fresh),
        };
        let faulty = fault.is_some() || self.alarms.condition(Kind::Sensor);
        events.extend(self.alarms.suppress_machine(faulty, now));
        let mut measured = BaselineWindow {
            speed_rpm: w.speed_rpm,
            features: Features::default(),
            velocity_rms_m_per_s: w.velocity_rms_m_per_s,
            sensor_fault: fault
                .or(faulty.then_some("sensor alarm active"))
                .map(String::from),
        };
        let (conformance, prediction) = match faulty {
            false => {
                let (c, p, m) = self.evaluate(&w, now, [independent, fresh], &mut events);
                measured.features = m;
                (Some(c), Some(p))
            }
            true => (None, None),
        };
        let step = TwinStep {
            asset: self.asset.clone(),
            t0_ns: w.t0_ns,
            conformance,
            estimates: self.estimates(),
            sensor_fault: fault,
            prediction,
            events,
            unexplained_lines: self.unexplained.report(),
            measured,
        };
        self.last_step = Some(step.clone());
        step
    }

    /// A sound window: fit and filter the estimates, check conformance at
    /// them, and evaluate the machine alarms (`[independent, fresh]`: the
    /// window is an independent capture of the model's evidence, and fresh
    /// data of a measurement's, [`Evidence`]).
    fn evaluate(
        &mut self,
        w: &TwinWindow<'_>,
        now: i64,
        [independent, fresh]: [bool; 2],
        events: &mut Vec<AlarmEvent>,
    ) -> (Conformance, PredictionReport, Features) {
        let speed_rpm = w.speed_rpm;
        let spectra = [w.x.spectrum, w.y.spectrum];
        let m = features::from_spectra(spectra, self.lines_at(speed_rpm));
        let learning = self.learn(&m, speed_rpm, independent);
        // The reference as it stands after this window's learning, at its speed.
        let cfg = self.fit_config(speed_rpm);
        if !learning {
            self.track(&m, speed_rpm, &cfg, w.t0_ns);
        }
        self.split_window(w.t0_ns, speed_rpm, &m);
        let est = self.tracker.params();
        let (c, report) = match self.split_prediction(speed_rpm) {
            // Two sensors: the two-bearing map at the split's estimates.
            Some(sp) => {
                let compared = Compared {
                    measured: &m,
                    predicted: &sp.features,
                    cell: &sp.cell,
                    spectra,
                    uncertainty: sp.uncertainty,
                };
                (
                    conformance(&self.cfg, &compared),
                    PredictionReport::map(speed_rpm),
                )
            }
            None => self.conform(w, &m, est, &cfg.offset),
        };
        // While learning, conformance is neither counted nor alarmed and
        // the drift alarms see nothing: the reference is not there yet.
        if !learning {
            self.evaluated += 1;
            if c.pass {
                self.passes += 1;
            }
        }
        // The drift alarms see the estimates less k sigmas (by default
        // k = 0 commissioned, 1.5 uncommissioned): past a limit only when
        // the estimate is that sure of it. A split not yet ready raises none.
        let drift = self.drift();
        let (est, sigma) = drift.unwrap_or((est, [0.0; 2]));
        let k = self.alarm_sigmas();
        let de = (est.eccentricity_m - self.nominal.eccentricity_m).abs();
        let on = flag(!learning && drift.is_some());
        for (kind, value, counts) in [
            (Kind::Conformance, on * flag(!c.pass), independent),
            (
                Kind::Clearance,
                on * (est.clearance_m - k * sigma[0]).max(0.0),
                independent,
            ),
            (Kind::Eccentricity, on * (de - k * sigma[1]).max(0.0), independent),
            (Kind::Iso20816, w.velocity_rms_m_per_s, fresh),
        ] {
            events.extend(self.alarms.evaluate_as(kind, value, now, counts));
        }
        (c, report, m)
    }

    /// The lines at a speed (they scale with it from the nominal's).
    fn lines_at(&self, speed_rpm: f64) -> Lines {
        scaled_lines(self.lines, speed_rpm / self.map.spec.nominal_rpm())
    }

    /// Fits a window's features and updates the drift filters with the fit,
    /// over the plant time since the last fitted window (its start `t0_ns`,
    /// data time).
    fn track(&mut self, m: &Features, speed_rpm: f64, cfg: &FitConfig, t0_ns: i64) {
        tracing::trace!(values = ?m.values, noise = ?m.noise, speed_rpm, "twin features");
        let dt = days_between(self.last_fit_t0_ns, t0_ns);
        if let Some(f) = fit(&self.map, m, speed_rpm, cfg, Some(self.tracker.e_belief(dt))) {
            tracing::trace!(fit = ?f, "twin fit");
            let w = evidence::weight(
                self.last_fit_t0_ns,
                t0_ns,
                self.schedule.stretch_t0_ns(),
                self.cfg.independence_s,
            );
            self.tracker.update(&f, dt, w);
            self.tracker.shared = match self.reference.correction() {
                Some(c) => crate::twin::shared::one_sensor(
                    &self.map,
                    m,
                    speed_rpm,
                    cfg,
                    self.tracker.params(),
                    c.state,
                    self.cfg.sensitivity_error,
                ),
                None => [0.0; 2],
            };
            self.last_fit_t0_ns = Some(self.last_fit_t0_ns.map_or(t0_ns, |l| l.max(t0_ns)));
        }
    }

    /// Operator acknowledgement of the alarms of a kind and severity (None:
    /// any), or all.
    pub fn acknowledge(
        &mut self,
        kind: Option<Kind>,
        severity: Option<Severity>,
        by: &str,
        comment: &str,
        now: i64,
    ) -> Vec<AlarmEvent> {
        let select = |k, s| kind.is_none_or(|x| x == k) && severity.is_none_or(|x| x == s);
        self.alarms.acknowledge(select, by, comment, now)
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
        self.alarms.shelve(kind, severity, until_ns, now)
    }
}

mod bearings;
mod persist;
mod predicting;
mod referencing;
mod silence;

pub use bearings::{COMBINED, LARGEST};

#[cfg(test)]
mod tests;
