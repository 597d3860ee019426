//! Drift estimation: a weighted least-squares fit of (clearance,
//! eccentricity) to one window's features through the sensitivity map, then
//! filters over the windows: a grid Bayes filter for clearance (its
//! likelihood is far from Gaussian), a Kalman filter for eccentricity.
//!
//! Residual of feature i, in log: `(ln m_i - ln p_i) / sigma_i` with
//! `sigma_i^2 = floor_i^2 + (n_i / m_i)^2 + spread_i^2 + s_i^2` (n_i: the noise under the
//! feature, m_i corrected for it: sqrt(m^2 - n^2); spread_i the model's
//! window-to-window spread; s_i the sensitivity error at the filter's
//! state, [`FitConfig::sensitivity_var`]; p_i the prediction times the commissioning's
//! correction exp(offset_i)). A feature that is not
//! above 3 n_i carries only an upper bound: the residual is zero while the
//! prediction stays below that bound too (a censored observation). The fit
//! is the posterior over a grid of the map's range (see [`fit`]).

use super::features::{Features, N};
use super::map::SensitivityMap;
use super::model::Params;
use serde::{Deserialize, Serialize};

/// A feature not above this many noise levels is not detected: the fit
/// censors it and conformance does not check it.
pub const DETECT_SNR: f64 = 3.0;

mod fit_config;
mod time;
mod tracker;
pub use fit_config::{sensitivity_var, FitConfig, CENSORED_SIGMA};
pub use time::{days_between, spread_over, DAY_S};
pub use tracker::{walk_update, Tracker};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    pub params: Params,
    /// Covariance of (clearance [m], eccentricity [m]).
    pub cov: [[f64; 2]; 2],
    pub chi2: f64,
    /// Features that took part uncensored.
    pub used: usize,
    /// The window's log-likelihood of clearance, marginal over
    /// eccentricity (0 at its maximum), on a uniform grid from `c0_m` in
    /// steps of `dc_m`.
    pub clearance_loglik: Vec<f64>,
    pub c0_m: f64,
    pub dc_m: f64,
}

/// A feature's value corrected for the noise `n` under it,
/// `sqrt(m^2 - n^2)` (at least half of `m`), when it is detected (above
/// [`DETECT_SNR`] noise levels); None when it is not. The fit, the
/// references and the commissioning's baseline all read features so.
pub fn detected(m: f64, n: f64) -> Option<f64> {
    (m > DETECT_SNR * n).then(|| (m * m - n * n).max(0.25 * m * m).sqrt())
}

fn chi2(map: &SensitivityMap, m: &Features, speed: f64, p: Params, cfg: &FitConfig) -> f64 {
    let pred = map.predict(speed, p);
    let mut c = 0.0;
    for i in 0..N {
        let (mv, n) = (m.values[i], m.noise[i].max(1e-9));
        let pv = pred.values[i].max(1e-12) * cfg.offset[i].exp();
        let bound = DETECT_SNR * n;
        let lp = cfg.shifted_ln(i, pv.ln());
        let r = match detected(mv, n) {
            Some(mc) => {
                let v = cfg.floor[i].powi(2) + (n / mv).powi(2) + pred.spread[i].powi(2);
                let s = (v + cfg.sensitivity_var[i]).sqrt();
                (cfg.shifted_ln(i, mc.ln()) - lp) / s
            }
            None if pv > bound => (lp - cfg.shifted_ln(i, bound.ln())) / CENSORED_SIGMA,
            None => 0.0,
        };
        c += r * r;
    }
    c
}

fn used(m: &Features) -> usize {
    (0..N).filter(|&i| m.values[i] > DETECT_SNR * m.noise[i]).count()
}

