//! Typed schema of the machine file (`configs/*.toml`).
//!
//! Every key carries its unit in its name. The structs here are the *file*
//! representation; [`crate::model::Rotor`] is the runtime model built from them.
//! All numbers are as the user writes them (mm, um, GPa, ...); conversion to SI
//! happens once, in `model::Rotor::from_machine`.

use serde::de::{self, MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};
use std::collections::BTreeMap;
use std::fmt;

/// The whole machine file.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MachineFile {
    /// Human-readable name of the machine.
    pub name: String,
    /// Rotor speed used by analyses unless a command overrides it [r/min].
    pub speed_rpm: f64,
    /// Sense of rotation seen from the die end (+z): every direction-dependent
    /// term follows it (docs/model.md, "Rotation sense").
    #[serde(default)]
    pub rotation: Rotation,
    pub material: Material,
    pub shaft: Shaft,
    pub damping: Damping,
    pub bearings: Bearings,
    pub gear: Gear,
    pub die: Die,
    pub gravity: Gravity,
}

/// Sense of rotation of the shaft, seen from the die end of the shaft (from
/// +z, looking toward node 1, with +x to the right and +y up).
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Rotation {
    /// Counter-clockwise: spin about +z, from +x toward +y.
    #[default]
    Ccw,
    /// Clockwise: spin about -z.
    Cw,
}

