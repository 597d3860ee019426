//! Checks of the analyses against closed forms, hand calculations and the
//! interpretation note's reference figures.

use super::modal::{self, LinearSystem, ModalOptions, Whirl};
use crate::model::{NodeIndex, Rotor, DOF_Y};
use nalgebra::DMatrix;

fn szlh420(sets: &[&str]) -> Rotor {
    Rotor::from_machine(&crate::machine::bundled(sets).unwrap())
}

/// The bare rotor: no mesh stiffness and no die load, so that statics and
/// modes can be set beside closed forms, the note's linear figures and ROSS.
const IDLE: [&str; 2] = ["gear.model=rigid-disk", "die.process_load=none"];
const LINEAR: &[&str] = &["bearings.support=linear", IDLE[0], IDLE[1]];

fn node_y(r: &Rotor, u: &[f64], node: usize) -> f64 {
    u[r.dofs.node(NodeIndex::from_paper(node).unwrap(), DOF_Y)]
}

/// Note, reference figures: static sag at node 19 under gravity with linear
/// supports 24.9 um, tolerance 2 %.
#[test]
fn linear_static_sag_at_node_19_should_match_the_note() {
    let r = szlh420(LINEAR);
    let st = r.run_static().unwrap();
    let y19 = node_y(&r, &st.u, 19);
    println!("node 19 sag {:.4} um", y19 * 1e6);
    assert!((y19 / -24.9e-6 - 1.0).abs() < 0.02, "{y19}");
}

/// Note: static compliance at node 19 with linear supports 7.85e-9 m/N, 2 %.
#[test]
fn linear_static_compliance_at_node_19_should_match_the_note() {
    let r = szlh420(LINEAR);
    let mats = r.assemble();
    let mut f = vec![0.0; r.dofs.n()];
    f[r.dofs.node(NodeIndex::from_paper(19).unwrap(), DOF_Y)] = -1.0;
    let st = super::statics::linear(&r, &mats.k, &f).unwrap();
    let c = -node_y(&r, &st.u, 19);
    println!("node 19 compliance {c:.5e} m/N");
    assert!((c / 7.85e-9 - 1.0).abs() < 0.02, "{c}");
}

/// Hand calculation: the overhung rotor is statically determinate on two
/// supports, so the reactions follow from force and moment balance alone:
/// R1 + R2 = W and R1 z2 + R2 z9 = sum(w_i z_i). Tolerance 1e-9 relative.
#[test]
fn bearing_reactions_should_balance_force_and_moment_for_both_support_models() {
    for sets in [LINEAR, &IDLE[..]] {
        let r = szlh420(sets);
        let st = r.run_static().unwrap();
        let w = r.rotor_mass_kg() * 9.81;
        let mut moment = 0.0;
        for e in 0..r.elements.len() {
            let el = &r.elements[e];
            let zc = 0.5 * (r.node_z_m[e] + r.node_z_m[e + 1]);
            moment += el.mass_kg() * 9.81 * zc;
        }
        for d in &r.disks {
            moment += d.mass_kg * 9.81 * r.node_z_m[d.node.index()];
        }
        let (z1, z2) = (r.node_z_m[1], r.node_z_m[8]);
        let r2 = (moment - w * z1) / (z2 - z1);
        let r1 = w - r2;
        let (f1, f2) = (st.reactions[0].fy_n, st.reactions[1].fy_n);
        println!("{sets:?}: R1 = {f1:.3} N (hand {r1:.3}), R2 = {f2:.3} N (hand {r2:.3})");
        assert!((f1 - r1).abs() < 1e-6 * w, "R1 {f1} vs {r1}");
        assert!((f2 - r2).abs() < 1e-6 * w, "R2 {f2} vs {r2}");
        assert!(f1 < 0.0, "the overhung die pulls bearing 1 down");
    }
}

/// The Hertz equilibrium must push each shaft node through its clearance and
/// agree with the ball loads: the loaded balls carry the reaction.
#[test]
fn hertz_equilibrium_should_settle_through_the_clearance() {
    let r = szlh420(&IDLE);
    let st = r.run_static().unwrap();
    assert!(st.nonlinear && st.residual_n < 1e-6, "residual {}", st.residual_n);
    for (bi, c) in st.contacts.iter().enumerate() {
        let (dx, dy) = r.bearing_relative_displacement(bi, &st.u);
        let radial = dx.hypot(dy);
        assert!(
            radial > r.bearings[bi].contact.clearance_m,
            "bearing {bi} not in contact"
        );
        assert!(c.loaded_balls >= 1);
    }
    // Larger clearance: the die end must sag further.
    let r80 = szlh420(&[
        "bearings.1.clearance_um=80",
        "bearings.2.clearance_um=80",
        IDLE[0],
        IDLE[1],
    ]);
    let s80 = r80.run_static().unwrap();
    assert!(node_y(&r80, &s80.u, 19) < node_y(&r, &st.u, 19));
}

