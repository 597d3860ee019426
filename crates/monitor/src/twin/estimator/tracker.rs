//! The drift filters as one state: the clearance grid and the
//! eccentricity's Kalman filter, stepped in plant time.

use super::{ClearanceGrid, Fit, Params};
use serde::{Deserialize, Serialize};

/// The drift filters, in plant time (the windows' own timestamps): clearance
/// on a grid ([`ClearanceGrid`]) with a constant-rate (wear) model whose
/// rate walks by `q[0]` [m/day] over a day; eccentricity with a Kalman
/// filter, a random walk of `q[1]` [m] over a day (it moves in steps, when
/// a roller is reset or worn), both growing with the square root of the
/// time between windows; the eccentricity filter takes
/// the fit's marginal variance and down-weights a fit more than 5 sigma from
/// its prediction. Eccentricity's fits are tight and near Gaussian, which
/// clearance's are not.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tracker {
    pub grid: ClearanceGrid,
    /// Eccentricity [m] and its variance.
    pub e: f64,
    pub pe: f64,
    /// (the wear rate's walk over a day [m/day], the eccentricity's walk
    /// over a day [m]).
    pub q: [f64; 2],
    /// The shared errors' variance of (clearance [m^2], eccentricity
    /// [m^2]) at the last fit ([`crate::twin::shared`]), added to the
    /// filters' own in [`Tracker::sigma`].
    #[serde(default)]
    pub shared: [f64; 2],
}

/// One step of the eccentricity filter, a random walk of `q` since the last:
/// from (e, its variance) and a fit (z, its variance r), the new (e,
/// variance). A fit more than 5 sigma from the prediction is down-weighted
/// (its variance raised to put it at 5 sigma).
pub fn walk_update((e, pe): (f64, f64), (z, r): (f64, f64), q: f64) -> (f64, f64) {
    let pe = pe + q * q;
    let mut r = r;
    let y = z - e;
    if y * y > 25.0 * (pe + r) {
        r *= y * y / (25.0 * (pe + r));
    }
    let k = pe / (pe + r);
    (e + k * y, (1.0 - k) * pe)
}

impl Tracker {
    /// `sigma0`: prior standard deviations of (clearance, eccentricity);
    /// the wear rate's prior is [`super::RATE_PRIOR_PER_DAY`] of clearance's a day.
    /// `c_max_m`: the largest clearance the filter may reach (the map's
    /// upper end: beyond it a window's likelihood is not known).
    pub fn new(start: Params, sigma0: [f64; 2], q: [f64; 2], c_max_m: f64) -> Self {
        Tracker {
            grid: ClearanceGrid::standard(c_max_m, (start.clearance_m, sigma0[0])),
            e: start.eccentricity_m,
            pe: sigma0[1] * sigma0[1],
            q,
            shared: [0.0; 2],
        }
    }

    pub fn params(&self) -> Params {
        Params {
            clearance_m: self.grid.moments().0,
            eccentricity_m: self.e,
        }
    }

    /// The filters' own standard deviations (clearance, eccentricity) [m].
    pub fn filter_sigma(&self) -> [f64; 2] {
        self.sigma_with([0.0; 2])
    }

    /// The filters' standard deviations with the shared errors'
    /// ([`Tracker::shared`]) in quadrature: the estimates' reported sigma.
    pub fn sigma(&self) -> [f64; 2] {
        self.sigma_with(self.shared)
    }

    fn sigma_with(&self, extra: [f64; 2]) -> [f64; 2] {
        let v = [self.grid.moments().1, self.pe];
        std::array::from_fn(|i| (v[i] + extra[i]).max(0.0).sqrt())
    }

    /// Whether a restored state can be used: the grid is this version's
    /// (its steps and rate axis), its size matches its cells, and every
    /// number is finite.
    pub fn is_valid(&self) -> bool {
        self.grid.is_valid()
            && [self.e, self.pe, self.q[0], self.q[1]]
                .iter()
                .all(|v| v.is_finite())
            && self.shared.iter().all(|v| v.is_finite() && *v >= 0.0)
    }

    /// The eccentricity filter's prediction for a window `dt_days` after
    /// the last (mean, sigma) [m].
    pub fn e_belief(&self, dt_days: f64) -> (f64, f64) {
        (
            self.e,
            (self.pe + self.q[1] * self.q[1] * dt_days.max(0.0)).sqrt(),
        )
    }

    /// The clearance filter's mean wear rate [m per day].
    pub fn rate(&self) -> f64 {
        self.grid.moments().2
    }

    /// A window's fit, `dt_days` after the last one's, weighing `weight`
    /// of an independent capture ([`crate::twin::evidence::weight`]: its
    /// log-likelihood times it, its variance over it).
    pub fn update(&mut self, z: &Fit, dt_days: f64, weight: f64) {
        let weight = weight.clamp(crate::twin::evidence::MIN_WEIGHT, 1.0);
        self.grid.predict(self.q[0], dt_days);
        self.grid.update(&z.clearance_loglik, z.c0_m, z.dc_m, weight);
        // Eccentricity: random walk.
        (self.e, self.pe) = walk_update(
            (self.e, self.pe),
            (z.params.eccentricity_m, z.cov[1][1] / weight),
            self.q[1] * dt_days.max(0.0).sqrt(),
        );
    }
}
