//! Lines the model does not predict: a measured spectral peak with no
//! line of the live prediction near it is an **unexplained line**,
//! reported with its frequency, amplitude, and growth over the windows it
//! persisted (health JSON `unexplained_lines`, the replay summary, the gauge
//! `rotortwin_twin_unexplained_lines`). It feeds no drift estimate and no
//! alarm: a line the model lacks (a motor or feeder line, a structural
//! resonance, a defect) says the model is incomplete there, not that
//! clearance or eccentricity moved.
//!
//! - A **peak** is a local maximum of the Hann amplitude spectrum within
//!   10-1000 Hz standing [`MIN_SNR`] above the local floor (the median of
//!   the bins 6-40 bins away).
//! - It is **explained** when the predicted window's spectrum has, within
//!   [`MATCH_BINS`] bins, a bin of at least [`EXPLAINED_SHARE`] of its
//!   amplitude: whether the model gets the line's size right is
//!   conformance's question, not this one.
//! - It is **tracked** across windows by axis and frequency (within 2 bins
//!   or 0.5 %, so a line that follows speed stays one line) and **reported**
//!   once seen in [`PERSIST`] consecutive independent captures
//!   ([`super::evidence`]: on a schedule each capture, in a continuous
//!   stream one an hour); one missing from more than [`FORGET_AFTER`]
//!   captures is dropped. A window that is not an independent capture
//!   updates what it sees and can hide a line it lacks, but counts neither
//!   way.
//!
//! Only with `prediction = "live"`: the map holds features, not spectra.

use super::features::floor_near;
use rotortwin_model::analysis::Spectrum;
use serde::Serialize;

pub const MIN_SNR: f64 = 10.0;
pub const MATCH_BINS: usize = 2;
pub const EXPLAINED_SHARE: f64 = 0.1;
pub const PERSIST: u32 = 3;
pub const FORGET_AFTER: u32 = 3;
/// The most lines tracked (the smallest go first) and reported.
const MAX_TRACKED: usize = 32;
pub const REPORTED: usize = 5;
const BAND_HZ: (f64, f64) = (10.0, 1000.0);

/// A line the model does not predict, as reported.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UnexplainedLine {
    /// "x" or "y".
    pub axis: &'static str,
    pub frequency_hz: f64,
    /// In the latest window, and when first seen [m/s^2].
    pub amplitude_m_per_s2: f64,
    pub first_amplitude_m_per_s2: f64,
    /// Latest over first amplitude.
    pub growth: f64,
    /// Consecutive independent captures it has been seen in.
    pub captures: u32,
}

/// The peaks of a spectrum (frequency [Hz], amplitude), interpolated.
pub fn peaks(s: &Spectrum) -> Vec<(f64, f64)> {
    let a = &s.amplitude;
    if a.len() < 3 || s.resolution_hz <= 0.0 {
        return Vec::new();
    }
    let lo = ((BAND_HZ.0 / s.resolution_hz).ceil() as usize).max(1);
    let hi = ((BAND_HZ.1 / s.resolution_hz).floor() as usize).min(a.len() - 2);
    (lo..=hi)
        .filter(|&k| a[k] > a[k - 1] && a[k] >= a[k + 1])
        .filter(|&k| a[k] > MIN_SNR * floor_near(s, k as f64 * s.resolution_hz))
        .map(|k| {
            let p = s.refine_at(k);
            (p.frequency_hz, p.amplitude)
        })
        .collect()
}

/// The measured peaks that the prediction has no line for.
pub fn unexplained(measured: &Spectrum, predicted: &Spectrum) -> Vec<(f64, f64)> {
    let pa = &predicted.amplitude;
    let res = predicted.resolution_hz.max(1e-12);
    peaks(measured)
        .into_iter()
        .filter(|&(f, amp)| {
            let k = (f / res).round() as usize;
            let near = pa
                .get(k.saturating_sub(MATCH_BINS)..(k + MATCH_BINS + 1).min(pa.len()))
                .map_or(0.0, |w| w.iter().copied().fold(0.0, f64::max));
            near < EXPLAINED_SHARE * amp
        })
        .collect()
}

#[derive(Debug, Clone, PartialEq)]
struct Tracked {
    axis: usize,
    frequency_hz: f64,
    first: f64,
    last: f64,
    windows: u32,
    missed: u32,
}

/// The unexplained lines over the windows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LineTracker {
    lines: Vec<Tracked>,
}

impl LineTracker {
    /// One window's unexplained lines of an axis (0: x, 1: y);
    /// `independent`: the window is an independent capture (it counts).
    pub fn update(&mut self, axis: usize, found: &[(f64, f64)], resolution_hz: f64, independent: bool) {
        let step = u32::from(independent);
        let mut seen = vec![false; self.lines.len()];
        for &(f, amp) in found {
            let tol = (2.0 * resolution_hz).max(0.005 * f);
            let at = self
                .lines
                .iter()
                .position(|l| l.axis == axis && (l.frequency_hz - f).abs() <= tol);
            match at {
                Some(i) if !seen[i] => {
                    let l = &mut self.lines[i];
                    l.frequency_hz = f;
                    l.last = amp;
                    l.windows += step;
                    l.missed = 0;
                    seen[i] = true;
                }
                Some(_) => {}
                None => {
                    self.lines.push(Tracked {
                        axis,
                        frequency_hz: f,
                        first: amp,
                        last: amp,
                        windows: step,
                        missed: 0,
                    });
                    seen.push(true);
                }
            }
        }
        for (l, s) in self.lines.iter_mut().zip(&seen) {
            if l.axis == axis && !s {
                l.missed += step;
                l.windows = 0;
            }
        }
        self.lines.retain(|l| l.missed <= FORGET_AFTER);
        if self.lines.len() > MAX_TRACKED {
            self.lines.sort_by(|a, b| b.last.total_cmp(&a.last));
            self.lines.truncate(MAX_TRACKED);
        }
    }

