use super::*;
use crate::twin::map::MapSpec;

/// A twin over a flat map (the features do not matter here).
fn twin() -> AssetTwin {
    twin_on(small_spec(), 1e-3)
}

/// A 6-point grid at 300 r/min.
fn small_spec() -> MapSpec {
    let mut spec = MapSpec::default_for(300.0, 2, true);
    spec.speed_rpm = vec![300.0];
    spec.clearance_um = vec![0.0, 60.0, 120.0];
    spec.eccentricity_m = vec![0.0995, 0.1015];
    spec
}

/// A twin over a flat map of `spec`, every feature `value`.
fn twin_on(spec: MapSpec, value: f64) -> AssetTwin {
    let f = Features {
        values: [value; features::N],
        ..Default::default()
    };
    let n = spec.points();
    let map = SensitivityMap::assemble("k".into(), spec, vec![f; n]);
    let lines = Lines {
        mesh_hz: 600.0,
        vc_hz: 40.0,
    };
    let nominal = Params {
        clearance_m: 10e-6,
        eccentricity_m: 0.1,
    };
    AssetTwin::new(
        "m",
        TwinSettings::default(),
        Arc::new(map),
        lines,
        nominal,
        (2.8, 7.1),
    )
}

#[test]
fn a_saved_filter_state_should_not_outlive_the_reference_it_was_made_with() {
    // Filters that have moved to 60 um while uncommissioned.
    let mut snap = twin().snapshot();
    let q = [0.3e-6, 0.1e-3];
    let moved = Params {
        clearance_m: 60e-6,
        eccentricity_m: 0.1,
    };
    snap.tracker = Some(Tracker::new(moved, PRIOR_SIGMA_M, q, 120e-6));
    let state = Params {
        clearance_m: 20e-6,
        eccentricity_m: 0.1,
    };
    let c = crate::twin::reference::correction_from(&[], state, 2.0, "abc".into());
    let fresh = twin().commissioned(c.clone()).estimates().clearance_um.value;
    // Into a newly commissioned twin: the filters start at its state.
    let mut b = twin().commissioned(c.clone());
    b.restore(snap.clone());
    assert_eq!(b.reference().name(), "commissioned");
    assert_eq!(b.estimates().clearance_um.value, fresh);
    // Into an uncommissioned twin, as before: restored.
    let mut u = twin();
    u.restore(snap.clone());
    assert!((u.estimates().clearance_um.value - 60.0).abs() < 1.0);
    // A commissioned twin's state into the same commissioning: restored.
    let mut b2 = twin().commissioned(c.clone());
    b2.restore(snap);
    let mut again = b2.snapshot();
    again.tracker = Some(Tracker::new(moved, PRIOR_SIGMA_M, q, 120e-6));
    let mut b3 = twin().commissioned(c);
    b3.restore(again);
    assert!((b3.estimates().clearance_um.value - 60.0).abs() < 1.0);
}

#[test]
fn a_shelve_should_be_positive_and_at_most_thirty_days() {
    let now = 1_000;
    assert_eq!(AssetTwin::shelve_until(now, 60.0), Some(now + 60_000_000_000));
    for d in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e30, MAX_SHELVE_S + 1.0] {
        assert_eq!(AssetTwin::shelve_until(now, d), None, "{d}");
    }
    assert!(AssetTwin::shelve_until(i64::MAX - 10, MAX_SHELVE_S).is_some());
}

/// A twin whose sensor streams a window every 10 s (configured): its
/// silence is alarmed after no_data_s, the schedule's floor.
fn streaming() -> AssetTwin {
    twin().with_schedule(ScheduleConfig {
        capture_interval_s: Some(10.0),
        ..ScheduleConfig::default()
    })
}

