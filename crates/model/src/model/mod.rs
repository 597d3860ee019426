//! Finite-element model of the rotor: one file per element kind, and the
//! assembly of the global band matrices M, K, C and G.
//!
//! Pure code: no I/O, no clock. Inside, nodes are [`NodeIndex`] (0-based);
//! the paper's 1-based numbers appear only at the edges.

pub mod banded;
pub mod bearing;
pub mod die;
pub mod disk;
pub mod element;
pub mod forces;
pub mod gear;
pub mod shaft;
pub mod trig;

use crate::machine::{MachineFile, Rotation, ShearFormula, SupportModel};
pub use banded::{BandError, BandLu, BandMatrix};
pub use bearing::{Bearing, ContactForce, HertzContact};
pub use die::{Die, DieForce};
pub use disk::Disk;
pub use element::{LinearElement, LinearPart};
pub use forces::{
    ForceState, NoForces, NonlinearElement, NonlinearForces, NonlinearPart, PairDofs, PairForce, PairForces,
    RotorForces,
};
pub use gear::{GearMesh, MeshForce, MeshGeometry, Unbalance};
pub use shaft::ShaftElement;

/// A node of the shaft, 0-based inside the code. Construct it from the
/// paper's 1-based number with [`NodeIndex::from_paper`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeIndex(usize);

impl NodeIndex {
    /// From the paper's 1-based node number (node i is the left end of element i).
    pub fn from_paper(n: usize) -> Option<NodeIndex> {
        n.checked_sub(1).map(NodeIndex)
    }
    /// The paper's 1-based number.
    pub fn paper(self) -> usize {
        self.0 + 1
    }
    /// The 0-based index into node arrays.
    pub fn index(self) -> usize {
        self.0
    }
    pub fn from_index(i: usize) -> NodeIndex {
        NodeIndex(i)
    }
}

/// Lateral DOF of a node: 0 = x, 1 = y, 2 = theta_x, 3 = theta_y.
pub const DOF_X: usize = 0;
pub const DOF_Y: usize = 1;
pub const DOF_TX: usize = 2;
pub const DOF_TY: usize = 3;

/// Where each DOF lives in the global vector. Every node has 4 DOFs; a
/// bearing with a pedestal adds its 2 pedestal DOFs (x, y) right after its
/// node's DOFs, which keeps the half-bandwidth small.
#[derive(Debug, Clone, PartialEq)]
pub struct DofMap {
    node_base: Vec<usize>,
    pedestal_base: Vec<Option<usize>>,
    n: usize,
}

impl DofMap {
    pub fn n(&self) -> usize {
        self.n
    }
    pub fn node_count(&self) -> usize {
        self.node_base.len()
    }
    /// Global index of DOF `d` (DOF_X..DOF_TY) of node `node`.
    pub fn node(&self, node: NodeIndex, d: usize) -> usize {
        self.node_base[node.index()] + d
    }
    /// Global index of pedestal DOF (0 = x, 1 = y) of bearing `b` (0-based), if it has one.
    pub fn pedestal(&self, b: usize, d: usize) -> Option<usize> {
        self.pedestal_base.get(b).copied().flatten().map(|p| p + d)
    }
}

/// The runtime rotor model built from a machine file, in SI units.
#[derive(Debug, Clone)]
pub struct Rotor {
    /// Axial position of each node [m], node 1 at z = 0.
    pub node_z_m: Vec<f64>,
    pub elements: Vec<ShaftElement>,
    pub disks: Vec<Disk>,
    pub bearings: Vec<Bearing>,
    pub support: SupportModel,
    /// Rayleigh coefficients of the rotor (alpha0 [1/s], beta0 [s]).
    pub rayleigh: (f64, f64),
    pub gravity_m_per_s2: f64,
    pub dofs: DofMap,
    /// Gear mesh at the gear node (None: the gear is a plain disk).
    pub gear: Option<GearMesh>,
    /// The gear's unbalance without a mesh (`gear.model = "unbalance"`); the
    /// mesh model carries its own.
    pub unbalance: Option<Unbalance>,
    /// Ring-die extrusion at the die node (None: no process load).
    pub die: Option<Die>,
    /// Sense of rotation; set it with [`Rotor::set_rotation`] so that every
    /// direction-dependent part follows.
    rotation: Rotation,
}

