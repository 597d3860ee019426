use super::hypothesis::{Hypothesis, PedestalHypothesis};
use super::map::{SplitMap, SplitSpec};
use super::*;
use crate::twin::features::N;

/// An analytic two-sensor map: each feature `exp(a c1 + b c2 + d (e - 0.1))`
/// in log (c in um, e in mm), linear so the map interpolates it exactly.
/// Sensor 0's features lean on bearing 1, sensor 1's on bearing 2, and the
/// mesh lines (features 0 and 1) move oppositely with the two clearances,
/// as on the SZLH420's model (module docs).
fn coefficients(s: usize, k: usize) -> (f64, f64, f64) {
    let own = 0.02 + 0.004 * k as f64;
    let other = 0.006 - 0.0015 * k as f64;
    let (a, b) = if s == 0 { (own, other) } else { (other, own) };
    let (a, b) = if k < 2 { (-a, b) } else { (a, b) };
    (a, b, 0.1 + 0.05 * k as f64)
}

fn value(s: usize, k: usize, c_um: [f64; 2], e_m: f64) -> f64 {
    let (a, b, d) = coefficients(s, k);
    (a * c_um[0] + b * c_um[1] + d * (e_m - 0.1) * 1e3 - 2.0).exp()
}

fn analytic_map() -> SplitMap {
    let mut spec = SplitSpec::default_for(300.0, [2, 9], true);
    spec.speed_rpm = vec![295.0, 300.0, 305.0];
    let mut points = Vec::new();
    for _ in &spec.speed_rpm {
        for &c1 in &spec.clearance_um {
            for &c2 in &spec.clearance_um {
                for &e in &spec.eccentricity_m {
                    points.push([0, 1].map(|s| Features {
                        values: std::array::from_fn(|k| value(s, k, [c1, c2], e)),
                        ..Default::default()
                    }));
                }
            }
        }
    }
    SplitMap::assemble("analytic".into(), spec, points)
}

/// A measured window of sensor `s` at the truth, 1 % noise under each
/// feature.
fn window(s: usize, t0_ns: i64, c_um: [f64; 2], e_m: f64) -> Pending {
    let values: [f64; N] = std::array::from_fn(|k| value(s, k, c_um, e_m));
    Pending {
        t0_ns,
        // Each its own capture: full evidence.
        stretch_t0_ns: Some(t0_ns),
        speed_rpm: 300.0,
        features: Features {
            values,
            noise: values.map(|v| 0.01 * v),
            ..Default::default()
        },
    }
}

fn split() -> BearingSplit {
    let nominal = SplitParams {
        clearance_m: [10e-6, 10e-6],
        eccentricity_m: 0.1,
    };
    let lines = Lines {
        mesh_hz: 600.0,
        vc_hz: 40.0,
    };
    let setup = SplitSetup {
        numbers: [1, 2],
        nominal,
        lines: [lines; 2],
        window_s: 1.6,
        iso_alert_mm_s: 4.5,
    };
    BearingSplit::new(Arc::new(analytic_map()), setup, TwinSettings::default())
}

const S: i64 = 1_000_000_000;

/// A capture every 12 h, as the bundled sessions' plant time.
const CAPTURE: i64 = 12 * 3600 * S;

#[test]
fn the_analytic_map_should_interpolate_exactly_so_the_tests_below_test_the_fit() {
    let m = analytic_map();
    let p = SplitParams {
        clearance_m: [33e-6, 12e-6],
        eccentricity_m: 0.1003,
    };
    let f = m.predict(300.0, p);
    for s in 0..2 {
        for k in 0..N {
            let want = value(s, k, [33.0, 12.0], 0.1003);
            assert!((f[s].values[k] / want - 1.0).abs() < 1e-9, "{s} {k}");
            // Linear in log: no roughness.
            assert!(f[s].spread[k] < 1e-9, "{s} {k} {}", f[s].spread[k]);
        }
    }
}

