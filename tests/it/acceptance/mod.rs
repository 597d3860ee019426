//! The plant-time acceptance (docs/twin.md, "Validation in plant time"):
//! plants drawn at random and the foreign plants A, C and D, each
//! commissioned on a healthy baseline of 120 captures an hour apart, then
//! four sessions in plant time:
//! - healthy for 30 days, a capture every 6 h;
//! - both bearings wearing from 10 to 85 um over 90 days, every 12 h;
//! - bearing 1 alone from 10 to 75 um over 60 days, every 12 h;
//! - an eccentricity step of +1 mm at day 10 of 20, every 6 h.
//!
//! Every session carries a sensor at each bearing (node 2 and node 9), so
//! the one-sensor twin (configs/rotortwin.toml, which reads node 2 only;
//! the other sensor's messages are counted as an unknown topic) and the
//! two-sensor twin (configs/two-sensors.toml) see the same data. Sessions
//! are cached by content key (`common::cache`). Scoring: `score`.

mod run;
mod score;
mod stream;

use crate::common::plants::{session as plant_session, DRAWN_PLANT_SEEDS, PLANTS};
use crate::common::sessions::{root, scenario};
use rotortwin::synth::{Course, OtherSensor, PlantSpec, Scenario};
use run::{run_plant, Setup};
use score::Report;

/// A plant of the acceptance: its `[plant]` table and noise density.
#[derive(Clone)]
pub struct Plant {
    pub name: String,
    pub plant: PlantSpec,
    pub noise_ug_per_sqrt_hz: f64,
    /// The plant's sessions' seeds start here.
    pub seed: u64,
}

/// The sessions of the acceptance, in the order they run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Baseline,
    Healthy,
    Wear,
    Bearing1,
    Eccentricity,
    /// One capture of 30 minutes, at one state and speed (`stream`).
    Stream,
    /// One A302 capture at the stream's state and speed.
    Capture,
}

impl Kind {
    pub const TESTS: [Kind; 4] = [Kind::Healthy, Kind::Wear, Kind::Bearing1, Kind::Eccentricity];

    pub fn label(self) -> &'static str {
        match self {
            Kind::Baseline => "baseline",
            Kind::Healthy => "healthy",
            Kind::Wear => "wear",
            Kind::Bearing1 => "bearing-1",
            Kind::Eccentricity => "eccentricity",
            Kind::Stream => "stream",
            Kind::Capture => "capture",
        }
    }
}

/// The eccentricity step [m].
pub const STEP_M: f64 = 1e-3;
/// The step's day in its session.
pub const STEP_DAY: f64 = 10.0;

/// The session `kind` of plant `p`: the bundled healthy scenario's sensor,
/// speed, noise model and packet loss, with the plant and a sensor at
/// each bearing, on the acceptance's schedule.
pub fn session(p: &Plant, kind: Kind) -> Scenario {
    let (days, interval_h) = match kind {
        // The acceptance asks for at least 30 captures; 30 leave 21-29
        // windows (a lost block takes a capture's only window), which
        // plants A, C and D refuse as too few for the stated uncertainty
        // (52-88 needed, 2026-12-25). 120, as docs/twin.md's "Recording a
        // baseline" says: five days, 30 of the speed's correlation times.
        Kind::Baseline => (119.0 / 24.0, 1.0),
        Kind::Healthy => (30.0, 6.0),
        Kind::Wear => (90.0, 12.0),
        Kind::Bearing1 => (60.0, 12.0),
        Kind::Eccentricity => (20.0, 6.0),
        Kind::Stream | Kind::Capture => (0.0, 1.0),
    };
    let k = Kind::TESTS.iter().position(|&t| t == kind).map_or(0, |i| i + 1) as u64;
    scenario("baseline", |s| {
        s.name = format!("accept-{}-{}", p.name, kind.label());
        s.description = format!("plant-time acceptance: plant {}, {}", p.name, kind.label());
        s.seed = p.seed + k;
        s.plant = p.plant.clone();
        s.noise.density_ug_per_sqrt_hz = p.noise_ug_per_sqrt_hz;
        s.session.capture_interval_s = interval_h * 3600.0;
        s.session.captures = (days * 24.0 / interval_h).round() as usize + 1;
        // The test sessions start two days after the baseline's, as a
        // session after commissioning would.
        if kind != Kind::Baseline {
            s.session.start_ns += 2 * 86_400_000_000_000;
        }
        s.other_sensor = vec![OtherSensor {
            id: "A302-0018".into(),
            topic: "bs951/gw-01/A302-0018/accel".into(),
            node: 9,
        }];
        let ramp = |to: f64| Course {
            kind: "ramp".into(),
            from: 10.0,
            to: Some(to),
            start: 0.0,
            end: 1.0,
        };
        match kind {
            Kind::Wear => s.drift.clearance_um = ramp(85.0),
            Kind::Bearing1 => {
                s.drift.bearing_clearance_um.insert("1".into(), ramp(75.0));
            }
            Kind::Eccentricity => {
                let e = s.drift.eccentricity_m.from;
                s.drift.eccentricity_m = Course {
                    kind: "step".into(),
                    from: e,
                    to: Some(e + STEP_M),
                    start: STEP_DAY / days,
                    end: 1.0,
                };
            }
            _ => {}
        }
    })
}