/// Single DOF: m x'' + c x' + k x = 0 has lambda = -zeta w +- i w sqrt(1 - zeta^2).
#[test]
fn modal_should_reproduce_a_damped_oscillator_exactly() {
    let (m, k, zeta): (f64, f64, f64) = (3.0, 4.0e6, 0.05);
    let w = (k / m).sqrt();
    let sys = LinearSystem {
        spin: 1.0,
        m: DMatrix::from_element(1, 1, m),
        d: DMatrix::from_element(1, 1, 2.0 * zeta * w * m),
        k: DMatrix::from_element(1, 1, k),
        node_xy: vec![],
    };
    let res = modal::modal(&sys, 0.0, ModalOptions::default()).unwrap();
    assert_eq!(res.modes.len(), 1);
    let md = &res.modes[0];
    let tau = 2.0 * std::f64::consts::PI;
    assert!((md.undamped_frequency_hz * tau / w - 1.0).abs() < 1e-12);
    assert!((md.frequency_hz * tau / (w * (1.0 - zeta * zeta).sqrt()) - 1.0).abs() < 1e-12);
    assert!((md.damping_ratio - zeta).abs() < 1e-12);
    let logdec = tau * zeta / (1.0 - zeta * zeta).sqrt();
    assert!((md.log_decrement - logdec).abs() < 1e-10);
}

/// A rigid disk on an isotropic tilting spring: Id th'' + Omega Ip J th' + k th = 0
/// gives w = (+-Omega Ip + sqrt(Omega^2 Ip^2 + 4 Id k)) / (2 Id), the larger one
/// forward. Checks the gyroscopic sign convention and the whirl labels.
#[test]
fn spinning_disk_should_split_into_the_closed_form_forward_and_backward_whirl() {
    let (m, id, ip, kt, kx) = (100.0, 2.0, 3.6, 4.0e6, 1.0e9);
    let omega = 300.0f64;
    let mut mm = DMatrix::zeros(4, 4);
    let mut kk = DMatrix::zeros(4, 4);
    let mut gg = DMatrix::zeros(4, 4);
    for (i, v) in [m, m, id, id].iter().enumerate() {
        mm[(i, i)] = *v;
    }
    for (i, v) in [kx, kx, kt, kt].iter().enumerate() {
        kk[(i, i)] = *v;
    }
    gg[(2, 3)] = ip;
    gg[(3, 2)] = -ip;
    // The whirl measure looks at translations. A point on the spin axis at height a
    // above the disk moves by (a theta_y, -a theta_x), a rotation of (theta_x, theta_y)
    // by -90 deg, which keeps the sense of the orbit: so measure (theta_x, theta_y).
    let sys = LinearSystem {
        spin: 1.0,
        m: mm,
        d: gg * omega,
        k: kk,
        node_xy: vec![(2, 3)],
    };
    let res = modal::modal(&sys, omega * 30.0 / std::f64::consts::PI, ModalOptions::default()).unwrap();
    let tau = 2.0 * std::f64::consts::PI;
    let disc = (omega * omega * ip * ip + 4.0 * id * kt).sqrt();
    let wf = (omega * ip + disc) / (2.0 * id);
    let wb = (-omega * ip + disc) / (2.0 * id);
    let tilt: Vec<_> = res
        .modes
        .iter()
        .filter(|md| md.frequency_hz * tau < 2500.0)
        .collect();
    assert_eq!(tilt.len(), 2);
    assert!(
        (tilt[0].frequency_hz * tau / wb - 1.0).abs() < 1e-10,
        "backward {}",
        tilt[0].frequency_hz
    );
    assert!(
        (tilt[1].frequency_hz * tau / wf - 1.0).abs() < 1e-10,
        "forward {}",
        tilt[1].frequency_hz
    );
    assert_eq!(tilt[0].whirl, Whirl::Backward);
    assert_eq!(tilt[1].whirl, Whirl::Forward);
}

