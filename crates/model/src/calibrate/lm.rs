//! Levenberg-Marquardt on a residual vector, with a Jacobian by finite
//! differences whose columns are evaluated in parallel (rayon).
//!
//! Marquardt's scaled damping `(JᵀJ + λ diag(JᵀJ)) δ = -Jᵀr` (invariant to
//! the parameters' scales), Nielsen's update of λ (shrink by
//! `max(1/3, 1 - (2ρ - 1)³)` after a step with gain ratio ρ > 0, grow by a
//! doubling factor after a rejected one), and a fresh Jacobian after every
//! accepted step, so the one returned belongs to the returned parameters. A
//! trial whose evaluation fails (a lost line or mode, a solver that does not
//! converge) counts as rejected: the step shrinks.
//!
//! The crate `levenberg-marquardt` (0.15, the newest) was the first choice;
//! it requires nalgebra 0.34 and the workspace has 0.35, so its problem trait
//! cannot take our matrices (docs/calibration.md gives the compiler's
//! message). This is the textbook algorithm, tested in `tests.rs` on
//! problems with known minima.

use super::spec::Difference;
use super::{CalibrateError, Progress};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A residual function of the unbounded parameters `z`, with a state the
/// evaluation carries along (what the targets track).
pub trait Residuals: Sync {
    type Track: Clone + Send + Sync;
    fn residuals(&self, z: &[f64], track: &Self::Track) -> Result<(Vec<f64>, Self::Track), CalibrateError>;
}

#[derive(Debug, Clone, Copy)]
pub struct LmOptions {
    pub max_iterations: usize,
    pub fd_step: f64,
    pub difference: Difference,
    pub chi2_tolerance: f64,
    pub step_tolerance: f64,
}

/// Why the iteration stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stop {
    /// An accepted step lowered chi^2 by less than the tolerance.
    Chi2Tolerance,
    /// The step became smaller than the tolerance.
    StepTolerance,
    /// The gradient is orthogonal to the residual to working precision.
    Gradient,
    /// chi^2 is zero to working precision.
    ExactFit,
    MaxIterations,
    /// No step along the damped direction lowers chi^2.
    NoImprovement,
}

impl Stop {
    pub fn converged(self) -> bool {
        !matches!(self, Stop::MaxIterations | Stop::NoImprovement)
    }
}

#[derive(Debug, Clone)]
pub struct LmOutcome<T> {
    pub z: Vec<f64>,
    /// Residuals at the start and at `z`.
    pub r0: Vec<f64>,
    pub r: Vec<f64>,
    /// The Jacobian dr/dz at `z`.
    pub jacobian: DMatrix<f64>,
    pub track: T,
    pub iterations: usize,
    pub evaluations: usize,
    /// Trial steps whose evaluation failed (rejected).
    pub failed_trials: usize,
    pub stop: Stop,
    /// chi^2 at the start and after each accepted step.
    pub chi2_history: Vec<f64>,
}