/// The drawn plant of `seed` (`synth::draw`, the default distributions,
/// redrawn until its baseline is in zone A or B).
pub fn drawn(seed: u64) -> Plant {
    use rotortwin::monitor::iso::{boundaries_mm_per_s, Foundation, MachineGroup};
    use rotortwin::synth::draw::{draw_healthy, Distributions};
    let f = rotortwin::machine::bundled(&[]).unwrap();
    let zone_b = boundaries_mm_per_s(MachineGroup::Group2, Foundation::Rigid)[1];
    let d = draw_healthy(
        &f,
        &scenario("baseline", |_| {}),
        &Distributions::default(),
        seed,
        zone_b,
        20,
    )
    .unwrap();
    Plant {
        name: seed.to_string(),
        plant: d.draw.plant,
        noise_ug_per_sqrt_hz: d.draw.noise_ug_per_sqrt_hz,
        seed: seed * 10,
    }
}

/// Foreign plants A (replay/scenarios/foreign), C and D
/// (tests/it/common/plants.rs).
pub fn foreign() -> Vec<Plant> {
    let text =
        std::fs::read_to_string(root().join("replay/scenarios/foreign/plant-a-baseline-two-sensors.toml"))
            .unwrap();
    let a = rotortwin::synth::parse(&text).unwrap();
    let mut v = vec![Plant {
        name: "a".into(),
        plant: a.plant,
        noise_ug_per_sqrt_hz: a.noise.density_ug_per_sqrt_hz,
        seed: 73_110,
    }];
    for p in &PLANTS {
        let s = plant_session(p, "baseline", 0);
        v.push(Plant {
            name: p.name.into(),
            plant: s.plant,
            noise_ug_per_sqrt_hz: s.noise.density_ug_per_sqrt_hz,
            seed: p.seed * 10,
        });
    }
    v
}

/// The plants of a run, from `ROTORTWIN_ACCEPTANCE_PLANTS`:
/// - unset: the validation tier's, the first 2 drawn plants. The issue
///   asks for 5 and A, C, D there; each plant's two-sensor commissioning
///   computes its own maps (4-5 min of both cores), so 8 plants would take
///   `.ci/run` past its 90-minute limit (docs/testing.md);
/// - a number n: the first n drawn plants;
/// - "all": the 20 drawn plants and A, C and D (`tests/validation_long.sh`).
///
/// `ROTORTWIN_ACCEPTANCE_ONLY` = a comma-separated list of plant names
/// keeps only those of "all" (to look at one plant).
fn plants() -> Vec<Plant> {
    let var = std::env::var("ROTORTWIN_ACCEPTANCE_PLANTS");
    let only = std::env::var("ROTORTWIN_ACCEPTANCE_ONLY").ok();
    let (n, with_foreign) = match (var.as_deref(), &only) {
        (Ok("all"), _) | (_, Some(_)) => (DRAWN_PLANT_SEEDS.len(), true),
        (Ok(v), None) => (
            v.parse()
                .expect("ROTORTWIN_ACCEPTANCE_PLANTS: \"all\" or a number"),
            false,
        ),
        (Err(_), None) => (2, false),
    };
    let names: Option<Vec<&str>> = only.as_deref().map(|o| o.split(',').collect());
    let keep = |name: &str| names.as_ref().is_none_or(|v| v.contains(&name));
    let mut v: Vec<Plant> = DRAWN_PLANT_SEEDS[..n]
        .iter()
        .filter(|s| keep(&s.to_string()))
        .map(|&s| drawn(s))
        .collect();
    if with_foreign {
        v.extend(foreign().into_iter().filter(|p| keep(&p.name)));
    }
    v
}

