//! Clearance per bearing, from a housing sensor at each bearing.
//!
//! One sensor cannot tell the bearings apart: its fit takes one clearance
//! for both. But they act differently on the machine. On the SZLH420's
//! model (300 r/min, e = 0.100 m, `split::tests`), bearing 1's clearance
//! from 10 to 70 um lowers the x mesh line by 46 % at node 2 and by 48 % at
//! node 9, while bearing 2's to 70 um raises it by 53 % at both; the
//! varying-compliance line of each bearing rises out of the noise at its
//! own sensor only. With both sensors (16 features) the two clearances and
//! the eccentricity are fitted together through a map over all three
//! ([`map::SplitMap`]).
//!
//! The state machine: each sensor's windows come in as they complete, in
//! any order. A pair (both sensors' windows within one window length of
//! each other) is fitted together; a window whose partner does not come
//! before that sensor's next one is fitted alone. The two clearances and the
//! eccentricity share one belief on the fit's grid ([`joint::JointBelief`]):
//! a wear rate for each clearance and a random walk on each axis, and
//! every window's likelihood multiplied in. It
//! keeps their correlation, which separate filters for each lost (the
//! module docs of [`joint`] give the figures).
//!
//! Each sensor has its own reference ([`Reference`]): commissioned (its
//! correction from the commissioning's baseline) or learnt from its first
//! sound windows, as the one-sensor twin's.
//!
//! Commissioned with pedestal hypotheses ([`hypothesis`]), the fit runs a
//! member per hypothesis besides the machine file's: each has its map,
//! references and joint belief, every window is fitted by each, and the
//! members are weighed by their evidence. The estimates are the members'
//! marginals mixed by the weights.

pub mod fit;
pub mod hypothesis;
pub mod joint;
pub mod map;

use super::commissioned::Correction;
use super::estimator::{FitConfig, PRIOR_SIGMA_M};
use super::features::{self, Features, Lines};
use super::model::Params;
use super::reference::{self, Reference};
use super::settings::TwinSettings;
use crate::twin::evidence::Evidence;
use fit::{fit, Grid, SplitFit};
use hypothesis::{Hypothesis, PedestalHypothesis};
use joint::JointBelief;
use map::{SplitMap, SplitParams};
use rayon::prelude::*;
use rotortwin_model::analysis::Spectrum;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The joint belief's clearance walk over a day [m] (it grows with the
/// square root of the time), beside each bearing's wear rate ([`joint`]):
/// one fit cell (2.5 um) a window at the bundled sessions' 12 h a capture,
/// times sqrt(2) for a day. Chosen before the rates, per window: 1 um read
/// plant A's wear at 62 um (75 true), the belief too sure of its past, and
/// 4 um changed no figure by more than 0.6 um.
const JOINT_WALK_C_M: f64 = 2.5e-6 * std::f64::consts::SQRT_2;

/// One sensor's window as the split keeps it until its partner comes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pending {
    pub t0_ns: i64,
    /// When the stretch of data the window is of started (the twin
    /// sensor's schedule): what weighs it ([`crate::twin::evidence::weight`]).
    pub stretch_t0_ns: Option<i64>,
    pub speed_rpm: f64,
    pub features: Features,
}

/// The per-bearing estimate as users read it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BearingClearance {
    /// The machine file's bearing number.
    pub bearing: usize,
    pub clearance_um: super::asset::Estimate,
}

/// One member of the fit: the references and the belief under one
/// pedestal hypothesis ([`hypothesis`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Member {
    pub references: [Reference; 2],
    /// The belief over both clearances and the eccentricity ([`joint`]).
    pub joint: JointBelief,
}

/// A pedestal hypothesis's weight as users read it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PedestalWeight {
    /// The bearing whose pedestal the hypothesis changes (None: the
    /// machine file's pedestals).
    pub bearing: Option<usize>,
    /// Its factor on that pedestal's stiffness (1: the machine file's).
    pub factor: f64,
    pub weight: f64,
}

/// The two-bearing state: the members and their weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitState {
    /// The machine file's pedestals first, then each commissioned pedestal
    /// hypothesis in the commissioning's order.
    pub members: Vec<Member>,
    /// Each member's probability (they sum to 1): the estimates are the
    /// members' marginals mixed by them.
    pub weights: Vec<f64>,
    /// Window pairs (or lone windows) fitted.
    pub fitted: u64,
    /// When the last fitted pair (or lone window) started (data time, ns):
    /// the next one's time step (None in older files: the next takes none).
    #[serde(default)]
    pub last_t0_ns: Option<i64>,
    /// The shared errors' variance of (clearance 1, clearance 2,
    /// eccentricity) [m^2] at the last fit ([`crate::twin::shared`]),
    /// added to the members' mixture in [`BearingSplit::sigma`].
    #[serde(default)]
    pub shared: [f64; 3],
}

