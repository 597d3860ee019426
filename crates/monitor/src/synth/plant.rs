//! A plant that is not the model: the scenario's `[plant]` table. Its
//! machine-file overrides and its sensor effects apply to the generated data
//! only; the twin that replays the session keeps its own machine file. A
//! twin validated only on sessions of its own model has proved nothing about
//! a mill (docs/twin.md, "Foreign plants").
//!
//! - `set`: machine-file overrides as `--set` takes them (the same keys and
//!   validation): for example `gear.transmission_error_amplitude_um=26.4`,
//!   `gear.mesh_damping_ns_per_m=234`, a pedestal's stiffness, the process
//!   damping, the gear as a point mass (`gear.polar_inertia_kg_m2=0`,
//!   `gear.diametral_inertia_kg_m2=0`), another die force direction, another
//!   pedestal mass.
//! - `gain_x`, `gain_y`: the accelerometer's sensitivity error per axis (1 =
//!   as calibrated).
//! - `resonance`: an unmodelled structural resonance between the housing and
//!   the sensor (a mounting block, a bracket): the base-excited single
//!   degree of freedom's transmissibility
//!   `H(s) = (w0^2 + s w0 / Q) / (s^2 + s w0 / Q + w0^2)`, |H(f0)| =
//!   sqrt(1 + Q^2), applied to the acceleration at the sample rate as a
//!   bilinear-transformed biquad prewarped at f0: exact there and at 0 Hz,
//!   the SDOF's response at `f0 tan(pi f / fs) / tan(pi f0 / fs)` elsewhere
//!   (600 Hz reads as 668 Hz at 2560 Hz: a steeper fall above f0).

use rotortwin_model::machine::{with_sets, MachineError, MachineFile, Override};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::path::Path;

/// The highest mounting resonance as a share of the sample rate: the
/// prewarped bilinear biquad below is exact at f0, and its frequency
/// warping grows without bound as f0 nears the Nyquist frequency.
pub const RESONANCE_CAP: f64 = 0.45;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantSpec {
    /// Machine-file overrides for the data only ("KEY=VALUE").
    pub set: Vec<String>,
    /// Sensor gain of the x and y axes.
    pub gain_x: f64,
    pub gain_y: f64,
    /// An unmodelled mounting resonance in the measured acceleration.
    pub resonance: Option<Resonance>,
}

impl Default for PlantSpec {
    fn default() -> Self {
        PlantSpec {
            set: Vec::new(),
            gain_x: 1.0,
            gain_y: 1.0,
            resonance: None,
        }
    }
}

/// A structural resonance: natural frequency and quality factor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Resonance {
    pub frequency_hz: f64,
    pub q: f64,
}

impl PlantSpec {
    /// Whether the plant is the model itself (no override, no effect).
    pub fn is_model(&self) -> bool {
        *self == PlantSpec::default()
    }

    /// Problems with the table's values, each naming its key and a fix.
    pub fn check(&self, fs_hz: f64) -> Vec<String> {
        let mut errs = Vec::new();
        for (k, g) in [("plant.gain_x", self.gain_x), ("plant.gain_y", self.gain_y)] {
            if !(g.is_finite() && g > 0.0) {
                errs.push(format!("{k}: a positive number (1 = as calibrated)"));
            }
        }
        if let Some(r) = self.resonance {
            if !(r.frequency_hz.is_finite() && r.frequency_hz > 0.0 && r.frequency_hz < RESONANCE_CAP * fs_hz)
            {
                errs.push(format!(
                    "plant.resonance.frequency_hz: between 0 and {RESONANCE_CAP} x the sample rate ({:.0} Hz)",
                    RESONANCE_CAP * fs_hz
                ));
            }
            if !(r.q.is_finite() && r.q >= 0.5) {
                errs.push("plant.resonance.q: 0.5 or more".into());
            }
        }
        for s in &self.set {
            if let Err(e) = Override::parse(s) {
                errs.push(format!("plant.set: {e}"));
            }
        }
        errs
    }