/// Runs both setups on every plant of the run and scores them. The
/// report (tables and every criterion, met or not) is printed and written
/// to `target/tmp/acceptance/report.md`.
fn accept() -> Report {
    let mut report = Report::new();
    for p in plants() {
        let runs: Vec<_> = [Setup::OneSensor, Setup::TwoSensors]
            .into_iter()
            .map(|setup| {
                let t = std::time::Instant::now();
                let r = run_plant(&p, setup);
                r.write_csv(&p.name);
                println!(
                    "plant {}, {}: commissioned in {:.0} s, all in {:.0} s",
                    p.name,
                    setup.label(),
                    r.commission_s,
                    t.elapsed().as_secs_f64()
                );
                r
            })
            .collect();
        report.add(&p.name, &runs[0], &runs[1]);
    }
    let text = report.render();
    println!("{text}");
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("acceptance");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("report.md"), &text).unwrap();
    report
}

/// Whether the run is the validation tier's (no plant variable set).
fn is_tier_run() -> bool {
    std::env::var_os("ROTORTWIN_ACCEPTANCE_PLANTS").is_none()
        && std::env::var_os("ROTORTWIN_ACCEPTANCE_ONLY").is_none()
}

/// The criteria the validation tier's plants do not meet yet, as measured
/// on 2026-12-25 with the sensitivity error and its shared share
/// (docs/twin.md, "Validation in plant time", with the figures): 12 of 19
/// (13 at a7270c4; the two-sensor 20-60 um band's coverage is met since). The tier's run is a
/// ratchet on them: a criterion outside the list that fails is a
/// regression, one in it that holds must leave it. Every bound is the
/// acceptance's own; none was moved to fit a result.
const OPEN_IN_TIER: &[&str] = &[
    "one sensor: each fault session raises exactly its alarms",
    "one sensor: combined clearance (bearings alike) within max(10 %, 3 um) (5 um below 20 um) at >= 90 %, no plant below 75 %",
    "one sensor: |error| <= 2 sigma at >= 90 % and <= 1 sigma at 55-80 %, no plant below 75 %",
    "one sensor: the 20-60 um band on its own meets the coverage",
    "one sensor: clearance alert and danger in time (limit +- max(10 %, 3 um), plus persistence)",
    "two sensors: every plant commissions",
    "two sensors: each fault session raises exactly its alarms",
    "two sensors: clearance per bearing within max(10 %, 3 um) (5 um below 20 um) at >= 90 %, no plant below 75 %",
    "two sensors: |error| <= 2 sigma at >= 90 % and <= 1 sigma at 55-80 %, no plant below 75 %",
    "two sensors: clearance alert and danger in time (limit +- max(10 %, 3 um), plus persistence)",
    "one sensor, bearing 1 alone: value +- 2 sigma holds bearing 1's clearance at >= 90 %",
    "one sensor, bearing 1 alone: the alert within 4 days of the two-sensor one",
];

/// Every plant of the run, one sensor and two, against the acceptance's
/// bounds: the validation tier's plants as a ratchet ([`OPEN_IN_TIER`]),
/// any other set (`tests/validation_long.sh`) strictly.
#[test]
#[ignore = "validation tier (docs/testing.md): the plant-time acceptance on drawn plants"]
fn drawn_and_foreign_plants_should_meet_the_plant_time_acceptance_with_one_sensor_and_two() {
    let report = accept();
    if is_tier_run() {
        report.assert_ratchet(OPEN_IN_TIER);
    } else {
        report.assert_met();
    }
}
