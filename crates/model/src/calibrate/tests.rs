use super::check::Unit;
use super::evaluate::{line, mac};
use super::lm::{minimize, LmOptions, Residuals};
use super::spec::{Difference, Quantity};
use super::stats::{statistics, ParameterState};
use super::transform::{Bound, Transform};
use super::*;
use crate::machine::BUNDLED_SZLH420;
use nalgebra::{Complex, DMatrix};

fn machine_path() -> &'static Path {
    Path::new("configs/szlh420.toml")
}

fn prepared(spec: &str) -> (Spec, Problem) {
    prepare(spec, Path::new("spec.toml"), BUNDLED_SZLH420, machine_path()).unwrap_or_else(|e| panic!("{e}"))
}

fn issues(spec: &str) -> Vec<Issue> {
    match prepare(spec, Path::new("spec.toml"), BUNDLED_SZLH420, machine_path()) {
        Err(CalibrateError::Spec { issues, .. }) => issues,
        Err(e) => panic!("expected spec issues, got {e}"),
        Ok(_) => panic!("the spec was accepted"),
    }
}

/// A residual function of plain closures (no tracking).
struct Plain<F: Fn(&[f64]) -> Vec<f64> + Sync>(F);

impl<F: Fn(&[f64]) -> Vec<f64> + Sync> Residuals for Plain<F> {
    type Track = ();
    fn residuals(&self, z: &[f64], _: &()) -> Result<(Vec<f64>, ()), CalibrateError> {
        Ok(((self.0)(z), ()))
    }
}

fn options(difference: Difference) -> LmOptions {
    LmOptions {
        max_iterations: 200,
        fd_step: 1e-7,
        difference,
        chi2_tolerance: 0.0,
        step_tolerance: 1e-12,
    }
}

#[test]
fn calibrate_lm_should_find_the_minimum_of_rosenbrock_from_the_usual_start() {
    let p = Plain(|z: &[f64]| vec![10.0 * (z[1] - z[0] * z[0]), 1.0 - z[0]]);
    for d in [Difference::Forward, Difference::Central] {
        let o = minimize(&p, &[-1.2, 1.0], (), &options(d), &Quiet).unwrap();
        println!("{d:?}: {:?} in {} iterations, {:?}", o.z, o.iterations, o.stop);
        assert!(
            (o.z[0] - 1.0).abs() < 1e-6 && (o.z[1] - 1.0).abs() < 1e-6,
            "{:?}",
            o.z
        );
        assert!(o.stop.converged(), "{:?}", o.stop);
        assert!(
            o.chi2_history.windows(2).all(|w| w[1] < w[0]),
            "chi2 must fall at every accepted step"
        );
    }
}

#[test]
fn calibrate_lm_should_fit_an_exponential_decay_with_a_non_zero_residual() {
    // y = 2 exp(-0.7 t) + small known wiggle: the minimum is where the normal
    // equations hold, which is checked through the gradient at the result.
    let t: Vec<f64> = (0..20).map(|i| i as f64 * 0.25).collect();
    let y: Vec<f64> = t
        .iter()
        .map(|t| 2.0 * (-0.7 * t).exp() + 0.01 * (3.0 * t).sin())
        .collect();
    let p = Plain(|z: &[f64]| {
        t.iter()
            .zip(&y)
            .map(|(t, y)| z[0] * (-z[1] * t).exp() - y)
            .collect()
    });
    let o = minimize(&p, &[1.0, 0.1], (), &options(Difference::Central), &Quiet).unwrap();
    let g = o.jacobian.transpose() * nalgebra::DVector::from_column_slice(&o.r);
    assert!(g.amax() < 1e-9, "gradient {g}");
    assert!(
        (o.z[0] - 2.0).abs() < 0.02 && (o.z[1] - 0.7).abs() < 0.02,
        "{:?}",
        o.z
    );
}

