//! Helical gear mesh (paper section 2.2, Eqs 10-17) acting on the gear node.
//!
//! - mesh stiffness `k(t) = k_m + k_a sin(psi)` and transmission error
//!   `e(t) = e_r sin(psi)` (Eqs 10-11) with `psi = omega_m t + phi`, where
//!   `omega_m = z_gear omega` (`mesh_frequency = "tooth"`, note) or `omega`
//!   (`"shaft"`, as printed);
//! - mesh displacement `X = y + e(t)` (Eq 13): the driving pinion is rigid;
//! - backlash with the dynamic centre distance (Eq 14),
//!   `b = b_0 + a_0 cos(alpha_0) (inv alpha' - inv alpha_0)`,
//!   `alpha' = arccos(a_0 cos(alpha_0) / a')`,
//!   `a' = sqrt((a_0 cos alpha_0 + x)^2 + (a_0 sin alpha_0 + y)^2)`, clamped at b >= 0
//!   (the printed `alpha'` in the denominator is read as `a'`, note);
//! - dead-zone mesh function f(X, b) (Eq 15) and the mesh force
//!   `F_a = k(t) f(X, b) + c_m X'` (Eq 12);
//! - tooth friction `F_f = lambda mu F_a` (Eq 16) with lambda = +1 / -1
//!   switching at the pitch point, modelled as a square wave at the mesh
//!   frequency. The integrator passes lambda averaged over the time step, so
//!   the sign switch does not alias into the spectrum (note);
//! - unbalance `M e omega^2 (sin omega t, -cos omega t)` (Eq 17). The gear's
//!   weight P of Eq 17 is part of the gravity load vector, not of this model.
//!
//! The rotation sense (`rotation`) sets the sense in which the unbalance
//! turns (`omega t` becomes `-omega t` for cw, so the mass starts at the
//! bottom either way) and the sliding sense of the tooth friction (its x force
//! changes sign); the pinion's direction in Eq 14 is `pinion_angle_rad`
//! (the printed alpha_0 by default). A cw machine mirrored about the y-z
//! plane is the ccw machine.
//!
//! Eq 17 adds `+F_a` to y; with `mesh_force = "restoring"` (note) the mesh
//! force opposes the mesh deflection, `F_y = -F_a`; `"paper"` keeps `+F_a`.

use crate::machine::{MeshForceSign, MeshFrequency, Rotation};

/// Gear mesh data in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct GearMesh {
    pub node: super::NodeIndex,
    pub gear_teeth: u32,
    pub mass_kg: f64,
    pub eccentricity_m: f64,
    /// a_0: centre distance m_n (z1 + z2) / (2 cos beta) [m].
    pub centre_distance_m: f64,
    /// alpha_0 [rad] (the printed pressure angle).
    pub pressure_angle_rad: f64,
    /// Direction of the pinion centre from the gear centre, from +x toward +y
    /// [rad], in the dynamic centre distance of Eq 14 (alpha_0 as printed).
    pub pinion_angle_rad: f64,
    pub mesh_stiffness_n_per_m: f64,
    pub mesh_stiffness_amplitude_n_per_m: f64,
    pub transmission_error_amplitude_m: f64,
    pub mesh_damping_ns_per_m: f64,
    pub backlash_m: f64,
    pub friction_coefficient: f64,
    pub mesh_phase_rad: f64,
    pub mesh_frequency: MeshFrequency,
    pub mesh_force: MeshForceSign,
    pub rotation: Rotation,
}

/// Force on the gear node and its tangent matrices `K = -dF/du`, `C = -dF/dv`
/// (rows fx, fy; columns x, y).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MeshForce {
    pub fx: f64,
    pub fy: f64,
    pub k: [[f64; 2]; 2],
    pub c: [[f64; 2]; 2],
    /// The mesh force F_a of Eq 12 [N].
    pub mesh_force_n: f64,
    /// Backlash b of Eq 14 [m].
    pub backlash_m: f64,
}