/// Fits one window. None when no feature is usable.
///
/// The fit is a grid posterior rather than a local minimum: chi^2 on a
/// uniform grid over the map's range (2 um x 0.1 mm cells), weights
/// `exp(-(chi^2 - chi^2_min) / (2 b))` with b the Birge ratio
/// `max(1, chi^2_min / features used)`, and the weighted mean and covariance.
/// The features are nonlinear in clearance (a resonance near 280 Hz, the
/// varying-compliance line rising out of the noise), so chi^2 can have
/// several minima; the posterior spread then says so, where a curvature at
/// one minimum would claim a precision the data do not have.
///
/// `e_belief`: the eccentricity filter's prediction (mean, sigma) [m]. The
/// window's likelihood of clearance is the joint one weighted by it, so
/// that the clearance filter sees the clearances that go with the
/// eccentricity the windows so far support (the two trade off in the
/// support band). The fit's own mean and covariance do not use it: the
/// eccentricity filter would count it twice.
pub fn fit(
    map: &SensitivityMap,
    m: &Features,
    speed_rpm: f64,
    cfg: &FitConfig,
    e_belief: Option<(f64, f64)>,
) -> Option<Fit> {
    let n_used = used(m);
    if n_used == 0 {
        return None;
    }
    let grid = FitGrid::over(map);
    let (mut pts, chi2_min) = grid.chi2(map, m, speed_rpm, cfg);
    let birge = (chi2_min / n_used as f64).max(1.0);
    // Posterior weights (replacing chi^2 in place).
    for p in pts.iter_mut() {
        p.2 = (-(p.2 - chi2_min) / (2.0 * birge)).exp();
    }
    let (params, cov) = grid.moments(&pts);
    Some(Fit {
        params,
        cov,
        chi2: chi2_min,
        used: n_used,
        clearance_loglik: grid.clearance_loglik(&pts, e_belief),
        c0_m: grid.c.0,
        dc_m: grid.cell().0,
    })
}

/// The uniform grid of a fit over the map's range: `nc` cells of about
/// 2 um in clearance, `ne` of about 0.1 mm in eccentricity.
struct FitGrid {
    c: (f64, f64),
    e: (f64, f64),
    nc: usize,
    ne: usize,
}

/// `out[i]`: the weighted mean of `line` about `i` with `kernel` (odd
/// length, centred), renormalised over the part of the kernel inside the
/// line, so that no mass leaves it at its ends (0 where none is inside).
pub fn blur_line(line: &[f64], kernel: &[f64], out: &mut [f64]) {
    let half = (kernel.len() / 2) as isize;
    for (i, o) in out.iter_mut().enumerate() {
        let (mut acc, mut wsum) = (0.0, 0.0);
        for (k, w) in kernel.iter().enumerate() {
            let j = i as isize + k as isize - half;
            if j >= 0 && (j as usize) < line.len() {
                acc += w * line[j as usize];
                wsum += w;
            }
        }
        *o = if wsum > 0.0 { acc / wsum } else { 0.0 };
    }
}

/// A Gaussian kernel of `sigma` cells, cut at 3 sigma (or at `n` cells
/// either side: a kernel wider than the axis only renormalises at its ends).
pub fn gaussian_kernel(sigma: f64, n: usize) -> Vec<f64> {
    let half = (3.0 * sigma).ceil().min(n as f64) as isize;
    (-half..=half)
        .map(|k| (-0.5 * (k as f64 / sigma).powi(2)).exp())
        .collect()
}

/// Renormalises and spreads `share` of the probability uniformly (so that
/// a jump the walk cannot follow still has somewhere to go).
pub fn normalise_with_floor(p: &mut [f64], share: f64) {
    normalise(p);
    let u = share / p.len() as f64;
    p.iter_mut().for_each(|v| *v = (1.0 - share) * *v + u);
}

/// Scales probabilities to sum to 1; uniform when they cannot be (all zero
/// or not finite).
pub fn normalise(p: &mut [f64]) {
    let s: f64 = p.iter().sum();
    if s > 0.0 && s.is_finite() {
        p.iter_mut().for_each(|v| *v /= s);
    } else {
        let u = 1.0 / p.len() as f64;
        p.iter_mut().for_each(|v| *v = u);
    }
}

/// The fit grid's cells [m].
const FIT_DC_M: f64 = 2e-6;
const FIT_DE_M: f64 = 1e-4;

impl FitGrid {
    fn over(map: &SensitivityMap) -> Self {
        let (c, e) = map.range();
        FitGrid {
            c,
            e,
            nc: (((c.1 - c.0) / FIT_DC_M).round() as usize).max(1),
            ne: (((e.1 - e.0) / FIT_DE_M).round() as usize).max(1),
        }
    }

