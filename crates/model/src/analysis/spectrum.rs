//! Single-sided amplitude spectrum with window correction, and peak picking
//! with interpolation between bins.
//!
//! For a sine `A sin(2 pi f t)` the spectrum's value at f is A: the window's
//! coherent gain is divided out (`2 |X_k| / sum w` for k > 0). Peaks are local
//! maxima refined with the window's own shape: for Hann, Grandke's three-point
//! formula `delta = (2 alpha - 1) / (1 + alpha)` with `alpha` the ratio of the
//! larger neighbour to the peak bin, and the amplitude divided by the Hann
//! kernel `W(delta) = sinc(delta) / (1 - delta^2)`; that is exact for a single
//! tone between bins. The rectangular window uses parabolic interpolation.

use rustfft::{num_complex::Complex, FftPlanner};
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Window {
    #[default]
    Hann,
    Rectangular,
}

#[derive(Debug, Clone, Serialize)]
pub struct Spectrum {
    pub frequency_hz: Vec<f64>,
    /// Amplitude (same unit as the signal), single-sided.
    pub amplitude: Vec<f64>,
    pub resolution_hz: f64,
    pub window: Window,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Peak {
    pub frequency_hz: f64,
    pub amplitude: f64,
}

fn window(kind: Window, n: usize) -> Vec<f64> {
    match kind {
        Window::Rectangular => vec![1.0; n],
        // Periodic Hann (the DFT-even form), whose kernel is exactly sinc/(1-d^2).
        Window::Hann => (0..n)
            .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos())
            .collect(),
    }
}

thread_local! {
    /// One FFT planner per thread: it keeps the plans (twiddle factors) of
    /// every length it has made, so a window's FFT does not plan anew.
    static PLANNER: std::cell::RefCell<FftPlanner<f64>> = std::cell::RefCell::new(FftPlanner::new());
}

/// A forward (or inverse) FFT of length `n` from this thread's planner.
pub fn fft(n: usize, inverse: bool) -> std::sync::Arc<dyn rustfft::Fft<f64>> {
    PLANNER.with(|p| {
        let mut p = p.borrow_mut();
        if inverse {
            p.plan_fft_inverse(n)
        } else {
            p.plan_fft_forward(n)
        }
    })
}

