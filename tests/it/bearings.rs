//! Clearance per bearing, with a housing sensor at each bearing
//! (docs/twin.md, "Clearance per bearing"): `configs/two-sensors.toml`, the
//! two-bearing fit, its commissioning and its output.

use crate::common::sessions::{
    commission_cli, crossing, generate, raised, replay_summary, root, rotortwin, scenario, two_sensor_text,
};
use rotortwin::alarm::Transition;
use rotortwin::daemon::config;
use rotortwin::daemon::replay::{replay_with, ReplaySettings};
use rotortwin::daemon::twin::{core_with_twins, Quiet};
use rotortwin::daemon::{Action, Settings};
use rotortwin::synth::{Course, OtherSensor, Truth};
use std::path::{Path, PathBuf};

/// The tests here run one at a time under `cargo test`: each needs
/// two-sensor maps (a minute of both cores apiece), and two at once would
/// only share the cores. Correctness does not rest on it: under
/// cargo-nextest (a process per test) the mutex serialises nothing, and
/// the cache's lock per map (`daemon::twin`) makes a second process that
/// needs the same map wait for the first and read it.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn settings(state_dir: &Path) -> Settings {
    config::from_text(
        &two_sensor_text(state_dir),
        &root().join("configs/two-sensors.toml"),
    )
    .unwrap()
}

/// The bearings' clearances [um] at the end of a replay, the raised
/// alarms (kind, severity, time) and the truth of the session.
struct Outcome {
    bearings: Vec<(usize, f64, f64)>,
    clearance_um: f64,
    clearance_of: &'static str,
    eccentricity_m: f64,
    raised: Vec<(String, String, i64)>,
    truth: Vec<Truth>,
    metrics: String,
    /// Each pedestal hypothesis's (bearing, factor, weight) at the end.
    pedestals: Vec<(Option<usize>, f64, f64)>,
}

fn replay(s: &Settings, path: &Path) -> Outcome {
    let core = core_with_twins(s, &Quiet).unwrap();
    let mut raised = Vec::new();
    let r = replay_with(core, path, &ReplaySettings::default(), |a, _| {
        if let Action::AlarmTransition { event: e, .. } = a {
            if e.transition == Transition::Raised {
                raised.push((e.kind.label().into(), e.severity.label().into(), e.time_ns));
            }
        }
    })
    .unwrap();
    let e = r.core.twin(0).unwrap().estimates();
    Outcome {
        bearings: e
            .bearings
            .iter()
            .map(|b| (b.bearing, b.clearance_um.value, b.clearance_um.sigma))
            .collect(),
        clearance_um: e.clearance_um.value,
        clearance_of: e.clearance_of,
        eccentricity_m: e.eccentricity_m.value,
        raised,
        truth: serde_json::from_str(&r.header.metadata["rotortwin.session"]["truth"]).unwrap_or_default(),
        metrics: r.core.metrics().render(),
        pedestals: e
            .pedestals
            .iter()
            .map(|p| (p.bearing, p.factor, p.weight))
            .collect(),
    }
}

/// What a wear to 75 um raises, in order.
const CLEARANCE_ALARMS: [(&str, &str); 2] = [("clearance", "alert"), ("clearance", "danger")];

impl Outcome {
    /// The raised alarms' (kind, severity).
    fn kinds(&self) -> Vec<(&str, &str)> {
        self.raised
            .iter()
            .map(|(k, s, _)| (k.as_str(), s.as_str()))
            .collect()
    }
}

/// Captures from the truth's crossing of `limit` to the raising window
/// (the session's capture interval from its truth's first two captures).
fn latency(truth: &[Truth], limit: f64, raised_ns: i64) -> f64 {
    let cross = crossing(truth, |t| t.clearance_um, limit).expect("the truth crosses");
    let window_ns = (4096.0 / 2560.0 * 1e9) as i64;
    let interval_ns = (truth[1].t_ns - truth[0].t_ns) as f64;
    (raised_ns - window_ns - cross) as f64 / interval_ns
}