#[test]
fn calibrate_transforms_should_round_trip_and_report_bounds() {
    for t in [
        Transform::Logit {
            lower: -2.0,
            upper: 5.0,
        },
        Transform::Log { lower: 1e8 },
    ] {
        for x in [-1.9, 0.0, 3.3, 1.5e8, 7e8] {
            if !t.contains(x) {
                continue;
            }
            let z = t.to_z(x);
            assert!((t.to_x(z) - x).abs() <= 1e-12 * x.abs().max(1.0), "{t:?} {x}");
            let h = 1e-6;
            let fd = (t.to_x(z + h) - t.to_x(z - h)) / (2.0 * h);
            assert!((fd / t.dx_dz(z) - 1.0).abs() < 1e-6, "{t:?} {x}");
        }
    }
    let t = Transform::Logit {
        lower: 0.0,
        upper: 1.0,
    };
    assert_eq!(t.at_bound(t.to_x(40.0), 0.5), Some(Bound::Upper));
    assert_eq!(t.at_bound(0.5, 0.5), None);
    assert!(t.to_x(800.0) <= 1.0 && t.to_x(-800.0) >= 0.0);
}

fn state(x: f64) -> ParameterState {
    ParameterState {
        x,
        dx_dz: 1.0,
        at_bound: false,
        fallback_scale: 1.0,
    }
}

#[test]
fn calibrate_stats_should_give_the_linear_least_squares_covariance() {
    // r = A x - b with unit weights: C = (A^T A)^-1 * max(1, chi2 / dof).
    let a = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 1.0, 1.0, 1.0, 2.0, 1.0, 3.0]);
    let r = [0.1, -0.2, 0.3, 0.0];
    let st = statistics(&a, &r, 4, &[state(2.0), state(-1.0)], 1e-3);
    let c = (a.transpose() * &a).try_inverse().unwrap();
    let chi2 = 0.14;
    assert!((st.chi2 - chi2).abs() < 1e-12 && st.dof == 2);
    assert_eq!(st.covariance_scale, 1.0, "chi2/dof = 0.07 is below 1");
    for j in 0..2 {
        let se = st.standard_error[j].unwrap();
        assert!((se - c[(j, j)].sqrt()).abs() < 1e-12, "{se}");
    }
    let rho = st.correlation[0][1].unwrap();
    assert!((rho - c[(0, 1)] / (c[(0, 0)] * c[(1, 1)]).sqrt()).abs() < 1e-12);
    // A larger residual scales the covariance by chi2 / dof.
    let big = [3.0, -2.0, 1.0, 0.5];
    let st = statistics(&a, &big, 4, &[state(2.0), state(-1.0)], 1e-3);
    assert!((st.covariance_scale - 14.25 / 2.0).abs() < 1e-12);
    // No residual degrees of freedom: the stated uncertainties alone.
    let st = statistics(
        &a.rows(0, 2).into_owned(),
        &big[..2],
        2,
        &[state(2.0), state(-1.0)],
        1e-3,
    );
    assert_eq!((st.dof, st.covariance_scale), (0, 1.0));
}

#[test]
fn calibrate_stats_should_name_two_parameters_that_enter_only_as_a_sum() {
    // Residuals depend on x0 + x1 only: equal columns.
    let a = DMatrix::from_row_slice(3, 3, &[1.0, 1.0, 0.5, 2.0, 2.0, 0.0, -1.0, -1.0, 1.0]);
    let st = statistics(&a, &[0.0; 3], 3, &[state(1.0), state(1.0), state(1.0)], 1e-3);
    assert_eq!(st.identifiable, vec![false, false, true]);
    assert!(st.standard_error[0].is_none() && st.standard_error[1].is_none());
    assert!(st.standard_error[2].is_some());
    let weak = st.directions.last().unwrap();
    assert!(!weak.identifiable && weak.relative < 1e-12);
    assert!(
        (weak.vector[0] + weak.vector[1]).abs() < 1e-8,
        "{:?}",
        weak.vector
    );
    // A parameter at its bound is left out and keeps no standard error.
    let mut ps = [state(1.0), state(1.0), state(1.0)];
    ps[1].at_bound = true;
    let st = statistics(&a, &[0.0; 3], 3, &ps, 1e-3);
    assert_eq!(st.identifiable, vec![true, true, true]);
    assert!(st.standard_error[0].is_some() && st.standard_error[1].is_none());
}

