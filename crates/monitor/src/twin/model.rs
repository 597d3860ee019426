//! The twin's model run: the nonlinear rotor at a speed and a parameter
//! point (bearing clearance, roller eccentricity), integrated with
//! Newmark-beta at four times the sensor rate, anti-alias filtered and
//! decimated to what a housing accelerometer at a node would record.
//!
//! The sensor sees the pedestal (housing) DOF of the bearing at its node
//! when the machine file models pedestals (`support = "hertz-pedestal"`),
//! else the shaft DOF at the node.

use rotortwin_model::machine::{MachineFile, SupportModel};
use rotortwin_model::model::{NodeIndex, Rotor};
use rotortwin_model::solve::{EndState, Recording, SolveError, TimeOptions};
use std::f64::consts::PI;

/// The parameters the twin estimates.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Params {
    /// Radial clearance of both bearings [m].
    pub clearance_m: f64,
    /// Roller eccentricity (roller-die centre distance) [m].
    pub eccentricity_m: f64,
}

/// Where a sensor sits on the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Probe {
    /// The paper's 1-based node.
    pub node: usize,
    /// Use the pedestal of the bearing at that node when there is one.
    pub pedestal: bool,
}

/// How the model is run for one prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSpec {
    pub fs_hz: f64,
    /// Samples delivered at `fs_hz`, after the settling time.
    pub samples: usize,
    /// Simulated time discarded before the samples (transient from the static
    /// equilibrium) [s].
    pub settle_s: f64,
    /// Internal steps per output sample (the anti-alias filter works at
    /// `oversample * fs_hz`).
    pub oversample: usize,
    /// Run the fast integrator (true) or the reference (the full band model).
    pub fast_integrator: bool,
}

/// The machine file with the parameters applied.
pub fn with_params(f: &MachineFile, p: Params) -> MachineFile {
    let mut f = f.clone();
    for b in f.bearings.units.values_mut() {
        b.clearance_um = p.clearance_m * 1e6;
    }
    f.die.eccentricity_m = p.eccentricity_m;
    f
}

/// The nominal parameters of a machine file (bearing 1's clearance).
pub fn nominal(f: &MachineFile) -> Params {
    let c = f
        .bearings
        .ordered()
        .first()
        .map(|(_, b)| b.clearance_um)
        .unwrap_or(10.0);
    Params {
        clearance_m: c * 1e-6,
        eccentricity_m: f.die.eccentricity_m,
    }
}

/// A windowed-sinc low-pass FIR (Blackman), unit DC gain.
pub fn lowpass_fir(cutoff_ratio: f64, taps: usize) -> Vec<f64> {
    let m = (taps - 1) as f64;
    let mut h: Vec<f64> = (0..taps)
        .map(|i| {
            let x = i as f64 - m / 2.0;
            let sinc = if x == 0.0 {
                2.0 * cutoff_ratio
            } else {
                (2.0 * PI * cutoff_ratio * x).sin() / (PI * x)
            };
            let w = 0.42 - 0.5 * (2.0 * PI * i as f64 / m).cos() + 0.08 * (4.0 * PI * i as f64 / m).cos();
            sinc * w
        })
        .collect();
    let s: f64 = h.iter().sum();
    h.iter_mut().for_each(|v| *v /= s);
    h
}

/// Filters with `h` and keeps every `k`-th sample (the filter's delay is
/// compensated, so the output aligns with the input's sample times).
pub fn decimate(x: &[f64], h: &[f64], k: usize) -> Vec<f64> {
    decimate_range(x, h, k, 0, x.len().div_ceil(k.max(1)))
}

