//! The share of an estimate's uncertainty that does not average out over
//! captures: the sensitivity error (docs/twin.md, "The sensitivity
//! error"), which every capture at one state carries alike.
//!
//! The filters multiply the captures' likelihoods as independent, so their
//! variance shrinks with the number of captures; an error the captures
//! share does not. Its covariance on the estimate is propagated through the
//! fit, linearised at the estimate: a weighted least-squares estimate with
//! Jacobian `J` (d ln feature / d parameter) and weights `W` moves by
//! `A d` for a feature error `d`, `A = (J^T W J)^-1 J^T W`, so an error of
//! covariance `S` (diagonal: each feature's `s^2`) puts `A S A^T` on it.
//! The estimates report the filter's variance plus this one: with one
//! capture that counts the error twice (at most a factor sqrt(2) on
//! sigma), with many it is the error the captures cannot remove.

use super::estimator::{detected, sensitivity_var, FitConfig};
use super::features::{Features, N};
use super::map::SensitivityMap;
use super::model::Params;
use nalgebra::{DMatrix, DVector};

/// The one-sensor fit's shared variance of (clearance [m^2], eccentricity
/// [m^2]) at the estimate `at`: each detected feature of the window `m`
/// with its Jacobian on the map (central differences of a fit cell, 2 um
/// and 0.1 mm, inside the map's range), weighted by its whole error in
/// `cfg` and with the sensitivity error `relative` from `reference` to
/// `at` as its shared variance. [0, 0] when the features do not determine
/// both.
pub fn one_sensor(
    map: &SensitivityMap,
    m: &Features,
    speed_rpm: f64,
    cfg: &FitConfig,
    at: Params,
    reference: Params,
    relative: f64,
) -> [f64; 2] {
    let ((c_lo, c_hi), (e_lo, e_hi)) = map.range();
    let predict = |c: f64, e: f64| {
        map.predict(
            speed_rpm,
            Params {
                clearance_m: c,
                eccentricity_m: e,
            },
        )
    };
    let (c0, c1) = (
        (at.clearance_m - 1e-6).max(c_lo),
        (at.clearance_m + 1e-6).min(c_hi),
    );
    let (e0, e1) = (
        (at.eccentricity_m - 5e-5).max(e_lo),
        (at.eccentricity_m + 5e-5).min(e_hi),
    );
    if c1 <= c0 || e1 <= e0 {
        return [0.0; 2];
    }
    let (a, e) = (at.clearance_m, at.eccentricity_m);
    let here = predict(a, e);
    let s2 = sensitivity_var(
        relative,
        &here.ln_values(),
        &predict(reference.clearance_m, reference.eccentricity_m).ln_values(),
    );
    let (lc0, lc1) = (predict(c0, e).ln_values(), predict(c1, e).ln_values());
    let (le0, le1) = (predict(a, e0).ln_values(), predict(a, e1).ln_values());
    let rows: Vec<([f64; 2], f64, f64)> = (0..N)
        .filter_map(|i| {
            let (mv, n) = (m.values[i], m.noise[i].max(1e-9));
            detected(mv, n)?;
            let j = [(lc1[i] - lc0[i]) / (c1 - c0), (le1[i] - le0[i]) / (e1 - e0)];
            let v = cfg.floor[i].powi(2) + (n / mv).powi(2) + here.spread[i].powi(2);
            Some((j, 1.0 / (v + s2[i]), s2[i]))
        })
        .collect();
    let cap = [uniform_variance(c_lo, c_hi), uniform_variance(e_lo, e_hi)];
    shared_covariance::<2>(&rows).map_or([0.0; 2], |c| [c[0][0].min(cap[0]), c[1][1].min(cap[1])])
}

/// The variance of a uniform belief over `[lo, hi]`, `(hi - lo)^2 / 12`:
/// the widest a parameter the map's range bounds can be, and the cap on a
/// shared variance (a linearisation at features that barely determine
/// the parameters can give more).
pub fn uniform_variance(lo: f64, hi: f64) -> f64 {
    (hi - lo).powi(2) / 12.0
}