/// Three parameters, each seen by its own target row: one very sensitive
/// (1e4 sigmas per 100 %), one the data determine well (50, i.e. 2 %), one
/// they hardly see (0.5, 200 %); with priors of 0.3 (3.3 sigmas per 100 %)
/// on every one, as the commissioning has them.
fn scaled_three(priors: bool) -> (DMatrix<f64>, usize) {
    let data = [1e4, 50.0, 0.5];
    let rows = if priors { 6 } else { 3 };
    let a = DMatrix::from_fn(rows, 3, |i, j| match i {
        i if i < 3 && i == j => data[j],
        i if i >= 3 && i - 3 == j => 1.0 / 0.3,
        _ => 0.0,
    });
    (a, 3)
}

#[test]
fn calibrate_stats_with_a_prior_on_every_parameter_should_call_identifiable_what_the_data_determine_better_than_the_prior(
) {
    let ps = [state(1.0), state(1.0), state(1.0)];
    // Without priors the relative test alone: 50 is 5e-3 of 1e4, below
    // rcond 1e-2, so the well-determined parameter is named too.
    let (a, data) = scaled_three(false);
    let st = statistics(&a, &[0.0; 3], data, &ps, 1e-2);
    assert_eq!(st.identifiable, vec![true, false, false]);
    // With a prior on every parameter: 50 >= 3.3 (the data at least halve
    // the prior variance) is identifiable however strong the first is;
    // 0.5 < 3.3 is not.
    let (a, data) = scaled_three(true);
    let st = statistics(&a, &[0.0; 6], data, &ps, 1e-2);
    assert_eq!(st.identifiable, vec![true, true, false]);
    // Its standard error is the posterior's, 1 / sqrt(50^2 + 3.3^2); the
    // one the data hardly see gets none.
    let se = st.standard_error[1].expect("a standard error");
    let expected = 1.0 / (50.0f64.powi(2) + (1.0f64 / 0.3).powi(2)).sqrt();
    assert!(
        (se - expected).abs() < 1e-12 * expected.max(1.0),
        "{se} vs {expected}"
    );
    assert!(st.standard_error[2].is_none(), "{:?}", st.standard_error);
    assert_eq!(
        st.directions.iter().map(|d| d.identifiable).collect::<Vec<_>>(),
        [true, true, false]
    );
}

#[test]
fn calibrate_mac_should_tell_forward_from_backward_and_ignore_scale() {
    let i = Complex::new(0.0, 1.0);
    let one = Complex::new(1.0, 0.0);
    let fwd = vec![(one, i), (one * 0.5, i * 0.5)];
    let bwd = vec![(one, -i), (one * 0.5, -i * 0.5)];
    let scaled: Vec<_> = fwd
        .iter()
        .map(|(x, y)| (x * Complex::new(0.0, -3.0), y * Complex::new(0.0, -3.0)))
        .collect();
    assert!((mac(&fwd, &scaled) - 1.0).abs() < 1e-12);
    assert!(mac(&fwd, &bwd) < 1e-12);
}

#[test]
fn calibrate_line_should_find_a_tone_in_its_window_only() {
    let fs = 1000.0;
    let x: Vec<f64> = (0..2000)
        .map(|k| {
            let t = k as f64 / fs;
            0.3 * (2.0 * std::f64::consts::PI * 123.4 * t).sin()
                + (2.0 * std::f64::consts::PI * 40.0 * t).sin()
        })
        .collect();
    let (f, a) = line(&x, fs, 120.0, 6.0).unwrap();
    assert!((f - 123.4).abs() < 0.01 && (a - 0.3).abs() < 0.01, "{f} {a}");
    assert!(line(&x, fs, 300.0, 5.0).is_none(), "no peak there");
    // A window of numerical noise holds local maxima, but no line.
    let noisy: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(k, v)| v + 1e-9 * ((k * k) as f64).sin())
        .collect();
    assert!(line(&noisy, fs, 300.0, 5.0).is_none(), "noise is not a line");
    assert!(line(&noisy, fs, 120.0, 6.0).is_some());
}