/// The outputs `first..first + count` of [`decimate`] (clipped to its
/// length), computed without the ones before: the twin keeps only the last
/// window of a run that starts with its settling time.
pub fn decimate_range(x: &[f64], h: &[f64], k: usize, first: usize, count: usize) -> Vec<f64> {
    let k = k.max(1);
    let d = (h.len() - 1) / 2;
    let n = x.len();
    let total = n.div_ceil(k);
    let end = first.saturating_add(count).min(total);
    // Reversed taps: output i is then a plain dot product with the samples
    // i - d ..= i + d wherever they all exist (AVX2 where the CPU has it: the
    // twin's map filters 2 x 4096 outputs of 257 taps a run), by the
    // definition near the ends.
    let hr: Vec<f64> = h.iter().rev().copied().collect();
    (first.min(end)..end)
        .map(|o| {
            let i = o * k;
            if i >= d && i + d < n {
                return rotortwin_model::simd::dot(&hr, &x[i - d..=i + d]);
            }
            let mut acc = 0.0;
            for (j, hj) in h.iter().enumerate() {
                let idx = i as isize + d as isize - j as isize;
                if idx >= 0 && (idx as usize) < n {
                    acc += hj * x[idx as usize];
                }
            }
            acc
        })
        .collect()
}

/// Predicted sensor accelerations (x, y) [m/s^2] at `fs_hz`: `spec.samples`
/// samples after `spec.settle_s` of settling from the static equilibrium.
pub fn sensor_accel(
    f: &MachineFile,
    p: Params,
    speed_rpm: f64,
    probe: Probe,
    spec: &RunSpec,
) -> Result<(Vec<f64>, Vec<f64>), SolveError> {
    sensor_accel_of(&with_params(f, p), speed_rpm, probe, spec)
}

/// [`sensor_accel`] of a machine file as it is (its own clearances and
/// eccentricity; `rotortwin synth` sets each bearing's own).
pub fn sensor_accel_of(
    f: &MachineFile,
    speed_rpm: f64,
    probe: Probe,
    spec: &RunSpec,
) -> Result<(Vec<f64>, Vec<f64>), SolveError> {
    let mut all = sensor_accels_of(f, speed_rpm, &[probe], spec)?;
    all.pop().ok_or_else(|| SolveError::Numerical {
        what: "twin probe",
        detail: "the time response recorded no probe".into(),
    })
}

/// [`sensor_accel_of`] of several sensors from one run, in the order of
/// `probes`.
pub fn sensor_accels_of(
    f: &MachineFile,
    speed_rpm: f64,
    probes: &[Probe],
    spec: &RunSpec,
) -> Result<Vec<Accelerations>, SolveError> {
    let k = spec.oversample.max(1);
    let dt = spec.dt_s();
    let filter_pad = 64;
    let settle = (spec.settle_s / dt).ceil() as usize;
    let steps = settle + (spec.samples + filter_pad) * k;
    // The settling is integrated, not recorded: recording starts a model
    // sample before it ends, on the decimation's grid (a multiple of k), so
    // the kept window and the filter's reach before it are the same samples.
    let from = (settle / k).saturating_sub(1) * k;
    let (runs, _) = raw_accels_of(f, (speed_rpm, None), probes, spec, (from, steps), None)?;
    let h = anti_alias(k);
    let take = |a: &[f64]| -> Vec<f64> {
        let total = a.len().div_ceil(k);
        let start = total.saturating_sub(spec.samples + filter_pad / 2);
        decimate_range(a, &h, k, start, spec.samples)
    };
    Ok(runs.iter().map(|(ax, ay)| (take(ax), take(ay))).collect())
}

impl RunSpec {
    /// The model's time step: the sample interval over the oversampling [s].
    pub fn dt_s(&self) -> f64 {
        1.0 / (self.fs_hz * self.oversample.max(1) as f64)
    }
}

/// The anti-alias filter for `k` x oversampling: cut-off at 0.45 fs with
/// 64 k + 1 taps, flat (0.5 %) to 1 kHz at 2560 Hz, the ISO band, and past
/// -70 dB well before 1.8 kHz (the third mesh harmonic, which would alias to
/// 760 Hz).
pub fn anti_alias(k: usize) -> Vec<f64> {
    let k = k.max(1);
    lowpass_fir(0.45 / k as f64, 64 * k + 1)
}