/// A sensor silent through a restart: the restored twin alarms it when its
/// silence passes no_data_s, or 10 s after the restart if that is later (a
/// daemon that was away is not a silent sensor; its kept session's backlog
/// comes in that time). A twin that never saw a window alarms nothing.
#[test]
fn a_sensor_silent_through_a_restart_should_still_be_alarmed() {
    let s = 1_000_000_000i64;
    let no_data = TwinSettings::default().no_data_s;
    let sensor_raised = |ev: &[AlarmEvent]| {
        ev.iter()
            .any(|e| e.kind == Kind::Sensor && e.transition == crate::alarm::Transition::Raised)
    };
    let mut before = streaming();
    before.last_window_ns = Some(100 * s);
    let snap = before.snapshot();
    assert_eq!(snap.last_window_ns, Some(100 * s));
    let snap: Snapshot = serde_json::from_str(&serde_json::to_string(&snap).unwrap()).unwrap();
    // Restarted 5 s after the last window: alarmed at no_data_s, not before.
    let mut after = streaming();
    after.restore(snap.clone());
    let restart = 105 * s;
    assert!(after.on_time(restart).is_empty());
    let due = 100 * s + (no_data * 1e9) as i64;
    assert!(after.on_time(due - s).is_empty());
    assert!(sensor_raised(&after.on_time(due + s)));
    // Restarted long after (the daemon was away): 10 s of grace first.
    let mut late = streaming();
    late.restore(snap);
    let restart = 100 * s + (3.0 * no_data * 1e9) as i64;
    assert!(late.on_time(restart).is_empty());
    assert!(late.on_time(restart + 9 * s).is_empty());
    assert!(sensor_raised(&late.on_time(restart + 11 * s)));
    // Never a window, nothing to be silent about.
    let mut fresh = twin();
    assert!(fresh.on_time(1000 * s).is_empty());
}

/// The daemon's clock steps an hour forward and then back: neither step is
/// a silence, and a real silence after them is still alarmed on time.
#[test]
fn a_clock_step_of_an_hour_should_neither_raise_nor_hide_a_sensor_alarm() {
    let s = 1_000_000_000i64;
    let h = 3600 * s;
    let no_data = (TwinSettings::default().no_data_s * 1e9) as i64;
    let sensor_raised = |ev: &[AlarmEvent]| {
        ev.iter()
            .any(|e| e.kind == Kind::Sensor && e.transition == crate::alarm::Transition::Raised)
    };
    // Unshifted, the forward step would read as an hour of silence.
    let mut unshifted = streaming();
    unshifted.last_window_ns = Some(100 * s);
    assert!(sensor_raised(&unshifted.on_time(101 * s + h)));
    let mut t = streaming();
    t.last_window_ns = Some(100 * s);
    t.shift_clock(h);
    assert!(t.on_time(101 * s + h).is_empty(), "a step forward is no silence");
    t.shift_clock(-h);
    assert!(t.on_time(102 * s).is_empty());
    // Stepped back without the shift, a silence would go unseen for an
    // hour; shifted, it is alarmed at no_data_s.
    let mut back = streaming();
    back.last_window_ns = Some(100 * s + h);
    back.shift_clock(-h);
    assert!(back.on_time(100 * s + no_data - s).is_empty());
    assert!(sensor_raised(&back.on_time(100 * s + no_data + s)));
}

#[test]
fn the_one_sensor_fit_should_take_the_support_band_with_its_further_error_and_the_rest_as_the_reference_has_them(
) {
    use crate::twin::features::Feature;
    let t = twin();
    let (own, reference) = (t.fit_config(300.0), t.reference.fit_config(&t.cfg, 300.0));
    let band = t.cfg.support_band_floor;
    assert!(band > 0.0);
    for f in Feature::ALL {
        let i = f.index();
        let want = match f {
            Feature::BandX | Feature::BandY => reference.floor[i].hypot(band),
            _ => reference.floor[i],
        };
        assert_eq!(own.floor[i], want, "{}", f.name());
        assert_eq!(own.offset[i], reference.offset[i]);
    }
}

