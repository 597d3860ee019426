//! Newmark checks on linear systems: the exact steady-state unbalance response,
//! the observed order of convergence, and energy conservation.

use super::*;
use crate::model::{NodeIndex, Rotor, DOF_X, DOF_Y};
use nalgebra::Complex;

fn rotor(sets: &[&str]) -> Rotor {
    Rotor::from_machine(&crate::machine::bundled(sets).unwrap())
}

const LINEAR_IDLE: [&str; 3] = [
    "bearings.support=linear",
    "gear.model=rigid-disk",
    "die.process_load=none",
];

/// The frequency-domain steady state under harmonic forces Re(F_j e^{iwt})
/// at DOFs j: U solves (K - w^2 M + i w D) U = F (dense, complex).
fn steady_state(
    mats: &crate::model::Matrices,
    d: &BandMatrix,
    w: f64,
    forces: &[(usize, Complex<f64>)],
) -> nalgebra::DVector<Complex<f64>> {
    let n = mats.m.n();
    let (md, kd, dd) = (mats.m.to_dense(), mats.k.to_dense(), d.to_dense());
    let a = nalgebra::DMatrix::from_fn(n, n, |i, j| {
        Complex::new(kd[(i, j)] - w * w * md[(i, j)], w * dd[(i, j)])
    });
    let mut fhat = nalgebra::DVector::from_element(n, Complex::new(0.0, 0.0));
    for &(j, f) in forces {
        fhat[j] = f;
    }
    a.lu().solve(&fhat).expect("a nonsingular dynamic stiffness")
}

/// Unbalance at the gear node, F = m e w^2 (cos wt, sin wt): the exact steady
/// state solves (K - w^2 M + i w D) U = F_hat, x = Re(U e^{iwt}). Starting from
/// the exact steady state, Newmark must stay on it: amplitude within 0.5 % (issue).
#[test]
fn unbalance_response_should_match_the_frequency_domain_steady_state() {
    let r = rotor(&LINEAR_IDLE);
    let mats = r.assemble();
    let rpm = 3000.0; // 50 Hz, half the first critical: the dynamics matter
    let w = rpm * std::f64::consts::PI / 30.0;
    let mut d = mats.c.clone();
    d.axpy(w, &mats.g);
    let n = r.dofs.n();
    let gear = r.disks[0].node;
    let (gx, gy) = (r.dofs.node(gear, DOF_X), r.dofs.node(gear, DOF_Y));
    let fu = 113.0 * 2e-3 * w * w;
    // cos wt = Re(e^{iwt}), sin wt = Re(-i e^{iwt}).
    let u_hat = steady_state(
        &mats,
        &d,
        w,
        &[(gx, Complex::new(fu, 0.0)), (gy, Complex::new(0.0, -fu))],
    );
    let at = |t: f64| -> (Vec<f64>, Vec<f64>) {
        let e = Complex::new(0.0, w * t).exp();
        let u = (0..n).map(|i| (u_hat[i] * e).re).collect();
        let v = (0..n).map(|i| (u_hat[i] * e * Complex::new(0.0, w)).re).collect();
        (u, v)
    };
    let load = |t: f64| {
        let mut f = vec![0.0; n];
        f[gx] = fu * (w * t).cos();
        f[gy] = fu * (w * t).sin();
        f
    };
    let dt = 1e-4;
    let mut nm = Newmark::new(
        &mats.m,
        d,
        &mats.k,
        NoForces,
        NewmarkOptions {
            dt_s: dt,
            ..Default::default()
        },
    )
    .unwrap();
    let (u0, v0) = at(0.0);
    let mut s = nm.initial_state(0.0, u0, v0, &load(0.0)).unwrap();
    let i19 = r.dofs.node(NodeIndex::from_paper(19).unwrap(), DOF_X);
    let exact_amp = u_hat[i19].norm();
    let mut amp: f64 = 0.0;
    let steps = (0.2 / dt) as usize;
    for k in 0..steps {
        nm.step(&mut s, &load((k + 1) as f64 * dt)).unwrap();
        if k > steps - (0.02 / dt) as usize {
            amp = amp.max(s.u[i19].abs());
        }
    }
    let err = (amp / exact_amp - 1.0).abs();
    println!(
        "unbalance at 3000 r/min, node 19 x: Newmark {amp:.6e} m, exact {exact_amp:.6e} m, err {:.4} %",
        100.0 * err
    );
    assert!(err < 0.005, "{err}");
}

