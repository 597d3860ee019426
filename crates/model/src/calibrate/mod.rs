//! Calibration (model updating): fits free machine-file parameters to
//! measured targets by Levenberg-Marquardt on the weighted residuals.
//!
//! Pure, like the rest of the crate: the spec and the machine file come in
//! as text, progress goes out through [`Progress`]; reading files, the clock
//! and drawing are the command line's (`src/cli/calibrate.rs`).
//!
//! - [`spec`]: the spec file's schema (`deny_unknown_fields`);
//! - [`check`]: its checks against the machine file, before any run;
//! - [`transform`]: bounds by reparameterisation (logit, log);
//! - [`evaluate`]: the targets' values from the model, with lines and modes tracked;
//! - [`lm`]: Levenberg-Marquardt with a parallel finite-difference Jacobian;
//! - [`stats`]: covariance, correlation, singular values, identifiability;
//! - [`report`]: the result; [`writer`]: the calibrated machine file.
//!
//! docs/calibration.md describes the spec, the method and its limits.

pub mod check;
mod check_target;
pub mod evaluate;
pub mod lm;
pub mod report;
pub mod spec;
pub mod stats;
pub mod transform;
pub mod writer;

use crate::machine::{format_issues, Issue, MachineError};
use crate::solve::SolveError;
use check::Problem;
use evaluate::{Engine, Tracked};
use spec::{SolverSpec, Spec};
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum CalibrateError {
    #[error("calibration spec {path} has {} error(s):\n{}", issues.len(), format_issues(issues))]
    Spec { path: PathBuf, issues: Vec<Issue> },
    #[error("run `{run}`: the machine file is invalid at these parameter values: {source}")]
    Machine {
        run: String,
        #[source]
        source: MachineError,
    },
    #[error("run `{run}`: {source}")]
    Solve {
        run: String,
        #[source]
        source: SolveError,
    },
    #[error("target `{target}`: {message} (fix: widen band_hz, correct near_hz, or narrow the parameters' bounds)")]
    Lost { target: String, message: String },
    #[error("cannot write the calibrated machine file: {0}")]
    Edit(String),
}

/// Where a calibration reports its progress: its length is `max_iterations`,
/// an upper bound, and `note` carries chi^2 and the damping.
pub use crate::progress::{Progress, Quiet};

/// Parses and checks a spec against the machine file's text; every problem
/// is listed with its key and a fix, before any run.
pub fn prepare(
    spec_text: &str,
    spec_path: &Path,
    machine_text: &str,
    machine_path: &Path,
) -> Result<(Spec, Problem), CalibrateError> {
    let fail = |issues| CalibrateError::Spec {
        path: spec_path.to_path_buf(),
        issues,
    };
    let spec = spec::parse(spec_text).map_err(fail)?;
    let mut issues = check_solver(&spec.solver);
    match check::check(&spec, machine_text, machine_path) {
        Ok(problem) if issues.is_empty() => Ok((spec, problem)),
        Ok(_) => Err(fail(issues)),
        Err(more) => {
            issues.extend(more);
            Err(fail(issues))
        }
    }
}

fn check_solver(s: &SolverSpec) -> Vec<Issue> {
    let mut out = Vec::new();
    let mut need = |ok: bool, key: &str, fix: &str| {
        if !ok {
            out.push(Issue {
                key: format!("solver.{key}"),
                message: "out of range".into(),
                fix: fix.into(),
            });
        }
    };
    need(s.max_iterations >= 1, "max_iterations", "at least 1");
    need(
        s.fd_step > 0.0 && s.fd_step < 0.5,
        "fd_step",
        "between 0 and 0.5, e.g. 1e-3",
    );
    need(s.chi2_tolerance >= 0.0, "chi2_tolerance", ">= 0, e.g. 1e-6");
    need(s.step_tolerance >= 0.0, "step_tolerance", ">= 0, e.g. 1e-7");
    need(
        s.identifiability_rcond > 0.0 && s.identifiability_rcond < 1.0,
        "identifiability_rcond",
        "between 0 and 1, e.g. 1e-3",
    );
    out
}

