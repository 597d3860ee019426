//! Response analysis, pure code shared by the CLI, the twin and the daemon:
//! amplitude-correct spectra with interpolated peaks, phase portraits,
//! once-per-revolution Poincare sections and motion classification.

pub mod motion;
pub mod poincare;
pub mod spectrum;

pub use motion::{classify, Classification, Motion, MotionOptions};
pub use poincare::poincare_section;
pub use spectrum::{amplitude_spectrum, fft, Peak, Spectrum, Window};

/// Summary statistics of a series: min, max, mean, max |x|, peak to peak.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stats {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub max_abs: f64,
    pub peak_to_peak: f64,
}

pub fn stats(x: &[f64]) -> Stats {
    if x.is_empty() {
        return Stats {
            min: 0.0,
            max: 0.0,
            mean: 0.0,
            max_abs: 0.0,
            peak_to_peak: 0.0,
        };
    }
    let (mut lo, mut hi, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    for &v in x {
        lo = lo.min(v);
        hi = hi.max(v);
        sum += v;
    }
    Stats {
        min: lo,
        max: hi,
        mean: sum / x.len() as f64,
        max_abs: lo.abs().max(hi.abs()),
        peak_to_peak: hi - lo,
    }
}
