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
//!
//! Each bearing's clearance also has a wear rate, as the one-sensor
//! filter's (`estimator::ClearanceGrid`): a belief over the same rate
//! nodes (-1 to +6 um per window), kept beside the joint one rather than
//! as two more axes of it (49 x 49 x 17 nodes times 29 x 29 rates would be
//! 34 million). The prediction moves each clearance axis by the rate
//! belief's mixture of shifts before its random walk; the update weighs
//! each rate by how well the previous window's marginal, moved by that
//! rate, predicts this window's (the update's ratio of posterior to
//! predicted marginal: the window's likelihood of that clearance, with
//! the other axes' beliefs taken in). This is the first-order generalised
//! pseudo-Bayes filter (GPB1) of a rate that switches slowly. Without it
//! the belief lagged a 1.55 um-a-window wear by about 10 um in its middle,
//! on the own model too (docs/twin.md, "Why plant D's alert is late").

use serde::{Deserialize, Serialize};

/// The share of the belief spread uniformly a day
/// (`estimator::spread_over`): 1e-4 a window at the bundled sessions' 12 h
/// a capture, where it was chosen.
const FLOOR: f64 = 2e-4;

/// The rate nodes: -2 to +12 um a day in steps of 0.5 um a day, the
/// one-sensor filter's (`estimator::GRID_RATE`).
const RATE: (f64, f64, f64) = crate::twin::estimator::GRID_RATE;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointBelief {
    /// Nodes on each axis (clearance of bearing 1, of bearing 2,
    /// eccentricity).
    pub n: [usize; 3],
    /// Probabilities, the last axis fastest; they sum to 1.
    pub p: Vec<f64>,
    /// Each bearing's wear-rate belief over the [`RATE`] nodes (they sum
    /// to 1). A state saved before the rates is not restored.
    #[serde(default)]
    pub rates: Vec<Vec<f64>>,
    /// The last prediction, until its update (the rates' update compares
    /// the window against the marginal before it, moved by each rate). Not
    /// saved: a window's prediction and update come in one step, so no
    /// saved state lies between them.
    #[serde(skip)]
    pending: Option<Prediction>,
}

/// The rate of rate node `j` [m per day].
fn rate_m(j: usize) -> f64 {
    RATE.0 + j as f64 * RATE.2
}

/// The number of rate nodes.
fn rate_nodes() -> usize {
    ((RATE.1 - RATE.0) / RATE.2).round() as usize + 1
}

/// The moves of one prediction along a clearance axis: the rate belief's
/// mixture of shifts by `rate / dc` cells (each split between the two
/// cells it falls between), as weights of the offsets `lo..lo + w.len()`.
struct Moves {
    lo: isize,
    w: Vec<f64>,
}

impl Moves {
    fn of(rates: &[f64], dc_m: f64) -> Self {
        let shifts = |j: usize| rate_m(j) / dc_m;
        let lo = shifts(0).floor() as isize;
        let hi = shifts(rates.len().saturating_sub(1)).floor() as isize + 1;
        let mut w = vec![0.0; (hi - lo + 1).max(1) as usize];
        for (j, p) in rates.iter().enumerate() {
            let s = shifts(j);
            let (whole, frac) = (s.floor(), s - s.floor());
            let at = (whole as isize - lo) as usize;
            w[at] += p * (1.0 - frac);
            w[at + 1] += p * frac;
        }
        Moves { lo, w }
    }

    /// One rate's shift alone.
    fn one(rate: f64, dc_m: f64) -> Self {
        let s = rate / dc_m;
        let (whole, frac) = (s.floor(), s - s.floor());
        Moves {
            lo: whole as isize,
            w: vec![1.0 - frac, frac],
        }
    }
}

