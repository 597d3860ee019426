//! The `[asset.analysis]` config table: the per-sensor pipeline's window,
//! the ISO 20816-3 class of the machine, the envelope band and the line
//! search width, with its checks and the pipeline settings it builds.

use super::{Foundation, MachineGroup, PipelineConfig};
use rotortwin_model::machine::checks::{positive, Checks};
use serde::Deserialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FoundationName {
    Rigid,
    Flexible,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisSection {
    pub window_samples: usize,
    pub overlap: f64,
    pub reorder_depth: usize,
    pub time_tolerance_samples: f64,
    pub machine_group: u8,
    pub foundation: FoundationName,
    pub envelope_band_hz: [f64; 2],
    pub search_bins: usize,
}

impl Default for AnalysisSection {
    fn default() -> Self {
        AnalysisSection {
            window_samples: 4096,
            overlap: 0.5,
            reorder_depth: 4,
            time_tolerance_samples: 0.5,
            machine_group: 2,
            foundation: FoundationName::Rigid,
            envelope_band_hz: [500.0, 1200.0],
            search_bins: 3,
        }
    }
}

impl AnalysisSection {
    /// Checks the table; keys are relative to `issues`' prefix.
    pub fn validate(&self, issues: &mut Checks) {
        if !self.window_samples.is_power_of_two() || !(256..=65536).contains(&self.window_samples) {
            issues.push(
                "window_samples",
                format!("{} is not a power of two in 256..=65536", self.window_samples),
                "use 4096 (1.6 s at 2560 Hz) or 8192",
            );
        }
        if !(self.overlap.is_finite() && (0.0..=0.95).contains(&self.overlap)) {
            issues.push(
                "overlap",
                format!("{} is outside 0..=0.95", self.overlap),
                "use 0.5",
            );
        }
        issues.within("reorder_depth", self.reorder_depth, 1..=1024, "use 4");
        if !positive(self.time_tolerance_samples) {
            issues.push("time_tolerance_samples", "not positive", "use 0.5");
        }
        if self.group().is_none() {
            issues.push(
                "machine_group",
                format!(
                    "ISO 20816-3 has machine groups 1 and 2, not {}",
                    self.machine_group
                ),
                "use 2 for 15-300 kW (the SZLH420 is about 110 kW) or 1 for 300 kW-50 MW",
            );
        }
        let [lo, hi] = self.envelope_band_hz;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
            issues.push(
                "envelope_band_hz",
                format!("[{lo}, {hi}] is not an increasing positive band"),
                "use e.g. [500.0, 1200.0], below half the sample rate",
            );
        }
        if !(1..=64).contains(&self.search_bins) {
            issues.push("search_bins", "outside 1..=64", "use 3");
        }
    }

    pub fn pipeline(&self) -> PipelineConfig {
        PipelineConfig {
            window_samples: self.window_samples,
            overlap: self.overlap,
            reorder_depth: self.reorder_depth,
            time_tolerance_samples: self.time_tolerance_samples,
        }
    }

    /// The ISO 20816-3 machine group (None for a number other than 1 or 2).
    pub fn group(&self) -> Option<MachineGroup> {
        match self.machine_group {
            1 => Some(MachineGroup::Group1),
            2 => Some(MachineGroup::Group2),
            _ => None,
        }
    }

    pub fn foundation(&self) -> Foundation {
        match self.foundation {
            FoundationName::Rigid => Foundation::Rigid,
            FoundationName::Flexible => Foundation::Flexible,
        }
    }

    pub fn envelope_band(&self) -> (f64, f64) {
        let [lo, hi] = self.envelope_band_hz;
        (lo, hi)
    }
}