    fn clearance(&self, i: usize) -> f64 {
        self.c.0 + (self.c.1 - self.c.0) * i as f64 / self.nc as f64
    }

    fn eccentricity(&self, j: usize) -> f64 {
        self.e.0 + (self.e.1 - self.e.0) * j as f64 / self.ne as f64
    }

    /// The cell's size (clearance, eccentricity) [m].
    fn cell(&self) -> (f64, f64) {
        (
            (self.c.1 - self.c.0) / self.nc as f64,
            (self.e.1 - self.e.0) / self.ne as f64,
        )
    }

    /// chi^2 at every node (clearance-major: (c, e, chi^2)), and its minimum.
    fn chi2(
        &self,
        map: &SensitivityMap,
        m: &Features,
        speed_rpm: f64,
        cfg: &FitConfig,
    ) -> (Vec<(f64, f64, f64)>, f64) {
        let mut pts = Vec::with_capacity((self.nc + 1) * (self.ne + 1));
        let mut best = f64::INFINITY;
        for i in 0..=self.nc {
            for j in 0..=self.ne {
                let p = Params {
                    clearance_m: self.clearance(i),
                    eccentricity_m: self.eccentricity(j),
                };
                let v = chi2(map, m, speed_rpm, p, cfg);
                if v < best {
                    best = v;
                }
                pts.push((p.clearance_m, p.eccentricity_m, v));
            }
        }
        (pts, best)
    }

    /// The posterior mean and covariance of weighted nodes.
    fn moments(&self, pts: &[(f64, f64, f64)]) -> (Params, [[f64; 2]; 2]) {
        let (mut sw, mut mc, mut me) = (0.0, 0.0, 0.0);
        for &(c, e, w) in pts {
            sw += w;
            mc += w * c;
            me += w * e;
        }
        mc /= sw;
        me /= sw;
        let (mut vcc, mut vee, mut vce) = (0.0, 0.0, 0.0);
        for &(c, e, w) in pts {
            let w = w / sw;
            vcc += w * (c - mc) * (c - mc);
            vee += w * (e - me) * (e - me);
            vce += w * (c - mc) * (e - me);
        }
        // A posterior narrower than a cell is limited by the grid: floor at the
        // variance of a uniform cell.
        let (cell_c, cell_e) = self.cell();
        let cov = [
            [vcc.max(cell_c * cell_c / 12.0), vce],
            [vce, vee.max(cell_e * cell_e / 12.0)],
        ];
        let params = Params {
            clearance_m: mc,
            eccentricity_m: me,
        };
        (params, cov)
    }

    /// The log-likelihood of each clearance node (0 at its maximum): the
    /// weights marginal over eccentricity, each eccentricity column weighted
    /// by the eccentricity belief.
    fn clearance_loglik(&self, pts: &[(f64, f64, f64)], e_belief: Option<(f64, f64)>) -> Vec<f64> {
        let e_weight: Vec<f64> = (0..=self.ne)
            .map(|j| {
                let e = self.eccentricity(j);
                e_belief.map_or(1.0, |(em, es)| (-0.5 * ((e - em) / es.max(1e-9)).powi(2)).exp())
            })
            .collect();
        let mut marginal = vec![0.0; self.nc + 1];
        for (k, &(_, _, w)) in pts.iter().enumerate() {
            marginal[k / (self.ne + 1)] += w * e_weight[k % (self.ne + 1)];
        }
        let top = marginal.iter().cloned().fold(0.0, f64::max).max(1e-300);
        marginal.iter().map(|w| (w / top).max(1e-300).ln()).collect()
    }
}