/// Commissioning replays its baseline on the smallest map
/// (`MapSpec::for_measuring`): that is only sound while what the twin
/// measured does not depend on its map. Two twins on maps of other grids
/// and values, with the same nominal speed, fed the same windows (a mesh
/// and a varying-compliance line, a little noise, at two speeds), must
/// measure the same, while their estimates differ.
#[test]
fn what_the_twin_measured_should_not_depend_on_its_map() {
    use rotortwin_model::analysis::spectrum::{amplitude_spectrum, Window};
    let full = MapSpec::default_for(300.0, 2, true);
    let mut twins = [twin_on(small_spec(), 1e-3), twin_on(full, 5e-3)];
    let (fs, n) = (2560.0, 4096);
    let mut seen: [Vec<BaselineWindow>; 2] = Default::default();
    for w in 0..30u32 {
        let speed = if w < 15 { 300.0 } else { 297.0 };
        let r = speed / 300.0;
        let signal = |phase: f64| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    let t = (w as f64 * n as f64 + i as f64) / fs;
                    let noise = ((i as f64 * 12.9898 + w as f64 * 78.233).sin() * 43758.5453).fract() - 0.5;
                    0.3 * (std::f64::consts::TAU * 600.0 * r * t + phase).sin()
                        + 0.05 * (std::f64::consts::TAU * 40.0 * r * t).sin()
                        + 0.01 * noise
                })
                .collect()
        };
        let (x, y) = (signal(0.0), signal(1.0));
        let (sx, sy) = (
            amplitude_spectrum(&x, fs, Window::Hann),
            amplitude_spectrum(&y, fs, Window::Hann),
        );
        // Captures 10 s apart: each its own capture, so the provisional
        // reference is learnt from the first five.
        let t0 = w as i64 * 10_000_000_000;
        for (k, t) in twins.iter_mut().enumerate() {
            let step = t.on_window(TwinWindow {
                t0_ns: t0,
                x: Axis {
                    samples: &x,
                    spectrum: &sx,
                    rms_m_per_s2: 0.2,
                },
                y: Axis {
                    samples: &y,
                    spectrum: &sy,
                    rms_m_per_s2: 0.2,
                },
                fs_hz: fs,
                speed_rpm: speed,
                velocity_rms_m_per_s: 1e-3,
                lost_blocks: 0,
                received_blocks: 16,
                recv_ns: t0 + 1_600_000_000,
            });
            seen[k].push(step.measured);
        }
    }
    assert!(seen[0]
        .iter()
        .all(|m| m.sensor_fault.is_none() && m.features.values[0] > 0.0));
    assert_eq!(seen[0], seen[1]);
    let est = twins
        .each_ref()
        .map(|t| t.last_step.as_ref().map(|s| format!("{:?}", s.estimates)));
    assert_ne!(
        est[0], est[1],
        "the two maps should give the twins different estimates"
    );
}

