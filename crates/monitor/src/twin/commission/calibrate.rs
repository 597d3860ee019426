//! The calibration of a commissioning: the declared free parameters
//! fitted so that the model, at the stated state and the baseline's
//! speeds, reproduces the baseline's features.
//!
//! - **Targets.** The good windows in speed bins (one bin under 1 % of
//!   speed span, else three of equal count): each bin's median speed and,
//!   per feature detected in 80 % of its windows, the mean log value with
//!   sigma `hypot(sd / sqrt(n), FIT_FLOOR)`. Several speeds in one fit keep
//!   model-form error from being absorbed into one parameter (Arendt, Apley
//!   & Chen 2012).
//! - **Model.** The machine file with the parameters set (`--set`'s
//!   override path, so every value is validated), the stated clearance and
//!   eccentricity, run as the twin's map runs it (fast integrator, 0.6 s
//!   settling, 4 x oversampled, anti-alias filtered); a sensor gain scales
//!   its axis's features.
//! - **Fit.** The engine's Levenberg-Marquardt
//!   ([`rotortwin_model::calibrate::lm`]) on the logit of each bounded
//!   parameter, with a Tikhonov prior on ln(value / nominal) of
//!   `prior_log_sigma`; the statistics (singular values of the scaled
//!   Jacobian over the targets' rows, identifiability, standard errors)
//!   are the engine's too ([`rotortwin_model::calibrate::stats`]).

use super::baseline::{mean_sd, BaselineWindow};
use super::spec::{gain_axis, of_axis, CommissioningSpec, FreeParameter};
use super::Refusal;
use crate::twin::features::{features, N, NAMES};
use crate::twin::map::lines_at;
use crate::twin::model::{sensor_accel, Params, Probe, RunSpec};
use rayon::prelude::*;
use rotortwin_model::calibrate::lm::{minimize, LmOptions, LmOutcome, Residuals};
use rotortwin_model::calibrate::spec::Difference;
use rotortwin_model::calibrate::stats::{statistics, ParameterState, Statistics};
use rotortwin_model::calibrate::transform::Transform;
use rotortwin_model::calibrate::CalibrateError;
use rotortwin_model::machine::{with_sets, MachineFile};
use rotortwin_model::progress::Progress;
use serde::Serialize;
use std::path::Path;

/// The calibration's model-form floor per target (log units): no feature
/// is asked to match better than this.
pub const FIT_FLOOR: f64 = 0.05;
/// A feature is a target of a bin when detected in this share of its windows.
const TARGET_DETECTED: f64 = 0.8;

/// One speed bin's targets.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Target {
    pub speed_rpm: f64,
    pub windows: usize,
    /// (mean log value, sigma) of each feature that is a target.
    pub features: [Option<(f64, f64)>; N],
}

/// A fitted parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fitted {
    pub key: String,
    pub nominal: f64,
    pub value: f64,
    /// One-sigma standard error (None: not identifiable or at a bound).
    pub sigma: Option<f64>,
    pub identifiable: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    pub parameters: Vec<Fitted>,
    /// Singular values of the scaled Jacobian over the targets, largest
    /// first, and over the largest.
    pub singular_values: Vec<f64>,
    pub singular_relative: Vec<f64>,
    pub chi2_start: f64,
    pub chi2: f64,
    pub targets_used: usize,
    pub iterations: usize,
    pub evaluations: usize,
    pub stop: String,
    pub targets: Vec<Target>,
    /// Each target's residual at the end ((model - measured) / sigma),
    /// bin-major, with its feature's name.
    pub residuals: Vec<(String, f64)>,
}

impl Calibration {
    /// The machine-file overrides the fit found (the gains are not machine
    /// keys: the correction carries them).
    pub fn overrides(&self) -> Vec<String> {
        self.parameters
            .iter()
            .filter(|p| gain_axis(&p.key).is_none())
            .map(|p| format!("{}={}", p.key, p.value))
            .collect()
    }
}