/// Amplitude spectrum of `x` sampled at `fs_hz`; the mean is removed first.
pub fn amplitude_spectrum(x: &[f64], fs_hz: f64, kind: Window) -> Spectrum {
    let n = x.len();
    if n < 2 || fs_hz.is_nan() || fs_hz <= 0.0 {
        return Spectrum {
            frequency_hz: vec![],
            amplitude: vec![],
            resolution_hz: 0.0,
            window: kind,
        };
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let w = window(kind, n);
    let gain: f64 = w.iter().sum();
    let mut buf: Vec<Complex<f64>> = x
        .iter()
        .zip(&w)
        .map(|(v, wi)| Complex::new((v - mean) * wi, 0.0))
        .collect();
    fft(n, false).process(&mut buf);
    let half = n / 2;
    let df = fs_hz / n as f64;
    let frequency_hz = (0..=half).map(|k| k as f64 * df).collect();
    let amplitude = (0..=half)
        .map(|k| {
            let s = if k == 0 || (n.is_multiple_of(2) && k == half) {
                1.0
            } else {
                2.0
            };
            s * buf[k].norm() / gain
        })
        .collect();
    Spectrum {
        frequency_hz,
        amplitude,
        resolution_hz: df,
        window: kind,
    }
}

impl Spectrum {
    /// The `count` largest local maxima above `min_rel` of the largest
    /// amplitude, interpolated between bins, in descending amplitude.
    pub fn peaks(&self, count: usize, min_rel: f64) -> Vec<Peak> {
        let a = &self.amplitude;
        if a.len() < 3 {
            return vec![];
        }
        let top = a.iter().skip(1).cloned().fold(0.0f64, f64::max);
        let mut out = Vec::new();
        for k in 1..a.len() - 1 {
            if a[k] > a[k - 1] && a[k] >= a[k + 1] && a[k] > min_rel * top && a[k] > 0.0 {
                out.push(self.refine(k));
            }
        }
        out.sort_by(|p, q| {
            q.amplitude
                .partial_cmp(&p.amplitude)
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        out.truncate(count);
        out
    }

    /// The peak interpolation at bin `k` (1 <= k < len - 1).
    pub fn refine_at(&self, k: usize) -> Peak {
        self.refine(k)
    }

    fn refine(&self, k: usize) -> Peak {
        let a = &self.amplitude;
        let df = self.resolution_hz;
        match self.window {
            Window::Hann => {
                let (side, nb) = if a[k + 1] >= a[k - 1] {
                    (1.0, a[k + 1])
                } else {
                    (-1.0, a[k - 1])
                };
                let alpha = nb / a[k];
                let delta = ((2.0 * alpha - 1.0) / (1.0 + alpha)).clamp(0.0, 0.5);
                let kernel = if delta < 1e-9 {
                    1.0
                } else {
                    let pd = std::f64::consts::PI * delta;
                    (pd.sin() / pd) / (1.0 - delta * delta)
                };
                Peak {
                    frequency_hz: (k as f64 + side * delta) * df,
                    amplitude: a[k] / kernel,
                }
            }
            Window::Rectangular => {
                let (l, c, r) = (a[k - 1], a[k], a[k + 1]);
                let den = l - 2.0 * c + r;
                let d = if den.abs() > 0.0 {
                    (0.5 * (l - r) / den).clamp(-0.5, 0.5)
                } else {
                    0.0
                };
                Peak {
                    frequency_hz: (k as f64 + d) * df,
                    amplitude: c - 0.25 * (l - r) * d,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(a: f64, f: f64, fs: f64, n: usize, phase: f64) -> Vec<f64> {
        (0..n)
            .map(|i| a * (2.0 * std::f64::consts::PI * f * i as f64 / fs + phase).sin() + 0.3)
            .collect()
    }

    /// A tone of known amplitude between bins comes out within 1 % (window
    /// correction and Hann interpolation are exact for one tone; the 1 % bound
    /// leaves room for leakage from the negative-frequency image).
    #[test]
    fn tone_between_bins_should_have_its_amplitude_and_frequency() {
        let (fs, n) = (2560.0, 4096);
        for (a, f, ph) in [
            (2.5, 100.0, 0.0),
            (0.7, 123.37, 1.1),
            (1e-6, 600.8, 2.0),
            (3.0, 40.14, 0.3),
        ] {
            let s = amplitude_spectrum(&tone(a, f, fs, n, ph), fs, Window::Hann);
            let p = s.peaks(1, 0.01)[0];
            println!(
                "tone {a} at {f} Hz: {:.6} at {:.4} Hz",
                p.amplitude, p.frequency_hz
            );
            assert!((p.amplitude / a - 1.0).abs() < 0.01, "{a} {f}: {p:?}");
            assert!((p.frequency_hz - f).abs() < 0.05 * s.resolution_hz, "{f}: {p:?}");
        }
    }

    #[test]
    fn on_bin_tone_should_be_exact_with_either_window() {
        let (fs, n) = (1000.0, 1000);
        for w in [Window::Hann, Window::Rectangular] {
            let s = amplitude_spectrum(&tone(1.5, 50.0, fs, n, 0.4), fs, w);
            let p = s.peaks(1, 0.01)[0];
            assert!(
                (p.amplitude - 1.5).abs() < 1e-9 && (p.frequency_hz - 50.0).abs() < 1e-9,
                "{w:?} {p:?}"
            );
        }
    }

    #[test]
    fn two_tones_should_give_two_peaks_in_amplitude_order() {
        let (fs, n) = (2000.0, 8192);
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / fs;
                0.4 * (2.0 * std::f64::consts::PI * 55.2 * t).sin()
                    + 1.2 * (2.0 * std::f64::consts::PI * 600.0 * t).sin()
            })
            .collect();
        let p = amplitude_spectrum(&x, fs, Window::Hann).peaks(2, 0.01);
        assert!((p[0].frequency_hz - 600.0).abs() < 0.05 && (p[0].amplitude / 1.2 - 1.0).abs() < 0.01);
        assert!((p[1].frequency_hz - 55.2).abs() < 0.05 && (p[1].amplitude / 0.4 - 1.0).abs() < 0.01);
    }

    #[test]
    fn degenerate_input_should_give_an_empty_spectrum() {
        assert!(amplitude_spectrum(&[1.0], 100.0, Window::Hann)
            .amplitude
            .is_empty());
        assert!(amplitude_spectrum(&[1.0, 2.0, 3.0], 0.0, Window::Hann)
            .amplitude
            .is_empty());
        assert!(amplitude_spectrum(&[0.0; 64], 100.0, Window::Hann)
            .peaks(3, 0.1)
            .is_empty());
    }
}