fn involute(a: f64) -> f64 {
    a.tan() - a
}

impl GearMesh {
    /// The helical gear pair of Table 3 at node 6 (restoring mesh force, tooth frequency).
    ///
    /// ```
    /// use rotortwin_model::model::GearMesh;
    /// let g = GearMesh::example();
    /// // a_0 = m_n (z1 + z2) / (2 cos beta) = 300.72 mm; the backlash there is b_0.
    /// assert!((g.centre_distance_m - 0.30072).abs() < 1e-5);
    /// assert!((g.backlash(0.0, 0.0).0 - g.backlash_m).abs() < 1e-15);
    /// // Tooth mesh frequency at 300 r/min: 120 teeth x 5 Hz = 600 Hz.
    /// let w = 300.0 * std::f64::consts::PI / 30.0;
    /// assert!((g.mesh_omega(w) / (2.0 * std::f64::consts::PI) - 600.0).abs() < 1e-9);
    /// ```
    pub fn example() -> GearMesh {
        let beta = 18f64.to_radians();
        GearMesh {
            node: super::NodeIndex::from_paper(6).expect("node 6"),
            gear_teeth: 120,
            mass_kg: 113.0,
            eccentricity_m: 2e-3,
            centre_distance_m: 4e-3 * (23.0 + 120.0) / (2.0 * beta.cos()),
            pressure_angle_rad: 20f64.to_radians(),
            pinion_angle_rad: 20f64.to_radians(),
            mesh_stiffness_n_per_m: 6.3e6,
            mesh_stiffness_amplitude_n_per_m: 3.2e5,
            transmission_error_amplitude_m: 2.2e-5,
            mesh_damping_ns_per_m: 117.0,
            backlash_m: 10e-6,
            friction_coefficient: 0.3,
            mesh_phase_rad: 0.0,
            mesh_frequency: MeshFrequency::Tooth,
            mesh_force: MeshForceSign::Restoring,
            rotation: Rotation::Ccw,
        }
    }

    /// Mesh angular frequency [rad/s] at shaft speed `omega`.
    pub fn mesh_omega(&self, omega: f64) -> f64 {
        match self.mesh_frequency {
            MeshFrequency::Tooth => self.gear_teeth as f64 * omega,
            MeshFrequency::Shaft => omega,
        }
    }

    /// The constants of Eq 14 (trigonometry of the fixed angles), for
    /// [`GearMesh::backlash_in`] and [`GearMesh::force_in`].
    pub fn geometry(&self) -> MeshGeometry {
        let (sp, cp) = self.pinion_angle_rad.sin_cos();
        let c0 = self.pressure_angle_rad.cos();
        MeshGeometry {
            pinion_x_m: self.centre_distance_m * cp,
            pinion_y_m: self.centre_distance_m * sp,
            base_m: self.centre_distance_m * c0,
            involute_0: involute(self.pressure_angle_rad),
        }
    }

    /// Backlash b(x, y) of Eq 14 and its gradient.
    pub fn backlash(&self, x: f64, y: f64) -> (f64, [f64; 2]) {
        self.backlash_in(&self.geometry(), x, y)
    }