/// The targets of the good windows: speed bins of equal count.
pub fn targets(windows: &[&BaselineWindow]) -> Vec<Target> {
    let mut w: Vec<&BaselineWindow> = windows.to_vec();
    w.sort_by(|a, b| a.speed_rpm.total_cmp(&b.speed_rpm));
    let (lo, hi) = (
        w.first().map_or(0.0, |x| x.speed_rpm),
        w.last().map_or(0.0, |x| x.speed_rpm),
    );
    let bins = if w.is_empty() || (hi - lo) < 0.01 * hi {
        1
    } else {
        3
    };
    let per = w.len().div_ceil(bins).max(1);
    w.chunks(per)
        .map(|chunk| {
            let speed = chunk[chunk.len() / 2].speed_rpm;
            let logs: Vec<[Option<f64>; N]> = chunk.iter().map(|x| x.log_features()).collect();
            let mut features = [None; N];
            for (k, f) in features.iter_mut().enumerate() {
                let v: Vec<f64> = logs.iter().filter_map(|r| r[k]).collect();
                if (v.len() as f64) < TARGET_DETECTED * chunk.len() as f64 || v.len() < 2 {
                    continue;
                }
                let (m, sd) = mean_sd(&v);
                *f = Some((m, (sd / (v.len() as f64).sqrt()).hypot(FIT_FLOOR)));
            }
            Target {
                speed_rpm: speed,
                windows: chunk.len(),
                features,
            }
        })
        .collect()
}

/// What the fit runs.
pub struct Setup<'a> {
    pub machine: &'a MachineFile,
    pub state: Params,
    pub probe: Probe,
    pub run: RunSpec,
    pub free: &'a [FreeParameter],
    /// The machine file's value of each free parameter (1 for a gain).
    pub nominal: Vec<f64>,
}

struct Fit<'a> {
    s: &'a Setup<'a>,
    transforms: Vec<Transform>,
    targets: &'a [Target],
}

impl Fit<'_> {
    fn x(&self, z: &[f64]) -> Vec<f64> {
        z.iter().zip(&self.transforms).map(|(z, t)| t.to_x(*z)).collect()
    }

    /// The machine file at parameter values `x` (gains left out).
    fn machine(&self, x: &[f64]) -> Result<MachineFile, CalibrateError> {
        let sets: Vec<String> = self
            .s
            .free
            .iter()
            .zip(x)
            .filter(|(p, _)| gain_axis(&p.key).is_none())
            .map(|(p, v)| format!("{}={v}", p.key))
            .collect();
        with_sets(self.s.machine, Path::new("machine file"), &sets).map_err(|source| {
            CalibrateError::Machine {
                run: "commissioning".into(),
                source,
            }
        })
    }

    /// The model's log features at each target's speed, gains applied.
    fn model(&self, x: &[f64]) -> Result<Vec<[f64; N]>, CalibrateError> {
        let m = self.machine(x)?;
        let mut gain = [0.0f64; 2];
        for (p, v) in self.s.free.iter().zip(x) {
            if let Some(d) = gain_axis(&p.key) {
                gain[d] = v.ln();
            }
        }
        self.targets
            .par_iter()
            .map(|t| {
                let (ax, ay) = sensor_accel(&m, self.s.state, t.speed_rpm, self.s.probe, &self.s.run)
                    .map_err(|source| CalibrateError::Solve {
                        run: format!("commissioning at {:.1} r/min", t.speed_rpm),
                        source,
                    })?;
                let f = features(
                    &ax,
                    &ay,
                    self.s.run.fs_hz,
                    lines_at(&m, self.s.probe.node, t.speed_rpm),
                );
                let mut l = [0.0; N];
                for (i, v) in l.iter_mut().enumerate() {
                    *v = f.values[i].max(1e-12).ln() + gain[usize::from(of_axis(i, 1))];
                }
                Ok(l)
            })
            .collect()
    }
}

impl Residuals for Fit<'_> {
    type Track = ();
    fn residuals(&self, z: &[f64], _: &()) -> Result<(Vec<f64>, ()), CalibrateError> {
        let x = self.x(z);
        let model = self.model(&x)?;
        let mut r = Vec::new();
        for (t, m) in self.targets.iter().zip(&model) {
            for (i, f) in t.features.iter().enumerate() {
                if let Some((mean, sigma)) = f {
                    r.push((m[i] - mean) / sigma);
                }
            }
        }
        for ((p, v), x0) in self.s.free.iter().zip(&x).zip(&self.s.nominal) {
            r.push((v / x0).ln() / p.prior_log_sigma);
        }
        Ok((r, ()))
    }
}

/// The statistics' view of each parameter at the end point.
fn parameter_states(fit: &Fit<'_>, z: &[f64], x: &[f64]) -> Vec<ParameterState> {
    fit.transforms
        .iter()
        .zip(z)
        .zip(x)
        .map(|((t, z), x)| ParameterState {
            x: *x,
            dx_dz: t.dx_dz(*z),
            at_bound: t.at_bound(*x, *x).is_some(),
            fallback_scale: 1.0,
        })
        .collect()
}