/// Global band matrices of the linear part of the model.
#[derive(Debug, Clone)]
pub struct Matrices {
    /// Mass, including disks and pedestals.
    pub m: BandMatrix,
    /// Linear stiffness: shaft plus linear supports, or pedestal-to-ground springs.
    /// The Hertz contact is not in here; add its tangent where needed.
    pub k: BandMatrix,
    /// Rayleigh damping of shaft and disks plus the support dampers.
    pub c: BandMatrix,
    /// Gyroscopic matrix per unit spin speed in the sense of rotation (the
    /// term is `Omega G q_dot`, Omega = |speed|): the elements' G for a spin
    /// about +z, negated for a cw machine.
    pub g: BandMatrix,
}

impl Rotor {
    /// The bearing at a node (the paper's 1-based number), else bearing 1:
    /// what a sensor at that node sees of the bearings.
    pub fn bearing_at_or_first(&self, node: usize) -> Option<&Bearing> {
        self.bearings
            .iter()
            .find(|b| b.node.paper() == node)
            .or(self.bearings.first())
    }

    /// Builds the model of a validated machine file.
    pub fn from_machine(f: &MachineFile) -> Rotor {
        let (node_z_m, elements) = shaft_from_machine(f);
        let mut rotor = Rotor::new(
            node_z_m,
            elements,
            vec![gear_disk_from_machine(&f.gear)],
            bearings_from_machine(&f.bearings),
            f.bearings.support,
            f.damping.resolved(),
            f.gravity.acceleration_m_per_s2,
        );
        use crate::machine::GearModel;
        rotor.gear = (f.gear.model == GearModel::Mesh).then(|| gear_mesh_from_machine(&f.gear));
        rotor.unbalance =
            (f.gear.model == GearModel::Unbalance).then(|| gear_mesh_from_machine(&f.gear).unbalance());
        rotor.die =
            (f.die.process_load == crate::machine::ProcessLoad::Extrusion).then(|| die_from_machine(&f.die));
        rotor.set_rotation(f.rotation);
        rotor
    }

    /// The sense of rotation.
    pub fn rotation(&self) -> Rotation {
        self.rotation
    }

    /// Sets the sense of rotation of the rotor and of every part whose force
    /// depends on it (bearing cages, gear friction and unbalance, die friction
    /// and compression zone); the gyroscopic matrix follows in `assemble`.
    pub fn set_rotation(&mut self, r: Rotation) {
        self.rotation = r;
        for b in &mut self.bearings {
            b.rotation = r;
        }
        if let Some(g) = &mut self.gear {
            g.rotation = r;
        }
        if let Some(u) = &mut self.unbalance {
            u.rotation = r;
        }
        if let Some(d) = &mut self.die {
            d.rotation = r;
        }
    }

    /// Builds a rotor from parts (used by tests and by `from_machine`).
    pub fn new(
        node_z_m: Vec<f64>,
        elements: Vec<ShaftElement>,
        disks: Vec<Disk>,
        bearings: Vec<Bearing>,
        support: SupportModel,
        rayleigh: (f64, f64),
        gravity_m_per_s2: f64,
    ) -> Rotor {
        let nodes = node_z_m.len();
        let mut node_base = Vec::with_capacity(nodes);
        let mut pedestal_base = vec![None; bearings.len()];
        let mut n = 0;
        for i in 0..nodes {
            node_base.push(n);
            n += 4;
            if support == SupportModel::HertzPedestal {
                for (b, br) in bearings.iter().enumerate() {
                    if br.node.index() == i {
                        pedestal_base[b] = Some(n);
                        n += 2;
                    }
                }
            }
        }
        Rotor {
            node_z_m,
            elements,
            disks,
            bearings,
            support,
            rayleigh,
            gravity_m_per_s2,
            dofs: DofMap {
                node_base,
                pedestal_base,
                n,
            },
            gear: None,
            unbalance: None,
            die: None,
            rotation: Rotation::Ccw,
        }
    }

