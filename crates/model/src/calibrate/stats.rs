//! Statistics of the fit at its end point, from the weighted Jacobian.
//!
//! The residuals are already weighted (`(model - measured) / sigma`, and
//! `(x - prior) / sigma_prior`), so W is the identity here. Parameters are
//! scaled to `u_j = x_j / s_j` with `s_j = |x_j|` (the range, or 1, if x_j is
//! 0), so the Jacobian `J_u = dr/du` reads "sigmas of residual per 100 %
//! change of the parameter".
//! - **Identifiability**: the singular values of `J_u` over the *targets'*
//!   rows (priors left out: what do the measurements determine?). A
//!   direction whose singular value is below `rcond` times the largest (or
//!   zero) is not identifiable; every parameter with a component of at least
//!   [`NAMED_COMPONENT`] in it is named. (An SVD of J_u itself, padded with
//!   zero rows when there are fewer targets than parameters.) When every
//!   free parameter has a prior, a direction is also identifiable when the
//!   targets' information along it is at least the priors' (`s >= |J_p v|`:
//!   the data at least halve its prior variance), however much stronger
//!   another direction is. The relative test alone is a test of scale: one
//!   very sensitive parameter (a pedestal stiffness that tunes a support
//!   mode) pushed three parameters the data determined to 3-6 % below 1e-2
//!   of the largest and refused a commissioning (docs/twin.md,
//!   "Identifiability").
//! - **Covariance**: `C_u = (J_uᵀ J_u)⁺ × max(1, chi²/dof)` over all rows,
//!   priors included, with `dof = targets + priors - free parameters`; with no
//!   residual degrees of freedom (dof <= 0) the factor is 1: the covariance
//!   then follows from the stated uncertainties alone. The pseudo-inverse
//!   leaves out the same weak directions (below rcond^2 of the largest
//!   eigenvalue and, with a prior on every free parameter, under twice the
//!   priors' part of it), and parameters in them get no standard error.
//!   `C_x = S C_u S`.
//! - A parameter at a bound is held there: it is left out of both (its
//!   column removed) and reported as at the bound, without a standard error.

use nalgebra::{DMatrix, SymmetricEigen};

/// A parameter with at least this component in a weak direction is named
/// as not identifiable.
pub const NAMED_COMPONENT: f64 = 0.25;

