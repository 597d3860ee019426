//! Foreign plants drawn at random: every perturbation of the `[plant]`
//! table, and the sensor's noise floor, from a stated distribution, with
//! the seed fixed before the plant is first run (the brief: "draw test
//! plants at random, with the seeds fixed before the first run").
//!
//! The distributions ([`Distributions::default`], docs/twin.md, "Foreign
//! plants drawn at random"):
//!
//! | perturbation | distribution |
//! |---|---|
//! | each bearing's pedestal stiffness, independently | the machine file's x U(0.7, 1.3) |
//! | each bearing's pedestal mass, independently | the machine file's x U(0.7, 1.3) |
//! | the gear's transmission error amplitude | the machine file's x U(0.7, 1.3) |
//! | the gear mesh damping | the machine file's x log-U(0.5, 2) |
//! | the die's process damping | log-U(1e3, 3e4) N s/m |
//! | each axis's sensor gain, independently | U(0.9, 1.1) |
//! | a mounting resonance | f0 log-U(300, min(1500, 0.45 fs)) Hz, Q U(10, 30) |
//! | the accelerometer's noise density | log-U(15, 60) ug/sqrt(Hz) |
//!
//! U(a, b) is uniform, log-U(a, b) uniform in the logarithm (for a scale
//! that spans a decade or more). The stiffness and mass ranges, the
//! process damping's and the gains' are the plant-time issue's; the mesh
//! damping's factor of 2 either way and the transmission error's +-30 %
//! are this module's, stated here; the noise density's range brackets the
//! A302's 25 ug/sqrt(Hz) (the scenario default) by a factor of about 2.
//!
//! The resonance's range stops at 0.45 times the sample rate (1 152 Hz at
//! the A302's 2 560 Hz), not at the 1 500 Hz: the data's biquad
//! (`plant.rs`) is defined below that, and a resonance above the Nyquist
//! frequency would reach the samples only by its tail below it, which this
//! generator does not model (a stated limit).
//!
//! A drawn plant must be healthy at its baseline: ISO 20816-3 zone A or B
//! at every sensor and axis ([`draw_healthy`]). One that is not is drawn
//! again from the same generator, and the redraws are counted.

use super::plant::RESONANCE_CAP;
use super::{measured, scripted_truth, simulate, Rng, Scenario};
use crate::monitor::velocity::velocity_rms;
use rotortwin_model::machine::MachineFile;
use rotortwin_model::solve::SolveError;
use serde::{Deserialize, Serialize};

/// A range and its law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "law", rename_all = "kebab-case")]
pub enum Law {
    Uniform { lo: f64, hi: f64 },
    LogUniform { lo: f64, hi: f64 },
}

impl Law {
    /// One draw.
    pub fn draw(&self, rng: &mut Rng) -> f64 {
        match *self {
            Law::Uniform { lo, hi } => lo + (hi - lo) * rng.uniform(),
            Law::LogUniform { lo, hi } => (lo.ln() + (hi.ln() - lo.ln()) * rng.uniform()).exp(),
        }
    }

    /// The same law with its upper end at most `hi`.
    pub fn capped(&self, cap: f64) -> Law {
        match *self {
            Law::Uniform { lo, hi } => Law::Uniform { lo, hi: hi.min(cap) },
            Law::LogUniform { lo, hi } => Law::LogUniform { lo, hi: hi.min(cap) },
        }
    }

    /// The range's ends.
    pub fn bounds(&self) -> (f64, f64) {
        match *self {
            Law::Uniform { lo, hi } | Law::LogUniform { lo, hi } => (lo, hi),
        }
    }
}

/// Every perturbation's law (the module docs' table).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Distributions {
    /// Factor on each pedestal's stiffness.
    pub pedestal_stiffness: Law,
    /// Factor on each pedestal's mass.
    pub pedestal_mass: Law,
    /// Factor on the transmission error amplitude.
    pub transmission_error: Law,
    /// Factor on the mesh damping.
    pub mesh_damping: Law,
    /// The process damping [N s/m].
    pub process_damping_ns_per_m: Law,
    /// Each axis's sensor gain.
    pub gain: Law,
    pub resonance_hz: Law,
    pub resonance_q: Law,
    pub noise_ug_per_sqrt_hz: Law,
}

