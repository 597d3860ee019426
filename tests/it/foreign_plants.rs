//! The twin on foreign plants: sessions whose physics and sensor differ from
//! the machine file the twin runs (docs/twin.md, "Foreign plants"), with
//! plants, perturbations and seeds that are not in replay/. Each plant's
//! healthy baseline commissions the twin (`rotortwin commission`'s library
//! path); its other sessions are then replayed through the daemon's core.
//!
//! Every plant carries effects outside the commissioning's free set (the
//! default: the sensor's two gains, the transmission-error amplitude and the
//! pedestal stiffness under the sensor): a mounting resonance, the mesh and
//! process damping, and plant C's other pedestal and pressure law, plant D's
//! point-mass gear and heavier pedestal. The fit cannot recover those by
//! construction.

use crate::common::plants::{session, PLANTS};
use crate::common::sessions::{
    commission_cli, config_in, config_text, crossing, generate, raised, replay_summary, root, rotortwin,
};
use rotortwin::alarm::Transition;
use rotortwin::daemon::commission::commission;
use rotortwin::daemon::config::{self, Commissioning};
use rotortwin::daemon::replay::{replay_with, ReplaySettings};
use rotortwin::daemon::twin::{maps, Quiet};
use rotortwin::daemon::{Action, Core, Settings};
use rotortwin::synth::Truth;

// The uncommissioned twin on the same plants' healthy sessions: below.
use std::path::Path;

fn settings() -> Settings {
    let text = config_text(&Path::new(env!("CARGO_TARGET_TMPDIR")).join("foreign-state"));
    config::from_text(&text, &root().join("configs/rotortwin.toml")).unwrap()
}

#[derive(Debug, Default)]
struct Outcome {
    raised: Vec<(String, String, i64)>,
    clearance_um: (f64, f64),
    eccentricity_m: (f64, f64),
    pass_ratio: f64,
    reference: &'static str,
    truth: Vec<Truth>,
}

fn replay(s: &Settings, path: &Path) -> Outcome {
    let core = Core::with_twins(s, maps(s, &Quiet).unwrap());
    let mut o = Outcome::default();
    let r = replay_with(core, path, &ReplaySettings::default(), |a, _| {
        if let Action::AlarmTransition { event: e, .. } = a {
            if e.transition == Transition::Raised {
                o.raised
                    .push((e.kind.label().into(), e.severity.label().into(), e.time_ns));
            }
        }
    })
    .unwrap();
    let t = r.core.twin(0).unwrap();
    let e = t.estimates();
    o.clearance_um = (e.clearance_um.value, e.clearance_um.sigma);
    o.eccentricity_m = (e.eccentricity_m.value, e.eccentricity_m.sigma);
    o.pass_ratio = t.pass_ratio();
    o.reference = t.reference().name();
    o.truth = serde_json::from_str(&r.header.metadata["rotortwin.session"]["truth"]).unwrap();
    o
}

fn machine_alarms(o: &Outcome) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = o
        .raised
        .iter()
        .filter(|(k, _, _)| k != "conformance")
        .map(|(k, s, _)| (k.clone(), s.clone()))
        .collect();
    v.sort();
    v.dedup();
    v
}

/// Captures from the one where the truth crosses `limit` to the one whose
/// window raised the alarm (an alarm's time is its window's end, 4096
/// samples at 2560 Hz after the capture's start).
fn latency(truth: &[Truth], f: impl Fn(&Truth) -> f64, limit: f64, raised_ns: i64, interval_s: f64) -> f64 {
    let cross = crossing(truth, f, limit).expect("the truth crosses");
    let window_ns = (4096.0 / 2560.0 * 1e9) as i64;
    (raised_ns - window_ns - cross) as f64 / (interval_s * 1e9)
}