fn sum_sq(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// The finite-difference Jacobian dr/dz at `z` (residuals `r`), one column
/// per parameter in parallel. A forward step that fails is taken backward.
pub fn jacobian<P: Residuals>(
    p: &P,
    z: &[f64],
    r: &[f64],
    track: &P::Track,
    h: f64,
    difference: Difference,
    evaluations: &AtomicUsize,
) -> Result<DMatrix<f64>, CalibrateError> {
    let eval = |j: usize, s: f64| {
        let mut zz = z.to_vec();
        zz[j] += s;
        evaluations.fetch_add(1, Ordering::Relaxed);
        p.residuals(&zz, track).map(|(rr, _)| rr)
    };
    let cols: Vec<Result<Vec<f64>, CalibrateError>> = (0..z.len())
        .into_par_iter()
        .map(|j| match difference {
            Difference::Central => {
                let (rp, rm) = (eval(j, h)?, eval(j, -h)?);
                Ok(rp.iter().zip(&rm).map(|(a, b)| (a - b) / (2.0 * h)).collect())
            }
            Difference::Forward => match eval(j, h) {
                Ok(rp) => Ok(rp.iter().zip(r).map(|(a, b)| (a - b) / h).collect()),
                Err(_) => {
                    let rm = eval(j, -h)?;
                    Ok(r.iter().zip(&rm).map(|(a, b)| (a - b) / h).collect())
                }
            },
        })
        .collect();
    let mut jac = DMatrix::zeros(r.len(), z.len());
    for (j, c) in cols.into_iter().enumerate() {
        jac.set_column(j, &DVector::from_vec(c?));
    }
    Ok(jac)
}

/// Solves `(A + λ D) δ = -g` with D = diag(A) floored; None if not positive definite.
fn damped_step(a: &DMatrix<f64>, g: &DVector<f64>, lambda: f64) -> Option<DVector<f64>> {
    let n = a.nrows();
    let top = (0..n).map(|i| a[(i, i)]).fold(0.0f64, f64::max);
    let floor = if top > 0.0 { 1e-12 * top } else { 1.0 };
    let mut m = a.clone();
    for i in 0..n {
        m[(i, i)] += lambda * a[(i, i)].max(floor);
    }
    let ch = m.cholesky()?;
    let d = ch.solve(&(-g));
    d.iter().all(|v| v.is_finite()).then_some(d)
}

/// State of the iteration between steps.
struct Point<T> {
    z: Vec<f64>,
    r: Vec<f64>,
    chi2: f64,
    track: T,
    jac: DMatrix<f64>,
}

/// Minimises `|r(z)|^2` from `z0`; `progress` hears of each accepted step
/// and is finished whatever the outcome.
pub fn minimize<P: Residuals>(
    p: &P,
    z0: &[f64],
    track0: P::Track,
    o: &LmOptions,
    progress: &dyn Progress,
) -> Result<LmOutcome<P::Track>, CalibrateError> {
    progress.start(
        "calibrate: Levenberg-Marquardt iterations",
        o.max_iterations as u64,
    );
    let out = iterate(p, z0, track0, o, progress);
    progress.finish();
    out
}

fn iterate<P: Residuals>(
    p: &P,
    z0: &[f64],
    track0: P::Track,
    o: &LmOptions,
    progress: &dyn Progress,
) -> Result<LmOutcome<P::Track>, CalibrateError> {
    let evals = AtomicUsize::new(1);
    let (r0, track) = p.residuals(z0, &track0)?;
    let jac = jacobian(p, z0, &r0, &track, o.fd_step, o.difference, &evals)?;
    let mut pt = Point {
        z: z0.to_vec(),
        chi2: sum_sq(&r0),
        r: r0.clone(),
        track,
        jac,
    };
    let mut history = vec![pt.chi2];
    let (mut lambda, mut nu) = (f64::NAN, 2.0);
    let (mut iterations, mut failed) = (0, 0);
    let mut stop = Stop::MaxIterations;
    while iterations < o.max_iterations {
        iterations += 1;
        let a = pt.jac.transpose() * &pt.jac;
        let g = pt.jac.transpose() * DVector::from_column_slice(&pt.r);
        if pt.chi2 <= 1e-28 {
            stop = Stop::ExactFit;
            break;
        }
        let cosine = (0..g.len())
            .map(|j| g[j].abs() / (a[(j, j)] * pt.chi2).sqrt().max(f64::MIN_POSITIVE))
            .fold(0.0f64, f64::max);
        if cosine < 1e-10 {
            stop = Stop::Gradient;
            break;
        }
        if lambda.is_nan() {
            lambda = 1e-3;
        }
        match step(p, &mut pt, &a, &g, (&mut lambda, &mut nu), o, &evals, &mut failed)? {
            StepResult::Accepted(rel) => {
                history.push(pt.chi2);
                progress.tick();
                progress.note(&format!(
                    "iteration {iterations}: chi2 {:.6e}, lambda {lambda:.1e}",
                    pt.chi2
                ));
                if rel < o.chi2_tolerance {
                    stop = Stop::Chi2Tolerance;
                    break;
                }
            }
            StepResult::Stop(s) => {
                stop = s;
                break;
            }
        }
    }
    Ok(LmOutcome {
        z: pt.z,
        r0,
        r: pt.r,
        jacobian: pt.jac,
        track: pt.track,
        iterations,
        evaluations: evals.load(Ordering::Relaxed),
        failed_trials: failed,
        stop,
        chi2_history: history,
    })
}

enum StepResult {
    /// Accepted, with the relative decrease of chi^2.
    Accepted(f64),
    Stop(Stop),
}

/// Tries damped steps until one lowers chi^2 (then takes the new Jacobian)
/// or the damping says there is none.
#[allow(clippy::too_many_arguments)]
fn step<P: Residuals>(
    p: &P,
    pt: &mut Point<P::Track>,
    a: &DMatrix<f64>,
    g: &DVector<f64>,
    (lambda, nu): (&mut f64, &mut f64),
    o: &LmOptions,
    evals: &AtomicUsize,
    failed: &mut usize,
) -> Result<StepResult, CalibrateError> {
    for _ in 0..60 {
        let Some(d) = damped_step(a, g, *lambda) else {
            *lambda *= *nu;
            *nu *= 2.0;
            continue;
        };
        let znorm = pt.z.iter().map(|v| v * v).sum::<f64>().sqrt();
        if d.norm() <= o.step_tolerance * (znorm + o.step_tolerance) {
            return Ok(StepResult::Stop(Stop::StepTolerance));
        }
        let zt: Vec<f64> = pt.z.iter().zip(d.iter()).map(|(z, s)| z + s).collect();
        evals.fetch_add(1, Ordering::Relaxed);
        let trial = p.residuals(&zt, &pt.track);
        if trial.is_err() {
            *failed += 1;
        }
        if let Ok((rt, tt)) = trial {
            let chi2t = sum_sq(&rt);
            let predicted = -(2.0 * d.dot(g) + (a * &d).dot(&d));
            let actual = pt.chi2 - chi2t;
            let rho = actual / predicted.max(f64::MIN_POSITIVE);
            if actual > 0.0 && rho > 1e-4 {
                *lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                *nu = 2.0;
                let rel = actual / pt.chi2;
                pt.jac = jacobian(p, &zt, &rt, &tt, o.fd_step, o.difference, evals)?;
                (pt.z, pt.r, pt.chi2, pt.track) = (zt, rt, chi2t, tt);
                return Ok(StepResult::Accepted(rel));
            }
        }
        *lambda *= *nu;
        *nu *= 2.0;
        if *lambda > 1e16 {
            break;
        }
    }
    Ok(StepResult::Stop(Stop::NoImprovement))
}
