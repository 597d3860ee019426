//! The rotation sense (`rotation = "ccw" | "cw"`): every direction-dependent
//! term follows it. The check is a symmetry, which needs no reference values:
//! a cw machine mirrored about the y-z plane (x -> -x, roller and pinion angles
//! theta -> 180 deg - theta, gravity along -y unchanged) is the ccw machine.
//! Under that mirror a state (x, y, theta_x, theta_y) maps to
//! (-x, y, theta_x, -theta_y) (slopes dx/dz = theta_y, dy/dz = -theta_x), and
//! pedestals (x, y) to (-x, y). Tolerance 1e-9 relative: both are solved by the
//! same Newton and eigen iterations to near machine precision, so anything
//! larger is a term that does not follow the sense.

use super::modal::{ModalOptions, Whirl};
use super::TimeOptions;
use crate::machine::Rotation;
use crate::model::{NodeIndex, Rotor, DOF_TY, DOF_X};

fn machine(sets: &[&str]) -> Rotor {
    Rotor::from_machine(&crate::machine::bundled(sets).unwrap())
}

/// The bundled (ccw) machine and its mirror image, a cw machine.
fn pair(extra: &[&str]) -> (Rotor, Rotor) {
    let ccw = machine(extra);
    let mut sets = vec![
        "rotation=cw",
        "die.roller_angles_deg=[0.0]",
        "gear.pinion_angle_deg=160.0",
    ];
    sets.extend_from_slice(extra);
    let cw = machine(&sets);
    assert_eq!((ccw.rotation(), cw.rotation()), (Rotation::Ccw, Rotation::Cw));
    (ccw, cw)
}

/// +1 or -1: the sign a mirror puts on each DOF of the rotor.
fn mirror_signs(r: &Rotor) -> Vec<f64> {
    let mut s = vec![1.0; r.dofs.n()];
    for n in 0..r.node_count() {
        let node = NodeIndex::from_index(n);
        s[r.dofs.node(node, DOF_X)] = -1.0;
        s[r.dofs.node(node, DOF_TY)] = -1.0;
    }
    for b in 0..r.bearings.len() {
        if let Some(px) = r.dofs.pedestal(b, 0) {
            s[px] = -1.0;
        }
    }
    s
}

fn assert_mirrored(a: &[f64], b: &[f64], signs: &[f64], what: &str) {
    assert_mirrored_to(a, b, signs, what, 1e-9);
}

fn assert_mirrored_to(a: &[f64], b: &[f64], signs: &[f64], what: &str, tol: f64) {
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = a
        .iter()
        .zip(b)
        .zip(signs)
        .fold(0.0f64, |m, ((p, q), s)| m.max((p - s * q).abs()));
    println!("{what}: worst mirror difference {:.2e} of {scale:.3e}", worst);
    assert!(worst <= tol * scale, "{what}: {worst} of {scale}");
}

#[test]
fn mirrored_cw_machine_should_have_the_ccw_statics_with_x_negated() {
    let (ccw, cw) = pair(&[]);
    let (a, b) = (ccw.run_static().unwrap(), cw.run_static().unwrap());
    assert_mirrored(&a.u, &b.u, &mirror_signs(&ccw), "statics");
    let i19 = ccw.dofs.node(NodeIndex::from_paper(19).unwrap(), DOF_X);
    assert!(a.u[i19] < 0.0 && b.u[i19] > 0.0);
}

#[test]
fn mirrored_cw_machine_should_have_the_same_modes_and_whirl_labels() {
    for sets in [&[][..], &["die.process_damping_ns_per_m=0"][..]] {
        let (ccw, cw) = pair(sets);
        let opts = ModalOptions::default();
        let (a, b) = (
            ccw.run_modal(300.0, opts).unwrap(),
            cw.run_modal(300.0, opts).unwrap(),
        );
        assert_eq!(a.modes.len(), b.modes.len());
        for (p, q) in a.modes.iter().zip(&b.modes) {
            let df = (p.frequency_hz - q.frequency_hz).abs() / p.frequency_hz;
            let dz = (p.damping_ratio - q.damping_ratio).abs() / p.damping_ratio.abs().max(1e-3);
            assert!(df < 1e-9 && dz < 1e-9, "{sets:?}: {p:?} vs {q:?}");
            assert_eq!(p.whirl, q.whirl, "{sets:?} at {} Hz", p.frequency_hz);
        }
    }
}