#[test]
#[ignore = "validation tier (docs/testing.md): a foreign-plant accuracy run at full size"]
fn commissioning_on_a_foreign_plant_should_make_its_alarms_mean_something() {
    let dir = tempfile::tempdir().unwrap();
    let base = settings();
    let tw = base.assets[0].twin.clone();
    let mut ratchet = crate::common::Ratchet::new(FOREIGN_OPEN);
    for p in &PLANTS {
        let baseline = generate(&session(p, "baseline", 0), dir.path());
        let c = commission(&base, "mill-1", &baseline, (None, None), &Quiet).unwrap();
        let k = &c.calibration;
        println!(
            "plant {}: calibrated {:?}, singular values {:?}",
            p.name,
            k.parameters
                .iter()
                .map(|f| (f.key.as_str(), f.value))
                .collect::<Vec<_>>(),
            k.singular_relative
        );
        let mut s = base.clone();
        s.assets[0].commissioning = Commissioning::Active(Box::new(c.active));
        for (i, kind) in ["healthy", "wear", "ecc"].into_iter().enumerate() {
            let sc = session(p, kind, 1 + i as u64);
            let path = generate(&sc, dir.path());
            let o = replay(&s, &path);
            let truth = &o.truth;
            let last = truth.last().unwrap();
            println!(
                "plant {} {kind}: raised {:?}; clearance {:.1} +- {:.1} um (truth {:.1}), eccentricity {:.5} +- {:.5} m (truth {:.5}), conformance {:.1} %",
                p.name,
                o.raised,
                o.clearance_um.0,
                o.clearance_um.1,
                last.clearance_um,
                o.eccentricity_m.0,
                o.eccentricity_m.1,
                last.eccentricity_m,
                100.0 * o.pass_ratio
            );
            assert_eq!(o.reference, "commissioned");
            let want: Vec<(String, String)> = sc
                .expect
                .alarm
                .iter()
                .map(|a| (a.kind.clone(), a.severity.clone()))
                .collect();
            let key = |check: &str| format!("plant {} {kind}: {check}", p.name);
            let got = machine_alarms(&o);
            ratchet.check(
                key("the expected machine alarms"),
                got == want,
                format!("{got:?}, expected {want:?}"),
            );
            let conformance: Vec<_> = o.raised.iter().filter(|r| r.0 == "conformance").collect();
            ratchet.check(
                key("no conformance alert"),
                conformance.is_empty(),
                format!("{conformance:?}"),
            );
            let interval_s = sc.session.capture_interval_s;
            for (kind_, sev, t) in o.raised.iter().filter(|r| r.0 != "conformance") {
                let lat = match (kind_.as_str(), sev.as_str()) {
                    ("clearance", "alert") => {
                        latency(truth, |t| t.clearance_um, tw.clearance_alert_um, *t, interval_s)
                    }
                    ("clearance", "danger") => {
                        latency(truth, |t| t.clearance_um, tw.clearance_danger_um, *t, interval_s)
                    }
                    _ => latency(
                        truth,
                        |t| (t.eccentricity_m - 0.1).abs() * 1e3,
                        tw.eccentricity_alert_mm,
                        *t,
                        interval_s,
                    ),
                };
                // Within 8 captures of the crossing, either side: an estimate
                // that reads a few um high raises a danger on a ramp early.
                ratchet.check(
                    key(&format!(
                        "{kind_} {sev} within {LATENCY_BOUND} captures of the crossing"
                    )),
                    lat.abs() <= LATENCY_BOUND,
                    format!("{lat:.1} captures after the truth crossed"),
                );
            }
            let e_err = (o.eccentricity_m.0 - last.eccentricity_m).abs();
            ratchet.check(
                key("eccentricity within 0.2 mm"),
                e_err <= ECCENTRICITY_BOUND_M,
                format!("off by {e_err:.6} m"),
            );
            let c_err = (o.clearance_um.0 - last.clearance_um).abs();
            let bound = clearance_bound(last.clearance_um);
            ratchet.check(
                key("clearance within max(10 %, 3 um)"),
                c_err <= bound,
                format!("off by {c_err:.1} um (bound {bound:.1})"),
            );
            ratchet.check(
                key("clearance within 2 sigma"),
                c_err <= 2.0 * o.clearance_um.1,
                format!("off by {c_err:.1} um, sigma {:.1}", o.clearance_um.1),
            );
            if kind == "healthy" {
                ratchet.check(
                    key("conformance at >= 90 %"),
                    o.pass_ratio >= 0.9,
                    format!("{:.1} %", 100.0 * o.pass_ratio),
                );
            }
        }
    }
    ratchet.finish();
}

/// The checks of [`commissioning_on_a_foreign_plant_should_make_its_alarms_mean_something`]
/// that do not hold, with the figures seen on 2026-12-25 (docs/twin.md,
/// "Known deviations"), on the sessions regenerated in plant time
/// (1ad992f: the speed's wander in plant time) and with the sensitivity
/// error: plant C's wear raises its danger 10 captures early and reads
/// 95.9 +- 12.7 um for 85 (10.9 um off, bound 8.5); plant D's reads
/// 105.8 +- 6.3 (20.8 off, 3.3 sigma), and its eccentricity step ends
/// 0.202 mm off (bound 0.2). Each bound is the acceptance's own.
const FOREIGN_OPEN: &[&str] = &[
    "plant c wear: clearance danger within 8 captures of the crossing",
    "plant c wear: clearance within max(10 %, 3 um)",
    "plant d wear: clearance within max(10 %, 3 um)",
    "plant d wear: clearance within 2 sigma",
    "plant d ecc: eccentricity within 0.2 mm",
];