/// The static equilibrium under the steady loads at parameters `p` (global
/// DOFs, the model's order); from `near`, an equilibrium at nearby
/// parameters, by Newton from there.
pub fn equilibrium(f: &MachineFile, p: Params, near: Option<&[f64]>) -> Result<Vec<f64>, SolveError> {
    let rotor = Rotor::from_machine(&with_params(f, p));
    match near {
        Some(u0) => rotor.run_static_from(u0),
        None => rotor.run_static(),
    }
    .map(|s| s.u)
}

/// A model run's sensor accelerations at the model's rate (`oversample` x
/// `fs_hz`), the state at its start included, and where it ended.
pub struct RawRun {
    pub ax: Vec<f64>,
    pub ay: Vec<f64>,
    pub end: Option<EndState>,
}

/// `steps` model steps at `speed_rpm` (the gyroscopic term at `gyro_rpm`
/// if given, see `TimeOptions::gyroscopic_speed_rpm`) and parameters `p`, from `from` (None:
/// the static equilibrium), recording the sensor's accelerations from step
/// `record_from` on (0: the start state too).
pub fn raw_accel(
    f: &MachineFile,
    p: Params,
    speed: (f64, Option<f64>),
    probe: Probe,
    spec: &RunSpec,
    steps: (usize, usize),
    from: Option<&EndState>,
) -> Result<RawRun, SolveError> {
    raw_accel_of(&with_params(f, p), speed, probe, spec, steps, from)
}

/// [`raw_accel`] of a machine file as it is.
pub fn raw_accel_of(
    f: &MachineFile,
    speed: (f64, Option<f64>),
    probe: Probe,
    spec: &RunSpec,
    steps: (usize, usize),
    from: Option<&EndState>,
) -> Result<RawRun, SolveError> {
    let (mut runs, end) = raw_accels_of(f, speed, &[probe], spec, steps, from)?;
    let (ax, ay) = runs.pop().ok_or_else(|| SolveError::Numerical {
        what: "twin probe",
        detail: "the time response recorded no probe".into(),
    })?;
    Ok(RawRun { ax, ay, end })
}

