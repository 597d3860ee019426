//! The fast integrator against the reference on the paper's seven cases
//! (issue 12). The reference is the full band model with Newton converged to
//! 1e-13 m; the fast integrator is the default of `simulate`, `sweep`,
//! `calibrate` and the twin. The bounds are the contract:
//! - node 19's peak-to-peak within 1 %, both axes, every case;
//! - the housing's (pedestal of bearing 1) ten largest acceleration lines
//!   within 0.5 % in amplitude, on each axis the motion classifier calls
//!   periodic or quasi-periodic;
//! - the housing's 10-1000 Hz acceleration RMS within 2 % on an axis it calls
//!   chaotic (a chaotic trajectory cannot be followed point by point by any
//!   other integrator, only statistically).
//!
//! Each case runs 16 simulated s at 300 r/min, dt = 1e-4 s, from the static
//! equilibrium; the first 2 s are left out (70 Poincare points, more than
//! the classifier's 64). Run with `--nocapture` to see the table.

use rotortwin_model::analysis::{amplitude_spectrum, Motion, Spectrum, Window};
use rotortwin_model::machine::bundled;
use rotortwin_model::model::{NodeIndex, Rotor};
use rotortwin_model::solve::response::{first_index, summarize};
use rotortwin_model::solve::{Integrator, TimeOptions, TimeResponse};

const CASES: [(&str, &[&str]); 7] = [
    ("baseline", &[]),
    ("l7 = 90 mm", &["shaft.elements.7.length_mm=90"]),
    ("l7 = 120 mm", &["shaft.elements.7.length_mm=120"]),
    ("e = 0.099 m", &["die.eccentricity_m=0.099"]),
    ("e = 0.101 m", &["die.eccentricity_m=0.101"]),
    (
        "clearance 40 um",
        &["bearings.1.clearance_um=40", "bearings.2.clearance_um=40"],
    ),
    (
        "clearance 80 um",
        &["bearings.1.clearance_um=80", "bearings.2.clearance_um=80"],
    ),
];

const DURATION_S: f64 = 16.0;
const DISCARD_S: f64 = 2.0;

fn run(sets: &[&str], integrator: Integrator) -> TimeResponse {
    let rotor = Rotor::from_machine(&bundled(sets).unwrap());
    let o = TimeOptions {
        probes: vec![NodeIndex::from_paper(19).unwrap()],
        pedestals: vec![0],
        integrator,
        ..TimeOptions::new(300.0, DURATION_S, 1e-4)
    };
    rotor.run_time_response(&o).unwrap()
}

/// The amplitude at the reference's peak: the largest bin within two bins,
/// interpolated.
fn amplitude_near(s: &Spectrum, f_hz: f64) -> f64 {
    let k = (f_hz / s.resolution_hz).round() as usize;
    let best = (k.saturating_sub(2).max(1)..=(k + 2).min(s.amplitude.len() - 2))
        .max_by(|&a, &b| s.amplitude[a].total_cmp(&s.amplitude[b]))
        .unwrap();
    s.refine_at(best).amplitude
}

/// RMS over a band from the one-sided amplitude spectrum (a ratio between
/// two records of one length and window needs no window correction).
fn band_rms(s: &Spectrum, lo: f64, hi: f64) -> f64 {
    s.frequency_hz
        .iter()
        .zip(&s.amplitude)
        .filter(|(f, _)| **f >= lo && **f <= hi)
        .map(|(_, a)| a * a / 2.0)
        .sum::<f64>()
        .sqrt()
}

/// The worst errors of one case, in %.
#[derive(Debug)]
struct CaseErrors {
    pp19: f64,
    lines: Option<f64>,
    band: Option<f64>,
    motion: [Motion; 2],
}

fn compare(reference: &TimeResponse, fast: &TimeResponse) -> CaseErrors {
    let (sr, sf) = (summarize(reference, DISCARD_S, 3), summarize(fast, DISCARD_S, 3));
    let rel = |a: f64, b: f64| 100.0 * (b / a - 1.0).abs();
    let pp19 = rel(sr[0].pp_x_m, sf[0].pp_x_m).max(rel(sr[0].pp_y_m, sf[0].pp_y_m));
    let housing = 1;
    let motion = [sr[housing].motion, sr[housing].motion_y];
    let i0 = first_index(reference, DISCARD_S);
    let fs = 1.0 / reference.sample_dt_s;
    let mut e = CaseErrors {
        pp19,
        lines: None,
        band: None,
        motion,
    };
    for (axis, m) in motion.iter().enumerate() {
        let pick = |r: &TimeResponse| {
            let p = &r.probes[housing];
            let a = if axis == 0 { &p.ax_m_per_s2 } else { &p.ay_m_per_s2 };
            amplitude_spectrum(&a[i0..], fs, Window::Hann)
        };
        let (ar, af) = (pick(reference), pick(fast));
        if *m == Motion::Chaotic {
            let err = rel(band_rms(&ar, 10.0, 1000.0), band_rms(&af, 10.0, 1000.0));
            e.band = Some(e.band.unwrap_or(0.0).max(err));
        } else {
            let worst = ar
                .peaks(10, 1e-3)
                .iter()
                .map(|p| rel(p.amplitude, amplitude_near(&af, p.frequency_hz)))
                .fold(0.0f64, f64::max);
            e.lines = Some(e.lines.unwrap_or(0.0).max(worst));
        }
    }
    e
}

#[test]
fn the_fast_integrator_should_match_the_reference_on_the_seven_paper_cases() {
    let results: Vec<(&str, CaseErrors)> = std::thread::scope(|sc| {
        let handles: Vec<_> = CASES
            .iter()
            .map(|(name, sets)| {
                sc.spawn(move || {
                    let r = run(sets, Integrator::Reference);
                    let f = run(sets, Integrator::default());
                    (*name, compare(&r, &f))
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    println!("| case | node-19 p-p error [%] | housing lines, worst of 10 [%] | housing band RMS [%] | housing motion x / y |");
    println!("|---|---|---|---|---|");
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    for (name, e) in &results {
        println!(
            "| {name} | {:.3} | {} | {} | {:?} / {:?} |",
            e.pp19,
            fmt(e.lines),
            fmt(e.band),
            e.motion[0],
            e.motion[1]
        );
    }
    for (name, e) in &results {
        assert!(e.pp19 <= 1.0, "{name}: node-19 p-p differs by {:.3} %", e.pp19);
        assert!(
            e.lines.is_none_or(|v| v <= 0.5),
            "{name}: housing lines differ by {:?} %",
            e.lines
        );
        assert!(
            e.band.is_none_or(|v| v <= 2.0),
            "{name}: housing band RMS differs by {:?} %",
            e.band
        );
    }
}
