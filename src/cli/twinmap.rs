//! `rotortwin twin-map --config FILE --out DIR`: the twin's sensitivity map
//! of each asset as a table (CSV, JSON) and a figure (SVG, PNG).

use super::CliError;
use crate::twin::sensitivity::{self, Sensitivity};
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
    let splits = crate::daemon::twin::split_maps(&s, &super::Bar::new("model runs"))?;
    for (asset, split) in s.assets.iter().zip(&splits) {
        if let Some(m) = split.as_ref().map(|m| &m.base) {
            println!(
                "{}: two-bearing map (sensors at nodes {} and {}) {} points, key {}",
                asset.name,
                m.spec.nodes[0],
                m.spec.nodes[1],
                m.points.len(),
                &m.key[..16]
            );
        }
    }
    for (asset, map) in s.assets.iter().zip(maps) {
        let Some(map) = map else { continue };
        let speed = map.spec.nominal_rpm();
        let dir = a.out.join(&asset.name);
        crate::plot::twin::draw(&map, speed, &dir, "features_vs_clearance")?;
        // At 10, 40 and 70 um of clearance and 0.1 m of eccentricity.
        let rows = sensitivity::table(&map, speed, &[10.0, 40.0, 70.0], 0.1);
        let csv = to_csv(&rows);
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

fn to_csv(rows: &[Sensitivity]) -> String {
    let mut csv = String::from("clearance_um,eccentricity_m,feature,value_m_per_s2,dln_per_10um_clearance,dln_per_0p5mm_eccentricity,spread_ln\n");
    for r in rows {
        let _ = writeln!(
            csv,
            "{},{},{},{:.6e},{:.4},{:.4},{:.4}",
            r.clearance_um,
            r.eccentricity_m,
            r.feature,
            r.value_m_per_s2,
            r.dln_per_10um_clearance,
            r.dln_per_0p5mm_eccentricity,
            r.spread_ln
        );
    }
    csv
}