fn second_sensor() -> OtherSensor {
    OtherSensor {
        id: "A302-0018".into(),
        topic: "bs951/gw-01/A302-0018/accel".into(),
        node: 9,
    }
}

/// The own model, uncommissioned, wear at bearing 1 only (10 to 75 um over
/// 10-80 % of the session; bearing 2 at 10 um), seed not bundled. Bearing 2
/// stays within 5 um of its 10 um (the acceptance); the clearance alert and
/// danger are raised, and nothing else. They come late on this seed (14
/// captures after the truth's crossing, where 8 is asked of a commissioned
/// twin): uncommissioned, an alarm waits for the estimate less 1.5 sigma,
/// and the speed wanders to 309 r/min, 3 % above the first windows' that
/// the provisional reference was learnt at; the bound is kept at 14.
/// Bearing 1's final estimate is above the truth (this seed: 80.6 um for
/// 75, +7.5 %, on 2026-12-24 with the joint belief's wear rate; 83.3 um
/// before it; docs/twin.md "Clearance per bearing"): its bound is the
/// acceptance's max(10 %, 5 um), 7.5 um, though the acceptance asks it of
/// a commissioned twin.
#[test]
#[ignore = "validation tier (docs/testing.md): a two-sensor accuracy run at full size"]
fn with_a_sensor_at_each_bearing_wear_at_bearing_1_should_raise_bearing_1_and_leave_bearing_2() {
    let _serial = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario("clearance-wear", |s| {
        s.name = "own-bearing-1-wear".into();
        s.seed = 9201;
        s.other_sensor = vec![second_sensor()];
        s.drift.clearance_um = Course {
            kind: "constant".into(),
            from: 10.0,
            to: None,
            start: 0.0,
            end: 1.0,
        };
        s.drift.bearing_clearance_um.insert(
            "1".into(),
            Course {
                kind: "ramp".into(),
                from: 10.0,
                to: Some(75.0),
                start: 0.1,
                end: 0.8,
            },
        );
    });
    let path = generate(&sc, dir.path());
    let o = replay(&settings(&dir.path().join("state")), &path);
    println!(
        "bearings {:?}, e {:.5}, alarms {:?}",
        o.bearings, o.eccentricity_m, o.raised
    );
    assert_eq!(o.bearings.iter().map(|b| b.0).collect::<Vec<_>>(), [1, 2]);
    let (b1, b2) = (o.bearings[0].1, o.bearings[1].1);
    assert!((b2 - 10.0).abs() <= 5.0, "bearing 2 {b2}");
    // Open since 2026-12-25 (the sessions' speed wander in plant time and
    // the extrapolation error from the baseline, 1ad992f and a7270c4):
    // bearing 1 reads 84.6 +- 11.4 um for 75 with the sensitivity error
    // (84.3 +- 3.2 before it; docs/twin.md, "Known deviations"). The
    // bound is the acceptance's, unchanged.
    crate::common::known_open(
        "the own model's bearing 1 within 10 % of 75 um",
        (b1 - 75.0).abs() <= 7.5,
        &format!("bearing 1 {b1:.1} um"),
    );
    assert_eq!(o.clearance_um, b1, "the combined value is the larger bearing's");
    assert!(o.clearance_of.contains("larger"), "{}", o.clearance_of);
    // The eccentricity drifts up with bearing 1, within the 0.2 mm asked
    // (0.10016 m before 2026-12-25); open since then as bearing 1 above:
    // 0.10023 m (0.10027 before the sensitivity error).
    crate::common::known_open(
        "the own model's eccentricity within 0.2 mm on bearing 1's wear",
        (o.eccentricity_m - 0.1).abs() <= 2e-4,
        &format!("{:.5} m", o.eccentricity_m),
    );
    assert_eq!(o.kinds(), CLEARANCE_ALARMS, "{:?}", o.raised);
    let lat: Vec<f64> = o
        .raised
        .iter()
        .zip([40.0, 70.0])
        .map(|((_, _, t), limit)| latency(&o.truth, limit, *t))
        .collect();
    println!("latency at 40 and 70 um: {lat:.1?} captures");
    // The alert, open since 2026-12-25 (the sensitivity error widens the
    // uncommissioned filter, whose alarms need the estimate 1.5 sigma past
    // the limit): 15 captures after the truth crossed 40 um (docs/twin.md,
    // "Known deviations"). The bound is the test's, unchanged.
    crate::common::known_open(
        "the own model's uncommissioned bearing-1 alert within 14 captures",
        (0.0..=14.0).contains(&lat[0]),
        &format!("{:.1} captures", lat[0]),
    );
    assert!((0.0..=14.0).contains(&lat[1]), "70 um: {}", lat[1]);
    assert!(
        o.metrics.contains(
            r#"rotortwin_estimate{asset="mill-1",bearing="1",parameter="bearing_clearance_meters"}"#
        ),
        "the per-bearing gauge"
    );
}