/// Each target's name (feature at speed), in the residuals' order.
fn target_names(targets: &[Target]) -> Vec<String> {
    targets
        .iter()
        .flat_map(|t| {
            t.features
                .iter()
                .enumerate()
                .filter(|(_, f)| f.is_some())
                .map(move |(i, _)| format!("{}@{:.1}", NAMES[i], t.speed_rpm))
        })
        .collect()
}

/// Each free parameter's bounds as a transform, with its nominal value
/// inside them.
fn transforms(s: &Setup<'_>) -> Result<Vec<Transform>, Refusal> {
    s.free
        .iter()
        .zip(&s.nominal)
        .map(|(p, x0)| {
            let t = Transform::new(p.lower, Some(p.upper));
            match t.contains(*x0) {
                true => Ok(t),
                false => Err(Refusal::Model(format!(
                    "`{}` = {x0} is outside its bounds {}..{}",
                    p.key, p.lower, p.upper
                ))),
            }
        })
        .collect()
}

/// Fits the free parameters to the targets; a refusal when the fit does
/// not converge or leaves a declared parameter unidentifiable.
pub fn calibrate(
    s: &Setup<'_>,
    targets: &[Target],
    spec: &CommissioningSpec,
    progress: &dyn Progress,
) -> Result<Calibration, Refusal> {
    let transforms = transforms(s)?;
    let fit = Fit {
        s,
        transforms,
        targets,
    };
    let z0: Vec<f64> = fit
        .transforms
        .iter()
        .zip(&s.nominal)
        .map(|(t, x)| t.to_z(*x))
        .collect();
    let opts = LmOptions {
        max_iterations: spec.max_iterations,
        fd_step: 1e-2,
        difference: Difference::Forward,
        chi2_tolerance: 1e-4,
        step_tolerance: 1e-5,
    };
    let out = minimize(&fit, &z0, (), &opts, progress).map_err(|e| Refusal::Model(e.to_string()))?;
    if !out.stop.converged() {
        return Err(Refusal::NotConverged {
            stop: format!("{:?}", out.stop),
            iterations: out.iterations,
        });
    }
    let x = fit.x(&out.z);
    let data_rows = out.r.len() - s.free.len();
    let st = statistics(
        &out.jacobian,
        &out.r,
        data_rows,
        &parameter_states(&fit, &out.z, &x),
        spec.rcond,
    );
    let relative: Vec<f64> = st.directions.iter().map(|d| d.relative).collect();
    let weak: Vec<String> = s
        .free
        .iter()
        .zip(&st.identifiable)
        .filter(|(_, ok)| !**ok)
        .map(|(p, _)| p.key.clone())
        .collect();
    if !weak.is_empty() {
        return Err(Refusal::Unidentifiable {
            parameters: weak.join(", "),
            relative: relative
                .iter()
                .map(|v| format!("{v:.2e}"))
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    Ok(report(s, targets, &out, &x, &st))
}

/// The calibration's report from the fit's outcome and statistics.
fn report(s: &Setup<'_>, targets: &[Target], out: &LmOutcome<()>, x: &[f64], st: &Statistics) -> Calibration {
    let data_rows = out.r.len() - s.free.len();
    let sum_sq = |r: &[f64]| r[..data_rows].iter().map(|v| v * v).sum::<f64>();
    Calibration {
        parameters: s
            .free
            .iter()
            .enumerate()
            .map(|(j, p)| Fitted {
                key: p.key.clone(),
                nominal: s.nominal[j],
                value: x[j],
                sigma: st.standard_error[j],
                identifiable: st.identifiable[j],
            })
            .collect(),
        singular_values: st.directions.iter().map(|d| d.singular_value).collect(),
        singular_relative: st.directions.iter().map(|d| d.relative).collect(),
        chi2_start: sum_sq(&out.r0),
        chi2: sum_sq(&out.r),
        targets_used: data_rows,
        iterations: out.iterations,
        evaluations: out.evaluations,
        stop: format!("{:?}", out.stop),
        targets: targets.to_vec(),
        residuals: target_names(targets)
            .into_iter()
            .zip(out.r[..data_rows].iter().copied())
            .collect(),
    }
}
