//! The features the twin compares and fits: per transverse direction (x, y)
//! of a housing accelerometer,
//! - `mesh`: the gear-mesh line (teeth x shaft frequency),
//! - `vc`: the bearing varying-compliance line (balls x cage frequency = BPFO),
//! - `band`: the acceleration RMS of the support-mode band (150-350 Hz),
//! - `rms`: the acceleration RMS over 10-1000 Hz,
//!
//! each with an estimate of its noise from the spectrum around it, plus the
//! peak frequencies (mesh line, support mode) and the time-domain amplitude.

use crate::monitor::indicators::line_near;
use rotortwin_model::analysis::{amplitude_spectrum, Spectrum, Window};
use serde::{Deserialize, Serialize};

pub const N: usize = 8;

/// One feature: an index into a [`Features`]' `values`, `noise` and
/// `spread`, in their order, and its name for output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Feature {
    MeshX,
    MeshY,
    VcX,
    VcY,
    BandX,
    BandY,
    RmsX,
    RmsY,
}

impl Feature {
    /// Every feature, in the arrays' order.
    pub const ALL: [Feature; N] = [
        Feature::MeshX,
        Feature::MeshY,
        Feature::VcX,
        Feature::VcY,
        Feature::BandX,
        Feature::BandY,
        Feature::RmsX,
        Feature::RmsY,
    ];

    /// Its place in the feature arrays.
    pub const fn index(self) -> usize {
        self as usize
    }

    pub const fn name(self) -> &'static str {
        match self {
            Feature::MeshX => "mesh_x",
            Feature::MeshY => "mesh_y",
            Feature::VcX => "vc_x",
            Feature::VcY => "vc_y",
            Feature::BandX => "band_x",
            Feature::BandY => "band_y",
            Feature::RmsX => "rms_x",
            Feature::RmsY => "rms_y",
        }
    }

    /// The gear-mesh line of direction `d` (0: x, 1: y).
    pub const fn mesh(d: usize) -> Feature {
        [Feature::MeshX, Feature::MeshY][d]
    }

    /// The varying-compliance line of direction `d`.
    pub const fn vc(d: usize) -> Feature {
        [Feature::VcX, Feature::VcY][d]
    }

    /// The support-mode band RMS of direction `d`.
    pub const fn band(d: usize) -> Feature {
        [Feature::BandX, Feature::BandY][d]
    }

    /// The 10-1000 Hz RMS of direction `d`.
    pub const fn rms(d: usize) -> Feature {
        [Feature::RmsX, Feature::RmsY][d]
    }
}

/// The features' names for output, in the arrays' order.
pub const NAMES: [&str; N] = {
    let mut names = [""; N];
    let mut i = 0;
    while i < N {
        names[i] = Feature::ALL[i].name();
        i += 1;
    }
    names
};
/// The support-mode band [Hz].
pub const BAND_HZ: (f64, f64) = (150.0, 350.0);
/// Hann equivalent noise bandwidth [bins].
const ENBW: f64 = 1.5;

/// What the features need to know about the machine at this speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lines {
    pub mesh_hz: f64,
    pub vc_hz: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Features {
    /// Feature values [m/s^2], in the order of [`Feature::ALL`].
    pub values: [f64; N],
    /// One-sigma noise of each value [m/s^2].
    pub noise: [f64; N],
    /// Measured frequency of the mesh line, x and y [Hz].
    pub mesh_hz: [f64; 2],
    /// Frequency of the largest peak in the support-mode band, x and y [Hz].
    pub mode_hz: [f64; 2],
    /// Model features only: the window-to-window spread of each value (std of
    /// its log) where the response is not periodic (large clearance drives
    /// the rotor quasi-periodic or chaotic, paper section 4).
    #[serde(default)]
    pub spread: [f64; N],
}

impl Features {
    /// The value of a feature [m/s^2].
    pub fn value(&self, f: Feature) -> f64 {
        self.values[f.index()]
    }

    /// The one-sigma noise of a feature [m/s^2].
    pub fn noise_of(&self, f: Feature) -> f64 {
        self.noise[f.index()]
    }

    /// The model's window-to-window spread of a feature (log units).
    pub fn spread_of(&self, f: Feature) -> f64 {
        self.spread[f.index()]
    }

    /// ln of each value, floored at 1e-12 (a model line in a notch).
    pub fn ln_values(&self) -> [f64; N] {
        self.values.map(|v| v.max(1e-12).ln())
    }

    fn set(&mut self, f: Feature, value: f64, noise: f64) {
        self.values[f.index()] = value;
        self.noise[f.index()] = noise;
    }
}

/// The frequency of the largest bin in `lo..=hi` [Hz] (0 when the range
/// holds no bin).
pub fn largest_bin_hz(s: &Spectrum, lo: f64, hi: f64) -> f64 {
    let mut best = (0.0, 0.0);
    for (f, a) in s.frequency_hz.iter().zip(&s.amplitude) {
        if *f >= lo && *f <= hi && *a > best.1 {
            best = (*f, *a);
        }
    }
    best.0
}

/// RMS over `lo..=hi` (window-corrected), the frequency of its largest bin,
/// and the number of bins.
fn band_rms(s: &Spectrum, lo: f64, hi: f64) -> (f64, f64, usize) {
    let (mut p, mut n) = (0.0, 0);
    for (f, a) in s.frequency_hz.iter().zip(&s.amplitude) {
        if *f >= lo && *f <= hi {
            p += a * a / 2.0;
            n += 1;
        }
    }
    ((p / ENBW).sqrt(), largest_bin_hz(s, lo, hi), n)
}

