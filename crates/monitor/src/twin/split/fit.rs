//! One window pair's fit of (clearance of bearing 1, clearance of bearing 2,
//! eccentricity): the likelihood over a uniform grid of the map's range, as
//! the one-sensor fit (`estimator::fit`) with a second clearance axis. The
//! joint belief ([`super::joint`]) takes it in.
//!
//! Each sensor's features enter with the one-sensor fit's residual:
//! `(ln m - ln p - offset) / sigma`, `sigma^2 = floor^2 + (n/m)^2 +
//! spread^2 + s^2` (s: the sensitivity error at the belief's state), and a feature not above 3 noise levels only as an upper bound.
//! A window of one sensor alone (the other's missing or faulty) is fitted
//! with its features only.
//!
//! The references' absolute errors (`Correction::unresolved`,
//! `FitConfig::absolute`) are not taken: this fit tells the bearings apart
//! by their varying-compliance lines, and compared above the baseline's
//! noise those lines cost it the own model's bearing-1 danger (the
//! estimate's sigma rose from 2.7 to 7.9 um; docs/twin.md).

use super::map::{Slice, SplitParams};
use crate::twin::estimator::{detected, FitConfig, CENSORED_SIGMA, DETECT_SNR};
use crate::twin::features::{Features, N};

/// The fit grid's cells: 2.5 um of clearance, 0.125 mm of eccentricity
/// (0.25 mm held the eccentricity on a node a quarter of a millimetre from
/// the truth on the bearing-1 wear sessions).
const FIT_DC_M: f64 = 2.5e-6;
const FIT_DE_M: f64 = 1.25e-4;

/// One window pair's fit.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitFit {
    /// The window's likelihood at every node of the grid ((c1, c2, e), e
    /// fastest), 1 at the best node, tempered by the Birge ratio.
    pub lik: Vec<f64>,
    pub chi2: f64,
    /// Features that took part uncensored, both sensors.
    pub used: usize,
    /// The Birge ratio `lik` is tempered by: chi^2 / used, at least 1.
    pub birge: f64,
}

impl SplitFit {
    /// The fit weighing `weight` of an independent capture (a power
    /// posterior, [`crate::twin::evidence::weight`]): its likelihood to the
    /// power `weight`, which is its Birge ratio over `weight` (the
    /// members' evidence, [`super::hypothesis::log_evidence`], scales with
    /// it alike).
    pub fn tempered(mut self, weight: f64) -> SplitFit {
        let w = weight.clamp(crate::twin::evidence::MIN_WEIGHT, 1.0);
        if w < 1.0 {
            for l in &mut self.lik {
                *l = l.powf(w);
            }
            self.birge /= w;
        }
        self
    }
}

/// A measured feature as the fit reads it.
#[derive(Clone, Copy)]
enum Obs {
    /// ln of the noise-corrected value, and its relative noise squared.
    Detected(f64, f64),
    /// ln of the detection bound.
    Censored(f64),
}

fn observations(m: &Features) -> [Obs; N] {
    std::array::from_fn(|k| {
        let (v, n) = (m.values[k], m.noise[k].max(1e-9));
        match detected(v, n) {
            Some(mc) => Obs::Detected(mc.ln(), (n / v).powi(2)),
            None => Obs::Censored((DETECT_SNR * n).ln()),
        }
    })
}

/// The fit grid over the map's range: clearance and eccentricity nodes [m].
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    pub cs: Vec<f64>,
    pub es: Vec<f64>,
    pub dc: f64,
    pub de: f64,
}

impl Grid {
    /// Over the range of the map's clearances [um] and eccentricities [m].
    pub fn over(clearance_um: &[f64], eccentricity_m: &[f64]) -> Self {
        let c = clearance_um;
        let (c_lo, c_hi) = (c[0] * 1e-6, c[c.len() - 1] * 1e-6);
        let e = eccentricity_m;
        let (e_lo, e_hi) = (e[0], e[e.len() - 1]);
        let nc = (((c_hi - c_lo) / FIT_DC_M).round() as usize).max(1);
        let ne = (((e_hi - e_lo) / FIT_DE_M).round() as usize).max(1);
        let (dc, de) = ((c_hi - c_lo) / nc as f64, (e_hi - e_lo) / ne as f64);
        Grid {
            cs: (0..=nc).map(|i| c_lo + i as f64 * dc).collect(),
            es: (0..=ne).map(|j| e_lo + j as f64 * de).collect(),
            dc,
            de,
        }
    }