impl Rotation {
    /// +1 for a spin about +z, -1 about -z: the signed spin speed is
    /// `sign() * omega`.
    pub fn sign(self) -> f64 {
        match self {
            Rotation::Ccw => 1.0,
            Rotation::Cw => -1.0,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Material {
    pub youngs_modulus_gpa: f64,
    pub density_kg_per_m3: f64,
    pub poisson_ratio: f64,
}

/// Shear coefficient formula for a hollow circular section.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ShearFormula {
    /// Cowper (1966): kappa = 6(1+nu)(1+m^2)^2 / ((7+6nu)(1+m^2)^2 + (20+12nu)m^2), m = di/do.
    Cowper,
    /// Hutchinson (2001), the formula ROSS uses.
    Hutchinson,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Shaft {
    /// Cross-check: the number of `[[shaft.elements]]` entries the file must hold.
    pub element_count: usize,
    pub shear_coefficient: ShearFormula,
    pub elements: Vec<ShaftElementSpec>,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ShaftElementSpec {
    pub outer_diameter_mm: f64,
    pub inner_diameter_mm: f64,
    pub length_mm: f64,
}

/// Named Rayleigh damping profiles.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum DampingProfile {
    /// alpha0 = beta0 = 0.05, as printed in the paper (section 1). Over-damps bending.
    Paper,
    /// alpha0 = 1 1/s, beta0 = 2e-5 s (interpretation note).
    Physical,
    /// No preset: `alpha0` and `beta0` must both be given.
    Custom,
}

impl DampingProfile {
    /// The preset (alpha0 [1/s], beta0 [s]) of a named profile.
    pub fn preset(self) -> Option<(f64, f64)> {
        match self {
            DampingProfile::Paper => Some((0.05, 0.05)),
            DampingProfile::Physical => Some((1.0, 2.0e-5)),
            DampingProfile::Custom => None,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Damping {
    pub profile: DampingProfile,
    /// Mass-proportional coefficient [1/s]; overrides the profile's value when given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha0: Option<f64>,
    /// Stiffness-proportional coefficient [s]; overrides the profile's value when given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta0: Option<f64>,
}

/// How a bearing connects the shaft to ground.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum SupportModel {
    /// Hertz ball contact with clearance in series with a 2-DOF pedestal that
    /// carries k_i and c_i to ground (interpretation note).
    HertzPedestal,
    /// k_i and c_i directly between the shaft node and ground; no contact model.
    Linear,
}

impl SupportModel {
    /// The name used in machine files.
    pub fn name(self) -> &'static str {
        match self {
            SupportModel::HertzPedestal => "hertz-pedestal",
            SupportModel::Linear => "linear",
        }
    }
}

impl fmt::Display for SupportModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// `[bearings]`: the support model plus one table per bearing, keyed by the
/// paper's 1-based bearing number (`[bearings.1]`, `[bearings.2]`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Bearings {
    pub support: SupportModel,
    #[serde(flatten)]
    pub units: BTreeMap<String, BearingSpec>,
}

impl Bearings {
    /// Bearings in the order of their numbers, with the number.
    pub fn ordered(&self) -> Vec<(usize, &BearingSpec)> {
        let mut v: Vec<(usize, &BearingSpec)> = self
            .units
            .iter()
            .filter_map(|(k, b)| k.parse::<usize>().ok().map(|n| (n, b)))
            .collect();
        v.sort_by_key(|(n, _)| *n);
        v
    }
}

impl<'de> Deserialize<'de> for Bearings {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct BearingsVisitor;
        impl<'de> Visitor<'de> for BearingsVisitor {
            type Value = Bearings;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a table with `support` and numbered bearing tables `1`, `2`, ...")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Bearings, A::Error> {
                let mut support = None;
                let mut units = BTreeMap::new();
                while let Some(key) = map.next_key::<String>()? {
                    if key == "support" {
                        support = Some(map.next_value::<SupportModel>()?);
                    } else if !key.is_empty() && key.bytes().all(|b| b.is_ascii_digit()) {
                        let spec = map.next_value::<BearingSpec>()?;
                        units.insert(key, spec);
                    } else {
                        return Err(de::Error::custom(format!(
                            "unknown field `{key}`, expected `support` or a bearing number such as `1`"
                        )));
                    }
                }
                let support = support.ok_or_else(|| de::Error::missing_field("support"))?;
                Ok(Bearings { support, units })
            }
        }
        deserializer.deserialize_map(BearingsVisitor)
    }
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BearingSpec {
    /// Catalogue designation, for display.
    pub designation: String,
    /// Paper's 1-based node number where the bearing acts.
    pub node: usize,
    /// R_b: inner radius of the outer ring (outer race) [mm].
    pub outer_race_radius_mm: f64,
    /// r: outer radius of the inner ring (inner race) [mm].
    pub inner_race_radius_mm: f64,
    /// N_b: number of balls.
    pub ball_count: u32,
    /// C_b: Hertz contact stiffness [GN/m^1.5].
    pub contact_stiffness_gn_per_m1_5: f64,
    /// Hertz load-deflection exponent (3/2 for point contact).
    pub hertz_exponent: f64,
    /// gamma_0: radial clearance [um].
    pub clearance_um: f64,
    /// k_i: support (pedestal) stiffness [N/m].
    pub stiffness_n_per_m: f64,
    /// c_i: support (pedestal) damping [N s/m].
    pub damping_ns_per_m: f64,
    /// Pedestal (outer ring + housing) mass of the `hertz-pedestal` model [kg].
    pub pedestal_mass_kg: f64,
    /// Where ball 1 sits at t = 0: its angle from the bottom of the bearing
    /// (-y, the gravity direction) in the sense of rotation [deg]. 90 puts it
    /// on +x for a ccw machine (the model's original convention).
    #[serde(default = "default_ball_angle_deg")]
    pub ball_angle_deg: f64,
}

fn default_ball_angle_deg() -> f64 {
    90.0
}

/// Which frequency drives the mesh stiffness and transmission error (Eqs 10-11).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum MeshFrequency {
    /// Tooth mesh frequency z_gear * omega (interpretation note).
    Tooth,
    /// omega itself, as Eqs 10-11 are printed.
    Shaft,
}

/// Sign of the mesh force in Eq 17.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum MeshForceSign {
    /// The mesh force opposes the mesh deflection (interpretation note).
    Restoring,
    /// `+F_a` as printed, which acts as a negative stiffness.
    Paper,
}

/// What the gear contributes to the model.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum GearModel {
    /// Rigid disk plus the mesh force model of Eqs 10-17.
    Mesh,
    /// Rigid disk only (mass and inertia; no mesh, friction or unbalance).
    RigidDisk,
    /// Rigid disk with its unbalance `M e omega^2` (Eq 17) and no mesh: a
    /// linear rotor under unbalance, as rotordynamics codes (ROSS) model it.
    Unbalance,
}