/// The residual function of the fit: the targets' weighted residuals, then
/// one row per prior, as functions of the transformed parameters.
struct Fit<'a> {
    engine: Engine<'a>,
}

impl Fit<'_> {
    fn x(&self, z: &[f64]) -> Vec<f64> {
        let ps = &self.engine.problem.parameters;
        ps.iter().zip(z).map(|(p, &z)| p.transform.to_x(z)).collect()
    }
}

impl lm::Residuals for Fit<'_> {
    type Track = Vec<Tracked>;
    fn residuals(&self, z: &[f64], track: &Vec<Tracked>) -> Result<(Vec<f64>, Vec<Tracked>), CalibrateError> {
        let x = self.x(z);
        let e = self.engine.evaluate(&x, track)?;
        let p = self.engine.problem;
        let mut r: Vec<f64> = p
            .targets
            .iter()
            .zip(&e.values)
            .map(|(t, v)| (v - t.measured) / t.sigma)
            .collect();
        for (q, &xj) in p.parameters.iter().zip(&x) {
            if let Some(pr) = q.prior {
                r.push((xj - pr.value) / pr.sigma);
            }
        }
        Ok((r, e.track))
    }
}

/// Runs the fit of a checked problem and its statistics.
pub fn calibrate(
    problem: &Problem,
    solver: &SolverSpec,
    machine_text: &str,
    machine_path: &Path,
    progress: &dyn Progress,
) -> Result<report::Report, CalibrateError> {
    let fit = Fit {
        engine: Engine {
            problem,
            machine_text,
            machine_path,
        },
    };
    let z0: Vec<f64> = problem
        .parameters
        .iter()
        .map(|p| p.transform.to_z(p.start))
        .collect();
    let opts = lm::LmOptions {
        max_iterations: solver.max_iterations,
        fd_step: solver.fd_step,
        difference: solver.difference,
        chi2_tolerance: solver.chi2_tolerance,
        step_tolerance: solver.step_tolerance,
    };
    let out = lm::minimize(&fit, &z0, fit.engine.initial_track(), &opts, progress)?;
    let x = fit.x(&out.z);
    let states: Vec<stats::ParameterState> = problem
        .parameters
        .iter()
        .zip(out.z.iter().zip(&x))
        .map(|(p, (&z, &xj))| stats::ParameterState {
            x: xj,
            dx_dz: p.transform.dx_dz(z),
            at_bound: p.transform.at_bound(xj, p.start).is_some(),
            fallback_scale: match p.transform {
                transform::Transform::Logit { lower, upper } => upper - lower,
                transform::Transform::Log { .. } => 1.0,
            },
        })
        .collect();
    let st = stats::statistics(
        &out.jacobian,
        &out.r,
        problem.targets.len(),
        &states,
        solver.identifiability_rcond,
    );
    Ok(report::build(problem, &out, &x, &st))
}

/// The machine file's text with the fitted values of the free keys, each
/// with a comment naming `spec_name`; all else unchanged.
pub fn calibrated_machine(
    machine_text: &str,
    report: &report::Report,
    spec_name: &str,
) -> Result<String, CalibrateError> {
    let changes: Vec<writer::Change> = report
        .parameters
        .iter()
        .map(|p| {
            let how = match (p.at_bound, p.standard_error) {
                (Some(b), _) => format!(
                    "at the {} bound",
                    if b == transform::Bound::Lower {
                        "lower"
                    } else {
                        "upper"
                    }
                ),
                (None, Some(se)) => format!("standard error {se:.2e}"),
                (None, None) => "not identifiable".to_string(),
            };
            writer::Change {
                key: p.key.clone(),
                value: p.value,
                comment: format!(
                    "calibrated by {spec_name}: {} -> {}, {how}",
                    writer::number(p.machine_value),
                    writer::number(p.value)
                ),
            }
        })
        .collect();
    writer::rewrite(machine_text, &changes).map_err(CalibrateError::Edit)
}

#[cfg(test)]
mod tests;