impl SplitState {
    /// The machine file's member.
    pub fn first(&self) -> &Member {
        &self.members[0]
    }
}

/// What a split is set up with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplitSetup {
    /// The machine file's numbers of the two bearings.
    pub numbers: [usize; 2],
    /// The nominal state (the references are learnt at it).
    pub nominal: SplitParams,
    /// Each sensor's lines at the map's nominal speed.
    pub lines: [Lines; 2],
    /// The length of a window [s]: a pair's two windows start within it of
    /// each other.
    pub window_s: f64,
    /// The asset's velocity alert (the learnt references record it).
    pub iso_alert_mm_s: f64,
}

pub struct BearingSplit {
    /// Each member's map: the machine file's, then each hypothesis's.
    maps: Vec<Arc<SplitMap>>,
    /// Each member's hypothesis (None: the machine file's pedestals).
    hypotheses: Vec<Option<PedestalHypothesis>>,
    /// The fit's grid over the map's range.
    grid: Grid,
    nominal: SplitParams,
    /// The machine file's numbers of the two bearings.
    numbers: [usize; 2],
    /// Each sensor's lines at the map's nominal speed.
    lines: [Lines; 2],
    cfg: TwinSettings,
    /// How long a window waits for its partner (one window) [ns].
    pair_ns: i64,
    /// The ISO alert the learnt references record (the asset's).
    iso_alert_mm_s: f64,
    pending: [Option<Pending>; 2],
    /// Each sensor's last window counted as an independent capture while
    /// its reference learns (not kept over a restart: the next counts).
    learnt: [Evidence; 2],
    pub state: SplitState,
}

impl BearingSplit {
    pub fn new(map: Arc<SplitMap>, setup: SplitSetup, cfg: TwinSettings) -> Self {
        let needed = cfg.uncommissioned_learning_captures.max(1) as usize;
        let learning = || Reference::Learning {
            residuals: Vec::new(),
            needed,
        };
        let nominal = setup.nominal;
        let grid = Grid::over(&map.spec.clearance_um, &map.spec.eccentricity_m);
        let state = Self::fresh(&grid, vec![[learning(), learning()]], nominal);
        BearingSplit {
            maps: vec![map],
            hypotheses: vec![None],
            grid,
            nominal,
            numbers: setup.numbers,
            lines: setup.lines,
            cfg,
            pair_ns: (setup.window_s * 1e9) as i64,
            iso_alert_mm_s: setup.iso_alert_mm_s,
            pending: [None, None],
            learnt: [Evidence::default(); 2],
            state,
        }
    }

    /// The features of sensor `s`'s window from its spectra (x, y) at a
    /// speed (its lines scale with the speed from the map's nominal).
    pub fn features(&self, s: usize, spectra: [&Spectrum; 2], speed_rpm: f64) -> Features {
        let l = self.lines[s.min(1)];
        let r = speed_rpm / self.maps[0].spec.nominal_rpm();
        features::from_spectra(
            spectra,
            Lines {
                mesh_hz: l.mesh_hz * r,
                vc_hz: l.vc_hz * r,
            },
        )
    }

    /// A member per set of references, each at its prior about `start`,
    /// weighed alike.
    fn fresh(grid: &Grid, references: Vec<[Reference; 2]>, start: SplitParams) -> SplitState {
        let c = [0, 1].map(|k| (start.clearance_m[k], PRIOR_SIGMA_M[0]));
        let e = (start.eccentricity_m, PRIOR_SIGMA_M[1]);
        let joint = JointBelief::new([&grid.cs, &grid.cs, &grid.es], [c[0], c[1], e]);
        let n = references.len();
        SplitState {
            members: references
                .into_iter()
                .map(|references| Member {
                    references,
                    joint: joint.clone(),
                })
                .collect(),
            weights: vec![1.0 / n as f64; n],
            fitted: 0,
            last_t0_ns: None,
            shared: [0.0; 3],
        }
    }

