//! Hollow-section Timoshenko beam element in both bending planes.
//!
//! Element DOF order (paper Eq. 1): `[x_A, y_A, theta_xA, theta_yA, x_B, y_B, theta_xB, theta_yB]`.
//! In the x-z plane the slope is `dx/dz = theta_y`; in the y-z plane `dy/dz = -theta_x`
//! (right-handed rotations about the lateral axes, spin about +z).
//!
//! Plane matrices follow Friswell, Penny, Garvey & Lees, *Dynamics of Rotating
//! Machines* (2010), section 5.4, with the shear parameter
//! `Phi = 12 E I / (kappa G A L^2)` (Nelson 1980 interdependent interpolation).

use nalgebra::{SMatrix, SVector};

pub type Mat8 = SMatrix<f64, 8, 8>;
pub type Mat4 = SMatrix<f64, 4, 4>;

/// Section and material of one shaft element, in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShaftElement {
    pub length_m: f64,
    pub outer_diameter_m: f64,
    pub inner_diameter_m: f64,
    pub youngs_modulus_pa: f64,
    pub shear_modulus_pa: f64,
    pub density_kg_per_m3: f64,
    /// Shear coefficient kappa.
    pub shear_coefficient: f64,
    /// Include shear deformation (Timoshenko); `false` gives Euler-Bernoulli stiffness.
    pub shear: bool,
    /// Include rotary inertia (and so the gyroscopic matrix).
    pub rotary_inertia: bool,
}

/// Cowper's shear coefficient of a hollow circle.
pub fn cowper_hollow(outer_d: f64, inner_d: f64, nu: f64) -> f64 {
    let m = inner_d / outer_d;
    let m2 = m * m;
    let a = (1.0 + m2) * (1.0 + m2);
    6.0 * (1.0 + nu) * a / ((7.0 + 6.0 * nu) * a + (20.0 + 12.0 * nu) * m2)
}

/// Hutchinson's (2001) shear coefficient of a hollow circle (the one ROSS uses).
pub fn hutchinson_hollow(outer_d: f64, inner_d: f64, nu: f64) -> f64 {
    let r = inner_d / outer_d;
    let r2 = r * r;
    let r12 = (1.0 + r2) * (1.0 + r2);
    6.0 * r12 * (1.0 + nu)
        / (r12 * (7.0 + 12.0 * nu + 4.0 * nu * nu) + 4.0 * r2 * (5.0 + 6.0 * nu + 2.0 * nu * nu))
}

/// Global positions in the 8-DOF element vector of the plane variables
/// (w_A, phi_A, w_B, phi_B) and the sign that maps them.
const X_PLANE: [(usize, f64); 4] = [(0, 1.0), (3, 1.0), (4, 1.0), (7, 1.0)];
const Y_PLANE: [(usize, f64); 4] = [(1, 1.0), (2, -1.0), (5, 1.0), (6, -1.0)];

impl ShaftElement {
    /// A 50 mm steel element of 150/80 mm section (shear and rotary inertia on).
    ///
    /// ```
    /// use rotortwin_model::model::ShaftElement;
    /// let e = ShaftElement::example();
    /// let (m, k, g) = (e.mass(), e.stiffness(), e.gyroscopic());
    /// assert!((m - m.transpose()).norm() <= 1e-14 * m.norm());
    /// assert!((k - k.transpose()).norm() <= 1e-14 * k.norm());
    /// assert!((g + g.transpose()).norm() == 0.0, "G is skew-symmetric");
    /// // A rigid translation in x carries the element's mass: q^T M q = rho A L.
    /// let mut q = nalgebra::SVector::<f64, 8>::zeros();
    /// q[0] = 1.0;
    /// q[4] = 1.0;
    /// assert!(((q.transpose() * m * q)[(0, 0)] / e.mass_kg() - 1.0).abs() < 1e-12);
    /// ```
    pub fn example() -> ShaftElement {
        ShaftElement {
            length_m: 0.05,
            outer_diameter_m: 0.15,
            inner_diameter_m: 0.08,
            youngs_modulus_pa: 210e9,
            shear_modulus_pa: 210e9 / 2.6,
            density_kg_per_m3: 7850.0,
            shear_coefficient: cowper_hollow(0.15, 0.08, 0.3),
            shear: true,
            rotary_inertia: true,
        }
    }

    pub fn area_m2(&self) -> f64 {
        std::f64::consts::PI / 4.0 * (self.outer_diameter_m.powi(2) - self.inner_diameter_m.powi(2))
    }