/// `A S A^T` (above) for `rows`: each used feature's Jacobian row `j`
/// [d ln feature / d parameter], the weight `w` of its whole error
/// (1 / variance, log units) and its shared variance `s2`. None when
/// `J^T W J` is singular (the features do not determine the parameters).
pub fn shared_covariance<const P: usize>(rows: &[([f64; P], f64, f64)]) -> Option<[[f64; P]; P]> {
    if rows.is_empty() {
        return None;
    }
    let j = DMatrix::from_fn(rows.len(), P, |r, c| rows[r].0[c]);
    let w = DVector::from_iterator(rows.len(), rows.iter().map(|r| r.1));
    let s2 = DVector::from_iterator(rows.len(), rows.iter().map(|r| r.2));
    let jtw = j.transpose() * DMatrix::from_diagonal(&w);
    let info = &jtw * &j;
    let a = info.try_inverse()? * jtw;
    let cov = &a * DMatrix::from_diagonal(&s2) * a.transpose();
    let out: [[f64; P]; P] = std::array::from_fn(|r| std::array::from_fn(|c| cov[(r, c)]));
    out.iter().flatten().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_parameter_seen_by_two_equal_features_should_take_half_their_shared_variance() {
        // ln f_i = theta for both: the estimate is their weighted mean, and
        // independent errors of variance 4e-2 each put 4e-2 / 2 on it.
        let cov = shared_covariance::<1>(&[([1.0], 1.0, 4e-2), ([1.0], 1.0, 4e-2)]).unwrap();
        assert!((cov[0][0] - 2e-2).abs() < 1e-15, "{cov:?}");
    }

    #[test]
    fn a_sensitivity_of_two_should_halve_the_parameters_error() {
        // ln f = 2 theta: an error d in ln f moves theta by d / 2, so its
        // variance by a quarter (hand calculation).
        let cov = shared_covariance::<1>(&[([2.0], 3.0, 0.09)]).unwrap();
        assert!((cov[0][0] - 0.09 / 4.0).abs() < 1e-15, "{cov:?}");
    }

    #[test]
    fn the_weights_should_choose_how_much_of_each_error_reaches_the_estimate() {
        // Two features of one parameter, weights 3 and 1: theta = (3 f1 +
        // f2) / 4, so a shared error only in f2 (variance 0.16) reaches it
        // as 0.16 / 16.
        let cov = shared_covariance::<1>(&[([1.0], 3.0, 0.0), ([1.0], 1.0, 0.16)]).unwrap();
        assert!((cov[0][0] - 0.01).abs() < 1e-15, "{cov:?}");
    }

    #[test]
    fn a_uniform_belief_over_twelve_should_have_variance_twelve() {
        assert!((uniform_variance(0.0, 12.0) - 12.0).abs() < 1e-12);
    }

    #[test]
    fn two_parameters_one_feature_should_be_refused() {
        assert!(shared_covariance::<2>(&[([1.0, 1.0], 1.0, 0.1)]).is_none());
        assert!(shared_covariance::<2>(&[]).is_none());
    }

    #[test]
    fn two_parameters_should_match_the_hand_inverse() {
        // J = [[1, 0], [1, 1]], W = I: A = J^-1 = [[1, 0], [-1, 1]]; S =
        // diag(a, b) gives A S A^T = [[a, -a], [-a, a + b]].
        let (a, b) = (0.04, 0.09);
        let cov = shared_covariance::<2>(&[([1.0, 0.0], 1.0, a), ([1.0, 1.0], 1.0, b)]).unwrap();
        let want = [[a, -a], [-a, a + b]];
        for r in 0..2 {
            for c in 0..2 {
                assert!((cov[r][c] - want[r][c]).abs() < 1e-12, "{cov:?}");
            }
        }
    }
}
