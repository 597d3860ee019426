//! The baseline: what the healthy machine's windows say, per feature of
//! the twin's sensor (x and y), and whether they can serve.

use super::spec::CommissioningSpec;
use super::Refusal;
use crate::twin::commissioned::Correction;
use crate::twin::estimator::detected;
use crate::twin::features::{Features, N, NAMES};
use serde::Serialize;

/// One window of the baseline, as the twin saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineWindow {
    pub speed_rpm: f64,
    pub features: Features,
    /// The largest velocity RMS of the window's axes [m/s].
    pub velocity_rms_m_per_s: f64,
    /// The sensor-fault rule that flagged the window, if any.
    pub sensor_fault: Option<String>,
}

impl BaselineWindow {
    /// ln of each feature corrected for its noise, where it is detected.
    pub fn log_features(&self) -> [Option<f64>; N] {
        let f = &self.features;
        let mut out = [None; N];
        for (i, o) in out.iter_mut().enumerate() {
            *o = detected(f.values[i], f.noise[i].max(1e-12)).map(f64::ln);
        }
        out
    }
}

/// A feature over the baseline's good windows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FeatureStat {
    pub name: &'static str,
    /// Geometric mean over the windows where it was detected [m/s^2].
    pub mean_m_per_s2: f64,
    /// Window-to-window standard deviation of its log.
    pub log_sd: f64,
    /// Share of the good windows where it stood above its noise.
    pub detected: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Range {
    pub median: f64,
    pub min: f64,
    pub max: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Baseline {
    pub windows: usize,
    pub good_windows: usize,
    pub faulty_windows: usize,
    pub speed_rpm: Range,
    /// Velocity RMS over the good windows [mm/s]: mean and sd.
    pub velocity_mm_s: [f64; 2],
    pub features: Vec<FeatureStat>,
    /// Indices of the good windows in the input.
    #[serde(skip)]
    pub good: Vec<usize>,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Mean and sample standard deviation (0 for one value, NaN for none).
pub(super) fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, sd)
}

impl Baseline {
    /// The baseline of `windows`, or why it cannot serve. `map_rpm`: the
    /// speeds the twin's map covers; `iso_mm_s`: the asset's zone B/C and
    /// C/D boundaries.
    pub fn of(
        windows: &[BaselineWindow],
        spec: &CommissioningSpec,
        map_rpm: (f64, f64),
        iso_mm_s: (f64, f64),
    ) -> Result<Baseline, Refusal> {
        let total = windows.len();
        let faulty: Vec<&BaselineWindow> = windows.iter().filter(|w| w.sensor_fault.is_some()).collect();
        if total > 0 && faulty.len() as f64 > spec.max_fault_share * total as f64 {
            let mut reasons: Vec<&str> = faulty.iter().filter_map(|w| w.sensor_fault.as_deref()).collect();
            reasons.sort();
            reasons.dedup();
            return Err(Refusal::SensorFaults {
                faulty: faulty.len(),
                total,
                reasons: reasons.join(", "),
            });
        }
        let good: Vec<usize> = (0..total)
            .filter(|&i| windows[i].sensor_fault.is_none())
            .collect();
        if good.len() < spec.min_windows {
            return Err(Refusal::TooFewWindows {
                good: good.len(),
                needed: spec.min_windows,
                reason: "min_windows".into(),
            });
        }
        let mut speeds: Vec<f64> = good.iter().map(|&i| windows[i].speed_rpm).collect();
        let speed = median(&mut speeds);
        if !(speed >= map_rpm.0 && speed <= map_rpm.1) {
            return Err(Refusal::SpeedOutsideMap {
                speed_rpm: speed,
                lo: map_rpm.0,
                hi: map_rpm.1,
            });
        }
        let v: Vec<f64> = good
            .iter()
            .map(|&i| windows[i].velocity_rms_m_per_s * 1e3)
            .collect();
        let (vm, vsd) = mean_sd(&v);
        if vm > iso_mm_s.0 {
            return Err(Refusal::IsoZone {
                zone: if vm > iso_mm_s.1 { 'D' } else { 'C' },
                velocity_mm_s: vm,
                zone_b_mm_s: iso_mm_s.0,
            });
        }
        let logs: Vec<[Option<f64>; N]> = good.iter().map(|&i| windows[i].log_features()).collect();
        let features = (0..N)
            .map(|k| {
                let l: Vec<f64> = logs.iter().filter_map(|r| r[k]).collect();
                let (m, sd) = mean_sd(&l);
                FeatureStat {
                    name: NAMES[k],
                    mean_m_per_s2: if l.is_empty() { 0.0 } else { m.exp() },
                    log_sd: if l.is_empty() { 0.0 } else { sd },
                    detected: l.len() as f64 / good.len() as f64,
                }
            })
            .collect();
        Ok(Baseline {
            windows: total,
            good_windows: good.len(),
            faulty_windows: faulty.len(),
            speed_rpm: Range {
                median: speed,
                min: speeds.first().copied().unwrap_or(speed),
                max: speeds.last().copied().unwrap_or(speed),
            },
            velocity_mm_s: [vm, vsd],
            features,
            good,
        })
    }
}

/// Whether the correction is as certain as the spec asks: every corrected
/// feature's standard error at most `max_correction_sigma`. The windows
/// needed follow from the worst feature's spread.
pub fn check_correction(c: &Correction, good: usize, spec: &CommissioningSpec) -> Result<(), Refusal> {
    let worst = (0..N)
        .filter(|&i| c.corrected[i])
        .max_by(|&a, &b| c.offset_sigma[a].total_cmp(&c.offset_sigma[b]));
    match worst {
        Some(i) if c.offset_sigma[i] > spec.max_correction_sigma => {
            let needed = ((c.spread[i] / spec.max_correction_sigma).powi(2)).ceil() as usize;
            Err(Refusal::TooFewWindows {
                good,
                needed: needed.max(good + 1),
                reason: format!(
                    "{} varies by {:.1} % window to window about its trend with speed; max_correction_sigma = {}",
                    NAMES[i],
                    100.0 * c.spread[i],
                    spec.max_correction_sigma
                ),
            })
        }
        Some(_) => Ok(()),
        None => Err(Refusal::TooFewWindows {
            good,
            needed: good + 1,
            reason: "no feature stood above its noise in half the windows".into(),
        }),
    }
}