    /// The data's machine: the twin's machine file with `set` applied.
    pub fn machine(&self, twin: &MachineFile) -> Result<MachineFile, MachineError> {
        if self.set.is_empty() {
            return Ok(twin.clone());
        }
        with_sets(twin, Path::new("[plant].set"), &self.set)
    }

    /// The sensor's view of one capture's accelerations, in place: the
    /// resonance over the whole record (`lead` samples before the capture
    /// let its start-up transient die out; they are dropped), then the
    /// gains. Returns the capture's samples.
    pub fn sense(&self, fs_hz: f64, lead: usize, x: &[f64], y: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let apply = |v: &[f64], gain: f64| -> Vec<f64> {
            let filtered = match self.resonance {
                Some(r) => Biquad::mounting(r, fs_hz).run(v),
                None => v.to_vec(),
            };
            filtered[lead.min(filtered.len())..]
                .iter()
                .map(|a| gain * a)
                .collect()
        };
        (apply(x, self.gain_x), apply(y, self.gain_y))
    }

    /// Samples to simulate before a capture so the resonance's start-up
    /// transient has decayed below 1e-4 (`ln(1e4) Q / (pi f0)` seconds).
    pub fn lead_samples(&self, fs_hz: f64) -> usize {
        self.resonance
            .map(|r| (9.21 * r.q / (PI * r.frequency_hz) * fs_hz).ceil() as usize)
            .unwrap_or(0)
    }
}

/// A second-order section in direct form I.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
}

impl Biquad {
    /// The base-excited SDOF transmissibility by the bilinear transform with
    /// prewarping at f0.
    fn mounting(r: Resonance, fs_hz: f64) -> Biquad {
        let w0 = 2.0 * PI * r.frequency_hz;
        let k = w0 / (w0 / (2.0 * fs_hz)).tan();
        let (w2, wq) = (w0 * w0, w0 / r.q);
        let d = k * k + wq * k + w2;
        Biquad {
            b: [(w2 + wq * k) / d, 2.0 * w2 / d, (w2 - wq * k) / d],
            a: [2.0 * (w2 - k * k) / d, (k * k - wq * k + w2) / d],
        }
    }