impl Default for Distributions {
    fn default() -> Self {
        let u = |lo, hi| Law::Uniform { lo, hi };
        let lu = |lo, hi| Law::LogUniform { lo, hi };
        Distributions {
            pedestal_stiffness: u(0.7, 1.3),
            pedestal_mass: u(0.7, 1.3),
            transmission_error: u(0.7, 1.3),
            mesh_damping: lu(0.5, 2.0),
            process_damping_ns_per_m: lu(1e3, 3e4),
            gain: u(0.9, 1.1),
            resonance_hz: lu(300.0, 1500.0),
            resonance_q: u(10.0, 30.0),
            noise_ug_per_sqrt_hz: lu(15.0, 60.0),
        }
    }
}

/// One drawn plant: the scenario's `[plant]` table and noise density.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Draw {
    pub plant: super::PlantSpec,
    pub noise_ug_per_sqrt_hz: f64,
}

impl Draw {
    /// The scenario with this plant and noise.
    pub fn apply(&self, sc: &Scenario) -> Scenario {
        let mut s = sc.clone();
        s.plant = self.plant.clone();
        s.noise.density_ug_per_sqrt_hz = self.noise_ug_per_sqrt_hz;
        s
    }
}

/// One draw from `rng`: the machine file's values times their factors, the
/// resonance below 0.45 times the data's sample rate `fs_hz`.
pub fn draw_once(machine: &MachineFile, d: &Distributions, fs_hz: f64, rng: &mut Rng) -> Draw {
    let mut set = Vec::new();
    // The bearings in the machine file's order (a BTreeMap's), so a seed
    // draws the same plant whatever else changes.
    for (n, b) in &machine.bearings.units {
        let k = b.stiffness_n_per_m * d.pedestal_stiffness.draw(rng);
        let m = b.pedestal_mass_kg * d.pedestal_mass.draw(rng);
        set.push(format!("bearings.{n}.stiffness_n_per_m={k:.6e}"));
        set.push(format!("bearings.{n}.pedestal_mass_kg={m:.6e}"));
    }
    let g = &machine.gear;
    let te = g.transmission_error_amplitude_um * d.transmission_error.draw(rng);
    let cm = g.mesh_damping_ns_per_m * d.mesh_damping.draw(rng);
    let cp = d.process_damping_ns_per_m.draw(rng);
    set.push(format!("gear.transmission_error_amplitude_um={te:.6e}"));
    set.push(format!("gear.mesh_damping_ns_per_m={cm:.6e}"));
    set.push(format!("die.process_damping_ns_per_m={cp:.6e}"));
    let (gain_x, gain_y) = (d.gain.draw(rng), d.gain.draw(rng));
    let resonance = Some(super::Resonance {
        frequency_hz: d.resonance_hz.capped(RESONANCE_CAP * fs_hz).draw(rng),
        q: d.resonance_q.draw(rng),
    });
    Draw {
        plant: super::PlantSpec {
            set,
            gain_x,
            gain_y,
            resonance,
        },
        noise_ug_per_sqrt_hz: d.noise_ug_per_sqrt_hz.draw(rng),
    }
}

/// The captures the health check simulates: the baseline's level, not its
/// scatter, decides the zone (plant A's baseline velocity varied by less
/// than 0.01 mm/s from capture to capture, against zone B's 1.4 mm/s).
pub const HEALTH_CAPTURES: usize = 3;