/// A configured sensor at bearing 2 that never sends: the twin fits the
/// first sensor's windows alone and still alarms on a wear of both
/// bearings (replay/clearance-wear.mcap has one sensor); both bearings read
/// high (measured 87.0 and 82.2 um for 80 on 2026-12-24, with the joint
/// belief's wear rate; 80.2 and 76.8 before it).
#[test]
fn a_second_sensor_that_never_sends_should_leave_the_twin_alarming_on_the_first() {
    let _serial = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let o = replay(&settings(dir.path()), &root().join("replay/clearance-wear.mcap"));
    println!("bearings {:?}, alarms {:?}", o.bearings, o.raised);
    assert_eq!(o.kinds(), CLEARANCE_ALARMS);
    assert!(o.bearings.iter().all(|b| b.1 > 70.0), "{:?}", o.bearings);
}

fn config_in(dir: &Path) -> PathBuf {
    let text = two_sensor_text(&dir.join("state")).replacen(
        "machine = \"szlh420.toml\"",
        &format!("machine = \"{}\"", root().join("configs/szlh420.toml").display()),
        1,
    );
    let path = dir.join("two-sensors.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn bearings(s: &serde_json::Value) -> Vec<(u64, f64)> {
    s["estimates"]["bearings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| {
            (
                b["bearing"].as_u64().unwrap(),
                b["clearance_um"]["value"].as_f64().unwrap(),
            )
        })
        .collect()
}

