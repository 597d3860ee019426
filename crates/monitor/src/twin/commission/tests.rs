use super::baseline::check_correction;
use super::*;
use crate::twin::features::{Features, N};

fn window(speed: f64, fault: Option<&str>, v_mm_s: f64) -> BaselineWindow {
    BaselineWindow {
        speed_rpm: speed,
        features: Features {
            values: [1.0; N],
            noise: [0.01; N],
            ..Default::default()
        },
        velocity_rms_m_per_s: v_mm_s * 1e-3,
        sensor_fault: fault.map(String::from),
    }
}

#[test]
fn a_baseline_should_be_refused_with_its_reason_and_what_to_record() {
    let spec = CommissioningSpec::default();
    let ok: Vec<BaselineWindow> = (0..30)
        .map(|k| window(300.0 + 0.1 * k as f64, None, 1.0))
        .collect();
    let b = Baseline::of(&ok, &spec, (290.0, 310.0), (2.8, 7.1)).unwrap();
    assert_eq!((b.good_windows, b.faulty_windows), (30, 0));
    assert!((b.speed_rpm.median - 301.5).abs() < 1e-9);

    let few = &ok[..10];
    let e = Baseline::of(few, &spec, (290.0, 310.0), (2.8, 7.1)).unwrap_err();
    assert!(
        matches!(
            e,
            Refusal::TooFewWindows {
                good: 10,
                needed: 20,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("Record a longer healthy session"));

    let mut faulty = ok.clone();
    for w in faulty.iter_mut().take(3) {
        w.sensor_fault = Some("saturated".into());
    }
    let e = Baseline::of(&faulty, &spec, (290.0, 310.0), (2.8, 7.1)).unwrap_err();
    assert!(
        matches!(
            e,
            Refusal::SensorFaults {
                faulty: 3,
                total: 30,
                ..
            }
        ),
        "{e}"
    );

    let e = Baseline::of(&ok, &spec, (250.0, 290.0), (2.8, 7.1)).unwrap_err();
    assert!(matches!(e, Refusal::SpeedOutsideMap { .. }), "{e}");

    let rough: Vec<BaselineWindow> = (0..30).map(|_| window(300.0, None, 4.0)).collect();
    let e = Baseline::of(&rough, &spec, (290.0, 310.0), (2.8, 7.1)).unwrap_err();
    assert!(matches!(e, Refusal::IsoZone { zone: 'C', .. }), "{e}");
    let e = Baseline::of(&rough, &spec, (290.0, 310.0), (2.8, 3.5)).unwrap_err();
    assert!(matches!(e, Refusal::IsoZone { zone: 'D', .. }), "{e}");
}

#[test]
fn a_correction_too_uncertain_for_the_spec_should_ask_for_more_windows() {
    let spec = CommissioningSpec::default();
    let state = crate::twin::model::Params {
        clearance_m: 10e-6,
        eccentricity_m: 0.1,
    };
    // 25 windows whose first feature scatters by +-20 % (sd 0.2): its
    // standard error 0.04 is above 0.02, and (0.2 / 0.02)^2 = 100 are needed.
    let w: Vec<crate::twin::reference::Residuals> = (0..25)
        .map(|k| {
            let mut r = [Some(0.0); N];
            r[0] = Some(if k % 2 == 0 { 0.2 } else { -0.2 });
            (300.0, r, [None; N])
        })
        .collect();
    let c = crate::twin::reference::correction_from(&w, state, 2.0, "t".into());
    let e = check_correction(&c, 25, &spec).unwrap_err();
    match e {
        Refusal::TooFewWindows {
            needed, ref reason, ..
        } => {
            assert!((100..=110).contains(&needed), "{needed}");
            assert!(reason.contains("mesh_x"), "{reason}");
        }
        other => panic!("{other}"),
    }
    let calm: Vec<crate::twin::reference::Residuals> =
        (0..25).map(|_| (300.0, [Some(0.01); N], [None; N])).collect();
    let c = crate::twin::reference::correction_from(&calm, state, 2.0, "t".into());
    assert!(check_correction(&c, 25, &spec).is_ok());
}

/// A pedestal factor of 1, out of range or one too many is reported with
/// its key; the default set passes.
#[test]
fn pedestal_factors_should_be_checked_with_their_keys() {
    let mut spec = CommissioningSpec::default();
    assert_eq!(spec.pedestal_factors, spec::DEFAULT_PEDESTAL_FACTORS);
    assert!(spec.check().is_empty(), "{:?}", spec.check());
    spec.pedestal_factors = vec![0.9, 1.0, 5.0];
    let keys: Vec<String> = spec.check().into_iter().map(|(k, _, _)| k).collect();
    assert_eq!(keys, ["pedestal_factors[1]", "pedestal_factors[2]"]);
    spec.pedestal_factors = vec![0.8; spec::MAX_PEDESTAL_FACTORS + 1];
    let keys: Vec<String> = spec.check().into_iter().map(|(k, _, _)| k).collect();
    assert_eq!(keys, ["pedestal_factors"]);
}