/// Moves `line` by `moves` into `out`: the mass at cell j goes to j + lo +
/// k with weight w[k], kept within the line at its ends.
fn shift(line: &[f64], moves: &Moves, out: &mut [f64]) {
    out.iter_mut().for_each(|v| *v = 0.0);
    let last = line.len() as isize - 1;
    for (j, v) in line.iter().enumerate() {
        if *v == 0.0 {
            continue;
        }
        for (k, w) in moves.w.iter().enumerate() {
            let to = (j as isize + moves.lo + k as isize).clamp(0, last) as usize;
            out[to] += v * w;
        }
    }
}

/// Applies `f` to every line of `p` (dims `dims`, the last fastest) along
/// `axis`: f(line, out), out written back.
fn along(p: &mut [f64], dims: [usize; 3], axis: usize, mut f: impl FnMut(&[f64], &mut [f64])) {
    let n = dims[axis];
    let stride: usize = dims[axis + 1..].iter().product();
    let lines = p.len() / n;
    let (mut line, mut out) = (vec![0.0; n], vec![0.0; n]);
    for l in 0..lines {
        // The first element of line l along `axis`.
        let base = (l / stride) * stride * n + l % stride;
        for (i, v) in line.iter_mut().enumerate() {
            *v = p[base + i * stride];
        }
        f(&line, &mut out);
        for (i, v) in out.iter().enumerate() {
            p[base + i * stride] = *v;
        }
    }
}

fn gauss(x: f64, m: f64, s: f64) -> f64 {
    (-0.5 * ((x - m) / s.max(1e-12)).powi(2)).exp()
}

/// A Gaussian blur of `sigma` cells along one axis of an array of `dims`
/// (the last fastest): each cell the weighted mean of its neighbours over
/// the part of the kernel inside the grid (`estimator::blur_line`). It does
/// not keep the mass exactly near the ends (a point on the last cell keeps
/// 0.89 of it at sigma 1); the prediction renormalises after it.
fn blur(p: &mut [f64], dims: [usize; 3], axis: usize, sigma: f64) {
    if sigma < 1e-3 || dims[axis] < 2 {
        return;
    }
    let kernel = crate::twin::estimator::gaussian_kernel(sigma, dims[axis]);
    along(p, dims, axis, |line, out| {
        crate::twin::estimator::blur_line(line, &kernel, out)
    });
}

/// The rate belief's prior: a Gaussian centred on no wear, with a standard
/// deviation of the clearance prior's over 5 days (6 um a day), the
/// one-sensor filter's (`estimator::RATE_PRIOR_PER_DAY`). Cut to the
/// -2..+12 um nodes its mean is +3.2 um a day, so a fresh belief drifts up
/// until the windows have taught it the rate (a few windows: the test
/// `a_steady_clearance_should_learn_no_wear_rate`), as the one-sensor
/// filter does.
const RATE_PRIOR_SIGMA_M: f64 =
    crate::twin::estimator::PRIOR_SIGMA_M[0] * crate::twin::estimator::RATE_PRIOR_PER_DAY;

/// The share of each rate belief spread uniformly a day (the one-sensor
/// filter's `JUMP`).
const RATE_FLOOR: f64 = crate::twin::estimator::JUMP;

/// What the last prediction did, for the rates' update.
#[derive(Debug, Clone, PartialEq)]
struct Prediction {
    /// Each bearing's clearance marginal before it.
    before: [Vec<f64>; 2],
    /// The moves' cell [m] (the clearance cell over the time step) and
    /// each bearing's walk [cells].
    dc_m: f64,
    walk: [f64; 2],
    /// The share spread uniformly in this prediction.
    floor: f64,
}