/// One singular direction of the scaled Jacobian.
#[derive(Debug, Clone, PartialEq)]
pub struct Direction {
    pub singular_value: f64,
    /// Over the largest singular value.
    pub relative: f64,
    pub identifiable: bool,
    /// Components over the parameters (0 for those at a bound).
    pub vector: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Statistics {
    pub chi2: f64,
    pub dof: i64,
    /// max(1, chi2/dof), or 1 without residual degrees of freedom.
    pub covariance_scale: f64,
    /// Standard error of each parameter in its unit (None: at a bound or not identifiable).
    pub standard_error: Vec<Option<f64>>,
    /// Correlation matrix (None where a standard error is None).
    pub correlation: Vec<Vec<Option<f64>>>,
    /// Descending singular values.
    pub directions: Vec<Direction>,
    pub identifiable: Vec<bool>,
}

/// What the statistics need to know about the parameters at the end point.
pub struct ParameterState {
    pub x: f64,
    /// dx/dz at the end point.
    pub dx_dz: f64,
    pub at_bound: bool,
    /// Used when x is 0.
    pub fallback_scale: f64,
}

/// The statistics from the Jacobian dr/dz `jac` (the first `data_rows`
/// rows are the targets', the rest the priors') and the residuals `r`.
pub fn statistics(
    jac: &DMatrix<f64>,
    r: &[f64],
    data_rows: usize,
    params: &[ParameterState],
    rcond: f64,
) -> Statistics {
    let n = params.len();
    let free: Vec<usize> = (0..n).filter(|&j| !params[j].at_bound).collect();
    let scale: Vec<f64> = params
        .iter()
        .map(|p| if p.x != 0.0 { p.x.abs() } else { p.fallback_scale })
        .collect();
    // J_u over the free parameters.
    let ju = DMatrix::from_fn(jac.nrows(), free.len(), |i, k| {
        let j = free[k];
        jac[(i, j)] / params[j].dx_dz * scale[j]
    });
    let priors = jac.nrows() - data_rows;
    let chi2: f64 = r.iter().map(|v| v * v).sum();
    let dof = data_rows as i64 + priors as i64 - free.len() as i64;
    let covariance_scale = if dof > 0 {
        (chi2 / dof as f64).max(1.0)
    } else {
        1.0
    };
    let data = ju.rows(0, data_rows).into_owned();
    let prior = ju.rows(data_rows, priors).into_owned();
    // The absolute test needs a prior on every free parameter.
    let prior = (0..free.len())
        .all(|k| prior.column(k).iter().any(|v| *v != 0.0))
        .then_some(&prior);
    let directions = singular_directions(&data, (&free, n), prior, rcond);
    let mut identifiable = vec![true; n];
    for d in directions.iter().filter(|d| !d.identifiable) {
        for j in 0..n {
            if d.vector[j].abs() >= NAMED_COMPONENT {
                identifiable[j] = false;
            }
        }
    }
    let prior_part = prior.map(|p| p.transpose() * p);
    let (cov, weak) = pseudo_inverse(&(ju.transpose() * &ju), prior_part.as_ref(), rcond);
    let mut se = vec![None; n];
    for (k, &j) in free.iter().enumerate() {
        if !weak[k] && cov[(k, k)] > 0.0 {
            se[j] = Some(scale[j] * (cov[(k, k)] * covariance_scale).sqrt());
        }
    }
    let mut correlation = vec![vec![None; n]; n];
    for (a, &ja) in free.iter().enumerate() {
        for (b, &jb) in free.iter().enumerate() {
            if se[ja].is_some() && se[jb].is_some() {
                correlation[ja][jb] = Some(cov[(a, b)] / (cov[(a, a)] * cov[(b, b)]).sqrt());
            }
        }
    }
    Statistics {
        chi2,
        dof,
        covariance_scale,
        standard_error: se,
        correlation,
        directions,
        identifiable,
    }
}

/// Eigen-decomposition of a symmetric matrix, eigenvalues descending.
fn eigen_descending(a: &DMatrix<f64>) -> (Vec<f64>, DMatrix<f64>) {
    let e = SymmetricEigen::new(a.clone());
    let mut order: Vec<usize> = (0..a.nrows()).collect();
    order.sort_by(|&i, &j| e.eigenvalues[j].total_cmp(&e.eigenvalues[i]));
    let values = order.iter().map(|&i| e.eigenvalues[i].max(0.0)).collect();
    let vectors = DMatrix::from_fn(a.nrows(), a.nrows(), |r, c| e.eigenvectors[(r, order[c])]);
    (values, vectors)
}

/// The singular directions of `j` (columns = the free parameters), spread
/// back over all `n` parameters. A Jacobian with fewer rows than columns is
/// padded with zero rows, so that its null directions come out too. With
/// `prior` (the priors' rows, one on every free parameter), a direction is
/// identifiable too when its singular value is at least the priors' norm
/// along it.
fn singular_directions(
    j: &DMatrix<f64>,
    (free, n): (&[usize], usize),
    prior: Option<&DMatrix<f64>>,
    rcond: f64,
) -> Vec<Direction> {
    let k = free.len();
    if k == 0 {
        return vec![];
    }
    let mut padded = DMatrix::zeros(j.nrows().max(k), k);
    padded.rows_mut(0, j.nrows()).copy_from(j);
    let svd = padded.svd(false, true);
    let vt = svd.v_t.expect("asked for V");
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let top = svd.singular_values[order[0]];
    order
        .iter()
        .map(|&c| {
            let s = svd.singular_values[c];
            let mut vector = vec![0.0; n];
            for (i, &jf) in free.iter().enumerate() {
                vector[jf] = vt[(c, i)];
            }
            let v = vt.row(c).transpose();
            let over_prior = prior.is_some_and(|p| s > 0.0 && s >= (p * &v).norm());
            Direction {
                singular_value: s,
                relative: if top > 0.0 { s / top } else { 0.0 },
                identifiable: (top > 0.0 && s > rcond * top) || over_prior,
                vector,
            }
        })
        .collect()
}

/// The pseudo-inverse of a symmetric positive semi-definite `a`, leaving out
/// eigenvalues at or below rcond² times the largest (unless, with
/// `prior_part` (the priors' share of `a`), the rest of the eigenvalue is at
/// least the priors' part of it); and which variables have a component of
/// at least [`NAMED_COMPONENT`] in a left-out direction.
fn pseudo_inverse(
    a: &DMatrix<f64>,
    prior_part: Option<&DMatrix<f64>>,
    rcond: f64,
) -> (DMatrix<f64>, Vec<bool>) {
    let n = a.nrows();
    let mut inv = DMatrix::zeros(n, n);
    let mut weak = vec![false; n];
    if n == 0 {
        return (inv, weak);
    }
    let (values, vectors) = eigen_descending(a);
    let top = values[0];
    for (c, &l) in values.iter().enumerate() {
        let v = vectors.column(c);
        let over_prior = prior_part.is_some_and(|p| {
            let q = (v.transpose() * p * v)[(0, 0)];
            l > 0.0 && l >= 2.0 * q
        });
        if (top > 0.0 && l > rcond * rcond * top) || over_prior {
            inv += (v * v.transpose()) / l;
        } else {
            for k in 0..n {
                if v[k].abs() >= NAMED_COMPONENT {
                    weak[k] = true;
                }
            }
        }
    }
    (inv, weak)
}