/// The clearance filter: a grid over (clearance, wear rate per window),
/// with the probability of each cell.
///
/// Why a grid and not a Kalman filter: at small clearance one window's
/// likelihood of clearance has a narrow peak and a long, shallow tail (the
/// support band and the VC line say little above the peak; chi^2 rises by
/// only 3-5 over 40-100 um). A Kalman filter must take each window as a mean
/// and a variance. The mean of such a likelihood sits far up the tail (it
/// read 20 um for a true 10 um), and a filter of those means is biased by as
/// much. Multiplying the likelihoods instead lets the tails die out: five
/// windows that each put the tail 5 chi^2 above the peak put it 25 above.
///
/// - **Predict.** Each cell moves by its rate (a constant-rate wear model);
///   the rate diffuses by `q_rate` per window (white rate changes); a share
///   [`JUMP`] of the probability is spread uniformly, so a step the model
///   does not foresee (a bearing changed, a re-shimmed housing) is found
///   within a few windows.
/// - **Update.** Each cell is weighted by the window's likelihood of its
///   clearance, with a floor of exp(-8) (4 sigma): one wild window can
///   lower a clearance by at most that factor, as the Kalman filter's gate
///   did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClearanceGrid {
    pub c0_m: f64,
    pub dc_m: f64,
    pub nc: usize,
    pub r0_m: f64,
    pub dr_m: f64,
    pub nr: usize,
    /// Probability of each cell, clearance-major.
    pub p: Vec<f64>,
}

/// Share of the probability spread uniformly a day ([`spread_over`]): 1e-6
/// a window at the bundled sessions' 12 h a capture, where it was chosen.
pub const JUMP: f64 = 2e-6;

/// Floor of a window's log-likelihood.
pub const LOGLIK_FLOOR: f64 = -8.0;

impl ClearanceGrid {
    /// Clearance `0..=c_max_m` in steps of `dc_m`, rate `r_min..=r_max`
    /// [m per day] in steps of `dr_m`; Gaussian prior.
    pub fn new(
        c_max_m: f64,
        dc_m: f64,
        rate: (f64, f64, f64),
        prior_c: (f64, f64),
        prior_r_sigma: f64,
    ) -> Self {
        let nc = (c_max_m / dc_m).round() as usize + 1;
        let (r_min, r_max, dr_m) = rate;
        let nr = ((r_max - r_min) / dr_m).round() as usize + 1;
        let mut p = vec![0.0; nc * nr];
        for i in 0..nc {
            let c = i as f64 * dc_m;
            for j in 0..nr {
                let r = r_min + j as f64 * dr_m;
                p[i * nr + j] =
                    (-0.5 * ((c - prior_c.0) / prior_c.1).powi(2) - 0.5 * (r / prior_r_sigma).powi(2)).exp();
            }
        }
        let mut g = ClearanceGrid {
            c0_m: 0.0,
            dc_m,
            nc,
            r0_m: r_min,
            dr_m,
            nr,
            p,
        };
        g.normalise();
        g
    }

    fn normalise(&mut self) {
        normalise(&mut self.p);
    }

    fn clearance(&self, i: usize) -> f64 {
        self.c0_m + i as f64 * self.dc_m
    }

    fn rate(&self, j: usize) -> f64 {
        self.r0_m + j as f64 * self.dr_m
    }

    /// `dt_days` of wear: each cell moves by its rate times the time, the
    /// rate walks by `q_rate` [m/day over a day] times sqrt(dt), and
    /// [`JUMP`] a day is spread uniformly. No time, no change.
    pub fn predict(&mut self, q_rate: f64, dt_days: f64) {
        if dt_days <= 0.0 {
            return;
        }
        let (nc, nr) = (self.nc, self.nr);
        let mut moved = vec![0.0; nc * nr];
        // Move each rate's column by its rate (mass split between the two
        // cells it lands between; kept within the grid at its ends).
        for j in 0..nr {
            let shift = self.rate(j) * dt_days / self.dc_m;
            let (whole, frac) = (shift.floor(), shift - shift.floor());
            for i in 0..nc {
                let v = self.p[i * nr + j];
                if v == 0.0 {
                    continue;
                }
                let to = i as f64 + whole;
                for (t, w) in [(to, 1.0 - frac), (to + 1.0, frac)] {
                    let t = t.clamp(0.0, (nc - 1) as f64) as usize;
                    moved[t * nr + j] += w * v;
                }
            }
        }
        // Rate diffusion: a Gaussian kernel over the rate cells, renormalised
        // at the grid's ends.
        let kernel = gaussian_kernel((q_rate * dt_days.sqrt() / self.dr_m).max(1e-9), nr);
        for i in 0..nc {
            blur_line(
                &moved[i * nr..(i + 1) * nr],
                &kernel,
                &mut self.p[i * nr..(i + 1) * nr],
            );
        }
        normalise_with_floor(&mut self.p, spread_over(JUMP, dt_days));
    }

