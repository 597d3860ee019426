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
        t.update(&z(50e-6, 0.1005, 4e-6, 2e-4));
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
    // 0.486 sigma. The grid's 0.25 um/window rate cells are about the
    // rate's own sigma here (0.22 um/window), so allow 10 %.
    assert!(
        (t.sigma()[0] / (4e-6 * 0.4859) - 1.0).abs() < 0.10,
        "{:?}",
        t.sigma()
    );
}

#[test]
fn the_clearance_filter_should_follow_a_wear_ramp_without_lag() {
    let mut t = Tracker::new(start(), [30e-6, 1e-3], [0.3e-6, 0.1e-3], 100e-6);
    // Fits of a ramp of 1.5 um per window: after the filter has learnt
    // the rate, the estimate sits on the ramp.
    for k in 0..40 {
        t.update(&z(10e-6 + 1.5e-6 * k as f64, 0.1, 5e-6, 2e-4));
    }
    let truth = 10e-6 + 1.5e-6 * 39.0;
    let c = t.params().clearance_m;
    assert!((c - truth).abs() < 1e-6, "{c} vs {truth}");
    assert!((t.rate() - 1.5e-6).abs() < 0.1e-6, "rate {}", t.rate());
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
    let mut t = Tracker::new(start(), [30e-6, 1e-3], [0.3e-6, 0.1e-3], 100e-6);
    for _ in 0..10 {
        t.update(&one);
    }
    let c = t.params().clearance_m;
    assert!((c - 10e-6).abs() < 0.5e-6, "{c}");
    assert!(t.sigma()[0] < 2e-6, "{:?}", t.sigma());
}

#[test]
fn a_clearance_step_should_be_found_within_a_few_windows() {
    // 20 windows at 80 um, then a new bearing at 10 um.
    let mut t = Tracker::new(start(), [30e-6, 1e-3], [0.3e-6, 0.1e-3], 100e-6);
    for _ in 0..20 {
        t.update(&z(80e-6, 0.1, 3e-6, 2e-4));
    }
    assert!((t.params().clearance_m - 80e-6).abs() < 1e-6);
    for _ in 0..5 {
        t.update(&z(10e-6, 0.1, 3e-6, 2e-4));
    }
    let c = t.params().clearance_m;
    assert!((c - 10e-6).abs() < 2e-6, "{c}");
}

#[test]
fn a_huge_rate_change_should_give_a_kernel_no_wider_than_the_rate_axis() {
    // q = inf would ask for an infinite kernel; it spreads the rate
    // evenly instead.
    let mut t = Tracker::new(start(), [30e-6, 1e-3], [f64::INFINITY, 0.1e-3], 100e-6);
    t.update(&z(20e-6, 0.1, 3e-6, 2e-4));
    let (c, var, _) = t.grid.moments();
    assert!(c.is_finite() && var.is_finite());
}

#[test]
fn a_restored_grid_of_other_steps_should_not_be_valid() {
    let mut t = Tracker::new(start(), [30e-6, 1e-3], [0.3e-6, 0.1e-3], 100e-6);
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