fn bundled_text_with(sets: &[(&str, &str)]) -> String {
    let mut text = BUNDLED_SZLH420.to_string();
    for (from, to) in sets {
        assert!(text.contains(from), "{from}");
        text = text.replacen(from, to, 1);
    }
    text
}

#[test]
fn calibrate_writer_should_change_only_the_free_keys_and_keep_every_comment() {
    let changes = [
        writer::Change {
            key: "bearings.1.stiffness_n_per_m".into(),
            value: 7.123456789e8,
            comment: "calibrated by spec.toml: k1".into(),
        },
        writer::Change {
            key: "shaft.elements.7.length_mm".into(),
            value: 61.5,
            comment: "calibrated by spec.toml: l7".into(),
        },
        writer::Change {
            key: "die.roller_angles_deg.1".into(),
            value: 181.25,
            comment: "calibrated by spec.toml: roller".into(),
        },
    ];
    let out = writer::rewrite(BUNDLED_SZLH420, &changes).unwrap();
    let expected = bundled_text_with(&[
        (
            "stiffness_n_per_m = 7.0e8 ",
            "# calibrated by spec.toml: k1\nstiffness_n_per_m = 7.123457e8 ",
        ),
        (
            "[[shaft.elements]] # element 7\nouter_diameter_mm = 190.0\ninner_diameter_mm = 80.0\nlength_mm = 60.0",
            "[[shaft.elements]] # element 7\nouter_diameter_mm = 190.0\ninner_diameter_mm = 80.0\n# calibrated by spec.toml: l7\nlength_mm = 61.5",
        ),
        (
            "roller_angles_deg = [180.0]",
            "# calibrated by spec.toml: roller\nroller_angles_deg = [181.25]",
        ),
    ]);
    assert_eq!(out, expected);
    let f = crate::machine::parse_str(&out, machine_path(), &[]).unwrap();
    assert_eq!(f.bearings.ordered()[0].1.stiffness_n_per_m, 7.123457e8);
    let bad = writer::Change {
        key: "bearings.1.stifness_n_per_m".into(),
        value: 1.0,
        comment: String::new(),
    };
    let e = writer::rewrite(BUNDLED_SZLH420, &[bad]).unwrap_err();
    assert!(e.contains("bearings.1.stifness_n_per_m"), "{e}");
    assert_eq!(writer::number(2.0), "2.0");
    assert_eq!(writer::number(1.0e-5), "1.0e-5");
    assert_eq!(writer::number(0.012345678), "0.01234568");
}