/// Two-DOF damped system, free response from an initial displacement: the
/// error at t = 0.05 s against a dt/64 reference must fall by 4 when dt halves
/// (order 2). Observed ratios are reported; accepted between 3.6 and 4.4.
#[test]
fn observed_convergence_order_should_be_two() {
    let mut m = BandMatrix::zeros(2, 1, 1);
    let mut k = BandMatrix::zeros(2, 1, 1);
    let mut c = BandMatrix::zeros(2, 1, 1);
    for (i, j, v) in [(0, 0, 2.0), (1, 1, 1.0)] {
        m.add(i, j, v).unwrap();
    }
    for (i, j, v) in [(0, 0, 3e5), (0, 1, -1e5), (1, 0, -1e5), (1, 1, 1e5)] {
        k.add(i, j, v).unwrap();
    }
    for (i, j, v) in [(0, 0, 8.0), (1, 1, 3.0)] {
        c.add(i, j, v).unwrap();
    }
    let run = |dt: f64| -> f64 {
        let mut nm = Newmark::new(
            &m,
            c.clone(),
            &k,
            NoForces,
            NewmarkOptions {
                dt_s: dt,
                ..Default::default()
            },
        )
        .unwrap();
        let mut s = nm
            .initial_state(0.0, vec![1e-3, -2e-3], vec![0.0, 0.0], &[0.0, 0.0])
            .unwrap();
        let steps = (0.05 / dt).round() as usize;
        for _ in 0..steps {
            nm.step(&mut s, &[0.0, 0.0]).unwrap();
        }
        s.u[1]
    };
    let reference = run(1e-4 / 64.0);
    let e: Vec<f64> = [4e-4, 2e-4, 1e-4]
        .iter()
        .map(|&dt| (run(dt) - reference).abs())
        .collect();
    let (r1, r2) = (e[0] / e[1], e[1] / e[2]);
    println!("errors {e:?}, ratios {r1:.3} {r2:.3}, order {:.3}", r2.log2());
    assert!((3.6..4.4).contains(&r1) && (3.6..4.4).contains(&r2), "{r1} {r2}");
}

/// Undamped, spinning rotor released from a static deflection: the average
/// acceleration scheme conserves 1/2 v'Mv + 1/2 u'Ku exactly for a linear
/// system (the gyroscopic term does no work). Drift below 1e-9 relative.
#[test]
fn energy_should_be_conserved_in_the_undamped_free_case() {
    let r = rotor(&[
        "bearings.support=linear",
        "gear.model=rigid-disk",
        "die.process_load=none",
        "damping.alpha0=0",
        "damping.beta0=0",
        "bearings.1.damping_ns_per_m=0",
        "bearings.2.damping_ns_per_m=0",
    ]);
    let mats = r.assemble();
    let w = 300.0 * std::f64::consts::PI / 30.0;
    let mut d = mats.c.clone();
    d.axpy(w, &mats.g);
    let n = r.dofs.n();
    let mut f = vec![0.0; n];
    f[r.dofs.node(NodeIndex::from_paper(19).unwrap(), DOF_Y)] = -1e4;
    let mut u0 = f.clone();
    mats.k.lu().unwrap().solve_in_place(&mut u0).unwrap();
    let energy = |s: &State| {
        let mut mv = vec![0.0; n];
        let mut ku = vec![0.0; n];
        mats.m.mul_vec(&s.v, &mut mv);
        mats.k.mul_vec(&s.u, &mut ku);
        0.5 * s.v.iter().zip(&mv).map(|(a, b)| a * b).sum::<f64>()
            + 0.5 * s.u.iter().zip(&ku).map(|(a, b)| a * b).sum::<f64>()
    };
    let zero = vec![0.0; n];
    let mut nm = Newmark::new(
        &mats.m,
        d,
        &mats.k,
        NoForces,
        NewmarkOptions {
            dt_s: 1e-4,
            ..Default::default()
        },
    )
    .unwrap();
    let mut s = nm.initial_state(0.0, u0, zero.clone(), &zero).unwrap();
    let e0 = energy(&s);
    let mut worst: f64 = 0.0;
    for _ in 0..2000 {
        nm.step(&mut s, &zero).unwrap();
        worst = worst.max((energy(&s) / e0 - 1.0).abs());
    }
    println!("energy drift over 2000 steps: {worst:.2e}");
    assert!(worst < 1e-9, "{worst}");
}

