//! What the twin's predictions are relative to.
//!
//! A plant differs from its model by 10-25 % in its line amplitudes before
//! anyone has fitted the model to it (sensor mounting, transmission error,
//! pedestals), and such a difference is constant in time: it is not noise,
//! and averaging windows does not shrink it. Taken at face value it reads as
//! drift (a 15 % stronger mesh line reads as +0.7 mm of eccentricity). So the
//! twin always predicts relative to a reference, a per-feature log
//! correction ([`Correction`]):
//! - **commissioned**: from `rotortwin commission` on a recorded healthy
//!   baseline at a stated state, with the model calibrated to it;
//! - **uncommissioned**: the twin learns a provisional reference from its
//!   first `uncommissioned_learning_captures` sound independent captures, taken as the
//!   machine file's nominal state (it raises no drift alarm while it
//!   learns), and then requires `uncommissioned_alarm_sigmas` (1.5) before a
//!   drift alarm. It alarms on change since it started; a machine already
//!   worn when the twin first saw it reads as nominal until commissioned
//!   (docs/twin.md, "Uncommissioned").

use super::commissioned::Correction;
use super::estimator::{detected, FitConfig, DETECT_SNR};
use super::features::{Features, N};
use super::model::Params;
use super::settings::TwinSettings;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Reference {
    /// From a commissioning on a healthy baseline.
    Commissioned(Correction),
    /// Uncommissioned, learning the provisional reference: each sound
    /// window's log residuals against the model at the nominal state.
    Learning {
        residuals: Vec<Residuals>,
        needed: usize,
    },
    /// Uncommissioned: the first windows, taken as the nominal state.
    Provisional(Correction),
}

impl Reference {
    /// The correction in use (None while learning).
    pub fn correction(&self) -> Option<&Correction> {
        match self {
            Reference::Commissioned(c) | Reference::Provisional(c) => Some(c),
            Reference::Learning { .. } => None,
        }
    }

    pub fn is_commissioned(&self) -> bool {
        matches!(self, Reference::Commissioned(_))
    }

    pub fn name(&self) -> &'static str {
        match self {
            Reference::Commissioned(_) => "commissioned",
            Reference::Learning { .. } => "learning",
            Reference::Provisional(_) => "provisional",
        }
    }

    /// Uncommissioned and still learning: adds a window's residuals, and
    /// when enough are in makes them the provisional reference (taken at
    /// `state`). True while learning, this window included; false (and
    /// nothing added) when the reference is already there.
    pub fn learn(&mut self, window: Residuals, state: Params, iso_alert_mm_s: f64) -> bool {
        let Reference::Learning { residuals, needed } = self else {
            return false;
        };
        residuals.push(window);
        if residuals.len() >= *needed {
            let c = correction_from(residuals, state, iso_alert_mm_s, "provisional".into());
            *self = Reference::Provisional(c);
        }
        true
    }

    /// How fast a feature's error grows outside the reference's speeds
    /// (per percent of speed).
    pub fn speed_floor_per_pct(&self, cfg: &TwinSettings) -> f64 {
        match self.is_commissioned() {
            true => cfg.speed_floor_per_pct,
            false => cfg.uncommissioned_speed_floor_per_pct,
        }
    }

    /// The fit's feature errors and corrections at a speed: the
    /// reference's spread and the uncertainty of its offset (at least the
    /// model floor), and its offsets; the model floor alone while learning.
    pub fn fit_config(&self, cfg: &TwinSettings, speed_rpm: f64) -> FitConfig {
        match self.correction() {
            Some(c) => FitConfig {
                floor: c.floor_at(speed_rpm, cfg.model_floor, self.speed_floor_per_pct(cfg)),
                offset: c.offset_at(speed_rpm),
                absolute: c.unresolved.map(|b| b.unwrap_or(0.0)),
                sensitivity_var: [0.0; N],
            },
            None => FitConfig::uniform(cfg.model_floor),
        }
    }

    /// Whether a restored reference can be used: finite numbers, and a
    /// learning count within reason.
    pub fn is_valid(&self) -> bool {
        match self {
            Reference::Commissioned(c) | Reference::Provisional(c) => c.is_valid(),
            Reference::Learning { residuals, needed } => {
                *needed <= 10_000
                    && residuals.len() <= *needed
                    && residuals.iter().all(|(s, r, b)| {
                        s.is_finite()
                            && r.iter().flatten().all(|v| v.is_finite())
                            && b.iter()
                                .flatten()
                                .all(|c| c.bound_ln.is_finite() && c.predicted_ln.is_finite())
                    })
            }
        }
    }
}