    /// The persisting lines, largest first.
    pub fn report(&self) -> Vec<UnexplainedLine> {
        let mut v: Vec<UnexplainedLine> = self
            .lines
            .iter()
            .filter(|l| l.windows >= PERSIST && l.missed == 0)
            .map(|l| UnexplainedLine {
                axis: ["x", "y"][l.axis.min(1)],
                frequency_hz: l.frequency_hz,
                amplitude_m_per_s2: l.last,
                first_amplitude_m_per_s2: l.first,
                growth: l.last / l.first.max(1e-300),
                captures: l.windows,
            })
            .collect();
        v.sort_by(|a, b| b.amplitude_m_per_s2.total_cmp(&a.amplitude_m_per_s2));
        v.truncate(REPORTED);
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotortwin_model::analysis::{amplitude_spectrum, Window};
    use std::f64::consts::PI;

    fn spectrum(tones: &[(f64, f64)]) -> Spectrum {
        let (fs, n) = (2560.0, 4096);
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / fs;
                // A deterministic broadband floor (the fractional part of a
                // fast-turning sine), about 3e-5 RMS.
                let noise = 1e-4 * (((i as f64 * 12.9898).sin() * 43_758.545).fract() - 0.5);
                tones
                    .iter()
                    .map(|(f, a)| a * (2.0 * PI * f * t).sin())
                    .sum::<f64>()
                    + noise
            })
            .collect();
        amplitude_spectrum(&x, fs, Window::Hann)
    }

    #[test]
    fn a_measured_line_the_prediction_lacks_should_be_the_only_one_unexplained() {
        // Measured: mesh 600 Hz, support 240 Hz, and a 101 Hz line the model
        // has not; the prediction has 600 and 240 Hz, smaller (conformance's
        // business, not this one's).
        let m = spectrum(&[(600.0, 0.1), (240.0, 0.05), (101.0, 0.02)]);
        let p = spectrum(&[(600.0, 0.08), (240.0, 0.03)]);
        let u = unexplained(&m, &p);
        assert_eq!(u.len(), 1, "{u:?}");
        assert!((u[0].0 - 101.0).abs() < 0.2, "{u:?}");
        assert!((u[0].1 / 0.02 - 1.0).abs() < 0.02, "{u:?}");
        // Every peak is explained by a prediction that has them all.
        assert!(unexplained(&m, &m).is_empty());
    }

    #[test]
    fn a_line_should_be_reported_after_three_captures_with_its_growth_and_dropped_when_gone() {
        let mut t = LineTracker::default();
        for (k, amp) in [0.01, 0.012, 0.015].iter().enumerate() {
            // It wanders by 0.3 Hz with speed: still one line.
            t.update(0, &[(101.0 + 0.1 * k as f64, *amp)], 0.625, true);
            assert_eq!(t.report().len(), usize::from(k == 2));
        }
        let r = &t.report()[0];
        assert_eq!((r.axis, r.captures), ("x", 3));
        assert!((r.growth - 1.5).abs() < 1e-12 && (r.frequency_hz - 101.2).abs() < 1e-12);
        // The other axis does not disturb it; a window without it hides it.
        t.update(1, &[(300.0, 0.1)], 0.625, true);
        assert_eq!(t.report().len(), 1);
        t.update(0, &[], 0.625, true);
        assert!(t.report().is_empty());
        for _ in 0..FORGET_AFTER {
            t.update(0, &[], 0.625, true);
        }
        assert!(
            t.lines.iter().all(|l| l.axis == 1),
            "forgotten after {FORGET_AFTER} more"
        );
    }

    #[test]
    fn windows_that_are_not_independent_captures_should_neither_report_nor_forget_a_line() {
        let mut t = LineTracker::default();
        // A continuous stream: one counted window, then many that are not.
        t.update(0, &[(101.0, 0.01)], 0.625, true);
        for _ in 0..100 {
            t.update(0, &[(101.0, 0.01)], 0.625, false);
        }
        assert!(t.report().is_empty(), "one capture's worth, not 101");
        t.update(0, &[(101.0, 0.01)], 0.625, true);
        t.update(0, &[(101.0, 0.02)], 0.625, true);
        assert_eq!(t.report()[0].captures, 3);
        // Gone from uncounted windows: hidden, never forgotten.
        for _ in 0..100 {
            t.update(0, &[], 0.625, false);
        }
        assert!(t.report().is_empty());
        assert_eq!(t.lines.len(), 1);
    }
}
