//! The twin in plant time (docs/twin.md, "Plant time"): the same data with
//! its captures hours apart, as a gateway on a schedule sends them.

use crate::common::sessions::{config_in, generate, replay_summary, root, scenario};

/// The bundled wear session with its captures 12 h apart (the scenario's
/// own plant time, `plant_hours_per_capture = 12`) reads and alarms as the
/// bundled session 10 s apart does, with the bundled config unchanged: the
/// same estimate within a thousandth of its sigma (it differed by 3e-5 um
/// of 83.6 +- 4.3 on 2026-12-25: the bundled file is of an earlier build),
/// the clearance alert and danger at the same capture, and no sensor alarm. Before the schedule, the second capture's
/// 12 h "silence" raised the sensor alarm, which suppressed the rest and
/// left the estimate at its prior (27.8 +- 20.0 um).
#[test]
fn the_bundled_wear_in_plant_time_should_read_and_alarm_as_it_does_in_compressed_time() {
    let dir = tempfile::tempdir().unwrap();
    let sc = scenario("clearance-wear", |s| {
        s.name = "clearance-wear-12h".into();
        s.session.capture_interval_s = 43_200.0;
    });
    let plant_time = generate(&sc, dir.path());
    let compressed = root().join("replay/clearance-wear.mcap");
    let summary = |session: &std::path::Path, state: &str| {
        let d = dir.path().join(state);
        std::fs::create_dir_all(&d).unwrap();
        let cfg = config_in(&d, &root().join("configs/szlh420.toml"));
        replay_summary(&["--config", cfg.to_str().unwrap(), session.to_str().unwrap()])
    };
    let (p, c) = (
        summary(&plant_time, "plant-time"),
        summary(&compressed, "compressed"),
    );
    let capture = |s: &serde_json::Value, interval_s: f64, kind: &str, severity: &str| {
        let start = sc.session.start_ns;
        let a = s["alarms"]
            .as_array()
            .unwrap()
            .iter()
            .find(|a| a["kind"] == kind && a["severity"] == severity);
        a.map(|a| ((a["raised_ns"].as_i64().unwrap() - start) as f64 * 1e-9 / interval_s).floor() as i64)
    };
    for sev in ["alert", "danger"] {
        let (pc, cc) = (
            capture(&p, 43_200.0, "clearance", sev),
            capture(&c, 10.0, "clearance", sev),
        );
        assert!(
            pc.is_some() && pc == cc,
            "clearance {sev}: capture {pc:?} in plant time, {cc:?} compressed"
        );
    }
    let kinds: Vec<&str> = p["alarms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["kind"].as_str().unwrap())
        .collect();
    assert!(!kinds.contains(&"sensor"), "{kinds:?}");
    let est = |s: &serde_json::Value, k: &str| s["estimates"]["clearance_um"][k].as_f64().unwrap();
    let (ep, ec) = (est(&p, "value"), est(&c, "value"));
    assert!((ep - ec).abs() < 1e-3 * est(&c, "sigma"), "{ep} against {ec}");
    assert!(
        p["session_s"].as_f64().unwrap() > 29.0 * 86_400.0,
        "{}",
        p["session_s"]
    );
}
