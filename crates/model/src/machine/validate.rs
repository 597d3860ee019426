//! Semantic checks of a machine file that parsed against the schema.
//! Every check reports the dotted key (1-based numbers) and a fix.

use super::schema::*;
use super::Issue;

struct Checker {
    issues: Vec<Issue>,
}

impl Checker {
    fn push(&mut self, key: impl Into<String>, message: impl Into<String>, fix: impl Into<String>) {
        self.issues.push(Issue {
            key: key.into(),
            message: message.into(),
            fix: fix.into(),
        });
    }

    fn finite(&mut self, key: &str, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.push(
                key,
                format!("must be a finite number, got {v}"),
                "write a plain number",
            );
            false
        }
    }

    fn positive(&mut self, key: &str, v: f64) {
        if self.finite(key, v) && v <= 0.0 {
            self.push(key, format!("must be > 0, got {v}"), "give a positive value");
        }
    }

    fn non_negative(&mut self, key: &str, v: f64) {
        if self.finite(key, v) && v < 0.0 {
            self.push(
                key,
                format!("must be >= 0, got {v}"),
                "give zero or a positive value",
            );
        }
    }

    fn range(&mut self, key: &str, v: f64, lo: f64, hi: f64, what: &str) {
        if self.finite(key, v) && !(lo..=hi).contains(&v) {
            self.push(
                key,
                format!("must lie in [{lo}, {hi}] {what}, got {v}"),
                format!("use a value between {lo} and {hi}"),
            );
        }
    }

    fn node(&mut self, key: &str, n: usize, nodes: usize) {
        if n == 0 || n > nodes {
            self.push(
                key,
                format!("node {n} does not exist: the shaft has nodes 1 to {nodes}"),
                format!("use a node number from 1 to {nodes} (node i is the left end of element i)"),
            );
        }
    }
}

pub(super) fn validate(f: &MachineFile) -> Vec<Issue> {
    let mut c = Checker { issues: Vec::new() };
    c.general(f);
    let nodes = c.shaft(&f.shaft);
    c.damping(&f.damping);
    c.bearings(&f.bearings, nodes);
    c.gear(&f.gear, nodes);
    c.die(&f.die, nodes);
    c.non_negative("gravity.acceleration_m_per_s2", f.gravity.acceleration_m_per_s2);
    c.layout(f);
    c.issues
}

impl Checker {
    /// Speed, name and material.
    fn general(&mut self, f: &MachineFile) {
        self.non_negative("speed_rpm", f.speed_rpm);
        if f.name.trim().is_empty() {
            self.push("name", "must not be empty", "give the machine a name");
        }

        self.positive("material.youngs_modulus_gpa", f.material.youngs_modulus_gpa);
        self.positive("material.density_kg_per_m3", f.material.density_kg_per_m3);
        self.range(
            "material.poisson_ratio",
            f.material.poisson_ratio,
            0.0,
            0.499,
            "(isotropic solid)",
        );
    }

    /// The shaft's elements; returns the number of nodes.
    fn shaft(&mut self, shaft: &Shaft) -> usize {
        let ne = shaft.elements.len();
        if ne == 0 {
            self.push(
                "shaft.elements",
                "the shaft has no elements",
                "add `[[shaft.elements]]` tables",
            );
        }
        if ne != shaft.element_count {
            self.push(
                "shaft.elements",
                format!(
                    "the file holds {ne} `[[shaft.elements]]` entries but shaft.element_count = {}",
                    shaft.element_count
                ),
                "add the missing element(s), or correct shaft.element_count if the change is intended",
            );
        }
        for (i, e) in shaft.elements.iter().enumerate() {
            let k = |s: &str| format!("shaft.elements.{}.{s}", i + 1);
            self.positive(&k("length_mm"), e.length_mm);
            self.positive(&k("outer_diameter_mm"), e.outer_diameter_mm);
            self.non_negative(&k("inner_diameter_mm"), e.inner_diameter_mm);
            if e.inner_diameter_mm.is_finite()
                && e.outer_diameter_mm.is_finite()
                && e.inner_diameter_mm >= e.outer_diameter_mm
                && e.outer_diameter_mm > 0.0
            {
                self.push(
                    k("inner_diameter_mm"),
                    format!(
                        "inner diameter {} mm is not smaller than outer diameter {} mm",
                        e.inner_diameter_mm, e.outer_diameter_mm
                    ),
                    "the bore must be smaller than the outer diameter",
                );
            }
        }
        ne + 1
    }

