//! The result of a calibration, as written to `results.json`: the fitted
//! parameters with standard errors, the correlation matrix, the singular
//! values of the scaled Jacobian with the directions that are not
//! identifiable, and the residual table before and after.

use super::check::{Problem, Unit};
use super::evaluate::Tracked;
use super::lm::{LmOutcome, Stop};
use super::spec::{Prior, Quantity};
use super::stats::Statistics;
use super::transform::{Bound, Transform};
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub converged: bool,
    pub stop: Stop,
    pub iterations: usize,
    pub evaluations: usize,
    pub failed_trials: usize,
    pub chi2_before: f64,
    pub chi2_after: f64,
    /// Residual degrees of freedom: targets + priors - free parameters.
    pub dof: i64,
    /// chi2_after / dof (None without residual degrees of freedom).
    pub reduced_chi2: Option<f64>,
    /// The factor on (JᵀJ)⁻¹: max(1, chi2/dof), or 1 with dof <= 0.
    pub covariance_scale: f64,
    pub chi2_history: Vec<f64>,
    pub parameters: Vec<ParameterOut>,
    pub correlation: Correlation,
    pub singular_values: Vec<SingularOut>,
    /// Parameters the targets do not determine (named by a weak direction).
    pub not_identifiable: Vec<String>,
    pub residuals: Vec<ResidualOut>,
    pub priors: Vec<PriorOut>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ParameterOut {
    pub key: String,
    pub machine_value: f64,
    pub start: f64,
    pub value: f64,
    /// None when the parameter is at a bound or not identifiable.
    pub standard_error: Option<f64>,
    pub at_bound: Option<Bound>,
    pub identifiable: bool,
    pub transform: Transform,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prior: Option<Prior>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Correlation {
    pub keys: Vec<String>,
    /// Row-major; null where a parameter has no standard error.
    pub matrix: Vec<Vec<Option<f64>>>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SingularOut {
    pub value: f64,
    pub relative: f64,
    pub identifiable: bool,
    /// (key, component) of the unit direction over the parameters.
    pub direction: Vec<(String, f64)>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ResidualOut {
    pub target: String,
    pub run: String,
    pub quantity: Quantity,
    /// The unit of measured, sigma, before and after.
    pub unit: Unit,
    pub measured: f64,
    pub sigma: f64,
    pub before: f64,
    pub after: f64,
    /// (model - measured) / sigma.
    pub before_sigmas: f64,
    pub after_sigmas: f64,
    /// For a modal target, the MAC of the tracked mode at the last step.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mac: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct PriorOut {
    pub key: String,
    pub value: f64,
    pub sigma: f64,
    pub before_sigmas: f64,
    pub after_sigmas: f64,
}

/// Builds the report from the problem, the iteration and the statistics.
pub fn build(p: &Problem, lm: &LmOutcome<Vec<Tracked>>, x: &[f64], st: &Statistics) -> Report {
    let keys: Vec<String> = p.parameters.iter().map(|q| q.key.clone()).collect();
    let parameters = p
        .parameters
        .iter()
        .enumerate()
        .map(|(j, q)| ParameterOut {
            key: q.key.clone(),
            machine_value: q.machine_value,
            start: q.start,
            value: x[j],
            standard_error: st.standard_error[j],
            at_bound: q.transform.at_bound(x[j], q.start),
            identifiable: st.identifiable[j],
            transform: q.transform,
            prior: q.prior,
        })
        .collect();
    let residuals = residuals(p, lm);
    let m = p.targets.len();
    let priors = p
        .parameters
        .iter()
        .filter_map(|q| q.prior.map(|pr| (q, pr)))
        .enumerate()
        .map(|(k, (q, pr))| PriorOut {
            key: q.key.clone(),
            value: pr.value,
            sigma: pr.sigma,
            before_sigmas: lm.r0[m + k],
            after_sigmas: lm.r[m + k],
        })
        .collect();
    let singular_values = st
        .directions
        .iter()
        .map(|d| SingularOut {
            value: d.singular_value,
            relative: d.relative,
            identifiable: d.identifiable,
            direction: keys.iter().cloned().zip(d.vector.iter().copied()).collect(),
        })
        .collect();
    Report {
        converged: lm.stop.converged(),
        stop: lm.stop,
        iterations: lm.iterations,
        evaluations: lm.evaluations,
        failed_trials: lm.failed_trials,
        chi2_before: lm.chi2_history[0],
        chi2_after: st.chi2,
        dof: st.dof,
        reduced_chi2: (st.dof > 0).then(|| st.chi2 / st.dof as f64),
        covariance_scale: st.covariance_scale,
        chi2_history: lm.chi2_history.clone(),
        not_identifiable: keys
            .iter()
            .zip(&st.identifiable)
            .filter(|(_, ok)| !**ok)
            .map(|(k, _)| k.clone())
            .collect(),
        parameters,
        correlation: Correlation {
            keys,
            matrix: st.correlation.clone(),
        },
        singular_values,
        residuals,
        priors,
    }
}

/// The residual table: each target before and after, in its unit and in sigmas.
fn residuals(p: &Problem, lm: &LmOutcome<Vec<Tracked>>) -> Vec<ResidualOut> {
    p.targets
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let u = t.unit.si();
            ResidualOut {
                target: t.name.clone(),
                run: p.runs[t.run].name.clone(),
                quantity: t.quantity,
                unit: t.unit,
                measured: t.measured / u,
                sigma: t.sigma / u,
                before: (t.measured + lm.r0[i] * t.sigma) / u,
                after: (t.measured + lm.r[i] * t.sigma) / u,
                before_sigmas: lm.r0[i],
                after_sigmas: lm.r[i],
                mac: match &lm.track[i] {
                    Tracked::Mode { mac, .. } => Some(*mac),
                    _ => None,
                },
            }
        })
        .collect()
}