impl JointBelief {
    /// A Gaussian prior (mean, sigma) on each axis, whose nodes are `axes`;
    /// each bearing's wear rate at its prior ([`RATE_PRIOR_SIGMA_M`]).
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
        let mut rate: Vec<f64> = (0..rate_nodes())
            .map(|j| gauss(rate_m(j), 0.0, RATE_PRIOR_SIGMA_M))
            .collect();
        crate::twin::estimator::normalise(&mut rate);
        let mut b = JointBelief {
            n,
            p,
            rates: vec![rate.clone(), rate],
            pending: None,
        };
        b.normalise();
        b
    }

    fn normalise(&mut self) {
        crate::twin::estimator::normalise(&mut self.p);
    }

    /// Of this grid's size and this version's rates, finite, non-negative
    /// and not empty.
    pub fn is_valid(&self, n: [usize; 3]) -> bool {
        let sound = |p: &[f64]| p.iter().all(|v| v.is_finite() && *v >= 0.0) && p.iter().sum::<f64>() > 0.0;
        self.n == n
            && self.p.len() == n.iter().product::<usize>()
            && sound(&self.p)
            && self.rates.len() == 2
            && self.rates.iter().all(|r| r.len() == rate_nodes() && sound(r))
    }

    /// `dt_days` of prediction: each bearing's clearance moved by its wear
    /// rate's belief times the time (the rates walking by `q_rate_m` [m/day]
    /// over a day, times sqrt(dt)), then a random walk of `walk_cells`
    /// standard deviations per axis (already scaled to the time). `dc_m` is
    /// the clearance axes' cell [m]. No time, no prediction: the next
    /// update takes the window in without learning a rate from it.
    pub fn predict(&mut self, walk_cells: [f64; 3], dc_m: f64, q_rate_m: f64, dt_days: f64) {
        self.pending = None;
        if dt_days <= 0.0 {
            return;
        }
        // The moves are in cells of `dc_m / dt` (a rate of one cell a day
        // moves dt cells). A cell under a nanometre would make the moves'
        // kernel thousands of cells long: no grid of the maps' is near it.
        let move_cell = dc_m / dt_days;
        let rated = self.rates.len() == 2 && dc_m.is_finite() && dc_m >= 1e-9 && move_cell.is_finite();
        let before = rated.then(|| [self.marginal_of(0), self.marginal_of(1)]);
        if rated {
            let sigma = q_rate_m * dt_days.sqrt() / RATE.2;
            let kernel = crate::twin::estimator::gaussian_kernel(sigma.max(1e-9), rate_nodes());
            let floor = crate::twin::estimator::spread_over(RATE_FLOOR, dt_days);
            for r in &mut self.rates {
                let old = r.clone();
                crate::twin::estimator::blur_line(&old, &kernel, r);
                crate::twin::estimator::normalise_with_floor(r, floor);
            }
            for axis in 0..2 {
                let moves = Moves::of(&self.rates[axis], move_cell);
                along(&mut self.p, self.n, axis, |line, out| shift(line, &moves, out));
            }
        }
        for (axis, w) in walk_cells.into_iter().enumerate() {
            blur(&mut self.p, self.n, axis, w);
        }
        let floor = crate::twin::estimator::spread_over(FLOOR, dt_days);
        crate::twin::estimator::normalise_with_floor(&mut self.p, floor);
        self.pending = before.map(|before| Prediction {
            before,
            dc_m: move_cell,
            walk: [walk_cells[0], walk_cells[1]],
            floor,
        });
    }

    /// Multiplies a window's likelihood in, and weighs each bearing's wear
    /// rates by how well each would have predicted it.
    pub fn update(&mut self, lik: &[f64]) {
        let pending = self.pending.take();
        let predicted = pending
            .as_ref()
            .map(|_| [self.marginal_of(0), self.marginal_of(1)]);
        for (p, l) in self.p.iter_mut().zip(lik) {
            *p *= l;
        }
        self.normalise();
        if let (Some(pr), Some(predicted)) = (pending, predicted) {
            for (axis, predicted) in predicted.iter().enumerate() {
                let post = self.marginal_of(axis);
                // The window's likelihood of this bearing's clearance, the
                // other axes' beliefs taken in.
                let l: Vec<f64> = post
                    .iter()
                    .zip(predicted)
                    .map(|(a, b)| if *b > 1e-300 { a / b } else { 0.0 })
                    .collect();
                let each = rate_likelihoods(&pr.before[axis], &l, pr.dc_m, pr.walk[axis], pr.floor);
                for (r, e) in self.rates[axis].iter_mut().zip(each) {
                    *r *= e;
                }
                crate::twin::estimator::normalise(&mut self.rates[axis]);
            }
        }
    }

    /// The marginal probabilities along `axis`.
    fn marginal_of(&self, axis: usize) -> Vec<f64> {
        let stride: usize = self.n[axis + 1..].iter().product();
        let mut m = vec![0.0; self.n[axis]];
        for (at, p) in self.p.iter().enumerate() {
            m[(at / stride) % self.n[axis]] += p;
        }
        m
    }

    /// The marginal mean and variance along `axis`, whose nodes are `nodes`.
    pub fn marginal(&self, axis: usize, nodes: &[f64]) -> (f64, f64) {
        let m = self.marginal_of(axis);
        let mean: f64 = m.iter().zip(nodes).map(|(w, x)| w * x).sum();
        let var: f64 = m.iter().zip(nodes).map(|(w, x)| w * (x - mean).powi(2)).sum();
        (mean, var)
    }

    /// Each bearing's mean wear rate [m per day].
    pub fn rate(&self, bearing: usize) -> f64 {
        self.rates
            .get(bearing)
            .map_or(0.0, |r| r.iter().enumerate().map(|(j, p)| p * rate_m(j)).sum())
    }
}