/// A window's log residual of each feature against a prediction, at its
/// speed, `ln(m_c / p)`, with `m_c` the value corrected for its noise as
/// the fit corrects it; None where the feature is not detected
/// ([`detected`]). Where it is not, the third array holds its detection
/// bound and the prediction instead ([`Censored`]).
pub fn residuals(speed_rpm: f64, m: &Features, predicted: &Features) -> Residuals {
    let (mut ratio, mut censored) = ([None; N], [None; N]);
    for i in 0..N {
        let (mv, n, pv) = (m.values[i], m.noise[i].max(1e-9), predicted.values[i]);
        if pv > 0.0 {
            ratio[i] = detected(mv, n).map(|mc| (mc / pv).ln());
            if ratio[i].is_none() {
                censored[i] = Some(Censored {
                    bound_ln: (DETECT_SNR * n).ln(),
                    predicted_ln: pv.ln(),
                });
            }
        }
    }
    (speed_rpm, ratio, censored)
}

/// A feature a window did not detect: ln of its detection bound
/// ([`DETECT_SNR`] noise levels) and ln of the prediction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Censored {
    pub bound_ln: f64,
    pub predicted_ln: f64,
}

/// One baseline window's speed [r/min], log residuals (where detected) and
/// detection bounds (where not).
pub type Residuals = (f64, [Option<f64>; N], [Option<Censored>; N]);

/// The polynomial degree in speed a set of windows supports: 0 over less
/// than 1 % of speed, 1 under 3 %, else 2; and never more than a quarter
/// of the windows allow (4 windows per coefficient).
fn degree(ds: &[f64]) -> usize {
    let (lo, hi) = ds
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &s| (a.min(s), b.max(s)));
    let span = hi - lo;
    let by_span = if span < 0.01 {
        0
    } else if span < 0.03 {
        1
    } else {
        2
    };
    by_span.min((ds.len() / 4).saturating_sub(1))
}

/// Least squares of `y` on `1, ds, ds^2` (the first `deg + 1`): the
/// coefficients and the residual spread (None when singular).
fn polyfit(ds: &[f64], y: &[f64], deg: usize) -> Option<([f64; 3], f64)> {
    let k = deg + 1;
    let a = nalgebra::DMatrix::from_fn(ds.len(), k, |r, c| ds[r].powi(c as i32));
    let b = nalgebra::DVector::from_column_slice(y);
    let svd = a.clone().svd(true, true);
    let x = svd.solve(&b, 1e-12).ok()?;
    let fitted = &a * &x;
    let ssr: f64 = (0..y.len()).map(|i| (y[i] - fitted[i]).powi(2)).sum();
    let dof = (y.len() - k).max(1) as f64;
    let mut c = [0.0; 3];
    c[..k].copy_from_slice(x.as_slice());
    c.iter()
        .all(|v: &f64| v.is_finite())
        .then_some((c, (ssr / dof).sqrt()))
}

/// How far below the baseline's detection bound the model's line must be
/// for the baseline to have checked nothing of its level: a line within
/// this factor under the bound is checked to within it by the baseline's
/// not seeing it (the fit's censoring carries that); one further below is
/// not checked at all (a varying-compliance line in its notch near the
/// stated clearance: 9-28 x below on the own model and the test plants,
/// while a band near its bound is 1.4 x below).
pub const UNRESOLVED_RATIO: f64 = 4.0;

