use super::*;

/// A fit with a Gaussian likelihood of clearance (mean c, sigma sc) on
/// the map's 2 um grid over 0-100 um, and an eccentricity (e, se).
fn z(c: f64, e: f64, sc: f64, se: f64) -> Fit {
    z_with(c, e, sc, se, |_| f64::NEG_INFINITY)
}

/// As [`z`], with the log-likelihood at least `tail(c)`.
fn z_with(c: f64, e: f64, sc: f64, se: f64, tail: impl Fn(f64) -> f64) -> Fit {
    let loglik = (0..=50)
        .map(|k| {
            let x = k as f64 * 2e-6;
            (-0.5 * ((x - c) / sc).powi(2)).max(tail(x))
        })
        .collect();
    Fit {
        params: Params {
            clearance_m: c,
            eccentricity_m: e,
        },
        cov: [[sc * sc, 0.0], [0.0, se * se]],
        chi2: 0.0,
        used: 8,
        clearance_loglik: loglik,
        c0_m: 0.0,
        dc_m: 2e-6,
    }
}

/// The default walks (`TwinSettings`): 0.6 sqrt(2) um/day of rate and
/// 0.1 sqrt(2) mm of eccentricity over a day.
const Q: [f64; 2] = [
    0.6e-6 * std::f64::consts::SQRT_2,
    0.1e-3 * std::f64::consts::SQRT_2,
];

/// Half a day: the bundled sessions' 12 h a capture.
const HALF_DAY: f64 = 0.5;

fn start() -> Params {
    Params {
        clearance_m: 10e-6,
        eccentricity_m: 0.1,
    }
}

#[test]
fn the_tracker_should_average_repeated_fits_down_by_root_n() {
    let mut t = Tracker::new(start(), [1.0, 1.0], [1e-12, 0.0], 100e-6);
    for _ in 0..16 {
        t.update(&z(50e-6, 0.1005, 4e-6, 2e-4), HALF_DAY, 1.0);
    }
    let c = t.params().clearance_m;
    assert!(
        (c - 50e-6).abs() < 0.1e-6 && (t.e - 0.1005).abs() < 1e-9,
        "{c} {}",
        t.e
    );
    // Eccentricity: 16 equal measurements give sigma / 4.
    assert!((t.sigma()[1] / 5e-5 - 1.0).abs() < 1e-3, "{:?}", t.sigma());
    // Clearance with an unknown constant rate: a straight-line fit of 16
    // points has sigma_end = sigma sqrt(2 (2n - 1) / (n (n + 1))) =
    // 0.486 sigma. The grid's 0.5 um/day rate cells (0.25 um a window of
    // half a day) are about the rate's own sigma here (0.22 um a window),
    // so allow 10 %.
    assert!(
        (t.sigma()[0] / (4e-6 * 0.4859) - 1.0).abs() < 0.10,
        "{:?}",
        t.sigma()
    );
}

#[test]
fn the_clearance_filter_should_follow_a_wear_ramp_without_lag() {
    let mut t = Tracker::new(start(), [30e-6, 1e-3], Q, 100e-6);
    // Fits of a ramp of 1.5 um per window of half a day (3 um a day):
    // after the filter has learnt the rate, the estimate sits on the ramp.
    for k in 0..40 {
        t.update(&z(10e-6 + 1.5e-6 * k as f64, 0.1, 5e-6, 2e-4), HALF_DAY, 1.0);
    }
    let truth = 10e-6 + 1.5e-6 * 39.0;
    let c = t.params().clearance_m;
    assert!((c - truth).abs() < 1e-6, "{c} vs {truth}");
    assert!((t.rate() - 3e-6).abs() < 0.2e-6, "rate {} m/day", t.rate());
}

#[test]
fn a_long_shallow_likelihood_tail_should_die_out_as_windows_multiply() {
    // A peak at 10 um (sigma 2 um) over a tail only 2.5 below it from 30
    // to 100 um: one window's mean is far up the tail.
    let tail = |c: f64| if c >= 30e-6 { -2.5 } else { f64::NEG_INFINITY };
    let one = z_with(10e-6, 0.1, 2e-6, 2e-4, tail);
    let (mut sw, mut sc) = (0.0, 0.0);
    for (k, l) in one.clearance_loglik.iter().enumerate() {
        sw += l.exp();
        sc += l.exp() * k as f64 * 2e-6;
    }
    assert!(sc / sw > 25e-6, "one window's mean {}", sc / sw);
    let mut t = Tracker::new(start(), [30e-6, 1e-3], Q, 100e-6);
    for _ in 0..10 {
        t.update(&one, HALF_DAY, 1.0);
    }
    let c = t.params().clearance_m;
    assert!((c - 10e-6).abs() < 0.5e-6, "{c}");
    assert!(t.sigma()[0] < 2e-6, "{:?}", t.sigma());
}