    /// Commissioned: each sensor's correction from the baseline, the
    /// filters started at the state at installation; with a member per
    /// commissioned pedestal hypothesis besides the machine file's (a
    /// hypothesis whose map is not of this grid is left out, with a
    /// warning).
    pub fn commissioned(
        mut self,
        corrections: [Correction; 2],
        state: SplitParams,
        hypotheses: Vec<Hypothesis>,
    ) -> Self {
        self.nominal = state;
        self.maps.truncate(1);
        self.hypotheses.truncate(1);
        let mut references = vec![corrections.map(Reference::Commissioned)];
        for h in hypotheses {
            if !hypothesis::fits_beside(&self.maps[0].spec, &h.map.spec) {
                tracing::warn!(hypothesis = %h.pedestal.label(), "a pedestal hypothesis's map is of another grid; it is left out");
                continue;
            }
            self.maps.push(h.map);
            self.hypotheses.push(Some(h.pedestal));
            references.push(h.corrections.map(Reference::Commissioned));
        }
        self.state = Self::fresh(&self.grid, references, state);
        self
    }

    /// The member the estimates lean on most.
    fn leader(&self) -> usize {
        let w = &self.state.weights;
        (0..w.len()).fold(0, |best, i| if w[i] > w[best] { i } else { best })
    }

    /// The leading member's map.
    pub fn map(&self) -> &SplitMap {
        &self.maps[self.leader()]
    }

    /// Each member's hypothesis and weight as users read them, the
    /// machine file's first (empty with no hypothesis).
    pub fn pedestals(&self) -> Vec<PedestalWeight> {
        if self.maps.len() < 2 {
            return Vec::new();
        }
        self.hypotheses
            .iter()
            .zip(&self.state.weights)
            .map(|(h, &weight)| PedestalWeight {
                bearing: h.map(|h| h.bearing),
                factor: h.map_or(1.0, |h| h.factor),
                weight,
            })
            .collect()
    }

    pub fn is_commissioned(&self) -> bool {
        self.state
            .first()
            .references
            .iter()
            .all(Reference::is_commissioned)
    }

    /// A window has been fitted: the estimates mean something. (A sensor
    /// that never sends leaves its reference learning; the other's windows
    /// are fitted alone.)
    pub fn is_ready(&self) -> bool {
        self.state.fitted > 0
    }

    /// The nominal state the references are taken at.
    pub fn nominal(&self) -> SplitParams {
        self.nominal
    }

    /// A sound window of sensor `s` (0: bearing 1's). Fits the pair when it
    /// completes one, or the sensor's previous window alone when that never
    /// found its partner. True when the filters moved.
    pub fn on_window(&mut self, s: usize, w: Pending) -> bool {
        let s = s.min(1);
        let o = 1 - s;
        if self.learn(s, &w) {
            return false;
        }
        let mut moved = false;
        // This sensor's previous window never found its partner.
        if let Some(old) = self.pending[s].take() {
            moved |= self.step([(s, Some(old)), (o, None)]);
        }
        match self.pending[o].take() {
            Some(p) if (p.t0_ns - w.t0_ns).abs() <= self.pair_ns => {
                moved |= self.step([(s, Some(w)), (o, Some(p))]);
            }
            Some(stale) => {
                moved |= self.step([(o, Some(stale)), (s, None)]);
                self.pending[s] = Some(w);
            }
            None => self.pending[s] = Some(w),
        }
        moved
    }

    /// Uncommissioned and still learning this sensor's reference: adds the
    /// window when it is an independent capture ([`Evidence`]). True while
    /// learning (this window included).
    fn learn(&mut self, s: usize, w: &Pending) -> bool {
        if !matches!(self.state.first().references[s], Reference::Learning { .. }) {
            return false;
        }
        if !self.learnt[s].count(w.t0_ns, w.stretch_t0_ns, self.cfg.independence_s) {
            return true;
        }
        let nominal = self.nominal;
        let p = self.maps[0].predict(w.speed_rpm, nominal)[s];
        let state = Params {
            clearance_m: nominal.clearance_m[0].max(nominal.clearance_m[1]),
            eccentricity_m: nominal.eccentricity_m,
        };
        let window = reference::residuals(w.speed_rpm, &w.features, &p);
        self.state.members[0].references[s].learn(window, state, self.iso_alert_mm_s)
    }