    pub fn node_count(&self) -> usize {
        self.node_z_m.len()
    }

    pub fn has_pedestals(&self) -> bool {
        self.support == SupportModel::HertzPedestal
    }

    /// Half-bandwidth of the assembled matrices.
    pub fn half_bandwidth(&self) -> usize {
        let mut w = 0;
        for i in 0..self.elements.len() {
            let a = self.dofs.node(NodeIndex(i), 0);
            let b = self.dofs.node(NodeIndex(i + 1), 3);
            w = w.max(b - a);
        }
        for (bi, br) in self.bearings.iter().enumerate() {
            if let Some(p) = self.dofs.pedestal(bi, 1) {
                let a = self.dofs.node(br.node, 0);
                w = w.max(p.abs_diff(a));
            }
        }
        w
    }

    /// Total mass of shaft and disks [kg] (pedestals excluded).
    pub fn rotor_mass_kg(&self) -> f64 {
        self.elements.iter().map(|e| e.mass_kg()).sum::<f64>()
            + self.disks.iter().map(|d| d.mass_kg).sum::<f64>()
    }

    /// Global DOF indices of shaft element `i` (left node, right node).
    fn element_dofs(&self, i: usize) -> [usize; 8] {
        LinearElement::dofs(&self.elements[i], &self.dofs, i)
    }