/// One model run recording several sensors: each probe's accelerations
/// (x, y) at the model's rate, in the order of `probes`, and where the run
/// ended. Two housing sensors see the same run, as on the machine.
pub fn raw_accels_of(
    f: &MachineFile,
    (speed_rpm, gyro_rpm): (f64, Option<f64>),
    probes: &[Probe],
    spec: &RunSpec,
    (record_from, steps): (usize, usize),
    from: Option<&EndState>,
) -> Result<(Vec<Accelerations>, Option<EndState>), SolveError> {
    let rotor = Rotor::from_machine(f);
    let dt = spec.dt_s();
    // Each probe is recorded at its bearing's pedestal when it sits on one,
    // else at its shaft node; the solver lists node probes first, then
    // pedestals, so `slot` maps each probe to its recording.
    let (mut nodes, mut pedestals, mut slot) = (Vec::new(), Vec::new(), Vec::new());
    for probe in probes {
        let pedestal = if probe.pedestal && f.bearings.support == SupportModel::HertzPedestal {
            rotor.bearings.iter().position(|b| b.node.paper() == probe.node)
        } else {
            None
        };
        match pedestal {
            Some(b) => {
                slot.push((true, pedestals.len()));
                pedestals.push(b);
            }
            None => {
                let node = NodeIndex::from_paper(probe.node).ok_or_else(|| SolveError::Numerical {
                    what: "twin probe",
                    detail: format!("node {} does not exist", probe.node),
                })?;
                slot.push((false, nodes.len()));
                nodes.push(node);
            }
        }
    }
    let first_pedestal = nodes.len();
    let o = TimeOptions {
        gyroscopic_speed_rpm: gyro_rpm,
        probes: nodes,
        pedestals,
        integrator: if spec.fast_integrator {
            rotortwin_model::solve::Integrator::default()
        } else {
            rotortwin_model::solve::Integrator::Reference
        },
        record: Recording {
            from_step: record_from,
            accelerations_only: true,
        },
        ..TimeOptions::new(speed_rpm, steps as f64 * dt, dt)
    };
    let (r, end) = rotor.run_time_response_from(&o, from)?;
    let mut recorded: Vec<Option<Accelerations>> = r
        .probes
        .into_iter()
        .map(|s| Some((s.ax_m_per_s2, s.ay_m_per_s2)))
        .collect();
    let runs = slot
        .into_iter()
        .map(|(pedestal, i)| {
            let at = if pedestal { first_pedestal + i } else { i };
            recorded
                .get_mut(at)
                .and_then(Option::take)
                .ok_or_else(|| SolveError::Numerical {
                    what: "twin probe",
                    detail: "the time response recorded fewer probes than asked".into(),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((runs, end))
}

/// A sensor's accelerations (x, y) [m/s^2].
pub type Accelerations = (Vec<f64>, Vec<f64>);

#[cfg(test)]
mod tests {
    use super::*;

    /// One run recording several probes gives each probe exactly what a run
    /// of its own gives (the same integration; only the recording differs),
    /// in the order asked: pedestals and a shaft node mixed, so that the
    /// solver's order (nodes first, then pedestals) is mapped back.
    #[test]
    fn a_run_of_several_probes_should_give_each_what_its_own_run_gives() {
        let f = rotortwin_model::machine::bundled(&[]).unwrap();
        let spec = RunSpec {
            fs_hz: 2560.0,
            samples: 256,
            settle_s: 0.05,
            oversample: 4,
            fast_integrator: true,
        };
        let probes = [
            Probe {
                node: 9,
                pedestal: true,
            },
            Probe {
                node: 5,
                pedestal: false,
            },
            Probe {
                node: 2,
                pedestal: true,
            },
        ];
        let all = sensor_accels_of(&f, 300.0, &probes, &spec).unwrap();
        for (p, got) in probes.iter().zip(&all) {
            let alone = sensor_accel_of(&f, 300.0, *p, &spec).unwrap();
            assert_eq!(&alone, got, "{p:?}");
        }
        assert_ne!(all[0], all[2]);
    }

    /// The decimation is the convolution `y_o = sum_j h_j x[o k + d - j]`
    /// (zero outside the record) kept every k-th sample: checked against
    /// that sum written out, with an asymmetric filter so that a reversed
    /// tap order would show, within 1e-13 of the signal's scale (rounding of
    /// a 65-term sum in another order); and a range is that slice of it.
    #[test]
    fn a_decimated_range_should_equal_that_slice_of_the_whole_decimation() {
        let x: Vec<f64> = (0..1003).map(|i| ((i * 37 % 101) as f64 - 50.0) * 0.01).collect();
        let skew: Vec<f64> = lowpass_fir(0.45 / 4.0, 65)
            .iter()
            .enumerate()
            .map(|(j, v)| v * (1.0 + 0.01 * j as f64))
            .collect();
        for (o, got) in decimate(&x, &skew, 4).iter().enumerate() {
            let want: f64 = (0..65)
                .filter_map(|j| x.get((o * 4 + 32).checked_sub(j)?).map(|v| skew[j] * v))
                .sum();
            assert!((got - want).abs() < 1e-13, "output {o}: {got} vs {want}");
        }
        let h = lowpass_fir(0.45 / 4.0, 65);
        let all = decimate(&x, &h, 4);
        assert_eq!(all.len(), 251);
        for (first, count) in [(0, 251), (200, 40), (240, 40), (251, 5), (0, 0)] {
            let end = (first + count).min(all.len());
            assert_eq!(
                decimate_range(&x, &h, 4, first, count),
                all[first.min(end)..end],
                "{first} {count}"
            );
        }
    }

    #[test]
    fn the_anti_alias_filter_should_pass_1_khz_and_stop_beyond_nyquist() {
        // At 4 x 2560 Hz: a 1000 Hz tone passes within 0.5 %, 1800 Hz (the
        // third mesh harmonic, which would alias to 760 Hz) is down > 60 dB.
        let fs = 10_240.0;
        let h = lowpass_fir(0.45 / 4.0, 257);
        let gain = |f: f64| {
            let (mut re, mut im) = (0.0, 0.0);
            for (i, v) in h.iter().enumerate() {
                re += v * (2.0 * PI * f / fs * i as f64).cos();
                im += v * (2.0 * PI * f / fs * i as f64).sin();
            }
            (re * re + im * im).sqrt()
        };
        assert!((gain(1000.0) - 1.0).abs() < 0.005, "{}", gain(1000.0));
        assert!(gain(1800.0) < 1e-3, "{}", gain(1800.0));
        assert!((gain(0.0) - 1.0).abs() < 1e-12);
    }

    /// The map runs the fast integrator; the synthetic sessions run the
    /// reference (the full band model), so that test data and the map never
    /// come from the same approximation. Both must agree on what the twin
    /// reads at the housing of bearing 1, nominal state, 300 r/min, one
    /// 4096-sample window: the mesh lines within 1 %, the support-mode
    /// peak within one bin (0.625 Hz), the support band and the 10-1000 Hz
    /// RMS within 3 % (the feature floor is 5 %, docs/twin.md).
    #[test]
    fn the_fast_and_reference_integrators_should_agree_on_the_twins_features() {
        use crate::twin::features::{features, Feature};
        let f = rotortwin_model::machine::bundled(&[]).unwrap();
        let probe = Probe {
            node: 2,
            pedestal: true,
        };
        let spec = |cut| RunSpec {
            fs_hz: 2560.0,
            samples: 4096,
            settle_s: 0.6,
            oversample: 4,
            fast_integrator: cut,
        };
        let lines = crate::twin::map::lines_at(&f, 2, 300.0);
        let run = |cut| {
            let (x, y) = sensor_accel(&f, nominal(&f), 300.0, probe, &spec(cut)).unwrap();
            features(&x, &y, 2560.0, lines)
        };
        let (full, red) = (run(false), run(true));
        for feat in Feature::ALL {
            let (a, b) = (full.value(feat), red.value(feat));
            println!(
                "{}: full {a:.5e}, reduced {b:.5e} ({:+.2} %)",
                feat.name(),
                100.0 * (b / a - 1.0)
            );
        }
        println!(
            "support-mode peak: full {:?} Hz, reduced {:?} Hz",
            full.mode_hz, red.mode_hz
        );
        let rel = |feat: Feature| (red.value(feat) / full.value(feat) - 1.0).abs();
        for d in 0..2 {
            assert!(rel(Feature::mesh(d)) < 0.01, "mesh {d}");
            assert!(rel(Feature::band(d)) < 0.03, "band {d}");
            assert!(rel(Feature::rms(d)) < 0.03, "rms {d}");
            assert!(
                (full.mode_hz[d] - red.mode_hz[d]).abs() <= 0.625 + 1e-9,
                "mode peak {d}"
            );
        }
    }

    #[test]
    fn decimation_should_keep_a_passband_tone_in_phase() {
        let fs = 10_240.0;
        let x: Vec<f64> = (0..4096)
            .map(|i| (2.0 * PI * 600.0 * i as f64 / fs).sin())
            .collect();
        let y = decimate(&x, &lowpass_fir(0.45 / 4.0, 257), 4);
        for (j, v) in y.iter().enumerate().skip(40).take(900) {
            let want = (2.0 * PI * 600.0 * (4 * j) as f64 / fs).sin();
            assert!((v - want).abs() < 0.01, "{j}: {v} vs {want}");
        }
    }
}
