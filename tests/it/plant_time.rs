//! The twin in plant time (docs/twin.md, "Plant time"): the same wear seen
//! by captures on other schedules, with one config.

use crate::common::sessions::{config_in, generate, replay_summary, root, scenario};
use std::path::Path;

/// The alarm of `kind` and `severity` a summary lists: when it was raised
/// [ns], None when it was not.
fn raised_ns(s: &serde_json::Value, kind: &str, severity: &str) -> Option<i64> {
    s["alarms"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["kind"] == kind && a["severity"] == severity)
        .and_then(|a| a["raised_ns"].as_i64())
}

fn clearance(s: &serde_json::Value) -> (f64, f64) {
    let c = &s["estimates"]["clearance_um"];
    (c["value"].as_f64().unwrap(), c["sigma"].as_f64().unwrap())
}

/// The day the truth first reaches `um` (the ramp's days, from the
/// scenario's fractions and its span).
fn truth_day(sc: &rotortwin::synth::Scenario, um: f64) -> f64 {
    let c = &sc.drift.clearance_um;
    let span_days = (sc.session.captures - 1) as f64 * sc.session.capture_interval_s / 86_400.0;
    let to = c.to.unwrap();
    (c.start + (um - c.from) / (to - c.from) * (c.end - c.start)) * span_days
}

/// The bundled wear session (a capture every 12 h, 10 to 80 um between
/// days 3 and 24 of its 30) and the same course with a capture every 6 h,
/// replayed with the bundled config unchanged (uncommissioned): both raise
/// the clearance alert and danger and no sensor alarm; neither alarm comes
/// before the truth reaches its limit less the 3 um deadband, and the
/// alert comes before the truth reaches the danger limit; both end within
/// one sigma of each other. The filters' rates and walks are in days, so
/// one config serves both schedules. (The 6 h schedule raises its alarms
/// earlier, 1.75 days for the alert on 2026-12-25: its windows count as
/// twice the evidence a day and its 3-window persistence is half as long,
/// both still per window; docs/twin.md, "Plant time".)
#[test]
fn the_bundled_wear_every_12_h_and_every_6_h_should_read_and_alarm_alike() {
    let dir = tempfile::tempdir().unwrap();
    let every_6_h = scenario("clearance-wear", |s| {
        s.name = "clearance-wear-6h".into();
        s.session.capture_interval_s = 21_600.0;
        s.session.captures = 2 * s.session.captures - 1;
    });
    let six = generate(&every_6_h, dir.path());
    let twelve = root().join("replay/clearance-wear.mcap");
    let summary = |session: &Path, state: &str| {
        let d = dir.path().join(state);
        std::fs::create_dir_all(&d).unwrap();
        let cfg = config_in(&d, &root().join("configs/szlh420.toml"));
        replay_summary(&["--config", cfg.to_str().unwrap(), session.to_str().unwrap()])
    };
    let (a, b) = (summary(&twelve, "12h"), summary(&six, "6h"));
    let day = |t: i64| (t - every_6_h.session.start_ns) as f64 / 86_400e9;
    for (s, name) in [(&a, "every 12 h"), (&b, "every 6 h")] {
        assert!(
            raised_ns(s, "sensor", "alert").is_none(),
            "{name}: {}",
            s["alarms"]
        );
        for (sev, limit) in [("alert", 40.0), ("danger", 70.0)] {
            let Some(t) = raised_ns(s, "clearance", sev) else {
                panic!("{name}: no clearance {sev}: {}", s["alarms"]);
            };
            let d = day(t);
            println!(
                "{name}: clearance {sev} on day {d:.2}, the truth at {limit} um on day {:.2}",
                truth_day(&every_6_h, limit)
            );
            assert!(
                d >= truth_day(&every_6_h, limit - 3.0),
                "{name}: {sev} early, day {d:.2}"
            );
            if sev == "alert" {
                assert!(
                    d < truth_day(&every_6_h, 70.0),
                    "{name}: alert only on day {d:.2}"
                );
            }
        }
    }
    let ((ca, sa), (cb, sb)) = (clearance(&a), clearance(&b));
    println!("every 12 h: {ca:.1} +- {sa:.1} um; every 6 h: {cb:.1} +- {sb:.1} um");
    assert!((ca - cb).abs() < sa.max(sb), "{ca} +- {sa} against {cb} +- {sb}");
    assert!(
        a["session_s"].as_f64().unwrap() > 29.0 * 86_400.0,
        "{}",
        a["session_s"]
    );
}
