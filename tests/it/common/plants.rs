//! The foreign plants of the end-to-end tests (docs/twin.md, "Foreign
//! plants"): perturbations and seeds that are not in replay/, each with
//! effects outside the commissioning's free set.

use super::sessions::scenario;
use rotortwin::synth::{Course, OtherSensor, PlantSpec, Resonance, Scenario};

pub struct Plant {
    pub name: &'static str,
    pub set: &'static [&'static str],
    pub gain: (f64, f64),
    pub resonance: (f64, f64),
    pub seed: u64,
}

/// Plant C's overrides; its softer pedestal 2 last (`PLANT_C_EVEN_PEDESTALS`
/// takes the others).
const C_SET: [&str; 5] = [
    "gear.transmission_error_amplitude_um=26.4",
    "gear.mesh_damping_ns_per_m=234",
    "die.process_damping_ns_per_m=3e3",
    "die.plateau_pressure_mpa=40",
    "bearings.2.stiffness_n_per_m=7.65e8",
];

pub const PLANTS: [Plant; 2] = [
    Plant {
        name: "c",
        set: &C_SET,
        gain: (0.96, 1.05),
        resonance: (470.0, 25.0),
        seed: 5100,
    },
    Plant {
        name: "d",
        set: &[
            "gear.transmission_error_amplitude_um=17.6",
            "bearings.1.stiffness_n_per_m=5.95e8",
            "bearings.1.pedestal_mass_kg=14",
            "gear.polar_inertia_kg_m2=0",
            "gear.diametral_inertia_kg_m2=0",
            "die.process_damping_ns_per_m=3e3",
        ],
        gain: (1.05, 0.96),
        resonance: (430.0, 20.0),
        seed: 6200,
    },
];

/// Plant C with both pedestals the machine file's (bearing 2's not 15 %
/// softer); the rest of its effects, its gains and its seeds are plant C's.
/// Its two-sensor baseline was refused as unidentifiable before the
/// statistics took the priors into account (docs/twin.md,
/// "Identifiability"), and its bearing-1 wear shows what bearing 2's
/// pedestal does to the two-bearing fit (`tests/it/bearings.rs`).
pub const PLANT_C_EVEN_PEDESTALS: Plant = Plant {
    name: "c-even",
    set: C_SET.split_at(4).0,
    ..PLANTS[0]
};

/// A session of a plant: its healthy baseline, a healthy session, wear to
/// 85 um, or a 1 mm eccentricity step.
///
/// With a sensor at each bearing (node 9's besides node 2's): a baseline
/// (`"baseline-two-sensors"`, 120 captures) and wear of bearing 1 alone
/// (`"bearing-1-wear"`: 10 to 75 um over 10-80 % of the session, bearing 2
/// at 10 um).
pub fn session(p: &Plant, kind: &str, k: u64) -> Scenario {
    let base = match kind {
        "wear" => "clearance-wear",
        "ecc" => "eccentricity-drift",
        _ => "baseline",
    };
    scenario(base, |s| {
        s.name = format!("plant-{}-{kind}", p.name);
        s.seed = p.seed + k;
        s.plant = PlantSpec {
            set: p.set.iter().map(|v| v.to_string()).collect(),
            gain_x: p.gain.0,
            gain_y: p.gain.1,
            resonance: Some(Resonance {
                frequency_hz: p.resonance.0,
                q: p.resonance.1,
            }),
        };
        if kind == "wear" {
            s.drift.clearance_um.to = Some(85.0);
        }
        // A baseline that spans the speeds the mill runs at (docs/twin.md,
        // "Recording a baseline"): 120 captures an hour apart (five days at
        // commissioning, 30 times the speed's 4 h correlation time).
        if kind == "baseline" || kind == "baseline-two-sensors" {
            s.session.captures = 120;
            s.session.capture_interval_s = 3600.0;
        }
        if kind == "baseline-two-sensors" || kind == "bearing-1-wear" {
            s.other_sensor = vec![OtherSensor {
                id: "A302-0018".into(),
                topic: "bs951/gw-01/A302-0018/accel".into(),
                node: 9,
            }];
        }
        if kind == "bearing-1-wear" {
            let ramp = Course {
                kind: "ramp".into(),
                from: 10.0,
                to: Some(75.0),
                start: 0.1,
                end: 0.8,
            };
            s.drift.bearing_clearance_um.insert("1".into(), ramp);
        }
    })
}

/// The drawn plants of the plant-time acceptance (docs/twin.md, "Foreign
/// plants drawn at random"), fixed here on 2026-12-25 before any of them
/// was drawn or run: 38 001 to 38 020, in order, with no seed dropped. The
/// validation tier's five are the first five; all twenty run in the long
/// command.
pub const DRAWN_PLANT_SEEDS: [u64; 20] = [
    38_001, 38_002, 38_003, 38_004, 38_005, 38_006, 38_007, 38_008, 38_009, 38_010, 38_011, 38_012, 38_013,
    38_014, 38_015, 38_016, 38_017, 38_018, 38_019, 38_020,
];
