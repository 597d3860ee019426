//! Rigid disk (lumped mass with polar and diametral inertia) at a node.

use super::NodeIndex;
use nalgebra::SMatrix;

pub type Mat4 = SMatrix<f64, 4, 4>;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disk {
    pub node: NodeIndex,
    pub mass_kg: f64,
    pub polar_inertia_kg_m2: f64,
    pub diametral_inertia_kg_m2: f64,
}

impl Disk {
    /// The gear of Table 3 as a rigid disk at node 6: 113 kg.
    ///
    /// ```
    /// use rotortwin_model::model::Disk;
    /// let d = Disk::example();
    /// let (m, g) = (d.mass(), d.gyroscopic());
    /// assert_eq!(m, m.transpose());
    /// assert_eq!(g, -g.transpose());
    /// // The mass acts on both translations, the polar inertia couples the tilts.
    /// assert_eq!((m[(0, 0)], m[(1, 1)]), (113.0, 113.0));
    /// assert_eq!(g[(2, 3)], d.polar_inertia_kg_m2);
    /// ```
    pub fn example() -> Disk {
        Disk {
            node: NodeIndex::from_paper(6).expect("node 6"),
            mass_kg: 113.0,
            polar_inertia_kg_m2: 4.0,
            diametral_inertia_kg_m2: 2.0,
        }
    }

    /// Mass matrix on (x, y, theta_x, theta_y).
    pub fn mass(&self) -> Mat4 {
        Mat4::from_diagonal(&nalgebra::Vector4::new(
            self.mass_kg,
            self.mass_kg,
            self.diametral_inertia_kg_m2,
            self.diametral_inertia_kg_m2,
        ))
    }

    /// Gyroscopic matrix on (x, y, theta_x, theta_y): Euler's equations for a
    /// disk spinning at Omega about +z give `Id theta_x'' + Omega Ip theta_y' = M_x`
    /// and `Id theta_y'' - Omega Ip theta_x' = M_y`.
    pub fn gyroscopic(&self) -> Mat4 {
        let mut g = Mat4::zeros();
        g[(2, 3)] = self.polar_inertia_kg_m2;
        g[(3, 2)] = -self.polar_inertia_kg_m2;
        g
    }
}