#[test]
fn a_clearance_step_should_be_found_within_a_few_windows() {
    // 20 windows at 80 um, then a new bearing at 10 um.
    let mut t = Tracker::new(start(), [30e-6, 1e-3], Q, 100e-6);
    for _ in 0..20 {
        t.update(&z(80e-6, 0.1, 3e-6, 2e-4), HALF_DAY, 1.0);
    }
    assert!((t.params().clearance_m - 80e-6).abs() < 1e-6);
    for _ in 0..5 {
        t.update(&z(10e-6, 0.1, 3e-6, 2e-4), HALF_DAY, 1.0);
    }
    let c = t.params().clearance_m;
    assert!((c - 10e-6).abs() < 2e-6, "{c}");
}

#[test]
fn a_huge_rate_change_should_give_a_kernel_no_wider_than_the_rate_axis() {
    // q = inf would ask for an infinite kernel; it spreads the rate
    // evenly instead.
    let mut t = Tracker::new(start(), [30e-6, 1e-3], [f64::INFINITY, Q[1]], 100e-6);
    t.update(&z(20e-6, 0.1, 3e-6, 2e-4), HALF_DAY, 1.0);
    let (c, var, _) = t.grid.moments();
    assert!(c.is_finite() && var.is_finite());
}

#[test]
fn a_restored_grid_of_other_steps_should_not_be_valid() {
    let mut t = Tracker::new(start(), [30e-6, 1e-3], Q, 100e-6);
    assert!(t.is_valid());
    t.grid.dr_m = 1e-300;
    assert!(!t.is_valid());
}

#[test]
fn a_feature_under_its_absolute_error_should_say_nothing_and_one_far_above_it_should_read_as_a_plain_log_ratio(
) {
    let mut cfg = FitConfig::uniform(0.05);
    cfg.absolute[2] = 1e-3;
    // Both under the absolute error (a line in the model's notch, a plant
    // line under the noise): a 20-fold ratio (3.0 in log) reads as 0.38.
    let (m, p) = (5e-4f64, 2.5e-5f64);
    let r = cfg.shifted_ln(2, m.ln()) - cfg.shifted_ln(2, p.ln());
    assert!(r.abs() < 0.4 && r < (m / p).ln() / 7.0, "{r}");
    // Both 100 x above it: the log ratio of 2 within 1 %.
    let (m, p) = (0.2f64, 0.1f64);
    let r = cfg.shifted_ln(2, m.ln()) - cfg.shifted_ln(2, p.ln());
    assert!((r - 2f64.ln()).abs() < 0.01 * 2f64.ln(), "{r}");
    // No absolute error: ln x itself.
    assert_eq!(cfg.shifted_ln(0, 0.3f64.ln()), 0.3f64.ln());
}

/// A map over 0-120 um whose features are each exp(a + b c) in clearance
/// (c in um): linear in log, so its interpolation is exact and its
/// roughness zero. The support band's two features change fastest.
fn log_linear_map() -> SensitivityMap {
    use crate::twin::features::Feature;
    use crate::twin::map::MapSpec;
    let mut spec = MapSpec::default_for(300.0, 2, true);
    spec.speed_rpm = vec![300.0];
    spec.clearance_um = vec![0.0, 40.0, 80.0, 120.0];
    spec.eccentricity_m = vec![0.0995, 0.1015];
    let points = spec
        .clearance_um
        .iter()
        .flat_map(|&c| {
            let mut values = [0.0; N];
            for f in Feature::ALL {
                let b = match f {
                    Feature::BandX | Feature::BandY => 0.05,
                    Feature::VcX | Feature::VcY => 0.04,
                    _ => 0.01,
                };
                values[f.index()] = 1e-2 * (b * c).exp();
            }
            let f = Features {
                values,
                ..Default::default()
            };
            [f, f]
        })
        .collect();
    SensitivityMap::assemble("log-linear".into(), spec, points)
}

/// A plant at 10 um whose support band stands 1.8 times the model's (its
/// pedestal differs): with the band trusted as the other features, the fit
/// reads the clearance the band alone says (10 + ln 1.8 / 0.05 = 21.8 um)
/// more than the truth. Weighted by hand: the band's two features carry 2
/// of 3.4 units of weight (each 1 um of clearance sigma, against 1.25 um
/// for the VC lines and 5 um for the rest), so the fit reads about 17 um.
/// With the band's further error of 1 (20 um of clearance), about 10.
#[test]
fn a_support_band_that_differs_from_the_models_should_not_carry_the_fit_with_its_own_error() {
    use crate::twin::features::Feature;
    let map = log_linear_map();
    let p = Params {
        clearance_m: 10e-6,
        eccentricity_m: 0.1,
    };
    let mut m = map.predict(300.0, p);
    for f in [Feature::BandX, Feature::BandY] {
        m.values[f.index()] *= 1.8;
    }
    m.noise = [1e-9; N];
    let trusted = FitConfig::uniform(0.05);
    let banded = trusted.with_support_band_floor(1.0);
    let c = |cfg: &FitConfig| fit(&map, &m, 300.0, cfg, None).unwrap().params.clearance_m * 1e6;
    let (c_trusted, c_banded) = (c(&trusted), c(&banded));
    assert!((c_trusted - 16.9).abs() < 1.5, "{c_trusted}");
    assert!((c_banded - 10.0).abs() < 0.5, "{c_banded}");
}