/// The condensed Newton must give the same answer as a plain linear solve when
/// the "nonlinear" force is a linear spring: a spring k_s on a node, handled by
/// the condensation, against the same spring assembled into K.
#[test]
fn condensed_newton_should_match_an_assembled_linear_spring() {
    struct Spring(usize, f64);
    impl NonlinearForces for Spring {
        fn dofs(&self) -> &[usize] {
            std::slice::from_ref(&self.0)
        }
        fn eval(&self, s: &ForceState, f: &mut [f64], kt: Option<&mut [f64]>, _: Option<&mut [f64]>) {
            f[0] = -self.1 * s.u[self.0];
            if let Some(k) = kt {
                k[0] = self.1;
            }
        }
    }
    let r = rotor(&LINEAR_IDLE);
    let mats = r.assemble();
    let n = r.dofs.n();
    let i19 = r.dofs.node(NodeIndex::from_paper(19).unwrap(), DOF_Y);
    let mut load = vec![0.0; n];
    load[i19] = -1e3;
    let ks = 5e8;
    let mut k2 = mats.k.clone();
    k2.add(i19, i19, ks).unwrap();
    let opts = NewmarkOptions {
        dt_s: 1e-4,
        ..Default::default()
    };
    let zero = vec![0.0; n];
    let mut a = Newmark::new(&mats.m, mats.c.clone(), &mats.k, Spring(i19, ks), opts).unwrap();
    let mut b = Newmark::new(&mats.m, mats.c.clone(), &k2, NoForces, opts).unwrap();
    let mut sa = a.initial_state(0.0, zero.clone(), zero.clone(), &load).unwrap();
    let mut sb = b.initial_state(0.0, zero.clone(), zero.clone(), &load).unwrap();
    for _ in 0..200 {
        a.step(&mut sa, &load).unwrap();
        b.step(&mut sb, &load).unwrap();
    }
    let diff =
        sa.u.iter()
            .zip(&sb.u)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    let scale = sb.u.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(diff < 1e-9 * scale, "{diff} vs {scale}");
    assert!(
        a.stats.max_newton_iterations <= 2,
        "a linear force converges in one Newton step"
    );
}

#[test]
fn small_solver_should_match_nalgebra_on_a_matrix_that_needs_pivoting() {
    let n = 12;
    let mut st = 11u64;
    let mut rnd = || crate::rng::uniform(&mut st) - 0.5;
    let a: Vec<f64> = (0..n * n)
        .map(|k| if k % (n + 1) == 0 { 1e-6 * rnd() } else { rnd() })
        .collect();
    let b: Vec<f64> = (0..n).map(|_| rnd()).collect();
    let (mut a2, mut x) = (a.clone(), b.clone());
    assert!(solve_small(&mut a2, &mut x, n));
    let mut af: [[f64; 12]; 12] = std::array::from_fn(|r| std::array::from_fn(|c| a[r * n + c]));
    let mut xf: [f64; 12] = std::array::from_fn(|i| b[i]);
    assert!(dense::solve_fixed(&mut af, &mut xf));
    let am = nalgebra::DMatrix::from_row_slice(n, n, &a);
    let xr = am.lu().solve(&nalgebra::DVector::from_vec(b)).unwrap();
    for i in 0..n {
        assert!((x[i] - xr[i]).abs() < 1e-9 * xr.amax(), "{i}");
        assert!((xf[i] - xr[i]).abs() < 1e-9 * xr.amax(), "fixed-size solve, {i}");
    }
    // A singular matrix is reported, not divided by.
    let mut zero = [[0.0; 3]; 3];
    assert!(!dense::solve_fixed(&mut zero, &mut [1.0; 3]));
}