/// Wear of bearing 1 only, from 10 to 60 um over 25 window pairs after 5
/// learning windows at the nominal state: bearing 1 follows within 3 um,
/// bearing 2 stays within 3 um of its 10 um, and the eccentricity within
/// 0.1 mm. (The features carry the 5 % model floor of the default settings,
/// so one pair resolves a clearance to a few um; the filters average.)
#[test]
fn wear_at_bearing_1_only_should_raise_bearing_1_and_leave_bearing_2() {
    let mut sp = split();
    let mut t = 0;
    for _ in 0..5 {
        assert!(!sp.on_window(0, window(0, t, [10.0, 10.0], 0.1)));
        assert!(!sp.on_window(1, window(1, t, [10.0, 10.0], 0.1)));
        t += CAPTURE;
    }
    assert!(!sp.is_ready());
    for i in 0..=25 {
        let c1 = 10.0 + 2.0 * i as f64;
        sp.on_window(0, window(0, t, [c1, 10.0], 0.1));
        assert!(sp.on_window(1, window(1, t, [c1, 10.0], 0.1)), "pair {i} fits");
        t += CAPTURE;
    }
    assert!(sp.is_ready());
    let b = sp.bearings();
    assert_eq!((b[0].bearing, b[1].bearing), (1, 2));
    assert!((b[0].clearance_um.value - 60.0).abs() < 3.0, "{b:?}");
    assert!((b[1].clearance_um.value - 10.0).abs() < 3.0, "{b:?}");
    assert!(
        (sp.params().eccentricity_m - 0.1).abs() < 1e-4,
        "{:?}",
        sp.params()
    );
    assert_eq!(sp.largest(), 0);
}

/// A sensor whose partner stops sending is fitted alone, one window late
/// (when its next window shows the partner never came), and still follows
/// its own bearing.
#[test]
fn a_window_without_its_partner_should_be_fitted_alone_at_the_sensors_next_window() {
    let mut sp = split();
    let mut t = 0;
    for _ in 0..5 {
        sp.on_window(0, window(0, t, [10.0, 10.0], 0.1));
        sp.on_window(1, window(1, t, [10.0, 10.0], 0.1));
        t += CAPTURE;
    }
    // The first lone window waits for its partner.
    assert!(!sp.on_window(1, window(1, t, [10.0, 40.0], 0.1)));
    for _ in 0..20 {
        t += CAPTURE;
        assert!(sp.on_window(1, window(1, t, [10.0, 40.0], 0.1)));
    }
    let b = sp.bearings();
    assert!((b[1].clearance_um.value - 40.0).abs() < 4.0, "{b:?}");
    assert_eq!(sp.state.fitted, 20);
}

/// The learnt reference takes out a plant's constant difference from the
/// model: every feature 20 % stronger on sensor 0 and 15 % weaker on sensor
/// 1 reads as no drift at all.
#[test]
fn a_constant_model_form_difference_should_be_learnt_away_not_read_as_drift() {
    let mut sp = split();
    let scaled = |mut w: Pending, f: f64| {
        w.features.values.iter_mut().for_each(|v| *v *= f);
        w.features.noise.iter_mut().for_each(|v| *v *= f);
        w
    };
    for i in 0..30 {
        let t = i * CAPTURE;
        sp.on_window(0, scaled(window(0, t, [10.0, 10.0], 0.1), 1.2));
        sp.on_window(1, scaled(window(1, t, [10.0, 10.0], 0.1), 0.85));
    }
    let b = sp.bearings();
    for e in &b {
        assert!((e.clearance_um.value - 10.0).abs() < 1.5, "{b:?}");
    }
    assert!(
        (sp.params().eccentricity_m - 0.1).abs() < 5e-5,
        "{:?}",
        sp.params()
    );
}

/// A plant whose even features move half as fast again with bearing 1's
/// clearance as the analytic map's (another pedestal would change how the
/// lines move with the clearance, not only their level): ln of its
/// features over the map's.
fn rival_log(s: usize, k: usize, c_um: [f64; 2]) -> f64 {
    let (a, _, _) = coefficients(s, k);
    if k.is_multiple_of(2) {
        0.5 * a * (c_um[0] - 10.0)
    } else {
        0.0
    }
}

