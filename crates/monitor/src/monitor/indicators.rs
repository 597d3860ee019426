//! Indicators of one analysis window, as condition-monitoring users expect
//! them: acceleration RMS, velocity RMS over 10-1000 Hz and its ISO 20816-3
//! zone, the 1X and gear-mesh amplitudes, and the bearing defect frequencies
//! with their spectral and envelope-spectrum amplitudes.
//!
//! The envelope (demodulation) spectrum: band-pass the acceleration in the
//! frequency domain, take the magnitude of the analytic signal (Hilbert
//! transform by FFT), and take the amplitude spectrum of that envelope. For an
//! amplitude-modulated carrier `A (1 + m cos(2 pi f_m t)) cos(2 pi f_c t)` in
//! the band, the envelope spectrum shows `A m` at f_m.

use super::defects::DefectFrequencies;
use super::iso::{zone, Foundation, MachineGroup, Zone};
use super::velocity::{acceleration_rms, velocity_rms_from};
use rotortwin_model::analysis::fft;
use rotortwin_model::analysis::{amplitude_spectrum, Spectrum, Window};
use rustfft::num_complex::Complex;
use serde::Serialize;

/// What the indicators need to know about the machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IndicatorConfig {
    pub group: MachineGroup,
    pub foundation: Foundation,
    pub gear_teeth: u32,
    /// Envelope band [Hz].
    pub envelope_band_hz: (f64, f64),
    /// Half-width of the search around a target frequency, in bins.
    pub search_bins: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Line {
    pub frequency_hz: f64,
    /// Spectral amplitude of acceleration [m/s^2].
    pub amplitude_m_per_s2: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DefectLine {
    pub expected_hz: f64,
    pub spectrum: Line,
    pub envelope: Line,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Indicators {
    pub acceleration_rms_m_per_s2: f64,
    pub velocity_rms_m_per_s: f64,
    pub iso_zone: Zone,
    pub one_x: Line,
    pub gear_mesh: Line,
    pub bpfo: DefectLine,
    pub bpfi: DefectLine,
    pub bsf: DefectLine,
    pub ftf: DefectLine,
}

/// The largest bin within `search` bins of `f`, refined like a peak.
pub fn line_near(s: &Spectrum, f: f64, search: usize) -> Line {
    if s.amplitude.len() < 3 || s.resolution_hz <= 0.0 {
        return Line {
            frequency_hz: f,
            amplitude_m_per_s2: 0.0,
        };
    }
    let k = (f / s.resolution_hz).round() as usize;
    let lo = k.saturating_sub(search).max(1);
    let hi = (k + search).min(s.amplitude.len() - 2);
    if lo > hi {
        return Line {
            frequency_hz: f,
            amplitude_m_per_s2: 0.0,
        };
    }
    let best = (lo..=hi)
        .max_by(|&a, &b| {
            s.amplitude[a]
                .partial_cmp(&s.amplitude[b])
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .unwrap_or(k);
    let p = s.refine_at(best);
    Line {
        frequency_hz: p.frequency_hz,
        amplitude_m_per_s2: p.amplitude,
    }
}

/// Envelope spectrum of `x` in the band `(f_lo, f_hi)`.
pub fn envelope_spectrum(x: &[f64], fs_hz: f64, band: (f64, f64)) -> Spectrum {
    let n = x.len();
    if n < 4 {
        return amplitude_spectrum(&[], fs_hz, Window::Hann);
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let mut buf: Vec<Complex<f64>> = x.iter().map(|v| Complex::new(v - mean, 0.0)).collect();
    fft(n, false).process(&mut buf);
    // Analytic signal of the band: keep positive frequencies in the band, doubled.
    let df = fs_hz / n as f64;
    for (k, c) in buf.iter_mut().enumerate() {
        let f = k as f64 * df;
        let keep = k > 0 && k < n.div_ceil(2) && f >= band.0 && f <= band.1;
        *c = if keep { *c * 2.0 } else { Complex::new(0.0, 0.0) };
    }
    fft(n, true).process(&mut buf);
    let env: Vec<f64> = buf.iter().map(|c| c.norm() / n as f64).collect();
    amplitude_spectrum(&env, fs_hz, Window::Hann)
}

/// All indicators of one axis' window of accelerations [m/s^2].
pub fn indicators(
    accel: &[f64],
    fs_hz: f64,
    shaft_hz: f64,
    defects: &DefectFrequencies,
    cfg: &IndicatorConfig,
) -> Indicators {
    indicators_and_spectrum(accel, fs_hz, shaft_hz, defects, cfg).0
}

/// [`indicators`], with the window's Hann amplitude spectrum they were read
/// from (for a caller that needs it too: the twin).
pub fn indicators_and_spectrum(
    accel: &[f64],
    fs_hz: f64,
    shaft_hz: f64,
    defects: &DefectFrequencies,
    cfg: &IndicatorConfig,
) -> (Indicators, Spectrum) {
    let spec = amplitude_spectrum(accel, fs_hz, Window::Hann);
    let env = envelope_spectrum(accel, fs_hz, cfg.envelope_band_hz);
    let v = velocity_rms_from(&spec, 10.0, 1000.0);
    let s = cfg.search_bins;
    let defect = |f: f64| DefectLine {
        expected_hz: f,
        spectrum: line_near(&spec, f, s),
        envelope: line_near(&env, f, s),
    };
    let ind = Indicators {
        acceleration_rms_m_per_s2: acceleration_rms(accel),
        velocity_rms_m_per_s: v,
        iso_zone: zone(v, cfg.group, cfg.foundation),
        one_x: line_near(&spec, shaft_hz, s),
        gear_mesh: line_near(&spec, shaft_hz * cfg.gear_teeth as f64, s),
        bpfo: defect(defects.bpfo_hz),
        bpfi: defect(defects.bpfi_hz),
        bsf: defect(defects.bsf_hz),
        ftf: defect(defects.ftf_hz),
    };
    (ind, spec)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn envelope_spectrum_should_recover_the_modulation() {
        let (fs, n) = (12_800.0, 16_384);
        let (a, m, fc, fm) = (2.0, 0.3, 3000.0, 40.14);
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / fs;
                a * (1.0 + m * (2.0 * PI * fm * t).cos()) * (2.0 * PI * fc * t).cos()
            })
            .collect();
        let env = envelope_spectrum(&x, fs, (2000.0, 4000.0));
        let l = line_near(&env, fm, 3);
        println!("envelope line {l:?}");
        assert!(
            (l.frequency_hz - fm).abs() < 0.2 && (l.amplitude_m_per_s2 / (a * m) - 1.0).abs() < 0.02,
            "{l:?}"
        );
    }

    #[test]
    fn indicators_should_find_1x_mesh_and_a_defect_line() {
        let (fs, n) = (2560.0, 8192);
        let shaft = 5.0;
        let d = DefectFrequencies {
            ftf_hz: 2.1128,
            bpfo_hz: 40.143,
            bpfi_hz: 54.857,
            bsf_hz: 15.754,
        };
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / fs;
                0.2 * (2.0 * PI * shaft * t).sin()
                    + 0.5 * (2.0 * PI * 600.0 * t).sin()
                    + 0.1 * (2.0 * PI * 40.143 * t).sin()
            })
            .collect();
        let cfg = IndicatorConfig {
            group: MachineGroup::Group2,
            foundation: Foundation::Rigid,
            gear_teeth: 120,
            envelope_band_hz: (500.0, 1200.0),
            search_bins: 3,
        };
        let ind = indicators(&x, fs, shaft, &d, &cfg);
        assert!(
            (ind.one_x.amplitude_m_per_s2 / 0.2 - 1.0).abs() < 0.01,
            "{:?}",
            ind.one_x
        );
        assert!(
            (ind.gear_mesh.amplitude_m_per_s2 / 0.5 - 1.0).abs() < 0.01,
            "{:?}",
            ind.gear_mesh
        );
        assert!(
            (ind.bpfo.spectrum.amplitude_m_per_s2 / 0.1 - 1.0).abs() < 0.01,
            "{:?}",
            ind.bpfo
        );
        // Velocity RMS: sum of the in-band tones' velocity powers (1X at 5 Hz is out of band).
        let v2: f64 = [(0.5, 600.0), (0.1, 40.143)]
            .iter()
            .map(|(a, f)| (a / (2.0 * PI * f)).powi(2) / 2.0)
            .sum();
        assert!((ind.velocity_rms_m_per_s / v2.sqrt() - 1.0).abs() < 0.01);
        assert_eq!(ind.iso_zone, Zone::A);
    }
}
