//! Ring-die extrusion force (paper section 2.3, Eqs 18-24), with the
//! interpretation note's readings as defaults and the printed ones as options.
//!
//! For one roller whose centre lies at distance `e` from the die centre, with
//! theta measured from the nip (the point of smallest gap):
//! - gap (Eq 18, physical form) `g = r_h - e cos theta - sqrt(r_r^2 - e^2 sin^2 theta)`;
//! - density ratio `gamma = h / (g - d)`; theta_max is where gamma = 1;
//! - pressure (Eqs 19-20) `P' = lambda exp(k (gamma - 1)) r_h / (r_h - d)`,
//!   capped at the plateau P_t (where material flows into the die holes) for
//!   `pressure_law = "plateau"`; theta_t is where P' reaches P_t (Eq 22);
//! - resultant (Eq 21) over the compression zone 0 <= theta <= theta_max:
//!   `F_cx = int b r_h P_t cos + int b (r_h - d) P' cos`, likewise `F_cy` with sin
//!   (the plateau part is integrated exactly, `P_t b r_h sin theta_t`, where the
//!   paper writes the chord `P_t b r_h theta_t cos(theta_t / 2)`; they differ by
//!   0.1 % of the force here);
//! - friction (Eq 23) `F_hx = F_cx + mu F_cy`, `F_hy = F_cy + mu F_cx`.
//!
//! The local frame has x toward the nip (n, the unit vector from the die
//! centre to the roller centre) and y upstream of it: 90 deg against the
//! sense of rotation, `t = s (n_y, -n_x)` with s = +1 for a ccw machine (spin
//! about +z) and -1 for cw. The die surface at the nip moves along -t, so
//! material is drawn in from the +t side: that is where the compression zone
//! 0 <= theta <= theta_max lies, and the friction of Eq 23 (`+mu F_cx` along
//! t) opposes the die surface's motion, taking power out of it. The force on
//! the die points toward the nip (`force_direction = "toward-nip"`), so a die
//! displacement toward the nip opens the gap and limits the force: the dynamic
//! eccentricity (Eq 24) is the exact distance between the fixed roller centre
//! and the displaced die centre.

use crate::machine::{DieForceDirection, GapForm, PressureLaw, Rotation};

/// Die and roller data in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct Die {
    pub node: super::NodeIndex,
    pub eccentricity_m: f64,
    pub inner_radius_m: f64,
    pub roller_radius_m: f64,
    pub compressed_thickness_m: f64,
    pub feed_thickness_m: f64,
    pub width_m: f64,
    pub pressure_coefficient_pa: f64,
    pub pressure_exponent: f64,
    pub pressure_law: PressureLaw,
    pub plateau_pressure_pa: f64,
    pub friction_coefficient: f64,
    pub gap_form: GapForm,
    pub force_direction: DieForceDirection,
    /// Direction from the die centre to each roller (its nip) [rad], from +x toward +y.
    pub roller_angles_rad: Vec<f64>,
    /// Process damping at the die node, x and y [N s/m].
    pub process_damping_ns_per_m: f64,
    /// Sense of rotation: it decides which side of the nip is upstream.
    pub rotation: Rotation,
}

/// Force on the die in its local frame (x toward the nip) and its derivative
/// with respect to the eccentricity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LocalForce {
    /// F_hx, F_hy of Eq 23 [N].
    pub fx: f64,
    pub fy: f64,
    /// d F_hx / d e, d F_hy / d e [N/m].
    pub dfx_de: f64,
    pub dfy_de: f64,
    pub theta_t_rad: f64,
    pub theta_max_rad: f64,
}

/// Force on the die node in the global frame with the tangent stiffness
/// `K = -dF/du` (not symmetric: the friction part is circulatory).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DieForce {
    pub fx: f64,
    pub fy: f64,
    /// K[row][col] with rows (fx, fy) and columns (u_x, u_y).
    pub k: [[f64; 2]; 2],
}

