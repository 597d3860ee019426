//! Pedestal hypotheses: the two-bearing fit under other pedestals.
//!
//! A healthy baseline fixes the features' levels, not how they move with
//! wear: the commissioning's calibration matches the baseline with one
//! sensor's gains, the transmission error and one pedestal, and a plant
//! whose other pedestal is 15 % soft matches it just as well. Its wear then
//! moves the features as the machine file's model does not, and the
//! per-bearing estimate goes wrong (foreign plant C: bearing 1 read 45 um
//! for 75). The wear itself tells the pedestals apart: summed over a wear's
//! windows, the best fit's chi^2 under the true pedestal was a third of the
//! machine file's (docs/twin.md, "What the wear itself says").
//!
//! So a commissioning with a sensor at each bearing also commissions a few
//! pedestal hypotheses (one bearing's pedestal stiffness times a factor,
//! pinned, the rest calibrated on the same baseline), and the fit runs a
//! member per hypothesis: its own map, references and joint belief. The
//! members are weighed by their evidence, window by window (a Bayesian
//! model average with a small chance of a switch each window, so a member
//! that lost early can come back).
//!
//! Each hypothesis has its own two-sensor map over the whole grid, the
//! machine file's (4 900 runs). Cheaper maps were tried and dropped: the
//! ratio of a hypothesis's features to the machine file's, taken at the
//! nominal speed (196 runs) or at every speed at one eccentricity (1 372),
//! and applied to the machine file's map elsewhere, read plant C's
//! bearing 1 at 44 and 60 um where the hypothesis's own map reads 72 (truth
//! 75): above about 60 um the features are rough in clearance, speed and
//! eccentricity alike, and a ratio of rough functions does not carry from
//! one node to the next (docs/twin.md, "Pedestal hypotheses").

use super::fit::SplitFit;
use super::map::{SplitMap, SplitSpec};
use crate::twin::commissioned::Correction;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The least weight a member keeps, relative to the sum (ln: -50). A
/// plant's pedestals do not change within a session, so the weights are
/// the whole session's evidence, not a switching model's recent windows: on
/// plant D the true side's member led the machine file's by 61 nats over
/// the wear and lost that lead within the 11 windows after it to a
/// switching chance of 1e-3 a window, while the machine file's fitted the
/// worn state better (docs/twin.md, "Pedestal hypotheses"). The floor
/// lets a member come back after 50 nats of evidence (a chi^2 of 100), so
/// a long-running twin can still follow a pedestal that does change.
pub const FLOOR: f64 = 1.9287498479639178e-22;

/// One bearing's pedestal stiffness as `factor` times the machine file's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PedestalHypothesis {
    /// The machine file's bearing number.
    pub bearing: usize,
    pub factor: f64,
}

impl PedestalHypothesis {
    /// The machine-file key of its stiffness.
    pub fn key(&self) -> String {
        format!("bearings.{}.stiffness_n_per_m", self.bearing)
    }

    /// As users read it: "bearing 2's pedestal x0.90".
    pub fn label(&self) -> String {
        format!("bearing {}'s pedestal x{:.2}", self.bearing, self.factor)
    }
}

/// A commissioned hypothesis, as the fit runs it.
#[derive(Debug, Clone)]
pub struct Hypothesis {
    pub pedestal: PedestalHypothesis,
    /// The two-sensor map of the hypothesis's calibrated machine file, of
    /// the machine file's grid.
    pub map: Arc<SplitMap>,
    /// Each sensor's correction against that map (bearing 1's first).
    pub corrections: [Correction; 2],
}

/// A hypothesis's map grid: the machine file's map's own. Every member's
/// map has the same nodes, so the same interpolation error: with a
/// hypothesis's map at 3 of the machine file's 7 speeds, its roughness
/// (the fit's variance for interpolation) was the larger, its fits the
/// broader, and its evidence the better for it (docs/twin.md, "Why plant
/// D's alert is late").
pub fn map_spec(base: &SplitSpec) -> SplitSpec {
    base.clone()
}

/// Whether a hypothesis's map can serve beside the machine file's: the
/// same sensors, clearances and eccentricities, and speeds over the same
/// range.
pub fn fits_beside(base: &SplitSpec, h: &SplitSpec) -> bool {
    let ends = |s: &SplitSpec| (s.speed_rpm.first().copied(), s.speed_rpm.last().copied());
    h.nodes == base.nodes
        && h.clearance_um == base.clearance_um
        && h.eccentricity_m == base.eccentricity_m
        && ends(h) == ends(base)
}