    /// Every linear element in assembly order: shaft elements, disks, then
    /// the bearings' supports and the die's process damper.
    pub fn linear_parts(&self) -> impl Iterator<Item = LinearPart<'_>> {
        let shaft = self
            .elements
            .iter()
            .enumerate()
            .map(|(i, e)| LinearPart::Shaft(i, e));
        let disks = self.disks.iter().map(LinearPart::Disk);
        let supports = self
            .bearings
            .iter()
            .enumerate()
            .map(|(i, b)| LinearPart::Support(i, b));
        let die = self.die.iter().map(LinearPart::DieDamper);
        shaft.chain(disks).chain(supports).chain(die)
    }

    /// The rotor's own (shaft + disk) mass, stiffness and gyroscopic matrices,
    /// without supports or pedestals.
    pub fn rotor_matrices(&self) -> (BandMatrix, BandMatrix, BandMatrix) {
        let n = self.dofs.n();
        let w = self.half_bandwidth();
        let mut m = BandMatrix::zeros(n, w, w);
        let mut k = BandMatrix::zeros(n, w, w);
        let mut g = BandMatrix::zeros(n, w, w);
        // The rotor's elements have no damping matrix of their own (Rayleigh).
        let mut c = BandMatrix::zeros(n, 0, 0);
        let mut t = element::Targets {
            m: &mut m,
            k: &mut k,
            c: &mut c,
            g: &mut g,
        };
        for part in self.linear_parts().filter(|p| p.is_rotor()) {
            part.add_to(&self.dofs, &mut t);
        }
        if self.rotation == Rotation::Cw {
            g = g.scaled(-1.0);
        }
        (m, k, g)
    }

    /// Assembles M, K, C and G. Rayleigh damping acts on the rotor's own M and K
    /// (the paper puts the bearing forces in Q, so its K is the rotor's);
    /// the supports and the die add their own k_i, c_i.
    pub fn assemble(&self) -> Matrices {
        let (mut m, rotor_k, mut g) = self.rotor_matrices();
        let (alpha, beta) = self.rayleigh;
        let mut c = m.scaled(alpha);
        c.axpy(beta, &rotor_k);
        let mut k = rotor_k;
        let mut t = element::Targets {
            m: &mut m,
            k: &mut k,
            c: &mut c,
            g: &mut g,
        };
        for part in self.linear_parts().filter(|p| !p.is_rotor()) {
            part.add_to(&self.dofs, &mut t);
        }
        Matrices { m, k, c, g }
    }

    /// Gravity load vector [N, N m] (gravity along -y): consistent loads of the
    /// shaft's weight, the disks' and the pedestals' weights.
    pub fn gravity_load(&self) -> Vec<f64> {
        let mut f = vec![0.0; self.dofs.n()];
        let g = self.gravity_m_per_s2;
        for (i, el) in self.elements.iter().enumerate() {
            let q = -el.density_kg_per_m3 * el.area_m2() * g;
            let fe = el.uniform_load(q, 1);
            let d = self.element_dofs(i);
            for r in 0..8 {
                f[d[r]] += fe[r];
            }
        }
        for disk in &self.disks {
            f[self.dofs.node(disk.node, DOF_Y)] -= disk.mass_kg * g;
        }
        for (bi, br) in self.bearings.iter().enumerate() {
            if let Some(p) = self.dofs.pedestal(bi, 1) {
                f[p] -= br.pedestal_mass_kg * g;
            }
        }
        f
    }

    /// Adds the steady (time-independent) process loads at state `u` to `f`, and
    /// their tangent stiffness to `k`: the mean gear mesh stiffness with its
    /// backlash (no transmission error, friction or unbalance), and the die
    /// extrusion force times `die_scale` (load stepping).
    pub fn add_steady_loads(&self, u: &[f64], die_scale: f64, f: &mut [f64], mut k: Option<&mut BandMatrix>) {
        if let Some(g) = &self.gear {
            let steady = GearMesh {
                mesh_stiffness_amplitude_n_per_m: 0.0,
                transmission_error_amplitude_m: 0.0,
                ..g.clone()
            };
            let (ix, iy) = (self.dofs.node(g.node, DOF_X), self.dofs.node(g.node, DOF_Y));
            let mf = steady.force(u[ix], u[iy], 0.0, 0.0, 0.0, 0.0, 0.0, false);
            f[ix] += mf.fx;
            f[iy] += mf.fy;
            if let Some(k) = k.as_deref_mut() {
                add_2x2(k, [ix, iy], &mf.k, 1.0);
            }
        }
        if let (Some(d), true) = (&self.die, die_scale != 0.0) {
            let (ix, iy) = (self.dofs.node(d.node, DOF_X), self.dofs.node(d.node, DOF_Y));
            let df = d.force(u[ix], u[iy]);
            f[ix] += die_scale * df.fx;
            f[iy] += die_scale * df.fy;
            if let Some(k) = k {
                add_2x2(k, [ix, iy], &df.k, die_scale);
            }
        }
    }

    /// Relative displacement (inner ring minus outer ring) of bearing `bi` in `u`.
    pub fn bearing_relative_displacement(&self, bi: usize, u: &[f64]) -> (f64, f64) {
        let br = &self.bearings[bi];
        let (sx, sy) = (
            u[self.dofs.node(br.node, DOF_X)],
            u[self.dofs.node(br.node, DOF_Y)],
        );
        match (self.dofs.pedestal(bi, 0), self.dofs.pedestal(bi, 1)) {
            (Some(px), Some(py)) => (sx - u[px], sy - u[py]),
            _ => (sx, sy),
        }
    }

    /// Adds the Hertz contact forces (on shaft and pedestal) to `f` and, if
    /// given, their tangent stiffness to `k`, for the state `u` and the cage
    /// angles. Does nothing for linear supports.
    pub fn add_contact(
        &self,
        u: &[f64],
        cage_angles: &[f64],
        f: &mut [f64],
        mut k: Option<&mut BandMatrix>,
    ) -> Vec<ContactForce> {
        let mut out = Vec::with_capacity(self.bearings.len());
        if !self.has_pedestals() {
            return out;
        }
        for (bi, br) in self.bearings.iter().enumerate() {
            let (dx, dy) = self.bearing_relative_displacement(bi, u);
            let cage = cage_angles
                .get(bi)
                .copied()
                .unwrap_or_else(|| br.cage_angle(0.0, 0.0));
            let cf = br.contact.force(dx, dy, cage);
            let sx = self.dofs.node(br.node, DOF_X);
            let sy = self.dofs.node(br.node, DOF_Y);
            let px = self.dofs.pedestal(bi, 0).expect("pedestal");
            let py = self.dofs.pedestal(bi, 1).expect("pedestal");
            f[sx] += cf.fx;
            f[sy] += cf.fy;
            f[px] -= cf.fx;
            f[py] -= cf.fy;
            if let Some(k) = k.as_deref_mut() {
                let kt = [[cf.kxx, cf.kxy], [cf.kxy, cf.kyy]];
                let a = [sx, sy];
                let b = [px, py];
                for r in 0..2 {
                    for c in 0..2 {
                        k.add(a[r], a[c], kt[r][c]).expect("band");
                        k.add(b[r], b[c], kt[r][c]).expect("band");
                        k.add(a[r], b[c], -kt[r][c]).expect("band");
                        k.add(b[r], a[c], -kt[r][c]).expect("band");
                    }
                }
            }
            out.push(cf);
        }
        out
    }
}