    fn run(&self, x: &[f64]) -> Vec<f64> {
        let (mut x1, mut x2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);
        x.iter()
            .map(|&x0| {
                let y0 = self.b[0] * x0 + self.b[1] * x1 + self.b[2] * x2 - self.a[0] * y1 - self.a[1] * y2;
                (x2, x1, y2, y1) = (x1, x0, y1, y0);
                y0
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone_gain(r: Resonance, fs: f64, f: f64) -> f64 {
        let n = 20_000;
        let x: Vec<f64> = (0..n).map(|i| (2.0 * PI * f * i as f64 / fs).sin()).collect();
        let y = Biquad::mounting(r, fs).run(&x);
        // Steady state: the last 5000 samples' amplitude by least squares.
        let (mut ss, mut sc, mut cc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for i in n - 5000..n {
            let t = 2.0 * PI * f * i as f64 / fs;
            let (s, c) = t.sin_cos();
            ss += s * s;
            sc += s * c;
            cc += c * c;
            ys += y[i] * s;
            yc += y[i] * c;
        }
        let det = ss * cc - sc * sc;
        let (a, b) = ((ys * cc - yc * sc) / det, (yc * ss - ys * sc) / det);
        a.hypot(b)
    }

    /// The mounting resonance against the continuous transmissibility
    /// |H(f)| = sqrt((1 + (r/Q)^2) / ((1 - r^2)^2 + (r/Q)^2)), r = f / f0,
    /// evaluated where the bilinear transform puts a digital frequency,
    /// `f_a = f0 tan(pi f / fs) / tan(pi f0 / fs)` (its closed form): at f0
    /// (430 Hz, Q = 20) exactly sqrt(1 + Q^2) = 20.025, at 0 Hz 1, and at
    /// 100, 300, 600 and 1000 Hz within 0.5 % (the tone's steady-state fit).
    /// Above f0 the warping matters: 600 Hz reads the SDOF's 668 Hz, a
    /// transmissibility of 0.71 instead of 1.06 (docs/twin.md).
    #[test]
    fn the_mounting_resonance_should_have_the_sdof_transmissibility() {
        let r = Resonance {
            frequency_hz: 430.0,
            q: 20.0,
        };
        let fs = 2560.0;
        let exact = |f: f64| {
            let fa = r.frequency_hz * (PI * f / fs).tan() / (PI * r.frequency_hz / fs).tan();
            let x = fa / r.frequency_hz;
            ((1.0 + (x / r.q).powi(2)) / ((1.0 - x * x).powi(2) + (x / r.q).powi(2))).sqrt()
        };
        let at_f0 = tone_gain(r, fs, 430.0);
        assert!((at_f0 / 401f64.sqrt() - 1.0).abs() < 1e-3, "{at_f0}");
        for f in [100.0, 300.0, 600.0, 1000.0] {
            let g = tone_gain(r, fs, f);
            println!("{f} Hz: {g:.4} against {:.4}", exact(f));
            assert!((g / exact(f) - 1.0).abs() < 5e-3, "{f}: {g} vs {}", exact(f));
        }
        let dc = Biquad::mounting(r, fs).run(&vec![1.0; 5000]);
        assert!((dc[4999] - 1.0).abs() < 1e-12);
    }

    /// The sensor view: gains per axis, the lead dropped, and no effect at
    /// all for the model itself.
    #[test]
    fn the_sensor_should_see_the_gains_and_drop_the_lead() {
        let x: Vec<f64> = (0..100).map(|i| i as f64).collect();
        let p = PlantSpec {
            gain_x: 1.05,
            gain_y: 0.96,
            ..Default::default()
        };
        let (a, b) = p.sense(2560.0, 10, &x, &x);
        assert_eq!(a.len(), 90);
        assert!((a[0] - 10.0 * 1.05).abs() < 1e-12 && (b[89] - 99.0 * 0.96).abs() < 1e-12);
        assert!(PlantSpec::default().is_model() && !p.is_model());
        assert_eq!(PlantSpec::default().sense(2560.0, 0, &x, &x), (x.clone(), x));
        let lead = PlantSpec {
            resonance: Some(Resonance {
                frequency_hz: 430.0,
                q: 20.0,
            }),
            ..Default::default()
        }
        .lead_samples(2560.0);
        assert_eq!(lead, 350);
    }

    /// The data's machine takes the overrides, validated as `--set` is: an
    /// unknown key is refused by name.
    #[test]
    fn the_plants_overrides_should_change_the_data_machine_only() {
        let twin = rotortwin_model::machine::bundled(&[]).unwrap();
        let p = PlantSpec {
            set: vec![
                "gear.mesh_damping_ns_per_m=234".into(),
                "bearings.1.stiffness_n_per_m=5.95e8".into(),
            ],
            ..Default::default()
        };
        // Written back to TOML and read again, the file is itself.
        let same = rotortwin_model::machine::with_overrides(&twin, Path::new("t"), &[]).unwrap();
        assert_eq!(same, twin);
        let data = p.machine(&twin).unwrap();
        assert_eq!(data.gear.mesh_damping_ns_per_m, 234.0);
        assert_eq!(data.bearings.units["1"].stiffness_n_per_m, 5.95e8);
        assert_ne!(data, twin);
        let bad = PlantSpec {
            set: vec!["gear.no_such_key=1".into()],
            ..Default::default()
        };
        let e = bad.machine(&twin).unwrap_err().to_string();
        assert!(e.contains("no_such_key"), "{e}");
    }
}
