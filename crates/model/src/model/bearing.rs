//! Bearing models: linear support and the deep-groove ball bearing of the
//! paper's Eqs 4-9 (Hertz contact with radial clearance, balls carried by the cage).

use super::NodeIndex;
use crate::machine::Rotation;

/// Geometry and support data of one bearing, SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct Bearing {
    /// The paper's 1-based bearing number.
    pub number: usize,
    pub node: NodeIndex,
    pub designation: String,
    /// k_i [N/m], c_i [N s/m]: pedestal-to-ground (series model) or node-to-ground (linear model).
    pub stiffness_n_per_m: f64,
    pub damping_ns_per_m: f64,
    pub pedestal_mass_kg: f64,
    pub contact: HertzContact,
    /// Ball 1 at t = 0: its angle from the bottom (-y) in the sense of rotation [rad].
    pub ball_angle_rad: f64,
    /// Sense of rotation: the cage turns with the shaft.
    pub rotation: Rotation,
}

/// Hertz ball contact with clearance (Eqs 4-9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HertzContact {
    pub ball_count: u32,
    /// C_b [N/m^n].
    pub contact_stiffness: f64,
    /// n = 3/2 for point contact.
    pub exponent: f64,
    /// gamma_0 [m].
    pub clearance_m: f64,
    /// R_b: outer race (inner radius of the outer ring) [m].
    pub outer_race_radius_m: f64,
    /// r: inner race (outer radius of the inner ring) [m].
    pub inner_race_radius_m: f64,
}

/// Force that the bearing exerts on the shaft, and its tangent stiffness
/// `K = -d f / d u` (symmetric, positive semi-definite).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactForce {
    pub fx: f64,
    pub fy: f64,
    pub kxx: f64,
    pub kxy: f64,
    pub kyy: f64,
    /// Number of balls in contact.
    pub loaded_balls: u32,
}

impl Bearing {
    /// Bearing 1 of the paper (6412, 19 balls) at node 2 on its pedestal.
    ///
    /// ```
    /// use rotortwin_model::model::Bearing;
    /// let b = Bearing::example();
    /// // Inside the clearance no ball is loaded; beyond it the force pushes back.
    /// assert_eq!(b.contact.force(5e-6, 0.0, 0.0).loaded_balls, 0);
    /// assert!(b.contact.force(50e-6, 0.0, 0.0).fx < 0.0);
    /// ```
    pub fn example() -> Bearing {
        Bearing {
            number: 1,
            node: NodeIndex::from_paper(2).expect("node 2"),
            designation: "6412".into(),
            stiffness_n_per_m: 1e8,
            damping_ns_per_m: 2e3,
            pedestal_mass_kg: 20.0,
            contact: HertzContact::example(),
            ball_angle_rad: std::f64::consts::FRAC_PI_2,
            rotation: Rotation::Ccw,
        }
    }

    /// Angle of ball 1 from +x toward +y at time `t` and shaft speed `omega`
    /// [rad/s]: it starts `ball_angle_rad` from the bottom of the bearing in the
    /// sense of rotation and turns with the cage (Eq 6) in that sense. A
    /// mirror image of the machine (x -> -x, the other sense) gives the mirror
    /// image of the ball set.
    ///
    /// ```
    /// use rotortwin_model::machine::Rotation;
    /// use rotortwin_model::model::Bearing;
    /// let mut b = Bearing::example();
    /// // 90 deg from the bottom, ccw: ball 1 starts on +x.
    /// assert!(b.cage_angle(0.0, 0.0).abs() < 1e-15);
    /// b.rotation = Rotation::Cw;
    /// // ... and on -x for the mirror-image (cw) machine.
    /// assert!((b.cage_angle(0.0, 0.0).cos() + 1.0).abs() < 1e-15);
    /// ```
    pub fn cage_angle(&self, omega: f64, t: f64) -> f64 {
        -std::f64::consts::FRAC_PI_2
            + self.rotation.sign() * (self.ball_angle_rad + self.contact.cage_speed(omega) * t)
    }
}

impl HertzContact {
    /// The contact of the 6412 bearing (Table 2): 19 balls, C_b = 8.05e9 N/m^1.5,
    /// 10 um clearance.
    ///
    /// ```
    /// use rotortwin_model::model::HertzContact;
    /// let c = HertzContact::example();
    /// // Reference figure: 8.19e3 N at 50 um (1 %).
    /// let f = c.force(50e-6, 0.0, 0.0);
    /// assert!((f.fx.hypot(f.fy) / 8.19e3 - 1.0).abs() < 0.01);
    /// // Cage speed omega r / (R_b + r) (Eq 6).
    /// assert!((c.cage_speed(1.0) - 40.65 / (55.55 + 40.65)).abs() < 1e-15);
    /// ```
    pub fn example() -> HertzContact {
        HertzContact {
            ball_count: 19,
            contact_stiffness: 8.05e9,
            exponent: 1.5,
            clearance_m: 10e-6,
            outer_race_radius_m: 55.55e-3,
            inner_race_radius_m: 40.65e-3,
        }
    }

