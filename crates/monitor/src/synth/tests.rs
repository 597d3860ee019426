use super::*;

#[test]
fn courses_should_ramp_and_step_where_scripted() {
    let r = Course {
        kind: "ramp".into(),
        from: 10.0,
        to: Some(80.0),
        start: 0.2,
        end: 0.8,
    };
    for (f, want) in [(0.0, 10.0), (0.2, 10.0), (0.5, 45.0), (0.8, 80.0), (1.0, 80.0)] {
        assert!((r.at(f) - want).abs() < 1e-12, "{f}: {}", r.at(f));
    }
    let s = Course {
        kind: "step".into(),
        from: 0.1,
        to: Some(0.101),
        start: 0.4,
        end: 1.0,
    };
    assert_eq!((s.at(0.39), s.at(0.4)), (0.1, 0.101));
}

#[test]
fn the_rng_should_be_reproducible_and_roughly_standard_normal() {
    let mut a = Rng::new(7);
    let mut b = Rng::new(7);
    let xs: Vec<f64> = (0..20000).map(|_| a.normal()).collect();
    assert!(xs
        .iter()
        .zip((0..20000).map(|_| b.normal()))
        .all(|(x, y)| *x == y));
    let m = xs.iter().sum::<f64>() / xs.len() as f64;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / xs.len() as f64;
    // Standard errors: 0.007 for the mean, 0.01 for the variance.
    assert!(m.abs() < 0.03 && (v - 1.0).abs() < 0.04, "{m} {v}");
}

#[test]
fn a_scenario_with_a_negative_speed_or_another_axis_should_be_refused_not_panic() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../replay/scenarios/baseline.toml"
    ))
    .unwrap();
    assert!(parse(&text).is_ok());
    let bad = text.replace("[session]", "[speed]\nrpm = -300.0\n\n[session]");
    let e = parse(&bad).unwrap_err().to_string();
    assert!(e.contains("speed: rpm"), "{e}");
    let bad = text.replace("[session]", "[fault]\naxis = \"z\"\n\n[session]");
    assert!(parse(&bad).unwrap_err().to_string().contains("fault.axis"));
}

/// Three captures of one scenario, without noise, disturbances or losses,
/// and their x and y samples (from the JSON payloads, 5 decimals).
fn quiet_session(plant: &str) -> Vec<(Vec<f64>, Vec<f64>)> {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../replay/scenarios/baseline.toml"
    ))
    .unwrap()
    .replace("captures = 60", "captures = 3")
    .replace("[session]", "[noise]\ndensity_ug_per_sqrt_hz = 0.0\n[disturbance]\nmotor_m_per_s2 = 0.0\nfeeder_m_per_s2 = 0.0\nbroadband_m_per_s2 = 0.0\n[loss]\npacket_loss = 0.0\n\n[session]")
        + plant;
    let sc = parse(&text).unwrap();
    let f = rotortwin_model::machine::bundled(&[]).unwrap();
    let (msgs, _) = generate(&f, &sc, &|| {}).unwrap();
    let blocks: Vec<serde_json::Value> = msgs
        .iter()
        .filter(|m| m.topic == sc.sensor.topic)
        .map(|m| serde_json::from_slice(&m.payload).unwrap())
        .collect();
    let axis = |b: &serde_json::Value, a: &str| -> Vec<f64> {
        b[a].as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    blocks
        .chunks(16)
        .map(|c| {
            (
                c.iter().flat_map(|b| axis(b, "x")).collect(),
                c.iter().flat_map(|b| axis(b, "y")).collect(),
            )
        })
        .collect()
}