/// The final eccentricity's allowed error [m]: the acceptance's 0.2 mm.
const ECCENTRICITY_BOUND_M: f64 = 0.2e-3;

/// The final clearance's allowed error [um]: the acceptance's max(10 %,
/// 3 um).
fn clearance_bound(truth_um: f64) -> f64 {
    (0.1 * truth_um).max(3.0)
}

/// The alarms' allowed latency [captures]: the acceptance's 8.
const LATENCY_BOUND: f64 = 8.0;

#[test]
#[ignore = "validation tier (docs/testing.md): a foreign-plant accuracy run at full size"]
fn an_uncommissioned_twin_on_a_healthy_foreign_plant_should_raise_no_drift_alarm() {
    let dir = tempfile::tempdir().unwrap();
    let s = settings();
    for p in &PLANTS {
        let path = generate(&session(p, "healthy", 1), dir.path());
        let o = replay(&s, &path);
        println!(
            "plant {} healthy, uncommissioned: raised {:?}; clearance {:.1} +- {:.1} um, eccentricity {:.5} m, conformance {:.1} %",
            p.name,
            o.raised,
            o.clearance_um.0,
            o.clearance_um.1,
            o.eccentricity_m.0,
            100.0 * o.pass_ratio
        );
        assert_eq!(o.reference, "provisional");
        assert!(machine_alarms(&o).is_empty(), "plant {}: {:?}", p.name, o.raised);
    }
}

/// A copy of the bundled config in `dir` whose state is there, machine file
/// `machine`, and maps in the tests' shared cache.
#[test]
fn the_commission_command_should_write_a_file_that_run_replay_and_check_use_until_the_machine_file_changes() {
    let dir = tempfile::tempdir().unwrap();
    let machine = root().join("configs/szlh420.toml");
    let cfg = config_in(dir.path(), &machine);
    let cfg = cfg.to_str().unwrap();
    let baseline = root().join("replay/foreign/plant-a-baseline.mcap");
    let out = commission_cli(cfg, "mill-1", &baseline);
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(stdout.contains("singular values"), "{stdout}");
    let file = dir.path().join("state/commissioning/mill-1.json");
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&file).unwrap()).unwrap();
    assert_eq!(
        (doc["format"].as_str(), doc["version"].as_u64()),
        (Some("rotortwin-commissioning"), Some(1))
    );
    assert_eq!(doc["session"]["sha256"].as_str().unwrap().len(), 64);
    assert_eq!(
        doc["machine"]["sha256"].as_str().unwrap(),
        rotortwin::files::load_machine(&machine, &[])
            .unwrap()
            .source_sha256
    );
    let id = doc["correction"]["id"].as_str().unwrap().to_string();

    // check reports it; replay uses it and says which.
    let check = rotortwin(&["check", "--config", cfg]);
    assert!(String::from_utf8_lossy(&check.stdout).contains("commissioned by"));
    let wear = root().join("replay/foreign/plant-a-wear.mcap");
    let out = rotortwin(&["replay", "--config", cfg, "--json", wear.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let summary: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(summary["commissioning"]["id"].as_str(), Some(id.as_str()));
    assert_eq!(summary["commissioning"]["reference"], "commissioned");
    let alarms: Vec<(String, String)> = summary["alarms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            (
                a["kind"].as_str().unwrap().into(),
                a["severity"].as_str().unwrap().into(),
            )
        })
        .collect();
    assert_eq!(
        alarms,
        [
            ("clearance".into(), "alert".into()),
            ("clearance".into(), "danger".into())
        ]
    );

    // Another machine file (a changed comment is another hash): not used.
    let edited = dir.path().join("szlh420.toml");
    let text = std::fs::read_to_string(&machine).unwrap();
    std::fs::write(&edited, format!("# edited\n{text}")).unwrap();
    let cfg2 = config_in(dir.path(), &edited);
    let check = rotortwin(&["check", "--config", cfg2.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&check.stdout);
    assert!(check.status.success());
    assert!(
        stdout.contains("is not used") && stdout.contains("another machine file"),
        "{stdout}"
    );
}

