//! How short can a two-sensor map node's run be? Each node's run settles
//! from the static equilibrium and records two windows: their mean is the
//! node's value, their difference its spread. This study runs `POINTS`
//! nodes of the default two-sensor grid (`SplitSpec::default_for`, the
//! bundled machine file, pseudo-random nodes) for 6.2 s each and reads, from
//! the same run, each variant's two windows (settling, second window's
//! start) and a converged reference: the mean log of seven windows from
//! 2.2 s to 6.2 s. For each feature it prints the variant's |log error|
//! against the reference (median, 90th percentile, largest), its mean
//! spread, and the reference windows' median standard deviation; then each
//! variant's |log difference| from the 0.6 s, consecutive-window runs
//! (the one-sensor map's).
//!
//! ```sh
//! cargo run --release -p rotortwin-monitor --features studies --example split_map_runs -- 200
//! ```
//!
//! The figures are in docs/notes/twin-history.md, "The two-sensor map's
//! runs"; the choice they led to (0.3 s, windows half a window apart) is
//! in docs/twin.md, "The two-sensor map's runs".

use rayon::prelude::*;
use rotortwin_monitor::twin::features::{features, Lines, N, NAMES};
use rotortwin_monitor::twin::map::lines_at;
use rotortwin_monitor::twin::model::{sensor_accels_of, Probe, RunSpec};
use rotortwin_monitor::twin::split::map::{with_split, SplitParams, SplitSpec};

/// The log features of one window.
fn logs(x: &[f64], y: &[f64], fs: f64, lines: Lines) -> [f64; N] {
    features(x, y, fs, lines).values.map(|v| v.max(1e-12).ln())
}

/// A variant: its name, settling [s] and second window's start [s].
const VARIANTS: [(&str, f64, f64); 7] = [
    ("0.6 s, consecutive (one-sensor map)", 0.6, 2.2),
    ("0.6 s, half a window on", 0.6, 1.4),
    ("0.4 s, half a window on", 0.4, 1.2),
    ("0.3 s, half a window on (two-sensor map)", 0.3, 1.1),
    ("0.2 s, half a window on", 0.2, 1.0),
    ("0.1 s, half a window on", 0.1, 0.9),
    ("0.3 s, consecutive", 0.3, 1.9),
];

/// The reference windows' starts [s].
const REFERENCE: [f64; 7] = [2.2, 2.6, 3.0, 3.4, 3.8, 4.2, 4.6];

/// One node's result per sensor: the reference's mean and standard
/// deviation, and each variant's (mean, spread), all in log.
type NodeResult = Vec<([f64; N], [f64; N], Vec<([f64; N], [f64; N])>)>;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let points: usize = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 60,
    };
    let f = rotortwin_model::machine::bundled(&[])?;
    let spec = SplitSpec::default_for(300.0, [2, 9], true);
    let (fs, n) = (spec.fs_hz, spec.samples);
    let (start_s, end_s) = (0.05, 6.2);
    let run = RunSpec {
        fs_hz: fs,
        samples: ((end_s - start_s) * fs) as usize,
        settle_s: start_s,
        oversample: spec.oversample,
        fast_integrator: true,
    };
    let at = |t: f64| ((t - start_s) * fs).round() as usize;
    let mut seed = 12345u64;
    let mut pick = |m: usize| {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 33) as usize) % m
    };
    let (ns, nc, ne) = (
        spec.speed_rpm.len(),
        spec.clearance_um.len(),
        spec.eccentricity_m.len(),
    );
    let nodes: Vec<_> = (0..points)
        .map(|_| {
            let (s, c1, c2, e) = (pick(ns), pick(nc), pick(nc), pick(ne));
            (
                spec.speed_rpm[s],
                SplitParams {
                    clearance_m: [spec.clearance_um[c1] * 1e-6, spec.clearance_um[c2] * 1e-6],
                    eccentricity_m: spec.eccentricity_m[e],
                },
            )
        })
        .collect();
    let probes = spec.nodes.map(|node| Probe { node, pedestal: true });
    let results = nodes
        .par_iter()
        .map(|&(speed, p)| -> Result<NodeResult, String> {
            let runs =
                sensor_accels_of(&with_split(&f, p), speed, &probes, &run).map_err(|e| e.to_string())?;
            let mut out = Vec::new();
            for (s, (x, y)) in runs.iter().enumerate() {
                let lines = lines_at(&f, spec.nodes[s], speed);
                let window = |t: f64| logs(&x[at(t)..at(t) + n], &y[at(t)..at(t) + n], fs, lines);
                let refs: Vec<[f64; N]> = REFERENCE.iter().map(|&t| window(t)).collect();
                let k_ref = refs.len() as f64;
                let mean: [f64; N] = std::array::from_fn(|k| refs.iter().map(|r| r[k]).sum::<f64>() / k_ref);
                let sd: [f64; N] = std::array::from_fn(|k| {
                    (refs.iter().map(|r| (r[k] - mean[k]).powi(2)).sum::<f64>() / (k_ref - 1.0)).sqrt()
                });
                let variants = VARIANTS
                    .iter()
                    .map(|&(_, a, b)| {
                        let (la, lb) = (window(a), window(b));
                        (
                            std::array::from_fn(|k| (la[k] + lb[k]) / 2.0),
                            std::array::from_fn(|k| (la[k] - lb[k]).abs() / std::f64::consts::SQRT_2),
                        )
                    })
                    .collect();
                out.push((mean, sd, variants));
            }
            Ok(out)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let quantiles = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let c = v.len();
        (v[c / 2], v[c * 9 / 10], v[c - 1])
    };
    println!("{points} nodes, both sensors; log units");
    for (vi, (name, _, _)) in VARIANTS.iter().enumerate() {
        println!("\n{name}\n  feature  |error| median / p90 / max   mean spread   reference sd (median)");
        for k in 0..N {
            let all = results.iter().flatten();
            let errors: Vec<f64> = all.clone().map(|(m, _, v)| (v[vi].0[k] - m[k]).abs()).collect();
            let spreads: Vec<f64> = all.clone().map(|(_, _, v)| v[vi].1[k]).collect();
            let sds: Vec<f64> = all.map(|(_, sd, _)| sd[k]).collect();
            let (med, p90, max) = quantiles(errors);
            let mean_spread = spreads.iter().sum::<f64>() / spreads.len() as f64;
            println!(
                "  {:>8}  {med:.4} / {p90:.4} / {max:.4}   {mean_spread:.4}   {:.4}",
                NAMES[k],
                quantiles(sds).0
            );
        }
    }
    println!();
    for (vi, (name, _, _)) in VARIANTS.iter().enumerate().skip(1) {
        let d: Vec<f64> = results
            .iter()
            .flatten()
            .flat_map(|(_, _, v)| (0..N).map(move |k| (v[vi].0[k] - v[0].0[k]).abs()))
            .collect();
        let (med, p90, max) = quantiles(d);
        println!("{name} against the first: |log difference| median {med:.4}, p90 {p90:.4}, max {max:.4}");
    }
    Ok(())
}