#[test]
fn calibrate_spec_should_list_every_error_with_its_key_and_a_fix_before_any_run() {
    let spec = r#"
[runs.linear]
set = ["bearings.support=linear"]
[[parameters]]
key = "bearings.1.stiffness_n_per_m"
lowr = 1e8
lower = 1e8
[[parameters]]
key = "bearings.1.stifness_n_per_m"
lower = 1e8
[[parameters]]
key = "gear.eccentricity_mm"
lower = 3.0
upper = 5.0
[[targets]]
quantity = "static-offset"
run = "linear"
pedestal = 1
axis = "x"
measured_mm = 0.1
sigma_mm = 0.01
[[targets]]
quantity = "line-frequency"
node = 19
axis = "x"
near_hz = 256.0
measured_hz = 256.0
sigma_hz = 0.1
[[targets]]
quantity = "modal-frequency"
near_hz = 70.0
measured_mm = 70.0
sigma_mm = 0.1
[[targets]]
quantity = "peak-to-peak"
run = "nowhere"
node = 2
axis = "y"
measured_um = 1.0
sigma_um = 0.1
"#;
    // The schema error comes first (deny_unknown_fields), alone.
    let is = issues(spec);
    assert!(
        is.iter()
            .any(|i| i.key == "parameters.1.lowr" && i.fix.contains("lower")),
        "{is:?}"
    );
    let is = issues(&spec.replace("lowr = 1e8\n", ""));
    for i in &is {
        println!("{i}");
    }
    let expect = [
        ("parameters.2.key", "not in the machine file"),
        ("parameters.3.lower", "exclude the machine file's value 2"),
        ("targets.1.pedestal", "no pedestals"),
        ("targets.2.run", "needs a time response"),
        ("targets.3.measured", "units this quantity does not have"),
        ("targets.4.run", "no run `nowhere`"),
    ];
    for (key, text) in expect {
        assert!(
            is.iter()
                .any(|i| i.key == key && i.message.contains(text) && !i.fix.is_empty()),
            "{key}: {text} not in {is:?}"
        );
    }
    assert_eq!(is.len(), expect.len(), "{is:?}");
}

/// Two support stiffnesses from modal and static targets of the model itself.
const SUPPORTS: &str = r#"
[[parameters]]
key = "bearings.1.stiffness_n_per_m"
lower = 0.0
[[parameters]]
key = "bearings.2.stiffness_n_per_m"
lower = 1.0e8
upper = 3.0e9
[[targets]]
quantity = "modal-frequency"
near_hz = 70.8
whirl = "backward"
measured_hz = 0.0
sigma_hz = 0.05
[[targets]]
quantity = "modal-frequency"
near_hz = 105.1
whirl = "forward"
measured_hz = 0.0
sigma_hz = 0.05
[[targets]]
quantity = "modal-damping"
near_hz = 257.1
measured = 0.0
sigma = 0.0002
[[targets]]
quantity = "static-offset"
pedestal = 2
axis = "y"
measured_um = 0.0
sigma_um = 0.5
"#;

/// The targets' values at `x`, written into the problem as its measurements
/// (with `noise` standard normal deviates times sigma, if given).
fn measure_at(problem: &mut Problem, x: &[f64], noise: Option<&[f64]>) {
    let values = {
        let e = Engine {
            problem,
            machine_text: BUNDLED_SZLH420,
            machine_path: machine_path(),
        };
        e.evaluate(x, &e.initial_track()).unwrap().values
    };
    for (i, (t, v)) in problem.targets.iter_mut().zip(values).enumerate() {
        t.measured = v + noise.map_or(0.0, |n| n[i] * t.sigma);
    }
}

