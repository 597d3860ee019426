//! The calibration spec (`SPEC.toml`) as typed structs: free parameters by
//! their machine-file keys, targets with measured values and uncertainties,
//! named runs and the solver's settings. Every struct denies unknown fields;
//! the semantic checks are in [`super::check`].

use crate::machine::{deserialize_collecting, Issue};
use serde::Deserialize;
use std::collections::BTreeMap;

/// The whole spec file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    #[serde(default)]
    pub solver: SolverSpec,
    /// Named runs (operating points); a target without `run` uses `default`,
    /// which is the machine file's speed with no time response unless the
    /// spec defines `[runs.default]`.
    #[serde(default)]
    pub runs: BTreeMap<String, RunSpec>,
    #[serde(default)]
    pub parameters: Vec<ParameterSpec>,
    #[serde(default)]
    pub targets: Vec<TargetSpec>,
}

/// How finite differences are taken.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Difference {
    /// One evaluation per parameter (first-order accurate).
    #[default]
    Forward,
    /// Two evaluations per parameter (second-order accurate).
    Central,
}

/// `[solver]`: the Levenberg-Marquardt settings.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSpec {
    /// Largest number of Jacobians (outer iterations).
    pub max_iterations: usize,
    /// Finite-difference step in the transformed (unbounded) parameters.
    pub fd_step: f64,
    pub difference: Difference,
    /// Stop when an accepted step lowers chi^2 by less than this fraction.
    pub chi2_tolerance: f64,
    /// Stop when the step in the transformed parameters is below this.
    pub step_tolerance: f64,
    /// A direction of the scaled Jacobian whose singular value is below this
    /// fraction of the largest is not identifiable.
    pub identifiability_rcond: f64,
}

impl Default for SolverSpec {
    fn default() -> Self {
        SolverSpec {
            max_iterations: 30,
            fd_step: 1e-3,
            difference: Difference::Forward,
            chi2_tolerance: 1e-6,
            step_tolerance: 1e-7,
            identifiability_rcond: 1e-3,
        }
    }
}

/// Where a time response starts.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum IntegratorSpec {
    #[default]
    Fast,
    Reference,
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StartSpec {
    #[default]
    Equilibrium,
    Rest,
}

/// `[runs.NAME]`: one operating point of the model.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// Default: the machine file's `speed_rpm`.
    pub speed_rpm: Option<f64>,
    /// Simulated time; needed by time-response targets [s].
    pub duration_s: Option<f64>,
    #[serde(default = "default_dt")]
    pub dt_s: f64,
    /// Left out of the time-response targets (transients) [s].
    #[serde(default)]
    pub discard_s: f64,
    #[serde(default)]
    pub start: StartSpec,
    /// Ramp of the die load when starting from rest [s].
    #[serde(default)]
    pub ramp_s: f64,
    /// The time integrator: "fast" (default; discrete modal coordinates
    /// with a linearised Newton step) or "reference" (the full band model).
    #[serde(default)]
    pub integrator: IntegratorSpec,
    /// Fast integrator: keep at most this many modes (default: all).
    pub max_modes: Option<usize>,
    /// Record every k-th step.
    #[serde(default = "one")]
    pub output_every: usize,
    /// Modes computed for the modal targets.
    #[serde(default = "twelve")]
    pub modes: usize,
    /// Machine-file overrides of this run, `KEY=VALUE` as with `--set`.
    #[serde(default)]
    pub set: Vec<String>,
}

fn default_dt() -> f64 {
    1e-4
}
fn one() -> usize {
    1
}
fn twelve() -> usize {
    12
}

impl Default for RunSpec {
    fn default() -> Self {
        RunSpec {
            speed_rpm: None,
            duration_s: None,
            dt_s: default_dt(),
            discard_s: 0.0,
            start: StartSpec::Equilibrium,
            ramp_s: 0.0,
            integrator: IntegratorSpec::Fast,
            max_modes: None,
            output_every: 1,
            modes: 12,
            set: vec![],
        }
    }
}

/// `[[parameters]]`: one free parameter.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ParameterSpec {
    /// Machine-file key, dotted with the paper's 1-based numbers
    /// (`bearings.1.stiffness_n_per_m`).
    pub key: String,
    /// Lower bound (exclusive), in the key's unit.
    pub lower: f64,
    /// Upper bound (exclusive); without it the parameter is only bounded
    /// below and fitted as `lower + exp(z)`.
    pub upper: Option<f64>,
    /// Start value; default: the machine file's value.
    pub start: Option<f64>,
    pub prior: Option<Prior>,
}