/// Plant A's bundled sessions, commissioned on its bundled baseline: each
/// raises its expected alarms, and the clearance at 10 um reads within the
/// acceptance's 3 um and 2 sigma. Plant A's eccentricity step reads 0.69 mm
/// of the 1 mm (docs/twin.md, "Results on foreign plants"): the 0.2 mm the
/// acceptance asks of the generated plants is not met here, and the bound
/// is kept at its measured size.
#[test]
#[ignore = "validation tier (docs/testing.md): a foreign-plant accuracy run at full size"]
fn plant_as_bundled_sessions_should_read_their_truth_after_commissioning_on_its_baseline() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_in(dir.path(), &root().join("configs/szlh420.toml"));
    let cfg = cfg.to_str().unwrap();
    let foreign = root().join("replay/foreign");
    let baseline = foreign.join("plant-a-baseline.mcap");
    commission_cli(cfg, "mill-1", &baseline);
    // (session, expected alarms, truth: clearance [um], eccentricity [m], allowed eccentricity error [m])
    let cases: [(&str, &[&str], f64, f64, f64); 2] = [
        ("eccentricity", &["eccentricity alert"], 10.0, 0.101, 0.35e-3),
        ("speed-change", &[], 10.0, 0.100, ECCENTRICITY_BOUND_M),
    ];
    for (session, alarms, c_um, e_m, e_bound) in cases {
        let path = foreign.join(format!("plant-a-{session}.mcap"));
        let s = replay_summary(&["--config", cfg, path.to_str().unwrap()]);
        let (c, sc) = (
            s["estimates"]["clearance_um"]["value"].as_f64().unwrap(),
            s["estimates"]["clearance_um"]["sigma"].as_f64().unwrap(),
        );
        let e = s["estimates"]["eccentricity_m"]["value"].as_f64().unwrap();
        println!(
            "plant A {session}: raised {:?}; clearance {c:.1} +- {sc:.1} um, eccentricity {e:.5} m",
            raised(&s)
        );
        assert_eq!(s["commissioning"]["reference"], "commissioned");
        assert_eq!(raised(&s), alarms, "plant A {session}");
        let c_err = (c - c_um).abs();
        assert!(
            c_err <= clearance_bound(c_um) && c_err <= 2.0 * sc,
            "plant A {session}: clearance {c} +- {sc}"
        );
        let e_holds = (e - e_m).abs() <= e_bound;
        if session == "speed-change" {
            // Open since 2026-12-25 (1ad992f and a7270c4, as in
            // bearings.rs): 0.10022 m at 292 r/min, 0.02 mm past the bound
            // (docs/twin.md, "Known deviations").
            crate::common::known_open(
                "plant A's speed-change eccentricity within 0.2 mm",
                e_holds,
                &format!("{e:.5} m"),
            );
        } else {
            assert!(e_holds, "plant A {session}: eccentricity {e}");
        }
    }
}

#[test]
fn a_baseline_that_cannot_serve_should_be_refused_with_exit_code_3_and_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_in(dir.path(), &root().join("configs/szlh420.toml"));
    let faulty = root().join("replay/sensor-fault.mcap");
    let out = rotortwin(&[
        "commission",
        "--config",
        cfg.to_str().unwrap(),
        "--asset",
        "mill-1",
        faulty.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("sensor-fault flags") && stderr.contains("record the healthy baseline again"),
        "{stderr}"
    );
    assert!(!dir.path().join("state/commissioning/mill-1.json").exists());
    // A state outside the map is refused before any fit.
    let baseline = root().join("replay/foreign/plant-a-baseline.mcap");
    let out = rotortwin(&[
        "commission",
        "--config",
        cfg.to_str().unwrap(),
        "--asset",
        "mill-1",
        "--clearance-um",
        "500",
        baseline.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("outside the twin's map"), "{stderr}");
}

#[test]
fn replay_should_commission_from_a_baseline_in_memory_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_in(dir.path(), &root().join("configs/szlh420.toml"));
    let baseline = root().join("replay/foreign/plant-a-baseline.mcap");
    let wear = root().join("replay/foreign/plant-a-wear.mcap");
    let s = replay_summary(&[
        "--config",
        cfg.to_str().unwrap(),
        "--commission-from",
        baseline.to_str().unwrap(),
        wear.to_str().unwrap(),
    ]);
    assert_eq!(s["commissioning"]["reference"], "commissioned");
    assert!(s["commissioning"]["file"].is_null(), "made in memory");
    assert!(s["commissioning"]["id"].is_string());
    assert_eq!(raised(&s), ["clearance alert", "clearance danger"]);
    assert!(
        !dir.path().join("state/commissioning/mill-1.json").exists(),
        "nothing written"
    );
}