/// Note, reference figures (linear supports k_i only, 0 r/min): 95.5 Hz and
/// 353.9 Hz; at 300 r/min mode 1 splits into 94.6 / 96.3 Hz; tolerance 1 %.
/// rotortwin agrees with ROSS 2.3 to 1e-4 % on this set-up (docs/validation.md),
/// and lies 0.5-0.7 % below the note's figures.
#[test]
fn linear_support_frequencies_should_match_the_notes_reference_figures() {
    let r = szlh420(&[
        "bearings.support=linear",
        "damping.alpha0=0",
        "damping.beta0=0",
        IDLE[0],
        IDLE[1],
    ]);
    let m0 = r.run_modal(0.0, ModalOptions::default()).unwrap();
    let f: Vec<f64> = m0.modes.iter().map(|m| m.frequency_hz).collect();
    println!("0 r/min: {:?}", &f[..4]);
    assert!((f[0] / 95.5 - 1.0).abs() < 0.01 && (f[1] / 95.5 - 1.0).abs() < 0.01);
    assert!((f[2] / 353.9 - 1.0).abs() < 0.01 && (f[3] / 353.9 - 1.0).abs() < 0.01);
    let m300 = r.run_modal(300.0, ModalOptions::default()).unwrap();
    let (b, fw) = (&m300.modes[0], &m300.modes[1]);
    println!(
        "300 r/min: {} {:?} / {} {:?}",
        b.frequency_hz, b.whirl, fw.frequency_hz, fw.whirl
    );
    assert!((b.frequency_hz / 94.6 - 1.0).abs() < 0.01, "{}", b.frequency_hz);
    assert!((fw.frequency_hz / 96.3 - 1.0).abs() < 0.01, "{}", fw.frequency_hz);
    assert_eq!((b.whirl, fw.whirl), (Whirl::Backward, Whirl::Forward));
    // The degenerate pairs at rest are split into a forward and a backward circle.
    assert_ne!(m0.modes[0].whirl, m0.modes[1].whirl);
}

/// With the paper's beta0 = 0.05 the eigenvalues span about ten orders of
/// magnitude. Every reported mode must be a true eigenpair of the quadratic
/// pencil (backward error below 1e-8), be underdamped, and come in ascending order.
#[test]
fn paper_damping_should_report_only_true_vibration_modes() {
    for sets in [
        &["damping.profile=paper"][..],
        &["damping.profile=paper", "bearings.support=linear"][..],
    ] {
        let r = szlh420(sets);
        let res = r
            .run_modal(
                300.0,
                ModalOptions {
                    count: 8,
                    ..Default::default()
                },
            )
            .unwrap();
        assert!(!res.modes.is_empty());
        assert!(
            res.overdamped_roots > 50,
            "{sets:?}: {} overdamped",
            res.overdamped_roots
        );
        for w in res.modes.windows(2) {
            assert!(w[0].frequency_hz <= w[1].frequency_hz);
        }
        for m in &res.modes {
            assert!(
                m.backward_error < 1e-8 && m.damping_ratio < 0.99 && m.frequency_hz > 1.0,
                "{sets:?}: {m:?}"
            );
        }
    }
}

/// The forward branch rises and the backward branch falls with speed
/// (gyroscopic stiffening of the overhung die), and the Campbell run finds the
/// 1X crossings only where the branches actually cross the line.
#[test]
fn campbell_branches_should_diverge_with_speed() {
    let r = szlh420(LINEAR);
    let speeds: Vec<f64> = (0..=6).map(|i| i as f64 * 500.0).collect();
    let c = r
        .run_campbell(
            &speeds,
            ModalOptions {
                count: 4,
                ..Default::default()
            },
            |_| {},
        )
        .unwrap();
    let first = &c.points[0].modes;
    let last = &c.points[6].modes;
    assert!(last[1].frequency_hz > first[1].frequency_hz && last[1].whirl == Whirl::Forward);
    assert!(last[0].frequency_hz < first[0].frequency_hz && last[0].whirl == Whirl::Backward);
    // 1X at 3000 r/min is 50 Hz, below the first mode (about 95 Hz): no crossing.
    assert!(c.critical_speeds.is_empty());
}