    /// [`GearMesh::backlash`] with this gear's [`GearMesh::geometry`]
    /// computed once by the caller (three transcendental calls a step fewer).
    #[inline]
    pub fn backlash_in(&self, geo: &MeshGeometry, x: f64, y: f64) -> (f64, [f64; 2]) {
        let (bx, by) = (geo.pinion_x_m + x, geo.pinion_y_m + y);
        // Not hypot: the centre distance is ~0.3 m, far from overflow, and
        // hypot's extra care costs ~1 % of a time step.
        let ap = (bx * bx + by * by).sqrt();
        let arg = geo.base_m / ap;
        if arg >= 1.0 {
            // The centres moved closer than the base-circle distance: fully closed.
            return (0.0, [0.0, 0.0]);
        }
        // alp = acos(arg), so sin(alp) and tan(alp) follow from arg without
        // their own transcendental calls (a time step evaluates this once).
        let alp = arg.acos();
        let sin_alp = (1.0 - arg * arg).sqrt();
        let tan_alp = sin_alp / arg;
        let b = self.backlash_m + geo.base_m * ((tan_alp - alp) - geo.involute_0);
        if b <= 0.0 {
            return (0.0, [0.0, 0.0]);
        }
        // db/da' = a0 cos(al0) tan^2(alp) dalp/da', dalp/da' = arg / (a' sin alp).
        let db_dap = geo.base_m * tan_alp * tan_alp * arg / (ap * sin_alp);
        (b, [db_dap * bx / ap, db_dap * by / ap])
    }

    /// Square-wave friction sign averaged over the mesh-phase interval [psi0, psi1]
    /// (+1 on the first half of each mesh cycle, -1 on the second).
    pub fn friction_sign_average(psi0: f64, psi1: f64) -> f64 {
        // p - 2 pi floor(p / 2 pi) instead of rem_euclid: the same reduction
        // within rounding, without the software fmod (about 250 instructions,
        // twice a force evaluation); and the floor by truncation, since
        // x86-64 without SSE4.1 has no floor instruction and `f64::floor`
        // is a libm call (5 % of a fast-integrator run).
        let floor = |x: f64| {
            if x.abs() < 4.5e15 {
                let t = x as i64 as f64;
                if t > x {
                    t - 1.0
                } else {
                    t
                }
            } else {
                x.floor()
            }
        };
        let wrap = |p: f64| {
            let tau = 2.0 * std::f64::consts::PI;
            (p - tau * floor(p / tau)).clamp(0.0, tau)
        };
        let tri = |p: f64| {
            let r = wrap(p);
            if r < std::f64::consts::PI {
                r
            } else {
                2.0 * std::f64::consts::PI - r
            }
        };
        if (psi1 - psi0).abs() < 1e-12 {
            return if wrap(psi0) < std::f64::consts::PI {
                1.0
            } else {
                -1.0
            };
        }
        (tri(psi1) - tri(psi0)) / (psi1 - psi0)
    }

    /// Mesh phase psi at time t [rad].
    pub fn phase(&self, omega: f64, t: f64) -> f64 {
        self.mesh_omega(omega) * t + self.mesh_phase_rad
    }

    /// Force on the gear node at displacement (x, y), velocity (vx, vy), time
    /// `t`, speed `omega`, with friction sign `lambda` (use
    /// [`GearMesh::friction_sign_average`] over the step). `unbalance` switches
    /// the rotating M e omega^2 term.
    #[allow(clippy::too_many_arguments)]
    pub fn force(
        &self,
        x: f64,
        y: f64,
        vx: f64,
        vy: f64,
        t: f64,
        omega: f64,
        lambda: f64,
        unbalance: bool,
    ) -> MeshForce {
        self.force_in(&self.geometry(), [x, y, vx, vy], t, omega, lambda, unbalance)
    }