/// A Gaussian prior on a parameter, in the key's unit.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Prior {
    pub value: f64,
    pub sigma: f64,
}

/// What a target measures.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Quantity {
    /// Displacement of the static equilibrium under the steady loads.
    StaticOffset,
    /// Mean of a time response (after `discard_s`).
    Mean,
    /// Largest |displacement| of a time response.
    MaxAbs,
    /// Peak-to-peak of a time response.
    PeakToPeak,
    /// Frequency of the spectral line near `near_hz` of a time response.
    LineFrequency,
    /// Amplitude of that line.
    LineAmplitude,
    /// Damped natural frequency of the mode near `near_hz`.
    ModalFrequency,
    /// Damping ratio of that mode.
    ModalDamping,
}

impl Quantity {
    pub fn name(self) -> &'static str {
        match self {
            Quantity::StaticOffset => "static-offset",
            Quantity::Mean => "mean",
            Quantity::MaxAbs => "max-abs",
            Quantity::PeakToPeak => "peak-to-peak",
            Quantity::LineFrequency => "line-frequency",
            Quantity::LineAmplitude => "line-amplitude",
            Quantity::ModalFrequency => "modal-frequency",
            Quantity::ModalDamping => "modal-damping",
        }
    }
    /// Whether the quantity comes from a time response.
    pub fn needs_time_response(self) -> bool {
        matches!(
            self,
            Quantity::Mean
                | Quantity::MaxAbs
                | Quantity::PeakToPeak
                | Quantity::LineFrequency
                | Quantity::LineAmplitude
        )
    }
    pub fn is_modal(self) -> bool {
        matches!(self, Quantity::ModalFrequency | Quantity::ModalDamping)
    }
    pub fn is_line(self) -> bool {
        matches!(self, Quantity::LineFrequency | Quantity::LineAmplitude)
    }
    /// Displacements need a place (node or pedestal) and an axis.
    pub fn needs_place(self) -> bool {
        !self.is_modal()
    }
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WhirlSpec {
    Forward,
    Backward,
    Planar,
}

/// `[[targets]]`: one measured quantity. The value and its uncertainty carry
/// the quantity's unit in their names: `measured_mm`/`measured_um` and
/// `sigma_mm`/`sigma_um` for displacements, `measured_hz`/`sigma_hz` for
/// frequencies, plain `measured`/`sigma` for a damping ratio.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// Label in the residual table; default: made from the quantity and place.
    pub name: Option<String>,
    /// The run (`[runs.NAME]`) that computes it.
    #[serde(default = "default_run")]
    pub run: String,
    pub quantity: Quantity,
    /// The paper's node number.
    pub node: Option<usize>,
    /// The paper's bearing number, for that bearing's pedestal.
    pub pedestal: Option<usize>,
    pub axis: Option<Axis>,
    /// Where the line or mode is at the start [Hz].
    pub near_hz: Option<f64>,
    /// Half-width of the window a line is searched in, around its frequency
    /// at the current parameters [Hz]; default: 5 frequency bins.
    pub band_hz: Option<f64>,
    /// For modal targets: only modes of this whirl are candidates at the start.
    pub whirl: Option<WhirlSpec>,
    pub measured_mm: Option<f64>,
    pub sigma_mm: Option<f64>,
    pub measured_um: Option<f64>,
    pub sigma_um: Option<f64>,
    pub measured_hz: Option<f64>,
    pub sigma_hz: Option<f64>,
    pub measured: Option<f64>,
    pub sigma: Option<f64>,
}

fn default_run() -> String {
    "default".to_string()
}

/// Parses the spec's TOML, collecting every schema error with its dotted key.
pub fn parse(text: &str) -> Result<Spec, Vec<Issue>> {
    let tree = match toml::from_str::<toml::Table>(text) {
        Ok(t) => toml::Value::Table(t),
        Err(e) => {
            return Err(vec![Issue {
                key: "(file)".into(),
                message: format!("not valid TOML: {e}"),
                fix: "correct the TOML syntax at the line shown".into(),
            }])
        }
    };
    match deserialize_collecting::<Spec>(tree) {
        (Some(spec), issues) if issues.is_empty() => Ok(spec),
        (_, issues) => Err(issues),
    }
}