/// A sound window of a 600 Hz line, received at `recv_ns` as it ends.
fn sound_window(recv_ns: i64, run: impl FnOnce(TwinWindow<'_>)) {
    window_at(recv_ns - 1_600_000_000, 0.2, run);
}

/// The plant-time issue's first finding: a gateway sending a capture every
/// 12 h raised the sensor alarm at its second capture (no_data_s = 60 s),
/// and the alarm suppressed everything after. With the schedule learnt,
/// six captures 12 h apart, looked at every hour, raise nothing and every
/// window is fitted; a silence of three intervals raises the sensor alarm
/// and suppresses the machine alarms; the next window clears it at once
/// and is judged on its own.
#[test]
fn a_capture_every_twelve_hours_should_raise_no_sensor_alarm_and_a_silence_of_three_should() {
    use crate::alarm::Transition;
    let h = 3_600_000_000_000i64;
    let sensor =
        |ev: &[AlarmEvent], tr: Transition| ev.iter().any(|e| e.kind == Kind::Sensor && e.transition == tr);
    let mut t = twin();
    let mut last = 0;
    for k in 0..6 {
        let at = 100 * h + k * 12 * h;
        sound_window(at, |w| {
            let step = t.on_window(w);
            assert!(
                step.measured.sensor_fault.is_none(),
                "capture {k}: {:?}",
                step.measured.sensor_fault
            );
            assert!(!sensor(&step.events, Transition::Raised));
        });
        for hour in 1..12 {
            assert!(t.on_time(at + hour * h).is_empty(), "capture {k}, hour {hour}");
        }
        last = at;
    }
    let r = t.schedule();
    assert_eq!(r.interval_source, crate::twin::schedule::IntervalSource::Learnt);
    assert!((r.interval_s.unwrap() - 43_200.0).abs() < 2.0, "{r:?}");
    assert_eq!(r.missed_captures, 0);
    assert!(
        t.on_time(last + 35 * h).is_empty(),
        "two intervals missed: late, not silent"
    );
    let raised = t.on_time(last + 37 * h);
    assert!(sensor(&raised, Transition::Raised), "{raised:?}");
    assert!(raised.iter().any(|e| e.transition == Transition::Suppressed));
    sound_window(last + 48 * h, |w| {
        let step = t.on_window(w);
        assert!(sensor(&step.events, Transition::Cleared), "{:?}", step.events);
        assert!(
            step.measured.sensor_fault.is_none(),
            "{:?}",
            step.measured.sensor_fault
        );
    });
    assert_eq!(t.schedule().missed_captures, 3);
}

/// A capture whose blocks came but whose window a lost block broke is no
/// silence: with data every 12 h and a window only every fourth capture,
/// nothing is raised; with no data at all for three intervals, the sensor
/// alarm is.
#[test]
fn captures_that_made_no_window_should_not_count_as_silence() {
    use crate::alarm::Transition;
    let h = 3_600_000_000_000i64;
    let mut t = twin();
    let mut at = 100 * h;
    for k in 0..12 {
        // 16 blocks of 0.1 s.
        for b in 0..16 {
            let recv = at + (b + 1) * 100_000_000;
            t.on_data(recv, recv - 100_000_000, recv, 1.6);
        }
        if k % 4 == 0 {
            sound_window(at + 1_600_000_000, |w| {
                t.on_window(w);
            });
        }
        for hour in 1..12 {
            let ev = t.on_time(at + hour * h);
            assert!(ev.is_empty(), "capture {k}, hour {hour}: {ev:?}");
        }
        at += 12 * h;
    }
    let last = at - 12 * h;
    let ev = t.on_time(last + 37 * h);
    assert!(
        ev.iter()
            .any(|e| e.kind == Kind::Sensor && e.transition == Transition::Raised),
        "{ev:?}"
    );
}

/// A window of a 600 Hz line whose data starts at `t0_ns` and whose axes
/// have an RMS of `rms_m_per_s2` (below 0.003: a dead axis), received as
/// it ends.
fn window_at(t0_ns: i64, rms_m_per_s2: f64, run: impl FnOnce(TwinWindow<'_>)) {
    use rotortwin_model::analysis::spectrum::{amplitude_spectrum, Window};
    let (fs, n) = (2560.0, 4096);
    let x: Vec<f64> = (0..n)
        .map(|i| 0.3 * (std::f64::consts::TAU * 600.0 * i as f64 / fs).sin())
        .collect();
    let sx = amplitude_spectrum(&x, fs, Window::Hann);
    let axis = Axis {
        samples: &x,
        spectrum: &sx,
        rms_m_per_s2,
    };
    run(TwinWindow {
        t0_ns,
        x: axis,
        y: axis,
        fs_hz: fs,
        speed_rpm: 300.0,
        velocity_rms_m_per_s: 1e-3,
        lost_blocks: 0,
        received_blocks: 16,
        recv_ns: t0_ns + 1_600_000_000,
    });
}

/// When the sensor alarm (a persistence of 2) is raised by a dead axis:
/// the data's start times of the raising window, from the first faulty.
fn dead_axis_raised_after_s(starts_ns: impl Iterator<Item = i64>) -> Option<f64> {
    use crate::alarm::Transition;
    let mut t = twin();
    let mut first = None;
    for t0 in starts_ns {
        let first = *first.get_or_insert(t0);
        let mut raised = false;
        window_at(t0, 1e-4, |w| {
            raised = t
                .on_window(w)
                .events
                .iter()
                .any(|e| e.kind == Kind::Sensor && e.transition == Transition::Raised);
        });
        if raised {
            return Some((t0 - first) as f64 * 1e-9);
        }
    }
    None
}

/// The plant-time issue: alarm persistence is a count of independent
/// captures. The sensor alarm judges measurements, whose evidence is data
/// that does not overlap (a window's noise is its own): it raises on the
/// second faulty capture of a schedule, however far apart, and in a
/// continuous stream (windows overlapping by half) on the second window
/// that does not overlap the first, 1.6 s of data in, not on the second
/// window (0.8 s).
#[test]
fn the_sensor_alarm_should_persist_two_captures_on_any_schedule_and_two_windows_of_data_in_a_stream() {
    let h = 3_600_000_000_000i64;
    for every in [10_000_000_000, 6 * h, 84 * h] {
        let at = dead_axis_raised_after_s((0..5).map(|k| 100 * h + k * every));
        assert_eq!(at, Some(every as f64 * 1e-9), "a capture every {every} ns");
    }
    // A window every hop of 0.8 s for 1.5 h, one stretch of data.
    let hop = 800_000_000i64;
    let at = dead_axis_raised_after_s((0..100).map(|k| 100 * h + k * hop)).expect("raised");
    assert!((at - 1.6).abs() < 1e-9, "raised {at} s into the stream");
}