fn fit(spec: &Spec, problem: &Problem) -> report::Report {
    calibrate(problem, &spec.solver, BUNDLED_SZLH420, machine_path(), &Quiet)
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn calibrate_should_recover_known_parameters_from_the_models_own_targets() {
    let (spec, mut problem) = prepared(SUPPORTS);
    let truth = [7.0e8 * 1.3, 9.0e8 * 0.8];
    measure_at(&mut problem, &truth, None);
    let r = fit(&spec, &problem);
    println!("{}", serde_json::to_string_pretty(&r).unwrap());
    assert!(
        r.converged && r.chi2_before > 100.0 && r.chi2_after < 1e-8,
        "{r:?}"
    );
    for (p, t) in r.parameters.iter().zip(truth) {
        assert!((p.value / t - 1.0).abs() < 1e-5, "{}: {} vs {t}", p.key, p.value);
        assert!(p.standard_error.is_some() && p.identifiable && p.at_bound.is_none());
    }
    assert_eq!(r.residuals[3].unit, Unit::Um);
    assert!(r.residuals.iter().all(|q| q.after_sigmas.abs() < 1e-4));
    assert!(r.residuals[0].mac.unwrap() > 0.99 && r.residuals[3].mac.is_none());
    // With noise of the stated size the truth is within 3 standard errors.
    let noise = [0.8, -1.3, 0.4, 1.1];
    measure_at(&mut problem, &truth, Some(&noise));
    let r = fit(&spec, &problem);
    assert!(r.converged && r.chi2_after > 1e-3, "{r:?}");
    for (p, t) in r.parameters.iter().zip(truth) {
        let se = p.standard_error.unwrap();
        println!("{}: {} +- {se} (truth {t})", p.key, p.value);
        assert!((p.value - t).abs() < 3.0 * se, "{}", p.key);
    }
    assert_eq!(r.dof, 2);
    assert_eq!(r.residuals[2].quantity, Quantity::ModalDamping);
}

#[test]
fn calibrate_should_keep_a_parameter_inside_its_bounds_and_report_it_at_the_bound() {
    // The truth of bearing 2 (1.2e9) lies above its upper bound (1.0e9).
    let (spec, mut problem) = prepared(&SUPPORTS.replace("upper = 3.0e9", "upper = 1.0e9"));
    measure_at(&mut problem, &[6.0e8, 1.2e9], None);
    let r = fit(&spec, &problem);
    println!("{}", serde_json::to_string_pretty(&r.parameters).unwrap());
    let k2 = &r.parameters[1];
    assert_eq!(k2.at_bound, Some(Bound::Upper), "{k2:?}");
    assert!(k2.value < 1.0e9 && k2.value > 0.999e9, "{}", k2.value);
    assert!(k2.standard_error.is_none());
    assert!(r.parameters[0].standard_error.is_some() && r.parameters[0].at_bound.is_none());
    assert!(r.chi2_after > 1.0, "the fit cannot reach the truth");
}

fn mode(
    f: f64,
    whirl: crate::solve::modal::Whirl,
    shape: Vec<(Complex<f64>, Complex<f64>)>,
) -> crate::solve::modal::Mode {
    crate::solve::modal::Mode {
        frequency_hz: f,
        undamped_frequency_hz: f,
        damping_ratio: 0.01,
        log_decrement: 0.0628,
        whirl,
        whirl_ratio: 0.0,
        eigenvalue_re: 0.0,
        eigenvalue_im: 0.0,
        backward_error: 0.0,
        shape,
    }
}

#[test]
fn calibrate_modal_target_should_follow_its_mode_by_shape_not_by_frequency_or_index() {
    use crate::solve::modal::Whirl;
    use evaluate::{pick_mode, Tracked};
    let (_, problem) = prepared(SUPPORTS);
    let target = &problem.targets[1]; // the forward mode near 105.1 Hz
    let (one, i) = (Complex::new(1.0, 0.0), Complex::new(0.0, 1.0));
    let fwd = vec![(one, i), (one * 0.2, i * 0.2)];
    let bwd = vec![(one, -i), (one * 0.2, -i * 0.2)];
    // After a step the backward mode is nearest the old frequency and first.
    let modes = [
        mode(105.0, Whirl::Backward, bwd.clone()),
        mode(107.0, Whirl::Forward, fwd.clone()),
    ];
    let tracked = Tracked::Mode {
        shape: fwd.clone(),
        frequency_hz: 105.1,
        mac: 1.0,
    };
    let (f, t) = pick_mode(target, &modes, &tracked).unwrap();
    assert_eq!(f, 107.0);
    assert!(matches!(t, Tracked::Mode { mac, .. } if mac > 0.999));
    // At the start (no shape yet) the whirl filter and near_hz choose.
    let start = Tracked::Mode {
        shape: vec![],
        frequency_hz: 105.1,
        mac: 1.0,
    };
    assert_eq!(pick_mode(target, &modes, &start).unwrap().0, 107.0);
    // A forward mode among backward ones only is lost, not replaced.
    let other = [mode(105.0, Whirl::Backward, bwd)];
    let lost = tracked;
    let e = pick_mode(target, &other, &lost).unwrap_err().to_string();
    assert!(e.contains("MAC"), "{e}");
}
