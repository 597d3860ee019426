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