/// 24-point Gauss-Legendre nodes and weights on [-1, 1] (positive half).
#[allow(clippy::excessive_precision)] // tabulated values, kept as published
const GL_X: [f64; 12] = [
    0.064_056_892_862_605_63,
    0.191_118_867_473_616_3,
    0.315_042_679_696_163_4,
    0.433_793_507_626_045_1,
    0.545_421_471_388_839_5,
    0.648_093_651_936_975_6,
    0.740_124_191_578_554_4,
    0.820_001_985_973_902_9,
    0.886_415_527_004_401_0,
    0.938_274_552_002_732_8,
    0.974_728_555_971_309_5,
    0.995_187_219_997_021_4,
];
#[allow(clippy::excessive_precision)]
const GL_W: [f64; 12] = [
    0.127_938_195_346_752_2,
    0.125_837_456_346_828_3,
    0.121_670_472_927_803_4,
    0.115_505_668_053_725_6,
    0.107_444_270_115_965_6,
    0.097_618_652_104_113_9,
    0.086_190_161_531_953_3,
    0.073_346_481_411_080_3,
    0.059_298_584_915_436_8,
    0.044_277_438_817_419_8,
    0.028_531_388_628_933_7,
    0.012_341_229_799_987_2,
];

impl Die {
    /// The paper's die and one roller (section 2.3, with the note's 50 MPa plateau),
    /// at node 19.
    ///
    /// ```
    /// use rotortwin_model::model::Die;
    /// let d = Die::example();
    /// // Nip gap r_h - e - r_r = 0.21 - 0.1 - 0.103 m = 7 mm.
    /// assert!((d.gap(0.0, 0.1) - 0.007).abs() < 1e-12);
    /// // The compression zone ends where the density ratio is 1.
    /// let lf = d.local_force(0.1);
    /// assert!((d.density_ratio(lf.theta_max_rad, 0.1) - 1.0).abs() < 1e-9);
    /// ```
    pub fn example() -> Die {
        Die {
            node: super::NodeIndex::from_paper(19).expect("node 19"),
            eccentricity_m: 0.1,
            inner_radius_m: 0.21,
            roller_radius_m: 0.103,
            compressed_thickness_m: 0.004,
            feed_thickness_m: 0.02,
            width_m: 0.12,
            pressure_coefficient_pa: 1e4,
            pressure_exponent: 3.0,
            pressure_law: PressureLaw::Plateau,
            plateau_pressure_pa: 50e6,
            friction_coefficient: 0.3,
            gap_form: GapForm::Physical,
            force_direction: DieForceDirection::TowardNip,
            roller_angles_rad: vec![std::f64::consts::PI],
            process_damping_ns_per_m: 0.0,
            rotation: Rotation::Ccw,
        }
    }

    /// The upstream tangent `t = s (n_y, -n_x)` at a nip in direction `n`
    /// (module docs): the side the compression zone and the friction are on.
    pub fn upstream(&self, n: [f64; 2]) -> [f64; 2] {
        let s = self.rotation.sign();
        [s * n[1], -s * n[0]]
    }

    /// Velocity of the die surface at the nip in direction `n` [m/s] at shaft
    /// speed `omega` [rad/s] (the die spinning about its centre): `-t omega r_h`.
    pub fn surface_velocity(&self, n: [f64; 2], omega: f64) -> [f64; 2] {
        let t = self.upstream(n);
        [
            -t[0] * omega * self.inner_radius_m,
            -t[1] * omega * self.inner_radius_m,
        ]
    }

    /// Gap between roller and die at angle `theta` from the nip, eccentricity `e`.
    pub fn gap(&self, theta: f64, e: f64) -> f64 {
        let (s, c) = theta.sin_cos();
        let root = (self.roller_radius_m.powi(2) - e * e * s * s).max(0.0).sqrt();
        match self.gap_form {
            GapForm::Physical => self.inner_radius_m - e * c - root,
            GapForm::Paper => self.inner_radius_m + e * c - root,
        }
    }

    /// (dg/dtheta, dg/de) of the gap.
    fn gap_derivatives(&self, theta: f64, e: f64) -> (f64, f64) {
        let (s, c) = theta.sin_cos();
        let root = (self.roller_radius_m.powi(2) - e * e * s * s).max(1e-300).sqrt();
        let sign = match self.gap_form {
            GapForm::Physical => 1.0,
            GapForm::Paper => -1.0,
        };
        let dth = sign * e * s + e * e * s * c / root;
        let de = -sign * c + e * s * s / root;
        (dth, de)
    }