/// Plant time: one wear, 10 to 85 um over 90 days, seen by captures every
/// 6 h, 12 h and 3.5 days (exact fits, sigma 5 um). The filters' dynamics
/// are in days, so one setting follows it at every interval: the estimate
/// at day 90 within 1 um of the truth and the rate within 0.1 um a day of
/// its 0.83.
#[test]
fn one_wear_seen_at_any_capture_interval_should_read_the_same_clearance_and_rate() {
    let rate = 75e-6 / 90.0;
    for interval_days in [0.25, 0.5, 3.5] {
        let mut t = Tracker::new(start(), [30e-6, 1e-3], Q, 120e-6);
        let n = (90.0 / interval_days) as usize;
        let mut dt = 0.0;
        for k in 0..=n {
            let day = k as f64 * interval_days;
            t.update(&z(10e-6 + rate * day, 0.1, 5e-6, 2e-4), dt, 1.0);
            dt = interval_days;
        }
        let truth = 10e-6 + rate * n as f64 * interval_days;
        let c = t.params().clearance_m;
        assert!(
            (c - truth).abs() < 1e-6,
            "every {interval_days} d: {c} vs {truth}"
        );
        assert!(
            (t.rate() - rate).abs() < 0.1e-6,
            "every {interval_days} d: rate {} vs {rate}",
            t.rate()
        );
    }
}

/// No time between two windows, no drift: the second's prediction moves
/// nothing, so two identical fits at one instant are two measurements of
/// one state.
#[test]
fn windows_at_one_instant_should_not_move_the_belief_between_them() {
    let mut t = Tracker::new(start(), [30e-6, 1e-3], Q, 100e-6);
    t.update(&z(40e-6, 0.1, 4e-6, 2e-4), 0.0, 1.0);
    let before = t.grid.p.clone();
    t.grid.predict(Q[0], 0.0);
    assert_eq!(t.grid.p, before);
    assert_eq!(t.e_belief(0.0).1, t.sigma()[1]);
}

/// The power posterior: a hundred windows of one instant, each weighing a
/// hundredth of a capture, move the belief as one capture does (the
/// evidence of a continuous stretch is counted once, docs/twin.md, "Plant
/// time"). With no time between them the prediction is the identity and
/// the log-likelihoods add, so the two agree but for the likelihood's
/// floor (exp(-8) a window), which lifts the one full window's far tail
/// and none of the hundredths' (with a 4 um fit: 0.02 um of mean and 3.5 %
/// of sigma). A 10 um fit keeps the floor off the prior's support: held
/// to a tenth of the grid's 0.5 um step and 2 % of sigma.
#[test]
fn a_hundred_windows_weighing_a_hundredth_each_should_read_as_one_capture() {
    let fit = z(40e-6, 0.1004, 10e-6, 2e-4);
    let mut one = Tracker::new(start(), [30e-6, 1e-3], Q, 100e-6);
    one.update(&fit, HALF_DAY, 1.0);
    let mut many = Tracker::new(start(), [30e-6, 1e-3], Q, 100e-6);
    many.update(&fit, HALF_DAY, 0.01);
    for _ in 1..100 {
        many.update(&fit, 0.0, 0.01);
    }
    let (a, b) = (one.params(), many.params());
    assert!((a.clearance_m - b.clearance_m).abs() < 0.05e-6, "{a:?} {b:?}");
    let (s1, s100) = (one.sigma()[0], many.sigma()[0]);
    assert!((s1 / s100 - 1.0).abs() < 0.02, "sigma {s1} against {s100}");
    assert!((a.eccentricity_m - b.eccentricity_m).abs() < 1e-9);
    assert!((one.sigma()[1] / many.sigma()[1] - 1.0).abs() < 1e-6);
    // Counted as full captures, the hundred would read ten times surer.
    let mut full = Tracker::new(start(), [30e-6, 1e-3], Q, 100e-6);
    full.update(&fit, HALF_DAY, 1.0);
    for _ in 1..100 {
        full.update(&fit, 0.0, 1.0);
    }
    assert!(full.sigma()[1] < 0.2 * one.sigma()[1]);
}