    /// Cage angular speed for an inner-ring speed (Eq 6): omega_cage = omega r / (R_b + r).
    pub fn cage_speed(&self, omega_inner: f64) -> f64 {
        omega_inner * self.inner_race_radius_m / (self.outer_race_radius_m + self.inner_race_radius_m)
    }

    /// Varying-compliance frequency N_b * f_cage [Hz] at shaft speed `omega` [rad/s].
    pub fn varying_compliance_hz(&self, omega: f64) -> f64 {
        self.ball_count as f64 * self.cage_speed(omega) / (2.0 * std::f64::consts::PI)
    }

    /// Contact force for the relative displacement (dx, dy) of the inner ring
    /// with respect to the outer ring, with the cage at angle `cage_angle` (Eq 5).
    pub fn force(&self, dx: f64, dy: f64, cage_angle: f64) -> ContactForce {
        self.force_with_pitch(dx, dy, cage_angle, self.pitch_sin_cos())
    }

    /// (sin, cos) of the angle between neighbouring balls, `2 pi / Z`.
    pub fn pitch_sin_cos(&self) -> (f64, f64) {
        (2.0 * std::f64::consts::PI / self.ball_count as f64).sin_cos()
    }

    /// [`HertzContact::force`] with the ball pitch's (sin, cos) given
    /// ([`HertzContact::pitch_sin_cos`], computed once by the caller; the
    /// fast integrator saves a `sin_cos` a bearing and a step). A
    /// branch-free loop over every ball in lanes of four (tabulated ball
    /// angles) was tried: 12 % more instructions a step (callgrind), since
    /// it takes the square root of every ball, loaded or not.
    #[inline]
    pub fn force_with_pitch(&self, dx: f64, dy: f64, cage_angle: f64, (ss, cs): (f64, f64)) -> ContactForce {
        let nb = self.ball_count as usize;
        let n = self.exponent;
        let hertz = (n - 1.5).abs() < 1e-15;
        let mut out = ContactForce::default();
        // Ball angles by rotation: (c, s) of ball j+1 = (c, s) of ball j
        // turned by the pitch. One sin_cos a call instead of one a ball; the
        // rounding over 25 balls is ~1e-15.
        let (mut s, mut c) = super::trig::sin_cos(cage_angle);
        for _ in 0..nb {
            let delta = dx * c + dy * s - self.clearance_m;
            if delta > 0.0 {
                let dn1 = if hertz { delta.sqrt() } else { delta.powf(n - 1.0) };
                let fj = self.contact_stiffness * dn1 * delta;
                let kj = n * self.contact_stiffness * dn1;
                out.fx -= fj * c;
                out.fy -= fj * s;
                out.kxx += kj * c * c;
                out.kxy += kj * c * s;
                out.kyy += kj * s * s;
                out.loaded_balls += 1;
            }
            let c2 = c * cs - s * ss;
            s = s * cs + c * ss;
            c = c2;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table2(balls: u32) -> HertzContact {
        HertzContact {
            ball_count: balls,
            contact_stiffness: 8.05e9,
            exponent: 1.5,
            clearance_m: 10e-6,
            outer_race_radius_m: if balls == 19 { 55.55e-3 } else { 79e-3 },
            inner_race_radius_m: if balls == 19 { 40.65e-3 } else { 62.4e-3 },
        }
    }

    /// The ball loop (angles by rotation from the cage angle) against a sum
    /// over every ball with its own sin/cos (the definition, Eq 5), at 2000 random displacements (inside
    /// and outside the clearance, every direction) and cage angles, for
    /// 19 and 25 balls: force within 1e-12 of its scale, tangent within 1e-7.
    #[test]
    fn the_rotated_ball_angles_should_give_the_sum_over_every_ball() {
        let mut seed = 7u64;
        let mut rnd = || crate::rng::uniform(&mut seed);
        for balls in [19, 25] {
            let h = table2(balls);
            for _ in 0..1000 {
                let r = 60e-6 * rnd();
                let th = 2.0 * std::f64::consts::PI * (rnd() - 0.5) * 3.0;
                let cage = 20.0 * (rnd() - 0.5);
                let (dx, dy) = (r * th.cos(), r * th.sin());
                let f = h.force(dx, dy, cage);
                let (mut fx, mut fy, mut kxx, mut kxy, mut kyy, mut loaded) = (0.0, 0.0, 0.0, 0.0, 0.0, 0);
                for j in 0..balls {
                    let a = cage + 2.0 * std::f64::consts::PI * j as f64 / balls as f64;
                    let d = dx * a.cos() + dy * a.sin() - h.clearance_m;
                    if d > 0.0 {
                        let fj = h.contact_stiffness * d.powf(1.5);
                        let kj = 1.5 * h.contact_stiffness * d.sqrt();
                        fx -= fj * a.cos();
                        fy -= fj * a.sin();
                        kxx += kj * a.cos() * a.cos();
                        kxy += kj * a.cos() * a.sin();
                        kyy += kj * a.sin() * a.sin();
                        loaded += 1;
                    }
                }
                let fs = fx.hypot(fy).max(1.0);
                let ks = kxx.abs().max(kyy.abs()).max(1.0);
                assert!(
                    (f.fx - fx).abs() < 1e-12 * fs && (f.fy - fy).abs() < 1e-12 * fs,
                    "{balls} {r} {th} {cage}"
                );
                // The tangent 1.5 C_b delta^1/2 has an infinite slope at first contact:
                // a rounding of 1e-21 m in delta there moves it by C_b 3e-11 = 0.4 N/m,
                // hence 1e-7 of the scale (about 1e8 N/m) for the tangent.
                assert!(
                    (f.kxx - kxx).abs() < 1e-7 * ks
                        && (f.kxy - kxy).abs() < 1e-7 * ks
                        && (f.kyy - kyy).abs() < 1e-7 * ks
                );
                // A ball at the edge of contact carries ~0 force either way; the counts may differ only there.
                assert!(
                    (f.loaded_balls as i64 - loaded).abs() <= 1,
                    "{balls}: {} vs {loaded}",
                    f.loaded_balls
                );
            }
        }
    }

    /// Interpretation note, reference figures: 8.19e3 N (19 balls) and
    /// 1.08e4 N (25 balls) at 50 um, clearance 10 um; tolerance 1 %.
    /// Hand check for 19 balls: sum over the 9 loaded balls of
    /// C_b (50 cos th_j - 10)^1.5 um^1.5 cos th_j = 8193 N.
    #[test]
    fn bearing_force_at_50_um_should_match_the_reference_figures() {
        for (balls, expect) in [(19, 8.19e3), (25, 1.08e4)] {
            let f = table2(balls).force(50e-6, 0.0, 0.0);
            let mag = f.fx.hypot(f.fy);
            println!("{balls} balls at 50 um: {mag:.1} N (reference {expect} N)");
            assert!((mag / expect - 1.0).abs() < 0.01, "{balls} balls: {mag} N");
            assert!(f.fx < 0.0, "the force must push the shaft back");
        }
    }

    #[test]
    fn no_force_inside_the_clearance() {
        let f = table2(19).force(7e-6, -7e-6, 0.3);
        assert_eq!(f.loaded_balls, 0);
        assert_eq!(f.fx, 0.0);
        assert_eq!(f.kxx, 0.0);
    }

    #[test]
    fn tangent_stiffness_should_match_finite_differences() {
        let b = table2(25);
        let (x, y, a) = (20e-6, -35e-6, 0.17);
        let f = b.force(x, y, a);
        let h = 1e-10;
        let fxp = b.force(x + h, y, a);
        let fxm = b.force(x - h, y, a);
        let fyp = b.force(x, y + h, a);
        let fym = b.force(x, y - h, a);
        let kxx = -(fxp.fx - fxm.fx) / (2.0 * h);
        let kyx = -(fxp.fy - fxm.fy) / (2.0 * h);
        let kyy = -(fyp.fy - fym.fy) / (2.0 * h);
        let kxy = -(fyp.fx - fym.fx) / (2.0 * h);
        for (a, b) in [(f.kxx, kxx), (f.kxy, kyx), (f.kxy, kxy), (f.kyy, kyy)] {
            assert!((a - b).abs() < 1e-5 * f.kxx.abs().max(f.kyy.abs()), "{a} vs {b}");
        }
    }

    #[test]
    fn varying_compliance_frequencies_should_match_the_note_at_300_rpm() {
        // Note: N_b f_cage = 40.1 Hz (6412) and 55.2 Hz (6420) at 300 r/min.
        let w = 300.0 * 2.0 * std::f64::consts::PI / 60.0;
        assert!((table2(19).varying_compliance_hz(w) - 40.1).abs() < 0.05);
        assert!((table2(25).varying_compliance_hz(w) - 55.2).abs() < 0.05);
    }
}
