//! `rotortwin twin-map --config FILE --out DIR`: the twin's sensitivity map
//! of each asset as a table (CSV, JSON) and a figure (SVG, PNG).

use super::CliError;
use crate::twin::features::{N, NAMES};
use crate::twin::model::Params;
use clap::Args;
use std::fmt::Write;
use std::path::PathBuf;

/// Compute (or load from the cache) the twin's model map and write its
/// sensitivity table and figure.
#[derive(Debug, Args)]
pub struct TwinMapArgs {
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    #[arg(long, value_name = "DIR", default_value = "out/twin-map")]
    pub out: PathBuf,
}

pub fn run(a: &TwinMapArgs) -> Result<(), CliError> {
    let s = crate::daemon::load(&a.config)?;
    let maps = crate::daemon::twin::maps(&s, &super::Bar::new("model runs"))?;
    for (asset, map) in s.assets.iter().zip(maps) {
        let Some(map) = map else { continue };
        let speed = map.spec.nominal_rpm();
        let dir = a.out.join(&asset.name);
        crate::plot::twin::draw(&map, speed, &dir, "features_vs_clearance")?;
        // Sensitivities: d ln(feature) per +10 um of clearance and per +0.5 mm
        // of eccentricity, by central differences on the map, and the map's
        // spread (window-to-window and roughness, ln units) at the point:
        // a sensitivity well under the spread carries little information.
        let mut csv = String::from("clearance_um,eccentricity_m,feature,value_m_per_s2,dln_per_10um_clearance,dln_per_0p5mm_eccentricity,spread_ln\n");
        let mut rows = Vec::new();
        for c in [10.0, 40.0, 70.0] {
            let e = 0.1;
            let at = |c: f64, e: f64| {
                map.predict(
                    speed,
                    Params {
                        clearance_m: c * 1e-6,
                        eccentricity_m: e,
                    },
                )
            };
            let f0 = at(c, e);
            let (fc1, fc0) = (at(c + 5.0, e), at(c - 5.0, e));
            let (fe1, fe0) = (at(c, e + 0.00025), at(c, e - 0.00025));
            for k in 0..N {
                let dc = fc1.values[k].max(1e-12).ln() - fc0.values[k].max(1e-12).ln();
                let de = fe1.values[k].max(1e-12).ln() - fe0.values[k].max(1e-12).ln();
                let _ = writeln!(
                    csv,
                    "{c},{e},{},{:.6e},{dc:.4},{de:.4},{:.4}",
                    NAMES[k], f0.values[k], f0.spread[k]
                );
                rows.push(serde_json::json!({"clearance_um": c, "eccentricity_m": e, "feature": NAMES[k],
                    "value_m_per_s2": f0.values[k], "dln_per_10um_clearance": dc, "dln_per_0p5mm_eccentricity": de, "spread_ln": f0.spread[k]}));
            }
        }
        super::write_file(&dir.join("sensitivity.csv"), &csv)?;
        super::write_file(&dir.join("sensitivity.json"), &super::to_json(&rows))?;
        println!(
            "{}: map {} points, key {}",
            dir.display(),
            map.points.len(),
            &map.key[..16]
        );
        print!("{csv}");
    }
    Ok(())
}