    /// [`GearMesh::force`] at `[x, y, vx, vy]` with this gear's
    /// [`GearMesh::geometry`] computed once by the caller.
    #[inline]
    pub fn force_in(
        &self,
        geo: &MeshGeometry,
        [x, y, _vx, vy]: [f64; 4],
        t: f64,
        omega: f64,
        lambda: f64,
        unbalance: bool,
    ) -> MeshForce {
        let wm = self.mesh_omega(omega);
        let psi = wm * t + self.mesh_phase_rad;
        let (s, c) = super::trig::sin_cos(psi);
        let k = self.mesh_stiffness_n_per_m + self.mesh_stiffness_amplitude_n_per_m * s;
        let e = self.transmission_error_amplitude_m * s;
        let edot = self.transmission_error_amplitude_m * wm * c;
        let big_x = y + e;
        let big_xd = vy + edot;
        let (b, db) = self.backlash_in(geo, x, y);
        // f(X, b) and its gradient in (x, y).
        let (f, df) = if big_x > b {
            (big_x - b, [-db[0], 1.0 - db[1]])
        } else if big_x < -b {
            (big_x + b, [db[0], 1.0 + db[1]])
        } else {
            (0.0, [0.0, 0.0])
        };
        let cm = self.mesh_damping_ns_per_m;
        let fa = k * f + cm * big_xd;
        let dfa_du = [k * df[0], k * df[1]];
        let sign = match self.mesh_force {
            MeshForceSign::Restoring => -1.0,
            MeshForceSign::Paper => 1.0,
        };
        // The tooth friction slides in the sense of rotation.
        let mu = self.rotation.sign() * self.friction_coefficient;
        let mut out = MeshForce {
            mesh_force_n: fa,
            backlash_m: b,
            ..Default::default()
        };
        out.fy = sign * fa;
        out.fx = lambda * mu * fa;
        for col in 0..2 {
            out.k[1][col] = -sign * dfa_du[col];
            out.k[0][col] = -lambda * mu * dfa_du[col];
        }
        out.c[1][1] = -sign * cm;
        out.c[0][1] = -lambda * mu * cm;
        if unbalance {
            let (ux, uy) = self.unbalance().force(omega, t);
            out.fx += ux;
            out.fy += uy;
        }
        out
    }

    /// The gear's unbalance alone (Eq 17's `M e omega^2` term).
    pub fn unbalance(&self) -> Unbalance {
        Unbalance {
            node: self.node,
            mass_kg: self.mass_kg,
            eccentricity_m: self.eccentricity_m,
            rotation: self.rotation,
        }
    }
}

/// The fixed trigonometry of Eq 14: the pinion centre seen from the gear
/// centre `a_0 (cos phi, sin phi)`, the base-circle distance `a_0 cos
/// alpha_0` and `inv alpha_0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshGeometry {
    pub pinion_x_m: f64,
    pub pinion_y_m: f64,
    pub base_m: f64,
    pub involute_0: f64,
}

/// A rotating unbalance `M e omega^2 (sin omega t, -cos omega t)` on a node
/// (Eq 17; the mass at the bottom at t = 0, `omega t` becomes `-omega t` for
/// a cw machine). A force of time alone: no tangent. It is the gear's
/// unbalance in the mesh model, and the whole of the gear's force with
/// `gear.model = "unbalance"` (the rigid disk with its unbalance, the
/// linear-rotor benchmark and the ROSS comparison).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unbalance {
    pub node: super::NodeIndex,
    pub mass_kg: f64,
    pub eccentricity_m: f64,
    pub rotation: Rotation,
}

