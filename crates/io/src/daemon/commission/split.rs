//! Commissioning the two-bearing fit, with a sensor at each bearing: each
//! sensor's baseline windows against the calibrated machine's two-sensor
//! map at the stated state give that sensor's correction, as the one-sensor
//! commissioning's does (`correct`). The calibration itself is the twin
//! sensor's (`commission`): it is one machine file for both.

use super::{baseline_windows, CommissionError};
use crate::daemon::config::{Settings, SplitCommissioning};
use crate::daemon::twin::{split_map_of, split_spec_for};
use rotortwin_model::machine::MachineFile;
use rotortwin_model::progress::Progress;
use rotortwin_monitor::twin::commission::{self, Baseline, BaselineWindow};
use rotortwin_monitor::twin::commissioned::Correction;
use rotortwin_monitor::twin::model::Params;
use rotortwin_monitor::twin::reference::{correction_from, residuals};
use rotortwin_monitor::twin::split::map::{SplitMap, SplitParams};
use std::path::Path;

/// What the two-bearing commissioning needs of the one-sensor one.
pub(super) struct SplitInputs<'a> {
    /// The calibrated machine file and its cache identity.
    pub machine: (&'a MachineFile, &'a str),
    pub state: Params,
    /// The twin sensor's baseline windows and their statistics.
    pub own: (&'a [BaselineWindow], &'a Baseline),
    /// The map's speed range and the ISO group's B/C and C/D [mm/s].
    pub limits: ((f64, f64), (f64, f64)),
    pub alert: f64,
}

/// The two-bearing references of asset `ai` (None without a sensor at each
/// bearing), or why the other sensor's baseline cannot serve.
pub(super) fn commission_split(
    s: &Settings,
    ai: usize,
    session: &Path,
    inputs: SplitInputs<'_>,
    progress: &dyn Progress,
) -> Result<Option<SplitCommissioning>, CommissionError> {
    let a = &s.assets[ai];
    let (Some(pair), Some(own_si), Some(spec)) = (a.split_sensors, a.twin_sensor, split_spec_for(s, ai))
    else {
        return Ok(None);
    };
    let refused = |refusal| CommissionError::Refused {
        asset: a.name.clone(),
        refusal,
    };
    // The other sensor's windows: the same replay with it as the twin's.
    let other_si = if pair[0] == own_si { pair[1] } else { pair[0] };
    let mut other = s.clone();
    other.assets[ai].twin_sensor = Some(other_si);
    let windows = baseline_windows(&other, ai, session, progress)?;
    let cs = &a.commissioning_spec;
    let baseline = Baseline::of(&windows, cs, inputs.limits.0, inputs.limits.1).map_err(refused)?;
    let (machine, key) = inputs.machine;
    let map = split_map_of(s, ai, machine, key, spec, progress)?;
    let state = SplitParams {
        clearance_m: [inputs.state.clearance_m; 2],
        eccentricity_m: inputs.state.eccentricity_m,
    };
    let good = |w: &[BaselineWindow], b: &Baseline| -> Vec<BaselineWindow> {
        b.good.iter().map(|&i| w[i].clone()).collect()
    };
    let (own_windows, own_baseline) = inputs.own;
    let sets = [good(own_windows, own_baseline), good(&windows, &baseline)];
    let own_slot = usize::from(pair[1] == own_si);
    let mut corrections = Vec::with_capacity(2);
    for slot in 0..2 {
        let set = if slot == own_slot { &sets[0] } else { &sets[1] };
        let c = correct(&map, set, slot, (state, inputs.state), inputs.alert);
        commission::baseline::check_correction(&c, set.len(), cs).map_err(refused)?;
        corrections.push(c);
    }
    let corrections: [Correction; 2] = [corrections.remove(0), corrections.remove(0)];
    Ok(Some(SplitCommissioning { corrections, state }))
}

/// Sensor `slot`'s correction (0: bearing 1's) of its good windows against
/// the two-sensor map at the stated state.
fn correct(
    map: &SplitMap,
    good: &[BaselineWindow],
    slot: usize,
    (state, combined): (SplitParams, Params),
    alert: f64,
) -> Correction {
    let r: Vec<_> = good
        .iter()
        .map(|w| residuals(w.speed_rpm, &w.features, &map.predict(w.speed_rpm, state)[slot]))
        .collect();
    correction_from(&r, combined, alert, String::new())
}