/// Node positions and shaft elements of the machine file, in SI units.
fn shaft_from_machine(f: &MachineFile) -> (Vec<f64>, Vec<ShaftElement>) {
    let e = f.material.youngs_modulus_gpa * 1e9;
    let nu = f.material.poisson_ratio;
    let gmod = e / (2.0 * (1.0 + nu));
    let rho = f.material.density_kg_per_m3;
    let mut node_z_m = vec![0.0];
    let mut elements = Vec::with_capacity(f.shaft.elements.len());
    for s in &f.shaft.elements {
        let (od, id, l) = (
            s.outer_diameter_mm * 1e-3,
            s.inner_diameter_mm * 1e-3,
            s.length_mm * 1e-3,
        );
        let kappa = match f.shaft.shear_coefficient {
            ShearFormula::Cowper => shaft::cowper_hollow(od, id, nu),
            ShearFormula::Hutchinson => shaft::hutchinson_hollow(od, id, nu),
        };
        elements.push(ShaftElement {
            length_m: l,
            outer_diameter_m: od,
            inner_diameter_m: id,
            youngs_modulus_pa: e,
            shear_modulus_pa: gmod,
            density_kg_per_m3: rho,
            shear_coefficient: kappa,
            shear: true,
            rotary_inertia: true,
        });
        node_z_m.push(node_z_m.last().copied().unwrap_or(0.0) + l);
    }
    (node_z_m, elements)
}

/// The gear as a rigid disk (its inertia; the mesh is separate).
fn gear_disk_from_machine(g: &crate::machine::Gear) -> Disk {
    Disk {
        node: NodeIndex::from_paper(g.node).expect("validated node"),
        mass_kg: g.mass_kg,
        polar_inertia_kg_m2: g.polar_inertia_kg_m2,
        diametral_inertia_kg_m2: g.diametral_inertia_kg_m2,
    }
}

/// The bearings in the order of their numbers, in SI units.
fn bearings_from_machine(b: &crate::machine::Bearings) -> Vec<Bearing> {
    b.ordered()
        .into_iter()
        .map(|(n, b)| Bearing {
            number: n,
            node: NodeIndex::from_paper(b.node).expect("validated node"),
            designation: b.designation.clone(),
            stiffness_n_per_m: b.stiffness_n_per_m,
            damping_ns_per_m: b.damping_ns_per_m,
            pedestal_mass_kg: b.pedestal_mass_kg,
            contact: HertzContact {
                ball_count: b.ball_count,
                contact_stiffness: b.contact_stiffness_gn_per_m1_5 * 1e9,
                exponent: b.hertz_exponent,
                clearance_m: b.clearance_um * 1e-6,
                outer_race_radius_m: b.outer_race_radius_mm * 1e-3,
                inner_race_radius_m: b.inner_race_radius_mm * 1e-3,
            },
            ball_angle_rad: b.ball_angle_deg.to_radians(),
            rotation: Rotation::Ccw,
        })
        .collect()
}