fn rival_window(s: usize, t0_ns: i64, c_um: [f64; 2], e_m: f64) -> Pending {
    let mut w = window(s, t0_ns, c_um, e_m);
    for k in 0..N {
        let r = rival_log(s, k, c_um).exp();
        w.features.values[k] *= r;
        w.features.noise[k] *= r;
    }
    w
}

/// The rival plant's map, of the analytic map's grid.
fn rival_map() -> SplitMap {
    let mut m = analytic_map();
    let spec = m.spec.clone();
    let mut i = 0;
    for _ in &spec.speed_rpm {
        for &c1 in &spec.clearance_um {
            for &c2 in &spec.clearance_um {
                for _ in &spec.eccentricity_m {
                    for (s, f) in m.points[i].iter_mut().enumerate() {
                        for k in 0..N {
                            f.values[k] *= rival_log(s, k, [c1, c2]).exp();
                        }
                    }
                    i += 1;
                }
            }
        }
    }
    SplitMap::assemble("rival".into(), spec, m.points)
}

/// A split commissioned at 10/10 um, e = 0.1 on five baseline pairs of the
/// plant (`rival` or the map's own), with the rival as a hypothesis when
/// `with_rival`.
fn commissioned(rival: bool, with_rival: bool) -> BearingSplit {
    let base = Arc::new(analytic_map());
    let other = Arc::new(rival_map());
    let at = SplitParams {
        clearance_m: [10e-6, 10e-6],
        eccentricity_m: 0.1,
    };
    let state = Params {
        clearance_m: 10e-6,
        eccentricity_m: 0.1,
    };
    let corrections = |m: &SplitMap| {
        [0, 1].map(|s| {
            let r: Vec<_> = (0..5)
                .map(|i| {
                    let w = if rival {
                        rival_window(s, i, [10.0, 10.0], 0.1)
                    } else {
                        window(s, i, [10.0, 10.0], 0.1)
                    };
                    reference::residuals(300.0, &w.features, &m.predict(300.0, at)[s])
                })
                .collect();
            reference::correction_from(&r, state, 4.5, "t".into())
        })
    };
    let hypotheses = if with_rival {
        vec![Hypothesis {
            pedestal: PedestalHypothesis {
                bearing: 2,
                factor: 0.9,
            },
            corrections: corrections(&other),
            map: other,
        }]
    } else {
        Vec::new()
    };
    split().commissioned(corrections(&base), at, hypotheses)
}

/// Wears bearing 1 from 10 to 50 um over 21 pairs of the plant.
fn wear(sp: &mut BearingSplit, rival: bool) {
    for i in 0..=20 {
        let c = [10.0 + 2.0 * i as f64, 10.0];
        let t = (i as i64 + 10) * CAPTURE;
        let w = |s| {
            if rival {
                rival_window(s, t, c, 0.1)
            } else {
                window(s, t, c, 0.1)
            }
        };
        sp.on_window(0, w(0));
        sp.on_window(1, w(1));
    }
}

/// The premise: the map alone misreads the rival plant's wear (its even
/// features say more wear than its odd ones). With the rival as a
/// hypothesis the evidence finds it (weight above 0.95) and bearing 1
/// reads within 3 um of its 50; on the map's own plant the map's member
/// keeps the weight and the same reading.
#[test]
fn a_pedestal_hypothesis_should_win_on_its_plant_and_lose_on_the_machine_files() {
    let mut alone = commissioned(true, false);
    wear(&mut alone, true);
    let misread = alone.bearings()[0].clearance_um.value;
    println!("the map alone reads the rival's bearing 1 at {misread:.1} um for 50");
    assert!(
        (misread - 50.0).abs() > 5.0,
        "the map alone reads the rival's wear: {misread}"
    );
    let mut both = commissioned(true, true);
    wear(&mut both, true);
    let h = both.pedestals();
    assert!(
        h[0].bearing.is_none() && h[1].bearing.is_some() && h[1].weight > 0.95,
        "{h:?}"
    );
    let b = both.bearings();
    assert!(
        (b[0].clearance_um.value - 50.0).abs() < 3.0,
        "{b:?} (alone {misread})"
    );
    assert!((b[1].clearance_um.value - 10.0).abs() < 2.0, "{b:?}");
    let mut own = commissioned(false, true);
    wear(&mut own, false);
    let h = own.pedestals();
    assert!(h[0].weight > 0.95, "{h:?}");
    let b = own.bearings();
    assert!((b[0].clearance_um.value - 50.0).abs() < 3.0, "{b:?}");
}

