//! Drift estimation: a weighted least-squares fit of (clearance,
//! eccentricity) to one window's features through the sensitivity map, then
//! a Kalman filter (random walk) over the windows.
//!
//! Residual of feature i, in log: `(ln m_i - ln p_i) / sigma_i` with
//! `sigma_i^2 = model_floor^2 + (n_i / m_i)^2` (n_i: the noise under the
//! feature, m_i corrected for it: sqrt(m^2 - n^2)). A feature that is not
//! above 3 n_i carries only an upper bound: the residual is zero while the
//! prediction stays below that bound too (a censored observation). The fit
//! is the posterior over a grid of the map's range (see [`fit`]).

use super::features::{Features, N};
use super::map::SensitivityMap;
use super::model::Params;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitConfig {
    /// Relative model-form error of every feature (log units).
    pub model_floor: f64,
    /// Features not above this many noise levels are censored.
    pub detect_snr: f64,
    /// Which features take part (a dead axis drops its features).
    pub use_x: bool,
    pub use_y: bool,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            model_floor: 0.05,
            detect_snr: 3.0,
            use_x: true,
            use_y: true,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    pub params: Params,
    /// Covariance of (clearance [m], eccentricity [m]).
    pub cov: [[f64; 2]; 2],
    pub chi2: f64,
    /// Features that took part uncensored.
    pub used: usize,
}

fn chi2(map: &SensitivityMap, m: &Features, speed: f64, p: Params, cfg: &FitConfig) -> f64 {
    let pred = map.predict(speed, p);
    let mut c = 0.0;
    for i in 0..N {
        let axis_ok = if i % 2 == 0 { cfg.use_x } else { cfg.use_y };
        if !axis_ok {
            continue;
        }
        let (mv, n, pv) = (m.values[i], m.noise[i].max(1e-9), pred.values[i].max(1e-12));
        let bound = cfg.detect_snr * n;
        let r = if mv > bound {
            let mc = (mv * mv - n * n).max(0.25 * mv * mv).sqrt();
            let s = (cfg.model_floor.powi(2) + (n / mv).powi(2) + pred.spread[i].powi(2)).sqrt();
            (mc.ln() - pv.ln()) / s
        } else if pv > bound {
            (pv.ln() - bound.ln()) / 0.3
        } else {
            0.0
        };
        c += r * r;
    }
    c
}

fn used(m: &Features, cfg: &FitConfig) -> usize {
    (0..N)
        .filter(|&i| {
            (if i % 2 == 0 { cfg.use_x } else { cfg.use_y }) && m.values[i] > cfg.detect_snr * m.noise[i]
        })
        .count()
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
pub fn fit(map: &SensitivityMap, m: &Features, speed_rpm: f64, cfg: &FitConfig) -> Option<Fit> {
    let n_used = used(m, cfg);
    if n_used == 0 {
        return None;
    }
    let ((c0, c1), (e0, e1)) = map.range();
    let nc = (((c1 - c0) / 2e-6).round() as usize).max(1);
    let ne = (((e1 - e0) / 1e-4).round() as usize).max(1);
    let mut pts = Vec::with_capacity((nc + 1) * (ne + 1));
    let mut best = (f64::INFINITY, c0, e0);
    for i in 0..=nc {
        for j in 0..=ne {
            let c = c0 + (c1 - c0) * i as f64 / nc as f64;
            let e = e0 + (e1 - e0) * j as f64 / ne as f64;
            let v = chi2(
                map,
                m,
                speed_rpm,
                Params {
                    clearance_m: c,
                    eccentricity_m: e,
                },
                cfg,
            );
            if v < best.0 {
                best = (v, c, e);
            }
            pts.push((c, e, v));
        }
    }
    let birge = (best.0 / n_used as f64).max(1.0);
    let (mut sw, mut mc, mut me) = (0.0, 0.0, 0.0);
    for &(c, e, v) in &pts {
        let w = (-(v - best.0) / (2.0 * birge)).exp();
        sw += w;
        mc += w * c;
        me += w * e;
    }
    mc /= sw;
    me /= sw;
    let (mut vcc, mut vee, mut vce) = (0.0, 0.0, 0.0);
    for &(c, e, v) in &pts {
        let w = (-(v - best.0) / (2.0 * birge)).exp() / sw;
        vcc += w * (c - mc) * (c - mc);
        vee += w * (e - me) * (e - me);
        vce += w * (c - mc) * (e - me);
    }
    // A posterior narrower than a cell is limited by the grid: floor at the
    // variance of a uniform cell.
    let (cell_c, cell_e) = ((c1 - c0) / nc as f64, (e1 - e0) / ne as f64);
    let cov = [
        [vcc.max(cell_c * cell_c / 12.0), vce],
        [vce, vee.max(cell_e * cell_e / 12.0)],
    ];
    Some(Fit {
        params: Params {
            clearance_m: mc,
            eccentricity_m: me,
        },
        cov,
        chi2: best.0,
        used: n_used,
    })
}

/// The drift filters: clearance with a constant-rate (wear) model, state
/// (c, dc per window) with white rate changes of `q[0]` per window^2;
/// eccentricity with a random walk of `q[1]` per window (it moves in steps,
/// when a roller is reset or worn). Each takes the fit's marginal variance;
/// a fit more than 5 sigma from the prediction is down-weighted, not trusted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tracker {
    /// Clearance [m] and its rate [m per window].
    pub c: [f64; 2],
    pub pc: [[f64; 2]; 2],
    /// Eccentricity [m] and its variance.
    pub e: f64,
    pub pe: f64,
    /// (rate-change std [m/window^2], eccentricity walk std [m/window]).
    pub q: [f64; 2],
    pub updates: u64,
}