impl Unbalance {
    /// The force (x, y) [N] at speed `omega` [rad/s] and time `t` [s].
    ///
    /// ```
    /// use rotortwin_model::model::GearMesh;
    /// let u = GearMesh::example().unbalance();
    /// let w = 300.0 * std::f64::consts::PI / 30.0;
    /// // 113 kg x 2 mm x w^2 = 223.1 N, on -y at t = 0.
    /// let (fx, fy) = u.force(w, 0.0);
    /// assert!(fx.abs() < 1e-12 && (fy + 113.0 * 2e-3 * w * w).abs() < 1e-9);
    /// ```
    #[inline]
    pub fn force(&self, omega: f64, t: f64) -> (f64, f64) {
        let fe = self.mass_kg * self.eccentricity_m * omega * omega;
        let (so, co) = super::trig::sin_cos(self.rotation.sign() * omega * t);
        (fe * so, -fe * co)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table3() -> GearMesh {
        GearMesh::example()
    }

    const W300: f64 = 300.0 * std::f64::consts::PI / 30.0;

    /// Note: a0 = 300.72 mm; unbalance M e omega^2 = 223 N at 300 r/min;
    /// tooth mesh frequency 600 Hz.
    #[test]
    fn gear_geometry_and_unbalance_should_match_the_note() {
        let g = table3();
        assert!((g.centre_distance_m - 0.30072).abs() < 1e-5);
        let f = g.force(0.0, 0.0, 0.0, 0.0, 0.0, W300, 0.0, true);
        // At t = 0 only -M e w^2 on y (X = 0 lies inside the backlash), plus c_m e'.
        let edot = 2.2e-5 * 120.0 * W300;
        assert!((f.fy - (-113.0 * 2e-3 * W300 * W300 - 117.0 * edot)).abs() < 1e-9);
        assert!((113.0 * 2e-3 * W300 * W300 - 223.0).abs() < 0.5);
        assert!((g.mesh_omega(W300) / (2.0 * std::f64::consts::PI) - 600.0).abs() < 1e-9);
    }

    #[test]
    fn backlash_should_equal_b0_at_the_nominal_centre_distance_and_grow_with_it() {
        let g = table3();
        let (b, _) = g.backlash(0.0, 0.0);
        assert!((b - 10e-6).abs() < 1e-15);
        let (b2, _) = g.backlash(1e-4, 1e-4);
        assert!(b2 > b);
        // Closing the centres by more than the backlash allows clamps it at zero.
        let (b3, grad) = g.backlash(-1e-3, -1e-3);
        assert_eq!((b3, grad), (0.0, [0.0, 0.0]));
    }

    /// The backlash against Eq 14 written with the angle's own tan (the
    /// form before sin and tan were taken from the arccos' argument), and
    /// its gradient against central differences (h = 1e-9 m: truncation
    /// 1e-18 relative, rounding 1e-7 of the gradient).
    #[test]
    fn the_backlash_and_its_gradient_should_match_eq_14_and_finite_differences() {
        let g = table3();
        let (a0, al0) = (g.centre_distance_m, g.pressure_angle_rad);
        for (x, y) in [(1e-4, 1e-4), (2e-5, -3e-5), (3e-4, 0.0)] {
            let (b, grad) = g.backlash(x, y);
            let (bx, by) = (
                a0 * g.pinion_angle_rad.cos() + x,
                a0 * g.pinion_angle_rad.sin() + y,
            );
            let alp = (a0 * al0.cos() / bx.hypot(by)).acos();
            let eq14 = g.backlash_m + a0 * al0.cos() * (involute(alp) - involute(al0));
            assert!((b - eq14).abs() < 1e-15, "{b} vs {eq14}");
            let h = 1e-9;
            let fd = [
                (g.backlash(x + h, y).0 - g.backlash(x - h, y).0) / (2.0 * h),
                (g.backlash(x, y + h).0 - g.backlash(x, y - h).0) / (2.0 * h),
            ];
            for k in 0..2 {
                assert!(
                    (grad[k] - fd[k]).abs() < 1e-6 * grad[0].hypot(grad[1]),
                    "{grad:?} vs {fd:?}"
                );
            }
        }
    }

    #[test]
    fn mesh_force_should_be_restoring_outside_the_backlash_and_zero_inside() {
        let g = table3();
        let t = 0.0; // e(0) = 0, k = k_m
        let inside = g.force(0.0, 5e-6, 0.0, 0.0, t, 0.0, 0.0, false);
        assert_eq!(inside.fy, 0.0);
        let out = g.force(0.0, 30e-6, 0.0, 0.0, t, 0.0, 0.0, false);
        // The backlash itself grows with y (dynamic centre distance, Eq 14).
        let (b, _) = g.backlash(0.0, 30e-6);
        assert!(b > 10e-6);
        assert!((out.fy + 6.3e6 * (30e-6 - b)).abs() < 1e-9, "{}", out.fy);
        let mut paper = table3();
        paper.mesh_force = MeshForceSign::Paper;
        assert!(paper.force(0.0, 30e-6, 0.0, 0.0, t, 0.0, 0.0, false).fy > 0.0);
    }

    #[test]
    fn tangent_stiffness_and_damping_should_match_finite_differences() {
        let g = table3();
        let (x, y, vx, vy, t, lam) = (4e-5, -3.3e-5, 1e-3, -2e-3, 0.0123, 0.4);
        let f = g.force(x, y, vx, vy, t, W300, lam, true);
        let h = 1e-10;
        let d = |dx: f64, dy: f64, dvy: f64| g.force(x + dx, y + dy, vx, vy + dvy, t, W300, lam, true);
        let num_k = [
            [
                -(d(h, 0.0, 0.0).fx - d(-h, 0.0, 0.0).fx) / (2.0 * h),
                -(d(0.0, h, 0.0).fx - d(0.0, -h, 0.0).fx) / (2.0 * h),
            ],
            [
                -(d(h, 0.0, 0.0).fy - d(-h, 0.0, 0.0).fy) / (2.0 * h),
                -(d(0.0, h, 0.0).fy - d(0.0, -h, 0.0).fy) / (2.0 * h),
            ],
        ];
        for r in 0..2 {
            for c in 0..2 {
                assert!(
                    (f.k[r][c] - num_k[r][c]).abs() < 1e-4 * 6.3e6,
                    "k[{r}][{c}] {} vs {}",
                    f.k[r][c],
                    num_k[r][c]
                );
            }
        }
        let hv = 1e-6;
        let num_cyy = -(d(0.0, 0.0, hv).fy - d(0.0, 0.0, -hv).fy) / (2.0 * hv);
        let num_cxy = -(d(0.0, 0.0, hv).fx - d(0.0, 0.0, -hv).fx) / (2.0 * hv);
        assert!((f.c[1][1] - num_cyy).abs() < 1e-6 && (f.c[0][1] - num_cxy).abs() < 1e-6);
    }

    /// The step-averaged friction sign: exactly +-1 inside a half cycle, the
    /// fraction-weighted mean across a switch, and zero over a whole cycle.
    #[test]
    fn friction_sign_average_should_integrate_the_square_wave() {
        let pi = std::f64::consts::PI;
        assert!((GearMesh::friction_sign_average(0.1, 0.5) - 1.0).abs() < 1e-12);
        assert!((GearMesh::friction_sign_average(pi + 0.1, pi + 0.5) + 1.0).abs() < 1e-12);
        // 0.2 rad before the switch, 0.6 rad after: (0.2 - 0.6) / 0.8 = -0.5.
        assert!((GearMesh::friction_sign_average(pi - 0.2, pi + 0.6) + 0.5).abs() < 1e-12);
        assert!(GearMesh::friction_sign_average(0.3, 0.3 + 2.0 * pi).abs() < 1e-12);
        assert!((GearMesh::friction_sign_average(7.0 * pi - 0.1, 7.0 * pi + 0.1)).abs() < 1e-9);
        // Negative phases and exact multiples of 2 pi (the floor by truncation
        // rounds toward minus infinity there too), and a phase of a week.
        assert!((GearMesh::friction_sign_average(-0.5, -0.1) + 1.0).abs() < 1e-12);
        assert!((GearMesh::friction_sign_average(-2.0 * pi + 0.1, -2.0 * pi + 0.5) - 1.0).abs() < 1e-12);
        assert_eq!(GearMesh::friction_sign_average(-2.0 * pi, -2.0 * pi), 1.0);
        assert_eq!(GearMesh::friction_sign_average(-1e-9, -1e-9), -1.0);
        let week = 3770.0 * 604_800.0;
        let r = GearMesh::friction_sign_average(week, week);
        assert_eq!(r, if week.rem_euclid(2.0 * pi) < pi { 1.0 } else { -1.0 });
    }
}