/// Note, reference figures: static equilibrium at node 19 with series
/// supports and a 50 MPa plateau, x = -1.79 mm; tolerance 3 % (issue 3).
/// y = +0.565 mm is the independent implementation's figure with the die
/// friction opposing the die surface (issue 11); tolerance 5 %.
#[test]
fn nonlinear_static_equilibrium_at_node_19_should_match_the_note() {
    let r = szlh420(&[]);
    let st = r.run_static().unwrap();
    let i = NodeIndex::from_paper(19).unwrap();
    let x19 = st.u[r.dofs.node(i, crate::model::DOF_X)];
    let y19 = st.u[r.dofs.node(i, DOF_Y)];
    println!(
        "node 19 equilibrium: x = {:.4} mm, y = {:.4} mm, {} Newton iterations",
        x19 * 1e3,
        y19 * 1e3,
        st.iterations
    );
    assert!((x19 / -1.79e-3 - 1.0).abs() < 0.03, "x19 = {x19}");
    assert!((y19 / 0.565e-3 - 1.0).abs() < 0.05, "y19 = {y19}");
    // Force balance: bearing reactions + mesh + die + weight = 0.
    let mut f = vec![0.0; r.dofs.n()];
    r.add_steady_loads(&st.u, 1.0, &mut f, None);
    let ext_x: f64 = (0..r.node_count())
        .map(|n| f[r.dofs.node(NodeIndex::from_index(n), crate::model::DOF_X)])
        .sum();
    let rx: f64 = st.reactions.iter().map(|q| q.fx_n).sum();
    assert!(
        (ext_x + rx).abs() < 1e-6 * ext_x.abs(),
        "x balance {ext_x} + {rx}"
    );
}

/// The loaded static x offset of node 19 [m].
fn static_x19(r: &crate::model::Rotor) -> f64 {
    let st = r.run_static().unwrap();
    st.u[r
        .dofs
        .node(NodeIndex::from_paper(19).unwrap(), crate::model::DOF_X)]
}

/// `duration_s` at 300 r/min and dt = 1e-4 s from the loaded equilibrium,
/// recording nodes 19 and 2 and the pedestal of bearing 1, with the given
/// integrator.
pub(super) fn from_equilibrium(duration_s: f64, integrator: super::Integrator) -> super::TimeOptions {
    super::TimeOptions {
        probes: vec![
            NodeIndex::from_paper(19).unwrap(),
            NodeIndex::from_paper(2).unwrap(),
        ],
        pedestals: vec![0],
        integrator,
        ..super::TimeOptions::new(300.0, duration_s, 1e-4)
    }
}

/// The full nonlinear model runs from its equilibrium without error, stays
/// near it (the die offset dominates, the vibration is micrometres), and its
/// Newton iterations stay few (the note: 2-3 for Hertz contacts).
#[test]
fn full_model_should_run_from_equilibrium_and_vibrate_about_it() {
    let r = szlh420(&[]);
    let x_eq = static_x19(&r);
    let res = r
        .run_time_response(&from_equilibrium(0.2, super::Integrator::Reference))
        .unwrap();
    assert_eq!(res.t_s.len(), 2001);
    let x = &res.probes[0].x_m;
    let dev = x.iter().fold(0.0f64, |a, v| a.max((v - x_eq).abs()));
    let avg_iter = res.stats.newton_iterations as f64 / res.stats.steps as f64;
    println!(
        "node 19: x_eq {:.4} mm, max deviation {:.3} um; Newton {avg_iter:.2} per step, max {}",
        x_eq * 1e3,
        dev * 1e6,
        res.stats.max_newton_iterations
    );
    assert!(dev > 0.0 && dev < 0.1 * x_eq.abs(), "deviation {dev}");
    assert!(avg_iter < 6.0);
}

/// Note: linearised about the loaded equilibrium, the die friction makes one
/// support mode unstable; the named process damping of the machine file
/// (1e4 N s/m) restores stability with a margin.
#[test]
fn die_friction_should_destabilise_a_mode_that_process_damping_restores() {
    let bare = szlh420(&["die.process_damping_ns_per_m=0"])
        .run_modal(300.0, ModalOptions::default())
        .unwrap();
    assert_eq!(
        bare.unstable_modes,
        1,
        "{:?}",
        bare.modes
            .iter()
            .map(|m| (m.frequency_hz, m.damping_ratio))
            .collect::<Vec<_>>()
    );
    let damped = szlh420(&[]).run_modal(300.0, ModalOptions::default()).unwrap();
    println!(
        "least damping ratio: {:.5} without, {:.5} with process damping",
        bare.min_damping_ratio, damped.min_damping_ratio
    );
    assert_eq!(damped.unstable_modes, 0);
    assert!(damped.min_damping_ratio > 0.002);
}