    /// Density ratio gamma(theta) = h / (g - d) (Eq 18).
    pub fn density_ratio(&self, theta: f64, e: f64) -> f64 {
        self.feed_thickness_m / (self.gap(theta, e) - self.compressed_thickness_m)
    }

    /// Angle where the gap equals `g` (cosine law, the inverse of Eq 18, as in Eq 22),
    /// for the physical gap form; None when no angle has that gap.
    fn angle_for_gap(&self, g: f64, e: f64) -> Option<f64> {
        match self.gap_form {
            GapForm::Physical => {
                let a = self.inner_radius_m - g;
                let c = (a * a + e * e - self.roller_radius_m.powi(2)) / (2.0 * a * e);
                if c > 1.0 {
                    None
                } else {
                    Some(c.max(-1.0).acos())
                }
            }
            GapForm::Paper => {
                // Monotonic search on [0, pi/2]: the printed form has no closed inverse we rely on.
                let f = |t: f64| self.gap(t, e) - g;
                let (mut lo, mut hi) = (0.0, std::f64::consts::FRAC_PI_2);
                if f(lo).signum() == f(hi).signum() {
                    return None;
                }
                for _ in 0..80 {
                    let m = 0.5 * (lo + hi);
                    if f(m).signum() == f(lo).signum() {
                        lo = m;
                    } else {
                        hi = m;
                    }
                }
                Some(0.5 * (lo + hi))
            }
        }
    }

    /// Corrected surface pressure P'(theta) (Eqs 19-20), uncapped.
    fn pressure(&self, gamma: f64) -> f64 {
        self.pressure_coefficient_pa * (self.pressure_exponent * (gamma - 1.0)).exp() * self.inner_radius_m
            / (self.inner_radius_m - self.compressed_thickness_m)
    }

    /// The resultant of Eqs 21 and 23 in the local frame at eccentricity `e`.
    pub fn local_force(&self, e: f64) -> LocalForce {
        let (d, h) = (self.compressed_thickness_m, self.feed_thickness_m);
        // theta_max: gamma = 1, i.e. g = d + h. No contact if the nip gap exceeds that.
        let Some(th_max) = self.angle_for_gap(d + h, e) else {
            return LocalForce::default();
        };
        let th_t = self.plateau_end(e, th_max);
        let mut r = self.exponential_zone(e, th_t, th_max);
        // The same test as the quadrature's (`half > 0`), to the bit.
        if 0.5 * (th_max - th_t) > 0.0 {
            self.add_moving_limits(e, th_t, th_max, &mut r);
        }
        if self.pressure_law == PressureLaw::Plateau && th_t > 0.0 {
            self.add_plateau_zone(e, th_t, &mut r);
        }
        let [fx, fy, dfx, dfy] = r;
        let mu = self.friction_coefficient;
        LocalForce {
            fx: fx + mu * fy,
            fy: fy + mu * fx,
            dfx_de: dfx + mu * dfy,
            dfy_de: dfy + mu * dfx,
            theta_t_rad: th_t,
            theta_max_rad: th_max,
        }
    }

    /// theta_t, where P' reaches the plateau P_t (Eq 22, gamma_t where P' = P_t):
    /// 0 if P' never reaches P_t or without a plateau, theta_max if it is reached at once.
    #[inline]
    fn plateau_end(&self, e: f64, th_max: f64) -> f64 {
        let (d, h, rh) = (
            self.compressed_thickness_m,
            self.feed_thickness_m,
            self.inner_radius_m,
        );
        if self.pressure_law != PressureLaw::Plateau {
            return 0.0;
        }
        let gt = ((self.plateau_pressure_pa * (rh - d) / rh) / self.pressure_coefficient_pa).ln()
            / self.pressure_exponent
            + 1.0;
        if gt <= 1.0 {
            th_max
        } else {
            self.angle_for_gap(d + h / gt, e).unwrap_or(0.0).min(th_max)
        }
    }

