//! Commissioning the two-bearing fit, with a sensor at each bearing: each
//! sensor's baseline windows against the calibrated machine's two-sensor
//! map at the stated state give that sensor's correction, as the one-sensor
//! commissioning's does (`correct`). The calibration itself is the twin
//! sensor's (`commission`): it is one machine file for both.
//!
//! Each pedestal hypothesis (`[asset.commissioning] pedestal_factors`, per
//! bearing) is commissioned on the same baseline: the pedestal pinned at
//! its factor, the calibration redone, its own two-sensor map, and each
//! sensor's correction against that map
//! (`rotortwin_monitor::twin::split::hypothesis`).

use super::{baseline_windows, calibrated, machine_key, nominal_in, nominals, tree_of, CommissionError};
use crate::daemon::config::{HypothesisCommissioning, Settings, SplitCommissioning};
use crate::daemon::twin::{split_map_of, split_spec_for};
use rotortwin_model::machine::MachineFile;
use rotortwin_model::progress::Progress;
use rotortwin_monitor::twin::commission::calibrate::{Setup, Target};
use rotortwin_monitor::twin::commission::{self, Baseline, BaselineWindow};
use rotortwin_monitor::twin::commissioned::Correction;
use rotortwin_monitor::twin::model::Params;
use rotortwin_monitor::twin::reference::{correction_from, residuals};
use rotortwin_monitor::twin::split::hypothesis::{self, PedestalHypothesis};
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
    /// The machine file's calibration (each hypothesis's replaces its
    /// machine file, free set and nominal values) and its targets.
    pub calibration: (&'a Setup<'a>, &'a [Target]),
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
    // Bearing 1's sensor's windows, then bearing 2's.
    let slots = if pair[1] == own_si {
        [&sets[1], &sets[0]]
    } else {
        [&sets[0], &sets[1]]
    };
    let corrections = corrections(&map, slots, (state, inputs.state), inputs.alert, cs).map_err(refused)?;
    let mut hypotheses = Vec::new();
    for bearing in a.machine.file.bearings.ordered().iter().take(2).map(|(n, _)| *n) {
        for &factor in &cs.pedestal_factors {
            let h = PedestalHypothesis { bearing, factor };
            let on = HypothesisOn {
                map: &map,
                slots,
                state: (state, inputs.state),
            };
            if let Some(c) = commission_hypothesis(s, ai, h, &inputs, on, progress)? {
                hypotheses.push(c);
            }
        }
    }
    Ok(Some(SplitCommissioning {
        corrections,
        state,
        hypotheses,
        map_speeds_rpm: map.spec.speed_rpm.clone(),
    }))
}

/// What a hypothesis is commissioned against: the machine file's
/// two-sensor map, each slot's good windows and the state.
struct HypothesisOn<'a> {
    map: &'a SplitMap,
    slots: [&'a Vec<BaselineWindow>; 2],
    state: (SplitParams, Params),
}

/// Commissions one pedestal hypothesis on the baseline. None (with a
/// warning) when the baseline cannot serve it: the data refuse the
/// hypothesis, not the commissioning.
fn commission_hypothesis(
    s: &Settings,
    ai: usize,
    h: PedestalHypothesis,
    inputs: &SplitInputs<'_>,
    on: HypothesisOn<'_>,
    progress: &dyn Progress,
) -> Result<Option<HypothesisCommissioning>, CommissionError> {
    let a = &s.assets[ai];
    let skip = |why: String| {
        tracing::warn!(asset = %a.name, hypothesis = %h.label(), %why, "pedestal hypothesis not commissioned");
        Ok(None)
    };
    let key = h.key();
    let Ok(k) = nominal_in(&tree_of(&a.machine.file), &key) else {
        return skip(format!("the machine file has no `{key}`"));
    };
    let pin = format!("{key}={}", k * h.factor);
    let file = match calibrated(&a.machine.file, std::slice::from_ref(&pin)) {
        Ok(f) => f,
        Err(e) => return skip(e),
    };
    let (base, targets) = inputs.calibration;
    let free: Vec<_> = base.free.iter().filter(|p| p.key != key).cloned().collect();
    let nominal = match nominals(&file, &free) {
        Ok(n) => n,
        Err(e) => return skip(e.to_string()),
    };
    let setup = Setup {
        machine: &file,
        state: base.state,
        probe: base.probe,
        run: base.run,
        free: &free,
        nominal,
    };
    let cal = match commission::calibrate(&setup, targets, &a.commissioning_spec, progress) {
        Ok(c) => c,
        Err(e) => return skip(e.to_string()),
    };
    let mut overrides = vec![pin];
    overrides.extend(cal.overrides());
    let machine = match calibrated(&a.machine.file, &overrides) {
        Ok(m) => m,
        Err(e) => return skip(e),
    };
    let mkey = machine_key(&a.machine.source_sha256, &overrides);
    let spec = hypothesis::map_spec(&on.map.spec);
    let map = split_map_of(s, ai, &machine, &mkey, spec, progress)?;
    let corrections = match corrections(&map, on.slots, on.state, inputs.alert, &a.commissioning_spec) {
        Ok(c) => c,
        Err(e) => return skip(e.to_string()),
    };
    Ok(Some(HypothesisCommissioning {
        pedestal: h,
        overrides,
        calibration_chi2: cal.chi2,
        corrections,
    }))
}

/// Both sensors' corrections (bearing 1's first) of their good windows
/// (`slots`) against a two-sensor map, each checked against the spec's
/// bounds.
fn corrections(
    map: &SplitMap,
    slots: [&Vec<BaselineWindow>; 2],
    state: (SplitParams, Params),
    alert: f64,
    cs: &commission::CommissioningSpec,
) -> Result<[Correction; 2], commission::Refusal> {
    let out = [0, 1].map(|slot| correct(map, slots[slot], slot, state, alert));
    for (c, set) in out.iter().zip(slots) {
        commission::baseline::check_correction(c, set.len(), cs)?;
    }
    Ok(out)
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