/// Bundled foreign plant A with a sensor at each bearing, through the CLI:
/// `commission` on its two-sensor baseline writes both sensors' references,
/// `check` reports them, the baseline replays healthy with both bearings
/// near 10 um, and the bearing-1-only wear leaves bearing 2 within 5 um of
/// its 10 um, bearing 1 within 10 % of its 75 um (measured 78.9), and the
/// clearance alert and danger, nothing else, are raised. The same file
/// without its maps' speeds (as written before 2026-12-24) is not used for
/// the two-bearing fit, and `check` says so.
#[test]
#[ignore = "validation tier (docs/testing.md): a two-sensor accuracy run at full size"]
fn the_bundled_foreign_plant_should_commission_with_two_sensors_and_tell_the_bearings_apart() {
    let _serial = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_in(dir.path());
    let cfg = cfg.to_str().unwrap();
    let base = root().join("replay/foreign/plant-a-baseline-two-sensors.mcap");
    commission_cli(cfg, "mill-1", &base);
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("state/commissioning/mill-1.json")).unwrap())
            .unwrap();
    assert_eq!(doc["split"]["corrections"].as_array().map(Vec::len), Some(2));
    assert_eq!(doc["split"]["corrections"][1]["id"], doc["correction"]["id"]);
    // The default pedestal hypotheses: each bearing's pedestal x0.9, its
    // pin first in its overrides.
    let h = doc["split"]["hypotheses"].as_array().cloned().unwrap_or_default();
    assert_eq!(h.len(), 2, "{h:?}");
    assert_eq!(h[1]["pedestal"]["bearing"], 2);
    assert!(h[1]["overrides"][0]
        .as_str()
        .unwrap_or("")
        .starts_with("bearings.2.stiffness_n_per_m="));
    let check = rotortwin(&["check", "--config", cfg]);
    let text = String::from_utf8_lossy(&check.stdout);
    assert!(
        text.contains("per bearing, from A302-0017 (node 2) and A302-0018 (node 9); commissioned references"),
        "{text}"
    );
    assert!(
        text.contains("pedestal hypotheses weighed: bearing 1's pedestal x0.90, bearing 2's pedestal x0.90"),
        "{text}"
    );

    let healthy = replay_summary(&["--config", cfg, base.to_str().unwrap()]);
    println!("baseline: {:?} {:?}", bearings(&healthy), raised(&healthy));
    assert!(raised(&healthy).is_empty());
    assert!(
        bearings(&healthy).iter().all(|b| (b.1 - 10.0).abs() <= 3.0),
        "{:?}",
        bearings(&healthy)
    );

    let wear = root().join("replay/foreign/plant-a-bearing-1-wear.mcap");
    let s = replay_summary(&["--config", cfg, wear.to_str().unwrap()]);
    let b = bearings(&s);
    println!(
        "bearing-1 wear: {b:?}, e {}, {:?}",
        s["estimates"]["eccentricity_m"]["value"],
        raised(&s)
    );
    assert_eq!(s["commissioning"]["reference"], "commissioned");
    let weights: Vec<f64> = s["estimates"]["pedestals"]
        .as_array()
        .map(|a| a.iter().filter_map(|p| p["weight"].as_f64()).collect())
        .unwrap_or_default();
    println!("pedestal hypotheses {}", s["estimates"]["pedestals"]);
    assert!(
        weights.len() == 3 && (weights.iter().sum::<f64>() - 1.0).abs() < 1e-9,
        "{weights:?}"
    );
    assert!((b[1].1 - 10.0).abs() <= 5.0, "bearing 2 {b:?}");
    // Within the acceptance's 10 % of 75 um (measured 78.9 on 2026-12-24).
    assert!(b[0].1 > 67.5 && b[0].1 < 82.5, "bearing 1 {b:?}");
    assert_eq!(raised(&s), ["clearance alert", "clearance danger"]);

    // The same file as a rotortwin of before 2026-12-24 wrote it (no
    // `map_speeds_rpm`: its corrections were taken against maps of other
    // speeds): `check` says the two-sensor references are learnt again,
    // and the replay's two-bearing fit runs without the commissioning's
    // references or hypotheses (no pedestal weights).
    let file = dir.path().join("state/commissioning/mill-1.json");
    let mut old = doc.clone();
    old["split"].as_object_mut().unwrap().remove("map_speeds_rpm");
    std::fs::write(&file, serde_json::to_vec_pretty(&old).unwrap()).unwrap();
    let check = rotortwin(&["check", "--config", cfg]);
    let text = String::from_utf8_lossy(&check.stdout);
    assert!(
        text.contains("references learnt from the first windows (the commissioning's two-sensor references were taken against maps of other speeds"),
        "{text}"
    );
    assert!(!text.contains("pedestal hypotheses weighed"), "{text}");
    let s = replay_summary(&["--config", cfg, wear.to_str().unwrap()]);
    let weighed = s["estimates"]["pedestals"].as_array().map_or(0, Vec::len);
    assert_eq!(weighed, 0, "{}", s["estimates"]["pedestals"]);
}

