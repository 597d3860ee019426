//! The joint belief over (clearance of bearing 1, clearance of bearing 2,
//! eccentricity) on the fit's grid.
//!
//! The two bearings' clearance filters and the eccentricity filter each keep
//! one variable. Fed with marginals weighted by each other's beliefs alone
//! (mean field), they lost the correlation between the variables: the mesh
//! lines fall with bearing 1's clearance and with the eccentricity alike,
//! so the posterior is a ridge in (c1, e). On foreign plant A's bearing-1
//! wear the single windows' fits ended at c1 = 67-72 um (truth 75), but
//! the mean-field filters settled at 57 um with the eccentricity pinned
//! 0.25 mm low, each holding the other in place.
//!
//! This belief keeps the correlation: a random walk on every axis, a small
//! uniform floor (a jump the walk cannot follow still has somewhere to
//! go), and each window's likelihood multiplied in. The estimates are its
//! marginals. With it, plant A's bearing-1 wear reads 72 um and the
//! eccentricity 0.10029 m (docs/twin.md, "Clearance per bearing").

use serde::{Deserialize, Serialize};

/// The share of the belief spread uniformly at each prediction.
const FLOOR: f64 = 1e-4;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointBelief {
    /// Nodes on each axis (clearance of bearing 1, of bearing 2,
    /// eccentricity).
    pub n: [usize; 3],
    /// Probabilities, the last axis fastest; they sum to 1.
    pub p: Vec<f64>,
}

fn gauss(x: f64, m: f64, s: f64) -> f64 {
    (-0.5 * ((x - m) / s.max(1e-12)).powi(2)).exp()
}

/// A Gaussian blur of `sigma` cells along one axis of an array of `dims`
/// (the last fastest), renormalised at the ends (mass does not leave the
/// grid).
fn blur(p: &mut [f64], dims: [usize; 3], axis: usize, sigma: f64) {
    let n = dims[axis];
    if sigma < 1e-3 || n < 2 {
        return;
    }
    let kernel = crate::twin::estimator::gaussian_kernel(sigma, n);
    let stride: usize = dims[axis + 1..].iter().product();
    let lines = p.len() / n;
    let (mut line, mut out) = (vec![0.0; n], vec![0.0; n]);
    for l in 0..lines {
        // The first element of line l along `axis`.
        let base = (l / stride) * stride * n + l % stride;
        for (i, v) in line.iter_mut().enumerate() {
            *v = p[base + i * stride];
        }
        crate::twin::estimator::blur_line(&line, &kernel, &mut out);
        for (i, v) in out.iter().enumerate() {
            p[base + i * stride] = *v;
        }
    }
}

impl JointBelief {
    /// A Gaussian prior (mean, sigma) on each axis, whose nodes are `axes`.
    pub fn new(axes: [&[f64]; 3], prior: [(f64, f64); 3]) -> Self {
        let n = axes.map(<[f64]>::len);
        let mut p = Vec::with_capacity(n.iter().product());
        for &a in axes[0] {
            for &b in axes[1] {
                for &c in axes[2] {
                    p.push(
                        gauss(a, prior[0].0, prior[0].1)
                            * gauss(b, prior[1].0, prior[1].1)
                            * gauss(c, prior[2].0, prior[2].1),
                    );
                }
            }
        }
        let mut b = JointBelief { n, p };
        b.normalise();
        b
    }

    fn normalise(&mut self) {
        crate::twin::estimator::normalise(&mut self.p);
    }

    /// Of this grid's size, finite, non-negative and not empty.
    pub fn is_valid(&self, n: [usize; 3]) -> bool {
        self.n == n
            && self.p.len() == n.iter().product::<usize>()
            && self.p.iter().all(|v| v.is_finite() && *v >= 0.0)
            && self.p.iter().sum::<f64>() > 0.0
    }

    /// One window's random walk: the walks' standard deviations in cells,
    /// per axis.
    pub fn predict(&mut self, walk_cells: [f64; 3]) {
        for (axis, w) in walk_cells.into_iter().enumerate() {
            blur(&mut self.p, self.n, axis, w);
        }
        crate::twin::estimator::normalise_with_floor(&mut self.p, FLOOR);
    }

    /// Multiplies a window's likelihood in.
    pub fn update(&mut self, lik: &[f64]) {
        for (p, l) in self.p.iter_mut().zip(lik) {
            *p *= l;
        }
        self.normalise();
    }