    /// Diametral second moment of area I [m^4].
    pub fn second_moment_m4(&self) -> f64 {
        std::f64::consts::PI / 64.0 * (self.outer_diameter_m.powi(4) - self.inner_diameter_m.powi(4))
    }

    pub fn mass_kg(&self) -> f64 {
        self.density_kg_per_m3 * self.area_m2() * self.length_m
    }

    /// Shear parameter Phi = 12 E I / (kappa G A L^2), zero without shear.
    pub fn phi(&self) -> f64 {
        if !self.shear {
            return 0.0;
        }
        12.0 * self.youngs_modulus_pa * self.second_moment_m4()
            / (self.shear_coefficient * self.shear_modulus_pa * self.area_m2() * self.length_m.powi(2))
    }

    /// Plane stiffness in (w_A, phi_A, w_B, phi_B).
    pub fn plane_stiffness(&self) -> Mat4 {
        let l = self.length_m;
        let p = self.phi();
        let c = self.youngs_modulus_pa * self.second_moment_m4() / ((1.0 + p) * l.powi(3));
        let l2 = l * l;
        Mat4::new(
            12.0,
            6.0 * l,
            -12.0,
            6.0 * l,
            6.0 * l,
            (4.0 + p) * l2,
            -6.0 * l,
            (2.0 - p) * l2,
            -12.0,
            -6.0 * l,
            12.0,
            -6.0 * l,
            6.0 * l,
            (2.0 - p) * l2,
            -6.0 * l,
            (4.0 + p) * l2,
        ) * c
    }

    /// Plane translational mass in (w_A, phi_A, w_B, phi_B).
    pub fn plane_translational_mass(&self) -> Mat4 {
        let l = self.length_m;
        let p = self.phi();
        let p2 = p * p;
        let c = self.density_kg_per_m3 * self.area_m2() * l / (1.0 + p).powi(2);
        let m1 = 13.0 / 35.0 + 7.0 * p / 10.0 + p2 / 3.0;
        let m2 = (11.0 / 210.0 + 11.0 * p / 120.0 + p2 / 24.0) * l;
        let m3 = 9.0 / 70.0 + 3.0 * p / 10.0 + p2 / 6.0;
        let m4 = (13.0 / 420.0 + 3.0 * p / 40.0 + p2 / 24.0) * l;
        let m5 = (1.0 / 105.0 + p / 60.0 + p2 / 120.0) * l * l;
        let m6 = (1.0 / 140.0 + p / 60.0 + p2 / 120.0) * l * l;
        Mat4::new(
            m1, m2, m3, -m4, m2, m5, m4, -m6, m3, m4, m1, -m2, -m4, -m6, -m2, m5,
        ) * c
    }

    /// Plane rotary mass in (w_A, phi_A, w_B, phi_B); `rho I int N_phi^T N_phi dz`.
    pub fn plane_rotary_mass(&self) -> Mat4 {
        if !self.rotary_inertia {
            return Mat4::zeros();
        }
        let l = self.length_m;
        let p = self.phi();
        let p2 = p * p;
        let c = self.density_kg_per_m3 * self.second_moment_m4() / (l * (1.0 + p).powi(2));
        let m7 = 6.0 / 5.0;
        let m8 = (1.0 / 10.0 - p / 2.0) * l;
        let m9 = (2.0 / 15.0 + p / 6.0 + p2 / 3.0) * l * l;
        let m10 = (1.0 / 30.0 + p / 6.0 - p2 / 6.0) * l * l;
        Mat4::new(
            m7, m8, -m7, m8, m8, m9, -m8, -m10, -m7, -m8, m7, -m8, m8, -m10, -m8, m9,
        ) * c
    }

    fn both_planes(plane: &Mat4) -> Mat8 {
        let mut out = Mat8::zeros();
        for map in [&X_PLANE, &Y_PLANE] {
            for (i, (gi, si)) in map.iter().enumerate() {
                for (j, (gj, sj)) in map.iter().enumerate() {
                    out[(*gi, *gj)] += si * sj * plane[(i, j)];
                }
            }
        }
        out
    }

    /// Element stiffness matrix (bending + shear) [N/m, N, N m].
    pub fn stiffness(&self) -> Mat8 {
        Self::both_planes(&self.plane_stiffness())
    }

    /// Element mass matrix: consistent translational plus rotary mass.
    pub fn mass(&self) -> Mat8 {
        Self::both_planes(&(self.plane_translational_mass() + self.plane_rotary_mass()))
    }

