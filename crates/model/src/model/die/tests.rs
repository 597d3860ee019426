use super::*;
use crate::machine::{DieForceDirection, PressureLaw, Rotation};

fn paper_die() -> Die {
    Die::example()
}

/// Note: nip gap 7 mm, gamma(0) = 6.667, theta_max = 23.99 deg (0.1 %).
#[test]
fn extrusion_zone_should_match_the_notes_geometry() {
    let d = paper_die();
    assert!((d.gap(0.0, 0.1) - 0.007).abs() < 1e-12);
    assert!((d.density_ratio(0.0, 0.1) - 20.0 / 3.0).abs() < 1e-9);
    let lf = d.local_force(0.1);
    let deg = lf.theta_max_rad.to_degrees();
    println!(
        "theta_max = {deg:.4} deg, theta_t = {:.4} deg",
        lf.theta_t_rad.to_degrees()
    );
    assert!((deg / 23.99 - 1.0).abs() < 1e-3, "{deg}");
    assert!((d.density_ratio(lf.theta_max_rad, 0.1) - 1.0).abs() < 1e-9);
}

/// Note: die force magnitude with a 50 MPa plateau, e = 0.1 m: 2.29e5 N;
/// with lambda = 1 and no plateau: 2.32e4 N; tolerance 1 %.
/// (An independent midpoint rule with 20000 points gives 2.2916e5 and 2.3184e4 N.)
#[test]
fn die_force_should_match_the_notes_reference_figures() {
    let d = paper_die();
    let lf = d.local_force(0.1);
    let mag = lf.fx.hypot(lf.fy);
    println!("plateau 50 MPa: |F_h| = {mag:.1} N");
    assert!((mag / 2.29e5 - 1.0).abs() < 0.01, "{mag}");
    let mut d1 = paper_die();
    d1.pressure_coefficient_pa = 1.0;
    d1.pressure_law = PressureLaw::Exponential;
    let lf = d1.local_force(0.1);
    let mag = lf.fx.hypot(lf.fy);
    println!("lambda = 1, no plateau: |F_h| = {mag:.2} N");
    assert!((mag / 2.32e4 - 1.0).abs() < 0.01, "{mag}");
}

#[test]
fn quadrature_should_agree_with_a_fine_midpoint_rule() {
    let mut d = paper_die();
    d.pressure_coefficient_pa = 1.0;
    d.pressure_law = PressureLaw::Exponential;
    let lf = d.local_force(0.1);
    let n = 200_000;
    let h = lf.theta_max_rad / n as f64;
    let (mut fx, mut fy) = (0.0, 0.0);
    for i in 0..n {
        let th = (i as f64 + 0.5) * h;
        let p = d.pressure(d.density_ratio(th, 0.1));
        fx += d.width_m * (d.inner_radius_m - d.compressed_thickness_m) * p * th.cos() * h;
        fy += d.width_m * (d.inner_radius_m - d.compressed_thickness_m) * p * th.sin() * h;
    }
    let (hx, hy) = (fx + 0.3 * fy, fy + 0.3 * fx);
    assert!(
        (lf.fx / hx - 1.0).abs() < 1e-6 && (lf.fy / hy - 1.0).abs() < 1e-6,
        "{lf:?} vs {hx} {hy}"
    );
}

#[test]
fn eccentricity_derivative_should_match_finite_differences() {
    for law in [PressureLaw::Plateau, PressureLaw::Exponential] {
        let mut d = paper_die();
        d.pressure_law = law;
        for e in [0.0995, 0.1, 0.1004] {
            let h = 1e-8;
            let (p, m) = (d.local_force(e + h), d.local_force(e - h));
            let lf = d.local_force(e);
            let (fdx, fdy) = ((p.fx - m.fx) / (2.0 * h), (p.fy - m.fy) / (2.0 * h));
            assert!(
                (lf.dfx_de / fdx - 1.0).abs() < 1e-4,
                "{law:?} e={e}: {} vs {fdx}",
                lf.dfx_de
            );
            assert!(
                (lf.dfy_de / fdy - 1.0).abs() < 1e-4,
                "{law:?} e={e}: {} vs {fdy}",
                lf.dfy_de
            );
        }
    }
}

#[test]
fn tangent_stiffness_should_match_finite_differences_in_both_directions() {
    let cases = [
        (DieForceDirection::TowardNip, vec![std::f64::consts::PI]),
        (
            DieForceDirection::TowardNip,
            vec![0.7, 0.7 + std::f64::consts::PI],
        ),
        (DieForceDirection::Paper, vec![0.3]),
    ];
    for ((dir, angles), rotation) in cases
        .into_iter()
        .flat_map(|c| [(c.clone(), Rotation::Ccw), (c, Rotation::Cw)])
    {
        let mut d = paper_die();
        d.force_direction = dir;
        d.roller_angles_rad = angles;
        d.rotation = rotation;
        let (ux, uy) = (-3e-4, 2e-4);
        let f = d.force(ux, uy);
        let h = 1e-9;
        let fxp = d.force(ux + h, uy);
        let fxm = d.force(ux - h, uy);
        let fyp = d.force(ux, uy + h);
        let fym = d.force(ux, uy - h);
        let num = [
            [-(fxp.fx - fxm.fx) / (2.0 * h), -(fyp.fx - fym.fx) / (2.0 * h)],
            [-(fxp.fy - fxm.fy) / (2.0 * h), -(fyp.fy - fym.fy) / (2.0 * h)],
        ];
        let scale = f.k.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
        for r in 0..2 {
            for c in 0..2 {
                assert!(
                    (f.k[r][c] - num[r][c]).abs() < 1e-5 * scale,
                    "{dir:?} {rotation:?} k[{r}][{c}] {} vs {}",
                    f.k[r][c],
                    num[r][c]
                );
            }
        }
    }
}