/// Each member's log evidence for one window: the chance of its features
/// under the member's belief after its random walk (`prior`), with its fit.
/// All members' likelihoods are tempered alike, by the least Birge ratio
/// among them (the fits' own tempering would cap a poor member's penalty
/// at half its feature count). None for a member without a fit.
pub fn log_evidence(priors: &[&[f64]], fits: &[Option<SplitFit>]) -> Vec<Option<f64>> {
    let temper = fits
        .iter()
        .flatten()
        .map(|f| f.birge)
        .fold(f64::INFINITY, f64::min)
        .max(1.0);
    priors
        .iter()
        .zip(fits)
        .map(|(p, f)| {
            let f = f.as_ref()?;
            // lik = exp(-(chi2 - best) / (2 birge)); to the common temper.
            let power = f.birge / temper;
            let sum: f64 = p.iter().zip(&f.lik).map(|(p, l)| p * l.powf(power)).sum();
            Some(-f.chi2 / (2.0 * temper) + sum.max(1e-300).ln())
        })
        .collect()
}

/// The members' weights one window on: each member's evidence multiplied
/// in, then the floor (a member without evidence this window keeps its
/// weight relative to the others').
pub fn reweigh(weights: &mut [f64], evidence: &[Option<f64>]) {
    if weights.len() < 2 {
        return;
    }
    let top = evidence
        .iter()
        .flatten()
        .fold(f64::NEG_INFINITY, |a, b| a.max(*b));
    if !top.is_finite() {
        return;
    }
    for (w, e) in weights.iter_mut().zip(evidence) {
        *w *= e.map_or(1.0, |e| (e - top).exp());
    }
    crate::twin::estimator::normalise(weights);
    weights.iter_mut().for_each(|w| *w = w.max(FLOOR));
    crate::twin::estimator::normalise(weights);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fit(lik: Vec<f64>, chi2: f64, birge: f64) -> SplitFit {
        SplitFit {
            lik,
            chi2,
            used: 10,
            birge,
        }
    }

    /// Two members, one node each: the evidence is -chi^2 / 2 when neither
    /// is tempered, so a member 10 worse in chi^2 is e^-5 as likely.
    #[test]
    fn evidence_should_be_half_the_chi2_and_weigh_the_members_by_it() {
        let p = [1.0];
        let fits = [Some(fit(vec![1.0], 8.0, 1.0)), Some(fit(vec![1.0], 18.0, 1.0))];
        let ev = log_evidence(&[&p, &p], &fits);
        assert!(
            (ev[0].unwrap() + 4.0).abs() < 1e-12 && (ev[1].unwrap() + 9.0).abs() < 1e-12,
            "{ev:?}"
        );
        let mut w = vec![0.5, 0.5];
        reweigh(&mut w, &ev);
        let want = 1.0 / (1.0 + (-5.0f64).exp());
        assert!((w[0] - want).abs() < 1e-9, "{w:?}");
    }

    /// Evidence averages the likelihood over the belief: a belief that puts
    /// half its mass on a node of likelihood 1 and half on one of e^-2 has
    /// ln((1 + e^-2) / 2) more than the best node's -chi^2 / 2. Tempering by
    /// the least Birge ratio (2) halves both members' chi^2 alike.
    #[test]
    fn evidence_should_average_the_likelihood_over_the_belief_and_temper_alike() {
        let p = [0.5, 0.5];
        let a = fit(vec![1.0, (-2.0f64).exp()], 4.0, 1.0);
        let ev = log_evidence(&[&p], &[Some(a)])[0].unwrap();
        assert!(
            (ev - (-2.0 + ((1.0 + (-2.0f64).exp()) / 2.0).ln())).abs() < 1e-12,
            "{ev}"
        );
        // Tempered at 2 and 4: the second's lik to the power 2 brings it to
        // the common temper of 2.
        let fits = [
            Some(fit(vec![1.0, 1.0], 20.0, 2.0)),
            Some(fit(vec![1.0, 0.5], 40.0, 4.0)),
        ];
        let ev = log_evidence(&[&p, &p], &fits);
        assert!((ev[0].unwrap() + 5.0).abs() < 1e-12, "{ev:?}");
        assert!(
            (ev[1].unwrap() - (-10.0 + (0.5 + 0.125f64).ln())).abs() < 1e-12,
            "{ev:?}"
        );
    }

    /// The weights are the session's whole evidence: a member 30 nats
    /// ahead stays ahead through 20 windows of 1 nat against it, and one
    /// at the floor comes back only after 50 nats more than the leader.
    #[test]
    fn the_weights_should_keep_the_whole_sessions_evidence_down_to_the_floor() {
        let mut w = vec![0.5, 0.5];
        reweigh(&mut w, &[Some(-30.0), Some(0.0)]);
        for _ in 0..20 {
            reweigh(&mut w, &[Some(0.0), Some(-1.0)]);
        }
        assert!(w[1] > 0.99, "{w:?}");
        reweigh(&mut w, &[Some(0.0), Some(-500.0)]);
        assert!((w[1] - FLOOR).abs() < 1e-30, "{w:?}");
        reweigh(&mut w, &[Some(-49.0), Some(0.0)]);
        assert!(w[1] < 0.5, "{w:?}");
        reweigh(&mut w, &[Some(-2.0), Some(0.0)]);
        assert!(w[1] > 0.5, "{w:?}");
    }
}