    /// Rayleigh damping.
    fn damping(&mut self, d: &Damping) {
        if let Some(a) = d.alpha0 {
            self.non_negative("damping.alpha0", a);
        }
        if let Some(b) = d.beta0 {
            self.non_negative("damping.beta0", b);
        }
        if d.profile == DampingProfile::Custom && (d.alpha0.is_none() || d.beta0.is_none()) {
            self.push(
                "damping.profile",
                "profile \"custom\" needs both damping.alpha0 and damping.beta0",
                "add both coefficients, or choose profile \"physical\" or \"paper\"",
            );
        }
    }

    /// The bearings, their numbering and their nodes.
    fn bearings(&mut self, bearings_file: &Bearings, nodes: usize) {
        let bearings = bearings_file.ordered();
        if bearings.is_empty() {
            self.push(
                "bearings",
                "no bearings are defined",
                "add `[bearings.1]` and `[bearings.2]` tables",
            );
        }
        for (idx, (n, _)) in bearings.iter().enumerate() {
            if *n != idx + 1 {
                self.push(
                    format!("bearings.{n}"),
                    "bearings must be numbered 1, 2, ... without gaps",
                    format!("rename it to `[bearings.{}]`", idx + 1),
                );
            }
        }
        let mut seen_nodes: Vec<usize> = Vec::new();
        for (n, b) in &bearings {
            let k = |s: &str| format!("bearings.{n}.{s}");
            self.node(&k("node"), b.node, nodes);
            if seen_nodes.contains(&b.node) {
                self.push(
                    k("node"),
                    format!("node {} already carries another bearing", b.node),
                    "give each bearing its own node",
                );
            }
            seen_nodes.push(b.node);
            self.positive(&k("outer_race_radius_mm"), b.outer_race_radius_mm);
            self.positive(&k("inner_race_radius_mm"), b.inner_race_radius_mm);
            if b.inner_race_radius_mm >= b.outer_race_radius_mm {
                self.push(
                    k("inner_race_radius_mm"),
                    "the inner-race radius must be smaller than the outer-race radius",
                    "check Table 2: R_b > r",
                );
            }
            if b.ball_count < 3 {
                self.push(
                    k("ball_count"),
                    format!("{} balls cannot carry a radial load", b.ball_count),
                    "use the bearing's ball count (>= 3)",
                );
            }
            self.positive(
                &k("contact_stiffness_gn_per_m1_5"),
                b.contact_stiffness_gn_per_m1_5,
            );
            self.range(
                &k("hertz_exponent"),
                b.hertz_exponent,
                1.0,
                2.0,
                "(3/2 for balls, 10/9 for rollers)",
            );
            self.non_negative(&k("clearance_um"), b.clearance_um);
            self.positive(&k("stiffness_n_per_m"), b.stiffness_n_per_m);
            self.non_negative(&k("damping_ns_per_m"), b.damping_ns_per_m);
            if bearings_file.support == SupportModel::HertzPedestal {
                self.positive(&k("pedestal_mass_kg"), b.pedestal_mass_kg);
            } else {
                self.non_negative(&k("pedestal_mass_kg"), b.pedestal_mass_kg);
            }
            self.finite(&k("ball_angle_deg"), b.ball_angle_deg);
        }
    }