    /// (F_cx, F_cy, dF_cx/de, dF_cy/de) of the exponential zone [th_t, th_max]
    /// by 24-point Gauss-Legendre, with dP'/de inside the integral.
    #[inline]
    fn exponential_zone(&self, e: f64, th_t: f64, th_max: f64) -> [f64; 4] {
        let (d, h) = (self.compressed_thickness_m, self.feed_thickness_m);
        let (mut fx, mut fy, mut dfx, mut dfy) = (0.0, 0.0, 0.0, 0.0);
        let half = 0.5 * (th_max - th_t);
        let mid = 0.5 * (th_max + th_t);
        let c_exp = self.exponential_factor();
        if half > 0.0 {
            for i in 0..24 {
                let (x, w) = if i < 12 {
                    (-GL_X[11 - i], GL_W[11 - i])
                } else {
                    (GL_X[i - 12], GL_W[i - 12])
                };
                let th = mid + half * x;
                // Gap and dg/de with one sin_cos and one sqrt (the hot loop of the die force).
                let (s, c) = th.sin_cos();
                let root = (self.roller_radius_m.powi(2) - e * e * s * s).max(1e-300).sqrt();
                let (g, dg_de) = match self.gap_form {
                    GapForm::Physical => (self.inner_radius_m - e * c - root, -c + e * s * s / root),
                    GapForm::Paper => (self.inner_radius_m + e * c - root, c + e * s * s / root),
                };
                let gamma = h / (g - d);
                let p = self.pressure(gamma);
                let dgamma_de = -gamma * gamma / h * dg_de;
                let dp_de = p * self.pressure_exponent * dgamma_de;
                let ww = w * half * c_exp;
                fx += ww * p * c;
                fy += ww * p * s;
                dfx += ww * dp_de * c;
                dfy += ww * dp_de * s;
            }
        }
        [fx, fy, dfx, dfy]
    }

    /// b (r_h - d), the factor of P' in the exponential zone's integrand.
    #[inline]
    fn exponential_factor(&self) -> f64 {
        self.width_m * (self.inner_radius_m - self.compressed_thickness_m)
    }

    /// d theta / d e along a line of constant gap through `th` (implicit function).
    #[inline]
    fn limit_rate(&self, th: f64, e: f64) -> f64 {
        let (dg_dth, dg_de) = self.gap_derivatives(th, e);
        if dg_dth.abs() > 1e-300 {
            -dg_de / dg_dth
        } else {
            0.0
        }
    }

    /// The exponential zone's moving limits (Leibniz):
    /// d/de int_{t}^{m} f = f(m) m' - f(t) t' + int df/de; adds the first two terms.
    #[inline]
    fn add_moving_limits(&self, e: f64, th_t: f64, th_max: f64, r: &mut [f64; 4]) {
        let (d, h) = (self.compressed_thickness_m, self.feed_thickness_m);
        let c_exp = self.exponential_factor();
        let pm = self.pressure(1.0);
        let dm = self.limit_rate(th_max, e);
        r[2] += c_exp * pm * th_max.cos() * dm;
        r[3] += c_exp * pm * th_max.sin() * dm;
        let pt = self.pressure(h / (self.gap(th_t, e) - d));
        let dt = if th_t > 0.0 { self.limit_rate(th_t, e) } else { 0.0 };
        r[2] -= c_exp * pt * th_t.cos() * dt;
        r[3] -= c_exp * pt * th_t.sin() * dt;
    }

    /// Plateau zone [0, th_t]: exact integral of b r_h P_t (cos, sin), and its
    /// derivative through the moving limit th_t.
    #[inline]
    fn add_plateau_zone(&self, e: f64, th_t: f64, r: &mut [f64; 4]) {
        let pt = self.plateau_pressure_pa * self.width_m * self.inner_radius_m;
        let dt = self.limit_rate(th_t, e);
        r[0] += pt * th_t.sin();
        r[1] += pt * (1.0 - th_t.cos());
        r[2] += pt * th_t.cos() * dt;
        r[3] += pt * th_t.sin() * dt;
    }

    /// Force of all rollers on the die node displaced by (ux, uy), with its
    /// tangent stiffness; `scale` multiplies the force (load stepping).
    pub fn force(&self, ux: f64, uy: f64) -> DieForce {
        self.force_with(ux, uy, |e| self.local_force(e))
    }

    /// [`Die::force`] with the local resultant supplied by `local` (for
    /// example a [`DieTable`]).
    pub fn force_with(&self, ux: f64, uy: f64, local: impl Fn(f64) -> LocalForce) -> DieForce {
        self.force_in(self.roller_angles_rad.iter().map(|a| a.sin_cos()), ux, uy, local)
    }