/// The gear mesh of the machine file, in SI units.
fn gear_mesh_from_machine(g: &crate::machine::Gear) -> GearMesh {
    let beta = g.helix_angle_deg.to_radians();
    GearMesh {
        node: NodeIndex::from_paper(g.node).expect("validated node"),
        gear_teeth: g.gear_teeth,
        mass_kg: g.mass_kg,
        eccentricity_m: g.eccentricity_mm * 1e-3,
        centre_distance_m: g.normal_module_mm * 1e-3 * (g.pinion_teeth + g.gear_teeth) as f64
            / (2.0 * beta.cos()),
        pressure_angle_rad: g.pressure_angle_deg.to_radians(),
        pinion_angle_rad: g.pinion_angle_deg.unwrap_or(g.pressure_angle_deg).to_radians(),
        mesh_stiffness_n_per_m: g.mesh_stiffness_n_per_m,
        mesh_stiffness_amplitude_n_per_m: g.mesh_stiffness_amplitude_n_per_m,
        transmission_error_amplitude_m: g.transmission_error_amplitude_um * 1e-6,
        mesh_damping_ns_per_m: g.mesh_damping_ns_per_m,
        backlash_m: g.backlash_um * 1e-6,
        friction_coefficient: g.friction_coefficient,
        mesh_phase_rad: g.mesh_phase_deg.to_radians(),
        mesh_frequency: g.mesh_frequency,
        mesh_force: g.mesh_force,
        rotation: Rotation::Ccw,
    }
}

/// The die and its rollers of the machine file, in SI units.
fn die_from_machine(d: &crate::machine::Die) -> Die {
    Die {
        node: NodeIndex::from_paper(d.node).expect("validated node"),
        eccentricity_m: d.eccentricity_m,
        inner_radius_m: d.inner_radius_m,
        roller_radius_m: d.roller_radius_m,
        compressed_thickness_m: d.compressed_thickness_m,
        feed_thickness_m: d.feed_thickness_m,
        width_m: d.width_m,
        pressure_coefficient_pa: d.pressure_coefficient_pa,
        pressure_exponent: d.pressure_exponent,
        pressure_law: d.pressure_law,
        plateau_pressure_pa: d.plateau_pressure_mpa * 1e6,
        friction_coefficient: d.friction_coefficient,
        gap_form: d.gap_form,
        force_direction: d.force_direction,
        roller_angles_rad: d.roller_angles_deg.iter().map(|a| a.to_radians()).collect(),
        process_damping_ns_per_m: d.process_damping_ns_per_m,
        rotation: Rotation::Ccw,
    }
}

/// Adds `scale * m` on the DOFs `idx` (rows and columns) of a band matrix.
pub(crate) fn add_2x2(k: &mut BandMatrix, idx: [usize; 2], m: &[[f64; 2]; 2], scale: f64) {
    for r in 0..2 {
        for c in 0..2 {
            k.add(idx[r], idx[c], scale * m[r][c])
                .expect("node block within band");
        }
    }
}

#[cfg(test)]
pub(crate) mod test_support {
    use super::*;

    /// A uniform beam of `n` elements with the given section; no disks, no bearings.
    pub fn uniform_beam(n: usize, length: f64, od: f64, id: f64, shear: bool, rotary: bool) -> Rotor {
        let e = 210e9;
        let nu = 0.3;
        let el = ShaftElement {
            length_m: length / n as f64,
            outer_diameter_m: od,
            inner_diameter_m: id,
            youngs_modulus_pa: e,
            shear_modulus_pa: e / (2.0 * (1.0 + nu)),
            density_kg_per_m3: 7850.0,
            shear_coefficient: shaft::cowper_hollow(od, id, nu),
            shear,
            rotary_inertia: rotary,
        };
        let z = (0..=n).map(|i| i as f64 * length / n as f64).collect();
        Rotor::new(
            z,
            vec![el; n],
            vec![],
            vec![],
            SupportModel::Linear,
            (0.0, 0.0),
            9.81,
        )
    }
}

#[cfg(test)]
mod tests;
