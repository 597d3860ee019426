//! How much each feature of the twin's map moves with the parameters it
//! estimates: d ln(feature) per +10 um of bearing clearance and per +0.5 mm
//! of roller eccentricity, by central differences on the map, next to the
//! map's spread (window-to-window and roughness, ln units) at the point. A
//! sensitivity well under the spread carries little information.

use super::features::{Features, N, NAMES};
use super::map::SensitivityMap;
use super::model::Params;
use serde::Serialize;

/// Half the clearance step of the central difference [um] (10 um in all).
pub const CLEARANCE_HALF_STEP_UM: f64 = 5.0;
/// Half the eccentricity step of the central difference [m] (0.5 mm in all).
pub const ECCENTRICITY_HALF_STEP_M: f64 = 0.00025;
/// Values are floored here before their log is taken [m/s^2].
const FLOOR: f64 = 1e-12;

/// One feature's sensitivity at one point of the parameters. The fields are
/// in alphabetical order, the order of the keys of `sensitivity.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sensitivity {
    pub clearance_um: f64,
    /// ln(feature) at +0.25 mm less ln(feature) at -0.25 mm of eccentricity.
    pub dln_per_0p5mm_eccentricity: f64,
    /// ln(feature) at +5 um less ln(feature) at -5 um of clearance.
    pub dln_per_10um_clearance: f64,
    pub eccentricity_m: f64,
    pub feature: &'static str,
    pub spread_ln: f64,
    pub value_m_per_s2: f64,
}

/// Every feature's sensitivity at (`clearance_um`, `eccentricity_m`), in the
/// order of [`NAMES`], with `predict` giving the features at a parameter
/// point.
pub fn at(predict: impl Fn(Params) -> Features, clearance_um: f64, eccentricity_m: f64) -> Vec<Sensitivity> {
    let f = |c: f64, e: f64| {
        predict(Params {
            clearance_m: c * 1e-6,
            eccentricity_m: e,
        })
    };
    let (c, e) = (clearance_um, eccentricity_m);
    let f0 = f(c, e);
    let (dc, de) = (CLEARANCE_HALF_STEP_UM, ECCENTRICITY_HALF_STEP_M);
    let (fc1, fc0) = (f(c + dc, e), f(c - dc, e));
    let (fe1, fe0) = (f(c, e + de), f(c, e - de));
    let ln = |x: f64| x.max(FLOOR).ln();
    (0..N)
        .map(|k| Sensitivity {
            clearance_um: c,
            dln_per_0p5mm_eccentricity: ln(fe1.values[k]) - ln(fe0.values[k]),
            dln_per_10um_clearance: ln(fc1.values[k]) - ln(fc0.values[k]),
            eccentricity_m: e,
            feature: NAMES[k],
            spread_ln: f0.spread[k],
            value_m_per_s2: f0.values[k],
        })
        .collect()
}

/// The sensitivities of `map` at `speed_rpm` at each clearance of
/// `clearances_um` and one eccentricity, clearance by clearance.
pub fn table(
    map: &SensitivityMap,
    speed_rpm: f64,
    clearances_um: &[f64],
    eccentricity_m: f64,
) -> Vec<Sensitivity> {
    clearances_um
        .iter()
        .flat_map(|&c| at(|p| map.predict(speed_rpm, p), c, eccentricity_m))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Features growing as exp(a c + b e): exact log differences.
    fn exponential(p: Params) -> Features {
        let mut f = Features::default();
        let (c_um, e) = (p.clearance_m * 1e6, p.eccentricity_m);
        for k in 0..N {
            f.values[k] = (0.01 * k as f64 * c_um + 2.0 * e).exp();
            f.spread[k] = 0.1 + k as f64;
        }
        f.values[N - 1] = 0.0;
        f
    }

    #[test]
    fn central_differences_should_give_the_log_slope_per_step_and_floor_zero_values() {
        let s = at(exponential, 40.0, 0.1);
        assert_eq!(s.len(), N);
        for (k, x) in s.iter().enumerate().take(N - 1) {
            assert_eq!(x.feature, NAMES[k]);
            assert!((x.dln_per_10um_clearance - 0.1 * k as f64).abs() < 1e-9, "{x:?}");
            assert!(
                (x.dln_per_0p5mm_eccentricity - 2.0 * 0.0005).abs() < 1e-9,
                "{x:?}"
            );
            assert!((x.value_m_per_s2 - (0.4 * k as f64 + 0.2).exp()).abs() < 1e-9);
            assert_eq!(x.spread_ln, 0.1 + k as f64);
            assert_eq!((x.clearance_um, x.eccentricity_m), (40.0, 0.1));
        }
        // A zero feature is floored, not -inf: no change either way.
        assert_eq!(s[N - 1].dln_per_10um_clearance, 0.0);
    }

    #[test]
    fn the_json_should_have_the_files_keys_in_the_files_order() {
        let flat = |_: Params| Features {
            values: [2.0; N],
            spread: [0.5; N],
            ..Default::default()
        };
        let s = at(flat, 10.0, 0.1);
        assert_eq!(
            serde_json::to_string(&s[0]).unwrap(),
            r#"{"clearance_um":10.0,"dln_per_0p5mm_eccentricity":0.0,"dln_per_10um_clearance":0.0,"eccentricity_m":0.1,"feature":"mesh_x","spread_ln":0.5,"value_m_per_s2":2.0}"#
        );
    }

    #[test]
    fn the_table_should_read_the_map_at_each_clearance_in_turn() {
        use super::super::map::MapSpec;
        let mut spec = MapSpec::default_for(300.0, 2, true);
        spec.speed_rpm = vec![295.0, 300.0, 305.0];
        spec.clearance_um = vec![0.0, 10.0, 20.0, 30.0];
        spec.eccentricity_m = vec![0.1, 0.101];
        // Feature 0 is exp(0.05 c) (linear in log, so read exactly), the
        // others constant; points speed-major, then clearance, then eccentricity.
        let mut points = Vec::new();
        for _ in &spec.speed_rpm {
            for c in &spec.clearance_um {
                for _ in &spec.eccentricity_m {
                    let mut values = [1e-3; N];
                    values[0] = (0.05 * c).exp() * 1e-3;
                    points.push(Features {
                        values,
                        ..Default::default()
                    });
                }
            }
        }
        let json = serde_json::json!({"spec": spec, "key": "k", "points": points});
        let map: SensitivityMap = serde_json::from_value(json).unwrap();
        let t = table(&map, 300.0, &[10.0, 15.0], 0.1);
        assert_eq!(t.len(), 2 * N);
        assert_eq!((t[0].clearance_um, t[N].clearance_um), (10.0, 15.0));
        for row in [&t[0], &t[N]] {
            assert_eq!(row.feature, NAMES[0]);
            assert!((row.dln_per_10um_clearance - 0.5).abs() < 1e-9, "{row:?}");
            assert!(row.dln_per_0p5mm_eccentricity.abs() < 1e-9, "{row:?}");
        }
        assert!(t[1].dln_per_10um_clearance.abs() < 1e-9);
        assert!((t[N].value_m_per_s2 - (0.75f64).exp() * 1e-3).abs() < 1e-12);
    }
}