/// A `[plant]` reaches the data: the sensor gains scale the rotor's
/// vibration exactly (to the payload's rounding to 5 decimals), and a
/// 430 Hz, Q = 20 mounting resonance multiplies the +-5 Hz band there by
/// about 18 (the transmissibility is 20.0 at 430 Hz and 18.0-18.4 at +-5 Hz;
/// test in `plant.rs`; bound 15) and the band at 95-105 Hz by 1.04-1.06
/// (bound 1.05 +- 0.02): the same stretch of the same run, filtered.
#[test]
fn a_plants_gains_and_mounting_resonance_should_reach_the_data_only() {
    let own = quiet_session("");
    let gained = quiet_session("\n[plant]\ngain_x = 1.05\ngain_y = 0.96\n");
    for ((ox, oy), (gx, gy)) in own.iter().zip(&gained) {
        for (o, g, k) in [(ox, gx, 1.05), (oy, gy, 0.96)] {
            let worst = o.iter().zip(g).fold(0.0f64, |m, (a, b)| m.max((k * a - b).abs()));
            // Each value is rounded to 5e-6 in the payload: k 5e-6 + 5e-6.
            assert!(worst <= (k + 1.0) * 5e-6 + 1e-12, "{worst}");
        }
    }
    let resonant = quiet_session("\n[plant.resonance]\nfrequency_hz = 430.0\nq = 20.0\n");
    let band = |x: &[f64], f0: f64| {
        use rotortwin_model::analysis::spectrum::{amplitude_spectrum, Window};
        let s = amplitude_spectrum(x, 2560.0, Window::Hann).amplitude;
        let bin = |f: f64| (f / (2560.0 / x.len() as f64)).round() as usize;
        (bin(f0 - 5.0)..=bin(f0 + 5.0))
            .map(|i| s[i] * s[i])
            .sum::<f64>()
            .sqrt()
    };
    for ((ox, _), (rx, _)) in own.iter().zip(&resonant) {
        let (at, below) = (
            band(rx, 430.0) / band(ox, 430.0),
            band(rx, 100.0) / band(ox, 100.0),
        );
        println!("430 Hz band x {at:.1}, 100 Hz band x {below:.3}");
        assert!(at > 15.0, "{at}");
        assert!((below - 1.05).abs() < 0.02, "{below}");
    }
}

/// Every scenario under replay/scenarios (the bundled sessions' and the
/// foreign plants' recipes) parses and passes its checks.
#[test]
fn every_scenario_under_replay_should_parse() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../replay/scenarios");
    let mut n = 0;
    for dir in [root.to_string(), format!("{root}/foreign")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                let text = std::fs::read_to_string(&p).unwrap();
                parse(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                n += 1;
            }
        }
    }
    assert!(n >= 7, "{n} scenarios");
}

/// Wear at bearing 1 only: the truth carries each bearing's clearance and
/// the largest as the combined value, and each capture's machine has each
/// bearing's own; a bearing the machine lacks is refused by name; without
/// a per-bearing course nothing changes (the field is not even written).
#[test]
fn a_bearings_own_clearance_course_should_reach_its_bearing_only() {
    let base = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../replay/scenarios/baseline.toml"
    ))
    .unwrap();
    let f = rotortwin_model::machine::bundled(&[]).unwrap();
    let bearings: Vec<String> = f.bearings.units.keys().cloned().collect();
    let one = parse(
        &(base.clone() + "\n[drift.bearing_clearance_um.1]\nkind = \"ramp\"\nfrom = 10.0\nto = 70.0\n"),
    )
    .unwrap();
    let truth = scripted_truth(&one, &bearings);
    let last = truth.last().unwrap();
    assert_eq!(last.bearing_clearance_um["1"], 70.0);
    assert_eq!(last.bearing_clearance_um["2"], 10.0);
    assert_eq!(last.clearance_um, 70.0);
    let m = capture_machine(&f, last);
    assert_eq!(
        (
            m.bearings.units["1"].clearance_um,
            m.bearings.units["2"].clearance_um
        ),
        (70.0, 10.0)
    );
    let mid = &truth[truth.len() / 2];
    assert!(mid.bearing_clearance_um["1"] > 10.0 && mid.bearing_clearance_um["1"] < 70.0);

    let three =
        parse(&(base.clone() + "\n[drift.bearing_clearance_um.3]\nkind = \"constant\"\nfrom = 30.0\n"))
            .unwrap();
    let e = generate(&f, &three, &|| {}).unwrap_err().to_string();
    assert!(e.contains("bearing 3"), "{e}");

    let plain = parse(&base).unwrap();
    let t = &scripted_truth(&plain, &bearings)[0];
    assert!(t.bearing_clearance_um.is_empty());
    assert_eq!(capture_machine(&f, t).bearings.units["2"].clearance_um, 10.0);
    assert!(!serde_json::to_string(t).unwrap().contains("bearing_clearance_um"));
}

