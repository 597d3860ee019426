//! One window pair's fit of (clearance of bearing 1, clearance of bearing 2,
//! eccentricity): the posterior over a uniform grid of the map's range, as
//! the one-sensor fit (`estimator::fit`) with a second clearance axis.
//!
//! Each sensor's features enter with the one-sensor fit's residual:
//! `(ln m - ln p - offset) / sigma`, `sigma^2 = floor^2 + (n/m)^2 +
//! spread^2`, and a feature not above 3 noise levels only as an upper bound.
//! A window of one sensor alone (the other's missing or faulty) is fitted
//! with its features only.

use super::map::Slice;
use crate::twin::estimator::{detected, FitConfig, DETECT_SNR};
use crate::twin::features::{Features, N};

/// The fit grid's cells: 2.5 um of clearance, 0.25 mm of eccentricity.
pub const FIT_DC_M: f64 = 2.5e-6;
const FIT_DE_M: f64 = 2.5e-4;

/// What the filters believe before the window: (mean, sigma) of each
/// bearing's clearance [m] and of the eccentricity [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beliefs {
    pub clearance: [(f64, f64); 2],
    pub eccentricity: (f64, f64),
}

/// One window pair's fit.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitFit {
    /// Each bearing's log-likelihood of its clearance (0 at the maximum),
    /// marginal over the other bearing and the eccentricity weighted by
    /// the filters' beliefs, on the grid `c0_m + i dc_m`.
    pub clearance_loglik: [Vec<f64>; 2],
    pub c0_m: f64,
    pub dc_m: f64,
    /// The eccentricity's posterior mean and variance [m, m^2], marginal
    /// over the clearances weighted by their beliefs (not by the
    /// eccentricity filter's own, which would count it twice).
    pub eccentricity: (f64, f64),
    pub chi2: f64,
    /// Features that took part uncensored, both sensors.
    pub used: usize,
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

fn gauss(x: f64, (m, s): (f64, f64)) -> f64 {
    (-0.5 * ((x - m) / s.max(1e-12)).powi(2)).exp()
}

/// The fit grid over the slice's range: clearance and eccentricity nodes.
struct Grid {
    cs: Vec<f64>,
    es: Vec<f64>,
    dc: f64,
    de: f64,
}

impl Grid {
    fn over(slice: &Slice) -> Self {
        let c = &slice.clearance_um;
        let (c_lo, c_hi) = (c[0] * 1e-6, c[c.len() - 1] * 1e-6);
        let e = &slice.eccentricity_m;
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
                                    (lm - lp).powi(2) / (cfg[s].floor[k].powi(2) + rel + node.var[s][k])
                                }
                                Obs::Censored(lb) if lp > lb => ((lp - lb) / 0.3).powi(2),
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
/// None when it has no window). None when no feature is usable.
pub fn fit(slice: &Slice, m: [Option<&Features>; 2], cfg: [&FitConfig; 2], b: Beliefs) -> Option<SplitFit> {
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
    let grid = Grid::over(slice);
    let (chi2, best) = grid.chi2(slice, &obs, cfg);
    let birge = (best / used as f64).max(1.0);
    let (cs, es) = (&grid.cs, &grid.es);
    let g: [Vec<f64>; 2] = [0, 1].map(|k| cs.iter().map(|&c| gauss(c, b.clearance[k])).collect());
    let ge: Vec<f64> = es.iter().map(|&x| gauss(x, b.eccentricity)).collect();
    let (n1, ne1) = (cs.len(), es.len());
    let mut marg = [vec![0.0; n1], vec![0.0; n1]];
    let (mut sw, mut me, mut me2) = (0.0, 0.0, 0.0);
    for i in 0..n1 {
        for j in 0..n1 {
            for (k, &ee) in es.iter().enumerate() {
                let w = (-(chi2[(i * n1 + j) * ne1 + k] - best) / (2.0 * birge)).exp();
                marg[0][i] += w * g[1][j] * ge[k];
                marg[1][j] += w * g[0][i] * ge[k];
                let we = w * g[0][i] * g[1][j];
                sw += we;
                me += we * ee;
                me2 += we * ee * ee;
            }
        }
    }
    let loglik = marg.map(|v| {
        let top = v.iter().cloned().fold(0.0, f64::max).max(1e-300);
        v.iter().map(|w| (w / top).max(1e-300).ln()).collect::<Vec<f64>>()
    });
    let eccentricity = if sw > 0.0 {
        let mean = me / sw;
        (mean, (me2 / sw - mean * mean).max(grid.de * grid.de / 12.0))
    } else {
        (b.eccentricity.0, b.eccentricity.1.powi(2))
    };
    Some(SplitFit {
        clearance_loglik: loglik,
        c0_m: cs[0],
        dc_m: grid.dc,
        eccentricity,
        chi2: best,
        used,
    })
}