/// `gear.model = "unbalance"` through `Rotor::run_time_response`, both
/// integrators, from rest with the default Rayleigh damping: after 1.5 s at
/// 3000 r/min the start's free vibration has decayed, and the 1X at node 19
/// (least squares on cos, sin and a constant over the last 0.2 s, ten
/// revolutions) must be the frequency-domain steady state under
/// `M e w^2 (sin wt, -cos wt)`: amplitude within 0.5 % (the bound of the
/// Newmark check above; Newmark's period error at 50 Hz and dt = 1e-4 s is
/// 8e-5), phase within 0.5 deg. Gravity is off so the constant is zero.
#[test]
fn the_unbalance_gear_model_should_give_the_frequency_domain_unbalance_response() {
    use crate::solve::{Integrator, TimeOptions};
    let r = rotor(&[
        "bearings.support=linear",
        "gear.model=unbalance",
        "die.process_load=none",
        "gravity.acceleration_m_per_s2=0",
    ]);
    let mats = r.assemble();
    let w = 3000.0 * std::f64::consts::PI / 30.0;
    let mut d = mats.c.clone();
    d.axpy(w, &mats.g);
    let gear = NodeIndex::from_paper(6).unwrap();
    let fu = 113.0 * 2e-3 * w * w;
    // sin wt = Re(-i e^{iwt}), -cos wt = Re(-e^{iwt}).
    let forces = [
        (r.dofs.node(gear, DOF_X), Complex::new(0.0, -fu)),
        (r.dofs.node(gear, DOF_Y), Complex::new(-fu, 0.0)),
    ];
    let u_hat = steady_state(&mats, &d, w, &forces);
    let n19 = NodeIndex::from_paper(19).unwrap();
    for integrator in [Integrator::Reference, Integrator::default()] {
        let o = TimeOptions {
            start: Start::Rest,
            probes: vec![n19],
            integrator,
            ..TimeOptions::new(3000.0, 1.5, 1e-4)
        };
        let res = r.run_time_response(&o).unwrap();
        let p = &res.probes[0];
        for (series, dof) in [(&p.x_m, DOF_X), (&p.y_m, DOF_Y)] {
            // x(t) = c cos wt + s sin wt + k = Re(U e^{iwt}) with U = c - i s.
            let m = nalgebra::DMatrix::from_fn(2000, 3, |i, j| {
                let t = res.t_s[res.t_s.len() - 2000 + i];
                [(w * t).cos(), (w * t).sin(), 1.0][j]
            });
            let y = nalgebra::DVector::from_fn(2000, |i, _| series[series.len() - 2000 + i]);
            let c = (m.transpose() * &m).lu().solve(&(m.transpose() * y)).unwrap();
            let got = Complex::new(c[0], -c[1]);
            let exact = u_hat[r.dofs.node(n19, dof)];
            let (amp, phase) = (got.norm() / exact.norm() - 1.0, (got / exact).arg().to_degrees());
            println!(
                "{integrator:?} dof {dof}: amplitude {:.4} %, phase {phase:.4} deg",
                100.0 * amp
            );
            assert!(amp.abs() < 0.005 && phase.abs() < 0.5, "{amp} {phase}");
        }
    }
}