/// A second sensor (`[[other_sensor]]`) rides on the same model run: its
/// blocks come on its own topic, numbered from 0 on their own, with its own
/// noise; the first sensor's blocks are those it has alone (the same
/// generator streams), and node 9's vibration is not node 2's.
#[test]
fn an_other_sensor_should_get_its_own_blocks_from_the_same_run() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../replay/scenarios/baseline.toml"
    ))
    .unwrap()
    .replace("captures = 60", "captures = 2");
    let one = parse(&text).unwrap();
    let two = parse(&format!(
        "{text}\n[[other_sensor]]\nid = \"A302-0018\"\ntopic = \"bs951/gw-01/A302-0018/accel\"\nnode = 9\n"
    ))
    .unwrap();
    let f = rotortwin_model::machine::bundled(&[]).unwrap();
    let (a, _) = generate(&f, &one, &|| {}).unwrap();
    let (b, _) = generate(&f, &two, &|| {}).unwrap();
    let on = |msgs: &[Message], topic: &str| -> Vec<serde_json::Value> {
        msgs.iter()
            .filter(|m| m.topic == topic)
            .map(|m| serde_json::from_slice(&m.payload).unwrap())
            .collect()
    };
    let (first_alone, first) = (on(&a, &one.sensor.topic), on(&b, &one.sensor.topic));
    assert_eq!(first_alone, first, "the first sensor's data do not change");
    let other = on(&b, "bs951/gw-01/A302-0018/accel");
    assert!(!other.is_empty());
    assert_eq!(other[0]["seq"], 0);
    assert!(other.iter().all(|m| m["sensor"] == "A302-0018"));
    assert_ne!(other[0]["x"], first[0]["x"]);
    // Arrival order over both sensors.
    assert!(b.windows(2).all(|w| w[0].log_time_ns <= w[1].log_time_ns));
    let dup = format!("{text}\n[[other_sensor]]\nid = \"A302-0017\"\ntopic = \"x\"\nnode = 9\n");
    let e = parse(&dup).unwrap_err().to_string();
    assert!(e.contains("other_sensor[0]") && e.contains("already used"), "{e}");
}

/// A continuous stream (a long capture) carries a speed reading every 5 s,
/// so the daemon's reading (stale after 10 s) never goes stale: with one
/// reading at its start, a 10-minute stream was predicted at the nominal
/// speed after 10 s and failed conformance at 96 % of its windows. An
/// A302 capture (1.6 s) keeps its one reading.
#[test]
fn a_long_capture_should_carry_a_speed_reading_every_five_seconds() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../replay/scenarios/baseline.toml"
    ))
    .unwrap()
    .replace("captures = 60", "captures = 2");
    let f = rotortwin_model::machine::bundled(&[]).unwrap();
    let speed_times = |text: &str| -> Vec<u64> {
        let sc = parse(text).unwrap();
        let topic = sc.sensor.speed_topic.clone().unwrap();
        let (msgs, _) = generate(&f, &sc, &|| {}).unwrap();
        msgs.iter()
            .filter(|m| m.topic == topic)
            .map(|m| m.log_time_ns)
            .collect()
    };
    assert_eq!(speed_times(&text).len(), 2, "one a short capture");
    let long = speed_times(&text.replace("capture_samples = 4096", "capture_samples = 30720"));
    let start = long[0];
    let offsets: Vec<u64> = long.iter().map(|t| (t - start) / 1_000_000_000).collect();
    // 12 s captures 12 h apart: readings at 0, 5 and 10 s of each.
    assert_eq!(&offsets[..3], &[0, 5, 10]);
    assert_eq!(long.len(), 6);
}