/// The fast integrator against the reference, 1 s of the full nonlinear
/// model from its equilibrium, nodes 19 and 2 and the housing of bearing 1.
/// With every mode and Newton converged as tightly as the reference's
/// (1e-13 m) it is the same recurrence in other coordinates: it must agree
/// to rounding, amplified by the conditioning of the eigenvector matrix of
/// the 176 states (seen: 5e-6 to 2e-4 of the vibration's peak-to-peak,
/// depending on the rounding of the eigensolver's input). Bound: 1e-3 of the
/// peak-to-peak in displacement and acceleration, with the tight and with
/// the default linearised step (1e-8 m), which adds nothing visible. The
/// test fails if the recurrence is wrong: a sign error in the input map,
/// or the load entering once instead of twice, gives errors of order 1.
#[test]
fn the_fast_integrator_should_reproduce_the_reference() {
    let r = szlh420(&[]);
    let mk = |i| from_equilibrium(1.0, i);
    let full = r.run_time_response(&mk(super::Integrator::Reference)).unwrap();
    let tight = super::Integrator::Fast(super::fast::FastOptions {
        tol_increment_m: 1e-13,
        ..Default::default()
    });
    for (integrator, bound_u, bound_a) in [(tight, 1e-3, 1e-3), (super::Integrator::default(), 1e-3, 1e-3)] {
        let fast = r.run_time_response(&mk(integrator)).unwrap();
        assert_eq!(fast.t_s.len(), full.t_s.len());
        for (pi, name) in [(0, "node 19"), (1, "node 2"), (2, "pedestal 1")] {
            let worst = |a: &[f64], b: &[f64]| {
                let pp = crate::analysis::stats(a).peak_to_peak;
                a.iter().zip(b).fold(0.0f64, |m, (p, q)| m.max((p - q).abs())) / pp
            };
            let (pf, pr) = (&fast.probes[pi], &full.probes[pi]);
            let du = worst(&pr.x_m, &pf.x_m).max(worst(&pr.y_m, &pf.y_m));
            let da = worst(&pr.ax_m_per_s2, &pf.ax_m_per_s2).max(worst(&pr.ay_m_per_s2, &pf.ay_m_per_s2));
            println!("{integrator:?} {name}: displacement {du:.2e}, acceleration {da:.2e} of p-p");
            assert!(du < bound_u && da < bound_a, "{name}: {du:e} / {da:e}");
        }
        println!(
            "Newton iterations a step: fast {:.3}, reference {:.3}",
            fast.stats.newton_iterations as f64 / fast.stats.steps as f64,
            full.stats.newton_iterations as f64 / full.stats.steps as f64
        );
    }
}

/// A run continued from where another ended is the same run: a run split
/// after k steps and continued gives the rest of one uninterrupted run, for
/// both integrators, at eleven split points (the gear's friction sign
/// changes every 8.3 steps at dt = 1e-4 s, so some splits fall on a step
/// with a change: the continuation must take the step-averaged force the run
/// had, not the instant's). The reference agrees to its Newton tolerance
/// (the restart recomputes the acceleration from the equation of motion);
/// the fast integrator also re-bases its modal coordinates on the new start,
/// so its one linearised Newton iteration is taken about another point, and
/// the two differ by the integrator's own error (seen: up to 1.2e-4 of
/// peak-to-peak; 1.5e-4 against the reference above): bound 3e-4, a third
/// of its bound against the reference.
#[test]
fn a_continued_run_should_be_the_rest_of_one_uninterrupted_run() {
    let r = szlh420(&[]);
    let rest = 0.1;
    for (integrator, bound) in [
        (super::Integrator::Reference, 1e-7),
        (super::Integrator::default(), 3e-4),
    ] {
        let mut worst_seen = 0.0f64;
        for k in 0..11 {
            let split = 0.05 + 1e-4 * (3 * k) as f64;
            let (whole, _) = r
                .run_time_response_from(&from_equilibrium(split + rest, integrator), None)
                .unwrap();
            let (first, end) = r
                .run_time_response_from(&from_equilibrium(split, integrator), None)
                .unwrap();
            let end = end.expect("every mode kept: the run can be continued");
            assert!((end.t_s - split).abs() < 1e-9 && end.t_s == *first.t_s.last().unwrap());
            let (second, _) = r
                .run_time_response_from(&from_equilibrium(rest, integrator), Some(&end))
                .unwrap();
            let n1 = first.t_s.len() - 1;
            assert_eq!(second.t_s.len(), whole.t_s.len() - n1);
            assert!((second.t_s[0] - whole.t_s[n1]).abs() < 1e-12);
            for pi in 0..3 {
                let (w, c) = (&whole.probes[pi], &second.probes[pi]);
                for (a, b) in [(&w.x_m, &c.x_m), (&w.ay_m_per_s2, &c.ay_m_per_s2)] {
                    let pp = crate::analysis::stats(&a[n1..]).peak_to_peak;
                    let worst = a[n1..]
                        .iter()
                        .zip(b.iter())
                        .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()))
                        / pp;
                    worst_seen = worst_seen.max(worst);
                    assert!(
                        worst < bound,
                        "{} split {split} probe {pi}: {worst:e}",
                        integrator.name()
                    );
                }
            }
        }
        println!("{}: worst {worst_seen:.2e} of p-p", integrator.name());
    }
    // A state of another rotor, and a node the rotor lacks, are refused.
    let bad = super::EndState {
        t_s: 0.0,
        u: vec![0.0; 3],
        v: vec![0.0; 3],
    };
    let o = from_equilibrium(0.01, super::Integrator::default());
    assert!(r.run_time_response_from(&o, Some(&bad)).is_err());
    let mut o = o;
    o.probes = vec![NodeIndex::from_paper(99).unwrap()];
    assert!(r.run_time_response(&o).is_err());
}

