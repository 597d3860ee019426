//! Closed-form checks of the element and the assembly.

use super::test_support::uniform_beam;
use super::*;
use nalgebra::{DMatrix, DVector};

/// Keeps the rows and columns `keep` of a square matrix.
fn reduce(a: &DMatrix<f64>, keep: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(keep.len(), keep.len(), |i, j| a[(keep[i], keep[j])])
}

/// Sorted eigenvalues of K phi = w^2 M phi (M SPD), by Cholesky reduction.
fn generalized_eigenvalues(k: &DMatrix<f64>, m: &DMatrix<f64>) -> Vec<f64> {
    let l = m.clone().cholesky().expect("M is SPD").l();
    let linv = l.clone().try_inverse().expect("L invertible");
    let a = &linv * k * linv.transpose();
    let a = (&a + a.transpose()) * 0.5;
    let mut ev: Vec<f64> = a.symmetric_eigen().eigenvalues.iter().copied().collect();
    ev.sort_by(|x, y| x.partial_cmp(y).unwrap());
    ev
}

/// Timoshenko cantilever under a tip load: delta = P L^3 / (3 E I) + P L / (kappa G A).
/// The interdependent-interpolation element is exact for this load case, so the
/// tolerance is round-off (1e-9), whatever the number of elements.
#[test]
fn cantilever_tip_deflection_with_shear_should_be_exact() {
    for (n, od, id) in [(1, 0.2, 0.08), (4, 0.2, 0.08), (7, 0.58, 0.42)] {
        let length = 0.6;
        let r = uniform_beam(n, length, od, id, true, true);
        let mats = r.assemble();
        let k = mats.k.to_dense();
        let keep: Vec<usize> = (4..r.dofs.n()).collect(); // node 1 clamped
        let kr = reduce(&k, &keep);
        let p = -1000.0;
        let tip_y = r.dofs.node(NodeIndex::from_index(n), DOF_Y) - 4;
        let mut f = DVector::zeros(keep.len());
        f[tip_y] = p;
        let u = kr.lu().solve(&f).unwrap();
        let e = &r.elements[0];
        let exact = p * length.powi(3) / (3.0 * e.youngs_modulus_pa * e.second_moment_m4())
            + p * length / (e.shear_coefficient * e.shear_modulus_pa * e.area_m2());
        println!(
            "cantilever n = {n}: tip {:.6e} m, exact {exact:.6e} m, rel err {:.1e}",
            u[tip_y],
            (u[tip_y] / exact - 1.0).abs()
        );
        assert!(
            (u[tip_y] / exact - 1.0).abs() < 1e-9,
            "n = {n}: {} vs {exact}",
            u[tip_y]
        );
        // Shear must matter for the stubby die section, or the test proves nothing.
        let bending_only = p * length.powi(3) / (3.0 * e.youngs_modulus_pa * e.second_moment_m4());
        assert!((exact / bending_only - 1.0).abs() > 1e-3);
    }
}

/// Simply supported Euler-Bernoulli beam: w_n = (n pi / L)^2 sqrt(E I / (rho A)).
/// 10 consistent-mass elements converge from above with O(h^4) error; the
/// issue's tolerance is 0.5 %, and the third mode's error here is about 0.05 %.
#[test]
fn simply_supported_beam_should_give_the_first_three_euler_bernoulli_frequencies() {
    let (length, od) = (2.0, 0.05);
    let r = uniform_beam(10, length, od, 0.0, false, false);
    let mats = r.assemble();
    let (k, m) = (mats.k.to_dense(), mats.m.to_dense());
    // Pin x and y at both ends.
    let pinned = [
        r.dofs.node(NodeIndex::from_index(0), DOF_X),
        r.dofs.node(NodeIndex::from_index(0), DOF_Y),
        r.dofs.node(NodeIndex::from_index(10), DOF_X),
        r.dofs.node(NodeIndex::from_index(10), DOF_Y),
    ];
    let keep: Vec<usize> = (0..r.dofs.n()).filter(|i| !pinned.contains(i)).collect();
    let ev = generalized_eigenvalues(&reduce(&k, &keep), &reduce(&m, &keep));
    let e = &r.elements[0];
    let c = (e.youngs_modulus_pa * e.second_moment_m4() / (e.density_kg_per_m3 * e.area_m2())).sqrt();
    for mode in 1..=3 {
        let exact = (mode as f64 * std::f64::consts::PI / length).powi(2) * c;
        // Each frequency appears twice (x-z and y-z planes).
        for plane in 0..2 {
            let w = ev[2 * (mode - 1) + plane].sqrt();
            let err = (w / exact - 1.0).abs();
            println!(
                "simply supported mode {mode} plane {plane}: {w:.4} rad/s, exact {exact:.4}, err {:.4} %",
                100.0 * err
            );
            assert!(err < 0.005, "mode {mode}: {w} vs {exact} ({:.3} %)", 100.0 * err);
        }
    }
}