/// A wandering schedule: `capture_jitter = 0.5` moves each capture by up
/// to half an interval either way, in order, and leaves the drift as it
/// was (the speed is drawn at the moved times); 0 (the default) changes
/// nothing, and more than 0.5 is refused.
#[test]
fn a_jittered_schedule_should_move_only_the_capture_times_within_half_an_interval() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../replay/scenarios/clearance-wear.toml"
    ))
    .unwrap();
    let f = rotortwin_model::machine::bundled(&[]).unwrap();
    let bearings: Vec<String> = f.bearings.units.keys().cloned().collect();
    let plain = parse(&text).unwrap();
    let mut wander = plain.clone();
    wander.session.capture_jitter = 0.5;
    let (a, b) = (
        scripted_truth(&plain, &bearings),
        scripted_truth(&wander, &bearings),
    );
    let interval_ns = plain.session.capture_interval_s * 1e9;
    let mut moved = 0.0f64;
    for (x, y) in a.iter().zip(&b) {
        let shift = (y.t_ns - x.t_ns) as f64 / interval_ns;
        assert!(shift.abs() <= 0.5, "moved {shift} intervals");
        moved = moved.max(shift.abs());
        assert_eq!(x.clearance_um, y.clearance_um);
    }
    assert!(moved > 0.4, "the largest move of 60 is {moved} of an interval");
    assert!(b.windows(2).all(|w| w[0].t_ns < w[1].t_ns));
    // Not written when 0, so the bundled scenarios' files do not change.
    assert!(!toml::to_string(&plain).unwrap().contains("capture_jitter"));
    let bad = text.replace(
        "capture_interval_s = 43200.0",
        "capture_interval_s = 43200.0\ncapture_jitter = 0.6",
    );
    let e = parse(&bad).unwrap_err().to_string();
    assert!(e.contains("capture_jitter"), "{e}");
}

/// The speed wanders in plant time (`truth::scripted_truth`): over 2 000
/// captures its standard deviation is `wander_rpm` and its correlation
/// from one capture to the next exp(-dt / tau), 0.78 an hour apart and
/// 0.05 twelve hours apart with the default 4 h. Tolerances: 15 % on the
/// deviation, about three times its sampling error with the captures'
/// correlation (some 250 independent ones an hour apart); 0.06 on the
/// correlation, four times its error sqrt((1 - a^2) / n).
#[test]
fn the_speed_should_wander_with_its_deviation_and_correlation_time_on_any_schedule() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../replay/scenarios/baseline.toml"
    ))
    .unwrap();
    let mut sc = parse(&text).unwrap();
    sc.session.captures = 2000;
    for interval_h in [1.0, 12.0] {
        sc.session.capture_interval_s = interval_h * 3600.0;
        let v: Vec<f64> = scripted_truth(&sc, &[])
            .iter()
            .map(|t| t.speed_rpm - sc.speed.rpm)
            .collect();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let lag1 = v.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum::<f64>() / (n - 1.0) / var;
        let a = (-interval_h / sc.speed.wander_hours).exp();
        assert!(
            (var.sqrt() / sc.speed.wander_rpm - 1.0).abs() < 0.15,
            "{interval_h} h: sd {}",
            var.sqrt()
        );
        assert!(
            (lag1 - a).abs() < 0.06,
            "{interval_h} h: correlation {lag1}, expected {a}"
        );
    }
}