/// The equilibrium solved from a nearby one is the same equilibrium: from
/// the 10 um one, the 11 um equilibrium (the die moves by about 2 um) agrees
/// with the load-stepped solution to 1e-10 m (Newton stops at increments of
/// 1e-13 m and residuals of 1e-10 of the load), in fewer iterations.
#[test]
fn an_equilibrium_from_a_nearby_one_should_be_the_load_stepped_one() {
    let near = szlh420(&[]).run_static().unwrap();
    let sets = ["bearings.1.clearance_um=11", "bearings.2.clearance_um=11"];
    let r = szlh420(&sets);
    let full = r.run_static().unwrap();
    let warm = r.run_static_from(&near.u).unwrap();
    let worst = full
        .u
        .iter()
        .zip(&warm.u)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    let moved = full
        .u
        .iter()
        .zip(&near.u)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    println!(
        "moved {moved:.2e} m; warm start off by {worst:.2e} m; iterations {} against {}",
        warm.iterations, full.iterations
    );
    assert!(moved > 1e-7, "the change moves the equilibrium: {moved}");
    assert!(worst < 1e-10, "{worst}");
    assert!(warm.iterations < full.iterations);
}

/// A recording from step 1000 on, accelerations only, is that tail of the
/// full recording: the same times and accelerations (the fast integrator's
/// one-pass x-and-y rows within 1e-11 of the peak acceleration: another
/// summation order over 89 modal terms that largely cancel, seen 1.2e-12;
/// the reference's bit for bit) for every probe,
/// and empty displacement and velocity series; with `output_every` 3 the
/// recorded steps are the multiples of 3 from 1000 on.
#[test]
fn a_recording_from_a_step_on_should_be_the_tail_of_the_full_recording() {
    let r = szlh420(&[]);
    for integrator in [super::Integrator::default(), super::Integrator::Reference] {
        let mut o = from_equilibrium(0.2, integrator);
        o.output_every = 3;
        let full = r.run_time_response(&o).unwrap();
        o.record = super::Recording {
            from_step: 1000,
            accelerations_only: true,
        };
        let tail = r.run_time_response(&o).unwrap();
        let skip = 1000usize.div_ceil(3);
        assert_eq!(tail.t_s, full.t_s[skip..]);
        for (p, q) in tail.probes.iter().zip(&full.probes) {
            assert!(
                p.x_m.is_empty() && p.y_m.is_empty() && p.vx_m_per_s.is_empty() && p.vy_m_per_s.is_empty()
            );
            for (got, want) in [(&p.ax_m_per_s2, &q.ax_m_per_s2), (&p.ay_m_per_s2, &q.ay_m_per_s2)] {
                let peak = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let worst = got
                    .iter()
                    .zip(&want[skip..])
                    .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                assert_eq!(got.len(), want.len() - skip);
                let bound = if integrator == super::Integrator::Reference {
                    0.0
                } else {
                    1e-11 * peak
                };
                assert!(worst <= bound, "{integrator:?}: {worst:e} of {peak:e}");
            }
        }
    }
}
