//! The two-bearing fit of an asset, as the core builds it from the asset's
//! config and commissioning.

use crate::daemon::config::{Asset, Commissioning, SplitCommissioning};
use crate::daemon::twin::SplitMaps;
use rotortwin_monitor::twin::split::hypothesis::Hypothesis;
use rotortwin_monitor::twin::split::map::{SplitMap, SplitParams};
use rotortwin_monitor::twin::split::{BearingSplit, SplitSetup};
use std::sync::Arc;

/// The two-bearing fit of an asset with a sensor at each bearing: at the
/// machine file's state uncommissioned, at the commissioning's (and with
/// its references) when commissioned with both sensors.
pub(super) fn split_of(a: &Asset, maps: SplitMaps) -> BearingSplit {
    let map = maps.base;
    let (machine, _) = a.twin_machine();
    let bearings = machine.bearings.ordered();
    let nominal = SplitParams {
        clearance_m: [
            bearings[0].1.clearance_um * 1e-6,
            bearings[1].1.clearance_um * 1e-6,
        ],
        eccentricity_m: machine.die.eccentricity_m,
    };
    let rpm = map.spec.nominal_rpm();
    let lines = map
        .spec
        .nodes
        .map(|node| rotortwin_monitor::twin::map::lines_at(machine, node, rpm));
    let b = rotortwin_monitor::monitor::iso::boundaries_mm_per_s(a.group, a.foundation);
    let setup = SplitSetup {
        numbers: [bearings[0].0, bearings[1].0],
        nominal,
        lines,
        window_s: a.pipeline.window_samples as f64 / map.spec.fs_hz,
        iso_alert_mm_s: b[1],
    };
    let split = BearingSplit::new(map.clone(), setup, a.twin.clone());
    match &a.commissioning {
        Commissioning::Active(c) => match &c.split {
            Some(sc) => {
                let hypotheses = hypotheses_of(a, &maps.hypotheses, sc);
                split.commissioned(sc.corrections.clone(), sc.state, hypotheses)
            }
            None => split,
        },
        _ => split,
    }
}

/// The commissioned pedestal hypotheses of a split with their maps (one
/// without a map is left out; `twin::split_maps` said why).
fn hypotheses_of(a: &Asset, maps: &[Option<Arc<SplitMap>>], sc: &SplitCommissioning) -> Vec<Hypothesis> {
    if maps.len() != sc.hypotheses.len() {
        tracing::warn!(asset = %a.name, "the pedestal hypotheses' maps do not match the commissioning; they are left out");
        return Vec::new();
    }
    sc.hypotheses
        .iter()
        .zip(maps)
        .filter_map(|(h, m)| {
            Some(Hypothesis {
                pedestal: h.pedestal,
                map: m.clone()?,
                corrections: h.corrections.clone(),
            })
        })
        .collect()
}