/// The baseline's ISO 20816 velocity [mm/s RMS, 10-1000 Hz] of a scenario:
/// the largest over its sensors and axes of the mean over its first
/// [`HEALTH_CAPTURES`] captures, all at the session's first state, as the pipeline measures a window
/// (`monitor::indicators`: the Hann spectrum's 10-1000 Hz velocity), with
/// the scenario's noise and disturbances and without its losses and faults.
pub fn baseline_velocity_mm_s(machine: &MachineFile, sc: &Scenario) -> Result<f64, SolveError> {
    let bearings: Vec<String> = machine.bearings.units.keys().cloned().collect();
    let mut truth = scripted_truth(sc, &bearings);
    truth.truncate(HEALTH_CAPTURES);
    // Every capture at the session's first state, with no fault.
    if let Some(t0) = truth.first().cloned() {
        for t in &mut truth {
            t.clearance_um = t0.clearance_um;
            t.bearing_clearance_um = t0.bearing_clearance_um.clone();
            t.eccentricity_m = t0.eccentricity_m;
            t.fault = false;
        }
    }
    let runs = simulate(machine, sc, &truth, &|| {})?;
    let fs = sc.session.fs_hz;
    let sensors = runs.first().map_or(0, Vec::len);
    let mut worst = 0.0f64;
    for s in 0..sensors {
        let mut sum = [0.0; 2];
        for (k, capture) in runs.iter().enumerate() {
            let (x, y) = &capture[s];
            let mut rng = Rng::new(
                sc.seed
                    .wrapping_mul(1_000_003)
                    .wrapping_add(k as u64 + ((s as u64) << 32)),
            );
            let (ax, ay) = measured(sc, x, y, &mut rng);
            sum[0] += velocity_rms(&ax, fs, 10.0, 1000.0);
            sum[1] += velocity_rms(&ay, fs, 10.0, 1000.0);
        }
        let n = runs.len().max(1) as f64;
        worst = worst.max(sum[0] / n).max(sum[1] / n);
    }
    Ok(worst * 1e3)
}

/// A plant drawn healthy.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DrawnPlant {
    pub seed: u64,
    pub draw: Draw,
    /// Draws refused as not healthy before this one.
    pub redraws: usize,
    /// Its baseline's velocity [mm/s] ([`baseline_velocity_mm_s`]).
    pub baseline_velocity_mm_s: f64,
}

