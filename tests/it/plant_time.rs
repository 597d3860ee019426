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
/// days 3 and 24 of its 30), the same course with a capture every 6 h, and
/// with the 12 h schedule jittered by up to half an interval either way
/// (`capture_jitter = 0.5`), replayed with the bundled config unchanged
/// (uncommissioned): each raises the clearance alert and danger and no
/// sensor alarm; neither alarm comes before the truth reaches its limit
/// less the 3 um deadband, and the alert comes before the truth reaches
/// the danger limit; each ends within one sigma of the 12 h schedule. The
/// filters' rates and walks are in days and the persistence counts
/// captures, so one config serves every schedule. (The 6 h schedule
/// raises its alarms earlier, 1.75 days for the alert on 2026-12-25: it
/// has twice the captures a day, and its 3 captures' persistence is 12 h,
/// not 24; docs/twin.md, "Plant time".)
#[test]
fn the_bundled_wear_every_12_h_every_6_h_and_jittered_should_read_and_alarm_alike() {
    let dir = tempfile::tempdir().unwrap();
    let bundled = scenario("clearance-wear", |_| {});
    let every_6_h = scenario("clearance-wear", |s| {
        s.name = "clearance-wear-6h".into();
        s.session.capture_interval_s = 21_600.0;
        s.session.captures = 2 * s.session.captures - 1;
    });
    let jittered = scenario("clearance-wear", |s| {
        s.name = "clearance-wear-12h-jittered".into();
        s.session.capture_jitter = 0.5;
    });
    let sessions = [
        ("every 12 h", root().join("replay/clearance-wear.mcap"), &bundled),
        ("every 6 h", generate(&every_6_h, dir.path()), &every_6_h),
        ("every 12 h +-50 %", generate(&jittered, dir.path()), &jittered),
    ];
    let summary = |session: &Path, state: &str| {
        let d = dir.path().join(state);
        std::fs::create_dir_all(&d).unwrap();
        let cfg = config_in(&d, &root().join("configs/szlh420.toml"));
        replay_summary(&["--config", cfg.to_str().unwrap(), session.to_str().unwrap()])
    };
    let day = |t: i64| (t - bundled.session.start_ns) as f64 / 86_400e9;
    let mut read = Vec::new();
    for (k, (name, session, sc)) in sessions.iter().enumerate() {
        let s = summary(session, &format!("s{k}"));
        assert!(
            raised_ns(&s, "sensor", "alert").is_none(),
            "{name}: {}",
            s["alarms"]
        );
        // A jittered capture is at most half an interval (a quarter day at
        // 12 h) off the course's nominal day: under a third of the 0.9 day
        // the truth takes to wear through the 3 um deadband.
        let slack = sc.session.capture_jitter * sc.session.capture_interval_s / 86_400.0;
        for (sev, limit) in [("alert", 40.0), ("danger", 70.0)] {
            let Some(t) = raised_ns(&s, "clearance", sev) else {
                panic!("{name}: no clearance {sev}: {}", s["alarms"]);
            };
            let d = day(t);
            println!(
                "{name}: clearance {sev} on day {d:.2}, the truth at {limit} um on day {:.2}",
                truth_day(sc, limit)
            );
            assert!(
                d + slack >= truth_day(sc, limit - 3.0),
                "{name}: {sev} early, day {d:.2}"
            );
            if sev == "alert" {
                assert!(
                    d < truth_day(sc, 70.0) + slack,
                    "{name}: alert only on day {d:.2}"
                );
            }
        }
        assert!(
            s["session_s"].as_f64().unwrap() > 29.0 * 86_400.0,
            "{name}: {}",
            s["session_s"]
        );
        read.push((*name, clearance(&s)));
    }
    let (_, (ca, sa)) = read[0];
    for (name, (cb, sb)) in &read {
        println!("{name}: {cb:.1} +- {sb:.1} um");
        assert!(
            (ca - cb).abs() < sa.max(*sb),
            "{name}: {cb} +- {sb} against {ca} +- {sa} every 12 h"
        );
    }
}
