//! Continuous against periodic (docs/twin.md, "Evidence"): a 30-minute
//! continuous stream of one plant state and one A302 capture of the same
//! state give the same posterior. The stream's 2 000-odd overlapping
//! windows (a window every 0.8 s, fewer where a lost block breaks one)
//! share their model-form error; counted as independent they would
//! shrink the sigma some 45 times. Counted honestly (the first window in
//! full, the rest at their share of `independence_s`), the stream holds
//! about 1.5 captures' evidence, so its sigma is within 30 % of the
//! capture's, and their means agree within the larger sigma.

use super::run::{commissioned, replay, SessionRun, Setup};
use super::{drawn, session, Kind, Plant};
use crate::common::cache::generate_cached;
use crate::common::plants::DRAWN_PLANT_SEEDS;

/// The stream's length [s].
const STREAM_S: f64 = 1800.0;

/// The stream or the capture of `p` at its healthy state, at a fixed
/// speed, each on its own seed.
fn of(p: &Plant, kind: Kind) -> rotortwin::synth::Scenario {
    let mut s = session(p, kind);
    s.session.captures = 1;
    s.speed.wander_rpm = 0.0;
    s.seed = p.seed + 7 + u64::from(kind == Kind::Stream);
    if kind == Kind::Stream {
        let block = s.session.block_samples as f64;
        s.session.capture_samples = ((STREAM_S * s.session.fs_hz / block).round() * block) as usize;
    }
    s
}

/// The reading at the session's end of each bearing (two sensors) or of
/// the combined clearance (one sensor) [um].
fn last(r: &SessionRun) -> Vec<(f64, f64)> {
    let w = &r.end;
    match w.bearings_um.is_empty() {
        true => vec![w.clearance_um],
        false => w.bearings_um.clone(),
    }
}

#[test]
#[ignore = "validation tier (docs/testing.md): a 30-minute stream against one capture of the same state"]
fn a_30_minute_stream_and_one_capture_of_the_same_state_should_give_the_same_posterior() {
    // The second drawn plant: the first's two-sensor commissioning is
    // refused on its 120-capture baseline (the acceptance reports it).
    let p = drawn(DRAWN_PLANT_SEEDS[1]);
    let stream = generate_cached(&of(&p, Kind::Stream));
    let capture = generate_cached(&of(&p, Kind::Capture));
    let mut failures = Vec::new();
    for setup in [Setup::OneSensor, Setup::TwoSensors] {
        let dir = tempfile::tempdir().unwrap();
        let s = match commissioned(&p, setup, dir.path()).0 {
            Ok(s) => s,
            Err(e) => panic!("plant {}, {}: {e}", p.name, setup.label()),
        };
        let t = std::time::Instant::now();
        let st = replay(&s, Kind::Stream, &stream);
        let wall = t.elapsed().as_secs_f64();
        let ca = replay(&s, Kind::Capture, &capture);
        println!(
            "{}: stream of {} windows replayed in {wall:.1} s; alarms {:?}",
            setup.label(),
            st.steps.len(),
            st.raised
        );
        assert!(st.steps.len() > 1500, "{} windows", st.steps.len());
        if !st.raised.is_empty() {
            failures.push(format!(
                "{}: the healthy stream raised {:?}",
                setup.label(),
                st.raised
            ));
        }
        for (b, ((ms, ss), (mc, sc))) in last(&st).into_iter().zip(last(&ca)).enumerate() {
            println!(
                "{} reading {}: stream {ms:.1} +- {ss:.1} um, capture {mc:.1} +- {sc:.1} um (ratio {:.2})",
                setup.label(),
                b + 1,
                ss / sc
            );
            if (ms - mc).abs() > sc.max(ss) {
                failures.push(format!("{} {}: means {ms:.1} and {mc:.1}", setup.label(), b + 1));
            }
            if (ss / sc - 1.0).abs() > 0.3 {
                failures.push(format!("{} {}: sigmas {ss:.2} and {sc:.2}", setup.label(), b + 1));
            }
        }
    }
    // A ratchet (as the acceptance's): what is known not to hold yet.
    let unexpected: Vec<&String> = failures
        .iter()
        .filter(|f| !OPEN.iter().any(|o| f.starts_with(o)))
        .collect();
    let now_met: Vec<&&str> = OPEN
        .iter()
        .filter(|o| !failures.iter().any(|f| f.starts_with(**o)))
        .collect();
    assert!(
        unexpected.is_empty() && now_met.is_empty(),
        "not met: {unexpected:#?}; met now, take them out of OPEN: {now_met:?}"
    );
}

/// What does not hold yet (2026-12-25, commit a7270c4): with two sensors
/// the stream's bearing 2 (the partner sensor's) reads 10.0 +- 0.4 um
/// against the capture's 9.7 +- 3.0: its evidence is over-counted
/// somewhere in the two-bearing belief (bearing 1's sigma agrees, 5.9
/// against 5.7). Not found yet; docs/twin.md, "Validation in plant time".
const OPEN: &[&str] = &["two-sensors 2: sigmas"];
