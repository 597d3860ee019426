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
    /// Clearance nodes per bearing and eccentricity nodes.
    pub nc: usize,
    pub ne: usize,
    /// Probabilities, (c1, c2, e) with e fastest; they sum to 1.
    pub p: Vec<f64>,
}

fn gauss(x: f64, m: f64, s: f64) -> f64 {
    (-0.5 * ((x - m) / s.max(1e-12)).powi(2)).exp()
}

/// A Gaussian blur of `sigma` cells along one axis of a (a, b, c) array
/// (`dims`), renormalised at the ends (mass does not leave the grid).
fn blur(p: &mut [f64], dims: [usize; 3], axis: usize, sigma: f64) {
    if sigma < 1e-3 {
        return;
    }
    let n = dims[axis];
    let half = (3.0 * sigma).ceil().min(n as f64) as isize;
    let kernel: Vec<f64> = (-half..=half).map(|k| gauss(k as f64, 0.0, sigma)).collect();
    let stride = match axis {
        0 => dims[1] * dims[2],
        1 => dims[2],
        _ => 1,
    };
    let lines = p.len() / n;
    let mut line = vec![0.0; n];
    for l in 0..lines {
        // The first element of line l along `axis`.
        let base = (l / stride) * stride * n + l % stride;
        for (i, v) in line.iter_mut().enumerate() {
            *v = p[base + i * stride];
        }
        for i in 0..n {
            let (mut acc, mut wsum) = (0.0, 0.0);
            for (ki, w) in kernel.iter().enumerate() {
                let j = i as isize + ki as isize - half;
                if j >= 0 && (j as usize) < n {
                    acc += w * line[j as usize];
                    wsum += w;
                }
            }
            p[base + i * stride] = acc / wsum;
        }
    }
}

impl JointBelief {
    /// A Gaussian prior on each axis: `cs`, `es` the grid's nodes [m],
    /// (mean, sigma) of the clearances (both bearings) and the eccentricity.
    pub fn new(cs: &[f64], es: &[f64], c: [(f64, f64); 2], e: (f64, f64)) -> Self {
        let (nc, ne) = (cs.len(), es.len());
        let mut p = Vec::with_capacity(nc * nc * ne);
        for &c1 in cs {
            for &c2 in cs {
                for &x in es {
                    p.push(gauss(c1, c[0].0, c[0].1) * gauss(c2, c[1].0, c[1].1) * gauss(x, e.0, e.1));
                }
            }
        }
        let mut b = JointBelief { nc, ne, p };
        b.normalise();
        b
    }

    fn normalise(&mut self) {
        crate::twin::estimator::normalise(&mut self.p);
    }

    /// Of this grid's size, finite, non-negative and not empty.
    pub fn is_valid(&self, nc: usize, ne: usize) -> bool {
        self.nc == nc
            && self.ne == ne
            && self.p.len() == nc * nc * ne
            && self.p.iter().all(|v| v.is_finite() && *v >= 0.0)
            && self.p.iter().sum::<f64>() > 0.0
    }

    /// One window's random walk: `walk_cells` (clearance, eccentricity)
    /// the walks' standard deviations in cells.
    pub fn predict(&mut self, walk_cells: (f64, f64)) {
        let dims = [self.nc, self.nc, self.ne];
        blur(&mut self.p, dims, 0, walk_cells.0);
        blur(&mut self.p, dims, 1, walk_cells.0);
        blur(&mut self.p, dims, 2, walk_cells.1);
        self.normalise();
        let u = FLOOR / self.p.len() as f64;
        self.p.iter_mut().for_each(|v| *v = (1.0 - FLOOR) * *v + u);
    }

    /// Multiplies a window's likelihood in.
    pub fn update(&mut self, lik: &[f64]) {
        for (p, l) in self.p.iter_mut().zip(lik) {
            *p *= l;
        }
        self.normalise();
    }

    /// Bearing `b`'s clearance marginal mean and variance on nodes `cs` [m, m^2].
    pub fn clearance(&self, b: usize, cs: &[f64]) -> (f64, f64) {
        let (nc, ne) = (self.nc, self.ne);
        let mut m = vec![0.0; nc];
        for (at, p) in self.p.iter().enumerate() {
            let i = if b == 0 { at / (nc * ne) } else { (at / ne) % nc };
            m[i] += p;
        }
        let mean: f64 = m.iter().zip(cs).map(|(w, x)| w * x).sum();
        let var: f64 = m.iter().zip(cs).map(|(w, x)| w * (x - mean).powi(2)).sum();
        (mean, var)
    }

    /// The eccentricity's marginal mean and variance on nodes `es` [m, m^2].
    pub fn eccentricity(&self, es: &[f64]) -> (f64, f64) {
        let mut m = vec![0.0; self.ne];
        for (at, p) in self.p.iter().enumerate() {
            m[at % self.ne] += p;
        }
        let mean: f64 = m.iter().zip(es).map(|(w, x)| w * x).sum();
        let var: f64 = m.iter().zip(es).map(|(w, x)| w * (x - mean).powi(2)).sum();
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
        let mut b = JointBelief::new(&cs, &es, [(20.0, 1e-6); 2], (4.0, 1e-6));
        b.predict((2.0, 0.0));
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
        let mut known = JointBelief::new(&cs, &es, [(20.0, 100.0); 2], (4.0, 0.3));
        known.update(&lik);
        let (m, v) = known.clearance(0, &cs);
        // The likelihood's width (1) and the prior's (2 x 0.3) in quadrature,
        // less the grid's discreteness: 1.36 at most.
        assert!((m - 16.0).abs() < 0.05 && v < 1.4, "{m} {v}");
        let mut free = JointBelief::new(&cs, &es, [(20.0, 100.0); 2], (4.0, 100.0));
        free.update(&lik);
        let (m, v) = free.clearance(0, &cs);
        // Uniform over 8..24 in steps of 2 (variance 24 less), plus the
        // likelihood's own width of 1.
        assert!((m - 16.0).abs() < 0.05 && v > 20.0 && v < 30.0, "{m} {v}");
        // Bearing 2's clearance is not in the likelihood: its prior stays.
        let (m2, _) = free.clearance(1, &cs);
        assert!((m2 - 20.0).abs() < 0.05, "{m2}");
    }

    #[test]
    fn the_eccentricity_marginal_should_be_the_priors_mean_and_variance() {
        let (cs, es) = (nodes(5, 1.0), nodes(41, 0.1));
        let b = JointBelief::new(&cs, &es, [(2.0, 1.0); 2], (2.0, 0.3));
        let (m, v) = b.eccentricity(&es);
        assert!((m - 2.0).abs() < 1e-9 && (v - 0.09).abs() < 1e-4, "{m} {v}");
    }
}