    /// The gear and its mesh.
    fn gear(&mut self, g: &Gear, nodes: usize) {
        self.node("gear.node", g.node, nodes);
        self.positive("gear.mass_kg", g.mass_kg);
        self.non_negative("gear.polar_inertia_kg_m2", g.polar_inertia_kg_m2);
        self.non_negative("gear.diametral_inertia_kg_m2", g.diametral_inertia_kg_m2);
        self.non_negative("gear.eccentricity_mm", g.eccentricity_mm);
        if g.pinion_teeth == 0 {
            self.push(
                "gear.pinion_teeth",
                "must be > 0",
                "use Table 3's tooth count (23)",
            );
        }
        if g.gear_teeth == 0 {
            self.push(
                "gear.gear_teeth",
                "must be > 0",
                "use Table 3's tooth count (120)",
            );
        }
        self.positive("gear.normal_module_mm", g.normal_module_mm);
        self.range(
            "gear.pressure_angle_deg",
            g.pressure_angle_deg,
            5.0,
            45.0,
            "degrees",
        );
        self.range("gear.helix_angle_deg", g.helix_angle_deg, 0.0, 45.0, "degrees");
        self.positive("gear.face_width_mm", g.face_width_mm);
        self.positive("gear.mesh_stiffness_n_per_m", g.mesh_stiffness_n_per_m);
        self.non_negative(
            "gear.mesh_stiffness_amplitude_n_per_m",
            g.mesh_stiffness_amplitude_n_per_m,
        );
        if g.mesh_stiffness_amplitude_n_per_m >= g.mesh_stiffness_n_per_m {
            self.push(
                "gear.mesh_stiffness_amplitude_n_per_m",
                "k_a >= k_m makes the mesh stiffness negative",
                "keep k_a below k_m",
            );
        }
        self.non_negative(
            "gear.transmission_error_amplitude_um",
            g.transmission_error_amplitude_um,
        );
        self.non_negative("gear.mesh_damping_ns_per_m", g.mesh_damping_ns_per_m);
        self.non_negative("gear.backlash_um", g.backlash_um);
        self.range("gear.friction_coefficient", g.friction_coefficient, 0.0, 1.0, "");
        self.finite("gear.mesh_phase_deg", g.mesh_phase_deg);
        if let Some(a) = g.pinion_angle_deg {
            self.finite("gear.pinion_angle_deg", a);
        }
    }

    /// The ring die and its rollers.
    fn die(&mut self, di: &Die, nodes: usize) {
        self.node("die.node", di.node, nodes);
        self.positive("die.eccentricity_m", di.eccentricity_m);
        self.positive("die.inner_radius_m", di.inner_radius_m);
        self.positive("die.roller_radius_m", di.roller_radius_m);
        self.positive("die.compressed_thickness_m", di.compressed_thickness_m);
        self.positive("die.feed_thickness_m", di.feed_thickness_m);
        self.positive("die.width_m", di.width_m);
        self.positive("die.pressure_coefficient_pa", di.pressure_coefficient_pa);
        self.positive("die.pressure_exponent", di.pressure_exponent);
        self.positive("die.plateau_pressure_mpa", di.plateau_pressure_mpa);
        self.range("die.friction_coefficient", di.friction_coefficient, 0.0, 1.0, "");
        self.non_negative("die.process_damping_ns_per_m", di.process_damping_ns_per_m);
        let nip_gap = di.inner_radius_m - di.eccentricity_m - di.roller_radius_m;
        if nip_gap.is_finite() && nip_gap <= 0.0 {
            self.push(
                "die.eccentricity_m",
                format!("the roller does not fit: r_h - e - r_r = {:.4} m", nip_gap),
                "the nip gap r_h - e - r_r must be positive; check the radii and the eccentricity",
            );
        }
        if nip_gap.is_finite() && nip_gap > 0.0 && nip_gap <= di.compressed_thickness_m {
            self.push(
                "die.compressed_thickness_m",
                format!(
                    "d = {} m is not smaller than the nip gap {:.4} m",
                    di.compressed_thickness_m, nip_gap
                ),
                "the compressed layer must be thinner than the nip gap",
            );
        }
        if di.roller_count == 0 {
            self.push(
                "die.roller_count",
                "must be at least 1",
                "1 reproduces the paper; the SZLH420 has 2",
            );
        }
        if di.roller_angles_deg.len() != di.roller_count {
            self.push(
                "die.roller_angles_deg",
                format!(
                    "{} angle(s) given for {} roller(s)",
                    di.roller_angles_deg.len(),
                    di.roller_count
                ),
                "give one angle per roller, e.g. [0.0, 180.0] for two",
            );
        }
        for (i, a) in di.roller_angles_deg.iter().enumerate() {
            self.finite(&format!("die.roller_angles_deg.{}", i + 1), *a);
        }
    }

    /// Bearings, gear and die at different nodes.
    fn layout(&mut self, f: &MachineFile) {
        for (n, b) in &f.bearings.ordered() {
            if b.node == f.gear.node || b.node == f.die.node {
                self.push(
                    format!("bearings.{n}.node"),
                    format!("node {} also carries the gear or the die", b.node),
                    "a bearing, the gear and the die act at different nodes (paper: 2, 9, 6, 19)",
                );
            }
        }
    }
}