/// What the windows that did not detect a feature say of it, when half
/// the windows or more are such (each figure the median over them): the
/// noise level under it [feature units] when the model's line is more than
/// [`UNRESOLVED_RATIO`] below the detection bound, and the ceiling
/// ln(bound / model) when below 0 (the model put the line above the bound
/// where the plant showed none).
///
/// Why the noise level and not the bound: averaging the line's power over
/// the baseline does not resolve a line below it either. Over the
/// baselines' 51-106 windows the varying-compliance lines' mean
/// (m / n)^2 is 2.7-3.2 on the own model (noise alone: its line carries
/// 2 % of the noise power) and 3.1-3.7 on plants A, C and D, a difference
/// of about its own scatter (0.3). So the plant's
/// line at the commissioned state is known only to be somewhere under the
/// noise, whatever level the model gives it there.
fn unresolved(windows: &[Residuals], i: usize) -> Option<(Option<f64>, Option<f64>)> {
    let c: Vec<Censored> = windows.iter().filter_map(|w| w.2[i]).collect();
    if c.is_empty() || 2 * c.len() < windows.len() {
        return None;
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let bound = median(c.iter().map(|c| c.bound_ln).collect());
    let ceiling = median(c.iter().map(|c| c.bound_ln - c.predicted_ln).collect());
    let unchecked = (ceiling > UNRESOLVED_RATIO.ln()).then_some(bound.exp() / DETECT_SNR);
    Some((unchecked, (ceiling < 0.0).then_some(ceiling)))
}

/// The correction of a set of windows' residuals: per feature, a
/// polynomial in relative speed about the median speed (degree from
/// [`degree`]), its residual spread and the standard error of its value,
/// over the windows where the feature was detected. A feature detected in
/// fewer than half the windows (or two) gets no correction.
pub fn correction_from(windows: &[Residuals], state: Params, iso_alert_mm_s: f64, id: String) -> Correction {
    let mut speeds: Vec<f64> = windows.iter().map(|w| w.0).collect();
    speeds.sort_by(f64::total_cmp);
    let speed_ref = speeds.get(speeds.len() / 2).copied().unwrap_or(1.0).max(1e-9);
    let range = [
        speeds.first().copied().unwrap_or(speed_ref),
        speeds.last().copied().unwrap_or(speed_ref),
    ];
    let mut c = Correction {
        offset: [0.0; N],
        slope: [[0.0; 2]; N],
        speed_ref_rpm: speed_ref,
        speed_range_rpm: range,
        corrected: [false; N],
        offset_sigma: [0.0; N],
        ceiling: [None; N],
        unresolved: [None; N],
        spread: [0.0; N],
        state,
        iso_alert_mm_s,
        id,
    };
    for i in 0..N {
        let (ds, y): (Vec<f64>, Vec<f64>) = windows
            .iter()
            .filter_map(|(s, r, _)| r[i].map(|v| (s / speed_ref - 1.0, v)))
            .unzip();
        if y.len() < 2 || 2 * y.len() < windows.len() {
            if let Some((bound, ceiling)) = unresolved(windows, i) {
                c.unresolved[i] = bound;
                c.ceiling[i] = ceiling;
            }
            continue;
        }
        let Some((coef, spread)) = polyfit(&ds, &y, degree(&ds)) else {
            continue;
        };
        c.offset[i] = coef[0];
        c.slope[i] = [coef[1], coef[2]];
        c.spread[i] = spread;
        c.offset_sigma[i] = spread / (y.len() as f64).sqrt();
        c.corrected[i] = true;
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    fn features(values: [f64; N], noise: f64) -> Features {
        Features {
            values,
            noise: [noise; N],
            ..Default::default()
        }
    }

    #[test]
    fn a_correction_should_be_the_mean_log_ratio_with_its_spread_and_standard_error() {
        // Feature 0 reads 10 % and 30 % above the model in two windows
        // (ln 1.1, ln 1.3); feature 1 is below its noise in both.
        let p = features([1.0; N], 1e-6);
        let w1 = features([1.1, 1e-7, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0], 1e-6);
        let w2 = features([1.3, 1e-7, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0], 1e-6);
        let r = [residuals(300.0, &w1, &p), residuals(300.0, &w2, &p)];
        assert_eq!(r[0].1[1], None);
        let state = Params {
            clearance_m: 10e-6,
            eccentricity_m: 0.1,
        };
        let c = correction_from(&r, state, 2.0, "t".into());
        let (a, b) = (1.1f64.ln(), 1.3f64.ln());
        let mean = (a + b) / 2.0;
        let sd = ((a - mean).powi(2) + (b - mean).powi(2)).sqrt();
        assert!((c.offset[0] - mean).abs() < 1e-9, "{:?}", c.offset);
        assert!((c.spread[0] - sd).abs() < 1e-9);
        assert!((c.offset_sigma[0] - sd / 2f64.sqrt()).abs() < 1e-9);
        assert_eq!((c.offset[1], c.spread[1], c.corrected[1]), (0.0, 0.0, false));
        assert!(c.offset[2].abs() < 1e-6);
    }

    #[test]
    fn a_correction_should_follow_a_ratio_that_changes_with_speed() {
        // A line whose ratio to the model falls linearly by 0.03 per r/min
        // about 300 r/min over 294-306 (4 %: a quadratic is fitted, and
        // finds no curvature); the baseline's spread about it is zero.
        let p = features([1.0; N], 1e-6);
        let w: Vec<Residuals> = (0..24)
            .map(|k| {
                let s = 294.0 + 0.5 * k as f64;
                let mut v = [1.0; N];
                v[0] = (0.4 - 0.03 * (s - 300.0)).exp();
                residuals(s, &features(v, 1e-6), &p)
            })
            .collect();
        let state = Params {
            clearance_m: 10e-6,
            eccentricity_m: 0.1,
        };
        let c = correction_from(&w, state, 2.0, "t".into());
        for s in [294.0, 297.3, 300.0, 305.9] {
            let want = 0.4 - 0.03 * (s - 300.0);
            assert!(
                (c.offset_at(s)[0] - want).abs() < 1e-6,
                "{s}: {:?}",
                c.offset_at(s)[0]
            );
        }
        assert!(c.spread[0] < 1e-6, "{}", c.spread[0]);
        // Continued along its tangent outside the baseline's speeds (here
        // the line itself), with a wider error: 0.1 per % past the edge,
        // plus the tangent's own change there, 0.03 per r/min over the
        // 14.5 r/min past 305.5 (0.435), by hand; the curvature adds
        // nothing (none is fitted). A feature without a slope grows by
        // the 0.1 per % alone.
        assert!((c.offset_at(320.0)[0] - (0.4 - 0.03 * 20.0)).abs() < 1e-6);
        let grown = c.floor_at(320.0, 0.05, 0.1)[0] - c.floor_at(300.0, 0.05, 0.1)[0];
        let per_pct = 0.1 * 100.0 * (320.0 - 305.5) / c.speed_ref_rpm;
        let want = per_pct + 0.03 * (320.0 - 305.5);
        assert!((grown - want).abs() < 1e-6 && per_pct > 0.09, "{grown} {want}");
        let flat = c.extrapolation_at(320.0, 0.1)[1];
        assert!((flat - per_pct).abs() < 1e-6 || !c.corrected[1], "{flat}");
    }

    #[test]
    fn a_feature_at_its_noise_should_be_corrected_for_it_as_the_fit_does() {
        // m = 5 n: m_c = sqrt(25 - 1) n.
        let p = features([1.0; N], 0.2);
        let m = features([1.0; N], 0.2);
        let r = residuals(300.0, &m, &p).1;
        assert!((r[0].unwrap() - (24f64.sqrt() / 5.0).ln()).abs() < 1e-12);
    }

    /// Five windows in which feature 2 (noise 1e-3, so a detection bound
    /// of 3e-3) is never detected, against a model that puts it at `p`.
    fn unseen(p2: f64) -> Correction {
        let mut pv = [1.0; N];
        pv[2] = p2;
        let mut mv = [1.0; N];
        mv[2] = 1e-3;
        let (p, m) = (features(pv, 1e-3), features(mv, 1e-3));
        let w: Vec<Residuals> = (0..5).map(|_| residuals(300.0, &m, &p)).collect();
        let state = Params {
            clearance_m: 10e-6,
            eccentricity_m: 0.1,
        };
        correction_from(&w, state, 2.0, "t".into())
    }

    #[test]
    fn a_line_the_model_puts_far_under_the_baseline_bound_should_be_unresolved_at_its_noise() {
        // 20 x under the bound: the baseline checked nothing of its level.
        let c = unseen(1.5e-4);
        assert!(!c.corrected[2]);
        assert!(
            (c.unresolved[2].unwrap() - 1e-3).abs() < 1e-12,
            "{:?}",
            c.unresolved
        );
        assert_eq!(c.ceiling[2], None);
        assert_eq!(c.offset_at(300.0)[2], 0.0);
        // Detected features are not unresolved.
        assert_eq!(c.unresolved[0], None);
    }

    #[test]
    fn a_line_the_model_puts_just_under_the_bound_should_be_left_to_the_censoring() {
        // 2 x under: not detecting it checks the model to within that.
        let c = unseen(1.5e-3);
        assert_eq!((c.unresolved[2], c.ceiling[2]), (None, None));
    }

    #[test]
    fn a_line_the_model_puts_above_a_bound_the_plant_stayed_under_should_be_scaled_down_to_it() {
        // The model says 3 x the bound; the plant showed nothing.
        let c = unseen(9e-3);
        let want = (3e-3f64 / 9e-3).ln();
        assert!((c.ceiling[2].unwrap() - want).abs() < 1e-12, "{:?}", c.ceiling);
        assert!((c.offset_at(310.0)[2] - want).abs() < 1e-12);
        assert_eq!(c.unresolved[2], None);
        assert!(c.is_valid());
    }
}