    /// chi^2 at every node ((c1, c2, e), e fastest) and its minimum.
    fn chi2(&self, slice: &Slice, obs: &[Option<[Obs; N]>; 2], cfg: [&FitConfig; 2]) -> (Vec<f64>, f64) {
        let mut chi2 = Vec::with_capacity(self.cs.len() * self.cs.len() * self.es.len());
        let mut best = f64::INFINITY;
        for &c1 in &self.cs {
            for &c2 in &self.cs {
                for &ee in &self.es {
                    let node = slice.at([c1 * 1e6, c2 * 1e6], ee);
                    let mut v = 0.0;
                    for (s, o) in obs.iter().enumerate() {
                        let Some(o) = o else { continue };
                        for k in 0..N {
                            let lp = node.log[s][k] + cfg[s].offset[k];
                            v += match o[k] {
                                Obs::Detected(lm, rel) => {
                                    (lm - lp).powi(2)
                                        / (cfg[s].floor[k].powi(2)
                                            + rel
                                            + node.var[s][k]
                                            + cfg[s].sensitivity_var[k])
                                }
                                Obs::Censored(lb) if lp > lb => ((lp - lb) / CENSORED_SIGMA).powi(2),
                                Obs::Censored(_) => 0.0,
                            };
                        }
                    }
                    best = best.min(v);
                    chi2.push(v);
                }
            }
        }
        (chi2, best)
    }
}

/// Fits one window pair (`m[s]`: sensor s's features, bearing 1's first;
/// None when it has no window) on `grid`. None when no feature is usable.
pub fn fit(grid: &Grid, slice: &Slice, m: [Option<&Features>; 2], cfg: [&FitConfig; 2]) -> Option<SplitFit> {
    let obs: [Option<[Obs; N]>; 2] = m.map(|f| f.map(observations));
    let used = obs
        .iter()
        .flatten()
        .flat_map(|o| o.iter())
        .filter(|o| matches!(o, Obs::Detected(..)))
        .count();
    if used == 0 {
        return None;
    }
    let (chi2, best) = grid.chi2(slice, &obs, cfg);
    let birge = (best / used as f64).max(1.0);
    let lik = chi2.iter().map(|v| (-(v - best) / (2.0 * birge)).exp()).collect();
    Some(SplitFit {
        lik,
        chi2: best,
        used,
        birge,
    })
}

/// The two-bearing fit's shared variance of (clearance 1, clearance 2,
/// eccentricity) [m^2] at the belief's state `at`
/// ([`crate::twin::shared`]): each detected feature of the window pair `m`
/// with its Jacobian on the slice (central differences of 1 um and
/// 0.05 mm inside its range), weighted by its whole error in `cfg[s]`,
/// with `cfg[s]`'s sensitivity variance as its shared one. [0, 0, 0]
/// when the features do not determine all three.
pub fn shared_variance(
    slice: &Slice,
    m: [Option<&Features>; 2],
    cfg: [&FitConfig; 2],
    at: SplitParams,
) -> [f64; 3] {
    let (cs, es) = (&slice.clearance_um, &slice.eccentricity_m);
    let c = at.clearance_m.map(|c| c * 1e6);
    let e = at.eccentricity_m;
    let clamp_c = |v: f64| v.clamp(cs[0], cs[cs.len() - 1]);
    let clamp_e = |v: f64| v.clamp(es[0], es[es.len() - 1]);
    // (lower, upper, scale to m) of each axis.
    let steps = [
        (clamp_c(c[0] - 1.0), clamp_c(c[0] + 1.0), 1e-6),
        (clamp_c(c[1] - 1.0), clamp_c(c[1] + 1.0), 1e-6),
        (clamp_e(e - 5e-5), clamp_e(e + 5e-5), 1.0),
    ];
    if steps.iter().any(|(lo, hi, _)| hi <= lo) {
        return [0.0; 3];
    }
    let here = slice.at(c, e);
    let ends: [[super::map::SliceNode; 2]; 3] = std::array::from_fn(|axis| {
        let (lo, hi, _) = steps[axis];
        let point = |v: f64| match axis {
            0 => slice.at([v, c[1]], e),
            1 => slice.at([c[0], v], e),
            _ => slice.at(c, v),
        };
        [point(lo), point(hi)]
    });
    let mut rows: Vec<([f64; 3], f64, f64)> = Vec::new();
    for (s, f) in m.iter().enumerate() {
        let Some(o) = f.map(observations) else { continue };
        for k in 0..N {
            let Obs::Detected(_, rel) = o[k] else { continue };
            let j = std::array::from_fn(|axis| {
                let (lo, hi, scale) = steps[axis];
                (ends[axis][1].log[s][k] - ends[axis][0].log[s][k]) / ((hi - lo) * scale)
            });
            let s2 = cfg[s].sensitivity_var[k];
            let v = cfg[s].floor[k].powi(2) + rel + here.var[s][k];
            rows.push((j, 1.0 / (v + s2), s2));
        }
    }
    use crate::twin::shared::{shared_covariance, uniform_variance};
    let cap_c = uniform_variance(cs[0], cs[cs.len() - 1]) * 1e-12;
    let cap = [cap_c, cap_c, uniform_variance(es[0], es[es.len() - 1])];
    shared_covariance::<3>(&rows).map_or([0.0; 3], |c| std::array::from_fn(|a| c[a][a].min(cap[a])))
}