    /// (sin, cos) of each roller's direction, for [`Die::force_in`].
    pub fn roller_directions(&self) -> Vec<(f64, f64)> {
        self.roller_angles_rad.iter().map(|a| a.sin_cos()).collect()
    }

    /// [`Die::force_with`] with the rollers' directions given as (sin, cos)
    /// ([`Die::roller_directions`], computed once by the caller: the fast
    /// integrator saves a `sin_cos` a roller and a step).
    #[inline]
    pub fn force_in(
        &self,
        directions: impl IntoIterator<Item = (f64, f64)>,
        ux: f64,
        uy: f64,
        local: impl Fn(f64) -> LocalForce,
    ) -> DieForce {
        let mut out = DieForce::default();
        for sc in directions {
            let (f, k) = match self.force_direction {
                DieForceDirection::TowardNip => match self.roller_toward_nip(sc, ux, uy, &local) {
                    Some(fk) => fk,
                    None => continue,
                },
                DieForceDirection::Paper => self.roller_as_printed(sc, ux, uy, &local),
            };
            out.fx += f[0];
            out.fy += f[1];
            for r in 0..2 {
                for c in 0..2 {
                    out.k[r][c] -= k[r][c];
                }
            }
        }
        out
    }

    /// Force of the roller at `phi` and its derivative dF/du toward the nip:
    /// the roller centre is fixed in space, the die centre moves by u. None
    /// when the centres coincide.
    #[inline]
    fn roller_toward_nip(
        &self,
        (sp, cp): (f64, f64),
        ux: f64,
        uy: f64,
        local: &impl Fn(f64) -> LocalForce,
    ) -> Option<([f64; 2], [[f64; 2]; 2])> {
        let (rx, ry) = (self.eccentricity_m * cp, self.eccentricity_m * sp);
        let (dx, dy) = (rx - ux, ry - uy);
        // Not hypot: e is ~0.1 m, far from overflow.
        let e = (dx * dx + dy * dy).sqrt();
        if e <= 0.0 {
            return None;
        }
        let n = [dx / e, dy / e];
        let t = self.upstream(n);
        let s = self.rotation.sign();
        let lf = local(e);
        let f = [lf.fx * n[0] + lf.fy * t[0], lf.fx * n[1] + lf.fy * t[1]];
        // dF/du = -(dFn/de) n n^T - (dFt/de) t n^T + Fn dn/du + Ft dt/du,
        // with de/du = -n, dn/du = -(I - n n^T)/e, dt/du = s R(-90) dn/du.
        let dn = |r: usize, c: usize| -(id_of(r, c) - n[r] * n[c]) / e;
        let mut dfdu = [[0.0; 2]; 2];
        for r in 0..2 {
            for c in 0..2 {
                let dn_rc = dn(r, c);
                // t = s (n_y, -n_x): dt_x/du_c = s dn_y/du_c, dt_y/du_c = -s dn_x/du_c.
                let dt_rc = if r == 0 { s * dn(1, c) } else { -s * dn(0, c) };
                dfdu[r][c] =
                    -lf.dfx_de * n[r] * n[c] - lf.dfy_de * t[r] * n[c] + lf.fx * dn_rc + lf.fy * dt_rc;
            }
        }
        Some((f, dfdu))
    }

    /// Force of the roller at `phi` and dF/du by Eq 24 as printed:
    /// e' = sqrt(e^2 + y^2) + x, force along the roller axis of the
    /// undisplaced die, pointing away from the nip side as printed.
    #[inline]
    fn roller_as_printed(
        &self,
        (s, c): (f64, f64),
        ux: f64,
        uy: f64,
        local: &impl Fn(f64) -> LocalForce,
    ) -> ([f64; 2], [[f64; 2]; 2]) {
        // Displacements in the roller frame.
        let xl = ux * c + uy * s;
        let yl = -ux * s + uy * c;
        let root = (self.eccentricity_m.powi(2) + yl * yl).sqrt();
        let e = root + xl;
        let lf = local(e);
        let de_dxl = 1.0;
        let de_dyl = yl / root;
        // The printed model pushes the die along +x of the roller frame; its
        // tangential part lies upstream, as in the toward-nip model.
        let [tx, ty] = self.upstream([c, s]);
        let f = [lf.fx * c + lf.fy * tx, lf.fx * s + lf.fy * ty];
        let de_du = [de_dxl * c - de_dyl * s, de_dxl * s + de_dyl * c];
        let mut dfdu = [[0.0; 2]; 2];
        for col in 0..2 {
            dfdu[0][col] = (lf.dfx_de * c + lf.dfy_de * tx) * de_du[col];
            dfdu[1][col] = (lf.dfx_de * s + lf.dfy_de * ty) * de_du[col];
        }
        (f, dfdu)
    }
}