    /// Element gyroscopic matrix G (the term is `Omega G q_dot`), skew-symmetric.
    ///
    /// From the gyroscopic moments `Omega I_p theta_y_dot` (on theta_x) and
    /// `-Omega I_p theta_x_dot` (on theta_y) with the polar inertia per length
    /// `rho I_p = 2 rho I`, interpolated by the rotation shape functions.
    pub fn gyroscopic(&self) -> Mat8 {
        let r = self.plane_rotary_mass() * 2.0;
        let mut g = Mat8::zeros();
        for (i, (gi, si)) in X_PLANE.iter().enumerate() {
            for (j, (gj, sj)) in Y_PLANE.iter().enumerate() {
                let v = si * sj * r[(i, j)];
                g[(*gi, *gj)] += v;
                g[(*gj, *gi)] -= v;
            }
        }
        g
    }

    /// Consistent nodal load of a uniform line load `q` [N/m] along `axis`
    /// (0 = x, 1 = y): `[qL/2, qL^2/12, qL/2, -qL^2/12]` per plane.
    pub fn uniform_load(&self, q: f64, axis: usize) -> SVector<f64, 8> {
        let l = self.length_m;
        let plane = [q * l / 2.0, q * l * l / 12.0, q * l / 2.0, -q * l * l / 12.0];
        let map = if axis == 0 { &X_PLANE } else { &Y_PLANE };
        let mut f = SVector::<f64, 8>::zeros();
        for (i, (gi, si)) in map.iter().enumerate() {
            f[*gi] += si * plane[i];
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn element() -> ShaftElement {
        ShaftElement::example()
    }

    #[test]
    fn element_matrices_should_be_symmetric_and_gyroscopic_skew() {
        let e = element();
        let (m, k, g) = (e.mass(), e.stiffness(), e.gyroscopic());
        assert_relative_eq!(m, m.transpose(), max_relative = 1e-14);
        assert_relative_eq!(k, k.transpose(), max_relative = 1e-14);
        assert_relative_eq!(g, -g.transpose(), epsilon = 1e-18);
        assert!(g.norm() > 0.0);
    }

    #[test]
    fn mass_matrix_should_carry_the_element_mass_in_each_plane() {
        // A rigid translation in x: q = unit x at both ends, rotations zero.
        // q^T M q must be the element mass (rotary part contributes nothing).
        let e = element();
        let mut q = SVector::<f64, 8>::zeros();
        q[0] = 1.0;
        q[4] = 1.0;
        let mq = (q.transpose() * e.mass() * q)[(0, 0)];
        assert_relative_eq!(mq, e.mass_kg(), max_relative = 1e-12);
        let mut q = SVector::<f64, 8>::zeros();
        q[1] = 1.0;
        q[5] = 1.0;
        let mq = (q.transpose() * e.mass() * q)[(0, 0)];
        assert_relative_eq!(mq, e.mass_kg(), max_relative = 1e-12);
    }

    #[test]
    fn rigid_body_motions_should_cost_no_strain_energy() {
        let e = element();
        let k = e.stiffness();
        let l = e.length_m;
        // Rigid rotation in the x-z plane: x = theta_y * z.
        let mut q = SVector::<f64, 8>::zeros();
        q[3] = 1.0;
        q[7] = 1.0;
        q[4] = l;
        assert!((k * q).norm() < 1e-6 * k.norm());
        // Rigid rotation in the y-z plane: y = -theta_x * z.
        let mut q = SVector::<f64, 8>::zeros();
        q[2] = 1.0;
        q[6] = 1.0;
        q[5] = -l;
        assert!((k * q).norm() < 1e-6 * k.norm());
    }

    #[test]
    fn shear_coefficients_should_match_hand_values_and_limits() {
        // Hand calculation, Cowper, 120/80 mm (elements 1-2), nu = 0.3:
        // m = 2/3, (1+m^2)^2 = 2.0864, 6 * 1.3 * 2.0864 / (8.8 * 2.0864 + 23.6 * 0.4444) = 0.5640.
        assert!((cowper_hollow(0.12, 0.08, 0.3) - 0.5640).abs() < 5e-4);
        // Thin-walled tube limit (m -> 1): Cowper 2(1+nu)/(4+3nu).
        assert_relative_eq!(cowper_hollow(1.0, 0.999_999, 0.3), 2.6 / 4.9, max_relative = 1e-6);
        // Solid circle limits: Cowper 6(1+nu)/(7+6nu), Hutchinson 6(1+nu)^2/(7+12nu+4nu^2).
        assert_relative_eq!(cowper_hollow(1.0, 0.0, 0.3), 7.8 / 8.8, max_relative = 1e-12);
        assert_relative_eq!(
            hutchinson_hollow(1.0, 0.0, 0.3),
            6.0 * 1.3 / (7.0 + 3.6 + 0.36),
            max_relative = 1e-12
        );
    }
}