/// The time response adds what statics and modes leave out: the unbalance,
/// the turning cages, the tooth friction's sliding sense and the die's
/// moving nip. 0.05 s (500 steps) from the equilibrium. Displacements to
/// 1e-9; accelerations to 1e-6 of their vibration: Newmark's acceleration is
/// `4 (u - u_pred) / dt^2`, which multiplies the displacements' rounding
/// (1e-15 of 1.8 mm) and the Newton tolerance by 4e8 (seen: 1e-7).
#[test]
fn mirrored_cw_machine_should_have_the_mirrored_time_response() {
    let (ccw, cw) = pair(&[]);
    let o = TimeOptions {
        probes: vec![
            NodeIndex::from_paper(19).unwrap(),
            NodeIndex::from_paper(6).unwrap(),
        ],
        pedestals: vec![0, 1],
        ..super::tests::from_equilibrium(0.05, super::Integrator::Reference)
    };
    let (a, b) = (
        ccw.run_time_response(&o).unwrap(),
        cw.run_time_response(&o).unwrap(),
    );
    for (p, q) in a.probes.iter().zip(&b.probes) {
        let what = format!("node {} pedestal {:?}", p.node, p.pedestal);
        // The vibration about the offset, so the tolerance is on what moves.
        let vib = |x: &[f64]| x.iter().map(|v| v - x[0]).collect::<Vec<_>>();
        let n = p.x_m.len();
        assert_mirrored(&p.x_m, &q.x_m, &vec![-1.0; n], &format!("{what} x"));
        assert_mirrored(&p.y_m, &q.y_m, &vec![1.0; n], &format!("{what} y"));
        let (ax, bx) = (vib(&p.ax_m_per_s2), vib(&q.ax_m_per_s2));
        assert_mirrored_to(&ax, &bx, &vec![-1.0; n], &format!("{what} ax"), 1e-6);
        let (ay, by) = (vib(&p.ay_m_per_s2), vib(&q.ay_m_per_s2));
        assert_mirrored_to(&ay, &by, &vec![1.0; n], &format!("{what} ay"), 1e-6);
    }
}

/// Gyroscopic stiffening: on the bare rotor (linear supports, no mesh, no
/// die) the first forward mode rises with speed and its backward partner
/// falls, whichever the sense, and the labels follow the sense.
#[test]
fn forward_whirl_frequency_should_rise_with_speed_for_both_senses() {
    for sense in ["rotation=ccw", "rotation=cw"] {
        let r = machine(&[
            "bearings.support=linear",
            "gear.model=rigid-disk",
            "die.process_load=none",
            sense,
        ]);
        let opts = ModalOptions {
            count: 4,
            ..Default::default()
        };
        let first = |m: &super::modal::ModalResult, w: Whirl| {
            m.modes
                .iter()
                .find(|x| x.whirl == w)
                .map(|x| x.frequency_hz)
                .unwrap()
        };
        let (slow, fast) = (
            r.run_modal(100.0, opts).unwrap(),
            r.run_modal(3000.0, opts).unwrap(),
        );
        let (f0, f1) = (first(&slow, Whirl::Forward), first(&fast, Whirl::Forward));
        let (b0, b1) = (first(&slow, Whirl::Backward), first(&fast, Whirl::Backward));
        println!("{sense}: forward {f0:.3} -> {f1:.3} Hz, backward {b0:.3} -> {b1:.3} Hz");
        assert!(f1 > f0 + 1.0 && b1 < b0 - 1.0, "{sense}");
    }
}

/// The die-friction mode the issue describes, on the bundled machine without
/// process damping: forward, 103-108 Hz, unstable with -0.0015 < zeta < -0.0005.
#[test]
fn die_friction_mode_should_be_forward_near_105_hz_for_both_senses() {
    for sense in ["rotation=ccw", "rotation=cw"] {
        let r = machine(&["die.process_damping_ns_per_m=0", sense]);
        let m = r.run_modal(300.0, ModalOptions::default()).unwrap();
        let unstable: Vec<_> = m.modes.iter().filter(|x| x.damping_ratio < 0.0).collect();
        assert_eq!(unstable.len(), 1, "{sense}");
        let u = unstable[0];
        println!(
            "{sense}: {:.3} Hz {:?} zeta {:.5}",
            u.frequency_hz, u.whirl, u.damping_ratio
        );
        assert_eq!(u.whirl, Whirl::Forward);
        assert!((103.0..108.0).contains(&u.frequency_hz));
        assert!((-0.0015..-0.0005).contains(&u.damping_ratio));
    }
}
