use super::*;
use crate::daemon::config;
use rotortwin_model::progress::Quiet;

/// Plant A's bundled wear session replayed by the bundled config's
/// uncommissioned twin (on the measuring grid, as commissioning replays
/// a baseline), by a core as `run` builds it and by a measuring-only one.
/// The first raises alarms (the clearance wears through its limits, and
/// the plant is not the twin's model); the second must carry out none,
/// and measure the same windows. (Plant A's healthy baseline served
/// until 2026-12-25, when its speed stopped walking beyond the model's
/// and the uncommissioned twin no longer alarmed on it.) Returns (alarm transitions, their counter's sum, the windows
/// measured) for each.
fn replayed(measuring_only: bool, s: &Settings) -> (usize, f64, Vec<BaselineWindow>) {
    let a = &s.assets[0];
    let spec = spec_for(s, 0).unwrap().for_measuring();
    let map = map_of(s, 0, &a.machine.file, &a.machine.source_sha256, spec, &Quiet).unwrap();
    let core = Core::with_twins(s, vec![Some(map)]);
    let core = if measuring_only {
        core.measuring_only()
    } else {
        core
    };
    let session = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../replay/foreign/plant-a-wear.mcap");
    let (mut transitions, mut windows) = (0, Vec::new());
    let r = replay_with(
        core,
        &session,
        &ReplaySettings::default(),
        |action, _| match action {
            Action::AlarmTransition { .. } => transitions += 1,
            Action::Twin(step) => windows.push(step.measured.clone()),
            _ => {}
        },
    )
    .unwrap();
    let counted = r.core.metrics().sum("rotortwin_alarm_transitions_total", &[]);
    (transitions, counted, windows)
}

#[test]
fn a_measuring_only_core_should_raise_no_alarm_and_measure_what_any_core_measures() {
    let dir = tempfile::tempdir().unwrap();
    let mut s =
        config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/rotortwin.toml")).unwrap();
    s.cache_dir = dir.path().to_path_buf();
    s.assets[0].commissioning = Commissioning::None;
    s.assets[0].twin.prediction = Prediction::Map;
    let (raised, counted, measured) = replayed(false, &s);
    assert!(
        raised > 0,
        "the uncommissioned twin raised no alarm on plant A's wear"
    );
    assert_eq!(counted, raised as f64);
    let (quiet, quiet_counted, quiet_measured) = replayed(true, &s);
    assert_eq!((quiet, quiet_counted), (0, 0.0));
    assert!(measured.len() > 50, "{} windows", measured.len());
    assert_eq!(quiet_measured, measured);
}