/// The median amplitude of the bins 6 to 40 bins away from `f` (the local
/// noise floor under a line).
pub(crate) fn floor_near(s: &Spectrum, f: f64) -> f64 {
    if s.resolution_hz <= 0.0 || s.amplitude.is_empty() {
        return 0.0;
    }
    let k = (f / s.resolution_hz).round() as isize;
    let mut v: Vec<f64> = (6..=40)
        .flat_map(|d| [k - d, k + d])
        .filter(|&i| i > 0 && (i as usize) < s.amplitude.len())
        .map(|i| s.amplitude[i as usize])
        .collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Features of a two-direction window (x, y) [m/s^2] at `fs_hz`.
pub fn features(x: &[f64], y: &[f64], fs_hz: f64, lines: Lines) -> Features {
    let spectra = [
        amplitude_spectrum(x, fs_hz, Window::Hann),
        amplitude_spectrum(y, fs_hz, Window::Hann),
    ];
    from_spectra([&spectra[0], &spectra[1]], lines)
}

/// Features from the windows' Hann amplitude spectra (computed once by the
/// caller, who may need them for more than the features).
pub fn from_spectra(spectra: [&Spectrum; 2], lines: Lines) -> Features {
    let mut out = Features::default();
    for (d, s) in spectra.iter().enumerate() {
        // The mesh line is searched over +-1.5 % (speed error, wander within
        // the window); it is the strongest line, so the largest bin is it.
        let search = ((0.015 * lines.mesh_hz / s.resolution_hz.max(1e-9)).round() as usize).max(3);
        let mesh = line_near(s, lines.mesh_hz, search);
        let vc = line_near(s, lines.vc_hz, 2);
        let (band, mode, nb) = band_rms(s, BAND_HZ.0, BAND_HZ.1);
        let (rms, _, nr) = band_rms(s, 10.0, 1000.0);
        // Noise of a line: the local floor (Rayleigh-distributed bins: their
        // median is close to the noise amplitude); of a band RMS: the floor
        // spread over the band's bins.
        let fl_mesh = floor_near(s, lines.mesh_hz);
        let fl_vc = floor_near(s, lines.vc_hz);
        let fl_band = floor_near(s, (BAND_HZ.0 + BAND_HZ.1) / 2.0);
        out.set(Feature::mesh(d), mesh.amplitude_m_per_s2, fl_mesh);
        out.set(Feature::vc(d), vc.amplitude_m_per_s2, fl_vc);
        // The RMS the floor alone would give over the band's bins.
        out.set(
            Feature::band(d),
            band,
            fl_band * (nb as f64 / (2.0 * ENBW)).sqrt(),
        );
        out.set(Feature::rms(d), rms, fl_band * (nr as f64 / (2.0 * ENBW)).sqrt());
        out.mesh_hz[d] = mesh.frequency_hz;
        out.mode_hz[d] = mode;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn features_should_read_lines_and_band_rms_of_known_tones() {
        let fs = 2560.0;
        let n = 4096;
        // Mesh 600 Hz amplitude 0.1, VC 40.14 Hz amplitude 0.01, a 240 Hz tone
        // of 0.2 in the support band: band RMS 0.2/sqrt(2); total RMS over
        // 10-1000 Hz sqrt(0.1^2 + 0.01^2 + 0.2^2)/sqrt(2).
        let sig = |f1: f64| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    let t = i as f64 / fs;
                    0.1 * (2.0 * PI * 600.0 * t).sin()
                        + 0.01 * (2.0 * PI * 40.14 * t).sin()
                        + 0.2 * (2.0 * PI * f1 * t).sin()
                })
                .collect()
        };
        let x = sig(240.0);
        let f = features(
            &x,
            &x,
            fs,
            Lines {
                mesh_hz: 600.0,
                vc_hz: 40.14,
            },
        );
        let rel = |a: f64, b: f64| (a / b - 1.0).abs();
        assert!(rel(f.value(Feature::MeshX), 0.1) < 0.01, "{:?}", f.values);
        assert!(rel(f.value(Feature::VcX), 0.01) < 0.02, "{:?}", f.values);
        assert!(
            rel(f.value(Feature::BandX), 0.2 / 2f64.sqrt()) < 0.01,
            "{:?}",
            f.values
        );
        let total = (0.1f64.powi(2) + 0.01f64.powi(2) + 0.2f64.powi(2)).sqrt() / 2f64.sqrt();
        assert!(rel(f.value(Feature::RmsX), total) < 0.01, "{:?}", f.values);
        assert!((f.mode_hz[0] - 240.0).abs() < 1.0);
        assert!((f.mesh_hz[0] - 600.0).abs() < 0.1);
        assert!(
            f.noise_of(Feature::MeshX) < 1e-4,
            "a clean signal has a low floor: {:?}",
            f.noise
        );
    }

    #[test]
    fn the_feature_enum_should_keep_the_arrays_order_and_names() {
        assert_eq!(
            NAMES,
            ["mesh_x", "mesh_y", "vc_x", "vc_y", "band_x", "band_y", "rms_x", "rms_y"]
        );
        for (i, f) in Feature::ALL.iter().enumerate() {
            assert_eq!(f.index(), i);
        }
        for d in 0..2 {
            let at = [
                Feature::mesh(d),
                Feature::vc(d),
                Feature::band(d),
                Feature::rms(d),
            ];
            assert_eq!(at.map(Feature::index), [d, 2 + d, 4 + d, 6 + d]);
        }
    }
}