/// The chance of a window at each rate node: the marginal `before` the
/// prediction, moved by that rate alone and walked by `walk` cells (with
/// the prediction's `floor`), against the window's likelihood `l` of each
/// clearance node. `dc_m` is the moves' cell (the clearance cell over the
/// time step).
fn rate_likelihoods(before: &[f64], l: &[f64], dc_m: f64, walk: f64, floor: f64) -> Vec<f64> {
    let n = before.len();
    let kernel = (walk >= 1e-3).then(|| crate::twin::estimator::gaussian_kernel(walk, n));
    let (mut moved, mut walked) = (vec![0.0; n], vec![0.0; n]);
    (0..rate_nodes())
        .map(|j| {
            shift(before, &Moves::one(rate_m(j), dc_m), &mut moved);
            match &kernel {
                Some(k) => crate::twin::estimator::blur_line(&moved, k, &mut walked),
                None => walked.copy_from_slice(&moved),
            }
            let u = floor / n as f64;
            l.iter()
                .zip(&walked)
                .map(|(l, m)| l * ((1.0 - floor) * m + u))
                .sum()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Half a day: the bundled sessions' 12 h a capture, at which every
    /// figure below is the per-window one it was written for.
    const HALF_DAY: f64 = 0.5;

    /// The default wear-rate walk over a day (0.3 um a window at 12 h).
    const Q_RATE: f64 = 0.6e-6 * std::f64::consts::SQRT_2;

    fn nodes(n: usize, d: f64) -> Vec<f64> {
        (0..n).map(|i| i as f64 * d).collect()
    }

    #[test]
    fn a_blur_should_keep_the_mass_and_spread_a_point_by_its_sigma() {
        let (cs, es) = (nodes(41, 1.0), nodes(9, 1.0));
        let mut b = JointBelief::new([&cs, &cs, &es], [(20.0, 1e-6), (20.0, 1e-6), (4.0, 1e-6)]);
        // The walk alone: no wear rate moves the point.
        b.rates.clear();
        b.predict([2.0, 2.0, 0.0], 1.0, 0.0, HALF_DAY);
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
        let share = crate::twin::estimator::spread_over(FLOOR, HALF_DAY);
        let floor = share * (0..41).map(|i| (i as f64 - 20.0).powi(2)).sum::<f64>() / 41.0;
        assert!((var - (kernel * (1.0 - share) + floor)).abs() < 1e-9, "{var}");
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

    /// The mixture of shifts: rates of 2.5 and 6 um a day, half each, are
    /// 0.5 and 1.2 cells of 2.5 um over half a day (a move cell of 5 um). A
    /// point moves half of a half to its own cell and to the next (0.25
    /// each), and of the other half 0.8 to the next and 0.2 to the one
    /// after: 0.25, 0.65, 0.1. A rate of -2 um a day (-0.4 cells) moves 0.4
    /// of it a cell down and keeps 0.6. At either end of the line the mass
    /// stays on the end cell.
    #[test]
    fn the_moves_should_split_each_rates_shift_between_its_two_cells() {
        let dc = 2.5e-6 / HALF_DAY;
        let j = |r: f64| ((r - RATE.0) / RATE.2).round() as usize;
        let mut rates = vec![0.0; rate_nodes()];
        rates[j(2.5e-6)] = 0.5;
        rates[j(6.0e-6)] = 0.5;
        let point = |at: usize| {
            let mut line = vec![0.0; 9];
            line[at] = 1.0;
            line
        };
        let mut out = vec![0.0; 9];
        shift(&point(4), &Moves::of(&rates, dc), &mut out);
        for (at, w) in [(4, 0.25), (5, 0.65), (6, 0.1)] {
            assert!((out[at] - w).abs() < 1e-12, "{out:?}");
        }
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        shift(&point(8), &Moves::of(&rates, dc), &mut out);
        assert!((out[8] - 1.0).abs() < 1e-12, "{out:?}");
        let mut down = vec![0.0; rate_nodes()];
        down[j(-2e-6)] = 1.0;
        shift(&point(4), &Moves::of(&down, dc), &mut out);
        assert!(
            (out[3] - 0.4).abs() < 1e-12 && (out[4] - 0.6).abs() < 1e-12,
            "{out:?}"
        );
        shift(&point(0), &Moves::of(&down, dc), &mut out);
        assert!((out[0] - 1.0).abs() < 1e-12, "{out:?}");
        // One rate alone is the mixture of that rate only.
        let one = Moves::one(-2e-6, dc);
        shift(&point(4), &one, &mut out);
        assert!(
            (out[3] - 0.4).abs() < 1e-12 && (out[4] - 0.6).abs() < 1e-12,
            "{out:?}"
        );
    }

    /// The rates' likelihoods are the prediction taken apart: for any
    /// likelihood l of the clearance, the sum over the rates of each rate's
    /// weight times its likelihood is the predicted marginal's sum of l
    /// (the prediction is the rate mixture of the same moves and walk), to
    /// rounding, away from the grid's ends where the blur keeps the mass.
    #[test]
    fn the_rates_likelihoods_should_add_up_to_the_predictions() {
        let (cs, es) = (nodes(61, 1.0), nodes(3, 1.0));
        let mut b = JointBelief::new([&cs, &cs, &es], [(20.0, 2.0), (30.0, 2.0), (1.0, 1.0)]);
        b.predict([1.0, 1.0, 0.0], 2.5e-6, Q_RATE, HALF_DAY);
        let pr = b.pending.clone().unwrap();
        for axis in 0..2 {
            let pred = b.marginal_of(axis);
            let l: Vec<f64> = (0..61).map(|i| gauss(i as f64, 24.0, 4.0) + 0.1).collect();
            let each = rate_likelihoods(&pr.before[axis], &l, pr.dc_m, pr.walk[axis], pr.floor);
            let mixed: f64 = b.rates[axis].iter().zip(&each).map(|(r, e)| r * e).sum();
            let want: f64 = l.iter().zip(&pred).map(|(l, p)| l * p).sum();
            assert!((mixed - want).abs() < 1e-9 * want, "{axis}: {mixed} {want}");
        }
    }

    /// A saved belief without rates (of before them), with a rate vector
    /// of another length, or with a rate that is not a number, is not
    /// restored.
    #[test]
    fn a_belief_with_missing_or_malformed_rates_should_not_be_valid() {
        let (cs, es) = (nodes(9, 1.0), nodes(3, 1.0));
        let b = JointBelief::new([&cs, &cs, &es], [(4.0, 2.0), (4.0, 2.0), (1.0, 1.0)]);
        let n = b.n;
        assert!(b.is_valid(n));
        let mut none = b.clone();
        none.rates.clear();
        let mut short = b.clone();
        short.rates[0].pop();
        let mut nan = b.clone();
        nan.rates[1][3] = f64::NAN;
        for bad in [none, short, nan] {
            assert!(!bad.is_valid(n), "{:?}", bad.rates);
        }
    }

    /// A wear of 1.6 cells a window (4 um of 2.5 um cells) seen through a
    /// broad likelihood (sigma 3 cells) on bearing 1's axis. Without the
    /// rate the belief is a random walk of 1 cell, which in the steady
    /// state is a constant-gain filter: the predicted variance x solves x =
    /// 1 + 9 x / (x + 9), so x = (1 + sqrt 37) / 2 = 3.541, the gain K = x /
    /// (x + 9) = 0.2824, and a ramp of r a window is followed r (1 - K) / K
    /// = 4.07 cells behind. With the rate the belief learns the 4 um a
    /// window (its prior's mean is 1.6) and follows the ramp with no lag in
    /// theory (a constant-rate model tracks a ramp exactly). Tolerances:
    /// 0.15 cells on the hand calculation (the grid's floor and
    /// discreteness); a third of a cell of lag and two rate nodes (0.5 um)
    /// for the rate's grid and its changes of 0.3 um a window.
    #[test]
    fn a_steady_wear_should_be_followed_behind_by_the_walk_and_learnt_by_the_rate() {
        let (cs, es) = (nodes(121, 1.0), nodes(3, 1.0));
        let dc = 2.5e-6;
        let run = |rated: bool| {
            let mut b = JointBelief::new([&cs, &cs, &es], [(10.0, 3.0), (10.0, 3.0), (1.0, 1.0)]);
            if !rated {
                b.rates.clear();
            }
            let mut lag = 0.0;
            for t in 1..=60 {
                let truth = 10.0 + 1.6 * t as f64;
                b.predict([1.0, 1.0, 0.0], dc, Q_RATE, HALF_DAY);
                let lik: Vec<f64> = (0..121 * 121 * 3)
                    .map(|at| gauss((at / (121 * 3)) as f64, truth, 3.0))
                    .collect();
                b.update(&lik);
                lag = truth - b.marginal(0, &cs).0;
            }
            (lag, b.rate(0))
        };
        let (walk_lag, _) = run(false);
        assert!((walk_lag - 4.066).abs() < 0.15, "{walk_lag}");
        let (lag, rate) = run(true);
        assert!(lag.abs() < 0.33, "{lag}");
        assert!((rate - 8e-6).abs() < 1e-6, "{rate} m/day");
    }

    /// A bearing whose clearance stays put learns no wear: after 40
    /// windows of a likelihood fixed at cell 20, its rate is within a
    /// quarter of a micrometre a window of none (its prior's mean, 1.6 um
    /// a window on the -1..6 nodes, is forgotten), and its clearance sits
    /// on the truth.
    #[test]
    fn a_steady_clearance_should_learn_no_wear_rate() {
        let (cs, es) = (nodes(41, 1.0), nodes(3, 1.0));
        let mut b = JointBelief::new([&cs, &cs, &es], [(20.0, 3.0), (20.0, 3.0), (1.0, 1.0)]);
        let prior = b.rate(1);
        assert!(prior > 1e-6, "{prior}");
        for _ in 0..40 {
            b.predict([1.0, 1.0, 0.0], 2.5e-6, Q_RATE, HALF_DAY);
            let lik: Vec<f64> = (0..41 * 41 * 3)
                .map(|at| gauss(((at / 3) % 41) as f64, 20.0, 2.0))
                .collect();
            b.update(&lik);
        }
        let (m, _) = b.marginal(1, &cs);
        assert!(b.rate(1).abs() < 0.5e-6, "{} m/day", b.rate(1));
        assert!((m - 20.0).abs() < 0.3, "{m}");
    }
}