    /// The fit's errors and corrections of member `i`'s sensor `s` at a
    /// speed. With a reference, its sensitivity error (`sensitivity_error`,
    /// [`FitConfig::with_sensitivity`]) on member `i`'s map, from the
    /// nominal state (the references are taken at it) to the belief's.
    fn fit_config(&self, i: usize, s: usize, speed_rpm: f64, slice: &map::Slice) -> FitConfig {
        let r = &self.state.members[i].references[s];
        let cfg = r.fit_config(&self.cfg, speed_rpm);
        match r.correction() {
            Some(_) => {
                let ln = |p: SplitParams| slice.at(p.clearance_m.map(|c| c * 1e6), p.eccentricity_m).log[s];
                cfg.with_sensitivity(self.cfg.sensitivity_error, ln(self.params()), ln(self.nominal))
            }
            None => cfg,
        }
    }

    /// How fast sensor `s`'s feature errors grow outside its reference's
    /// speeds (the leading member's).
    pub fn speed_floor_per_pct(&self, s: usize) -> f64 {
        self.state.members[self.leader()].references[s.min(1)].speed_floor_per_pct(&self.cfg)
    }

    /// The correction of sensor `s` (None while it learns): the leading
    /// member's.
    pub fn correction(&self, s: usize) -> Option<&Correction> {
        self.state.members[self.leader()].references[s.min(1)].correction()
    }

    /// Fits windows (sensor, window) with every member and moves the
    /// filters and the weights. A window whose sensor's reference is still
    /// learning is left out (false when that leaves none).
    fn step(&mut self, windows: [(usize, Option<Pending>); 2]) -> bool {
        let mut m: [Option<Features>; 2] = [None, None];
        let mut speed = None;
        let mut t0 = None;
        let mut stretch = None;
        for (s, w) in windows {
            if let Some(w) = w.filter(|_| self.state.first().references[s].correction().is_some()) {
                m[s] = Some(w.features);
                speed.get_or_insert(w.speed_rpm);
                t0 = Some(t0.map_or(w.t0_ns, |t: i64| t.min(w.t0_ns)));
                stretch = stretch.max(w.stretch_t0_ns);
            }
        }
        let (Some(speed), Some(t0)) = (speed, t0) else {
            return false;
        };
        // The members' fits in parallel: each is a chi^2 over the whole
        // grid, the replay's main cost (docs/performance.md).
        // Each member's map at this speed is kept for the shared errors'
        // variance below.
        let (fits, slices): (Vec<Option<SplitFit>>, Vec<map::Slice>) = (0..self.maps.len())
            .into_par_iter()
            .map(|i| {
                let slice = self.maps[i].slice(speed);
                let cfg = [0, 1].map(|s| self.fit_config(i, s, speed, &slice));
                let f = fit(
                    &self.grid,
                    &slice,
                    [m[0].as_ref(), m[1].as_ref()],
                    [&cfg[0], &cfg[1]],
                );
                (f, slice)
            })
            .unzip();
        if fits.iter().all(Option::is_none) {
            return false;
        }
        tracing::trace!(chi2 = ?fits.iter().map(|f| f.as_ref().map(|f| f.chi2)).collect::<Vec<_>>(), "two-bearing fit");
        let dt = crate::twin::estimator::days_between(self.state.last_t0_ns, t0);
        let w = crate::twin::evidence::weight(self.state.last_t0_ns, t0, stretch, self.cfg.independence_s);
        let fits: Vec<Option<SplitFit>> = fits.into_iter().map(|f| f.map(|f| f.tempered(w))).collect();
        self.update(&fits, dt);
        // The shared errors' variance at the leading member's new state,
        // with the features' errors there.
        let (i, slice) = (self.leader(), &slices[self.leader()]);
        let cfg = [0, 1].map(|s| self.fit_config(i, s, speed, slice));
        self.state.shared = fit::shared_variance(
            slice,
            [m[0].as_ref(), m[1].as_ref()],
            [&cfg[0], &cfg[1]],
            self.params(),
        );
        self.state.last_t0_ns = Some(self.state.last_t0_ns.map_or(t0, |l| l.max(t0)));
        true
    }

