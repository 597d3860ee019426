//! What the fit takes of the reference: each feature's model-form error,
//! its log correction and its absolute error.

use crate::twin::features::{Feature, N};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitConfig {
    /// Relative model-form error of each feature (log units).
    pub floor: [f64; N],
    /// Log correction added to each predicted feature: the residual a
    /// commissioning could not explain (0 uncommissioned).
    pub offset: [f64; N],
    /// Absolute model-form error of each feature [feature units]: what
    /// the reference could not resolve (`Correction::unresolved`, 0 where
    /// it resolved the feature). The fit compares such a feature in
    /// ln(x + absolute) ([`FitConfig::shifted_ln`]).
    #[serde(default)]
    pub absolute: [f64; N],
    /// The sensitivity error's variance of each feature (log units
    /// squared; [`FitConfig::with_sensitivity`]), 0 without a reference.
    #[serde(default)]
    pub sensitivity_var: [f64; N],
}

impl FitConfig {
    /// The same model-form error for every feature, no correction.
    pub fn uniform(model_floor: f64) -> Self {
        FitConfig {
            floor: [model_floor; N],
            offset: [0.0; N],
            absolute: [0.0; N],
            sensitivity_var: [0.0; N],
        }
    }

    /// This config with the sensitivity error (`sensitivity_error`,
    /// docs/twin.md "The sensitivity error"): the commissioning measured
    /// each feature at the reference's state, and what it could not
    /// measure is how the plant's feature changes from there. The model's
    /// change is trusted to the fraction `relative`, so each feature's
    /// error gains `relative x (ln p(working) - ln p(reference))` in
    /// quadrature, with `at_working` and `at_reference` the model's log
    /// predictions at the filter's state before this window and at the
    /// reference's state (0 at the reference's state, growing with the
    /// distance from it). The error is taken at the working point, the
    /// same for every node of the fit, and not at each node: a variance
    /// that grows with the distance from the reference would add its
    /// normalisation, ln(sigma), to the likelihood and pull every estimate
    /// towards the commissioned state (measured 2026-12-25: plant C's wear
    /// read 54 +- 6 um for 85).
    pub fn with_sensitivity(mut self, relative: f64, at_working: [f64; N], at_reference: [f64; N]) -> Self {
        self.sensitivity_var = sensitivity_var(relative, &at_working, &at_reference);
        self
    }
}

/// The sensitivity error's variance of each feature (log units squared):
/// `(relative x (at - reference))^2`, from the model's log predictions at
/// a state and at the reference's ([`FitConfig::with_sensitivity`]; the
/// fits, the shared share and conformance all take it from here).
pub fn sensitivity_var(relative: f64, at: &[f64; N], reference: &[f64; N]) -> [f64; N] {
    std::array::from_fn(|i| (relative * (at[i] - reference[i])).powi(2))
}

impl FitConfig {
    /// This config with `floor` (log units) added in quadrature to the
    /// support band's two features' errors (`support_band_floor`,
    /// docs/twin.md "The support band").
    pub fn with_support_band_floor(mut self, floor: f64) -> Self {
        for f in [Feature::BandX, Feature::BandY] {
            let i = f.index();
            self.floor[i] = self.floor[i].hypot(floor);
        }
        self
    }
}

/// The error of a censored feature's bound (log units).
pub const CENSORED_SIGMA: f64 = 0.3;

impl FitConfig {
    /// ln(x + absolute) of feature `i`, from ln x: the fit compares a
    /// feature with an absolute error so (a shifted log), which reads as
    /// the plain log ratio where the feature stands well above that error
    /// and says nothing where both the measurement and the prediction are
    /// under it. (A variance growing as the prediction falls would reward,
    /// or with its normalisation punish, wherever the model's line has a
    /// notch.) ln x itself where there is no absolute error: the fits call
    /// this at every grid node.
    pub fn shifted_ln(&self, i: usize, ln_x: f64) -> f64 {
        match self.absolute[i] {
            a if a > 0.0 => (ln_x.exp() + a).ln(),
            _ => ln_x,
        }
    }
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig::uniform(0.05)
    }
}
