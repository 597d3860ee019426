//! The twin with a housing sensor at each bearing: the two-bearing fit
//! ([`BearingSplit`]) takes over the drift estimates and their alarms, and
//! conformance checks the twin's sensor against the two-bearing map. The
//! one-sensor fit still runs (its state is kept for when the other sensor
//! is unmapped again), but its estimates are not reported.

use super::{AssetTwin, Estimate, Estimates, TwinWindow};
use crate::twin::estimator::sensitivity_var;
use crate::twin::features::{Features, N};
use crate::twin::model::Params;
use crate::twin::sensor::window_fault;
use crate::twin::split::{BearingSplit, Pending};

/// A split and which of its sensors is the twin's own (0: bearing 1's).
pub(super) struct SplitLink {
    pub split: BearingSplit,
    pub own: usize,
}

/// What `clearance_of` says with one sensor, and with one at each bearing.
pub const COMBINED: &str = "both bearings combined (one sensor)";
pub const LARGEST: &str = "the larger of the bearings' (a sensor at each)";

/// The two-bearing prediction of the twin's sensor: its features, the
/// map's cell around them and the reference's extrapolation error.
pub(super) struct SplitPrediction<'a> {
    pub features: Features,
    pub cell: Vec<&'a Features>,
    pub uncertainty: [f64; N],
}

impl AssetTwin {
    /// Estimates clearance per bearing with `split`, whose sensor `own`
    /// (0: bearing 1's) is this twin's; the other's windows come through
    /// [`AssetTwin::on_partner_window`].
    pub fn with_split(mut self, split: BearingSplit, own: usize) -> Self {
        self.split = Some(SplitLink {
            split,
            own: own.min(1),
        });
        self
    }

    pub fn split(&self) -> Option<&BearingSplit> {
        self.split.as_ref().map(|l| &l.split)
    }

    /// A window of the sensor at the other bearing. A faulty one is not
    /// used (its fault is returned); the pair is then fitted with this
    /// twin's sensor alone.
    pub fn on_partner_window(&mut self, w: TwinWindow<'_>) -> Option<&'static str> {
        let fault = window_fault(&self.cfg, &w);
        let link = self.split.as_mut()?;
        if fault.is_some() {
            return fault;
        }
        let other = 1 - link.own;
        let features = link
            .split
            .features(other, [w.x.spectrum, w.y.spectrum], w.speed_rpm);
        link.split.on_window(
            other,
            Pending {
                t0_ns: w.t0_ns,
                stretch_t0_ns: self.schedule.stretch_t0_ns(),
                speed_rpm: w.speed_rpm,
                features,
            },
        );
        None
    }

    /// This twin's own sound window, to the split.
    pub(super) fn split_window(&mut self, t0_ns: i64, speed_rpm: f64, m: &Features) {
        if let Some(link) = self.split.as_mut() {
            link.split.on_window(
                link.own,
                Pending {
                    t0_ns,
                    stretch_t0_ns: self.schedule.stretch_t0_ns(),
                    speed_rpm,
                    features: *m,
                },
            );
        }
    }

    /// The drift estimates the alarms see: (the larger bearing's clearance
    /// and the eccentricity, their sigmas) from the split when there is one
    /// (None while it is not ready), else the one-sensor filters'. The
    /// sigmas are the filters' own, without the shared errors' share
    /// (`crate::twin::shared`): the uncommissioned alarms' gate
    /// (`uncommissioned_alarm_sigmas`) was set against them, and the
    /// commissioned alarms compare the estimate itself.
    pub(super) fn drift(&self) -> Option<(Params, [f64; 2])> {
        let Some(link) = &self.split else {
            return Some((self.tracker.params(), self.tracker.filter_sigma()));
        };
        let s = &link.split;
        if !s.is_ready() {
            return None;
        }
        let (p, (sc, se)) = (s.params(), s.filter_sigma());
        let k = s.largest();
        Some((
            Params {
                clearance_m: p.clearance_m[k],
                eccentricity_m: p.eccentricity_m,
            },
            [sc[k], se],
        ))
    }

    /// The two-bearing map's prediction of this twin's sensor at the
    /// split's estimates, with its reference's correction (None without a
    /// ready split).
    pub(super) fn split_prediction(&self, speed_rpm: f64) -> Option<SplitPrediction<'_>> {
        let link = self.split.as_ref()?;
        let s = &link.split;
        let c = s.correction(link.own).filter(|_| s.is_ready())?;
        let p = s.params();
        let model = s.map().predict(speed_rpm, p)[link.own];
        let uncertainty = with_sensitivity(
            c.extrapolation_at(speed_rpm, s.speed_floor_per_pct(link.own)),
            self.cfg.sensitivity_error,
            &model,
            &s.map().predict(speed_rpm, s.nominal())[link.own],
        );
        let mut features = model;
        let offset = c.offset_at(speed_rpm);
        for (v, o) in features.values.iter_mut().zip(offset) {
            *v *= o.exp();
        }
        Some(SplitPrediction {
            features,
            cell: s.map().bracketing(speed_rpm, p, link.own),
            uncertainty,
        })
    }

    pub fn estimates(&self) -> Estimates {
        let (p, s) = (self.tracker.params(), self.tracker.sigma());
        let mut e = Estimates {
            clearance_um: Estimate {
                value: p.clearance_m * 1e6,
                sigma: s[0] * 1e6,
            },
            eccentricity_m: Estimate {
                value: p.eccentricity_m,
                sigma: s[1],
            },
            clearance_of: COMBINED,
            bearings: Vec::new(),
            pedestals: Vec::new(),
        };
        if let Some(link) = &self.split {
            let sp = &link.split;
            e.bearings = sp.bearings();
            e.pedestals = sp.pedestals();
            e.clearance_of = LARGEST;
            e.clearance_um = e.bearings[sp.largest()].clearance_um;
            let (sigma_e, p) = (sp.sigma().1, sp.params());
            e.eccentricity_m = Estimate {
                value: p.eccentricity_m,
                sigma: sigma_e,
            };
        }
        e
    }
}

/// Conformance's uncertainty of each feature: `extrapolation` and the
/// sensitivity error (`relative` x the model's log change from the
/// reference's state, `at_reference`, to the estimate's, `at_estimate`) in
/// quadrature, the fits' error model ([`sensitivity_var`]).
pub(super) fn with_sensitivity(
    extrapolation: [f64; N],
    relative: f64,
    at_estimate: &Features,
    at_reference: &Features,
) -> [f64; N] {
    let var = sensitivity_var(relative, &at_estimate.ln_values(), &at_reference.ln_values());
    std::array::from_fn(|i| extrapolation[i].hypot(var[i].sqrt()))
}