/// A free-free beam has exactly four rigid-body modes: a translation and a
/// rotation in each bending plane.
#[test]
fn free_free_beam_should_have_exactly_four_rigid_body_modes() {
    let r = uniform_beam(12, 0.8, 0.2, 0.08, true, true);
    let mats = r.assemble();
    let ev = generalized_eigenvalues(&mats.k.to_dense(), &mats.m.to_dense());
    let first_flexible = ev[4];
    assert!(first_flexible > 1e3, "first flexible w^2 = {first_flexible}");
    let zero = ev.iter().filter(|v| v.abs() < 1e-8 * first_flexible).count();
    assert_eq!(zero, 4, "eigenvalues: {:?}", &ev[..6]);
}

fn szlh420() -> Rotor {
    Rotor::from_machine(&crate::machine::bundled(&[]).expect("bundled machine file is valid"))
}

#[test]
fn assembled_matrices_should_be_symmetric_semidefinite_and_gyroscopic_skew() {
    let r = szlh420();
    let mats = r.assemble();
    let (m, k, c, g) = (
        mats.m.to_dense(),
        mats.k.to_dense(),
        mats.c.to_dense(),
        mats.g.to_dense(),
    );
    for (name, a) in [("M", &m), ("K", &k), ("C", &c)] {
        let asym = (a - a.transpose()).amax() / a.amax();
        assert!(asym < 1e-14, "{name} asymmetry {asym}");
    }
    assert!((&g + g.transpose()).amax() <= 1e-14 * g.amax(), "G is not skew");
    let em = m.clone().symmetric_eigen().eigenvalues;
    assert!(em.min() > 0.0, "M must be positive definite");
    // Rotor-only K (no supports) is singular with 4 rigid-body modes but never negative.
    let (_, kr, _) = r.rotor_matrices();
    let kr = kr.to_dense();
    let ek = kr.symmetric_eigen().eigenvalues;
    assert!(
        ek.min() > -1e-9 * ek.max(),
        "K must be positive semi-definite, min {}",
        ek.min()
    );
    // The hertz-pedestal model grounds only the pedestals: K is singular until the contacts act.
    assert_eq!(r.dofs.n(), 88);
    assert_eq!(r.half_bandwidth(), 9);
}

#[test]
fn bundled_rotor_should_have_the_notes_mass_and_node_positions() {
    // Note: shaft 414 kg, of which ring-die elements 11-20 are 329 kg; with the
    // 113 kg gear the weight is 5174 N. Node positions 2: 45 mm, 6: 225 mm,
    // 9: 380 mm, 19: 699 mm.
    let r = szlh420();
    let shaft: f64 = r.elements.iter().map(|e| e.mass_kg()).sum();
    let die: f64 = r.elements[10..].iter().map(|e| e.mass_kg()).sum();
    assert!((shaft - 414.0).abs() < 1.0, "shaft {shaft}");
    assert!((die - 329.0).abs() < 1.0, "die {die}");
    assert!((r.rotor_mass_kg() * 9.81 - 5174.0).abs() < 5.0);
    for (node, z) in [(2, 0.045), (6, 0.225), (9, 0.380), (19, 0.699)] {
        let i = NodeIndex::from_paper(node).unwrap().index();
        assert!((r.node_z_m[i] - z).abs() < 1e-12, "node {node}");
    }
    // The gravity load vector carries exactly the rotor weight plus the pedestals'.
    let f = r.gravity_load();
    let fy: f64 = (0..r.node_count())
        .map(|i| f[r.dofs.node(NodeIndex::from_index(i), DOF_Y)])
        .sum();
    assert!((fy + r.rotor_mass_kg() * 9.81).abs() < 1e-9 * fy.abs());
}

#[test]
fn node_index_should_convert_the_papers_numbers() {
    assert_eq!(NodeIndex::from_paper(0), None);
    assert_eq!(NodeIndex::from_paper(19).unwrap().index(), 18);
    assert_eq!(NodeIndex::from_paper(19).unwrap().paper(), 19);
}