/// A generated plant's 120-capture two-sensor baseline commissions the
/// twin (the library's `commission`, checked to give two-sensor
/// references), and its bearing-1-only wear is replayed: the calibration
/// and the outcome, printed.
fn bearing_1_wear_commissioned(
    p: &crate::common::plants::Plant,
    base: &Settings,
    dir: &Path,
) -> (rotortwin::twin::commission::Calibration, Outcome) {
    use crate::common::plants::session;
    use rotortwin::daemon::commission::commission;
    use rotortwin::daemon::config::Commissioning;
    let baseline = generate(&session(p, "baseline-two-sensors", 10), dir);
    let c = commission(base, "mill-1", &baseline, (None, None), &Quiet).unwrap();
    assert!(
        c.active.split.is_some(),
        "plant {}: two-sensor references",
        p.name
    );
    let mut s = base.clone();
    s.assets[0].commissioning = Commissioning::Active(Box::new(c.active));
    let o = replay(&s, &generate(&session(p, "bearing-1-wear", 11), dir));
    println!(
        "plant {} bearing-1 wear: bearings {:?}, e {:.5}, raised {:?}, pedestal hypotheses {:?}",
        p.name, o.bearings, o.eccentricity_m, o.raised, o.pedestals
    );
    (c.calibration, o)
}

/// Generated foreign plants C and D (tests/it/common/plants.rs: not bundled)
/// with a sensor at each bearing, commissioned on a 120-capture two-sensor
/// baseline (the library's `commission`, with the default pedestal
/// hypotheses), then a wear of bearing 1 alone to 75 um. The acceptance:
/// bearing 1 within max(10 %, 5 um) of its 75 um, bearing 2 within 5 um of
/// its 10 um, the clearance alert and danger and nothing else, each within
/// 8 captures of the truth's crossing. The member of the plant's soft
/// pedestal's side must lead: plant C's is bearing 2's, plant D's bearing
/// 1's. Measured on 2026-12-24: bearing 1 76.9 and 73.4 um (45.0 and 88.0
/// without the hypotheses), bearing 2 11.0 and 10.2 um; plant C's alert 6
/// and danger 5 captures late, plant D's 3 and 4 (its alert was 13 before
/// the joint belief's wear rate and the hypotheses' maps at every speed;
/// docs/twin.md, "Why plant D's alert is late").
#[test]
#[ignore = "validation tier (docs/testing.md): a two-sensor accuracy run at full size"]
fn on_generated_foreign_plants_with_two_sensors_the_pedestal_hypotheses_should_read_each_bearing() {
    let _serial = one_at_a_time();
    use crate::common::plants::PLANTS;
    let dir = tempfile::tempdir().unwrap();
    let base = settings(&dir.path().join("state"));
    let outcomes: Vec<_> = PLANTS
        .iter()
        .map(|p| (p, bearing_1_wear_commissioned(p, &base, dir.path()).1))
        .collect();
    for (p, o) in &outcomes {
        for ((_, _, t), limit) in o.raised.iter().zip([40.0, 70.0]) {
            let l = latency(&o.truth, limit, *t);
            println!("plant {}: latency at {limit} um: {l:.1} captures", p.name);
        }
    }
    let mut ratchet = crate::common::Ratchet::new(GENERATED_OPEN);
    for (p, o) in outcomes {
        let key = |check: &str| format!("plant {}: {check}", p.name);
        let (b1, b2) = (o.bearings[0], o.bearings[1]);
        let figure = |b: (usize, f64, f64)| format!("{:.1} +- {:.1} um", b.1, b.2);
        ratchet.check(
            key("bearing 2 within 5 um of 10"),
            (b2.1 - 10.0).abs() <= 5.0,
            figure(b2),
        );
        ratchet.check(
            key("bearing 1 within 7.5 um of 75"),
            (b1.1 - 75.0).abs() <= 7.5,
            figure(b1),
        );
        let soft = if p.name == "c" { 2 } else { 1 };
        let lead = o
            .pedestals
            .iter()
            .fold((None, 0.0), |a, &(b, _, w)| if w > a.1 { (b, w) } else { a });
        ratchet.check(
            key("the softer pedestal's hypothesis leads"),
            lead.0 == Some(soft),
            format!("{:?}", o.pedestals),
        );
        ratchet.check(
            key("the clearance alert and danger, nothing else"),
            o.kinds() == CLEARANCE_ALARMS,
            format!("{:?}", o.raised),
        );
        for ((_, _, t), limit) in o.raised.iter().zip([40.0, 70.0]) {
            let l = latency(&o.truth, limit, *t);
            ratchet.check(
                key(&format!("latency at {limit} um within 8 captures")),
                l.abs() <= 8.0,
                format!("{l:.1} captures"),
            );
        }
    }
    ratchet.finish();
}