    /// The marginal mean and variance along `axis`, whose nodes are `nodes`.
    pub fn marginal(&self, axis: usize, nodes: &[f64]) -> (f64, f64) {
        let stride: usize = self.n[axis + 1..].iter().product();
        let mut m = vec![0.0; self.n[axis]];
        for (at, p) in self.p.iter().enumerate() {
            m[(at / stride) % self.n[axis]] += p;
        }
        let mean: f64 = m.iter().zip(nodes).map(|(w, x)| w * x).sum();
        let var: f64 = m.iter().zip(nodes).map(|(w, x)| w * (x - mean).powi(2)).sum();
        (mean, var)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nodes(n: usize, d: f64) -> Vec<f64> {
        (0..n).map(|i| i as f64 * d).collect()
    }

    #[test]
    fn a_blur_should_keep_the_mass_and_spread_a_point_by_its_sigma() {
        let (cs, es) = (nodes(41, 1.0), nodes(9, 1.0));
        let mut b = JointBelief::new([&cs, &cs, &es], [(20.0, 1e-6), (20.0, 1e-6), (4.0, 1e-6)]);
        b.predict([2.0, 2.0, 0.0]);
        let total: f64 = b.p.iter().sum();
        assert!((total - 1.0).abs() < 1e-12, "{total}");
        // The c1 marginal's variance: the kernel's (a Gaussian of sigma 2
        // cut at 3 sigma, 6 cells), plus the floor's.
        let mut m1 = vec![0.0; 41];
        for (at, p) in b.p.iter().enumerate() {
            m1[at / (41 * 9)] += p;
        }
        let var: f64 = m1
            .iter()
            .enumerate()
            .map(|(i, w)| w * (i as f64 - 20.0).powi(2))
            .sum();
        let w: Vec<f64> = (-6..=6).map(|k| gauss(k as f64, 0.0, 2.0)).collect();
        let kernel = (-6..=6).zip(&w).map(|(k, w)| (k * k) as f64 * w).sum::<f64>() / w.iter().sum::<f64>();
        let floor = FLOOR * (0..41).map(|i| (i as f64 - 20.0).powi(2)).sum::<f64>() / 41.0;
        assert!((var - (kernel * (1.0 - FLOOR) + floor)).abs() < 1e-9, "{var}");
        assert!((kernel - 4.0).abs() < 0.1, "{kernel}");
    }

    /// A ridge: the likelihood only fixes c1 + 2 e (c1 and e trade, as
    /// bearing 1's clearance and the eccentricity do on the mesh lines).
    /// What the belief knows of e then places c1 on it: e known at 4 puts
    /// c1 at 24 - 8 = 16; e unknown leaves c1 anywhere on the ridge (mean
    /// 16 by symmetry, spread over +-8).
    #[test]
    fn a_ridge_should_be_resolved_by_what_the_belief_knows_of_the_other_variable() {
        let (cs, es) = (nodes(41, 1.0), nodes(9, 1.0));
        let lik: Vec<f64> = (0..41 * 41 * 9)
            .map(|at| {
                let (c1, e) = ((at / (41 * 9)) as f64, (at % 9) as f64);
                gauss(c1 + 2.0 * e, 24.0, 1.0)
            })
            .collect();
        let mut known = JointBelief::new([&cs, &cs, &es], [(20.0, 100.0), (20.0, 100.0), (4.0, 0.3)]);
        known.update(&lik);
        let (m, v) = known.marginal(0, &cs);
        // The likelihood's width (1) and the prior's (2 x 0.3) in quadrature,
        // less the grid's discreteness: 1.36 at most.
        assert!((m - 16.0).abs() < 0.05 && v < 1.4, "{m} {v}");
        let mut free = JointBelief::new([&cs, &cs, &es], [(20.0, 100.0), (20.0, 100.0), (4.0, 100.0)]);
        free.update(&lik);
        let (m, v) = free.marginal(0, &cs);
        // Uniform over 8..24 in steps of 2 (variance 24 less), plus the
        // likelihood's own width of 1.
        assert!((m - 16.0).abs() < 0.05 && v > 20.0 && v < 30.0, "{m} {v}");
        // Bearing 2's clearance is not in the likelihood: its prior stays.
        let (m2, _) = free.marginal(1, &cs);
        assert!((m2 - 20.0).abs() < 0.05, "{m2}");
    }

    #[test]
    fn the_eccentricity_marginal_should_be_the_priors_mean_and_variance() {
        let (cs, es) = (nodes(5, 1.0), nodes(41, 0.1));
        let b = JointBelief::new([&cs, &cs, &es], [(2.0, 1.0), (2.0, 1.0), (2.0, 0.3)]);
        let (m, v) = b.marginal(2, &es);
        assert!((m - 2.0).abs() < 1e-9 && (v - 0.09).abs() < 1e-4, "{m} {v}");
    }
}