/// Process load on the ring die.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ProcessLoad {
    /// The extrusion force of Eqs 18-24.
    Extrusion,
    /// No process load (idle rotor).
    None,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Gear {
    pub model: GearModel,
    pub node: usize,
    pub mass_kg: f64,
    pub polar_inertia_kg_m2: f64,
    pub diametral_inertia_kg_m2: f64,
    /// Mass eccentricity e of the gear [mm].
    pub eccentricity_mm: f64,
    pub pinion_teeth: u32,
    pub gear_teeth: u32,
    pub normal_module_mm: f64,
    pub pressure_angle_deg: f64,
    /// Direction of the pinion centre seen from the gear centre, from +x
    /// toward +y [deg], in the dynamic centre distance of Eq 14. Default: the
    /// pressure angle, as Eq 14 is printed (`a_0 cos alpha_0 + x`, `a_0 sin alpha_0 + y`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pinion_angle_deg: Option<f64>,
    pub helix_angle_deg: f64,
    pub face_width_mm: f64,
    /// k_m [N/m].
    pub mesh_stiffness_n_per_m: f64,
    /// k_a [N/m].
    pub mesh_stiffness_amplitude_n_per_m: f64,
    /// e_r [um].
    pub transmission_error_amplitude_um: f64,
    /// c_m [N s/m].
    pub mesh_damping_ns_per_m: f64,
    /// b_0: one-sided backlash [um].
    pub backlash_um: f64,
    /// mu of Eq 16.
    pub friction_coefficient: f64,
    /// phi of Eqs 10-11 [deg].
    pub mesh_phase_deg: f64,
    pub mesh_frequency: MeshFrequency,
    pub mesh_force: MeshForceSign,
}

/// Eq 18 gap reading.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum GapForm {
    /// g = r_h - e cos(theta) - sqrt(r_r^2 - e^2 sin^2 theta) (interpretation note; inverse of Eq 22).
    Physical,
    /// `+ e cos(theta)` as printed.
    Paper,
}

/// Pressure law of Eq 19.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum PressureLaw {
    /// Exponential law capped at the plateau P_t (`plateau_pressure_mpa`).
    Plateau,
    /// Exponential law without a cap.
    Exponential,
}

/// Direction of the extrusion force on the die (Eq 24).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum DieForceDirection {
    /// Toward the nip: a die displacement toward the roller opens the gap (self-limiting).
    TowardNip,
    /// Along +x with e' = sqrt(e^2 + y^2) + x as printed (runs away).
    Paper,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Die {
    pub process_load: ProcessLoad,
    pub node: usize,
    /// e: distance between roller and die centres [m].
    pub eccentricity_m: f64,
    /// r_h: inner radius of the ring die [m].
    pub inner_radius_m: f64,
    /// r_r: roller radius [m].
    pub roller_radius_m: f64,
    /// d: thickness after compression [m].
    pub compressed_thickness_m: f64,
    /// h: thickness of the uncompressed material [m].
    pub feed_thickness_m: f64,
    /// b: width of the ring die [m].
    pub width_m: f64,
    /// lambda of Eq 19 [Pa].
    pub pressure_coefficient_pa: f64,
    /// k of Eq 19.
    pub pressure_exponent: f64,
    pub pressure_law: PressureLaw,
    /// P_t: extrusion pressure at which material flows into the die holes [MPa].
    pub plateau_pressure_mpa: f64,
    /// mu of Eq 23.
    pub friction_coefficient: f64,
    pub gap_form: GapForm,
    pub force_direction: DieForceDirection,
    /// Number of rollers (1 reproduces the paper; the SZLH420 has 2).
    pub roller_count: usize,
    /// Angular position of each roller's nip, measured from +x toward +y [deg].
    pub roller_angles_deg: Vec<f64>,
    /// Viscous process damping of the material in the nip, die node to ground,
    /// in x and y [N s/m] (not in the paper; see docs/model.md).
    pub process_damping_ns_per_m: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Gravity {
    /// Magnitude of the gravitational acceleration [m/s^2]; acts along -y.
    pub acceleration_m_per_s2: f64,
}