/// Why no healthy plant was drawn.
#[derive(Debug, thiserror::Error)]
pub enum DrawError {
    #[error("no healthy plant in {draws} draws from seed {seed}: every baseline was above zone B's {zone_b_mm_s} mm/s (the last {last_mm_s:.2} mm/s); widen the zone or narrow the distributions")]
    Unhealthy {
        seed: u64,
        draws: usize,
        zone_b_mm_s: f64,
        last_mm_s: f64,
    },
    #[error("a drawn plant is not a valid machine: {0}")]
    Machine(String),
    #[error(transparent)]
    Solve(#[from] SolveError),
}

/// Draws plants from `seed` until one's baseline (`base`'s first state,
/// with the drawn plant and noise, and `seed` for its noise) is in zone A
/// or B, that is below `zone_b_mm_s` (the
/// B/C boundary of the machine's group and foundation,
/// `monitor::iso::boundaries_mm_per_s`), at most `max_draws` times.
pub fn draw_healthy(
    machine: &MachineFile,
    base: &Scenario,
    d: &Distributions,
    seed: u64,
    zone_b_mm_s: f64,
    max_draws: usize,
) -> Result<DrawnPlant, DrawError> {
    let mut rng = Rng::new(seed);
    let mut last_mm_s = f64::NAN;
    // The check's noise and speed wander are the plant seed's, not the
    // session's, so every session of a seed gets the same plant.
    let base = Scenario { seed, ..base.clone() };
    for redraws in 0..max_draws {
        let draw = draw_once(machine, d, base.session.fs_hz, &mut rng);
        let sc = draw.apply(&base);
        let errs = sc.plant.check(sc.session.fs_hz);
        if !errs.is_empty() {
            return Err(DrawError::Machine(errs.join("; ")));
        }
        // The overrides go in through `simulate` (the scenario's
        // `[plant]`); here they only meet the machine file's validation.
        sc.plant
            .machine(machine)
            .map_err(|e| DrawError::Machine(e.to_string()))?;
        let v = baseline_velocity_mm_s(machine, &sc)?;
        if v < zone_b_mm_s {
            return Ok(DrawnPlant {
                seed,
                draw,
                redraws,
                baseline_velocity_mm_s: v,
            });
        }
        last_mm_s = v;
    }
    Err(DrawError::Unhealthy {
        seed,
        draws: max_draws,
        zone_b_mm_s,
        last_mm_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const FS: f64 = 2560.0;

    fn machine() -> MachineFile {
        rotortwin_model::machine::bundled(&[]).unwrap()
    }

    fn baseline() -> Scenario {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../replay/scenarios/baseline.toml"
        ))
        .unwrap();
        super::super::parse(&text).unwrap()
    }

    /// The value of `key` in a draw's `set`.
    fn value(d: &Draw, key: &str) -> f64 {
        let v = d
            .plant
            .set
            .iter()
            .find_map(|s| s.strip_prefix(&format!("{key}=")));
        v.unwrap_or_else(|| panic!("{key} not drawn")).parse().unwrap()
    }

    #[test]
    fn a_seed_should_draw_the_same_plant_and_another_seed_another() {
        let (f, d) = (machine(), Distributions::default());
        let a = draw_once(&f, &d, FS, &mut Rng::new(11));
        assert_eq!(a, draw_once(&f, &d, FS, &mut Rng::new(11)));
        assert_ne!(a, draw_once(&f, &d, FS, &mut Rng::new(12)));
    }

    /// Over 4 000 draws every perturbation lies in its range, and its mean
    /// (of the logarithm for a log-uniform law) is within 4 standard errors
    /// of the law's: (hi - lo) / sqrt(12 n) for a uniform. The two
    /// pedestals' stiffness factors are uncorrelated within 4 / sqrt(n).
    #[test]
    fn every_perturbation_should_lie_in_its_range_and_follow_its_law() {
        let (f, d) = (machine(), Distributions::default());
        let n = 4000;
        let mut rng = Rng::new(2026);
        let draws: Vec<Draw> = (0..n).map(|_| draw_once(&f, &d, FS, &mut rng)).collect();
        let b1 = &f.bearings.units["1"];
        let b2 = &f.bearings.units["2"];
        let g = &f.gear;
        let k1 = |x: &Draw| value(x, "bearings.1.stiffness_n_per_m") / b1.stiffness_n_per_m;
        let k2 = |x: &Draw| value(x, "bearings.2.stiffness_n_per_m") / b2.stiffness_n_per_m;
        type Get<'a> = Box<dyn Fn(&Draw) -> f64 + 'a>;
        let cases: Vec<(&str, Law, Get)> = vec![
            ("stiffness 1", d.pedestal_stiffness, Box::new(k1)),
            ("stiffness 2", d.pedestal_stiffness, Box::new(k2)),
            (
                "mass 2",
                d.pedestal_mass,
                Box::new(|x| value(x, "bearings.2.pedestal_mass_kg") / b2.pedestal_mass_kg),
            ),
            (
                "transmission error",
                d.transmission_error,
                Box::new(|x| {
                    value(x, "gear.transmission_error_amplitude_um") / g.transmission_error_amplitude_um
                }),
            ),
            (
                "mesh damping",
                d.mesh_damping,
                Box::new(|x| value(x, "gear.mesh_damping_ns_per_m") / g.mesh_damping_ns_per_m),
            ),
            (
                "process damping",
                d.process_damping_ns_per_m,
                Box::new(|x| value(x, "die.process_damping_ns_per_m")),
            ),
            ("gain y", d.gain, Box::new(|x| x.plant.gain_y)),
            (
                "resonance",
                d.resonance_hz,
                Box::new(|x| x.plant.resonance.unwrap().frequency_hz),
            ),
            ("q", d.resonance_q, Box::new(|x| x.plant.resonance.unwrap().q)),
            (
                "noise",
                d.noise_ug_per_sqrt_hz,
                Box::new(|x| x.noise_ug_per_sqrt_hz),
            ),
        ];
        for (name, law, get) in &cases {
            let law = if *name == "resonance" {
                law.capped(RESONANCE_CAP * FS)
            } else {
                *law
            };
            let (lo, hi) = law.bounds();
            let v: Vec<f64> = draws.iter().map(get).collect();
            // The set's 7 significant digits.
            let tol = 1e-6 * hi;
            assert!(
                v.iter().all(|x| *x >= lo - tol && *x <= hi + tol),
                "{name} out of [{lo}, {hi}]"
            );
            let (t, a, b) = match law {
                Law::Uniform { .. } => (v.clone(), lo, hi),
                Law::LogUniform { .. } => (v.iter().map(|x| x.ln()).collect(), lo.ln(), hi.ln()),
            };
            let mean = t.iter().sum::<f64>() / n as f64;
            let se = (b - a) / (12.0 * n as f64).sqrt();
            assert!(
                (mean - (a + b) / 2.0).abs() < 4.0 * se,
                "{name}: mean {mean} against {}",
                (a + b) / 2.0
            );
        }
        let (x, y): (Vec<f64>, Vec<f64>) = draws.iter().map(|d| (k1(d), k2(d))).unzip();
        let m = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (mx, my) = (m(&x), m(&y));
        let cov = x.iter().zip(&y).map(|(a, b)| (a - mx) * (b - my)).sum::<f64>();
        let var = |v: &[f64], mv: f64| v.iter().map(|a| (a - mv).powi(2)).sum::<f64>();
        let r = cov / (var(&x, mx) * var(&y, my)).sqrt();
        assert!(r.abs() < 4.0 / (n as f64).sqrt(), "correlation {r}");
    }

    #[test]
    fn a_drawn_plant_should_be_a_valid_scenario_and_machine() {
        let (f, d, base) = (machine(), Distributions::default(), baseline());
        let mut rng = Rng::new(5);
        for _ in 0..200 {
            let sc = draw_once(&f, &d, FS, &mut rng).apply(&base);
            assert!(sc.plant.check(sc.session.fs_hz).is_empty(), "{:?}", sc.plant);
            sc.plant.machine(&f).unwrap();
        }
    }

    /// A draw whose baseline is on zone B's upper boundary or above is
    /// drawn again: with the boundary at the first draw's own velocity,
    /// the first is refused, and the plant returned is a later draw of the
    /// same generator, below it, with its redraws counted. With no
    /// velocity healthy, every draw is refused.
    #[test]
    fn a_plant_outside_zones_a_and_b_should_be_drawn_again_and_counted() {
        let (f, d) = (machine(), Distributions::default());
        let mut base = baseline();
        base.session.captures = HEALTH_CAPTURES;
        let seed = 31;
        let first = draw_healthy(&f, &base, &d, seed, f64::INFINITY, 1).unwrap();
        let v0 = first.baseline_velocity_mm_s;
        assert_eq!(first.redraws, 0);
        // The bundled model's baseline is deep in zone A (plant A's 0.06
        // mm/s against 1.4): a draw's is of that order.
        assert!(v0 > 0.0 && v0 < 1.4, "{v0}");
        let max = 6;
        match draw_healthy(&f, &base, &d, seed, v0, max) {
            Ok(p) => {
                assert!(p.redraws >= 1 && p.baseline_velocity_mm_s < v0, "{p:?}");
                let mut rng = Rng::new(seed);
                let again = (0..=p.redraws).map(|_| draw_once(&f, &d, FS, &mut rng)).last();
                assert_eq!(again.as_ref(), Some(&p.draw));
            }
            Err(DrawError::Unhealthy { draws, .. }) => assert_eq!(draws, max),
            Err(e) => panic!("{e}"),
        }
        match draw_healthy(&f, &base, &d, seed, 0.0, 2) {
            Err(DrawError::Unhealthy {
                draws: 2, last_mm_s, ..
            }) => assert!(last_mm_s > 0.0),
            other => panic!("{other:?}"),
        }
    }
}