/// The local resultant tabulated against the eccentricity, interpolated by
/// cubic Hermite polynomials from the exact values and derivatives at the
/// nodes; outside the table it falls back to the exact evaluation. With a
/// 1 um spacing the interpolation error is below 1e-9 of the force (tested), and
/// the derivative of the interpolant is used as the tangent, so Newton sees a
/// consistent linearisation. A node is computed the first time a lookup needs
/// it (a run visits a few dozen of the 10 001 nodes over +-5 mm): the values
/// are the same as if all were computed up front, without the ~8 ms that
/// costs at every run.
#[derive(Debug)]
pub struct DieTable {
    die: Die,
    e0: f64,
    h: f64,
    /// (fx, fy, dfx/de, dfy/de) at e0 + i h, each computed on first use.
    nodes: Vec<std::sync::OnceLock<[f64; 4]>>,
}

impl Clone for DieTable {
    fn clone(&self) -> Self {
        DieTable {
            die: self.die.clone(),
            e0: self.e0,
            h: self.h,
            nodes: self
                .nodes
                .iter()
                .map(|c| {
                    let n = std::sync::OnceLock::new();
                    if let Some(v) = c.get() {
                        let _ = n.set(*v);
                    }
                    n
                })
                .collect(),
        }
    }
}

impl DieTable {
    /// Tabulates `die` on [e_min, e_max] with spacing `h` [m].
    pub fn new(die: &Die, e_min: f64, e_max: f64, h: f64) -> DieTable {
        let n = ((e_max - e_min) / h).ceil().max(1.0) as usize + 1;
        DieTable {
            die: die.clone(),
            e0: e_min,
            h,
            nodes: (0..n).map(|_| std::sync::OnceLock::new()).collect(),
        }
    }

    fn node(&self, i: usize) -> &[f64; 4] {
        self.nodes[i].get_or_init(|| {
            let lf = self.die.local_force(self.e0 + i as f64 * self.h);
            [lf.fx, lf.fy, lf.dfx_de, lf.dfy_de]
        })
    }

    /// Interpolated resultant at `e`, or None outside the table.
    pub fn get(&self, e: f64) -> Option<LocalForce> {
        let x = (e - self.e0) / self.h;
        if x.is_nan() || x < 0.0 || x >= (self.nodes.len() - 1) as f64 {
            return None;
        }
        let i = x as usize;
        let t = x - i as f64;
        let (a, b) = (self.node(i), self.node(i + 1));
        let h = self.h;
        let (t2, t3) = (t * t, t * t * t);
        let (h00, h10, h01, h11) = (
            2.0 * t3 - 3.0 * t2 + 1.0,
            t3 - 2.0 * t2 + t,
            -2.0 * t3 + 3.0 * t2,
            t3 - t2,
        );
        let (d00, d10, d01, d11) = (
            6.0 * t2 - 6.0 * t,
            3.0 * t2 - 4.0 * t + 1.0,
            -6.0 * t2 + 6.0 * t,
            3.0 * t2 - 2.0 * t,
        );
        let val = |k: usize| h00 * a[k] + h10 * h * a[k + 2] + h01 * b[k] + h11 * h * b[k + 2];
        let der = |k: usize| (d00 * a[k] + d01 * b[k]) / h + d10 * a[k + 2] + d11 * b[k + 2];
        Some(LocalForce {
            fx: val(0),
            fy: val(1),
            dfx_de: der(0),
            dfy_de: der(1),
            theta_t_rad: f64::NAN,
            theta_max_rad: f64::NAN,
        })
    }
}

fn id_of(r: usize, c: usize) -> f64 {
    if r == c {
        1.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests;
