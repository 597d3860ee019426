//! Velocity RMS from acceleration by integration in the frequency domain over
//! a band (ISO 10816/20816: 10-1000 Hz).
//!
//! `V_k = A_k / (2 pi f_k)` on the single-sided, amplitude-correct Hann
//! spectrum; the band RMS is `sqrt(sum_k V_k^2 / 2 / ENBW)` with the Hann
//! window's equivalent noise bandwidth of 1.5 bins, which turns the
//! amplitude-corrected bins back into power.

use rotortwin_model::analysis::{amplitude_spectrum, Spectrum, Window};

/// Velocity RMS [m/s] of acceleration samples [m/s^2] between `f_lo` and `f_hi` [Hz].
pub fn velocity_rms(accel: &[f64], fs_hz: f64, f_lo_hz: f64, f_hi_hz: f64) -> f64 {
    velocity_rms_from(&amplitude_spectrum(accel, fs_hz, Window::Hann), f_lo_hz, f_hi_hz)
}

/// Velocity RMS [m/s] from the acceleration's Hann amplitude spectrum
/// (computed once by a caller that needs it for more).
pub fn velocity_rms_from(s: &Spectrum, f_lo_hz: f64, f_hi_hz: f64) -> f64 {
    let mut power = 0.0;
    for (f, a) in s.frequency_hz.iter().zip(&s.amplitude) {
        if *f >= f_lo_hz && *f <= f_hi_hz && *f > 0.0 {
            let v = a / (2.0 * std::f64::consts::PI * f);
            power += v * v / 2.0;
        }
    }
    (power / 1.5).sqrt()
}

/// Acceleration RMS [m/s^2] (mean removed).
pub fn acceleration_rms(accel: &[f64]) -> f64 {
    if accel.is_empty() {
        return 0.0;
    }
    let m = accel.iter().sum::<f64>() / accel.len() as f64;
    (accel.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / accel.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A velocity sine V sin(2 pi f t) has acceleration 2 pi f V cos(...); its
    /// velocity RMS is V / sqrt(2). Within 1 % (issue 4), for tones between bins.
    #[test]
    fn velocity_rms_of_a_known_sine_should_be_within_one_percent() {
        let (fs, n) = (2560.0, 8192);
        for (v, f) in [(4.5e-3, 50.0), (1e-3, 123.4), (2.8e-3, 600.7), (7.1e-3, 24.9)] {
            let w = 2.0 * std::f64::consts::PI * f;
            let acc: Vec<f64> = (0..n).map(|i| w * v * (w * i as f64 / fs).cos()).collect();
            let rms = velocity_rms(&acc, fs, 10.0, 1000.0);
            let exact = v / 2f64.sqrt();
            println!("velocity RMS {f} Hz: {rms:.6e} vs {exact:.6e}");
            assert!((rms / exact - 1.0).abs() < 0.01, "{f}: {rms} vs {exact}");
        }
        // A tone outside the band does not count.
        let acc: Vec<f64> = (0..n)
            .map(|i| (2.0 * std::f64::consts::PI * 3.0 * i as f64 / fs).sin())
            .collect();
        assert!(velocity_rms(&acc, fs, 10.0, 1000.0) < 1e-3 * (1.0 / (2.0 * std::f64::consts::PI * 3.0)));
    }

    #[test]
    fn acceleration_rms_of_a_sine_should_be_amplitude_over_root_two() {
        let acc: Vec<f64> = (0..10_000)
            .map(|i| 3.0 * (i as f64 * 0.0314159).sin() + 1.0)
            .collect();
        assert!((acceleration_rms(&acc) / (3.0 / 2f64.sqrt()) - 1.0).abs() < 2e-3);
    }
}
