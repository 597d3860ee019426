//! The linear element kinds behind one trait, in the manner of ROSS's
//! `Element` classes: each kind owns its local M, K, C and G and says on which
//! global DOFs they act; [`Rotor::assemble`](super::Rotor::assemble) only walks
//! the list of [`LinearPart`]s.
//!
//! The nonlinear kinds (Hertz contact, gear mesh, die extrusion) have their
//! own trait, [`NonlinearElement`](super::forces::NonlinearElement).

use super::{BandMatrix, Bearing, Die, Disk, DofMap, NodeIndex, ShaftElement, DOF_X, DOF_Y};
use nalgebra::SMatrix;

/// A linear element with `N` DOFs: its local matrices and where they go.
///
/// A matrix the element does not have is `None` (nothing is added, not even
/// zeros); that is what the provided methods return. `index` is the element's position among the elements of its kind
/// (a shaft element's left node, a bearing's number minus one).
pub trait LinearElement<const N: usize> {
    /// Global DOF of each row and column of the local matrices.
    fn dofs(&self, map: &DofMap, index: usize) -> [usize; N];
    /// Mass matrix.
    fn m(&self, _map: &DofMap, _index: usize) -> Option<SMatrix<f64, N, N>> {
        None
    }
    /// Stiffness matrix.
    fn k(&self, _map: &DofMap, _index: usize) -> Option<SMatrix<f64, N, N>> {
        None
    }
    /// Damping matrix (besides the rotor's Rayleigh damping).
    fn c(&self, _map: &DofMap, _index: usize) -> Option<SMatrix<f64, N, N>> {
        None
    }
    /// Gyroscopic matrix per unit spin speed.
    fn g(&self, _map: &DofMap, _index: usize) -> Option<SMatrix<f64, N, N>> {
        None
    }
}

/// The four global band matrices an element adds into.
pub struct Targets<'a> {
    pub m: &'a mut BandMatrix,
    pub k: &'a mut BandMatrix,
    pub c: &'a mut BandMatrix,
    pub g: &'a mut BandMatrix,
}

/// Adds the element's matrices into their targets, one block each. An
/// element's DOFs are distinct, so each entry of a global matrix gets one
/// contribution per element, in element order.
fn add_element<const N: usize>(el: &impl LinearElement<N>, map: &DofMap, index: usize, t: &mut Targets) {
    let d = el.dofs(map, index);
    let add = |target: &mut BandMatrix, a: Option<SMatrix<f64, N, N>>| {
        if let Some(a) = a {
            target.add_block(&d, &a).expect("element within band");
        }
    };
    add(t.m, el.m(map, index));
    add(t.k, el.k(map, index));
    add(t.c, el.c(map, index));
    add(t.g, el.g(map, index));
}

/// One linear element of the rotor, by kind.
#[derive(Debug, Clone, Copy)]
pub enum LinearPart<'a> {
    /// Shaft element `index` (between nodes `index` and `index + 1`).
    Shaft(usize, &'a ShaftElement),
    Disk(&'a Disk),
    /// The linear support of bearing `index`: pedestal mass and
    /// pedestal-to-ground spring and damper, or node-to-ground ones.
    Support(usize, &'a Bearing),
    /// The process damper at the die node.
    DieDamper(&'a Die),
}

impl LinearPart<'_> {
    /// True for the rotor's own elements (shaft and disks), which carry its
    /// Rayleigh damping; false for supports and dampers.
    pub fn is_rotor(&self) -> bool {
        matches!(self, LinearPart::Shaft(..) | LinearPart::Disk(_))
    }

    /// Adds the element's matrices into `t`.
    pub fn add_to(&self, map: &DofMap, t: &mut Targets) {
        match *self {
            LinearPart::Shaft(i, el) => add_element(el, map, i, t),
            LinearPart::Disk(d) => add_element(d, map, 0, t),
            LinearPart::Support(i, b) => add_element(b, map, i, t),
            LinearPart::DieDamper(d) => add_element(d, map, 0, t),
        }
    }
}

type M8 = SMatrix<f64, 8, 8>;
type M4 = SMatrix<f64, 4, 4>;
type M2 = SMatrix<f64, 2, 2>;

impl LinearElement<8> for ShaftElement {
    /// `[x_A, y_A, theta_xA, theta_yA, x_B, y_B, theta_xB, theta_yB]` of nodes `index`, `index + 1`.
    fn dofs(&self, map: &DofMap, index: usize) -> [usize; 8] {
        let (a, b) = (NodeIndex::from_index(index), NodeIndex::from_index(index + 1));
        let mut d = [0; 8];
        for k in 0..4 {
            d[k] = map.node(a, k);
            d[4 + k] = map.node(b, k);
        }
        d
    }
    fn m(&self, _: &DofMap, _: usize) -> Option<M8> {
        Some(self.mass())
    }
    fn k(&self, _: &DofMap, _: usize) -> Option<M8> {
        Some(self.stiffness())
    }
    fn g(&self, _: &DofMap, _: usize) -> Option<M8> {
        Some(self.gyroscopic())
    }
}

impl LinearElement<4> for Disk {
    fn dofs(&self, map: &DofMap, _: usize) -> [usize; 4] {
        std::array::from_fn(|k| map.node(self.node, k))
    }
    fn m(&self, _: &DofMap, _: usize) -> Option<M4> {
        Some(self.mass())
    }
    fn g(&self, _: &DofMap, _: usize) -> Option<M4> {
        Some(self.gyroscopic())
    }
}

/// The support of a bearing: on its pedestal's (x, y) when it has one, else
/// on its node's (x, y). The off-diagonal entries are zeros added to entries
/// that no element sets, so they change nothing.
impl LinearElement<2> for Bearing {
    fn dofs(&self, map: &DofMap, index: usize) -> [usize; 2] {
        match (map.pedestal(index, 0), map.pedestal(index, 1)) {
            (Some(px), Some(py)) => [px, py],
            _ => [map.node(self.node, DOF_X), map.node(self.node, DOF_Y)],
        }
    }
    /// The pedestal mass (none on a linear support).
    fn m(&self, map: &DofMap, index: usize) -> Option<M2> {
        map.pedestal(index, 0)
            .map(|_| M2::from_diagonal_element(self.pedestal_mass_kg))
    }
    fn k(&self, _: &DofMap, _: usize) -> Option<M2> {
        Some(M2::from_diagonal_element(self.stiffness_n_per_m))
    }
    fn c(&self, _: &DofMap, _: usize) -> Option<M2> {
        Some(M2::from_diagonal_element(self.damping_ns_per_m))
    }
}

/// The die's process damper on its node's (x, y).
impl LinearElement<2> for Die {
    fn dofs(&self, map: &DofMap, _: usize) -> [usize; 2] {
        [map.node(self.node, DOF_X), map.node(self.node, DOF_Y)]
    }
    fn c(&self, _: &DofMap, _: usize) -> Option<M2> {
        Some(M2::from_diagonal_element(self.process_damping_ns_per_m))
    }
}