#[test]
fn tabulated_force_should_match_the_exact_one() {
    let d = paper_die();
    let t = DieTable::new(&d, 0.099, 0.101, 1e-6);
    let mut worst: f64 = 0.0;
    for k in 0..997 {
        let e = 0.0991 + k as f64 * 1.7e-6 + 1e-8;
        let (a, b) = (d.local_force(e), t.get(e).unwrap());
        worst = worst
            .max((a.fx - b.fx).abs() / a.fx.abs())
            .max((a.fy - b.fy).abs() / a.fx.abs())
            .max((a.dfx_de - b.dfx_de).abs() / a.dfx_de.abs());
    }
    println!("table: worst relative error {worst:.2e}");
    assert!(worst < 1e-6, "{worst}");
    assert!(t.get(0.098).is_none() && t.get(0.102).is_none());
}

/// Toward the nip, a die displacement toward the roller opens the gap and
/// lowers the force (self-limiting); the printed Eq 24 does the opposite.
#[test]
fn force_toward_the_nip_should_limit_itself() {
    let d = paper_die();
    let f0 = d.force(0.0, 0.0);
    assert!(f0.fx < 0.0, "roller at 180 deg: force on the die points to -x");
    let f1 = d.force(-5e-4, 0.0);
    assert!(f1.fx.abs() < f0.fx.abs());
    assert!(f0.k[0][0] > 0.0, "positive direct stiffness");
    // Two rollers at 180 deg: the radial forces cancel.
    let mut d2 = paper_die();
    d2.roller_angles_rad = vec![0.0, std::f64::consts::PI];
    let f2 = d2.force(0.0, 0.0);
    assert!(f2.fx.abs() < 1e-6 * f0.fx.abs() && f2.fy.abs() < 1e-6 * f0.fx.abs());
    // The printed direction: pushing the die along its own displacement runs away.
    let mut dp = paper_die();
    dp.force_direction = DieForceDirection::Paper;
    dp.roller_angles_rad = vec![0.0];
    assert!(dp.force(0.0, 0.0).k[0][0] < 0.0, "negative stiffness");
}

/// The die spins at omega about +z (ccw) or -z (cw); its surface velocity is
/// computed here from omega x r, independently of the model's frame. Two
/// physical facts must hold for both senses and any roller position: the
/// friction of Eq 23 takes power out of the die surface at the nip, and the
/// compression zone lies upstream, where the die surface carries the material
/// toward the nip.
#[test]
fn friction_power_at_the_nip_should_be_negative_for_both_senses() {
    let omega = 300.0 * std::f64::consts::PI / 30.0;
    for rotation in [Rotation::Ccw, Rotation::Cw] {
        let spin = rotation.sign() * omega;
        let velocity = |r: [f64; 2]| [-spin * r[1], spin * r[0]];
        for phi in [std::f64::consts::PI, 0.0, 0.7, 2.0, 4.5] {
            let mut d = paper_die();
            d.rotation = rotation;
            d.roller_angles_rad = vec![phi];
            let mut frictionless = d.clone();
            frictionless.friction_coefficient = 0.0;
            let (f, f0) = (d.force(0.0, 0.0), frictionless.force(0.0, 0.0));
            let n = [phi.cos(), phi.sin()];
            let v_nip = velocity([d.inner_radius_m * n[0], d.inner_radius_m * n[1]]);
            let power = (f.fx - f0.fx) * v_nip[0] + (f.fy - f0.fy) * v_nip[1];
            assert!(power < 0.0, "{rotation:?} phi {phi}: friction power {power} W");
            // The model's own surface velocity agrees with omega x r.
            let vm = d.surface_velocity(n, omega);
            assert!((vm[0] - v_nip[0]).abs() < 1e-12 && (vm[1] - v_nip[1]).abs() < 1e-12);
            // The frictionless force points at the zone's centre of pressure,
            // which the surface carries toward the nip.
            let m = f0.fx.hypot(f0.fy);
            let c = [d.inner_radius_m * f0.fx / m, d.inner_radius_m * f0.fy / m];
            let vc = velocity(c);
            let to_nip = [d.inner_radius_m * n[0] - c[0], d.inner_radius_m * n[1] - c[1]];
            assert!(
                vc[0] * to_nip[0] + vc[1] * to_nip[1] > 0.0,
                "{rotation:?} phi {phi}: zone downstream"
            );
        }
    }
}