/// A saved state comes back; one with another grid is refused.
#[test]
fn a_restored_state_should_carry_on_and_a_malformed_one_should_be_refused() {
    let mut sp = split();
    for i in 0..12 {
        let t = i * CAPTURE;
        sp.on_window(0, window(0, t, [30.0, 10.0], 0.1));
        sp.on_window(1, window(1, t, [30.0, 10.0], 0.1));
    }
    let saved: SplitState = serde_json::from_str(&serde_json::to_string(&sp.state).unwrap()).unwrap();
    let mut back = split();
    back.restore(saved.clone());
    // JSON keeps a float to its last bit or so.
    let (a, b) = (back.params(), sp.params());
    for k in 0..2 {
        assert!(
            (a.clearance_m[k] / b.clearance_m[k] - 1.0).abs() < 1e-12,
            "{a:?} {b:?}"
        );
    }
    assert!((a.eccentricity_m / b.eccentricity_m - 1.0).abs() < 1e-12);
    assert_eq!(back.state.fitted, sp.state.fitted);
    let mut bad = saved;
    bad.members[0].joint.p.pop();
    let mut fresh = split();
    fresh.restore(bad);
    assert_eq!(fresh.state.fitted, 0);
}

/// The physics the two-bearing fit rests on (module docs), from the model
/// itself at 300 r/min, e = 0.100 m: bearing 1's clearance from 10 to 70 um
/// lowers the x mesh line at both sensors by more than 30 % (measured: 46 %
/// at node 2, 48 % at node 9), bearing 2's raises it by more than 30 %
/// (53 %, 52 %). The bounds are a third below the measured changes; what
/// the test guards is their signs and sizes, which make the two
/// clearances separable, not their digits.
#[test]
fn the_two_bearings_clearances_should_move_the_mesh_line_in_opposite_directions() {
    use crate::twin::features::{features, Feature};
    use crate::twin::map::lines_at;
    use crate::twin::model::{sensor_accels_of, Probe, RunSpec};
    let f = rotortwin_model::machine::bundled(&[]).unwrap();
    let spec = RunSpec {
        fs_hz: 2560.0,
        samples: 4096,
        settle_s: 0.6,
        oversample: 4,
        fast_integrator: true,
    };
    let probes = [2, 9].map(|node| Probe { node, pedestal: true });
    let mesh = |c: [f64; 2]| -> [f64; 2] {
        let p = SplitParams {
            clearance_m: c.map(|v| v * 1e-6),
            eccentricity_m: 0.1,
        };
        let runs = sensor_accels_of(&map::with_split(&f, p), 300.0, &probes, &spec).unwrap();
        [0, 1].map(|s| {
            let l = lines_at(&f, probes[s].node, 300.0);
            features(&runs[s].0, &runs[s].1, 2560.0, l).value(Feature::MeshX)
        })
    };
    let (base, worn_1, worn_2) = (mesh([10.0, 10.0]), mesh([70.0, 10.0]), mesh([10.0, 70.0]));
    for s in 0..2 {
        let (r1, r2) = (worn_1[s] / base[s], worn_2[s] / base[s]);
        println!("sensor {s}: bearing 1 worn x{r1:.3}, bearing 2 worn x{r2:.3}");
        assert!(r1 < 0.7, "sensor {s}: {r1}");
        assert!(r2 > 1.3, "sensor {s}: {r2}");
    }
}