    /// Moves every member's filter `dt_days` on, weighs the members by
    /// their evidence and takes each one's fit in.
    fn update(&mut self, fits: &[Option<SplitFit>], dt_days: f64) {
        let root = dt_days.max(0.0).sqrt();
        let c = JOINT_WALK_C_M * root / self.grid.dc;
        let walk = [c, c, self.cfg.eccentricity_walk_m_per_day() * root / self.grid.de];
        for m in &mut self.state.members {
            m.joint
                .predict(walk, self.grid.dc, self.cfg.wear_rate_walk_m_per_day(), dt_days);
        }
        if self.state.members.len() > 1 {
            let priors: Vec<&[f64]> = self.state.members.iter().map(|m| m.joint.p.as_slice()).collect();
            let evidence = hypothesis::log_evidence(&priors, fits);
            hypothesis::reweigh(&mut self.state.weights, &evidence);
        }
        for (m, f) in self.state.members.iter_mut().zip(fits) {
            if let Some(f) = f {
                m.joint.update(&f.lik);
            }
        }
        self.state.fitted += 1;
    }

    /// The marginals (mean, variance) of each bearing's clearance and of
    /// the eccentricity [m, m^2]: each member's, mixed by the weights.
    fn marginals(&self) -> [(f64, f64); 3] {
        let axes = [&self.grid.cs, &self.grid.cs, &self.grid.es];
        std::array::from_fn(|axis| {
            let each: Vec<(f64, (f64, f64))> = self
                .state
                .members
                .iter()
                .zip(&self.state.weights)
                .map(|(m, w)| (*w, m.joint.marginal(axis, axes[axis])))
                .collect();
            let mean: f64 = each.iter().map(|(w, (m, _))| w * m).sum();
            let var = each.iter().map(|(w, (m, v))| w * (v + (m - mean).powi(2))).sum();
            (mean, var)
        })
    }

    /// The estimates: each bearing's clearance and the eccentricity.
    pub fn params(&self) -> SplitParams {
        let [c1, c2, e] = self.marginals();
        SplitParams {
            clearance_m: [c1.0, c2.0],
            eccentricity_m: e.0,
        }
    }

    /// The members' mixture's own standard deviations: (each bearing's
    /// clearance, eccentricity) [m].
    pub fn filter_sigma(&self) -> ([f64; 2], f64) {
        self.sigma_with([0.0; 3])
    }

    /// With the shared errors' variance ([`SplitState::shared`]) in
    /// quadrature: the estimates' reported sigma.
    pub fn sigma(&self) -> ([f64; 2], f64) {
        self.sigma_with(self.state.shared)
    }

    fn sigma_with(&self, extra: [f64; 3]) -> ([f64; 2], f64) {
        let m = self.marginals();
        let [c1, c2, e] = std::array::from_fn(|a| (m[a].1 + extra[a]).max(0.0).sqrt());
        ([c1, c2], e)
    }

    /// Each bearing's clearance as users read it.
    pub fn bearings(&self) -> Vec<BearingClearance> {
        let (p, (s, _)) = (self.params(), self.sigma());
        (0..2)
            .map(|k| BearingClearance {
                bearing: self.numbers[k],
                clearance_um: super::asset::Estimate {
                    value: p.clearance_m[k] * 1e6,
                    sigma: s[k] * 1e6,
                },
            })
            .collect()
    }

    /// The bearing (0 or 1) whose clearance is the larger.
    pub fn largest(&self) -> usize {
        let p = self.params();
        usize::from(p.clearance_m[1] > p.clearance_m[0])
    }

    /// Restores a saved state when it is usable: a belief of this grid and
    /// sound references (a commissioned split keeps its commissioning's
    /// references; an uncommissioned one takes no commissioned references,
    /// such as those of a commissioning no longer used).
    pub fn restore(&mut self, s: SplitState) {
        let fresh = &self.state;
        let n = fresh.first().joint.n;
        let kind_ok = self.is_commissioned()
            || !s
                .members
                .iter()
                .any(|m| m.references.iter().any(Reference::is_commissioned));
        let usable = kind_ok
            && s.members.len() == fresh.members.len()
            && s.weights.len() == s.members.len()
            && s.weights.iter().all(|w| w.is_finite() && *w >= 0.0)
            && s.weights.iter().sum::<f64>() > 0.0
            && s.members
                .iter()
                .all(|m| m.joint.is_valid(n) && m.references.iter().all(Reference::is_valid));
        if !usable {
            tracing::warn!(
                "the saved two-bearing state is of another version or malformed; it starts afresh"
            );
            return;
        }
        let mut s = s;
        if self.is_commissioned() {
            for (m, now) in s.members.iter_mut().zip(&self.state.members) {
                m.references = now.references.clone();
            }
        }
        crate::twin::estimator::normalise(&mut s.weights);
        self.state = s;
    }
}

#[cfg(test)]
mod tests;