impl Tracker {
    pub fn new(start: Params, sigma0: [f64; 2], q: [f64; 2]) -> Self {
        Tracker {
            c: [start.clearance_m, 0.0],
            pc: [[sigma0[0] * sigma0[0], 0.0], [0.0, (sigma0[0] / 10.0).powi(2)]],
            e: start.eccentricity_m,
            pe: sigma0[1] * sigma0[1],
            q,
            updates: 0,
        }
    }

    pub fn params(&self) -> Params {
        Params {
            clearance_m: self.c[0],
            eccentricity_m: self.e,
        }
    }

    pub fn sigma(&self) -> [f64; 2] {
        [self.pc[0][0].max(0.0).sqrt(), self.pe.max(0.0).sqrt()]
    }

    pub fn update(&mut self, z: &Fit) {
        // Clearance: predict with F = [[1, 1], [0, 1]], Q = q^2 [[1/4, 1/2], [1/2, 1]].
        let q2 = self.q[0] * self.q[0];
        let [c, v] = self.c;
        let p = self.pc;
        let mut pp = [
            [
                p[0][0] + 2.0 * p[0][1] + p[1][1] + q2 / 4.0,
                p[0][1] + p[1][1] + q2 / 2.0,
            ],
            [p[1][0] + p[1][1] + q2 / 2.0, p[1][1] + q2],
        ];
        let mut xp = [c + v, v];
        let mut r = z.cov[0][0];
        let y = z.params.clearance_m - xp[0];
        if y * y > 25.0 * (pp[0][0] + r) {
            r *= y * y / (25.0 * (pp[0][0] + r));
        }
        let s = pp[0][0] + r;
        let k = [pp[0][0] / s, pp[1][0] / s];
        xp[0] += k[0] * y;
        xp[1] += k[1] * y;
        pp = [
            [(1.0 - k[0]) * pp[0][0], (1.0 - k[0]) * pp[0][1]],
            [pp[1][0] - k[1] * pp[0][0], pp[1][1] - k[1] * pp[0][1]],
        ];
        // Clearance cannot be negative.
        xp[0] = xp[0].max(0.0);
        self.c = xp;
        self.pc = pp;
        // Eccentricity: random walk.
        let pe = self.pe + self.q[1] * self.q[1];
        let mut re = z.cov[1][1];
        let ye = z.params.eccentricity_m - self.e;
        if ye * ye > 25.0 * (pe + re) {
            re *= ye * ye / (25.0 * (pe + re));
        }
        let ke = pe / (pe + re);
        self.e += ke * ye;
        self.pe = (1.0 - ke) * pe;
        self.updates += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn z(c: f64, e: f64, sc: f64, se: f64) -> Fit {
        Fit {
            params: Params {
                clearance_m: c,
                eccentricity_m: e,
            },
            cov: [[sc * sc, 0.0], [0.0, se * se]],
            chi2: 0.0,
            used: 8,
        }
    }

    #[test]
    fn the_tracker_should_average_repeated_fits_down_by_root_n() {
        let start = Params {
            clearance_m: 10e-6,
            eccentricity_m: 0.1,
        };
        let mut t = Tracker::new(start, [1.0, 1.0], [0.0, 0.0]);
        for _ in 0..16 {
            t.update(&z(50e-6, 0.1005, 4e-6, 2e-4));
        }
        assert!(
            (t.c[0] - 50e-6).abs() < 1e-9 && (t.e - 0.1005).abs() < 1e-9,
            "{t:?}"
        );
        // Eccentricity: 16 equal measurements give sigma / 4.
        assert!((t.sigma()[1] / 5e-5 - 1.0).abs() < 1e-3, "{:?}", t.sigma());
        // Clearance with a rate state: a straight-line fit of 16 points has
        // sigma_end = sigma sqrt(2 (2n - 1) / (n (n + 1))) = 0.486 sigma.
        assert!(
            (t.sigma()[0] / (4e-6 * 0.4859) - 1.0).abs() < 0.02,
            "{:?}",
            t.sigma()
        );
    }

    #[test]
    fn the_clearance_filter_should_follow_a_wear_ramp_without_lag() {
        let start = Params {
            clearance_m: 10e-6,
            eccentricity_m: 0.1,
        };
        let mut t = Tracker::new(start, [30e-6, 1e-3], [0.3e-6, 0.1e-3]);
        // Exact fits of a ramp of 1.5 um per window: after the filter has
        // learnt the rate, the estimate sits on the ramp.
        for k in 0..40 {
            t.update(&z(10e-6 + 1.5e-6 * k as f64, 0.1, 5e-6, 2e-4));
        }
        let truth = 10e-6 + 1.5e-6 * 39.0;
        assert!((t.c[0] - truth).abs() < 1e-6, "{} vs {truth}", t.c[0]);
        assert!((t.c[1] - 1.5e-6).abs() < 0.1e-6, "rate {}", t.c[1]);
    }
}