    /// Weights each cell by a window's likelihood of its clearance, to the
    /// power `weight` (in (0, 1]: the window's share of an independent
    /// capture, [`crate::twin::evidence::weight`]).
    pub fn update(&mut self, loglik: &[f64], c0_m: f64, dc_m: f64, weight: f64) {
        if loglik.is_empty() {
            return;
        }
        let last = loglik.len() - 1;
        for i in 0..self.nc {
            let x = ((self.clearance(i) - c0_m) / dc_m).clamp(0.0, last as f64);
            let k = (x.floor() as usize).min(last.saturating_sub(1));
            let w = x - k as f64;
            let l = if last == 0 {
                loglik[0]
            } else {
                (1.0 - w) * loglik[k] + w * loglik[k + 1]
            };
            let f = (weight * l).max(LOGLIK_FLOOR).exp();
            for j in 0..self.nr {
                self.p[i * self.nr + j] *= f;
            }
        }
        self.normalise();
    }

    /// Posterior mean and variance of clearance [m, m^2], and the mean rate
    /// [m per window].
    pub fn moments(&self) -> (f64, f64, f64) {
        let (mut m, mut m2, mut r) = (0.0, 0.0, 0.0);
        for i in 0..self.nc {
            let c = self.clearance(i);
            for j in 0..self.nr {
                let v = self.p[i * self.nr + j];
                m += v * c;
                m2 += v * c * c;
                r += v * self.rate(j);
            }
        }
        (m, (m2 - m * m).max(0.0), r)
    }
}

/// The clearance grid: 0.5 um steps up to the map's largest clearance,
/// wear rates of -2 to +12 um a day in 0.5 um a day steps (the -1 to +6 um
/// a window of the bundled sessions' 12 h a capture, where they were
/// chosen; +12 um a day wears 10 to 85 um in under a week).
const GRID_DC_M: f64 = 0.5e-6;
pub const GRID_RATE: (f64, f64, f64) = (-2e-6, 12e-6, 0.5e-6);

/// The wear rate's prior sigma as a share of the clearance prior's a day:
/// the clearance prior's sigma over 5 days (a tenth of it a window at 12 h).
pub const RATE_PRIOR_PER_DAY: f64 = 1.0 / 5.0;
/// The most clearance cells a restored grid may have (5 mm at 0.5 um).
const MAX_GRID_CELLS_C: usize = 10_001;
/// The drift filters' prior standard deviations of (clearance,
/// eccentricity) around their starting state [m].
pub const PRIOR_SIGMA_M: [f64; 2] = [30e-6, 1e-3];

impl ClearanceGrid {
    /// The drift filters' grid ([`GRID_DC_M`], [`GRID_RATE`]) up to
    /// `c_max_m`, with a Gaussian prior of clearance (mean, sigma) and of
    /// the wear rate ([`RATE_PRIOR_PER_DAY`] of its sigma a day).
    pub fn standard(c_max_m: f64, prior_c: (f64, f64)) -> Self {
        ClearanceGrid::new(
            c_max_m,
            GRID_DC_M,
            GRID_RATE,
            prior_c,
            prior_c.1 * RATE_PRIOR_PER_DAY,
        )
    }

    /// Whether a restored grid can be used: this version's steps and rate
    /// axis, a size that matches its cells, and finite, non-negative
    /// probabilities.
    pub fn is_valid(&self) -> bool {
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();
        let (r_min, r_max, dr) = GRID_RATE;
        self.nc > 0
            && self.nc <= MAX_GRID_CELLS_C
            && self.nr == ((r_max - r_min) / dr).round() as usize + 1
            && self.nc.checked_mul(self.nr) == Some(self.p.len())
            && same(self.dc_m, GRID_DC_M)
            && same(self.r0_m, r_min)
            && same(self.dr_m, dr)
            && [self.c0_m, self.dc_m, self.r0_m, self.dr_m]
                .iter()
                .all(|v| v.is_finite())
            && self.p.iter().all(|v| v.is_finite() && *v >= 0.0)
    }
}

#[cfg(test)]
mod tests;
