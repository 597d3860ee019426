//! Foreign plants drawn at random (`synth::draw`, docs/twin.md, "Foreign
//! plants drawn at random"): the fixed seeds' plants, each healthy at its
//! baseline, with its redraws counted.

use crate::common::plants::DRAWN_PLANT_SEEDS;
use crate::common::sessions::scenario;
use rotortwin::monitor::iso::{boundaries_mm_per_s, Foundation, MachineGroup};
use rotortwin::synth::draw::{draw_healthy, Distributions};

/// Every fixed seed draws a plant whose baseline is in zone A or B of the
/// SZLH420's class (group 2, rigid: below 2.8 mm/s) within 20 draws, and
/// the same plant when drawn again. The table it prints (each plant's
/// redraws, baseline velocity, noise and gains) is docs/twin.md's.
#[test]
fn every_fixed_seed_should_draw_a_plant_healthy_at_its_baseline_and_the_same_one_again() {
    let f = rotortwin::machine::bundled(&[]).unwrap();
    let base = scenario("baseline", |_| {});
    let d = Distributions::default();
    let zone_b = boundaries_mm_per_s(MachineGroup::Group2, Foundation::Rigid)[1];
    let mut redraws = 0;
    println!("| seed | redraws | baseline [mm/s] | noise [ug/sqrt(Hz)] | gains x / y | resonance [Hz] / Q |");
    for seed in DRAWN_PLANT_SEEDS {
        let p = draw_healthy(&f, &base, &d, seed, zone_b, 20).unwrap();
        assert!(
            p.baseline_velocity_mm_s > 0.0 && p.baseline_velocity_mm_s < zone_b,
            "{p:?}"
        );
        let r = p.draw.plant.resonance.unwrap();
        println!(
            "| {seed} | {} | {:.3} | {:.1} | {:.3} / {:.3} | {:.0} / {:.1} |",
            p.redraws,
            p.baseline_velocity_mm_s,
            p.draw.noise_ug_per_sqrt_hz,
            p.draw.plant.gain_x,
            p.draw.plant.gain_y,
            r.frequency_hz,
            r.q
        );
        redraws += p.redraws;
    }
    println!("redraws in all: {redraws}");
    let seed = DRAWN_PLANT_SEEDS[0];
    let again = |s| draw_healthy(&f, &base, &d, s, zone_b, 20).unwrap().draw;
    assert_eq!(again(seed), again(seed));
}

/// `rotortwin synth --draw-plant`: the session's scenario attachment is the
/// effective scenario (the drawn plant in its `[plant]`), and synthesising
/// that scenario again gives the same messages. A zone no plant can meet
/// is refused with the reason, not a panic.
#[test]
fn synth_with_a_drawn_plant_should_record_the_effective_scenario_that_regenerates_it() {
    use crate::common::sessions::{root, rotortwin};
    use rotortwin::ingest::SessionReader;
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("replay/scenarios/baseline.toml"))
        .unwrap()
        .replace("captures = 60", "captures = 3");
    let scenario = dir.path().join("short.toml");
    std::fs::write(&scenario, text).unwrap();
    let machine = root().join("configs/szlh420.toml");
    let synth = |scenario: &std::path::Path, out: &std::path::Path, extra: &[&str]| {
        let mut args = vec![
            "synth",
            "--machine",
            machine.to_str().unwrap(),
            "--scenario",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        rotortwin(&args)
    };
    let read = |p: &std::path::Path| {
        let mut rd = SessionReader::open(p, Default::default()).unwrap();
        let payloads: Vec<Vec<u8>> = rd.by_ref().map(|m| m.unwrap().payload).collect();
        let att = rd
            .header
            .attachments
            .iter()
            .find(|a| a.0 == "scenario.toml")
            .unwrap();
        (payloads, String::from_utf8(att.2.clone()).unwrap())
    };
    let first = dir.path().join("drawn.mcap");
    let out = synth(&scenario, &first, &["--draw-plant", "38001"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("drawn plant 38001"));
    let (messages, effective) = read(&first);
    let sc = rotortwin::synth::parse(&effective).unwrap();
    assert!(
        sc.plant
            .set
            .iter()
            .any(|s| s.starts_with("bearings.2.stiffness_n_per_m=")),
        "{effective}"
    );
    let again = dir.path().join("again.toml");
    std::fs::write(&again, &effective).unwrap();
    let second = dir.path().join("again.mcap");
    assert!(synth(&again, &second, &[]).status.success());
    assert!(
        read(&second).0 == messages,
        "the effective scenario regenerates the session"
    );

    let out = synth(
        &scenario,
        &dir.path().join("none.mcap"),
        &["--draw-plant", "1", "--zone-b-mm-s", "0.001"],
    );
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("no healthy plant in 20 draws"));
}
