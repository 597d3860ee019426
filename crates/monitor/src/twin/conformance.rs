//! Conformance of a measured window with the model's prediction: the
//! checks of paper section 3.

use super::estimator::DETECT_SNR;
use super::features::{largest_bin_hz, Feature, Features};
use super::settings::TwinSettings;
use rotortwin_model::analysis::Spectrum;
use serde::Serialize;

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

/// What a window's conformance compares.
#[derive(Debug, Clone, Copy)]
pub struct Compared<'a> {
    /// The window's features.
    pub measured: &'a Features,
    /// The map's prediction at the measured speed and current estimates.
    pub predicted: &'a Features,
    /// The grid points of the estimate's cell.
    pub cell: &'a [&'a Features],
    /// The window's Hann amplitude spectra, x and y.
    pub spectra: [&'a Spectrum; 2],
    /// The reference's own uncertainty of each feature's prediction at the
    /// window's speed (log units): 0 within a commissioning's speeds, and
    /// its extrapolation's error outside them
    /// ([`Correction::extrapolation_at`](super::commissioned::Correction::extrapolation_at)).
    /// It widens the amplitude tolerances in quadrature.
    pub uncertainty: [f64; crate::twin::features::N],
}

/// The checks' names for output, per direction (x, y).
const MESH_FREQUENCY: [&str; 2] = ["mesh_frequency_x", "mesh_frequency_y"];
const MODE_FREQUENCY: [&str; 2] = ["mode_frequency_x", "mode_frequency_y"];

/// The name of a feature's amplitude check.
const fn amplitude_check(f: Feature) -> &'static str {
    match f {
        Feature::MeshX => "mesh_amplitude_x",
        Feature::MeshY => "mesh_amplitude_y",
        Feature::VcX => "vc_amplitude_x",
        Feature::VcY => "vc_amplitude_y",
        Feature::BandX => "band_amplitude_x",
        Feature::BandY => "band_amplitude_y",
        Feature::RmsX => "rms_amplitude_x",
        Feature::RmsY => "rms_amplitude_y",
    }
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
pub fn conformance(cfg: &TwinSettings, w: &Compared<'_>) -> Conformance {
    let mut checks = Vec::new();
    for d in 0..2 {
        frequency_checks(cfg, w, d, &mut checks);
        amplitude_checks(cfg, w, d, &mut checks);
    }
    let pass = checks.iter().all(|c| c.pass);
    Conformance { checks, pass }
}

fn check(name: &'static str, measured: f64, predicted: f64, tolerance: f64) -> Check {
    let ratio = if predicted.abs() > 0.0 {
        (measured - predicted).abs() / predicted.abs()
    } else {
        f64::INFINITY
    };
    Check {
        name,
        measured,
        predicted,
        ratio,
        tolerance,
        pass: ratio <= tolerance,
    }
}

/// A feature's value over its noise in the window.
fn snr(m: &Features, f: Feature) -> f64 {
    m.value(f) / m.noise_of(f).max(1e-12)
}

/// The mesh-line and support-mode frequencies of direction `d`.
fn frequency_checks(cfg: &TwinSettings, w: &Compared<'_>, d: usize, out: &mut Vec<Check>) {
    let (m, p) = (w.measured, w.predicted);
    if snr(m, Feature::mesh(d)) > DETECT_SNR {
        out.push(check(
            MESH_FREQUENCY[d],
            m.mesh_hz[d],
            p.mesh_hz[d],
            cfg.frequency_tolerance,
        ));
    }
    if snr(m, Feature::band(d)) > DETECT_SNR {
        if let Some((found, f0)) = mode_peak(w, d) {
            out.push(check(MODE_FREQUENCY[d], found, f0, cfg.frequency_tolerance));
        }
    }
}

/// The measured peak near the support mode of the cell's grid point that
/// it matches best, with that point's mode (measured, predicted) [Hz]:
/// among the points whose band stands above the window's noise.
fn mode_peak(w: &Compared<'_>, d: usize) -> Option<(f64, f64)> {
    let band = Feature::band(d);
    let peak_near = |f0: f64| largest_bin_hz(w.spectra[d], 0.9 * f0, 1.1 * f0);
    w.cell
        .iter()
        .filter(|n| n.value(band) > DETECT_SNR * w.measured.noise_of(band) && n.mode_hz[d] > 0.0)
        .map(|n| (peak_near(n.mode_hz[d]), n.mode_hz[d]))
        .min_by(|a, b| ((a.0 - a.1).abs() / a.1).total_cmp(&((b.0 - b.1).abs() / b.1)))
}

/// The mesh and varying-compliance line amplitudes and the time-domain
/// amplitude of direction `d`.
fn amplitude_checks(cfg: &TwinSettings, w: &Compared<'_>, d: usize, out: &mut Vec<Check>) {
    let (m, p) = (w.measured, w.predicted);
    // Where the model itself varies from window to window (a non-periodic
    // response), a single window can only be expected within two of its
    // spreads.
    let tol = |base: f64, f: Feature| {
        let stated = base.hypot(w.uncertainty[f.index()].exp_m1());
        stated.max(2.0 * (p.spread_of(f).exp() - 1.0))
    };
    for f in [Feature::mesh(d), Feature::vc(d)] {
        if snr(m, f) >= cfg.amplitude_check_snr {
            out.push(check(
                amplitude_check(f),
                m.value(f),
                p.value(f),
                tol(cfg.amplitude_tolerance, f),
            ));
        }
    }
    let rms = Feature::rms(d);
    let measured = (m.value(rms).powi(2) - m.noise_of(rms).powi(2)).max(0.0).sqrt();
    out.push(check(
        amplitude_check(rms),
        measured,
        p.value(rms),
        tol(cfg.time_amplitude_tolerance, rms),
    ));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_check_should_pass_within_its_tolerance_and_fail_on_a_zero_prediction() {
        let c = check("x", 1.04, 1.0, 0.05);
        assert!(c.pass && (c.ratio - 0.04).abs() < 1e-12);
        assert!(!check("x", 1.06, 1.0, 0.05).pass);
        let z = check("x", 1.0, 0.0, 0.05);
        assert!(!z.pass && z.ratio.is_infinite());
    }

    #[test]
    fn the_checks_should_keep_their_names_and_order() {
        let mut m = Features::default();
        for f in Feature::ALL {
            m.values[f.index()] = 1.0;
            m.noise[f.index()] = 1e-3;
        }
        m.mesh_hz = [600.0, 600.0];
        let s = rotortwin_model::analysis::amplitude_spectrum(
            &[0.0; 16],
            2560.0,
            rotortwin_model::analysis::Window::Hann,
        );
        let w = Compared {
            measured: &m,
            predicted: &m,
            cell: &[],
            spectra: [&s, &s],
            uncertainty: [0.0; crate::twin::features::N],
        };
        let c = conformance(&TwinSettings::default(), &w);
        let names: Vec<_> = c.checks.iter().map(|c| c.name).collect();
        assert_eq!(
            names,
            [
                "mesh_frequency_x",
                "mesh_amplitude_x",
                "vc_amplitude_x",
                "rms_amplitude_x",
                "mesh_frequency_y",
                "mesh_amplitude_y",
                "vc_amplitude_y",
                "rms_amplitude_y"
            ]
        );
        assert!(c.pass);
    }
}