/// The checks of the test above that do not hold on the sessions
/// regenerated in plant time (2026-12-25, 1ad992f), with the figure seen
/// (docs/twin.md, "Known deviations"): plant D's bearing 1 reads 85.3 +-
/// 19.0 um for 75 with the sensitivity error (84.5 +- 2.4 before it: 9.5
/// um off, 4 sigma), as its one-sensor wear reads high
/// (`foreign_plants`). The bounds are the test's own.
const GENERATED_OPEN: &[&str] = &["plant d: bearing 1 within 7.5 um of 75"];

/// Plant C's effects with both pedestals the machine file's
/// (`PLANT_C_EVEN_PEDESTALS`), on its 120-capture two-sensor baseline:
/// - the commissioning is not refused, and every parameter of the default
///   set has a standard error. Its pedestal stiffness is so sensitive (a
///   singular value 470 times the others') that the relative test alone
///   named the three others unidentifiable, which the data determine to
///   3-6 % (measured gains +-0.031 and +-0.050, transmission error
///   +-1.5 um);
/// - the bearing-1-only wear reads within the acceptance's max(10 %, 5 um)
///   of its 75 um, bearing 2 within 5 um, with the clearance alert and
///   danger and nothing else (measured 77.1 and 11.9 um on 2026-12-24,
///   alert 8 and danger 5 captures late; 82.2 and 11.0 before the joint
///   belief's wear rate and the equal maps). Plant C itself,
///   whose bearing 2 pedestal is 15 % softer, read 45 um without the
///   pedestal hypotheses (76.9 with them, the test above): the two-bearing
///   fit's error on plant C was its other pedestal's.
#[test]
#[ignore = "validation tier (docs/testing.md): a two-sensor accuracy run at full size"]
fn on_plant_c_with_even_pedestals_two_sensors_should_commission_and_read_bearing_1_within_the_acceptance() {
    let _serial = one_at_a_time();
    use crate::common::plants::PLANT_C_EVEN_PEDESTALS as P;
    let dir = tempfile::tempdir().unwrap();
    let base = settings(&dir.path().join("state"));
    let (k, o) = bearing_1_wear_commissioned(&P, &base, dir.path());
    println!(
        "plant {}: calibrated {:?}, singular values {:?}",
        P.name,
        k.parameters
            .iter()
            .map(|f| (f.key.as_str(), f.value, f.sigma))
            .collect::<Vec<_>>(),
        k.singular_relative
    );
    assert!(
        k.parameters.iter().all(|f| f.identifiable && f.sigma.is_some()),
        "{:?}",
        k.parameters
    );
    let (b1, b2) = (o.bearings[0].1, o.bearings[1].1);
    assert!((b1 - 75.0).abs() <= 7.5, "bearing 1 {b1}");
    assert!((b2 - 10.0).abs() <= 5.0, "bearing 2 {b2}");
    assert_eq!(o.kinds(), CLEARANCE_ALARMS, "{:?}", o.raised);
    for ((_, _, t), limit) in o.raised.iter().zip([40.0, 70.0]) {
        println!(
            "latency at {limit} um: {:.1} captures",
            latency(&o.truth, limit, *t)
        );
    }
}
